//! `polylight bspvt show SCENE --vertex I -o vertex.png`: the unfolded cube
//! map of one vertex — its ray-traced visibility (grey: black = blocked,
//! light = visible) blended with the tree's leaf cells coloured by V̄ (blue
//! = 0 → yellow = 1, partial leaves in between), leaf borders in black.
//!
//! Layout (OpenGL cross, 4 × 3 faces; each face with x to the right and y
//! downwards, which makes all seams continuous):
//!
//! ```text
//!        PY
//!   NX   PZ   PX   NZ
//!        NY
//! ```

use super::precompute::VisibilityArgs;
use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand};
use polylight_core::tonemap::Rgb8Image;
use polylight_core::visibility::bspvt::Bspvt;
use polylight_core::visibility::cubemap::trace_cube_map;
use polylight_core::visibility::precompute::{build_vertex_trees, validate_settings};
use polylight_core::visibility::{TexelTable, scene_ray_origins};
use polylight_io::image::write_rgb8_png;
use polylight_io::scene_desc::load_scene;
use polylight_math::cubemap::omega;
use std::path::PathBuf;

#[derive(Debug, Subcommand)]
pub enum BspvtCommand {
    /// Draws one vertex's cube map and tree leaf cells to a PNG.
    Show(ShowArgs),
}

#[derive(Debug, Args)]
pub struct ShowArgs {
    /// Scene description (TOML).
    pub scene: PathBuf,
    /// Vertex index (global, over all meshes).
    #[arg(long)]
    pub vertex: usize,
    #[command(flatten)]
    pub vis: VisibilityArgs,
    /// Pixels per face edge.
    #[arg(long, default_value_t = 192)]
    pub face_size: usize,
    /// Output PNG.
    #[arg(short, long)]
    pub output: PathBuf,
}

/// Grid cell (column, row) of each face in the cross.
const CROSS: [(usize, usize); 6] = [(0, 1), (2, 1), (1, 2), (1, 0), (3, 1), (1, 1)];

fn lerp(a: [f64; 3], b: [f64; 3], t: f64) -> [f64; 3] {
    [0, 1, 2].map(|i| a[i] + (b[i] - a[i]) * t)
}

pub fn run(cmd: BspvtCommand) -> Result<()> {
    let BspvtCommand::Show(args) = cmd;
    let settings = args.vis.settings(polylight_core::visibility::precompute::DEFAULT_RESOLUTION, 0);
    validate_settings(&settings).context("invalid visibility settings")?;
    if !(16..=2048).contains(&args.face_size) {
        bail!("--face-size must be between 16 and 2048, got {}", args.face_size);
    }
    let loaded = load_scene(&args.scene).with_context(|| format!("loading scene {}", args.scene.display()))?;
    let scene = loaded.scene.geometry().as_ref();
    let nv = scene.positions().len();
    if args.vertex >= nv {
        bail!("--vertex {} is out of range: the scene has {nv} vertices", args.vertex);
    }
    let v = args.vertex;
    let origin = scene_ray_origins(scene)[v];
    let normal = scene.normals()[v];
    let table = TexelTable::new(settings.resolution);
    let map = trace_cube_map(scene, origin, normal, &table, settings.supersampling);
    let vt = build_vertex_trees(scene, origin, normal, &map, &table, &settings);
    let mut trees = Bspvt::default();
    trees.push_vertex(&vt.nodes, vt.roots);
    let s = args.face_size;
    let r = settings.resolution;
    let mut img = Rgb8Image::filled(4 * s, 3 * s, [255, 255, 255]);
    let mut leaf_ids = vec![u32::MAX; 12 * s * s];
    for (f, &(cx, cy)) in CROSS.iter().enumerate() {
        for py in 0..s {
            for px in 0..s {
                let x = -1.0 + 2.0 * (px as f64 + 0.5) / s as f64;
                let y = -1.0 + 2.0 * (py as f64 + 0.5) / s as f64;
                let d = omega(f, x, y);
                let leaf = trees.leaf_index_on_face(0, f, d);
                let vbar = f64::from(trees.node(leaf).value());
                let (i, j) = ((px * r) / s, (py * r) / s);
                let vt = f64::from(map.face(f)[j * r + i]);
                let tree = lerp([40.0, 50.0, 150.0], [250.0, 225.0, 90.0], vbar);
                let grey = 20.0 + 215.0 * vt;
                let c = [0, 1, 2].map(|k| (0.55 * tree[k] + 0.45 * grey).round() as u8);
                let (gx, gy) = (cx * s + px, cy * s + py);
                img.pixels[gy * 4 * s + gx] = c;
                leaf_ids[gy * 4 * s + gx] = leaf;
            }
        }
    }
    // Leaf borders (within a face) in black.
    for &(cx, cy) in &CROSS {
        for py in 0..s {
            for px in 0..s {
                let (gx, gy) = (cx * s + px, cy * s + py);
                let k = leaf_ids[gy * 4 * s + gx];
                let right = px + 1 < s && leaf_ids[gy * 4 * s + gx + 1] != k;
                let down = py + 1 < s && leaf_ids[(gy + 1) * 4 * s + gx] != k;
                if right || down {
                    img.pixels[gy * 4 * s + gx] = [0, 0, 0];
                }
            }
        }
    }
    write_rgb8_png(&args.output, &img).with_context(|| format!("writing {}", args.output.display()))?;
    let st = trees.stats();
    println!(
        "vertex {v}: {} nodes, {} leaves ({} V=0, {} V=1, {} partial), max depth {}; {} rays; {}",
        st.nodes,
        st.leaves_invisible + st.leaves_visible + st.leaves_partial,
        st.leaves_invisible,
        st.leaves_visible,
        st.leaves_partial,
        st.max_depth,
        map.rays,
        settings
    );
    println!("wrote {}", args.output.display());
    Ok(())
}
