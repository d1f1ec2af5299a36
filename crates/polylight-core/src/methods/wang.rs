//! `wang`, the baseline of Wang et al. (`docs/method.md` §6): visibility as
//! SH in the fixed tangent frame, and the light step's SH vector the
//! triple product `s_k = Σ_ij γ_ijk ℓ_i v_j` of the unshadowed light's SH
//! vector `ℓ` with the point's SH visibility `v` ([`WangLanes`], several
//! point–light pairs per pass over the Gaunt table).

use super::sh::{LightStepScratch, LightStepStats, WangLanes, light_zonal_unshadowed};
use super::{LightMethod, MethodData, MethodInfo, MissingData, Role};
use crate::render::RenderError;
use crate::visibility::{LightVisibility, ShVisibility};
use glam::DVec3;
use polylight_math::frame::Frame;
use polylight_math::sh::GauntTable;

/// The `wang` kernel: SH visibility (at least the render order) of each
/// light and the Gaunt coefficients of the render order.
#[derive(Debug, Clone, Copy)]
pub struct Kernel<'a> {
    /// Per-point SH visibility in the fixed tangent frame, per light.
    pub visibility: LightVisibility<'a>,
    /// Real Gaunt coefficients.
    pub gaunt: &'a GauntTable,
}

impl<'a> LightMethod<'a> for Kernel<'a> {
    const INFO: MethodInfo = MethodInfo {
        name: "wang",
        description: "Wang et al. baseline: SH visibility × SH BRDF × SH light (triple products)",
        role: Role::Baseline,
    };
    type Lanes = WangLanes;

    fn from_data(data: MethodData<'a>, order: usize) -> Result<Self, MissingData> {
        let visibility = data.visibility.ok_or(MissingData::Visibility)?;
        let have = visibility.all().map(|v| v.sh.as_ref().map_or(0, ShVisibility::order)).min().unwrap_or(0);
        if have < order {
            return Err(MissingData::ShVisibility { order, have });
        }
        Ok(Self { visibility, gaunt: data.gaunt })
    }

    fn lanes(order: usize) -> Self::Lanes {
        WangLanes::new(order)
    }

    fn check(&self, points: usize, order: usize) -> Result<(), RenderError> {
        for p in self.visibility.all() {
            let Some(v) = &p.sh else {
                return Err(RenderError::WangOrder { order, what: "SH visibility", found: 0 });
            };
            if v.num_vertices() != points {
                return Err(RenderError::PointCount {
                    what: "the SH visibility",
                    expected: points,
                    found: v.num_vertices(),
                });
            }
            if v.order() < order {
                return Err(RenderError::WangOrder { order, what: "SH visibility", found: v.order() });
            }
        }
        if self.gaunt.order() < order {
            return Err(RenderError::WangOrder { order, what: "Gaunt coefficients", found: self.gaunt.order() });
        }
        Ok(())
    }

    fn zonal(
        &self,
        _: usize,
        _: usize,
        x: DVec3,
        frame: &Frame,
        light: &[DVec3],
        step: &mut LightStepScratch,
    ) -> LightStepStats {
        light_zonal_unshadowed(x, frame, light, step)
    }

    fn queued(&self, lanes: &mut Self::Lanes, slot: usize, point: usize, light_index: usize) {
        // ℓ is transformed with the other lanes; the Gaunt product for
        // WANG_LANES pairs at once in `finish`.
        lanes.push(slot, point, light_index);
    }

    fn finish(&self, lanes: &mut Self::Lanes, out: &mut [f64]) {
        let of = |j: usize| self.visibility.of(j).sh.as_ref().expect("checked: every light has SH visibility");
        lanes.finish(of, self.gaunt, out);
    }
}
