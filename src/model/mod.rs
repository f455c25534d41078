//! The forward model (paper §2–3): the modal basis and its rates, the patches and their
//! responses, modal and grid fields, the forward map and drives in time.

pub(crate) mod actuators;
pub(crate) mod aliasing;
pub(crate) mod basis;
pub(crate) mod drive;
pub(crate) mod field;
pub(crate) mod forward;
pub(crate) mod map;
pub(crate) mod patches;
pub(crate) mod timeline;
