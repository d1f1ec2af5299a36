//! The live renderer on the committed blocker scene: what each change
//! invalidates, that undoing a change restores the frame bit for bit, the
//! caches, cancellation, and clear errors for missing data.

use glam::DVec3;
use polylight_core::methods::ShMethod;
use polylight_core::progress::{NoProgress, Progress};
use polylight_core::scene::camera::Camera;
use polylight_core::scene::light::PolygonLight;
use polylight_core::visibility::PrecomputeSettings;
use polylight_engine::{
    Change, EngineError, FrameKind, FrameStats, Invalidated, Method, PointSet, RenderSettings, Renderer,
    RendererOptions, VisibilityOutcome,
};
use polylight_io::scene_desc::MaterialDesc;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

fn scene() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes/blocker.toml")
}

fn settings() -> PrecomputeSettings {
    PrecomputeSettings { resolution: 8, sh_order: 4, ..PrecomputeSettings::default() }
}

fn options(dir: &Path) -> RendererOptions {
    RendererOptions { cache_dir: Some(dir.to_path_buf()), ..RendererOptions::default() }
}

/// A renderer with visibility, its caches in `dir`.
fn renderer(dir: &Path) -> Renderer {
    let mut r = Renderer::open(&scene(), options(dir)).unwrap();
    let outcome = r.ensure_visibility(&dir.join("b.bspvt"), &settings(), None, &NoProgress).unwrap();
    assert!(matches!(outcome, VisibilityOutcome::Computed { replaced: None, .. }), "{outcome:?}");
    r
}

fn bits(r: &Renderer) -> Vec<u32> {
    r.image().pixels.iter().flatten().map(|v| v.to_bits()).collect()
}

fn moved(lights: &[PolygonLight], dx: f64) -> Vec<PolygonLight> {
    lights
        .iter()
        .map(|l| {
            let v = l.vertices().iter().map(|p| *p + DVec3::new(dx, 0.0, 0.0)).collect();
            PolygonLight::new(v, l.radiance(), l.two_sided()).unwrap()
        })
        .collect()
}

#[test]
fn each_change_invalidates_what_it_must_and_no_more() {
    let dir = tempfile::tempdir().unwrap();
    let mut r = renderer(dir.path());
    let first = sh_frame(&mut r, ShMethod::Bspvt, 4).unwrap();
    assert_eq!(first.light_points, first.visible_points, "the first frame computes every visible point");
    assert!(first.primary_s > 0.0);
    let image = bits(&r);
    // Same state: no light step, no primary rays, same image.
    let again = sh_frame(&mut r, ShMethod::Bspvt, 4).unwrap();
    assert_eq!((again.light_points, again.primary_s), (0, 0.0));
    assert_eq!(bits(&r), image);
    // A light move recomputes every point; moving back restores the frame exactly.
    let original = r.scene().lights().to_vec();
    let inv = r.set_lights(moved(&original, 0.2)).unwrap();
    assert_eq!(inv, Invalidated { light_cache: true, view: true, ..Invalidated::default() });
    let m = sh_frame(&mut r, ShMethod::Bspvt, 4).unwrap();
    assert_eq!(m.light_points, m.visible_points);
    assert_ne!(bits(&r), image);
    r.set_lights(original.clone()).unwrap();
    sh_frame(&mut r, ShMethod::Bspvt, 4).unwrap();
    assert_eq!(bits(&r), image, "moving the light back returns the first frame");
    // Radiance only: no light step, and the radiance scales exactly.
    let brighter: Vec<PolygonLight> = original
        .iter()
        .map(|l| PolygonLight::new(l.vertices().to_vec(), l.radiance().map(|c| 2.0 * c), l.two_sided()).unwrap())
        .collect();
    let before: Vec<[f32; 3]> = r.radiance().unwrap().to_vec();
    let inv = r.set_lights(brighter).unwrap();
    assert_eq!(inv, Invalidated { view: true, ..Invalidated::default() }, "radiance only");
    let b = sh_frame(&mut r, ShMethod::Bspvt, 4).unwrap();
    assert_eq!(b.light_points, 0, "a colour change is a view step");
    for (x, y) in before.iter().zip(r.radiance().unwrap()) {
        assert_eq!(x.map(|c| 2.0 * c), *y);
    }
    r.set_lights(original).unwrap();
    // A material change re-projects its table and reruns only the view step.
    let inv = r.set_material("white", MaterialDesc::Lambert { albedo: [0.4; 3] }).unwrap();
    assert_eq!(inv, Invalidated { brdf_tables: true, ..Invalidated::default() });
    let mat = sh_frame(&mut r, ShMethod::Bspvt, 4).unwrap();
    assert_eq!(mat.light_points, 0);
    let notes = r.take_table_notes();
    assert!(notes.iter().any(|n| n.material == "white"), "{notes:?}");
    assert!(r.material_notes().iter().any(|n| n.starts_with("white") && n.contains("0.4")), "{:?}", r.material_notes());
    // A camera move traces new primary hits and computes only newly seen points.
    let cam = *r.scene().camera();
    let closer =
        Camera::look_at(DVec3::new(0.6, 1.6, 1.6), DVec3::ZERO, DVec3::Y, 45.0, cam.width(), cam.height()).unwrap();
    assert_eq!(r.set_camera(closer), Invalidated { primary_hits: true, ..Invalidated::default() });
    assert_eq!(r.set_camera(closer), Invalidated::default(), "the same camera changes nothing");
    let c = sh_frame(&mut r, ShMethod::Bspvt, 4).unwrap();
    assert!(c.primary_s > 0.0);
    assert!(c.light_points < c.visible_points, "{c:?}");
    // Another method recomputes.
    let w = sh_frame(&mut r, ShMethod::Wang, 4).unwrap();
    assert_eq!(w.light_points, w.visible_points);
    // Unknown material names are errors.
    assert!(matches!(r.set_material("nope", MaterialDesc::Fruitwood {}), Err(EngineError::NoSuchMaterial(_))));
}

#[test]
fn visibility_is_cached_keyed_and_never_computed_inside_a_frame() {
    let dir = tempfile::tempdir().unwrap();
    let mut plain = Renderer::open(&scene(), options(dir.path())).unwrap();
    let e = sh_frame(&mut plain, ShMethod::Bspvt, 4).unwrap_err();
    assert!(e.to_string().contains("polylight precompute"), "{e}");
    sh_frame(&mut plain, ShMethod::Unshadowed, 4).unwrap();
    let mut r = renderer(dir.path());
    let path = dir.path().join("b.bspvt");
    // Second time: from the cache.
    assert_eq!(r.ensure_visibility(&path, &settings(), None, &NoProgress).unwrap(), VisibilityOutcome::Cached);
    // Other settings: recomputed, saying why.
    let finer = PrecomputeSettings { resolution: 12, ..settings() };
    match r.ensure_visibility(&path, &finer, None, &NoProgress).unwrap() {
        VisibilityOutcome::Computed { replaced: Some(why), .. } => {
            assert!(why.contains("R=8") && why.contains("R=12"), "{why}");
        }
        other => panic!("{other:?}"),
    }
    // Wang beyond the stored SH order names the fix.
    let e = sh_frame(&mut r, ShMethod::Wang, 6).unwrap_err();
    assert!(e.to_string().contains("--sh-orders 6"), "{e}");
    // A range precomputation equals the matching part of the whole.
    let n = r.geometry().positions().len();
    let (whole, _) = r.precompute(&settings(), 0..n, &NoProgress).unwrap();
    let (part, key) = r.precompute(&settings(), 10..20, &NoProgress).unwrap();
    assert_eq!(key.range(), 10..20);
    for v in 0..10 {
        for f in 0..6 {
            assert_eq!(part.trees.leaf_cells(v, f).len(), whole.trees.leaf_cells(v + 10, f).len(), "vertex {v}");
        }
    }
}

/// Cancels after the first progress report.
struct CancelSoon(AtomicU64);

impl Progress for CancelSoon {
    fn inc(&self, n: u64) {
        self.0.fetch_add(n, Ordering::Relaxed);
    }
    fn cancelled(&self) -> bool {
        self.0.load(Ordering::Relaxed) > 0
    }
}

#[test]
fn precomputation_can_be_cancelled() {
    let r = Renderer::open(&scene(), RendererOptions::default()).unwrap();
    let n = r.geometry().positions().len();
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    let progress = CancelSoon(AtomicU64::new(0));
    let e = pool.install(|| r.precompute(&settings(), 0..n, &progress)).unwrap_err();
    assert!(e.to_string().contains("cancelled"), "{e}");
    assert!(progress.0.load(Ordering::Relaxed) < n as u64, "stopped early");
}

/// Refinement where the visibility changes: the per-vertex MC image (exact
/// vertex values, interpolated over the shading mesh) comes closer to a
/// converged per-pixel reference as the point budget grows, the refined
/// mesh round-trips through its cache, and frames render on it.
#[test]
fn refinement_lowers_the_interpolation_error_as_the_budget_grows() {
    use polylight_core::mesh::refine::RefineSettings;
    use polylight_core::metrics::compare;
    use polylight_core::render::film::{FilmSettings, PixelFilter};
    use polylight_core::render::reference::ReferenceSettings;
    use polylight_core::tonemap::ToneMap;
    use polylight_engine::{Change, Method, RenderSettings};
    let dir = tempfile::tempdir().unwrap();
    let film = FilmSettings { filter: PixelFilter::Box, samples: 16, seed: 0, edge_samples: 0 };
    let settings_of = |spp, per_vertex| RenderSettings {
        method: Method::Reference,
        film,
        reference: ReferenceSettings { spp, ..Default::default() },
        per_vertex,
        ..RenderSettings::default()
    };
    let opened = RendererOptions { settings: settings_of(4096, false), ..options(dir.path()) };
    let mut r = Renderer::open(&scene(), opened).unwrap();
    let reference = r.reference(&NoProgress).unwrap().image;
    r.apply(Change { reference: Some(settings_of(1024, true).reference), per_vertex: Some(true), ..Change::default() })
        .unwrap();
    let n = r.geometry().positions().len();
    let mut errors = Vec::new();
    for budget in [n, 2 * n, 4 * n] {
        let path = dir.path().join(format!("r{budget}.bspvt"));
        let refine = (budget > n).then(|| RefineSettings { threshold: 0.02, ..RefineSettings::with_budget(budget) });
        r.ensure_visibility(&path, &settings(), refine, &NoProgress).unwrap();
        let points = r.scene().shading().len();
        assert!(points <= budget.max(n) && (budget == n || points > n), "{points} points for budget {budget}");
        r.ensure_view().unwrap();
        let pv = r.reference(&NoProgress).unwrap();
        errors.push((points, compare(&pv.image, &reference, &ToneMap::default()).unwrap().linear.rmse));
        // The refined mesh comes back from its cache, with its trees.
        let mut again = Renderer::open(&scene(), options(dir.path())).unwrap();
        again.load_visibility(&path, None).unwrap();
        assert_eq!(again.scene().shading().as_ref(), r.scene().shading().as_ref());
        sh_frame(&mut again, ShMethod::Bspvt, 4).unwrap();
    }
    eprintln!("(points, per-vertex MC RMSE): {errors:?}");
    assert!(errors.windows(2).all(|w| w[1].1 < w[0].1), "{errors:?}");
}

/// A fork shares the precomputed data, renders the same frame bit for bit,
/// and its own light changes leave the original untouched.
#[test]
fn forks_render_alike_and_change_alone() {
    let dir = tempfile::tempdir().unwrap();
    let mut a = renderer(dir.path());
    sh_frame(&mut a, ShMethod::Bspvt, 4).unwrap();
    let image = bits(&a);
    let mut b = a.fork();
    assert!(std::sync::Arc::ptr_eq(a.visibility().unwrap(), b.visibility().unwrap()));
    let first = sh_frame(&mut b, ShMethod::Bspvt, 4).unwrap();
    assert_eq!(first.light_points, first.visible_points, "a fork starts with an empty light cache");
    assert_eq!(first.primary_s, 0.0, "a fork shares the primary hits of the current camera");
    assert_eq!(bits(&b), image);
    let original = b.scene().lights().to_vec();
    b.set_lights(moved(&original, 0.3)).unwrap();
    sh_frame(&mut b, ShMethod::Bspvt, 4).unwrap();
    assert_ne!(bits(&b), image);
    sh_frame(&mut a, ShMethod::Bspvt, 4).unwrap();
    assert_eq!(bits(&a), image, "the original is unchanged by its fork");
}

/// Pixel shading: a mode change is a view step (the light cache is kept);
/// on the blocker scene's Lambertian surfaces it matches vertex shading to
/// the interpolation of the normal (flat meshes: to f32 rounding), and its
/// frames are bit-identical for 1 and 2 threads.
#[test]
fn pixel_shading_is_a_view_step_and_deterministic() {
    use polylight_core::render::ShadingMode;
    let dir = tempfile::tempdir().unwrap();
    let mut r = renderer(dir.path());
    sh_frame(&mut r, ShMethod::Bspvt, 4).unwrap();
    let vertex = r.image();
    r.set_shading_mode(ShadingMode::Pixel);
    let p = sh_frame(&mut r, ShMethod::Bspvt, 4).unwrap();
    assert_eq!(p.light_points, 0, "switching to pixel shading reuses the light steps");
    let pixel = r.image();
    assert_eq!(pixel.alpha, vertex.alpha);
    let max = vertex.pixels.iter().flatten().fold(0.0f32, |m, v| m.max(*v));
    for (i, (a, b)) in pixel.pixels.iter().zip(&vertex.pixels).enumerate() {
        for c in 0..3 {
            // Flat Lambertian surfaces: both are the barycentric blend of
            // the same per-point values (pixel mode in f64, vertex mode
            // through f32 point radiance).
            assert!((a[c] - b[c]).abs() <= 1e-5 * max, "pixel {i}: {a:?} vs {b:?}");
        }
    }
    let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    let mut f = r.fork();
    let single = one.install(|| {
        sh_frame(&mut f, ShMethod::Bspvt, 4).unwrap();
        bits(&f)
    });
    assert_eq!(single, bits(&r));
}

/// A damaged cache — truncated, one bit flipped, or of another format
/// version — is refused with a reason naming the damage and recomputed, for
/// the visibility (`ensure_visibility`, as `paper` and `view` load it) and
/// for the BRDF tables (`ensure_brdf_tables`); the rewritten file is the
/// original byte for byte and loads again.
#[test]
fn damaged_caches_are_refused_and_recomputed() {
    use polylight_io::brdf_cache::CacheOutcome;
    use polylight_io::cache::HEADER_LEN;
    type Damage = fn(&mut Vec<u8>);
    let damages: [(&str, Damage, &str); 3] = [
        ("truncated", |b| b.truncate(b.len() - 100), "truncated"),
        ("bit-flipped", |b| b[HEADER_LEN + 200] ^= 0x10, "checksum"),
        ("version-bumped", |b| b[16] = b[16].wrapping_add(1), "format version"),
    ];
    let dir = tempfile::tempdir().unwrap();
    let mut r = renderer(dir.path());
    let path = dir.path().join("b.bspvt");
    let good = std::fs::read(&path).unwrap();
    for (what, damage, needle) in damages {
        let mut bad = good.clone();
        damage(&mut bad);
        std::fs::write(&path, &bad).unwrap();
        match r.ensure_visibility(&path, &settings(), None, &NoProgress).unwrap() {
            VisibilityOutcome::Computed { replaced: Some(why), .. } => {
                assert!(why.contains(needle) && why.contains("b.bspvt"), "{what}: {why}");
            }
            other => panic!("{what}: {other:?}"),
        }
        assert!(std::fs::read(&path).unwrap() == good, "{what}: the recomputed cache differs");
        assert_eq!(r.ensure_visibility(&path, &settings(), None, &NoProgress).unwrap(), VisibilityOutcome::Cached);
    }

    r.ensure_brdf_tables(4, &NoProgress).unwrap();
    let notes = r.take_table_notes();
    assert!(!notes.is_empty() && notes.iter().all(|n| n.outcome == CacheOutcome::Created), "{notes:?}");
    let files: Vec<(PathBuf, Vec<u8>)> =
        notes.iter().map(|n| (n.cache.clone(), std::fs::read(&n.cache).unwrap())).collect();
    for (what, damage, needle) in damages {
        for (f, bytes) in &files {
            let mut bad = bytes.clone();
            damage(&mut bad);
            std::fs::write(f, &bad).unwrap();
        }
        // A fresh renderer has no table loaded, so it reads the caches.
        let mut fresh = Renderer::open(&scene(), options(dir.path())).unwrap();
        fresh.ensure_brdf_tables(4, &NoProgress).unwrap();
        for n in fresh.take_table_notes() {
            match &n.outcome {
                CacheOutcome::Replaced(why) => assert!(why.contains(needle), "{what} {}: {why}", n.material),
                other => panic!("{what} {}: {other:?}", n.material),
            }
        }
        for (f, bytes) in &files {
            assert!(std::fs::read(f).unwrap() == *bytes, "{what}: {} differs after recomputing", f.display());
        }
        let mut again = Renderer::open(&scene(), options(dir.path())).unwrap();
        again.ensure_brdf_tables(4, &NoProgress).unwrap();
        assert!(again.take_table_notes().iter().all(|n| n.outcome == CacheOutcome::Hit));
    }
}

/// A cache large enough to be memory-mapped (`MIN_MAPPED_BYTES`) is used in
/// place — its trees and SH visibility views into the file — and renders
/// every method bit for bit as the trees it was written from.
#[test]
fn mapped_caches_render_like_the_trees_they_hold() {
    use polylight_io::cache::MIN_MAPPED_BYTES;
    let dir = tempfile::tempdir().unwrap();
    // The blocker scene with a 48 × 48-cell floor: 2,401 floor points, whose
    // SH visibility alone (order 16, 1 KiB a point) passes the bound.
    let cells = 48;
    let mut obj = String::from("# floor for mapped_caches_render_like_the_trees_they_hold\n");
    for i in 0..=cells {
        for j in 0..=cells {
            let (x, z) = (-1.0 + 2.0 * j as f64 / cells as f64, -1.0 + 2.0 * i as f64 / cells as f64);
            obj += &format!("v {x} 0 {z}\nvn 0 1 0\n");
        }
    }
    for i in 0..cells {
        for j in 0..cells {
            let a = i * (cells + 1) + j + 1;
            let (b, c, d) = (a + 1, a + cells + 2, a + cells + 1);
            obj += &format!("f {a}//{a} {d}//{d} {c}//{c}\nf {a}//{a} {c}//{c} {b}//{b}\n");
        }
    }
    std::fs::write(dir.path().join("fine_floor.obj"), obj).unwrap();
    let blocker = scene().parent().unwrap().join("blocker_square.obj");
    let text = std::fs::read_to_string(scene()).unwrap();
    let text = text
        .replace("\"blocker_floor.obj\"", "\"fine_floor.obj\"")
        .replace("\"blocker_square.obj\"", &format!("{:?}", blocker.to_str().unwrap()));
    let fine = dir.path().join("fine.toml");
    std::fs::write(&fine, text).unwrap();
    let big = PrecomputeSettings { resolution: 8, sh_order: 16, ..PrecomputeSettings::default() };
    let path = dir.path().join("big.bspvt");
    let mut made = Renderer::open(&fine, options(dir.path())).unwrap();
    made.ensure_visibility(&path, &big, None, &NoProgress).unwrap();
    let size = std::fs::metadata(&path).unwrap().len();
    assert!(size >= MIN_MAPPED_BYTES, "the cache is {size} bytes: too small to be mapped");
    assert!(!made.visibility().unwrap().trees.is_shared(), "computed trees are vectors");
    let mut loaded = Renderer::open(&fine, options(dir.path())).unwrap();
    assert_eq!(loaded.ensure_visibility(&path, &big, None, &NoProgress).unwrap(), VisibilityOutcome::Cached);
    let pre = loaded.visibility().unwrap();
    assert!(pre.trees.is_shared() && pre.sh.as_ref().unwrap().is_shared(), "the loaded cache is used in place");
    assert_eq!(**pre, **made.visibility().unwrap());
    for (method, order) in [(ShMethod::Bspvt, 8), (ShMethod::Wang, 4), (ShMethod::Bspvt, 16)] {
        sh_frame(&mut made, method, order).unwrap();
        sh_frame(&mut loaded, method, order).unwrap();
        assert!(bits(&made).iter().any(|&b| b != 0), "{method:?} n = {order}: a black frame");
        assert!(bits(&made) == bits(&loaded), "{method:?} n = {order}");
    }
}

/// Relative RMS difference of two images' linear RGB.
fn rel_difference(a: &polylight_core::render::film::Image, b: &polylight_core::render::film::Image) -> f64 {
    let (mut d, mut n) = (0.0f64, 0.0f64);
    for (x, y) in a.pixels.iter().flatten().zip(b.pixels.iter().flatten()) {
        d += (f64::from(*x) - f64::from(*y)).powi(2);
        n += f64::from(*y).powi(2);
    }
    (d / n).sqrt()
}

/// Pixel shading shades the samples a pixel has on one triangle once, at
/// their weighted centroid; sample shading shades each. With one sample
/// per pixel they are the same bit for bit. Where the radiance is linear in
/// the barycentrics (the blocker scene's flat Lambertian triangles) they
/// agree to rounding. On a glossy floor the difference is the centroid
/// rule's second-order term in the pixel footprint `h`, so doubling the
/// resolution cuts it towards fourfold (`h²`; measured 3.2× from 64×48 to
/// 128×96 and 3.3× on to 256×192 at this roughness): it must fall at least
/// `SECOND_ORDER_FALL`-fold, which a first-order error (2×) would not.
#[test]
fn pixel_shading_matches_sample_shading_to_second_order() {
    use polylight_core::render::ShadingMode;
    use polylight_core::render::film::{FilmSettings, PixelFilter};
    /// Least fall of the difference when the resolution doubles: between
    /// first order (2) and the measured 3.2.
    const SECOND_ORDER_FALL: f64 = 2.5;
    let dir = tempfile::tempdir().unwrap();
    let both = |r: &mut Renderer| {
        r.set_shading_mode(ShadingMode::Pixel);
        sh_frame(r, ShMethod::Bspvt, 8).unwrap();
        let p = r.image();
        r.set_shading_mode(ShadingMode::Sample);
        let s = sh_frame(r, ShMethod::Bspvt, 8).unwrap();
        assert_eq!(s.light_points, 0, "pixel → sample shading is a view step");
        (p, r.image())
    };
    let mut r = renderer(dir.path());
    r.set_film(FilmSettings::point()).unwrap();
    let (p, s) = both(&mut r);
    assert_eq!(p, s, "one sample per pixel: the same evaluations");

    r.set_film(FilmSettings { filter: PixelFilter::Box, samples: 16, seed: 0, edge_samples: 0 }).unwrap();
    let (p, s) = both(&mut r);
    assert_eq!(p.alpha, s.alpha);
    let d = rel_difference(&p, &s);
    assert!(d < 1e-6, "flat Lambertian triangles: {d:e}");

    r.set_material("white", MaterialDesc::Ggx { roughness: 0.15, specular: Some([0.9; 3]), eta: None, k: None })
        .unwrap();
    let camera = *r.scene().camera();
    let mut diffs = Vec::new();
    for scale in [1, 2] {
        let c = Camera::look_at(
            DVec3::new(0.0, 2.2, 2.4),
            DVec3::ZERO,
            DVec3::Y,
            45.0,
            camera.width() * scale,
            camera.height() * scale,
        )
        .unwrap();
        r.set_camera(c);
        let (p, s) = both(&mut r);
        diffs.push(rel_difference(&p, &s));
    }
    eprintln!("glossy floor, pixel vs sample shading, 64×48 and 128×96: {diffs:?}");
    assert!(diffs[0] > 0.0 && diffs[1] * SECOND_ORDER_FALL <= diffs[0], "{diffs:?}");
}

/// The typed change: an invalid one changes nothing; `render` covers the SH
/// methods and the reference; `radiance` is only there after vertex-shaded
/// frames; visibility is loaded for the methods that need it.
#[test]
fn changes_are_checked_whole_and_render_covers_every_method() {
    use polylight_core::render::ShadingMode;
    use polylight_core::render::reference::ReferenceSettings;
    let dir = tempfile::tempdir().unwrap();
    // Loading what a method needs, before any change: a missing cache names
    // the file and what to run, and leaves the renderer as it was.
    let mut fresh = Renderer::open(&scene(), options(dir.path())).unwrap();
    let wang = RenderSettings { method: Method::Sh(ShMethod::Wang), ..RenderSettings::default() };
    let e = fresh.load_visibility_for(&wang, None).unwrap_err();
    assert!(
        matches!(e, EngineError::LoadVisibility { .. }) && e.to_string().contains("rerun `polylight precompute"),
        "{e}"
    );
    let unshadowed = RenderSettings { method: Method::Sh(ShMethod::Unshadowed), ..RenderSettings::default() };
    fresh.load_visibility_for(&unshadowed, None).unwrap();
    assert!(fresh.visibility().is_none(), "unshadowed needs no visibility");

    let mut r = renderer(dir.path());
    let before = *r.settings();
    let lights = r.scene().lights().to_vec();
    // A change with one bad field changes nothing, not even its good fields.
    let bad = Change {
        lights: Some(moved(&lights, 0.3)),
        shading: Some(ShadingMode::Pixel),
        order: Some(0),
        ..Change::default()
    };
    assert!(matches!(r.apply(bad), Err(EngineError::RenderSettings(_))));
    let unknown = Change {
        lights: Some(moved(&lights, 0.3)),
        materials: [("nope".to_string(), MaterialDesc::Fruitwood {})].into(),
        ..Change::default()
    };
    assert!(matches!(r.apply(unknown), Err(EngineError::NoSuchMaterial(_))));
    assert_eq!(*r.settings(), before);
    assert!(r.scene().lights().iter().zip(&lights).all(|(a, b)| a.vertices() == b.vertices()));
    assert!(!r.has_frame());

    // render() of an SH method = frame() + image(); radiance only after a
    // vertex-shaded frame.
    r.apply(Change::sh(ShMethod::Bspvt, 4)).unwrap();
    let f = r.render(&NoProgress).unwrap();
    assert!(matches!(f.stats, FrameKind::Sh(s) if s.visible_points > 0));
    assert_eq!(f.image.pixels, r.image().pixels);
    assert!(r.has_frame() && r.radiance().is_some());
    let inv = r.apply(Change { shading: Some(ShadingMode::Pixel), ..Change::default() }).unwrap();
    assert_eq!(inv, Invalidated { view: true, ..Invalidated::default() }, "a shading change is a view step");
    let p = r.render(&NoProgress).unwrap();
    assert!(matches!(p.stats, FrameKind::Sh(s) if s.light_points == 0), "the light steps were kept");
    assert!(r.radiance().is_none(), "a pixel-shaded frame shades no points");
    r.frame().unwrap();

    // The reference through render() is reference(): per pixel, and per
    // vertex with the values at the points.
    let reference = ReferenceSettings { spp: 4, ..ReferenceSettings::default() };
    let change = Change { method: Some(Method::Reference), reference: Some(reference), ..Change::default() };
    assert!(r.apply(change).unwrap().light_cache, "another method: other light steps");
    assert!(matches!(r.frame(), Err(EngineError::NotIncremental)));
    let FrameKind::Reference { stats, .. } = r.render(&NoProgress).unwrap().stats else { panic!("a reference") };
    let direct = r.reference(&NoProgress).unwrap();
    assert_eq!((direct.stats, direct.point_values.is_none()), (stats, true));
    r.apply(Change { per_vertex: Some(true), ..Change::default() }).unwrap();
    let pv = r.render(&NoProgress).unwrap();
    let values = r.reference(&NoProgress).unwrap().point_values.unwrap();
    assert_eq!(values.mean.len(), r.scene().shading().len());
    assert!(values.mean.iter().any(|m| m.iter().any(|&c| c > 0.0)));
    assert_eq!(pv.image.pixels, r.reference(&NoProgress).unwrap().image.pixels, "bit-identical reruns");
    // Stages: the reference names its one stage and its total.
    #[derive(Default)]
    struct Stages(std::sync::Mutex<Vec<(String, u64)>>, AtomicU64);
    impl Progress for Stages {
        fn inc(&self, n: u64) {
            self.1.fetch_add(n, Ordering::Relaxed);
        }
        fn stage(&self, what: &str, total: u64) {
            self.0.lock().unwrap().push((what.to_string(), total));
        }
    }
    let stages = Stages::default();
    r.render(&stages).unwrap();
    let seen = stats.shaded_points;
    let got = stages.0.lock().unwrap().clone();
    assert_eq!(got.len(), 1, "{got:?}");
    assert_eq!(got[0].0, "shading points");
    assert_eq!(stages.1.load(Ordering::Relaxed), got[0].1, "the units add up to the stage's total");
    assert!(seen > 0);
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

/// [`PointSet::Frustum`] (the viewer's): no primary rays; every point the
/// rays see is shaded, with the bits of a frame of [`PointSet::Seen`]; and
/// after a light move and orbits every point of the frustum holds exactly
/// what a fresh renderer of that state gives it — nothing stale — while an
/// orbit computes the light step of newly included points only.
#[test]
fn frustum_frames_shade_every_point_that_may_show_without_primary_rays() {
    let dir = tempfile::tempdir().unwrap();
    let mut seen = renderer(dir.path());
    let open = |points: PointSet| {
        let mut r = Renderer::open(&scene(), RendererOptions { points, ..options(dir.path()) }).unwrap();
        r.load_visibility(&dir.path().join("b.bspvt"), None).unwrap();
        r
    };
    let mut frustum = open(PointSet::Frustum);
    // Above the blocker, then lower, then under its plane: there its upper
    // side faces away, after it was lit.
    let eyes = [DVec3::new(0.0, 0.9, 2.4), DVec3::new(0.3, 0.6, 2.4), DVec3::new(0.0, 0.3, 2.4)];
    let orbit = |k: usize| Camera::look_at(eyes[k], DVec3::new(0.0, 0.35, 0.0), DVec3::Y, 50.0, 96, 72).unwrap();
    let cam = orbit(0);
    seen.set_camera(cam);
    frustum.set_camera(cam);
    sh_frame(&mut seen, ShMethod::Bspvt, 4).unwrap();
    let b = sh_frame(&mut frustum, ShMethod::Bspvt, 4).unwrap();
    assert!(frustum.primary_hits().is_none(), "no primary rays in frustum mode");
    let set = |r: &Renderer| {
        let s = polylight_core::render::frustum_points(
            polylight_core::render::ShadingPoints::of(r.scene()),
            r.scene().shading().triangles(),
            r.scene().camera(),
        );
        let all: std::collections::BTreeSet<u32> = s.facing.iter().chain(&s.away).copied().collect();
        (s, all)
    };
    let (first_set, all) = set(&frustum);
    assert_eq!(b.visible_points, first_set.facing.len());
    let (ra, rb) = (seen.radiance().unwrap().to_vec(), frustum.radiance().unwrap().to_vec());
    let rays = seen.visible_points().unwrap().to_vec();
    let missing: Vec<u32> = rays.iter().filter(|v| !all.contains(v)).copied().collect();
    assert!(
        missing.is_empty(),
        "the frustum holds what the rays see: {} vs {}, missing {missing:?}",
        all.len(),
        rays.len()
    );
    for &v in &rays {
        assert_eq!(ra[v as usize], rb[v as usize], "point {v}");
    }
    // Move the light, then orbit twice: each frame shades the frustum and
    // computes the light step only of points it did not hold.
    let lights = moved(frustum.scene().lights(), 0.2);
    frustum.set_lights(lights.clone()).unwrap();
    let moved_frame = sh_frame(&mut frustum, ShMethod::Bspvt, 4).unwrap();
    assert_eq!(moved_frame.light_points, moved_frame.visible_points);
    for k in [1, 2] {
        frustum.set_camera(orbit(k));
        let f = sh_frame(&mut frustum, ShMethod::Bspvt, 4).unwrap();
        assert!(f.light_points < f.visible_points, "an orbit keeps the light steps it has");
        let mut fresh = open(PointSet::Seen);
        fresh.set_lights(lights.clone()).unwrap();
        fresh.set_camera(orbit(k));
        sh_frame(&mut fresh, ShMethod::Bspvt, 4).unwrap();
        let want = fresh.radiance().unwrap().to_vec();
        let got = frustum.radiance().unwrap().to_vec();
        let (set, _) = set(&frustum);
        assert_eq!(set.facing.len(), f.visible_points);
        assert!(k < 2 || !set.away.is_empty(), "the blocker faces away from the last eye");
        for &v in &set.away {
            assert_eq!(got[v as usize], [0.0; 3], "point {v} faces away");
        }
        for &v in fresh.visible_points().unwrap() {
            assert_eq!(got[v as usize], want[v as usize], "eye {k}: point {v}");
        }
        // Points the rays miss but the frustum holds: as a fresh frustum frame gives them.
        let mut fresh_f = open(PointSet::Frustum);
        fresh_f.set_lights(lights.clone()).unwrap();
        fresh_f.set_camera(orbit(k));
        sh_frame(&mut fresh_f, ShMethod::Bspvt, 4).unwrap();
        for &v in set.facing.iter().chain(&set.away) {
            assert_eq!(got[v as usize], fresh_f.radiance().unwrap()[v as usize], "eye {k}: point {v}");
        }
    }
    // The check's image needs the hits: traced on demand, the same image.
    frustum.ensure_view().unwrap();
    let mut fresh = open(PointSet::Seen);
    fresh.set_lights(lights).unwrap();
    fresh.set_camera(orbit(2));
    sh_frame(&mut fresh, ShMethod::Bspvt, 4).unwrap();
    assert_eq!(bits(&frustum), bits(&fresh));
}

/// Turning the BRDF window on is a view step (the light cache is kept); on
/// the blocker scene's Lambertian materials, whose order-n clamped cosine
/// never rings negative, the frames are the same bits either way.
#[test]
fn the_brdf_window_is_a_view_step_and_leaves_lambert_alone() {
    let dir = tempfile::tempdir().unwrap();
    let mut r = renderer(dir.path());
    assert!(!r.settings().brdf_window, "off by default");
    sh_frame(&mut r, ShMethod::Bspvt, 4).unwrap();
    let off = bits(&r);
    let done = r.apply(Change { brdf_window: Some(true), ..Change::default() }).unwrap();
    assert!(done.view && !done.light_cache, "{done:?}");
    let f = r.frame().unwrap();
    assert_eq!(f.light_points, 0);
    assert_eq!(bits(&r), off);
}

/// A whole frame of `method` with `rays` shadow rays, shaded as `shading` says.
fn ratio_frame(
    r: &mut Renderer,
    method: Method,
    rays: u32,
    shading: polylight_core::render::ShadingMode,
) -> (polylight_core::render::film::Image, FrameStats) {
    let change = Change { method: Some(method), shading: Some(shading), shadow_rays: Some(rays), ..Change::default() };
    r.load_visibility_for(&r.settings().changed_by(&change), None).unwrap();
    r.apply(change).unwrap();
    let f = r.render(&NoProgress).unwrap();
    let FrameKind::Sh(stats) = f.stats else { panic!("an SH frame") };
    (f.image, stats)
}

/// Rays of the high-count ratio frame, and the most relative RMSE it may
/// keep against the per-vertex reference of the same points (the same image
/// formation, so only the estimates differ): the ratio is consistent, so at
/// S = 1024 what is left is the n = 16 SH truncation of the unshadowed light
/// step on a Lambertian floor and the noise of both sides (1024 samples
/// each), measured 0.22 %.
const RATIO_RAYS_HIGH: u32 = 1024;
const RATIO_HIGH_TOLERANCE: f64 = 0.015;

/// The ratio method needs no precomputation and converges to the reference
/// as its rays grow; the hybrid casts rays only for the triangles across
/// shadow edges and lands nearer the per-pixel reference than the BSPVT it
/// starts from; both are bit-identical for any thread count.
#[test]
fn ratio_converges_with_its_rays_and_the_hybrid_rays_only_shadow_edges() {
    use polylight_core::render::ShadingMode::{Pixel, Vertex};
    use polylight_core::render::reference::ReferenceSettings;
    let dir = tempfile::tempdir().unwrap();
    let mut bare = Renderer::open(&scene(), options(dir.path())).unwrap();
    let mut reference = |per_vertex: bool| {
        let change = Change {
            method: Some(Method::Reference),
            order: Some(16),
            reference: Some(ReferenceSettings { spp: 1024, ..ReferenceSettings::default() }),
            per_vertex: Some(per_vertex),
            ..Change::default()
        };
        bare.apply(change).unwrap();
        bare.render(&NoProgress).unwrap().image
    };
    let (per_point, per_pixel) = (reference(true), reference(false));
    let (u, _) = ratio_frame(&mut bare, Method::Sh(ShMethod::Unshadowed), 1, Vertex);
    let (r4, s4) = ratio_frame(&mut bare, Method::Ratio, 4, Vertex);
    let (rh, _) = ratio_frame(&mut bare, Method::Ratio, RATIO_RAYS_HIGH, Vertex);
    assert!(bare.visibility().is_none(), "the ratio needs no visibility");
    assert!(s4.ratio.ray_evaluations == s4.ratio.evaluations && s4.ratio.shadow_rays > 0, "{:?}", s4.ratio);
    let (eu, e4, eh) = [&u, &r4, &rh].map(|i| rel_difference(i, &per_point)).into();
    eprintln!(
        "blocker, per point, rel. RMSE vs the per-vertex reference: unshadowed {eu:.4}, ratio S = 4 {e4:.4}, S = {RATIO_RAYS_HIGH} {eh:.4}"
    );
    assert!(eh < RATIO_HIGH_TOLERANCE && eh < e4 && e4 < eu, "{eu} {e4} {eh}");

    let mut r = renderer(dir.path());
    let (b, _) = ratio_frame(&mut r, Method::Sh(ShMethod::Bspvt), 1, Pixel);
    let (h, sh) = ratio_frame(&mut r, Method::Hybrid, 16, Pixel);
    let (eb, eh) = (rel_difference(&b, &per_pixel), rel_difference(&h, &per_pixel));
    let share = sh.ratio.ray_evaluations as f64 / sh.ratio.evaluations as f64;
    eprintln!("per pixel: bspvt {eb:.4}, hybrid S = 16 {eh:.4} ({:.1} % of evaluations cast rays)", 100.0 * share);
    assert!(share > 0.0 && share < 0.5, "{:?}", sh.ratio);
    assert!(eh < eb, "hybrid {eh} vs bspvt {eb}");

    for method in [Method::Ratio, Method::Hybrid] {
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            let dir = tempfile::tempdir().unwrap();
            let mut r = renderer(dir.path());
            pool.install(|| [Vertex, Pixel].map(|s| ratio_frame(&mut r, method, 4, s).0.pixels))
        };
        assert_eq!(run(1), run(2), "{method}");
    }
}
