//! `polylight figure`: labelled side-by-side figures with an optional
//! zoomed crop (layout in `polylight_plot::figure`).
//!
//! ```text
//! polylight figure --out fig.png --label Reference ref.png --label Proposed ours.exr \
//!     [--crop x,y,w,h --zoom 4] [--columns N] [--text-scale 2] [--exposure 0]
//! ```
//! Images are PNG, or EXR (tone-mapped like every polylight PNG). The i-th
//! `--label` names the i-th image; without labels the file names are used.

use anyhow::{Result, bail};
use clap::Args;
use polylight_core::tonemap::ToneMap;
use polylight_io::image::{read_exr, read_png_rgb8, write_rgb8_png};
use polylight_plot::figure::{Crop, FigureStyle, Panel, compose};
use std::path::{Path, PathBuf};

#[derive(Debug, Args)]
pub struct FigureArgs {
    /// Output PNG.
    #[arg(long, short = 'o', value_name = "PNG")]
    pub out: PathBuf,
    /// Input images (PNG, or EXR which is tone-mapped), left to right.
    #[arg(required = true, value_name = "IMAGE")]
    pub images: Vec<PathBuf>,
    /// A label per image, in the same order (repeat the flag).
    #[arg(long, value_name = "TEXT")]
    pub label: Vec<String>,
    /// Region to magnify under every image: `x,y,w,h` in pixels.
    #[arg(long, value_name = "X,Y,W,H", value_delimiter = ',', num_args = 1)]
    pub crop: Option<Vec<usize>>,
    /// Magnification of the crop (nearest neighbour).
    #[arg(long, default_value_t = 4)]
    pub zoom: usize,
    /// Images per row (0 = all in one row).
    #[arg(long, default_value_t = 0)]
    pub columns: usize,
    /// Label size: text of line height 9·N pixels (the embedded DejaVu Sans;
    /// labels may use any character it covers, e.g. θ, ×, φ, ², ≤, —, é).
    #[arg(long, default_value_t = 2)]
    pub text_scale: usize,
    /// Exposure in stops for EXR inputs.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub exposure: f64,
}

/// The crop `x,y,w,h`.
fn crop(v: &[usize], zoom: usize) -> Result<Crop> {
    match *v {
        [x, y, width, height] => Ok(Crop { x, y, width, height, zoom }),
        _ => bail!("--crop: expected four non-negative integers x,y,w,h, got {}", v.len()),
    }
}

fn load(path: &Path, tone: &ToneMap) -> Result<polylight_core::tonemap::Rgb8Image> {
    let is_exr = path.extension().is_some_and(|e| e.eq_ignore_ascii_case("exr"));
    Ok(if is_exr { tone.to_rgb8(&read_exr(path)?) } else { read_png_rgb8(path)? })
}

pub fn run(a: FigureArgs) -> Result<()> {
    if !a.label.is_empty() && a.label.len() != a.images.len() {
        bail!("{} --label flags for {} images: give one label per image, or none", a.label.len(), a.images.len());
    }
    if !a.exposure.is_finite() {
        bail!("--exposure must be a finite number of stops, got {}", a.exposure);
    }
    let tone = ToneMap { exposure: a.exposure };
    let mut panels = Vec::new();
    for (i, path) in a.images.iter().enumerate() {
        let label = a
            .label
            .get(i)
            .cloned()
            .unwrap_or_else(|| path.file_name().map_or_else(String::new, |n| n.to_string_lossy().into_owned()));
        panels.push(Panel { image: load(path, &tone)?, label });
    }
    let crop = a.crop.as_deref().map(|v| crop(v, a.zoom)).transpose()?;
    let style = FigureStyle { columns: a.columns, text_scale: a.text_scale, ..FigureStyle::default() };
    let fig = compose(&panels, crop.as_ref(), &style)?;
    write_rgb8_png(&a.out, &fig)?;
    Ok(())
}
