//! Boundary refinement (ours, `docs/method.md` §2.4.6): where two
//! 4-neighbour texels of a face disagree,
//! the visibility boundary crosses the segment between their centres; a few
//! bisection rays along that segment locate the crossing to `2^−k` of a
//! texel.
//!
//! The texel-centre samples of a cube map pin a boundary down only to
//! within a texel (7° at `R = 16`): every split line that separates the same
//! centres fits them equally well, so where the tree puts it between them is
//! arbitrary, and it changes from vertex to vertex as the occluder's
//! projection slides over the texel grid — the vertex-to-vertex noise of
//! the visibility. The refinement gives the builder
//!
//! * the traced bisection points as extra samples (their visibility is
//!   known exactly), which the split cost must respect and which narrow the
//!   gap that [`super::bspvt`] centres its lines in, and
//! * one boundary point per refined pair, the midpoint of the final
//!   bracket, which is within `2^−(k+1)` texel of the true crossing (if the
//!   boundary crosses the segment once) — the points the line detector fits,
//!   instead of texel centres half a texel off the boundary.
//!
//! Pairs with an endpoint below the horizon are not refined: their
//! boundary is (usually) the horizon, which is a candidate line known
//! exactly. Bisection points below the horizon are invisible without a ray,
//! like the texels.

use super::Occluder;
use super::cubemap::TexelTable;
use super::edges::BoundaryTexel;
use glam::DVec3;
use polylight_math::cubemap::omega;

/// A traced bisection point: face coordinates, direction, visibility, and
/// the texel (face-local id `j·R + i`) whose half of the segment holds it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExtraSample {
    /// Face x.
    pub x: f64,
    /// Face y.
    pub y: f64,
    /// Unit direction.
    pub dir: DVec3,
    /// Visible (not blocked, above the horizon).
    pub visible: bool,
    /// Face-local id of the nearer texel.
    pub owner: u32,
}

/// The refinement of one face.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FaceRefinement {
    /// Every traced bisection point.
    pub samples: Vec<ExtraSample>,
    /// One boundary point per refined pair (`id` = the first texel of the
    /// pair, `theta` = its Sobel angle, else the second's).
    pub crossings: Vec<BoundaryTexel>,
    /// Rays cast.
    pub rays: u64,
}

/// Refines the boundaries of face `face` (`values`: its `R²` values, binary
/// at `≥ ½`) with `steps` bisection rays per disagreeing pair. `boundary`
/// holds the face's boundary texels with their Sobel angles
/// ([`super::edges::boundary_texels`]).
#[must_use]
pub fn refine_face<O: Occluder + ?Sized>(
    occluder: &O,
    origin: DVec3,
    normal: DVec3,
    face: usize,
    values: &[f32],
    table: &TexelTable,
    boundary: &[BoundaryTexel],
    steps: usize,
) -> FaceRefinement {
    let r = table.resolution();
    let mut out = FaceRefinement::default();
    if steps == 0 {
        return out;
    }
    let mut theta = vec![None; r * r];
    for b in boundary {
        theta[b.id as usize] = b.theta;
    }
    let above = |t: usize| table.dir(face * r * r + t).dot(normal) > 0.0;
    for j in 0..r {
        for i in 0..r {
            let a = j * r + i;
            // Right and upper neighbours: each pair once.
            for b in [(i + 1 < r).then(|| a + 1), (j + 1 < r).then(|| a + r)].into_iter().flatten() {
                let (va, vb) = (values[a] >= 0.5, values[b] >= 0.5);
                if va == vb || !above(a) || !above(b) {
                    continue;
                }
                let (ax, ay) = (table.coord(a % r), table.coord(a / r));
                let (bx, by) = (table.coord(b % r), table.coord(b / r));
                let (mut lo, mut hi) = (0.0f64, 1.0f64);
                for _ in 0..steps {
                    let m = 0.5 * (lo + hi);
                    let (x, y) = (ax + m * (bx - ax), ay + m * (by - ay));
                    let dir = omega(face, x, y).normalize();
                    let visible = dir.dot(normal) > 0.0 && {
                        out.rays += 1;
                        !occluder.occluded(origin, dir)
                    };
                    let owner = if m <= 0.5 { a } else { b } as u32;
                    out.samples.push(ExtraSample { x, y, dir, visible, owner });
                    if visible == va {
                        lo = m;
                    } else {
                        hi = m;
                    }
                }
                let m = 0.5 * (lo + hi);
                out.crossings.push(BoundaryTexel {
                    id: a as u32,
                    x: ax + m * (bx - ax),
                    y: ay + m * (by - ay),
                    theta: theta[a].or(theta[b]),
                });
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::visibility::cubemap::trace_cube_map;
    use crate::visibility::edges::boundary_texels;
    use crate::visibility::testutil::PlanesOccluder;
    use polylight_math::cubemap::FACE_AXES;
    use polylight_math::rng::Pcg32;

    /// Rounding slack on the `2^−(k+1)`-texel bound, in texels: the bracket
    /// ends are computed in f64 from coordinates of order 1.
    const CROSSING_SLACK: f64 = 1e-9;

    fn random_unit(rng: &mut Pcg32) -> DVec3 {
        loop {
            let v = DVec3::new(2.0 * rng.next_f64() - 1.0, 2.0 * rng.next_f64() - 1.0, 2.0 * rng.next_f64() - 1.0);
            if v.length_squared() > 1e-3 && v.length_squared() <= 1.0 {
                return v.normalize();
            }
        }
    }

    /// A half-space occluder `m·d > 0` has the boundary `m·d = 0`, on face
    /// `f` the line `(m·U) x + (m·V) y + m·W = 0`. Every refined crossing
    /// must lie within `2^−(k+1)` texel of where that line crosses the
    /// pair's segment, every refined pair must be one that disagrees, and
    /// every traced sample must have the analytic visibility.
    #[test]
    fn crossings_are_within_half_a_bracket_of_the_analytic_crossing() {
        let r = 16;
        let table = TexelTable::new(r);
        let texel = 2.0 / r as f64;
        let mut rng = Pcg32::from_key(&[12, 3]);
        let mut checked = 0usize;
        for _ in 0..20 {
            let m = random_unit(&mut rng);
            let normal = DVec3::new(0.2 * (rng.next_f64() - 0.5), 0.2 * (rng.next_f64() - 0.5), 1.0).normalize();
            let occ = PlanesOccluder { planes: vec![m] };
            let map = trace_cube_map(&occ, DVec3::ZERO, normal, &table, 1);
            for face in 0..6 {
                let values = map.face(face);
                let boundary = boundary_texels(values, r, |i| table.coord(i));
                let [u, v, w] = FACE_AXES[face];
                let (a, b, c) = (m.dot(u), m.dot(v), m.dot(w));
                for steps in 1..=5 {
                    let out = refine_face(&occ, DVec3::ZERO, normal, face, values, &table, &boundary, steps);
                    assert_eq!(out.samples.len(), steps * out.crossings.len());
                    for s in &out.samples {
                        let truth = s.dir.dot(normal) > 0.0 && m.dot(s.dir) <= 0.0;
                        assert_eq!(s.visible, truth, "sample at ({}, {})", s.x, s.y);
                    }
                    let bound = (0.5f64.powi(steps as i32 + 1) + CROSSING_SLACK) * texel;
                    for x in &out.crossings {
                        let id = x.id as usize;
                        let (ax, ay) = (table.coord(id % r), table.coord(id / r));
                        // Horizontal pair (a, a + 1) or vertical pair (a, a + R).
                        let (exact, got, other) = if x.y == ay {
                            ((-(b * ay + c) / a), x.x, id + 1)
                        } else {
                            assert_eq!(x.x, ax);
                            ((-(a * ax + c) / b), x.y, id + r)
                        };
                        assert!((values[id] >= 0.5) != (values[other] >= 0.5), "face {face}: pair {id}–{other} agrees");
                        assert!(
                            (got - exact).abs() <= bound,
                            "face {face} k={steps}: {got} vs {exact} (bound {bound})"
                        );
                        checked += 1;
                    }
                }
            }
        }
        assert!(checked > 1000, "only {checked} crossings checked");
    }

    /// Pairs with an endpoint below the horizon are left alone, and no
    /// steps means no rays.
    #[test]
    fn no_steps_and_horizon_pairs_cast_no_rays() {
        let r = 8;
        let table = TexelTable::new(r);
        // Nothing blocks: the only boundary is the horizon.
        let occ = PlanesOccluder { planes: vec![DVec3::Z, -DVec3::Z] };
        let normal = DVec3::new(0.3, 0.1, 1.0).normalize();
        let map = trace_cube_map(&occ, DVec3::ZERO, normal, &table, 1);
        for face in 0..6 {
            let values = map.face(face);
            let boundary = boundary_texels(values, r, |i| table.coord(i));
            for steps in [0, 3] {
                let out = refine_face(&occ, DVec3::ZERO, normal, face, values, &table, &boundary, steps);
                assert_eq!(out, FaceRefinement::default(), "face {face}, {steps} steps");
            }
        }
    }
}
