//! Flat binary trees of planes through the origin, and the splitting of a
//! spherical polygon down such a tree — the render-time traversal of a
//! BSPVT (`docs/method.md` §2.3).
//!
//! Every BSPVT split line `sin θ·x − cos θ·y + c = 0` on a cube face is the
//! great circle with normal `N = sin θ·U_f − cos θ·V_f + c·W_f`, so the 2-D
//! split of the original renderer is exactly a 3-D split by `N·d < 0`
//! (child 0) / `N·d ≥ 0` (child 1). Working in 3-D on unnormalised vertices
//! avoids the gnomonic projection and its division entirely.
//!
//! [`PlaneNode`] is the one tree representation: the visibility trees store
//! it, and [`TreeScratch::split`] reads it. Which pieces to integrate with
//! which weights (the visibility logic) is the caller's business; this
//! module only cuts.

use glam::{DVec3, Vec3};

/// The top bit of [`PlaneNode`]'s link marks a leaf.
const LEAF_FLAG: u32 = 1 << 31;

/// A 16-byte node of a flat plane tree: three `f32` and a `u32` link.
///
/// * Internal: the plane normal `N` (any length; `N·d < 0` → child 0,
///   `N·d ≥ 0` → child 1) and the index of child 0 — child 1 is the next
///   node, so siblings are stored as a pair.
/// * Leaf: a value (a BSPVT's mean visibility `V̄`) in the first float, and
///   the leaf flag in the link.
///
/// The normal is stored in `f32` (compact, cache-friendly) and widened
/// exactly to `f64` for every test, so a tree answers the same for its
/// builder and its users.
#[derive(Debug, Clone, Copy, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C)]
pub struct PlaneNode {
    data: [f32; 3],
    link: u32,
}

/// A decoded [`PlaneNode`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum NodeKind {
    /// A leaf and its value.
    Leaf(f32),
    /// An internal node.
    Split {
        /// Plane normal `N`, widened from the stored `f32`.
        normal: DVec3,
        /// `[child for N·d < 0, child for N·d ≥ 0]`.
        children: [u32; 2],
    },
}

/// Why raw node data do not form a valid tree.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PlaneTreeError {
    /// A non-finite number.
    #[error("node {0} has a non-finite value")]
    NonFinite(usize),
    /// A leaf with unknown bits in its link.
    #[error("leaf {0} is malformed")]
    BadLeaf(usize),
    /// A child link that does not point forward into the array.
    #[error("node {node} links to {link}, outside ({node}, {len})")]
    BadLink {
        /// Node index.
        node: usize,
        /// Its link.
        link: u32,
        /// Number of nodes.
        len: usize,
    },
}

impl PlaneNode {
    /// A leaf holding `value`.
    #[must_use]
    pub fn leaf(value: f32) -> Self {
        Self { data: [value, 0.0, 0.0], link: LEAF_FLAG }
    }

    /// An internal node splitting by the plane with normal `normal`, whose
    /// children are nodes `first_child` and `first_child + 1`.
    #[must_use]
    pub fn split(normal: Vec3, first_child: u32) -> Self {
        debug_assert!(first_child & LEAF_FLAG == 0, "child index {first_child} too large");
        Self { data: normal.to_array(), link: first_child }
    }

    /// From the raw fields (deserialisation); checked by [`validate_nodes`].
    #[must_use]
    pub fn from_raw(data: [f32; 3], link: u32) -> Self {
        Self { data, link }
    }

    /// The raw fields `(data, link)` (serialisation).
    #[must_use]
    pub fn raw(&self) -> ([f32; 3], u32) {
        (self.data, self.link)
    }

    /// `true` for leaves.
    #[inline]
    #[must_use]
    pub fn is_leaf(&self) -> bool {
        self.link & LEAF_FLAG != 0
    }

    /// The decoded node.
    #[inline]
    #[must_use]
    pub fn kind(&self) -> NodeKind {
        if self.is_leaf() {
            NodeKind::Leaf(self.data[0])
        } else {
            NodeKind::Split { normal: self.normal(), children: [self.link, self.link + 1] }
        }
    }

    /// A leaf's value (meaningless for internal nodes).
    #[inline]
    #[must_use]
    pub fn value(&self) -> f32 {
        self.data[0]
    }

    /// An internal node's plane normal in `f64` (meaningless for leaves).
    #[inline]
    #[must_use]
    pub fn normal(&self) -> DVec3 {
        Vec3::from_array(self.data).as_dvec3()
    }

    /// The child on the side of direction `d`: `link + (N·d ≥ 0)`.
    #[inline]
    #[must_use]
    pub fn child_for(&self, d: DVec3) -> u32 {
        self.link + u32::from(self.normal().dot(d) >= 0.0)
    }

    /// The node with its child link moved by `base` (appending a tree built
    /// in local indices to a larger array).
    #[must_use]
    pub fn shifted(mut self, base: u32) -> Self {
        if !self.is_leaf() {
            self.link += base;
        }
        self
    }
}

/// Checks raw nodes: finite data, leaves with no stray bits, and every child
/// link pointing forward (`k < link`, `link + 1 < len`), so every traversal
/// terminates and stays in bounds.
///
/// # Errors
/// The first problem found.
pub fn validate_nodes(nodes: &[PlaneNode]) -> Result<(), PlaneTreeError> {
    let len = nodes.len();
    for (k, nd) in nodes.iter().enumerate() {
        if nd.data.iter().any(|x| !x.is_finite()) {
            return Err(PlaneTreeError::NonFinite(k));
        }
        if nd.is_leaf() {
            if nd.link != LEAF_FLAG {
                return Err(PlaneTreeError::BadLeaf(k));
            }
        } else if nd.link as usize <= k || nd.link as usize + 1 >= len {
            return Err(PlaneTreeError::BadLink { node: k, link: nd.link, len });
        }
    }
    Ok(())
}

/// The leaf of `nodes` reached from `root` by direction `d`.
#[must_use]
pub fn leaf_index(nodes: &[PlaneNode], root: u32, d: DVec3) -> u32 {
    let mut k = root;
    while !nodes[k as usize].is_leaf() {
        k = nodes[k as usize].child_for(d);
    }
    k
}

/// Edge label meaning "on no known plane": such edges are never merged with
/// others (`sphere::boundary`).
pub const NO_LABEL: u32 = u32::MAX;

/// Labels from this value on name tree nodes: an edge made by the split at
/// node `id` is labelled `NODE_LABEL_BASE + id`. Callers' own labels must be
/// below it.
pub const NODE_LABEL_BASE: u32 = 1 << 31;

/// A polygon in a [`TreeScratch`]'s arena: a range of vertices and of their
/// edge labels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Piece {
    start: u32,
    len: u32,
}

/// One leaf piece of a [`TreeScratch::split`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Leaf {
    /// The leaf's value (`V̄`).
    pub visibility: f32,
    /// Its polygon.
    pub piece: Piece,
}

/// One [`TreeScratch::split`]: the polygon it started from and its leaves.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SplitRecord {
    /// The input polygon.
    pub polygon: Piece,
    /// Its leaves: `leaves()[first_leaf .. end_leaf]`.
    pub first_leaf: u32,
    /// One past its last leaf.
    pub end_leaf: u32,
}

/// The pieces of one or more tree splits, and the reusable buffers that make
/// them: polygons live in one vertex arena addressed by ranges, so the
/// traversal never moves a polygon (a piece that lies on one side of a node's
/// plane is passed down by its range, uncopied) and allocates nothing once
/// warmed up.
///
/// Every edge carries a **label** naming the plane it lies on: input edges
/// keep the caller's labels, an edge made by the split at node `id` is
/// `NODE_LABEL_BASE + id`. Labels let the light step find the edges of
/// different pieces that lie on one great circle exactly
/// (`sphere::boundary`); callers with no use for them pass [`NO_LABEL`]s.
#[derive(Debug, Default)]
pub struct TreeScratch {
    arena: Vec<DVec3>,
    /// `labels[i]`: the plane of the edge from `arena[i]` to the next vertex
    /// of its polygon.
    labels: Vec<u32>,
    /// `(node, start, len)` still to visit.
    stack: Vec<(u32, u32, u32)>,
    leaves: Vec<Leaf>,
    splits: Vec<SplitRecord>,
    dots: Vec<f64>,
}

impl TreeScratch {
    /// Forgets all pieces (keeps the buffers).
    pub fn clear(&mut self) {
        self.arena.clear();
        self.labels.clear();
        self.leaves.clear();
        self.splits.clear();
    }

    /// Adds a polygon to the arena (e.g. a term of the caller's own).
    ///
    /// # Panics
    /// If `labels` and `polygon` differ in length.
    pub fn push(&mut self, polygon: &[DVec3], labels: &[u32]) -> Piece {
        assert_eq!(polygon.len(), labels.len(), "one label per edge");
        let start = self.arena.len() as u32;
        self.arena.extend_from_slice(polygon);
        self.labels.extend_from_slice(labels);
        Piece { start, len: polygon.len() as u32 }
    }

    /// The vertices of `piece`.
    #[must_use]
    pub fn vertices(&self, piece: Piece) -> &[DVec3] {
        &self.arena[piece.start as usize..(piece.start + piece.len) as usize]
    }

    /// The edge labels of `piece`.
    #[must_use]
    pub fn labels(&self, piece: Piece) -> &[u32] {
        &self.labels[piece.start as usize..(piece.start + piece.len) as usize]
    }

    /// The leaf pieces of all splits since the last [`Self::clear`].
    #[must_use]
    pub fn leaves(&self) -> &[Leaf] {
        &self.leaves
    }

    /// The splits since the last [`Self::clear`], in order.
    #[must_use]
    pub fn splits(&self) -> &[SplitRecord] {
        &self.splits
    }

    /// The leaves of one split.
    #[must_use]
    pub fn leaves_of(&self, split: &SplitRecord) -> &[Leaf] {
        &self.leaves[split.first_leaf as usize..split.end_leaf as usize]
    }

    /// Splits the convex polygon `polygon` (vertices of any length, either
    /// orientation; `labels[i]` names the plane of the edge from `polygon[i]`
    /// to `polygon[i+1]`, below [`NODE_LABEL_BASE`]) down the tree `nodes`
    /// from `root`, appending every leaf piece with at least 3 vertices to
    /// [`Self::leaves`] — in the same order and with the same vertices, bit
    /// for bit, as [`split_by_plane`](super::split_by_plane) applied node by
    /// node (negative side first). Pieces are *not* normalised, cleaned or
    /// re-oriented; leaves of every value are reported.
    ///
    /// # Panics
    /// If `labels` and `polygon` differ in length.
    pub fn split(&mut self, nodes: &[PlaneNode], root: u32, polygon: &[DVec3], labels: &[u32]) {
        let first_leaf = self.leaves.len() as u32;
        let input = self.push(polygon, labels);
        self.stack.push((root, input.start, input.len));
        while let Some((id, start, len)) = self.stack.pop() {
            let node = nodes[id as usize];
            let NodeKind::Split { normal, children } = node.kind() else {
                self.leaves.push(Leaf { visibility: node.value(), piece: Piece { start, len } });
                continue;
            };
            let (s, m) = (start as usize, len as usize);
            self.dots.clear();
            self.dots.extend(self.arena[s..s + m].iter().map(|d| normal.dot(*d)));
            let negatives = self.dots.iter().filter(|d| **d < 0.0).count();
            if negatives == 0 || negatives == m {
                // Wholly on one side: pass the range down as is.
                self.stack.push((children[usize::from(negatives == 0)], start, len));
                continue;
            }
            // Positive side first on the stack, so the negative child is visited first.
            let neg = self.side(s, m, false, NODE_LABEL_BASE + id);
            let pos = self.side(s, m, true, NODE_LABEL_BASE + id);
            for (child, (b, n)) in [(children[1], pos), (children[0], neg)] {
                if n >= 3 {
                    self.stack.push((child, b, n));
                }
            }
        }
        self.splits.push(SplitRecord { polygon: input, first_leaf, end_leaf: self.leaves.len() as u32 });
    }

    /// Appends the side `n·d ≥ 0` (`positive`) or `n·d < 0` of the arena
    /// polygon `[s, s + m)` (dot products in `self.dots`) to the arena: the
    /// Sutherland–Hodgman pass of [`split_by_plane`](super::split_by_plane),
    /// bit for bit. Edge labels follow the rule of
    /// [`clip_by_plane`](super::clip_by_plane), the new edge along this
    /// node's plane getting `plane`.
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Pcg32;
    use crate::sphere::{SphericalPolygon, split_by_plane};

    /// A random tree of depth ≤ `depth` (root at index 0, sibling pairs
    /// adjacent) over planes from `plane`, leaves valued by `value`; a node
    /// becomes a leaf early with probability `early`.
    fn random_tree(
        rng: &mut Pcg32,
        depth: usize,
        early: f64,
        value: &dyn Fn(&mut Pcg32) -> f32,
        plane: &dyn Fn(&mut Pcg32) -> DVec3,
    ) -> Vec<PlaneNode> {
        fn build(
            rng: &mut Pcg32,
            slot: usize,
            depth: usize,
            early: f64,
            nodes: &mut Vec<PlaneNode>,
            value: &dyn Fn(&mut Pcg32) -> f32,
            plane: &dyn Fn(&mut Pcg32) -> DVec3,
        ) {
            if depth == 0 || rng.next_f64() < early {
                nodes[slot] = PlaneNode::leaf(value(rng));
                return;
            }
            let child = nodes.len();
            nodes.push(PlaneNode::leaf(0.0));
            nodes.push(PlaneNode::leaf(0.0));
            nodes[slot] = PlaneNode::split(plane(rng).as_vec3(), child as u32);
            build(rng, child, depth - 1, early, nodes, value, plane);
            build(rng, child + 1, depth - 1, early, nodes, value, plane);
        }
        let mut nodes = vec![PlaneNode::leaf(0.0)];
        build(rng, 0, depth, early, &mut nodes, value, plane);
        validate_nodes(&nodes).unwrap();
        nodes
    }

    /// Planes passing within ~0.3 rad of the pole, so they cut the test quads.
    fn near_pole_plane(rng: &mut Pcg32) -> DVec3 {
        let a = 2.0 * std::f64::consts::PI * rng.next_f64();
        DVec3::new(a.cos(), a.sin(), 0.6 * (rng.next_f64() - 0.5))
    }

    fn unlabelled(n: usize) -> Vec<u32> {
        vec![NO_LABEL; n]
    }

    fn quad() -> [DVec3; 4] {
        [DVec3::new(-0.6, -0.5, 1.0), DVec3::new(0.7, -0.4, 1.0), DVec3::new(0.5, 0.6, 1.0), DVec3::new(-0.5, 0.5, 1.0)]
    }

    /// The leaf pieces tile the polygon: their solid angles sum to its own,
    /// and Σ V̄·Ω(piece) equals a Monte Carlo estimate that classifies random
    /// directions by walking the tree point-wise (an independent query).
    #[test]
    fn pieces_tile_the_polygon_and_weights_match_pointwise_classification() {
        let mut rng = Pcg32::new(1, 2);
        let nodes = random_tree(&mut rng, 6, 0.0, &|r| r.next_f64() as f32, &near_pole_plane);
        let quad = quad();
        let poly = SphericalPolygon::from_clipped(&quad).unwrap();
        let mut scratch = TreeScratch::default();
        scratch.split(&nodes, 0, &quad, &unlabelled(4));
        let (mut area, mut weighted, mut pieces) = (0.0, 0.0, 0);
        for leaf in scratch.leaves() {
            if let Some(p) = SphericalPolygon::from_clipped(scratch.vertices(leaf.piece)) {
                area += p.solid_angle();
                weighted += f64::from(leaf.visibility) * p.solid_angle();
                pieces += 1;
            }
        }
        assert!(pieces > 4);
        assert!((area - poly.solid_angle()).abs() < 1e-13, "{area} vs {}", poly.solid_angle());
        // Point-wise: sample uniformly on the flat quad's gnomonic image and weight by solid angle.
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
            sum += w * f64::from(nodes[leaf_index(&nodes, 0, p) as usize].value());
            sum_w += w;
        }
        let estimate = sum / sum_w * poly.solid_angle();
        // The MC standard error here is ~1e-3 of Ω; allow 5e-3.
        assert!((estimate - weighted).abs() < 5e-3 * poly.solid_angle(), "{estimate} vs {weighted}");
    }

    #[test]
    fn scratch_is_reused_without_growth() {
        let mut rng = Pcg32::new(3, 3);
        let nodes = random_tree(&mut rng, 5, 0.0, &|r| r.next_f64() as f32, &near_pole_plane);
        let tri = [DVec3::X, DVec3::Y, DVec3::Z];
        let mut scratch = TreeScratch::default();
        scratch.split(&nodes, 0, &tri, &unlabelled(3));
        let capacity = (scratch.arena.capacity(), scratch.stack.capacity(), scratch.leaves.capacity());
        for _ in 0..10 {
            scratch.clear();
            scratch.split(&nodes, 0, &tri, &unlabelled(3));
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
    /// split by [`split_by_plane`](super::super::split_by_plane) at every
    /// node (same order, same bits).
    #[test]
    fn arena_split_equals_recursive_plane_splits() {
        fn naive(nodes: &[PlaneNode], id: u32, poly: Vec<DVec3>, out: &mut Vec<(f32, Vec<DVec3>)>) {
            match nodes[id as usize].kind() {
                NodeKind::Leaf(v) => out.push((v, poly)),
                NodeKind::Split { normal, children } => {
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
            let nodes = random_tree(&mut rng, 6, 0.0, &|r| r.next_f64() as f32, &near_pole_plane);
            let quad = random_quad(&mut rng);
            let mut want = Vec::new();
            naive(&nodes, 0, quad.to_vec(), &mut want);
            scratch.clear();
            scratch.split(&nodes, 0, &quad, &unlabelled(4));
            let got: Vec<(f32, Vec<DVec3>)> =
                scratch.leaves().iter().map(|l| (l.visibility, scratch.vertices(l.piece).to_vec())).collect();
            assert_eq!(got, want);
        }
    }

    /// Distance (as `|n̂·x̂|`) within which an edge endpoint counts as on its
    /// labelled plane: clip intersections are on the plane to rounding.
    const ON_PLANE: f64 = 1e-12;

    /// Every piece's edge lies on the plane its label names — an input
    /// edge's plane (through the origin and its two input vertices) or a
    /// node's plane — checked geometrically, independently of the labelling
    /// rule; and the labels do not change the vertices.
    #[test]
    fn labels_name_the_plane_of_every_edge() {
        let mut rng = Pcg32::new(9, 3);
        let (mut plain, mut labelled) = (TreeScratch::default(), TreeScratch::default());
        for _ in 0..20 {
            let nodes = random_tree(&mut rng, 6, 0.0, &|r| r.next_f64() as f32, &near_pole_plane);
            let quad = random_quad(&mut rng);
            plain.clear();
            plain.split(&nodes, 0, &quad, &unlabelled(4));
            labelled.clear();
            labelled.split(&nodes, 0, &quad, &[0, 1, 2, 3]);
            assert_eq!(plain.leaves(), labelled.leaves());
            assert_eq!(plain.arena, labelled.arena);
            let plane = |label: u32| -> DVec3 {
                if label >= NODE_LABEL_BASE {
                    let nd = nodes[(label - NODE_LABEL_BASE) as usize];
                    assert!(!nd.is_leaf(), "label {label} names a leaf");
                    nd.normal().normalize()
                } else {
                    let i = label as usize;
                    quad[i].cross(quad[(i + 1) % 4]).normalize()
                }
            };
            let mut edges = 0;
            for leaf in labelled.leaves() {
                let (v, l) = (labelled.vertices(leaf.piece), labelled.labels(leaf.piece));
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

    #[test]
    fn malformed_nodes_are_rejected() {
        let ok = [PlaneNode::split(Vec3::X, 1), PlaneNode::leaf(0.5), PlaneNode::leaf(1.0)];
        assert_eq!(validate_nodes(&ok), Ok(()));
        let back = [PlaneNode::leaf(0.0), PlaneNode::split(Vec3::X, 0), PlaneNode::leaf(1.0)];
        assert!(matches!(validate_nodes(&back), Err(PlaneTreeError::BadLink { node: 1, .. })));
        let past = [PlaneNode::split(Vec3::X, 2), PlaneNode::leaf(0.5), PlaneNode::leaf(1.0)];
        assert!(matches!(validate_nodes(&past), Err(PlaneTreeError::BadLink { node: 0, .. })));
        let nan = [PlaneNode::leaf(f32::NAN)];
        assert_eq!(validate_nodes(&nan), Err(PlaneTreeError::NonFinite(0)));
        let stray = [PlaneNode::from_raw([0.0; 3], LEAF_FLAG | 5)];
        assert_eq!(validate_nodes(&stray), Err(PlaneTreeError::BadLeaf(0)));
    }
}
