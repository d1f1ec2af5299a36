//! Prints real-Gaunt table sizes and build times: `cargo run --release -p polylight-math --example gaunt_stats`
use polylight_math::sh::GauntTable;
use std::time::Instant;

fn main() {
    println!("| n | ordered non-zero triples | stored terms | n^5 | build ms |");
    println!("|---|---|---|---|---|");
    for n in [4usize, 8, 16] {
        let t0 = Instant::now();
        let t = GauntTable::new(n);
        let ms = t0.elapsed().as_secs_f64() * 1e3;
        println!("| {n} | {} | {} | {} | {ms:.1} |", t.ordered_count(), t.terms(), n.pow(5));
    }
}
