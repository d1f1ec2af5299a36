//! Criterion benchmark of the BRDF SH projection (`docs/method.md` §4): a MERL-layout
//! table (tabulated from the fruitwood-241 Ngan fit, so no data file is
//! needed) projected at n = 16 with 90 view bins and the default grid of `docs/method.md` §4.2
//! (N_θ = 256, N_φ = 512), nearest and trilinear lookups.
//! `cargo bench -p polylight-core --bench brdf_projection`
//! The end-to-end load + project time of a real file is printed by
//! `polylight brdf project FILE --order 16 --json OUT`.

use criterion::{Criterion, criterion_group, criterion_main};
use polylight_core::brdf::sh_projection::{BrdfShTable, ProjectionSettings};
use polylight_core::brdf::{MerlLookup, MerlTable, NganFit};
use polylight_core::progress::NoProgress;
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let table = MerlTable::tabulate(&NganFit::fruitwood_241(), MerlLookup::Nearest);
    let mut group = c.benchmark_group("brdf_projection");
    group.sample_size(10);
    for lookup in [MerlLookup::Nearest, MerlLookup::Trilinear] {
        let t = table.clone().with_lookup(lookup);
        group.bench_function(format!("merl_{}_n16_90bins", lookup.name()), |b| {
            b.iter(|| {
                BrdfShTable::project(black_box(&t), ProjectionSettings::default(), &NoProgress).expect("valid settings")
            })
        });
    }
    group.bench_function("tabulate_merl", |b| {
        b.iter(|| MerlTable::tabulate(black_box(&NganFit::fruitwood_241()), MerlLookup::Nearest))
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
