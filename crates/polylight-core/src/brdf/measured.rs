//! Tabulated MERL BRDFs (`docs/method.md` §8; Matusik et al. 2003, reference
//! reader `BRDFRead.cpp`).
//!
//! The table holds `90 × 90 × 180` samples per channel over the Rusinkiewicz
//! half/difference angles `(θh, θd, φd)`: θh sample `i` at `(i/90)² · 90°`,
//! θd sample `j` at `j°`, φd sample `k` at `k°` (φd ∈ [0°, 180°), reciprocity
//! folds φd + 180° onto φd). Values are stored as in the file (unscaled); the
//! channel scales `1/1500, 1.15/1500, 1.66/1500` are applied at lookup and
//! negative entries (invalid, below the horizon) read as 0.
//!
//! Lookup ([`MerlLookup`]) is chosen once per table and used by every
//! evaluation (SH projection, Monte Carlo reference, plots):
//! * `Nearest` — exactly the reference reader: nearest-lower sample in the
//!   (non-linear) index space.
//! * `Trilinear` — linear interpolation in the continuous index space
//!   `(90·√(θh/(π/2)), θd·180/π, φd·180/π)` with φd wrapping modulo 180;
//!   clamped at the last θh/θd sample. It departs from the reference reader.

use super::{Brdf, Rgb};
use glam::DVec3;
use rayon::prelude::*;
use std::f64::consts::{FRAC_PI_2, PI};

/// Table dimensions `(θh, θd, φd)` as in the file header.
pub const MERL_DIMS: [usize; 3] = [90, 90, 180];

/// Samples per channel, `90 · 90 · 180 = 1,458,000`.
pub const MERL_SAMPLES: usize = MERL_DIMS[0] * MERL_DIMS[1] * MERL_DIMS[2];

/// Channel scale factors of the MERL format (R, G, B).
pub const MERL_SCALE: Rgb = [1.0 / 1500.0, 1.15 / 1500.0, 1.66 / 1500.0];

/// How a [`MerlTable`] is evaluated between samples.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum MerlLookup {
    /// Nearest-lower sample, exactly as the MERL reference reader.
    #[default]
    Nearest,
    /// Trilinear interpolation in index space (smoother; not the reference reader).
    Trilinear,
}

impl MerlLookup {
    /// Every lookup.
    pub const ALL: [Self; 2] = [Self::Nearest, Self::Trilinear];

    /// A stable name (`"nearest"` / `"trilinear"`) for files and cache keys.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            MerlLookup::Nearest => "nearest",
            MerlLookup::Trilinear => "trilinear",
        }
    }
}

/// An unknown lookup name.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown MERL lookup `{0}` (expected nearest or trilinear)")]
pub struct UnknownLookup(pub String);

impl std::str::FromStr for MerlLookup {
    type Err = UnknownLookup;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::ALL.into_iter().find(|m| m.name() == s).ok_or_else(|| UnknownLookup(s.to_string()))
    }
}

/// Why raw data cannot form a [`MerlTable`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MerlTableError {
    /// Not `3 · 1,458,000` values.
    #[error("expected {expected} values (3 channels × 90·90·180), got {found}")]
    Length {
        /// Required count.
        expected: usize,
        /// Given count.
        found: usize,
    },
    /// A NaN or infinite value.
    #[error("non-finite value {value} in channel {channel} at sample {index}")]
    NonFinite {
        /// 0 = R, 1 = G, 2 = B.
        channel: usize,
        /// Sample index within the channel block.
        index: usize,
        /// The value.
        value: f64,
    },
}

/// Rusinkiewicz half/difference angles `(θh, θd, φd)` of a direction pair in
/// the local frame, exactly as `std_coords_to_half_diff_coords` of the
/// reference reader (`docs/method.md` §8.3): `h = normalize(wi + wo)`, and the difference vector
/// is `wi` rotated by `−φh` about z, then by `−θh` about y. φd ∈ (−π, π].
#[must_use]
pub fn half_diff_angles(wi: DVec3, wo: DVec3) -> (f64, f64, f64) {
    let h = (wi + wo).normalize();
    let theta_h = h.z.clamp(-1.0, 1.0).acos();
    let phi_h = h.y.atan2(h.x);
    // Rotation about z by −φh.
    let (s, c) = (-phi_h).sin_cos();
    let v = DVec3::new(wi.x * c - wi.y * s, wi.x * s + wi.y * c, wi.z);
    // Rotation about y by −θh (Rodrigues with k = (0,1,0): k × v = (z, 0, −x)).
    let (s, c) = (-theta_h).sin_cos();
    let d = DVec3::new(v.x * c + v.z * s, v.y, v.z * c - v.x * s);
    let theta_d = d.z.clamp(-1.0, 1.0).acos();
    let phi_d = d.y.atan2(d.x);
    (theta_h, theta_d, phi_d)
}

/// Inverse of [`half_diff_angles`] with φh = 0: `(wi, wo)` for given
/// `(θh, θd, φd)`. Directions may lie below the horizon.
#[must_use]
pub fn half_diff_to_directions(theta_h: f64, theta_d: f64, phi_d: f64) -> (DVec3, DVec3) {
    let (sd, cd) = theta_d.sin_cos();
    let d = DVec3::new(sd * phi_d.cos(), sd * phi_d.sin(), cd);
    let (s, c) = theta_h.sin_cos();
    // Rotation about y by +θh.
    let wi = DVec3::new(d.x * c + d.z * s, d.y, d.z * c - d.x * s);
    let h = DVec3::new(s, 0.0, c);
    let wo = 2.0 * wi.dot(h) * h - wi;
    (wi, wo)
}

/// Continuous θh index `90·√(θh/(π/2))` (sample `i` sits at `i`).
#[inline]
fn theta_h_coord(theta_h: f64) -> f64 {
    if theta_h <= 0.0 {
        return 0.0;
    }
    (theta_h / FRAC_PI_2 * MERL_DIMS[0] as f64 * MERL_DIMS[0] as f64).sqrt()
}

/// Continuous θd index (`θd / (π/2) · 90`).
#[inline]
fn theta_d_coord(theta_d: f64) -> f64 {
    theta_d / FRAC_PI_2 * MERL_DIMS[1] as f64
}

/// Continuous φd index after the reciprocity fold (`φd < 0 → φd + π`).
#[inline]
fn phi_d_coord(mut phi_d: f64) -> f64 {
    if phi_d < 0.0 {
        phi_d += PI;
    }
    phi_d / PI * MERL_DIMS[2] as f64
}

#[inline]
fn clamp_index(x: f64, n: usize) -> usize {
    // `as usize` saturates negatives and NaN to 0.
    (x.floor().max(0.0) as usize).min(n - 1)
}

/// The flat index of sample `(i, j, k)` within a channel block.
#[inline]
#[must_use]
fn flat(i: usize, j: usize, k: usize) -> usize {
    k + j * MERL_DIMS[2] + i * MERL_DIMS[2] * MERL_DIMS[1]
}

/// A MERL BRDF table in memory (see the module docs).
#[derive(Debug, Clone)]
pub struct MerlTable {
    /// R, G, B blocks of unscaled values, as in the file.
    raw: Vec<f64>,
    lookup: MerlLookup,
    label: String,
    invalid: [usize; 3],
}

impl MerlTable {
    /// A table from the `3 · 1,458,000` unscaled values of a file body (R, G,
    /// B blocks). `label` names the source (used by [`Brdf::describe`]).
    ///
    /// # Errors
    /// Wrong length or a non-finite value.
    pub fn from_raw(raw: Vec<f64>, lookup: MerlLookup, label: impl Into<String>) -> Result<Self, MerlTableError> {
        if raw.len() != 3 * MERL_SAMPLES {
            return Err(MerlTableError::Length { expected: 3 * MERL_SAMPLES, found: raw.len() });
        }
        let mut invalid = [0; 3];
        for (idx, &v) in raw.iter().enumerate() {
            if !v.is_finite() {
                return Err(MerlTableError::NonFinite {
                    channel: idx / MERL_SAMPLES,
                    index: idx % MERL_SAMPLES,
                    value: v,
                });
            }
            if v < 0.0 {
                invalid[idx / MERL_SAMPLES] += 1;
            }
        }
        Ok(Self { raw, lookup, label: label.into(), invalid })
    }

    /// Tabulates any BRDF at the MERL sample positions (φh = 0; entries with a
    /// direction below the horizon are written as `−1`, invalid, as in the
    /// measured files). Parallel over θh rows; deterministic.
    #[must_use]
    pub fn tabulate(brdf: &dyn Brdf, lookup: MerlLookup) -> Self {
        let row = MERL_DIMS[1] * MERL_DIMS[2];
        let mut rgb = vec![[0.0f64; 3]; MERL_SAMPLES];
        rgb.par_chunks_mut(row).enumerate().for_each(|(i, out)| {
            for j in 0..MERL_DIMS[1] {
                for k in 0..MERL_DIMS[2] {
                    let (th, td, pd) = Self::sample_angles(i, j, k);
                    let (wi, wo) = half_diff_to_directions(th, td, pd);
                    out[j * MERL_DIMS[2] + k] = if wi.z <= 0.0 || wo.z <= 0.0 {
                        [-1.0; 3]
                    } else {
                        let f = brdf.eval(wo, wi);
                        [0, 1, 2].map(|c| f[c] / MERL_SCALE[c])
                    };
                }
            }
        });
        let mut raw = vec![0.0; 3 * MERL_SAMPLES];
        for (s, v) in rgb.iter().enumerate() {
            for c in 0..3 {
                raw[c * MERL_SAMPLES + s] = v[c];
            }
        }
        Self::from_raw(raw, lookup, format!("tabulated {}", brdf.describe())).expect("finite analytic BRDF values")
    }

    /// The angles `(θh, θd, φd)` of sample `(i, j, k)`.
    #[must_use]
    pub fn sample_angles(i: usize, j: usize, k: usize) -> (f64, f64, f64) {
        let u = i as f64 / MERL_DIMS[0] as f64;
        (u * u * FRAC_PI_2, j as f64 / MERL_DIMS[1] as f64 * FRAC_PI_2, k as f64 / MERL_DIMS[2] as f64 * PI)
    }

    /// The unscaled values, R, G, B blocks (file order).
    #[must_use]
    pub fn raw(&self) -> &[f64] {
        &self.raw
    }

    /// The lookup mode every evaluation uses.
    #[must_use]
    pub fn lookup(&self) -> MerlLookup {
        self.lookup
    }

    /// The same table with another lookup mode.
    #[must_use]
    pub fn with_lookup(mut self, lookup: MerlLookup) -> Self {
        self.lookup = lookup;
        self
    }

    /// Source label given at construction.
    #[must_use]
    pub fn label(&self) -> &str {
        &self.label
    }

    /// Number of negative (invalid) entries per channel.
    #[must_use]
    pub fn invalid_counts(&self) -> [usize; 3] {
        self.invalid
    }

    /// Scaled value of sample `(i, j, k)`, negatives read as 0.
    #[must_use]
    pub fn sample(&self, i: usize, j: usize, k: usize) -> Rgb {
        let s = flat(i, j, k);
        [0, 1, 2].map(|c| (self.raw[c * MERL_SAMPLES + s] * MERL_SCALE[c]).max(0.0))
    }

    /// Evaluation from half/difference angles (φd unfolded, any sign).
    #[must_use]
    pub fn eval_half_diff(&self, theta_h: f64, theta_d: f64, phi_d: f64) -> Rgb {
        let u = theta_h_coord(theta_h);
        let v = theta_d_coord(theta_d);
        let w = phi_d_coord(phi_d);
        match self.lookup {
            MerlLookup::Nearest => {
                self.sample(clamp_index(u, MERL_DIMS[0]), clamp_index(v, MERL_DIMS[1]), clamp_index(w, MERL_DIMS[2]))
            }
            MerlLookup::Trilinear => {
                let (i0, fu) = lerp_cell(u, MERL_DIMS[0]);
                let (j0, fv) = lerp_cell(v, MERL_DIMS[1]);
                let w = w.rem_euclid(MERL_DIMS[2] as f64);
                let k0 = (w.floor() as usize).min(MERL_DIMS[2] - 1);
                let fw = w - k0 as f64;
                let k1 = (k0 + 1) % MERL_DIMS[2];
                let i1 = (i0 + 1).min(MERL_DIMS[0] - 1);
                let j1 = (j0 + 1).min(MERL_DIMS[1] - 1);
                let mut out = [0.0; 3];
                for (i, wu) in [(i0, 1.0 - fu), (i1, fu)] {
                    for (j, wv) in [(j0, 1.0 - fv), (j1, fv)] {
                        for (k, ww) in [(k0, 1.0 - fw), (k1, fw)] {
                            let wt = wu * wv * ww;
                            if wt == 0.0 {
                                continue;
                            }
                            let s = self.sample(i, j, k);
                            for c in 0..3 {
                                out[c] += wt * s[c];
                            }
                        }
                    }
                }
                out
            }
        }
    }
}

/// Lower cell index and fraction in `[0, 1]` for a clamped axis of `n` samples.
#[inline]
fn lerp_cell(x: f64, n: usize) -> (usize, f64) {
    let x = x.clamp(0.0, (n - 1) as f64);
    let i = (x.floor() as usize).min(n - 1);
    (i, x - i as f64)
}

impl Brdf for MerlTable {
    fn eval(&self, wo: DVec3, wi: DVec3) -> Rgb {
        if wo.z <= 0.0 || wi.z <= 0.0 {
            return [0.0; 3];
        }
        let (th, td, pd) = half_diff_angles(wi, wo);
        self.eval_half_diff(th, td, pd)
    }

    fn describe(&self) -> String {
        format!("merl table `{}` ({} lookup)", self.label, self.lookup.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::brdf::test_util::upper_dir;
    use crate::brdf::{Fresnel, Ggx, Lambert, NganFit};
    use polylight_math::rng::Pcg32;

    /// Sample positions are nudged this far (in index units) into their cell so
    /// the nearest-lower lookup cannot fall to the previous cell by rounding
    /// of `acos`/`atan2`.
    const CELL_NUDGE: f64 = 1e-6;

    #[test]
    fn half_diff_round_trip() {
        let mut rng = Pcg32::from_key(&[5, 5]);
        for _ in 0..1000 {
            let wi = upper_dir(rng.next_f64(), rng.next_f64());
            let wo = upper_dir(rng.next_f64(), rng.next_f64());
            let (th, td, pd) = half_diff_angles(wi, wo);
            // Rebuild in the frame rotated by φh and compare invariants.
            let (a, b) = half_diff_to_directions(th, td, pd);
            assert!((a.dot(b) - wi.dot(wo)).abs() < 1e-12);
            assert!((a.z - wi.z).abs() < 1e-12 && (b.z - wo.z).abs() < 1e-12);
            // θd from ωo gives the same value (noted in github.com/jdupuy/dj_brdf, issue #1).
            let (th2, td2, pd2) = half_diff_angles(wo, wi);
            assert!((th - th2).abs() < 1e-12 && (td - td2).abs() < 1e-12);
            let dp = (pd - pd2).rem_euclid(PI);
            assert!(dp < 1e-9 || (PI - dp) < 1e-9, "φd {pd} vs {pd2}");
        }
    }

    #[test]
    fn tabulated_lookup_equals_model_at_sample_positions() {
        let model = Ggx { alpha: 0.3, fresnel: Fresnel::Schlick { f0: [0.9, 0.5, 0.2] } };
        let t = MerlTable::tabulate(&model, MerlLookup::Nearest);
        let tri = t.clone().with_lookup(MerlLookup::Trilinear);
        let mut rng = Pcg32::from_key(&[8, 1]);
        let mut checked = 0;
        for _ in 0..3000 {
            let i = 1 + (rng.next_u32() as usize) % 89;
            let j = 1 + (rng.next_u32() as usize) % 89;
            let k = (rng.next_u32() as usize) % 180;
            let (th, td, pd) = MerlTable::sample_angles(i, j, k);
            let (wi, wo) = half_diff_to_directions(th, td, pd);
            if wi.z <= 1e-6 || wo.z <= 1e-6 {
                continue;
            }
            let expect = model.eval(wo, wi);
            // Nudge into the cell for the nearest lookup.
            let u = (i as f64 + CELL_NUDGE) / 90.0;
            let (wi2, wo2) = half_diff_to_directions(
                u * u * FRAC_PI_2,
                (j as f64 + CELL_NUDGE) / 90.0 * FRAC_PI_2,
                (k as f64 + CELL_NUDGE) / 180.0 * PI,
            );
            let got = t.eval(wo2, wi2);
            // Trilinear at the exact sample position reproduces it too.
            let got_tri = tri.eval(wo, wi);
            for c in 0..3 {
                assert!(
                    (got[c] - expect[c]).abs() <= 1e-12 * expect[c].max(1.0),
                    "({i},{j},{k}) c{c}: {} vs {}",
                    got[c],
                    expect[c]
                );
                assert!(
                    (got_tri[c] - expect[c]).abs() <= 1e-6 * expect[c].max(1.0),
                    "trilinear ({i},{j},{k}) c{c}: {} vs {}",
                    got_tri[c],
                    expect[c]
                );
            }
            checked += 1;
        }
        assert!(checked > 1000);
    }

    #[test]
    fn invalid_samples_are_counted_and_read_as_zero() {
        let t = MerlTable::tabulate(&Lambert { albedo: [0.5, 0.5, 0.5] }, MerlLookup::Nearest);
        let inv = t.invalid_counts();
        assert!(inv[0] > 0 && inv[0] == inv[1] && inv[1] == inv[2]);
        // Independent count of below-horizon sample positions.
        let mut n = 0;
        for i in 0..90 {
            for j in 0..90 {
                for k in 0..180 {
                    let (a, b, c) = MerlTable::sample_angles(i, j, k);
                    let (wi, wo) = half_diff_to_directions(a, b, c);
                    if wi.z <= 0.0 || wo.z <= 0.0 {
                        n += 1;
                        assert_eq!(t.sample(i, j, k), [0.0; 3]);
                    }
                }
            }
        }
        assert_eq!(n, inv[0]);
    }

    #[test]
    fn table_is_reciprocal() {
        let t = MerlTable::tabulate(&NganFit::fruitwood_241(), MerlLookup::Trilinear);
        let mut rng = Pcg32::from_key(&[77]);
        for _ in 0..500 {
            let a = upper_dir(rng.next_f64(), rng.next_f64());
            let b = upper_dir(rng.next_f64(), rng.next_f64());
            let (x, y) = (t.eval(a, b), t.eval(b, a));
            for c in 0..3 {
                // φd folds exactly; θh/θd agree to rounding.
                assert!((x[c] - y[c]).abs() <= 1e-6 * x[c].max(1.0), "{x:?} {y:?}");
            }
        }
    }

    #[test]
    fn from_raw_rejects_bad_data() {
        assert!(matches!(
            MerlTable::from_raw(vec![0.0; 10], MerlLookup::Nearest, "x"),
            Err(MerlTableError::Length { found: 10, .. })
        ));
        let mut raw = vec![0.0; 3 * MERL_SAMPLES];
        raw[MERL_SAMPLES + 7] = f64::NAN;
        assert!(matches!(
            MerlTable::from_raw(raw, MerlLookup::Nearest, "x"),
            Err(MerlTableError::NonFinite { channel: 1, index: 7, .. })
        ));
    }
}
