//! Per-vertex visibility cube maps (`docs/method.md` §1.4, §2.4.1).
//!
//! Texel `(i, j)` of face `f` at resolution `R` is centred at
//! `(x_i, y_j) = (−1 + (2i+1)/R, −1 + (2j+1)/R)` with direction
//! `d = normalize(x_i U_f + y_j V_f + W_f)`. Storage index
//! `t = (f·R + j)·R + i`.
//!
//! Texel solid angles are the **exact** solid angles of the texel squares
//! ([`polylight_math::cubemap::rect_solid_angle`]) rather than the midpoint
//! rule: they sum to the face's `4π/6` to rounding, so the tree's leaf
//! means and the SH projection carry no O(h²) quadrature bias.
//!
//! `V = 0` where `d·n ≤ 0` without tracing (the tangent plane blocks, which also
//! removes self-shadowing leaks). With supersampling `s`, each texel averages
//! `s×s` stratified sub-directions (each one horizon-tested), so `V ∈ [0, 1]`.

use super::Occluder;
use glam::DVec3;
use polylight_math::cubemap::{omega, rect_solid_angle, texel_center};

/// Texel centres, directions and solid angles of one resolution, shared by all
/// vertices.
#[derive(Debug, Clone)]
pub struct TexelTable {
    resolution: usize,
    /// Face coordinate of texel column/row `i`: `x_i = y_i`.
    coords: Vec<f64>,
    /// Unit direction per texel, index `(f·R + j)·R + i`.
    dirs: Vec<DVec3>,
    /// Exact solid angle per texel of one face, index `j·R + i` (same on all faces).
    solid_angles: Vec<f64>,
}

impl TexelTable {
    /// The table of resolution `r ≥ 1`.
    ///
    /// # Panics
    /// If `r == 0`.
    #[must_use]
    pub fn new(r: usize) -> Self {
        assert!(r > 0, "cube-map resolution must be positive");
        let coords: Vec<f64> = (0..r).map(|i| texel_center(i, r)).collect();
        let h = 1.0 / r as f64;
        let mut solid_angles = Vec::with_capacity(r * r);
        for j in 0..r {
            for i in 0..r {
                let (x, y) = (coords[i], coords[j]);
                solid_angles.push(rect_solid_angle(x - h, x + h, y - h, y + h));
            }
        }
        let mut dirs = Vec::with_capacity(6 * r * r);
        for f in 0..6 {
            for j in 0..r {
                for i in 0..r {
                    dirs.push(omega(f, coords[i], coords[j]).normalize());
                }
            }
        }
        Self { resolution: r, coords, dirs, solid_angles }
    }

    /// Resolution `R` (texels per face edge).
    #[must_use]
    pub fn resolution(&self) -> usize {
        self.resolution
    }

    /// Texels per face, `R²`.
    #[must_use]
    pub fn texels_per_face(&self) -> usize {
        self.resolution * self.resolution
    }

    /// Face coordinate of texel column (or row) `i`.
    #[must_use]
    pub fn coord(&self, i: usize) -> f64 {
        self.coords[i]
    }

    /// Unit direction of texel `t = (f·R + j)·R + i`.
    #[must_use]
    pub fn dir(&self, t: usize) -> DVec3 {
        self.dirs[t]
    }

    /// Exact solid angle of texel `(i, j)` of any face, given as `j·R + i`.
    #[must_use]
    pub fn solid_angle(&self, face_texel: usize) -> f64 {
        self.solid_angles[face_texel]
    }
}

/// One vertex's visibility cube map, `V ∈ [0, 1]` per texel.
#[derive(Debug, Clone, PartialEq)]
pub struct VisibilityCubeMap {
    /// Resolution `R`.
    pub resolution: usize,
    /// `6R²` values, index `(f·R + j)·R + i`.
    pub values: Vec<f32>,
    /// Rays actually cast (texels above the horizon × sub-samples).
    pub rays: u64,
}

impl VisibilityCubeMap {
    /// The `R²` values of face `f`, row-major in `j`.
    #[must_use]
    pub fn face(&self, f: usize) -> &[f32] {
        let n = self.resolution * self.resolution;
        &self.values[f * n..(f + 1) * n]
    }

    /// `Σ V·dω` over the sphere (exact texel solid angles), in f64.
    #[must_use]
    pub fn visible_solid_angle(&self, table: &TexelTable) -> f64 {
        let n = table.texels_per_face();
        let mut s = 0.0;
        for (t, &v) in self.values.iter().enumerate() {
            s += f64::from(v) * table.solid_angle(t % n);
        }
        s
    }
}

/// Ray-casts the cube map of `table`'s resolution from `origin` (already
/// offset off the surface) for a surface with unit normal `normal`.
/// `supersampling = s` casts `s×s` stratified rays per texel (`s ≥ 1`).
pub fn trace_cube_map<O: Occluder + ?Sized>(
    occluder: &O,
    origin: DVec3,
    normal: DVec3,
    table: &TexelTable,
    supersampling: usize,
) -> VisibilityCubeMap {
    let r = table.resolution;
    let s = supersampling.max(1);
    let mut values = vec![0.0f32; 6 * r * r];
    let mut rays = 0u64;
    let h = 2.0 / r as f64;
    for f in 0..6 {
        for j in 0..r {
            for i in 0..r {
                let t = (f * r + j) * r + i;
                if s == 1 {
                    let d = table.dirs[t];
                    if d.dot(normal) > 0.0 {
                        rays += 1;
                        if !occluder.occluded(origin, d) {
                            values[t] = 1.0;
                        }
                    }
                    continue;
                }
                let (x0, y0) = (table.coords[i] - 0.5 * h, table.coords[j] - 0.5 * h);
                let mut visible = 0u32;
                for b in 0..s {
                    for a in 0..s {
                        let x = x0 + h * (a as f64 + 0.5) / s as f64;
                        let y = y0 + h * (b as f64 + 0.5) / s as f64;
                        let d = omega(f, x, y).normalize();
                        if d.dot(normal) > 0.0 {
                            rays += 1;
                            if !occluder.occluded(origin, d) {
                                visible += 1;
                            }
                        }
                    }
                }
                values[t] = visible as f32 / (s * s) as f32;
            }
        }
    }
    VisibilityCubeMap { resolution: r, values, rays }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::visibility::testutil::CapOccluder;
    use std::f64::consts::PI;

    #[test]
    fn texel_table_solid_angles_tile_the_sphere() {
        let t = TexelTable::new(16);
        let total: f64 = (0..6 * 256).map(|k| t.solid_angle(k % 256)).sum();
        assert!((total - 4.0 * PI).abs() < 1e-12, "{total}");
        for k in 0..6 * 256 {
            assert!((t.dir(k).length() - 1.0).abs() < 1e-15);
        }
    }

    #[test]
    fn unoccluded_cube_map_sees_the_hemisphere_and_cap_matches_analytic() {
        // No occluder: Σ V dω = 2π exactly, since antipodal texels have equal
        // solid angles and exactly one of each pair is above any horizon.
        let none = CapOccluder::none();
        let n = DVec3::new(0.3, -0.5, 0.8).normalize();
        for r in [8, 33] {
            let t = TexelTable::new(r);
            let m = trace_cube_map(&none, DVec3::ZERO, n, &t, 1);
            let err = (m.visible_solid_angle(&t) - 2.0 * PI).abs();
            assert!(err < 1e-12, "R = {r}: {err}");
        }
        // A cap of half-angle α around n occludes 2π(1 − cos α).
        let alpha: f64 = 0.6;
        let cap = CapOccluder::new(n, alpha);
        let t = TexelTable::new(32);
        let m = trace_cube_map(&cap, DVec3::ZERO, n, &t, 2);
        let want = 2.0 * PI - 2.0 * PI * (1.0 - alpha.cos());
        let got = m.visible_solid_angle(&t);
        assert!((got - want).abs() < 0.03, "{got} vs {want}");
    }
}
