//! The `polylight` command-line tool. The only crate that prints.

mod choice;
mod cmd;
mod progress;

use clap::{Parser, Subcommand};

/// Noise-free rendering of polygonal area lights on scenes with measured
/// BRDFs: BSPVT visibility + spherical harmonics.
#[derive(Debug, Parser)]
#[command(name = "polylight", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// BRDF tools: MERL files, analytic models, SH projection.
    #[command(subcommand)]
    Brdf(cmd::brdf::BrdfCommand),
    /// Spherical-harmonics tools.
    #[command(subcommand)]
    Sh(cmd::sh::ShCommand),
    /// Compares a test EXR with a reference EXR over covered pixels: RMSE,
    /// relative RMSE, max error and PSNR, linear and after the PNG tone map.
    Compare(cmd::compare::CompareArgs),
    /// Composes labelled images side by side into one PNG, with an optional
    /// zoomed crop.
    Figure(cmd::figure::FigureArgs),
    /// Renders a scene file to OpenEXR (+ a PNG beside it).
    Render(cmd::render::RenderArgs),
    /// Precomputes per-vertex visibility (BSPVTs, optional SH visibility) into a cache file.
    Precompute(cmd::precompute::PrecomputeArgs),
    /// Visibility-tree inspection tools.
    #[command(subcommand)]
    Bspvt(cmd::bspvt::BspvtCommand),
    /// The paper's experiment as one command: precompute, reference, proposed
    /// and Wang et al. at n = 4, 8, 16, then report.md, results.json and figures.
    Paper(Box<cmd::paper::PaperArgs>),
    /// Time per frame of every SH method at each order (the paper's Table 1 and
    /// the performance targets) on the paper's scene, without reference or report.
    Bench(Box<cmd::bench::BenchArgs>),
    /// Writes the scene as polylight loaded it (meshes as PLY with the final
    /// normals, camera, lights and resolved materials as JSON) for other renderers.
    Export(cmd::export::ExportArgs),
    /// Interactive relighting in the browser: serves the page (web/dist) and
    /// one live renderer per browser tab over a WebSocket.
    View(Box<cmd::view::ViewArgs>),
}

/// A rayon pool of `threads` workers (0 = all cores); the one place the CLI
/// builds a pool.
///
/// # Errors
/// If the pool cannot be built.
pub fn pool(threads: usize) -> anyhow::Result<rayon::ThreadPool> {
    use anyhow::Context;
    rayon::ThreadPoolBuilder::new().num_threads(threads).build().context("building the thread pool")
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Brdf(c) => cmd::brdf::run(c),
        Command::Sh(c) => cmd::sh::run(c),
        Command::Compare(a) => cmd::compare::run(a),
        Command::Figure(a) => cmd::figure::run(a),
        Command::Render(a) => cmd::render::run(a),
        Command::Precompute(a) => cmd::precompute::run(a),
        Command::Bspvt(c) => cmd::bspvt::run(c),
        Command::Paper(a) => cmd::paper::run(*a),
        Command::Bench(a) => cmd::bench::run(*a),
        Command::Export(a) => cmd::export::run(a),
        Command::View(a) => cmd::view::run(*a),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
