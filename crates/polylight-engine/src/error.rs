//! The engine's one error type: every failure below it, with what the user
//! should do about it.

use polylight_core::methods::ShMethod;
use polylight_core::metrics::MetricsError;
use polylight_core::render::RenderError;
use polylight_core::render::reference::ReferenceError;
use polylight_core::scene::SceneError;
use polylight_core::visibility::precompute::PrecomputeError;
use polylight_io::atomic::AtomicWriteError;
use polylight_io::brdf_cache::BrdfCacheError;
use polylight_io::bspvt_cache::BspvtCacheError;
use polylight_io::cache::CacheError;
use polylight_io::image::ImageError;
use polylight_io::image_cache::ImageCacheError;
use polylight_io::scene_desc::SceneFileError;
use std::path::PathBuf;

/// Why the engine cannot do what was asked.
#[derive(Debug, thiserror::Error)]
pub enum EngineError {
    /// The scene file cannot be loaded.
    #[error(transparent)]
    SceneFile(#[from] SceneFileError),
    /// A scene change was refused.
    #[error(transparent)]
    Scene(#[from] SceneError),
    /// A frame cannot be rendered.
    #[error(transparent)]
    Render(#[from] RenderError),
    /// A BRDF table cannot be loaded or projected.
    #[error("BRDF table of material `{material}`: {source}")]
    Brdf {
        /// The material's name.
        material: String,
        /// The cause.
        #[source]
        source: BrdfCacheError,
    },
    /// A material description cannot be built.
    #[error("material `{material}`: {reason}")]
    Material {
        /// The material's name.
        material: String,
        /// What is wrong.
        reason: String,
    },
    /// No material of that name or index.
    #[error("no material `{0}` in the scene")]
    NoSuchMaterial(String),
    /// The method needs precomputed visibility that is not loaded.
    #[error(
        "method `{method}` needs precomputed visibility; run `polylight precompute` first (precomputation never runs inside a frame)"
    )]
    NoVisibility {
        /// The method.
        method: ShMethod,
    },
    /// The loaded visibility has no SH visibility of the order asked.
    #[error(
        "method `wang` at order {order} needs SH visibility of that order, the precomputation has {have}; rerun `polylight precompute` with `--sh-orders {order}`"
    )]
    NoShVisibility {
        /// The render order.
        order: usize,
        /// The stored order (0 = none).
        have: usize,
    },
    /// A visibility cache file cannot be used.
    #[error(transparent)]
    VisibilityCache(#[from] BspvtCacheError),
    /// The visibility cache is missing.
    #[error("no precomputed visibility at {path}; run `polylight precompute {scene}` first")]
    NoVisibilityCache {
        /// The expected cache file.
        path: PathBuf,
        /// The scene file.
        scene: PathBuf,
    },
    /// The precomputation failed or was cancelled.
    #[error(transparent)]
    Precompute(#[from] PrecomputeError),
    /// The Monte Carlo reference cannot run.
    #[error(transparent)]
    Reference(#[from] ReferenceError),
    /// An image cannot be compared.
    #[error(transparent)]
    Metrics(#[from] MetricsError),
    /// An image file cannot be read or written.
    #[error(transparent)]
    Image(#[from] ImageError),
    /// A cached image cannot be used.
    #[error(transparent)]
    ImageCache(#[from] ImageCacheError),
    /// A cache container problem.
    #[error(transparent)]
    Cache(#[from] CacheError),
    /// An output cannot be written.
    #[error(transparent)]
    Write(#[from] AtomicWriteError),
    /// A file or folder cannot be read or created.
    #[error("{path}: {source}")]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// Invalid film settings.
    #[error(transparent)]
    Film(#[from] polylight_core::render::film::FilmError),
    /// Invalid settings of an engine operation.
    #[error("{0}")]
    Settings(String),
    /// Invalid refinement settings.
    #[error(transparent)]
    Refine(#[from] polylight_core::mesh::refine::RefineError),
    /// Invalid render settings, naming the field.
    #[error(transparent)]
    RenderSettings(#[from] crate::settings::SettingsError),
    /// [`crate::Renderer::frame`] was asked for the reference, which is not
    /// incremental.
    #[error("the reference has no incremental frames; render it with `Renderer::render`")]
    NotIncremental,
    /// A part of a sharded precomputation cannot be read.
    #[error("reading {}{}", if *file { "part " } else { "" }, name.display())]
    ReadPart {
        /// The part file (or the name of its bytes).
        name: PathBuf,
        /// Whether it is a file (else bytes).
        file: bool,
        /// Why.
        #[source]
        source: Box<BspvtCacheError>,
    },
    /// The parts of a sharded precomputation do not fit together, or not
    /// this scene.
    #[error("merging: {0}")]
    Merge(String),
    /// The shading mesh of a per-vertex reference cannot be loaded.
    #[error("loading the shading mesh of {}", path.display())]
    LoadShadingMesh {
        /// The cache file.
        path: PathBuf,
        /// Why.
        #[source]
        source: Box<EngineError>,
    },
    /// The visibility a method needs cannot be loaded.
    #[error("loading precomputed visibility {} (rerun `polylight precompute {}`)", path.display(), scene.display())]
    LoadVisibility {
        /// The cache file.
        path: PathBuf,
        /// The scene file.
        scene: PathBuf,
        /// Why.
        #[source]
        source: Box<EngineError>,
    },
}
