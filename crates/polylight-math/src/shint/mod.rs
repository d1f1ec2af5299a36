//! Analytic integrals of real SH over convex spherical polygons.
//!
//! * [`wang`] — the Wang & Ramamoorthi 2018 zonal recurrence (`docs/method.md` §3.1): all
//!   Legendre integrals `S_l(ω) = ∫_P P_l(ω·x) dx`, `l < n`, in O(nM) per axis.
//!   With the shared lobe set (`docs/method.md` §3.3) this gives all `n²` coefficients
//!   `∫_P Y_k` in O(n²M) — the production route ([`integrate_sh`]).
//! * [`axial`] — Arvo 1995 / Belcour et al. 2018 axial moments
//!   `M_k(ω) = ∫_P (ω·x)^k dx` (`docs/method.md` §3.4), an independent second route used
//!   to cross-check the first.
//!
//! Polygons are [`SphericalPolygon`]s (unit vertices, CCW-outside). Both
//! routes need that orientation; integrals change sign with it for `l ≥ 1`.

pub mod axial;
pub mod wang;

use crate::sh::{LobeSet, MAX_ORDER};
use crate::sphere::SphericalPolygon;
pub use wang::{Edge, EdgeGeometry, PolygonGeometry, ZonalScratch, accumulate_edges};

/// All `order²` coefficients `∫_P Y_k(ω) dω` (index `k = l² + l + m`) by the
/// Wang recurrence along the shared lobe set.
///
/// # Panics
/// If `order > MAX_ORDER` or `out.len() < order²`.
#[must_use]
pub fn integrate_sh(polygon: &SphericalPolygon, order: usize) -> Vec<f64> {
    let mut out = vec![0.0; order * order];
    ShPolygonIntegrator::new(order).integrate(polygon, &mut out);
    out
}

/// Up to this order [`PolygonGeometry::accumulate`] uses a written-out kernel
/// of the first recurrence steps on fixed 8-wide lobe lanes; above it, the
/// batched recurrence over all lobes (bench `sh_polygon_integral`).
pub const SMALL_KERNEL_MAX_ORDER: usize = 4;

/// Reusable, allocation-free integrator for one order.
#[derive(Debug, Clone)]
pub struct ShPolygonIntegrator {
    order: usize,
    lobes: &'static LobeSet,
    geometry: PolygonGeometry,
    scratch: ZonalScratch,
    zonal: Vec<f64>,
}

impl ShPolygonIntegrator {
    /// An integrator for bands `0 … order−1`.
    ///
    /// # Panics
    /// If `order` is 0 or exceeds [`MAX_ORDER`].
    #[must_use]
    pub fn new(order: usize) -> Self {
        assert!((1..=MAX_ORDER).contains(&order), "SH order must be in 1..={MAX_ORDER}, got {order}");
        Self {
            order,
            lobes: LobeSet::shared(),
            geometry: PolygonGeometry::default(),
            scratch: ZonalScratch::default(),
            zonal: vec![0.0; (2 * order - 1) * order],
        }
    }

    /// The order served.
    #[must_use]
    pub fn order(&self) -> usize {
        self.order
    }

    /// Writes `∫_P Y_k` for `k < order²` into `out`.
    pub fn integrate(&mut self, polygon: &SphericalPolygon, out: &mut [f64]) {
        self.zonal_all_lobes(polygon);
        self.lobes.sh_from_zonal(self.order, &self.zonal, 2 * self.order - 1, out);
    }

    /// The zonal integrals `S_l(ω_i)` for every shared lobe `i < 2·order − 1`
    /// and band `l < order`, laid out band-major `[l * (2·order − 1) + i]`,
    /// the input of `LobeSet::sh_from_zonal`.
    pub fn zonal_all_lobes(&mut self, polygon: &SphericalPolygon) -> &[f64] {
        let n = self.order;
        self.geometry.set(polygon.vertices());
        let lobes = &self.lobes.directions()[..2 * n - 1];
        self.geometry.zonal_integrals_auto(lobes, n, &mut self.scratch, &mut self.zonal);
        &self.zonal
    }
}

#[cfg(test)]
mod tests;
