//! Scene-level tests of the SH methods against independent computations:
//! Lambert's exact formula on the (clipped) visible part of the light, and
//! the per-vertex Monte Carlo reference.

use super::*;
use crate::brdf::Lambert;
use crate::brdf::sh_projection::ProjectionSettings;
use crate::methods::sh::WANG_LANES;
use crate::methods::{bspvt, unshadowed, wang};
use crate::progress::NoProgress;
use crate::render::film::{PrimaryHits, SampleHit};
use crate::render::reference::{ReferenceSettings, render_per_vertex};
use crate::scene::Material;
use crate::scene::Scene;
use crate::scene::camera::Camera;
use crate::scene::geometry::TriangleMesh;
use crate::scene::light::PolygonLight;
use crate::visibility::precompute::{CandidateMode, PrecomputeSettings, precompute};
use crate::visibility::scene_occluder::{scene_ray_origins, scene_vertex_input};
use crate::visibility::{LightVisibility, Precomputed, ShVisibility};
use polylight_math::sh::GauntTable;
use polylight_math::sphere::{Labels, NO_LABEL, SphericalPolygon, Verts, clip_by_plane};
use std::f64::consts::PI;

/// The visibility of `pre` for every light (no plane layers).
fn every_light(pre: &Precomputed) -> LightVisibility<'_> {
    LightVisibility { base: pre, layers: &[] }
}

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
        let labels: Labels = std::iter::repeat_n(NO_LABEL, dirs.len()).collect();
        clip_by_plane(&dirs, &labels, nrm, NO_LABEL, &mut visible, &mut Labels::new());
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

/// Light step and view step of every floor vertex; the radiance indexed by
/// vertex.
fn radiance(
    sc: &Scene,
    tables: &[Arc<BrdfShTable>],
    kernel: LightKernel<'_>,
    order: usize,
) -> (LightCache, Vec<[f32; 3]>) {
    radiance_of(sc, tables, kernel, order, &floor_vertices())
}

fn radiance_of(
    sc: &Scene,
    tables: &[Arc<BrdfShTable>],
    kernel: LightKernel<'_>,
    order: usize,
    ids: &[u32],
) -> (LightCache, Vec<[f32; 3]>) {
    let points = ShadingPoints::of(sc);
    let mut cache = LightCache::new();
    light_step(points, sc.lights(), kernel, order, ids, &mut cache, &ScratchPool::new()).unwrap();
    let mut shaded = vec![[0.0f32; 3]; ids.len()];
    view_step(points, tables, sc.lights(), &cache, sc.camera().eye(), ids, &mut shaded).unwrap();
    let mut r = vec![[0.0f32; 3]; points.len()];
    for (&v, s) in ids.iter().zip(&shaded) {
        r[v as usize] = *s;
    }
    (cache, r)
}

fn precomputed(
    scene: &Scene,
    mode: CandidateMode,
    resolution: usize,
    sh_order: usize,
) -> crate::visibility::precompute::Precomputed {
    let g = scene.geometry().as_ref();
    let origins = scene_ray_origins(g);
    let settings = PrecomputeSettings { resolution, mode, sh_order, ..PrecomputeSettings::default() };
    precompute(g, scene_vertex_input(g, &origins), &settings, &NoProgress).unwrap()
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
    let nv = sc.geometry().positions().len();
    let mut ones = vec![0.0f32; nv * n2];
    for v in 0..nv {
        ones[v * n2] = (4.0 * PI).sqrt() as f32;
    }
    let vis = Precomputed { sh: Some(ShVisibility::from_parts(order, ones).unwrap()), ..pre.clone() };
    let gaunt = GauntTable::new(order);
    let tables = vec![lambert_table(order)];
    let (cu, ru) = radiance(&sc, &tables, LightKernel::Unshadowed(unshadowed::Kernel::new()), order);
    let (cb, rb) = radiance(&sc, &tables, LightKernel::Bspvt(bspvt::Kernel { visibility: every_light(&pre) }), order);
    let (cw, rw) =
        radiance(&sc, &tables, LightKernel::Wang(wang::Kernel { visibility: every_light(&vis), gaunt: &gaunt }), order);
    for s in 0..81u32 {
        let s_ = s as usize;
        let c = |cache: &LightCache| cache.coefficients(s, 0).unwrap().to_vec();
        for ((u, b), w) in c(&cu).iter().zip(&c(&cb)).zip(&c(&cw)) {
            assert!((u - b).abs() < 1e-9, "vertex {s}: bspvt {b} vs unshadowed {u}");
            assert!((u - w).abs() < 1e-7 * u.abs().max(1.0), "vertex {s}: wang {w} vs unshadowed {u}");
        }
        assert!(
            ru[s_][0] > 0.0
                && (ru[s_][0] - rb[s_][0]).abs() <= 1e-6 * ru[s_][0]
                && (ru[s_][0] - rw[s_][0]).abs() <= 1e-5 * ru[s_][0]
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
        let (_, r) = radiance(&sc, &tables, LightKernel::Unshadowed(unshadowed::Kernel::new()), order);
        let err = (0..81usize)
            .map(|v| {
                let e = exact_lambert(&sc, sc.geometry().positions()[v], None);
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
    let (cache, r) = radiance(&sc, &tables, LightKernel::Bspvt(bspvt::Kernel { visibility: every_light(&pre) }), 4);
    for v in 0..81 {
        assert_eq!(r[v], [0.0; 3], "vertex {v}");
    }
    assert_eq!(cache.stats().integrated, 0, "V̄ = 0 leaves are skipped without integrating");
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
        let (_, r) = radiance(&sc, &tables, LightKernel::Bspvt(bspvt::Kernel { visibility: every_light(&pre) }), order);
        let mut partial = 0;
        for v in 0..81usize {
            let x = sc.geometry().positions()[v];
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

/// Per-vertex MC (the reference of `docs/method.md` §7.6) vs bspvt at n = 16 on
/// the half-blocked scene. Tolerance: 4σ of the MC estimate plus the exact
/// mode bound above (both relative to the unoccluded value).
#[test]
fn bspvt_matches_per_vertex_monte_carlo() {
    let x0 = 0.1;
    let sc = scene(Some(x0));
    let order = 16;
    let tables = vec![lambert_table(order)];
    let pre = precomputed(&sc, CandidateMode::Exact, 32, 0);
    let hits = PrimaryHits::trace(&sc, &crate::render::film::FilmSettings::point()).unwrap();
    let settings = ReferenceSettings { spp: 4096, ..ReferenceSettings::default() };
    let mc = render_per_vertex(&sc, &hits, &settings, &NoProgress).unwrap();
    let vertices: Vec<u32> = (0..81u32).filter(|&v| mc.vertex_radiance[v as usize][0] > 0.0).collect();
    assert!(vertices.len() > 20);
    let (_, r) = radiance_of(
        &sc,
        &tables,
        LightKernel::Bspvt(bspvt::Kernel { visibility: every_light(&pre) }),
        order,
        &vertices,
    );
    for &v in &vertices {
        let v = v as usize;
        let full = exact_lambert(&sc, sc.geometry().positions()[v], None);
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
    let (_, rb) = radiance(&sc, &tables, LightKernel::Bspvt(bspvt::Kernel { visibility: every_light(&pre) }), order);
    let (_, rw) =
        radiance(&sc, &tables, LightKernel::Wang(wang::Kernel { visibility: every_light(&pre), gaunt: &gaunt }), order);
    for v in 0..81 {
        let rel = (rb[v][0] - rw[v][0]).abs() / rb[v][0];
        assert!(rel < 0.03, "vertex {v}: bspvt {} vs wang {}", rb[v][0], rw[v][0]);
    }
}

/// Visibility data for other points, too low an order, unknown points and
/// uncached points are errors naming what is wrong, and leave the cache as
/// it was.
#[test]
fn mismatched_inputs_are_clear_errors() {
    let sc = scene(None);
    let points = ShadingPoints::of(&sc);
    let pool = ScratchPool::new();
    let mut cache = LightCache::new();
    let lights = sc.lights();
    let other = precomputed(&scene(Some(0.1)), CandidateMode::Image, 8, 4);
    let e = light_step(
        points,
        lights,
        LightKernel::Bspvt(bspvt::Kernel { visibility: every_light(&other) }),
        4,
        &[0],
        &mut cache,
        &pool,
    )
    .unwrap_err();
    assert!(matches!(e, RenderError::PointCount { .. }), "{e}");
    let pre = precomputed(&sc, CandidateMode::Image, 8, 4);
    let gaunt = GauntTable::new(8);
    let wang = LightKernel::Wang(wang::Kernel { visibility: every_light(&pre), gaunt: &gaunt });
    let e = light_step(points, lights, wang, 8, &[0], &mut cache, &pool).unwrap_err();
    assert!(e.to_string().contains("SH visibility of at least"), "{e}");
    let e = light_step(points, lights, LightKernel::Unshadowed(unshadowed::Kernel::new()), 0, &[0], &mut cache, &pool)
        .unwrap_err();
    assert_eq!(e, RenderError::Order(0));
    let e =
        light_step(points, lights, LightKernel::Unshadowed(unshadowed::Kernel::new()), 4, &[9999], &mut cache, &pool)
            .unwrap_err();
    assert!(matches!(e, RenderError::NoSuchPoint { point: 9999, .. }), "{e}");
    assert!(cache.is_empty());
    light_step(points, lights, LightKernel::Unshadowed(unshadowed::Kernel::new()), 4, &[0, 1], &mut cache, &pool)
        .unwrap();
    let mut out = [[0.0f32; 3]; 3];
    let tables = vec![lambert_table(4)];
    let e = view_step(points, &tables, lights, &cache, sc.camera().eye(), &[0, 1, 2], &mut out).unwrap_err();
    assert_eq!(e, RenderError::NotCached(2));
    let low = vec![lambert_table(2)];
    let e = view_step(points, &low, lights, &cache, sc.camera().eye(), &[0], &mut out).unwrap_err();
    assert!(e.to_string().contains("table order 2 < render order 4"), "{e}");
}

/// The incremental cache: a second light step over more points computes
/// only the new ones, bit-identical to computing all at once; a changed
/// light polygon or order recomputes everything; a changed radiance does
/// not (it only enters the view step).
#[test]
fn light_cache_is_incremental_and_keyed_by_the_light_step_inputs() {
    let mut sc = scene(Some(0.1));
    let pre = precomputed(&sc, CandidateMode::Image, 8, 0);
    let kernel = LightKernel::Bspvt(bspvt::Kernel { visibility: every_light(&pre) });
    let points = ShadingPoints::of(&sc);
    let pool = ScratchPool::new();
    let all = floor_vertices();
    let mut once = LightCache::new();
    let full = light_step(points, sc.lights(), kernel, 4, &all, &mut once, &pool).unwrap();
    let mut twice = LightCache::new();
    let a = light_step(points, sc.lights(), kernel, 4, &all[..30], &mut twice, &pool).unwrap();
    let b = light_step(points, sc.lights(), kernel, 4, &all, &mut twice, &pool).unwrap();
    assert_eq!(a + b, full);
    assert_eq!(twice.len(), all.len());
    let again = light_step(points, sc.lights(), kernel, 4, &all, &mut twice, &pool).unwrap();
    assert_eq!(again, LightStepStats::default(), "nothing new to compute");
    for &v in &all {
        let (x, y) = (once.coefficients(v, 0).unwrap(), twice.coefficients(v, 0).unwrap());
        assert!(x.iter().zip(y).all(|(p, q)| p.to_bits() == q.to_bits()), "vertex {v}");
    }
    // Radiance only: the cache stays valid.
    let brighter: Vec<PolygonLight> = sc
        .lights()
        .iter()
        .map(|l| PolygonLight::new(l.vertices().to_vec(), [2.0; 3], l.two_sided()).unwrap())
        .collect();
    sc.set_lights(brighter).unwrap();
    let points = ShadingPoints::of(&sc);
    assert_eq!(light_step(points, sc.lights(), kernel, 4, &all, &mut twice, &pool).unwrap(), LightStepStats::default());
    // Moved light or another order: everything again.
    let moved: Vec<PolygonLight> = sc
        .lights()
        .iter()
        .map(|l| {
            let v = l.vertices().iter().map(|p| *p + DVec3::new(0.05, 0.0, 0.0)).collect();
            PolygonLight::new(v, l.radiance(), l.two_sided()).unwrap()
        })
        .collect();
    let fresh = light_step(points, &moved, kernel, 4, &all, &mut LightCache::new(), &pool).unwrap();
    assert_eq!(light_step(points, &moved, kernel, 4, &all, &mut twice, &pool).unwrap(), fresh);
    assert_eq!(twice.stats(), fresh);
    let n8 = light_step(points, &moved, kernel, 8, &all, &mut twice, &pool).unwrap();
    assert!(n8.pieces > 0 && twice.order() == 8);
}

/// Frames are bit-identical for any thread count (chunks write disjoint
/// outputs; no reductions depend on scheduling).
#[test]
fn frames_are_bit_identical_for_any_thread_count() {
    let sc = scene(Some(0.1));
    let pre = precomputed(&sc, CandidateMode::Image, 16, 4);
    let gaunt = GauntTable::new(4);
    let tables = vec![lambert_table(4)];
    for kernel in [
        LightKernel::Bspvt(bspvt::Kernel { visibility: every_light(&pre) }),
        LightKernel::Wang(wang::Kernel { visibility: every_light(&pre), gaunt: &gaunt }),
        LightKernel::Unshadowed(unshadowed::Kernel::new()),
    ] {
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            pool.install(|| radiance(&sc, &tables, kernel, 4).1)
        };
        let (a, b) = (run(1), run(3));
        assert!(a.iter().zip(&b).all(|(x, y)| x.map(f32::to_bits) == y.map(f32::to_bits)), "{:?}", kernel.method());
    }
}

/// The frame's Wang light step (triple products batched `WANG_LANES` pairs
/// per pass over the Gaunt table, chunked over points) equals the Gaunt
/// product of the unshadowed light step with each vertex's SH visibility,
/// one vertex at a time, bit for bit, over 81 vertices (full and partial
/// blocks) of an occluded scene with real SH visibility.
#[test]
fn batched_wang_light_step_equals_per_vertex_products() {
    let sc = scene(Some(0.1));
    let order = 6;
    let pre = precomputed(&sc, CandidateMode::Image, 8, order);
    let vis = pre.sh.as_ref().unwrap();
    let gaunt = GauntTable::new(order);
    let tables = vec![lambert_table(order)];
    let all: Vec<u32> = (0..sc.geometry().positions().len() as u32).collect();
    let (wang, _) = radiance_of(
        &sc,
        &tables,
        LightKernel::Wang(wang::Kernel { visibility: every_light(&pre), gaunt: &gaunt }),
        order,
        &all,
    );
    let (plain, _) = radiance_of(&sc, &tables, LightKernel::Unshadowed(unshadowed::Kernel::new()), order, &all);
    let n2 = order * order;
    let mut want = vec![0.0; n2];
    let mut checked = 0;
    for &v in &all {
        if !sc.lights()[0].illuminates(sc.geometry().positions()[v as usize]) {
            continue;
        }
        let ell = plain.coefficients(v, 0).unwrap();
        let vsh: Vec<f64> = vis.coefficients(v as usize, order).iter().map(|c| f64::from(*c)).collect();
        gaunt.product(ell, &vsh, &mut want);
        let got = wang.coefficients(v, 0).unwrap();
        assert!(got.iter().zip(&want).all(|(a, b)| a.to_bits() == b.to_bits()), "vertex {v}");
        checked += 1;
    }
    assert!(checked > WANG_LANES * 2, "{checked} lit vertices");
}

/// Edge samples resolve a pixel's coverage where its samples disagree:
/// against 32 × 32 samples everywhere, the alpha of 4 samples plus 64 at
/// edge pixels is much closer than that of 4 samples alone, only a minority
/// of pixels pays for them, and every other pixel keeps the 4 samples' bits.
#[test]
fn edge_samples_resolve_coverage_at_silhouettes() {
    use crate::render::film::{FilmSettings, PixelFilter};
    let sc = scene(Some(0.1));
    let base = FilmSettings { filter: PixelFilter::Box, samples: 4, seed: 0, edge_samples: 0 };
    let four = PrimaryHits::trace(&sc, &base).unwrap();
    let edged = PrimaryHits::trace(&sc, &FilmSettings { edge_samples: 64, ..base }).unwrap();
    let fine = PrimaryHits::trace(&sc, &FilmSettings { samples: 1024, ..base }).unwrap();
    let n = four.width() * four.height();
    let alpha = |h: &PrimaryHits| -> Vec<f64> {
        (0..n)
            .map(|i| h.pixel(i).iter().filter(|s| s.triangle != SampleHit::MISS).map(|s| f64::from(s.weight)).sum())
            .collect()
    };
    let rmse = |a: &[f64], b: &[f64]| (a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum::<f64>() / n as f64).sqrt();
    let (a4, a64, exact) = (alpha(&four), alpha(&edged), alpha(&fine));
    let (e4, e64) = (rmse(&a4, &exact), rmse(&a64, &exact));
    assert!(e4 > 0.01 && e64 < 0.3 * e4, "coverage RMSE: 4 samples {e4}, with edge samples {e64}");
    assert!(edged.edge_pixels() > 0 && 2 * edged.edge_pixels() < n, "{} edge pixels of {n}", edged.edge_pixels());
    let mut kept = 0;
    for i in 0..n {
        if edged.pixel(i).len() == 4 {
            assert_eq!(edged.pixel(i), four.pixel(i), "pixel {i}");
            kept += 1;
        } else {
            assert_eq!(edged.pixel(i).len(), 64);
        }
    }
    assert_eq!(kept, n - edged.edge_pixels());
    // Without edge samples the hits are laid out as before: S per pixel.
    assert_eq!(four.hits().len(), 4 * n);
    assert!(FilmSettings { edge_samples: 8, ..base }.strata().is_err());
}

/// The frustum test keeps a triangle that covers the whole view with every
/// corner outside it (a vertex-projection test would drop it), drops one
/// behind the eye and one beside the frustum, and splits by the view step's
/// facing rule.
#[test]
fn frustum_points_keep_every_triangle_that_may_show() {
    let camera = Camera::look_at(DVec3::ZERO, DVec3::new(0.0, 0.0, -1.0), DVec3::Y, 60.0, 64, 48).unwrap();
    let positions = [
        // A huge triangle across the view, at z = -2, facing the eye.
        DVec3::new(-100.0, -100.0, -2.0),
        DVec3::new(100.0, -100.0, -2.0),
        DVec3::new(0.0, 100.0, -2.0),
        // Behind the eye.
        DVec3::new(-1.0, 0.0, 1.0),
        DVec3::new(1.0, 0.0, 1.0),
        DVec3::new(0.0, 1.0, 1.0),
        // Far to the right of the view.
        DVec3::new(50.0, 0.0, -1.0),
        DVec3::new(51.0, 0.0, -1.0),
        DVec3::new(50.0, 1.0, -1.0),
        // In view, facing away from the eye (normals −z; the eye is at z = 0).
        DVec3::new(-0.1, 0.0, -3.0),
        DVec3::new(0.1, 0.0, -3.0),
        DVec3::new(0.0, 0.1, -3.0),
    ];
    let mut normals = [DVec3::Z; 12];
    normals[9..].fill(DVec3::NEG_Z);
    let materials = [0u32; 12];
    let points = ShadingPoints { positions: &positions, normals: &normals, materials: &materials, material_count: 1 };
    let triangles = [[0, 1, 2], [3, 4, 5], [6, 7, 8], [9, 10, 11]];
    let set = frustum_points(points, &triangles, &camera);
    assert_eq!(set.facing, [0, 1, 2]);
    assert_eq!(set.away, [9, 10, 11]);
}

// ---- the shadow ratio and the hybrid (render::ratio) ----

use crate::render::film::{FilmSettings, Image};
use crate::render::ratio::{RatioMode, RatioStats, ShadowRays, light_ratio, ratio_pixel_view_step, ratio_view_step};
use crate::render::reference::Visibility;

/// Shadow rays of the convergence test, and its tolerance on the ratio:
/// for a Lambertian point under a light of small solid angle the weights
/// `cos/p` vary little, so the ratio is nearly the fraction of `S` rays
/// that reach the light, of standard deviation at most `0.5/√S` = 0.0156
/// (far less with the stratified directions); 4σ.
const CONVERGENCE_RAYS: u32 = 1024;
const CONVERGENCE_TOLERANCE: f64 = 4.0 * 0.5 / 32.0;

fn shadow_rays(rays: u32) -> ShadowRays {
    ShadowRays { rays, seed: 7, visibility: Visibility::ToLight }
}

/// Every shading point of a scene (floor and occluder).
fn all_points(sc: &Scene) -> Vec<u32> {
    (0..sc.shading().len() as u32).collect()
}

/// The ratio estimate converges to the exact shadowed / unshadowed ratio of
/// Lambert's formula on the clipped light, across the penumbra.
#[test]
fn the_shadow_ratio_converges_to_the_exact_visible_fraction() {
    let x0 = 0.1;
    let sc = scene(Some(x0));
    let brdf = Lambert { albedo: [ALBEDO; 3] };
    let frame = Frame::from_normal(DVec3::Y);
    let mut partial = 0;
    for (k, x) in [-0.6, -0.3, -0.1, 0.1, 0.3, 0.5, 0.8].into_iter().enumerate() {
        let p = DVec3::new(x, 0.0, 0.1);
        let exact = exact_lambert(&sc, p, Some(x0)) / exact_lambert(&sc, p, None);
        partial += usize::from(exact > 0.05 && exact < 0.95);
        let wo = frame.to_local((sc.camera().eye() - p).normalize());
        let origin_for = |_: DVec3| p + 1e-9 * DVec3::Y;
        let rays = shadow_rays(CONVERGENCE_RAYS);
        let e = light_ratio(&sc, &sc.lights()[0], p, &frame, wo, &brdf, &origin_for, None, [k as u64, 0, 0], &rays);
        assert!(e.rays >= 1 && e.rays <= u64::from(CONVERGENCE_RAYS) && e.control == [0.0; 3]);
        for c in e.ratio {
            assert!((c - exact).abs() <= CONVERGENCE_TOLERANCE, "x = {x}: ratio {c} vs exact {exact}");
        }
    }
    assert!(partial >= 3, "the points must cross the penumbra ({partial} partial)");
}

/// Where the light is wholly visible the ratio frame is the unshadowed frame
/// bit for bit (every ray reaches the light: R = 1 exactly), and where it is
/// wholly blocked it is black (R = 0 exactly): no noise in either.
#[test]
fn the_ratio_is_exact_where_the_light_is_wholly_visible_or_wholly_blocked() {
    let order = 8;
    let tables = vec![lambert_table(order)];
    let ids = floor_vertices();
    for (occluder, blocked) in [(None, false), (Some(-3.0), true)] {
        let sc = scene(occluder);
        let (cu, ru) = radiance(&sc, &tables, LightKernel::Unshadowed(unshadowed::Kernel::new()), order);
        let mut out = vec![[0.0f32; 3]; ids.len()];
        let points = ShadingPoints::of(&sc);
        let triangles = sc.shading().triangles();
        let eye = sc.camera().eye();
        let st = ratio_view_step(
            &sc,
            points,
            triangles,
            &tables,
            &cu,
            RatioMode::Ratio,
            eye,
            &ids,
            &shadow_rays(4),
            &mut out,
        )
        .unwrap();
        assert!(st.evaluations == 81 && st.ray_evaluations == 81 && st.shadow_rays > 81, "{st:?}");
        for (&v, o) in ids.iter().zip(&out) {
            let want = if blocked { [0.0; 3] } else { ru[v as usize] };
            assert_eq!(*o, want, "vertex {v}, occluder {occluder:?}");
            assert!(blocked || o[0] > 0.0);
        }
    }
}

/// Ratio and hybrid frames, per point and per pixel, are bit-identical for
/// any thread count; the hybrid casts rays only for the points (pixels) of
/// triangles across the shadow edge, and equals the BSPVT where it casts none.
#[test]
fn ratio_and_hybrid_frames_are_deterministic_and_the_hybrid_rays_only_the_edge() {
    let sc = scene(Some(0.1));
    let order = 4;
    let tables = vec![lambert_table(order)];
    let pre = precomputed(&sc, CandidateMode::Image, 16, 0);
    let ids = all_points(&sc);
    let (cu, _) = radiance_of(&sc, &tables, LightKernel::Unshadowed(unshadowed::Kernel::new()), order, &ids);
    let (cb, rb) =
        radiance_of(&sc, &tables, LightKernel::Bspvt(bspvt::Kernel { visibility: every_light(&pre) }), order, &ids);
    let hits = PrimaryHits::trace(&sc, &FilmSettings::default()).unwrap();
    let (points, triangles, eye) = (ShadingPoints::of(&sc), sc.shading().triangles(), sc.camera().eye());
    let frame = |mode: RatioMode<'_>| {
        let mut out = vec![[0.0f32; 3]; ids.len()];
        let sv =
            ratio_view_step(&sc, points, triangles, &tables, &cu, mode, eye, &ids, &shadow_rays(8), &mut out).unwrap();
        let mut img = Image::new(0, 0);
        let sp = ratio_pixel_view_step(
            &sc,
            points,
            triangles,
            &tables,
            &cu,
            mode,
            eye,
            &hits,
            SampleShading::PerTriangle,
            &shadow_rays(8),
            &mut img,
        )
        .unwrap();
        (out, img.pixels, sv, sp)
    };
    let run = |threads: usize, mode| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| frame(mode))
    };
    let bits = |v: &[[f32; 3]]| v.iter().map(|x| x.map(f32::to_bits)).collect::<Vec<_>>();
    for mode in [RatioMode::Ratio, RatioMode::Hybrid(&cb, every_light(&pre))] {
        let (a, b) = (run(1, mode), run(2, mode));
        assert_eq!(bits(&a.0), bits(&b.0), "points, {mode:?}");
        assert_eq!(bits(&a.1), bits(&b.1), "pixels, {mode:?}");
        assert_eq!((a.2, a.3), (b.2, b.3));
    }
    let (out, _, sv, sp): (_, _, RatioStats, RatioStats) = frame(RatioMode::Hybrid(&cb, every_light(&pre)));
    for s in [sv, sp] {
        assert!(s.ray_evaluations > 0 && s.ray_evaluations < s.evaluations, "the hybrid's rays: {s:?}");
    }
    // Floor points at x = −1 (wholly lit, their triangles too) and x = 1 (in the umbra) shade as the BSPVT.
    for v in 0..81usize {
        let x = sc.geometry().positions()[v].x;
        if x.abs() > 0.99 {
            assert_eq!(out[v], rb[v], "vertex {v} at x = {x}");
        }
    }
}

/// Rays of the hybrid's convergence test and the most RMS error (relative
/// to the unoccluded value) it may keep over the points that cast rays: the
/// correction `U·(R − T)` removes the trees' error in expectation, leaving
/// the SH truncation of `B − U·T` at n = 16 and the noise of 1024 rays on
/// `V − V_tree` (measured 0.27 %, against the trees' 2.28 % at R = 8).
const HYBRID_RAYS: u32 = 1024;
const HYBRID_TOLERANCE: f64 = 0.01;

/// The hybrid's rays correct the trees: on the half-blocked floor, with
/// coarse trees (R = 8), the points across the penumbra converge to Lambert's
/// exact value, well below the BSPVT's own error there.
#[test]
fn the_hybrid_corrects_the_trees_towards_the_exact_value() {
    let x0 = 0.1;
    let sc = scene(Some(x0));
    let order = 16;
    let tables = vec![lambert_table(order)];
    let pre = precomputed(&sc, CandidateMode::Image, 8, 0);
    let ids = all_points(&sc);
    let (cu, _) = radiance_of(&sc, &tables, LightKernel::Unshadowed(unshadowed::Kernel::new()), order, &ids);
    let (cb, rb) =
        radiance_of(&sc, &tables, LightKernel::Bspvt(bspvt::Kernel { visibility: every_light(&pre) }), order, &ids);
    let mut out = vec![[0.0f32; 3]; ids.len()];
    let (points, triangles, eye) = (ShadingPoints::of(&sc), sc.shading().triangles(), sc.camera().eye());
    let mode = RatioMode::Hybrid(&cb, every_light(&pre));
    ratio_view_step(&sc, points, triangles, &tables, &cu, mode, eye, &ids, &shadow_rays(HYBRID_RAYS), &mut out)
        .unwrap();
    let (mut e_tree, mut e_hybrid, mut n) = (0.0, 0.0, 0);
    for v in 0..81usize {
        let x = sc.geometry().positions()[v];
        let (exact, full) = (exact_lambert(&sc, x, Some(x0)), exact_lambert(&sc, x, None));
        if exact > 0.02 * full && exact < 0.98 * full {
            e_tree += ((f64::from(rb[v][0]) - exact) / full).powi(2);
            e_hybrid += ((f64::from(out[v][0]) - exact) / full).powi(2);
            n += 1;
        }
    }
    let (e_tree, e_hybrid) = ((e_tree / f64::from(n)).sqrt(), (e_hybrid / f64::from(n)).sqrt());
    eprintln!("penumbra ({n} points): bspvt R = 8 RMS {e_tree:.4}, hybrid S = {HYBRID_RAYS} {e_hybrid:.4}");
    assert!(n >= 9 && e_hybrid < HYBRID_TOLERANCE && e_hybrid < 0.5 * e_tree, "{e_tree} {e_hybrid}");
}

/// A hybrid whose two light caches are of different orders is refused,
/// naming both orders.
#[test]
fn the_hybrid_refuses_caches_of_two_orders() {
    let sc = scene(Some(0.1));
    let pre = precomputed(&sc, CandidateMode::Image, 8, 0);
    let ids = all_points(&sc);
    let tables = vec![lambert_table(8)];
    let (cu, _) = radiance_of(&sc, &tables, LightKernel::Unshadowed(unshadowed::Kernel::new()), 8, &ids);
    let (cb, _) =
        radiance_of(&sc, &tables, LightKernel::Bspvt(bspvt::Kernel { visibility: every_light(&pre) }), 4, &ids);
    let mut out = vec![[0.0f32; 3]; ids.len()];
    let (points, triangles, eye) = (ShadingPoints::of(&sc), sc.shading().triangles(), sc.camera().eye());
    let mode = RatioMode::Hybrid(&cb, every_light(&pre));
    let e =
        ratio_view_step(&sc, points, triangles, &tables, &cu, mode, eye, &ids, &shadow_rays(4), &mut out).unwrap_err();
    assert_eq!(e, RenderError::CacheOrders { unshadowed: 8, bspvt: 4 }, "{e}");
}
