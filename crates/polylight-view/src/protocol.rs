//! The viewer's wire protocol (`docs/viewer.md`): JSON text messages from
//! the client, validated here with the same rules as a scene file's lights
//! and camera; binary mesh and frame messages from the server.
//!
//! Everything in this module is pure (no I/O), so the validation is tested
//! without a server.

use glam::DVec3;
use polylight_core::scene::camera::Camera;
use polylight_core::scene::light::PolygonLight;
use polylight_engine::{Change, Method};
use polylight_io::scene_desc::MaterialDesc;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Longest client message (bytes of JSON text) that is parsed; a longer
/// one gets an error `too_large` and is dropped.
pub const MAX_MESSAGE_BYTES: usize = 64 * 1024;

/// Messages above this size (bytes) close the connection at the WebSocket
/// layer without being read into memory; between [`MAX_MESSAGE_BYTES`] and
/// this, the client gets an error and stays connected.
pub const HARD_MAX_MESSAGE_BYTES: usize = 1024 * 1024;

/// Client messages per second a connection may send on average (a token
/// bucket of this many tokens, refilled at this rate per second). Pointer
/// drags send at the display rate (≤ 60–144 Hz) plus camera moves; more
/// than this is dropped with an error `rate_limited`.
pub const MAX_MESSAGES_PER_SECOND: f64 = 200.0;

/// Most lights in one update.
pub const MAX_LIGHTS: usize = 8;

/// Most vertices of one light polygon.
pub const MAX_LIGHT_VERTICES: usize = 64;

/// Most pixels (width × height) of a client's camera: its primary rays
/// decide which vertices are shaded.
pub const MAX_CAMERA_PIXELS: usize = 1920 * 1080;

/// Magic of the mesh message (`docs/viewer.md` § Binary messages).
pub const MESH_MAGIC: [u8; 4] = *b"PLVM";

/// Magic of a frame message.
pub const FRAME_MAGIC: [u8; 4] = *b"PLVF";

/// Magic of a reference-image message (`docs/viewer.md`).
pub const REFERENCE_MAGIC: [u8; 4] = *b"PLVR";

/// Most samples per pixel of a ground-truth check.
pub const MAX_REFERENCE_SPP: u32 = 1024;

/// Version of the binary layouts.
pub const BINARY_VERSION: u32 = 1;

/// Frame payload format: linear RGB `f32` per vertex.
pub const FRAME_FORMAT_F32_RGB: u32 = 1;

/// A light as the client sends it (the scene file's `[[lights]]` fields).
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct LightMsg {
    /// Polygon vertices in order (planar, convex, ≥ 3).
    pub vertices: Vec<[f64; 3]>,
    /// Constant linear RGB radiance (≥ 0).
    pub radiance: [f64; 3],
    /// Emit to both sides.
    #[serde(default)]
    pub two_sided: bool,
}

/// A camera as the client sends it: the scene file's `[camera]` table
/// (width and height are those of the server's view, its primary rays).
pub type CameraMsg = polylight_io::scene_desc::CameraDesc;

/// A client message.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum ClientMessage {
    /// Changes of the client's state; every field optional, at least one given.
    Update {
        /// Replaces all lights.
        #[serde(default)]
        lights: Option<Vec<LightMsg>>,
        /// Replaces the camera.
        #[serde(default)]
        camera: Option<CameraMsg>,
        /// `bspvt`, `wang` or `unshadowed`.
        #[serde(default)]
        method: Option<String>,
        /// SH order, one of the server's `--orders`.
        #[serde(default)]
        order: Option<usize>,
        /// Material slot → choice (`scene:NAME` or `merl:FILE`).
        #[serde(default)]
        materials: Option<BTreeMap<String, String>>,
    },
    /// Render the Monte Carlo reference of the client's current view and
    /// compare it with the SH frame (replaces a running one).
    Reference {
        /// Samples per pixel, a perfect square up to [`MAX_REFERENCE_SPP`].
        spp: u32,
        /// Exposure (stops) of the reference PNG and the tone-mapped metrics.
        #[serde(default)]
        exposure: f64,
    },
    /// Stop the running reference (after its current pass).
    CancelReference {},
    /// The BSPVT cube map of shading point `index` (a mesh vertex).
    Vertex {
        /// Index into the mesh message's vertices.
        index: usize,
    },
}

/// A validated client message.
#[derive(Debug, Clone, PartialEq)]
pub enum Request {
    /// A change of the client's state.
    Update(Box<Update>),
    /// A ground-truth check.
    Reference {
        /// Samples per pixel.
        spp: u32,
        /// Exposure in stops.
        exposure: f64,
    },
    /// Stop the ground-truth check.
    CancelReference,
    /// A vertex's cube map.
    Vertex(usize),
}

/// What the validation of a client message needs to know about the server.
#[derive(Debug, Clone)]
pub struct Rules {
    /// Shading points of the mesh.
    pub points: usize,
    /// Orders the client may ask for.
    pub orders: Vec<usize>,
    /// The scene's material slots with their descriptions.
    pub materials: BTreeMap<String, MaterialDesc>,
    /// MERL files (names) in `--brdf-dir`.
    pub brdf_files: Vec<String>,
    /// `--brdf-dir`.
    pub brdf_dir: Option<PathBuf>,
}

impl Rules {
    /// Every material choice a client may send: `scene:NAME` for each of
    /// the scene's materials, `merl:FILE` for each file of `--brdf-dir`.
    #[must_use]
    pub fn material_choices(&self) -> Vec<String> {
        let scene = self.materials.keys().map(|k| format!("scene:{k}"));
        scene.chain(self.brdf_files.iter().map(|f| format!("merl:{f}"))).collect()
    }
}

/// A validated update: the engine's typed [`Change`] (`None` fields are
/// unchanged) and how many client messages it stands for.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Update {
    /// What changes.
    pub change: Change,
    /// Client messages merged into this update ("latest wins").
    pub messages: u32,
}

impl Update {
    /// Folds a newer update into this pending one: every field the newer
    /// one sets replaces this one's (the single pending slot of a client).
    pub fn merge(&mut self, newer: Update) {
        self.change.merge(newer.change);
        self.messages += newer.messages;
    }
}

/// Classes of refused client messages (the `what` of an error message).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ErrorKind {
    /// Not JSON, not a known message, a wrong type or an unknown field.
    Malformed,
    /// Well-formed but invalid values (light, camera, method, order, material).
    Invalid,
    /// Longer than [`MAX_MESSAGE_BYTES`].
    TooLarge,
    /// Over [`MAX_MESSAGES_PER_SECOND`].
    RateLimited,
    /// A binary message (the client sends text only).
    Binary,
    /// The frame could not be rendered.
    Render,
    /// Sent before the scene is ready (`hello`).
    NotReady,
}

/// A refused client message: its class and what was wrong.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{message}")]
pub struct ClientError {
    /// The class.
    pub kind: ErrorKind,
    /// What was wrong, naming the field.
    pub message: String,
}

impl ClientError {
    /// An error of `kind`.
    pub fn new(kind: ErrorKind, message: impl Into<String>) -> Self {
        Self { kind, message: message.into() }
    }

    fn invalid(message: impl Into<String>) -> Self {
        Self::new(ErrorKind::Invalid, message)
    }
}

/// Parses and validates one client text message.
///
/// # Errors
/// A [`ClientError`] naming what was wrong.
pub fn parse_message(text: &str, rules: &Rules) -> Result<Request, ClientError> {
    if text.len() > MAX_MESSAGE_BYTES {
        return Err(ClientError::new(
            ErrorKind::TooLarge,
            format!("message of {} bytes exceeds MAX_MESSAGE_BYTES = {MAX_MESSAGE_BYTES}", text.len()),
        ));
    }
    let msg: ClientMessage = serde_json::from_str(text)
        .map_err(|e| ClientError::new(ErrorKind::Malformed, format!("malformed message: {e}")))?;
    let (lights, camera, method, order, materials) = match msg {
        ClientMessage::Update { lights, camera, method, order, materials } => {
            (lights, camera, method, order, materials)
        }
        ClientMessage::Reference { spp, exposure } => {
            let k = f64::from(spp).sqrt().round() as u32;
            if spp == 0 || k * k != spp || spp > MAX_REFERENCE_SPP {
                return Err(ClientError::invalid(format!(
                    "reference: spp must be a perfect square between 1 and MAX_REFERENCE_SPP = {MAX_REFERENCE_SPP}, got {spp}"
                )));
            }
            if !(exposure.is_finite() && exposure.abs() <= 64.0) {
                return Err(ClientError::invalid(format!(
                    "reference: exposure must be finite, in [-64, 64], got {exposure}"
                )));
            }
            return Ok(Request::Reference { spp, exposure });
        }
        ClientMessage::CancelReference {} => return Ok(Request::CancelReference),
        ClientMessage::Vertex { index } => {
            if index >= rules.points {
                return Err(ClientError::invalid(format!(
                    "vertex: index {index} is out of range (the mesh has {} vertices)",
                    rules.points
                )));
            }
            return Ok(Request::Vertex(index));
        }
    };
    if lights.is_none() && camera.is_none() && method.is_none() && order.is_none() && materials.is_none() {
        return Err(ClientError::invalid(
            "update: give at least one of `lights`, `camera`, `method`, `order`, `materials`",
        ));
    }
    let mut change = Change::default();
    if let Some(lights) = lights {
        change.lights = Some(validate_lights(&lights)?);
    }
    if let Some(c) = camera {
        change.camera = Some(validate_camera(&c)?);
    }
    if let Some(m) = method {
        let known = frame_methods();
        change.method = Some(
            m.parse::<Method>()
                .ok()
                .filter(|m| known.contains(&m.name()))
                .ok_or_else(|| ClientError::invalid(format!("method: unknown method `{m}` (known: {known:?})")))?,
        );
    }
    if let Some(o) = order {
        if !rules.orders.contains(&o) {
            return Err(ClientError::invalid(format!(
                "order: {o} is not one of the precomputed orders {:?}",
                rules.orders
            )));
        }
        change.order = Some(o);
    }
    for (slot, choice) in materials.unwrap_or_default() {
        if !rules.materials.contains_key(&slot) {
            let known: Vec<&String> = rules.materials.keys().collect();
            return Err(ClientError::invalid(format!("materials: no material slot `{slot}` (known: {known:?})")));
        }
        let desc =
            material_choice(&choice, rules).map_err(|why| ClientError::invalid(format!("materials.{slot}: {why}")))?;
        change.materials.insert(slot, desc);
    }
    Ok(Request::Update(Box::new(Update { change, messages: 1 })))
}

/// The lights of an update, validated as a scene file's `[[lights]]`
/// ([`PolygonLight::new`]: finite, planar, convex, non-degenerate,
/// radiance finite and ≥ 0).
///
/// # Errors
/// The first invalid light, by index.
pub fn validate_lights(lights: &[LightMsg]) -> Result<Vec<PolygonLight>, ClientError> {
    if lights.is_empty() || lights.len() > MAX_LIGHTS {
        return Err(ClientError::invalid(format!(
            "lights: give 1 to MAX_LIGHTS = {MAX_LIGHTS} lights, got {}",
            lights.len()
        )));
    }
    lights
        .iter()
        .enumerate()
        .map(|(k, l)| {
            if l.vertices.len() > MAX_LIGHT_VERTICES {
                return Err(ClientError::invalid(format!(
                    "lights[{k}]: {} vertices exceed MAX_LIGHT_VERTICES = {MAX_LIGHT_VERTICES}",
                    l.vertices.len()
                )));
            }
            let v = l.vertices.iter().map(|p| DVec3::from_array(*p)).collect();
            PolygonLight::new(v, l.radiance, l.two_sided).map_err(|e| ClientError::invalid(format!("lights[{k}]: {e}")))
        })
        .collect()
}

/// A camera of an update, validated as a scene file's `[camera]`
/// ([`Camera::look_at`]) and at most [`MAX_CAMERA_PIXELS`] pixels.
///
/// # Errors
/// What is wrong with it.
pub fn validate_camera(c: &CameraMsg) -> Result<Camera, ClientError> {
    if c.width.saturating_mul(c.height) > MAX_CAMERA_PIXELS {
        return Err(ClientError::invalid(format!(
            "camera: {} × {} pixels exceed MAX_CAMERA_PIXELS = {MAX_CAMERA_PIXELS}",
            c.width, c.height
        )));
    }
    c.camera().map_err(|e| ClientError::invalid(format!("camera: {e}")))
}

/// Whether `name` is a bare file name: no folder, no `..`, not hidden.
#[must_use]
pub fn is_bare_file_name(name: &str) -> bool {
    !name.is_empty()
        && !name.starts_with('.')
        && !name.contains(['/', '\\', '\0', ':'])
        && Path::new(name).file_name().is_some_and(|f| f == name)
}

/// The description a material choice stands for.
fn material_choice(choice: &str, rules: &Rules) -> Result<MaterialDesc, String> {
    if let Some(name) = choice.strip_prefix("scene:") {
        return rules.materials.get(name).cloned().ok_or_else(|| format!("no scene material `{name}`"));
    }
    if let Some(file) = choice.strip_prefix("merl:") {
        if !is_bare_file_name(file) {
            return Err(format!("`{file}` is not a bare file name (MERL files are chosen by name from --brdf-dir)"));
        }
        let Some(dir) = &rules.brdf_dir else {
            return Err("no --brdf-dir was given to the server".into());
        };
        if !rules.brdf_files.iter().any(|f| f == file) {
            return Err(format!("no MERL file `{file}` in --brdf-dir (known: {:?})", rules.brdf_files));
        }
        return Ok(MaterialDesc::Merl { file: dir.join(file) });
    }
    Err(format!("unknown choice `{choice}`: expected `scene:NAME` or `merl:FILE`"))
}

/// The MERL files of a folder: regular files named `*.binary` or
/// `*.binary.gz`, sorted.
///
/// # Errors
/// An unreadable folder.
pub fn list_brdf_files(dir: &Path) -> std::io::Result<Vec<String>> {
    let mut files = Vec::new();
    for entry in std::fs::read_dir(dir)? {
        let entry = entry?;
        if !entry.file_type()?.is_file() {
            continue;
        }
        if let Some(name) = entry.file_name().to_str()
            && (name.ends_with(".binary") || name.ends_with(".binary.gz"))
            && is_bare_file_name(name)
        {
            files.push(name.to_string());
        }
    }
    files.sort();
    Ok(files)
}

fn header(magic: [u8; 4], a: u32, b: u32, c: u32) -> Vec<u8> {
    let mut out = Vec::new();
    out.extend_from_slice(&magic);
    for v in [a, b, c] {
        out.extend_from_slice(&v.to_le_bytes());
    }
    out
}

fn put_f32s(out: &mut Vec<u8>, values: impl Iterator<Item = f32>) {
    for v in values {
        out.extend_from_slice(&v.to_le_bytes());
    }
}

/// The mesh message: a 16-byte header (`PLVM`, version, vertex count,
/// triangle count, all `u32` little-endian), then positions (`3n` f32),
/// normals (`3n` f32), triangle indices (`3t` u32) and per-vertex material
/// indices (`n` u32, into the `hello` message's `materials`).
#[must_use]
pub fn encode_mesh(positions: &[DVec3], normals: &[DVec3], triangles: &[[u32; 3]], materials: &[u32]) -> Vec<u8> {
    let n = positions.len();
    let mut out = header(MESH_MAGIC, BINARY_VERSION, n as u32, triangles.len() as u32);
    out.reserve(n * 28 + triangles.len() * 12);
    put_f32s(&mut out, positions.iter().flat_map(|p| p.to_array()).map(|x| x as f32));
    put_f32s(&mut out, normals.iter().flat_map(|p| p.to_array()).map(|x| x as f32));
    for v in triangles.iter().flatten().chain(materials) {
        out.extend_from_slice(&v.to_le_bytes());
    }
    out
}

/// A frame message: a 16-byte header (`PLVF`, frame number, vertex count,
/// format = [`FRAME_FORMAT_F32_RGB`]), then linear RGB radiance per vertex
/// (`3n` f32 little-endian), exactly `polylight_engine::Renderer::radiance`.
#[must_use]
pub fn encode_frame(frame: u32, radiance: &[[f32; 3]]) -> Vec<u8> {
    let mut out = header(FRAME_MAGIC, frame, radiance.len() as u32, FRAME_FORMAT_F32_RGB);
    out.reserve(radiance.len() * 12);
    put_f32s(&mut out, radiance.iter().flatten().copied());
    out
}

/// Decodes a frame message (for tests and clients written in Rust): frame
/// number and radiance.
///
/// # Errors
/// A wrong magic, format or length.
pub fn decode_frame(bytes: &[u8]) -> Result<(u32, Vec<[f32; 3]>), String> {
    if bytes.len() < 16 || bytes[..4] != FRAME_MAGIC {
        return Err("not a frame message".into());
    }
    let word = |k: usize| u32::from_le_bytes(bytes[4 * k..4 * k + 4].try_into().expect("4 bytes"));
    let (frame, n, format) = (word(1), word(2) as usize, word(3));
    if format != FRAME_FORMAT_F32_RGB || bytes.len() != 16 + 12 * n {
        return Err(format!("frame of format {format}, {} bytes for {n} vertices", bytes.len()));
    }
    let f = |k: usize| f32::from_le_bytes(bytes[16 + 4 * k..20 + 4 * k].try_into().expect("4 bytes"));
    Ok((frame, (0..n).map(|v| [f(3 * v), f(3 * v + 1), f(3 * v + 2)]).collect()))
}

/// The methods a frame may use: every method of the engine but the Monte
/// Carlo reference (the page asks for it apart, `reference` messages).
#[must_use]
pub fn frame_methods() -> Vec<&'static str> {
    Method::ALL.iter().filter(|m| **m != Method::Reference).map(Method::name).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use polylight_core::methods::ShMethod;

    fn rules() -> Rules {
        let mut materials = BTreeMap::new();
        materials.insert("white".to_string(), MaterialDesc::Lambert { albedo: [0.8; 3] });
        Rules { points: 10, orders: vec![4, 8], materials, brdf_files: vec!["a.binary".into()], brdf_dir: None }
    }

    fn parse(text: &str, r: &Rules) -> Result<Update, ClientError> {
        parse_message(text, r).map(|q| match q {
            Request::Update(c) => *c,
            other => panic!("{other:?}"),
        })
    }

    const QUAD: &str =
        r#"{"vertices":[[-0.5,1.5,-0.5],[0.5,1.5,-0.5],[0.5,1.5,0.5],[-0.5,1.5,0.5]],"radiance":[4,4,4]}"#;

    #[test]
    fn a_good_update_parses() {
        let t = format!(r#"{{"type":"update","lights":[{QUAD}],"method":"wang","order":8}}"#);
        let c = parse(&t, &rules()).unwrap();
        assert_eq!(c.change.lights.unwrap().len(), 1);
        assert_eq!((c.change.method, c.change.order), (Some(Method::Sh(ShMethod::Wang)), Some(8)));
    }

    #[test]
    fn each_bad_input_names_what_is_wrong() {
        let r = rules();
        let cases: &[(&str, ErrorKind, &str)] = &[
            ("{", ErrorKind::Malformed, "malformed"),
            (r#"{"type":"update","colour":1}"#, ErrorKind::Malformed, "unknown field `colour`"),
            (r#"{"type":"dance"}"#, ErrorKind::Malformed, "unknown variant `dance`"),
            (r#"{"type":"update","order":NaN}"#, ErrorKind::Malformed, "malformed"),
            (r#"{"type":"update"}"#, ErrorKind::Invalid, "at least one"),
            (r#"{"type":"update","order":5}"#, ErrorKind::Invalid, "order: 5"),
            (r#"{"type":"update","method":"magic"}"#, ErrorKind::Invalid, "unknown method `magic`"),
            (r#"{"type":"update","method":"reference"}"#, ErrorKind::Invalid, "unknown method `reference`"),
            (r#"{"type":"update","materials":{"white":"merl:../x.binary"}}"#, ErrorKind::Invalid, "bare file name"),
            (r#"{"type":"update","materials":{"white":"merl:a.binary"}}"#, ErrorKind::Invalid, "no --brdf-dir"),
            (r#"{"type":"update","materials":{"black":"scene:white"}}"#, ErrorKind::Invalid, "no material slot"),
            (
                r#"{"type":"update","lights":[{"vertices":[[0,1,0],[0,1,2],[1,1,0.5],[2,1,2],[2,1,0]],"radiance":[1,1,1]}]}"#,
                ErrorKind::Invalid,
                "not convex",
            ),
            (
                r#"{"type":"update","lights":[{"vertices":[[0,1,0],[1,1,0],[2,1,0]],"radiance":[1,1,1]}]}"#,
                ErrorKind::Invalid,
                "degenerate",
            ),
            (
                r#"{"type":"update","camera":{"eye":[0,1,1],"target":[0,1,1],"up":[0,1,0],"fov_y":45,"width":8,"height":8}}"#,
                ErrorKind::Invalid,
                "coincide",
            ),
        ];
        for (text, kind, needle) in cases {
            let e = parse(text, &r).unwrap_err();
            assert_eq!(e.kind, *kind, "{text}: {e}");
            assert!(e.message.contains(needle), "{text}: `{e}` should mention `{needle}`");
        }
        let big = format!(r#"{{"type":"update","pad":"{}"}}"#, "x".repeat(MAX_MESSAGE_BYTES));
        assert_eq!(parse(&big, &r).unwrap_err().kind, ErrorKind::TooLarge);
        for bad in [
            r#"{"type":"reference","spp":15}"#,
            r#"{"type":"reference","spp":4096}"#,
            r#"{"type":"reference","spp":0}"#,
        ] {
            assert!(parse(bad, &r).unwrap_err().message.contains("perfect square"), "{bad}");
        }
        assert_eq!(
            parse_message(r#"{"type":"reference","spp":16}"#, &r).unwrap(),
            Request::Reference { spp: 16, exposure: 0.0 }
        );
        assert_eq!(parse_message(r#"{"type":"cancel_reference"}"#, &r).unwrap(), Request::CancelReference);
        assert_eq!(parse_message(r#"{"type":"vertex","index":9}"#, &r).unwrap(), Request::Vertex(9));
        assert!(parse(r#"{"type":"vertex","index":10}"#, &r).unwrap_err().message.contains("out of range"));
    }

    #[test]
    fn file_names_only() {
        for bad in ["", ".", "..", "../a.binary", "a/b.binary", "/etc/passwd", "a\\b", ".hidden", "c:x"] {
            assert!(!is_bare_file_name(bad), "{bad}");
        }
        assert!(is_bare_file_name("fruitwood-241.binary"));
    }

    #[test]
    fn frames_round_trip() {
        let r = vec![[1.0, 2.0, 3.5], [0.0, -0.0, f32::MIN_POSITIVE]];
        let (k, back) = decode_frame(&encode_frame(7, &r)).unwrap();
        assert_eq!(k, 7);
        assert_eq!(
            back.iter().flatten().map(|v| v.to_bits()).collect::<Vec<_>>(),
            r.iter().flatten().map(|v| v.to_bits()).collect::<Vec<_>>()
        );
    }

    #[test]
    fn newer_changes_replace_older_ones() {
        let r = rules();
        let mut a = parse(r#"{"type":"update","order":4,"method":"wang"}"#, &r).unwrap();
        a.merge(parse(r#"{"type":"update","order":8}"#, &r).unwrap());
        assert_eq!((a.change.order, a.change.method, a.messages), (Some(8), Some(Method::Sh(ShMethod::Wang)), 2));
    }
}
