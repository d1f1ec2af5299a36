//! Solid-angle sampling of planar convex polygons seen from a point, for the
//! Monte Carlo reference (`docs/method.md` §7): spherical rectangles
//! [Ureña et al. 2013], spherical triangles [Arvo 1995].
//!
//! # Algorithm
//!
//! [`SphericalPolygonSampler::new`] projects the polygon onto the unit sphere
//! around `origin` (`w_i = normalize(v_i − o)`) and picks one of three
//! strategies ([`SamplingStrategy`]):
//!
//! * **Rectangle** — four vertices with a right angle at every corner (within
//!   [`RECTANGLE_TOLERANCE`]): the area-preserving parametrisation of Ureña,
//!   Fajardo & King (CGF 32(4), 2013; `docs/method.md` §7.2). Exactly uniform in solid
//!   angle, pdf `1/Ω`.
//! * **Triangles** — any other convex polygon: the fan `(w_0, w_k, w_{k+1})`,
//!   a triangle chosen with probability `Ω_k/Ω` by `u_0` (which is then
//!   rescaled to `[0,1)` and reused), sampled by Arvo's (SIGGRAPH 1995)
//!   stratified spherical-triangle map (`docs/method.md` §7.3, Arvo's original form with
//!   the sub-area `Â = u_0 Ω_k` taken from the accurate Van Oosterom–Strackee
//!   area). Overall pdf `1/Ω`.
//! * **Area** — uniform sampling of the planar polygon by area, converted to
//!   solid angle: pdf `r²/(|cos θ_l| A)` (`docs/method.md` §7.4). Used when the
//!   solid angle is below [`MIN_SOLID_ANGLE_SAMPLING`] (the spherical maps
//!   lose relative accuracy like `ε/Ω`, while the area pdf is then almost
//!   constant over the light) or above [`MAX_SOLID_ANGLE_SAMPLING`] (a fan
//!   triangle approaching a hemisphere makes Arvo's map divide by `sin α → 0`).
//!
//! [`SphericalPolygonSampler::pdf`] evaluates exactly the density of the
//! strategy in use, so `sample(u).pdf_sa == pdf(sample(u).direction)` up to
//! rounding. Both maps have cheap inverses
//! ([`SphericalPolygonSampler::invert`]), used by the round-trip tests.
//!
//! The sampler is geometric and two-sided: it does not know which side of a
//! one-sided light emits; the caller checks that (e.g. `h > 0` for the
//! emitting normal). The polygon's winding does not matter.
//!
//! Conventions: `ARCHITECTURE.md` § Conventions (directions point away from
//! the shading point).

use glam::DVec3;
use polylight_math::robust::safe_sqrt;
use polylight_math::sphere::signed_solid_angle;
use smallvec::SmallVec;
use std::f64::consts::TAU;

/// Below this solid angle (sr) the sampler switches to area sampling. The
/// spherical maps subtract quantities of size ~1 to get ones of size ~Ω, so
/// their relative distortion is ≈ ε/Ω ≈ 1e-10 here; meanwhile the area pdf
/// `r²/(|cos θ_l| A)` varies over such a light (angular radius ≲ 1e-3) by
/// ≲ 1e-3 relative, so area sampling is then practically as good.
pub const MIN_SOLID_ANGLE_SAMPLING: f64 = 1e-6;

/// Above this solid angle (sr; 2π ≈ 6.283) of the whole polygon or of any fan
/// triangle the sampler switches to area sampling: the spherical triangle's
/// angles approach π and Arvo's map divides by `sin α`. pbrt-v4 uses 6.22 in
/// f32; in f64 the map is still accurate here (`sin α ≳ 0.03`).
pub const MAX_SOLID_ANGLE_SAMPLING: f64 = 6.2;

/// Relative tolerance for recognising a rectangle: `|cos|` of each corner
/// angle and the closing error `|v0 + v2 − v1 − v3|` relative to the edge
/// lengths. Coordinates typed to ~10 significant digits pass.
pub const RECTANGLE_TOLERANCE: f64 = 1e-9;

/// The shading point counts as lying in the light's plane (no solid angle)
/// when its distance to the plane is below this fraction of its distance to
/// the farthest vertex: the cone of directions would be flatter than 1e-12 rad.
pub const IN_PLANE_TOLERANCE: f64 = 1e-12;

/// Fan triangles with less than this fraction of the total solid angle are
/// dropped (their sampling would be dominated by rounding). The resulting
/// bias of `pdf = 1/Ω_kept` is below this fraction.
pub const MIN_TRIANGLE_FRACTION: f64 = 1e-12;

/// A direction counts as inside the polygon's cone in [`SphericalPolygonSampler::pdf`]
/// when it is at most this far (sine of the angle) outside any edge plane, so
/// that samples produced on an edge are not rejected by rounding.
pub const INSIDE_TOLERANCE: f64 = 1e-12;

/// A direction sampled towards a light polygon.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LightSample {
    /// Unit direction from the shading point.
    pub direction: DVec3,
    /// Density with respect to solid angle.
    pub pdf_sa: f64,
    /// Distance from the shading point to the light plane along `direction`.
    pub distance: f64,
}

/// Which map a [`SphericalPolygonSampler`] uses (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SamplingStrategy {
    /// Ureña et al. 2013 spherical-rectangle map; pdf `1/Ω`.
    Rectangle,
    /// Fan of Arvo 1995 spherical triangles; pdf `1/Ω`.
    Triangles,
    /// Uniform by area; pdf `r²/(|cos θ_l| A)`.
    Area,
}

/// Ureña et al. 2013 precomputation (`docs/method.md` §7.2), in the local frame
/// `(x̂, ŷ, ẑ)` with the origin at the shading point and the rectangle in the
/// plane `z = z0 < 0`.
#[derive(Debug, Clone, Copy)]
struct SphRect {
    x_hat: DVec3,
    y_hat: DVec3,
    z_hat: DVec3,
    x0: f64,
    x1: f64,
    y0: f64,
    y1: f64,
    z0: f64,
    b0: f64,
    b1: f64,
    k: f64,
    /// `Σ g_i − 2π`, the solid angle by the interior-angle sum (used inside
    /// the map so that `u = 1` reaches the far edge exactly).
    s: f64,
}

/// One fan triangle for Arvo's map.
#[derive(Debug, Clone, Copy)]
struct SphTri {
    a: DVec3,
    b: DVec3,
    c: DVec3,
    /// Solid angle by Van Oosterom–Strackee (accurate for thin triangles).
    area: f64,
    cos_alpha: f64,
    sin_alpha: f64,
    /// `a·b`, the cosine of the side opposite `c`.
    cos_c: f64,
    /// `normalize(c − (c·a) a)`: the tangent at `a` towards `c`.
    c_perp: DVec3,
}

/// Samples directions towards a planar convex polygon seen from a point.
#[derive(Debug, Clone)]
pub struct SphericalPolygonSampler {
    origin: DVec3,
    strategy: SamplingStrategy,
    /// World-space vertices.
    vertices: SmallVec<[DVec3; 8]>,
    /// Inward unit edge normals of the projected polygon (cone test).
    edge_normals: SmallVec<[DVec3; 8]>,
    /// Unit plane normal (Newell), and `h = n·(v_0 − o)` (signed distance).
    normal: DVec3,
    h: f64,
    /// Planar area.
    area: f64,
    /// Total solid angle (of the kept fan triangles in triangle mode).
    omega: f64,
    rect: Option<SphRect>,
    tris: SmallVec<[SphTri; 6]>,
    /// Cumulative solid angle (triangle mode) or area (area mode) of the fan.
    cdf: SmallVec<[f64; 6]>,
}

impl SphericalPolygonSampler {
    /// Prepares sampling of the planar convex polygon `vertices` (world
    /// space, any winding) as seen from `origin`, choosing the strategy
    /// automatically (module docs). `None` when the polygon subtends no solid
    /// angle from there (e.g. `origin` in its plane), or has fewer than three
    /// vertices, non-finite coordinates or zero area.
    #[must_use]
    pub fn new(vertices: &[DVec3], origin: DVec3) -> Option<Self> {
        Self::build(vertices, origin, None)
    }

    /// As [`Self::new`] but with a forced strategy (for tests and
    /// comparisons). `Rectangle` on a non-rectangle returns `None`;
    /// `Triangles` ignores the solid-angle limits that would otherwise select
    /// area sampling, except that degenerate input still returns `None`.
    #[must_use]
    pub fn with_strategy(vertices: &[DVec3], origin: DVec3, strategy: SamplingStrategy) -> Option<Self> {
        Self::build(vertices, origin, Some(strategy))
    }

    fn build(vertices: &[DVec3], origin: DVec3, forced: Option<SamplingStrategy>) -> Option<Self> {
        if vertices.len() < 3 || !origin.is_finite() || vertices.iter().any(|v| !v.is_finite()) {
            return None;
        }
        // Newell's normal: N = Σ v_i × v_{i+1} = 2A n for a planar polygon.
        let m = vertices.len();
        let mut newell = DVec3::ZERO;
        for i in 0..m {
            newell += (vertices[i] - origin).cross(vertices[(i + 1) % m] - origin);
        }
        let twice_area = newell.length();
        if !positive_finite(twice_area) {
            return None;
        }
        let normal = newell / twice_area;
        let area = 0.5 * twice_area;
        let h = normal.dot(vertices[0] - origin);
        let reach = vertices.iter().map(|v| (*v - origin).length()).fold(0.0, f64::max);
        if !positive_finite(h.abs() - IN_PLANE_TOLERANCE * reach) {
            return None;
        }
        let w: SmallVec<[DVec3; 8]> = vertices.iter().map(|v| (*v - origin).normalize_or_zero()).collect();
        if w.contains(&DVec3::ZERO) {
            return None;
        }
        let signed = signed_solid_angle(&w);
        let omega = signed.abs();
        if !positive_finite(omega) {
            return None;
        }
        // Inward edge normals for the cone test: for CCW-outside winding the
        // normal w_e × w_{e+1} points inwards; flip for the other winding.
        let sign = signed.signum();
        let edge_normals: SmallVec<[DVec3; 8]> =
            (0..m).map(|e| w[e].cross(w[(e + 1) % m]).normalize_or_zero() * sign).collect();

        let mut s = Self {
            origin,
            strategy: SamplingStrategy::Area,
            vertices: vertices.iter().copied().collect(),
            edge_normals,
            normal,
            h,
            area,
            omega,
            rect: None,
            tris: SmallVec::new(),
            cdf: SmallVec::new(),
        };

        let in_range = (MIN_SOLID_ANGLE_SAMPLING..=MAX_SOLID_ANGLE_SAMPLING).contains(&omega);
        let is_rect = is_rectangle(vertices);
        let strategy = match forced {
            Some(f) => f,
            None if !in_range => SamplingStrategy::Area,
            None if is_rect => SamplingStrategy::Rectangle,
            None => SamplingStrategy::Triangles,
        };
        match strategy {
            SamplingStrategy::Rectangle => {
                if !is_rect {
                    return None;
                }
                let r = SphRect::new(vertices[0], vertices[1] - vertices[0], vertices[3] - vertices[0], origin)?;
                s.rect = Some(r);
                s.strategy = SamplingStrategy::Rectangle;
            }
            SamplingStrategy::Triangles => {
                let mut acc = 0.0;
                for k in 1..m - 1 {
                    let Some(t) = SphTri::new(w[0], w[k], w[k + 1]) else {
                        continue;
                    };
                    if t.area < MIN_TRIANGLE_FRACTION * omega {
                        continue;
                    }
                    if forced.is_none() && t.area > MAX_SOLID_ANGLE_SAMPLING {
                        return s.into_area();
                    }
                    acc += t.area;
                    s.tris.push(t);
                    s.cdf.push(acc);
                }
                if s.tris.is_empty() {
                    return None;
                }
                s.omega = acc;
                s.strategy = SamplingStrategy::Triangles;
            }
            SamplingStrategy::Area => return s.into_area(),
        }
        Some(s)
    }

    /// Switches to area sampling: cumulative planar areas of the fan.
    fn into_area(mut self) -> Option<Self> {
        self.strategy = SamplingStrategy::Area;
        self.tris.clear();
        self.rect = None;
        self.cdf.clear();
        let v = &self.vertices;
        let mut acc = 0.0;
        for k in 1..v.len() - 1 {
            acc += 0.5 * (v[k] - v[0]).cross(v[k + 1] - v[0]).length();
            self.cdf.push(acc);
        }
        if !positive_finite(acc) {
            return None;
        }
        // Use the fan sum as the area so that the pdf integrates to exactly 1.
        self.area = acc;
        Some(self)
    }

    /// The strategy in use.
    #[must_use]
    pub fn strategy(&self) -> SamplingStrategy {
        self.strategy
    }

    /// Total solid angle subtended (sr), by the Van Oosterom–Strackee fan
    /// (`docs/method.md` §3.2).
    #[must_use]
    pub fn solid_angle(&self) -> f64 {
        self.omega
    }

    /// Signed distance `h = n·(v0 − origin)` from the shading point to the
    /// light plane, with `n` = [`Self::plane_normal`].
    #[must_use]
    pub fn plane_distance(&self) -> f64 {
        self.h
    }

    /// The unit plane normal, oriented like `(v1−v0)×(v2−v0)` for a convex
    /// polygon. `plane_distance() = normal·(v0 − origin)`, so a one-sided
    /// light emitting along this normal lights the origin iff
    /// `plane_distance() < 0`.
    #[must_use]
    pub fn plane_normal(&self) -> DVec3 {
        self.normal
    }

    /// Maps `u ∈ [0,1)²` to a direction with density ≈ 1/Ω (exactly 1/Ω
    /// where solid-angle sampling is used; see the module docs for fallbacks).
    /// `None` only if rounding produced a non-finite direction.
    #[must_use]
    pub fn sample(&self, u: [f64; 2]) -> Option<LightSample> {
        let u = [u[0].clamp(0.0, 1.0), u[1].clamp(0.0, 1.0)];
        match self.strategy {
            SamplingStrategy::Rectangle => {
                let d = self.rect.as_ref()?.sample(u);
                self.finish_sa(d)
            }
            SamplingStrategy::Triangles => {
                let (k, u0) = pick(&self.cdf, u[0]);
                let d = self.tris[k].sample([u0, u[1]]);
                self.finish_sa(d)
            }
            SamplingStrategy::Area => {
                let (k, u0) = pick(&self.cdf, u[0]);
                let v = &self.vertices;
                // Uniform point in triangle (v0, vk, vk+1): b0 = 1 − √u0, b1 = u1 √u0.
                let su = u0.sqrt();
                let (b1, b2) = (su * (1.0 - u[1]), su * u[1]);
                let p = v[0] + (v[k + 1] - v[0]) * b1 + (v[k + 2] - v[0]) * b2;
                let dv = p - self.origin;
                let r = dv.length();
                let d = dv / r;
                let cos_l = self.normal.dot(d).abs();
                let pdf = r * r / (cos_l * self.area);
                (d.is_finite() && pdf.is_finite()).then_some(LightSample { direction: d, pdf_sa: pdf, distance: r })
            }
        }
    }

    fn finish_sa(&self, d: DVec3) -> Option<LightSample> {
        let distance = self.h / self.normal.dot(d);
        (d.is_finite() && distance.is_finite()).then_some(LightSample {
            direction: d,
            pdf_sa: 1.0 / self.omega,
            distance: distance.abs(),
        })
    }

    /// Whether the unit direction points into the polygon (within [`INSIDE_TOLERANCE`]).
    #[must_use]
    pub fn contains(&self, direction: DVec3) -> bool {
        self.edge_normals.iter().all(|n| n.dot(direction) >= -INSIDE_TOLERANCE)
            && self.normal.dot(direction) * self.h > 0.0
    }

    /// Density of [`Self::sample`] for `direction` (0 outside the polygon).
    #[must_use]
    pub fn pdf(&self, direction: DVec3) -> f64 {
        let d = direction.normalize_or_zero();
        if !self.contains(d) {
            return 0.0;
        }
        match self.strategy {
            SamplingStrategy::Rectangle | SamplingStrategy::Triangles => 1.0 / self.omega,
            SamplingStrategy::Area => {
                let cos_l = self.normal.dot(d);
                let r = self.h / cos_l;
                r * r / (cos_l.abs() * self.area)
            }
        }
    }

    /// Inverse of [`Self::sample`]: the `u ∈ [0,1]²` that maps to `direction`
    /// (`None` outside the polygon). Accurate to ~1e-10 away from vertices.
    #[must_use]
    pub fn invert(&self, direction: DVec3) -> Option<[f64; 2]> {
        let d = direction.normalize_or_zero();
        if !self.contains(d) {
            return None;
        }
        match self.strategy {
            SamplingStrategy::Rectangle => self.rect.as_ref().map(|r| r.invert(d)),
            SamplingStrategy::Triangles => {
                let k = (0..self.tris.len()).find(|&k| self.tris[k].contains(d))?;
                let [a, b] = self.tris[k].invert(d);
                let lo = if k == 0 { 0.0 } else { self.cdf[k - 1] };
                Some([(lo + a * self.tris[k].area) / self.omega, b])
            }
            SamplingStrategy::Area => {
                let p = self.origin + d * (self.h / self.normal.dot(d));
                let v = &self.vertices;
                for k in 0..self.cdf.len() {
                    let (e1, e2) = (v[k + 1] - v[0], v[k + 2] - v[0]);
                    // Barycentrics of p in (v0, e1, e2) by least squares in the plane.
                    let q = p - v[0];
                    let (d11, d12, d22) = (e1.dot(e1), e1.dot(e2), e2.dot(e2));
                    let (q1, q2) = (q.dot(e1), q.dot(e2));
                    let det = d11 * d22 - d12 * d12;
                    let b1 = (d22 * q1 - d12 * q2) / det;
                    let b2 = (d11 * q2 - d12 * q1) / det;
                    let tol = 1e-12;
                    if b1 >= -tol && b2 >= -tol && b1 + b2 <= 1.0 + tol {
                        let su = b1 + b2;
                        let u1 = if su > 0.0 { b2 / su } else { 0.0 };
                        let lo = if k == 0 { 0.0 } else { self.cdf[k - 1] };
                        let tri = self.cdf[k] - lo;
                        return Some([(lo + su * su * tri) / self.area, u1]);
                    }
                }
                None
            }
        }
    }
}

/// `x > 0` and finite (false for NaN).
fn positive_finite(x: f64) -> bool {
    x > 0.0 && x.is_finite()
}

/// Chooses the fan element for `u0` from the cumulative weights and rescales
/// `u0` to `[0,1]` within it.
fn pick(cdf: &[f64], u0: f64) -> (usize, f64) {
    let total = cdf[cdf.len() - 1];
    let x = u0 * total;
    let k = cdf.iter().position(|&c| x < c).unwrap_or(cdf.len() - 1);
    let lo = if k == 0 { 0.0 } else { cdf[k - 1] };
    let w = cdf[k] - lo;
    (k, ((x - lo) / w).clamp(0.0, 1.0))
}

/// Four vertices, every corner a right angle and `v0 + v2 = v1 + v3`.
fn is_rectangle(v: &[DVec3]) -> bool {
    if v.len() != 4 {
        return false;
    }
    let (ex, ey) = (v[1] - v[0], v[3] - v[0]);
    let (lx, ly) = (ex.length(), ey.length());
    if !(lx > 0.0 && ly > 0.0) {
        return false;
    }
    let closing = (v[0] + v[2] - v[1] - v[3]).length();
    closing <= RECTANGLE_TOLERANCE * lx.max(ly) && (ex.dot(ey) / (lx * ly)).abs() <= RECTANGLE_TOLERANCE
}

impl SphRect {
    /// Ureña et al. 2013 (`docs/method.md` §7.2): corner `s`, edges `ex ⟂ ey`, origin `o`.
    fn new(s: DVec3, ex: DVec3, ey: DVec3, o: DVec3) -> Option<Self> {
        let (ex_len, ey_len) = (ex.length(), ey.length());
        let x_hat = ex / ex_len;
        // Orthogonalise ey against ex exactly (it is ⟂ within RECTANGLE_TOLERANCE).
        let y_hat = (ey - x_hat * x_hat.dot(ey)).normalize();
        let mut z_hat = x_hat.cross(y_hat);
        let d = s - o;
        let mut z0 = d.dot(z_hat);
        if z0 > 0.0 {
            z_hat = -z_hat;
            z0 = -z0;
        }
        let x0 = d.dot(x_hat);
        let y0 = d.dot(y_hat);
        let x1 = x0 + ex_len;
        let y1 = y0 + ey_len;
        let v00 = DVec3::new(x0, y0, z0);
        let v01 = DVec3::new(x0, y1, z0);
        let v10 = DVec3::new(x1, y0, z0);
        let v11 = DVec3::new(x1, y1, z0);
        let n0 = v00.cross(v10).normalize();
        let n1 = v10.cross(v11).normalize();
        let n2 = v11.cross(v01).normalize();
        let n3 = v01.cross(v00).normalize();
        let ang = |a: DVec3, b: DVec3| polylight_math::robust::angle_between(a, b);
        let g0 = ang(-n0, n1);
        let g1 = ang(-n1, n2);
        let g2 = ang(-n2, n3);
        let g3 = ang(-n3, n0);
        let sa = g0 + g1 + g2 + g3 - TAU;
        if !positive_finite(sa) {
            return None;
        }
        Some(Self { x_hat, y_hat, z_hat, x0, x1, y0, y1, z0, b0: n0.z, b1: n2.z, k: TAU - g2 - g3, s: sa })
    }

    fn sample(&self, [u, v]: [f64; 2]) -> DVec3 {
        let au = u * self.s + self.k;
        let fu = (au.cos() * self.b0 - self.b1) / au.sin();
        let cu = (fu.signum() / (fu * fu + self.b0 * self.b0).sqrt()).clamp(-1.0, 1.0);
        let xu = if cu.abs() >= 1.0 {
            if cu > 0.0 { self.x0 } else { self.x1 }
        } else {
            (-cu * self.z0 / safe_sqrt(1.0 - cu * cu)).clamp(self.x0, self.x1)
        };
        let dd = (xu * xu + self.z0 * self.z0).sqrt();
        let h0 = self.y0 / (dd * dd + self.y0 * self.y0).sqrt();
        let h1 = self.y1 / (dd * dd + self.y1 * self.y1).sqrt();
        let hv = h0 + v * (h1 - h0);
        let one_minus = 1.0 - hv * hv;
        // hv = ±1 only at an infinitely long rectangle; guard the division.
        let yv = if one_minus > 0.0 {
            (hv * dd / one_minus.sqrt()).clamp(self.y0, self.y1)
        } else if hv > 0.0 {
            self.y1
        } else {
            self.y0
        };
        (self.x_hat * xu + self.y_hat * yv + self.z_hat * self.z0).normalize()
    }

    fn invert(&self, d: DVec3) -> [f64; 2] {
        let (lx, ly, lz) = (d.dot(self.x_hat), d.dot(self.y_hat), d.dot(self.z_hat));
        let t = self.z0 / lz;
        let (xu, yv) = ((t * lx).clamp(self.x0, self.x1), (t * ly).clamp(self.y0, self.y1));
        // u: solid angle of the sub-rectangle [x0, xu] × [y0, y1] over the total.
        let corners = [
            DVec3::new(self.x0, self.y0, self.z0).normalize(),
            DVec3::new(xu, self.y0, self.z0).normalize(),
            DVec3::new(xu, self.y1, self.z0).normalize(),
            DVec3::new(self.x0, self.y1, self.z0).normalize(),
        ];
        let sub = signed_solid_angle(&corners).abs();
        let dd = (xu * xu + self.z0 * self.z0).sqrt();
        let h0 = self.y0 / (dd * dd + self.y0 * self.y0).sqrt();
        let h1 = self.y1 / (dd * dd + self.y1 * self.y1).sqrt();
        let hv = yv / (dd * dd + yv * yv).sqrt();
        [(sub / self.s).clamp(0.0, 1.0), ((hv - h0) / (h1 - h0)).clamp(0.0, 1.0)]
    }
}

impl SphTri {
    fn new(a: DVec3, b: DVec3, c: DVec3) -> Option<Self> {
        let area = signed_solid_angle(&[a, b, c]).abs();
        let n_ab = a.cross(b).normalize_or_zero();
        let n_ca = c.cross(a).normalize_or_zero();
        let c_perp = (c - a * c.dot(a)).normalize_or_zero();
        if !positive_finite(area) || n_ab == DVec3::ZERO || n_ca == DVec3::ZERO || c_perp == DVec3::ZERO {
            return None;
        }
        // Interior angle at a: between the planes (a,b) and (a,c), α = ∠(n_ab, −n_ca).
        let alpha = polylight_math::robust::angle_between(n_ab, -n_ca);
        Some(Self { a, b, c, area, cos_alpha: alpha.cos(), sin_alpha: alpha.sin(), cos_c: a.dot(b), c_perp })
    }

    /// Arvo 1995 (Arvo's original form, `docs/method.md` §7.3): `Â = u0·A; s = sin(Â−α);
    /// t = cos(Â−α); u = t − cos α; v = s + sin α cos c;
    /// q = ((v t − u s) cos α − v)/((v s + u t) sin α)`; then
    /// `Ĉ = q a + √(1−q²) c⊥` and the point at `z = 1 − u1(1 − Ĉ·b)` on the arc `b → Ĉ`.
    fn sample(&self, [u0, u1]: [f64; 2]) -> DVec3 {
        let a_hat = u0 * self.area;
        // sin/cos(Â − α) from the stored cos α, sin α.
        let (sa, ca) = a_hat.sin_cos();
        let s = sa * self.cos_alpha - ca * self.sin_alpha;
        let t = ca * self.cos_alpha + sa * self.sin_alpha;
        let uu = t - self.cos_alpha;
        let vv = s + self.sin_alpha * self.cos_c;
        let q = (((vv * t - uu * s) * self.cos_alpha - vv) / ((vv * s + uu * t) * self.sin_alpha)).clamp(-1.0, 1.0);
        let c_hat = if q.is_finite() { self.a * q + self.c_perp * safe_sqrt(1.0 - q * q) } else { self.a };
        // 1 − Ĉ·b = |Ĉ − b|²/2 and 1 − z = u1 (1 − Ĉ·b): no cancellation for thin triangles.
        let one_minus_cb = 0.5 * (c_hat - self.b).length_squared();
        let one_minus_z = u1 * one_minus_cb;
        let z = 1.0 - one_minus_z;
        let sin_z = safe_sqrt(one_minus_z * (2.0 - one_minus_z));
        let perp = (c_hat - self.b * c_hat.dot(self.b)).normalize_or_zero();
        (self.b * z + perp * sin_z).normalize()
    }

    fn contains(&self, d: DVec3) -> bool {
        let (a, b, c) = (self.a, self.b, self.c);
        let sgn = a.cross(b).dot(c).signum();
        [a.cross(b), b.cross(c), c.cross(a)].iter().all(|n| n.normalize_or_zero().dot(d) * sgn >= -INSIDE_TOLERANCE)
    }

    /// Inverse of [`Self::sample`]: `Ĉ` is where the great circle through `b`
    /// and `d` meets the arc `a → c`; `u0 = Ω(a, b, Ĉ)/Ω`, `u1 = (1 − d·b)/(1 − Ĉ·b)`.
    fn invert(&self, d: DVec3) -> [f64; 2] {
        let (a, b, c) = (self.a, self.b, self.c);
        let mut c_hat = b.cross(d).cross(a.cross(c)).normalize_or_zero();
        if c_hat.dot(a + c) < 0.0 {
            c_hat = -c_hat;
        }
        let sub = signed_solid_angle(&[a, b, c_hat]).abs();
        let num = (d - b).length_squared();
        let den = (c_hat - b).length_squared();
        let u1 = if den > 0.0 { num / den } else { 0.0 };
        [(sub / self.area).clamp(0.0, 1.0), u1.clamp(0.0, 1.0)]
    }
}

#[cfg(test)]
mod tests;
