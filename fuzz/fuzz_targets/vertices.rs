//! `polylight sh polygon --vertices TEXT`: the CLI's vertex-list parser,
//! then `SphericalPolygon::new` + `integrate_sh`. The checks on success are
//! in `harness.rs`.
#![no_main]

use libfuzzer_sys::fuzz_target;

mod harness;

fuzz_target!(|data: &[u8]| {
    let _ = harness::vertices(data);
});
