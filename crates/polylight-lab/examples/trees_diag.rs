//! Per-vertex diagnostics of the BSPVT and Wang et al. visibility against the
//! per-vertex Monte Carlo reference ([`polylight_lab::diagnostics`]).
//!
//! ```text
//! cargo run --release -p polylight-lab --example trees_diag -- \
//!     --scene scenes/dragon_quick.toml --out /tmp/diag [--resolution 8] [--supersampling 1] \
//!     [--threshold 1e-3] [--mode image|exact] [--orders 4,8,16] [--ref-spp 1024] [--ref-seed 0] \
//!     [--threads 2] [--images] [--scale 0.05] [--vis-spp 256] [--tag NAME] [--film box|point]
//! ```
//!
//! Prints, per method and order, the RMSE and edge noise of the per-vertex
//! errors over all seen vertices, the floor and the dragon, and the RMSE of
//! the image against the per-vertex reference's image. `--vis-spp` adds the
//! light-weighted tree visibility error against fresh ray casts per vertex
//! (`∫_light cos·(V̄_tree − V) / ∫_light cos`, stratified directions). The
//! per-vertex reference and the visibility are cached in `--out`.

use polylight_core::methods::ShMethod;
use polylight_core::metrics::compare;
use polylight_core::progress::NoProgress;
use polylight_core::render::film::{FilmSettings, PixelFilter};
use polylight_core::render::reference::ReferenceSettings;
use polylight_core::sampling::SphericalPolygonSampler;
use polylight_core::tonemap::ToneMap;
use polylight_core::visibility::{CandidateMode, PrecomputeSettings, scene_ray_origins};
use polylight_engine::{Renderer, RendererOptions, VisibilityOutcome};
use polylight_io::image::{write_png, write_rgb8_png};
use polylight_lab::diagnostics::{VertexDiagnostics, VertexErrorStats, error_image};
use polylight_math::rng::Pcg32;
use rayon::prelude::*;
use std::path::{Path, PathBuf};
use std::time::Instant;

type Res<T> = Result<T, Box<dyn std::error::Error + Send + Sync>>;

struct Args {
    scene: PathBuf,
    out: PathBuf,
    settings: PrecomputeSettings,
    orders: Vec<usize>,
    ref_spp: u32,
    ref_seed: u64,
    threads: usize,
    images: bool,
    scale: f64,
    vis_spp: u32,
    tag: String,
    worst: usize,
    count_boundary: bool,
    vis_raw: bool,
    film: FilmSettings,
}

fn parse() -> Res<Args> {
    let mut a = Args {
        scene: PathBuf::from("scenes/dragon_quick.toml"),
        out: PathBuf::from("out/diag"),
        settings: PrecomputeSettings { resolution: 8, ..PrecomputeSettings::default() },
        orders: vec![4, 8, 16],
        ref_spp: 1024,
        ref_seed: 0,
        threads: 2,
        images: false,
        scale: 0.05,
        vis_spp: 0,
        tag: String::new(),
        worst: 0,
        count_boundary: false,
        vis_raw: false,
        film: FilmSettings::default(),
    };
    let mut it = std::env::args().skip(1);
    while let Some(k) = it.next() {
        let mut v = || it.next().ok_or_else(|| format!("{k} needs a value"));
        match k.as_str() {
            "--scene" => a.scene = v()?.into(),
            "--out" => a.out = v()?.into(),
            "--resolution" => a.settings.resolution = v()?.parse()?,
            "--supersampling" => a.settings.supersampling = v()?.parse()?,
            "--threshold" => a.settings.tree.threshold = v()?.parse()?,
            "--min-texels" => a.settings.tree.min_texels = v()?.parse()?,
            "--max-depth" => a.settings.tree.max_depth = v()?.parse()?,
            "--snap" => a.settings.tree.snap = v()?.parse()?,
            "--candidates" => a.settings.tree.edges.max_candidates = v()?.parse()?,
            "--refine" => a.settings.tree.refine_steps = v()?.parse()?,
            "--mode" => a.settings.mode = v()?.parse::<CandidateMode>()?,
            "--orders" => a.orders = v()?.split(',').map(str::parse).collect::<Result<_, _>>()?,
            "--ref-spp" => a.ref_spp = v()?.parse()?,
            "--ref-seed" => a.ref_seed = v()?.parse()?,
            "--threads" => a.threads = v()?.parse()?,
            "--images" => a.images = true,
            "--scale" => a.scale = v()?.parse()?,
            "--vis-spp" => a.vis_spp = v()?.parse()?,
            "--tag" => a.tag = v()?,
            "--worst" => a.worst = v()?.parse()?,
            "--count-boundary" => a.count_boundary = true,
            "--vis-raw" => a.vis_raw = true,
            "--film" => {
                a.film = match v()?.as_str() {
                    "point" => FilmSettings::point(),
                    "box" => FilmSettings::default(),
                    f => return Err(format!("unknown film {f}").into()),
                }
            }
            _ => return Err(format!("unknown option {k}").into()),
        }
    }
    a.settings.sh_order = a.orders.iter().copied().max().unwrap_or(0);
    Ok(a)
}

/// The per-vertex reference, cached as raw little-endian f64.
/// Per-vertex reference radiance, its per-vertex variance, and its image.
type Reference = (Vec<[f64; 3]>, Vec<[f64; 3]>, polylight_core::render::film::Image);

fn reference(r: &mut Renderer, a: &Args) -> Res<Reference> {
    let film = match a.film.filter {
        PixelFilter::Point => "point",
        _ => "box",
    };
    let path = a.out.join(format!("pvref_spp{}_seed{}.bin", a.ref_spp, a.ref_seed));
    let n = r.geometry().positions().len();
    let hits = r.primary_hits().expect("view traced");
    let tris = r.geometry().triangles();
    if let Ok(bytes) = std::fs::read(&path)
        && bytes.len() == n * 48
    {
        let f: Vec<f64> = bytes.chunks_exact(8).map(|c| f64::from_le_bytes(c.try_into().unwrap())).collect();
        let rad: Vec<[f64; 3]> = f[..3 * n].chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
        let var: Vec<[f64; 3]> = f[3 * n..].chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
        let img = hits.gather(tris, &rad.iter().map(|l| l.map(|x| x as f32)).collect::<Vec<_>>());
        return Ok((rad, var, img));
    }
    let t = Instant::now();
    let s = ReferenceSettings { spp: a.ref_spp, seed: a.ref_seed, ..ReferenceSettings::default() };
    r.apply(polylight_engine::Change {
        method: Some(polylight_engine::Method::Reference),
        reference: Some(s),
        per_vertex: Some(true),
        ..polylight_engine::Change::default()
    })?;
    let frame = r.reference(&NoProgress)?;
    let pv = frame.point_values.expect("a per-vertex reference");
    eprintln!("per-vertex reference {} spp ({film} film): {:.1} s", a.ref_spp, t.elapsed().as_secs_f64());
    let mut bytes = Vec::with_capacity(n * 48);
    for x in pv.mean.iter().chain(&pv.variance) {
        for c in x {
            bytes.extend_from_slice(&c.to_le_bytes());
        }
    }
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, bytes)?;
    std::fs::rename(&tmp, &path)?;
    Ok((pv.mean, pv.variance, frame.image))
}

/// Per vertex: `∫_light cos·(V̄_tree − V) / ∫_light cos` over `k²` stratified
/// light directions (replicated into three channels); 0 off the mask.
fn visibility_errors(r: &Renderer, mask: &[bool], k: u32, raw_settings: Option<(usize, usize)>) -> Vec<[f32; 3]> {
    let g = r.geometry();
    let pre = r.visibility().expect("loaded");
    let origins = scene_ray_origins(g);
    let lights = r.scene().lights();
    (0..mask.len())
        .into_par_iter()
        .map(|v| {
            if !mask[v] {
                return [0.0; 3];
            }
            let (p, n, o) = (g.positions()[v], g.normals()[v], origins[v]);
            let (mut wsum, mut esum) = (0.0, 0.0);
            let raw = raw_settings.map(|(r, ss)| {
                let table = polylight_core::visibility::cubemap::TexelTable::new(r);
                polylight_core::visibility::cubemap::trace_cube_map(g.as_ref(), o, n, &table, ss)
            });
            for light in lights {
                if !light.illuminates(p) {
                    continue;
                }
                let Some(sampler) = SphericalPolygonSampler::new(light.vertices(), p) else { continue };
                let mut rng = Pcg32::from_key(&[v as u64, 991]);
                for s in 0..k * k {
                    let u = [
                        (f64::from(s % k) + rng.next_f64()) / f64::from(k),
                        (f64::from(s / k) + rng.next_f64()) / f64::from(k),
                    ];
                    let Some(ls) = sampler.sample(u) else { continue };
                    let c = ls.direction.dot(n);
                    if c <= 0.0 {
                        continue;
                    }
                    let truth = if g.occluded(o, ls.direction, f64::INFINITY) { 0.0 } else { 1.0 };
                    let tree = match &raw {
                        None => f64::from(pre.trees.visibility(v, ls.direction)),
                        Some(m) => {
                            let f = polylight_math::cubemap::face_of(ls.direction);
                            let (x, y) = polylight_math::cubemap::project(f, ls.direction).unwrap();
                            let rr = m.resolution;
                            let i = (((x + 1.0) * 0.5 * rr as f64) as usize).min(rr - 1);
                            let j = (((y + 1.0) * 0.5 * rr as f64) as usize).min(rr - 1);
                            f64::from(m.face(f)[j * rr + i])
                        }
                    };
                    wsum += c;
                    esum += c * (tree - truth);
                    let slot = if tree > 0.0 && tree < 1.0 { 0 } else { 1 };
                    PARTS[slot].fetch_add(((tree - truth).abs() * 1e6) as u64, std::sync::atomic::Ordering::Relaxed);
                    PARTS[2 + slot].fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                }
            }
            let e = if wsum > 0.0 { (esum / wsum) as f32 } else { 0.0 };
            [e; 3]
        })
        .collect()
}

/// Texels above the horizon and boundary texels (4-neighbour contrast, same
/// face) over every 7th vertex.
fn count_boundary(r: &Renderer, s: &PrecomputeSettings) {
    use polylight_core::visibility::cubemap::{TexelTable, trace_cube_map};
    use polylight_core::visibility::edges::boundary_texels;
    let g = r.geometry();
    let origins = scene_ray_origins(g);
    let table = TexelTable::new(s.resolution);
    let res: Vec<(u64, u64, u64)> = (0..g.positions().len())
        .into_par_iter()
        .step_by(7)
        .map(|v| {
            let m = trace_cube_map(g.as_ref(), origins[v], g.normals()[v], &table, 1);
            let b: usize = (0..6).map(|f| boundary_texels(m.face(f), s.resolution, |i| table.coord(i)).len()).sum();
            let split = (0..6).filter(|&f| m.face(f).iter().any(|&x| x != m.face(f)[0])).count();
            (m.rays, b as u64, split as u64)
        })
        .collect();
    let n = res.len() as f64;
    let (rays, b, sf) = res.iter().fold((0, 0, 0), |acc, x| (acc.0 + x.0, acc.1 + x.1, acc.2 + x.2));
    println!(
        "boundary: {:.1} rays, {:.1} boundary texels, {:.2} split faces per vertex ({} vertices)",
        rays as f64 / n,
        b as f64 / n,
        sf as f64 / n,
        res.len()
    );
}

static PARTS: [std::sync::atomic::AtomicU64; 4] = [const { std::sync::atomic::AtomicU64::new(0) }; 4];

fn row(name: &str, s: &VertexErrorStats) -> String {
    format!(
        "{name} rmse {:.3e} noise {:.3e} (n/√2r {:.2}) bias {:+.2e}",
        s.rmse,
        s.noise,
        s.noise / (s.rmse * 2f64.sqrt()),
        s.mean
    )
}

fn main() -> Res<()> {
    let a = parse()?;
    std::fs::create_dir_all(&a.out)?;
    let pool = rayon::ThreadPoolBuilder::new().num_threads(a.threads).build()?;
    pool.install(|| run(&a))
}

fn run(a: &Args) -> Res<()> {
    let options = RendererOptions {
        cache_dir: Some(a.out.clone()),
        settings: polylight_engine::RenderSettings { film: a.film, ..Default::default() },
        ..RendererOptions::default()
    };
    let mut r = Renderer::open(&a.scene, options)?;
    println!("settings: {}", a.settings);
    let vis_path: &Path = &a.out.join(format!("vis_{}.bspvt", if a.tag.is_empty() { "default" } else { &a.tag }));
    match r.ensure_visibility(vis_path, &a.settings, None, &NoProgress)? {
        VisibilityOutcome::Cached => println!("visibility: cached {}", vis_path.display()),
        VisibilityOutcome::Computed { seconds, .. } => println!("visibility: {seconds:.1} s"),
    }
    if a.count_boundary {
        count_boundary(&r, &a.settings);
    }
    let pre = r.visibility().unwrap();
    let st = pre.trees.stats();
    println!(
        "trees: {} nodes {:.0} B/vertex, {} partial leaves; {:.1} rays/vertex",
        st.nodes,
        st.bytes_per_vertex(),
        st.leaves_partial,
        pre.stats.rays as f64 / st.vertices.max(1) as f64
    );
    r.ensure_view()?;
    let (rad, var, ref_img) = reference(&mut r, a)?;
    let g = r.geometry().clone();
    let seen = r.primary_hits().unwrap().visible_vertices(g.triangles(), g.positions().len());
    let floor_mat = r.desc().materials.keys().position(|k| k == "floor").map(|m| m as u32);
    let mats = g.vertex_materials();
    let floor: Vec<bool> = (0..seen.len()).map(|v| seen[v] && Some(mats[v]) == floor_mat).collect();
    let dragon: Vec<bool> = (0..seen.len()).map(|v| seen[v] && Some(mats[v]) != floor_mat).collect();
    let d_all = VertexDiagnostics::new(g.triangles(), &seen)?;
    let d_floor = VertexDiagnostics::new(g.triangles(), &floor)?;
    let d_dragon = VertexDiagnostics::new(g.triangles(), &dragon)?;
    let refstats = d_all.evaluate(&rad.iter().map(|l| l.map(|x| x as f32)).collect::<Vec<_>>(), &rad, Some(&var))?;
    println!(
        "reference: {} seen vertices ({} floor), {} edges; its noise: rmse {:.2e} edge {:.2e}",
        d_all.vertices(),
        d_floor.vertices(),
        d_all.edges().len(),
        refstats.reference_rmse,
        refstats.reference_noise
    );
    let tag = if a.tag.is_empty() { "default".to_string() } else { a.tag.clone() };
    if a.vis_spp > 0 {
        let k = (f64::from(a.vis_spp).sqrt().round() as u32).max(1);
        let t = Instant::now();
        let ve =
            visibility_errors(&r, &seen, k, a.vis_raw.then_some((a.settings.resolution, a.settings.supersampling)));
        let zero = vec![[0.0f64; 3]; ve.len()];
        let s_all = d_all.evaluate(&ve, &zero, None)?;
        let s_floor = d_floor.evaluate(&ve, &zero, None)?;
        println!(
            "VIS {tag}: {} | floor {} ({:.1} s)",
            row("all", &s_all),
            row("", &s_floor),
            t.elapsed().as_secs_f64()
        );
        let p: Vec<f64> = PARTS.iter().map(|x| x.load(std::sync::atomic::Ordering::Relaxed) as f64).collect();
        let tot = p[2] + p[3];
        println!(
            "  |err| per sample: partial leaves {:.4} (on {:.1} % of samples), binary leaves {:.4} (on {:.1} %)",
            p[0] * 1e-6 / tot,
            100.0 * p[2] / tot,
            p[1] * 1e-6 / tot,
            100.0 * p[3] / tot
        );
        let mut worst: Vec<usize> = (0..ve.len()).filter(|&v| floor[v]).collect();
        worst.sort_by(|&x, &y| ve[y][0].abs().total_cmp(&ve[x][0].abs()));
        for &v in worst.iter().take(a.worst) {
            println!("  worst floor vertex {v}: vis error {:+.3} at {:?}", ve[v][0], g.positions()[v]);
        }
        if a.images {
            let e: Vec<[f64; 3]> = ve.iter().map(|x| x.map(f64::from)).collect();
            let img = error_image(r.primary_hits().unwrap(), g.triangles(), &e, 0.5);
            write_rgb8_png(&a.out.join(format!("{tag}_viserr.png")), &img)?;
        }
    }
    let tone = ToneMap::default();
    for &n in &a.orders {
        for method in [ShMethod::Bspvt, ShMethod::Wang] {
            r.invalidate_light_cache();
            let fs = sh_frame(&mut r, method, n)?;
            let e = d_all.errors(r.radiance().unwrap(), &rad)?;
            let s_all = d_all.stats(&e, Some(&var))?;
            let s_floor = d_floor.stats(&e, Some(&var))?;
            let s_dragon = d_dragon.stats(&e, Some(&var))?;
            let img = r.image();
            let cmp = compare(&img, &ref_img, &tone)?;
            if method == ShMethod::Bspvt {
                let nv = fs.visible_points.max(1) as f64;
                println!(
                    "  work n={n}: {:.2} pieces, {:.2} polygons, {:.2} edges per point; light step {:.1} ms",
                    f64::from(fs.light.pieces) / nv,
                    f64::from(fs.light.integrated) / nv,
                    f64::from(fs.light.edges) / nv,
                    fs.light_s * 1e3
                );
            }
            println!(
                "{tag} {:>5} n={n:>2}: img {:.3e} | {} | floor {} | dragon {}",
                method.name(),
                cmp.linear.rmse,
                row("pv", &s_all),
                row("", &s_floor),
                row("", &s_dragon)
            );
            if a.images {
                let name = format!("{tag}_{}_n{n}", method.name());
                write_png(&a.out.join(format!("{name}.png")), &img, &tone)?;
                let ei = error_image(r.primary_hits().unwrap(), g.triangles(), &e, a.scale);
                write_rgb8_png(&a.out.join(format!("{name}_err.png")), &ei)?;
            }
        }
    }
    if a.images {
        write_png(&a.out.join("pvref.png"), &ref_img, &tone)?;
    }
    Ok(())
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
