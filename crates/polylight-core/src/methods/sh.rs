//! Per-point SH shading kernels shared by the `bspvt`, `wang` and
//! `unshadowed` methods (paper eq. 5; `docs/method.md` §5–§6). The frame
//! drivers in [`crate::render`] run them over many shading points.
//!
//! All three methods factor the same way. With `F` the point's **fixed
//! tangent frame** (Duff ONB of the normal, `ARCHITECTURE.md`
//! § Conventions):
//!
//! 1. **Light step** (view-independent, recomputed only when the light or
//!    geometry changes): the SH vector `s_k = ∫ L̂(ω) Y_k(F⁻¹ω) dω` of the
//!    *visible* light, in `F` (`F⁻¹ω`: the local coordinates of `ω`), where `L̂` is
//!    * `unshadowed`: the indicator of the light polygon above the horizon;
//!    * `bspvt`: `Σ_j V̄_j · 1[P_j]` over the pieces `P_j` of the light
//!      (above the horizon) cut by the point's BSPVT — eq. 5 with the
//!      integrals moved before the BRDF dot product (they are linear);
//!    * `wang`: the SH product of the light's SH vector with the SH
//!      visibility, `s_k = Σ_ij γ_ijk ℓ_i v_j` (the triple product).
//!
//!    The kernels leave zonal integrals along the shared lobes
//!    ([`light_zonal_unshadowed`], [`light_zonal_bspvt`]); [`ZonalLanes`]
//!    turns them into SH vectors several points at a time, and
//!    [`WangLanes`] applies the Gaunt product several points at a time.
//! 2. **View step** (per camera): with `θo, φo` the view direction in `F`,
//!    `L_o = L_e · Σ_k f_k(θo) · [R_z(−φo) s]_k` ([`shade_view`]) — the BRDF
//!    table is defined in the view-aligned frame (φo = 0), and rotating the
//!    scalar light vector by −φo about the normal is the same as rotating
//!    the (RGB) BRDF vector by +φo. O(n²).
//!
//! A camera-only change therefore costs one z-rotation and one n²-dot
//! product per point.
//!
//! **Linearity shortcut (ours, exact)**: [`super::plan`].
//!
//! **Merged boundary (ours, exact), from [`EDGE_MERGE_MIN_ORDER`] on.** The
//! zonal recurrence is linear in the solid angle and in the edges, and an
//! edge's term depends only on its arc and direction; so the planned
//! polygons' solid angles are added one by one, while their edges are first
//! merged per great circle (`sphere::BoundaryMerger`, edges found by the
//! label of the plane that made them): an edge between two pieces of equal
//! weight cancels, consecutive arcs of one weight become one.
//!
//! **World space.** The light is clipped to the horizon once, in world space
//! (clipping commutes with the tree splits, so every piece is above it), and
//! the zonal integrals use the shared lobes rotated into world space, so no
//! piece is ever moved into `F` (`PieceIntegrator`).

use super::plan::Plan;
use crate::visibility::ShVisibility;
use glam::DVec3;
use polylight_math::cubemap;
use polylight_math::frame::Frame;
use polylight_math::sh::{GauntTable, LobeSet, MAX_ORDER, angle_multiples};
use polylight_math::shint::{Edge, PolygonGeometry, ZonalScratch, accumulate_edges};
use polylight_math::simd::{Madd, Separate};
use polylight_math::sphere::{
    BoundaryMerger, Labels, NO_LABEL, PlaneNode, TreeScratch, Verts, clean_clipped, clip_by_plane,
};
use smallvec::SmallVec;

/// Weighted zonal sums over world-space pieces (the integration half of the
/// light step).
///
/// The zonal integrals are taken along the shared lobes **rotated into world
/// space** (`F ω_i`): `∫_P P_l((Fω_i)·x) dx` over the world polygon equals
/// `∫_{F⁻¹P} P_l(ω_i·y) dy` over the same polygon in the fixed frame, so
/// pieces are integrated where the tree made them, without moving a vertex,
/// and the result is still the SH vector in `F`.
#[derive(Debug)]
struct PieceIntegrator {
    order: usize,
    lobes: Vec<DVec3>,
    geometry: PolygonGeometry,
    zonal: ZonalScratch,
    zonal_out: Vec<f64>,
    unit: Verts,
    unit_labels: Labels,
    merger: BoundaryMerger,
    merged: Vec<Edge>,
}

impl PieceIntegrator {
    fn new(order: usize) -> Self {
        let nl = 2 * order - 1;
        Self {
            order,
            lobes: vec![DVec3::ZERO; nl],
            geometry: PolygonGeometry::default(),
            zonal: ZonalScratch::default(),
            zonal_out: vec![0.0; order * nl],
            unit: Verts::new(),
            unit_labels: Labels::new(),
            merger: BoundaryMerger::default(),
            merged: Vec::new(),
        }
    }

    /// Opens the sums for a vertex with fixed frame `frame`.
    fn begin(&mut self, frame: &Frame) {
        let shared = LobeSet::shared().directions();
        for (w, l) in self.lobes.iter_mut().zip(shared) {
            *w = frame.to_world(*l);
        }
        self.zonal.begin(self.order, self.lobes.len());
    }

    /// Adds `weight · S_l` of the world-space piece `piece` (unnormalised,
    /// above the horizon; edge labels `labels`) to the sums and its work to
    /// `stats`.
    fn add(&mut self, piece: &[DVec3], labels: &[u32], weight: f64, stats: &mut LightStepStats) {
        self.unit.clear();
        self.unit.extend_from_slice(piece);
        self.unit_labels.clear();
        self.unit_labels.extend_from_slice(labels);
        let Some(omega) = clean_clipped(&mut self.unit, &mut self.unit_labels) else { return };
        if omega < 0.0 {
            self.unit.reverse();
        }
        self.geometry.set_with_solid_angle(&self.unit, omega.abs());
        self.geometry.accumulate(&self.lobes, weight, &mut self.zonal);
        stats.integrated += 1;
        stats.edges += self.geometry.edges.len() as u32;
    }

    /// Like [`Self::add`] for a labelled piece, but only its solid angle goes
    /// into the sums now; its edges go to the boundary merger, and
    /// [`Self::add_merged_edges`] integrates the merged boundary once.
    fn add_for_merging(&mut self, piece: &[DVec3], labels: &[u32], weight: f64, stats: &mut LightStepStats) {
        self.unit.clear();
        self.unit.extend_from_slice(piece);
        self.unit_labels.clear();
        self.unit_labels.extend_from_slice(labels);
        let Some(omega) = clean_clipped(&mut self.unit, &mut self.unit_labels) else { return };
        self.zonal.add_solid_angle(weight * omega.abs());
        // A clockwise piece is the CCW one with its edges reversed.
        let edge_weight = if omega < 0.0 { -weight } else { weight };
        self.merger.push_polygon(&self.unit, &self.unit_labels, edge_weight);
        stats.integrated += 1;
    }

    /// Integrates the merged boundary of everything given to
    /// [`Self::add_for_merging`] since the last call.
    fn add_merged_edges(&mut self, stats: &mut LightStepStats) {
        let merged = &mut self.merged;
        merged.clear();
        self.merger.merge(|a, b, w| merged.extend(Edge::new(a, b, w)));
        self.merger.clear();
        accumulate_edges(merged, &self.lobes, 1.0, &mut self.zonal);
        stats.edges += merged.len() as u32;
    }

    /// The zonal integrals `S_l(F ω_i)` of everything added, into
    /// `zonal_out` (band-major, `order × (2·order − 1)`).
    fn finish_zonal(&mut self) {
        self.zonal.finish(&mut self.zonal_out);
    }
}

/// From this SH order on, the `bspvt` light step integrates the **merged
/// boundary** of its weighted pieces (`sphere::BoundaryMerger`): edges of
/// different pieces on one great circle are summed by weight, so an edge
/// between two pieces of equal weight vanishes and consecutive arcs of one
/// light edge become one. The pieces' solid angles are still added one by
/// one. Exact (module docs of `sphere::boundary`; `docs/method.md` §5.4). On
/// the dragon it cuts the edges integrated per visible vertex by about a
/// quarter; at n = 4 the merging cost more time than the edges it saved
/// (measurements: `docs/perf.md`).
///
/// The merged boundary is the same whichever exact plan produced the
/// polygons, so the light step keeps the cheap per-face plan
/// ([`super::plan`]; `docs/perf.md` records why a finer plan was dropped).
pub const EDGE_MERGE_MIN_ORDER: usize = 8;

/// Edge labels of the light step (`TreeScratch::split`): light
/// edge `i` is `i`; the horizon and the six planes that bound cube-face
/// frusta (shared by two neighbouring faces) follow; tree nodes label their
/// own splits from `NODE_LABEL_BASE` on.
const HORIZON_LABEL: u32 = 1 << 30;

/// The label of the cube-frustum plane with normal `n` (`±e_a ± e_b`, as
/// `cubemap::frustum_normals` gives them): one per plane, whichever face's
/// frustum it bounds and whichever way its normal points.
fn frustum_plane_label(n: DVec3) -> u32 {
    let c = n.to_array();
    let axes: SmallVec<[usize; 3]> = (0..3).filter(|&i| c[i] != 0.0).collect();
    if axes.len() != 2 {
        return NO_LABEL; // not a cube-frustum normal: its edges are not merged
    }
    let pair = match (axes[0], axes[1]) {
        (0, 1) => 0,
        (0, 2) => 1,
        _ => 2,
    };
    HORIZON_LABEL + 1 + 2 * pair + u32::from((c[axes[0]] > 0.0) == (c[axes[1]] > 0.0))
}

/// Reusable per-thread buffers for the light step.
#[derive(Debug)]
pub struct LightStepScratch {
    integrator: PieceIntegrator,
    tree: TreeScratch,
    plan: Plan,
    /// The light's directions from the point, clipped to the horizon.
    light: Verts,
    /// The planes of `light`'s edges.
    light_labels: Labels,
    clip: [Verts; 2],
    clip_labels: [Labels; 2],
    /// Scratch of the light's edge labels before clipping.
    input_labels: Labels,
}

impl LightStepScratch {
    /// Buffers for SH order `order`.
    #[must_use]
    pub fn new(order: usize) -> Self {
        Self {
            integrator: PieceIntegrator::new(order),
            tree: TreeScratch::default(),
            plan: Plan::default(),
            light: Verts::new(),
            light_labels: Labels::new(),
            clip: [Verts::new(), Verts::new()],
            clip_labels: [Labels::new(), Labels::new()],
            input_labels: Labels::new(),
        }
    }

    /// The order served.
    #[must_use]
    pub fn order(&self) -> usize {
        self.integrator.order
    }

    /// The zonal integrals of the last `light_zonal_*` step: `S_l` along
    /// the shared lobes (in the fixed frame) at `[l · (2·order − 1) + i]`,
    /// the input of `LobeSet::sh_from_zonal`.
    #[must_use]
    pub fn zonal(&self) -> &[f64] {
        &self.integrator.zonal_out
    }

    /// Opens a light step at `x` with fixed frame `frame`: the light polygon
    /// `light` (world positions) as directions from `x`, clipped to the
    /// horizon (`n·d ≥ 0`) once, in world space — clipping commutes with the
    /// tree splits, so every piece is then above the horizon. Returns whether
    /// any of the light is above it.
    fn begin(&mut self, x: DVec3, frame: &Frame, light: &[DVec3]) -> bool {
        self.integrator.begin(frame);
        let dirs = &mut self.clip[0];
        dirs.clear();
        dirs.extend(light.iter().map(|p| *p - x));
        self.input_labels.clear();
        self.input_labels.extend(0..dirs.len() as u32);
        clip_by_plane(dirs, &self.input_labels, frame.n, HORIZON_LABEL, &mut self.light, &mut self.light_labels);
        self.light.len() >= 3
    }
}

/// Counts of the work one light step did (for statistics and benchmarks).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct LightStepStats {
    /// Leaf pieces the (horizon-clipped) light was cut into, all faces.
    pub pieces: u32,
    /// Polygons actually integrated.
    pub integrated: u32,
    /// Edges of those polygons: the zonal recurrence's work is linear in
    /// them (`PolygonGeometry::accumulate`).
    pub edges: u32,
}

impl std::ops::Add for LightStepStats {
    type Output = Self;
    fn add(self, o: Self) -> Self {
        Self { pieces: self.pieces + o.pieces, integrated: self.integrated + o.integrated, edges: self.edges + o.edges }
    }
}

/// Light step of `unshadowed` (and the first half of `wang`) at `x` for the
/// light polygon `light` (world positions): the zonal integrals of
/// `∫_{P ∩ H} Y_k(F ω) dω` are left in [`LightStepScratch::zonal`], for
/// [`ZonalLanes`] to turn into the SH vector.
pub fn light_zonal_unshadowed(
    x: DVec3,
    frame: &Frame,
    light: &[DVec3],
    scratch: &mut LightStepScratch,
) -> LightStepStats {
    let mut stats = LightStepStats::default();
    if scratch.begin(x, frame, light) {
        stats.pieces = 1;
        scratch.integrator.add(&scratch.light, &scratch.light_labels, 1.0, &mut stats);
    }
    scratch.integrator.finish_zonal();
    stats
}

/// `poly` (edge labels `labels`) clipped to the frustum of cube face `face`
/// (in `bufs` if it had to be cut), or `None` when it misses the face.
/// Planes that every vertex satisfies are skipped, and a plane that every
/// vertex violates rejects the face without clipping, so a light inside one
/// face costs 4·M dot products. New edges are labelled by
/// [`frustum_plane_label`].
fn clip_to_face<'a>(
    poly: &'a [DVec3],
    labels: &'a [u32],
    face: usize,
    bufs: &'a mut [Verts; 2],
    label_bufs: &'a mut [Labels; 2],
) -> Option<(&'a [DVec3], &'a [u32])> {
    let mut cur = None; // the buffer holding the clipped polygon so far (None: `poly` itself)
    for n in cubemap::frustum_normals(face) {
        let src: &[DVec3] = cur.map_or(poly, |i: usize| &bufs[i]);
        let outside = src.iter().filter(|d| n.dot(**d) < 0.0).count();
        if outside == src.len() {
            return None;
        }
        if outside == 0 {
            continue;
        }
        let label = frustum_plane_label(n);
        let (a, b) = bufs.split_at_mut(1);
        let (la, lb) = label_bufs.split_at_mut(1);
        let next = match cur {
            None => {
                clip_by_plane(poly, labels, n, label, &mut a[0], &mut la[0]);
                0
            }
            Some(0) => {
                clip_by_plane(&a[0], &la[0], n, label, &mut b[0], &mut lb[0]);
                1
            }
            Some(_) => {
                clip_by_plane(&b[0], &lb[0], n, label, &mut a[0], &mut la[0]);
                0
            }
        };
        if bufs[next].len() < 3 {
            return None;
        }
        cur = Some(next);
    }
    Some(cur.map_or((poly, labels), |i| (&bufs[i][..], &label_bufs[i][..])))
}

/// Light step of `bspvt` (eq. 5): the light seen from `x`, clipped to the
/// horizon, is clipped to each cube-face frustum it reaches and split down
/// that face's tree (`roots[f]` in `nodes`); `Σ V̄_j I(P_j)` over the leaf
/// pieces is then integrated through the fewest polygons ([`Plan`]). All of
/// them add into one set of zonal sums, finished once
/// (`PolygonGeometry::accumulate`; from [`EDGE_MERGE_MIN_ORDER`] on their
/// edges are merged first and integrated as one boundary). The zonal
/// integrals are left in [`LightStepScratch::zonal`].
///
/// Cube-map directions are **world** directions (the trees were built from
/// world-space cube maps at the point), and so is all the work here.
pub fn light_zonal_bspvt(
    x: DVec3,
    frame: &Frame,
    light: &[DVec3],
    nodes: &[PlaneNode],
    roots: &[u32; 6],
    scratch: &mut LightStepScratch,
) -> LightStepStats {
    let mut stats = LightStepStats::default();
    if !scratch.begin(x, frame, light) {
        scratch.integrator.finish_zonal();
        return stats;
    }
    let LightStepScratch { integrator, tree: pieces, plan, light, light_labels, clip, clip_labels, .. } = scratch;
    pieces.clear();
    // A light whose vertices share one face lies inside that face's (convex)
    // frustum: no clipping, no other face.
    let first = cubemap::face_of(light[0]);
    if light.iter().all(|d| cubemap::face_of(*d) == first) {
        pieces.split(nodes, roots[first], light, light_labels);
    } else {
        for (face, &root) in roots.iter().enumerate() {
            if let Some((poly, labels)) = clip_to_face(light, light_labels, face, clip, clip_labels) {
                pieces.split(nodes, root, poly, labels);
            }
        }
    }
    stats.pieces = pieces.leaves().len() as u32;
    let whole = pieces.push(light, light_labels);
    let terms = plan.make(pieces, whole);
    // One polygon (most points: the whole light) has nothing to merge.
    if terms.len() > 1 && integrator.order >= EDGE_MERGE_MIN_ORDER {
        for t in terms {
            integrator.add_for_merging(pieces.vertices(t.piece), pieces.labels(t.piece), t.weight, &mut stats);
        }
        integrator.add_merged_edges(&mut stats);
    } else {
        for t in terms {
            integrator.add(pieces.vertices(t.piece), pieces.labels(t.piece), t.weight, &mut stats);
        }
    }
    integrator.finish_zonal();
    stats
}

/// Light-step results whose lobe-to-SH transform is batched
/// (`LobeSet::sh_from_zonal_lanes`, bit-identical to one at a time): at
/// n = 16 the band blocks are ≈ 50 KB, and one pass per point was bound by
/// L2 bandwidth.
pub const ZONAL_LANES: usize = 4;

/// Up to [`ZONAL_LANES`] zonal vectors and where their SH vectors go.
#[derive(Debug)]
pub struct ZonalLanes {
    order: usize,
    zonal: Vec<[f64; ZONAL_LANES]>,
    sh: Vec<[f64; ZONAL_LANES]>,
    slots: Vec<usize>,
}

impl ZonalLanes {
    /// Lanes for order `order`.
    #[must_use]
    pub fn new(order: usize) -> Self {
        let n2 = order * order;
        Self {
            order,
            zonal: vec![[0.0; ZONAL_LANES]; order * (2 * order - 1)],
            sh: vec![[0.0; ZONAL_LANES]; n2],
            slots: Vec::with_capacity(ZONAL_LANES),
        }
    }

    /// Queues `zonal` (as [`LightStepScratch::zonal`] holds it) for the SH
    /// vector at `out[slot..slot + order²]`, transforming when full.
    pub fn push(&mut self, zonal: &[f64], slot: usize, out: &mut [f64]) {
        let lane = self.slots.len();
        for (z, v) in self.zonal.iter_mut().zip(zonal) {
            z[lane] = *v;
        }
        self.slots.push(slot);
        if self.slots.len() == ZONAL_LANES {
            self.flush(out);
        }
    }

    /// Transforms and writes everything queued (unused lanes hold stale
    /// values whose results are discarded).
    pub fn flush(&mut self, out: &mut [f64]) {
        if self.slots.is_empty() {
            return;
        }
        let order = self.order;
        LobeSet::shared().sh_from_zonal_lanes(order, &self.zonal, 2 * order - 1, &mut self.sh);
        let n2 = order * order;
        for (lane, &slot) in self.slots.iter().enumerate() {
            for (o, c) in out[slot..slot + n2].iter_mut().zip(&self.sh) {
                *o = c[lane];
            }
        }
        self.slots.clear();
    }
}

/// Point–light pairs whose Wang triple products share one pass over the
/// Gaunt table (`GauntTable::product_lanes`, bit-identical to one pair at a
/// time): at n = 16 the table is ≈ 3.6 MB, so one pass per pair is bound by
/// memory bandwidth; 8 pairs' coefficients (2 × 16 KiB) stay in L1/L2.
pub const WANG_LANES: usize = 8;

/// One coefficient of [`WANG_LANES`] pairs, on a cache line of its own: the
/// Gaunt product streams these rows, and an allocation that left them
/// straddling cache lines made it measurably slower.
#[derive(Debug, Clone, Copy, Default, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C, align(64))]
struct Lanes8([f64; WANG_LANES]);

/// The `wang` light step's second half, [`WANG_LANES`] pairs at a time:
/// `out_k = Σ_ij γ_ijk ℓ_i v_j` — the O(n⁵) triple product of the light's SH
/// vector `ℓ` with the point's SH visibility `v` (same fixed frame; bands
/// above the render order ignored).
#[derive(Debug)]
pub struct WangLanes {
    order: usize,
    ell: Vec<Lanes8>,
    vis: Vec<Lanes8>,
    prod: Vec<Lanes8>,
    /// `(slot in out, point id, light index)` queued.
    pending: Vec<(usize, usize, usize)>,
}

impl WangLanes {
    /// Lanes for order `order`.
    #[must_use]
    pub fn new(order: usize) -> Self {
        let n2 = order * order;
        Self {
            order,
            ell: vec![Lanes8::default(); n2],
            vis: vec![Lanes8::default(); n2],
            prod: vec![Lanes8::default(); n2],
            pending: Vec::new(),
        }
    }

    /// Queues the light SH vector at `out[slot..slot + order²]` (already
    /// written, e.g. by [`ZonalLanes::flush`]) to be multiplied in place with
    /// the visibility of point `point` for light `light`. Nothing is
    /// computed until [`Self::finish`].
    pub fn push(&mut self, slot: usize, point: usize, light: usize) {
        self.pending.push((slot, point, light));
    }

    /// Multiplies everything queued, in place in `out`, with the SH
    /// visibility `visibility(light)` of each entry's light, and forgets it.
    pub fn finish<'v>(&mut self, visibility: impl Fn(usize) -> &'v ShVisibility, gaunt: &GauntTable, out: &mut [f64]) {
        let (order, n2) = (self.order, self.order * self.order);
        let Self { ell, vis, prod, pending, .. } = self;
        for block in pending.chunks(WANG_LANES) {
            for (lane, &(slot, point, light)) in block.iter().enumerate() {
                let o = &out[slot..slot + n2];
                for (k, c) in visibility(light).coefficients(point, order)[..n2].iter().enumerate() {
                    ell[k].0[lane] = o[k];
                    vis[k].0[lane] = f64::from(*c);
                }
            }
            for lane in block.len()..WANG_LANES {
                for k in 0..n2 {
                    (ell[k].0[lane], vis[k].0[lane]) = (0.0, 0.0);
                }
            }
            let (a, b) = (bytemuck::cast_slice(ell), bytemuck::cast_slice(vis));
            gaunt.product_lanes::<WANG_LANES>(a, b, bytemuck::cast_slice_mut(prod));
            for (lane, &(slot, ..)) in block.iter().enumerate() {
                for (o, p) in out[slot..slot + n2].iter_mut().zip(prod.iter()) {
                    *o = p.0[lane];
                }
            }
        }
        pending.clear();
    }
}

/// The view step of one point and light: `Σ_k f_k(θo) · [R_z(−φo) s]_k` per
/// RGB channel, with the BRDF table's `m ≥ 0` coefficients of two θo bins
/// (`fa`, `fb`, triangular index `legendre_index(l, m)`) interpolated with
/// weight `u` on `fb`, and `s` the light step's SH vector in the fixed frame.
///
/// With `f_{l,−m} = 0`, `∫ (R_z(φo) f)·s = Σ_l Σ_{m≥0} f_lm t_lm` with
/// `t_lm = cos mφo s_lm + sin mφo s_l,−m`; it is computed as
/// `(1−u) Σ fa·t + u Σ fb·t` so both bins stream in storage order, band by
/// band, with `cos mφo`, `sin mφo` tabulated once.
#[inline]
#[must_use]
pub fn shade_view(order: usize, s: &[f64], fa: &[[f64; 3]], fb: &[[f64; 3]], u: f64, phi_o: f64) -> [f64; 3] {
    let (mut cs, mut sn) = ([0.0f64; MAX_ORDER], [0.0f64; MAX_ORDER]);
    let (s1, c1) = phi_o.sin_cos();
    for (m, (c, s)) in angle_multiples(c1, s1).enumerate().take(order) {
        (cs[m], sn[m]) = (c, s);
    }
    let (mut a, mut b) = ([0.0f64; 3], [0.0f64; 3]);
    let mut t = 0;
    for l in 0..order {
        let k0 = l * l + l;
        for m in 0..=l {
            let x = if m == 0 { s[k0] } else { cs[m] * s[k0 + m] + sn[m] * s[k0 - m] };
            let (p, q) = (fa[t], fb[t]);
            for c in 0..3 {
                a[c] += p[c] * x;
                b[c] += q[c] * x;
            }
            t += 1;
        }
    }
    [0, 1, 2].map(|c| (1.0 - u) * a[c] + u * b[c])
}

/// One corner of a triangle in the per-pixel view step
/// ([`shade_view_corners`]).
#[derive(Debug, Clone, Copy)]
pub struct ViewCorner<'a> {
    /// The sample's barycentric weight of this corner.
    pub weight: f64,
    /// `(cos α, sin α)`: the azimuth, in the corner's fixed frame, of the
    /// sample's view-aligned tangent carried to the corner's tangent plane
    /// (`ARCHITECTURE.md` § Per-pixel shading).
    pub azimuth: (f64, f64),
    /// The corner's light-step SH vector (in its fixed frame).
    pub s: &'a [f64],
}

/// The per-pixel view step of one sample and light: the corners' light
/// vectors carried into the sample's view-aligned frame by z-rotations
/// (`Σ_i b_i R_z(−α_i) s_i`, the visibility and the light interpolated as
/// in vertex mode) and dotted with the BRDF coefficients at the sample's own
/// θo (bins `fa`, `fb`, weight `u` on `fb`, as in [`shade_view`], φo = 0).
/// Equals `Σ_i b_i ·` [`shade_view`]`(s_i, …, α_i)` (test). O(n²) per corner.
#[must_use]
pub fn shade_view_corners<const K: usize>(
    order: usize,
    corners: &[ViewCorner<'_>; K],
    fa: &[[f64; 3]],
    fb: &[[f64; 3]],
    u: f64,
) -> [f64; 3] {
    shade_view_corners_with::<Separate, K>(order, corners, fa, fb, u)
}

/// [`shade_view_corners`] with every `a·b + c` as `M` rounds it; the
/// per-pixel view step runs it inside [`polylight_math::simd::dispatch`]
/// (fused, AVX2, where the CPU has it).
///
/// Band order `m` outer, band `l` inner: each corner's
/// `b_i (cos mα_i, sin mα_i)` is one step of a recurrence per `m`, and each
/// blended coefficient goes straight into the two bins' dot products (no
/// scratch vector, no table of multiples), with two sets of accumulators
/// for alternate bands so consecutive coefficients do not wait on one
/// another (`docs/perf.md` § The per-pixel view step). Plain loops only: a
/// closure the compiler does not inline would be compiled without the
/// dispatch's target features, and `mul_add` would become a library call.
#[inline(always)]
#[must_use]
pub fn shade_view_corners_with<M: Madd, const K: usize>(
    order: usize,
    corners: &[ViewCorner<'_>; K],
    fa: &[[f64; 3]],
    fb: &[[f64; 3]],
    u: f64,
) -> [f64; 3] {
    let (n2, tri) = (order * order, order * (order + 1) / 2);
    let (fa, fb) = (&fa[..tri], &fb[..tri]);
    let mut s: [&[f64]; K] = [&[]; K];
    let mut cm = [0.0f64; K];
    let mut sm = [0.0f64; K];
    for i in 0..K {
        s[i] = &corners[i].s[..n2];
        cm[i] = corners[i].weight;
    }
    let (mut a0, mut b0, mut a1, mut b1) = ([0.0f64; 3], [0.0f64; 3], [0.0f64; 3], [0.0f64; 3]);
    for m in 0..order {
        // b_i cos mα_i and b_i sin mα_i, advanced by one angle per band
        // order (m = 0: the weights and 0, so the sine terms add exact zeros).
        if m > 0 {
            for i in 0..K {
                let (c1, s1) = corners[i].azimuth;
                (cm[i], sm[i]) = (M::madd(c1, cm[i], -(s1 * sm[i])), M::madd(s1, cm[i], c1 * sm[i]));
            }
        }
        let mut l = m;
        while l < order {
            let second = l + 1 < order;
            let (k0, k1) = (l * l + l, (l + 1) * (l + 2));
            let (mut x0, mut x1) = (0.0, 0.0);
            for i in 0..K {
                x0 = M::madd(cm[i], s[i][k0 + m], M::madd(sm[i], s[i][k0 - m], x0));
                if second {
                    x1 = M::madd(cm[i], s[i][k1 + m], M::madd(sm[i], s[i][k1 - m], x1));
                }
            }
            let t0 = l * (l + 1) / 2 + m;
            accumulate::<M>(&mut a0, &mut b0, &fa[t0], &fb[t0], x0);
            if second {
                let t1 = (l + 1) * (l + 2) / 2 + m;
                accumulate::<M>(&mut a1, &mut b1, &fa[t1], &fb[t1], x1);
            }
            l += 2;
        }
    }
    let mut r = [0.0; 3];
    for c in 0..3 {
        r[c] = M::madd(u, b0[c] + b1[c], (1.0 - u) * (a0[c] + a1[c]));
    }
    r
}

/// `a += p·x`, `b += q·x` per channel ([`shade_view_corners_with`]).
#[inline(always)]
fn accumulate<M: Madd>(a: &mut [f64; 3], b: &mut [f64; 3], p: &[f64; 3], q: &[f64; 3], x: f64) {
    for c in 0..3 {
        a[c] = M::madd(p[c], x, a[c]);
        b[c] = M::madd(q[c], x, b[c]);
    }
}

/// `(θo, φo)` of the unit view direction `wo` (world) in `frame`.
#[must_use]
pub fn view_angles(frame: &Frame, wo: DVec3) -> (f64, f64) {
    let l = frame.to_local(wo);
    (polylight_math::robust::safe_acos(l.z), l.y.atan2(l.x))
}

#[cfg(test)]
mod tests;
