//! `report.md` and the figures of the paper's experiment, from its typed
//! results: Fig. 2 (reference | proposed | Wang et al. at the lowest order,
//! with a zoomed crop), the error heatmaps on one scale, the RMSE table,
//! Table 1 with the paper's numbers beside ours, and a plot of frame time
//! and RMSE against the order.

use super::{PAPER_TABLE1, PaperResults, PaperSettings};
use crate::EngineError;
use polylight_core::film::Image;
use polylight_core::integrator::sh::ShMethod;
use polylight_core::metrics::error_heatmap;
use polylight_core::tonemap::{Rgb8Image, ToneMap};
use polylight_io::atomic::write_bytes_atomic;
use polylight_io::figure::{Crop, FigureStyle, Panel, compose, draw_text};
use polylight_io::image::{read_exr, write_rgb8_png};
use std::fmt::Write;
use std::path::Path;

/// Writes `figure2.png`, `figure2_error.png`, `order_plot.png` and
/// `report.md` into `out`, reading the methods' images written there.
///
/// # Errors
/// Unreadable images, a crop outside the image, or write failures.
pub fn write(
    settings: &PaperSettings,
    results: &PaperResults,
    reference: &Image,
    out: &Path,
) -> Result<(), EngineError> {
    let n0 = *results.orders.iter().min().ok_or_else(|| EngineError::Settings("no orders".into()))?;
    let image = |m: ShMethod| -> Result<Image, EngineError> {
        let run = results.run(m, n0).ok_or_else(|| EngineError::Settings(format!("no {m} run at n = {n0}")))?;
        Ok(read_exr(&out.join(&run.image))?)
    };
    let (proposed, wang) = (image(ShMethod::Bspvt)?, image(ShMethod::Wang)?);
    let (w, h) = (results.width, results.height);
    let crop = match settings.crop {
        Some([x, y, width, height]) => Crop { x, y, width, height, zoom: 2 },
        None => Crop { x: w * 35 / 100, y: h * 62 / 100, width: w / 5, height: h / 5, zoom: 2 },
    };
    let tone = ToneMap::default();
    let figure = |panels: &[Panel], columns: usize| {
        compose(panels, Some(&crop), &FigureStyle { columns, ..FigureStyle::default() })
            .map_err(|e| EngineError::Settings(format!("figure: {e}")))
    };
    let panels = [
        Panel { image: tone.to_rgb8(reference), label: format!("Reference (MC, {} spp)", results.reference.spp) },
        Panel { image: tone.to_rgb8(&proposed), label: format!("Proposed (BSPVT), n={n0}") },
        Panel { image: tone.to_rgb8(&wang), label: format!("Wang et al., n={n0}") },
    ];
    write_rgb8_png(&out.join("figure2.png"), &figure(&panels, 3)?)?;
    let (hb, hmax) = error_heatmap(&proposed, reference, None)?;
    let (hw, _) = error_heatmap(&wang, reference, Some(hmax))?;
    let heat = [
        Panel { image: hb, label: format!("|error| proposed, n={n0} (white = {hmax:.3})") },
        Panel { image: hw, label: format!("|error| Wang et al., n={n0} (same scale)") },
    ];
    write_rgb8_png(&out.join("figure2_error.png"), &figure(&heat, 2)?)?;
    write_rgb8_png(&out.join("order_plot.png"), &plot_vs_order(results))?;
    write_bytes_atomic(&out.join("report.md"), markdown(results).as_bytes())?;
    Ok(())
}

/// The report's text.
#[must_use]
pub fn markdown(results: &PaperResults) -> String {
    let mut r = String::new();
    let n0 = results.orders.iter().min().copied().unwrap_or(4);
    let _ = writeln!(r, "# polylight — the paper's experiment\n");
    let _ = writeln!(r, "Command: `{}`; {} threads.\n", results.command, results.threads);
    let _ = writeln!(
        r,
        "Scene `{}`: {} vertices ({} seen by the camera), {} triangles, {}×{} pixels.\n",
        results.scene, results.vertices, results.visible_vertices, results.triangles, results.width, results.height
    );
    let _ = writeln!(r, "**BRDFs:**");
    for n in &results.materials {
        let _ = writeln!(r, "- {n}");
    }
    let _ = writeln!(r, "\n## Fig. 2 — reference | proposed | Wang et al. (n = {n0})\n\n![figure 2](figure2.png)\n");
    let _ = writeln!(
        r,
        "The framed crop (shadows under the claws) is shown zoomed below each image. Per-pixel error against the reference, on one colour scale for both methods:\n\n![error heatmaps](figure2_error.png)\n"
    );
    let _ = writeln!(r, "## RMSE against the Monte Carlo reference (linear RGB over covered pixels)\n");
    let _ = writeln!(
        r,
        "| n | proposed (BSPVT) | Wang et al. | unshadowed | proposed / Wang | proposed, tone-mapped | Wang, tone-mapped | proposed vs per-vertex MC | Wang vs per-vertex MC |"
    );
    let _ = writeln!(r, "|---|---|---|---|---|---|---|---|---|");
    for &n in &results.orders {
        let runs =
            (results.run(ShMethod::Bspvt, n), results.run(ShMethod::Wang, n), results.run(ShMethod::Unshadowed, n));
        if let (Some(b), Some(w), Some(u)) = runs {
            let _ = writeln!(
                r,
                "| {n} | {:.4e} | {:.4e} | {:.4e} | {:.3} | {:.4e} | {:.4e} | {:.4e} | {:.4e} |",
                b.rmse_linear,
                w.rmse_linear,
                u.rmse_linear,
                b.rmse_linear / w.rmse_linear,
                b.rmse_tonemapped,
                w.rmse_tonemapped,
                b.rmse_vs_per_vertex_reference,
                w.rmse_vs_per_vertex_reference
            );
        }
    }
    let p = results.paper;
    let _ = writeln!(
        r,
        "\nThe paper (n = 4): proposed {:.3e}, Wang et al. {:.3e} (ratio {:.3}). Its scene, camera, tone map and reference are not published, so absolute values are not comparable; ratios are.\n",
        p.proposed,
        p.wang,
        p.proposed / p.wang
    );
    let _ = writeln!(
        r,
        "## Table 1 — time per frame (shading every vertex the camera sees; median of {} frames)\n",
        results.frames
    );
    let _ = writeln!(
        r,
        "| n | proposed: light+view | Wang et al.: light+view | proposed / Wang | unshadowed | proposed / unshadowed | camera-only frame (view step, proposed) | paper: proposed | paper: Wang et al. |"
    );
    let _ = writeln!(r, "|---|---|---|---|---|---|---|---|---|");
    for &n in &results.orders {
        let runs =
            (results.run(ShMethod::Bspvt, n), results.run(ShMethod::Wang, n), results.run(ShMethod::Unshadowed, n));
        if let (Some(b), Some(w), Some(u)) = runs {
            let paper = PAPER_TABLE1.iter().find(|p| p.0 == n).map_or(("—", "—"), |p| (p.1, p.2));
            let _ = writeln!(
                r,
                "| {n} | {:.1} ms | {:.1} ms | {:.3} | {:.1} ms | {:.2} | {:.1} ms | {} | {} |",
                b.frame_ms,
                w.frame_ms,
                b.frame_ms / w.frame_ms,
                u.frame_ms,
                b.frame_ms / u.frame_ms,
                b.view_step_ms,
                paper.0,
                paper.1
            );
        }
    }
    let _ = writeln!(
        r,
        "\nImage formation (gather of vertex radiance into pixels from cached primary hits) is timed separately: {:.1} ms per frame.\n",
        results.runs.first().map_or(f64::NAN, |x| x.gather_ms)
    );
    let _ = writeln!(r, "![time and RMSE vs n](order_plot.png)\n");
    let pc = &results.precompute;
    let time = match (pc.seconds, pc.cached) {
        (Some(s), false) => format!("{s:.1} s"),
        (Some(s), true) => format!("{s:.1} s (from cache; time of the run that made it)"),
        (None, _) => "from cache (made by an earlier run whose time was not recorded here)".to_string(),
    };
    let _ = writeln!(
        r,
        "## Precomputation\n\n- settings: {}\n- time: {time}\n- trees: {:.0} B/vertex, {} nodes, max depth {}, leaves (V=0, V=1, partial) {:?}\n- SH visibility: {} B/vertex\n",
        pc.settings, pc.tree_bytes_per_vertex, pc.nodes, pc.max_depth, pc.leaves, pc.sh_visibility_bytes_per_vertex
    );
    let _ = writeln!(
        r,
        "## Reference\n\nPer-pixel Monte Carlo, {} spp per pixel and light ({:.1} s), solid-angle light sampling, visibility by rays to infinity (the BSPVT's definition). A per-vertex reference ({} spp, same interpolation as the methods) separates approximation error from interpolation error.\n",
        results.reference.spp, results.reference.seconds, results.reference.per_vertex_spp
    );
    let _ = writeln!(r, "All numbers: `results.json`.");
    r
}

/// Two small line plots side by side: frame time (log scale) and RMSE vs n.
fn plot_vs_order(results: &PaperResults) -> Rgb8Image {
    let (pw, ph, pad) = (360usize, 240usize, 40usize);
    let mut img = Rgb8Image::filled(2 * pw + 3 * pad, ph + 2 * pad, [255, 255, 255]);
    let colours =
        [(ShMethod::Bspvt, [200u8, 40, 40]), (ShMethod::Wang, [40, 80, 200]), (ShMethod::Unshadowed, [120, 120, 120])];
    let mut orders = results.orders.clone();
    orders.sort_unstable();
    type Value = fn(&super::Run) -> f64;
    let panels: [(&str, Value); 2] =
        [("frame time (log)", |r| r.frame_ms.max(1e-3).log10()), ("RMSE (linear)", |r| r.rmse_linear)];
    for (panel, (title, f)) in panels.into_iter().enumerate() {
        let x0 = pad + panel * (pw + pad);
        let vals: Vec<f64> = results.runs.iter().map(f).filter(|v| v.is_finite()).collect();
        let (lo, hi) = vals.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| (a.min(v), b.max(v)));
        let span = if hi > lo { hi - lo } else { 1.0 };
        for x in 0..pw {
            img.put(x0 + x, pad + ph, [0, 0, 0]);
        }
        for y in 0..ph {
            img.put(x0, pad + y, [0, 0, 0]);
        }
        draw_text(&mut img, x0, 8, title, 2, [0, 0, 0]);
        let xpos = |k: usize| x0 + 20 + k * (pw - 40) / orders.len().saturating_sub(1).max(1);
        for (k, n) in orders.iter().enumerate() {
            draw_text(&mut img, xpos(k), pad + ph + 6, &format!("n={n}"), 1, [0, 0, 0]);
        }
        for (li, (m, c)) in colours.iter().enumerate() {
            draw_text(&mut img, x0 + 10, pad + 6 + 12 * li, m.name(), 1, *c);
            let pts: Vec<(usize, usize)> = orders
                .iter()
                .enumerate()
                .filter_map(|(k, &n)| {
                    results
                        .run(*m, n)
                        .map(|r| (xpos(k), pad + ph - 10 - (((f(r) - lo) / span) * (ph - 30) as f64) as usize))
                })
                .collect();
            for p in pts.windows(2) {
                let steps = 200;
                for s in 0..=steps {
                    let t = s as f64 / steps as f64;
                    let x = (p[0].0 as f64 + t * (p[1].0 as f64 - p[0].0 as f64)) as usize;
                    let y = (p[0].1 as f64 + t * (p[1].1 as f64 - p[0].1 as f64)) as usize;
                    img.put(x, y, *c);
                }
            }
            for &(x, y) in &pts {
                for dx in 0..5 {
                    for dy in 0..5 {
                        img.put(x + dx - 2, y + dy - 2, *c);
                    }
                }
            }
        }
    }
    img
}
