//! `polylight bench`: the time-per-frame table of `polylight paper` without
//! the reference, images or report — the performance targets as one
//! command. Same scene, caches and timing as `paper` (shading every vertex
//! the camera sees; light step = new light, view step = new camera), each
//! frame repeated with the methods interleaved and the median reported; all
//! ratios come from this one run.

use crate::cmd::paper::{PaperArgs, check_common, median, prepare, time_interleaved};
use anyhow::{Result, bail};
use polylight_core::render::{ShInputs, ShMethod};
use polylight_math::sh::GauntTable;

struct Row {
    method: ShMethod,
    order: usize,
    light_ms: f64,
    view_ms: f64,
    gather_ms: f64,
    pieces: f64,
    integrated: f64,
    edges: f64,
}

#[derive(Debug, clap::Args)]
pub struct BenchArgs {
    #[command(flatten)]
    pub paper: PaperArgs,
    /// Methods to time (ratios to a method not timed print as NaN).
    #[arg(long, value_delimiter = ',', default_value = "bspvt,wang,unshadowed")]
    pub methods: Vec<String>,
}

/// Runs the benchmark with `paper`'s options (`--spp`, `--crop` are ignored).
///
/// # Errors
/// Scene, cache or rendering failures; an unknown method name.
pub fn run(args: BenchArgs) -> Result<()> {
    let mut methods = Vec::new();
    for m in &args.methods {
        methods.push(match m.as_str() {
            "bspvt" => ShMethod::Bspvt,
            "wang" => ShMethod::Wang,
            "unshadowed" => ShMethod::Unshadowed,
            other => bail!("--methods: unknown method {other:?} (expected bspvt, wang or unshadowed)"),
        });
    }
    let mut args = args.paper;
    check_common(&mut args)?;
    let pool = rayon::ThreadPoolBuilder::new().num_threads(args.threads).build()?;
    let threads = pool.current_num_threads();
    pool.install(|| bench(&args, &methods, threads))
}

fn bench(args: &PaperArgs, methods: &[ShMethod], threads: usize) -> Result<()> {
    let prepared = prepare(args, false)?;
    let (scene, pre, visible) = (&prepared.loaded.scene, &prepared.pre, &prepared.visible);
    let frames = args.frames.max(1);
    let mut rows = Vec::new();
    for &order in &args.orders {
        let gaunt = GauntTable::new(order);
        let inputs = ShInputs {
            scene,
            tables: &prepared.tables,
            trees: Some(&pre.trees),
            visibility_sh: pre.sh.as_ref(),
            gaunt: Some(&gaunt),
        };
        let nv = visible.len().max(1) as f64;
        for (&method, t) in methods.iter().zip(time_interleaved(&inputs, methods, order, frames, &prepared)?) {
            let stats = t.last.1.stats;
            rows.push(Row {
                method,
                order,
                light_ms: median(t.light_s) * 1e3,
                view_ms: median(t.view_s) * 1e3,
                gather_ms: median(t.gather_s) * 1e3,
                pieces: f64::from(stats.pieces) / nv,
                integrated: f64::from(stats.integrated) / nv,
                edges: f64::from(stats.edges) / nv,
            });
        }
    }
    println!(
        "{} vertices seen of {}, {}×{}, {threads} threads, median of {frames} frames",
        visible.len(),
        scene.positions().len(),
        scene.camera().width(),
        scene.camera().height()
    );
    println!(
        "| method | n | light step | view step | frame | gather | frame / Wang | frame / unshadowed | pieces / vertex | integrated / vertex | edges / vertex |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|");
    let frame = |m: ShMethod, n: usize| {
        rows.iter().find(|r| r.method == m && r.order == n).map(|r| r.light_ms + r.view_ms).unwrap_or(f64::NAN)
    };
    for r in &rows {
        let f = r.light_ms + r.view_ms;
        println!(
            "| {} | {} | {:.1} ms | {:.2} ms | {:.1} ms | {:.1} ms | {} | {} | {:.2} | {:.2} | {:.2} |",
            r.method.name(),
            r.order,
            r.light_ms,
            r.view_ms,
            f,
            r.gather_ms,
            ratio(f, frame(ShMethod::Wang, r.order), 3),
            ratio(f, frame(ShMethod::Unshadowed, r.order), 2),
            r.pieces,
            r.integrated,
            r.edges
        );
    }
    Ok(())
}

/// `a / b` with `digits` decimals, or "–" when `b` was not measured (its
/// method not in `--methods`).
fn ratio(a: f64, b: f64, digits: usize) -> String {
    if b.is_finite() { format!("{:.digits$}", a / b) } else { "–".to_string() }
}
