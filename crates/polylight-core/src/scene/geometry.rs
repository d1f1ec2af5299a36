//! Triangle meshes and BVH ray casting.
//!
//! * [`TriangleMesh`] — positions, per-vertex normals (from a file, or
//!   computed by angle-weighting the incident face normals, Thürmer &
//!   Wüthrich 1998) and triangles, all in `f64`. Degenerate (zero-area)
//!   triangles are kept for indexing but contribute nothing to normals and
//!   are never hit by rays.
//! * [`Accel`] — an 8-wide BVH ([`bvh`]: obvhs's PLOC + reinsertion binary
//!   BVH collapsed to 8-wide nodes, triangles in 4-wide packets) over `f32`
//!   copies of the triangles, with closest-hit ([`Accel::closest_hit`]) and
//!   any-hit occlusion ([`Accel::occluded`]) queries. Both answer exactly
//!   what a loop over all triangles with the watertight test would answer
//!   (conservative box tests; `bvh` module docs).
//! * [`offset_ray_origin`] — the error-bounded origin offset for secondary
//!   rays leaving a surface (the idea of pbrt-v4 `OffsetRayOrigin`).
//!
//! # Precision and the ray-origin offset
//! Traversal and the watertight triangle test run in `f32`. For a ray leaving a
//! point `p` on a triangle of extent `e`, the computed distance to that same
//! triangle's plane carries an absolute error of a few `ε_f32 · (|p|_∞ + e)`
//! divided by `cos θ` (the cosine to the plane), while moving the origin by
//! `δ` along the normal puts the true self-intersection at `−δ / cos θ`. So an
//! offset `δ = RAY_OFFSET_ULPS · ε_f32 · (|p|_∞ + e)` towards the side of the
//! ray direction keeps the spurious self-hit at negative `t` for every angle,
//! and the query's `t_min = 0` rejects it. Hits are then refined in `f64`.
//!
//! # Internal scaling
//! The accelerator stores the scene multiplied by a power of two
//! [`Accel::scale`] that brings its bounding-box diagonal to ≈ 2²⁰. This was
//! needed by obvhs's CWBVH traversal (an absolute `1e-4` entry clamp that
//! skipped leaves near the origin); our own traversal has no absolute
//! constant, but the scaling is kept: a power of two is exact in floating
//! point, so it changes no rounding, and it keeps `f32` coordinates far from
//! overflow and subnormals. Distances are divided back on return.
//!
//! Frames and conventions: `ARCHITECTURE.md` § Conventions.

use glam::{DVec3, Vec3A};
use obvhs::ray::Ray;
use obvhs::triangle::Triangle;

pub mod bvh;

use bvh::{Bvh, PreparedRay};

/// Origin offset for secondary rays in units of `ε_f32 · (|p|_∞ + e)` (see the
/// module docs). The `f32` distance of a ray to its own triangle computed by
/// the triangle test has error ≲ 8 such units (rounded products of rounded
/// differences, plus the `f32` rounding of the stored vertices and of the
/// origin); 64 leaves a factor 8 of safety while the offset stays ~1e-5 of the
/// scene size, far below any visible shadow detail.
pub const RAY_OFFSET_ULPS: f64 = 64.0;

/// A triangle whose doubled area `|e1 × e2|` is below this fraction of its
/// squared longest edge is degenerate (collinear or repeated vertices): its
/// normal is rounding noise, so it is excluded from normals and the BVH.
pub const DEGENERATE_TRIANGLE_REL: f64 = 1e-12;

/// Why mesh data is invalid.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MeshError {
    /// A vertex coordinate is NaN or infinite.
    #[error("vertex {index} has a non-finite coordinate {value:?}")]
    NonFiniteVertex {
        /// Vertex index.
        index: usize,
        /// The offending position.
        value: [f64; 3],
    },
    /// A normal is NaN or infinite.
    #[error("normal {index} has a non-finite component {value:?}")]
    NonFiniteNormal {
        /// Vertex index.
        index: usize,
        /// The offending normal.
        value: [f64; 3],
    },
    /// Triangle refers to a vertex that does not exist.
    #[error("triangle {triangle} refers to vertex {vertex}, but there are only {count} vertices")]
    IndexOutOfRange {
        /// Triangle index.
        triangle: usize,
        /// The bad vertex index.
        vertex: u64,
        /// Number of vertices.
        count: usize,
    },
    /// Normals given, but not one per vertex.
    #[error("{normals} normals for {vertices} vertices")]
    NormalCount {
        /// Number of normals given.
        normals: usize,
        /// Number of vertices.
        vertices: usize,
    },
    /// No usable triangle.
    #[error("the mesh has no non-degenerate triangle")]
    Empty,
    /// Too many vertices or triangles for 32-bit indices.
    #[error("the mesh is too large ({0} elements; the limit is 2^32 − 1)")]
    TooLarge(usize),
}

/// An indexed triangle mesh with per-vertex unit normals, in `f64`.
#[derive(Debug, Clone, PartialEq)]
pub struct TriangleMesh {
    positions: Vec<DVec3>,
    normals: Vec<DVec3>,
    triangles: Vec<[u32; 3]>,
}

impl TriangleMesh {
    /// Validates and builds a mesh. `normals`, if given, must have one entry
    /// per vertex; they are normalised, and zero-length ones are replaced by
    /// the computed angle-weighted normal. Without normals, all are computed.
    /// A vertex used by no non-degenerate triangle gets the normal `+z`
    /// (it is never shaded through a triangle).
    ///
    /// # Errors
    /// Non-finite data, out-of-range indices, wrong normal count, no
    /// non-degenerate triangle, or more than `u32::MAX` elements.
    pub fn new(
        positions: Vec<DVec3>,
        normals: Option<Vec<DVec3>>,
        triangles: Vec<[u64; 3]>,
    ) -> Result<Self, MeshError> {
        if positions.len() >= u32::MAX as usize {
            return Err(MeshError::TooLarge(positions.len()));
        }
        if triangles.len() >= u32::MAX as usize {
            return Err(MeshError::TooLarge(triangles.len()));
        }
        for (index, p) in positions.iter().enumerate() {
            if !p.is_finite() {
                return Err(MeshError::NonFiniteVertex { index, value: p.to_array() });
            }
        }
        let count = positions.len();
        let mut tris = Vec::with_capacity(triangles.len());
        for (triangle, t) in triangles.iter().enumerate() {
            for &vertex in t {
                if vertex >= count as u64 {
                    return Err(MeshError::IndexOutOfRange { triangle, vertex, count });
                }
            }
            tris.push([t[0] as u32, t[1] as u32, t[2] as u32]);
        }
        if !tris.iter().any(|t| !is_degenerate(&positions, *t)) {
            return Err(MeshError::Empty);
        }
        let computed = angle_weighted_normals(&positions, &tris);
        let normals = match normals {
            None => computed,
            Some(given) => {
                if given.len() != count {
                    return Err(MeshError::NormalCount { normals: given.len(), vertices: count });
                }
                let mut out = Vec::with_capacity(count);
                for (index, (n, c)) in given.iter().zip(&computed).enumerate() {
                    if !n.is_finite() {
                        return Err(MeshError::NonFiniteNormal { index, value: n.to_array() });
                    }
                    out.push(n.try_normalize().unwrap_or(*c));
                }
                out
            }
        };
        Ok(Self { positions, normals, triangles: tris })
    }

    /// Vertex positions.
    #[must_use]
    pub fn positions(&self) -> &[DVec3] {
        &self.positions
    }

    /// Unit vertex normals, one per vertex.
    #[must_use]
    pub fn normals(&self) -> &[DVec3] {
        &self.normals
    }

    /// Triangles as vertex-index triples (counter-clockwise seen from the
    /// side the geometric normal points to).
    #[must_use]
    pub fn triangles(&self) -> &[[u32; 3]] {
        &self.triangles
    }

    /// The mesh under the affine map `x ↦ scale·R·x + translate` with a
    /// rotation `R` and a uniform positive `scale`; normals rotate with `R`.
    #[must_use]
    pub fn transformed(&self, scale: f64, rotation: glam::DMat3, translate: DVec3) -> Self {
        Self {
            positions: self.positions.iter().map(|p| rotation * (*p * scale) + translate).collect(),
            normals: self.normals.iter().map(|n| (rotation * *n).normalize_or(*n)).collect(),
            triangles: self.triangles.clone(),
        }
    }
}

/// Whether triangle `t` is degenerate (see [`DEGENERATE_TRIANGLE_REL`]).
#[must_use]
pub fn is_degenerate(positions: &[DVec3], t: [u32; 3]) -> bool {
    let [a, b, c] = t.map(|i| positions[i as usize]);
    let (e1, e2, e3) = (b - a, c - a, c - b);
    let longest = e1.length_squared().max(e2.length_squared()).max(e3.length_squared());
    let area2 = e1.cross(e2).length();
    area2.is_nan() || area2 <= DEGENERATE_TRIANGLE_REL * longest || !area2.is_finite()
}

/// Angle-weighted vertex normals (Thürmer & Wüthrich 1998, "Computing Vertex
/// Normals from Polygonal Facets", JGT 3(1)): each incident non-degenerate
/// face adds its unit normal times the face's interior angle at the vertex.
/// Unlike area weighting, the result does not depend on how a flat region is
/// tessellated. Vertices without any incident face get `+z`.
#[must_use]
pub fn angle_weighted_normals(positions: &[DVec3], triangles: &[[u32; 3]]) -> Vec<DVec3> {
    let mut acc = vec![DVec3::ZERO; positions.len()];
    for &t in triangles {
        if is_degenerate(positions, t) {
            continue;
        }
        let p = t.map(|i| positions[i as usize]);
        let n = (p[1] - p[0]).cross(p[2] - p[0]).normalize();
        for k in 0..3 {
            let a = p[(k + 1) % 3] - p[k];
            let b = p[(k + 2) % 3] - p[k];
            let angle = polylight_math::robust::angle_between(a.normalize(), b.normalize());
            acc[t[k] as usize] += n * angle;
        }
    }
    acc.into_iter().map(|n| n.try_normalize().unwrap_or(DVec3::Z)).collect()
}

/// A ray–triangle hit, refined in `f64`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    /// Index of the triangle in the accelerator's triangle list.
    pub triangle: u32,
    /// Barycentric coordinates `(b1, b2)` of the hit: the point is
    /// `(1−b1−b2)·p0 + b1·p1 + b2·p2`. Clamped to the triangle.
    pub barycentric: [f64; 2],
    /// Distance along the (unit) ray direction.
    pub t: f64,
}

/// A BVH over triangles for closest-hit and occlusion queries.
///
/// Triangles are numbered by their position in the `triangles` slice given
/// to [`Accel::build`]; degenerate ones are never hit.
#[derive(Debug, Clone)]
pub struct Accel {
    bvh: Bvh,
    /// The non-degenerate triangles, scaled, in `f32`.
    tris: Vec<Triangle>,
    /// Original triangle index of each BVH primitive (`4·packet + lane`;
    /// `u32::MAX` for unused lanes).
    ids: Vec<u32>,
    /// `f64` positions for hit refinement.
    positions: Vec<DVec3>,
    triangles: Vec<[u32; 3]>,
    /// Power of two applied to the stored `f32` geometry (module docs).
    scale: f64,
}

/// Target bounding-box diagonal of the internally scaled geometry (module
/// docs, "Internal scaling"): `1e-4 / 2²⁰ ≈ 1e-10`, below `f32` resolution.
const SCALED_DIAGONAL: f64 = 1048576.0;

impl Accel {
    /// Builds the BVH ([`Bvh::build`]: obvhs "slow" PLOC preset, no
    /// spatial splits, collapsed to 8-wide nodes).
    ///
    /// # Panics
    /// If an index is out of range (guaranteed not to happen for triangles
    /// from a [`TriangleMesh`]).
    #[must_use]
    pub fn build(positions: &[DVec3], triangles: &[[u32; 3]]) -> Self {
        let mut lo = DVec3::splat(f64::INFINITY);
        let mut hi = DVec3::splat(f64::NEG_INFINITY);
        for t in triangles {
            for &k in t {
                lo = lo.min(positions[k as usize]);
                hi = hi.max(positions[k as usize]);
            }
        }
        let diagonal = (hi - lo).length();
        let scale = if diagonal.is_finite() && diagonal > 0.0 {
            2f64.powi(((SCALED_DIAGONAL / diagonal).log2().round() as i32).clamp(-60, 60))
        } else {
            1.0
        };
        let mut ids = Vec::with_capacity(triangles.len());
        let mut tris = Vec::with_capacity(triangles.len());
        for (i, &t) in triangles.iter().enumerate() {
            if is_degenerate(positions, t) {
                continue;
            }
            let [v0, v1, v2] = t.map(|k| to_f32(positions[k as usize] * scale));
            ids.push(i as u32);
            tris.push(Triangle { v0, v1, v2 });
        }
        let bvh = Bvh::build(&tris);
        let ids = bvh.primitive_order().iter().map(|&p| if p == u32::MAX { p } else { ids[p as usize] }).collect();
        Self { bvh, tris, ids, positions: positions.to_vec(), triangles: triangles.to_vec(), scale }
    }

    /// The power of two by which the stored geometry is scaled.
    #[must_use]
    pub fn scale(&self) -> f64 {
        self.scale
    }

    /// Number of (non-degenerate) triangles in the BVH.
    #[must_use]
    pub fn primitive_count(&self) -> usize {
        self.tris.len()
    }

    /// The closest hit of the ray `origin + t·dir`, `0 ≤ t ≤ t_max` (`dir`
    /// unit; `t_max` may be infinite), refined in `f64`.
    #[must_use]
    pub fn closest_hit(&self, origin: DVec3, dir: DVec3, t_max: f64) -> Option<Hit> {
        self.closest_hit_between(origin, dir, 0.0, t_max)
    }

    /// Whether any triangle is hit by `origin + t·dir` for `0 ≤ t ≤ t_max`
    /// (`dir` unit; `t_max = f64::INFINITY` for a ray to infinity). The
    /// origin is used as given: offset it with [`offset_ray_origin`] first
    /// when it lies on a surface.
    #[must_use]
    pub fn occluded(&self, origin: DVec3, dir: DVec3, t_max: f64) -> bool {
        self.occluded_between(origin, dir, 0.0, t_max)
    }

    /// Whether any triangle is hit by `origin + t·dir` for
    /// `t_min ≤ t ≤ t_max` (`dir` unit).
    #[must_use]
    pub fn occluded_between(&self, origin: DVec3, dir: DVec3, t_min: f64, t_max: f64) -> bool {
        if self.tris.is_empty() {
            return false;
        }
        self.bvh.occluded(&self.prepare(origin, dir, t_min, t_max), &self.tris)
    }

    /// The closest hit for `t_min ≤ t ≤ t_max` (`dir` unit), refined in `f64`.
    #[must_use]
    pub fn closest_hit_between(&self, origin: DVec3, dir: DVec3, t_min: f64, t_max: f64) -> Option<Hit> {
        if self.tris.is_empty() {
            return None;
        }
        let (primitive, t_hit) = self.bvh.closest(&self.prepare(origin, dir, t_min, t_max), &self.tris)?;
        let triangle = self.ids[primitive as usize];
        let [p0, p1, p2] = self.triangles[triangle as usize].map(|k| self.positions[k as usize]);
        let (b1, b2, t) = barycentric_f64(origin, dir, p0, p1, p2);
        let t = if t.is_finite() { t } else { f64::from(t_hit) / self.scale };
        Some(Hit { triangle, barycentric: [b1, b2], t })
    }

    /// The scaled `f32` ray with `t ∈ [t_min, t_max]`.
    #[inline(always)]
    fn prepare(&self, origin: DVec3, dir: DVec3, t_min: f64, t_max: f64) -> PreparedRay {
        PreparedRay::new(
            to_f32(origin * self.scale),
            dir_to_f32(dir),
            (t_min * self.scale) as f32,
            (t_max * self.scale) as f32,
        )
    }
}

#[inline]
fn to_f32(v: DVec3) -> Vec3A {
    Vec3A::new(v.x as f32, v.y as f32, v.z as f32)
}

/// A ray direction for the BVH. Adding `+0.0` turns `−0.0` components into
/// `+0.0`: the slab test picks the near plane from `d < 0` but `1/−0.0 = −∞`,
/// so a `−0.0` component would make every box test fail.
#[inline]
fn dir_to_f32(d: DVec3) -> Vec3A {
    Vec3A::new(d.x as f32 + 0.0, d.y as f32 + 0.0, d.z as f32 + 0.0)
}

/// Möller–Trumbore in `f64`: `(b1, b2, t)` of the ray's intersection with the
/// plane of the triangle, barycentrics clamped into the triangle.
fn barycentric_f64(o: DVec3, d: DVec3, p0: DVec3, p1: DVec3, p2: DVec3) -> (f64, f64, f64) {
    let e1 = p1 - p0;
    let e2 = p2 - p0;
    let pv = d.cross(e2);
    let det = e1.dot(pv);
    let inv = 1.0 / det;
    let s = o - p0;
    let mut b1 = s.dot(pv) * inv;
    let q = s.cross(e1);
    let mut b2 = d.dot(q) * inv;
    let t = e2.dot(q) * inv;
    if !(b1.is_finite() && b2.is_finite()) {
        return (1.0 / 3.0, 1.0 / 3.0, f64::NAN);
    }
    b1 = b1.clamp(0.0, 1.0);
    b2 = b2.clamp(0.0, 1.0);
    let sum = b1 + b2;
    if sum > 1.0 {
        b1 /= sum;
        b2 /= sum;
    }
    (b1, b2, t)
}

/// The start `t_min` of a visibility ray of a plane layer
/// (`visibility::light_plane`) from the offset vertex origin `origin`: the
/// offset's error bound at that position. A vertex on a mesh's boundary
/// edge that touches another surface (the corner where two walls of
/// separate quads meet) has its origin moved along its own normal, which
/// leaves it *in* the other surface's plane; that surface is then "hit" at
/// `t ≈ 0` in every direction leaving it, darkening the corner in a zigzag
/// of whichever rays round to a hit. Hits closer than the offset are the
/// surface the point lies on, not occluders. (The trees to infinity keep
/// `t ≥ 0`: this start would change them — on the res3 dragon scene, 1,112
/// more nodes of 2.07 M — and the paper's results are kept bit for bit.)
#[inline]
#[must_use]
pub fn vertex_ray_start(origin: DVec3) -> f64 {
    RAY_OFFSET_ULPS * f64::from(f32::EPSILON) * origin.abs().max_element()
}

/// Moves a ray origin `p` on a surface with (unit) normal `n` off the surface
/// towards the side of `dir` by the error bound of the module docs;
/// `extent` is the size of the surface element (longest triangle edge, or the
/// longest edge around a vertex).
#[inline]
#[must_use]
pub fn offset_ray_origin(p: DVec3, n: DVec3, extent: f64, dir: DVec3) -> DVec3 {
    let delta = RAY_OFFSET_ULPS * f64::from(f32::EPSILON) * (p.abs().max_element() + extent);
    if n.dot(dir) >= 0.0 { p + n * delta } else { p - n * delta }
}

/// Watertight ray–triangle intersection (Woop, Benthin, Wald, "Watertight
/// Ray/Triangle Intersection", JCGT 2(1), 2013): the vertices are sheared
/// into a frame where the ray is the +z axis, and the three 2-D edge
/// functions are evaluated from the *shared* transformed vertices, so a ray
/// through an edge or vertex shared by two triangles hits at least one of
/// them. obvhs's Möller–Trumbore test lets rays through shared edges escape,
/// which leaks light through closed meshes and split quads (found by the
/// fully-blocked-light render test). Edge functions that come out exactly 0
/// are recomputed in f64, as the paper recommends. Returns `t` or ∞.
#[inline]
fn intersect_watertight(tri: &Triangle, ray: &Ray) -> f32 {
    let d = ray.direction;
    let ad = d.abs();
    let kz = if ad.x > ad.y {
        if ad.x > ad.z { 0 } else { 2 }
    } else if ad.y > ad.z {
        1
    } else {
        2
    };
    let (mut kx, mut ky) = ((kz + 1) % 3, (kz + 2) % 3);
    if d[kz] < 0.0 {
        std::mem::swap(&mut kx, &mut ky);
    }
    let (sx, sy, sz) = (d[kx] / d[kz], d[ky] / d[kz], 1.0 / d[kz]);
    let (a, b, c) = (tri.v0 - ray.origin, tri.v1 - ray.origin, tri.v2 - ray.origin);
    let (ax, ay) = (a[kx] - sx * a[kz], a[ky] - sy * a[kz]);
    let (bx, by) = (b[kx] - sx * b[kz], b[ky] - sy * b[kz]);
    let (cx, cy) = (c[kx] - sx * c[kz], c[ky] - sy * c[kz]);
    let mut u = cx * by - cy * bx;
    let mut v = ax * cy - ay * cx;
    let mut w = bx * ay - by * ax;
    if u == 0.0 || v == 0.0 || w == 0.0 {
        let f = |p: f32, q: f32, r: f32, s: f32| (f64::from(p) * f64::from(q) - f64::from(r) * f64::from(s)) as f32;
        u = f(cx, by, cy, bx);
        v = f(ax, cy, ay, cx);
        w = f(bx, ay, by, ax);
    }
    if (u < 0.0 || v < 0.0 || w < 0.0) && (u > 0.0 || v > 0.0 || w > 0.0) {
        return f32::INFINITY;
    }
    let det = u + v + w;
    if det == 0.0 {
        return f32::INFINITY;
    }
    let t_scaled = u * (sz * a[kz]) + v * (sz * b[kz]) + w * (sz * c[kz]);
    let t = t_scaled / det;
    if t >= ray.tmin && t <= ray.tmax { t } else { f32::INFINITY }
}

#[cfg(test)]
mod tests {
    use super::*;
    use polylight_math::rng::Pcg32;

    fn unit_cube() -> TriangleMesh {
        let p: Vec<DVec3> =
            (0..8).map(|i| DVec3::new((i & 1) as f64, (i >> 1 & 1) as f64, (i >> 2 & 1) as f64)).collect();
        // Outward-facing quads split into triangles.
        let quads: [[u64; 4]; 6] = [[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]];
        let tris = quads.iter().flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]]).collect();
        TriangleMesh::new(p, None, tris).unwrap()
    }

    /// At a cube corner three faces meet at right angles, two of them split
    /// so that they contribute two triangles: angle weighting must still give
    /// the symmetric diagonal (area or count weighting would not).
    #[test]
    fn angle_weighted_normals_are_tessellation_independent() {
        let m = unit_cube();
        for (i, n) in m.normals().iter().enumerate() {
            let p = m.positions()[i];
            let expected = (p - DVec3::splat(0.5)).normalize();
            assert!((*n - expected).length() < 1e-12, "vertex {i}: {n} vs {expected}");
        }
    }

    #[test]
    fn bad_meshes_are_rejected() {
        let p = vec![DVec3::ZERO, DVec3::X, DVec3::Y];
        assert!(matches!(
            TriangleMesh::new(p.clone(), None, vec![[0, 1, 3]]),
            Err(MeshError::IndexOutOfRange { vertex: 3, .. })
        ));
        assert!(matches!(TriangleMesh::new(p.clone(), None, vec![[0, 1, 1]]), Err(MeshError::Empty)));
        let mut q = p.clone();
        q[1].y = f64::NAN;
        assert!(matches!(
            TriangleMesh::new(q, None, vec![[0, 1, 2]]),
            Err(MeshError::NonFiniteVertex { index: 1, .. })
        ));
        assert!(matches!(
            TriangleMesh::new(p, Some(vec![DVec3::Z]), vec![[0, 1, 2]]),
            Err(MeshError::NormalCount { .. })
        ));
    }

    /// A degenerate triangle next to a valid one neither changes the normals
    /// nor is hit.
    #[test]
    fn degenerate_triangles_are_ignored() {
        let p = vec![DVec3::ZERO, DVec3::X, DVec3::Y, DVec3::new(2.0, 0.0, 0.0)];
        let m = TriangleMesh::new(p, None, vec![[0, 1, 2], [0, 1, 3]]).unwrap();
        assert_eq!(m.normals()[3], DVec3::Z); // only used by the degenerate one
        assert!((m.normals()[0] - DVec3::Z).length() < 1e-15);
        let a = Accel::build(m.positions(), m.triangles());
        assert_eq!(a.primitive_count(), 1);
        let h = a.closest_hit(DVec3::new(0.2, 0.2, 1.0), -DVec3::Z, f64::INFINITY).unwrap();
        assert_eq!(h.triangle, 0);
    }

    /// Closest hits on the cube against the analytic ray–box intersection,
    /// and occlusion against the slab test.
    #[test]
    fn cube_hits_match_analytic_slab_test() {
        let m = unit_cube();
        let a = Accel::build(m.positions(), m.triangles());
        let mut rng = Pcg32::new(3, 1);
        for _ in 0..2000 {
            let o = DVec3::new(rng.next_f64() * 4.0 - 1.5, rng.next_f64() * 4.0 - 1.5, rng.next_f64() * 4.0 - 1.5);
            let d = DVec3::new(rng.next_f64() - 0.5, rng.next_f64() - 0.5, rng.next_f64() - 0.5).normalize();
            // Slab test.
            let (mut t0, mut t1) = (0.0_f64, f64::INFINITY);
            for k in 0..3 {
                let (lo, hi) = ((0.0 - o[k]) / d[k], (1.0 - o[k]) / d[k]);
                t0 = t0.max(lo.min(hi));
                t1 = t1.min(lo.max(hi));
            }
            let inside = o.cmpge(DVec3::ZERO).all() && o.cmple(DVec3::ONE).all();
            let expected = if inside {
                Some(t1)
            } else if t0 <= t1 {
                Some(t0)
            } else {
                None
            };
            let got = a.closest_hit(o, d, f64::INFINITY);
            match (expected, got) {
                (Some(t), Some(h)) => {
                    assert!((t - h.t).abs() < 1e-5, "t {t} vs {}", h.t);
                    let [p0, p1, p2] = m.triangles()[h.triangle as usize].map(|k| m.positions()[k as usize]);
                    let [b1, b2] = h.barycentric;
                    let x = p0 * (1.0 - b1 - b2) + p1 * b1 + p2 * b2;
                    assert!((x - (o + d * t)).length() < 1e-5);
                }
                (None, None) => {}
                // Rays grazing an edge may go either way in f32.
                (e, g) => {
                    let margin = (t1 - t0).abs();
                    assert!(margin < 1e-4, "expected {e:?}, got {g:?}");
                }
            }
            if let Some(t) = expected
                && (t1 - t0).abs() > 1e-4
            {
                assert!(a.occluded(o, d, f64::INFINITY));
                assert!(!a.occluded(o, d, t * 0.99) || inside);
            }
        }
    }

    /// Rays leaving random surface points of a sphere-like mesh (the cube's
    /// faces) with the offset never hit their own surface when heading out.
    #[test]
    fn offset_origins_do_not_self_intersect() {
        let m = unit_cube();
        let a = Accel::build(m.positions(), m.triangles());
        let mut rng = Pcg32::new(5, 2);
        for i in 0..5000 {
            let face = i % 6;
            let (axis, side) = (face / 2, (face % 2) as f64);
            let mut p = DVec3::new(rng.next_f64(), rng.next_f64(), rng.next_f64());
            p[axis] = side;
            let mut n = DVec3::ZERO;
            n[axis] = if side > 0.5 { 1.0 } else { -1.0 };
            // Directions in the outer hemisphere, down to grazing.
            let mut d = DVec3::new(rng.next_f64() - 0.5, rng.next_f64() - 0.5, rng.next_f64() - 0.5).normalize();
            if d.dot(n) < 0.0 {
                d -= 2.0 * d.dot(n) * n;
            }
            if d.dot(n) < 1e-3 {
                continue;
            }
            let o = offset_ray_origin(p, n, 1.0, d);
            assert!(!a.occluded(o, d, f64::INFINITY), "point {p} dir {d}");
            // And rays into the cube hit it.
            let o = offset_ray_origin(p, n, 1.0, -d);
            assert!(a.occluded(o, -d, f64::INFINITY), "inward {p} dir {d}");
        }
    }

    /// A test scene with every kind of trouble for a BVH: an axis-aligned
    /// box (faces lying on slab planes), a bumpy closed sphere (shared edges
    /// and vertices), and a soup of random thin and large triangles.
    fn brute_force_scene() -> (Vec<DVec3>, Vec<[u32; 3]>) {
        let mut rng = Pcg32::new(11, 7);
        let cube = unit_cube();
        let mut p: Vec<DVec3> = cube.positions().iter().map(|q| *q * 0.5 + DVec3::new(0.2, -0.3, 0.1)).collect();
        let mut t: Vec<[u32; 3]> = cube.triangles().to_vec();
        let (n_th, n_ph) = (24u32, 48u32);
        let base = p.len() as u32;
        for i in 0..=n_th {
            for j in 0..n_ph {
                let (th, ph) = (
                    std::f64::consts::PI * f64::from(i) / f64::from(n_th),
                    std::f64::consts::TAU * f64::from(j) / f64::from(n_ph),
                );
                let r = 0.6 + 0.05 * rng.next_f64();
                p.push(
                    DVec3::new(r * th.sin() * ph.cos(), r * th.cos(), r * th.sin() * ph.sin())
                        + DVec3::new(-0.4, 0.2, 0.0),
                );
            }
        }
        for i in 0..n_th {
            for j in 0..n_ph {
                let (a, b) = (base + i * n_ph + j, base + i * n_ph + (j + 1) % n_ph);
                let (c, d) = (a + n_ph, b + n_ph);
                t.push([a, b, d]);
                t.push([a, d, c]);
            }
        }
        for k in 0..300 {
            let centre = DVec3::new(rng.next_f64(), rng.next_f64(), rng.next_f64()) * 3.0 - DVec3::splat(1.5);
            let size = if k % 10 == 0 { 1.0 } else { 0.05 };
            let b = p.len() as u32;
            for _ in 0..3 {
                p.push(
                    centre + (DVec3::new(rng.next_f64(), rng.next_f64(), rng.next_f64()) - DVec3::splat(0.5)) * size,
                );
            }
            t.push([b, b + 1, b + 2]);
        }
        (p, t)
    }

    /// Rays of every kind for [`brute_force_scene`]: random, from vertices,
    /// grazing (in a triangle's plane through two of its edge points),
    /// axis-aligned from vertices and from box-face points.
    fn brute_force_rays(p: &[DVec3], t: &[[u32; 3]], rng: &mut Pcg32) -> Vec<(DVec3, DVec3, f64)> {
        let mut rays = Vec::new();
        let unit =
            |rng: &mut Pcg32| DVec3::new(rng.next_f64() - 0.5, rng.next_f64() - 0.5, rng.next_f64() - 0.5).normalize();
        for k in 0..6000 {
            let t_max = if k % 2 == 0 { f64::INFINITY } else { 0.1 + 2.0 * rng.next_f64() };
            let kind = k % 5;
            let (o, d) = match kind {
                0 => (DVec3::new(rng.next_f64(), rng.next_f64(), rng.next_f64()) * 6.0 - DVec3::splat(3.0), unit(rng)),
                1 => (p[rng.next_u32() as usize % p.len()], unit(rng)),
                2 => {
                    let [a, b, c] = t[rng.next_u32() as usize % t.len()].map(|i| p[i as usize]);
                    let (u, v) = (rng.next_f64(), rng.next_f64());
                    let (q1, q2) = (a + (b - a) * u, a + (c - a) * v);
                    let d = (q2 - q1).normalize();
                    (q1 - d * (0.5 * rng.next_f64()), d)
                }
                3 => {
                    let axes = [DVec3::X, DVec3::Y, DVec3::Z, -DVec3::X, -DVec3::Y, -DVec3::Z];
                    (p[rng.next_u32() as usize % p.len()], axes[rng.next_u32() as usize % 6])
                }
                _ => {
                    // On a box face plane, moving within it or across it.
                    let mut o =
                        DVec3::new(rng.next_f64(), rng.next_f64(), rng.next_f64()) * 0.5 + DVec3::new(0.2, -0.3, 0.1);
                    let axis = rng.next_u32() as usize % 3;
                    o[axis] = if rng.next_u32().is_multiple_of(2) { 0.2 - 0.3 * 0.0 } else { 0.7 };
                    o[axis] = [0.2, -0.3, 0.1][axis] + 0.5 * f64::from(rng.next_u32() % 2);
                    let mut d = unit(rng);
                    if rng.next_u32().is_multiple_of(2) {
                        d[axis] = 0.0;
                        d = d.normalize();
                    }
                    (o - d * rng.next_f64(), d)
                }
            };
            rays.push((o, d, t_max));
        }
        rays
    }

    /// The BVH answers exactly the question of a loop over all triangles
    /// with the scalar watertight test, on the same `f32` ray: occlusion
    /// equal for every ray, closest-hit distance equal (and the
    /// reported triangle attains it).
    #[test]
    fn bvh_queries_equal_brute_force_over_all_triangles() {
        let (p, t) = brute_force_scene();
        let accel = Accel::build(&p, &t);
        let mut rng = Pcg32::new(17, 3);
        let rays = brute_force_rays(&p, &t, &mut rng);
        let (mut hits, mut grazing_hits) = (0, 0);
        for (i, &(o, d, t_max)) in rays.iter().enumerate() {
            let pr = accel.prepare(o, d, 0.0, t_max);
            let r = Ray::new(pr.origin, pr.direction, pr.t_min, pr.t_max);
            let brute = accel
                .tris
                .iter()
                .enumerate()
                .map(|(k, tri)| (intersect_watertight(tri, &r), k))
                .filter(|(th, _)| th.is_finite())
                .min_by(|a, b| a.0.total_cmp(&b.0));
            assert_eq!(accel.occluded(o, d, t_max), brute.is_some(), "ray {i}: {o} {d} {t_max}");
            let bvh = accel.bvh.closest(&pr, &accel.tris);
            match (brute, bvh) {
                (None, None) => {}
                (Some((tb, _)), Some((prim, tv))) => {
                    hits += 1;
                    if i % 5 == 2 {
                        grazing_hits += 1;
                    }
                    // Equal as numbers (ties at t = ±0 may pick either sign).
                    assert!(tb == tv, "ray {i}: brute force t {tb}, bvh t {tv}");
                    let id = accel.ids[prim as usize];
                    let k = accel.bvh.primitive_order()[prim as usize] as usize;
                    assert!(intersect_watertight(&accel.tris[k], &r) == tb, "ray {i} triangle {id}");
                }
                (b, v) => panic!("ray {i}: brute force {b:?}, bvh {v:?}"),
            }
        }
        // The rays must exercise both outcomes, grazing ones included.
        assert!(hits > 1000 && hits < rays.len() - 1000, "{hits} hits");
        assert!(grazing_hits > 100, "{grazing_hits} grazing hits");
    }

    /// Rays through the shared diagonal of a split quad must hit (the
    /// watertightness Möller–Trumbore lacked): a grid of rays exactly on the
    /// edge x = −z, from vertices of a floor grid below.
    #[test]
    fn rays_through_a_shared_edge_do_not_leak() {
        let p = vec![
            DVec3::new(-3.0, 0.75, -3.0),
            DVec3::new(3.0, 0.75, -3.0),
            DVec3::new(3.0, 0.75, 3.0),
            DVec3::new(-3.0, 0.75, 3.0),
        ];
        let accel = Accel::build(&p, &[[0, 3, 1], [1, 3, 2]]);
        let mut leaks = 0;
        for k in -20..=20 {
            let x = f64::from(k) * 0.125;
            let origin = DVec3::new(x, 0.0, -x);
            for dir in [DVec3::Y, DVec3::new(-0.25, 1.0, 0.25).normalize(), DVec3::new(0.5, 1.0, -0.5).normalize()] {
                if !accel.occluded(origin, dir, f64::INFINITY) {
                    leaks += 1;
                }
            }
        }
        assert_eq!(leaks, 0);
    }
}
