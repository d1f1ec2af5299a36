//! Versioned, hash-keyed cache files: a stale or foreign cache is rejected, never silently used.
//!
//! Layout (little-endian):
//!
//! ```text
//! magic     8 bytes  b"PLYLIGHT"
//! kind      8 bytes  what the payload is, e.g. b"BRDFSH\0\0", b"BSPVT\0\0\0"
//! version   u32      the payload format version of that kind
//! reserved  u32      0 (keeps the payload 16-byte aligned)
//! hash     32 bytes  SHA-256 of the inputs (files, settings) the payload was made from
//! length    u64      payload bytes
//! payload   length bytes (starts at byte 64)
//! checksum 16 bytes  XXH3-128 of the payload (little-endian)
//! ```
//!
//! The input hash is cryptographic (it names what the payload was made
//! from); the checksum only has to catch damage (truncation, flipped bits),
//! so it is XXH3, which checks a gigabyte in well under a tenth of a second
//! where SHA-256 took 0.64 s (the full dragon's 897 MB cache,
//! `docs/perf.md` § Loading a cache). Every kind's format version was bumped
//! when the checksum changed from SHA-256, so older files are refused as
//! another version, not as damaged.
//!
//! A reader states what it expects (kind, version, input hash); anything else
//! is a [`CacheError`], never a panic and never a silently wrong result.
//! Readers that explain *which* input changed use [`read_cache_any_inputs`]
//! and compare the key their payload records. Writes are atomic
//! ([`crate::atomic`]).

use crate::atomic::{AtomicWriteError, write_atomic};
use polylight_core::storage::ByteSource;
use sha2::{Digest, Sha256};
use std::io::{Read, Write};
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::Arc;

const MAGIC: &[u8; 8] = b"PLYLIGHT";
/// Bytes before the payload (a multiple of 16, so arrays in the payload
/// can be aligned).
pub const HEADER_LEN: usize = 8 + 8 + 4 + 4 + 32 + 8;

/// Bytes of the checksum after the payload (XXH3-128).
pub const CHECKSUM_LEN: usize = 16;

/// The checksum of `payload` as stored.
fn checksum(payload: &[u8]) -> [u8; CHECKSUM_LEN] {
    xxhash_rust::xxh3::xxh3_128(payload).to_le_bytes()
}

/// Largest cache file [`read_cache_any_inputs`] reads (checked from the
/// file's size before reading; the payload length in the header must then
/// match the bytes read, so no number in the file sizes an allocation).
/// Far above real caches: the paper scene's BSPVT cache is 19 MB at cube
/// resolution 8, and trees grow about as `R²`.
pub const MAX_CACHE_BYTES: u64 = 16 << 30;

/// Why a cache file cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum CacheError {
    /// Missing or unreadable.
    #[error("cannot read cache {path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// Not a polylight cache, or truncated / corrupted.
    #[error("{path} is not a valid polylight cache: {reason}")]
    Corrupt { path: PathBuf, reason: String },
    /// A cache of another kind.
    #[error("{path} holds a `{found}` cache, expected `{expected}`")]
    WrongKind { path: PathBuf, expected: String, found: String },
    /// Written by another format version.
    #[error("{path}: cache format version {found}, this polylight reads version {expected}; recompute it")]
    Version { path: PathBuf, expected: u32, found: u32 },
    /// Made from other inputs or settings.
    #[error("{path} is stale: made from inputs {found}, the current inputs hash to {expected}; recompute it")]
    Stale { path: PathBuf, expected: String, found: String },
    /// Writing failed.
    #[error(transparent)]
    Write(#[from] AtomicWriteError),
}

/// Incremental SHA-256 over everything a cached result depends on.
#[derive(Debug, Clone, Default)]
pub struct InputHasher(Sha256);

impl InputHasher {
    /// A fresh hasher.
    #[must_use]
    pub fn new() -> Self {
        Self(Sha256::new())
    }

    /// Adds a labelled byte string (the label keeps fields from running together).
    pub fn bytes(&mut self, label: &str, data: &[u8]) -> &mut Self {
        self.0.update((label.len() as u64).to_le_bytes());
        self.0.update(label.as_bytes());
        self.0.update((data.len() as u64).to_le_bytes());
        self.0.update(data);
        self
    }

    /// Adds a labelled `u64`.
    pub fn u64(&mut self, label: &str, v: u64) -> &mut Self {
        self.bytes(label, &v.to_le_bytes())
    }

    /// Adds a labelled `f64` (bit pattern).
    pub fn f64(&mut self, label: &str, v: f64) -> &mut Self {
        self.bytes(label, &v.to_bits().to_le_bytes())
    }

    /// Adds the contents of a file.
    ///
    /// # Errors
    /// If the file cannot be read.
    pub fn file(&mut self, label: &str, path: &Path) -> Result<&mut Self, std::io::Error> {
        let mut f = std::fs::File::open(path)?;
        let mut h = Sha256::new();
        let mut buf = vec![0u8; 1 << 20];
        loop {
            let n = f.read(&mut buf)?;
            if n == 0 {
                break;
            }
            h.update(&buf[..n]);
        }
        let digest: [u8; 32] = h.finalize().into();
        Ok(self.bytes(label, &digest))
    }

    /// The digest.
    #[must_use]
    pub fn finish(&self) -> [u8; 32] {
        self.0.clone().finalize().into()
    }
}

/// Lower-case hexadecimal of `b`.
#[must_use]
pub fn hex(b: &[u8]) -> String {
    b.iter().map(|x| format!("{x:02x}")).collect()
}

fn kind_str(k: &[u8]) -> String {
    String::from_utf8_lossy(k).trim_end_matches('\0').to_string()
}

/// Writes a cache file atomically.
///
/// # Errors
/// If the file cannot be written.
pub fn write_cache(
    path: &Path,
    kind: &[u8; 8],
    version: u32,
    input_hash: &[u8; 32],
    payload: &[u8],
) -> Result<(), CacheError> {
    write_atomic(path, |w| write_container(w, kind, version, input_hash, payload))?;
    Ok(())
}

/// The bytes of the cache file [`write_cache`] writes, in memory (for
/// sending a file over a network: `polylight.Scene.precompute_shard`).
#[must_use]
pub fn cache_bytes(kind: &[u8; 8], version: u32, input_hash: &[u8; 32], payload: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(HEADER_LEN + payload.len() + CHECKSUM_LEN);
    write_container(&mut out, kind, version, input_hash, payload).expect("writing to a Vec cannot fail");
    out
}

/// The container around `payload` (module docs), written to `w`.
fn write_container(
    w: &mut dyn Write,
    kind: &[u8; 8],
    version: u32,
    input_hash: &[u8; 32],
    payload: &[u8],
) -> std::io::Result<()> {
    let checksum = checksum(payload);
    w.write_all(MAGIC)?;
    w.write_all(kind)?;
    w.write_all(&version.to_le_bytes())?;
    w.write_all(&0u32.to_le_bytes())?;
    w.write_all(input_hash)?;
    w.write_all(&(payload.len() as u64).to_le_bytes())?;
    w.write_all(payload)?;
    w.write_all(&checksum)
}

/// Reads a cache file and checks kind, version, input hash and checksum.
///
/// # Errors
/// Any [`CacheError`].
pub fn read_cache(path: &Path, kind: &[u8; 8], version: u32, input_hash: &[u8; 32]) -> Result<Payload, CacheError> {
    let (hash, payload) = read_cache_any_inputs(path, kind, version)?;
    if &hash != input_hash {
        return Err(CacheError::Stale { path: path.to_path_buf(), expected: hex(input_hash), found: hex(&hash) });
    }
    Ok(payload)
}

/// Reads a cache file and checks kind, version and checksum, returning the
/// stored input hash and the payload; the caller judges staleness.
///
/// # Errors
/// Any [`CacheError`] but [`CacheError::Stale`].
pub fn read_cache_any_inputs(path: &Path, kind: &[u8; 8], version: u32) -> Result<([u8; 32], Payload), CacheError> {
    let io = |source| CacheError::Io { path: path.to_path_buf(), source };
    let file = std::fs::File::open(path).map_err(io)?;
    let size = file.metadata().map_err(io)?.len();
    if size > MAX_CACHE_BYTES {
        return Err(CacheError::Corrupt {
            path: path.to_path_buf(),
            reason: format!("{size} bytes is larger than MAX_CACHE_BYTES = {MAX_CACHE_BYTES}"),
        });
    }
    let map = map_file(&file, size);
    let mapped = map.is_some();
    let source: ByteSource = match map {
        Some(map) => Arc::new(map),
        None => {
            let mut data = Vec::with_capacity(size as usize);
            // One byte past the limit, in case the file grew since its size was read.
            file.take(MAX_CACHE_BYTES + 1).read_to_end(&mut data).map_err(io)?;
            if data.len() as u64 > MAX_CACHE_BYTES {
                return Err(CacheError::Corrupt {
                    path: path.to_path_buf(),
                    reason: format!("larger than MAX_CACHE_BYTES = {MAX_CACHE_BYTES}"),
                });
            }
            Arc::new(data)
        }
    };
    parse_source(source, mapped, path, kind, version)
}

/// Smallest file [`read_cache_any_inputs`] memory-maps; smaller ones are
/// read (a map costs a few system calls and at least a page).
pub const MIN_MAPPED_BYTES: u64 = 1 << 20;

/// Environment variable that, set to anything but the empty string, makes
/// [`read_cache_any_inputs`] read every cache into memory rather than map
/// it (for caches that other programs may overwrite in place).
pub const NO_MMAP_ENV: &str = "POLYLIGHT_NO_MMAP";

/// A read-only, pre-faulted map of the whole `file` of `size` bytes, or
/// `None` when it is small or cannot be mapped (then it is read instead).
///
/// The map shares the file's pages: nothing is copied, and a large cache's
/// arrays are used where they lie ([`polylight_core::storage::Slab`]). That
/// holds only while nobody changes the file in place. polylight never does:
/// every write goes to a temporary file that is renamed over the old one
/// ([`crate::atomic`]), and a mapped file keeps its old contents. But a
/// cache in use (by `polylight view` or a Python `Scene`) must likewise be
/// replaced by renaming (`mv`), not overwritten in place (`cp`, a shell
/// `>`, `Path.write_bytes`): that would show the process bytes that were
/// never checked (then a panic or a wrong frame), or end it with SIGBUS
/// while the file is short. Setting [`NO_MMAP_ENV`] reads every cache
/// into memory instead.
fn map_file(file: &std::fs::File, size: u64) -> Option<memmap2::Mmap> {
    if size < MIN_MAPPED_BYTES || std::env::var_os(NO_MMAP_ENV).is_some_and(|v| !v.is_empty()) {
        return None;
    }
    // SAFETY: see above; the bytes are only ever read, and checked (length,
    // checksum) before any of them is interpreted.
    #[allow(unsafe_code)]
    let map = unsafe { memmap2::MmapOptions::new().populate().map(file) }.ok()?;
    (map.len() as u64 == size).then_some(map)
}

/// [`read_cache_any_inputs`] of a file already in memory (`data`, as
/// [`cache_bytes`] made it); `path` names it in errors.
///
/// # Errors
/// Any [`CacheError`] but [`CacheError::Stale`] and [`CacheError::Io`].
pub fn parse_cache_any_inputs(
    data: Vec<u8>,
    path: &Path,
    kind: &[u8; 8],
    version: u32,
) -> Result<([u8; 32], Payload), CacheError> {
    parse_source(Arc::new(data), false, path, kind, version)
}

fn parse_source(
    source: ByteSource,
    mapped: bool,
    path: &Path,
    kind: &[u8; 8],
    version: u32,
) -> Result<([u8; 32], Payload), CacheError> {
    let data: &[u8] = (*source).as_ref();
    let corrupt = |reason: &str| CacheError::Corrupt { path: path.to_path_buf(), reason: reason.to_string() };
    if data.len() < HEADER_LEN + CHECKSUM_LEN {
        return Err(corrupt(&format!("{} bytes is shorter than a header", data.len())));
    }
    if &data[0..8] != MAGIC {
        return Err(corrupt("bad magic number"));
    }
    if &data[8..16] != kind {
        return Err(CacheError::WrongKind {
            path: path.to_path_buf(),
            expected: kind_str(kind),
            found: kind_str(&data[8..16]),
        });
    }
    let found_version = u32::from_le_bytes(data[16..20].try_into().expect("4 bytes"));
    if found_version != version {
        return Err(CacheError::Version { path: path.to_path_buf(), expected: version, found: found_version });
    }
    let reserved = u32::from_le_bytes(data[20..24].try_into().expect("4 bytes"));
    if reserved != 0 {
        return Err(corrupt(&format!("reserved header field is {reserved:#x}, not 0")));
    }
    let hash: [u8; 32] = data[24..56].try_into().expect("32 bytes");
    let len = u64::from_le_bytes(data[56..64].try_into().expect("8 bytes"));
    let expected_total = (HEADER_LEN as u64).checked_add(len).and_then(|x| x.checked_add(CHECKSUM_LEN as u64));
    if expected_total != Some(data.len() as u64) {
        return Err(corrupt(&format!("payload length {len} does not match the file size {} (truncated?)", data.len())));
    }
    let end = HEADER_LEN + len as usize;
    if checksum(&data[HEADER_LEN..end])[..] != data[end..] {
        return Err(corrupt("payload checksum mismatch (corrupted file)"));
    }
    Ok((hash, Payload { source, bytes: HEADER_LEN..end, mapped }))
}

/// A checked payload, held where the file was read or mapped (no copy).
#[derive(Clone)]
pub struct Payload {
    source: ByteSource,
    bytes: Range<usize>,
    mapped: bool,
}

impl Payload {
    /// The buffer or map the payload lies in, and the payload's offset in
    /// it: for arrays viewed in place ([`polylight_core::storage::Slab::shared`]).
    #[must_use]
    pub fn source(&self) -> (&ByteSource, usize) {
        (&self.source, self.bytes.start)
    }

    /// Whether the payload lies in a memory-mapped file (rather than in a
    /// buffer it was read into).
    #[must_use]
    pub fn is_mapped(&self) -> bool {
        self.mapped
    }
}

impl std::ops::Deref for Payload {
    type Target = [u8];
    fn deref(&self) -> &[u8] {
        &(*self.source).as_ref()[self.bytes.clone()]
    }
}

impl PartialEq for Payload {
    fn eq(&self, other: &Self) -> bool {
        self[..] == other[..]
    }
}

impl Eq for Payload {}

impl std::fmt::Debug for Payload {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let kind = if self.mapped { "mapped" } else { "in memory" };
        write!(f, "Payload({} bytes, {kind})", self.len())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const KIND: &[u8; 8] = b"TEST\0\0\0\0";

    fn hash(s: &str) -> [u8; 32] {
        InputHasher::new().bytes("s", s.as_bytes()).finish()
    }

    #[test]
    fn round_trip_and_every_rejection() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("c.bin");
        let payload: Vec<u8> = (0..1000u32).flat_map(|x| x.to_le_bytes()).collect();
        write_cache(&p, KIND, 3, &hash("a"), &payload).unwrap();
        assert_eq!(&read_cache(&p, KIND, 3, &hash("a")).unwrap()[..], &payload[..]);
        assert!(matches!(read_cache(&p, KIND, 3, &hash("b")), Err(CacheError::Stale { .. })));
        assert!(matches!(read_cache(&p, KIND, 4, &hash("a")), Err(CacheError::Version { expected: 4, found: 3, .. })));
        assert!(matches!(read_cache(&p, b"OTHER\0\0\0", 3, &hash("a")), Err(CacheError::WrongKind { .. })));
        // Truncation and corruption.
        let bytes = std::fs::read(&p).unwrap();
        std::fs::write(&p, &bytes[..bytes.len() - 10]).unwrap();
        assert!(matches!(read_cache(&p, KIND, 3, &hash("a")), Err(CacheError::Corrupt { .. })));
        let mut flipped = bytes.clone();
        flipped[HEADER_LEN + 5] ^= 1;
        std::fs::write(&p, &flipped).unwrap();
        let e = read_cache(&p, KIND, 3, &hash("a")).unwrap_err();
        assert!(e.to_string().contains("checksum"), "{e}");
        // Fuzz finding (`cache` target): the reserved field was not checked,
        // so files differing there read as the same cache.
        let mut reserved = bytes.clone();
        reserved[23] = 0x20;
        std::fs::write(&p, &reserved).unwrap();
        let e = read_cache(&p, KIND, 3, &hash("a")).unwrap_err();
        assert!(e.to_string().contains("reserved header field is 0x20000000"), "{e}");
        std::fs::write(&p, b"nonsense").unwrap();
        assert!(matches!(read_cache(&p, KIND, 3, &hash("a")), Err(CacheError::Corrupt { .. })));
        assert!(matches!(read_cache(&dir.path().join("missing"), KIND, 3, &hash("a")), Err(CacheError::Io { .. })));
    }

    /// Files from `MIN_MAPPED_BYTES` up are mapped, smaller ones read; both
    /// give the payload written, and both refuse a cut or a flipped bit.
    #[test]
    fn mapped_and_read_files_give_the_same_checked_payload() {
        let dir = tempfile::tempdir().unwrap();
        for (len, mapped) in [(1000, false), (MIN_MAPPED_BYTES as usize + 1, true)] {
            let p = dir.path().join(format!("c{len}.bin"));
            let payload: Vec<u8> = (0..len).map(|i| (i * 31 % 251) as u8).collect();
            write_cache(&p, KIND, 3, &hash("a"), &payload).unwrap();
            let got = read_cache(&p, KIND, 3, &hash("a")).unwrap();
            assert_eq!(got.is_mapped(), mapped, "{got:?}");
            assert_eq!(&got[..], &payload[..]);
            let (source, offset) = got.source();
            assert_eq!(&(**source).as_ref()[offset..offset + len], &payload[..]);
            let bytes = std::fs::read(&p).unwrap();
            assert_eq!(bytes.len(), HEADER_LEN + len + CHECKSUM_LEN);
            assert_eq!(bytes[HEADER_LEN + len..], checksum(&payload));
            drop(got);
            for at in [HEADER_LEN, HEADER_LEN + len / 2, bytes.len() - 1] {
                let mut flipped = bytes.clone();
                flipped[at] ^= 0x80;
                std::fs::write(&p, &flipped).unwrap();
                let e = read_cache(&p, KIND, 3, &hash("a")).unwrap_err();
                assert!(e.to_string().contains("checksum"), "byte {at}: {e}");
            }
            std::fs::write(&p, &bytes[..bytes.len() - 1]).unwrap();
            let e = read_cache(&p, KIND, 3, &hash("a")).unwrap_err();
            assert!(e.to_string().contains("truncated"), "{e}");
        }
    }

    /// The checksum is XXH3-128 as published (its reference vectors).
    #[test]
    fn checksum_is_xxh3_128() {
        // XXH3_128bits("") = 99aa06d3014798d86001c324468d497f (xxHash's
        // sanity tests), stored little-endian.
        let empty = u128::from_le_bytes(checksum(b""));
        assert_eq!(empty, 0x99aa_06d3_0147_98d8_6001_c324_468d_497f);
    }

    #[test]
    fn hasher_separates_fields() {
        let a = InputHasher::new().bytes("x", b"ab").bytes("y", b"c").finish();
        let b = InputHasher::new().bytes("x", b"a").bytes("y", b"bc").finish();
        assert_ne!(a, b);
    }
}
