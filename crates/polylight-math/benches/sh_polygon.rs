//! Criterion benchmark of the analytic SH polygon integral (issue: foundation).
//! `cargo bench -p polylight-math --bench sh_polygon`

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use polylight_math::DVec3;
use polylight_math::shint::ShPolygonIntegrator;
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
            group.bench_with_input(
                BenchmarkId::new(format!("n{order}"), format!("{m}v")),
                &p,
                |b, p| b.iter(|| integ.integrate(black_box(p), black_box(&mut out))),
            );
        }
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
