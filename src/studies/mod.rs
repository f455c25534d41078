//! Studies over many designs: resolution sweeps and their charts' data, the stability
//! study, resolution specs.

pub(crate) mod spec;
pub(crate) mod stability;
pub(crate) mod sweep;
