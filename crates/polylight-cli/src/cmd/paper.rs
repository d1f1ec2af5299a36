//! `polylight paper`: the paper's experiment as one command (seed paper §4,
//! Fig. 2 and Table 1) — precompute (cached), the Monte Carlo reference, the
//! proposed BSPVT method and the Wang et al. baseline at several SH orders,
//! then `report.md`, `results.json`, figures and a plot in one folder.

use crate::cmd::precompute::VisibilityArgs;
use crate::pipeline::{brdf_tables, sh_frame, visible_vertices};
use anyhow::{Context, Result, bail};
use clap::Args;
use polylight_core::brdf::sh_projection::ProjectionSettings;
use polylight_core::film::{Image, PrimaryHits};
use polylight_core::integrator::reference::{ReferenceSettings, render_per_pixel, render_per_vertex};
use polylight_core::metrics::{Comparison, compare, error_heatmap};
use polylight_core::progress::Progress;
use polylight_core::render::{LightCache, ShInputs, ShMethod};
use polylight_core::tonemap::{Rgb8Image, ToneMap};
use polylight_core::visibility::{Precomputed, precompute, scene_ray_origins, scene_vertex_input};
use polylight_io::atomic::write_bytes_atomic;
use polylight_io::bspvt_cache::{geometry_hash, read_bspvt_cache, write_bspvt_cache};
use polylight_io::cache::InputHasher;
use polylight_io::figure::{Crop, FigureStyle, Panel, compose, draw_text};
use polylight_io::image::{read_exr, write_exr, write_png, write_rgb8_png};
use polylight_io::scene_desc::{LoadedScene, load_scene};
use polylight_math::sh::GauntTable;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The paper's own numbers (seed paper §4): RMSE at n = 4 and Table 1.
const PAPER_RMSE: [(&str, f64); 2] = [("proposed", 1.676e-2), ("Wang et al.", 1.894e-2)];
const PAPER_TABLE1: [(usize, &str, &str); 3] =
    [(4, "1.4–2.0 s", "400–500 ms"), (8, "4.6–5.2 s", "4.5–5.1 s"), (16, "18 s", "92 s")];

#[derive(Debug, Args)]
pub struct PaperArgs {
    /// Scene file (default: the dragon scene of the repository).
    #[arg(long, default_value = "scenes/dragon.toml")]
    pub scene: PathBuf,
    /// A MERL .binary(.gz) file for the dragon's material (overrides the scene's `wood`
    /// material, e.g. the real fruitwood-241.binary).
    #[arg(long)]
    pub brdf: Option<PathBuf>,
    /// A mesh file replacing the scene's first mesh (the dragon).
    #[arg(long)]
    pub mesh: Option<PathBuf>,
    /// SH orders to compare.
    #[arg(long, value_delimiter = ',', default_value = "4,8,16")]
    pub orders: Vec<usize>,
    /// Samples per pixel of the Monte Carlo reference (a perfect square).
    #[arg(long, default_value_t = 256)]
    pub spp: u32,
    /// Output folder.
    #[arg(short, long, default_value = "out/paper")]
    pub out: PathBuf,
    /// Timed repetitions of each frame (the median is reported). Each method
    /// reuses its light-cache buffers from frame to frame, so only its first
    /// frame allocates them.
    #[arg(long, default_value_t = 3)]
    pub frames: usize,
    /// Small and fast: dragon res3 at 480×270, 16 spp, cube maps R = 8 (finishes in
    /// under two minutes on 2 cores).
    #[arg(long)]
    pub quick: bool,
    /// Worker threads (0 = all cores).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Zoomed crop for the figure, `x,y,w,h` in pixels of the full frame
    /// (default: under the dragon's front claws in the default scene).
    #[arg(long, value_delimiter = ',')]
    pub crop: Option<Vec<usize>>,
    #[command(flatten)]
    pub vis: VisibilityArgs,
}

struct Bar(indicatif::ProgressBar);
impl Progress for Bar {
    fn inc(&self, n: u64) {
        self.0.inc(n);
    }
}
fn bar(len: u64, what: &str) -> Bar {
    if !std::io::stderr().is_terminal() {
        return Bar(indicatif::ProgressBar::hidden());
    }
    let b = indicatif::ProgressBar::new(len);
    if let Ok(s) = indicatif::ProgressStyle::with_template(&format!(
        "{what} {{bar:40}} {{pos}}/{{len}} {{elapsed_precise}} (eta {{eta}})"
    )) {
        b.set_style(s);
    }
    Bar(b)
}

fn absolutise(base: &Path, p: &str) -> String {
    let q = Path::new(p);
    if q.is_absolute() { p.to_string() } else { base.join(q).display().to_string() }
}

/// Writes the scene actually rendered (with overrides, all paths absolute)
/// into the output folder and returns its path and text.
fn effective_scene(args: &PaperArgs) -> Result<(PathBuf, String)> {
    let text =
        std::fs::read_to_string(&args.scene).with_context(|| format!("reading scene {}", args.scene.display()))?;
    let mut doc: toml::Table = text.parse().with_context(|| format!("parsing {}", args.scene.display()))?;
    let base = args.scene.parent().unwrap_or(Path::new(".")).canonicalize().unwrap_or_default();
    if let Some(meshes) = doc.get_mut("meshes").and_then(|m| m.as_array_mut()) {
        for (k, m) in meshes.iter_mut().enumerate() {
            if let Some(t) = m.as_table_mut() {
                let file = t.get("file").and_then(|f| f.as_str()).map(|f| absolutise(&base, f));
                let file = match (&args.mesh, k) {
                    (Some(p), 0) => Some(std::path::absolute(p)?.display().to_string()),
                    _ if args.quick && k == 0 => file.map(|f| f.replace("_res2.", "_res3.")),
                    _ => file,
                };
                if let Some(f) = file {
                    t.insert("file".into(), toml::Value::String(f));
                }
            }
        }
    }
    if let Some(mats) = doc.get_mut("materials").and_then(|m| m.as_table_mut()) {
        for (name, m) in mats.iter_mut() {
            let Some(t) = m.as_table_mut() else { continue };
            if let Some(f) = t.get("file").and_then(|f| f.as_str()).map(|f| absolutise(&base, f)) {
                t.insert("file".into(), toml::Value::String(f));
            }
            if name == "wood" {
                if let Some(b) = &args.brdf {
                    t.clear();
                    t.insert("type".into(), "merl".into());
                    t.insert("file".into(), toml::Value::String(std::path::absolute(b)?.display().to_string()));
                }
            }
        }
    }
    if args.quick {
        if let Some(c) = doc.get_mut("camera").and_then(|c| c.as_table_mut()) {
            c.insert("width".into(), 480.into());
            c.insert("height".into(), 270.into());
        }
    }
    let out_text =
        format!("# Scene rendered by `polylight paper` (from {}).\n{}", args.scene.display(), toml::to_string(&doc)?);
    let path = args.out.join("scene.toml");
    write_bytes_atomic(&path, out_text.as_bytes())?;
    Ok((path, out_text))
}

fn precomputed(
    loaded: &LoadedScene,
    path: &Path,
    settings: &polylight_core::visibility::PrecomputeSettings,
) -> Result<(Precomputed, f64, bool)> {
    let s = &loaded.scene;
    let g = geometry_hash(s.positions(), s.normals(), s.triangles());
    match read_bspvt_cache(path, &g, Some(settings)) {
        Ok(p) => return Ok((p, p_time(path), true)),
        Err(e) if path.exists() => eprintln!("precompute cache not usable ({e:#}); recomputing"),
        Err(_) => {}
    }
    let origins = scene_ray_origins(s);
    let b = bar(s.positions().len() as u64, "precompute");
    let t = Instant::now();
    let pre = precompute(s, scene_vertex_input(s, &origins), settings, &b).context("precomputing visibility")?;
    let secs = t.elapsed().as_secs_f64();
    b.0.finish_and_clear();
    write_bspvt_cache(path, &pre, &g)?;
    write_bytes_atomic(&path.with_extension("seconds"), format!("{secs}\n").as_bytes())?;
    Ok((pre, secs, false))
}

fn p_time(path: &Path) -> f64 {
    std::fs::read_to_string(path.with_extension("seconds")).ok().and_then(|s| s.trim().parse().ok()).unwrap_or(f64::NAN)
}

pub(crate) fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    if v.is_empty() { f64::NAN } else { v[v.len() / 2] }
}

/// Reference image (cached by a hash of the scene text and settings).
fn reference(
    loaded: &LoadedScene,
    scene_text: &str,
    spp: u32,
    out: &Path,
    per_vertex: Option<&PrimaryHits>,
) -> Result<(Image, f64, bool)> {
    let kind = if per_vertex.is_some() { "reference_per_vertex" } else { "reference" };
    let key = InputHasher::new()
        .bytes("scene", scene_text.as_bytes())
        .u64("spp", u64::from(spp))
        .bytes("kind", kind.as_bytes())
        .finish();
    let key: String = key.iter().map(|b| format!("{b:02x}")).collect();
    let exr = out.join(format!("{kind}.exr"));
    let keyfile = out.join(format!("{kind}.key"));
    if std::fs::read_to_string(&keyfile).is_ok_and(|k| k.split_whitespace().next() == Some(key.as_str())) {
        if let Ok(img) = read_exr(&exr) {
            let secs = std::fs::read_to_string(&keyfile)
                .ok()
                .and_then(|k| k.split_whitespace().nth(1)?.parse().ok())
                .unwrap_or(f64::NAN);
            return Ok((img, secs, true));
        }
    }
    let settings = ReferenceSettings { spp, ..ReferenceSettings::default() };
    let s = &loaded.scene;
    let t = Instant::now();
    let img = match per_vertex {
        Some(hits) => {
            let b = bar(s.positions().len() as u64, "per-vertex reference");
            let r = render_per_vertex(s, hits, &settings, &b)?;
            b.0.finish_and_clear();
            r.image.image
        }
        None => {
            let b = bar((s.camera().width() * s.camera().height()) as u64, "reference");
            let r = render_per_pixel(s, &settings, &b)?;
            b.0.finish_and_clear();
            r.image
        }
    };
    let secs = t.elapsed().as_secs_f64();
    write_exr(&exr, &img)?;
    write_png(&exr.with_extension("png"), &img, &ToneMap::default())?;
    write_bytes_atomic(&keyfile, format!("{key} {secs}\n").as_bytes())?;
    Ok((img, secs, false))
}

#[derive(Debug, Clone, serde::Serialize)]
struct Run {
    method: &'static str,
    order: usize,
    light_step_ms: f64,
    view_step_ms: f64,
    frame_ms: f64,
    gather_ms: f64,
    rmse_linear: f64,
    rmse_tonemapped: f64,
    rel_rmse_linear: f64,
    rmse_vs_per_vertex_reference: f64,
    pieces: u64,
    integrated_polygons: u64,
    integrated_edges: u64,
    image: String,
}

pub fn run(args: PaperArgs) -> Result<()> {
    let mut args = args;
    if args.quick {
        args.spp = args.spp.min(16);
        args.frames = args.frames.min(1);
    }
    check_common(&mut args)?;
    let pool = rayon::ThreadPoolBuilder::new().num_threads(args.threads).build()?;
    let threads = pool.current_num_threads();
    pool.install(|| paper(&args, threads))
}

/// What `paper` and `bench` both do to their options: `--quick` lowers the
/// cube-map resolution (unless set), and the orders must be 1 … 16.
pub(crate) fn check_common(args: &mut PaperArgs) -> Result<()> {
    if args.quick && args.vis.resolution == polylight_core::visibility::precompute::DEFAULT_RESOLUTION {
        args.vis.resolution = 8;
    }
    for &n in &args.orders {
        if !(1..=16).contains(&n) {
            bail!("--orders: {n} is outside 1..=16 (SH visibility of the baseline is stored up to 16)");
        }
    }
    Ok(())
}

/// The inputs `paper` and `bench` share: the effective scene, the (cached)
/// precomputation and BRDF tables at the highest order, and the primary hits.
pub(crate) struct Prepared {
    pub scene_path: PathBuf,
    pub scene_text: String,
    pub loaded: LoadedScene,
    pub settings: polylight_core::visibility::PrecomputeSettings,
    pub pre: Precomputed,
    pub pre_secs: f64,
    pub pre_cached: bool,
    pub tables: Vec<std::sync::Arc<polylight_core::brdf::sh_projection::BrdfShTable>>,
    pub hits: PrimaryHits,
    pub visible: Vec<u32>,
}

/// Loads and precomputes everything the timed frames need (`announce`:
/// print the scene, materials and precomputation on stderr as they come).
pub(crate) fn prepare(args: &PaperArgs, announce: bool) -> Result<Prepared> {
    std::fs::create_dir_all(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    let (scene_path, scene_text) = effective_scene(args)?;
    let loaded = load_scene(&scene_path).with_context(|| {
        format!("loading {} (for the default dragon scene, run scripts/fetch_assets.sh first)", args.scene.display())
    })?;
    let scene = &loaded.scene;
    if announce {
        eprintln!(
            "scene: {} vertices, {} triangles; {}×{}",
            scene.positions().len(),
            scene.triangles().len(),
            scene.camera().width(),
            scene.camera().height()
        );
        for n in &loaded.material_notes {
            eprintln!("material {n}");
        }
    }
    let max_order = args.orders.iter().copied().max().unwrap_or(4);
    // Precompute: trees + SH visibility up to the highest order.
    let settings = args.vis.settings(max_order);
    let (pre, pre_secs, pre_cached) = precomputed(&loaded, &args.out.join("scene.bspvt"), &settings)?;
    if announce {
        eprintln!(
            "precompute: {pre_secs:.1} s{}; trees {:.0} B/vertex",
            if pre_cached { " (cached)" } else { "" },
            pre.trees.stats().bytes_per_vertex()
        );
    }
    // BRDF tables at the highest order (lower orders are prefixes).
    let tables = brdf_tables(
        &loaded,
        &scene_path,
        Some(&args.out),
        ProjectionSettings { order: max_order, ..ProjectionSettings::default() },
    )?;
    // Primary hits once (shared image formation).
    let hits = PrimaryHits::trace(scene);
    let visible = visible_vertices(&loaded, &hits);
    Ok(Prepared { scene_path, scene_text, loaded, settings, pre, pre_secs, pre_cached, tables, hits, visible })
}

/// Per method, the light-, view- and gather-step times (seconds) of every
/// frame, and the last frame's image and light cache.
pub(crate) struct Timed {
    pub light_s: Vec<f64>,
    pub view_s: Vec<f64>,
    pub gather_s: Vec<f64>,
    pub last: (Image, LightCache),
}

/// `frames` frames of each of `methods` at `order`. Frames interleave the
/// methods (B W U B W U …), so a change of load on a shared machine hits all
/// of them alike and the ratios stay fair.
pub(crate) fn time_interleaved(
    inputs: &ShInputs<'_>,
    methods: &[ShMethod],
    order: usize,
    frames: usize,
    prepared: &Prepared,
) -> Result<Vec<Timed>> {
    let mut times: Vec<[Vec<f64>; 3]> = vec![Default::default(); methods.len()];
    // Each method keeps its light cache from frame to frame, as an
    // interactive session would (its buffers are reused, not reallocated).
    let mut caches: Vec<LightCache> = methods.iter().map(|_| LightCache::empty()).collect();
    let mut images: Vec<Option<Image>> = methods.iter().map(|_| None).collect();
    for _ in 0..frames.max(1) {
        for (k, &method) in methods.iter().enumerate() {
            let (img, t) = sh_frame(inputs, method, order, &prepared.hits, &prepared.visible, &mut caches[k])?;
            times[k][0].push(t.light_s);
            times[k][1].push(t.view_s);
            times[k][2].push(t.gather_s);
            images[k] = Some(img);
        }
    }
    Ok(times
        .into_iter()
        .zip(images.into_iter().zip(caches))
        .map(|([light_s, view_s, gather_s], (img, cache))| Timed {
            light_s,
            view_s,
            gather_s,
            last: (img.expect("at least one frame"), cache),
        })
        .collect())
}

fn paper(args: &PaperArgs, threads: usize) -> Result<()> {
    let t_all = Instant::now();
    let prepared = prepare(args, true)?;
    let Prepared { scene_path, scene_text, loaded, settings, pre, pre_secs, pre_cached, tables, hits, visible } =
        &prepared;
    let (pre_secs, pre_cached) = (*pre_secs, *pre_cached);
    let scene = &loaded.scene;
    let tstats = pre.trees.stats();
    // The references, then the methods.
    let (reference_img, ref_secs, ref_cached) = reference(loaded, scene_text, args.spp, &args.out, None)?;
    eprintln!("reference: {} spp per pixel, {ref_secs:.1} s{}", args.spp, if ref_cached { " (cached)" } else { "" });
    let (pv_img, pv_secs, _) = reference(loaded, scene_text, args.spp * 4, &args.out, Some(hits))?;
    eprintln!("per-vertex reference: {} spp per vertex, {pv_secs:.1} s", args.spp * 4);
    let tone = ToneMap::default();
    let mut runs: Vec<Run> = Vec::new();
    let mut images: Vec<(ShMethod, usize, Image)> = Vec::new();
    for &order in &args.orders {
        let gaunt = GauntTable::new(order);
        let inputs =
            ShInputs { scene, tables, trees: Some(&pre.trees), visibility_sh: pre.sh.as_ref(), gaunt: Some(&gaunt) };
        const METHODS: [ShMethod; 3] = [ShMethod::Bspvt, ShMethod::Wang, ShMethod::Unshadowed];
        let timed = time_interleaved(&inputs, &METHODS, order, args.frames, &prepared)?;
        for (method, Timed { light_s: ls, view_s: vs, gather_s: gs, last: (img, cache) }) in
            METHODS.into_iter().zip(timed)
        {
            let cmp: Comparison = compare(&img, &reference_img, &tone)?;
            let cmp_pv = compare(&img, &pv_img, &tone)?;
            let name = format!("{}_n{order}.exr", method.name());
            write_exr(&args.out.join(&name), &img)?;
            write_png(&args.out.join(&name).with_extension("png"), &img, &tone)?;
            let (l, v) = (median(ls) * 1e3, median(vs) * 1e3);
            eprintln!(
                "{:>10} n={order:>2}: frame {:.1} ms (light {l:.1} + view {v:.1}), RMSE {:.4e} (tone-mapped {:.4e})",
                method.name(),
                l + v,
                cmp.linear.rmse,
                cmp.tone_mapped.rmse
            );
            runs.push(Run {
                method: method.name(),
                order,
                light_step_ms: l,
                view_step_ms: v,
                frame_ms: l + v,
                gather_ms: median(gs) * 1e3,
                rmse_linear: cmp.linear.rmse,
                rmse_tonemapped: cmp.tone_mapped.rmse,
                rel_rmse_linear: cmp.linear.rel_rmse,
                rmse_vs_per_vertex_reference: cmp_pv.linear.rmse,
                pieces: u64::from(cache.stats.pieces),
                integrated_polygons: u64::from(cache.stats.integrated),
                integrated_edges: u64::from(cache.stats.edges),
                image: name,
            });
            images.push((method, order, img));
        }
    }
    // Figure 2: reference | proposed | Wang at the lowest order, heatmaps below, crop.
    let n0 = *args.orders.iter().min().expect("orders");
    let find = |m: ShMethod| images.iter().find(|(mm, o, _)| *mm == m && *o == n0).map(|x| &x.2).expect("rendered");
    let (w, h) = (scene.camera().width(), scene.camera().height());
    let crop = match &args.crop {
        Some(c) if c.len() == 4 => Crop { x: c[0], y: c[1], width: c[2], height: c[3], zoom: 2 },
        Some(_) => bail!("--crop needs x,y,w,h"),
        None => Crop { x: w * 35 / 100, y: h * 62 / 100, width: w / 5, height: h / 5, zoom: 2 },
    };
    let (hb, hmax) = error_heatmap(find(ShMethod::Bspvt), &reference_img, None)?;
    let (hw, _) = error_heatmap(find(ShMethod::Wang), &reference_img, Some(hmax))?;
    let panels = vec![
        Panel { image: tone.to_rgb8(&reference_img), label: format!("Reference (MC, {} spp)", args.spp) },
        Panel { image: tone.to_rgb8(find(ShMethod::Bspvt)), label: format!("Proposed (BSPVT), n={n0}") },
        Panel { image: tone.to_rgb8(find(ShMethod::Wang)), label: format!("Wang et al., n={n0}") },
    ];
    let fig = compose(&panels, Some(&crop), &FigureStyle { columns: 3, ..FigureStyle::default() })?;
    write_rgb8_png(&args.out.join("figure2.png"), &fig)?;
    let heat = vec![
        Panel { image: hb, label: format!("|error| proposed, n={n0} (white = {hmax:.3})") },
        Panel { image: hw, label: format!("|error| Wang et al., n={n0} (same scale)") },
    ];
    let fig = compose(&heat, Some(&crop), &FigureStyle { columns: 2, ..FigureStyle::default() })?;
    write_rgb8_png(&args.out.join("figure2_error.png"), &fig)?;
    let plot = plot_vs_order(&runs, &args.orders);
    write_rgb8_png(&args.out.join("order_plot.png"), &plot)?;
    // results.json and report.md.
    let total = t_all.elapsed().as_secs_f64();
    let json = serde_json::json!({
        "scene": args.scene.display().to_string(),
        "effective_scene": scene_path.display().to_string(),
        "materials": loaded.material_notes,
        "vertices": scene.positions().len(),
        "visible_vertices": visible.len(),
        "triangles": scene.triangles().len(),
        "width": w, "height": h, "threads": threads,
        "reference": { "spp": args.spp, "seconds": ref_secs, "per_vertex_spp": args.spp * 4, "per_vertex_seconds": pv_secs },
        "precompute": {
            "settings": polylight_io::bspvt_cache::describe_settings(settings),
            "seconds": pre_secs, "cached": pre_cached,
            "tree_bytes_per_vertex": tstats.bytes_per_vertex(),
            "sh_visibility_bytes_per_vertex": pre.sh.as_ref().map_or(0, |v| 4 * v.order() * v.order()),
            "nodes": tstats.nodes, "max_depth": tstats.max_depth,
            "leaves": [tstats.leaves_invisible, tstats.leaves_visible, tstats.leaves_partial],
        },
        "runs": runs,
        "paper": { "rmse": { "proposed": PAPER_RMSE[0].1, "wang": PAPER_RMSE[1].1 } },
        "total_seconds": total,
    });
    write_bytes_atomic(&args.out.join("results.json"), (serde_json::to_string_pretty(&json)? + "\n").as_bytes())?;
    let report = report_md(args, loaded, &runs, &json, threads);
    write_bytes_atomic(&args.out.join("report.md"), report.as_bytes())?;
    println!(
        "wrote {}/report.md, results.json, figure2.png, figure2_error.png, order_plot.png ({total:.0} s)",
        args.out.display()
    );
    Ok(())
}

fn get<'a>(runs: &'a [Run], m: &str, n: usize) -> Option<&'a Run> {
    runs.iter().find(|r| r.method == m && r.order == n)
}

fn report_md(args: &PaperArgs, loaded: &LoadedScene, runs: &[Run], json: &serde_json::Value, threads: usize) -> String {
    use std::fmt::Write;
    let s = &loaded.scene;
    let mut r = String::new();
    let _ = writeln!(r, "# polylight — the paper's experiment\n");
    let _ =
        writeln!(r, "Command: `polylight paper{}`; {} threads.\n", if args.quick { " --quick" } else { "" }, threads);
    let _ = writeln!(
        r,
        "Scene `{}`: {} vertices ({} seen by the camera), {} triangles, {}×{} pixels.\n",
        args.scene.display(),
        s.positions().len(),
        json["visible_vertices"],
        s.triangles().len(),
        s.camera().width(),
        s.camera().height()
    );
    let _ = writeln!(r, "**BRDFs:**");
    for n in &loaded.material_notes {
        let _ = writeln!(r, "- {n}");
    }
    let _ = writeln!(
        r,
        "\n## Fig. 2 — reference | proposed | Wang et al. (n = {})\n\n![figure 2](figure2.png)\n",
        args.orders.iter().min().unwrap_or(&4)
    );
    let _ = writeln!(
        r,
        "The framed crop (shadows under the claws) is shown zoomed below each image. Per-pixel error against the reference, on one colour scale for both methods:\n\n![error heatmaps](figure2_error.png)\n"
    );
    let _ = writeln!(r, "## RMSE against the Monte Carlo reference (linear RGB over covered pixels)\n");
    let _ = writeln!(
        r,
        "| n | proposed (BSPVT) | Wang et al. | unshadowed | proposed / Wang | proposed, tone-mapped | Wang, tone-mapped | proposed vs per-vertex MC | Wang vs per-vertex MC |"
    );
    let _ = writeln!(r, "|---|---|---|---|---|---|---|---|---|");
    for &n in &args.orders {
        if let (Some(b), Some(w), Some(u)) = (get(runs, "bspvt", n), get(runs, "wang", n), get(runs, "unshadowed", n)) {
            let _ = writeln!(
                r,
                "| {n} | {:.4e} | {:.4e} | {:.4e} | {:.3} | {:.4e} | {:.4e} | {:.4e} | {:.4e} |",
                b.rmse_linear,
                w.rmse_linear,
                u.rmse_linear,
                b.rmse_linear / w.rmse_linear,
                b.rmse_tonemapped,
                w.rmse_tonemapped,
                b.rmse_vs_per_vertex_reference,
                w.rmse_vs_per_vertex_reference
            );
        }
    }
    let _ = writeln!(
        r,
        "\nThe paper (n = 4): proposed {:.3e}, Wang et al. {:.3e} (ratio {:.3}). Its scene, camera, tone map and reference are not published, so absolute values are not comparable; ratios are.\n",
        PAPER_RMSE[0].1,
        PAPER_RMSE[1].1,
        PAPER_RMSE[0].1 / PAPER_RMSE[1].1
    );
    let _ = writeln!(
        r,
        "## Table 1 — time per frame (shading every vertex the camera sees; median of {} frames)\n",
        args.frames.max(1)
    );
    let _ = writeln!(
        r,
        "| n | proposed: light+view | Wang et al.: light+view | proposed / Wang | unshadowed | proposed / unshadowed | camera-only frame (view step, proposed) | paper: proposed | paper: Wang et al. |"
    );
    let _ = writeln!(r, "|---|---|---|---|---|---|---|---|---|");
    for &n in &args.orders {
        if let (Some(b), Some(w), Some(u)) = (get(runs, "bspvt", n), get(runs, "wang", n), get(runs, "unshadowed", n)) {
            let paper = PAPER_TABLE1.iter().find(|p| p.0 == n).map_or(("—", "—"), |p| (p.1, p.2));
            let _ = writeln!(
                r,
                "| {n} | {:.1} ms | {:.1} ms | {:.3} | {:.1} ms | {:.2} | {:.1} ms | {} | {} |",
                b.frame_ms,
                w.frame_ms,
                b.frame_ms / w.frame_ms,
                u.frame_ms,
                b.frame_ms / u.frame_ms,
                b.view_step_ms,
                paper.0,
                paper.1
            );
        }
    }
    let _ = writeln!(
        r,
        "\nImage formation (gather of vertex radiance into pixels from cached primary hits) is timed separately: {:.1} ms per frame.\n",
        runs.first().map_or(f64::NAN, |x| x.gather_ms)
    );
    let _ = writeln!(r, "![time and RMSE vs n](order_plot.png)\n");
    let p = &json["precompute"];
    let _ = writeln!(
        r,
        "## Precomputation\n\n- settings: {}\n- time: {:.1} s{}\n- trees: {:.0} B/vertex, {} nodes, max depth {}, leaves (V=0, V=1, partial) {}\n- SH visibility: {} B/vertex\n",
        p["settings"].as_str().unwrap_or(""),
        p["seconds"].as_f64().unwrap_or(f64::NAN),
        if p["cached"].as_bool() == Some(true) { " (from cache; time of the run that made it)" } else { "" },
        p["tree_bytes_per_vertex"].as_f64().unwrap_or(0.0),
        p["nodes"],
        p["max_depth"],
        p["leaves"],
        p["sh_visibility_bytes_per_vertex"]
    );
    let _ = writeln!(
        r,
        "## Reference\n\nPer-pixel Monte Carlo, {} spp per pixel and light ({:.1} s), solid-angle light sampling, visibility by rays to infinity (the BSPVT's definition). A per-vertex reference ({} spp, same interpolation as the methods) separates approximation error from interpolation error.\n",
        args.spp,
        json["reference"]["seconds"].as_f64().unwrap_or(f64::NAN),
        args.spp * 4
    );
    let _ = writeln!(r, "All numbers: `results.json`.");
    r
}

/// Two small line plots side by side: frame time (log scale) and RMSE vs n.
fn plot_vs_order(runs: &[Run], orders: &[usize]) -> Rgb8Image {
    let (pw, ph, pad) = (360usize, 240usize, 40usize);
    let mut img = Rgb8Image::filled(2 * pw + 3 * pad, ph + 2 * pad, [255, 255, 255]);
    let colours = [("bspvt", [200u8, 40, 40]), ("wang", [40, 80, 200]), ("unshadowed", [120, 120, 120])];
    let mut orders = orders.to_vec();
    orders.sort_unstable();
    for (panel, (title, f)) in [
        ("frame time (log)", (|r: &Run| r.frame_ms.max(1e-3).log10()) as fn(&Run) -> f64),
        ("RMSE (linear)", |r: &Run| r.rmse_linear),
    ]
    .into_iter()
    .enumerate()
    {
        let x0 = pad + panel * (pw + pad);
        let vals: Vec<f64> = runs.iter().map(f).filter(|v| v.is_finite()).collect();
        let (lo, hi) = vals.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| (a.min(v), b.max(v)));
        let span = if hi > lo { hi - lo } else { 1.0 };
        for x in 0..pw {
            img.put(x0 + x, pad + ph, [0, 0, 0]);
        }
        for y in 0..ph {
            img.put(x0, pad + y, [0, 0, 0]);
        }
        draw_text(&mut img, x0, 8, title, 2, [0, 0, 0]);
        let xpos = |k: usize| x0 + 20 + k * (pw - 40) / orders.len().saturating_sub(1).max(1);
        for (k, n) in orders.iter().enumerate() {
            draw_text(&mut img, xpos(k), pad + ph + 6, &format!("n={n}"), 1, [0, 0, 0]);
        }
        for (li, (m, c)) in colours.iter().enumerate() {
            draw_text(&mut img, x0 + 10, pad + 6 + 12 * li, m, 1, *c);
            let pts: Vec<(usize, usize)> = orders
                .iter()
                .enumerate()
                .filter_map(|(k, &n)| {
                    get(runs, m, n)
                        .map(|r| (xpos(k), pad + ph - 10 - (((f(r) - lo) / span) * (ph - 30) as f64) as usize))
                })
                .collect();
            for p in pts.windows(2) {
                let steps = 200;
                for s in 0..=steps {
                    let t = s as f64 / steps as f64;
                    let x = (p[0].0 as f64 + t * (p[1].0 as f64 - p[0].0 as f64)) as usize;
                    let y = (p[0].1 as f64 + t * (p[1].1 as f64 - p[0].1 as f64)) as usize;
                    img.put(x, y, *c);
                }
            }
            for &(x, y) in &pts {
                for dx in 0..5 {
                    for dy in 0..5 {
                        img.put(x + dx - 2, y + dy - 2, *c);
                    }
                }
            }
        }
    }
    img
}
