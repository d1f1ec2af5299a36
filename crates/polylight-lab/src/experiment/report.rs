//! `report.md` and the figures of the paper's experiment, from its typed
//! results: Fig. 2 (reference | proposed | Wang et al. at the lowest order,
//! with a zoomed crop), the error heatmaps on one scale beside the
//! interpolation error (per-vertex MC against the reference), the RMSE
//! tables and Table 1 (the paper's numbers beside ours) for every shading
//! mesh, the meshes, the per-vertex errors against the per-vertex reference
//! (RMSE, edge noise, bias; `figure_vertex_error.png` is drawn by
//! [`super::run`], which holds the per-vertex values), and a plot of frame
//! time and RMSE against the order.

use super::{MeshVariant, PAPER_TABLE1, PaperResults, PaperSettings, Run};
use polylight_core::methods::ShMethod;
use polylight_core::metrics::error_heatmap;
use polylight_core::render::ShadingMode;
use polylight_core::render::film::Image;
use polylight_core::tonemap::{Rgb8Image, ToneMap};
use polylight_engine::EngineError;
use polylight_io::atomic::write_bytes_atomic;
use polylight_io::image::{read_exr, write_rgb8_png};
use polylight_plot::figure::{Crop, FigureStyle, Panel, compose};
use polylight_plot::plot::{Axis, LinePlot, PALETTE, PlotError, Series, render_row};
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
    let per_vertex = read_exr(&out.join("reference_per_vertex.exr"))?;
    let (hi, _) = error_heatmap(&per_vertex, reference, Some(hmax))?;
    let heat = [
        Panel { image: hb, label: format!("|error| proposed, n={n0} (white = {hmax:.3})") },
        Panel { image: hw, label: format!("|error| Wang et al., n={n0} (same scale)") },
        Panel { image: hi, label: "|error| of interpolation alone: per-vertex MC (same scale)".to_string() },
    ];
    write_rgb8_png(&out.join("figure2_error.png"), &figure(&heat, 3)?)?;
    if let Some((vertex, pixel, n)) = shading_pair(results) {
        let (v, p) = (read_exr(&out.join(&vertex.image))?, read_exr(&out.join(&pixel.image))?);
        let (hv, hmax) = error_heatmap(&v, reference, None)?;
        let (hp, _) = error_heatmap(&p, reference, Some(hmax))?;
        let panels = [
            Panel { image: tone.to_rgb8(&v), label: format!("Proposed, vertex shading, n={n}") },
            Panel { image: tone.to_rgb8(&p), label: format!("Proposed, pixel shading, n={n}") },
            Panel { image: hv, label: format!("|error| vertex shading (white = {hmax:.3})") },
            Panel { image: hp, label: "|error| pixel shading (same scale)".to_string() },
        ];
        write_rgb8_png(&out.join("figure_shading.png"), &figure(&panels, 2)?)?;
    }
    let plot = plot_vs_order(results).map_err(|e| EngineError::Settings(format!("order plot: {e}")))?;
    write_rgb8_png(&out.join("order_plot.png"), &plot)?;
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
        "Scene `{}`: {} vertices ({} seen by the camera), {} triangles, {}×{} pixels; pixel filter `{}`, {} samples per pixel for the per-vertex methods' image formation (the reference places each of its samples at its own sub-pixel position).\n",
        results.scene,
        results.vertices,
        results.visible_vertices,
        results.triangles,
        results.width,
        results.height,
        results.film.filter.name(),
        results.film.samples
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
    let _ = writeln!(r, "## Shading meshes\n");
    let _ = writeln!(
        r,
        "| mesh | points | seen by the camera | triangles | precompute | interpolation RMSE (per-vertex MC vs reference) |"
    );
    let _ = writeln!(r, "|---|---|---|---|---|---|");
    for m in &results.meshes {
        let time = match (m.precompute.seconds, m.precompute.cached) {
            (Some(s), false) => format!("{s:.1} s"),
            (Some(s), true) => format!("{s:.1} s (cached)"),
            (None, _) => "cached (time not recorded)".to_string(),
        };
        let _ = writeln!(
            r,
            "| {} | {} | {} | {} | {time} | {:.4e} |",
            mesh_label(m.variant),
            m.points,
            m.visible_points,
            m.triangles,
            m.interpolation_rmse
        );
    }
    let _ = writeln!(
        r,
        "\nThe input mesh is the paper's set-up. The refined mesh bisects triangles where neighbouring points disagree about their visibility (light-independent; `ARCHITECTURE.md` § Refinement); the uniform mesh has the same number of points spread evenly, for comparison.\n"
    );
    // The ratio column's heading: the peer of real-time engines (Heitz et al. 2018).
    let ratio =
        results.ratio_runs.first().map_or_else(|| "ratio".to_string(), |x| format!("ratio, S = {}", x.shadow_rays));
    let _ = writeln!(r, "## RMSE against the Monte Carlo reference (linear RGB over covered pixels)\n");
    let _ = writeln!(
        r,
        "| mesh | shading | n | proposed (BSPVT) | Wang et al. | {ratio} | unshadowed | proposed / Wang | proposed, rel. | proposed, tone-mapped | Wang, tone-mapped | proposed vs per-vertex MC | Wang vs per-vertex MC |"
    );
    let _ = writeln!(r, "|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    for (v, s, n, [b, w, u]) in method_rows(results) {
        let ratio_rmse = results.ratio_run(v, s, n).map(|x| x.rmse_linear);
        let _ = writeln!(
            r,
            "| {} | {s} | {n} | {:.4e} | {:.4e} | {} | {:.4e} | {:.3} | {:.2} % | {:.4e} | {:.4e} | {} | {} |",
            v.name(),
            b.rmse_linear,
            w.rmse_linear,
            sci(ratio_rmse),
            u.rmse_linear,
            b.rmse_linear / w.rmse_linear,
            100.0 * b.rel_rmse_linear,
            b.rmse_tonemapped,
            w.rmse_tonemapped,
            sci(b.rmse_vs_per_vertex_reference),
            sci(w.rmse_vs_per_vertex_reference)
        );
    }
    if results.shadings().iter().any(|s| *s != ShadingMode::Vertex) {
        let _ = writeln!(
            r,
            "\n*Pixel* shading evaluates the BRDF side per pixel from the per-point light step, once per triangle a pixel's samples hit, at their weighted centroid; *sample* shading at every pixel sample (visibility stays per point in both; `ARCHITECTURE.md` § Per-pixel shading). Their image formation differs from the per-vertex reference's, so that comparison is left out (—)."
        );
        if shading_pair(results).is_some() {
            let _ = writeln!(r, "\n![vertex vs pixel shading](figure_shading.png)");
        }
    }
    if !results.ratio_runs.is_empty() {
        let _ = writeln!(
            r,
            "\n*{ratio}*: the unshadowed SH light step times a stochastic shadow ratio of S rays per light and shading evaluation (Heitz, Hill & McGuire 2018; `docs/method.md` §9): no precomputation; noise-free where the light is wholly visible or blocked. Its rays are cast per point in vertex shading, per pixel and triangle in pixel shading (— where it was not run)."
        );
    }
    vertex_diagnostics(&mut r, results);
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
        "## Table 1 — time per frame (shading every point the camera sees; median of {} frames)\n",
        results.frames
    );
    let _ = writeln!(
        r,
        "| mesh | shading | n | proposed: light+view | Wang et al.: light+view | {ratio}: light+view | proposed / Wang | unshadowed | proposed / unshadowed | camera-only frame (view step, proposed) | paper: proposed | paper: Wang et al. |"
    );
    let _ = writeln!(r, "|---|---|---|---|---|---|---|---|---|---|---|---|");
    for (v, s, n, [b, w, u]) in method_rows(results) {
        let paper = PAPER_TABLE1
            .iter()
            .find(|p| p.0 == n && v == MeshVariant::Input && s == ShadingMode::Vertex)
            .map_or(("—", "—"), |p| (p.1, p.2));
        let _ = writeln!(
            r,
            "| {} | {s} | {n} | {:.1} ms | {:.1} ms | {} | {:.3} | {:.1} ms | {:.2} | {:.1} ms | {} | {} |",
            v.name(),
            b.frame_ms,
            w.frame_ms,
            results.ratio_run(v, s, n).map_or_else(|| "—".to_string(), |x| format!("{:.1} ms", x.frame_ms)),
            b.frame_ms / w.frame_ms,
            u.frame_ms,
            b.frame_ms / u.frame_ms,
            b.view_step_ms,
            paper.0,
            paper.1
        );
    }
    let _ = writeln!(
        r,
        "\nImage formation (gather of point radiance into pixels from cached primary hits, {} samples per pixel) is timed separately: {:.1} ms per frame.\n",
        results.film.samples,
        results.runs.iter().find(|x| x.shading == ShadingMode::Vertex).map_or(f64::NAN, |x| x.gather_ms)
    );
    let _ = writeln!(r, "![time and RMSE vs n](order_plot.png)\n");
    let pc = &results.meshes[0].precompute;
    let _ = writeln!(
        r,
        "## Precomputation\n\n- settings: {}\n- trees: {:.0} B/point, {} nodes, max depth {}, leaves (V=0, V=1, partial) {:?}\n- SH visibility: {} B/point\n",
        pc.settings, pc.tree_bytes_per_vertex, pc.nodes, pc.max_depth, pc.leaves, pc.sh_visibility_bytes_per_vertex
    );
    let _ = writeln!(
        r,
        "## Reference\n\nPer-pixel Monte Carlo, {} spp per pixel and light ({:.1} s), solid-angle light sampling, visibility by rays to infinity (the BSPVT's definition); each sample has its own sub-pixel position (pixel filter `{}`). A per-vertex reference per mesh ({} spp, same interpolation as the methods) separates approximation error from interpolation error.\n",
        results.reference.spp,
        results.reference.seconds,
        results.film.filter.name(),
        results.reference.per_vertex_spp
    );
    let _ = writeln!(r, "All numbers: `results.json`.");
    r
}

/// The section on per-vertex errors (`crate::diagnostics`): per mesh,
/// method and order, the RMSE, edge noise and bias of the vertex-shaded
/// radiance against the per-vertex reference over the seen points, the
/// reference's own share, and the error maps of the input mesh.
fn vertex_diagnostics(r: &mut String, results: &PaperResults) {
    let rows: Vec<_> = method_rows(results)
        .into_iter()
        .filter(|(_, s, _, [b, w, _])| {
            *s == ShadingMode::Vertex && b.vertex_errors.is_some() && w.vertex_errors.is_some()
        })
        .collect();
    if rows.is_empty() {
        return;
    }
    let _ = writeln!(r, "\n## Per-vertex errors: each method against the per-vertex Monte Carlo reference\n");
    let _ = writeln!(
        r,
        "Radiance at the shading points the camera sees, without the interpolation both share. *RMSE* over points and channels; *edge noise* is the RMS difference of the errors at the two ends of a mesh edge (vertex-to-vertex noise, seen as mottling; independent errors give √2 × RMSE, a smooth error ≈ 0); *bias* is the mean signed error.\n"
    );
    let _ = writeln!(
        r,
        "| mesh | n | proposed RMSE | Wang RMSE | proposed edge noise | Wang edge noise | proposed bias | Wang bias |"
    );
    let _ = writeln!(r, "|---|---|---|---|---|---|---|---|");
    for (v, _, n, [b, w, _]) in rows {
        let (Some(eb), Some(ew)) = (b.vertex_errors, w.vertex_errors) else { continue };
        let _ = writeln!(
            r,
            "| {} | {n} | {:.4e} | {:.4e} | {:.4e} | {:.4e} | {:+.3e} | {:+.3e} |",
            v.name(),
            eb.rmse,
            ew.rmse,
            eb.edge_noise,
            ew.edge_noise,
            eb.bias,
            ew.bias
        );
    }
    let _ = writeln!(r);
    for m in &results.meshes {
        if let Some(noise) = m.reference_noise {
            let _ = writeln!(
                r,
                "- {} mesh: the reference's own noise contributes at most about {:.2e} to the RMSE and {:.2e} to the edge noise ({} spp per point; the i.i.d. variance estimate, which overstates a stratified estimator's noise).",
                m.variant.name(),
                noise.rmse,
                noise.edge_noise,
                results.reference.per_vertex_spp
            );
        }
    }
    let _ = writeln!(
        r,
        "\n|error| per point on the input mesh (rows: orders; columns: proposed, Wang et al.), interpolated over the triangles for display, one colour scale:\n\n![per-vertex error maps](figure_vertex_error.png)"
    );
}

/// The proposed method's vertex- and pixel-shaded runs at the highest
/// order on the input mesh, if both were run.
/// Every (mesh, shading, order) of the results with the runs of all three
/// methods (proposed, Wang et al., unshadowed), in the tables' order.
fn method_rows(results: &PaperResults) -> Vec<(MeshVariant, ShadingMode, usize, [&Run; 3])> {
    let mut rows = Vec::new();
    for m in &results.meshes {
        for s in results.shadings() {
            for &n in &results.orders {
                let run = |method| results.run_shaded(m.variant, s, method, n);
                if let (Some(b), Some(w), Some(u)) =
                    (run(ShMethod::Bspvt), run(ShMethod::Wang), run(ShMethod::Unshadowed))
                {
                    rows.push((m.variant, s, n, [b, w, u]));
                }
            }
        }
    }
    rows
}

fn shading_pair(results: &PaperResults) -> Option<(&Run, &Run, usize)> {
    let n = *results.orders.iter().max()?;
    let get = |s| results.run_shaded(MeshVariant::Input, s, ShMethod::Bspvt, n);
    Some((get(ShadingMode::Vertex)?, get(ShadingMode::Pixel)?, n))
}

/// `x` in the tables' scientific format, `—` for none.
fn sci(x: Option<f64>) -> String {
    x.map_or("—".to_string(), |x| format!("{x:.4e}"))
}

/// A mesh's name in tables.
fn mesh_label(v: MeshVariant) -> &'static str {
    match v {
        MeshVariant::Input => "input (paper)",
        MeshVariant::Refined => "refined",
        MeshVariant::Uniform => "uniform",
    }
}

/// Frame time (log scale) and RMSE against the order, side by side, one
/// series per method.
///
/// # Errors
/// Nothing to plot (no finite values).
/// Time and error against the order, of the runs in one shading mode: the
/// first that ran (vertex shading, the paper's, when it did), so that each
/// line joins one mode's runs.
fn plot_vs_order(results: &PaperResults) -> Result<Rgb8Image, PlotError> {
    let shading = results.shadings().first().copied().unwrap_or_default();
    let mut orders: Vec<f64> = results.orders.iter().map(|&n| n as f64).collect();
    orders.sort_by(f64::total_cmp);
    let n_axis = Axis::linear("SH order n", "").with_ticks_at(&orders);
    let colours = [(ShMethod::Bspvt, PALETTE[1]), (ShMethod::Wang, PALETTE[0]), (ShMethod::Unshadowed, PALETTE[7])];
    let series = |value: fn(&Run) -> f64| -> Vec<Series> {
        let mut out = Vec::new();
        for mesh in [MeshVariant::Input, MeshVariant::Refined] {
            for &(m, c) in &colours {
                if mesh == MeshVariant::Refined && m != ShMethod::Bspvt {
                    continue;
                }
                let mut points: Vec<(f64, f64)> = results
                    .runs
                    .iter()
                    .filter(|r| r.method == m && r.mesh == mesh && r.shading == shading)
                    .map(|r| (r.order as f64, value(r)))
                    .filter(|(_, v)| v.is_finite() && *v > 0.0)
                    .collect();
                points.sort_by(|a, b| a.0.total_cmp(&b.0));
                let mut s = if mesh == MeshVariant::Refined {
                    Series::new("proposed, refined mesh", PALETTE[2], points)
                } else {
                    Series::new(method_label(m), c, points)
                };
                if mesh == MeshVariant::Refined {
                    s.line = polylight_plot::plot::LineStyle::Dashed;
                }
                if !s.points.is_empty() {
                    out.push(s);
                }
            }
        }
        out
    };
    let time = LinePlot {
        title: format!("time per frame (light + view step), {shading} shading"),
        x: n_axis.clone(),
        y: Axis::log10("frame time", "ms"),
        series: series(|r| r.frame_ms),
        size: (520, 360),
    };
    let error = LinePlot {
        title: format!("error against the Monte Carlo reference, {shading} shading"),
        x: n_axis,
        y: Axis::linear("RMSE", "linear RGB"),
        series: series(|r| r.rmse_linear),
        size: (520, 360),
    };
    render_row(&[time, error], 16)
}

/// A method's name in figures.
pub(crate) fn method_label(m: ShMethod) -> &'static str {
    match m {
        ShMethod::Bspvt => "proposed (BSPVT)",
        ShMethod::Wang => "Wang et al.",
        ShMethod::Unshadowed => "unshadowed",
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::experiment::{MeshInfo, PAPER_RMSE, PrecomputeInfo, ReferenceInfo, ReferenceNoise, VertexErrors};
    use polylight_core::methods::sh::LightStepStats;
    use polylight_core::visibility::PrecomputeSettings;

    /// Results with plausible numbers at n = 4, 8, 16 for every method.
    fn results() -> PaperResults {
        let mut runs = Vec::new();
        for (k, &n) in [4usize, 8, 16].iter().enumerate() {
            for (m, ms, rmse) in [
                (ShMethod::Bspvt, [44.0, 90.0, 220.0][k], [1.5e-2, 9.1e-3, 9.0e-3][k]),
                (ShMethod::Wang, [16.0, 85.0, 1780.0][k], [3.5e-2, 1.4e-2, 9.0e-3][k]),
                (ShMethod::Unshadowed, [12.0, 34.0, 135.0][k], [8.8e-2, 8.3e-2, 8.3e-2][k]),
            ] {
                runs.push(Run {
                    mesh: MeshVariant::Input,
                    shading: ShadingMode::Vertex,
                    method: m,
                    order: n,
                    light_step_ms: ms - 3.0,
                    view_step_ms: 3.0,
                    frame_ms: ms,
                    gather_ms: 4.0,
                    rmse_linear: rmse,
                    rmse_tonemapped: 2.0 * rmse,
                    rel_rmse_linear: 3.0 * rmse,
                    rmse_vs_per_vertex_reference: Some(0.5 * rmse),
                    vertex_errors: (m != ShMethod::Unshadowed).then_some(VertexErrors {
                        rmse: 0.25 * rmse,
                        edge_noise: 0.1 * rmse,
                        bias: -0.01 * rmse,
                    }),
                    work: LightStepStats::default(),
                    image: format!("{m}_n{n}.exr"),
                });
            }
        }
        PaperResults {
            command: "polylight paper".into(),
            scene: "scenes/dragon.toml".into(),
            effective_scene: "out/paper/scene.toml".into(),
            materials: vec!["wood: a stand-in".into()],
            vertices: 100,
            visible_vertices: 40,
            triangles: 180,
            width: 64,
            height: 36,
            threads: 2,
            frames: 3,
            orders: vec![4, 8, 16],
            film: polylight_core::render::film::FilmSettings::default(),
            reference: ReferenceInfo { spp: 256, seconds: 20.0, cached: false, per_vertex_spp: 1024 },
            meshes: vec![MeshInfo {
                variant: MeshVariant::Input,
                refine: None,
                points: 100,
                visible_points: 40,
                triangles: 180,
                precompute: PrecomputeInfo {
                    settings: PrecomputeSettings::default(),
                    key: "00".into(),
                    seconds: None,
                    cached: true,
                    tree_bytes_per_vertex: 846.0,
                    sh_visibility_bytes_per_vertex: 1024,
                    nodes: 10,
                    max_depth: 3,
                    leaves: [1, 2, 3],
                },
                per_vertex_reference_seconds: 8.0,
                interpolation_rmse: 8.3e-3,
                reference_noise: Some(ReferenceNoise { rmse: 2e-4, edge_noise: 3e-4 }),
            }],
            runs,
            ratio_runs: Vec::new(),
            paper: PAPER_RMSE,
            total_seconds: 80.0,
        }
    }

    /// The plot renders every method in both panels; the markdown has one
    /// table row per order in both tables, the ratios computed from the
    /// runs, and says when the precompute time is unknown. Set
    /// `POLYLIGHT_PLOT_SAMPLES=DIR` to keep the plot for a look.
    #[test]
    fn report_tables_and_plot_come_from_the_results() {
        let r = results();
        let plot = plot_vs_order(&r).unwrap();
        assert!(plot.width > 1000 && plot.height >= 360);
        for c in [PALETTE[0], PALETTE[1], PALETTE[7]] {
            assert!(plot.pixels.contains(&c), "series colour {c:?} missing");
        }
        if let Ok(dir) = std::env::var("POLYLIGHT_PLOT_SAMPLES") {
            polylight_io::image::write_rgb8_png(&Path::new(&dir).join("order_plot.png"), &plot).unwrap();
        }
        // Runs in a second shading mode do not join the vertex-shading lines.
        let mut both = results();
        let pixel: Vec<Run> = both
            .runs
            .iter()
            .map(|x| Run { shading: ShadingMode::Pixel, frame_ms: 40.0 * x.frame_ms, ..x.clone() })
            .collect();
        both.runs.extend(pixel);
        assert!(plot_vs_order(&both).unwrap() == plot, "the plot shows one shading mode");
        let md = markdown(&r);
        for n in [4, 8, 16] {
            assert_eq!(md.matches(&format!("\n| input | vertex | {n} |")).count(), 2, "{md}");
        }
        assert!(md.contains("| input | vertex | 4 | 44.0 ms | 16.0 ms | — | 2.750 | 12.0 ms | 3.67 |"), "{md}");
        assert!(md.contains("| input | vertex | 4 | 1.5000e-2 | 3.5000e-2 | — | 8.8000e-2 | 0.429 | 4.50 % |"), "{md}");
        // The ratio column, where it was run (here n = 4 only).
        let mut with_ratio = results();
        with_ratio.ratio_runs.push(super::super::RatioRun {
            mesh: MeshVariant::Input,
            shading: ShadingMode::Vertex,
            order: 4,
            shadow_rays: 4,
            light_step_ms: 10.0,
            view_step_ms: 30.0,
            frame_ms: 40.0,
            rmse_linear: 2.5e-2,
            rmse_tonemapped: 5e-2,
            rel_rmse_linear: 7.5e-2,
            rays: 1000,
            image: "ratio_s4_n4.exr".into(),
        });
        let md = markdown(&with_ratio);
        assert!(md.contains("| ratio, S = 4 |") && md.contains("| ratio, S = 4: light+view |"), "{md}");
        assert!(md.contains("| input | vertex | 4 | 44.0 ms | 16.0 ms | 40.0 ms | 2.750 |"), "{md}");
        assert!(md.contains("| input | vertex | 4 | 1.5000e-2 | 3.5000e-2 | 2.5000e-2 | 8.8000e-2 |"), "{md}");
        assert!(md.contains("| input | vertex | 8 | 9.1000e-3 | 1.4000e-2 | — |"), "{md}");
        assert!(md.contains("time not recorded"), "{md}");
        // The per-vertex section: one row per order, from the runs.
        assert!(
            md.contains("| input | 4 | 3.7500e-3 | 8.7500e-3 | 1.5000e-3 | 3.5000e-3 | -1.500e-4 | -3.500e-4 |"),
            "{md}"
        );
        assert!(md.contains("contributes at most about 2.00e-4 to the RMSE and 3.00e-4 to the edge noise"), "{md}");
        assert!(md.contains("figure_vertex_error.png"), "{md}");
    }
}
