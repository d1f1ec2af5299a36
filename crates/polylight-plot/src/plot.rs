//! Plots for reports and tools: typed line plots ([`LinePlot`]) with
//! linear or log axes, ticks with values, axis titles with units and a
//! legend; polar plots of a lobe in a plane ([`PolarPlot`]); and helpers to
//! put images side by side ([`hstack`], [`vstack`]), caption them
//! ([`caption`]) or draw a legend alone ([`legend`]).
//!
//! Geometry (lines, markers, frames, fills) is drawn by `plotters` into the
//! pixel buffer of an [`Rgb8Image`]; all text goes through
//! [`crate::figure::text`] (the one embedded font, shared with figure
//! labels). Every size here is in pixels.
//!
//! # Line-plot layout
//!
//! From the top: padding, title, the plot area, x tick labels, the x-axis
//! title, the legend (entries in rows as wide as the image, centred),
//! padding. From the left: padding, the y-axis title (turned to read
//! upwards), y tick labels, the tick marks, the plot area, and on the right
//! enough room for half of the last x tick label. The plot area takes what
//! remains; [`LinePlot::render_with_layout`] returns where everything went
//! ([`PlotLayout`]).
//!
//! An axis maps its range linearly in `v` (`Scale::Linear`) or in
//! `log10 v` (`Scale::Log10`) onto the area. Without an explicit range the
//! data (and explicit tick values) are padded by [`RANGE_PADDING`] of their
//! span. Automatic ticks are the finest "nice" steps (1, 2, 2.5, 5 × 10ᵏ)
//! whose labels do not collide; on a log axis, the decades (with unlabelled
//! minor ticks at 2…9 × 10ᵏ), or 1, 2, 5 × 10ᵏ when the range spans less
//! than two decades. Explicit tick labels that would overlap the previous
//! label are left out (the tick mark stays). A log axis says "log scale" in
//! its title; very large or small linear values move a factor `×10ᵏ` into
//! the title.
//!
//! # Example: time and RMSE vs SH order, side by side
//!
//! ```
//! use polylight_plot::plot::{Axis, LinePlot, PALETTE, Series, render_row};
//! let orders = [4.0, 8.0, 16.0];
//! let ms = [("proposed", [3.1, 12.0, 45.0]), ("Wang et al.", [9.0, 140.0, 1300.0])];
//! let rmse = [("proposed", [0.0042, 0.0021, 0.0012]), ("Wang et al.", [0.0061, 0.0035, 0.0019])];
//! let series = |data: &[(&str, [f64; 3])]| -> Vec<Series> {
//!     data.iter()
//!         .enumerate()
//!         .map(|(k, (name, v))| {
//!             Series::new(name, PALETTE[k], orders.iter().copied().zip(v.iter().copied()).collect())
//!         })
//!         .collect()
//! };
//! let n_axis = Axis::linear("SH order n", "").with_ticks_at(&orders);
//! let time = LinePlot {
//!     title: "time per frame".into(),
//!     x: n_axis.clone(),
//!     y: Axis::log10("frame time", "ms"),
//!     series: series(&ms),
//!     size: (480, 340),
//! };
//! let error = LinePlot {
//!     title: "error".into(),
//!     x: n_axis,
//!     y: Axis::linear("RMSE", ""),
//!     series: series(&rmse),
//!     size: (480, 340),
//! };
//! let img = render_row(&[time, error], 16)?; // an Rgb8Image, 976 × 340
//! assert_eq!((img.width, img.height), (976, 340));
//! // polylight_io::image::write_rgb8_png(path, &img)?;
//! # Ok::<(), polylight_plot::plot::PlotError>(())
//! ```

use crate::figure::MAX_FIGURE_SIDE;
use crate::figure::text::{self, HAlign, PixelRect, Rotation, TextStyle, VAlign};
use plotters::coord::Shift;
use plotters::prelude::{
    BitMapBackend, Circle, Color, DrawingArea, DrawingBackend, IntoDrawingArea, PathElement, RGBColor, Rectangle,
    ShapeStyle,
};
use polylight_core::tonemap::Rgb8Image;

/// An 8-bit sRGB colour.
pub type Colour = [u8; 3];

/// Distinct series colours (the "tab10" palette of matplotlib / Vega).
pub const PALETTE: [Colour; 8] = [
    [31, 119, 180],
    [214, 39, 40],
    [44, 160, 44],
    [255, 127, 14],
    [148, 103, 189],
    [23, 190, 207],
    [140, 86, 75],
    [127, 127, 127],
];

/// Fraction of the data span added on each side of an automatic range.
pub const RANGE_PADDING: f64 = 0.06;
/// Padding around the whole plot (px).
pub const PAD: usize = 10;
/// Title text size (line height, px).
pub const TITLE_PX: f32 = 17.0;
/// Axis-title text size (px).
pub const LABEL_PX: f32 = 14.0;
/// Tick-label text size (px).
pub const TICK_PX: f32 = 12.5;
/// Legend text size (px).
pub const LEGEND_PX: f32 = 13.0;
/// Length of major tick marks, outside the area (px).
pub const TICK_LEN: usize = 5;
/// Length of minor tick marks (px).
pub const MINOR_TICK_LEN: usize = 3;
/// Small gap between neighbouring elements (px).
pub const GAP: usize = 4;
/// Smallest horizontal gap between two x tick labels (px).
pub const MIN_LABEL_GAP: f64 = 10.0;
/// Smallest plot area side (px); smaller plots are an error.
pub const MIN_AREA: usize = 40;
/// Width of series lines (px).
pub const LINE_WIDTH: u32 = 2;
/// Radius of series markers (px).
pub const MARKER_RADIUS: i32 = 4;
/// Dash and gap lengths of dashed lines (px).
pub const DASH: (f64, f64) = (6.0, 3.0);
/// Length of the line sample in a legend entry (px).
pub const LEGEND_SAMPLE: usize = 26;
/// Horizontal space between legend entries (px).
pub const LEGEND_SPACING: usize = 18;
/// Most ticks an automatic axis gets.
pub const MAX_AUTO_TICKS: usize = 10;

const WHITE: Colour = [255, 255, 255];
const BLACK: Colour = [0, 0, 0];
const GRID: Colour = [228, 228, 228];
const TEXT_COLOUR: Colour = [20, 20, 20];

/// How an axis maps values to positions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Scale {
    /// Linear in the value.
    #[default]
    Linear,
    /// Linear in `log10` of the value (values must be > 0).
    Log10,
}

/// Where an axis's ticks go.
#[derive(Debug, Clone, PartialEq, Default)]
pub enum Ticks {
    /// Chosen from the range (module docs).
    #[default]
    Auto,
    /// These values with these labels (values outside the range are left out).
    Explicit(Vec<(f64, String)>),
}

/// One axis of a [`LinePlot`].
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Axis {
    /// What is plotted, e.g. `"frame time"`.
    pub label: String,
    /// Its unit, e.g. `"ms"` (empty for none).
    pub unit: String,
    /// Linear or log.
    pub scale: Scale,
    /// Ticks.
    pub ticks: Ticks,
    /// `(low, high)` in data values; `None` = from the data (module docs).
    pub range: Option<(f64, f64)>,
}

impl Axis {
    /// A linear axis with automatic ticks and range.
    #[must_use]
    pub fn linear(label: &str, unit: &str) -> Self {
        Self { label: label.into(), unit: unit.into(), ..Self::default() }
    }
    /// A log10 axis with automatic ticks and range.
    #[must_use]
    pub fn log10(label: &str, unit: &str) -> Self {
        Self { scale: Scale::Log10, ..Self::linear(label, unit) }
    }
    /// The same with these ticks.
    #[must_use]
    pub fn with_ticks(self, ticks: Ticks) -> Self {
        Self { ticks, ..self }
    }
    /// The same with ticks at `values`, labelled by their shortest decimal form.
    #[must_use]
    pub fn with_ticks_at(self, values: &[f64]) -> Self {
        self.with_ticks(Ticks::Explicit(values.iter().map(|&v| (v, format!("{v}"))).collect()))
    }
    /// The same with an explicit range.
    #[must_use]
    pub fn with_range(self, lo: f64, hi: f64) -> Self {
        Self { range: Some((lo, hi)), ..self }
    }
    /// The axis title as drawn: `label (unit, log scale)`, with a factor
    /// `×10ᵏ` before the unit when the tick labels were divided by it.
    #[must_use]
    pub fn title(&self, factor_exp: Option<i32>) -> String {
        let mut inner = Vec::new();
        let unit = match factor_exp {
            Some(e) => format!("×10{} {}", superscript(e), self.unit).trim_end().to_string(),
            None => self.unit.clone(),
        };
        if !unit.is_empty() {
            inner.push(unit);
        }
        if self.scale == Scale::Log10 {
            inner.push("log scale".to_string());
        }
        match (self.label.is_empty(), inner.is_empty()) {
            (_, true) => self.label.clone(),
            (true, false) => format!("({})", inner.join(", ")),
            (false, false) => format!("{} ({})", self.label, inner.join(", ")),
        }
    }
}

/// How a series' points are joined.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LineStyle {
    /// A solid line.
    #[default]
    Solid,
    /// A dashed line ([`DASH`]).
    Dashed,
    /// No line (markers only).
    None,
}

/// One data series.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    /// Name in the legend (empty = not in the legend).
    pub name: String,
    /// Colour of its line and markers.
    pub colour: Colour,
    /// `(x, y)` points, joined in the given order.
    pub points: Vec<(f64, f64)>,
    /// Whether each point gets a round marker.
    pub marker: bool,
    /// How the points are joined.
    pub line: LineStyle,
}

impl Series {
    /// A solid line with markers.
    #[must_use]
    pub fn new(name: &str, colour: Colour, points: Vec<(f64, f64)>) -> Self {
        Self { name: name.into(), colour, points, marker: true, line: LineStyle::Solid }
    }
}

/// A line plot (module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct LinePlot {
    /// Title above the plot (empty = none).
    pub title: String,
    /// Horizontal axis.
    pub x: Axis,
    /// Vertical axis.
    pub y: Axis,
    /// The data.
    pub series: Vec<Series>,
    /// Image size `(width, height)` in pixels.
    pub size: (usize, usize),
}

impl Default for LinePlot {
    fn default() -> Self {
        Self { title: String::new(), x: Axis::default(), y: Axis::default(), series: Vec::new(), size: (480, 320) }
    }
}

/// Why a plot cannot be drawn.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlotError {
    /// No series has a point.
    #[error("the plot has no data points")]
    NoData,
    /// A point is NaN or infinite.
    #[error("series `{series}` point {index} is ({x}, {y}): coordinates must be finite")]
    NonFinite {
        /// Series name.
        series: String,
        /// Point index.
        index: usize,
        /// x.
        x: f64,
        /// y.
        y: f64,
    },
    /// A point is ≤ 0 on a log axis.
    #[error("series `{series}` point {index} has {axis} = {value}: a log axis needs values > 0")]
    NotPositive {
        /// `"x"`, `"y"` or `"r"`.
        axis: &'static str,
        /// Series name.
        series: String,
        /// Point index.
        index: usize,
        /// The value.
        value: f64,
    },
    /// An explicit range is empty, not finite, or ≤ 0 on a log axis.
    #[error("{axis}-axis range ({lo}, {hi}) is invalid: {why}")]
    BadRange {
        /// `"x"`, `"y"` or `"r"`.
        axis: &'static str,
        /// Low end.
        lo: f64,
        /// High end.
        hi: f64,
        /// What is wrong.
        why: &'static str,
    },
    /// An explicit tick is not finite, or ≤ 0 on a log axis.
    #[error("{axis}-axis tick `{label}` at {value} is invalid (must be finite, and > 0 on a log axis)")]
    BadTick {
        /// `"x"` or `"y"`.
        axis: &'static str,
        /// Tick value.
        value: f64,
        /// Tick label.
        label: String,
    },
    /// The plot area would be too small for the text around it.
    #[error(
        "a {width}×{height} plot leaves a {area_w}×{area_h} plot area after its text (at least {MIN_AREA}×{MIN_AREA} needed): make it larger"
    )]
    TooSmall {
        /// Image width.
        width: usize,
        /// Image height.
        height: usize,
        /// Plot area width.
        area_w: usize,
        /// Plot area height.
        area_h: usize,
    },
    /// The image would be larger than [`MAX_FIGURE_SIDE`].
    #[error("a {width}×{height} image exceeds the limit of {MAX_FIGURE_SIDE} pixels per side")]
    TooLarge {
        /// Width.
        width: usize,
        /// Height.
        height: usize,
    },
    /// A text does not fit.
    #[error(
        "the {what} `{text}` needs {needed} px but only {available} px are available: shorten it or enlarge the plot"
    )]
    TextTooWide {
        /// Which text.
        what: &'static str,
        /// The text.
        text: String,
        /// Its length.
        needed: usize,
        /// The room for it.
        available: usize,
    },
    /// Nothing to stack.
    #[error("no images to put together")]
    NoImages,
    /// The drawing backend failed.
    #[error("drawing failed: {0}")]
    Draw(String),
}

/// One tick of an axis as drawn.
#[derive(Debug, Clone, PartialEq)]
pub struct TickMark {
    /// Data value.
    pub value: f64,
    /// Pixel position along the axis (x column or y row of the tick).
    pub pixel: f64,
    /// Label text (empty for minor ticks).
    pub label: String,
    /// Where the label's line box went (`None`: minor tick or label left out).
    pub label_box: Option<PixelRect>,
    /// Major (long, labelled, with a grid line) or minor.
    pub major: bool,
}

/// Where the parts of a [`LinePlot`] went.
#[derive(Debug, Clone, PartialEq)]
pub struct PlotLayout {
    /// Image size.
    pub size: (usize, usize),
    /// The plot area (data are drawn inside, the frame on its border).
    pub area: PixelRect,
    /// x ticks, left to right.
    pub x_ticks: Vec<TickMark>,
    /// y ticks, bottom to top.
    pub y_ticks: Vec<TickMark>,
    /// The title's line box.
    pub title: Option<PixelRect>,
    /// The x-axis title's line box.
    pub x_title: Option<PixelRect>,
    /// The y-axis title's (rotated) line box.
    pub y_title: Option<PixelRect>,
    /// The axis titles as drawn (with units, "log scale", factors).
    pub axis_titles: (String, String),
    /// The legend's bounding box.
    pub legend: Option<PixelRect>,
}

// ---------------------------------------------------------------- numbers

fn superscript(e: i32) -> String {
    const DIGITS: [char; 10] = ['⁰', '¹', '²', '³', '⁴', '⁵', '⁶', '⁷', '⁸', '⁹'];
    let mut s = String::new();
    if e < 0 {
        s.push('⁻');
    }
    for d in e.unsigned_abs().to_string().bytes() {
        s.push(DIGITS[usize::from(d - b'0')]);
    }
    s
}

/// `v` with `decimals` decimals, never "-0".
fn fixed(v: f64, decimals: usize) -> String {
    let s = format!("{v:.decimals$}");
    if s.trim_start_matches('-').chars().all(|c| c == '0' || c == '.') {
        s.trim_start_matches('-').to_string()
    } else {
        s
    }
}

/// Decimals needed to show multiples of `step` exactly.
fn decimals_for(step: f64) -> usize {
    let mut d = 0usize;
    while d < 12 {
        let scaled = step * 10f64.powi(d as i32);
        if (scaled - scaled.round()).abs() < 1e-6 * scaled.abs().max(1.0) {
            break;
        }
        d += 1;
    }
    d
}

/// A decade `10^k` as a label: plain for `−3 ≤ k ≤ 4`, else `10ᵏ`.
fn decade_label(k: i32, plain: bool) -> String {
    if plain { fixed(10f64.powi(k), usize::try_from(-k).unwrap_or(0)) } else { format!("10{}", superscript(k)) }
}

// ---------------------------------------------------------------- axes

/// A data value ↦ pixel map along one axis.
#[derive(Debug, Clone, Copy)]
struct AxisMap {
    /// Range in axis space (log10 for log axes).
    lo: f64,
    hi: f64,
    /// Pixel of `lo` and of `hi`.
    p_lo: f64,
    p_hi: f64,
    log: bool,
}

impl AxisMap {
    fn t(&self, v: f64) -> f64 {
        if self.log { v.log10() } else { v }
    }
    fn px(&self, v: f64) -> f64 {
        self.p_lo + (self.t(v) - self.lo) / (self.hi - self.lo) * (self.p_hi - self.p_lo)
    }
    fn contains(&self, v: f64) -> bool {
        let t = self.t(v);
        let eps = 1e-9 * (self.hi - self.lo);
        t >= self.lo - eps && t <= self.hi + eps
    }
}

/// The axis-space range: explicit, or the padded span of `values` (data
/// and explicit ticks; already validated, > 0 on log axes).
fn axis_range(axis: &Axis, name: &'static str, values: &[f64]) -> Result<(f64, f64), PlotError> {
    let log = axis.scale == Scale::Log10;
    if let Some((lo, hi)) = axis.range {
        let why = if !(lo.is_finite() && hi.is_finite()) {
            Some("ends must be finite")
        } else if lo >= hi {
            Some("low end must be below the high end")
        } else if log && lo <= 0.0 {
            Some("a log axis needs a range > 0")
        } else {
            None
        };
        if let Some(why) = why {
            return Err(PlotError::BadRange { axis: name, lo, hi, why });
        }
        return Ok(if log { (lo.log10(), hi.log10()) } else { (lo, hi) });
    }
    let t: Vec<f64> = values.iter().map(|&v| if log { v.log10() } else { v }).collect();
    let lo = t.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = t.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let span = hi - lo;
    Ok(if span > 1e-12 * lo.abs().max(hi.abs()).max(1e-300) {
        (lo - RANGE_PADDING * span, hi + RANGE_PADDING * span)
    } else if log {
        (lo - 0.5, hi + 0.5)
    } else {
        let d = if lo == 0.0 { 1.0 } else { 0.1 * lo.abs() };
        (lo - d, hi + d)
    })
}

/// A tick before placement: value, label, major.
#[derive(Debug, Clone)]
struct TickSpec {
    value: f64,
    label: String,
    major: bool,
}

/// Length along the axis a label takes (width for x, height for y).
fn label_extent(label: &str, horizontal: bool) -> f64 {
    let s = text::measure(label, TICK_PX);
    if horizontal { f64::from(s.width) } else { f64::from(s.height()) }
}

fn spacing_ok(ticks: &[TickSpec], map: &AxisMap, horizontal: bool) -> bool {
    let labelled: Vec<&TickSpec> = ticks.iter().filter(|t| t.major && !t.label.is_empty()).collect();
    labelled.windows(2).all(|w| {
        let d = (map.px(w[1].value) - map.px(w[0].value)).abs();
        let need = if horizontal {
            0.5 * (label_extent(&w[0].label, true) + label_extent(&w[1].label, true)) + MIN_LABEL_GAP
        } else {
            1.6 * label_extent(&w[0].label, false)
        };
        d >= need
    })
}

/// Automatic linear ticks and the factor exponent moved into the title.
fn auto_linear(map: &AxisMap, horizontal: bool) -> (Vec<TickSpec>, Option<i32>) {
    let (lo, hi) = (map.lo, map.hi);
    let span = hi - lo;
    let k0 = span.log10().floor() as i32 - 2;
    let mut last = None;
    for k in k0..=k0 + 4 {
        for m in [1.0, 2.0, 2.5, 5.0] {
            let step = m * 10f64.powi(k);
            let (i0, i1) = ((lo / step).ceil() as i64, (hi / step).floor() as i64);
            if i1 < i0 || (i1 - i0 + 1) as usize > MAX_AUTO_TICKS {
                continue;
            }
            let values: Vec<f64> = (i0..=i1).map(|i| i as f64 * step).collect();
            let big = values.iter().fold(0.0f64, |a, v| a.max(v.abs()));
            let mut dec = decimals_for(step);
            let factor = if big >= 1e5 || dec > 4 {
                let e = if big > 0.0 { big.log10().floor() as i32 } else { 0 };
                dec = decimals_for(step / 10f64.powi(e));
                Some(e)
            } else {
                None
            };
            let div = factor.map_or(1.0, |e| 10f64.powi(e));
            let ticks: Vec<TickSpec> =
                values.iter().map(|&v| TickSpec { value: v, label: fixed(v / div, dec), major: true }).collect();
            if ticks.len() >= 2 && spacing_ok(&ticks, map, horizontal) {
                return (ticks, factor);
            }
            if !ticks.is_empty() {
                last = Some((ticks, factor));
            }
        }
    }
    last.unwrap_or_default()
}

/// Automatic log ticks (module docs).
fn auto_log(map: &AxisMap, horizontal: bool) -> Vec<TickSpec> {
    let (lo, hi) = (map.lo, map.hi);
    let (k0, k1) = (lo.floor() as i32, hi.ceil() as i32);
    let decades: Vec<i32> = (k0..=k1).filter(|&k| map.contains(10f64.powi(k))).collect();
    let plain = decades.iter().all(|&k| (-3..=4).contains(&k));
    let minors = |skip: &dyn Fn(f64) -> bool| -> Vec<TickSpec> {
        let mut v = Vec::new();
        for k in k0..=k1 {
            for m in 1..10 {
                let x = f64::from(m) * 10f64.powi(k);
                if map.contains(x) && !skip(x) {
                    v.push(TickSpec { value: x, label: String::new(), major: false });
                }
            }
        }
        v
    };
    if decades.len() >= 2 {
        for every in 1..=decades.len() {
            let majors: Vec<TickSpec> = decades
                .iter()
                .filter(|&&k| (k - decades[0]) % every as i32 == 0)
                .map(|&k| TickSpec { value: 10f64.powi(k), label: decade_label(k, plain), major: true })
                .collect();
            if spacing_ok(&majors, map, horizontal) || every == decades.len() {
                let mut all = majors.clone();
                let is_major = |x: f64| majors.iter().any(|t| (t.value / x - 1.0).abs() < 1e-9);
                all.extend(minors(&is_major));
                all.sort_by(|a, b| a.value.total_cmp(&b.value));
                return all;
            }
        }
    }
    // Less than two decades: 1, 2, 5 × 10^k (or every 1…9 × 10^k if needed).
    for mults in [&[1, 2, 5][..], &[1, 2, 3, 4, 5, 6, 7, 8, 9][..]] {
        let mut ticks = Vec::new();
        for k in k0..=k1 {
            for &m in mults {
                let x = f64::from(m) * 10f64.powi(k);
                if map.contains(x) {
                    let label = if (-3..=4).contains(&k) {
                        fixed(x, usize::try_from(-k).unwrap_or(0))
                    } else {
                        format!("{m}×10{}", superscript(k))
                    };
                    ticks.push(TickSpec { value: x, label, major: true });
                }
            }
        }
        if ticks.len() >= 2 {
            if !spacing_ok(&ticks, map, horizontal) {
                // Keep every other label.
                for (i, t) in ticks.iter_mut().enumerate() {
                    if i % 2 == 1 {
                        t.label.clear();
                    }
                }
            }
            return ticks;
        }
    }
    // A sliver of one decade: its two ends.
    [lo, hi]
        .iter()
        .map(|&t| {
            let v = 10f64.powf(t);
            TickSpec {
                value: v,
                label: format!("{:.3}", v).trim_end_matches('0').trim_end_matches('.').into(),
                major: true,
            }
        })
        .collect()
}

fn ticks_for(axis: &Axis, map: &AxisMap, horizontal: bool) -> (Vec<TickSpec>, Option<i32>) {
    match &axis.ticks {
        Ticks::Explicit(list) => (
            list.iter()
                .filter(|(v, _)| map.contains(*v))
                .map(|(v, l)| TickSpec { value: *v, label: l.clone(), major: true })
                .collect(),
            None,
        ),
        Ticks::Auto if axis.scale == Scale::Log10 => (auto_log(map, horizontal), None),
        Ticks::Auto => auto_linear(map, horizontal),
    }
}

// ---------------------------------------------------------------- drawing

fn rgb(c: Colour) -> RGBColor {
    RGBColor(c[0], c[1], c[2])
}

fn check_size(width: usize, height: usize) -> Result<(), PlotError> {
    if width == 0 || height == 0 || width > MAX_FIGURE_SIDE || height > MAX_FIGURE_SIDE {
        return Err(PlotError::TooLarge { width, height });
    }
    Ok(())
}

/// The error of a plotters drawing call on the bitmap backend.
type DrawErr = plotters::drawing::DrawingAreaErrorKind<<BitMapBackend<'static> as DrawingBackend>::ErrorType>;

/// Runs `f` on a plotters drawing area over `img`'s pixels (pixel
/// coordinates, origin top-left).
fn with_area<F>(img: &mut Rgb8Image, f: F) -> Result<(), PlotError>
where
    F: for<'b> FnOnce(&DrawingArea<BitMapBackend<'b>, Shift>) -> Result<(), DrawErr>,
{
    let (w, h) = (img.width as u32, img.height as u32);
    let root = BitMapBackend::with_buffer(img.pixels.as_flattened_mut(), (w, h)).into_drawing_area();
    f(&root).map_err(|e| PlotError::Draw(e.to_string()))?;
    root.present().map_err(|e| PlotError::Draw(e.to_string()))
}

/// Clips the segment `a–b` to the rectangle `[x0, x1] × [y0, y1]`
/// (Liang–Barsky); `None` if nothing is left.
#[must_use]
pub fn clip_segment(
    a: (f64, f64),
    b: (f64, f64),
    (x0, y0, x1, y1): (f64, f64, f64, f64),
) -> Option<((f64, f64), (f64, f64))> {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for (p, q) in [(-dx, a.0 - x0), (dx, x1 - a.0), (-dy, a.1 - y0), (dy, y1 - a.1)] {
        if p == 0.0 {
            if q < 0.0 {
                return None;
            }
        } else {
            let r = q / p;
            if p < 0.0 {
                t0 = t0.max(r);
            } else {
                t1 = t1.min(r);
            }
        }
    }
    (t0 <= t1).then_some(((a.0 + t0 * dx, a.1 + t0 * dy), (a.0 + t1 * dx, a.1 + t1 * dy)))
}

/// The pieces of a polyline to stroke: the whole path when solid, the
/// "on" pieces of the dash pattern (continued across vertices) when dashed.
fn stroke_pieces(points: &[(f64, f64)], style: LineStyle) -> Vec<Vec<(f64, f64)>> {
    match style {
        LineStyle::None => Vec::new(),
        LineStyle::Solid => vec![points.to_vec()],
        LineStyle::Dashed => {
            let (on, off) = DASH;
            let mut pieces = Vec::new();
            let mut cur: Vec<(f64, f64)> = Vec::new();
            let (mut drawing, mut left) = (true, on);
            for w in points.windows(2) {
                let (a, b) = (w[0], w[1]);
                let len = ((b.0 - a.0).powi(2) + (b.1 - a.1).powi(2)).sqrt();
                let mut s = 0.0;
                if drawing && cur.is_empty() {
                    cur.push(a);
                }
                while len - s > left {
                    s += left;
                    let p = (a.0 + (b.0 - a.0) * s / len, a.1 + (b.1 - a.1) * s / len);
                    if drawing {
                        cur.push(p);
                        pieces.push(std::mem::take(&mut cur));
                    } else {
                        cur.push(p);
                    }
                    drawing = !drawing;
                    left = if drawing { on } else { off };
                }
                left -= len - s;
                if drawing {
                    cur.push(b);
                }
            }
            if cur.len() >= 2 {
                pieces.push(cur);
            }
            pieces
        }
    }
}

fn to_i(p: (f64, f64)) -> (i32, i32) {
    (p.0.round() as i32, p.1.round() as i32)
}

/// Strokes a polyline (pixel coordinates) onto `img`.
///
/// # Errors
/// Only if the drawing backend fails.
pub fn draw_polyline(
    img: &mut Rgb8Image,
    points: &[(f64, f64)],
    colour: Colour,
    width: u32,
    style: LineStyle,
) -> Result<(), PlotError> {
    let pieces = stroke_pieces(points, style);
    with_area(img, |area| {
        for p in &pieces {
            let pts: Vec<(i32, i32)> = p.iter().map(|&q| to_i(q)).collect();
            area.draw(&PathElement::new(
                pts,
                ShapeStyle { color: rgb(colour).into(), filled: false, stroke_width: width },
            ))?;
        }
        Ok(())
    })
}

/// Fills `rect` with `colour` (clipped to the image).
pub fn fill_rect(img: &mut Rgb8Image, rect: PixelRect, colour: Colour) {
    for y in rect.y0.max(0)..rect.y1.min(img.height as i64) {
        for x in rect.x0.max(0)..rect.x1.min(img.width as i64) {
            img.pixels[y as usize * img.width + x as usize] = colour;
        }
    }
}

/// One entry of a legend.
#[derive(Debug, Clone, PartialEq)]
pub struct LegendEntry {
    /// Text.
    pub name: String,
    /// Colour of the sample.
    pub colour: Colour,
    /// Line of the sample.
    pub line: LineStyle,
    /// Whether the sample has a marker; a sample without line or marker is
    /// a filled swatch.
    pub marker: bool,
}

impl From<&Series> for LegendEntry {
    fn from(s: &Series) -> Self {
        Self { name: s.name.clone(), colour: s.colour, line: s.line, marker: s.marker }
    }
}

/// Legend placement: `(x, y)` of each entry's top-left, and the rows' height.
fn legend_layout(entries: &[LegendEntry], width: usize) -> (Vec<(usize, usize)>, usize, usize) {
    let row_h = text::measure("", LEGEND_PX).height_px().max(12);
    let widths: Vec<usize> =
        entries.iter().map(|e| LEGEND_SAMPLE + GAP + text::measure(&e.name, LEGEND_PX).width_px()).collect();
    let avail = width.saturating_sub(2 * PAD).max(1);
    let mut rows: Vec<Vec<usize>> = vec![Vec::new()];
    let mut used = 0;
    for (i, &w) in widths.iter().enumerate() {
        let need = if rows.last().is_some_and(Vec::is_empty) { w } else { used + LEGEND_SPACING + w };
        if need > avail && !rows.last().is_some_and(Vec::is_empty) {
            rows.push(vec![i]);
            used = w;
        } else {
            if let Some(r) = rows.last_mut() {
                r.push(i);
            }
            used = need;
        }
    }
    let mut pos = vec![(0, 0); entries.len()];
    let mut max_w = 0;
    for (r, row) in rows.iter().enumerate() {
        let total: usize = row.iter().map(|&i| widths[i]).sum::<usize>() + LEGEND_SPACING * row.len().saturating_sub(1);
        max_w = max_w.max(total);
        let mut x = width.saturating_sub(total) / 2;
        for &i in row {
            pos[i] = (x, r * (row_h + GAP));
            x += widths[i] + LEGEND_SPACING;
        }
    }
    let height = rows.len() * row_h + rows.len().saturating_sub(1) * GAP;
    (pos, height, max_w)
}

/// Draws the legend with its rows starting at `top`, centred in the image.
/// Returns its bounding box.
fn draw_legend(img: &mut Rgb8Image, entries: &[LegendEntry], top: usize) -> Result<Option<PixelRect>, PlotError> {
    if entries.is_empty() {
        return Ok(None);
    }
    let (pos, _, _) = legend_layout(entries, img.width);
    let row_h = text::measure("", LEGEND_PX).height_px().max(12);
    let mut bbox: Option<PixelRect> = None;
    for (e, &(x, y)) in entries.iter().zip(&pos) {
        let cy = (top + y) as f64 + row_h as f64 / 2.0;
        let (sx0, sx1) = (x as f64 + 1.0, (x + LEGEND_SAMPLE) as f64 - 1.0);
        if e.line == LineStyle::None && !e.marker {
            let r = PixelRect {
                x0: x as i64 + 4,
                y0: cy as i64 - 5,
                x1: (x + LEGEND_SAMPLE) as i64 - 4,
                y1: cy as i64 + 5,
            };
            fill_rect(img, r, e.colour);
        } else {
            draw_polyline(img, &[(sx0, cy), (sx1, cy)], e.colour, LINE_WIDTH, e.line)?;
            if e.marker {
                let c = to_i(((sx0 + sx1) / 2.0, cy));
                with_area(img, |a| a.draw(&Circle::new(c, MARKER_RADIUS, rgb(e.colour).filled())))?;
            }
        }
        let t = TextStyle::new(LEGEND_PX).colour(TEXT_COLOUR).anchor(HAlign::Left, VAlign::Middle);
        text::draw(img, (x + LEGEND_SAMPLE + GAP) as f32, cy as f32, &e.name, &t);
        let b = text::line_box(&e.name, &t, (x + LEGEND_SAMPLE + GAP) as f32, cy as f32);
        let r = PixelRect { x0: x as i64, y0: (top + y) as i64, x1: b.x1, y1: (top + y + row_h) as i64 };
        bbox = Some(bbox.map_or(r, |k| k.union(&r)));
    }
    Ok(bbox)
}

/// A legend alone, `width` pixels wide (entries in centred rows).
///
/// # Errors
/// A width of 0 or above [`MAX_FIGURE_SIDE`].
pub fn legend(entries: &[LegendEntry], width: usize) -> Result<Rgb8Image, PlotError> {
    let (_, height, _) = legend_layout(entries, width);
    check_size(width, height + 2 * GAP)?;
    let mut img = Rgb8Image::filled(width, height + 2 * GAP, WHITE);
    draw_legend(&mut img, entries, GAP)?;
    Ok(img)
}

/// A caption: `text` wrapped to `width − 2·PAD` and centred, at size `px`.
///
/// # Errors
/// A width of 0 or above [`MAX_FIGURE_SIDE`].
pub fn caption(caption: &str, width: usize, px: f32) -> Result<Rgb8Image, PlotError> {
    let lines = text::wrap(caption, px, width.saturating_sub(2 * PAD) as f32);
    let lh = text::measure("", px).height_px();
    let height = lines.len() * lh + 2 * GAP;
    check_size(width, height)?;
    let mut img = Rgb8Image::filled(width, height, WHITE);
    for (i, l) in lines.iter().enumerate() {
        let s = TextStyle::new(px).colour(TEXT_COLOUR).anchor(HAlign::Centre, VAlign::Top);
        text::draw(&mut img, width as f32 / 2.0, (GAP + i * lh) as f32, l, &s);
    }
    Ok(img)
}

fn stack(images: &[Rgb8Image], gap: usize, background: Colour, horizontal: bool) -> Result<Rgb8Image, PlotError> {
    if images.is_empty() {
        return Err(PlotError::NoImages);
    }
    let along: usize =
        images.iter().map(|i| if horizontal { i.width } else { i.height }).sum::<usize>() + gap * (images.len() - 1);
    let across = images.iter().map(|i| if horizontal { i.height } else { i.width }).max().unwrap_or(0);
    let (w, h) = if horizontal { (along, across) } else { (across, along) };
    check_size(w, h)?;
    let mut out = Rgb8Image::filled(w, h, background);
    let mut off = 0;
    for im in images {
        let (ox, oy) = if horizontal { (off, 0) } else { ((w - im.width) / 2, off) };
        for y in 0..im.height {
            let d = (oy + y) * w + ox;
            out.pixels[d..d + im.width].copy_from_slice(&im.pixels[y * im.width..(y + 1) * im.width]);
        }
        off += if horizontal { im.width } else { im.height } + gap;
    }
    Ok(out)
}

/// Images side by side, top-aligned, `gap` pixels apart.
///
/// # Errors
/// No images, or a result above [`MAX_FIGURE_SIDE`].
pub fn hstack(images: &[Rgb8Image], gap: usize, background: Colour) -> Result<Rgb8Image, PlotError> {
    stack(images, gap, background, true)
}

/// Images one above the other, centred, `gap` pixels apart.
///
/// # Errors
/// No images, or a result above [`MAX_FIGURE_SIDE`].
pub fn vstack(images: &[Rgb8Image], gap: usize, background: Colour) -> Result<Rgb8Image, PlotError> {
    stack(images, gap, background, false)
}

/// Renders `plots` and puts them side by side, `gap` pixels apart.
///
/// # Errors
/// The first plot's error, or no plots.
pub fn render_row(plots: &[LinePlot], gap: usize) -> Result<Rgb8Image, PlotError> {
    let images = plots.iter().map(LinePlot::render).collect::<Result<Vec<_>, _>>()?;
    hstack(&images, gap, WHITE)
}

// ---------------------------------------------------------------- line plots

fn validate_series(series: &[Series], x: &Axis, y: &Axis) -> Result<(), PlotError> {
    for s in series {
        for (i, &(px, py)) in s.points.iter().enumerate() {
            if !(px.is_finite() && py.is_finite()) {
                return Err(PlotError::NonFinite { series: s.name.clone(), index: i, x: px, y: py });
            }
            for (axis, name, v) in [(x, "x", px), (y, "y", py)] {
                if axis.scale == Scale::Log10 && v <= 0.0 {
                    return Err(PlotError::NotPositive { axis: name, series: s.name.clone(), index: i, value: v });
                }
            }
        }
    }
    if series.iter().all(|s| s.points.is_empty()) {
        return Err(PlotError::NoData);
    }
    for (axis, name) in [(x, "x"), (y, "y")] {
        if let Ticks::Explicit(t) = &axis.ticks {
            for (v, l) in t {
                if !v.is_finite() || (axis.scale == Scale::Log10 && *v <= 0.0) {
                    return Err(PlotError::BadTick { axis: name, value: *v, label: l.clone() });
                }
            }
        }
    }
    Ok(())
}

fn axis_values(series: &[Series], axis: &Axis, pick: fn(&(f64, f64)) -> f64) -> Vec<f64> {
    let mut v: Vec<f64> = series.iter().flat_map(|s| s.points.iter().map(pick)).collect();
    if let Ticks::Explicit(t) = &axis.ticks {
        v.extend(t.iter().map(|(x, _)| *x));
    }
    v
}

impl LinePlot {
    /// Renders the plot.
    ///
    /// # Errors
    /// Any [`PlotError`]: bad data, ranges or ticks, an image too small for
    /// its text or too large.
    pub fn render(&self) -> Result<Rgb8Image, PlotError> {
        self.render_with_layout().map(|(img, _)| img)
    }

    /// Renders the plot and says where its parts went.
    ///
    /// # Errors
    /// As [`LinePlot::render`].
    pub fn render_with_layout(&self) -> Result<(Rgb8Image, PlotLayout), PlotError> {
        let (w, h) = self.size;
        check_size(w, h)?;
        validate_series(&self.series, &self.x, &self.y)?;
        let xr = axis_range(&self.x, "x", &axis_values(&self.series, &self.x, |p| p.0))?;
        let yr = axis_range(&self.y, "y", &axis_values(&self.series, &self.y, |p| p.1))?;
        let tick_h = text::measure("", TICK_PX).height_px();
        let label_h = text::measure("", LABEL_PX).height_px();
        let title_h = text::measure("", TITLE_PX).height_px();
        let entries: Vec<LegendEntry> = self.series.iter().filter(|s| !s.name.is_empty()).map(Into::into).collect();
        let (_, legend_h, legend_w) = legend_layout(&entries, w);
        if legend_w > w.saturating_sub(2 * PAD) && !entries.is_empty() {
            let widest = entries.iter().max_by_key(|e| text::measure(&e.name, LEGEND_PX).width_px());
            return Err(PlotError::TextTooWide {
                what: "legend entry",
                text: widest.map(|e| e.name.clone()).unwrap_or_default(),
                needed: legend_w,
                available: w.saturating_sub(2 * PAD),
            });
        }
        // Vertical layout (independent of the tick values).
        let top = if self.title.is_empty() { PAD + tick_h / 2 } else { PAD + title_h + 2 * GAP };
        let x_has_title = !self.x.title(None).is_empty();
        let bottom = TICK_LEN
            + GAP
            + tick_h
            + if x_has_title { GAP + label_h } else { 0 }
            + if entries.is_empty() { 0 } else { 2 * GAP + legend_h }
            + PAD;
        let area_h = h.saturating_sub(top + bottom);
        let y0 = top as f64;
        let y1 = (top + area_h) as f64 - 1.0;
        let ymap = AxisMap { lo: yr.0, hi: yr.1, p_lo: y1, p_hi: y0, log: self.y.scale == Scale::Log10 };
        let (y_ticks, y_factor) = ticks_for(&self.y, &ymap, false);
        let y_title = self.y.title(y_factor);
        let y_tick_w = y_ticks.iter().map(|t| text::measure(&t.label, TICK_PX).width_px()).max().unwrap_or(0);
        let left = PAD + if y_title.is_empty() { 0 } else { label_h + 2 * GAP } + y_tick_w + GAP + TICK_LEN;
        // Horizontal: two passes so the last x label's overhang is known.
        let mut right = PAD;
        let mut x_ticks = Vec::new();
        let mut x_factor = None;
        let mut xmap = AxisMap { lo: xr.0, hi: xr.1, p_lo: 0.0, p_hi: 1.0, log: self.x.scale == Scale::Log10 };
        for _ in 0..2 {
            let area_w = w.saturating_sub(left + right);
            xmap.p_lo = left as f64;
            xmap.p_hi = (left + area_w) as f64 - 1.0;
            (x_ticks, x_factor) = ticks_for(&self.x, &xmap, true);
            let overhang = x_ticks
                .iter()
                .filter(|t| !t.label.is_empty())
                .map(|t| xmap.px(t.value) + label_extent(&t.label, true) / 2.0 - xmap.p_hi)
                .fold(0.0f64, f64::max);
            right = PAD.max(overhang.ceil() as usize + 2);
        }
        let area_w = w.saturating_sub(left + right);
        if area_w < MIN_AREA || area_h < MIN_AREA {
            return Err(PlotError::TooSmall { width: w, height: h, area_w, area_h });
        }
        let area = PixelRect { x0: left as i64, y0: top as i64, x1: (left + area_w) as i64, y1: (top + area_h) as i64 };
        let x_title = self.x.title(x_factor);
        for (what, t, px, avail) in [
            ("title", &self.title, TITLE_PX, w.saturating_sub(2 * PAD)),
            ("x-axis title", &x_title, LABEL_PX, w.saturating_sub(2 * PAD)),
            ("y-axis title", &y_title, LABEL_PX, area_h + bottom.min(top)),
        ] {
            let needed = text::measure(t, px).width_px();
            if needed > avail {
                return Err(PlotError::TextTooWide { what, text: t.clone(), needed, available: avail });
            }
        }

        let mut img = Rgb8Image::filled(w, h, WHITE);
        let (ax0, ay0, ax1, ay1) = (area.x0 as f64, area.y0 as f64, area.x1 as f64 - 1.0, area.y1 as f64 - 1.0);
        // Grid, data, frame, ticks (plotters).
        let series_px: Vec<Vec<(f64, f64)>> =
            self.series.iter().map(|s| s.points.iter().map(|&(x, y)| (xmap.px(x), ymap.px(y))).collect()).collect();
        with_area(&mut img, |a| {
            let grid = ShapeStyle { color: rgb(GRID).into(), filled: false, stroke_width: 1 };
            for t in x_ticks.iter().filter(|t| t.major) {
                let x = xmap.px(t.value).round() as i32;
                a.draw(&PathElement::new(vec![(x, ay0 as i32), (x, ay1 as i32)], grid))?;
            }
            for t in y_ticks.iter().filter(|t| t.major) {
                let y = ymap.px(t.value).round() as i32;
                a.draw(&PathElement::new(vec![(ax0 as i32, y), (ax1 as i32, y)], grid))?;
            }
            Ok(())
        })?;
        for (s, pts) in self.series.iter().zip(&series_px) {
            // Clip each segment to the area, then stroke the runs.
            let mut runs: Vec<Vec<(f64, f64)>> = Vec::new();
            for wdw in pts.windows(2) {
                if let Some((p, q)) = clip_segment(wdw[0], wdw[1], (ax0, ay0, ax1, ay1)) {
                    match runs.last_mut() {
                        Some(r) if r.last() == Some(&p) => r.push(q),
                        _ => runs.push(vec![p, q]),
                    }
                }
            }
            for r in &runs {
                draw_polyline(&mut img, r, s.colour, LINE_WIDTH, s.line)?;
            }
        }
        with_area(&mut img, |a| {
            for (s, pts) in self.series.iter().zip(&series_px) {
                if s.marker {
                    for &p in pts.iter().filter(|p| p.0 >= ax0 && p.0 <= ax1 && p.1 >= ay0 && p.1 <= ay1) {
                        a.draw(&Circle::new(to_i(p), MARKER_RADIUS, rgb(s.colour).filled()))?;
                        a.draw(&Circle::new(to_i(p), MARKER_RADIUS, ShapeStyle::from(rgb(WHITE)).stroke_width(1)))?;
                    }
                }
            }
            let frame = ShapeStyle { color: rgb(BLACK).into(), filled: false, stroke_width: 1 };
            a.draw(&Rectangle::new([(area.x0 as i32, area.y0 as i32), (ax1 as i32, ay1 as i32)], frame))?;
            for t in &x_ticks {
                let x = xmap.px(t.value).round() as i32;
                let len = if t.major { TICK_LEN } else { MINOR_TICK_LEN } as i32;
                a.draw(&PathElement::new(vec![(x, ay1 as i32), (x, ay1 as i32 + len)], frame))?;
            }
            for t in &y_ticks {
                let y = ymap.px(t.value).round() as i32;
                let len = if t.major { TICK_LEN } else { MINOR_TICK_LEN } as i32;
                a.draw(&PathElement::new(vec![(ax0 as i32 - len, y), (ax0 as i32, y)], frame))?;
            }
            Ok(())
        })?;

        // Text.
        let place = |img: &mut Rgb8Image, ticks: &[TickSpec], map: &AxisMap, horizontal: bool| -> Vec<TickMark> {
            let mut out = Vec::new();
            let mut last: Option<PixelRect> = None;
            for t in ticks {
                let p = map.px(t.value);
                let mut label_box = None;
                if t.major && !t.label.is_empty() {
                    let (style, x, y) = if horizontal {
                        let s = TextStyle::new(TICK_PX).colour(TEXT_COLOUR).anchor(HAlign::Centre, VAlign::Top);
                        (s, p as f32, (ay1 as usize + 1 + TICK_LEN + GAP / 2) as f32)
                    } else {
                        let s = TextStyle::new(TICK_PX).colour(TEXT_COLOUR).anchor(HAlign::Right, VAlign::Middle);
                        (s, (area.x0 as usize - TICK_LEN - GAP) as f32, p as f32)
                    };
                    let b = text::line_box(&t.label, &style, x, y);
                    let grown = PixelRect { x0: b.x0 - 2, y0: b.y0 - 1, x1: b.x1 + 2, y1: b.y1 + 1 };
                    if last.is_none_or(|l| !l.overlaps(&grown)) {
                        text::draw(img, x, y, &t.label, &style);
                        label_box = Some(b);
                        last = Some(grown);
                    }
                }
                out.push(TickMark { value: t.value, pixel: p, label: t.label.clone(), label_box, major: t.major });
            }
            out
        };
        let x_marks = place(&mut img, &x_ticks, &xmap, true);
        let y_marks = place(&mut img, &y_ticks, &ymap, false);
        let area_cx = (ax0 + ax1) as f32 / 2.0;
        let title = (!self.title.is_empty()).then(|| {
            let s = TextStyle::new(TITLE_PX).colour(TEXT_COLOUR).anchor(HAlign::Centre, VAlign::Top);
            // Centred on the area, moved inwards if that would cut it off.
            let tw = text::measure(&self.title, TITLE_PX).width;
            let cx = area_cx.clamp(PAD as f32 + tw / 2.0, w as f32 - PAD as f32 - tw / 2.0);
            text::draw(&mut img, cx, PAD as f32, &self.title, &s);
            text::line_box(&self.title, &s, cx, PAD as f32)
        });
        let x_title_y = (ay1 as usize + 1 + TICK_LEN + GAP + tick_h + GAP) as f32;
        let x_title_box = (!x_title.is_empty()).then(|| {
            let s = TextStyle::new(LABEL_PX).colour(TEXT_COLOUR).anchor(HAlign::Centre, VAlign::Top);
            let tw = text::measure(&x_title, LABEL_PX).width;
            let cx = area_cx.clamp(PAD as f32 + tw / 2.0, w as f32 - PAD as f32 - tw / 2.0);
            text::draw(&mut img, cx, x_title_y, &x_title, &s);
            text::line_box(&x_title, &s, cx, x_title_y)
        });
        let y_title_box = (!y_title.is_empty()).then(|| {
            let s = TextStyle::new(LABEL_PX)
                .colour(TEXT_COLOUR)
                .anchor(HAlign::Centre, VAlign::Top)
                .rotated(Rotation::Ccw90);
            let tw = text::measure(&y_title, LABEL_PX).width;
            let cy = ((ay0 + ay1) as f32 / 2.0).clamp(tw / 2.0 + 1.0, h as f32 - tw / 2.0 - 1.0);
            text::draw(&mut img, PAD as f32, cy, &y_title, &s);
            text::line_box(&y_title, &s, PAD as f32, cy)
        });
        let legend_top = x_title_y as usize + if x_has_title { label_h } else { 0 } + 2 * GAP;
        let legend_box = draw_legend(&mut img, &entries, legend_top)?;
        let layout = PlotLayout {
            size: (w, h),
            area,
            x_ticks: x_marks,
            y_ticks: y_marks,
            title,
            x_title: x_title_box,
            y_title: y_title_box,
            axis_titles: (x_title, y_title),
            legend: legend_box,
        };
        Ok((img, layout))
    }
}

// ---------------------------------------------------------------- polar plots

/// A direction drawn as a dashed ray from the centre to the rim.
#[derive(Debug, Clone, PartialEq)]
pub struct Ray {
    /// Legend text.
    pub name: String,
    /// Angle from the vertical (radians, positive to the right).
    pub angle: f64,
    /// Colour.
    pub colour: Colour,
}

/// A polar plot over the upper half-plane: angles from the vertical axis
/// (the surface normal) in `[−π/2, π/2]`, positive to the right; radius in
/// data units. Used for BRDF lobes in the plane of incidence.
///
/// Curves are [`Series`] of `(angle, radius)` points. Negative radii are
/// drawn at 0 (the centre); segments reaching beyond `r_max` or below the
/// horizon are left out. Rings at nice radii are labelled along the
/// horizon to the right of the centre; the rim carries the angles every
/// 30°. The radial quantity is named below the horizon.
#[derive(Debug, Clone, PartialEq)]
pub struct PolarPlot {
    /// Title above the plot.
    pub title: String,
    /// What the radius means, with unit (below the plot; empty = none).
    pub radius_label: String,
    /// The curves.
    pub curves: Vec<Series>,
    /// Directions to mark.
    pub rays: Vec<Ray>,
    /// Radius at the rim; `None` = the largest radius of the curves,
    /// rounded up to the next ring.
    pub r_max: Option<f64>,
    /// Whether to draw a legend below (curves, then rays).
    pub legend: bool,
    /// Image size.
    pub size: (usize, usize),
}

/// Where the parts of a [`PolarPlot`] went.
#[derive(Debug, Clone, PartialEq)]
pub struct PolarLayout {
    /// Pixel position of the centre (the origin on the horizon).
    pub centre: (f64, f64),
    /// Rim radius in pixels.
    pub radius_px: f64,
    /// Radius at the rim in data units.
    pub r_max: f64,
    /// Ring radii (data units) with their label boxes.
    pub rings: Vec<(f64, Option<PixelRect>)>,
    /// Angle labels (radians) with their boxes.
    pub angles: Vec<(f64, PixelRect)>,
    /// Legend box.
    pub legend: Option<PixelRect>,
}

impl PolarPlot {
    /// Legend entries: the curves (named ones), then the rays (dashed).
    #[must_use]
    pub fn legend_entries(&self) -> Vec<LegendEntry> {
        let mut e: Vec<LegendEntry> = self.curves.iter().filter(|s| !s.name.is_empty()).map(Into::into).collect();
        e.extend(self.rays.iter().filter(|r| !r.name.is_empty()).map(|r| LegendEntry {
            name: r.name.clone(),
            colour: r.colour,
            line: LineStyle::Dashed,
            marker: false,
        }));
        e
    }

    /// Renders the plot.
    ///
    /// # Errors
    /// Non-finite points or rays, a bad `r_max`, no curve with a positive
    /// radius, or an image too small or too large.
    pub fn render(&self) -> Result<Rgb8Image, PlotError> {
        self.render_with_layout().map(|(i, _)| i)
    }

    /// Renders the plot and says where its parts went.
    ///
    /// # Errors
    /// As [`PolarPlot::render`].
    pub fn render_with_layout(&self) -> Result<(Rgb8Image, PolarLayout), PlotError> {
        let (w, h) = self.size;
        check_size(w, h)?;
        for s in &self.curves {
            for (i, &(a, r)) in s.points.iter().enumerate() {
                if !(a.is_finite() && r.is_finite()) {
                    return Err(PlotError::NonFinite { series: s.name.clone(), index: i, x: a, y: r });
                }
            }
        }
        for (i, r) in self.rays.iter().enumerate() {
            if !r.angle.is_finite() {
                return Err(PlotError::NonFinite { series: r.name.clone(), index: i, x: r.angle, y: 1.0 });
            }
        }
        let data_max = self.curves.iter().flat_map(|s| s.points.iter().map(|p| p.1)).fold(0.0f64, f64::max);
        let r_lim = match self.r_max {
            Some(r) if !(r.is_finite() && r > 0.0) => {
                return Err(PlotError::BadRange { axis: "r", lo: 0.0, hi: r, why: "the rim radius must be > 0" });
            }
            Some(r) => r,
            None if data_max > 0.0 => data_max,
            None => return Err(PlotError::NoData),
        };
        let tick_h = text::measure("", TICK_PX).height_px();
        let label_h = text::measure("", LABEL_PX).height_px();
        let title_h = text::measure("", TITLE_PX).height_px();
        let entries = if self.legend { self.legend_entries() } else { Vec::new() };
        let (_, legend_h, _) = legend_layout(&entries, w);
        let side = PAD + text::measure("−90°", TICK_PX).width_px() + GAP;
        let top = PAD + if self.title.is_empty() { 0 } else { title_h + GAP } + tick_h + GAP;
        let bottom = GAP
            + tick_h
            + if self.radius_label.is_empty() { 0 } else { GAP + label_h }
            + if entries.is_empty() { 0 } else { 2 * GAP + legend_h }
            + PAD;
        let rad = (w.saturating_sub(2 * side) / 2).min(h.saturating_sub(top + bottom));
        if rad < MIN_AREA / 2 {
            return Err(PlotError::TooSmall { width: w, height: h, area_w: 2 * rad, area_h: rad });
        }
        let spare = h - (top + bottom + rad);
        let cy = (top + rad + spare / 2) as f64;
        let cx = (w / 2) as f64;
        let rad_f = rad as f64;
        // Rings: nice ticks of [0, r_lim] spaced ≥ 1.6 label heights... in x.
        let rmap = AxisMap { lo: 0.0, hi: r_lim, p_lo: cx, p_hi: cx + rad_f, log: false };
        let (mut rings, _) = auto_linear(&rmap, true);
        rings.retain(|t| t.value > 0.0);
        let r_max = match (self.r_max, rings.last()) {
            (None, Some(last)) if last.value < r_lim * (1.0 - 1e-12) => {
                // Round the rim up to the next ring.
                let step = if rings.len() >= 2 { rings[1].value - rings[0].value } else { last.value };
                let next = last.value + step;
                let dec = decimals_for(step);
                rings.push(TickSpec { value: next, label: fixed(next, dec), major: true });
                next
            }
            _ => r_lim,
        };
        let scale = rad_f / r_max;
        let xy = |a: f64, r: f64| (cx + r * scale * a.sin(), cy - r * scale * a.cos());
        let arc = |r: f64| -> Vec<(f64, f64)> {
            let n = 180;
            (0..=n)
                .map(|k| {
                    let a = -std::f64::consts::FRAC_PI_2 + std::f64::consts::PI * k as f64 / n as f64;
                    xy(a, r)
                })
                .collect()
        };
        let mut img = Rgb8Image::filled(w, h, WHITE);
        // Grid: rings and 30° spokes.
        for t in &rings {
            if t.value < r_max * (1.0 - 1e-9) {
                draw_polyline(&mut img, &arc(t.value), GRID, 1, LineStyle::Solid)?;
            }
        }
        let angles: Vec<f64> = (-3..=3).map(|k| f64::from(k) * std::f64::consts::PI / 6.0).collect();
        for &a in &angles {
            draw_polyline(&mut img, &[(cx, cy), xy(a, r_max)], GRID, 1, LineStyle::Solid)?;
        }
        for r in &self.rays {
            draw_polyline(&mut img, &[(cx, cy), xy(r.angle, r_max)], r.colour, LINE_WIDTH, LineStyle::Dashed)?;
        }
        for s in &self.curves {
            let mut runs: Vec<Vec<(f64, f64)>> = vec![Vec::new()];
            for &(a, r) in &s.points {
                let r = r.max(0.0);
                let inside = r <= r_max * (1.0 + 1e-9) && a.abs() <= std::f64::consts::FRAC_PI_2 + 1e-12;
                if inside {
                    if let Some(run) = runs.last_mut() {
                        run.push(xy(a, r));
                    }
                } else if runs.last().is_some_and(|run| !run.is_empty()) {
                    runs.push(Vec::new());
                }
            }
            for run in runs.iter().filter(|r| r.len() >= 2) {
                draw_polyline(&mut img, run, s.colour, LINE_WIDTH, s.line)?;
            }
        }
        // Rim and horizon on top.
        draw_polyline(&mut img, &arc(r_max), BLACK, 1, LineStyle::Solid)?;
        draw_polyline(&mut img, &[(cx - rad_f, cy), (cx + rad_f, cy)], BLACK, 1, LineStyle::Solid)?;

        // Text: angles around the rim, ring values under the horizon.
        let mut angle_boxes = Vec::new();
        for &a in &angles {
            let deg = a.to_degrees().round() as i64;
            let label = if deg < 0 { format!("−{}°", -deg) } else { format!("{deg}°") };
            let (sx, sy) = (a.sin(), a.cos());
            let g = GAP as f64;
            let (px, py) = (cx + (rad_f + g) * sx, cy - (rad_f + g) * sy);
            let hal = if sx > 0.3 {
                HAlign::Left
            } else if sx < -0.3 {
                HAlign::Right
            } else {
                HAlign::Centre
            };
            // Near the horizon the label sits on it (the ring values go under it).
            let val = if (0.1..=0.3).contains(&sy) { VAlign::Middle } else { VAlign::Bottom };
            let s = TextStyle::new(TICK_PX).colour(TEXT_COLOUR).anchor(hal, val);
            text::draw(&mut img, px as f32, py as f32, &label, &s);
            angle_boxes.push((a, text::line_box(&label, &s, px as f32, py as f32)));
        }
        let mut ring_boxes = Vec::new();
        let ys = (cy + GAP as f64 / 2.0) as f32;
        let s = TextStyle::new(TICK_PX).colour(TEXT_COLOUR).anchor(HAlign::Centre, VAlign::Top);
        let zero = text::line_box("0", &s, cx as f32, ys);
        text::draw(&mut img, cx as f32, ys, "0", &s);
        let mut last = Some(zero);
        for t in &rings {
            let x = (cx + t.value * scale) as f32;
            let b = text::line_box(&t.label, &s, x, ys);
            let grown = PixelRect { x0: b.x0 - 3, ..b };
            let fits = b.x1 < w as i64 && angle_boxes.iter().all(|(_, a)| !a.overlaps(&grown));
            if fits && last.is_none_or(|l| !l.overlaps(&grown)) {
                text::draw(&mut img, x, ys, &t.label, &s);
                ring_boxes.push((t.value, Some(b)));
                last = Some(b);
            } else {
                ring_boxes.push((t.value, None));
            }
        }
        if !self.title.is_empty() {
            let s = TextStyle::new(TITLE_PX).colour(TEXT_COLOUR).anchor(HAlign::Centre, VAlign::Top);
            text::draw(&mut img, cx as f32, PAD as f32, &self.title, &s);
        }
        let mut y_next = cy as usize + GAP + tick_h;
        if !self.radius_label.is_empty() {
            let s = TextStyle::new(LABEL_PX).colour(TEXT_COLOUR).anchor(HAlign::Centre, VAlign::Top);
            let need = text::measure(&self.radius_label, LABEL_PX).width_px();
            if need > w.saturating_sub(2 * PAD) {
                return Err(PlotError::TextTooWide {
                    what: "radius label",
                    text: self.radius_label.clone(),
                    needed: need,
                    available: w.saturating_sub(2 * PAD),
                });
            }
            text::draw(&mut img, cx as f32, (y_next + GAP) as f32, &self.radius_label, &s);
            y_next += GAP + label_h;
        }
        let legend_box = draw_legend(&mut img, &entries, y_next + 2 * GAP)?;
        let layout = PolarLayout {
            centre: (cx, cy),
            radius_px: rad_f,
            r_max,
            rings: ring_boxes,
            angles: angle_boxes,
            legend: legend_box,
        };
        Ok((img, layout))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ink_in(img: &Rgb8Image, r: &PixelRect) -> usize {
        let mut n = 0;
        for y in r.y0.max(0)..r.y1.min(img.height as i64) {
            for x in r.x0.max(0)..r.x1.min(img.width as i64) {
                let p = img.get(x as usize, y as usize);
                if p[0] < 160 && p[1] < 160 && p[2] < 160 {
                    n += 1;
                }
            }
        }
        n
    }

    fn sample_plot() -> LinePlot {
        let n = [4.0, 8.0, 16.0];
        LinePlot {
            title: "frame time vs SH order".into(),
            x: Axis::linear("SH order n", "").with_ticks_at(&n),
            y: Axis::log10("frame time", "ms"),
            series: vec![
                Series::new("proposed", PALETTE[1], vec![(4.0, 3.1), (8.0, 12.0), (16.0, 45.0)]),
                Series::new("Wang et al.", PALETTE[0], vec![(4.0, 9.0), (8.0, 140.0), (16.0, 1300.0)]),
                Series::new("unshadowed", PALETTE[7], vec![(4.0, 2.0), (8.0, 6.5), (16.0, 24.0)]),
            ],
            size: (480, 340),
        }
    }

    #[test]
    fn layout_fits_the_image_and_tick_labels_are_drawn_at_their_ticks() {
        let p = sample_plot();
        let (img, l) = p.render_with_layout().unwrap();
        assert_eq!((img.width, img.height), (480, 340));
        assert!(l.area.inside(480, 340));
        assert!(l.area.x1 - l.area.x0 > 300 && l.area.y1 - l.area.y0 > 150, "{:?}", l.area);
        // x ticks exactly at n = 4, 8, 16, mapped linearly onto the area.
        let xs: Vec<f64> = l.x_ticks.iter().map(|t| t.value).collect();
        assert_eq!(xs, vec![4.0, 8.0, 16.0]);
        let (p4, p8, p16) = (l.x_ticks[0].pixel, l.x_ticks[1].pixel, l.x_ticks[2].pixel);
        assert!(((p16 - p8) - 2.0 * (p8 - p4)).abs() < 1e-9);
        assert!(p4 > l.area.x0 as f64 && p16 < l.area.x1 as f64);
        // Log y: labelled decades 10, 100, 1000 (data 2 … 1300 ms).
        let majors: Vec<(f64, &str)> =
            l.y_ticks.iter().filter(|t| t.major).map(|t| (t.value, t.label.as_str())).collect();
        assert_eq!(majors, vec![(10.0, "10"), (100.0, "100"), (1000.0, "1000")]);
        let step = l.y_ticks.iter().find(|t| t.value == 100.0).unwrap().pixel
            - l.y_ticks.iter().find(|t| t.value == 10.0).unwrap().pixel;
        let step2 = l.y_ticks.iter().find(|t| t.value == 1000.0).unwrap().pixel
            - l.y_ticks.iter().find(|t| t.value == 100.0).unwrap().pixel;
        assert!((step - step2).abs() < 1e-9 && step < 0.0, "decades equally spaced, upwards");
        assert!(l.y_ticks.iter().any(|t| !t.major && t.value == 20.0), "minor ticks");
        assert_eq!(l.axis_titles.1, "frame time (ms, log scale)");
        assert_eq!(l.axis_titles.0, "SH order n");
        // Every label was drawn: ink inside its box, box next to its tick,
        // inside the image, and no two labels overlap.
        let mut boxes = Vec::new();
        for t in l.x_ticks.iter().chain(&l.y_ticks).filter(|t| t.major) {
            let b = t.label_box.unwrap_or_else(|| panic!("label {} left out", t.label));
            assert!(b.inside(480, 340), "{b:?}");
            assert!(ink_in(&img, &b) > 5, "no ink for tick label {}", t.label);
            boxes.push(b);
        }
        for t in &l.x_ticks {
            let b = t.label_box.unwrap();
            assert!(((b.x0 + b.x1) as f64 / 2.0 - t.pixel).abs() <= 1.5);
            assert!(b.y0 >= l.area.y1 && b.y0 <= l.area.y1 + 12);
        }
        for t in l.y_ticks.iter().filter(|t| t.major) {
            let b = t.label_box.unwrap();
            assert!(((b.y0 + b.y1) as f64 / 2.0 - t.pixel).abs() <= 1.5);
            assert!(b.x1 <= l.area.x0 && b.x1 >= l.area.x0 - 12);
        }
        for (i, a) in boxes.iter().enumerate() {
            for b in &boxes[i + 1..] {
                assert!(!a.overlaps(b), "{a:?} {b:?}");
            }
        }
        // Titles and legend inside the image, clear of the area and each other.
        let parts = [l.title.unwrap(), l.x_title.unwrap(), l.y_title.unwrap(), l.legend.unwrap()];
        for (i, a) in parts.iter().enumerate() {
            assert!(a.inside(480, 340), "{a:?}");
            assert!(!a.overlaps(&l.area), "{a:?} overlaps the area");
            assert!(ink_in(&img, a) > 20);
            for b in &parts[i + 1..] {
                assert!(!a.overlaps(b), "{a:?} {b:?}");
            }
        }
        // Where no label is, there is background: just below the area
        // between the n = 8 and 16 labels.
        let mid = ((p8 + p16) / 2.0) as usize;
        let y = l.x_ticks[0].label_box.unwrap().y0 as usize + 4;
        assert_eq!(img.get(mid, y), WHITE);
    }

    #[test]
    fn series_are_drawn_through_their_points() {
        let p = sample_plot();
        let (img, l) = p.render_with_layout().unwrap();
        let xm = |v: f64| l.x_ticks.iter().find(|t| t.value == v).unwrap().pixel;
        // Wang et al. marker at (8, 140): blue around the mapped position.
        let y100 = l.y_ticks.iter().find(|t| t.value == 100.0).unwrap().pixel;
        let y1000 = l.y_ticks.iter().find(|t| t.value == 1000.0).unwrap().pixel;
        let y140 = y100 + (y1000 - y100) * 140f64.log10().fract() / 1.0;
        let c = img.get(xm(8.0).round() as usize, y140.round() as usize);
        assert_eq!(c, PALETTE[0], "marker colour at the point");
    }

    #[test]
    fn automatic_linear_ticks_are_nice_and_factor_out_tiny_values() {
        let p = LinePlot {
            x: Axis::linear("n", ""),
            y: Axis::linear("RMSE", ""),
            series: vec![Series::new("a", PALETTE[0], vec![(4.0, 0.00012), (8.0, 0.00031), (16.0, 0.00047)])],
            ..LinePlot::default()
        };
        let (_, l) = p.render_with_layout().unwrap();
        let xl: Vec<&str> = l.x_ticks.iter().map(|t| t.label.as_str()).collect();
        assert!(xl.contains(&"4") && xl.contains(&"16"), "{xl:?}");
        assert!(l.axis_titles.1.starts_with("RMSE (×10⁻"), "{}", l.axis_titles.1);
        for t in &l.y_ticks {
            assert!(t.label.len() <= 4, "{}", t.label);
        }
        // Steps are equal.
        let v: Vec<f64> = l.y_ticks.iter().map(|t| t.value).collect();
        for w in v.windows(3) {
            assert!(((w[2] - w[1]) - (w[1] - w[0])).abs() < 1e-12);
        }
    }

    #[test]
    fn log_axes_label_decades_plain_or_as_powers() {
        assert_eq!(decade_label(3, true), "1000");
        assert_eq!(decade_label(-2, true), "0.01");
        assert_eq!(decade_label(-5, false), "10⁻⁵");
        assert_eq!(superscript(12), "¹²");
        let p = LinePlot {
            y: Axis::log10("error", ""),
            series: vec![Series::new("", PALETTE[0], vec![(0.0, 1e-7), (1.0, 1e-2)])],
            ..LinePlot::default()
        };
        let (_, l) = p.render_with_layout().unwrap();
        assert!(l.y_ticks.iter().filter(|t| t.major).all(|t| t.label.starts_with("10")), "{:?}", l.y_ticks);
        assert!(l.legend.is_none());
        // Less than two decades: 1-2-5 ticks.
        let p = LinePlot {
            y: Axis::log10("t", "s"),
            series: vec![Series::new("", PALETTE[0], vec![(0.0, 1.5), (1.0, 6.0)])],
            ..LinePlot::default()
        };
        let (_, l) = p.render_with_layout().unwrap();
        let lab: Vec<&str> = l.y_ticks.iter().map(|t| t.label.as_str()).collect();
        assert_eq!(lab, vec!["2", "5"]);
    }

    #[test]
    fn overlapping_explicit_labels_are_thinned() {
        let ticks: Vec<(f64, String)> = (0..40).map(|i| (f64::from(i), format!("label {i}"))).collect();
        let p = LinePlot {
            x: Axis::linear("x", "").with_ticks(Ticks::Explicit(ticks)),
            series: vec![Series::new("a", PALETTE[0], vec![(0.0, 0.0), (39.0, 1.0)])],
            ..LinePlot::default()
        };
        let (_, l) = p.render_with_layout().unwrap();
        let shown: Vec<PixelRect> = l.x_ticks.iter().filter_map(|t| t.label_box).collect();
        assert!(shown.len() > 2 && shown.len() < 40);
        for w in shown.windows(2) {
            assert!(!w[0].overlaps(&w[1]));
        }
    }

    #[test]
    fn bad_inputs_are_clear_errors() {
        let mut p = sample_plot();
        p.series[0].points[1].1 = f64::NAN;
        assert!(matches!(p.render(), Err(PlotError::NonFinite { index: 1, .. })));
        let mut p = sample_plot();
        p.series[2].points[0].1 = 0.0;
        let e = p.render().unwrap_err();
        assert!(e.to_string().contains("unshadowed") && e.to_string().contains("log axis"), "{e}");
        let p = LinePlot { size: (120, 80), ..sample_plot() };
        assert!(matches!(p.render(), Err(PlotError::TooSmall { .. }) | Err(PlotError::TextTooWide { .. })));
        let p = LinePlot { y: Axis::log10("t", "ms").with_range(0.0, 10.0), ..sample_plot() };
        assert!(matches!(p.render(), Err(PlotError::BadRange { axis: "y", .. })));
        let p = LinePlot { series: vec![], ..sample_plot() };
        assert_eq!(p.render().unwrap_err(), PlotError::NoData);
        let p = LinePlot { title: "a very long title ".repeat(10), ..sample_plot() };
        assert!(matches!(p.render(), Err(PlotError::TextTooWide { what: "title", .. })));
    }

    #[test]
    fn explicit_ranges_clip_the_data_to_the_area() {
        let p = LinePlot {
            x: Axis::linear("x", "").with_range(0.0, 1.0),
            y: Axis::linear("y", "").with_range(0.0, 1.0),
            series: vec![Series::new("a", PALETTE[1], vec![(-1.0, 0.5), (2.0, 0.5)])],
            ..LinePlot::default()
        };
        let (img, l) = p.render_with_layout().unwrap();
        let y = (l.area.y0 + l.area.y1) / 2;
        // Red inside the area, never left of it.
        assert_eq!(img.get((l.area.x0 + 20) as usize, y as usize), PALETTE[1]);
        for x in 0..l.area.x0 - 1 {
            assert_ne!(img.get(x as usize, y as usize), PALETTE[1]);
        }
    }

    #[test]
    fn clipping_and_dashes() {
        let r = (0.0, 0.0, 10.0, 10.0);
        assert_eq!(clip_segment((-5.0, 5.0), (15.0, 5.0), r), Some(((0.0, 5.0), (10.0, 5.0))));
        assert_eq!(clip_segment((-5.0, -5.0), (-1.0, 20.0), r), None);
        assert_eq!(clip_segment((2.0, 2.0), (3.0, 3.0), r), Some(((2.0, 2.0), (3.0, 3.0))));
        let d = stroke_pieces(&[(0.0, 0.0), (22.0, 0.0)], LineStyle::Dashed);
        // on 6, off 3: [0,6], [9,15], [18,22].
        assert_eq!(d[0], vec![(0.0, 0.0), (6.0, 0.0)]);
        assert_eq!(d[1], vec![(9.0, 0.0), (15.0, 0.0)]);
        assert_eq!(d[2], vec![(18.0, 0.0), (22.0, 0.0)]);
        assert_eq!(d.len(), 3);
    }

    #[test]
    fn stacking_and_rows() {
        let a = Rgb8Image::filled(3, 2, [1; 3]);
        let b = Rgb8Image::filled(2, 4, [2; 3]);
        let h = hstack(&[a.clone(), b.clone()], 1, [9; 3]).unwrap();
        assert_eq!((h.width, h.height), (6, 4));
        assert_eq!(h.get(0, 0), [1; 3]);
        assert_eq!(h.get(3, 0), [9; 3]);
        assert_eq!(h.get(4, 3), [2; 3]);
        assert_eq!(h.get(0, 3), [9; 3]);
        let v = vstack(&[a, b], 0, [9; 3]).unwrap();
        assert_eq!((v.width, v.height), (3, 6));
        assert_eq!(v.get(0, 2), [2; 3]);
        assert_eq!(v.get(2, 2), [9; 3]);
        assert_eq!(hstack(&[], 0, WHITE).unwrap_err(), PlotError::NoImages);
        let row = render_row(&[sample_plot(), sample_plot()], 12).unwrap();
        assert_eq!((row.width, row.height), (2 * 480 + 12, 340));
    }

    #[test]
    fn polar_plot_places_rim_labels_and_rings() {
        let lobe: Vec<(f64, f64)> = (0..=180)
            .map(|k| {
                let a = -std::f64::consts::FRAC_PI_2 + std::f64::consts::PI * f64::from(k) / 180.0;
                (a, 0.8 * a.cos() + 0.5 * (-(a + 0.5).powi(2) * 20.0).exp())
            })
            .collect();
        let p = PolarPlot {
            title: "θo = 30°".into(),
            radius_label: "f_r·cos θi (sr⁻¹)".into(),
            curves: vec![Series { marker: false, ..Series::new("BRDF", BLACK, lobe) }],
            rays: vec![Ray { name: "view ωo".into(), angle: 30f64.to_radians(), colour: PALETTE[0] }],
            r_max: None,
            legend: true,
            size: (360, 300),
        };
        let (img, l) = p.render_with_layout().unwrap();
        assert!(l.r_max >= 0.8 + 0.5 * (-(0.5f64).powi(2) * 20.0).exp() - 1e-9);
        assert_eq!(l.angles.len(), 7);
        for (a, b) in &l.angles {
            assert!(b.inside(360, 300), "{a}: {b:?}");
            assert!(ink_in(&img, b) > 5);
        }
        let shown: Vec<&PixelRect> = l.rings.iter().filter_map(|r| r.1.as_ref()).collect();
        assert!(!shown.is_empty());
        for b in shown {
            assert!(ink_in(&img, b) > 3);
            assert!(b.y0 as f64 >= l.centre.1);
        }
        // The curve passes through r(0) = 0.8 + ε straight up.
        let r0 = 0.8 + 0.5 * (-(0.5f64).powi(2) * 20.0).exp();
        let y = (l.centre.1 - r0 * l.radius_px / l.r_max).round() as usize;
        let hit = (y.saturating_sub(2)..=y + 2).any(|yy| img.get(l.centre.0 as usize, yy) == BLACK);
        assert!(hit);
        assert!(l.legend.is_some_and(|b| b.inside(360, 300)));
    }

    /// Writes sample PNGs to `$POLYLIGHT_PLOT_SAMPLES` (to look at):
    /// `cargo test -p polylight-io --lib plot::tests::write_samples -- --ignored`.
    #[test]
    #[ignore = "writes files for a person to look at"]
    fn write_samples() {
        let Some(dir) = std::env::var_os("POLYLIGHT_PLOT_SAMPLES") else {
            eprintln!("set POLYLIGHT_PLOT_SAMPLES to a directory");
            return;
        };
        let dir = std::path::PathBuf::from(dir);
        let time = sample_plot();
        let rmse = LinePlot {
            title: "error vs SH order".into(),
            x: Axis::linear("SH order n", "").with_ticks_at(&[4.0, 8.0, 16.0]),
            y: Axis::linear("RMSE", ""),
            series: vec![
                Series::new("proposed", PALETTE[1], vec![(4.0, 0.0042), (8.0, 0.0021), (16.0, 0.0012)]),
                Series::new("Wang et al.", PALETTE[0], vec![(4.0, 0.0061), (8.0, 0.0035), (16.0, 0.0019)]),
                Series {
                    line: LineStyle::Dashed,
                    ..Series::new("unshadowed", PALETTE[7], vec![(4.0, 0.031), (8.0, 0.030), (16.0, 0.030)])
                },
            ],
            size: (480, 340),
        };
        polylight_io::image::write_rgb8_png(&dir.join("lineplot_log_y.png"), &time.render().unwrap()).unwrap();
        let small = LinePlot {
            title: "RMSE vs SH order".into(),
            size: (360, 240),
            y: Axis::linear("RMSE", ""),
            series: vec![
                Series::new("proposed", PALETTE[1], vec![(4.0, 0.00042), (8.0, 0.00021), (16.0, 0.00012)]),
                Series::new("Wang et al.", PALETTE[0], vec![(4.0, 0.00061), (8.0, 0.00035), (16.0, 0.00019)]),
            ],
            ..time.clone()
        };
        polylight_io::image::write_rgb8_png(&dir.join("lineplot_small_factor.png"), &small.render().unwrap()).unwrap();
        polylight_io::image::write_rgb8_png(&dir.join("lineplot_row.png"), &render_row(&[time, rmse], 16).unwrap())
            .unwrap();
    }
}
