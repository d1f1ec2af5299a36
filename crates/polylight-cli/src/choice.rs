//! Command-line values that are core enums, parsed by their own names (no
//! mirror enums): each lists its names for `--help` and parses with
//! `FromStr`.

use clap::builder::{PossibleValuesParser, TypedValueParser};
use polylight_core::brdf::MerlLookup;
use polylight_core::methods::ShMethod;
use polylight_core::render::ShadingMode;
use polylight_core::render::film::PixelFilter;
use polylight_core::render::reference::Visibility;
use polylight_core::visibility::CandidateMode;
use polylight_engine::{Method, SettingsError};
use std::str::FromStr;

/// A core enum usable as a command-line value.
pub trait Choice: FromStr<Err: std::error::Error + Send + Sync + 'static> + Clone + Send + Sync + 'static {
    /// Every accepted name.
    fn names() -> Vec<&'static str>;
}

/// A clap parser accepting exactly [`Choice::names`].
pub fn parser<T: Choice>() -> impl TypedValueParser<Value = T> {
    PossibleValuesParser::new(T::names()).try_map(|s| s.parse::<T>())
}

impl Choice for ShMethod {
    fn names() -> Vec<&'static str> {
        ShMethod::ALL.iter().map(ShMethod::name).collect()
    }
}

impl Choice for CandidateMode {
    fn names() -> Vec<&'static str> {
        CandidateMode::ALL.iter().map(CandidateMode::name).collect()
    }
}

impl Choice for Visibility {
    fn names() -> Vec<&'static str> {
        Visibility::ALL.iter().map(Visibility::name).collect()
    }
}

impl Choice for MerlLookup {
    fn names() -> Vec<&'static str> {
        MerlLookup::ALL.iter().map(|l| l.name()).collect()
    }
}

impl Choice for ShadingMode {
    fn names() -> Vec<&'static str> {
        ShadingMode::ALL.iter().map(ShadingMode::name).collect()
    }
}

impl Choice for PixelFilter {
    fn names() -> Vec<&'static str> {
        PixelFilter::ALL.iter().map(PixelFilter::name).collect()
    }
}

/// `--pixel-filter` and `--pixel-samples`, shared by `render`, `paper` and `bench`.
#[derive(Debug, Clone, clap::Args)]
pub struct FilmArgs {
    /// Pixel filter: `box` (the average over the pixel; Mitsuba 3's and
    /// pbrt-v4's box), `gaussian` (pbrt-v4's, radius 1.5 px, σ 0.5 px) or
    /// `point` (one sample at the pixel centre).
    #[arg(long, value_parser = parser::<PixelFilter>(), default_value = "box")]
    pub pixel_filter: PixelFilter,
    /// Samples per pixel of the per-vertex image formation, a perfect square
    /// (stratified); the reference places each of its `--spp` samples at its
    /// own sub-pixel position instead [default: 4; 1 with `point`].
    #[arg(long)]
    pub pixel_samples: Option<u32>,
    /// Samples of an edge pixel (a silhouette, crease or material boundary
    /// among its samples), a perfect square, or 0 for none [default:
    /// `render`: 64; `paper` and `bench`: 0, their image formation as
    /// measured before].
    #[arg(long)]
    pub edge_samples: Option<u32>,
}

impl FilmArgs {
    /// The film settings, with `default_edge` edge samples unless
    /// `--edge-samples` is given (none with the `point` filter).
    #[must_use]
    pub fn film(&self, default_edge: u32) -> polylight_core::render::film::FilmSettings {
        let point = self.pixel_filter == PixelFilter::Point;
        polylight_core::render::film::FilmSettings {
            filter: self.pixel_filter,
            samples: self.pixel_samples.unwrap_or(if point { 1 } else { 4 }),
            seed: 0,
            edge_samples: self.edge_samples.unwrap_or(if point { 0 } else { default_edge }),
        }
    }
}

impl Choice for Method {
    fn names() -> Vec<&'static str> {
        Method::names()
    }
}

/// A settings error in the words of the command line: the flag first.
#[must_use]
pub fn flag_error(e: &SettingsError) -> String {
    let flag = match e {
        SettingsError::Order(_) => "--order",
        SettingsError::PixelSamples(_) => "--pixel-samples",
        SettingsError::EdgeSamples(_) => "--edge-samples",
        SettingsError::Spp(_) => "--spp",
        SettingsError::ShadowRays(_) => "--shadow-rays",
    };
    format!("{flag}: {e}")
}
