//! `PolygonLight::new` on raw `f64` vertices and radiance.
//! The checks on success are in `harness.rs`.
#![no_main]

use libfuzzer_sys::fuzz_target;

mod harness;

fuzz_target!(|data: &[u8]| {
    let _ = harness::light(data);
});
