//! Per-vertex visibility: cube maps, BSPVTs (paper §3.2) and SH visibility
//! for the Wang et al. baseline (`docs/method.md` §2, §6.1).
//!
//! The stage, for every mesh vertex `x` with normal `n`:
//!
//! 1. [`cubemap`] — ray-cast a visibility cube map of resolution `R` from
//!    `x + ε n` (`docs/method.md` §2.4.1). Directions with `d·n ≤ 0` are
//!    invisible without tracing. Rays go to infinity; lights are not occluders.
//! 2. Candidate split lines per face, `sin θ·x − cos θ·y + c = 0` (paper eq. 2):
//!    * [`edges`] — image mode: boundary texels, Sobel orientation, Hough
//!      accumulator, non-maximum suppression, total-least-squares refinement
//!      (`docs/method.md` §2.4.2–§2.4.3);
//!    * [`exact`] — exact mode: the lines of occluder triangle edges projected
//!      from the vertex (`docs/method.md` §2.4.4).
//!
//!    Both modes also get the horizon great circle `n·d = 0` (known exactly).
//! 3. [`bspvt`] — recursive best-gain splits with solid-angle-weighted variance
//!    (`docs/method.md` §2.4.5) into a flat, compact tree whose internal nodes store the 3-D
//!    plane normal `N = sin θ·U_f − cos θ·V_f + c·W_f` (`docs/method.md` §2.2), so that
//!    render-time clipping is one dot product: child 0 ↔ `N·d < 0`, child 1 ↔
//!    `N·d ≥ 0` (`ARCHITECTURE.md` § Conventions, "Split-plane sides").
//! 4. [`sh_visibility`] — the `n²` SH coefficients of `V` in the fixed tangent
//!    frame `Frame::from_normal(n)` (`docs/method.md` §6.1), from the same cube map.
//! 5. [`precompute`](fn@precompute) — all of it for every vertex in parallel, deterministic
//!    for any thread count.
//! 6. [`light_plane`] — visibility that stops at the light: the same stage
//!    with rays that stop at a light's plane, for lights with geometry
//!    behind them (`docs/method.md` §2.6).
//!
//! Ray casting is abstracted by [`Occluder`], so everything here is tested
//! with analytic occluders and runs on any scene that implements it.

pub mod boundary;
pub mod bspvt;
pub mod cubemap;
pub mod edges;
pub mod exact;
pub mod light_plane;
pub mod precompute;
pub mod scene_occluder;
pub mod sh_visibility;

#[cfg(test)]
mod tests;
#[cfg(test)]
pub(crate) mod testutil;

use glam::DVec3;

pub use bspvt::{Bspvt, BspvtStats, LeafKind, TreeSettings};
pub use cubemap::{TexelTable, VisibilityCubeMap};
pub use light_plane::{LightPlane, LightVisibility, PlaneLimited, needs_plane_visibility, precompute_plane_layer};
pub use precompute::{CandidateMode, PrecomputeSettings, PrecomputeStats, Precomputed, VertexInput, precompute};
pub use scene_occluder::{scene_ray_origins, scene_vertex_input};
pub use sh_visibility::ShVisibility;

/// Answers "does anything block the ray from `origin` towards `dir`?" for
/// rays to infinity (or, [`PlaneLimited`], to a light's plane). Lights are not
/// occluders (`docs/method.md` §7.1). The
/// caller offsets `origin` off the surface.
pub trait Occluder: Sync {
    /// `true` if the ray `origin + t·dir`, `t > 0`, hits an occluder.
    /// `dir` need not be normalised.
    fn occluded(&self, origin: DVec3, dir: DVec3) -> bool;

    /// The vertices of the first occluder triangle the ray hits, if any.
    /// Needed only by the exact candidate mode ([`exact`]); occluders that
    /// cannot answer return `None` (the default), and exact mode then falls
    /// back to image candidates for that face.
    fn first_hit_triangle(&self, origin: DVec3, dir: DVec3) -> Option<[DVec3; 3]> {
        let _ = (origin, dir);
        None
    }
}

impl<T: Occluder + ?Sized> Occluder for &T {
    fn occluded(&self, origin: DVec3, dir: DVec3) -> bool {
        (**self).occluded(origin, dir)
    }
    fn first_hit_triangle(&self, origin: DVec3, dir: DVec3) -> Option<[DVec3; 3]> {
        (**self).first_hit_triangle(origin, dir)
    }
}

/// The plane normal `N = a·U_f + b·V_f + c·W_f` of the face line
/// `a x + b y + c = 0` on face `face` (`docs/method.md` §2.2): `sign(a x + b y + c) = sign(N·d)`
/// for every direction `d` of that face.
#[must_use]
pub fn face_line_plane(face: usize, a: f64, b: f64, c: f64) -> DVec3 {
    let [u, v, w] = polylight_math::cubemap::FACE_AXES[face];
    a * u + b * v + c * w
}
