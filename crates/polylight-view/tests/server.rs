//! The viewer server end to end on a small blocker scene written by the
//! test (a floor, a square blocker, a quad light), with tokio-tungstenite
//! as the client: frames equal the engine's bit for bit, sessions are
//! independent, bad input gets an error and the connection stays usable,
//! only the page's folder is served.

use futures_util::{SinkExt, StreamExt};
use polylight_core::methods::ShMethod;
use polylight_core::progress::NoProgress;
use polylight_core::visibility::PrecomputeSettings;
use polylight_engine::{Renderer, RendererOptions, VisibilityOutcome};
use polylight_view::protocol::{self, MAX_MESSAGE_BYTES, MAX_MESSAGES_PER_SECOND};
use polylight_view::{Viewer, ViewerConfig, ViewerHandle};
use serde_json::{Value, json};
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::time::Duration;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;

type Ws = tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

/// How long a test waits for any one server message.
const TIMEOUT: Duration = Duration::from_secs(60);

const ORDERS: [usize; 2] = [4, 8];

/// The blocker scene (as scenes/blocker.toml) at 96 × 72 pixels, with its meshes.
fn write_scene(dir: &Path) -> PathBuf {
    let repo = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes");
    for f in ["blocker_floor.obj", "blocker_square.obj"] {
        std::fs::copy(repo.join(f), dir.join(f)).unwrap();
    }
    let scene = dir.join("tiny.toml");
    std::fs::write(
        &scene,
        r#"[camera]
eye = [0.0, 2.2, 2.4]
target = [0.0, 0.0, 0.0]
up = [0.0, 1.0, 0.0]
fov_y = 45.0
width = 96
height = 72

[materials.white]
type = "lambert"
albedo = [0.8, 0.8, 0.8]

[materials.grey]
type = "ggx"
roughness = 0.3
specular = [0.04, 0.04, 0.04]

[[meshes]]
file = "blocker_floor.obj"
material = "white"

[[meshes]]
file = "blocker_square.obj"
material = "grey"

[[lights]]
vertices = [[-0.5, 1.5, -0.5], [0.5, 1.5, -0.5], [0.5, 1.5, 0.5], [-0.5, 1.5, 0.5]]
radiance = [4.0, 4.0, 4.0]
two_sided = false
"#,
    )
    .unwrap();
    scene
}

fn precompute_settings() -> PrecomputeSettings {
    PrecomputeSettings { resolution: 8, ..PrecomputeSettings::default() }
}

struct Fixture {
    dir: tempfile::TempDir,
    scene: PathBuf,
    addr: SocketAddr,
    handle: ViewerHandle,
}

async fn start() -> Fixture {
    start_with(write_scene).await
}

/// The server on the scene `write` puts in a fresh folder.
async fn start_with(write: fn(&Path) -> PathBuf) -> Fixture {
    let dir = tempfile::tempdir().unwrap();
    let scene = write(dir.path());
    let web = dir.path().join("web");
    std::fs::create_dir(&web).unwrap();
    std::fs::write(web.join("index.html"), "<!doctype html><title>page</title>").unwrap();
    std::fs::write(dir.path().join("secret.txt"), "SECRET-OUTSIDE-WEB").unwrap();
    let mut config = ViewerConfig::new(scene.clone());
    config.orders = ORDERS.to_vec();
    config.precompute = precompute_settings();
    config.web_dir = web;
    config.threads = 2;
    config.options.cache_dir = Some(dir.path().to_path_buf());
    let viewer = Viewer::bind(config, "127.0.0.1:0".parse().unwrap()).await.unwrap();
    let (addr, handle) = (viewer.local_addr(), viewer.handle());
    tokio::spawn(viewer.serve());
    Fixture { dir, scene, addr, handle }
}

/// The renderer options of the viewer's sessions (its default point set).
fn viewer_options() -> RendererOptions {
    ViewerConfig::new(PathBuf::new()).options
}

/// The engine's renderer of the fixture's scene, from the cache the server wrote.
fn engine(f: &Fixture) -> Renderer {
    let options = RendererOptions { cache_dir: Some(f.dir.path().to_path_buf()), ..viewer_options() };
    let mut r = Renderer::open(&f.scene, options).unwrap();
    let settings = PrecomputeSettings { sh_order: 8, ..precompute_settings() };
    let outcome = r.ensure_visibility(&f.scene.with_extension("bspvt"), &settings, None, &NoProgress).unwrap();
    assert_eq!(outcome, VisibilityOutcome::Cached, "the server wrote the cache `polylight precompute` would");
    r
}

async fn connect(addr: SocketAddr) -> Ws {
    tokio_tungstenite::connect_async(format!("ws://{addr}/ws")).await.unwrap().0
}

/// The next text message (as JSON) or binary message.
async fn next(ws: &mut Ws) -> Result<Value, Vec<u8>> {
    loop {
        let m = tokio::time::timeout(TIMEOUT, ws.next()).await.expect("timed out").expect("closed").unwrap();
        match m {
            Message::Text(t) => return Ok(serde_json::from_str(t.as_str()).unwrap()),
            Message::Binary(b) => return Err(b.to_vec()),
            _ => {}
        }
    }
}

/// Reads up to the `hello` and the mesh; returns the hello.
async fn handshake(ws: &mut Ws) -> Value {
    let hello = loop {
        match next(ws).await {
            Ok(v) if v["type"] == "hello" => break v,
            Ok(v) if v["type"] == "progress" => {
                let (done, total) = (v["done"].as_u64().unwrap(), v["total"].as_u64().unwrap());
                assert!(total == 0 || done <= total, "{v}");
            }
            other => panic!("before hello: {other:?}"),
        }
    };
    let mesh = next(ws).await.expect_err("the mesh is binary");
    assert_eq!(&mesh[..4], b"PLVM");
    hello
}

/// The next frame: its stats and radiance. Panics on an error message.
async fn frame(ws: &mut Ws) -> (Value, Vec<[f32; 3]>) {
    let stats = match next(ws).await {
        Ok(v) if v["type"] == "stats" => v,
        other => panic!("expected stats, got {other:?}"),
    };
    let bytes = next(ws).await.expect_err("a frame is binary");
    let (k, radiance) = protocol::decode_frame(&bytes).unwrap();
    assert_eq!(Value::from(k), stats["frame"]);
    (stats, radiance)
}

/// The next error message (skipping frames).
async fn error(ws: &mut Ws) -> Value {
    loop {
        match next(ws).await {
            Ok(v) if v["type"] == "error" => return v,
            _ => {}
        }
    }
}

async fn send(ws: &mut Ws, v: Value) {
    ws.send(Message::text(v.to_string())).await.unwrap();
}

fn bits(r: &[[f32; 3]]) -> Vec<u32> {
    r.iter().flatten().map(|v| v.to_bits()).collect()
}

fn light(dx: f64) -> Value {
    let v: Vec<[f64; 3]> = [[-0.5, 1.5, -0.5], [0.5, 1.5, -0.5], [0.5, 1.5, 0.5], [-0.5, 1.5, 0.5]]
        .map(|[x, y, z]| [x + dx, y, z])
        .to_vec();
    json!({"vertices": v, "radiance": [4.0, 4.0, 4.0], "two_sided": false})
}

fn polygon_light(l: &Value) -> polylight_core::scene::light::PolygonLight {
    let m: protocol::LightMsg = serde_json::from_value(l.clone()).unwrap();
    protocol::validate_lights(&[m]).unwrap().remove(0)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn first_frame_equals_the_engine_bit_for_bit_and_moving_back_restores_it() {
    let f = start().await;
    let mut ws = connect(f.addr).await;
    let hello = handshake(&mut ws).await;
    assert_eq!(hello["orders"], json!(ORDERS));
    assert!(hello["precompute"].as_str().unwrap().starts_with("computed"), "{hello}");
    let (stats, first) = frame(&mut ws).await;
    assert_eq!((stats["method"].as_str(), stats["order"].as_u64()), (Some("bspvt"), Some(4)));

    // The engine, as `polylight render SCENE --method bspvt --order 4` runs it.
    let mut r = engine(&f);
    let e = sh_frame(&mut r, ShMethod::Bspvt, 4).unwrap();
    assert_eq!(bits(&first), bits(r.radiance().unwrap()), "first frame = the engine's per-vertex radiance");
    assert_eq!(stats["points_shaded"].as_u64(), Some(e.visible_points as u64));
    assert!(first.iter().any(|c| c[0] > 0.0));

    // A light move changes the frame (light step); moving back restores frame 1 exactly.
    send(&mut ws, json!({"type": "update", "lights": [light(0.3)]})).await;
    let (s, moved) = frame(&mut ws).await;
    assert_ne!(bits(&moved), bits(&first));
    assert!(s["light_points"].as_u64().unwrap() > 0, "{s}");
    r.set_lights(vec![polygon_light(&light(0.3))]).unwrap();
    sh_frame(&mut r, ShMethod::Bspvt, 4).unwrap();
    assert_eq!(bits(&moved), bits(r.radiance().unwrap()));
    send(&mut ws, json!({"type": "update", "lights": hello["lights"]})).await;
    let (_, back) = frame(&mut ws).await;
    assert_eq!(bits(&back), bits(&first), "moving the light back returns the first frame");

    // Method and order: the engine's frame of the same state.
    send(&mut ws, json!({"type": "update", "method": "wang", "order": 8})).await;
    let (s, wang) = frame(&mut ws).await;
    assert_eq!((s["method"].as_str(), s["order"].as_u64()), (Some("wang"), Some(8)));
    r.set_lights(vec![polygon_light(&hello["lights"][0])]).unwrap();
    sh_frame(&mut r, ShMethod::Wang, 8).unwrap();
    assert_eq!(bits(&wang), bits(r.radiance().unwrap()));

    // A camera-only change: no light step for points already cached.
    send(&mut ws, json!({"type": "update", "method": "bspvt", "order": 4})).await;
    frame(&mut ws).await;
    let cam = json!({"eye": [0.0, 2.2, 2.41], "target": [0.0, 0.0, 0.0], "up": [0.0, 1.0, 0.0], "fov_y": 45.0, "width": 96, "height": 72});
    send(&mut ws, json!({"type": "update", "camera": cam})).await;
    let (s, _) = frame(&mut ws).await;
    assert!(s["primary_ms"].as_f64().unwrap() > 0.0);
    assert!(s["light_points"].as_u64().unwrap() < s["points_shaded"].as_u64().unwrap(), "{s}");

    // A material from the scene's list: the engine's frame with that material.
    send(&mut ws, json!({"type": "update", "materials": {"grey": "scene:white"}})).await;
    let (_, mat) = frame(&mut ws).await;
    let white = r.desc().materials["white"].get_ref().clone();
    r.set_film(polylight_core::render::film::FilmSettings::point()).unwrap();
    r.set_camera(polylight_view::protocol::validate_camera(&serde_json::from_value(cam).unwrap()).unwrap());
    r.set_material("grey", white).unwrap();
    sh_frame(&mut r, ShMethod::Bspvt, 4).unwrap();
    assert_eq!(bits(&mat), bits(r.radiance().unwrap()));
}

/// The committed Cornell box (scenes/cornell.toml) in a fresh folder.
fn write_cornell(dir: &Path) -> PathBuf {
    let repo = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes");
    for f in ["cornell.toml", "cornell.obj", "cornell.mtl"] {
        std::fs::copy(repo.join(f), dir.join(f)).unwrap();
    }
    dir.join("cornell.toml")
}

/// A plain OBJ room in the viewer: the server's precomputation tessellates
/// it and makes its light's plane layer (the ceiling lies behind the
/// light), and the first frame is the engine's, lit.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_cornell_box_is_lit_in_the_viewer_as_in_the_engine() {
    let f = start_with(write_cornell).await;
    let mut ws = connect(f.addr).await;
    handshake(&mut ws).await;
    let (stats, first) = frame(&mut ws).await;
    let r = &mut engine(&f);
    assert!(r.scene().shading().len() > 10_000, "tessellated: {}", r.scene().shading().len());
    assert_eq!(r.loaded_plane_layers().len(), 1, "the light's plane layer is in the server's cache");
    let e = sh_frame(r, ShMethod::Bspvt, 4).unwrap();
    assert_eq!(bits(&first), bits(r.radiance().unwrap()), "first frame = the engine's per-vertex radiance");
    let seen = stats["points_shaded"].as_u64().unwrap() as usize;
    assert_eq!(seen, e.visible_points);
    let lit = first.iter().filter(|c| c[0] > 1e-3).count();
    assert!(2 * lit > seen, "{lit} of {seen} seen points are lit");
    // The ground-truth check uses the session's (physical) visibility too:
    // with rays to infinity its reference would be black (100 % off).
    send(&mut ws, json!({"type": "reference", "spp": 16})).await;
    let last = loop {
        match next(&mut ws).await {
            Ok(v) if v["type"] == "reference" && v["final"] == true => break v,
            _ => {}
        }
    };
    let rel = last["rel_rmse"].as_f64().unwrap();
    assert!(rel < 0.3, "the check's reference agrees with the frame: {last}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn four_concurrent_clients_get_their_own_frames() {
    let f = start().await;
    let shifts = [-0.3, -0.1, 0.1, 0.3];
    let mut tasks = Vec::new();
    for dx in shifts {
        let addr = f.addr;
        tasks.push(tokio::spawn(async move {
            let mut ws = connect(addr).await;
            handshake(&mut ws).await;
            frame(&mut ws).await;
            send(&mut ws, json!({"type": "update", "lights": [light(dx)]})).await;
            frame(&mut ws).await.1
        }));
    }
    let mut frames = Vec::new();
    for t in tasks {
        frames.push(t.await.unwrap());
    }
    let mut r = engine(&f);
    for (dx, got) in shifts.iter().zip(&frames) {
        r.set_lights(vec![polygon_light(&light(*dx))]).unwrap();
        sh_frame(&mut r, ShMethod::Bspvt, 4).unwrap();
        assert_eq!(bits(got), bits(r.radiance().unwrap()), "client with light shifted by {dx}");
    }
    for a in 0..4 {
        for b in a + 1..4 {
            assert_ne!(bits(&frames[a]), bits(&frames[b]));
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_client_leaving_mid_frame_leaves_the_server_healthy() {
    let f = start().await;
    let mut ws = connect(f.addr).await;
    handshake(&mut ws).await;
    frame(&mut ws).await;
    // A large view (its primary rays take a while), then gone.
    let cam = json!({"eye": [0.0, 2.2, 2.4], "target": [0.0, 0.0, 0.0], "up": [0.0, 1.0, 0.0], "fov_y": 45.0, "width": 1920, "height": 1080});
    send(&mut ws, json!({"type": "update", "camera": cam, "lights": [light(0.2)]})).await;
    drop(ws);
    let mut ws = connect(f.addr).await;
    handshake(&mut ws).await;
    let (_, first) = frame(&mut ws).await;
    let mut r = engine(&f);
    sh_frame(&mut r, ShMethod::Bspvt, 4).unwrap();
    assert_eq!(bits(&first), bits(r.radiance().unwrap()));
    drop(ws);
    for _ in 0..100 {
        if f.handle.sessions() == 0 {
            break;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    assert_eq!(f.handle.sessions(), 0, "both sessions ended");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_bad_input_gets_an_error_and_the_connection_stays_usable() {
    let f = start().await;
    let mut ws = connect(f.addr).await;
    handshake(&mut ws).await;
    frame(&mut ws).await;
    let quad = |v: Value| json!({"type": "update", "lights": [{"vertices": v, "radiance": [1, 1, 1]}]});
    let cases: Vec<(String, &str, &str)> = vec![
        ("{\"type\":".into(), "malformed", "malformed"),
        (json!({"type": "update", "colour": 1}).to_string(), "malformed", "unknown field `colour`"),
        (r#"{"type":"update","lights":[{"vertices":[[NaN,1,0],[1,1,0],[0,1,1]],"radiance":[1,1,1]}]}"#.into(), "malformed", "malformed"),
        (r#"{"type":"update","lights":[{"vertices":[[1e999,1,0],[1,1,0],[0,1,1]],"radiance":[1,1,1]}]}"#.into(), "malformed", "malformed"),
        (quad(json!([[0, 1, 0], [0, 1, 2], [1, 1, 0.5], [2, 1, 2], [2, 1, 0]])).to_string(), "invalid", "not convex"),
        (quad(json!([[0, 1, 0], [1, 1, 0], [2, 1, 0]])).to_string(), "invalid", "degenerate"),
        (quad(json!([[0, 1, 0], [1, 1, 0]])).to_string(), "invalid", "at least 3 vertices"),
        (quad(json!([[0, 1, 0], [1, 1, 0], [0, 1.5, 1], [1, 1, 1.0]])).to_string(), "invalid", "not"),
        (json!({"type": "update", "lights": [{"vertices": [[0, 1, 0], [1, 1, 0], [0, 1, 1]], "radiance": [-1, 1, 1]}]}).to_string(), "invalid", "radiance"),
        (json!({"type": "update", "order": 16}).to_string(), "invalid", "order: 16"),
        (json!({"type": "update", "method": "magic"}).to_string(), "invalid", "unknown method `magic`"),
        (json!({"type": "update", "materials": {"grey": "merl:../../etc/passwd"}}).to_string(), "invalid", "bare file name"),
        (json!({"type": "update", "materials": {"grey": "plastic"}}).to_string(), "invalid", "unknown choice"),
        (json!({"type": "update", "camera": {"eye": [0, 0, 0], "target": [0, 0, 0], "up": [0, 1, 0], "fov_y": 45, "width": 8, "height": 8}}).to_string(), "invalid", "coincide"),
        (json!({"type": "update", "camera": {"eye": [0, 1, 1], "target": [0, 0, 0], "up": [0, 1, 0], "fov_y": 45, "width": 100000, "height": 100000}}).to_string(), "invalid", "MAX_CAMERA_PIXELS"),
        (format!(r#"{{"type":"update","pad":"{}"}}"#, "x".repeat(MAX_MESSAGE_BYTES + 10)), "too_large", "MAX_MESSAGE_BYTES"),
    ];
    for (text, what, needle) in &cases {
        ws.send(Message::text(text.clone())).await.unwrap();
        let e = error(&mut ws).await;
        assert_eq!(e["what"].as_str(), Some(*what), "{}: {e}", &text[..text.len().min(80)]);
        assert!(e["message"].as_str().unwrap().contains(needle), "{e} should mention {needle}");
    }
    ws.send(Message::binary(vec![1u8, 2, 3])).await.unwrap();
    assert_eq!(error(&mut ws).await["what"], "binary");
    // Still usable: a valid update renders.
    send(&mut ws, json!({"type": "update", "lights": [light(0.1)]})).await;
    frame(&mut ws).await;

    // Too frequent: a burst over the limit is refused, the rest merged into one pending change.
    let burst = (2.0 * MAX_MESSAGES_PER_SECOND) as usize;
    for k in 0..burst {
        send(&mut ws, json!({"type": "update", "lights": [light(0.001 * k as f64)]})).await;
    }
    let e = error(&mut ws).await;
    assert_eq!(e["what"], "rate_limited", "{e}");
    assert!(e["message"].as_str().unwrap().contains("MAX_MESSAGES_PER_SECOND"));
    tokio::time::sleep(Duration::from_millis(1500)).await;
    // Drain what the burst produced, then a fresh update renders.
    while let Ok(Some(Ok(_))) = tokio::time::timeout(Duration::from_millis(300), ws.next()).await {}
    send(&mut ws, json!({"type": "update", "lights": [light(-0.2)]})).await;
    let (s, got) = frame(&mut ws).await;
    let mut r = engine(&f);
    r.set_lights(vec![polygon_light(&light(-0.2))]).unwrap();
    sh_frame(&mut r, ShMethod::Bspvt, 4).unwrap();
    assert_eq!(bits(&got), bits(r.radiance().unwrap()), "{s}");
    assert!(f.handle.frames() >= 3);
}

async fn http_get(addr: SocketAddr, path: &str) -> (u16, String) {
    let mut s = tokio::net::TcpStream::connect(addr).await.unwrap();
    let req = format!("GET {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\r\n");
    s.write_all(req.as_bytes()).await.unwrap();
    let mut out = Vec::new();
    tokio::time::timeout(TIMEOUT, s.read_to_end(&mut out)).await.unwrap().unwrap();
    let text = String::from_utf8_lossy(&out).into_owned();
    let status = text.split(' ').nth(1).and_then(|c| c.parse().ok()).unwrap_or(0);
    (status, text)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn only_the_page_folder_is_served() {
    let f = start().await;
    let (status, body) = http_get(f.addr, "/").await;
    assert_eq!(status, 200);
    assert!(body.contains("<title>page</title>"));
    for path in [
        "/../secret.txt",
        "/%2e%2e/secret.txt",
        "/%2E%2E/secret.txt",
        "/..%2fsecret.txt",
        "/%2e%2e%2fsecret.txt",
        "/..%5csecret.txt",
        "/web/../../secret.txt",
        "/.%2e/secret.txt",
        "/%252e%252e/secret.txt",
        "/../Cargo.toml",
        "/%2e%2e/%2e%2e/%2e%2e/Cargo.toml",
        "//etc/passwd",
        "/tiny.toml",
    ] {
        let (status, body) = http_get(f.addr, path).await;
        assert!(
            !body.contains("SECRET-OUTSIDE-WEB") && !body.contains("[camera]") && !body.contains("root:"),
            "{path}: {body}"
        );
        assert!(status == 400 || status == 404, "{path}: status {status}");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn cross_origin_websockets_are_refused() {
    let f = start().await;
    let mut req = format!("ws://{}/ws", f.addr).into_client_request().unwrap();
    req.headers_mut().insert("Origin", "http://evil.example".parse().unwrap());
    let err = tokio_tungstenite::connect_async(req).await.unwrap_err();
    assert!(err.to_string().contains("403"), "{err}");
    let mut req = format!("ws://{}/ws", f.addr).into_client_request().unwrap();
    req.headers_mut().insert("Origin", format!("http://{}", f.addr).parse().unwrap());
    let (mut ws, _) = tokio_tungstenite::connect_async(req).await.unwrap();
    handshake(&mut ws).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_stale_cache_is_rebuilt_never_used() {
    let dir = tempfile::tempdir().unwrap();
    let scene = write_scene(dir.path());
    // A cache of other settings (R = 4) for this scene: stale for the viewer's.
    let mut r = Renderer::open(&scene, RendererOptions::default()).unwrap();
    let other = PrecomputeSettings { resolution: 4, ..PrecomputeSettings::default() };
    r.ensure_visibility(&scene.with_extension("bspvt"), &other, None, &NoProgress).unwrap();
    let mut config = ViewerConfig::new(scene.clone());
    config.orders = vec![4];
    config.precompute = precompute_settings();
    config.web_dir = dir.path().to_path_buf();
    let viewer = Viewer::bind(config, "127.0.0.1:0".parse().unwrap()).await.unwrap();
    let addr = viewer.local_addr();
    tokio::spawn(viewer.serve());
    let mut ws = connect(addr).await;
    let hello = handshake(&mut ws).await;
    assert!(hello["precompute"].as_str().unwrap().contains("replacing a stale cache"), "{hello}");
    let (_, first) = frame(&mut ws).await;
    let mut e = Renderer::open(&scene, viewer_options()).unwrap();
    let settings = PrecomputeSettings { sh_order: 4, ..precompute_settings() };
    assert_eq!(
        e.ensure_visibility(&scene.with_extension("bspvt"), &settings, None, &NoProgress).unwrap(),
        VisibilityOutcome::Cached
    );
    sh_frame(&mut e, ShMethod::Bspvt, 4).unwrap();
    assert_eq!(bits(&first), bits(e.radiance().unwrap()));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_ground_truth_check_sends_passes_and_can_be_cancelled() {
    let f = start().await;
    let mut ws = connect(f.addr).await;
    handshake(&mut ws).await;
    frame(&mut ws).await;
    send(&mut ws, json!({"type": "reference", "spp": 4})).await;
    let mut passes = Vec::new();
    let mut images = 0;
    loop {
        match next(&mut ws).await {
            Ok(v) if v["type"] == "reference" => passes.push(v),
            Ok(v) if v["type"] == "reference_done" => {
                assert_eq!(v["cancelled"], false);
                break;
            }
            Ok(v) if v["type"] == "reference_progress" => assert!(v["done"].as_u64() <= v["total"].as_u64()),
            // The frame of the state the reference is of.
            Ok(v) if v["type"] == "stats" => {}
            Ok(v) => panic!("{v}"),
            Err(b) if &b[..4] == b"PLVF" => {}
            Err(b) => {
                assert_eq!(&b[..4], b"PLVR");
                assert_eq!(&b[16..20], b"\x89PNG");
                images += 1;
            }
        }
    }
    assert_eq!(passes.iter().map(|p| p["pass_spp"].as_u64().unwrap()).collect::<Vec<_>>(), vec![1, 4]);
    assert_eq!(images, 4, "a reference and a heatmap per pass");
    let last = passes.last().unwrap();
    assert_eq!((last["final"].as_bool(), last["width"].as_u64()), (Some(true), Some(96)));
    let rmse = last["rmse"].as_f64().unwrap();
    assert!(rmse.is_finite() && rmse > 0.0 && rmse < 0.5, "{last}");

    // A long one, cancelled after its first pass: done, cancelled, and frames still work.
    send(&mut ws, json!({"type": "reference", "spp": 1024})).await;
    loop {
        if let Ok(v) = next(&mut ws).await
            && v["type"] == "reference"
        {
            break;
        }
    }
    send(&mut ws, json!({"type": "cancel_reference"})).await;
    loop {
        if let Ok(v) = next(&mut ws).await
            && v["type"] == "reference_done"
        {
            assert_eq!(v["cancelled"], true);
            break;
        }
    }
    send(&mut ws, json!({"type": "update", "lights": [light(0.1)]})).await;
    frame(&mut ws).await;
}

/// A MERL-format file chosen by name from `--brdf-dir` (the neural-fit
/// reconstructions of `../shared/data/brdf`; skipped when absent): the
/// frame equals the engine's with that material.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_merl_file_from_the_brdf_folder_is_used_by_name() {
    let brdf_dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/brdf");
    let name = "fruitwood-241.nbrdf.binary.gz";
    if !brdf_dir.join(name).exists() {
        eprintln!("notice: {} is absent; skipping the MERL test", brdf_dir.join(name).display());
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let scene = write_scene(dir.path());
    let mut config = ViewerConfig::new(scene.clone());
    config.orders = vec![4];
    config.precompute = precompute_settings();
    config.web_dir = dir.path().to_path_buf();
    config.brdf_dir = Some(brdf_dir.clone());
    let viewer = Viewer::bind(config, "127.0.0.1:0".parse().unwrap()).await.unwrap();
    let addr = viewer.local_addr();
    tokio::spawn(viewer.serve());
    let mut ws = connect(addr).await;
    let hello = handshake(&mut ws).await;
    let choice = format!("merl:{name}");
    assert!(hello["material_choices"].as_array().unwrap().iter().any(|c| c == &json!(choice)), "{hello}");
    frame(&mut ws).await;
    send(&mut ws, json!({"type": "update", "materials": {"grey": choice}})).await;
    let (_, got) = frame(&mut ws).await;
    let mut r = Renderer::open(&scene, viewer_options()).unwrap();
    let settings = PrecomputeSettings { sh_order: 4, ..precompute_settings() };
    r.ensure_visibility(&scene.with_extension("bspvt"), &settings, None, &NoProgress).unwrap();
    r.set_material("grey", polylight_io::scene_desc::MaterialDesc::Merl { file: brdf_dir.join(name) }).unwrap();
    sh_frame(&mut r, ShMethod::Bspvt, 4).unwrap();
    assert_eq!(bits(&got), bits(r.radiance().unwrap()));
    // A path is refused even if it names the same file.
    let path = format!("merl:{}", brdf_dir.join(name).display());
    send(&mut ws, json!({"type": "update", "materials": {"grey": path}})).await;
    assert!(error(&mut ws).await["message"].as_str().unwrap().contains("bare file name"));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_vertex_cube_map_is_sent_on_request() {
    let f = start().await;
    let mut ws = connect(f.addr).await;
    let hello = handshake(&mut ws).await;
    frame(&mut ws).await;
    let n = hello["vertices"].as_u64().unwrap();
    send(&mut ws, json!({"type": "vertex", "index": n - 1})).await;
    let v = next(&mut ws).await.unwrap();
    assert_eq!((v["type"].as_str(), v["index"].as_u64()), (Some("vertex"), Some(n - 1)), "{v}");
    let b = next(&mut ws).await.unwrap_err();
    assert_eq!((&b[..4], &b[16..20]), (&b"PLVR"[..], &b"\x89PNG"[..]));
    assert_eq!(u32::from_le_bytes(b[4..8].try_into().unwrap()), 3);
    send(&mut ws, json!({"type": "vertex", "index": n})).await;
    assert!(error(&mut ws).await["message"].as_str().unwrap().contains("out of range"));
}

/// A frame of SH method `method` at `order` (the renderer's settings changed
/// to them first).
fn sh_frame(
    r: &mut polylight_engine::Renderer,
    method: polylight_core::methods::ShMethod,
    order: usize,
) -> Result<polylight_engine::FrameStats, polylight_engine::EngineError> {
    r.apply(polylight_engine::Change::sh(method, order))?;
    r.frame()
}
