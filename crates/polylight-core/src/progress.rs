//! Progress reporting and cancellation of long computations. Libraries never
//! print; they report work done through [`Progress`] and the shells (CLI,
//! server, bindings) turn it into bars, messages or events.

/// Receives increments of completed work units from any thread, and may ask
/// the computation to stop.
pub trait Progress: Sync {
    /// `n` more units are done.
    fn inc(&self, n: u64);

    /// A new stage of `total` units (0: unknown) named `what` begins; the
    /// units of [`Self::inc`] count towards it from now on. Computations of
    /// one stage need not call it (the shell named the stage).
    fn stage(&self, what: &str, total: u64) {
        let _ = (what, total);
    }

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
