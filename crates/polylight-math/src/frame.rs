//! Orthonormal frames. Local frames have `z` = the surface normal; `to_local`
//! maps world directions to `(t·ω, b·ω, n·ω)` (`docs/method.md` §1.1).

use glam::DVec3;

/// Below this length of `ωo − n(n·ωo)` the view-aligned tangent is undefined
/// (normal viewing, `docs/method.md` §1.1); the fixed ONB of `n` is used instead,
/// which an isotropic BRDF cannot tell apart.
pub const VIEW_TANGENT_EPSILON: f64 = 1e-7;

/// A right-handed orthonormal frame `(t, b, n)` with `b = n × t`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frame {
    /// Tangent (local x).
    pub t: DVec3,
    /// Bitangent (local y).
    pub b: DVec3,
    /// Normal (local z).
    pub n: DVec3,
}

impl Frame {
    /// The branch-free ONB of Duff et al. 2017 ("Building an Orthonormal
    /// Basis, Revisited", JCGT 6(1)) around a unit normal.
    #[must_use]
    pub fn from_normal(n: DVec3) -> Self {
        let sign = 1.0_f64.copysign(n.z);
        let a = -1.0 / (sign + n.z);
        let b = n.x * n.y * a;
        let t = DVec3::new(1.0 + sign * n.x * n.x * a, sign * b, -sign * n.x);
        let bt = DVec3::new(b, sign + n.y * n.y * a, -n.y);
        Self { t, b: bt, n }
    }

    /// The view-aligned frame (`docs/method.md` §1.1): `t = normalize(ωo − n(n·ωo))`, so that
    /// `ωo` has local coordinates `(sin θo, 0, cos θo)` (φo = 0).
    #[must_use]
    pub fn view_aligned(n: DVec3, wo: DVec3) -> Self {
        let tangential = wo - n * n.dot(wo);
        let len = tangential.length();
        if len < VIEW_TANGENT_EPSILON {
            return Self::from_normal(n);
        }
        let t = tangential / len;
        Self { t, b: n.cross(t), n }
    }

    /// World → local.
    #[inline]
    #[must_use]
    pub fn to_local(&self, w: DVec3) -> DVec3 {
        DVec3::new(self.t.dot(w), self.b.dot(w), self.n.dot(w))
    }

    /// Local → world.
    #[inline]
    #[must_use]
    pub fn to_world(&self, l: DVec3) -> DVec3 {
        l.x * self.t + l.y * self.b + l.z * self.n
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check_orthonormal(f: &Frame) {
        for (a, b) in [(f.t, f.b), (f.b, f.n), (f.n, f.t)] {
            assert!(a.dot(b).abs() < 1e-14);
        }
        for v in [f.t, f.b, f.n] {
            assert!((v.length() - 1.0).abs() < 1e-14);
        }
        assert!((f.t.cross(f.b) - f.n).length() < 1e-14, "right-handed");
    }

    #[test]
    fn frames_are_right_handed_orthonormal() {
        for n in [DVec3::Z, -DVec3::Z, DVec3::new(0.3, -0.4, 0.5).normalize(), DVec3::new(1e-9, 0.0, -1.0).normalize()]
        {
            check_orthonormal(&Frame::from_normal(n));
            let f = Frame::view_aligned(n, DVec3::new(0.2, 0.9, -0.1).normalize());
            check_orthonormal(&f);
        }
    }

    #[test]
    fn view_aligned_puts_wo_at_phi_zero() {
        let n = DVec3::new(0.1, 0.2, 0.97).normalize();
        let wo = DVec3::new(-0.5, 0.3, 0.8).normalize();
        let f = Frame::view_aligned(n, wo);
        let l = f.to_local(wo);
        assert!(l.y.abs() < 1e-15 && l.x > 0.0);
        assert!((f.to_world(l) - wo).length() < 1e-15);
    }
}
