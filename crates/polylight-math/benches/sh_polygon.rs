//! Criterion benchmark of the analytic SH polygon integral (`docs/method.md` §3; targets and results in `README.md`).
//! `cargo bench -p polylight-math --bench sh_polygon`

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use polylight_math::DVec3;
use polylight_math::sh::LobeSet;
use polylight_math::shint::{PolygonGeometry, ShPolygonIntegrator, ZonalScratch};
use polylight_math::sphere::SphericalPolygon;
use std::hint::black_box;

fn polygon(m: usize) -> SphericalPolygon {
    let pts: Vec<DVec3> = (0..m)
        .map(|k| {
            let a = 2.0 * std::f64::consts::PI * k as f64 / m as f64 + 0.1;
            DVec3::new(0.3 + 0.5 * a.cos(), -0.2 + 0.5 * a.sin(), 1.0).normalize()
        })
        .collect();
    SphericalPolygon::new(&pts).expect("regular polygon")
}

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("sh_polygon_integral");
    for order in [4usize, 8, 16] {
        for m in [3usize, 4, 8] {
            let p = polygon(m);
            let mut integ = ShPolygonIntegrator::new(order);
            let mut out = vec![0.0; order * order];
            group.bench_with_input(BenchmarkId::new(format!("n{order}"), format!("{m}v")), &p, |b, p| {
                b.iter(|| integ.integrate(black_box(p), black_box(&mut out)))
            });
        }
    }
    group.finish();

    // The per-axis recurrence (one lobe at a time), for the speed-up of the
    // batched all-lobes form at equal work (quad, all 2n−1 lobes).
    let mut group = c.benchmark_group("zonal_lobes_quad");
    for order in [4usize, 8, 16] {
        let p = polygon(4);
        let mut g = PolygonGeometry::default();
        g.set(p.vertices());
        let lobes = &LobeSet::shared().directions()[..2 * order - 1];
        let mut out = vec![0.0; order * lobes.len()];
        let mut scratch = ZonalScratch::default();
        group.bench_function(BenchmarkId::new("batched", order), |b| {
            b.iter(|| g.zonal_integrals_lobes(black_box(lobes), order, &mut scratch, &mut out))
        });
        group.bench_function(BenchmarkId::new("per_axis", order), |b| {
            b.iter(|| {
                for (i, w) in lobes.iter().enumerate() {
                    g.zonal_integrals(black_box(*w), order, &mut out[i * order..(i + 1) * order]);
                }
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
