//! BRDFs in the local shading frame (z = normal; `wo`, `wi` point away from
//! the surface). `eval` returns `f_r` **without** the cosine factor.

use glam::DVec3;

/// Linear RGB triple (radiometric quantity per channel).
pub type Rgb = [f64; 3];

/// An isotropic, reciprocal BRDF.
pub trait Brdf: Send + Sync + std::fmt::Debug {
    /// `f_r(wo, wi)` per RGB channel, 1/sr, for unit local directions.
    /// Zero when either direction is below the horizon.
    fn eval(&self, wo: DVec3, wi: DVec3) -> Rgb;

    /// A short human-readable description (model and parameters).
    fn describe(&self) -> String;
}

/// The Lambertian BRDF `ρ/π`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lambert {
    /// Albedo per channel, in `[0, 1]`.
    pub albedo: Rgb,
}

impl Brdf for Lambert {
    fn eval(&self, wo: DVec3, wi: DVec3) -> Rgb {
        if wo.z <= 0.0 || wi.z <= 0.0 {
            return [0.0; 3];
        }
        self.albedo.map(|a| a * std::f64::consts::FRAC_1_PI)
    }

    fn describe(&self) -> String {
        format!("lambert albedo {:?}", self.albedo)
    }
}
