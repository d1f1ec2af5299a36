//! The Wang & Ramamoorthi 2018 zonal recurrence ("Analytic Spherical Harmonic
//! Coefficients for Polygonal Area Lights", ACM TOG 37(4):54), as written out
//! in `docs/method.md` §3.1 and verified by this crate's tests against quadrature
//! and the axial moments.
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
use crate::simd::{self, Kernel, Madd};

/// The most lobes a batched evaluation handles: the shared set's `2·MAX_ORDER − 1`.
pub const MAX_LOBES: usize = 2 * MAX_ORDER - 1;

/// Lobes per register block of the batched recurrence. With 4, the shared
/// lobe counts `2n − 1` = 15 and 31 are 4 and 8 blocks with one padding lane;
/// 2 and 8 lanes were slower (bench `sh_polygon_integral`; `docs/perf.md`).
pub const LANES: usize = 4;

/// `1/l` for `l < MAX_ORDER` (index 0 unused): the recurrence divides by `l`
/// twice per step, and divisions dominate its latency otherwise.
const INV: [f64; MAX_ORDER] = {
    let mut t = [0.0; MAX_ORDER];
    let mut l = 1;
    while l < MAX_ORDER {
        t[l] = 1.0 / l as f64;
        l += 1;
    }
    t
};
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

/// One prepared edge: its endpoints (unit), axis-independent geometry and
/// the weight its terms carry. A polygon's edges have weight 1 (the polygon's
/// weight is applied on accumulation); the merged boundary of many weighted
/// pieces (`sphere::BoundaryMerger`) gives each arc its own weight.
#[derive(Debug, Clone, Copy)]
pub struct Edge {
    /// First vertex `w_e`.
    pub start: DVec3,
    /// Second vertex `w_{e+1}`.
    pub end: DVec3,
    /// Quantities shared by all lobes.
    pub geometry: EdgeGeometry,
    /// Weight of the edge's terms.
    pub weight: f64,
}

impl Edge {
    /// The arc from unit `a` to unit `b` (shorter than π), or `None` when it
    /// is shorter than [`MIN_EDGE_ANGLE`] (it contributes nothing). No
    /// trigonometry beyond one `atan2`: for unit vertices `sin γ = |a×b|` and
    /// `cos γ = a·b`.
    #[must_use]
    #[inline]
    pub fn new(a: DVec3, b: DVec3, weight: f64) -> Option<Self> {
        let cross = a.cross(b);
        let s = cross.length();
        let arc = s.atan2(a.dot(b));
        if arc < MIN_EDGE_ANGLE {
            return None;
        }
        let normal = cross / s;
        let tangent = normal.cross(a);
        let c = a.dot(b);
        // Normalise (s, c) so that sin² + cos² = 1 exactly as for `arc`.
        let r = 1.0 / (s * s + c * c).sqrt(); // ≈ 1 for unit vertices: no overflow to guard
        let geometry = EdgeGeometry { normal, tangent, arc, sin_arc: s * r, cos_arc: c * r };
        Some(Self { start: a, end: b, geometry, weight })
    }
}

/// Adds `weight · Σ_e w_e c_e B_{l,e}` of arbitrary weighted `edges` to the
/// edge sums of `scratch` (not the solid angle: add `Σ w Ω` with
/// [`ZonalScratch::add_solid_angle`]). With the solid angles of a set of
/// polygons and the edges of their merged boundary, this equals accumulating
/// the polygons one by one (`S_l` is linear in both; module docs). Dispatches
/// like [`PolygonGeometry::accumulate`].
///
/// # Panics
/// If `lobes.len()` differs from the count `scratch` was opened for.
pub fn accumulate_edges(edges: &[Edge], lobes: &[DVec3], weight: f64, scratch: &mut ZonalScratch) {
    simd::dispatch(EdgeSums { edges, lobes, weight, scratch, batched_only: false });
}

/// Axis-independent preparation of one polygon, shared by all lobes.
#[derive(Debug, Clone, Default)]
pub struct PolygonGeometry {
    /// Unit vertices.
    pub vertices: SmallVec<[DVec3; 12]>,
    /// Edge `e` runs from vertex `e` to `e+1` (mod M), weight 1. Degenerate
    /// edges (arc < [`MIN_EDGE_ANGLE`]) are dropped: they contribute nothing.
    pub edges: SmallVec<[Edge; 12]>,
    /// Signed solid angle `S_0`.
    pub solid_angle: f64,
}

impl PolygonGeometry {
    /// Prepares unit vertices `w` (CCW-outside).
    pub fn set(&mut self, w: &[DVec3]) {
        self.set_with_solid_angle(w, signed_solid_angle(w));
    }

    /// [`Self::set`] when the signed solid angle of `w` is already known.
    /// No trigonometry beyond one `atan2` per edge: for unit vertices
    /// `sin γ = |a×b|` and `cos γ = a·b`.
    pub fn set_with_solid_angle(&mut self, w: &[DVec3], solid_angle: f64) {
        self.vertices.clear();
        self.vertices.extend_from_slice(w);
        self.edges.clear();
        let m = w.len();
        for e in 0..m {
            if let Some(edge) = Edge::new(w[e], w[(e + 1) % m], 1.0) {
                self.edges.push(edge);
            }
        }
        self.solid_angle = solid_angle;
    }

    /// `S_l(ω_i)` for many axes at once, `out[l * lobes.len() + i]`
    /// (band-major): [`ZonalScratch::begin`], [`Self::accumulate`] with
    /// weight 1, [`ZonalScratch::finish`]. `scratch` is reused across calls:
    /// no allocation and no clearing beyond what the order needs.
    ///
    /// # Panics
    /// If `order > MAX_ORDER` or `lobes.len() > MAX_LOBES`.
    pub fn zonal_integrals_lobes(&self, lobes: &[DVec3], order: usize, scratch: &mut ZonalScratch, out: &mut [f64]) {
        scratch.begin(order, lobes.len());
        self.accumulate_lobes(lobes, 1.0, scratch);
        scratch.finish(out);
    }

    /// Adds `weight · S_l(ω_i)` of this polygon to the running sums of
    /// `scratch` (opened by [`ZonalScratch::begin`] for `lobes.len()` axes).
    ///
    /// `S_l` is linear in the solid angle `S_0` and the edge sums
    /// `Σ_e c_e B_{l,e}` (module docs), so a weighted sum of many polygons —
    /// the BSPVT pieces of eq. 5 — costs one edge pass per polygon and a
    /// single final recurrence ([`ZonalScratch::finish`]). Uses the
    /// written-out kernel for `order ≤ SMALL_KERNEL_MAX_ORDER` and the batched
    /// recurrence above (equal results to rounding; test
    /// `auto_dispatch_equals_batched`).
    pub fn accumulate(&self, lobes: &[DVec3], weight: f64, scratch: &mut ZonalScratch) {
        scratch.omega += weight * self.solid_angle;
        accumulate_edges(&self.edges, lobes, weight, scratch);
    }

    /// [`Self::accumulate`] always in the baseline instantiation
    /// (`simd::Separate`), whatever the CPU: the second route of the
    /// fused-kernel tests.
    #[cfg(test)]
    pub(crate) fn accumulate_separate(&self, lobes: &[DVec3], weight: f64, scratch: &mut ZonalScratch) {
        scratch.omega += weight * self.solid_angle;
        simd::dispatch_separate(EdgeSums { edges: &self.edges, lobes, weight, scratch, batched_only: false });
    }

    /// The kernel of [`accumulate_edges`] for `order ≤ 4` (at most 7 lobes, at most the
    /// `B_2` step): the recurrence written out to its first steps,
    ///
    /// ```text
    /// B_1 = e + b,   e = a sin γ − b cos γ
    /// B_2 = (3/2) C_1 − (1/2) γ,   C_1 = ½ (e·(ω·w_{e+1}) + b·a + (a² + b² − 1)·γ + γ)
    /// ```
    ///
    /// on fixed 8-wide lanes of lobes (structure of arrays), so every step is
    /// one vector operation and no Legendre table is needed (`P_1(t) = t`).
    /// Generic over how `a·b + c` rounds (`crate::simd`).
    #[inline(always)]
    fn small_kernel<M: Madd>(edges: &[Edge], lobes: &[DVec3], weight: f64, scratch: &mut ZonalScratch) {
        const W: usize = 8;
        let (order, nl) = (scratch.order, scratch.nl);
        debug_assert!(order <= 4 && nl <= W && nl == lobes.len());
        if order <= 1 {
            return;
        }
        let (mut lx, mut ly, mut lz) = ([0.0f64; W], [0.0f64; W], [0.0f64; W]);
        for (i, l) in lobes.iter().enumerate() {
            (lx[i], ly[i], lz[i]) = (l.x, l.y, l.z);
        }
        let dot =
            |v: DVec3| -> [f64; W] { std::array::from_fn(|i| M::madd(lz[i], v.z, M::madd(ly[i], v.y, lx[i] * v.x))) };
        let (mut s0, mut s1, mut s2) = ([0.0f64; W], [0.0f64; W], [0.0f64; W]);
        for edge in edges {
            let (w0, w1, g, weight) = (edge.start, edge.end, &edge.geometry, weight * edge.weight);
            let gamma = g.arc;
            let (a, b, c) = (dot(w0), dot(g.tangent), dot(g.normal));
            for i in 0..W {
                let c = weight * c[i];
                let end = M::madd(a[i], g.sin_arc, -(b[i] * g.cos_arc));
                s0[i] = M::madd(c, gamma, s0[i]);
                s1[i] = M::madd(c, end + b[i], s1[i]);
            }
            if order == 4 {
                let z1 = dot(w1);
                for i in 0..W {
                    let c = weight * c[i];
                    let end = M::madd(a[i], g.sin_arc, -(b[i] * g.cos_arc));
                    let q = M::madd(b[i], b[i], a[i] * a[i]) - 1.0;
                    let c1 = 0.5 * (M::madd(q, gamma, M::madd(b[i], a[i], end * z1[i])) + gamma);
                    s2[i] = M::madd(c, M::madd(1.5, c1, -(0.5 * gamma)), s2[i]);
                }
            }
        }
        let sum_cb = &mut scratch.sum_cb;
        for i in 0..nl {
            sum_cb[i] += s0[i];
            if order >= 3 {
                sum_cb[nl + i] += s1[i];
            }
            if order == 4 {
                sum_cb[2 * nl + i] += s2[i];
            }
        }
    }

    /// [`Self::accumulate`] for any order, register-blocked: the lobes are
    /// taken [`LANES`] at a time as fixed-width lanes (structure of arrays,
    /// zero-padded), and for each edge the whole band recurrence runs with
    /// its state — `B_{l−1}, B_{l−2}, D_{l−1}, D_{l−2}` and the Legendre
    /// values `P_{l−1}(ω·w_e)`, `P_{l−1}(ω·w_{e+1})`, advanced by Bonnet's
    /// recurrence in the same loop — held in lane arrays, so every step is a
    /// few vector operations with no table traffic. The independent lanes
    /// interleave the sequential dependency chain of each recurrence.
    ///
    /// # Panics
    /// If `lobes.len()` differs from the count `scratch` was opened for.
    fn accumulate_lobes(&self, lobes: &[DVec3], weight: f64, scratch: &mut ZonalScratch) {
        scratch.omega += weight * self.solid_angle;
        simd::dispatch(EdgeSums { edges: &self.edges, lobes, weight, scratch, batched_only: true });
    }

    /// The batched kernel, generic over how `a·b + c` rounds (`crate::simd`).
    #[inline(always)]
    fn batched_kernel<M: Madd>(edges: &[Edge], lobes: &[DVec3], weight: f64, scratch: &mut ZonalScratch) {
        const L: usize = LANES;
        let (order, nl) = (scratch.order, scratch.nl);
        assert_eq!(nl, lobes.len(), "ZonalScratch opened for {nl} lobes");
        if order <= 1 {
            return;
        }
        let nb = order - 1; // B bands needed: 0 … order−2
        for first in (0..nl).step_by(L) {
            let count = L.min(nl - first);
            let (mut lx, mut ly, mut lz) = ([0.0f64; L], [0.0f64; L], [0.0f64; L]);
            for (j, w) in lobes[first..first + count].iter().enumerate() {
                (lx[j], ly[j], lz[j]) = (w.x, w.y, w.z);
            }
            let dot = |v: DVec3| -> [f64; L] {
                std::array::from_fn(|j| M::madd(lz[j], v.z, M::madd(ly[j], v.y, lx[j] * v.x)))
            };
            // Σ_e c_e B_{l,e} for this block of lanes.
            let mut acc = [[0.0f64; L]; MAX_ORDER];
            for edge in edges {
                let (w0, w1, g, weight) = (edge.start, edge.end, &edge.geometry, weight * edge.weight);
                let gamma = g.arc;
                let (a, b, mut c, z1) = (dot(w0), dot(g.tangent), dot(g.normal), dot(w1));
                let (mut end, mut q) = ([0.0; L], [0.0; L]);
                let (mut bm2, mut bm1, mut dm2, mut dm1) = ([gamma; L], [0.0; L], [0.0; L], [gamma; L]);
                for j in 0..L {
                    // The weight rides on c_e: every edge sum is Σ_e c_e (…).
                    c[j] *= weight;
                    end[j] = M::madd(a[j], g.sin_arc, -(b[j] * g.cos_arc));
                    q[j] = M::madd(b[j], b[j], a[j] * a[j]) - 1.0;
                    bm1[j] = end[j] + b[j];
                    acc[0][j] = M::madd(c[j], gamma, acc[0][j]);
                }
                if nb == 1 {
                    continue;
                }
                for j in 0..L {
                    acc[1][j] = M::madd(c[j], bm1[j], acc[1][j]);
                }
                // P_{l−1} and P_{l−2} at ω·w_{e+1} (pa) and ω·w_e (pb), from l = 2.
                let (mut pa, mut pa2, mut pb, mut pb2) = (z1, [1.0; L], a, [1.0; L]);
                for l in 2..nb {
                    let il = INV[l];
                    let (k1, k2, k3) = ((l - 1) as f64, (2 * l - 1) as f64 * il, (l - 1) as f64 * il);
                    let k4 = (2 * l - 1) as f64;
                    let row = &mut acc[l];
                    for j in 0..L {
                        let cl = M::madd(k1, bm2[j], M::madd(q[j], dm1[j], M::madd(b[j], pb[j], end[j] * pa[j]))) * il;
                        let bl = M::madd(k2, cl, -(k3 * bm2[j]));
                        let dl = M::madd(k4, bm1[j], dm2[j]);
                        row[j] = M::madd(c[j], bl, row[j]);
                        bm2[j] = bm1[j];
                        bm1[j] = bl;
                        dm2[j] = dm1[j];
                        dm1[j] = dl;
                        // Bonnet: P_l = ((2l−1) t P_{l−1} − (l−1) P_{l−2}) / l.
                        let na = M::madd(k2 * z1[j], pa[j], -(k3 * pa2[j]));
                        let nb_ = M::madd(k2 * a[j], pb[j], -(k3 * pb2[j]));
                        pa2[j] = pa[j];
                        pa[j] = na;
                        pb2[j] = pb[j];
                        pb[j] = nb_;
                    }
                }
            }
            for (l, row) in acc.iter().enumerate().take(nb) {
                let out = &mut scratch.sum_cb[l * nl + first..l * nl + first + count];
                for (o, v) in out.iter_mut().zip(row) {
                    *o += v;
                }
            }
        }
    }

    /// [`Self::zonal_integrals_lobes`] output (band-major) through
    /// [`Self::accumulate`]'s order-dependent dispatch.
    pub fn zonal_integrals_auto(&self, lobes: &[DVec3], order: usize, scratch: &mut ZonalScratch, out: &mut [f64]) {
        scratch.begin(order, lobes.len());
        self.accumulate(lobes, 1.0, scratch);
        scratch.finish(out);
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
        let mut p_first = [0.0f64; MAX_ORDER];
        let mut p_next = [0.0f64; MAX_ORDER];
        for edge in &self.edges {
            let (w0, w1, g) = (edge.start, edge.end, &edge.geometry);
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
                let cl = (end * p_next[l - 1] + b * p_first[l - 1] + q * d_lm1 + (lf - 1.0) * b_lm2) / lf;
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
            out[l] = (2.0 * lf - 1.0) * k * sum_cb[l - 1] + (lf - 2.0) * (lf - 1.0) * k * out[l - 2];
        }
    }
}

/// The edge sums of [`accumulate_edges`] as a [`Kernel`] for
/// `simd::dispatch`: the small kernel for `order ≤ SMALL_KERNEL_MAX_ORDER`
/// unless `batched_only`, the batched one otherwise.
struct EdgeSums<'a> {
    edges: &'a [Edge],
    lobes: &'a [DVec3],
    weight: f64,
    scratch: &'a mut ZonalScratch,
    batched_only: bool,
}

impl Kernel for EdgeSums<'_> {
    type Output = ();
    #[inline(always)]
    fn run<M: Madd>(self) {
        let EdgeSums { edges, lobes, weight, scratch, batched_only } = self;
        if !batched_only && scratch.order <= super::SMALL_KERNEL_MAX_ORDER {
            PolygonGeometry::small_kernel::<M>(edges, lobes, weight, scratch);
        } else {
            PolygonGeometry::batched_kernel::<M>(edges, lobes, weight, scratch);
        }
    }
}

/// Running weighted sums of the zonal recurrence over any number of
/// polygons ([`PolygonGeometry::accumulate`]), and its reusable buffers:
/// `Σ_j w_j S_0(P_j)` and `Σ_j w_j Σ_e c_e B_{l,e}` per lobe and band.
#[derive(Debug, Clone, Default)]
pub struct ZonalScratch {
    order: usize,
    nl: usize,
    omega: f64,
    sum_cb: Vec<f64>,
}

impl ZonalScratch {
    /// Opens empty sums for bands `l < order` along `nl` axes.
    ///
    /// # Panics
    /// If `order > MAX_ORDER` or `nl > MAX_LOBES`.
    pub fn begin(&mut self, order: usize, nl: usize) {
        assert!(order <= MAX_ORDER && nl <= MAX_LOBES, "order {order} / {nl} lobes out of range");
        self.order = order;
        self.nl = nl;
        self.omega = 0.0;
        let need = order.saturating_sub(1) * nl;
        if self.sum_cb.len() < need {
            self.sum_cb.resize(need, 0.0);
        }
        self.sum_cb[..need].fill(0.0);
    }

    /// Adds `w·Ω` to `S_0` (the solid-angle half of accumulating a polygon
    /// whose edges go through [`accumulate_edges`]).
    pub fn add_solid_angle(&mut self, weighted_solid_angle: f64) {
        self.omega += weighted_solid_angle;
    }

    /// The accumulated `Σ_j w_j S_l(P_j; ω_i)` into `out[l * nl + i]`
    /// (band-major, `order · nl` entries): the band recurrence of the module
    /// docs applied once to the summed inputs.
    pub fn finish(&self, out: &mut [f64]) {
        let (order, nl) = (self.order, self.nl);
        if order == 0 {
            return;
        }
        out[..nl].fill(self.omega);
        if order == 1 {
            return;
        }
        for i in 0..nl {
            out[nl + i] = 0.5 * self.sum_cb[i];
        }
        for l in 2..order {
            let lf = l as f64;
            let k = 1.0 / (lf * (lf + 1.0));
            let (ka, kb) = ((2.0 * lf - 1.0) * k, (lf - 2.0) * (lf - 1.0) * k);
            for i in 0..nl {
                out[l * nl + i] = ka * self.sum_cb[(l - 1) * nl + i] + kb * out[(l - 2) * nl + i];
            }
        }
    }
}
