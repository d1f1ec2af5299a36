//! The scene as polylight loaded it, for other renderers (`polylight export
//! SCENE -o DIR`, `scripts/vs_mitsuba.py`).
//!
//! Writes, each file atomically:
//!
//! * `mesh<k>.ply` per mesh `k` of the geometry (a `[[meshes]]` entry, or one
//!   `usemtl` group of an OBJ entry without a `material`): the mesh after loading,
//!   transforming and computing normals — per vertex `x y z nx ny nz` as
//!   `float` (the engine's `f64` positions and unit normals rounded to
//!   `f32`), and its triangles with vertex indices local to the mesh.
//!   Degenerate triangles (`polylight_core::scene::geometry::is_degenerate`, which
//!   the BVH skips) are dropped and counted; every vertex is kept, so vertex
//!   `i` of `mesh<k>.ply` is engine vertex `vertex_offset + i`.
//! * `scene.json`: the camera (eye, target, up, `fov_y` in degrees, width,
//!   height; row 0 of the image at the top), the lights (vertices in order,
//!   unit normal `(v1−v0)×(v2−v0)` normalised, radiance, `two_sided`), the
//!   materials with their parameters resolved (see [`MaterialExport`]) and
//!   the mesh → file / material mapping.
//! * `scene.toml`: the scene description itself with every path absolute and
//!   the resolution of `--width` / `--height`, so `polylight render` of it
//!   renders what the other files describe.

use crate::LabError;
use polylight_core::brdf::{MERL_SCALE, MerlLookup, NganFit};
use polylight_core::scene::geometry::is_degenerate;
use polylight_engine::{EngineError, Renderer, RendererOptions};
use polylight_io::atomic::write_bytes_atomic;
use polylight_io::mesh::write_ply;
use polylight_io::scene_desc::{MaterialDesc, read_scene_desc};
use serde::Serialize;
use std::path::Path;

/// Version of the `scene.json` layout (raise on any change of meaning).
pub const EXPORT_FORMAT_VERSION: u32 = 1;

/// What [`export_scene`] wrote.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ExportSummary {
    /// Meshes exported.
    pub meshes: usize,
    /// Triangles written.
    pub triangles: usize,
    /// Degenerate triangles dropped.
    pub degenerate_dropped: usize,
    /// Lights.
    pub lights: usize,
    /// Materials.
    pub materials: usize,
}

/// `scene.json`.
#[derive(Debug, Serialize)]
struct SceneExport {
    format: &'static str,
    version: u32,
    /// The scene file exported (absolute).
    source: String,
    camera: CameraExport,
    lights: Vec<LightExport>,
    /// By name, in the engine's material order (sorted by name).
    materials: Vec<MaterialEntry>,
    meshes: Vec<MeshExport>,
    /// Sum over the meshes.
    degenerate_triangles_dropped: usize,
}

#[derive(Debug, Serialize)]
struct CameraExport {
    eye: [f64; 3],
    target: [f64; 3],
    up: [f64; 3],
    fov_y: f64,
    width: usize,
    height: usize,
}

#[derive(Debug, Serialize)]
struct LightExport {
    vertices: Vec<[f64; 3]>,
    normal: [f64; 3],
    radiance: [f64; 3],
    two_sided: bool,
    area: f64,
}

#[derive(Debug, Serialize)]
struct MaterialEntry {
    name: String,
    /// The engine's description of the BRDF.
    describe: String,
    #[serde(flatten)]
    params: MaterialExport,
}

/// A material's BRDF with every parameter resolved, as the engine evaluates
/// it (`f_r` without the cosine).
#[derive(Debug, Serialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum MaterialExport {
    /// `f_r = albedo/π`.
    Lambert {
        /// Per channel.
        albedo: [f64; 3],
    },
    /// `polylight_core::brdf::Ggx`: `F(wi·h) D(h) G₂ / (4 cos θo cos θi)`,
    /// height-correlated Smith `G₂`.
    Ggx {
        /// GGX α.
        alpha: f64,
        /// `"schlick"` (with `f0`) or `"conductor"` (with `eta`, `k`).
        fresnel: &'static str,
        /// Schlick F0 per channel.
        #[serde(skip_serializing_if = "Option::is_none")]
        f0: Option<[f64; 3]>,
        /// Conductor index, real part.
        #[serde(skip_serializing_if = "Option::is_none")]
        eta: Option<[f64; 3]>,
        /// Conductor extinction.
        #[serde(skip_serializing_if = "Option::is_none")]
        k: Option<[f64; 3]>,
    },
    /// `polylight_core::brdf::NganFit`: `channel_scale · (ρd/π + ρs F D G /
    /// (4π cos θi cos θo))`, in the MERL reader's units (the channel scale).
    Ngan {
        /// MERL material name of the fit.
        fit: String,
        /// ρd per channel.
        rho_d: [f64; 3],
        /// ρs per channel.
        rho_s: [f64; 3],
        /// Fresnel reflectance at normal incidence.
        f0: f64,
        /// Beckmann RMS slope.
        m: f64,
        /// Per-channel factor on the whole BRDF.
        channel_scale: [f64; 3],
    },
    /// A MERL table, read with the reference reader's channel scales and
    /// looked up at the nearest sample.
    Merl {
        /// Absolute path.
        file: String,
        /// Per-channel factor applied to the stored doubles.
        scale: [f64; 3],
        /// The lookup.
        lookup: &'static str,
    },
}

#[derive(Debug, Serialize)]
struct MeshExport {
    /// File in the output folder.
    file: String,
    /// The mesh file of the scene (absolute).
    source: String,
    material: String,
    /// Index of the material in `materials`.
    material_index: usize,
    vertices: usize,
    triangles: usize,
    degenerate_triangles_dropped: usize,
    /// Engine index of the mesh's vertex 0.
    vertex_offset: usize,
}

fn material_export(desc: &MaterialDesc) -> Result<MaterialExport, String> {
    let ngan = |f: NganFit| MaterialExport::Ngan {
        fit: f.material.to_string(),
        rho_d: f.rho_d,
        rho_s: f.rho_s,
        f0: f.f0,
        m: f.m,
        channel_scale: f.channel_scale,
    };
    Ok(match desc {
        MaterialDesc::Lambert { albedo } => MaterialExport::Lambert { albedo: *albedo },
        MaterialDesc::Ggx { roughness, specular, eta, k } => {
            let conductor = specular.is_none();
            MaterialExport::Ggx {
                alpha: *roughness,
                fresnel: if conductor { "conductor" } else { "schlick" },
                f0: *specular,
                eta: *eta,
                k: *k,
            }
        }
        MaterialDesc::Fruitwood {} => ngan(NganFit::fruitwood_241()),
        MaterialDesc::Ngan { fit } => match NganFit::published(fit) {
            Some(f) => ngan(f.in_merl_units()),
            None => return Err(format!("no built-in Ngan et al. fit `{fit}`")),
        },
        MaterialDesc::Merl { file } => MaterialExport::Merl {
            file: file.display().to_string(),
            scale: MERL_SCALE,
            lookup: MerlLookup::Nearest.name(),
        },
    })
}

/// Writes the scene file `scene` as polylight loads it into the folder
/// `out` (module docs), with the camera's image size replaced by `size`'s
/// non-`None` entries.
///
/// # Errors
/// An unreadable scene, a zero size, a material that cannot be exported,
/// write failures.
pub fn export_scene(scene: &Path, out: &Path, size: (Option<usize>, Option<usize>)) -> Result<ExportSummary, LabError> {
    let (mut desc, text) = read_scene_desc(scene).map_err(EngineError::from)?;
    {
        let cam = desc.camera.get_mut();
        for (name, v, slot) in [("width", size.0, &mut cam.width), ("height", size.1, &mut cam.height)] {
            if let Some(v) = v {
                if v == 0 {
                    return Err(EngineError::Settings(format!("{name} must be at least 1")).into());
                }
                *slot = v;
            }
        }
    }
    let source = std::path::absolute(scene).map_err(|source| EngineError::Io { path: scene.to_path_buf(), source })?;
    desc.absolutize_paths(source.parent().unwrap_or(Path::new("/")));
    let renderer = Renderer::from_desc(desc, &source, &text, RendererOptions::default())?;
    std::fs::create_dir_all(out).map_err(|source| EngineError::Io { path: out.to_path_buf(), source })?;

    let scene = renderer.scene();
    let desc = renderer.desc();
    let g = scene.geometry();
    let (positions, normals, triangles) = (g.positions(), g.normals(), g.triangles());
    let names: Vec<&String> = desc.materials.keys().collect();
    let mut meshes = Vec::new();
    let mut next_triangle = 0;
    let mut dropped_total = 0;
    for (k, range) in g.mesh_vertex_ranges().iter().enumerate() {
        // An OBJ's `usemtl` groups are meshes of their own, of one entry.
        let md = desc.meshes[renderer.mesh_sources()[k]].get_ref();
        // The geometry concatenates the meshes' triangles in mesh order.
        let mut tris = Vec::new();
        let mut dropped = 0;
        while next_triangle < triangles.len() && range.contains(&(triangles[next_triangle][0] as usize)) {
            let t = triangles[next_triangle];
            next_triangle += 1;
            if is_degenerate(positions, t) {
                dropped += 1;
            } else {
                tris.push(t.map(|i| i - range.start as u32));
            }
        }
        let file = format!("mesh{k}.ply");
        let path = out.join(&file);
        write_ply(&path, &positions[range.clone()], &normals[range.clone()], &tris).map_err(EngineError::from)?;
        let material_index = g.vertex_materials()[range.start] as usize;
        let material = scene.materials()[material_index].name.clone();
        meshes.push(MeshExport {
            file,
            source: md.file.get_ref().display().to_string(),
            material_index: names.iter().position(|n| **n == material).unwrap_or(material_index),
            material,
            vertices: range.len(),
            triangles: tris.len(),
            degenerate_triangles_dropped: dropped,
            vertex_offset: range.start,
        });
        dropped_total += dropped;
    }
    assert_eq!(next_triangle, triangles.len(), "the geometry's triangles are its meshes' in mesh order");

    let c = desc.camera.get_ref();
    let lights = scene
        .lights()
        .iter()
        .map(|l| LightExport {
            vertices: l.vertices().iter().map(|v| v.to_array()).collect(),
            normal: l.normal().to_array(),
            radiance: l.radiance(),
            two_sided: l.two_sided(),
            area: l.area(),
        })
        .collect();
    let materials = desc
        .materials
        .iter()
        .zip(scene.materials())
        .map(|((name, m), mat)| {
            Ok(MaterialEntry {
                name: name.clone(),
                describe: mat.brdf.describe(),
                params: material_export(m.get_ref())
                    .map_err(|reason| EngineError::Material { material: name.clone(), reason })?,
            })
        })
        .collect::<Result<Vec<_>, EngineError>>()?;
    let export = SceneExport {
        format: "polylight-export",
        version: EXPORT_FORMAT_VERSION,
        source: source.display().to_string(),
        camera: CameraExport {
            eye: c.eye,
            target: c.target,
            up: c.up,
            fov_y: c.fov_y,
            width: c.width,
            height: c.height,
        },
        lights,
        materials,
        meshes,
        degenerate_triangles_dropped: dropped_total,
    };
    let json = out.join("scene.json");
    let text = serde_json::to_string_pretty(&export).expect("the export serialises") + "\n";
    write_bytes_atomic(&json, text.as_bytes()).map_err(EngineError::from)?;
    let toml = desc.to_toml().map_err(|e| EngineError::Settings(format!("writing the scene as TOML: {e}")))?;
    write_bytes_atomic(&out.join("scene.toml"), toml.as_bytes()).map_err(EngineError::from)?;
    Ok(ExportSummary {
        meshes: export.meshes.len(),
        triangles: export.meshes.iter().map(|m| m.triangles).sum(),
        degenerate_dropped: dropped_total,
        lights: export.lights.len(),
        materials: export.materials.len(),
    })
}
