//! Shadow-ray throughput on the Stanford dragon (res2, 202k triangles) on a
//! floor, as in the MC reference: rays from random surface vertices (offset
//! origins) towards random points of a quad light, any-hit occlusion to
//! infinity and to the light, on a 2-thread pool (target ≥ 4 Mrays/s; results in `README.md`);
//! the same restricted to rays above the vertex's tangent plane (`d·n > 0`:
//! the only ones the MC reference and the visibility precompute cast — the
//! others start into the surface and run through the dragon's inside); and
//! the reference renderer's pattern — shadow rays from the camera's primary
//! hits in pixel order — which is far more coherent. The random orders are
//! bound by memory latency (every ray touches ~20 cache lines of a ~15 MB
//! BVH that no other ray nearby uses).
//!
//! Needs `../shared/data/meshes/dragon_vrip_res2.ply.gz`; prints a notice
//! and does nothing without it. (A minimal ASCII-PLY reader lives here because
//! the real readers are in `polylight-io`, a layer above this crate.)

use std::io::Read;
use std::path::Path;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use glam::DVec3;
use polylight_core::scene::geometry::{Accel, TriangleMesh, offset_ray_origin};
use polylight_math::rng::Pcg32;
use rayon::prelude::*;

const RAYS: usize = 200_000;
const THREADS: usize = 2;

fn load_dragon() -> Option<TriangleMesh> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/meshes/dragon_vrip_res2.ply.gz");
    let Ok(raw) = std::fs::read(&path) else {
        eprintln!("notice: {} not found; skipping the ray-casting bench", path.display());
        return None;
    };
    let mut text = String::new();
    flate2::read::GzDecoder::new(&raw[..]).read_to_string(&mut text).ok()?;
    let mut lines = text.lines();
    let (mut nv, mut nf) = (0, 0);
    for l in lines.by_ref() {
        let w: Vec<&str> = l.split_whitespace().collect();
        match w.as_slice() {
            ["element", "vertex", n] => nv = n.parse().ok()?,
            ["element", "face", n] => nf = n.parse().ok()?,
            ["end_header"] => break,
            _ => {}
        }
    }
    let mut p = Vec::with_capacity(nv);
    for l in lines.by_ref().take(nv) {
        let v: Vec<f64> = l.split_whitespace().take(3).map(|x| x.parse().unwrap()).collect();
        p.push(DVec3::new(v[0], v[1], v[2]) * 5.0);
    }
    let mut t = Vec::with_capacity(nf);
    for l in lines.take(nf) {
        let v: Vec<u64> = l.split_whitespace().skip(1).map(|x| x.parse().unwrap()).collect();
        t.push([v[0], v[1], v[2]]);
    }
    TriangleMesh::new(p, None, t).ok()
}

fn bench(c: &mut Criterion) {
    let Some(dragon) = load_dragon() else { return };
    // Floor under the claws (two triangles), as in scenes/dragon.toml.
    let mut positions = dragon.positions().to_vec();
    let mut triangles = dragon.triangles().to_vec();
    let y0 = positions.iter().map(|p| p.y).fold(f64::INFINITY, f64::min);
    let b = positions.len() as u32;
    positions.extend([
        DVec3::new(-3.0, y0, -3.0),
        DVec3::new(-3.0, y0, 3.0),
        DVec3::new(3.0, y0, 3.0),
        DVec3::new(3.0, y0, -3.0),
    ]);
    triangles.extend([[b, b + 1, b + 2], [b, b + 2, b + 3]]);
    let accel = Accel::build(&positions, &triangles);
    let mut rng = Pcg32::new(1, 2);
    let light = |u: f64, v: f64| DVec3::new(-0.9 + u, y0 + 1.5, -0.1 + 0.6 * v);
    let rays: Vec<(DVec3, DVec3, f64)> = (0..RAYS)
        .map(|_| {
            let i = (rng.next_u32() as usize) % dragon.positions().len();
            let p = dragon.positions()[i];
            let n = dragon.normals()[i];
            let q = light(rng.next_f64(), rng.next_f64());
            let d = (q - p).normalize();
            (offset_ray_origin(p, n, 0.01, d), d, (q - p).length())
        })
        .collect();
    // The reference's pattern: primary hits of the scenes/dragon.toml camera
    // (320 × 180) in pixel order, 8 light samples each.
    let cam = polylight_core::scene::camera::Camera::look_at(
        DVec3::new(0.35, 0.5 + y0, 1.35),
        DVec3::new(-0.02, 0.3 + y0, 0.0),
        DVec3::Y,
        45.0,
        320,
        180,
    )
    .unwrap();
    let mut pixel_rays = Vec::new();
    for py in 0..180 {
        for px in 0..320 {
            let d = cam.pixel_direction(px, py);
            let Some(h) = accel.closest_hit(cam.eye(), d, f64::INFINITY) else {
                continue;
            };
            let p = cam.eye() + d * h.t;
            let [a, b2, c2] = triangles[h.triangle as usize].map(|k| positions[k as usize]);
            let n = (b2 - a).cross(c2 - a).normalize();
            for _ in 0..8 {
                let q = light(rng.next_f64(), rng.next_f64());
                let dir = (q - p).normalize();
                pixel_rays.push((offset_ray_origin(p, n, 0.01, dir), dir, (q - p).length()));
            }
        }
    }
    // Front-facing random rays (d·n > 0), as the callers cast them
    // (drawn after the other sets, which stay as before).
    let mut front = Vec::with_capacity(RAYS);
    while front.len() < RAYS {
        let i = (rng.next_u32() as usize) % dragon.positions().len();
        let (p, n) = (dragon.positions()[i], dragon.normals()[i]);
        let q = light(rng.next_f64(), rng.next_f64());
        let d = (q - p).normalize();
        if d.dot(n) > 0.0 {
            front.push((offset_ray_origin(p, n, 0.01, d), d, (q - p).length()));
        }
    }
    let pool = rayon::ThreadPoolBuilder::new().num_threads(THREADS).build().unwrap();
    let blocked = rays.iter().filter(|(o, d, _)| accel.occluded(*o, *d, f64::INFINITY)).count();
    eprintln!(
        "dragon res2 + floor: {} triangles, {RAYS} shadow rays, {:.1}% blocked",
        accel.primitive_count(),
        100.0 * blocked as f64 / RAYS as f64
    );
    let mut g = c.benchmark_group("shadow_rays_dragon_res2");
    g.throughput(Throughput::Elements(RAYS as u64));
    g.sample_size(10);
    g.bench_function("occluded_to_infinity_2_threads", |bch| {
        bch.iter(|| {
            pool.install(|| {
                rays.par_iter().with_min_len(1024).filter(|(o, d, _)| accel.occluded(*o, *d, f64::INFINITY)).count()
            })
        });
    });
    g.bench_function("occluded_to_light_2_threads", |bch| {
        bch.iter(|| {
            pool.install(|| rays.par_iter().with_min_len(1024).filter(|(o, d, t)| accel.occluded(*o, *d, *t)).count())
        });
    });
    g.bench_function("front_facing_occluded_to_light_2_threads", |bch| {
        bch.iter(|| {
            pool.install(|| front.par_iter().with_min_len(1024).filter(|(o, d, t)| accel.occluded(*o, *d, *t)).count())
        });
    });
    g.finish();
    let mut g = c.benchmark_group("shadow_rays_dragon_res2_pixel_order");
    g.throughput(Throughput::Elements(pixel_rays.len() as u64));
    g.sample_size(10);
    g.bench_function("occluded_to_infinity_2_threads", |bch| {
        bch.iter(|| {
            pool.install(|| {
                pixel_rays
                    .par_iter()
                    .with_min_len(1024)
                    .filter(|(o, d, _)| accel.occluded(*o, *d, f64::INFINITY))
                    .count()
            })
        });
    });
    g.bench_function("occluded_to_light_2_threads", |bch| {
        bch.iter(|| {
            pool.install(|| {
                pixel_rays.par_iter().with_min_len(1024).filter(|(o, d, t)| accel.occluded(*o, *d, *t)).count()
            })
        });
    });
    g.finish();
    let mut g = c.benchmark_group("closest_hit_dragon_res2");
    g.throughput(Throughput::Elements(RAYS as u64));
    g.sample_size(10);
    g.bench_function("closest_hit_2_threads", |bch| {
        bch.iter(|| {
            pool.install(|| {
                rays.par_iter()
                    .with_min_len(1024)
                    .filter(|(o, d, _)| accel.closest_hit(*o, *d, f64::INFINITY).is_some())
                    .count()
            })
        });
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
