//! The viewer's client messages: `parse_message`, `validate_lights`, `validate_camera`.
//! The checks on success are in `harness.rs`.
#![no_main]

use libfuzzer_sys::fuzz_target;

mod harness;

fuzz_target!(|data: &[u8]| {
    let _ = harness::view(data);
});
