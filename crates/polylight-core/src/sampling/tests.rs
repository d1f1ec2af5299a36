//! Tests of the spherical-polygon sampler against independent computations:
//! per-bin solid angles by Gauss–Legendre quadrature of `|h|/r³` over the
//! planar polygon (not by any spherical formula), χ² goodness of fit,
//! forward/inverse round trips, and the Van Oosterom–Strackee solid angle of
//! `polylight_math`.

use super::*;
use polylight_math::quadrature::gauss_legendre;
use polylight_math::rng::Pcg32;
use polylight_math::sphere::SphericalPolygon;

/// Significance level of every χ² test: the probability that a correct
/// sampler fails one given seed. Small because a dozen configurations run;
/// the seeds are fixed, so the outcome is deterministic.
const CHI2_ALPHA: f64 = 1e-4;

/// Standard-normal quantile for `1 − CHI2_ALPHA` (tables: Φ⁻¹(0.9999) = 3.7190).
const CHI2_Z: f64 = 3.719_016;

/// Cells with fewer expected samples than this are pooled into one cell,
/// the usual validity condition of the χ² approximation.
const CHI2_MIN_EXPECTED: f64 = 5.0;

/// Samples per χ² test (sized for a 2-core CI machine).
const CHI2_SAMPLES: usize = 200_000;

/// Grid cells per side of the χ² histogram over the polygon's bounding box.
const CHI2_GRID: usize = 16;

/// Gauss–Legendre points per axis on each clipped cell triangle.
const QUAD_POINTS: usize = 10;

/// Upper `α` quantile of χ² with `df` degrees of freedom by Wilson–Hilferty:
/// `df (1 − 2/(9df) + z √(2/(9df)))³`; relative error < 1e-3 for df ≥ 30.
fn chi2_critical(df: usize) -> f64 {
    let k = df as f64;
    let a = 2.0 / (9.0 * k);
    k * (1.0 - a + CHI2_Z * a.sqrt()).powi(3)
}

/// The light polygons and shading points tested.
fn configs() -> Vec<(&'static str, Vec<DVec3>, DVec3)> {
    let v = |x: f64, y: f64, z: f64| DVec3::new(x, y, z);
    let square = vec![v(-1.0, 1.0, -1.0), v(-1.0, 1.0, 1.0), v(1.0, 1.0, 1.0), v(1.0, 1.0, -1.0)];
    // A 1 × 3 rectangle in a tilted frame.
    let (ax, ay) = (v(0.6, 0.0, 0.8), v(0.0, 1.0, 0.0).cross(v(0.6, 0.0, 0.8)).normalize());
    let c = v(0.3, -0.2, 2.0);
    let tilted = vec![c, c + ax, c + ax + ay * 3.0, c + ay * 3.0];
    let pentagon: Vec<DVec3> = (0..5)
        .rev()
        .map(|k| {
            let t = TAU * k as f64 / 5.0;
            v(t.cos(), 1.5, t.sin())
        })
        .collect();
    let hexagon = vec![
        v(0.0, 0.0, 1.0),
        v(1.0, 0.2, 1.0),
        v(1.5, 1.0, 1.0),
        v(1.2, 2.0, 1.0),
        v(0.3, 2.2, 1.0),
        v(-0.5, 1.0, 1.0),
    ];
    vec![
        ("square_above", square.clone(), v(0.1, 0.0, 0.2)),
        ("square_grazing", square.clone(), v(2.5, 0.8, -0.3)),
        ("square_near_plane", square, v(0.3, 0.8, 0.1)),
        ("tilted_rect", tilted, v(0.0, 0.0, 0.0)),
        ("triangle", vec![v(1.0, 2.0, 0.5), v(-1.0, 2.5, 0.0), v(0.3, 1.8, -1.0)], v(0.0, 0.0, 0.0)),
        ("pentagon_cw", pentagon, v(0.4, 0.0, -0.2)),
        ("hexagon_behind", hexagon, v(0.5, 1.0, 3.0)),
        (
            "parallelogram",
            vec![v(0.0, 1.0, 0.0), v(2.0, 1.0, 0.0), v(3.0, 1.0, 1.0), v(1.0, 1.0, 1.0)],
            v(0.5, 0.0, 0.5),
        ),
    ]
}

/// The polygon in 2-D coordinates of its plane, with the map back to 3-D.
struct Plane2 {
    o: DVec3,
    e1: DVec3,
    e2: DVec3,
    poly: Vec<[f64; 2]>,
}

impl Plane2 {
    fn new(v: &[DVec3]) -> Self {
        let e1 = (v[1] - v[0]).normalize();
        let n = (v[1] - v[0]).cross(v[2] - v[0]).normalize();
        let e2 = n.cross(e1);
        let mut poly: Vec<[f64; 2]> = v.iter().map(|p| [(*p - v[0]).dot(e1), (*p - v[0]).dot(e2)]).collect();
        if signed_area_2d(&poly) < 0.0 {
            poly.reverse();
        }
        Self { o: v[0], e1, e2, poly }
    }
    fn to_3d(&self, p: [f64; 2]) -> DVec3 {
        self.o + self.e1 * p[0] + self.e2 * p[1]
    }
    fn to_2d(&self, p: DVec3) -> [f64; 2] {
        [(p - self.o).dot(self.e1), (p - self.o).dot(self.e2)]
    }
    fn bbox(&self) -> ([f64; 2], [f64; 2]) {
        let mut lo = [f64::INFINITY; 2];
        let mut hi = [f64::NEG_INFINITY; 2];
        for p in &self.poly {
            for i in 0..2 {
                lo[i] = lo[i].min(p[i]);
                hi[i] = hi[i].max(p[i]);
            }
        }
        (lo, hi)
    }
}

fn signed_area_2d(p: &[[f64; 2]]) -> f64 {
    let m = p.len();
    (0..m)
        .map(|i| {
            let (a, b) = (p[i], p[(i + 1) % m]);
            a[0] * b[1] - a[1] * b[0]
        })
        .sum::<f64>()
        * 0.5
}

/// 2-D Sutherland–Hodgman: `subject` clipped by the CCW convex `clip`.
fn clip_2d(subject: &[[f64; 2]], clip: &[[f64; 2]]) -> Vec<[f64; 2]> {
    let mut out = subject.to_vec();
    let m = clip.len();
    for e in 0..m {
        let (a, b) = (clip[e], clip[(e + 1) % m]);
        let side = |p: [f64; 2]| (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0]);
        let input = std::mem::take(&mut out);
        let k = input.len();
        for i in 0..k {
            let (p, q) = (input[i], input[(i + 1) % k]);
            let (sp, sq) = (side(p), side(q));
            if sp >= 0.0 {
                out.push(p);
            }
            if (sp >= 0.0) != (sq >= 0.0) {
                let t = sp / (sp - sq);
                out.push([p[0] + t * (q[0] - p[0]), p[1] + t * (q[1] - p[1])]);
            }
        }
        if out.is_empty() {
            break;
        }
    }
    out
}

/// `∫_poly f(x) dA` over a convex 2-D polygon: fan triangles, each mapped
/// from the unit square by the collapsed (Duffy) map with Gauss–Legendre.
fn integrate_2d(poly: &[[f64; 2]], gl: &(Vec<f64>, Vec<f64>), f: &mut dyn FnMut([f64; 2]) -> f64) -> f64 {
    let (x, w) = gl;
    let mut total = 0.0;
    for k in 1..poly.len().saturating_sub(1) {
        let (p0, p1, p2) = (poly[0], poly[k], poly[k + 1]);
        let det = ((p1[0] - p0[0]) * (p2[1] - p0[1]) - (p1[1] - p0[1]) * (p2[0] - p0[0])).abs();
        for i in 0..x.len() {
            let s = 0.5 * (x[i] + 1.0);
            for j in 0..x.len() {
                let t = 0.5 * (x[j] + 1.0);
                // x = p0 + s (p1 − p0) + s t (p2 − p1), Jacobian s·det.
                let q = [
                    p0[0] + s * (p1[0] - p0[0]) + s * t * (p2[0] - p1[0]),
                    p0[1] + s * (p1[1] - p0[1]) + s * t * (p2[1] - p1[1]),
                ];
                total += 0.25 * w[i] * w[j] * s * det * f(q);
            }
        }
    }
    total
}

/// Per-cell `∫ g(ω) dω` over the `grid × grid` cells of the polygon's bbox,
/// as planar integrals with `dω = |h| / r³ dA`.
fn cell_integrals(verts: &[DVec3], origin: DVec3, grid: usize, g: &dyn Fn(DVec3) -> f64) -> (Plane2, Vec<f64>) {
    let pl = Plane2::new(verts);
    let n = pl.e1.cross(pl.e2);
    let h = n.dot(pl.o - origin).abs();
    let (lo, hi) = pl.bbox();
    let gl = gauss_legendre(QUAD_POINTS);
    let mut cells = vec![0.0; grid * grid];
    for cy in 0..grid {
        for cx in 0..grid {
            let x0 = lo[0] + (hi[0] - lo[0]) * cx as f64 / grid as f64;
            let x1 = lo[0] + (hi[0] - lo[0]) * (cx + 1) as f64 / grid as f64;
            let y0 = lo[1] + (hi[1] - lo[1]) * cy as f64 / grid as f64;
            let y1 = lo[1] + (hi[1] - lo[1]) * (cy + 1) as f64 / grid as f64;
            let cell = clip_2d(&[[x0, y0], [x1, y0], [x1, y1], [x0, y1]], &pl.poly);
            if cell.len() < 3 {
                continue;
            }
            cells[cy * grid + cx] = integrate_2d(&cell, &gl, &mut |q| {
                let d = pl.to_3d(q) - origin;
                let r = d.length();
                g(d / r) * h / (r * r * r)
            });
        }
    }
    (pl, cells)
}

fn cell_of(pl: &Plane2, origin: DVec3, d: DVec3, grid: usize) -> Option<usize> {
    let n = pl.e1.cross(pl.e2);
    let t = n.dot(pl.o - origin) / n.dot(d);
    if t.is_nan() || t <= 0.0 {
        return None;
    }
    let q = pl.to_2d(origin + d * t);
    let (lo, hi) = pl.bbox();
    let fx = ((q[0] - lo[0]) / (hi[0] - lo[0]) * grid as f64).floor();
    let fy = ((q[1] - lo[1]) / (hi[1] - lo[1]) * grid as f64).floor();
    let cx = (fx.max(0.0) as usize).min(grid - 1);
    let cy = (fy.max(0.0) as usize).min(grid - 1);
    Some(cy * grid + cx)
}

fn histogram(s: &SphericalPolygonSampler, pl: &Plane2, origin: DVec3, seed: u64) -> Vec<f64> {
    let mut rng = Pcg32::from_key(&[0x5a3d, seed]);
    let mut counts = vec![0.0; CHI2_GRID * CHI2_GRID];
    for _ in 0..CHI2_SAMPLES {
        let u = [rng.next_f64(), rng.next_f64()];
        let ls = s.sample(u).expect("sample");
        let c = cell_of(pl, origin, ls.direction, CHI2_GRID).expect("sample hits the plane");
        counts[c] += 1.0;
    }
    counts
}

/// Pearson χ² with pooling of small cells; returns `(statistic, critical)`.
fn chi2(observed: &[f64], expected: &[f64]) -> (f64, f64) {
    let (mut stat, mut cells) = (0.0, 0usize);
    let (mut pool_o, mut pool_e) = (0.0, 0.0);
    for (&o, &e) in observed.iter().zip(expected) {
        if e < CHI2_MIN_EXPECTED {
            pool_o += o;
            pool_e += e;
        } else {
            stat += (o - e) * (o - e) / e;
            cells += 1;
        }
    }
    if pool_e > 0.0 {
        stat += (pool_o - pool_e) * (pool_o - pool_e) / pool_e;
        cells += 1;
    } else {
        assert_eq!(pool_o, 0.0, "samples fell where the density is zero");
    }
    (stat, chi2_critical(cells - 1))
}

fn expected_counts(s: &SphericalPolygonSampler, verts: &[DVec3], origin: DVec3) -> (Plane2, Vec<f64>) {
    let (pl, cells) = cell_integrals(verts, origin, CHI2_GRID, &|d| s.pdf(d));
    let e = cells.iter().map(|p| p * CHI2_SAMPLES as f64).collect();
    (pl, e)
}

fn run_chi2(name: &str, s: &SphericalPolygonSampler, verts: &[DVec3], origin: DVec3, seed: u64) {
    let (pl, expected) = expected_counts(s, verts, origin);
    let observed = histogram(s, &pl, origin, seed);
    let (stat, crit) = chi2(&observed, &expected);
    assert!(stat < crit, "{name} ({:?}): χ² = {stat:.1} ≥ critical {crit:.1} at α = {CHI2_ALPHA}", s.strategy());
}

#[test]
fn chi2_goodness_of_fit_auto_strategy() {
    for (i, (name, v, o)) in configs().into_iter().enumerate() {
        let s = SphericalPolygonSampler::new(&v, o).expect(name);
        run_chi2(name, &s, &v, o, i as u64);
    }
}

#[test]
fn chi2_goodness_of_fit_forced_triangles_and_area() {
    for (i, (name, v, o)) in configs().into_iter().enumerate() {
        for strat in [SamplingStrategy::Triangles, SamplingStrategy::Area] {
            let s = SphericalPolygonSampler::with_strategy(&v, o, strat).expect(name);
            assert_eq!(s.strategy(), strat);
            run_chi2(name, &s, &v, o, 100 + i as u64);
        }
    }
}

#[test]
fn chi2_rejects_a_wrong_distribution() {
    // Power check of the harness: area sampling on a large light seen from
    // close by is far from uniform in solid angle; tested against the
    // solid-angle sampler's expected counts it must be rejected.
    let (_, v, o) = configs().remove(0);
    let sa = SphericalPolygonSampler::new(&v, o).unwrap();
    let area = SphericalPolygonSampler::with_strategy(&v, o, SamplingStrategy::Area).unwrap();
    let (pl, expected) = expected_counts(&sa, &v, o);
    let observed = histogram(&area, &pl, o, 7);
    let (stat, crit) = chi2(&observed, &expected);
    assert!(stat > 10.0 * crit, "χ² = {stat}, critical {crit}");
}

#[test]
fn rectangle_and_triangle_samplers_agree_in_distribution() {
    // Two-sample χ²: Σ (A − B)² / (A + B) over cells, df = cells − 1
    // (equal sample sizes).
    for (i, (name, v, o)) in configs().into_iter().take(4).enumerate() {
        let r = SphericalPolygonSampler::new(&v, o).unwrap();
        assert_eq!(r.strategy(), SamplingStrategy::Rectangle, "{name}");
        let t = SphericalPolygonSampler::with_strategy(&v, o, SamplingStrategy::Triangles).unwrap();
        assert!((r.solid_angle() - t.solid_angle()).abs() < 1e-13 * r.solid_angle());
        let pl = Plane2::new(&v);
        let a = histogram(&r, &pl, o, 200 + i as u64);
        let b = histogram(&t, &pl, o, 300 + i as u64);
        let (mut stat, mut cells) = (0.0, 0usize);
        for (x, y) in a.iter().zip(&b) {
            if x + y > 0.0 {
                stat += (x - y) * (x - y) / (x + y);
                cells += 1;
            }
        }
        let crit = chi2_critical(cells - 1);
        assert!(stat < crit, "{name}: two-sample χ² = {stat:.1} ≥ {crit:.1}");
    }
}

#[test]
fn pdf_integrates_to_one_by_quadrature() {
    for (name, v, o) in configs() {
        for strat in [SamplingStrategy::Triangles, SamplingStrategy::Area] {
            let s = SphericalPolygonSampler::with_strategy(&v, o, strat).unwrap();
            let (_, cells) = cell_integrals(&v, o, 48, &|d| s.pdf(d));
            let total: f64 = cells.iter().sum();
            assert!((total - 1.0).abs() < 1e-6, "{name} {strat:?}: ∫pdf = {total}");
        }
    }
}

#[test]
fn solid_angle_vs_quadrature_and_vos() {
    for (name, v, o) in configs() {
        let s = SphericalPolygonSampler::new(&v, o).unwrap();
        let (_, cells) = cell_integrals(&v, o, 48, &|_| 1.0);
        let quad: f64 = cells.iter().sum();
        let omega = s.solid_angle();
        assert!((omega - quad).abs() < 1e-6 * omega, "{name}: Ω = {omega}, quadrature {quad}");
        let w: Vec<DVec3> = v.iter().map(|p| *p - o).collect();
        let sp = SphericalPolygon::from_clipped(&w).unwrap();
        assert!((omega - sp.solid_angle()).abs() < 1e-13, "{name}");
        if let Some(r) = s.rect {
            // Ureña's interior-angle sum is an independent formula.
            assert!((r.s - omega).abs() < 1e-12, "{name}: {} vs {omega}", r.s);
        }
    }
}

#[test]
fn sample_pdf_equals_evaluated_pdf_and_distance_hits_the_plane() {
    let mut rng = Pcg32::from_key(&[0x9df, 1]);
    for (name, v, o) in configs() {
        let n = (v[1] - v[0]).cross(v[2] - v[0]).normalize();
        for strat in [None, Some(SamplingStrategy::Triangles), Some(SamplingStrategy::Area)] {
            let s = match strat {
                None => SphericalPolygonSampler::new(&v, o),
                Some(t) => SphericalPolygonSampler::with_strategy(&v, o, t),
            }
            .unwrap();
            for _ in 0..5000 {
                let ls = s.sample([rng.next_f64(), rng.next_f64()]).unwrap();
                assert!((ls.direction.length() - 1.0).abs() < 1e-14);
                let p = s.pdf(ls.direction);
                assert!(
                    (p - ls.pdf_sa).abs() <= 1e-9 * ls.pdf_sa,
                    "{name} {:?}: sample pdf {} vs pdf() {p}",
                    s.strategy(),
                    ls.pdf_sa
                );
                let hit = o + ls.direction * ls.distance;
                assert!(n.dot(hit - v[0]).abs() < 1e-12 * ls.distance.max(1.0), "{name}");
            }
        }
    }
}

#[test]
fn inverse_round_trips() {
    let mut rng = Pcg32::from_key(&[0x1a7, 2]);
    for (name, v, o) in configs() {
        for strat in [None, Some(SamplingStrategy::Triangles), Some(SamplingStrategy::Area)] {
            let s = match strat {
                None => SphericalPolygonSampler::new(&v, o),
                Some(t) => SphericalPolygonSampler::with_strategy(&v, o, t),
            }
            .unwrap();
            for _ in 0..2000 {
                let u = [0.01 + 0.98 * rng.next_f64(), 0.01 + 0.98 * rng.next_f64()];
                let d = s.sample(u).unwrap().direction;
                let back = s.invert(d).unwrap();
                let err = (back[0] - u[0]).abs().max((back[1] - u[1]).abs());
                assert!(err < 1e-7, "{name} {:?}: u = {u:?} → {back:?}", s.strategy());
            }
        }
    }
}

#[test]
fn tiny_light_uses_area_sampling_with_consistent_pdf() {
    let e = 1e-3;
    let v = vec![DVec3::new(0.0, 2.0, 0.0), DVec3::new(e, 2.0, 0.0), DVec3::new(e, 2.0, e), DVec3::new(0.0, 2.0, e)];
    let o = DVec3::new(0.3, 0.0, -0.4);
    let s = SphericalPolygonSampler::new(&v, o).unwrap();
    assert!(s.solid_angle() < MIN_SOLID_ANGLE_SAMPLING);
    assert_eq!(s.strategy(), SamplingStrategy::Area);
    // Independent estimate: Ω ≈ A cos θ / r² at the centre.
    let c = DVec3::new(e / 2.0, 2.0, e / 2.0) - o;
    let approx = e * e * (2.0 / c.length()) / c.length_squared();
    assert!((s.solid_angle() - approx).abs() < 1e-5 * approx);
    let mut rng = Pcg32::from_key(&[3]);
    for _ in 0..1000 {
        let ls = s.sample([rng.next_f64(), rng.next_f64()]).unwrap();
        // The area pdf is within the light's relative angular size of 1/Ω.
        assert!((ls.pdf_sa * s.solid_angle() - 1.0).abs() < 1e-2);
        assert!((s.pdf(ls.direction) - ls.pdf_sa).abs() < 1e-9 * ls.pdf_sa);
    }
    run_chi2("tiny", &s, &v, o, 9);
}

#[test]
fn nearly_hemispherical_light_falls_back_to_area() {
    let (_, v, _) = configs().remove(0);
    let o = DVec3::new(0.0, 1.0 - 1e-3, 0.0);
    let s = SphericalPolygonSampler::new(&v, o).unwrap();
    assert!(s.solid_angle() > MAX_SOLID_ANGLE_SAMPLING);
    assert_eq!(s.strategy(), SamplingStrategy::Area);
    let ls = s.sample([0.3, 0.6]).unwrap();
    assert!((s.pdf(ls.direction) - ls.pdf_sa).abs() < 1e-9 * ls.pdf_sa);
}

#[test]
fn strategy_selection() {
    let c = configs();
    let strat = |i: usize| SphericalPolygonSampler::new(&c[i].1, c[i].2).unwrap().strategy();
    assert_eq!(strat(0), SamplingStrategy::Rectangle);
    assert_eq!(strat(3), SamplingStrategy::Rectangle);
    assert_eq!(strat(4), SamplingStrategy::Triangles);
    assert_eq!(strat(7), SamplingStrategy::Triangles);
    assert!(SphericalPolygonSampler::with_strategy(&c[7].1, c[7].2, SamplingStrategy::Rectangle).is_none());
}

#[test]
fn degenerate_inputs_return_none_without_panicking() {
    let (_, sq, _) = configs().remove(0);
    let v = |x: f64, y: f64, z: f64| DVec3::new(x, y, z);
    // Origin in the light's plane, outside and inside the polygon.
    assert!(SphericalPolygonSampler::new(&sq, v(3.0, 1.0, 0.0)).is_none());
    assert!(SphericalPolygonSampler::new(&sq, v(0.2, 1.0, 0.1)).is_none());
    // Origin at a vertex.
    assert!(SphericalPolygonSampler::new(&sq, sq[2]).is_none());
    // Too few vertices, collinear, NaN.
    assert!(SphericalPolygonSampler::new(&sq[..2], DVec3::ZERO).is_none());
    let line = [v(0.0, 1.0, 0.0), v(1.0, 1.0, 0.0), v(2.0, 1.0, 0.0)];
    assert!(SphericalPolygonSampler::new(&line, DVec3::ZERO).is_none());
    let nan = [v(0.0, 1.0, 0.0), v(f64::NAN, 1.0, 0.0), v(2.0, 1.0, 1.0)];
    assert!(SphericalPolygonSampler::new(&nan, DVec3::ZERO).is_none());
    assert!(SphericalPolygonSampler::new(&sq, v(f64::INFINITY, 0.0, 0.0)).is_none());
    // Behind the light (one-sidedness is the caller's job): still samples,
    // and the plane distance tells the side.
    let below = SphericalPolygonSampler::new(&sq, v(0.0, 0.0, 0.0)).unwrap();
    let above = SphericalPolygonSampler::new(&sq, v(0.0, 2.0, 0.0)).unwrap();
    assert!(below.plane_distance() * above.plane_distance() < 0.0);
    // Extreme u never panics and gives finite results.
    for (_, cv, o) in configs() {
        for strat in [SamplingStrategy::Triangles, SamplingStrategy::Area] {
            let s = SphericalPolygonSampler::with_strategy(&cv, o, strat).unwrap();
            for u in [[0.0, 0.0], [1.0, 1.0], [0.0, 1.0], [1.0, 0.0], [0.5, 1.0], [-1.0, 2.0]] {
                if let Some(ls) = s.sample(u) {
                    assert!(ls.direction.is_finite() && ls.pdf_sa > 0.0 && ls.distance > 0.0);
                }
            }
            let d = s.sample([0.5, 0.5]).unwrap().direction;
            assert_eq!(s.pdf(-d), 0.0);
            assert_eq!(s.pdf(DVec3::ZERO), 0.0);
        }
    }
}

#[test]
fn pdf_is_zero_outside_the_polygon() {
    let (_, sq, o) = configs().remove(0);
    let s = SphericalPolygonSampler::new(&sq, o).unwrap();
    assert_eq!(s.pdf(DVec3::new(0.0, -1.0, 0.0)), 0.0);
    assert_eq!(s.pdf(DVec3::new(3.0, 1.0, 0.0).normalize()), 0.0);
    assert!(s.pdf(DVec3::Y) > 0.0);
}
