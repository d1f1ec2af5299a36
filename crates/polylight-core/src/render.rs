//! Whole frames of per-point SH shading (paper §3.3, eq. 5): the kernels of
//! [`crate::methods::sh`] run over many shading points in parallel.
//!
//! * [`light_step`] (per light configuration; the expensive,
//!   method-specific part: BSPVT traversal and polygon integrals, or the
//!   Wang triple product) fills a [`LightCache`] with every point's SH
//!   vector of the visible light. The cache is **incremental**: it keeps the
//!   points it already holds for the same method, order and light polygons,
//!   so a camera move that reveals a few new points computes only those, and
//!   a light move (or [`LightCache::invalidate`]) recomputes everything —
//!   into the same buffers, allocating nothing once warm.
//! * [`view_step`] (per camera) turns cached SH vectors into radiance with
//!   one z-rotation and one n²-dot product per point.
//!
//! Shading points ([`ShadingPoints`]) are the points of the scene's shading
//! mesh (the input vertices, plus refined points): the light step knows only
//! their positions, normals and materials, and the visibility data
//! ([`LightKernel`]) is indexed by the same point ids.
//!
//! Parallelism: rayon over fixed-size chunks of points, each writing its own
//! slice of the output with scratch from a [`ScratchPool`]; every point's
//! result depends on that point alone, so results are bit-identical for any
//! thread count and any chunking.

use crate::brdf::sh_projection::BrdfShTable;
use crate::methods::sh::{LightStepStats, shade_view, view_angles};
use crate::methods::{KernelFn, LightKernel, LightMethod, ShMethod, SharedLanes};
use crate::scene::Scene;
use crate::scene::camera::Camera;
use crate::scene::light::PolygonLight;
use glam::DVec3;
use polylight_math::frame::Frame;
use polylight_math::sh::MAX_ORDER;
use rayon::prelude::*;
use std::any::Any;
use std::sync::{Arc, Mutex, PoisonError};

/// Points per parallel work item: large enough to amortise scheduling,
/// small enough to balance the uneven per-point cost of BSPVT traversal.
pub const POINT_CHUNK: usize = 256;

/// The points a light step and a view step run over.
#[derive(Debug, Clone, Copy)]
pub struct ShadingPoints<'a> {
    /// Positions.
    pub positions: &'a [DVec3],
    /// Unit normals (the horizon and the fixed tangent frame).
    pub normals: &'a [DVec3],
    /// Material index of each point.
    pub materials: &'a [u32],
    /// Number of materials (each index is below it).
    pub material_count: usize,
}

impl<'a> ShadingPoints<'a> {
    /// The points of a scene's shading mesh.
    #[must_use]
    pub fn of(scene: &'a Scene) -> Self {
        let s = scene.shading();
        Self {
            positions: s.positions(),
            normals: s.normals(),
            materials: s.materials(),
            material_count: scene.geometry().material_count(),
        }
    }

    /// Number of points.
    #[must_use]
    pub fn len(&self) -> usize {
        self.positions.len()
    }

    /// Whether there are none.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.positions.is_empty()
    }
}

/// Why a frame cannot be rendered.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RenderError {
    /// Order out of range.
    #[error("SH order {0} is out of range 1..={MAX_ORDER}")]
    Order(usize),
    /// A BRDF table of too low an order, or missing for a material.
    #[error("material {material}: {reason}")]
    BrdfTable {
        /// Material index.
        material: usize,
        /// What is wrong.
        reason: String,
    },
    /// Visibility data for another set of points.
    #[error("{what} has {found} points, the scene {expected}")]
    PointCount {
        /// Which data.
        what: &'static str,
        /// Points of the scene.
        expected: usize,
        /// Points of the data.
        found: usize,
    },
    /// SH visibility or Gaunt coefficients of too low an order.
    #[error("method `wang` at order {order} needs {what} of at least that order (have {found})")]
    WangOrder {
        /// Render order.
        order: usize,
        /// Which data.
        what: &'static str,
        /// Their order.
        found: usize,
    },
    /// A point id outside the points.
    #[error("point {point} does not exist ({count} points)")]
    NoSuchPoint {
        /// The id.
        point: u32,
        /// Number of points.
        count: usize,
    },
    /// The view step was asked for a point the light step did not cache.
    #[error("point {0} has no light-step result in the cache (run the light step for it first)")]
    NotCached(u32),
    /// The hybrid's two light caches are of different orders.
    #[error("the unshadowed light cache is of order {unshadowed}, the BSPVT's of order {bspvt}")]
    CacheOrders {
        /// Order of the unshadowed cache.
        unshadowed: usize,
        /// Order of the BSPVT cache.
        bspvt: usize,
    },
    /// The lights passed to the view step are not the ones the cache holds.
    #[error("the light cache holds {cached} lights, {given} were given")]
    LightCount {
        /// Lights in the cache.
        cached: usize,
        /// Lights given.
        given: usize,
    },
}

const NOT_CACHED: u32 = u32::MAX;

/// What a cache's entries were computed for.
#[derive(Debug, Clone, PartialEq)]
struct CacheKey {
    method: ShMethod,
    order: usize,
    /// Vertices and sidedness of every light (radiance only enters the view
    /// step, so a colour change keeps the cache).
    lights: Vec<(Vec<DVec3>, bool)>,
}

impl CacheKey {
    fn new(method: ShMethod, order: usize, lights: &[PolygonLight]) -> Self {
        Self { method, order, lights: lights.iter().map(|l| (l.vertices().to_vec(), l.two_sided())).collect() }
    }
}

/// The view-independent result of light steps: for every cached point and
/// light, the SH vector of the visible light in the point's fixed tangent
/// frame. Buffers are kept across [`Self::invalidate`].
#[derive(Debug, Clone, Default)]
pub struct LightCache {
    key: Option<CacheKey>,
    /// Slot of each point, [`NOT_CACHED`] if none (length: the points).
    slot_of: Vec<u32>,
    /// Point of each slot.
    points: Vec<u32>,
    /// `[(slot · lights + light) · n² + k]`; may be longer than used.
    coeffs: Vec<f64>,
    /// Whether light `j` reaches slot `s` at all (`[s · lights + j]`).
    lit: Vec<bool>,
    /// Work counters summed over the cached entries.
    stats: LightStepStats,
    /// Scratch: the points a light step adds.
    added: Vec<u32>,
}

impl LightCache {
    /// An empty cache.
    #[must_use]
    pub fn new() -> Self {
        Self::default()
    }

    /// Forgets every entry (the next light step recomputes them), keeping
    /// the buffers.
    pub fn invalidate(&mut self) {
        for &p in &self.points {
            self.slot_of[p as usize] = NOT_CACHED;
        }
        self.points.clear();
        self.stats = LightStepStats::default();
        self.key = None;
    }

    /// The method of the cached entries, if any.
    #[must_use]
    pub fn method(&self) -> Option<ShMethod> {
        self.key.as_ref().map(|k| k.method)
    }

    /// The SH order of the cached entries (0 when empty).
    #[must_use]
    pub fn order(&self) -> usize {
        self.key.as_ref().map_or(0, |k| k.order)
    }

    /// Number of cached points.
    #[must_use]
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Whether no point is cached.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// The work counters summed over every cached entry.
    #[must_use]
    pub fn stats(&self) -> LightStepStats {
        self.stats
    }

    fn lights(&self) -> usize {
        self.key.as_ref().map_or(0, |k| k.lights.len())
    }

    fn slot(&self, point: u32) -> Option<usize> {
        let s = *self.slot_of.get(point as usize)?;
        (s != NOT_CACHED).then_some(s as usize)
    }

    /// The SH vector of light `light` at point `point` (zeros when the light
    /// does not reach it), or `None` if the point is not cached.
    #[must_use]
    pub fn coefficients(&self, point: u32, light: usize) -> Option<&[f64]> {
        let slot = self.slot(point)?;
        let n2 = self.order() * self.order();
        let base = (slot * self.lights() + light) * n2;
        self.coeffs.get(base..base + n2)
    }

    /// Points the last [`light_step`] computed (the others it kept).
    #[must_use]
    pub fn last_computed(&self) -> usize {
        self.added.len()
    }

    /// Bytes held.
    #[must_use]
    pub fn bytes(&self) -> usize {
        self.coeffs.capacity() * 8 + self.lit.capacity() + (self.points.capacity() + self.slot_of.capacity()) * 4
    }
}

/// Per-chunk scratch of the light step: the shared buffers and the
/// method's own lanes.
#[derive(Debug)]
struct ChunkScratch {
    order: usize,
    method: ShMethod,
    shared: SharedLanes,
    lanes: Box<dyn Any + Send>,
}

/// Reusable light-step scratch for concurrently running chunks: after the
/// first frame of a method at an order, a light step allocates none.
#[derive(Debug, Default)]
pub struct ScratchPool {
    free: Mutex<Vec<ChunkScratch>>,
}

impl ScratchPool {
    /// An empty pool.
    #[must_use]
    pub fn new() -> Self {
        Self::default()
    }

    fn take(&self, kernel: &LightKernel<'_>, order: usize) -> ChunkScratch {
        let method = kernel.method();
        let mut free = self.free.lock().unwrap_or_else(PoisonError::into_inner);
        match free.iter().position(|s| s.order == order && s.method == method) {
            Some(i) => free.swap_remove(i),
            None => ChunkScratch { order, method, shared: SharedLanes::new(order), lanes: kernel.lanes(order) },
        }
    }

    fn give(&self, scratch: ChunkScratch) {
        self.free.lock().unwrap_or_else(PoisonError::into_inner).push(scratch);
    }
}

/// Makes `cache` hold the light step of `kernel` at `order` for `lights` at
/// every point of `ids`: points it already holds for the same method, order
/// and light polygons are kept, the others computed. Returns the work done
/// by this call.
///
/// # Errors
/// An order out of range, visibility data for other points or of too low an
/// order, or a point id out of range ([`RenderError`]); `cache` is then
/// unchanged.
pub fn light_step(
    points: ShadingPoints<'_>,
    lights: &[PolygonLight],
    kernel: LightKernel<'_>,
    order: usize,
    ids: &[u32],
    cache: &mut LightCache,
    pool: &ScratchPool,
) -> Result<LightStepStats, RenderError> {
    kernel.check(points.len(), order)?;
    if let Some(&point) = ids.iter().find(|&&p| p as usize >= points.len()) {
        return Err(RenderError::NoSuchPoint { point, count: points.len() });
    }
    let key = CacheKey::new(kernel.method(), order, lights);
    if cache.key.as_ref() != Some(&key) || cache.slot_of.len() != points.len() {
        cache.invalidate();
        if cache.slot_of.len() != points.len() {
            cache.slot_of.clear();
            cache.slot_of.resize(points.len(), NOT_CACHED);
        }
        cache.key = Some(key);
    }
    let (nl, n2) = (lights.len(), order * order);
    let stride = nl * n2;
    let first = cache.points.len();
    let LightCache { slot_of, points: cached, coeffs, lit, added, .. } = cache;
    added.clear();
    for &p in ids {
        if slot_of[p as usize] == NOT_CACHED {
            slot_of[p as usize] = (first + added.len()) as u32;
            added.push(p);
        }
    }
    cached.extend_from_slice(added);
    let end = cached.len();
    if stride == 0 {
        return Ok(LightStepStats::default());
    }
    // Grow, never shrink: every entry of the new slots is written below.
    if coeffs.len() < end * stride {
        coeffs.resize(end * stride, 0.0);
    }
    if lit.len() < end * nl {
        lit.resize(end * nl, false);
    }
    let per_chunk: Vec<LightStepStats> = coeffs[first * stride..end * stride]
        .par_chunks_mut(POINT_CHUNK * stride)
        .zip(lit[first * nl..end * nl].par_chunks_mut(POINT_CHUNK * nl))
        .zip(added.par_chunks(POINT_CHUNK))
        .map(|((out, lit), chunk)| {
            let mut scratch = pool.take(&kernel, order);
            let chunk = Chunk { points, lights, order, ids: chunk, out, lit, scratch: &mut scratch };
            let stats = kernel.dispatch(chunk);
            pool.give(scratch);
            stats
        })
        .collect();
    let stats = per_chunk.into_iter().fold(LightStepStats::default(), |a, b| a + b);
    cache.stats = cache.stats + stats;
    Ok(stats)
}

/// The light step of one chunk of points into its slice of the cache, for
/// [`LightKernel::dispatch`]: instantiated once per method.
struct Chunk<'c, 'p> {
    points: ShadingPoints<'p>,
    lights: &'c [PolygonLight],
    order: usize,
    ids: &'c [u32],
    out: &'c mut [f64],
    lit: &'c mut [bool],
    scratch: &'c mut ChunkScratch,
}

impl<'a> KernelFn<'a, LightStepStats> for Chunk<'_, '_> {
    fn call<M: LightMethod<'a>>(self, kernel: &M) -> LightStepStats {
        let Self { points, lights, order, ids, out, lit, scratch } = self;
        let (nl, n2) = (lights.len(), order * order);
        let stride = nl * n2;
        let SharedLanes { step, zonal } = &mut scratch.shared;
        let lanes = scratch.lanes.downcast_mut::<M::Lanes>().expect("the pool keys lanes by method");
        let mut stats = LightStepStats::default();
        for (s, &v) in ids.iter().enumerate() {
            let v = v as usize;
            let x = points.positions[v];
            let frame = Frame::from_normal(points.normals[v]);
            for (j, light) in lights.iter().enumerate() {
                let slot = s * stride + j * n2;
                lit[s * nl + j] = light.illuminates(x);
                if !lit[s * nl + j] {
                    out[slot..slot + n2].fill(0.0);
                    continue;
                }
                stats = stats + kernel.zonal(v, j, x, &frame, light.vertices(), step);
                zonal.push(step.zonal(), slot, out);
                kernel.queued(lanes, slot, v, j);
            }
        }
        zonal.flush(out);
        kernel.finish(lanes, out);
        stats
    }
}

/// Checks what every view step needs: a BRDF table per material of at
/// least the cache's order, and the cache's lights.
fn check_view(
    points: ShadingPoints<'_>,
    tables: &[Arc<BrdfShTable>],
    lights: &[PolygonLight],
    cache: &LightCache,
) -> Result<(), RenderError> {
    let order = cache.order();
    if tables.len() != points.material_count {
        return Err(RenderError::BrdfTable {
            material: tables.len().min(points.material_count),
            reason: format!("{} BRDF tables for {} materials", tables.len(), points.material_count),
        });
    }
    for (material, t) in tables.iter().enumerate() {
        if t.order() < order {
            return Err(RenderError::BrdfTable {
                material,
                reason: format!("table order {} < render order {order}", t.order()),
            });
        }
    }
    if lights.len() != cache.lights() {
        return Err(RenderError::LightCount { cached: cache.lights(), given: lights.len() });
    }
    Ok(())
}

/// The view step: radiance towards `eye` of every point of `ids` into
/// `out` (parallel to `ids`), from the light cache, the BRDF tables (one per
/// material, of at least the cache's order) and the lights' radiance.
///
/// Points facing away from the eye (`n·ωo ≤ 0`) get zero, as in the
/// reference. SH truncation can ring slightly negative in dark regions;
/// radiance is clamped at zero.
///
/// # Errors
/// Missing or low-order BRDF tables, lights other than the cache's, or a
/// point the cache does not hold ([`RenderError`]).
///
/// # Panics
/// If `out` is shorter than `ids`.
pub fn view_step(
    points: ShadingPoints<'_>,
    tables: &[Arc<BrdfShTable>],
    lights: &[PolygonLight],
    cache: &LightCache,
    eye: DVec3,
    ids: &[u32],
    out: &mut [[f32; 3]],
) -> Result<(), RenderError> {
    check_view(points, tables, lights, cache)?;
    if let Some(&p) = ids.iter().find(|&&p| cache.slot(p).is_none()) {
        return Err(RenderError::NotCached(p));
    }
    let order = cache.order();
    let n2 = order * order;
    let nl = lights.len();
    let stride = nl * n2;
    let le: Vec<[f64; 3]> = lights.iter().map(PolygonLight::radiance).collect();
    out[..ids.len()].par_chunks_mut(POINT_CHUNK).zip(ids.par_chunks(POINT_CHUNK)).for_each(|(out, ids)| {
        for (o, &v) in out.iter_mut().zip(ids) {
            let slot = cache.slot_of[v as usize] as usize;
            let v = v as usize;
            let x = points.positions[v];
            let frame = Frame::from_normal(points.normals[v]);
            let wo = (eye - x).normalize_or_zero();
            if !faces(&frame, wo) {
                *o = [0.0; 3];
                continue;
            }
            let (theta_o, phi_o) = view_angles(&frame, wo);
            let table = &tables[points.materials[v] as usize];
            let (t0, t1, u) = table.interpolation(theta_o);
            let (fa, fb) = (table.bin_coeffs_m_nonneg(t0), table.bin_coeffs_m_nonneg(t1));
            let mut acc = [0.0f64; 3];
            for j in 0..nl {
                if !cache.lit[slot * nl + j] {
                    continue;
                }
                let s_vec = &cache.coeffs[slot * stride + j * n2..slot * stride + (j + 1) * n2];
                let l = shade_view(order, s_vec, fa, fb, u, phi_o);
                for ch in 0..3 {
                    acc[ch] += le[j][ch] * l[ch];
                }
            }
            *o = acc.map(|a| a.max(0.0) as f32);
        }
    });
    Ok(())
}

/// Whether a point with fixed frame `frame` faces the unit direction `wo`
/// towards the eye: the view step shades it, else its radiance is zero (as
/// in the reference).
fn faces(frame: &Frame, wo: DVec3) -> bool {
    frame.n.dot(wo) > 0.0
}

/// The shading points a camera may show when the image is formed elsewhere
/// (the viewer rasterises the mesh): [`frustum_points`].
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct FrustumPoints {
    /// Points facing the eye, in increasing order: the light and view steps
    /// shade them.
    pub facing: Vec<u32>,
    /// Points facing away, in increasing order: their radiance is zero
    /// ([`view_step`]'s rule), no light step needed.
    pub away: Vec<u32>,
}

/// Every point of every triangle of `triangles` that may meet the view
/// frustum of `camera` (all four side planes through the eye, and the plane
/// through it facing forward): a triangle is left out only when its three
/// corners lie strictly outside one of these planes, so no part of it can
/// show. A superset of the points whose triangles the primary rays hit, with
/// no rays cast, split by [`view_step`]'s facing rule.
#[must_use]
pub fn frustum_points(points: ShadingPoints<'_>, triangles: &[[u32; 3]], camera: &Camera) -> FrustumPoints {
    let eye = camera.eye();
    let (w, h) = (camera.width() as f64, camera.height() as f64);
    let corners =
        [camera.direction(0.0, 0.0), camera.direction(w, 0.0), camera.direction(w, h), camera.direction(0.0, h)];
    let forward = camera.forward();
    let mut planes = [forward; 5];
    for i in 0..4 {
        let n = corners[i].cross(corners[(i + 1) % 4]);
        planes[i] = if n.dot(forward) < 0.0 { -n } else { n };
    }
    // Bit i < 5 of a point's mask: strictly outside plane i; bit 5: it
    // faces the eye.
    const FACING: u8 = 1 << 5;
    let masks: Vec<u8> = points
        .positions
        .par_iter()
        .zip(points.normals)
        .map(|(p, n)| {
            let d = *p - eye;
            let outside = planes.iter().enumerate().fold(0u8, |m, (i, n)| m | u8::from(n.dot(d) < 0.0) << i);
            let facing = faces(&Frame::from_normal(*n), (eye - *p).normalize_or_zero());
            outside | if facing { FACING } else { 0 }
        })
        .collect();
    let mut inside = vec![false; points.positions.len()];
    for t in triangles {
        if masks[t[0] as usize] & masks[t[1] as usize] & masks[t[2] as usize] & !FACING == 0 {
            for &v in t {
                inside[v as usize] = true;
            }
        }
    }
    let mut set = FrustumPoints::default();
    for (v, _) in inside.iter().enumerate().filter(|(_, i)| **i) {
        if masks[v] & FACING != 0 { &mut set.facing } else { &mut set.away }.push(v as u32);
    }
    set
}

pub mod film;
mod pixel;
pub mod ratio;
pub mod reference;
pub use pixel::{PIXEL_ROWS, SampleShading, SampleView, ShadingMode, UnknownShadingMode, pixel_view_step, sample_view};

#[cfg(test)]
mod tests;
