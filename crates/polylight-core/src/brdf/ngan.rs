//! The Cook–Torrance model in the form fitted by Ngan, Durand & Matusik,
//! "Experimental Analysis of BRDF Models" (EGSR 2005), used as the built-in
//! stand-in for MERL `fruitwood-241` when no measured file is given.
//!
//! ```text
//! f_r = ρd/π + ρs · F(θd) · D(θh) · G / (4π cos θi cos θo)
//! D(θh) = exp(−tan²θh / m²) / (m² cos⁴θh)                   (Beckmann, Cook & Torrance 1981)
//! G     = min(1, 2 cos θh cos θo / cos θd, 2 cos θh cos θi / cos θd)
//! F     = unpolarised dielectric Fresnel at cos θd = wi·h, index η = (1 + √F0)/(1 − √F0)
//! ```
//!
//! `ρd`, `ρs` are RGB, `F0` and `m` scalars; the fitted values are the
//! `CookTorrance,fruitwood-241` row of `ngan2005_merl_fits_all_models.csv`
//! (shared data; numbers only, no fit errors).
//!
//! **Choice of model.** The table lists seven fitted models but no errors.
//! Ngan et al. report Cook–Torrance, Ashikhmin–Shirley and He as the best
//! fitting models overall; we compared Cook–Torrance and Ashikhmin–Shirley
//! against the NBRDF reconstruction `fruitwood-241.nbrdf.binary.gz` at random
//! MERL samples. Cook–Torrance has the lower cosine-weighted RMS error for
//! θd ≤ 45° (0.0091 vs 0.0125) and θd ≤ 70° (0.026 vs 0.030), the range that
//! matters for rendering, so it is the stand-in.
//!
//! **Normalisation.** The same comparison fixes the constant in front of the
//! specular term: with `1/(4π)` (`D/π` is then the normalised Beckmann
//! distribution and the term is the usual `F D G / (4 cos cos)` microfacet
//! form) the fit reproduces the reconstruction's lobe; with Cook & Torrance's
//! original `1/π` it is ~4× too bright everywhere (log-RMS error 0.35 vs 0.12).
//! The formula is symmetric in `wi`, `wo` (reciprocal).
//!
//! **Colour channels.** The published ρd, ρs reproduce the red channel of the
//! reconstruction but not green and blue: the fit's albedo ratios are
//! R:G:B ≈ 1 : 0.67 : 0.32, the reconstruction's (read with the MERL channel
//! scales 1, 1.15, 1.66 of `docs/method.md` §8.2) 1 : 0.76 : 0.52. Multiplying G and B by 1.15
//! and 1.66 brings the albedo at θo = 15° to within 1.6 %, 3 % and 5 % (R, G,
//! B), so the published values are expressed without the MERL reader's
//! per-channel scale. [`NganFit::channel_scale`] restores it:
//! [`NganFit::fruitwood_241`] uses `MERL_SCALE · 1500 = (1, 1.15, 1.66)` so the
//! stand-in is in the same units as a MERL file read by the reference reader;
//! [`NganFit::fruitwood_241_published`] keeps the table's numbers unchanged.

use super::{Brdf, MERL_SCALE, Rgb};
use glam::DVec3;
use std::f64::consts::PI;

/// Ngan et al.'s Cook–Torrance fit (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NganFit {
    /// Material name the fit belongs to.
    pub material: &'static str,
    /// Diffuse albedo `ρd`.
    pub rho_d: Rgb,
    /// Specular scale `ρs`.
    pub rho_s: Rgb,
    /// Fresnel reflectance at normal incidence.
    pub f0: f64,
    /// Beckmann RMS slope `m`.
    pub m: f64,
    /// Per-channel factor applied to the whole BRDF (see "Colour channels"
    /// in the module docs); `[1, 1, 1]` is the published fit.
    pub channel_scale: Rgb,
}

/// The published Ngan et al. (2005) Cook–Torrance fits built in: rows
/// `CookTorrance,<material>` of the fit table (ρd, ρs, F0, m), chosen to
/// span the looks a renderer is tested with — a wood, metallic paints from
/// broad to fairly sharp, a plastic, a fabric.
pub const PUBLISHED_FITS: [NganFit; 8] = [
    fit("fruitwood-241", [0.0568, 0.0369, 0.0168], [0.305, 0.251, 0.166], 0.0233, 0.0924),
    fit("gold-metallic-paint", [0.0657, 0.0312, 0.00247], [0.231, 0.135, 0.0387], 0.663, 0.241),
    fit("gold-metallic-paint3", [0.0777, 0.056, 0.0282], [0.142, 0.106, 0.0607], 0.629, 0.144),
    fit("gold-paint", [0.176, 0.0848, 0.0187], [0.159, 0.115, 0.0572], 0.409, 0.214),
    fit("blue-metallic-paint", [0.0135, 0.00848, 0.0244], [0.0719, 0.0589, 0.0813], 0.638, 0.231),
    fit("silver-metallic-paint", [0.0652, 0.0579, 0.041], [0.238, 0.2, 0.134], 0.661, 0.195),
    fit("pink-plastic", [0.382, 0.0811, 0.0414], [0.202, 0.136, 0.0959], 0.0282, 0.352),
    fit("red-fabric", [0.18, 0.0178, 0.00292], [0.0825, 0.0184, 0.00871], 0.297, 0.442),
];

const fn fit(material: &'static str, rho_d: Rgb, rho_s: Rgb, f0: f64, m: f64) -> NganFit {
    NganFit { material, rho_d, rho_s, f0, m, channel_scale: [1.0; 3] }
}

impl NganFit {
    /// The published fit of MERL material `name` (`PUBLISHED_FITS`),
    /// unchanged.
    #[must_use]
    pub fn published(name: &str) -> Option<Self> {
        PUBLISHED_FITS.iter().find(|f| f.material == name).copied()
    }

    /// The names of the built-in published fits.
    #[must_use]
    pub fn published_names() -> Vec<&'static str> {
        PUBLISHED_FITS.iter().map(|f| f.material).collect()
    }

    /// This fit in the units of the MERL reference reader: the channel
    /// scale `MERL_SCALE · 1500 = (1, 1.15, 1.66)` the table's values are
    /// expressed without (module docs, "Colour channels"), as a built-in
    /// stand-in for the MERL file.
    #[must_use]
    pub fn in_merl_units(self) -> Self {
        Self { channel_scale: MERL_SCALE.map(|s| s * 1500.0), ..self }
    }

    /// The built-in stand-in for MERL `fruitwood-241`: the published fit
    /// ([`NganFit::fruitwood_241_published`]) in the units of the MERL
    /// reference reader, i.e. with `channel_scale = (1, 1.15, 1.66)` (module
    /// docs, "Colour channels").
    #[must_use]
    pub fn fruitwood_241() -> Self {
        Self::fruitwood_241_published().in_merl_units()
    }

    /// The published fit of MERL `fruitwood-241` unchanged (Ngan et al. 2005,
    /// row `CookTorrance,fruitwood-241`: ρd = (0.0568, 0.0369, 0.0168),
    /// ρs = (0.305, 0.251, 0.166), F0 = 0.0233, m = 0.0924).
    #[must_use]
    pub fn fruitwood_241_published() -> Self {
        PUBLISHED_FITS[0]
    }

    /// Beckmann `D(θh)` without the `1/π` (Cook & Torrance 1981).
    #[must_use]
    pub fn distribution(&self, cos_h: f64) -> f64 {
        if cos_h <= 0.0 {
            return 0.0;
        }
        let c2 = cos_h * cos_h;
        let tan2 = (1.0 - c2).max(0.0) / c2;
        let m2 = self.m * self.m;
        (-tan2 / m2).exp() / (m2 * c2 * c2)
    }

    /// Unpolarised dielectric Fresnel reflectance for `c = cos θd`
    /// (Cook & Torrance 1981, eq. in §"The Fresnel term").
    #[must_use]
    pub fn fresnel(&self, c: f64) -> f64 {
        let s = self.f0.sqrt();
        let eta = (1.0 + s) / (1.0 - s);
        let c = c.clamp(0.0, 1.0);
        let g = (eta * eta + c * c - 1.0).sqrt();
        let a = (g - c) / (g + c);
        let b = (c * (g + c) - 1.0) / (c * (g - c) + 1.0);
        0.5 * a * a * (1.0 + b * b)
    }
}

impl Brdf for NganFit {
    fn eval(&self, wo: DVec3, wi: DVec3) -> Rgb {
        if wo.z <= 0.0 || wi.z <= 0.0 {
            return [0.0; 3];
        }
        let h = (wo + wi).normalize();
        let cd = wi.dot(h).max(1e-300);
        let g = (2.0 * h.z * wo.z / cd).min(2.0 * h.z * wi.z / cd).min(1.0);
        let s = self.fresnel(cd) * self.distribution(h.z) * g / (4.0 * PI * wi.z * wo.z);
        [0, 1, 2].map(|c| self.channel_scale[c] * (self.rho_d[c] / PI + self.rho_s[c] * s))
    }

    fn describe(&self) -> String {
        format!(
            "ngan2005 cook-torrance fit of {} (rho_d {:?}, rho_s {:?}, F0 {}, m {}, channel scale {:?})",
            self.material, self.rho_d, self.rho_s, self.f0, self.m, self.channel_scale
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::brdf::albedo;
    use crate::brdf::test_util::upper_dir;
    use polylight_math::rng::Pcg32;

    #[test]
    fn fresnel_matches_f0_and_grazing_limit() {
        let f = NganFit::fruitwood_241();
        assert!((f.fresnel(1.0) - f.f0).abs() < 1e-12);
        assert!((f.fresnel(0.0) - 1.0).abs() < 1e-12);
    }

    #[test]
    fn beckmann_is_normalised_with_the_pi() {
        // ∫ D(h)/π cos θh dωh = 1 by θ-Gauss–Legendre (φ → 2π).
        let f = NganFit::fruitwood_241();
        let (x, w) = polylight_math::quadrature::gauss_legendre(400);
        let i: f64 = x
            .iter()
            .zip(&w)
            .map(|(x, w)| {
                let th = std::f64::consts::FRAC_PI_4 * (1.0 + x);
                std::f64::consts::FRAC_PI_4 * w * th.sin() * th.cos() * f.distribution(th.cos()) / PI * 2.0 * PI
            })
            .sum();
        assert!((i - 1.0).abs() < 1e-8, "{i}");
    }

    #[test]
    fn channel_scale_multiplies_the_published_fit() {
        let (a, b) = (NganFit::fruitwood_241(), NganFit::fruitwood_241_published());
        let wo = DVec3::new(0.3, 0.1, 0.9).normalize();
        let wi = DVec3::new(-0.2, 0.0, 0.95).normalize();
        let (x, y) = (a.eval(wo, wi), b.eval(wo, wi));
        for (c, s) in [1.0, 1.15, 1.66].iter().enumerate() {
            assert!((x[c] - s * y[c]).abs() < 1e-14 * x[c]);
        }
    }

    #[test]
    fn reciprocal_and_energy_bounded() {
        let f = NganFit::fruitwood_241();
        let mut rng = Pcg32::from_key(&[41, 2]);
        for _ in 0..500 {
            let a = upper_dir(rng.next_f64(), rng.next_f64());
            let b = upper_dir(rng.next_f64(), rng.next_f64());
            let (x, y) = (f.eval(a, b), f.eval(b, a));
            for c in 0..3 {
                assert!((x[c] - y[c]).abs() <= 1e-12 * x[c].max(1.0));
            }
        }
        for theta_o in [0.05, 0.4, 0.8, 1.2, 1.5] {
            let al = albedo(&f, theta_o, 512, 512);
            assert!(al.iter().all(|&x| x > 0.0 && x <= 1.0), "θo={theta_o}: {al:?}");
        }
    }
}
