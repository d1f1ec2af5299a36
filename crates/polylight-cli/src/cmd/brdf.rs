//! `polylight brdf …`: read, check, tabulate, project and plot BRDFs.
//!
//! When no file is given, the built-in stand-in for MERL `fruitwood-241` (the
//! Ngan et al. 2005 Cook–Torrance fit, [`NganFit::fruitwood_241`]) is used and
//! the output says so. Files recognised as the shared NBRDF reconstructions
//! are labelled as fits, not measurements.

use anyhow::{Context, Result, bail};
use clap::{Subcommand, ValueEnum};
use glam::DVec3;
use image::{Rgb as Px, RgbImage};
use polylight_core::brdf::sh_projection::{BrdfShTable, ProjectionSettings};
use polylight_core::brdf::{Brdf, Fresnel, Ggx, Lambert, MERL_DIMS, MerlLookup, NganFit, albedo};
use polylight_core::progress::{NoProgress, Progress};
use polylight_io::brdf_cache::{BrdfSource, CacheOutcome, load_or_project};
use polylight_io::merl::{provenance_note, read_merl, write_merl};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The message printed whenever the built-in stand-in replaces a file.
const STANDIN_NOTE: &str = "no BRDF file given: using the built-in stand-in for MERL fruitwood-241, \
the Ngan et al. 2005 Cook-Torrance fit (analytic, not the measured data)";

#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum Lookup {
    /// Nearest-lower sample, exactly as the MERL reference reader.
    Nearest,
    /// Trilinear interpolation in index space.
    Trilinear,
}

impl From<Lookup> for MerlLookup {
    fn from(l: Lookup) -> Self {
        match l {
            Lookup::Nearest => MerlLookup::Nearest,
            Lookup::Trilinear => MerlLookup::Trilinear,
        }
    }
}

#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum Model {
    /// Lambert `ρ/π` (uses --albedo).
    Lambert,
    /// GGX with Schlick Fresnel (uses --alpha, --f0).
    Ggx,
    /// The Ngan et al. 2005 Cook–Torrance fit of fruitwood-241.
    NganFruitwood,
}

#[derive(Debug, Subcommand)]
pub enum BrdfCommand {
    /// Writes an analytic BRDF into a MERL-format file (34,992,012 bytes;
    /// gzip-compressed when OUT ends in .gz).
    Tabulate {
        /// Which model.
        #[arg(long, value_enum)]
        model: Model,
        /// Lambert albedo "r,g,b".
        #[arg(long, default_value = "0.5,0.5,0.5")]
        albedo: String,
        /// GGX roughness α.
        #[arg(long, default_value_t = 0.2)]
        alpha: f64,
        /// GGX Schlick F0 "r,g,b".
        #[arg(long, default_value = "0.9,0.6,0.3")]
        f0: String,
        /// Output file.
        #[arg(short, long)]
        output: PathBuf,
    },
    /// Projects a BRDF onto SH per view bin (eq. 4) and writes JSON
    /// `{"order", "theta_o_deg", "coeffs": [bin][k][rgb]}` (full n² index
    /// k = l² + l + m, zeros for m < 0). Prints load and projection times.
    Project {
        /// MERL file (.binary or .binary.gz); default: the fruitwood stand-in.
        file: Option<PathBuf>,
        /// SH order n (bands 0 … n−1).
        #[arg(long)]
        order: usize,
        /// View bins N_t.
        #[arg(long, default_value_t = 90)]
        bins: usize,
        /// Gauss–Legendre nodes in θi.
        #[arg(long, default_value_t = 256)]
        n_theta: usize,
        /// Midpoint nodes in φi on [0, π].
        #[arg(long, default_value_t = 512)]
        n_phi: usize,
        /// MERL lookup.
        #[arg(long, value_enum, default_value = "nearest")]
        lookup: Lookup,
        /// Output JSON.
        #[arg(long)]
        json: PathBuf,
        /// Optional cache file for the projected table (reused when inputs match).
        #[arg(long)]
        cache: Option<PathBuf>,
        /// Worker threads (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
    },
    /// Prints the header, invalid-sample counts and albedo vs θo.
    Info {
        /// MERL file; default: the fruitwood stand-in.
        file: Option<PathBuf>,
        /// MERL lookup used for the albedo.
        #[arg(long, value_enum, default_value = "nearest")]
        lookup: Lookup,
    },
    /// Polar plots in the incidence plane of f_r·cos θi for a few θo:
    /// the BRDF (black) against its SH reconstruction at each order.
    Plot {
        /// MERL file; default: the fruitwood stand-in.
        file: Option<PathBuf>,
        /// SH orders, comma-separated.
        #[arg(long, default_value = "4,8,16")]
        orders: String,
        /// View angles θo in degrees, comma-separated.
        #[arg(long, default_value = "10,30,50,70")]
        theta_o: String,
        /// MERL lookup.
        #[arg(long, value_enum, default_value = "nearest")]
        lookup: Lookup,
        /// Output PNG.
        #[arg(short, long)]
        output: PathBuf,
    },
}

pub fn run(cmd: BrdfCommand) -> Result<()> {
    match cmd {
        BrdfCommand::Tabulate { model, albedo, alpha, f0, output } => {
            let brdf: Box<dyn Brdf> = match model {
                Model::Lambert => Box::new(Lambert { albedo: parse_rgb(&albedo, "--albedo")? }),
                Model::Ggx => {
                    if !(alpha > 0.0 && alpha.is_finite()) {
                        bail!("--alpha must be a positive number, got {alpha}");
                    }
                    Box::new(Ggx { alpha, fresnel: Fresnel::Schlick { f0: parse_rgb(&f0, "--f0")? } })
                }
                Model::NganFruitwood => Box::new(NganFit::fruitwood_241()),
            };
            write_merl(&output, brdf.as_ref()).with_context(|| format!("writing {}", output.display()))?;
            println!("wrote {}: {}", output.display(), brdf.describe());
            Ok(())
        }
        BrdfCommand::Project { file, order, bins, n_theta, n_phi, lookup, json, cache, threads } => {
            let settings = ProjectionSettings { order, bins, n_theta, n_phi };
            settings.validate()?;
            let pool = thread_pool(threads)?;
            pool.install(|| project(file, settings, lookup.into(), &json, cache.as_deref()))
        }
        BrdfCommand::Info { file, lookup } => info(file, lookup.into()),
        BrdfCommand::Plot { file, orders, theta_o, lookup, output } => {
            plot(file, &orders, &theta_o, lookup.into(), &output)
        }
    }
}

fn thread_pool(threads: Option<usize>) -> Result<rayon::ThreadPool> {
    let mut b = rayon::ThreadPoolBuilder::new();
    if let Some(n) = threads {
        if n == 0 {
            bail!("--threads must be at least 1");
        }
        b = b.num_threads(n);
    }
    b.build().context("building the thread pool")
}

fn parse_rgb(s: &str, what: &str) -> Result<[f64; 3]> {
    let v: Vec<f64> = s
        .split(',')
        .map(|t| t.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .with_context(|| format!("{what}: `{s}` is not three comma-separated numbers"))?;
    if v.len() != 3 || v.iter().any(|x| !x.is_finite() || *x < 0.0 || *x > 1.0) {
        bail!("{what}: expected three numbers in [0, 1] as r,g,b, got `{s}`");
    }
    Ok([v[0], v[1], v[2]])
}

fn parse_list(s: &str, what: &str) -> Result<Vec<f64>> {
    s.split(',')
        .map(|t| {
            t.trim()
                .parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .with_context(|| format!("{what}: `{t}` is not a number"))
        })
        .collect()
}

/// A loaded BRDF and where it came from.
struct Loaded {
    brdf: Box<dyn Brdf>,
    table: Option<(PathBuf, [usize; 3])>,
}

fn load(file: Option<PathBuf>, lookup: MerlLookup) -> Result<Loaded> {
    match file {
        None => {
            println!("note: {STANDIN_NOTE}");
            Ok(Loaded { brdf: Box::new(NganFit::fruitwood_241()), table: None })
        }
        Some(p) => {
            let t = read_merl(&p, lookup).with_context(|| format!("loading BRDF {}", p.display()))?;
            if let Some(note) = provenance_note(&p) {
                println!("note: {}: {note}", p.display());
            }
            let inv = t.invalid_counts();
            Ok(Loaded { brdf: Box::new(t), table: Some((p, inv)) })
        }
    }
}

/// indicatif bar on a TTY, nothing otherwise.
struct Bar(Option<indicatif::ProgressBar>);

impl Bar {
    fn new(len: u64) -> Self {
        Self(std::io::stderr().is_terminal().then(|| indicatif::ProgressBar::new(len)))
    }
    fn finish(&self) {
        if let Some(b) = &self.0 {
            b.finish_and_clear();
        }
    }
}

impl Progress for Bar {
    fn inc(&self, n: u64) {
        if let Some(b) = &self.0 {
            b.inc(n);
        }
    }
}

fn project(
    file: Option<PathBuf>,
    settings: ProjectionSettings,
    lookup: MerlLookup,
    json: &Path,
    cache: Option<&Path>,
) -> Result<()> {
    let t0 = Instant::now();
    let loaded = load(file, lookup)?;
    let t_load = t0.elapsed().as_secs_f64();
    let bar = Bar::new(settings.bins as u64);
    let t1 = Instant::now();
    let table = match cache {
        None => BrdfShTable::project(loaded.brdf.as_ref(), settings, &bar)?,
        Some(c) => {
            let source = match &loaded.table {
                Some((p, _)) => BrdfSource::File { path: p, lookup },
                None => BrdfSource::Analytic(loaded.brdf.as_ref()),
            };
            let (t, outcome) = load_or_project(c, source, loaded.brdf.as_ref(), settings, &bar)
                .with_context(|| format!("cache {}", c.display()))?;
            match outcome {
                CacheOutcome::Hit => println!("cache: loaded {}", c.display()),
                CacheOutcome::Created => println!("cache: wrote {}", c.display()),
                CacheOutcome::Replaced(why) => {
                    println!("cache: replaced {} ({why})", c.display());
                }
            }
            t
        }
    };
    bar.finish();
    let t_proj = t1.elapsed().as_secs_f64();
    let theta_deg: Vec<f64> = table.theta_o_bins().iter().map(|t| t.to_degrees()).collect();
    let coeffs: Vec<Vec<[f64; 3]>> = (0..table.bins()).map(|t| table.bin_coeffs_full(t)).collect();
    let out = serde_json::json!({
        "order": table.order(),
        "theta_o_deg": theta_deg,
        "coeffs": coeffs,
    });
    polylight_io::atomic::write_bytes_atomic(json, serde_json::to_string(&out)?.as_bytes())
        .with_context(|| format!("writing {}", json.display()))?;
    println!("brdf: {}", loaded.brdf.describe());
    println!(
        "projected order {} × {} bins (N_theta {}, N_phi {}, {} lookup, {} threads) → {}",
        settings.order,
        settings.bins,
        settings.n_theta,
        settings.n_phi,
        lookup.name(),
        rayon::current_num_threads(),
        json.display()
    );
    println!("time: load {t_load:.3} s, project (or cache read) {t_proj:.3} s, total {:.3} s", t_load + t_proj);
    Ok(())
}

fn info(file: Option<PathBuf>, lookup: MerlLookup) -> Result<()> {
    let loaded = load(file, lookup)?;
    println!("brdf: {}", loaded.brdf.describe());
    if let Some((p, inv)) = &loaded.table {
        let size = std::fs::metadata(p).map(|m| m.len()).unwrap_or(0);
        println!("file: {} ({size} bytes on disk)", p.display());
        println!(
            "header: dims {} × {} × {} (θh, θd, φd) = {} samples per channel",
            MERL_DIMS[0],
            MERL_DIMS[1],
            MERL_DIMS[2],
            MERL_DIMS.iter().product::<usize>()
        );
        println!("invalid (negative) samples: R {}, G {}, B {}", inv[0], inv[1], inv[2]);
    }
    println!("albedo ∫ f_r cos θi dωi (θ-Gauss–Legendre 128 × φ-midpoint 256):");
    println!("  θo[deg]        R        G        B");
    for deg in [0.5, 10.0, 20.0, 30.0, 40.0, 50.0, 60.0, 70.0, 80.0, 85.0, 89.5] {
        let a = albedo(loaded.brdf.as_ref(), f64::to_radians(deg), 128, 256);
        println!("  {deg:7.1} {:8.4} {:8.4} {:8.4}", a[0], a[1], a[2]);
    }
    Ok(())
}

/// Colours of the SH reconstructions, one per order (cycled).
const ORDER_COLOURS: [[u8; 3]; 6] =
    [[220, 40, 40], [40, 140, 40], [40, 80, 220], [200, 120, 0], [150, 40, 180], [0, 160, 170]];

fn plot(file: Option<PathBuf>, orders: &str, thetas: &str, lookup: MerlLookup, output: &Path) -> Result<()> {
    let orders: Vec<usize> = parse_list(orders, "--orders")?.into_iter().map(|o| o as usize).collect();
    let max_order = *orders.iter().max().context("--orders is empty")?;
    if orders.iter().any(|&o| o == 0 || o > polylight_math::sh::MAX_ORDER) {
        bail!("--orders must be between 1 and {}", polylight_math::sh::MAX_ORDER);
    }
    let thetas = parse_list(thetas, "--theta-o")?;
    if thetas.is_empty() || thetas.iter().any(|t| !(0.0..90.0).contains(t)) {
        bail!("--theta-o must list angles in [0, 90) degrees");
    }
    let loaded = load(file, lookup)?;
    let brdf = loaded.brdf.as_ref();
    // One bin per requested θo, centred exactly there (bins = 1 projections).
    let panel = (360u32, 200u32);
    let legend_h = 16u32;
    let mut img = RgbImage::from_pixel(panel.0 * thetas.len() as u32, panel.1 + legend_h, Px([255, 255, 255]));
    for (p, &deg) in thetas.iter().enumerate() {
        let theta_o = deg.to_radians();
        // Project at this θo only: a one-bin table has its centre at 45°, so
        // evaluate through a wrapper that rotates the bin to θo.
        let fixed = FixedView { brdf, theta_o };
        let table = BrdfShTable::project(
            &fixed,
            ProjectionSettings { order: max_order, bins: 1, ..ProjectionSettings::default() },
            &NoProgress,
        )?;
        let wo = DVec3::new(theta_o.sin(), 0.0, theta_o.cos());
        let n = 721;
        let curve = |f: &dyn Fn(DVec3) -> f64| -> Vec<(f64, f64)> {
            (0..n)
                .map(|s| {
                    let a = -std::f64::consts::FRAC_PI_2 + std::f64::consts::PI * s as f64 / (n - 1) as f64;
                    let wi = DVec3::new(a.sin(), 0.0, a.cos());
                    (a, f(wi))
                })
                .collect()
        };
        let measured = curve(&|wi| luminance(brdf.eval(wo, wi)) * wi.z);
        let scale = measured.iter().map(|x| x.1).fold(0.0, f64::max).max(1e-12);
        let x0 = p as u32 * panel.0;
        let centre = (x0 as f64 + panel.0 as f64 / 2.0, panel.1 as f64 - 12.0);
        let radius = panel.1 as f64 - 24.0;
        // Axes: horizon line, normal, and the view direction.
        draw_line(&mut img, (centre.0 - radius, centre.1), (centre.0 + radius, centre.1), [160; 3]);
        draw_line(&mut img, centre, (centre.0, centre.1 - radius), [200; 3]);
        draw_line(
            &mut img,
            centre,
            (centre.0 + radius * theta_o.sin(), centre.1 - radius * theta_o.cos()),
            [120, 120, 200],
        );
        for (o_idx, &order) in orders.iter().enumerate() {
            let rec = curve(&|wi| luminance(table.reconstruct(0, order, wi)));
            draw_polar(&mut img, &rec, centre, radius / scale, ORDER_COLOURS[o_idx % 6]);
        }
        draw_polar(&mut img, &measured, centre, radius / scale, [0, 0, 0]);
        draw_text(&mut img, x0 + 6, 6, &format!("{deg}"), [0, 0, 0]);
    }
    // Legend: black = BRDF, colours = orders.
    let y = panel.1 + 4;
    let mut x = 6;
    fill_rect(&mut img, x, y, 8, 8, [0, 0, 0]);
    x += 14;
    for (o_idx, &order) in orders.iter().enumerate() {
        fill_rect(&mut img, x, y, 8, 8, ORDER_COLOURS[o_idx % 6]);
        draw_text(&mut img, x + 11, y + 1, &format!("{order}"), [0, 0, 0]);
        x += 40;
    }
    let mut bytes = Vec::new();
    image::DynamicImage::ImageRgb8(img)
        .write_to(&mut std::io::Cursor::new(&mut bytes), image::ImageFormat::Png)
        .context("encoding PNG")?;
    polylight_io::atomic::write_bytes_atomic(output, &bytes)
        .with_context(|| format!("writing {}", output.display()))?;
    println!("brdf: {}", brdf.describe());
    println!(
        "wrote {}: incidence-plane polar plots of f_r·cos θi (luminance) for θo = {:?}°; \
black = BRDF, colours = SH orders {:?} (red, green, blue, …); panel label = θo in degrees",
        output.display(),
        thetas,
        orders
    );
    Ok(())
}

/// Presents `brdf` at a fixed view θo to a one-bin projection (whose bin
/// centre is 45°): `eval` ignores the given `wo` (always the bin centre) and
/// uses `(sin θo, 0, cos θo)` instead.
#[derive(Debug)]
struct FixedView<'a> {
    brdf: &'a dyn Brdf,
    theta_o: f64,
}

impl Brdf for FixedView<'_> {
    fn eval(&self, _wo: DVec3, wi: DVec3) -> [f64; 3] {
        let wo = DVec3::new(self.theta_o.sin(), 0.0, self.theta_o.cos());
        self.brdf.eval(wo, wi)
    }
    fn describe(&self) -> String {
        format!("{} at θo {}", self.brdf.describe(), self.theta_o)
    }
}

fn luminance(c: [f64; 3]) -> f64 {
    0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2]
}

/// Polar curve: angle `a` from the normal (positive towards +x), radius
/// `max(0, v)·scale`; negative values (SH ringing) are drawn at radius 0.
fn draw_polar(img: &mut RgbImage, pts: &[(f64, f64)], c: (f64, f64), scale: f64, col: [u8; 3]) {
    let xy = |(a, v): (f64, f64)| {
        let r = v.max(0.0) * scale;
        (c.0 + r * a.sin(), c.1 - r * a.cos())
    };
    for w in pts.windows(2) {
        draw_line(img, xy(w[0]), xy(w[1]), col);
    }
}

fn put(img: &mut RgbImage, x: i64, y: i64, col: [u8; 3]) {
    if x >= 0 && y >= 0 && (x as u32) < img.width() && (y as u32) < img.height() {
        img.put_pixel(x as u32, y as u32, Px(col));
    }
}

/// DDA line, one pixel wide.
fn draw_line(img: &mut RgbImage, a: (f64, f64), b: (f64, f64), col: [u8; 3]) {
    let steps = (b.0 - a.0).abs().max((b.1 - a.1).abs()).ceil().clamp(1.0, 10_000.0) as usize;
    for s in 0..=steps {
        let t = s as f64 / steps as f64;
        put(img, (a.0 + t * (b.0 - a.0)).round() as i64, (a.1 + t * (b.1 - a.1)).round() as i64, col);
    }
}

fn fill_rect(img: &mut RgbImage, x: u32, y: u32, w: u32, h: u32, col: [u8; 3]) {
    for j in y..y + h {
        for i in x..x + w {
            put(img, i as i64, j as i64, col);
        }
    }
}

/// 3×5 bitmap glyphs for digits and `.`; other characters are skipped.
fn glyph(ch: char) -> Option<[u8; 5]> {
    Some(match ch {
        '0' => [7, 5, 5, 5, 7],
        '1' => [2, 6, 2, 2, 7],
        '2' => [7, 1, 7, 4, 7],
        '3' => [7, 1, 7, 1, 7],
        '4' => [5, 5, 7, 1, 1],
        '5' => [7, 4, 7, 1, 7],
        '6' => [7, 4, 7, 5, 7],
        '7' => [7, 1, 1, 1, 1],
        '8' => [7, 5, 7, 5, 7],
        '9' => [7, 5, 7, 1, 7],
        '.' => [0, 0, 0, 0, 2],
        _ => return None,
    })
}

/// Draws digits at 2× scale.
fn draw_text(img: &mut RgbImage, x: u32, y: u32, s: &str, col: [u8; 3]) {
    let mut cx = x;
    for ch in s.chars() {
        if let Some(g) = glyph(ch) {
            for (row, bits) in g.iter().enumerate() {
                for c in 0..3 {
                    if bits & (4 >> c) != 0 {
                        fill_rect(img, cx + 2 * c as u32, y + 2 * row as u32, 2, 2, col);
                    }
                }
            }
        }
        cx += 8;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fixed_view_projection_matches_binned_projection() {
        // A one-bin FixedView projection at θo equals bin t of a full table
        // whose centre is θo.
        let b = NganFit::fruitwood_241();
        let s = ProjectionSettings { order: 4, bins: 9, n_theta: 32, n_phi: 32 };
        let full = BrdfShTable::project(&b, s, &NoProgress).unwrap();
        let theta = s.theta_o(3);
        let one = BrdfShTable::project(
            &FixedView { brdf: &b, theta_o: theta },
            ProjectionSettings { bins: 1, ..s },
            &NoProgress,
        )
        .unwrap();
        assert_eq!(one.bin_coeffs_m_nonneg(0), full.bin_coeffs_m_nonneg(3));
    }

    #[test]
    fn rgb_parsing() {
        assert_eq!(parse_rgb("0.1, 0.2,0.3", "x").unwrap(), [0.1, 0.2, 0.3]);
        assert!(parse_rgb("0.1,0.2", "x").is_err());
        assert!(parse_rgb("a,b,c", "x").is_err());
        assert!(parse_rgb("2,0,0", "x").is_err());
    }
}
