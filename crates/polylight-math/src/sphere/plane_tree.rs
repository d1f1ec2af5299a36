//! Splitting a spherical polygon down a binary tree of planes through the
//! origin — the render-time traversal of a BSPVT (`algorithms.md` §2.4, §2.6).
//!
//! Every BSPVT split line `sin θ·x − cos θ·y + c = 0` on a cube face is the
//! great circle with normal `N = sin θ·U_f − cos θ·V_f + c·W_f` (§2.3), so
//! the 2-D split of the original code is exactly a 3-D split by `N·d < 0`
//! (child 0) / `N·d ≥ 0` (child 1). Working in 3-D on unnormalised vertices
//! avoids the gnomonic projection and its division entirely.

use glam::DVec3;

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

/// One leaf piece of a [`TreeScratch::split`]: its `V̄` and where its
/// vertices are in the scratch's arena ([`TreeScratch::piece`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Leaf {
    /// The leaf's mean visibility `V̄`.
    pub visibility: f32,
    start: u32,
    len: u32,
}

/// The pieces of one or more tree splits, and the reusable buffers that make
/// them: polygons live in one vertex arena addressed by ranges, so the
/// traversal never moves a polygon (a piece that lies on one side of a node's
/// plane is passed down by its range, uncopied) and allocates nothing once
/// warmed up.
#[derive(Debug, Default)]
pub struct TreeScratch {
    arena: Vec<DVec3>,
    /// `labels[i]`: the plane carrying the edge from `arena[i]` to the next
    /// vertex of its polygon (see [`TreeScratch::split_labelled`]).
    labels: Vec<u32>,
    /// `(node, start, len)` still to visit.
    stack: Vec<(u32, u32, u32)>,
    leaves: Vec<Leaf>,
    dots: Vec<f64>,
    /// One entry per [`Self::split`] since the last clear.
    tops: Vec<Top>,
    terms: Vec<Term>,
}

/// Edge label meaning "on no known plane": such edges are never merged with
/// others (`sphere::boundary`). Given to the edges of unlabelled input.
pub const NO_LABEL: u32 = u32::MAX;

/// Labels from this value on name tree nodes: an edge made by the split at
/// node `id` is labelled `NODE_LABEL_BASE + id`. Callers' own labels must be
/// below it.
pub const NODE_LABEL_BASE: u32 = 1 << 31;

/// The polygon one [`TreeScratch::split`] started from and its leaves.
#[derive(Debug, Clone, Copy)]
struct Top {
    start: u32,
    len: u32,
    leaves: (u32, u32),
}

/// One polygon to integrate, with its weight, from [`TreeScratch::plan`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Term {
    /// The weight of `∫_piece`.
    pub weight: f64,
    start: u32,
    len: u32,
}

impl TreeScratch {
    /// Forgets all pieces (keeps the buffers).
    pub fn clear(&mut self) {
        self.arena.clear();
        self.labels.clear();
        self.leaves.clear();
        self.tops.clear();
    }

    /// The terms of the last [`Self::plan`] as `(weight, polygon)`.
    pub fn planned(&self) -> impl Iterator<Item = (f64, &[DVec3])> {
        self.terms.iter().map(|t| (t.weight, self.term_piece(t)))
    }

    /// The terms of the last [`Self::plan_labelled`] as `(weight, polygon,
    /// edge labels)`.
    pub fn planned_labelled(&self) -> impl Iterator<Item = (f64, &[DVec3], &[u32])> {
        self.terms.iter().map(|t| {
            let r = t.start as usize..(t.start + t.len) as usize;
            (t.weight, &self.arena[r.clone()], &self.labels[r])
        })
    }

    /// The vertices of a planned term.
    #[must_use]
    pub fn term_piece(&self, term: &Term) -> &[DVec3] {
        &self.arena[term.start as usize..(term.start + term.len) as usize]
    }

    /// Few polygons whose weighted integrals sum to `Σ V̄ ∫_leaf` over all
    /// leaves of the splits since the last clear, where the splits' polygons
    /// (the light's face pieces `Q_f`) tile `whole` (the light).
    ///
    /// **Rebasing (ours, exact).** The leaves of a face tile `Q_f`, so for a
    /// constant `c`, `Σ_leaves V̄ I(leaf) = c·I(Q_f) + Σ_leaves (V̄ − c) I(leaf)`,
    /// and the faces tile `whole` likewise. With base 0 a face costs its
    /// leaves with `V̄ > 0`, or — rebased to 1 — `Q_f` plus its leaves with
    /// `V̄ < 1`; with `whole` integrated once at base 1, a face costs its
    /// leaves with `V̄ < 1`, or — rebased to 0 — `Q_f` plus its leaves with
    /// `V̄ > 0`. The plan takes the cheaper global base and, per face, the
    /// cheaper option: never more polygons than "the visible leaves" or
    /// "the whole light minus the shadowed leaves", fewer when the light
    /// spans a lit face and a shadowed one. O(leaves).
    pub fn plan(&mut self, whole: &[DVec3]) -> &[Term] {
        self.labels.extend(std::iter::repeat_n(NO_LABEL, whole.len()));
        self.plan_after_labels(whole)
    }

    /// [`Self::plan`] with the edge labels of `whole` (as given to
    /// [`Self::split_labelled`]), for [`Self::planned_labelled`].
    pub fn plan_labelled(&mut self, whole: &[DVec3], labels: &[u32]) -> &[Term] {
        assert_eq!(whole.len(), labels.len(), "one label per edge");
        self.labels.extend_from_slice(labels);
        self.plan_after_labels(whole)
    }

    fn plan_after_labels(&mut self, whole: &[DVec3]) -> &[Term] {
        let whole_start = self.arena.len() as u32;
        self.arena.extend_from_slice(whole);
        let whole = Term { weight: 1.0, start: whole_start, len: whole.len() as u32 };
        self.terms.clear();
        // Uniform visibility over the whole light (most vertices).
        if let Some(first) = self.leaves.first().map(|l| l.visibility)
            && self.leaves.iter().all(|l| l.visibility == first)
        {
            if first != 0.0 {
                self.terms.push(Term { weight: f64::from(first), ..whole });
            }
            return &self.terms;
        }
        let (leaves, terms) = (&self.leaves, &mut self.terms);
        let counts = |t: &Top| {
            let ls = &leaves[t.leaves.0 as usize..t.leaves.1 as usize];
            let lit = ls.iter().filter(|l| l.visibility > 0.0).count();
            let shadowed = ls.iter().filter(|l| l.visibility < 1.0).count();
            (lit, shadowed)
        };
        let (mut base0, mut base1) = (0, 1);
        for t in &self.tops {
            let (lit, shadowed) = counts(t);
            base0 += lit.min(1 + shadowed);
            base1 += shadowed.min(1 + lit);
        }
        let emit = |terms: &mut Vec<Term>, t: &Top, base: f64, keep: &dyn Fn(f32) -> bool| {
            for l in &leaves[t.leaves.0 as usize..t.leaves.1 as usize] {
                if keep(l.visibility) {
                    terms.push(Term { weight: f64::from(l.visibility) - base, start: l.start, len: l.len });
                }
            }
        };
        let global_base = if base0 <= base1 { 0.0 } else { 1.0 };
        if global_base == 1.0 {
            terms.push(whole);
        }
        for t in &self.tops {
            let (lit, shadowed) = counts(t);
            let (here, rebased) = if global_base == 0.0 { (lit, 1 + shadowed) } else { (shadowed, 1 + lit) };
            let face = Term { weight: 0.0, start: t.start, len: t.len };
            let base = if here <= rebased {
                global_base
            } else {
                let other = 1.0 - global_base;
                terms.push(Term { weight: other - global_base, ..face });
                other
            };
            emit(terms, t, base, &|v| f64::from(v) != base);
        }
        terms
    }

    /// The leaf pieces of all splits since the last [`Self::clear`].
    #[must_use]
    pub fn leaves(&self) -> &[Leaf] {
        &self.leaves
    }

    /// The vertices of `leaf`.
    #[must_use]
    pub fn piece(&self, leaf: &Leaf) -> &[DVec3] {
        &self.arena[leaf.start as usize..(leaf.start + leaf.len) as usize]
    }

    /// Splits the convex polygon `polygon` (vertices of any length, either
    /// orientation) down the tree from `root`, appending every leaf piece
    /// with at least 3 vertices to [`Self::leaves`] — in the same order and
    /// with the same vertices as [`split_by_plane`](super::split_by_plane) applied node by node.
    /// Pieces are *not* normalised, cleaned or re-oriented; leaves with
    /// `V̄ = 0` are reported too.
    pub fn split<T: PlaneTree + ?Sized>(&mut self, tree: &T, root: u32, polygon: &[DVec3]) {
        self.labels.extend(std::iter::repeat_n(NO_LABEL, polygon.len()));
        self.split_after_labels(tree, root, polygon);
    }

    /// [`Self::split`] carrying edge labels: `labels[i]` names the plane of
    /// the edge from `polygon[i]` to `polygon[i+1]` (below
    /// [`NODE_LABEL_BASE`]); every piece's edges are labelled in the arena —
    /// a cut edge keeps its label, an edge made by the split at node `id` is
    /// `NODE_LABEL_BASE + id` — so edges of different pieces on one great
    /// circle are found exactly (`sphere::boundary`). Vertices are the same,
    /// bit for bit, as [`Self::split`]'s.
    pub fn split_labelled<T: PlaneTree + ?Sized>(&mut self, tree: &T, root: u32, polygon: &[DVec3], labels: &[u32]) {
        assert_eq!(polygon.len(), labels.len(), "one label per edge");
        self.labels.extend_from_slice(labels);
        self.split_after_labels(tree, root, polygon);
    }

    fn split_after_labels<T: PlaneTree + ?Sized>(&mut self, tree: &T, root: u32, polygon: &[DVec3]) {
        let start = self.arena.len() as u32;
        self.arena.extend_from_slice(polygon);
        let first_leaf = self.leaves.len() as u32;
        self.stack.push((root, start, polygon.len() as u32));
        while let Some((id, start, len)) = self.stack.pop() {
            let node = tree.node(id);
            if let PlaneNode::Split { normal, children } = node {
                let (s, m) = (start as usize, len as usize);
                self.dots.clear();
                self.dots.extend(self.arena[s..s + m].iter().map(|d| normal.dot(*d)));
                let negatives = self.dots.iter().filter(|d| **d < 0.0).count();
                if negatives == 0 || negatives == m {
                    // Wholly on one side: pass the range down as is.
                    self.stack.push((children[usize::from(negatives == 0)], start, len));
                    continue;
                }
            }
            match node {
                PlaneNode::Leaf(visibility) => self.leaves.push(Leaf { visibility, start, len }),
                PlaneNode::Split { children, .. } => {
                    // `self.dots` still holds this node's dot products.
                    let (s, m) = (start as usize, len as usize);
                    // Positive side first on the stack, so the negative child is visited first.
                    let neg = self.side(s, m, false, NODE_LABEL_BASE + id);
                    let pos = self.side(s, m, true, NODE_LABEL_BASE + id);
                    for (child, (b, n)) in [(children[1], pos), (children[0], neg)] {
                        if n >= 3 {
                            self.stack.push((child, b, n));
                        }
                    }
                }
            }
        }
        self.tops.push(Top { start, len: polygon.len() as u32, leaves: (first_leaf, self.leaves.len() as u32) });
    }

    /// Appends the side `n·d ≥ 0` (`positive`) or `n·d < 0` of the arena
    /// polygon `[s, s + m)` (dot products in `self.dots`) to the arena: the
    /// Sutherland–Hodgman pass of [`split_by_plane`](super::split_by_plane), bit for bit.
    /// Edge labels follow the rule of
    /// [`clip_by_plane_labelled`](super::clip_by_plane_labelled), the new
    /// edge along this node's plane getting `plane`.
    fn side(&mut self, s: usize, m: usize, positive: bool, plane: u32) -> (u32, u32) {
        let begin = self.arena.len();
        let (mut prev, mut dp, mut lp) = (self.arena[s + m - 1], self.dots[m - 1], self.labels[s + m - 1]);
        for i in 0..m {
            let (cur, dc, lc) = (self.arena[s + i], self.dots[i], self.labels[s + i]);
            let keep = (dc >= 0.0) == positive;
            if (dp >= 0.0) != (dc >= 0.0) {
                let t = dp / (dp - dc);
                self.arena.push(prev + t * (cur - prev));
                self.labels.push(if keep { lp } else { plane });
            }
            if keep {
                self.arena.push(cur);
                self.labels.push(lc);
            }
            prev = cur;
            dp = dc;
            lp = lc;
        }
        (begin as u32, (self.arena.len() - begin) as u32)
    }
}

/// Splits the convex polygon `polygon` down the tree from `root`
/// ([`TreeScratch::split`] after a [`TreeScratch::clear`]) and calls
/// `visit(V̄, piece)` for every leaf piece with at least 3 vertices.
pub fn split_by_tree<T: PlaneTree + ?Sized, F: FnMut(f32, &[DVec3])>(
    tree: &T,
    root: u32,
    polygon: &[DVec3],
    scratch: &mut TreeScratch,
    mut visit: F,
) {
    scratch.clear();
    scratch.split(tree, root, polygon);
    for leaf in &scratch.leaves {
        visit(leaf.visibility, scratch.piece(leaf));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Pcg32;
    use crate::sphere::{SphericalPolygon, split_by_plane};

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
        let capacity = (scratch.arena.capacity(), scratch.stack.capacity(), scratch.leaves.capacity());
        for _ in 0..10 {
            split_by_tree(nodes.as_slice(), root, &tri, &mut scratch, |_, _| {});
        }
        assert_eq!((scratch.arena.capacity(), scratch.stack.capacity(), scratch.leaves.capacity()), capacity);
    }

    /// A quad around a random direction near +z.
    fn random_quad(rng: &mut Pcg32) -> [DVec3; 4] {
        let c = DVec3::new(rng.next_f64() - 0.5, rng.next_f64() - 0.5, 1.0);
        [
            c + DVec3::new(-0.4, -0.3, 0.0),
            c + DVec3::new(0.5, -0.3, 0.1),
            c + DVec3::new(0.4, 0.4, 0.0),
            c + DVec3::new(-0.3, 0.3, -0.1),
        ]
    }

    /// The arena traversal yields exactly the pieces of a naive recursive
    /// split by [`split_by_plane`](super::split_by_plane) at every node (same order, same bits).
    #[test]
    fn arena_split_equals_recursive_plane_splits() {
        fn naive(nodes: &[PlaneNode], id: u32, poly: Vec<DVec3>, out: &mut Vec<(f32, Vec<DVec3>)>) {
            match nodes[id as usize] {
                PlaneNode::Leaf(v) => out.push((v, poly)),
                PlaneNode::Split { normal, children } => {
                    let (mut neg, mut pos) = (Default::default(), Default::default());
                    split_by_plane(&poly, normal, &mut neg, &mut pos);
                    for (child, part) in [(children[0], neg), (children[1], pos)] {
                        if part.len() >= 3 {
                            naive(nodes, child, part.to_vec(), out);
                        }
                    }
                }
            }
        }
        let mut rng = Pcg32::new(8, 1);
        let mut scratch = TreeScratch::default();
        for _ in 0..20 {
            let mut nodes = Vec::new();
            let root = random_tree(&mut rng, 6, &mut nodes);
            let quad = random_quad(&mut rng);
            let mut want = Vec::new();
            naive(&nodes, root, quad.to_vec(), &mut want);
            let mut got = Vec::new();
            split_by_tree(nodes.as_slice(), root, &quad, &mut scratch, |v, p| got.push((v, p.to_vec())));
            assert_eq!(got, want);
        }
    }

    /// Distance (as `|n̂·x̂|`) within which an edge endpoint counts as on its
    /// labelled plane: clip intersections are on the plane to rounding.
    const ON_PLANE: f64 = 1e-12;

    /// Labelled splitting leaves the vertices bit-identical, and every
    /// piece's edge lies on the plane its label names: an input edge's plane
    /// (through the origin and its two input vertices) or a node's plane —
    /// checked geometrically, independently of the labelling rule.
    #[test]
    fn labelled_split_names_the_plane_of_every_edge() {
        let mut rng = Pcg32::new(9, 3);
        let (mut plain, mut labelled) = (TreeScratch::default(), TreeScratch::default());
        for _ in 0..20 {
            let mut nodes = Vec::new();
            let root = random_tree(&mut rng, 6, &mut nodes);
            let quad = random_quad(&mut rng);
            plain.clear();
            plain.split(nodes.as_slice(), root, &quad);
            labelled.clear();
            labelled.split_labelled(nodes.as_slice(), root, &quad, &[0, 1, 2, 3]);
            assert_eq!(plain.leaves(), labelled.leaves());
            let plane = |label: u32| -> DVec3 {
                if label >= NODE_LABEL_BASE {
                    match nodes[(label - NODE_LABEL_BASE) as usize] {
                        PlaneNode::Split { normal, .. } => normal.normalize(),
                        PlaneNode::Leaf(_) => panic!("label {label} names a leaf"),
                    }
                } else {
                    let i = label as usize;
                    quad[i].cross(quad[(i + 1) % 4]).normalize()
                }
            };
            let mut edges = 0;
            for leaf in labelled.leaves() {
                assert_eq!(plain.piece(leaf), labelled.piece(leaf));
                let r = leaf.start as usize..(leaf.start + leaf.len) as usize;
                let (v, l) = (&labelled.arena[r.clone()], &labelled.labels[r]);
                for i in 0..v.len() {
                    let n = plane(l[i]);
                    for p in [v[i], v[(i + 1) % v.len()]] {
                        assert!(n.dot(p.normalize()).abs() < ON_PLANE, "edge {i} is off plane {}", l[i]);
                    }
                    edges += 1;
                }
            }
            assert!(edges > 12);
        }
    }

    /// A random tree whose leaves take values from `values`.
    fn random_valued_tree(rng: &mut Pcg32, depth: usize, values: &[f32], nodes: &mut Vec<PlaneNode>) -> u32 {
        let id = nodes.len() as u32;
        if depth == 0 || rng.next_f64() < 0.15 {
            nodes.push(PlaneNode::Leaf(values[(rng.next_f64() * values.len() as f64) as usize % values.len()]));
            return id;
        }
        nodes.push(PlaneNode::Leaf(0.0));
        let a = 2.0 * std::f64::consts::PI * rng.next_f64();
        let normal = DVec3::new(a.cos(), a.sin(), 0.8 * (rng.next_f64() - 0.5));
        let c0 = random_valued_tree(rng, depth - 1, values, nodes);
        let c1 = random_valued_tree(rng, depth - 1, values, nodes);
        nodes[id as usize] = PlaneNode::Split { normal, children: [c0, c1] };
        id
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
        let quad = [
            DVec3::new(-0.6, -0.5, 1.0),
            DVec3::new(0.7, -0.4, 1.0),
            DVec3::new(0.5, 0.6, 1.0),
            DVec3::new(-0.5, 0.5, 1.0),
        ];
        let functional = |piece: &[DVec3]| -> Vec<f64> {
            let Some(p) = SphericalPolygon::from_clipped(piece) else { return vec![0.0; 17] };
            let mut v = vec![p.solid_angle()];
            v.extend(crate::shint::integrate_sh(&p, 4));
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
            let (mut neg, mut pos) = (Default::default(), Default::default());
            split_by_plane(&quad, DVec3::new(1.0, 0.2, -0.1), &mut neg, &mut pos);
            scratch.clear();
            scratch.split(nodes.as_slice(), roots[0], &neg);
            scratch.split(nodes.as_slice(), roots[1], &pos);
            let mut want = vec![0.0; 17];
            let leaves: Vec<Leaf> = scratch.leaves().to_vec();
            for leaf in &leaves {
                for (w, f) in want.iter_mut().zip(functional(scratch.piece(leaf))) {
                    *w += f64::from(leaf.visibility) * f;
                }
            }
            let direct = leaves.iter().filter(|l| l.visibility > 0.0).count();
            let complement = 1 + leaves.iter().filter(|l| l.visibility < 1.0).count();
            let terms = scratch.plan(&quad).to_vec();
            assert!(terms.len() <= direct.min(complement), "case {case}: {} > {direct}/{complement}", terms.len());
            saved += direct.min(complement) - terms.len();
            let mut got = [0.0; 17];
            for t in &terms {
                for (g, f) in got.iter_mut().zip(functional(scratch.term_piece(t))) {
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
        let nodes = [
            PlaneNode::Split { normal: DVec3::new(0.0, 1.0, 0.1), children: [1, 2] },
            PlaneNode::Leaf(1.0),
            PlaneNode::Leaf(1.0),
            PlaneNode::Split { normal: DVec3::new(0.0, 1.0, -0.1), children: [4, 5] },
            PlaneNode::Leaf(0.0),
            PlaneNode::Leaf(0.0),
        ];
        // Not a real BSPVT (equal siblings), but the plan must cope with any tree.
        let quad = [
            DVec3::new(-0.6, -0.5, 1.0),
            DVec3::new(0.7, -0.4, 1.0),
            DVec3::new(0.5, 0.6, 1.0),
            DVec3::new(-0.5, 0.5, 1.0),
        ];
        let (mut neg, mut pos) = (Default::default(), Default::default());
        split_by_plane(&quad, DVec3::X, &mut neg, &mut pos);
        let mut scratch = TreeScratch::default();
        scratch.clear();
        scratch.split(nodes.as_slice(), 0, &neg);
        scratch.split(nodes.as_slice(), 3, &pos);
        assert_eq!(scratch.leaves().len(), 4);
        let terms = scratch.plan(&quad).to_vec();
        assert_eq!(terms.len(), 1);
        assert_eq!(terms[0].weight, 1.0);
        assert_eq!(scratch.term_piece(&terms[0]), &neg[..]);
    }
}
