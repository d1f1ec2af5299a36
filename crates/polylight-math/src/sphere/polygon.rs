use super::NO_LABEL;
use glam::DVec3;
use smallvec::SmallVec;

/// Inline vertex storage: light polygons are quads or small n-gons and every
/// clip adds at most one vertex, so 12 covers nearly all sub-polygons without
/// touching the heap.
pub type Verts = SmallVec<[DVec3; 12]>;

/// Consecutive vertices closer than this angle (radians) are merged
/// (`docs/method.md` §3.5). Two rounding-level duplicates from a clip differ by ~1e-16; a
/// genuine BSPVT cell edge at cube resolution 4096 still spans ≥ 1e-4.
pub const MERGE_ANGLE: f64 = 1e-9;

/// Edges shorter than this arc are dropped before integrating: their normal
/// `normalize(w_e × w_{e+1})` would be NaN (`docs/method.md` §3.5). Kept below [`MERGE_ANGLE`]
/// so that it is never reached after merging; it guards direct callers.
pub const MIN_EDGE_ANGLE: f64 = 1e-12;

/// Pieces with `|Ω|` below this (steradians) vanish (`docs/method.md` §3.5): their SH integral
/// is below `Ω · max|Y_k| < 1e-13` for every band used here.
pub const MIN_SOLID_ANGLE: f64 = 1e-14;

/// A vertex may lie this far (as a sine of an angle) on the wrong side of an
/// edge plane before a polygon is declared non-convex; collinear input
/// vertices typed by a user to ~10 digits stay accepted.
pub const CONVEXITY_TOLERANCE: f64 = 1e-10;

/// Most input directions [`SphericalPolygon::new`] accepts: its convexity
/// check is quadratic in the vertex count, and user input (`polylight sh
/// polygon --vertices`, the Python bindings) has no other bound. Polygons
/// made by clipping ([`SphericalPolygon::from_clipped`]) are not limited.
pub const MAX_POLYGON_VERTICES: usize = 1024;

/// The mean direction of a polygon's vertices must lie at least this far
/// (as the sine of an angle) inside every edge's great circle
/// ([`SphericalPolygon::new`]): a convex polygon's vertex mean is strictly
/// inside it, while vertices on one great circle (the boundary of a
/// hemisphere, whose "solid angle" is ±2π or 0 depending on rounding) have
/// it on the circle. Rounding puts it at ~1e-16 there; the smallest valid
/// polygon ([`MIN_SOLID_ANGLE`]) still has it ~1e-7 inside.
pub const MIN_INTERIOR_MARGIN: f64 = 1e-12;

/// Every vertex must lie at least this far (as the sine of an angle) inside
/// the hemisphere of the polygon's summed inward edge normals
/// ([`SphericalPolygon::new`]). A polygon with two vertices within ~2× this
/// of antipodal cannot pass (for any hemisphere, one of them is closer to
/// its boundary than half their distance from antipodal). Below it the fan
/// solid angle degrades (measured on a lune-like triangle of dihedral 0.5
/// rad: relative error 6e-5 at 1e-6 from antipodal, 1 % at 1e-7, wrong by
/// 3× at 1e-8; exact to 1e-7 at 1e-5), and the fuzzer's polygons there had
/// Ω > 2π or SH integrals breaking Bessel's inequality.
pub const MIN_HEMISPHERE_MARGIN: f64 = 1e-6;

/// The vertices of a valid polygon go once around its vertex mean: the
/// winding number must be within this of 1.
pub const WINDING_TOLERANCE: f64 = 1e-6;

/// Why a list of directions is not a valid convex spherical polygon.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PolygonError {
    /// Fewer than three distinct vertices.
    #[error("a spherical polygon needs at least 3 distinct vertices, got {0}")]
    TooFewVertices(usize),
    /// More than [`MAX_POLYGON_VERTICES`] directions.
    #[error("a spherical polygon may have at most MAX_POLYGON_VERTICES = {MAX_POLYGON_VERTICES} vertices, got {0}")]
    TooManyVertices(usize),
    /// A vertex is zero, infinite or NaN.
    #[error("vertex {index} ({vertex:?}) is not a finite non-zero direction")]
    BadVertex { index: usize, vertex: [f64; 3] },
    /// Two consecutive vertices are antipodal, so the edge between them is not unique.
    #[error("vertices {0} and {1} are (nearly) antipodal: the great-circle edge between them is undefined")]
    AntipodalEdge(usize, usize),
    /// The vertices are not convex (or not in one open hemisphere).
    #[error("the polygon is not convex: vertex {vertex} lies outside the great circle of edge {edge}")]
    NotConvex { edge: usize, vertex: usize },
    /// Zero area.
    #[error("the polygon is degenerate (solid angle {0:e} sr)")]
    Degenerate(f64),
    /// The vertices do not enclose a convex region strictly inside an open
    /// hemisphere: e.g. they lie on one great circle, or the region
    /// contains two antipodal points (a lune).
    #[error(
        "the polygon does not enclose a convex region strictly inside an open hemisphere (vertices on one great circle, or two antipodal points)"
    )]
    NotInHemisphere,
    /// The vertices go around the polygon more (or less) than once, e.g.
    /// a convex polygon listed twice.
    #[error("the vertices wind {0:.3} times around the polygon; list each vertex of a convex polygon once, in order")]
    Winding(f64),
    /// Valid but clockwise as seen from outside.
    #[error(
        "the vertices run clockwise as seen from outside the sphere (solid angle {0:e}); list them counter-clockwise"
    )]
    Clockwise(f64),
}

/// A convex spherical polygon with unit vertices, CCW-outside.
#[derive(Debug, Clone, PartialEq)]
pub struct SphericalPolygon {
    vertices: Verts,
}

impl SphericalPolygon {
    /// Validates user input strictly: directions are normalised, exact
    /// duplicates merged, and the result must be convex, non-degenerate and
    /// counter-clockwise as seen from outside.
    ///
    /// # Errors
    /// Any [`PolygonError`].
    pub fn new(directions: &[DVec3]) -> Result<Self, PolygonError> {
        if directions.len() > MAX_POLYGON_VERTICES {
            return Err(PolygonError::TooManyVertices(directions.len()));
        }
        let mut v = Verts::new();
        for (index, d) in directions.iter().enumerate() {
            // Scaled by its largest component first: the squared length of a
            // tiny direction underflows into subnormals (a vertex of length
            // 3e-162 normalised to length 1.02), of a huge one overflows.
            let scale = d.abs().max_element();
            if !d.is_finite() || scale == 0.0 {
                return Err(PolygonError::BadVertex { index, vertex: d.to_array() });
            }
            let d = *d / scale;
            v.push(d / d.length());
        }
        merge_near_duplicates(&mut v, None);
        if v.len() < 3 {
            return Err(PolygonError::TooFewVertices(v.len()));
        }
        let m = v.len();
        for e in 0..m {
            let (a, b) = (v[e], v[(e + 1) % m]);
            if a.cross(b).length() < MIN_EDGE_ANGLE && a.dot(b) < 0.0 {
                return Err(PolygonError::AntipodalEdge(e, (e + 1) % m));
            }
        }
        let omega = signed_solid_angle(&v);
        if omega.abs() < MIN_SOLID_ANGLE {
            return Err(PolygonError::Degenerate(omega));
        }
        // Convexity: every vertex on the inner side of every edge plane, for
        // one consistent orientation.
        let sign = omega.signum();
        for e in 0..m {
            let u = v[e].cross(v[(e + 1) % m]).normalize_or_zero() * sign;
            for k in 0..m {
                if k == e || k == (e + 1) % m {
                    continue;
                }
                if u.dot(v[k]) < -CONVEXITY_TOLERANCE {
                    return Err(PolygonError::NotConvex { edge: e, vertex: k });
                }
            }
        }
        // The checks above pass a convex polygon listed twice, and vertices
        // on one great circle; so: the vertex mean is strictly inside every
        // edge, and the vertices go around it exactly once.
        let w = v.iter().copied().sum::<DVec3>().normalize_or_zero();
        let mut turning = 0.0;
        for e in 0..m {
            let (a, b) = (v[e], v[(e + 1) % m]);
            let u = a.cross(b).normalize_or_zero() * sign;
            let margin = u.dot(w);
            if margin.is_nan() || margin <= MIN_INTERIOR_MARGIN {
                return Err(PolygonError::NotInHemisphere);
            }
            // Signed angle from a to b about w, between their projections on
            // the plane normal to w (projected explicitly: `a·b − (a·w)(b·w)`
            // cancels catastrophically for tiny polygons).
            let (pa, pb) = (a - a.dot(w) * w, b - b.dot(w) * w);
            turning += pa.cross(pb).dot(w).atan2(pa.dot(pb));
        }
        // Strictly inside an open hemisphere: the inward edge normals span
        // the dual cone, whose interior holds their sum `h` exactly when the
        // polygon's cone is pointed; then every vertex has `v·h > 0`. A lune
        // (`x, −z, −x, y`: its edge `x → −x` of length π passes every test
        // above) has a vertex with `v·h = 0`; with a margin, so do
        // polygons with nearly antipodal vertices (ill-conditioned).
        let h =
            (0..m).map(|e| v[e].cross(v[(e + 1) % m]).normalize_or_zero() * sign).sum::<DVec3>().normalize_or_zero();
        if v.iter().any(|p| p.dot(h).is_nan() || p.dot(h) <= MIN_HEMISPHERE_MARGIN) {
            return Err(PolygonError::NotInHemisphere);
        }
        let turns = turning / std::f64::consts::TAU * sign;
        if (turns - 1.0).abs() > WINDING_TOLERANCE {
            return Err(PolygonError::Winding(turns));
        }
        if omega < 0.0 {
            return Err(PolygonError::Clockwise(omega));
        }
        Ok(Self { vertices: v })
    }

    /// Builds a polygon from directions produced by clipping (any lengths,
    /// any orientation): normalises, merges near-duplicates, orients
    /// CCW-outside and returns `None` if nothing of measure remains. No
    /// convexity check: clipping a convex polygon by planes keeps it convex.
    #[must_use]
    pub fn from_clipped(directions: &[DVec3]) -> Option<Self> {
        let mut v: Verts = directions.iter().copied().collect();
        let mut labels: Labels = std::iter::repeat_n(NO_LABEL, v.len()).collect();
        let omega = clean_clipped(&mut v, &mut labels)?;
        if omega < 0.0 {
            v.reverse();
        }
        Some(Self { vertices: v })
    }

    /// The unit vertices, CCW-outside.
    #[must_use]
    pub fn vertices(&self) -> &[DVec3] {
        &self.vertices
    }

    /// Solid angle in steradians (positive).
    #[must_use]
    pub fn solid_angle(&self) -> f64 {
        signed_solid_angle(&self.vertices)
    }

    /// The same region with the opposite vertex order (clockwise-outside).
    /// Only for tests of orientation handling.
    #[cfg(test)]
    #[must_use]
    pub(crate) fn reversed_vertices(&self) -> Verts {
        self.vertices.iter().rev().copied().collect()
    }

    /// The part with `normal · d ≥ 0`, or `None` if it has no measure.
    #[must_use]
    pub fn clip(&self, normal: DVec3) -> Option<Self> {
        let (mut out, mut out_labels) = (Verts::new(), Labels::new());
        let labels: Labels = std::iter::repeat_n(NO_LABEL, self.vertices.len()).collect();
        clip_by_plane(&self.vertices, &labels, normal, NO_LABEL, &mut out, &mut out_labels);
        Self::from_clipped(&out)
    }

    /// The parts with `normal · d < 0` and `normal · d ≥ 0`.
    #[must_use]
    pub fn split(&self, normal: DVec3) -> (Option<Self>, Option<Self>) {
        let (mut neg, mut pos) = (Verts::new(), Verts::new());
        split_by_plane(&self.vertices, normal, &mut neg, &mut pos);
        (Self::from_clipped(&neg), Self::from_clipped(&pos))
    }

    /// The part above the horizon `z ≥ 0` of the local frame.
    #[must_use]
    pub fn clip_to_horizon(&self) -> Option<Self> {
        self.clip(DVec3::Z)
    }
}

/// In place: normalises, drops zero vectors, merges consecutive vertices
/// closer than [`MERGE_ANGLE`] (by chord length, `2 sin(θ/2) ≈ θ` there),
/// keeping the edge `labels` parallel (see [`clip_by_plane`]), and returns
/// the **signed** solid angle (negative for a clockwise-outside polygon; the
/// order is not changed) — or `None` when fewer than 3 vertices or less than
/// [`MIN_SOLID_ANGLE`] remain. A merged vertex hands its outgoing label to
/// the vertex before it (the tiny edge between them vanishes; the edge that
/// remains is the next one). The allocation-free core of
/// [`SphericalPolygon::from_clipped`], for hot loops.
pub fn clean_clipped(v: &mut Verts, labels: &mut Labels) -> Option<f64> {
    debug_assert_eq!(v.len(), labels.len());
    for d in v.iter_mut() {
        *d = d.normalize_or_zero();
    }
    if v.contains(&DVec3::ZERO) {
        v.retain(|d| *d != DVec3::ZERO);
        // A vertex at the viewpoint: the edges around it are on no single
        // plane any more, so none of this polygon's edges is merged.
        labels.clear();
        labels.extend(std::iter::repeat_n(NO_LABEL, v.len()));
    }
    merge_near_duplicates(v, Some(labels));
    if v.len() < 3 {
        return None;
    }
    let omega = signed_solid_angle(v);
    if omega.is_nan() || omega.abs() < MIN_SOLID_ANGLE {
        return None;
    }
    Some(omega)
}

/// Removes consecutive (cyclically) unit vertices closer than
/// [`MERGE_ANGLE`], measured by chord length (`2 sin(θ/2) ≈ θ` at that scale).
/// With `labels`, a removed vertex's outgoing label passes to the one before.
fn merge_near_duplicates(v: &mut Verts, mut labels: Option<&mut Labels>) {
    let mut i = 0;
    while v.len() > 1 && i < v.len() {
        let j = (i + 1) % v.len();
        if v[i].distance_squared(v[j]) < MERGE_ANGLE * MERGE_ANGLE {
            if let Some(labels) = labels.as_deref_mut() {
                labels[i] = labels[j];
                labels.remove(j);
            }
            v.remove(j);
            if j < i {
                i -= 1;
            }
        } else {
            i += 1;
        }
    }
}

/// Signed solid angle of a convex spherical polygon with unit vertices by the
/// Van Oosterom–Strackee fan (`docs/method.md` §3.2):
/// `Ω = Σ_k 2 atan2(w_0·(w_k×w_{k+1}), 1 + w_0·w_k + w_k·w_{k+1} + w_{k+1}·w_0)`.
/// Positive for CCW-outside. Accurate for tiny polygons, unlike the
/// interior-angle sum.
///
/// The half-angles are summed as the argument of the product of the complex
/// numbers `den_k + i·num_k`, so a fan costs one `atan2` instead of one per
/// triangle. A factor with `den ≤ 0` (half-angle ≥ π/2) is taken on its own,
/// and the running product is flushed into the sum whenever its argument
/// leaves (−π/2, π/2) or after `VOS_FLUSH` factors (bounding its
/// magnitude), so every `atan2` sees an argument in (−π, π) and the result
/// is the plain sum. For a convex polygon the numerators share one sign, so
/// the product's imaginary part is a sum of same-sign terms and keeps full
/// relative precision for tiny polygons.
#[must_use]
pub fn signed_solid_angle(v: &[DVec3]) -> f64 {
    if v.len() < 3 {
        return 0.0;
    }
    let w0 = v[0];
    let (mut sum, mut re, mut im, mut pending) = (0.0, 1.0, 0.0, 0usize);
    for k in 1..v.len() - 1 {
        let (a, b) = (v[k], v[k + 1]);
        let num = w0.dot(a.cross(b));
        let den = 1.0 + w0.dot(a) + a.dot(b) + b.dot(w0);
        if den <= 0.0 {
            sum += num.atan2(den);
            continue;
        }
        (re, im) = (re * den - im * num, re * num + im * den);
        pending += 1;
        if re <= 0.0 || pending == VOS_FLUSH {
            sum += im.atan2(re);
            (re, im, pending) = (1.0, 0.0, 0);
        }
    }
    if pending > 0 {
        sum += im.atan2(re);
    }
    2.0 * sum
}

/// Factors multiplied into [`signed_solid_angle`]'s running product before it
/// is flushed: each factor has modulus ≤ 4, so the product stays below
/// 4¹⁶ ≈ 4·10⁹ — far from overflow and from any loss of relative precision.
const VOS_FLUSH: usize = 16;

/// The per-triangle form of [`signed_solid_angle`] (one `atan2` per fan
/// triangle): the second computation its tests compare against.
#[cfg(test)]
pub(crate) fn signed_solid_angle_per_triangle(v: &[DVec3]) -> f64 {
    if v.len() < 3 {
        return 0.0;
    }
    let w0 = v[0];
    (1..v.len() - 1)
        .map(|k| {
            let (a, b) = (v[k], v[k + 1]);
            2.0 * w0.dot(a.cross(b)).atan2(1.0 + w0.dot(a) + a.dot(b) + b.dot(w0))
        })
        .sum()
}

/// Sutherland–Hodgman clip of a convex polygon (vertices of any length) by
/// the plane through the origin with normal `n`, keeping `n·d ≥ 0`.
/// Intersections `p0 + t (p1 − p0)`, `t = d0 / (d0 − d1)`, lie on the chord,
/// hence on the great circle through `p0`, `p1`.
///
/// **Edge labels**: `labels[i]` names the plane that carries the edge from
/// `v[i]` to `v[i+1]` (any caller-chosen ids, [`NO_LABEL`] for none), and
/// `out_labels` receives the labels of `out`'s edges — a cut edge keeps its
/// label, the new edge along the clipping plane gets `plane`. Labels let the
/// light step find edges of different pieces that lie on one great circle
/// without comparing rounded normals (`sphere::boundary`).
pub fn clip_by_plane(v: &[DVec3], labels: &[u32], n: DVec3, plane: u32, out: &mut Verts, out_labels: &mut Labels) {
    debug_assert_eq!(v.len(), labels.len());
    out.clear();
    out_labels.clear();
    let m = v.len();
    if m == 0 {
        return;
    }
    let (mut prev, mut lp) = (v[m - 1], labels[m - 1]);
    let mut dp = n.dot(prev);
    for (i, &cur) in v.iter().enumerate() {
        let lc = labels[i];
        let dc = n.dot(cur);
        if (dp >= 0.0) != (dc >= 0.0) {
            let t = dp / (dp - dc);
            out.push(prev + t * (cur - prev));
            // Entering: the rest of the cut edge; leaving: along the plane.
            out_labels.push(if dc >= 0.0 { lp } else { plane });
        }
        if dc >= 0.0 {
            out.push(cur);
            out_labels.push(lc);
        }
        prev = cur;
        lp = lc;
        dp = dc;
    }
}

/// Edge labels of a polygon, parallel to its [`Verts`].
pub type Labels = SmallVec<[u32; 16]>;

/// One-pass two-sided Sutherland–Hodgman split (`docs/method.md` §1.3, §2.3): vertices with
/// `n·d < 0` go to `neg`, `n·d ≥ 0` to `pos`, and each crossing point to both.
pub fn split_by_plane(v: &[DVec3], n: DVec3, neg: &mut Verts, pos: &mut Verts) {
    neg.clear();
    pos.clear();
    let m = v.len();
    if m == 0 {
        return;
    }
    let mut prev = v[m - 1];
    let mut dp = n.dot(prev);
    for &cur in v {
        let dc = n.dot(cur);
        if (dp >= 0.0) != (dc >= 0.0) {
            let t = dp / (dp - dc);
            let x = prev + t * (cur - prev);
            neg.push(x);
            pos.push(x);
        }
        if dc >= 0.0 {
            pos.push(cur);
        } else {
            neg.push(cur);
        }
        prev = cur;
        dp = dc;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Pcg32;
    use std::f64::consts::PI;

    fn octant() -> SphericalPolygon {
        SphericalPolygon::new(&[DVec3::X, DVec3::Y, DVec3::Z]).unwrap()
    }

    #[test]
    fn octant_has_solid_angle_pi_over_two() {
        assert!((octant().solid_angle() - PI / 2.0).abs() < 1e-15);
    }

    #[test]
    fn clockwise_input_is_rejected_with_a_clear_error() {
        let err = SphericalPolygon::new(&[DVec3::X, DVec3::Z, DVec3::Y]).unwrap_err();
        assert!(matches!(err, PolygonError::Clockwise(_)), "{err}");
    }

    /// Fuzz findings (`polygon` target, docs/fuzzing.md): a triangle listed
    /// twice, and four directions on one great circle (a hemisphere's
    /// boundary, whose fan "solid angle" came out as 2π), passed every check,
    /// and their SH integrals broke Bessel's inequality. Both are refused now.
    #[test]
    fn twice_wound_and_great_circle_polygons_are_rejected() {
        let tri = [DVec3::X, DVec3::Y, DVec3::Z];
        assert!(SphericalPolygon::new(&tri).is_ok());
        let twice = [tri, tri].concat();
        match SphericalPolygon::new(&twice) {
            Err(PolygonError::Winding(t)) => assert!((t - 2.0).abs() < 1e-9, "{t}"),
            other => panic!("{other:?}"),
        }
        let a = DVec3::new(0.985, 0.0, -0.17);
        let circle = [a, DVec3::Z, -DVec3::X, DVec3::Z];
        assert_eq!(SphericalPolygon::new(&circle), Err(PolygonError::NotInHemisphere));
        // A lune with a vertex in the middle of its edge `x → −x` (fuzz
        // finding: its fan solid angle was π/2 instead of π).
        let lune = [DVec3::X, -DVec3::Z, -DVec3::X, DVec3::Y];
        // (Exactly, its fan is zero: Degenerate; the fuzzer's input, off by
        // rounding, is `NotInHemisphere`: `tests/fuzz_inputs.rs`.)
        assert!(SphericalPolygon::new(&lune).is_err());
        // Fuzz finding: a triangle with two vertices 1e-10 from antipodal to
        // the third (the fan gave Ω = 0.36, its SH integral Σf² = 1.6).
        let a = DVec3::ONE.normalize();
        let near = [a, -a + DVec3::new(1e-5, -1e-5, 0.0), -a + DVec3::new(0.0, 1e-10, -1e-10)];
        let both = [SphericalPolygon::new(&near), SphericalPolygon::new(&[near[0], near[2], near[1]])];
        assert!(both.iter().all(Result::is_err) && both.contains(&Err(PolygonError::NotInHemisphere)), "{both:?}");
        // A thin sliver almost 180° long is fine (the vertex mean is far
        // from the middle of its long edge, but inside).
        let sliver = [DVec3::new(1.0, 0.0, 0.05), DVec3::new(-1.0, 0.01, 0.05), DVec3::new(-1.0, -0.01, 0.05)];
        assert!(SphericalPolygon::new(&sliver).is_ok(), "{:?}", SphericalPolygon::new(&sliver));
        // Fuzz finding: directions of length ~1e-162 (their squared length
        // subnormal) were normalised to length ≠ 1; huge ones were refused.
        let scaled = [DVec3::X * 1.1e74, DVec3::new(-2.6e-254, 2.9e-319, -3.2e-162), DVec3::new(3e-81, 1.1e74, 2e-136)];
        let p = SphericalPolygon::new(&scaled).unwrap();
        assert!(p.vertices().iter().all(|v| (v.length() - 1.0).abs() < 1e-15), "{:?}", p.vertices());
        assert!((p.solid_angle() - PI / 2.0).abs() < 1e-12, "{}", p.solid_angle());
        assert!(SphericalPolygon::new(&[DVec3::X * 1e300, DVec3::Y * 1e300, DVec3::Z * 1e300]).is_ok());
        // Near-hemisphere polygons and tiny ones stay valid.
        let big = [DVec3::new(1.0, 0.0, 1e-3), DVec3::new(-0.5, 0.866, 1e-3), DVec3::new(-0.5, -0.866, 1e-3)];
        assert!(SphericalPolygon::new(&big).is_ok());
        let tiny = [DVec3::new(1e-6, 0.0, 1.0), DVec3::new(0.0, 1e-6, 1.0), DVec3::new(-1e-6, -1e-6, 1.0)];
        assert!(SphericalPolygon::new(&tiny).is_ok());
    }

    #[test]
    fn the_vertex_count_is_bounded() {
        // A regular cap polygon (CCW seen from outside, around +z).
        let cap = |m: usize| -> Vec<DVec3> {
            (0..m)
                .map(|k| {
                    let a = k as f64 / m as f64 * 2.0 * PI;
                    DVec3::new(0.5 * a.cos(), 0.5 * a.sin(), 1.0)
                })
                .collect()
        };
        assert!(SphericalPolygon::new(&cap(MAX_POLYGON_VERTICES)).is_ok());
        let e = SphericalPolygon::new(&cap(MAX_POLYGON_VERTICES + 1)).unwrap_err();
        assert_eq!(e, PolygonError::TooManyVertices(MAX_POLYGON_VERTICES + 1));
        assert!(e.to_string().contains("MAX_POLYGON_VERTICES"), "{e}");
    }

    #[test]
    fn non_convex_and_degenerate_inputs_are_rejected() {
        let c = |x: f64, y: f64| DVec3::new(x, y, 1.0);
        let dart = [c(-1.0, -1.0), c(1.0, -1.0), c(0.0, -0.5), c(0.0, 1.0)];
        assert!(matches!(SphericalPolygon::new(&dart), Err(PolygonError::NotConvex { .. })));
        let line = [c(0.0, 0.0), c(0.5, 0.0), c(1.0, 0.0)];
        assert!(matches!(SphericalPolygon::new(&line), Err(PolygonError::Degenerate(_))));
        assert!(matches!(SphericalPolygon::new(&[DVec3::X, DVec3::X, DVec3::Y]), Err(PolygonError::TooFewVertices(2))));
        assert!(matches!(
            SphericalPolygon::new(&[DVec3::X, DVec3::new(f64::NAN, 0.0, 1.0), DVec3::Y]),
            Err(PolygonError::BadVertex { index: 1, .. })
        ));
    }

    /// The six cube faces tile the sphere: 4π in total.
    #[test]
    fn cube_faces_sum_to_four_pi() {
        let mut total = 0.0;
        for f in 0..6 {
            total += crate::cubemap::face_polygon(f).solid_angle();
        }
        assert!((total - 4.0 * PI).abs() < 1e-13);
    }

    /// Splitting preserves area: Ω(neg) + Ω(pos) = Ω for random cuts,
    /// including cuts through vertices.
    #[test]
    fn split_preserves_solid_angle() {
        let mut rng = Pcg32::new(11, 0);
        let p = SphericalPolygon::new(&[
            DVec3::new(-0.4, -0.3, 1.0),
            DVec3::new(0.5, -0.4, 1.0),
            DVec3::new(0.6, 0.5, 1.0),
            DVec3::new(-0.3, 0.4, 1.0),
        ])
        .unwrap();
        let omega = p.solid_angle();
        for i in 0..200 {
            let n = if i < 4 {
                // Through a vertex.
                p.vertices()[i].cross(DVec3::new(0.1, 0.9, 0.2)).normalize()
            } else {
                DVec3::new(rng.next_f64() - 0.5, rng.next_f64() - 0.5, 0.2 * (rng.next_f64() - 0.5)).normalize()
            };
            let (a, b) = p.split(n);
            let sum = a.map_or(0.0, |q| q.solid_angle()) + b.map_or(0.0, |q| q.solid_angle());
            assert!((sum - omega).abs() < 1e-13, "cut {i}: {sum} vs {omega}");
        }
    }

    /// All 2⁴ sign patterns of a quad against a plane (the general clip,
    /// tested exhaustively): the clipped area equals the area of
    /// the polygon intersected with the half-space, computed independently as
    /// Ω(P) − Ω(P ∩ other side).
    #[test]
    fn clip_all_sign_patterns() {
        let quad: Vec<DVec3> = (0..4)
            .map(|k| {
                let a = PI / 2.0 * k as f64 + 0.3;
                DVec3::new(0.6 * a.cos(), 0.6 * a.sin(), 1.0).normalize()
            })
            .collect();
        let p = SphericalPolygon::new(&quad).unwrap();
        for pattern in 0..16u32 {
            // A plane normal n with sign(n·v_k) = bit k where realisable.
            let target: Vec<f64> = (0..4).map(|k| if pattern >> k & 1 == 1 { 1.0 } else { -1.0 }).collect();
            // Least-squares-ish: n = Σ target_k v_k, then test the realised pattern.
            let n: DVec3 = quad.iter().zip(&target).map(|(v, t)| *v * *t).sum();
            let n = if n.length() < 1e-12 { DVec3::Z } else { n.normalize() };
            let pos = p.clip(n).map_or(0.0, |q| q.solid_angle());
            let neg = p.clip(-n).map_or(0.0, |q| q.solid_angle());
            assert!((pos + neg - p.solid_angle()).abs() < 1e-13, "pattern {pattern:04b}");
            for q in p.clip(n).iter() {
                for v in q.vertices() {
                    assert!(n.dot(*v) > -1e-15, "pattern {pattern:04b}: vertex on the wrong side");
                }
            }
        }
    }

    #[test]
    fn from_clipped_orients_and_drops_vanishing_pieces() {
        let v = [DVec3::X, DVec3::Z, DVec3::Y];
        let p = SphericalPolygon::from_clipped(&v).unwrap();
        assert!(p.solid_angle() > 0.0);
        let tiny = [DVec3::Z, DVec3::new(1e-9, 0.0, 1.0), DVec3::new(0.0, 1e-9, 1.0)];
        assert!(SphericalPolygon::from_clipped(&tiny).is_none());
        let dup = [DVec3::X, DVec3::X * 2.0, DVec3::Y, DVec3::Z];
        assert_eq!(SphericalPolygon::from_clipped(&dup).unwrap().vertices().len(), 3);
    }

    #[test]
    fn solid_angle_is_accurate_for_tiny_polygons() {
        // A spherical square of side s near the pole: Ω ≈ s² (1 − s²/6 …).
        let s = 1e-6;
        let v = [DVec3::new(0.0, 0.0, 1.0), DVec3::new(s, 0.0, 1.0), DVec3::new(s, s, 1.0), DVec3::new(0.0, s, 1.0)];
        let p = SphericalPolygon::from_clipped(&v).unwrap();
        assert!((p.solid_angle() / (s * s) - 1.0).abs() < 1e-8);
    }

    /// The one-`atan2` product form equals the per-triangle sum for random
    /// convex polygons of 3 … 60 vertices (flushes included), from tiny to
    /// nearly a hemisphere, in both orientations.
    #[test]
    fn product_form_solid_angle_equals_per_triangle_sum() {
        let mut rng = Pcg32::new(4, 4);
        for case in 0..400 {
            let m = 3 + (case % 58);
            let radius: f64 = [1e-7, 1e-3, 0.3, 1.2, 1.55][case % 5];
            let centre = DVec3::new(rng.next_f64() - 0.5, rng.next_f64() - 0.5, rng.next_f64() - 0.5).normalize();
            let frame = crate::frame::Frame::from_normal(centre);
            // Sorted random angles on a circle of angular radius `radius`: convex, CCW.
            let mut angles: Vec<f64> = (0..m).map(|_| 2.0 * std::f64::consts::PI * rng.next_f64()).collect();
            angles.sort_by(f64::total_cmp);
            let mut v: Vec<DVec3> = angles
                .iter()
                .map(|a| frame.to_world(DVec3::new(radius.sin() * a.cos(), radius.sin() * a.sin(), radius.cos())))
                .collect();
            for _ in 0..2 {
                let (got, want) = (signed_solid_angle(&v), signed_solid_angle_per_triangle(&v));
                assert!(
                    (got - want).abs() <= 1e-14 * want.abs().max(1e-300) + 1e-15,
                    "case {case}: {got:e} vs {want:e}"
                );
                v.reverse();
            }
        }
    }
}
