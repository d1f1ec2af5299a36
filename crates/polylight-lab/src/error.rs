//! The laboratory's error: the engine's, or a diagnostic that cannot be
//! computed.

use polylight_engine::EngineError;

/// Why an experiment or a diagnostic cannot run.
#[derive(Debug, thiserror::Error)]
pub enum LabError {
    /// The renderer refused (scene, caches, settings, outputs).
    #[error(transparent)]
    Engine(#[from] EngineError),
    /// A figure cannot be drawn.
    #[error(transparent)]
    Plot(#[from] polylight_plot::plot::PlotError),
    /// A per-vertex diagnostic cannot be computed.
    #[error("per-vertex diagnostics: {0}")]
    Diagnostics(#[from] crate::diagnostics::DiagnosticsError),
}

/// Errors below the engine that the laboratory meets directly (comparing
/// images, writing outputs) become the engine's variant of them.
macro_rules! via_engine {
    ($($t:ty),*) => {$(
        impl From<$t> for LabError {
            fn from(e: $t) -> Self {
                Self::Engine(e.into())
            }
        }
    )*};
}

via_engine!(
    polylight_core::metrics::MetricsError,
    polylight_io::image::ImageError,
    polylight_io::atomic::AtomicWriteError
);
