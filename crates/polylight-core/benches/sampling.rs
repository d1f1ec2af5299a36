//! Throughput of the spherical-polygon light sampler (`cargo bench -p
//! polylight-core --bench sampling`): construction per shading point plus
//! 16 samples, as the MC reference uses it, for each strategy.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use glam::DVec3;
use polylight_core::sampling::{SamplingStrategy, SphericalPolygonSampler};
use polylight_math::rng::Pcg32;
use std::hint::black_box;

const SAMPLES_PER_POINT: usize = 16;

fn bench(c: &mut Criterion) {
    let quad = [
        DVec3::new(-1.0, 1.0, -1.0),
        DVec3::new(-1.0, 1.0, 1.0),
        DVec3::new(1.0, 1.0, 1.0),
        DVec3::new(1.0, 1.0, -1.0),
    ];
    let mut g = c.benchmark_group("sampler");
    g.throughput(Throughput::Elements(SAMPLES_PER_POINT as u64));
    for strat in [SamplingStrategy::Rectangle, SamplingStrategy::Triangles, SamplingStrategy::Area] {
        g.bench_function(format!("quad_{strat:?}_new+16"), |b| {
            let mut rng = Pcg32::from_key(&[1]);
            b.iter(|| {
                let o = DVec3::new(rng.next_f64() - 0.5, 0.2 * rng.next_f64(), rng.next_f64() - 0.5);
                let s = SphericalPolygonSampler::with_strategy(&quad, o, strat).unwrap();
                let mut acc = 0.0;
                for _ in 0..SAMPLES_PER_POINT {
                    let ls = s.sample([rng.next_f64(), rng.next_f64()]).unwrap();
                    acc += ls.direction.y * ls.pdf_sa;
                }
                black_box(acc)
            });
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
