//! `polylight export SCENE -o DIR`: the scene as polylight loaded it, for
//! other renderers (`scripts/vs_mitsuba.py`; the files:
//! `polylight_lab::export`).

use anyhow::{Context, Result};
use clap::Args;
use std::path::PathBuf;

#[derive(Debug, Args)]
pub struct ExportArgs {
    /// Scene file (TOML).
    pub scene: PathBuf,
    /// Output folder (created if missing; files in it are replaced).
    #[arg(short = 'o', long)]
    pub output: PathBuf,
    /// Replace the camera's image width (pixels).
    #[arg(long)]
    pub width: Option<usize>,
    /// Replace the camera's image height (pixels).
    #[arg(long)]
    pub height: Option<usize>,
}

pub fn run(args: ExportArgs) -> Result<()> {
    let s = polylight_lab::export::export_scene(&args.scene, &args.output, (args.width, args.height))
        .with_context(|| format!("exporting scene {}", args.scene.display()))?;
    println!(
        "exported {} meshes ({} triangles, {} degenerate dropped), {} lights, {} materials → {}",
        s.meshes,
        s.triangles,
        s.degenerate_dropped,
        s.lights,
        s.materials,
        args.output.display()
    );
    Ok(())
}
