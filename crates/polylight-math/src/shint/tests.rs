//! Each test compares two independent computations of the same integral.

use super::axial::{axial_moments, zonal_integrals_axial};
use super::*;
use crate::cubemap;
use crate::quadrature::{gauss_legendre, legendre_polynomials};
use crate::rng::Pcg32;
use crate::sh::{ShEvaluator, rotate_z};
use crate::sphere::SphericalPolygon;
use glam::{DMat3, DVec3};
use std::f64::consts::PI;

/// Required agreement of the analytic integrals with quadrature, n = 1 … 16.
const QUADRATURE_AGREEMENT: f64 = 1e-10;

/// Gauss–Legendre points per direction of each collapsed-square sub-triangle.
const QUAD_NODES: usize = 20;

/// Triangles are subdivided by arc midpoints until their longest edge is
/// below this arc (radians), so every piece is small and its integrand smooth.
/// With 20 nodes, 0.3 rad reproduces band-15 integrals to ~1e-14 (checked by
/// halving both moves the reference by < 1e-13: `quadrature_reference_is_converged`).
const QUAD_MAX_ARC: f64 = 0.3;

/// High-order quadrature of `∫_P g(x) dx`: fan-triangulate, subdivide each
/// spherical triangle by arc midpoints, then integrate each piece over its
/// flat triangle `q(u,v) = A + u(B−A) + v(C−A)` with `dω = |q·N| / |q|³ du dv`
/// (the solid angle of a planar element), on a Duffy-collapsed GL grid.
/// Entirely independent of the edge-based analytic formulas.
fn quadrature<F: FnMut(DVec3, f64)>(p: &SphericalPolygon, f: F) {
    quadrature_with(p, QUAD_NODES, QUAD_MAX_ARC, f)
}

fn quadrature_with<F: FnMut(DVec3, f64)>(p: &SphericalPolygon, nodes: usize, max_arc: f64, mut f: F) {
    let (x, w) = gauss_legendre(nodes);
    let v = p.vertices();
    let mut tris = Vec::new();
    for k in 1..v.len() - 1 {
        tris.push([v[0], v[k], v[k + 1]]);
    }
    let mut done = Vec::new();
    while let Some([a, b, c]) = tris.pop() {
        let longest =
            [(a, b), (b, c), (c, a)].iter().map(|(p, q)| crate::robust::angle_between(*p, *q)).fold(0.0, f64::max);
        if longest <= max_arc {
            done.push([a, b, c]);
            continue;
        }
        let (ab, bc, ca) = ((a + b).normalize(), (b + c).normalize(), (c + a).normalize());
        tris.extend([[a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca]]);
    }
    for [a, b, c] in done {
        let (e1, e2) = (b - a, c - a);
        let n = e1.cross(e2);
        for i in 0..nodes {
            let s = 0.5 * (x[i] + 1.0);
            for j in 0..nodes {
                let t = 0.5 * (x[j] + 1.0);
                let (u, vv) = (s * (1.0 - t), s * t);
                let q = a + u * e1 + vv * e2;
                let r = q.length();
                let weight = 0.25 * w[i] * w[j] * s * q.dot(n).abs() / (r * r * r);
                f(q / r, weight);
            }
        }
    }
}

fn quadrature_sh(p: &SphericalPolygon, order: usize) -> Vec<f64> {
    let e = ShEvaluator::new(order);
    let mut acc = vec![0.0; order * order];
    let mut y = vec![0.0; order * order];
    let mut scratch = vec![0.0; order * (order + 1) / 2];
    quadrature(p, |d, w| {
        e.eval(d, &mut y, &mut scratch);
        for k in 0..acc.len() {
            acc[k] += w * y[k];
        }
    });
    acc
}

fn random_unit(rng: &mut Pcg32) -> DVec3 {
    let z = 2.0 * rng.next_f64() - 1.0;
    let phi = 2.0 * PI * rng.next_f64();
    let s = (1.0 - z * z).sqrt();
    DVec3::new(s * phi.cos(), s * phi.sin(), z)
}

/// A random convex polygon: `m` points on a circle of angular radius
/// `radius` around `center`, at sorted random azimuths (CCW-outside), with
/// the circle optionally squashed to make near-degenerate edges.
fn random_polygon(rng: &mut Pcg32, center: DVec3, radius: f64, m: usize, squash: f64) -> SphericalPolygon {
    let frame = crate::frame::Frame::from_normal(center);
    let mut az: Vec<f64> = (0..m).map(|_| 2.0 * PI * rng.next_f64()).collect();
    az.sort_by(f64::total_cmp);
    let pts: Vec<DVec3> = az
        .iter()
        .map(|a| {
            let (s, c) = a.sin_cos();
            let r = radius.tan();
            frame.to_world(DVec3::new(r * c, r * s * squash, 1.0)).normalize()
        })
        .collect();
    SphericalPolygon::from_clipped(&pts).expect("random polygon has area")
}

/// The hard families: tiny, straddling the horizon, with near-degenerate
/// edges, close to a hemisphere, and generic.
fn test_polygons() -> Vec<(String, SphericalPolygon)> {
    let mut rng = Pcg32::new(2024, 5);
    let mut out = Vec::new();
    for i in 0..12 {
        let c = random_unit(&mut rng);
        let m = 3 + (i % 6);
        let r = 0.2 + 1.0 * rng.next_f64();
        out.push((format!("generic#{i}"), random_polygon(&mut rng, c, r, m, 1.0)));
    }
    for i in 0..4 {
        let c = random_unit(&mut rng);
        let r = 1e-4 * (1.0 + 10.0 * rng.next_f64());
        out.push((format!("tiny#{i}"), random_polygon(&mut rng, c, r, 3 + i, 1.0)));
    }
    for i in 0..4 {
        let c = DVec3::new(rng.next_f64() - 0.5, rng.next_f64() - 0.5, 0.05 * (rng.next_f64() - 0.5)).normalize();
        out.push((format!("horizon#{i}"), random_polygon(&mut rng, c, 0.6, 4 + i, 1.0)));
    }
    for i in 0..4 {
        let c = random_unit(&mut rng);
        out.push((format!("sliver#{i}"), random_polygon(&mut rng, c, 0.7, 5, 1e-3)));
    }
    for i in 0..3 {
        let c = random_unit(&mut rng);
        out.push((format!("near-hemisphere#{i}"), random_polygon(&mut rng, c, PI / 2.0 - 0.02, 6 + i, 1.0)));
    }
    // Near-degenerate edge: two vertices 1e-7 rad apart.
    let base = [
        DVec3::new(-0.5, -0.4, 1.0),
        DVec3::new(0.5, -0.4, 1.0),
        DVec3::new(0.5, -0.4 + 1e-7, 1.0),
        DVec3::new(0.0, 0.6, 1.0),
    ];
    out.push(("short-edge".into(), SphericalPolygon::from_clipped(&base).unwrap()));
    out
}

#[test]
fn wang_matches_quadrature_for_all_families_and_orders() {
    let polys = test_polygons();
    for (name, p) in &polys {
        let reference = quadrature_sh(p, 16);
        for order in 1..=16 {
            let got = integrate_sh(p, order);
            let err = got.iter().zip(&reference).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
            assert!(err < QUADRATURE_AGREEMENT, "{name}, n={order}: max abs error {err:e}");
        }
    }
}

#[test]
fn wang_zonal_matches_axial_moments() {
    let order = 16;
    let mut rng = Pcg32::new(99, 2);
    for (name, p) in test_polygons() {
        let mut g = PolygonGeometry::default();
        g.set(p.vertices());
        for _ in 0..4 {
            let w = random_unit(&mut rng);
            let (mut a, mut b) = (vec![0.0; order], vec![0.0; order]);
            g.zonal_integrals(w, order, &mut a);
            zonal_integrals_axial(&g, w, order, &mut b);
            // The monomial route amplifies rounding by Σ|p_lk| ≈ 7e4 at l = 15 (`docs/method.md` §3.4).
            for l in 0..order {
                assert!((a[l] - b[l]).abs() < 1e-9, "{name} l={l}: wang {} vs axial {}", a[l], b[l]);
            }
        }
    }
}

/// Axial moments vs direct quadrature of (ω·x)^k — validates the second route itself.
#[test]
fn axial_moments_match_quadrature() {
    let mut rng = Pcg32::new(5, 5);
    let p = random_polygon(&mut rng, DVec3::new(0.3, 0.2, 0.9).normalize(), 0.8, 5, 1.0);
    let w = DVec3::new(0.2, -0.5, 0.7).normalize();
    let mut g = PolygonGeometry::default();
    g.set(p.vertices());
    let mut m = vec![0.0; 11];
    axial_moments(&g, w, 10, &mut m);
    let mut q = [0.0; 11];
    quadrature(&p, |d, wt| {
        let t = w.dot(d);
        for k in 0..11 {
            q[k] += wt * t.powi(k as i32);
        }
    });
    for k in 0..11 {
        assert!((m[k] - q[k]).abs() < 1e-12, "k={k}: {} vs {}", m[k], q[k]);
    }
}

/// Zonal integrals vs quadrature of P_l(ω·x), including axes nearly parallel
/// to an edge normal (a² + b² ≈ 0: `ω·x` nearly vanishes along the whole arc).
#[test]
fn zonal_integrals_match_quadrature_even_for_axes_along_edge_normals() {
    let order = 24;
    let mut rng = Pcg32::new(8, 8);
    let p = random_polygon(&mut rng, DVec3::new(0.1, 0.9, 0.3).normalize(), 0.5, 5, 1.0);
    let mut g = PolygonGeometry::default();
    g.set(p.vertices());
    let edge_normal = g.edges[0].geometry.normal;
    for w in [random_unit(&mut rng), (edge_normal + DVec3::new(1e-4, -2e-4, 1e-4)).normalize(), edge_normal] {
        let mut s = vec![0.0; order];
        g.zonal_integrals(w, order, &mut s);
        let mut q = vec![0.0; order];
        let mut pl = vec![0.0; order];
        quadrature(&p, |d, wt| {
            legendre_polynomials(w.dot(d), &mut pl);
            for l in 0..order {
                q[l] += wt * pl[l];
            }
        });
        for l in 0..order {
            assert!((s[l] - q[l]).abs() < 1e-12, "l={l}: {} vs {}", s[l], q[l]);
        }
    }
}

/// The six cube faces tile the sphere, so their integrals sum to
/// ∫_{S²} Y_k = √(4π) δ_{k0}.
#[test]
fn cube_faces_sum_to_the_sphere_integral() {
    let order = 16;
    let mut total = vec![0.0; order * order];
    for f in 0..6 {
        for (t, x) in total.iter_mut().zip(integrate_sh(&cubemap::face_polygon(f), order)) {
            *t += x;
        }
    }
    assert!((total[0] - (4.0 * PI).sqrt()).abs() < 1e-13);
    for (k, t) in total.iter().enumerate().skip(1) {
        assert!(t.abs() < 1e-13, "k={k}: {t:e}");
    }
    // And the +Z face alone equals its quadrature.
    let pz = cubemap::face_polygon(5);
    let q = quadrature_sh(&pz, order);
    for (a, b) in integrate_sh(&pz, order).iter().zip(&q) {
        assert!((a - b).abs() < QUADRATURE_AGREEMENT);
    }
}

/// Reversing a polygon's orientation negates S_l for l ≥ 1 and leaves the
/// (angle-sum) S_0 magnitude; with CCW re-orientation the result is unchanged.
#[test]
fn orientation_reversal_negates_higher_bands() {
    let mut rng = Pcg32::new(3, 1);
    let p = random_polygon(&mut rng, DVec3::new(-0.2, 0.4, 0.8).normalize(), 0.6, 5, 1.0);
    let w = random_unit(&mut rng);
    let (mut ccw, mut cw) = (PolygonGeometry::default(), PolygonGeometry::default());
    ccw.set(p.vertices());
    cw.set(&p.reversed_vertices());
    let (mut a, mut b) = (vec![0.0; 12], vec![0.0; 12]);
    ccw.zonal_integrals(w, 12, &mut a);
    cw.zonal_integrals(w, 12, &mut b);
    for l in 0..12 {
        assert!((a[l] + b[l]).abs() < 1e-14, "l={l}: {} vs {}", a[l], b[l]);
    }
    let again = SphericalPolygon::from_clipped(&p.reversed_vertices()).unwrap();
    assert_eq!(integrate_sh(&again, 8), integrate_sh(&p, 8));
}

/// Rotating the polygon about z rotates its SH vector (`docs/method.md` §1.2):
/// coeffs(R_z(α) P) = rotate_z(coeffs(P), α).
#[test]
fn z_rotation_identity() {
    let order = 12;
    let mut rng = Pcg32::new(4, 4);
    let p = random_polygon(&mut rng, DVec3::new(0.5, 0.1, 0.6).normalize(), 0.4, 4, 1.0);
    let alpha = 0.93;
    let r = DMat3::from_rotation_z(alpha);
    let rotated: Vec<DVec3> = p.vertices().iter().map(|v| r * *v).collect();
    let rp = SphericalPolygon::from_clipped(&rotated).unwrap();
    let mut want = vec![0.0; order * order];
    rotate_z(order, &integrate_sh(&p, order), alpha, &mut want);
    for (a, b) in integrate_sh(&rp, order).iter().zip(&want) {
        assert!((a - b).abs() < 1e-13);
    }
}

/// Lambert's formula (`docs/method.md` §3.4): ∫_P cos θ = ½ Σ_e γ_e (u_e·z), and band 1 of the
/// SH vector is √(3/4π) times it.
#[test]
fn band_one_is_lambert_formula() {
    let mut rng = Pcg32::new(6, 6);
    for _ in 0..10 {
        let c = DVec3::new(rng.next_f64() - 0.5, rng.next_f64() - 0.5, 0.5 + rng.next_f64()).normalize();
        let p = random_polygon(&mut rng, c, 0.5, 4, 1.0);
        let v = p.vertices();
        let lambert: f64 = (0..v.len())
            .map(|e| {
                let (a, b) = (v[e], v[(e + 1) % v.len()]);
                0.5 * crate::robust::angle_between(a, b) * a.cross(b).normalize().z
            })
            .sum();
        let sh = integrate_sh(&p, 2);
        let y10 = (3.0 / (4.0 * PI)).sqrt();
        assert!((sh[2] - y10 * lambert).abs() < 1e-14, "{} vs {}", sh[2], y10 * lambert);
    }
}

/// Orthonormality via polygon integrals: integrating Y_j·Y_k over the six
/// cube faces by quadrature gives δ_jk — ties the basis used by quadrature
/// to the one the analytic route reconstructs.
#[test]
fn basis_orthonormal_by_face_quadrature() {
    let order = 6;
    let n2 = order * order;
    let mut gram = vec![0.0; n2 * n2];
    let e = ShEvaluator::new(order);
    let mut y = vec![0.0; n2];
    let mut scratch = vec![0.0; order * (order + 1) / 2];
    for f in 0..6 {
        quadrature(&cubemap::face_polygon(f), |d, w| {
            e.eval(d, &mut y, &mut scratch);
            for a in 0..n2 {
                for b in 0..n2 {
                    gram[a * n2 + b] += w * y[a] * y[b];
                }
            }
        });
    }
    for a in 0..n2 {
        for b in 0..n2 {
            let want = if a == b { 1.0 } else { 0.0 };
            assert!((gram[a * n2 + b] - want).abs() < 1e-12);
        }
    }
}

/// The batched all-lobes recurrence equals the one-axis recurrence.
#[test]
fn batched_lobes_equal_single_axis_recurrence() {
    let order = 20;
    let lobes = &crate::sh::LobeSet::shared().directions()[..2 * order - 1];
    for (name, p) in test_polygons() {
        let mut g = PolygonGeometry::default();
        g.set(p.vertices());
        let nl = lobes.len();
        let mut batched = vec![0.0; order * nl];
        g.zonal_integrals_lobes(lobes, order, &mut ZonalScratch::default(), &mut batched);
        for (i, w) in lobes.iter().enumerate() {
            let mut single = vec![0.0; order];
            g.zonal_integrals(*w, order, &mut single);
            for l in 0..order {
                assert!((batched[l * nl + i] - single[l]).abs() < 1e-15, "{name} lobe {i} l={l}");
            }
        }
    }
}

/// The quadrature reference is converged: halving the sub-triangle size and
/// raising the node count moves it by less than 1e-13 at order 16.
#[test]
fn quadrature_reference_is_converged() {
    let order = 16;
    let e = ShEvaluator::new(order);
    let mut scratch = vec![0.0; order * (order + 1) / 2];
    let mut y = vec![0.0; order * order];
    for (name, p) in test_polygons().iter().step_by(9) {
        let mut run = |nodes: usize, arc: f64| {
            let mut acc = vec![0.0; order * order];
            quadrature_with(p, nodes, arc, |d, w| {
                e.eval(d, &mut y, &mut scratch);
                for k in 0..acc.len() {
                    acc[k] += w * y[k];
                }
            });
            acc
        };
        let (a, b) = (run(QUAD_NODES, QUAD_MAX_ARC), run(QUAD_NODES + 4, QUAD_MAX_ARC / 2.0));
        let d = a.iter().zip(&b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
        assert!(d < 1e-13, "{name}: reference moves by {d:e}");
    }
}

/// Both branches of the order-dependent dispatch agree with the batched form.
#[test]
fn auto_dispatch_equals_batched() {
    let p = &test_polygons()[0].1;
    let mut g = PolygonGeometry::default();
    g.set(p.vertices());
    for order in [1usize, 2, 3, 4, 5, 9] {
        let lobes = &crate::sh::LobeSet::shared().directions()[..2 * order - 1];
        let (mut a, mut b) = (vec![0.0; order * lobes.len()], vec![0.0; order * lobes.len()]);
        g.zonal_integrals_auto(lobes, order, &mut ZonalScratch::default(), &mut a);
        g.zonal_integrals_lobes(lobes, order, &mut ZonalScratch::default(), &mut b);
        for (x, y) in a.iter().zip(&b) {
            assert!((x - y).abs() < 1e-15, "order {order}");
        }
    }
}

/// Accumulating weighted polygons into one set of sums equals the weighted
/// sum of their separate zonal integrals (both dispatch branches, padded and
/// full lane blocks).
#[test]
fn accumulated_weighted_sums_equal_sum_of_separate_integrals() {
    let polys = test_polygons();
    for order in [2usize, 4, 5, 8, 13] {
        let lobes = &crate::sh::LobeSet::shared().directions()[..2 * order - 1];
        let nl = lobes.len();
        let mut acc = ZonalScratch::default();
        acc.begin(order, nl);
        let mut want = vec![0.0; order * nl];
        let mut one = vec![0.0; order * nl];
        let mut g = PolygonGeometry::default();
        for (k, (_, p)) in polys.iter().enumerate().take(7) {
            let w = [0.25, -1.0, 0.6, 1.0, -0.3, 0.9, 0.05][k];
            g.set(p.vertices());
            g.accumulate(lobes, w, &mut acc);
            g.zonal_integrals_auto(lobes, order, &mut ZonalScratch::default(), &mut one);
            for (a, b) in want.iter_mut().zip(&one) {
                *a += w * b;
            }
        }
        let mut got = vec![0.0; order * nl];
        acc.finish(&mut got);
        for (a, b) in got.iter().zip(&want) {
            assert!((a - b).abs() < 1e-13, "order {order}: {a} vs {b}");
        }
    }
}

/// Agreement of the dispatched kernels (AVX2 + FMA where the CPU has them)
/// and their separately rounded instantiation with the one-axis scalar
/// recurrence, relative to `Ω + Σ_e γ_e`: the edge sums add terms of size
/// `γ_e` that cancel down to `S_l` (a tiny polygon has `S_1 ~ Ω ≪ γ_e`).
const KERNEL_AGREEMENT: f64 = 1e-13;

/// Both instantiations of both kernels against `zonal_integrals` (the
/// scalar one-axis recurrence, a separate implementation), for every test
/// polygon at orders covering the small kernel, padded and full lane blocks,
/// and the maximum order.
#[test]
fn fused_and_separate_kernels_equal_scalar_recurrence() {
    if !crate::simd::fused_available() {
        eprintln!(
            "NOTICE: this CPU has no AVX2 + FMA (or POLYLIGHT_PORTABLE is set): the dispatched kernels are the separate ones"
        );
    }
    let mut g = PolygonGeometry::default();
    for (name, p) in test_polygons() {
        g.set(p.vertices());
        let scale = g.solid_angle.abs() + g.edges.iter().map(|e| e.geometry.arc).sum::<f64>();
        for order in [2usize, 3, 4, 5, 8, 16, crate::sh::MAX_ORDER] {
            let lobes = &crate::sh::LobeSet::shared().directions()[..2 * order - 1];
            let nl = lobes.len();
            let (mut fast, mut sep) = (vec![0.0; order * nl], vec![0.0; order * nl]);
            let mut scratch = ZonalScratch::default();
            scratch.begin(order, nl);
            g.accumulate(lobes, 1.0, &mut scratch);
            scratch.finish(&mut fast);
            scratch.begin(order, nl);
            g.accumulate_separate(lobes, 1.0, &mut scratch);
            scratch.finish(&mut sep);
            let mut one = vec![0.0; order];
            for (i, w) in lobes.iter().enumerate() {
                g.zonal_integrals(*w, order, &mut one);
                for l in 0..order {
                    let want = one[l];
                    for got in [fast[l * nl + i], sep[l * nl + i]] {
                        assert!(
                            (got - want).abs() <= KERNEL_AGREEMENT * scale,
                            "{name}, n={order}, l={l}, lobe {i}: {got} vs {want}"
                        );
                    }
                }
            }
        }
    }
}
