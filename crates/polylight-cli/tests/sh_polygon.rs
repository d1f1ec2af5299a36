//! End-to-end tests of `polylight sh polygon`, checked against an
//! independent computation (Lambert's formula and the octant's solid angle).

use std::process::Command;

fn polylight(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_polylight")).args(args).output().expect("run polylight")
}

#[test]
fn octant_coefficients_match_closed_forms() {
    let out = polylight(&["sh", "polygon", "--order", "2", "--vertices", "1,0,0 0,1,0 0,0,1"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: Vec<f64> = serde_json::from_slice(&out.stdout).expect("JSON array");
    assert_eq!(v.len(), 4);
    let pi = std::f64::consts::PI;
    // ∫ Y00 = Ω/√(4π) with Ω = π/2.
    assert!((v[0] - (pi / 2.0) / (4.0 * pi).sqrt()).abs() < 1e-14);
    // ∫ z over the octant = π/4 (Lambert: ½ · π/2 · 1); Y10 = √(3/4π) z, Y11 = −√(3/4π) x, Y1−1 = −√(3/4π) y.
    let c = (3.0 / (4.0 * pi)).sqrt();
    assert!((v[2] - c * pi / 4.0).abs() < 1e-14);
    assert!((v[3] + c * pi / 4.0).abs() < 1e-14);
    assert!((v[1] + c * pi / 4.0).abs() < 1e-14);
}

#[test]
fn vertices_are_normalised_by_the_tool() {
    let a = polylight(&["sh", "polygon", "--order", "3", "--vertices", "2,0,0 0,5,0 0,0,0.1"]);
    let b = polylight(&["sh", "polygon", "--order", "3", "--vertices", "1,0,0 0,1,0 0,0,1"]);
    assert!(a.status.success() && b.status.success());
    let (a, b): (Vec<f64>, Vec<f64>) =
        (serde_json::from_slice(&a.stdout).unwrap(), serde_json::from_slice(&b.stdout).unwrap());
    for (x, y) in a.iter().zip(&b) {
        assert!((x - y).abs() < 1e-15);
    }
}

#[test]
fn bad_input_gets_clear_errors() {
    for (args, needle) in [
        (vec!["--order", "3", "--vertices", "1,0,0 0,0,1 0,1,0"], "clockwise"),
        (vec!["--order", "3", "--vertices", "1,0,1 1,0.5,1 1,1,1"], "degenerate"),
        (vec!["--order", "3", "--vertices", "-1,-1,1 1,-1,1 0,-0.5,1 0,1,1"], "not convex"),
        (vec!["--order", "3", "--vertices", "1,0,0 0,1"], "three comma-separated"),
        (vec!["--order", "3", "--vertices", "1,0,0 0,x,0 0,0,1"], "not a number"),
        (vec!["--order", "0", "--vertices", "1,0,0 0,1,0 0,0,1"], "--order"),
        (vec!["--order", "40", "--vertices", "1,0,0 0,1,0 0,0,1"], "--order"),
        (vec!["--order", "3", "--vertices", "0,0,0 0,1,0 0,0,1"], "not a finite non-zero"),
    ] {
        let mut full = vec!["sh", "polygon"];
        full.extend(args.iter());
        let out = polylight(&full);
        assert!(!out.status.success(), "{args:?} should fail");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(needle), "{args:?}: expected `{needle}` in: {err}");
        assert!(!err.contains("panicked"), "{args:?} panicked: {err}");
    }
}
