//! Long computations from Python: a progress bar on a terminal, and Ctrl-C.
//!
//! [`Bar`] is the CLI's adapter too (`polylight_term`): an `indicatif` bar on
//! stderr when stderr is a terminal and progress is wanted, nothing
//! otherwise, with a cancellation flag that the engine polls
//! (`Progress::cancelled`).
//!
//! [`run`] runs a computation on a [`ThreadPool`] with the GIL released. The
//! calling (Python) thread waits for it and meanwhile checks for Python
//! signals: on Ctrl-C it raises the flag (the precomputation stops at its
//! next chunk of points) and re-raises `KeyboardInterrupt` once the
//! computation has returned.

use pyo3::prelude::*;
use rayon::ThreadPool;
use std::sync::{Mutex, PoisonError};
use std::time::Duration;

/// How often the waiting thread checks for Python signals (Ctrl-C). Short
/// enough to feel immediate; the computation itself never waits for it.
pub const SIGNAL_POLL: Duration = Duration::from_millis(50);

/// The shared terminal bar (with its cancellation flag).
pub use polylight_term::Bar;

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
