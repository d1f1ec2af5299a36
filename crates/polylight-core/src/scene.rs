//! The immutable, validated scene: meshes with materials, polygon lights, a
//! camera, and the BVH (style guide §3.5: `SceneDesc` → [`Scene`]).
//!
//! All meshes share **one global vertex and triangle index space**: mesh `k`
//! owns vertices `vertex_range(k)` and triangles `triangle_range(k)`, and the
//! global triangle list refers to global vertex indices. Per-vertex methods
//! (BSPVT, SH shading, the per-vertex reference) compute one value per global
//! vertex and hand the array to [`crate::film::PrimaryHits::gather`].
//!
//! Visibility follows `algorithms.md` §6/§10: lights are not in the BVH, so a
//! ray "to infinity" is blocked only by scene geometry.

use std::ops::Range;
use std::sync::Arc;

use glam::DVec3;

use crate::brdf::Brdf;
use crate::camera::Camera;
use crate::geometry::{Accel, Hit, TriangleMesh, offset_ray_origin};
use crate::light::PolygonLight;

/// A named material.
#[derive(Debug, Clone)]
pub struct Material {
    /// Name from the scene file.
    pub name: String,
    /// The BRDF, evaluated in the local shading frame.
    pub brdf: Arc<dyn Brdf>,
}

/// Why a scene cannot be built.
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

/// The validated scene.
#[derive(Debug)]
pub struct Scene {
    camera: Camera,
    materials: Vec<Material>,
    lights: Vec<PolygonLight>,
    positions: Vec<DVec3>,
    normals: Vec<DVec3>,
    triangles: Vec<[u32; 3]>,
    triangle_material: Vec<u32>,
    vertex_material: Vec<u32>,
    vertex_extent: Vec<f64>,
    mesh_vertices: Vec<Range<usize>>,
    mesh_triangles: Vec<Range<usize>>,
    accel: Accel,
    bounds: [DVec3; 2],
}

impl Scene {
    /// Builds the scene from world-space meshes (each with a material
    /// index), materials, lights and a camera, and builds the BVH.
    ///
    /// # Errors
    /// Any [`SceneError`].
    pub fn new(
        camera: Camera,
        materials: Vec<Material>,
        meshes: Vec<(TriangleMesh, usize)>,
        lights: Vec<PolygonLight>,
    ) -> Result<Self, SceneError> {
        if meshes.is_empty() {
            return Err(SceneError::NoMeshes);
        }
        if lights.is_empty() {
            return Err(SceneError::NoLights);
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
        let mut mesh_triangles = Vec::new();
        for (k, (mesh, material)) in meshes.iter().enumerate() {
            if *material >= materials.len() {
                return Err(SceneError::UnknownMaterial { mesh: k, material: *material, count: materials.len() });
            }
            let base = positions.len() as u32;
            mesh_vertices.push(positions.len()..positions.len() + mesh.positions().len());
            mesh_triangles.push(triangles.len()..triangles.len() + mesh.triangles().len());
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
        let mut lo = DVec3::splat(f64::INFINITY);
        let mut hi = DVec3::splat(f64::NEG_INFINITY);
        for p in &positions {
            lo = lo.min(*p);
            hi = hi.max(*p);
        }
        let accel = Accel::build(&positions, &triangles);
        Ok(Self {
            camera,
            materials,
            lights,
            positions,
            normals,
            triangles,
            triangle_material,
            vertex_material,
            vertex_extent,
            mesh_vertices,
            mesh_triangles,
            accel,
            bounds: [lo, hi],
        })
    }

    /// The camera.
    #[must_use]
    pub fn camera(&self) -> &Camera {
        &self.camera
    }

    /// The materials, indexed by [`SurfacePoint::material`].
    #[must_use]
    pub fn materials(&self) -> &[Material] {
        &self.materials
    }

    /// The lights.
    #[must_use]
    pub fn lights(&self) -> &[PolygonLight] {
        &self.lights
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

    /// Material index of each global triangle.
    #[must_use]
    pub fn triangle_materials(&self) -> &[u32] {
        &self.triangle_material
    }

    /// Number of meshes.
    #[must_use]
    pub fn mesh_count(&self) -> usize {
        self.mesh_vertices.len()
    }

    /// Global vertex indices of mesh `k`.
    #[must_use]
    pub fn vertex_range(&self, k: usize) -> Range<usize> {
        self.mesh_vertices[k].clone()
    }

    /// Global triangle indices of mesh `k`.
    #[must_use]
    pub fn triangle_range(&self, k: usize) -> Range<usize> {
        self.mesh_triangles[k].clone()
    }

    /// Axis-aligned bounds `[min, max]` of all mesh vertices (lights excluded).
    #[must_use]
    pub fn bounds(&self) -> [DVec3; 2] {
        self.bounds
    }

    /// Length of the bounds' diagonal.
    #[must_use]
    pub fn diagonal(&self) -> f64 {
        (self.bounds[1] - self.bounds[0]).length()
    }

    /// The BVH, for callers needing raw queries.
    #[must_use]
    pub fn accel(&self) -> &Accel {
        &self.accel
    }

    /// Whether the ray `origin + t·dir` (unit `dir`), `t ∈ [0, ∞)`, hits any
    /// scene geometry (lights never occlude). No origin offset is applied:
    /// for rays leaving a vertex use [`Self::vertex_occluded`], for rays
    /// leaving a hit point [`Self::surface_occluded`].
    #[must_use]
    pub fn occluded(&self, origin: DVec3, dir: DVec3) -> bool {
        self.accel.occluded(origin, dir, f64::INFINITY)
    }

    /// Like [`Self::occluded`] but only for `t ≤ t_max`.
    #[must_use]
    pub fn occluded_within(&self, origin: DVec3, dir: DVec3, t_max: f64) -> bool {
        self.accel.occluded(origin, dir, t_max)
    }

    /// The offset origin for a ray leaving global vertex `v` in direction
    /// `dir`: moved along the vertex normal, towards `dir`'s side, by the
    /// error bound of [`crate::geometry`] (extent = longest incident edge).
    #[must_use]
    pub fn vertex_ray_origin(&self, v: usize, dir: DVec3) -> DVec3 {
        offset_ray_origin(self.positions[v], self.normals[v], self.vertex_extent[v], dir)
    }

    /// Whether the ray from global vertex `v` (offset origin) in unit
    /// direction `dir` to infinity is blocked by scene geometry — the
    /// visibility definition of the BSPVT and of the reference (§6, §10).
    #[must_use]
    pub fn vertex_occluded(&self, v: usize, dir: DVec3) -> bool {
        self.occluded(self.vertex_ray_origin(v, dir), dir)
    }

    /// The offset origin for a ray leaving a surface point (along the
    /// geometric normal, towards `dir`).
    #[must_use]
    pub fn surface_ray_origin(&self, sp: &SurfacePoint, dir: DVec3) -> DVec3 {
        offset_ray_origin(sp.position, sp.geometric_normal, sp.extent, dir)
    }

    /// Whether the ray from a surface point (offset origin) in unit
    /// direction `dir` is blocked within `t_max` (`f64::INFINITY` for a ray
    /// to infinity).
    #[must_use]
    pub fn surface_occluded(&self, sp: &SurfacePoint, dir: DVec3, t_max: f64) -> bool {
        self.accel.occluded(self.surface_ray_origin(sp, dir), dir, t_max)
    }

    /// The closest surface point along a ray, `t ∈ [0, ∞)`.
    #[must_use]
    pub fn intersect(&self, origin: DVec3, dir: DVec3) -> Option<SurfacePoint> {
        let hit = self.accel.closest_hit(origin, dir, f64::INFINITY)?;
        Some(self.surface_point(&hit))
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

fn triangle_extent(positions: &[DVec3], t: [u32; 3]) -> f64 {
    let [a, b, c] = t.map(|i| positions[i as usize]);
    a.distance(b).max(b.distance(c)).max(c.distance(a))
}
