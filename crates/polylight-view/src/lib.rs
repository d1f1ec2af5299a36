//! # polylight-view
//!
//! The server of `polylight view`: interactive relighting in the browser
//! (`docs/viewer.md`). It serves the built page (`web/dist`, nothing
//! else) and one WebSocket per client at `/ws`; each client gets its own
//! [`polylight_engine::Renderer::fork`] of the prepared scene (its own
//! camera, lights, method, order and materials), and its frames run on the
//! server's rayon pool, never on the async executor. While a frame
//! computes, newer updates of that client are merged into one pending
//! change ("latest wins"), so nothing queues without bound.
//!
//! [`protocol`] is the wire format and its validation (the scene file's
//! rules for lights and cameras); [`Viewer`] the server. The crate never
//! prints: the CLI reports [`ViewerHandle::status`].
//!
//! Feature `server` (default) builds the server; without it only the pure
//! modules remain (`protocol`, `cubemap`), for the fuzz targets.

pub mod cubemap;
pub mod protocol;
#[cfg(feature = "server")]
mod reference;
#[cfg(feature = "server")]
mod server;

#[cfg(feature = "server")]
pub use server::{LoadStatus, PROGRESS_INTERVAL, ViewError, Viewer, ViewerConfig, ViewerHandle};
