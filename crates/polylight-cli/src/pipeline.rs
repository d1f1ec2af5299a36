//! Shared orchestration of the CLI commands: BRDF tables per material (with
//! caches), precomputed visibility (from caches, never computed silently
//! inside `render`), and whole SH frames.

use anyhow::{Context, Result, bail};
use polylight_core::brdf::MerlLookup;
use polylight_core::brdf::sh_projection::{BrdfShTable, ProjectionSettings};
use polylight_core::film::PrimaryHits;
use polylight_core::progress::NoProgress;
use polylight_core::render::{LightCache, ShInputs, ShMethod, light_step_into, view_step};
use polylight_core::visibility::Precomputed;
use polylight_io::brdf_cache::{BrdfSource, CacheOutcome, load_or_project};
use polylight_io::bspvt_cache::{geometry_hash, read_bspvt_cache};
use polylight_io::scene_desc::{LoadedScene, MaterialDesc};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

/// Where the BRDF table cache of material `name` of `scene` lives.
#[must_use]
pub fn brdf_cache_path(scene: &Path, name: &str) -> PathBuf {
    let stem = scene.file_stem().map_or_else(|| "scene".into(), |s| s.to_string_lossy().into_owned());
    scene.with_file_name(format!("{stem}.{name}.brdfsh"))
}

/// One SH table per scene material (order `settings.order`), loaded from or
/// written to caches next to the scene file (or in `cache_dir`). Lower render
/// orders use prefixes of the same table. Prints one line per material.
///
/// # Errors
/// Unreadable files or invalid settings.
pub fn brdf_tables(
    loaded: &LoadedScene,
    scene_path: &Path,
    cache_dir: Option<&Path>,
    settings: ProjectionSettings,
) -> Result<Vec<Arc<BrdfShTable>>> {
    let mut out = Vec::new();
    for (material, (name, desc)) in loaded.scene.materials().iter().zip(&loaded.desc.materials) {
        debug_assert_eq!(&material.name, name);
        let cache = match cache_dir {
            Some(d) => d.join(brdf_cache_path(scene_path, name).file_name().expect("file name")),
            None => brdf_cache_path(scene_path, name),
        };
        let file;
        let source = match desc.get_ref() {
            MaterialDesc::Merl { file: f } => {
                file = if f.is_absolute() { f.clone() } else { scene_path.parent().unwrap_or(Path::new(".")).join(f) };
                BrdfSource::File { path: &file, lookup: MerlLookup::Nearest }
            }
            _ => BrdfSource::Analytic(material.brdf.as_ref()),
        };
        let t = Instant::now();
        let (table, outcome) = load_or_project(&cache, source, material.brdf.as_ref(), settings, &NoProgress)
            .with_context(|| format!("BRDF table of material `{name}`"))?;
        let what = match outcome {
            CacheOutcome::Hit => "cached".to_string(),
            CacheOutcome::Created => format!("projected in {:.1} s", t.elapsed().as_secs_f64()),
            CacheOutcome::Replaced(why) => format!("re-projected in {:.1} s ({why})", t.elapsed().as_secs_f64()),
        };
        eprintln!(
            "BRDF `{name}`: SH order {} × {} view bins, {what} ({})",
            settings.order,
            settings.bins,
            cache.display()
        );
        out.push(Arc::new(table));
    }
    Ok(out)
}

/// Loads the precomputed visibility of `loaded` from `path`, with a clear
/// message when it is missing or stale. Never computes it.
///
/// # Errors
/// Missing, stale or corrupt caches.
pub fn load_precomputed(loaded: &LoadedScene, path: &Path, scene_path: &Path) -> Result<Precomputed> {
    let s = &loaded.scene;
    let g = geometry_hash(s.positions(), s.normals(), s.triangles());
    if !path.exists() {
        bail!(
            "no precomputed visibility at {}; run `polylight precompute {}` first (precomputation never runs inside render)",
            path.display(),
            scene_path.display()
        );
    }
    read_bspvt_cache(path, &g, None).with_context(|| {
        format!(
            "loading precomputed visibility {} (stale or corrupt: rerun `polylight precompute {}`)",
            path.display(),
            scene_path.display()
        )
    })
}

/// Timings of one SH frame.
#[derive(Debug, Clone, Copy, Default)]
pub struct FrameTimes {
    /// Light step (new light) over the visible vertices, seconds.
    pub light_s: f64,
    /// View step (new camera), seconds.
    pub view_s: f64,
    /// Gather of vertex radiance into pixels, seconds.
    pub gather_s: f64,
}

/// Renders one SH frame: light step + view step over the vertices `hits`
/// sees, then the shared image formation. The light step writes into
/// `cache`, reusing its buffers (as an interactive light change would).
///
/// # Errors
/// Missing inputs for the method.
pub fn sh_frame(
    inputs: &ShInputs<'_>,
    method: ShMethod,
    order: usize,
    hits: &PrimaryHits,
    visible: &[u32],
    cache: &mut LightCache,
) -> Result<(polylight_core::film::Image, FrameTimes)> {
    let scene = inputs.scene;
    let t = Instant::now();
    light_step_into(inputs, method, order, visible, cache)?;
    let light_s = t.elapsed().as_secs_f64();
    let mut radiance = vec![[0.0f32; 3]; scene.positions().len()];
    let t = Instant::now();
    view_step(inputs, cache, scene.camera().eye(), &mut radiance);
    let view_s = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let image = hits.gather(scene.triangles(), &radiance);
    let gather_s = t.elapsed().as_secs_f64();
    Ok((image, FrameTimes { light_s, view_s, gather_s }))
}

/// The vertices seen by some pixel, as ids.
#[must_use]
pub fn visible_vertices(loaded: &LoadedScene, hits: &PrimaryHits) -> Vec<u32> {
    let s = &loaded.scene;
    hits.visible_vertices(s.triangles(), s.positions().len())
        .iter()
        .enumerate()
        .filter_map(|(v, &seen)| seen.then_some(v as u32))
        .collect()
}
