//! `polylight view [SCENE]`: interactive relighting in the browser — a thin
//! shell over `polylight_view::Viewer` (`docs/viewer.md`).

use crate::cmd::precompute::VisibilityArgs;
use anyhow::{Context, Result, bail};
use clap::{Args, ValueEnum};
use polylight_core::visibility::precompute::DEFAULT_RESOLUTION;
use polylight_engine::PointSet;
use polylight_view::{Viewer, ViewerConfig};
use std::io::IsTerminal;
use std::net::{SocketAddr, ToSocketAddrs};
use std::path::PathBuf;
use std::time::Duration;

/// The default scene: the paper's (`polylight paper`'s default).
const SCENE: &str = "scenes/dragon.toml";

/// `--points`.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum Points {
    Frustum,
    Seen,
}

#[derive(Debug, Args)]
pub struct ViewArgs {
    /// Scene file (TOML) [default: scenes/dragon.toml, the paper's scene].
    pub scene: Option<PathBuf>,
    /// TCP port (0: any free port).
    #[arg(long, default_value_t = 8000)]
    pub port: u16,
    /// Address to listen on. Anything but loopback exposes the viewer to the network.
    #[arg(long, default_value = "127.0.0.1")]
    pub host: String,
    /// SH orders clients may choose (SH visibility is precomputed up to the largest).
    #[arg(long, value_delimiter = ',', default_value = "4,8,16")]
    pub orders: Vec<usize>,
    /// Folder of MERL .binary(.gz) files that clients may choose by file name.
    #[arg(long)]
    pub brdf_dir: Option<PathBuf>,
    /// Do not open a browser.
    #[arg(long)]
    pub no_open: bool,
    /// The built page (`npm run build` in web/).
    #[arg(long, default_value = "web/dist")]
    pub web_dir: PathBuf,
    /// Visibility cache (default: SCENE with extension `.bspvt`, the file of `polylight precompute`).
    #[arg(long)]
    pub cache: Option<PathBuf>,
    #[command(flatten)]
    pub vis: VisibilityArgs,
    /// Worker threads of the rendering pool (0 = all cores).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Which points a frame shades: `frustum`, every point of the camera's
    /// view frustum, found without rays (no vertex the page can show keeps an
    /// earlier light's radiance; a camera move is a view step); or `seen`, the
    /// points the server's primary rays see (fewer points per light move, but
    /// vertices the rays miss keep their last radiance).
    #[arg(long, value_enum, default_value = "frustum")]
    pub points: Points,
    /// No progress bar.
    #[arg(long, short = 'q')]
    pub quiet: bool,
}

fn address(host: &str, port: u16) -> Result<SocketAddr> {
    (host, port)
        .to_socket_addrs()
        .with_context(|| format!("--host {host}: not an address or a resolvable name"))?
        .next()
        .with_context(|| format!("--host {host}: resolves to no address"))
}

pub fn run(args: ViewArgs) -> Result<()> {
    let scene = args.scene.clone().unwrap_or_else(|| PathBuf::from(SCENE));
    if !scene.exists() {
        bail!("scene {} does not exist (run from the repository root, or give SCENE)", scene.display());
    }
    let addr = address(&args.host, args.port)?;
    if !addr.ip().is_loopback() {
        eprintln!(
            "warning: listening on {addr}, which is not a loopback address: anyone who can reach it can use the viewer (and its CPU)"
        );
    }
    if !args.web_dir.join("index.html").exists() {
        eprintln!(
            "warning: {} has no index.html; build the page first (`npm ci && npm run build` in web/, or scripts/view.sh)",
            args.web_dir.display()
        );
    }
    let mut config = ViewerConfig::new(scene);
    config.cache = args.cache.clone();
    config.orders = args.orders.clone();
    config.brdf_dir = args.brdf_dir.clone();
    config.web_dir = args.web_dir.clone();
    config.threads = args.threads;
    config.options.points = match args.points {
        Points::Frustum => PointSet::Frustum,
        Points::Seen => PointSet::Seen,
    };
    config.precompute = args.vis.settings(DEFAULT_RESOLUTION, 0);
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .context("starting the async runtime")?;
    runtime.block_on(async move {
        let viewer = Viewer::bind(config, addr).await?;
        let url = format!("http://{}/", viewer.local_addr());
        println!("polylight view: {url}");
        let handle = viewer.handle();
        if !args.no_open {
            // Best effort: no browser opener is not an error.
            let _ = std::process::Command::new("xdg-open")
                .arg(&url)
                .stdout(std::process::Stdio::null())
                .stderr(std::process::Stdio::null())
                .spawn();
        }
        let quiet = args.quiet;
        let h = handle.clone();
        tokio::spawn(async move { report_progress(h, quiet).await });
        viewer
            .serve_until(async {
                let _ = tokio::signal::ctrl_c().await;
            })
            .await
            .context("serving")?;
        handle.cancel();
        anyhow::Ok(())
    })
}

/// Prints the preparation's stages (a bar on a terminal) until ready.
async fn report_progress(h: polylight_view::ViewerHandle, quiet: bool) {
    let bar = (!quiet && std::io::stderr().is_terminal()).then(indicatif::ProgressBar::new_spinner);
    if let Some(b) = &bar
        && let Ok(s) =
            indicatif::ProgressStyle::with_template("{msg} {bar:40} {pos}/{len} [{elapsed_precise} < {eta_precise}]")
    {
        b.set_style(s);
    }
    let mut stage = String::new();
    loop {
        let s = h.status();
        if let Some(e) = &s.failed {
            if let Some(b) = &bar {
                b.finish_and_clear();
            }
            eprintln!("error: {e}");
            return;
        }
        if s.stage != stage {
            if bar.is_none() && !quiet {
                eprintln!("{}", s.stage);
            }
            stage = s.stage.clone();
            if let Some(b) = &bar {
                b.reset();
                b.set_message(stage.clone());
            }
        }
        if let Some(b) = &bar {
            b.set_length(s.total);
            b.set_position(s.done);
        }
        if s.ready {
            if let Some(b) = &bar {
                b.finish_and_clear();
            }
            eprintln!("ready: {} connected clients", h.sessions());
            return;
        }
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
}
