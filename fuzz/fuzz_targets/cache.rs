//! A whole cache file: the container (`parse_cache_any_inputs`), then the BSPVT or BRDF SH payload decoder.
//! The checks on success are in `harness.rs`.
#![no_main]

use libfuzzer_sys::fuzz_target;

mod harness;

fuzz_target!(|data: &[u8]| {
    let _ = harness::cache(data);
});
