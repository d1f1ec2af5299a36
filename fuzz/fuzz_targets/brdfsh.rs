//! `brdf_cache::decode`: the BRDF SH cache payload alone (past the container's checksum).
//! The checks on success are in `harness.rs`.
#![no_main]

use libfuzzer_sys::fuzz_target;

mod harness;

fuzz_target!(|data: &[u8]| {
    let _ = harness::brdfsh(data);
});
