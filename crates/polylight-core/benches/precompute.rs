//! Precomputation benchmark and accuracy sweep on the Stanford dragon
//! (`../shared/data/meshes`, not part of the repository).
//!
//! ```text
//! cargo bench -p polylight-core --bench precompute                 # sweep R on a vertex subset
//! PL_BENCH_VERTICES=5000 cargo bench -p polylight-core --bench precompute
//! PL_BENCH_FULL=1 cargo bench -p polylight-core --bench precompute # + the whole mesh at the default R
//! PL_BENCH_FULL=only cargo bench -p polylight-core --bench precompute # only the whole mesh
//! PL_BENCH_MESH=dragon_vrip_res4.ply.gz ...                        # another mesh
//! ```
//!
//! For each resolution R (image mode), on an evenly strided vertex subset:
//! time per vertex, rays/s, tree statistics and the **misclassification rate**
//! against fresh ray casts (64 random directions per vertex, from the same
//! offset origins; truth = above the tangent plane and unoccluded). Then exact
//! mode and SH-visibility cost at the default R. Runs on a 2-thread pool (the
//! target machine). Without the data it prints a notice and exits.

use polylight_core::progress::NoProgress;
use polylight_core::scene::Geometry;
use polylight_core::scene::geometry::TriangleMesh;
use polylight_core::visibility::precompute::DEFAULT_RESOLUTION;
use polylight_core::visibility::{
    CandidateMode, Occluder, PrecomputeSettings, Precomputed, VertexInput, precompute, scene_ray_origins,
};
use polylight_math::DVec3;
use polylight_math::rng::Pcg32;
use std::io::{BufRead, BufReader};
use std::time::Instant;

/// Minimal reader for the ASCII PLY files of the shared data (x y z vertices,
/// polygon faces fanned into triangles). Benchmark-only: the project's mesh
/// loader lives in `polylight-io`.
fn read_ply_gz(path: &std::path::Path) -> (Vec<DVec3>, Vec<[u64; 3]>) {
    let f = std::fs::File::open(path).expect("open mesh");
    let mut r = BufReader::new(flate2::read::GzDecoder::new(f));
    let (mut nv, mut nf) = (0usize, 0usize);
    let mut line = String::new();
    loop {
        line.clear();
        r.read_line(&mut line).expect("header");
        let t: Vec<&str> = line.split_whitespace().collect();
        match t.as_slice() {
            ["element", "vertex", n] => nv = n.parse().unwrap(),
            ["element", "face", n] => nf = n.parse().unwrap(),
            ["end_header"] => break,
            _ => {}
        }
    }
    let mut p = Vec::with_capacity(nv);
    for _ in 0..nv {
        line.clear();
        r.read_line(&mut line).unwrap();
        let v: Vec<f64> = line.split_whitespace().take(3).map(|x| x.parse().unwrap()).collect();
        p.push(DVec3::new(v[0], v[1], v[2]));
    }
    let mut tris = Vec::with_capacity(nf);
    for _ in 0..nf {
        line.clear();
        r.read_line(&mut line).unwrap();
        let v: Vec<u64> = line.split_whitespace().map(|x| x.parse().unwrap()).collect();
        for k in 2..v[0] as usize {
            tris.push([v[1], v[k], v[k + 1]]);
        }
    }
    (p, tris)
}

fn random_dir(rng: &mut Pcg32) -> DVec3 {
    let z = 2.0 * rng.next_f64() - 1.0;
    let phi = std::f64::consts::TAU * rng.next_f64();
    let s = (1.0 - z * z).max(0.0).sqrt();
    DVec3::new(s * phi.cos(), s * phi.sin(), z)
}

/// (misclassification rate, mean |V̄ − V|) over `k` random directions per vertex.
fn accuracy(scene: &Geometry, origins: &[DVec3], normals: &[DVec3], pre: &Precomputed, k: usize) -> (f64, f64) {
    let (mut wrong, mut err, mut n) = (0usize, 0.0, 0usize);
    for v in 0..origins.len() {
        let mut rng = Pcg32::from_key(&[v as u64, 99]);
        for _ in 0..k {
            let d = random_dir(&mut rng);
            let truth = d.dot(normals[v]) > 0.0 && !Occluder::occluded(scene, origins[v], d);
            let vis = pre.trees.visibility(v, d);
            wrong += usize::from((vis >= 0.5) != truth);
            err += (f64::from(vis) - f64::from(u8::from(truth))).abs();
            n += 1;
        }
    }
    (wrong as f64 / n as f64, err / n as f64)
}

fn main() {
    let mesh_name = std::env::var("PL_BENCH_MESH").unwrap_or_else(|_| "dragon_vrip_res2.ply.gz".into());
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/meshes").join(&mesh_name);
    if !path.exists() {
        eprintln!("notice: {} not found; precompute benchmark skipped", path.display());
        return;
    }
    let subset: usize = std::env::var("PL_BENCH_VERTICES").ok().and_then(|s| s.parse().ok()).unwrap_or(2000);
    let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
    let t0 = Instant::now();
    let (p, tris) = read_ply_gz(&path);
    let mesh = TriangleMesh::new(p, None, tris).expect("mesh");
    let scene = Geometry::new(&[(mesh, 0)], 1).expect("geometry");
    let all_origins = scene_ray_origins(&scene);
    let nv = all_origins.len();
    println!(
        "mesh {mesh_name}: {nv} vertices, {} triangles, loaded + BVH in {:.2} s",
        scene.triangles().len(),
        t0.elapsed().as_secs_f64()
    );
    let stride = (nv / subset.max(1)).max(1);
    let ids: Vec<usize> = (0..nv).step_by(stride).take(subset).collect();
    let origins: Vec<DVec3> = ids.iter().map(|&v| all_origins[v]).collect();
    let normals: Vec<DVec3> = ids.iter().map(|&v| scene.normals()[v]).collect();
    let input = VertexInput { origins: &origins, normals: &normals };
    println!("subset: {} vertices (every {stride}th), 2 threads, 64 random test rays per vertex", ids.len());
    println!(
        "{:>4} {:>6} {:>10} {:>10} {:>10} {:>9} {:>9} {:>7} {:>8} {:>9}",
        "R", "mode", "ms/vertex", "Mrays/s", "extrap.s", "misclass", "mean|e|", "nodes/v", "B/vertex", "partial%"
    );
    let run = |s: &PrecomputeSettings| {
        let t = Instant::now();
        let pre = pool.install(|| precompute(&scene, input, s, &NoProgress)).unwrap();
        (pre, t.elapsed().as_secs_f64())
    };
    let report = |r: usize, mode: &str, pre: &Precomputed, secs: f64| {
        let (mis, err) = accuracy(&scene, &origins, &normals, pre, 64);
        let st = pre.trees.stats();
        let leaves = st.leaves_invisible + st.leaves_visible + st.leaves_partial;
        println!(
            "{r:>4} {mode:>6} {:>10.3} {:>10.2} {:>10.1} {:>9.4} {:>9.4} {:>7.1} {:>8.0} {:>9.2}",
            secs * 1e3 / ids.len() as f64,
            pre.stats.rays as f64 / secs / 1e6,
            secs / ids.len() as f64 * nv as f64,
            mis,
            err,
            st.nodes as f64 / ids.len() as f64,
            st.bytes_per_vertex(),
            100.0 * st.leaves_partial as f64 / leaves as f64,
        );
    };
    let full_only = std::env::var("PL_BENCH_FULL").is_ok_and(|v| v == "only");
    if !full_only {
        // Breakdown: ray casting alone at the default R, single thread.
        use polylight_core::visibility::TexelTable;
        use polylight_core::visibility::cubemap::trace_cube_map;
        let table = TexelTable::new(DEFAULT_RESOLUTION);
        let t = Instant::now();
        let mut rays = 0;
        let mut maps = Vec::new();
        for v in 0..origins.len().min(300) {
            let m = trace_cube_map(&scene, origins[v], normals[v], &table, 1);
            rays += m.rays;
            maps.push(m);
        }
        let secs = t.elapsed().as_secs_f64();
        println!(
            "ray casting alone (1 thread, R={DEFAULT_RESOLUTION}): {:.3} ms/vertex, {:.2} Mrays/s",
            secs * 1e3 / maps.len() as f64,
            rays as f64 / secs / 1e6
        );
        let s = PrecomputeSettings::default();
        let t = Instant::now();
        for (v, m) in maps.iter().enumerate() {
            let _ = polylight_core::visibility::precompute::build_vertex_trees(
                &scene, origins[v], normals[v], m, &table, &s,
            );
        }
        println!(
            "tree building alone (1 thread): {:.3} ms/vertex",
            t.elapsed().as_secs_f64() * 1e3 / maps.len() as f64
        );
    }
    for r in [8, 16, 24, 32, 48, 64] {
        if full_only {
            break;
        }
        let s = PrecomputeSettings { resolution: r, ..Default::default() };
        let (pre, secs) = run(&s);
        report(r, "image", &pre, secs);
    }
    let r = DEFAULT_RESOLUTION;
    if !full_only {
        let s = PrecomputeSettings { resolution: r, mode: CandidateMode::Exact, ..Default::default() };
        let (pre, secs) = run(&s);
        report(r, "exact", &pre, secs);
        for order in [4, 8, 16] {
            let s = PrecomputeSettings { resolution: r, sh_order: order, ..Default::default() };
            let (_, secs) = run(&s);
            println!(
                "R={r} + SH visibility n={order}: {:.3} ms/vertex ({} B/vertex SH)",
                secs * 1e3 / ids.len() as f64,
                polylight_core::visibility::ShVisibility::bytes_per_vertex(order)
            );
        }
    }
    if full_only || std::env::var("PL_BENCH_FULL").is_ok_and(|v| v == "1") {
        let s = PrecomputeSettings::default();
        let input = VertexInput { origins: &all_origins, normals: scene.normals() };
        let t = Instant::now();
        let pre = pool.install(|| precompute(&scene, input, &s, &NoProgress)).unwrap();
        let secs = t.elapsed().as_secs_f64();
        let st = pre.trees.stats();
        println!(
            "FULL {nv} vertices, R={}: {secs:.1} s, {:.2} Mrays/s, {:.0} B/vertex, {st:?}",
            s.resolution,
            pre.stats.rays as f64 / secs / 1e6,
            st.bytes_per_vertex()
        );
    }
}
