//! The Monte Carlo reference for direct lighting from polygon lights
//! (`docs/method.md` §7).
//!
//! At a surface point `x` with normal `n`, viewed from `ωo`:
//!
//! `L_o = Σ_lights L_e ∫_P V(x, ω) f_r(ωo, ω) max(0, n·ω) dω`
//!
//! estimated per light with directions drawn uniformly in solid angle over
//! the spherical polygon of the light ([`SphericalPolygonSampler`], pdf
//! `1/Ω`), stratified on a `√N × √N` jittered grid of `(u, v)`, the BRDF
//! evaluated directly ([`Brdf::eval`] in the local frame `z = n`), and one
//! shadow ray per sample towards the sampled light point. No clamping, no
//! other bias.
//!
//! * Visibility ([`Visibility`]): by default shadow rays stop (a relative
//!   [`LIGHT_PLANE_MARGIN`]) before the sampled light point — the physical
//!   definition, which the BSPVT and SH visibility share through their plane
//!   layers (`docs/method.md` §2.6, §7.1); the paper's variant sends them to
//!   infinity with the emitters excluded from the occluders.
//! * One-sided lights contribute nothing at points behind them.
//! * Determinism: sample `s` of pixel (or vertex) `i` draws its jitter from
//!   `Pcg32::from_key(&[i, s, seed])`, two numbers per light in scene order,
//!   so every pixel is a pure function of `(scene, spp, seed)` and parallel
//!   loops give bit-identical results for any thread count.
//! * Error estimate: the per-point variance of the mean is `s²/N` with `s²`
//!   the sample variance over the `N` stratified samples (Welford). For a
//!   stratified estimator this over-estimates the true variance, so tests
//!   that accept within `kσ` of it are conservative, not biased towards
//!   passing a wrong mean.
//! * Shading normals are used as given: a point whose shading normal faces
//!   away from the viewer (`n·ωo ≤ 0`) gets `L_o = 0`, exactly as the
//!   per-vertex methods would see it.

use glam::DVec3;
use polylight_math::frame::Frame;
use polylight_math::rng::Pcg32;
use rayon::prelude::*;

use crate::brdf::Brdf;
use crate::progress::Progress;
use crate::render::film::{FilmSettings, Image, PixelFilter, PrimaryHits, view_direction};
use crate::sampling::SphericalPolygonSampler;
use crate::scene::Scene;
use crate::visibility::light_plane::LIGHT_PLANE_MARGIN;

/// Version of the estimator's results: bump whenever a change makes the
/// same settings give other pixels (caches of reference images key on it).
pub const REFERENCE_VERSION: u32 = 2;

/// Which geometry blocks a shadow ray: the visibility definition of every
/// method (the engine's SH methods read the same setting,
/// `visibility::light_plane`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Visibility {
    /// Rays to infinity (emitters excluded): the paper's definition, which
    /// lets geometry behind a light block it.
    ToInfinity,
    /// Rays stop at the light (physically exact): only geometry between a
    /// point and the light blocks it. The default.
    #[default]
    ToLight,
}

impl Visibility {
    /// Every definition.
    pub const ALL: [Self; 2] = [Self::ToInfinity, Self::ToLight];

    /// `"infinity"` / `"light"` (the CLI's names).
    #[must_use]
    pub fn name(&self) -> &'static str {
        match self {
            Self::ToInfinity => "infinity",
            Self::ToLight => "light",
        }
    }
}

/// An unknown visibility name.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown visibility `{0}` (expected infinity or light)")]
pub struct UnknownVisibility(pub String);

impl std::str::FromStr for Visibility {
    type Err = UnknownVisibility;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::ALL.into_iter().find(|m| m.name() == s).ok_or_else(|| UnknownVisibility(s.to_string()))
    }
}

/// Settings of the reference renderer.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReferenceSettings {
    /// Samples per pixel (or vertex) and per light; a perfect square
    /// (`√N × √N` strata).
    pub spp: u32,
    /// Seed of the sample streams.
    pub seed: u64,
    /// Shadow-ray definition.
    pub visibility: Visibility,
}

impl Default for ReferenceSettings {
    fn default() -> Self {
        Self { spp: 1024, seed: 0, visibility: Visibility::ToLight }
    }
}

/// Invalid settings.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ReferenceError {
    /// `spp` not a positive perfect square.
    #[error("samples per pixel must be a positive perfect square (stratified √N × √N), got {0}; nearest: {1}")]
    SppNotSquare(u32, u32),
}

/// Counters of a reference run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ReferenceStats {
    /// Primary rays traced.
    pub primary_rays: u64,
    /// Points shaded (covered pixels or seen vertices).
    pub shaded_points: u64,
    /// Shadow rays traced (samples whose BRDF·cosine was zero cast none).
    pub shadow_rays: u64,
}

/// A Monte Carlo estimate at one point.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Estimate {
    /// Mean outgoing radiance per channel.
    pub mean: [f64; 3],
    /// Estimated variance of the mean per channel.
    pub variance_of_mean: [f64; 3],
    /// Shadow rays cast.
    pub shadow_rays: u64,
}

/// A reference image with its per-pixel error estimate.
#[derive(Debug, Clone, PartialEq)]
pub struct ReferenceImage {
    /// Linear RGB radiance and coverage.
    pub image: Image,
    /// Per-pixel variance of the mean (per-pixel mode) — zero in per-vertex
    /// mode, where errors are interpolated (see [`PerVertexReference`]).
    pub variance: Vec<[f32; 3]>,
    /// Counters.
    pub stats: ReferenceStats,
}

/// The per-vertex reference: estimates at the seen vertices, and the image
/// formed from them by the shared interpolation.
#[derive(Debug, Clone, PartialEq)]
pub struct PerVertexReference {
    /// Outgoing radiance towards the eye at every global vertex (zero for
    /// vertices not seen by any pixel).
    pub vertex_radiance: Vec<[f64; 3]>,
    /// Variance of the mean at every global vertex.
    pub vertex_variance: Vec<[f64; 3]>,
    /// The image formed by [`PrimaryHits::gather`].
    pub image: ReferenceImage,
}

/// `√spp`, or an error naming the nearest valid count.
///
/// # Errors
/// [`ReferenceError::SppNotSquare`].
pub fn strata(spp: u32) -> Result<u32, ReferenceError> {
    let k = (f64::from(spp)).sqrt().round() as u32;
    if spp == 0 || k * k != spp {
        let k = k.max(1);
        return Err(ReferenceError::SppNotSquare(spp, k * k));
    }
    Ok(k)
}

/// A surface point ready for light samples: its frame, the view direction
/// in it, and a sampler per light that reaches it.
struct Shading<'a> {
    frame: Frame,
    wo_local: DVec3,
    samplers: Vec<Option<SphericalPolygonSampler>>,
    brdf: &'a dyn Brdf,
    origin_for: &'a dyn Fn(DVec3) -> DVec3,
}

impl<'a> Shading<'a> {
    /// `None` when the point faces away from the viewer or no light reaches it.
    fn new(
        scene: &Scene,
        position: DVec3,
        normal: DVec3,
        wo: DVec3,
        brdf: &'a dyn Brdf,
        origin_for: &'a dyn Fn(DVec3) -> DVec3,
    ) -> Option<Self> {
        let frame = Frame::from_normal(normal);
        let wo_local = frame.to_local(wo);
        if wo_local.z <= 0.0 {
            return None;
        }
        let samplers: Vec<Option<SphericalPolygonSampler>> = scene
            .lights()
            .iter()
            .map(|l| if l.illuminates(position) { SphericalPolygonSampler::new(l.vertices(), position) } else { None })
            .collect();
        if samplers.iter().all(Option::is_none) {
            return None;
        }
        Some(Self { frame, wo_local, samplers, brdf, origin_for })
    }

    /// Sample `s` of `strata²` (stratum `(s mod k, s div k)` of the light
    /// samples): one direction per light, jittered by the stream of
    /// `(key, s, seed)`; the radiance estimate and the shadow rays cast.
    fn sample(&self, scene: &Scene, key: u64, s: u32, strata: u32, settings: &ReferenceSettings) -> ([f64; 3], u64) {
        let mut rng = Pcg32::from_key(&[key, u64::from(s), settings.seed]);
        let inv_k = 1.0 / f64::from(strata);
        let (i, j) = (f64::from(s % strata), f64::from(s / strata));
        let mut x = [0.0_f64; 3];
        let mut rays = 0;
        for (light, sampler) in scene.lights().iter().zip(&self.samplers) {
            let u = [(i + rng.next_f64()) * inv_k, (j + rng.next_f64()) * inv_k];
            let Some(sampler) = sampler else { continue };
            let Some(ls) = sampler.sample(u) else {
                continue;
            };
            if ls.pdf_sa.is_nan() || ls.pdf_sa <= 0.0 {
                continue;
            }
            let wi_local = self.frame.to_local(ls.direction);
            if wi_local.z <= 0.0 {
                continue;
            }
            let f = self.brdf.eval(self.wo_local, wi_local);
            if f.iter().all(|c| *c == 0.0) {
                continue;
            }
            let t_max = match settings.visibility {
                Visibility::ToInfinity => f64::INFINITY,
                Visibility::ToLight => ls.distance * (1.0 - LIGHT_PLANE_MARGIN),
            };
            rays += 1;
            if scene.geometry().occluded((self.origin_for)(ls.direction), ls.direction, t_max) {
                continue;
            }
            let w = wi_local.z / ls.pdf_sa;
            let le = light.radiance();
            for c in 0..3 {
                x[c] += le[c] * f[c] * w;
            }
        }
        (x, rays)
    }
}

/// Estimates `L_o` at a point with `strata²` stratified light samples.
/// `origin_for(dir)` gives the (offset) shadow ray origin for a direction;
/// `key` is the pixel or vertex index.
#[must_use]
pub fn estimate(
    scene: &Scene,
    position: DVec3,
    normal: DVec3,
    wo: DVec3,
    brdf: &dyn Brdf,
    origin_for: &dyn Fn(DVec3) -> DVec3,
    key: u64,
    strata: u32,
    settings: &ReferenceSettings,
) -> Estimate {
    let mut est = Estimate::default();
    let Some(point) = Shading::new(scene, position, normal, wo, brdf, origin_for) else { return est };
    let n = strata * strata;
    // Welford's online mean and M2 (sum of squared deviations).
    let mut mean = [0.0_f64; 3];
    let mut m2 = [0.0_f64; 3];
    for s in 0..n {
        let (x, rays) = point.sample(scene, key, s, strata, settings);
        est.shadow_rays += rays;
        let count = f64::from(s + 1);
        for c in 0..3 {
            let d = x[c] - mean[c];
            mean[c] += d / count;
            m2[c] += d * (x[c] - mean[c]);
        }
    }
    est.mean = mean;
    if n > 1 {
        let nf = f64::from(n);
        est.variance_of_mean = m2.map(|v| v / (nf - 1.0) / nf);
    }
    est
}

/// One pixel of the filtered reference: `k²` samples, sample `s` in light
/// stratum `s` and in pixel stratum `perm[s]` (a per-pixel shuffle, so the
/// two stratifications are independent), each with its own primary ray; the
/// filter-weighted mean, its variance (delta method), the alpha and the
/// shadow rays.
fn filtered_pixel(
    scene: &Scene,
    film: &FilmSettings,
    pixel: (usize, usize),
    k: u32,
    settings: &ReferenceSettings,
) -> (Estimate, f32) {
    let cam = scene.camera();
    let g = scene.geometry();
    let i = (pixel.1 * cam.width() + pixel.0) as u64;
    let n = k * k;
    let mut perm: Vec<u32> = (0..n).collect();
    let mut rng = Pcg32::from_key(&[i, settings.seed, PIXEL_PERMUTATION_STREAM]);
    for a in (1..perm.len()).rev() {
        let b = (rng.next_f64() * (a + 1) as f64) as usize;
        perm.swap(a, b.min(a));
    }
    let mut values = Vec::with_capacity(n as usize);
    let (mut wsum, mut hit_w, mut rays) = (0.0, 0.0, 0u64);
    for s in 0..n {
        let ([dx, dy], w) = film.sample(k, i, s, perm[s as usize]);
        wsum += w;
        let d = cam.direction(pixel.0 as f64 + 0.5 + dx, pixel.1 as f64 + 0.5 + dy);
        let Some(sp) = g.intersect(cam.eye(), d) else {
            values.push((w, [0.0; 3]));
            continue;
        };
        hit_w += w;
        let brdf = scene.materials()[sp.material as usize].brdf.as_ref();
        let origin_for = |dir: DVec3| g.surface_ray_origin(&sp, dir);
        let x = Shading::new(scene, sp.position, sp.normal, -d, brdf, &origin_for).map_or([0.0; 3], |p| {
            let (x, r) = p.sample(scene, i, s, k, settings);
            rays += r;
            x
        });
        values.push((w, x));
    }
    let mut est = Estimate { shadow_rays: rays, ..Estimate::default() };
    if wsum > 0.0 {
        for c in 0..3 {
            let mean = values.iter().map(|(w, x)| w * x[c]).sum::<f64>() / wsum;
            est.mean[c] = mean;
            est.variance_of_mean[c] =
                values.iter().map(|(w, x)| (w * (x[c] - mean)).powi(2)).sum::<f64>() / (wsum * wsum);
        }
    }
    (est, if wsum > 0.0 { (hit_w / wsum) as f32 } else { 0.0 })
}

/// Key component of the per-pixel shuffle of pixel strata.
const PIXEL_PERMUTATION_STREAM: u64 = 0x5045_524d; // "PERM"

/// Per-pixel reference over the film's pixel filter: with
/// [`PixelFilter::Point`] the primary ray through each pixel centre and
/// [`estimate`] at the hit; otherwise every sample of `settings.spp` has its
/// own sub-pixel position (stratified over the filter's support jointly with
/// the light samples) and primary ray, and the pixel is their filter-weighted
/// mean (`film.samples` is not used: the reference's samples are its
/// positions). Runs on the current rayon pool; bit-identical for any thread
/// count. Progress: one stage, `pixels`, counting rows' pixels.
///
/// # Errors
/// Invalid settings.
pub fn render_per_pixel(
    scene: &Scene,
    settings: &ReferenceSettings,
    film: &FilmSettings,
    progress: &dyn Progress,
) -> Result<ReferenceImage, ReferenceError> {
    let k = strata(settings.spp)?;
    let cam = scene.camera();
    let (w, h) = (cam.width(), cam.height());
    progress.stage("pixels", (w * h) as u64);
    let rows: Vec<Vec<Option<(Estimate, f32)>>> = (0..h)
        .into_par_iter()
        .map(|y| {
            let row = (0..w)
                .map(|x| {
                    if film.filter != PixelFilter::Point {
                        return Some(filtered_pixel(scene, film, (x, y), k, settings));
                    }
                    let d = cam.pixel_direction(x, y);
                    let g = scene.geometry();
                    let sp = g.intersect(cam.eye(), d)?;
                    let brdf = scene.materials()[sp.material as usize].brdf.as_ref();
                    let origin_for = |dir: DVec3| g.surface_ray_origin(&sp, dir);
                    let e =
                        estimate(scene, sp.position, sp.normal, -d, brdf, &origin_for, (y * w + x) as u64, k, settings);
                    Some((e, 1.0))
                })
                .collect();
            progress.inc(w as u64);
            row
        })
        .collect();
    let mut image = Image::new(w, h);
    let mut variance = vec![[0.0_f32; 3]; w * h];
    let primary = if film.filter == PixelFilter::Point { 1 } else { u64::from(settings.spp) };
    let mut stats = ReferenceStats { primary_rays: (w * h) as u64 * primary, ..ReferenceStats::default() };
    for (i, e) in rows.into_iter().flatten().enumerate() {
        if let Some((e, alpha)) = e {
            image.pixels[i] = e.mean.map(|v| v as f32);
            image.alpha[i] = alpha;
            variance[i] = e.variance_of_mean.map(|v| v as f32);
            stats.shaded_points += u64::from(alpha > 0.0);
            stats.shadow_rays += e.shadow_rays;
        }
    }
    Ok(ReferenceImage { image, variance, stats })
}

/// Per-vertex reference (`docs/method.md` §7.6): [`estimate`] at every vertex
/// seen by some pixel, with `ωo` towards the eye and the vertex normal, then
/// the shared image formation [`PrimaryHits::gather`]. Progress: one stage,
/// `shading points`, counting the seen points.
///
/// # Errors
/// Invalid settings.
pub fn render_per_vertex(
    scene: &Scene,
    hits: &PrimaryHits,
    settings: &ReferenceSettings,
    progress: &dyn Progress,
) -> Result<PerVertexReference, ReferenceError> {
    let k = strata(settings.spp)?;
    let eye = scene.camera().eye();
    let sm = scene.shading();
    let seen = hits.visible_vertices(sm.triangles(), sm.len());
    progress.stage("shading points", seen.iter().filter(|s| **s).count() as u64);
    let estimates: Vec<Estimate> = (0..sm.len())
        .into_par_iter()
        .with_min_len(64)
        .map(|v| {
            if !seen[v] {
                return Estimate::default();
            }
            let p = sm.positions()[v];
            let material = sm.materials()[v] as usize;
            let brdf = scene.materials()[material].brdf.as_ref();
            let origin_for = |dir: DVec3| sm.ray_origin_towards(v, dir);
            let e =
                estimate(scene, p, sm.normals()[v], view_direction(eye, p), brdf, &origin_for, v as u64, k, settings);
            progress.inc(1);
            e
        })
        .collect();
    let vertex_radiance: Vec<[f64; 3]> = estimates.iter().map(|e| e.mean).collect();
    let vertex_variance: Vec<[f64; 3]> = estimates.iter().map(|e| e.variance_of_mean).collect();
    let radiance_f32: Vec<[f32; 3]> = vertex_radiance.iter().map(|l| l.map(|v| v as f32)).collect();
    let image = hits.gather(sm.triangles(), &radiance_f32);
    let stats = ReferenceStats {
        primary_rays: hits.hits().len() as u64,
        shaded_points: seen.iter().filter(|s| **s).count() as u64,
        shadow_rays: estimates.iter().map(|e| e.shadow_rays).sum(),
    };
    let n = image.pixels.len();
    Ok(PerVertexReference {
        vertex_radiance,
        vertex_variance,
        image: ReferenceImage { image, variance: vec![[0.0; 3]; n], stats },
    })
}
