//! Per-pixel shading (ours; `ARCHITECTURE.md` § Per-pixel shading): the
//! view step of every pixel sample, with the sample's own shading normal and
//! view direction, from the light steps of its triangle's corners.
//!
//! The paper shades vertices and interpolates their radiance, so a
//! view-dependent BRDF is evaluated only at the vertices: highlights smaller
//! than a triangle are smeared or lost. Here visibility and light stay per
//! point (the method: a point's light SH vector `s_i`, the light step, is
//! cached as in vertex mode), and only the BRDF side moves to the samples:
//!
//! `L(x) = Σ_i b_i Σ_k f_k(θo(x)) [R_z(−α_i) s_i]_k`
//!
//! with `b_i` the sample's barycentrics, `θo(x)` the view angle about the
//! interpolated shading normal `n(x)`, and `α_i` the azimuth, in corner
//! `i`'s fixed (Duff) frame, of the sample's view-aligned tangent
//! `t(x) = normalize(ωo − n(n·ωo))` projected onto corner `i`'s tangent
//! plane. So each corner's light vector is turned about its normal until
//! its azimuth origin is the sample's view plane, the three are blended,
//! and the BRDF table (view-aligned, φo = 0) applies at the sample's θo.
//!
//! **Approximation.** A corner's light vector is expressed about its own
//! normal `n_i`, not about `n(x)`: the tilt between the two (at most the
//! spread of the corner normals) is not rotated out, which would cost a full
//! `O(n³)` SH rotation per corner and sample. So the light is carried with
//! the normal as a rigid tangent frame; the view side (θo about `n(x)`, the
//! view plane) is exact. At a vertex the result is exactly the vertex-mode
//! radiance there; on a flat triangle (equal normals) it is exact; on a
//! Lambertian surface (a zonal BRDF vector, independent of θo) it equals
//! vertex mode. Cost: `O(n²)` per corner and sample and light — a
//! blend of three z-rotated vectors and one BRDF dot product — plus
//! three projections, no trigonometry besides one `acos`.
//!
//! **Samples of one triangle** ([`ShadingMode::Pixel`]). The samples of a
//! pixel that hit the same triangle are shaded once, at their
//! filter-weighted centroid (the weighted mean of their barycentrics, a
//! point of the triangle as the weights are non-negative), and count with
//! their summed weight: coverage (the silhouettes, the pixel filter) comes
//! from all `S` samples, the shading from one evaluation per triangle and
//! pixel — multisample anti-aliasing. It replaces the mean of `L` over the
//! samples by `L` at their mean, a second-order error in the pixel's
//! footprint on the triangle (exact where `L` is linear in the
//! barycentrics, e.g. a flat Lambertian triangle), and makes the cost
//! grow with the triangles per pixel instead of with `S`.
//! [`ShadingMode::Sample`] shades every sample (cost ∝ `S`): the
//! supersampled result pixel mode approximates.

use super::{LightCache, RenderError, ShadingPoints, check_view};
use crate::brdf::sh_projection::BrdfShTable;
use crate::methods::sh::{ViewCorner, shade_view_corners_with};
use crate::render::film::{Image, PrimaryHits, SampleHit};
use crate::scene::light::PolygonLight;
use glam::DVec3;
use polylight_math::frame::{Frame, VIEW_TANGENT_EPSILON};
use polylight_math::robust::safe_acos;
use polylight_math::simd::{Kernel, Madd, dispatch};
use rayon::prelude::*;
use std::sync::Arc;
use std::sync::atomic::{AtomicU32, Ordering};

/// Where the BRDF side of a frame is evaluated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ShadingMode {
    /// At the shading points; radiance interpolated over triangles (the paper).
    #[default]
    Vertex,
    /// At every pixel, once per triangle its samples hit (module docs).
    Pixel,
    /// At every pixel sample: supersampled per-pixel shading (module docs).
    Sample,
}

impl ShadingMode {
    /// Every mode.
    pub const ALL: [Self; 3] = [Self::Vertex, Self::Pixel, Self::Sample];

    /// The command-line name.
    #[must_use]
    pub fn name(&self) -> &'static str {
        match self {
            Self::Vertex => "vertex",
            Self::Pixel => "pixel",
            Self::Sample => "sample",
        }
    }

    /// How [`pixel_view_step`] groups a pixel's samples in this mode
    /// (`None`: vertex shading, no per-pixel view step).
    #[must_use]
    pub fn samples(&self) -> Option<SampleShading> {
        match self {
            Self::Vertex => None,
            Self::Pixel => Some(SampleShading::PerTriangle),
            Self::Sample => Some(SampleShading::PerSample),
        }
    }
}

/// Which samples of a pixel [`pixel_view_step`] shades (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum SampleShading {
    /// Once per triangle, at the weighted centroid of its samples.
    PerTriangle,
    /// Every sample.
    PerSample,
}

impl std::fmt::Display for ShadingMode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// A name that is no [`ShadingMode`].
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown shading mode `{0}` (expected `vertex`, `pixel` or `sample`)")]
pub struct UnknownShadingMode(pub String);

impl std::str::FromStr for ShadingMode {
    type Err = UnknownShadingMode;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::ALL.into_iter().find(|m| m.name() == s).ok_or_else(|| UnknownShadingMode(s.to_string()))
    }
}

/// The view geometry of one sample in its triangle (module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SampleView {
    /// View angle about the interpolated shading normal.
    pub theta_o: f64,
    /// Barycentric weights of the corners.
    pub weights: [f64; 3],
    /// `(cos α_i, sin α_i)` per corner.
    pub azimuths: [(f64, f64); 3],
}

/// The view geometry of the sample at barycentrics `b = (b1, b2)` of the
/// triangle with corners `tri`, seen from `eye`; `None` when its shading
/// normal faces away from the eye (`n·ωo ≤ 0`, zero radiance, as in the
/// reference) or is degenerate.
#[must_use]
pub fn sample_view(
    positions: &[DVec3],
    normals: &[DVec3],
    tri: [u32; 3],
    b: [f64; 2],
    eye: DVec3,
) -> Option<SampleView> {
    let corner = |v: u32| (positions[v as usize], normals[v as usize], tangent_axes(normals[v as usize]));
    sample_view_in(&tri.map(corner), b, eye)
}

/// The tangent and bitangent of a point's fixed (Duff) frame about its
/// normal — the frame its light-step SH vector is expressed in.
pub(super) fn tangent_axes(n: DVec3) -> [DVec3; 2] {
    let f = Frame::from_normal(n);
    [f.t, f.b]
}

/// One corner of a triangle: position, shading normal and the fixed tangent
/// axes about it ([`tangent_axes`]).
pub(super) type Corner = (DVec3, DVec3, [DVec3; 2]);

/// [`sample_view`] from the corners' data (the axes computed once per cached point
/// and frame by [`pixel_view_step`]).
#[inline(always)]
pub(super) fn sample_view_in(corners: &[Corner; 3], b: [f64; 2], eye: DVec3) -> Option<SampleView> {
    let weights = [1.0 - b[0] - b[1], b[0], b[1]];
    let (mut x, mut n) = (DVec3::ZERO, DVec3::ZERO);
    for ((p, nv, _), &w) in corners.iter().zip(&weights) {
        x += w * *p;
        n += w * *nv;
    }
    let n = n.try_normalize()?;
    let wo = (eye - x).try_normalize()?;
    let cos_o = n.dot(wo);
    if cos_o <= 0.0 {
        return None;
    }
    let tangential = wo - n * cos_o;
    let len = tangential.length();
    let t = if len < VIEW_TANGENT_EPSILON { Frame::from_normal(n).t } else { tangential / len };
    // The azimuth of `t` carried to corner i's tangent plane: the projection
    // `t − n_i (n_i·t)` has the same components along the corner's (t_i,
    // b_i) as `t` itself, as both axes are orthogonal to `n_i`.
    let azimuths = corners.map(|(_, _, [ti, bi])| {
        let (c, s) = (t.dot(ti), t.dot(bi));
        let r = (c * c + s * s).sqrt();
        if r > VIEW_TANGENT_EPSILON {
            let inv = 1.0 / r;
            (c * inv, s * inv)
        } else {
            (1.0, 0.0)
        }
    });
    Some(SampleView { theta_o: safe_acos(cos_o), weights, azimuths })
}

/// Rows of pixels per parallel work item of [`pixel_view_step`].
pub const PIXEL_ROWS: usize = 4;

/// The per-pixel view step: the image of the samples of `hits` (located in
/// `triangles`, the shading triangles), shaded as `shading` says, from the
/// light cache — which must hold every corner of every hit triangle — the
/// BRDF tables and the lights' radiance; pixels are filter-weighted sums
/// of their samples, alpha as in vertex mode. Radiance is clamped at zero
/// per evaluation. Deterministic for any thread count (each pixel depends
/// on its own samples only).
///
/// # Errors
/// As [`super::view_step`]: missing or low-order BRDF tables, lights other
/// than the cache's, or a corner the cache does not hold.
pub fn pixel_view_step(
    points: ShadingPoints<'_>,
    triangles: &[[u32; 3]],
    tables: &[Arc<BrdfShTable>],
    lights: &[PolygonLight],
    cache: &LightCache,
    eye: DVec3,
    hits: &PrimaryHits,
    shading: SampleShading,
    out: &mut Image,
) -> Result<(), RenderError> {
    check_view(points, tables, lights, cache)?;
    let (w, h) = (hits.width(), hits.height());
    if out.width != w || out.height != h {
        *out = Image::new(w, h);
    }
    let le: Vec<[f64; 3]> = lights.iter().map(PolygonLight::radiance).collect();
    // Per cached point (slot), not per point: only they can be corners.
    let axes: Vec<[DVec3; 2]> = cache.points.par_iter().map(|&p| tangent_axes(points.normals[p as usize])).collect();
    let missing = AtomicU32::new(u32::MAX);
    let rows = w.max(1) * PIXEL_ROWS;
    let view =
        PixelView { points, triangles, tables, cache, eye, le: &le, axes: &axes, hits, shading, missing: &missing };
    out.pixels
        .par_chunks_mut(rows)
        .zip(out.alpha.par_chunks_mut(rows))
        .enumerate()
        .for_each(|(c, (pixels, alpha))| dispatch(PixelRows { view: &view, pixels, alpha, first: c * rows }));
    match missing.into_inner() {
        u32::MAX => Ok(()),
        p => Err(RenderError::NotCached(p)),
    }
}

/// What every work item of [`pixel_view_step`] reads.
struct PixelView<'a> {
    points: ShadingPoints<'a>,
    triangles: &'a [[u32; 3]],
    tables: &'a [Arc<BrdfShTable>],
    cache: &'a LightCache,
    eye: DVec3,
    /// Radiance of each light.
    le: &'a [[f64; 3]],
    /// [`tangent_axes`] of every cached point, by slot.
    axes: &'a [[DVec3; 2]],
    hits: &'a PrimaryHits,
    shading: SampleShading,
    /// The smallest corner the cache lacks (`u32::MAX`: none).
    missing: &'a AtomicU32,
}

/// One work item of [`pixel_view_step`]: a band of pixel rows, as a
/// [`Kernel`] so the shading runs fused where the CPU allows
/// ([`polylight_math::simd`]).
struct PixelRows<'a, 'v> {
    view: &'v PixelView<'a>,
    pixels: &'v mut [[f32; 3]],
    alpha: &'v mut [f32],
    /// Index of the band's first pixel.
    first: usize,
}

impl Kernel for PixelRows<'_, '_> {
    type Output = ();

    #[inline(always)]
    fn run<M: Madd>(self) {
        let PixelRows { view: v, pixels, alpha, first } = self;
        let cache = v.cache;
        let order = cache.order();
        let (nl, n2) = (v.le.len(), order * order);
        let stride = nl * n2;
        let coeffs = &cache.coeffs;
        let (positions, normals) = (v.points.positions, v.points.normals);
        // The evaluations of one pixel (`group_samples`).
        let mut groups: Vec<Group> = Vec::with_capacity(v.hits.samples());
        for (j, (px, a)) in pixels.iter_mut().zip(alpha.iter_mut()).enumerate() {
            let samples = v.hits.pixel(first + j);
            let mut acc = [0.0f64; 3];
            let cover = group_samples(samples, v.shading, &mut groups);
            for g in &groups {
                let tri = v.triangles[g.triangle as usize];
                let (Some(s0), Some(s1), Some(s2)) = (cache.slot(tri[0]), cache.slot(tri[1]), cache.slot(tri[2]))
                else {
                    let first = tri.into_iter().find(|&p| cache.slot(p).is_none()).unwrap_or(0);
                    v.missing.fetch_min(first, Ordering::Relaxed);
                    continue;
                };
                let Some(b) = g.centroid() else { continue };
                let slots = [s0, s1, s2];
                let corner_data: [Corner; 3] =
                    std::array::from_fn(|i| (positions[tri[i] as usize], normals[tri[i] as usize], v.axes[slots[i]]));
                let Some(view) = sample_view_in(&corner_data, b, v.eye) else { continue };
                let table = &v.tables[v.points.materials[tri[0] as usize] as usize];
                let (t0, t1, u) = table.interpolation(view.theta_o);
                let (fa, fb) = (table.bin_coeffs_m_nonneg(t0), table.bin_coeffs_m_nonneg(t1));
                let mut l = [0.0f64; 3];
                for (j, le) in v.le.iter().enumerate() {
                    if slots.iter().all(|&s| !cache.lit[s * nl + j]) {
                        continue;
                    }
                    let corners: [ViewCorner<'_>; 3] = std::array::from_fn(|i| ViewCorner {
                        weight: view.weights[i],
                        azimuth: view.azimuths[i],
                        s: &coeffs[slots[i] * stride + j * n2..][..n2],
                    });
                    let r = shade_view_corners_with::<M, 3>(order, &corners, fa, fb, u);
                    for c in 0..3 {
                        l[c] = M::madd(le[c], r[c], l[c]);
                    }
                }
                for c in 0..3 {
                    acc[c] = M::madd(g.weight, l[c].max(0.0), acc[c]);
                }
            }
            *px = acc.map(|v| v as f32);
            *a = cover;
        }
    }
}

/// Groups the samples of one pixel into `groups` (cleared first), one per
/// evaluation of [`pixel_view_step`]: every sample that hits a triangle its
/// own group ([`SampleShading::PerSample`]), or one group per triangle hit,
/// in the order of their first samples ([`SampleShading::PerTriangle`]).
/// Returns the pixel's coverage: the summed weight of its samples that hit.
pub(super) fn group_samples(samples: &[SampleHit], shading: SampleShading, groups: &mut Vec<Group>) -> f32 {
    groups.clear();
    let mut cover = 0.0f32;
    for hit in samples.iter().filter(|s| s.triangle != SampleHit::MISS) {
        cover += hit.weight;
        let (w, b) = (f64::from(hit.weight), hit.barycentric.map(f64::from));
        let same = match shading {
            SampleShading::PerTriangle => groups.iter_mut().find(|g| g.triangle == hit.triangle),
            SampleShading::PerSample => None,
        };
        match same {
            Some(g) => g.add(w, b),
            None => groups.push(Group { triangle: hit.triangle, weight: w, first: b, sum: b.map(|b| w * b), n: 1 }),
        }
    }
    cover
}

/// The samples of one pixel shaded by one evaluation ([`pixel_view_step`]).
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Group {
    pub(super) triangle: u32,
    /// Summed filter weight.
    pub(super) weight: f64,
    /// The first sample's barycentrics (the evaluation point of a group of
    /// one, bit for bit).
    first: [f64; 2],
    /// `Σ w·b`.
    sum: [f64; 2],
    n: u32,
}

impl Group {
    fn add(&mut self, w: f64, b: [f64; 2]) {
        self.weight += w;
        self.sum[0] += w * b[0];
        self.sum[1] += w * b[1];
        self.n += 1;
    }

    /// Where the group is shaded: its sample, or the weighted mean of its
    /// samples (`None` when they all weigh nothing: they add nothing).
    pub(super) fn centroid(&self) -> Option<[f64; 2]> {
        if self.n == 1 {
            return Some(self.first);
        }
        (self.weight > 0.0).then(|| self.sum.map(|s| s / self.weight))
    }
}

#[cfg(test)]
mod tests;
