//! Solid-angle sampling of spherical polygons for the Monte Carlo reference
//! (`algorithms.md` §6): spherical triangles [Arvo 1995], spherical
//! rectangles [Ureña et al. 2013].
//!
//! API CONTRACT (skeleton; the sampling work fills it in, signatures may grow
//! but these must keep working):

use glam::DVec3;

/// A direction sampled towards a light polygon.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LightSample {
    /// Unit direction from the shading point.
    pub direction: DVec3,
    /// Density with respect to solid angle.
    pub pdf_sa: f64,
    /// Distance from the shading point to the light plane along `direction`.
    pub distance: f64,
}

/// Samples directions towards a planar convex polygon seen from a point.
#[derive(Debug, Clone)]
pub struct SphericalPolygonSampler {
    _private: (),
}

impl SphericalPolygonSampler {
    /// Prepares sampling of the planar convex polygon `vertices` (world
    /// space, any winding) as seen from `origin`. `None` when the polygon
    /// subtends no solid angle from there (e.g. `origin` in its plane).
    #[must_use]
    pub fn new(vertices: &[DVec3], origin: DVec3) -> Option<Self> {
        let _ = (vertices, origin);
        todo!("sampling: SphericalPolygonSampler::new")
    }

    /// Total solid angle subtended (sr).
    #[must_use]
    pub fn solid_angle(&self) -> f64 {
        todo!("sampling: solid_angle")
    }

    /// Maps `u ∈ [0,1)²` to a direction with density ≈ 1/Ω (exactly 1/Ω
    /// where solid-angle sampling is used; see the module docs for fallbacks).
    #[must_use]
    pub fn sample(&self, u: [f64; 2]) -> Option<LightSample> {
        let _ = u;
        todo!("sampling: sample")
    }

    /// Density of [`Self::sample`] for `direction` (0 outside the polygon).
    #[must_use]
    pub fn pdf(&self, direction: DVec3) -> f64 {
        let _ = direction;
        todo!("sampling: pdf")
    }
}
