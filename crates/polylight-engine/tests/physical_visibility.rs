//! Visibility that stops at the light (`polylight_core::visibility::light_plane`)
//! through the engine: the committed Cornell box from its plain OBJ with the
//! default precomputation, its plane layer cached and reused, and bit-identical
//! frames of both visibility definitions where nothing lies behind a light.

use glam::DVec3;
use polylight_core::mesh::refine::{DEFAULT_EDGE_DIVISIONS, longest_edge};
use polylight_core::methods::ShMethod;
use polylight_core::progress::NoProgress;
use polylight_core::render::film::Image;
use polylight_core::render::reference::{ReferenceSettings, Visibility};
use polylight_core::scene::camera::Camera;
use polylight_core::scene::light::PolygonLight;
use polylight_core::visibility::PrecomputeSettings;
use polylight_engine::{Change, Method, Renderer, RendererOptions, VisibilityOutcome};
use std::path::{Path, PathBuf};

fn scene(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes").join(name)
}

fn options(dir: &Path) -> RendererOptions {
    RendererOptions { cache_dir: Some(dir.to_path_buf()), ..RendererOptions::default() }
}

fn settings() -> PrecomputeSettings {
    PrecomputeSettings { resolution: 8, sh_order: 4, ..PrecomputeSettings::default() }
}

fn visibility(v: Visibility, spp: u32) -> Change {
    Change { reference: Some(ReferenceSettings { spp, seed: 0, visibility: v }), ..Change::default() }
}

fn bits(img: &Image) -> Vec<u32> {
    img.pixels.iter().flatten().map(|v| v.to_bits()).collect()
}

/// Mean of the RGB sums over covered pixels.
fn mean(img: &Image) -> f64 {
    let covered: Vec<f64> = (0..img.pixels.len())
        .filter(|&i| img.covered(i))
        .map(|i| img.pixels[i].iter().map(|&c| f64::from(c)).sum())
        .collect();
    covered.iter().sum::<f64>() / covered.len() as f64
}

fn rel_rmse(test: &Image, reference: &Image) -> f64 {
    let (mut e, mut r) = (0.0, 0.0);
    for (a, b) in test.pixels.iter().zip(&reference.pixels) {
        for c in 0..3 {
            e += f64::from(a[c] - b[c]).powi(2);
            r += f64::from(b[c]).powi(2);
        }
    }
    (e / r).sqrt()
}

/// The test: on a scene whose lights have nothing behind them, the
/// physical definition (the default) and rays to infinity give the same
/// bits for every method, and no plane layer is made.
#[test]
fn where_nothing_lies_behind_the_lights_both_definitions_give_the_same_bits() {
    let dir = tempfile::tempdir().unwrap();
    let mut r = Renderer::open(&scene("blocker_two_lights.toml"), options(dir.path())).unwrap();
    r.ensure_visibility(&dir.path().join("b.bspvt"), &settings(), None, &NoProgress).unwrap();
    assert!(r.light_warnings().is_empty());
    assert_eq!(r.scene().shading().len(), r.geometry().positions().len(), "a finely meshed scene is not tessellated");
    for method in [Method::Sh(ShMethod::Bspvt), Method::Sh(ShMethod::Wang), Method::Reference] {
        let mut images = Vec::new();
        for v in [Visibility::ToLight, Visibility::ToInfinity] {
            r.apply(Change { method: Some(method), order: Some(4), ..visibility(v, 16) }).unwrap();
            images.push(bits(&r.render(&NoProgress).unwrap().image));
        }
        assert_eq!(images[0], images[1], "{method}");
        assert!(images[0].iter().any(|&b| b != 0));
    }
    assert!(r.loaded_plane_layers().is_empty());
}

fn cornell(dir: &Path, side: usize) -> Renderer {
    let mut r = Renderer::open(&scene("cornell.toml"), options(dir)).unwrap();
    let cam =
        Camera::look_at(DVec3::new(278.0, 273.0, -800.0), DVec3::new(278.0, 273.0, 0.0), DVec3::Y, 39.3, side, side)
            .unwrap();
    r.set_camera(cam);
    r
}

/// The Cornell box as a user's plain OBJ: the default precomputation
/// tessellates its walls and adds the plane layer of its light (the ceiling
/// lies behind it); bspvt then agrees with the physical reference, while
/// rays to infinity render it black. The layer is cached, kept for in-plane
/// moves and added to the cache for a new plane.
#[test]
fn the_cornell_box_renders_right_from_its_plain_obj_with_the_default_precomputation() {
    let dir = tempfile::tempdir().unwrap();
    let cache = dir.path().join("cornell.bspvt");
    let mut r = cornell(dir.path(), 48);
    let warnings = r.light_warnings();
    assert!(warnings.len() == 1 && warnings[0].contains("cornell.obj"), "{warnings:?}");
    let outcome = r.ensure_visibility(&cache, &settings(), None, &NoProgress).unwrap();
    assert!(matches!(outcome, VisibilityOutcome::Computed { .. }));
    assert!(r.scene().shading().len() > 100 * 60, "tessellated: {} points", r.scene().shading().len());
    // No edge longer than the scene's diagonal / 48 (the box is 556 × 548.8 × 559.2 mm).
    let diagonal = (556.0f64.powi(2) + 548.8f64.powi(2) + 559.2f64.powi(2)).sqrt();
    let shading = r.scene().shading();
    let longest = longest_edge(shading.positions(), shading.triangles());
    assert!(
        longest <= diagonal / DEFAULT_EDGE_DIVISIONS && longest > 0.5 * diagonal / DEFAULT_EDGE_DIVISIONS,
        "{longest}"
    );
    assert_eq!(r.loaded_plane_layers().len(), 1, "the light's plane layer is precomputed");

    r.apply(visibility(Visibility::ToLight, 256)).unwrap();
    r.apply(Change { method: Some(Method::Reference), ..Change::default() }).unwrap();
    let reference = r.render(&NoProgress).unwrap().image;
    r.apply(Change::sh(ShMethod::Bspvt, 8)).unwrap();
    let bspvt = r.render(&NoProgress).unwrap().image;
    let (m, want) = (mean(&bspvt), mean(&reference));
    assert!((m / want - 1.0).abs() < 0.03, "mean radiance {m} against the reference's {want}");
    let e = rel_rmse(&bspvt, &reference);
    assert!(e < 0.12, "relative RMSE {e}");
    r.apply(visibility(Visibility::ToInfinity, 256)).unwrap();
    let dark = mean(&r.render(&NoProgress).unwrap().image);
    assert!(dark < 0.01 * want, "to infinity the ceiling blocks the light: {dark} against {want}");
    r.apply(visibility(Visibility::ToLight, 256)).unwrap();

    // From the cache: the layer comes with it.
    let mut again = cornell(dir.path(), 48);
    assert_eq!(again.ensure_visibility(&cache, &settings(), None, &NoProgress).unwrap(), VisibilityOutcome::Cached);
    assert_eq!(again.loaded_plane_layers().len(), 1);
    again.apply(Change::sh(ShMethod::Bspvt, 8)).unwrap();
    assert_eq!(bits(&again.render(&NoProgress).unwrap().image), bits(&bspvt), "the cached layer renders alike");

    // A move within the plane keeps the layer; one below it makes a second,
    // which the cache file then holds.
    let light = again.scene().lights()[0].clone();
    let shifted = |d: DVec3| -> Vec<PolygonLight> {
        vec![PolygonLight::new(light.vertices().iter().map(|p| *p + d).collect(), light.radiance(), false).unwrap()]
    };
    let slide = shifted(DVec3::new(40.0, 0.0, -30.0));
    again.set_lights(slide).unwrap();
    again.render(&NoProgress).unwrap();
    assert_eq!(again.loaded_plane_layers().len(), 1, "an in-plane move keeps the layer");
    let lower = shifted(DVec3::new(0.0, -100.0, 0.0));
    again.set_lights(lower).unwrap();
    again.render(&NoProgress).unwrap();
    assert_eq!(again.loaded_plane_layers().len(), 2);
    let mut third = cornell(dir.path(), 48);
    third.load_visibility(&cache, None).unwrap();
    assert_eq!(third.loaded_plane_layers().len(), 2, "the new layer was added to the cache");
}

/// A valid cache without the lights' layers (made with rays to infinity)
/// gets them when `precompute` keeps it; `--refine`'s default budget leaves
/// room for the tessellation.
#[test]
fn a_kept_cache_gets_the_layers_it_lacks() {
    let dir = tempfile::tempdir().unwrap();
    let cache = dir.path().join("cornell.bspvt");
    let mut r = cornell(dir.path(), 16);
    r.apply(visibility(Visibility::ToInfinity, 16)).unwrap();
    r.ensure_visibility(&cache, &settings(), None, &NoProgress).unwrap();
    assert!(r.loaded_plane_layers().is_empty(), "rays to infinity need no layer");
    let mut again = cornell(dir.path(), 16);
    assert_eq!(again.ensure_visibility(&cache, &settings(), None, &NoProgress).unwrap(), VisibilityOutcome::Cached);
    assert_eq!(again.loaded_plane_layers().len(), 1, "the kept cache gets the light's layer");
    let mut third = cornell(dir.path(), 16);
    third.load_visibility(&cache, None).unwrap();
    assert_eq!(third.loaded_plane_layers().len(), 1, "and the file holds it");
    let n = third.geometry().positions().len();
    assert!(third.default_refine_budget() > third.scene().shading().len(), "{n} input points");
}
