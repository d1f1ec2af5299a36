//! # polylight-math
//!
//! Pure, dependency-light mathematics for polylight. Everything here is `f64`
//! (see `ARCHITECTURE.md` § Numerics for why) and independent of files, scenes
//! and threads, so it compiles fast and carries most of the unit tests.
//!
//! * [`sh`] — the real spherical-harmonic basis (`docs/method.md` §1.2),
//!   its index `k = l² + l + m`, z-rotation, and the shared zonal lobe set (`docs/method.md` §3.3).
//! * [`sphere`] — convex spherical polygons: clipping and splitting by planes
//!   through the origin, signed solid angle, orientation, clean-up.
//! * [`shint`] — analytic integrals of SH over spherical polygons: the
//!   Wang & Ramamoorthi zonal recurrence (`docs/method.md` §3.1) and, as an independent second
//!   route, Arvo/Belcour axial moments (`docs/method.md` §3.4).
//! * [`cubemap`] — the OpenGL cube-map face tables used by the visibility trees (`docs/method.md` §1.4).
//! * [`simd`] — runtime AVX2 + FMA dispatch of the hot kernels.
//! * [`quadrature`], [`frame`], [`robust`], [`rng`] — the supporting toolkit.
//!
//! Conventions (frames, orientation, SH basis) are written down once in
//! `ARCHITECTURE.md` § Conventions.

pub mod cubemap;
pub mod frame;
pub mod quadrature;
pub mod rng;
pub mod robust;
pub mod sh;
pub mod shint;
pub mod simd;
pub mod sphere;

pub use glam::DVec3;
