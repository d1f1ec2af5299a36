//! Binary Space Partitioning Visibility Trees (Okuno & Iwasaki; paper §3.2;
//! `docs/method.md` §2.1–§2.4): construction and flat storage.
//!
//! # Construction (ours: best-gain splits, `docs/method.md` §2.4.5)
//!
//! Per face, the samples `{(d_i, w_i, V_i)}` and candidate lines `L`. The
//! samples are the texel centres (`w_i = dω_i`) and, with boundary
//! refinement ([`TreeSettings::refine_steps`] > 0, [`super::boundary`],
//! `docs/method.md` §2.4.6), the traced bisection points between disagreeing
//! neighbours (`w_i =` [`EXTRA_SAMPLE_WEIGHT`] `·` the solid angle of the
//! nearer texel). `build(Q, depth)` over the samples in the region `Q`:
//!
//! * `W = Σw`, `μ = Σ w V / W`, `σ² = Σ w (V − μ)² / W` (solid-angle weighted);
//! * leaf if `σ² < τ`, fewer than `n_min` samples, or `depth ≥ d_max`; the
//!   leaf stores `V̄ = μ`, snapped to 0 (`μ ≤ ε0`) or 1 (`μ ≥ 1 − ε0`);
//! * otherwise the candidate with the smallest weighted SSE after the split,
//!   `W_L σ_L² + W_R σ_R²`, among those that leave samples on both sides. If
//!   the best gain is below [`LOCAL_REDETECT_FRACTION`] of `W σ²` the
//!   boundary points of `Q`'s texels are re-run through the line detector
//!   (local re-detection) and those lines join the contest — with
//!   refinement the points are the refined crossings, and the chords through
//!   pairs of crossings at most [`CHORD_MAX_TEXELS`] apart join too (in
//!   regions with at most [`CHORD_MAX_POINTS`] crossings); if still no line
//!   cuts `Q`, axis-aligned lines on texel borders are the fallback.
//!
//! Without refinement the samples are the texel centres alone and this is
//! the construction of `docs/method.md` §2.4.5.
//!
//! Candidate lines are rounded to the stored `f32` plane normal **before**
//! they are evaluated, and samples are assigned by the same `N·d ≥ 0` test as
//! queries, so the tree answers exactly what it was built from.
//!
//! # Storage
//!
//! One `Vec<PlaneNode>` for all vertices plus `roots[6·v + face]`. A
//! [`PlaneNode`] is 16 bytes: three `f32` and one `u32` link. Internal nodes
//! hold the plane normal `N = sin θ·U_f − cos θ·V_f + c·W_f` and the index of
//! child 0; child 1 is the next node. Child 0 ↔ `N·d < 0`, child 1 ↔
//! `N·d ≥ 0` (`ARCHITECTURE.md` § Conventions). Leaves hold `V̄` in the
//! first float. The render-time traversal reads the same nodes
//! (`polylight_math::sphere::TreeScratch::split`).

use super::boundary::ExtraSample;
use super::cubemap::TexelTable;
use super::edges::{BoundaryTexel, EdgeSettings, FaceLine, with_detector};
use crate::storage::Slab;
use glam::{DVec3, Vec3};
use polylight_math::cubemap::{face_of, omega};
use polylight_math::simd::{Kernel, Madd, dispatch};
use polylight_math::sphere::{
    NodeKind, PlaneNode, SphericalPolygon, Verts, leaf_index, split_by_plane, validate_nodes,
};
use wide::{CmpGe, f64x4};

/// If the best global candidate removes less than this fraction of a
/// region's weighted SSE, lines are re-detected from the region's own
/// boundary texels (global top-K candidates are dominated by the longest
/// boundaries and can miss short ones).
pub const LOCAL_REDETECT_FRACTION: f64 = 0.5;

/// The three kinds of leaf of the original file format (counted in
/// [`BspvtStats`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum LeafKind {
    /// `V̄ = 0`.
    Invisible,
    /// `V̄ = 1`.
    Visible,
    /// `0 < V̄ < 1`.
    Partial,
}

impl LeafKind {
    /// The kind of a leaf of mean visibility `value`.
    #[must_use]
    pub fn of(value: f32) -> Self {
        if value <= 0.0 {
            Self::Invisible
        } else if value >= 1.0 {
            Self::Visible
        } else {
            Self::Partial
        }
    }
}

/// A leaf of mean visibility `value`, clamped to `[0, 1]`.
fn leaf(value: f32) -> PlaneNode {
    PlaneNode::leaf(value.clamp(0.0, 1.0))
}

/// Construction parameters (`docs/method.md` §2.4.5).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TreeSettings {
    /// Variance threshold `τ`: a region with `σ² < τ` becomes a leaf. For binary
    /// `V`, `σ² = μ(1 − μ)`, so the minority share of a leaf is ≲ τ.
    pub threshold: f64,
    /// `n_min`: regions with fewer samples (texel centres plus refinement
    /// samples) become leaves.
    pub min_texels: usize,
    /// `d_max`: maximum depth of a face tree.
    pub max_depth: usize,
    /// `ε0`: means within this of 0 or 1 are snapped.
    pub snap: f64,
    /// Line detector parameters.
    pub edges: EdgeSettings,
    /// Boundary refinement: bisection rays per pair of disagreeing
    /// 4-neighbour texels ([`super::boundary`], `docs/method.md` §2.4.6); 0
    /// builds from the cube map alone, as the paper. Absent from settings
    /// written before it existed, which were made without refinement: 0
    /// there.
    #[serde(default)]
    pub refine_steps: usize,
}

/// Default [`TreeSettings::refine_steps`]. Measured on the quick dragon
/// scene (R = 16, `docs/perf.md` § Boundary refinement): against the
/// per-vertex reference at n = 16 the RMSE falls from 3.8e-3 to 2.1e-3
/// (below the SH-visibility baseline's 3.5e-3) for 12 % more rays and 6 %
/// larger trees; 1 step takes 78 % and 3 steps 108 % of that gain.
pub const DEFAULT_REFINE_STEPS: usize = 2;

/// Largest accepted [`TreeSettings::refine_steps`]: 8 steps locate a
/// crossing to 2⁻⁹ texel, beyond any measured gain (`docs/perf.md`); the cap
/// bounds the extra rays, `steps` per disagreeing texel pair.
pub const MAX_REFINE_STEPS: usize = 8;

impl Default for TreeSettings {
    /// `τ = 1e-3`, `n_min = 4`, `d_max = 24`, `ε0 = 1e-3` (ours; the paper gives
    /// no values): with binary `V` a leaf's minority share is then at most ~0.1 %;
    /// [`DEFAULT_REFINE_STEPS`] bisection rays per disagreeing texel pair.
    fn default() -> Self {
        Self {
            threshold: 1e-3,
            min_texels: 4,
            max_depth: 24,
            snap: 1e-3,
            edges: EdgeSettings::default(),
            refine_steps: DEFAULT_REFINE_STEPS,
        }
    }
}

/// Snaps a mean to the leaf value (`docs/method.md` §2.4.5).
#[must_use]
pub fn snap_mean(mu: f64, eps0: f64) -> f32 {
    if mu <= eps0 {
        0.0
    } else if mu >= 1.0 - eps0 {
        1.0
    } else {
        mu as f32
    }
}

/// Inputs of one face tree.
#[derive(Debug)]
pub struct FaceInput<'a> {
    /// Face id.
    pub face: usize,
    /// The face's `R²` visibility values (index `j·R + i`).
    pub values: &'a [f32],
    /// Texel geometry.
    pub table: &'a TexelTable,
    /// Candidate lines (image or exact mode, plus the horizon).
    pub candidates: &'a [FaceLine],
    /// The points the line detector fits when a region is re-detected
    /// locally: the face's boundary texels, or with boundary refinement its
    /// crossings ([`super::boundary`]); `id` is the face texel that owns each
    /// (several points may share one).
    pub boundary: &'a [BoundaryTexel],
    /// The traced refinement samples (empty without refinement).
    pub extra: &'a [ExtraSample],
    /// `boundary` holds refined crossings: local re-detection also tries
    /// the chords through neighbouring crossings (module docs,
    /// [`CHORD_MAX_TEXELS`]).
    pub crossings: bool,
}

/// Weight of a refinement sample, as a multiple of its owner texel's solid
/// angle. The samples lie within a texel of the boundary, where they are as
/// informative as the centres; with this weight a split that misclassifies
/// one costs as much as one that misclassifies a texel centre.
pub const EXTRA_SAMPLE_WEIGHT: f64 = 1.0;

/// Chords through two crossings are tried only in regions with at most
/// this many crossings (the pairs grow quadratically; deep regions, where
/// the chords matter, have few).
pub const CHORD_MAX_POINTS: usize = 48;

/// Chords join crossings at most this many texels apart: neighbours along
/// one boundary are 1 to √2 texels apart on a staircase.
pub const CHORD_MAX_TEXELS: f64 = 1.5;

/// The samples of one face in structure-of-arrays form, permuted in place
/// so that every region of the recursion is a contiguous range.
#[derive(Default)]
struct Samples {
    x: Vec<f64>,
    y: Vec<f64>,
    z: Vec<f64>,
    /// Weight `w`.
    w: Vec<f64>,
    /// `w·V`.
    wv: Vec<f64>,
    /// `w·V·V`.
    wvv: Vec<f64>,
    /// `V`.
    v: Vec<f64>,
    /// Face texel id (`j·R + i`) of a centre sample, [`NO_TEXEL`] for a
    /// refinement sample.
    texel: Vec<u32>,
}

/// [`Samples::texel`] of refinement samples.
const NO_TEXEL: u32 = u32::MAX;

/// Sample weights and their products with `V` are rounded to multiples of
/// this, `2⁻⁴⁶` sr, so that every moment sum of the construction is exact in
/// `f64` and therefore independent of the order it is added in (which lets
/// the tree builder add its split sums in SIMD lanes). Exactness holds
/// while partial sums stay below `2⁵³` quanta = 128 sr: a face's samples
/// weigh at most its
/// `4π/6` sr of texel centres plus, with boundary refinement, at most
/// `2R(R−1)·`[`MAX_REFINE_STEPS`] bisection
/// samples of at most a texel's `4/R²` sr each (× [`EXTRA_SAMPLE_WEIGHT`]),
/// i.e. below 67 sr. The rounding changes a weight by at most `2⁻⁴⁷` sr,
/// a relative `10⁻⁸` even for the smallest texel (a corner one, 7·10⁻⁷ sr)
/// at the largest resolution ([`super::precompute::MAX_RESOLUTION`]).
pub const WEIGHT_QUANTUM: f64 = 1.0 / (1u64 << 46) as f64;

/// `x` rounded to the nearest multiple of [`WEIGHT_QUANTUM`] (exact: scaling
/// by a power of two is exact, and so is rounding to an integer).
fn quantize(x: f64) -> f64 {
    (x / WEIGHT_QUANTUM).round() * WEIGHT_QUANTUM
}

impl Samples {
    fn push(&mut self, d: DVec3, w: f64, v: f64, texel: u32) {
        let w = quantize(w);
        self.x.push(d.x);
        self.y.push(d.y);
        self.z.push(d.z);
        self.w.push(w);
        // For V ∈ {0, 1} both products are exactly `w` or 0.
        self.wv.push(quantize(w * v));
        self.wvv.push(quantize(w * v * v));
        self.v.push(v);
        self.texel.push(texel);
    }

    fn len(&self) -> usize {
        self.x.len()
    }

    fn clear(&mut self) {
        for f in [&mut self.x, &mut self.y, &mut self.z, &mut self.w, &mut self.wv, &mut self.wvv, &mut self.v] {
            f.clear();
        }
        self.texel.clear();
    }

    /// `N·d` of sample `k`, in the order of `DVec3::dot`.
    #[inline]
    fn dot(&self, n: DVec3, k: usize) -> f64 {
        n.x * self.x[k] + n.y * self.y[k] + n.z * self.z[k]
    }

    /// Stable partition of `range` into `N·d < 0` (first; child 0) and
    /// `N·d ≥ 0` (child 1), keeping the order within each side; returns the
    /// split point.
    fn partition(&mut self, range: std::ops::Range<usize>, n: DVec3, scratch: &mut Scratch) -> usize {
        let order = &mut scratch.order;
        order.clear();
        // Child 1 is `N·d ≥ 0`; everything else (NaN too) is child 0.
        let right = |k: usize| self.dot(n, k) >= 0.0;
        order.extend(range.clone().filter(|&k| !right(k)));
        let mid = range.start + order.len();
        order.extend(range.clone().filter(|&k| right(k)));
        for f in [&mut self.x, &mut self.y, &mut self.z, &mut self.w, &mut self.wv, &mut self.wvv, &mut self.v] {
            permute(&mut f[range.clone()], order, range.start, &mut scratch.f);
        }
        permute(&mut self.texel[range.clone()], order, range.start, &mut scratch.u);
        mid
    }
}

/// Reusable buffers of [`Samples::partition`].
#[derive(Default)]
struct Scratch {
    order: Vec<usize>,
    f: Vec<f64>,
    u: Vec<u32>,
}

/// `v[i] = old v[order[i] − offset]`.
fn permute<T: Copy>(v: &mut [T], order: &[usize], offset: usize, tmp: &mut Vec<T>) {
    tmp.clear();
    tmp.extend(order.iter().map(|&k| v[k - offset]));
    v.copy_from_slice(tmp);
}

struct Builder<'a> {
    input: &'a FaceInput<'a>,
    settings: &'a TreeSettings,
    samples: Samples,
    /// Scratch: texels of the region being re-detected.
    in_region: Vec<bool>,
    /// Scratch of [`Samples::partition`].
    scratch: Scratch,
    /// The planes that cut each active region, regions' lists stacked.
    planes: Vec<Plane>,
    nodes: Vec<PlaneNode>,
    /// Every sample's `V` is 0 or 1 (no supersampling): `w·V² = w·V`.
    binary: bool,
}

type Plane = (Vec3, DVec3);

/// The candidate's plane rounded to the stored `f32`, and widened back.
fn rounded_plane(line: &FaceLine, face: usize) -> (Vec3, DVec3) {
    let nf = line.plane(face).as_vec3();
    (nf, nf.as_dvec3())
}

/// Builds the tree of one face and appends its nodes to `out`; returns the
/// root's index in `out`. Node links are indices into `out`.
pub fn build_face_tree(input: &FaceInput<'_>, settings: &TreeSettings, out: &mut Vec<PlaneNode>) -> u32 {
    let r = input.table.resolution();
    let n = r * r;
    let base = input.face * n;
    let root = out.len() as u32;
    // Uniform faces (the common case) need no texel tables.
    let first = input.values[0];
    if input.extra.is_empty() && input.values.iter().all(|&v| v == first) {
        out.push(leaf(snap_mean(f64::from(first), settings.snap)));
        return root;
    }
    // The buffers of the previous face tree built on this thread.
    let mut bufs = BUFFERS.with(std::cell::RefCell::take);
    let mut samples = std::mem::take(&mut bufs.samples);
    samples.clear();
    for t in 0..n {
        samples.push(input.table.dir(base + t), input.table.solid_angle(t), f64::from(input.values[t]), t as u32);
    }
    for e in input.extra {
        let w = EXTRA_SAMPLE_WEIGHT * input.table.solid_angle(e.owner as usize);
        samples.push(e.dir, w, f64::from(u8::from(e.visible)), NO_TEXEL);
    }
    let count = samples.len();
    let binary = samples.v.iter().all(|&v| v == 0.0 || v == 1.0);
    let (mut in_region, mut planes, mut nodes) = (bufs.in_region, bufs.planes, bufs.nodes);
    in_region.clear();
    in_region.resize(n, false);
    planes.clear();
    planes.extend(input.candidates.iter().map(|l| rounded_plane(l, input.face)));
    nodes.clear();
    nodes.push(leaf(0.0));
    let mut b = Builder { binary, input, settings, samples, in_region, scratch: bufs.scratch, planes, nodes };
    let all = b.planes.len();
    b.build(0, 0..count, 0..all, 0);
    out.extend(b.nodes.iter().map(|nd| nd.shifted(root)));
    let bufs =
        Buffers { samples: b.samples, in_region: b.in_region, scratch: b.scratch, planes: b.planes, nodes: b.nodes };
    BUFFERS.with(|cell| *cell.borrow_mut() = bufs);
    root
}

/// [`Builder`]'s buffers, kept per thread from one face tree to the next so
/// that building allocates nothing once they have grown (the results do not
/// depend on them: every buffer is cleared or overwritten before use).
#[derive(Default)]
struct Buffers {
    samples: Samples,
    in_region: Vec<bool>,
    scratch: Scratch,
    planes: Vec<Plane>,
    nodes: Vec<PlaneNode>,
}

thread_local! {
    static BUFFERS: std::cell::RefCell<Buffers> = std::cell::RefCell::new(Buffers::default());
}

#[derive(Clone, Copy)]
struct Moments {
    w: f64,
    s: f64,
    q: f64,
    count: usize,
}

impl Moments {
    fn sse(&self) -> f64 {
        if self.w > 0.0 { (self.q - self.s * self.s / self.w).max(0.0) } else { 0.0 }
    }
}

/// SIMD lanes of [`positive_moments`] (independent partial sums, which also
/// break the chain of dependent additions).
const LANES: usize = 4;

/// Moments of the samples with `N·d ≥ 0` (`d = (x, y, z)`, `N·d` in the
/// order of `DVec3::dot`). `wvv = None`: every `V` is 0 or 1, so
/// `w·V² = w·V` and the `q` sum equals the `s` sum. All terms are multiples
/// of [`WEIGHT_QUANTUM`], so the lane sums and their total are exact.
struct PositiveMoments<'a> {
    n: DVec3,
    d: [&'a [f64]; 3],
    w: &'a [f64],
    wv: &'a [f64],
    wvv: Option<&'a [f64]>,
}

impl Kernel for PositiveMoments<'_> {
    type Output = Moments;
    #[inline(always)]
    fn run<M: Madd>(self) -> Moments {
        positive_moments(self.n, self.d, self.w, self.wv, self.wvv)
    }
}

#[inline(always)]
fn positive_moments(n: DVec3, [x, y, z]: [&[f64]; 3], w: &[f64], wv: &[f64], wvv: Option<&[f64]>) -> Moments {
    match wvv {
        None => lanes::<false>(n, [x, y, z], w, wv, wv),
        Some(q) => lanes::<true>(n, [x, y, z], w, wv, q),
    }
}

/// The lane sums of [`positive_moments`]; `Q`: sum `wvv` too (else `q = s`).
/// `N·d` is `(n.x·x + n.y·y) + n.z·z` with separate roundings in every
/// lane, as `DVec3::dot` computes it for the queries.
#[inline(always)]
fn lanes<const Q: bool>(n: DVec3, [x, y, z]: [&[f64]; 3], w: &[f64], wv: &[f64], wvv: &[f64]) -> Moments {
    let len = x.len();
    let (x, y, z, w, wv, wvv) = (&x[..len], &y[..len], &z[..len], &w[..len], &wv[..len], &wvv[..len]);
    let zero = f64x4::ZERO;
    let (mut aw, mut asum, mut aq, mut ac) = (zero, zero, zero, zero);
    let (nx, ny, nz, one) = (f64x4::splat(n.x), f64x4::splat(n.y), f64x4::splat(n.z), f64x4::ONE);
    let body = len - len % LANES;
    let v4 = |a: &[f64], k: usize| f64x4::from([a[k], a[k + 1], a[k + 2], a[k + 3]]);
    let mut k = 0;
    while k < body {
        let d = nx * v4(x, k) + ny * v4(y, k) + nz * v4(z, k);
        // All ones where N·d ≥ 0 (false for NaN), all zeros elsewhere.
        let on = d.cmp_ge(zero);
        aw += on & v4(w, k);
        asum += on & v4(wv, k);
        if Q {
            aq += on & v4(wvv, k);
        }
        ac += on & one;
        k += LANES;
    }
    let (mut tw, mut ts, mut tq, mut tc) = (0.0, 0.0, 0.0, 0usize);
    for i in body..len {
        if n.x * x[i] + n.y * y[i] + n.z * z[i] >= 0.0 {
            tw += w[i];
            ts += wv[i];
            tq += wvv[i];
            tc += 1;
        }
    }
    let add = |a: f64x4| {
        let a = a.to_array();
        (a[0] + a[1]) + (a[2] + a[3])
    };
    let s = add(asum) + ts;
    Moments { w: add(aw) + tw, s, q: if Q { add(aq) + tq } else { s }, count: add(ac) as usize + tc }
}

impl Builder<'_> {
    /// Moments of the samples of `range`, all of them or (with `plane`)
    /// those with `N·d ≥ 0`. Every term is a multiple of
    /// [`WEIGHT_QUANTUM`] and every sum is exact, so the lanes below add in
    /// any order and give the same bits as one sequential sum would.
    fn moments(&self, range: std::ops::Range<usize>, plane: Option<DVec3>) -> Moments {
        let s = &self.samples;
        match plane {
            None => {
                let mut m = Moments { w: 0.0, s: 0.0, q: 0.0, count: range.len() };
                for k in range {
                    m.w += s.w[k];
                    m.s += s.wv[k];
                    m.q += s.wvv[k];
                }
                m
            }
            Some(n) => {
                let r = range;
                // The AVX2 instantiation is bit-identical to the baseline
                // one: the kernel has no `a·b + c` to fuse (`Madd` unused).
                dispatch(PositiveMoments {
                    n,
                    d: [&s.x[r.clone()], &s.y[r.clone()], &s.z[r.clone()]],
                    w: &s.w[r.clone()],
                    wv: &s.wv[r.clone()],
                    wvv: (!self.binary).then(|| &s.wvv[r]),
                })
            }
        }
    }

    /// The best plane among `self.planes[candidates]` for the samples of
    /// `range` (cost, plane); only planes leaving samples on both sides
    /// count, and those are pushed onto `self.planes` (a plane that does not
    /// cut a region cannot cut its parts, so children only test these).
    fn best_of(
        &mut self,
        range: std::ops::Range<usize>,
        total: &Moments,
        candidates: std::ops::Range<usize>,
    ) -> Option<(f64, Plane)> {
        let len = range.len();
        let mut best: Option<(f64, Plane)> = None;
        for i in candidates {
            let (nf, nd) = self.planes[i];
            let pos = self.moments(range.clone(), Some(nd));
            if pos.count == 0 || pos.count == len {
                continue;
            }
            self.planes.push((nf, nd));
            let neg = Moments { w: total.w - pos.w, s: total.s - pos.s, q: total.q - pos.q, count: len - pos.count };
            let cost = pos.sse() + neg.sse();
            if best.is_none_or(|(bc, _)| cost < bc) {
                best = Some((cost, (nf, nd)));
            }
        }
        best
    }

    /// Appends `lines` as planes and returns their range in `self.planes`.
    fn push_lines(&mut self, lines: &[FaceLine]) -> std::ops::Range<usize> {
        let start = self.planes.len();
        let face = self.input.face;
        self.planes.extend(lines.iter().map(|l| rounded_plane(l, face)));
        start..self.planes.len()
    }

    /// Lines re-detected from the points owned by the region's texels, plus
    /// the chords through neighbouring crossings (when the points are
    /// refined crossings).
    fn local_lines(&mut self, range: std::ops::Range<usize>) -> Vec<FaceLine> {
        for k in range.clone() {
            let t = self.samples.texel[k];
            if t != NO_TEXEL {
                self.in_region[t as usize] = true;
            }
        }
        let local: Vec<BoundaryTexel> =
            self.input.boundary.iter().filter(|b| self.in_region[b.id as usize]).copied().collect();
        for k in range {
            let t = self.samples.texel[k];
            if t != NO_TEXEL {
                self.in_region[t as usize] = false;
            }
        }
        let r = self.input.table.resolution();
        let mut lines = with_detector(r, &self.settings.edges, |d| d.detect(&local));
        if self.input.crossings && local.len() <= CHORD_MAX_POINTS {
            let texel = 2.0 / r as f64;
            let max2 = (CHORD_MAX_TEXELS * texel).powi(2);
            for (k, a) in local.iter().enumerate() {
                for b in &local[k + 1..] {
                    let (dx, dy) = (b.x - a.x, b.y - a.y);
                    let d2 = dx * dx + dy * dy;
                    if d2 <= max2
                        && let Some(l) = FaceLine::from_abc(dy, -dx, dx * a.y - dy * a.x)
                    {
                        lines.push(l);
                    }
                }
            }
        }
        lines
    }

    /// Builds the subtree of the samples `range` into node `slot`;
    /// `self.planes[candidates]` are the planes that cut the parent.
    fn build(&mut self, slot: usize, range: std::ops::Range<usize>, candidates: std::ops::Range<usize>, depth: usize) {
        let total = self.moments(range.clone(), None);
        let mu = total.s / total.w;
        let mut sse = 0.0;
        for k in range.clone() {
            let d = self.samples.v[k] - mu;
            sse += self.samples.w[k] * d * d;
        }
        let var = sse / total.w;
        let st = self.settings;
        if var < st.threshold || range.len() < st.min_texels || depth >= st.max_depth {
            self.nodes[slot] = leaf(snap_mean(mu, st.snap));
            return;
        }
        let cutting = self.planes.len();
        let mut best = self.best_of(range.clone(), &total, candidates);
        if best.is_none_or(|(c, _)| sse - c < LOCAL_REDETECT_FRACTION * sse) {
            let lines = self.local_lines(range.clone());
            let local = self.push_lines(&lines);
            let mark = self.planes.len();
            if let Some(b) = self.best_of(range.clone(), &total, local.clone())
                && best.is_none_or(|(c, _)| b.0 < c)
            {
                best = Some(b);
            }
            // Keep only the cutting planes: move those found among the local
            // lines down over the lines themselves.
            self.planes.copy_within(mark.., local.start);
            self.planes.truncate(self.planes.len() - (mark - local.start));
        }
        if best.is_none() {
            // Fallback: axis-aligned lines on texel borders.
            let r = self.input.table.resolution();
            let lines: Vec<FaceLine> = (1..r)
                .flat_map(|k| {
                    let x = -1.0 + 2.0 * k as f64 / r as f64;
                    [FaceLine::from_abc(1.0, 0.0, -x), FaceLine::from_abc(0.0, 1.0, -x)]
                })
                .flatten()
                .collect();
            let fallback = self.push_lines(&lines);
            let mark = self.planes.len();
            best = self.best_of(range.clone(), &total, fallback.clone());
            self.planes.copy_within(mark.., fallback.start);
            self.planes.truncate(self.planes.len() - (mark - fallback.start));
        }
        let Some((_, (nf, nd))) = best else {
            self.nodes[slot] = leaf(snap_mean(mu, st.snap));
            self.planes.truncate(cutting);
            return;
        };
        let mid = self.samples.partition(range.clone(), nd, &mut self.scratch);
        let child = self.nodes.len();
        self.nodes.push(leaf(0.0));
        self.nodes.push(leaf(0.0));
        self.nodes[slot] = PlaneNode::split(nf, child as u32);
        let cut = cutting..self.planes.len();
        self.build(child, range.start..mid, cut.clone(), depth + 1);
        self.build(child + 1, mid..range.end, cut, depth + 1);
        self.planes.truncate(cutting);
    }
}

/// All vertices' trees: one flat node array plus `roots[6·v + face]`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Bspvt {
    nodes: Slab<PlaneNode>,
    roots: Slab<u32>,
}

/// A leaf's cell on its face: a convex polygon of unnormalised directions
/// (vertex order as produced by the splits; CW-outside on these left-handed
/// faces — re-orient with `SphericalPolygon::from_clipped`).
#[derive(Debug, Clone)]
pub struct LeafCell {
    /// Cell vertices (3-D, on the face plane `W_f·d = 1` or its cuts).
    pub vertices: Verts,
    /// `V̄`.
    pub value: f32,
    /// Depth of the leaf (root = 0).
    pub depth: usize,
}

/// Tree statistics (the counters of the original loader, `docs/method.md` §2.1).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct BspvtStats {
    /// Vertices.
    pub vertices: usize,
    /// All nodes.
    pub nodes: usize,
    /// Internal nodes.
    pub internal: usize,
    /// Leaves with `V̄ = 0`.
    pub leaves_invisible: usize,
    /// Leaves with `V̄ = 1`.
    pub leaves_visible: usize,
    /// Leaves with `0 < V̄ < 1`.
    pub leaves_partial: usize,
    /// Deepest leaf.
    pub max_depth: usize,
    /// Mean leaf depth over all leaves.
    pub mean_leaf_depth: f64,
    /// Most leaves in one face tree.
    pub max_leaves_per_face: usize,
    /// Bytes of the in-memory storage (nodes + roots).
    pub bytes: usize,
}

impl BspvtStats {
    /// Storage bytes per vertex.
    #[must_use]
    pub fn bytes_per_vertex(&self) -> f64 {
        self.bytes as f64 / self.vertices.max(1) as f64
    }
}

impl Bspvt {
    /// Assembles from raw parts (deserialisation): vectors, or views of a
    /// memory-mapped cache file ([`Slab`]).
    ///
    /// # Errors
    /// A description of the first inconsistency (link or root out of range,
    /// a node reachable twice, a non-finite value).
    pub fn from_parts(nodes: impl Into<Slab<PlaneNode>>, roots: impl Into<Slab<u32>>) -> Result<Self, String> {
        let (nodes, roots) = (nodes.into(), roots.into());
        if !roots.len().is_multiple_of(6) {
            return Err(format!("{} roots is not a multiple of 6", roots.len()));
        }
        validate_nodes(&nodes).map_err(|e| e.to_string())?;
        if let Some(k) = nodes.iter().position(|nd| nd.is_leaf() && !(0.0..=1.0).contains(&nd.value())) {
            return Err(format!("leaf {k} has V̄ = {} outside [0, 1]", nodes[k].value()));
        }
        let n = nodes.len() as u64;
        if let Some((k, r)) = roots.iter().enumerate().find(|(_, r)| u64::from(**r) >= n) {
            return Err(format!("root {k} = {r} is outside the {n} nodes"));
        }
        Ok(Self { nodes, roots })
    }

    /// Appends one vertex's six face trees given in local indices (links and
    /// roots relative to the start of `nodes`).
    pub fn push_vertex(&mut self, nodes: &[PlaneNode], roots: [u32; 6]) {
        let base = self.nodes.len() as u32;
        self.nodes.to_mut().extend(nodes.iter().map(|n| n.shifted(base)));
        self.roots.to_mut().extend(roots.iter().map(|r| r + base));
    }

    /// Vertex `v`'s six face trees in local indices (the inverse of
    /// [`Self::push_vertex`]): every node reachable from its roots, copied
    /// with its children kept adjacent and after it.
    #[must_use]
    pub fn vertex_trees(&self, v: usize) -> (Vec<PlaneNode>, [u32; 6]) {
        let mut nodes: Vec<PlaneNode> = Vec::new();
        let mut roots = [0; 6];
        let mut stack = Vec::new();
        for (f, root) in roots.iter_mut().enumerate() {
            *root = nodes.len() as u32;
            nodes.push(self.nodes[self.root(v, f) as usize]);
            stack.push((self.root(v, f), *root));
            while let Some((src, dst)) = stack.pop() {
                let node = self.nodes[src as usize];
                if node.is_leaf() {
                    continue;
                }
                let (data, link) = node.raw();
                let first = nodes.len() as u32;
                nodes[dst as usize] = PlaneNode::from_raw(data, first);
                nodes.extend([self.nodes[link as usize], self.nodes[link as usize + 1]]);
                stack.extend([(link, first), (link + 1, first + 1)]);
            }
        }
        (nodes, roots)
    }

    /// Appends the trees of `other`'s vertices after this one's.
    pub fn append(&mut self, other: &Bspvt) {
        let base = self.nodes.len() as u32;
        self.nodes.to_mut().extend(other.nodes.iter().map(|n| n.shifted(base)));
        self.roots.to_mut().extend(other.roots.iter().map(|r| r + base));
    }

    /// Whether the nodes and roots are views of a shared buffer (a
    /// memory-mapped cache file) rather than vectors of their own.
    #[must_use]
    pub fn is_shared(&self) -> bool {
        self.nodes.is_shared() && self.roots.is_shared()
    }

    /// Copies nodes and roots out of a shared buffer, if they are views.
    pub fn make_owned(&mut self) {
        self.nodes.make_owned();
        self.roots.make_owned();
    }

    /// Number of vertices.
    #[must_use]
    pub fn num_vertices(&self) -> usize {
        self.roots.len() / 6
    }

    /// The flat node array.
    #[must_use]
    pub fn nodes(&self) -> &[PlaneNode] {
        &self.nodes
    }

    /// `roots[6·v + face]`.
    #[must_use]
    pub fn roots(&self) -> &[u32] {
        &self.roots
    }

    /// Root node index of vertex `v`, face `face`.
    #[inline]
    #[must_use]
    pub fn root(&self, v: usize, face: usize) -> u32 {
        self.roots[6 * v + face]
    }

    /// Node `i`.
    #[inline]
    #[must_use]
    pub fn node(&self, i: u32) -> &PlaneNode {
        &self.nodes[i as usize]
    }

    /// Index of the leaf reached by direction `d` (any length) on face
    /// `face` — `d` must be in that face's frustum for the answer to mean
    /// anything.
    #[must_use]
    pub fn leaf_index_on_face(&self, v: usize, face: usize, d: DVec3) -> u32 {
        leaf_index(&self.nodes, self.root(v, face), d)
    }

    /// `V̄` of the leaf containing direction `d` at vertex `v`.
    #[must_use]
    pub fn visibility(&self, v: usize, d: DVec3) -> f32 {
        self.nodes[self.leaf_index_on_face(v, face_of(d), d) as usize].value()
    }

    /// Every leaf cell of face `face` of vertex `v`: the face square split by
    /// the tree's planes. Cells of all leaves tile the face.
    #[must_use]
    pub fn leaf_cells(&self, v: usize, face: usize) -> Vec<LeafCell> {
        let square: Verts =
            [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)].iter().map(|&(x, y)| omega(face, x, y)).collect();
        let mut out = Vec::new();
        // An explicit stack, not recursion: a tree read from a file may be
        // as deep as it has nodes (links only point forwards), which would
        // overflow the call stack.
        let mut stack = vec![(self.root(v, face), square, 0usize)];
        while let Some((k, poly, depth)) = stack.pop() {
            let NodeKind::Split { normal, children } = self.nodes[k as usize].kind() else {
                out.push(LeafCell { vertices: poly, value: self.nodes[k as usize].value(), depth });
                continue;
            };
            let (mut neg, mut pos) = (Verts::new(), Verts::new());
            split_by_plane(&poly, normal, &mut neg, &mut pos);
            // Negative side first, as a depth-first recursion would.
            if pos.len() >= 3 {
                stack.push((children[1], pos, depth + 1));
            }
            if neg.len() >= 3 {
                stack.push((children[0], neg, depth + 1));
            }
        }
        out
    }

    /// Statistics over all trees.
    #[must_use]
    pub fn stats(&self) -> BspvtStats {
        let mut s = BspvtStats {
            vertices: self.num_vertices(),
            nodes: self.nodes.len(),
            bytes: self.nodes.len() * size_of::<PlaneNode>() + self.roots.len() * 4,
            ..Default::default()
        };
        let mut depth_sum = 0usize;
        let mut stack = Vec::new();
        for &root in self.roots.iter() {
            let mut leaves = 0;
            stack.push((root, 0usize));
            while let Some((k, d)) = stack.pop() {
                match self.nodes[k as usize].kind() {
                    NodeKind::Split { children, .. } => {
                        s.internal += 1;
                        stack.push((children[1], d + 1));
                        stack.push((children[0], d + 1));
                    }
                    NodeKind::Leaf(value) => {
                        leaves += 1;
                        depth_sum += d;
                        s.max_depth = s.max_depth.max(d);
                        match LeafKind::of(value) {
                            LeafKind::Invisible => s.leaves_invisible += 1,
                            LeafKind::Visible => s.leaves_visible += 1,
                            LeafKind::Partial => s.leaves_partial += 1,
                        }
                    }
                }
            }
            s.max_leaves_per_face = s.max_leaves_per_face.max(leaves);
        }
        let leaves = s.leaves_invisible + s.leaves_visible + s.leaves_partial;
        s.mean_leaf_depth = depth_sum as f64 / leaves.max(1) as f64;
        s
    }
}

/// Solid angle of a leaf cell (independent: Van Oosterom–Strackee via
/// [`SphericalPolygon`]); 0 for degenerate cells.
#[must_use]
pub fn cell_solid_angle(cell: &LeafCell) -> f64 {
    SphericalPolygon::from_clipped(&cell.vertices).map_or(0.0, |p| p.solid_angle())
}

#[cfg(test)]
mod tests {
    use super::*;
    use polylight_math::rng::Pcg32;

    /// The moments of the samples with `N·d ≥ 0` by one plain sequential
    /// loop: the reference for the lane sums.
    fn sequential(n: DVec3, s: &Samples, range: std::ops::Range<usize>) -> Moments {
        let mut m = Moments { w: 0.0, s: 0.0, q: 0.0, count: 0 };
        for k in range {
            if n.dot(DVec3::new(s.x[k], s.y[k], s.z[k])) >= 0.0 {
                m.w += s.w[k];
                m.s += s.wv[k];
                m.q += s.wvv[k];
                m.count += 1;
            }
        }
        m
    }

    fn samples(rng: &mut Pcg32, len: usize, binary: bool) -> Samples {
        let mut s = Samples::default();
        for _ in 0..len {
            let d = DVec3::new(rng.next_f64() - 0.5, rng.next_f64() - 0.5, rng.next_f64() - 0.5).normalize();
            // Weights from 1e-7 sr (a texel at R = 1024) to 0.03 sr (beyond
            // a texel at R = 16), so that even 2,000 of them stay under the
            // quantum's 128 sr bound on the sums.
            let w = 10f64.powf(-7.0 + 5.5 * rng.next_f64());
            let v =
                if binary { f64::from(u8::from(rng.next_f64() < 0.5)) } else { (rng.next_f64() * 16.0).floor() / 16.0 };
            s.push(d, w, v, 0);
        }
        s
    }

    #[test]
    fn lane_moments_equal_a_sequential_sum_bit_for_bit() {
        let mut rng = Pcg32::new(7, 3);
        for len in (0..12).chain([63, 64, 65, 257, 1000]) {
            for binary in [true, false] {
                let s = samples(&mut rng, len, binary);
                for _ in 0..8 {
                    let n = DVec3::new(rng.next_f64() - 0.5, rng.next_f64() - 0.5, rng.next_f64() - 0.5);
                    // Every start and length, so every lane/remainder split.
                    for start in 0..len.min(5) {
                        let r = start..len;
                        let want = sequential(n, &s, r.clone());
                        let q = (!binary).then(|| &s.wvv[r.clone()]);
                        let d = [&s.x[r.clone()], &s.y[r.clone()], &s.z[r.clone()]];
                        let got = positive_moments(n, d, &s.w[r.clone()], &s.wv[r.clone()], q);
                        let fused =
                            dispatch(PositiveMoments { n, d, w: &s.w[r.clone()], wv: &s.wv[r.clone()], wvv: q });
                        for m in [got, fused] {
                            assert_eq!(m.count, want.count, "len {len} start {start}");
                            assert_eq!(m.w.to_bits(), want.w.to_bits(), "len {len} start {start}");
                            assert_eq!(m.s.to_bits(), want.s.to_bits(), "len {len} start {start}");
                            assert_eq!(m.q.to_bits(), want.q.to_bits(), "len {len} start {start} binary {binary}");
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn quantised_sums_do_not_depend_on_the_order() {
        // The premise of the lanes: sums of quantised weights are exact, so
        // any order (here: forwards, backwards, shuffled) gives the same bits.
        let mut rng = Pcg32::new(11, 5);
        let s = samples(&mut rng, 2000, false);
        let total =
            |idx: &[usize]| idx.iter().fold((0.0, 0.0, 0.0), |a, &k| (a.0 + s.w[k], a.1 + s.wv[k], a.2 + s.wvv[k]));
        let mut idx: Vec<usize> = (0..s.len()).collect();
        let fwd = total(&idx);
        idx.reverse();
        assert_eq!(total(&idx), fwd);
        for k in (1..idx.len()).rev() {
            idx.swap(k, (rng.next_u32() as usize) % (k + 1));
        }
        assert_eq!(total(&idx), fwd);
        // And the rounding moved no weight by more than half a quantum.
        for k in 0..s.len() {
            assert_eq!(s.w[k] % WEIGHT_QUANTUM, 0.0);
            assert!(s.wvv[k] <= s.wv[k] && s.wv[k] <= s.w[k]);
        }
    }

    #[test]
    fn the_weight_bound_of_the_quantum_holds_at_every_resolution() {
        // WEIGHT_QUANTUM's docs: a face's samples weigh < 67 sr < 2⁵³ quanta.
        for r in [2usize, 16, super::super::precompute::MAX_RESOLUTION] {
            let table = TexelTable::new(r);
            let max_texel = (0..r * r).map(|t| table.solid_angle(t)).fold(0.0, f64::max);
            let min_texel = (0..r * r).map(|t| table.solid_angle(t)).fold(f64::INFINITY, f64::min);
            assert!(max_texel <= 4.0 / (r * r) as f64);
            // The rounding's relative change of the smallest weight.
            assert!(0.5 * WEIGHT_QUANTUM / min_texel <= 1e-8, "R = {r}: {min_texel}");
            let extras = (2 * r * (r - 1) * MAX_REFINE_STEPS) as f64 * EXTRA_SAMPLE_WEIGHT * max_texel;
            let face = 4.0 * std::f64::consts::PI / 6.0;
            assert!(face + extras < 67.0 && 67.0 < 2f64.powi(53) * WEIGHT_QUANTUM, "R = {r}");
        }
    }
}
