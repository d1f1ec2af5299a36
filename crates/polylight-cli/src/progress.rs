//! The CLI's one progress adapter: library progress as an `indicatif` bar on
//! a terminal, nothing otherwise; and the experiment's reporter (bars plus
//! message lines on stderr).

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use polylight_core::progress::Progress;
use polylight_lab::experiment::Reporter;
use std::io::IsTerminal;

/// A progress bar on stderr when it is a terminal (and `quiet` is off);
/// otherwise a sink. A [`Self::deferred`] bar stays hidden until a
/// [`Progress::stage`] names it and gives it a length. The bar clears itself
/// when dropped.
#[derive(Debug)]
pub struct Bar {
    bar: ProgressBar,
    /// The shell's name for the computation; stages are named after it.
    label: String,
    /// On a terminal and not quiet.
    shown: bool,
}

impl Bar {
    /// A bar for `total` units of `what`.
    #[must_use]
    pub fn new(what: &str, total: u64, quiet: bool) -> Self {
        Self::make(what, total, !quiet, !quiet)
    }

    /// A bar that appears at the computation's first [`Progress::stage`]
    /// (for computations that name their own stages and totals).
    #[must_use]
    pub fn deferred(quiet: bool) -> Self {
        Self::make("", 0, false, !quiet)
    }

    /// A bar drawn now (`draw`) or at the first stage (`shown`), on a
    /// terminal only.
    fn make(what: &str, total: u64, draw: bool, shown: bool) -> Self {
        let terminal = std::io::stderr().is_terminal();
        let bar = ProgressBar::with_draw_target(Some(total), ProgressDrawTarget::hidden());
        if let Ok(s) = ProgressStyle::with_template("{msg} {bar:40} {pos}/{len} [{elapsed_precise} < {eta_precise}]") {
            bar.set_style(s);
        }
        bar.set_message(what.to_string());
        if draw && terminal {
            bar.set_draw_target(ProgressDrawTarget::stderr());
        }
        Self { bar, label: what.to_string(), shown: shown && terminal }
    }
}

impl Progress for Bar {
    fn inc(&self, n: u64) {
        self.bar.inc(n);
    }

    fn stage(&self, what: &str, total: u64) {
        match (self.label.is_empty(), what.is_empty()) {
            (_, true) => {}
            (true, false) => self.bar.set_message(what.to_string()),
            (false, false) => self.bar.set_message(format!("{}: {what}", self.label)),
        }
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
        // A bar of unknown length appears once a stage gives it one.
        Box::new(Bar::make(what, total, !self.quiet && total > 0, !self.quiet))
    }

    fn note(&self, line: &str) {
        eprintln!("{line}");
    }
}
