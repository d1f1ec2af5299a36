//! Integrators: the Monte Carlo reference and the SH methods.

pub mod sh;
