//! Text for figures and plots: one embedded font, rasterised with
//! `ab_glyph` and blended into an [`Rgb8Image`].
//!
//! # The font
//!
//! **DejaVu Sans 2.37** (Book), embedded at build time by the `dejavu`
//! crate (`include_bytes!`; nothing is read from the system or the network
//! at run time). It covers Latin with accents, Greek, and the math symbols
//! our labels use (θ φ × · ² ≤ — ⁻¹ …), plus combining marks such as the
//! macron of V̄. Licence: the Bitstream Vera / Arev font licence with the
//! DejaVu changes in the public domain — free to use, embed and
//! redistribute (also inside a program that is sold), provided the notice
//! travels with it; modified fonts must be renamed. The full notice ships
//! as [`FONT_LICENSE`] (the upstream `LICENSE` file).
//!
//! # Layout model
//!
//! A string is laid out on one line from a left baseline origin: glyphs
//! advance by their horizontal advance plus the font's pair kerning.
//! Sizes are `ab_glyph` pixel scales: `px` is the line height
//! (ascent + descent), so a line box is exactly `px` pixels tall. Combining
//! marks (U+0300–U+036F, U+20D0–U+20FF) are centred over the ink of the
//! glyph before them and moved just above (or below) it, since ab_glyph does
//! no mark positioning itself. A character the font lacks is drawn as the
//! font's missing-glyph box (see [`has_glyph`]); control characters are
//! skipped.

use ab_glyph::{Font, FontRef, Glyph, GlyphId, OutlinedGlyph, PxScale, ScaleFont, point};
use polylight_core::tonemap::Rgb8Image;
use std::sync::OnceLock;

/// Name and version of the embedded font.
pub const FONT_NAME: &str = "DejaVu Sans 2.37";

/// The licence of the embedded font (the upstream DejaVu `LICENSE` file).
pub const FONT_LICENSE: &str = include_str!("../../assets/DejaVu-LICENSE.txt");

/// Gap between a base glyph's ink and a combining mark placed over or
/// under it, as a fraction of the text size `px`.
const MARK_GAP_PER_PX: f32 = 0.06;

/// The embedded font, parsed once.
///
/// # Panics
/// Never in practice: the bytes are a fixed, valid TrueType file (a unit
/// test parses them).
#[must_use]
pub fn font() -> &'static FontRef<'static> {
    static FONT: OnceLock<FontRef<'static>> = OnceLock::new();
    FONT.get_or_init(|| {
        FontRef::try_from_slice(font_bytes()).expect("the embedded DejaVu Sans is a valid TrueType font")
    })
}

/// The embedded TrueType file.
#[must_use]
pub fn font_bytes() -> &'static [u8] {
    dejavu::sans::regular()
}

/// Whether the font has a real glyph for `c` (not the missing-glyph box).
#[must_use]
pub fn has_glyph(c: char) -> bool {
    font().glyph_id(c) != GlyphId(0)
}

/// The characters of `text` the font lacks (drawn as the missing-glyph box).
#[must_use]
pub fn missing_glyphs(text: &str) -> Vec<char> {
    text.chars().filter(|&c| !c.is_control() && !has_glyph(c)).collect()
}

/// Horizontal alignment of a text's anchor point.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum HAlign {
    /// The anchor is the left end of the line.
    #[default]
    Left,
    /// The anchor is the middle of the line.
    Centre,
    /// The anchor is the right end of the line.
    Right,
}

/// Vertical alignment of a text's anchor point (on the line box).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum VAlign {
    /// The top of the line box (ascent above the baseline).
    #[default]
    Top,
    /// The middle of the line box.
    Middle,
    /// The baseline.
    Baseline,
    /// The bottom of the line box (descent below the baseline).
    Bottom,
}

/// Orientation of the text.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Rotation {
    /// Left to right.
    #[default]
    None,
    /// Turned a quarter turn counter-clockwise: reads bottom to top (a
    /// y-axis label). Alignment refers to the unrotated line.
    Ccw90,
}

/// How to draw a string.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TextStyle {
    /// Text size: line height in pixels (ascent + descent).
    pub px: f32,
    /// Colour of the ink.
    pub colour: [u8; 3],
    /// Horizontal anchor.
    pub h: HAlign,
    /// Vertical anchor.
    pub v: VAlign,
    /// Orientation.
    pub rotation: Rotation,
}

impl TextStyle {
    /// Black, left/top anchored, unrotated text of size `px`.
    #[must_use]
    pub fn new(px: f32) -> Self {
        Self { px, colour: [0; 3], h: HAlign::Left, v: VAlign::Top, rotation: Rotation::None }
    }
    /// The same with colour `c`.
    #[must_use]
    pub fn colour(self, c: [u8; 3]) -> Self {
        Self { colour: c, ..self }
    }
    /// The same with anchor `(h, v)`.
    #[must_use]
    pub fn anchor(self, h: HAlign, v: VAlign) -> Self {
        Self { h, v, ..self }
    }
    /// The same, rotated.
    #[must_use]
    pub fn rotated(self, rotation: Rotation) -> Self {
        Self { rotation, ..self }
    }
}

/// Size of a laid-out line (unrotated).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TextSize {
    /// Advance width in pixels.
    pub width: f32,
    /// Ascent above the baseline (pixels, positive).
    pub ascent: f32,
    /// Descent below the baseline (pixels, positive).
    pub descent: f32,
}

impl TextSize {
    /// Line height `ascent + descent` (= the text size `px`).
    #[must_use]
    pub fn height(&self) -> f32 {
        self.ascent + self.descent
    }
    /// Width rounded up to whole pixels.
    #[must_use]
    pub fn width_px(&self) -> usize {
        self.width.ceil().max(0.0) as usize
    }
    /// Height rounded up to whole pixels.
    #[must_use]
    pub fn height_px(&self) -> usize {
        self.height().ceil().max(0.0) as usize
    }
}

/// A pixel rectangle `[x0, x1) × [y0, y1)` (may extend past the image).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PixelRect {
    /// Left column.
    pub x0: i64,
    /// Top row.
    pub y0: i64,
    /// One past the right column.
    pub x1: i64,
    /// One past the bottom row.
    pub y1: i64,
}

impl PixelRect {
    /// Whether the two rectangles share a pixel.
    #[must_use]
    pub fn overlaps(&self, o: &PixelRect) -> bool {
        self.x0 < o.x1 && o.x0 < self.x1 && self.y0 < o.y1 && o.y0 < self.y1
    }
    /// Whether `self` lies inside `[0, w) × [0, h)`.
    #[must_use]
    pub fn inside(&self, w: usize, h: usize) -> bool {
        self.x0 >= 0 && self.y0 >= 0 && self.x1 <= w as i64 && self.y1 <= h as i64
    }
    /// The smallest rectangle containing both.
    #[must_use]
    pub fn union(&self, o: &PixelRect) -> PixelRect {
        PixelRect { x0: self.x0.min(o.x0), y0: self.y0.min(o.y0), x1: self.x1.max(o.x1), y1: self.y1.max(o.y1) }
    }
}

fn is_combining(c: char) -> bool {
    matches!(c as u32, 0x0300..=0x036F | 0x20D0..=0x20FF)
}

/// The glyphs of one line, positioned from a left baseline origin at (0, 0).
struct Line {
    glyphs: Vec<OutlinedGlyph>,
    size: TextSize,
}

/// Exact ink bounds `(x0, y0, x1, y1)` (y down, baseline at 0) of glyph
/// `id` with its origin at `(x, 0)`; `None` for a blank glyph.
fn ink(sf: &ab_glyph::PxScaleFont<&FontRef<'static>>, id: GlyphId, x: f32) -> Option<(f32, f32, f32, f32)> {
    let o = sf.font().outline(id)?;
    let k = sf.scale_factor();
    // ab_glyph stores the top (largest font-unit y) in `min.y`.
    let b = o.bounds;
    Some((x + b.min.x * k.horizontal, -b.min.y * k.vertical, x + b.max.x * k.horizontal, -b.max.y * k.vertical))
}

fn layout(text: &str, px: f32) -> Line {
    let f = font();
    let scale = PxScale::from(px.max(0.0));
    let sf = f.as_scaled(scale);
    let gap = MARK_GAP_PER_PX * px;
    let mut glyphs = Vec::new();
    let mut caret = 0.0f32;
    let mut prev: Option<GlyphId> = None;
    // Exact ink bounds of the last base glyph: (min x, min y, max x, max y).
    let mut base: Option<(f32, f32, f32, f32)> = None;
    for c in text.chars() {
        if c.is_control() {
            continue;
        }
        let id = f.glyph_id(c);
        if is_combining(c) {
            let Some((mx0, my0, mx1, my1)) = ink(&sf, id, 0.0) else { continue };
            let (dx, dy) = match base {
                Some((bx0, by0, bx1, by1)) => {
                    let dx = 0.5 * (bx0 + bx1) - 0.5 * (mx0 + mx1);
                    // Above-marks sit in the upper half of the line; put them
                    // just over the base's ink, below-marks just under it.
                    let above = 0.5 * (my0 + my1) < -0.25 * sf.ascent();
                    let dy = if above { (by0 - gap) - my1 } else { (by1 + gap) - my0 };
                    (dx, dy)
                }
                None => (caret, 0.0),
            };
            if let Some(o) = f.outline_glyph(Glyph { id, scale, position: point(dx, dy) }) {
                glyphs.push(o);
            }
            continue;
        }
        if let Some(p) = prev {
            caret += sf.kern(p, id);
        }
        let g = Glyph { id, scale, position: point(caret, 0.0) };
        if let (Some(o), Some(b)) = (f.outline_glyph(g), ink(&sf, id, caret)) {
            base = Some(b);
            glyphs.push(o);
        } else {
            // A blank glyph (space): marks after it sit at its advance box.
            let adv = sf.h_advance(id);
            base = Some((caret, -0.5 * sf.ascent(), caret + adv, -0.5 * sf.ascent()));
        }
        caret += sf.h_advance(id);
        prev = Some(id);
    }
    Line { glyphs, size: TextSize { width: caret, ascent: sf.ascent(), descent: -sf.descent() } }
}

/// Size of `text` at `px`.
#[must_use]
pub fn measure(text: &str, px: f32) -> TextSize {
    layout(text, px).size
}

/// Integer offset of the line's baseline origin such that the anchor lands
/// on `(x, y)`, and the map from line pixels to image pixels.
fn origin(size: &TextSize, style: &TextStyle, x: f32, y: f32) -> (i64, i64) {
    let ax = match style.h {
        HAlign::Left => 0.0,
        HAlign::Centre => 0.5 * size.width,
        HAlign::Right => size.width,
    };
    let ay = match style.v {
        VAlign::Top => -size.ascent,
        VAlign::Middle => 0.5 * (size.descent - size.ascent),
        VAlign::Baseline => 0.0,
        VAlign::Bottom => size.descent,
    };
    match style.rotation {
        Rotation::None => ((x - ax).round() as i64, (y - ay).round() as i64),
        // Line (lx, ly) ↦ image (ox + ly, oy − lx).
        Rotation::Ccw90 => ((x - ay).round() as i64, (y + ax).round() as i64),
    }
}

/// The rectangle the line box of `text` occupies when drawn with `style`
/// anchored at `(x, y)` (advance width × line height, rotated if asked).
#[must_use]
pub fn line_box(text: &str, style: &TextStyle, x: f32, y: f32) -> PixelRect {
    let size = measure(text, style.px);
    let (ox, oy) = origin(&size, style, x, y);
    let (w, a, d) = (size.width.ceil() as i64, size.ascent.ceil() as i64, size.descent.ceil() as i64);
    match style.rotation {
        Rotation::None => PixelRect { x0: ox, y0: oy - a, x1: ox + w, y1: oy + d },
        Rotation::Ccw90 => PixelRect { x0: ox - a, y0: oy - w, x1: ox + d, y1: oy },
    }
}

fn blend(img: &mut Rgb8Image, x: i64, y: i64, c: [u8; 3], a: f32) {
    if x < 0 || y < 0 || x as usize >= img.width || y as usize >= img.height || a <= 0.0 {
        return;
    }
    let a = a.min(1.0);
    let i = y as usize * img.width + x as usize;
    let p = &mut img.pixels[i];
    for k in 0..3 {
        let v = f32::from(p[k]) + (f32::from(c[k]) - f32::from(p[k])) * a;
        p[k] = v.round().clamp(0.0, 255.0) as u8;
    }
}

/// Draws `text` with its anchor at `(x, y)`; ink outside the image is
/// skipped. Returns the ink's bounding rectangle in image pixels (`None` for
/// a string without ink, e.g. spaces).
pub fn draw(img: &mut Rgb8Image, x: f32, y: f32, text: &str, style: &TextStyle) -> Option<PixelRect> {
    let line = layout(text, style.px);
    let (ox, oy) = origin(&line.size, style, x, y);
    let mut ink: Option<PixelRect> = None;
    for g in &line.glyphs {
        let b = g.px_bounds();
        let (bx, by) = (b.min.x as i64, b.min.y as i64);
        g.draw(|gx, gy, cov| {
            if cov <= 0.0 {
                return;
            }
            let (lx, ly) = (bx + i64::from(gx), by + i64::from(gy));
            let (ix, iy) = match style.rotation {
                Rotation::None => (ox + lx, oy + ly),
                Rotation::Ccw90 => (ox + ly, oy - lx - 1),
            };
            blend(img, ix, iy, style.colour, cov);
            let r = PixelRect { x0: ix, y0: iy, x1: ix + 1, y1: iy + 1 };
            ink = Some(ink.map_or(r, |k| k.union(&r)));
        });
    }
    ink
}

/// Splits `text` at spaces into lines no wider than `max_width` pixels at
/// `px` (a single word wider than that gets a line of its own).
#[must_use]
pub fn wrap(text: &str, px: f32, max_width: f32) -> Vec<String> {
    let mut lines = Vec::new();
    let mut cur = String::new();
    for word in text.split(' ').filter(|w| !w.is_empty()) {
        let trial = if cur.is_empty() { word.to_string() } else { format!("{cur} {word}") };
        if !cur.is_empty() && measure(&trial, px).width > max_width {
            lines.push(std::mem::replace(&mut cur, word.to_string()));
        } else {
            cur = trial;
        }
    }
    if !cur.is_empty() {
        lines.push(cur);
    }
    lines
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Ink (non-background) pixels of `text` drawn alone.
    fn coverage(text: &str, px: f32) -> (Rgb8Image, usize) {
        let mut img = Rgb8Image::filled(200, 60, [255; 3]);
        draw(&mut img, 10.0, 10.0, text, &TextStyle::new(px));
        let n = img.pixels.iter().filter(|p| **p != [255; 3]).count();
        (img, n)
    }

    #[test]
    fn the_font_parses_and_ships_its_licence() {
        assert!(font().glyph_count() > 3000);
        assert!(FONT_LICENSE.contains("Bitstream Vera"));
        assert!(FONT_LICENSE.contains("DejaVu changes are in public domain"));
    }

    #[test]
    fn greek_math_and_accented_latin_have_real_glyphs() {
        let wanted = "θ×φ²≤—éüçñÅ·⁻¹ωσπ°\u{304}";
        assert_eq!(missing_glyphs(wanted), Vec::<char>::new());
        // An independent check on the pixels: each character's ink differs
        // from the missing-glyph box (glyph 0) drawn the same way.
        let f = font();
        let scale = PxScale::from(24.0);
        let notdef = f.outline_glyph(Glyph { id: GlyphId(0), scale, position: point(0.0, 0.0) }).unwrap();
        let mut box_px = Vec::new();
        notdef.draw(|x, y, c| box_px.push((x, y, (c * 255.0) as u8)));
        for c in "θ×φ²≤—éüç".chars() {
            let id = f.glyph_id(c);
            assert_ne!(id, GlyphId(0), "{c}");
            let g = f.outline_glyph(Glyph { id, scale, position: point(0.0, 0.0) }).unwrap();
            let mut px = Vec::new();
            g.draw(|x, y, cv| px.push((x, y, (cv * 255.0) as u8)));
            assert_ne!(px, box_px, "{c} rasterises as the missing-glyph box");
        }
        // And a character the font lacks really does fall back to it.
        assert!(!has_glyph('\u{10FFFD}'));
    }

    #[test]
    fn measure_matches_the_line_box_and_ink_stays_inside_it() {
        let s = TextStyle::new(20.0);
        let size = measure("θo = 30°, 4×4", 20.0);
        assert!((size.height() - 20.0).abs() < 1e-3, "{size:?}");
        let mut img = Rgb8Image::filled(300, 80, [255; 3]);
        let ink = draw(&mut img, 20.0, 30.0, "θo = 30°, 4×4", &s).unwrap();
        let lb = line_box("θo = 30°, 4×4", &s, 20.0, 30.0);
        assert_eq!((lb.x0, lb.y0), (20, 30));
        // Ink inside the line box (one pixel of slack for anti-aliasing).
        assert!(
            ink.x0 >= lb.x0 - 1 && ink.x1 <= lb.x1 + 1 && ink.y0 >= lb.y0 - 1 && ink.y1 <= lb.y1 + 1,
            "{ink:?} {lb:?}"
        );
        assert!(img.pixels.iter().filter(|p| **p != [255; 3]).count() > 50);
    }

    #[test]
    fn anchors_and_rotation_place_the_box_where_asked() {
        let t = "RMSE (log scale)";
        let size = measure(t, 16.0);
        let s = TextStyle::new(16.0).anchor(HAlign::Centre, VAlign::Middle);
        let b = line_box(t, &s, 100.0, 50.0);
        assert!(((b.x0 + b.x1) as f32 / 2.0 - 100.0).abs() <= 1.0, "{b:?}");
        assert!(((b.y0 + b.y1) as f32 / 2.0 - 50.0).abs() <= 1.0, "{b:?}");
        let r = line_box(t, &s.rotated(Rotation::Ccw90), 50.0, 100.0);
        assert_eq!(r.x1 - r.x0, b.y1 - b.y0);
        assert_eq!(r.y1 - r.y0, b.x1 - b.x0);
        assert!(((r.y0 + r.y1) as f32 / 2.0 - 100.0).abs() <= 1.0, "{r:?}");
        // Rotated ink is tall and narrow and lies inside its box.
        let mut img = Rgb8Image::filled(120, 240, [255; 3]);
        let ink = draw(&mut img, 50.0, 100.0, t, &s.rotated(Rotation::Ccw90)).unwrap();
        assert!(ink.y1 - ink.y0 > 3 * (ink.x1 - ink.x0), "{ink:?}");
        assert!(ink.x0 >= r.x0 - 1 && ink.x1 <= r.x1 + 1 && ink.y0 >= r.y0 - 1 && ink.y1 <= r.y1 + 1);
        assert!(size.width > 50.0);
        // Right alignment ends at the anchor.
        let rb = line_box(t, &TextStyle::new(16.0).anchor(HAlign::Right, VAlign::Top), 200.0, 0.0);
        assert_eq!(rb.x1, 200 + (size.width.ceil() - size.width).round() as i64);
    }

    #[test]
    fn a_combining_macron_sits_above_its_base_and_adds_no_width() {
        let plain = measure("V", 24.0);
        let barred = measure("V\u{304}", 24.0);
        assert_eq!(plain.width, barred.width);
        let (a, na) = coverage("V", 24.0);
        let (b, nb) = coverage("V\u{304}", 24.0);
        assert!(nb > na);
        // The extra ink is a bar above the V's top row, within its width.
        let rows_v: Vec<usize> = (0..a.height).filter(|&y| (0..a.width).any(|x| a.get(x, y) != [255; 3])).collect();
        let top_v = rows_v[0];
        let cols_v: Vec<usize> = (0..a.width).filter(|&x| (0..a.height).any(|y| a.get(x, y) != [255; 3])).collect();
        for y in 0..b.height {
            for x in 0..b.width {
                if b.get(x, y) != a.get(x, y) {
                    assert!(y < top_v, "changed pixel ({x},{y}) not above the V (top {top_v})");
                    assert!(x + 2 >= cols_v[0] && x <= cols_v[cols_v.len() - 1] + 2, "({x},{y})");
                }
            }
        }
    }

    #[test]
    fn wrapping_respects_the_width() {
        let text = "the quick brown fox jumps over the lazy dog again and again";
        let lines = wrap(text, 14.0, 120.0);
        assert!(lines.len() > 2);
        for l in &lines {
            assert!(measure(l, 14.0).width <= 120.0 || !l.contains(' '), "{l}");
        }
        assert_eq!(lines.join(" "), text);
    }
}
