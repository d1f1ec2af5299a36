//! `polylight precompute SCENE`: per-vertex visibility cube maps → BSPVTs
//! (+ SH visibility for the Wang baseline) → a cache file.

use anyhow::{Context, Result, bail};
use clap::{Args, ValueEnum};
use polylight_core::progress::Progress;
use polylight_core::visibility::precompute::DEFAULT_RESOLUTION;
use polylight_core::visibility::sh_visibility::MAX_SH_VISIBILITY_ORDER;
use polylight_core::visibility::{
    CandidateMode, PrecomputeSettings, ShVisibility, TreeSettings, precompute, scene_ray_origins, scene_vertex_input,
};
use polylight_io::bspvt_cache::{describe_settings, geometry_hash, write_bspvt_cache};
use polylight_io::scene_desc::load_scene;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Candidate split-line source.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Mode {
    /// Edge detection on the cube-map faces (the paper's method).
    Image,
    /// Projected occluder triangle edges.
    Exact,
}

/// Options shared by `precompute` and `bspvt show`.
#[derive(Debug, Clone, Args)]
pub struct VisibilityArgs {
    /// Cube-map resolution R (texels per face edge).
    #[arg(long, default_value_t = DEFAULT_RESOLUTION)]
    pub resolution: usize,
    /// Variance threshold τ below which a region becomes a leaf.
    #[arg(long, default_value_t = TreeSettings::default().threshold)]
    pub threshold: f64,
    /// Where split-line candidates come from.
    #[arg(long, value_enum, default_value_t = Mode::Image)]
    pub mode: Mode,
    /// s×s rays per texel.
    #[arg(long, default_value_t = 1)]
    pub supersampling: usize,
}

impl VisibilityArgs {
    pub fn settings(&self, sh_order: usize) -> PrecomputeSettings {
        PrecomputeSettings {
            resolution: self.resolution,
            supersampling: self.supersampling,
            tree: TreeSettings { threshold: self.threshold, ..TreeSettings::default() },
            mode: match self.mode {
                Mode::Image => CandidateMode::Image,
                Mode::Exact => CandidateMode::Exact,
            },
            sh_order,
        }
    }
}

#[derive(Debug, Args)]
pub struct PrecomputeArgs {
    /// Scene description (TOML).
    pub scene: PathBuf,
    #[command(flatten)]
    pub vis: VisibilityArgs,
    /// SH visibility orders for the Wang baseline, e.g. "4,8,16" (the largest
    /// is computed; lower orders are its prefixes). Empty = none.
    #[arg(long, default_value = "")]
    pub sh_orders: String,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Output cache file (default: SCENE with extension `.bspvt`).
    #[arg(short, long)]
    pub output: Option<PathBuf>,
}

/// The default cache path of a scene file.
#[must_use]
pub fn default_cache_path(scene: &Path) -> PathBuf {
    scene.with_extension("bspvt")
}

fn parse_orders(s: &str) -> Result<Vec<usize>> {
    let mut v = Vec::new();
    for t in s.split(',').map(str::trim).filter(|t| !t.is_empty()) {
        let n: usize = t.parse().with_context(|| format!("--sh-orders: `{t}` is not an order"))?;
        if !(1..=MAX_SH_VISIBILITY_ORDER).contains(&n) {
            bail!("--sh-orders: order {n} outside 1..={MAX_SH_VISIBILITY_ORDER}");
        }
        v.push(n);
    }
    Ok(v)
}

struct Bar(indicatif::ProgressBar);

impl Progress for Bar {
    fn inc(&self, n: u64) {
        self.0.inc(n);
    }
}

pub fn run(args: PrecomputeArgs) -> Result<()> {
    let orders = parse_orders(&args.sh_orders)?;
    let settings = args.vis.settings(orders.iter().copied().max().unwrap_or(0));
    let output = args.output.clone().unwrap_or_else(|| default_cache_path(&args.scene));
    let t_load = Instant::now();
    let loaded = load_scene(&args.scene).with_context(|| format!("loading scene {}", args.scene.display()))?;
    let scene = &loaded.scene;
    let nv = scene.positions().len();
    eprintln!(
        "{}: {nv} vertices, {} triangles (loaded in {:.2} s)",
        args.scene.display(),
        scene.triangles().len(),
        t_load.elapsed().as_secs_f64()
    );
    eprintln!("settings: {}", describe_settings(&settings));
    let mut pool = rayon::ThreadPoolBuilder::new();
    if let Some(n) = args.threads {
        if n == 0 {
            bail!("--threads must be at least 1");
        }
        pool = pool.num_threads(n);
    }
    let pool = pool.build().context("building the thread pool")?;
    let bar = if std::io::stderr().is_terminal() {
        let b = indicatif::ProgressBar::new(nv as u64);
        b.set_style(
            indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} vertices  {elapsed_precise} (eta {eta})")
                .expect("valid template"),
        );
        b
    } else {
        indicatif::ProgressBar::hidden()
    };
    let progress = Bar(bar);
    let origins = scene_ray_origins(scene);
    let t = Instant::now();
    let pre = pool
        .install(|| precompute(scene, scene_vertex_input(scene, &origins), &settings, &progress))
        .context("precomputing visibility")?;
    let secs = t.elapsed().as_secs_f64();
    progress.0.finish_and_clear();
    let g = geometry_hash(scene.positions(), scene.normals(), scene.triangles());
    write_bspvt_cache(&output, &pre, &g).with_context(|| format!("writing {}", output.display()))?;
    let st = pre.trees.stats();
    let leaves = st.leaves_invisible + st.leaves_visible + st.leaves_partial;
    println!(
        "precompute: {} vertices in {secs:.2} s ({:.3} ms/vertex, {} threads)",
        nv,
        secs * 1e3 / nv.max(1) as f64,
        pool.current_num_threads()
    );
    println!("  rays        {} ({:.2} M rays/s)", pre.stats.rays, pre.stats.rays as f64 / secs / 1e6);
    println!(
        "  trees       {} nodes ({} internal), {leaves} leaves: {} V=0, {} V=1, {} partial",
        st.nodes, st.internal, st.leaves_invisible, st.leaves_visible, st.leaves_partial
    );
    println!(
        "  depth       max {}, mean leaf depth {:.2}; max leaves per face tree {}; {} non-uniform faces",
        st.max_depth, st.mean_leaf_depth, st.max_leaves_per_face, pre.stats.split_faces
    );
    println!("  memory      trees {:.0} B/vertex ({:.1} MB)", st.bytes_per_vertex(), st.bytes as f64 / 1e6);
    for n in &orders {
        let b = ShVisibility::bytes_per_vertex(*n);
        println!("              SH visibility n={n}: {b} B/vertex ({:.1} MB)", (b * nv) as f64 / 1e6);
    }
    println!("  cache       {}", output.display());
    Ok(())
}
