//! Long computations from Python: a progress bar on a terminal, and Ctrl-C.
//!
//! [`Bar`] is the CLI's adapter (`polylight` crate, `progress.rs`): an
//! `indicatif` bar on stderr when stderr is a terminal and progress is
//! wanted, nothing otherwise. It also carries a cancellation flag that the
//! engine polls ([`Progress::cancelled`]).
//!
//! [`run`] runs a computation on a [`ThreadPool`] with the GIL released. The
//! calling (Python) thread waits for it and meanwhile checks for Python
//! signals: on Ctrl-C it raises the flag (the precomputation stops at its
//! next chunk of points) and re-raises `KeyboardInterrupt` once the
//! computation has returned.

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use polylight_core::progress::Progress;
use pyo3::prelude::*;
use rayon::ThreadPool;
use std::io::IsTerminal;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Mutex, PoisonError};
use std::time::Duration;

/// How often the waiting thread checks for Python signals (Ctrl-C). Short
/// enough to feel immediate; the computation itself never waits for it.
pub const SIGNAL_POLL: Duration = Duration::from_millis(50);

/// A progress bar on stderr when it is a terminal (and `show` is on),
/// otherwise a sink; and a cancellation flag. A [`Self::deferred`] bar
/// appears at the computation's first [`Progress::stage`]. The bar clears
/// itself when dropped.
#[derive(Debug)]
pub struct Bar {
    bar: ProgressBar,
    /// The shell's name for the computation; stages are named after it.
    label: String,
    /// Drawn once a stage gives it a length.
    shown: bool,
    cancel: AtomicBool,
}

impl Bar {
    /// A bar for `total` units of `what` (0: unknown total).
    #[must_use]
    pub fn new(what: &str, total: u64, show: bool) -> Self {
        Self::make(what, total, show, show)
    }

    /// A bar that appears at the computation's first stage.
    #[must_use]
    pub fn deferred(show: bool) -> Self {
        Self::make("", 0, false, show)
    }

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
        Self { bar, label: what.to_string(), shown: shown && terminal, cancel: AtomicBool::new(false) }
    }

    /// Asks the computation to stop.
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

/// Runs `f` on `pool` with the GIL released, and returns its result — or,
/// if a Python signal handler raised meanwhile (Ctrl-C: `KeyboardInterrupt`),
/// that exception, after calling `bar.cancel()` and letting `f` return.
///
/// # Errors
/// The exception of a Python signal handler.
pub fn run<T: Send>(py: Python<'_>, pool: &ThreadPool, bar: &Bar, f: impl FnOnce() -> T + Send) -> PyResult<T> {
    run_on(py, bar, move || pool.install(f))
}

/// Runs `work` on a helper thread with the GIL released while the calling
/// thread checks for Python signals ([`run`]).
fn run_on<T: Send>(py: Python<'_>, bar: &Bar, work: impl FnOnce() -> T + Send) -> PyResult<T> {
    py.detach(|| {
        std::thread::scope(|s| {
            let waiter = std::thread::current();
            let worker = s.spawn(move || {
                let out = work();
                waiter.unpark();
                out
            });
            let mut interrupt = None;
            while !worker.is_finished() {
                std::thread::park_timeout(SIGNAL_POLL);
                if interrupt.is_none()
                    && let Err(e) = Python::attach(|py| py.check_signals())
                {
                    bar.cancel();
                    interrupt = Some(e);
                }
            }
            let out = worker.join().unwrap_or_else(|panic| std::panic::resume_unwind(panic));
            interrupt.map_or(Ok(out), Err)
        })
    })
}

/// Runs `f` on `pool` with the GIL released (short computations: no signal
/// checks).
pub fn run_quick<T: Send>(py: Python<'_>, pool: &ThreadPool, f: impl FnOnce() -> T + Send) -> T {
    py.detach(|| pool.install(f))
}

/// Locks `state` on the calling thread — never on a pool thread — then runs
/// `f` on it on `pool`.
///
/// Locking inside `pool.install` deadlocks when two Python threads share one
/// pool: a pool thread that waits in a `join` of the first computation (which
/// holds the lock further down that thread's stack) may steal the second
/// call's job, which then blocks on the lock forever. Taken outside, the
/// lock is held by a thread that is no pool worker, and the second call
/// waits there, before its job enters the pool.
fn install_locked<R: Send, T: Send>(pool: &ThreadPool, state: &Mutex<R>, f: impl FnOnce(&mut R) -> T + Send) -> T {
    let mut guard = state.lock().unwrap_or_else(PoisonError::into_inner);
    let r: &mut R = &mut guard;
    pool.install(move || f(r))
}

/// [`run`] on the locked `state` ([`install_locked`]).
///
/// # Errors
/// The exception of a Python signal handler.
pub fn run_locked<R: Send, T: Send>(
    py: Python<'_>,
    pool: &ThreadPool,
    bar: &Bar,
    state: &Mutex<R>,
    f: impl FnOnce(&mut R) -> T + Send,
) -> PyResult<T> {
    run_on(py, bar, move || install_locked(pool, state, f))
}

/// [`run_quick`] on the locked `state` ([`install_locked`]).
pub fn run_quick_locked<R: Send, T: Send>(
    py: Python<'_>,
    pool: &ThreadPool,
    state: &Mutex<R>,
    f: impl FnOnce(&mut R) -> T + Send,
) -> T {
    py.detach(|| install_locked(pool, state, f))
}
