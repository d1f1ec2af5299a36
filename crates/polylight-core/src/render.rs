//! Whole-frame per-vertex SH rendering (paper §3.3, eq. 5): the stage
//! `Scene + Precomputed + BRDF tables + camera → per-vertex radiance → Image`.
//!
//! Frames split into the two steps of [`crate::integrator::sh`]:
//! [`light_step`] (per light configuration; the expensive, method-specific
//! part: BSPVT traversal and polygon integrals, or the Wang triple product)
//! produces a [`LightCache`]; [`view_step`] (per camera) turns it into
//! radiance with one z-rotation and one n²-dot product per vertex. A frame
//! with a new light *and* camera costs both; a camera-only change costs only
//! [`view_step`].
//!
//! Only the vertices the camera sees are shaded (the original BSPVT renderer
//! uses an ID buffer the same way); [`crate::film::PrimaryHits`] provides
//! that list and the final gather into pixels.
//!
//! Parallelism: rayon over fixed-size vertex chunks, each writing its own
//! slice of the output with thread-local scratch; results are bit-identical
//! for any thread count.

use crate::brdf::sh_projection::BrdfShTable;
use crate::integrator::sh::{LightStepScratch, LightStepStats, light_zonal_bspvt, light_zonal_unshadowed, view_angles};
use crate::scene::Scene;
use crate::visibility::bspvt::{Bspvt, NodeRef};
use crate::visibility::sh_visibility::ShVisibility;
use glam::DVec3;
use polylight_math::frame::Frame;
use polylight_math::sh::{GauntTable, LobeSet, MAX_ORDER, angle_multiples};
use polylight_math::sphere::{PlaneNode, PlaneTree};
use rayon::prelude::*;
use std::sync::Arc;

/// Vertices per parallel work item: large enough to amortise scheduling,
/// small enough to balance the uneven per-vertex cost of BSPVT traversal.
pub const VERTEX_CHUNK: usize = 256;

/// Vertex–light pairs whose Wang triple products share one pass over the
/// Gaunt table (`GauntTable::product_lanes`, bit-identical to one pair at a
/// time): at n = 16 the table is ≈ 3.6 MB, so one pass per pair is bound by
/// memory bandwidth; 8 pairs' coefficients (2 × 16 KiB) stay in L1/L2.
pub const WANG_LANES: usize = 8;

/// The per-vertex SH methods.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ShMethod {
    /// Proposed: BSPVT visibility + SH BRDF (eq. 5).
    Bspvt,
    /// Wang et al. baseline: SH visibility × SH BRDF × SH light (triple products).
    Wang,
    /// The same SH shading with V ≡ 1 (the cost floor of any visibility method).
    Unshadowed,
}

impl ShMethod {
    /// The CLI / report name.
    #[must_use]
    pub fn name(&self) -> &'static str {
        match self {
            Self::Bspvt => "bspvt",
            Self::Wang => "wang",
            Self::Unshadowed => "unshadowed",
        }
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
    BrdfTable { material: usize, reason: String },
    /// The method needs precomputed data that was not given.
    #[error("method `{method}` needs {what}; run `polylight precompute` first")]
    MissingPrecompute { method: &'static str, what: &'static str },
    /// Precomputed data for another scene.
    #[error("precomputed data has {found} vertices, the scene {expected}")]
    VertexCount { expected: usize, found: usize },
}

/// Everything a frame reads.
#[derive(Debug, Clone, Copy)]
pub struct ShInputs<'a> {
    /// The scene.
    pub scene: &'a Scene,
    /// One BRDF table per scene material (same order as `scene.materials()`).
    pub tables: &'a [Arc<BrdfShTable>],
    /// Per-vertex BSPVTs (for [`ShMethod::Bspvt`]).
    pub trees: Option<&'a Bspvt>,
    /// Per-vertex SH visibility in the fixed tangent frame (for [`ShMethod::Wang`]).
    pub visibility_sh: Option<&'a ShVisibility>,
    /// Real Gaunt coefficients of at least the render order (for [`ShMethod::Wang`]).
    pub gaunt: Option<&'a GauntTable>,
}

/// The view-independent result of a light step: for every listed vertex
/// and light, the SH vector of the visible light in the vertex's fixed
/// tangent frame.
#[derive(Debug, Clone)]
pub struct LightCache {
    method: ShMethod,
    order: usize,
    vertices: Vec<u32>,
    lights: usize,
    /// `[(vertex_slot * lights + light) * n² + k]`.
    coeffs: Vec<f64>,
    /// Whether light `j` reaches vertex slot `s` at all (`[s * lights + j]`).
    lit: Vec<bool>,
    /// Work counters summed over vertices and lights.
    pub stats: LightStepStats,
}

impl LightCache {
    /// A cache of nothing, to be filled by [`light_step_into`].
    #[must_use]
    pub fn empty() -> Self {
        Self {
            method: ShMethod::Unshadowed,
            order: 0,
            vertices: Vec::new(),
            lights: 0,
            coeffs: Vec::new(),
            lit: Vec::new(),
            stats: LightStepStats::default(),
        }
    }

    /// The method that made it.
    #[must_use]
    pub fn method(&self) -> ShMethod {
        self.method
    }

    /// The SH order.
    #[must_use]
    pub fn order(&self) -> usize {
        self.order
    }

    /// The shaded vertices.
    #[must_use]
    pub fn vertices(&self) -> &[u32] {
        &self.vertices
    }

    /// The SH vector of light `light` at vertex slot `slot` (zeros when the
    /// light does not reach it).
    #[must_use]
    pub fn coefficients(&self, slot: usize, light: usize) -> &[f64] {
        let n2 = self.order * self.order;
        let base = (slot * self.lights + light) * n2;
        &self.coeffs[base..base + n2]
    }

    /// Bytes held.
    #[must_use]
    pub fn bytes(&self) -> usize {
        self.coeffs.len() * 8 + self.lit.len() + self.vertices.len() * 4
    }
}

/// [`PlaneTree`] view of a [`Bspvt`].
struct TreeView<'a>(&'a Bspvt);

impl PlaneTree for TreeView<'_> {
    #[inline]
    fn node(&self, id: u32) -> PlaneNode {
        match self.0.node(id).get() {
            NodeRef::Leaf { value, .. } => PlaneNode::Leaf(value),
            NodeRef::Internal { normal, children } => PlaneNode::Split { normal: normal.as_dvec3(), children },
        }
    }
}

fn check_inputs(inputs: &ShInputs<'_>, method: ShMethod, order: usize) -> Result<(), RenderError> {
    if !(1..=MAX_ORDER).contains(&order) {
        return Err(RenderError::Order(order));
    }
    let nv = inputs.scene.positions().len();
    let nm = inputs.scene.materials().len();
    if inputs.tables.len() != nm {
        return Err(RenderError::BrdfTable {
            material: inputs.tables.len().min(nm),
            reason: format!("{} BRDF tables for {nm} materials", inputs.tables.len()),
        });
    }
    for (material, t) in inputs.tables.iter().enumerate() {
        if t.order() < order {
            return Err(RenderError::BrdfTable {
                material,
                reason: format!("table order {} < render order {order}", t.order()),
            });
        }
    }
    match method {
        ShMethod::Bspvt => {
            let trees =
                inputs.trees.ok_or(RenderError::MissingPrecompute { method: "bspvt", what: "visibility trees" })?;
            if trees.num_vertices() != nv {
                return Err(RenderError::VertexCount { expected: nv, found: trees.num_vertices() });
            }
        }
        ShMethod::Wang => {
            let vis = inputs
                .visibility_sh
                .ok_or(RenderError::MissingPrecompute { method: "wang", what: "SH visibility (--sh-orders)" })?;
            if vis.num_vertices() != nv {
                return Err(RenderError::VertexCount { expected: nv, found: vis.num_vertices() });
            }
            if vis.order() < order {
                return Err(RenderError::MissingPrecompute {
                    method: "wang",
                    what: "SH visibility of at least the render order",
                });
            }
            match inputs.gaunt {
                Some(g) if g.order() >= order => {}
                _ => {
                    return Err(RenderError::MissingPrecompute {
                        method: "wang",
                        what: "a Gaunt table of the render order",
                    });
                }
            }
        }
        ShMethod::Unshadowed => {}
    }
    Ok(())
}

/// The light step for `vertices` (scene vertex ids), all scene lights.
///
/// # Errors
/// Missing or mismatched inputs ([`RenderError`]).
pub fn light_step(
    inputs: &ShInputs<'_>,
    method: ShMethod,
    order: usize,
    vertices: &[u32],
) -> Result<LightCache, RenderError> {
    let mut cache = LightCache::empty();
    light_step_into(inputs, method, order, vertices, &mut cache)?;
    Ok(cache)
}

/// [`light_step`] into an existing cache, reusing its buffers: an
/// interactive light change then allocates nothing (a fresh n = 16 cache of
/// the dragon frame is ≈ 89 MB, and touching new pages costs more than
/// writing them). Every entry is overwritten; the result is bit-identical to
/// [`light_step`]'s.
///
/// # Errors
/// Missing or mismatched inputs ([`RenderError`]); `cache` is then left
/// unchanged.
pub fn light_step_into(
    inputs: &ShInputs<'_>,
    method: ShMethod,
    order: usize,
    vertices: &[u32],
    cache: &mut LightCache,
) -> Result<(), RenderError> {
    check_inputs(inputs, method, order)?;
    let scene = inputs.scene;
    let lights = scene.lights();
    let nl = lights.len();
    let n2 = order * order;
    let LightCache { coeffs, lit, vertices: cached_vertices, .. } = cache;
    // Every entry is written below (zeros where a light does not reach).
    coeffs.resize(vertices.len() * nl * n2, 0.0);
    lit.resize(vertices.len() * nl, false);
    cached_vertices.clear();
    cached_vertices.extend_from_slice(vertices);
    let stride = nl * n2;
    let tree_view = inputs.trees.map(TreeView);
    let gaunt = inputs.gaunt;
    let per_chunk: Vec<LightStepStats> = coeffs
        .par_chunks_mut(VERTEX_CHUNK * stride)
        .zip(lit.par_chunks_mut(VERTEX_CHUNK * nl))
        .zip(vertices.par_chunks(VERTEX_CHUNK))
        .map(|((out, lit), verts)| {
            let mut scratch = LightStepScratch::new(order);
            // `wang`: (slot, light, vertex) awaiting the Gaunt product, and its lane buffers.
            let mut pending: Vec<(usize, usize, usize)> = Vec::new();
            let (mut ell, mut vis, mut prod) =
                (vec![[0.0; WANG_LANES]; n2], vec![[0.0; WANG_LANES]; n2], vec![[0.0; WANG_LANES]; n2]);
            // Zonal integrals awaiting the lobe-to-SH transform, ZONAL_LANES at a time.
            let nz = 2 * order - 1;
            let mut zonal = ZonalLanes::new(order * nz, n2);
            let mut stats = LightStepStats::default();
            for (s, &v) in verts.iter().enumerate() {
                let v = v as usize;
                let x = scene.positions()[v];
                let frame = Frame::from_normal(scene.normals()[v]);
                for (j, light) in lights.iter().enumerate() {
                    let slot = s * stride + j * n2;
                    lit[s * nl + j] = light.illuminates(x);
                    if !lit[s * nl + j] {
                        out[slot..slot + n2].fill(0.0);
                        continue;
                    }
                    stats = stats
                        + match method {
                            ShMethod::Unshadowed | ShMethod::Wang => {
                                light_zonal_unshadowed(x, &frame, light.vertices(), &mut scratch)
                            }
                            ShMethod::Bspvt => {
                                let trees = inputs.trees.expect("checked");
                                let roots = std::array::from_fn(|f| trees.root(v, f));
                                let tv = tree_view.as_ref().expect("checked");
                                light_zonal_bspvt(x, &frame, light.vertices(), tv, &roots, &mut scratch)
                            }
                        };
                    zonal.push(scratch.zonal(), slot, order, out);
                    if method == ShMethod::Wang {
                        // ℓ once transformed; the Gaunt product for WANG_LANES pairs at once below.
                        pending.push((s, j, v));
                    }
                }
            }
            zonal.flush(order, out);
            if method == ShMethod::Wang {
                let (vsh, g) = (inputs.visibility_sh.expect("checked"), gaunt.expect("checked"));
                for block in pending.chunks(WANG_LANES) {
                    for (lane, &(s, j, v)) in block.iter().enumerate() {
                        let o = &out[s * stride + j * n2..s * stride + (j + 1) * n2];
                        for (k, c) in vsh.coefficients(v, order)[..n2].iter().enumerate() {
                            ell[k][lane] = o[k];
                            vis[k][lane] = f64::from(*c);
                        }
                    }
                    for lane in block.len()..WANG_LANES {
                        for k in 0..n2 {
                            (ell[k][lane], vis[k][lane]) = (0.0, 0.0);
                        }
                    }
                    g.product_lanes(&ell, &vis, &mut prod);
                    for (lane, &(s, j, _)) in block.iter().enumerate() {
                        let o = &mut out[s * stride + j * n2..s * stride + (j + 1) * n2];
                        for (k, p) in prod[..n2].iter().enumerate() {
                            o[k] = p[lane];
                        }
                    }
                }
            }
            stats
        })
        .collect();
    let stats = per_chunk.into_iter().fold(LightStepStats::default(), |a, b| a + b);
    (cache.method, cache.order, cache.lights, cache.stats) = (method, order, nl, stats);
    Ok(())
}

/// Light-step results whose lobe-to-SH transform is batched
/// (`LobeSet::sh_from_zonal_lanes`, bit-identical to one at a time): at
/// n = 16 the band blocks are ≈ 50 KB and one pass per vertex was bound by
/// L2 bandwidth (perf: 10 % of an n = 16 frame).
pub const ZONAL_LANES: usize = 4;

/// Up to [`ZONAL_LANES`] zonal vectors and where their SH vectors go.
struct ZonalLanes {
    zonal: Vec<[f64; ZONAL_LANES]>,
    sh: Vec<[f64; ZONAL_LANES]>,
    slots: Vec<usize>,
}

impl ZonalLanes {
    fn new(zonal_len: usize, n2: usize) -> Self {
        Self { zonal: vec![[0.0; ZONAL_LANES]; zonal_len], sh: vec![[0.0; ZONAL_LANES]; n2], slots: Vec::new() }
    }

    /// Queues `zonal` for the SH vector at `out[slot..slot + order²]`.
    fn push(&mut self, zonal: &[f64], slot: usize, order: usize, out: &mut [f64]) {
        let lane = self.slots.len();
        for (z, v) in self.zonal.iter_mut().zip(zonal) {
            z[lane] = *v;
        }
        self.slots.push(slot);
        if self.slots.len() == ZONAL_LANES {
            self.flush(order, out);
        }
    }

    /// Transforms and writes everything queued (unused lanes hold stale
    /// values whose results are discarded).
    fn flush(&mut self, order: usize, out: &mut [f64]) {
        if self.slots.is_empty() {
            return;
        }
        LobeSet::shared().sh_from_zonal_lanes(order, &self.zonal, 2 * order - 1, &mut self.sh);
        let n2 = order * order;
        for (lane, &slot) in self.slots.iter().enumerate() {
            for (o, c) in out[slot..slot + n2].iter_mut().zip(&self.sh) {
                *o = c[lane];
            }
        }
        self.slots.clear();
    }
}

/// The view step: radiance of every cached vertex seen from `eye`, written
/// into `radiance` (indexed by scene vertex; other entries untouched).
///
/// Vertices facing away from the eye (`n·ωo ≤ 0`) get zero, as in the
/// reference.
///
/// # Panics
/// If `radiance` is shorter than the scene's vertex count.
pub fn view_step(inputs: &ShInputs<'_>, cache: &LightCache, eye: DVec3, radiance: &mut [[f32; 3]]) {
    let scene = inputs.scene;
    let order = cache.order;
    let n2 = order * order;
    let nl = cache.lights;
    let stride = nl * n2;
    let le: Vec<[f64; 3]> = scene.lights().iter().map(|l| l.radiance()).collect();
    let mut shaded = vec![[0.0f32; 3]; cache.vertices.len()];
    shaded.par_chunks_mut(VERTEX_CHUNK).enumerate().for_each(|(c, out)| {
        let base = c * VERTEX_CHUNK;
        for (s, o) in out.iter_mut().enumerate() {
            let slot = base + s;
            let v = cache.vertices[slot] as usize;
            let x = scene.positions()[v];
            let frame = Frame::from_normal(scene.normals()[v]);
            let wo = (eye - x).normalize_or_zero();
            if frame.n.dot(wo) <= 0.0 {
                *o = [0.0; 3];
                continue;
            }
            let (theta_o, phi_o) = view_angles(&frame, wo);
            let table = &inputs.tables[scene.vertex_materials()[v] as usize];
            let (t0, t1, u) = table.interpolation(theta_o);
            let (fa, fb) = (table.bin_coeffs_m_nonneg(t0), table.bin_coeffs_m_nonneg(t1));
            let mut acc = [0.0f64; 3];
            for j in 0..nl {
                if !cache.lit[slot * nl + j] {
                    continue;
                }
                let s_vec = &cache.coeffs[slot * stride + j * n2..slot * stride + (j + 1) * n2];
                let l = shade_view_interpolated(order, s_vec, fa, fb, u, phi_o);
                for ch in 0..3 {
                    acc[ch] += le[j][ch] * l[ch];
                }
            }
            // SH truncation can ring slightly negative in dark regions; radiance cannot.
            *o = acc.map(|a| a.max(0.0) as f32);
        }
    });
    for (slot, &v) in cache.vertices.iter().enumerate() {
        radiance[v as usize] = shaded[slot];
    }
}

/// The view step reading the BRDF table's triangular `m ≥ 0` layout and
/// interpolating two θo bins: `Σ_k ((1−u) fa_k + u fb_k)·t_k`, computed as
/// `(1−u) Σ fa_k t_k + u Σ fb_k t_k` with `t_lm = cos mφo s_lm + sin mφo s_l,−m`
/// (the rotation of [`shade_view_with`](crate::integrator::sh::shade_view_with)) so both tables stream in storage
/// order, band by band, with `cos mφo`, `sin mφo` tabulated once.
#[inline]
fn shade_view_interpolated(order: usize, s: &[f64], fa: &[[f64; 3]], fb: &[[f64; 3]], u: f64, phi_o: f64) -> [f64; 3] {
    let (mut cs, mut sn) = ([0.0f64; MAX_ORDER], [0.0f64; MAX_ORDER]);
    let (s1, c1) = phi_o.sin_cos();
    for (m, (c, s)) in angle_multiples(c1, s1).enumerate().take(order) {
        (cs[m], sn[m]) = (c, s);
    }
    let (mut a, mut b) = ([0.0f64; 3], [0.0f64; 3]);
    let mut t = 0;
    for l in 0..order {
        let k0 = l * l + l;
        for m in 0..=l {
            let x = if m == 0 { s[k0] } else { cs[m] * s[k0 + m] + sn[m] * s[k0 - m] };
            let (p, q) = (fa[t], fb[t]);
            for c in 0..3 {
                a[c] += p[c] * x;
                b[c] += q[c] * x;
            }
            t += 1;
        }
    }
    [0, 1, 2].map(|c| (1.0 - u) * a[c] + u * b[c])
}

#[cfg(test)]
mod tests;
