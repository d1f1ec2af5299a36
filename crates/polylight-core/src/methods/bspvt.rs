//! `bspvt`, the proposed method (paper eq. 5, `docs/method.md` §5): the
//! light polygon split by the point's visibility trees, each piece
//! integrated analytically in SH and weighted by its leaf's mean visibility
//! V̄ ([`super::sh::light_zonal_bspvt`], the rebasing [`super::plan`]).

use super::sh::{LightStepScratch, LightStepStats, light_zonal_bspvt};
use super::{LightMethod, MethodData, MethodInfo, MissingData, Role};
use crate::render::RenderError;
use crate::visibility::LightVisibility;
use glam::DVec3;
use polylight_math::frame::Frame;

/// The `bspvt` kernel: the per-point visibility trees of each light.
#[derive(Debug, Clone, Copy)]
pub struct Kernel<'a> {
    /// The trees of every shading point, per light.
    pub visibility: LightVisibility<'a>,
}

impl<'a> LightMethod<'a> for Kernel<'a> {
    const INFO: MethodInfo = MethodInfo {
        name: "bspvt",
        description: "proposed: BSPVT visibility + SH BRDF, analytic SH over sub-polygons (paper eq. 5)",
        role: Role::Proposed,
    };
    type Lanes = ();

    fn from_data(data: MethodData<'a>, _: usize) -> Result<Self, MissingData> {
        data.visibility.map(|visibility| Self { visibility }).ok_or(MissingData::Visibility)
    }

    fn lanes(_: usize) -> Self::Lanes {}

    fn check(&self, points: usize, _: usize) -> Result<(), RenderError> {
        match self.visibility.all().find(|p| p.trees.num_vertices() != points) {
            None => Ok(()),
            Some(p) => Err(RenderError::PointCount {
                what: "the visibility trees",
                expected: points,
                found: p.trees.num_vertices(),
            }),
        }
    }

    fn zonal(
        &self,
        point: usize,
        light_index: usize,
        x: DVec3,
        frame: &Frame,
        light: &[DVec3],
        step: &mut LightStepScratch,
    ) -> LightStepStats {
        let trees = &self.visibility.of(light_index).trees;
        let roots = std::array::from_fn(|f| trees.root(point, f));
        light_zonal_bspvt(x, frame, light, trees.nodes(), &roots, step)
    }
}
