//! Integrators: the Monte Carlo ground truth ([`reference`](mod@reference)) and the SH
//! methods ([`sh`]: BSPVT + SH, the Wang baseline, unshadowed), which share
//! the per-vertex image formation of [`crate::film::PrimaryHits`].

pub mod reference;
pub mod sh;
