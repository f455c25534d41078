//! Solvers: the dense family of the unconstrained design (one method each, shared
//! kernels, diagnostics), and the constrained routes (active set, conic, splitting).

pub(crate) mod active_set;
pub(crate) mod constrained;
pub(crate) mod face;
pub(crate) mod gauge;
pub(crate) mod kernels;
pub(crate) mod methods;
pub(crate) mod qp;
pub(crate) mod solve;
pub(crate) mod splitting;
pub(crate) mod weighted;
