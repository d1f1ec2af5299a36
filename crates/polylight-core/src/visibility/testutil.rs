//! Analytic and brute-force occluders for the visibility tests.

use super::Occluder;
use glam::DVec3;

/// Blocks directions within a spherical cap (independent of the origin): an
/// occluder "at infinity" whose visibility boundary is known in closed form.
#[derive(Debug, Clone)]
pub struct CapOccluder {
    axis: DVec3,
    cos_alpha: f64,
}

impl CapOccluder {
    pub fn new(axis: DVec3, alpha: f64) -> Self {
        Self { axis: axis.normalize(), cos_alpha: alpha.cos() }
    }
    pub fn none() -> Self {
        Self { axis: DVec3::Z, cos_alpha: 2.0 }
    }
}

impl Occluder for CapOccluder {
    fn occluded(&self, _origin: DVec3, dir: DVec3) -> bool {
        dir.normalize().dot(self.axis) > self.cos_alpha
    }
}

/// A brute-force list of triangles (Möller–Trumbore), for small test scenes.
#[derive(Debug, Clone, Default)]
pub struct TriangleSoup {
    pub triangles: Vec<[DVec3; 3]>,
}

impl TriangleSoup {
    /// Adds the planar quad `a, b, c, d` as two triangles.
    pub fn quad(&mut self, a: DVec3, b: DVec3, c: DVec3, d: DVec3) {
        self.triangles.push([a, b, c]);
        self.triangles.push([a, c, d]);
    }

    fn hit(&self, o: DVec3, d: DVec3) -> Option<(f64, usize)> {
        let mut best: Option<(f64, usize)> = None;
        for (k, [p0, p1, p2]) in self.triangles.iter().enumerate() {
            let (e1, e2) = (*p1 - *p0, *p2 - *p0);
            let pv = d.cross(e2);
            let det = e1.dot(pv);
            if det.abs() < 1e-300 {
                continue;
            }
            let inv = 1.0 / det;
            let tv = o - *p0;
            let u = tv.dot(pv) * inv;
            if !(0.0..=1.0).contains(&u) {
                continue;
            }
            let q = tv.cross(e1);
            let v = d.dot(q) * inv;
            if v < 0.0 || u + v > 1.0 {
                continue;
            }
            let t = e2.dot(q) * inv;
            if t > 0.0 && best.is_none_or(|(bt, _)| t < bt) {
                best = Some((t, k));
            }
        }
        best
    }
}

impl Occluder for TriangleSoup {
    fn occluded(&self, origin: DVec3, dir: DVec3) -> bool {
        self.hit(origin, dir).is_some()
    }
    fn first_hit_triangle(&self, origin: DVec3, dir: DVec3) -> Option<[DVec3; 3]> {
        self.hit(origin, dir).map(|(_, k)| self.triangles[k])
    }
}

/// Blocks the directions on the positive side of every given plane through
/// the origin (`p·d > 0` for all `p`), independent of the origin: one plane
/// is a half-space, two a lune. Its visibility boundaries are great circles,
/// straight lines on every cube face, known in closed form.
#[derive(Debug, Clone)]
pub struct PlanesOccluder {
    pub planes: Vec<DVec3>,
}

impl Occluder for PlanesOccluder {
    fn occluded(&self, _origin: DVec3, dir: DVec3) -> bool {
        self.planes.iter().all(|p| p.dot(dir) > 0.0)
    }
}
