//! `polylight.Scene`: a live [`Renderer`] with its own thread pool — the
//! same calls, in the same order and with the same messages, as
//! `polylight precompute` and `polylight render` (`crates/polylight-cli`).
//!
//! The renderer sits behind a mutex that is locked only after the GIL is
//! released, so a second Python thread using the same scene waits without
//! holding the GIL (and never deadlocks with it).

use crate::arrays::{FloatArray, dvec3s, image_array, rows_array, rows3, triple};
use crate::errors::{Error, plain, value_error, with_context};
use crate::progress::{self, Bar};
use numpy::{PyArray1, PyArray3};
use polylight_core::mesh::refine::{DEFAULT_THRESHOLD, RefineSettings};
use polylight_core::render::ShadingMode;
use polylight_core::render::film::{FilmSettings, PixelFilter};
use polylight_core::render::reference::{ReferenceSettings, Visibility};
use polylight_core::scene::camera::Camera;
use polylight_core::scene::light::PolygonLight;
use polylight_core::visibility::bspvt::MAX_REFINE_STEPS;
use polylight_core::visibility::precompute::DEFAULT_RESOLUTION;
use polylight_core::visibility::sh_visibility::MAX_SH_VISIBILITY_ORDER;
use polylight_core::visibility::{CandidateMode, PrecomputeSettings, TreeSettings};
use polylight_engine::settings::{UnknownRenderMethod, validate_order};
use polylight_engine::{
    Change, EngineError, FrameStats as EngineFrameStats, Method, Part, RenderSettings, Renderer, RendererOptions,
    SettingsError, VisibilityOutcome, merge_parts,
};
use polylight_io::bspvt_cache::{bspvt_cache_bytes, shard_range};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict, PyList};
use rayon::ThreadPool;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

fn parse_method(s: &str) -> PyResult<Method> {
    s.parse().map_err(|e: UnknownRenderMethod| value_error(e.to_string()))
}

/// `ValueError` unless `1 ≤ order ≤ MAX_ORDER`.
pub fn check_order(order: usize) -> PyResult<()> {
    validate_order(order).map_err(|e| value_error(e.to_string()))
}

/// A settings error as `ValueError`, with the keyword it is about first.
fn settings_error(e: &SettingsError) -> PyErr {
    let keyword = match e {
        SettingsError::Order(_) => return value_error(e.to_string()),
        SettingsError::PixelSamples(_) => "pixel_samples",
        SettingsError::EdgeSamples(_) => "edge_samples",
        SettingsError::Spp(_) => "spp",
        SettingsError::ShadowRays(_) => "shadow_rays",
    };
    value_error(format!("{keyword}: {e}"))
}

/// The precomputation settings of `Scene.precompute`'s arguments (those of
/// `polylight precompute`), with its messages for bad ones.
fn precompute_settings(
    resolution: usize,
    threshold: f64,
    sh_orders: &[usize],
    mode: &str,
    supersampling: usize,
    refine_steps: usize,
) -> PyResult<PrecomputeSettings> {
    if refine_steps > MAX_REFINE_STEPS {
        return Err(value_error(format!(
            "refine_steps: expected 0 ..= {MAX_REFINE_STEPS} bisection steps, got {refine_steps}"
        )));
    }
    if let Some(o) = sh_orders.iter().find(|o| !(1..=MAX_SH_VISIBILITY_ORDER).contains(o)) {
        return Err(value_error(format!(
            "sh_orders: every order must be between 1 and {MAX_SH_VISIBILITY_ORDER}, got {o}"
        )));
    }
    let mode: CandidateMode = mode.parse().map_err(|e| value_error(format!("mode: {e}")))?;
    Ok(PrecomputeSettings {
        resolution,
        supersampling,
        tree: TreeSettings { threshold, refine_steps, ..TreeSettings::default() },
        mode,
        sh_order: sh_orders.iter().copied().max().unwrap_or(0),
    })
}

/// `ValueError` unless `shard < shards` (`polylight precompute --shard K/N`).
pub fn check_shard(shard: usize, shards: usize) -> PyResult<()> {
    if shard < shards {
        Ok(())
    } else {
        Err(value_error(format!("shard {shard} of {shards}: expected 0 ≤ shard < shards")))
    }
}

/// The default cache path of a scene file (`polylight precompute`'s).
fn default_cache_path(scene: &Path) -> PathBuf {
    Renderer::default_cache_path_of(scene)
}

/// Timings and counters of one frame (`Scene.frame`).
#[pyclass(frozen, get_all, module = "polylight")]
#[derive(Debug, Clone, Copy)]
pub struct FrameStats {
    /// Seconds of primary rays (only when the camera or film changed).
    primary_s: f64,
    /// Seconds of the light step of the points not yet in the light cache.
    light_s: f64,
    /// Seconds of the view step of every visible point.
    view_s: f64,
    /// Points the camera sees.
    visible_points: usize,
    /// Points whose light step this frame computed.
    light_points: usize,
    /// Leaf pieces the light was cut into by this frame's light step.
    pieces: u32,
    /// Polygons this frame's light step integrated.
    integrated: u32,
    /// Edges of those polygons.
    edges: u32,
    /// `ratio`, `hybrid`: evaluations (points or pixel groups) that cast
    /// shadow rays.
    ray_evaluations: u64,
    /// `ratio`, `hybrid`: shadow rays this frame cast.
    shadow_rays: u64,
}

impl From<EngineFrameStats> for FrameStats {
    fn from(s: EngineFrameStats) -> Self {
        Self {
            primary_s: s.primary_s,
            light_s: s.light_s,
            view_s: s.view_s,
            visible_points: s.visible_points,
            light_points: s.light_points,
            pieces: s.light.pieces,
            integrated: s.light.integrated,
            edges: s.light.edges,
            ray_evaluations: s.ratio.ray_evaluations,
            shadow_rays: s.ratio.shadow_rays,
        }
    }
}

#[pymethods]
impl FrameStats {
    fn __repr__(&self) -> String {
        format!(
            "FrameStats(primary_s={:.6}, light_s={:.6}, view_s={:.6}, visible_points={}, light_points={}, \
pieces={}, integrated={}, edges={}, ray_evaluations={}, shadow_rays={})",
            self.primary_s,
            self.light_s,
            self.view_s,
            self.visible_points,
            self.light_points,
            self.pieces,
            self.integrated,
            self.edges,
            self.ray_evaluations,
            self.shadow_rays
        )
    }
}

/// A scene file opened for rendering: geometry and BVH, materials, lights,
/// camera, precomputed visibility, BRDF tables and the caches of the live
/// renderer (`polylight_engine::Renderer`).
///
/// Open one with `Scene.load(path)`. Work runs on the scene's own thread
/// pool with the GIL released; results are bit-identical for any number of
/// threads.
#[pyclass(frozen, module = "polylight")]
#[derive(Debug)]
pub struct Scene {
    renderer: Mutex<Renderer>,
    pool: ThreadPool,
    path: PathBuf,
    /// θo bins of the BRDF tables.
    bins: usize,
}

impl Scene {
    /// Runs `f` on the renderer, on the pool, with the GIL released.
    fn with<T: Send>(&self, py: Python<'_>, f: impl FnOnce(&mut Renderer) -> T + Send) -> T {
        progress::run_quick_locked(py, &self.pool, &self.renderer, f)
    }
}

#[pymethods]
impl Scene {
    /// Opens a scene file (strict TOML, `polylight render`'s input): reads
    /// and validates it, loads the meshes and builds the BVH. Nothing is
    /// projected or precomputed yet.
    ///
    /// Frames form their images with `render`'s film (4 samples per pixel,
    /// 64 at silhouettes, creases and material boundaries).
    ///
    /// `threads`: workers of the scene's pool (0 = all cores). `bins`: θo
    /// bins of the BRDF SH tables (`--bins`). `cache_dir`: folder of the
    /// BRDF table caches (default: the scene file's folder).
    ///
    /// Raises `FileNotFoundError` for a missing scene file and
    /// `polylight.Error` with file, line and column for an invalid one.
    #[staticmethod]
    #[pyo3(signature = (path, *, threads = 0, bins = 90, cache_dir = None))]
    fn load(py: Python<'_>, path: PathBuf, threads: usize, bins: usize, cache_dir: Option<PathBuf>) -> PyResult<Self> {
        let pool = crate::pool(threads)?;
        // Frames form images with `render`'s film (edge samples included),
        // so that `image()` after `frame()` is what `render` gives.
        let film =
            FilmSettings { edge_samples: polylight_engine::settings::RENDER_EDGE_SAMPLES, ..FilmSettings::default() };
        let settings = RenderSettings { film, ..RenderSettings::default() };
        let options = RendererOptions { cache_dir, brdf_bins: bins, settings, ..RendererOptions::default() };
        let renderer = progress::run_quick(py, &pool, || Renderer::open(&path, options))
            .map_err(|e| with_context(format!("loading scene {}", path.display()), e))?;
        Ok(Self { renderer: Mutex::new(renderer), pool, path, bins })
    }

    /// The scene file.
    #[getter]
    fn path(&self) -> PathBuf {
        self.path.clone()
    }

    /// Where `precompute` writes and `render` reads the precomputed
    /// visibility by default: the scene file with extension `.bspvt`
    /// (`polylight precompute`'s default).
    #[getter]
    fn cache_path(&self) -> PathBuf {
        default_cache_path(&self.path)
    }

    /// Worker threads of the scene's pool.
    #[getter]
    fn threads(&self) -> usize {
        self.pool.current_num_threads()
    }

    /// Image width in pixels.
    #[getter]
    fn width(&self, py: Python<'_>) -> usize {
        self.with(py, |r| r.scene().camera().width())
    }

    /// Image height in pixels.
    #[getter]
    fn height(&self, py: Python<'_>) -> usize {
        self.with(py, |r| r.scene().camera().height())
    }

    /// Vertices of the input meshes.
    #[getter]
    fn num_vertices(&self, py: Python<'_>) -> usize {
        self.with(py, |r| r.geometry().positions().len())
    }

    /// Triangles of the input meshes.
    #[getter]
    fn num_triangles(&self, py: Python<'_>) -> usize {
        self.with(py, |r| r.geometry().triangles().len())
    }

    /// Shading points: the input vertices, plus those a refinement added.
    /// `radiance()` has one row per shading point.
    #[getter]
    fn num_points(&self, py: Python<'_>) -> usize {
        self.with(py, |r| r.scene().shading().len())
    }

    /// Whether precomputed visibility is loaded (`precompute`, or the first
    /// `render` / `frame` of a method that needs it).
    #[getter]
    fn has_visibility(&self, py: Python<'_>) -> bool {
        self.with(py, |r| r.visibility().is_some())
    }

    /// Where the SH methods evaluate the BRDF in `frame()`: `"vertex"`
    /// (frames' default: at the shading points, interpolated), `"pixel"`
    /// (once per triangle and pixel) or `"sample"` (every pixel sample), as
    /// the CLI's `--shading`. `render` sets it; changing it keeps the light
    /// steps (the next frame is a view step).
    #[getter]
    fn shading(&self, py: Python<'_>) -> &'static str {
        self.with(py, |r| r.shading_mode().name())
    }

    #[setter]
    fn set_shading(&self, py: Python<'_>, mode: &str) -> PyResult<()> {
        let mode: ShadingMode = mode.parse().map_err(|e| value_error(format!("shading: {e}")))?;
        self.with(py, |r| r.set_shading_mode(mode));
        Ok(())
    }

    /// One line per material saying what it is (stand-ins say so).
    #[getter]
    fn material_notes(&self, py: Python<'_>) -> Vec<String> {
        self.with(py, |r| r.material_notes())
    }

    /// One line per light with scene geometry behind it (a light in a
    /// fixture or under a ceiling), naming the mesh: there the visibility
    /// definition matters (`visibility="infinity"` darkens what such a light
    /// lights; `polylight render` and `precompute` print these as notes).
    #[getter]
    fn light_warnings(&self, py: Python<'_>) -> Vec<String> {
        self.with(py, |r| r.light_warnings())
    }

    /// The lights, as a list of dicts with `vertices` (`(k, 3)` array),
    /// `radiance` (RGB tuple) and `two_sided`.
    #[getter]
    fn lights<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let lights: Vec<(Vec<[f64; 3]>, [f64; 3], bool)> = self.with(py, |r| {
            r.scene()
                .lights()
                .iter()
                .map(|l| (l.vertices().iter().map(|v| v.to_array()).collect(), l.radiance(), l.two_sided()))
                .collect()
        });
        let list = PyList::empty(py);
        for (vertices, radiance, two_sided) in lights {
            let d = PyDict::new(py);
            d.set_item("vertices", rows_array(py, vertices))?;
            d.set_item("radiance", (radiance[0], radiance[1], radiance[2]))?;
            d.set_item("two_sided", two_sided)?;
            list.append(d)?;
        }
        Ok(list)
    }

    /// Loads the precomputed visibility from `cache` (default
    /// `cache_path`) if it was made for this scene with these settings, or
    /// computes it — per-vertex cube maps, BSPVTs, SH visibility up to
    /// `max(sh_orders)` (for method `"wang"`), and with `refine` the
    /// refinement of the shading mesh — and writes it there atomically: the
    /// same file and key as `polylight precompute SCENE`, so either reads
    /// the other's.
    ///
    /// `resolution` (R), `threshold` (τ), `mode` (`"image"` or `"exact"`),
    /// `supersampling`, `refine_steps` (boundary refinement of the trees,
    /// 0 … 8 bisection steps; 0 = the paper's cube map alone), `max_vertices`
    /// (default twice the input's) and `refine_threshold` (sr) are
    /// `polylight precompute`'s options (`--refine-steps` …). A
    /// progress bar on a terminal when `progress`; Ctrl-C stops it
    /// (`KeyboardInterrupt`, nothing written).
    ///
    /// Returns a dict: `cached` (the file was used), `seconds` (of the
    /// computation, 0 when cached), `replaced` (why an existing file was
    /// not used, or None), `points` (shading points) and `cache` (the file).
    #[pyo3(text_signature = "(self, resolution=16, threshold=0.001, sh_orders=(), refine=False, progress=True, *, \
mode='image', supersampling=1, refine_steps=2, max_vertices=None, refine_threshold=0.06, cache=None)")]
    #[pyo3(signature = (
        resolution = DEFAULT_RESOLUTION,
        threshold = TreeSettings::default().threshold,
        sh_orders = Vec::new(),
        refine = false,
        progress = true,
        *,
        mode = "image",
        supersampling = 1,
        refine_steps = TreeSettings::default().refine_steps,
        max_vertices = None,
        refine_threshold = DEFAULT_THRESHOLD,
        cache = None,
    ))]
    fn precompute<'py>(
        &self,
        py: Python<'py>,
        resolution: usize,
        threshold: f64,
        sh_orders: Vec<usize>,
        refine: bool,
        progress: bool,
        mode: &str,
        supersampling: usize,
        refine_steps: usize,
        max_vertices: Option<usize>,
        refine_threshold: f64,
        cache: Option<PathBuf>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let settings = precompute_settings(resolution, threshold, &sh_orders, mode, supersampling, refine_steps)?;
        let checked = RefineSettings { threshold: refine_threshold, ..RefineSettings::with_budget(0) };
        checked.validate().map_err(|e| value_error(format!("refine_threshold: {e}")))?;
        let path = cache.unwrap_or_else(|| default_cache_path(&self.path));
        let (nv, budget) = self.with(py, |r| (r.geometry().positions().len(), r.default_refine_budget()));
        let refine = refine.then(|| RefineSettings {
            max_points: max_vertices.unwrap_or(budget),
            threshold: refine_threshold,
            ..RefineSettings::with_budget(0)
        });
        let bar = Bar::new("vertices", nv as u64, progress);
        let (outcome, points) = progress::run_locked(py, &self.pool, &bar, &self.renderer, |r| {
            let outcome = r.ensure_visibility(&path, &settings, refine, &bar)?;
            Ok::<_, EngineError>((outcome, r.scene().shading().len()))
        })?
        .map_err(|e| with_context("precomputing visibility", e))?;
        drop(bar);
        let d = PyDict::new(py);
        let (cached, seconds, replaced) = match outcome {
            VisibilityOutcome::Cached => (true, 0.0, None),
            VisibilityOutcome::Computed { seconds, replaced } => (false, seconds, replaced),
        };
        d.set_item("cached", cached)?;
        d.set_item("seconds", seconds)?;
        d.set_item("replaced", replaced)?;
        d.set_item("points", points)?;
        d.set_item("cache", path)?;
        Ok(d)
    }

    /// Precomputes the visibility of shard `shard` of `shards` of the input
    /// vertices — a contiguous range of whole chunks of `SHARD_CHUNK`
    /// vertices (`shard_range`) — and returns the part's cache file as
    /// `bytes`: exactly the file `polylight precompute SCENE --shard
    /// SHARD/SHARDS` writes. Join the parts with `merge_shards`.
    ///
    /// The settings are `precompute`'s (no refinement: it runs after
    /// merging). A progress bar on a terminal when `progress`; Ctrl-C
    /// stops it (`KeyboardInterrupt`).
    #[pyo3(text_signature = "(self, shard, shards, resolution=16, threshold=0.001, sh_orders=(), progress=False, *, \
mode='image', supersampling=1, refine_steps=2)")]
    #[pyo3(signature = (
        shard,
        shards,
        resolution = DEFAULT_RESOLUTION,
        threshold = TreeSettings::default().threshold,
        sh_orders = Vec::new(),
        progress = false,
        *,
        mode = "image",
        supersampling = 1,
        refine_steps = TreeSettings::default().refine_steps,
    ))]
    fn precompute_shard<'py>(
        &self,
        py: Python<'py>,
        shard: usize,
        shards: usize,
        resolution: usize,
        threshold: f64,
        sh_orders: Vec<usize>,
        progress: bool,
        mode: &str,
        supersampling: usize,
        refine_steps: usize,
    ) -> PyResult<Bound<'py, PyBytes>> {
        check_shard(shard, shards)?;
        let settings = precompute_settings(resolution, threshold, &sh_orders, mode, supersampling, refine_steps)?;
        let bar = Bar::new("vertices", 0, progress);
        let bytes = progress::run_locked(py, &self.pool, &bar, &self.renderer, |r| {
            let (pre, key) = r.precompute_shard(&settings, shard, shards, &bar)?;
            Ok::<_, EngineError>(bspvt_cache_bytes(&pre, &key, None, &[]))
        })?
        .map_err(|e| with_context("precomputing visibility", e))?;
        drop(bar);
        Ok(PyBytes::new(py, &bytes))
    }

    /// Joins the parts of a sharded precomputation into the cache of the
    /// whole scene, writes it atomically to `cache` (default `cache_path`)
    /// and uses it: the same bytes as `precompute` with these settings (and
    /// as `polylight precompute --merge PARTS -o CACHE`).
    ///
    /// `parts`: the parts in any order, each the `bytes` of
    /// `precompute_shard` or the path of a file of `polylight precompute
    /// --shard`. Raises `polylight.Error`, writing nothing, unless the parts
    /// are of one shard plan that covers every vertex once, and were made
    /// for this scene's geometry and vertices with these settings (the
    /// message says which differs).
    ///
    /// Returns a dict: `parts` (how many), `points` (shading points) and
    /// `cache` (the file).
    #[pyo3(text_signature = "(self, parts, resolution=16, threshold=0.001, sh_orders=(), *, mode='image', \
supersampling=1, refine_steps=2, cache=None)")]
    #[pyo3(signature = (
        parts,
        resolution = DEFAULT_RESOLUTION,
        threshold = TreeSettings::default().threshold,
        sh_orders = Vec::new(),
        *,
        mode = "image",
        supersampling = 1,
        refine_steps = TreeSettings::default().refine_steps,
        cache = None,
    ))]
    fn merge_shards<'py>(
        &self,
        py: Python<'py>,
        parts: Vec<Bound<'py, PyAny>>,
        resolution: usize,
        threshold: f64,
        sh_orders: Vec<usize>,
        mode: &str,
        supersampling: usize,
        refine_steps: usize,
        cache: Option<PathBuf>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let settings = precompute_settings(resolution, threshold, &sh_orders, mode, supersampling, refine_steps)?;
        let parts = parts
            .iter()
            .enumerate()
            .map(|(i, p)| match p.cast::<PyBytes>() {
                Ok(b) => Ok(Part::Bytes { name: format!("parts[{i}]"), bytes: b.as_bytes().to_vec() }),
                Err(_) => p.extract::<PathBuf>().map(Part::File).map_err(|_| {
                    value_error(format!(
                        "parts[{i}]: expected bytes (precompute_shard) or a path, got {}",
                        type_name(p)
                    ))
                }),
            })
            .collect::<PyResult<Vec<Part>>>()?;
        let count = parts.len();
        let path = cache.unwrap_or_else(|| default_cache_path(&self.path));
        let points = self.with(py, |r| {
            r.install_merged(merge_parts(parts)?, &settings, &path)?;
            Ok::<_, EngineError>(r.scene().shading().len())
        });
        let points = points.map_err(|e| match &e {
            EngineError::Write(_) => with_context(format!("writing {}", path.display()), e),
            _ => plain(e),
        })?;
        let d = PyDict::new(py);
        d.set_item("parts", count)?;
        d.set_item("points", points)?;
        d.set_item("cache", path)?;
        Ok(d)
    }

    /// The key (JSON) that the cache of shard `shard` of `shards` of this
    /// scene with these settings records: the settings, the algorithms'
    /// versions, a hash of the occluding geometry, the points covered and a
    /// hash per chunk of their ray origins and normals — everything the
    /// part's bytes depend on. `shards=1`: the whole scene's cache.
    #[pyo3(
        text_signature = "(self, shard=0, shards=1, resolution=16, threshold=0.001, sh_orders=(), *, mode='image', \
supersampling=1, refine_steps=2)"
    )]
    #[pyo3(signature = (
        shard = 0,
        shards = 1,
        resolution = DEFAULT_RESOLUTION,
        threshold = TreeSettings::default().threshold,
        sh_orders = Vec::new(),
        *,
        mode = "image",
        supersampling = 1,
        refine_steps = TreeSettings::default().refine_steps,
    ))]
    fn visibility_key(
        &self,
        py: Python<'_>,
        shard: usize,
        shards: usize,
        resolution: usize,
        threshold: f64,
        sh_orders: Vec<usize>,
        mode: &str,
        supersampling: usize,
        refine_steps: usize,
    ) -> PyResult<String> {
        check_shard(shard, shards)?;
        let settings = precompute_settings(resolution, threshold, &sh_orders, mode, supersampling, refine_steps)?;
        let key = self.with(py, |r| {
            let range = shard_range(shard, shards, r.geometry().positions().len());
            r.visibility_key(settings, None, range)
        });
        serde_json::to_string(&key).map_err(|e| with_context("serialising the key", e))
    }

    /// Renders an image as `polylight render SCENE --method METHOD` does
    /// and returns it as an `(height, width, 4)` `float32` array: linear
    /// RGB and alpha (the filter-weighted coverage), row 0 at the top —
    /// the pixels of the CLI's EXR.
    ///
    /// * `method="reference"`: the Monte Carlo ground truth with `spp`
    ///   samples per pixel (a perfect square), `seed`, and with `per_vertex`
    ///   shaded at the shading points and interpolated (the points of the
    ///   loaded visibility's shading mesh, or of `cache` if given).
    /// * `"bspvt"`, `"wang"`, `"unshadowed"`: the SH methods at `order`
    ///   (bands 0 … order−1) through one frame (`frame`, then `image`).
    ///   `bspvt` and `wang` need precomputed visibility: the one loaded by
    ///   `precompute`, else the file `cache` (default `cache_path`).
    /// * `"ratio"`: the unshadowed SH shading times a stochastic shadow
    ///   ratio of `shadow_rays` rays per light and evaluation (Heitz et al.
    ///   2018), seeded by `seed`; no precomputation. `"hybrid"`: `bspvt`
    ///   where a triangle's trees agree about the visible light; where they
    ///   do not, corrected by the rays with the trees as control variate
    ///   (needs the visibility, as `bspvt`).
    ///
    /// `visibility` is every method's: `"light"` (physical: only geometry
    /// between a point and the light blocks it) or `"infinity"` (the
    /// paper's rays to infinity).
    ///
    /// `pixel_filter` (`"box"`, `"gaussian"` or `"point"`) and
    /// `pixel_samples` (a perfect square; default 4, 1 with `"point"`) and
    /// `edge_samples` (of a pixel at a silhouette, crease or material
    /// boundary: 0 or a perfect square; default 64, the CLI's, 0 with
    /// `"point"`) set
    /// the film; `shading` (`"pixel"`, `"vertex"` or `"sample"`, as the
    /// CLI's `--shading`) where the SH methods evaluate the BRDF. Both stay
    /// set for later frames. `brdf_window=True` is the CLI's
    /// `--brdf-window` (the non-negative window of the BRDF tables: no dark
    /// contours at low order, blurred glossy lobes; off by default). A
    /// progress bar on a terminal when `progress`.
    #[pyo3(signature = (
        method,
        order = 4,
        spp = 1024,
        pixel_filter = "box",
        pixel_samples = None,
        *,
        edge_samples = None,
        shading = "pixel",
        seed = 0,
        visibility = "light",
        per_vertex = false,
        brdf_window = false,
        shadow_rays = 4, // polylight_engine::settings::DEFAULT_SHADOW_RAYS (a literal: the text signature shows it)
        cache = None,
        progress = true,
    ))]
    fn render<'py>(
        &self,
        py: Python<'py>,
        method: &str,
        order: usize,
        spp: u32,
        pixel_filter: &str,
        pixel_samples: Option<u32>,
        edge_samples: Option<u32>,
        shading: &str,
        seed: u64,
        visibility: &str,
        per_vertex: bool,
        brdf_window: bool,
        shadow_rays: u32,
        cache: Option<PathBuf>,
        progress: bool,
    ) -> PyResult<Bound<'py, PyArray3<f32>>> {
        let method = parse_method(method)?;
        let filter: PixelFilter = pixel_filter.parse().map_err(|e| value_error(format!("pixel_filter: {e}")))?;
        let default_samples = if filter == PixelFilter::Point { 1 } else { 4 };
        let visibility: Visibility = visibility.parse().map_err(|e| value_error(format!("visibility: {e}")))?;
        let settings = RenderSettings {
            method,
            order,
            shading: shading.parse().map_err(|e| value_error(format!("shading: {e}")))?,
            film: FilmSettings {
                filter,
                samples: pixel_samples.unwrap_or(default_samples),
                seed: 0,
                edge_samples: edge_samples.unwrap_or(if filter == PixelFilter::Point {
                    0
                } else {
                    polylight_engine::settings::RENDER_EDGE_SAMPLES
                }),
            },
            reference: ReferenceSettings { spp, seed, visibility },
            per_vertex,
            brdf_window,
            shadow_rays,
        };
        settings.validate().map_err(|e| settings_error(&e))?;
        let change = Change::from(settings);
        let missing = self.with(py, |r| {
            // Loaded first: a failure changes nothing.
            r.load_visibility_for(&settings, cache.as_deref())?;
            r.apply(change)?;
            let loaded = r.brdf_tables().is_some_and(|t| t.iter().all(|t| t.order() >= order));
            let sh = method != Method::Reference;
            Ok::<_, EngineError>((sh && !loaded).then(|| (self.bins * r.scene().materials().len()) as u64))
        });
        if let Some(bins_total) = missing.map_err(plain)? {
            // Projected (or read from their cache files) once per order.
            let bar = Bar::new("BRDF projection", bins_total, progress);
            progress::run_locked(py, &self.pool, &bar, &self.renderer, |r| r.ensure_brdf_tables(order, &bar))?
                .map_err(plain)?;
        }
        let bar = Bar::deferred(progress);
        let frame = progress::run_locked(py, &self.pool, &bar, &self.renderer, |r| {
            let frame = r.render(&bar);
            r.take_table_notes();
            frame
        })?
        .map_err(plain)?;
        drop(bar);
        Ok(image_array(py, &frame.image))
    }

    /// Renders a frame of method `method` (`"bspvt"`, `"wang"`,
    /// `"unshadowed"`, `"ratio"` or `"hybrid"`, with the shadow rays of the
    /// last `render`) at `order` with the current lights, camera and film:
    /// primary hits (if the camera or film changed), BRDF tables (if
    /// missing), the light step of the visible points not in the light
    /// cache (all of them after a light move; none after a radiance-only
    /// change or a camera move that reveals nothing new), and the view step
    /// of every visible point. Read the result with `image()` or
    /// `radiance()`.
    ///
    /// `bspvt` and `wang` need precomputed visibility (`precompute`, or the
    /// file at `cache_path`, loaded on first use). Returns the frame's
    /// timings and counters.
    #[pyo3(signature = (method, order = 4))]
    fn frame(&self, py: Python<'_>, method: &str, order: usize) -> PyResult<FrameStats> {
        let m = parse_method(method)?;
        if m == Method::Reference {
            return Err(value_error(
                "frame() runs the SH methods (bspvt, wang, unshadowed, ratio, hybrid); use render(\"reference\") for the reference",
            ));
        }
        check_order(order)?;
        let stats = self.with(py, |r| {
            let change = Change { method: Some(m), order: Some(order), ..Change::default() };
            r.load_visibility_for(&r.settings().changed_by(&change), None)?;
            r.apply(change)?;
            let stats = r.frame();
            r.take_table_notes();
            stats
        });
        Ok(stats.map_err(plain)?.into())
    }

    /// The image of the last frame as an `(height, width, 4)` `float32`
    /// array (linear RGB and alpha): with `shading = "vertex"` the per-point
    /// radiance interpolated over the triangles each pixel's samples hit,
    /// otherwise the image shaded per pixel.
    ///
    /// Raises `polylight.Error` when no frame was rendered since the camera
    /// or film changed.
    fn image<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray3<f32>>> {
        let img = self.with(py, |r| r.has_frame().then(|| r.image()));
        let img = img.ok_or_else(|| {
            Error::new_err("no frame since the camera or film changed: call frame() (or render()) first")
        })?;
        Ok(image_array(py, &img))
    }

    /// The radiance towards the eye of every shading point in the last
    /// frame, `(num_points, 3)` `float32` (rows of points the camera does
    /// not see are stale). Only vertex-shaded frames shade points: raises
    /// `polylight.Error` after a frame with `shading` `"pixel"` or
    /// `"sample"`, or before the first frame.
    fn radiance<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, numpy::PyArray2<f32>>> {
        let rows = self.with(py, |r| r.radiance().map(<[[f32; 3]]>::to_vec));
        let rows = rows.ok_or_else(|| {
            Error::new_err(
                "radiance() holds the per-point radiance of the last frame when it was vertex shaded; there is none \
(the last frame was shaded per pixel, or the camera or film changed since): set shading = \"vertex\" and call frame()",
            )
        })?;
        Ok(rows_array(py, rows))
    }

    /// The shading points the current camera sees, in increasing order
    /// (`uint32`); traces the primary hits if needed.
    fn visible_points<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<u32>>> {
        let v = self.with(py, |r| r.visible_points().map(<[u32]>::to_vec)).map_err(plain)?;
        Ok(PyArray1::from_vec(py, v))
    }

    /// Replaces light `index` by the planar convex polygon `vertices`
    /// (`(k, 3)`, in order; one-sided lights emit towards
    /// `(v1 − v0) × (v2 − v0)`) with constant RGB `radiance`. A change of
    /// polygon recomputes the light step at the next frame; a change of
    /// radiance only the view step.
    #[pyo3(signature = (index, vertices, radiance, two_sided = false))]
    fn set_light(
        &self,
        py: Python<'_>,
        index: usize,
        vertices: FloatArray<'_>,
        radiance: FloatArray<'_>,
        two_sided: bool,
    ) -> PyResult<()> {
        let vertices = dvec3s(&rows3("vertices", &vertices)?);
        let radiance = triple("radiance", &radiance)?;
        let light =
            PolygonLight::new(vertices, radiance, two_sided).map_err(|e| value_error(format!("light {index}: {e}")))?;
        self.with(py, |r| {
            let mut lights = r.scene().lights().to_vec();
            let count = lights.len();
            let slot = lights
                .get_mut(index)
                .ok_or_else(|| value_error(format!("light index {index} is out of range ({count} lights)")))?;
            *slot = light;
            r.set_lights(lights).map(|_| ()).map_err(plain)
        })
    }

    /// Replaces the camera: at `eye`, looking at `target`, `up` roughly
    /// upwards, vertical field of view `fov_y` degrees, and `width` ×
    /// `height` pixels (default: the current size). The next frame traces
    /// new primary hits and runs the light step only of newly seen points.
    #[pyo3(signature = (eye, target, up, fov_y, width = None, height = None))]
    fn set_camera(
        &self,
        py: Python<'_>,
        eye: FloatArray<'_>,
        target: FloatArray<'_>,
        up: FloatArray<'_>,
        fov_y: f64,
        width: Option<usize>,
        height: Option<usize>,
    ) -> PyResult<()> {
        let [eye, target, up] = [("eye", eye), ("target", target), ("up", up)]
            .map(|(name, a)| triple(name, &a).map(glam::DVec3::from_array));
        let (eye, target, up) = (eye?, target?, up?);
        self.with(py, |r| {
            let c = r.scene().camera();
            let (w, h) = (width.unwrap_or(c.width()), height.unwrap_or(c.height()));
            let camera =
                Camera::look_at(eye, target, up, fov_y, w, h).map_err(|e| value_error(format!("camera: {e}")))?;
            r.set_camera(camera);
            Ok(())
        })
    }

    fn __repr__(&self, py: Python<'_>) -> String {
        let (np, w, h) =
            self.with(py, |r| (r.scene().shading().len(), r.scene().camera().width(), r.scene().camera().height()));
        format!("<polylight.Scene {} ({np} points, {w}×{h}, {} threads)>", self.path.display(), self.threads())
    }
}

/// The Python type name of `obj`, for messages.
fn type_name(obj: &Bound<'_, PyAny>) -> String {
    obj.get_type().name().map_or_else(|_| "?".to_string(), |n| n.to_string())
}
