//! `polylight brdf …`: read, check, tabulate, project and plot BRDFs.
//!
//! When no file is given, the built-in stand-in for MERL `fruitwood-241` (the
//! Ngan et al. 2005 Cook–Torrance fit, [`NganFit::fruitwood_241`]) is used and
//! the output says so. Files recognised as the shared NBRDF reconstructions
//! are labelled as fits, not measurements.

use crate::choice;
use crate::progress::Bar;
use anyhow::{Context, Result, bail};
use clap::{Subcommand, ValueEnum};
use glam::DVec3;
use polylight_core::brdf::sh_projection::{BrdfShTable, ProjectionSettings};
use polylight_core::brdf::{Brdf, Fresnel, Ggx, Lambert, MERL_DIMS, MerlLookup, NganFit, albedo};
use polylight_io::brdf_cache::{BrdfSource, CacheOutcome, load_or_project};
use polylight_io::image::write_rgb8_png;
use polylight_io::merl::{provenance_note, read_merl, write_merl};
use polylight_lab::brdf_plot::lobe_figure;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The message printed whenever the built-in stand-in replaces a file.
const STANDIN_NOTE: &str = "no BRDF file given: using the built-in stand-in for MERL fruitwood-241, \
the Ngan et al. 2005 Cook-Torrance fit (analytic, not the measured data)";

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
        /// Lambert albedo `r,g,b`.
        #[arg(long, value_delimiter = ',', default_value = "0.5,0.5,0.5")]
        albedo: Vec<f64>,
        /// GGX roughness α.
        #[arg(long, default_value_t = 0.2)]
        alpha: f64,
        /// GGX Schlick F0 `r,g,b`.
        #[arg(long, value_delimiter = ',', default_value = "0.9,0.6,0.3")]
        f0: Vec<f64>,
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
        #[arg(long, value_parser = choice::parser::<MerlLookup>(), default_value = "nearest")]
        lookup: MerlLookup,
        /// Output JSON.
        #[arg(long)]
        json: PathBuf,
        /// Optional cache file for the projected table (reused when inputs match).
        #[arg(long)]
        cache: Option<PathBuf>,
        /// Worker threads (0 = all cores).
        #[arg(long, default_value_t = 0)]
        threads: usize,
    },
    /// Prints the header, invalid-sample counts and albedo vs θo.
    Info {
        /// MERL file; default: the fruitwood stand-in.
        file: Option<PathBuf>,
        /// MERL lookup used for the albedo.
        #[arg(long, value_parser = choice::parser::<MerlLookup>(), default_value = "nearest")]
        lookup: MerlLookup,
    },
    /// Polar plots in the incidence plane of f_r·cos θi (luminance) for a
    /// few θo: the BRDF (black) against its SH reconstruction at each order,
    /// with the view and mirror directions; one panel per θo, shared legend.
    Plot {
        /// MERL file; default: the fruitwood stand-in.
        file: Option<PathBuf>,
        /// SH orders.
        #[arg(long, value_delimiter = ',', default_value = "4,8,16")]
        orders: Vec<usize>,
        /// View angles θo in degrees.
        #[arg(long, value_delimiter = ',', default_value = "10,30,50,70")]
        theta_o: Vec<f64>,
        /// MERL lookup.
        #[arg(long, value_parser = choice::parser::<MerlLookup>(), default_value = "nearest")]
        lookup: MerlLookup,
        /// Output PNG.
        #[arg(short, long)]
        output: PathBuf,
    },
    /// Evaluates a scene material's BRDF `f_r` (without the cosine) at
    /// direction pairs, as the renderer does: to check other implementations
    /// against polylight's.
    Eval {
        /// Scene file whose material to evaluate.
        scene: PathBuf,
        /// Material name in the scene.
        #[arg(long)]
        material: String,
        /// Text file, one pair per line: `wo_x wo_y wo_z wi_x wi_y wi_z` in
        /// the local shading frame (z = normal; wo towards the viewer, wi
        /// towards the light, both away from the surface; normalised here).
        /// Blank lines and lines starting with `#` are skipped.
        #[arg(long)]
        pairs: PathBuf,
        /// Output text file: `r g b` per pair, in order, round-trip precision.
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
            let pool = crate::pool(threads)?;
            pool.install(|| project(file, settings, lookup, &json, cache.as_deref()))
        }
        BrdfCommand::Info { file, lookup } => info(file, lookup),
        BrdfCommand::Plot { file, orders, theta_o, lookup, output } => plot(file, &orders, &theta_o, lookup, &output),
        BrdfCommand::Eval { scene, material, pairs, output } => eval(&scene, &material, &pairs, &output),
    }
}

/// `brdf eval`: the scene's material `name` at the pairs of `pairs_path`.
fn eval(scene: &Path, name: &str, pairs_path: &Path, output: &Path) -> Result<()> {
    let (desc, _) = polylight_io::scene_desc::read_scene_desc(scene)
        .with_context(|| format!("loading scene {}", scene.display()))?;
    let Some(m) = desc.materials.get(name) else {
        let known: Vec<&str> = desc.materials.keys().map(String::as_str).collect();
        bail!("{}: no material `{name}` (defined: {known:?})", scene.display());
    };
    let base = scene.parent().unwrap_or(Path::new("."));
    let resolve = |p: &Path| if p.is_absolute() { p.to_path_buf() } else { base.join(p) };
    let brdf = polylight_io::scene_desc::build_brdf(m.get_ref(), name, &resolve)
        .map_err(|e| anyhow::anyhow!("{}: material `{name}`: {e}", scene.display()))?;
    let text = std::fs::read_to_string(pairs_path).with_context(|| format!("reading {}", pairs_path.display()))?;
    let mut out = String::new();
    let mut count = 0;
    for (k, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let place = || format!("{}:{}", pairs_path.display(), k + 1);
        let v: Vec<f64> = line
            .split_whitespace()
            .map(|w| w.parse::<f64>().map_err(|_| anyhow::anyhow!("{}: `{w}` is not a number", place())))
            .collect::<Result<_>>()?;
        if v.len() != 6 || v.iter().any(|x| !x.is_finite()) {
            bail!("{}: expected 6 finite numbers `wo_x wo_y wo_z wi_x wi_y wi_z`, got `{line}`", place());
        }
        let (Some(wo), Some(wi)) =
            (DVec3::new(v[0], v[1], v[2]).try_normalize(), DVec3::new(v[3], v[4], v[5]).try_normalize())
        else {
            bail!("{}: a direction has zero length", place());
        };
        let f = brdf.eval(wo, wi);
        out.push_str(&format!("{:e} {:e} {:e}\n", f[0], f[1], f[2]));
        count += 1;
    }
    polylight_io::atomic::write_bytes_atomic(output, out.as_bytes())
        .with_context(|| format!("writing {}", output.display()))?;
    println!("{name}: {} — {count} pairs → {}", brdf.describe(), output.display());
    Ok(())
}

fn parse_rgb(v: &[f64], what: &str) -> Result<[f64; 3]> {
    match v {
        &[r, g, b] if v.iter().all(|x| x.is_finite() && (0.0..=1.0).contains(x)) => Ok([r, g, b]),
        _ => bail!("{what}: expected three numbers in [0, 1] as r,g,b, got {v:?}"),
    }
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
    let bar = Bar::new("view bins", settings.bins as u64, true);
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
    drop(bar);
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

fn plot(file: Option<PathBuf>, orders: &[usize], thetas: &[f64], lookup: MerlLookup, output: &Path) -> Result<()> {
    let source = match &file {
        None => "built-in stand-in for MERL fruitwood-241 (Ngan et al. 2005 Cook–Torrance fit)".to_string(),
        Some(p) => p.file_name().map_or_else(|| p.display().to_string(), |n| n.to_string_lossy().into_owned()),
    };
    let loaded = load(file, lookup)?;
    let brdf = loaded.brdf.as_ref();
    let img = lobe_figure(brdf, &source, orders, thetas).context("brdf plot (--orders, --theta-o)")?;
    write_rgb8_png(output, &img).with_context(|| format!("writing {}", output.display()))?;
    println!("brdf: {}", brdf.describe());
    println!(
        "wrote {}: incidence-plane polar plots of f_r·cos θi (luminance) for θo = {:?}°; \
black = BRDF, colours = SH orders {:?} (red, green, blue, …); dashed = view (blue) and mirror (grey) \
directions; one panel per θo, each scaled to its own largest value (rings labelled in sr⁻¹)",
        output.display(),
        thetas,
        orders
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rgb_parsing() {
        assert_eq!(parse_rgb(&[0.1, 0.2, 0.3], "x").unwrap(), [0.1, 0.2, 0.3]);
        assert!(parse_rgb(&[0.1, 0.2], "x").is_err());
        assert!(parse_rgb(&[f64::NAN, 0.0, 0.0], "x").is_err());
        assert!(parse_rgb(&[2.0, 0.0, 0.0], "x").is_err());
    }
}
