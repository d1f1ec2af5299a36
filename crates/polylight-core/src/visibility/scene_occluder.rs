//! [`Occluder`] for the ray-traced scene [`Geometry`] (BVH of
//! `crate::scene::geometry`), and the per-vertex ray origins the stage needs.

use super::Occluder;
use super::precompute::VertexInput;
use crate::scene::Geometry;
use glam::DVec3;

impl Occluder for Geometry {
    fn occluded(&self, origin: DVec3, dir: DVec3) -> bool {
        Geometry::occluded(self, origin, dir.normalize(), f64::INFINITY)
    }

    fn first_hit_triangle(&self, origin: DVec3, dir: DVec3) -> Option<[DVec3; 3]> {
        let hit = self.closest_hit(origin, dir.normalize())?;
        let t = self.triangles()[hit.triangle as usize];
        Some(t.map(|i| self.positions()[i as usize]))
    }
}

/// Ray origins of all vertices: each vertex moved off the surface along its
/// normal by the error-bounded offset ([`Geometry::vertex_ray_origin`]
/// towards `+n`; only directions with `d·n > 0` are traced, so the offset
/// side is the same for all of them).
#[must_use]
pub fn scene_ray_origins(geometry: &Geometry) -> Vec<DVec3> {
    (0..geometry.positions().len()).map(|v| geometry.vertex_ray_origin(v, geometry.normals()[v])).collect()
}

/// The stage's input for `geometry`, with `origins` from [`scene_ray_origins`].
#[must_use]
pub fn scene_vertex_input<'a>(geometry: &'a Geometry, origins: &'a [DVec3]) -> VertexInput<'a> {
    VertexInput { origins, normals: geometry.normals() }
}
