//! Exact-mode candidate split lines (ours; `docs/method.md` §2.4.4).
//!
//! Visibility boundaries seen from a vertex `x` are projections of occluder
//! silhouette edges. The edge `(q_a, q_b)` spans the plane through `x` with
//! normal `N = (q_a − x) × (q_b − x)`; on face `f` it is the straight line
//! `a x + b y + c = 0` with `(a, b, c) = (N·U_f, N·V_f, N·W_f)` (`docs/method.md` §2.2), which
//! is normalised to the `(θ, c)` form of eq. 2.
//!
//! Which triangles: the first-hit triangles of the rays through the occluded
//! boundary texels of the face (see [`crate::visibility::Occluder::first_hit_triangle`]).
//! Their edges include the silhouette edges that bound `V` there when the
//! triangles are large compared with a texel; on dense meshes the hit triangle
//! is near, but not always at, the silhouette, and the builder's local
//! re-detection covers the rest. Lines are kept when at least
//! [`MIN_SUPPORT`] boundary texels lie within one texel of them (so only
//! edges that actually bound `V` survive), best supported first.

use super::edges::{BoundaryTexel, FaceLine};
use glam::DVec3;

/// A candidate needs this many boundary texels within one texel of its line.
pub const MIN_SUPPORT: usize = 2;

/// Face lines of the edges of `triangles` as seen from `origin` on face
/// `face` of resolution `r`, filtered and ranked by support among
/// `boundary`, at most `max_candidates`. Deterministic.
#[must_use]
pub fn silhouette_lines(
    face: usize,
    origin: DVec3,
    triangles: &[[DVec3; 3]],
    boundary: &[BoundaryTexel],
    r: usize,
    max_candidates: usize,
) -> Vec<FaceLine> {
    let [u, v, w] = polylight_math::cubemap::FACE_AXES[face];
    let texel = 2.0 / r as f64;
    let mut scored: Vec<(usize, usize, FaceLine)> = Vec::new();
    let mut order = 0usize;
    for tri in triangles {
        for e in 0..3 {
            let (qa, qb) = (tri[e] - origin, tri[(e + 1) % 3] - origin);
            let n = qa.cross(qb);
            let Some(line) = FaceLine::from_abc(n.dot(u), n.dot(v), n.dot(w)) else {
                continue;
            };
            if scored.iter().any(|(_, _, l)| same(l, &line)) {
                continue;
            }
            let support = boundary.iter().filter(|b| line.signed_distance(b.x, b.y).abs() <= texel).count();
            if support >= MIN_SUPPORT {
                scored.push((support, order, line));
                order += 1;
            }
        }
    }
    scored.sort_by(|a, b| b.0.cmp(&a.0).then(a.1.cmp(&b.1)));
    scored.truncate(max_candidates);
    scored.into_iter().map(|(_, _, l)| l).collect()
}

/// Shared edges of adjacent triangles give the same line up to rounding.
fn same(a: &FaceLine, b: &FaceLine) -> bool {
    (a.theta - b.theta).abs() < 1e-12 && (a.c - b.c).abs() < 1e-12
}

#[cfg(test)]
mod tests {
    use super::*;
    use polylight_math::cubemap::{omega, project};

    #[test]
    fn projected_edge_line_passes_through_the_projected_endpoints() {
        let x = DVec3::new(0.1, -0.2, 0.05);
        let (qa, qb) = (DVec3::new(0.5, 0.3, 2.0), DVec3::new(-0.4, 0.6, 1.5));
        let face = 5; // PZ
        let pts: Vec<BoundaryTexel> = (0..11)
            .map(|k| {
                let t = k as f64 / 10.0;
                let (px, py) = project(face, qa + t * (qb - qa) - x).unwrap();
                BoundaryTexel { id: k, x: px, y: py, theta: None }
            })
            .collect();
        let lines = silhouette_lines(face, x, &[[qa, qb, DVec3::new(0.0, -3.0, 1.0)]], &pts, 32, 8);
        assert!(!lines.is_empty());
        let l = lines[0];
        for p in &pts {
            assert!(l.signed_distance(p.x, p.y).abs() < 1e-12, "{l:?} {p:?}");
        }
        // The plane agrees in sign with the line on the face (`docs/method.md` §2.2).
        let n = l.plane(face);
        for (x2, y2) in [(0.3, 0.1), (-0.7, 0.9), (0.9, -0.9)] {
            assert_eq!(l.signed_distance(x2, y2) >= 0.0, n.dot(omega(face, x2, y2)) >= 0.0);
        }
    }
}
