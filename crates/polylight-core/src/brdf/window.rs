//! A non-negative order-n reconstruction of the cosine-weighted BRDF (ours;
//! `docs/method.md` §4.5).
//!
//! The view step dots the exact SH vector of the visible light `χ` with the
//! BRDF table truncated to `n` bands, which is `∫ (P_n F_t)(ω) χ(ω) dω`:
//! where the truncation `P_n F_t` of `F_t = f_r cos θi` is negative, a light
//! there gets negative radiance, clamped to zero per channel. At low order
//! a sharp lobe rings (Gibbs): for the fruitwood stand-in at n = 4 the
//! grazing-view lobes go negative 70°–100° from the mirror direction, and the
//! clamp draws dark, tinted contours of θo (`docs/results.md` §
//! low-order-ringing).
//!
//! [`non_negative_window`] makes each view bin's reconstruction non-negative
//! over the upper hemisphere (to [`NEGATIVE_TOLERANCE`] of its peak) with the
//! weakest Hann window that does it (Sloan 2008 in `docs/references.md`): band `l` is scaled by
//! `h_l(s) = ½ (1 + cos(π s l / n))` for `s l < n`, else 0, with the strength
//! `s ∈ [0, n]` found by bisection (`s = 1`: the Hann window of width `n`;
//! `s = n`: band 0 alone, a constant ≥ 0, so a strength always exists). A bin whose truncation is already non-negative keeps its
//! coefficients bit for bit (`s = 0`), so only ringing bins change, and then
//! `∫ P_n F_t · χ ≥ −tolerance` for every light: no more negative radiance
//! to clamp.

use super::Rgb;
use super::sh_projection::BrdfShTable;
use polylight_math::sh::{ShEvaluator, legendre_index};
use rayon::prelude::*;
use std::f64::consts::{FRAC_PI_2, PI};

/// How negative a bin's reconstruction may be, relative to its largest
/// value over the upper hemisphere, before it is windowed: 1 %. A light
/// wholly inside such a lobe gets at most 1 % of the peak's radiance wrong,
/// well below what the truncation itself costs at the orders it happens.
pub const NEGATIVE_TOLERANCE: f64 = 0.01;

/// Directions in θi of the hemisphere grid the reconstruction is checked on
/// (cell centres, uniform in θi on `[0, π/2]`).
const GRID_THETA: usize = 32;

/// Directions in φi (cell centres on `[0, π]`; the table is even in φ).
const GRID_PHI: usize = 32;

/// Bisection steps of the strength `s` on `[0, n]`.
const BISECTION_STEPS: usize = 16;

/// The Hann factor of band `l` at strength `s` for order `order`.
#[must_use]
pub fn hann(l: usize, order: usize, s: f64) -> f64 {
    let x = s * l as f64 / order as f64;
    if x < 1.0 { 0.5 * (1.0 + (PI * x).cos()) } else { 0.0 }
}

/// `table` with each view bin's first `order` bands windowed as weakly as
/// keeps their reconstruction non-negative over the upper hemisphere (module
/// docs), and the strength chosen per bin (0: unchanged). Bands from `order`
/// on are unchanged (the view step reads only the first `order`).
///
/// # Panics
/// If `order` is 0 or above the table's order.
#[must_use]
pub fn non_negative_window(table: &BrdfShTable, order: usize) -> (BrdfShTable, Vec<f64>) {
    assert!((1..=table.order()).contains(&order), "order {order} outside 1..={}", table.order());
    let basis = grid_basis(order);
    let stored = table.settings().stored_per_bin();
    let per_bin: Vec<(Vec<Rgb>, f64)> = (0..table.bins())
        .into_par_iter()
        .map(|t| {
            let f = table.bin_coeffs_m_nonneg(t);
            let bands = band_values(f, order, &basis);
            let s = strength(&bands, order);
            let mut out = f.to_vec();
            if s > 0.0 {
                for l in 0..order {
                    let h = hann(l, order, s);
                    for m in 0..=l {
                        out[legendre_index(l, m)] = f[legendre_index(l, m)].map(|c| c * h);
                    }
                }
            }
            debug_assert_eq!(out.len(), stored);
            (out, s)
        })
        .collect();
    let strengths = per_bin.iter().map(|(_, s)| *s).collect();
    let coeffs = per_bin.into_iter().flat_map(|(c, _)| c).collect();
    let windowed = BrdfShTable::from_coeffs(table.settings(), coeffs).expect("same layout as the table");
    (windowed, strengths)
}

/// `Y_{l,m≥0}` at every grid direction, `[direction][legendre_index(l, m)]`.
fn grid_basis(order: usize) -> Vec<Vec<f64>> {
    let e = ShEvaluator::new(order);
    let mut full = vec![0.0; order * order];
    let mut scratch = vec![0.0; legendre_index(order, 0)];
    let mut out = Vec::with_capacity(GRID_THETA * GRID_PHI);
    for a in 0..GRID_THETA {
        let theta = (a as f64 + 0.5) * FRAC_PI_2 / GRID_THETA as f64;
        for b in 0..GRID_PHI {
            let phi = (b as f64 + 0.5) * PI / GRID_PHI as f64;
            let d = glam::DVec3::new(theta.sin() * phi.cos(), theta.sin() * phi.sin(), theta.cos());
            e.eval(d, &mut full, &mut scratch);
            let mut tri = vec![0.0; legendre_index(order, 0)];
            for l in 0..order {
                for m in 0..=l {
                    tri[legendre_index(l, m)] = full[l * l + l + m];
                }
            }
            out.push(tri);
        }
    }
    out
}

/// Per grid direction and band, `Σ_m f_{l,m} Y_{l,m}` (RGB):
/// `[direction][l]`.
fn band_values(f: &[Rgb], order: usize, basis: &[Vec<f64>]) -> Vec<Vec<Rgb>> {
    basis
        .iter()
        .map(|y| {
            (0..order)
                .map(|l| {
                    let mut acc = [0.0; 3];
                    for m in 0..=l {
                        let k = legendre_index(l, m);
                        for c in 0..3 {
                            acc[c] += f[k][c] * y[k];
                        }
                    }
                    acc
                })
                .collect()
        })
        .collect()
}

/// Whether the reconstruction at strength `s` is non-negative to the
/// tolerance, in every channel.
fn acceptable(bands: &[Vec<Rgb>], order: usize, s: f64) -> bool {
    let h: Vec<f64> = (0..order).map(|l| hann(l, order, s)).collect();
    let (mut lo, mut hi) = ([f64::INFINITY; 3], [0.0f64; 3]);
    for dir in bands {
        let mut v = [0.0; 3];
        for (b, hl) in dir.iter().zip(&h) {
            for c in 0..3 {
                v[c] += hl * b[c];
            }
        }
        for c in 0..3 {
            lo[c] = lo[c].min(v[c]);
            hi[c] = hi[c].max(v[c]);
        }
    }
    (0..3).all(|c| lo[c] >= -NEGATIVE_TOLERANCE * hi[c])
}

/// The weakest strength that passes [`acceptable`] (0 when the truncation
/// itself does; `n`, band 0 alone, when nothing weaker does).
fn strength(bands: &[Vec<Rgb>], order: usize) -> f64 {
    if acceptable(bands, order, 0.0) {
        return 0.0;
    }
    let (mut lo, mut hi) = (0.0, order as f64);
    for _ in 0..BISECTION_STEPS {
        let mid = 0.5 * (lo + hi);
        if acceptable(bands, order, mid) { hi = mid } else { lo = mid }
    }
    hi
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::brdf::sh_projection::ProjectionSettings;
    use crate::brdf::{Lambert, NganFit};
    use crate::progress::NoProgress;

    fn settings() -> ProjectionSettings {
        ProjectionSettings { order: 8, bins: 18, n_theta: 64, n_phi: 128 }
    }

    /// The minimum over a finer grid than the window's, relative to the
    /// maximum, worst channel.
    fn worst_negative(table: &BrdfShTable, t: usize, order: usize) -> f64 {
        let mut worst = 0.0f64;
        let (mut lo, mut hi) = ([f64::INFINITY; 3], [0.0f64; 3]);
        for a in 0..48 {
            let theta = (a as f64 + 0.25) * FRAC_PI_2 / 48.0;
            for b in 0..48 {
                let phi = (b as f64 + 0.75) * PI / 48.0;
                let d = glam::DVec3::new(theta.sin() * phi.cos(), theta.sin() * phi.sin(), theta.cos());
                let v = table.reconstruct(t, order, d);
                for c in 0..3 {
                    lo[c] = lo[c].min(v[c]);
                    hi[c] = hi[c].max(v[c]);
                }
            }
        }
        for c in 0..3 {
            worst = worst.max(-lo[c] / hi[c]);
        }
        worst
    }

    /// Lambert's clamped cosine is non-negative at every order here: the
    /// window leaves its table bit for bit. The fruitwood stand-in rings at
    /// n = 4 in grazing bins: those are windowed, every bin then stays
    /// non-negative (checked on a different, finer grid, to twice the
    /// tolerance), and the bins that did not ring keep their bits.
    #[test]
    fn only_ringing_bins_are_windowed_and_then_stay_non_negative() {
        let lambert = BrdfShTable::project(&Lambert { albedo: [0.8; 3] }, settings(), &NoProgress).unwrap();
        for order in [2, 4, 8] {
            let (w, s) = non_negative_window(&lambert, order);
            assert!(s.iter().all(|&s| s == 0.0), "order {order}: {s:?}");
            assert_eq!(w, lambert);
        }
        let wood = BrdfShTable::project(&NganFit::fruitwood_241(), settings(), &NoProgress).unwrap();
        let (w, s) = non_negative_window(&wood, 4);
        let ringing: Vec<usize> =
            (0..wood.bins()).filter(|&t| worst_negative(&wood, t, 4) > NEGATIVE_TOLERANCE).collect();
        assert!(!ringing.is_empty(), "the stand-in rings at n = 4");
        for t in 0..wood.bins() {
            let after = worst_negative(&w, t, 4);
            assert!(after <= 2.0 * NEGATIVE_TOLERANCE, "bin {t}: {after}");
            if s[t] == 0.0 {
                assert_eq!(w.bin_coeffs_m_nonneg(t), wood.bin_coeffs_m_nonneg(t));
            }
        }
        assert!(ringing.iter().all(|&t| s[t] > 0.0), "every ringing bin is windowed: {s:?}");
        // Band 0 (the integral of F_t) is never changed: the window keeps
        // the light's total through a uniform light.
        for t in 0..wood.bins() {
            assert_eq!(w.bin_coeffs_m_nonneg(t)[0], wood.bin_coeffs_m_nonneg(t)[0]);
        }
    }
}
