//! Rotation of real SH coefficient vectors by any rotation of the sphere:
//! the band matrices of Ivanic & Ruedenberg (1996, with the corrections of
//! 1998), built by recursion over the bands from the 3×3 rotation matrix.
//!
//! The recursion is stated for the real basis *without* the Condon–Shortley
//! phase; ours includes it (`Y_{l,±m}` differ by `(−1)^m`;
//! `docs/method.md` §1.2), so every matrix is conjugated by `S = diag((−1)^m)`:
//! `D_ours = S D S`. For band 1 the basis functions are proportional to
//! `(−y, z, −x)`.
//!
//! Convention, the same as [`super::rotate_z`]: for a rotation `R` (a 3×3
//! matrix acting on direction vectors) and coefficients `f` of
//! `F(ω) = Σ f_k Y_k(ω)`, [`ShRotation::apply`] returns the coefficients of
//! the rotated function `G(ω) = F(Rᵀ ω)`. So `ShRotation::new(n, R_z(α))`
//! equals `rotate_z(α)`.
//!
//! Cost: building the matrices is `O(n³)`, applying them `Σ_l (2l+1)²`
//! multiply–adds (5,456 at n = 16).

use glam::DMat3;

/// The band matrices of one rotation, up to an order.
#[derive(Debug, Clone, PartialEq)]
pub struct ShRotation {
    order: usize,
    /// Band `l` at `[offset(l) ..]`, row-major `(2l+1) × (2l+1)`, rows and
    /// columns indexed by `m + l`.
    bands: Vec<f64>,
}

/// Start of band `l`'s matrix in [`ShRotation::bands`]: `Σ_{j<l} (2j+1)²`.
const fn offset(l: usize) -> usize {
    l * (2 * l + 1) * (2 * l).saturating_sub(1) / 3
}

impl ShRotation {
    /// The band matrices of `rotation` for bands `0 … order−1`. `rotation`
    /// must be orthonormal with determinant +1 (a proper rotation); the
    /// result is then orthogonal per band to rounding.
    #[must_use]
    pub fn new(order: usize, rotation: DMat3) -> Self {
        let mut bands = vec![0.0; offset(order)];
        if order > 0 {
            bands[0] = 1.0;
        }
        if order > 1 {
            // Ivanic's band-1 basis is proportional to (y, z, x) for m = −1, 0, 1.
            let axis = [1usize, 2, 0];
            let b1 = &mut bands[offset(1)..offset(2)];
            for (i, &r) in axis.iter().enumerate() {
                for (j, &c) in axis.iter().enumerate() {
                    // `DMat3` is column-major: column c, row r.
                    b1[3 * i + j] = rotation.col(c)[r];
                }
            }
        }
        for l in 2..order {
            let (done, rest) = bands.split_at_mut(offset(l));
            let r1 = &done[offset(1)..offset(2)];
            let prev = &done[offset(l - 1)..offset(l)];
            let cur = &mut rest[..(2 * l + 1) * (2 * l + 1)];
            band_matrix(l, r1, prev, cur);
        }
        // Condon–Shortley phase: conjugate by diag((−1)^m).
        for l in 1..order {
            let w = 2 * l + 1;
            let b = &mut bands[offset(l)..offset(l + 1)];
            for i in 0..w {
                for j in 0..w {
                    if (i + j) % 2 == 1 {
                        // (−1)^(m_i) (−1)^(m_j) = (−1)^(i + j) since m = index − l.
                        b[i * w + j] = -b[i * w + j];
                    }
                }
            }
        }
        Self { order, bands }
    }

    /// The order (number of bands) covered.
    #[must_use]
    pub fn order(&self) -> usize {
        self.order
    }

    /// Band `l`'s matrix, row-major `(2l+1)²`, indices `m + l`.
    ///
    /// # Panics
    /// If `l ≥ order`.
    #[must_use]
    pub fn band(&self, l: usize) -> &[f64] {
        assert!(l < self.order, "band {l} of an order-{} rotation", self.order);
        &self.bands[offset(l)..offset(l + 1)]
    }

    /// `out = D f`: the coefficients of `F(Rᵀ ω)` for the first `order`
    /// bands (`order ≤ self.order()`; `f` and `out` hold at least `order²`).
    ///
    /// # Panics
    /// If `order` exceeds the rotation's order or a slice is too short.
    pub fn apply(&self, order: usize, f: &[f64], out: &mut [f64]) {
        assert!(order <= self.order, "order {order} > {}", self.order);
        for l in 0..order {
            let w = 2 * l + 1;
            let base = l * l;
            let d = self.band(l);
            let fin = &f[base..base + w];
            for (i, o) in out[base..base + w].iter_mut().enumerate() {
                let row = &d[i * w..(i + 1) * w];
                *o = row.iter().zip(fin).map(|(a, b)| a * b).sum();
            }
        }
    }
}

/// Band `l ≥ 2` from band 1 (`r1`) and band `l − 1` (`prev`), in Ivanic's
/// basis: `M_mn = u U + v V + w W` (Ivanic & Ruedenberg 1996, Table 2, with
/// the 1998 corrections).
fn band_matrix(l: usize, r1: &[f64], prev: &[f64], out: &mut [f64]) {
    let li = l as i64;
    let w = 2 * l + 1;
    let pw = 2 * l - 1;
    // Element (a, b) of band 1 / band l−1, indices m ∈ [−1, 1] / [−l+1, l−1].
    let r = |a: i64, b: i64| r1[((a + 1) * 3 + (b + 1)) as usize];
    let m_prev = |a: i64, b: i64| prev[((a + li - 1) * pw as i64 + (b + li - 1)) as usize];
    let p = |i: i64, a: i64, b: i64| -> f64 {
        if b == li {
            r(i, 1) * m_prev(a, li - 1) - r(i, -1) * m_prev(a, -li + 1)
        } else if b == -li {
            r(i, 1) * m_prev(a, -li + 1) + r(i, -1) * m_prev(a, li - 1)
        } else {
            r(i, 0) * m_prev(a, b)
        }
    };
    for m in -li..=li {
        for n in -li..=li {
            let d = if m == 0 { 1.0 } else { 0.0 };
            let denom = if n.abs() < li { ((li + n) * (li - n)) as f64 } else { ((2 * li) * (2 * li - 1)) as f64 };
            let am = m.abs();
            let u = (((li + m) * (li - m)) as f64 / denom).sqrt();
            let v = 0.5 * ((1.0 + d) * ((li + am - 1) * (li + am)) as f64 / denom).sqrt() * (1.0 - 2.0 * d);
            let wc = -0.5 * (((li - am - 1) * (li - am)) as f64 / denom).sqrt() * (1.0 - d);
            let mut value = 0.0;
            if u != 0.0 {
                value += u * p(0, m, n);
            }
            if v != 0.0 {
                let big_v = if m == 0 {
                    p(1, 1, n) + p(-1, -1, n)
                } else if m > 0 {
                    let d1: f64 = if m == 1 { 1.0 } else { 0.0 };
                    p(1, m - 1, n) * (1.0 + d1).sqrt() - p(-1, -m + 1, n) * (1.0 - d1)
                } else {
                    let d1: f64 = if m == -1 { 1.0 } else { 0.0 };
                    p(1, m + 1, n) * (1.0 - d1) + p(-1, -m - 1, n) * (1.0 + d1).sqrt()
                };
                value += v * big_v;
            }
            if wc != 0.0 {
                let big_w = if m > 0 { p(1, m + 1, n) + p(-1, -m - 1, n) } else { p(1, m - 1, n) - p(-1, -m + 1, n) };
                value += wc * big_w;
            }
            out[((m + li) * w as i64 + (n + li)) as usize] = value;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Pcg32;
    use crate::sh::{eval_basis, rotate_z};
    use glam::{DQuat, DVec3};
    use std::f64::consts::PI;

    /// Agreement of rotated coefficient vectors with an independent
    /// computation, relative to the vectors' size (entries are O(1) here).
    const ROTATION_AGREEMENT: f64 = 1e-12;

    fn random_rotation(rng: &mut Pcg32) -> DMat3 {
        let axis = DVec3::new(rng.next_f64() - 0.5, rng.next_f64() - 0.5, rng.next_f64() - 0.5).normalize();
        DMat3::from_quat(DQuat::from_axis_angle(axis, 2.0 * PI * rng.next_f64()))
    }

    fn random_direction(rng: &mut Pcg32) -> DVec3 {
        DVec3::new(rng.next_f64() - 0.5, rng.next_f64() - 0.5, rng.next_f64() - 0.5).normalize()
    }

    fn dot(a: &[f64], b: &[f64]) -> f64 {
        a.iter().zip(b).map(|(a, b)| a * b).sum()
    }

    /// The defining identity by point evaluation: `Σ (D f)_k Y_k(ω) =
    /// Σ f_k Y_k(Rᵀ ω)` for random rotations, coefficients and directions,
    /// up to band 17 (the recursion's error grows slowly with l).
    #[test]
    fn rotation_matches_point_evaluation() {
        let mut rng = Pcg32::new(17, 4);
        for order in [1usize, 2, 3, 6, 18] {
            for _ in 0..5 {
                let rot = random_rotation(&mut rng);
                let sh = ShRotation::new(order, rot);
                let f: Vec<f64> = (0..order * order).map(|_| rng.next_f64() - 0.5).collect();
                let mut g = vec![0.0; order * order];
                sh.apply(order, &f, &mut g);
                for _ in 0..10 {
                    let w = random_direction(&mut rng);
                    let lhs = dot(&g, &eval_basis(order, w));
                    let rhs = dot(&f, &eval_basis(order, rot.transpose() * w));
                    assert!((lhs - rhs).abs() < ROTATION_AGREEMENT * order as f64, "n={order}: {lhs} vs {rhs}");
                }
            }
        }
    }

    /// About z the full rotation equals the O(n²) z-rotation.
    #[test]
    fn z_rotation_equals_rotate_z() {
        let order = 16;
        let mut rng = Pcg32::new(5, 5);
        let f: Vec<f64> = (0..order * order).map(|_| rng.next_f64() - 0.5).collect();
        for alpha in [0.4, -2.2, 3.0] {
            let (mut a, mut b) = (vec![0.0; order * order], vec![0.0; order * order]);
            ShRotation::new(order, DMat3::from_rotation_z(alpha)).apply(order, &f, &mut a);
            rotate_z(order, &f, alpha, &mut b);
            for (x, y) in a.iter().zip(&b) {
                assert!((x - y).abs() < ROTATION_AGREEMENT, "α={alpha}: {x} vs {y}");
            }
        }
    }

    /// Addition theorem: the zonal harmonic of band l about z, rotated to
    /// point along `d = R e_z`, has coefficients
    /// `√(4π/(2l+1)) Y_lm(d) · z_l` — for every band at once.
    #[test]
    fn rotated_zonal_harmonic_obeys_the_addition_theorem() {
        let order = 16;
        let mut rng = Pcg32::new(8, 2);
        for _ in 0..6 {
            let rot = random_rotation(&mut rng);
            let d = rot * DVec3::Z;
            let mut f = vec![0.0; order * order];
            let zonal: Vec<f64> = (0..order).map(|_| rng.next_f64() - 0.5).collect();
            for l in 0..order {
                f[l * l + l] = zonal[l];
            }
            let mut g = vec![0.0; order * order];
            ShRotation::new(order, rot).apply(order, &f, &mut g);
            let y = eval_basis(order, d);
            for l in 0..order {
                let c = (4.0 * PI / (2 * l + 1) as f64).sqrt() * zonal[l];
                for k in l * l..(l + 1) * (l + 1) {
                    assert!((g[k] - c * y[k]).abs() < ROTATION_AGREEMENT, "l={l}, k={k}: {} vs {}", g[k], c * y[k]);
                }
            }
        }
    }

    /// Composition and inverse: `D(A) D(B) = D(AB)` and `D(R) D(Rᵀ) = I`.
    #[test]
    fn rotations_compose_and_invert() {
        let order = 10;
        let mut rng = Pcg32::new(2, 9);
        let (a, b) = (random_rotation(&mut rng), random_rotation(&mut rng));
        let f: Vec<f64> = (0..order * order).map(|_| rng.next_f64() - 0.5).collect();
        let (mut t, mut ab, mut abf) = (vec![0.0; order * order], vec![0.0; order * order], vec![0.0; order * order]);
        ShRotation::new(order, b).apply(order, &f, &mut t);
        ShRotation::new(order, a).apply(order, &t, &mut ab);
        ShRotation::new(order, a * b).apply(order, &f, &mut abf);
        for (x, y) in ab.iter().zip(&abf) {
            assert!((x - y).abs() < ROTATION_AGREEMENT);
        }
        ShRotation::new(order, a.transpose()).apply(order, &ab, &mut t);
        ShRotation::new(order, b.transpose()).apply(order, &t, &mut abf);
        for (x, y) in abf.iter().zip(&f) {
            assert!((x - y).abs() < ROTATION_AGREEMENT);
        }
    }
}
