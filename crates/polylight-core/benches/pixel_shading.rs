//! The per-pixel view step's kernel (`cargo bench -p polylight-core --bench
//! pixel_shading`): one sample of a three-corner triangle and one light,
//! `methods::sh::shade_view_corners_with`, at n = 4, 8, 16, as the
//! renderer runs it (inside `polylight_math::simd::dispatch`, fused on
//! machines with AVX2 and FMA). Each iteration shades `SAMPLES` samples whose corners
//! are drawn from a pool of `POOL` light vectors (so they come from L2, as
//! neighbouring triangles' corners do in a frame); one thread. The frame
//! target (camera-only pixel frame at n = 8 ≤ 50 ms on 2 cores) is measured
//! by `polylight bench`; this isolates the kernel's share.

use criterion::{Criterion, criterion_group, criterion_main};
use polylight_core::methods::sh::{ViewCorner, shade_view_corners_with};
use polylight_math::rng::Pcg32;
use polylight_math::simd::{Kernel, Madd, dispatch};
use std::hint::black_box;

const SAMPLES: usize = 4096;
const POOL: usize = 512;

struct Sample {
    corners: [usize; 3],
    weights: [f64; 3],
    azimuths: [(f64, f64); 3],
    u: f64,
}

struct Batch<'a> {
    order: usize,
    pool: &'a [Vec<f64>],
    fa: &'a [[f64; 3]],
    fb: &'a [[f64; 3]],
    samples: &'a [Sample],
}

impl Kernel for Batch<'_> {
    type Output = [f64; 3];
    #[inline(always)]
    fn run<M: Madd>(self) -> [f64; 3] {
        let mut sum = [0.0; 3];
        for s in self.samples {
            let corners: [ViewCorner<'_>; 3] = std::array::from_fn(|i| ViewCorner {
                weight: s.weights[i],
                azimuth: s.azimuths[i],
                s: &self.pool[s.corners[i]],
            });
            let r = shade_view_corners_with::<M, 3>(self.order, &corners, self.fa, self.fb, s.u);
            for c in 0..3 {
                sum[c] += r[c];
            }
        }
        sum
    }
}

fn bench(c: &mut Criterion) {
    let mut rng = Pcg32::new(5, 11);
    let mut g = c.benchmark_group("pixel_shading_4096_samples");
    for order in [4usize, 8, 16] {
        let n2 = order * order;
        let tri = order * (order + 1) / 2;
        let pool: Vec<Vec<f64>> = (0..POOL).map(|_| (0..n2).map(|_| rng.next_f64() - 0.5).collect()).collect();
        let mut table =
            || -> Vec<[f64; 3]> { (0..tri).map(|_| [rng.next_f64(), rng.next_f64(), rng.next_f64()]).collect() };
        let (fa, fb) = (table(), table());
        let samples: Vec<Sample> = (0..SAMPLES)
            .map(|_| {
                let (p, q) = (rng.next_f64(), rng.next_f64());
                let alpha: [f64; 3] = std::array::from_fn(|_| std::f64::consts::TAU * rng.next_f64());
                Sample {
                    corners: std::array::from_fn(|_| (rng.next_u32() as usize) % POOL),
                    weights: [1.0 - p * q - (1.0 - p) * q, p * q, (1.0 - p) * q],
                    azimuths: alpha.map(|a| (a.cos(), a.sin())),
                    u: rng.next_f64(),
                }
            })
            .collect();
        g.bench_function(format!("n{order}"), |b| {
            b.iter(|| {
                black_box(dispatch(Batch { order, pool: &pool, fa: &fa, fb: &fb, samples: black_box(&samples) }))
            });
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
