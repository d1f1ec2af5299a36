//! SH tables of the cosine-weighted BRDF for discretised view directions
//! (paper eqs. 3–4; `docs/method.md` §4).
//!
//! For view bin `t` (`θo^t = (t + ½) · 90° / N_t`, `ωo = (sin θo, 0, cos θo)`
//! in the view-aligned frame) and `F_t(ωi) = f_r(ωo, ωi) · max(0, cos θi)`:
//!
//! ```text
//! f_{t,(l,m)} = ∫_{H²} F_t(ωi) Y_{l,m}(ωi) dωi                                  (eq. 4)
//! θ_a = (π/4)(1 + x_a),  W_a = (π/4) w_a sin θ_a       (N_θ-point Gauss–Legendre in θ on [0, π/2])
//! φ_b = (b + ½) π / N_φ                                 (midpoint rule on [0, π])
//! G_m(θ_a) = (2π/N_φ) Σ_b F_t(θ_a, φ_b) cos(m φ_b)
//! f_{t,(l,0)} = Σ_a W_a P̄_l^0(cos θ_a) G_0(θ_a),   f_{t,(l,m>0)} = Σ_a W_a √2 P̄_l^m(cos θ_a) G_m(θ_a)
//! ```
//!
//! Isotropy and reciprocity make `F_t` even in φ, so the `m < 0` (sine)
//! coefficients vanish and only `m ≥ 0` is stored (`n(n+1)/2` per channel,
//! triangular index [`legendre_index`]). The rule is Gauss–Legendre in θ, not
//! in cos θ: on the hemisphere odd-m terms carry `sin θ = √(1−μ²)`, which a
//! μ-rule integrates only algebraically (`docs/method.md` §4.2).
//!
//! **Interpolation in θo**:
//! linear between neighbouring bin centres; clamped to the first / last bin
//! outside `[θo^0, θo^{N_t−1}]` (with the default 90 bins, `[0.5°, 89.5°]`,
//! where MERL data is unreliable anyway; `docs/method.md` §4.4).
//!
//! **Determinism.** Bins are computed in parallel (rayon), each by a fixed
//! sequential loop into its own output, so results are bit-identical for any
//! thread count.

use super::{Brdf, Rgb};
use crate::progress::Progress;
use glam::DVec3;
use polylight_math::quadrature::gauss_legendre;
use polylight_math::sh::{MAX_ORDER, ShEvaluator, legendre_index};
use rayon::prelude::*;
use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI, SQRT_2};

/// Quadrature and discretisation settings of a projection (`docs/method.md` §4.1–§4.2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProjectionSettings {
    /// SH order `n` (bands `0 … n−1`), `1 ≤ n ≤ MAX_ORDER`.
    pub order: usize,
    /// View bins `N_t` over θo ∈ [0°, 90°].
    pub bins: usize,
    /// Gauss–Legendre nodes in θi.
    pub n_theta: usize,
    /// Midpoint nodes in φi on [0, π].
    pub n_phi: usize,
}

impl Default for ProjectionSettings {
    /// `n = 16`, `N_t = 90`, `N_θ = 256`, `N_φ = 512` (`docs/method.md` §4.2).
    fn default() -> Self {
        Self { order: 16, bins: 90, n_theta: 256, n_phi: 512 }
    }
}

/// Invalid [`ProjectionSettings`].
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ProjectionError {
    /// Order outside `1 ..= MAX_ORDER`.
    #[error("SH order must be between 1 and {MAX_ORDER}, got {0}")]
    Order(usize),
    /// A zero count.
    #[error("{what} must be at least 1")]
    Zero {
        /// Which setting.
        what: &'static str,
    },
}

impl ProjectionSettings {
    /// Checks the ranges.
    ///
    /// # Errors
    /// See [`ProjectionError`].
    pub fn validate(&self) -> Result<(), ProjectionError> {
        if !(1..=MAX_ORDER).contains(&self.order) {
            return Err(ProjectionError::Order(self.order));
        }
        for (what, v) in [("bins", self.bins), ("n_theta", self.n_theta), ("n_phi", self.n_phi)] {
            if v == 0 {
                return Err(ProjectionError::Zero { what });
            }
        }
        Ok(())
    }

    /// θo of bin `t` in radians: `(t + ½) · (π/2) / N_t`.
    #[must_use]
    pub fn theta_o(&self, t: usize) -> f64 {
        (t as f64 + 0.5) * FRAC_PI_2 / self.bins as f64
    }

    /// Coefficients per channel per bin stored (`m ≥ 0`): `n(n+1)/2`.
    #[must_use]
    pub fn stored_per_bin(&self) -> usize {
        legendre_index(self.order, 0)
    }
}

/// The projected table: `f_{t,(l,m≥0)}` (RGB) per view bin (see the module
/// docs).
#[derive(Debug, Clone, PartialEq)]
pub struct BrdfShTable {
    settings: ProjectionSettings,
    /// `[bin][legendre_index(l, m)]`, RGB.
    coeffs: Vec<Rgb>,
}

impl BrdfShTable {
    /// Projects `brdf` (eq. 4, quadrature of `docs/method.md` §4.2). Reports one progress unit per bin.
    ///
    /// # Errors
    /// Invalid settings.
    pub fn project(
        brdf: &dyn Brdf,
        settings: ProjectionSettings,
        progress: &dyn Progress,
    ) -> Result<Self, ProjectionError> {
        settings.validate()?;
        let s = settings;
        let (x, w) = gauss_legendre(s.n_theta);
        let thetas: Vec<f64> = x.iter().map(|x| FRAC_PI_4 * (1.0 + x)).collect();
        let weights_a: Vec<f64> = thetas.iter().zip(&w).map(|(th, w)| FRAC_PI_4 * w * th.sin()).collect();
        let dphi = PI / s.n_phi as f64;
        let phis: Vec<f64> = (0..s.n_phi).map(|b| (b as f64 + 0.5) * dphi).collect();
        // cos(m φ_b), [b][m].
        let n = s.order;
        let mut cos_m = vec![0.0; s.n_phi * n];
        for (b, ph) in phis.iter().enumerate() {
            for m in 0..n {
                cos_m[b * n + m] = (m as f64 * ph).cos();
            }
        }
        let eval = ShEvaluator::new(n);
        let tri = s.stored_per_bin();
        let mut legendre = vec![0.0; s.n_theta * tri];
        for (a, th) in thetas.iter().enumerate() {
            eval.legendre(th.cos(), &mut legendre[a * tri..(a + 1) * tri]);
        }
        let mut coeffs = vec![[0.0; 3]; s.bins * tri];
        coeffs.par_chunks_mut(tri).enumerate().for_each(|(t, out)| {
            let theta_o = s.theta_o(t);
            let wo = DVec3::new(theta_o.sin(), 0.0, theta_o.cos());
            let mut g = vec![[0.0f64; 3]; n];
            for (a, th) in thetas.iter().enumerate() {
                let (st, ct) = th.sin_cos();
                g.iter_mut().for_each(|v| *v = [0.0; 3]);
                for (b, ph) in phis.iter().enumerate() {
                    let wi = DVec3::new(st * ph.cos(), st * ph.sin(), ct);
                    let f = brdf.eval(wo, wi);
                    let fc = [f[0] * ct, f[1] * ct, f[2] * ct];
                    let cm = &cos_m[b * n..(b + 1) * n];
                    for m in 0..n {
                        for c in 0..3 {
                            g[m][c] += fc[c] * cm[m];
                        }
                    }
                }
                let wa = weights_a[a] * 2.0 * dphi;
                let p = &legendre[a * tri..(a + 1) * tri];
                for l in 0..n {
                    for m in 0..=l {
                        let idx = legendre_index(l, m);
                        let y = if m == 0 { p[idx] } else { SQRT_2 * p[idx] };
                        for c in 0..3 {
                            out[idx][c] += wa * y * g[m][c];
                        }
                    }
                }
            }
            progress.inc(1);
        });
        Ok(Self::from_coeffs(settings, coeffs).expect("sizes match"))
    }

    /// A table from stored coefficients `[bin][legendre_index(l,m)]` (RGB),
    /// e.g. read from a cache. `None` if the settings are invalid or the
    /// length does not match.
    #[must_use]
    pub fn from_coeffs(settings: ProjectionSettings, coeffs: Vec<Rgb>) -> Option<Self> {
        settings.validate().ok()?;
        if coeffs.len() != settings.bins * settings.stored_per_bin() {
            return None;
        }
        Some(Self { settings, coeffs })
    }

    /// The settings the table was made with.
    #[must_use]
    pub fn settings(&self) -> ProjectionSettings {
        self.settings
    }

    /// SH order `n`.
    #[must_use]
    pub fn order(&self) -> usize {
        self.settings.order
    }

    /// Number of view bins.
    #[must_use]
    pub fn bins(&self) -> usize {
        self.settings.bins
    }

    /// θo of every bin centre, radians.
    #[must_use]
    pub fn theta_o_bins(&self) -> Vec<f64> {
        (0..self.bins()).map(|t| self.settings.theta_o(t)).collect()
    }

    /// All stored coefficients, `[bin][legendre_index(l, m)]` (m ≥ 0).
    #[must_use]
    pub fn stored_coeffs(&self) -> &[Rgb] {
        &self.coeffs
    }

    /// Bin `t`'s coefficients for `m ≥ 0`, triangular index `legendre_index(l, m)`.
    ///
    /// # Panics
    /// If `t ≥ bins`.
    #[must_use]
    pub fn bin_coeffs_m_nonneg(&self, t: usize) -> &[Rgb] {
        let tri = self.settings.stored_per_bin();
        &self.coeffs[t * tri..(t + 1) * tri]
    }

    /// Bin `t`'s full `n²` coefficients, index `k = l² + l + m`, zeros for `m < 0`.
    ///
    /// # Panics
    /// If `t ≥ bins`.
    #[must_use]
    pub fn bin_coeffs_full(&self, t: usize) -> Vec<Rgb> {
        expand_full(self.order(), self.bin_coeffs_m_nonneg(t))
    }

    /// Neighbouring bins and the weight of the upper one for θo (radians):
    /// linear between bin centres, clamped outside them.
    #[must_use]
    pub fn interpolation(&self, theta_o: f64) -> (usize, usize, f64) {
        let nt = self.bins();
        let x = theta_o / (FRAC_PI_2 / nt as f64) - 0.5;
        // NaN θo falls to the first bin too.
        if x.is_nan() || x <= 0.0 {
            return (0, 0, 0.0);
        }
        if x >= (nt - 1) as f64 {
            return (nt - 1, nt - 1, 0.0);
        }
        let t0 = x.floor() as usize;
        (t0, t0 + 1, x - t0 as f64)
    }

    /// Interpolated full `n²` coefficients at θo (radians), zeros for `m < 0`.
    #[must_use]
    pub fn coeffs_at(&self, theta_o: f64) -> Vec<Rgb> {
        let (t0, t1, u) = self.interpolation(theta_o);
        let a = self.bin_coeffs_m_nonneg(t0);
        let b = self.bin_coeffs_m_nonneg(t1);
        let mixed: Vec<Rgb> = a.iter().zip(b).map(|(a, b)| [0, 1, 2].map(|c| (1.0 - u) * a[c] + u * b[c])).collect();
        expand_full(self.order(), &mixed)
    }

    /// The SH reconstruction `Σ_k f_{t,k} Y_k(ωi)` of `f_r cos θi` for bin `t`,
    /// truncated to the first `order ≤ n` bands.
    #[must_use]
    pub fn reconstruct(&self, t: usize, order: usize, wi: DVec3) -> Rgb {
        let order = order.min(self.order());
        let y = polylight_math::sh::eval_basis(order, wi);
        let f = self.bin_coeffs_m_nonneg(t);
        let mut acc = [0.0; 3];
        for l in 0..order {
            for m in 0..=l {
                let v = f[legendre_index(l, m)];
                let yk = y[l * l + l + m];
                for c in 0..3 {
                    acc[c] += v[c] * yk;
                }
            }
        }
        acc
    }
}

/// `m ≥ 0` triangular coefficients → full `n²` layout with zeros for `m < 0`.
fn expand_full(order: usize, tri: &[Rgb]) -> Vec<Rgb> {
    let mut full = vec![[0.0; 3]; order * order];
    for l in 0..order {
        for m in 0..=l {
            full[l * l + l + m] = tri[legendre_index(l, m)];
        }
    }
    full
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::brdf::{Fresnel, Ggx, Lambert, MerlLookup, MerlTable, NganFit};
    use crate::progress::NoProgress;

    /// The θ-rule is spectrally accurate for the smooth Lambert integrand;
    /// we require 1e-10.
    const LAMBERT_TOLERANCE: f64 = 1e-10;

    /// `∫_0^1 x P_l(x) dx` in closed form: 1/2, 1/3, 0 for odd l ≥ 3, and
    /// `(−1)^{l/2−1} (l−2)! / (2^l (l/2−1)! (l/2+1)!)` for even l ≥ 2
    /// (from Rodrigues' formula by two integrations by parts).
    fn half_moment(l: usize) -> f64 {
        match l {
            0 => 0.5,
            1 => 1.0 / 3.0,
            _ if l % 2 == 1 => 0.0,
            _ => {
                let fact = |n: usize| (1..=n).map(|i| i as f64).product::<f64>();
                let h = l / 2;
                let sign = if (h - 1).is_multiple_of(2) { 1.0 } else { -1.0 };
                sign * fact(l - 2) / (2f64.powi(l as i32) * fact(h - 1) * fact(h + 1))
            }
        }
    }

    /// Zonal coefficient of `max(0, z)`: `2π K_l ∫_0^1 x P_l(x) dx`.
    fn clamped_cosine_zh(l: usize) -> f64 {
        let k = ((2 * l + 1) as f64 / (4.0 * PI)).sqrt();
        2.0 * PI * k * half_moment(l)
    }

    fn small(order: usize) -> ProjectionSettings {
        ProjectionSettings { order, bins: 6, n_theta: 64, n_phi: 64 }
    }

    #[test]
    fn clamped_cosine_formula_matches_spec_values() {
        let sp = PI.sqrt();
        let spec = [
            (0, sp / 2.0),
            (1, (PI / 3.0).sqrt()),
            (2, (5.0 * PI).sqrt() / 8.0),
            (3, 0.0),
            (4, -sp / 16.0),
            (6, (13.0 * PI).sqrt() / 128.0),
        ];
        for (l, v) in spec {
            assert!((clamped_cosine_zh(l) - v).abs() < 1e-15, "l={l}");
        }
    }

    #[test]
    fn lambert_projection_equals_clamped_cosine_zh() {
        let albedo = [0.3, 0.6, 0.9];
        let s = ProjectionSettings { order: 20, ..small(20) };
        let t = BrdfShTable::project(&Lambert { albedo }, s, &NoProgress).unwrap();
        for bin in 0..t.bins() {
            let f = t.bin_coeffs_full(bin);
            for l in 0..20 {
                for m in -(l as i32)..=(l as i32) {
                    let k = l * l + l;
                    let got = f[(k as i32 + m) as usize];
                    for c in 0..3 {
                        let expect = if m == 0 { albedo[c] / PI * clamped_cosine_zh(l) } else { 0.0 };
                        assert!(
                            (got[c] - expect).abs() < LAMBERT_TOLERANCE,
                            "bin {bin} l={l} m={m}: {} vs {expect}",
                            got[c]
                        );
                    }
                }
            }
        }
    }

    /// `∫ (F − F_n)²` over the hemisphere (and over the sphere, where F = 0
    /// below) by an independent rule: midpoint in μ = cos θ × midpoint in φ
    /// over the full circle.
    fn l2_errors(t: &BrdfShTable, brdf: &dyn Brdf, bin: usize, order: usize) -> (f64, f64) {
        let (nm, np) = (200, 200);
        let theta_o = t.settings().theta_o(bin);
        let wo = DVec3::new(theta_o.sin(), 0.0, theta_o.cos());
        let (mut hemi, mut lower) = (0.0, 0.0);
        for a in 0..2 * nm {
            let mu = -1.0 + (a as f64 + 0.5) / nm as f64;
            let s = (1.0 - mu * mu).sqrt();
            for b in 0..np {
                let ph = (b as f64 + 0.5) * 2.0 * PI / np as f64;
                let wi = DVec3::new(s * ph.cos(), s * ph.sin(), mu);
                let r = t.reconstruct(bin, order, wi)[0];
                let f = if mu > 0.0 { brdf.eval(wo, wi)[0] * mu } else { 0.0 };
                let d = (f - r) * (f - r) / nm as f64 * 2.0 * PI / np as f64;
                if mu > 0.0 {
                    hemi += d;
                } else {
                    lower += d;
                }
            }
        }
        (hemi.sqrt(), (hemi + lower).sqrt())
    }

    #[test]
    fn reconstruction_error_decreases_with_order() {
        let brdf = Ggx { alpha: 0.35, fresnel: Fresnel::Schlick { f0: [0.8; 3] } };
        let s = ProjectionSettings { order: 16, bins: 3, n_theta: 96, n_phi: 96 };
        let t = BrdfShTable::project(&brdf, s, &NoProgress).unwrap();
        for bin in 0..3 {
            let errs: Vec<(f64, f64)> = [2, 4, 8, 16].iter().map(|&n| l2_errors(&t, &brdf, bin, n)).collect();
            for w in errs.windows(2) {
                assert!(w[1].0 < w[0].0, "bin {bin} hemisphere: {errs:?}");
                assert!(w[1].1 < w[0].1, "bin {bin} sphere: {errs:?}");
            }
            assert!(errs[3].1 < 0.5 * errs[0].1, "{errs:?}");
        }
    }

    /// Projection of a tabulated (MERL-layout) BRDF converges as the grid is
    /// refined, measured as the coefficient distance to a 4× denser
    /// reference. With the trilinear lookup (continuous integrand) the
    /// distance shrinks with every doubling; with the nearest lookup the
    /// integrand is piecewise constant, so the error oscillates while its
    /// envelope shrinks (≈ first order): the finest grid must be much closer
    /// than the coarse ones.
    #[test]
    fn projection_converges_with_quadrature_density() {
        let base = MerlTable::tabulate(&NganFit::fruitwood_241(), MerlLookup::Nearest);
        for lookup in [MerlLookup::Trilinear, MerlLookup::Nearest] {
            let table = base.clone().with_lookup(lookup);
            let proj = |nt: usize, np: usize| {
                BrdfShTable::project(
                    &table,
                    ProjectionSettings { order: 8, bins: 2, n_theta: nt, n_phi: np },
                    &NoProgress,
                )
                .unwrap()
            };
            let reference = proj(1024, 2048);
            let dist = |t: &BrdfShTable| {
                t.stored_coeffs()
                    .iter()
                    .zip(reference.stored_coeffs())
                    .map(|(a, b)| (0..3).map(|c| (a[c] - b[c]).powi(2)).sum::<f64>())
                    .sum::<f64>()
                    .sqrt()
            };
            let d: Vec<f64> = [(16, 32), (32, 64), (64, 128), (128, 256), (256, 512)]
                .iter()
                .map(|&(a, b)| dist(&proj(a, b)))
                .collect();
            eprintln!("{lookup:?}: distance to 1024×2048 for 16×32 … 256×512: {d:?}");
            if lookup == MerlLookup::Trilinear {
                for w in d.windows(2) {
                    assert!(w[1] < w[0], "{lookup:?}: {d:?}");
                }
            }
            assert!(d[4] < 0.25 * d[0].min(d[1]).min(d[2]), "{lookup:?}: {d:?}");
        }
    }

    #[test]
    fn sine_coefficients_and_thread_count_invariance() {
        let brdf = NganFit::fruitwood_241();
        let s = small(8);
        let one = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap()
            .install(|| BrdfShTable::project(&brdf, s, &NoProgress).unwrap());
        let three = rayon::ThreadPoolBuilder::new()
            .num_threads(3)
            .build()
            .unwrap()
            .install(|| BrdfShTable::project(&brdf, s, &NoProgress).unwrap());
        assert_eq!(one, three);
        // m < 0 coefficients vanish for an isotropic BRDF: check by a direct
        // full-circle quadrature of the sine terms at one bin.
        let wo = DVec3::new(s.theta_o(2).sin(), 0.0, s.theta_o(2).cos());
        let (x, w) = gauss_legendre(64);
        let mut acc = 0.0f64;
        for (xa, wa) in x.iter().zip(&w) {
            let th = FRAC_PI_4 * (1.0 + xa);
            for b in 0..128 {
                let ph = (b as f64 + 0.5) * 2.0 * PI / 128.0;
                let wi = DVec3::new(th.sin() * ph.cos(), th.sin() * ph.sin(), th.cos());
                let y = polylight_math::sh::eval_basis(4, wi);
                acc += FRAC_PI_4 * wa * th.sin() * 2.0 * PI / 128.0
                    * brdf.eval(wo, wi)[0]
                    * th.cos()
                    * y[polylight_math::sh::index(3, -2)];
            }
        }
        assert!(acc.abs() < 1e-12, "{acc}");
    }

    #[test]
    fn interpolation_is_linear_between_centres_and_clamped() {
        let t = BrdfShTable::project(&NganFit::fruitwood_241(), small(4), &NoProgress).unwrap();
        let s = t.settings();
        assert_eq!(t.coeffs_at(0.0), t.bin_coeffs_full(0));
        assert_eq!(t.coeffs_at(FRAC_PI_2), t.bin_coeffs_full(5));
        assert_eq!(t.coeffs_at(s.theta_o(3)), t.bin_coeffs_full(3));
        let mid = 0.5 * (s.theta_o(1) + s.theta_o(2));
        let (a, b, m) = (t.bin_coeffs_full(1), t.bin_coeffs_full(2), t.coeffs_at(mid));
        for k in 0..16 {
            for c in 0..3 {
                assert!((m[k][c] - 0.5 * (a[k][c] + b[k][c])).abs() < 1e-15);
            }
        }
    }

    #[test]
    fn bad_settings_are_rejected() {
        let l = Lambert { albedo: [1.0; 3] };
        for s in [
            ProjectionSettings { order: 0, ..small(1) },
            ProjectionSettings { order: MAX_ORDER + 1, ..small(1) },
            ProjectionSettings { bins: 0, ..small(2) },
            ProjectionSettings { n_phi: 0, ..small(2) },
        ] {
            assert!(BrdfShTable::project(&l, s, &NoProgress).is_err());
        }
    }
}
