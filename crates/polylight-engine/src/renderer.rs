//! [`Renderer`]: a live scene and everything its frames need, owned in one
//! place.
//!
//! What changes, and what each change invalidates (`ARCHITECTURE.md`
//! § Live scenes):
//!
//! Every change goes through [`Renderer::apply`] (the `set_*` methods are
//! shorthands for one field of a [`Change`]), which returns what it
//! [`Invalidated`]:
//!
//! | change | invalidates | next frame costs |
//! |---|---|---|
//! | `lights` (polygons) | the light cache | light step + view step |
//! | `lights` (radiance only) | nothing | view step |
//! | `camera` | the primary hits | primary rays, the light step of newly seen points, view step; with [`PointSet::Frustum`] the frustum test instead of rays |
//! | `materials` | those materials' BRDF tables | their projection (cached on disk) + view step |
//! | `method`, `order` | the light cache (it is keyed by both) | light step + view step |
//! | `shading`, `brdf_window` | nothing | view step |
//! | `shadow_rays` | nothing | view step (`ratio` and `hybrid` cast their rays in every view step) |
//! | `film` | the primary hits | primary rays + view step |
//! | `reference`, `per_vertex` | nothing | the reference |
//! | [`Renderer::set_visibility`] | the light cache | light step + view step |
//!
//! [`Renderer::render`] renders a whole frame of the current settings, the
//! SH methods and the Monte Carlo reference alike (the CLI and Python call
//! it); [`Renderer::frame`] is its incremental SH part for interactive
//! loops, read with [`Renderer::image_into`] or [`Renderer::radiance`] (the
//! viewer), and [`Renderer::reference`] the reference with its per-point
//! values (the lab, the viewer's ground-truth check).
//!
//! The geometry and its BVH are built once, when the renderer is opened.
//! Scratch buffers (light cache, lane buffers, radiance) live here, so a
//! light change allocates nothing once warm.
//!
//! The renderer never creates threads: it runs on the caller's rayon pool.

use crate::EngineError;
use crate::settings::{Change, Invalidated, Method, PointSet, RenderSettings};
use polylight_core::brdf::MerlLookup;
use polylight_core::brdf::sh_projection::{BrdfShTable, ProjectionSettings};
use polylight_core::brdf::window::non_negative_window;
use polylight_core::mesh::ShadingMesh;
use polylight_core::mesh::refine::{
    MAX_TESSELLATION_ROUNDS, REFINE_VERSION, RefineMode, RefineSettings, Signatures, default_max_edge, longest_edge,
    needs_tessellation, round_cap, triangles_by_size, triangles_longer_than, triangles_to_refine,
};
use polylight_core::methods::sh::LightStepStats;
use polylight_core::methods::{LightKernel, MethodData, MissingData, ShMethod};
use polylight_core::progress::{NoProgress, Progress};
use polylight_core::render::film::{FilmSettings, GatherPlan, Image, PrimaryHits};
use polylight_core::render::ratio::{RatioMode, RatioStats, ShadowRays, ratio_pixel_view_step, ratio_view_step};
use polylight_core::render::reference::Visibility;
use polylight_core::render::reference::{ReferenceStats, render_per_pixel, render_per_vertex};
use polylight_core::render::{
    FrustumPoints, LightCache, ScratchPool, ShadingMode, ShadingPoints, frustum_points, light_step, pixel_view_step,
    view_step,
};
use polylight_core::scene::camera::Camera;
use polylight_core::scene::light::PolygonLight;
use polylight_core::scene::{Geometry, Material, Scene};
use polylight_core::visibility::light_plane::PlaneLayer;
use polylight_core::visibility::{
    LightPlane, LightVisibility, PrecomputeSettings, Precomputed, VertexInput, needs_plane_visibility, precompute,
    precompute_plane_layer, scene_ray_origins,
};
use polylight_io::brdf_cache::{BrdfSource, CacheOutcome, load_or_project};
use polylight_io::bspvt_cache::{
    BspvtCacheError, VisibilityKey, occluder_hash, parse_bspvt_cache, read_bspvt_cache, read_bspvt_cache_checked,
    shard_range, write_bspvt_cache,
};
use polylight_io::scene_desc::{LoadedScene, MaterialDesc, SceneDesc, build_brdf, build_scene, material_note};
use polylight_math::sh::GauntTable;
use std::collections::BTreeMap;
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

/// Where the renderer keeps its caches, how it projects BRDFs, and the
/// render settings it starts with.
#[derive(Debug, Clone, PartialEq)]
pub struct RendererOptions {
    /// Folder of the BRDF table caches (default: the scene file's folder).
    pub cache_dir: Option<PathBuf>,
    /// θo bins of the BRDF tables.
    pub brdf_bins: usize,
    /// Method, order, shading, film and reference of the first frame
    /// (changed later with [`Renderer::apply`]).
    pub settings: RenderSettings,
    /// Which points a vertex-shaded frame shades ([`PointSet`]).
    pub points: PointSet,
}

impl Default for RendererOptions {
    fn default() -> Self {
        Self {
            cache_dir: None,
            brdf_bins: ProjectionSettings::default().bins,
            settings: RenderSettings::default(),
            points: PointSet::Seen,
        }
    }
}

/// Where a material's BRDF came from (for the table cache key).
#[derive(Debug, Clone)]
enum BrdfOrigin {
    /// A MERL file (its bytes key the cache).
    File(PathBuf),
    /// An analytic model (its description keys the cache).
    Analytic,
}

/// One material's state.
#[derive(Debug, Clone)]
struct MaterialSlot {
    origin: BrdfOrigin,
    note: String,
    /// The projected table, of at least the highest order asked so far.
    table: Option<Arc<BrdfShTable>>,
    /// `table` made non-negative at each order used (`brdf::window`).
    windowed: BTreeMap<usize, Arc<BrdfShTable>>,
}

/// A material built from its description, checked and ready to install.
struct BuiltMaterial {
    index: usize,
    material: Material,
    slot: MaterialSlot,
    desc: MaterialDesc,
}

/// What happened to a BRDF table the renderer needed.
#[derive(Debug, Clone, PartialEq)]
pub struct TableNote {
    /// The material.
    pub material: String,
    /// SH order of the table.
    pub order: usize,
    /// View bins.
    pub bins: usize,
    /// Loaded from the cache, projected, or re-projected (and why).
    pub outcome: CacheOutcome,
    /// Seconds it took.
    pub seconds: f64,
    /// The cache file.
    pub cache: PathBuf,
}

impl std::fmt::Display for TableNote {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let what = match &self.outcome {
            CacheOutcome::Hit => "cached".to_string(),
            CacheOutcome::Created => format!("projected in {:.1} s", self.seconds),
            CacheOutcome::Replaced(why) => format!("re-projected in {:.1} s ({why})", self.seconds),
        };
        write!(
            f,
            "BRDF `{}`: SH order {} × {} view bins, {what} ({})",
            self.material,
            self.order,
            self.bins,
            self.cache.display()
        )
    }
}

/// Timings and counters of one frame.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct FrameStats {
    /// Primary rays (only when the camera changed), seconds; with
    /// [`PointSet::Frustum`], the frustum test instead.
    pub primary_s: f64,
    /// Light step of the points not yet in the light cache, seconds.
    pub light_s: f64,
    /// View step of every visible point, seconds.
    pub view_s: f64,
    /// Image formation of [`Renderer::render`] (the gather of interpolated
    /// radiance, or the copy of the per-pixel image), seconds; 0 from
    /// [`Renderer::frame`].
    pub gather_s: f64,
    /// Points the camera sees (with [`PointSet::Frustum`]: the points of
    /// its frustum that face it).
    pub visible_points: usize,
    /// Points whose light step this frame computed.
    pub light_points: usize,
    /// Work of this frame's light step.
    pub light: LightStepStats,
    /// Ratio and hybrid: the evaluations that paid for shadow rays, and
    /// the rays (their time is in `view_s`).
    pub ratio: RatioStats,
}

/// The primary hits of the current camera and the points they see.
#[derive(Debug, Clone)]
struct View {
    hits: PrimaryHits,
    /// Built on the first vertex-mode image of this camera.
    plan: std::sync::OnceLock<GatherPlan>,
    visible: Vec<u32>,
}

/// A live scene with its precomputed data, BRDF tables and caches.
#[derive(Debug)]
pub struct Renderer {
    scene: Scene,
    desc: SceneDesc,
    /// The `[[meshes]]` entry of each geometry mesh.
    mesh_sources: Vec<usize>,
    scene_path: PathBuf,
    options: RendererOptions,
    materials: Vec<MaterialSlot>,
    visibility: Option<Arc<Precomputed>>,
    /// Plane layers of [`Self::visibility`]'s points: the visibility of
    /// lights with geometry behind them (`visibility::light_plane`), per
    /// plane: loaded with the cache, else computed on first use.
    planes: Vec<Arc<PlaneLayer>>,
    /// The cache file the visibility was loaded from or written to, and its
    /// refinement: new plane layers are added to it.
    visibility_file: Option<(PathBuf, Option<RefineSettings>)>,
    /// Notes for [`Self::take_visibility_notes`].
    visibility_notes: Vec<String>,
    /// [`Self::needs_plane`]'s answers, per light plane.
    plane_checks: Vec<(LightPlane, bool)>,
    gaunt: BTreeMap<usize, Arc<GauntTable>>,
    /// Shared with forks made while it is current (never mutated once built).
    view: Option<Arc<View>>,
    /// The points of the camera's frustum, in [`PointSet::Frustum`] mode.
    frustum: Option<Arc<FrustumPoints>>,
    cache: LightCache,
    /// The hybrid's unshadowed light step (its `cache` holds the BSPVT's).
    unshadowed: LightCache,
    pool: ScratchPool,
    /// Per point (vertex) radiance of the last frame.
    radiance: Vec<[f32; 3]>,
    /// Radiance of the visible points, parallel to `view.visible`.
    shaded: Vec<[f32; 3]>,
    /// The image of the last pixel-mode frame.
    pixel_image: Image,
    /// The shading mode of the last frame (`None` before the first one of
    /// the current camera).
    last_shading: Option<ShadingMode>,
    table_notes: Vec<TableNote>,
}

impl Renderer {
    /// Opens a scene file: reads and validates it and builds the geometry
    /// and its BVH. Nothing is projected or precomputed yet.
    ///
    /// # Errors
    /// Any scene file error, with file, line and column; invalid settings.
    pub fn open(scene_path: &Path, options: RendererOptions) -> Result<Self, EngineError> {
        let (desc, text) = polylight_io::scene_desc::read_scene_desc(scene_path)?;
        Self::from_desc(desc, scene_path, &text, options)
    }

    /// A renderer of a description read from (or to be resolved against)
    /// `scene_path`, whose text was `text` (for error locations).
    ///
    /// # Errors
    /// Any scene file error.
    pub fn from_desc(
        desc: SceneDesc,
        scene_path: &Path,
        text: &str,
        options: RendererOptions,
    ) -> Result<Self, EngineError> {
        options.settings.validate()?;
        let LoadedScene { scene, desc, material_notes, mesh_sources } = build_scene(desc, scene_path, text)?;
        let base = scene_path.parent().unwrap_or(Path::new(".")).to_path_buf();
        let materials = desc
            .materials
            .values()
            .zip(material_notes)
            .map(|(m, note)| MaterialSlot {
                origin: match m.get_ref() {
                    MaterialDesc::Merl { file } => BrdfOrigin::File(resolve(&base, file)),
                    _ => BrdfOrigin::Analytic,
                },
                note,
                table: None,
                windowed: BTreeMap::new(),
            })
            .collect();
        let n = scene.geometry().positions().len();
        Ok(Self {
            scene,
            desc,
            mesh_sources,
            scene_path: scene_path.to_path_buf(),
            options,
            materials,
            visibility: None,
            planes: Vec::new(),
            visibility_file: None,
            visibility_notes: Vec::new(),
            plane_checks: Vec::new(),
            gaunt: BTreeMap::new(),
            view: None,
            frustum: None,
            cache: LightCache::new(),
            unshadowed: LightCache::new(),
            pool: ScratchPool::new(),
            radiance: vec![[0.0; 3]; n],
            shaded: Vec::new(),
            pixel_image: Image::new(0, 0),
            last_shading: None,
            table_notes: Vec::new(),
        })
    }

    /// A second renderer of the same scene for another client (the viewer's
    /// sessions, a Python object per thread): it shares everything
    /// immutable and expensive — geometry and BVH, shading mesh, visibility,
    /// BRDF tables, Gaunt tables, and the primary hits of the current camera
    /// — through `Arc`s, and starts with its own camera, lights and materials
    /// (copies of this one's) and an empty light cache. Changing one never
    /// changes the other.
    #[must_use]
    pub fn fork(&self) -> Self {
        Self {
            scene: self.scene.clone(),
            desc: self.desc.clone(),
            mesh_sources: self.mesh_sources.clone(),
            scene_path: self.scene_path.clone(),
            options: self.options.clone(),
            materials: self.materials.clone(),
            visibility: self.visibility.clone(),
            planes: self.planes.clone(),
            // A fork never writes the cache.
            visibility_file: None,
            visibility_notes: Vec::new(),
            plane_checks: self.plane_checks.clone(),
            gaunt: self.gaunt.clone(),
            view: self.view.clone(),
            frustum: self.frustum.clone(),
            cache: LightCache::new(),
            unshadowed: LightCache::new(),
            pool: ScratchPool::new(),
            radiance: vec![[0.0; 3]; self.scene.shading().len()],
            shaded: Vec::new(),
            pixel_image: Image::new(0, 0),
            last_shading: None,
            table_notes: Vec::new(),
        }
    }

    /// The scene (geometry, materials, lights, camera).
    #[must_use]
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// The static geometry.
    #[must_use]
    pub fn geometry(&self) -> &Arc<Geometry> {
        self.scene.geometry()
    }

    /// The description the scene was built from.
    #[must_use]
    pub fn desc(&self) -> &SceneDesc {
        &self.desc
    }

    /// The `[[meshes]]` entry each mesh of the geometry comes from (an
    /// OBJ's `usemtl` groups are meshes of their own).
    #[must_use]
    pub fn mesh_sources(&self) -> &[usize] {
        &self.mesh_sources
    }

    /// The scene file.
    #[must_use]
    pub fn scene_path(&self) -> &Path {
        &self.scene_path
    }

    /// One line per material saying what it is (stand-ins say so).
    #[must_use]
    pub fn material_notes(&self) -> Vec<String> {
        self.materials.iter().map(|m| m.note.clone()).collect()
    }

    /// One line per light with scene geometry behind it
    /// (`Scene::geometry_behind_lights`), naming the mesh: there the
    /// visibility definition matters (to infinity, that geometry darkens
    /// what the light lights; physical, the light's plane layer is needed).
    #[must_use]
    pub fn light_warnings(&self) -> Vec<String> {
        self.scene
            .geometry_behind_lights()
            .iter()
            .filter(|b| needs_plane_visibility(&self.scene.lights()[b.light], self.geometry()))
            .map(|b| {
                let entry = self.mesh_sources.get(b.mesh).copied().unwrap_or(b.mesh);
                let g = self.scene.geometry();
                let material = g
                    .mesh_vertex_ranges()
                    .get(b.mesh)
                    .and_then(|r| g.vertex_materials().get(r.start))
                    .and_then(|&i| self.scene.materials().get(i as usize))
                    .map_or(String::new(), |m| format!(", material `{}`", m.name));
                let mesh = self.desc.meshes.get(entry).map_or_else(
                    || format!("mesh {}{material}", entry + 1),
                    |m| format!("mesh {} ({}{material})", entry + 1, m.get_ref().file.get_ref().display()),
                );
                let light = &self.scene.lights()[b.light];
                let where_ = if b.distance <= COPLANAR_FRACTION * light.area().sqrt() {
                    "in the light's own plane (is the light's polygon part of the mesh?)".to_string()
                } else {
                    format!("{:.3} behind its plane", b.distance)
                };
                let consequence = match self.options.settings.reference.visibility {
                    Visibility::ToLight => {
                        "its visibility stops at its plane (`precompute` adds the trees and SH visibility of that \
plane to the cache; a light moved to another plane gets them at its first frame)"
                    }
                    Visibility::ToInfinity => {
                        "with visibility to infinity (`--visibility infinity`) that geometry blocks this light \
and what it lights renders too dark"
                    }
                };
                format!("light {} has geometry behind it: {mesh}, {where_}; {consequence}", b.light + 1)
            })
            .collect()
    }

    /// What happened to the BRDF tables loaded since the last call.
    pub fn take_table_notes(&mut self) -> Vec<TableNote> {
        std::mem::take(&mut self.table_notes)
    }

    // ---- changes ----

    /// The settings the next frame is rendered with.
    #[must_use]
    pub fn settings(&self) -> &RenderSettings {
        &self.options.settings
    }

    /// Applies a change of lights, camera, materials or settings and says
    /// what it invalidated (module docs). The change is checked whole before
    /// anything changes: an invalid one changes nothing.
    ///
    /// # Errors
    /// Invalid settings (naming the field), an empty light list, an unknown
    /// material or an invalid material description.
    pub fn apply(&mut self, change: Change) -> Result<Invalidated, EngineError> {
        let old = self.options.settings;
        let settings = old.changed_by(&change);
        settings.validate()?;
        let Change { lights, camera, materials, .. } = change;
        if lights.as_ref().is_some_and(Vec::is_empty) {
            return Err(polylight_core::scene::SceneError::NoLights.into());
        }
        let materials = materials
            .into_iter()
            .map(|(name, desc)| self.build_material(&name, desc))
            .collect::<Result<Vec<_>, _>>()?;
        // Nothing below fails.
        let mut done = Invalidated::default();
        if let Some(lights) = lights {
            let polygons_changed = self.scene.lights().len() != lights.len()
                || self
                    .scene
                    .lights()
                    .iter()
                    .zip(&lights)
                    .any(|(a, b)| a.vertices() != b.vertices() || a.two_sided() != b.two_sided());
            self.scene.set_lights(lights)?;
            done.light_cache |= polygons_changed;
            done.view = true;
        }
        if let Some(camera) = camera
            && *self.scene.camera() != camera
        {
            self.scene.set_camera(camera);
            self.drop_view();
            done.primary_hits = true;
        }
        if settings.film != old.film {
            self.drop_view();
            done.primary_hits = true;
        }
        for built in materials {
            self.install_material(built)?;
            done.brdf_tables = true;
        }
        // The light cache is keyed by method, order and light polygons, so
        // it notices these changes itself; this says what they cost.
        done.light_cache |= settings.method != old.method || settings.order != old.order;
        if settings.reference.visibility != old.reference.visibility {
            // The light cache is not keyed by the visibility definition.
            self.cache.invalidate();
            self.unshadowed.invalidate();
            done.light_cache = true;
        }
        done.view |= settings != old;
        self.options.settings = settings;
        Ok(done)
    }

    /// Replaces the lights: [`Self::apply`] of `Change { lights, .. }`. A
    /// change of polygons recomputes the light step at the next frame; a
    /// change of radiance only the view step.
    ///
    /// # Errors
    /// An empty list.
    pub fn set_lights(&mut self, lights: Vec<PolygonLight>) -> Result<Invalidated, EngineError> {
        self.apply(Change { lights: Some(lights), ..Change::default() })
    }

    /// The image formation's pixel filter and samples.
    #[must_use]
    pub fn film(&self) -> &FilmSettings {
        &self.options.settings.film
    }

    /// Replaces the pixel filter or samples per pixel: [`Self::apply`] of
    /// `Change { film, .. }`. The next frame traces new primary hits (the
    /// light cache stays valid).
    ///
    /// # Errors
    /// Invalid film settings.
    pub fn set_film(&mut self, film: FilmSettings) -> Result<Invalidated, EngineError> {
        self.apply(Change { film: Some(film), ..Change::default() })
    }

    /// Replaces the camera: [`Self::apply`] of `Change { camera, .. }`. The
    /// next frame traces new primary hits and computes the light step only
    /// of points it did not see before.
    pub fn set_camera(&mut self, camera: Camera) -> Invalidated {
        self.apply(Change { camera: Some(camera), ..Change::default() }).expect("a camera change cannot fail")
    }

    /// Replaces material `name` by the description `desc` (paths relative
    /// to the scene file's folder): [`Self::apply`] of `Change { materials,
    /// .. }`. Its BRDF table is projected (or loaded from the cache) at the
    /// next frame; the light cache stays valid.
    ///
    /// # Errors
    /// An unknown material name or an invalid description.
    pub fn set_material(&mut self, name: &str, desc: MaterialDesc) -> Result<Invalidated, EngineError> {
        self.apply(Change { materials: BTreeMap::from([(name.to_string(), desc)]), ..Change::default() })
    }

    /// A material built from `desc`, not yet installed.
    fn build_material(&self, name: &str, desc: MaterialDesc) -> Result<BuiltMaterial, EngineError> {
        let index = self
            .desc
            .materials
            .keys()
            .position(|k| k == name)
            .ok_or_else(|| EngineError::NoSuchMaterial(name.to_string()))?;
        let base = self.scene_path.parent().unwrap_or(Path::new(".")).to_path_buf();
        let brdf = build_brdf(&desc, name, &|p| resolve(&base, p))
            .map_err(|reason| EngineError::Material { material: name.to_string(), reason })?;
        let origin = match &desc {
            MaterialDesc::Merl { file } => BrdfOrigin::File(resolve(&base, file)),
            _ => BrdfOrigin::Analytic,
        };
        let note = material_note(name, &desc, brdf.as_ref());
        Ok(BuiltMaterial {
            index,
            material: Material { name: name.to_string(), brdf },
            slot: MaterialSlot { origin, note, table: None, windowed: BTreeMap::new() },
            desc,
        })
    }

    fn install_material(&mut self, built: BuiltMaterial) -> Result<(), EngineError> {
        let BuiltMaterial { index, material, slot, desc } = built;
        let name = material.name.clone();
        self.scene.set_material(index, material)?;
        self.materials[index] = slot;
        if let Some(m) = self.desc.materials.get_mut(&name) {
            *m.get_mut() = desc;
        }
        Ok(())
    }

    /// Where the BRDF table cache of material `name` lives.
    #[must_use]
    pub fn brdf_cache_path(&self, name: &str) -> PathBuf {
        let stem = self.scene_path.file_stem().map_or_else(|| "scene".into(), |s| s.to_string_lossy().into_owned());
        let file = format!("{stem}.{name}.brdfsh");
        match &self.options.cache_dir {
            Some(d) => d.join(file),
            None => self.scene_path.with_file_name(file),
        }
    }

    /// Makes sure every material has a BRDF table of at least `order`
    /// (loaded from its cache file, or projected and cached), reporting
    /// projection progress (one unit per view bin).
    ///
    /// # Errors
    /// An unreadable MERL file, invalid settings, or an unwritable cache.
    pub fn ensure_brdf_tables(&mut self, order: usize, progress: &dyn Progress) -> Result<(), EngineError> {
        let settings = ProjectionSettings { order, bins: self.options.brdf_bins, ..ProjectionSettings::default() };
        for (k, material) in self.scene.materials().iter().enumerate() {
            if self.materials[k].table.as_ref().is_some_and(|t| t.order() >= order) {
                continue;
            }
            let cache = self.brdf_cache_path(&material.name);
            let source = match &self.materials[k].origin {
                BrdfOrigin::File(path) => BrdfSource::File { path, lookup: MerlLookup::Nearest },
                BrdfOrigin::Analytic => BrdfSource::Analytic(material.brdf.as_ref()),
            };
            let t = Instant::now();
            let (table, outcome) = load_or_project(&cache, source, material.brdf.as_ref(), settings, progress)
                .map_err(|source| EngineError::Brdf { material: material.name.clone(), source })?;
            self.table_notes.push(TableNote {
                material: material.name.clone(),
                order: table.order(),
                bins: table.bins(),
                outcome,
                seconds: t.elapsed().as_secs_f64(),
                cache,
            });
            self.materials[k].table = Some(Arc::new(table));
            self.materials[k].windowed.clear();
        }
        Ok(())
    }

    /// The BRDF tables of the materials, if all are loaded.
    #[must_use]
    pub fn brdf_tables(&self) -> Option<Vec<Arc<BrdfShTable>>> {
        self.materials.iter().map(|m| m.table.clone()).collect()
    }

    /// The tables the view step of order `order` reads: each material's
    /// table with its ringing view bins windowed to a non-negative
    /// reconstruction at that order (`polylight_core::brdf::window`; made
    /// once per material and order), or the tables as projected when
    /// `RenderSettings::brdf_window` is off.
    ///
    /// # Panics
    /// If a table is not loaded ([`Self::ensure_brdf_tables`]).
    fn view_tables(&mut self, order: usize) -> Vec<Arc<BrdfShTable>> {
        let window = self.options.settings.brdf_window;
        self.materials
            .iter_mut()
            .map(|m| {
                let table = m.table.clone().expect("tables ensured");
                if !window {
                    return table;
                }
                m.windowed.entry(order).or_insert_with(|| Arc::new(non_negative_window(&table, order).0)).clone()
            })
            .collect()
    }

    // ---- visibility ----

    /// The key of a precomputation of input points `range` with `settings`
    /// (and, for a whole-scene cache, `refine`) of this scene: a cache made
    /// from anything else is stale.
    #[must_use]
    pub fn visibility_key(
        &self,
        settings: PrecomputeSettings,
        refine: Option<RefineSettings>,
        range: Range<usize>,
    ) -> VisibilityKey {
        let g = self.geometry();
        let origins = scene_ray_origins(g);
        let key =
            VisibilityKey::new(settings, occluder_hash(g.positions(), g.triangles()), &origins, g.normals(), range);
        let versions = [key.versions[0], if refine.is_some() { REFINE_VERSION } else { 0 }];
        VisibilityKey { refine, versions, ..key }
    }

    /// The plane layers loaded or computed so far (`visibility::light_plane`).
    #[must_use]
    pub fn loaded_plane_layers(&self) -> &[Arc<PlaneLayer>] {
        &self.planes
    }

    /// The loaded visibility, if any.
    #[must_use]
    pub fn visibility(&self) -> Option<&Arc<Precomputed>> {
        self.visibility.as_ref()
    }

    /// Uses `pre` (which must cover every shading point) for the next frames.
    ///
    /// # Errors
    /// Visibility for another number of points.
    pub fn set_visibility(&mut self, pre: Arc<Precomputed>) -> Result<(), EngineError> {
        let n = self.scene.shading().len();
        if pre.trees.num_vertices() != n {
            return Err(polylight_core::render::RenderError::PointCount {
                what: "the precomputed visibility",
                expected: n,
                found: pre.trees.num_vertices(),
            }
            .into());
        }
        self.visibility = Some(pre);
        self.planes.clear();
        self.visibility_file = None;
        self.cache.invalidate();
        self.unshadowed.invalidate();
        Ok(())
    }

    /// Replaces the shading mesh and its visibility together (a refinement
    /// of this scene's geometry).
    ///
    /// # Errors
    /// A mesh of other geometry, or visibility of another number of points.
    pub fn set_shading(&mut self, shading: Arc<ShadingMesh>, pre: Arc<Precomputed>) -> Result<(), EngineError> {
        if pre.trees.num_vertices() != shading.len() {
            return Err(EngineError::Settings(format!(
                "{} trees for {} shading points",
                pre.trees.num_vertices(),
                shading.len()
            )));
        }
        self.scene.set_shading(shading)?;
        self.radiance = vec![[0.0; 3]; self.scene.shading().len()];
        self.drop_view();
        self.visibility = None;
        self.set_visibility(pre)
    }

    /// Loads precomputed visibility (and, for a refined cache, the shading
    /// mesh) from `path`, rejecting it unless it was made for this scene's
    /// geometry and points — with `settings` and `refine`, if given (else
    /// with whatever it records). Never computes it.
    ///
    /// # Errors
    /// A missing, stale, foreign or corrupt cache.
    pub fn load_visibility(
        &mut self,
        path: &Path,
        settings: Option<(PrecomputeSettings, Option<RefineSettings>)>,
    ) -> Result<VisibilityKey, EngineError> {
        if !path.exists() {
            return Err(EngineError::NoVisibilityCache { path: path.to_path_buf(), scene: self.scene_path.clone() });
        }
        let n = self.geometry().positions().len();
        // Without settings, take the stored ones, but still check geometry
        // and points.
        let (pre, key, parts, planes) = read_bspvt_cache_checked(path, |stored| {
            let (settings, refine) = settings.unwrap_or((stored.settings, stored.refine));
            stored.serves(&self.visibility_key(settings, refine, 0..n))
        })?;
        let shading = match parts {
            Some(parts) => ShadingMesh::from_parts(self.geometry(), parts).map_err(|reason| {
                EngineError::VisibilityCache(BspvtCacheError::Malformed { path: path.to_path_buf(), reason })
            })?,
            None => ShadingMesh::identity(self.geometry()),
        };
        self.set_shading(Arc::new(shading), Arc::new(pre))?;
        self.planes = planes.into_iter().map(Arc::new).collect();
        self.visibility_file = Some((path.to_path_buf(), key.refine));
        Ok(key)
    }

    /// The visibility cache `polylight precompute` writes for this scene by
    /// default: the scene file with extension `.bspvt`.
    #[must_use]
    pub fn default_cache_path(&self) -> PathBuf {
        Self::default_cache_path_of(&self.scene_path)
    }

    /// [`Self::default_cache_path`] of the scene file `scene`, before it is
    /// opened.
    #[must_use]
    pub fn default_cache_path_of(scene: &Path) -> PathBuf {
        scene.with_extension("bspvt")
    }

    /// Makes sure frames of `settings` have the visibility they need
    /// (call it before [`Self::apply`]ing them, so that a failure changes
    /// nothing): an SH method that needs visibility loads it from `cache`
    /// when given, else from [`Self::default_cache_path`] unless visibility
    /// is already loaded; the per-vertex reference with a `cache` installs
    /// that cache's (possibly refined) shading mesh; everything else needs
    /// nothing. Never computes.
    ///
    /// # Errors
    /// [`EngineError::LoadVisibility`] (with what to run) or
    /// [`EngineError::LoadShadingMesh`]: a missing, stale or corrupt cache.
    pub fn load_visibility_for(&mut self, settings: &RenderSettings, cache: Option<&Path>) -> Result<(), EngineError> {
        if settings.method == Method::Reference {
            let Some(path) = cache.filter(|_| settings.per_vertex) else { return Ok(()) };
            return self
                .load_visibility(path, None)
                .map(|_| ())
                .map_err(|e| EngineError::LoadShadingMesh { path: path.to_path_buf(), source: Box::new(e) });
        }
        if !settings.method.needs_visibility() || (cache.is_none() && self.visibility.is_some()) {
            return Ok(());
        }
        let path = cache.map_or_else(|| self.default_cache_path(), Path::to_path_buf);
        self.load_visibility(&path, None).map(|_| ()).map_err(|e| EngineError::LoadVisibility {
            path,
            scene: self.scene_path.clone(),
            source: Box::new(e),
        })
    }

    /// Writes the current visibility (and shading mesh, when refined) to
    /// `path` under its key, atomically.
    ///
    /// # Errors
    /// No visibility loaded, or a write failure.
    pub fn write_visibility(&self, path: &Path, refine: Option<RefineSettings>) -> Result<(), EngineError> {
        let pre = self.visibility.as_ref().ok_or(EngineError::NoVisibility { method: ShMethod::Bspvt })?;
        let n = self.geometry().positions().len();
        let key = self.visibility_key(pre.settings, refine.filter(|_| self.scene.shading().is_refined()), 0..n);
        let shading = self.scene.shading();
        let parts = shading.is_refined().then(|| shading.parts());
        let planes: Vec<PlaneLayer> = self.planes.iter().map(|p| (**p).clone()).collect();
        write_bspvt_cache(path, pre, &key, parts.as_ref(), &planes)?;
        Ok(())
    }

    /// Precomputes the visibility of input points `range` (cube maps, trees,
    /// SH visibility), reporting one progress unit per point; cancellable
    /// through `progress`. Does not install it (see
    /// [`Self::set_visibility`]).
    ///
    /// # Errors
    /// Invalid settings or a range outside the input points; cancellation.
    pub fn precompute(
        &self,
        settings: &PrecomputeSettings,
        range: Range<usize>,
        progress: &dyn Progress,
    ) -> Result<(Precomputed, VisibilityKey), EngineError> {
        let g = self.geometry();
        let n = g.positions().len();
        if range.start > range.end || range.end > n {
            return Err(EngineError::Settings(format!("point range {range:?} is outside the {n} points")));
        }
        let origins = scene_ray_origins(g);
        let pre = precompute_points(g, &origins, g.normals(), range.clone(), settings, progress)?;
        Ok((pre, self.visibility_key(*settings, None, range)))
    }

    /// Loads the visibility of `settings` (and `refine`) from `path`, or —
    /// when the file is missing or stale — computes it
    /// ([`Self::compute_visibility`]). Returns whether the cache was used
    /// and, if not, why and how long it took. What `polylight precompute`
    /// (without `--force`), Python's `Scene.precompute` and the viewer do.
    ///
    /// # Errors
    /// Precomputation or write failures (an unusable cache is replaced, not an error).
    pub fn ensure_visibility(
        &mut self,
        path: &Path,
        settings: &PrecomputeSettings,
        refine: Option<RefineSettings>,
        progress: &dyn Progress,
    ) -> Result<VisibilityOutcome, EngineError> {
        let refine = self.with_tessellation(refine);
        let stale = match self.load_visibility(path, Some((*settings, refine))) {
            Ok(_) => {
                // A valid cache may lack the layers of the current lights
                // (a merged one, or lights moved since): add them.
                self.plane_layers(progress)?;
                return Ok(VisibilityOutcome::Cached);
            }
            Err(EngineError::NoVisibilityCache { .. }) => None,
            Err(e) => Some(e.to_string()),
        };
        let seconds = self.compute_visibility(path, settings, refine, progress)?;
        Ok(VisibilityOutcome::Computed { seconds, replaced: stale })
    }

    /// Precomputes the visibility of every input point with `settings`
    /// (reusing loaded input trees of the same settings), refines the
    /// shading mesh with `refine`, writes the cache to `path` atomically and
    /// uses it; returns the seconds of the computation. Progress: a stage of
    /// input points, then one per refinement round.
    ///
    /// # Errors
    /// Invalid settings, precomputation or write failures, cancellation.
    pub fn compute_visibility(
        &mut self,
        path: &Path,
        settings: &PrecomputeSettings,
        refine: Option<RefineSettings>,
        progress: &dyn Progress,
    ) -> Result<f64, EngineError> {
        let refine = self.with_tessellation(refine);
        if let Some(r) = &refine {
            r.validate()?;
        }
        let n = self.geometry().positions().len();
        let t = Instant::now();
        let unrefined = match &self.visibility {
            // Reuse loaded input trees of the same settings.
            Some(v) if !self.scene.shading().is_refined() && v.settings == *settings => Arc::clone(v),
            _ => {
                progress.stage("points", n as u64);
                Arc::new(self.precompute(settings, 0..n, progress)?.0)
            }
        };
        self.set_shading(Arc::new(ShadingMesh::identity(self.geometry())), unrefined)?;
        if let Some(r) = refine {
            self.refine(&r, progress)?;
        }
        self.plane_layers(progress)?;
        let seconds = t.elapsed().as_secs_f64();
        self.write_visibility(path, refine)?;
        self.visibility_file = Some((path.to_path_buf(), refine));
        Ok(seconds)
    }

    /// The refinement `refine` with this scene's tessellation: when the
    /// input mesh has faces too large for per-point shading
    /// ([`needs_tessellation`]), `refine` (or, without it, a refinement of
    /// tessellation alone, [`DEFAULT_TESSELLATION_POINTS`] points at most)
    /// gets the edge length [`default_max_edge`] of the scene's bounding box
    /// unless it sets its own. Finely meshed scenes (the paper's) are left as
    /// they are. What [`Self::ensure_visibility`] and
    /// [`Self::compute_visibility`] refine with.
    #[must_use]
    pub fn with_tessellation(&self, refine: Option<RefineSettings>) -> Option<RefineSettings> {
        if refine.is_some_and(|r| r.max_edge.is_some()) {
            return refine;
        }
        let g = self.geometry();
        let (lo, hi) = g
            .positions()
            .iter()
            .fold((glam::DVec3::INFINITY, glam::DVec3::NEG_INFINITY), |(lo, hi), p| (lo.min(*p), hi.max(*p)));
        let diagonal = (hi - lo).length();
        if !needs_tessellation(longest_edge(g.positions(), g.triangles()), diagonal) {
            return refine;
        }
        let max_edge = default_max_edge(diagonal);
        let n = g.positions().len();
        Some(match refine {
            Some(r) => RefineSettings { max_edge: Some(max_edge), ..r },
            None => RefineSettings::tessellation(max_edge, n + DEFAULT_TESSELLATION_POINTS),
        })
    }

    /// The default point budget of a refinement (`precompute --refine`,
    /// Python's `refine=True`): twice the input points, or, for a scene that
    /// is tessellated, the input's plus [`DEFAULT_TESSELLATION_POINTS`], so
    /// that the tessellation is not cut short.
    #[must_use]
    pub fn default_refine_budget(&self) -> usize {
        let n = self.geometry().positions().len();
        if self.with_tessellation(None).is_some() { n + DEFAULT_TESSELLATION_POINTS } else { 2 * n }
    }

    /// Precomputes shard `shard` of `shards` of the input points (a
    /// contiguous range of whole chunks, `shard_range`): the part that
    /// [`merge_parts`] joins, under the key of that range.
    ///
    /// # Errors
    /// `shard ≥ shards`, invalid settings, cancellation.
    pub fn precompute_shard(
        &self,
        settings: &PrecomputeSettings,
        shard: usize,
        shards: usize,
        progress: &dyn Progress,
    ) -> Result<(Precomputed, VisibilityKey), EngineError> {
        if shard >= shards {
            return Err(EngineError::Settings(format!("shard {shard} of {shards}: expected 0 ≤ shard < shards")));
        }
        let range = shard_range(shard, shards, self.geometry().positions().len());
        progress.stage("points", range.len() as u64);
        self.precompute(settings, range, progress)
    }

    /// Installs merged parts ([`merge_parts`]) as this scene's visibility:
    /// checks that they were made with `settings` for this scene's geometry
    /// and points, writes the cache to `path` atomically and uses it.
    ///
    /// # Errors
    /// [`EngineError::Merge`] naming what differs; write failures.
    pub fn install_merged(
        &mut self,
        merged: (Precomputed, VisibilityKey),
        settings: &PrecomputeSettings,
        path: &Path,
    ) -> Result<(), EngineError> {
        let (pre, key) = merged;
        let n = self.geometry().positions().len();
        let expected = self.visibility_key(*settings, None, 0..n);
        if key.settings != expected.settings {
            return Err(EngineError::Merge(format!(
                "the parts were precomputed with {}, but {} is required",
                key.settings, expected.settings
            )));
        }
        key.serves(&expected).map_err(|why| {
            EngineError::Merge(format!("the parts are not of this scene ({}): {why}", self.scene_path.display()))
        })?;
        write_bspvt_cache(path, &pre, &key, None, &[])?;
        self.set_shading(Arc::new(ShadingMesh::identity(self.geometry())), Arc::new(pre))?;
        self.visibility_file = Some((path.to_path_buf(), None));
        Ok(())
    }

    /// Refines the shading mesh where per-vertex shading cannot be
    /// interpolated (`polylight_core::mesh::refine`): rounds of the criterion on
    /// every edge, longest-edge bisection of the triangles it marks, and
    /// trees for the new points, until no edge exceeds the threshold, the
    /// point budget is spent or `settings.max_rounds` rounds ran. Needs the
    /// visibility of the current points; installs the refined mesh and its
    /// visibility.
    ///
    /// # Errors
    /// No visibility loaded; precomputation failures or cancellation.
    pub fn refine(&mut self, settings: &RefineSettings, progress: &dyn Progress) -> Result<RefineReport, EngineError> {
        let pre = (**self.visibility.as_ref().ok_or(EngineError::NoVisibility { method: ShMethod::Bspvt })?).clone();
        let g = Arc::clone(self.geometry());
        let mesh = (**self.scene.shading()).clone();
        let mut signatures = Signatures::new();
        if settings.mode == RefineMode::Visibility {
            signatures.extend_from(&pre.trees, 0);
        }
        let mut report = RefineReport { points_before: mesh.len(), ..RefineReport::default() };
        let signatures = (settings.mode == RefineMode::Visibility).then_some(&mut signatures);
        let mut grown = Grown { geometry: &g, mesh, pre, signatures, progress };
        if let Some(max_edge) = settings.max_edge {
            for _ in 0..MAX_TESSELLATION_ROUNDS {
                let marked = triangles_longer_than(&grown.mesh, max_edge);
                match grown.round(&marked, settings.max_points, "tessellated points")? {
                    0 => break,
                    added => report.tessellated += added,
                }
            }
        }
        for _ in 0..settings.max_rounds {
            let marked = match &grown.signatures {
                Some(s) => triangles_to_refine(&grown.mesh, s, settings),
                None => triangles_by_size(&grown.mesh),
            };
            let cap = round_cap(settings.mode, grown.mesh.len(), settings.max_points);
            if grown.round(&marked, cap, "refined points")? == 0 {
                break;
            }
            report.rounds += 1;
        }
        let Grown { mesh, pre, .. } = grown;
        report.points_after = mesh.len();
        self.set_shading(Arc::new(mesh), Arc::new(pre))?;
        Ok(report)
    }

    // ---- frames ----

    /// The Gaunt table of `order` (built once per order).
    fn gaunt(&mut self, order: usize) -> Arc<GauntTable> {
        Arc::clone(self.gaunt.entry(order).or_insert_with(|| Arc::new(GauntTable::new(order))))
    }

    /// Builds the order-dependent SH tables of `order` (the Gaunt table of
    /// the Wang et al. baseline) now rather than in the first frame of that
    /// order; forks made afterwards share them. (BRDF tables:
    /// [`Self::ensure_brdf_tables`].)
    pub fn ensure_sh_tables(&mut self, order: usize) {
        self.gaunt(order);
    }

    /// The light-step kernel of `method` at `order`, with its data.
    fn kernel<'a>(
        visibility: Option<LightVisibility<'a>>,
        gaunt: &'a GauntTable,
        method: ShMethod,
        order: usize,
    ) -> Result<LightKernel<'a>, EngineError> {
        LightKernel::new(method, MethodData { visibility, gaunt }, order).map_err(|missing| match missing {
            MissingData::Visibility => EngineError::NoVisibility { method },
            MissingData::ShVisibility { order, have } => EngineError::NoShVisibility { order, have },
        })
    }

    /// The plane layer each light reads (`visibility::light_plane`): `None`
    /// for a light whose rays to infinity are its physical visibility (nothing
    /// behind it) or when the settings ask for rays to infinity; else the
    /// layer of its plane — loaded with the cache, or computed now
    /// (reporting one progress stage) and added to the cache file the
    /// visibility came from, atomically. At most [`MAX_PLANE_LAYERS`] are
    /// kept: a new one replaces the oldest that no light reads. A cache file
    /// that cannot be rewritten is no error: the layers stay in memory, and
    /// [`Self::take_visibility_notes`] says why they were not saved. Without
    /// loaded visibility, no layers.
    ///
    /// # Errors
    /// Precomputation failures or cancellation.
    pub fn plane_layers(&mut self, progress: &dyn Progress) -> Result<Vec<Option<Arc<PlaneLayer>>>, EngineError> {
        let Some(base) = self.visibility.clone() else { return Ok(Vec::new()) };
        if self.options.settings.reference.visibility == Visibility::ToInfinity {
            return Ok(vec![None; self.scene.lights().len()]);
        }
        let mut out = Vec::with_capacity(self.scene.lights().len());
        let mut added = false;
        for light in self.scene.lights().to_vec() {
            let plane = LightPlane::of(&light);
            if !self.needs_plane(&light, plane) {
                out.push(None);
                continue;
            }
            if let Some(layer) = self.planes.iter().find(|p| p.plane.same_as(&plane)) {
                out.push(Some(Arc::clone(layer)));
                continue;
            }
            let shading = self.scene.shading();
            let origins = shading.ray_origins();
            let input = VertexInput { origins: &origins, normals: shading.normals() };
            let visibility = precompute_plane_layer(self.geometry(), input, plane, &base.settings, progress)?;
            let layer = Arc::new(PlaneLayer { plane, visibility });
            if self.planes.len() >= MAX_PLANE_LAYERS {
                let read = |p: &Arc<PlaneLayer>| out.iter().flatten().any(|l| Arc::ptr_eq(l, p));
                if let Some(oldest) = self.planes.iter().position(|p| !read(p)) {
                    self.planes.remove(oldest);
                }
            }
            self.planes.push(Arc::clone(&layer));
            out.push(Some(layer));
            added = true;
        }
        if added
            && let Some((path, refine)) = self.visibility_file.clone()
            && let Err(e) = self.write_visibility(&path, refine)
        {
            self.visibility_notes.push(format!(
                "the light's plane layer could not be added to {}: {e}; it is kept for this session",
                path.display()
            ));
            self.visibility_file = None;
        }
        Ok(out)
    }

    /// [`needs_plane_visibility`] of `light` (whose plane is `plane`),
    /// remembered per plane: the geometry never changes, and the test scans
    /// every vertex, which a light drag would otherwise pay every frame.
    fn needs_plane(&mut self, light: &PolygonLight, plane: LightPlane) -> bool {
        if let Some(&(_, needs)) = self.plane_checks.iter().find(|(p, _)| p.same_as(&plane)) {
            return needs;
        }
        let needs = needs_plane_visibility(light, self.geometry());
        if self.plane_checks.len() >= MAX_PLANE_CHECKS {
            self.plane_checks.remove(0);
        }
        self.plane_checks.push((plane, needs));
        needs
    }

    /// What happened to the visibility cache file since the last call (a
    /// plane layer that could not be saved).
    pub fn take_visibility_notes(&mut self) -> Vec<String> {
        std::mem::take(&mut self.visibility_notes)
    }

    /// Traces the primary hits of the current camera if they are not cached.
    /// Returns the seconds it took (0 when cached).
    ///
    /// # Errors
    /// Invalid film settings.
    pub fn ensure_view(&mut self) -> Result<f64, EngineError> {
        if self.view.is_some() {
            return Ok(0.0);
        }
        let t = Instant::now();
        let hits = PrimaryHits::trace(&self.scene, &self.options.settings.film)?;
        let sm = self.scene.shading();
        let visible = hits
            .visible_vertices(sm.triangles(), sm.len())
            .iter()
            .enumerate()
            .filter_map(|(v, &seen)| seen.then_some(v as u32))
            .collect();
        self.view = Some(Arc::new(View { hits, plan: std::sync::OnceLock::new(), visible }));
        Ok(t.elapsed().as_secs_f64())
    }

    /// Finds the points of the current camera's frustum
    /// ([`PointSet::Frustum`]) if they are not cached. Returns the seconds it
    /// took (0 when cached).
    fn ensure_frustum(&mut self) -> f64 {
        if self.frustum.is_some() {
            return 0.0;
        }
        let t = Instant::now();
        let points = ShadingPoints::of(&self.scene);
        let set = frustum_points(points, self.scene.shading().triangles(), self.scene.camera());
        self.frustum = Some(Arc::new(set));
        t.elapsed().as_secs_f64()
    }

    /// The points (vertices) the current camera sees, in increasing order.
    ///
    /// # Errors
    /// Invalid film settings.
    pub fn visible_points(&mut self) -> Result<&[u32], EngineError> {
        self.ensure_view()?;
        Ok(&self.view.as_ref().expect("just traced").visible)
    }

    /// Forgets the primary hits and the image of the last frame.
    fn drop_view(&mut self) {
        self.view = None;
        self.frustum = None;
        self.last_shading = None;
    }

    /// Forgets the light cache, so the next frame runs the light step of
    /// every visible point (as after a light move; benchmarks time it).
    pub fn invalidate_light_cache(&mut self) {
        self.cache.invalidate();
        self.unshadowed.invalidate();
    }

    /// Renders the SH part of a frame of the current settings' SH method and
    /// order, incrementally: primary hits (if the camera or film changed),
    /// BRDF tables (if missing), the light step of the visible points not in
    /// the light cache, and the view step of every visible point (per point,
    /// or per pixel in the pixel shading modes). Read the image with
    /// [`Self::image_into`]; [`Self::render`] does both.
    ///
    /// # Errors
    /// The reference as method ([`Self::render`] renders it), missing
    /// precomputed data for the method, or BRDF table failures.
    pub fn frame(&mut self) -> Result<FrameStats, EngineError> {
        let RenderSettings { method: render_method, order, shading, reference, shadow_rays, .. } =
            self.options.settings;
        let method = render_method.light_method().ok_or(EngineError::NotIncremental)?;
        let frustum_mode = self.options.points == PointSet::Frustum && shading.samples().is_none();
        let primary_s = if frustum_mode { self.ensure_frustum() } else { self.ensure_view()? };
        self.ensure_brdf_tables(order, &NoProgress)?;
        let t = Instant::now();
        let layers = if render_method.needs_visibility() { self.plane_layers(&NoProgress)? } else { Vec::new() };
        let planes_s = t.elapsed().as_secs_f64();
        let gaunt = self.gaunt(order);
        let tables = self.view_tables(order);
        let Self { scene, visibility, view, frustum, cache, unshadowed, pool, radiance, shaded, pixel_image, .. } =
            self;
        let (ids, away): (&[u32], &[u32]) = if frustum_mode {
            let f = frustum.as_ref().expect("just found");
            (&f.facing, &f.away)
        } else {
            (&view.as_ref().expect("just traced").visible, &[])
        };
        let points = ShadingPoints::of(scene);
        let layers: Vec<Option<&Precomputed>> = layers.iter().map(|l| l.as_deref().map(|l| &l.visibility)).collect();
        let light_visibility = visibility.as_deref().map(|base| LightVisibility { base, layers: &layers });
        let kernel = Self::kernel(light_visibility, &gaunt, method, order)?;
        let t = Instant::now();
        let mut light = light_step(points, scene.lights(), kernel, order, ids, cache, pool)?;
        if render_method == Method::Hybrid {
            let kernel = Self::kernel(None, &gaunt, ShMethod::Unshadowed, order)?;
            let u = light_step(points, scene.lights(), kernel, order, ids, unshadowed, pool)?;
            light = light + u;
        }
        let light_s = t.elapsed().as_secs_f64() + planes_s;
        let t = Instant::now();
        let eye = scene.camera().eye();
        let triangles = scene.shading().triangles();
        let rays = ShadowRays { rays: shadow_rays, seed: reference.seed, visibility: reference.visibility };
        // The ratio's unshadowed cache and what the hybrid trusts.
        let ratio = match render_method {
            Method::Ratio => Some((&*cache, RatioMode::Ratio)),
            Method::Hybrid => {
                let trees = light_visibility.ok_or(EngineError::NoVisibility { method: ShMethod::Bspvt })?;
                Some((&*unshadowed, RatioMode::Hybrid(&*cache, trees)))
            }
            Method::Reference | Method::Sh(_) => None,
        };
        let mut ratio_stats = RatioStats::default();
        match (shading.samples(), ratio) {
            (None, ratio) => {
                shaded.resize(ids.len(), [0.0; 3]);
                match ratio {
                    None => view_step(points, &tables, scene.lights(), cache, eye, ids, shaded)?,
                    Some((u, mode)) => {
                        ratio_stats =
                            ratio_view_step(scene, points, triangles, &tables, u, mode, eye, ids, &rays, shaded)?;
                    }
                }
                for (&v, s) in ids.iter().zip(shaded.iter()) {
                    radiance[v as usize] = *s;
                }
                for &v in away {
                    radiance[v as usize] = [0.0; 3];
                }
            }
            (Some(samples), None) => {
                let hits = &view.as_ref().expect("just traced").hits;
                pixel_view_step(points, triangles, &tables, scene.lights(), cache, eye, hits, samples, pixel_image)?;
            }
            (Some(samples), Some((u, mode))) => {
                let hits = &view.as_ref().expect("just traced").hits;
                ratio_stats = ratio_pixel_view_step(
                    scene,
                    points,
                    triangles,
                    &tables,
                    u,
                    mode,
                    eye,
                    hits,
                    samples,
                    &rays,
                    pixel_image,
                )?;
            }
        }
        let view_s = t.elapsed().as_secs_f64();
        self.last_shading = Some(shading);
        Ok(FrameStats {
            primary_s,
            light_s,
            view_s,
            gather_s: 0.0,
            visible_points: ids.len(),
            light_points: cache.last_computed(),
            light,
            ratio: ratio_stats,
        })
    }

    /// Renders a whole frame of the current settings: an SH frame
    /// ([`Self::frame`] and its image) or the Monte Carlo reference
    /// ([`Self::reference`]), with progress (the reference reports one stage
    /// of pixels or shading points; SH frames report nothing) and
    /// cancellation. Methods that need precomputed visibility need it loaded
    /// ([`Self::load_visibility`], [`Self::ensure_visibility`]).
    ///
    /// # Errors
    /// As [`Self::frame`] and [`Self::reference`].
    pub fn render(&mut self, progress: &dyn Progress) -> Result<Frame, EngineError> {
        if self.options.settings.method == Method::Reference {
            let r = self.reference(progress)?;
            return Ok(Frame { image: r.image, stats: FrameKind::Reference { stats: r.stats, seconds: r.seconds } });
        }
        if self.options.settings.method.needs_visibility() {
            self.plane_layers(progress)?;
        }
        let mut stats = self.frame()?;
        let t = Instant::now();
        let mut image = Image::new(0, 0);
        self.image_into(&mut image);
        stats.gather_s = t.elapsed().as_secs_f64();
        Ok(Frame { image, stats: FrameKind::Sh(stats) })
    }

    /// The Monte Carlo reference of the current scene and settings
    /// (`settings().reference`, `film` and `per_vertex`): per pixel, each
    /// sample at its own sub-pixel position; or per shading point (the
    /// points the camera sees, of the refined shading mesh when one is
    /// loaded), interpolated as the per-point methods form their images.
    /// Bit-identical for any thread count. Reports one progress stage.
    ///
    /// # Errors
    /// Invalid reference settings or film.
    pub fn reference(&self, progress: &dyn Progress) -> Result<ReferenceFrame, EngineError> {
        let RenderSettings { reference, film, per_vertex, .. } = self.options.settings;
        let scene = &self.scene;
        let t = Instant::now();
        if per_vertex {
            let traced;
            let hits = match &self.view {
                Some(v) => &v.hits,
                None => {
                    traced = PrimaryHits::trace(scene, &film)?;
                    &traced
                }
            };
            let r = render_per_vertex(scene, hits, &reference, progress)?;
            return Ok(ReferenceFrame {
                image: r.image.image,
                stats: r.image.stats,
                seconds: t.elapsed().as_secs_f64(),
                point_values: Some(PointValues { mean: r.vertex_radiance, variance: r.vertex_variance }),
            });
        }
        let r = render_per_pixel(scene, &reference, &film, progress)?;
        Ok(ReferenceFrame { image: r.image, stats: r.stats, seconds: t.elapsed().as_secs_f64(), point_values: None })
    }

    /// Per-point radiance of the last frame, when it was vertex shaded
    /// (`None` after a pixel- or sample-shaded frame, which shades pixels,
    /// not points); entries of points the camera does not see (with
    /// [`PointSet::Frustum`]: of points outside its frustum) are stale.
    #[must_use]
    pub fn radiance(&self) -> Option<&[[f32; 3]]> {
        (self.last_shading == Some(ShadingMode::Vertex)).then_some(&self.radiance[..])
    }

    /// The light cache (for statistics).
    #[must_use]
    pub fn light_cache(&self) -> &LightCache {
        &self.cache
    }

    /// The image of the last [`Self::frame`]: in vertex shading the
    /// per-point radiance interpolated over the triangles each pixel sample
    /// sees, in pixel and sample shading the per-pixel image it shaded.
    ///
    /// # Panics
    /// Unless [`Self::has_frame`]: no frame since the camera or film
    /// changed, or none yet in this fork.
    #[must_use]
    pub fn image(&self) -> Image {
        let mut img = Image::new(0, 0);
        self.image_into(&mut img);
        img
    }

    /// [`Self::image`] into an existing image (no allocation when its size
    /// matches), for interactive loops.
    ///
    /// # Panics
    /// Unless [`Self::has_frame`].
    pub fn image_into(&self, img: &mut Image) {
        let view = self.view.as_ref().expect("render a frame first");
        match self.last_shading.expect("render a frame first").samples() {
            None => {
                let plan = view.plan.get_or_init(|| GatherPlan::new(&view.hits, self.scene.shading().triangles()));
                plan.gather_into(&self.radiance, img);
            }
            Some(_) => img.clone_from(&self.pixel_image),
        }
    }

    /// Where the BRDF side is evaluated (`settings().shading`).
    #[must_use]
    pub fn shading_mode(&self) -> ShadingMode {
        self.options.settings.shading
    }

    /// Evaluates the BRDF side per shading point, per pixel or per pixel
    /// sample from the next frame on: [`Self::apply`] of `Change { shading,
    /// .. }` (the light cache is kept: a mode change is a view step).
    pub fn set_shading_mode(&mut self, mode: ShadingMode) -> Invalidated {
        self.apply(Change { shading: Some(mode), ..Change::default() }).expect("a shading mode is always valid")
    }

    /// Whether a frame of the current camera and film was rendered, so that
    /// [`Self::image`] has an image (a [`PointSet::Frustum`] frame traces no
    /// primary hits: [`Self::ensure_view`] traces them for the image).
    #[must_use]
    pub fn has_frame(&self) -> bool {
        self.view.is_some() && self.last_shading.is_some()
    }

    /// The primary hits of the current camera, if traced.
    #[must_use]
    pub fn primary_hits(&self) -> Option<&PrimaryHits> {
        self.view.as_ref().map(|v| &v.hits)
    }
}

/// Most light planes whose need of a layer a renderer remembers
/// (`Renderer::needs_plane`; a light drag makes one per frame).
const MAX_PLANE_CHECKS: usize = 64;

/// Most plane layers a renderer keeps ([`Renderer::plane_layers`]): a light
/// dragged off its plane makes one per plane it stops in.
pub const MAX_PLANE_LAYERS: usize = 8;

/// Most points [`Renderer::with_tessellation`] adds to a scene when no
/// refinement budget is given.
pub const DEFAULT_TESSELLATION_POINTS: usize = 200_000;

/// Geometry closer behind a light than this fraction of its size (the
/// square root of its area) counts as lying in its plane.
pub const COPLANAR_FRACTION: f64 = 1e-6;

/// A frame of [`Renderer::render`].
#[derive(Debug, Clone)]
pub struct Frame {
    /// Linear RGB radiance and filter-weighted coverage.
    pub image: Image,
    /// What it cost.
    pub stats: FrameKind,
}

/// Timings and counters of a frame, by kind of method.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FrameKind {
    /// An SH frame.
    Sh(FrameStats),
    /// A reference.
    Reference {
        /// Rays and shaded points.
        stats: ReferenceStats,
        /// Wall seconds.
        seconds: f64,
    },
}

/// Per-point estimates of a per-vertex reference.
#[derive(Debug, Clone, PartialEq)]
pub struct PointValues {
    /// Mean outgoing radiance towards the eye at every shading point (zero
    /// where unseen).
    pub mean: Vec<[f64; 3]>,
    /// Variance of each mean.
    pub variance: Vec<[f64; 3]>,
}

/// A reference of [`Renderer::reference`].
#[derive(Debug, Clone, PartialEq)]
pub struct ReferenceFrame {
    /// Linear RGB radiance and filter-weighted coverage.
    pub image: Image,
    /// Rays and shaded points.
    pub stats: ReferenceStats,
    /// Wall seconds.
    pub seconds: f64,
    /// Per-vertex references: the values at the shading points.
    pub point_values: Option<PointValues>,
}

/// What [`Renderer::refine`] did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RefineReport {
    /// Shading points before.
    pub points_before: usize,
    /// Shading points after.
    pub points_after: usize,
    /// Rounds that added points.
    pub rounds: usize,
    /// Points the tessellation added (before the criterion's rounds).
    pub tessellated: usize,
}

/// A shading mesh growing by bisection, with the trees (and visibility
/// signatures) of its points.
struct Grown<'a> {
    geometry: &'a Geometry,
    mesh: ShadingMesh,
    pre: Precomputed,
    signatures: Option<&'a mut Signatures>,
    progress: &'a dyn Progress,
}

impl Grown<'_> {
    /// Bisects the `marked` triangles (most urgent first) up to `cap` points
    /// and computes the new points' trees, reporting a progress stage named
    /// `stage`. Returns the points added (0: nothing was marked, the cap is
    /// reached, or nothing could be split).
    fn round(&mut self, marked: &[u32], cap: usize, stage: &str) -> Result<usize, EngineError> {
        if marked.is_empty() || self.mesh.len() >= cap {
            return Ok(0);
        }
        let (next, _) = self.mesh.refine(self.geometry, marked, cap);
        let range = self.mesh.len()..next.len();
        if range.is_empty() {
            return Ok(0);
        }
        self.progress.stage(stage, range.len() as u64);
        let origins = next.ray_origins();
        let new = precompute_points(
            self.geometry,
            &origins,
            next.normals(),
            range.clone(),
            &self.pre.settings,
            self.progress,
        )?;
        self.pre.append(&new).map_err(EngineError::Settings)?;
        if let Some(s) = &mut self.signatures {
            s.extend_from(&self.pre.trees, self.mesh.len());
        }
        self.mesh = next;
        Ok(range.len())
    }
}

/// The precomputation of points `range` of a point list.
fn precompute_points(
    g: &Geometry,
    origins: &[glam::DVec3],
    normals: &[glam::DVec3],
    range: Range<usize>,
    settings: &PrecomputeSettings,
    progress: &dyn Progress,
) -> Result<Precomputed, EngineError> {
    let input = VertexInput { origins: &origins[range.clone()], normals: &normals[range] };
    Ok(precompute(g, input, settings, progress)?)
}

/// A part of a sharded precomputation: a file of `polylight precompute
/// --shard`, or the bytes of one (named for messages, e.g. `parts[3]`).
#[derive(Debug, Clone)]
pub enum Part {
    /// A part file.
    File(PathBuf),
    /// A part's bytes ([`polylight_io::bspvt_cache::bspvt_cache_bytes`]).
    Bytes {
        /// Its name in messages.
        name: String,
        /// The bytes.
        bytes: Vec<u8>,
    },
}

/// Reads the parts of a sharded precomputation and joins them in point
/// order into the precomputation of the whole scene and its key: the bytes
/// of an unsharded run once written. Checks that the parts are of one shard
/// plan that covers every point once, made with the same settings for the
/// same geometry (not that they are of a given scene:
/// [`Renderer::install_merged`]).
///
/// # Errors
/// An unreadable part (`reading part FILE` / `reading NAME`) or parts that
/// do not fit together ([`EngineError::Merge`]).
pub fn merge_parts(parts: Vec<Part>) -> Result<(Precomputed, VisibilityKey), EngineError> {
    let mut decoded = Vec::with_capacity(parts.len());
    for part in parts {
        let (name, file, read) = match part {
            Part::File(p) => {
                let read = read_bspvt_cache(&p, None);
                (p, true, read)
            }
            Part::Bytes { name, bytes } => {
                let name = PathBuf::from(name);
                let read = parse_bspvt_cache(bytes, &name, None);
                (name, false, read)
            }
        };
        let read =
            read.map_err(|source| EngineError::ReadPart { name: name.clone(), file, source: Box::new(source) })?;
        decoded.push((name, read));
    }
    polylight_io::bspvt_cache::merge_parts(decoded).map_err(EngineError::Merge)
}

/// What [`Renderer::ensure_visibility`] did.
#[derive(Debug, Clone, PartialEq)]
pub enum VisibilityOutcome {
    /// A valid cache was loaded.
    Cached,
    /// Precomputed (the cache was missing, or replaced for `replaced`).
    Computed {
        /// Seconds of the precomputation.
        seconds: f64,
        /// Why the old cache was not used, if there was one.
        replaced: Option<String>,
    },
}

fn resolve(base: &Path, p: &Path) -> PathBuf {
    if p.is_absolute() { p.to_path_buf() } else { base.join(p) }
}
