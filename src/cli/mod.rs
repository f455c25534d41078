//! The subcommands, one file each; `main.rs` parses the command line and dispatches.

pub(crate) mod axisym;
pub(crate) mod design;
pub(crate) mod forward;
pub(crate) mod merge;
pub(crate) mod stability;
pub(crate) mod sweep;
