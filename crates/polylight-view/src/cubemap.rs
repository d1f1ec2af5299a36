//! "Click a vertex": the unfolded cube map of one vertex's BSPVT, as the
//! page shows it — every texel coloured by the `V̄` of the tree leaf its
//! centre falls in (`Bspvt::visibility`; blue = 0 → yellow = 1, the colours
//! of `polylight bspvt show`), texels whose ray from the vertex hits one of
//! the client's lights tinted white. Layout (OpenGL cross, each face with x
//! to the right and y downwards, as `polylight bspvt show`):
//!
//! ```text
//!        PY
//!   NX   PZ   PX   NZ
//!        NY
//! ```

use glam::DVec3;
use polylight_core::scene::light::PolygonLight;
use polylight_core::tonemap::Rgb8Image;
use polylight_core::visibility::Bspvt;
use polylight_math::cubemap::omega;

/// Texels per face edge of the picture.
pub const CUBE_FACE_PIXELS: usize = 48;

/// Leaf colours at `V̄ = 0` and `V̄ = 1` (sRGB 8-bit), as `polylight bspvt show`.
const LEAF_0: [f64; 3] = [40.0, 50.0, 150.0];
const LEAF_1: [f64; 3] = [250.0, 225.0, 90.0];

/// Share of white in texels that see a light.
const LIGHT_TINT: f64 = 0.45;

/// Cross position (column, row) of each face, in `FACE_NAMES` order (NX, PX, NY, PY, NZ, PZ).
const CROSS: [(usize, usize); 6] = [(0, 1), (2, 1), (1, 2), (1, 0), (3, 1), (1, 1)];

/// Whether the ray `origin + t·d` (t > 0) hits the light polygon.
fn hits_light(light: &PolygonLight, origin: DVec3, d: DVec3) -> bool {
    let v = light.vertices();
    let n = light.normal();
    let denom = n.dot(d);
    if denom.abs() < 1e-12 {
        return false;
    }
    let t = n.dot(v[0] - origin) / denom;
    if t <= 0.0 {
        return false;
    }
    let p = origin + t * d;
    (0..v.len()).all(|k| (v[(k + 1) % v.len()] - v[k]).cross(p - v[k]).dot(n) >= 0.0)
}

/// The picture of point `v`'s trees seen from `origin` (4 × 3 faces of
/// [`CUBE_FACE_PIXELS`]; uncovered cross cells black).
#[must_use]
pub fn picture(trees: &Bspvt, v: usize, origin: DVec3, lights: &[PolygonLight]) -> Rgb8Image {
    let s = CUBE_FACE_PIXELS;
    let mut img = Rgb8Image::filled(4 * s, 3 * s, [0, 0, 0]);
    for (face, &(cx, cy)) in CROSS.iter().enumerate() {
        for j in 0..s {
            for i in 0..s {
                let x = 2.0 * (i as f64 + 0.5) / s as f64 - 1.0;
                let y = 2.0 * (j as f64 + 0.5) / s as f64 - 1.0;
                let d = omega(face, x, y).normalize();
                let vbar = f64::from(trees.visibility(v, d));
                let mut c = [0, 1, 2].map(|k| LEAF_0[k] + (LEAF_1[k] - LEAF_0[k]) * vbar);
                if lights.iter().any(|l| hits_light(l, origin, d)) {
                    c = c.map(|a| (1.0 - LIGHT_TINT) * a + LIGHT_TINT * 255.0);
                }
                img.put(cx * s + i, cy * s + j, c.map(|a| a.round().clamp(0.0, 255.0) as u8));
            }
        }
    }
    img
}
