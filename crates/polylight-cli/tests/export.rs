//! End-to-end: `polylight export` writes the geometry the engine loaded,
//! exactly (to `f32`), and a `scene.json` / `scene.toml` that round-trip.

use std::path::{Path, PathBuf};
use std::process::Command;

use glam::DVec3;
use polylight_engine::{Renderer, RendererOptions};
use polylight_io::mesh::read_mesh;

/// A normal read back is the `f32` normal written, renormalised in `f64` by
/// the reader: it moves by at most the `f32` rounding of a unit vector
/// (2⁻²⁴ per component, ≈ 1e-7 in length), far below any shading effect.
const NORMAL_READBACK_TOLERANCE: f64 = 2e-7;

fn scenes() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes")
}

fn export(scene: &Path, out: &Path, extra: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_polylight"))
        .arg("export")
        .arg(scene)
        .arg("-o")
        .arg(out)
        .args(extra)
        .output()
        .unwrap()
}

/// The `x y z nx ny nz` floats of a binary PLY written by `export` (parsed
/// here independently of polylight's reader).
fn raw_vertices(path: &Path) -> Vec<[f32; 6]> {
    let bytes = std::fs::read(path).unwrap();
    let end = bytes.windows(11).position(|w| w == b"end_header\n").unwrap() + 11;
    let header = String::from_utf8_lossy(&bytes[..end]);
    let n: usize = header.lines().find_map(|l| l.strip_prefix("element vertex ")).unwrap().parse().unwrap();
    (0..n)
        .map(|i| {
            std::array::from_fn(|c| {
                let o = end + (i * 6 + c) * 4;
                f32::from_le_bytes(bytes[o..o + 4].try_into().unwrap())
            })
        })
        .collect()
}

#[test]
fn export_of_the_blocker_scene_is_the_loaded_geometry() {
    let scene = scenes().join("blocker.toml");
    let dir = tempfile::tempdir().unwrap();
    let o = export(&scene, dir.path(), &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));

    let r = Renderer::open(&scene, RendererOptions::default()).unwrap();
    let g = r.geometry();
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("scene.json")).unwrap()).unwrap();
    let meshes = json["meshes"].as_array().unwrap();
    assert_eq!(meshes.len(), g.mesh_vertex_ranges().len());
    let mut triangles = 0;
    for (m, range) in meshes.iter().zip(g.mesh_vertex_ranges()) {
        let file = dir.path().join(m["file"].as_str().unwrap());
        assert_eq!(m["vertex_offset"].as_u64().unwrap() as usize, range.start);
        // polylight's own reader.
        let mesh = read_mesh(&file).unwrap();
        assert_eq!(mesh.positions().len(), range.len());
        for (k, p) in mesh.positions().iter().enumerate() {
            assert_eq!(p.as_vec3(), g.positions()[range.start + k].as_vec3(), "vertex {k} of {}", file.display());
        }
        for (k, n) in mesh.normals().iter().enumerate() {
            let e = g.normals()[range.start + k];
            assert!((*n - e).length() < NORMAL_READBACK_TOLERANCE, "normal {k}: {n} vs {e}");
        }
        // The bytes themselves: exactly the engine's values rounded to f32.
        for (k, v) in raw_vertices(&file).iter().enumerate() {
            let (p, n) = (g.positions()[range.start + k], g.normals()[range.start + k]);
            assert_eq!(*v, [p.x, p.y, p.z, n.x, n.y, n.z].map(|x| x as f32), "vertex {k}");
        }
        // Triangles: the engine's, in order, shifted to the mesh's indices.
        let base = range.start as u32;
        let engine: Vec<[u32; 3]> =
            g.triangles().iter().filter(|t| range.contains(&(t[0] as usize))).map(|t| t.map(|i| i - base)).collect();
        assert_eq!(mesh.triangles(), &engine[..]);
        assert_eq!(m["triangles"].as_u64().unwrap() as usize, engine.len());
        assert_eq!(m["degenerate_triangles_dropped"], 0);
        triangles += engine.len();
    }
    assert_eq!(triangles, g.triangles().len());

    // Camera and lights round-trip.
    let c = &json["camera"];
    let cd = r.desc().camera.get_ref();
    let v3 = |v: &serde_json::Value| -> [f64; 3] { std::array::from_fn(|i| v[i].as_f64().unwrap()) };
    assert_eq!((v3(&c["eye"]), v3(&c["target"]), v3(&c["up"])), (cd.eye, cd.target, cd.up));
    assert_eq!(c["fov_y"].as_f64().unwrap(), cd.fov_y);
    assert_eq!((c["width"].as_u64().unwrap(), c["height"].as_u64().unwrap()), (64, 48));
    let lights = json["lights"].as_array().unwrap();
    assert_eq!(lights.len(), r.scene().lights().len());
    for (j, l) in lights.iter().zip(r.scene().lights()) {
        let verts: Vec<DVec3> = j["vertices"].as_array().unwrap().iter().map(|v| DVec3::from_array(v3(v))).collect();
        assert_eq!(verts, l.vertices());
        assert_eq!(v3(&j["normal"]), l.normal().to_array());
        assert_eq!(v3(&j["normal"]), [0.0, -1.0, 0.0]);
        assert_eq!(v3(&j["radiance"]), l.radiance());
        assert_eq!(j["two_sided"].as_bool().unwrap(), l.two_sided());
    }
    let mats = json["materials"].as_array().unwrap();
    assert_eq!(mats[1]["name"], "white");
    assert_eq!(mats[1]["type"], "lambert");
    assert_eq!(v3(&mats[1]["albedo"]), [0.8; 3]);
    assert_eq!(meshes[0]["material"], "white");
    assert_eq!(meshes[0]["material_index"], 1);

    // scene.toml loads to the same scene.
    let again = Renderer::open(&dir.path().join("scene.toml"), RendererOptions::default()).unwrap();
    assert_eq!(again.geometry().positions(), g.positions());
    assert_eq!(again.geometry().normals(), g.normals());
    assert_eq!(again.geometry().triangles(), g.triangles());
}

#[test]
fn export_overrides_the_resolution_and_resolves_fits() {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("s.toml");
    let text = std::fs::read_to_string(scenes().join("blocker.toml"))
        .unwrap()
        .replace("type = \"lambert\"\nalbedo = [0.3, 0.3, 0.3]", "type = \"ngan\"\nfit = \"gold-metallic-paint\"");
    std::fs::write(&scene, text.replace("\"blocker_", &format!("\"{}/blocker_", scenes().display()))).unwrap();
    let out = dir.path().join("out");
    let o = export(&scene, &out, &["--width", "32", "--height", "20"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("scene.json")).unwrap()).unwrap();
    assert_eq!((json["camera"]["width"].as_u64(), json["camera"]["height"].as_u64()), (Some(32), Some(20)));
    let grey = &json["materials"][0];
    assert_eq!(grey["type"], "ngan");
    assert_eq!(grey["fit"], "gold-metallic-paint");
    assert_eq!(grey["f0"].as_f64(), Some(0.663));
    let scale: Vec<f64> = grey["channel_scale"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
    assert_eq!(scale, polylight_core::brdf::MERL_SCALE.map(|s| s * 1500.0));
    let toml = std::fs::read_to_string(out.join("scene.toml")).unwrap();
    assert!(toml.contains("width = 32") && toml.contains("height = 20"), "{toml}");

    let o = export(&dir.path().join("missing.toml"), &out, &[]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("missing.toml"));
}

#[test]
fn brdf_eval_reports_values_and_located_errors() {
    let dir = tempfile::tempdir().unwrap();
    let pairs = dir.path().join("pairs.txt");
    std::fs::write(&pairs, "# wo wi\n0 0 1 0 0 1\n0.6 0 0.8 -0.6 0 0.8\n0 0 1 0 0 -1\n").unwrap();
    let out = dir.path().join("f.txt");
    let run = |pairs: &Path| {
        Command::new(env!("CARGO_BIN_EXE_polylight"))
            .args(["brdf", "eval"])
            .arg(scenes().join("blocker.toml"))
            .args(["--material", "white", "--pairs"])
            .arg(pairs)
            .arg("-o")
            .arg(&out)
            .output()
            .unwrap()
    };
    let o = run(&pairs);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let vals: Vec<Vec<f64>> = std::fs::read_to_string(&out)
        .unwrap()
        .lines()
        .map(|l| l.split_whitespace().map(|w| w.parse().unwrap()).collect())
        .collect();
    let lambert = 0.8 / std::f64::consts::PI;
    assert_eq!(vals, vec![vec![lambert; 3], vec![lambert; 3], vec![0.0; 3]]);
    std::fs::write(&pairs, "0 0 1 0 0 1\n0 0 1 x 0 1\n").unwrap();
    let o = run(&pairs);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("pairs.txt:2") && err.contains("`x`"), "{err}");
}
