//! Where per-vertex shading cannot be interpolated: the refinement criterion
//! (ours; `ARCHITECTURE.md` § Refinement).
//!
//! Interpolating per-vertex radiance across a triangle is wrong where the
//! visibility changes between its corners — a shadow boundary, a penumbra, a
//! contact. The criterion compares the endpoints of every edge by their
//! visibility, **independently of the lights** (the refined mesh must serve
//! any light position, e.g. in the viewer):
//!
//! `D(a, b) = Σ_d ω_d |V_a(d) − V_b(d)|`   (steradians)
//!
//! over the texel centres `d` of a cube map of resolution
//! [`SIGNATURE_RESOLUTION`] (their exact solid angles `ω_d`), with `V_p(d)`
//! the visibility tree's `V̄` of point `p` in direction `d` — zero below the
//! point's horizon. `D` is the solid angle on which the two endpoints
//! disagree about what they see: 0 for two points with the same view of the
//! sky, up to 2π. An edge with `D` above [`RefineSettings::threshold`] is
//! split (by longest-edge bisection, [`crate::mesh`]), new points get
//! their own trees, and the criterion runs again on the new edges, until no
//! edge exceeds the threshold or the point budget is spent.
//!
//! Each point's visibility at the `6 R²` directions is its **signature**,
//! quantised to a byte per direction ([`SIGNATURE_LEVELS`]); an edge then
//! costs one pass over two byte arrays.

use crate::mesh::ShadingMesh;
use crate::visibility::Bspvt;
use crate::visibility::cubemap::TexelTable;
use glam::DVec3;
use polylight_math::cubemap::face_of;
use rayon::prelude::*;

/// Version of the refinement's results: bump whenever a change makes the
/// same settings refine differently (visibility caches key on it).
///
/// 5: tessellation of long edges ([`RefineSettings::max_edge`]) before the
/// criterion.
pub const REFINE_VERSION: u32 = 5;

/// Cube-map resolution of the signatures: `6 · 8² = 384` directions, ≈ 0.033 sr
/// each — finer than the light sizes that matter, coarse enough that a
/// signature is 384 bytes.
pub const SIGNATURE_RESOLUTION: usize = 8;

/// Quantisation levels of `V̄` in a signature (one byte).
pub const SIGNATURE_LEVELS: f64 = 255.0;

/// Which triangles a refinement splits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RefineMode {
    /// Where the visibility criterion says (module docs).
    Visibility,
    /// Everywhere, longest edges first: near-uniform subdivision to the same
    /// point budget (the comparison adaptive refinement must beat).
    Uniform,
}

/// Settings of the refinement.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RefineSettings {
    /// The criterion.
    pub mode: RefineMode,
    /// Most points of the refined mesh (input points included).
    pub max_points: usize,
    /// An edge whose endpoints' visibility differs on more than this solid
    /// angle (sr) is split.
    pub threshold: f64,
    /// Most rounds of criterion → bisection → new trees (0: tessellation
    /// only).
    pub max_rounds: usize,
    /// Tessellation first: triangles with an edge longer than this are split
    /// (longest-edge bisection, rounds until none is left or the budget is
    /// spent), light-independently, so that a mesh of large faces (a room of
    /// one quad per wall) has shading points to interpolate between
    /// ([`default_max_edge`]). `None`: no tessellation.
    pub max_edge: Option<f64>,
}

impl RefineSettings {
    /// The default criterion with a budget of `max_points`: threshold
    /// [`DEFAULT_THRESHOLD`], [`DEFAULT_ROUNDS`] rounds.
    #[must_use]
    pub fn with_budget(max_points: usize) -> Self {
        Self {
            mode: RefineMode::Visibility,
            max_points,
            threshold: DEFAULT_THRESHOLD,
            max_rounds: DEFAULT_ROUNDS,
            max_edge: None,
        }
    }

    /// Tessellation alone: no edge longer than `max_edge`, at most
    /// `max_points` points.
    #[must_use]
    pub fn tessellation(max_edge: f64, max_points: usize) -> Self {
        Self { max_rounds: 0, max_edge: Some(max_edge), ..Self::with_budget(max_points) }
    }

    /// Checks every field.
    ///
    /// # Errors
    /// [`RefineError`] naming the field.
    pub fn validate(&self) -> Result<(), RefineError> {
        if !(self.threshold.is_finite() && self.threshold >= 0.0) {
            return Err(RefineError::Threshold(self.threshold));
        }
        if self.max_rounds == 0 && self.max_edge.is_none() {
            return Err(RefineError::Rounds);
        }
        if let Some(e) = self.max_edge
            && !(e.is_finite() && e > 0.0)
        {
            return Err(RefineError::MaxEdge(e));
        }
        Ok(())
    }

    /// Uniform refinement to `max_points` (threshold unused).
    #[must_use]
    pub fn uniform(max_points: usize) -> Self {
        Self { mode: RefineMode::Uniform, max_rounds: 64, ..Self::with_budget(max_points) }
    }
}

/// Refinement settings that cannot be used.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum RefineError {
    /// A threshold that is not a finite number ≥ 0.
    #[error("refinement threshold must be a finite number ≥ 0, got {0}")]
    Threshold(f64),
    /// No rounds and no tessellation.
    #[error("refinement needs at least one round (or a tessellation edge length)")]
    Rounds,
    /// A tessellation edge length that is not a finite number > 0.
    #[error("tessellation edge length must be a finite number > 0, got {0}")]
    MaxEdge(f64),
}

/// [`default_max_edge`]'s divisions of the scene's bounding-box diagonal:
/// the Cornell box's 0.55 m walls get 28 edges a side.
pub const DEFAULT_EDGE_DIVISIONS: f64 = 48.0;

/// A scene is tessellated by default ([`needs_tessellation`]) when one of
/// its edges is longer than its bounding-box diagonal / this: a model of
/// faces spanning a sixth of the scene or more (a room of one quad per wall,
/// a ground plane of two triangles) has too few shading points. The paper's
/// dragon on its 120 × 120 floor grid (longest edge 0.035 m of 4.4 m) and the
/// hand-tessellated blocker scenes (0.42 m of 2.9 m) are left alone.
pub const TESSELLATION_TRIGGER_DIVISIONS: f64 = 6.0;

/// Whether a scene whose bounding box has diagonal `diagonal` and whose
/// longest edge is `longest` is tessellated by default
/// ([`TESSELLATION_TRIGGER_DIVISIONS`]).
#[must_use]
pub fn needs_tessellation(longest: f64, diagonal: f64) -> bool {
    longest > diagonal / TESSELLATION_TRIGGER_DIVISIONS
}

/// The longest edge of the triangles `triangles` of points `positions`
/// (a shading mesh's, or the input geometry's).
#[must_use]
pub fn longest_edge(positions: &[DVec3], triangles: &[[u32; 3]]) -> f64 {
    triangles.iter().map(|t| longest_edge_squared(positions, t)).fold(0.0, f64::max).sqrt()
}

/// The squared length of the longest edge of triangle `tri` of points `p`.
fn longest_edge_squared(p: &[DVec3], tri: &[u32; 3]) -> f64 {
    (0..3).map(|i| p[tri[i] as usize].distance_squared(p[tri[(i + 1) % 3] as usize])).fold(0.0, f64::max)
}

/// Most rounds of tessellation (longest-edge bisection halves the longest
/// edges every two rounds or so; 40 rounds are far more than any scene needs
/// to reach the diagonal / 48, and the budget usually ends it first).
pub const MAX_TESSELLATION_ROUNDS: usize = 40;

/// The default tessellation edge length of a scene whose bounding box has
/// diagonal `diagonal`: `diagonal / DEFAULT_EDGE_DIVISIONS`.
#[must_use]
pub fn default_max_edge(diagonal: f64) -> f64 {
    diagonal / DEFAULT_EDGE_DIVISIONS
}

/// The shading triangles with an edge longer than `max_edge`, longest first
/// (ties by id): one round of tessellation.
#[must_use]
pub fn triangles_longer_than(mesh: &ShadingMesh, max_edge: f64) -> Vec<u32> {
    let p = mesh.positions();
    let limit = max_edge * max_edge;
    let mut long: Vec<(f64, u32)> = mesh
        .triangles()
        .iter()
        .enumerate()
        .filter_map(|(t, tri)| {
            let l = longest_edge_squared(p, tri);
            (l > limit).then_some((l, t as u32))
        })
        .collect();
    long.sort_by(|x, y| y.0.total_cmp(&x.0).then(x.1.cmp(&y.1)));
    long.into_iter().map(|(_, t)| t).collect()
}

/// Default [`RefineSettings::threshold`]: about two signature texels.
pub const DEFAULT_THRESHOLD: f64 = 0.06;

/// Default [`RefineSettings::max_rounds`]: each round at most halves edges,
/// so 12 rounds reach 1/4096 of an input edge (the budget or the threshold
/// usually stops refinement first).
pub const DEFAULT_ROUNDS: usize = 12;

/// Per-point visibility signatures (module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct Signatures {
    weights: Vec<f32>,
    dirs: usize,
    values: Vec<u8>,
}

impl Signatures {
    /// An empty set over the standard directions.
    #[must_use]
    pub fn new() -> Self {
        let table = TexelTable::new(SIGNATURE_RESOLUTION);
        let per_face = table.texels_per_face();
        let weights = (0..6 * per_face).map(|t| table.solid_angle(t % per_face) as f32).collect();
        Self { weights, dirs: 6 * per_face, values: Vec::new() }
    }

    /// Number of points with a signature.
    #[must_use]
    pub fn len(&self) -> usize {
        self.values.len() / self.dirs
    }

    /// Whether there are none.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.values.is_empty()
    }

    /// Appends the signatures of the points `trees` holds, from its point
    /// `first` on.
    pub fn extend_from(&mut self, trees: &Bspvt, first: usize) {
        let table = TexelTable::new(SIGNATURE_RESOLUTION);
        let dirs: Vec<_> = (0..self.dirs).map(|t| table.dir(t)).collect();
        let new: Vec<u8> = (first..trees.num_vertices())
            .into_par_iter()
            .flat_map_iter(|v| {
                dirs.iter()
                    .map(|&d| {
                        let value = trees.nodes()[trees.leaf_index_on_face(v, face_of(d), d) as usize].value();
                        (f64::from(value) * SIGNATURE_LEVELS).round() as u8
                    })
                    .collect::<Vec<u8>>()
            })
            .collect();
        self.values.extend_from_slice(&new);
    }

    /// `D(a, b)` (module docs), in steradians.
    #[must_use]
    pub fn difference(&self, a: usize, b: usize) -> f64 {
        let (sa, sb) = (&self.values[a * self.dirs..][..self.dirs], &self.values[b * self.dirs..][..self.dirs]);
        let sum: f32 = sa.iter().zip(sb).zip(&self.weights).map(|((x, y), w)| w * f32::from(x.abs_diff(*y))).sum();
        f64::from(sum) / SIGNATURE_LEVELS
    }
}

impl Default for Signatures {
    fn default() -> Self {
        Self::new()
    }
}

/// The shading triangles whose longest edge is within a factor √2 of the
/// longest of all, longest first (ties by id): one level of
/// [`RefineMode::Uniform`]. Splitting them all caps every edge at about
/// `1/√2` of today's longest, so successive rounds refine by edge length
/// alone — a mesh of fine triangles is not split before a coarse one is
/// done.
#[must_use]
pub fn triangles_by_size(mesh: &ShadingMesh) -> Vec<u32> {
    let p = mesh.positions();
    let scored: Vec<(f64, u32)> =
        mesh.triangles().iter().enumerate().map(|(t, tri)| (longest_edge_squared(p, tri), t as u32)).collect();
    let top = scored.iter().map(|s| s.0).fold(0.0, f64::max);
    let mut level: Vec<(f64, u32)> = scored.into_iter().filter(|s| s.0 >= 0.5 * top).collect();
    level.sort_by(|x, y| y.0.total_cmp(&x.0).then(x.1.cmp(&y.1)));
    level.into_iter().map(|(_, t)| t).collect()
}

/// Fraction of the remaining point budget one round of
/// [`RefineMode::Visibility`] may spend. Spending all of it at once would
/// split every marked triangle once, in priority order, before the children
/// of the most urgent ones are even looked at; spending half per round
/// lets the children (whose priority is re-evaluated with their own trees)
/// compete with the rest, which approximates splitting greedily by priority.
pub const ROUND_BUDGET_FRACTION: f64 = 0.5;

/// Fewest points a round may add regardless of [`ROUND_BUDGET_FRACTION`]
/// (so the last rounds are not vanishingly small).
pub const MIN_ROUND_POINTS: usize = 64;

/// The point cap of the next round: `len` points now, `max_points` in all.
#[must_use]
pub fn round_cap(mode: RefineMode, len: usize, max_points: usize) -> usize {
    let remaining = max_points.saturating_sub(len);
    match mode {
        RefineMode::Uniform => max_points,
        RefineMode::Visibility => {
            let share = ((remaining as f64 * ROUND_BUDGET_FRACTION).ceil() as usize).max(MIN_ROUND_POINTS);
            len + share.min(remaining)
        }
    }
}

/// The shading triangles to refine, most urgent first: those with an edge
/// whose `D` exceeds the threshold, ordered by how far over it the edge
/// is, times its squared length: the error of interpolating across a triangle grows with
/// the difference between its corners and with the area it spans, so a
/// large triangle with a given disagreement is refined before a small one
/// (ties by triangle id).
#[must_use]
pub fn triangles_to_refine(mesh: &ShadingMesh, signatures: &Signatures, settings: &RefineSettings) -> Vec<u32> {
    let p = mesh.positions();
    let mut scored: Vec<(f64, u32)> = mesh
        .triangles()
        .par_iter()
        .enumerate()
        .filter_map(|(t, tri)| {
            let priority = (0..3)
                .map(|i| (tri[i] as usize, tri[(i + 1) % 3] as usize))
                .map(|(a, b)| (p[a].distance_squared(p[b]), a, b))
                .map(|(l2, a, b)| {
                    let over = signatures.difference(a, b) / settings.threshold;
                    if over > 1.0 { over * l2 } else { 0.0 }
                })
                .fold(0.0, f64::max);
            (priority > 0.0).then_some((priority, t as u32))
        })
        .collect();
    scored.sort_by(|x, y| y.0.total_cmp(&x.0).then(x.1.cmp(&y.1)));
    scored.into_iter().map(|(_, t)| t).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::progress::NoProgress;
    use crate::visibility::{Occluder, PrecomputeSettings, VertexInput, precompute};
    use glam::DVec3;

    /// A wall in the plane x = 0.3, 0 < y < 0.5, infinite in z.
    struct Wall;
    impl Occluder for Wall {
        fn occluded(&self, o: DVec3, d: DVec3) -> bool {
            if (0.3 - o.x) * d.x <= 0.0 {
                return false;
            }
            let y = o.y + (0.3 - o.x) / d.x * d.y;
            y > 0.0 && y < 0.5
        }
    }

    /// Two points with the same view differ by 0; a point next to the wall
    /// and one far from it differ by about the solid angle the wall covers
    /// for one and not the other — checked against the texel sum of the
    /// exact visibility.
    #[test]
    fn signature_difference_measures_the_solid_angle_of_disagreement() {
        let origins = vec![DVec3::new(-5.0, 0.01, 0.0), DVec3::new(-5.0, 0.01, 0.2), DVec3::new(0.29, 0.01, 0.0)];
        let normals = vec![DVec3::Y; 3];
        let settings = PrecomputeSettings { resolution: 32, ..PrecomputeSettings::default() };
        let pre =
            precompute(&Wall, VertexInput { origins: &origins, normals: &normals }, &settings, &NoProgress).unwrap();
        let mut s = Signatures::new();
        s.extend_from(&pre.trees, 0);
        assert_eq!(s.len(), 3);
        assert!(s.difference(0, 1) < 0.02, "{}", s.difference(0, 1));
        // Point 2, 1 cm from the wall, sees it over most of the +x half of its
        // hemisphere; point 0, 5.3 m away, over a sliver: compare with the
        // texel sum of the exact visibilities.
        let table = TexelTable::new(SIGNATURE_RESOLUTION);
        let pf = table.texels_per_face();
        let exact: f64 = (0..6 * pf)
            .map(|t| {
                let d = table.dir(t);
                let v = |o: DVec3| f64::from(u8::from(d.y > 0.0 && !Wall.occluded(o, d)));
                table.solid_angle(t % pf) * (v(origins[0]) - v(origins[2])).abs()
            })
            .sum();
        let got = s.difference(0, 2);
        assert!(exact > 0.5 && (got - exact).abs() < 0.1 * exact, "{got} vs {exact}");
    }
}
