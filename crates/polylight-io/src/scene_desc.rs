//! The TOML scene description (`SceneDesc`) and its validation into a
//! [`Scene`] (the first stage: description → scene).
//!
//! ```toml
//! [camera]                      # pinhole, look-at
//! eye = [0.0, 0.3, 1.0]
//! target = [0.0, 0.1, 0.0]
//! up = [0.0, 1.0, 0.0]
//! fov_y = 45.0                  # degrees, vertical
//! width = 640
//! height = 360
//!
//! [materials.wood]
//! type = "merl"                 # a MERL .binary or .binary.gz
//! file = "fruitwood-241.binary" # paths are relative to the scene file
//! [materials.white]
//! type = "lambert"
//! albedo = [0.8, 0.8, 0.8]
//! # type = "ggx": roughness (α) and either specular (Schlick F0, RGB) or eta + k (conductor)
//! # type = "fruitwood": the built-in stand-in for MERL fruitwood-241
//!
//! [[meshes]]
//! file = "dragon_vrip_res2.ply.gz"   # .obj or .ply (ascii or binary), optionally gzipped
//! material = "wood"            # optional for an OBJ with `usemtl` groups (below)
//! # materials = ["wood", "floor"]  # or, for a PLY with a face `material_index`, one per index
//! scale = 1.0                   # optional, uniform, > 0
//! rotate_deg = [0.0, 90.0, 0.0] # optional, Euler angles about x, then y, then z
//! translate = [0.0, 0.0, 0.0]   # optional
//!
//! [[lights]]
//! vertices = [[-1.0, 1.0, -1.0], [-1.0, 1.0, 1.0], [1.0, 1.0, 1.0], [1.0, 1.0, -1.0]]
//! radiance = [5.0, 5.0, 5.0]    # constant RGB radiance L_e
//! two_sided = false             # one-sided lights emit toward (v1−v0)×(v2−v0)
//! ```
//!
//! The format is strict: unknown fields, wrong types, unknown material
//! names, missing files, non-planar / non-convex / degenerate lights and NaN
//! values are errors naming the file, line and column. A mesh transform maps
//! `x ↦ translate + R·(scale·x)` with `R = R_z·R_y·R_x`.
//!
//! **OBJ materials.** A mesh without `material` takes its materials from its
//! OBJ file: each `usemtl` group is a mesh of its own with the scene's
//! `[materials.NAME]` of that name, or else — said in the material's note —
//! a Lambertian material of the group's `Kd` in the OBJ's MTL files
//! (`mtllib`, next to it), which joins the description. A group with
//! neither, or a file without groups, is an error. With `emitters = true`,
//! groups whose MTL material emits (`Ke`, or a non-zero `Ka`) become
//! polygon lights instead. A PLY whose faces carry a
//! `material_index` takes `materials = ["a", "b", …]`: faces of index `k`
//! get the scene's material `materials[k]`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use glam::{DMat3, DVec3};
use polylight_core::brdf::{Brdf, Fresnel, Ggx, Lambert, MerlLookup, NganFit};
use polylight_core::scene::camera::{Camera, CameraError};
use polylight_core::scene::light::PolygonLight;
use polylight_core::scene::{Material, Scene};
use serde::{Deserialize, Serialize};
use toml::Spanned;

use crate::merl::{provenance_note, read_merl};
use crate::mesh::{MeshFileError, read_mesh, read_mesh_file};
use polylight_core::scene::geometry::TriangleMesh;

/// Why a scene file cannot be loaded.
#[derive(Debug, thiserror::Error)]
pub enum SceneFileError {
    /// The scene file cannot be read.
    #[error("cannot read scene file {path}")]
    Io {
        /// File.
        path: PathBuf,
        /// Cause.
        #[source]
        source: std::io::Error,
    },
    /// A syntax, type or validation error at a place in the scene file.
    #[error("{path}:{line}:{col}: {msg}")]
    At {
        /// Scene file.
        path: PathBuf,
        /// 1-based line.
        line: usize,
        /// 1-based column.
        col: usize,
        /// What is wrong and what was expected.
        msg: String,
    },
    /// A mesh referenced at a place in the scene file cannot be loaded.
    #[error("{path}:{line}:{col}: cannot load mesh")]
    Mesh {
        /// Scene file.
        path: PathBuf,
        /// 1-based line.
        line: usize,
        /// 1-based column.
        col: usize,
        /// Cause.
        #[source]
        source: MeshFileError,
    },
}

/// The scene file as written (all fields after serde's checks). It reads
/// ([`parse_scene_desc`]) and writes ([`SceneDesc::to_toml`]); a written
/// description reads back equal. Spans locate errors in the text it was read
/// from (programmatic edits keep the span of the field they replace).
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct SceneDesc {
    /// The camera.
    pub camera: Spanned<CameraDesc>,
    /// Named materials.
    #[serde(default)]
    pub materials: BTreeMap<String, Spanned<MaterialDesc>>,
    /// Meshes.
    pub meshes: Vec<Spanned<MeshDesc>>,
    /// Polygon lights (may be empty when a mesh has `emitters`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub lights: Vec<Spanned<LightDesc>>,
}

/// `[camera]`.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct CameraDesc {
    /// Eye position.
    pub eye: [f64; 3],
    /// Look-at point.
    pub target: [f64; 3],
    /// Up vector.
    pub up: [f64; 3],
    /// Vertical field of view, degrees.
    pub fov_y: f64,
    /// Image width in pixels.
    pub width: usize,
    /// Image height in pixels.
    pub height: usize,
}

impl CameraDesc {
    /// The camera these fields describe ([`Camera::look_at`]).
    ///
    /// # Errors
    /// As [`Camera::look_at`]: non-finite values, the eye at the target, an
    /// up vector along the view, a bad field of view or size.
    pub fn camera(&self) -> Result<Camera, CameraError> {
        Camera::look_at(
            DVec3::from_array(self.eye),
            DVec3::from_array(self.target),
            DVec3::from_array(self.up),
            self.fov_y,
            self.width,
            self.height,
        )
    }
}

/// `[materials.NAME]`, tagged by `type`.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum MaterialDesc {
    /// A MERL binary file (optionally `.gz`), relative to the scene file.
    Merl {
        /// Path.
        file: PathBuf,
    },
    /// Lambertian.
    Lambert {
        /// Albedo per channel in `[0, 1]`.
        albedo: [f64; 3],
    },
    /// GGX microfacet (Smith shadowing) with either Schlick Fresnel
    /// (`specular` = F0) or a conductor Fresnel (`eta` and `k`).
    Ggx {
        /// GGX α (roughness), in `(0, 1]`.
        roughness: f64,
        /// Normal-incidence Fresnel reflectance F0 per channel (Schlick).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        specular: Option<[f64; 3]>,
        /// Conductor index of refraction, real part, per channel.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        eta: Option<[f64; 3]>,
        /// Conductor extinction coefficient per channel.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        k: Option<[f64; 3]>,
    },
    /// The built-in stand-in for MERL fruitwood-241 (Ngan et al. 2005 fit);
    /// the same as `type = "ngan"`, `fit = "fruitwood-241"`.
    Fruitwood {},
    /// A built-in stand-in for a MERL material: its published Ngan et al.
    /// (2005) Cook–Torrance fit, in the MERL reader's units.
    Ngan {
        /// The MERL material name (one of `NganFit::published_names`).
        fit: String,
    },
}

/// `[[meshes]]`.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct MeshDesc {
    /// Mesh file, relative to the scene file.
    pub file: Spanned<PathBuf>,
    /// Material name for the whole file. Without it, an OBJ's `usemtl`
    /// groups each take the scene's material of that name, else a
    /// Lambertian one of their MTL `Kd`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub material: Option<Spanned<String>>,
    /// Materials by index, for a PLY whose faces carry a `material_index`:
    /// faces of index `k` take `materials[k]`. Not with `material`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub materials: Option<Spanned<Vec<String>>>,
    /// Uniform scale (> 0), default 1.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scale: Option<Spanned<f64>>,
    /// Euler angles in degrees about x, then y, then z.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rotate_deg: Option<Spanned<[f64; 3]>>,
    /// Translation.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub translate: Option<Spanned<[f64; 3]>>,
    /// Opt-in: an OBJ's `usemtl` groups whose MTL material emits (`Ke`, or
    /// a non-zero `Ka`) become polygon lights of that radiance instead of
    /// geometry — one light per group when its faces form one convex planar
    /// polygon, else one per triangle — emitting along their faces' normal.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub emitters: bool,
}

/// `[[lights]]`.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct LightDesc {
    /// Polygon vertices, in order (planar, convex).
    pub vertices: Spanned<Vec<[f64; 3]>>,
    /// Constant RGB radiance.
    pub radiance: Spanned<[f64; 3]>,
    /// Emit to both sides (default false).
    #[serde(default)]
    pub two_sided: bool,
}

impl SceneDesc {
    /// The description as TOML text (reads back equal with
    /// [`parse_scene_desc`]).
    ///
    /// # Errors
    /// Only if a value cannot be represented in TOML (non-finite floats are).
    pub fn to_toml(&self) -> Result<String, toml::ser::Error> {
        toml::to_string(self)
    }

    /// Makes every relative file path (meshes, MERL materials) absolute,
    /// relative to `base` (the folder of the scene file it was read from),
    /// so the description can be written anywhere.
    pub fn absolutize_paths(&mut self, base: &Path) {
        let abs = |p: &Path| if p.is_absolute() { p.to_path_buf() } else { base.join(p) };
        for m in &mut self.meshes {
            let f = m.get_mut().file.get_mut();
            *f = abs(f);
        }
        for m in self.materials.values_mut() {
            if let MaterialDesc::Merl { file } = m.get_mut() {
                *file = abs(file);
            }
        }
    }
}

/// A loaded scene plus what the user should be told about it.
#[derive(Debug)]
pub struct LoadedScene {
    /// The validated scene.
    pub scene: Scene,
    /// The description it came from.
    pub desc: SceneDesc,
    /// One line per material: `name: description` (e.g. that a stand-in
    /// BRDF is used, or that the material was made from an MTL file).
    pub material_notes: Vec<String>,
    /// For each mesh of the geometry, the `[[meshes]]` entry it comes from
    /// (an OBJ's `usemtl` groups are meshes of their own).
    pub mesh_sources: Vec<usize>,
}

/// 1-based line and column of a byte offset.
fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let offset = offset.min(text.len());
    let before = &text[..offset];
    let line = before.matches('\n').count() + 1;
    let col = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, col)
}

struct Ctx<'a> {
    path: &'a Path,
    text: &'a str,
}

impl Ctx<'_> {
    fn at(&self, span: std::ops::Range<usize>, msg: impl Into<String>) -> SceneFileError {
        let (line, col) = line_col(self.text, span.start);
        SceneFileError::At { path: self.path.to_path_buf(), line, col, msg: msg.into() }
    }

    fn resolve(&self, p: &Path) -> PathBuf {
        if p.is_absolute() { p.to_path_buf() } else { self.path.parent().unwrap_or(Path::new(".")).join(p) }
    }
}

/// Parses (syntax and types only) a scene description; `path` names errors.
///
/// # Errors
/// [`SceneFileError::At`].
pub fn parse_scene_desc(text: &str, path: &Path) -> Result<SceneDesc, SceneFileError> {
    toml::from_str::<SceneDesc>(text).map_err(|e| {
        let (line, col) = e.span().map_or((1, 1), |s| line_col(text, s.start));
        SceneFileError::At { path: path.to_path_buf(), line, col, msg: e.message().trim().to_string() }
    })
}

/// Largest scene file [`read_scene_desc`] reads (checked before reading):
/// scene files are a few kilobytes of TOML; anything near this size is not
/// a scene description.
pub const MAX_SCENE_FILE_BYTES: u64 = 16 << 20;

/// Reads and parses a scene file: its description and text.
///
/// # Errors
/// [`SceneFileError::Io`] (also for a file over [`MAX_SCENE_FILE_BYTES`]
/// or not UTF-8) or [`SceneFileError::At`].
pub fn read_scene_desc(path: &Path) -> Result<(SceneDesc, String), SceneFileError> {
    use std::io::Read;
    let io = |source| SceneFileError::Io { path: path.to_path_buf(), source };
    let file = std::fs::File::open(path).map_err(io)?;
    let mut bytes = Vec::new();
    // One byte past the limit tells an oversized file (also one that grew
    // after a size check) from one exactly at it.
    file.take(MAX_SCENE_FILE_BYTES + 1).read_to_end(&mut bytes).map_err(io)?;
    if bytes.len() as u64 > MAX_SCENE_FILE_BYTES {
        return Err(io(std::io::Error::other(format!(
            "the file is larger than MAX_SCENE_FILE_BYTES = {MAX_SCENE_FILE_BYTES} bytes; scene files are small TOML"
        ))));
    }
    let text = String::from_utf8(bytes).map_err(|e| io(std::io::Error::new(std::io::ErrorKind::InvalidData, e)))?;
    let desc = parse_scene_desc(&text, path)?;
    Ok((desc, text))
}

/// Reads, validates and builds a scene file (meshes, materials, BVH).
///
/// # Errors
/// Any [`SceneFileError`].
pub fn load_scene(path: &Path) -> Result<LoadedScene, SceneFileError> {
    let (desc, text) = read_scene_desc(path)?;
    build_scene(desc, path, &text)
}

/// A material of a [`CheckedScene`].
#[derive(Debug, Clone)]
pub enum CheckedBrdf {
    /// An analytic or built-in BRDF, already built.
    Built(Arc<dyn Brdf>),
    /// A MERL file (resolved against the scene file's folder), not read yet.
    Merl(PathBuf),
}

/// A mesh of a [`CheckedScene`]: its resolved file (not read yet), its
/// material and its validated transform.
#[derive(Debug, Clone, PartialEq)]
pub struct CheckedMesh {
    /// The mesh file, resolved against the scene file's folder.
    pub file: PathBuf,
    /// Byte span of its `file` field in the scene text.
    pub file_span: std::ops::Range<usize>,
    /// Index into [`CheckedScene::materials`]; `None`: from the file's
    /// `usemtl` groups or PLY `material_index` ([`build_scene`]).
    pub material: Option<usize>,
    /// Per PLY `material_index`, an index into [`CheckedScene::materials`].
    pub materials: Vec<usize>,
    /// Emissive `usemtl` groups become lights ([`MeshDesc::emitters`]).
    pub emitters: bool,
    /// Uniform scale (finite, > 0).
    pub scale: f64,
    /// `R = R_z·R_y·R_x`.
    pub rotation: DMat3,
    /// Translation (finite).
    pub translate: DVec3,
}

/// Everything of a scene description that can be validated without the
/// file system ([`check_scene_desc`]): what remains for [`build_scene`] is
/// reading the mesh and MERL files and building the scene from them.
#[derive(Debug, Clone)]
pub struct CheckedScene {
    /// The camera.
    pub camera: Camera,
    /// The materials, in the description's (name) order.
    pub materials: Vec<(String, CheckedBrdf)>,
    /// The meshes, in order (at least one).
    pub meshes: Vec<CheckedMesh>,
    /// The `[[lights]]`, in order (at least one unless a mesh has
    /// `emitters`; [`build_scene`] adds the emitters' lights after them).
    pub lights: Vec<PolygonLight>,
}

/// Validates a description read from `path` (whose text was `text`, for
/// the line and column of errors) **without touching the file system**:
/// the camera, every material's parameters (MERL files are only resolved),
/// every mesh's material name and transform, every light, and that there
/// is at least one mesh and one light. [`build_scene`] calls it first, so
/// a scene file's cheap mistakes are reported before any mesh is read;
/// the `scene` fuzz target (docs/fuzzing.md) runs it on every input.
///
/// # Errors
/// [`SceneFileError::At`].
pub fn check_scene_desc(desc: &SceneDesc, path: &Path, text: &str) -> Result<CheckedScene, SceneFileError> {
    let ctx = Ctx { path, text };

    let c = desc.camera.get_ref();
    let cspan = desc.camera.span();
    for (name, v) in [("eye", c.eye), ("target", c.target), ("up", c.up)] {
        if v.iter().any(|x| !x.is_finite()) {
            return Err(ctx.at(cspan.clone(), format!("camera: `{name}` must be finite, got {v:?}")));
        }
    }
    let camera = c.camera().map_err(|e| ctx.at(cspan, format!("camera: {e}")))?;

    let mut materials = Vec::new();
    let mut index = BTreeMap::new();
    for (name, m) in &desc.materials {
        let brdf = match m.get_ref() {
            MaterialDesc::Merl { file } => CheckedBrdf::Merl(ctx.resolve(file)),
            other => CheckedBrdf::Built(
                analytic_brdf(other)
                    .map_err(|msg| ctx.at(m.span(), format!("material `{name}`: {msg}")))?
                    .expect("only MERL materials read files"),
            ),
        };
        index.insert(name.clone(), materials.len());
        materials.push((name.clone(), brdf));
    }

    let mut meshes = Vec::new();
    for (k, m) in desc.meshes.iter().enumerate() {
        let md = m.get_ref();
        let lookup = |mat_name: &str, span: std::ops::Range<usize>| {
            index.get(mat_name).copied().ok_or_else(|| {
                let known: Vec<&str> = index.keys().map(String::as_str).collect();
                ctx.at(span, format!("mesh {}: unknown material `{mat_name}` (defined: {known:?})", k + 1))
            })
        };
        let material = md.material.as_ref().map(|mat| lookup(mat.get_ref(), mat.span())).transpose()?;
        let materials = match &md.materials {
            None => Vec::new(),
            Some(list) => {
                if md.material.is_some() {
                    return Err(ctx.at(
                        list.span(),
                        format!(
                            "mesh {}: `materials` (per PLY face) and `material` (the whole mesh) exclude each other",
                            k + 1
                        ),
                    ));
                }
                list.get_ref().iter().map(|name| lookup(name, list.span())).collect::<Result<_, _>>()?
            }
        };
        let scale = match &md.scale {
            None => 1.0,
            Some(s) => {
                let v = *s.get_ref();
                if !(v.is_finite() && v > 0.0) {
                    return Err(ctx.at(s.span(), format!("mesh {}: scale must be finite and > 0, got {v}", k + 1)));
                }
                v
            }
        };
        let rotation = match &md.rotate_deg {
            None => DMat3::IDENTITY,
            Some(r) => {
                let [x, y, z] = *r.get_ref();
                if ![x, y, z].iter().all(|a| a.is_finite()) {
                    return Err(ctx.at(r.span(), format!("mesh {}: rotate_deg must be finite", k + 1)));
                }
                DMat3::from_rotation_z(z.to_radians())
                    * DMat3::from_rotation_y(y.to_radians())
                    * DMat3::from_rotation_x(x.to_radians())
            }
        };
        let translate = match &md.translate {
            None => DVec3::ZERO,
            Some(t) => {
                let v = DVec3::from_array(*t.get_ref());
                if !v.is_finite() {
                    return Err(ctx.at(t.span(), format!("mesh {}: translate must be finite", k + 1)));
                }
                v
            }
        };
        let file = ctx.resolve(md.file.get_ref());
        if md.emitters && md.material.is_some() {
            return Err(ctx.at(
                md.file.span(),
                format!("mesh {}: `emitters` takes lights from the file's `usemtl` groups, not with `material`", k + 1),
            ));
        }
        meshes.push(CheckedMesh {
            file,
            file_span: md.file.span(),
            material,
            materials,
            scale,
            rotation,
            translate,
            emitters: md.emitters,
        });
    }
    if meshes.is_empty() {
        return Err(ctx.at(0..0, "the scene needs at least one [[meshes]] entry"));
    }

    let mut lights = Vec::new();
    for (k, l) in desc.lights.iter().enumerate() {
        let ld = l.get_ref();
        let verts: Vec<DVec3> = ld.vertices.get_ref().iter().map(|v| DVec3::from_array(*v)).collect();
        let light = PolygonLight::new(verts, *ld.radiance.get_ref(), ld.two_sided).map_err(|e| {
            let span = if matches!(e, polylight_core::scene::light::LightError::BadRadiance(_)) {
                ld.radiance.span()
            } else {
                ld.vertices.span()
            };
            ctx.at(span, format!("light {}: {e}", k + 1))
        })?;
        lights.push(light);
    }
    if lights.is_empty() && !meshes.iter().any(|m| m.emitters) {
        return Err(ctx.at(0..0, "the scene needs at least one [[lights]] entry (or a mesh with `emitters = true`)"));
    }
    Ok(CheckedScene { camera, materials, meshes, lights })
}

/// Validates and builds a description read from `path` (relative files are
/// resolved against its folder) whose text was `text` (for the line and
/// column of errors): [`check_scene_desc`], then the MERL and mesh files
/// are read and the scene is built.
///
/// # Errors
/// Any [`SceneFileError`].
pub fn build_scene(mut desc: SceneDesc, path: &Path, text: &str) -> Result<LoadedScene, SceneFileError> {
    let checked = check_scene_desc(&desc, path, text)?;
    let ctx = Ctx { path, text };

    // The meshes first: a mesh without a `material` brings its file's
    // `usemtl` groups, whose materials may be new (from the MTL's `Kd`).
    let mut parts: Vec<(TriangleMesh, MaterialRef, usize)> = Vec::new();
    let mut emitted: Vec<PolygonLight> = Vec::new();
    let mut from_mtl: BTreeMap<String, (MaterialDesc, String)> = BTreeMap::new();
    for (k, m) in checked.meshes.iter().enumerate() {
        if !m.file.exists() {
            return Err(
                ctx.at(m.file_span.clone(), format!("mesh {}: file {} does not exist", k + 1, m.file.display()))
            );
        }
        let mesh_error = |source| {
            let (line, col) = line_col(text, m.file_span.start);
            SceneFileError::Mesh { path: path.to_path_buf(), line, col, source }
        };
        let place = |mesh: &TriangleMesh| mesh.transformed(m.scale, m.rotation, m.translate);
        if let Some(material) = m.material {
            let mesh = read_mesh(&m.file).map_err(mesh_error)?;
            parts.push((place(&mesh), MaterialRef::Index(material), k));
            continue;
        }
        let file = read_mesh_file(&m.file).map_err(mesh_error)?;
        for part in file.parts {
            if m.emitters
                && let Some(radiance) = part.material.as_ref().and_then(|n| file.mtl.get(n)).and_then(|x| x.emission)
            {
                emitted.extend(emitter_lights(&place(&part.mesh), radiance));
                continue;
            }
            if let Some(index) = part.material_index {
                let Some(&material) = m.materials.get(index as usize) else {
                    return Err(ctx.at(
                        m.file_span.clone(),
                        format!(
                            "mesh {}: faces of {} have material_index {index}, but the mesh's `materials` lists {} \
(give `materials = [...]` with one scene material per index)",
                            k + 1,
                            m.file.display(),
                            m.materials.len()
                        ),
                    ));
                };
                parts.push((place(&part.mesh), MaterialRef::Index(material), k));
                continue;
            }
            let Some(name) = part.material else {
                return Err(ctx.at(
                    m.file_span.clone(),
                    format!(
                        "mesh {}: {} has no materials (no `usemtl` groups, no PLY `material_index`): give the mesh a `material`",
                        k + 1,
                        m.file.display()
                    ),
                ));
            };
            if !desc.materials.contains_key(&name) && !from_mtl.contains_key(&name) {
                let Some(kd) = file.mtl.get(&name).and_then(|x| x.diffuse) else {
                    let libs: Vec<String> = file.mtl_files.iter().map(|f| f.display().to_string()).collect();
                    return Err(ctx.at(
                        m.file_span.clone(),
                        format!(
                            "mesh {}: material `{name}` of {} is neither a [materials.{name}] of the scene nor has a `Kd` in its MTL files {libs:?}",
                            k + 1,
                            m.file.display()
                        ),
                    ));
                };
                let albedo = kd.map(|c| c.clamp(0.0, 1.0));
                let source = file.mtl_files.iter().find(|f| f.is_file()).map_or_else(
                    || m.file.display().to_string(),
                    |f| f.file_name().map_or_else(|| f.display().to_string(), |n| n.to_string_lossy().into_owned()),
                );
                from_mtl.insert(name.clone(), (MaterialDesc::Lambert { albedo }, source));
            }
            parts.push((place(&part.mesh), MaterialRef::Name(name), k));
        }
    }

    let mut materials = Vec::new();
    let mut notes = Vec::new();
    for ((name, brdf), m) in checked.materials.into_iter().zip(desc.materials.values()) {
        let brdf = match brdf {
            CheckedBrdf::Built(b) => b,
            CheckedBrdf::Merl(file) => {
                read_merl_brdf(&file).map_err(|msg| ctx.at(m.span(), format!("material `{name}`: {msg}")))?
            }
        };
        notes.push(material_note(&name, m.get_ref(), brdf.as_ref()));
        materials.push(Material { name, brdf });
    }
    // Materials made from MTL files join the description (so that it reads
    // back as the scene that was rendered) in name order with the others.
    let checked_names: Vec<String> = materials.iter().map(|m| m.name.clone()).collect();
    for (name, (md, source)) in from_mtl {
        let brdf = analytic_brdf(&md).map_err(|msg| ctx.at(0..0, msg))?.expect("Lambertian");
        let note = format!(
            "{} — made from {source} (its `Kd`; no [materials.{name}] in the scene)",
            material_note(&name, &md, brdf.as_ref())
        );
        let at = materials.partition_point(|m: &Material| m.name < name);
        materials.insert(at, Material { name: name.clone(), brdf });
        notes.insert(at, note);
        desc.materials.insert(name, Spanned::new(0..0, md));
    }
    let index_of = |name: &str| materials.iter().position(|m| m.name == name).expect("every material is listed");
    let mesh_sources = parts.iter().map(|p| p.2).collect();
    let meshes = parts
        .into_iter()
        .map(|(mesh, material, _)| {
            let i = match material {
                MaterialRef::Index(i) => index_of(&checked_names[i]),
                MaterialRef::Name(n) => index_of(&n),
            };
            (mesh, i)
        })
        .collect();

    let mut lights = checked.lights;
    lights.extend(emitted);
    if lights.is_empty() {
        return Err(
            ctx.at(0..0, "the scene has no [[lights]] and its meshes' `emitters` found no emissive MTL material")
        );
    }
    let scene = Scene::new(checked.camera, materials, meshes, lights).map_err(|e| ctx.at(0..0, e.to_string()))?;
    Ok(LoadedScene { scene, desc, material_notes: notes, mesh_sources })
}

/// The lights of an emissive mesh part ([`MeshDesc::emitters`]): its
/// boundary as one polygon light when its triangles form one convex planar
/// polygon (consistently wound), else one light per non-degenerate triangle.
fn emitter_lights(mesh: &TriangleMesh, radiance: [f64; 3]) -> Vec<PolygonLight> {
    let p = mesh.positions();
    if let Some(light) = boundary_loop(mesh.triangles())
        .and_then(|ring| PolygonLight::new(ring.iter().map(|&v| p[v as usize]).collect(), radiance, false).ok())
    {
        return vec![light];
    }
    mesh.triangles()
        .iter()
        .filter_map(|t| PolygonLight::new(t.iter().map(|&v| p[v as usize]).collect(), radiance, false).ok())
        .collect()
}

/// The one boundary loop of a set of consistently wound triangles (edges
/// used once, followed in their direction), or `None` when the boundary is
/// not one simple loop.
fn boundary_loop(triangles: &[[u32; 3]]) -> Option<Vec<u32>> {
    let edges: std::collections::HashSet<(u32, u32)> =
        triangles.iter().flat_map(|t| [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])]).collect();
    let mut boundary: Vec<(u32, u32)> = edges.iter().copied().filter(|&(a, b)| !edges.contains(&(b, a))).collect();
    boundary.sort_unstable();
    let next: BTreeMap<u32, u32> = boundary.iter().copied().collect();
    if next.len() != boundary.len() {
        return None; // a vertex with two boundary edges leaving it: not one simple loop
    }
    let (&start, _) = next.iter().next()?;
    let mut ring = vec![start];
    let mut at = start;
    loop {
        at = *next.get(&at)?;
        if at == start {
            break;
        }
        if ring.len() > boundary.len() {
            return None;
        }
        ring.push(at);
    }
    (ring.len() == boundary.len()).then_some(ring)
}

/// How a mesh part names its material in [`build_scene`].
enum MaterialRef {
    /// Index into the checked materials.
    Index(usize),
    /// A material name (a `usemtl` group's).
    Name(String),
}

/// The line that tells a user what material `name` is: the BRDF's
/// description and, for stand-ins and reconstructions, what it is not.
#[must_use]
pub fn material_note(name: &str, desc: &MaterialDesc, brdf: &dyn Brdf) -> String {
    let mut note = format!("{name}: {}", brdf.describe());
    match desc {
        MaterialDesc::Merl { file } => {
            if let Some(p) = provenance_note(file) {
                note.push_str(&format!(" — {p}"));
            }
        }
        MaterialDesc::Fruitwood {} => {
            note.push_str(" — built-in stand-in for MERL fruitwood-241 (no MERL file given), not the measurement")
        }
        MaterialDesc::Ngan { fit } => note.push_str(&format!(
            " — built-in stand-in for MERL {fit} (its published Ngan et al. 2005 fit; no MERL file given), not the measurement"
        )),
        _ => {}
    }
    note
}

/// Builds the BRDF of a material description — the one place where
/// material types become [`Brdf`] objects. `resolve` maps a path in the
/// scene file to a real path.
///
/// # Errors
/// A message (the caller adds the location) for invalid parameters, missing
/// files, or material types this build cannot construct yet.
pub fn build_brdf(
    desc: &MaterialDesc,
    name: &str,
    resolve: &dyn Fn(&Path) -> PathBuf,
) -> Result<Arc<dyn Brdf>, String> {
    let _ = name;
    match desc {
        MaterialDesc::Merl { file } => read_merl_brdf(&resolve(file)),
        other => Ok(analytic_brdf(other)?.expect("only MERL materials read files")),
    }
}

/// The BRDF of a MERL file, with the whole chain of causes in the message.
fn read_merl_brdf(p: &Path) -> Result<Arc<dyn Brdf>, String> {
    if !p.exists() {
        return Err(format!("MERL file {} does not exist", p.display()));
    }
    let table = read_merl(p, MerlLookup::Nearest).map_err(|e| {
        let mut msg = e.to_string();
        let mut src = std::error::Error::source(&e);
        while let Some(c) = src {
            msg.push_str(&format!(": {c}"));
            src = c.source();
        }
        msg
    })?;
    Ok(Arc::new(table))
}

/// The BRDF of a material that needs no file: `None` for MERL materials
/// (never touches the file system).
///
/// # Errors
/// A message (the caller adds the location) for invalid parameters.
pub fn analytic_brdf(desc: &MaterialDesc) -> Result<Option<Arc<dyn Brdf>>, String> {
    let unit = |v: &[f64; 3]| v.iter().all(|a| a.is_finite() && (0.0..=1.0).contains(a));
    let brdf: Arc<dyn Brdf> = match desc {
        MaterialDesc::Merl { .. } => return Ok(None),
        MaterialDesc::Lambert { albedo } => {
            if !unit(albedo) {
                return Err(format!("albedo must be in [0, 1] per channel, got {albedo:?}"));
            }
            Arc::new(Lambert { albedo: *albedo })
        }
        MaterialDesc::Ggx { roughness, specular, eta, k } => {
            if !(roughness.is_finite() && *roughness > 0.0 && *roughness <= 1.0) {
                return Err(format!("roughness must be in (0, 1], got {roughness}"));
            }
            let fresnel = match (specular, eta, k) {
                (Some(f0), None, None) => {
                    if !unit(f0) {
                        return Err(format!("specular must be in [0, 1] per channel, got {f0:?}"));
                    }
                    Fresnel::Schlick { f0: *f0 }
                }
                (None, Some(eta), Some(k)) => {
                    if eta.iter().chain(k).any(|v| !(v.is_finite() && *v >= 0.0)) || eta.contains(&0.0) {
                        return Err("eta must be finite and > 0, k finite and ≥ 0".into());
                    }
                    Fresnel::Conductor { eta: *eta, k: *k }
                }
                _ => {
                    return Err("give either `specular` (Schlick F0) or both `eta` and `k` (conductor)".into());
                }
            };
            Arc::new(Ggx { alpha: *roughness, fresnel })
        }
        MaterialDesc::Fruitwood {} => Arc::new(NganFit::fruitwood_241()),
        MaterialDesc::Ngan { fit } => {
            NganFit::published(fit).map(|f| Arc::new(f.in_merl_units()) as Arc<dyn Brdf>).ok_or_else(|| {
                format!("no built-in Ngan et al. fit of `{fit}` (known: {})", NganFit::published_names().join(", "))
            })?
        }
    };
    Ok(Some(brdf))
}

#[cfg(test)]
mod tests {
    use super::*;

    const PLY: &str = "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\nelement face 2\nproperty list uchar int vertex_indices\nend_header\n-1 0 -1\n-1 0 1\n1 0 1\n1 0 -1\n3 0 1 2\n3 0 2 3\n";

    const GOOD: &str = r#"[camera]
eye = [0.0, 3.0, 0.5]
target = [0.0, 0.0, 0.0]
up = [0.0, 1.0, 0.0]
fov_y = 45.0
width = 8
height = 6

[materials.white]
type = "lambert"
albedo = [0.8, 0.8, 0.8]

[[meshes]]
file = "floor.ply"
material = "white"
scale = 2.0
rotate_deg = [0.0, 90.0, 0.0]
translate = [0.0, -1.0, 0.0]

[[lights]]
vertices = [[-1.0, 1.0, -1.0], [1.0, 1.0, -1.0], [1.0, 1.0, 1.0], [-1.0, 1.0, 1.0]]
radiance = [5.0, 5.0, 5.0]
two_sided = false
"#;

    fn write(dir: &Path, scene: &str) -> PathBuf {
        std::fs::write(dir.join("floor.ply"), PLY).unwrap();
        let p = dir.join("scene.toml");
        std::fs::write(&p, scene).unwrap();
        p
    }

    #[test]
    fn good_scene_loads_with_transform_and_relative_paths() {
        let dir = tempfile::tempdir().unwrap();
        let p = write(dir.path(), GOOD);
        let s = load_scene(&p).unwrap().scene;
        let g = s.geometry();
        let lo = g.positions().iter().fold(DVec3::INFINITY, |a, p| a.min(*p));
        let hi = g.positions().iter().fold(DVec3::NEG_INFINITY, |a, p| a.max(*p));
        let b = [lo, hi];
        // scale 2, rotated about y (square stays a square), moved down by 1.
        assert!((b[0] - DVec3::new(-2.0, -1.0, -2.0)).length() < 1e-12, "{b:?}");
        assert!((b[1] - DVec3::new(2.0, -1.0, 2.0)).length() < 1e-12);
        // One-sided light facing −y: (v1−v0)×(v2−v0) = (2,0,0)×(2,0,2) = (0,−4,0).
        assert!((s.lights()[0].normal() + DVec3::Y).length() < 1e-15);
        assert!((g.normals()[0] - DVec3::Y).length() < 1e-12);
    }

    /// An OBJ with `usemtl` groups and no `material`: a group whose name is
    /// a scene material takes it, the others are Lambertian of their MTL
    /// `Kd` (with a note, and written into the description); a group without
    /// either, or a file without groups, is an error naming the mesh.
    #[test]
    fn obj_usemtl_groups_become_materials() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        std::fs::write(
            d.join("room.mtl"),
            "newmtl red\nKd 0.6 0.05 0.05\nnewmtl white\nKd 0.9 0.9 0.9\nnewmtl lamp\nKa 20 20 20\nKd 1 1 1\n",
        )
        .unwrap();
        let obj = "mtllib room.mtl\no floor\nusemtl white\nv 0 0 0\nv 1 0 0\nv 1 0 1\nv 0 0 1\nf 1 3 2\nf 1 4 3\n\
o wall\nusemtl red\nv 0 0 0\nv 0 1 0\nv 0 1 1\nf 5 6 7\n";
        std::fs::write(d.join("room.obj"), obj).unwrap();
        let scene = |meshes: &str, materials: &str| {
            format!(
                "[camera]\neye = [0.5, 2.0, 2.0]\ntarget = [0.5, 0.0, 0.5]\nup = [0.0, 1.0, 0.0]\nfov_y = 45.0\nwidth = 8\nheight = 8\n\
{materials}\n{meshes}\n[[lights]]\nvertices = [[0.2, 0.9, 0.2], [0.8, 0.9, 0.2], [0.8, 0.9, 0.8], [0.2, 0.9, 0.8]]\n\
radiance = [1.0, 1.0, 1.0]\ntwo_sided = true\n"
            )
        };
        let p = d.join("s.toml");
        std::fs::write(
            &p,
            scene(
                "[[meshes]]\nfile = \"room.obj\"\n",
                "[materials.white]\ntype = \"lambert\"\nalbedo = [0.5, 0.5, 0.5]\n",
            ),
        )
        .unwrap();
        let loaded = load_scene(&p).unwrap();
        let names: Vec<&str> = loaded.scene.materials().iter().map(|m| m.name.as_str()).collect();
        assert_eq!(names, ["red", "white"]);
        assert_eq!(loaded.desc.materials["red"].get_ref(), &MaterialDesc::Lambert { albedo: [0.6, 0.05, 0.05] });
        assert_eq!(
            loaded.desc.materials["white"].get_ref(),
            &MaterialDesc::Lambert { albedo: [0.5; 3] },
            "the scene's own"
        );
        assert!(loaded.material_notes[0].contains("made from room.mtl"), "{:?}", loaded.material_notes);
        assert!(!loaded.material_notes[1].contains("made from"));
        assert_eq!(loaded.mesh_sources, [0, 0], "two groups of one entry");
        let g = loaded.scene.geometry();
        assert_eq!(g.vertex_materials(), [1, 1, 1, 1, 0, 0, 0], "floor white (index 1), wall red (0)");
        // The written description reads back as the same scene.
        let again = parse_scene_desc(&loaded.desc.to_toml().unwrap(), &p).unwrap();
        assert_eq!(again.materials.len(), 2);
        // A `material` makes the whole file one material.
        std::fs::write(
            &p,
            scene(
                "[[meshes]]\nfile = \"room.obj\"\nmaterial = \"white\"\n",
                "[materials.white]\ntype = \"lambert\"\nalbedo = [0.5, 0.5, 0.5]\n",
            ),
        )
        .unwrap();
        let one = load_scene(&p).unwrap();
        assert_eq!((one.scene.materials().len(), one.mesh_sources.len()), (1, 1));
        // No MTL: the scene must define the groups' materials.
        std::fs::remove_file(d.join("room.mtl")).unwrap();
        std::fs::write(
            &p,
            scene(
                "[[meshes]]\nfile = \"room.obj\"\n",
                "[materials.white]\ntype = \"lambert\"\nalbedo = [0.5, 0.5, 0.5]\n",
            ),
        )
        .unwrap();
        let e = load_scene(&p).unwrap_err().to_string();
        assert!(e.contains("s.toml:") && e.contains("material `red`") && e.contains("room.mtl"), "{e}");
        // A PLY has no groups.
        std::fs::write(d.join("floor.ply"), PLY).unwrap();
        std::fs::write(&p, scene("[[meshes]]\nfile = \"floor.ply\"\n", "")).unwrap();
        let e = load_scene(&p).unwrap_err().to_string();
        assert!(e.contains("has no materials") && e.contains("give the mesh a `material`"), "{e}");
    }

    /// `emitters = true`: an emissive `usemtl` group (a quad of two
    /// triangles, `Ka` as in the classic Cornell box OBJ) becomes one polygon
    /// light emitting along its faces' normal and is no geometry; a group of
    /// two separate triangles becomes two lights; without the flag the group
    /// is geometry of its `Kd`, and the scene needs its own `[[lights]]`.
    #[test]
    fn emissive_groups_become_lights_when_asked() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        std::fs::write(d.join("room.mtl"), "newmtl white\nKd 0.8 0.8 0.8\nnewmtl lamp\nKa 20 10 5\nKd 1 1 1\n")
            .unwrap();
        // Floor facing up; lamp quad at y = 1 facing down; a second lamp
        // group of two triangles apart from each other.
        let obj = "mtllib room.mtl\no floor\nusemtl white\nv 0 0 0\nv 1 0 0\nv 1 0 1\nv 0 0 1\nf 1 3 2\nf 1 4 3\n\
o lamp\nusemtl lamp\nv 0.25 1 0.25\nv 0.75 1 0.25\nv 0.75 1 0.75\nv 0.25 1 0.75\nf 5 6 7 8\n";
        std::fs::write(d.join("room.obj"), obj).unwrap();
        let camera = "[camera]\neye = [0.5, 2.0, 2.0]\ntarget = [0.5, 0.0, 0.5]\nup = [0.0, 1.0, 0.0]\nfov_y = 45.0\nwidth = 8\nheight = 8\n";
        let p = d.join("s.toml");
        std::fs::write(&p, format!("{camera}[[meshes]]\nfile = \"room.obj\"\nemitters = true\n")).unwrap();
        let loaded = load_scene(&p).unwrap();
        let lights = loaded.scene.lights();
        assert_eq!(lights.len(), 1);
        assert_eq!(lights[0].radiance(), [20.0, 10.0, 5.0]);
        assert!((lights[0].normal() + DVec3::Y).length() < 1e-12, "emits down, along the quad's normal");
        assert!((lights[0].area() - 0.25).abs() < 1e-12 && lights[0].vertices().len() == 4);
        assert_eq!(loaded.scene.geometry().positions().len(), 4, "the lamp is no geometry");
        let again = parse_scene_desc(&loaded.desc.to_toml().unwrap(), &p).unwrap();
        assert!(again.meshes[0].get_ref().emitters, "the flag is written back");
        // Two triangles that share no edge: two lights.
        let apart = "mtllib room.mtl\no floor\nusemtl white\nv 0 0 0\nv 1 0 0\nv 1 0 1\nf 1 3 2\n\
o lamp\nusemtl lamp\nv 0 1 0\nv 0.2 1 0\nv 0 1 0.2\nv 1 1 1\nv 0.8 1 1\nv 1 1 0.8\nf 4 5 6\nf 7 8 9\n";
        std::fs::write(d.join("room.obj"), apart).unwrap();
        assert_eq!(load_scene(&p).unwrap().scene.lights().len(), 2);
        // Without the flag the lamp is geometry, and lights must be given.
        std::fs::write(&p, format!("{camera}[[meshes]]\nfile = \"room.obj\"\n")).unwrap();
        let e = load_scene(&p).unwrap_err().to_string();
        assert!(e.contains("at least one [[lights]]") && e.contains("emitters"), "{e}");
        std::fs::write(&p, format!("{camera}[materials.w]\ntype = \"lambert\"\nalbedo = [0.5, 0.5, 0.5]\n[[meshes]]\nfile = \"room.obj\"\nmaterial = \"w\"\nemitters = true\n")).unwrap();
        let e = load_scene(&p).unwrap_err().to_string();
        assert!(e.contains("not with `material`"), "{e}");
    }

    /// A PLY whose faces carry a `material_index`: faces of index `k` take
    /// the mesh entry's `materials[k]`, each index a mesh of its own with its
    /// own vertices; a missing list or an index beyond it is an error naming
    /// the fix, and `material` with `materials` is refused.
    #[test]
    fn ply_face_material_indices_select_the_listed_materials() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        // A quad floor (index 1, two faces) and a triangle wall (index 0).
        let ply = "ply\nformat ascii 1.0\nelement vertex 7\nproperty float x\nproperty float y\nproperty float z\n\
element face 3\nproperty list uchar int vertex_indices\nproperty uchar material_index\nend_header\n\
0 0 0\n1 0 0\n1 0 1\n0 0 1\n0 0 0\n0 1 0\n0 1 1\n3 0 2 1 1\n3 0 3 2 1\n3 4 5 6 0\n";
        std::fs::write(d.join("room.ply"), ply).unwrap();
        let file = read_mesh_file(&d.join("room.ply")).unwrap();
        let parts: Vec<(Option<u32>, usize, usize)> =
            file.parts.iter().map(|p| (p.material_index, p.mesh.positions().len(), p.mesh.triangles().len())).collect();
        assert_eq!(parts, [(Some(0), 3, 1), (Some(1), 4, 2)]);
        // An index whose faces all have zero area is an error, not a panic.
        let degenerate = ply.replace("element face 3", "element face 4") + "3 0 0 1 2\n";
        std::fs::write(d.join("bad.ply"), degenerate).unwrap();
        let e = read_mesh_file(&d.join("bad.ply")).unwrap_err().to_string();
        assert!(e.contains("bad.ply") && e.contains("material_index 2"), "{e}");
        let scene = |mesh: &str| {
            format!(
                "[camera]\neye = [0.5, 2.0, 2.0]\ntarget = [0.5, 0.0, 0.5]\nup = [0.0, 1.0, 0.0]\nfov_y = 45.0\nwidth = 8\nheight = 8\n\
[materials.white]\ntype = \"lambert\"\nalbedo = [0.9, 0.9, 0.9]\n[materials.red]\ntype = \"lambert\"\nalbedo = [0.6, 0.1, 0.1]\n\
[[meshes]]\nfile = \"room.ply\"\n{mesh}\n[[lights]]\nvertices = [[0.2, 0.9, 0.2], [0.8, 0.9, 0.2], [0.8, 0.9, 0.8], [0.2, 0.9, 0.8]]\n\
radiance = [1.0, 1.0, 1.0]\ntwo_sided = true\n"
            )
        };
        let p = d.join("s.toml");
        std::fs::write(&p, scene("materials = [\"red\", \"white\"]")).unwrap();
        let loaded = load_scene(&p).unwrap();
        let names: Vec<&str> = loaded.scene.materials().iter().map(|m| m.name.as_str()).collect();
        assert_eq!(names, ["red", "white"]);
        assert_eq!(loaded.mesh_sources, [0, 0]);
        assert_eq!(loaded.scene.geometry().vertex_materials(), [0, 0, 0, 1, 1, 1, 1], "wall red, floor white");
        std::fs::write(&p, scene("materials = [\"red\"]")).unwrap();
        let e = load_scene(&p).unwrap_err().to_string();
        assert!(e.contains("material_index 1") && e.contains("`materials` lists 1"), "{e}");
        std::fs::write(&p, scene("")).unwrap();
        let e = load_scene(&p).unwrap_err().to_string();
        assert!(e.contains("material_index 0") && e.contains("lists 0"), "{e}");
        std::fs::write(&p, scene("material = \"red\"\nmaterials = [\"red\"]")).unwrap();
        let e = load_scene(&p).unwrap_err().to_string();
        assert!(e.contains("exclude each other"), "{e}");
        std::fs::write(&p, scene("materials = [\"red\", \"blue\"]")).unwrap();
        let e = load_scene(&p).unwrap_err().to_string();
        assert!(e.contains("unknown material `blue`"), "{e}");
    }

    /// Each broken variant: the error names the file, the line and column of
    /// the offending field, and what is wrong.
    /// A description written out reads back equal, and with absolute paths
    /// it loads from anywhere to the same scene.
    #[test]
    fn descriptions_write_and_read_back() {
        let dir = tempfile::tempdir().unwrap();
        let p = write(dir.path(), GOOD);
        let (mut desc, _) = read_scene_desc(&p).unwrap();
        let text = desc.to_toml().unwrap();
        assert_eq!(parse_scene_desc(&text, Path::new("x.toml")).unwrap(), desc);
        desc.absolutize_paths(dir.path());
        let elsewhere = tempfile::tempdir().unwrap();
        let q = elsewhere.path().join("copy.toml");
        std::fs::write(&q, desc.to_toml().unwrap()).unwrap();
        let (a, b) = (load_scene(&p).unwrap(), load_scene(&q).unwrap());
        assert_eq!(a.scene.geometry().positions(), b.scene.geometry().positions());
        assert_eq!(a.scene.lights(), b.scene.lights());
    }

    #[test]
    fn scene_errors_name_file_line_and_column() {
        let dir = tempfile::tempdir().unwrap();
        let cases: &[(&str, &str, usize, &str)] = &[
            ("fov_y = 45.0", "fov_y = 45.0\nfov = 3", 6, "unknown field"),
            ("width = 8", "width = \"8\"", 6, "invalid type"),
            ("albedo = [0.8, 0.8, 0.8]", "albedo = [0.8, 0.8]", 9, ""),
            ("type = \"lambert\"", "type = \"plastic\"", 10, "plastic"),
            ("material = \"white\"", "material = \"wood\"", 15, "unknown material `wood`"),
            ("file = \"floor.ply\"", "file = \"nope.ply\"", 14, "does not exist"),
            ("[1.0, 1.0, 1.0], [-1.0", "[1.0, 1.5, 1.0], [-1.0", 21, "not planar"),
            (
                "[1.0, 1.0, -1.0], [1.0, 1.0, 1.0]",
                "[1.0, 1.0, 1.0], [1.0, 1.0, -1.0]",
                21,
                "degenerate", // a bow-tie order has zero net area
            ),
            ("[1.0, 1.0, 1.0], [-1.0", "[0.0, 1.0, -0.5], [-1.0", 21, "not convex"),
            ("[-1.0, 1.0, -1.0], [1.0", "[nan, 1.0, -1.0], [1.0", 21, "not finite"),
            ("radiance = [5.0, 5.0, 5.0]", "radiance = [5.0, -5.0, 5.0]", 22, "radiance"),
            ("scale = 2.0", "scale = -2.0", 16, "scale"),
            ("two_sided = false", "two_sided = 0", 23, "invalid type"),
        ];
        for (from, to, line, needle) in cases {
            assert!(GOOD.contains(from), "{from}");
            let p = write(dir.path(), &GOOD.replacen(from, to, 1));
            let e = load_scene(&p).unwrap_err().to_string();
            let prefix = format!("{}:{line}:", p.display());
            assert!(e.starts_with(&prefix), "`{to}`: expected {prefix}…, got: {e}");
            assert!(e.contains(needle), "`{to}`: expected `{needle}` in: {e}");
        }
        // Non-convex (bow-tie order) and degenerate lights.
        let bow = GOOD.replacen(
            "[[-1.0, 1.0, -1.0], [1.0, 1.0, -1.0], [1.0, 1.0, 1.0], [-1.0, 1.0, 1.0]]",
            "[[-1.0, 1.0, -1.0], [1.0, 1.0, 1.0], [1.0, 1.0, -1.0], [-1.0, 1.0, 1.0]]",
            1,
        );
        let e = load_scene(&write(dir.path(), &bow)).unwrap_err().to_string();
        assert!(e.contains(":21:") && e.contains("light 1"), "{e}");
        let line = GOOD.replacen(
            "[[-1.0, 1.0, -1.0], [1.0, 1.0, -1.0], [1.0, 1.0, 1.0], [-1.0, 1.0, 1.0]]",
            "[[0.0, 1.0, 0.0], [1.0, 1.0, 0.0], [2.0, 1.0, 0.0]]",
            1,
        );
        let e = load_scene(&write(dir.path(), &line)).unwrap_err().to_string();
        assert!(e.contains("degenerate"), "{e}");
        // A corrupt mesh: the scene location plus the mesh's own error.
        let p = write(dir.path(), GOOD);
        std::fs::write(dir.path().join("floor.ply"), &PLY[..PLY.len() - 8]).unwrap();
        let e = load_scene(&p).unwrap_err();
        let chain = format!("{}: {}", e, std::error::Error::source(&e).unwrap());
        assert!(chain.contains(":14:") && chain.contains("floor.ply"), "{chain}");
        // Missing scene file.
        let e = load_scene(&dir.path().join("none.toml")).unwrap_err().to_string();
        assert!(e.contains("none.toml"), "{e}");
    }

    #[test]
    fn all_material_types_parse() {
        let text = GOOD.replace(
            "[materials.white]",
            "[materials.a]\ntype = \"merl\"\nfile = \"x.binary\"\n[materials.b]\ntype = \"ggx\"\nroughness = 0.3\nspecular = [0.04, 0.04, 0.04]\n[materials.c]\ntype = \"fruitwood\"\n[materials.white]",
        );
        let d = parse_scene_desc(&text, Path::new("s.toml")).unwrap();
        assert_eq!(d.materials.len(), 4);
        assert_eq!(
            d.materials["b"].get_ref(),
            &MaterialDesc::Ggx { roughness: 0.3, specular: Some([0.04; 3]), eta: None, k: None }
        );
        assert_eq!(d.materials["c"].get_ref(), &MaterialDesc::Fruitwood {});
        let bad = text.replace("roughness = 0.3", "roughness = 0.3\nsheen = 1.0");
        let e = parse_scene_desc(&bad, Path::new("s.toml")).unwrap_err().to_string();
        assert!(e.contains("sheen"), "{e}");
    }

    /// Every material type builds through `build_brdf`; a MERL file written
    /// from a Lambertian BRDF evaluates back to `ρ/π`.
    #[test]
    fn all_material_types_build() {
        let dir = tempfile::tempdir().unwrap();
        let merl = dir.path().join("white.binary");
        crate::merl::write_merl(&merl, &Lambert { albedo: [0.5; 3] }).unwrap();
        let resolve = |p: &Path| dir.path().join(p);
        let wo = DVec3::new(0.3, 0.0, 1.0).normalize();
        let wi = DVec3::new(-0.2, 0.4, 1.0).normalize();
        let m = build_brdf(&MaterialDesc::Merl { file: "white.binary".into() }, "m", &resolve).unwrap();
        let f = m.eval(wo, wi);
        assert!((f[0] - 0.5 / std::f64::consts::PI).abs() < 1e-3, "{f:?}");
        let gold = build_brdf(&MaterialDesc::Ngan { fit: "gold-metallic-paint".into() }, "x", &resolve).unwrap();
        assert!(gold.describe().contains("gold-metallic-paint"), "{}", gold.describe());
        let e = build_brdf(&MaterialDesc::Ngan { fit: "unobtainium".into() }, "x", &resolve).unwrap_err();
        assert!(e.contains("unobtainium") && e.contains("gold-paint"), "{e}");
        for d in [
            MaterialDesc::Fruitwood {},
            MaterialDesc::Ngan { fit: "red-fabric".into() },
            MaterialDesc::Ggx { roughness: 0.2, specular: Some([0.04; 3]), eta: None, k: None },
            MaterialDesc::Ggx { roughness: 0.2, specular: None, eta: Some([0.2, 0.9, 1.1]), k: Some([3.9, 2.4, 2.2]) },
        ] {
            let b = build_brdf(&d, "x", &resolve).unwrap();
            assert!(b.eval(wo, wi).iter().all(|v| v.is_finite() && *v > 0.0));
        }
        let e = build_brdf(&MaterialDesc::Ggx { roughness: 0.2, specular: None, eta: None, k: None }, "x", &resolve)
            .unwrap_err();
        assert!(e.contains("specular"), "{e}");
        let e = build_brdf(&MaterialDesc::Merl { file: "missing.binary".into() }, "x", &resolve).unwrap_err();
        assert!(e.contains("missing.binary"), "{e}");
    }
}
