//! The shared zonal lobe set of the sparse ZH factorisation
//! (`docs/method.md` §3.3; Nowrouzezahrai et al. 2012; Wang & Ramamoorthi 2018).
//!
//! By the addition theorem `P_l(ω·x) = 4π/(2l+1) Σ_m Y_lm(ω) Y_lm(x)`, any
//! `2l+1` directions `ω_{1..2l+1}` whose matrix `Y^{(l)}_{i,m} = Y_lm(ω_i)` is
//! invertible give
//!
//! `Y_lm(x) = (2l+1)/(4π) Σ_i [(Y^{(l)})^{−1}]_{m,i} P_l(ω_i·x)`,
//!
//! so integrals of all `Y_lm` over a region follow from zonal (Legendre)
//! integrals `S_l(ω_i)` along `2l+1` axes. One global list `ω_1, ω_2, …`
//! serves every band (band `l` uses its first `2l+1` entries), so an order-`n`
//! integral needs only `2n−1` zonal recurrences.
//!
//! The directions are chosen greedily from seeded random candidates, two per
//! band, minimising the condition number of each band block. Symmetric sets
//! (Fibonacci, antipodal pairs) are singular for odd bands and must not be used.

use super::basis::ShEvaluator;
use crate::rng::Pcg32;
use crate::simd::{self, Kernel, Madd};
use glam::DVec3;
use std::f64::consts::PI;
use std::sync::OnceLock;

/// Seed of the lobe-set generator. Changing it changes every SH polygon
/// integral by rounding only, but it is part of cache keys downstream.
pub const LOBE_SEED: u64 = 0x5048_4c49_4748_5400; // "PLIGHT\0"

/// Random candidate pairs tried per band before refinement ([`REFINE_STEPS`]);
/// more buys little. With these settings the worst band of the stored set has
/// condition 7.1 (band 18; printed by the conditioning test).
const CANDIDATES_PER_BAND: usize = 64;

/// Hill-climbing steps that perturb the chosen pair (step size shrinking from
/// 0.3 rad) and keep improvements, used only while a band's condition is
/// above [`REFINE_TARGET`]. Greedy choice alone leaves an occasional band at
/// condition ≈ 10–12.
const REFINE_STEPS: usize = 1000;

/// Refinement stops once a band's condition is below this. Optimising a band
/// much further is harmful: a perfect band-1 triad (three orthogonal axes)
/// makes band 2 singular, since `xy`, `yz`, `xz` vanish on all three axes.
const REFINE_TARGET: f64 = 4.0;

/// A pivot below this (relative to the matrix's largest entry) makes a
/// candidate block count as singular.
const SINGULAR_PIVOT: f64 = 1e-12;

/// Directions and per-band inverse blocks for bands `0 … order−1`.
#[derive(Debug, Clone)]
pub struct LobeSet {
    order: usize,
    directions: Vec<DVec3>,
    /// Band `l`: `(2l+1)²` row-major entries `A[m+l][i] = (2l+1)/(4π) · [(Y^{(l)})^{−1}]_{m,i}`.
    blocks: Vec<Vec<f64>>,
    /// Band `l`: `‖Y^{(l)}‖_F ‖(Y^{(l)})^{−1}‖_F / (2l+1)` (1 for an orthogonal block).
    conditions: Vec<f64>,
    /// `blocks` transposed (column-major, `[i][m+l]`), each column padded
    /// with zeros to [`column_stride`]`(l)` entries: the layout
    /// [`LobeSet::sh_from_zonal`] streams, one column per zonal input.
    columns: Vec<Vec<f64>>,
}

impl LobeSet {
    /// The process-wide lobe set for bands up to [`super::MAX_ORDER`] − 1,
    /// generated once from [`LOBE_SEED`].
    #[must_use]
    pub fn shared() -> &'static LobeSet {
        static SHARED: OnceLock<LobeSet> = OnceLock::new();
        SHARED.get_or_init(|| {
            let dirs: Vec<DVec3> = super::lobe_table::LOBE_DIRECTIONS.iter().map(|d| DVec3::from_array(*d)).collect();
            LobeSet::from_directions(super::MAX_ORDER, dirs).expect("the stored lobe table is well conditioned")
        })
    }

    /// A lobe set from given directions (at least `2·order − 1`); `None` if a
    /// band block is singular.
    #[must_use]
    pub fn from_directions(order: usize, directions: Vec<DVec3>) -> Option<Self> {
        if directions.len() < 2 * order - 1 {
            return None;
        }
        let eval = ShEvaluator::new(order);
        let mut blocks: Vec<Vec<f64>> = Vec::with_capacity(order);
        let mut conditions = Vec::with_capacity(order);
        for l in 0..order {
            let y = band_matrix(&eval, l, &directions);
            let inv = invert(&y, 2 * l + 1)?;
            conditions.push(frobenius(&y) * frobenius(&inv) / (2 * l + 1) as f64);
            let scale = (2 * l + 1) as f64 / (4.0 * PI);
            blocks.push(inv.into_iter().map(|x| x * scale).collect());
        }
        let columns = blocks
            .iter()
            .enumerate()
            .map(|(l, a)| {
                let (w, ws) = (2 * l + 1, column_stride(l));
                let mut c = vec![0.0; w * ws];
                for i in 0..w {
                    for r in 0..w {
                        c[i * ws + r] = a[r * w + i];
                    }
                }
                c
            })
            .collect();
        Some(Self { order, directions, blocks, conditions, columns })
    }

    /// Greedy generation (see the module docs).
    #[must_use]
    pub fn generate(order: usize, seed: u64) -> Self {
        let eval = ShEvaluator::new(order);
        let mut rng = Pcg32::new(seed, 0x10be);
        let mut random_dir = || {
            let z = 2.0 * rng.next_f64() - 1.0;
            let phi = 2.0 * PI * rng.next_f64();
            let s = (1.0 - z * z).max(0.0).sqrt();
            DVec3::new(s * phi.cos(), s * phi.sin(), z)
        };
        let mut directions = vec![random_dir()];

        for l in 1..order {
            let mut best: Option<(f64, [DVec3; 2], Vec<f64>)> = None;
            for _ in 0..CANDIDATES_PER_BAND {
                let pair = [random_dir(), random_dir()];
                directions.extend_from_slice(&pair);
                let y = band_matrix(&eval, l, &directions);
                directions.truncate(directions.len() - 2);
                let Some(inv) = invert(&y, 2 * l + 1) else {
                    continue;
                };
                let kappa = frobenius(&y) * frobenius(&inv) / (2 * l + 1) as f64;
                if best.as_ref().is_none_or(|b| kappa < b.0) {
                    best = Some((kappa, pair, inv));
                }
            }
            let (mut kappa, mut pair, mut inv) = best.expect("random lobe candidates are almost surely non-singular");
            for step in 0..REFINE_STEPS {
                if kappa < REFINE_TARGET {
                    break;
                }
                let size = 0.3 * (1.0 - step as f64 / REFINE_STEPS as f64);
                let trial = pair.map(|d| (d + size * random_dir()).normalize());
                directions.extend_from_slice(&trial);
                let y = band_matrix(&eval, l, &directions);
                directions.truncate(directions.len() - 2);
                if let Some(tinv) = invert(&y, 2 * l + 1) {
                    let k = frobenius(&y) * frobenius(&tinv) / (2 * l + 1) as f64;
                    if k < kappa {
                        (kappa, pair, inv) = (k, trial, tinv);
                    }
                }
            }
            directions.extend_from_slice(&pair);
            let _ = (kappa, inv);
        }
        Self::from_directions(order, directions).expect("greedy blocks are invertible")
    }

    /// Number of bands served.
    #[must_use]
    pub fn order(&self) -> usize {
        self.order
    }

    /// The first `2·order − 1` directions (unit).
    #[must_use]
    pub fn directions(&self) -> &[DVec3] {
        &self.directions
    }

    /// Band `l`'s block `A[m+l][i]` (row-major, `(2l+1)²`), such that
    /// `∫ Y_lm = Σ_i A[m+l][i] · S_l(ω_i)` with `S_l(ω) = ∫ P_l(ω·x) dx`.
    #[must_use]
    pub fn block(&self, l: usize) -> &[f64] {
        &self.blocks[l]
    }

    /// Band `l`'s condition number `‖Y‖_F ‖Y⁻¹‖_F / (2l+1)`.
    #[must_use]
    pub fn condition(&self, l: usize) -> f64 {
        self.conditions[l]
    }

    /// Full SH coefficients `∫ Y_k`, `k < order²`, from zonal integrals
    /// `zonal[l * stride + i] = S_l(ω_i)` (band-major; `i < 2l + 1`, `l < order`).
    ///
    /// # Panics
    /// If `order` exceeds [`LobeSet::order`].
    pub fn sh_from_zonal(&self, order: usize, zonal: &[f64], stride: usize, out: &mut [f64]) {
        assert!(order <= self.order, "lobe set has {} bands, {order} requested", self.order);
        simd::dispatch(FromZonal { lobes: self, order, zonal, stride, out });
    }

    /// [`Self::sh_from_zonal`] for `B` independent inputs at once,
    /// coefficient-major: `zonal[l * stride + i][v]` → `out[k][v]`. Each
    /// block entry is loaded once for all `B` inputs (the band blocks are
    /// ≈ 50 KB at n = 16, so one pass per vertex is bound by L2 bandwidth),
    /// and lane `v` does exactly [`Self::sh_from_zonal`]'s operations in the
    /// same order: results are bit-identical.
    ///
    /// # Panics
    /// If `order` exceeds [`LobeSet::order`].
    pub fn sh_from_zonal_lanes<const B: usize>(
        &self,
        order: usize,
        zonal: &[[f64; B]],
        stride: usize,
        out: &mut [[f64; B]],
    ) {
        assert!(order <= self.order, "lobe set has {} bands, {order} requested", self.order);
        simd::dispatch(FromZonalLanes { lobes: self, order, zonal, stride, out });
    }

    /// [`Self::sh_from_zonal`] by the row-major blocks, one dot product per
    /// coefficient: the straightforward form, kept as the test reference for
    /// the streamed column form.
    ///
    /// # Panics
    /// If `order` exceeds [`LobeSet::order`].
    #[cfg(test)]
    pub(crate) fn sh_from_zonal_by_rows(&self, order: usize, zonal: &[f64], stride: usize, out: &mut [f64]) {
        assert!(order <= self.order, "lobe set has {} bands, {order} requested", self.order);
        for l in 0..order {
            let w = 2 * l + 1;
            let a = &self.blocks[l];
            let z = &zonal[l * stride..l * stride + w];
            for r in 0..w {
                out[l * l + r] = dot4(&a[r * w..(r + 1) * w], z);
            }
        }
    }
}

/// Padded column length of band `l`'s transposed block: `2l + 1` rounded
/// up to a multiple of [`FROM_ZONAL_TAIL`], so every output chunk is a whole
/// number of 4-wide vectors.
fn column_stride(l: usize) -> usize {
    (2 * l + 1).div_ceil(FROM_ZONAL_TAIL) * FROM_ZONAL_TAIL
}

/// Output coefficients held in registers per pass of
/// [`LobeSet::sh_from_zonal`] (four 4-wide accumulators: enough independent
/// chains to cover the FMA latency).
const FROM_ZONAL_CHUNK: usize = 16;

/// The last, narrower chunk of a band (and the column padding unit).
const FROM_ZONAL_TAIL: usize = 8;

/// [`LobeSet::sh_from_zonal`] as a [`Kernel`]: per band, the output row is
/// `Σ_i column_i · S_l(ω_i)`, built [`FROM_ZONAL_CHUNK`] coefficients at a
/// time in registers over all `i` (one load per multiply–add). Dot products
/// along the short rows, or axpys over whole columns that reload and store
/// the row each time, ran at under one multiply–add per cycle (perf: 8–17 %
/// of an n = 16 frame).
struct FromZonal<'a> {
    lobes: &'a LobeSet,
    order: usize,
    zonal: &'a [f64],
    stride: usize,
    out: &'a mut [f64],
}

impl Kernel for FromZonal<'_> {
    type Output = ();
    #[inline(always)]
    fn run<M: Madd>(self) {
        let FromZonal { lobes, order, zonal, stride, out } = self;
        for l in 0..order {
            let (w, ws) = (2 * l + 1, column_stride(l));
            let cols = &lobes.columns[l][..w * ws];
            let z = &zonal[l * stride..l * stride + w];
            let o = &mut out[l * l..l * l + w];
            let mut r0 = 0;
            while r0 + FROM_ZONAL_CHUNK <= ws {
                from_zonal_chunk::<FROM_ZONAL_CHUNK, M>(cols, ws, r0, z, o);
                r0 += FROM_ZONAL_CHUNK;
            }
            if r0 < ws {
                from_zonal_chunk::<FROM_ZONAL_TAIL, M>(cols, ws, r0, z, o);
            }
        }
    }
}

/// [`LobeSet::sh_from_zonal_lanes`] as a [`Kernel`]: [`FROM_ZONAL_TAIL`]
/// outputs × `B` lanes in registers per pass over a band's columns.
struct FromZonalLanes<'a, const B: usize> {
    lobes: &'a LobeSet,
    order: usize,
    zonal: &'a [[f64; B]],
    stride: usize,
    out: &'a mut [[f64; B]],
}

impl<const B: usize> Kernel for FromZonalLanes<'_, B> {
    type Output = ();
    #[inline(always)]
    fn run<M: Madd>(self) {
        const C: usize = FROM_ZONAL_TAIL;
        let FromZonalLanes { lobes, order, zonal, stride, out } = self;
        for l in 0..order {
            let (w, ws) = (2 * l + 1, column_stride(l));
            let cols = &lobes.columns[l][..w * ws];
            let z = &zonal[l * stride..l * stride + w];
            let o = &mut out[l * l..l * l + w];
            for r0 in (0..ws).step_by(C) {
                let mut acc = [[0.0f64; B]; C];
                for (i, zi) in z.iter().enumerate() {
                    let col: &[f64; C] = cols[i * ws + r0..i * ws + r0 + C].try_into().expect("padded column chunk");
                    for r in 0..C {
                        for v in 0..B {
                            acc[r][v] = M::madd(col[r], zi[v], acc[r][v]);
                        }
                    }
                }
                let n = C.min(w - r0);
                o[r0..r0 + n].copy_from_slice(&acc[..n]);
            }
        }
    }
}

/// Output entries `r0 … r0 + C` (clipped to the row) of one band:
/// `o[r] = Σ_i cols[i·ws + r] z_i`, accumulated in `C` registers.
#[inline(always)]
fn from_zonal_chunk<const C: usize, M: Madd>(cols: &[f64], ws: usize, r0: usize, z: &[f64], o: &mut [f64]) {
    let mut acc = [0.0f64; C];
    for (i, &zi) in z.iter().enumerate() {
        let col: &[f64; C] = cols[i * ws + r0..i * ws + r0 + C].try_into().expect("padded column chunk");
        for r in 0..C {
            acc[r] = M::madd(col[r], zi, acc[r]);
        }
    }
    let n = C.min(o.len() - r0);
    o[r0..r0 + n].copy_from_slice(&acc[..n]);
}

#[cfg(test)]
/// `Σ_i a_i b_i` with four interleaved partial sums (vectorisable, and four
/// independent dependency chains instead of one).
#[inline]
fn dot4(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut acc = [0.0f64; 4];
    let (ca, cb) = (a.chunks_exact(4), b.chunks_exact(4));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for j in 0..4 {
            acc[j] += x[j] * y[j];
        }
    }
    let mut tail = 0.0;
    for (x, y) in ra.iter().zip(rb) {
        tail += x * y;
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}

/// `Y^{(l)}_{i,m} = Y_lm(ω_i)` for the first `2l+1` directions, row-major.
fn band_matrix(eval: &ShEvaluator, l: usize, dirs: &[DVec3]) -> Vec<f64> {
    let w = 2 * l + 1;
    let mut y = vec![0.0; w * w];
    let mut all = vec![0.0; eval.order() * eval.order()];
    let mut scratch = vec![0.0; eval.order() * (eval.order() + 1) / 2];
    for (i, d) in dirs.iter().take(w).enumerate() {
        eval.eval(*d, &mut all, &mut scratch);
        y[i * w..(i + 1) * w].copy_from_slice(&all[l * l..l * l + w]);
    }
    y
}

fn frobenius(a: &[f64]) -> f64 {
    a.iter().map(|x| x * x).sum::<f64>().sqrt()
}

/// Gauss–Jordan inversion with partial pivoting of a row-major `n × n`
/// matrix; `None` when a pivot falls below [`SINGULAR_PIVOT`] (relative).
pub(crate) fn invert(a: &[f64], n: usize) -> Option<Vec<f64>> {
    let scale = a.iter().fold(0.0_f64, |m, x| m.max(x.abs()));
    if scale == 0.0 || !scale.is_finite() {
        return None;
    }
    let mut m = a.to_vec();
    let mut inv = vec![0.0; n * n];
    for i in 0..n {
        inv[i * n + i] = 1.0;
    }
    for col in 0..n {
        let piv = (col..n).max_by(|&r, &s| m[r * n + col].abs().total_cmp(&m[s * n + col].abs()))?;
        if m[piv * n + col].abs() < SINGULAR_PIVOT * scale {
            return None;
        }
        if piv != col {
            for k in 0..n {
                m.swap(piv * n + k, col * n + k);
                inv.swap(piv * n + k, col * n + k);
            }
        }
        let p = 1.0 / m[col * n + col];
        for k in 0..n {
            m[col * n + k] *= p;
            inv[col * n + k] *= p;
        }
        for r in 0..n {
            if r != col {
                let f = m[r * n + col];
                if f != 0.0 {
                    for k in 0..n {
                        m[r * n + k] -= f * m[col * n + k];
                        inv[r * n + k] -= f * inv[col * n + k];
                    }
                }
            }
        }
    }
    Some(inv)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sh::{MAX_ORDER, eval_basis};

    /// Conditioning bound checked for every band of the shared set (its worst
    /// band, 18, has 7.1; `docs/method.md` §3.3).
    const MAX_CONDITION: f64 = 8.0;

    #[test]
    fn shared_set_is_well_conditioned_with_no_antipodal_pairs() {
        let s = LobeSet::shared();
        assert_eq!(s.directions().len(), 2 * MAX_ORDER - 1);
        let all: Vec<String> = (0..MAX_ORDER).map(|l| format!("{:.2}", s.condition(l))).collect();
        eprintln!("lobe conditions by band: {}", all.join(" "));
        for l in 0..MAX_ORDER {
            assert!(s.condition(l) < MAX_CONDITION, "band {l}: condition {}", s.condition(l));
        }
        let d = s.directions();
        for i in 0..d.len() {
            assert!((d[i].length() - 1.0).abs() < 1e-15);
            for j in 0..i {
                assert!(d[i].dot(d[j]).abs() < 1.0 - 1e-6, "lobes {i} and {j} are (anti)parallel");
            }
        }
    }

    /// Prints the table for `lobe_table.rs`:
    /// `cargo test -p polylight-math print_lobe_table -- --ignored --nocapture`.
    #[test]
    #[ignore = "generator for lobe_table.rs"]
    fn print_lobe_table() {
        let s = LobeSet::generate(MAX_ORDER, LOBE_SEED);
        for d in s.directions() {
            println!("    [{:e}, {:e}, {:e}],", d.x, d.y, d.z);
        }
    }

    #[test]
    fn stored_table_matches_generator() {
        let generated = LobeSet::generate(MAX_ORDER, LOBE_SEED);
        for (a, b) in generated.directions().iter().zip(LobeSet::shared().directions()) {
            // The table holds 17 significant digits; libm may differ by an ulp.
            assert!((*a - *b).length() < 1e-15, "{a} vs {b}");
        }
        // Nested: a lower-order generation is a prefix of the full one.
        let low = LobeSet::generate(8, LOBE_SEED);
        assert_eq!(low.directions(), &generated.directions()[..15]);
    }

    /// The reconstruction identity itself: `Y_lm(x) = Σ_i A[m][i] P_l(ω_i·x)`.
    #[test]
    fn blocks_reconstruct_the_basis_from_zonal_lobes() {
        let s = LobeSet::shared();
        let order = MAX_ORDER;
        let x = DVec3::new(0.36, -0.48, 0.8);
        let y = eval_basis(order, x);
        let nl = 2 * order - 1;
        let mut zonal = vec![0.0; nl * order];
        let mut p = vec![0.0; order];
        for (i, w) in s.directions().iter().enumerate() {
            crate::quadrature::legendre_polynomials(w.dot(x), &mut p);
            for l in 0..order {
                zonal[l * nl + i] = p[l];
            }
        }
        let mut got = vec![0.0; order * order];
        s.sh_from_zonal(order, &zonal, nl, &mut got);
        for k in 0..order * order {
            assert!((got[k] - y[k]).abs() < 1e-11, "k={k}: {} vs {}", got[k], y[k]);
        }
    }

    /// Agreement of the streamed column form (dispatched, fused where the
    /// CPU allows) and its separately rounded instantiation with the row-dot
    /// reference, relative to the largest coefficient.
    const FROM_ZONAL_TOLERANCE: f64 = 1e-14;

    /// The streamed `sh_from_zonal` (both instantiations) against the
    /// row-major dot products, for random zonal inputs at every order.
    #[test]
    fn streamed_sh_from_zonal_equals_row_dots() {
        let s = LobeSet::shared();
        let mut rng = crate::rng::Pcg32::new(31, 7);
        let nl = 2 * MAX_ORDER - 1;
        for order in 1..=MAX_ORDER {
            let zonal: Vec<f64> = (0..order * nl).map(|_| rng.next_f64() - 0.5).collect();
            let (mut want, mut fast, mut separate) =
                (vec![0.0; order * order], vec![0.0; order * order], vec![0.0; order * order]);
            s.sh_from_zonal_by_rows(order, &zonal, nl, &mut want);
            s.sh_from_zonal(order, &zonal, nl, &mut fast);
            simd::dispatch_separate(FromZonal { lobes: s, order, zonal: &zonal, stride: nl, out: &mut separate });
            let scale = want.iter().fold(0.0f64, |m, x| m.max(x.abs()));
            for k in 0..order * order {
                for got in [fast[k], separate[k]] {
                    assert!(
                        (got - want[k]).abs() <= FROM_ZONAL_TOLERANCE * scale,
                        "n={order} k={k}: {got} vs {}",
                        want[k]
                    );
                }
            }
        }
    }

    /// The lane form is bit-identical to one input at a time, for a full
    /// and a partly filled set of lanes, at every order.
    #[test]
    fn sh_from_zonal_lanes_is_bit_identical_per_lane() {
        const B: usize = 4;
        let s = LobeSet::shared();
        let mut rng = crate::rng::Pcg32::new(32, 8);
        let nl = 2 * MAX_ORDER - 1;
        for order in 1..=MAX_ORDER {
            let inputs: Vec<Vec<f64>> =
                (0..B).map(|_| (0..order * nl).map(|_| rng.next_f64() - 0.5).collect()).collect();
            let lanes: Vec<[f64; B]> = (0..order * nl).map(|k| std::array::from_fn(|v| inputs[v][k])).collect();
            let mut got = vec![[0.0; B]; order * order];
            s.sh_from_zonal_lanes(order, &lanes, nl, &mut got);
            for (v, input) in inputs.iter().enumerate() {
                let mut want = vec![0.0; order * order];
                s.sh_from_zonal(order, input, nl, &mut want);
                for k in 0..order * order {
                    assert_eq!(got[k][v].to_bits(), want[k].to_bits(), "n={order} lane {v} k={k}");
                }
            }
        }
    }

    #[test]
    fn invert_rejects_singular_matrices() {
        assert!(invert(&[1.0, 2.0, 2.0, 4.0], 2).is_none());
        let inv = invert(&[4.0, 7.0, 2.0, 6.0], 2).unwrap();
        let want = [0.6, -0.7, -0.2, 0.4];
        for (a, b) in inv.iter().zip(want) {
            assert!((a - b).abs() < 1e-15);
        }
    }
}
