//! A flat 8-wide BVH with 4-wide triangle packets, traversed in `f32` with
//! `glam::Vec4` (four SSE lanes on x86-64, scalar elsewhere; a node's eight
//! child boxes are tested as two independent groups of four).
//!
//! * **Build.** obvhs builds a binary BVH with one triangle per leaf (PLOC +
//!   reinsertion, "slow" preset); [`Bvh::build`] turns it into 8-wide nodes
//!   by repeatedly opening the inner child of largest surface area (the usual
//!   BVH2 → BVH8 collapse), and every subtree of ≤ [`LEAF_PRIMS`] triangles
//!   becomes one leaf: a structure-of-arrays packet of four triangles.
//! * **Boxes** are recomputed from the stored `f32` vertices (exact min/max)
//!   and then padded by [`Bvh::pad`] (see "Conservativeness").
//! * **Traversal** is stack based. The occlusion query stops at the first
//!   packet lane that reports a hit; the closest-hit query visits children
//!   nearest first and shrinks `t_max` as hits are found.
//! * **Triangle test**: the watertight test of Woop, Benthin & Wald (JCGT
//!   2(1), 2013), evaluated on four triangles at once with exactly the
//!   operations (and operation order) of the scalar reference
//!   `geometry::intersect_watertight`, so every lane's answer equals the scalar
//!   one bit for bit; lanes with an edge function of exactly 0 are recomputed
//!   by the scalar code (its `f64` fallback).
//!
//! # Conservativeness
//! A box must never be rejected when a triangle inside it passes the triangle
//! test. Two rounding effects could cause that:
//! 1. the `f32` slab test itself: the far distance is multiplied by
//!    [`SLAB_FAR_SCALE`] `≥ 1 + 2γ₃` (Ize 2013, "Robust BVH Ray Traversal",
//!    JCGT 2(2); pbrt-v3 sec. 3.9.2), which covers the three roundings of
//!    `(b − o) · (1/d)` (signs are exact: a rounded difference keeps its
//!    sign); NaN slab distances (a zero direction component with
//!    the origin on the slab plane) are ignored, i.e. treated as no limit;
//! 2. the triangle test accepts rays that pass outside the exact triangle by
//!    its rounding error, a few `ε_f32` times the coordinates' magnitude.
//!    Every box is therefore padded by [`BOX_PAD_REL`] times the largest
//!    coordinate magnitude of the (scaled) scene, orders of magnitude above
//!    that error for rays whose origin lies within a few scene sizes.
//!
//! The tests in `super::tests` compare both queries against a loop over all
//! triangles with the scalar test, on random and grazing rays.

use glam::{BVec4A, Vec3A, Vec4};
use obvhs::BvhBuildParams;
use obvhs::aabb::Aabb;
use obvhs::bvh2::Bvh2;
use obvhs::bvh2::builder::build_bvh2_from_tris;
use obvhs::triangle::Triangle;
use smallvec::SmallVec;

/// Binary-BVH subtrees of at most this many triangles become one leaf packet
/// (four SIMD lanes: a packet costs about one triangle test).
pub const LEAF_PRIMS: u32 = 4;

/// The factor on the far slab distance that makes the `f32` slab test
/// conservative (module docs, item 1): `1 + 16u` with `u = 2⁻²⁴`, above
/// Ize's `1 + 2γ₃ ≈ 1 + 6u`; the margin also covers the extra rounding of
/// the premultiplied `(1/d) · SLAB_FAR_SCALE` the traversal uses.
pub const SLAB_FAR_SCALE: f32 = 1.0 + 8.0 * f32::EPSILON;

/// Box padding relative to the scene's largest coordinate magnitude (module
/// docs, item 2): `2⁻¹⁶ ≈ 1.5e-5`, i.e. 128 `ε_f32` units, while the
/// triangle test's rounding is below ~8 units for origins inside a few scene
/// sizes. The padding is invisible in the image (it only admits more
/// candidate triangles) and costs no measurable time.
pub const BOX_PAD_REL: f32 = 1.0 / 65536.0;

/// Child slot marker: no child.
const EMPTY: u32 = u32::MAX;
/// Child slot flag: a leaf; the low bits are `first_packet | (count−1) << 28`.
/// Every packet holds at least one triangle, so 28 index bits serve meshes
/// of up to 2²⁸ triangles (the builder panics beyond; such a mesh would need
/// more than 10 GB for its `f32` triangles alone). Leaves hold one packet (binary
/// BVH leaves are single triangles); the count allows up to 8.
const LEAF: u32 = 1 << 31;
const LEAF_COUNT_SHIFT: u32 = 28;
const LEAF_INDEX_MASK: u32 = (1 << LEAF_COUNT_SHIFT) - 1;
/// Most packets in one leaf (3 bits of count).
const MAX_LEAF_PACKETS: usize = 1 << 3;

/// Children per node. Eight measured faster than four on the dragon (fewer,
/// wider steps whose two halves run in parallel; `docs/perf.md`).
const WIDTH: usize = 8;
/// `Vec4` groups per node box coordinate.
const HALVES: usize = WIDTH / 4;

/// Inline traversal-stack capacity; deeper trees spill to the heap.
const STACK: usize = 128;

/// An 8-wide node: child boxes in structure-of-arrays form (`b[axis][h]`
/// holds the minima along `axis` of children `4h..4h+4`, `b[3 + axis][h]`
/// their maxima).
#[derive(Debug, Clone, Copy)]
#[repr(C, align(16))]
struct Node {
    b: [[Vec4; HALVES]; 6],
    child: [u32; WIDTH],
}

/// Four triangles, `v[vertex][axis]` holding the four lanes. Unused lanes
/// are NaN, which no test accepts.
#[derive(Debug, Clone, Copy)]
#[repr(C, align(16))]
struct Packet {
    v: [[Vec4; 3]; 3],
}

/// The flattened BVH. Primitive `4·packet + lane` is the BVH's primitive
/// number, mapped to the caller's triangles by [`Bvh::primitive_order`].
#[derive(Debug, Clone, Default)]
pub struct Bvh {
    nodes: Vec<Node>,
    packets: Vec<Packet>,
    /// Input index of each `4·packet + lane` (`u32::MAX` for unused lanes).
    order: Vec<u32>,
    /// The absolute box padding used.
    pad: f32,
}

/// The ray as the triangle test and the slab test need it.
#[derive(Debug, Clone, Copy)]
pub struct PreparedRay {
    /// Origin and direction as given (the scalar reference test's inputs).
    pub origin: Vec3A,
    /// Unit direction; `−0.0` components must have been turned into `+0.0`.
    pub direction: Vec3A,
    /// Parameter interval.
    pub t_min: f32,
    /// Parameter interval.
    pub t_max: f32,
    kx: usize,
    ky: usize,
    kz: usize,
    /// Shear constants `(d_kx/d_kz, d_ky/d_kz, 1/d_kz)`.
    s: [f32; 3],
    /// Origin components in the permuted order `(kx, ky, kz)`.
    o: [f32; 3],
    /// `1/d` per axis, and `1/d · SLAB_FAR_SCALE` for the far planes.
    inv_near: [f32; 3],
    inv_far: [f32; 3],
    /// The origin as an array (runtime indexing of `Vec3A` is a jump table).
    origin_a: [f32; 3],
    /// Index into [`Node::b`] of the near and the far plane per axis.
    near: [usize; 3],
    far: [usize; 3],
}

impl PreparedRay {
    /// The per-ray constants of the watertight test (axis permutation with
    /// `kz` the dominant axis, winding-preserving swap, shear) and of the slab
    /// test (reciprocal direction and its signs).
    #[inline]
    #[must_use]
    pub fn new(origin: Vec3A, direction: Vec3A, t_min: f32, t_max: f32) -> Self {
        let (kx, ky, kz) = axes(direction);
        let d = direction;
        // Two vector divisions instead of six scalar ones; IEEE division is
        // correctly rounded either way, so the values (and the triangle
        // test's results) equal the scalar test's.
        let dz = d[kz];
        let s4 = Vec4::new(d[kx], d[ky], 1.0, 1.0) / Vec4::splat(dz);
        let s = [s4.x, s4.y, s4.z];
        let inv_near = (Vec3A::ONE / d).to_array();
        let neg = [d.x < 0.0, d.y < 0.0, d.z < 0.0];
        Self {
            origin,
            direction,
            t_min,
            t_max,
            kx,
            ky,
            kz,
            s,
            o: [origin[kx], origin[ky], origin[kz]],
            origin_a: origin.to_array(),
            inv_near,
            inv_far: inv_near.map(|i| i * SLAB_FAR_SCALE),
            near: [0, 1, 2].map(|a| if neg[a] { 3 + a } else { a }),
            far: [0, 1, 2].map(|a| if neg[a] { a } else { 3 + a }),
        }
    }
}

/// The watertight test's axis choice: `kz` the largest `|d|` component, and
/// `kx, ky` the next two cyclically, swapped when `d_kz < 0` to preserve the
/// winding.
#[inline]
pub fn axes(d: Vec3A) -> (usize, usize, usize) {
    let ad = d.abs();
    let kz = if ad.x > ad.y {
        if ad.x > ad.z { 0 } else { 2 }
    } else if ad.y > ad.z {
        1
    } else {
        2
    };
    let (kx, ky) = ((kz + 1) % 3, (kz + 2) % 3);
    if d[kz] < 0.0 { (ky, kx, kz) } else { (kx, ky, kz) }
}

impl Bvh {
    /// Builds the BVH over `tris` (all non-degenerate). The padding is
    /// [`BOX_PAD_REL`] times the largest coordinate magnitude.
    ///
    /// # Panics
    /// With more than 2²⁸ triangles (see `LEAF`).
    #[must_use]
    pub fn build(tris: &[Triangle]) -> Self {
        if tris.is_empty() {
            return Self::default();
        }
        // Single-triangle BVH2 leaves; `Builder` groups subtrees into packets.
        // The "slow" preset (more PLOC search and reinsertion): faster traversal
        // than "medium" for a longer build (`docs/perf.md`).
        let params = BvhBuildParams { pre_split: false, max_prims_per_leaf: 1, ..BvhBuildParams::slow_build() };
        let bvh2 = build_bvh2_from_tris(tris, params, &mut std::time::Duration::default());
        let mut count = vec![0u32; bvh2.nodes.len()];
        subtree_counts(&bvh2, 0, &mut count);
        let b = Builder { bvh2: &bvh2, count: &count, tris };
        let magnitude = tris.iter().flat_map(|t| [t.v0, t.v1, t.v2]).fold(0.0_f32, |m, v| m.max(v.abs().max_element()));
        let mut out = Self { nodes: Vec::new(), packets: Vec::new(), order: Vec::new(), pad: BOX_PAD_REL * magnitude };
        if b.is_leaf(0) {
            // A single leaf: wrap it in a node with one child.
            out.nodes.push(empty_node());
            let (child, aabb) = out.leaf(&b, 0);
            out.set_child(0, 0, child, aabb);
        } else {
            out.inner(&b, 0);
        }
        out
    }

    /// The absolute box padding.
    #[must_use]
    pub fn pad(&self) -> f32 {
        self.pad
    }

    /// Input triangle index of BVH primitive `4·packet + lane`
    /// (`u32::MAX` for unused lanes).
    #[must_use]
    pub fn primitive_order(&self) -> &[u32] {
        &self.order
    }

    /// Emits the 8-wide node for inner BVH2 node `n`; returns its index and
    /// the exact bounds of its triangles.
    fn inner(&mut self, b: &Builder, n: usize) -> (u32, Aabb) {
        let bvh2 = b.bvh2;
        let mut kids: SmallVec<[usize; WIDTH]> = SmallVec::new();
        let first = bvh2.nodes[n].first_index as usize;
        kids.push(first);
        kids.push(first + 1);
        while kids.len() < WIDTH {
            // Open the inner child of largest surface area.
            let best = kids
                .iter()
                .enumerate()
                .filter(|(_, k)| !b.is_leaf(**k))
                .max_by(|a, b| {
                    let (sa, sb) = (bvh2.nodes[*a.1].aabb().half_area(), bvh2.nodes[*b.1].aabb().half_area());
                    sa.total_cmp(&sb)
                })
                .map(|(i, _)| i);
            let Some(i) = best else { break };
            let f = bvh2.nodes[kids[i]].first_index as usize;
            kids[i] = f;
            kids.push(f + 1);
        }
        let index = self.nodes.len();
        self.nodes.push(empty_node());
        let mut total = Aabb::INVALID;
        for (slot, &k) in kids.iter().enumerate() {
            let (child, aabb) = if b.is_leaf(k) { self.leaf(b, k) } else { self.inner(b, k) };
            self.set_child(index, slot, child, aabb);
            total = total.union(&aabb);
        }
        (index as u32, total)
    }

    /// Packs the triangles of BVH2 subtree `n` (a leaf for [`Builder`]);
    /// returns the leaf child word and their exact bounds.
    fn leaf(&mut self, b: &Builder, n: usize) -> (u32, Aabb) {
        let tris = b.tris;
        let mut prims: SmallVec<[u32; 8]> = SmallVec::new();
        b.primitives(n, &mut prims);
        let start = self.packets.len();
        let mut aabb = Aabb::INVALID;
        for chunk in prims.chunks(4) {
            let mut v = [[Vec4::NAN; 3]; 3];
            for (lane, &p) in chunk.iter().enumerate() {
                let t = &tris[p as usize];
                for (k, vert) in [t.v0, t.v1, t.v2].into_iter().enumerate() {
                    aabb.extend(vert);
                    for axis in 0..3 {
                        v[k][axis][lane] = vert[axis];
                    }
                }
            }
            self.packets.push(Packet { v });
            for lane in 0..4 {
                self.order.push(chunk.get(lane).copied().unwrap_or(u32::MAX));
            }
        }
        let packets = self.packets.len() - start;
        assert!(packets <= MAX_LEAF_PACKETS && start < LEAF_INDEX_MASK as usize, "BVH leaf too large");
        (LEAF | (start as u32) | (((packets - 1) as u32) << LEAF_COUNT_SHIFT), aabb)
    }

    fn set_child(&mut self, node: usize, slot: usize, child: u32, aabb: Aabb) {
        let n = &mut self.nodes[node];
        for axis in 0..3 {
            n.b[axis][slot / 4][slot % 4] = aabb.min[axis] - self.pad;
            n.b[3 + axis][slot / 4][slot % 4] = aabb.max[axis] + self.pad;
        }
        n.child[slot] = child;
    }

    /// Slab test of the ray against the eight children of `node`: the mask
    /// of hit slots and their entry distances.
    #[inline(always)]
    fn slab(&self, node: &Node, ray: &PreparedRay, t_max: f32) -> (u32, [f32; WIDTH]) {
        let mut mask = 0;
        let mut out = [0.0; WIDTH];
        for h in 0..HALVES {
            let (m, t) = Self::slab4(node, h, ray, t_max);
            mask |= m << (4 * h);
            out[4 * h..4 * h + 4].copy_from_slice(&t);
        }
        (mask, out)
    }

    /// [`Self::slab`] for the half `h` of the children.
    #[inline(always)]
    fn slab4(node: &Node, h: usize, ray: &PreparedRay, t_max: f32) -> (u32, [f32; 4]) {
        let mut t_near = Vec4::splat(ray.t_min);
        let mut t_far = Vec4::splat(t_max);
        for axis in 0..3 {
            let o = Vec4::splat(ray.origin_a[axis]);
            let tn = (node.b[ray.near[axis]][h] - o) * Vec4::splat(ray.inv_near[axis]);
            let tf = (node.b[ray.far[axis]][h] - o) * Vec4::splat(ray.inv_far[axis]);
            // NaN-ignoring max/min (module docs, item 1): `maxps`/`minps`
            // return the second operand when either is NaN, and glam's
            // scalar fallback (`f32::max`) returns the non-NaN operand; the
            // accumulator is never NaN.
            t_near = tn.max(t_near);
            t_far = tf.min(t_far);
        }
        (t_near.cmple(t_far).bitmask(), t_near.to_array())
    }

    /// Whether any triangle is hit for `t ∈ [t_min, t_max]`.
    #[must_use]
    pub fn occluded(&self, ray: &PreparedRay, tris: &[Triangle]) -> bool {
        if self.nodes.is_empty() {
            return false;
        }
        let mut stack: SmallVec<[u32; STACK]> = SmallVec::new();
        let mut node = 0u32;
        loop {
            let n = &self.nodes[node as usize];
            let (mut mask, t_near) = self.slab(n, ray, ray.t_max);
            // Leaves are tested at once; of the inner children the nearest
            // is visited next (blocked rays find their blocker sooner) and
            // the others are pushed.
            let (mut next, mut t_next) = (EMPTY, f32::INFINITY);
            while mask != 0 {
                let slot = mask.trailing_zeros() as usize;
                mask &= mask - 1;
                let c = n.child[slot];
                debug_assert_ne!(c, EMPTY, "empty slots are never hit");
                if c & LEAF != 0 {
                    if self.leaf_any(c, ray, tris) {
                        return true;
                    }
                } else if next == EMPTY {
                    (next, t_next) = (c, t_near[slot]);
                } else if t_near[slot] < t_next {
                    stack.push(next);
                    (next, t_next) = (c, t_near[slot]);
                } else {
                    stack.push(c);
                }
            }
            if next != EMPTY {
                node = next;
            } else if let Some(c) = stack.pop() {
                node = c;
            } else {
                return false;
            }
        }
    }

    /// The closest hit for `t ∈ [t_min, t_max]`: `(primitive, t)` with the
    /// primitive numbered as in [`Self::primitive_order`]. Among equal `t`,
    /// the first found in the (deterministic) traversal order wins.
    #[must_use]
    pub fn closest(&self, ray: &PreparedRay, tris: &[Triangle]) -> Option<(u32, f32)> {
        if self.nodes.is_empty() {
            return None;
        }
        let mut best: Option<(u32, f32)> = None;
        let mut t_max = ray.t_max;
        let mut stack: SmallVec<[(u32, f32); STACK]> = SmallVec::new();
        stack.push((0, ray.t_min));
        while let Some((node, t_enter)) = stack.pop() {
            if t_enter > t_max {
                continue;
            }
            let n = &self.nodes[node as usize];
            let (mask, t_near) = self.slab(n, ray, t_max);
            let mut order: SmallVec<[(f32, u32); WIDTH]> = SmallVec::new();
            let mut m = mask;
            while m != 0 {
                let slot = m.trailing_zeros() as usize;
                m &= m - 1;
                debug_assert_ne!(n.child[slot], EMPTY, "empty slots are never hit");
                order.push((t_near[slot], n.child[slot]));
            }
            order.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            // Leaves nearest first (their hits shrink t_max for the rest),
            // then inner nodes pushed farthest first so the nearest pops next.
            for &(t, c) in &order {
                if c & LEAF != 0 && t <= t_max {
                    self.leaf_closest(c, ray, tris, &mut t_max, &mut best);
                }
            }
            for &(t, c) in order.iter().rev() {
                if c & LEAF == 0 && t <= t_max {
                    stack.push((c, t));
                }
            }
        }
        best
    }

    /// Any hit among the packets of leaf word `c`.
    #[inline(always)]
    fn leaf_any(&self, c: u32, ray: &PreparedRay, tris: &[Triangle]) -> bool {
        let (first, count) = leaf_range(c);
        for p in first..first + count {
            let (mask, _) = self.packet_test(p, ray, ray.t_max, tris);
            if mask != 0 {
                return true;
            }
        }
        false
    }

    #[inline(always)]
    fn leaf_closest(
        &self,
        c: u32,
        ray: &PreparedRay,
        tris: &[Triangle],
        t_max: &mut f32,
        best: &mut Option<(u32, f32)>,
    ) {
        let (first, count) = leaf_range(c);
        for p in first..first + count {
            let (mut mask, t) = self.packet_test(p, ray, *t_max, tris);
            while mask != 0 {
                let lane = mask.trailing_zeros() as usize;
                mask &= mask - 1;
                if t[lane] < *t_max || best.is_none() {
                    *t_max = t[lane];
                    *best = Some(((4 * p + lane) as u32, t[lane]));
                }
            }
        }
    }

    /// The watertight test on the four lanes of packet `p`, with the scalar
    /// test's exact operations; returns the mask of lanes hit within
    /// `[t_min, t_max]` and their distances.
    #[inline(always)]
    fn packet_test(&self, p: usize, ray: &PreparedRay, t_max: f32, tris: &[Triangle]) -> (u32, [f32; 4]) {
        let v = &self.packets[p].v;
        let (kx, ky, kz) = (ray.kx, ray.ky, ray.kz);
        let [sx, sy, sz] = ray.s.map(Vec4::splat);
        let [ox, oy, oz] = ray.o.map(Vec4::splat);
        let az = v[0][kz] - oz;
        let bz = v[1][kz] - oz;
        let cz = v[2][kz] - oz;
        let ax = (v[0][kx] - ox) - sx * az;
        let ay = (v[0][ky] - oy) - sy * az;
        let bx = (v[1][kx] - ox) - sx * bz;
        let by = (v[1][ky] - oy) - sy * bz;
        let cx = (v[2][kx] - ox) - sx * cz;
        let cy = (v[2][ky] - oy) - sy * cz;
        let u = cx * by - cy * bx;
        let vv = ax * cy - ay * cx;
        let w = bx * ay - by * ax;
        let zero = Vec4::ZERO;
        let any_zero = (u.cmpeq(zero) | vv.cmpeq(zero) | w.cmpeq(zero)).bitmask();
        let neg = u.cmplt(zero) | vv.cmplt(zero) | w.cmplt(zero);
        let pos = u.cmpgt(zero) | vv.cmpgt(zero) | w.cmpgt(zero);
        let det = u + vv + w;
        let t_scaled = u * (sz * az) + vv * (sz * bz) + w * (sz * cz);
        let t = t_scaled / det;
        let ok: BVec4A = !(neg & pos) & det.cmpne(zero) & t.cmpge(Vec4::splat(ray.t_min)) & t.cmple(Vec4::splat(t_max));
        let mut mask = ok.bitmask();
        let mut t = t.to_array();
        if any_zero != 0 {
            // Exact-zero edge functions: the scalar test (with its f64
            // recomputation) decides these lanes.
            let mut m = any_zero;
            while m != 0 {
                let lane = m.trailing_zeros() as usize;
                m &= m - 1;
                let id = self.order[4 * p + lane];
                if id == u32::MAX {
                    continue;
                }
                let r = obvhs::ray::Ray::new(ray.origin, ray.direction, ray.t_min, t_max);
                let tl = super::intersect_watertight(&tris[id as usize], &r);
                if tl.is_finite() {
                    mask |= 1 << lane;
                    t[lane] = tl;
                } else {
                    mask &= !(1 << lane);
                }
            }
        }
        (mask, t)
    }
}

/// The binary BVH being converted, with its subtrees' primitive counts.
struct Builder<'a> {
    bvh2: &'a Bvh2,
    count: &'a [u32],
    tris: &'a [Triangle],
}

impl Builder<'_> {
    /// Subtrees of at most [`LEAF_PRIMS`] triangles become one packet: a
    /// packet tests four triangles for the price of one.
    fn is_leaf(&self, n: usize) -> bool {
        self.bvh2.nodes[n].is_leaf() || self.count[n] <= LEAF_PRIMS
    }

    /// The primitives of subtree `n`, in BVH order.
    fn primitives(&self, n: usize, out: &mut SmallVec<[u32; 8]>) {
        let node = &self.bvh2.nodes[n];
        if node.is_leaf() {
            let first = node.first_index as usize;
            out.extend_from_slice(&self.bvh2.primitive_indices[first..first + node.prim_count as usize]);
        } else {
            self.primitives(node.first_index as usize, out);
            self.primitives(node.first_index as usize + 1, out);
        }
    }
}

/// Primitive counts of every subtree of `bvh2` below `n`.
fn subtree_counts(bvh2: &Bvh2, n: usize, count: &mut [u32]) -> u32 {
    let node = &bvh2.nodes[n];
    let c = if node.is_leaf() {
        node.prim_count
    } else {
        let f = node.first_index as usize;
        subtree_counts(bvh2, f, count) + subtree_counts(bvh2, f + 1, count)
    };
    count[n] = c;
    c
}

#[inline(always)]
fn leaf_range(c: u32) -> (usize, usize) {
    let first = (c & LEAF_INDEX_MASK) as usize;
    let count = (((c & !LEAF) >> LEAF_COUNT_SHIFT) + 1) as usize;
    (first, count)
}

/// Empty slots have the box `[MAX, −MAX]`, which no ray enters: its near
/// distance is `+∞`-like and its far distance `−∞`-like on every axis.
fn empty_node() -> Node {
    let (lo, hi) = ([Vec4::splat(f32::MAX); HALVES], [Vec4::splat(-f32::MAX); HALVES]);
    Node { b: [lo, lo, lo, hi, hi, hi], child: [EMPTY; WIDTH] }
}
