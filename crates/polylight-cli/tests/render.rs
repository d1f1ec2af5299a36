//! End-to-end: `polylight render` on the tiny committed scene.

use std::path::Path;
use std::process::Command;

fn scene() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes/quad.toml")
}

fn render(out: &Path, extra: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_polylight"))
        .arg("render")
        .arg(scene())
        .args(["--method", "reference", "--spp", "4", "-q", "-o"])
        .arg(out)
        .args(extra)
        .output()
        .unwrap()
}

#[test]
fn render_writes_exr_png_and_stats_deterministically() {
    let dir = tempfile::tempdir().unwrap();
    let a = dir.path().join("a.exr");
    let stats = dir.path().join("a.json");
    let o = render(&a, &["--threads", "1", "--stats", stats.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(dir.path().join("a.png").exists());
    let json: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&stats).unwrap()).unwrap();
    assert_eq!(json["spp"], 4);
    assert!(json["shadow_rays"].as_u64().unwrap() > 0);
    let b = dir.path().join("b.exr");
    let o = render(&b, &["--threads", "2"]);
    assert!(o.status.success());
    assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
    let c = dir.path().join("c.exr");
    let o = render(&c, &["--per-vertex"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn render_reports_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_polylight"))
        .arg("render")
        .arg(scene())
        .args(["--spp", "5", "-o", "x.exr"])
        .output()
        .unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("perfect square"), "{err}");
    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, "[camera]\nfoo = 1\n").unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_polylight"))
        .args(["render", bad.to_str().unwrap(), "-o", "x.exr"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("bad.toml:2:"), "{err}");
}

/// `--timed-frames` and the frame timings of `--stats` (SH methods): one
/// entry per timed frame, and the frame's CPU time within the process's.
#[test]
fn sh_render_stats_time_the_frame_and_extra_frames() {
    let dir = tempfile::tempdir().unwrap();
    let stats = dir.path().join("u.json");
    let started = std::time::Instant::now();
    let o = Command::new(env!("CARGO_BIN_EXE_polylight"))
        .arg("render")
        .arg(scene())
        .args(["--method", "unshadowed", "--order", "4", "--threads", "1", "--timed-frames", "2", "-q", "-o"])
        .arg(dir.path().join("u.exr"))
        .arg("--stats")
        .arg(&stats)
        .output()
        .unwrap();
    let wall = started.elapsed().as_secs_f64();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let json: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&stats).unwrap()).unwrap();
    let f = |k: &str| json[k].as_f64().unwrap();
    assert!(f("primary_seconds") > 0.0);
    // The frame is timed around its parts, inside the process's run.
    let parts = f("light_step_seconds") + f("view_step_seconds") + f("gather_seconds");
    assert!(parts <= f("frame_seconds") && f("frame_seconds") < wall, "{parts} ≤ {} < {wall}", f("frame_seconds"));
    assert!(f("frame_seconds") + f("primary_seconds") < wall);
    assert!(f("frame_cpu_seconds") <= f("cpu_seconds"));
    let timed: Vec<f64> = json["timed_frame_seconds"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
    assert_eq!(timed.len(), 2);
    assert!(timed.iter().all(|&t| t > 0.0) && timed.iter().sum::<f64>() + f("frame_seconds") < wall, "{timed:?}");
    assert_eq!(json["timed_frame_cpu_seconds"].as_array().unwrap().len(), 2);
}
