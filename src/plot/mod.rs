//! Pictures: charts, colour-map pictures of fields, rendering helpers, the studies' charts.

pub(crate) mod chart;
pub(crate) mod digest;
pub(crate) mod pictures;
pub(crate) mod render;
pub(crate) mod studies;
