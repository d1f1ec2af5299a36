//! Runtime CPU-feature dispatch for the hot kernels (the zonal recurrence,
//! the lobe-to-SH transform, the Gaunt triple product, the per-pixel view
//! step).
//!
//! Binaries are built for baseline x86-64 (SSE2), so they run on any x86-64
//! CPU. Where the CPU has AVX2 and FMA, the kernels run a second
//! instantiation compiled for them: the same arithmetic on 4-wide registers,
//! with every `a·b + c` of the kernel fused (one rounding instead of two).
//! Kernels are written once, generic over [`Madd`] and `#[inline(always)]`
//! ([`Kernel`]), and [`dispatch`] runs them as [`Separate`] (bit-identical
//! to writing `a * b + c`) or as [`Fused`] inside one
//! `#[target_feature(enable = "avx2,fma")]` wrapper when [`fused_available`]
//! says so — the workspace's only `unsafe` code.
//!
//! Results are therefore reproducible on one machine for any thread count,
//! and may differ in the last bits between machines with and without FMA.
//! Setting the environment variable `POLYLIGHT_PORTABLE` (to anything but
//! `0`) forces the baseline path everywhere, for bit-identical results across
//! x86-64 machines.

use std::sync::OnceLock;

/// `a·b + c`, separately rounded or fused.
pub trait Madd {
    /// `a·b + c`.
    fn madd(a: f64, b: f64, c: f64) -> f64;
}

/// `a * b + c` with two roundings (the baseline instantiation).
#[derive(Debug, Clone, Copy)]
pub struct Separate;

impl Madd for Separate {
    #[inline(always)]
    fn madd(a: f64, b: f64, c: f64) -> f64 {
        a * b + c
    }
}

/// `a.mul_add(b, c)`: one rounding. Only for code compiled with the `fma`
/// target feature (elsewhere it would call the slow software `fma`).
#[derive(Debug, Clone, Copy)]
pub struct Fused;

impl Madd for Fused {
    #[inline(always)]
    fn madd(a: f64, b: f64, c: f64) -> f64 {
        a.mul_add(b, c)
    }
}

/// Whether the AVX2 + FMA instantiations run: detected once per process;
/// `false` on other architectures or when `POLYLIGHT_PORTABLE` is set.
#[must_use]
pub fn fused_available() -> bool {
    static AVAILABLE: OnceLock<bool> = OnceLock::new();
    *AVAILABLE.get_or_init(|| {
        let portable = std::env::var_os("POLYLIGHT_PORTABLE").is_some_and(|v| v != "0");
        !portable && detect()
    })
}

/// A kernel written once for any [`Madd`]; [`dispatch`] runs it.
pub trait Kernel {
    /// What the kernel returns.
    type Output;
    /// The kernel body. Implementations must be `#[inline(always)]`, so that
    /// the fused instantiation is compiled inside [`dispatch`]'s AVX2 + FMA
    /// wrapper.
    fn run<M: Madd>(self) -> Self::Output;
}

/// Runs `kernel` as [`Fused`] compiled for AVX2 + FMA where
/// [`fused_available`], else as [`Separate`] (baseline).
#[inline]
pub fn dispatch<K: Kernel>(kernel: K) -> K::Output {
    #[cfg(target_arch = "x86_64")]
    if fused_available() {
        // SAFETY: the CPU has AVX2 and FMA (detected at run time), the only
        // requirement of a `target_feature` function.
        #[allow(unsafe_code)]
        return unsafe { run_fused(kernel) };
    }
    kernel.run::<Separate>()
}

/// Runs `kernel` as [`Separate`] (the baseline path) regardless of the CPU.
#[inline]
pub fn dispatch_separate<K: Kernel>(kernel: K) -> K::Output {
    kernel.run::<Separate>()
}

/// The AVX2 + FMA instantiation; this module's only unsafe code.
///
/// # Safety
/// The CPU must support AVX2 and FMA.
#[cfg(target_arch = "x86_64")]
#[allow(unsafe_code)]
#[target_feature(enable = "avx2,fma")]
unsafe fn run_fused<K: Kernel>(kernel: K) -> K::Output {
    kernel.run::<Fused>()
}

#[cfg(target_arch = "x86_64")]
fn detect() -> bool {
    std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
}

#[cfg(not(target_arch = "x86_64"))]
fn detect() -> bool {
    false
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn separate_rounds_twice_and_fused_once() {
        // (1 + 2⁻³⁰)² − 1 needs 61 bits: a separate multiply loses 2⁻⁶⁰.
        let a = 1.0 + 2f64.powi(-30);
        let exact_tail = 2f64.powi(-60);
        let sep = Separate::madd(a, a, -1.0);
        let fused = Fused::madd(a, a, -1.0);
        assert_eq!(fused - 2f64.powi(-29), exact_tail);
        assert_eq!(sep - 2f64.powi(-29), 0.0);
    }
}
