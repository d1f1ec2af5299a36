//! `polylight render SCENE --method reference …`: renders a scene file to a
//! linear float OpenEXR plus a tone-mapped sRGB PNG beside it, and optionally
//! a JSON file of timings and counts.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::{Args, ValueEnum};
use indicatif::{ProgressBar, ProgressStyle};
use polylight_core::film::PrimaryHits;
use polylight_core::integrator::reference::{
    ReferenceSettings, Visibility, render_per_pixel, render_per_vertex, strata,
};
use polylight_core::progress::{NoProgress, Progress};
use polylight_core::tonemap::ToneMap;
use polylight_io::atomic::write_bytes_atomic;
use polylight_io::image::{png_beside, write_exr, write_png};
use polylight_io::scene_desc::{LoadedScene, load_scene};

use crate::pipeline::{brdf_tables, load_precomputed, sh_frame, visible_vertices};
use polylight_core::brdf::sh_projection::ProjectionSettings;
use polylight_core::render::{LightCache, ShInputs, ShMethod};
use polylight_math::sh::GauntTable;

/// Rendering method.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Method {
    /// Monte Carlo ground truth (direct lighting, solid-angle light sampling).
    Reference,
    /// Proposed: BSPVT visibility + SH BRDF, analytic SH over sub-polygons (paper eq. 5).
    Bspvt,
    /// Wang et al. baseline: SH visibility × SH BRDF × SH light (triple products).
    Wang,
    /// SH shading with V ≡ 1 (no shadows; the cost floor of visibility methods).
    Unshadowed,
}

impl Method {
    fn sh(self) -> Option<ShMethod> {
        match self {
            Self::Reference => None,
            Self::Bspvt => Some(ShMethod::Bspvt),
            Self::Wang => Some(ShMethod::Wang),
            Self::Unshadowed => Some(ShMethod::Unshadowed),
        }
    }
}

/// Shadow-ray definition.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum VisibilityArg {
    /// Rays to infinity, lights excluded (the BSPVT / SH definition).
    Infinity,
    /// Rays stop at the sampled light point (physically exact).
    Light,
}

#[derive(Debug, Args)]
pub struct RenderArgs {
    /// Scene file (TOML).
    pub scene: PathBuf,
    /// Rendering method.
    #[arg(long, value_enum, default_value = "reference")]
    pub method: Method,
    /// Samples per pixel (or per vertex) and per light: a perfect square.
    #[arg(long, default_value_t = 1024)]
    pub spp: u32,
    /// Output OpenEXR (linear RGB, alpha = coverage); a PNG is written beside it.
    #[arg(short = 'o', long)]
    pub output: PathBuf,
    /// Also write timings and counts as JSON here.
    #[arg(long)]
    pub stats: Option<PathBuf>,
    /// Shade mesh vertices and interpolate (the per-vertex methods' image
    /// formation) instead of shading every pixel.
    #[arg(long)]
    pub per_vertex: bool,
    /// Worker threads (0 = all cores).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Seed of the sample streams.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Shadow-ray definition.
    #[arg(long, value_enum, default_value = "infinity")]
    pub visibility: VisibilityArg,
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
    /// as written by `polylight precompute`).
    #[arg(long)]
    pub cache: Option<PathBuf>,
    /// View bins N_t of the BRDF SH tables (θo discretisation).
    #[arg(long, default_value_t = 90)]
    pub bins: usize,
}

/// An indicatif bar behind the library's progress trait.
struct Bar(ProgressBar);

impl Progress for Bar {
    fn inc(&self, n: u64) {
        self.0.inc(n);
    }
}

fn bar(len: u64, what: &str, quiet: bool) -> Option<Bar> {
    if quiet || !std::io::stderr().is_terminal() {
        return None;
    }
    let b = ProgressBar::new(len);
    b.set_style(
        ProgressStyle::with_template(&format!(
            "{what} {{bar:40}} {{pos}}/{{len}} [{{elapsed_precise}} < {{eta_precise}}]"
        ))
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    Some(Bar(b))
}

pub fn run(args: RenderArgs) -> Result<()> {
    strata(args.spp).map_err(|e| anyhow::anyhow!("--spp: {e}"))?;
    if !args.exposure.is_finite() {
        bail!("--exposure must be finite");
    }
    let pool = rayon::ThreadPoolBuilder::new().num_threads(args.threads).build().context("building the thread pool")?;
    let threads = pool.current_num_threads();
    pool.install(|| render(&args, threads))
}

fn render(args: &RenderArgs, threads: usize) -> Result<()> {
    let t0 = Instant::now();
    let loaded = load_scene(&args.scene).with_context(|| format!("loading scene {}", args.scene.display()))?;
    let scene = &loaded.scene;
    let load_s = t0.elapsed().as_secs_f64();
    for note in &loaded.material_notes {
        eprintln!("material {note}");
    }
    let settings = ReferenceSettings {
        spp: args.spp,
        seed: args.seed,
        visibility: match args.visibility {
            VisibilityArg::Infinity => Visibility::ToInfinity,
            VisibilityArg::Light => Visibility::ToLight,
        },
    };
    if let Some(method) = args.method.sh() {
        return render_sh(args, &loaded, method, threads);
    }
    let t1 = Instant::now();
    let (w, h) = (scene.camera().width(), scene.camera().height());
    let result = match args.method {
        Method::Bspvt | Method::Wang | Method::Unshadowed => unreachable!("handled above"),
        Method::Reference if args.per_vertex => {
            let hits = PrimaryHits::trace(scene);
            let seen = hits.visible_vertices(scene.triangles(), scene.positions().len()).iter().filter(|s| **s).count();
            let b = bar(seen as u64, "vertices", args.quiet);
            let r = render_per_vertex(scene, &hits, &settings, b.as_ref().map_or(&NoProgress as &dyn Progress, |b| b))?;
            if let Some(b) = b {
                b.0.finish_and_clear();
            }
            r.image
        }
        Method::Reference => {
            let b = bar((w * h) as u64, "pixels", args.quiet);
            let r = render_per_pixel(scene, &settings, b.as_ref().map_or(&NoProgress as &dyn Progress, |b| b))?;
            if let Some(b) = b {
                b.0.finish_and_clear();
            }
            r
        }
    };
    let render_s = t1.elapsed().as_secs_f64();
    create_output_dirs(args)?;
    write_exr(&args.output, &result.image).with_context(|| format!("writing {}", args.output.display()))?;
    let png = png_beside(&args.output);
    let tone = ToneMap { exposure: args.exposure };
    write_png(&png, &result.image, &tone).with_context(|| format!("writing {}", png.display()))?;
    let s = result.stats;
    eprintln!(
        "{} × {}, {} spp, {} points shaded, {} shadow rays in {render_s:.2} s ({:.2} M shadow rays/s, {threads} threads) → {}, {}",
        w,
        h,
        args.spp,
        s.shaded_points,
        s.shadow_rays,
        s.shadow_rays as f64 / render_s.max(1e-9) / 1e6,
        args.output.display(),
        png.display()
    );
    if let Some(path) = &args.stats {
        let json = serde_json::json!({
            "scene": args.scene.display().to_string(),
            "method": format!("{:?}", args.method).to_lowercase(),
            "per_vertex": args.per_vertex,
            "spp": args.spp,
            "seed": args.seed,
            "visibility": format!("{:?}", args.visibility).to_lowercase(),
            "threads": threads,
            "width": w,
            "height": h,
            "vertices": scene.positions().len(),
            "triangles": scene.triangles().len(),
            "lights": scene.lights().len(),
            "materials": loaded.material_notes,
            "primary_rays": s.primary_rays,
            "shaded_points": s.shaded_points,
            "shadow_rays": s.shadow_rays,
            "load_seconds": load_s,
            "render_seconds": render_s,
            "shadow_rays_per_second": s.shadow_rays as f64 / render_s.max(1e-9),
            "output": args.output.display().to_string(),
            "png": png.display().to_string(),
        });
        let text = serde_json::to_string_pretty(&json)? + "\n";
        write_bytes_atomic(path, text.as_bytes()).with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}

/// Creates the folders of `--output` and `--stats`.
fn create_output_dirs(args: &RenderArgs) -> Result<()> {
    for p in [Some(&args.output), args.stats.as_ref()].into_iter().flatten() {
        if let Some(dir) = p.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).with_context(|| format!("creating the output folder {}", dir.display()))?;
        }
    }
    Ok(())
}

/// `--method bspvt|wang|unshadowed`: per-vertex SH shading of the vertices
/// the camera sees, then the shared image formation.
fn render_sh(args: &RenderArgs, loaded: &LoadedScene, method: ShMethod, threads: usize) -> Result<()> {
    let scene = &loaded.scene;
    let order = args.order;
    let settings = ProjectionSettings { order, bins: args.bins, ..ProjectionSettings::default() };
    let tables = brdf_tables(loaded, &args.scene, None, settings)?;
    let cache_path = args.cache.clone().unwrap_or_else(|| crate::cmd::precompute::default_cache_path(&args.scene));
    let pre = match method {
        ShMethod::Unshadowed => None,
        _ => Some(load_precomputed(loaded, &cache_path, &args.scene)?),
    };
    if method == ShMethod::Wang && pre.as_ref().and_then(|p| p.sh.as_ref()).is_none_or(|v| v.order() < order) {
        bail!(
            "{} has no SH visibility of order {order}; rerun `polylight precompute {} --sh-orders {order}`",
            cache_path.display(),
            args.scene.display()
        );
    }
    let gaunt = (method == ShMethod::Wang).then(|| GauntTable::new(order));
    let inputs = ShInputs {
        scene,
        tables: &tables,
        trees: pre.as_ref().map(|p| &p.trees),
        visibility_sh: pre.as_ref().and_then(|p| p.sh.as_ref()),
        gaunt: gaunt.as_ref(),
    };
    let t = Instant::now();
    let hits = PrimaryHits::trace(scene);
    let primary_s = t.elapsed().as_secs_f64();
    let visible = visible_vertices(loaded, &hits);
    let mut cache = LightCache::empty();
    let (image, times) = sh_frame(&inputs, method, order, &hits, &visible, &mut cache)?;
    create_output_dirs(args)?;
    write_exr(&args.output, &image).with_context(|| format!("writing {}", args.output.display()))?;
    let png = png_beside(&args.output);
    write_png(&png, &image, &ToneMap { exposure: args.exposure })
        .with_context(|| format!("writing {}", png.display()))?;
    eprintln!(
        "{} n={order}: {} visible vertices, light step {:.1} ms, view step {:.1} ms, gather {:.1} ms ({threads} threads; {} pieces, {} integrated) → {}, {}",
        method.name(),
        visible.len(),
        times.light_s * 1e3,
        times.view_s * 1e3,
        times.gather_s * 1e3,
        cache.stats.pieces,
        cache.stats.integrated,
        args.output.display(),
        png.display()
    );
    if let Some(path) = &args.stats {
        let json = serde_json::json!({
            "scene": args.scene.display().to_string(),
            "method": method.name(),
            "order": order,
            "threads": threads,
            "visible_vertices": visible.len(),
            "vertices": scene.positions().len(),
            "primary_seconds": primary_s,
            "light_step_seconds": times.light_s,
            "view_step_seconds": times.view_s,
            "gather_seconds": times.gather_s,
            "pieces": cache.stats.pieces,
            "integrated_polygons": cache.stats.integrated,
            "integrated_edges": cache.stats.edges,
            "materials": loaded.material_notes,
            "output": args.output.display().to_string(),
        });
        write_bytes_atomic(path, (serde_json::to_string_pretty(&json)? + "\n").as_bytes())
            .with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}
