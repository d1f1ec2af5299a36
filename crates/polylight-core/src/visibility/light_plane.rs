//! Visibility that stops at the light (ours; `docs/method.md` §2.6).
//!
//! The paper's visibility is "rays to infinity": a direction is blocked if
//! anything lies along it, in front of the light or behind it. That is the
//! physical visibility only while nothing lies behind the light; a light
//! panel under a ceiling, a lamp in its fixture or the Cornell box's light
//! sees the ceiling block every direction towards it.
//!
//! The physical definition is: the direction `d` from `x` towards a point of
//! the light is blocked only by geometry between `x` and the light. A light
//! is planar, so the geometry that counts along `d` is what lies before the
//! ray meets the light's **plane**. Trees (and SH visibility) built from
//! rays that stop at the plane ([`PlaneLimited`]) are therefore exact for
//! every light in that plane — wherever it is moved within it — and the
//! precomputation of the paper is unchanged otherwise:
//!
//! * a light with nothing behind its plane ([`needs_plane_visibility`] is
//!   `false`; the paper's scene) uses the trees to infinity: they are its
//!   physical visibility, and images stay bit-identical;
//! * a light with geometry behind its plane (or in it) uses the trees of its
//!   plane, a **plane layer** ([`precompute_plane_layer`]): computed for the
//!   points it can light, kept per plane ([`LightPlane::same_as`]). Its rays
//!   start at the offset's error bound ([`vertex_ray_start`]), so that a
//!   point where two separate faces meet is not blocked by the face whose
//!   plane it lies in.

use super::Occluder;
use super::bspvt::Bspvt;
use super::precompute::VertexTrees;
use super::precompute::{PrecomputeError, PrecomputeSettings, Precomputed, VertexInput, precompute};
use super::sh_visibility::ShVisibility;
use crate::progress::Progress;
use crate::scene::Geometry;
use crate::scene::geometry::vertex_ray_start;
use crate::scene::light::PolygonLight;
use glam::DVec3;
use polylight_math::sphere::PlaneNode;

/// Version of the plane layers' results: bump whenever a change makes the
/// same settings give other layers (caches store it with each layer and
/// drop layers of another version).
pub const LIGHT_PLANE_VERSION: u32 = 1;

/// Rays stop this fraction of their distance before the light's plane, so
/// that geometry lying in the plane (the light's own quad left in a mesh, a
/// panel flush with its ceiling) does not block it despite the BVH's `f32`
/// hit distances (relative error ≈ 1e-7 of the scene's size).
pub const LIGHT_PLANE_MARGIN: f64 = 1e-5;

/// Geometry closer to a light's plane than this fraction of the light's size
/// (the square root of its area) counts as lying in the plane.
pub const PLANE_FRACTION: f64 = 1e-6;

/// Two light planes whose unit normals differ by less than this (in any
/// component) and whose offsets differ by less than this fraction of the
/// lights' size are the same plane: a light moved within its plane (the
/// viewer's in-plane drag) keeps its layer despite rounding in its vertices.
pub const SAME_PLANE_TOLERANCE: f64 = 1e-9;

/// The plane `normal · p = offset` of a polygon light (`normal` the light's
/// unit normal, towards its emitting side), with the light's size for the
/// tolerances.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LightPlane {
    /// Unit normal.
    pub normal: DVec3,
    /// `normal · p` of the plane's points.
    pub offset: f64,
    /// The light's size, `√area`.
    pub size: f64,
    /// Whether the light emits to both sides.
    pub two_sided: bool,
}

impl LightPlane {
    /// The plane of `light`.
    #[must_use]
    pub fn of(light: &PolygonLight) -> Self {
        let normal = light.normal();
        Self {
            normal,
            offset: normal.dot(light.vertices()[0]),
            size: light.area().sqrt(),
            two_sided: light.two_sided(),
        }
    }

    /// Signed distance of `p` from the plane, positive on the emitting side.
    #[must_use]
    pub fn distance(&self, p: DVec3) -> f64 {
        self.normal.dot(p) - self.offset
    }

    /// Whether `other` is this plane within [`SAME_PLANE_TOLERANCE`] (and the
    /// same sidedness; a two-sided light's plane is the same whichever way
    /// its polygon is wound).
    #[must_use]
    pub fn same_as(&self, other: &Self) -> bool {
        let tol = SAME_PLANE_TOLERANCE;
        let close = |sign: f64| {
            (self.normal - sign * other.normal).abs().max_element() < tol
                && (self.offset - sign * other.offset).abs() < tol * self.size.max(other.size)
        };
        self.two_sided == other.two_sided && (close(1.0) || (self.two_sided && close(-1.0)))
    }

    /// Where the ray `origin + t·dir` (unit `dir`) stops: [`LIGHT_PLANE_MARGIN`]
    /// before it meets the plane, or `∞` when it never does.
    #[must_use]
    pub fn ray_limit(&self, origin: DVec3, dir: DVec3) -> f64 {
        let t = -self.distance(origin) / self.normal.dot(dir);
        if t > 0.0 { t * (1.0 - LIGHT_PLANE_MARGIN) } else { f64::INFINITY }
    }

    /// Whether a shading point whose ray origin is `origin` may be read by
    /// the light step of a light in this plane, which lights points strictly
    /// in front of it (one-sided) or off it (two-sided): every point but
    /// those clearly behind a one-sided light, with a margin of the origin's
    /// offset and [`PLANE_FRACTION`] of the light's size.
    fn may_light(&self, origin: DVec3) -> bool {
        self.two_sided || self.distance(origin) > -(PLANE_FRACTION * self.size + 2.0 * vertex_ray_start(origin))
    }
}

/// Whether `light` needs the visibility of its plane: some of `geometry`
/// lies behind the plane (seen from points it lights) or in it. One-sided
/// lights: any vertex on the back side or in the plane. Two-sided lights:
/// vertices on both sides, or in the plane. A triangle that reaches behind
/// the plane has a vertex there, so this is exact and conservative: when
/// it is `false`, rays to infinity are the physical visibility.
#[must_use]
pub fn needs_plane_visibility(light: &PolygonLight, geometry: &Geometry) -> bool {
    let plane = LightPlane::of(light);
    let band = PLANE_FRACTION * plane.size;
    let (mut front, mut back) = (false, false);
    for &p in geometry.positions() {
        let s = plane.distance(p);
        if s.abs() <= band {
            return true;
        }
        if s > 0.0 {
            front = true;
        } else {
            back = true;
        }
        if back && (!plane.two_sided || front) {
            return true;
        }
    }
    false
}

/// [`Geometry`] as an occluder whose rays stop at a light's plane (module
/// docs): the physical visibility of every light in that plane.
#[derive(Debug, Clone, Copy)]
pub struct PlaneLimited<'g> {
    /// The scene's geometry.
    pub geometry: &'g Geometry,
    /// Where rays stop.
    pub plane: LightPlane,
}

impl Occluder for PlaneLimited<'_> {
    fn occluded(&self, origin: DVec3, dir: DVec3) -> bool {
        let d = dir.normalize();
        self.geometry.accel().occluded_between(origin, d, vertex_ray_start(origin), self.plane.ray_limit(origin, d))
    }

    fn first_hit_triangle(&self, origin: DVec3, dir: DVec3) -> Option<[DVec3; 3]> {
        let d = dir.normalize();
        let (start, limit) = (vertex_ray_start(origin), self.plane.ray_limit(origin, d));
        let hit = self.geometry.accel().closest_hit_between(origin, d, start, limit)?;
        let t = self.geometry.triangles()[hit.triangle as usize];
        Some(t.map(|i| self.geometry.positions()[i as usize]))
    }
}

/// The plane layer of `plane` for the shading points `vertices`: the
/// precomputation of the points a light in the plane can reach with rays
/// that stop at it; the points behind a one-sided light get `V ≡ 0` trees
/// and zero SH visibility, which no light step reads. The same settings as
/// the trees to infinity; reports one progress stage of the computed points.
///
/// # Errors
/// As [`precompute`].
pub fn precompute_plane_layer(
    geometry: &Geometry,
    vertices: VertexInput<'_>,
    plane: LightPlane,
    settings: &PrecomputeSettings,
    progress: &dyn Progress,
) -> Result<Precomputed, PrecomputeError> {
    let lit: Vec<usize> = (0..vertices.origins.len()).filter(|&v| plane.may_light(vertices.origins[v])).collect();
    progress.stage("points in front of the light's plane", lit.len() as u64);
    let origins: Vec<DVec3> = lit.iter().map(|&v| vertices.origins[v]).collect();
    let normals: Vec<DVec3> = lit.iter().map(|&v| vertices.normals[v]).collect();
    let occluder = PlaneLimited { geometry, plane };
    let part = precompute(&occluder, VertexInput { origins: &origins, normals: &normals }, settings, progress)?;
    Ok(scatter(&part, &lit, vertices.origins.len()))
}

/// The precomputation of `n` points from `part`, the one of points `lit`
/// (increasing), with `V ≡ 0` for the others.
fn scatter(part: &Precomputed, lit: &[usize], n: usize) -> Precomputed {
    let dark = VertexTrees { nodes: vec![PlaneNode::leaf(0.0)], roots: [0; 6], extra_rays: 0, split_faces: 0 };
    let mut trees = Bspvt::default();
    let n2 = part.sh.as_ref().map_or(0, |s| s.order() * s.order());
    let mut sh = Vec::with_capacity(n * n2);
    let mut next = lit.iter().enumerate().peekable();
    for v in 0..n {
        match next.next_if(|&(_, &p)| p == v) {
            Some((k, _)) => {
                let (nodes, roots) = part.trees.vertex_trees(k);
                trees.push_vertex(&nodes, roots);
                if let Some(s) = &part.sh {
                    sh.extend_from_slice(s.coefficients(k, s.order()));
                }
            }
            None => {
                trees.push_vertex(&dark.nodes, dark.roots);
                sh.resize(sh.len() + n2, 0.0);
            }
        }
    }
    let sh = part.sh.as_ref().map(|s| ShVisibility::new(s.order(), sh));
    Precomputed { settings: part.settings, trees, sh, stats: part.stats }
}

/// A plane layer: the precomputation of a plane's lights
/// ([`precompute_plane_layer`]) with the plane it is for.
#[derive(Debug, Clone, PartialEq)]
pub struct PlaneLayer {
    /// The plane.
    pub plane: LightPlane,
    /// Its trees (and SH visibility), for every shading point.
    pub visibility: Precomputed,
}

/// The precomputation a light reads: the layer of its plane when it has
/// one, else the trees to infinity.
#[derive(Debug, Clone, Copy)]
pub struct LightVisibility<'a> {
    /// Trees to infinity (the paper's; every light without a layer).
    pub base: &'a Precomputed,
    /// Per light of the frame, its plane layer if it needs one.
    pub layers: &'a [Option<&'a Precomputed>],
}

impl<'a> LightVisibility<'a> {
    /// The precomputation of light `j`.
    #[must_use]
    pub fn of(&self, j: usize) -> &'a Precomputed {
        self.layers.get(j).copied().flatten().unwrap_or(self.base)
    }

    /// Every precomputation the lights read (the base first).
    pub fn all(&self) -> impl Iterator<Item = &'a Precomputed> + '_ {
        std::iter::once(self.base).chain(self.layers.iter().copied().flatten())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::methods::sh::{LightStepScratch, light_zonal_bspvt, light_zonal_unshadowed};
    use crate::progress::NoProgress;
    use crate::scene::geometry::TriangleMesh;
    use crate::visibility::scene_ray_origins;
    use polylight_math::frame::Frame;

    /// A `k × k`-cell square `[lo, hi]²` at height `y`, normal `+y`.
    fn grid(k: usize, lo: f64, hi: f64, y: f64) -> TriangleMesh {
        let at = |i: usize| lo + (hi - lo) * i as f64 / k as f64;
        let mut p = Vec::new();
        for j in 0..=k {
            for i in 0..=k {
                p.push(DVec3::new(at(i), y, at(j)));
            }
        }
        let id = |i: usize, j: usize| (j * (k + 1) + i) as u64;
        let mut t = Vec::new();
        for j in 0..k {
            for i in 0..k {
                t.push([id(i, j), id(i + 1, j + 1), id(i + 1, j)]);
                t.push([id(i, j), id(i, j + 1), id(i + 1, j + 1)]);
            }
        }
        TriangleMesh::new(p, None, t).unwrap()
    }

    fn geometry(meshes: Vec<TriangleMesh>) -> Geometry {
        let meshes: Vec<(TriangleMesh, usize)> = meshes.into_iter().map(|m| (m, 0)).collect();
        Geometry::new(&meshes, 1).unwrap()
    }

    /// The square `[0.3, 0.7]²` at height `y`, emitting downwards (or both ways).
    fn light(y: f64, two_sided: bool) -> PolygonLight {
        let v = [[0.3, y, 0.3], [0.7, y, 0.3], [0.7, y, 0.7], [0.3, y, 0.7]].map(DVec3::from_array).to_vec();
        let l = PolygonLight::new(v, [1.0; 3], two_sided).unwrap();
        assert!(l.normal().y < 0.0);
        l
    }

    #[test]
    fn rays_stop_just_before_the_plane_and_never_end_behind_it() {
        let plane = LightPlane::of(&light(1.0, false));
        let up = DVec3::new(0.0, 1.0, 0.0);
        let t = plane.ray_limit(DVec3::ZERO, up);
        assert!(t < 1.0 && t > 1.0 - 2.0 * LIGHT_PLANE_MARGIN, "{t}");
        let slanted = DVec3::new(0.6, 0.8, 0.0);
        let t = plane.ray_limit(DVec3::ZERO, slanted);
        assert!((t - 1.25 * (1.0 - LIGHT_PLANE_MARGIN)).abs() < 1e-12, "{t}");
        assert_eq!(plane.ray_limit(DVec3::ZERO, -up), f64::INFINITY, "away from the plane");
        assert_eq!(plane.ray_limit(DVec3::ZERO, DVec3::X), f64::INFINITY, "parallel to it");
    }

    #[test]
    fn plane_visibility_is_needed_exactly_when_geometry_lies_behind_the_light_or_in_its_plane() {
        let floor = || grid(2, 0.0, 1.0, 0.0);
        let open = geometry(vec![floor()]);
        assert!(!needs_plane_visibility(&light(1.0, false), &open), "nothing above a downward light");
        assert!(!needs_plane_visibility(&light(1.0, true), &open), "a two-sided light with all below it");
        let room = geometry(vec![floor(), grid(1, -1.0, 2.0, 1.5)]);
        assert!(needs_plane_visibility(&light(1.0, false), &room), "a ceiling behind");
        assert!(needs_plane_visibility(&light(1.0, true), &room), "geometry on both sides of a two-sided light");
        assert!(!needs_plane_visibility(&light(1.6, false), &room), "a light above the ceiling sees only its front");
        let flush = geometry(vec![floor(), grid(1, -1.0, 2.0, 1.0)]);
        assert!(needs_plane_visibility(&light(1.0, false), &flush), "a panel in its ceiling's plane");
    }

    #[test]
    fn a_light_moved_within_its_plane_keeps_it_and_one_moved_off_it_does_not() {
        let l = light(1.0, false);
        let plane = LightPlane::of(&l);
        let slide = |d: DVec3| {
            let v = l.vertices().iter().map(|p| *p + d).collect();
            LightPlane::of(&PolygonLight::new(v, [1.0; 3], false).unwrap())
        };
        assert!(plane.same_as(&slide(DVec3::new(0.123_456_789, 0.0, -0.3))));
        assert!(!plane.same_as(&slide(DVec3::new(0.0, 1e-3, 0.0))));
        assert!(!plane.same_as(&LightPlane::of(&light(1.0, true))), "sidedness is part of the plane");
        let two = light(1.0, true);
        let reversed: Vec<DVec3> = two.vertices().iter().rev().copied().collect();
        let back = LightPlane::of(&PolygonLight::new(reversed, [1.0; 3], true).unwrap());
        assert!(LightPlane::of(&two).same_as(&back), "a two-sided light wound the other way");
        assert!(!plane.same_as(&LightPlane { normal: -plane.normal, offset: -plane.offset, ..plane }));
    }

    /// The trees of points `0..n` of `a` and `b` are the same trees.
    fn same_trees(a: &Precomputed, b: &Precomputed, points: impl Iterator<Item = usize>) {
        for v in points {
            assert_eq!(a.trees.vertex_trees(v), b.trees.vertex_trees(v), "point {v}");
        }
    }

    /// Under a ceiling behind the light, the layer of the light's plane
    /// equals the trees to infinity of the same scene without the ceiling —
    /// with a blocker in front of the light, whose shadow stays — while the
    /// trees to infinity with the ceiling see nothing of the light.
    #[test]
    fn the_plane_layer_ignores_what_lies_behind_the_light_and_keeps_what_lies_in_front() {
        let floor = grid(6, 0.0, 1.0, 0.0);
        let blocker = grid(1, 0.45, 0.65, 0.5);
        let ceiling = grid(1, -3.0, 4.0, 1.3);
        let with = geometry(vec![floor.clone(), blocker.clone(), ceiling]);
        let without = geometry(vec![floor, blocker]);
        let settings = PrecomputeSettings { resolution: 12, sh_order: 4, ..PrecomputeSettings::default() };
        // The floor's points come first; the same points in both scenes.
        let n = 49;
        let origins = scene_ray_origins(&with)[..n].to_vec();
        let normals = with.normals()[..n].to_vec();
        let input = VertexInput { origins: &origins, normals: &normals };
        let l = light(1.0, false);
        let layer = precompute_plane_layer(&with, input, LightPlane::of(&l), &settings, &NoProgress).unwrap();
        let open = precompute(&without, input, &settings, &NoProgress).unwrap();
        let closed = precompute(&with, input, &settings, &NoProgress).unwrap();
        same_trees(&layer, &open, 0..n);
        assert_eq!(layer.sh, open.sh, "the SH visibility too");
        let mut step = LightStepScratch::new(4);
        let mut shadowed = 0;
        for v in 0..n {
            let (x, frame) = (with.positions()[v], Frame::from_normal(normals[v]));
            let zonal = |pre: &Precomputed, step: &mut LightStepScratch| {
                let roots = std::array::from_fn(|f| pre.trees.root(v, f));
                light_zonal_bspvt(x, &frame, l.vertices(), pre.trees.nodes(), &roots, step);
                step.zonal()[0]
            };
            assert_eq!(zonal(&closed, &mut step), 0.0, "point {v}: the ceiling blocks every ray to infinity");
            let lit = zonal(&layer, &mut step);
            light_zonal_unshadowed(x, &frame, l.vertices(), &mut step);
            let full = step.zonal()[0];
            assert!(full > 0.0 && lit <= full * (1.0 + 1e-12), "point {v}: {lit} of {full}");
            shadowed += usize::from(lit < 0.9 * full);
        }
        assert!((1..n / 2).contains(&shadowed), "the blocker shadows some points: {shadowed}");
    }

    /// Points behind a one-sided light get dark trees and zero SH
    /// visibility; the others are computed.
    #[test]
    fn points_a_light_cannot_reach_are_left_dark() {
        let g = geometry(vec![grid(2, 0.0, 1.0, 0.0), grid(1, -3.0, 4.0, 1.3)]);
        let origins = scene_ray_origins(&g);
        let input = VertexInput { origins: &origins, normals: g.normals() };
        let settings = PrecomputeSettings { resolution: 8, sh_order: 2, ..PrecomputeSettings::default() };
        let layer =
            precompute_plane_layer(&g, input, LightPlane::of(&light(1.0, false)), &settings, &NoProgress).unwrap();
        assert_eq!(layer.trees.num_vertices(), origins.len());
        let sh = layer.sh.as_ref().unwrap();
        for v in 0..origins.len() {
            let behind = origins[v].y > 1.0;
            let (nodes, _) = layer.trees.vertex_trees(v);
            if behind {
                assert!(nodes.iter().all(|n| n.is_leaf() && n.value() == 0.0), "ceiling point {v}");
                assert!(sh.coefficients(v, 2).iter().all(|&c| c == 0.0));
            } else {
                assert!(nodes.iter().any(|n| n.value() > 0.0), "floor point {v} sees the light's side");
            }
        }
    }
}
