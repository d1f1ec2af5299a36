//! The CLI's progress: the shared terminal bar (`polylight_term::Bar`) and
//! the experiment's reporter (bars plus message lines on stderr).

use polylight_core::progress::Progress;
use polylight_lab::experiment::Reporter;
pub use polylight_term::Bar;

/// Bars and stderr lines for the experiment.
#[derive(Debug, Clone, Copy, Default)]
pub struct Stderr {
    /// No bars.
    pub quiet: bool,
}

impl Reporter for Stderr {
    fn progress(&self, what: &str, total: u64) -> Box<dyn Progress + '_> {
        // A bar of unknown length appears once a stage gives it one.
        Box::new(Bar::new(what, total, !self.quiet))
    }

    fn note(&self, line: &str) {
        eprintln!("{line}");
    }
}
