//! Mesh files: Wavefront `.obj` (through `tobj`) and Stanford `.ply`
//! (ASCII, binary little- and big-endian; read here), each optionally
//! gzip-compressed (`.gz` suffix or gzip magic bytes).
//!
//! PLY: the `vertex` element must have `x`, `y`, `z` properties, and may have
//! `nx`, `ny`, `nz`; the `face` element needs a list property
//! `vertex_indices` (or `vertex_index`), and may have a scalar
//! `material_index` (per-face materials: [`read_mesh_file`] splits the mesh
//! by it). Other elements and properties are
//! skipped. Polygons are fan-triangulated. Every problem is reported with the
//! file and the header line, body line (ASCII) or element index (binary),
//! and what was expected; corrupt or truncated files never panic.
//!
//! OBJ: faces are triangulated by `tobj`; `vn` normals are used when every
//! vertex has one, computed otherwise. [`read_mesh`] merges all objects and
//! groups into one mesh; [`read_mesh_file`] keeps them apart by material
//! (`usemtl`), with what the file's MTL (`mtllib`) says of each material
//! ([`MtlMaterial`]): the scene file maps them to its own materials by name,
//! or makes Lambertian ones of their `Kd`.

use std::collections::BTreeMap;
use std::io::Read;
use std::path::{Path, PathBuf};

use glam::DVec3;
use polylight_core::scene::geometry::{MeshError, TriangleMesh};

/// Why a mesh file cannot be read.
#[derive(Debug, thiserror::Error)]
pub enum MeshFileError {
    /// The file cannot be opened or read.
    #[error("cannot read mesh {path}")]
    Io {
        /// File.
        path: PathBuf,
        /// Cause.
        #[source]
        source: std::io::Error,
    },
    /// Gzip data that cannot be inflated (corrupt or truncated).
    #[error("{path}: gzip data is corrupt or truncated")]
    Gzip {
        /// File.
        path: PathBuf,
        /// Cause.
        #[source]
        source: std::io::Error,
    },
    /// The file exceeds a resource limit (a `MAX_…` constant of this module).
    #[error("{path}: {msg}")]
    Limit {
        /// File.
        path: PathBuf,
        /// Which limit, the value found and the limit.
        msg: String,
    },
    /// Not `.obj` or `.ply` (optionally `.gz`).
    #[error("{path}: unsupported mesh format (expected .obj or .ply, optionally .gz)")]
    UnsupportedFormat {
        /// File.
        path: PathBuf,
    },
    /// A problem at a place in a PLY file.
    #[error("{path}: {place}: {msg}")]
    Ply {
        /// File.
        path: PathBuf,
        /// "header line N", "line N" or "element `face` 12 (binary)".
        place: String,
        /// What is wrong and what was expected.
        msg: String,
    },
    /// tobj rejected the OBJ file.
    #[error("{path}: invalid OBJ: {msg}")]
    Obj {
        /// File.
        path: PathBuf,
        /// tobj's message.
        msg: String,
    },
    /// The data parse but do not form a valid mesh.
    #[error("{path}: invalid mesh")]
    Mesh {
        /// File.
        path: PathBuf,
        /// Cause.
        #[source]
        source: MeshError,
    },
}

/// Most vertices a mesh file may declare (PLY header) or define (OBJ):
/// 2²⁶ = 67,108,864, 150× the full-resolution Stanford dragon (437,645
/// vertices). A PLY header declaring more is refused before anything is
/// allocated.
pub const MAX_MESH_VERTICES: usize = 1 << 26;

/// Most triangles a mesh may have after fan triangulation, and most faces a
/// PLY header may declare: 2²⁷ = 134,217,728, 150× the full dragon's 871,414
/// triangles (and below the `u32` index limit of
/// [`TriangleMesh::new`]).
pub const MAX_MESH_TRIANGLES: usize = 1 << 27;

/// Longest list (e.g. one polygon's `vertex_indices`) a PLY element may hold.
pub const MAX_PLY_LIST_LEN: usize = 1_000_000;

/// Largest mesh file, on disk and after gzip decompression: 2 GiB (a binary
/// PLY with [`MAX_MESH_VERTICES`] `float` vertices and as many triangles is
/// ≈ 1.7 GB). Larger files are refused before they are read, and a gzip
/// stream that inflates past this is stopped there (a "gzip bomb" is an
/// error, not an out-of-memory abort).
pub const MAX_MESH_BYTES: u64 = 1 << 31;

/// Reads a mesh file (format from the extension, `.gz` allowed).
///
/// # Errors
/// Any [`MeshFileError`]; files larger than [`MAX_MESH_BYTES`] are refused
/// before they are read.
pub fn read_mesh(path: &Path) -> Result<TriangleMesh, MeshFileError> {
    mesh_kind(path)?;
    parse_mesh_bytes(&read_bounded(path)?, path)
}

/// A file's bytes, refused before they are read when larger than
/// [`MAX_MESH_BYTES`].
fn read_bounded(path: &Path) -> Result<Vec<u8>, MeshFileError> {
    let io = |source| MeshFileError::Io { path: path.to_path_buf(), source };
    let len = std::fs::metadata(path).map_err(io)?.len();
    if len > MAX_MESH_BYTES {
        return Err(MeshFileError::Limit {
            path: path.to_path_buf(),
            msg: format!("the file has {len} bytes, more than the limit MAX_MESH_BYTES = {MAX_MESH_BYTES}"),
        });
    }
    std::fs::read(path).map_err(io)
}

/// One material's part of a mesh file: an OBJ object or group under one
/// `usemtl` (named), the faces of one PLY `material_index` (numbered), or a
/// whole file without materials.
#[derive(Debug, Clone)]
pub struct MeshPart {
    /// Its triangles, with their own vertices.
    pub mesh: TriangleMesh,
    /// The `usemtl` name, if any.
    pub material: Option<String>,
    /// The PLY faces' `material_index`, if any.
    pub material_index: Option<u32>,
}

/// What polylight reads of an MTL material.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MtlMaterial {
    /// Diffuse reflectance `Kd`.
    pub diffuse: Option<[f64; 3]>,
    /// Emission: `Ke`, or a non-zero `Ka` (which some files, e.g. the
    /// classic Cornell box, use for their light).
    pub emission: Option<[f64; 3]>,
}

/// A mesh file read by material ([`read_mesh_file`]).
#[derive(Debug, Clone)]
pub struct MeshFile {
    /// The parts, in file order.
    pub parts: Vec<MeshPart>,
    /// The materials the file's MTL files define, by name.
    pub mtl: BTreeMap<String, MtlMaterial>,
    /// The MTL files it names (`mtllib`, next to the OBJ), read or not.
    pub mtl_files: Vec<PathBuf>,
}

/// Reads a mesh file by material: an OBJ's `usemtl` parts and its MTL
/// materials (the `mtllib` files next to it; a missing one is an empty
/// library, reported by name through [`MeshFile::mtl_files`]); a PLY, or an
/// OBJ without `usemtl`, as one unnamed part.
///
/// # Errors
/// As [`read_mesh`]; an unreadable MTL file that exists.
pub fn read_mesh_file(path: &Path) -> Result<MeshFile, MeshFileError> {
    let raw = read_bounded(path)?;
    let bytes = if is_gzip(&raw) { inflate(&raw, path)? } else { raw };
    if mesh_kind(path)? != MeshKind::Obj {
        let (mesh, face_materials, given_normals) = parse_ply_faces(&bytes, path)?;
        let parts = match face_materials {
            None => vec![MeshPart { mesh, material: None, material_index: None }],
            Some(indices) => split_by_material(&mesh, &indices, given_normals, path)?
                .into_iter()
                .map(|(k, mesh)| MeshPart { mesh, material: None, material_index: Some(k) })
                .collect(),
        };
        return Ok(MeshFile { parts, mtl: BTreeMap::new(), mtl_files: vec![] });
    }
    let dir = path.parent().unwrap_or(Path::new("."));
    let mut mtl_text = String::new();
    let mut mtl_files = Vec::new();
    for name in obj_statements(&bytes, "mtllib") {
        let file = dir.join(&name);
        if file.is_file() {
            let text = std::fs::read(&file).map_err(|source| MeshFileError::Io { path: file.clone(), source })?;
            mtl_text.push_str(&String::from_utf8_lossy(&text));
            mtl_text.push('\n');
        }
        mtl_files.push(file);
    }
    let (parts, mtl) = parse_obj_parts(&bytes, path, &mtl_text)?;
    Ok(MeshFile { parts, mtl, mtl_files })
}

/// The arguments of every `keyword` statement of an OBJ (or MTL) text, in order.
fn obj_statements(bytes: &[u8], keyword: &str) -> Vec<String> {
    String::from_utf8_lossy(bytes)
        .lines()
        .filter_map(|l| {
            let l = l.trim_start();
            let rest = l.strip_prefix(keyword)?;
            rest.starts_with(char::is_whitespace).then(|| rest.trim().to_string())
        })
        .filter(|s| !s.is_empty())
        .collect()
}

/// Parses an OBJ's contents by material ([`read_mesh_file`]) with the text
/// of its MTL files (`mtl`, possibly empty); `path` only names errors. Every
/// `usemtl` name keeps its parts apart, whether or not the MTL defines it.
///
/// # Errors
/// As [`parse_obj`].
pub fn parse_obj_parts(
    bytes: &[u8],
    path: &Path,
    mtl: &str,
) -> Result<(Vec<MeshPart>, BTreeMap<String, MtlMaterial>), MeshFileError> {
    check_obj_indices(bytes).map_err(|msg| MeshFileError::Obj { path: path.to_path_buf(), msg })?;
    // tobj resolves `usemtl` names against the materials of the `mtllib`
    // statements before them, and forgets unknown ones: every name used is
    // added to the library (empty), and the library is handed to the first
    // `mtllib` (or to one put in front of the file when it has none).
    let used = obj_statements(bytes, "usemtl");
    let defined = obj_statements(mtl.as_bytes(), "newmtl");
    let mut library = mtl.to_string();
    for name in used.iter().filter(|n| !defined.contains(n)) {
        library.push_str(&format!("\nnewmtl {name}\n"));
    }
    let mut text = Vec::with_capacity(bytes.len() + 32);
    if !used.is_empty() && obj_statements(bytes, "mtllib").is_empty() {
        text.extend_from_slice(b"mtllib polylight-usemtl-names\n");
    }
    text.extend_from_slice(bytes);
    let handed = std::cell::Cell::new(false);
    let opts = tobj::LoadOptions { single_index: true, triangulate: true, ignore_points: true, ignore_lines: true };
    let mut reader = std::io::BufReader::new(&text[..]);
    let (models, materials) = tobj::load_obj_buf(&mut reader, &opts, |_| {
        if handed.replace(true) {
            return Ok((Vec::new(), Default::default()));
        }
        tobj::load_mtl_buf(&mut library.as_bytes())
    })
    .map_err(|e| MeshFileError::Obj { path: path.to_path_buf(), msg: e.to_string() })?;
    let materials = materials.map_err(|e| MeshFileError::Obj { path: path.to_path_buf(), msg: format!("MTL: {e}") })?;
    // tobj reads MTL numbers as `f32`: the shortest decimal of each is the
    // number as written (e.g. `0.6`, not 0.6000000238…).
    let f3 = |v: [f32; 3]| v.map(|x| x.to_string().parse::<f64>().unwrap_or(f64::from(x)));
    let mut mtl_out = BTreeMap::new();
    for m in &materials {
        if defined.contains(&m.name) {
            let ke = m.unknown_param.get("Ke").and_then(|s| {
                let v: Vec<f64> = s.split_whitespace().filter_map(|x| x.parse().ok()).collect();
                (v.len() == 3).then(|| [v[0], v[1], v[2]])
            });
            let ka = m.ambient.map(f3).filter(|a| a.iter().any(|&x| x > 0.0));
            let emission = m.emissive.map(f3).or(ke).or(ka).filter(|e| e.iter().any(|&x| x > 0.0));
            mtl_out.insert(m.name.clone(), MtlMaterial { diffuse: m.diffuse.map(f3), emission });
        }
    }
    let (mut vertices, mut triangles) = (0usize, 0usize);
    let mut parts = Vec::new();
    for model in &models {
        let mesh = &model.mesh;
        if mesh.indices.is_empty() {
            continue;
        }
        vertices += mesh.positions.len() / 3;
        triangles += mesh.indices.len() / 3;
        if vertices > MAX_MESH_VERTICES || triangles > MAX_MESH_TRIANGLES {
            return Err(MeshFileError::Limit {
                path: path.to_path_buf(),
                msg: format!(
                    "more than MAX_MESH_VERTICES = {MAX_MESH_VERTICES} vertices or MAX_MESH_TRIANGLES = {MAX_MESH_TRIANGLES} triangles"
                ),
            });
        }
        let (positions, normals, tris) = model_arrays(mesh);
        let mesh = TriangleMesh::new(positions, normals, tris)
            .map_err(|source| MeshFileError::Mesh { path: path.to_path_buf(), source })?;
        let material = model.mesh.material_id.and_then(|i| materials.get(i)).map(|m| m.name.clone());
        parts.push(MeshPart { mesh, material, material_index: None });
    }
    if parts.is_empty() {
        // As `parse_obj` reports a file without triangles.
        parse_obj(bytes, path)?;
    }
    Ok((parts, mtl_out))
}

/// The two mesh formats, from a file name (`.gz` suffix stripped).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum MeshKind {
    Ply,
    Obj,
}

fn mesh_kind(path: &Path) -> Result<MeshKind, MeshFileError> {
    let name = path.file_name().map(|n| n.to_string_lossy().to_lowercase()).unwrap_or_default();
    let name = name.strip_suffix(".gz").unwrap_or(&name);
    if name.ends_with(".ply") {
        Ok(MeshKind::Ply)
    } else if name.ends_with(".obj") {
        Ok(MeshKind::Obj)
    } else {
        Err(MeshFileError::UnsupportedFormat { path: path.to_path_buf() })
    }
}

/// Parses the raw bytes of a mesh file as [`read_mesh`] does, without
/// touching the file system: the format comes from the name `path`
/// (`.ply`/`.obj`, optionally `.gz`), gzip data is recognised by its magic
/// bytes whatever the name and inflated with [`gunzip_bounded`] to at most
/// [`MAX_MESH_BYTES`]. `path` only names errors.
///
/// # Errors
/// Any [`MeshFileError`] but [`MeshFileError::Io`].
pub fn parse_mesh_bytes(raw: &[u8], path: &Path) -> Result<TriangleMesh, MeshFileError> {
    let kind = mesh_kind(path)?;
    if raw.len() as u64 > MAX_MESH_BYTES {
        return Err(MeshFileError::Limit {
            path: path.to_path_buf(),
            msg: format!("{} bytes, more than the limit MAX_MESH_BYTES = {MAX_MESH_BYTES}", raw.len()),
        });
    }
    let inflated;
    let bytes = if is_gzip(raw) {
        inflated = inflate(raw, path)?;
        &inflated[..]
    } else {
        raw
    };
    match kind {
        MeshKind::Ply => parse_ply(bytes, path),
        MeshKind::Obj => parse_obj(bytes, path),
    }
}

/// A mesh file's gzip data inflated to at most [`MAX_MESH_BYTES`].
fn inflate(raw: &[u8], path: &Path) -> Result<Vec<u8>, MeshFileError> {
    gunzip_bounded(raw, MAX_MESH_BYTES).map_err(|e| match e {
        GunzipError::Corrupt(source) => MeshFileError::Gzip { path: path.to_path_buf(), source },
        GunzipError::TooLarge { .. } => MeshFileError::Limit { path: path.to_path_buf(), msg: e.to_string() },
    })
}

/// Whether `raw` starts with the gzip magic bytes `1f 8b`.
#[must_use]
pub fn is_gzip(raw: &[u8]) -> bool {
    raw.starts_with(&[0x1f, 0x8b])
}

/// Deflate's largest possible expansion, 1032 : 1 (a 258-byte match costs at
/// least two bits; RFC 1951): no valid gzip member of `n` bytes inflates to
/// more than `1032·n`. Only used to size the first allocation.
const DEFLATE_MAX_RATIO: u64 = 1032;

/// Why [`gunzip_bounded`] failed.
#[derive(Debug, thiserror::Error)]
pub enum GunzipError {
    /// The gzip data is corrupt or truncated.
    #[error("gzip data is corrupt or truncated: {0}")]
    Corrupt(#[source] std::io::Error),
    /// The data would inflate past the limit.
    #[error("{what}, more than the limit of {limit} bytes (a gzip bomb?)")]
    TooLarge {
        /// The limit in bytes.
        limit: u64,
        /// What exceeded it: the declared (trailer) size or the output so far.
        what: String,
    },
}

/// Inflates (multi-member) gzip data to at most `limit` bytes.
///
/// Two bounds, both checked before the output can outgrow `limit`: the
/// size the stream declares (the `ISIZE` trailer of the last member, exact
/// for any single-member stream under 4 GiB) must not exceed `limit`, so
/// such a stream is refused before inflating anything; and inflation stops
/// with an error as soon as the output passes `limit`, whatever the trailers
/// say. The first allocation is at most the declared size and at most
/// 1032× the compressed size (deflate's largest expansion).
///
/// # Errors
/// [`GunzipError::TooLarge`] past the limit, [`GunzipError::Corrupt`] for bad
/// data (including a CRC or length mismatch).
pub fn gunzip_bounded(raw: &[u8], limit: u64) -> Result<Vec<u8>, GunzipError> {
    let declared =
        raw.len().checked_sub(4).map(|k| u64::from(u32::from_le_bytes(raw[k..].try_into().expect("4 bytes"))));
    if let Some(d) = declared.filter(|&d| d > limit) {
        return Err(GunzipError::TooLarge { limit, what: format!("the gzip trailer declares {d} bytes") });
    }
    let first = declared.unwrap_or(0).min(DEFLATE_MAX_RATIO.saturating_mul(raw.len() as u64)).min(limit);
    let mut out = Vec::with_capacity(usize::try_from(first).unwrap_or(0));
    flate2::read::MultiGzDecoder::new(raw)
        .take(limit.saturating_add(1))
        .read_to_end(&mut out)
        .map_err(GunzipError::Corrupt)?;
    if out.len() as u64 > limit {
        return Err(GunzipError::TooLarge { limit, what: "the gzip data inflates to more bytes".into() });
    }
    Ok(out)
}

/// Parses an OBJ file's contents (`path` only names errors).
///
/// # Errors
/// [`MeshFileError::Obj`], [`MeshFileError::Limit`] (more than
/// [`MAX_MESH_VERTICES`] or [`MAX_MESH_TRIANGLES`]) or
/// [`MeshFileError::Mesh`].
pub fn parse_obj(bytes: &[u8], path: &Path) -> Result<TriangleMesh, MeshFileError> {
    check_obj_indices(bytes).map_err(|msg| MeshFileError::Obj { path: path.to_path_buf(), msg })?;
    let opts = tobj::LoadOptions { single_index: true, triangulate: true, ignore_points: true, ignore_lines: true };
    let mut reader = std::io::BufReader::new(bytes);
    let (models, _materials) = tobj::load_obj_buf(&mut reader, &opts, |_| Err(tobj::LoadError::OpenFileFailed))
        .map_err(|e| MeshFileError::Obj { path: path.to_path_buf(), msg: e.to_string() })?;
    let mut positions = Vec::new();
    let mut normals = Vec::new();
    let mut all_normals = true;
    let mut triangles = Vec::new();
    for m in &models {
        let base = positions.len() as u64;
        let (p, n, t) = model_arrays(&m.mesh);
        positions.extend(p);
        match n {
            Some(n) => normals.extend(n),
            None => all_normals = false,
        }
        triangles.extend(t.iter().map(|t| t.map(|i| base + i)));
    }
    if positions.len() > MAX_MESH_VERTICES || triangles.len() > MAX_MESH_TRIANGLES {
        return Err(MeshFileError::Limit {
            path: path.to_path_buf(),
            msg: format!(
                "{} vertices and {} triangles; the limits are MAX_MESH_VERTICES = {MAX_MESH_VERTICES} and MAX_MESH_TRIANGLES = {MAX_MESH_TRIANGLES}",
                positions.len(),
                triangles.len()
            ),
        });
    }
    TriangleMesh::new(positions, all_normals.then_some(normals), triangles)
        .map_err(|source| MeshFileError::Mesh { path: path.to_path_buf(), source })
}

/// A tobj model's positions, its normals when every vertex has one, and its
/// triangles (indices local to the model).
fn model_arrays(mesh: &tobj::Mesh) -> (Vec<DVec3>, Option<Vec<DVec3>>, Vec<[u64; 3]>) {
    let vec3 = |c: &[f32]| DVec3::new(f64::from(c[0]), f64::from(c[1]), f64::from(c[2]));
    let positions = mesh.positions.chunks_exact(3).map(vec3).collect();
    let normals =
        (mesh.normals.len() == mesh.positions.len()).then(|| mesh.normals.chunks_exact(3).map(vec3).collect());
    let triangles = mesh.indices.chunks_exact(3).map(|t| [t[0], t[1], t[2]].map(u64::from)).collect();
    (positions, normals, triangles)
}

/// Checks every index of every `f` and `l` statement against the number of
/// positions, texture coordinates and normals defined before it, resolving
/// negative (relative) indices as OBJ does; also that the text is UTF-8.
///
/// `tobj` 4 resolves indices without checking them: index 0, or a relative
/// index reaching before the first element, wraps to a huge `usize`, which
/// `tobj` then multiplies without overflow checks (a panic where overflow
/// checks are on, as in our tests, and a silently wrong index otherwise).
/// Lines are split and tokenised exactly as `tobj` does (`BufRead::lines`,
/// whitespace, `/`), so every index `tobj` will use is checked first; tokens
/// that are not integers are left for `tobj` to reject.
fn check_obj_indices(bytes: &[u8]) -> Result<(), String> {
    const KINDS: [&str; 3] = ["position", "texture coordinate", "normal"];
    let mut counts = [0i128; 3];
    for (no, line) in bytes.split(|&b| b == b'\n').enumerate() {
        let line = std::str::from_utf8(line).map_err(|_| format!("line {}: not UTF-8 text", no + 1))?;
        let mut words = line.split_whitespace();
        match words.next() {
            Some("v") => counts[0] += 1,
            Some("vt") => counts[1] += 1,
            Some("vn") => counts[2] += 1,
            Some("f" | "l") => {
                for word in words {
                    for (k, part) in word.split('/').enumerate().take(3) {
                        let Ok(x) = part.parse::<isize>() else { continue };
                        let x = x as i128;
                        let resolved = if x < 0 { counts[k] + x } else { x - 1 };
                        if !(0..counts[k]).contains(&resolved) {
                            return Err(format!(
                                "line {}: `{word}` refers to {} {x}, but {} {}s are defined before it (indices start at 1; negative ones count back)",
                                no + 1,
                                KINDS[k],
                                counts[k],
                                KINDS[k]
                            ));
                        }
                    }
                }
            }
            _ => {}
        }
    }
    Ok(())
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Format {
    Ascii,
    BinaryLe,
    BinaryBe,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn parse(s: &str) -> Option<Self> {
        Some(match s {
            "char" | "int8" => Self::I8,
            "uchar" | "uint8" => Self::U8,
            "short" | "int16" => Self::I16,
            "ushort" | "uint16" => Self::U16,
            "int" | "int32" => Self::I32,
            "uint" | "uint32" => Self::U32,
            "float" | "float32" => Self::F32,
            "double" | "float64" => Self::F64,
            _ => return None,
        })
    }

    fn size(self) -> usize {
        match self {
            Self::I8 | Self::U8 => 1,
            Self::I16 | Self::U16 => 2,
            Self::I32 | Self::U32 | Self::F32 => 4,
            Self::F64 => 8,
        }
    }

    fn is_integer(self) -> bool {
        !matches!(self, Self::F32 | Self::F64)
    }
}

#[derive(Debug, Clone)]
enum Property {
    Scalar(String, Scalar),
    List(String, Scalar, Scalar),
}

#[derive(Debug, Clone)]
struct Element {
    name: String,
    count: usize,
    props: Vec<Property>,
}

/// Parses a PLY file's contents (`path` only names errors).
///
/// A header declaring more than [`MAX_MESH_VERTICES`] vertices or
/// [`MAX_MESH_TRIANGLES`] faces, or more element instances than the body
/// can hold, is refused before anything is allocated.
///
/// # Errors
/// [`MeshFileError::Ply`], [`MeshFileError::Limit`] or
/// [`MeshFileError::Mesh`].
pub fn parse_ply(bytes: &[u8], path: &Path) -> Result<TriangleMesh, MeshFileError> {
    parse_ply_faces(bytes, path).map(|(mesh, ..)| mesh)
}

/// The triangles of each material index in increasing order of index, each
/// part with its own vertices (those its triangles use, in their order) and
/// the file's normals (`given_normals`) or, without them, its own. A part
/// whose faces all have zero area is an error naming its index.
fn split_by_material(
    mesh: &TriangleMesh,
    indices: &[u32],
    given_normals: bool,
    path: &Path,
) -> Result<Vec<(u32, TriangleMesh)>, MeshFileError> {
    let mut order: Vec<usize> = (0..indices.len()).collect();
    order.sort_by_key(|&t| (indices[t], t));
    let mut map = vec![u64::MAX; mesh.positions().len()];
    let mut parts = Vec::new();
    for group in order.chunk_by(|&a, &b| indices[a] == indices[b]) {
        let k = indices[group[0]];
        let (mut positions, mut normals, mut triangles) = (Vec::new(), Vec::new(), Vec::with_capacity(group.len()));
        let mut used = Vec::new();
        for &t in group {
            triangles.push(mesh.triangles()[t].map(|v| {
                let v = v as usize;
                if map[v] == u64::MAX {
                    map[v] = positions.len() as u64;
                    used.push(v);
                    positions.push(mesh.positions()[v]);
                    normals.push(mesh.normals()[v]);
                }
                map[v]
            }));
        }
        for v in used {
            map[v] = u64::MAX;
        }
        let part = TriangleMesh::new(positions, given_normals.then_some(normals), triangles).map_err(|e| {
            MeshFileError::Ply {
                path: path.to_path_buf(),
                place: format!("faces of material_index {k}"),
                msg: e.to_string(),
            }
        })?;
        parts.push((k, part));
    }
    Ok(parts)
}

/// [`parse_ply`], with each triangle's face `material_index` when the
/// `face` element has that scalar property (a face's triangles share it),
/// and whether the file gives normals.
fn parse_ply_faces(bytes: &[u8], path: &Path) -> Result<(TriangleMesh, Option<Vec<u32>>, bool), MeshFileError> {
    let err = |place: String, msg: String| MeshFileError::Ply { path: path.to_path_buf(), place, msg };
    // Header: ASCII lines up to and including `end_header`.
    let mut pos = 0;
    let mut line_no = 0;
    let mut format = None;
    let mut elements: Vec<Element> = Vec::new();
    let mut ended = false;
    while pos < bytes.len() {
        let end = bytes[pos..].iter().position(|&b| b == b'\n').map_or(bytes.len(), |k| pos + k);
        let line = String::from_utf8_lossy(&bytes[pos..end]);
        let line = line.trim_end_matches('\r').trim();
        pos = (end + 1).min(bytes.len());
        line_no += 1;
        let place = || format!("header line {line_no}");
        let words: Vec<&str> = line.split_whitespace().collect();
        if line_no == 1 {
            if line != "ply" {
                return Err(err(place(), format!("expected the magic `ply`, found `{line}`")));
            }
            continue;
        }
        match words.first().copied() {
            None | Some("comment" | "obj_info") => {}
            Some("format") => {
                format = Some(match (words.get(1).copied(), words.get(2).copied()) {
                    (Some("ascii"), Some("1.0")) => Format::Ascii,
                    (Some("binary_little_endian"), Some("1.0")) => Format::BinaryLe,
                    (Some("binary_big_endian"), Some("1.0")) => Format::BinaryBe,
                    _ => {
                        return Err(err(
                            place(),
                            format!(
                                "expected `format ascii|binary_little_endian|binary_big_endian 1.0`, found `{line}`"
                            ),
                        ));
                    }
                });
            }
            Some("element") => {
                let (Some(name), Some(count), None) = (words.get(1), words.get(2), words.get(3)) else {
                    return Err(err(place(), format!("expected `element NAME COUNT`, found `{line}`")));
                };
                let count = count
                    .parse::<usize>()
                    .map_err(|_| err(place(), format!("element count `{count}` is not a non-negative integer")))?;
                elements.push(Element { name: (*name).to_string(), count, props: Vec::new() });
            }
            Some("property") => {
                let Some(el) = elements.last_mut() else {
                    return Err(err(place(), "`property` before any `element`".into()));
                };
                let bad_type = |t: &str| {
                    err(
                        place(),
                        format!(
                            "unknown property type `{t}` (expected char, uchar, short, ushort, int, uint, float, double or their sized names)"
                        ),
                    )
                };
                if words.get(1) == Some(&"list") {
                    let (Some(ct), Some(it), Some(name), None) =
                        (words.get(2), words.get(3), words.get(4), words.get(5))
                    else {
                        return Err(err(
                            place(),
                            format!("expected `property list COUNT_TYPE ITEM_TYPE NAME`, found `{line}`"),
                        ));
                    };
                    let c = Scalar::parse(ct).ok_or_else(|| bad_type(ct))?;
                    let i = Scalar::parse(it).ok_or_else(|| bad_type(it))?;
                    if !c.is_integer() {
                        return Err(err(place(), format!("list count type `{ct}` must be an integer type")));
                    }
                    el.props.push(Property::List((*name).to_string(), c, i));
                } else {
                    let (Some(t), Some(name), None) = (words.get(1), words.get(2), words.get(3)) else {
                        return Err(err(place(), format!("expected `property TYPE NAME`, found `{line}`")));
                    };
                    let s = Scalar::parse(t).ok_or_else(|| bad_type(t))?;
                    el.props.push(Property::Scalar((*name).to_string(), s));
                }
            }
            Some("end_header") => {
                ended = true;
                break;
            }
            Some(w) => {
                return Err(err(place(), format!("unexpected header keyword `{w}`")));
            }
        }
    }
    if !ended {
        return Err(err(format!("header line {line_no}"), "the file ends before `end_header`".into()));
    }
    let Some(format) = format else {
        return Err(err("header".into(), "missing `format` line".into()));
    };
    let vertex = elements.iter().position(|e| e.name == "vertex");
    let face = elements.iter().position(|e| e.name == "face");
    let (Some(vertex), Some(face)) = (vertex, face) else {
        return Err(err("header".into(), "expected a `vertex` and a `face` element".into()));
    };
    let find = |e: &Element, n: &str| e.props.iter().position(|p| matches!(p, Property::Scalar(name, _) if name == n));
    let ve = &elements[vertex];
    let (Some(ix), Some(iy), Some(iz)) = (find(ve, "x"), find(ve, "y"), find(ve, "z")) else {
        return Err(err("header".into(), "the `vertex` element needs float properties `x`, `y`, `z`".into()));
    };
    let normal_idx = match (find(ve, "nx"), find(ve, "ny"), find(ve, "nz")) {
        (Some(a), Some(b), Some(c)) => Some([a, b, c]),
        _ => None,
    };
    let fe = &elements[face];
    let Some(ilist) = fe
        .props
        .iter()
        .position(|p| matches!(p, Property::List(name, _, _) if name == "vertex_indices" || name == "vertex_index"))
    else {
        return Err(err("header".into(), "the `face` element needs a list property `vertex_indices`".into()));
    };
    let material_idx = find(fe, "material_index");
    let mut face_materials: Vec<u32> = Vec::new();
    // Resource bounds, before allocating anything sized by the header: the
    // declared counts must be within the limits, and the body must be long
    // enough to hold them (every instance takes at least
    // `min_instance_bytes`), which also bounds the total work by the data size.
    let limit = |what: &str, n: usize, max: usize, name: &str| MeshFileError::Limit {
        path: path.to_path_buf(),
        msg: format!("header: element `{what}` declares {n} entries, more than the limit {name} = {max}"),
    };
    if ve.count > MAX_MESH_VERTICES {
        return Err(limit("vertex", ve.count, MAX_MESH_VERTICES, "MAX_MESH_VERTICES"));
    }
    if fe.count > MAX_MESH_TRIANGLES {
        return Err(limit("face", fe.count, MAX_MESH_TRIANGLES, "MAX_MESH_TRIANGLES"));
    }
    let body = &bytes[pos..];
    let mut needed = 0usize;
    for e in &elements {
        let min = min_instance_bytes(e, format);
        needed = needed.saturating_add(e.count.saturating_mul(min));
        // `+ 1`: the last ASCII line may lack its newline.
        if needed > body.len() + 1 || (min == 0 && e.count > body.len()) {
            return Err(err(
                "header".into(),
                format!(
                    "element `{}` claims {} entries but only {} bytes of data follow (truncated file?)",
                    e.name,
                    e.count,
                    body.len()
                ),
            ));
        }
    }
    let mut reader = Body::new(body, format, line_no);
    let mut positions = Vec::with_capacity(ve.count);
    let mut normals = Vec::with_capacity(if normal_idx.is_some() { ve.count } else { 0 });
    // One triangle per face is exact for triangle meshes; polygons grow it.
    let mut triangles = Vec::with_capacity(fe.count);
    let mut values: Vec<f64> = Vec::new();
    let mut list: Vec<f64> = Vec::new();
    for (ei, e) in elements.iter().enumerate() {
        if e.props.is_empty() && format != Format::Ascii {
            continue; // nothing to read: skipping keeps the work bounded by the data size
        }
        for k in 0..e.count {
            reader.begin_instance(&e.name, k).map_err(|m| err(reader.place(&e.name, k), m))?;
            values.clear();
            for (pi, p) in e.props.iter().enumerate() {
                match p {
                    Property::Scalar(_, s) => {
                        values.push(reader.scalar(*s).map_err(|m| err(reader.place(&e.name, k), m))?);
                    }
                    Property::List(name, ct, it) => {
                        let n = reader.scalar(*ct).map_err(|m| err(reader.place(&e.name, k), m))?;
                        if !(0.0..=MAX_PLY_LIST_LEN as f64).contains(&n) || n.fract() != 0.0 {
                            return Err(err(reader.place(&e.name, k), format!("list `{name}` has invalid length {n}")));
                        }
                        let keep = ei == face && pi == ilist;
                        if keep {
                            list.clear();
                        }
                        for _ in 0..n as usize {
                            let v = reader.scalar(*it).map_err(|m| err(reader.place(&e.name, k), m))?;
                            if keep {
                                list.push(v);
                            }
                        }
                        values.push(f64::NAN);
                    }
                }
            }
            reader.end_instance().map_err(|m| err(reader.place(&e.name, k), m))?;
            if ei == vertex {
                positions.push(DVec3::new(values[ix], values[iy], values[iz]));
                if let Some([a, b, c]) = normal_idx {
                    normals.push(DVec3::new(values[a], values[b], values[c]));
                }
            } else if ei == face {
                if list.len() < 3 {
                    return Err(err(
                        reader.place(&e.name, k),
                        format!("a face needs at least 3 vertex indices, found {}", list.len()),
                    ));
                }
                let mut idx = Vec::with_capacity(list.len());
                for &v in &list {
                    if v < 0.0 || v.fract() != 0.0 || v >= ve.count as f64 {
                        return Err(err(
                            reader.place(&e.name, k),
                            format!("vertex index {v} out of range (the file has {} vertices)", ve.count),
                        ));
                    }
                    idx.push(v as u64);
                }
                if triangles.len() + idx.len() - 2 > MAX_MESH_TRIANGLES {
                    return Err(MeshFileError::Limit {
                        path: path.to_path_buf(),
                        msg: format!(
                            "{}: the faces make more than MAX_MESH_TRIANGLES = {MAX_MESH_TRIANGLES} triangles",
                            reader.place(&e.name, k)
                        ),
                    });
                }
                for j in 1..idx.len() - 1 {
                    triangles.push([idx[0], idx[j], idx[j + 1]]);
                }
                if let Some(im) = material_idx {
                    let v = values[im];
                    if !(v >= 0.0 && v.fract() == 0.0 && v <= f64::from(u32::MAX)) {
                        return Err(err(
                            reader.place(&e.name, k),
                            format!("material_index {v} is not a non-negative integer"),
                        ));
                    }
                    face_materials.resize(triangles.len(), v as u32);
                }
            }
        }
    }
    let mesh = TriangleMesh::new(positions, normal_idx.map(|_| normals), triangles)
        .map_err(|source| MeshFileError::Mesh { path: path.to_path_buf(), source })?;
    Ok((mesh, material_idx.map(|_| face_materials), normal_idx.is_some()))
}

/// The fewest body bytes one instance of `e` can take: binary, the sizes of
/// its scalars plus the count of each list (an empty list); ASCII, one
/// character and a separator per value (the last line may lack its
/// newline, which the body-length check allows for).
fn min_instance_bytes(e: &Element, format: Format) -> usize {
    match format {
        Format::Ascii => 2 * e.props.len(),
        Format::BinaryLe | Format::BinaryBe => e
            .props
            .iter()
            .map(|p| match p {
                Property::Scalar(_, s) | Property::List(_, s, _) => s.size(),
            })
            .sum(),
    }
}

/// Sequential reader of the PLY body, ASCII or binary.
struct Body<'a> {
    data: &'a [u8],
    pos: usize,
    format: Format,
    line: usize,
    tokens: Vec<&'a str>,
    tok: usize,
}

impl<'a> Body<'a> {
    fn new(data: &'a [u8], format: Format, header_lines: usize) -> Self {
        Self { data, pos: 0, format, line: header_lines, tokens: Vec::new(), tok: 0 }
    }

    fn place(&self, element: &str, k: usize) -> String {
        match self.format {
            Format::Ascii => format!("line {} (element `{element}` {k})", self.line),
            _ => format!("element `{element}` {k} (binary, byte {})", self.pos),
        }
    }

    fn begin_instance(&mut self, element: &str, k: usize) -> Result<(), String> {
        if self.format != Format::Ascii {
            return Ok(());
        }
        // The next non-empty line holds one element instance.
        loop {
            if self.pos >= self.data.len() {
                return Err(format!("the file ends early: expected element `{element}` {k} (truncated file?)"));
            }
            let end = self.data[self.pos..].iter().position(|&b| b == b'\n').map_or(self.data.len(), |e| self.pos + e);
            let line = std::str::from_utf8(&self.data[self.pos..end])
                .map_err(|_| "invalid (non-UTF-8) bytes in an ASCII PLY body".to_string())?;
            self.pos = end + 1;
            self.line += 1;
            self.tokens = line.split_whitespace().collect();
            self.tok = 0;
            if !self.tokens.is_empty() {
                return Ok(());
            }
        }
    }

    fn end_instance(&mut self) -> Result<(), String> {
        if self.format == Format::Ascii && self.tok != self.tokens.len() {
            return Err(format!("expected {} values on this line, found {}", self.tok, self.tokens.len()));
        }
        Ok(())
    }

    fn scalar(&mut self, s: Scalar) -> Result<f64, String> {
        match self.format {
            Format::Ascii => {
                let Some(t) = self.tokens.get(self.tok) else {
                    return Err(format!("too few values on this line: expected at least {}", self.tok + 1));
                };
                self.tok += 1;
                let v = if s.is_integer() {
                    t.parse::<i64>()
                        .map(|v| v as f64)
                        .map_err(|_| format!("`{t}` is not an integer (property type {s:?})"))?
                } else {
                    t.parse::<f64>().map_err(|_| format!("`{t}` is not a number"))?
                };
                Ok(v)
            }
            Format::BinaryLe | Format::BinaryBe => {
                let n = s.size();
                if self.pos + n > self.data.len() {
                    return Err("the file ends in the middle of the data (truncated file?)".into());
                }
                let mut b = [0u8; 8];
                b[..n].copy_from_slice(&self.data[self.pos..self.pos + n]);
                self.pos += n;
                if self.format == Format::BinaryBe {
                    b[..n].reverse();
                }
                Ok(match s {
                    Scalar::I8 => f64::from(b[0] as i8),
                    Scalar::U8 => f64::from(b[0]),
                    Scalar::I16 => f64::from(i16::from_le_bytes([b[0], b[1]])),
                    Scalar::U16 => f64::from(u16::from_le_bytes([b[0], b[1]])),
                    Scalar::I32 => f64::from(i32::from_le_bytes([b[0], b[1], b[2], b[3]])),
                    Scalar::U32 => f64::from(u32::from_le_bytes([b[0], b[1], b[2], b[3]])),
                    Scalar::F32 => f64::from(f32::from_le_bytes([b[0], b[1], b[2], b[3]])),
                    Scalar::F64 => f64::from_le_bytes(b),
                })
            }
        }
    }
}

/// Writes a triangle mesh as binary little-endian PLY: per vertex `x y z nx
/// ny nz` as `float` (positions and normals rounded to `f32`), per face a
/// `uchar`-counted list of `uint` vertex indices. Written atomically.
///
/// `normals` must have one entry per position; triangles must index
/// `positions`. [`parse_ply`] reads the file back (normalising the normals).
///
/// # Errors
/// [`crate::atomic::AtomicWriteError`] when the file cannot be written.
///
/// # Panics
/// If `normals.len() != positions.len()`.
pub fn write_ply(
    path: &Path,
    positions: &[DVec3],
    normals: &[DVec3],
    triangles: &[[u32; 3]],
) -> Result<(), crate::atomic::AtomicWriteError> {
    assert_eq!(positions.len(), normals.len(), "write_ply: one normal per position");
    crate::atomic::write_atomic(path, |w| {
        write!(
            w,
            "ply\nformat binary_little_endian 1.0\ncomment written by polylight\nelement vertex {}\n\
             property float x\nproperty float y\nproperty float z\n\
             property float nx\nproperty float ny\nproperty float nz\n\
             element face {}\nproperty list uchar uint vertex_indices\nend_header\n",
            positions.len(),
            triangles.len()
        )?;
        for (p, n) in positions.iter().zip(normals) {
            for v in [p.x, p.y, p.z, n.x, n.y, n.z] {
                w.write_all(&(v as f32).to_le_bytes())?;
            }
        }
        for t in triangles {
            w.write_all(&[3])?;
            for i in t {
                w.write_all(&i.to_le_bytes())?;
            }
        }
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn obj_parts_keep_usemtl_groups_and_read_their_mtl() {
        let obj = b"mtllib x.mtl\no a\nusemtl red\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n\
o b\nusemtl lamp\nv 0 0 1\nv 1 0 1\nv 0 1 1\nf 4 5 6\nusemtl red\nv 2 0 0\nv 3 0 0\nv 2 1 0\nf 7 8 9\n";
        let mtl = "newmtl red\nKd 0.5 0.25 0.125\nnewmtl lamp\nKa 2 2 2\nKd 1 1 1\nnewmtl glow\nKe 0 3 0\n";
        let (parts, lib) = parse_obj_parts(obj, Path::new("x.obj"), mtl).unwrap();
        let names: Vec<Option<&str>> = parts.iter().map(|p| p.material.as_deref()).collect();
        assert_eq!(names, [Some("red"), Some("lamp"), Some("red")]);
        assert!(parts.iter().all(|p| p.mesh.positions().len() == 3 && p.mesh.triangles().len() == 1));
        assert_eq!(lib["red"], MtlMaterial { diffuse: Some([0.5, 0.25, 0.125]), emission: None });
        assert_eq!(lib["lamp"].emission, Some([2.0; 3]));
        assert_eq!(lib["glow"].emission, Some([0.0, 3.0, 0.0]));
        // Without an MTL (or a `mtllib`), the names are kept and nothing is known of them.
        let bare = b"usemtl red\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n";
        let (parts, lib) = parse_obj_parts(bare, Path::new("y.obj"), "").unwrap();
        assert_eq!(parts[0].material.as_deref(), Some("red"));
        assert!(lib.is_empty());
        // No `usemtl`: one unnamed part; a bad index is the same error as `parse_obj`'s.
        let (parts, _) = parse_obj_parts(b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", Path::new("z.obj"), "").unwrap();
        assert_eq!((parts.len(), parts[0].material.is_none()), (1, true));
        assert!(parse_obj_parts(b"v 0 0 0\nf 1 2 9\n", Path::new("z.obj"), "").is_err());
    }

    const ASCII: &str = "ply\nformat ascii 1.0\ncomment tetra\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\nelement face 2\nproperty list uchar int vertex_indices\nend_header\n0 0 0 1\n1 0 0 2\n0 1 0 3\n1 1 0 4\n3 0 1 2\n4 0 1 3 2\n";

    fn p() -> &'static Path {
        Path::new("test.ply")
    }

    fn binary(be: bool) -> Vec<u8> {
        let fmt = if be { "binary_big_endian" } else { "binary_little_endian" };
        let mut out = format!(
            "ply\nformat {fmt} 1.0\nelement vertex 3\nproperty double x\nproperty float y\nproperty float z\nproperty float nx\nproperty float ny\nproperty float nz\nelement face 1\nproperty list uchar uint vertex_indices\nend_header\n"
        )
        .into_bytes();
        let f32b = |v: f32| if be { v.to_be_bytes() } else { v.to_le_bytes() };
        for v in [[0.0f32, 0.0, 0.0], [2.0, 0.0, 0.0], [0.0, 3.0, 0.0]] {
            out.extend(if be { f64::from(v[0]).to_be_bytes() } else { f64::from(v[0]).to_le_bytes() });
            out.extend(f32b(v[1]));
            out.extend(f32b(v[2]));
            out.extend(f32b(0.0));
            out.extend(f32b(0.0));
            out.extend(f32b(2.0)); // normalised on load
        }
        out.push(3);
        for i in [0u32, 1, 2] {
            out.extend(if be { i.to_be_bytes() } else { i.to_le_bytes() });
        }
        out
    }

    #[test]
    fn ascii_ply_with_quads_and_extra_properties() {
        let m = parse_ply(ASCII.as_bytes(), p()).unwrap();
        assert_eq!(m.positions().len(), 4);
        assert_eq!(m.triangles(), &[[0, 1, 2], [0, 1, 3], [0, 3, 2]]);
        assert!((m.normals()[0] - DVec3::Z).length() < 1e-12);
    }

    #[test]
    fn binary_ply_both_endians_agree() {
        let a = parse_ply(&binary(false), p()).unwrap();
        let b = parse_ply(&binary(true), p()).unwrap();
        assert_eq!(a, b);
        assert_eq!(a.positions()[2], DVec3::new(0.0, 3.0, 0.0));
        assert_eq!(a.normals()[1], DVec3::Z);
    }

    fn msg(r: Result<TriangleMesh, MeshFileError>) -> String {
        r.unwrap_err().to_string()
    }

    #[test]
    fn corrupt_ply_files_give_located_errors() {
        // Truncated ASCII body.
        let cut = &ASCII[..ASCII.len() - 12];
        let e = msg(parse_ply(cut.as_bytes(), p()));
        assert!(e.contains("test.ply") && e.contains("face"), "{e}");
        // Truncated binary body (every cut point).
        let b = binary(false);
        let header_len = b.len() - (3 * 24 + 13);
        for cut in header_len..b.len() {
            let e = msg(parse_ply(&b[..cut], p()));
            assert!(e.contains("truncated") || e.contains("ends"), "cut {cut}: {e}");
        }
        // Bad header.
        let e = msg(parse_ply(ASCII.replace("ascii", "asci").as_bytes(), p()));
        assert!(e.contains("header line 2") && e.contains("format"), "{e}");
        let e = msg(parse_ply(ASCII.replace("uchar red", "colour red").as_bytes(), p()));
        assert!(e.contains("header line 8") && e.contains("colour"), "{e}");
        let e = msg(parse_ply(b"plx\n", p()));
        assert!(e.contains("header line 1"), "{e}");
        let e = msg(parse_ply(ASCII.replace("end_header\n", "").as_bytes(), p()));
        assert!(e.contains("unexpected") || e.contains("end_header"), "{e}");
        // Bad indices.
        let e = msg(parse_ply(ASCII.replace("3 0 1 2\n", "3 0 1 9\n").as_bytes(), p()));
        assert!(e.contains("line 16") && e.contains("out of range"), "{e}");
        let e = msg(parse_ply(ASCII.replace("3 0 1 2\n", "3 0 -1 2\n").as_bytes(), p()));
        assert!(e.contains("out of range"), "{e}");
        let e = msg(parse_ply(ASCII.replace("3 0 1 2\n", "2 0 1\n").as_bytes(), p()));
        assert!(e.contains("at least 3"), "{e}");
        // Bad numbers and counts.
        let e = msg(parse_ply(ASCII.replace("1 0 0 2\n", "1 zero 0 2\n").as_bytes(), p()));
        assert!(e.contains("line 13") && e.contains("`zero`"), "{e}");
        let e = msg(parse_ply(ASCII.replace("1 0 0 2\n", "1 0 0 2 5\n").as_bytes(), p()));
        assert!(e.contains("line 13"), "{e}");
        let e = msg(parse_ply(ASCII.replace("vertex 4", "vertex 99999999999").as_bytes(), p()));
        assert!(e.contains("MAX_MESH_VERTICES"), "{e}");
        let e = msg(parse_ply(ASCII.replace("vertex 4", "vertex 40").as_bytes(), p()));
        assert!(e.contains("truncated"), "{e}");
        // Garbage after the magic never panics.
        for n in 0..ASCII.len() {
            let _ = parse_ply(&ASCII.as_bytes()[..n], p());
        }
    }

    #[test]
    fn obj_and_gzip_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let obj = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n";
        let path = dir.path().join("quad.obj.gz");
        let mut enc = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
        std::io::Write::write_all(&mut enc, obj.as_bytes()).unwrap();
        std::fs::write(&path, enc.finish().unwrap()).unwrap();
        let m = read_mesh(&path).unwrap();
        assert_eq!(m.triangles().len(), 2);
        assert!((m.normals()[2] - DVec3::Z).length() < 1e-12);
        let bad = dir.path().join("bad.obj");
        std::fs::write(&bad, "v 0 0 0\nf 1 2 3\n").unwrap();
        let e = read_mesh(&bad).unwrap_err().to_string();
        assert!(e.contains("bad.obj"), "{e}");
        let e = read_mesh(&dir.path().join("missing.ply")).unwrap_err().to_string();
        assert!(e.contains("missing.ply"), "{e}");
        let e = read_mesh(&dir.path().join("x.stl")).unwrap_err().to_string();
        assert!(e.contains("x.stl"), "{e}");
    }

    fn gzip(bytes: &[u8]) -> Vec<u8> {
        let mut enc = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
        std::io::Write::write_all(&mut enc, bytes).unwrap();
        enc.finish().unwrap()
    }

    #[test]
    fn absurd_ply_counts_are_refused_before_allocating() {
        let bin = |v: &str, f: &str| {
            format!(
                "ply\nformat binary_little_endian 1.0\nelement vertex {v}\nproperty float x\nproperty float y\nproperty float z\nelement face {f}\nproperty list uchar int vertex_indices\nend_header\n"
            )
            .into_bytes()
        };
        // 2^32 vertices, 2^40 faces: over the limits, whatever follows.
        let e = msg(parse_ply(&bin("4294967296", "1"), p()));
        assert!(e.contains("test.ply") && e.contains("4294967296") && e.contains("MAX_MESH_VERTICES"), "{e}");
        let e = msg(parse_ply(&bin("3", "1099511627776"), p()));
        assert!(e.contains("MAX_MESH_TRIANGLES"), "{e}");
        // Within the limits but more than the body can hold (12 bytes per
        // vertex): refused by size, before the vectors are sized by the header.
        let mut b = bin("1000", "1");
        b.extend([0u8; 1000]);
        let e = msg(parse_ply(&b, p()));
        assert!(e.contains("truncated"), "{e}");
        // Many property-less elements of the largest allowed count: skipped,
        // so the work stays proportional to the file size.
        let mut h = String::from("ply\nformat binary_little_endian 1.0\n");
        for _ in 0..2000 {
            h += "element junk 50\n";
        }
        h += "element vertex 3\nproperty uchar x\nproperty uchar y\nproperty uchar z\nelement face 1\nproperty list uchar uchar vertex_indices\nend_header\n";
        let mut b = h.into_bytes();
        b.extend([0, 0, 0, 1, 0, 0, 0, 1, 0, 3, 0, 1, 2]);
        b.extend([0u8; 40]);
        assert_eq!(parse_ply(&b, p()).unwrap().triangles().len(), 1);
    }

    #[test]
    fn gzip_is_bounded_and_bombs_are_errors() {
        let data = vec![0u8; 4 << 20];
        let gz = gzip(&data);
        assert!(gz.len() < 64 << 10);
        assert_eq!(gunzip_bounded(&gz, 4 << 20).unwrap().len(), 4 << 20);
        // The trailer declares 4 MiB: refused before inflating.
        let e = gunzip_bounded(&gz, 1 << 20).unwrap_err();
        assert!(matches!(e, GunzipError::TooLarge { .. }) && e.to_string().contains("declares 4194304"), "{e}");
        // A lying trailer: inflation stops one byte past the limit.
        let mut lying = gz.clone();
        let n = lying.len();
        lying[n - 4..].copy_from_slice(&16u32.to_le_bytes());
        let e = gunzip_bounded(&lying, 1 << 20).unwrap_err();
        assert!(matches!(e, GunzipError::TooLarge { .. }) && e.to_string().contains("inflates"), "{e}");
        // Through the mesh entry point: a trailer declaring 3 GiB is over
        // MAX_MESH_BYTES and refused at once.
        let mut huge = gzip(ASCII.as_bytes());
        let n = huge.len();
        huge[n - 4..].copy_from_slice(&(3u32 << 30).to_le_bytes());
        let e = parse_mesh_bytes(&huge, Path::new("bomb.ply.gz")).unwrap_err();
        assert!(matches!(e, MeshFileError::Limit { .. }) && e.to_string().contains("bomb.ply.gz"), "{e}");
        // Corrupt gzip names the file.
        let e = parse_mesh_bytes(&gz[..gz.len() / 2], Path::new("cut.ply.gz")).unwrap_err();
        assert!(matches!(e, MeshFileError::Gzip { .. }) && e.to_string().contains("cut.ply.gz"), "{e}");
        // Multi-member gzip (concatenated streams) is one file.
        let (a, b) = ASCII.as_bytes().split_at(100);
        let mut multi = gzip(a);
        multi.extend(gzip(b));
        assert_eq!(parse_mesh_bytes(&multi, Path::new("m.ply")).unwrap(), parse_ply(ASCII.as_bytes(), p()).unwrap());
    }

    #[test]
    fn parse_mesh_bytes_matches_the_format_readers() {
        assert_eq!(
            parse_mesh_bytes(ASCII.as_bytes(), Path::new("a.PLY")).unwrap(),
            parse_ply(ASCII.as_bytes(), p()).unwrap()
        );
        let obj = "v 0 0 0\nv 1 0 0\nv 1 1 0\nf 1 2 3\n";
        let m = parse_mesh_bytes(&gzip(obj.as_bytes()), Path::new("t.obj.gz")).unwrap();
        assert_eq!(m, parse_obj(obj.as_bytes(), Path::new("t.obj")).unwrap());
        let e = parse_mesh_bytes(b"", Path::new("t.stl")).unwrap_err();
        assert!(matches!(e, MeshFileError::UnsupportedFormat { .. }), "{e}");
    }

    #[test]
    fn obj_indices_are_checked_with_line_numbers() {
        for (text, want) in [
            ("v 0 0 0\nv 1 0 0\nv 1 1 0\nf 1 2 0\n", "line 4: `0` refers to position 0"),
            ("v 0 0 0\nv 1 0 0\nv 1 1 0\nf 1 2 4\n", "position 4, but 3 positions"),
            ("v 0 0 0\nv 1 0 0\nv 1 1 0\nf -1 -2 -4\n", "position -4"),
            ("v 0 0 0\nv 1 0 0\nv 1 1 0\nf 1/1 2/1 3/1\n", "texture coordinate 1, but 0"),
            ("v 0 0 0\nv 1 0 0\nv 1 1 0\nvn 0 0 1\nf 1//1 2//1 3//-2\n", "normal -2"),
            ("f 1 2 3\nv 0 0 0\nv 1 0 0\nv 1 1 0\n", "line 1"),
            ("v 0 0 0\nv 1 0 0\nv 1 1 0\nf 1 2 9223372036854775807\n", "position 9223372036854775807"),
        ] {
            let e = msg(parse_obj(text.as_bytes(), Path::new("i.obj")));
            assert!(e.contains("i.obj") && e.contains(want), "{text:?}: {e}");
        }
        let e = msg(parse_obj(b"v 0 0 0\n\xff\n", Path::new("i.obj")));
        assert!(e.contains("line 2: not UTF-8"), "{e}");
        // Relative indices within range are fine.
        let m =
            parse_obj(b"v 0 0 0\nv 1 0 0\nv 1 1 0\nvt 0 0\nvn 0 0 1\nf -3/-1/-1 -2/1/1 -1//1\n", Path::new("i.obj"))
                .unwrap();
        assert_eq!(m.triangles(), &[[0, 1, 2]]);
    }

    /// The Stanford dragon res4 from the optional data folder `../shared/data`
    /// (skipped when absent): 5,205 vertices and 11,102 triangles.
    #[test]
    fn dragon_res4_if_available() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/meshes/dragon_vrip_res4.ply.gz");
        if !path.exists() {
            eprintln!("notice: {} absent, skipping", path.display());
            return;
        }
        let m = read_mesh(&path).unwrap();
        assert_eq!(m.positions().len(), 5205);
        assert_eq!(m.triangles().len(), 11102);
    }

    #[test]
    fn written_ply_reads_back() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("m.ply");
        let pos = vec![DVec3::new(0.0, 0.0, 0.0), DVec3::new(1.0, 0.0, 0.0), DVec3::new(0.0, 1.0, 0.5), DVec3::X];
        let nrm = vec![DVec3::Z, DVec3::Z, DVec3::new(0.0, -0.6, 0.8), DVec3::Y];
        let tris = vec![[0, 1, 2], [1, 3, 2]];
        write_ply(&path, &pos, &nrm, &tris).unwrap();
        let m = read_mesh(&path).unwrap();
        assert_eq!(m.triangles(), &tris[..]);
        for (a, b) in m.positions().iter().zip(&pos) {
            assert_eq!(a.as_vec3(), b.as_vec3());
        }
        for (a, b) in m.normals().iter().zip(&nrm) {
            assert!((*a - *b).length() < 1e-7, "{a} {b}");
        }
    }
}
