//! End-to-end: `polylight precompute` by shards and `--merge` give the same
//! bytes as one run; mismatched parts are refused; refinement adds vertices.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn scene() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes/blocker.toml")
}

fn polylight(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_polylight")).args(args).output().expect("run polylight")
}

fn ok(o: &Output) -> String {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn shards_merge_to_the_bytes_of_one_run() {
    let dir = tempfile::tempdir().unwrap();
    let sc = scene();
    let whole = dir.path().join("whole.bspvt");
    let common = ["--resolution", "8", "--sh-orders", "4", "-q"];
    let mut args = vec!["precompute", s(&sc)];
    args.extend(common);
    args.extend(["-o", s(&whole)]);
    ok(&polylight(&args));
    let parts: Vec<PathBuf> = (0..2).map(|k| dir.path().join(format!("part{k}.bspvt"))).collect();
    for (k, p) in parts.iter().enumerate() {
        let shard = format!("{k}/2");
        let mut args = vec!["precompute", s(&sc), "--shard", &shard];
        args.extend(common);
        args.extend(["-o", s(p)]);
        let out = ok(&polylight(&args));
        assert!(out.contains(&format!("shard {k}/2")), "{out}");
    }
    let merged = dir.path().join("merged.bspvt");
    ok(&polylight(&["precompute", "--merge", s(&parts[1]), s(&parts[0]), "-o", s(&merged)]));
    assert_eq!(std::fs::read(&merged).unwrap(), std::fs::read(&whole).unwrap());
    // A missing part; a part of other settings.
    let o = polylight(&["precompute", "--merge", s(&parts[1]), "-o", s(&merged)]);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("in no part"));
    let other = dir.path().join("other.bspvt");
    ok(&polylight(&["precompute", s(&scene()), "--shard", "0/2", "--resolution", "12", "-q", "-o", s(&other)]));
    let o = polylight(&["precompute", "--merge", s(&other), s(&parts[1]), "-o", s(&merged)]);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("precomputed with"));
    let o = polylight(&["precompute", s(&scene()), "--shard", "2/2", "-o", s(&merged)]);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("K/N"));
}

#[test]
fn refinement_adds_vertices_and_render_uses_them() {
    let dir = tempfile::tempdir().unwrap();
    let cache = dir.path().join("r.bspvt");
    let out = ok(&polylight(&[
        "precompute",
        s(&scene()),
        "--resolution",
        "8",
        "--refine",
        "--max-vertices",
        "600",
        "-q",
        "-o",
        s(&cache),
    ]));
    assert!(out.contains("shading mesh: 298 → 600 vertices (refined where D > 0.06 sr"), "{out}");
    let stats = dir.path().join("s.json");
    ok(&polylight(&[
        "render",
        s(&scene()),
        "--method",
        "bspvt",
        "--cache",
        s(&cache),
        "--stats",
        s(&stats),
        "-q",
        "-o",
        s(&dir.path().join("x.exr")),
    ]));
    let json: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&stats).unwrap()).unwrap();
    let (n, points, seen) = (
        json["vertices"].as_u64().unwrap(),
        json["shading_points"].as_u64().unwrap(),
        json["visible_vertices"].as_u64().unwrap(),
    );
    assert!(n == 298 && points > 298 && points <= 600 && seen > 273 && seen <= points, "{json}");
    assert!(json["cpu_seconds"].as_f64().unwrap() > 0.0, "{json}");
    // The per-vertex reference shades the same refined points.
    ok(&polylight(&[
        "render",
        s(&scene()),
        "--per-vertex",
        "--spp",
        "16",
        "--cache",
        s(&cache),
        "--stats",
        s(&stats),
        "-q",
        "-o",
        s(&dir.path().join("r.exr")),
    ]));
    let json: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&stats).unwrap()).unwrap();
    assert_eq!(json["shading_points"].as_u64(), Some(points), "{json}");
}

/// `--refine-steps K` is recorded in the cache key: parts made with other
/// steps do not merge (the message names both), and values outside
/// 0 ..= 8 are refused by the parser.
#[test]
fn refine_steps_are_part_of_the_key() {
    let dir = tempfile::tempdir().unwrap();
    let sc = scene();
    let part = |k: &str, steps: &str| {
        let p = dir.path().join(format!("p{}_{steps}.bspvt", &k[..1]));
        let args =
            ["precompute", s(&sc), "--shard", k, "--resolution", "8", "--refine-steps", steps, "-q", "-o", s(&p)];
        ok(&polylight(&args));
        p
    };
    let (a, b) = (part("0/2", "0"), part("1/2", "2"));
    let merged = dir.path().join("m.bspvt");
    let o = polylight(&["precompute", "--merge", s(&a), s(&b), "-o", s(&merged)]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("refine_steps=0") && err.contains("refine_steps=2"), "{err}");
    let o = polylight(&["precompute", s(&sc), "--refine-steps", "9", "-o", s(&merged)]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("--refine-steps") && err.contains("0..=8"), "{err}");
}
