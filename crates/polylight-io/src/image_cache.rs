//! Cached images (e.g. a Monte Carlo reference that took minutes), in the
//! versioned, hash-keyed container of [`crate::cache`]. The caller's input
//! hash covers everything the image depends on; the payload records how
//! long it took to make.
//!
//! Payload (little-endian, version [`IMAGE_CACHE_VERSION`]): `width u64,
//! height u64, seconds f64`, then `width·height` RGB `f32` triples, then
//! `width·height` alpha `f32` values.
//!
//! Per-vertex reference values ([`write_vertex_values_cache`]) have their
//! own kind ([`VERTEX_VALUES_CACHE_KIND`], version
//! [`VERTEX_VALUES_CACHE_VERSION`]): `count u64, seconds f64`, then `count`
//! RGB `f64` means, then `count` RGB `f64` variances of the mean.

use crate::cache::{CacheError, read_cache, write_cache};
use polylight_core::render::film::Image;
use std::path::{Path, PathBuf};

/// Cache kind tag.
pub const IMAGE_CACHE_KIND: &[u8; 8] = b"IMAGE\0\0\0";

/// Payload format version (3: the container's XXH3-128 checksum, `crate::cache`).
pub const IMAGE_CACHE_VERSION: u32 = 3;

/// Largest image side accepted from a cache file.
pub const MAX_CACHED_SIDE: usize = 1 << 16;

/// Why an image cache cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ImageCacheError {
    /// Container-level problem (missing, stale, wrong version, corrupted).
    #[error(transparent)]
    Cache(#[from] CacheError),
    /// The payload does not decode.
    #[error("{path}: malformed image cache: {reason}")]
    Malformed {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
}

/// Writes `image` and the seconds it took, keyed by `input_hash`.
///
/// # Errors
/// If the file cannot be written.
pub fn write_image_cache(path: &Path, input_hash: &[u8; 32], image: &Image, seconds: f64) -> Result<(), CacheError> {
    let mut b = Vec::with_capacity(24 + image.pixels.len() * 16);
    b.extend_from_slice(&(image.width as u64).to_le_bytes());
    b.extend_from_slice(&(image.height as u64).to_le_bytes());
    b.extend_from_slice(&seconds.to_le_bytes());
    b.extend_from_slice(bytemuck::cast_slice(&image.pixels));
    b.extend_from_slice(bytemuck::cast_slice(&image.alpha));
    write_cache(path, IMAGE_CACHE_KIND, IMAGE_CACHE_VERSION, input_hash, &b)
}

/// Reads an image and the seconds it took, if the file was made from
/// `input_hash`.
///
/// # Errors
/// Missing, stale, corrupted or malformed files.
pub fn read_image_cache(path: &Path, input_hash: &[u8; 32]) -> Result<(Image, f64), ImageCacheError> {
    let data = read_cache(path, IMAGE_CACHE_KIND, IMAGE_CACHE_VERSION, input_hash)?;
    let bad = |reason: String| ImageCacheError::Malformed { path: path.to_path_buf(), reason };
    if data.len() < 24 {
        return Err(bad(format!("{} bytes is too short", data.len())));
    }
    let u = |i: usize| u64::from_le_bytes(data[8 * i..8 * i + 8].try_into().expect("8 bytes"));
    let (w, h) = (u(0), u(1));
    if w == 0 || h == 0 || w > MAX_CACHED_SIDE as u64 || h > MAX_CACHED_SIDE as u64 {
        return Err(bad(format!("image size {w} × {h} outside 1 ..= {MAX_CACHED_SIDE}")));
    }
    let (w, h) = (w as usize, h as usize);
    let seconds = f64::from_bits(u(2));
    let n = w * h;
    if data.len() != 24 + n * 16 {
        return Err(bad(format!("{} bytes for a {w} × {h} image (expected {})", data.len(), 24 + n * 16)));
    }
    let pixels: Vec<[f32; 3]> = bytemuck::pod_collect_to_vec(&data[24..24 + 12 * n]);
    let alpha: Vec<f32> = bytemuck::pod_collect_to_vec(&data[24 + 12 * n..]);
    if let Some(i) = alpha.iter().position(|a| !(0.0..=1.0).contains(a)) {
        return Err(bad(format!("alpha {} of pixel {i} is outside [0, 1]", alpha[i])));
    }
    Ok((Image { width: w, height: h, pixels, alpha }, seconds))
}

/// Cache kind tag of per-vertex reference values.
pub const VERTEX_VALUES_CACHE_KIND: &[u8; 8] = b"PVVALUES";

/// Payload format version of per-vertex reference values (2: the
/// container's XXH3-128 checksum, `crate::cache`).
pub const VERTEX_VALUES_CACHE_VERSION: u32 = 2;

/// Largest vertex count accepted from a per-vertex values cache (the mesh
/// readers' vertex limit, [`crate::mesh::MAX_MESH_VERTICES`], times the
/// refinement's largest growth, 4).
pub const MAX_CACHED_VERTICES: u64 = 4 * crate::mesh::MAX_MESH_VERTICES as u64;

/// Per-vertex Monte Carlo values: the mean radiance and the variance of the
/// mean of each vertex (RGB), and the seconds they took.
#[derive(Debug, Clone, PartialEq)]
pub struct VertexValues {
    /// Mean radiance per vertex.
    pub mean: Vec<[f64; 3]>,
    /// Variance of the mean per vertex.
    pub variance: Vec<[f64; 3]>,
    /// Seconds it took to make them.
    pub seconds: f64,
}

/// Writes per-vertex values keyed by `input_hash`.
///
/// # Errors
/// If the file cannot be written.
///
/// # Panics
/// If `mean` and `variance` differ in length (a caller's bug).
pub fn write_vertex_values_cache(path: &Path, input_hash: &[u8; 32], values: &VertexValues) -> Result<(), CacheError> {
    assert_eq!(values.mean.len(), values.variance.len(), "one variance per mean");
    let n = values.mean.len();
    let mut b = Vec::with_capacity(16 + n * 48);
    b.extend_from_slice(&(n as u64).to_le_bytes());
    b.extend_from_slice(&values.seconds.to_le_bytes());
    for x in values.mean.iter().chain(&values.variance).flatten() {
        b.extend_from_slice(&x.to_le_bytes());
    }
    write_cache(path, VERTEX_VALUES_CACHE_KIND, VERTEX_VALUES_CACHE_VERSION, input_hash, &b)
}

/// Reads per-vertex values, if the file was made from `input_hash`.
///
/// # Errors
/// Missing, stale, corrupted or malformed files (a count over
/// [`MAX_CACHED_VERTICES`] or not matching the payload, a non-finite mean
/// or a negative or non-finite variance).
pub fn read_vertex_values_cache(path: &Path, input_hash: &[u8; 32]) -> Result<VertexValues, ImageCacheError> {
    let data = read_cache(path, VERTEX_VALUES_CACHE_KIND, VERTEX_VALUES_CACHE_VERSION, input_hash)?;
    let bad = |reason: String| ImageCacheError::Malformed { path: path.to_path_buf(), reason };
    if data.len() < 16 {
        return Err(bad(format!("{} bytes is too short", data.len())));
    }
    let count = u64::from_le_bytes(data[..8].try_into().expect("8 bytes"));
    let seconds = f64::from_le_bytes(data[8..16].try_into().expect("8 bytes"));
    if count > MAX_CACHED_VERTICES || data.len() as u64 != 16 + count * 48 {
        return Err(bad(format!("{} bytes for {count} vertices (expected 16 + 48 per vertex)", data.len())));
    }
    let n = count as usize;
    let triples: Vec<[f64; 3]> = data[16..]
        .chunks_exact(24)
        .map(|c| [0, 1, 2].map(|k| f64::from_le_bytes(c[8 * k..8 * k + 8].try_into().expect("8 bytes"))))
        .collect();
    let (mean, variance) = (triples[..n].to_vec(), triples[n..].to_vec());
    if let Some(v) = mean.iter().position(|m| !m.iter().all(|x| x.is_finite())) {
        return Err(bad(format!("vertex {v}: mean {:?} is not finite", mean[v])));
    }
    if let Some(v) = variance.iter().position(|s| !s.iter().all(|x| x.is_finite() && *x >= 0.0)) {
        return Err(bad(format!("vertex {v}: variance {:?} is not a finite non-negative number", variance[v])));
    }
    Ok(VertexValues { mean, variance, seconds })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_rejections() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("r.cache");
        let mut img = Image::new(3, 2);
        img.pixels[4] = [1.0, -2.5, 3.25];
        img.alpha[4] = 0.75;
        write_image_cache(&p, &[1; 32], &img, 12.5).unwrap();
        assert_eq!(read_image_cache(&p, &[1; 32]).unwrap(), (img, 12.5));
        assert!(matches!(read_image_cache(&p, &[2; 32]), Err(ImageCacheError::Cache(CacheError::Stale { .. }))));
        let bytes = std::fs::read(&p).unwrap();
        std::fs::write(&p, &bytes[..bytes.len() - 40]).unwrap();
        assert!(read_image_cache(&p, &[1; 32]).is_err());
    }

    #[test]
    fn vertex_values_round_trip_and_rejections() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("v.cache");
        let values = VertexValues {
            mean: vec![[1.0, 2.0, 3.0], [0.0, -0.5, 1e-300]],
            variance: vec![[0.0, 1e-6, 2e-6], [3.0, 0.0, 0.0]],
            seconds: 4.5,
        };
        write_vertex_values_cache(&p, &[7; 32], &values).unwrap();
        assert_eq!(read_vertex_values_cache(&p, &[7; 32]).unwrap(), values);
        assert!(matches!(
            read_vertex_values_cache(&p, &[8; 32]),
            Err(ImageCacheError::Cache(CacheError::Stale { .. }))
        ));
        // An image cache is not a values cache.
        let q = dir.path().join("i.cache");
        write_image_cache(&q, &[7; 32], &Image::new(1, 1), 1.0).unwrap();
        assert!(matches!(
            read_vertex_values_cache(&q, &[7; 32]),
            Err(ImageCacheError::Cache(CacheError::WrongKind { .. }))
        ));
        // A negative variance is refused (the container is valid).
        let bad = VertexValues { variance: vec![[0.0; 3], [-1.0, 0.0, 0.0]], ..values };
        write_vertex_values_cache(&p, &[7; 32], &bad).unwrap();
        let e = read_vertex_values_cache(&p, &[7; 32]).unwrap_err().to_string();
        assert!(e.contains("vertex 1") && e.contains("variance"), "{e}");
    }
}
