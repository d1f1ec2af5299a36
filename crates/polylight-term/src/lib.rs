//! # polylight-term
//!
//! The one terminal adapter of [`polylight_core::progress::Progress`]: a
//! [`Bar`] draws an `indicatif` bar on stderr when stderr is a terminal and
//! progress is wanted, and nothing otherwise. The CLI and the Python
//! bindings both use it (the browser viewer reports progress as messages
//! instead). The bar shows the shell's label and, once the computation names
//! a stage ([`Progress::stage`]), `label: stage` with that stage's total; its
//! ETA is indicatif's, from the units done so far. A bar can also carry a
//! cancellation request ([`Bar::cancel`], polled by the engine through
//! [`Progress::cancelled`]): Python raises it on Ctrl-C.

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use polylight_core::progress::Progress;
use std::io::IsTerminal;
use std::sync::atomic::{AtomicBool, Ordering};

/// The bar's layout: label (and stage), bar, count, elapsed and remaining time.
const TEMPLATE: &str = "{msg} {bar:40} {pos}/{len} [{elapsed_precise} < {eta_precise}]";

/// A progress bar on stderr when it is a terminal (and `show` is on),
/// otherwise a sink; and a cancellation flag. A [`Self::deferred`] bar, or
/// one of unknown total, appears at the computation's first stage with a
/// total. The bar clears itself when dropped.
#[derive(Debug)]
pub struct Bar {
    bar: ProgressBar,
    /// The shell's name for the computation; stages are named after it.
    label: String,
    /// Drawn once a stage gives it a length (a terminal, and wanted).
    shown: bool,
    cancel: AtomicBool,
}

impl Bar {
    /// A bar for `total` units of `what` (0: unknown until a stage says).
    #[must_use]
    pub fn new(what: &str, total: u64, show: bool) -> Self {
        Self::make(what, total, show && total > 0, show)
    }

    /// A bar named by the computation's own stages, appearing at the first.
    #[must_use]
    pub fn deferred(show: bool) -> Self {
        Self::make("", 0, false, show)
    }

    fn make(what: &str, total: u64, draw: bool, show: bool) -> Self {
        let terminal = std::io::stderr().is_terminal();
        let bar = ProgressBar::with_draw_target(Some(total), ProgressDrawTarget::hidden());
        if let Ok(s) = ProgressStyle::with_template(TEMPLATE) {
            bar.set_style(s);
        }
        bar.set_message(what.to_string());
        if draw && terminal {
            bar.set_draw_target(ProgressDrawTarget::stderr());
        }
        Self { bar, label: what.to_string(), shown: show && terminal, cancel: AtomicBool::new(false) }
    }

    /// Asks the computation to stop (it returns an error at its next check).
    pub fn cancel(&self) {
        self.cancel.store(true, Ordering::Relaxed);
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

    fn cancelled(&self) -> bool {
        self.cancel.load(Ordering::Relaxed)
    }
}

impl Drop for Bar {
    fn drop(&mut self) {
        self.bar.finish_and_clear();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_bar_counts_names_its_stages_and_carries_cancellation() {
        // Off a terminal (as under cargo test) nothing is drawn, but the
        // state is kept.
        let bar = Bar::new("reference", 0, true);
        bar.stage("pixels", 10);
        bar.inc(4);
        assert_eq!((bar.bar.position(), bar.bar.length()), (4, Some(10)));
        assert_eq!(bar.bar.message(), "reference: pixels");
        let deferred = Bar::deferred(true);
        deferred.stage("points", 3);
        assert_eq!(deferred.bar.message(), "points");
        assert!(!bar.cancelled());
        bar.cancel();
        assert!(bar.cancelled());
    }
}
