//! Splitting a spherical polygon down a binary tree of planes through the
//! origin — the render-time traversal of a BSPVT (`algorithms.md` §2.4, §2.6).
//!
//! Every BSPVT split line `sin θ·x − cos θ·y + c = 0` on a cube face is the
//! great circle with normal `N = sin θ·U_f − cos θ·V_f + c·W_f` (§2.3), so
//! the 2-D split of the original code is exactly a 3-D split by `N·d < 0`
//! (child 0) / `N·d ≥ 0` (child 1). Working in 3-D on unnormalised vertices
//! avoids the gnomonic projection and its division entirely.

use super::polygon::{Verts, split_by_plane};
use glam::DVec3;
use smallvec::SmallVec;

/// One node as the traversal sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PlaneNode {
    /// A leaf with mean visibility `V̄ ∈ [0, 1]`.
    Leaf(f32),
    /// An internal node: `N·d < 0` → `children[0]`, `N·d ≥ 0` → `children[1]`.
    Split {
        /// Plane normal `N` (any length).
        normal: DVec3,
        /// Child node ids.
        children: [u32; 2],
    },
}

/// Read access to a flat tree of [`PlaneNode`]s.
pub trait PlaneTree {
    /// The node with id `id`.
    fn node(&self, id: u32) -> PlaneNode;
}

impl PlaneTree for [PlaneNode] {
    fn node(&self, id: u32) -> PlaneNode {
        self[id as usize]
    }
}

/// Reusable buffers for [`split_by_tree`]; keeps the per-vertex loop free of
/// allocation once warmed up.
#[derive(Debug, Default)]
pub struct TreeScratch {
    stack: SmallVec<[(u32, Verts); 16]>,
    pool: Vec<Verts>,
}

/// Splits the convex polygon `polygon` (vertices of any length, either
/// orientation) down the tree from `root`, calling `visit(V̄, piece)` for
/// every leaf piece with at least 3 vertices. Pieces are *not* normalised,
/// cleaned or re-oriented (the caller clips them further first). Leaves with
/// `V̄ = 0` are reported too; the caller decides whether to skip them.
pub fn split_by_tree<T: PlaneTree + ?Sized, F: FnMut(f32, &[DVec3])>(
    tree: &T,
    root: u32,
    polygon: &[DVec3],
    scratch: &mut TreeScratch,
    mut visit: F,
) {
    let TreeScratch { stack, pool } = scratch;
    let mut first = pool.pop().unwrap_or_default();
    first.clear();
    first.extend_from_slice(polygon);
    stack.push((root, first));
    while let Some((id, verts)) = stack.pop() {
        match tree.node(id) {
            PlaneNode::Leaf(v) => {
                visit(v, &verts);
                pool.push(verts);
            }
            PlaneNode::Split { normal, children } => {
                let mut neg = pool.pop().unwrap_or_default();
                let mut pos = pool.pop().unwrap_or_default();
                split_by_plane(&verts, normal, &mut neg, &mut pos);
                pool.push(verts);
                for (child, part) in [(children[1], pos), (children[0], neg)] {
                    if part.len() >= 3 {
                        stack.push((child, part));
                    } else {
                        pool.push(part);
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Pcg32;
    use crate::sphere::SphericalPolygon;

    /// A random tree of depth `depth` over arbitrary planes.
    fn random_tree(rng: &mut Pcg32, depth: usize, nodes: &mut Vec<PlaneNode>) -> u32 {
        let id = nodes.len() as u32;
        if depth == 0 {
            nodes.push(PlaneNode::Leaf(rng.next_f64() as f32));
            return id;
        }
        nodes.push(PlaneNode::Leaf(0.0));
        // Planes passing within ~0.3 rad of the pole, so they cut the test quads.
        let a = 2.0 * std::f64::consts::PI * rng.next_f64();
        let normal = DVec3::new(a.cos(), a.sin(), 0.6 * (rng.next_f64() - 0.5));
        let a = random_tree(rng, depth - 1, nodes);
        let b = random_tree(rng, depth - 1, nodes);
        nodes[id as usize] = PlaneNode::Split { normal, children: [a, b] };
        id
    }

    /// The leaf pieces tile the polygon: their solid angles sum to its own,
    /// and Σ V̄·Ω(piece) equals a Monte Carlo estimate that classifies random
    /// directions by walking the tree point-wise (an independent query).
    #[test]
    fn pieces_tile_the_polygon_and_weights_match_pointwise_classification() {
        let mut rng = Pcg32::new(1, 2);
        let mut nodes = Vec::new();
        let root = random_tree(&mut rng, 6, &mut nodes);
        let quad = [
            DVec3::new(-0.6, -0.5, 1.0),
            DVec3::new(0.7, -0.4, 1.0),
            DVec3::new(0.5, 0.6, 1.0),
            DVec3::new(-0.5, 0.5, 1.0),
        ];
        let poly = SphericalPolygon::from_clipped(&quad).unwrap();
        let mut scratch = TreeScratch::default();
        let (mut area, mut weighted, mut pieces) = (0.0, 0.0, 0);
        split_by_tree(nodes.as_slice(), root, &quad, &mut scratch, |v, piece| {
            if let Some(p) = SphericalPolygon::from_clipped(piece) {
                area += p.solid_angle();
                weighted += f64::from(v) * p.solid_angle();
                pieces += 1;
            }
        });
        assert!(pieces > 4);
        assert!((area - poly.solid_angle()).abs() < 1e-13, "{area} vs {}", poly.solid_angle());
        // Point-wise: sample uniformly on the flat quad's gnomonic image and weight by solid angle.
        let classify = |d: DVec3| {
            let mut id = root;
            loop {
                match nodes[id as usize] {
                    PlaneNode::Leaf(v) => return f64::from(v),
                    PlaneNode::Split { normal, children } => id = children[usize::from(normal.dot(d) >= 0.0)],
                }
            }
        };
        let n = 200_000;
        let (mut sum, mut sum_w) = (0.0, 0.0);
        for _ in 0..n {
            // Bilinear point in the planar quad z = 1, weight dω = dA / r³.
            let (u, v) = (rng.next_f64(), rng.next_f64());
            let p = quad[0].lerp(quad[1], u).lerp(quad[3].lerp(quad[2], u), v);
            let jac = ((quad[1] - quad[0]).lerp(quad[2] - quad[3], v))
                .cross((quad[3] - quad[0]).lerp(quad[2] - quad[1], u))
                .z
                .abs();
            let w = jac / p.length().powi(3);
            sum += w * classify(p);
            sum_w += w;
        }
        let estimate = sum / sum_w * poly.solid_angle();
        // The MC standard error here is ~1e-3 of Ω; allow 5e-3.
        assert!((estimate - weighted).abs() < 5e-3 * poly.solid_angle(), "{estimate} vs {weighted}");
    }

    #[test]
    fn scratch_is_reused_without_growth() {
        let mut rng = Pcg32::new(3, 3);
        let mut nodes = Vec::new();
        let root = random_tree(&mut rng, 5, &mut nodes);
        let tri = [DVec3::X, DVec3::Y, DVec3::Z];
        let mut scratch = TreeScratch::default();
        split_by_tree(nodes.as_slice(), root, &tri, &mut scratch, |_, _| {});
        let pooled = scratch.pool.len();
        for _ in 0..10 {
            split_by_tree(nodes.as_slice(), root, &tri, &mut scratch, |_, _| {});
        }
        assert_eq!(scratch.pool.len(), pooled);
    }
}
