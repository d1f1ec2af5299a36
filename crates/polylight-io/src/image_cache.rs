//! Cached images (e.g. a Monte Carlo reference that took minutes), in the
//! versioned, hash-keyed container of [`crate::cache`]. The caller's input
//! hash covers everything the image depends on; the payload records how
//! long it took to make.
//!
//! Payload (little-endian, version [`IMAGE_CACHE_VERSION`]): `width u64,
//! height u64, seconds f64`, then `width·height` RGB `f32` triples, then
//! `width·height` alpha `f32` values.

use crate::cache::{CacheError, read_cache, write_cache};
use polylight_core::film::Image;
use std::path::{Path, PathBuf};

/// Cache kind tag.
pub const IMAGE_CACHE_KIND: &[u8; 8] = b"IMAGE\0\0\0";

/// Payload format version.
pub const IMAGE_CACHE_VERSION: u32 = 2;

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
}
