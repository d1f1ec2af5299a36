//! # polylight-plot
//!
//! Figures and plots for reports and diagnostics, drawn into 8-bit RGB
//! images ([`polylight_core::tonemap::Rgb8Image`]): [`figure`] composes
//! labelled panels with crops and zooms (`polylight figure`, the paper's
//! Fig. 2), [`plot`] draws line and polar plots (`polylight brdf plot`, the
//! report's time and error plots, `polylight bspvt show`). Text comes from
//! one embedded font ([`figure::text`]). Nothing here renders scenes; the
//! renderer never depends on this crate.

pub mod figure;
pub mod plot;
