//! The fuzzers' inputs inside the normal test suite (docs/fuzzing.md).
//!
//! * **Seed corpora.** [`seeds`] makes small valid files of every fuzzed
//!   format with our own writers (and, for EXR encodings ours does not
//!   write, the `exr` crate's). `seed_corpus_is_current` checks that each
//!   parses and that `fuzz/corpus/<target>/` holds exactly these bytes;
//!   `POLYLIGHT_WRITE_FUZZ_SEEDS=1 cargo test -p polylight-io --test
//!   fuzz_inputs` rewrites them.
//! * **Regressions.** Every crash, hang or out-of-memory input the fuzzers
//!   found is kept, minimised, in `crates/polylight-io/fuzz_regressions/
//!   <target>/`, and `fuzz_regressions_are_rejected_cleanly` runs each
//!   through the entry point of its target: it must return an error (an
//!   invalid input), or for files named `accepted-…` succeed with the
//!   target's checks passing (a valid input that was mishandled); never
//!   panic; and finish quickly.
//!
//! The phase-2 targets (scene, caches, polygons, lights, viewer messages)
//! have their entry points in `fuzz/fuzz_targets/harness.rs`, included
//! here, so the seeds and regressions run through exactly the code (and the
//! checks on success) the fuzzers run.

#[path = "../../../fuzz/fuzz_targets/harness.rs"]
mod harness;

use glam::DVec3;
use polylight_core::brdf::sh_projection::{BrdfShTable, ProjectionSettings};
use polylight_core::brdf::{Lambert, MERL_SAMPLES, MerlLookup, MerlTable};
use polylight_core::render::film::Image;
use polylight_core::visibility::light_plane::{LightPlane, PlaneLayer};
use polylight_io::image::{decode_exr, write_exr};
use polylight_io::merl::{merl_bytes, parse_merl_bytes};
use polylight_io::mesh::parse_mesh_bytes;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// The fuzz targets, each named as its directory under `fuzz/corpus/`.
const TARGETS: [&str; 12] =
    ["ply", "obj", "merl", "exr", "scene", "cache", "bspvt", "brdfsh", "polygon", "light", "view", "vertices"];

/// Time one regression input may take in the (optimised) test build: the
/// fuzzers flag an input as a hang at 10 s; every fixed one runs in
/// milliseconds, so 5 s only fails on a real regression.
const REGRESSION_TIME_LIMIT: Duration = Duration::from_secs(5);

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// Runs `data` through fuzz target `target`'s entry point; `Ok` if it parsed.
fn run_target(target: &str, data: &[u8]) -> Result<(), String> {
    let e = |e: &dyn std::fmt::Display| e.to_string();
    match target {
        "ply" => parse_mesh_bytes(data, Path::new("fuzz.ply")).map(drop).map_err(|x| e(&x)),
        "obj" => parse_mesh_bytes(data, Path::new("fuzz.obj")).map(drop).map_err(|x| e(&x)),
        "merl" => parse_merl_bytes(Path::new("fuzz.binary"), data, MerlLookup::Trilinear).map(drop).map_err(|x| e(&x)),
        "exr" => decode_exr(data, Path::new("fuzz.exr")).map(drop).map_err(|x| e(&x)),
        "scene" => harness::scene(data),
        "cache" => harness::cache(data),
        "bspvt" => harness::bspvt(data),
        "brdfsh" => harness::brdfsh(data),
        "polygon" => harness::polygon(data),
        "light" => harness::light(data),
        "view" => harness::view(data),
        "vertices" => harness::vertices(data),
        _ => panic!("unknown target {target}"),
    }
}

fn gzip(bytes: &[u8]) -> Vec<u8> {
    let mut enc = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::best());
    std::io::Write::write_all(&mut enc, bytes).unwrap();
    enc.finish().unwrap()
}

/// A small closed mesh: the unit cube's 8 corners and its 6 quads.
const CUBE_V: [[f32; 3]; 8] =
    [[0., 0., 0.], [1., 0., 0.], [1., 1., 0.], [0., 1., 0.], [0., 0., 1.], [1., 0., 1.], [1., 1., 1.], [0., 1., 1.]];
const CUBE_F: [[u32; 4]; 6] = [[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [2, 3, 7, 6], [1, 2, 6, 5], [3, 0, 4, 7]];

fn ply_ascii() -> Vec<u8> {
    let mut s = String::from(
        "ply\nformat ascii 1.0\ncomment polylight fuzz seed\nelement vertex 8\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\nelement face 6\nproperty list uchar int vertex_indices\nend_header\n",
    );
    for (i, v) in CUBE_V.iter().enumerate() {
        s += &format!("{} {} {} {}\n", v[0], v[1], v[2], 30 * i);
    }
    for f in CUBE_F {
        s += &format!("4 {} {} {} {}\n", f[0], f[1], f[2], f[3]);
    }
    s.into_bytes()
}

/// Binary PLY of the cube with normals, a `double` coordinate, triangles
/// and an extra skipped element.
fn ply_binary(be: bool) -> Vec<u8> {
    let fmt = if be { "binary_big_endian" } else { "binary_little_endian" };
    let mut out = format!(
        "ply\nformat {fmt} 1.0\nelement vertex 8\nproperty double x\nproperty float y\nproperty float z\nproperty float nx\nproperty float ny\nproperty float nz\nelement face 12\nproperty list uchar uint vertex_indices\nelement edge 1\nproperty int vertex1\nproperty short vertex2\nend_header\n"
    )
    .into_bytes();
    let f4 = |v: f32| if be { v.to_be_bytes() } else { v.to_le_bytes() };
    let u4 = |v: u32| if be { v.to_be_bytes() } else { v.to_le_bytes() };
    for v in CUBE_V {
        let x = f64::from(v[0]);
        out.extend(if be { x.to_be_bytes() } else { x.to_le_bytes() });
        out.extend(f4(v[1]));
        out.extend(f4(v[2]));
        for c in v {
            out.extend(f4(c - 0.5));
        }
    }
    for f in CUBE_F {
        for t in [[f[0], f[1], f[2]], [f[0], f[2], f[3]]] {
            out.push(3);
            for i in t {
                out.extend(u4(i));
            }
        }
    }
    out.extend(u4(0));
    out.extend(if be { 1i16.to_be_bytes() } else { 1i16.to_le_bytes() });
    out
}

fn obj() -> Vec<u8> {
    let mut s = String::from("# polylight fuzz seed\nmtllib cube.mtl\no cube\n");
    for v in CUBE_V {
        s += &format!("v {} {} {}\n", v[0], v[1], v[2]);
    }
    s += "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\n";
    s += "vn 0 0 -1\nvn 0 0 1\nvn 0 -1 0\nvn 0 1 0\nvn 1 0 0\nvn -1 0 0\n";
    s += "usemtl grey\ng bottom_top\n";
    for (k, f) in CUBE_F.iter().enumerate() {
        if k == 2 {
            s += "g sides\ns 1\n";
        }
        s += &format!("f {}/1/{n} {}/2/{n} {}/3/{n} {}/4/{n}\n", f[0] + 1, f[1] + 1, f[2] + 1, f[3] + 1, n = k + 1);
    }
    s.into_bytes()
}

fn obj_negative_indices() -> Vec<u8> {
    b"o tri\nv 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf -4 -3 -2\nf -3//  -1 -2\nl 1 2\n".to_vec()
}

/// A MERL table with every sample `c` (compresses to ≈ 34 KB).
fn merl_constant(c: f64) -> Vec<u8> {
    merl_bytes(&MerlTable::from_raw(vec![c; 3 * MERL_SAMPLES], MerlLookup::Nearest, "seed").unwrap())
}

fn test_image(w: usize, h: usize) -> Image {
    let mut img = Image::new(w, h);
    for i in 0..w * h {
        let s = (i as f32 + 0.5) / (w * h) as f32;
        img.pixels[i] = [s, 2.0 * s, 0.25];
        img.alpha[i] = [0.0, 0.5, 1.0][i % 3];
    }
    img
}

fn exr_ours(w: usize, h: usize) -> Vec<u8> {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("seed.exr");
    write_exr(&p, &test_image(w, h)).unwrap();
    std::fs::read(p).unwrap()
}

/// An RGB(A) EXR in another encoding, written by the `exr` crate.
fn exr_with(encoding: exr::prelude::Encoding, alpha: bool, f16: bool) -> Vec<u8> {
    use exr::prelude::*;
    let (w, h) = (9usize, 7usize);
    let mut buf = std::io::Cursor::new(Vec::new());
    let v = |p: Vec2<usize>| (p.x() as f32 / 8.0, p.y() as f32 / 6.0, 0.5f32, 1.0f32);
    if f16 {
        let layer = Layer::new(
            (w, h),
            LayerAttributes::named("seed"),
            encoding,
            SpecificChannels::rgb(|p: Vec2<usize>| {
                let (r, g, b, _) = v(p);
                (f16::from_f32(r), f16::from_f32(g), f16::from_f32(b))
            }),
        );
        Image::from_layer(layer).write().to_buffered(&mut buf).unwrap();
    } else if alpha {
        let layer = Layer::new((w, h), LayerAttributes::named("seed"), encoding, SpecificChannels::rgba(v));
        Image::from_layer(layer).write().to_buffered(&mut buf).unwrap();
    } else {
        let layer = Layer::new(
            (w, h),
            LayerAttributes::named("seed"),
            encoding,
            SpecificChannels::rgb(|p: Vec2<usize>| {
                let (r, g, b, _) = v(p);
                (r, g, b)
            }),
        );
        Image::from_layer(layer).write().to_buffered(&mut buf).unwrap();
    }
    buf.into_inner()
}

/// A scene with one Lambertian material, one mesh and one quad light.
const SCENE_SMALL: &str = r#"[camera]
eye = [0.0, 3.0, 0.5]
target = [0.0, 0.0, 0.0]
up = [0.0, 1.0, 0.0]
fov_y = 45.0
width = 8
height = 6

[materials.white]
type = "lambert"
albedo = [0.8, 0.8, 0.8]

[[meshes]]
file = "floor.ply"
material = "white"

[[lights]]
vertices = [[-1.0, 1.0, -1.0], [1.0, 1.0, -1.0], [1.0, 1.0, 1.0], [-1.0, 1.0, 1.0]]
radiance = [5.0, 5.0, 5.0]
"#;

/// Every material type (the MERL file does not exist: the scene target
/// reads no file), every mesh transform, a two-sided pentagon.
const SCENE_ALL: &str = r#"# polylight fuzz seed: every field
[camera]
eye = [0.6, 1.6, 1.6]
target = [0.0, 0.0, 0.0]
up = [0.0, 1.0, 0.0]
fov_y = 30.0
width = 16
height = 9

[materials.a]
type = "merl"
file = "brdfs/fruitwood-241.binary"
[materials.b]
type = "ggx"
roughness = 0.3
specular = [0.04, 0.04, 0.04]
[materials.c]
type = "ggx"
roughness = 0.2
eta = [0.2, 0.9, 1.1]
k = [3.9, 2.4, 2.2]
[materials.d]
type = "fruitwood"
[materials.e]
type = "ngan"
fit = "gold-metallic-paint"
[materials."with space"]
type = "lambert"
albedo = [0.0, 0.5, 1.0]

[[meshes]]
file = "dragon.ply.gz"
material = "a"
scale = 2.0
rotate_deg = [0.0, 90.0, -15.0]
translate = [0.0, -1.0, 0.25]

[[meshes]]
file = "/abs/floor.obj"
material = "with space"

[[lights]]
vertices = [[-1.0, 1.0, -1.0], [-1.0, 1.0, 0.0], [-1.0, 1.0, 1.0], [1.0, 1.0, 1.0], [1.0, 1.0, -1.0]]
radiance = [1.0, 2.0, 3.0]
two_sided = true

[[lights]]
vertices = [[0.0, 2.0, 0.0], [0.5, 2.5, 0.0], [0.0, 2.5, 0.5]]
radiance = [0.0, 0.0, 10.0]
"#;

/// `SCENE_ALL` as our writer (`SceneDesc::to_toml`) puts it.
fn scene_written() -> Vec<u8> {
    polylight_io::scene_desc::parse_scene_desc(SCENE_ALL, Path::new("s.toml")).unwrap().to_toml().unwrap().into_bytes()
}

/// Blocks a cone around +z+x (the trees get some structure).
struct Cone;
impl polylight_core::visibility::Occluder for Cone {
    fn occluded(&self, _o: DVec3, d: DVec3) -> bool {
        d.normalize().dot(DVec3::new(0.6, 0.0, 0.8)) > 0.9
    }
}

/// A small precomputation (3 points, or 4 with one refined point) with SH
/// visibility of `sh_order`, its key and, refined, its shading parts.
fn bspvt_sample(
    sh_order: usize,
    refined: bool,
) -> (
    polylight_core::visibility::Precomputed,
    polylight_io::bspvt_cache::VisibilityKey,
    Option<polylight_core::mesh::ShadingParts>,
) {
    use polylight_core::progress::NoProgress;
    use polylight_core::visibility::{PrecomputeSettings, VertexInput, precompute};
    let origins = [DVec3::ZERO, DVec3::X, DVec3::Y, DVec3::new(0.3, 0.3, 0.0)];
    let normals = [DVec3::Z, DVec3::new(0.0, 0.6, 0.8), DVec3::Z, DVec3::Z];
    let n = if refined { 4 } else { 3 };
    let settings = PrecomputeSettings { resolution: 4, sh_order, ..Default::default() };
    let input = VertexInput { origins: &origins[..n], normals: &normals[..n] };
    let pre = precompute(&Cone, input, &settings, &NoProgress).unwrap();
    let mut key = polylight_io::bspvt_cache::VisibilityKey::new(settings, [7; 32], &origins[..3], &normals[..3], 0..3);
    let parts = refined.then(|| {
        key.refine = Some(polylight_core::mesh::refine::RefineSettings::with_budget(1));
        key.versions[1] = polylight_core::mesh::refine::REFINE_VERSION;
        polylight_core::mesh::ShadingParts {
            positions: vec![origins[3]],
            normals: vec![normals[3]],
            materials: vec![0],
            extents: vec![0.1],
            refined: vec![polylight_core::mesh::RefinedPoint { triangle: 0, barycentric: [0.3, 0.3] }],
            triangles: vec![[0, 1, 3], [0, 3, 2], [3, 1, 2]],
            parents: vec![0, 0, 0],
            corners: vec![[[0.0, 0.0], [1.0, 0.0], [0.3, 0.3]]; 3],
        }
    });
    (pre, key, parts)
}

/// A plane layer for the refined samples (the trees of `pre` under a
/// downward light's plane; any valid trees exercise the decoder).
fn plane_layers(pre: &polylight_core::visibility::Precomputed, refined: bool) -> Vec<PlaneLayer> {
    let plane = LightPlane { normal: -DVec3::Y, offset: -1.5, size: 0.5, two_sided: false };
    if refined { vec![PlaneLayer { plane, visibility: pre.clone() }] } else { Vec::new() }
}

fn bspvt_payload(sh_order: usize, refined: bool) -> Vec<u8> {
    let (pre, key, parts) = bspvt_sample(sh_order, refined);
    polylight_io::bspvt_cache::encode(&pre, &key, parts.as_ref(), &plane_layers(&pre, refined))
}

fn bspvt_file(sh_order: usize, refined: bool) -> Vec<u8> {
    let (pre, key, parts) = bspvt_sample(sh_order, refined);
    polylight_io::bspvt_cache::bspvt_cache_bytes(&pre, &key, parts.as_ref(), &plane_layers(&pre, refined))
}

fn brdf_table(order: usize, bins: usize) -> BrdfShTable {
    let settings = ProjectionSettings { order, bins, n_theta: 4, n_phi: 4 };
    BrdfShTable::project(&Lambert { albedo: [0.2, 0.5, 0.8] }, settings, &polylight_core::progress::NoProgress).unwrap()
}

fn brdf_file(order: usize, bins: usize) -> Vec<u8> {
    use polylight_io::brdf_cache::{FORMAT_VERSION, KIND, encode};
    let hash = polylight_io::cache::InputHasher::new().bytes("seed", b"lambert").finish();
    polylight_io::cache::cache_bytes(KIND, FORMAT_VERSION, &hash, &encode(&brdf_table(order, bins)))
}

/// A regular `m`-gon of directions around `axis` at angle `radius` from it.
fn cap(axis: DVec3, radius: f64, m: usize) -> Vec<DVec3> {
    let (u, v) = axis.any_orthonormal_pair();
    (0..m)
        .map(|k| {
            let a = k as f64 / m as f64 * std::f64::consts::TAU;
            axis * radius.cos() + (u * a.cos() + v * a.sin()) * radius.sin()
        })
        .collect()
}

fn quad_light() -> Vec<DVec3> {
    vec![DVec3::new(-1.0, 1.0, -1.0), DVec3::new(-1.0, 1.0, 1.0), DVec3::new(1.0, 1.0, 1.0), DVec3::new(1.0, 1.0, -1.0)]
}

const VIEW_QUAD: &str =
    r#"{"vertices":[[-0.5,1.5,-0.5],[0.5,1.5,-0.5],[0.5,1.5,0.5],[-0.5,1.5,0.5]],"radiance":[4,4,4]}"#;

const VIEW_CAMERA: &str = r#"{"eye":[0.6,1.6,1.6],"target":[0,0,0],"up":[0,1,0],"fov_y":45,"width":64,"height":48}"#;

fn view_seeds() -> Vec<(&'static str, Vec<u8>)> {
    let s = |t: String| t.into_bytes();
    vec![
        ("update-lights.json", s(format!(r#"{{"type":"update","lights":[{VIEW_QUAD}],"method":"wang","order":8}}"#))),
        ("update-camera.json", s(format!(r#"{{"type":"update","camera":{VIEW_CAMERA}}}"#))),
        (
            "update-materials.json",
            s(r#"{"type":"update","materials":{"white":"merl:a.binary","wood":"scene:white"},"method":"bspvt"}"#
                .into()),
        ),
        ("reference.json", s(r#"{"type":"reference","spp":16,"exposure":-1.5}"#.into())),
        ("cancel.json", s(r#"{"type":"cancel_reference"}"#.into())),
        ("vertex.json", s(r#"{"type":"vertex","index":42}"#.into())),
        (
            "lights.json",
            s(format!(
                r#"[{VIEW_QUAD},{{"vertices":[[0,2,0],[0.5,2.5,0],[0,2.5,0.5]],"radiance":[0,0,1],"two_sided":true}}]"#
            )),
        ),
        ("camera.json", s(VIEW_CAMERA.into())),
    ]
}

/// Every seed: (target, file name, bytes). All are valid inputs.
fn seeds() -> Vec<(&'static str, &'static str, Vec<u8>)> {
    use exr::prelude::{Blocks, Compression, Encoding, LineOrder, Vec2};
    let tiled =
        |compression| Encoding { compression, blocks: Blocks::Tiles(Vec2(4, 4)), line_order: LineOrder::Increasing };
    let lines = |compression| Encoding { compression, blocks: Blocks::ScanLines, line_order: LineOrder::Increasing };
    let mut seeds = vec![
        ("ply", "cube-ascii.ply", ply_ascii()),
        ("ply", "cube-binary-le.ply", ply_binary(false)),
        ("ply", "cube-binary-be.ply", ply_binary(true)),
        ("ply", "cube-ascii.ply.gz", gzip(&ply_ascii())),
        ("ply", "cube-binary-le.ply.gz", gzip(&ply_binary(false))),
        ("obj", "cube.obj", obj()),
        ("obj", "negative-indices.obj", obj_negative_indices()),
        ("obj", "cube.obj.gz", gzip(&obj())),
        ("merl", "constant.binary.gz", gzip(&merl_constant(0.01))),
        ("exr", "ours-zip-rgba.exr", exr_ours(13, 11)),
        ("exr", "rgb-uncompressed.exr", exr_with(lines(Compression::Uncompressed), false, false)),
        ("exr", "rgba-rle.exr", exr_with(lines(Compression::RLE), true, false)),
        ("exr", "rgba-zip1.exr", exr_with(lines(Compression::ZIP1), true, false)),
        ("exr", "rgb-f16-piz.exr", exr_with(lines(Compression::PIZ), false, true)),
        ("exr", "rgb-f16-b44.exr", exr_with(lines(Compression::B44), false, true)),
        ("exr", "rgba-pxr24.exr", exr_with(lines(Compression::PXR24), true, false)),
        ("exr", "rgba-tiled-zip.exr", exr_with(tiled(Compression::ZIP16), true, false)),
    ];
    let mut more: Vec<(&'static str, &'static str, Vec<u8>)> = vec![
        ("scene", "small.toml", SCENE_SMALL.as_bytes().to_vec()),
        ("scene", "all-fields.toml", SCENE_ALL.as_bytes().to_vec()),
        ("scene", "all-fields-written.toml", scene_written()),
        ("cache", "bspvt-sh2.cache", bspvt_file(2, false)),
        ("cache", "bspvt-refined.cache", bspvt_file(0, true)),
        ("cache", "brdfsh-lambert-order3.cache", brdf_file(3, 2)),
        ("bspvt", "trees.bin", bspvt_payload(0, false)),
        ("bspvt", "trees-sh2.bin", bspvt_payload(2, false)),
        ("bspvt", "trees-refined-sh1.bin", bspvt_payload(1, true)),
        ("brdfsh", "lambert-order1.bin", polylight_io::brdf_cache::encode(&brdf_table(1, 1))),
        ("brdfsh", "lambert-order4.bin", polylight_io::brdf_cache::encode(&brdf_table(4, 3))),
        ("polygon", "octant-order4.bin", harness::encode_polygon(4, &[DVec3::X, DVec3::Y, DVec3::Z])),
        ("polygon", "cap-pentagon-order8.bin", harness::encode_polygon(8, &cap(DVec3::new(0.0, 0.6, 0.8), 0.4, 5))),
        (
            "polygon",
            "tiny-triangle-order3.bin",
            harness::encode_polygon(3, &cap(DVec3::new(1.0, -2.0, 0.5).normalize(), 1e-4, 3)),
        ),
        ("polygon", "wide-hexagon-order24.bin", harness::encode_polygon(24, &cap(-DVec3::Z, 1.4, 6))),
        ("light", "quad.bin", harness::encode_light(false, [5.0; 3], &quad_light())),
        ("light", "pentagon-two-sided.bin", {
            let mut p = quad_light();
            p.insert(1, DVec3::new(-1.0, 1.0, 0.0));
            harness::encode_light(true, [1.0, 2.0, 0.0], &p)
        }),
        ("light", "far-tilted-triangle.bin", {
            let t = [DVec3::new(1e3, 2e3, 0.0), DVec3::new(1e3 + 0.5, 2e3, 0.1), DVec3::new(1e3, 2e3 + 0.5, 0.3)];
            harness::encode_light(false, [0.5; 3], &t)
        }),
    ];
    more.extend(view_seeds().into_iter().map(|(n, b)| ("view", n, b)));
    seeds.extend(more);
    // `sh polygon --vertices` text, as a user writes it: Rust's shortest
    // round-trip decimals, or exponents and semicolons.
    let list = |dirs: &[DVec3], sep: &str, exp: bool| -> Vec<u8> {
        let num = |x: f64| if exp { format!("{x:e}") } else { format!("{x}") };
        let v: Vec<String> = dirs.iter().map(|d| format!("{},{},{}", num(d.x), num(d.y), num(d.z))).collect();
        v.join(sep).into_bytes()
    };
    seeds.extend([
        ("vertices", "octant.txt", list(&[DVec3::X, DVec3::Y, DVec3::Z], " ", false)),
        ("vertices", "cap-pentagon.txt", list(&cap(DVec3::new(0.0, 0.6, 0.8), 0.4, 5), " ", false)),
        ("vertices", "hexagon-exponents-semicolons.txt", list(&cap(-DVec3::Z, 1.4, 6), ";", true)),
    ]);
    seeds
}

#[test]
fn seed_corpus_is_current() {
    let write = std::env::var_os("POLYLIGHT_WRITE_FUZZ_SEEDS").is_some_and(|v| v == "1");
    let seeds = seeds();
    for (target, name, bytes) in &seeds {
        if let Err(e) = run_target(target, bytes) {
            panic!("seed {target}/{name} does not parse: {e}");
        }
        let path = repo().join("fuzz/corpus").join(target).join(name);
        if write {
            std::fs::create_dir_all(path.parent().unwrap()).unwrap();
            std::fs::write(&path, bytes).unwrap();
            continue;
        }
        let on_disk = std::fs::read(&path).unwrap_or_else(|e| {
            panic!("{}: {e}; run with POLYLIGHT_WRITE_FUZZ_SEEDS=1 to write the seeds", path.display())
        });
        assert!(
            on_disk == *bytes,
            "{} differs from its generator; rerun with POLYLIGHT_WRITE_FUZZ_SEEDS=1",
            path.display()
        );
    }
    // No stray seeds either (fuzzing writes new inputs elsewhere).
    for target in TARGETS {
        let dir = repo().join("fuzz/corpus").join(target);
        for entry in std::fs::read_dir(&dir).unwrap() {
            let name = entry.unwrap().file_name().to_string_lossy().into_owned();
            assert!(seeds.iter().any(|(t, n, _)| *t == target && *n == name), "stray seed {}/{name}", dir.display());
        }
    }
}

/// Regression inputs named so are valid, and were mishandled (a broken
/// check on success): they must be accepted and pass the target's checks.
/// All others must be rejected.
const ACCEPTED_PREFIX: &str = "accepted-";

/// Every regression input, as (target, file name, bytes).
fn regressions() -> Vec<(&'static str, String, Vec<u8>)> {
    let mut out = Vec::new();
    for target in TARGETS {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz_regressions").join(target);
        let Ok(entries) = std::fs::read_dir(&dir) else { continue };
        let mut files: Vec<PathBuf> = entries.map(|e| e.unwrap().path()).collect();
        files.sort();
        for f in files {
            let name = f.file_name().unwrap().to_string_lossy().into_owned();
            out.push((target, name, std::fs::read(&f).unwrap()));
        }
    }
    out
}

#[test]
fn fuzz_regressions_are_rejected_cleanly() {
    for (target, name, bytes) in regressions() {
        let t0 = Instant::now();
        let r = run_target(target, &bytes);
        let dt = t0.elapsed();
        eprintln!("{target}/{name}: {:?} in {dt:?}", r.as_ref().map_err(|e| e.as_str()));
        if name.starts_with(ACCEPTED_PREFIX) {
            assert!(r.is_ok(), "{target}/{name} must be accepted (and pass the target's checks)");
        } else {
            assert!(r.is_err(), "{target}/{name} parsed, but it is an invalid input");
        }
        assert!(dt < REGRESSION_TIME_LIMIT, "{target}/{name} took {dt:?}");
    }
}

/// The bytes of regression input `target/name`.
fn regression_bytes(target: &str, name: &str) -> Vec<u8> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz_regressions").join(target).join(name);
    std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The error for regression input `target/name`.
fn regression_error(target: &str, name: &str) -> String {
    run_target(target, &regression_bytes(target, name)).expect_err("a regression input must be rejected")
}

/// Fuzz finding (obj, 25 bytes): `f 1 1/-3 4` with one `vt` made tobj 4
/// resolve the texture index to `usize::MAX − 1` and overflow in `vt * 2`
/// (a panic with overflow checks on). `parse_obj` now checks every index
/// before tobj sees it.
#[test]
fn obj_relative_index_before_the_first_element() {
    let e = regression_error("obj", "tobj-relative-vt-before-first.obj");
    assert!(e.contains("line 3") && e.contains("texture coordinate -3"), "{e}");
}

/// Fuzz finding (exr, 401 bytes, out-of-memory): a PIZ scan-line layer
/// 4,194,313 pixels wide (29 M pixels, within `MAX_EXR_PIXELS`) whose one
/// chunk declared 536 MB of compressed data: the `exr` crate preallocated it
/// (capped only by its block size, 6 B × 32 lines × width = 805 MB) before
/// finding the file far shorter. `decode_exr` now refuses blocks over
/// `MAX_EXR_BLOCK_BYTES` from the header.
#[test]
fn exr_chunk_larger_than_the_block_limit() {
    let e = regression_error("exr", "oom-chunk-size-wide-piz-block.exr");
    assert!(e.contains("MAX_EXR_BLOCK_BYTES"), "{e}");
}

/// Fuzz finding (cache, 2,032 bytes: a valid BSPVT cache with one bit set
/// in the header's reserved field): the container ignored the field, so
/// files differing there read as the same cache (the `cache` target's
/// round-trip check). The reader now requires it to be 0. (Its version
/// field was later raised from 6 to 7, 8 and 9 with the format, so that this check,
/// not the version's, is what refuses it.)
#[test]
fn cache_reserved_field_must_be_zero() {
    let e = regression_error("cache", "reserved-field-not-zero.cache");
    assert!(e.contains("fuzz.cache") && e.contains("reserved header field is 0x20000000"), "{e}");
}

/// Fuzz finding (polygon, 145 bytes): a triangle listed twice (six
/// vertices) passed `SphericalPolygon::new` — every vertex is inside every
/// edge — and its SH integral, twice the triangle's, broke Bessel's
/// inequality `Σ f_k² ≤ Ω`. The winding about the vertex mean must now be 1.
#[test]
fn polygon_listed_twice() {
    let e = regression_error("polygon", "triangle-listed-twice.bin");
    assert!(e.contains("wind 2.000 times"), "{e}");
}

/// Fuzz finding (polygon, 97 bytes, minimised): four directions on one
/// great circle (`a, z, −x, z` after normalising, `z` twice): the fan's
/// solid angle came out as 2π (the circle bounds a hemisphere) and every
/// convexity test passed with zero margins. The vertex mean must now be
/// strictly inside every edge.
#[test]
fn polygon_on_a_great_circle() {
    let e = regression_error("polygon", "great-circle-spike.bin");
    assert!(e.contains("open hemisphere"), "{e}");
}

/// Fuzz finding (light, 97 bytes, minimised): a triangle with coordinates
/// ~7e124 was accepted with a zero normal (the Newell vector overflowed to
/// infinity, so the degeneracy test `area ≤ ε·d²` passed and the normal was
/// `v / ∞`). `PolygonLight::new` now works on the shape scaled to diameter
/// 1, where this one is degenerate (two corners 3e-122 apart).
#[test]
fn light_with_huge_coordinates() {
    let e = regression_error("light", "huge-coordinates-zero-normal.bin");
    assert!(e.contains("degenerate"), "{e}");
}

/// Fuzz finding (light, 137 bytes, a 15 s CI smoke run): a well-shaped quadrilateral 3·10⁻¹⁶¹ across, whose area
/// (≈ 10⁻³²²) underflowed to a subnormal; the harness's `area > 0` check
/// caught an area of 0 on another rounding. `PolygonLight::new` now refuses
/// an area below `MIN_LIGHT_AREA` (`LightError::TooSmall`).
#[test]
fn light_whose_area_underflows() {
    let e = regression_error("light", "tiny-area-underflows.bin");
    assert!(e.contains("too small") && e.contains("2.2250738585072014e-308"), "{e}");
}

/// Fuzz finding (polygon, 73 bytes): the octant `x, −z, y` given as
/// directions of lengths 1e74, 3e-162 and 1e74. The second's squared length
/// is subnormal, so `d / |d|` had length 1.02, and the integral broke
/// Bessel's inequality. `SphericalPolygon::new` now scales each direction
/// by its largest component before normalising: the input is accepted and
/// its integral passes the target's checks (`harness::polygon`).
#[test]
fn polygon_with_a_subnormal_length_vertex() {
    harness::polygon(&regression_bytes("polygon", "accepted-subnormal-length-vertex.bin")).unwrap();
}

/// Fuzz finding (polygon): `x, −z, −x, y` (up to rounding, from directions
/// of very different lengths): a lune, whose "edge" `x → −z → −x` is half a
/// great circle. Every earlier check passed (the vertex mean is inside
/// every edge and the winding is 1), but the fan gave Ω = π/2 instead of π.
/// The vertices must now be strictly inside the hemisphere of the summed
/// inward edge normals.
#[test]
fn polygon_lune_with_antipodal_corners() {
    let e = regression_error("polygon", "lune-with-antipodal-corners.bin");
    assert!(e.contains("open hemisphere"), "{e}");
}

/// Fuzz finding (polygon, long run; 73 bytes minimised): a triangle whose
/// other two vertices are within ~1e-10 of antipodal to the first. The fan's
/// solid angle is ill-conditioned there (Ω = 0.36 while the SH integral had
/// `Σ f_k² = 1.6`; the unminimised input had Ω > 2π). Vertices must now be
/// `MIN_HEMISPHERE_MARGIN` inside the hemisphere of the edge normals.
#[test]
fn polygon_with_nearly_antipodal_vertices() {
    let e = regression_error("polygon", "near-antipodal-triangle.bin");
    assert!(e.contains("open hemisphere"), "{e}");
}
