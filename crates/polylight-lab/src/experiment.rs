//! The paper's experiment (paper §4, Fig. 2 and Table 1) as a library: the
//! proposed BSPVT method and the Wang et al. baseline at several SH orders
//! against a Monte Carlo reference, with the frame times of every method.
//!
//! [`prepare`] builds the effective scene (the scene file with overrides,
//! written next to the results), precomputes or loads the visibility and the
//! BRDF tables, and traces the primary hits; [`time_frames`] times frames of
//! several methods interleaved (B W U B W U …, so a change of load on a
//! shared machine hits all alike and ratios stay fair); [`run`] does the
//! whole experiment and returns typed [`PaperResults`] (written as
//! `results.json`), and [`report`] turns them into `report.md` and figures.

pub mod report;

use crate::LabError;
use crate::diagnostics::{DiagnosticsError, VertexDiagnostics, VertexErrorStats, error_image, error_magnitude};
use polylight_core::mesh::ShadingMesh;
use polylight_core::mesh::refine::RefineSettings;
use polylight_core::methods::ShMethod;
use polylight_core::methods::sh::LightStepStats;
use polylight_core::metrics::compare;
use polylight_core::progress::Progress;
use polylight_core::render::ShadingMode;
use polylight_core::render::film::{FilmSettings, Image};
use polylight_core::render::reference::{REFERENCE_VERSION, ReferenceSettings};
use polylight_core::tonemap::ToneMap;
use polylight_core::visibility::PrecomputeSettings;
use polylight_core::visibility::sh_visibility::MAX_SH_VISIBILITY_ORDER;
use polylight_engine::{
    Change, EngineError, FrameStats, Method, RenderSettings, Renderer, RendererOptions, VisibilityOutcome,
};
use polylight_io::atomic::write_bytes_atomic;
use polylight_io::cache::{InputHasher, hex};
use polylight_io::image::{write_exr, write_png, write_rgb8_png};
use polylight_io::image_cache::{
    VertexValues, read_image_cache, read_vertex_values_cache, write_image_cache, write_vertex_values_cache,
};
use polylight_io::scene_desc::{MaterialDesc, SceneDesc, read_scene_desc};
use polylight_plot::figure::{FigureStyle, Panel, compose};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

/// The paper's own numbers (paper §4): RMSE at n = 4.
pub const PAPER_RMSE: PaperRmse = PaperRmse { proposed: 1.676e-2, wang: 1.894e-2 };

/// The paper's Table 1: per order, the proposed and the Wang et al. frame
/// times as printed.
pub const PAPER_TABLE1: [(usize, &str, &str); 3] =
    [(4, "1.4–2.0 s", "400–500 ms"), (8, "4.6–5.2 s", "4.5–5.1 s"), (16, "18 s", "92 s")];

/// Samples per vertex of the per-vertex reference, per sample per pixel of
/// the per-pixel one (vertices are far fewer than pixels).
pub const PER_VERTEX_SPP_FACTOR: u32 = 4;

/// How to report progress and messages (the CLI draws bars on a terminal).
pub trait Reporter: Sync {
    /// A progress sink for a phase of `total` units.
    fn progress(&self, what: &str, total: u64) -> Box<dyn Progress + '_>;
    /// A line for the user.
    fn note(&self, line: &str);
}

/// Reports nothing.
#[derive(Debug, Clone, Copy, Default)]
pub struct Silent;

impl Reporter for Silent {
    fn progress(&self, _what: &str, _total: u64) -> Box<dyn Progress + '_> {
        Box::new(polylight_core::progress::NoProgress)
    }
    fn note(&self, _line: &str) {}
}

/// The experiment's inputs.
#[derive(Debug, Clone, PartialEq)]
pub struct PaperSettings {
    /// The scene file.
    pub scene: PathBuf,
    /// A MERL file replacing the material of the scene's first mesh.
    pub brdf: Option<PathBuf>,
    /// A mesh file replacing the scene's first mesh.
    pub mesh: Option<PathBuf>,
    /// SH orders to compare (each in `1 ..= MAX_SH_VISIBILITY_ORDER`).
    pub orders: Vec<usize>,
    /// Samples per pixel of the reference (a perfect square).
    pub spp: u32,
    /// Timed frames per method and order (the median is reported).
    pub frames: usize,
    /// The visibility precomputation (its `sh_order` is set to the highest
    /// order compared).
    pub visibility: PrecomputeSettings,
    /// Pixel filter and samples per pixel: the methods' image formation uses
    /// both, the reference its filter (its samples are its positions).
    pub film: FilmSettings,
    /// Also refine the shading mesh (`polylight_core::mesh::refine`) and run every
    /// method on the refined mesh too. `max_points = 0` means the input's
    /// points plus as many as the camera sees (at most twice the shaded
    /// points).
    pub refine: Option<RefineSettings>,
    /// With `refine`: also subdivide uniformly to the refined point count and
    /// run every method on that mesh (the comparison at equal points).
    pub uniform: bool,
    /// Shading modes to run every method in (vertex: the paper; pixel: the
    /// BRDF side per pixel and triangle; sample: per pixel sample). The
    /// light step is shared.
    pub shadings: Vec<ShadingMode>,
    /// Zoomed crop of the figure `[x, y, w, h]` (default: under the claws).
    pub crop: Option<[usize; 4]>,
    /// Shadow rays of the `ratio` column (Heitz et al. 2018, the peer of
    /// real-time engines); 0: no ratio column.
    pub shadow_rays: u32,
    /// Output folder.
    pub out: PathBuf,
    /// The command line, for the report.
    pub command: String,
}

impl PaperSettings {
    /// Checks the settings.
    ///
    /// # Errors
    /// No orders, an order outside `1 ..= MAX_SH_VISIBILITY_ORDER`, zero frames.
    pub fn validate(&self) -> Result<(), EngineError> {
        if self.orders.is_empty() {
            return Err(EngineError::Settings("at least one SH order is needed".into()));
        }
        if let Some(n) = self.orders.iter().find(|n| !(1..=MAX_SH_VISIBILITY_ORDER).contains(n)) {
            return Err(EngineError::Settings(format!(
                "order {n} is outside 1..={MAX_SH_VISIBILITY_ORDER} (the baseline's SH visibility is stored up to {MAX_SH_VISIBILITY_ORDER})"
            )));
        }
        if self.frames == 0 {
            return Err(EngineError::Settings("at least one timed frame is needed".into()));
        }
        if self.shadings.is_empty() {
            return Err(EngineError::Settings("at least one shading mode is needed".into()));
        }
        polylight_core::render::reference::strata(self.spp)?;
        Ok(())
    }

    /// The highest order compared.
    #[must_use]
    pub fn max_order(&self) -> usize {
        self.orders.iter().copied().max().unwrap_or(1)
    }
}

/// The paper's RMSE at n = 4.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PaperRmse {
    /// The proposed method.
    pub proposed: f64,
    /// Wang et al.
    pub wang: f64,
}

/// Which shading mesh a run used.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum MeshVariant {
    /// The input meshes (the paper's set-up).
    Input,
    /// Refined where per-vertex shading cannot be interpolated.
    Refined,
    /// Subdivided uniformly to the refined mesh's point count.
    Uniform,
}

impl MeshVariant {
    /// The name in files and reports.
    #[must_use]
    pub fn name(&self) -> &'static str {
        match self {
            Self::Input => "input",
            Self::Refined => "refined",
            Self::Uniform => "uniform",
        }
    }
}

/// One shading mesh of the experiment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MeshInfo {
    /// Which.
    pub variant: MeshVariant,
    /// Its refinement, if any.
    pub refine: Option<RefineSettings>,
    /// Shading points.
    pub points: usize,
    /// Shading points the camera sees.
    pub visible_points: usize,
    /// Shading triangles.
    pub triangles: usize,
    /// Its precomputation (and refinement).
    pub precompute: PrecomputeInfo,
    /// Seconds of its per-vertex reference.
    pub per_vertex_reference_seconds: f64,
    /// RMSE of its per-vertex reference against the per-pixel one: the error
    /// of interpolating exact vertex values over its triangles.
    pub interpolation_rmse: f64,
    /// The per-vertex reference's own noise as it enters the per-vertex
    /// diagnostics ([`crate::diagnostics`]): its expected RMSE and edge
    /// noise over the seen vertices (`None` in results written before).
    #[serde(default)]
    pub reference_noise: Option<ReferenceNoise>,
}

/// The per-vertex reference's expected contribution to the per-vertex
/// diagnostics (from its variance of the mean per vertex).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ReferenceNoise {
    /// Expected contribution to a method's per-vertex RMSE.
    pub rmse: f64,
    /// Expected contribution to its edge noise.
    pub edge_noise: f64,
}

/// A vertex-shaded method's error per vertex against the per-vertex
/// reference over the seen vertices ([`crate::diagnostics`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct VertexErrors {
    /// RMSE over vertices and channels.
    pub rmse: f64,
    /// RMS difference of the errors at the two ends of a mesh edge
    /// (vertex-to-vertex noise: mottling).
    pub edge_noise: f64,
    /// Mean signed error.
    pub bias: f64,
}

impl From<VertexErrorStats> for VertexErrors {
    fn from(s: VertexErrorStats) -> Self {
        Self { rmse: s.rmse, edge_noise: s.noise, bias: s.mean }
    }
}

/// One method at one order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Run {
    /// The shading mesh.
    pub mesh: MeshVariant,
    /// Where the BRDF side was evaluated.
    #[serde(default)]
    pub shading: ShadingMode,
    /// The method.
    pub method: ShMethod,
    /// SH order.
    pub order: usize,
    /// Median light step over the visible points, ms.
    pub light_step_ms: f64,
    /// Median view step, ms.
    pub view_step_ms: f64,
    /// `light_step_ms + view_step_ms`.
    pub frame_ms: f64,
    /// Median image formation (gather from cached primary hits), ms.
    pub gather_ms: f64,
    /// RMSE against the per-pixel reference, linear RGB over covered pixels.
    pub rmse_linear: f64,
    /// The same after the PNG tone map.
    pub rmse_tonemapped: f64,
    /// Relative RMSE, linear.
    pub rel_rmse_linear: f64,
    /// RMSE against the per-vertex reference (the method's own error,
    /// without interpolation error); vertex shading only (`None` per pixel,
    /// whose image formation differs from the per-vertex reference's).
    pub rmse_vs_per_vertex_reference: Option<f64>,
    /// Per-vertex errors against the per-vertex reference; vertex shading
    /// only (`None` per pixel, and in results written before).
    #[serde(default)]
    pub vertex_errors: Option<VertexErrors>,
    /// Light-step work of the last frame.
    pub work: LightStepStats,
    /// The image file (EXR; a PNG beside it).
    pub image: String,
}

/// The `ratio` method (the unshadowed SH light step times a stochastic
/// shadow ratio) at one order: the column beside Wang et al.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RatioRun {
    /// The shading mesh.
    pub mesh: MeshVariant,
    /// Where the BRDF side was evaluated (and the rays cast: per point or per pixel).
    pub shading: ShadingMode,
    /// SH order of the unshadowed light step.
    pub order: usize,
    /// Shadow rays per light and evaluation.
    pub shadow_rays: u32,
    /// Median light step (the unshadowed one), ms.
    pub light_step_ms: f64,
    /// Median view step (with the rays), ms.
    pub view_step_ms: f64,
    /// `light_step_ms + view_step_ms`.
    pub frame_ms: f64,
    /// RMSE against the per-pixel reference, linear RGB over covered pixels.
    pub rmse_linear: f64,
    /// The same after the PNG tone map.
    pub rmse_tonemapped: f64,
    /// Relative RMSE, linear.
    pub rel_rmse_linear: f64,
    /// Shadow rays cast in the last frame.
    pub rays: u64,
    /// The image file (EXR; a PNG beside it).
    pub image: String,
}

/// The references.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReferenceInfo {
    /// Samples per pixel.
    pub spp: u32,
    /// Seconds it took (when it was made).
    pub seconds: f64,
    /// Loaded from its cache.
    pub cached: bool,
    /// Samples per vertex of the per-vertex references.
    pub per_vertex_spp: u32,
}

/// The visibility precomputation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PrecomputeInfo {
    /// Its settings.
    pub settings: PrecomputeSettings,
    /// SHA-256 of its cache key.
    pub key: String,
    /// Seconds it took, if known (from this run, or carried over from the
    /// results of the run that made the cache).
    pub seconds: Option<f64>,
    /// Loaded from its cache.
    pub cached: bool,
    /// Tree storage per vertex, bytes.
    pub tree_bytes_per_vertex: f64,
    /// SH visibility storage per vertex, bytes.
    pub sh_visibility_bytes_per_vertex: usize,
    /// Tree nodes.
    pub nodes: usize,
    /// Deepest leaf.
    pub max_depth: usize,
    /// Leaves with V̄ = 0, V̄ = 1, partial.
    pub leaves: [usize; 3],
}

/// Everything the experiment measured (`results.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PaperResults {
    /// The command line.
    pub command: String,
    /// The scene file given.
    pub scene: String,
    /// The effective scene written to the output folder.
    pub effective_scene: String,
    /// One line per material (stand-ins say so).
    pub materials: Vec<String>,
    /// Vertices of the scene.
    pub vertices: usize,
    /// Vertices the camera sees (the per-vertex methods shade these).
    pub visible_vertices: usize,
    /// Triangles.
    pub triangles: usize,
    /// Image width.
    pub width: usize,
    /// Image height.
    pub height: usize,
    /// Worker threads.
    pub threads: usize,
    /// Timed frames per method and order.
    pub frames: usize,
    /// The orders compared.
    pub orders: Vec<usize>,
    /// Pixel filter and samples per pixel of every image.
    pub film: FilmSettings,
    /// The references.
    pub reference: ReferenceInfo,
    /// The shading meshes (the input first).
    pub meshes: Vec<MeshInfo>,
    /// Every method at every order on every mesh.
    pub runs: Vec<Run>,
    /// The `ratio` column's runs (none in results written before).
    #[serde(default)]
    pub ratio_runs: Vec<RatioRun>,
    /// The paper's RMSE at n = 4.
    pub paper: PaperRmse,
    /// Seconds of the whole run.
    pub total_seconds: f64,
}

impl PaperResults {
    /// The run of `method` at `order` on the input mesh.
    #[must_use]
    pub fn run(&self, method: ShMethod, order: usize) -> Option<&Run> {
        self.run_on(MeshVariant::Input, method, order)
    }

    /// The vertex-shaded run of `method` at `order` on mesh `mesh`.
    #[must_use]
    pub fn run_on(&self, mesh: MeshVariant, method: ShMethod, order: usize) -> Option<&Run> {
        self.run_shaded(mesh, ShadingMode::Vertex, method, order)
    }

    /// The run of `method` at `order` on mesh `mesh` with shading `shading`.
    #[must_use]
    pub fn run_shaded(&self, mesh: MeshVariant, shading: ShadingMode, method: ShMethod, order: usize) -> Option<&Run> {
        self.runs.iter().find(|r| r.mesh == mesh && r.shading == shading && r.method == method && r.order == order)
    }

    /// The `ratio` run at `order` on mesh `mesh` with shading `shading`.
    #[must_use]
    pub fn ratio_run(&self, mesh: MeshVariant, shading: ShadingMode, order: usize) -> Option<&RatioRun> {
        self.ratio_runs.iter().find(|r| r.mesh == mesh && r.shading == shading && r.order == order)
    }

    /// The shading modes that were run, in order.
    #[must_use]
    pub fn shadings(&self) -> Vec<ShadingMode> {
        ShadingMode::ALL.into_iter().filter(|s| self.runs.iter().any(|r| r.shading == *s)).collect()
    }

    /// The mesh `variant`, if it was run.
    #[must_use]
    pub fn mesh(&self, variant: MeshVariant) -> Option<&MeshInfo> {
        self.meshes.iter().find(|m| m.variant == variant)
    }
}

/// The effective scene: `settings.scene` with paths made absolute and the
/// overrides applied.
///
/// # Errors
/// An unreadable scene file, or a scene without meshes.
pub fn effective_scene(settings: &PaperSettings) -> Result<SceneDesc, EngineError> {
    let (mut desc, _) = read_scene_desc(&settings.scene)?;
    let base = settings.scene.parent().unwrap_or(Path::new("."));
    let base = base.canonicalize().map_err(|source| EngineError::Io { path: base.to_path_buf(), source })?;
    desc.absolutize_paths(&base);
    let absolute =
        |p: &Path| std::path::absolute(p).map_err(|source| EngineError::Io { path: p.to_path_buf(), source });
    let first = desc.meshes.first_mut().ok_or_else(|| EngineError::Settings("the scene has no meshes".into()))?;
    if let Some(mesh) = &settings.mesh {
        *first.get_mut().file.get_mut() = absolute(mesh)?;
    }
    if let Some(brdf) = &settings.brdf {
        let name = first.get_ref().material.as_ref().map(|m| m.get_ref().clone()).ok_or_else(|| {
            EngineError::Settings(
                "--brdf replaces the first mesh's material, but it takes its materials from its file (no `material`)"
                    .into(),
            )
        })?;
        let file = absolute(brdf)?;
        match desc.materials.get_mut(&name) {
            Some(m) => *m.get_mut() = MaterialDesc::Merl { file },
            None => return Err(EngineError::NoSuchMaterial(name)),
        }
    }
    Ok(desc)
}

/// The set-up the timed frames share.
#[derive(Debug)]
pub struct Prepared {
    /// The renderer, with visibility, BRDF tables and primary hits ready.
    pub renderer: Renderer,
    /// The effective scene file.
    pub scene_path: PathBuf,
    /// Its text.
    pub scene_text: String,
    /// The precomputation of the input mesh.
    pub precompute: PrecomputeInfo,
}

/// Builds the effective scene (written to `out/scene.toml`), loads or
/// precomputes its visibility (`out/scene.bspvt`), loads or projects the
/// BRDF tables at the highest order, and traces the primary hits.
///
/// # Errors
/// Scene, cache, precomputation or write failures.
pub fn prepare(settings: &PaperSettings, reporter: &dyn Reporter) -> Result<Prepared, EngineError> {
    settings.validate()?;
    std::fs::create_dir_all(&settings.out).map_err(|source| EngineError::Io { path: settings.out.clone(), source })?;
    let desc = effective_scene(settings)?;
    let toml = desc.to_toml().map_err(|e| EngineError::Settings(format!("cannot write the effective scene: {e}")))?;
    let scene_text = format!("# Scene rendered by `polylight paper` (from {}).\n{toml}", settings.scene.display());
    let scene_path = settings.out.join("scene.toml");
    write_bytes_atomic(&scene_path, scene_text.as_bytes())?;
    let options = RendererOptions {
        cache_dir: Some(settings.out.clone()),
        // The published method: BRDF tables as projected.
        settings: RenderSettings { film: settings.film, brdf_window: false, ..RenderSettings::default() },
        ..RendererOptions::default()
    };
    let mut renderer = Renderer::from_desc(desc, &scene_path, &scene_text, options)?;
    let g = renderer.geometry();
    reporter.note(&format!(
        "scene: {} vertices, {} triangles; {}×{}",
        g.positions().len(),
        g.triangles().len(),
        renderer.scene().camera().width(),
        renderer.scene().camera().height()
    ));
    for n in renderer.material_notes() {
        reporter.note(&format!("material {n}"));
    }
    let precompute = use_mesh(&mut renderer, settings, MeshVariant::Input, None, reporter)?;
    let bar = reporter.progress("BRDF projection", 0);
    renderer.ensure_brdf_tables(settings.max_order(), bar.as_ref())?;
    drop(bar);
    for t in renderer.take_table_notes() {
        reporter.note(&t.to_string());
    }
    renderer.ensure_view()?;
    Ok(Prepared { renderer, scene_path, scene_text, precompute })
}

/// The visibility cache of a mesh variant in `out`.
fn cache_path(out: &Path, variant: MeshVariant) -> PathBuf {
    match variant {
        MeshVariant::Input => out.join("scene.bspvt"),
        v => out.join(format!("scene.{}.bspvt", v.name())),
    }
}

/// Makes `renderer` use shading mesh `variant` (refined with `refine`):
/// loads its visibility cache, or precomputes (and refines) and writes it.
fn use_mesh(
    renderer: &mut Renderer,
    settings: &PaperSettings,
    variant: MeshVariant,
    refine: Option<RefineSettings>,
    reporter: &dyn Reporter,
) -> Result<PrecomputeInfo, EngineError> {
    let vis = PrecomputeSettings { sh_order: settings.max_order(), ..settings.visibility };
    if variant != MeshVariant::Input && renderer.scene().shading().is_refined() {
        // Refine from the input trees, not from another refinement (the
        // input mesh is tessellated when its faces are large).
        let input = renderer.with_tessellation(None);
        renderer.load_visibility(&cache_path(&settings.out, MeshVariant::Input), Some((vis, input)))?;
    }
    let n = renderer.geometry().positions().len();
    let bar = reporter.progress(&format!("precompute ({})", variant.name()), n as u64);
    let outcome = renderer.ensure_visibility(&cache_path(&settings.out, variant), &vis, refine, bar.as_ref())?;
    drop(bar);
    let key = renderer.visibility_key(vis, renderer.with_tessellation(refine), 0..n);
    let key = hex(&InputHasher::new().bytes("key", &serde_json::to_vec(&key).expect("serialises")).finish());
    let (seconds, cached) = match &outcome {
        VisibilityOutcome::Cached => (previous_precompute_seconds(&settings.out, &key), true),
        VisibilityOutcome::Computed { seconds, replaced } => {
            if let Some(why) = replaced {
                reporter.note(&format!("precompute cache not usable ({why}); recomputed"));
            }
            (Some(*seconds), false)
        }
    };
    let pre = renderer.visibility().expect("ensured").clone();
    let st = pre.trees.stats();
    reporter.note(&format!(
        "precompute ({}): {} points, {}{}; trees {:.0} B/point",
        variant.name(),
        renderer.scene().shading().len(),
        seconds.map_or("time unknown".to_string(), |s| format!("{s:.1} s")),
        if cached { " (cached)" } else { "" },
        st.bytes_per_vertex()
    ));
    Ok(PrecomputeInfo {
        settings: vis,
        key,
        seconds,
        cached,
        tree_bytes_per_vertex: st.bytes_per_vertex(),
        sh_visibility_bytes_per_vertex: pre.sh.as_ref().map_or(0, |v| 4 * v.order() * v.order()),
        nodes: st.nodes,
        max_depth: st.max_depth,
        leaves: [st.leaves_invisible, st.leaves_visible, st.leaves_partial],
    })
}

/// The precompute seconds recorded by an earlier run in `out` whose
/// visibility cache had key hash `key`.
fn previous_precompute_seconds(out: &Path, key: &str) -> Option<f64> {
    let text = std::fs::read_to_string(out.join("results.json")).ok()?;
    let previous: PaperResults = serde_json::from_str(&text).ok()?;
    previous.meshes.iter().find(|m| m.precompute.key == key).and_then(|m| m.precompute.seconds)
}

/// Per method, the times of every timed frame and the last frame's image.
#[derive(Debug, Clone)]
pub struct MethodFrames {
    /// The method.
    pub method: Method,
    /// The shading mode.
    pub shading: ShadingMode,
    /// Light step of each frame, seconds.
    pub light_s: Vec<f64>,
    /// View step of each frame, seconds.
    pub view_s: Vec<f64>,
    /// Image formation of each frame, seconds.
    pub gather_s: Vec<f64>,
    /// The last frame's statistics.
    pub last: FrameStats,
    /// The last frame's image.
    pub image: Image,
    /// The last frame's radiance per shading point (vertex shading; empty
    /// per pixel).
    pub radiance: Vec<[f32; 3]>,
}

/// `frames` frames of each of `methods` at `order`, interleaved
/// (B W U B W U …), each in every mode of `shadings`. Every frame is a
/// light change: the light cache is invalidated first, so each frame runs
/// the light step of every visible point (into the same buffers, as an
/// interactive light drag would); the further shading modes of the same
/// frame reuse that light step (their view step is timed alone, and the
/// first mode's light step is reported for them: the same work).
///
/// # Errors
/// A method whose data is missing, an order out of range.
pub fn time_frames(
    renderer: &mut Renderer,
    methods: &[Method],
    order: usize,
    frames: usize,
    shadings: &[ShadingMode],
) -> Result<Vec<MethodFrames>, EngineError> {
    let before = *renderer.settings();
    let mut out: Vec<Option<MethodFrames>> = (0..methods.len() * shadings.len()).map(|_| None).collect();
    for _ in 0..frames.max(1) {
        for (k, &method) in methods.iter().enumerate() {
            renderer.invalidate_light_cache();
            let mut first = None;
            for (i, &shading) in shadings.iter().enumerate() {
                renderer.apply(Change {
                    method: Some(method),
                    order: Some(order),
                    shading: Some(shading),
                    ..Change::default()
                })?;
                let mut stats = renderer.frame()?;
                // The modes share the light step: the first one runs it, the
                // others report its time and work.
                match first {
                    None => first = Some((stats.light_s, stats.light_points, stats.light)),
                    Some((s, p, w)) => (stats.light_s, stats.light_points, stats.light) = (s, p, w),
                }
                let t = Instant::now();
                let image = renderer.image();
                let gather = t.elapsed().as_secs_f64();
                let m = out[k * shadings.len() + i].get_or_insert_with(|| MethodFrames {
                    method,
                    shading,
                    light_s: Vec::new(),
                    view_s: Vec::new(),
                    gather_s: Vec::new(),
                    last: stats,
                    image: Image::new(0, 0),
                    radiance: Vec::new(),
                });
                m.light_s.push(stats.light_s);
                m.view_s.push(stats.view_s);
                m.gather_s.push(gather);
                m.last = stats;
                m.image = image;
                if shading == ShadingMode::Vertex {
                    m.radiance.clear();
                    m.radiance.extend_from_slice(renderer.radiance().expect("a vertex-shaded frame"));
                }
            }
        }
    }
    renderer.apply(Change {
        method: Some(before.method),
        order: Some(before.order),
        shading: Some(before.shading),
        ..Change::default()
    })?;
    Ok(out.into_iter().map(|m| m.expect("at least one frame")).collect())
}

/// The median (the upper one of an even count); NaN for none.
#[must_use]
pub fn median(v: &[f64]) -> f64 {
    let mut v = v.to_vec();
    v.sort_by(f64::total_cmp);
    if v.is_empty() { f64::NAN } else { v[v.len() / 2] }
}

/// A reference: its image, the seconds it took, whether it came from its
/// cache, and (per-vertex references) the values at the shading points.
struct ReferenceOut {
    image: Image,
    seconds: f64,
    cached: bool,
    values: Option<VertexValues>,
}

/// A reference image (and, per vertex, the values at the shading points),
/// from its cache when it was made from the same scene (text and every
/// referenced file), settings and estimator version.
fn reference(
    prepared: &mut Prepared,
    settings: &ReferenceSettings,
    film: &FilmSettings,
    per_vertex: Option<MeshVariant>,
    out: &Path,
    reporter: &dyn Reporter,
) -> Result<ReferenceOut, EngineError> {
    let kind = match per_vertex {
        None => "reference".to_string(),
        Some(MeshVariant::Input) => "reference_per_vertex".to_string(),
        Some(v) => format!("reference_per_vertex_{}", v.name()),
    };
    let mut h = InputHasher::new();
    h.bytes("scene", prepared.scene_text.as_bytes())
        .u64("spp", u64::from(settings.spp))
        .u64("seed", settings.seed)
        .bytes("visibility", format!("{:?}", settings.visibility).as_bytes())
        .bytes("kind", kind.as_bytes())
        .bytes("mesh", &shading_mesh_bytes(prepared.renderer.scene().shading()))
        .bytes("film", &serde_json::to_vec(film).expect("serialises"))
        .u64("estimator", u64::from(REFERENCE_VERSION));
    for file in referenced_files(prepared.renderer.desc()) {
        h.file("file", &file).map_err(|source| EngineError::Io { path: file.clone(), source })?;
    }
    let key = h.finish();
    let cache = out.join(format!("{kind}.cache"));
    let values_cache = out.join(format!("{kind}_values.cache"));
    if let Ok((image, seconds)) = read_image_cache(&cache, &key) {
        match per_vertex {
            None => return Ok(ReferenceOut { image, seconds, cached: true, values: None }),
            Some(_) => {
                if let Ok(values) = read_vertex_values_cache(&values_cache, &key) {
                    return Ok(ReferenceOut { image, seconds, cached: true, values: Some(values) });
                }
            }
        }
    }
    let r = &mut prepared.renderer;
    r.apply(Change {
        method: Some(Method::Reference),
        reference: Some(*settings),
        film: Some(*film),
        per_vertex: Some(per_vertex.is_some()),
        ..Change::default()
    })?;
    let what = if per_vertex.is_some() { "per-vertex reference" } else { "reference" };
    let bar = reporter.progress(what, 0);
    let frame = r.reference(bar.as_ref())?;
    drop(bar);
    let (image, seconds) = (frame.image, frame.seconds);
    let values = frame.point_values.map(|p| (p.mean, p.variance));
    let exr = out.join(format!("{kind}.exr"));
    write_exr(&exr, &image)?;
    write_png(&exr.with_extension("png"), &image, &ToneMap::default())?;
    let values = values.map(|(mean, variance)| VertexValues { mean, variance, seconds });
    if let Some(v) = &values {
        write_vertex_values_cache(&values_cache, &key, v)?;
    }
    write_image_cache(&cache, &key, &image, seconds)?;
    Ok(ReferenceOut { image, seconds, cached: false, values })
}

/// Per-vertex diagnostics over the shading points the camera sees.
fn vertex_diagnostics(renderer: &Renderer) -> Result<VertexDiagnostics, DiagnosticsError> {
    let hits = renderer.primary_hits().expect("prepared traces the primary hits");
    let sm = renderer.scene().shading();
    VertexDiagnostics::new(sm.triangles(), &hits.visible_vertices(sm.triangles(), sm.len()))
}

/// Panels of the per-vertex error figure: the input mesh's errors per
/// method and order, drawn on one scale.
type ErrorMaps = Vec<(ShMethod, usize, Vec<[f64; 3]>)>;

/// Quantile of the seen vertices' `|e|` shown as white in
/// `figure_vertex_error.png` (the largest over its panels): a few extreme
/// vertices must not wash out the rest.
pub const VERTEX_ERROR_SCALE_QUANTILE: f64 = 0.99;

/// `figure_vertex_error.png`: per order (rows) the proposed and Wang et
/// al.'s per-vertex error maps (columns), on one scale.
fn write_vertex_error_figure(
    renderer: &Renderer,
    mask: &[bool],
    maps: &ErrorMaps,
    out: &Path,
) -> Result<(), EngineError> {
    let scale = maps
        .iter()
        .map(|(_, _, e)| {
            let mut m: Vec<f64> = e.iter().zip(mask).filter(|(_, on)| **on).map(|(e, _)| error_magnitude(e)).collect();
            m.sort_by(f64::total_cmp);
            m.get(((m.len() as f64 - 1.0) * VERTEX_ERROR_SCALE_QUANTILE).round() as usize).copied().unwrap_or(0.0)
        })
        .fold(0.0, f64::max);
    let scale = if scale > 0.0 { scale } else { 1.0 };
    let hits = renderer.primary_hits().expect("prepared traces the primary hits");
    let triangles = renderer.scene().shading().triangles();
    let panels: Vec<Panel> = maps
        .iter()
        .enumerate()
        .map(|(i, (method, order, e))| Panel {
            image: error_image(hits, triangles, e, scale),
            label: if i == 0 {
                format!("|error| per vertex, {}, n={order} (white = {scale:.3})", report::method_label(*method))
            } else {
                format!("|error| per vertex, {}, n={order}", report::method_label(*method))
            },
        })
        .collect();
    let figure = compose(&panels, None, &FigureStyle { columns: 2, ..FigureStyle::default() })
        .map_err(|e| EngineError::Settings(format!("figure: {e}")))?;
    write_rgb8_png(&out.join("figure_vertex_error.png"), &figure)?;
    Ok(())
}

/// What identifies a shading mesh in a cache key (its refined points and
/// triangles; nothing for the input mesh).
fn shading_mesh_bytes(mesh: &ShadingMesh) -> Vec<u8> {
    if !mesh.is_refined() {
        return Vec::new();
    }
    let p = mesh.parts();
    let mut b: Vec<u8> = bytemuck_f64(&p.positions.iter().flat_map(|v| v.to_array()).collect::<Vec<_>>());
    b.extend(p.triangles.iter().flatten().flat_map(|i| i.to_le_bytes()));
    b
}

fn bytemuck_f64(v: &[f64]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

/// The mesh and MERL files a description refers to (absolute paths).
fn referenced_files(desc: &SceneDesc) -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = desc.meshes.iter().map(|m| m.get_ref().file.get_ref().clone()).collect();
    for m in desc.materials.values() {
        if let MaterialDesc::Merl { file } = m.get_ref() {
            files.push(file.clone());
        }
    }
    files
}

/// The whole experiment: prepare, references, every method at every order
/// on the input mesh and, with `settings.refine`, on the refined (and, with
/// `settings.uniform`, a uniformly subdivided) mesh; images (EXR + PNG),
/// figures, `report.md` and `results.json` in `settings.out`. `threads` is
/// recorded, not set (run inside the pool you want).
///
/// # Errors
/// Any failure of the steps.
pub fn run(settings: &PaperSettings, threads: usize, reporter: &dyn Reporter) -> Result<PaperResults, LabError> {
    let t_all = Instant::now();
    let mut prepared = prepare(settings, reporter)?;
    let out = &settings.out;
    let ref_settings = ReferenceSettings { spp: settings.spp, ..ReferenceSettings::default() };
    let ReferenceOut { image: reference_img, seconds: ref_secs, cached: ref_cached, .. } =
        reference(&mut prepared, &ref_settings, &settings.film, None, out, reporter)?;
    reporter.note(&format!(
        "reference: {} spp per pixel, {ref_secs:.1} s{}",
        settings.spp,
        if ref_cached { " (cached)" } else { "" }
    ));
    let pv_spp = settings.spp * PER_VERTEX_SPP_FACTOR;
    let tone = ToneMap::default();
    let mut runs = Vec::new();
    let mut ratio_runs = Vec::new();
    let mut meshes = Vec::new();
    let mut variants = vec![(MeshVariant::Input, None)];
    if let Some(mut r) = settings.refine {
        if r.max_points == 0 {
            // The input's points (tessellated, for a scene of large faces)
            // plus as many as the camera sees.
            r.max_points = prepared.renderer.scene().shading().len() + prepared.renderer.visible_points()?.len();
        }
        variants.push((MeshVariant::Refined, Some(r)));
    }
    let mut k = 0;
    while k < variants.len() {
        let (variant, refine) = variants[k];
        k += 1;
        let precompute = if variant == MeshVariant::Input {
            prepared.precompute.clone()
        } else {
            use_mesh(&mut prepared.renderer, settings, variant, refine, reporter)?
        };
        if variant == MeshVariant::Refined && settings.uniform {
            let points = prepared.renderer.scene().shading().len();
            variants.push((MeshVariant::Uniform, Some(RefineSettings::uniform(points))));
        }
        prepared.renderer.ensure_view()?;
        let pv_settings = ReferenceSettings { spp: pv_spp, ..ReferenceSettings::default() };
        let pv = reference(&mut prepared, &pv_settings, &settings.film, Some(variant), out, reporter)?;
        let (pv_img, pv_secs) = (pv.image, pv.seconds);
        let pv_values = pv.values.expect("a per-vertex reference has values");
        let interpolation = compare(&pv_img, &reference_img, &tone)?.linear.rmse;
        let diagnostics = vertex_diagnostics(&prepared.renderer)?;
        let zero = vec![[0.0; 3]; pv_values.mean.len()];
        let noise = diagnostics.stats(&zero, Some(&pv_values.variance))?;
        let mut error_maps: ErrorMaps = Vec::new();
        reporter.note(&format!(
            "per-vertex reference ({}): {pv_spp} spp per point, {pv_secs:.1} s; interpolation RMSE {interpolation:.4e}",
            variant.name()
        ));
        let r = &mut prepared.renderer;
        let sm = Arc::clone(r.scene().shading());
        meshes.push(MeshInfo {
            variant,
            refine,
            points: sm.len(),
            visible_points: r.visible_points()?.len(),
            triangles: sm.triangles().len(),
            precompute,
            per_vertex_reference_seconds: pv_secs,
            interpolation_rmse: interpolation,
            reference_noise: Some(ReferenceNoise { rmse: noise.reference_rmse, edge_noise: noise.reference_noise }),
        });
        let suffix = if variant == MeshVariant::Input { String::new() } else { format!("_{}", variant.name()) };
        for &order in &settings.orders {
            let methods = ShMethod::ALL.map(Method::Sh);
            let timed = time_frames(&mut prepared.renderer, &methods, order, settings.frames, &settings.shadings)?;
            for m in timed {
                let method = m.method.sh().expect("the paper times the SH methods");
                let cmp = compare(&m.image, &reference_img, &tone)?;
                let (vs_pv, vertex_errors) = match m.shading {
                    ShadingMode::Vertex => {
                        let e = diagnostics.errors(&m.radiance, &pv_values.mean)?;
                        let stats = diagnostics.stats(&e, Some(&pv_values.variance))?;
                        if variant == MeshVariant::Input && method != ShMethod::Unshadowed {
                            error_maps.push((method, order, e));
                        }
                        (Some(compare(&m.image, &pv_img, &tone)?.linear.rmse), Some(VertexErrors::from(stats)))
                    }
                    ShadingMode::Pixel | ShadingMode::Sample => (None, None),
                };
                let mode =
                    if m.shading == ShadingMode::Vertex { String::new() } else { format!("_{}", m.shading.name()) };
                let name = format!("{}_n{order}{suffix}{mode}.exr", m.method.name());
                write_exr(&out.join(&name), &m.image)?;
                write_png(&out.join(&name).with_extension("png"), &m.image, &tone)?;
                let (l, v) = (median(&m.light_s) * 1e3, median(&m.view_s) * 1e3);
                reporter.note(&format!(
                    "{:>10} n={order:>2} {:>7} {:>6}: frame {:.1} ms (light {l:.1} + view {v:.1}), RMSE {:.4e} (tone-mapped {:.4e})",
                    m.method.name(),
                    variant.name(),
                    m.shading.name(),
                    l + v,
                    cmp.linear.rmse,
                    cmp.tone_mapped.rmse
                ));
                runs.push(Run {
                    mesh: variant,
                    shading: m.shading,
                    method,
                    order,
                    light_step_ms: l,
                    view_step_ms: v,
                    frame_ms: l + v,
                    gather_ms: median(&m.gather_s) * 1e3,
                    rmse_linear: cmp.linear.rmse,
                    rmse_tonemapped: cmp.tone_mapped.rmse,
                    rel_rmse_linear: cmp.linear.rel_rmse,
                    rmse_vs_per_vertex_reference: vs_pv,
                    vertex_errors,
                    work: m.last.light,
                    image: name,
                });
            }
        }
        if settings.shadow_rays > 0 {
            let r = &mut prepared.renderer;
            r.apply(Change { shadow_rays: Some(settings.shadow_rays), ..Change::default() })?;
            for &order in &settings.orders {
                for m in time_frames(r, &[Method::Ratio], order, settings.frames, &settings.shadings)? {
                    let cmp = compare(&m.image, &reference_img, &tone)?;
                    let mode =
                        if m.shading == ShadingMode::Vertex { String::new() } else { format!("_{}", m.shading.name()) };
                    let name = format!("ratio_s{}_n{order}{suffix}{mode}.exr", settings.shadow_rays);
                    write_exr(&out.join(&name), &m.image)?;
                    write_png(&out.join(&name).with_extension("png"), &m.image, &tone)?;
                    let (l, v) = (median(&m.light_s) * 1e3, median(&m.view_s) * 1e3);
                    reporter.note(&format!(
                        "{:>10} n={order:>2} {:>7} {:>6}: frame {:.1} ms (light {l:.1} + view {v:.1}, {} shadow rays), RMSE {:.4e} (tone-mapped {:.4e})",
                        format!("ratio S={}", settings.shadow_rays),
                        variant.name(),
                        m.shading.name(),
                        l + v,
                        m.last.ratio.shadow_rays,
                        cmp.linear.rmse,
                        cmp.tone_mapped.rmse
                    ));
                    ratio_runs.push(RatioRun {
                        mesh: variant,
                        shading: m.shading,
                        order,
                        shadow_rays: settings.shadow_rays,
                        light_step_ms: l,
                        view_step_ms: v,
                        frame_ms: l + v,
                        rmse_linear: cmp.linear.rmse,
                        rmse_tonemapped: cmp.tone_mapped.rmse,
                        rel_rmse_linear: cmp.linear.rel_rmse,
                        rays: m.last.ratio.shadow_rays,
                        image: name,
                    });
                }
            }
        }
        if variant == MeshVariant::Input && !error_maps.is_empty() {
            write_vertex_error_figure(&prepared.renderer, diagnostics.mask(), &error_maps, out)?;
        }
    }
    let r = &prepared.renderer;
    let g = r.geometry();
    let cam = r.scene().camera();
    let results = PaperResults {
        command: settings.command.clone(),
        scene: settings.scene.display().to_string(),
        effective_scene: prepared.scene_path.display().to_string(),
        materials: r.material_notes(),
        vertices: g.positions().len(),
        visible_vertices: meshes[0].visible_points,
        triangles: g.triangles().len(),
        width: cam.width(),
        height: cam.height(),
        threads,
        frames: settings.frames,
        orders: settings.orders.clone(),
        film: settings.film,
        reference: ReferenceInfo { spp: settings.spp, seconds: ref_secs, cached: ref_cached, per_vertex_spp: pv_spp },
        meshes,
        runs,
        ratio_runs,
        paper: PAPER_RMSE,
        total_seconds: t_all.elapsed().as_secs_f64(),
    };
    report::write(settings, &results, &reference_img, out)?;
    let json = serde_json::to_string_pretty(&results).expect("results serialise") + "\n";
    write_bytes_atomic(&out.join("results.json"), json.as_bytes())?;
    Ok(results)
}
