//! Integrators: the Monte Carlo ground truth ([`reference`](mod@reference)),
//! the per-point SH kernels ([`sh`]: BSPVT + SH, the Wang baseline,
//! unshadowed) and the `bspvt` integration plan ([`plan`]). Whole frames
//! over many points: [`crate::render`].

pub mod plan;
pub mod reference;
pub mod sh;
