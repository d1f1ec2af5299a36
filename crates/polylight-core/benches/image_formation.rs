//! Image formation of the per-vertex methods (`cargo bench -p polylight-core
//! --bench image_formation`): per-point radiance → 1280 × 720 image from
//! cached primary hits, box filter, S = 4 samples per pixel, on a 2-thread
//! pool (target ≤ 15 ms per frame; results in `README.md`). Timed: the
//! per-frame gather through the [`GatherPlan`] (what the renderer runs), the
//! direct per-sample gather it replaces, and building the plan (once per
//! camera). The scene is synthetic — a 241² floor grid and a 128 × 64 UV
//! sphere in front of it, so pixels see interiors, silhouettes and
//! background — and needs no data files.

use std::sync::Arc;

use criterion::{Criterion, criterion_group, criterion_main};
use glam::DVec3;
use polylight_core::brdf::{Brdf, Lambert};
use polylight_core::render::film::{FilmSettings, GatherPlan, PixelFilter, PrimaryHits};
use polylight_core::scene::camera::Camera;
use polylight_core::scene::geometry::TriangleMesh;
use polylight_core::scene::light::PolygonLight;
use polylight_core::scene::{Material, Scene};
use std::hint::black_box;

const THREADS: usize = 2;
const WIDTH: usize = 1280;
const HEIGHT: usize = 720;
const SAMPLES: u32 = 4;

fn floor(n: usize, s: f64) -> TriangleMesh {
    let p = (0..=n)
        .flat_map(|j| (0..=n).map(move |i| (i, j)))
        .map(|(i, j)| DVec3::new(-s + 2.0 * s * i as f64 / n as f64, 0.0, -s + 2.0 * s * j as f64 / n as f64))
        .collect();
    let idx = |i: usize, j: usize| (j * (n + 1) + i) as u64;
    let t = (0..n)
        .flat_map(|j| (0..n).map(move |i| (i, j)))
        .flat_map(|(i, j)| {
            [[idx(i, j), idx(i, j + 1), idx(i + 1, j + 1)], [idx(i, j), idx(i + 1, j + 1), idx(i + 1, j)]]
        })
        .collect();
    TriangleMesh::new(p, None, t).unwrap()
}

fn sphere(nu: usize, nv: usize, c: DVec3, r: f64) -> TriangleMesh {
    let mut p = vec![c + DVec3::Y * r, c - DVec3::Y * r];
    for j in 1..nv {
        let th = std::f64::consts::PI * j as f64 / nv as f64;
        for i in 0..nu {
            let ph = std::f64::consts::TAU * i as f64 / nu as f64;
            p.push(c + r * DVec3::new(th.sin() * ph.cos(), th.cos(), th.sin() * ph.sin()));
        }
    }
    let ring = |j: usize, i: usize| (2 + (j - 1) * nu + i % nu) as u64;
    let mut t = Vec::new();
    for i in 0..nu {
        t.push([0, ring(1, i + 1), ring(1, i)]);
        t.push([1, ring(nv - 1, i), ring(nv - 1, i + 1)]);
        for j in 1..nv - 1 {
            t.push([ring(j, i), ring(j, i + 1), ring(j + 1, i + 1)]);
            t.push([ring(j, i), ring(j + 1, i + 1), ring(j + 1, i)]);
        }
    }
    TriangleMesh::new(p, None, t).unwrap()
}

fn bench(c: &mut Criterion) {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(THREADS).build().unwrap();
    let camera =
        Camera::look_at(DVec3::new(0.0, 1.2, 3.0), DVec3::new(0.0, 0.3, 0.0), DVec3::Y, 45.0, WIDTH, HEIGHT).unwrap();
    let brdf: Arc<dyn Brdf> = Arc::new(Lambert { albedo: [0.7; 3] });
    let materials = vec![Material { name: "white".into(), brdf }];
    let light_v = vec![
        DVec3::new(-0.5, 2.0, -0.5),
        DVec3::new(0.5, 2.0, -0.5),
        DVec3::new(0.5, 2.0, 0.5),
        DVec3::new(-0.5, 2.0, 0.5),
    ];
    let light = PolygonLight::new(light_v, [1.0; 3], false).unwrap();
    let meshes = vec![(floor(240, 3.0), 0), (sphere(128, 64, DVec3::new(0.0, 0.5, 0.0), 0.5), 0)];
    let scene = Scene::new(camera, materials, meshes, vec![light]).unwrap();
    let film = FilmSettings { filter: PixelFilter::Box, samples: SAMPLES, seed: 0, edge_samples: 0 };
    let triangles = scene.shading().triangles();
    let hits = pool.install(|| PrimaryHits::trace(&scene, &film)).unwrap();
    let radiance: Vec<[f32; 3]> =
        (0..scene.shading().len()).map(|v| [(v % 7) as f32 * 0.1, (v % 5) as f32 * 0.2, (v % 3) as f32]).collect();
    let plan = pool.install(|| GatherPlan::new(&hits, triangles));
    eprintln!(
        "{WIDTH}×{HEIGHT}, S = {SAMPLES}: {} points, {} triangles, {:.2} plan terms per pixel",
        scene.shading().len(),
        triangles.len(),
        plan.terms() as f64 / (WIDTH * HEIGHT) as f64
    );
    let mut g = c.benchmark_group("image_formation_1280x720_s4");
    g.sample_size(30);
    let mut img = plan.gather(&radiance);
    g.bench_function("plan_gather", |b| b.iter(|| pool.install(|| plan.gather_into(black_box(&radiance), &mut img))));
    g.bench_function("direct_gather", |b| b.iter(|| pool.install(|| black_box(hits.gather(triangles, &radiance)))));
    g.bench_function("plan_build", |b| b.iter(|| pool.install(|| black_box(GatherPlan::new(&hits, triangles)))));
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
