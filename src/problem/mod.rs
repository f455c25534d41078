//! The least-squares design problem (paper §5): Gram matrices and right sides, their
//! exact spectral decoupling on the uniform grid, the spectral quadratic form, the paper's
//! quadrature route, the weighted objective, and the constraints on the amplitudes.

pub(crate) mod constraints;
pub(crate) mod gram;
pub(crate) mod operator;
pub(crate) mod quadrature;
pub mod spectral;
pub(crate) mod weights;
