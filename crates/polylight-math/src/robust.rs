//! Robust scalar and vector helpers, used everywhere instead of re-deriving
//! clamps inline.

use glam::DVec3;

/// How far outside `[-1, 1]` an argument to [`safe_acos`] / [`safe_asin`] may be
/// before a debug build complains: a few ulps of accumulated rounding in a dot
/// product of unit vectors.
pub const TRIG_DOMAIN_SLACK: f64 = 1e-9;

/// `sqrt(max(x, 0))`.
#[inline]
#[must_use]
pub fn safe_sqrt(x: f64) -> f64 {
    debug_assert!(x > -TRIG_DOMAIN_SLACK || x.is_nan(), "safe_sqrt({x})");
    x.max(0.0).sqrt()
}

/// `acos` with the argument clamped to `[-1, 1]`.
#[inline]
#[must_use]
pub fn safe_acos(x: f64) -> f64 {
    debug_assert!(x.abs() < 1.0 + TRIG_DOMAIN_SLACK || x.is_nan(), "safe_acos({x})");
    x.clamp(-1.0, 1.0).acos()
}

/// `asin` with the argument clamped to `[-1, 1]`.
#[inline]
#[must_use]
pub fn safe_asin(x: f64) -> f64 {
    debug_assert!(x.abs() < 1.0 + TRIG_DOMAIN_SLACK || x.is_nan(), "safe_asin({x})");
    x.clamp(-1.0, 1.0).asin()
}

/// The angle between two (not necessarily unit) vectors, `atan2(|a×b|, a·b)`:
/// accurate for tiny and for nearly antiparallel angles alike, unlike `acos(a·b)`.
#[inline]
#[must_use]
pub fn angle_between(a: DVec3, b: DVec3) -> f64 {
    a.cross(b).length().atan2(a.dot(b))
}

/// Neumaier's compensated summation (an improved Kahan sum).
#[derive(Debug, Clone, Copy, Default)]
pub struct CompensatedSum {
    sum: f64,
    compensation: f64,
}

impl CompensatedSum {
    /// Adds `x`.
    #[inline]
    pub fn add(&mut self, x: f64) {
        let t = self.sum + x;
        if self.sum.abs() >= x.abs() {
            self.compensation += (self.sum - t) + x;
        } else {
            self.compensation += (x - t) + self.sum;
        }
        self.sum = t;
    }

    /// The compensated total.
    #[inline]
    #[must_use]
    pub fn value(&self) -> f64 {
        self.sum + self.compensation
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn angle_between_matches_acos_where_acos_is_accurate() {
        let a = DVec3::new(1.0, 0.2, -0.3);
        let b = DVec3::new(-0.4, 0.9, 0.1);
        let reference = (a.dot(b) / (a.length() * b.length())).acos();
        assert!((angle_between(a, b) - reference).abs() < 1e-14);
    }

    #[test]
    fn angle_between_resolves_tiny_angles() {
        let a = DVec3::X;
        let eps: f64 = 1e-12;
        let b = DVec3::new(eps.cos(), eps.sin(), 0.0);
        // acos(1 - eps²/2) would be 0 or 1.5e-8 here.
        assert!((angle_between(a, b) - eps).abs() < 1e-24);
    }

    #[test]
    fn compensated_sum_beats_naive_sum() {
        let mut s = CompensatedSum::default();
        let mut naive = 0.0;
        for _ in 0..10 {
            for x in [1.0, 1e100, 1.0, -1e100] {
                s.add(x);
                naive += x;
            }
        }
        assert_eq!(s.value(), 20.0);
        assert_ne!(naive, 20.0);
    }
}
