//! The per-point kernels against independent computations: the
//! piece-by-piece sum of `integrate_sh` over the tree's leaf pieces, the
//! unshadowed light, Lambert's formula, and direct integration in the
//! view-aligned frame.

use super::*;
use glam::Vec3;
use polylight_math::quadrature::gauss_legendre;
use polylight_math::rng::Pcg32;
use polylight_math::sh::{index, legendre_index, normalized_legendre};
use polylight_math::shint::integrate_sh;
use polylight_math::sphere::{SphericalPolygon, TreeScratch, split_by_plane};
use std::f64::consts::PI;

/// The SH vector of the last `light_zonal_*` step, one point at a time
/// (`LobeSet::sh_from_zonal`; the frame drivers batch it in [`ZonalLanes`]).
fn sh_of(scratch: &LightStepScratch) -> Vec<f64> {
    let n = scratch.order();
    let mut out = vec![0.0; n * n];
    LobeSet::shared().sh_from_zonal(n, scratch.zonal(), 2 * n - 1, &mut out);
    out
}

fn unshadowed(x: DVec3, frame: &Frame, light: &[DVec3], scratch: &mut LightStepScratch) -> Vec<f64> {
    light_zonal_unshadowed(x, frame, light, scratch);
    sh_of(scratch)
}

fn bspvt(
    x: DVec3,
    frame: &Frame,
    light: &[DVec3],
    nodes: &[PlaneNode],
    roots: &[u32; 6],
    scratch: &mut LightStepScratch,
) -> (Vec<f64>, LightStepStats) {
    let stats = light_zonal_bspvt(x, frame, light, nodes, roots, scratch);
    (sh_of(scratch), stats)
}

/// `shade_view` with one bin of full-layout coefficients (`m < 0` ignored).
fn shade_full(order: usize, s: &[f64], full: &[[f64; 3]], phi_o: f64) -> [f64; 3] {
    let mut tri = vec![[0.0; 3]; order * (order + 1) / 2];
    for l in 0..order {
        for m in 0..=l {
            tri[legendre_index(l, m)] = full[index(l, m as i32)];
        }
    }
    shade_view(order, s, &tri, &tri, 0.0, phi_o)
}

const ORDER: usize = 8;

fn light() -> Vec<DVec3> {
    vec![DVec3::new(-0.8, 1.0, -0.6), DVec3::new(-0.8, 1.0, 0.7), DVec3::new(0.9, 1.2, 0.7), DVec3::new(0.9, 1.2, -0.6)]
}

/// A random BSPVT-like tree per face (sibling pairs adjacent) with leaves
/// valued by `vbar`.
fn random_trees(rng: &mut Pcg32, depth: usize, vbar: impl Fn(&mut Pcg32) -> f32) -> (Vec<PlaneNode>, [u32; 6]) {
    fn build(
        rng: &mut Pcg32,
        slot: usize,
        depth: usize,
        face: usize,
        nodes: &mut Vec<PlaneNode>,
        vbar: &dyn Fn(&mut Pcg32) -> f32,
    ) {
        if depth == 0 {
            nodes[slot] = PlaneNode::leaf(vbar(rng));
            return;
        }
        // A random face line sin θ x − cos θ y + c = 0 → N = sinθ U − cosθ V + c W.
        let th = PI * rng.next_f64();
        let c = 1.6 * (rng.next_f64() - 0.5);
        let [u, v, w] = cubemap::FACE_AXES[face];
        let normal: Vec3 = (th.sin() * u - th.cos() * v + c * w).as_vec3();
        let child = nodes.len();
        nodes.push(PlaneNode::leaf(0.0));
        nodes.push(PlaneNode::leaf(0.0));
        nodes[slot] = PlaneNode::split(normal, child as u32);
        build(rng, child, depth - 1, face, nodes, vbar);
        build(rng, child + 1, depth - 1, face, nodes, vbar);
    }
    let mut nodes = Vec::new();
    let mut roots = [0; 6];
    for (f, r) in roots.iter_mut().enumerate() {
        *r = nodes.len() as u32;
        nodes.push(PlaneNode::leaf(0.0));
        build(rng, *r as usize, depth, f, &mut nodes, &vbar);
    }
    (nodes, roots)
}

/// V ≡ 1: bspvt equals unshadowed to 1e-9 (required agreement), for trees
/// that cut the light into many pieces; and with the shortcut disabled by
/// construction (all pieces integrated) as well.
#[test]
fn all_visible_tree_equals_unshadowed() {
    let mut rng = Pcg32::new(5, 5);
    let (nodes, roots) = random_trees(&mut rng, 5, |_| 1.0);
    let x = DVec3::new(0.1, 0.0, 0.05);
    let frame = Frame::from_normal(DVec3::new(0.1, 1.0, -0.2).normalize());
    let mut s = LightStepScratch::new(ORDER);
    let a = unshadowed(x, &frame, &light(), &mut s);
    let (b, stats) = bspvt(x, &frame, &light(), &nodes, &roots, &mut s);
    assert!(stats.pieces > 6, "the test trees must cut the light");
    assert_eq!(stats.integrated, 1, "the linearity shortcut integrates the whole light once");
    for (x, y) in a.iter().zip(&b) {
        assert!((x - y).abs() < 1e-9);
    }
    // Mixed V̄: shortcut and direct sums must agree with each other. Build
    // the same tree with V̄ ∈ {0.25, 1} and compare against a
    // piece-by-piece reference computed here.
    let mut rng = Pcg32::new(6, 6);
    let (nodes, roots) = random_trees(&mut rng, 4, |r| if r.next_f64() < 0.2 { 0.25 } else { 1.0 });
    let (got, _) = bspvt(x, &frame, &light(), &nodes, &roots, &mut s);
    let (want, _) = piece_by_piece(x, &frame, &nodes, &roots, ORDER);
    for (x, y) in got.iter().zip(&want) {
        assert!((x - y).abs() < 1e-12, "{x} vs {y}");
    }
}

/// `Σ V̄ ∫ Y_k` over the leaf pieces, piece by piece: each face clip and
/// tree split done on its own (`split_by_plane`, `TreeScratch::split`), each
/// piece moved into the fixed frame, horizon-clipped and integrated by
/// `integrate_sh` — none of the light step's rebasing, merging or world-space
/// lobes. Also returns the number of (non-degenerate) piece edges.
fn piece_by_piece(x: DVec3, frame: &Frame, nodes: &[PlaneNode], roots: &[u32; 6], order: usize) -> (Vec<f64>, usize) {
    let mut want = vec![0.0; order * order];
    let mut edges = 0;
    let dirs: Vec<DVec3> = light().iter().map(|p| *p - x).collect();
    let mut scratch = TreeScratch::default();
    for (face, &root) in roots.iter().enumerate() {
        let mut q: Verts = dirs.iter().copied().collect();
        for n in cubemap::frustum_normals(face) {
            let (mut neg, mut pos) = (Verts::new(), Verts::new());
            split_by_plane(&q, n, &mut neg, &mut pos);
            q = pos;
        }
        if q.len() < 3 {
            continue;
        }
        scratch.clear();
        scratch.split(nodes, root, &q, &vec![NO_LABEL; q.len()]);
        for leaf in scratch.leaves() {
            let local: Vec<DVec3> = scratch.vertices(leaf.piece).iter().map(|d| frame.to_local(*d)).collect();
            if let Some(p) = SphericalPolygon::from_clipped(&local).and_then(|p| p.clip_to_horizon()) {
                if leaf.visibility != 0.0 {
                    edges += p.vertices().len();
                }
                for (w, c) in want.iter_mut().zip(integrate_sh(&p, order)) {
                    *w += f64::from(leaf.visibility) * c;
                }
            }
        }
    }
    (want, edges)
}

/// Agreement of the light step (rebased, labelled, boundary-merged) with
/// the piece-by-piece sum, absolute (`|∫ Y_k| ≤ Ω·max|Y| ≲ 1` here).
const MERGED_AGREEMENT: f64 = 1e-11;

/// The merged-boundary light step (n ≥ `EDGE_MERGE_MIN_ORDER`) and the
/// per-piece one (n = 4) equal the piece-by-piece sum for random trees
/// with V̄ ∈ {0, ¼, ½, 1}, from viewpoints where the light crosses cube
/// faces and the horizon; and merging integrates fewer edges than the
/// pieces have.
#[test]
fn merged_boundary_equals_piece_by_piece_sum() {
    let mut rng = Pcg32::new(41, 2);
    let (mut merged_edges, mut piece_edges) = (0usize, 0usize);
    for case in 0..12 {
        let values = [0.0f32, 0.25, 0.5, 1.0];
        let (nodes, roots) = random_trees(&mut rng, 4, |r| values[(r.next_f64() * 4.0) as usize % 4]);
        let x = DVec3::new(0.6 * rng.next_f64() - 0.3, 0.4 * rng.next_f64() - 0.2, 0.6 * rng.next_f64() - 0.3);
        let normal = DVec3::new(rng.next_f64() - 0.5, 0.3 + rng.next_f64(), rng.next_f64() - 0.5).normalize();
        let frame = Frame::from_normal(normal);
        for order in [4usize, EDGE_MERGE_MIN_ORDER, 16] {
            let mut s = LightStepScratch::new(order);
            let (got, stats) = bspvt(x, &frame, &light(), &nodes, &roots, &mut s);
            let (want, edges) = piece_by_piece(x, &frame, &nodes, &roots, order);
            for (k, (a, b)) in got.iter().zip(&want).enumerate() {
                assert!((a - b).abs() < MERGED_AGREEMENT, "case {case}, n={order}, k={k}: {a} vs {b}");
            }
            if order >= EDGE_MERGE_MIN_ORDER {
                merged_edges += stats.edges as usize;
                piece_edges += edges;
            }
        }
    }
    assert!(merged_edges < piece_edges, "merging saved nothing: {merged_edges} vs {piece_edges}");
}

/// With constant visibility V ≡ 1 (`v = √(4π) δ_k0`), the Wang product
/// returns the light vector itself, so `wang` equals `unshadowed`; and the
/// batched lanes equal one `GauntTable::product` per point, bit for bit,
/// for full and partial blocks.
#[test]
fn wang_lanes_equal_single_products_and_constant_visibility_is_identity() {
    let order = 6;
    let n2 = order * order;
    let gaunt = GauntTable::new(order);
    let mut rng = Pcg32::new(31, 7);
    let points = WANG_LANES + 3;
    let mut coeffs = vec![0.0f32; points * n2];
    for (p, c) in coeffs.chunks_mut(n2).enumerate() {
        if p == 0 {
            c[0] = (4.0 * PI).sqrt() as f32;
        } else {
            c.iter_mut().for_each(|x| *x = (rng.next_f64() - 0.5) as f32);
        }
    }
    let vis = ShVisibility::from_parts(order, coeffs).unwrap();
    let mut s = LightStepScratch::new(order);
    let frame = Frame::from_normal(DVec3::new(0.0, 1.0, 0.3).normalize());
    let ell = unshadowed(DVec3::new(0.05, 0.0, -0.1), &frame, &light(), &mut s);
    let mut out: Vec<f64> = (0..points).flat_map(|_| ell.iter().copied()).collect();
    let mut lanes = WangLanes::new(order);
    for p in 0..points {
        lanes.push(p * n2, p, 0);
    }
    lanes.finish(|_| &vis, &gaunt, &mut out);
    for p in 0..points {
        let v: Vec<f64> = vis.coefficients(p, order).iter().map(|c| f64::from(*c)).collect();
        let mut want = vec![0.0; n2];
        gaunt.product(&ell, &v, &mut want);
        let got = &out[p * n2..(p + 1) * n2];
        assert!(got.iter().zip(&want).all(|(a, b)| a.to_bits() == b.to_bits()), "point {p}");
        if p == 0 {
            for (a, b) in got.iter().zip(&ell) {
                assert!((a - b).abs() < 1e-6 * b.abs().max(1e-3), "{a} vs {b}");
            }
        }
    }
}

/// The batched lobe-to-SH transform equals one point at a time, bit for
/// bit, for full and partial lane blocks.
#[test]
fn zonal_lanes_equal_one_at_a_time() {
    let order = 8;
    let n2 = order * order;
    let mut s = LightStepScratch::new(order);
    let mut lanes = ZonalLanes::new(order);
    let points = ZONAL_LANES + 2;
    let mut out = vec![0.0; points * n2];
    let mut want = Vec::new();
    for p in 0..points {
        let x = DVec3::new(0.1 * p as f64, 0.0, -0.05 * p as f64);
        let frame = Frame::from_normal(DVec3::new(0.1 * p as f64, 1.0, 0.2).normalize());
        light_zonal_unshadowed(x, &frame, &light(), &mut s);
        want.extend(sh_of(&s));
        lanes.push(s.zonal(), p * n2, &mut out);
    }
    lanes.flush(&mut out);
    assert!(out.iter().zip(&want).all(|(a, b)| a.to_bits() == b.to_bits()));
}

/// The fixed-frame + rotation path equals shading directly in the
/// view-aligned frame (where the BRDF table is defined), for a BRDF-like
/// coefficient vector with arbitrary m ≥ 0 content.
#[test]
fn view_rotation_matches_direct_view_aligned_integration() {
    let mut rng = Pcg32::new(9, 9);
    let order = 10;
    let n = DVec3::new(0.2, 1.0, 0.1).normalize();
    let x = DVec3::new(0.0, 0.1, 0.0);
    let wo = DVec3::new(0.7, 0.6, -0.3).normalize();
    let mut brdf = vec![[0.0; 3]; order * order];
    for l in 0..order {
        for m in 0..=l {
            brdf[index(l, m as i32)] = [rng.next_f64(), rng.next_f64(), rng.next_f64()];
        }
    }
    let fixed = Frame::from_normal(n);
    let mut s = LightStepScratch::new(order);
    let light_sh = unshadowed(x, &fixed, &light(), &mut s);
    let (_, phi_o) = view_angles(&fixed, wo);
    let got = shade_full(order, &light_sh, &brdf, phi_o);
    // Direct: the light in the view-aligned frame, unrotated BRDF.
    let va = Frame::view_aligned(n, wo);
    assert!(va.to_local(wo).y.abs() < 1e-14);
    let local: Vec<DVec3> = light().iter().map(|p| va.to_local(*p - x)).collect();
    let p = SphericalPolygon::from_clipped(&local).unwrap().clip_to_horizon().unwrap();
    let ell = integrate_sh(&p, order);
    let mut want = [0.0; 3];
    for k in 0..order * order {
        for c in 0..3 {
            want[c] += brdf[k][c] * ell[k];
        }
    }
    for c in 0..3 {
        assert!((got[c] - want[c]).abs() < 1e-12, "{got:?} vs {want:?}");
    }
}

/// Lambertian BRDF: with its exact SH coefficients (zonal, from
/// independent quadrature of ρ/π·max(0, z) against Y_l0), the shading
/// converges to Lambert's formula ρ/π · ½ Σ_e γ_e (u_e·z) as n grows.
#[test]
fn lambert_converges_to_exact_formula() {
    let x = DVec3::ZERO;
    let frame = Frame::from_normal(DVec3::Y);
    let rho = 0.8;
    // Exact: clip the light to the horizon in the local frame, edge formula.
    let local: Vec<DVec3> = light().iter().map(|p| frame.to_local(*p - x)).collect();
    let p = SphericalPolygon::from_clipped(&local).unwrap().clip_to_horizon().unwrap();
    let v = p.vertices();
    let exact: f64 = rho / PI
        * (0..v.len())
            .map(|e| {
                let (a, b) = (v[e], v[(e + 1) % v.len()]);
                0.5 * polylight_math::robust::angle_between(a, b) * a.cross(b).normalize().z
            })
            .sum::<f64>();
    let (zs, wz) = gauss_legendre(200);
    let mut errors = Vec::new();
    for order in [2usize, 4, 8, 16] {
        let mut brdf = vec![[0.0; 3]; order * order];
        for l in 0..order {
            // f_l0 = 2π ∫_0^1 (ρ/π) z P̄_l^0(z) dz, GL on [0, 1].
            let c: f64 = zs
                .iter()
                .zip(&wz)
                .map(|(t, w)| {
                    let z = 0.5 * (t + 1.0);
                    0.5 * w * 2.0 * PI * rho / PI * z * normalized_legendre(order, z)[l * (l + 1) / 2]
                })
                .sum();
            brdf[index(l, 0)] = [c; 3];
        }
        let mut s = LightStepScratch::new(order);
        let light_sh = unshadowed(x, &frame, &light(), &mut s);
        let got = shade_full(order, &light_sh, &brdf, 0.3)[0];
        errors.push((got - exact).abs() / exact);
    }
    eprintln!("Lambert relative error at n = 2, 4, 8, 16: {errors:?}");
    assert!(errors[3] < errors[1] && errors[1] < errors[0], "{errors:?}");
    // Measured: 2.2e-1, 2.6e-2, 2.9e-3, 3.8e-5 (roughly n^-3, faster at n = 16).
    assert!(errors[2] < 5e-3 && errors[3] < 1e-4, "{errors:?}");
}

/// The streamed, interpolating view kernel equals a generic m-outer loop
/// over the interpolated, expanded `n²` coefficient vector (a second
/// computation).
#[test]
fn interpolated_view_kernel_equals_generic_view_step() {
    let mut rng = Pcg32::new(12, 3);
    for order in [1usize, 2, 4, 7, 16] {
        let tri = order * (order + 1) / 2;
        let fa: Vec<[f64; 3]> = (0..tri).map(|_| [rng.next_f64(), rng.next_f64() - 0.5, rng.next_f64()]).collect();
        let fb: Vec<[f64; 3]> = (0..tri).map(|_| [rng.next_f64(), rng.next_f64(), rng.next_f64() - 0.5]).collect();
        let s: Vec<f64> = (0..order * order).map(|_| rng.next_f64() - 0.5).collect();
        let (u, phi) = (rng.next_f64(), 6.0 * rng.next_f64() - 3.0);
        let mut want = [0.0; 3];
        let (s1, c1) = phi.sin_cos();
        for (m, (cm, sm)) in angle_multiples(c1, s1).enumerate().take(order) {
            for l in m..order {
                let k0 = l * l + l;
                let t = if m == 0 { s[k0] } else { cm * s[k0 + m] + sm * s[k0 - m] };
                let i = legendre_index(l, m);
                for c in 0..3 {
                    want[c] += ((1.0 - u) * fa[i][c] + u * fb[i][c]) * t;
                }
            }
        }
        let got = shade_view(order, &s, &fa, &fb, u, phi);
        for c in 0..3 {
            assert!((got[c] - want[c]).abs() < 1e-12 * (1.0 + want[c].abs()), "order {order}: {got:?} vs {want:?}");
        }
    }
}
