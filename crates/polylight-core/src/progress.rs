//! Progress reporting for long computations. Libraries never print
//! (style guide §3.5 item 13); they report work done through this trait and
//! the CLI turns it into an `indicatif` bar on a TTY.

/// Receives increments of completed work units from any thread.
pub trait Progress: Sync {
    /// `n` more units are done.
    fn inc(&self, n: u64);
}

/// Ignores all progress.
#[derive(Debug, Clone, Copy, Default)]
pub struct NoProgress;

impl Progress for NoProgress {
    fn inc(&self, _n: u64) {}
}
