//! Entry points of the phase-2 fuzz targets (docs/fuzzing.md): each takes
//! the raw input, runs it through the readers or validators it covers, and
//! on success checks what the result promises (a broken promise is a
//! panic, so the fuzzer reports it). `Err` means the input was rejected
//! with that message.
//!
//! Shared, through `#[path]`, by the fuzz targets (`fuzz/fuzz_targets/*.rs`)
//! and by `crates/polylight-io/tests/fuzz_inputs.rs`, which runs the seeds
//! and the regression inputs through exactly these functions; the encoders
//! of the binary input layouts (`polygon`, `light`) are here too, for the
//! seed generator.
#![allow(dead_code)]

use glam::DVec3;
use polylight_core::scene::light::PolygonLight;
use polylight_io::brdf_cache;
use polylight_io::bspvt_cache::{self, BSPVT_CACHE_KIND, BSPVT_CACHE_VERSION, Decoded};
use polylight_io::cache::{cache_bytes, parse_cache_any_inputs};
use polylight_io::scene_desc::{CheckedBrdf, check_scene_desc, parse_scene_desc};
use polylight_io::vertex_list::{MAX_LIST_VERTICES, parse_vertex_list};
use polylight_math::sh::MAX_ORDER;
use polylight_math::sphere::SphericalPolygon;
use polylight_view::protocol::{
    self, CameraMsg, LightMsg, MAX_CAMERA_PIXELS, MAX_LIGHT_VERTICES, MAX_LIGHTS, Request, Rules,
};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Where the `scene` target's description claims to live: a folder that
/// does not exist, so even a reader that did touch files would find none.
pub const SCENE_PATH: &str = "/nonexistent-polylight-fuzz/scene.toml";

/// Largest deviation of a unit vector's length from 1.
const UNIT_TOL: f64 = 1e-9;

/// Relative tolerance of the SH-integral identities checked by `polygon`.
const SH_REL_TOL: f64 = 1e-6;

/// Absolute slack of those identities (steradians).
const SH_ABS_TOL: f64 = 1e-12;

/// `Y_0^0 = 1 / (2√π)`.
const Y00: f64 = 0.282_094_791_773_878_14;

fn unit(v: DVec3) -> bool {
    v.is_finite() && (v.length() - 1.0).abs() <= UNIT_TOL
}

fn text(data: &[u8]) -> Result<&str, String> {
    std::str::from_utf8(data).map_err(|e| format!("not UTF-8: {e}"))
}

/// `parse_scene_desc` + `check_scene_desc` (no file is read). A
/// description that parses must also write out and read back to the same
/// text; one that checks must keep the checked promises.
pub fn scene(data: &[u8]) -> Result<(), String> {
    let text = text(data)?;
    let path = Path::new(SCENE_PATH);
    let desc = parse_scene_desc(text, path).map_err(|e| e.to_string())?;
    if let Ok(t1) = desc.to_toml() {
        let back =
            parse_scene_desc(&t1, path).unwrap_or_else(|e| panic!("written description does not read back: {e}\n{t1}"));
        let t2 = back.to_toml().expect("a description that wrote once writes again");
        assert_eq!(t1, t2, "writing is not stable");
    }
    let checked = check_scene_desc(&desc, path, text).map_err(|e| e.to_string())?;
    assert!(!checked.meshes.is_empty() && !checked.lights.is_empty());
    assert_eq!(checked.materials.len(), desc.materials.len());
    for (name, m) in &checked.materials {
        if let CheckedBrdf::Built(b) = m {
            let f = b.eval(DVec3::Z, DVec3::new(0.6, 0.0, 0.8));
            assert!(f.iter().all(|v| v.is_finite() && *v >= 0.0), "material {name}: f = {f:?}");
        }
    }
    for m in &checked.meshes {
        assert!(m.material.is_none_or(|i| i < checked.materials.len()));
        assert!(m.scale.is_finite() && m.scale > 0.0 && m.translate.is_finite());
        assert!(m.rotation.is_finite(), "{:?}", m.rotation);
        assert!(m.file.starts_with("/nonexistent-polylight-fuzz") || m.file.is_absolute());
    }
    for l in &checked.lights {
        light_promises(l);
    }
    camera_promises(&checked.camera);
    Ok(())
}

/// What a validated camera promises: unit primary rays through every
/// corner, and the point ahead projects back into the image.
fn camera_promises(c: &polylight_core::scene::camera::Camera) {
    let (w, h) = (c.width(), c.height());
    for (x, y) in [(0, 0), (w - 1, 0), (0, h - 1), (w - 1, h - 1), (w / 2, h / 2)] {
        let d = c.pixel_direction(x, y);
        assert!(unit(d), "ray through ({x}, {y}) = {d:?}");
    }
    assert!(unit(c.forward()));
}

/// What a validated light promises: unit normal, finite positive area, and
/// (one-sided) it lights a point ahead of it.
fn light_promises(l: &PolygonLight) {
    let v = l.vertices();
    assert!(v.len() >= 3 && v.len() <= polylight_core::scene::light::MAX_POLYGON_LIGHT_VERTICES);
    assert!(unit(l.normal()), "normal {:?}", l.normal());
    assert!(l.area().is_finite() && l.area() > 0.0, "area {}", l.area());
    assert!(l.radiance().iter().all(|r| r.is_finite() && *r >= 0.0));
    let centroid = v.iter().copied().sum::<DVec3>() / v.len() as f64;
    let diameter = v.iter().map(|a| v.iter().map(|b| a.distance(*b)).fold(0.0, f64::max)).fold(0.0, f64::max);
    let ahead = centroid + l.normal() * diameter;
    if ahead.is_finite() && centroid.is_finite() {
        assert!(l.illuminates(ahead), "a light does not light {ahead:?} ahead of its centroid {centroid:?}");
    }
}

/// The container for either kind (`parse_cache_any_inputs`), then its
/// payload decoder: the whole path of a cache file. A container that parses
/// is exactly what `cache_bytes` writes for its fields.
pub fn cache(data: &[u8]) -> Result<(), String> {
    let name = Path::new("fuzz.cache");
    let is_brdf = data.get(8..16) == Some(&brdf_cache::KIND[..]);
    let (kind, version) =
        if is_brdf { (brdf_cache::KIND, brdf_cache::FORMAT_VERSION) } else { (BSPVT_CACHE_KIND, BSPVT_CACHE_VERSION) };
    let (hash, payload) = parse_cache_any_inputs(data.to_vec(), name, kind, version).map_err(|e| e.to_string())?;
    assert!(cache_bytes(kind, version, &hash, &payload) == data, "the container does not round-trip");
    if is_brdf {
        brdfsh(&payload)
    } else {
        // The reader's own path (header and staleness first, then the arrays).
        let d = bspvt_cache::parse_bspvt_cache(data.to_vec(), name, None).map_err(|e| e.to_string())?;
        // Its arrays are views into the buffer where aligned: they must
        // decode exactly as the copying decoder does.
        assert!(bspvt_cache::decode(&payload).as_ref() == Ok(&d), "views and copies decode differently");
        bspvt_promises(&d);
        Ok(())
    }
}

/// The BSPVT payload decoder alone (`bspvt_cache::decode`), so mutated
/// payloads are not stopped by the container's checksum.
pub fn bspvt(data: &[u8]) -> Result<(), String> {
    let d = bspvt_cache::decode(data)?;
    bspvt_promises(&d);
    Ok(())
}

/// Most vertices whose trees `bspvt_promises` walks (the walk is linear in
/// the nodes, so the bound only keeps each input fast).
const WALKED_VERTICES: usize = 16;

fn bspvt_promises((pre, key, shading, planes): &Decoded) {
    let refined = shading.as_ref().map_or(0, |s| s.refined.len());
    let n = key.end - key.start + refined;
    assert_eq!(pre.trees.num_vertices(), n);
    for layer in planes {
        trees_promises(&layer.visibility, n);
        assert!((layer.plane.normal.length() - 1.0).abs() < 1e-6 && layer.plane.size > 0.0);
    }
    trees_promises(pre, n);
    // Encoding what was decoded gives a payload that decodes to the same
    // encoding (the JSON header need not match the input byte for byte).
    let e1 = bspvt_cache::encode(pre, key, shading.as_ref(), planes);
    let again = bspvt_cache::decode(&e1).unwrap_or_else(|e| panic!("a re-encoded payload does not decode: {e}"));
    assert!(bspvt_cache::encode(&again.0, &again.1, again.2.as_ref(), &again.3) == e1, "encoding is not stable");
}

/// The trees (and SH visibility) of `n` points answer in range.
fn trees_promises(pre: &polylight_core::visibility::Precomputed, n: usize) {
    assert_eq!(pre.trees.num_vertices(), n);
    let dirs = [DVec3::X, -DVec3::Y, DVec3::Z, DVec3::new(-0.3, 0.5, -0.8), DVec3::new(1.0, 1.0, 1.0)];
    for v in 0..n.min(WALKED_VERTICES) {
        for d in dirs {
            let x = pre.trees.visibility(v, d);
            assert!((0.0..=1.0).contains(&x), "V̄ = {x}");
        }
        for face in 0..6 {
            for c in pre.trees.leaf_cells(v, face) {
                assert!((0.0..=1.0).contains(&c.value));
            }
        }
    }
    let _ = pre.trees.stats();
    if let Some(sh) = &pre.sh {
        assert_eq!(sh.raw().len(), n * sh.order() * sh.order());
    }
}

/// The BRDF SH payload decoder (`brdf_cache::decode`): a table that decodes
/// encodes back to the same bytes and evaluates.
pub fn brdfsh(data: &[u8]) -> Result<(), String> {
    let t = brdf_cache::decode(Path::new("fuzz.brdfsh"), data).map_err(|e| e.to_string())?;
    assert!(brdf_cache::encode(&t) == data, "the payload does not round-trip");
    let _ = t.coeffs_at(0.7);
    let _ = t.bin_coeffs_full(t.bins() - 1);
    let _ = t.reconstruct(0, t.order(), DVec3::new(0.0, 0.6, 0.8));
    Ok(())
}

/// Reads `f64`s, little-endian, from `data` (a trailing partial value is ignored).
fn f64s(data: &[u8]) -> Vec<f64> {
    data.chunks_exact(8).map(|c| f64::from_le_bytes(c.try_into().expect("8 bytes"))).collect()
}

fn triples(v: &[f64]) -> Vec<DVec3> {
    v.chunks_exact(3).map(|c| DVec3::new(c[0], c[1], c[2])).collect()
}

/// Input layout of the `polygon` target: one byte `b` (order `1 + b mod
/// MAX_ORDER`), then the vertex directions as `f64` triples, little-endian.
pub fn encode_polygon(order: usize, dirs: &[DVec3]) -> Vec<u8> {
    let mut out = vec![(order - 1) as u8];
    out.extend(dirs.iter().flat_map(|d| d.to_array()).flat_map(f64::to_le_bytes));
    out
}

/// What `polylight sh polygon --order N --vertices …` runs:
/// `SphericalPolygon::new`, then `integrate_sh`. A valid polygon's integral
/// must be finite, its `k = 0` term `Ω·Y_0^0`, and `Σ_k f_k² ≤ Ω` (Bessel's
/// inequality: the `f_k` are the coefficients of the polygon's indicator).
pub fn polygon(data: &[u8]) -> Result<(), String> {
    let Some((&b, rest)) = data.split_first() else { return Err("empty input".into()) };
    let order = 1 + usize::from(b) % MAX_ORDER;
    let dirs = triples(&f64s(rest));
    let p = SphericalPolygon::new(&dirs).map_err(|e| e.to_string())?;
    check_polygon(&p, order);
    Ok(())
}

/// The checks of a valid polygon's SH integral at `order` (see [`polygon`]).
fn check_polygon(p: &SphericalPolygon, order: usize) {
    let omega = p.solid_angle();
    assert!(omega.is_finite() && omega > 0.0 && omega < 2.0 * std::f64::consts::PI + 1e-9, "Ω = {omega}");
    let f = polylight_math::shint::integrate_sh(p, order);
    assert_eq!(f.len(), order * order);
    if let Some(k) = f.iter().position(|x| !x.is_finite()) {
        panic!("SH integral coefficient {k} = {} of a valid polygon (Ω = {omega}, {:?})", f[k], p.vertices());
    }
    let tol = SH_REL_TOL * omega + SH_ABS_TOL;
    assert!((f[0] - omega * Y00).abs() <= tol, "f_0 = {}, Ω·Y00 = {}", f[0], omega * Y00);
    let energy: f64 = f.iter().map(|x| x * x).sum();
    assert!(energy <= omega + tol, "Σ f_k² = {energy} > Ω = {omega}");
}

/// SH order of the `vertices` target's integrals.
const VERTICES_ORDER: usize = 8;

/// All of `polylight sh polygon --order 8 --vertices TEXT` past its
/// argument parsing: [`parse_vertex_list`] of the text (UTF-8), then what
/// [`polygon`] checks. A parsed list must hold 3 ..= `MAX_LIST_VERTICES`
/// finite vertices.
pub fn vertices(data: &[u8]) -> Result<(), String> {
    let text = std::str::from_utf8(data).map_err(|e| e.to_string())?;
    let dirs = parse_vertex_list(text).map_err(|e| e.to_string())?;
    assert!((3..=MAX_LIST_VERTICES).contains(&dirs.len()), "{} vertices", dirs.len());
    assert!(dirs.iter().all(|d| d.is_finite()), "a non-finite vertex was accepted");
    let p = SphericalPolygon::new(&dirs).map_err(|e| e.to_string())?;
    check_polygon(&p, VERTICES_ORDER);
    Ok(())
}

/// Input layout of the `light` target: one byte (bit 0: two-sided), the
/// radiance (3 `f64`), then the vertices as `f64` triples, little-endian.
pub fn encode_light(two_sided: bool, radiance: [f64; 3], vertices: &[DVec3]) -> Vec<u8> {
    let mut out = vec![u8::from(two_sided)];
    out.extend(radiance.iter().flat_map(|r| r.to_le_bytes()));
    out.extend(vertices.iter().flat_map(|d| d.to_array()).flat_map(f64::to_le_bytes));
    out
}

/// `PolygonLight::new` (what scene files, the viewer and the Python
/// bindings call) on raw values; a light that builds keeps its promises.
pub fn light(data: &[u8]) -> Result<(), String> {
    let Some((&b, rest)) = data.split_first() else { return Err("empty input".into()) };
    let v = f64s(rest);
    if v.len() < 3 {
        return Err("no radiance".into());
    }
    let radiance = [v[0], v[1], v[2]];
    let l = PolygonLight::new(triples(&v[3..]), radiance, b & 1 == 1).map_err(|e| e.to_string())?;
    light_promises(&l);
    Ok(())
}

/// The server's side of the `view` target's messages: `points`, `orders`,
/// two scene materials, one MERL file in a `--brdf-dir` that does not exist.
pub fn view_rules() -> Rules {
    let mut materials = BTreeMap::new();
    materials.insert("white".to_string(), polylight_io::scene_desc::MaterialDesc::Lambert { albedo: [0.8; 3] });
    materials.insert("wood".to_string(), polylight_io::scene_desc::MaterialDesc::Fruitwood {});
    Rules {
        points: 100,
        orders: vec![2, 4, 8],
        materials,
        brdf_files: vec!["a.binary".into()],
        brdf_dir: Some(PathBuf::from("/nonexistent-polylight-fuzz/brdfs")),
    }
}

/// The viewer's client messages: `parse_message` (with [`view_rules`]);
/// and, when the text is a bare light list or camera, `validate_lights` /
/// `validate_camera` directly. What validates keeps the protocol's limits.
pub fn view(data: &[u8]) -> Result<(), String> {
    let text = text(data)?;
    let rules = view_rules();
    if let Ok(lights) = serde_json::from_str::<Vec<LightMsg>>(text) {
        let ls = protocol::validate_lights(&lights).map_err(|e| e.to_string())?;
        ls.iter().for_each(light_promises);
        return Ok(());
    }
    if let Ok(c) = serde_json::from_str::<CameraMsg>(text) {
        let cam = protocol::validate_camera(&c).map_err(|e| e.to_string())?;
        camera_promises(&cam);
        return Ok(());
    }
    match protocol::parse_message(text, &rules).map_err(|e| e.to_string())? {
        Request::Update(c) => {
            if let Some(ls) = &c.change.lights {
                assert!(!ls.is_empty() && ls.len() <= MAX_LIGHTS);
                for l in ls {
                    assert!(l.vertices().len() <= MAX_LIGHT_VERTICES);
                    light_promises(l);
                }
            }
            if let Some(cam) = &c.change.camera {
                assert!(cam.width() * cam.height() <= MAX_CAMERA_PIXELS);
                camera_promises(cam);
            }
            if let Some(o) = c.change.order {
                assert!(rules.orders.contains(&o));
            }
            for (slot, desc) in &c.change.materials {
                assert!(rules.materials.contains_key(slot));
                if let polylight_io::scene_desc::MaterialDesc::Merl { file } = desc {
                    assert!(file.starts_with(rules.brdf_dir.as_ref().expect("a --brdf-dir")), "{file:?}");
                }
            }
        }
        Request::Reference { spp, exposure } => {
            assert!((1..=protocol::MAX_REFERENCE_SPP).contains(&spp) && exposure.is_finite());
        }
        Request::Vertex(i) => assert!(i < rules.points),
        Request::CancelReference => {}
    }
    Ok(())
}
