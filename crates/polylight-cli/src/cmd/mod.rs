//! One module per subcommand group.

pub mod bench;
pub mod brdf;
pub mod bspvt;
pub mod compare;
pub mod export;
pub mod figure;
pub mod paper;
pub mod precompute;
pub mod render;
pub mod sh;
pub mod view;
