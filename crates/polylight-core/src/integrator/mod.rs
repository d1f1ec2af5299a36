//! Integrators: the Monte Carlo ground truth ([`reference`]) now; the SH
//! methods (BSPVT + SH, the Wang baseline) plug in beside it and share the
//! per-vertex image formation of [`crate::film::PrimaryHits`].

pub mod reference;
