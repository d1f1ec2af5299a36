//! # polylight-core
//!
//! The renderer's domain layer, free of file formats. Stages are types:
//! `SceneDesc` (in `polylight-io`) → [`scene::Scene`] →
//! precomputed visibility and BRDF tables → frames.
//!
//! * [`scene`] — what is rendered: [`scene::geometry`] (meshes, the BVH,
//!   ray casting), [`scene::light`] (polygon lights), [`scene::camera`], and
//!   the [`scene::Scene`] that holds them with the materials.
//! * [`mesh`] — the shading mesh (the points the per-point methods shade,
//!   laid on the geometry) and its light-independent refinement
//!   ([`mesh::refine`]).
//! * [`brdf`] — the `Brdf` trait, analytic and measured models, SH projection.
//! * [`visibility`] — per-point visibility cube maps and their boundary
//!   refinement, BSPVTs, SH visibility, the precomputation stage.
//! * [`methods`] — the per-point SH methods: their kernels ([`methods::sh`])
//!   and the BSPVT integration plan ([`methods::plan`]).
//! * [`render`] — whole frames: the light and view steps over many points,
//!   per-pixel shading, image formation ([`render::film`]: pixel filters,
//!   primary hits, the gather) and the Monte Carlo reference
//!   ([`render::reference`]).
//! * [`sampling`] — solid-angle sampling of spherical polygons (the reference).
//! * [`metrics`] — image comparisons (RMSE, PSNR, …) and error heatmaps.
//! * [`tonemap`] — the PNG display transform and 8-bit RGB images.
//! * [`progress`] — progress reporting and cancellation without printing.
//! * [`storage`] — arrays owned or viewed in a memory-mapped file.
//!
//! Conventions: `ARCHITECTURE.md` § Conventions.

pub mod brdf;
pub mod mesh;
pub mod methods;
pub mod metrics;
pub mod progress;
pub mod render;
pub mod sampling;
pub mod scene;
pub mod storage;
pub mod tonemap;
pub mod visibility;
