//! `polylight paper`: the paper's experiment as one command (paper §4,
//! Fig. 2 and Table 1) — a thin shell over `polylight_lab::experiment`.

use crate::choice::FilmArgs;
use crate::cmd::precompute::VisibilityArgs;
use crate::progress::Stderr;
use anyhow::{Result, bail};
use clap::Args;
use polylight_core::mesh::refine::RefineSettings;
use polylight_core::render::ShadingMode;
use polylight_core::visibility::precompute::DEFAULT_RESOLUTION;
use polylight_lab::experiment::{self, PaperSettings};
use std::path::PathBuf;

/// The default scene and its `--quick` variant.
const SCENE: &str = "scenes/dragon.toml";
const QUICK_SCENE: &str = "scenes/dragon_quick.toml";

#[derive(Debug, Args)]
pub struct PaperArgs {
    /// Scene file [default: scenes/dragon.toml; with --quick: scenes/dragon_quick.toml].
    #[arg(long)]
    pub scene: Option<PathBuf>,
    /// A MERL .binary(.gz) file replacing the material of the scene's first mesh
    /// (the dragon), e.g. the real fruitwood-241.binary.
    #[arg(long)]
    pub brdf: Option<PathBuf>,
    /// A mesh file replacing the scene's first mesh (the dragon).
    #[arg(long)]
    pub mesh: Option<PathBuf>,
    /// SH orders to compare.
    #[arg(long, value_delimiter = ',', default_value = "4,8,16")]
    pub orders: Vec<usize>,
    /// Samples per pixel of the Monte Carlo reference, a perfect square [default: 256; with --quick: 16].
    #[arg(long)]
    pub spp: Option<u32>,
    /// Output folder.
    #[arg(short, long, default_value = "out/paper")]
    pub out: PathBuf,
    /// Timed repetitions of each frame; the median is reported [default: 3; with --quick: 1].
    #[arg(long)]
    pub frames: Option<usize>,
    /// Shadow rays per light and evaluation of the `ratio` column (the
    /// unshadowed SH light step times a stochastic shadow ratio, Heitz et al.
    /// 2018); 0 leaves it out. `bench`: of `ratio` and `hybrid`.
    #[arg(long, default_value_t = polylight_engine::settings::DEFAULT_SHADOW_RAYS)]
    pub shadow_rays: u32,
    /// Small and fast: the res3 dragon at 480×270, 16 spp, cube maps R = 8
    /// (each only where not given explicitly).
    #[arg(long)]
    pub quick: bool,
    /// Worker threads (0 = all cores).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Zoomed crop for the figure, `x,y,w,h` in pixels of the full frame
    /// (default: under the dragon's front claws in the default scene).
    #[arg(long, value_delimiter = ',', num_args = 1)]
    pub crop: Option<Vec<usize>>,
    #[command(flatten)]
    pub vis: VisibilityArgs,
    #[command(flatten)]
    pub film: FilmArgs,
    /// Only the input mesh (the paper's set-up): no refined mesh, no uniform
    /// comparison.
    #[arg(long)]
    pub no_refine: bool,
    /// Most vertices of the refined mesh [default: the input's plus as many
    /// as the camera sees, so at most twice the shaded vertices].
    #[arg(long)]
    pub max_vertices: Option<usize>,
    /// Refinement threshold (sr), see `polylight precompute --refine-threshold`.
    #[arg(long, default_value_t = polylight_core::mesh::refine::DEFAULT_THRESHOLD)]
    pub refine_threshold: f64,
    /// Shading modes to run every method in: `vertex` (the paper: radiance
    /// at the points, interpolated), `pixel` (the BRDF side per pixel from
    /// the per-point light step, once per triangle the pixel's samples hit)
    /// and `sample` (at every pixel sample).
    #[arg(long, value_delimiter = ',', value_parser = crate::choice::parser::<ShadingMode>(), default_value = "vertex,pixel")]
    pub shading: Vec<ShadingMode>,
    /// No progress bars.
    #[arg(long, short = 'q')]
    pub quiet: bool,
}

impl PaperArgs {
    /// The experiment's settings: explicit options win, `--quick` lowers the
    /// defaults of the others.
    ///
    /// # Errors
    /// A malformed `--crop`.
    pub fn settings(&self) -> Result<PaperSettings> {
        let q = self.quick;
        let crop = match self.crop.as_deref() {
            None => None,
            Some(&[x, y, w, h]) => Some([x, y, w, h]),
            Some(c) => bail!("--crop needs four numbers x,y,w,h, got {}", c.len()),
        };
        let command = std::iter::once("polylight".to_string()).chain(std::env::args().skip(1)).collect::<Vec<_>>();
        Ok(PaperSettings {
            scene: self.scene.clone().unwrap_or_else(|| PathBuf::from(if q { QUICK_SCENE } else { SCENE })),
            brdf: self.brdf.clone(),
            mesh: self.mesh.clone(),
            orders: self.orders.clone(),
            spp: self.spp.unwrap_or(if q { 16 } else { 256 }),
            frames: self.frames.unwrap_or(if q { 1 } else { 3 }),
            visibility: self.vis.settings(if q { 8 } else { DEFAULT_RESOLUTION }, 0),
            film: self.film.film(0),
            refine: (!self.no_refine).then(|| RefineSettings {
                max_points: self.max_vertices.unwrap_or(0),
                threshold: self.refine_threshold,
                ..RefineSettings::with_budget(0)
            }),
            uniform: !self.no_refine,
            shadings: self.shading.clone(),
            crop,
            shadow_rays: self.shadow_rays,
            out: self.out.clone(),
            command: command.join(" "),
        })
    }
}

pub fn run(args: PaperArgs) -> Result<()> {
    let settings = args.settings()?;
    settings.validate()?;
    let pool = crate::pool(args.threads)?;
    let threads = pool.current_num_threads();
    let reporter = Stderr { quiet: args.quiet };
    let results = pool.install(|| experiment::run(&settings, threads, &reporter)).map_err(|e| {
        anyhow::Error::new(e).context(format!(
            "the paper experiment on {} (for the default dragon scene, run scripts/fetch_assets.sh first)",
            settings.scene.display()
        ))
    })?;
    println!(
        "wrote {}/report.md, results.json, figure2.png, figure2_error.png, figure_vertex_error.png, order_plot.png ({:.0} s)",
        settings.out.display(),
        results.total_seconds
    );
    Ok(())
}
