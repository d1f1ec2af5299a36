//! # polylight-py
//!
//! The Python bindings: the extension module `polylight._polylight` of the
//! `polylight` package (`python/polylight`, built by `pip install .` in the
//! repository root through maturin, `pyproject.toml`). A thin shell over
//! `polylight-engine`, like the CLI: it converts arguments, calls the
//! engine, and converts results and errors (`ARCHITECTURE.md` § Layers).
//!
//! * `Scene` (`scene.rs`) — a live `Renderer` with its own rayon pool:
//!   `precompute` (and its shards: `precompute_shard`, `merge_shards`,
//!   `visibility_key`), `render`, `frame` / `image` / `radiance`,
//!   `set_light`, `set_camera`.
//! * `Brdf` (`brdf.rs`) — MERL files and built-in models: `eval`, `project`.
//! * `sh_polygon` — `∫_P Y_k` over a spherical polygon (`polylight sh polygon`).
//! * `shard_range` — the vertices of a shard of `polylight precompute
//!   --shard`; `Scene.precompute_shard` and `Scene.merge_shards` are that
//!   command's `--shard` and `--merge` (used by `polylight.distributed`).
//!
//! Computations release the GIL; arrays are read in place when contiguous
//! and results are handed to numpy without copies; errors keep the CLI's
//! messages (`errors.rs`). Everything is behind the feature `python`, so the
//! workspace builds without Python.
#![cfg(feature = "python")]

mod arrays;
mod brdf;
mod errors;
mod progress;
mod scene;

use arrays::{FloatArray, dvec3s, image_array, rows3};
use errors::{value_error, with_context};
use numpy::{PyArray1, PyArray3};
use polylight_math::sh::MAX_ORDER;
use polylight_math::shint::integrate_sh;
use polylight_math::sphere::SphericalPolygon;
use pyo3::prelude::*;
use std::path::PathBuf;

/// A rayon pool of `threads` workers (0 = all cores), as the CLI's `--threads`.
fn pool(threads: usize) -> PyResult<rayon::ThreadPool> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .thread_name(|i| format!("polylight-{i}"))
        .build()
        .map_err(|e| with_context("building the thread pool", e))
}

/// The `order²` integrals `∫_P Y_k(ω) dω` of the real SH basis (Condon–Shortley
/// phase, index `k = l² + l + m`) over the spherical polygon with vertex
/// directions `vertices` (`(k, 3)`, counter-clockwise as seen from outside the
/// sphere; normalised here), as `float64` — exactly `polylight sh polygon`.
///
/// Raises `ValueError` for an order outside 1 … MAX_ORDER, fewer than three
/// vertices, non-finite coordinates, or an invalid polygon (clockwise,
/// non-convex, degenerate).
#[pyfunction]
#[pyo3(signature = (vertices, order))]
fn sh_polygon<'py>(py: Python<'py>, vertices: FloatArray<'py>, order: usize) -> PyResult<Bound<'py, PyArray1<f64>>> {
    scene::check_order(order)?;
    let rows = rows3("vertices", &vertices)?;
    if let Some((i, r)) = rows.iter().enumerate().find(|(_, r)| r.iter().any(|x| !x.is_finite())) {
        return Err(value_error(format!("vertex {} ({r:?}): coordinates must be finite", i + 1)));
    }
    if rows.len() < 3 {
        return Err(value_error(format!("vertices: needs at least 3 vertices, got {}", rows.len())));
    }
    let poly = SphericalPolygon::new(&dvec3s(&rows)).map_err(|e| with_context("invalid vertices", e))?;
    let coeffs = py.detach(|| integrate_sh(&poly, order));
    Ok(PyArray1::from_vec(py, coeffs))
}

/// The input vertices `(start, end)` of shard `shard` of `shards` of a scene
/// with `vertices` vertices: whole chunks of `SHARD_CHUNK` vertices, split
/// as evenly as possible — `polylight precompute --shard SHARD/SHARDS`'s
/// range. Shards past the number of chunks are empty.
///
/// Raises `ValueError` unless `0 ≤ shard < shards`.
#[pyfunction]
#[pyo3(signature = (shard, shards, vertices))]
fn shard_range(shard: usize, shards: usize, vertices: usize) -> PyResult<(usize, usize)> {
    scene::check_shard(shard, shards)?;
    let r = polylight_io::bspvt_cache::shard_range(shard, shards, vertices);
    Ok((r.start, r.end))
}

/// Reads an OpenEXR image written by polylight (`polylight render -o`) as an
/// `(height, width, 4)` `float32` array (linear RGB and alpha) — the layout
/// `Scene.render` returns, for comparing the two. Internal (tests).
#[pyfunction]
#[pyo3(name = "_read_exr")]
fn read_exr<'py>(py: Python<'py>, path: PathBuf) -> PyResult<Bound<'py, PyArray3<f32>>> {
    let img = py.detach(|| polylight_io::image::read_exr(&path)).map_err(errors::plain)?;
    Ok(image_array(py, &img))
}

/// polylight: noise-free rendering of polygonal area lights on meshes with
/// measured BRDFs (BSPVT visibility + spherical harmonics). The native part
/// of the `polylight` package.
#[pymodule]
mod _polylight {
    #[pymodule_export]
    use super::brdf::Brdf;
    #[pymodule_export]
    use super::errors::Error;
    #[pymodule_export]
    use super::read_exr;
    #[pymodule_export]
    use super::scene::{FrameStats, Scene};
    #[pymodule_export]
    use super::sh_polygon;
    #[pymodule_export]
    use super::shard_range;

    /// Vertices per chunk of a sharded precomputation: shards are whole
    /// chunks (`shard_range`), so a scene has at most
    /// `ceil(vertices / SHARD_CHUNK)` non-empty shards.
    #[pymodule_export]
    const SHARD_CHUNK: usize = polylight_io::bspvt_cache::POINT_HASH_CHUNK;

    /// Highest supported SH order.
    #[pymodule_export]
    const MAX_ORDER: usize = super::MAX_ORDER;

    use pyo3::prelude::*;

    #[pymodule_init]
    fn init(m: &Bound<'_, PyModule>) -> PyResult<()> {
        m.add("__version__", env!("CARGO_PKG_VERSION"))?;
        // The engine's registered methods, the reference first, with their
        // roles (the stubs' `_Method` literal is checked against them).
        let roles: Vec<(&str, &str)> =
            polylight_engine::Method::ALL.iter().map(|m| (m.name(), method_role(*m))).collect();
        m.add("METHODS", roles)
    }

    /// The role of a method in the package's comparisons: the SH methods'
    /// own, the ratio a baseline (the real-time engines' peer), the hybrid
    /// proposed (ours).
    fn method_role(m: polylight_engine::Method) -> &'static str {
        use polylight_engine::Method;
        match m {
            Method::Reference => "reference",
            Method::Sh(s) => role_name(s.role()),
            Method::Ratio => "baseline",
            Method::Hybrid => "proposed",
        }
    }

    fn role_name(role: polylight_core::methods::Role) -> &'static str {
        match role {
            polylight_core::methods::Role::Proposed => "proposed",
            polylight_core::methods::Role::Baseline => "baseline",
            polylight_core::methods::Role::Floor => "floor",
        }
    }
}
