//! One module per subcommand group.

pub mod brdf;
pub mod compare;
pub mod figure;
pub mod render;
pub mod bspvt;
pub mod precompute;
pub mod sh;
