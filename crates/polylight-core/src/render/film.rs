//! Images, pixel filters, and the per-vertex image formation shared by all
//! per-vertex methods (BSPVT + SH, the Wang baseline, the per-vertex
//! reference).
//!
//! # Pixel filters (`ARCHITECTURE.md` § Sampling)
//!
//! A pixel's value is the filter-weighted average of the radiance of its
//! samples, `I = Σ_s w(o_s) L_s / Σ_s w(o_s)`, where `o_s` is sample `s`'s
//! offset from the pixel centre (in pixels), and its **alpha** is the same
//! average of "the sample hit geometry" (background is black, so radiance is
//! premultiplied by coverage). [`PixelFilter`]:
//!
//! * `Box` (default) — `w = 1` over the pixel (`|o| ≤ ½` per axis): the
//!   average over the pixel's footprint, as Mitsuba 3's `box` and pbrt-v4's
//!   `BoxFilter` with radius ½.
//! * `Gaussian` — pbrt-v4's `GaussianFilter` with its defaults, radius
//!   [`GAUSSIAN_RADIUS`] = 1.5 px and σ = [`GAUSSIAN_SIGMA`] = 0.5 px,
//!   separable, `w(x) = max(0, g(x) − g(r))` with `g` the normal density.
//! * `Point` — every sample at the pixel centre (one sample suffices): the
//!   behaviour before filters existed, kept as an option.
//!
//! Samples are stratified: for `S = k²` samples, sample `s` lies in stratum
//! `(s mod k, s div k)` of a `k × k` grid over the filter's support, jittered
//! by a [`Pcg32`] keyed by `(pixel, sample, seed)`, so a film is a pure
//! function of its settings and any thread count gives the same bits.
//!
//! # Per-vertex image formation
//!
//! The primary ray of each sample finds a triangle and barycentrics
//! `(b1, b2)`; its radiance is the barycentric (Gouraud) interpolation
//! `(1−b1−b2)·L_0 + b1·L_1 + b2·L_2` of the per-vertex radiance. The primary
//! hits do not depend on the lighting, so [`PrimaryHits::trace`] runs once
//! per camera, [`GatherPlan::new`] merges each pixel's samples into a few
//! (point, weight) terms, and [`GatherPlan::gather`] is a cheap gather per
//! frame ([`PrimaryHits::gather`] is the direct per-sample sum it is tested
//! against).

use glam::DVec3;
use polylight_math::rng::Pcg32;
use rayon::prelude::*;

use crate::scene::Scene;

/// Radius (pixels) of the Gaussian pixel filter (pbrt-v4's default).
pub const GAUSSIAN_RADIUS: f64 = 1.5;

/// Standard deviation (pixels) of the Gaussian pixel filter (pbrt-v4's default).
pub const GAUSSIAN_SIGMA: f64 = 0.5;

/// Largest number of samples per pixel a film accepts.
pub const MAX_PIXEL_SAMPLES: u32 = 1 << 16;

/// A linear-RGB image with per-pixel alpha (the filter-weighted fraction of
/// its samples that hit geometry). Comparisons are taken over pixels with
/// `alpha > 0`; background is black. Row-major, row 0 at the top.
#[derive(Debug, Clone, PartialEq)]
pub struct Image {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// `width · height` linear RGB values.
    pub pixels: Vec<[f32; 3]>,
    /// `width · height` alpha values in `[0, 1]`.
    pub alpha: Vec<f32>,
}

impl Image {
    /// A black, transparent image.
    #[must_use]
    pub fn new(width: usize, height: usize) -> Self {
        Self { width, height, pixels: vec![[0.0; 3]; width * height], alpha: vec![0.0; width * height] }
    }

    /// Flat index of pixel `(x, y)`.
    #[inline]
    #[must_use]
    pub fn index(&self, x: usize, y: usize) -> usize {
        y * self.width + x
    }

    /// Whether pixel `i` shows any geometry.
    #[inline]
    #[must_use]
    pub fn covered(&self, i: usize) -> bool {
        self.alpha[i] > 0.0
    }
}

/// How samples are placed in and weighted over a pixel (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PixelFilter {
    /// Everything at the pixel centre.
    Point,
    /// Uniform over the pixel.
    #[default]
    Box,
    /// pbrt-v4's truncated Gaussian, radius 1.5 px, σ = 0.5 px.
    Gaussian,
}

impl PixelFilter {
    /// Every filter.
    pub const ALL: [Self; 3] = [Self::Box, Self::Gaussian, Self::Point];

    /// The CLI's name.
    #[must_use]
    pub fn name(&self) -> &'static str {
        match self {
            Self::Point => "point",
            Self::Box => "box",
            Self::Gaussian => "gaussian",
        }
    }

    /// Half-width of the support (pixels).
    #[must_use]
    pub fn radius(&self) -> f64 {
        match self {
            Self::Point => 0.0,
            Self::Box => 0.5,
            Self::Gaussian => GAUSSIAN_RADIUS,
        }
    }

    /// The weight of a sample at offset `(dx, dy)` from the pixel centre.
    #[must_use]
    pub fn weight(&self, dx: f64, dy: f64) -> f64 {
        match self {
            Self::Point | Self::Box => 1.0,
            Self::Gaussian => {
                let g = |x: f64| {
                    let s2 = GAUSSIAN_SIGMA * GAUSSIAN_SIGMA;
                    (-x * x / (2.0 * s2)).exp() / (2.0 * std::f64::consts::PI * s2).sqrt()
                };
                let edge = g(GAUSSIAN_RADIUS);
                (g(dx) - edge).max(0.0) * (g(dy) - edge).max(0.0)
            }
        }
    }
}

/// An unknown filter name.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown pixel filter `{0}` (expected box, gaussian or point)")]
pub struct UnknownFilter(pub String);

impl std::str::FromStr for PixelFilter {
    type Err = UnknownFilter;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::ALL.into_iter().find(|f| f.name() == s).ok_or_else(|| UnknownFilter(s.to_string()))
    }
}

/// How an image is sampled: the filter, samples per pixel, and a seed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FilmSettings {
    /// The pixel filter.
    pub filter: PixelFilter,
    /// Samples per pixel, a perfect square (`k × k` strata); 1 for `Point`
    /// suffices.
    pub samples: u32,
    /// Seed of the sub-pixel jitter.
    pub seed: u64,
    /// Samples per **edge pixel**, a perfect square, or 0 for none: a pixel
    /// whose `samples` see geometry and background, or surfaces at
    /// different depths, facing different ways or of different materials
    /// ([`is_edge_pixel`]), is sampled again with this many (its coverage
    /// is then resolved to `1/edge_samples` instead of `1/samples`).
    #[serde(default)]
    pub edge_samples: u32,
}

impl Default for FilmSettings {
    /// Box filter, 4 samples per pixel, no edge samples.
    fn default() -> Self {
        Self { filter: PixelFilter::Box, samples: 4, seed: 0, edge_samples: 0 }
    }
}

/// Invalid film settings.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FilmError {
    /// Not a positive perfect square, or too many.
    #[error("pixel samples must be a perfect square between 1 and {MAX_PIXEL_SAMPLES} (stratified k × k), got {0}")]
    Samples(u32),
    /// Not 0 or a perfect square, or too many.
    #[error("edge samples must be 0 or a perfect square up to {MAX_PIXEL_SAMPLES} (stratified k × k), got {0}")]
    EdgeSamples(u32),
}

/// The `k` of `k × k = n` samples, if `n` is a perfect square in
/// `1..=MAX_PIXEL_SAMPLES`.
fn square_root(n: u32) -> Option<u32> {
    let k = f64::from(n).sqrt().round() as u32;
    (n > 0 && n <= MAX_PIXEL_SAMPLES && k * k == n).then_some(k)
}

impl FilmSettings {
    /// The settings of the original point-sampled images: one sample at
    /// each pixel centre.
    #[must_use]
    pub fn point() -> Self {
        Self { filter: PixelFilter::Point, samples: 1, seed: 0, edge_samples: 0 }
    }

    /// `k = √samples`; checks `edge_samples` too.
    ///
    /// # Errors
    /// [`FilmError::Samples`], [`FilmError::EdgeSamples`].
    pub fn strata(&self) -> Result<u32, FilmError> {
        let k = square_root(self.samples).ok_or(FilmError::Samples(self.samples))?;
        if self.edge_samples != 0 && square_root(self.edge_samples).is_none() {
            return Err(FilmError::EdgeSamples(self.edge_samples));
        }
        Ok(k)
    }

    /// Sample `s` (of `k²`) of pixel `pixel`: its offset from the pixel
    /// centre and its filter weight. Strata follow `order` (a permutation
    /// of `0..k²` or the identity), so callers can decorrelate the pixel
    /// strata from other stratified dimensions.
    #[must_use]
    pub fn sample(&self, k: u32, pixel: u64, s: u32, stratum: u32) -> ([f64; 2], f64) {
        if self.filter == PixelFilter::Point {
            return ([0.0, 0.0], 1.0);
        }
        let r = self.filter.radius();
        let mut rng = Pcg32::from_key(&[pixel, u64::from(s), self.seed, FILM_STREAM]);
        let (i, j) = (f64::from(stratum % k), f64::from(stratum / k));
        let dx = -r + 2.0 * r * (i + rng.next_f64()) / f64::from(k);
        let dy = -r + 2.0 * r * (j + rng.next_f64()) / f64::from(k);
        ([dx, dy], self.filter.weight(dx, dy))
    }
}

/// A sample that sees background (its weight set by the tracer).
const MISS_HIT: SampleHit = SampleHit { triangle: SampleHit::MISS, barycentric: [0.0; 2], weight: 0.0 };

/// Traces the `k × k` samples `px` of pixel `i`, their weights normalised
/// to sum to 1, and what each saw in `surfaces`.
fn trace_samples(
    scene: &Scene,
    film: &FilmSettings,
    k: u32,
    i: usize,
    px: &mut [SampleHit],
    surfaces: &mut [Option<SampleSurface>],
) {
    let (geometry, shading, camera) = (scene.geometry(), scene.shading(), scene.camera());
    let w = camera.width();
    let (x, y) = ((i % w) as f64 + 0.5, (i / w) as f64 + 0.5);
    let mut total = 0.0;
    for (s, (out, surface)) in px.iter_mut().zip(surfaces.iter_mut()).enumerate() {
        let ([dx, dy], weight) = film.sample(k, i as u64, s as u32, s as u32);
        let d = camera.direction(x + dx, y + dy);
        (*out, *surface) = match geometry.closest_hit(camera.eye(), d) {
            Some(h) => {
                let (t, b) = shading.locate(h.triangle, h.barycentric);
                let tri = geometry.triangles()[h.triangle as usize];
                let [p0, p1, p2] = tri.map(|v| geometry.positions()[v as usize]);
                let normal = (p1 - p0).cross(p2 - p0).normalize_or_zero();
                let material = geometry.vertex_materials()[tri[0] as usize];
                (
                    SampleHit { triangle: t, barycentric: b.map(|b| b as f32), weight: weight as f32 },
                    Some(SampleSurface { t: h.t, normal, material }),
                )
            }
            None => (SampleHit { weight: weight as f32, ..MISS_HIT }, None),
        };
        total += weight;
    }
    if total > 0.0 {
        for out in px.iter_mut() {
            out.weight = (f64::from(out.weight) / total) as f32;
        }
    }
}

/// Key component that keeps the film's jitter stream apart from the
/// reference's light-sample streams (which use the same pixel and sample ids).
const FILM_STREAM: u64 = 0x46494c4d; // "FILM"

/// The surface seen by one sample: a shading triangle (or none) and
/// barycentrics `(b1, b2)` in it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SampleHit {
    /// Shading triangle index, [`SampleHit::MISS`] for background.
    pub triangle: u32,
    /// Barycentrics `(b1, b2)`.
    pub barycentric: [f32; 2],
    /// The sample's normalised filter weight (weights of a pixel sum to 1).
    pub weight: f32,
}

impl SampleHit {
    /// The triangle id of a sample that sees background.
    pub const MISS: u32 = u32::MAX;
}

/// What a sample's primary ray saw, for [`is_edge_pixel`]: the hit's
/// distance, the hit triangle's unit geometric normal and its material.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SampleSurface {
    /// Ray distance.
    pub t: f64,
    /// Unit geometric normal of the input triangle hit.
    pub normal: DVec3,
    /// Material index.
    pub material: u32,
}

/// Two samples of a pixel see different surfaces when their distances
/// differ by more than this fraction of the nearer one (a silhouette over
/// something behind it)…
pub const EDGE_DEPTH_FRACTION: f64 = 0.02;

/// …or their geometric normals by more than this angle's cosine (a crease
/// or a corner: about 25°, far above the normal change across a pixel of a
/// smooth scanned surface at the paper's resolution)…
pub const EDGE_NORMAL_COS: f64 = 0.9;

/// Whether a pixel whose samples saw `surfaces` (`None`: background) is an
/// edge pixel ([`FilmSettings::edge_samples`]): background and geometry, or
/// surfaces of different materials, at distances differing by more than
/// [`EDGE_DEPTH_FRACTION`] or with normals more than `acos(EDGE_NORMAL_COS)`
/// apart (up to sign: a mesh's winding says nothing about the surface).
#[must_use]
pub fn is_edge_pixel(surfaces: &[Option<SampleSurface>]) -> bool {
    let Some(Some(first)) = surfaces.first() else { return surfaces.iter().any(Option::is_some) };
    surfaces.iter().skip(1).any(|s| match s {
        None => true,
        Some(s) => {
            s.material != first.material
                || (s.t - first.t).abs() > EDGE_DEPTH_FRACTION * s.t.min(first.t)
                || s.normal.dot(first.normal).abs() < EDGE_NORMAL_COS
        }
    })
}

/// Cached primary hits of a camera: `S` samples per pixel (`edge_samples`
/// in edge pixels), row-major, the samples of a pixel consecutive.
#[derive(Debug, Clone, PartialEq)]
pub struct PrimaryHits {
    width: usize,
    height: usize,
    samples: usize,
    /// Pixel `i`'s samples are `hits[offsets[i] .. offsets[i + 1]]`.
    offsets: Vec<u32>,
    hits: Vec<SampleHit>,
    edge_pixels: usize,
}

impl PrimaryHits {
    /// Traces the primary rays of every sample of every pixel of the scene's
    /// camera and locates each hit in the shading mesh (in parallel on the
    /// current rayon pool; deterministic); edge pixels are traced again with
    /// `film.edge_samples` samples, which replace their first ones.
    ///
    /// # Errors
    /// Invalid film settings.
    pub fn trace(scene: &Scene, film: &FilmSettings) -> Result<Self, FilmError> {
        let (w, h) = (scene.camera().width(), scene.camera().height());
        let k = film.strata()?;
        let n = film.samples as usize;
        let mut hits = vec![MISS_HIT; w * h * n];
        let edge = film.edge_samples as usize;
        if edge == 0 {
            hits.par_chunks_mut(n)
                .enumerate()
                .for_each_init(|| vec![None; n], |surfaces, (i, px)| trace_samples(scene, film, k, i, px, surfaces));
            assert!(u32::try_from(hits.len()).is_ok(), "a film of {} samples", hits.len());
            let offsets = (0..=w * h).map(|i| (i * n) as u32).collect();
            return Ok(Self { width: w, height: h, samples: n, offsets, hits, edge_pixels: 0 });
        }
        let mut flags = vec![false; w * h];
        hits.par_chunks_mut(n).zip(flags.par_iter_mut()).enumerate().for_each_init(
            || vec![None; n],
            |surfaces, (i, (px, flag))| {
                trace_samples(scene, film, k, i, px, surfaces);
                *flag = is_edge_pixel(surfaces);
            },
        );
        // An edge that crosses a pixel between its samples is seen by a
        // neighbour's: the pixels next to an edge pixel are sampled again too.
        let near_edge = |i: usize| {
            let (x, y) = (i % w, i / w);
            flags[i]
                || (x > 0 && flags[i - 1])
                || (x + 1 < w && flags[i + 1])
                || (y > 0 && flags[i - w])
                || (y + 1 < h && flags[i + w])
        };
        let flags: Vec<bool> = (0..w * h).map(near_edge).collect();
        let edges: Vec<usize> = (0..w * h).filter(|&i| flags[i]).collect();
        let ke = square_root(film.edge_samples).expect("checked by strata");
        let mut extra = vec![MISS_HIT; edges.len() * edge];
        extra
            .par_chunks_mut(edge)
            .zip(edges.par_iter())
            .for_each_init(|| vec![None; edge], |surfaces, (px, &i)| trace_samples(scene, film, ke, i, px, surfaces));
        let total = (w * h - edges.len()) * n + edges.len() * edge;
        assert!(u32::try_from(total).is_ok(), "a film of {total} samples");
        let (mut all, mut offsets) = (Vec::with_capacity(total), Vec::with_capacity(w * h + 1));
        let mut next_edge = 0;
        for i in 0..w * h {
            offsets.push(all.len() as u32);
            if flags[i] {
                all.extend_from_slice(&extra[next_edge * edge..(next_edge + 1) * edge]);
                next_edge += 1;
            } else {
                all.extend_from_slice(&hits[i * n..(i + 1) * n]);
            }
        }
        offsets.push(all.len() as u32);
        Ok(Self { width: w, height: h, samples: n, offsets, hits: all, edge_pixels: edges.len() })
    }

    /// The samples of pixel `i` (row-major index).
    #[must_use]
    pub fn pixel(&self, i: usize) -> &[SampleHit] {
        &self.hits[self.offsets[i] as usize..self.offsets[i + 1] as usize]
    }

    /// Pixels sampled with the film's edge samples.
    #[must_use]
    pub fn edge_pixels(&self) -> usize {
        self.edge_pixels
    }

    /// Image width.
    #[must_use]
    pub fn width(&self) -> usize {
        self.width
    }

    /// Image height.
    #[must_use]
    pub fn height(&self) -> usize {
        self.height
    }

    /// Samples per pixel (outside edge pixels).
    #[must_use]
    pub fn samples(&self) -> usize {
        self.samples
    }

    /// The samples of every pixel, row-major, a pixel's samples consecutive
    /// (their number varies with edge samples: [`Self::pixel`]).
    #[must_use]
    pub fn hits(&self) -> &[SampleHit] {
        &self.hits
    }

    /// Marks which global vertices are seen (are corners of a triangle hit
    /// by some sample): per-vertex methods need shade only those.
    #[must_use]
    pub fn visible_vertices(&self, triangles: &[[u32; 3]], vertex_count: usize) -> Vec<bool> {
        let mut seen = vec![false; vertex_count];
        for h in self.hits.iter().filter(|h| h.triangle != SampleHit::MISS) {
            for &v in &triangles[h.triangle as usize] {
                seen[v as usize] = true;
            }
        }
        seen
    }

    /// Forms the image from per-vertex linear RGB radiance (indexed by the
    /// global vertex indices of `triangles`): per sample the barycentric
    /// interpolation, per pixel the filter-weighted sum.
    ///
    /// # Panics
    /// If `vertex_radiance` is shorter than the largest vertex index used.
    #[must_use]
    pub fn gather(&self, triangles: &[[u32; 3]], vertex_radiance: &[[f32; 3]]) -> Image {
        let mut img = Image::new(self.width, self.height);
        img.pixels.par_iter_mut().zip(img.alpha.par_iter_mut()).enumerate().for_each(|(i, (px, alpha))| {
            let (mut acc, mut a) = ([0.0f32; 3], 0.0f32);
            for h in self.pixel(i).iter().filter(|h| h.triangle != SampleHit::MISS) {
                let [i0, i1, i2] = triangles[h.triangle as usize];
                let [b1, b2] = h.barycentric;
                let b0 = 1.0 - b1 - b2;
                let (l0, l1, l2) =
                    (vertex_radiance[i0 as usize], vertex_radiance[i1 as usize], vertex_radiance[i2 as usize]);
                for c in 0..3 {
                    acc[c] += h.weight * (b0 * l0[c] + b1 * l1[c] + b2 * l2[c]);
                }
                a += h.weight;
            }
            *px = acc;
            *alpha = a;
        });
        img
    }
}

/// One term of a pixel in a [`GatherPlan`]: a shading point and the weight
/// of its radiance in the pixel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GatherTerm {
    /// Shading point (global vertex) index.
    pub point: u32,
    /// Σ over the pixel's samples in triangles with this corner of
    /// (filter weight × barycentric weight of the corner).
    pub weight: f32,
}

/// The image formation of a camera resolved once, for frames that change
/// only the lighting: per pixel, the distinct shading points its samples
/// interpolate and their summed weights, so a frame is `I_p = Σ_k w_k L_k`
/// over a few terms per pixel (three inside a triangle, whatever `S`)
/// instead of `S` triangle lookups and `3S` radiance reads. Alpha does not
/// depend on the radiance and is stored.
///
/// [`PrimaryHits::gather`] is the direct per-sample sum; the plan agrees
/// with it to f32 rounding (merging terms reorders the sums).
#[derive(Debug, Clone, PartialEq)]
pub struct GatherPlan {
    width: usize,
    height: usize,
    /// Pixel `i`'s terms are `terms[offsets[i] .. offsets[i + 1]]`.
    offsets: Vec<u32>,
    terms: Vec<GatherTerm>,
    alpha: Vec<f32>,
}

impl GatherPlan {
    /// Resolves `hits` over the shading triangles they were located in.
    ///
    /// # Panics
    /// If a hit names a triangle out of range, or the plan would hold more
    /// than `u32::MAX` terms.
    #[must_use]
    pub fn new(hits: &PrimaryHits, triangles: &[[u32; 3]]) -> Self {
        let w = hits.width;
        let rows: Vec<(Vec<u32>, Vec<GatherTerm>, Vec<f32>)> = (0..if w == 0 { 0 } else { hits.height })
            .into_par_iter()
            .map(|row| {
                let (mut counts, mut terms, mut alpha) = (Vec::new(), Vec::new(), Vec::new());
                for px in (row * w..(row + 1) * w).map(|i| hits.pixel(i)) {
                    let start = terms.len();
                    let mut a = 0.0f32;
                    for h in px.iter().filter(|h| h.triangle != SampleHit::MISS) {
                        let [b1, b2] = h.barycentric;
                        let corners = triangles[h.triangle as usize];
                        for (v, b) in corners.into_iter().zip([1.0 - b1 - b2, b1, b2]) {
                            let w = h.weight * b;
                            match terms[start..].iter_mut().find(|t: &&mut GatherTerm| t.point == v) {
                                Some(t) => t.weight += w,
                                None => terms.push(GatherTerm { point: v, weight: w }),
                            }
                        }
                        a += h.weight;
                    }
                    counts.push(u32::try_from(terms.len() - start).expect("terms per pixel"));
                    alpha.push(a);
                }
                (counts, terms, alpha)
            })
            .collect();
        let total: usize = rows.iter().map(|r| r.1.len()).sum();
        assert!(u32::try_from(total).is_ok(), "gather plan of {total} terms");
        let mut offsets = Vec::with_capacity(hits.width * hits.height + 1);
        let (mut terms, mut alpha) = (Vec::with_capacity(total), Vec::with_capacity(hits.width * hits.height));
        offsets.push(0);
        for (c, t, a) in rows {
            for k in c {
                offsets.push(offsets.last().copied().unwrap_or(0) + k);
            }
            terms.extend(t);
            alpha.extend(a);
        }
        Self { width: hits.width, height: hits.height, offsets, terms, alpha }
    }

    /// Terms over all pixels (the plan's size).
    #[must_use]
    pub fn terms(&self) -> usize {
        self.terms.len()
    }

    /// Forms the image of per-point linear RGB radiance into `img`
    /// (resized as needed; in parallel; deterministic).
    ///
    /// # Panics
    /// If `radiance` is shorter than the largest point index used.
    pub fn gather_into(&self, radiance: &[[f32; 3]], img: &mut Image) {
        if img.width != self.width || img.height != self.height {
            *img = Image::new(self.width, self.height);
        }
        img.alpha.copy_from_slice(&self.alpha);
        const ROWS: usize = 8;
        let w = self.width.max(1);
        img.pixels.par_chunks_mut(w * ROWS).enumerate().for_each(|(c, chunk)| {
            let first = c * w * ROWS;
            for (j, px) in chunk.iter_mut().enumerate() {
                let i = first + j;
                let (a, b) = (self.offsets[i] as usize, self.offsets[i + 1] as usize);
                let mut acc = [0.0f32; 3];
                for t in &self.terms[a..b] {
                    let l = radiance[t.point as usize];
                    acc[0] += t.weight * l[0];
                    acc[1] += t.weight * l[1];
                    acc[2] += t.weight * l[2];
                }
                *px = acc;
            }
        });
    }

    /// [`Self::gather_into`] a new image.
    #[must_use]
    pub fn gather(&self, radiance: &[[f32; 3]]) -> Image {
        let mut img = Image::new(self.width, self.height);
        self.gather_into(radiance, &mut img);
        img
    }
}

/// The unit direction from a surface point towards the camera eye (`ωo`).
#[must_use]
pub fn view_direction(eye: DVec3, p: DVec3) -> DVec3 {
    (eye - p).normalize_or(DVec3::Z)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The Gaussian's weights integrate (by a fine midpoint rule over its
    /// support) to the closed form `(Φ-difference − 2r·g(r))²`, and vanish
    /// at the radius; the box is flat.
    #[test]
    fn filter_weights() {
        let f = PixelFilter::Gaussian;
        assert_eq!(f.weight(GAUSSIAN_RADIUS, 0.0), 0.0);
        assert!(f.weight(0.0, 0.0) > f.weight(0.5, 0.0));
        let m = 2000;
        let h = 2.0 * GAUSSIAN_RADIUS / m as f64;
        let one_d: f64 = (0..m).map(|i| f.weight(-GAUSSIAN_RADIUS + (i as f64 + 0.5) * h, 0.0)).sum::<f64>() * h;
        // weight(x, 0) = (g(x) − g(r)) (g(0) − g(r)), and ∫_{−r}^{r} (g − g(r)) dx =
        // erf(r / (σ√2)) − 2r g(r), with erf(3/√2) = 0.99730020393674 for r = 3σ.
        let g0 = f.weight(0.0, 0.0).sqrt();
        let s = GAUSSIAN_SIGMA;
        let g = |x: f64| (-x * x / (2.0 * s * s)).exp() / (2.0 * std::f64::consts::PI * s * s).sqrt();
        let exact = (0.997_300_203_936_74 - 2.0 * GAUSSIAN_RADIUS * g(GAUSSIAN_RADIUS)) * g0;
        assert!((one_d - exact).abs() < 1e-6, "{one_d} vs {exact}");
        assert_eq!(PixelFilter::Box.weight(0.4, -0.3), 1.0);
        assert_eq!("gaussian".parse::<PixelFilter>(), Ok(PixelFilter::Gaussian));
    }

    /// Strata: `k²` samples put one sample in each cell of the `k × k` grid
    /// over the support, deterministically; the point filter centres all.
    #[test]
    fn samples_are_stratified_and_deterministic() {
        let film = FilmSettings { filter: PixelFilter::Box, samples: 9, seed: 3, edge_samples: 0 };
        let k = film.strata().unwrap();
        let mut cells = vec![0; 9];
        for s in 0..9 {
            let ([dx, dy], w) = film.sample(k, 17, s, s);
            assert_eq!(w, 1.0);
            let (i, j) = (((dx + 0.5) * 3.0) as usize, ((dy + 0.5) * 3.0) as usize);
            cells[j * 3 + i] += 1;
            assert_eq!(film.sample(k, 17, s, s), ([dx, dy], w));
        }
        assert_eq!(cells, vec![1; 9]);
        assert_eq!(FilmSettings::point().sample(1, 5, 0, 0), ([0.0, 0.0], 1.0));
        for bad in [0, 2, 5, MAX_PIXEL_SAMPLES + 1] {
            assert!(FilmSettings { samples: bad, ..film }.strata().is_err(), "{bad}");
        }
    }
}
