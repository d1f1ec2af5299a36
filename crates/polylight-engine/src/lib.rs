//! # polylight-engine
//!
//! The application layer every shell stands on — the `polylight` CLI, the
//! browser viewer's server and the Python bindings:
//!
//! * [`Renderer`] — a live scene (static geometry and BVH; replaceable
//!   lights, camera and materials), its precomputed visibility, BRDF tables
//!   by material, Gaunt tables by order, primary hits and an incremental
//!   light cache; whole frames of the SH methods and the Monte Carlo
//!   reference ([`Renderer::render`]); precomputation by point range with
//!   progress and cancellation; all caches versioned and keyed.
//! * [`settings`] — what a frame is rendered with ([`RenderSettings`],
//!   validated once) and the typed change of a renderer's state
//!   ([`Change`] → [`Invalidated`]).
//!
//! The paper's experiment and the diagnostics that measure the renderer live
//! apart, in `polylight-lab`.
//!
//! The engine never prints and never creates threads: it reports through
//! [`polylight_core::progress::Progress`] and runs on the caller's rayon
//! pool.

mod error;
pub mod renderer;
pub mod settings;

pub use error::EngineError;
pub use renderer::{
    DEFAULT_TESSELLATION_POINTS, Frame, FrameKind, FrameStats, MAX_PLANE_LAYERS, Part, PointValues, ReferenceFrame,
    RefineReport, Renderer, RendererOptions, TableNote, VisibilityOutcome, merge_parts,
};
pub use settings::{Change, Invalidated, Method, PointSet, RenderSettings, SettingsError};
