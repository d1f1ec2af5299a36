//! One module per subcommand group.

pub mod bspvt;
pub mod precompute;
pub mod sh;
