//! `SphericalPolygon::new` + `integrate_sh` (`polylight sh polygon`) on raw `f64` directions.
//! The checks on success are in `harness.rs`.
#![no_main]

use libfuzzer_sys::fuzz_target;

mod harness;

fuzz_target!(|data: &[u8]| {
    let _ = harness::polygon(data);
});
