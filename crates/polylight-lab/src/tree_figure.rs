//! The tree figure of one shading point (`polylight bspvt show SCENE
//! --vertex I -o vertex.png`): the unfolded cube map of the point — its ray-traced visibility (grey: dark = blocked,
//! light = visible) blended with the tree's leaf cells coloured by V̄ (blue
//! = 0 → yellow = 1, partial leaves in between), leaf borders in black, the
//! face names on the faces, a legend, and (`--light`, the default when the
//! scene has lights) the scene's light polygons seen from the point.
//!
//! **Which trees.** With visibility loaded in the renderer (a cache, refined
//! or not), the figure shows the point's trees from it, and the cube map
//! is traced with the cache's settings; otherwise the point's trees are
//! built for the figure with the settings given. The info text says which.
//!
//! Layout (OpenGL cross, 4 × 3 faces; each face with x to the right and y
//! downwards, which makes all seams continuous):
//!
//! ```text
//!        PY   legend
//!   NX   PZ   PX   NZ
//!        NY   info
//! ```
//!
//! With faces smaller than [`SIDE_PANEL_MIN_FACE`] the legend and the info
//! text go in a strip under the cross instead.
//!
//! **Light overlay.** Each light vertex becomes the direction from the
//! vertex's ray origin (the same origin the cube map was traced from); each
//! edge is the great-circle arc between two such directions, sampled every
//! [`ARC_STEP_RAD`]. Consecutive samples in front of a face are projected
//! with `polylight_math::cubemap::project` (the gnomonic map, under which
//! great circles are straight lines), the segment is clipped to the face
//! square `[−1, 1]²` and drawn on that face; so an edge crossing several
//! faces appears on each of them and nothing falls outside a face.

use crate::LabError;
use glam::DVec3;
use polylight_core::scene::Scene;
use polylight_core::tonemap::Rgb8Image;
use polylight_core::visibility::bspvt::Bspvt;
use polylight_core::visibility::cubemap::trace_cube_map;
use polylight_core::visibility::precompute::{build_vertex_trees, validate_settings};
use polylight_core::visibility::{PrecomputeSettings, TexelTable};
use polylight_engine::{EngineError, Renderer};
use polylight_math::cubemap::{FACE_NAMES, omega, project};
use polylight_plot::figure::text::{self, HAlign, PixelRect, TextStyle, VAlign};
use polylight_plot::plot::{self, LineStyle, clip_segment};

/// Grid cell (column, row) of each face in the cross.
pub const CROSS: [(usize, usize); 6] = [(0, 1), (2, 1), (1, 2), (1, 0), (3, 1), (1, 1)];
/// Leaf colours at V̄ = 0 and V̄ = 1 (linear blend in between).
const LEAF_0: [f64; 3] = [40.0, 50.0, 150.0];
const LEAF_1: [f64; 3] = [250.0, 225.0, 90.0];
/// Ray-traced grey for blocked and visible texels.
const GREY_BLOCKED: f64 = 20.0;
const GREY_VISIBLE: f64 = 235.0;
/// Share of the leaf colour in a pixel (the rest is the ray-traced grey).
const LEAF_SHARE: f64 = 0.55;
/// Leaf borders.
const BORDER: [u8; 3] = [0, 0, 0];
/// Light polygon outline.
pub const LIGHT_COLOUR: [u8; 3] = [235, 20, 200];
/// Width of the light outline (pixels).
const LIGHT_WIDTH: u32 = 2;
/// Arc length between samples of a light edge (radians; 0.25°).
pub const ARC_STEP_RAD: f64 = 0.25 * std::f64::consts::PI / 180.0;
/// Faces at least this large get the legend and info in the empty cells
/// of the cross; smaller ones get a strip below.
pub const SIDE_PANEL_MIN_FACE: usize = 160;
/// Faces at least this large get their names written on them.
pub const FACE_LABEL_MIN_FACE: usize = 40;
/// Text sizes (line height, px).
const LEGEND_TEXT_PX: f32 = 13.0;
const FACE_TEXT_PX: f32 = 14.0;
/// Margin inside panels (px).
const MARGIN: usize = 8;
/// Legend swatch size (px).
const SWATCH: (usize, usize) = (28, 12);

fn lerp(a: [f64; 3], b: [f64; 3], t: f64) -> [f64; 3] {
    [0, 1, 2].map(|i| a[i] + (b[i] - a[i]) * t)
}

/// The colour of a texel in a leaf of mean visibility `vbar` whose
/// ray-traced visibility is `vt` (0 blocked … 1 visible).
#[must_use]
pub fn texel_colour(vbar: f64, vt: f64) -> [u8; 3] {
    let tree = lerp(LEAF_0, LEAF_1, vbar);
    let grey = GREY_BLOCKED + (GREY_VISIBLE - GREY_BLOCKED) * vt;
    [0, 1, 2].map(|k| (LEAF_SHARE * tree[k] + (1.0 - LEAF_SHARE) * grey).round() as u8)
}

/// What a legend swatch shows.
#[derive(Debug, Clone, Copy)]
enum Swatch {
    /// One colour.
    Solid([u8; 3]),
    /// Left half, right half.
    Split([u8; 3], [u8; 3]),
    /// A gradient over V̄ ∈ (0, 1) at ray-traced visibility `vt`.
    Gradient(f64),
    /// A line.
    Line([u8; 3], u32),
}

fn legend_entries(light: bool) -> Vec<(Swatch, String)> {
    let mut e = vec![
        (Swatch::Solid(texel_colour(0.0, 0.0)), "leaf with V̄ = 0 (blocked)".to_string()),
        (Swatch::Solid(texel_colour(1.0, 1.0)), "leaf with V̄ = 1 (visible)".to_string()),
        (Swatch::Gradient(0.5), "partial leaf, 0 < V̄ < 1".to_string()),
        (
            Swatch::Split(texel_colour(0.5, 0.0), texel_colour(0.5, 1.0)),
            "ray-traced texel: blocked | visible".to_string(),
        ),
        (Swatch::Line(BORDER, 1), "leaf border".to_string()),
    ];
    if light {
        e.push((Swatch::Line(LIGHT_COLOUR, LIGHT_WIDTH), "light polygon (great-circle edges)".to_string()));
    }
    e
}

/// The legend's heading.
fn legend_heading() -> String {
    format!("colour: {:.0} % leaf V̄ + {:.0} % ray-traced grey", 100.0 * LEAF_SHARE, 100.0 * (1.0 - LEAF_SHARE))
}

fn legend_size(entries: &[(Swatch, String)]) -> (usize, usize) {
    let row = text::measure("", LEGEND_TEXT_PX).height_px() + 3;
    let w = entries.iter().map(|(_, t)| text::measure(t, LEGEND_TEXT_PX).width_px()).max().unwrap_or(0);
    let head = text::measure(&legend_heading(), LEGEND_TEXT_PX).width_px();
    ((SWATCH.0 + 6 + w).max(head), row * entries.len() + row)
}

/// Draws the legend (a heading, then one row per entry) with its top-left at
/// `(x, y)`; returns its box.
fn draw_legend(img: &mut Rgb8Image, entries: &[(Swatch, String)], x: usize, y: usize) -> Result<PixelRect, LabError> {
    let row = text::measure("", LEGEND_TEXT_PX).height_px() + 3;
    let heading = TextStyle::new(LEGEND_TEXT_PX).colour([0; 3]);
    text::draw(img, x as f32, y as f32, &legend_heading(), &heading);
    for (i, (sw, label)) in entries.iter().enumerate() {
        let top = y + row * (i + 1);
        let r = PixelRect {
            x0: x as i64,
            y0: (top + (row - SWATCH.1) / 2) as i64,
            x1: (x + SWATCH.0) as i64,
            y1: (top + (row - SWATCH.1) / 2 + SWATCH.1) as i64,
        };
        match *sw {
            Swatch::Solid(c) => plot::fill_rect(img, r, c),
            Swatch::Split(a, b) => {
                let mid = (r.x0 + r.x1) / 2;
                plot::fill_rect(img, PixelRect { x1: mid, ..r }, a);
                plot::fill_rect(img, PixelRect { x0: mid, ..r }, b);
            }
            Swatch::Gradient(vt) => {
                for (k, px) in (r.x0..r.x1).enumerate() {
                    let t = (k as f64 + 0.5) / SWATCH.0 as f64;
                    plot::fill_rect(img, PixelRect { x0: px, x1: px + 1, ..r }, texel_colour(t, vt));
                }
            }
            Swatch::Line(c, w) => {
                let cy = (r.y0 + r.y1) as f64 / 2.0;
                plot::draw_polyline(img, &[(r.x0 as f64, cy), (r.x1 as f64 - 1.0, cy)], c, w, LineStyle::Solid)?;
            }
        }
        let s = TextStyle::new(LEGEND_TEXT_PX).colour([0; 3]).anchor(HAlign::Left, VAlign::Middle);
        text::draw(img, (x + SWATCH.0 + 6) as f32, (top + row / 2) as f32, label, &s);
    }
    let (w, h) = legend_size(entries);
    Ok(PixelRect { x0: x as i64, y0: y as i64, x1: (x + w) as i64, y1: (y + h) as i64 })
}

/// Where the parts of a `bspvt show` picture went.
#[derive(Debug, Clone, PartialEq)]
pub struct ShowLayout {
    /// Face size (pixels).
    pub face_size: usize,
    /// Each face's square, by face id.
    pub faces: [PixelRect; 6],
    /// The legend's box.
    pub legend: PixelRect,
    /// The info text's box.
    pub info: PixelRect,
    /// Each face label's line box (when drawn).
    pub face_labels: Vec<PixelRect>,
    /// Light outline pixels drawn, per face.
    pub light_pixels: [usize; 6],
}

/// Draws the light polygons' outlines onto the faces (module docs).
fn draw_lights(img: &mut Rgb8Image, scene: &Scene, origin: DVec3, s: usize) -> Result<(), LabError> {
    for light in scene.lights() {
        let dirs: Vec<DVec3> = light.vertices().iter().map(|&p| (p - origin).normalize()).collect();
        for k in 0..dirs.len() {
            let (a, b) = (dirs[k], dirs[(k + 1) % dirs.len()]);
            let angle = a.angle_between(b);
            let n = ((angle / ARC_STEP_RAD).ceil() as usize).max(1);
            // Slerp samples along the great circle from a to b.
            let samples: Vec<DVec3> = (0..=n)
                .map(|i| {
                    let t = i as f64 / n as f64;
                    if angle < 1e-12 {
                        a
                    } else {
                        (a * ((1.0 - t) * angle).sin() + b * (t * angle).sin()) / angle.sin()
                    }
                })
                .collect();
            for (f, &(cx, cy)) in CROSS.iter().enumerate() {
                // Face pixel coordinates (x right, y down, texel centres at
                // integers); drawn on a face-sized layer so that nothing
                // spills past the face's square.
                let to_px = |(x, y): (f64, f64)| ((x + 1.0) / 2.0 * s as f64 - 0.5, (y + 1.0) / 2.0 * s as f64 - 0.5);
                let mut runs: Vec<Vec<(f64, f64)>> = Vec::new();
                for w in samples.windows(2) {
                    let (Some(p), Some(q)) = (project(f, w[0]), project(f, w[1])) else { continue };
                    let Some((p, q)) = clip_segment(p, q, (-1.0, -1.0, 1.0, 1.0)) else { continue };
                    match runs.last_mut() {
                        Some(r) if r.last() == Some(&to_px(p)) => r.push(to_px(q)),
                        _ => runs.push(vec![to_px(p), to_px(q)]),
                    }
                }
                if runs.is_empty() {
                    continue;
                }
                let mut layer = Rgb8Image::filled(s, s, [0; 3]);
                for r in &runs {
                    plot::draw_polyline(&mut layer, r, LIGHT_COLOUR, LIGHT_WIDTH, LineStyle::Solid)?;
                }
                for py in 0..s {
                    for px in 0..s {
                        if layer.pixels[py * s + px] == LIGHT_COLOUR {
                            img.put(cx * s + px, cy * s + py, LIGHT_COLOUR);
                        }
                    }
                }
            }
        }
    }
    Ok(())
}

/// What the figure shows and how large.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FigureSettings {
    /// The shading point (global index over the shading mesh).
    pub point: usize,
    /// Settings of trees built for the figure (when no visibility is loaded).
    pub precompute: PrecomputeSettings,
    /// Pixels per face edge.
    pub face_size: usize,
    /// Draw the lights: `Some(true)` requires the scene to have some,
    /// `None` draws them when it has.
    pub light: Option<bool>,
}

/// A finished tree figure.
#[derive(Debug, Clone)]
pub struct TreeFigure {
    /// The picture.
    pub image: Rgb8Image,
    /// Where its parts went.
    pub layout: ShowLayout,
    /// One line saying what it shows.
    pub summary: String,
    /// Whether the trees came from the loaded visibility (else built here).
    pub from_cache: bool,
}

/// Draws the tree figure of a shading point of `renderer`'s scene (module
/// docs).
///
/// # Errors
/// A point out of range, invalid settings, a face size outside 16 ..= 2048,
/// lights asked for in a scene without any.
pub fn vertex_figure(renderer: &Renderer, fig: &FigureSettings) -> Result<TreeFigure, LabError> {
    if !(16..=2048).contains(&fig.face_size) {
        return Err(bad(format!("face size must be between 16 and 2048, got {}", fig.face_size)));
    }
    let scene = renderer.scene();
    let sm = scene.shading();
    let nv = sm.len();
    let v = fig.point;
    if v >= nv {
        return Err(bad(format!("point {v} is out of range: the scene has {nv} shading points")));
    }
    let has_lights = !scene.lights().is_empty();
    if fig.light == Some(true) && !has_lights {
        return Err(bad(format!("the scene {} has no lights to draw", renderer.scene_path().display())));
    }
    let show_light = fig.light != Some(false) && has_lights;
    let origin = sm.ray_origins()[v];
    let normal = sm.normals()[v];
    let g = scene.geometry().as_ref();
    let loaded = renderer.visibility();
    let settings = loaded.map_or(fig.precompute, |p| p.settings);
    validate_settings(&settings).map_err(|e| bad(format!("invalid visibility settings: {e}")))?;
    let table = TexelTable::new(settings.resolution);
    let map = trace_cube_map(g, origin, normal, &table, settings.supersampling);
    let mut trees = Bspvt::default();
    match loaded {
        Some(pre) => {
            let (nodes, roots) = pre.trees.vertex_trees(v);
            trees.push_vertex(&nodes, roots);
        }
        None => {
            let vt = build_vertex_trees(g, origin, normal, &map, &table, &settings);
            trees.push_vertex(&vt.nodes, vt.roots);
        }
    }
    let from_cache = loaded.is_some();
    let st = trees.stats();
    let source = if from_cache { "trees from the loaded visibility" } else { "trees built for this figure" };
    let summary = format!(
        "point {v}: {} nodes, {} leaves ({} V=0, {} V=1, {} partial), max depth {}; {} rays; {source}; {}",
        st.nodes,
        st.leaves_invisible + st.leaves_visible + st.leaves_partial,
        st.leaves_invisible,
        st.leaves_visible,
        st.leaves_partial,
        st.max_depth,
        map.rays,
        settings
    );
    let scene_name = renderer
        .scene_path()
        .file_name()
        .map_or_else(|| renderer.scene_path().display().to_string(), |n| n.to_string_lossy().into_owned());

    let s = fig.face_size;
    let r = settings.resolution;
    let entries = legend_entries(show_light);
    let (lw, lh) = legend_size(&entries);
    let info_lines = [
        format!("point {v} of {scene_name}; {source}"),
        format!(
            "{} leaves: {} with V̄ = 0, {} with V̄ = 1, {} partial",
            st.leaves_invisible + st.leaves_visible + st.leaves_partial,
            st.leaves_invisible,
            st.leaves_visible,
            st.leaves_partial
        ),
        format!("{} nodes, max depth {}; R = {r}, {} rays", st.nodes, st.max_depth, map.rays),
        "directions below the horizon are not traced (blocked)".to_string(),
    ];
    let info_row = text::measure("", LEGEND_TEXT_PX).height_px() + 2;
    let info_w = info_lines.iter().map(|l| text::measure(l, LEGEND_TEXT_PX).width_px()).max().unwrap_or(0);
    let info_h = info_row * info_lines.len();
    // Side panels: cells (2,0)–(3,0) for the legend, (2,2)–(3,2) for the info.
    let side = s >= SIDE_PANEL_MIN_FACE
        && lw + 2 * MARGIN <= 2 * s
        && lh + 2 * MARGIN <= s
        && info_w + 2 * MARGIN <= 2 * s
        && info_h + 2 * MARGIN <= s;
    let (width, height, legend_xy, info_xy) = if side {
        (4 * s, 3 * s, (2 * s + MARGIN, MARGIN), (2 * s + MARGIN, 2 * s + MARGIN))
    } else {
        let w = (4 * s).max(lw.max(info_w) + 2 * MARGIN);
        (w, 3 * s + MARGIN + lh + MARGIN + info_h + MARGIN, (MARGIN, 3 * s + MARGIN), (MARGIN, 3 * s + 2 * MARGIN + lh))
    };
    let mut img = Rgb8Image::filled(width, height, [255, 255, 255]);
    let mut leaf_ids = vec![u32::MAX; width * 3 * s];
    for (f, &(cx, cy)) in CROSS.iter().enumerate() {
        for py in 0..s {
            for px in 0..s {
                let x = -1.0 + 2.0 * (px as f64 + 0.5) / s as f64;
                let y = -1.0 + 2.0 * (py as f64 + 0.5) / s as f64;
                let d = omega(f, x, y);
                let leaf = trees.leaf_index_on_face(0, f, d);
                let vbar = f64::from(trees.node(leaf).value());
                let (i, j) = ((px * r) / s, (py * r) / s);
                let vis = f64::from(map.face(f)[j * r + i]);
                let (gx, gy) = (cx * s + px, cy * s + py);
                img.pixels[gy * width + gx] = texel_colour(vbar, vis);
                leaf_ids[gy * width + gx] = leaf;
            }
        }
    }
    // Leaf borders (within a face) in black.
    for &(cx, cy) in &CROSS {
        for py in 0..s {
            for px in 0..s {
                let (gx, gy) = (cx * s + px, cy * s + py);
                let k = leaf_ids[gy * width + gx];
                let right = px + 1 < s && leaf_ids[gy * width + gx + 1] != k;
                let down = py + 1 < s && leaf_ids[(gy + 1) * width + gx] != k;
                if right || down {
                    img.pixels[gy * width + gx] = BORDER;
                }
            }
        }
    }
    if show_light {
        draw_lights(&mut img, scene, origin, s)?;
    }
    let faces = CROSS.map(|(cx, cy)| PixelRect {
        x0: (cx * s) as i64,
        y0: (cy * s) as i64,
        x1: ((cx + 1) * s) as i64,
        y1: ((cy + 1) * s) as i64,
    });
    // Face names in a white box in a corner of each face: the first of
    // top-left, bottom-left, bottom-right, top-right that hides the fewest
    // light-outline pixels.
    let mut face_labels = Vec::new();
    if s >= FACE_LABEL_MIN_FACE {
        for (f, face) in faces.iter().enumerate() {
            let axis = ["−x", "+x", "−y", "+y", "−z", "+z"][f];
            let label = if s >= 96 { format!("{} ({axis})", FACE_NAMES[f]) } else { FACE_NAMES[f].to_string() };
            let corners = [
                (face.x0 as f32 + 4.0, face.y0 as f32 + 3.0, HAlign::Left, VAlign::Top),
                (face.x0 as f32 + 4.0, face.y1 as f32 - 2.0, HAlign::Left, VAlign::Bottom),
                (face.x1 as f32 - 4.0, face.y1 as f32 - 2.0, HAlign::Right, VAlign::Bottom),
                (face.x1 as f32 - 4.0, face.y0 as f32 + 3.0, HAlign::Right, VAlign::Top),
            ];
            let boxed = |&(x, y, h, v): &(f32, f32, HAlign, VAlign)| {
                let st = TextStyle::new(FACE_TEXT_PX).colour([0; 3]).anchor(h, v);
                let b = text::line_box(&label, &st, x, y);
                (st, x, y, b, PixelRect { x0: b.x0 - 3, y0: b.y0 - 2, x1: b.x1 + 3, y1: b.y1 + 1 })
            };
            let hidden = |r: &PixelRect| {
                (r.y0.max(0)..r.y1.min(3 * s as i64))
                    .flat_map(|y| (r.x0.max(0)..r.x1.min(width as i64)).map(move |x| (y as usize) * width + x as usize))
                    .filter(|&i| img.pixels[i] == LIGHT_COLOUR)
                    .count()
            };
            let best = corners.iter().map(boxed).min_by_key(|c| hidden(&c.4)).expect("four corners");
            let (st, x, y, b, bg) = best;
            plot::fill_rect(&mut img, bg, [255; 3]);
            text::draw(&mut img, x, y, &label, &st);
            face_labels.push(b);
        }
    }
    let light_pixels = faces.map(|r| {
        (r.y0..r.y1)
            .flat_map(|y| (r.x0..r.x1).map(move |x| (y as usize) * width + x as usize))
            .filter(|&i| img.pixels[i] == LIGHT_COLOUR)
            .count()
    });
    let legend = draw_legend(&mut img, &entries, legend_xy.0, legend_xy.1)?;
    for (i, l) in info_lines.iter().enumerate() {
        let st = TextStyle::new(LEGEND_TEXT_PX).colour([40; 3]);
        text::draw(&mut img, info_xy.0 as f32, (info_xy.1 + i * info_row) as f32, l, &st);
    }
    let info = PixelRect {
        x0: info_xy.0 as i64,
        y0: info_xy.1 as i64,
        x1: (info_xy.0 + info_w) as i64,
        y1: (info_xy.1 + info_h) as i64,
    };
    Ok(TreeFigure {
        image: img,
        layout: ShowLayout { face_size: s, faces, legend, info, face_labels, light_pixels },
        summary,
        from_cache,
    })
}

fn bad(msg: String) -> LabError {
    LabError::Engine(EngineError::Settings(msg))
}

#[cfg(test)]
mod tests {
    use super::*;
    use polylight_core::visibility::{PrecomputeSettings, scene_ray_origins};
    use polylight_io::scene_desc::load_scene;
    use polylight_math::cubemap::face_of;
    use std::path::Path;

    fn quad() -> String {
        format!("{}/../../scenes/quad.toml", env!("CARGO_MANIFEST_DIR"))
    }

    fn renderer() -> Renderer {
        Renderer::open(Path::new(&quad()), polylight_engine::RendererOptions::default()).unwrap()
    }

    fn fig(face_size: usize, light: Option<bool>) -> FigureSettings {
        FigureSettings {
            point: 0,
            precompute: PrecomputeSettings { resolution: 16, ..PrecomputeSettings::default() },
            face_size,
            light,
        }
    }

    fn ink(img: &Rgb8Image, r: &PixelRect, bg: [u8; 3]) -> usize {
        let mut n = 0;
        for y in r.y0.max(0)..r.y1.min(img.height as i64) {
            for x in r.x0.max(0)..r.x1.min(img.width as i64) {
                if img.get(x as usize, y as usize) != bg {
                    n += 1;
                }
            }
        }
        n
    }

    #[test]
    fn show_on_the_quad_scene_writes_legend_labels_and_the_light() {
        let figure = vertex_figure(&renderer(), &fig(192, None)).unwrap();
        assert!(!figure.from_cache && figure.summary.contains("built for this figure"), "{}", figure.summary);
        let (img, l) = (figure.image, figure.layout);
        assert_eq!((img.width, img.height), (4 * 192, 3 * 192));
        // Legend in the top-right empty cells: inside them, with ink, with
        // every swatch colour present.
        let cells = PixelRect { x0: 2 * 192, y0: 0, x1: 4 * 192, y1: 192 };
        assert!(l.legend.x0 >= cells.x0 && l.legend.x1 <= cells.x1 && l.legend.y1 <= cells.y1, "{:?}", l.legend);
        assert!(ink(&img, &l.legend, [255; 3]) > 1000);
        for c in [texel_colour(0.0, 0.0), texel_colour(1.0, 1.0), LIGHT_COLOUR] {
            let n = (l.legend.y0..l.legend.y1)
                .flat_map(|y| (l.legend.x0..l.legend.x1).map(move |x| (x, y)))
                .filter(|&(x, y)| img.get(x as usize, y as usize) == c)
                .count();
            assert!(n >= 20, "swatch {c:?} missing from the legend");
        }
        assert!(ink(&img, &l.info, [255; 3]) > 300);
        // Face labels: six, each inside its face, drawn (black ink on white).
        assert_eq!(l.face_labels.len(), 6);
        for (f, b) in l.face_labels.iter().enumerate() {
            let face = l.faces[f];
            assert!(b.x0 >= face.x0 && b.x1 <= face.x1 && b.y0 >= face.y0 && b.y1 <= face.y1);
            let dark = (b.y0..b.y1)
                .flat_map(|y| (b.x0..b.x1).map(move |x| (x, y)))
                .filter(|&(x, y)| img.get(x as usize, y as usize)[0] < 100)
                .count();
            assert!(dark > 15, "face label {} not drawn", FACE_NAMES[f]);
        }
        // The light is drawn, only on faces, and passes where an independent
        // projection puts its vertices.
        assert!(l.light_pixels.iter().sum::<usize>() > 100, "{:?}", l.light_pixels);
        for y in 0..img.height {
            for x in 0..img.width {
                if img.get(x, y) == LIGHT_COLOUR
                    && !l.legend.overlaps(&PixelRect { x0: x as i64, y0: y as i64, x1: x as i64 + 1, y1: y as i64 + 1 })
                {
                    assert!(
                        l.faces
                            .iter()
                            .any(|f| (f.x0..f.x1).contains(&(x as i64)) && (f.y0..f.y1).contains(&(y as i64))),
                        "light pixel ({x},{y}) off the faces"
                    );
                }
            }
        }
        let loaded = load_scene(Path::new(&quad())).unwrap();
        let origin = scene_ray_origins(loaded.scene.geometry())[0];
        for &p in loaded.scene.lights()[0].vertices() {
            let d = p - origin;
            let f = face_of(d);
            let a = d.abs().max_element();
            let (u, w) = (polylight_math::cubemap::FACE_AXES[f][0], polylight_math::cubemap::FACE_AXES[f][1]);
            let (x, y) = (u.dot(d) / a, w.dot(d) / a);
            let (cx, cy) = CROSS[f];
            let px = (cx * 192) as f64 + (x + 1.0) / 2.0 * 192.0 - 0.5;
            let py = (cy * 192) as f64 + (y + 1.0) / 2.0 * 192.0 - 0.5;
            let near = (-3i64..=3).any(|dy| {
                (-3i64..=3).any(|dx| {
                    let (qx, qy) = (px.round() as i64 + dx, py.round() as i64 + dy);
                    qx >= 0 && qy >= 0 && img.get(qx as usize, qy as usize) == LIGHT_COLOUR
                })
            });
            assert!(near, "light vertex {p} (face {}) not outlined at ({px:.1}, {py:.1})", FACE_NAMES[f]);
        }
    }

    #[test]
    fn no_light_and_small_faces() {
        let TreeFigure { image: img, layout: l, .. } = vertex_figure(&renderer(), &fig(32, Some(false))).unwrap();
        assert_eq!(l.light_pixels, [0; 6]);
        assert!(!img.pixels.contains(&LIGHT_COLOUR));
        // The legend moved to a strip under the cross, and the image grew for it.
        assert!(l.legend.y0 >= 3 * 32);
        assert!(l.legend.x1 <= img.width as i64 && l.info.y1 <= img.height as i64);
        assert!(ink(&img, &l.legend, [255; 3]) > 500);
        assert!(l.face_labels.is_empty());
        let e = vertex_figure(&renderer(), &FigureSettings { point: 99, ..fig(192, None) }).unwrap_err().to_string();
        assert!(e.contains("out of range"), "{e}");
        let e = vertex_figure(&renderer(), &fig(8, None)).unwrap_err().to_string();
        assert!(e.contains("face size"), "{e}");
    }

    #[test]
    fn with_visibility_loaded_the_figure_shows_the_cache_s_trees() {
        use polylight_core::progress::NoProgress;
        let dir = tempfile::tempdir().unwrap();
        let mut r = renderer();
        let settings = PrecomputeSettings { resolution: 8, ..PrecomputeSettings::default() };
        r.ensure_visibility(&dir.path().join("q.bspvt"), &settings, None, &NoProgress).unwrap();
        // The figure asks for R = 16, the cache has R = 8: the cache wins,
        // and its trees are drawn.
        let figure = vertex_figure(&r, &fig(64, Some(false))).unwrap();
        assert!(figure.from_cache && figure.summary.contains("R=8 "), "{}", figure.summary);
        let (nodes, _) = r.visibility().unwrap().trees.vertex_trees(0);
        assert!(figure.summary.contains(&format!("point 0: {} nodes", nodes.len())), "{}", figure.summary);
        let built =
            vertex_figure(&renderer(), &FigureSettings { precompute: settings, ..fig(64, Some(false)) }).unwrap();
        // The faces are the same picture (the info text says where the trees
        // came from, so it differs).
        let faces = |f: &TreeFigure| -> Vec<[u8; 3]> {
            f.layout
                .faces
                .iter()
                .flat_map(|r| (r.y0..r.y1).flat_map(move |y| (r.x0..r.x1).map(move |x| (x as usize, y as usize))))
                .map(|(x, y)| f.image.get(x, y))
                .collect()
        };
        assert!(faces(&built) == faces(&figure), "the same trees, built or loaded");
        assert!(built.image.pixels != figure.image.pixels, "the info text says which");
    }
}
