//! BRDFs in the local shading frame (z = normal; `wo`, `wi` point away from
//! the surface; `ARCHITECTURE.md` § Conventions). `eval` returns `f_r`
//! **without** the cosine factor.
//!
//! * [`Lambert`] — `ρ/π`.
//! * [`Ggx`] — Trowbridge–Reitz (GGX) microfacet model with height-correlated
//!   Smith shadowing and a Schlick or conductor Fresnel term.
//! * [`NganFit`] — the Cook–Torrance model exactly as fitted by Ngan, Durand
//!   & Matusik 2005; [`NganFit::fruitwood_241`] is the built-in stand-in for
//!   the MERL material the paper renders.
//! * [`MerlTable`] — a tabulated MERL BRDF (`docs/method.md` §8), with the
//!   nearest-sample lookup of the reference reader or a trilinear lookup
//!   ([`MerlLookup`]).
//! * [`sh_projection`] — the per-view SH tables of eq. 4 (`docs/method.md` §4).

mod ggx;
mod measured;
mod ngan;
pub mod sh_projection;
pub mod window;

pub use ggx::{Fresnel, Ggx};
pub use measured::{
    MERL_DIMS, MERL_SAMPLES, MERL_SCALE, MerlLookup, MerlTable, MerlTableError, half_diff_angles,
    half_diff_to_directions,
};
pub use ngan::NganFit;

use glam::DVec3;

/// Linear RGB triple (radiometric quantity per channel).
pub type Rgb = [f64; 3];

/// An isotropic, reciprocal BRDF.
pub trait Brdf: Send + Sync + std::fmt::Debug {
    /// `f_r(wo, wi)` per RGB channel, 1/sr, for unit local directions.
    /// Zero when either direction is below the horizon.
    fn eval(&self, wo: DVec3, wi: DVec3) -> Rgb;

    /// A short human-readable description (model and parameters). It is part
    /// of the cache key of analytic BRDFs, so it must name every parameter.
    fn describe(&self) -> String;
}

/// The Lambertian BRDF `ρ/π`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lambert {
    /// Albedo per channel, in `[0, 1]`.
    pub albedo: Rgb,
}

impl Brdf for Lambert {
    fn eval(&self, wo: DVec3, wi: DVec3) -> Rgb {
        if wo.z <= 0.0 || wi.z <= 0.0 {
            return [0.0; 3];
        }
        self.albedo.map(|a| a * std::f64::consts::FRAC_1_PI)
    }

    fn describe(&self) -> String {
        format!("lambert albedo {:?}", self.albedo)
    }
}

/// Directional albedo `∫_{H²} f_r(wo, wi) cos θi dωi` of any BRDF for the view
/// `wo = (sin θo, 0, cos θo)`, by the separable θ-Gauss–Legendre × midpoint-φ
/// rule of `docs/method.md` §4.2 (`n_theta` × `n_phi` nodes; φ on `[0, π]`, doubled by the
/// mirror symmetry of isotropic BRDFs).
#[must_use]
pub fn albedo(brdf: &dyn Brdf, theta_o: f64, n_theta: usize, n_phi: usize) -> Rgb {
    let wo = DVec3::new(theta_o.sin(), 0.0, theta_o.cos());
    let (x, w) = polylight_math::quadrature::gauss_legendre(n_theta);
    let mut acc = [0.0; 3];
    let dphi = std::f64::consts::PI / n_phi as f64;
    for (xa, wa) in x.iter().zip(&w) {
        let th = std::f64::consts::FRAC_PI_4 * (1.0 + xa);
        let wt = std::f64::consts::FRAC_PI_4 * wa * th.sin() * th.cos() * 2.0 * dphi;
        for b in 0..n_phi {
            let ph = (b as f64 + 0.5) * dphi;
            let wi = DVec3::new(th.sin() * ph.cos(), th.sin() * ph.sin(), th.cos());
            let f = brdf.eval(wo, wi);
            for c in 0..3 {
                acc[c] += wt * f[c];
            }
        }
    }
    acc
}

#[cfg(test)]
pub(crate) mod test_util {
    use glam::DVec3;

    /// A unit direction in the upper hemisphere from `(u, v) ∈ [0,1)²`.
    pub fn upper_dir(u: f64, v: f64) -> DVec3 {
        let z = u.max(1e-3);
        let s = (1.0 - z * z).max(0.0).sqrt();
        let p = 2.0 * std::f64::consts::PI * v;
        DVec3::new(s * p.cos(), s * p.sin(), z)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// GL × midpoint albedo of Lambert is exact up to rounding (the integrand
    /// is a smooth function of θ, constant in φ).
    const LAMBERT_ALBEDO_TOLERANCE: f64 = 1e-13;

    #[test]
    fn lambert_albedo_equals_rho() {
        let l = Lambert { albedo: [0.2, 0.5, 1.0] };
        let a = albedo(&l, 0.7, 32, 8);
        for c in 0..3 {
            assert!((a[c] - l.albedo[c]).abs() < LAMBERT_ALBEDO_TOLERANCE, "{a:?}");
        }
    }
}
