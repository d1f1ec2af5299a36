//! End-to-end tests of `polylight compare` and `polylight figure` through the
//! built binary, on synthetic images whose metrics are known in closed form.

use polylight_core::render::film::Image;
use polylight_core::tonemap::ToneMap;
use polylight_io::image::{read_png_rgb8, write_exr, write_png};
use polylight_plot::figure::{label_height, text_width};
use std::path::Path;
use std::process::Command;

fn polylight(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_polylight")).args(args).output().expect("run polylight")
}

fn constant(w: usize, h: usize, v: f32) -> Image {
    let mut img = Image::new(w, h);
    img.pixels.fill([v; 3]);
    img.alpha.fill(1.0);
    img
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn compare_json_reports_closed_form_metrics_and_writes_a_heatmap() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b, h) = (dir.path().join("a.exr"), dir.path().join("b.exr"), dir.path().join("err.png"));
    // Reference 0.5; test 0.75 on one pixel of 16, one channel → RMSE = 0.25 √(1/48).
    let reference = constant(4, 4, 0.5);
    let mut test = reference.clone();
    test.pixels[5][2] = 0.75;
    write_exr(&a, &test).unwrap();
    write_exr(&b, &reference).unwrap();
    let out = polylight(&["compare", s(&a), s(&b), "--json", "--heatmap", s(&h)]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let j: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let rmse = j["linear"]["rmse"].as_f64().unwrap();
    assert!((rmse - 0.25 / 48f64.sqrt()).abs() < 1e-12, "{j}");
    assert_eq!(j["linear"]["max_error"].as_f64().unwrap(), 0.25);
    assert_eq!(j["linear"]["max_error_at"], serde_json::json!([1, 1]));
    assert_eq!(j["covered_pixels"].as_u64().unwrap(), 16);
    let psnr = j["linear"]["psnr_db"].as_f64().unwrap();
    assert!((psnr - 10.0 * (0.25 / (rmse * rmse)).log10()).abs() < 1e-9);
    let heat = read_png_rgb8(&h).unwrap();
    assert_eq!(heat.get(1, 1), [255; 3]);
    assert_eq!(heat.get(0, 0), [0; 3]);
    // The table form mentions every metric.
    let out = polylight(&["compare", s(&a), s(&b)]);
    let text = String::from_utf8_lossy(&out.stdout);
    for word in ["RMSE", "rel. RMSE", "max error", "PSNR", "tone-mapped"] {
        assert!(text.contains(word), "{text}");
    }
}

#[test]
fn compare_errors_name_the_problem() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a.exr"), dir.path().join("b.exr"));
    write_exr(&a, &constant(4, 4, 0.5)).unwrap();
    write_exr(&b, &constant(4, 3, 0.5)).unwrap();
    let out = polylight(&["compare", s(&a), s(&b)]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("4×4 vs 4×3"), "{err}");
    let missing = dir.path().join("nope.exr");
    let out = polylight(&["compare", s(&a), s(&missing)]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("nope.exr"));
}

#[test]
fn figure_composes_labelled_panels_with_a_crop() {
    let dir = tempfile::tempdir().unwrap();
    let (p1, p2, fig) = (dir.path().join("r.png"), dir.path().join("p.exr"), dir.path().join("fig.png"));
    write_png(&p1, &constant(30, 20, 0.2), &ToneMap::default()).unwrap();
    write_exr(&p2, &constant(30, 20, 0.8)).unwrap();
    let out = polylight(&[
        "figure",
        "--out",
        s(&fig),
        "--label",
        "Reference",
        s(&p1),
        "--label",
        "Proposed",
        s(&p2),
        "--crop",
        "2,3,5,4",
        "--zoom",
        "3",
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let img = read_png_rgb8(&fig).unwrap();
    // Default style: padding 8, text scale 2; cell width = max(30, width of the label "Reference").
    let (cell_w, label_h) = (text_width("Reference", 2).max(30), label_height(2));
    assert_eq!(img.width, 8 + 2 * (cell_w + 8));
    assert_eq!(img.height, 8 + label_h + 8 + 20 + 8 + 12 + 8);
    let v = ToneMap::default().apply_u8(0.8);
    assert_eq!(img.get(8 + cell_w + 8 + 20, 8 + label_h + 8 + 15), [v; 3]);
    // Errors: label count, bad crop, crop outside.
    let out = polylight(&["figure", "-o", s(&fig), "--label", "A", s(&p1), s(&p2)]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("one label per image"));
    let out = polylight(&["figure", "-o", s(&fig), s(&p1), "--crop", "1,2,3"]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("x,y,w,h"));
    let out = polylight(&["figure", "-o", s(&fig), s(&p1), "--crop", "25,0,10,4"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("does not fit"));
}
