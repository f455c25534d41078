//! The one specification layer: a request in the command line's terms (the flags' names,
//! their defaults and the combinations refused), which the CLI maps its flags to and the
//! Python module its keyword arguments (as JSON, so that an unknown keyword is refused by
//! name). Each check lives here once, on typed fields, so both front ends refuse the same
//! requests in the same words, and a renamed field cannot silently disable one.
//!
//! - [`DesignSpec`]: a plain design, constrained or weighted (`eoshape design TARGET`,
//!   `eoshape.design`);
//! - [`SequenceSpec`]: a design in time (`design --frames` or `--velocity`,
//!   `eoshape.design_sequence`);
//! - [`AxisymSpec`]: the nonlinear axisymmetric run (`eoshape axisym`, `eoshape.axisym`);
//! - [`ModesSpec`]: `auto` or a count, as `--modes` takes it everywhere.

mod axisym;
mod design;
mod modes;
mod parse;
mod sequence;

pub use self::axisym::AxisymSpec;
pub use self::design::DesignSpec;
pub use self::modes::ModesSpec;
pub use self::sequence::SequenceSpec;
