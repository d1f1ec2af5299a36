//! Analytic unshadowed shading times a stochastic shadow ratio (Heitz,
//! Hill & McGuire 2018, "Combining analytic direct illumination and
//! stochastic shadows"), and the hybrid of it with the BSPVT
//! (`docs/method.md` §9).
//!
//! Per light `j` and shading evaluation (a point in vertex shading, a
//! triangle's samples of a pixel or one sample in the per-pixel modes):
//!
//! `L = Σ_j L_e,j · max(0, U_j) · R_j`,  `R_j ≈ ∫_P V g / ∫_P g`,
//! `g = f_r(ωo, ω) max(0, n·ω)`
//!
//! with `U_j` the unshadowed light step of the light (the SH polygon
//! integral dotted with the BRDF, exact but for the order n truncation) and
//! `R_j` the ratio of shadowed to unshadowed radiance, estimated with the
//! *same* samples in numerator and denominator, so that it is exact (no
//! noise) wherever the light is wholly visible or wholly blocked.
//!
//! **Sampling** ([`light_ratio`]): `S` shadow rays per light, towards
//! directions stratified over the light's solid angle (the reference's
//! sampler, [`SphericalPolygonSampler`]: a `k × k` jittered grid when
//! `S = k²`, else `S` Latin-hypercube strata), each weighted by
//! `g/p` in numerator and denominator: `R_c = Σ_s V_s g_c,s/p_s / Σ_s
//! g_c,s/p_s`. Resampling the directions in proportion to `g` (importance
//! resampling of 1–8 candidates per ray) was measured and not kept: on the
//! paper's dragon (a diffuse-dominated stand-in) and on a gold metallic-paint
//! dragon the picks lose the strata, and a shadow edge sampled by strata
//! converges faster than one sampled by the lobe (`docs/method.md` §9.2).
//! The estimator is consistent (biased for finite `S`, as every ratio
//! estimator).
//!
//! **Hybrid** ([`RatioMode::Hybrid`]): the BSPVT's analytic visibility
//! where the trees are trustworthy, corrected by rays where they are not. A
//! triangle's corners are trusted when they agree about the visible part of
//! every light: the visible fractions `v_i = s^V_i,00 / s^U_i,00` (the DC
//! coefficients of the BSPVT's and the unshadowed light vectors: visible
//! over whole solid angle) differ by at most [`HYBRID_SPREAD`]; it is then
//! shaded by the BSPVT alone, `B_j`. Elsewhere the trees are a control
//! variate of the rays: `L_j = B_j + max(0, U_j)·(R_j − T_j)`, with `T_j` the
//! same weighted mean as `R_j` of the trees' own visibility at the picked
//! light points (each corner's leaf value in its direction to the point,
//! blended with the barycentrics). The correction removes the trees' error
//! in expectation, and its noise is that of `V − V_tree`: none where the
//! rays agree with the leaves. In vertex shading a point pays for rays when
//! any triangle around it is untrusted; its own tree is the control.
//!
//! **Determinism.** The stream of light `j` at evaluation `g` of pixel (or
//! point) `i` is `Pcg32::from_key(&[i, g, j, seed, RATIO_STREAM])`: every
//! evaluation is a pure function of the scene and settings, and frames are
//! bit-identical for any thread count.

use super::{LightCache, RenderError, ShadingPoints, check_view};
use crate::brdf::Brdf;
use crate::brdf::sh_projection::BrdfShTable;
use crate::methods::sh::{ViewCorner, shade_view, shade_view_corners, view_angles};
use crate::render::film::{Image, PrimaryHits};
use crate::render::pixel::{Corner, SampleShading, SampleView, group_samples, sample_view_in, tangent_axes};
use crate::render::reference::Visibility;
use crate::sampling::SphericalPolygonSampler;
use crate::scene::Scene;
use crate::scene::geometry::offset_ray_origin;
use crate::scene::light::PolygonLight;
use crate::visibility::LightVisibility;
use crate::visibility::light_plane::LIGHT_PLANE_MARGIN;
use glam::DVec3;
use polylight_math::frame::Frame;
use polylight_math::rng::Pcg32;
use rayon::prelude::*;
use smallvec::SmallVec;
use std::sync::Arc;
use std::sync::atomic::{AtomicU32, Ordering};

/// Most spread of the corners' visible fractions of a light for which
/// [`RatioMode::Hybrid`] trusts a triangle's trees (module docs): 2 % of the
/// light, about the step of a tree leaf's mean visibility at the default
/// cube-map resolution.
pub const HYBRID_SPREAD: f64 = 0.02;

/// Unshadowed DC coefficients below this are no light: the corner's
/// visible fraction counts as 1 (nothing to disagree about).
pub const NO_LIGHT_DC: f64 = 1e-12;

/// Key component that keeps the ratio's streams apart from the film's and
/// the reference's (which use the same pixel and point ids).
const RATIO_STREAM: u64 = 0x5241_5449; // "RATI"

/// Shadow rays of the ratio estimator.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ShadowRays {
    /// Rays per light and evaluation (`S ≥ 1`).
    pub rays: u32,
    /// Seed of the streams.
    pub seed: u64,
    /// Where a shadow ray stops (the reference's definition).
    pub visibility: Visibility,
}

/// Which evaluations pay for rays.
#[derive(Debug, Clone, Copy)]
pub enum RatioMode<'a> {
    /// Every evaluation pays for rays: the ratio estimator of Heitz et al.
    Ratio,
    /// The BSPVT (its light cache, of the same order and lights, and its
    /// trees), corrected by rays with the trees as control variate where a
    /// triangle's corners disagree (module docs).
    Hybrid(&'a LightCache, LightVisibility<'a>),
}

/// Counters of a ratio view step.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RatioStats {
    /// Evaluations shaded (points, or pixel groups).
    pub evaluations: u64,
    /// Evaluations that cast shadow rays.
    pub ray_evaluations: u64,
    /// Shadow rays cast.
    pub shadow_rays: u64,
}

impl RatioStats {
    fn add(self, o: Self) -> Self {
        Self {
            evaluations: self.evaluations + o.evaluations,
            ray_evaluations: self.ray_evaluations + o.ray_evaluations,
            shadow_rays: self.shadow_rays + o.shadow_rays,
        }
    }
}

/// What [`light_ratio`] estimated.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RatioEstimate {
    /// `R_c`: the ratio of the rays' visibility, per channel.
    pub ratio: [f64; 3],
    /// `T_c`: the same weighted mean of the control visibility at the
    /// picked light points (0 without a control).
    pub control: [f64; 3],
    /// Rays cast.
    pub rays: u64,
}

/// The shadow ratio `R_c` of `light` at the point `x` with shading frame
/// `frame`, seen from `wo_local` (in `frame`), for `brdf` (module docs);
/// `origin_for(dir)` is the offset ray origin, `key` the stream's
/// `[evaluation id, group, light]`, and `control(q)`, if given, a
/// visibility model of the light point `q` whose ratio over the same picks
/// is returned too (the hybrid's trees). Zero when no candidate carries any
/// of the integrand (the light is then below the horizon or outside the
/// BRDF's support).
#[allow(clippy::too_many_arguments)]
#[must_use]
pub fn light_ratio(
    scene: &Scene,
    light: &PolygonLight,
    x: DVec3,
    frame: &Frame,
    wo_local: DVec3,
    brdf: &dyn Brdf,
    origin_for: &dyn Fn(DVec3) -> DVec3,
    control: Option<&dyn Fn(DVec3) -> f64>,
    key: [u64; 3],
    rays: &ShadowRays,
) -> RatioEstimate {
    let zero = RatioEstimate::default();
    if rays.rays == 0 || !light.illuminates(x) {
        return zero;
    }
    let Some(sampler) = SphericalPolygonSampler::new(light.vertices(), x) else { return zero };
    let n = rays.rays;
    let mut rng = Pcg32::from_key(&[key[0], key[1], key[2], rays.seed, RATIO_STREAM]);
    // Strata: a k × k jittered grid when S = k², else S Latin-hypercube
    // strata (one sample per row and per column of an S × S grid).
    let k = f64::from(n).sqrt().round() as u32;
    let square = k * k == n;
    let mut columns: SmallVec<[u32; 64]> = (0..n).collect();
    if !square {
        for a in (1..columns.len()).rev() {
            let b = ((rng.next_f64() * (a + 1) as f64) as usize).min(a);
            columns.swap(a, b);
        }
    }
    let (mut num, mut den, mut tree, mut cast) = ([0.0f64; 3], [0.0f64; 3], [0.0f64; 3], 0u64);
    for s in 0..n {
        let (xi, eta) = (rng.next_f64(), rng.next_f64());
        let u = if square {
            [(f64::from(s % k) + xi) / f64::from(k), (f64::from(s / k) + eta) / f64::from(k)]
        } else {
            [(f64::from(s) + xi) / f64::from(n), (f64::from(columns[s as usize]) + eta) / f64::from(n)]
        };
        let Some(ls) = sampler.sample(u) else { continue };
        if !positive_finite(ls.pdf_sa) {
            continue;
        }
        let wi = frame.to_local(ls.direction);
        if wi.z <= 0.0 {
            continue;
        }
        // The sample's weight g / p per channel (the light's radiance, a
        // constant, cancels in the ratio).
        let g = brdf.eval(wo_local, wi).map(|c| c * wi.z / ls.pdf_sa);
        if !g.iter().any(|&c| positive_finite(c)) {
            continue;
        }
        cast += 1;
        let t_max = match rays.visibility {
            Visibility::ToInfinity => f64::INFINITY,
            Visibility::ToLight => ls.distance * (1.0 - LIGHT_PLANE_MARGIN),
        };
        let visible = !scene.geometry().occluded(origin_for(ls.direction), ls.direction, t_max);
        let v_t = control.map_or(0.0, |c| c(x + ls.distance * ls.direction));
        for ch in 0..3 {
            den[ch] += g[ch];
            tree[ch] += g[ch] * v_t;
            if visible {
                num[ch] += g[ch];
            }
        }
    }
    let of = |x: [f64; 3]| std::array::from_fn(|ch| if den[ch] > 0.0 { x[ch] / den[ch] } else { 0.0 });
    RatioEstimate { ratio: of(num), control: of(tree), rays: cast }
}

/// `x > 0` and finite (false for NaN).
fn positive_finite(x: f64) -> bool {
    x.is_finite() && x > 0.0
}

/// Visible fraction of light `j` at cache slots `su` (unshadowed) and `sv`
/// (BSPVT): the ratio of their DC coefficients, 1 without light.
fn visible_fraction(u: &LightCache, v: &LightCache, su: usize, sv: usize, j: usize) -> f64 {
    let (nl, n2) = (u.lights(), u.order() * u.order());
    let du = u.coeffs[(su * nl + j) * n2];
    if !u.lit[su * nl + j] || du.abs() <= NO_LIGHT_DC {
        return 1.0;
    }
    if !v.lit[sv * nl + j] {
        return 0.0;
    }
    v.coeffs[(sv * nl + j) * n2] / du
}

/// Whether the corners `tri` disagree about some light by more than
/// [`HYBRID_SPREAD`] (`None`: a corner is not in both caches).
fn corners_disagree(u: &LightCache, v: &LightCache, tri: [u32; 3]) -> Option<bool> {
    let su = [u.slot(tri[0])?, u.slot(tri[1])?, u.slot(tri[2])?];
    let sv = [v.slot(tri[0])?, v.slot(tri[1])?, v.slot(tri[2])?];
    Some((0..u.lights()).any(|j| {
        let f = [0, 1, 2].map(|i| visible_fraction(u, v, su[i], sv[i], j));
        f.iter().fold(f64::NEG_INFINITY, |a, &b| a.max(b)) - f.iter().fold(f64::INFINITY, |a, &b| a.min(b))
            > HYBRID_SPREAD
    }))
}

/// Checks that a hybrid's BSPVT cache serves the same points, order and
/// lights as the unshadowed one.
fn check_hybrid(
    points: ShadingPoints<'_>,
    tables: &[Arc<BrdfShTable>],
    lights: &[PolygonLight],
    unshadowed: &LightCache,
    mode: RatioMode<'_>,
) -> Result<(), RenderError> {
    check_view(points, tables, lights, unshadowed)?;
    if let RatioMode::Hybrid(v, _) = mode {
        check_view(points, tables, lights, v)?;
        if v.order() != unshadowed.order() {
            return Err(RenderError::CacheOrders { unshadowed: unshadowed.order(), bspvt: v.order() });
        }
    }
    Ok(())
}

/// The ratio view step in vertex shading: the radiance towards `eye` of
/// every point of `ids` into `out` (parallel to `ids`), from the unshadowed
/// light cache `unshadowed` and `S` shadow rays per light at the point
/// ([`RatioMode::Ratio`]); with [`RatioMode::Hybrid`] from the BSPVT cache,
/// corrected by the rays with the point's tree as control variate where a
/// triangle of `triangles` around it is untrusted (module docs).
///
/// # Errors
/// As [`super::view_step`], for either cache.
///
/// # Panics
/// If `out` is shorter than `ids`.
#[allow(clippy::too_many_arguments)]
pub fn ratio_view_step(
    scene: &Scene,
    points: ShadingPoints<'_>,
    triangles: &[[u32; 3]],
    tables: &[Arc<BrdfShTable>],
    unshadowed: &LightCache,
    mode: RatioMode<'_>,
    eye: DVec3,
    ids: &[u32],
    rays: &ShadowRays,
    out: &mut [[f32; 3]],
) -> Result<RatioStats, RenderError> {
    let lights = scene.lights();
    check_hybrid(points, tables, lights, unshadowed, mode)?;
    let cached = |c: &LightCache| ids.iter().find(|&&p| c.slot(p).is_none()).copied();
    if let Some(p) = cached(unshadowed).or(match mode {
        RatioMode::Hybrid(v, _) => cached(v),
        RatioMode::Ratio => None,
    }) {
        return Err(RenderError::NotCached(p));
    }
    // Hybrid: the points of an untrusted triangle pay for rays.
    let untrusted: Option<Vec<bool>> = match mode {
        RatioMode::Ratio => None,
        RatioMode::Hybrid(v, _) => {
            let flags: Vec<bool> =
                triangles.par_iter().map(|&tri| corners_disagree(unshadowed, v, tri).unwrap_or(false)).collect();
            let mut mark = vec![false; points.len()];
            for (tri, bad) in triangles.iter().zip(flags) {
                if bad {
                    for &p in tri {
                        mark[p as usize] = true;
                    }
                }
            }
            Some(mark)
        }
    };
    let order = unshadowed.order();
    let (nl, n2) = (lights.len(), order * order);
    let sm = scene.shading();
    // The BSPVT's cache and trees (hybrid).
    let trees = match mode {
        RatioMode::Hybrid(c, vis) => Some((c, vis)),
        RatioMode::Ratio => None,
    };
    let stats = out[..ids.len()]
        .par_chunks_mut(super::POINT_CHUNK)
        .zip(ids.par_chunks(super::POINT_CHUNK))
        .map(|(out, ids)| {
            let mut stats = RatioStats::default();
            for (o, &p) in out.iter_mut().zip(ids) {
                let v = p as usize;
                let x = points.positions[v];
                let frame = Frame::from_normal(points.normals[v]);
                let wo = (eye - x).normalize_or_zero();
                *o = [0.0; 3];
                if frame.n.dot(wo) <= 0.0 {
                    continue;
                }
                stats.evaluations += 1;
                let (theta_o, phi_o) = view_angles(&frame, wo);
                let table = &tables[points.materials[v] as usize];
                let (t0, t1, u) = table.interpolation(theta_o);
                let (fa, fb) = (table.bin_coeffs_m_nonneg(t0), table.bin_coeffs_m_nonneg(t1));
                // Whether this point casts rays.
                let cast = untrusted.as_ref().is_none_or(|mark| mark[v]);
                stats.ray_evaluations += u64::from(cast);
                let brdf = scene.materials()[points.materials[v] as usize].brdf.as_ref();
                let wo_local = frame.to_local(wo);
                let origin_for = |dir: DVec3| sm.ray_origin_towards(v, dir);
                let su = unshadowed.slot(p).expect("checked");
                let mut acc = [0.0f64; 3];
                for (j, light) in lights.iter().enumerate() {
                    let shade = |c: &LightCache| {
                        let s = c.slot(p).expect("checked");
                        if c.lit[s * nl + j] {
                            shade_view(order, &c.coeffs[(s * nl + j) * n2..][..n2], fa, fb, u, phi_o)
                        } else {
                            [0.0; 3]
                        }
                    };
                    let analytic = trees.map(|(c, _)| shade(c));
                    let le = light.radiance();
                    if !cast {
                        let b = analytic.expect("only the hybrid trusts");
                        for ch in 0..3 {
                            acc[ch] += le[ch] * b[ch];
                        }
                        continue;
                    }
                    if !unshadowed.lit[su * nl + j] {
                        continue;
                    }
                    let un = shade(unshadowed);
                    let tree_at = trees.map(|(_, vis)| {
                        let t = &vis.of(j).trees;
                        move |q: DVec3| f64::from(t.visibility(v, q - x))
                    });
                    let control = tree_at.as_ref().map(|f| f as &dyn Fn(DVec3) -> f64);
                    let key = [p.into(), 0, j as u64];
                    let e = light_ratio(scene, light, x, &frame, wo_local, brdf, &origin_for, control, key, rays);
                    stats.shadow_rays += e.rays;
                    for ch in 0..3 {
                        // Ratio: U·R. Hybrid: B + U·(R − T), the trees' error estimated with the same rays.
                        let b = analytic.map_or(0.0, |b| b[ch]);
                        acc[ch] += le[ch] * (b + un[ch].max(0.0) * (e.ratio[ch] - e.control[ch]));
                    }
                }
                *o = acc.map(|a| a.max(0.0) as f32);
            }
            stats
        })
        .reduce(RatioStats::default, RatioStats::add);
    Ok(stats)
}

/// The corners of `tri` for light `j` of cache `c`, weighted and turned as
/// `view` says (`None`: a corner is not cached).
fn view_corners<'c>(c: &'c LightCache, tri: [u32; 3], view: &SampleView, j: usize) -> Option<[ViewCorner<'c>; 3]> {
    let (nl, n2) = (c.lights(), c.order() * c.order());
    let s = [c.slot(tri[0])?, c.slot(tri[1])?, c.slot(tri[2])?];
    Some(std::array::from_fn(|k| ViewCorner {
        weight: view.weights[k],
        azimuth: view.azimuths[k],
        s: &c.coeffs[(s[k] * nl + j) * n2..][..n2],
    }))
}

/// The ratio view step per pixel: as [`super::pixel_view_step`] (the same
/// groups of samples, the same corner blend of the light vectors), with
/// each group's light `j` shaded as `max(0, U_j) · R_j` from the
/// unshadowed cache and `S` shadow rays at the group's point
/// ([`RatioMode::Ratio`]); with [`RatioMode::Hybrid`] as the BSPVT's
/// `B_j`, plus `max(0, U_j) · (R_j − T_j)` where the group's triangle is
/// untrusted (module docs).
///
/// # Errors
/// As [`super::pixel_view_step`], for either cache.
#[allow(clippy::too_many_arguments)]
pub fn ratio_pixel_view_step(
    scene: &Scene,
    points: ShadingPoints<'_>,
    triangles: &[[u32; 3]],
    tables: &[Arc<BrdfShTable>],
    unshadowed: &LightCache,
    mode: RatioMode<'_>,
    eye: DVec3,
    hits: &PrimaryHits,
    shading: SampleShading,
    rays: &ShadowRays,
    out: &mut Image,
) -> Result<RatioStats, RenderError> {
    let lights = scene.lights();
    check_hybrid(points, tables, lights, unshadowed, mode)?;
    let (w, h) = (hits.width(), hits.height());
    if out.width != w || out.height != h {
        *out = Image::new(w, h);
    }
    let order = unshadowed.order();
    let nl = lights.len();
    let axes: Vec<[DVec3; 2]> =
        unshadowed.points.par_iter().map(|&p| tangent_axes(points.normals[p as usize])).collect();
    let missing = AtomicU32::new(u32::MAX);
    let row = w.max(1);
    let stats = out
        .pixels
        .par_chunks_mut(row)
        .zip(out.alpha.par_chunks_mut(row))
        .enumerate()
        .map(|(y, (pixels, alpha))| {
            let mut stats = RatioStats::default();
            let mut groups = Vec::with_capacity(hits.samples());
            for (x, (px, a)) in pixels.iter_mut().zip(alpha.iter_mut()).enumerate() {
                let i = y * row + x;
                *a = group_samples(hits.pixel(i), shading, &mut groups);
                let mut acc = [0.0f64; 3];
                for (g, group) in groups.iter().enumerate() {
                    let tri = triangles[group.triangle as usize];
                    let (Some(s0), Some(s1), Some(s2)) =
                        (unshadowed.slot(tri[0]), unshadowed.slot(tri[1]), unshadowed.slot(tri[2]))
                    else {
                        missing.fetch_min(
                            tri.into_iter().find(|&p| unshadowed.slot(p).is_none()).unwrap_or(0),
                            Ordering::Relaxed,
                        );
                        continue;
                    };
                    let slots = [s0, s1, s2];
                    let Some(b) = group.centroid() else { continue };
                    let corner_data: [Corner; 3] = std::array::from_fn(|k| {
                        (points.positions[tri[k] as usize], points.normals[tri[k] as usize], axes[slots[k]])
                    });
                    let Some(view) = sample_view_in(&corner_data, b, eye) else { continue };
                    stats.evaluations += 1;
                    let material = points.materials[tri[0] as usize] as usize;
                    let table = &tables[material];
                    let (t0, t1, u) = table.interpolation(view.theta_o);
                    let (fa, fb) = (table.bin_coeffs_m_nonneg(t0), table.bin_coeffs_m_nonneg(t1));
                    let corners_of = |c, j| view_corners(c, tri, &view, j);
                    // The BSPVT's cache and trees (hybrid), and whether this group casts rays.
                    let (trees, cast) = match mode {
                        RatioMode::Hybrid(c, vis) => match corners_disagree(unshadowed, c, tri) {
                            Some(disagree) => (Some((c, vis)), disagree),
                            None => {
                                let first = tri.into_iter().find(|&p| c.slot(p).is_none()).unwrap_or(0);
                                missing.fetch_min(first, Ordering::Relaxed);
                                continue;
                            }
                        },
                        RatioMode::Ratio => (None, true),
                    };
                    stats.ray_evaluations += u64::from(cast);
                    let [p0, p1, p2] = tri.map(|p| points.positions[p as usize]);
                    let [w0, w1, w2] = view.weights;
                    let xs = w0 * p0 + w1 * p1 + w2 * p2;
                    let ns =
                        tri.iter().zip(view.weights).map(|(&p, wk)| wk * points.normals[p as usize]).sum::<DVec3>();
                    let frame = Frame::from_normal(ns.normalize());
                    let wo_local = frame.to_local((eye - xs).normalize());
                    let ng = (p1 - p0).cross(p2 - p0).try_normalize().unwrap_or(frame.n);
                    let extent = (p1 - p0).length().max((p2 - p1).length()).max((p0 - p2).length());
                    let origin_for = |dir: DVec3| offset_ray_origin(xs, ng, extent, dir);
                    let brdf = scene.materials()[material].brdf.as_ref();
                    let mut l = [0.0f64; 3];
                    for (j, light) in lights.iter().enumerate() {
                        let analytic = trees
                            .map(|(c, _)| shade_view_corners(order, &corners_of(c, j).expect("checked"), fa, fb, u));
                        let le = light.radiance();
                        if !cast {
                            let b = analytic.expect("only the hybrid trusts");
                            for ch in 0..3 {
                                l[ch] += le[ch] * b[ch];
                            }
                            continue;
                        }
                        if slots.iter().all(|&s| !unshadowed.lit[s * nl + j]) {
                            continue;
                        }
                        let un = shade_view_corners(order, &corners_of(unshadowed, j).expect("checked"), fa, fb, u);
                        // The trees at a light point: each corner's own (its
                        // direction to the point), blended as the light vectors are.
                        let tree_at = trees.map(|(_, vis)| {
                            let t = &vis.of(j).trees;
                            move |q: DVec3| {
                                (0..3)
                                    .map(|k| {
                                        view.weights[k] * f64::from(t.visibility(tri[k] as usize, q - [p0, p1, p2][k]))
                                    })
                                    .sum::<f64>()
                            }
                        });
                        let control = tree_at.as_ref().map(|f| f as &dyn Fn(DVec3) -> f64);
                        let key = [i as u64, g as u64, j as u64];
                        let e = light_ratio(scene, light, xs, &frame, wo_local, brdf, &origin_for, control, key, rays);
                        stats.shadow_rays += e.rays;
                        for ch in 0..3 {
                            // Ratio: U·R. Hybrid: B + U·(R − T), the trees' error estimated with the same rays.
                            let b = analytic.map_or(0.0, |b| b[ch]);
                            l[ch] += le[ch] * (b + un[ch].max(0.0) * (e.ratio[ch] - e.control[ch]));
                        }
                    }
                    for ch in 0..3 {
                        acc[ch] += group.weight * l[ch].max(0.0);
                    }
                }
                *px = acc.map(|v| v as f32);
            }
            stats
        })
        .reduce(RatioStats::default, RatioStats::add);
    match missing.into_inner() {
        u32::MAX => Ok(stats),
        p => Err(RenderError::NotCached(p)),
    }
}
