//! # polylight-io
//!
//! File formats: scene description (TOML), meshes (PLY/OBJ), MERL BRDFs,
//! images (OpenEXR/PNG) and versioned cache files. Every reader reports the
//! file and the place of a problem; every writer is atomic (temp + rename).

#[cfg(target_endian = "big")]
compile_error!("polylight's cache files are little-endian and stored as in memory: little-endian hosts only");

pub mod atomic;
pub mod brdf_cache;
pub mod bspvt_cache;
pub mod cache;
pub mod image;
pub mod image_cache;
pub mod merl;
pub mod mesh;
pub mod scene_desc;
pub mod vertex_list;
