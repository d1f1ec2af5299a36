//! One module per subcommand group.

pub mod brdf;
pub mod sh;
