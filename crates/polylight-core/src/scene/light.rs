//! Planar convex polygon lights with constant RGB radiance
//! (`ARCHITECTURE.md` § Conventions, "Lights").
//!
//! A light is a planar convex polygon with any number (≥ 3) of vertices. A
//! one-sided light emits towards its normal, the direction of
//! `(v1 − v0) × (v2 − v0)` (computed robustly as the Newell normal, which
//! has that direction for every convex polygon); a two-sided light emits to
//! both sides. Lights are not part of the ray-traced geometry: they neither
//! block rays nor appear in images.

use glam::DVec3;

/// Non-planarity tolerance: every vertex must lie within this fraction of
/// the polygon's diameter of its best-fit plane. Coordinates typed with 7+
/// significant digits pass; a visibly bent quad does not.
pub const PLANARITY_TOLERANCE: f64 = 1e-6;

/// Convexity tolerance: the cross product of consecutive edges may point
/// against the normal by at most this fraction of `diameter²` (so collinear
/// vertices on an edge are accepted, reflex corners are not).
pub const CONVEXITY_TOLERANCE: f64 = 1e-9;

/// A polygon whose area is below this fraction of `diameter²` is degenerate
/// (collinear or coincident vertices).
pub const DEGENERATE_AREA_REL: f64 = 1e-9;

/// Smallest absolute area a light may have: the smallest normal f64. A
/// shape that is fine relative to its size can still be so small (diameter
/// below ~1e-154) that its area underflows to a subnormal or zero, and
/// everything that divides by or scales with the area loses all precision.
pub const MIN_LIGHT_AREA: f64 = f64::MIN_POSITIVE;

/// Most vertices of one polygon light. Validation is quadratic in the
/// vertex count (the diameter) and every shading point clips every light
/// polygon, so this bounds the work one scene-file or viewer light can
/// cause; real lights are quads or small n-gons (the viewer's clients may
/// send at most 64, `polylight_view::protocol::MAX_LIGHT_VERTICES`).
pub const MAX_POLYGON_LIGHT_VERTICES: usize = 1024;

/// Why a light is invalid. Locations are added by the scene loader.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LightError {
    /// Fewer than three vertices.
    #[error("a polygon light needs at least 3 vertices, got {0}")]
    TooFewVertices(usize),
    /// More than [`MAX_POLYGON_LIGHT_VERTICES`] vertices.
    #[error(
        "a polygon light may have at most MAX_POLYGON_LIGHT_VERTICES = {MAX_POLYGON_LIGHT_VERTICES} vertices, got {0}"
    )]
    TooManyVertices(usize),
    /// NaN or infinite coordinate.
    #[error("vertex {index} {value:?} is not finite")]
    NonFinite {
        /// Vertex index.
        index: usize,
        /// The coordinates.
        value: [f64; 3],
    },
    /// Radiance negative or not finite.
    #[error("radiance {0:?} must be finite and non-negative")]
    BadRadiance([f64; 3]),
    /// Zero area.
    #[error("the polygon is degenerate (area {area:e} for diameter {diameter:e})")]
    Degenerate {
        /// Polygon area.
        area: f64,
        /// Largest vertex distance.
        diameter: f64,
    },
    /// Too small to represent: the area underflows below [`MIN_LIGHT_AREA`].
    #[error("the polygon is too small (diameter {diameter:e}, area {area:e}): its area must be at least {min:e}")]
    TooSmall {
        /// Largest vertex distance.
        diameter: f64,
        /// Polygon area.
        area: f64,
        /// [`MIN_LIGHT_AREA`].
        min: f64,
    },
    /// Too large to represent: the diameter or the area overflows.
    #[error("the polygon is too large (diameter {diameter:e}, area {area:e}): its size must be a finite f64")]
    TooLarge {
        /// Largest vertex distance.
        diameter: f64,
        /// Polygon area.
        area: f64,
    },
    /// Vertices not in one plane.
    #[error("the polygon is not planar: vertex {index} is {distance:e} from the plane (tolerance {tolerance:e})")]
    NonPlanar {
        /// Vertex index.
        index: usize,
        /// Its distance from the plane.
        distance: f64,
        /// Allowed distance.
        tolerance: f64,
    },
    /// A reflex corner, or the vertices wind around more than once.
    #[error("the polygon is not convex (at vertex {0}); list the vertices of a convex polygon in order")]
    NonConvex(usize),
}

/// A planar convex polygonal light with constant radiance.
#[derive(Debug, Clone, PartialEq)]
pub struct PolygonLight {
    vertices: Vec<DVec3>,
    radiance: [f64; 3],
    two_sided: bool,
    normal: DVec3,
    area: f64,
}

impl PolygonLight {
    /// Validates and builds a light.
    ///
    /// # Errors
    /// Any [`LightError`].
    pub fn new(vertices: Vec<DVec3>, radiance: [f64; 3], two_sided: bool) -> Result<Self, LightError> {
        let m = vertices.len();
        if m < 3 {
            return Err(LightError::TooFewVertices(m));
        }
        if m > MAX_POLYGON_LIGHT_VERTICES {
            return Err(LightError::TooManyVertices(m));
        }
        for (index, v) in vertices.iter().enumerate() {
            if !v.is_finite() {
                return Err(LightError::NonFinite { index, value: v.to_array() });
            }
        }
        if radiance.iter().any(|r| !r.is_finite() || *r < 0.0) {
            return Err(LightError::BadRadiance(radiance));
        }
        let mut diameter: f64 = 0.0;
        for a in &vertices {
            for b in &vertices {
                diameter = diameter.max(a.distance(*b));
            }
        }
        if !diameter.is_finite() {
            return Err(LightError::TooLarge { diameter, area: f64::INFINITY });
        }
        if diameter == 0.0 {
            return Err(LightError::Degenerate { area: 0.0, diameter });
        }
        // Everything below works on the shape scaled to diameter 1 and moved
        // to its first vertex: products of raw coordinates overflow for huge
        // ones (the Newell vector became infinite and the normal zero) and
        // cancel for a small light far from the origin.
        let u: Vec<DVec3> = vertices.iter().map(|v| (*v - vertices[0]) / diameter).collect();
        // Newell's normal: twice the vector area, exact for planar polygons.
        let mut newell = DVec3::ZERO;
        for k in 0..m {
            newell += u[k].cross(u[(k + 1) % m]);
        }
        let rel_area = 0.5 * newell.length();
        let area = rel_area * diameter * diameter;
        if rel_area.is_nan() || rel_area <= DEGENERATE_AREA_REL {
            return Err(LightError::Degenerate { area, diameter });
        }
        if !area.is_finite() {
            return Err(LightError::TooLarge { diameter, area });
        }
        if area < MIN_LIGHT_AREA {
            return Err(LightError::TooSmall { diameter, area, min: MIN_LIGHT_AREA });
        }
        let normal = newell.normalize();
        let centroid = u.iter().copied().sum::<DVec3>() / m as f64;
        for (index, p) in u.iter().enumerate() {
            let distance = (*p - centroid).dot(normal).abs();
            if distance > PLANARITY_TOLERANCE {
                return Err(LightError::NonPlanar {
                    index,
                    distance: distance * diameter,
                    tolerance: PLANARITY_TOLERANCE * diameter,
                });
            }
        }
        // Convex: every corner turns the same way as the normal, and the
        // turning angles sum to 2π (one winding, excludes star polygons).
        let mut turning = 0.0;
        for k in 0..m {
            let a = u[(k + m - 1) % m];
            let b = u[k];
            let c = u[(k + 1) % m];
            let (e0, e1) = (b - a, c - b);
            if e0.cross(e1).dot(normal) < -CONVEXITY_TOLERANCE {
                return Err(LightError::NonConvex(k));
            }
            if e0.length() > 0.0 && e1.length() > 0.0 {
                turning += e0.cross(e1).dot(normal).atan2(e0.dot(e1));
            }
        }
        if (turning - std::f64::consts::TAU).abs() > 1e-6 {
            return Err(LightError::NonConvex(0));
        }
        Ok(Self { vertices, radiance, two_sided, normal, area })
    }

    /// The vertices, in the given order.
    #[must_use]
    pub fn vertices(&self) -> &[DVec3] {
        &self.vertices
    }

    /// Constant RGB radiance `L_e`.
    #[must_use]
    pub fn radiance(&self) -> [f64; 3] {
        self.radiance
    }

    /// Whether the light emits to both sides.
    #[must_use]
    pub fn two_sided(&self) -> bool {
        self.two_sided
    }

    /// Unit normal, the direction of `(v1 − v0) × (v2 − v0)`.
    #[must_use]
    pub fn normal(&self) -> DVec3 {
        self.normal
    }

    /// Area (m²).
    #[must_use]
    pub fn area(&self) -> f64 {
        self.area
    }

    /// Whether a point receives light: strictly on the emitting side (a
    /// point in the light's plane sees it edge-on and receives nothing).
    #[must_use]
    pub fn illuminates(&self, p: DVec3) -> bool {
        let s = (p - self.vertices[0]).dot(self.normal);
        if self.two_sided { s != 0.0 } else { s > 0.0 }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn quad() -> Vec<DVec3> {
        vec![
            DVec3::new(-1.0, 1.0, -1.0),
            DVec3::new(-1.0, 1.0, 1.0),
            DVec3::new(1.0, 1.0, 1.0),
            DVec3::new(1.0, 1.0, -1.0),
        ]
    }

    #[test]
    fn quad_has_expected_normal_and_area() {
        let l = PolygonLight::new(quad(), [1.0; 3], false).unwrap();
        // (v1−v0)×(v2−v0) = (0,0,2)×(2,0,2) = (0,4,0): emits towards +y.
        assert!((l.normal() - DVec3::Y).length() < 1e-15);
        assert!((l.area() - 4.0).abs() < 1e-14);
        assert!(l.illuminates(DVec3::new(0.0, 2.0, 0.0)));
        assert!(!l.illuminates(DVec3::ZERO));
    }

    #[test]
    fn invalid_lights_are_rejected() {
        let mut bent = quad();
        bent[2].y += 0.1;
        assert!(matches!(PolygonLight::new(bent, [1.0; 3], false), Err(LightError::NonPlanar { .. })));
        let mut dart = quad();
        dart[2] = DVec3::new(-0.5, 1.0, 0.0);
        assert!(matches!(PolygonLight::new(dart, [1.0; 3], false), Err(LightError::NonConvex(_))));
        // A bow-tie (self-intersecting) order.
        let q = quad();
        let bow = vec![q[0], q[2], q[1], q[3]];
        assert!(PolygonLight::new(bow, [1.0; 3], false).is_err());
        let line = vec![DVec3::ZERO, DVec3::X, DVec3::X * 2.0];
        assert!(matches!(PolygonLight::new(line, [1.0; 3], false), Err(LightError::Degenerate { .. })));
        let mut nan = quad();
        nan[1].x = f64::NAN;
        assert!(matches!(PolygonLight::new(nan, [1.0; 3], false), Err(LightError::NonFinite { index: 1, .. })));
        assert!(matches!(PolygonLight::new(quad(), [1.0, -1.0, 0.0], false), Err(LightError::BadRadiance(_))));
        // A pentagon with a collinear vertex is fine.
        let mut penta = quad();
        penta.insert(1, DVec3::new(-1.0, 1.0, 0.0));
        assert!(PolygonLight::new(penta, [1.0; 3], true).is_ok());
        // Fuzz finding (`light` target, docs/fuzzing.md): vertices at ~7e124
        // made the Newell vector infinite, the degeneracy test passed and
        // the normal was zero. The shape is now scaled to diameter 1 first.
        let huge = vec![
            DVec3::new(1.842320140909315e-307, 1.27746e-319, -6.835577954873599e124),
            DVec3::new(-6.835577954925989e124, 2000.0000032462324, -2.311516284800453e-159),
            DVec3::new(-6.835577954925846e124, -2.3536716598070643e-185, 1984.0622314453124),
        ];
        // Scaled, its last two corners are 3e-122 apart: degenerate.
        assert!(matches!(PolygonLight::new(huge, [0.5; 3], false), Err(LightError::Degenerate { .. })));
        let far = 1e15;
        let big = vec![DVec3::new(-far, 0.0, 0.0), DVec3::new(far, 0.0, 0.0), DVec3::new(0.0, 0.0, far)];
        let l = PolygonLight::new(big, [1.0; 3], false).unwrap();
        assert!((l.normal() + DVec3::Y).length() < 1e-12 && (l.area() - far * far).abs() < 1e-3 * far * far);
        let over = vec![DVec3::new(-1e300, 0.0, 0.0), DVec3::new(1e300, 0.0, 0.0), DVec3::new(0.0, 0.0, 1e300)];
        assert!(matches!(PolygonLight::new(over, [1.0; 3], false), Err(LightError::TooLarge { .. })));
        // Fuzz finding (`light` target, CI smoke run): a well-shaped light
        // of diameter 3e-161 whose area underflowed to 0 was accepted.
        let tiny: Vec<DVec3> = quad().iter().map(|v| *v * 3e-161).collect();
        assert!(matches!(PolygonLight::new(tiny, [1.0; 3], false), Err(LightError::TooSmall { .. })));
        let small: Vec<DVec3> = quad().iter().map(|v| *v * 1e-150).collect();
        assert!(PolygonLight::new(small, [1.0; 3], false).unwrap().area() >= MIN_LIGHT_AREA);
        // A 1 mm light 1000 km from the origin keeps its exact normal.
        let off = DVec3::new(1e6, 2e6, -3e6);
        let mm: Vec<DVec3> = quad().iter().map(|v| off + *v * 5e-4).collect();
        let l = PolygonLight::new(mm, [1.0; 3], false).unwrap();
        assert!((l.normal() - DVec3::Y).length() < 1e-6, "{:?}", l.normal());
        // A regular polygon at the vertex limit is fine; one more is refused before any O(m²) work.
        let ngon = |m: usize| -> Vec<DVec3> {
            (0..m)
                .map(|k| {
                    DVec3::new(
                        (k as f64 / m as f64 * std::f64::consts::TAU).cos(),
                        1.0,
                        -(k as f64 / m as f64 * std::f64::consts::TAU).sin(),
                    )
                })
                .collect()
        };
        assert!(PolygonLight::new(ngon(MAX_POLYGON_LIGHT_VERTICES), [1.0; 3], false).is_ok());
        let e = PolygonLight::new(ngon(MAX_POLYGON_LIGHT_VERTICES + 1), [1.0; 3], false).unwrap_err();
        assert_eq!(e, LightError::TooManyVertices(MAX_POLYGON_LIGHT_VERTICES + 1));
        assert!(e.to_string().contains("MAX_POLYGON_LIGHT_VERTICES"), "{e}");
    }
}
