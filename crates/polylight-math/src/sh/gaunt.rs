//! Real Gaunt coefficients `γ_ijk = ∫_{S²} Y_i Y_j Y_k dω` and the sparse
//! SH product they define (`docs/method.md` §6.2) — the triple product at the
//! heart of the Wang et al. baseline.
//!
//! The basis separates, `Y_lm(θ, φ) = P̄_l^{|m|}(cos θ) Φ_m(φ)` with
//! `Φ_0 = 1`, `Φ_{m>0} = √2 cos mφ`, `Φ_{m<0} = √2 sin |m|φ`, so
//! `γ = [∫_{−1}^{1} P̄ P̄ P̄ dz] · [∫_0^{2π} Φ Φ Φ dφ]`. Both factors are
//! computed by rules that are exact for the integrands: the φ factor is a
//! trigonometric polynomial of degree ≤ 3(n−1), integrated exactly by
//! `3(n−1) + 1` equispaced points; the z factor is a polynomial of degree ≤ 3(n−1)
//! (the `(1 − z²)^{m/2}` factors pair up because the selection rule makes
//! `|m_1| + |m_2| + |m_3|` even), integrated exactly by Gauss–Legendre.
//!
//! Selection rules prune the search: `l_1 + l_2 + l_3` even, the triangle
//! inequality, and `|m_3| ∈ {|m_1| + |m_2|, ||m_1| − |m_2||}`; accidental
//! zeros are removed by [`GAUNT_ZERO`].

use super::basis::{ShEvaluator, legendre_index};
use crate::quadrature::gauss_legendre;
use crate::simd::{self, Kernel, Madd};
use std::f64::consts::PI;

/// Coefficients with `|γ|` below this are structural zeros that survived the
/// selection rules (rounding-level values, ~1e-17 here); genuine
/// coefficients up to band 23 are ≥ 1e-4.
pub const GAUNT_ZERO: f64 = 1e-12;

/// One term of the product projection: `g_k += w · (a_i b_j + a_j b_i)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GauntTerm {
    /// First factor index (`i ≤ j`).
    pub i: u16,
    /// Second factor index.
    pub j: u16,
    /// `γ_ijk`, halved when `i = j` so the symmetric update counts it once.
    pub w: f64,
}

/// All non-zero real Gaunt coefficients of bands `< order`, grouped by the
/// output index `k`.
#[derive(Debug, Clone)]
pub struct GauntTable {
    order: usize,
    /// `terms[offsets[k]..offsets[k+1]]` contribute to `g_k`.
    offsets: Vec<u32>,
    terms: Vec<GauntTerm>,
}

fn phi_factor(m: i32, phi: f64) -> f64 {
    use std::f64::consts::SQRT_2;
    match m {
        0 => 1.0,
        m if m > 0 => SQRT_2 * (m as f64 * phi).cos(),
        m => SQRT_2 * ((-m) as f64 * phi).sin(),
    }
}

impl GauntTable {
    /// Builds the table for bands `0 … order−1`.
    #[must_use]
    pub fn new(order: usize) -> Self {
        let n2 = order * order;
        let deg = 3 * order.saturating_sub(1);
        // φ factor: equispaced rule exact for trig degree < nphi.
        let nphi = deg + 1;
        let phis: Vec<f64> = (0..nphi).map(|b| 2.0 * PI * (b as f64 + 0.5) / nphi as f64).collect();
        let mvals: Vec<i32> = (-(order as i32) + 1..order as i32).collect();
        let off = order as i32 - 1;
        let phi_tab: Vec<Vec<f64>> = mvals.iter().map(|&m| phis.iter().map(|&p| phi_factor(m, p)).collect()).collect();
        let phi_int = |m1: i32, m2: i32, m3: i32| -> f64 {
            let (a, b, c) =
                (&phi_tab[(m1 + off) as usize], &phi_tab[(m2 + off) as usize], &phi_tab[(m3 + off) as usize]);
            let s: f64 = (0..nphi).map(|t| a[t] * b[t] * c[t]).sum();
            s * 2.0 * PI / nphi as f64
        };
        // z factor: Gauss–Legendre exact for degree ≤ deg.
        let nz = deg / 2 + 1;
        let (zs, wz) = gauss_legendre(nz.max(1));
        let eval = ShEvaluator::new(order);
        let ntri = legendre_index(order, 0);
        let mut leg = vec![0.0; zs.len() * ntri];
        for (t, z) in zs.iter().enumerate() {
            eval.legendre(*z, &mut leg[t * ntri..(t + 1) * ntri]);
        }
        let z_int = |l1: usize, a1: usize, l2: usize, a2: usize, l3: usize, a3: usize| -> f64 {
            let (i1, i2, i3) = (legendre_index(l1, a1), legendre_index(l2, a2), legendre_index(l3, a3));
            (0..zs.len()).map(|t| wz[t] * leg[t * ntri + i1] * leg[t * ntri + i2] * leg[t * ntri + i3]).sum()
        };
        let mut by_k: Vec<Vec<GauntTerm>> = vec![Vec::new(); n2];
        for l1 in 0..order {
            for m1 in -(l1 as i32)..=l1 as i32 {
                let i = super::index(l1, m1);
                for l2 in l1..order {
                    for m2 in -(l2 as i32)..=l2 as i32 {
                        let j = super::index(l2, m2);
                        if j < i {
                            continue;
                        }
                        let (a1, a2) = (m1.unsigned_abs() as usize, m2.unsigned_abs() as usize);
                        let mut cands = [a1 + a2, a1.abs_diff(a2)];
                        if cands[0] == cands[1] {
                            cands[1] = usize::MAX;
                        }
                        for l3 in (l2 - l1)..=(l1 + l2).min(order - 1) {
                            if (l1 + l2 + l3) % 2 == 1 {
                                continue;
                            }
                            for &a3 in &cands {
                                if a3 > l3 {
                                    continue;
                                }
                                let zf = z_int(l1, a1, l2, a2, l3, a3);
                                for m3 in if a3 == 0 { vec![0] } else { vec![a3 as i32, -(a3 as i32)] } {
                                    let g = zf * phi_int(m1, m2, m3);
                                    if g.abs() > GAUNT_ZERO {
                                        let w = if i == j { 0.5 * g } else { g };
                                        by_k[super::index(l3, m3)].push(GauntTerm { i: i as u16, j: j as u16, w });
                                    }
                                }
                            }
                        }
                    }
                }
            }
        }
        let mut offsets = Vec::with_capacity(n2 + 1);
        let mut terms = Vec::new();
        offsets.push(0);
        for list in by_k {
            terms.extend(list);
            offsets.push(terms.len() as u32);
        }
        Self { order, offsets, terms }
    }

    /// The order served.
    #[must_use]
    pub fn order(&self) -> usize {
        self.order
    }

    /// Number of ordered triples `(i, j, k)` with `γ_ijk ≠ 0` (the count the
    /// O(n⁵) complexity refers to).
    #[must_use]
    pub fn ordered_count(&self) -> usize {
        self.terms.iter().map(|t| if t.i == t.j { 1 } else { 2 }).sum()
    }

    /// Stored terms (each serves one or two ordered triples).
    #[must_use]
    pub fn terms(&self) -> usize {
        self.terms.len()
    }

    /// `γ_ijk` (searches; for tests and tools, not hot loops).
    #[must_use]
    pub fn coefficient(&self, i: usize, j: usize, k: usize) -> f64 {
        let (i, j) = (i.min(j), i.max(j));
        let range = self.offsets[k] as usize..self.offsets[k + 1] as usize;
        self.terms[range]
            .iter()
            .find(|t| t.i as usize == i && t.j as usize == j)
            .map_or(0.0, |t| if i == j { 2.0 * t.w } else { t.w })
    }

    /// The SH projection of the product of two band-limited functions,
    /// `g_k = Σ_{ij} γ_ijk a_i b_j` (Snyder's "SH product"), truncated to
    /// `order²` coefficients. Then `∫ a b c = Σ_k g_k c_k`.
    pub fn product(&self, a: &[f64], b: &[f64], out: &mut [f64]) {
        simd::dispatch(Product { table: self, a, b, out });
    }

    /// [`Self::product`] for `B` independent pairs at once, coefficient-major:
    /// `a[i][v]` is coefficient `i` of pair `v`. Every term is loaded once
    /// for all `B` pairs — the table (≈ 3.6 MB at n = 16) streams through the
    /// cache once per `B` vertices instead of once per vertex — and the lane
    /// loop vectorises. Each lane does exactly the arithmetic of
    /// [`Self::product`], in the same order and with the same `simd`
    /// dispatch, so results are bit-identical.
    pub fn product_lanes<const B: usize>(&self, a: &[[f64; B]], b: &[[f64; B]], out: &mut [[f64; B]]) {
        simd::dispatch(ProductLanes { table: self, a, b, out });
    }

    /// `∫ a b c = Σ γ_ijk a_i b_j c_k`.
    #[must_use]
    pub fn triple(&self, a: &[f64], b: &[f64], c: &[f64]) -> f64 {
        let mut g = vec![0.0; self.order * self.order];
        self.product(a, b, &mut g);
        g.iter().zip(c).map(|(g, c)| g * c).sum()
    }
}

/// [`GauntTable::product`] as a [`Kernel`] (`acc += w·(a_i b_j + a_j b_i)`, fused where the CPU allows).
struct Product<'a> {
    table: &'a GauntTable,
    a: &'a [f64],
    b: &'a [f64],
    out: &'a mut [f64],
}

impl Kernel for Product<'_> {
    type Output = ();
    #[inline(always)]
    fn run<M: Madd>(self) {
        let Product { table, a, b, out } = self;
        let n2 = table.order * table.order;
        let (a, b) = (&a[..n2], &b[..n2]);
        for k in 0..n2 {
            let mut acc = 0.0;
            for t in &table.terms[table.offsets[k] as usize..table.offsets[k + 1] as usize] {
                let (i, j) = (t.i as usize, t.j as usize);
                acc = M::madd(t.w, M::madd(a[i], b[j], a[j] * b[i]), acc);
            }
            out[k] = acc;
        }
    }
}

/// [`GauntTable::product_lanes`] as a [`Kernel`]: lane `v` does exactly
/// [`Product`]'s operations.
struct ProductLanes<'a, const B: usize> {
    table: &'a GauntTable,
    a: &'a [[f64; B]],
    b: &'a [[f64; B]],
    out: &'a mut [[f64; B]],
}

impl<const B: usize> Kernel for ProductLanes<'_, B> {
    type Output = ();
    #[inline(always)]
    fn run<M: Madd>(self) {
        let ProductLanes { table, a, b, out } = self;
        let n2 = table.order * table.order;
        let (a, b) = (&a[..n2], &b[..n2]);
        for k in 0..n2 {
            let mut acc = [0.0; B];
            for t in &table.terms[table.offsets[k] as usize..table.offsets[k + 1] as usize] {
                let (ai, aj, bi, bj) = (&a[t.i as usize], &a[t.j as usize], &b[t.i as usize], &b[t.j as usize]);
                for v in 0..B {
                    acc[v] = M::madd(t.w, M::madd(ai[v], bj[v], aj[v] * bi[v]), acc[v]);
                }
            }
            out[k] = acc;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Pcg32;
    use crate::sh::eval_basis;
    use glam::DVec3;

    /// Ordered non-zero counts (`docs/method.md` §6.2), counted independently
    /// of this code by exact quadrature.
    #[test]
    fn nonzero_counts_match_the_spec() {
        assert_eq!(GauntTable::new(4).ordered_count(), 353);
        assert_eq!(GauntTable::new(6).ordered_count(), 2907);
    }

    #[test]
    fn y00_row_is_identity_over_sqrt_four_pi() {
        let t = GauntTable::new(5);
        let c = 1.0 / (4.0 * PI).sqrt();
        for j in 0..25 {
            for k in 0..25 {
                let want = if j == k { c } else { 0.0 };
                assert!((t.coefficient(0, j, k) - want).abs() < 1e-14);
            }
        }
    }

    /// `∫ a b c` for random band-limited a, b, c: Gaunt contraction vs a
    /// brute-force product quadrature of the reconstructed functions
    /// (Gauss–Legendre in z × equispaced φ, exact for degree 3(n−1)).
    #[test]
    fn triple_product_matches_quadrature() {
        let order = 7;
        let n2 = order * order;
        let t = GauntTable::new(order);
        let mut rng = Pcg32::new(17, 4);
        let mut rand_vec = || (0..n2).map(|_| rng.next_f64() - 0.5).collect::<Vec<f64>>();
        let (a, b, c) = (rand_vec(), rand_vec(), rand_vec());
        let (zs, wz) = gauss_legendre(3 * order);
        let nphi = 4 * order;
        let mut q = 0.0;
        for (z, w) in zs.iter().zip(&wz) {
            let s = (1.0 - z * z).sqrt();
            for p in 0..nphi {
                let phi = 2.0 * PI * p as f64 / nphi as f64;
                let y = eval_basis(order, DVec3::new(s * phi.cos(), s * phi.sin(), *z));
                let dot = |v: &[f64]| v.iter().zip(&y).map(|(a, b)| a * b).sum::<f64>();
                q += w * 2.0 * PI / nphi as f64 * dot(&a) * dot(&b) * dot(&c);
            }
        }
        let got = t.triple(&a, &b, &c);
        assert!((got - q).abs() < 1e-12, "{got} vs {q}");
    }

    #[test]
    fn table_is_symmetric_in_its_first_two_indices() {
        let t = GauntTable::new(5);
        for (i, j, k) in [(1, 3, 5), (4, 8, 12), (2, 6, 7), (5, 5, 6)] {
            assert_eq!(t.coefficient(i, j, k), t.coefficient(j, i, k));
        }
    }

    /// The lane-batched product equals the one-pair product bit for bit.
    #[test]
    fn lane_product_is_bit_identical_to_single_products() {
        let order = 6;
        let g = GauntTable::new(order);
        let n2 = order * order;
        let mut rng = Pcg32::new(31, 7);
        let pairs: Vec<(Vec<f64>, Vec<f64>)> = (0..5)
            .map(|_| ((0..n2).map(|_| rng.next_f64() - 0.5).collect(), (0..n2).map(|_| rng.next_f64() - 0.5).collect()))
            .collect();
        let mut a = vec![[0.0; 5]; n2];
        let mut b = vec![[0.0; 5]; n2];
        for (v, (x, y)) in pairs.iter().enumerate() {
            for k in 0..n2 {
                a[k][v] = x[k];
                b[k][v] = y[k];
            }
        }
        let mut out = vec![[0.0; 5]; n2];
        g.product_lanes(&a, &b, &mut out);
        for (v, (x, y)) in pairs.iter().enumerate() {
            let mut one = vec![0.0; n2];
            g.product(x, y, &mut one);
            for k in 0..n2 {
                assert_eq!(out[k][v].to_bits(), one[k].to_bits(), "pair {v} k {k}");
            }
        }
    }
}
