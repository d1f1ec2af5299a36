//! Stage-level tests of the visibility trees against independent
//! computations: spherical-polygon solid angles, the cube map itself, and
//! fresh ray casts.

use super::bspvt::cell_solid_angle;
use super::cubemap::{TexelTable, trace_cube_map};
use super::precompute::{CandidateMode, PrecomputeSettings, VertexInput, precompute};
use super::testutil::TriangleSoup;
use super::{Occluder, Precomputed};
use crate::progress::NoProgress;
use glam::DVec3;
use polylight_math::cubemap::{FACE_AXES, omega, rect_solid_angle};
use polylight_math::rng::Pcg32;
use polylight_math::sphere::NodeKind;
use std::f64::consts::PI;

/// Leaf cells must tile each face to this (spherical-polygon solid angles).
const TILING_TOLERANCE: f64 = 1e-9;

/// A floor-level scene: a few large tilted quads above and beside the
/// vertices, so every vertex has straight visibility boundaries.
fn scene() -> TriangleSoup {
    let mut s = TriangleSoup::default();
    // A roof slab over part of the sky.
    s.quad(
        DVec3::new(-0.5, -2.0, 1.0),
        DVec3::new(2.0, -2.0, 1.2),
        DVec3::new(2.0, 0.3, 1.4),
        DVec3::new(-0.5, 0.3, 1.2),
    );
    // A wall on the −x side.
    s.quad(
        DVec3::new(-1.0, -3.0, -0.1),
        DVec3::new(-1.0, 3.0, -0.1),
        DVec3::new(-1.3, 3.0, 2.0),
        DVec3::new(-1.3, -3.0, 2.0),
    );
    // A small tilted blocker triangle.
    s.triangles.push([DVec3::new(0.4, 0.8, 0.5), DVec3::new(1.0, 1.5, 0.7), DVec3::new(-0.2, 1.4, 0.9)]);
    s
}

/// Ray origins (already off the floor) and normals.
fn vertices() -> (Vec<DVec3>, Vec<DVec3>) {
    let mut p = Vec::new();
    let mut n = Vec::new();
    let mut rng = Pcg32::from_key(&[5, 1]);
    for _ in 0..12 {
        p.push(DVec3::new(rng.next_f64() - 0.5, rng.next_f64() - 0.5, 1e-6));
        n.push(DVec3::new(0.3 * (rng.next_f64() - 0.5), 0.3 * (rng.next_f64() - 0.5), 1.0).normalize());
    }
    (p, n)
}

fn settings(r: usize, mode: CandidateMode) -> PrecomputeSettings {
    PrecomputeSettings { resolution: r, mode, ..Default::default() }
}

fn run(r: usize, mode: CandidateMode, sh_order: usize) -> Precomputed {
    let (p, n) = vertices();
    let mut s = settings(r, mode);
    s.sh_order = sh_order;
    precompute(&scene(), VertexInput { origins: &p, normals: &n }, &s, &NoProgress).unwrap()
}

fn random_dir(rng: &mut Pcg32) -> DVec3 {
    let z = 2.0 * rng.next_f64() - 1.0;
    let phi = 2.0 * PI * rng.next_f64();
    let s = (1.0 - z * z).max(0.0).sqrt();
    DVec3::new(s * phi.cos(), s * phi.sin(), z)
}

#[test]
fn leaf_cells_tile_every_face() {
    let pre = run(24, CandidateMode::Image, 0);
    let face = rect_solid_angle(-1.0, 1.0, -1.0, 1.0);
    let mut split = 0;
    for v in 0..pre.trees.num_vertices() {
        for f in 0..6 {
            let cells = pre.trees.leaf_cells(v, f);
            split += usize::from(cells.len() > 1);
            let sum: f64 = cells.iter().map(cell_solid_angle).sum();
            assert!((sum - face).abs() < TILING_TOLERANCE, "v{v} f{f}: {sum} vs {face}");
            // Every cell lies in the face's frustum.
            for c in &cells {
                for d in &c.vertices {
                    assert!(FACE_AXES[f][2].dot(*d) > 0.0);
                }
            }
        }
    }
    assert!(split >= 12, "the scene must exercise real trees ({split} split faces)");
}

/// Σ V̄·Ω(leaf) vs Σ V dω of the cube map. Rigorous bound: leaf means equal
/// the texel means up to the snap ε0·W, and a cell and the texels centred in
/// it differ only in texels that some split plane cuts, each contributing at
/// most its solid angle (V, V̄ ∈ [0, 1]).
#[test]
fn leaf_weighted_means_match_the_cube_map() {
    let r = 24;
    let s = settings(r, CandidateMode::Image);
    let pre = run(r, CandidateMode::Image, 0);
    let (p, n) = vertices();
    let table = TexelTable::new(r);
    let occ = scene();
    for v in 0..p.len() {
        let map = trace_cube_map(&occ, p[v], n[v], &table, 1);
        for f in 0..6 {
            let cells = pre.trees.leaf_cells(v, f);
            let tree: f64 = cells.iter().map(|c| f64::from(c.value) * cell_solid_angle(c)).sum();
            let mut texels = 0.0;
            let mut cut = 0.0;
            // Planes of this face tree.
            let mut planes = Vec::new();
            let mut stack = vec![pre.trees.root(v, f)];
            while let Some(k) = stack.pop() {
                if let NodeKind::Split { normal, children } = pre.trees.node(k).kind() {
                    planes.push(normal);
                    stack.extend(children);
                }
            }
            let h = 1.0 / r as f64;
            for j in 0..r {
                for i in 0..r {
                    let w = table.solid_angle(j * r + i);
                    texels += f64::from(map.face(f)[j * r + i]) * w;
                    let (x, y) = (table.coord(i), table.coord(j));
                    let corners = [(-h, -h), (h, -h), (h, h), (-h, h)].map(|(dx, dy)| omega(f, x + dx, y + dy));
                    if planes.iter().any(|pl| {
                        let s0 = pl.dot(corners[0]) >= 0.0;
                        corners.iter().any(|c| (pl.dot(*c) >= 0.0) != s0)
                    }) {
                        cut += w;
                    }
                }
            }
            let bound = cut + s.tree.snap * rect_solid_angle(-1.0, 1.0, -1.0, 1.0) + 1e-12;
            assert!((tree - texels).abs() <= bound, "v{v} f{f}: {tree} vs {texels} (bound {bound})");
        }
    }
}

/// Tree answers vs fresh ray casts at random directions. `round(V̄) ≠ V` is a
/// misclassification; `|V̄ − V|` the error.
fn misclassification(pre: &Precomputed, samples: usize) -> (f64, f64) {
    let (p, n) = vertices();
    let occ = scene();
    let mut rng = Pcg32::from_key(&[77]);
    let (mut wrong, mut err, mut total) = (0usize, 0.0, 0usize);
    for v in 0..p.len() {
        let o = p[v];
        for _ in 0..samples {
            let d = random_dir(&mut rng);
            let truth = d.dot(n[v]) > 0.0 && !occ.occluded(o, d);
            let vis = pre.trees.visibility(v, d);
            wrong += usize::from((vis >= 0.5) != truth);
            err += (f64::from(vis) - f64::from(u8::from(truth))).abs();
            total += 1;
        }
    }
    (wrong as f64 / total as f64, err / total as f64)
}

/// Stated bound for this scene at R = 32, image mode: 2 % of directions
/// (measured 0.67 % without boundary refinement, 0.17 % with the default
/// 2 steps). Errors come from fitted lines off the true boundary by
/// a fraction of a texel and from n_min/d_max leaves; the boundary band one
/// texel wide covers ≈ 6 % of the visible sphere here, so 2 % leaves a
/// margin while still failing if line fitting breaks.
const IMAGE_MISCLASSIFICATION_BOUND: f64 = 0.02;
/// Exact mode: 0.5 % (measured 0.05 %); its lines are the true silhouettes,
/// so only leaves stopped by n_min/d_max or sub-texel features can err.
const EXACT_MISCLASSIFICATION_BOUND: f64 = 0.005;

#[test]
fn tree_queries_vs_fresh_ray_casts() {
    let image = run(32, CandidateMode::Image, 0);
    let exact = run(32, CandidateMode::Exact, 0);
    let (mi, ei) = misclassification(&image, 4000);
    let (mx, ex) = misclassification(&exact, 4000);
    eprintln!(
        "R=32 misclassification: image {mi:.4} (mean |err| {ei:.4}, {} nodes), exact {mx:.4} (mean |err| {ex:.4}, {} nodes)",
        image.trees.nodes().len(),
        exact.trees.nodes().len()
    );
    assert!(mi <= IMAGE_MISCLASSIFICATION_BOUND, "image {mi} (mean |err| {ei})");
    assert!(mx <= EXACT_MISCLASSIFICATION_BOUND, "exact {mx} (mean |err| {ex})");
    assert!(mx < mi, "exact {mx} must beat image {mi}");
}

#[test]
fn output_is_identical_for_any_thread_count() {
    let (p, n) = vertices();
    for refine_steps in [0, 2] {
        for mode in CandidateMode::ALL {
            let mut s = settings(16, mode);
            s.sh_order = 4;
            s.tree.refine_steps = refine_steps;
            let go = |threads| {
                rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap().install(|| {
                    precompute(&scene(), VertexInput { origins: &p, normals: &n }, &s, &NoProgress).unwrap()
                })
            };
            let a = go(1);
            let b = go(2);
            assert_eq!(a, b, "refine_steps {refine_steps}, {mode:?}");
            assert!(a.trees.nodes().len() > 6 * a.trees.num_vertices());
        }
    }
}

/// Solid angle of the part of the convex cell `cell` (unnormalised
/// directions) where `p·d ≥ 0` for every plane `p` (independent:
/// Sutherland–Hodgman clips and Van Oosterom–Strackee).
fn clipped_solid_angle(cell: &[DVec3], planes: &[DVec3]) -> f64 {
    let mut poly: polylight_math::sphere::Verts = cell.iter().copied().collect();
    let (mut neg, mut pos) = (polylight_math::sphere::Verts::new(), polylight_math::sphere::Verts::new());
    for &p in planes {
        polylight_math::sphere::split_by_plane(&poly, p, &mut neg, &mut pos);
        std::mem::swap(&mut poly, &mut pos);
        if poly.len() < 3 {
            return 0.0;
        }
    }
    polylight_math::sphere::SphericalPolygon::from_clipped(&poly).map_or(0.0, |p| p.solid_angle())
}

/// Boundary refinement must bring the trees closer to the exact visibility.
/// Lune occluders `{a·d > 0, b·d > 0}` at random orientations (a corner and
/// two straight boundaries sliding over the texel grid), normals tilted by
/// up to ±0.15; per leaf cell the exact visible solid angle
/// `Ω_vis = Ω(cell ∩ {n·d ≥ 0}) − Ω(cell ∩ {n·d ≥ 0, a·d ≥ 0, b·d ≥ 0})`
/// is analytic. Two errors, summed over all cells of all configurations:
/// the leaf-mean error `Σ |V̄ Ω_cell − Ω_vis|` and the L1 error
/// `∫ |V̄ − V| = Σ V̄ (Ω_cell − Ω_vis) + (1 − V̄) Ω_vis`. Both must fall by
/// at least [`REFINEMENT_MIN_GAIN`] with 2 steps (measured: leaf-mean
/// 1.75 → 0.40 sr, L1 2.00 → 0.47 sr over the 40 configurations, with 11 %
/// fewer nodes).
#[test]
fn boundary_refinement_brings_trees_closer_to_exact_visibility() {
    use super::bspvt::Bspvt;
    use super::precompute::build_vertex_trees;
    use super::testutil::PlanesOccluder;
    let r = 16;
    let table = TexelTable::new(r);
    let mut rng = Pcg32::from_key(&[40, 2]);
    let configs: Vec<(PlanesOccluder, DVec3)> = (0..40)
        .map(|_| {
            let a = random_dir(&mut rng);
            let b = (a + 1.5 * random_dir(&mut rng)).normalize();
            let n = DVec3::new(0.3 * (rng.next_f64() - 0.5), 0.3 * (rng.next_f64() - 0.5), 1.0).normalize();
            (PlanesOccluder { planes: vec![a, b] }, n)
        })
        .collect();
    let errors = |refine_steps: usize| {
        let mut s = settings(r, CandidateMode::Image);
        s.tree.refine_steps = refine_steps;
        let (mut mean_err, mut l1, mut nodes) = (0.0, 0.0, 0usize);
        for (occ, n) in &configs {
            let map = trace_cube_map(occ, DVec3::ZERO, *n, &table, 1);
            let vt = build_vertex_trees(occ, DVec3::ZERO, *n, &map, &table, &s);
            let mut trees = Bspvt::default();
            trees.push_vertex(&vt.nodes, vt.roots);
            nodes += vt.nodes.len();
            for f in 0..6 {
                for cell in trees.leaf_cells(0, f) {
                    let whole = cell_solid_angle(&cell);
                    let up = clipped_solid_angle(&cell.vertices, &[*n]);
                    let blocked = clipped_solid_angle(&cell.vertices, &[*n, occ.planes[0], occ.planes[1]]);
                    let vis = up - blocked;
                    let vbar = f64::from(cell.value);
                    mean_err += (vbar * whole - vis).abs();
                    l1 += vbar * (whole - vis) + (1.0 - vbar) * vis;
                }
            }
        }
        (mean_err, l1, nodes)
    };
    let (m0, l0, n0) = errors(0);
    let (m2, l2, n2) = errors(2);
    eprintln!("lunes, R={r}: leaf-mean error {m0:.4e} → {m2:.4e} sr, L1 {l0:.4e} → {l2:.4e} sr, nodes {n0} → {n2}");
    assert!(m2 <= REFINEMENT_MIN_GAIN * m0, "leaf-mean error {m0} → {m2}");
    assert!(l2 <= REFINEMENT_MIN_GAIN * l0, "L1 error {l0} → {l2}");
}

/// Largest accepted ratio of the errors with and without boundary
/// refinement in `boundary_refinement_brings_trees_closer_to_exact_visibility`:
/// half, against a measured 0.23 — a margin for other line-fitting details,
/// while failing if refinement stopped helping.
const REFINEMENT_MIN_GAIN: f64 = 0.5;

#[test]
fn tree_split_pieces_partition_a_light_polygon() {
    let pre = run(24, CandidateMode::Image, 0);
    // A quad light overhead, frustum-clipped to face PZ, pushed through tree 0.
    let light = [
        DVec3::new(-0.6, -0.5, 1.0),
        DVec3::new(0.7, -0.4, 1.0),
        DVec3::new(0.6, 0.8, 1.0),
        DVec3::new(-0.5, 0.6, 1.0),
    ];
    let whole = polylight_math::sphere::SphericalPolygon::from_clipped(&light).unwrap().solid_angle();
    let mut scratch = polylight_math::sphere::TreeScratch::default();
    for v in 0..pre.trees.num_vertices() {
        let (mut sum, mut vis) = (0.0, 0.0);
        scratch.clear();
        scratch.split(pre.trees.nodes(), pre.trees.root(v, 5), &light, &[polylight_math::sphere::NO_LABEL; 4]);
        for leaf in scratch.leaves() {
            let piece = scratch.vertices(leaf.piece);
            let w = polylight_math::sphere::SphericalPolygon::from_clipped(piece).map_or(0.0, |p| p.solid_angle());
            sum += w;
            vis += f64::from(leaf.visibility) * w;
        }
        assert!((sum - whole).abs() < TILING_TOLERANCE, "v{v}: {sum} vs {whole}");
        // Cross-check the visible part by point queries on a fine grid of the light.
        let mut mc = 0.0;
        let k = 200;
        let mut wsum = 0.0;
        for a in 0..k {
            for b in 0..k {
                let (x, y) = (-0.6 + 1.3 * (a as f64 + 0.5) / k as f64, -0.5 + 1.3 * (b as f64 + 0.5) / k as f64);
                let d = DVec3::new(x, y, 1.0);
                let inside = (0..4).all(|e| light[e].cross(light[(e + 1) % 4]).dot(d) >= 0.0);
                if inside {
                    let w = (1.0 + x * x + y * y).powf(-1.5);
                    wsum += w;
                    mc += w * f64::from(pre.trees.visibility(v, d));
                }
            }
        }
        let grid = mc / wsum * whole;
        assert!((grid - vis).abs() < 0.01 * whole, "v{v}: clip {vis} vs grid {grid}");
    }
}

/// The BVH-backed [`crate::scene::Geometry`] occluder against the brute-force
/// triangle list on the same geometry and origins: the cube maps agree
/// except for rays grazing triangle edges (f32 BVH vs f64 Möller–Trumbore).
#[test]
fn scene_occluder_matches_brute_force_triangles() {
    use crate::scene::Geometry;
    use crate::scene::geometry::TriangleMesh;
    let soup = scene();
    let mut positions = Vec::new();
    let mut tris = Vec::new();
    for t in &soup.triangles {
        let base = positions.len() as u64;
        positions.extend_from_slice(t);
        tris.push([base, base + 1, base + 2]);
    }
    let mesh = TriangleMesh::new(positions, None, tris).unwrap();
    let sc = Geometry::new(&[(mesh, 0)], 1).unwrap();
    let (p, n) = vertices();
    let table = TexelTable::new(24);
    let (mut differ, mut total) = (0usize, 0usize);
    for v in 0..p.len() {
        let a = trace_cube_map(&sc, p[v], n[v], &table, 1);
        let b = trace_cube_map(&soup, p[v], n[v], &table, 1);
        assert_eq!(a.rays, b.rays);
        differ += a.values.iter().zip(&b.values).filter(|(x, y)| x != y).count();
        total += a.values.len();
    }
    assert!(differ * 1000 <= total, "{differ} of {total} texels differ");
}

/// A tree read from a file may be as deep as it has nodes (links only point
/// forwards): `leaf_cells` walks it without recursion, so a chain of 200,000
/// splits runs on a 256 KiB stack (it overflowed when it recursed).
#[test]
fn leaf_cells_of_a_very_deep_tree_do_not_overflow_the_stack() {
    use super::bspvt::Bspvt;
    use polylight_math::sphere::PlaneNode;
    const DEPTH: u32 = 200_000;
    let face = 5;
    // Every split's plane has the whole face on its positive side: the
    // negative child (a leaf) gets nothing, the positive one splits again.
    let n = omega(face, 0.0, 0.0).as_vec3();
    let mut nodes = Vec::new();
    for k in 0..DEPTH {
        nodes.push(PlaneNode::split(n, 2 * k + 1));
        nodes.push(PlaneNode::leaf(0.0));
    }
    nodes.push(PlaneNode::leaf(1.0));
    let leaf = nodes.len() as u32 - 1;
    let roots: Vec<u32> = (0..6).map(|f| if f == face { 0 } else { leaf }).collect();
    let trees = Bspvt::from_parts(nodes, roots).unwrap();
    let cells = std::thread::Builder::new()
        .stack_size(256 << 10)
        .spawn(move || trees.leaf_cells(0, face))
        .unwrap()
        .join()
        .unwrap();
    assert_eq!(cells.len(), 1);
    assert_eq!((cells[0].value, cells[0].depth), (1.0, DEPTH as usize));
}

#[test]
fn one_vertex_s_trees_come_out_as_they_went_in() {
    // The trees of every vertex of a precomputation, taken out one at a time
    // and pushed into a tree set of their own, answer every direction as the
    // whole set does (and have the same node count per vertex).
    let pre = run(16, CandidateMode::Image, 0);
    let mut rng = Pcg32::from_key(&[41, 7]);
    let dirs: Vec<DVec3> = (0..256).map(|_| random_dir(&mut rng)).collect();
    let mut reassembled = super::bspvt::Bspvt::default();
    for v in 0..pre.trees.num_vertices() {
        let (nodes, roots) = pre.trees.vertex_trees(v);
        polylight_math::sphere::validate_nodes(&nodes).unwrap();
        let mut one = super::bspvt::Bspvt::default();
        one.push_vertex(&nodes, roots);
        reassembled.push_vertex(&nodes, roots);
        for &d in &dirs {
            assert_eq!(one.visibility(0, d).to_bits(), pre.trees.visibility(v, d).to_bits(), "vertex {v}, {d}");
        }
    }
    assert_eq!(reassembled.nodes().len(), pre.trees.nodes().len(), "no node lost or duplicated");
    for v in 0..pre.trees.num_vertices() {
        for &d in &dirs {
            assert_eq!(reassembled.visibility(v, d).to_bits(), pre.trees.visibility(v, d).to_bits());
        }
    }
}
