//! `polylight sh …`: spherical-harmonics tools for checking other code against ours.

use anyhow::{Context, Result};
use clap::Subcommand;
use polylight_io::vertex_list::parse_vertex_list;
use polylight_math::shint::integrate_sh;
use polylight_math::sphere::SphericalPolygon;

#[derive(Debug, Subcommand)]
pub enum ShCommand {
    /// Prints the n² coefficients ∫_P Y_k(ω) dω of a spherical polygon as a
    /// JSON array (index k = l² + l + m, real SH with Condon–Shortley phase).
    Polygon {
        /// SH order n (bands l = 0 … n−1).
        #[arg(long)]
        order: usize,
        /// Vertex directions "x,y,z x,y,z …", counter-clockwise as seen from
        /// outside the sphere; normalised by the tool.
        #[arg(long, allow_hyphen_values = true)]
        vertices: String,
    },
}

pub fn run(cmd: ShCommand) -> Result<()> {
    match cmd {
        ShCommand::Polygon { order, vertices } => {
            polylight_engine::settings::validate_order(order).map_err(|e| anyhow::anyhow!("--order: {e}"))?;
            let dirs = parse_vertex_list(&vertices)?;
            let poly = SphericalPolygon::new(&dirs).context("invalid --vertices")?;
            let coeffs = integrate_sh(&poly, order);
            println!("{}", serde_json::to_string(&coeffs)?);
            Ok(())
        }
    }
}
