//! Command-line values that are core enums, parsed by their own names (no
//! mirror enums): each lists its names for `--help` and parses with
//! `FromStr`.

use clap::builder::{PossibleValuesParser, TypedValueParser};
use polylight_core::brdf::MerlLookup;
use polylight_core::integrator::reference::Visibility;
use polylight_core::integrator::sh::ShMethod;
use polylight_core::visibility::CandidateMode;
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

/// `polylight render --method`: the reference or an SH method.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RenderMethod {
    /// The Monte Carlo ground truth.
    Reference,
    /// A per-point SH method.
    Sh(ShMethod),
}

impl FromStr for RenderMethod {
    type Err = polylight_core::integrator::sh::UnknownMethod;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        if s == "reference" { Ok(Self::Reference) } else { s.parse().map(Self::Sh) }
    }
}

impl Choice for RenderMethod {
    fn names() -> Vec<&'static str> {
        let mut v = vec!["reference"];
        v.extend(ShMethod::names());
        v
    }
}
