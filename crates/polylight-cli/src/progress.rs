//! The CLI's one progress adapter: library progress as an `indicatif` bar on
//! a terminal, nothing otherwise; and the experiment's reporter (bars plus
//! message lines on stderr).

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use polylight_core::progress::Progress;
use polylight_lab::experiment::Reporter;
use std::io::IsTerminal;

/// A progress bar on stderr when it is a terminal (and `quiet` is off);
/// otherwise a sink. A bar of unknown length (total 0) stays hidden until a
/// [`Progress::stage`] gives it one. The bar clears itself when dropped.
#[derive(Debug)]
pub struct Bar {
    bar: ProgressBar,
    /// On a terminal and not quiet.
    shown: bool,
}

impl Bar {
    /// A bar for `total` units of `what`.
    #[must_use]
    pub fn new(what: &str, total: u64, quiet: bool) -> Self {
        let shown = !quiet && std::io::stderr().is_terminal();
        let bar = ProgressBar::with_draw_target(Some(total), ProgressDrawTarget::hidden());
        if let Ok(s) = ProgressStyle::with_template("{msg} {bar:40} {pos}/{len} [{elapsed_precise} < {eta_precise}]") {
            bar.set_style(s);
        }
        bar.set_message(what.to_string());
        if shown && total > 0 {
            bar.set_draw_target(ProgressDrawTarget::stderr());
        }
        Self { bar, shown }
    }
}

impl Progress for Bar {
    fn inc(&self, n: u64) {
        self.bar.inc(n);
    }

    fn stage(&self, what: &str, total: u64) {
        self.bar.set_message(what.to_string());
        self.bar.set_length(total);
        self.bar.reset();
        if self.shown && total > 0 {
            self.bar.set_draw_target(ProgressDrawTarget::stderr());
        }
    }
}

impl Drop for Bar {
    fn drop(&mut self) {
        self.bar.finish_and_clear();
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
        Box::new(Bar::new(what, total, self.quiet))
    }

    fn note(&self, line: &str) {
        eprintln!("{line}");
    }
}
