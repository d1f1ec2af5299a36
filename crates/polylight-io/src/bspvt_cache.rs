//! Cache files of the visibility precomputation (BSPVTs + SH visibility),
//! in the versioned container of [`crate::cache`].
//!
//! A file covers the points `[start, end)` of a scene's `total` shading
//! points, and is keyed by everything those trees depend on
//! ([`VisibilityKey`]): the precomputation settings, a hash of the
//! **occluding geometry** (every triangle; lights are not occluders), and
//! hashes of the points' ray origins and normals **per chunk** of
//! [`POINT_HASH_CHUNK`] points. So a file made for other settings, other
//! geometry or other points is rejected with a message saying which of them
//! differs; shards of one scene whose ranges start at chunk boundaries have
//! keys that concatenate to the key of the whole range, which is what makes
//! merged shards byte-identical to an unsharded run.
//!
//! Payload (little-endian, version [`BSPVT_CACHE_VERSION`]):
//!
//! ```text
//! header_len u64, header (JSON: key, node count, SH order, stats), zero padding to 16
//! nodes      nodes × 16 bytes  — `PlaneNode` as in memory (3 × f32, u32 link)
//! roots      6·(end − start) × u32, zero padding to 16
//! sh         points·order² × f32 (absent when order = 0)
//! shading    (refined caches only) refined points: positions, normals
//!            (3 × f64 each), extents (f64), barycentrics (2 × f64),
//!            triangles, materials (u32 each); then every shading triangle:
//!            corners (3 × u32), parent (u32), corner barycentrics (6 × f64)
//! planes     per plane layer (`polylight_core::visibility::light_plane`;
//!            its plane and sizes in the header): nodes, roots of every
//!            point, zero padding to 16, SH visibility
//! ```
//!
//! `points` is `end − start` plus, for a refined cache, the refined points
//! (their trees follow the input points'). A refined cache covers the whole
//! scene; its key records the refinement settings, and its point hashes are
//! those of the input points (the refined points follow from them, the
//! settings and the trees).
//!
//! Arrays are stored exactly as in memory (`bytemuck`), 16-byte aligned. A
//! large cache is memory-mapped ([`crate::cache::read_cache_any_inputs`])
//! and its trees and SH visibility are used where they lie in the map
//! (`polylight_core::storage::Slab`), so loading copies nothing; every
//! array is still validated before use.

use crate::cache::{
    CacheError, InputHasher, Payload, cache_bytes, hex, parse_cache_any_inputs, read_cache_any_inputs, write_cache,
};
use glam::DVec3;
use polylight_core::mesh::refine::RefineSettings;
use polylight_core::mesh::{RefinedPoint, ShadingParts};
use polylight_core::storage::{ByteSource, Slab};
use polylight_core::visibility::bspvt::Bspvt;
use polylight_core::visibility::light_plane::{LIGHT_PLANE_VERSION, LightPlane, PlaneLayer};
use polylight_core::visibility::precompute::PRECOMPUTE_VERSION;
use polylight_core::visibility::{PrecomputeSettings, PrecomputeStats, Precomputed, ShVisibility};
use polylight_math::sphere::PlaneNode;
use serde::{Deserialize, Serialize};
use std::ops::Range;
use std::path::{Path, PathBuf};

/// Cache kind tag.
pub const BSPVT_CACHE_KIND: &[u8; 8] = b"BSPVT\0\0\0";

/// Payload format version; bump on any layout or semantic change. Format 6:
/// the key's tree settings carry `refine_steps` (boundary refinement,
/// `polylight_core::visibility::boundary`), and the default settings build
/// other trees than format 5's, so every older file is refused by version.
/// Format 7: the container's checksum is XXH3-128 (`crate::cache`), and
/// large files are memory-mapped (the layout was already aligned for it).
/// Format 8: the key has no light hash and its refinement settings no
/// minimum edge or light fraction (a light-aware criterion that nothing
/// used). Format 9: plane layers (visibility that stops at a light's
/// plane) after the shading mesh, and tessellation in the refinement
/// settings.
pub const BSPVT_CACHE_VERSION: u32 = 9;

/// Points per entry of [`VisibilityKey::points`]: shards start at multiples
/// of it ([`shard_range`]), so their keys concatenate to the key of the
/// whole range (format 5; 4096 before, which made shards coarse).
pub const POINT_HASH_CHUNK: usize = 256;

/// Why a BSPVT cache cannot be read or written.
#[derive(Debug, thiserror::Error)]
pub enum BspvtCacheError {
    /// Container-level problem (missing, wrong version, corrupted).
    #[error(transparent)]
    Cache(#[from] CacheError),
    /// The payload does not decode.
    #[error("{path}: malformed BSPVT payload: {reason}")]
    Malformed {
        /// The cache file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// Made from other inputs than required.
    #[error("{path} is stale: {reason}; recompute it")]
    Stale {
        /// The cache file.
        path: PathBuf,
        /// Which input differs, with the stored and the expected value.
        reason: String,
    },
}

/// Everything a visibility cache depends on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VisibilityKey {
    /// The precomputation settings.
    pub settings: PrecomputeSettings,
    /// The refinement of the shading mesh, if any.
    pub refine: Option<RefineSettings>,
    /// Versions of the algorithms that made the file:
    /// `[PRECOMPUTE_VERSION, REFINE_VERSION]` (0 for an unrefined file).
    pub versions: [u32; 2],
    /// SHA-256 (hex) of the occluding geometry ([`occluder_hash`]).
    pub occluders: String,
    /// Number of shading points of the scene.
    pub total: usize,
    /// First point covered.
    pub start: usize,
    /// One past the last point covered.
    pub end: usize,
    /// SHA-256 (hex) of the ray origins and normals of each chunk of
    /// [`POINT_HASH_CHUNK`] points of `[start, end)`, chunks counted from
    /// `start`.
    pub points: Vec<String>,
}

impl VisibilityKey {
    /// The key of points `range` of the scene whose shading points have ray
    /// origins `origins` and normals `normals` (all points, not only the
    /// range), occluding geometry hash `occluders`, and `settings`.
    ///
    /// # Panics
    /// If `range` is outside the points or the slices differ in length.
    #[must_use]
    pub fn new(
        settings: PrecomputeSettings,
        occluders: [u8; 32],
        origins: &[DVec3],
        normals: &[DVec3],
        range: Range<usize>,
    ) -> Self {
        assert_eq!(origins.len(), normals.len(), "one normal per origin");
        assert!(range.start <= range.end && range.end <= origins.len(), "range {range:?} of {}", origins.len());
        let points = (range.start..range.end)
            .step_by(POINT_HASH_CHUNK)
            .map(|c| {
                let r = c..(c + POINT_HASH_CHUNK).min(range.end);
                let bytes = |v: &[DVec3]| -> Vec<u8> {
                    v.iter().flat_map(|p| p.to_array()).flat_map(f64::to_le_bytes).collect()
                };
                let h = InputHasher::new()
                    .bytes("origins", &bytes(&origins[r.clone()]))
                    .bytes("normals", &bytes(&normals[r]))
                    .finish();
                hex(&h)
            })
            .collect();
        Self {
            settings,
            refine: None,
            versions: [PRECOMPUTE_VERSION, 0],
            occluders: hex(&occluders),
            total: origins.len(),
            start: range.start,
            end: range.end,
            points,
        }
    }

    /// The points covered.
    #[must_use]
    pub fn range(&self) -> Range<usize> {
        self.start..self.end
    }

    /// Whether a cache with this (stored) key serves a request for
    /// `expected`; otherwise which input differs. A stored SH visibility
    /// order above the expected one serves (lower orders are prefixes of the
    /// coefficient vector, `k = l² + l + m`).
    ///
    /// # Errors
    /// The reason, naming the stored and the expected value.
    pub fn serves(&self, expected: &Self) -> Result<(), String> {
        let (s, e) = (&self.settings, &expected.settings);
        if s.sh_order < e.sh_order || (PrecomputeSettings { sh_order: e.sh_order, ..*s }) != *e {
            return Err(format!("precomputed with {s}, but {e} is required"));
        }
        if self.versions != expected.versions {
            return Err(format!(
                "made by precomputation/refinement versions {:?}, this polylight has {:?}",
                self.versions, expected.versions
            ));
        }
        if self.refine != expected.refine {
            let show = |r: &Option<RefineSettings>| {
                r.map_or("no refinement".to_string(), |r| {
                    format!("refinement to {} points at D > {} sr", r.max_points, r.threshold)
                })
            };
            return Err(format!("made with {}, but {} is required", show(&self.refine), show(&expected.refine)));
        }
        if self.occluders != expected.occluders {
            return Err(format!(
                "made for other occluding geometry (hash {}…, the scene's is {}…)",
                &self.occluders[..12],
                &expected.occluders[..12]
            ));
        }
        if (self.total, self.start, self.end) != (expected.total, expected.start, expected.end) {
            return Err(format!(
                "covers points {}..{} of {}, but {}..{} of {} are required",
                self.start, self.end, self.total, expected.start, expected.end, expected.total
            ));
        }
        if let Some(c) = self.points.iter().zip(&expected.points).position(|(a, b)| a != b) {
            let first = self.start + c * POINT_HASH_CHUNK;
            return Err(format!(
                "made for other shading points: points {first}..{} moved or turned",
                (first + POINT_HASH_CHUNK).min(self.end)
            ));
        }
        Ok(())
    }
}

/// The points of shard `k` of `n` of a scene with `total` points: whole
/// chunks of [`POINT_HASH_CHUNK`] points, split as evenly as possible.
///
/// # Panics
/// If `n == 0` or `k >= n`.
#[must_use]
pub fn shard_range(k: usize, n: usize, total: usize) -> Range<usize> {
    assert!(k < n, "shard {k} of {n}");
    let chunks = total.div_ceil(POINT_HASH_CHUNK);
    let at = |i: usize| (i * chunks / n * POINT_HASH_CHUNK).min(total);
    at(k)..at(k + 1)
}

/// Joins the caches of shards that together cover a scene's points into the
/// cache of the whole — the same bytes as one unsharded run, since every
/// point's trees depend on that point alone and the keys' chunk hashes
/// concatenate.
///
/// # Errors
/// Parts from other settings, geometry, versions or scenes, refined parts,
/// or parts that overlap or leave points out.
pub fn merge_parts(mut parts: Vec<(PathBuf, Decoded)>) -> Result<(Precomputed, VisibilityKey), String> {
    parts.sort_by_key(|(_, (_, k, ..))| k.start);
    let Some((first_path, (_, first, ..))) = parts.first() else { return Err("no parts to merge".into()) };
    let first = first.clone();
    let mut end = 0;
    for (path, (_, key, shading, planes)) in &parts {
        let p = path.display();
        if shading.is_some() || key.refine.is_some() {
            return Err(format!("{p} is a refined cache; refinement runs after merging"));
        }
        if !planes.is_empty() {
            return Err(format!("{p} has plane layers; they are computed after merging"));
        }
        if key.settings != first.settings || key.versions != first.versions {
            return Err(format!(
                "{p} was precomputed with {}, {} with {}",
                key.settings,
                first_path.display(),
                first.settings
            ));
        }
        if key.occluders != first.occluders || key.total != first.total {
            return Err(format!("{p} is of another scene (geometry or point count) than {}", first_path.display()));
        }
        if key.start != end {
            return Err(if key.start < end {
                format!(
                    "{p} covers points {}..{}, which overlap the previous part (ending at {end})",
                    key.start, key.end
                )
            } else {
                format!("points {end}..{} are in no part (next part {p} starts at {})", key.start, key.start)
            });
        }
        if key.start % POINT_HASH_CHUNK != 0 {
            return Err(format!("{p} starts at point {}, not at a shard boundary", key.start));
        }
        end = key.end;
    }
    if end != first.total {
        return Err(format!("points {end}..{} are in no part", first.total));
    }
    let mut points = Vec::new();
    let mut merged: Option<Precomputed> = None;
    for (_, (pre, key, ..)) in parts {
        points.extend(key.points);
        match &mut merged {
            None => merged = Some(pre),
            Some(m) => m.append(&pre)?,
        }
    }
    let key = VisibilityKey { start: 0, end: first.total, points, ..first };
    let mut merged = merged.expect("at least one part");
    // A single part would otherwise stay a view into that part's file (a
    // memory map): the merged result owns its arrays, whatever happens to
    // the parts' files later.
    merged.make_owned();
    Ok((merged, key))
}

/// SHA-256 of the occluding geometry: every vertex position and triangle
/// (normals do not occlude).
#[must_use]
pub fn occluder_hash(positions: &[DVec3], triangles: &[[u32; 3]]) -> [u8; 32] {
    let p: Vec<u8> = positions.iter().flat_map(|p| p.to_array()).flat_map(f64::to_le_bytes).collect();
    let t: Vec<u8> = triangles.iter().flatten().flat_map(|i| i.to_le_bytes()).collect();
    InputHasher::new().bytes("positions", &p).bytes("triangles", &t).finish()
}

/// The JSON header of the payload.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Header {
    key: VisibilityKey,
    nodes: usize,
    sh_order: usize,
    stats: PrecomputeStats,
    /// Refined points (their trees follow the input points').
    refined_points: usize,
    /// Shading triangles stored (0 for an unrefined cache).
    shading_triangles: usize,
    /// Plane layers, in storage order.
    planes: Vec<PlaneHeader>,
}

/// A plane layer in the header: its plane and array sizes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct PlaneHeader {
    /// `LIGHT_PLANE_VERSION` of the code that made it (layers of another
    /// version are dropped on reading, and made again).
    version: u32,
    normal: [f64; 3],
    offset: f64,
    size: f64,
    two_sided: bool,
    nodes: usize,
    sh_order: usize,
    stats: PrecomputeStats,
}

fn pad16(b: &mut Vec<u8>) {
    b.resize(b.len().next_multiple_of(16), 0);
}

/// Serialises `pre`, which covers `key`'s points and, with `shading`, the
/// refined points after them (see module docs).
///
/// # Panics
/// If `pre` does not cover exactly those points.
#[must_use]
pub fn encode(
    pre: &Precomputed,
    key: &VisibilityKey,
    shading: Option<&ShadingParts>,
    planes: &[PlaneLayer],
) -> Vec<u8> {
    let refined = shading.map_or(0, |s| s.refined.len());
    let count = key.end - key.start + refined;
    assert_eq!(pre.trees.num_vertices(), count, "trees for {} points, key for {count}", pre.trees.num_vertices());
    for p in planes {
        assert_eq!(p.visibility.trees.num_vertices(), count, "a plane layer of other points");
    }
    let sh_order = pre.sh.as_ref().map_or(0, ShVisibility::order);
    let header = Header {
        key: key.clone(),
        nodes: pre.trees.nodes().len(),
        sh_order,
        stats: pre.stats,
        refined_points: refined,
        shading_triangles: shading.map_or(0, |s| s.triangles.len()),
        planes: planes
            .iter()
            .map(|p| PlaneHeader {
                version: LIGHT_PLANE_VERSION,
                normal: p.plane.normal.to_array(),
                offset: p.plane.offset,
                size: p.plane.size,
                two_sided: p.plane.two_sided,
                nodes: p.visibility.trees.nodes().len(),
                sh_order: p.visibility.sh.as_ref().map_or(0, ShVisibility::order),
                stats: p.visibility.stats,
            })
            .collect(),
    };
    let json = serde_json::to_vec(&header).expect("the header serialises");
    let mut b =
        Vec::with_capacity(64 + json.len() + pre.trees.nodes().len() * 16 + count * (24 + 4 * sh_order * sh_order));
    b.extend_from_slice(&(json.len() as u64).to_le_bytes());
    b.extend_from_slice(&json);
    pad16(&mut b);
    write_trees(&mut b, pre);
    if let Some(s) = shading {
        let vecs = |v: &[DVec3]| -> Vec<f64> { v.iter().flat_map(|p| p.to_array()).collect() };
        b.extend_from_slice(bytemuck::cast_slice(&vecs(&s.positions)));
        b.extend_from_slice(bytemuck::cast_slice(&vecs(&s.normals)));
        b.extend_from_slice(bytemuck::cast_slice(&s.extents));
        let bary: Vec<[f64; 2]> = s.refined.iter().map(|r| r.barycentric).collect();
        b.extend_from_slice(bytemuck::cast_slice(&bary));
        let tris: Vec<u32> = s.refined.iter().map(|r| r.triangle).collect();
        b.extend_from_slice(bytemuck::cast_slice(&tris));
        b.extend_from_slice(bytemuck::cast_slice(&s.materials));
        b.extend_from_slice(bytemuck::cast_slice(&s.triangles));
        b.extend_from_slice(bytemuck::cast_slice(&s.parents));
        b.extend_from_slice(bytemuck::cast_slice(&s.corners));
    }
    for p in planes {
        pad16(&mut b);
        write_trees(&mut b, &p.visibility);
    }
    b
}

/// The nodes, the roots (zero padding to 16) and the SH visibility of `pre`
/// (read back by [`read_trees`]).
fn write_trees(b: &mut Vec<u8>, pre: &Precomputed) {
    b.extend_from_slice(bytemuck::cast_slice(pre.trees.nodes()));
    b.extend_from_slice(bytemuck::cast_slice(pre.trees.roots()));
    pad16(b);
    if let Some(sh) = &pre.sh {
        b.extend_from_slice(bytemuck::cast_slice(sh.raw()));
    }
}

/// What [`write_trees`] wrote for `count` points, `nodes` nodes and SH
/// visibility of `sh_order`; `what` prefixes the arrays' names in errors.
fn read_trees(
    r: &mut Reader<'_>,
    nodes: usize,
    sh_order: usize,
    count: usize,
    what: &str,
) -> Result<(Bspvt, Option<ShVisibility>), String> {
    // Never allocate more than the file holds.
    let nodes: Slab<PlaneNode> = r.slab(nodes, &format!("{what}nodes"))?;
    let roots: Slab<u32> = r.slab(count.checked_mul(6).ok_or("root count overflows")?, &format!("{what}roots"))?;
    r.align16()?;
    let trees = Bspvt::from_parts(nodes, roots)?;
    Ok((trees, read_sh(r, sh_order, count)?))
}

/// A bounds-checked cursor over the payload.
struct Reader<'a> {
    data: &'a [u8],
    pos: usize,
    /// The buffer (or file map) `data` lies in and its offset there, when
    /// arrays may be viewed in place rather than copied.
    shared: Option<(&'a ByteSource, usize)>,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize, what: &str) -> Result<&'a [u8], String> {
        let end = self.pos.checked_add(n).filter(|&e| e <= self.data.len()).ok_or_else(|| {
            format!("truncated: {what} needs {n} bytes at offset {}, {} remain", self.pos, self.data.len() - self.pos)
        })?;
        let s = &self.data[self.pos..end];
        self.pos = end;
        Ok(s)
    }

    fn align16(&mut self) -> Result<(), String> {
        let pad = self.pos.next_multiple_of(16) - self.pos;
        self.take(pad, "padding").map(|_| ())
    }

    /// The bytes of `n` values of `T`.
    fn take_values<T: bytemuck::Pod>(&mut self, n: usize, what: &str) -> Result<&'a [u8], String> {
        let bytes = n.checked_mul(size_of::<T>()).ok_or_else(|| format!("{what}: {n} entries overflow"))?;
        self.take(bytes, what)
    }

    /// `n` plain-old-data values, copied into an aligned vector.
    fn array<T: bytemuck::Pod>(&mut self, n: usize, what: &str) -> Result<Vec<T>, String> {
        Ok(bytemuck::pod_collect_to_vec(self.take_values::<T>(n, what)?))
    }

    /// `n` plain-old-data values, viewed where they lie when the payload is
    /// shared and they are aligned there, copied otherwise.
    fn slab<T: bytemuck::Pod>(&mut self, n: usize, what: &str) -> Result<Slab<T>, String> {
        let start = self.pos;
        let bytes = self.take_values::<T>(n, what)?;
        let view = self.shared.and_then(|(source, base)| Slab::shared(source, base + start, n));
        Ok(view.unwrap_or_else(|| bytemuck::pod_collect_to_vec(bytes).into()))
    }
}

fn decode_header(data: &[u8]) -> Result<(Header, usize), String> {
    let mut r = Reader { data, pos: 0, shared: None };
    let len = u64::from_le_bytes(r.take(8, "header length")?.try_into().expect("8 bytes"));
    let len = usize::try_from(len).map_err(|_| format!("header length {len} is absurd"))?;
    let header: Header = serde_json::from_slice(r.take(len, "header")?).map_err(|e| format!("header: {e}"))?;
    r.align16()?;
    let k = &header.key;
    if !(k.start <= k.end && k.end <= k.total) || k.points.len() != (k.end - k.start).div_ceil(POINT_HASH_CHUNK) {
        return Err(format!(
            "inconsistent point range {}..{} of {} ({} chunk hashes)",
            k.start,
            k.end,
            k.total,
            k.points.len()
        ));
    }
    Ok((header, r.pos))
}

/// A decoded cache: the precomputation, its key, (refined caches) the
/// shading mesh's parts, and the plane layers.
pub type Decoded = (Precomputed, VisibilityKey, Option<ShadingParts>, Vec<PlaneLayer>);

/// Parses a payload (see module docs).
///
/// # Errors
/// A description of the first inconsistency: truncation, bad header, a
/// tree link or root out of range, non-finite data, trailing bytes.
pub fn decode(data: &[u8]) -> Result<Decoded, String> {
    decode_in(data, None)
}

/// [`decode`], viewing the trees and SH visibility in `shared` (the buffer
/// or file map `data` lies in, and its offset there) where they are aligned
/// instead of copying them.
fn decode_in(data: &[u8], shared: Option<(&ByteSource, usize)>) -> Result<Decoded, String> {
    let (header, pos) = decode_header(data)?;
    decode_body(data, header, pos, shared)
}

/// The arrays after the header (`header` decoded from `data`, ending at
/// byte `pos`).
fn decode_body(
    data: &[u8],
    header: Header,
    pos: usize,
    shared: Option<(&ByteSource, usize)>,
) -> Result<Decoded, String> {
    let mut r = Reader { data, pos, shared };
    let refined = header.refined_points;
    if (refined > 0) != header.key.refine.is_some() || (refined > 0) != (header.shading_triangles > 0) {
        return Err(format!("{refined} refined points but refinement {:?}", header.key.refine));
    }
    let count = (header.key.end - header.key.start).checked_add(refined).ok_or("point count overflows")?;
    let (trees, sh) = read_trees(&mut r, header.nodes, header.sh_order, count, "")?;
    let shading = if refined == 0 {
        None
    } else {
        let vecs = |v: Vec<f64>| -> Vec<DVec3> { v.chunks_exact(3).map(|c| DVec3::new(c[0], c[1], c[2])).collect() };
        let n3 = refined.checked_mul(3).ok_or("refined point count overflows")?;
        let positions = vecs(r.array(n3, "refined positions")?);
        let normals = vecs(r.array(n3, "refined normals")?);
        let extents: Vec<f64> = r.array(refined, "refined extents")?;
        let bary: Vec<[f64; 2]> = r.array(refined, "refined barycentrics")?;
        let tris: Vec<u32> = r.array(refined, "refined parents")?;
        let materials: Vec<u32> = r.array(refined, "refined materials")?;
        let nt = header.shading_triangles;
        let triangles: Vec<[u32; 3]> = r.array(nt, "shading triangles")?;
        let parents: Vec<u32> = r.array(nt, "shading parents")?;
        let corners: Vec<[[f64; 2]; 3]> = r.array(nt, "shading corners")?;
        let refined = tris.into_iter().zip(bary).map(|(triangle, barycentric)| RefinedPoint { triangle, barycentric });
        Some(ShadingParts {
            positions,
            normals,
            materials,
            extents,
            refined: refined.collect(),
            triangles,
            parents,
            corners,
        })
    };
    let mut planes = Vec::with_capacity(header.planes.len());
    for (k, p) in header.planes.iter().enumerate() {
        r.align16()?;
        let (trees, sh) =
            read_trees(&mut r, p.nodes, p.sh_order, count, "plane ").map_err(|e| format!("plane layer {k}: {e}"))?;
        let normal = DVec3::from_array(p.normal);
        if !(normal.is_finite()
            && (normal.length() - 1.0).abs() < 1e-9
            && p.offset.is_finite()
            && p.size.is_finite()
            && p.size > 0.0)
        {
            return Err(format!(
                "plane layer {k}: plane {:?} · p = {} (size {}) is not a plane",
                p.normal, p.offset, p.size
            ));
        }
        if p.version != LIGHT_PLANE_VERSION {
            continue; // made by other code: computed again when needed
        }
        let plane = LightPlane { normal, offset: p.offset, size: p.size, two_sided: p.two_sided };
        let visibility = Precomputed { settings: header.key.settings, trees, sh, stats: p.stats };
        planes.push(PlaneLayer { plane, visibility });
    }
    if r.pos != data.len() {
        return Err(format!("{} trailing bytes", data.len() - r.pos));
    }
    let pre = Precomputed { settings: header.key.settings, trees, sh, stats: header.stats };
    Ok((pre, header.key, shading, planes))
}

/// The SH visibility of `count` points at `order` (none at order 0).
fn read_sh(r: &mut Reader<'_>, order: usize, count: usize) -> Result<Option<ShVisibility>, String> {
    if order == 0 {
        return Ok(None);
    }
    let n2 = order.checked_mul(order).ok_or("SH order overflows")?;
    let c: Slab<f32> = r.slab(count.checked_mul(n2).ok_or("SH size overflows")?, "SH visibility")?;
    if let Some(k) = c.iter().position(|x| !x.is_finite()) {
        return Err(format!("SH visibility coefficient {k} is not finite"));
    }
    Ok(Some(ShVisibility::from_parts(order, c)?))
}

/// Writes `pre` (covering `key`'s points, and the refined points of
/// `shading`) atomically to `path`.
///
/// # Errors
/// If the file cannot be written.
pub fn write_bspvt_cache(
    path: &Path,
    pre: &Precomputed,
    key: &VisibilityKey,
    shading: Option<&ShadingParts>,
    planes: &[PlaneLayer],
) -> Result<(), BspvtCacheError> {
    write_cache(path, BSPVT_CACHE_KIND, BSPVT_CACHE_VERSION, &key_hash(key), &encode(pre, key, shading, planes))?;
    Ok(())
}

/// The bytes of the file [`write_bspvt_cache`] writes, in memory.
#[must_use]
pub fn bspvt_cache_bytes(
    pre: &Precomputed,
    key: &VisibilityKey,
    shading: Option<&ShadingParts>,
    planes: &[PlaneLayer],
) -> Vec<u8> {
    cache_bytes(BSPVT_CACHE_KIND, BSPVT_CACHE_VERSION, &key_hash(key), &encode(pre, key, shading, planes))
}

/// The container's input hash of a file with `key`.
fn key_hash(key: &VisibilityKey) -> [u8; 32] {
    InputHasher::new().bytes("key", &serde_json::to_vec(key).expect("the key serialises")).finish()
}

/// Reads a cache and its key, rejecting it unless kind, version and checksum
/// are right and, if `expected` is given, the stored key serves it
/// ([`VisibilityKey::serves`]).
///
/// # Errors
/// Missing, stale, foreign, corrupted or malformed files.
pub fn read_bspvt_cache(path: &Path, expected: Option<&VisibilityKey>) -> Result<Decoded, BspvtCacheError> {
    read_bspvt_cache_checked(path, serves(expected))
}

/// The staleness test of an optional expected key: the stored key must
/// serve it ([`VisibilityKey::serves`]); none expected, anything goes.
fn serves(expected: Option<&VisibilityKey>) -> impl FnOnce(&VisibilityKey) -> Result<(), String> + '_ {
    move |stored| expected.map_or(Ok(()), |e| stored.serves(e))
}

/// [`read_bspvt_cache`] with the staleness test `check` given the stored
/// key (from the header, before any array is decoded): for a caller whose
/// expected key depends on the stored one, e.g. on its settings. The file
/// is read (or mapped) and checksummed once. An `Err(reason)` of `check`
/// becomes [`BspvtCacheError::Stale`].
///
/// # Errors
/// Missing, stale, foreign, corrupted or malformed files.
pub fn read_bspvt_cache_checked(
    path: &Path,
    check: impl FnOnce(&VisibilityKey) -> Result<(), String>,
) -> Result<Decoded, BspvtCacheError> {
    let (_, data) = read_cache_any_inputs(path, BSPVT_CACHE_KIND, BSPVT_CACHE_VERSION)?;
    decode_checked(&data, path, check)
}

/// [`read_bspvt_cache`] of a file already in memory (`data`, as
/// [`bspvt_cache_bytes`] made it); `name` stands for its path in errors.
///
/// # Errors
/// Stale, foreign, corrupted or malformed data.
pub fn parse_bspvt_cache(
    data: Vec<u8>,
    name: &Path,
    expected: Option<&VisibilityKey>,
) -> Result<Decoded, BspvtCacheError> {
    let (_, data) = parse_cache_any_inputs(data, name, BSPVT_CACHE_KIND, BSPVT_CACHE_VERSION)?;
    decode_checked(&data, name, serves(expected))
}

fn decode_checked(
    data: &Payload,
    path: &Path,
    check: impl FnOnce(&VisibilityKey) -> Result<(), String>,
) -> Result<Decoded, BspvtCacheError> {
    let malformed = |reason: String| BspvtCacheError::Malformed { path: path.to_path_buf(), reason };
    // Judge staleness from the header before decoding (and allocating) the
    // arrays; the header is parsed once.
    let (header, pos) = decode_header(data).map_err(malformed)?;
    check(&header.key).map_err(|reason| BspvtCacheError::Stale { path: path.to_path_buf(), reason })?;
    decode_body(data, header, pos, Some(data.source())).map_err(malformed)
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

    fn points() -> (Vec<DVec3>, Vec<DVec3>) {
        (vec![DVec3::ZERO, DVec3::X, DVec3::Y], vec![DVec3::Z, DVec3::new(0.0, 0.6, 0.8), DVec3::Z])
    }

    fn sample(sh_order: usize) -> (Precomputed, VisibilityKey) {
        let (origins, normals) = points();
        let settings = PrecomputeSettings { resolution: 12, sh_order, ..Default::default() };
        let pre =
            precompute(&Cone, VertexInput { origins: &origins, normals: &normals }, &settings, &NoProgress).unwrap();
        let key = VisibilityKey::new(settings, [7; 32], &origins, &normals, 0..3);
        (pre, key)
    }

    #[test]
    fn round_trip_with_and_without_sh() {
        let dir = tempfile::tempdir().unwrap();
        for order in [0, 4] {
            let (pre, key) = sample(order);
            assert!(pre.trees.nodes().len() > 12);
            let p = dir.path().join(format!("c{order}.bspvt"));
            write_bspvt_cache(&p, &pre, &key, None, &[]).unwrap();
            assert_eq!(read_bspvt_cache(&p, Some(&key)).unwrap(), (pre.clone(), key.clone(), None, Vec::new()));
            assert_eq!(read_bspvt_cache(&p, None).unwrap().0, pre);
            // The check sees the stored key; its refusal makes the cache stale.
            let mut seen = None;
            let (got, _, _, _) = read_bspvt_cache_checked(&p, |k| {
                seen = Some(k.clone());
                Ok(())
            })
            .unwrap();
            assert_eq!((seen.as_ref(), &got), (Some(&key), &pre));
            let e = read_bspvt_cache_checked(&p, |_| Err("not wanted".into())).unwrap_err();
            assert!(matches!(&e, BspvtCacheError::Stale { reason, .. } if reason == "not wanted"), "{e}");
        }
    }

    /// A cache larger than `MIN_MAPPED_BYTES` is memory-mapped and its
    /// arrays are used in the map: the same trees and SH visibility as the
    /// copying decoder gives, and as were written; still checked (a flipped
    /// bit in the map is refused like one in a buffer).
    #[test]
    fn large_caches_are_mapped_and_read_in_place() {
        let dir = tempfile::tempdir().unwrap();
        let (one, _) = sample(4);
        let (origins, normals) = points();
        let mut pre = one.clone();
        let (mut all_o, mut all_n) = (origins.clone(), normals.clone());
        while encode(&pre, &VisibilityKey::new(pre.settings, [7; 32], &all_o, &all_n, 0..all_o.len()), None, &[]).len()
            < crate::cache::MIN_MAPPED_BYTES as usize
        {
            pre.append(&one).unwrap();
            all_o.extend_from_slice(&origins);
            all_n.extend_from_slice(&normals);
        }
        let key = VisibilityKey::new(pre.settings, [7; 32], &all_o, &all_n, 0..all_o.len());
        let p = dir.path().join("big.bspvt");
        write_bspvt_cache(&p, &pre, &key, None, &[]).unwrap();
        let (hash, payload) = read_cache_any_inputs(&p, BSPVT_CACHE_KIND, BSPVT_CACHE_VERSION).unwrap();
        assert!(payload.is_mapped(), "{payload:?}");
        assert_eq!(hash, key_hash(&key));
        let (mapped, mapped_key, _, _) = read_bspvt_cache(&p, Some(&key)).unwrap();
        assert!(mapped.trees.is_shared() && mapped.sh.as_ref().unwrap().is_shared());
        let (copied, _, _, _) = decode(&payload).unwrap();
        assert!(!copied.trees.is_shared() && !copied.sh.as_ref().unwrap().is_shared());
        assert_eq!(mapped, copied);
        assert_eq!(mapped, pre);
        assert_eq!(mapped_key, key);
        assert_eq!(mapped.trees.stats(), pre.trees.stats());
        // Appending to mapped trees copies them first; the map stays as it was.
        let mut grown = mapped.clone();
        grown.append(&one).unwrap();
        assert!(!grown.trees.is_shared() && mapped.trees.is_shared());
        assert_eq!(grown.trees.num_vertices(), mapped.trees.num_vertices() + 3);
        drop((mapped, payload));
        let mut bytes = std::fs::read(&p).unwrap();
        let mid = bytes.len() / 2;
        bytes[mid] ^= 4;
        std::fs::write(&p, &bytes).unwrap();
        let e = read_bspvt_cache(&p, Some(&key)).unwrap_err().to_string();
        assert!(e.contains("checksum"), "{e}");
    }

    /// Arrays that are misaligned in a shared buffer are copied, aligned ones
    /// viewed; both decode to the trees written.
    #[test]
    fn misaligned_payloads_are_copied_and_decode_alike() {
        let (pre, key) = sample(4);
        let payload = encode(&pre, &key, None, &[]);
        for skip in 0..8 {
            let mut buf = vec![0u8; skip];
            buf.extend_from_slice(&payload);
            let source: ByteSource = std::sync::Arc::new(buf);
            let data = &(*source).as_ref()[skip..];
            let (got, got_key, _, _) = decode_in(data, Some((&source, skip))).unwrap();
            assert_eq!((&got, &got_key), (&pre, &key), "skip {skip}");
            let aligned = ((*source).as_ref().as_ptr() as usize + skip).is_multiple_of(16);
            if aligned {
                assert!(got.trees.is_shared() && got.sh.as_ref().unwrap().is_shared(), "skip {skip}");
            }
            if !((*source).as_ref().as_ptr() as usize + skip).is_multiple_of(4) {
                assert!(!got.trees.is_shared() && !got.sh.as_ref().unwrap().is_shared(), "skip {skip}: misaligned");
            }
        }
    }

    /// Keys written before `refine_steps` existed (its field absent) read
    /// as made without boundary refinement, the paper's trees.
    #[test]
    fn keys_without_refine_steps_read_as_unrefined() {
        let (_, key) = sample(0);
        assert_ne!(key.settings.tree.refine_steps, 0, "the default refines");
        let mut json = serde_json::to_value(&key).unwrap();
        let tree = json["settings"]["tree"].as_object_mut().unwrap();
        assert!(tree.remove("refine_steps").is_some());
        let old: VisibilityKey = serde_json::from_value(json).unwrap();
        assert_eq!(old.settings.tree.refine_steps, 0);
        let mut want = key.clone();
        want.settings.tree.refine_steps = 0;
        assert_eq!(old, want);
    }

    /// A file of an older format version (5: before boundary refinement) is
    /// refused by version, with both versions in the message.
    #[test]
    fn older_format_versions_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let (pre, key) = sample(0);
        let p = dir.path().join("old.bspvt");
        let hash = InputHasher::new().bytes("key", &serde_json::to_vec(&key).unwrap()).finish();
        write_cache(&p, BSPVT_CACHE_KIND, BSPVT_CACHE_VERSION - 1, &hash, &encode(&pre, &key, None, &[])).unwrap();
        match read_bspvt_cache(&p, Some(&key)) {
            Err(BspvtCacheError::Cache(e @ CacheError::Version { .. })) => {
                let msg = e.to_string();
                let (old, new) = (BSPVT_CACHE_VERSION - 1, BSPVT_CACHE_VERSION);
                assert!(msg.contains(&format!("version {old}")) && msg.contains(&format!("version {new}")), "{msg}");
            }
            other => panic!("{other:?}"),
        }
    }

    /// Every input of the key, changed on its own, makes the file stale with
    /// a message naming that input.
    #[test]
    fn stale_caches_say_what_changed() {
        let dir = tempfile::tempdir().unwrap();
        let (pre8, key8) = sample(8);
        let p = dir.path().join("c.bspvt");
        write_bspvt_cache(&p, &pre8, &key8, None, &[]).unwrap();
        let stale = |e: &VisibilityKey| match read_bspvt_cache(&p, Some(e)) {
            Err(BspvtCacheError::Stale { reason, .. }) => reason,
            other => panic!("{other:?}"),
        };
        // A higher stored SH order serves a lower request, not the reverse.
        let lower = VisibilityKey { settings: PrecomputeSettings { sh_order: 4, ..key8.settings }, ..key8.clone() };
        assert!(read_bspvt_cache(&p, Some(&lower)).is_ok());
        let higher = VisibilityKey { settings: PrecomputeSettings { sh_order: 9, ..key8.settings }, ..key8.clone() };
        assert!(stale(&higher).contains("sh_order=9"));
        let mut tau = key8.clone();
        tau.settings.tree.threshold *= 2.0;
        let why = stale(&tau);
        assert!(why.contains("τ=0.001") && why.contains("τ=0.002"), "{why}");
        let mut steps = key8.clone();
        steps.settings.tree.refine_steps += 1;
        let why = stale(&steps);
        let k = key8.settings.tree.refine_steps;
        assert!(
            why.contains(&format!("refine_steps={k}")) && why.contains(&format!("refine_steps={}", k + 1)),
            "{why}"
        );
        let (origins, normals) = points();
        let other_geometry = VisibilityKey::new(key8.settings, [8; 32], &origins, &normals, 0..3);
        assert!(stale(&other_geometry).contains("occluding geometry"));
        let mut moved = origins.clone();
        moved[2].x += 1e-9;
        let moved = VisibilityKey::new(key8.settings, [7; 32], &moved, &normals, 0..3);
        assert!(stale(&moved).contains("points 0..3 moved"), "{}", stale(&moved));
        let part = VisibilityKey::new(key8.settings, [7; 32], &origins, &normals, 1..3);
        assert!(stale(&part).contains("covers points 0..3 of 3"));
    }

    #[test]
    fn malformed_payloads_are_errors_not_panics() {
        let (pre, key) = sample(4);
        let bytes = encode(&pre, &key, None, &[]);
        assert_eq!(decode(&bytes).unwrap(), (pre.clone(), key.clone(), None, Vec::new()));
        for cut in [0, 7, 20, bytes.len() / 2, bytes.len() - 3] {
            assert!(decode(&bytes[..cut]).is_err(), "cut at {cut}");
        }
        let (_, start) = decode_header(&bytes).unwrap();
        // First node's link → far out of range.
        let mut bad = bytes.clone();
        bad[start + 12..start + 16].copy_from_slice(&0x7fff_fff0u32.to_le_bytes());
        assert!(decode(&bad).unwrap_err().contains("links"), "{:?}", decode(&bad).err());
        // A header claiming 2^40 nodes is refused before allocating them.
        let mut json: serde_json::Value =
            serde_json::from_slice(&bytes[8..8 + u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize]).unwrap();
        json["nodes"] = serde_json::json!(1u64 << 40);
        let j = serde_json::to_vec(&json).unwrap();
        let mut huge = (j.len() as u64).to_le_bytes().to_vec();
        huge.extend_from_slice(&j);
        pad16(&mut huge);
        huge.extend_from_slice(&bytes[start..]);
        assert!(decode(&huge).unwrap_err().contains("truncated"), "{:?}", decode(&huge).err());
    }

    /// The in-memory file is the written file, and parses as it reads:
    /// the same checks, with `name` in the messages.
    #[test]
    fn bytes_are_the_file() {
        let (pre, key) = sample(4);
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("v.bspvt");
        write_bspvt_cache(&p, &pre, &key, None, &[]).unwrap();
        let bytes = bspvt_cache_bytes(&pre, &key, None, &[]);
        assert_eq!(std::fs::read(&p).unwrap(), bytes);
        let name = Path::new("part 3");
        assert_eq!(parse_bspvt_cache(bytes.clone(), name, Some(&key)).unwrap(), (pre, key.clone(), None, Vec::new()));
        let other = VisibilityKey { settings: PrecomputeSettings { resolution: 13, ..key.settings }, ..key.clone() };
        let e = parse_bspvt_cache(bytes.clone(), name, Some(&other)).unwrap_err().to_string();
        assert!(e.starts_with("part 3 is stale") && e.contains("R=12"), "{e}");
        let mut flipped = bytes;
        flipped[100] ^= 1;
        let e = parse_bspvt_cache(flipped, name, None).unwrap_err().to_string();
        assert!(e.contains("part 3") && e.contains("checksum"), "{e}");
    }

    /// Chunk hashes of two ranges that meet at a chunk boundary concatenate
    /// to the hashes of the union.
    #[test]
    fn chunk_hashes_concatenate() {
        let n = 2 * POINT_HASH_CHUNK + 17;
        let origins: Vec<DVec3> = (0..n).map(|i| DVec3::new(i as f64, 0.0, 0.0)).collect();
        let normals = vec![DVec3::Z; n];
        let s = PrecomputeSettings::default();
        let whole = VisibilityKey::new(s, [1; 32], &origins, &normals, 0..n);
        let a = VisibilityKey::new(s, [1; 32], &origins, &normals, 0..POINT_HASH_CHUNK);
        let b = VisibilityKey::new(s, [1; 32], &origins, &normals, POINT_HASH_CHUNK..n);
        assert_eq!(whole.points.len(), 3);
        assert_eq!([a.points, b.points].concat(), whole.points);
    }
}

#[cfg(test)]
mod shard_tests {
    use super::*;
    use polylight_core::progress::NoProgress;
    use polylight_core::visibility::{Occluder, VertexInput, precompute};

    struct Ball;
    impl Occluder for Ball {
        fn occluded(&self, o: DVec3, d: DVec3) -> bool {
            // A unit ball at (0, 3, 0).
            let c = DVec3::new(0.0, 3.0, 0.0) - o;
            let d = d.normalize();
            let t = c.dot(d);
            t > 0.0 && (c - t * d).length_squared() < 1.0
        }
    }

    /// Shards merge to the unsharded file byte for byte, in any order; gaps,
    /// overlaps and foreign parts are refused.
    #[test]
    fn shards_merge_to_the_unsharded_bytes() {
        let n = 3 * POINT_HASH_CHUNK + 40;
        let origins: Vec<DVec3> = (0..n).map(|i| DVec3::new(i as f64 * 0.01 - 5.0, 0.0, 0.0)).collect();
        let normals = vec![DVec3::Y; n];
        let settings = PrecomputeSettings { resolution: 4, sh_order: 2, ..PrecomputeSettings::default() };
        let run = |r: Range<usize>| {
            let input = VertexInput { origins: &origins[r.clone()], normals: &normals[r.clone()] };
            let pre = precompute(&Ball, input, &settings, &NoProgress).unwrap();
            (pre.clone(), VisibilityKey::new(settings, [3; 32], &origins, &normals, r))
        };
        let (whole, key) = run(0..n);
        let want = encode(&whole, &key, None, &[]);
        let shards: Vec<_> = (0..3).map(|k| shard_range(k, 3, n)).collect();
        assert_eq!(shards.first().unwrap().start, 0);
        assert_eq!(shards.last().unwrap().end, n);
        let parts: Vec<(PathBuf, Decoded)> = shards
            .iter()
            .rev()
            .map(|r| {
                let (p, k) = run(r.clone());
                (PathBuf::from(format!("part{}", r.start)), (p, k, None, Vec::new()))
            })
            .collect();
        let (merged, mkey) = merge_parts(parts.clone()).unwrap();
        assert_eq!(encode(&merged, &mkey, None, &[]), want);
        // A missing part, a duplicated part, a part of other settings.
        let missing: Vec<_> = parts.iter().skip(1).cloned().collect();
        assert!(merge_parts(missing).unwrap_err().contains("in no part"));
        let mut dup = parts.clone();
        dup.push(parts[0].clone());
        assert!(merge_parts(dup).unwrap_err().contains("overlap"));
        let mut other = parts.clone();
        other[0].1.1.settings.tree.threshold = 0.5;
        assert!(merge_parts(other).unwrap_err().contains("precomputed with"));
    }
}
