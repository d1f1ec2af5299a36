//! `polylight precompute SCENE`: per-vertex visibility cube maps → BSPVTs
//! (+ SH visibility for the Wang baseline) → a cache file.

use crate::choice;
use crate::progress::Bar;
use anyhow::{Context, Result, bail};
use clap::Args;
use polylight_core::mesh::refine::RefineSettings;
use polylight_core::visibility::bspvt::{DEFAULT_REFINE_STEPS, MAX_REFINE_STEPS};
use polylight_core::visibility::precompute::DEFAULT_RESOLUTION;
use polylight_core::visibility::sh_visibility::MAX_SH_VISIBILITY_ORDER;
use polylight_core::visibility::{CandidateMode, PrecomputeSettings, ShVisibility, TreeSettings};
use polylight_engine::{DEFAULT_TESSELLATION_POINTS, Part, Renderer, RendererOptions, VisibilityOutcome, merge_parts};
use std::path::PathBuf;
use std::time::Instant;

/// Options shared by `precompute`, `paper`, `bench` and `bspvt show`.
#[derive(Debug, Clone, Args)]
pub struct VisibilityArgs {
    /// Cube-map resolution R (texels per face edge) [default: 16; `paper --quick`: 8].
    #[arg(long)]
    pub resolution: Option<usize>,
    /// Variance threshold τ below which a region becomes a leaf.
    #[arg(long, default_value_t = TreeSettings::default().threshold)]
    pub threshold: f64,
    /// Where split-line candidates come from.
    #[arg(long, value_parser = choice::parser::<CandidateMode>(), default_value = "image")]
    pub mode: CandidateMode,
    /// s×s rays per texel.
    #[arg(long, default_value_t = 1)]
    pub supersampling: usize,
    /// Boundary refinement of the trees: bisection rays per pair of
    /// neighbouring cube-map texels that disagree, locating the visibility
    /// boundary to 2^-K texel (0 = the paper's cube map alone). Unrelated to
    /// --refine (the shading mesh).
    #[arg(long, value_name = "K", default_value_t = DEFAULT_REFINE_STEPS,
          value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(0..=MAX_REFINE_STEPS as u64))]
    pub refine_steps: usize,
}

impl VisibilityArgs {
    /// The settings, with `default_resolution` where `--resolution` is not
    /// given and SH visibility up to `sh_order` (0 = none).
    #[must_use]
    pub fn settings(&self, default_resolution: usize, sh_order: usize) -> PrecomputeSettings {
        PrecomputeSettings {
            resolution: self.resolution.unwrap_or(default_resolution),
            supersampling: self.supersampling,
            tree: TreeSettings {
                threshold: self.threshold,
                refine_steps: self.refine_steps,
                ..TreeSettings::default()
            },
            mode: self.mode,
            sh_order,
        }
    }
}

#[derive(Debug, Args)]
pub struct PrecomputeArgs {
    /// Scene description (TOML); not with --merge.
    #[arg(required_unless_present = "merge")]
    pub scene: Option<PathBuf>,
    #[command(flatten)]
    pub vis: VisibilityArgs,
    /// SH visibility orders for the Wang baseline, e.g. `4,8,16` (the largest
    /// is computed; lower orders are its prefixes). None by default.
    #[arg(long, value_delimiter = ',', value_parser = clap::value_parser!(u64).range(1..=MAX_SH_VISIBILITY_ORDER as u64))]
    pub sh_orders: Vec<u64>,
    /// Worker threads (0 = all cores).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Output cache file (default: SCENE with extension `.bspvt`).
    #[arg(short, long)]
    pub output: Option<PathBuf>,
    /// No progress bar.
    #[arg(long, short = 'q')]
    pub quiet: bool,
    #[command(flatten)]
    pub refine: RefineArgs,
    /// Precompute only shard K of N (`K/N`, K from 0): a contiguous range of
    /// whole 256-vertex chunks; join the parts with --merge. Not with --refine.
    #[arg(long, value_name = "K/N", conflicts_with = "refine")]
    pub shard: Option<String>,
    /// Join shard caches (written by --shard) into the cache of the whole
    /// scene (-o): byte-identical to an unsharded run. Parts from other
    /// settings, scenes or shard plans are refused.
    #[arg(long, num_args = 1.., value_name = "PART", conflicts_with_all = ["scene", "shard", "refine"])]
    pub merge: Vec<PathBuf>,
    /// Recompute even when the cache is valid for these settings (without
    /// it a valid cache is kept, as Python's `Scene.precompute` and the
    /// viewer do).
    #[arg(long, conflicts_with = "merge")]
    pub force: bool,
}

/// Parses `K/N`.
fn parse_shard(s: &str) -> Result<(usize, usize)> {
    let bad = || anyhow::anyhow!("--shard `{s}`: expected K/N with 0 ≤ K < N, e.g. 0/4");
    let (k, n) = s.split_once('/').ok_or_else(bad)?;
    let (k, n): (usize, usize) = (k.trim().parse().map_err(|_| bad())?, n.trim().parse().map_err(|_| bad())?);
    if n == 0 || k >= n {
        return Err(bad());
    }
    Ok((k, n))
}

/// `--merge`: reads every part and writes the joined cache.
fn merge(args: &PrecomputeArgs) -> Result<()> {
    let Some(output) = &args.output else { bail!("--merge needs -o/--output for the joined cache") };
    let parts = args.merge.iter().cloned().map(Part::File).collect();
    let (pre, key) = merge_parts(parts)?;
    polylight_io::bspvt_cache::write_bspvt_cache(output, &pre, &key, None, &[])
        .with_context(|| format!("writing {}", output.display()))?;
    println!("merged {} parts: {} vertices → {}", args.merge.len(), key.total, output.display());
    Ok(())
}

/// Refinement of the shading mesh, shared by `precompute` and `paper`.
#[derive(Debug, Clone, Args)]
pub struct RefineArgs {
    /// Refine the shading mesh where neighbouring vertices disagree about
    /// their visibility (light-independent), and precompute trees for the
    /// new vertices; the refined mesh is stored in the cache.
    #[arg(long)]
    pub refine: bool,
    /// Most vertices of the refined (or tessellated) mesh [default:
    /// `precompute --refine`: twice the input's, or for a scene that is
    /// tessellated the input's plus 200000; tessellation alone: the input's
    /// plus 200000; `paper`: the input's plus as many as the camera sees].
    #[arg(long)]
    pub max_vertices: Option<usize>,
    /// Tessellate first: split triangles until no edge is longer than this
    /// (scene units), light-independently, so that a mesh of large faces
    /// has shading points [default: the scene's bounding-box diagonal / 48,
    /// when the mesh has a longer edge; the tessellated mesh is stored in
    /// the cache].
    #[arg(long)]
    pub max_edge: Option<f64>,
    /// Split an edge whose endpoints' visibility differs on more than this
    /// solid angle (sr).
    #[arg(long, default_value_t = polylight_core::mesh::refine::DEFAULT_THRESHOLD)]
    pub refine_threshold: f64,
}

impl RefineArgs {
    /// The settings with `default_max` vertices unless `--max-vertices`.
    ///
    /// # Errors
    /// A threshold that is not a finite, non-negative number.
    pub fn settings(&self, default_max: usize) -> Result<RefineSettings> {
        let s = RefineSettings {
            max_points: self.max_vertices.unwrap_or(default_max),
            threshold: self.refine_threshold,
            ..RefineSettings::with_budget(0)
        };
        s.validate().map_err(|e| anyhow::anyhow!("--refine-threshold: {e}"))?;
        Ok(s)
    }
}

pub fn run(args: PrecomputeArgs) -> Result<()> {
    if !args.merge.is_empty() {
        return merge(&args);
    }
    let scene = args.scene.clone().expect("clap requires a scene without --merge");
    let sh_order = args.sh_orders.iter().copied().max().unwrap_or(0) as usize;
    let settings = args.vis.settings(DEFAULT_RESOLUTION, sh_order);
    let pool = crate::pool(args.threads)?;
    let t_load = Instant::now();
    let mut renderer = Renderer::open(&scene, RendererOptions::default())
        .with_context(|| format!("loading scene {}", scene.display()))?;
    let output = args.output.clone().unwrap_or_else(|| renderer.default_cache_path());
    let nv = renderer.geometry().positions().len();
    if let Some(shard) = &args.shard {
        let (k, n) = parse_shard(shard)?;
        let bar = Bar::deferred(!args.quiet);
        let t = Instant::now();
        let (pre, key) =
            pool.install(|| renderer.precompute_shard(&settings, k, n, &bar)).context("precomputing visibility")?;
        drop(bar);
        polylight_io::bspvt_cache::write_bspvt_cache(&output, &pre, &key, None, &[])
            .with_context(|| format!("writing {}", output.display()))?;
        println!(
            "shard {k}/{n}: vertices {}..{} of {nv} in {:.2} s → {}",
            key.start,
            key.end,
            t.elapsed().as_secs_f64(),
            output.display()
        );
        return Ok(());
    }
    eprintln!(
        "{}: {nv} vertices, {} triangles (loaded in {:.2} s)",
        scene.display(),
        renderer.geometry().triangles().len(),
        t_load.elapsed().as_secs_f64()
    );
    eprintln!("settings: {settings}");
    for w in renderer.light_warnings() {
        eprintln!("warning: {w}");
    }
    let refine = args.refine.refine.then(|| args.refine.settings(renderer.default_refine_budget())).transpose()?;
    let refine = match (refine, args.refine.max_edge) {
        (r, Some(e)) => {
            let budget = args.refine.max_vertices.unwrap_or(nv + DEFAULT_TESSELLATION_POINTS);
            Some(RefineSettings { max_edge: Some(e), ..r.unwrap_or(RefineSettings::tessellation(e, budget)) })
        }
        (None, None) => renderer
            .with_tessellation(None)
            .map(|r| RefineSettings { max_points: args.refine.max_vertices.unwrap_or(r.max_points), ..r }),
        (r, None) => renderer.with_tessellation(r),
    };
    if let Some(r) = &refine {
        r.validate().map_err(|e| anyhow::anyhow!("--max-edge: {e}"))?;
    }
    let bar = Bar::deferred(!args.quiet);
    let outcome = pool.install(|| {
        if args.force {
            let seconds = renderer.compute_visibility(&output, &settings, refine, &bar)?;
            Ok(VisibilityOutcome::Computed { seconds, replaced: None })
        } else {
            renderer.ensure_visibility(&output, &settings, refine, &bar)
        }
    });
    drop(bar);
    let secs = match outcome.context("precomputing visibility")? {
        VisibilityOutcome::Cached => {
            println!("{} is valid for these settings: kept (--force recomputes it)", output.display());
            return Ok(());
        }
        VisibilityOutcome::Computed { seconds, replaced } => {
            if let Some(why) = replaced {
                eprintln!("replacing {}: {why}", output.display());
            }
            seconds
        }
    };
    if let Some(r) = &refine {
        let mut how = Vec::new();
        if let Some(e) = r.max_edge {
            how.push(format!("tessellated to edges ≤ {e:.4}"));
        }
        if r.max_rounds > 0 {
            how.push(format!("refined where D > {} sr", r.threshold));
        }
        println!(
            "shading mesh: {nv} → {} vertices ({}, at most {})",
            renderer.scene().shading().len(),
            how.join(", then "),
            r.max_points
        );
    }
    for layer in renderer.loaded_plane_layers() {
        let n = layer.plane.normal;
        println!(
            "  plane layer for the light plane n·p = {:.4}, n = ({:.4}, {:.4}, {:.4}) (geometry lies behind it): {} nodes",
            layer.plane.offset,
            n.x,
            n.y,
            n.z,
            layer.visibility.trees.nodes().len()
        );
    }
    let pre = renderer.visibility().expect("set above").clone();
    let nv = renderer.scene().shading().len();
    let st = pre.trees.stats();
    let leaves = st.leaves_invisible + st.leaves_visible + st.leaves_partial;
    println!(
        "precompute: {nv} vertices in {secs:.2} s ({:.3} ms/vertex, {} threads)",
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
    for n in &args.sh_orders {
        let b = ShVisibility::bytes_per_vertex(*n as usize);
        println!("              SH visibility n={n}: {b} B/vertex ({:.1} MB)", (b * nv) as f64 / 1e6);
    }
    println!("  cache       {}", output.display());
    Ok(())
}
