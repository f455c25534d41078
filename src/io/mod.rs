//! Files: all-or-nothing output folders, reading a design folder back.

pub(crate) mod output;
pub(crate) mod readback;
