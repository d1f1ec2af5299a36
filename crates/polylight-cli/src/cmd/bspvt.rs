//! `polylight bspvt show SCENE --vertex I -o vertex.png`: the tree figure
//! of one shading point (`polylight_lab::tree_figure`: its unfolded cube
//! map, the tree's leaf cells by V̄, the lights seen from it). The trees come
//! from the visibility cache (`--cache`, else the scene's default one when
//! it is valid; a refined cache's points included), or are built for the
//! figure when there is none.

use super::precompute::VisibilityArgs;
use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use polylight_core::visibility::precompute::DEFAULT_RESOLUTION;
use polylight_engine::{EngineError, Renderer, RendererOptions};
use polylight_io::image::write_rgb8_png;
use polylight_lab::tree_figure::{FigureSettings, vertex_figure};
use polylight_math::cubemap::FACE_NAMES;
use std::path::PathBuf;

#[derive(Debug, Subcommand)]
pub enum BspvtCommand {
    /// Draws one shading point's cube map and tree leaf cells to a PNG.
    Show(ShowArgs),
}

#[derive(Debug, Args)]
pub struct ShowArgs {
    /// Scene description (TOML).
    pub scene: PathBuf,
    /// Shading point (vertex) index (global, over all meshes; with a refined
    /// cache, over the refined mesh's points).
    #[arg(long)]
    pub vertex: usize,
    /// The visibility cache whose trees to show (default: the scene's
    /// `.bspvt` file when it is valid; without one the trees are built for
    /// the figure with the settings below).
    #[arg(long)]
    pub cache: Option<PathBuf>,
    #[command(flatten)]
    pub vis: VisibilityArgs,
    /// Pixels per face edge.
    #[arg(long, default_value_t = 192)]
    pub face_size: usize,
    /// Draw the scene's light polygons as seen from the vertex (the default
    /// when the scene has lights).
    #[arg(long, conflicts_with = "no_light")]
    pub light: bool,
    /// Do not draw the lights.
    #[arg(long)]
    pub no_light: bool,
    /// Output PNG.
    #[arg(short, long)]
    pub output: PathBuf,
}

pub fn run(cmd: BspvtCommand) -> Result<()> {
    let BspvtCommand::Show(args) = cmd;
    let mut renderer = Renderer::open(&args.scene, RendererOptions::default())
        .with_context(|| format!("loading scene {}", args.scene.display()))?;
    match &args.cache {
        Some(cache) => {
            renderer.load_visibility(cache, None).with_context(|| format!("loading {}", cache.display()))?;
        }
        None => match renderer.load_visibility(&renderer.default_cache_path(), None) {
            Ok(_) | Err(EngineError::NoVisibilityCache { .. }) => {}
            Err(e) => eprintln!("not using {}: {e}", renderer.default_cache_path().display()),
        },
    }
    let fig = FigureSettings {
        point: args.vertex,
        precompute: args.vis.settings(DEFAULT_RESOLUTION, 0),
        face_size: args.face_size,
        light: if args.light {
            Some(true)
        } else if args.no_light {
            Some(false)
        } else {
            None
        },
    };
    let figure = vertex_figure(&renderer, &fig)?;
    write_rgb8_png(&args.output, &figure.image).with_context(|| format!("writing {}", args.output.display()))?;
    println!("{}", figure.summary);
    let layout = &figure.layout;
    if layout.light_pixels.iter().sum::<usize>() > 0 {
        let on: Vec<&str> = (0..6).filter(|&f| layout.light_pixels[f] > 0).map(|f| FACE_NAMES[f]).collect();
        println!("light outline drawn on faces {}", on.join(", "));
    }
    println!("wrote {}", args.output.display());
    Ok(())
}

#[cfg(test)]
mod tests {
    use clap::Parser;

    #[test]
    fn show_writes_the_lab_s_figure_and_refuses_conflicting_flags() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("v0.png");
        let scene = format!("{}/../../scenes/quad.toml", env!("CARGO_MANIFEST_DIR"));
        let argv = ["polylight", "bspvt", "show", &scene, "--vertex", "0", "--resolution", "16", "-o"];
        let cli = crate::Cli::try_parse_from(argv.iter().copied().chain([out.to_str().unwrap()])).unwrap();
        let crate::Command::Bspvt(cmd) = cli.command else { panic!("not bspvt") };
        super::run(cmd).unwrap();
        let img = polylight_io::image::read_png_rgb8(&out).unwrap();
        assert_eq!((img.width, img.height), (4 * 192, 3 * 192));
        let r = polylight_engine::Renderer::open(std::path::Path::new(&scene), Default::default()).unwrap();
        let fig = polylight_lab::tree_figure::FigureSettings {
            point: 0,
            precompute: polylight_core::visibility::PrecomputeSettings { resolution: 16, ..Default::default() },
            face_size: 192,
            light: None,
        };
        assert_eq!(img.pixels, polylight_lab::tree_figure::vertex_figure(&r, &fig).unwrap().image.pixels);
        let conflicting =
            ["polylight", "bspvt", "show", "x.toml", "--vertex", "0", "-o", "o.png", "--light", "--no-light"];
        assert!(crate::Cli::try_parse_from(conflicting).is_err());
    }
}
