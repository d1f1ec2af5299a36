//! `parse_scene_desc` + `check_scene_desc`: the scene TOML, validated without reading any file.
//! The checks on success are in `harness.rs`.
#![no_main]

use libfuzzer_sys::fuzz_target;

mod harness;

fuzz_target!(|data: &[u8]| {
    let _ = harness::scene(data);
});
