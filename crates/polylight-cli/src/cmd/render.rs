//! `polylight render SCENE --method …`: renders a scene file to a linear
//! float OpenEXR plus a tone-mapped sRGB PNG beside it, and optionally a
//! JSON file of timings and counts.

use std::path::PathBuf;
use std::time::Instant;

use crate::choice::{self, FilmArgs};
use crate::progress::Bar;
use anyhow::{Context, Result, bail};
use clap::Args;
use polylight_core::progress::NoProgress;
use polylight_core::render::ShadingMode;
use polylight_core::render::film::{Image, PrimaryHits};
use polylight_core::render::reference::{ReferenceSettings, Visibility};
use polylight_core::tonemap::ToneMap;
use polylight_engine::{FrameKind, Method, RenderSettings, Renderer, RendererOptions};
use polylight_io::atomic::write_bytes_atomic;
use polylight_io::image::{png_beside, write_exr, write_png};
use serde::Serialize;

#[derive(Debug, Args)]
pub struct RenderArgs {
    /// Scene file (TOML).
    pub scene: PathBuf,
    /// Rendering method: `reference` (Monte Carlo ground truth), `bspvt`
    /// (proposed: BSPVT visibility + SH BRDF, paper eq. 5), `wang` (SH
    /// visibility × SH BRDF × SH light, triple products), `unshadowed`
    /// (SH shading with V ≡ 1), `ratio` (unshadowed × a stochastic shadow
    /// ratio of S shadow rays, Heitz et al. 2018; no precomputation) or
    /// `hybrid` (bspvt where a triangle's trees agree; where not, corrected by
    /// the rays with the trees as control variate).
    #[arg(long, value_parser = choice::parser::<Method>(), default_value = "reference")]
    pub method: Method,
    /// Samples per pixel (or per vertex) and per light of the reference: a perfect square.
    #[arg(long, default_value_t = 1024)]
    pub spp: u32,
    /// Output OpenEXR (linear RGB, alpha = filter-weighted coverage); a PNG is written beside it.
    #[arg(short = 'o', long)]
    pub output: PathBuf,
    /// Also write timings and counts as JSON here.
    #[arg(long)]
    pub stats: Option<PathBuf>,
    /// Reference only: shade mesh vertices and interpolate (the per-vertex
    /// methods' image formation) instead of shading every pixel. The points
    /// are the input vertices, or the refined shading mesh of `--cache` when
    /// one is given.
    #[arg(long)]
    pub per_vertex: bool,
    /// SH methods: window the view bins of the BRDF tables whose order-n
    /// reconstruction rings negative, as weakly as makes them non-negative:
    /// removes the dark contours of a sharp lobe at low order, but blurs
    /// glossy lobes (off by default: the tables as projected, the published
    /// method).
    #[arg(long)]
    pub brdf_window: bool,
    /// `ratio` and `hybrid`: shadow rays per light and shading evaluation
    /// (seeded and ended as the reference's rays are).
    #[arg(long, default_value_t = polylight_engine::settings::DEFAULT_SHADOW_RAYS)]
    pub shadow_rays: u32,
    /// Worker threads (0 = all cores).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Seed of the reference's sample streams.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Visibility of every method: only geometry between a point and the
    /// `light` blocks it (physical), or rays to `infinity` block it wherever
    /// they hit (the paper's definition; lights are never occluders).
    #[arg(long, value_parser = choice::parser::<Visibility>(), default_value = "light")]
    pub visibility: Visibility,
    /// Exposure of the PNG in stops (the EXR is unaffected).
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub exposure: f64,
    /// No progress bar.
    #[arg(long, short = 'q')]
    pub quiet: bool,
    /// SH order n (bands 0 … n−1) of the SH methods.
    #[arg(long, default_value_t = 4)]
    pub order: usize,
    /// Precomputed visibility of the SH methods (default: SCENE with extension `.bspvt`,
    /// as written by `polylight precompute`); with `--per-vertex`, the
    /// reference shades this cache's (possibly refined) shading mesh.
    #[arg(long)]
    pub cache: Option<PathBuf>,
    /// View bins N_t of the BRDF SH tables (θo discretisation).
    #[arg(long, default_value_t = 90)]
    pub bins: usize,
    #[command(flatten)]
    pub film: FilmArgs,
    /// SH methods: evaluate the BRDF side per pixel from the points' light
    /// steps, once per triangle the pixel's samples hit, at their weighted
    /// centroid (`pixel`, the default), at every sample (`sample`, cost ∝ --pixel-samples), or at the shading
    /// points with their radiance interpolated (`vertex`, the paper);
    /// visibility stays per point.
    #[arg(long, value_parser = choice::parser::<ShadingMode>(), default_value = "pixel")]
    pub shading: ShadingMode,
    /// SH methods: after the output frame, time this many more frames, each
    /// from an emptied light cache (light step + view step + gather of every
    /// visible point, tables and buffers warm, as after a light move in an
    /// interactive loop); `--stats` lists their wall and CPU seconds.
    #[arg(long, default_value_t = 0)]
    pub timed_frames: usize,
}

/// `--stats` of a reference render.
#[derive(Debug, Serialize)]
struct ReferenceReport<'a> {
    scene: String,
    method: &'static str,
    per_vertex: bool,
    spp: u32,
    seed: u64,
    visibility: &'static str,
    threads: usize,
    width: usize,
    height: usize,
    vertices: usize,
    shading_points: usize,
    triangles: usize,
    lights: usize,
    materials: &'a [String],
    primary_rays: u64,
    shaded_points: u64,
    shadow_rays: u64,
    load_seconds: f64,
    render_seconds: f64,
    /// User + system CPU time of the process over `render_seconds`.
    render_cpu_seconds: Option<f64>,
    cpu_seconds: Option<f64>,
    shadow_rays_per_second: f64,
    output: String,
    png: String,
}

/// `--stats` of an SH render.
#[derive(Debug, Serialize)]
struct ShReport<'a> {
    scene: String,
    method: Method,
    shading: ShadingMode,
    order: usize,
    threads: usize,
    /// Shading points the camera sees (the shaded work of a frame).
    visible_vertices: usize,
    /// Vertices of the input meshes.
    vertices: usize,
    /// Points of the shading mesh (= `vertices` unless refined).
    shading_points: usize,
    primary_seconds: f64,
    /// Pixels sampled with `--edge-samples` (silhouettes, creases, material
    /// boundaries and their neighbours).
    edge_pixels: usize,
    light_step_seconds: f64,
    view_step_seconds: f64,
    gather_seconds: f64,
    /// Wall time of the frame, measured around it: light step + view step +
    /// gather (image formation), without loading, precomputation or primary
    /// rays.
    frame_seconds: f64,
    /// User + system CPU time of the process over the same span.
    frame_cpu_seconds: Option<f64>,
    /// `--timed-frames`: wall seconds of each (light + view step + gather).
    timed_frame_seconds: Vec<f64>,
    /// `--timed-frames`: process CPU seconds of each.
    timed_frame_cpu_seconds: Vec<Option<f64>>,
    /// User + system CPU time of the whole process (load included).
    cpu_seconds: Option<f64>,
    pieces: u32,
    integrated_polygons: u32,
    integrated_edges: u32,
    /// `ratio`, `hybrid`: rays per light and evaluation, evaluations
    /// shaded, those that cast rays, and the rays cast.
    shadow_rays: u32,
    evaluations: u64,
    ray_evaluations: u64,
    shadow_rays_cast: u64,
    materials: &'a [String],
    output: String,
}

pub fn run(args: RenderArgs) -> Result<()> {
    if !args.exposure.is_finite() {
        bail!("--exposure must be finite");
    }
    let pool = crate::pool(args.threads)?;
    let threads = pool.current_num_threads();
    pool.install(|| render(&args, threads))
}

/// The render settings the arguments ask for.
fn settings(args: &RenderArgs) -> RenderSettings {
    RenderSettings {
        method: args.method,
        order: args.order,
        shading: args.shading,
        film: args.film.film(polylight_engine::settings::RENDER_EDGE_SAMPLES),
        reference: ReferenceSettings { spp: args.spp, seed: args.seed, visibility: args.visibility },
        per_vertex: args.per_vertex,
        brdf_window: args.brdf_window,
        shadow_rays: args.shadow_rays,
    }
}

fn render(args: &RenderArgs, threads: usize) -> Result<()> {
    let t0 = Instant::now();
    let settings = settings(args);
    settings.validate().map_err(|e| anyhow::anyhow!("{}", choice::flag_error(&e)))?;
    let options = RendererOptions { brdf_bins: args.bins, settings, ..RendererOptions::default() };
    let mut renderer =
        Renderer::open(&args.scene, options).with_context(|| format!("loading scene {}", args.scene.display()))?;
    let load_s = t0.elapsed().as_secs_f64();
    let notes = renderer.material_notes();
    for note in &notes {
        eprintln!("material {note}");
    }
    for w in renderer.light_warnings() {
        eprintln!("warning: {w}");
    }
    renderer.load_visibility_for(&settings, args.cache.as_deref())?;
    if args.method == Method::Reference {
        return render_reference(args, &mut renderer, &notes, threads, load_s);
    }
    renderer.ensure_brdf_tables(args.order, &Bar::new("BRDF projection", 0, false))?;
    for t in renderer.take_table_notes() {
        eprintln!("{t}");
    }
    // Primary hits first, so the frame's CPU time below is the frame's alone.
    let primary_s = renderer.ensure_view()?;
    let cpu0 = process_cpu_seconds();
    let t = Instant::now();
    let frame = renderer.render(&NoProgress)?;
    let frame_s = t.elapsed().as_secs_f64();
    for note in renderer.take_visibility_notes() {
        eprintln!("note: {note}");
    }
    let FrameKind::Sh(stats) = frame.stats else { unreachable!("an SH method renders SH frames") };
    let frame_cpu = process_cpu_seconds().zip(cpu0).map(|(b, a)| b - a);
    let (mut timed, mut timed_cpu) = (Vec::new(), Vec::new());
    let mut scratch = frame.image.clone();
    for _ in 0..args.timed_frames {
        renderer.invalidate_light_cache();
        let cpu0 = process_cpu_seconds();
        let t = Instant::now();
        // As an interactive loop does: the frame and its image, into a
        // buffer that is reused.
        renderer.frame()?;
        renderer.image_into(&mut scratch);
        timed.push(t.elapsed().as_secs_f64());
        timed_cpu.push(process_cpu_seconds().zip(cpu0).map(|(b, a)| b - a));
    }
    write_outputs(args, &frame.image)?;
    let png = png_beside(&args.output);
    let work = stats.light;
    eprintln!(
        "{} n={} ({} shading): {} visible vertices, light step {:.1} ms, view step {:.1} ms, gather {:.1} ms ({threads} threads; {} pieces, {} integrated) → {}, {}",
        args.method,
        args.order,
        args.shading,
        stats.visible_points,
        stats.light_s * 1e3,
        stats.view_s * 1e3,
        stats.gather_s * 1e3,
        work.pieces,
        work.integrated,
        args.output.display(),
        png.display()
    );
    if let Some(path) = &args.stats {
        let g = renderer.geometry();
        let report = ShReport {
            scene: args.scene.display().to_string(),
            method: args.method,
            shading: args.shading,
            order: args.order,
            threads,
            visible_vertices: stats.visible_points,
            vertices: g.positions().len(),
            shading_points: renderer.scene().shading().len(),
            primary_seconds: primary_s,
            edge_pixels: renderer.primary_hits().map_or(0, PrimaryHits::edge_pixels),
            light_step_seconds: stats.light_s,
            view_step_seconds: stats.view_s,
            gather_seconds: stats.gather_s,
            frame_seconds: frame_s,
            frame_cpu_seconds: frame_cpu,
            timed_frame_seconds: timed,
            timed_frame_cpu_seconds: timed_cpu,
            cpu_seconds: process_cpu_seconds(),
            pieces: work.pieces,
            integrated_polygons: work.integrated,
            integrated_edges: work.edges,
            shadow_rays: args.shadow_rays,
            evaluations: stats.ratio.evaluations,
            ray_evaluations: stats.ratio.ray_evaluations,
            shadow_rays_cast: stats.ratio.shadow_rays,
            materials: &notes,
            output: args.output.display().to_string(),
        };
        write_json(path, &report)?;
    }
    Ok(())
}

fn render_reference(
    args: &RenderArgs,
    renderer: &mut Renderer,
    notes: &[String],
    threads: usize,
    load_s: f64,
) -> Result<()> {
    let cpu0 = process_cpu_seconds();
    let bar = Bar::deferred(!args.quiet);
    let frame = renderer.render(&bar)?;
    drop(bar);
    let render_cpu = process_cpu_seconds().zip(cpu0).map(|(b, a)| b - a);
    let FrameKind::Reference { stats: s, seconds: render_s } = frame.stats else {
        unreachable!("the reference renders reference frames")
    };
    let scene = renderer.scene();
    let g = scene.geometry();
    let (w, h) = (scene.camera().width(), scene.camera().height());
    write_outputs(args, &frame.image)?;
    let png = png_beside(&args.output);
    eprintln!(
        "{w} × {h}, {} spp, {} points shaded, {} shadow rays in {render_s:.2} s ({:.2} M shadow rays/s, {threads} threads) → {}, {}",
        args.spp,
        s.shaded_points,
        s.shadow_rays,
        s.shadow_rays as f64 / render_s.max(1e-9) / 1e6,
        args.output.display(),
        png.display()
    );
    if let Some(path) = &args.stats {
        let report = ReferenceReport {
            scene: args.scene.display().to_string(),
            method: "reference",
            per_vertex: args.per_vertex,
            spp: args.spp,
            seed: args.seed,
            visibility: args.visibility.name(),
            threads,
            width: w,
            height: h,
            vertices: g.positions().len(),
            shading_points: scene.shading().len(),
            triangles: g.triangles().len(),
            lights: scene.lights().len(),
            materials: notes,
            primary_rays: s.primary_rays,
            shaded_points: s.shaded_points,
            shadow_rays: s.shadow_rays,
            load_seconds: load_s,
            render_seconds: render_s,
            render_cpu_seconds: render_cpu,
            cpu_seconds: process_cpu_seconds(),
            shadow_rays_per_second: s.shadow_rays as f64 / render_s.max(1e-9),
            output: args.output.display().to_string(),
            png: png.display().to_string(),
        };
        write_json(path, &report)?;
    }
    Ok(())
}

/// The EXR and the PNG beside it (folders created as needed).
fn write_outputs(args: &RenderArgs, image: &Image) -> Result<()> {
    for p in [Some(&args.output), args.stats.as_ref()].into_iter().flatten() {
        if let Some(dir) = p.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).with_context(|| format!("creating the output folder {}", dir.display()))?;
        }
    }
    write_exr(&args.output, image).with_context(|| format!("writing {}", args.output.display()))?;
    let png = png_beside(&args.output);
    write_png(&png, image, &ToneMap { exposure: args.exposure }).with_context(|| format!("writing {}", png.display()))
}

fn write_json<T: Serialize>(path: &std::path::Path, value: &T) -> Result<()> {
    let text = serde_json::to_string_pretty(value)? + "\n";
    write_bytes_atomic(path, text.as_bytes()).with_context(|| format!("writing {}", path.display()))
}

/// User + system CPU seconds of this process so far (for comparisons with
/// other renderers by CPU time); `None` where the platform cannot say.
fn process_cpu_seconds() -> Option<f64> {
    cpu_time::ProcessTime::try_now().ok().map(|t| t.as_duration().as_secs_f64())
}
