//! One module per subcommand group.

pub mod render;
pub mod sh;
