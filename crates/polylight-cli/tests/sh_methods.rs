//! End-to-end: `polylight precompute` then `polylight render` with each SH
//! method on the committed blocker scene (a floor, a square blocker, a quad
//! light; no external data).
//!
//! * Each image is checked against an independent computation: the
//!   per-vertex Monte Carlo reference of the same scene (same image
//!   formation), and the unshadowed method must miss the shadow that the
//!   visibility methods resolve.
//! * A snapshot of each image's pixels (SHA-256 of the decoded RGBA `f32`
//!   bits, `tests/snapshots/blocker_sh.json`), rendered with
//!   `POLYLIGHT_PORTABLE=1` so that it does not depend on the CPU's FMA,
//!   catches any change of the output. After an intended change, rerun with
//!   `POLYLIGHT_BLESS=1` to rewrite it, and say why in the commit.

use polylight_io::image::read_exr;
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn scene() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes/blocker.toml")
}

fn polylight(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_polylight"))
        .env("POLYLIGHT_PORTABLE", "1")
        .args(args)
        .output()
        .expect("run polylight")
}

fn ok(o: &Output) {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// SHA-256 of the decoded pixels (RGB and alpha).
fn pixel_hash(exr: &Path) -> String {
    let img = read_exr(exr).unwrap();
    let mut h = Sha256::new();
    for (p, a) in img.pixels.iter().zip(&img.alpha) {
        for v in p {
            h.update(v.to_bits().to_le_bytes());
        }
        h.update(a.to_bits().to_le_bytes());
    }
    h.finalize().iter().map(|b| format!("{b:02x}")).collect()
}

/// RMSE of `a` against `b` over pixels covered in both, and `b`'s RMS.
fn rmse(a: &Path, b: &Path) -> (f64, f64) {
    let (a, b) = (read_exr(a).unwrap(), read_exr(b).unwrap());
    let (mut e, mut r, mut n) = (0.0, 0.0, 0usize);
    for i in 0..a.pixels.len() {
        if a.covered(i) && b.covered(i) {
            for c in 0..3 {
                e += (f64::from(a.pixels[i][c]) - f64::from(b.pixels[i][c])).powi(2);
                r += f64::from(b.pixels[i][c]).powi(2);
            }
            n += 3;
        }
    }
    ((e / n as f64).sqrt(), (r / n as f64).sqrt())
}

/// Relative RMSE of `bspvt` against the per-vertex MC reference at n = 4:
/// the SH truncation of a Lambertian floor at n = 4 is ≈ 2.6 % (the Lambert
/// convergence test in `polylight-core`) and the MC noise at 4096 spp
/// ≈ 0.5 %. The Wang baseline, whose n = 4 SH visibility blurs the shadow,
/// must land between `bspvt` and `unshadowed` (paper Fig. 2).
const BSPVT_TOLERANCE: f64 = 0.04;

/// Vertex shading (the per-vertex reference's image formation; `render`'s
/// default is pixel shading).
#[test]
fn sh_methods_render_the_blocker_scene_and_match_their_snapshot() {
    let dir = tempfile::tempdir().unwrap();
    let cache = dir.path().join("blocker.bspvt");
    ok(&polylight(&["precompute", s(&scene()), "--sh-orders", "4", "-q", "-o", s(&cache)]));
    let reference = dir.path().join("reference.exr");
    ok(&polylight(&["render", s(&scene()), "--per-vertex", "--spp", "4096", "-q", "-o", s(&reference)]));
    let mut hashes = serde_json::Map::new();
    let mut errors = Vec::new();
    for method in ["bspvt", "wang", "unshadowed"] {
        let out = dir.path().join(format!("{method}.exr"));
        let stats = dir.path().join(format!("{method}.json"));
        ok(&polylight(&[
            "render",
            s(&scene()),
            "--method",
            method,
            "--order",
            "4",
            "--shading",
            "vertex",
            "--cache",
            s(&cache),
            "--stats",
            s(&stats),
            "-o",
            s(&out),
        ]));
        let json: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&stats).unwrap()).unwrap();
        assert_eq!(json["method"], method);
        assert!(json["visible_vertices"].as_u64().unwrap() > 200);
        let (e, r) = rmse(&out, &reference);
        errors.push((method, e / r));
        hashes.insert(format!("{method}_n4"), pixel_hash(&out).into());
        // Any thread count gives the same bits.
        let one = dir.path().join(format!("{method}_1.exr"));
        ok(&polylight(&[
            "render",
            s(&scene()),
            "--method",
            method,
            "--order",
            "4",
            "--shading",
            "vertex",
            "--cache",
            s(&cache),
            "--threads",
            "1",
            "-o",
            s(&one),
        ]));
        assert_eq!(pixel_hash(&one), pixel_hash(&out), "{method}: 1 thread vs all");
    }
    let rel = |m: &str| errors.iter().find(|(x, _)| *x == m).unwrap().1;
    assert!(rel("bspvt") < BSPVT_TOLERANCE, "{errors:?}");
    assert!(rel("bspvt") < rel("wang") && rel("wang") < rel("unshadowed"), "{errors:?}");
    assert!(rel("unshadowed") > 2.0 * rel("bspvt"), "the shadow must matter: {errors:?}");
    let snapshot = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/snapshots/blocker_sh.json");
    let got = serde_json::Value::Object(hashes);
    if std::env::var_os("POLYLIGHT_BLESS").is_some() {
        std::fs::write(&snapshot, serde_json::to_string_pretty(&got).unwrap() + "\n").unwrap();
        eprintln!("blessed {}", snapshot.display());
    }
    let want: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&snapshot).unwrap()).unwrap();
    assert_eq!(got, want, "images changed; if intended, rerun with POLYLIGHT_BLESS=1 and say why in the commit");
}

/// Missing, stale and insufficient caches are refused with a message that
/// says what to run.
#[test]
fn sh_methods_refuse_missing_stale_and_insufficient_caches() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("x.exr");
    let missing = dir.path().join("none.bspvt");
    let o = polylight(&["render", s(&scene()), "--method", "bspvt", "--cache", s(&missing), "-o", s(&out)]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("polylight precompute"), "{err}");
    // Trees without SH visibility: wang needs --sh-orders.
    let cache = dir.path().join("c.bspvt");
    ok(&polylight(&["precompute", s(&scene()), "--resolution", "8", "-q", "-o", s(&cache)]));
    let o =
        polylight(&["render", s(&scene()), "--method", "wang", "--order", "4", "--cache", s(&cache), "-o", s(&out)]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("--sh-orders 4"), "{err}");
    ok(&polylight(&["render", s(&scene()), "--method", "bspvt", "--cache", s(&cache), "-q", "-o", s(&out)]));
    // The same cache for a moved blocker is stale.
    let moved = dir.path().join("moved.toml");
    let text = std::fs::read_to_string(scene()).unwrap().replace(
        "file = \"blocker_square.obj\"",
        &format!("file = \"{}\"\ntranslate = [0.1, 0.0, 0.0]", scene().with_file_name("blocker_square.obj").display()),
    );
    let text = text.replace(
        "file = \"blocker_floor.obj\"",
        &format!("file = \"{}\"", scene().with_file_name("blocker_floor.obj").display()),
    );
    std::fs::write(&moved, text).unwrap();
    let o = polylight(&["render", s(&moved), "--method", "bspvt", "--cache", s(&cache), "-o", s(&out)]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("stale") && err.contains("occluding geometry"), "{err}");
}
