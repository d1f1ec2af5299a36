//! `decode_exr`: OpenEXR input (any RGB(A) layer).
#![no_main]

use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    if let Ok(img) = polylight_io::image::decode_exr(data, Path::new("fuzz.exr")) {
        let n = img.width * img.height;
        assert!(n > 0 && img.pixels.len() == n && img.alpha.len() == n);
        assert!(img.alpha.iter().all(|a| (0.0..=1.0).contains(a)), "alpha outside [0, 1]");
    }
});
