//! `unshadowed`: the SH shading of the light polygon above the horizon,
//! with V ≡ 1 — the cost floor of every visibility method
//! (`docs/method.md` §5).

use super::sh::{LightStepScratch, LightStepStats, light_zonal_unshadowed};
use super::{LightMethod, MethodData, MethodInfo, MissingData, Role};
use crate::render::RenderError;
use glam::DVec3;
use polylight_math::frame::Frame;
use std::marker::PhantomData;

/// The `unshadowed` kernel: it reads no precomputed data.
#[derive(Debug, Clone, Copy, Default)]
pub struct Kernel<'a>(PhantomData<&'a ()>);

impl Kernel<'_> {
    /// The kernel.
    #[must_use]
    pub const fn new() -> Self {
        Self(PhantomData)
    }
}

impl<'a> LightMethod<'a> for Kernel<'a> {
    const INFO: MethodInfo = MethodInfo {
        name: "unshadowed",
        description: "SH shading with V ≡ 1 (no shadows; the cost floor of visibility methods)",
        role: Role::Floor,
    };
    type Lanes = ();

    fn from_data(_: MethodData<'a>, _: usize) -> Result<Self, MissingData> {
        Ok(Self::new())
    }

    fn lanes(_: usize) -> Self::Lanes {}

    fn check(&self, _: usize, _: usize) -> Result<(), RenderError> {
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
}
