//! [`Occluder`] for the ray-traced [`Scene`] (BVH of `crate::geometry`), and
//! the per-vertex ray origins the stage needs.

use super::Occluder;
use super::precompute::VertexInput;
use crate::scene::Scene;
use glam::DVec3;

impl Occluder for Scene {
    fn occluded(&self, origin: DVec3, dir: DVec3) -> bool {
        Scene::occluded(self, origin, dir.normalize())
    }

    fn first_hit_triangle(&self, origin: DVec3, dir: DVec3) -> Option<[DVec3; 3]> {
        let hit = self.accel().closest_hit(origin, dir.normalize(), f64::INFINITY)?;
        let t = self.triangles()[hit.triangle as usize];
        Some(t.map(|i| self.positions()[i as usize]))
    }
}

/// Ray origins of all scene vertices: each vertex moved off the surface along
/// its normal by the scene's error-bounded offset
/// ([`Scene::vertex_ray_origin`] towards `+n`; only directions with `d·n > 0`
/// are traced, so the offset side is the same for all of them).
#[must_use]
pub fn scene_ray_origins(scene: &Scene) -> Vec<DVec3> {
    (0..scene.positions().len()).map(|v| scene.vertex_ray_origin(v, scene.normals()[v])).collect()
}

/// The stage's input for `scene`, with `origins` from [`scene_ray_origins`].
#[must_use]
pub fn scene_vertex_input<'a>(scene: &'a Scene, origins: &'a [DVec3]) -> VertexInput<'a> {
    VertexInput { origins, normals: scene.normals() }
}
