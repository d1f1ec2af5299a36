//! Per-vertex SH shading shared by the `bspvt`, `wang` and `unshadowed`
//! methods (paper eq. 5; `algorithms.md` §2.6, §4.2).
//!
//! All three methods factor the same way. With `F` the vertex's **fixed
//! tangent frame** (Duff ONB of the normal, ARCHITECTURE.md § Conventions):
//!
//! 1. **Light step** (view-independent, recomputed only when the light or
//!    geometry changes): the SH vector `s_k = ∫ L̂(ω) Y_k(F ω) dω` of the
//!    *visible* light, in `F`, where `L̂` is
//!    * `unshadowed`: the indicator of the light polygon above the horizon;
//!    * `bspvt`: `Σ_j V̄_j · 1[P_j]` over the pieces `P_j` of the light
//!      (above the horizon) cut by the vertex's BSPVT — eq. 5 with the
//!      integrals moved before the BRDF dot product (they are linear);
//!    * `wang`: the SH product of the light's SH vector with the SH
//!      visibility, `s_k = Σ_ij γ_ijk ℓ_i v_j` (the triple product, §4.2).
//! 2. **View step** (per camera): with `θo, φo` the view direction in `F`,
//!    `L_o = L_e · Σ_k f_k(θo) · [R_z(−φo) s]_k` — the BRDF table is defined
//!    in the view-aligned frame (φo = 0), and rotating the scalar light
//!    vector by −φo about the normal is the same as rotating the (RGB) BRDF
//!    vector by +φo (§5.3). O(n²).
//!
//! A camera-only change therefore costs one z-rotation and one n²-dot
//! product per vertex.
//!
//! **Linearity shortcut (ours, exact).** The pieces tile the light, so
//! `Σ_j V̄_j I(P_j) = I(P) − Σ_j (1 − V̄_j) I(P_j)`, and the same holds inside
//! every face piece `Q_f` and every tree node's polygon: it may be integrated
//! once with a base weight `c`, leaving only its pieces with `V̄ ≠ c`. The
//! light step picks, per face, the rebasings that integrate the fewest
//! polygons (`TreeScratch::plan`): a vertex that sees the whole light costs
//! one polygon however many faces and leaves the light crosses, one in full
//! shadow none.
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

use glam::DVec3;
use polylight_math::cubemap;
use polylight_math::frame::Frame;
use polylight_math::sh::{GauntTable, LobeSet, angle_multiples};
use polylight_math::shint::{Edge, PolygonGeometry, ZonalScratch, accumulate_edges};
use polylight_math::sphere::{
    BoundaryMerger, Labels, NO_LABEL, PlaneTree, TreeScratch, Verts, clean_clipped, clean_clipped_labelled,
    clip_by_plane_labelled,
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
    /// above the horizon) to the sums and its work to `stats`.
    fn add(&mut self, piece: &[DVec3], weight: f64, stats: &mut LightStepStats) {
        self.unit.clear();
        self.unit.extend_from_slice(piece);
        let Some(omega) = clean_clipped(&mut self.unit) else { return };
        self.geometry.set_with_solid_angle(&self.unit, omega);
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
        let Some(omega) = clean_clipped_labelled(&mut self.unit, &mut self.unit_labels) else { return };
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
/// one. Exact (module docs of `sphere::boundary`); on the dragon it cuts the
/// edges integrated per visible vertex from 9.76 to 7.22 (`polylight bench`).
/// At n = 4 the merging cost more than the 2.5 edges it saved (four
/// alternating runs: 52–55 ms with per-piece edges, 59–72 ms merged).
///
/// The merged boundary is the same whichever exact plan produced the
/// polygons, so the light step keeps the cheap per-face plan. (A node-level
/// plan — a dynamic programme rebasing at any tree node, 2.18 instead of
/// 2.42 polygons — cost more than the solid angles it saved once edges were
/// merged: n = 8 frames 98–108 ms without it, 106–126 ms with it, three
/// alternating runs; it was removed, see git history before `7d5da64`.)
pub const EDGE_MERGE_MIN_ORDER: usize = 8;

/// Edge labels of the light step (`TreeScratch::split_labelled`): light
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
    /// The light's directions from the vertex, clipped to the horizon.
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

    /// The SH vector of the last `light_zonal_*` step into `out` (`order²`).
    fn sh_from_zonal(&self, out: &mut [f64]) {
        let n = self.order();
        LobeSet::shared().sh_from_zonal(n, self.zonal(), 2 * n - 1, out);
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
        clip_by_plane_labelled(
            dirs,
            &self.input_labels,
            frame.n,
            HORIZON_LABEL,
            &mut self.light,
            &mut self.light_labels,
        );
        self.light.len() >= 3
    }
}

/// Counts of the work one light step did (for statistics and benchmarks).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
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

/// Light step of `unshadowed`: `out[k] = ∫_{P ∩ H} Y_k(F ω) dω` for the
/// light polygon `light` (world positions) seen from `x`.
pub fn light_sh_unshadowed(
    x: DVec3,
    frame: &Frame,
    light: &[DVec3],
    scratch: &mut LightStepScratch,
    out: &mut [f64],
) -> LightStepStats {
    let stats = light_zonal_unshadowed(x, frame, light, scratch);
    scratch.sh_from_zonal(out);
    stats
}

/// [`light_sh_unshadowed`] stopped before the lobe-to-SH transform: the
/// zonal integrals are left in [`LightStepScratch::zonal`] (the frame
/// renderer transforms several vertices at once,
/// `LobeSet::sh_from_zonal_lanes`).
pub fn light_zonal_unshadowed(
    x: DVec3,
    frame: &Frame,
    light: &[DVec3],
    scratch: &mut LightStepScratch,
) -> LightStepStats {
    let mut stats = LightStepStats::default();
    if scratch.begin(x, frame, light) {
        stats.pieces = 1;
        scratch.integrator.add(&scratch.light, 1.0, &mut stats);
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
                clip_by_plane_labelled(poly, labels, n, label, &mut a[0], &mut la[0]);
                0
            }
            Some(0) => {
                clip_by_plane_labelled(&a[0], &la[0], n, label, &mut b[0], &mut lb[0]);
                1
            }
            Some(_) => {
                clip_by_plane_labelled(&b[0], &lb[0], n, label, &mut a[0], &mut la[0]);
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
/// that face's tree (`roots[f]`); `Σ V̄_j I(P_j)` over the leaf pieces is then
/// integrated through the fewest polygons (`TreeScratch::plan`: the pieces
/// with `V̄ > 0`, or the whole light minus the pieces with `V̄ < 1`, or any
/// exact rebasing at a face or tree node in between — module docs). All of
/// them add into one set of zonal sums, finished once
/// (`PolygonGeometry::accumulate`; from [`EDGE_MERGE_MIN_ORDER`] on their
/// edges are merged first and integrated as one boundary).
///
/// Cube-map directions are **world** directions (the trees were built from
/// world-space cube maps at the vertex), and so is all the work here.
pub fn light_sh_bspvt<T: PlaneTree + ?Sized>(
    x: DVec3,
    frame: &Frame,
    light: &[DVec3],
    tree: &T,
    roots: &[u32; 6],
    scratch: &mut LightStepScratch,
    out: &mut [f64],
) -> LightStepStats {
    let stats = light_zonal_bspvt(x, frame, light, tree, roots, scratch);
    scratch.sh_from_zonal(out);
    stats
}

/// [`light_sh_bspvt`] stopped before the lobe-to-SH transform (see
/// [`light_zonal_unshadowed`]).
pub fn light_zonal_bspvt<T: PlaneTree + ?Sized>(
    x: DVec3,
    frame: &Frame,
    light: &[DVec3],
    tree: &T,
    roots: &[u32; 6],
    scratch: &mut LightStepScratch,
) -> LightStepStats {
    let mut stats = LightStepStats::default();
    if !scratch.begin(x, frame, light) {
        scratch.integrator.finish_zonal();
        return stats;
    }
    let LightStepScratch { integrator, tree: pieces, light, light_labels, clip, clip_labels, .. } = scratch;
    pieces.clear();
    // A light whose vertices share one face lies inside that face's (convex)
    // frustum: no clipping, no other face.
    let first = cubemap::face_of(light[0]);
    if light.iter().all(|d| cubemap::face_of(*d) == first) {
        pieces.split_labelled(tree, roots[first], light, light_labels);
    } else {
        for (face, &root) in roots.iter().enumerate() {
            if let Some((poly, labels)) = clip_to_face(light, light_labels, face, clip, clip_labels) {
                pieces.split_labelled(tree, root, poly, labels);
            }
        }
    }
    stats.pieces = pieces.leaves().len() as u32;
    // One polygon (most vertices: the whole light) has nothing to merge.
    if pieces.plan_labelled(light, light_labels).len() > 1 && integrator.order >= EDGE_MERGE_MIN_ORDER {
        for (weight, piece, labels) in pieces.planned_labelled() {
            integrator.add_for_merging(piece, labels, weight, &mut stats);
        }
        integrator.add_merged_edges(&mut stats);
    } else {
        for (weight, piece) in pieces.planned() {
            integrator.add(piece, weight, &mut stats);
        }
    }
    integrator.finish_zonal();
    stats
}

/// Light step of the `wang` baseline (§4.2): the horizon-clipped light's SH
/// vector `ℓ` in the fixed frame, multiplied with the vertex's SH visibility
/// `v` (same frame, at least `order²` coefficients; higher bands ignored)
/// through the real Gaunt coefficients: `out_k = Σ_ij γ_ijk ℓ_i v_j` — the
/// O(n⁵) triple product. `ell` and `vis` are `order²` scratch vectors.
///
/// One vertex at a time; the frame renderer (`render::light_step`) computes
/// the same products for `WANG_LANES` vertices per pass over the Gaunt table,
/// bit for bit equal to this function (test
/// `batched_wang_light_step_equals_per_vertex_products`).
pub fn light_sh_wang<V: Copy + Into<f64>>(
    x: DVec3,
    frame: &Frame,
    light: &[DVec3],
    visibility_sh: &[V],
    gaunt: &GauntTable,
    scratch: &mut LightStepScratch,
    ell: &mut [f64],
    vis: &mut [f64],
    out: &mut [f64],
) {
    let n2 = scratch.order() * scratch.order();
    light_sh_unshadowed(x, frame, light, scratch, ell);
    for (d, s) in vis[..n2].iter_mut().zip(&visibility_sh[..n2]) {
        *d = (*s).into();
    }
    gaunt.product(ell, vis, out);
}

/// View step: `Σ_k f_k · [R_z(−φo) s]_k` per RGB channel, with `brdf` the
/// table's coefficients at this θo (full index `k`, only `m ≥ 0` read) and
/// `light_sh` the light step's output in the fixed frame.
#[must_use]
pub fn shade_view(order: usize, light_sh: &[f64], brdf: &[[f64; 3]], phi_o: f64) -> [f64; 3] {
    shade_view_with(order, light_sh, phi_o, |l, m| brdf[l * l + l + m])
}

/// [`shade_view`] with the BRDF coefficient of `(l, m ≥ 0)` supplied by
/// `brdf(l, m)` (so callers can interpolate tables on the fly). With
/// `f_{l,−m} = 0`, `∫ (R_z(φo) f)·s = Σ_l Σ_{m≥0} f_lm (cos mφo s_lm + sin mφo s_l,−m)`.
#[inline]
#[must_use]
pub fn shade_view_with<F: Fn(usize, usize) -> [f64; 3]>(
    order: usize,
    light_sh: &[f64],
    phi_o: f64,
    brdf: F,
) -> [f64; 3] {
    let mut out = [0.0; 3];
    let (s1, c1) = phi_o.sin_cos();
    for l in 0..order {
        let k0 = l * l + l;
        let f = brdf(l, 0);
        for c in 0..3 {
            out[c] += f[c] * light_sh[k0];
        }
    }
    for (m, (cm, sm)) in angle_multiples(c1, s1).enumerate().take(order).skip(1) {
        for l in m..order {
            let k0 = l * l + l;
            let t = cm * light_sh[k0 + m] + sm * light_sh[k0 - m];
            let f = brdf(l, m);
            for c in 0..3 {
                out[c] += f[c] * t;
            }
        }
    }
    out
}

/// `(θo, φo)` of the unit view direction `wo` (world) in `frame`.
#[must_use]
pub fn view_angles(frame: &Frame, wo: DVec3) -> (f64, f64) {
    let l = frame.to_local(wo);
    (polylight_math::robust::safe_acos(l.z), l.y.atan2(l.x))
}

#[cfg(test)]
mod tests {
    use super::*;
    use polylight_math::quadrature::gauss_legendre;
    use polylight_math::rng::Pcg32;
    use polylight_math::sh::{index, normalized_legendre};
    use polylight_math::shint::integrate_sh;
    use polylight_math::sphere::{PlaneNode, SphericalPolygon, TreeScratch, clip_by_plane, split_by_tree};
    use std::f64::consts::PI;

    const ORDER: usize = 8;

    fn light() -> Vec<DVec3> {
        vec![
            DVec3::new(-0.8, 1.0, -0.6),
            DVec3::new(-0.8, 1.0, 0.7),
            DVec3::new(0.9, 1.2, 0.7),
            DVec3::new(0.9, 1.2, -0.6),
        ]
    }

    /// A random BSPVT-like tree per face with all leaves V̄ = `vbar`.
    fn random_trees(rng: &mut Pcg32, depth: usize, vbar: impl Fn(&mut Pcg32) -> f32) -> (Vec<PlaneNode>, [u32; 6]) {
        fn build(
            rng: &mut Pcg32,
            depth: usize,
            face: usize,
            nodes: &mut Vec<PlaneNode>,
            vbar: &dyn Fn(&mut Pcg32) -> f32,
        ) -> u32 {
            let id = nodes.len() as u32;
            if depth == 0 {
                let v = vbar(rng);
                nodes.push(PlaneNode::Leaf(v));
                return id;
            }
            nodes.push(PlaneNode::Leaf(0.0));
            // A random face line sin θ x − cos θ y + c = 0 → N = sinθ U − cosθ V + c W (§2.3).
            let th = PI * rng.next_f64();
            let c = 1.6 * (rng.next_f64() - 0.5);
            let [u, v, w] = cubemap::FACE_AXES[face];
            let normal = th.sin() * u - th.cos() * v + c * w;
            let a = build(rng, depth - 1, face, nodes, vbar);
            let b = build(rng, depth - 1, face, nodes, vbar);
            nodes[id as usize] = PlaneNode::Split { normal, children: [a, b] };
            id
        }
        let mut nodes = Vec::new();
        let mut roots = [0; 6];
        for (f, r) in roots.iter_mut().enumerate() {
            *r = build(rng, depth, f, &mut nodes, &vbar);
        }
        (nodes, roots)
    }

    /// V ≡ 1: bspvt equals unshadowed to 1e-9 (issue acceptance), for trees
    /// that cut the light into many pieces; and with the shortcut disabled by
    /// construction (all pieces integrated) as well.
    #[test]
    fn all_visible_tree_equals_unshadowed() {
        let mut rng = Pcg32::new(5, 5);
        let (nodes, roots) = random_trees(&mut rng, 5, |_| 1.0);
        let x = DVec3::new(0.1, 0.0, 0.05);
        let frame = Frame::from_normal(DVec3::new(0.1, 1.0, -0.2).normalize());
        let mut s = LightStepScratch::new(ORDER);
        let (mut a, mut b) = (vec![0.0; ORDER * ORDER], vec![0.0; ORDER * ORDER]);
        light_sh_unshadowed(x, &frame, &light(), &mut s, &mut a);
        let stats = light_sh_bspvt(x, &frame, &light(), nodes.as_slice(), &roots, &mut s, &mut b);
        assert!(stats.pieces > 6, "the test trees must cut the light");
        assert_eq!(stats.integrated, 1, "the linearity shortcut integrates the whole light once");
        for (x, y) in a.iter().zip(&b) {
            assert!((x - y).abs() < 1e-9);
        }
        // Mixed V̄: shortcut and direct sums must agree with each other. Build
        // the same tree with V̄ ∈ {0.25, 1} and compare against a
        // piece-by-piece reference computed here.
        let mut rng = Pcg32::new(6, 6);
        let (nodes, roots) = random_trees(&mut rng, 4, |r| if r.next_f64() < 0.2 { 0.25 } else { 1.0 });
        let got = {
            let mut out = vec![0.0; ORDER * ORDER];
            light_sh_bspvt(x, &frame, &light(), nodes.as_slice(), &roots, &mut s, &mut out);
            out
        };
        let (want, _) = piece_by_piece(x, &frame, &nodes, &roots, ORDER);
        for (x, y) in got.iter().zip(&want) {
            assert!((x - y).abs() < 1e-12, "{x} vs {y}");
        }
    }

    /// `Σ V̄ ∫ Y_k` over the leaf pieces, piece by piece: each face clip and
    /// tree split done on its own (`clip_by_plane`, `split_by_tree`), each
    /// piece moved into the fixed frame, horizon-clipped and integrated by
    /// `integrate_sh` — none of the light step's rebasing, labelling or
    /// merging. Also returns the number of (non-degenerate) piece edges.
    fn piece_by_piece(
        x: DVec3,
        frame: &Frame,
        nodes: &[PlaneNode],
        roots: &[u32; 6],
        order: usize,
    ) -> (Vec<f64>, usize) {
        let mut want = vec![0.0; order * order];
        let mut edges = 0;
        let dirs: Vec<DVec3> = light().iter().map(|p| *p - x).collect();
        for (face, &root) in roots.iter().enumerate() {
            let mut q: Verts = dirs.iter().copied().collect();
            for n in cubemap::frustum_normals(face) {
                let mut o = Verts::new();
                clip_by_plane(&q, n, &mut o);
                q = o;
            }
            if q.len() < 3 {
                continue;
            }
            split_by_tree(nodes, root, &q, &mut TreeScratch::default(), |v, piece| {
                let local: Vec<DVec3> = piece.iter().map(|d| frame.to_local(*d)).collect();
                if let Some(p) = SphericalPolygon::from_clipped(&local).and_then(|p| p.clip_to_horizon()) {
                    if v != 0.0 {
                        edges += p.vertices().len();
                    }
                    for (w, c) in want.iter_mut().zip(integrate_sh(&p, order)) {
                        *w += f64::from(v) * c;
                    }
                }
            });
        }
        (want, edges)
    }

    /// Agreement of the light step (rebased, labelled, boundary-merged) with
    /// the piece-by-piece sum, absolute (`|∫ Y_k| ≤ Ω·max|Y| ≲ 1` here).
    const MERGED_AGREEMENT: f64 = 1e-11;

    /// The merged-boundary light step (n ≥ `EDGE_MERGE_MIN_ORDER`) and the
    /// per-piece one (n = 4) equal the piece-by-piece sum for random trees
    /// with V̄ ∈ {0, ¼, ½, 1}, from viewpoints where the light crosses cube
    /// faces and the horizon; and merging integrates fewer edges than the
    /// pieces have.
    #[test]
    fn merged_boundary_equals_piece_by_piece_sum() {
        let mut rng = Pcg32::new(41, 2);
        let (mut merged_edges, mut piece_edges) = (0usize, 0usize);
        for case in 0..12 {
            let values = [0.0f32, 0.25, 0.5, 1.0];
            let (nodes, roots) = random_trees(&mut rng, 4, |r| values[(r.next_f64() * 4.0) as usize % 4]);
            let x = DVec3::new(0.6 * rng.next_f64() - 0.3, 0.4 * rng.next_f64() - 0.2, 0.6 * rng.next_f64() - 0.3);
            let normal = DVec3::new(rng.next_f64() - 0.5, 0.3 + rng.next_f64(), rng.next_f64() - 0.5).normalize();
            let frame = Frame::from_normal(normal);
            for order in [4usize, EDGE_MERGE_MIN_ORDER, 16] {
                let mut s = LightStepScratch::new(order);
                let mut got = vec![0.0; order * order];
                let stats = light_sh_bspvt(x, &frame, &light(), nodes.as_slice(), &roots, &mut s, &mut got);
                let (want, edges) = piece_by_piece(x, &frame, &nodes, &roots, order);
                for (k, (a, b)) in got.iter().zip(&want).enumerate() {
                    assert!((a - b).abs() < MERGED_AGREEMENT, "case {case}, n={order}, k={k}: {a} vs {b}");
                }
                if order >= EDGE_MERGE_MIN_ORDER {
                    merged_edges += stats.edges as usize;
                    piece_edges += edges;
                }
            }
        }
        assert!(merged_edges < piece_edges, "merging saved nothing: {merged_edges} vs {piece_edges}");
    }

    /// With constant visibility V ≡ 1 (`v = √(4π) δ_k0`), the Wang product
    /// returns the light vector itself, so `wang` equals `unshadowed`.
    #[test]
    fn wang_with_constant_visibility_equals_unshadowed() {
        let order = 6;
        let gaunt = GauntTable::new(order);
        let x = DVec3::new(0.05, 0.0, -0.1);
        let frame = Frame::from_normal(DVec3::new(0.0, 1.0, 0.3).normalize());
        let mut s = LightStepScratch::new(order);
        let n2 = order * order;
        let mut vsh = vec![0.0f64; n2];
        vsh[0] = (4.0 * PI).sqrt();
        let (mut ell, mut vis, mut out, mut plain) = (vec![0.0; n2], vec![0.0; n2], vec![0.0; n2], vec![0.0; n2]);
        light_sh_wang(x, &frame, &light(), &vsh, &gaunt, &mut s, &mut ell, &mut vis, &mut out);
        light_sh_unshadowed(x, &frame, &light(), &mut s, &mut plain);
        for (a, b) in out.iter().zip(&plain) {
            assert!((a - b).abs() < 1e-12, "{a} vs {b}");
        }
    }

    /// The fixed-frame + rotation path equals shading directly in the
    /// view-aligned frame (where the BRDF table is defined), for a BRDF-like
    /// coefficient vector with arbitrary m ≥ 0 content.
    #[test]
    fn view_rotation_matches_direct_view_aligned_integration() {
        let mut rng = Pcg32::new(9, 9);
        let order = 10;
        let n = DVec3::new(0.2, 1.0, 0.1).normalize();
        let x = DVec3::new(0.0, 0.1, 0.0);
        let wo = DVec3::new(0.7, 0.6, -0.3).normalize();
        let mut brdf = vec![[0.0; 3]; order * order];
        for l in 0..order {
            for m in 0..=l {
                brdf[index(l, m as i32)] = [rng.next_f64(), rng.next_f64(), rng.next_f64()];
            }
        }
        let fixed = Frame::from_normal(n);
        let mut s = LightStepScratch::new(order);
        let mut light_sh = vec![0.0; order * order];
        light_sh_unshadowed(x, &fixed, &light(), &mut s, &mut light_sh);
        let (_, phi_o) = view_angles(&fixed, wo);
        let got = shade_view(order, &light_sh, &brdf, phi_o);
        // Direct: the light in the view-aligned frame, unrotated BRDF.
        let va = Frame::view_aligned(n, wo);
        assert!(va.to_local(wo).y.abs() < 1e-14);
        let local: Vec<DVec3> = light().iter().map(|p| va.to_local(*p - x)).collect();
        let p = SphericalPolygon::from_clipped(&local).unwrap().clip_to_horizon().unwrap();
        let ell = integrate_sh(&p, order);
        let mut want = [0.0; 3];
        for k in 0..order * order {
            for c in 0..3 {
                want[c] += brdf[k][c] * ell[k];
            }
        }
        for c in 0..3 {
            assert!((got[c] - want[c]).abs() < 1e-12, "{got:?} vs {want:?}");
        }
    }

    /// Lambertian BRDF: with its exact SH coefficients (zonal, from
    /// independent quadrature of ρ/π·max(0, z) against Y_l0), the shading
    /// converges to Lambert's formula ρ/π · ½ Σ_e γ_e (u_e·z) as n grows.
    #[test]
    fn lambert_converges_to_exact_formula() {
        let x = DVec3::ZERO;
        let frame = Frame::from_normal(DVec3::Y);
        let rho = 0.8;
        // Exact: clip the light to the horizon in the local frame, edge formula.
        let local: Vec<DVec3> = light().iter().map(|p| frame.to_local(*p - x)).collect();
        let p = SphericalPolygon::from_clipped(&local).unwrap().clip_to_horizon().unwrap();
        let v = p.vertices();
        let exact: f64 = rho / PI
            * (0..v.len())
                .map(|e| {
                    let (a, b) = (v[e], v[(e + 1) % v.len()]);
                    0.5 * polylight_math::robust::angle_between(a, b) * a.cross(b).normalize().z
                })
                .sum::<f64>();
        let (zs, wz) = gauss_legendre(200);
        let mut errors = Vec::new();
        for order in [2usize, 4, 8, 16] {
            let mut brdf = vec![[0.0; 3]; order * order];
            for l in 0..order {
                // f_l0 = 2π ∫_0^1 (ρ/π) z P̄_l^0(z) dz, GL on [0, 1].
                let c: f64 = zs
                    .iter()
                    .zip(&wz)
                    .map(|(t, w)| {
                        let z = 0.5 * (t + 1.0);
                        0.5 * w * 2.0 * PI * rho / PI * z * normalized_legendre(order, z)[l * (l + 1) / 2]
                    })
                    .sum();
                brdf[index(l, 0)] = [c; 3];
            }
            let mut s = LightStepScratch::new(order);
            let mut light_sh = vec![0.0; order * order];
            light_sh_unshadowed(x, &frame, &light(), &mut s, &mut light_sh);
            let got = shade_view(order, &light_sh, &brdf, 0.3)[0];
            errors.push((got - exact).abs() / exact);
        }
        eprintln!("Lambert relative error at n = 2, 4, 8, 16: {errors:?}");
        assert!(errors[3] < errors[1] && errors[1] < errors[0], "{errors:?}");
        // Measured: 2.2e-1, 2.6e-2, 2.9e-3, 3.8e-5 (roughly n^-3, faster at n = 16).
        assert!(errors[2] < 5e-3 && errors[3] < 1e-4, "{errors:?}");
    }
}
