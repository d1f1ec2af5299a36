//! Images (linear RGB with a coverage mask) and the per-vertex image
//! formation shared by all per-vertex methods (BSPVT + SH, the Wang baseline,
//! the per-vertex reference).
//!
//! Per-vertex image formation: the primary ray through each pixel centre
//! finds a triangle and barycentrics `(b1, b2)`; the pixel value is the
//! barycentric (Gouraud) interpolation `(1−b1−b2)·L_0 + b1·L_1 + b2·L_2` of the
//! per-vertex radiance. The primary hits do not depend on the lighting, so
//! [`PrimaryHits::trace`] runs once per camera and [`PrimaryHits::gather`] is a
//! cheap, allocation-light gather per frame.

use glam::DVec3;
use rayon::prelude::*;

use crate::camera::Camera;
use crate::scene::Geometry;

/// A linear-RGB image with a per-pixel coverage flag (a primary ray hit
/// geometry). Comparisons are taken over covered pixels only; uncovered
/// pixels are black background. Row-major, row 0 at the top.
#[derive(Debug, Clone, PartialEq)]
pub struct Image {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// `width · height` linear RGB values.
    pub pixels: Vec<[f32; 3]>,
    /// `width · height` coverage flags.
    pub coverage: Vec<bool>,
}

impl Image {
    /// A black, uncovered image.
    #[must_use]
    pub fn new(width: usize, height: usize) -> Self {
        Self { width, height, pixels: vec![[0.0; 3]; width * height], coverage: vec![false; width * height] }
    }

    /// Flat index of pixel `(x, y)`.
    #[inline]
    #[must_use]
    pub fn index(&self, x: usize, y: usize) -> usize {
        y * self.width + x
    }
}

/// The surface seen through one pixel centre.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PixelHit {
    /// Global triangle index.
    pub triangle: u32,
    /// Barycentrics `(b1, b2)`.
    pub barycentric: [f32; 2],
}

/// Cached primary hits of a camera: one optional [`PixelHit`] per pixel.
#[derive(Debug, Clone, PartialEq)]
pub struct PrimaryHits {
    width: usize,
    height: usize,
    hits: Vec<Option<PixelHit>>,
}

impl PrimaryHits {
    /// Traces the primary ray through every pixel centre of `camera` (in
    /// parallel on the current rayon pool; deterministic).
    #[must_use]
    pub fn trace(geometry: &Geometry, camera: &Camera) -> Self {
        let (w, h) = (camera.width(), camera.height());
        let hits = (0..w * h)
            .into_par_iter()
            .map(|i| {
                let d = camera.pixel_direction(i % w, i / w);
                geometry
                    .closest_hit(camera.eye(), d)
                    .map(|hit| PixelHit { triangle: hit.triangle, barycentric: hit.barycentric.map(|b| b as f32) })
            })
            .collect();
        Self { width: w, height: h, hits }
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

    /// The hit of each pixel, row-major.
    #[must_use]
    pub fn hits(&self) -> &[Option<PixelHit>] {
        &self.hits
    }

    /// Marks which global vertices are seen (are corners of a triangle hit
    /// by some pixel): per-vertex methods need shade only those.
    #[must_use]
    pub fn visible_vertices(&self, triangles: &[[u32; 3]], vertex_count: usize) -> Vec<bool> {
        let mut seen = vec![false; vertex_count];
        for h in self.hits.iter().flatten() {
            for &v in &triangles[h.triangle as usize] {
                seen[v as usize] = true;
            }
        }
        seen
    }

    /// Forms the image from per-vertex linear RGB radiance (indexed by the
    /// global vertex indices of `triangles`) by barycentric interpolation.
    ///
    /// # Panics
    /// If `vertex_radiance` is shorter than the largest vertex index used.
    #[must_use]
    pub fn gather(&self, triangles: &[[u32; 3]], vertex_radiance: &[[f32; 3]]) -> Image {
        let mut img = Image::new(self.width, self.height);
        img.pixels.par_iter_mut().zip(img.coverage.par_iter_mut()).zip(self.hits.par_iter()).for_each(
            |((px, cov), hit)| {
                if let Some(h) = hit {
                    let [i0, i1, i2] = triangles[h.triangle as usize];
                    let [b1, b2] = h.barycentric;
                    let b0 = 1.0 - b1 - b2;
                    let (l0, l1, l2) =
                        (vertex_radiance[i0 as usize], vertex_radiance[i1 as usize], vertex_radiance[i2 as usize]);
                    for c in 0..3 {
                        px[c] = b0 * l0[c] + b1 * l1[c] + b2 * l2[c];
                    }
                    *cov = true;
                }
            },
        );
        img
    }
}

/// The unit direction from a surface point towards the camera eye (`ωo`).
#[must_use]
pub fn view_direction(eye: DVec3, p: DVec3) -> DVec3 {
    (eye - p).normalize_or(DVec3::Z)
}
