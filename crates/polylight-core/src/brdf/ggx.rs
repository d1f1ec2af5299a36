//! The GGX (Trowbridge–Reitz) microfacet BRDF.
//!
//! `f_r = F(wi·h) · D(h) · G₂(wo, wi) / (4 cos θo cos θi)` (Walter, Marschner,
//! Li, Torrance 2007, "Microfacet Models for Refraction through Rough
//! Surfaces", eq. 20), with
//!
//! * `D(h) = α² / (π (cos²θh (α² − 1) + 1)²)` (Walter et al. eq. 33), normalised
//!   so that `∫ D(h) cos θh dωh = 1`;
//! * the height-correlated Smith term `G₂ = 1 / (1 + Λ(wo) + Λ(wi))` with
//!   `Λ(ω) = (√(1 + α² tan²θ) − 1) / 2` (Heitz 2014, "Understanding the
//!   Masking-Shadowing Function in Microfacet-Based BRDFs", eqs. 72, 99);
//! * Fresnel either Schlick's `F₀ + (1 − F₀)(1 − cos)⁵` or the exact
//!   unpolarised conductor reflectance for a complex index `η + iκ`.
//!
//! Single scattering only, so the albedo is `≤ 1` (energy is lost, never
//! created); the formula is symmetric in `wo`, `wi` (reciprocal).

use super::{Brdf, Rgb};
use glam::DVec3;
use std::f64::consts::PI;

/// The Fresnel term of a [`Ggx`] BRDF.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Fresnel {
    /// Schlick's approximation with normal-incidence reflectance `f0 ∈ [0,1]³`.
    Schlick {
        /// Reflectance at normal incidence per channel.
        f0: Rgb,
    },
    /// Exact unpolarised reflectance of a conductor with complex index of
    /// refraction `eta + i·k` per channel (relative to the outside medium).
    Conductor {
        /// Real part of the index.
        eta: Rgb,
        /// Extinction coefficient.
        k: Rgb,
    },
}

impl Fresnel {
    /// Reflectance for the cosine `c = wi·h ∈ [0, 1]`.
    #[must_use]
    pub fn eval(&self, c: f64) -> Rgb {
        let c = c.clamp(0.0, 1.0);
        match *self {
            Fresnel::Schlick { f0 } => {
                let p = (1.0 - c).powi(5);
                f0.map(|f| f + (1.0 - f) * p)
            }
            Fresnel::Conductor { eta, k } => [0, 1, 2].map(|i| conductor_reflectance(c, Complex(eta[i], k[i]))),
        }
    }
}

#[derive(Debug, Clone, Copy)]
struct Complex(f64, f64);

impl Complex {
    fn add(self, o: Complex) -> Complex {
        Complex(self.0 + o.0, self.1 + o.1)
    }
    fn sub(self, o: Complex) -> Complex {
        Complex(self.0 - o.0, self.1 - o.1)
    }
    fn mul(self, o: Complex) -> Complex {
        Complex(self.0 * o.0 - self.1 * o.1, self.0 * o.1 + self.1 * o.0)
    }
    fn scale(self, s: f64) -> Complex {
        Complex(self.0 * s, self.1 * s)
    }
    fn norm2(self) -> f64 {
        self.0 * self.0 + self.1 * self.1
    }
    fn div(self, o: Complex) -> Complex {
        let d = o.norm2();
        Complex((self.0 * o.0 + self.1 * o.1) / d, (self.1 * o.0 - self.0 * o.1) / d)
    }
    /// Principal square root.
    fn sqrt(self) -> Complex {
        let r = self.norm2().sqrt();
        let re = ((r + self.0) * 0.5).max(0.0).sqrt();
        let im = ((r - self.0) * 0.5).max(0.0).sqrt().copysign(self.1);
        Complex(re, im)
    }
}

/// Unpolarised Fresnel reflectance `(|r_s|² + |r_p|²)/2` of an interface to
/// the complex index `eta` for the incidence cosine `c` (Snell's law with a
/// complex refraction cosine; Born & Wolf sec. 13.2).
fn conductor_reflectance(c: f64, eta: Complex) -> f64 {
    let sin2 = 1.0 - c * c;
    let eta2 = eta.mul(eta);
    let cos_t = Complex(1.0, 0.0).sub(Complex(sin2, 0.0).div(eta2)).sqrt();
    let ci = Complex(c, 0.0);
    let rs = ci.sub(eta.mul(cos_t)).div(ci.add(eta.mul(cos_t)));
    let rp = eta.scale(c).sub(cos_t).div(eta.scale(c).add(cos_t));
    0.5 * (rs.norm2() + rp.norm2())
}

/// GGX microfacet BRDF (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ggx {
    /// Roughness `α` (> 0): the GGX width, `α = roughness²` in Disney terms.
    pub alpha: f64,
    /// Fresnel term.
    pub fresnel: Fresnel,
}

impl Ggx {
    /// The normal distribution `D(h)` for `cos θh`, per steradian of `h`.
    #[must_use]
    pub fn distribution(&self, cos_h: f64) -> f64 {
        if cos_h <= 0.0 {
            return 0.0;
        }
        let a2 = self.alpha * self.alpha;
        let t = cos_h * cos_h * (a2 - 1.0) + 1.0;
        a2 / (PI * t * t)
    }

    /// Smith's `Λ(ω)` for the cosine `z = cos θ > 0`.
    #[must_use]
    pub fn lambda(&self, z: f64) -> f64 {
        let z2 = z * z;
        let tan2 = (1.0 - z2).max(0.0) / z2;
        0.5 * ((1.0 + self.alpha * self.alpha * tan2).sqrt() - 1.0)
    }
}

impl Brdf for Ggx {
    fn eval(&self, wo: DVec3, wi: DVec3) -> Rgb {
        if wo.z <= 0.0 || wi.z <= 0.0 {
            return [0.0; 3];
        }
        let h = (wo + wi).normalize();
        let d = self.distribution(h.z);
        let g2 = 1.0 / (1.0 + self.lambda(wo.z) + self.lambda(wi.z));
        let s = d * g2 / (4.0 * wo.z * wi.z);
        self.fresnel.eval(wi.dot(h)).map(|f| f * s)
    }

    fn describe(&self) -> String {
        format!("ggx alpha {} fresnel {:?}", self.alpha, self.fresnel)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::brdf::albedo;
    use crate::brdf::test_util::upper_dir;
    use polylight_math::quadrature::gauss_legendre;
    use polylight_math::rng::Pcg32;

    /// θ-Gauss–Legendre with 400 nodes resolves a GGX lobe of α ≥ 0.1 (width
    /// ~6°) to ~1e-9; the φ integral is trivial (D depends on θh only).
    const NDF_NORMALISATION_TOLERANCE: f64 = 1e-8;

    /// `∫ D(h) cos θh dωh` over the hemisphere by θ-GL (φ integrates to 2π).
    fn projected_ndf_integral(g: &Ggx, n: usize) -> f64 {
        let (x, w) = gauss_legendre(n);
        x.iter()
            .zip(&w)
            .map(|(x, w)| {
                let th = std::f64::consts::FRAC_PI_4 * (1.0 + x);
                std::f64::consts::FRAC_PI_4 * w * th.sin() * th.cos() * g.distribution(th.cos()) * 2.0 * PI
            })
            .sum()
    }

    #[test]
    fn ndf_projected_integral_is_one() {
        for alpha in [0.1, 0.3, 0.7, 1.0, 1.5] {
            let g = Ggx { alpha, fresnel: Fresnel::Schlick { f0: [1.0; 3] } };
            let i = projected_ndf_integral(&g, 400);
            assert!((i - 1.0).abs() < NDF_NORMALISATION_TOLERANCE, "α={alpha}: {i}");
        }
    }

    /// Smith masking is consistent with D: `∫ G₁(ωo) max(0, ωo·h) D(h) dh = cos θo`
    /// with `G₁ = 1/(1 + Λ(ωo))` (Heitz 2014, eq. 17), checked by quadrature in
    /// h over the hemisphere (independent of the BRDF formula).
    #[test]
    fn smith_lambda_satisfies_projected_area_identity() {
        let g = Ggx { alpha: 0.5, fresnel: Fresnel::Schlick { f0: [1.0; 3] } };
        let (x, w) = gauss_legendre(300);
        let nphi = 600;
        for theta_o in [0.2_f64, 0.8, 1.3] {
            let wo = DVec3::new(theta_o.sin(), 0.0, theta_o.cos());
            let mut acc = 0.0;
            for (xa, wa) in x.iter().zip(&w) {
                let th = std::f64::consts::FRAC_PI_4 * (1.0 + xa);
                for b in 0..nphi {
                    let ph = (b as f64 + 0.5) * 2.0 * PI / nphi as f64;
                    let h = DVec3::new(th.sin() * ph.cos(), th.sin() * ph.sin(), th.cos());
                    acc += std::f64::consts::FRAC_PI_4 * wa * th.sin() * 2.0 * PI / nphi as f64
                        * wo.dot(h).max(0.0)
                        * g.distribution(h.z);
                }
            }
            let lhs = acc / (1.0 + g.lambda(wo.z));
            // The max(0,·) kink limits the rule to ~1e-5.
            assert!((lhs - wo.z).abs() < 1e-4, "θo={theta_o}: {lhs} vs {}", wo.z);
        }
    }

    #[test]
    fn reciprocal_and_energy_bounded() {
        let models = [
            Ggx { alpha: 0.2, fresnel: Fresnel::Schlick { f0: [1.0; 3] } },
            Ggx { alpha: 0.6, fresnel: Fresnel::Conductor { eta: [0.2, 0.4, 1.4], k: [3.9, 2.4, 1.8] } },
        ];
        let mut rng = Pcg32::from_key(&[31, 7]);
        for m in &models {
            for _ in 0..200 {
                let a = upper_dir(rng.next_f64(), rng.next_f64());
                let b = upper_dir(rng.next_f64(), rng.next_f64());
                let (f, r) = (m.eval(a, b), m.eval(b, a));
                for c in 0..3 {
                    assert!((f[c] - r[c]).abs() <= 1e-12 * f[c].abs().max(1.0), "{f:?} {r:?}");
                }
            }
            for theta_o in [0.05, 0.5, 1.0, 1.45] {
                let al = albedo(m, theta_o, 256, 256);
                assert!(al.iter().all(|&x| x <= 1.0 && x > 0.0), "{m:?} {al:?}");
            }
        }
    }

    #[test]
    fn conductor_fresnel_limits() {
        // Normal incidence: |(η−1)/(η+1)|² for complex η (closed form).
        let (n, k) = (0.2, 3.9);
        let f = Fresnel::Conductor { eta: [n; 3], k: [k; 3] }.eval(1.0)[0];
        let exact = ((n - 1.0) * (n - 1.0) + k * k) / ((n + 1.0) * (n + 1.0) + k * k);
        assert!((f - exact).abs() < 1e-12, "{f} vs {exact}");
        // Grazing incidence reflects everything.
        let g = Fresnel::Conductor { eta: [n; 3], k: [k; 3] }.eval(0.0)[0];
        assert!((g - 1.0).abs() < 1e-12, "{g}");
        // A real index reduces to the dielectric formula at normal incidence.
        let d = Fresnel::Conductor { eta: [1.5; 3], k: [0.0; 3] }.eval(1.0)[0];
        assert!((d - 0.04).abs() < 1e-12, "{d}");
    }
}
