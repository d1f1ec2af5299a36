//! The `polylight` command-line tool. The only crate that prints.

mod cmd;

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
    /// Spherical-harmonics tools.
    #[command(subcommand)]
    Sh(cmd::sh::ShCommand),
    /// Renders a scene file to OpenEXR (+ a PNG beside it).
    Render(cmd::render::RenderArgs),
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Sh(c) => cmd::sh::run(c),
        Command::Render(a) => cmd::render::run(a),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
