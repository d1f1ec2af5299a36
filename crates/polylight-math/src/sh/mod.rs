//! Real spherical harmonics (`docs/method.md` §1.2).
//!
//! The basis is the "graphics" real basis with the Condon–Shortley phase
//! (`docs/method.md` §1.2), matching Sloan, pbrt and google/spherical-harmonics:
//!
//! * `Y_{l,0} = K_l^0 P_l(cos θ)`
//! * `Y_{l,m} = √2 K_l^m P_l^m(cos θ) cos(mφ)` for `m > 0`
//! * `Y_{l,−m} = √2 K_l^m P_l^m(cos θ) sin(mφ)` for `m > 0`
//!
//! with `P_l^m` including the factor `(−1)^m`. Coefficients are stored flat
//! with the index `k = l² + l + m` ([`index`]). "Order n" means the bands
//! `l = 0 … n−1`, i.e. `n²` coefficients, as in the paper.

mod basis;
mod full_rotation;
mod gaunt;
mod lobe_table;
mod lobes;
mod rotation;

pub use basis::{ShEvaluator, eval_basis, legendre_index, normalized_legendre};
pub use full_rotation::ShRotation;
pub use gaunt::{GAUNT_ZERO, GauntTable, GauntTerm};
pub use lobes::{LOBE_SEED, LobeSet};
pub use rotation::{angle_multiples, rotate_z, rotate_z_zonal_symmetric};

/// The highest order (number of bands) the shared tables are built for.
/// Evaluation itself works for any order; the lobe set is generated up to here.
pub const MAX_ORDER: usize = 24;

/// Flat index `k = l² + l + m` of the coefficient `(l, m)`, `|m| ≤ l`.
#[inline]
#[must_use]
pub const fn index(l: usize, m: i32) -> usize {
    ((l * l + l) as isize + m as isize) as usize
}

/// `(l, m)` of the flat index `k`.
#[inline]
#[must_use]
pub fn band_of(k: usize) -> (usize, i32) {
    let l = (k as f64).sqrt() as usize;
    // Guard the float square root at perfect squares.
    let l = if (l + 1) * (l + 1) <= k {
        l + 1
    } else if l * l > k {
        l - 1
    } else {
        l
    };
    (l, k as i32 - (l * l + l) as i32)
}

/// Number of coefficients `n²` of order `n`.
#[inline]
#[must_use]
pub const fn num_coeffs(order: usize) -> usize {
    order * order
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn index_and_band_are_inverse() {
        let mut k = 0;
        for l in 0..30 {
            for m in -(l as i32)..=(l as i32) {
                assert_eq!(index(l, m), k);
                assert_eq!(band_of(k), (l, m));
                k += 1;
            }
        }
    }
}
