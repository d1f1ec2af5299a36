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
    /// Precomputes per-vertex visibility (BSPVTs, optional SH visibility) into a cache file.
    Precompute(cmd::precompute::PrecomputeArgs),
    /// Visibility-tree inspection tools.
    #[command(subcommand)]
    Bspvt(cmd::bspvt::BspvtCommand),
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Sh(c) => cmd::sh::run(c),
        Command::Precompute(a) => cmd::precompute::run(a),
        Command::Bspvt(c) => cmd::bspvt::run(c),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
