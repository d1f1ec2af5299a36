//! Image-mode candidate split lines: edge detection on one cube-map face
//! (`docs/method.md` §2.4.2–§2.4.3; paper §3.2, eq. 2).
//!
//! 1. **Boundary texels**: `V` differs from a 4-neighbour on the same face by
//!    more than [`BOUNDARY_CONTRAST`] (seams between faces are ignored).
//! 2. **Orientation**: the Sobel gradient `(g_x, g_y)` in face coordinates
//!    (`x` grows with `i`, `y` with `j`, so no axis flips are needed). The edge
//!    runs perpendicular to it: `θ = atan2(g_y, g_x) + π/2 (mod π)`, and the
//!    line's unit normal `(sin θ, −cos θ)` is then the gradient direction.
//! 3. **Line through the texel centre `p`**: `c = −(sin θ·p_x − cos θ·p_y)`.
//! 4. **Hough transform**: each boundary texel votes in `θ` bins within
//!    `±vote_spread` of its Sobel angle, with `c` evaluated per bin (bins
//!    ≈ 1° × 1 texel `= 2/R`). Peaks after 3×3 non-maximum suppression, by
//!    votes, are refined by total least squares (PCA) over the boundary texels
//!    within one texel of the peak line: the principal direction gives `θ`,
//!    the centroid gives `c`. Staircase boundaries mark texels on both sides,
//!    so the centroid lies on the true boundary. Near-duplicates are dropped
//!    and the best [`EdgeSettings::max_candidates`] lines kept.
//!
//! Visibility boundaries are projected occluder silhouette edges, which are
//! great circles, hence exactly straight on every face; straight-line
//! candidates therefore fit them (`docs/method.md` §2.4.3).

use glam::DVec3;
use std::f64::consts::PI;

/// Two 4-neighbours with `|ΔV|` above this are on a visibility boundary.
/// Binary maps differ by 1; supersampled maps by multiples of `1/s²`, so any
/// non-rounding difference counts.
pub const BOUNDARY_CONTRAST: f32 = 1e-6;

/// Total-least-squares refits per Hough peak.
pub const TLS_ITERATIONS: usize = 3;

/// A line `sin θ·x − cos θ·y + c = 0` in face coordinates (paper eq. 2),
/// `θ ∈ [0, π)`. Its signed distance `sin θ·x − cos θ·y + c` is a true
/// Euclidean distance in the face plane.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FaceLine {
    /// Angle between the line and the face's x axis, in `[0, π)`.
    pub theta: f64,
    /// Offset `c = b cos θ` (b = y-intercept).
    pub c: f64,
}

impl FaceLine {
    /// Normalises `a x + b y + c = 0` to the `(θ, c)` form; `None` if
    /// `(a, b)` is (numerically) zero (the line is at infinity on this face).
    #[must_use]
    pub fn from_abc(a: f64, b: f64, c: f64) -> Option<Self> {
        let norm = a.hypot(b);
        if norm.is_nan() || norm <= 1e-300 || !c.is_finite() {
            return None;
        }
        let (s, mc, c) = (a / norm, b / norm, c / norm);
        // (sin θ, −cos θ) = (s, mc)
        let theta = s.atan2(-mc);
        if theta < 0.0 {
            // θ + π flips (sin θ, −cos θ); negate the whole equation.
            let t = theta + PI;
            Some(Self { theta: if t >= PI { 0.0 } else { t }, c: -c })
        } else if theta >= PI {
            Some(Self { theta: 0.0, c: -c })
        } else {
            Some(Self { theta, c })
        }
    }

    /// The line through `(px, py)` with angle `theta`.
    #[must_use]
    pub fn through(theta: f64, px: f64, py: f64) -> Self {
        Self { theta, c: -(theta.sin() * px - theta.cos() * py) }
    }

    /// `(a, b, c) = (sin θ, −cos θ, c)`.
    #[must_use]
    pub fn abc(&self) -> [f64; 3] {
        [self.theta.sin(), -self.theta.cos(), self.c]
    }

    /// Signed distance of `(x, y)` from the line.
    #[must_use]
    pub fn signed_distance(&self, x: f64, y: f64) -> f64 {
        let [a, b, c] = self.abc();
        a * x + b * y + c
    }

    /// The 3-D plane normal `N = sin θ·U_f − cos θ·V_f + c·W_f` (`docs/method.md` §2.2).
    #[must_use]
    pub fn plane(&self, face: usize) -> DVec3 {
        let [a, b, c] = self.abc();
        super::face_line_plane(face, a, b, c)
    }
}

/// Parameters of the image-mode line detector.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EdgeSettings {
    /// Lines kept per call (`K`, `docs/method.md` §2.4.3).
    pub max_candidates: usize,
    /// Hough `θ` bins over `[0, π)` (180 → 1° bins).
    pub theta_bins: usize,
    /// Each texel votes in bins within this many of its Sobel angle (2 → ±2°).
    pub vote_spread: usize,
    /// A Hough peak needs at least this many votes.
    pub min_votes: u32,
}

impl Default for EdgeSettings {
    fn default() -> Self {
        Self { max_candidates: 24, theta_bins: 180, vote_spread: 2, min_votes: 3 }
    }
}

/// A boundary texel: storage id within the face (`j·R + i`), centre, and
/// Sobel edge angle (`None` where the gradient vanishes).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoundaryTexel {
    /// `j·R + i`.
    pub id: u32,
    /// Centre x.
    pub x: f64,
    /// Centre y.
    pub y: f64,
    /// Edge angle `θ ∈ [0, π)` from the Sobel gradient.
    pub theta: Option<f64>,
}

/// The boundary texels of one face (`values` = `R²` values, index `j·R + i`),
/// with their Sobel angles, in storage order.
#[must_use]
pub fn boundary_texels(values: &[f32], r: usize, coords: impl Fn(usize) -> f64) -> Vec<BoundaryTexel> {
    let at = |i: isize, j: isize| -> f64 {
        let i = i.clamp(0, r as isize - 1) as usize;
        let j = j.clamp(0, r as isize - 1) as usize;
        f64::from(values[j * r + i])
    };
    let mut out = Vec::new();
    for j in 0..r {
        for i in 0..r {
            let v = values[j * r + i];
            let differs = (i > 0 && (values[j * r + i - 1] - v).abs() > BOUNDARY_CONTRAST)
                || (i + 1 < r && (values[j * r + i + 1] - v).abs() > BOUNDARY_CONTRAST)
                || (j > 0 && (values[(j - 1) * r + i] - v).abs() > BOUNDARY_CONTRAST)
                || (j + 1 < r && (values[(j + 1) * r + i] - v).abs() > BOUNDARY_CONTRAST);
            if !differs {
                continue;
            }
            let (ii, jj) = (i as isize, j as isize);
            let gx = (at(ii + 1, jj - 1) + 2.0 * at(ii + 1, jj) + at(ii + 1, jj + 1))
                - (at(ii - 1, jj - 1) + 2.0 * at(ii - 1, jj) + at(ii - 1, jj + 1));
            let gy = (at(ii - 1, jj + 1) + 2.0 * at(ii, jj + 1) + at(ii + 1, jj + 1))
                - (at(ii - 1, jj - 1) + 2.0 * at(ii, jj - 1) + at(ii + 1, jj - 1));
            let theta = (gx != 0.0 || gy != 0.0).then(|| wrap_pi(gy.atan2(gx) + 0.5 * PI));
            out.push(BoundaryTexel { id: (j * r + i) as u32, x: coords(i), y: coords(j), theta });
        }
    }
    out
}

fn wrap_pi(t: f64) -> f64 {
    let w = t.rem_euclid(PI);
    if w >= PI { 0.0 } else { w }
}

/// Candidate lines through the given boundary texels of a face of
/// resolution `r` (Hough + NMS + TLS, module docs). Deterministic.
/// Convenience wrapper around [`LineDetector`].
#[must_use]
pub fn detect_lines(points: &[BoundaryTexel], r: usize, settings: &EdgeSettings) -> Vec<FaceLine> {
    with_detector(r, settings, |d| d.detect(points))
}

thread_local! {
    /// This thread's detector, kept while the resolution and settings stay
    /// the same: its tables cost `theta_bins` sines and cosines and its
    /// accumulator `theta_bins × nc` zeroed counters, which the
    /// precomputation would otherwise pay for every face it splits.
    static DETECTOR: std::cell::RefCell<Option<LineDetector>> = const { std::cell::RefCell::new(None) };
}

/// Runs `f` with this thread's [`LineDetector`] for `r` and `settings`
/// (made when there is none for them yet). A detector's answers do not
/// depend on its earlier calls (`detect` leaves the accumulator zeroed), so
/// sharing it changes no result.
pub fn with_detector<T>(r: usize, settings: &EdgeSettings, f: impl FnOnce(&mut LineDetector) -> T) -> T {
    DETECTOR.with(|cell| match cell.try_borrow_mut() {
        Ok(mut slot) => {
            if !slot.as_ref().is_some_and(|d| d.r == r && d.settings == *settings) {
                *slot = None;
            }
            f(slot.get_or_insert_with(|| LineDetector::new(r, settings)))
        }
        // A nested call (none today) gets a detector of its own.
        Err(_) => f(&mut LineDetector::new(r, settings)),
    })
}

/// The line detector with its tables and accumulator, reusable across calls
/// of one resolution (tree building calls it per region).
#[derive(Debug, Clone)]
pub struct LineDetector {
    settings: EdgeSettings,
    r: usize,
    nc: usize,
    c_max: f64,
    /// `(θ_k, sin θ_k, cos θ_k)` per bin.
    trig: Vec<(f64, f64, f64)>,
    acc: Vec<u32>,
    touched: Vec<u32>,
}

impl LineDetector {
    /// Tables for resolution `r`.
    #[must_use]
    pub fn new(r: usize, settings: &EdgeSettings) -> Self {
        let nt = settings.theta_bins.max(1);
        let texel = 2.0 / r as f64;
        // |c| ≤ √2 for any line meeting the square [−1,1]².
        let c_max = std::f64::consts::SQRT_2 + texel;
        let nc = (2.0 * c_max / texel).ceil() as usize + 1;
        let trig = (0..nt)
            .map(|k| {
                let t = (k as f64 + 0.5) * PI / nt as f64;
                (t, t.sin(), t.cos())
            })
            .collect();
        Self { settings: *settings, r, nc, c_max, trig, acc: vec![0; nt * nc], touched: Vec::new() }
    }

    /// Candidate lines through `points` (module docs).
    pub fn detect(&mut self, points: &[BoundaryTexel]) -> Vec<FaceLine> {
        let settings = self.settings;
        let nt = self.trig.len();
        let (nc, c_max) = (self.nc, self.c_max);
        let texel = 2.0 / self.r as f64;
        let c_bin = |c: f64| -> usize { (((c + c_max) / texel).floor().max(0.0) as usize).min(nc - 1) };
        self.touched.clear();
        for p in points {
            let Some(theta) = p.theta else { continue };
            let k0 = ((theta / PI * nt as f64).floor() as isize).clamp(0, nt as isize - 1);
            let spread = settings.vote_spread as isize;
            for dk in -spread..=spread {
                // Bins wrap around θ = 0 ≡ π; the line through `p` at the bin's
                // angle is the same set of points either way.
                let k = (k0 + dk).rem_euclid(nt as isize) as usize;
                let (_, s, co) = self.trig[k];
                let cell = k * nc + c_bin(-(s * p.x - co * p.y));
                if self.acc[cell] == 0 {
                    self.touched.push(cell as u32);
                }
                self.acc[cell] += 1;
            }
        }
        // Non-maximum suppression over 3×3 neighbourhoods (θ clamped, not
        // wrapped), visiting only cells that received votes.
        let mut peaks: Vec<(u32, usize)> = Vec::new();
        for &cell in &self.touched {
            let cell = cell as usize;
            let (k, b) = (cell / nc, cell % nc);
            let v = self.acc[cell];
            if v < settings.min_votes {
                continue;
            }
            let mut is_peak = true;
            'nb: for dk in -1isize..=1 {
                for db in -1isize..=1 {
                    if dk == 0 && db == 0 {
                        continue;
                    }
                    let (kk, bb) = (k as isize + dk, b as isize + db);
                    if kk < 0 || bb < 0 || kk >= nt as isize || bb >= nc as isize {
                        continue;
                    }
                    let w = self.acc[kk as usize * nc + bb as usize];
                    let earlier = (dk, db) < (0, 0);
                    if w > v || (earlier && w == v) {
                        is_peak = false;
                        break 'nb;
                    }
                }
            }
            if is_peak {
                peaks.push((v, cell));
            }
        }
        for &cell in &self.touched {
            self.acc[cell as usize] = 0;
        }
        peaks.sort_unstable_by(|a, b| b.0.cmp(&a.0).then(a.1.cmp(&b.1)));
        let mut lines: Vec<FaceLine> = Vec::new();
        for &(_, cell) in &peaks {
            if lines.len() >= settings.max_candidates {
                break;
            }
            let (k, b) = (cell / nc, cell % nc);
            let hough = FaceLine { theta: self.trig[k].0, c: -c_max + (b as f64 + 0.5) * texel };
            // TLS, iterated: each refit re-selects the support around the
            // better line (the Hough cell is only ±½ bin accurate).
            let Some(mut line) = refine_tls(points, hough, texel) else {
                continue;
            };
            for _ in 1..TLS_ITERATIONS {
                match refine_tls(points, line, texel) {
                    Some(l) => line = l,
                    None => break,
                }
            }
            let duplicate = lines.iter().any(|l| same_line(l, &line, texel));
            if !duplicate {
                lines.push(line);
            }
        }
        lines
    }
}

/// Two lines closer than ~1° and half a texel are the same candidate.
fn same_line(a: &FaceLine, b: &FaceLine, texel: f64) -> bool {
    let dt = (a.theta - b.theta).abs();
    let (dt, dc) = if dt > 0.5 * PI { (PI - dt, (a.c + b.c).abs()) } else { (dt, (a.c - b.c).abs()) };
    dt < PI / 180.0 && dc < 0.5 * texel
}

/// Total-least-squares refit of `line` over the points within one texel of
/// it; `None` with fewer than two supporting points.
fn refine_tls(points: &[BoundaryTexel], line: FaceLine, texel: f64) -> Option<FaceLine> {
    let (mut n, mut sx, mut sy) = (0usize, 0.0, 0.0);
    for p in points {
        if line.signed_distance(p.x, p.y).abs() <= texel {
            n += 1;
            sx += p.x;
            sy += p.y;
        }
    }
    if n < 2 {
        return None;
    }
    let (cx, cy) = (sx / n as f64, sy / n as f64);
    let (mut sxx, mut syy, mut sxy) = (0.0, 0.0, 0.0);
    for p in points {
        if line.signed_distance(p.x, p.y).abs() <= texel {
            let (dx, dy) = (p.x - cx, p.y - cy);
            sxx += dx * dx;
            syy += dy * dy;
            sxy += dx * dy;
        }
    }
    if sxx + syy < 1e-24 {
        return Some(FaceLine::through(line.theta, cx, cy));
    }
    // Principal axis of the 2×2 scatter matrix.
    let alpha = 0.5 * (2.0 * sxy).atan2(sxx - syy);
    Some(FaceLine::through(wrap_pi(alpha), cx, cy))
}

#[cfg(test)]
mod tests {
    use super::*;
    use polylight_math::cubemap::texel_center;

    fn rasterise(r: usize, line: &FaceLine) -> Vec<f32> {
        let mut v = vec![0.0f32; r * r];
        for j in 0..r {
            for i in 0..r {
                if line.signed_distance(texel_center(i, r), texel_center(j, r)) >= 0.0 {
                    v[j * r + i] = 1.0;
                }
            }
        }
        v
    }

    #[test]
    fn from_abc_round_trips_and_keeps_the_zero_set() {
        for (a, b, c) in [(1.0, 0.0, 0.3), (0.0, -2.0, 0.1), (-0.3, 0.4, -0.2), (0.5, 0.5, 0.0)] {
            let l = FaceLine::from_abc(a, b, c).unwrap();
            assert!((0.0..PI).contains(&l.theta));
            // A point on the original line is on the normalised one.
            let (px, py) = if b != 0.0 { (0.2, -(a * 0.2 + c) / b) } else { (-c / a, 0.7) };
            assert!(l.signed_distance(px, py).abs() < 1e-14);
            // Same direction of the normal up to sign.
            let [la, lb, _] = l.abc();
            let cross = la * b - lb * a;
            assert!(cross.abs() < 1e-14 * a.hypot(b).max(1.0));
        }
        // Vertical edge x = x0: θ = π/2, c = −x0 (`docs/method.md` §2.2).
        let v = FaceLine::from_abc(1.0, 0.0, -0.4).unwrap();
        assert!((v.theta - 0.5 * PI).abs() < 1e-15 && (v.c - (-0.4)).abs() < 1e-15);
    }

    #[test]
    fn hough_tls_recovers_straight_boundaries() {
        let r = 64;
        let texel = 2.0 / r as f64;
        for truth in [
            FaceLine { theta: 0.3, c: 0.1 },
            FaceLine { theta: 1.2, c: -0.4 },
            FaceLine { theta: 2.9, c: 0.25 },
            FaceLine { theta: 0.5 * PI, c: -0.3 },
        ] {
            let img = rasterise(r, &truth);
            let pts = boundary_texels(&img, r, |i| texel_center(i, r));
            assert!(!pts.is_empty());
            let lines = detect_lines(&pts, r, &EdgeSettings::default());
            let best = lines
                .iter()
                .map(|l| {
                    // Max distance between the lines over the face's extent.
                    let mut d: f64 = 0.0;
                    // Points on `truth` (foot of the origin ± along its direction)
                    // that stay inside the face.
                    let (dx, dy) = (truth.theta.cos(), truth.theta.sin());
                    let [a, b, c] = truth.abc();
                    let (x0, y0) = (-a * c, -b * c);
                    for t in [-0.6, 0.0, 0.6] {
                        d = d.max(l.signed_distance(x0 + t * dx, y0 + t * dy).abs());
                    }
                    d
                })
                .fold(f64::INFINITY, f64::min);
            // Staircase boundaries fix the line to well within a texel.
            assert!(best < 0.5 * texel, "{truth:?}: best {best} ({lines:?})");
        }
    }
}
