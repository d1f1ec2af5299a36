//! MERL BRDF files (`docs/method.md` §8.1; Matusik et al. 2003, reader
//! `BRDFRead.cpp`): `.binary`, or gzip-compressed `.binary.gz` (detected by
//! the gzip magic bytes, whatever the name).
//!
//! Layout, little-endian: `int32 dims[3] = {90, 90, 180}` (θh, θd, φd), then
//! the R, G and B blocks of `90·90·180 = 1,458,000` `f64` each (unscaled;
//! scales and the meaning of negative values are applied by
//! [`polylight_core::brdf::MerlTable`]). Total 34,992,012 bytes.
//!
//! The reference reader only checks the product of the dimensions; we need the
//! exact `90 × 90 × 180` layout for the index maths, so other dimensions are
//! an error.

use crate::atomic::{AtomicWriteError, write_atomic};
use polylight_core::brdf::{Brdf, MERL_DIMS, MERL_SAMPLES, MerlLookup, MerlTable, MerlTableError};
use std::io::Read;
use std::path::{Path, PathBuf};

/// Header bytes (three `int32`).
pub const MERL_HEADER_BYTES: usize = 12;

/// Exact size of an uncompressed MERL file: 34,992,012 bytes.
pub const MERL_FILE_BYTES: usize = MERL_HEADER_BYTES + 3 * MERL_SAMPLES * 8;

/// Largest MERL input accepted, on disk and after gzip decompression: exactly
/// [`MERL_FILE_BYTES`], the only valid size (the header must say
/// `90 90 180`, so no header can imply a larger file). A larger file on disk
/// is refused before it is read; gzip data is inflated to at most one byte
/// more (enough to report trailing data) and then stopped, so a gzip bomb is
/// a [`MerlError::WrongSize`] error after at most 35 MB of output.
pub const MAX_MERL_BYTES: usize = MERL_FILE_BYTES;

/// Problems reading or writing a MERL file; every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum MerlError {
    /// The file cannot be opened or read.
    #[error("cannot read MERL file {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// Gzip decompression failed (corrupt or truncated `.gz`).
    #[error("MERL file {path}: gzip data is corrupt or truncated: {source}")]
    Gzip {
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// Shorter than the 12-byte header, or the data blocks end early.
    #[error(
        "MERL file {path} is truncated: {found} bytes{gz}, a MERL file has {expected} bytes (12-byte header + 3 × 1,458,000 f64)",
        gz = if *.compressed { " after decompression" } else { "" }
    )]
    Truncated {
        /// The file.
        path: PathBuf,
        /// Required size.
        expected: usize,
        /// Actual (decompressed) size.
        found: usize,
        /// Whether the file was gzip-compressed.
        compressed: bool,
    },
    /// Longer than a MERL file (trailing data).
    #[error("MERL file {path} has the wrong size: {found} bytes, expected exactly {expected} (trailing data?)")]
    WrongSize {
        /// The file.
        path: PathBuf,
        /// Required size.
        expected: usize,
        /// Actual (decompressed) size.
        found: usize,
    },
    /// The header does not say `90 90 180`.
    #[error(
        "MERL file {path}: header dimensions {found:?}, expected [90, 90, 180] (θh, θd, φd) — not a MERL isotropic BRDF file?"
    )]
    WrongDims {
        /// The file.
        path: PathBuf,
        /// The header values.
        found: [i32; 3],
    },
    /// A NaN or infinite sample.
    #[error(
        "MERL file {path}: non-finite value {value} in the {channel} block at sample {index} (θh index {ih}, θd index {id}, φd index {ip})",
        channel = ["R", "G", "B"][*.channel],
        ih = .index / (MERL_DIMS[1] * MERL_DIMS[2]),
        id = (.index / MERL_DIMS[2]) % MERL_DIMS[1],
        ip = .index % MERL_DIMS[2]
    )]
    NonFinite {
        /// The file.
        path: PathBuf,
        /// 0 = R, 1 = G, 2 = B.
        channel: usize,
        /// Sample index within the block.
        index: usize,
        /// The value.
        value: f64,
    },
    /// Writing failed.
    #[error(transparent)]
    Write(#[from] AtomicWriteError),
}

/// Whether a file name marks one of the shared MERL-format reconstructions of
/// NBRDF neural fits (name contains `nbrdf`): such data is a fit, not a
/// measurement, and output must say so.
#[must_use]
pub fn is_nbrdf_reconstruction(path: &Path) -> bool {
    path.file_name().is_some_and(|n| n.to_string_lossy().to_ascii_lowercase().contains("nbrdf"))
}

/// A provenance note for output about `path`, if it is recognised.
#[must_use]
pub fn provenance_note(path: &Path) -> Option<&'static str> {
    is_nbrdf_reconstruction(path)
        .then_some("MERL-format reconstruction of an NBRDF neural fit (Sztrajman et al. 2021), not a measurement")
}

/// Reads a MERL file (plain or gzip) into a [`MerlTable`] with the given
/// lookup mode. The table's label is the file name plus the provenance note.
///
/// # Errors
/// Any [`MerlError`]; never panics on bad input. A file larger than
/// [`MAX_MERL_BYTES`] is refused before it is read.
pub fn read_merl(path: &Path, lookup: MerlLookup) -> Result<MerlTable, MerlError> {
    let io = |source| MerlError::Io { path: path.to_path_buf(), source };
    let len = std::fs::metadata(path).map_err(io)?.len();
    if len > MAX_MERL_BYTES as u64 {
        return Err(MerlError::WrongSize {
            path: path.to_path_buf(),
            expected: MERL_FILE_BYTES,
            found: usize::try_from(len).unwrap_or(usize::MAX),
        });
    }
    let raw = std::fs::read(path).map_err(io)?;
    parse_merl_bytes(path, &raw, lookup)
}

/// Deflate's largest expansion (1032 : 1, RFC 1951): bounds the first
/// allocation for gzip input by the compressed size.
const DEFLATE_MAX_RATIO: usize = 1032;

/// Parses the raw bytes of a MERL file as [`read_merl`] does, without
/// touching the file system: gzip data (recognised by its magic bytes) is
/// inflated to at most [`MAX_MERL_BYTES`] + 1 bytes, then [`parse_merl`].
/// `path` only names errors and the table.
///
/// # Errors
/// As [`read_merl`], except [`MerlError::Io`].
pub fn parse_merl_bytes(path: &Path, raw: &[u8], lookup: MerlLookup) -> Result<MerlTable, MerlError> {
    if raw.len() >= 2 && raw[0] == 0x1f && raw[1] == 0x8b {
        let cap = MAX_MERL_BYTES + 1;
        let mut out = Vec::with_capacity(cap.min(raw.len().saturating_mul(DEFLATE_MAX_RATIO)));
        flate2::read::MultiGzDecoder::new(raw)
            // Read at most one byte more than a MERL file: enough to detect
            // trailing data without inflating arbitrarily large input.
            .take(cap as u64)
            .read_to_end(&mut out)
            .map_err(|source| MerlError::Gzip { path: path.to_path_buf(), source })?;
        parse_merl(path, &out, true, lookup)
    } else {
        parse_merl(path, raw, false, lookup)
    }
}

/// Parses the bytes of a (decompressed) MERL file; `path` is for messages.
///
/// # Errors
/// As [`read_merl`].
pub fn parse_merl(path: &Path, bytes: &[u8], compressed: bool, lookup: MerlLookup) -> Result<MerlTable, MerlError> {
    let truncated =
        || MerlError::Truncated { path: path.to_path_buf(), expected: MERL_FILE_BYTES, found: bytes.len(), compressed };
    if bytes.len() < MERL_HEADER_BYTES {
        return Err(truncated());
    }
    let dims = [0, 1, 2].map(|i| i32::from_le_bytes(bytes[4 * i..4 * i + 4].try_into().expect("4 bytes")));
    if dims != MERL_DIMS.map(|d| d as i32) {
        return Err(MerlError::WrongDims { path: path.to_path_buf(), found: dims });
    }
    if bytes.len() < MERL_FILE_BYTES {
        return Err(truncated());
    }
    if bytes.len() > MERL_FILE_BYTES {
        return Err(MerlError::WrongSize { path: path.to_path_buf(), expected: MERL_FILE_BYTES, found: bytes.len() });
    }
    let raw: Vec<f64> = bytes[MERL_HEADER_BYTES..]
        .chunks_exact(8)
        .map(|c| f64::from_le_bytes(c.try_into().expect("8 bytes")))
        .collect();
    let name = path.file_name().map_or_else(|| path.display().to_string(), |n| n.to_string_lossy().into_owned());
    let label = match provenance_note(path) {
        Some(note) => format!("{name} ({note})"),
        None => name,
    };
    MerlTable::from_raw(raw, lookup, label).map_err(|e| match e {
        MerlTableError::NonFinite { channel, index, value } => {
            MerlError::NonFinite { path: path.to_path_buf(), channel, index, value }
        }
        MerlTableError::Length { found, .. } => MerlError::Truncated {
            path: path.to_path_buf(),
            expected: MERL_FILE_BYTES,
            found: MERL_HEADER_BYTES + 8 * found,
            compressed,
        },
    })
}

/// The bytes of a MERL file holding `table`.
#[must_use]
pub fn merl_bytes(table: &MerlTable) -> Vec<u8> {
    let mut out = Vec::with_capacity(MERL_FILE_BYTES);
    for d in MERL_DIMS {
        out.extend_from_slice(&(d as i32).to_le_bytes());
    }
    for v in table.raw() {
        out.extend_from_slice(&v.to_le_bytes());
    }
    out
}

/// Writes a table as a MERL file, atomically; gzip-compressed when the name
/// ends in `.gz`.
///
/// # Errors
/// If the file cannot be written.
pub fn write_merl_table(path: &Path, table: &MerlTable) -> Result<(), MerlError> {
    let bytes = merl_bytes(table);
    let gz = path.extension().is_some_and(|e| e.eq_ignore_ascii_case("gz"));
    write_atomic(path, |w| {
        if gz {
            let mut enc = flate2::write::GzEncoder::new(w, flate2::Compression::default());
            enc.write_all(&bytes)?;
            enc.finish()?;
            Ok(())
        } else {
            w.write_all(&bytes)
        }
    })?;
    Ok(())
}

/// Tabulates any BRDF at the MERL sample positions
/// ([`MerlTable::tabulate`]; below-horizon entries written as −1) and writes
/// it as a MERL file (34,992,012 bytes uncompressed).
///
/// # Errors
/// If the file cannot be written.
pub fn write_merl(path: &Path, brdf: &dyn Brdf) -> Result<(), MerlError> {
    write_merl_table(path, &MerlTable::tabulate(brdf, MerlLookup::Nearest))
}

use std::io::Write;

#[cfg(test)]
mod tests {
    use super::*;
    use polylight_core::brdf::{Fresnel, Ggx, MERL_SCALE, half_diff_to_directions};
    use polylight_math::rng::Pcg32;

    /// Index-space nudge into a cell so the nearest-lower lookup cannot drop
    /// to the previous cell through rounding in `acos`/`atan2`.
    const CELL_NUDGE: f64 = 1e-6;

    fn model() -> Ggx {
        Ggx { alpha: 0.25, fresnel: Fresnel::Conductor { eta: [0.2, 0.4, 1.4], k: [3.9, 2.4, 1.8] } }
    }

    #[test]
    fn synthetic_file_round_trip_equals_model_at_sample_positions() {
        let dir = tempfile::tempdir().unwrap();
        let m = model();
        for name in ["synthetic.binary", "synthetic.binary.gz"] {
            let p = dir.path().join(name);
            write_merl(&p, &m).unwrap();
            if !name.ends_with(".gz") {
                assert_eq!(std::fs::metadata(&p).unwrap().len(), MERL_FILE_BYTES as u64);
            }
            let t = read_merl(&p, MerlLookup::Nearest).unwrap();
            let mut rng = Pcg32::from_key(&[3, 9]);
            let mut n = 0;
            for _ in 0..2000 {
                let i = 1 + rng.next_u32() as usize % 89;
                let j = 1 + rng.next_u32() as usize % 89;
                let k = rng.next_u32() as usize % 180;
                let (th, td, pd) = MerlTable::sample_angles(i, j, k);
                let (wi, wo) = half_diff_to_directions(th, td, pd);
                if wi.z <= 1e-6 || wo.z <= 1e-6 {
                    continue;
                }
                let u = (i as f64 + CELL_NUDGE) / 90.0;
                let (wi2, wo2) = half_diff_to_directions(
                    u * u * std::f64::consts::FRAC_PI_2,
                    (j as f64 + CELL_NUDGE).to_radians(),
                    ((k as f64 + CELL_NUDGE) / 180.0) * std::f64::consts::PI,
                );
                let (got, expect) = (t.eval(wo2, wi2), m.eval(wo, wi));
                for c in 0..3 {
                    assert!(
                        (got[c] - expect[c]).abs() <= 1e-12 * expect[c].max(1.0),
                        "{name} ({i},{j},{k}): {got:?} vs {expect:?}"
                    );
                }
                n += 1;
            }
            assert!(n > 500);
            // The raw values on disk carry the MERL channel scales.
            let raw = t.raw();
            let s = 5 + 40 * 180 + 30 * 180 * 90;
            let (th, td, pd) = MerlTable::sample_angles(30, 40, 5);
            let (wi, wo) = half_diff_to_directions(th, td, pd);
            let f = m.eval(wo, wi);
            assert!((raw[2 * MERL_SAMPLES + s] * MERL_SCALE[2] - f[2]).abs() < 1e-12);
        }
    }

    fn header(d: [i32; 3]) -> Vec<u8> {
        d.iter().flat_map(|x| x.to_le_bytes()).collect()
    }

    #[test]
    fn corrupt_files_give_named_errors() {
        let dir = tempfile::tempdir().unwrap();
        let good = merl_bytes(&MerlTable::tabulate(&model(), MerlLookup::Nearest));
        let p = dir.path().join("bad.binary");

        std::fs::write(&p, &good[..7]).unwrap();
        let e = read_merl(&p, MerlLookup::Nearest).unwrap_err();
        assert!(matches!(e, MerlError::Truncated { found: 7, .. }), "{e}");
        assert!(e.to_string().contains("bad.binary"), "{e}");

        std::fs::write(&p, &good[..good.len() - 100]).unwrap();
        let e = read_merl(&p, MerlLookup::Nearest).unwrap_err();
        assert!(matches!(e, MerlError::Truncated { .. }), "{e}");

        let mut long = good.clone();
        long.extend_from_slice(&[0u8; 8]);
        std::fs::write(&p, &long).unwrap();
        let e = read_merl(&p, MerlLookup::Nearest).unwrap_err();
        assert!(matches!(e, MerlError::WrongSize { .. }), "{e}");

        let mut dims = good.clone();
        dims[..12].copy_from_slice(&header([180, 90, 90]));
        std::fs::write(&p, &dims).unwrap();
        let e = read_merl(&p, MerlLookup::Nearest).unwrap_err();
        assert!(matches!(e, MerlError::WrongDims { found: [180, 90, 90], .. }), "{e}");

        for bad in [f64::NAN, f64::INFINITY] {
            let mut nan = good.clone();
            let at = MERL_HEADER_BYTES + 8 * (MERL_SAMPLES + 12345);
            nan[at..at + 8].copy_from_slice(&bad.to_le_bytes());
            std::fs::write(&p, &nan).unwrap();
            let e = read_merl(&p, MerlLookup::Nearest).unwrap_err();
            assert!(matches!(e, MerlError::NonFinite { channel: 1, index: 12345, .. }), "{e}");
            assert!(e.to_string().contains("G block"), "{e}");
        }

        // A truncated gzip stream.
        let gz = dir.path().join("bad.binary.gz");
        write_merl_table(&gz, &MerlTable::tabulate(&model(), MerlLookup::Nearest)).unwrap();
        let bytes = std::fs::read(&gz).unwrap();
        std::fs::write(&gz, &bytes[..bytes.len() / 2]).unwrap();
        let e = read_merl(&gz, MerlLookup::Nearest).unwrap_err();
        assert!(matches!(e, MerlError::Gzip { .. } | MerlError::Truncated { .. }), "{e}");
        assert!(e.to_string().contains("bad.binary.gz"), "{e}");

        let e = read_merl(&dir.path().join("missing.binary"), MerlLookup::Nearest).unwrap_err();
        assert!(matches!(e, MerlError::Io { .. }), "{e}");
    }

    /// The directional albedo of a built-in Ngan stand-in within ±15 % of
    /// the NBRDF reconstruction `table` of the same measurement, per channel,
    /// at θo = 15°, 40°, 60°.
    fn assert_albedo_agrees(table: &MerlTable, standin: &dyn polylight_core::brdf::Brdf) {
        for deg in [15.0f64, 40.0, 60.0] {
            let a = polylight_core::brdf::albedo(table, deg.to_radians(), 128, 256);
            let b = polylight_core::brdf::albedo(standin, deg.to_radians(), 256, 256);
            eprintln!("θo {deg}°: NBRDF albedo {a:?}, Ngan fit {b:?}");
            for c in 0..3 {
                let r = b[c] / a[c];
                assert!((0.85..1.15).contains(&r), "θo {deg}° c{c}: {a:?} vs {b:?}");
            }
        }
    }

    /// The built-in gold-metallic-paint stand-in (`type = "ngan"`, the
    /// glossy scene's material) against the NBRDF reconstruction of the same
    /// measurement: the directional albedo agrees per channel, so the fit's
    /// normalisation and channel scale are those of the fruitwood stand-in
    /// (same ±15 % bound; measured 3–11 %).
    #[test]
    fn gold_standin_matches_the_shared_reconstruction() {
        let p =
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/brdf/gold-metallic-paint.nbrdf.binary.gz");
        if !p.exists() {
            eprintln!("notice: {} not found; skipping", p.display());
            return;
        }
        let t = read_merl(&p, MerlLookup::Nearest).unwrap();
        let standin = polylight_core::brdf::NganFit::published("gold-metallic-paint").unwrap().in_merl_units();
        assert_albedo_agrees(&t, &standin);
    }

    #[test]
    fn gzip_bombs_and_oversized_files_are_errors() {
        let dir = tempfile::tempdir().unwrap();
        // A valid header followed by 100 MB of zeros, gzip-compressed to
        // ≈ 100 KB: inflation stops one byte past a MERL file.
        let mut enc = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
        enc.write_all(&header([90, 90, 180])).unwrap();
        let zeros = vec![0u8; 1 << 20];
        for _ in 0..100 {
            enc.write_all(&zeros).unwrap();
        }
        let bomb = enc.finish().unwrap();
        assert!(bomb.len() < 1 << 20);
        let e = parse_merl_bytes(Path::new("bomb.binary.gz"), &bomb, MerlLookup::Nearest).unwrap_err();
        assert!(matches!(e, MerlError::WrongSize { found, .. } if found == MAX_MERL_BYTES + 1), "{e}");
        assert!(e.to_string().contains("bomb.binary.gz"), "{e}");
        // A file on disk larger than a MERL file is refused from its size
        // (a sparse 1 GB file: nothing is read).
        let p = dir.path().join("huge.binary");
        std::fs::File::create(&p).unwrap().set_len(1 << 30).unwrap();
        let e = read_merl(&p, MerlLookup::Nearest).unwrap_err();
        assert!(matches!(e, MerlError::WrongSize { found: 1073741824, .. }), "{e}");
        // The in-memory entry point gives what the file reader gives.
        let good = merl_bytes(&MerlTable::tabulate(&model(), MerlLookup::Nearest));
        let a = parse_merl_bytes(Path::new("m.binary"), &good, MerlLookup::Nearest).unwrap();
        let gz = dir.path().join("m.binary.gz");
        write_merl_table(&gz, &a).unwrap();
        let b = read_merl(&gz, MerlLookup::Nearest).unwrap();
        assert_eq!(a.raw(), b.raw());
    }

    #[test]
    fn shared_nbrdf_file_reads_and_is_labelled() {
        let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/brdf/fruitwood-241.nbrdf.binary.gz");
        if !p.exists() {
            eprintln!("notice: {} not found; skipping", p.display());
            return;
        }
        let t = read_merl(&p, MerlLookup::Nearest).unwrap();
        assert!(t.label().contains("not a measurement"), "{}", t.label());
        // Normal incidence and reflection: a finite positive value.
        let v = t.eval(glam::DVec3::Z, glam::DVec3::Z);
        assert!(v.iter().all(|&x| x > 0.0 && x.is_finite()), "{v:?}");
        // The built-in stand-in (Ngan fit of the real measurement) and the
        // NBRDF reconstruction (neural fit of the same measurement) must agree
        // on the directional albedo to within the fits' accuracy. The bound
        // (±15 %) catches a wrong normalisation (1/π vs 1/(4π) is a factor
        // ~4) or channel convention (the G/B scales are 1.15, 1.66), not fit
        // quality; measured agreement is 1–8 % (see `NganFit` docs).
        assert_albedo_agrees(&t, &polylight_core::brdf::NganFit::fruitwood_241());
    }
}
