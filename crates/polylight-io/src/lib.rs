//! # polylight-io
//!
//! File formats: scene description (TOML), meshes (PLY/OBJ), MERL BRDFs,
//! images (OpenEXR/PNG) and versioned cache files. Every reader reports the
//! file and the place of a problem; every writer is atomic (temp + rename).

pub mod atomic;
pub mod brdf_cache;
pub mod bspvt_cache;
pub mod cache;
pub mod figure;
pub mod image;
pub mod merl;
pub mod mesh;
pub mod plot;
pub mod scene_desc;
