//! `polylight compare TEST.exr REFERENCE.exr`: error metrics over covered
//! pixels (definitions in `polylight_core::metrics`), as a table or JSON,
//! and optionally a false-colour error heatmap PNG.

use anyhow::{Context, Result};
use clap::Args;
use polylight_core::metrics::{Comparison, ErrorStats, compare, error_heatmap};
use polylight_core::tonemap::ToneMap;
use polylight_io::image::{read_exr, write_rgb8_png};
use serde::Serialize;
use std::path::PathBuf;

#[derive(Debug, Args)]
pub struct CompareArgs {
    /// The image under test (OpenEXR).
    pub test: PathBuf,
    /// The reference image (OpenEXR); relative RMSE and the linear PSNR
    /// peak are taken from it.
    pub reference: PathBuf,
    /// Print JSON instead of a table (PSNR of identical images is `null`, i.e. +∞).
    #[arg(long)]
    pub json: bool,
    /// Write a false-colour map of the per-pixel error (cubehelix) to this PNG.
    #[arg(long, value_name = "PNG")]
    pub heatmap: Option<PathBuf>,
    /// Error shown as white in the heatmap (default: the largest per-pixel error).
    #[arg(long, value_name = "ERROR")]
    pub heatmap_max: Option<f64>,
    /// Exposure in stops for the tone-mapped metrics (the PNG tone map).
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub exposure: f64,
}

#[derive(Debug, Serialize)]
struct StatsJson {
    rmse: f64,
    rel_rmse: f64,
    max_error: f64,
    max_error_at: [usize; 2],
    psnr_db: f64,
    psnr_peak: f64,
}

impl From<&ErrorStats> for StatsJson {
    fn from(s: &ErrorStats) -> Self {
        Self {
            rmse: s.rmse,
            rel_rmse: s.rel_rmse,
            max_error: s.max_error,
            max_error_at: [s.max_error_at.0, s.max_error_at.1],
            psnr_db: s.psnr,
            psnr_peak: s.peak,
        }
    }
}

#[derive(Debug, Serialize)]
struct CompareJson {
    test: String,
    reference: String,
    width: usize,
    height: usize,
    covered_pixels: usize,
    coverage_mismatches: usize,
    exposure: f64,
    linear: StatsJson,
    tone_mapped: StatsJson,
    #[serde(skip_serializing_if = "Option::is_none")]
    heatmap: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    heatmap_max: Option<f64>,
}

pub fn run(a: CompareArgs) -> Result<()> {
    if !a.exposure.is_finite() {
        anyhow::bail!("--exposure must be a finite number of stops, got {}", a.exposure);
    }
    if let Some(m) = a.heatmap_max
        && !(m.is_finite() && m > 0.0)
    {
        anyhow::bail!("--heatmap-max must be a positive number, got {m}");
    }
    let test = read_exr(&a.test).context("reading the test image")?;
    let reference = read_exr(&a.reference).context("reading the reference image")?;
    let tone = ToneMap { exposure: a.exposure };
    let c = compare(&test, &reference, &tone)
        .with_context(|| format!("comparing {} with {}", a.test.display(), a.reference.display()))?;
    let mut heat_scale = None;
    if let Some(path) = &a.heatmap {
        let (img, scale) = error_heatmap(&test, &reference, a.heatmap_max)?;
        write_rgb8_png(path, &img).context("writing the heatmap")?;
        heat_scale = Some(scale);
    }
    if a.json {
        let j = CompareJson {
            test: a.test.display().to_string(),
            reference: a.reference.display().to_string(),
            width: test.width,
            height: test.height,
            covered_pixels: c.covered_pixels,
            coverage_mismatches: c.coverage_mismatches,
            exposure: a.exposure,
            linear: (&c.linear).into(),
            tone_mapped: (&c.tone_mapped).into(),
            heatmap: a.heatmap.as_ref().map(|p| p.display().to_string()),
            heatmap_max: heat_scale,
        };
        println!("{}", serde_json::to_string_pretty(&j)?);
    } else {
        print_table(&a, &c, test.width, test.height, heat_scale);
    }
    Ok(())
}

fn print_table(a: &CompareArgs, c: &Comparison, w: usize, h: usize, heat: Option<f64>) {
    println!("test:      {}", a.test.display());
    println!("reference: {}", a.reference.display());
    println!(
        "{w}×{h}, {} covered pixels ({} covered in only one image), tone map exposure {:+} stops",
        c.covered_pixels, c.coverage_mismatches, a.exposure
    );
    println!();
    println!("{:<12} {:>14} {:>14}", "metric", "linear", "tone-mapped");
    let row = |name: &str, l: f64, t: f64| println!("{name:<12} {l:>14.6e} {t:>14.6e}");
    row("RMSE", c.linear.rmse, c.tone_mapped.rmse);
    row("rel. RMSE", c.linear.rel_rmse, c.tone_mapped.rel_rmse);
    row("max error", c.linear.max_error, c.tone_mapped.max_error);
    println!("{:<12} {:>14.3} {:>14.3}", "PSNR (dB)", c.linear.psnr, c.tone_mapped.psnr);
    println!(
        "max error at pixel ({}, {}) linear, ({}, {}) tone-mapped; linear PSNR peak {:.6e}",
        c.linear.max_error_at.0,
        c.linear.max_error_at.1,
        c.tone_mapped.max_error_at.0,
        c.tone_mapped.max_error_at.1,
        c.linear.peak
    );
    if let (Some(p), Some(s)) = (&a.heatmap, heat) {
        println!("heatmap: {} (white = per-pixel RMS error {s:.6e})", p.display());
    }
}
