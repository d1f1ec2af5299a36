//! End-to-end: `polylight paper` on the committed plane-and-blocker scene
//! (no external data): the per-vertex diagnostics, and the reference caches
//! reused when valid and recomputed when damaged.

use std::path::Path;
use std::process::Command;

fn paper(out: &Path) -> serde_json::Value {
    let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes/blocker.toml");
    let o = Command::new(env!("CARGO_BIN_EXE_polylight"))
        .arg("paper")
        .arg("--scene")
        .arg(scene)
        .args(["--orders", "4,8", "--spp", "16", "--frames", "1", "--resolution", "8", "--shading", "vertex"])
        .args(["--no-refine", "--threads", "2", "-q", "-o"])
        .arg(out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap()
}

/// The per-vertex errors of every (method, order), in run order.
fn vertex_errors(results: &serde_json::Value) -> Vec<(String, u64, [f64; 3])> {
    results["runs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| {
            let e = &r["vertex_errors"];
            let f = |k: &str| e[k].as_f64().unwrap_or_else(|| panic!("vertex_errors.{k} of {r}"));
            (
                r["method"].as_str().unwrap().to_string(),
                r["order"].as_u64().unwrap(),
                [f("rmse"), f("edge_noise"), f("bias")],
            )
        })
        .collect()
}

/// A cache file without what may differ between two makings of it: the
/// seconds it took (the 8 bytes at `seconds_at`) and the checksum.
fn sans_seconds(bytes: &[u8], seconds_at: usize) -> Vec<u8> {
    let mut b = bytes[..bytes.len() - polylight_io::cache::CHECKSUM_LEN].to_vec();
    b[seconds_at..seconds_at + 8].fill(0);
    b
}

/// Byte offsets of the seconds in the two caches (64-byte container header,
/// then `count, seconds` or `width, height, seconds`).
const VALUES_SECONDS_AT: usize = 64 + 8;
const IMAGE_SECONDS_AT: usize = 64 + 16;

#[test]
fn paper_reports_per_vertex_errors_and_rebuilds_damaged_reference_caches() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("p");
    let first = paper(&out);
    let errors = vertex_errors(&first);
    assert_eq!(errors.len(), 6, "three methods at two orders: {errors:?}");
    let get = |m: &str, n: u64| errors.iter().find(|e| e.0 == m && e.1 == n).unwrap().2;
    // Ignoring the blocker is far worse than either visibility, and the
    // trees at n = 8 beat SH visibility at n = 8 on this scene (its shadow
    // edge is sharp, which SH visibility rings around).
    for n in [4, 8] {
        assert!(get("bspvt", n)[0] < 0.5 * get("unshadowed", n)[0], "{errors:?}");
        assert!(get("wang", n)[0] < get("unshadowed", n)[0], "{errors:?}");
    }
    assert!(get("bspvt", 8)[0] < get("wang", 8)[0], "{errors:?}");
    for (_, _, [rmse, noise, bias]) in &errors {
        assert!(rmse.is_finite() && *rmse > 0.0 && noise.is_finite() && bias.abs() <= *rmse, "{errors:?}");
    }
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(report.contains("## Per-vertex errors"), "{report}");
    assert!(out.join("figure_vertex_error.png").exists());
    let values = out.join("reference_per_vertex_values.cache");
    let made = std::fs::read(&values).unwrap();

    // Valid caches are reused: the same numbers.
    assert_eq!(vertex_errors(&paper(&out)), errors);
    assert_eq!(std::fs::read(&values).unwrap(), made);

    // A truncated values cache and a bit-flipped image cache are rejected
    // and rebuilt: the same numbers, the same files but for the seconds.
    std::fs::write(&values, &made[..made.len() / 2]).unwrap();
    let image = out.join("reference_per_vertex.cache");
    let mut bytes = std::fs::read(&image).unwrap();
    let k = bytes.len() / 2;
    bytes[k] ^= 0x10;
    std::fs::write(&image, &bytes).unwrap();
    assert_eq!(vertex_errors(&paper(&out)), errors);
    let remade = std::fs::read(&values).unwrap();
    assert!(sans_seconds(&remade, VALUES_SECONDS_AT) == sans_seconds(&made, VALUES_SECONDS_AT), "values differ");
    bytes[k] ^= 0x10;
    let remade = std::fs::read(&image).unwrap();
    assert!(sans_seconds(&remade, IMAGE_SECONDS_AT) == sans_seconds(&bytes, IMAGE_SECONDS_AT), "image differs");
}
