//! Side-by-side figures: several 8-bit images with text labels in one
//! image, optionally with a zoomed crop under each panel (used by the paper
//! report, `polylight paper`, and by `polylight figure`).
//!
//! # Layout
//!
//! Panels fill a grid of `columns` columns (0 = all in one row), row by
//! row. Every cell has the same size:
//!
//! * width `W = max(image widths, crop width · zoom, label widths)`,
//! * height: label line ([`label_height`]`(text_scale)` px) + `padding` +
//!   tallest image, plus, with a crop, `padding` + `crop height · zoom`,
//!
//! with `padding` pixels between cells and around the figure. Each image is
//! drawn at the cell's top-left under its label. With a crop, the region is
//! outlined on every image (1-px frame just outside it, in `crop_colour`) and
//! shown below, upscaled by nearest neighbour (each source pixel becomes a
//! `zoom × zoom` block), also framed. Labels are set in the embedded font of
//! [`text`] (any Unicode the font covers: θ, ×, accents, …) at
//! [`TEXT_PX_PER_SCALE`]` · text_scale` pixels.

pub mod text;

use polylight_core::tonemap::Rgb8Image;

/// Largest figure side accepted (pixels); guards against absurd zoom factors.
pub const MAX_FIGURE_SIDE: usize = 1 << 15;

/// A labelled image.
#[derive(Debug, Clone)]
pub struct Panel {
    /// The image (PNG-ready sRGB).
    pub image: Rgb8Image,
    /// Text above the image (one line; see [`text`] for the characters covered).
    pub label: String,
}

/// A rectangle to magnify, the same in every panel.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Crop {
    /// Left column.
    pub x: usize,
    /// Top row.
    pub y: usize,
    /// Width in source pixels.
    pub width: usize,
    /// Height in source pixels.
    pub height: usize,
    /// Integer magnification (nearest neighbour).
    pub zoom: usize,
}

/// Colours and spacing of a figure.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FigureStyle {
    /// Panels per row (0 = all in one row).
    pub columns: usize,
    /// Pixels between cells and around the figure.
    pub padding: usize,
    /// Label size: [`TEXT_PX_PER_SCALE`]` · text_scale` pixels of line height.
    pub text_scale: usize,
    /// Background colour.
    pub background: [u8; 3],
    /// Label colour.
    pub text_colour: [u8; 3],
    /// Colour of the crop frames.
    pub crop_colour: [u8; 3],
}

impl Default for FigureStyle {
    fn default() -> Self {
        Self {
            columns: 0,
            padding: 8,
            text_scale: 2,
            background: [255, 255, 255],
            text_colour: [0, 0, 0],
            crop_colour: [230, 30, 30],
        }
    }
}

/// Why a figure cannot be composed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FigureError {
    /// Nothing to compose.
    #[error("a figure needs at least one image")]
    NoPanels,
    /// The crop is empty or its zoom is 0.
    #[error("crop {width}×{height} with zoom {zoom} is empty (width, height and zoom must be ≥ 1)")]
    EmptyCrop {
        /// Crop width.
        width: usize,
        /// Crop height.
        height: usize,
        /// Zoom.
        zoom: usize,
    },
    /// The crop does not fit inside a panel's image.
    #[error("crop {x},{y},{w},{h} does not fit in image {panel} (`{label}`, {iw}×{ih})")]
    CropOutside {
        /// Panel index.
        panel: usize,
        /// Panel label.
        label: String,
        /// Crop rectangle.
        x: usize,
        /// Crop rectangle.
        y: usize,
        /// Crop rectangle.
        w: usize,
        /// Crop rectangle.
        h: usize,
        /// Image width.
        iw: usize,
        /// Image height.
        ih: usize,
    },
    /// A panel's pixel buffer does not match its size.
    #[error("image {panel} (`{label}`) has inconsistent size")]
    Inconsistent {
        /// Panel index.
        panel: usize,
        /// Panel label.
        label: String,
    },
    /// The figure would be larger than [`MAX_FIGURE_SIDE`].
    #[error("figure would be {width}×{height} pixels (limit {MAX_FIGURE_SIDE} per side)")]
    TooLarge {
        /// Width.
        width: usize,
        /// Height.
        height: usize,
    },
}

/// Line height in pixels of text at `scale` 1 (labels use
/// `TEXT_PX_PER_SCALE · text_scale`); at the default scale 2 the capitals are
/// about 11 px tall.
pub const TEXT_PX_PER_SCALE: f32 = 9.0;

fn scale_px(scale: usize) -> f32 {
    TEXT_PX_PER_SCALE * scale.max(1) as f32
}

/// Height in pixels of a label line at `scale` (the line box).
#[must_use]
pub fn label_height(scale: usize) -> usize {
    text::measure("", scale_px(scale)).height_px()
}

/// Width in pixels of `text` drawn at `scale` (advance width, rounded up).
#[must_use]
pub fn text_width(text: &str, scale: usize) -> usize {
    text::measure(text, scale_px(scale)).width_px()
}

/// Draws `text` with the top-left corner of its line box at `(x, y)`;
/// pixels outside the image are skipped.
pub fn draw_text(img: &mut Rgb8Image, x: usize, y: usize, text: &str, scale: usize, colour: [u8; 3]) {
    text::draw(img, x as f32, y as f32, text, &text::TextStyle::new(scale_px(scale)).colour(colour));
}

/// Copies `src` into `dst` with its top-left at `(x, y)`.
fn blit(dst: &mut Rgb8Image, src: &Rgb8Image, x: usize, y: usize) {
    for sy in 0..src.height {
        for sx in 0..src.width {
            dst.put(x + sx, y + sy, src.pixels[sy * src.width + sx]);
        }
    }
}

/// A 1-px frame just outside the rectangle `(x, y, w, h)` (parts falling
/// off the left/top edge are skipped).
fn frame(dst: &mut Rgb8Image, x: usize, y: usize, w: usize, h: usize, c: [u8; 3]) {
    let (x0, y0) = (x as isize - 1, y as isize - 1);
    let (x1, y1) = ((x + w) as isize, (y + h) as isize);
    let mut put = |px: isize, py: isize| {
        if px >= 0 && py >= 0 {
            dst.put(px as usize, py as usize, c);
        }
    };
    for px in x0..=x1 {
        put(px, y0);
        put(px, y1);
    }
    for py in y0..=y1 {
        put(x0, py);
        put(x1, py);
    }
}

/// The crop of `src`, upscaled by nearest neighbour.
#[must_use]
pub fn zoomed(src: &Rgb8Image, crop: &Crop) -> Rgb8Image {
    let (w, h) = (crop.width * crop.zoom, crop.height * crop.zoom);
    let mut out = Rgb8Image::filled(w, h, [0; 3]);
    for y in 0..h {
        for x in 0..w {
            out.pixels[y * w + x] = src.get(crop.x + x / crop.zoom, crop.y + y / crop.zoom);
        }
    }
    out
}

/// Composes the figure (module docs).
///
/// # Errors
/// No panels, an empty crop, a crop outside an image, inconsistent panel
/// buffers, or a figure larger than [`MAX_FIGURE_SIDE`].
pub fn compose(panels: &[Panel], crop: Option<&Crop>, style: &FigureStyle) -> Result<Rgb8Image, FigureError> {
    if panels.is_empty() {
        return Err(FigureError::NoPanels);
    }
    for (i, p) in panels.iter().enumerate() {
        if p.image.pixels.len() != p.image.width * p.image.height {
            return Err(FigureError::Inconsistent { panel: i, label: p.label.clone() });
        }
    }
    if let Some(c) = crop {
        if c.width == 0 || c.height == 0 || c.zoom == 0 {
            return Err(FigureError::EmptyCrop { width: c.width, height: c.height, zoom: c.zoom });
        }
        for (i, p) in panels.iter().enumerate() {
            let fits = c.x.checked_add(c.width).is_some_and(|r| r <= p.image.width)
                && c.y.checked_add(c.height).is_some_and(|b| b <= p.image.height);
            if !fits {
                return Err(FigureError::CropOutside {
                    panel: i,
                    label: p.label.clone(),
                    x: c.x,
                    y: c.y,
                    w: c.width,
                    h: c.height,
                    iw: p.image.width,
                    ih: p.image.height,
                });
            }
        }
    }
    let pad = style.padding;
    let scale = style.text_scale.max(1);
    let label_h = label_height(scale);
    let big = |v: usize| v.min(MAX_FIGURE_SIDE + 1);
    let (crop_w, crop_h) =
        crop.map_or((0, 0), |c| (big(c.width.saturating_mul(c.zoom)), big(c.height.saturating_mul(c.zoom))));
    let img_w = panels.iter().map(|p| p.image.width).max().unwrap_or(0);
    let img_h = panels.iter().map(|p| p.image.height).max().unwrap_or(0);
    let lab_w = panels.iter().map(|p| text_width(&p.label, scale)).max().unwrap_or(0);
    let cell_w = img_w.max(crop_w).max(lab_w);
    let cell_h = label_h + pad + img_h + if crop.is_some() { pad + crop_h } else { 0 };
    let cols = if style.columns == 0 { panels.len() } else { style.columns.min(panels.len()) };
    let rows = panels.len().div_ceil(cols);
    let width = pad.saturating_add(cols.saturating_mul(cell_w.saturating_add(pad)));
    let height = pad.saturating_add(rows.saturating_mul(cell_h.saturating_add(pad)));
    if width > MAX_FIGURE_SIDE || height > MAX_FIGURE_SIDE {
        return Err(FigureError::TooLarge { width, height });
    }
    let mut out = Rgb8Image::filled(width, height, style.background);
    for (i, p) in panels.iter().enumerate() {
        let cx = pad + (i % cols) * (cell_w + pad);
        let cy = pad + (i / cols) * (cell_h + pad);
        draw_text(&mut out, cx, cy, &p.label, scale, style.text_colour);
        let iy = cy + label_h + pad;
        blit(&mut out, &p.image, cx, iy);
        if let Some(c) = crop {
            frame(&mut out, cx + c.x, iy + c.y, c.width, c.height, style.crop_colour);
            let zy = iy + img_h + pad;
            blit(&mut out, &zoomed(&p.image, c), cx, zy);
            frame(&mut out, cx, zy, crop_w, crop_h, style.crop_colour);
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gradient(w: usize, h: usize, k: u8) -> Rgb8Image {
        let mut img = Rgb8Image::filled(w, h, [0; 3]);
        for y in 0..h {
            for x in 0..w {
                img.put(x, y, [(x * 7) as u8, (y * 11) as u8, k]);
            }
        }
        img
    }

    #[test]
    fn labels_are_drawn_in_the_line_box_with_unicode() {
        let label = "θ = 30°, 4×4 — é";
        assert_eq!(text::missing_glyphs(label), Vec::<char>::new());
        let panels = vec![Panel { image: gradient(20, 10, 0), label: label.into() }];
        let style = FigureStyle::default();
        let fig = compose(&panels, None, &style).unwrap();
        let (lw, lh) = (text_width(label, 2), label_height(2));
        assert_eq!(lh, 18);
        assert!(lw > 100, "{lw}");
        assert_eq!(fig.width, 8 + lw + 8);
        // Ink only inside the label's line box (8, 8, lw, lh) above the image.
        let mut ink = 0;
        for y in 0..8 + lh + 8 {
            for x in 0..fig.width {
                if fig.get(x, y) != style.background {
                    assert!((7..=8 + lw).contains(&x) && (7..=8 + lh).contains(&y), "ink at ({x},{y})");
                    ink += 1;
                }
            }
        }
        assert!(ink > 150, "{ink}");
        assert_eq!(text_width("", 3), 0);
        assert!(text_width("Hi", 3) > text_width("Hi", 2));
    }

    #[test]
    fn layout_has_the_documented_size_and_places_images() {
        let panels: Vec<Panel> =
            (0..3).map(|k| Panel { image: gradient(20, 10, k), label: char::from(b'A' + k).to_string() }).collect();
        let style = FigureStyle { columns: 2, ..FigureStyle::default() };
        let fig = compose(&panels, None, &style).unwrap();
        // cell 20 × (18 + 8 + 10) = 20 × 36; 2 columns, 2 rows, padding 8.
        let lh = label_height(2);
        assert_eq!(lh, 18);
        assert_eq!((fig.width, fig.height), (8 + 2 * 28, 8 + 2 * 44));
        // Panel 2 (second row, first column) image top-left at (8, 8+44+26).
        assert_eq!(fig.get(8 + 3, 8 + 44 + 26 + 4), panels[2].image.get(3, 4));
        assert_eq!(fig.get(8 + 28 + 19, 8 + 26 + 9), panels[1].image.get(19, 9));
        // Empty fourth cell stays background.
        assert_eq!(fig.get(8 + 28 + 5, 8 + 44 + 30), [255; 3]);
    }

    #[test]
    fn crops_are_nearest_neighbour_magnified_and_framed() {
        let panels = vec![
            Panel { image: gradient(30, 20, 1), label: "Reference".into() },
            Panel { image: gradient(30, 20, 2), label: "Proposed".into() },
        ];
        let crop = Crop { x: 5, y: 6, width: 4, height: 3, zoom: 4 };
        let z = zoomed(&panels[0].image, &crop);
        assert_eq!((z.width, z.height), (16, 12));
        for y in 0..12 {
            for x in 0..16 {
                assert_eq!(z.get(x, y), panels[0].image.get(5 + x / 4, 6 + y / 4));
            }
        }
        let style = FigureStyle::default();
        let fig = compose(&panels, Some(&crop), &style).unwrap();
        let cell_w = text_width("Reference", 2).max(30);
        assert_eq!(fig.width, 8 + 2 * (cell_w + 8));
        assert_eq!(fig.height, 8 + 18 + 8 + 20 + 8 + 12 + 8);
        let (cx, iy) = (8 + cell_w + 8, 8 + 18 + 8);
        // Frame just outside the crop on the image; inside untouched.
        assert_eq!(fig.get(cx + 4, iy + 5), style.crop_colour);
        assert_eq!(fig.get(cx + 5, iy + 6), panels[1].image.get(5, 6));
        // The inset below the image.
        let zy = iy + 20 + 8;
        assert_eq!(fig.get(cx + 7, zy + 9), panels[1].image.get(5 + 1, 6 + 2));
    }

    #[test]
    fn bad_inputs_are_errors() {
        let s = FigureStyle::default();
        assert_eq!(compose(&[], None, &s).unwrap_err(), FigureError::NoPanels);
        let p = vec![Panel { image: gradient(10, 10, 0), label: "a".into() }];
        let c = Crop { x: 8, y: 0, width: 4, height: 2, zoom: 2 };
        let e = compose(&p, Some(&c), &s).unwrap_err();
        assert!(matches!(e, FigureError::CropOutside { panel: 0, .. }), "{e}");
        let c = Crop { x: 0, y: 0, width: 4, height: 2, zoom: 0 };
        assert!(matches!(compose(&p, Some(&c), &s), Err(FigureError::EmptyCrop { .. })));
        let c = Crop { x: 0, y: 0, width: 4, height: 2, zoom: usize::MAX };
        assert!(matches!(compose(&p, Some(&c), &s), Err(FigureError::TooLarge { .. })));
        let c = Crop { x: usize::MAX, y: 0, width: 4, height: 2, zoom: 1 };
        assert!(matches!(compose(&p, Some(&c), &s), Err(FigureError::CropOutside { .. })));
    }
}
