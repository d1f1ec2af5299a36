//! Per-pixel shading against independent computations: direct shading in
//! the sample's own view-aligned frame (flat triangles), vertex-mode shading
//! at the corners, and barycentric interpolation of vertex radiance on a
//! Lambertian (zonal) BRDF.

use super::*;
use crate::methods::sh::{shade_view, shade_view_corners, view_angles};
use polylight_math::rng::Pcg32;
use polylight_math::sh::{index, legendre_index};
use polylight_math::shint::integrate_sh;
use polylight_math::sphere::SphericalPolygon;

/// Per-pixel shading on a flat triangle against direct evaluation in the
/// sample's frame: both are exact up to rounding of O(n²) terms of size
/// ~1, so a few hundred ulps at n = 12.
const DIRECT_TOLERANCE: f64 = 1e-9;

/// The same sums in two orders (blend-first vs per corner): rounding only.
const REORDER_TOLERANCE: f64 = 1e-12;

const ORDER: usize = 12;

fn light() -> Vec<DVec3> {
    vec![DVec3::new(-0.7, 1.1, -0.5), DVec3::new(-0.6, 1.0, 0.8), DVec3::new(0.9, 1.3, 0.6), DVec3::new(0.8, 1.2, -0.7)]
}

/// The light's SH vector seen from `x` in `frame` (horizon-clipped).
fn light_sh(x: DVec3, frame: &Frame) -> Vec<f64> {
    let local: Vec<DVec3> = light().iter().map(|p| frame.to_local(*p - x)).collect();
    let p = SphericalPolygon::from_clipped(&local).unwrap().clip_to_horizon().unwrap();
    integrate_sh(&p, ORDER)
}

/// Random `m ≥ 0` BRDF-like coefficients (triangular layout).
fn random_brdf(rng: &mut Pcg32) -> Vec<[f64; 3]> {
    (0..ORDER * (ORDER + 1) / 2).map(|_| [rng.next_f64(), rng.next_f64() - 0.5, rng.next_f64()]).collect()
}

/// A random point of the triangle (barycentrics `b1, b2`).
fn random_barycentric(rng: &mut Pcg32) -> [f64; 2] {
    let (u, v) = (rng.next_f64(), rng.next_f64());
    if u + v > 1.0 { [1.0 - u, 1.0 - v] } else { [u, v] }
}

fn corners<'a>(view: &SampleView, s: [&'a [f64]; 3]) -> [ViewCorner<'a>; 3] {
    std::array::from_fn(|i| ViewCorner { weight: view.weights[i], azimuth: view.azimuths[i], s: s[i] })
}

/// A flat triangle whose corners carry one light vector (that of the
/// sample's point, in the common frame of the shared normal): the per-pixel
/// view step equals shading the light integrated directly in the sample's
/// view-aligned frame — the frame the BRDF table is defined in — with the
/// coefficients at the sample's θo.
#[test]
fn flat_triangle_equals_direct_shading_in_the_sample_frame() {
    let mut rng = Pcg32::new(31, 7);
    let n = DVec3::new(0.15, 1.0, -0.2).normalize();
    let frame = Frame::from_normal(n);
    // A triangle in the plane through the origin with normal n.
    let positions = [
        frame.to_world(DVec3::new(-0.4, -0.3, 0.0)),
        frame.to_world(DVec3::new(0.5, -0.2, 0.0)),
        frame.to_world(DVec3::new(0.0, 0.45, 0.0)),
    ];
    let normals = [n; 3];
    for _ in 0..40 {
        let b = random_barycentric(&mut rng);
        let eye = DVec3::new(4.0 * rng.next_f64() - 2.0, 0.5 + 2.0 * rng.next_f64(), 4.0 * rng.next_f64() - 2.0);
        let view = sample_view(&positions, &normals, [0, 1, 2], b, eye).expect("the eye is above the plane");
        let x = view.weights.iter().zip(&positions).map(|(w, p)| *w * *p).sum::<DVec3>();
        let s = light_sh(x, &frame);
        let (fa, fb, u) = (random_brdf(&mut rng), random_brdf(&mut rng), rng.next_f64());
        let got = shade_view_corners(ORDER, &corners(&view, [&s, &s, &s]), &fa, &fb, u);
        // Direct: the light in the sample's view-aligned frame, BRDF unrotated.
        let wo = (eye - x).normalize();
        let va = Frame::view_aligned(n, wo);
        assert!((va.to_local(wo).z.acos() - view.theta_o).abs() < 1e-12);
        let ell = light_sh(x, &va);
        let mut want = [0.0; 3];
        for l in 0..ORDER {
            for m in 0..=l {
                let k = index(l, m as i32);
                let t = legendre_index(l, m);
                for c in 0..3 {
                    want[c] += ((1.0 - u) * fa[t][c] + u * fb[t][c]) * ell[k];
                }
            }
        }
        for c in 0..3 {
            assert!((got[c] - want[c]).abs() < DIRECT_TOLERANCE, "b {b:?}: {got:?} vs {want:?}");
        }
    }
}

/// Corners with three different normals, a sample at a corner: exactly the
/// vertex-mode shading of that corner (its own light vector, θo and φo in
/// its fixed frame).
#[test]
fn a_sample_at_a_corner_is_shaded_as_that_vertex() {
    let mut rng = Pcg32::new(5, 11);
    let positions = [DVec3::new(-0.4, 0.0, -0.3), DVec3::new(0.5, 0.1, -0.2), DVec3::new(0.0, -0.05, 0.45)];
    let normals = [
        DVec3::new(0.2, 1.0, 0.1).normalize(),
        DVec3::new(-0.3, 1.0, 0.0).normalize(),
        DVec3::new(0.0, 1.0, 0.35).normalize(),
    ];
    let s: Vec<Vec<f64>> = (0..3).map(|i| light_sh(positions[i], &Frame::from_normal(normals[i]))).collect();
    for _ in 0..20 {
        let eye = DVec3::new(4.0 * rng.next_f64() - 2.0, 0.5 + 2.0 * rng.next_f64(), 4.0 * rng.next_f64() - 2.0);
        let (fa, fb, u) = (random_brdf(&mut rng), random_brdf(&mut rng), rng.next_f64());
        for (i, b) in [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]].into_iter().enumerate() {
            let view = sample_view(&positions, &normals, [0, 1, 2], b, eye).expect("visible");
            let got = shade_view_corners(ORDER, &corners(&view, [&s[0], &s[1], &s[2]]), &fa, &fb, u);
            let wo = (eye - positions[i]).normalize();
            let (theta_o, phi_o) = view_angles(&Frame::from_normal(normals[i]), wo);
            assert!((theta_o - view.theta_o).abs() < REORDER_TOLERANCE);
            let want = shade_view(ORDER, &s[i], &fa, &fb, u, phi_o);
            for c in 0..3 {
                assert!((got[c] - want[c]).abs() < REORDER_TOLERANCE, "corner {i}: {got:?} vs {want:?}");
            }
        }
    }
}

/// A Lambertian BRDF has only `m = 0` coefficients, the same at every θo:
/// the z-rotations and the view angle drop out, and per-pixel shading is
/// the barycentric interpolation of the vertex radiances, whatever the
/// corners' normals (the bound the interpolated normal adds is zero, as
/// long as it faces the eye).
#[test]
fn lambertian_pixel_shading_interpolates_the_vertex_radiance() {
    let mut rng = Pcg32::new(17, 2);
    let positions = [DVec3::new(-0.4, 0.0, -0.3), DVec3::new(0.5, 0.1, -0.2), DVec3::new(0.0, -0.05, 0.45)];
    let normals = [
        DVec3::new(0.3, 1.0, 0.1).normalize(),
        DVec3::new(-0.3, 1.0, -0.2).normalize(),
        DVec3::new(0.0, 1.0, 0.4).normalize(),
    ];
    let s: Vec<Vec<f64>> = (0..3).map(|i| light_sh(positions[i], &Frame::from_normal(normals[i]))).collect();
    let mut zonal = vec![[0.0; 3]; ORDER * (ORDER + 1) / 2];
    for l in 0..ORDER {
        zonal[legendre_index(l, 0)] = [rng.next_f64(), rng.next_f64(), rng.next_f64()];
    }
    for _ in 0..40 {
        let b = random_barycentric(&mut rng);
        let eye = DVec3::new(4.0 * rng.next_f64() - 2.0, 0.5 + 2.0 * rng.next_f64(), 4.0 * rng.next_f64() - 2.0);
        let view = sample_view(&positions, &normals, [0, 1, 2], b, eye).expect("visible");
        let got = shade_view_corners(ORDER, &corners(&view, [&s[0], &s[1], &s[2]]), &zonal, &zonal, 0.5);
        let mut want = [0.0; 3];
        for i in 0..3 {
            let phi = 6.0 * rng.next_f64();
            let v = shade_view(ORDER, &s[i], &zonal, &zonal, 0.0, phi);
            for c in 0..3 {
                want[c] += view.weights[i] * v[c];
            }
        }
        for c in 0..3 {
            assert!((got[c] - want[c]).abs() < REORDER_TOLERANCE, "b {b:?}: {got:?} vs {want:?}");
        }
    }
}

/// A sample whose interpolated normal faces away from the eye has no view
/// (zero radiance, as in the reference).
#[test]
fn back_facing_samples_have_no_view() {
    let positions = [DVec3::new(-0.4, 0.0, -0.3), DVec3::new(0.5, 0.0, -0.2), DVec3::new(0.0, 0.0, 0.45)];
    let normals = [DVec3::Y; 3];
    assert!(sample_view(&positions, &normals, [0, 1, 2], [0.3, 0.3], DVec3::new(0.0, -1.0, 0.0)).is_none());
    assert!(sample_view(&positions, &normals, [0, 1, 2], [0.3, 0.3], DVec3::new(0.0, 1.0, 0.0)).is_some());
}

/// Sums of O(n²) products of magnitude ~1 rounded in different orders (or
/// fused vs separately): a few hundred ulps of the result's scale at n = 24.
const KERNEL_TOLERANCE: f64 = 1e-11;

/// Light vectors, barycentric weights and azimuths of three corners.
type RandomCorners = (Vec<Vec<f64>>, [f64; 3], [(f64, f64); 3]);

/// Random corners.
fn random_corners(rng: &mut Pcg32, order: usize) -> RandomCorners {
    let s = (0..3).map(|_| (0..order * order).map(|_| rng.next_f64() - 0.5).collect()).collect();
    let b = random_barycentric(rng);
    let angles: [f64; 3] = std::array::from_fn(|_| std::f64::consts::TAU * rng.next_f64());
    (s, [1.0 - b[0] - b[1], b[0], b[1]], angles.map(|a| (a.cos(), a.sin())))
}

/// The fused kernel against its definition, at every order (even and odd:
/// the kernel pairs bands): `Σ_i b_i ·` the vertex-mode view step of corner
/// `i` at azimuth `α_i` — a separate implementation (table of multiples,
/// band-major loop, one corner at a time).
#[test]
fn corner_kernel_equals_the_weighted_vertex_view_steps() {
    let mut rng = Pcg32::new(77, 3);
    for order in 1..=polylight_math::sh::MAX_ORDER {
        for _ in 0..8 {
            let (s, w, az) = random_corners(&mut rng, order);
            let tri = order * (order + 1) / 2;
            let table = |rng: &mut Pcg32| -> Vec<[f64; 3]> {
                (0..tri).map(|_| [rng.next_f64(), rng.next_f64() - 0.5, rng.next_f64()]).collect()
            };
            let (fa, fb, u) = (table(&mut rng), table(&mut rng), rng.next_f64());
            let corners: [ViewCorner<'_>; 3] =
                std::array::from_fn(|i| ViewCorner { weight: w[i], azimuth: az[i], s: &s[i] });
            let got = shade_view_corners(order, &corners, &fa, &fb, u);
            let mut want = [0.0; 3];
            for i in 0..3 {
                let r = shade_view(order, &s[i], &fa, &fb, u, az[i].1.atan2(az[i].0));
                for c in 0..3 {
                    want[c] += w[i] * r[c];
                }
            }
            for c in 0..3 {
                assert!((got[c] - want[c]).abs() < KERNEL_TOLERANCE, "order {order}: {got:?} vs {want:?}");
            }
        }
    }
}

/// The kernel as the renderer runs it (inside `simd::dispatch`: fused
/// multiply-adds on AVX2 + FMA machines) against the baseline rounding.
#[test]
fn dispatched_kernel_matches_the_baseline() {
    use polylight_math::simd::{Kernel, Madd, dispatch};
    struct One<'a> {
        order: usize,
        corners: &'a [ViewCorner<'a>; 3],
        fa: &'a [[f64; 3]],
        fb: &'a [[f64; 3]],
        u: f64,
    }
    impl Kernel for One<'_> {
        type Output = [f64; 3];
        #[inline(always)]
        fn run<M: Madd>(self) -> [f64; 3] {
            crate::methods::sh::shade_view_corners_with::<M, 3>(self.order, self.corners, self.fa, self.fb, self.u)
        }
    }
    let mut rng = Pcg32::new(78, 5);
    for order in [1, 2, 4, 7, 8, 16, 24] {
        let (s, w, az) = random_corners(&mut rng, order);
        let brdf = random_brdf(&mut rng);
        let tri = order * (order + 1) / 2;
        let (fa, fb) = if tri <= brdf.len() {
            (brdf[..tri].to_vec(), brdf[..tri].iter().map(|v| v.map(|x| 1.0 - x)).collect())
        } else {
            (vec![[0.5, -0.25, 1.0]; tri], vec![[0.25, 0.5, -1.0]; tri])
        };
        let corners: [ViewCorner<'_>; 3] =
            std::array::from_fn(|i| ViewCorner { weight: w[i], azimuth: az[i], s: &s[i] });
        let fused = dispatch(One { order, corners: &corners, fa: &fa, fb: &fb, u: 0.3 });
        let baseline = shade_view_corners(order, &corners, &fa, &fb, 0.3);
        for c in 0..3 {
            assert!((fused[c] - baseline[c]).abs() < KERNEL_TOLERANCE, "order {order}: {fused:?} vs {baseline:?}");
        }
    }
}

fn hit(triangle: u32, b: [f32; 2], weight: f32) -> SampleHit {
    SampleHit { triangle, barycentric: b, weight }
}

/// Per triangle: one group per triangle hit, in the order of first hits,
/// with the summed weight and the weighted mean of the barycentrics (here
/// against the mean computed directly); a group of one keeps its sample's
/// barycentrics bit for bit; misses are no group. Per sample: every hit its
/// own group, bit for bit.
#[test]
fn samples_are_grouped_by_triangle_at_their_weighted_centroid() {
    let mut rng = Pcg32::new(5, 11);
    let samples: Vec<SampleHit> = (0..16)
        .map(|k| {
            let b = random_barycentric(&mut rng).map(|x| x as f32);
            let w = rng.next_f64() as f32;
            match k % 5 {
                0 => hit(SampleHit::MISS, [0.0; 2], w),
                1 | 3 => hit(7, b, w),
                2 => hit(2, b, w),
                _ => hit(9, b, w),
            }
        })
        .chain(std::iter::once(hit(4, [0.1, 0.3], 0.25)))
        .collect();
    let mut groups = Vec::new();
    let cover = group_samples(&samples, SampleShading::PerTriangle, &mut groups);
    let hit_weight = samples.iter().filter(|s| s.triangle != SampleHit::MISS).fold(0.0f32, |c, s| c + s.weight);
    assert_eq!(cover, hit_weight, "coverage: the weight of the samples that hit");
    assert_eq!(groups.iter().map(|g| g.triangle).collect::<Vec<_>>(), [7, 2, 9, 4]);
    for g in &groups {
        let of: Vec<&SampleHit> = samples.iter().filter(|s| s.triangle == g.triangle).collect();
        let w: f64 = of.iter().map(|s| f64::from(s.weight)).sum();
        let mean =
            [0, 1].map(|i| of.iter().map(|s| f64::from(s.weight) * f64::from(s.barycentric[i])).sum::<f64>() / w);
        assert_eq!(g.n as usize, of.len());
        assert!((g.weight - w).abs() <= REORDER_TOLERANCE, "{} vs {w}", g.weight);
        let c = g.centroid().unwrap();
        assert!((c[0] - mean[0]).abs() <= REORDER_TOLERANCE && (c[1] - mean[1]).abs() <= REORDER_TOLERANCE);
        assert!(c[0] >= 0.0 && c[1] >= 0.0 && c[0] + c[1] <= 1.0, "the centroid is in the triangle: {c:?}");
    }
    assert_eq!(groups[3].centroid(), Some([0.1f32, 0.3f32].map(f64::from)), "a group of one is its sample");

    assert_eq!(group_samples(&samples, SampleShading::PerSample, &mut groups), hit_weight);
    let hits: Vec<&SampleHit> = samples.iter().filter(|s| s.triangle != SampleHit::MISS).collect();
    assert_eq!(groups.len(), hits.len());
    for (g, s) in groups.iter().zip(hits) {
        assert_eq!(
            (g.triangle, g.weight, g.centroid()),
            (s.triangle, f64::from(s.weight), Some(s.barycentric.map(f64::from)))
        );
    }

    // Samples that weigh nothing add nothing.
    group_samples(&[hit(3, [0.2, 0.2], 0.0), hit(3, [0.5, 0.1], 0.0)], SampleShading::PerTriangle, &mut groups);
    assert_eq!(groups.len(), 1);
    assert_eq!(groups[0].centroid(), None);
}
