//! `parse_merl_bytes`: MERL `.binary`, plain or gzip-wrapped.
#![no_main]

use libfuzzer_sys::fuzz_target;
use polylight_core::brdf::{Brdf, MerlLookup};
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    if let Ok(t) = polylight_io::merl::parse_merl_bytes(Path::new("fuzz.binary"), data, MerlLookup::Trilinear) {
        // A table that loads must evaluate without panicking (finite but
        // huge samples may legitimately interpolate to ±∞, so no value check).
        let _ = t.eval(glam::DVec3::Z, glam::DVec3::new(0.6, 0.0, 0.8));
    }
});
