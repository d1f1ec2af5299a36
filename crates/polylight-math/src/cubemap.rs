//! Cube-map faces in the OpenGL convention, exactly as kiwasaki/bspvt uses
//! them (`docs/method.md` §1.4): a face point `(x, y) ∈ [−1, 1]²` maps to the
//! unnormalised direction `d = x·U_f + y·V_f + W_f`.
//!
//! Every face is left-handed (`U × V = −W`), so a polygon that is CCW in face
//! coordinates is CW-outside on the sphere.

use crate::sphere::SphericalPolygon;
use glam::DVec3;

/// Face ids, in storage order: `0:NX 1:PX 2:NY 3:PY 4:NZ 5:PZ`.
pub const FACE_NAMES: [&str; 6] = ["NX", "PX", "NY", "PY", "NZ", "PZ"];

/// `(U_f, V_f, W_f)` of each face.
pub const FACE_AXES: [[DVec3; 3]; 6] = [
    [DVec3::new(0.0, 0.0, 1.0), DVec3::new(0.0, -1.0, 0.0), DVec3::new(-1.0, 0.0, 0.0)],
    [DVec3::new(0.0, 0.0, -1.0), DVec3::new(0.0, -1.0, 0.0), DVec3::new(1.0, 0.0, 0.0)],
    [DVec3::new(1.0, 0.0, 0.0), DVec3::new(0.0, 0.0, -1.0), DVec3::new(0.0, -1.0, 0.0)],
    [DVec3::new(1.0, 0.0, 0.0), DVec3::new(0.0, 0.0, 1.0), DVec3::new(0.0, 1.0, 0.0)],
    [DVec3::new(-1.0, 0.0, 0.0), DVec3::new(0.0, -1.0, 0.0), DVec3::new(0.0, 0.0, -1.0)],
    [DVec3::new(1.0, 0.0, 0.0), DVec3::new(0.0, -1.0, 0.0), DVec3::new(0.0, 0.0, 1.0)],
];

/// The unnormalised direction of face point `(x, y)` on face `f`.
#[inline]
#[must_use]
pub fn omega(face: usize, x: f64, y: f64) -> DVec3 {
    let [u, v, w] = FACE_AXES[face];
    x * u + y * v + w
}

/// The face point of direction `d` on face `f`, or `None` if `W_f·d ≤ 0`.
#[inline]
#[must_use]
pub fn project(face: usize, d: DVec3) -> Option<(f64, f64)> {
    let [u, v, w] = FACE_AXES[face];
    let wd = w.dot(d);
    (wd > 0.0).then(|| (u.dot(d) / wd, v.dot(d) / wd))
}

/// The face whose frustum contains `d` (largest |component|; ties broken
/// towards the lower face id).
#[must_use]
pub fn face_of(d: DVec3) -> usize {
    let a = d.abs();
    if a.x >= a.y && a.x >= a.z {
        usize::from(d.x > 0.0)
    } else if a.y >= a.z {
        2 + usize::from(d.y > 0.0)
    } else {
        4 + usize::from(d.z > 0.0)
    }
}

/// The four inward normals of face `f`'s frustum,
/// `{W−U, W+U, W−V, W+V}`: a direction belongs to the face iff all four dot
/// products are ≥ 0.
#[must_use]
pub fn frustum_normals(face: usize) -> [DVec3; 4] {
    let [u, v, w] = FACE_AXES[face];
    [w - u, w + u, w - v, w + v]
}

/// Centre coordinate of texel `i` at resolution `r`: `−1 + (2i+1)/r`.
#[inline]
#[must_use]
pub fn texel_center(i: usize, r: usize) -> f64 {
    -1.0 + (2 * i + 1) as f64 / r as f64
}

/// Solid angle of the texel centred at `(x, y)` at resolution `r` by the
/// midpoint rule, `(2/r)² (1 + x² + y²)^{−3/2}` (`docs/method.md` §1.4).
#[inline]
#[must_use]
pub fn texel_solid_angle_midpoint(x: f64, y: f64, r: usize) -> f64 {
    let h = 2.0 / r as f64;
    h * h * (1.0 + x * x + y * y).powf(-1.5)
}

/// Exact solid angle of the face rectangle `[x0, x1] × [y0, y1]`, from the
/// antiderivative `atan(xy / √(1 + x² + y²))` of the gnomonic area element.
#[must_use]
pub fn rect_solid_angle(x0: f64, x1: f64, y0: f64, y1: f64) -> f64 {
    let f = |x: f64, y: f64| (x * y / (1.0 + x * x + y * y).sqrt()).atan();
    f(x1, y1) - f(x0, y1) - f(x1, y0) + f(x0, y0)
}

/// The whole face `f` as a CCW-outside spherical polygon.
#[must_use]
pub fn face_polygon(face: usize) -> SphericalPolygon {
    let corners = [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)].map(|(x, y)| omega(face, x, y));
    SphericalPolygon::from_clipped(&corners).expect("a cube face has solid angle 4π/6")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn face_tables_match_the_spec() {
        // omega(x, y) of each face, written out from the table of `docs/method.md` §1.4.
        let (x, y) = (0.3, -0.7);
        let want = [
            DVec3::new(-1.0, -y, x),
            DVec3::new(1.0, -y, -x),
            DVec3::new(x, -1.0, -y),
            DVec3::new(x, 1.0, y),
            DVec3::new(-x, -y, -1.0),
            DVec3::new(x, -y, 1.0),
        ];
        for f in 0..6 {
            assert_eq!(omega(f, x, y), want[f]);
            let [u, v, w] = FACE_AXES[f];
            assert_eq!(u.cross(v), -w, "face {} is left-handed", FACE_NAMES[f]);
        }
    }

    #[test]
    fn project_inverts_omega_and_face_of_agrees() {
        for f in 0..6 {
            for (x, y) in [(0.0, 0.0), (0.5, -0.25), (-0.9, 0.99)] {
                let d = omega(f, x, y) * 3.7;
                let (px, py) = project(f, d).unwrap();
                assert!((px - x).abs() < 1e-15 && (py - y).abs() < 1e-15);
                assert_eq!(face_of(d), f);
                assert!(frustum_normals(f).iter().all(|n| n.dot(d) >= 0.0));
            }
            assert!(project(f, -FACE_AXES[f][2]).is_none());
        }
    }

    #[test]
    fn texel_solid_angles_sum_to_face_and_match_exact_rectangles() {
        let r = 64;
        let mut mid = 0.0;
        let mut exact = 0.0;
        let h = 2.0 / r as f64;
        for j in 0..r {
            for i in 0..r {
                let (x, y) = (texel_center(i, r), texel_center(j, r));
                mid += texel_solid_angle_midpoint(x, y, r);
                exact += rect_solid_angle(x - h / 2.0, x + h / 2.0, y - h / 2.0, y + h / 2.0);
            }
        }
        let face = 4.0 * std::f64::consts::PI / 6.0;
        assert!((exact - face).abs() < 1e-12);
        assert!((rect_solid_angle(-1.0, 1.0, -1.0, 1.0) - face).abs() < 1e-15);
        // Midpoint rule error is O(h²).
        assert!((mid - face).abs() < 1e-3);
    }
}
