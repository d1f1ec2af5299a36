//! `polylight sh …`: spherical-harmonics tools for checking other code against ours.

use anyhow::{Context, Result, bail};
use clap::Subcommand;
use polylight_math::DVec3;
use polylight_math::sh::MAX_ORDER;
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
            if !(1..=MAX_ORDER).contains(&order) {
                bail!("--order must be between 1 and {MAX_ORDER}, got {order}");
            }
            let dirs = parse_vertices(&vertices)?;
            let poly = SphericalPolygon::new(&dirs).context("invalid --vertices")?;
            let coeffs = integrate_sh(&poly, order);
            println!("{}", serde_json::to_string(&coeffs)?);
            Ok(())
        }
    }
}

/// Parses `"x,y,z x,y,z …"` (whitespace- or semicolon-separated triples).
pub fn parse_vertices(s: &str) -> Result<Vec<DVec3>> {
    let mut out = Vec::new();
    for (i, tok) in s.split(|c: char| c.is_whitespace() || c == ';').filter(|t| !t.is_empty()).enumerate() {
        let parts: Vec<&str> = tok.split(',').collect();
        if parts.len() != 3 {
            bail!("vertex {} (`{tok}`): expected three comma-separated numbers x,y,z", i + 1);
        }
        let mut v = [0.0; 3];
        for (j, p) in parts.iter().enumerate() {
            v[j] = p
                .trim()
                .parse::<f64>()
                .with_context(|| format!("vertex {} (`{tok}`): `{p}` is not a number", i + 1))?;
            if !v[j].is_finite() {
                bail!("vertex {} (`{tok}`): coordinates must be finite", i + 1);
            }
        }
        out.push(DVec3::from_array(v));
    }
    if out.len() < 3 {
        bail!("--vertices needs at least 3 vertices, got {}", out.len());
    }
    Ok(out)
}
