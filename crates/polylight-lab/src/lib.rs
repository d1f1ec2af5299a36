//! # polylight-lab
//!
//! The laboratory beside the renderer: what measures it rather than what
//! renders. Everything here drives [`polylight_engine::Renderer`] through
//! its public API, as any other shell does.
//!
//! * [`experiment`] — the paper's experiment (Fig. 2, Table 1) as typed
//!   settings and results, its report, figures and cached references
//!   (`polylight paper`, `polylight bench`).
//! * [`brdf_plot`] — a BRDF's lobes and their SH reconstructions
//!   (`polylight brdf plot`).
//! * [`diagnostics`] — per-vertex errors against the per-vertex reference:
//!   RMSE, vertex-to-vertex noise (mottling) and an error image.
//! * [`export`] — the scene as polylight loaded it, for other renderers
//!   (`polylight export`).
//! * [`tree_figure`] — one shading point's cube map and tree leaf cells
//!   (`polylight bspvt show`).
//!
//! Like the engine, it never prints and never creates threads: it reports
//! through [`experiment::Reporter`] and runs on the caller's rayon pool.

pub mod brdf_plot;
pub mod diagnostics;
mod error;
pub mod experiment;
pub mod export;
pub mod tree_figure;

pub use error::LabError;
