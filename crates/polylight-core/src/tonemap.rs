//! The display transform used for every PNG polylight writes, and the 8-bit
//! RGB image type that PNG output, heatmaps and figures share.
//!
//! # Tone map (exact definition)
//!
//! For each linear RGB channel value `x` and exposure `e` (in stops):
//!
//! 1. scale: `y = 2^e · x` (`e = 0` by default, i.e. `y = x`);
//! 2. clamp: `y ← clamp(y, 0, 1)`; NaN becomes 0;
//! 3. sRGB OETF (IEC 61966-2-1): `v = 12.92 y` for `y ≤ 0.0031308`, else
//!    `v = 1.055 y^(1/2.4) − 0.055`;
//! 4. for 8-bit output: `round(255 v)`.
//!
//! No filmic curve and no per-image normalisation: the same linear value
//! always gives the same PNG value, so PNGs of different methods are
//! comparable, and "tone-mapped" metrics ([`crate::metrics`]) use steps 1–3.

use crate::render::film::Image;

/// Linear values at or below this use the linear segment of the sRGB OETF
/// (IEC 61966-2-1).
pub const SRGB_LINEAR_THRESHOLD: f64 = 0.003_130_8;

/// The display transform: an exposure scale, then clamp and sRGB OETF.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ToneMap {
    /// Exposure in stops: linear values are multiplied by `2^exposure`.
    pub exposure: f64,
}

impl Default for ToneMap {
    fn default() -> Self {
        Self { exposure: 0.0 }
    }
}

/// The sRGB OETF (encoding curve) on `[0, 1]`; inputs are clamped, NaN → 0.
#[must_use]
pub fn srgb_oetf(y: f64) -> f64 {
    let y = if y.is_nan() { 0.0 } else { y.clamp(0.0, 1.0) };
    if y <= SRGB_LINEAR_THRESHOLD { 12.92 * y } else { 1.055 * y.powf(1.0 / 2.4) - 0.055 }
}

/// Inverse of [`srgb_oetf`] on `[0, 1]` (for tests and for reading PNGs back
/// as linear values).
#[must_use]
pub fn srgb_eotf(v: f64) -> f64 {
    let v = if v.is_nan() { 0.0 } else { v.clamp(0.0, 1.0) };
    if v <= 12.92 * SRGB_LINEAR_THRESHOLD { v / 12.92 } else { ((v + 0.055) / 1.055).powf(2.4) }
}

impl ToneMap {
    /// Steps 1–3 of the module docs: a linear value to a display value in `[0, 1]`.
    #[must_use]
    pub fn apply(&self, x: f64) -> f64 {
        srgb_oetf(x * self.exposure.exp2())
    }

    /// Steps 1–4: a linear value to an 8-bit display value.
    #[must_use]
    pub fn apply_u8(&self, x: f64) -> u8 {
        (self.apply(x) * 255.0).round() as u8
    }

    /// The whole image as 8-bit sRGB (uncovered pixels are black background,
    /// which they are anyway).
    #[must_use]
    pub fn to_rgb8(&self, img: &Image) -> Rgb8Image {
        Rgb8Image {
            width: img.width,
            height: img.height,
            pixels: img.pixels.iter().map(|p| p.map(|c| self.apply_u8(f64::from(c)))).collect(),
        }
    }
}

/// An 8-bit RGB image ready for PNG output. Row-major, row 0 at the top.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Rgb8Image {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// `width · height` RGB triples.
    pub pixels: Vec<[u8; 3]>,
}

impl Rgb8Image {
    /// A `width × height` image filled with `colour`.
    #[must_use]
    pub fn filled(width: usize, height: usize, colour: [u8; 3]) -> Self {
        Self { width, height, pixels: vec![colour; width * height] }
    }

    /// Pixel `(x, y)`.
    ///
    /// # Panics
    /// If `(x, y)` is outside the image.
    #[must_use]
    pub fn get(&self, x: usize, y: usize) -> [u8; 3] {
        assert!(x < self.width && y < self.height, "pixel ({x}, {y}) outside {}×{}", self.width, self.height);
        self.pixels[y * self.width + x]
    }

    /// Sets pixel `(x, y)`; ignores positions outside the image (convenient
    /// for drawing clipped shapes and text).
    pub fn put(&mut self, x: usize, y: usize, c: [u8; 3]) {
        if x < self.width && y < self.height {
            self.pixels[y * self.width + x] = c;
        }
    }

    /// The interleaved bytes `R G B R G B …` (PNG row order).
    #[must_use]
    pub fn as_bytes(&self) -> Vec<u8> {
        self.pixels.iter().flatten().copied().collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn oetf_matches_the_standard_at_known_points() {
        // Both segments meet at the threshold (continuity of the standard to
        // ~1e-7, IEC 61966-2-1), 0 → 0, 1 → 1, and 0.18 (mid grey) → 0.4614
        // (118/255 after rounding), the usual published value.
        let lo = 12.92 * SRGB_LINEAR_THRESHOLD;
        let hi = 1.055 * SRGB_LINEAR_THRESHOLD.powf(1.0 / 2.4) - 0.055;
        assert!((lo - hi).abs() < 1e-6);
        assert_eq!(srgb_oetf(0.0), 0.0);
        assert!((srgb_oetf(1.0) - 1.0).abs() < 1e-15);
        assert!((srgb_oetf(0.18) - 0.4614).abs() < 1e-4);
        assert_eq!(ToneMap::default().apply_u8(0.18), 118);
    }

    #[test]
    fn eotf_inverts_oetf_and_clamping_and_nan() {
        for i in 0..=1000 {
            let y = f64::from(i) / 1000.0;
            assert!((srgb_eotf(srgb_oetf(y)) - y).abs() < 1e-12, "{y}");
        }
        assert_eq!(srgb_oetf(-3.0), 0.0);
        assert!((srgb_oetf(7.0) - 1.0).abs() < 1e-15);
        assert_eq!(srgb_oetf(f64::NAN), 0.0);
        assert_eq!(ToneMap::default().apply_u8(f64::INFINITY), 255);
    }

    #[test]
    fn exposure_is_a_power_of_two_scale() {
        let t = ToneMap { exposure: 2.0 };
        assert_eq!(t.apply(0.05), srgb_oetf(0.2));
        let t = ToneMap { exposure: -1.0 };
        assert_eq!(t.apply(0.5), srgb_oetf(0.25));
    }

    #[test]
    fn oetf_is_monotone() {
        let mut prev = -1.0;
        for i in 0..=10_000 {
            let v = srgb_oetf(f64::from(i) / 10_000.0);
            assert!(v > prev);
            prev = v;
        }
    }
}
