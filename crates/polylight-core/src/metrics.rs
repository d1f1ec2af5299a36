//! Image comparison metrics over covered pixels, and a false-colour error
//! heatmap.
//!
//! # Definitions
//!
//! Let `P` be the set of pixels covered in **either** image (a pixel one
//! method covers and the other does not is a genuine difference; for images
//! of the same camera and geometry both masks agree), `N = |P|`, and
//! `a_{p,c}`, `b_{p,c}` the test and reference values of channel `c ∈ {R,G,B}`.
//! Sums run over the `3N` values, in linear RGB and again after the tone map
//! (the paper does not say which it used; `docs/method.md` §7.6):
//!
//! * `MSE = Σ (a − b)² / (3N)`, `RMSE = √MSE`;
//! * relative RMSE `= √(Σ (a − b)²) / √(Σ b²)` (= RMSE / RMS of the
//!   reference; scale-invariant, no ε);
//! * max error `= max |a − b|`, with the pixel where it occurs;
//! * `PSNR = 10 log₁₀(peak² / MSE)` dB, with `peak` = the largest reference
//!   value over `P` in linear RGB, and `peak = 1` after the tone map. `+∞`
//!   when the images are equal on `P`.
//!
//! "Tone-mapped" metrics apply [`ToneMap::apply`] (exposure, clamp, sRGB
//! OETF, before 8-bit rounding) to both images first, i.e. they measure the
//! difference the PNGs show. Accumulation is sequential in f64, so the
//! numbers do not depend on threads. NaN pixel values propagate into the
//! results (they indicate a renderer bug and must not be hidden).
//!
//! # Heatmap
//!
//! [`error_heatmap`] maps the per-pixel RMS error over the channels,
//! `e_p = √(Σ_c (a − b)² / 3)`, divided by a scale (default: the largest
//! `e_p`), through Green's (2011) *cubehelix* colour map (start 0.5,
//! rotations −1.5, hue 1, γ 1): black → blue → green → red/pink → white
//! with monotonically increasing perceived brightness, so it stays readable
//! in greyscale. Uncovered pixels are a dark grey checkerboard.

use crate::render::film::Image;
use crate::tonemap::{Rgb8Image, ToneMap};

/// Why two images cannot be compared.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum MetricsError {
    /// Different resolutions.
    #[error("image sizes differ: {a_width}×{a_height} vs {b_width}×{b_height}")]
    SizeMismatch {
        /// Test image width.
        a_width: usize,
        /// Test image height.
        a_height: usize,
        /// Reference width.
        b_width: usize,
        /// Reference height.
        b_height: usize,
    },
    /// No pixel is covered in either image.
    #[error("no covered pixels to compare")]
    NoCoveredPixels,
    /// Buffers disagree with the stated size.
    #[error("inconsistent image buffers: {0}")]
    Inconsistent(String),
}

/// Error statistics in one colour space (module docs give the definitions).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ErrorStats {
    /// Root-mean-square error over covered pixels and channels.
    pub rmse: f64,
    /// `‖a − b‖₂ / ‖b‖₂` over covered pixels and channels.
    pub rel_rmse: f64,
    /// Largest absolute channel difference.
    pub max_error: f64,
    /// Pixel `(x, y)` of [`Self::max_error`].
    pub max_error_at: (usize, usize),
    /// Peak signal-to-noise ratio in dB (`+∞` for equal images).
    pub psnr: f64,
    /// The peak used for [`Self::psnr`].
    pub peak: f64,
}

/// A comparison of a test image against a reference.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Comparison {
    /// Pixels covered in either image.
    pub covered_pixels: usize,
    /// Pixels covered in exactly one of the images.
    pub coverage_mismatches: usize,
    /// Metrics on linear RGB.
    pub linear: ErrorStats,
    /// Metrics after the PNG tone map.
    pub tone_mapped: ErrorStats,
}

fn check_same_size(a: &Image, b: &Image) -> Result<(), MetricsError> {
    for (name, img) in [("test", a), ("reference", b)] {
        let n = img.width * img.height;
        if img.pixels.len() != n || img.alpha.len() != n {
            return Err(MetricsError::Inconsistent(format!(
                "{name} image is {}×{} with {} pixels and {} alpha values",
                img.width,
                img.height,
                img.pixels.len(),
                img.alpha.len()
            )));
        }
    }
    if a.width != b.width || a.height != b.height {
        return Err(MetricsError::SizeMismatch {
            a_width: a.width,
            a_height: a.height,
            b_width: b.width,
            b_height: b.height,
        });
    }
    Ok(())
}

/// Accumulates [`ErrorStats`] over `(pixel index, a, b)` values.
fn stats(
    width: usize,
    covered: &[usize],
    peak_override: Option<f64>,
    value: &dyn Fn(usize) -> ([f64; 3], [f64; 3]),
) -> ErrorStats {
    let (mut se, mut sb) = (0.0f64, 0.0f64);
    let (mut max_error, mut max_at, mut peak) = (0.0f64, 0usize, 0.0f64);
    for &i in covered {
        let (a, b) = value(i);
        for c in 0..3 {
            let d = a[c] - b[c];
            se += d * d;
            sb += b[c] * b[c];
            if d.abs() > max_error {
                max_error = d.abs();
                max_at = i;
            }
            peak = peak.max(b[c]);
        }
    }
    let n = 3.0 * covered.len() as f64;
    let mse = se / n;
    let peak = peak_override.unwrap_or(peak);
    ErrorStats {
        rmse: mse.sqrt(),
        rel_rmse: if se == 0.0 { 0.0 } else { (se / sb).sqrt() },
        max_error,
        max_error_at: (max_at % width, max_at / width),
        psnr: 10.0 * (peak * peak / mse).log10(),
        peak,
    }
}

/// Compares `test` against `reference` over covered pixels (module docs).
///
/// # Errors
/// Different sizes, inconsistent buffers, or no covered pixel.
pub fn compare(test: &Image, reference: &Image, tone: &ToneMap) -> Result<Comparison, MetricsError> {
    check_same_size(test, reference)?;
    let covered: Vec<usize> = (0..test.pixels.len()).filter(|&i| test.covered(i) || reference.covered(i)).collect();
    if covered.is_empty() {
        return Err(MetricsError::NoCoveredPixels);
    }
    let coverage_mismatches = (0..test.pixels.len()).filter(|&i| test.covered(i) != reference.covered(i)).count();
    let lin = |i: usize| (test.pixels[i].map(f64::from), reference.pixels[i].map(f64::from));
    let tm = |i: usize| {
        (test.pixels[i].map(|v| tone.apply(f64::from(v))), reference.pixels[i].map(|v| tone.apply(f64::from(v))))
    };
    Ok(Comparison {
        covered_pixels: covered.len(),
        coverage_mismatches,
        linear: stats(test.width, &covered, None, &lin),
        tone_mapped: stats(test.width, &covered, Some(1.0), &tm),
    })
}

/// Green's cubehelix colour map (D. A. Green 2011, "A colour scheme for the
/// display of astronomical intensity images", Bull. Astr. Soc. India 39,
/// 289, eq. 2) with start 0.5, rotations −1.5, hue 1, γ 1, for `λ ∈ [0, 1]`
/// (clamped): black at 0, white at 1. Returns linear-in-display RGB in `[0, 1]`.
#[must_use]
pub fn cubehelix(lambda: f64) -> [f64; 3] {
    const START: f64 = 0.5;
    const ROTATIONS: f64 = -1.5;
    const HUE: f64 = 1.0;
    let l = if lambda.is_nan() { 0.0 } else { lambda.clamp(0.0, 1.0) };
    let phi = 2.0 * std::f64::consts::PI * (START / 3.0 + ROTATIONS * l);
    let amp = HUE * l * (1.0 - l) / 2.0;
    let (s, c) = phi.sin_cos();
    [l + amp * (-0.148_61 * c + 1.782_77 * s), l + amp * (-0.292_27 * c - 0.906_49 * s), l + amp * (1.972_94 * c)]
        .map(|v| v.clamp(0.0, 1.0))
}

/// Side of a square of the checkerboard marking uncovered pixels.
pub const HEATMAP_CHECKER: usize = 8;

/// A false-colour map of the per-pixel error (module docs). `scale` is the
/// error shown as white (`None`: the largest per-pixel error, or 1 if the
/// images are equal). Returns the image and the scale used.
///
/// # Errors
/// As [`compare`] (size mismatch, inconsistent buffers).
pub fn error_heatmap(test: &Image, reference: &Image, scale: Option<f64>) -> Result<(Rgb8Image, f64), MetricsError> {
    check_same_size(test, reference)?;
    let n = test.pixels.len();
    let err: Vec<Option<f64>> = (0..n)
        .map(|i| {
            (test.covered(i) || reference.covered(i)).then(|| {
                let s: f64 = (0..3)
                    .map(|c| {
                        let d = f64::from(test.pixels[i][c]) - f64::from(reference.pixels[i][c]);
                        d * d
                    })
                    .sum();
                (s / 3.0).sqrt()
            })
        })
        .collect();
    let scale = scale.unwrap_or_else(|| {
        let m = err.iter().flatten().copied().fold(0.0, f64::max);
        if m > 0.0 { m } else { 1.0 }
    });
    let mut out = Rgb8Image::filled(test.width, test.height, [0; 3]);
    for y in 0..test.height {
        for x in 0..test.width {
            let i = y * test.width + x;
            let c = match err[i] {
                Some(e) => cubehelix(e / scale).map(|v| (v * 255.0).round() as u8),
                None => {
                    let g = if (x / HEATMAP_CHECKER + y / HEATMAP_CHECKER).is_multiple_of(2) { 40 } else { 64 };
                    [g; 3]
                }
            };
            out.put(x, y, c);
        }
    }
    Ok((out, scale))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn constant(w: usize, h: usize, v: [f32; 3]) -> Image {
        let mut img = Image::new(w, h);
        img.pixels.fill(v);
        img.alpha.fill(1.0);
        img
    }

    #[test]
    fn constant_offset_has_closed_form_metrics() {
        // b = 0.5 everywhere, a = b + δ: RMSE = max = δ, rel = δ/0.5,
        // PSNR = 10 log10(0.5²/δ²).
        let d = 0.125f32; // exact in binary
        let b = constant(8, 5, [0.5; 3]);
        let a = constant(8, 5, [0.5 + d; 3]);
        let c = compare(&a, &b, &ToneMap::default()).unwrap();
        let d = f64::from(d);
        assert_eq!(c.covered_pixels, 40);
        assert!((c.linear.rmse - d).abs() < 1e-15);
        assert!((c.linear.max_error - d).abs() < 1e-15);
        assert!((c.linear.rel_rmse - d / 0.5).abs() < 1e-15);
        assert!((c.linear.psnr - 10.0 * (0.25 / (d * d)).log10()).abs() < 1e-12);
        // Tone-mapped: every value maps the same way.
        let t = ToneMap::default();
        let dt = t.apply(0.625) - t.apply(0.5);
        assert!((c.tone_mapped.rmse - dt).abs() < 1e-12);
        assert!((c.tone_mapped.psnr - 10.0 * (1.0 / (dt * dt)).log10()).abs() < 1e-9);
    }

    #[test]
    fn sparse_errors_scale_with_the_square_root_of_their_fraction() {
        // k of N pixels differ by δ in one channel: RMSE = δ √(k / 3N).
        let b = constant(10, 10, [0.25; 3]);
        let mut a = b.clone();
        let idx = [3, 17, 42, 99, 0];
        for &i in &idx {
            a.pixels[i][1] += 0.5;
        }
        let c = compare(&a, &b, &ToneMap::default()).unwrap();
        let expect = 0.5 * (idx.len() as f64 / 300.0).sqrt();
        assert!((c.linear.rmse - expect).abs() < 1e-12);
        assert_eq!(c.linear.max_error, 0.5);
        // Relative: ‖a−b‖ = 0.5√5, ‖b‖ = 0.25·√300.
        assert!((c.linear.rel_rmse - 0.5 * 5f64.sqrt() / (0.25 * 300f64.sqrt())).abs() < 1e-12);
        assert!(idx.contains(&(c.linear.max_error_at.1 * 10 + c.linear.max_error_at.0)));
    }

    #[test]
    fn uncovered_pixels_are_ignored_and_coverage_union_is_used() {
        let b = constant(4, 4, [1.0; 3]);
        let mut a = b.clone();
        let mut b2 = b.clone();
        // Garbage where neither is covered.
        a.alpha[5] = 0.0;
        b2.alpha[5] = 0.0;
        a.pixels[5] = [1e9; 3];
        let c = compare(&a, &b2, &ToneMap::default()).unwrap();
        assert_eq!(c.covered_pixels, 15);
        assert_eq!(c.linear.rmse, 0.0);
        assert_eq!(c.linear.psnr, f64::INFINITY);
        // Covered in one only: counted, and reported as a mismatch.
        let c = compare(&a, &b, &ToneMap::default()).unwrap();
        assert_eq!((c.covered_pixels, c.coverage_mismatches), (16, 1));
        assert!(c.linear.max_error > 1e8);
        assert_eq!(c.linear.max_error_at, (1, 1));
    }

    #[test]
    fn invariants_symmetry_and_scaling() {
        let mut a = Image::new(7, 3);
        let mut b = Image::new(7, 3);
        for i in 0..21 {
            let f = i as f32;
            a.pixels[i] = [0.1 * f, 0.02 * f * f, 1.0 / (1.0 + f)];
            b.pixels[i] = [0.11 * f, 0.019 * f * f, 1.1 / (1.0 + f)];
            a.alpha[i] = f32::from(u8::from(i % 4 != 1));
            b.alpha[i] = f32::from(u8::from(i % 4 != 1));
        }
        let t = ToneMap::default();
        let ab = compare(&a, &b, &t).unwrap();
        let ba = compare(&b, &a, &t).unwrap();
        assert!((ab.linear.rmse - ba.linear.rmse).abs() < 1e-15);
        assert_eq!(ab.linear.max_error, ba.linear.max_error);
        // Scaling both by 4 (exact in binary): RMSE ×4, relative RMSE and PSNR unchanged.
        let scale = |img: &Image| {
            let mut s = img.clone();
            s.pixels.iter_mut().for_each(|p| *p = p.map(|v| v * 4.0));
            s
        };
        let s = compare(&scale(&a), &scale(&b), &t).unwrap();
        assert!((s.linear.rmse - 4.0 * ab.linear.rmse).abs() < 1e-12);
        assert!((s.linear.rel_rmse - ab.linear.rel_rmse).abs() < 1e-14);
        assert!((s.linear.psnr - ab.linear.psnr).abs() < 1e-10);
        // Exposure −2 stops on the scaled images equals the originals' tone map.
        let s = compare(&scale(&a), &scale(&b), &ToneMap { exposure: -2.0 }).unwrap();
        assert!((s.tone_mapped.rmse - ab.tone_mapped.rmse).abs() < 1e-15);
    }

    #[test]
    fn tone_mapped_metrics_use_the_png_transform() {
        // Both values in the linear segment of the OETF: difference 12.92 · Δ.
        let a = constant(2, 2, [0.001; 3]);
        let b = constant(2, 2, [0.002; 3]);
        let c = compare(&a, &b, &ToneMap::default()).unwrap();
        let expect = 12.92 * (f64::from(0.002f32) - f64::from(0.001f32));
        assert!((c.tone_mapped.rmse - expect).abs() < 1e-15);
        // Above 1 everything clamps to white: no tone-mapped difference.
        let c = compare(&constant(2, 2, [3.0; 3]), &constant(2, 2, [9.0; 3]), &ToneMap::default()).unwrap();
        assert_eq!(c.tone_mapped.rmse, 0.0);
        assert_eq!(c.linear.rmse, 6.0);
    }

    #[test]
    fn errors_for_mismatched_sizes_and_empty_coverage() {
        let t = ToneMap::default();
        let e = compare(&Image::new(3, 2), &Image::new(2, 3), &t).unwrap_err();
        assert!(matches!(e, MetricsError::SizeMismatch { .. }));
        assert!(e.to_string().contains("3×2 vs 2×3"));
        assert_eq!(compare(&Image::new(3, 2), &Image::new(3, 2), &t).unwrap_err(), MetricsError::NoCoveredPixels);
        let mut bad = Image::new(3, 2);
        bad.pixels.pop();
        assert!(matches!(compare(&bad, &Image::new(3, 2), &t), Err(MetricsError::Inconsistent(_))));
        assert!(error_heatmap(&Image::new(1, 2), &Image::new(2, 1), None).is_err());
    }

    #[test]
    fn cubehelix_runs_black_to_white_with_increasing_luminance() {
        assert_eq!(cubehelix(0.0), [0.0; 3]);
        let w = cubehelix(1.0);
        assert!(w.iter().all(|&v| (v - 1.0).abs() < 1e-12));
        // Green's construction keeps the Rec.601 luma (0.30, 0.59, 0.11)
        // equal to λ wherever no channel clips.
        let mut prev = -1.0;
        for i in 0..=200 {
            let l = f64::from(i) / 200.0;
            let c = cubehelix(l);
            let y = 0.30 * c[0] + 0.59 * c[1] + 0.11 * c[2];
            assert!(y >= prev - 1e-3, "luma not monotone at {l}");
            prev = y;
            if c.iter().all(|&v| v > 0.0 && v < 1.0) {
                assert!((y - l).abs() < 2e-3, "λ = {l}: luma {y}");
            }
        }
    }

    #[test]
    fn heatmap_marks_errors_and_uncovered_pixels() {
        let b = constant(16, 16, [0.5; 3]);
        let mut a = b.clone();
        a.pixels[b.index(3, 4)] = [1.5, 0.5, 0.5]; // e = 1/√3, the maximum
        a.pixels[b.index(5, 4)] = [1.0, 0.5, 0.5]; // e = 0.5/√3, half of it
        a.alpha[b.index(15, 15)] = 0.0;
        let mut b2 = b.clone();
        b2.alpha[b.index(15, 15)] = 0.0;
        let (h, scale) = error_heatmap(&a, &b2, None).unwrap();
        assert!((scale - 1.0 / 3f64.sqrt()).abs() < 1e-7);
        assert_eq!(h.get(3, 4), [255; 3]);
        assert_eq!(h.get(0, 0), [0; 3]);
        let half = cubehelix(0.5).map(|v| (v * 255.0).round() as u8);
        let got = h.get(5, 4);
        for c in 0..3 {
            assert!((i32::from(got[c]) - i32::from(half[c])).abs() <= 1, "{got:?} vs {half:?}");
        }
        assert_eq!(h.get(15, 15), [40; 3]);
        // An explicit scale saturates larger errors.
        let (h, s) = error_heatmap(&a, &b2, Some(0.1)).unwrap();
        assert_eq!((s, h.get(5, 4)), (0.1, [255; 3]));
    }
}
