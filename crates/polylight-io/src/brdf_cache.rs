//! On-disk cache of projected BRDF SH tables ([`BrdfShTable`]), in the
//! versioned, hash-keyed container of [`crate::cache`].
//!
//! The input hash covers everything the table depends on: the BRDF (the
//! SHA-256 of a measured file's bytes plus its lookup mode, or the full
//! [`Brdf::describe`] string of an analytic model), every
//! [`ProjectionSettings`] field but the order (a table of a higher order
//! serves a lower one) and [`FORMAT_VERSION`]. A cache made from anything
//! else is rejected as stale and recomputed.
//!
//! Payload (little-endian): `order, bins, n_theta, n_phi` as `u64`, then the
//! stored coefficients `[bin][legendre_index(l, m ≥ 0)][rgb]` as `f64`.

use crate::cache::{CacheError, InputHasher, read_cache, write_cache};
use polylight_core::brdf::Brdf;
use polylight_core::brdf::MerlLookup;
use polylight_core::brdf::sh_projection::{BrdfShTable, ProjectionError, ProjectionSettings};
use polylight_core::progress::Progress;
use std::path::{Path, PathBuf};

/// Cache kind tag.
pub const KIND: &[u8; 8] = b"BRDFSH\0\0";

/// Payload format version; bump when the payload layout or the projection
/// algorithm changes, or the container's (format 3: XXH3-128 checksum,
/// `crate::cache`).
pub const FORMAT_VERSION: u32 = 3;

/// What a table was projected from, for the cache key.
#[derive(Debug, Clone, Copy)]
pub enum BrdfSource<'a> {
    /// A MERL file and the lookup mode its table uses.
    File {
        /// The file (its bytes are hashed).
        path: &'a Path,
        /// Nearest or trilinear.
        lookup: MerlLookup,
    },
    /// An analytic model, keyed by its description.
    Analytic(&'a dyn Brdf),
}

/// Errors of the BRDF cache.
#[derive(Debug, thiserror::Error)]
pub enum BrdfCacheError {
    /// Hashing the input file failed.
    #[error("cannot hash BRDF input {path}: {source}")]
    Input {
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// A cache container problem other than staleness.
    #[error(transparent)]
    Cache(#[from] CacheError),
    /// The payload does not describe a valid table.
    #[error("{path}: BRDF SH cache payload is inconsistent: {reason}")]
    Payload {
        /// The cache file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// Invalid settings.
    #[error(transparent)]
    Settings(#[from] ProjectionError),
}

/// Whether [`load_or_project`] read the cache or computed the table.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum CacheOutcome {
    /// Loaded from the cache.
    Hit,
    /// No cache file; computed and written.
    Created,
    /// The cache was unusable (stale, other version, corrupt); recomputed
    /// and overwritten. Holds the reason.
    Replaced(String),
}

/// The input hash of a table made from `source` with `settings`.
///
/// # Errors
/// If a source file cannot be read.
pub fn input_hash(source: BrdfSource<'_>, settings: &ProjectionSettings) -> Result<[u8; 32], BrdfCacheError> {
    let mut h = InputHasher::new();
    h.u64("format", u64::from(FORMAT_VERSION));
    match source {
        BrdfSource::File { path, lookup } => {
            h.file("merl-file", path).map_err(|source| BrdfCacheError::Input { path: path.to_path_buf(), source })?;
            h.bytes("lookup", lookup.name().as_bytes());
        }
        BrdfSource::Analytic(b) => {
            h.bytes("analytic", b.describe().as_bytes());
        }
    }
    // The order is not hashed: a table of a higher order serves a lower one
    // (coefficient prefixes, `load_or_project`); the payload records it.
    h.u64("bins", settings.bins as u64).u64("n_theta", settings.n_theta as u64).u64("n_phi", settings.n_phi as u64);
    Ok(h.finish())
}

/// Serialises a table into the cache payload.
#[must_use]
pub fn encode(table: &BrdfShTable) -> Vec<u8> {
    let s = table.settings();
    let mut out = Vec::with_capacity(32 + table.stored_coeffs().len() * 24);
    for v in [s.order, s.bins, s.n_theta, s.n_phi] {
        out.extend_from_slice(&(v as u64).to_le_bytes());
    }
    out.extend_from_slice(bytemuck::cast_slice(table.stored_coeffs()));
    out
}

/// Parses a cache payload; `path` is for messages.
///
/// # Errors
/// [`BrdfCacheError::Payload`] when sizes or settings are inconsistent.
pub fn decode(path: &Path, payload: &[u8]) -> Result<BrdfShTable, BrdfCacheError> {
    let bad = |reason: String| BrdfCacheError::Payload { path: path.to_path_buf(), reason };
    if payload.len() < 32 {
        return Err(bad(format!("{} bytes is too short", payload.len())));
    }
    let u = |i: usize| u64::from_le_bytes(payload[8 * i..8 * i + 8].try_into().expect("8 bytes")) as usize;
    let settings = ProjectionSettings { order: u(0), bins: u(1), n_theta: u(2), n_phi: u(3) };
    settings.validate().map_err(|e| bad(format!("settings {settings:?}: {e}")))?;
    let body = &payload[32..];
    let n = settings.bins.checked_mul(settings.stored_per_bin());
    if n.and_then(|n| n.checked_mul(24)) != Some(body.len()) {
        return Err(bad(format!("{} coefficient bytes do not match {settings:?}", body.len())));
    }
    let coeffs: Vec<[f64; 3]> = bytemuck::pod_collect_to_vec(body);
    if coeffs.iter().flatten().any(|v| !v.is_finite()) {
        return Err(bad("non-finite coefficient".into()));
    }
    BrdfShTable::from_coeffs(settings, coeffs).ok_or_else(|| bad("inconsistent table".into()))
}

/// Reads the table for `source` + `settings` from `cache`, or projects
/// `brdf` and writes the cache (atomically) when the file is missing, stale,
/// of another version or corrupt. `brdf` must be the BRDF `source` describes.
/// A cached table of a **higher** order with otherwise equal settings is a
/// hit and is returned as is: every coefficient `f_k` is its own quadrature,
/// so lower orders are its prefixes (renderers read `k < n²` only).
///
/// # Errors
/// Input hashing, invalid settings, or a failure to write the cache.
pub fn load_or_project(
    cache: &Path,
    source: BrdfSource<'_>,
    brdf: &dyn Brdf,
    settings: ProjectionSettings,
    progress: &dyn Progress,
) -> Result<(BrdfShTable, CacheOutcome), BrdfCacheError> {
    settings.validate()?;
    let hash = input_hash(source, &settings)?;
    let outcome = match read_cache(cache, KIND, FORMAT_VERSION, &hash) {
        Ok(payload) => match decode(cache, &payload) {
            Ok(t)
                if t.order() >= settings.order
                    && ProjectionSettings { order: settings.order, ..t.settings() } == settings =>
            {
                return Ok((t, CacheOutcome::Hit));
            }
            Ok(_) => CacheOutcome::Replaced("settings in payload differ".into()),
            Err(e) => CacheOutcome::Replaced(e.to_string()),
        },
        Err(CacheError::Io { source, .. }) if source.kind() == std::io::ErrorKind::NotFound => CacheOutcome::Created,
        Err(e) => CacheOutcome::Replaced(e.to_string()),
    };
    let table = BrdfShTable::project(brdf, settings, progress)?;
    write_cache(cache, KIND, FORMAT_VERSION, &hash, &encode(&table))?;
    Ok((table, outcome))
}

#[cfg(test)]
mod tests {
    use super::*;
    use polylight_core::brdf::{Lambert, NganFit};
    use polylight_core::progress::NoProgress;

    fn settings() -> ProjectionSettings {
        ProjectionSettings { order: 4, bins: 3, n_theta: 16, n_phi: 16 }
    }

    #[test]
    fn cache_hits_and_rejects_stale_inputs() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("t.brdfsh");
        let a = NganFit::fruitwood_241();
        let (t1, o1) = load_or_project(&p, BrdfSource::Analytic(&a), &a, settings(), &NoProgress).unwrap();
        assert_eq!(o1, CacheOutcome::Created);
        let (t2, o2) = load_or_project(&p, BrdfSource::Analytic(&a), &a, settings(), &NoProgress).unwrap();
        assert_eq!(o2, CacheOutcome::Hit);
        assert_eq!(t1, t2);
        // A decoded table equals a fresh projection.
        let fresh = BrdfShTable::project(&a, settings(), &NoProgress).unwrap();
        assert_eq!(t2, fresh);

        // Other settings → stale → recomputed.
        let s2 = ProjectionSettings { n_phi: 32, ..settings() };
        let (_, o3) = load_or_project(&p, BrdfSource::Analytic(&a), &a, s2, &NoProgress).unwrap();
        assert!(matches!(o3, CacheOutcome::Replaced(ref r) if r.contains("stale")), "{o3:?}");

        // Another BRDF → stale.
        let l = Lambert { albedo: [0.5; 3] };
        let (t4, o4) = load_or_project(&p, BrdfSource::Analytic(&l), &l, s2, &NoProgress).unwrap();
        assert!(matches!(o4, CacheOutcome::Replaced(_)));
        assert_ne!(t4.stored_coeffs(), fresh.stored_coeffs());

        // A higher-order table serves a lower order (its prefix equals a fresh
        // lower-order projection); a lower one does not serve a higher order.
        let s8 = ProjectionSettings { order: 8, ..s2 };
        let (t8, o8) = load_or_project(&p, BrdfSource::Analytic(&l), &l, s8, &NoProgress).unwrap();
        assert!(matches!(o8, CacheOutcome::Replaced(_)), "{o8:?}");
        let (t8b, o8b) = load_or_project(&p, BrdfSource::Analytic(&l), &l, s2, &NoProgress).unwrap();
        assert_eq!((o8b, t8b.order()), (CacheOutcome::Hit, 8));
        let low = BrdfShTable::project(&l, s2, &NoProgress).unwrap();
        for bin in 0..s2.bins {
            let (a, b) = (low.bin_coeffs_m_nonneg(bin), t8.bin_coeffs_m_nonneg(bin));
            assert_eq!(a, &b[..a.len()], "bin {bin}");
        }
        let s12 = ProjectionSettings { order: 12, ..s2 };
        let (_, o12) = load_or_project(&p, BrdfSource::Analytic(&l), &l, s12, &NoProgress).unwrap();
        assert!(matches!(o12, CacheOutcome::Replaced(_)), "{o12:?}");

        // Corrupt file → replaced, not a panic.
        std::fs::write(&p, b"garbage").unwrap();
        let (_, o5) = load_or_project(&p, BrdfSource::Analytic(&l), &l, s2, &NoProgress).unwrap();
        assert!(matches!(o5, CacheOutcome::Replaced(_)));
    }

    #[test]
    fn file_inputs_are_hashed_by_content_and_lookup() {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("x.bin");
        std::fs::write(&f, b"one").unwrap();
        let s = settings();
        let src = |lookup| BrdfSource::File { path: &f, lookup };
        let h1 = input_hash(src(MerlLookup::Nearest), &s).unwrap();
        let h2 = input_hash(src(MerlLookup::Trilinear), &s).unwrap();
        std::fs::write(&f, b"two").unwrap();
        let h3 = input_hash(src(MerlLookup::Nearest), &s).unwrap();
        assert_ne!(h1, h2);
        assert_ne!(h1, h3);
        assert!(
            input_hash(BrdfSource::File { path: &dir.path().join("missing"), lookup: MerlLookup::Nearest }, &s)
                .is_err()
        );
    }

    #[test]
    fn decode_rejects_inconsistent_payloads() {
        let a = NganFit::fruitwood_241();
        let t = BrdfShTable::project(&a, settings(), &NoProgress).unwrap();
        let mut b = encode(&t);
        assert_eq!(decode(Path::new("c"), &b).unwrap(), t);
        b.pop();
        assert!(decode(Path::new("c"), &b).is_err());
        let mut z = encode(&t);
        z[0..8].copy_from_slice(&0u64.to_le_bytes());
        assert!(decode(Path::new("c"), &z).is_err());
    }
}
