//! `parse_mesh_bytes` on a `.obj` name: OBJ through tobj, plain or gzip-wrapped.
#![no_main]

use libfuzzer_sys::fuzz_target;
use std::path::Path;

mod common;

fuzz_target!(|data: &[u8]| {
    if let Ok(m) = polylight_io::mesh::parse_mesh_bytes(data, Path::new("fuzz.obj")) {
        common::check_mesh(&m);
    }
});
