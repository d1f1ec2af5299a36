//! `polylight bench`: the time-per-frame table of `polylight paper` without
//! the reference, images or report — the performance targets as one
//! command. Same scene, caches and timing as `paper` (shading every vertex
//! the camera sees; light step = new light, view step = new camera), each
//! frame repeated with the methods interleaved and the median reported; all
//! ratios come from this one run.

use crate::cmd::paper::{PaperArgs, effective_scene, precomputed};
use crate::pipeline::{brdf_tables, sh_frame, visible_vertices};
use anyhow::{Context, Result, bail};
use polylight_core::brdf::sh_projection::ProjectionSettings;
use polylight_core::film::PrimaryHits;
use polylight_core::render::{ShInputs, ShMethod};
use polylight_io::scene_desc::load_scene;
use polylight_math::sh::GauntTable;

/// Median of `v` (upper median for even lengths; `v` non-empty).
fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

struct Row {
    method: ShMethod,
    order: usize,
    light_ms: f64,
    view_ms: f64,
    gather_ms: f64,
    pieces: f64,
    integrated: f64,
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
    if args.quick && args.vis.resolution == polylight_core::visibility::precompute::DEFAULT_RESOLUTION {
        args.vis.resolution = 8;
    }
    for &n in &args.orders {
        if !(1..=16).contains(&n) {
            bail!("--orders: {n} is outside 1..=16 (SH visibility of the baseline is stored up to 16)");
        }
    }
    let pool = rayon::ThreadPoolBuilder::new().num_threads(args.threads).build()?;
    let threads = pool.current_num_threads();
    pool.install(|| bench(&args, &methods, threads))
}

fn bench(args: &PaperArgs, methods: &[ShMethod], threads: usize) -> Result<()> {
    std::fs::create_dir_all(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    let (scene_path, _) = effective_scene(args)?;
    let loaded = load_scene(&scene_path).with_context(|| {
        format!("loading {} (for the default dragon scene, run scripts/fetch_assets.sh first)", args.scene.display())
    })?;
    let scene = &loaded.scene;
    let max_order = args.orders.iter().copied().max().unwrap_or(4);
    let (pre, _, _) = precomputed(&loaded, &args.out.join("scene.bspvt"), &args.vis.settings(max_order))?;
    let tables = brdf_tables(
        &loaded,
        &scene_path,
        Some(&args.out),
        ProjectionSettings { order: max_order, ..ProjectionSettings::default() },
    )?;
    let hits = PrimaryHits::trace(scene);
    let visible = visible_vertices(&loaded, &hits);
    let frames = args.frames.max(1);
    let mut rows = Vec::new();
    for &order in &args.orders {
        let gaunt = GauntTable::new(order);
        let inputs = ShInputs {
            scene,
            tables: &tables,
            trees: Some(&pre.trees),
            visibility_sh: pre.sh.as_ref(),
            gaunt: Some(&gaunt),
        };
        // Frames interleave the methods (B W U B W U …), so a change of load on
        // a shared machine hits all three alike and the ratios stay fair.
        let mut times: Vec<[Vec<f64>; 3]> = vec![Default::default(); methods.len()];
        let mut stats = vec![polylight_core::integrator::sh::LightStepStats::default(); methods.len()];
        for _ in 0..frames {
            for (k, &method) in methods.iter().enumerate() {
                let (_, cache, t) = sh_frame(&inputs, method, order, &hits, &visible)?;
                times[k][0].push(t.light_s * 1e3);
                times[k][1].push(t.view_s * 1e3);
                times[k][2].push(t.gather_s * 1e3);
                stats[k] = cache.stats;
            }
        }
        let nv = visible.len().max(1) as f64;
        for (k, [ls, vs, gs]) in times.into_iter().enumerate() {
            rows.push(Row {
                method: methods[k],
                order,
                light_ms: median(ls),
                view_ms: median(vs),
                gather_ms: median(gs),
                pieces: f64::from(stats[k].pieces) / nv,
                integrated: f64::from(stats[k].integrated) / nv,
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
        "| method | n | light step | view step | frame | gather | frame / Wang | frame / unshadowed | pieces / vertex | integrated / vertex |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|");
    let frame = |m: ShMethod, n: usize| {
        rows.iter().find(|r| r.method == m && r.order == n).map(|r| r.light_ms + r.view_ms).unwrap_or(f64::NAN)
    };
    for r in &rows {
        let f = r.light_ms + r.view_ms;
        println!(
            "| {} | {} | {:.1} ms | {:.2} ms | {:.1} ms | {:.1} ms | {:.3} | {:.2} | {:.2} | {:.2} |",
            r.method.name(),
            r.order,
            r.light_ms,
            r.view_ms,
            f,
            r.gather_ms,
            f / frame(ShMethod::Wang, r.order),
            f / frame(ShMethod::Unshadowed, r.order),
            r.pieces,
            r.integrated
        );
    }
    Ok(())
}
