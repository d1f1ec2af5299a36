//! The CLI's one progress adapter: library progress as an `indicatif` bar on
//! a terminal, nothing otherwise; and the experiment's reporter (bars plus
//! message lines on stderr).

use indicatif::{ProgressBar, ProgressStyle};
use polylight_core::progress::Progress;
use polylight_engine::experiment::Reporter;
use std::io::IsTerminal;

/// A progress bar on stderr when it is a terminal (and `quiet` is off);
/// otherwise a sink. The bar clears itself when dropped.
#[derive(Debug)]
pub struct Bar(ProgressBar);

impl Bar {
    /// A bar for `total` units of `what`.
    #[must_use]
    pub fn new(what: &str, total: u64, quiet: bool) -> Self {
        if quiet || !std::io::stderr().is_terminal() {
            return Self(ProgressBar::hidden());
        }
        let b = ProgressBar::new(total);
        if let Ok(s) = ProgressStyle::with_template(&format!(
            "{what} {{bar:40}} {{pos}}/{{len}} [{{elapsed_precise}} < {{eta_precise}}]"
        )) {
            b.set_style(s);
        }
        Self(b)
    }
}

impl Progress for Bar {
    fn inc(&self, n: u64) {
        self.0.inc(n);
    }
}

impl Drop for Bar {
    fn drop(&mut self) {
        self.0.finish_and_clear();
    }
}

/// Bars and stderr lines for the experiment.
#[derive(Debug, Clone, Copy, Default)]
pub struct Stderr {
    /// No bars.
    pub quiet: bool,
}

impl Reporter for Stderr {
    fn progress(&self, what: &str, total: u64) -> Box<dyn Progress + '_> {
        Box::new(Bar::new(what, total, self.quiet || total == 0))
    }

    fn note(&self, line: &str) {
        eprintln!("{line}");
    }
}
