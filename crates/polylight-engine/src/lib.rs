//! # polylight-engine
//!
//! The application layer every shell stands on — the `polylight` CLI, the
//! browser viewer's server and the Python bindings:
//!
//! * [`Renderer`] — a live scene (static geometry and BVH; replaceable
//!   lights, camera and materials), its precomputed visibility, BRDF tables
//!   by material, Gaunt tables by order, primary hits and an incremental
//!   light cache; frames by method and order; precomputation by point range
//!   with progress and cancellation; all caches versioned and keyed.
//! * [`diagnostics`] — per-vertex errors against the per-vertex reference:
//!   RMSE, vertex-to-vertex noise (mottling) and an error image.
//! * [`experiment`] — the paper's experiment (Fig. 2, Table 1) as typed
//!   settings and results.
//!
//! The engine never prints and never creates threads: it reports through
//! [`polylight_core::progress::Progress`] and runs on the caller's rayon
//! pool.

pub mod diagnostics;
mod error;
pub mod experiment;
pub mod renderer;
pub mod settings;

pub use error::EngineError;
pub use renderer::{
    Frame, FrameKind, FrameStats, PointValues, ReferenceFrame, RefineReport, Renderer, RendererOptions, TableNote,
    VisibilityOutcome,
};
pub use settings::{Change, Invalidated, Method, RenderSettings, SettingsError};
