//! Which polygons the `bspvt` light step integrates, with which weights
//! (ours, exact; `docs/method.md` §5.3).
//!
//! The light's face pieces `Q_f` are split down their face trees into
//! leaves with mean visibility `V̄`; paper eq. 5 needs `Σ V̄ ∫_leaf`. The
//! leaves of a face tile `Q_f` and the faces tile the whole light `P`, so
//! for any constant `c`,
//!
//! `Σ_{leaves of f} V̄ I(leaf) = c·I(Q_f) + Σ_{leaves of f} (V̄ − c) I(leaf)`,
//!
//! and likewise over the faces with `P`. With base 0 a face costs its
//! leaves with `V̄ > 0`, or — rebased to 1 — `Q_f` plus its leaves with
//! `V̄ < 1`; with `P` integrated once at base 1, a face costs its leaves with
//! `V̄ < 1`, or — rebased to 0 — `Q_f` plus its leaves with `V̄ > 0`.
//! [`Plan::make`] takes the cheaper global base and, per face, the cheaper
//! option: never more polygons than "the visible leaves" or "the whole light
//! minus the shadowed leaves", fewer when the light spans a lit face and a
//! shadowed one. A vertex that sees the whole light costs one polygon
//! however many faces and leaves the light crosses, one in full shadow none.
//! O(leaves).

use polylight_math::sphere::{Leaf, Piece, TreeScratch};

/// One polygon to integrate, with its weight.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Term {
    /// The weight of `∫_piece`.
    pub weight: f64,
    /// The polygon, in the [`TreeScratch`] arena.
    pub piece: Piece,
}

/// The terms of one light step; reusable.
#[derive(Debug, Default)]
pub struct Plan {
    terms: Vec<Term>,
}

impl Plan {
    /// Few polygons whose weighted integrals sum to `Σ V̄ ∫_leaf` over all
    /// leaves of `scratch`'s splits, where the splits' polygons (the light's
    /// face pieces) tile `whole` (the light, also in the arena).
    pub fn make(&mut self, scratch: &TreeScratch, whole: Piece) -> &[Term] {
        let whole = Term { weight: 1.0, piece: whole };
        self.terms.clear();
        let leaves = scratch.leaves();
        // Uniform visibility over the whole light (most vertices).
        if let Some(first) = leaves.first().map(|l| l.visibility)
            && leaves.iter().all(|l| l.visibility == first)
        {
            if first != 0.0 {
                self.terms.push(Term { weight: f64::from(first), ..whole });
            }
            return &self.terms;
        }
        let counts = |ls: &[Leaf]| {
            let lit = ls.iter().filter(|l| l.visibility > 0.0).count();
            let shadowed = ls.iter().filter(|l| l.visibility < 1.0).count();
            (lit, shadowed)
        };
        let (mut base0, mut base1) = (0, 1);
        for split in scratch.splits() {
            let (lit, shadowed) = counts(scratch.leaves_of(split));
            base0 += lit.min(1 + shadowed);
            base1 += shadowed.min(1 + lit);
        }
        let terms = &mut self.terms;
        let global_base = if base0 <= base1 { 0.0 } else { 1.0 };
        if global_base == 1.0 {
            terms.push(whole);
        }
        for split in scratch.splits() {
            let ls = scratch.leaves_of(split);
            let (lit, shadowed) = counts(ls);
            let (here, rebased) = if global_base == 0.0 { (lit, 1 + shadowed) } else { (shadowed, 1 + lit) };
            let base = if here <= rebased {
                global_base
            } else {
                let other = 1.0 - global_base;
                terms.push(Term { weight: other - global_base, piece: split.polygon });
                other
            };
            for l in ls {
                if f64::from(l.visibility) != base {
                    terms.push(Term { weight: f64::from(l.visibility) - base, piece: l.piece });
                }
            }
        }
        terms
    }

    /// The terms of the last [`Self::make`].
    #[must_use]
    pub fn terms(&self) -> &[Term] {
        &self.terms
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::{DVec3, Vec3};
    use polylight_math::rng::Pcg32;
    use polylight_math::sphere::{NO_LABEL, PlaneNode, SphericalPolygon, Verts, split_by_plane};

    /// A random tree appended to `nodes` (root returned, sibling pairs
    /// adjacent) whose leaves take values from `values`.
    fn random_valued_tree(rng: &mut Pcg32, depth: usize, values: &[f32], nodes: &mut Vec<PlaneNode>) -> u32 {
        fn build(rng: &mut Pcg32, slot: usize, depth: usize, values: &[f32], nodes: &mut Vec<PlaneNode>) {
            if depth == 0 || rng.next_f64() < 0.15 {
                let v = values[(rng.next_f64() * values.len() as f64) as usize % values.len()];
                nodes[slot] = PlaneNode::leaf(v);
                return;
            }
            let a = 2.0 * std::f64::consts::PI * rng.next_f64();
            let normal = Vec3::new(a.cos() as f32, a.sin() as f32, (0.8 * (rng.next_f64() - 0.5)) as f32);
            let child = nodes.len();
            nodes.push(PlaneNode::leaf(0.0));
            nodes.push(PlaneNode::leaf(0.0));
            nodes[slot] = PlaneNode::split(normal, child as u32);
            build(rng, child, depth - 1, values, nodes);
            build(rng, child + 1, depth - 1, values, nodes);
        }
        let root = nodes.len();
        nodes.push(PlaneNode::leaf(0.0));
        build(rng, root, depth, values, nodes);
        root as u32
    }

    fn quad() -> [DVec3; 4] {
        [DVec3::new(-0.6, -0.5, 1.0), DVec3::new(0.7, -0.4, 1.0), DVec3::new(0.5, 0.6, 1.0), DVec3::new(-0.5, 0.5, 1.0)]
    }

    /// Splits the quad by `cut` into two "faces" and each down its own tree.
    fn split_two_faces(scratch: &mut TreeScratch, nodes: &[PlaneNode], roots: [u32; 2], cut: DVec3) -> Piece {
        let (mut neg, mut pos) = (Verts::new(), Verts::new());
        split_by_plane(&quad(), cut, &mut neg, &mut pos);
        scratch.clear();
        scratch.split(nodes, roots[0], &neg, &vec![NO_LABEL; neg.len()]);
        scratch.split(nodes, roots[1], &pos, &vec![NO_LABEL; pos.len()]);
        scratch.push(&quad(), &[NO_LABEL; 4])
    }

    /// The plan's weighted polygons integrate to the same as the weighted
    /// leaves — checked with two linear functionals computed independently
    /// per polygon (solid angle, and all order-4 SH integrals) — and it never
    /// needs more polygons than either simple rule (leaves with V̄ > 0; whole
    /// minus leaves with V̄ < 1). The whole light is first cut in two by a
    /// plane (like two cube faces), each half split by its own tree.
    #[test]
    fn plan_preserves_the_weighted_sum_and_never_costs_more() {
        let mut rng = Pcg32::new(21, 5);
        let mut scratch = TreeScratch::default();
        let mut plan = Plan::default();
        let functional = |piece: &[DVec3]| -> Vec<f64> {
            let Some(p) = SphericalPolygon::from_clipped(piece) else { return vec![0.0; 17] };
            let mut v = vec![p.solid_angle()];
            v.extend(polylight_math::shint::integrate_sh(&p, 4));
            v
        };
        let (mut saved, mut cases) = (0usize, 0usize);
        for case in 0..60 {
            let values: &[f32] = [&[0.0, 1.0][..], &[0.0, 0.25, 1.0][..], &[0.3, 0.7][..]][case % 3];
            let mut nodes = Vec::new();
            let roots = [
                random_valued_tree(&mut rng, 5, values, &mut nodes),
                random_valued_tree(&mut rng, 5, values, &mut nodes),
            ];
            let whole = split_two_faces(&mut scratch, &nodes, roots, DVec3::new(1.0, 0.2, -0.1));
            let mut want = vec![0.0; 17];
            let leaves: Vec<Leaf> = scratch.leaves().to_vec();
            for leaf in &leaves {
                for (w, f) in want.iter_mut().zip(functional(scratch.vertices(leaf.piece))) {
                    *w += f64::from(leaf.visibility) * f;
                }
            }
            let direct = leaves.iter().filter(|l| l.visibility > 0.0).count();
            let complement = 1 + leaves.iter().filter(|l| l.visibility < 1.0).count();
            let terms = plan.make(&scratch, whole).to_vec();
            assert!(terms.len() <= direct.min(complement), "case {case}: {} > {direct}/{complement}", terms.len());
            saved += direct.min(complement) - terms.len();
            let mut got = [0.0; 17];
            for t in &terms {
                for (g, f) in got.iter_mut().zip(functional(scratch.vertices(t.piece))) {
                    *g += t.weight * f;
                }
            }
            for (g, w) in got.iter().zip(&want) {
                assert!((g - w).abs() < 1e-12, "case {case}: {g} vs {w}");
            }
            cases += 1;
        }
        assert!(saved > 0, "rebasing a face should beat the simple rules somewhere in {cases} cases");
    }

    /// A light across a fully lit and a fully shadowed face costs one polygon
    /// (the lit face's piece), where both simple rules need two or more.
    #[test]
    fn plan_integrates_only_the_lit_face_piece() {
        // Not a real BSPVT (equal siblings), but the plan must cope with any tree.
        let nodes = [
            PlaneNode::split(Vec3::new(0.0, 1.0, 0.1), 1),
            PlaneNode::leaf(1.0),
            PlaneNode::leaf(1.0),
            PlaneNode::split(Vec3::new(0.0, 1.0, -0.1), 4),
            PlaneNode::leaf(0.0),
            PlaneNode::leaf(0.0),
        ];
        let mut scratch = TreeScratch::default();
        let whole = split_two_faces(&mut scratch, &nodes, [0, 3], DVec3::X);
        assert_eq!(scratch.leaves().len(), 4);
        let mut plan = Plan::default();
        let terms = plan.make(&scratch, whole).to_vec();
        assert_eq!(terms.len(), 1);
        assert_eq!(terms[0].weight, 1.0);
        let (mut neg, mut pos) = (Verts::new(), Verts::new());
        split_by_plane(&quad(), DVec3::X, &mut neg, &mut pos);
        assert_eq!(scratch.vertices(terms[0].piece), &neg[..]);
    }
}
