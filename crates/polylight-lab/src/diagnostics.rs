//! Per-vertex error diagnostics of the per-vertex methods against the
//! per-vertex Monte Carlo reference
//! ([`polylight_core::render::reference::render_per_vertex`]).
//!
//! Comparing per-vertex radiance instead of images measures each method's
//! own error without the interpolation error both share, and lets the error
//! be split into a smooth part and a vertex-to-vertex part (mottling).
//!
//! # Definitions
//!
//! Let `V` be the set of vertices in the mask (normally: those the camera
//! sees), `e_{v,c} = L_{v,c} − R_{v,c}` the error of channel `c ∈ {R,G,B}` of
//! vertex `v` against the reference `R`, and `E` the set of undirected mesh
//! edges (sides of the triangles, each once) with **both** endpoints in `V`.
//!
//! * **RMSE** `= √(Σ_{v∈V} Σ_c e_{v,c}² / (3|V|))` — the image metrics' RMSE
//!   over vertices instead of pixels.
//! * **Edge noise** `= √(Σ_{(u,w)∈E} Σ_c (e_{u,c} − e_{w,c})² / (3|E|))` —
//!   the RMS difference of the errors at the two ends of a mesh edge. If the
//!   errors were independent with equal variance it would be `√2·RMSE`; for
//!   a smooth error (a bias that varies slowly over the mesh) it is close to
//!   0. It is large exactly when neighbouring vertices disagree, which is what
//!   the eye sees as mottling.
//! * The reference's own noise enters both: with `s²_{v,c}` its variance of
//!   the mean, `ref_rmse = √(Σ s² / (3|V|))` and
//!   `ref_noise = √(Σ_E Σ_c (s²_u + s²_w) / (3|E|))` are their expected
//!   contributions (independent MC estimates per vertex), reported so that
//!   numbers near them are recognised as reference noise.
//!
//! [`error_image`] shows `|e_v| = √(Σ_c e_{v,c}² / 3)` in the image: per
//! sample the barycentric interpolation of the vertex values over the
//! triangle the primary hit sees (as the methods' images), per pixel the
//! filter-weighted sum, then Green's cubehelix map on a fixed scale.

use polylight_core::metrics::{HEATMAP_CHECKER, cubehelix};
use polylight_core::render::film::PrimaryHits;
use polylight_core::tonemap::Rgb8Image;

/// Why a diagnostic cannot be computed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DiagnosticsError {
    /// Per-vertex arrays of different lengths.
    #[error("{what} has {found} vertices, expected {expected}")]
    Length {
        /// Which array.
        what: &'static str,
        /// Vertices of the mask.
        expected: usize,
        /// Its length.
        found: usize,
    },
    /// A triangle refers to a vertex outside the arrays.
    #[error("triangle {triangle} refers to vertex {vertex}, but there are {vertices} vertices")]
    Triangle {
        /// The triangle.
        triangle: usize,
        /// The vertex index.
        vertex: u32,
        /// Vertices.
        vertices: usize,
    },
    /// No vertex in the mask.
    #[error("no vertex is in the mask")]
    Empty,
}

/// The undirected edges of `triangles` (each once, `[a, b]` with `a < b`,
/// sorted), after checking every index is below `vertices`.
///
/// # Errors
/// [`DiagnosticsError::Triangle`].
pub fn mesh_edges(triangles: &[[u32; 3]], vertices: usize) -> Result<Vec<[u32; 2]>, DiagnosticsError> {
    let mut edges = Vec::with_capacity(3 * triangles.len());
    for (t, tri) in triangles.iter().enumerate() {
        if let Some(&vertex) = tri.iter().find(|&&v| v as usize >= vertices) {
            return Err(DiagnosticsError::Triangle { triangle: t, vertex, vertices });
        }
        for k in 0..3 {
            let (a, b) = (tri[k], tri[(k + 1) % 3]);
            if a != b {
                edges.push([a.min(b), a.max(b)]);
            }
        }
    }
    edges.sort_unstable();
    edges.dedup();
    Ok(edges)
}

/// The numbers of [`VertexDiagnostics::evaluate`] (module docs).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct VertexErrorStats {
    /// Vertices in the mask.
    pub vertices: usize,
    /// Mesh edges with both ends in the mask.
    pub edges: usize,
    /// RMSE over the vertices and channels.
    pub rmse: f64,
    /// Edge noise: RMS over edges of the difference of the end errors.
    pub noise: f64,
    /// Mean error over the vertices and channels (the signed bias).
    pub mean: f64,
    /// Expected contribution of the reference's noise to `rmse`.
    pub reference_rmse: f64,
    /// Expected contribution of the reference's noise to `noise`.
    pub reference_noise: f64,
}

/// Per-vertex errors over a fixed mesh and mask: the edges are found once,
/// then any number of methods are evaluated.
#[derive(Debug, Clone)]
pub struct VertexDiagnostics {
    mask: Vec<bool>,
    /// Edges with both ends in the mask.
    edges: Vec<[u32; 2]>,
    count: usize,
}

impl VertexDiagnostics {
    /// Diagnostics over the vertices with `mask[v]` of the mesh `triangles`
    /// (global vertex indices, `mask.len()` vertices).
    ///
    /// # Errors
    /// A triangle index out of range; an empty mask.
    pub fn new(triangles: &[[u32; 3]], mask: &[bool]) -> Result<Self, DiagnosticsError> {
        let count = mask.iter().filter(|m| **m).count();
        if count == 0 {
            return Err(DiagnosticsError::Empty);
        }
        let edges = mesh_edges(triangles, mask.len())?
            .into_iter()
            .filter(|[a, b]| mask[*a as usize] && mask[*b as usize])
            .collect();
        Ok(Self { mask: mask.to_vec(), edges, count })
    }

    /// Vertices in the mask.
    #[must_use]
    pub fn vertices(&self) -> usize {
        self.count
    }

    /// Mesh edges with both ends in the mask.
    #[must_use]
    pub fn edges(&self) -> &[[u32; 2]] {
        &self.edges
    }

    /// The mask.
    #[must_use]
    pub fn mask(&self) -> &[bool] {
        &self.mask
    }

    /// Per-vertex errors `method − reference` (zero outside the mask).
    ///
    /// # Errors
    /// Arrays whose length is not the mask's.
    pub fn errors(&self, method: &[[f32; 3]], reference: &[[f64; 3]]) -> Result<Vec<[f64; 3]>, DiagnosticsError> {
        self.check("the method's radiance", method.len())?;
        self.check("the reference radiance", reference.len())?;
        Ok(method
            .iter()
            .zip(reference)
            .zip(&self.mask)
            .map(|((m, r), &on)| if on { [0, 1, 2].map(|c| f64::from(m[c]) - r[c]) } else { [0.0; 3] })
            .collect())
    }

    /// RMSE, edge noise and bias of `errors` (from [`Self::errors`]), with
    /// the reference noise of `variance` (the reference's variance of the
    /// mean per vertex; `None`: zero).
    ///
    /// # Errors
    /// Arrays whose length is not the mask's.
    pub fn stats(
        &self,
        errors: &[[f64; 3]],
        variance: Option<&[[f64; 3]]>,
    ) -> Result<VertexErrorStats, DiagnosticsError> {
        self.check("the errors", errors.len())?;
        if let Some(v) = variance {
            self.check("the reference variance", v.len())?;
        }
        let var = |v: usize| variance.map_or(0.0, |s| s[v].iter().sum::<f64>());
        let (mut sq, mut sum, mut ref_sq) = (0.0, 0.0, 0.0);
        for (v, e) in errors.iter().enumerate().filter(|(v, _)| self.mask[*v]) {
            sq += e.iter().map(|x| x * x).sum::<f64>();
            sum += e.iter().sum::<f64>();
            ref_sq += var(v);
        }
        let (mut dsq, mut ref_dsq) = (0.0, 0.0);
        for &[a, b] in &self.edges {
            let (ea, eb) = (errors[a as usize], errors[b as usize]);
            dsq += (0..3).map(|c| (ea[c] - eb[c]) * (ea[c] - eb[c])).sum::<f64>();
            ref_dsq += var(a as usize) + var(b as usize);
        }
        let n = 3.0 * self.count as f64;
        let m = 3.0 * self.edges.len().max(1) as f64;
        Ok(VertexErrorStats {
            vertices: self.count,
            edges: self.edges.len(),
            rmse: (sq / n).sqrt(),
            noise: (dsq / m).sqrt(),
            mean: sum / n,
            reference_rmse: (ref_sq / n).sqrt(),
            reference_noise: (ref_dsq / m).sqrt(),
        })
    }

    /// [`Self::errors`] then [`Self::stats`].
    ///
    /// # Errors
    /// Arrays whose length is not the mask's.
    pub fn evaluate(
        &self,
        method: &[[f32; 3]],
        reference: &[[f64; 3]],
        variance: Option<&[[f64; 3]]>,
    ) -> Result<VertexErrorStats, DiagnosticsError> {
        self.stats(&self.errors(method, reference)?, variance)
    }

    fn check(&self, what: &'static str, found: usize) -> Result<(), DiagnosticsError> {
        if found == self.mask.len() {
            Ok(())
        } else {
            Err(DiagnosticsError::Length { what, expected: self.mask.len(), found })
        }
    }
}

/// `|e_v| = √(Σ_c e_{v,c}² / 3)`, the magnitude of one vertex's RGB error
/// that [`error_image`] shows.
#[must_use]
pub fn error_magnitude(e: &[f64; 3]) -> f64 {
    (e.iter().map(|x| x * x).sum::<f64>() / 3.0).sqrt()
}

/// The per-vertex error image (module docs): `|e_v|` gathered through the
/// primary hits and mapped through cubehelix with `scale` shown as white
/// (values above are clamped). Pixels that see nothing are a dark grey
/// checkerboard, as in [`polylight_core::metrics::error_heatmap`].
///
/// # Panics
/// If a triangle of `triangles` refers to a vertex beyond `errors` (the
/// triangles must be those the hits were traced against).
#[must_use]
pub fn error_image(hits: &PrimaryHits, triangles: &[[u32; 3]], errors: &[[f64; 3]], scale: f64) -> Rgb8Image {
    let magnitude: Vec<[f32; 3]> = errors.iter().map(|e| [error_magnitude(e) as f32; 3]).collect();
    let img = hits.gather(triangles, &magnitude);
    let mut out = Rgb8Image::filled(img.width, img.height, [0; 3]);
    for y in 0..img.height {
        for x in 0..img.width {
            let i = img.index(x, y);
            let c = if img.covered(i) {
                // Radiance is premultiplied by coverage: undo it at silhouettes.
                let m = f64::from(img.pixels[i][0]) / f64::from(img.alpha[i]);
                cubehelix(m / scale).map(|v| (v * 255.0).round() as u8)
            } else {
                let g = if (x / HEATMAP_CHECKER + y / HEATMAP_CHECKER).is_multiple_of(2) { 40 } else { 64 };
                [g; 3]
            };
            out.put(x, y, c);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A `k × k` grid of vertices, two triangles per cell.
    fn grid(k: usize) -> Vec<[u32; 3]> {
        let id = |i: usize, j: usize| (j * k + i) as u32;
        let mut t = Vec::new();
        for j in 0..k - 1 {
            for i in 0..k - 1 {
                t.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
                t.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
            }
        }
        t
    }

    #[test]
    fn edges_are_unique_and_counted() {
        // k×k grid: (k−1)·k horizontal + the same vertical + (k−1)² diagonals.
        let k = 5;
        let e = mesh_edges(&grid(k), k * k).unwrap();
        assert_eq!(e.len(), 2 * (k - 1) * k + (k - 1) * (k - 1));
        assert!(e.iter().all(|[a, b]| a < b));
        assert!(matches!(mesh_edges(&[[0, 1, 9]], 3), Err(DiagnosticsError::Triangle { vertex: 9, .. })));
    }

    #[test]
    fn smooth_bias_has_small_noise_and_alternating_errors_large() {
        let k = 40;
        let tris = grid(k);
        let n = k * k;
        let d = VertexDiagnostics::new(&tris, &vec![true; n]).unwrap();
        let reference: Vec<[f64; 3]> = (0..n).map(|v| [0.5 + 0.001 * v as f64; 3]).collect();
        // A slowly varying bias: e = 0.01·(1 + sin(x/k·π)), x the column.
        let smooth: Vec<[f32; 3]> = (0..n)
            .map(|v| {
                let x = (v % k) as f64 / k as f64;
                let e = 0.01 * (1.0 + (x * std::f64::consts::PI).sin());
                reference[v].map(|r| (r + e) as f32)
            })
            .collect();
        let s = d.evaluate(&smooth, &reference, None).unwrap();
        assert!(s.rmse > 0.01, "{s:?}");
        // Neighbours differ by ≤ 0.01·π/k per step: noise ≪ RMSE.
        assert!(s.noise < 0.1 * s.rmse, "{s:?}");
        // ±δ in a checkerboard on the grid's columns and rows: every
        // horizontal and vertical edge sees 2δ, the diagonals 0.
        let delta = 0.01f64;
        let alt: Vec<[f32; 3]> = (0..n)
            .map(|v| {
                let sign = if (v % k + v / k).is_multiple_of(2) { 1.0 } else { -1.0 };
                reference[v].map(|r| (r + sign * delta) as f32)
            })
            .collect();
        let a = d.evaluate(&alt, &reference, None).unwrap();
        let hv = 2 * (k - 1) * k;
        let want = (hv as f64 * 4.0 * delta * delta / d.edges().len() as f64).sqrt();
        assert!((a.rmse - delta).abs() < 1e-6, "{a:?}");
        assert!((a.noise - want).abs() < 1e-6, "{a:?} vs {want}");
        assert!(a.noise > 1.2 * a.rmse && a.mean.abs() < 1e-6);
        // Independent noise: noise ≈ √2·RMSE.
        let mut rng = polylight_math::rng::Pcg32::from_key(&[3]);
        let iid: Vec<[f32; 3]> =
            reference.iter().map(|r| r.map(|x| (x + 0.01 * (rng.next_f64() - 0.5)) as f32)).collect();
        let i = d.evaluate(&iid, &reference, None).unwrap();
        let ratio = i.noise / (std::f64::consts::SQRT_2 * i.rmse);
        assert!((ratio - 1.0).abs() < 0.05, "{i:?}: ratio {ratio}");
    }

    #[test]
    fn mask_and_reference_noise() {
        let k = 4;
        let tris = grid(k);
        let n = k * k;
        // Only the first row: 3 horizontal edges.
        let mask: Vec<bool> = (0..n).map(|v| v < k).collect();
        let d = VertexDiagnostics::new(&tris, &mask).unwrap();
        assert_eq!((d.vertices(), d.edges().len()), (k, k - 1));
        let reference = vec![[1.0; 3]; n];
        // Errors outside the mask do not count.
        let method: Vec<[f32; 3]> = (0..n).map(|v| if v < k { [1.5; 3] } else { [9.0; 3] }).collect();
        let variance = vec![[0.01; 3]; n];
        let s = d.evaluate(&method, &reference, Some(&variance)).unwrap();
        assert!((s.rmse - 0.5).abs() < 1e-12 && s.noise < 1e-12 && (s.mean - 0.5).abs() < 1e-12);
        assert!((s.reference_rmse - 0.1).abs() < 1e-12, "{s:?}");
        assert!((s.reference_noise - 0.02f64.sqrt()).abs() < 1e-12, "{s:?}");
        assert!(matches!(d.evaluate(&method[..3], &reference, None), Err(DiagnosticsError::Length { .. })));
        assert_eq!(VertexDiagnostics::new(&tris, &vec![false; n]).unwrap_err(), DiagnosticsError::Empty);
    }

    /// A quad seen in the middle of the frame, every vertex off by the same
    /// error: covered pixels show cubehelix(|e|/scale), the rest the checkerboard.
    #[test]
    fn error_image_colours_covered_pixels_on_the_fixed_scale() {
        use glam::DVec3;
        use polylight_core::brdf::Lambert;
        use polylight_core::render::film::FilmSettings;
        use polylight_core::scene::camera::Camera;
        use polylight_core::scene::geometry::TriangleMesh;
        use polylight_core::scene::light::PolygonLight;
        use polylight_core::scene::{Material, Scene};
        let p = vec![
            DVec3::new(-0.5, -0.5, 0.0),
            DVec3::new(0.5, -0.5, 0.0),
            DVec3::new(0.5, 0.5, 0.0),
            DVec3::new(-0.5, 0.5, 0.0),
        ];
        let mesh = TriangleMesh::new(p, None, vec![[0, 1, 2], [0, 2, 3]]).unwrap();
        let cam = Camera::look_at(DVec3::new(0.0, 0.0, 3.0), DVec3::ZERO, DVec3::Y, 40.0, 32, 32).unwrap();
        let materials =
            vec![Material { name: "white".into(), brdf: std::sync::Arc::new(Lambert { albedo: [0.5; 3] }) }];
        let light_v = vec![
            DVec3::new(-0.5, -0.5, 2.0),
            DVec3::new(0.5, -0.5, 2.0),
            DVec3::new(0.5, 0.5, 2.0),
            DVec3::new(-0.5, 0.5, 2.0),
        ];
        let light = PolygonLight::new(light_v, [1.0; 3], false).unwrap();
        let scene = Scene::new(cam, materials, vec![(mesh, 0)], vec![light]).unwrap();
        let hits = PrimaryHits::trace(&scene, &FilmSettings::point()).unwrap();
        let e = 0.03;
        let errors = vec![[e, -e, e]; 4];
        let img = error_image(&hits, scene.shading().triangles(), &errors, 0.1);
        let want = cubehelix(e / 0.1).map(|v| (v * 255.0).round() as u8);
        assert_eq!(img.get(16, 16), want);
        assert_eq!(img.get(0, 0), [40; 3]);
    }
}
