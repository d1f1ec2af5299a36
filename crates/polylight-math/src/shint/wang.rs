//! The Wang & Ramamoorthi 2018 zonal recurrence ("Analytic Spherical Harmonic
//! Coefficients for Polygonal Area Lights", ACM TOG 37(4):54), as written out
//! and verified in `algorithms.md` §3.1.
//!
//! For a CCW-outside polygon with unit vertices `w_e`, edge normals
//! `u_e = normalize(w_e × w_{e+1})` (inward), tangents `λ_e = u_e × w_e` and
//! arc lengths `γ_e`, and an axis `ω` with `a_e = ω·w_e`, `b_e = ω·λ_e`,
//! `c_e = ω·u_e`:
//!
//! ```text
//! S_0 = Ω,  S_1 = ½ Σ_e c_e γ_e
//! B_{0,e} = γ_e,  B_{1,e} = a_e sin γ_e − b_e cos γ_e + b_e,  D_{0,e} = 0,  D_{1,e} = γ_e
//! C_{l−1,e} = (1/l) [ (a_e sin γ_e − b_e cos γ_e) P_{l−1}(ω·w_{e+1}) + b_e P_{l−1}(ω·w_e)
//!                     + (a_e² + b_e² − 1) D_{l−1,e} + (l−1) B_{l−2,e} ]
//! B_{l,e} = ((2l−1)/l) C_{l−1,e} − ((l−1)/l) B_{l−2,e},   D_{l,e} = (2l−1) B_{l−1,e} + D_{l−2,e}
//! S_l = ((2l−1)/(l(l+1))) Σ_e c_e B_{l−1,e} + ((l−2)(l−1)/(l(l+1))) S_{l−2}
//! ```
//!
//! `B_{l,e} = ∫_0^{γ_e} P_l(ω·x(φ)) dφ` and `D_{l,e}` the same for `P_l'`.

use crate::quadrature::legendre_polynomials;
use crate::sh::MAX_ORDER;
use crate::sphere::{MIN_EDGE_ANGLE, signed_solid_angle};
use glam::DVec3;
use smallvec::SmallVec;

/// Per-edge quantities that do not depend on the lobe axis.
#[derive(Debug, Clone, Copy)]
pub struct EdgeGeometry {
    /// Inward edge-plane normal `u_e`.
    pub normal: DVec3,
    /// Unit tangent `λ_e = u_e × w_e` at the edge's first vertex.
    pub tangent: DVec3,
    /// Arc length `γ_e` (radians, `atan2` form).
    pub arc: f64,
    /// `sin γ_e`.
    pub sin_arc: f64,
    /// `cos γ_e`.
    pub cos_arc: f64,
}

/// Axis-independent preparation of one polygon, shared by all lobes.
#[derive(Debug, Clone, Default)]
pub struct PolygonGeometry {
    /// Unit vertices.
    pub vertices: SmallVec<[DVec3; 12]>,
    /// Edge `e` runs from vertex `e` to `e+1` (mod M). Degenerate edges
    /// (arc < [`MIN_EDGE_ANGLE`]) are dropped: they contribute nothing.
    pub edges: SmallVec<[(usize, EdgeGeometry); 12]>,
    /// Signed solid angle `S_0`.
    pub solid_angle: f64,
}

impl PolygonGeometry {
    /// Prepares unit vertices `w` (CCW-outside).
    pub fn set(&mut self, w: &[DVec3]) {
        self.vertices.clear();
        self.vertices.extend_from_slice(w);
        self.edges.clear();
        let m = w.len();
        for e in 0..m {
            let (a, b) = (w[e], w[(e + 1) % m]);
            let cross = a.cross(b);
            let s = cross.length();
            let arc = s.atan2(a.dot(b));
            if arc < MIN_EDGE_ANGLE {
                continue;
            }
            let normal = cross / s;
            let tangent = normal.cross(a);
            self.edges.push((
                e,
                EdgeGeometry {
                    normal,
                    tangent,
                    arc,
                    sin_arc: arc.sin(),
                    cos_arc: arc.cos(),
                },
            ));
        }
        self.solid_angle = signed_solid_angle(w);
    }

    /// `S_l(ω) = ∫_P P_l(ω·x) dx` for `l < order` into `out[..order]`.
    ///
    /// # Panics
    /// If `order > MAX_ORDER`.
    pub fn zonal_integrals(&self, omega: DVec3, order: usize, out: &mut [f64]) {
        assert!(order <= MAX_ORDER);
        if order == 0 {
            return;
        }
        out[0] = self.solid_angle;
        if order == 1 {
            return;
        }
        // Σ_e c_e B_{l,e} for l = 0 … order−2.
        let mut sum_cb = [0.0f64; MAX_ORDER];
        let nb = order - 1; // number of B bands needed: 0 … order−2
        let m = self.vertices.len();
        let mut p_first = [0.0f64; MAX_ORDER];
        let mut p_next = [0.0f64; MAX_ORDER];
        for &(e, ref g) in &self.edges {
            let w0 = self.vertices[e];
            let w1 = self.vertices[(e + 1) % m];
            let a = omega.dot(w0);
            let b = omega.dot(g.tangent);
            let c = omega.dot(g.normal);
            let gamma = g.arc;
            // B_0
            sum_cb[0] += c * gamma;
            if nb == 1 {
                continue;
            }
            let end = a * g.sin_arc - b * g.cos_arc; // ω·x'(γ) ... coefficient of P_{l−1}(ω·w1)
            let b1 = end + b;
            sum_cb[1] += c * b1;
            if nb == 2 {
                continue;
            }
            legendre_polynomials(a, &mut p_first[..nb]);
            legendre_polynomials(omega.dot(w1), &mut p_next[..nb]);
            let q = a * a + b * b - 1.0;
            let (mut b_lm2, mut b_lm1) = (gamma, b1);
            let (mut d_lm2, mut d_lm1) = (0.0, gamma);
            for l in 2..nb {
                let lf = l as f64;
                let cl =
                    (end * p_next[l - 1] + b * p_first[l - 1] + q * d_lm1 + (lf - 1.0) * b_lm2)
                        / lf;
                let bl = ((2.0 * lf - 1.0) * cl - (lf - 1.0) * b_lm2) / lf;
                let dl = (2.0 * lf - 1.0) * b_lm1 + d_lm2;
                sum_cb[l] += c * bl;
                b_lm2 = b_lm1;
                b_lm1 = bl;
                d_lm2 = d_lm1;
                d_lm1 = dl;
            }
        }
        out[1] = 0.5 * sum_cb[0];
        for l in 2..order {
            let lf = l as f64;
            let k = 1.0 / (lf * (lf + 1.0));
            out[l] =
                (2.0 * lf - 1.0) * k * sum_cb[l - 1] + (lf - 2.0) * (lf - 1.0) * k * out[l - 2];
        }
    }
}
