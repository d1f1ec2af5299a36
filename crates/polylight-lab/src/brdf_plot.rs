//! The BRDF lobe figure (`polylight brdf plot`): per view angle θo, a polar
//! plot of `f_r·cos θi` (luminance) in the plane of incidence with its SH
//! reconstructions of several orders, each projected at exactly that θo.

use crate::LabError;
use glam::DVec3;
use polylight_core::brdf::Brdf;
use polylight_core::brdf::sh_projection::{BrdfShTable, ProjectionSettings};
use polylight_core::progress::NoProgress;
use polylight_core::tonemap::Rgb8Image;
use polylight_engine::EngineError;
use polylight_plot::plot::{self, LegendEntry, PALETTE, PolarPlot, Ray, Series};

/// Colours of the SH reconstructions, one per order (cycled): red, green,
/// blue, orange, purple, cyan.
pub const ORDER_COLOURS: [[u8; 3]; 6] = [PALETTE[1], PALETTE[2], PALETTE[0], PALETTE[3], PALETTE[4], PALETTE[5]];
/// Colour of the measured (or analytic) BRDF curve.
pub const BRDF_COLOUR: [u8; 3] = [0, 0, 0];
/// Colours of the view and mirror-direction rays.
const VIEW_COLOUR: [u8; 3] = [90, 90, 220];
const MIRROR_COLOUR: [u8; 3] = [150, 150, 150];
/// Size of one polar panel (pixels).
pub const PANEL_SIZE: (usize, usize) = (340, 250);
/// Samples of each curve over θi ∈ [−90°, 90°] (every 0.25°).
const CURVE_SAMPLES: usize = 721;

/// The figure of `brdf` (named `source` in its caption) at the view angles
/// `thetas` (degrees, each in `[0, 90)`) with SH reconstructions of `orders`
/// (each in `1 ..= MAX_ORDER`): one panel per angle, a caption and a legend.
///
/// # Errors
/// No orders or angles, an order or angle out of range, a plot failure.
pub fn lobe_figure(brdf: &dyn Brdf, source: &str, orders: &[usize], thetas: &[f64]) -> Result<Rgb8Image, LabError> {
    let bad = |m: String| LabError::Engine(EngineError::Settings(m));
    let max_order = *orders.iter().max().ok_or_else(|| bad("no SH orders to plot".into()))?;
    for &o in orders {
        polylight_engine::settings::validate_order(o).map_err(|e| bad(format!("orders: {e}")))?;
    }
    if thetas.is_empty() || thetas.iter().any(|t| !(0.0..90.0).contains(t)) {
        return Err(bad("view angles must be finite and in [0, 90) degrees".into()));
    }
    let mut panels = Vec::new();
    for &deg in thetas {
        let theta_o = deg.to_radians();
        // Project at this θo only: a one-bin table has its centre at 45°, so
        // evaluate through a wrapper that rotates the bin to θo.
        let fixed = FixedView { brdf, theta_o };
        let table = BrdfShTable::project(
            &fixed,
            ProjectionSettings { order: max_order, bins: 1, ..ProjectionSettings::default() },
            &NoProgress,
        )
        .map_err(|e| LabError::Engine(EngineError::Settings(format!("projecting the BRDF: {e}"))))?;
        let wo = DVec3::new(theta_o.sin(), 0.0, theta_o.cos());
        // Angle a from the normal, positive towards +x (the view side).
        let curve = |f: &dyn Fn(DVec3) -> f64| -> Vec<(f64, f64)> {
            (0..CURVE_SAMPLES)
                .map(|s| {
                    let a = -std::f64::consts::FRAC_PI_2 + std::f64::consts::PI * s as f64 / (CURVE_SAMPLES - 1) as f64;
                    let wi = DVec3::new(a.sin(), 0.0, a.cos());
                    (a, f(wi))
                })
                .collect()
        };
        let mut curves: Vec<Series> = orders
            .iter()
            .enumerate()
            .map(|(k, &order)| Series {
                marker: false,
                ..Series::new(
                    &format!("SH n = {order}"),
                    ORDER_COLOURS[k % ORDER_COLOURS.len()],
                    curve(&|wi| luminance(table.reconstruct(0, order, wi))),
                )
            })
            .collect();
        // The BRDF last, on top.
        curves.push(Series {
            marker: false,
            ..Series::new("BRDF", BRDF_COLOUR, curve(&|wi| luminance(brdf.eval(wo, wi)) * wi.z))
        });
        let p = PolarPlot {
            title: format!("θo = {deg}°"),
            radius_label: "radius: f_r·cos θi (sr⁻¹)".into(),
            curves,
            rays: vec![
                Ray { name: "view direction ωo".into(), angle: theta_o, colour: VIEW_COLOUR },
                Ray { name: "mirror direction".into(), angle: -theta_o, colour: MIRROR_COLOUR },
            ],
            r_max: None,
            legend: false,
            size: PANEL_SIZE,
        };
        panels.push(p);
    }
    let legend_entries: Vec<LegendEntry> = panels[0].legend_entries();
    let row = plot::hstack(&panels.iter().map(PolarPlot::render).collect::<Result<Vec<_>, _>>()?, 0, [255, 255, 255])?;
    let caption = plot::caption(
        &format!(
            "{source}: f_r·cos θi (luminance) in the plane of incidence and its SH reconstructions \
             (negative SH values drawn at 0)"
        ),
        row.width,
        plot::LABEL_PX,
    )?;
    let legend = plot::legend(&legend_entries, row.width)?;
    Ok(plot::vstack(&[caption, row, legend], 0, [255, 255, 255])?)
}

/// Presents `brdf` at a fixed view θo to a one-bin projection (whose bin
/// centre is 45°): `eval` ignores the given `wo` (always the bin centre) and
/// uses `(sin θo, 0, cos θo)` instead.
#[derive(Debug)]
struct FixedView<'a> {
    brdf: &'a dyn Brdf,
    theta_o: f64,
}

impl Brdf for FixedView<'_> {
    fn eval(&self, _wo: DVec3, wi: DVec3) -> [f64; 3] {
        let wo = DVec3::new(self.theta_o.sin(), 0.0, self.theta_o.cos());
        self.brdf.eval(wo, wi)
    }
    fn describe(&self) -> String {
        format!("{} at θo {}", self.brdf.describe(), self.theta_o)
    }
}

fn luminance(c: [f64; 3]) -> f64 {
    0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2]
}

#[cfg(test)]
mod tests {
    use super::*;
    use polylight_core::brdf::NganFit;

    #[test]
    fn fixed_view_projection_matches_binned_projection() {
        // A one-bin FixedView projection at θo equals bin t of a full table
        // whose centre is θo.
        let b = NganFit::fruitwood_241();
        let s = ProjectionSettings { order: 4, bins: 9, n_theta: 32, n_phi: 32 };
        let full = BrdfShTable::project(&b, s, &NoProgress).unwrap();
        let theta = s.theta_o(3);
        let one = BrdfShTable::project(
            &FixedView { brdf: &b, theta_o: theta },
            ProjectionSettings { bins: 1, ..s },
            &NoProgress,
        )
        .unwrap();
        assert_eq!(one.bin_coeffs_m_nonneg(0), full.bin_coeffs_m_nonneg(3));
    }

    #[test]
    fn the_figure_has_one_panel_per_view_angle_and_every_curve() {
        let b = NganFit::fruitwood_241();
        let img = lobe_figure(&b, "fruitwood", &[2, 4], &[20.0, 60.0]).unwrap();
        assert_eq!(img.width, 2 * PANEL_SIZE.0);
        assert!(img.height > PANEL_SIZE.1);
        // Each order's colour appears in the picture (its curve is drawn).
        for c in [ORDER_COLOURS[0], ORDER_COLOURS[1], BRDF_COLOUR] {
            assert!(img.pixels.iter().filter(|p| **p == c).count() > 50, "{c:?}");
        }
        assert!(lobe_figure(&b, "x", &[0], &[20.0]).is_err());
        assert!(lobe_figure(&b, "x", &[4], &[95.0]).is_err());
        assert!(lobe_figure(&b, "x", &[4], &[f64::NAN]).is_err());
        assert!(lobe_figure(&b, "x", &[], &[20.0]).is_err());
    }
}
