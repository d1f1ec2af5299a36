//! Progress reporting and cancellation of long computations. Libraries never
//! print; they report work done through [`Progress`] and the shells (CLI,
//! server, bindings) turn it into bars, messages or events.

/// Receives increments of completed work units from any thread, and may ask
/// the computation to stop.
pub trait Progress: Sync {
    /// `n` more units are done.
    fn inc(&self, n: u64);

    /// Whether the computation should stop early (checked between work
    /// items; a cancelled computation returns an error, never a partial
    /// result).
    fn cancelled(&self) -> bool {
        false
    }
}

/// Ignores all progress and never cancels.
#[derive(Debug, Clone, Copy, Default)]
pub struct NoProgress;

impl Progress for NoProgress {
    fn inc(&self, _n: u64) {}
}
