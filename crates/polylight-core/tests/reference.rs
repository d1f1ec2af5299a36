//! The Monte Carlo reference against exact values (`docs/method.md` §3.4, §7):
//! a Lambertian plane under a quad light, with and without a planar
//! occluder, computed independently by polygon clipping and Lambert's edge
//! formula; thread-count determinism; the per-vertex image formation.

use std::sync::Arc;

use glam::DVec3;
use polylight_core::brdf::{Brdf, Lambert};
use polylight_core::progress::NoProgress;
use polylight_core::render::film::{FilmSettings, GatherPlan, PixelFilter, PrimaryHits};
use polylight_core::render::reference::{ReferenceSettings, Visibility, render_per_pixel, render_per_vertex};
use polylight_core::scene::camera::Camera;
use polylight_core::scene::geometry::TriangleMesh;
use polylight_core::scene::light::PolygonLight;
use polylight_core::scene::{Material, Scene};
use polylight_math::robust::angle_between;
use polylight_math::sphere::SphericalPolygon;

/// Accept an estimate within this many of its own standard errors.
const SIGMAS: f64 = 4.0;
/// Absolute slack for pixels whose estimate has zero variance (full umbra or
/// exactly constant integrand): f32 image storage rounds to ~1e-7 relative.
const ABS_SLACK: f64 = 1e-6;

const ALBEDO: [f64; 3] = [0.8, 0.5, 0.2];
const RADIANCE: [f64; 3] = [2.0, 3.0, 5.0];

/// An `n × n`-cell grid in the plane y = 0 over `[-s, s]²`, normal +y.
fn floor(n: usize, s: f64) -> TriangleMesh {
    let mut p = Vec::new();
    for j in 0..=n {
        for i in 0..=n {
            let x = -s + 2.0 * s * i as f64 / n as f64;
            let z = -s + 2.0 * s * j as f64 / n as f64;
            p.push(DVec3::new(x, 0.0, z));
        }
    }
    let mut t = Vec::new();
    let idx = |i: usize, j: usize| (j * (n + 1) + i) as u64;
    for j in 0..n {
        for i in 0..n {
            // (x, z) grid: counter-clockwise seen from +y is (i,j) → (i,j+1) → (i+1,j+1).
            t.push([idx(i, j), idx(i, j + 1), idx(i + 1, j + 1)]);
            t.push([idx(i, j), idx(i + 1, j + 1), idx(i + 1, j)]);
        }
    }
    TriangleMesh::new(p, None, t).unwrap()
}

/// A horizontal square `[-h, h]²` at height `y`, facing down (normal −y).
fn square_facing_down(h: f64, y: f64) -> Vec<DVec3> {
    vec![DVec3::new(-h, y, -h), DVec3::new(h, y, -h), DVec3::new(h, y, h), DVec3::new(-h, y, h)]
}

fn light() -> PolygonLight {
    let v = square_facing_down(0.5, 1.0);
    let l = PolygonLight::new(v, RADIANCE, false).unwrap();
    assert!((l.normal() + DVec3::Y).length() < 1e-15);
    l
}

fn scene(with_occluder: bool, width: usize) -> Scene {
    let camera = Camera::look_at(DVec3::new(0.0, 3.0, 0.0), DVec3::ZERO, DVec3::Z, 60.0, width, width).unwrap();
    let brdf: Arc<dyn Brdf> = Arc::new(Lambert { albedo: ALBEDO });
    let materials = vec![Material { name: "white".into(), brdf }];
    let mut meshes = vec![(floor(8, 2.0), 0)];
    if with_occluder {
        let v = square_facing_down(0.3, 0.5);
        let occ = TriangleMesh::new(v, None, vec![[0, 1, 2], [0, 2, 3]]).unwrap();
        meshes.push((occ, 0));
    }
    Scene::new(camera, materials, meshes, vec![light()]).unwrap()
}

/// `E = ∫_Q max(0, n·ω) dω` for a spherical polygon `Q`: clip to the horizon
/// of `n`, then Lambert's edge formula `½ Σ_e (u_e·n) γ_e` with inward edge
/// normals `u_e` of the CCW-outside polygon (`docs/method.md` §3.4).
fn irradiance_factor(q: &SphericalPolygon, n: DVec3) -> f64 {
    let Some(c) = q.clip(n) else { return 0.0 };
    let v = c.vertices();
    let m = v.len();
    (0..m)
        .map(|e| {
            let (a, b) = (v[e], v[(e + 1) % m]);
            0.5 * a.cross(b).normalize().dot(n) * angle_between(a, b)
        })
        .sum()
}

fn spherical(vertices: &[DVec3], x: DVec3) -> SphericalPolygon {
    let d: Vec<DVec3> = vertices.iter().map(|v| *v - x).collect();
    SphericalPolygon::from_clipped(&d).unwrap()
}

/// Exact `L_o` at a floor point `x` (normal +y): `(ρ/π) L_e E`, with the part
/// of the light hidden by the occluder (if any) removed by splitting the
/// light's spherical polygon along the occluder's edge planes: pieces on the
/// outer side of some edge are visible, the rest is hidden.
fn exact(x: DVec3, occluder: Option<&[DVec3]>) -> [f64; 3] {
    let n = DVec3::Y;
    let lp = spherical(light().vertices(), x);
    let e = match occluder {
        None => irradiance_factor(&lp, n),
        Some(o) => {
            let op = spherical(o, x);
            let ov = op.vertices();
            let mut visible = 0.0;
            let mut rest = Some(lp);
            for k in 0..ov.len() {
                let Some(r) = rest else { break };
                let u = ov[k].cross(ov[(k + 1) % ov.len()]); // inward
                let (outside, inside) = r.split(u);
                if let Some(p) = outside {
                    visible += irradiance_factor(&p, n);
                }
                rest = inside;
            }
            visible
        }
    };
    std::array::from_fn(|c| ALBEDO[c] / std::f64::consts::PI * RADIANCE[c] * e)
}

fn check_against_exact(with_occluder: bool) {
    let s = scene(with_occluder, 16);
    let settings = ReferenceSettings { spp: 256, seed: 7, visibility: Visibility::ToInfinity };
    let out = render_per_pixel(&s, &settings, &FilmSettings::point(), &NoProgress).unwrap();
    let occ = square_facing_down(0.3, 0.5);
    let cam = s.camera();
    let (mut lit, mut umbra, mut penumbra) = (0, 0, 0);
    for y in 0..16 {
        for x in 0..16 {
            let i = y * 16 + x;
            let sp = s.geometry().intersect(cam.eye(), cam.pixel_direction(x, y)).unwrap();
            assert_eq!(out.image.alpha[i], 1.0);
            if sp.position.y.abs() > 1e-9 {
                continue; // the occluder itself (seen from behind: black)
            }
            let ex = exact(sp.position, with_occluder.then_some(&occ[..]));
            let unoccluded = exact(sp.position, None);
            if ex[0] < 0.5 * unoccluded[0] {
                umbra += 1; // deep shadow (the true umbra is hidden from the camera)
            } else if (ex[0] - unoccluded[0]).abs() < 1e-12 {
                lit += 1;
            } else {
                penumbra += 1;
            }
            for c in 0..3 {
                let got = f64::from(out.image.pixels[i][c]);
                let sigma = f64::from(out.variance[i][c]).sqrt();
                let tol = SIGMAS * sigma + ABS_SLACK * ex[c].max(1e-3);
                assert!(
                    (got - ex[c]).abs() <= tol,
                    "pixel ({x},{y}) at {} channel {c}: MC {got} ± {sigma}, exact {}",
                    sp.position,
                    ex[c]
                );
            }
        }
    }
    assert!(lit > 20, "too few lit pixels: {lit}");
    if with_occluder {
        // The umbra lies under the occluder, hidden from this camera; pixels
        // that seemed to see it were rays leaking through the occluder's
        // shared diagonal before the intersection test was made watertight.
        let _ = umbra;
        assert!(penumbra > 10, "penumbra {penumbra}, deep shadow {umbra}");
    }
}

#[test]
fn lambert_plane_under_quad_light_matches_edge_formula() {
    check_against_exact(false);
}

#[test]
fn occluded_plane_matches_clipped_visible_light() {
    check_against_exact(true);
}

/// The exact-value helper itself against a brute-force quadrature over the
/// light's area (independent of spherical geometry): `E = ∫_A cosθ_x cosθ_l / r² dA`.
#[test]
fn exact_helper_vs_area_quadrature() {
    let x = DVec3::new(0.3, 0.0, -0.7);
    let occ = square_facing_down(0.3, 0.5);
    let m = 400;
    let (mut e_free, mut e_occ) = (0.0, 0.0);
    for j in 0..m {
        for i in 0..m {
            let p = DVec3::new(-0.5 + (i as f64 + 0.5) / m as f64, 1.0, -0.5 + (j as f64 + 0.5) / m as f64);
            let d = p - x;
            let r2 = d.length_squared();
            let c = d.y / r2.sqrt();
            let de = c * c / r2 / (m * m) as f64;
            e_free += de;
            // The segment hits the occluder plane y = 0.5 at:
            let h = x + d * (0.5 / d.y);
            if !(h.x.abs() < 0.3 && h.z.abs() < 0.3) {
                e_occ += de;
            }
        }
    }
    let k = ALBEDO[0] / std::f64::consts::PI * RADIANCE[0];
    assert!((exact(x, None)[0] / k - e_free).abs() < 1e-5 * e_free);
    assert!((exact(x, Some(&occ))[0] / k - e_occ).abs() < 2e-3 * e_occ);
    assert!(e_occ < 0.95 * e_free, "the occluder must matter here");
}

#[test]
fn results_are_bit_identical_for_any_thread_count() {
    let s = scene(true, 12);
    let settings = ReferenceSettings { spp: 16, seed: 3, visibility: Visibility::ToLight };
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap().install(|| {
            let px = render_per_pixel(&s, &settings, &FilmSettings::point(), &NoProgress).unwrap();
            let hits = PrimaryHits::trace(&s, &FilmSettings::point()).unwrap();
            let pv = render_per_vertex(&s, &hits, &settings, &NoProgress).unwrap();
            (px, pv)
        })
    };
    let (a, b) = (run(1), run(2));
    let bits = |img: &[[f32; 3]]| img.iter().flatten().map(|v| v.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&a.0.image.pixels), bits(&b.0.image.pixels));
    assert_eq!(bits(&a.0.variance), bits(&b.0.variance));
    assert_eq!(a.1, b.1);
    // A different seed does change the result (the test can fail).
    let other =
        render_per_pixel(&s, &ReferenceSettings { seed: 4, ..settings }, &FilmSettings::point(), &NoProgress).unwrap();
    assert_ne!(bits(&a.0.image.pixels), bits(&other.image.pixels));
}

/// Per-vertex mode: vertex estimates agree with the exact value at each
/// vertex; the gathered image reproduces a linear function exactly.
#[test]
fn per_vertex_reference_and_image_formation() {
    let s = scene(false, 16);
    let hits = PrimaryHits::trace(&s, &FilmSettings::point()).unwrap();
    let settings = ReferenceSettings { spp: 256, seed: 1, visibility: Visibility::ToInfinity };
    let pv = render_per_vertex(&s, &hits, &settings, &NoProgress).unwrap();
    let seen = hits.visible_vertices(s.geometry().triangles(), s.geometry().positions().len());
    let mut checked = 0;
    for (v, p) in s.geometry().positions().iter().enumerate() {
        if !seen[v] {
            assert_eq!(pv.vertex_radiance[v], [0.0; 3]);
            continue;
        }
        let ex = exact(*p, None);
        for c in 0..3 {
            let sigma = pv.vertex_variance[v][c].sqrt();
            assert!(
                (pv.vertex_radiance[v][c] - ex[c]).abs() <= SIGMAS * sigma + 1e-12,
                "vertex {v} at {p}: {} ± {sigma} vs {}",
                pv.vertex_radiance[v][c],
                ex[c]
            );
        }
        checked += 1;
    }
    assert!(checked > 20);
    // A linear function of position is reproduced exactly by barycentric
    // interpolation, so the gathered image must equal it at each pixel's hit.
    let f = |p: DVec3| [p.x + 2.0 * p.z + 3.0, 1.0 - p.x, 0.5 + p.z];
    let lin: Vec<[f32; 3]> = s.geometry().positions().iter().map(|p| f(*p).map(|v| v as f32)).collect();
    let img = hits.gather(s.geometry().triangles(), &lin);
    let cam = s.camera();
    for y in 0..16 {
        for x in 0..16 {
            let sp = s.geometry().intersect(cam.eye(), cam.pixel_direction(x, y)).unwrap();
            let want = f(sp.position);
            let got = img.pixels[y * 16 + x];
            for c in 0..3 {
                assert!((f64::from(got[c]) - want[c]).abs() < 1e-5, "({x},{y}) {c}");
            }
        }
    }
    assert_eq!(pv.image.image.alpha.iter().filter(|a| **a == 1.0).count(), 256);
}

/// Sub-pixel grid of the footprint quadrature: `FOOTPRINT_GRID²` exact
/// evaluations per pixel (midpoint rule; the exact radiance is continuous,
/// so its error is far below the MC noise).
const FOOTPRINT_GRID: usize = 24;

/// With the box filter, the reference converges to the exact integral of
/// the radiance over each pixel's footprint, not to its value at the pixel
/// centre: every estimate is within 4σ of the footprint integral, and on
/// pixels straddling the shadow edge (where centre and footprint differ by
/// more than the noise) it is closer to the footprint than to the centre
/// value. Bit-identical for any thread count.
#[test]
fn box_filtered_reference_converges_to_the_pixel_footprint_integral() {
    let width = 16;
    let s = scene(true, width);
    let settings = ReferenceSettings { spp: 1024, seed: 11, visibility: Visibility::ToInfinity };
    let film = FilmSettings { filter: PixelFilter::Box, samples: 1, seed: 0, edge_samples: 0 };
    let out = render_per_pixel(&s, &settings, &film, &NoProgress).unwrap();
    let occ = square_facing_down(0.3, 0.5);
    let cam = s.camera();
    let at = |x: f64, y: f64| {
        let sp = s.geometry().intersect(cam.eye(), cam.direction(x, y)).unwrap();
        if sp.position.y.abs() > 1e-9 { [0.0; 3] } else { exact(sp.position, Some(&occ[..])) }
    };
    let (mut edge, mut closer) = (0, 0);
    for py in 0..width {
        for px in 0..width {
            let i = py * width + px;
            let g = FOOTPRINT_GRID as f64;
            let mut footprint = [0.0; 3];
            for b in 0..FOOTPRINT_GRID {
                for a in 0..FOOTPRINT_GRID {
                    let v = at(px as f64 + (a as f64 + 0.5) / g, py as f64 + (b as f64 + 0.5) / g);
                    for c in 0..3 {
                        footprint[c] += v[c] / (g * g);
                    }
                }
            }
            let centre = at(px as f64 + 0.5, py as f64 + 0.5);
            let got = out.image.pixels[i];
            for c in 0..3 {
                let sigma = f64::from(out.variance[i][c]).sqrt();
                let diff = (f64::from(got[c]) - footprint[c]).abs();
                assert!(
                    diff <= SIGMAS * sigma + ABS_SLACK + 1e-4 * footprint[c],
                    "pixel ({px},{py}) channel {c}: {} vs footprint {} ± {sigma} (centre {})",
                    got[c],
                    footprint[c],
                    centre[c]
                );
            }
            // Edge pixels: centre and footprint differ clearly.
            let sigma = f64::from(out.variance[i][2]).sqrt();
            if (centre[2] - footprint[2]).abs() > 6.0 * sigma + ABS_SLACK {
                edge += 1;
                let g = f64::from(got[2]);
                if (g - footprint[2]).abs() < (g - centre[2]).abs() {
                    closer += 1;
                }
            }
        }
    }
    assert!(edge >= 6, "the test needs pixels across the shadow edge ({edge})");
    assert_eq!(closer, edge, "box-filtered pixels must follow the footprint, not the centre");
    // Deterministic for any thread count.
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap()
        .install(|| render_per_pixel(&s, &settings, &film, &NoProgress).unwrap());
    assert_eq!(one, out);
}

/// Largest difference allowed between the gather plan and the direct
/// per-sample gather: both sum the same f32 products in different orders,
/// a few ulps of values ≤ ~10.
const PLAN_TOLERANCE: f32 = 1e-5;

/// The gather plan (per-pixel merged terms) forms the same image as the
/// direct per-sample gather, alpha bit-identical, with box and Gaussian
/// filters and pixels that straddle the occluder's silhouette and the
/// floor's edge (partly background).
#[test]
fn gather_plan_matches_direct_gather() {
    // A wide camera: the floor's edge and the background are in view.
    let wide = Camera::look_at(DVec3::new(0.0, 3.0, 0.0), DVec3::ZERO, DVec3::Z, 90.0, 25, 25).unwrap();
    let occ = TriangleMesh::new(square_facing_down(0.3, 0.5), None, vec![[0, 1, 2], [0, 2, 3]]).unwrap();
    let brdf: Arc<dyn Brdf> = Arc::new(Lambert { albedo: ALBEDO });
    let materials = vec![Material { name: "white".into(), brdf }];
    let s = Scene::new(wide, materials, vec![(floor(8, 2.0), 0), (occ, 0)], vec![light()]).unwrap();
    let f = |p: DVec3| [(p.x * 3.0).sin() + 1.5, 1.0 - 0.3 * p.x * p.z, 0.5 + p.y + p.z * p.z];
    let lin: Vec<[f32; 3]> = s.geometry().positions().iter().map(|p| f(*p).map(|v| v as f32)).collect();
    for filter in [PixelFilter::Box, PixelFilter::Gaussian] {
        let film = FilmSettings { filter, samples: 9, seed: 2, edge_samples: 0 };
        let hits = PrimaryHits::trace(&s, &film).unwrap();
        let direct = hits.gather(s.geometry().triangles(), &lin);
        let plan = GatherPlan::new(&hits, s.geometry().triangles());
        let img = plan.gather(&lin);
        assert_eq!(img.alpha, direct.alpha);
        let partial = direct.alpha.iter().filter(|a| **a > 0.0 && **a < 1.0).count();
        assert!(partial > 0, "{filter:?}: no partly covered pixel");
        for (i, (a, b)) in img.pixels.iter().zip(&direct.pixels).enumerate() {
            for c in 0..3 {
                assert!((a[c] - b[c]).abs() <= PLAN_TOLERANCE, "{filter:?} pixel {i}: {a:?} vs {b:?}");
            }
        }
        // Fewer terms than corner lookups: samples of a pixel share corners.
        assert!(plan.terms() < 3 * hits.hits().iter().filter(|h| h.triangle != u32::MAX).count());
        let mut again = polylight_core::render::film::Image::new(1, 1);
        plan.gather_into(&lin, &mut again);
        assert_eq!(again, img);
    }
}
