//! Rotation of SH coefficient vectors about the z axis (`docs/method.md` §1.2).

/// `(cos mφ, sin mφ)` for `m = 0, 1, 2, …` from `(cos φ, sin φ)` by the
/// angle-addition recurrence (pbrt-v2 `sinCosIndexed`): one `sin_cos` serves
/// every `m`. The one implementation used by basis evaluation, z-rotation and
/// the view steps, so they agree bit for bit.
pub fn angle_multiples(cos1: f64, sin1: f64) -> impl Iterator<Item = (f64, f64)> {
    std::iter::successors(Some((1.0, 0.0)), move |&(cm, sm)| Some((cos1 * cm - sin1 * sm, sin1 * cm + cos1 * sm)))
}

/// Rotates `f` by `+alpha` about z: if `g(θ, φ) = f(θ, φ − α)` then for each
/// band and `m > 0`
///
/// * `g_{l,0} = f_{l,0}`
/// * `g_{l,m} = cos(mα) f_{l,m} − sin(mα) f_{l,−m}`
/// * `g_{l,−m} = sin(mα) f_{l,m} + cos(mα) f_{l,−m}`
///
/// so that `Σ g_k Y_k(ω) = Σ f_k Y_k(R_z(−α) ω)`. `f` and `out` hold `order²`
/// coefficients. O(n²) with one `sin_cos`.
pub fn rotate_z(order: usize, f: &[f64], alpha: f64, out: &mut [f64]) {
    let (s1, c1) = alpha.sin_cos();
    for l in 0..order {
        out[l * l + l] = f[l * l + l];
    }
    for (m, (cm, sm)) in angle_multiples(c1, s1).enumerate().take(order).skip(1) {
        for l in m..order {
            let (p, n) = (l * l + l + m, l * l + l - m);
            let (fp, fn_) = (f[p], f[n]);
            out[p] = cm * fp - sm * fn_;
            out[n] = sm * fp + cm * fn_;
        }
    }
}

/// [`rotate_z`] for a vector whose `m < 0` entries are zero (an isotropic
/// BRDF in its view-aligned frame, `docs/method.md` §5.1): `g_{l,m} = cos(mα) f_{l,m}`,
/// `g_{l,−m} = sin(mα) f_{l,m}`. `f` holds `order²` coefficients.
pub fn rotate_z_zonal_symmetric(order: usize, f: &[f64], alpha: f64, out: &mut [f64]) {
    let (s1, c1) = alpha.sin_cos();
    for l in 0..order {
        out[l * l + l] = f[l * l + l];
    }
    for (m, (cm, sm)) in angle_multiples(c1, s1).enumerate().take(order).skip(1) {
        for l in m..order {
            let fp = f[l * l + l + m];
            out[l * l + l + m] = cm * fp;
            out[l * l + l - m] = sm * fp;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Pcg32;
    use crate::sh::eval_basis;
    use glam::{DMat3, DVec3};

    fn dot(a: &[f64], b: &[f64]) -> f64 {
        a.iter().zip(b).map(|(a, b)| a * b).sum()
    }

    /// The point-evaluation identity `Σ g_k Y_k(ω) = Σ f_k Y_k(R_z(−α) ω)` (`docs/method.md` §1.2).
    #[test]
    fn rotation_matches_point_evaluation() {
        let order = 12;
        let mut rng = Pcg32::new(7, 1);
        let f: Vec<f64> = (0..order * order).map(|_| rng.next_f64() - 0.5).collect();
        let mut g = vec![0.0; order * order];
        for alpha in [0.3, -1.7, 2.9] {
            rotate_z(order, &f, alpha, &mut g);
            for _ in 0..20 {
                let w = DVec3::new(rng.next_f64() - 0.5, rng.next_f64() - 0.5, rng.next_f64() - 0.5).normalize();
                let rotated = DMat3::from_rotation_z(-alpha) * w;
                let lhs = dot(&g, &eval_basis(order, w));
                let rhs = dot(&f, &eval_basis(order, rotated));
                assert!((lhs - rhs).abs() < 1e-12, "alpha={alpha}: {lhs} vs {rhs}");
            }
        }
    }

    #[test]
    fn symmetric_variant_equals_general_rotation() {
        let order = 9;
        let mut rng = Pcg32::new(3, 3);
        let mut f: Vec<f64> = (0..order * order).map(|_| rng.next_f64()).collect();
        for l in 0..order {
            for m in 1..=l {
                f[l * l + l - m] = 0.0;
            }
        }
        let (mut a, mut b) = (vec![0.0; order * order], vec![0.0; order * order]);
        rotate_z(order, &f, 0.77, &mut a);
        rotate_z_zonal_symmetric(order, &f, 0.77, &mut b);
        for (x, y) in a.iter().zip(&b) {
            assert!((x - y).abs() < 1e-15);
        }
    }
}
