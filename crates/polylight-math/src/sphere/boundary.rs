//! The boundary of a weighted sum of spherical polygons, with edges on one
//! great circle merged (ours; exact).
//!
//! The zonal recurrence (`shint::wang`) is linear in the polygon's solid
//! angle and in its edges: edge `e` adds `c_e B_{l,e}` with
//! `B_{l,e} = ∫_e P_l(ω·x) ds` a line integral over the arc and `c_e = ω·u_e`
//! fixed by the arc's great circle and direction. So along one great circle
//! with unit normal `n`, an arc traversed with weight `w` counterclockwise
//! about `n` is the same as its reverse with weight `−w`, and arcs add: the
//! weighted edges of all pieces on that circle collapse to the runs where
//! their summed weight (the jump of `Σ_j w_j 1[P_j]` across the circle) is not
//! zero. Edges shared by two pieces of equal weight cancel; consecutive
//! pieces of one light edge with one weight become one arc.
//!
//! Edges are grouped by **label** — the plane that made them
//! (`TreeScratch::split`, `clip_by_plane`) — never by
//! comparing rounded normals.

use super::NO_LABEL;
use glam::DVec3;

/// Breakpoints along a circle closer than this in the half-angle parameter
/// `tan(θ/2)` (so within `2·SNAP_PARAM` radians) are one breakpoint: the same
/// point computed twice by different clips differs by rounding only, and
/// keeping both would leave a sliver that stops two runs of equal weight from
/// merging. Moving a breakpoint by 2e-12 rad changes an integral by less
/// than that times the integrand.
pub const SNAP_PARAM: f64 = 1e-12;

/// Summed weights closer than this are equal (and below it, zero): weights
/// are sums of a few `V̄` values (`f32` in `f64`), exact in most cases; a
/// difference of 1e-12 changes an integral by 1e-12 of its edge term.
pub const WEIGHT_TOLERANCE: f64 = 1e-12;

#[derive(Debug, Clone, Copy)]
struct LabelledEdge {
    label: u32,
    start: DVec3,
    end: DVec3,
    weight: f64,
}

#[derive(Debug, Clone, Copy)]
struct Event {
    param: f64,
    point: DVec3,
    delta: f64,
}

/// Collects weighted, labelled edges and emits their merged boundary.
/// Reusable; allocates nothing once warm.
#[derive(Debug, Default)]
pub struct BoundaryMerger {
    edges: Vec<LabelledEdge>,
    events: Vec<Event>,
}

impl BoundaryMerger {
    /// Forgets all edges.
    pub fn clear(&mut self) {
        self.edges.clear();
    }

    /// Number of edges pushed since the last clear.
    #[must_use]
    pub fn len(&self) -> usize {
        self.edges.len()
    }

    /// Whether no edge was pushed since the last clear.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.edges.is_empty()
    }

    /// Adds the edges `v[i] → v[i+1]` (unit vertices) of a polygon with
    /// weight `weight`, `labels[i]` naming each edge's plane. For a
    /// polygon that is clockwise-outside, pass `−weight` (its edges then
    /// count as the reversed edges of the CCW polygon).
    pub fn push_polygon(&mut self, v: &[DVec3], labels: &[u32], weight: f64) {
        debug_assert_eq!(v.len(), labels.len());
        let m = v.len();
        for i in 0..m {
            self.edges.push(LabelledEdge { label: labels[i], start: v[i], end: v[(i + 1) % m], weight });
        }
    }

    /// Calls `emit(start, end, weight)` for every arc of the merged
    /// boundary: `Σ emit-ed w·(c B)` equals `Σ pushed w·(c B)` for every
    /// axis and band, up to [`SNAP_PARAM`] and [`WEIGHT_TOLERANCE`]. Arcs are
    /// emitted in a fixed order (by label, then along the circle), so results
    /// are deterministic. Edges labelled [`NO_LABEL`] pass through as they
    /// are.
    pub fn merge(&mut self, mut emit: impl FnMut(DVec3, DVec3, f64)) {
        let Self { edges, events } = self;
        edges.sort_by_key(|e| e.label);
        let mut i = 0;
        while i < edges.len() {
            let label = edges[i].label;
            let mut j = i + 1;
            while j < edges.len() && edges[j].label == label {
                j += 1;
            }
            let group = &edges[i..j];
            i = j;
            if label == NO_LABEL || group.len() == 1 {
                for e in group {
                    emit(e.start, e.end, e.weight);
                }
                continue;
            }
            // Parameter along the circle: θ about n from the midpoint c of
            // the group's longest edge (its normal is the most accurate), as
            // tan(θ/2) = (t·x)/(1 + c·x) — monotone for |θ| < π, i.e. over
            // any set of arcs inside one light polygon.
            let longest = group
                .iter()
                .max_by(|x, y| x.start.cross(x.end).length_squared().total_cmp(&y.start.cross(y.end).length_squared()))
                .expect("non-empty group");
            let (a, b) = (longest.start, longest.end);
            let n = a.cross(b);
            let c = (a + b).normalize_or_zero();
            let t = n.normalize_or_zero().cross(c);
            if c == DVec3::ZERO || t == DVec3::ZERO {
                for e in group {
                    emit(e.start, e.end, e.weight);
                }
                continue;
            }
            let param = |x: DVec3| t.dot(x) / (1.0 + c.dot(x));
            events.clear();
            for e in group {
                let (ps, pe) = (param(e.start), param(e.end));
                if ps <= pe {
                    events.push(Event { param: ps, point: e.start, delta: e.weight });
                    events.push(Event { param: pe, point: e.end, delta: -e.weight });
                } else {
                    events.push(Event { param: pe, point: e.end, delta: -e.weight });
                    events.push(Event { param: ps, point: e.start, delta: e.weight });
                }
            }
            events.sort_by(|x, y| x.param.total_cmp(&y.param));
            // Sweep: the running weight is constant between breakpoints.
            let (mut weight, mut run_weight, mut run_start) = (0.0, 0.0, DVec3::ZERO);
            let mut k = 0;
            while k < events.len() {
                let (p0, point) = (events[k].param, events[k].point);
                while k < events.len() && events[k].param - p0 <= SNAP_PARAM {
                    weight += events[k].delta;
                    k += 1;
                }
                let w = if weight.abs() <= WEIGHT_TOLERANCE { 0.0 } else { weight };
                if (w - run_weight).abs() > WEIGHT_TOLERANCE {
                    if run_weight != 0.0 {
                        emit(run_start, point, run_weight);
                    }
                    (run_weight, run_start) = (w, point);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn unit(x: f64, y: f64, z: f64) -> DVec3 {
        DVec3::new(x, y, z).normalize()
    }

    /// Two quads sharing an edge, equal weights: the shared edge cancels and
    /// the two collinear halves of each outer side merge into one arc.
    #[test]
    fn shared_edges_cancel_and_collinear_arcs_merge() {
        // Left quad a-b-e-f, right quad f-e-c-d on the plane z = 1 (CCW seen from +z).
        let (a, b, c, d) = (unit(-1.0, -1.0, 1.0), unit(1.0, -1.0, 1.0), unit(1.0, 1.0, 1.0), unit(-1.0, 1.0, 1.0));
        let (e, f) = (unit(0.0, -1.0, 1.0), unit(0.0, 1.0, 1.0));
        let _ = (b, c);
        // Labels: 0 bottom (y=−1), 1 right, 2 top (y=1), 3 left, 10 the middle plane x = 0.
        let mut m = BoundaryMerger::default();
        m.push_polygon(&[a, e, f, d], &[0, 10, 2, 3], 1.0);
        m.push_polygon(&[e, b, c, f], &[0, 1, 2, 10], 1.0);
        let mut out = Vec::new();
        m.merge(|s, t, w| out.push((s, t, w)));
        assert_eq!(out.len(), 4, "{out:?}");
        for (s, t, w) in &out {
            assert_eq!(*w, 1.0);
            assert!(s.distance(*t) > 0.5, "only whole sides remain");
        }
        // Unequal weights: the middle edge stays with the difference.
        let mut m = BoundaryMerger::default();
        m.push_polygon(&[a, e, f, d], &[0, 10, 2, 3], 1.0);
        m.push_polygon(&[e, b, c, f], &[0, 1, 2, 10], 0.25);
        let mut out = Vec::new();
        m.merge(|s, t, w| out.push((s, t, w)));
        assert_eq!(out.len(), 7, "{out:?}");
        let middle: Vec<_> = out.iter().filter(|(s, t, _)| s.x.abs() < 1e-15 && t.x.abs() < 1e-15).collect();
        assert_eq!(middle.len(), 1);
        let (s, t, w) = middle[0];
        // Left quad's e → f, weight 1 − 0.25, in e → f direction (or its reverse with −0.75).
        let forward = s.distance(e) < 1e-15 && t.distance(f) < 1e-15;
        let backward = s.distance(f) < 1e-15 && t.distance(e) < 1e-15;
        assert!((forward && (*w - 0.75).abs() < 1e-15) || (backward && (*w + 0.75).abs() < 1e-15), "{middle:?}");
    }

    /// A tiny first edge (imprecise normal) does not spoil the ordering:
    /// four consecutive arcs of one circle, the first 1e-11 rad long, merge
    /// into one arc from the first start to the last end.
    #[test]
    fn consecutive_arcs_merge_whatever_their_order_and_length() {
        let p = |t: f64| DVec3::new(t.cos(), t.sin(), 0.0);
        let cuts = [0.3, 0.3 + 1e-11, 0.7, 1.1, 1.6];
        let mut m = BoundaryMerger::default();
        for k in [0usize, 3, 1, 2] {
            m.push_polygon(&[p(cuts[k]), p(cuts[k + 1])], &[7, NO_LABEL], 0.5);
        }
        let mut out = Vec::new();
        m.merge(|s, t, w| out.push((s, t, w)));
        // The labelled arcs merge into one; the four unlabelled return arcs pass through.
        let merged: Vec<_> =
            out.iter().filter(|(s, t, _)| s.distance(p(0.3)) < 1e-15 && t.distance(p(1.6)) < 1e-15).collect();
        assert_eq!(merged.len(), 1, "{out:?}");
        assert_eq!(merged[0].2, 0.5);
        assert_eq!(out.len(), 1 + 4);
    }

    #[test]
    fn unlabelled_edges_pass_through() {
        let (a, b, c) = (unit(1.0, 0.0, 1.0), unit(0.0, 1.0, 1.0), unit(-1.0, -1.0, 1.0));
        let mut m = BoundaryMerger::default();
        m.push_polygon(&[a, b, c], &[NO_LABEL; 3], 0.5);
        m.push_polygon(&[a, b, c], &[NO_LABEL; 3], -0.5);
        let mut n = 0;
        m.merge(|_, _, _| n += 1);
        assert_eq!(n, 6);
    }
}
