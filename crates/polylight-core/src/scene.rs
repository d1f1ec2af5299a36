//! The scene, split by how often its parts change (`ARCHITECTURE.md`
//! § Live scenes):
//!
//! * [`Geometry`] — the static part: meshes in one global vertex and
//!   triangle index space, each vertex's and triangle's material index, and
//!   the BVH. Built once, shared (`Arc`) by everything that renders it; a
//!   light or camera move never rebuilds it.
//! * [`Scene`] — a geometry plus what changes between frames: the materials
//!   (BRDFs), the polygon lights and the camera, each replaceable on its own.
//!
//! Mesh `k` owns vertices `vertex_range(k)` and triangles
//! `triangle_range(k)`; the global triangle list refers to global vertex
//! indices. Per-vertex methods (BSPVT, SH shading, the per-vertex reference)
//! compute one value per global vertex and hand the array to
//! [`crate::render::film::PrimaryHits::gather`].
//!
//! Lights are not in the BVH, so a ray "to infinity" is blocked only by
//! scene geometry (`docs/method.md` §7).

pub mod camera;
pub mod geometry;
pub mod light;

use std::ops::Range;
use std::sync::Arc;

use glam::DVec3;

use crate::brdf::Brdf;
use crate::mesh::ShadingMesh;
use crate::scene::camera::Camera;
use crate::scene::geometry::{Accel, Hit, TriangleMesh, offset_ray_origin};
use crate::scene::light::PolygonLight;

/// A named material.
#[derive(Debug, Clone)]
pub struct Material {
    /// Name from the scene file.
    pub name: String,
    /// The BRDF, evaluated in the local shading frame.
    pub brdf: Arc<dyn Brdf>,
}

/// Why a scene cannot be built or changed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SceneError {
    /// A mesh names a material index that does not exist.
    #[error("mesh {mesh} uses material {material}, but there are only {count} materials")]
    UnknownMaterial {
        /// Mesh index.
        mesh: usize,
        /// Material index.
        material: usize,
        /// Number of materials.
        count: usize,
    },
    /// No meshes.
    #[error("the scene has no meshes")]
    NoMeshes,
    /// No lights.
    #[error("the scene has no lights")]
    NoLights,
    /// More than `u32::MAX` vertices or triangles in total.
    #[error("the scene is too large for 32-bit indices ({0} elements)")]
    TooLarge(usize),
    /// Replacement materials of another count than the geometry refers to.
    #[error("the geometry uses {expected} materials, {found} were given")]
    MaterialCount {
        /// Materials the geometry indexes.
        expected: usize,
        /// Materials given.
        found: usize,
    },
    /// A shading mesh made for other geometry.
    #[error("the shading mesh was made for other geometry")]
    ShadingMesh,
    /// A material index out of range.
    #[error("material {index} does not exist ({count} materials)")]
    NoSuchMaterial {
        /// The index.
        index: usize,
        /// Number of materials.
        count: usize,
    },
}

/// A surface point hit by a ray, with everything shading needs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurfacePoint {
    /// World position (interpolated in `f64`).
    pub position: DVec3,
    /// Interpolated unit shading normal.
    pub normal: DVec3,
    /// Unit geometric normal of the triangle (winding order).
    pub geometric_normal: DVec3,
    /// Longest edge of the triangle (for the ray-origin offset).
    pub extent: f64,
    /// Global triangle index.
    pub triangle: u32,
    /// Barycentrics `(b1, b2)`.
    pub barycentric: [f64; 2],
    /// Material index.
    pub material: u32,
}

/// The static part of a scene: meshes, material indices and the BVH.
#[derive(Debug)]
pub struct Geometry {
    positions: Vec<DVec3>,
    normals: Vec<DVec3>,
    triangles: Vec<[u32; 3]>,
    triangle_material: Vec<u32>,
    vertex_material: Vec<u32>,
    vertex_extent: Vec<f64>,
    mesh_vertices: Vec<Range<usize>>,
    material_count: usize,
    accel: Accel,
}

impl Geometry {
    /// Concatenates world-space meshes (each with a material index below
    /// `material_count`) into one index space and builds the BVH.
    ///
    /// # Errors
    /// [`SceneError::NoMeshes`], [`SceneError::UnknownMaterial`],
    /// [`SceneError::TooLarge`].
    pub fn new(meshes: &[(TriangleMesh, usize)], material_count: usize) -> Result<Self, SceneError> {
        if meshes.is_empty() {
            return Err(SceneError::NoMeshes);
        }
        let nv: usize = meshes.iter().map(|(m, _)| m.positions().len()).sum();
        let nt: usize = meshes.iter().map(|(m, _)| m.triangles().len()).sum();
        if nv >= u32::MAX as usize || nt >= u32::MAX as usize {
            return Err(SceneError::TooLarge(nv.max(nt)));
        }
        let mut positions = Vec::with_capacity(nv);
        let mut normals = Vec::with_capacity(nv);
        let mut triangles = Vec::with_capacity(nt);
        let mut triangle_material = Vec::with_capacity(nt);
        let mut vertex_material = Vec::with_capacity(nv);
        let mut mesh_vertices = Vec::new();
        for (k, (mesh, material)) in meshes.iter().enumerate() {
            if *material >= material_count {
                return Err(SceneError::UnknownMaterial { mesh: k, material: *material, count: material_count });
            }
            let base = positions.len() as u32;
            mesh_vertices.push(positions.len()..positions.len() + mesh.positions().len());
            positions.extend_from_slice(mesh.positions());
            normals.extend_from_slice(mesh.normals());
            vertex_material.extend(std::iter::repeat_n(*material as u32, mesh.positions().len()));
            for t in mesh.triangles() {
                triangles.push(t.map(|i| i + base));
                triangle_material.push(*material as u32);
            }
        }
        let mut vertex_extent = vec![0.0_f64; nv];
        for t in &triangles {
            let e = triangle_extent(&positions, *t);
            for &i in t {
                vertex_extent[i as usize] = vertex_extent[i as usize].max(e);
            }
        }
        let accel = Accel::build(&positions, &triangles);
        Ok(Self {
            positions,
            normals,
            triangles,
            triangle_material,
            vertex_material,
            vertex_extent,
            mesh_vertices,
            material_count,
            accel,
        })
    }

    /// All vertex positions (global index space over all meshes).
    #[must_use]
    pub fn positions(&self) -> &[DVec3] {
        &self.positions
    }

    /// All unit vertex normals (global index space).
    #[must_use]
    pub fn normals(&self) -> &[DVec3] {
        &self.normals
    }

    /// All triangles, as global vertex indices.
    #[must_use]
    pub fn triangles(&self) -> &[[u32; 3]] {
        &self.triangles
    }

    /// Material index of each global vertex (a vertex belongs to one mesh).
    #[must_use]
    pub fn vertex_materials(&self) -> &[u32] {
        &self.vertex_material
    }

    /// Longest edge of the triangles around vertex `v` (its ray offset).
    #[must_use]
    pub fn vertex_extent(&self, v: usize) -> f64 {
        self.vertex_extent[v]
    }

    /// Longest edge of triangle `t`.
    #[must_use]
    pub fn triangle_extent(&self, t: usize) -> f64 {
        triangle_extent(&self.positions, self.triangles[t])
    }

    /// Number of materials the geometry refers to.
    #[must_use]
    pub fn material_count(&self) -> usize {
        self.material_count
    }

    /// Global vertex indices of each mesh.
    #[must_use]
    pub fn mesh_vertex_ranges(&self) -> &[Range<usize>] {
        &self.mesh_vertices
    }

    /// Whether the ray `origin + t·dir` (unit `dir`), `t ∈ [0, t_max]`, hits
    /// any scene geometry (lights never occlude). No origin offset is
    /// applied: use [`Self::vertex_ray_origin`] or
    /// [`Self::surface_ray_origin`] for rays leaving the surface.
    #[must_use]
    pub fn occluded(&self, origin: DVec3, dir: DVec3, t_max: f64) -> bool {
        self.accel.occluded(origin, dir, t_max)
    }

    /// The offset origin for a ray leaving global vertex `v` in direction
    /// `dir`: moved along the vertex normal, towards `dir`'s side, by the
    /// error bound of [`crate::scene::geometry`] (extent = longest incident edge).
    #[must_use]
    pub fn vertex_ray_origin(&self, v: usize, dir: DVec3) -> DVec3 {
        offset_ray_origin(self.positions[v], self.normals[v], self.vertex_extent[v], dir)
    }

    /// The offset origin for a ray leaving a surface point (along the
    /// geometric normal, towards `dir`).
    #[must_use]
    pub fn surface_ray_origin(&self, sp: &SurfacePoint, dir: DVec3) -> DVec3 {
        offset_ray_origin(sp.position, sp.geometric_normal, sp.extent, dir)
    }

    /// The closest hit along a ray, `t ∈ [0, ∞)`.
    #[must_use]
    pub fn closest_hit(&self, origin: DVec3, dir: DVec3) -> Option<Hit> {
        self.accel.closest_hit(origin, dir, f64::INFINITY)
    }

    /// The ray-tracing structure (BVH of the triangles).
    #[must_use]
    pub fn accel(&self) -> &Accel {
        &self.accel
    }

    /// The closest surface point along a ray, `t ∈ [0, ∞)`.
    #[must_use]
    pub fn intersect(&self, origin: DVec3, dir: DVec3) -> Option<SurfacePoint> {
        self.closest_hit(origin, dir).map(|hit| self.surface_point(&hit))
    }

    /// Shading data of a hit.
    #[must_use]
    pub fn surface_point(&self, hit: &Hit) -> SurfacePoint {
        let t = self.triangles[hit.triangle as usize];
        let [b1, b2] = hit.barycentric;
        let b0 = 1.0 - b1 - b2;
        let [p0, p1, p2] = t.map(|i| self.positions[i as usize]);
        let [n0, n1, n2] = t.map(|i| self.normals[i as usize]);
        let geometric_normal = (p1 - p0).cross(p2 - p0).normalize();
        let normal = (n0 * b0 + n1 * b1 + n2 * b2).try_normalize().unwrap_or(geometric_normal);
        SurfacePoint {
            position: p0 * b0 + p1 * b1 + p2 * b2,
            normal,
            geometric_normal,
            extent: triangle_extent(&self.positions, t),
            triangle: hit.triangle,
            barycentric: hit.barycentric,
            material: self.triangle_material[hit.triangle as usize],
        }
    }
}

/// A scene: shared static [`Geometry`] plus materials, lights and a camera
/// that can each be replaced without touching the geometry.
#[derive(Debug, Clone)]
pub struct Scene {
    geometry: Arc<Geometry>,
    shading: Arc<ShadingMesh>,
    materials: Vec<Material>,
    lights: Vec<PolygonLight>,
    camera: Camera,
}

impl Scene {
    /// Builds the geometry (and its BVH) from world-space meshes, each with a
    /// material index, and assembles the scene.
    ///
    /// # Errors
    /// Any [`SceneError`].
    pub fn new(
        camera: Camera,
        materials: Vec<Material>,
        meshes: Vec<(TriangleMesh, usize)>,
        lights: Vec<PolygonLight>,
    ) -> Result<Self, SceneError> {
        if lights.is_empty() {
            return Err(SceneError::NoLights);
        }
        let geometry = Arc::new(Geometry::new(&meshes, materials.len())?);
        Self::with_geometry(geometry, materials, lights, camera)
    }

    /// A scene over an existing geometry.
    ///
    /// # Errors
    /// [`SceneError::MaterialCount`] or [`SceneError::NoLights`].
    pub fn with_geometry(
        geometry: Arc<Geometry>,
        materials: Vec<Material>,
        lights: Vec<PolygonLight>,
        camera: Camera,
    ) -> Result<Self, SceneError> {
        if materials.len() != geometry.material_count() {
            return Err(SceneError::MaterialCount { expected: geometry.material_count(), found: materials.len() });
        }
        if lights.is_empty() {
            return Err(SceneError::NoLights);
        }
        let shading = Arc::new(ShadingMesh::identity(&geometry));
        Ok(Self { geometry, shading, materials, lights, camera })
    }

    /// The static geometry.
    #[must_use]
    pub fn geometry(&self) -> &Arc<Geometry> {
        &self.geometry
    }

    /// The shading mesh (the input mesh unless refined).
    #[must_use]
    pub fn shading(&self) -> &Arc<ShadingMesh> {
        &self.shading
    }

    /// Replaces the shading mesh (a refinement of this scene's geometry).
    ///
    /// # Errors
    /// [`SceneError::ShadingMesh`] if it was made for other geometry.
    pub fn set_shading(&mut self, shading: Arc<ShadingMesh>) -> Result<(), SceneError> {
        if shading.input_points() != self.geometry.positions().len()
            || shading.parents().iter().any(|&p| p as usize >= self.geometry.triangles().len())
        {
            return Err(SceneError::ShadingMesh);
        }
        self.shading = shading;
        Ok(())
    }

    /// The camera.
    #[must_use]
    pub fn camera(&self) -> &Camera {
        &self.camera
    }

    /// Replaces the camera.
    pub fn set_camera(&mut self, camera: Camera) {
        self.camera = camera;
    }

    /// The materials, indexed by [`SurfacePoint::material`].
    #[must_use]
    pub fn materials(&self) -> &[Material] {
        &self.materials
    }

    /// Replaces the material at `index`.
    ///
    /// # Errors
    /// [`SceneError::NoSuchMaterial`].
    pub fn set_material(&mut self, index: usize, material: Material) -> Result<(), SceneError> {
        let count = self.materials.len();
        let slot = self.materials.get_mut(index).ok_or(SceneError::NoSuchMaterial { index, count })?;
        *slot = material;
        Ok(())
    }

    /// The lights.
    #[must_use]
    pub fn lights(&self) -> &[PolygonLight] {
        &self.lights
    }

    /// Replaces the lights (the geometry and its BVH stay as they are).
    ///
    /// # Errors
    /// [`SceneError::NoLights`] for an empty list.
    pub fn set_lights(&mut self, lights: Vec<PolygonLight>) -> Result<(), SceneError> {
        if lights.is_empty() {
            return Err(SceneError::NoLights);
        }
        self.lights = lights;
        Ok(())
    }
}

/// Scene geometry found behind a light: where it is, visibility "to
/// infinity" (the BSPVT's, the SH visibility's and the reference's default
/// definition, `docs/method.md` §7.1) blocks light that a point in front of
/// the light receives, so those methods see a light in a fixture, or under a
/// ceiling, as (partly) dark.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BehindLight {
    /// The light's index.
    pub light: usize,
    /// The mesh the first probe ray hit.
    pub mesh: usize,
    /// How far behind the light's plane the hit is.
    pub distance: f64,
}

/// Probe directions per light point: straight back and tilted this far
/// (radians, 60°) towards each of four tangent directions.
pub const BEHIND_PROBE_TILT: f64 = std::f64::consts::FRAC_PI_3;

impl Scene {
    /// Every light with scene geometry behind it ([`BehindLight`]), at most
    /// one report per light: rays leave the light's centroid and its
    /// vertices pulled a tenth of the way towards the centroid, straight
    /// back and tilted by [`BEHIND_PROBE_TILT`] towards four tangents, on
    /// the side it does not emit to (both sides of a two-sided light); the
    /// nearest hit is reported. A probe, not a proof: geometry behind a
    /// light that no probe meets is missed.
    #[must_use]
    pub fn geometry_behind_lights(&self) -> Vec<BehindLight> {
        let g = &self.geometry;
        let mut out = Vec::new();
        for (k, light) in self.lights.iter().enumerate() {
            let v = light.vertices();
            let centroid = v.iter().copied().sum::<DVec3>() / v.len() as f64;
            let points: Vec<DVec3> =
                std::iter::once(centroid).chain(v.iter().map(|&p| p + 0.1 * (centroid - p))).collect();
            let n = light.normal();
            let frame = polylight_math::frame::Frame::from_normal(n);
            let (t1, t2) = (frame.t, frame.b);
            let scale = v.iter().map(|p| p.distance(centroid)).fold(0.0, f64::max);
            let sides: &[f64] = if light.two_sided() { &[-1.0, 1.0] } else { &[-1.0] };
            let mut nearest: Option<(f64, u32)> = None;
            for &side in sides {
                let back = side * n;
                let (c, s) = (BEHIND_PROBE_TILT.cos(), BEHIND_PROBE_TILT.sin());
                let dirs = [back, c * back + s * t1, c * back - s * t1, c * back + s * t2, c * back - s * t2];
                for &p in &points {
                    for d in dirs {
                        let origin = p + back * (1e-9 * scale.max(1e-300));
                        if let Some(hit) = g.closest_hit(origin, d) {
                            let depth = hit.t * d.dot(back);
                            if nearest.is_none_or(|(best, _)| depth < best) {
                                nearest = Some((depth, hit.triangle));
                            }
                        }
                    }
                }
            }
            if let Some((distance, triangle)) = nearest {
                let first = g.triangles()[triangle as usize][0] as usize;
                let mesh = g.mesh_vertex_ranges().iter().position(|r| r.contains(&first)).unwrap_or(0);
                out.push(BehindLight { light: k, mesh, distance });
            }
        }
        out
    }
}

fn triangle_extent(positions: &[DVec3], t: [u32; 3]) -> f64 {
    let [a, b, c] = t.map(|i| positions[i as usize]);
    a.distance(b).max(b.distance(c)).max(c.distance(a))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::brdf::Lambert;

    fn quad_mesh() -> TriangleMesh {
        let p = vec![DVec3::ZERO, DVec3::X, DVec3::new(1.0, 0.0, 1.0), DVec3::Z];
        TriangleMesh::new(p, None, vec![[0, 2, 1], [0, 3, 2]]).unwrap()
    }

    fn light(y: f64) -> PolygonLight {
        let v = [[0.2, y, 0.2], [0.8, y, 0.2], [0.8, y, 0.8], [0.2, y, 0.8]].map(DVec3::from_array).to_vec();
        PolygonLight::new(v, [1.0; 3], true).unwrap()
    }

    /// A light under a ceiling has geometry behind it; one facing an open
    /// sky has none; a two-sided light sees the floor below it too.
    #[test]
    fn geometry_behind_a_light_is_found() {
        let cam = Camera::look_at(DVec3::new(0.5, 2.0, 2.0), DVec3::ZERO, DVec3::Y, 45.0, 8, 8).unwrap();
        let white = Material { name: "w".into(), brdf: Arc::new(Lambert { albedo: [0.5; 3] }) };
        let one_sided_down = |y: f64| {
            let v = [[0.2, y, 0.2], [0.8, y, 0.2], [0.8, y, 0.8], [0.2, y, 0.8]].map(DVec3::from_array).to_vec();
            let l = PolygonLight::new(v, [1.0; 3], false).unwrap();
            assert!(l.normal().y < 0.0, "emits downwards");
            l
        };
        let ceiling = quad_mesh().transformed(1.0, glam::DMat3::IDENTITY, DVec3::new(0.0, 1.5, 0.0));
        let floor_only =
            Scene::new(cam, vec![white.clone()], vec![(quad_mesh(), 0)], vec![one_sided_down(1.0)]).unwrap();
        assert!(floor_only.geometry_behind_lights().is_empty(), "nothing above a downward light");
        let room = Scene::new(
            cam,
            vec![white.clone()],
            vec![(quad_mesh(), 0), (ceiling, 0)],
            vec![one_sided_down(1.0), one_sided_down(1.2)],
        )
        .unwrap();
        let found = room.geometry_behind_lights();
        assert_eq!(found.iter().map(|b| (b.light, b.mesh)).collect::<Vec<_>>(), [(0, 1), (1, 1)]);
        assert!((found[0].distance - 0.5).abs() < 1e-9 && (found[1].distance - 0.3).abs() < 1e-9, "{found:?}");
        // Two-sided: the floor under the light is behind its upper face.
        let two = Scene::new(cam, vec![white], vec![(quad_mesh(), 0)], vec![light(1.0)]).unwrap();
        let found = two.geometry_behind_lights();
        assert_eq!(found.len(), 1);
        assert!((found[0].distance - 1.0).abs() < 1e-9, "{found:?}");
    }

    /// Lights, camera and materials change without a new geometry (the BVH
    /// is shared, not rebuilt), and invalid changes are refused.
    #[test]
    fn lights_camera_and_materials_change_on_a_shared_geometry() {
        let cam = Camera::look_at(DVec3::new(0.5, 2.0, 2.0), DVec3::ZERO, DVec3::Y, 45.0, 8, 8).unwrap();
        let white = Material { name: "w".into(), brdf: Arc::new(Lambert { albedo: [0.5; 3] }) };
        let mut s = Scene::new(cam, vec![white.clone()], vec![(quad_mesh(), 0)], vec![light(1.0)]).unwrap();
        let g = Arc::clone(s.geometry());
        s.set_lights(vec![light(2.0), light(3.0)]).unwrap();
        assert_eq!(s.lights().len(), 2);
        assert!(s.set_lights(Vec::new()).is_err());
        assert_eq!(s.lights().len(), 2);
        let cam2 = Camera::look_at(DVec3::new(0.0, 3.0, 1.0), DVec3::ZERO, DVec3::Y, 30.0, 8, 8).unwrap();
        s.set_camera(cam2);
        assert_eq!(*s.camera(), cam2);
        assert!(s.set_material(1, white.clone()).is_err());
        s.set_material(0, Material { name: "grey".into(), ..white.clone() }).unwrap();
        assert_eq!(s.materials()[0].name, "grey");
        assert!(Arc::ptr_eq(&g, s.geometry()));
        let other = Scene::with_geometry(g, vec![white.clone(), white], vec![light(1.0)], cam);
        assert!(matches!(other, Err(SceneError::MaterialCount { expected: 1, found: 2 })));
    }
}
