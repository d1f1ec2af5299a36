//! SH visibility for the Wang et al. baseline (`docs/method.md` §6.1):
//! `v_j = Σ_faces Σ_texels V_t · Y_j(F_v⁻¹ d_t) · dω_t`, `j < n²`, in the fixed
//! tangent frame `F_v = Frame::from_normal(n)` (Duff et al. ONB of the vertex
//! normal; `ARCHITECTURE.md` § Conventions), from the same cube map as the
//! BSPVT, with the exact texel solid angles of [`super::cubemap`]. Computed
//! in f64, stored as f32. Lower orders are prefixes of higher ones (same
//! basis, index `k = l² + l + m`), so only the largest order is stored.

use super::cubemap::{TexelTable, VisibilityCubeMap};
use crate::storage::Slab;
use glam::DVec3;
use polylight_math::frame::Frame;
use polylight_math::sh::ShEvaluator;

/// The largest SH order the baseline uses (the paper's n = 16).
pub const MAX_SH_VISIBILITY_ORDER: usize = 16;

/// Per-vertex SH visibility coefficients, `order²` f32 per vertex.
#[derive(Debug, Clone, PartialEq)]
pub struct ShVisibility {
    order: usize,
    coeffs: Slab<f32>,
}

impl ShVisibility {
    /// From raw parts (deserialisation).
    ///
    /// # Errors
    /// If `coeffs.len()` is not a multiple of `order²` or `order` is out of range.
    pub fn from_parts(order: usize, coeffs: impl Into<Slab<f32>>) -> Result<Self, String> {
        let coeffs = coeffs.into();
        if !(1..=MAX_SH_VISIBILITY_ORDER).contains(&order) {
            return Err(format!("SH visibility order {order} outside 1..={MAX_SH_VISIBILITY_ORDER}"));
        }
        if !coeffs.len().is_multiple_of(order * order) {
            return Err(format!("{} coefficients is not a multiple of {}", coeffs.len(), order * order));
        }
        Ok(Self { order, coeffs })
    }

    /// Appends `other`'s vertices.
    ///
    /// # Errors
    /// Another order.
    pub fn append(&mut self, other: &ShVisibility) -> Result<(), String> {
        if other.order != self.order {
            return Err(format!("SH visibility of order {} cannot follow order {}", other.order, self.order));
        }
        self.coeffs.to_mut().extend_from_slice(&other.coeffs);
        Ok(())
    }

    /// Whether the coefficients are a view of a shared buffer (a
    /// memory-mapped cache file) rather than a vector of their own.
    #[must_use]
    pub fn is_shared(&self) -> bool {
        self.coeffs.is_shared()
    }

    /// Copies the coefficients out of a shared buffer, if they are a view.
    pub fn make_owned(&mut self) {
        self.coeffs.make_owned();
    }

    /// Stored order `n`.
    #[must_use]
    pub fn order(&self) -> usize {
        self.order
    }

    /// Number of vertices.
    #[must_use]
    pub fn num_vertices(&self) -> usize {
        self.coeffs.len() / (self.order * self.order)
    }

    /// All coefficients, vertex-major.
    #[must_use]
    pub fn raw(&self) -> &[f32] {
        &self.coeffs
    }

    /// The first `order²` coefficients of vertex `v` (`order ≤ self.order()`).
    ///
    /// # Panics
    /// If `order` exceeds the stored order or `v` is out of range.
    #[must_use]
    pub fn coefficients(&self, v: usize, order: usize) -> &[f32] {
        assert!(order <= self.order, "SH visibility stored up to order {}", self.order);
        let n2 = self.order * self.order;
        &self.coeffs[v * n2..v * n2 + order * order]
    }

    /// Bytes per vertex at order `n` (f32 storage).
    #[must_use]
    pub fn bytes_per_vertex(order: usize) -> usize {
        order * order * 4
    }

    pub(crate) fn new(order: usize, coeffs: Vec<f32>) -> Self {
        Self { order, coeffs: coeffs.into() }
    }
}

/// Projects one cube map onto the SH basis of `eval.order()` in the fixed
/// tangent frame of `normal`; `out.len() = order²`.
pub fn project_cube_map(
    map: &VisibilityCubeMap,
    table: &TexelTable,
    normal: DVec3,
    eval: &ShEvaluator,
    out: &mut [f64],
) {
    let order = eval.order();
    let frame = Frame::from_normal(normal);
    let mut y = vec![0.0; order * order];
    let mut scratch = vec![0.0; order * (order + 1) / 2];
    out.iter_mut().for_each(|o| *o = 0.0);
    let per_face = table.texels_per_face();
    for (t, &v) in map.values.iter().enumerate() {
        if v == 0.0 {
            continue;
        }
        let wv = f64::from(v) * table.solid_angle(t % per_face);
        eval.eval(frame.to_local(table.dir(t)), &mut y, &mut scratch);
        for (o, yk) in out.iter_mut().zip(&y) {
            *o += wv * yk;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::visibility::cubemap::trace_cube_map;
    use crate::visibility::testutil::TriangleSoup;
    use polylight_math::shint::integrate_sh;
    use polylight_math::sphere::SphericalPolygon;

    /// Visible region = upper hemisphere (4 octant triangles) minus a
    /// triangle occluder far above: its SH projection from the cube map must
    /// converge to the analytic polygon integrals (Wang recurrence via
    /// `integrate_sh`, an independent computation), in the local frame.
    #[test]
    fn sh_visibility_vs_analytic_polygon_integrals() {
        let n = DVec3::new(0.2, -0.3, 0.93).normalize();
        let frame = Frame::from_normal(n);
        // An occluding triangle, given in local coordinates, placed in world space.
        let local = [DVec3::new(0.3, 0.1, 1.0), DVec3::new(-0.4, 0.5, 1.0), DVec3::new(-0.2, -0.6, 1.0)];
        let mut soup = TriangleSoup::default();
        soup.triangles.push(local.map(|p| frame.to_world(p * 10.0)));
        let order = 8;
        let mut want = vec![0.0; order * order];
        let (x, y, z) = (DVec3::X, DVec3::Y, DVec3::Z);
        for oct in [[x, y, z], [y, -x, z], [-x, -y, z], [-y, x, z]] {
            let p = SphericalPolygon::new(&oct).unwrap();
            for (w, c) in want.iter_mut().zip(integrate_sh(&p, order)) {
                *w += c;
            }
        }
        let occ = SphericalPolygon::from_clipped(&local).unwrap();
        for (w, c) in want.iter_mut().zip(integrate_sh(&occ, order)) {
            *w -= c;
        }
        let eval = ShEvaluator::new(order);
        let mut errs = Vec::new();
        for (r, s) in [(16, 2), (64, 2)] {
            let table = TexelTable::new(r);
            let map = trace_cube_map(&soup, DVec3::ZERO, n, &table, s);
            let mut got = vec![0.0; order * order];
            project_cube_map(&map, &table, n, &eval, &mut got);
            let err = got.iter().zip(&want).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
            errs.push(err);
        }
        // Boundary-texel discretisation error is O(1/R): 4× finer → clearly smaller.
        assert!(errs[1] < 0.5 * errs[0], "{errs:?}");
        assert!(errs[1] < 1.5e-2, "{errs:?}");
    }
}
