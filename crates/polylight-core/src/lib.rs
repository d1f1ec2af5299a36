//! # polylight-core
//!
//! The renderer's domain layer, free of file formats. Stages are types:
//! `SceneDesc` (in `polylight-io`) → [`scene::Scene`] →
//! precomputed visibility and BRDF tables → film.
//!
//! * [`brdf`] — the `Brdf` trait, analytic and measured models, SH projection.
//! * [`geometry`], [`scene`], [`light`], [`camera`] — meshes, BVH ray casting, polygon lights.
//! * [`sampling`] — solid-angle sampling of spherical polygons (MC reference).
//! * [`visibility`] — per-vertex visibility cube maps, BSPVTs, SH visibility.
//! * [`integrator`] — Monte Carlo reference and the SH methods.
//! * [`film`] — images and per-vertex image formation.
//! * [`tonemap`] — the PNG display transform and 8-bit RGB images.
//! * [`metrics`] — image comparisons (RMSE, PSNR, …) and error heatmaps.
//! * [`progress`] — progress reporting without printing.
//! * [`storage`] — arrays owned or viewed in a memory-mapped file.
//!
//! Conventions: `ARCHITECTURE.md` § Conventions.

pub mod brdf;
pub mod camera;
pub mod film;
pub mod geometry;
pub mod integrator;
pub mod light;
pub mod metrics;
pub mod progress;
pub mod refine;
pub mod render;
pub mod sampling;
pub mod scene;
pub mod shading;
pub mod storage;
pub mod tonemap;
pub mod visibility;
