//! Cache files of the visibility precomputation (BSPVTs + SH visibility),
//! in the versioned, hash-keyed container of [`crate::cache`].
//!
//! The container's input hash is the hash of the occluding geometry
//! ([`geometry_hash`]: positions, normals, triangles — lights are not
//! occluders), so a cache made for other geometry is rejected as
//! [`CacheError::Stale`]. The stage's settings are stored in the payload; a
//! reader that requires particular settings passes them and gets
//! [`BspvtCacheError::SettingsMismatch`] when they differ — stale by
//! settings. A reader that takes whatever was precomputed (the renderer)
//! passes `None` and reports the stored settings. Payload (little-endian,
//! version [`BSPVT_CACHE_VERSION`]):
//!
//! ```text
//! settings   resolution u32, supersampling u32, mode u8 (0 image, 1 exact), sh_order u32,
//!            threshold f64, min_texels u32, max_depth u32, snap f64,
//!            max_candidates u32, theta_bins u32, vote_spread u32, min_votes u32
//! stats      rays u64, split_faces u64
//! counts     vertices u64, nodes u64
//! nodes      nodes × (data 3×f32, link u32)      — the in-memory `Node` layout
//! roots      6·vertices × u32                   — roots[6·v + face]
//! sh         order u32 (0 = none), then vertices·order² × f32
//! ```
//!
//! Loading is one file read followed by bulk conversions.

use crate::cache::{CacheError, InputHasher, read_cache, write_cache};
use glam::DVec3;
use polylight_core::visibility::bspvt::{Bspvt, Node, TreeSettings};
use polylight_core::visibility::edges::EdgeSettings;
use polylight_core::visibility::{CandidateMode, PrecomputeSettings, PrecomputeStats, Precomputed, ShVisibility};
use std::path::{Path, PathBuf};

/// Cache kind tag.
pub const BSPVT_CACHE_KIND: &[u8; 8] = b"BSPVT\0\0\0";

/// Payload format version; bump on any layout or semantic change.
pub const BSPVT_CACHE_VERSION: u32 = 1;

/// Why a BSPVT cache cannot be read or written.
#[derive(Debug, thiserror::Error)]
pub enum BspvtCacheError {
    /// Container-level problem (missing, stale, wrong version, corrupted).
    #[error(transparent)]
    Cache(#[from] CacheError),
    /// The payload does not decode.
    #[error("{path}: malformed BSPVT payload: {reason}")]
    Malformed { path: PathBuf, reason: String },
    /// Made with other settings than required.
    #[error("{path} is stale: precomputed with {stored}, but {expected} is required; recompute it")]
    SettingsMismatch { path: PathBuf, stored: String, expected: String },
}

/// SHA-256 of the occluding geometry.
#[must_use]
pub fn geometry_hash(positions: &[DVec3], normals: &[DVec3], triangles: &[[u32; 3]]) -> [u8; 32] {
    let mut h = InputHasher::new();
    let f64s = |v: &[DVec3]| -> Vec<u8> { v.iter().flat_map(|p| p.to_array()).flat_map(f64::to_le_bytes).collect() };
    h.bytes("positions", &f64s(positions));
    h.bytes("normals", &f64s(normals));
    let t: Vec<u8> = triangles.iter().flatten().flat_map(|i| i.to_le_bytes()).collect();
    h.bytes("triangles", &t);
    h.finish()
}

fn encode_settings(s: &PrecomputeSettings) -> Vec<u8> {
    let mut b = Vec::new();
    let u32le = |b: &mut Vec<u8>, x: usize| b.extend_from_slice(&(x as u32).to_le_bytes());
    u32le(&mut b, s.resolution);
    u32le(&mut b, s.supersampling);
    b.push(match s.mode {
        CandidateMode::Image => 0,
        CandidateMode::Exact => 1,
    });
    u32le(&mut b, s.sh_order);
    b.extend_from_slice(&s.tree.threshold.to_le_bytes());
    u32le(&mut b, s.tree.min_texels);
    u32le(&mut b, s.tree.max_depth);
    b.extend_from_slice(&s.tree.snap.to_le_bytes());
    let e = &s.tree.edges;
    u32le(&mut b, e.max_candidates);
    u32le(&mut b, e.theta_bins);
    u32le(&mut b, e.vote_spread);
    b.extend_from_slice(&e.min_votes.to_le_bytes());
    b
}

/// Serialises `pre` (see module docs).
#[must_use]
pub fn encode(pre: &Precomputed) -> Vec<u8> {
    let trees = &pre.trees;
    let mut b = encode_settings(&pre.settings);
    b.extend_from_slice(&pre.stats.rays.to_le_bytes());
    b.extend_from_slice(&pre.stats.split_faces.to_le_bytes());
    b.extend_from_slice(&(trees.num_vertices() as u64).to_le_bytes());
    b.extend_from_slice(&(trees.nodes().len() as u64).to_le_bytes());
    b.reserve(trees.nodes().len() * 16 + trees.roots().len() * 4);
    for n in trees.nodes() {
        for x in n.data {
            b.extend_from_slice(&x.to_le_bytes());
        }
        b.extend_from_slice(&n.link.to_le_bytes());
    }
    for r in trees.roots() {
        b.extend_from_slice(&r.to_le_bytes());
    }
    match &pre.sh {
        None => b.extend_from_slice(&0u32.to_le_bytes()),
        Some(sh) => {
            b.extend_from_slice(&(sh.order() as u32).to_le_bytes());
            for x in sh.raw() {
                b.extend_from_slice(&x.to_le_bytes());
            }
        }
    }
    b
}

struct Reader<'a> {
    data: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize, what: &str) -> Result<&'a [u8], String> {
        let end = self
            .pos
            .checked_add(n)
            .filter(|&e| e <= self.data.len())
            .ok_or_else(|| format!("truncated while reading {what} ({n} bytes at offset {})", self.pos))?;
        let s = &self.data[self.pos..end];
        self.pos = end;
        Ok(s)
    }
    fn u8(&mut self, what: &str) -> Result<u8, String> {
        Ok(self.take(1, what)?[0])
    }
    fn u32(&mut self, what: &str) -> Result<u32, String> {
        Ok(u32::from_le_bytes(self.take(4, what)?.try_into().expect("4 bytes")))
    }
    fn u64(&mut self, what: &str) -> Result<u64, String> {
        Ok(u64::from_le_bytes(self.take(8, what)?.try_into().expect("8 bytes")))
    }
    fn f64(&mut self, what: &str) -> Result<f64, String> {
        Ok(f64::from_le_bytes(self.take(8, what)?.try_into().expect("8 bytes")))
    }
    fn len(&mut self, count: u64, size: usize, what: &str) -> Result<usize, String> {
        let n = usize::try_from(count).map_err(|_| format!("{what}: count {count} too large"))?;
        n.checked_mul(size)
            .filter(|&b| b <= self.data.len() - self.pos)
            .ok_or_else(|| format!("{what}: {count} entries do not fit in the remaining payload"))?;
        Ok(n)
    }
}

/// Decodes a payload made by [`encode`].
///
/// # Errors
/// A description of the first problem.
pub fn decode(data: &[u8]) -> Result<Precomputed, String> {
    let mut r = Reader { data, pos: 0 };
    let resolution = r.u32("resolution")? as usize;
    let supersampling = r.u32("supersampling")? as usize;
    let mode = match r.u8("mode")? {
        0 => CandidateMode::Image,
        1 => CandidateMode::Exact,
        m => return Err(format!("unknown candidate mode {m}")),
    };
    let sh_order = r.u32("sh_order")? as usize;
    let threshold = r.f64("threshold")?;
    let min_texels = r.u32("min_texels")? as usize;
    let max_depth = r.u32("max_depth")? as usize;
    let snap = r.f64("snap")?;
    let edges = EdgeSettings {
        max_candidates: r.u32("max_candidates")? as usize,
        theta_bins: r.u32("theta_bins")? as usize,
        vote_spread: r.u32("vote_spread")? as usize,
        min_votes: r.u32("min_votes")?,
    };
    let settings = PrecomputeSettings {
        resolution,
        supersampling,
        tree: TreeSettings { threshold, min_texels, max_depth, snap, edges },
        mode,
        sh_order,
    };
    let stats = PrecomputeStats { rays: r.u64("rays")?, split_faces: r.u64("split_faces")? };
    let nv = r.u64("vertex count")?;
    let nn = r.u64("node count")?;
    let nn = r.len(nn, 16, "nodes")?;
    let nodes: Vec<Node> = r
        .take(nn * 16, "nodes")?
        .chunks_exact(16)
        .map(|c| {
            let f = |k: usize| f32::from_le_bytes(c[4 * k..4 * k + 4].try_into().expect("4 bytes"));
            Node { data: [f(0), f(1), f(2)], link: u32::from_le_bytes(c[12..16].try_into().expect("4 bytes")) }
        })
        .collect();
    let nroots = r.len(nv.saturating_mul(6), 4, "roots")?;
    let roots: Vec<u32> = r
        .take(nroots * 4, "roots")?
        .chunks_exact(4)
        .map(|c| u32::from_le_bytes(c.try_into().expect("4 bytes")))
        .collect();
    let trees = Bspvt::from_parts(nodes, roots)?;
    let stored = r.u32("SH order")? as usize;
    let sh = if stored == 0 {
        None
    } else {
        let n = r.len(nv.saturating_mul((stored * stored) as u64), 4, "SH coefficients")?;
        let c: Vec<f32> = r
            .take(n * 4, "SH coefficients")?
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes(c.try_into().expect("4 bytes")))
            .collect();
        Some(ShVisibility::from_parts(stored, c)?)
    };
    if r.pos != data.len() {
        return Err(format!("{} trailing bytes", data.len() - r.pos));
    }
    Ok(Precomputed { settings, trees, sh, stats })
}

/// Writes `pre` atomically to `path`, keyed by the geometry hash.
///
/// # Errors
/// If the file cannot be written.
pub fn write_bspvt_cache(path: &Path, pre: &Precomputed, geometry: &[u8; 32]) -> Result<(), BspvtCacheError> {
    write_cache(path, BSPVT_CACHE_KIND, BSPVT_CACHE_VERSION, geometry, &encode(pre))?;
    Ok(())
}

/// Reads a cache, rejecting it unless kind, version and the geometry hash
/// match and, if `expected` is given, the stored settings equal it — except
/// that a stored SH visibility order above the expected one is accepted
/// (lower orders are prefixes of the coefficient vector, `k = l² + l + m`).
///
/// # Errors
/// Missing, stale, foreign, corrupted or malformed files.
pub fn read_bspvt_cache(
    path: &Path,
    geometry: &[u8; 32],
    expected: Option<&PrecomputeSettings>,
) -> Result<Precomputed, BspvtCacheError> {
    let data = read_cache(path, BSPVT_CACHE_KIND, BSPVT_CACHE_VERSION, geometry)?;
    let pre = decode(&data).map_err(|reason| BspvtCacheError::Malformed { path: path.to_path_buf(), reason })?;
    if let Some(e) = expected
        && !settings_serve(&pre.settings, e)
    {
        return Err(BspvtCacheError::SettingsMismatch {
            path: path.to_path_buf(),
            stored: describe_settings(&pre.settings),
            expected: describe_settings(e),
        });
    }
    Ok(pre)
}

/// Whether a cache precomputed with `stored` serves a request for `expected`:
/// identical settings, but any SH visibility order ≥ the expected one.
#[must_use]
pub fn settings_serve(stored: &PrecomputeSettings, expected: &PrecomputeSettings) -> bool {
    stored.sh_order >= expected.sh_order && PrecomputeSettings { sh_order: expected.sh_order, ..*stored } == *expected
}

/// One-line human description of the settings.
#[must_use]
pub fn describe_settings(s: &PrecomputeSettings) -> String {
    format!(
        "R={} supersampling={} mode={} τ={} n_min={} d_max={} ε0={} K={} sh_order={}",
        s.resolution,
        s.supersampling,
        s.mode.name(),
        s.tree.threshold,
        s.tree.min_texels,
        s.tree.max_depth,
        s.tree.snap,
        s.tree.edges.max_candidates,
        s.sh_order
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use polylight_core::progress::NoProgress;
    use polylight_core::visibility::{Occluder, VertexInput, precompute};

    /// Blocks a cone around +z+x: enough structure for non-trivial trees.
    struct Cone;
    impl Occluder for Cone {
        fn occluded(&self, _o: DVec3, d: DVec3) -> bool {
            d.normalize().dot(DVec3::new(0.6, 0.0, 0.8)) > 0.9
        }
    }

    fn sample(sh_order: usize) -> (Precomputed, [u8; 32]) {
        let origins = vec![DVec3::ZERO, DVec3::X];
        let normals = vec![DVec3::Z, DVec3::new(0.0, 0.6, 0.8)];
        let settings = PrecomputeSettings { resolution: 12, sh_order, ..Default::default() };
        let pre =
            precompute(&Cone, VertexInput { origins: &origins, normals: &normals }, &settings, &NoProgress).unwrap();
        (pre, geometry_hash(&origins, &normals, &[[0, 1, 0]]))
    }

    #[test]
    fn round_trip_with_and_without_sh() {
        let dir = tempfile::tempdir().unwrap();
        for order in [0, 4] {
            let (pre, h) = sample(order);
            assert!(pre.trees.nodes().len() > 12);
            let p = dir.path().join(format!("c{order}.bspvt"));
            write_bspvt_cache(&p, &pre, &h).unwrap();
            let back = read_bspvt_cache(&p, &h, Some(&pre.settings)).unwrap();
            assert_eq!(read_bspvt_cache(&p, &h, None).unwrap(), pre);
            assert_eq!(back, pre);
        }
    }

    #[test]
    fn stale_and_malformed_caches_are_rejected() {
        let dir = tempfile::tempdir().unwrap();
        let (pre, h) = sample(0);
        let p = dir.path().join("c.bspvt");
        write_bspvt_cache(&p, &pre, &h).unwrap();
        // Required settings differ → stale by settings.
        let mut s2 = pre.settings;
        s2.tree.threshold *= 2.0;
        let e = read_bspvt_cache(&p, &h, Some(&s2)).unwrap_err();
        assert!(matches!(e, BspvtCacheError::SettingsMismatch { .. }), "{e}");
        assert!(e.to_string().contains("recompute"), "{e}");
        // A higher stored SH order serves a lower request, not the reverse.
        let (pre8, h8) = sample(8);
        write_bspvt_cache(&p, &pre8, &h8).unwrap();
        let lower = PrecomputeSettings { sh_order: 4, ..pre8.settings };
        assert_eq!(read_bspvt_cache(&p, &h8, Some(&lower)).unwrap(), pre8);
        let higher = PrecomputeSettings { sh_order: 9, ..pre8.settings };
        let e = read_bspvt_cache(&p, &h8, Some(&higher)).unwrap_err();
        assert!(matches!(e, BspvtCacheError::SettingsMismatch { .. }), "{e}");
        write_bspvt_cache(&p, &pre, &h).unwrap();
        // Other geometry → stale.
        let g2 = geometry_hash(&[DVec3::ZERO, DVec3::Y], &[DVec3::Z, DVec3::new(0.0, 0.6, 0.8)], &[[0, 1, 0]]);
        assert!(matches!(read_bspvt_cache(&p, &g2, None), Err(BspvtCacheError::Cache(CacheError::Stale { .. }))));
        // A payload with a dangling link decodes to an error, not a panic.
        let mut bytes = encode(&pre);
        bytes.truncate(bytes.len() - 3);
        assert!(decode(&bytes).is_err());
        let mut bad = encode(&pre);
        let off = 4 + 4 + 1 + 4 + 8 + 4 + 4 + 8 + 16 + 16 + 16;
        // First node's link → far out of range (node 0 is a root; make it internal with a bad link).
        bad[off + 12..off + 16].copy_from_slice(&0x7fff_fff0u32.to_le_bytes());
        assert!(decode(&bad).unwrap_err().contains("links"), "{:?}", decode(&bad).err());
    }
}
