//! Image files: linear float RGB OpenEXR with an alpha channel, and
//! tone-mapped sRGB PNG.
//!
//! * **EXR** ([`write_exr`], [`read_exr`]): one layer, channels `R G B A` as
//!   32-bit floats, ZIP-compressed (lossless, so a round trip is
//!   bit-exact). `A` is the alpha: the filter-weighted fraction of a pixel's
//!   samples that hit geometry (0 on background). Reading accepts any
//!   RGB(A) EXR (f16/f32/u32 samples); without `A` every pixel has alpha 1.
//! * **PNG** ([`write_png`], [`write_rgb8_png`], [`read_png_rgb8`]): 8-bit
//!   sRGB, no alpha. [`write_png`] applies
//!   [`polylight_core::tonemap::ToneMap`] (exposure scale, clamp, sRGB OETF —
//!   exactly as documented there).
//!
//! Every writer is atomic ([`crate::atomic`]); every error names the file.

use crate::atomic::{AtomicWriteError, write_bytes_atomic};
use polylight_core::render::film::Image;
use polylight_core::tonemap::{Rgb8Image, ToneMap};
use std::path::{Path, PathBuf};

/// An image file could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum ImageError {
    /// Writing failed (I/O).
    #[error(transparent)]
    Write(#[from] AtomicWriteError),
    /// The EXR encoder failed.
    #[error("cannot encode EXR {path}: {msg}")]
    EncodeExr {
        /// The destination.
        path: PathBuf,
        /// The encoder's message.
        msg: String,
    },
    /// The PNG encoder failed.
    #[error("cannot encode PNG {path}: {msg}")]
    EncodePng {
        /// The destination.
        path: PathBuf,
        /// The encoder's message.
        msg: String,
    },
    /// The file could not be opened.
    #[error("cannot read {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// The file is not a readable image of the expected kind.
    #[error("{path}: not a valid {kind} image: {msg}")]
    Decode {
        /// The file.
        path: PathBuf,
        /// `"OpenEXR"` or `"PNG"`.
        kind: &'static str,
        /// The decoder's message.
        msg: String,
    },
    /// The image has zero pixels or inconsistent buffers.
    #[error("{path}: {msg}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        msg: String,
    },
}

fn check_image(path: &Path, img: &Image) -> Result<(), ImageError> {
    let n = img.width * img.height;
    if img.width == 0 || img.height == 0 || img.pixels.len() != n || img.alpha.len() != n {
        return Err(ImageError::Invalid {
            path: path.to_path_buf(),
            msg: format!(
                "image is {}×{} but has {} pixels and {} alpha values",
                img.width,
                img.height,
                img.pixels.len(),
                img.alpha.len()
            ),
        });
    }
    Ok(())
}

/// Writes `img` as a linear float RGBA OpenEXR (`A` = alpha), atomically.
///
/// # Errors
/// An empty or inconsistent image, an encoder failure, or an I/O failure.
pub fn write_exr(path: &Path, img: &Image) -> Result<(), ImageError> {
    use exr::prelude::traits::*;
    use exr::prelude::{Encoding, Layer, LayerAttributes, SpecificChannels, Vec2};
    check_image(path, img)?;
    let (w, h) = (img.width, img.height);
    let layer = Layer::new(
        (w, h),
        LayerAttributes::named("polylight"),
        Encoding::SMALL_LOSSLESS,
        SpecificChannels::rgba(|p: Vec2<usize>| {
            let i = p.y() * w + p.x();
            let [r, g, b] = img.pixels[i];
            (r, g, b, img.alpha[i])
        }),
    );
    let mut buf = std::io::Cursor::new(Vec::new());
    exr::prelude::Image::from_layer(layer)
        .write()
        .to_buffered(&mut buf)
        .map_err(|e| ImageError::EncodeExr { path: path.to_path_buf(), msg: e.to_string() })?;
    write_bytes_atomic(path, buf.get_ref())?;
    Ok(())
}

/// Most pixels an EXR layer may have: 2²⁵ = 33,554,432 (room for
/// 7680 × 4320, 16× a 1920 × 1080 render). Every layer of a file is checked
/// against it from the header alone, before any pixel memory is allocated.
pub const MAX_EXR_PIXELS: usize = 1 << 25;

/// Largest block (one chunk: a group of scan lines or one tile) an EXR
/// layer may declare, in bytes before compression: 64 MiB (bytes per pixel ×
/// block area; a 32-line block of a 7680-wide RGBA `f32` image is 3.75 MiB,
/// a 2048 × 2048 RGBA `f32` tile exactly 64 MiB). The `exr` crate allocates
/// each chunk's buffer from the size the chunk declares, capped only by this
/// block size, before it knows whether the file holds that many bytes; so
/// this bound, checked from the header, caps every such allocation.
pub const MAX_EXR_BLOCK_BYTES: usize = 1 << 26;

/// Largest EXR file read: 2 GiB (an uncompressed RGBA `f32` image of
/// [`MAX_EXR_PIXELS`] is 512 MiB). Larger files are refused before they are
/// read.
pub const MAX_EXR_BYTES: u64 = 1 << 31;

/// Reads an RGB(A) OpenEXR (first valid layer, largest resolution level).
/// Alpha is `A` clamped to `[0, 1]` (0 where it is not a number), or 1
/// everywhere when there is no `A` channel.
///
/// # Errors
/// A missing or unreadable file, one larger than [`MAX_EXR_BYTES`], or one
/// that [`decode_exr`] rejects.
pub fn read_exr(path: &Path) -> Result<Image, ImageError> {
    let io = |source| ImageError::Io { path: path.to_path_buf(), source };
    let len = std::fs::metadata(path).map_err(io)?.len();
    if len > MAX_EXR_BYTES {
        return Err(ImageError::Invalid {
            path: path.to_path_buf(),
            msg: format!("the file has {len} bytes, more than the limit MAX_EXR_BYTES = {MAX_EXR_BYTES}"),
        });
    }
    let bytes = std::fs::read(path).map_err(io)?;
    decode_exr(&bytes, path)
}

/// Decodes the bytes of an RGB(A) OpenEXR file as [`read_exr`] does, without
/// touching the file system (`path` only names errors). The headers are read
/// first and every layer is checked against [`MAX_EXR_PIXELS`] and
/// [`MAX_EXR_BLOCK_BYTES`] before the pixels are decoded.
///
/// # Errors
/// Not an EXR, no RGB layer, a layer over the pixel limit, or corrupt data.
pub fn decode_exr(bytes: &[u8], path: &Path) -> Result<Image, ImageError> {
    use exr::prelude::traits::*;
    use exr::prelude::{RgbaChannels, Vec2};
    let decode_err = |msg: String| ImageError::Decode { path: path.to_path_buf(), kind: "OpenEXR", msg };
    let meta = exr::meta::MetaData::read_from_buffered(bytes, false).map_err(|e| decode_err(e.to_string()))?;
    for (i, h) in meta.headers.iter().enumerate() {
        let (w, hh) = (h.layer_size.width(), h.layer_size.height());
        if w.checked_mul(hh).is_none_or(|n| n > MAX_EXR_PIXELS) {
            return Err(ImageError::Invalid {
                path: path.to_path_buf(),
                msg: format!("layer {i} is {w}×{hh} pixels, more than the limit MAX_EXR_PIXELS = {MAX_EXR_PIXELS}"),
            });
        }
        // The bound the `exr` crate caps chunk allocations with
        // (`Header::max_block_byte_size`), computed without overflow.
        let area = match h.blocks {
            exr::meta::BlockDescription::Tiles(t) => t.tile_size.width().checked_mul(t.tile_size.height()),
            exr::meta::BlockDescription::ScanLines => h.compression.scan_lines_per_block().checked_mul(w),
        };
        let block = area.and_then(|a| a.checked_mul(h.channels.bytes_per_pixel));
        if block.is_none_or(|b| b > MAX_EXR_BLOCK_BYTES) {
            return Err(ImageError::Invalid {
                path: path.to_path_buf(),
                msg: format!(
                    "layer {i}: a block ({:?}, {} bytes per pixel) is larger than the limit MAX_EXR_BLOCK_BYTES = {MAX_EXR_BLOCK_BYTES}",
                    h.blocks, h.channels.bytes_per_pixel
                ),
            });
        }
    }
    let decoded = read()
        .no_deep_data()
        .largest_resolution_level()
        .rgba_channels(
            |res: Vec2<usize>, _: &RgbaChannels| {
                let mut img = Image::new(res.width(), res.height());
                img.alpha.fill(1.0);
                img
            },
            |img: &mut Image, p: Vec2<usize>, (r, g, b, a): (f32, f32, f32, f32)| {
                let i = p.y() * img.width + p.x();
                img.pixels[i] = [r, g, b];
                img.alpha[i] = if a.is_nan() { 0.0 } else { a.clamp(0.0, 1.0) };
            },
        )
        .first_valid_layer()
        .all_attributes()
        .from_buffered(std::io::Cursor::new(bytes))
        .map_err(|e| decode_err(e.to_string()))?;
    let img = decoded.layer_data.channel_data.pixels;
    check_image(path, &img)?;
    Ok(img)
}

/// Writes `img` as an 8-bit sRGB PNG through `tone` (module docs), atomically.
///
/// # Errors
/// As [`write_rgb8_png`].
pub fn write_png(path: &Path, img: &Image, tone: &ToneMap) -> Result<(), ImageError> {
    check_image(path, img)?;
    write_rgb8_png(path, &tone.to_rgb8(img))
}

/// Writes an 8-bit RGB image as PNG, atomically.
///
/// # Errors
/// An empty or inconsistent image, an encoder failure, or an I/O failure.
pub fn write_rgb8_png(path: &Path, img: &Rgb8Image) -> Result<(), ImageError> {
    use ::image::ImageEncoder;
    let n = img.width * img.height;
    if img.width == 0 || img.height == 0 || img.pixels.len() != n {
        return Err(ImageError::Invalid {
            path: path.to_path_buf(),
            msg: format!("image is {}×{} but has {} pixels", img.width, img.height, img.pixels.len()),
        });
    }
    let too_big = |_| ImageError::Invalid {
        path: path.to_path_buf(),
        msg: format!("image {}×{} is too large for PNG", img.width, img.height),
    };
    let (w, h) = (u32::try_from(img.width).map_err(too_big)?, u32::try_from(img.height).map_err(too_big)?);
    let bytes = img.as_bytes();
    let mut encoded = Vec::new();
    ::image::codecs::png::PngEncoder::new(&mut encoded)
        .write_image(&bytes, w, h, ::image::ExtendedColorType::Rgb8)
        .map_err(|e| ImageError::EncodePng { path: path.to_path_buf(), msg: e.to_string() })?;
    write_bytes_atomic(path, &encoded)?;
    Ok(())
}

/// Reads a PNG as 8-bit RGB (grey and alpha are converted: alpha is dropped,
/// 16-bit samples are reduced to 8 bits).
///
/// # Errors
/// A missing or unreadable file, or one that is not a PNG.
pub fn read_png_rgb8(path: &Path) -> Result<Rgb8Image, ImageError> {
    let bytes = std::fs::read(path).map_err(|source| ImageError::Io { path: path.to_path_buf(), source })?;
    let dynimg = ::image::load_from_memory_with_format(&bytes, ::image::ImageFormat::Png)
        .map_err(|e| ImageError::Decode { path: path.to_path_buf(), kind: "PNG", msg: e.to_string() })?;
    let rgb = dynimg.to_rgb8();
    Ok(Rgb8Image {
        width: rgb.width() as usize,
        height: rgb.height() as usize,
        pixels: rgb.pixels().map(|p| p.0).collect(),
    })
}

/// The PNG path written beside an EXR: `out.exr` → `out.png`.
#[must_use]
pub fn png_beside(exr_path: &Path) -> PathBuf {
    exr_path.with_extension("png")
}

#[cfg(test)]
mod tests {
    use super::*;
    use polylight_math::rng::Pcg32;

    fn test_image(w: usize, h: usize) -> Image {
        let mut img = Image::new(w, h);
        let mut rng = Pcg32::from_key(&[42]);
        for i in 0..w * h {
            // Values spanning many orders of magnitude, plus exact zeros.
            let s = (10.0f64).powf(8.0 * rng.next_f64() - 4.0) as f32;
            img.pixels[i] = [s, s * 0.5, if i % 7 == 0 { 0.0 } else { s * 3.0 }];
            img.alpha[i] = [0.0, 0.25, 1.0, 1.0, 0.5][i % 5];
        }
        img
    }

    #[test]
    fn exr_round_trip_is_bit_exact_with_alpha() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.exr");
        let img = test_image(37, 23);
        write_exr(&p, &img).unwrap();
        let back = read_exr(&p).unwrap();
        assert_eq!(back, img);
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[test]
    fn exr_without_alpha_is_fully_covered() {
        use exr::prelude::*;
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("rgb.exr");
        let layer = Layer::new(
            (4, 3),
            LayerAttributes::default(),
            Encoding::UNCOMPRESSED,
            SpecificChannels::rgb(|q: Vec2<usize>| (q.x() as f32, q.y() as f32, 0.25f32)),
        );
        exr::prelude::Image::from_layer(layer).write().to_file(&p).unwrap();
        let img = read_exr(&p).unwrap();
        assert_eq!((img.width, img.height), (4, 3));
        assert!(img.alpha.iter().all(|&a| a == 1.0));
        assert_eq!(img.pixels[img.index(3, 2)], [3.0, 2.0, 0.25]);
    }

    #[test]
    fn read_errors_name_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let missing = dir.path().join("missing.exr");
        let e = read_exr(&missing).unwrap_err().to_string();
        assert!(e.contains("missing.exr"), "{e}");
        let junk = dir.path().join("junk.exr");
        std::fs::write(&junk, b"this is not an exr file").unwrap();
        let e = read_exr(&junk).unwrap_err().to_string();
        assert!(e.contains("junk.exr") && e.contains("OpenEXR"), "{e}");
        let e = read_png_rgb8(&junk).unwrap_err().to_string();
        assert!(e.contains("junk.exr") && e.contains("PNG"), "{e}");
    }

    /// `bytes` of an EXR with its `dataWindow` set to `(0, 0)..=(x_max, y_max)`.
    fn with_data_window(mut bytes: Vec<u8>, x_max: i32, y_max: i32) -> Vec<u8> {
        let key = b"dataWindow\0box2i\0";
        let at = bytes.windows(key.len()).position(|w| w == key).unwrap() + key.len() + 4;
        for (k, v) in [0, 0, x_max, y_max].into_iter().enumerate() {
            bytes[at + 4 * k..at + 4 * k + 4].copy_from_slice(&v.to_le_bytes());
        }
        bytes
    }

    #[test]
    fn exr_with_huge_dimensions_is_refused_before_decoding() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.exr");
        write_exr(&p, &test_image(4, 3)).unwrap();
        let bytes = std::fs::read(&p).unwrap();
        assert_eq!(decode_exr(&bytes, &p).unwrap(), read_exr(&p).unwrap());
        // 100,000 × 100,000 pixels declared by a 500-byte file.
        let e = decode_exr(&with_data_window(bytes.clone(), 99_999, 99_999), Path::new("huge.exr")).unwrap_err();
        let m = e.to_string();
        assert!(m.contains("huge.exr"), "{m}");
        assert!(m.contains("MAX_EXR_PIXELS") || m.contains("OpenEXR"), "{m}");
        // Just over the limit: our check, not the decoder, refuses it.
        let e = decode_exr(&with_data_window(bytes, 8191, 4096), Path::new("big.exr")).unwrap_err();
        assert!(matches!(e, ImageError::Invalid { .. }) && e.to_string().contains("8192×4097"), "{e}");
    }

    #[test]
    fn png_holds_the_tone_mapped_values() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.png");
        let img = test_image(19, 11);
        let tone = ToneMap { exposure: 1.5 };
        write_png(&p, &img, &tone).unwrap();
        let back = read_png_rgb8(&p).unwrap();
        assert_eq!((back.width, back.height), (19, 11));
        for (q, px) in back.pixels.iter().zip(&img.pixels) {
            for c in 0..3 {
                // Independent evaluation of the documented transform.
                let y = (f64::from(px[c]) * 1.5f64.exp2()).clamp(0.0, 1.0);
                let v = if y <= 0.003_130_8 { 12.92 * y } else { 1.055 * y.powf(1.0 / 2.4) - 0.055 };
                assert_eq!(q[c], (v * 255.0).round() as u8);
            }
        }
    }

    #[test]
    fn writing_an_inconsistent_image_is_an_error() {
        let dir = tempfile::tempdir().unwrap();
        let mut img = Image::new(3, 3);
        img.pixels.pop();
        assert!(write_exr(&dir.path().join("x.exr"), &img).is_err());
        assert!(write_png(&dir.path().join("x.png"), &img, &ToneMap::default()).is_err());
        assert!(write_exr(&dir.path().join("y.exr"), &Image::new(0, 4)).is_err());
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
    }

    #[test]
    fn png_beside_replaces_the_extension() {
        assert_eq!(png_beside(Path::new("out/ref.exr")), PathBuf::from("out/ref.png"));
    }
}
