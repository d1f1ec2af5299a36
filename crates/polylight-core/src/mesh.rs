//! The shading mesh: the points the per-vertex methods shade and the
//! triangles their radiance is interpolated over, laid on the input
//! geometry (`ARCHITECTURE.md` § Refinement).
//!
//! Without refinement it is the input mesh itself. [`ShadingMesh::refine`]
//! bisects triangles where per-vertex shading cannot be interpolated,
//! **without changing the geometry**: every new point is the midpoint of an
//! edge, so it lies on the input triangles (the surface, and the occluders
//! the visibility is computed against, stay exactly the input meshes). Its
//! normal is the input triangle's interpolated (Phong) normal at that point —
//! the shading normal the surface has there anyway.
//!
//! **Longest-edge bisection** (Rivara 1997, "New longest-edge algorithms for
//! the refinement and/or improvement of unstructured triangulations"): a
//! triangle is bisected only through its longest edge, after the triangles
//! along its longest-edge propagation path; every triangle on that edge is
//! bisected at the same midpoint. So the mesh stays conforming (no
//! T-junctions), an edge keeps the number of triangles it had (a closed mesh
//! stays closed), triangle shapes stay bounded (angles at least half of the
//! input's smallest), and windings are kept. Ties between equally long edges
//! are broken by point ids, so refinement is deterministic.
//!
//! Points `0 … input_points` are the input vertices in order; refined points
//! follow. A primary hit on an input triangle is mapped to the shading
//! triangle containing it ([`ShadingMesh::locate`]) through each shading
//! triangle's corners in its input triangle's barycentric coordinates.

pub mod refine;

use crate::scene::Geometry;
use crate::scene::geometry::offset_ray_origin;
use glam::DVec3;
use std::collections::HashMap;

/// Barycentric slack when locating a point in a shading triangle: points on
/// a shared edge may come out a rounding error outside both neighbours.
pub const LOCATE_SLACK: f64 = 1e-9;

/// A point created by refinement: where it lies on the input.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RefinedPoint {
    /// The input triangle it lies on.
    pub triangle: u32,
    /// Its barycentric coordinates `(b1, b2)` in that triangle.
    pub barycentric: [f64; 2],
}

/// Points and triangles to shade, on the input geometry.
#[derive(Debug, Clone, PartialEq)]
pub struct ShadingMesh {
    input_points: usize,
    positions: Vec<DVec3>,
    normals: Vec<DVec3>,
    materials: Vec<u32>,
    /// Longest edge of the input triangle(s) around each point (ray offsets).
    extents: Vec<f64>,
    /// The input-mesh origin of every refined point (index `p − input_points`).
    refined: Vec<RefinedPoint>,
    triangles: Vec<[u32; 3]>,
    /// Input triangle of each shading triangle.
    parents: Vec<u32>,
    /// Corners of each shading triangle as `(b1, b2)` in its parent.
    corners: Vec<[[f64; 2]; 3]>,
    /// Shading triangles of input triangle `t`: `children[first[t]..first[t + 1]]`.
    first: Vec<u32>,
    children: Vec<u32>,
}

/// What a refinement adds to the input mesh ([`ShadingMesh::parts`]).
#[derive(Debug, Clone, PartialEq)]
pub struct ShadingParts {
    /// Positions of the refined points.
    pub positions: Vec<DVec3>,
    /// Their unit normals.
    pub normals: Vec<DVec3>,
    /// Their materials.
    pub materials: Vec<u32>,
    /// Their ray-offset extents.
    pub extents: Vec<f64>,
    /// Where they lie on the input.
    pub refined: Vec<RefinedPoint>,
    /// Every shading triangle.
    pub triangles: Vec<[u32; 3]>,
    /// The input triangle of each.
    pub parents: Vec<u32>,
    /// Its corners in its parent's barycentrics.
    pub corners: Vec<[[f64; 2]; 3]>,
}

/// Barycentrics `(b1, b2)` of the input triangle's own corners.
const UNIT_CORNERS: [[f64; 2]; 3] = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]];

impl ShadingMesh {
    /// The input mesh itself: every vertex a point, every triangle its own.
    #[must_use]
    pub fn identity(geometry: &Geometry) -> Self {
        let nt = geometry.triangles().len();
        let extents = (0..geometry.positions().len()).map(|v| geometry.vertex_extent(v)).collect();
        Self {
            input_points: geometry.positions().len(),
            positions: geometry.positions().to_vec(),
            normals: geometry.normals().to_vec(),
            materials: geometry.vertex_materials().to_vec(),
            extents,
            refined: Vec::new(),
            triangles: geometry.triangles().to_vec(),
            parents: (0..nt as u32).collect(),
            corners: vec![UNIT_CORNERS; nt],
            first: (0..=nt as u32).collect(),
            children: (0..nt as u32).collect(),
        }
    }

    /// The number of input vertices (points `0 … input_points()`).
    #[must_use]
    pub fn input_points(&self) -> usize {
        self.input_points
    }

    /// Number of points.
    #[must_use]
    pub fn len(&self) -> usize {
        self.positions.len()
    }

    /// Whether there are no points.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.positions.is_empty()
    }

    /// Whether refinement added anything.
    #[must_use]
    pub fn is_refined(&self) -> bool {
        !self.refined.is_empty()
    }

    /// Point positions.
    #[must_use]
    pub fn positions(&self) -> &[DVec3] {
        &self.positions
    }

    /// Unit point normals.
    #[must_use]
    pub fn normals(&self) -> &[DVec3] {
        &self.normals
    }

    /// Material of each point.
    #[must_use]
    pub fn materials(&self) -> &[u32] {
        &self.materials
    }

    /// Where each refined point lies on the input (point `input_points + i`).
    #[must_use]
    pub fn refined_points(&self) -> &[RefinedPoint] {
        &self.refined
    }

    /// Shading triangles (point ids, the windings of their input triangles).
    #[must_use]
    pub fn triangles(&self) -> &[[u32; 3]] {
        &self.triangles
    }

    /// The input triangle of each shading triangle.
    #[must_use]
    pub fn parents(&self) -> &[u32] {
        &self.parents
    }

    /// The offset origin for rays leaving point `p` towards `+n` (the
    /// visibility precomputation's origins; the input vertices' are those of
    /// [`Geometry::vertex_ray_origin`]).
    #[must_use]
    pub fn ray_origin(&self, p: usize) -> DVec3 {
        offset_ray_origin(self.positions[p], self.normals[p], self.extents[p], self.normals[p])
    }

    /// The offset origin for a ray leaving point `p` in direction `dir`.
    #[must_use]
    pub fn ray_origin_towards(&self, p: usize, dir: DVec3) -> DVec3 {
        offset_ray_origin(self.positions[p], self.normals[p], self.extents[p], dir)
    }

    /// The ray origins of every point.
    #[must_use]
    pub fn ray_origins(&self) -> Vec<DVec3> {
        (0..self.len()).map(|p| self.ray_origin(p)).collect()
    }

    /// The shading triangle containing the point at `(b1, b2)` of input
    /// triangle `triangle`, and its barycentrics there. Unrefined triangles
    /// return their hit unchanged.
    #[must_use]
    pub fn locate(&self, triangle: u32, b: [f64; 2]) -> (u32, [f64; 2]) {
        let kids = &self.children[self.first[triangle as usize] as usize..self.first[triangle as usize + 1] as usize];
        if let [only] = kids {
            return (*only, b);
        }
        let mut best = (kids[0], [0.0; 2], f64::NEG_INFINITY);
        for &c in kids {
            let [p0, p1, p2] = self.corners[c as usize];
            // Solve b = p0 + u (p1 − p0) + v (p2 − p0) in the parent's 2-D barycentric plane.
            let (e1, e2, d) =
                ([p1[0] - p0[0], p1[1] - p0[1]], [p2[0] - p0[0], p2[1] - p0[1]], [b[0] - p0[0], b[1] - p0[1]]);
            let det = e1[0] * e2[1] - e1[1] * e2[0];
            if det == 0.0 {
                continue;
            }
            let u = (d[0] * e2[1] - d[1] * e2[0]) / det;
            let v = (e1[0] * d[1] - e1[1] * d[0]) / det;
            let inside = u.min(v).min(1.0 - u - v);
            if inside >= -LOCATE_SLACK {
                return (c, [u, v]);
            }
            if inside > best.2 {
                best = (c, [u, v], inside);
            }
        }
        (best.0, best.1)
    }

    /// What refinement added, for storage: the refined points and every
    /// shading triangle (see [`Self::from_parts`]).
    #[must_use]
    pub fn parts(&self) -> ShadingParts {
        let n = self.input_points;
        ShadingParts {
            positions: self.positions[n..].to_vec(),
            normals: self.normals[n..].to_vec(),
            materials: self.materials[n..].to_vec(),
            extents: self.extents[n..].to_vec(),
            refined: self.refined.clone(),
            triangles: self.triangles.clone(),
            parents: self.parents.clone(),
            corners: self.corners.clone(),
        }
    }

    /// A refined mesh of `geometry` from stored parts, checked.
    ///
    /// # Errors
    /// Inconsistent lengths, indices out of range, non-finite values.
    pub fn from_parts(geometry: &Geometry, parts: ShadingParts) -> Result<Self, String> {
        let base = Self::identity(geometry);
        let m = parts.refined.len();
        if [parts.positions.len(), parts.normals.len(), parts.materials.len(), parts.extents.len()] != [m; 4] {
            return Err(format!("{m} refined points with inconsistent attribute counts"));
        }
        let nt = parts.triangles.len();
        if parts.parents.len() != nt || parts.corners.len() != nt {
            return Err(format!("{nt} triangles with inconsistent parent or corner counts"));
        }
        let points = base.input_points + m;
        let inputs = geometry.triangles().len();
        if let Some(t) = parts.triangles.iter().position(|t| t.iter().any(|&v| v as usize >= points)) {
            return Err(format!("triangle {t} refers to a point beyond the {points} points"));
        }
        if parts.parents.iter().chain(parts.refined.iter().map(|r| &r.triangle)).any(|&p| p as usize >= inputs) {
            return Err(format!("a parent triangle beyond the {inputs} input triangles"));
        }
        let finite = |v: &DVec3| v.is_finite();
        if !parts.positions.iter().all(finite)
            || !parts.normals.iter().all(finite)
            || !parts.extents.iter().all(|e| e.is_finite())
            || !parts.corners.iter().flatten().flatten().all(|c| c.is_finite())
            || parts.materials.iter().any(|&mat| mat as usize >= geometry.material_count())
        {
            return Err("a refined point or corner is not finite, or has an unknown material".into());
        }
        let mut mesh = Self {
            positions: [base.positions, parts.positions].concat(),
            normals: [base.normals, parts.normals].concat(),
            materials: [base.materials, parts.materials].concat(),
            extents: [base.extents, parts.extents].concat(),
            refined: parts.refined,
            triangles: parts.triangles,
            parents: parts.parents,
            corners: parts.corners,
            ..base
        };
        mesh.rebuild_children();
        if (0..inputs).any(|t| mesh.first[t] == mesh.first[t + 1]) {
            return Err("an input triangle has no shading triangle".into());
        }
        Ok(mesh)
    }

    /// Rebuilds the per-parent lists of shading triangles.
    fn rebuild_children(&mut self) {
        let nt = self.first.len() - 1;
        let mut count = vec![0u32; nt];
        for &p in &self.parents {
            count[p as usize] += 1;
        }
        self.first = std::iter::once(0)
            .chain(count.iter().scan(0u32, |acc, c| {
                *acc += c;
                Some(*acc)
            }))
            .collect();
        let mut fill = self.first[..nt].to_vec();
        self.children = vec![0; self.triangles.len()];
        for (t, &p) in self.parents.iter().enumerate() {
            self.children[fill[p as usize] as usize] = t as u32;
            fill[p as usize] += 1;
        }
    }

    /// The unique edges of the shading triangles, as `(low, high)` point ids
    /// in increasing order.
    #[must_use]
    pub fn edges(&self) -> Vec<(u32, u32)> {
        let mut e: Vec<(u32, u32)> = self
            .triangles
            .iter()
            .flat_map(|t| [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])])
            .map(|(a, b)| (a.min(b), a.max(b)))
            .collect();
        e.sort_unstable();
        e.dedup();
        e
    }

    /// Bisects, by longest-edge propagation (module docs), every triangle of
    /// `marked` (shading triangle ids, in the order given) that is still
    /// whole, stopping before the mesh would exceed `max_points`. Returns the
    /// refined mesh and how many of `marked` were refined.
    #[must_use]
    pub fn refine(&self, geometry: &Geometry, marked: &[u32], max_points: usize) -> (Self, usize) {
        let mut r = Refiner::new(self, geometry);
        let mut done = 0;
        for &t in marked {
            if r.mesh.len() >= max_points {
                break;
            }
            if r.alive[t as usize] {
                r.refine_triangle(t, max_points);
                done += usize::from(!r.alive[t as usize]);
            }
        }
        (r.finish(), done)
    }
}

/// A shading mesh being refined.
struct Refiner<'a> {
    geometry: &'a Geometry,
    mesh: ShadingMesh,
    alive: Vec<bool>,
    /// Triangles on each edge `(low, high)`.
    on_edge: HashMap<(u32, u32), Vec<u32>>,
}

fn key(a: u32, b: u32) -> (u32, u32) {
    (a.min(b), a.max(b))
}

impl<'a> Refiner<'a> {
    fn new(mesh: &ShadingMesh, geometry: &'a Geometry) -> Self {
        let mut on_edge: HashMap<(u32, u32), Vec<u32>> = HashMap::new();
        for (t, tri) in mesh.triangles.iter().enumerate() {
            for i in 0..3 {
                on_edge.entry(key(tri[i], tri[(i + 1) % 3])).or_default().push(t as u32);
            }
        }
        Self { geometry, alive: vec![true; mesh.triangles.len()], mesh: mesh.clone(), on_edge }
    }

    /// `(squared length, low id, high id)`: a total order on edges.
    fn edge_rank(&self, a: u32, b: u32) -> (f64, u32, u32) {
        let p = &self.mesh.positions;
        let (lo, hi) = key(a, b);
        (p[a as usize].distance_squared(p[b as usize]), lo, hi)
    }

    /// The corner index `i` of `t`'s longest edge `(t[i], t[i+1])`.
    fn longest(&self, t: u32) -> usize {
        let tri = self.mesh.triangles[t as usize];
        (0..3)
            .max_by(|&i, &j| {
                let a = self.edge_rank(tri[i], tri[(i + 1) % 3]);
                let b = self.edge_rank(tri[j], tri[(j + 1) % 3]);
                a.partial_cmp(&b).expect("finite lengths")
            })
            .expect("three edges")
    }

    fn longest_edge(&self, t: u32) -> (u32, u32) {
        let tri = self.mesh.triangles[t as usize];
        let i = self.longest(t);
        key(tri[i], tri[(i + 1) % 3])
    }

    /// Longest-edge propagation from `t` until `t` itself is bisected.
    fn refine_triangle(&mut self, t: u32, max_points: usize) {
        while self.alive[t as usize] && self.mesh.len() < max_points {
            let mut cur = t;
            loop {
                let e = self.longest_edge(cur);
                let next = self.on_edge[&e].iter().copied().find(|&n| n != cur && self.longest_edge(n) != e);
                match next {
                    Some(n) => cur = n,
                    None => {
                        self.bisect(e);
                        break;
                    }
                }
            }
        }
    }

    /// Bisects every triangle on edge `e` at its midpoint.
    fn bisect(&mut self, e: (u32, u32)) {
        let tris = self.on_edge.remove(&e).expect("edge in the map");
        let m = self.new_point(e, tris[0]);
        for t in tris {
            let tri = self.mesh.triangles[t as usize];
            let i = (0..3).find(|&i| key(tri[i], tri[(i + 1) % 3]) == e).expect("triangle on its edge");
            let (a, b, c) = (tri[i], tri[(i + 1) % 3], tri[(i + 2) % 3]);
            let [ca, cb, cc] = [i, (i + 1) % 3, (i + 2) % 3].map(|k| self.mesh.corners[t as usize][k]);
            let cm = [0.5 * (ca[0] + cb[0]), 0.5 * (ca[1] + cb[1])];
            for (x, y) in [(b, c), (c, a)] {
                self.detach(key(x, y), t);
            }
            self.alive[t as usize] = false;
            let parent = self.mesh.parents[t as usize];
            for (tri, corners) in [([a, m, c], [ca, cm, cc]), ([m, b, c], [cm, cb, cc])] {
                let id = self.mesh.triangles.len() as u32;
                self.mesh.triangles.push(tri);
                self.mesh.parents.push(parent);
                self.mesh.corners.push(corners);
                self.alive.push(true);
                for k in 0..3 {
                    self.on_edge.entry(key(tri[k], tri[(k + 1) % 3])).or_default().push(id);
                }
            }
        }
    }

    fn detach(&mut self, e: (u32, u32), t: u32) {
        if let Some(v) = self.on_edge.get_mut(&e) {
            v.retain(|&x| x != t);
        }
    }

    /// The midpoint of `e`, on the input triangle of shading triangle `t`.
    fn new_point(&mut self, e: (u32, u32), t: u32) -> u32 {
        let mesh = &self.mesh;
        let tri = mesh.triangles[t as usize];
        let i = (0..3).find(|&i| key(tri[i], tri[(i + 1) % 3]) == e).expect("triangle on its edge");
        let [ca, cb] = [i, (i + 1) % 3].map(|k| mesh.corners[t as usize][k]);
        let b = [0.5 * (ca[0] + cb[0]), 0.5 * (ca[1] + cb[1])];
        let parent = mesh.parents[t as usize];
        let g = self.geometry;
        let [v0, v1, v2] = g.triangles()[parent as usize].map(|v| v as usize);
        let (w0, w1, w2) = (1.0 - b[0] - b[1], b[0], b[1]);
        let n = g.normals();
        let normal = (n[v0] * w0 + n[v1] * w1 + n[v2] * w2).try_normalize().unwrap_or(n[v0]);
        let position = 0.5 * (mesh.positions[e.0 as usize] + mesh.positions[e.1 as usize]);
        let id = mesh.positions.len() as u32;
        let extent = g.triangle_extent(parent as usize);
        let material = g.vertex_materials()[v0];
        let m = &mut self.mesh;
        m.positions.push(position);
        m.normals.push(normal);
        m.materials.push(material);
        m.extents.push(extent);
        m.refined.push(RefinedPoint { triangle: parent, barycentric: b });
        id
    }

    /// Drops the bisected triangles and rebuilds the per-parent lists.
    fn finish(self) -> ShadingMesh {
        let Self { mut mesh, alive, .. } = self;
        let keep: Vec<usize> = (0..alive.len()).filter(|&t| alive[t]).collect();
        mesh.triangles = keep.iter().map(|&t| mesh.triangles[t]).collect();
        mesh.corners = keep.iter().map(|&t| mesh.corners[t]).collect();
        mesh.parents = keep.iter().map(|&t| mesh.parents[t]).collect();
        mesh.rebuild_children();
        mesh
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::geometry::TriangleMesh;
    use polylight_math::rng::Pcg32;

    /// A closed octahedron with outward windings, and a flat 4 × 4 grid.
    fn octahedron() -> Geometry {
        let p = vec![DVec3::X, -DVec3::X, DVec3::Y, -DVec3::Y, DVec3::Z, -DVec3::Z];
        let t = vec![[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4], [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]];
        Geometry::new(&[(TriangleMesh::new(p, None, t).unwrap(), 0)], 1).unwrap()
    }

    fn edge_use(m: &ShadingMesh) -> HashMap<(u32, u32), usize> {
        let mut use_ = HashMap::new();
        for t in m.triangles() {
            for i in 0..3 {
                *use_.entry(key(t[i], t[(i + 1) % 3])).or_default() += 1;
            }
        }
        use_
    }

    /// Refining random triangles of a closed mesh keeps it closed (every
    /// edge on exactly two triangles), conforming (no point on the inside of
    /// another triangle's edge — checked by brute force), on the surface
    /// (area kept, every point on its input triangle), with windings kept.
    #[test]
    fn refinement_keeps_a_closed_mesh_closed_and_conforming() {
        let g = octahedron();
        let mut mesh = ShadingMesh::identity(&g);
        let mut rng = Pcg32::new(3, 1);
        for _ in 0..6 {
            let marked: Vec<u32> = (0..mesh.triangles().len() as u32).filter(|_| rng.next_f64() < 0.3).collect();
            let (m, _) = mesh.refine(&g, &marked, usize::MAX);
            mesh = m;
        }
        assert!(mesh.len() > 40, "{}", mesh.len());
        assert!(edge_use(&mesh).values().all(|&n| n == 2), "closed");
        let area = |tris: &[[u32; 3]], p: &[DVec3]| -> f64 {
            tris.iter()
                .map(|t| {
                    0.5 * (p[t[1] as usize] - p[t[0] as usize]).cross(p[t[2] as usize] - p[t[0] as usize]).length()
                })
                .sum()
        };
        let a0 = area(g.triangles(), g.positions());
        assert!((area(mesh.triangles(), mesh.positions()) - a0).abs() < 1e-12 * a0);
        let p = mesh.positions();
        for (t, tri) in mesh.triangles().iter().enumerate() {
            let parent = g.triangles()[mesh.parents()[t] as usize];
            let n_parent = (g.positions()[parent[1] as usize] - g.positions()[parent[0] as usize])
                .cross(g.positions()[parent[2] as usize] - g.positions()[parent[0] as usize]);
            let n = (p[tri[1] as usize] - p[tri[0] as usize]).cross(p[tri[2] as usize] - p[tri[0] as usize]);
            assert!(n.dot(n_parent) > 0.0, "winding of triangle {t}");
            for &v in tri {
                let d = (p[v as usize] - g.positions()[parent[0] as usize]).dot(n_parent.normalize());
                assert!(d.abs() < 1e-12, "point {v} off its input triangle");
            }
        }
        for &(a, b) in &mesh.edges() {
            let (pa, pb) = (p[a as usize], p[b as usize]);
            for (v, &q) in p.iter().enumerate() {
                if v as u32 == a || v as u32 == b {
                    continue;
                }
                let t = (q - pa).dot(pb - pa) / (pb - pa).length_squared();
                let off = (pa + t * (pb - pa)).distance(q);
                assert!(!(t > 1e-9 && t < 1.0 - 1e-9 && off < 1e-12), "T-junction: point {v} on edge {a}-{b}");
            }
        }
        // Refined normals are the interpolated (Phong) normal: unit, between the corners'.
        for n in mesh.normals() {
            assert!((n.length() - 1.0).abs() < 1e-12);
        }
    }

    /// Locating random points of each input triangle finds a shading
    /// triangle whose barycentrics reproduce the point, on refined and
    /// unrefined triangles alike.
    #[test]
    fn hits_are_located_in_their_shading_triangle() {
        let g = octahedron();
        let (mesh, n) = ShadingMesh::identity(&g).refine(&g, &[0, 5], usize::MAX);
        assert_eq!(n, 2);
        let (mesh, _) = mesh.refine(&g, &(0..4).collect::<Vec<_>>(), usize::MAX);
        let mut rng = Pcg32::new(8, 8);
        for t in 0..8u32 {
            let tri = g.triangles()[t as usize].map(|v| g.positions()[v as usize]);
            for _ in 0..200 {
                let (mut b1, mut b2) = (rng.next_f64(), rng.next_f64());
                if b1 + b2 > 1.0 {
                    (b1, b2) = (1.0 - b1, 1.0 - b2);
                }
                let x = tri[0] * (1.0 - b1 - b2) + tri[1] * b1 + tri[2] * b2;
                let (c, [u, v]) = mesh.locate(t, [b1, b2]);
                assert_eq!(mesh.parents()[c as usize], t);
                assert!(u >= -LOCATE_SLACK && v >= -LOCATE_SLACK && u + v <= 1.0 + LOCATE_SLACK);
                let s = mesh.triangles()[c as usize].map(|p| mesh.positions()[p as usize]);
                let y = s[0] * (1.0 - u - v) + s[1] * u + s[2] * v;
                assert!(x.distance(y) < 1e-12, "triangle {t}: {x} vs {y}");
            }
        }
    }

    /// Parts round-trip, and bad parts are errors.
    #[test]
    fn parts_round_trip() {
        let g = octahedron();
        let (m, _) = ShadingMesh::identity(&g).refine(&g, &[1, 2, 7], usize::MAX);
        assert_eq!(ShadingMesh::from_parts(&g, m.parts()).unwrap(), m);
        let mut bad = m.parts();
        bad.triangles[0][1] = 999;
        assert!(ShadingMesh::from_parts(&g, bad).unwrap_err().contains("beyond"));
        let mut bad = m.parts();
        bad.parents[0] = 8;
        assert!(ShadingMesh::from_parts(&g, bad).is_err());
        let mut bad = m.parts();
        bad.normals[0].x = f64::NAN;
        assert!(ShadingMesh::from_parts(&g, bad).is_err());
    }

    /// The point budget is respected, and refining nothing changes nothing.
    #[test]
    fn budget_and_identity() {
        let g = octahedron();
        let id = ShadingMesh::identity(&g);
        assert_eq!(id.refine(&g, &[], usize::MAX).0, id);
        let all: Vec<u32> = (0..8).collect();
        let (m, _) = id.refine(&g, &all, 8);
        assert!(m.len() <= 8, "{}", m.len());
        assert_eq!(edge_use(&m).values().filter(|&&n| n != 2).count(), 0);
    }
}
