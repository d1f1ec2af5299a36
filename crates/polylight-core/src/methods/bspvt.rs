//! `bspvt`, the proposed method (paper eq. 5, `docs/method.md` §5): the
//! light polygon split by the point's visibility trees, each piece
//! integrated analytically in SH and weighted by its leaf's mean visibility
//! V̄ ([`super::sh::light_zonal_bspvt`], the rebasing [`super::plan`]).

use super::sh::{LightStepScratch, LightStepStats, light_zonal_bspvt};
use super::{LightMethod, MethodData, MethodInfo, MissingData, Role};
use crate::render::RenderError;
use crate::visibility::Bspvt;
use glam::DVec3;
use polylight_math::frame::Frame;

/// The `bspvt` kernel: the per-point visibility trees.
#[derive(Debug, Clone, Copy)]
pub struct Kernel<'a> {
    /// The trees of every shading point.
    pub trees: &'a Bspvt,
}

impl<'a> LightMethod<'a> for Kernel<'a> {
    const INFO: MethodInfo = MethodInfo {
        name: "bspvt",
        description: "proposed: BSPVT visibility + SH BRDF, analytic SH over sub-polygons (paper eq. 5)",
        role: Role::Proposed,
    };
    type Lanes = ();

    fn from_data(data: MethodData<'a>, _: usize) -> Result<Self, MissingData> {
        data.visibility.map(|v| Self { trees: &v.trees }).ok_or(MissingData::Visibility)
    }

    fn lanes(_: usize) -> Self::Lanes {}

    fn check(&self, points: usize, _: usize) -> Result<(), RenderError> {
        if self.trees.num_vertices() == points {
            Ok(())
        } else {
            Err(RenderError::PointCount {
                what: "the visibility trees",
                expected: points,
                found: self.trees.num_vertices(),
            })
        }
    }

    fn zonal(
        &self,
        point: usize,
        x: DVec3,
        frame: &Frame,
        light: &[DVec3],
        step: &mut LightStepScratch,
    ) -> LightStepStats {
        let roots = std::array::from_fn(|f| self.trees.root(point, f));
        light_zonal_bspvt(x, frame, light, self.trees.nodes(), &roots, step)
    }
}
