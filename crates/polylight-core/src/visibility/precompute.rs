//! The precomputation stage (paper §3.1 step ①; `docs/method.md` §2.4, §6.1):
//! for every vertex, the visibility cube map, six face BSPVTs and optionally
//! the SH visibility of the baseline.
//!
//! Vertices are processed in parallel by rayon over fixed chunks of
//! [`VERTEX_CHUNK`] vertices; every vertex's result depends on that vertex
//! alone and results are concatenated in vertex order, so the output is
//! bit-identical for any thread count. Runs inside the caller's rayon pool
//! (libraries never build the global pool).

use super::Occluder;
use super::boundary::refine_face;
use super::bspvt::{Bspvt, FaceInput, MAX_REFINE_STEPS, TreeSettings, build_face_tree};
use super::cubemap::{TexelTable, VisibilityCubeMap, trace_cube_map};
use super::edges::{FaceLine, boundary_texels, detect_lines};
use super::exact::silhouette_lines;
use super::sh_visibility::{MAX_SH_VISIBILITY_ORDER, ShVisibility, project_cube_map};
use crate::progress::Progress;
use glam::DVec3;
use polylight_math::sh::ShEvaluator;
use polylight_math::sphere::PlaneNode;
use rayon::prelude::*;

/// Version of the stage's results: bump whenever a change makes the same
/// settings give other trees or SH visibility (visibility caches key on it).
///
/// 2: the stricter `SphericalPolygon::new` of the fuzzing fixes (scaled
/// normalisation, interior and hemisphere margins) changes the solid angle of
/// a few nearly degenerate cells, and so a few trees (full dragon: 26,426,258
/// → 26,426,274 nodes).
///
/// 3: sample weights rounded to [`super::bspvt::WEIGHT_QUANTUM`] so that the
/// split costs are exact sums (added in SIMD lanes); a few near-tied splits
/// change.
pub const PRECOMPUTE_VERSION: u32 = 3;

/// Vertices per parallel work item (and per progress increment).
pub const VERTEX_CHUNK: usize = 64;

/// Largest accepted cube-map resolution (memory of one map: `6R²` f32).
pub const MAX_RESOLUTION: usize = 1024;

/// Where candidate split lines come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CandidateMode {
    /// Edge detection on the cube-map faces (the paper's method; `docs/method.md` §2.4.2–§2.4.3).
    Image,
    /// Projected occluder triangle edges (`docs/method.md` §2.4.4).
    Exact,
}

impl CandidateMode {
    /// Every mode.
    pub const ALL: [Self; 2] = [Self::Image, Self::Exact];

    /// `"image"` / `"exact"`.
    #[must_use]
    pub fn name(&self) -> &'static str {
        match self {
            Self::Image => "image",
            Self::Exact => "exact",
        }
    }
}

/// An unknown candidate mode name.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown candidate mode `{0}` (expected image or exact)")]
pub struct UnknownMode(pub String);

impl std::str::FromStr for CandidateMode {
    type Err = UnknownMode;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::ALL.into_iter().find(|m| m.name() == s).ok_or_else(|| UnknownMode(s.to_string()))
    }
}

/// Settings of the stage.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PrecomputeSettings {
    /// Cube-map resolution `R`.
    pub resolution: usize,
    /// `s×s` rays per texel.
    pub supersampling: usize,
    /// Tree construction.
    pub tree: TreeSettings,
    /// Candidate source.
    pub mode: CandidateMode,
    /// Largest SH visibility order to compute (0 = none).
    pub sh_order: usize,
}

/// Default cube-map resolution `R = 16`, chosen by measurement
/// (`benches/precompute.rs`; numbers in `docs/perf.md`): misclassification
/// against fresh ray casts falls slowly with `R` while the cost, dominated by
/// ray casting, grows ∝ R². R = 16 halves the error of R = 8 and is the
/// largest resolution that keeps the 100k-vertex dragon near the 3-minute
/// budget.
pub const DEFAULT_RESOLUTION: usize = 16;

impl Default for PrecomputeSettings {
    fn default() -> Self {
        Self {
            resolution: DEFAULT_RESOLUTION,
            supersampling: 1,
            tree: TreeSettings::default(),
            mode: CandidateMode::Image,
            sh_order: 0,
        }
    }
}

impl std::fmt::Display for PrecomputeSettings {
    /// Every setting on one line, e.g. for cache mismatch messages.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let (t, e) = (&self.tree, &self.tree.edges);
        write!(
            f,
            "R={} supersampling={} mode={} τ={} n_min={} d_max={} ε0={} K={} θ_bins={} vote_spread={} min_votes={} refine_steps={} sh_order={}",
            self.resolution,
            self.supersampling,
            self.mode.name(),
            t.threshold,
            t.min_texels,
            t.max_depth,
            t.snap,
            e.max_candidates,
            e.theta_bins,
            e.vote_spread,
            e.min_votes,
            t.refine_steps,
            self.sh_order
        )
    }
}

/// Per vertex: the ray origin (the vertex position already offset off the
/// surface towards `+n`, e.g. by `Geometry::vertex_ray_origin`, `docs/method.md` §2.4.1) and the
/// unit normal that defines the horizon.
#[derive(Debug, Clone, Copy)]
pub struct VertexInput<'a> {
    /// Ray origins.
    pub origins: &'a [DVec3],
    /// Unit normals (same length).
    pub normals: &'a [DVec3],
}

/// Why the stage cannot run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PrecomputeError {
    /// Mismatched input lengths.
    #[error("{origins} vertex ray origins but {normals} normals")]
    LengthMismatch { origins: usize, normals: usize },
    /// A non-finite position or a normal that is not a unit vector.
    #[error("vertex {vertex}: {what}")]
    BadVertex { vertex: usize, what: String },
    /// A setting out of range.
    #[error("setting `{name}` = {value}: {expected}")]
    BadSetting { name: &'static str, value: String, expected: String },
    /// Stopped on request ([`Progress::cancelled`]).
    #[error("precomputation cancelled")]
    Cancelled,
}

/// Counters of one run.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct PrecomputeStats {
    /// Rays cast (cube maps, boundary-refinement bisections and exact-mode
    /// first-hit queries).
    pub rays: u64,
    /// Face trees built from non-uniform faces.
    pub split_faces: u64,
}

/// The stage's artifact.
#[derive(Debug, Clone, PartialEq)]
pub struct Precomputed {
    /// What it was made with.
    pub settings: PrecomputeSettings,
    /// All vertices' trees.
    pub trees: Bspvt,
    /// SH visibility up to `settings.sh_order` (if > 0).
    pub sh: Option<ShVisibility>,
    /// Counters.
    pub stats: PrecomputeStats,
}

impl Precomputed {
    /// Copies trees and SH visibility out of a shared buffer (a
    /// memory-mapped cache), if they are views into one.
    pub fn make_owned(&mut self) {
        self.trees.make_owned();
        if let Some(sh) = &mut self.sh {
            sh.make_owned();
        }
    }

    /// Appends the trees (and SH visibility) of `other`'s points after this
    /// one's: the result equals one precomputation over both point lists
    /// (every point's trees depend on that point alone).
    ///
    /// # Errors
    /// Other settings.
    pub fn append(&mut self, other: &Precomputed) -> Result<(), String> {
        if other.settings != self.settings {
            return Err(format!("precomputed with {}, cannot follow {}", other.settings, self.settings));
        }
        self.trees.append(&other.trees);
        match (&mut self.sh, &other.sh) {
            (Some(a), Some(b)) => a.append(b)?,
            (None, None) => {}
            _ => return Err("one part has SH visibility, the other not".into()),
        }
        self.stats.rays += other.stats.rays;
        self.stats.split_faces += other.stats.split_faces;
        Ok(())
    }
}

/// Validates the settings.
///
/// # Errors
/// [`PrecomputeError::BadSetting`].
pub fn validate_settings(s: &PrecomputeSettings) -> Result<(), PrecomputeError> {
    let bad = |name, value: String, expected: &str| {
        Err(PrecomputeError::BadSetting { name, value, expected: expected.to_string() })
    };
    if !(2..=MAX_RESOLUTION).contains(&s.resolution) {
        return bad("resolution", s.resolution.to_string(), &format!("expected 2 ..= {MAX_RESOLUTION}"));
    }
    if !(1..=8).contains(&s.supersampling) {
        return bad("supersampling", s.supersampling.to_string(), "expected 1 ..= 8");
    }
    if !(s.tree.threshold >= 0.0 && s.tree.threshold.is_finite()) {
        return bad("threshold", s.tree.threshold.to_string(), "expected a finite τ ≥ 0");
    }
    if !(0.0..0.5).contains(&s.tree.snap) {
        return bad("snap", s.tree.snap.to_string(), "expected 0 ≤ ε0 < 0.5");
    }
    if s.tree.max_depth == 0 || s.tree.max_depth > 64 {
        return bad("max_depth", s.tree.max_depth.to_string(), "expected 1 ..= 64");
    }
    if s.tree.refine_steps > MAX_REFINE_STEPS {
        return bad("refine_steps", s.tree.refine_steps.to_string(), &format!("expected 0 ..= {MAX_REFINE_STEPS}"));
    }
    if s.sh_order > MAX_SH_VISIBILITY_ORDER {
        return bad("sh_order", s.sh_order.to_string(), &format!("expected 0 ..= {MAX_SH_VISIBILITY_ORDER}"));
    }
    Ok(())
}

/// One vertex's six face trees in local indices.
#[derive(Debug, Clone, PartialEq)]
pub struct VertexTrees {
    /// Nodes; links index into this vector.
    pub nodes: Vec<PlaneNode>,
    /// Root per face.
    pub roots: [u32; 6],
    /// Boundary-refinement and exact-mode first-hit rays.
    pub extra_rays: u64,
    /// Faces that needed a split.
    pub split_faces: u64,
}

/// The candidate lines of one face (mode's lines plus the horizon).
fn face_candidates<O: Occluder + ?Sized>(
    occluder: &O,
    origin: DVec3,
    normal: DVec3,
    face: usize,
    map: &VisibilityCubeMap,
    table: &TexelTable,
    boundary: &[super::edges::BoundaryTexel],
    points: &[super::edges::BoundaryTexel],
    settings: &PrecomputeSettings,
    extra_rays: &mut u64,
) -> Vec<FaceLine> {
    let r = table.resolution();
    let mut lines = Vec::new();
    // The horizon n·d = 0 is a great circle known exactly: (a, b, c) = (n·U, n·V, n·W).
    let [u, v, w] = polylight_math::cubemap::FACE_AXES[face];
    if let Some(h) = FaceLine::from_abc(normal.dot(u), normal.dot(v), normal.dot(w)) {
        lines.push(h);
    }
    let image = |lines: &mut Vec<FaceLine>| {
        lines.extend(detect_lines(points, r, &settings.tree.edges));
    };
    match settings.mode {
        CandidateMode::Image => image(&mut lines),
        CandidateMode::Exact => {
            let mut tris: Vec<[DVec3; 3]> = Vec::new();
            let face_values = map.face(face);
            for b in boundary {
                let t = face * r * r + b.id as usize;
                let d = table.dir(t);
                if face_values[b.id as usize] >= 0.5 || d.dot(normal) <= 0.0 {
                    continue;
                }
                *extra_rays += 1;
                if let Some(tri) = occluder.first_hit_triangle(origin, d) {
                    let key = |t: &[DVec3; 3]| t.map(|p| p.to_array().map(f64::to_bits));
                    if !tris.iter().any(|x| key(x) == key(&tri)) {
                        tris.push(tri);
                    }
                }
            }
            if tris.is_empty() {
                image(&mut lines);
            } else {
                lines.extend(silhouette_lines(face, origin, &tris, boundary, r, settings.tree.edges.max_candidates));
            }
        }
    }
    lines
}

/// Builds the six face trees of one vertex from its cube map.
pub fn build_vertex_trees<O: Occluder + ?Sized>(
    occluder: &O,
    origin: DVec3,
    normal: DVec3,
    map: &VisibilityCubeMap,
    table: &TexelTable,
    settings: &PrecomputeSettings,
) -> VertexTrees {
    let r = table.resolution();
    let mut out = VertexTrees { nodes: Vec::new(), roots: [0; 6], extra_rays: 0, split_faces: 0 };
    for face in 0..6 {
        let values = map.face(face);
        if values.iter().all(|&v| v == values[0]) {
            let input = FaceInput { face, values, table, candidates: &[], boundary: &[], extra: &[], crossings: false };
            out.roots[face] = build_face_tree(&input, &settings.tree, &mut out.nodes);
            continue;
        }
        out.split_faces += 1;
        let b = boundary_texels(values, r, |i| table.coord(i));
        let refined = refine_face(occluder, origin, normal, face, values, table, &b, settings.tree.refine_steps);
        out.extra_rays += refined.rays;
        // Lines are fitted to the refined crossings where there are any.
        let crossings = !refined.crossings.is_empty();
        let points = if crossings { &refined.crossings } else { &b };
        let candidates =
            face_candidates(occluder, origin, normal, face, map, table, &b, points, settings, &mut out.extra_rays);
        let input = FaceInput {
            face,
            values,
            table,
            candidates: &candidates,
            boundary: points,
            extra: &refined.samples,
            crossings,
        };
        out.roots[face] = build_face_tree(&input, &settings.tree, &mut out.nodes);
    }
    out
}

struct VertexResult {
    trees: VertexTrees,
    sh: Vec<f32>,
    rays: u64,
}

fn process_vertex<O: Occluder + ?Sized>(
    occluder: &O,
    origin: DVec3,
    normal: DVec3,
    table: &TexelTable,
    settings: &PrecomputeSettings,
    eval: Option<&ShEvaluator>,
) -> VertexResult {
    let map = trace_cube_map(occluder, origin, normal, table, settings.supersampling);
    let trees = build_vertex_trees(occluder, origin, normal, &map, table, settings);
    let sh = eval.map_or_else(Vec::new, |e| {
        let mut c = vec![0.0; e.order() * e.order()];
        project_cube_map(&map, table, normal, e, &mut c);
        c.into_iter().map(|x| x as f32).collect()
    });
    VertexResult { rays: map.rays + trees.extra_rays, trees, sh }
}

/// Runs the stage for all vertices; reports one progress unit per vertex.
///
/// # Errors
/// Bad settings or vertex data ([`PrecomputeError`]).
pub fn precompute<O: Occluder + ?Sized>(
    occluder: &O,
    vertices: VertexInput<'_>,
    settings: &PrecomputeSettings,
    progress: &dyn Progress,
) -> Result<Precomputed, PrecomputeError> {
    validate_settings(settings)?;
    let nv = vertices.origins.len();
    if vertices.normals.len() != nv {
        return Err(PrecomputeError::LengthMismatch { origins: nv, normals: vertices.normals.len() });
    }
    for (k, (p, n)) in vertices.origins.iter().zip(vertices.normals).enumerate() {
        if !p.is_finite() {
            return Err(PrecomputeError::BadVertex { vertex: k, what: format!("ray origin {p} is not finite") });
        }
        if !n.is_finite() || (n.length() - 1.0).abs() > 1e-6 {
            return Err(PrecomputeError::BadVertex { vertex: k, what: format!("normal {n} is not a unit vector") });
        }
    }
    let table = TexelTable::new(settings.resolution);
    let eval = (settings.sh_order > 0).then(|| ShEvaluator::new(settings.sh_order));
    let chunks: Vec<Option<Vec<VertexResult>>> = (0..nv.div_ceil(VERTEX_CHUNK))
        .into_par_iter()
        .map(|c| {
            if progress.cancelled() {
                return None;
            }
            let range = c * VERTEX_CHUNK..((c + 1) * VERTEX_CHUNK).min(nv);
            let n = range.len();
            let res: Vec<VertexResult> = range
                .map(|v| {
                    process_vertex(occluder, vertices.origins[v], vertices.normals[v], &table, settings, eval.as_ref())
                })
                .collect();
            progress.inc(n as u64);
            Some(res)
        })
        .collect();
    let Some(chunks) = chunks.into_iter().collect::<Option<Vec<_>>>() else {
        return Err(PrecomputeError::Cancelled);
    };
    let mut trees = Bspvt::default();
    let mut sh = Vec::new();
    let mut stats = PrecomputeStats::default();
    for r in chunks.into_iter().flatten() {
        trees.push_vertex(&r.trees.nodes, r.trees.roots);
        sh.extend_from_slice(&r.sh);
        stats.rays += r.rays;
        stats.split_faces += r.trees.split_faces;
    }
    Ok(Precomputed { settings: *settings, trees, sh: eval.map(|e| ShVisibility::new(e.order(), sh)), stats })
}
