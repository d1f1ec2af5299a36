//! Stable evaluation of the real SH basis by fully normalised associated
//! Legendre recurrences (`docs/method.md` §1.2; Limpanuparb & Milthorpe 2014,
//! arXiv:1410.1748).

use glam::DVec3;
use std::f64::consts::PI;

/// Below this `√(x² + y²)` the azimuth of a direction is undefined (a pole);
/// `(cos φ, sin φ) = (1, 0)` is used, which is exact because every `m ≠ 0`
/// term carries a factor `sin^m θ = 0` there.
const POLE_EPSILON: f64 = 1e-300;

/// Index of `P̄_l^m` (`0 ≤ m ≤ l`) in the triangular layout used by
/// [`normalized_legendre`]: `l(l+1)/2 + m`.
#[inline]
#[must_use]
pub const fn legendre_index(l: usize, m: usize) -> usize {
    l * (l + 1) / 2 + m
}

/// Precomputed recurrence coefficients for one order; evaluation then needs
/// no square roots except `√(1 − z²)`.
#[derive(Debug, Clone)]
pub struct ShEvaluator {
    order: usize,
    /// `a_l^m`, triangular layout.
    a: Vec<f64>,
    /// `b_l^m`, triangular layout.
    b: Vec<f64>,
    /// `−√((2m+1)/(2m))` for the sectoral step.
    sectoral: Vec<f64>,
    /// `√(2m+3)` for the first off-diagonal step.
    first_off: Vec<f64>,
}

impl ShEvaluator {
    /// Tables for bands `0 … order−1`.
    #[must_use]
    pub fn new(order: usize) -> Self {
        let len = legendre_index(order, 0);
        let mut a = vec![0.0; len];
        let mut b = vec![0.0; len];
        for l in 0..order {
            for m in 0..=l {
                if l >= m + 2 {
                    let (lf, mf) = (l as f64, m as f64);
                    a[legendre_index(l, m)] = ((4.0 * lf * lf - 1.0) / (lf * lf - mf * mf)).sqrt();
                    let l1 = lf - 1.0;
                    b[legendre_index(l, m)] = ((l1 * l1 - mf * mf) / (4.0 * l1 * l1 - 1.0)).sqrt();
                }
            }
        }
        let sectoral = (0..order.max(1))
            .map(|m| if m == 0 { 0.0 } else { -((2.0 * m as f64 + 1.0) / (2.0 * m as f64)).sqrt() })
            .collect();
        let first_off = (0..order.max(1)).map(|m| (2.0 * m as f64 + 3.0).sqrt()).collect();
        Self { order, a, b, sectoral, first_off }
    }

    /// The order (number of bands) these tables serve.
    #[must_use]
    pub fn order(&self) -> usize {
        self.order
    }

    /// Fully normalised `P̄_l^m(z) = K_l^m P_l^m(z)` for `0 ≤ m ≤ l < order`,
    /// triangular layout ([`legendre_index`]). `out.len() ≥ order(order+1)/2`.
    pub fn legendre(&self, z: f64, out: &mut [f64]) {
        let n = self.order;
        if n == 0 {
            return;
        }
        let s = (1.0 - z * z).max(0.0).sqrt();
        out[0] = 0.5 / PI.sqrt();
        // Sectoral values P̄_m^m and the first off-diagonal P̄_{m+1}^m.
        for m in 0..n {
            let mm = legendre_index(m, m);
            if m > 0 {
                out[mm] = self.sectoral[m] * s * out[legendre_index(m - 1, m - 1)];
            }
            if m + 1 < n {
                out[legendre_index(m + 1, m)] = self.first_off[m] * z * out[mm];
            }
        }
        for m in 0..n {
            for l in (m + 2)..n {
                let i = legendre_index(l, m);
                out[i] = self.a[i] * (z * out[legendre_index(l - 1, m)] - self.b[i] * out[legendre_index(l - 2, m)]);
            }
        }
    }

    /// All `order²` real SH values `Y_k(d)` of the unit direction `d`
    /// (index `k = l² + l + m`). `scratch.len() ≥ order(order+1)/2`.
    pub fn eval(&self, d: DVec3, out: &mut [f64], scratch: &mut [f64]) {
        let n = self.order;
        self.legendre(d.z, scratch);
        let rho = (d.x * d.x + d.y * d.y).sqrt();
        let (c1, s1) = if rho < POLE_EPSILON { (1.0, 0.0) } else { (d.x / rho, d.y / rho) };
        let sqrt2 = std::f64::consts::SQRT_2;
        for l in 0..n {
            out[l * l + l] = scratch[legendre_index(l, 0)];
        }
        for (m, (cm, sm)) in super::angle_multiples(c1, s1).enumerate().take(n).skip(1) {
            for l in m..n {
                let p = sqrt2 * scratch[legendre_index(l, m)];
                out[l * l + l + m] = p * cm;
                out[l * l + l - m] = p * sm;
            }
        }
    }
}

/// Convenience: `P̄_l^m(z)` for all `0 ≤ m ≤ l < order` (allocates).
#[must_use]
pub fn normalized_legendre(order: usize, z: f64) -> Vec<f64> {
    let e = ShEvaluator::new(order);
    let mut out = vec![0.0; legendre_index(order, 0)];
    e.legendre(z, &mut out);
    out
}

/// Convenience: all `order²` values `Y_k(d)` for a unit direction (allocates).
#[must_use]
pub fn eval_basis(order: usize, d: DVec3) -> Vec<f64> {
    let e = ShEvaluator::new(order);
    let mut out = vec![0.0; order * order];
    let mut scratch = vec![0.0; legendre_index(order, 0)];
    e.eval(d, &mut out, &mut scratch);
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::quadrature::gauss_legendre;
    use crate::sh::index;

    /// Agreement with the closed-form low-order constants (`docs/method.md` §1.2).
    const CLOSED_FORM_TOLERANCE: f64 = 1e-14;

    #[test]
    fn low_orders_match_closed_forms() {
        for d in [DVec3::new(0.3, -0.5, 0.81), DVec3::new(-0.7, 0.1, -0.2), DVec3::Z, -DVec3::Z, DVec3::X] {
            let d = d.normalize();
            let (x, y, z) = (d.x, d.y, d.z);
            let y_all = eval_basis(3, d);
            let expected = [
                (index(0, 0), 0.282_094_791_773_878_14),
                (index(1, -1), -0.488_602_511_902_919_9 * y),
                (index(1, 0), 0.488_602_511_902_919_9 * z),
                (index(1, 1), -0.488_602_511_902_919_9 * x),
                (index(2, -2), 1.092_548_430_592_079_2 * x * y),
                (index(2, -1), -1.092_548_430_592_079_2 * y * z),
                (index(2, 0), 0.315_391_565_252_520_05 * (3.0 * z * z - 1.0)),
                (index(2, 1), -1.092_548_430_592_079_2 * x * z),
                (index(2, 2), 0.546_274_215_296_039_6 * (x * x - y * y)),
            ];
            for (k, want) in expected {
                assert!((y_all[k] - want).abs() < CLOSED_FORM_TOLERANCE, "k={k} d={d}: {} vs {want}", y_all[k]);
            }
        }
    }

    /// Orthonormality by a product rule that is exact for band-limited
    /// products (Gauss–Legendre in z, equispaced in φ).
    #[test]
    fn basis_is_orthonormal_up_to_order_21() {
        let order = 21;
        let (zs, wz) = gauss_legendre(order + 1);
        let nphi = 2 * order + 1;
        let e = ShEvaluator::new(order);
        let n2 = order * order;
        let mut gram = vec![0.0; n2 * n2];
        let mut y = vec![0.0; n2];
        let mut scratch = vec![0.0; legendre_index(order, 0)];
        for (z, w) in zs.iter().zip(&wz) {
            let s = (1.0 - z * z).sqrt();
            for j in 0..nphi {
                let phi = 2.0 * PI * j as f64 / nphi as f64;
                e.eval(DVec3::new(s * phi.cos(), s * phi.sin(), *z), &mut y, &mut scratch);
                let weight = w * 2.0 * PI / nphi as f64;
                for a in 0..n2 {
                    let ya = y[a] * weight;
                    for b in a..n2 {
                        gram[a * n2 + b] += ya * y[b];
                    }
                }
            }
        }
        let mut worst: f64 = 0.0;
        for a in 0..n2 {
            for b in a..n2 {
                let want = if a == b { 1.0 } else { 0.0 };
                worst = worst.max((gram[a * n2 + b] - want).abs());
            }
        }
        assert!(worst < 1e-12, "max |<Y_a,Y_b> − δ_ab| = {worst:e}");
    }

    /// The addition theorem `P_l(a·b) = 4π/(2l+1) Σ_m Y_lm(a) Y_lm(b)` ties the
    /// basis to the Legendre polynomials used by the zonal recurrence.
    #[test]
    fn addition_theorem_holds() {
        let order = 18;
        let a = DVec3::new(0.2, -0.9, 0.4).normalize();
        let b = DVec3::new(-0.6, 0.3, 0.75).normalize();
        let (ya, yb) = (eval_basis(order, a), eval_basis(order, b));
        let mut p = vec![0.0; order];
        crate::quadrature::legendre_polynomials(a.dot(b), &mut p);
        for l in 0..order {
            let sum: f64 = (-(l as i32)..=l as i32).map(|m| ya[index(l, m)] * yb[index(l, m)]).sum();
            let got = 4.0 * PI / (2 * l + 1) as f64 * sum;
            assert!((got - p[l]).abs() < 1e-13, "l={l}: {got} vs {}", p[l]);
        }
    }
}
