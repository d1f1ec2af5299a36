//! Axial moments of a spherical polygon — Arvo 1995 ("Applications of
//! Irradiance Tensors to the Simulation of Non-Lambertian Phenomena",
//! SIGGRAPH 95) in the form of Belcour et al. 2018 ("Integrating Clipped
//! Spherical Harmonics Expansions", ACM TOG 37(2):19); `docs/method.md` §3.4.
//!
//! With inward edge normals (CCW-outside polygons):
//!
//! ```text
//! M_k(ω) = ∫_P (ω·x)^k dx = (1/(k+1)) [ δ_{k even} Ω + Σ_e (ω·u_e) R_{e,k} ]
//! R_{e,k} = Σ_{j = k−1, k−3, … ≥ 0} ĉ_e^j F_{e,j},   ĉ_e = √(a_e² + b_e²),  p_e = atan2(b_e, a_e)
//! F_{e,j} = ∫_{−p_e}^{γ_e − p_e} cos^j φ dφ,  F_{j+2} = (cos^{j+1}y sin y − cos^{j+1}x sin x + (j+1) F_j)/(j+2)
//! ```
//!
//! This route works with monomials, whose Legendre combinations cancel
//! heavily at high order (Σ|p_{l,k}| ≈ 1.7e5 at l = 16, `docs/method.md` §3.4), so it is kept
//! for cross-checking, not for production.

use super::wang::PolygonGeometry;
use glam::DVec3;

/// `M_k(ω)` for `k ≤ max_k` into `out[..=max_k]`.
pub fn axial_moments(geometry: &PolygonGeometry, omega: DVec3, max_k: usize, out: &mut [f64]) {
    let mut r = vec![0.0; max_k + 1]; // Σ_e c_e R_{e,k}
    let mut f = vec![0.0; max_k + 1];
    for edge in &geometry.edges {
        let (w0, g) = (edge.start, &edge.geometry);
        let a = omega.dot(w0);
        let b = omega.dot(g.tangent);
        let c = omega.dot(g.normal);
        let chat = (a * a + b * b).sqrt();
        let p = b.atan2(a);
        let (x, y) = (-p, g.arc - p);
        let (sx, cx) = x.sin_cos();
        let (sy, cy) = y.sin_cos();
        // F_j for j = 0 … max_k − 1.
        if max_k >= 1 {
            f[0] = y - x;
        }
        if max_k >= 2 {
            f[1] = sy - sx;
        }
        let (mut cxp, mut cyp) = (cx, cy); // cos^{j+1}
        for j in 0..max_k.saturating_sub(2) {
            f[j + 2] = (cyp * sy - cxp * sx + (j as f64 + 1.0) * f[j]) / (j as f64 + 2.0);
            cxp *= cx;
            cyp *= cy;
        }
        // R_{e,k} = Σ_{j ≡ k−1 (mod 2), j ≤ k−1} ĉ^j F_j, built incrementally:
        // R_k = ĉ^{k−1} F_{k−1} + R_{k−2}.
        let mut rk = [0.0f64; 2];
        let mut cpow = 1.0;
        for k in 1..=max_k {
            let j = k - 1;
            rk[k % 2] += cpow * f[j];
            cpow *= chat;
            r[k] += c * rk[k % 2];
        }
    }
    for k in 0..=max_k {
        let even = if k % 2 == 0 { geometry.solid_angle } else { 0.0 };
        out[k] = (even + r[k]) / (k as f64 + 1.0);
    }
}

/// Monomial coefficients `p_{l,k}` of the Legendre polynomials,
/// `P_l(t) = Σ_k p_{l,k} t^k`, rows `l < order` (Bonnet on coefficient rows).
#[must_use]
pub fn legendre_monomials(order: usize) -> Vec<Vec<f64>> {
    let mut rows: Vec<Vec<f64>> = Vec::with_capacity(order);
    for l in 0..order {
        let mut row = vec![0.0; l + 1];
        match l {
            0 => row[0] = 1.0,
            1 => row[1] = 1.0,
            _ => {
                let lf = l as f64;
                for (k, c) in rows[l - 1].iter().enumerate() {
                    row[k + 1] += (2.0 * lf - 1.0) / lf * c;
                }
                for (k, c) in rows[l - 2].iter().enumerate() {
                    row[k] -= (lf - 1.0) / lf * c;
                }
            }
        }
        rows.push(row);
    }
    rows
}

/// `S_l(ω) = Σ_k p_{l,k} M_k(ω)` for `l < order`: the zonal integrals by the
/// axial-moment route.
pub fn zonal_integrals_axial(geometry: &PolygonGeometry, omega: DVec3, order: usize, out: &mut [f64]) {
    if order == 0 {
        return;
    }
    let mut moments = vec![0.0; order];
    axial_moments(geometry, omega, order - 1, &mut moments);
    for (l, row) in legendre_monomials(order).iter().enumerate() {
        out[l] = row.iter().zip(&moments).map(|(p, m)| p * m).sum();
    }
}
