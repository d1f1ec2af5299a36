//! Rust errors as Python exceptions, with the CLI's messages.
//!
//! The CLI wraps engine errors in `anyhow` context ("loading scene X") and
//! prints the chain joined by `": "` (`{:#}`); the bindings build the same
//! context and message, then choose the exception class:
//!
//! * `FileNotFoundError` — a file that does not exist (scene, MERL file,
//!   image, precomputed visibility);
//! * `ValueError` — a bad argument: shapes, names, ranges, settings the
//!   engine refuses (film samples, spp, lights, camera, polygon, orders);
//! * [`Error`] (`polylight.Error`) — everything else (a malformed file, a
//!   stale cache, missing precomputation, I/O failures).

use polylight_core::render::RenderError;
use polylight_core::render::film::FilmError;
use polylight_core::render::reference::ReferenceError;
use polylight_core::scene::camera::CameraError;
use polylight_core::scene::light::LightError;
use polylight_core::visibility::precompute::PrecomputeError;
use polylight_engine::EngineError;
use polylight_io::bspvt_cache::BspvtCacheError;
use polylight_io::cache::CacheError;
use polylight_io::image::ImageError;
use polylight_io::merl::MerlError;
use polylight_io::scene_desc::SceneFileError;
use polylight_math::sphere::PolygonError;
use pyo3::exceptions::{PyException, PyFileNotFoundError, PyValueError};
use pyo3::{PyErr, create_exception};

create_exception!(
    polylight,
    Error,
    PyException,
    "polylight's error for everything that is not a bad argument (`ValueError`) or a missing file \
(`FileNotFoundError`): malformed or stale files, missing precomputation, failed writes. The message \
is the one the `polylight` command-line tool prints."
);

/// Which Python exception class an error becomes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    NotFound,
    Value,
    Other,
}

fn io_kind(e: &std::io::Error) -> Kind {
    if e.kind() == std::io::ErrorKind::NotFound { Kind::NotFound } else { Kind::Other }
}

/// The class of one error of the chain, if it decides.
fn kind_of(e: &(dyn std::error::Error + 'static)) -> Option<Kind> {
    if let Some(e) = e.downcast_ref::<EngineError>() {
        return match e {
            EngineError::NoVisibilityCache { .. } => Some(Kind::NotFound),
            EngineError::LoadVisibility { source, .. } | EngineError::LoadShadingMesh { source, .. } => {
                kind_of(source.as_ref())
            }
            EngineError::ReadPart { source, .. } => kind_of(source.as_ref()),
            EngineError::SceneFile(SceneFileError::Io { source, .. })
            | EngineError::Image(ImageError::Io { source, .. })
            | EngineError::Io { source, .. } => Some(io_kind(source)),
            EngineError::Film(_)
            | EngineError::RenderSettings(_)
            | EngineError::Refine(_)
            | EngineError::Reference(_)
            | EngineError::Settings(_)
            | EngineError::Render(RenderError::Order(_))
            | EngineError::Precompute(PrecomputeError::BadSetting { .. }) => Some(Kind::Value),
            _ => None,
        };
    }
    if let Some(CacheError::Io { source, .. }) = e.downcast_ref::<CacheError>() {
        return Some(io_kind(source));
    }
    if let Some(BspvtCacheError::Cache(CacheError::Io { source, .. })) = e.downcast_ref::<BspvtCacheError>() {
        return Some(io_kind(source));
    }
    if let Some(SceneFileError::Io { source, .. }) = e.downcast_ref::<SceneFileError>() {
        return Some(io_kind(source));
    }
    if let Some(MerlError::Io { source, .. }) = e.downcast_ref::<MerlError>() {
        return Some(io_kind(source));
    }
    if let Some(ImageError::Io { source, .. }) = e.downcast_ref::<ImageError>() {
        return Some(io_kind(source));
    }
    let value = e.is::<FilmError>()
        || e.is::<ReferenceError>()
        || e.is::<LightError>()
        || e.is::<CameraError>()
        || e.is::<PolygonError>()
        || e.is::<polylight_core::brdf::sh_projection::ProjectionError>();
    value.then_some(Kind::Value)
}

/// The Python exception of `err`: its class from the first error of the
/// chain that decides, its message the CLI's (`{:#}`).
#[must_use]
pub fn to_py(err: &anyhow::Error) -> PyErr {
    let kind = err.chain().find_map(kind_of).unwrap_or(Kind::Other);
    let msg = format!("{err:#}");
    match kind {
        Kind::NotFound => PyFileNotFoundError::new_err(msg),
        Kind::Value => PyValueError::new_err(msg),
        Kind::Other => Error::new_err(msg),
    }
}

/// `err` with the CLI's context line, as a Python exception.
pub fn with_context<E>(context: impl std::fmt::Display, err: E) -> PyErr
where
    E: std::error::Error + Send + Sync + 'static,
{
    to_py(&anyhow::Error::new(err).context(context.to_string()))
}

/// `err` without context, as a Python exception.
pub fn plain<E>(err: E) -> PyErr
where
    E: std::error::Error + Send + Sync + 'static,
{
    to_py(&anyhow::Error::new(err))
}

/// A `ValueError` with `msg`.
pub fn value_error(msg: impl Into<String>) -> PyErr {
    PyValueError::new_err(msg.into())
}
