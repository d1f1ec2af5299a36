//! The server: static files of the built page, one WebSocket per client,
//! one [`Renderer::fork`] per client, frames on the rayon pool.

use crate::protocol::{
    self, ClientError, ErrorKind, HARD_MAX_MESSAGE_BYTES, MAX_CAMERA_PIXELS, MAX_LIGHT_VERTICES, MAX_LIGHTS,
    MAX_MESSAGE_BYTES, MAX_MESSAGES_PER_SECOND, Request, Rules, Update,
};
use axum::Router;
use axum::extract::State;
use axum::extract::ws::{Message, WebSocket, WebSocketUpgrade};
use axum::http::{HeaderMap, StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use polylight_core::methods::ShMethod;
use polylight_core::progress::Progress;
use polylight_core::render::ShadingMode;
use polylight_core::render::film::FilmSettings;
use polylight_core::visibility::PrecomputeSettings;
use polylight_core::visibility::sh_visibility::MAX_SH_VISIBILITY_ORDER;
use polylight_engine::{Change, FrameStats, Method, PointSet, Renderer, RendererOptions, VisibilityOutcome};
use serde_json::json;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::net::TcpListener;
use tokio::sync::watch;
use tower_http::services::ServeDir;

/// How often a client waiting for the precomputation gets a progress message.
pub const PROGRESS_INTERVAL: Duration = Duration::from_millis(250);

/// What the server serves and how it prepares the scene.
#[derive(Debug, Clone)]
pub struct ViewerConfig {
    /// The scene file.
    pub scene: PathBuf,
    /// The visibility cache (default: the scene with extension `.bspvt`,
    /// the file of `polylight precompute SCENE`).
    pub cache: Option<PathBuf>,
    /// SH orders clients may choose; SH visibility is precomputed up to the largest.
    pub orders: Vec<usize>,
    /// Folder of MERL files clients may choose by name.
    pub brdf_dir: Option<PathBuf>,
    /// The built page (`web/dist`); only files under it are served.
    pub web_dir: PathBuf,
    /// Worker threads of the rendering pool (0 = all cores).
    pub threads: usize,
    /// Visibility settings (`sh_order` is replaced by the largest order).
    pub precompute: PrecomputeSettings,
    /// Renderer options (BRDF bins, film, caches, which points a frame
    /// shades); the first frame of a client (the scene's camera) uses this
    /// film, as `polylight render`. The page forms the image itself, so by
    /// default every frame shades the points of the camera's frustum
    /// ([`PointSet::Frustum`]): no primary rays, and no point the page can
    /// show is left with the radiance of an earlier light.
    pub options: RendererOptions,
    /// Film of the cameras clients send: the ground-truth check's images
    /// and, with [`PointSet::Seen`], the primary rays that decide which
    /// vertices are shaded; one sample at each pixel centre
    /// ([`FilmSettings::point`]) by default.
    pub view_film: FilmSettings,
}

impl ViewerConfig {
    /// Defaults for `scene`: orders 4, 8, 16, no MERL folder, `web/dist`,
    /// the precomputation defaults of `polylight precompute`.
    #[must_use]
    pub fn new(scene: PathBuf) -> Self {
        Self {
            scene,
            cache: None,
            orders: vec![4, 8, 16],
            brdf_dir: None,
            web_dir: PathBuf::from("web/dist"),
            threads: 0,
            precompute: PrecomputeSettings::default(),
            options: RendererOptions { points: PointSet::Frustum, ..RendererOptions::default() },
            view_film: FilmSettings::point(),
        }
    }

    /// The visibility cache file.
    #[must_use]
    pub fn cache_path(&self) -> PathBuf {
        self.cache.clone().unwrap_or_else(|| Renderer::default_cache_path_of(&self.scene))
    }
}

/// Why the server cannot start.
#[derive(Debug, thiserror::Error)]
pub enum ViewError {
    /// Invalid configuration.
    #[error("{0}")]
    Config(String),
    /// `--brdf-dir` cannot be read.
    #[error("reading --brdf-dir {path}: {source}")]
    BrdfDir {
        /// The folder.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// The address cannot be bound.
    #[error("binding {addr}: {source}")]
    Bind {
        /// The address.
        addr: SocketAddr,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// The thread pool cannot be built.
    #[error("building the thread pool: {0}")]
    Pool(String),
}

/// Where the preparation of the scene stands.
#[derive(Debug, Clone, PartialEq)]
pub struct LoadStatus {
    /// What it is doing (`loading scene`, `precomputing visibility`, …, `ready`).
    pub stage: String,
    /// Units done of this stage.
    pub done: u64,
    /// Units of this stage (0 = unknown).
    pub total: u64,
    /// Seconds since this stage started.
    pub elapsed_s: f64,
    /// Estimated seconds left of this stage, once some units are done.
    pub eta_s: Option<f64>,
    /// Ready to serve frames.
    pub ready: bool,
    /// Failed, and why.
    pub failed: Option<String>,
}

/// Progress of the preparation: atomics read by the clients' progress
/// messages; cancellation when the server is dropped.
#[derive(Debug)]
struct LoadProgress {
    stage: Mutex<(String, Instant)>,
    done: AtomicU64,
    total: AtomicU64,
    cancel: AtomicBool,
}

impl LoadProgress {
    fn start(&self, stage: &str, total: u64) {
        *self.stage.lock().expect("progress lock") = (stage.to_string(), Instant::now());
        self.done.store(0, Ordering::Relaxed);
        self.total.store(total, Ordering::Relaxed);
    }
}

impl Progress for LoadProgress {
    fn inc(&self, n: u64) {
        self.done.fetch_add(n, Ordering::Relaxed);
    }

    /// A stage of the current step (the engine's precomputation reports the
    /// input points, the tessellated and refined points and the lights'
    /// plane layers as stages): counted afresh, named after the step.
    fn stage(&self, what: &str, total: u64) {
        let step = {
            let stage = self.stage.lock().expect("progress lock");
            stage.0.split(": ").next().unwrap_or_default().to_string()
        };
        self.start(&format!("{step}: {what}"), total);
    }

    fn cancelled(&self) -> bool {
        self.cancel.load(Ordering::Relaxed)
    }
}

/// The prepared scene every session forks.
#[derive(Debug)]
struct Base {
    renderer: Renderer,
    rules: Rules,
    hello: String,
    mesh: axum::body::Bytes,
}

#[derive(Debug, Clone)]
enum Ready {
    Loading,
    Done(Arc<Base>),
    Failed(String),
}

#[derive(Debug)]
struct Shared {
    config: ViewerConfig,
    progress: LoadProgress,
    ready: watch::Sender<Ready>,
    pool: rayon::ThreadPool,
    sessions: AtomicUsize,
    frames: AtomicU64,
}

/// A bound viewer server: the scene is being prepared on its own thread
/// from [`Viewer::bind`] on; [`Viewer::serve`] answers requests.
#[derive(Debug)]
pub struct Viewer {
    shared: Arc<Shared>,
    listener: TcpListener,
    addr: SocketAddr,
}

/// A handle for watching a running server (status, counters).
#[derive(Debug, Clone)]
pub struct ViewerHandle(Arc<Shared>);

impl Viewer {
    /// Validates the configuration, binds `addr` (port 0: an ephemeral
    /// port) and starts preparing the scene: opening it, loading or
    /// computing (and caching) its visibility, projecting the BRDFs.
    ///
    /// # Errors
    /// Invalid orders, an unreadable `--brdf-dir`, a failed bind.
    pub async fn bind(mut config: ViewerConfig, addr: SocketAddr) -> Result<Self, ViewError> {
        if config.orders.is_empty() {
            return Err(ViewError::Config("--orders: give at least one SH order".into()));
        }
        if let Some(o) = config.orders.iter().find(|o| !(1..=MAX_SH_VISIBILITY_ORDER).contains(o)) {
            return Err(ViewError::Config(format!(
                "--orders: every order must be between 1 and {MAX_SH_VISIBILITY_ORDER}, got {o}"
            )));
        }
        config.orders.sort_unstable();
        config.orders.dedup();
        config.precompute.sh_order = *config.orders.last().expect("non-empty");
        if let Some(dir) = &config.brdf_dir {
            protocol::list_brdf_files(dir).map_err(|source| ViewError::BrdfDir { path: dir.clone(), source })?;
        }
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(config.threads)
            .thread_name(|k| format!("polylight-view-{k}"))
            .build()
            .map_err(|e| ViewError::Pool(e.to_string()))?;
        let listener = TcpListener::bind(addr).await.map_err(|source| ViewError::Bind { addr, source })?;
        let addr = listener.local_addr().map_err(|source| ViewError::Bind { addr, source })?;
        let (ready, _) = watch::channel(Ready::Loading);
        let shared = Arc::new(Shared {
            config,
            progress: LoadProgress {
                stage: Mutex::new(("starting".into(), Instant::now())),
                done: AtomicU64::new(0),
                total: AtomicU64::new(0),
                cancel: AtomicBool::new(false),
            },
            ready,
            pool,
            sessions: AtomicUsize::new(0),
            frames: AtomicU64::new(0),
        });
        let s = Arc::clone(&shared);
        std::thread::Builder::new()
            .name("polylight-view-load".into())
            .spawn(move || {
                let result = s.pool.install(|| prepare(&s));
                let state = match result {
                    Ok(base) => Ready::Done(Arc::new(base)),
                    Err(e) => Ready::Failed(e),
                };
                s.ready.send_replace(state);
            })
            .map_err(|e| ViewError::Pool(e.to_string()))?;
        Ok(Self { shared, listener, addr })
    }

    /// The bound address.
    #[must_use]
    pub fn local_addr(&self) -> SocketAddr {
        self.addr
    }

    /// A handle for status and counters.
    #[must_use]
    pub fn handle(&self) -> ViewerHandle {
        ViewerHandle(Arc::clone(&self.shared))
    }

    /// Serves until `shutdown` completes.
    ///
    /// # Errors
    /// I/O errors of the listener.
    pub async fn serve_until(self, shutdown: impl Future<Output = ()> + Send + 'static) -> std::io::Result<()> {
        let web = ServeDir::new(&self.shared.config.web_dir).append_index_html_on_directories(true);
        let app =
            Router::new().route("/ws", get(ws_handler)).fallback_service(web).with_state(Arc::clone(&self.shared));
        let result = axum::serve(self.listener, app).with_graceful_shutdown(shutdown).await;
        self.shared.progress.cancel.store(true, Ordering::Relaxed);
        result
    }

    /// Serves forever.
    ///
    /// # Errors
    /// I/O errors of the listener.
    pub async fn serve(self) -> std::io::Result<()> {
        self.serve_until(std::future::pending()).await
    }
}

impl ViewerHandle {
    /// Where the preparation stands.
    #[must_use]
    pub fn status(&self) -> LoadStatus {
        let p = &self.0.progress;
        let (stage, started) = p.stage.lock().expect("progress lock").clone();
        let (done, total) = (p.done.load(Ordering::Relaxed), p.total.load(Ordering::Relaxed));
        let elapsed_s = started.elapsed().as_secs_f64();
        let eta_s = (done > 0 && total > done).then(|| elapsed_s * (total - done) as f64 / done as f64);
        let (ready, failed) = match &*self.0.ready.borrow() {
            Ready::Loading => (false, None),
            Ready::Done(_) => (true, None),
            Ready::Failed(e) => (false, Some(e.clone())),
        };
        LoadStatus { stage, done, total, elapsed_s, eta_s, ready, failed }
    }

    /// Waits until the scene is ready (or failed: its message).
    ///
    /// # Errors
    /// Why the preparation failed.
    pub async fn wait_ready(&self) -> Result<(), String> {
        let mut rx = self.0.ready.subscribe();
        loop {
            match &*rx.borrow_and_update() {
                Ready::Done(_) => return Ok(()),
                Ready::Failed(e) => return Err(e.clone()),
                Ready::Loading => {}
            }
            rx.changed().await.map_err(|_| "the server stopped".to_string())?;
        }
    }

    /// Connected clients.
    #[must_use]
    pub fn sessions(&self) -> usize {
        self.0.sessions.load(Ordering::Relaxed)
    }

    /// Frames rendered since the start (all clients).
    #[must_use]
    pub fn frames(&self) -> u64 {
        self.0.frames.load(Ordering::Relaxed)
    }

    /// Stops a running precomputation (it ends with an error).
    pub fn cancel(&self) {
        self.0.progress.cancel.store(true, Ordering::Relaxed);
    }
}

/// Opens the scene, makes sure its visibility cache is valid (computing and
/// writing it otherwise: never renders from a stale cache), projects the
/// BRDFs and builds the Gaunt tables of every order.
fn prepare(s: &Shared) -> Result<Base, String> {
    let c = &s.config;
    let p = &s.progress;
    p.start("loading scene", 0);
    let mut r =
        Renderer::open(&c.scene, c.options.clone()).map_err(|e| format!("loading scene {}: {e}", c.scene.display()))?;
    let n = r.geometry().positions().len() as u64;
    p.start("precomputing visibility", n);
    let cache = c.cache_path();
    let outcome = r
        .ensure_visibility(&cache, &c.precompute, None, p)
        .map_err(|e| format!("precomputing visibility into {}: {e}", cache.display()))?;
    let max_order = *c.orders.last().expect("validated");
    p.start("projecting BRDF tables", (c.options.brdf_bins * r.scene().materials().len()) as u64);
    r.ensure_brdf_tables(max_order, p).map_err(|e| e.to_string())?;
    p.start("building SH tables", c.orders.len() as u64);
    for &o in &c.orders {
        // Forks share the tables.
        r.ensure_sh_tables(o);
        p.inc(1);
    }
    let brdf_files = match &c.brdf_dir {
        Some(d) => protocol::list_brdf_files(d).map_err(|e| format!("reading --brdf-dir {}: {e}", d.display()))?,
        None => Vec::new(),
    };
    let materials = r.desc().materials.iter().map(|(k, v)| (k.clone(), v.get_ref().clone())).collect();
    let rules = Rules {
        points: r.scene().shading().len(),
        orders: c.orders.clone(),
        materials,
        brdf_files,
        brdf_dir: c.brdf_dir.clone(),
    };
    let sm = r.scene().shading();
    let mesh = protocol::encode_mesh(sm.positions(), sm.normals(), sm.triangles(), sm.materials()).into();
    let precompute = match outcome {
        VisibilityOutcome::Cached => format!("loaded from {}", cache.display()),
        VisibilityOutcome::Computed { seconds, replaced } => format!(
            "computed in {seconds:.1} s into {}{}",
            cache.display(),
            replaced.map(|why| format!(" (replacing a stale cache: {why})")).unwrap_or_default()
        ),
    };
    let hello = hello(&r, &rules, &precompute);
    p.start("ready", 0);
    Ok(Base { renderer: r, rules, hello, mesh })
}

/// The `hello` message: the scene, the choices and the limits.
fn hello(r: &Renderer, rules: &Rules, precompute: &str) -> String {
    let cam = r.desc().camera.get_ref();
    let lights: Vec<_> = r
        .scene()
        .lights()
        .iter()
        .map(|l| {
            json!({
                "vertices": l.vertices().iter().map(|v| v.to_array()).collect::<Vec<_>>(),
                "radiance": l.radiance(),
                "two_sided": l.two_sided(),
            })
        })
        .collect();
    let sm = r.scene().shading();
    json!({
        "type": "hello",
        "protocol": protocol::BINARY_VERSION,
        "scene": r.scene_path().display().to_string(),
        "vertices": sm.len(),
        "triangles": sm.triangles().len(),
        "camera": cam,
        "lights": lights,
        "methods": protocol::frame_methods(),
        "method": ShMethod::Bspvt.name(),
        "orders": rules.orders,
        "order": rules.orders[0],
        "materials": r.desc().materials.keys().zip(r.material_notes()).map(|(k, note)| json!({"name": k, "note": note, "choice": format!("scene:{k}")})).collect::<Vec<_>>(),
        "material_choices": rules.material_choices(),
        "precompute": precompute,
        "limits": {
            "max_message_bytes": MAX_MESSAGE_BYTES,
            "max_messages_per_second": MAX_MESSAGES_PER_SECOND,
            "max_lights": MAX_LIGHTS,
            "max_light_vertices": MAX_LIGHT_VERTICES,
            "max_camera_pixels": MAX_CAMERA_PIXELS,
        },
    })
    .to_string()
}

/// Refuses WebSocket upgrades from another site's page (a browser sends
/// its page's `Origin`; it must name the host the client connected to).
fn same_origin(headers: &HeaderMap) -> bool {
    let Some(origin) = headers.get(header::ORIGIN) else { return true };
    let (Ok(origin), Some(Ok(host))) = (origin.to_str(), headers.get(header::HOST).map(|h| h.to_str())) else {
        return false;
    };
    origin.strip_prefix("http://").or_else(|| origin.strip_prefix("https://")) == Some(host)
}

async fn ws_handler(ws: WebSocketUpgrade, headers: HeaderMap, State(shared): State<Arc<Shared>>) -> Response {
    if !same_origin(&headers) {
        return (StatusCode::FORBIDDEN, "cross-origin WebSocket refused").into_response();
    }
    ws.max_message_size(HARD_MAX_MESSAGE_BYTES).max_frame_size(HARD_MAX_MESSAGE_BYTES).on_upgrade(
        move |socket| async move {
            shared.sessions.fetch_add(1, Ordering::Relaxed);
            // Errors end this session only.
            let _ = session(socket, &shared).await;
            shared.sessions.fetch_sub(1, Ordering::Relaxed);
        },
    )
}

fn error_text(e: &ClientError) -> String {
    json!({"type": "error", "what": e.kind, "message": e.message}).to_string()
}

async fn send_text(socket: &mut WebSocket, text: String) -> Result<(), axum::Error> {
    socket.send(Message::Text(text.into())).await
}

/// A token bucket of [`MAX_MESSAGES_PER_SECOND`].
#[derive(Debug)]
struct RateLimit {
    tokens: f64,
    last: Instant,
}

impl RateLimit {
    fn new() -> Self {
        Self { tokens: MAX_MESSAGES_PER_SECOND, last: Instant::now() }
    }

    fn take(&mut self) -> bool {
        let now = Instant::now();
        let dt = now.duration_since(self.last).as_secs_f64();
        self.last = now;
        self.tokens = (self.tokens + dt * MAX_MESSAGES_PER_SECOND).min(MAX_MESSAGES_PER_SECOND);
        if self.tokens >= 1.0 {
            self.tokens -= 1.0;
            true
        } else {
            false
        }
    }
}

/// The result of one frame.
struct FrameOut {
    stats: FrameStats,
    method: Method,
    order: usize,
    frame: u32,
    bytes: Vec<u8>,
    server_s: f64,
    merged: u32,
    /// For a requested reference: the scene, the film and the SH image of this frame.
    snapshot: Option<Snapshot>,
}

/// What a reference of a frame's view needs: a fork of the frame's
/// renderer (its scene and film) and the frame's SH image.
struct Snapshot {
    renderer: Renderer,
    sh: polylight_core::render::film::Image,
}

/// Applies an update and renders a frame (on the rayon pool); with
/// `snapshot`, also the frame's image (for a reference).
///
/// The first frame uses the scene's own film (as `polylight render`); a
/// client's camera comes with the viewer's `view_film`. An update is applied
/// whole or refused whole (`Renderer::apply`).
fn render(
    r: &mut Renderer,
    view_film: FilmSettings,
    mut update: Update,
    frame: u32,
    snapshot: bool,
) -> Result<FrameOut, String> {
    let t = Instant::now();
    if update.change.camera.is_some() {
        update.change.film = Some(view_film);
    }
    r.apply(update.change).map_err(|e| e.to_string())?;
    let stats = r.frame().map_err(|e| e.to_string())?;
    let radiance = r.radiance().ok_or("the viewer's frames are vertex shaded")?;
    let bytes = protocol::encode_frame(frame, radiance);
    let snapshot = if snapshot {
        // The check compares images: trace the hits the image needs.
        r.ensure_view().map_err(|e| e.to_string())?;
        Some(Snapshot { renderer: r.fork(), sh: r.image() })
    } else {
        None
    };
    let settings = r.settings();
    Ok(FrameOut {
        stats,
        method: settings.method,
        order: settings.order,
        frame,
        bytes,
        server_s: t.elapsed().as_secs_f64(),
        merged: update.messages,
        snapshot,
    })
}

type Job = tokio::task::JoinHandle<(Renderer, Result<(FrameOut, Option<(u32, f64)>), String>)>;

/// A running ground-truth check of one session.
struct RefJob {
    progress: Arc<crate::reference::RefProgress>,
    passes: tokio::sync::mpsc::Receiver<crate::reference::RefPass>,
}

impl Drop for RefJob {
    /// A session that ends or replaces its check stops it after the current pass.
    fn drop(&mut self) {
        self.progress.cancel.store(true, Ordering::Relaxed);
    }
}

/// The cube-map picture of a vertex (computed off the executor) and its message.
async fn vertex_picture(
    base: &Arc<Base>,
    index: usize,
    lights: Vec<polylight_core::scene::light::PolygonLight>,
) -> (String, Vec<u8>) {
    let b = Arc::clone(base);
    let job = tokio::task::spawn_blocking(move || {
        let sm = b.renderer.scene().shading();
        let pre = b.renderer.visibility().expect("prepared scenes have visibility");
        let origin = sm.ray_origin(index);
        let img = crate::cubemap::picture(&pre.trees, index, origin, &lights);
        let p = sm.positions()[index].to_array();
        let n = sm.normals()[index].to_array();
        let msg = json!({"type": "vertex", "index": index, "position": p, "normal": n, "face_pixels": crate::cubemap::CUBE_FACE_PIXELS, "resolution": pre.settings.resolution});
        (msg.to_string(), crate::reference::png(&img))
    });
    job.await.unwrap_or_else(|e| {
        (error_text(&ClientError::new(ErrorKind::Render, format!("vertex picture: {e}"))), Vec::new())
    })
}

/// Starts the reference of a frame's view.
fn start_reference(shared: &Arc<Shared>, snapshot: Snapshot, spp: u32, exposure: f64) -> RefJob {
    let Snapshot { renderer, sh } = snapshot;
    let progress = Arc::new(crate::reference::RefProgress::new(crate::reference::total_units(renderer.scene(), spp)));
    let (tx, passes) = tokio::sync::mpsc::channel(1);
    let (s, p) = (Arc::clone(shared), Arc::clone(&progress));
    tokio::task::spawn_blocking(move || {
        s.pool.install(|| {
            crate::reference::run(renderer, &sh, spp, exposure, &p, &mut |pass| tx.blocking_send(pass).is_ok());
        });
    });
    RefJob { progress, passes }
}

async fn session(mut socket: WebSocket, shared: &Arc<Shared>) -> Result<(), axum::Error> {
    let handle = ViewerHandle(Arc::clone(shared));
    let mut rx = shared.ready.subscribe();
    // Wait for the scene, with progress messages.
    let base = loop {
        let state = rx.borrow_and_update().clone();
        match state {
            Ready::Done(b) => break b,
            Ready::Failed(e) => {
                send_text(&mut socket, json!({"type": "failed", "message": e}).to_string()).await?;
                return socket.send(Message::Close(None)).await;
            }
            Ready::Loading => {
                let s = handle.status();
                let msg = json!({"type": "progress", "stage": s.stage, "done": s.done, "total": s.total, "elapsed_s": s.elapsed_s, "eta_s": s.eta_s});
                send_text(&mut socket, msg.to_string()).await?;
                tokio::select! {
                    _ = rx.changed() => {}
                    () = tokio::time::sleep(PROGRESS_INTERVAL) => {}
                    m = socket.recv() => match m {
                        None | Some(Err(_)) | Some(Ok(Message::Close(_))) => return Ok(()),
                        Some(Ok(Message::Text(_) | Message::Binary(_))) => {
                            let e = ClientError::new(ErrorKind::NotReady, "the scene is still being prepared; wait for `hello`");
                            send_text(&mut socket, error_text(&e)).await?;
                        }
                        Some(Ok(_)) => {}
                    },
                }
            }
        }
    };
    send_text(&mut socket, base.hello.clone()).await?;
    socket.send(Message::Binary(base.mesh.clone())).await?;

    let mut renderer = Some(base.renderer.fork());
    // The lights of the latest accepted update (for the vertex pictures).
    let mut lights: Vec<polylight_core::scene::light::PolygonLight> = base.renderer.scene().lights().to_vec();
    // The first frame: the scene as loaded, with the session's defaults.
    let first = Change {
        method: Some(Method::Sh(ShMethod::Bspvt)),
        order: Some(base.rules.orders[0]),
        shading: Some(ShadingMode::Vertex),
        ..Change::default()
    };
    let mut pending: Option<Update> = Some(Update { change: first, messages: 0 });
    let mut running: Option<Job> = None;
    let mut limit = RateLimit::new();
    let mut frame: u32 = 0;
    let mut reference_request: Option<(u32, f64)> = None;
    let mut reference: Option<RefJob> = None;
    let mut tick = tokio::time::interval(PROGRESS_INTERVAL);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    loop {
        if running.is_none()
            && let Some(change) = pending.take()
        {
            // A requested reference is of the state after this change: the
            // frame job forms its SH image on the pool.
            let snapshot = reference_request.is_some();
            let request = reference_request.take();
            let mut r = renderer.take().expect("renderer is home when no frame runs");
            let s = Arc::clone(shared);
            frame += 1;
            let k = frame;
            running = Some(tokio::task::spawn_blocking(move || {
                let out = s.pool.install(|| render(&mut r, s.config.view_film, change, k, snapshot));
                (r, out.map(|f| (f, request)))
            }));
        }
        tokio::select! {
            m = socket.recv() => {
                let text = match m {
                    None | Some(Err(_)) | Some(Ok(Message::Close(_))) => return Ok(()),
                    Some(Ok(Message::Text(t))) => t,
                    Some(Ok(Message::Binary(_))) => {
                        let e = ClientError::new(ErrorKind::Binary, "binary messages are not accepted; send JSON text");
                        send_text(&mut socket, error_text(&e)).await?;
                        continue;
                    }
                    Some(Ok(_)) => continue,
                };
                if !limit.take() {
                    let e = ClientError::new(ErrorKind::RateLimited, format!("more than MAX_MESSAGES_PER_SECOND = {MAX_MESSAGES_PER_SECOND} messages per second; message dropped"));
                    send_text(&mut socket, error_text(&e)).await?;
                    continue;
                }
                match protocol::parse_message(text.as_str(), &base.rules) {
                    Ok(Request::Update(change)) => {
                        if let Some(l) = &change.change.lights {
                            lights.clone_from(l);
                        }
                        match &mut pending {
                            Some(p) => p.merge(*change),
                            None => pending = Some(*change),
                        }
                    }
                    Ok(Request::Vertex(index)) => {
                        let (msg, png) = vertex_picture(&base, index, lights.clone()).await;
                        send_text(&mut socket, msg).await?;
                        socket.send(Message::Binary(crate::reference::image_message(3, index as u32, &png).into())).await?;
                    }
                    Ok(Request::Reference { spp, exposure }) => {
                        // Rendered after a frame of the current state (an empty change if none is pending).
                        reference_request = Some((spp, exposure));
                        pending.get_or_insert_with(Update::default);
                    }
                    Ok(Request::CancelReference) => {
                        reference_request = None;
                        if let Some(job) = &reference {
                            job.progress.cancel.store(true, Ordering::Relaxed);
                        }
                    }
                    Err(e) => send_text(&mut socket, error_text(&e)).await?,
                }
            }
            pass = async { reference.as_mut().expect("guarded").passes.recv().await }, if reference.is_some() => {
                match pass {
                    Some(p) => {
                        let spp = serde_json::from_str::<serde_json::Value>(&p.json).ok().and_then(|v| v["pass_spp"].as_u64()).unwrap_or(0) as u32;
                        send_text(&mut socket, p.json).await?;
                        if !p.reference_png.is_empty() {
                            socket.send(Message::Binary(crate::reference::image_message(1, spp, &p.reference_png).into())).await?;
                            socket.send(Message::Binary(crate::reference::image_message(2, spp, &p.heatmap_png).into())).await?;
                        }
                    }
                    None => {
                        let job = reference.take().expect("guarded");
                        let cancelled = job.progress.cancel.load(Ordering::Relaxed);
                        send_text(&mut socket, json!({"type": "reference_done", "cancelled": cancelled}).to_string()).await?;
                    }
                }
            }
            _ = tick.tick(), if reference.is_some() => {
                let p = &reference.as_ref().expect("guarded").progress;
                let done = p.done.load(Ordering::Relaxed);
                let elapsed_s = p.started.elapsed().as_secs_f64();
                let eta_s = (done > 0 && p.total > done).then(|| elapsed_s * (p.total - done) as f64 / done as f64);
                let msg = json!({"type": "reference_progress", "done": done, "total": p.total, "elapsed_s": elapsed_s, "eta_s": eta_s});
                send_text(&mut socket, msg.to_string()).await?;
            }
            joined = async { running.as_mut().expect("guarded").await }, if running.is_some() => {
                running = None;
                let (r, out) = match joined {
                    Ok(j) => j,
                    Err(e) => {
                        // A panic in a frame: this session cannot continue.
                        let e = ClientError::new(ErrorKind::Render, format!("the frame failed: {e}"));
                        send_text(&mut socket, error_text(&e)).await?;
                        return socket.send(Message::Close(None)).await;
                    }
                };
                if out.is_err() && pending.is_none() {
                    // A refused update changed nothing: the vertex pictures'
                    // lights are the renderer's again.
                    lights.clone_from(&r.scene().lights().to_vec());
                }
                renderer = Some(r);
                match out {
                    Ok((mut f, request)) => {
                        if let (Some((spp, exposure)), Some(snapshot)) = (request, f.snapshot.take()) {
                            // Replaces (and so cancels) a running one.
                            reference = Some(start_reference(shared, snapshot, spp, exposure));
                        }
                        shared.frames.fetch_add(1, Ordering::Relaxed);
                        let st = f.stats;
                        let stats = json!({
                            "type": "stats",
                            "frame": f.frame,
                            "method": f.method.name(),
                            "order": f.order,
                            "primary_ms": st.primary_s * 1e3,
                            "light_ms": st.light_s * 1e3,
                            "view_ms": st.view_s * 1e3,
                            "server_ms": f.server_s * 1e3,
                            "points_shaded": st.visible_points,
                            "light_points": st.light_points,
                            "merged_updates": f.merged,
                        });
                        send_text(&mut socket, stats.to_string()).await?;
                        socket.send(Message::Binary(f.bytes.into())).await?;
                    }
                    Err(e) => send_text(&mut socket, error_text(&ClientError::new(ErrorKind::Render, e))).await?,
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use axum::http::HeaderValue;

    #[test]
    fn origins_must_match_the_host() {
        let mut h = HeaderMap::new();
        assert!(same_origin(&h), "non-browser clients send no Origin");
        h.insert(header::HOST, HeaderValue::from_static("127.0.0.1:8000"));
        h.insert(header::ORIGIN, HeaderValue::from_static("http://127.0.0.1:8000"));
        assert!(same_origin(&h));
        h.insert(header::ORIGIN, HeaderValue::from_static("http://evil.example"));
        assert!(!same_origin(&h));
    }

    #[test]
    fn the_rate_limit_refuses_bursts_and_refills() {
        let mut l = RateLimit::new();
        let ok = (0..(2.0 * MAX_MESSAGES_PER_SECOND) as usize).filter(|_| l.take()).count();
        assert!(ok < (1.5 * MAX_MESSAGES_PER_SECOND) as usize, "{ok}");
        l.last -= Duration::from_secs(1);
        assert!(l.take());
    }
}
