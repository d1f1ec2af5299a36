//! Scene-level tests of the SH methods against independent computations:
//! Lambert's exact formula on the (clipped) visible part of the light, and
//! the per-vertex Monte Carlo reference.

use super::*;
use crate::brdf::Lambert;
use crate::brdf::sh_projection::ProjectionSettings;
use crate::camera::Camera;
use crate::film::PrimaryHits;
use crate::geometry::TriangleMesh;
use crate::integrator::reference::{ReferenceSettings, render_per_vertex};
use crate::light::PolygonLight;
use crate::progress::NoProgress;
use crate::scene::Material;
use crate::visibility::precompute::{CandidateMode, PrecomputeSettings, precompute};
use crate::visibility::scene_occluder::{scene_ray_origins, scene_vertex_input};
use polylight_math::sphere::{SphericalPolygon, Verts, clip_by_plane};
use std::f64::consts::PI;

const ALBEDO: f64 = 0.7;

/// A floor grid `[-1,1]²` at y = 0 (normal +y), a quad light at y = 1.5
/// facing down, and optionally an occluder square at y = 0.75 covering
/// `x ∈ [x_min, 3]`, `z ∈ [-3, 3]` (its edge x = x_min is the shadow edge).
fn scene(occluder_x_min: Option<f64>) -> Scene {
    let k = 8;
    let mut positions = Vec::new();
    for j in 0..=k {
        for i in 0..=k {
            positions.push(DVec3::new(-1.0 + 2.0 * i as f64 / k as f64, 0.0, -1.0 + 2.0 * j as f64 / k as f64));
        }
    }
    let mut tris = Vec::new();
    for j in 0..k {
        for i in 0..k {
            let a = (j * (k + 1) + i) as u64;
            let (b, c, d) = (a + 1, a + (k + 1) as u64, a + (k + 2) as u64);
            tris.push([a, c, b]);
            tris.push([b, c, d]);
        }
    }
    let floor = TriangleMesh::new(positions, None, tris).unwrap();
    let mut meshes = vec![(floor, 0)];
    if let Some(x0) = occluder_x_min {
        let p = vec![
            DVec3::new(x0, 0.75, -3.0),
            DVec3::new(3.0, 0.75, -3.0),
            DVec3::new(3.0, 0.75, 3.0),
            DVec3::new(x0, 0.75, 3.0),
        ];
        meshes.push((TriangleMesh::new(p, None, vec![[0, 3, 1], [1, 3, 2]]).unwrap(), 0));
    }
    let light = PolygonLight::new(
        vec![
            DVec3::new(-0.5, 1.5, -0.5),
            DVec3::new(0.5, 1.5, -0.5),
            DVec3::new(0.5, 1.5, 0.5),
            DVec3::new(-0.5, 1.5, 0.5),
        ],
        [1.0, 1.0, 1.0],
        false,
    )
    .unwrap();
    let light = if light.illuminates(DVec3::ZERO) {
        light
    } else {
        let mut v = light.vertices().to_vec();
        v.reverse();
        PolygonLight::new(v, [1.0; 3], false).unwrap()
    };
    let camera = Camera::look_at(DVec3::new(0.0, 2.5, 2.5), DVec3::ZERO, DVec3::Y, 40.0, 48, 32).unwrap();
    let m = Material { name: "white".into(), brdf: Arc::new(Lambert { albedo: [ALBEDO; 3] }) };
    Scene::new(camera, vec![m], meshes, vec![light]).unwrap()
}

fn lambert_table(order: usize) -> Arc<BrdfShTable> {
    // Lambert is constant in φ, but the φ rule must still resolve cos(mφ) for
    // m < order without aliasing: N_φ ≥ order.
    let s = ProjectionSettings { order, bins: 6, n_theta: 96, n_phi: 2 * order };
    Arc::new(BrdfShTable::project(&Lambert { albedo: [ALBEDO; 3] }, s, &NoProgress).unwrap())
}

fn floor_vertices() -> Vec<u32> {
    (0..81).collect()
}

/// Exact `ρ/π ∫_{visible light ∩ H} cos θ dω` by clipping the light's
/// directions with the plane of the occluder edge (through x) and Lambert's
/// edge formula — independent of cube maps, trees and SH.
fn exact_lambert(scene: &Scene, x: DVec3, occluder_x_min: Option<f64>) -> f64 {
    let light = &scene.lights()[0];
    let dirs: Verts = light.vertices().iter().map(|p| *p - x).collect();
    let mut visible = dirs.clone();
    if let Some(x0) = occluder_x_min {
        // Directions towards the light pass the occluder plane y = 0.75 at
        // x-coordinate < x0 iff they are on the −x side of the plane through
        // x and the edge line {x = x0, y = 0.75}.
        let (e0, e1) = (DVec3::new(x0, 0.75, -3.0) - x, DVec3::new(x0, 0.75, 3.0) - x);
        let mut nrm = e0.cross(e1);
        if nrm.dot(DVec3::new(x0 - 1.0, 0.75, 0.0) - x) < 0.0 {
            nrm = -nrm;
        }
        clip_by_plane(&dirs, nrm, &mut visible);
    }
    let Some(p) = SphericalPolygon::from_clipped(&visible) else { return 0.0 };
    let frame = Frame::from_normal(DVec3::Y);
    let local: Vec<DVec3> = p.vertices().iter().map(|d| frame.to_local(*d)).collect();
    let Some(p) = SphericalPolygon::from_clipped(&local).and_then(|p| p.clip_to_horizon()) else { return 0.0 };
    let v = p.vertices();
    let e: f64 = (0..v.len())
        .map(|i| {
            let (a, b) = (v[i], v[(i + 1) % v.len()]);
            0.5 * polylight_math::robust::angle_between(a, b) * a.cross(b).normalize().z
        })
        .sum();
    ALBEDO / PI * e
}

fn radiance(inputs: &ShInputs<'_>, method: ShMethod, order: usize) -> (LightCache, Vec<[f32; 3]>) {
    let cache = light_step(inputs, method, order, &floor_vertices()).unwrap();
    let mut r = vec![[0.0f32; 3]; inputs.scene.positions().len()];
    view_step(inputs, &cache, inputs.scene.camera().eye(), &mut r);
    (cache, r)
}

fn precomputed(
    scene: &Scene,
    mode: CandidateMode,
    resolution: usize,
    sh_order: usize,
) -> crate::visibility::precompute::Precomputed {
    let origins = scene_ray_origins(scene);
    let settings = PrecomputeSettings { resolution, mode, sh_order, ..PrecomputeSettings::default() };
    precompute(scene, scene_vertex_input(scene, &origins), &settings, &NoProgress).unwrap()
}

/// V ≡ 1 (no occluder): bspvt equals unshadowed to 1e-9 in the light SH,
/// and wang with constant visibility V ≡ 1 equals both (up to the f32
/// storage of the visibility coefficient √(4π), 1e-7 relative).
#[test]
fn unoccluded_scene_all_methods_agree() {
    let sc = scene(None);
    let order = 8;
    let pre = precomputed(&sc, CandidateMode::Image, 16, 0);
    let n2 = order * order;
    let mut ones = vec![0.0f32; sc.positions().len() * n2];
    for v in 0..sc.positions().len() {
        ones[v * n2] = (4.0 * PI).sqrt() as f32;
    }
    let vis = ShVisibility::from_parts(order, ones).unwrap();
    let gaunt = GauntTable::new(order);
    let tables = vec![lambert_table(order)];
    let inputs = ShInputs {
        scene: &sc,
        tables: &tables,
        trees: Some(&pre.trees),
        visibility_sh: Some(&vis),
        gaunt: Some(&gaunt),
    };
    let (cu, ru) = radiance(&inputs, ShMethod::Unshadowed, order);
    let (cb, rb) = radiance(&inputs, ShMethod::Bspvt, order);
    let (cw, rw) = radiance(&inputs, ShMethod::Wang, order);
    for s in 0..81 {
        for ((u, b), w) in cu.coefficients(s, 0).iter().zip(cb.coefficients(s, 0)).zip(cw.coefficients(s, 0)) {
            assert!((u - b).abs() < 1e-9, "vertex {s}: bspvt {b} vs unshadowed {u}");
            assert!((u - w).abs() < 1e-7 * u.abs().max(1.0), "vertex {s}: wang {w} vs unshadowed {u}");
        }
        assert!(
            ru[s][0] > 0.0
                && (ru[s][0] - rb[s][0]).abs() <= 1e-6 * ru[s][0]
                && (ru[s][0] - rw[s][0]).abs() <= 1e-5 * ru[s][0]
        );
    }
}

/// Lambertian floor, no occluder: the SH result converges to Lambert's
/// exact formula as n grows.
#[test]
fn lambert_floor_converges_to_exact() {
    let sc = scene(None);
    let mut worst = Vec::new();
    for order in [2usize, 4, 8, 16] {
        let tables = vec![lambert_table(order)];
        let inputs = ShInputs { scene: &sc, tables: &tables, trees: None, visibility_sh: None, gaunt: None };
        let (_, r) = radiance(&inputs, ShMethod::Unshadowed, order);
        let err = (0..81usize)
            .map(|v| {
                let e = exact_lambert(&sc, sc.positions()[v], None);
                (f64::from(r[v][0]) - e).abs() / e
            })
            .fold(0.0, f64::max);
        worst.push(err);
    }
    assert!(worst.windows(2).all(|w| w[1] < w[0]), "{worst:?}");
    assert!(worst[3] < 1e-3, "{worst:?}");
}

/// A light fully hidden behind an occluder gives exactly 0 with bspvt.
#[test]
fn fully_blocked_light_is_black() {
    let sc = scene(Some(-3.0));
    let pre = precomputed(&sc, CandidateMode::Image, 16, 0);
    let tables = vec![lambert_table(4)];
    let inputs = ShInputs { scene: &sc, tables: &tables, trees: Some(&pre.trees), visibility_sh: None, gaunt: None };
    let (cache, r) = radiance(&inputs, ShMethod::Bspvt, 4);
    for v in 0..81 {
        assert_eq!(r[v], [0.0; 3], "vertex {v}");
    }
    assert_eq!(cache.stats.integrated, 0, "V̄ = 0 leaves are skipped without integrating");
}

/// Relative error allowed against the exact half-blocked value in exact
/// mode: SH truncation at n = 16 (< 1e-3, previous test) plus the f32
/// storage of the split planes (~1e-6). Vertices whose view of the light is
/// within a texel of the shadow edge are included: exact-mode lines sit on
/// the true boundary.
const EXACT_MODE_TOLERANCE: f64 = 2e-3;

/// Image mode places boundaries to within about a texel; at R = 32 the
/// light (seen at ≈ 40–70° from the normal) spans ~12 texels, so a one-texel
/// shift of the edge changes the visible area by up to ~1/12 of the light.
/// We require ≤ 8 % of the unoccluded value at every vertex and measure
/// the mean.
const IMAGE_MODE_TOLERANCE: f64 = 0.08;

/// Half-blocked light (planar occluder): bspvt matches the exact value of
/// the clipped polygon within the BSPVT's discretisation bound.
#[test]
fn half_blocked_light_matches_exact_clipped_polygon() {
    let x0 = 0.1;
    let sc = scene(Some(x0));
    let order = 16;
    let tables = vec![lambert_table(order)];
    for (mode, tol) in [(CandidateMode::Exact, EXACT_MODE_TOLERANCE), (CandidateMode::Image, IMAGE_MODE_TOLERANCE)] {
        let pre = precomputed(&sc, mode, 32, 0);
        let inputs =
            ShInputs { scene: &sc, tables: &tables, trees: Some(&pre.trees), visibility_sh: None, gaunt: None };
        let (_, r) = radiance(&inputs, ShMethod::Bspvt, order);
        let mut partial = 0;
        for v in 0..81usize {
            let x = sc.positions()[v];
            let exact = exact_lambert(&sc, x, Some(x0));
            let full = exact_lambert(&sc, x, None);
            if exact > 0.02 * full && exact < 0.98 * full {
                partial += 1;
            }
            let err = (f64::from(r[v][0]) - exact).abs() / full;
            assert!(err < tol, "{mode:?} vertex {v} at {x}: bspvt {} vs exact {exact} (unoccluded {full})", r[v][0]);
        }
        assert!(partial >= 9, "the test must include partially shadowed vertices ({partial})");
    }
}

/// Per-vertex MC (the reference of the scenes issue) vs bspvt at n = 16 on
/// the half-blocked scene. Tolerance: 4σ of the MC estimate plus the exact
/// mode bound above (both relative to the unoccluded value).
#[test]
fn bspvt_matches_per_vertex_monte_carlo() {
    let x0 = 0.1;
    let sc = scene(Some(x0));
    let order = 16;
    let tables = vec![lambert_table(order)];
    let pre = precomputed(&sc, CandidateMode::Exact, 32, 0);
    let inputs = ShInputs { scene: &sc, tables: &tables, trees: Some(&pre.trees), visibility_sh: None, gaunt: None };
    let hits = PrimaryHits::trace(&sc);
    let settings = ReferenceSettings { spp: 4096, ..ReferenceSettings::default() };
    let mc = render_per_vertex(&sc, &hits, &settings, &NoProgress).unwrap();
    let vertices: Vec<u32> = (0..81u32).filter(|&v| mc.vertex_radiance[v as usize][0] > 0.0).collect();
    assert!(vertices.len() > 20);
    let cache = light_step(&inputs, ShMethod::Bspvt, order, &vertices).unwrap();
    let mut r = vec![[0.0f32; 3]; sc.positions().len()];
    view_step(&inputs, &cache, sc.camera().eye(), &mut r);
    for &v in &vertices {
        let v = v as usize;
        let full = exact_lambert(&sc, sc.positions()[v], None);
        let sigma = mc.vertex_variance[v][0].sqrt();
        let diff = (f64::from(r[v][0]) - mc.vertex_radiance[v][0]).abs();
        assert!(
            diff < 4.0 * sigma + EXACT_MODE_TOLERANCE * full,
            "vertex {v}: bspvt {} vs MC {} ± {sigma}",
            r[v][0],
            mc.vertex_radiance[v][0]
        );
    }
}

/// Where visibility is smooth (no occluder: V is the hemisphere indicator),
/// wang (SH visibility from the cube map) and bspvt agree to the SH
/// truncation of the visibility near the horizon: within 3 %.
#[test]
fn wang_and_bspvt_agree_where_visibility_is_smooth() {
    let sc = scene(None);
    let order = 8;
    let pre = precomputed(&sc, CandidateMode::Image, 32, order);
    let gaunt = GauntTable::new(order);
    let tables = vec![lambert_table(order)];
    let inputs = ShInputs {
        scene: &sc,
        tables: &tables,
        trees: Some(&pre.trees),
        visibility_sh: pre.sh.as_ref(),
        gaunt: Some(&gaunt),
    };
    let (_, rb) = radiance(&inputs, ShMethod::Bspvt, order);
    let (_, rw) = radiance(&inputs, ShMethod::Wang, order);
    for v in 0..81 {
        let rel = (rb[v][0] - rw[v][0]).abs() / rb[v][0];
        assert!(rel < 0.03, "vertex {v}: bspvt {} vs wang {}", rb[v][0], rw[v][0]);
    }
}

#[test]
fn missing_inputs_are_clear_errors() {
    let sc = scene(None);
    let tables = vec![lambert_table(4)];
    let inputs = ShInputs { scene: &sc, tables: &tables, trees: None, visibility_sh: None, gaunt: None };
    let e = light_step(&inputs, ShMethod::Bspvt, 4, &[0]).unwrap_err();
    assert!(e.to_string().contains("precompute"), "{e}");
    let e = light_step(&inputs, ShMethod::Wang, 4, &[0]).unwrap_err();
    assert!(e.to_string().contains("SH visibility"), "{e}");
    let e = light_step(&inputs, ShMethod::Unshadowed, 8, &[0]).unwrap_err();
    assert!(e.to_string().contains("order"), "{e}");
}

/// Frames are bit-identical for any thread count (chunks write disjoint
/// outputs; no reductions depend on scheduling).
#[test]
fn frames_are_bit_identical_for_any_thread_count() {
    let sc = scene(Some(0.1));
    let pre = precomputed(&sc, CandidateMode::Image, 16, 4);
    let gaunt = GauntTable::new(4);
    let tables = vec![lambert_table(4)];
    let inputs = ShInputs {
        scene: &sc,
        tables: &tables,
        trees: Some(&pre.trees),
        visibility_sh: pre.sh.as_ref(),
        gaunt: Some(&gaunt),
    };
    for method in [ShMethod::Bspvt, ShMethod::Wang, ShMethod::Unshadowed] {
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            pool.install(|| radiance(&inputs, method, 4).1)
        };
        let (a, b) = (run(1), run(3));
        assert!(a.iter().zip(&b).all(|(x, y)| x.map(f32::to_bits) == y.map(f32::to_bits)), "{method:?}");
    }
}

/// The streamed, interpolating view kernel equals `shade_view` on the
/// interpolated full coefficient vector (a second computation: the generic
/// m-outer loop over the expanded `n²` layout).
#[test]
fn interpolated_view_kernel_equals_generic_view_step() {
    use crate::integrator::sh::shade_view;
    use polylight_math::rng::Pcg32;
    use polylight_math::sh::{index, legendre_index};
    let mut rng = Pcg32::new(12, 3);
    for order in [1usize, 2, 4, 7, 16] {
        let tri = order * (order + 1) / 2;
        let fa: Vec<[f64; 3]> = (0..tri).map(|_| [rng.next_f64(), rng.next_f64() - 0.5, rng.next_f64()]).collect();
        let fb: Vec<[f64; 3]> = (0..tri).map(|_| [rng.next_f64(), rng.next_f64(), rng.next_f64() - 0.5]).collect();
        let s: Vec<f64> = (0..order * order).map(|_| rng.next_f64() - 0.5).collect();
        let (u, phi) = (rng.next_f64(), 6.0 * rng.next_f64() - 3.0);
        let mut full = vec![[0.0; 3]; order * order];
        for l in 0..order {
            for m in 0..=l {
                let t = legendre_index(l, m);
                full[index(l, m as i32)] = [0, 1, 2].map(|c| (1.0 - u) * fa[t][c] + u * fb[t][c]);
            }
        }
        let want = shade_view(order, &s, &full, phi);
        let got = super::shade_view_interpolated(order, &s, &fa, &fb, u, phi);
        for c in 0..3 {
            assert!((got[c] - want[c]).abs() < 1e-12 * (1.0 + want[c].abs()), "order {order}: {got:?} vs {want:?}");
        }
    }
}

/// The frame's Wang light step (triple products batched `WANG_LANES` pairs
/// per pass over the Gaunt table) equals `light_sh_wang` one vertex at a
/// time, bit for bit, over 81 vertices (full and partial blocks) of an
/// occluded scene with real SH visibility.
#[test]
fn batched_wang_light_step_equals_per_vertex_products() {
    use crate::integrator::sh::light_sh_wang;
    let sc = scene(Some(0.1));
    let order = 6;
    let pre = precomputed(&sc, CandidateMode::Image, 8, order);
    let vis = pre.sh.as_ref().unwrap();
    let gaunt = GauntTable::new(order);
    let tables = vec![lambert_table(order)];
    let inputs = ShInputs {
        scene: &sc,
        tables: &tables,
        trees: Some(&pre.trees),
        visibility_sh: Some(vis),
        gaunt: Some(&gaunt),
    };
    let all: Vec<u32> = (0..sc.positions().len() as u32).collect();
    let cache = light_step(&inputs, ShMethod::Wang, order, &all).unwrap();
    let n2 = order * order;
    let mut scratch = LightStepScratch::new(order);
    let (mut ell, mut v, mut want) = (vec![0.0; n2], vec![0.0; n2], vec![0.0; n2]);
    let light = &sc.lights()[0];
    let mut checked = 0;
    for (s, &vert) in all.iter().enumerate() {
        let x = sc.positions()[vert as usize];
        if !light.illuminates(x) {
            continue;
        }
        let frame = Frame::from_normal(sc.normals()[vert as usize]);
        let vsh = vis.coefficients(vert as usize, order);
        light_sh_wang(x, &frame, light.vertices(), vsh, &gaunt, &mut scratch, &mut ell, &mut v, &mut want);
        let got = cache.coefficients(s, 0);
        assert!(got.iter().zip(&want).all(|(a, b)| a.to_bits() == b.to_bits()), "vertex {s}");
        checked += 1;
    }
    assert!(checked > WANG_LANES * 2, "{checked} lit vertices");
}
