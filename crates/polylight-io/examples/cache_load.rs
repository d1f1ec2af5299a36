//! Loads a visibility cache (`polylight precompute` output) `N` times and
//! prints each load's time and the median (`docs/perf.md` § Loading a cache):
//!
//! ```text
//! cargo run --release -p polylight-io --example cache_load -- scene.bspvt [N]
//! ```
//!
//! A load is what `render`, `view` and `bench` do with the file before the
//! first frame: map (or read) it, check the container and the checksum,
//! decode and validate every tree and the SH visibility.

use std::time::Instant;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let path = std::path::PathBuf::from(args.next().ok_or("usage: cache_load FILE [N]")?);
    let n: usize = args.next().map_or(Ok(5), |s| s.parse())?;
    let mut times = Vec::with_capacity(n);
    for _ in 0..n.max(1) {
        let t = Instant::now();
        let (pre, key, ..) = polylight_io::bspvt_cache::read_bspvt_cache(&path, None)?;
        let dt = t.elapsed().as_secs_f64();
        let mapped = if pre.trees.is_shared() { "in place" } else { "copied" };
        println!("{:.3} s  {} points, {} nodes, trees {mapped}", dt, key.end - key.start, pre.trees.nodes().len());
        times.push(dt);
    }
    times.sort_by(f64::total_cmp);
    println!("median {:.3} s over {} loads", times[times.len() / 2], times.len());
    Ok(())
}
