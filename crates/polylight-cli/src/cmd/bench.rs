//! `polylight bench`: the time-per-frame table of `polylight paper` without
//! the reference, images or report. Same scene, caches and timing as
//! `paper` (shading every vertex the camera sees; light step = new light,
//! view step = new camera), each frame repeated with the methods interleaved
//! and the median reported; all ratios come from this one run. Every
//! shading mode of `--shading` is timed (the pixel mode's light step is the
//! vertex mode's; its view step runs per pixel — per sample in `sample`
//! mode — and its "gather" column is a copy of the finished image).

use crate::choice;
use crate::cmd::paper::PaperArgs;
use crate::progress::Stderr;
use anyhow::{Result, bail};
use polylight_core::methods::{Role, ShMethod};
use polylight_core::render::ShadingMode;
use polylight_engine::{Change, Method};
use polylight_lab::experiment::{self, MethodFrames, median};

#[derive(Debug, clap::Args)]
pub struct BenchArgs {
    #[command(flatten)]
    pub paper: PaperArgs,
    /// Methods to time (ratios to a method not timed print as –): any but
    /// `reference`, e.g. `bspvt,unshadowed,ratio,hybrid`.
    #[arg(long, value_delimiter = ',', value_parser = choice::parser::<Method>(), default_value = "bspvt,wang,unshadowed")]
    pub methods: Vec<Method>,
}

/// One row of the table.
struct Row {
    order: usize,
    frames: MethodFrames,
}

/// Runs the benchmark with `paper`'s options (`--spp`, `--crop` are ignored).
///
/// # Errors
/// Scene, cache or rendering failures.
pub fn run(args: BenchArgs) -> Result<()> {
    let settings = args.paper.settings()?;
    settings.validate()?;
    if args.methods.contains(&Method::Reference) {
        bail!("--methods: `reference` has no frames to time (`polylight paper` times it)");
    }
    if args.paper.shadow_rays == 0 {
        bail!("--shadow-rays must be at least 1");
    }
    let pool = crate::pool(args.paper.threads)?;
    let threads = pool.current_num_threads();
    let reporter = Stderr { quiet: args.paper.quiet };
    let (rows, visible, vertices, (w, h)) = pool.install(|| -> Result<_> {
        let mut prepared = experiment::prepare(&settings, &reporter)?;
        if args.methods.contains(&Method::Hybrid) {
            let hybrid =
                prepared.renderer.settings().changed_by(&Change { method: Some(Method::Hybrid), ..Change::default() });
            prepared.renderer.load_visibility_for(&hybrid, None)?;
        }
        prepared.renderer.apply(Change { shadow_rays: Some(args.paper.shadow_rays), ..Change::default() })?;
        let mut rows = Vec::new();
        for &order in &settings.orders {
            let timed = experiment::time_frames(
                &mut prepared.renderer,
                &args.methods,
                order,
                settings.frames,
                &settings.shadings,
            )?;
            for frames in timed {
                rows.push(Row { order, frames });
            }
        }
        let r = &mut prepared.renderer;
        let cam = *r.scene().camera();
        let vertices = r.geometry().positions().len();
        Ok((rows, r.visible_points()?.len(), vertices, (cam.width(), cam.height())))
    })?;
    println!("{visible} vertices seen of {vertices}, {w}×{h}, {threads} threads, median of {} frames", settings.frames);
    // The ratio columns: against the first registered baseline and floor.
    let baseline = ShMethod::with_role(Role::Baseline).next().map(Method::Sh);
    let floor = ShMethod::with_role(Role::Floor).next().map(Method::Sh);
    let name = |m: Option<Method>| m.map_or("–", |m| m.name());
    println!(
        "| method | shading | n | light step | view step | frame | gather | frame / {} | frame / {} | pieces / vertex | integrated / vertex | edges / vertex |",
        name(baseline),
        name(floor)
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|");
    let frame = |r: &Row| median(&r.frames.light_s) * 1e3 + median(&r.frames.view_s) * 1e3;
    let of = |m: Option<Method>, s: ShadingMode, n: usize| {
        rows.iter().find(|r| Some(r.frames.method) == m && r.frames.shading == s && r.order == n).map(frame)
    };
    let nv = visible.max(1) as f64;
    for r in &rows {
        let f = frame(r);
        let work = r.frames.last.light;
        println!(
            "| {} | {} | {} | {:.1} ms | {:.2} ms | {:.1} ms | {:.1} ms | {} | {} | {:.2} | {:.2} | {:.2} |",
            r.frames.method,
            r.frames.shading,
            r.order,
            median(&r.frames.light_s) * 1e3,
            median(&r.frames.view_s) * 1e3,
            f,
            median(&r.frames.gather_s) * 1e3,
            ratio(f, of(baseline, r.frames.shading, r.order), 3),
            ratio(f, of(floor, r.frames.shading, r.order), 2),
            f64::from(work.pieces) / nv,
            f64::from(work.integrated) / nv,
            f64::from(work.edges) / nv
        );
    }
    Ok(())
}

/// `a / b` with `digits` decimals, or "–" when `b` was not measured (its
/// method not in `--methods`).
fn ratio(a: f64, b: Option<f64>, digits: usize) -> String {
    b.map_or_else(|| "–".to_string(), |b| format!("{:.digits$}", a / b))
}
