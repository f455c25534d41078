//! What the splitting route gives back: its answer with the certified gap and a warm start,
//! and how it ran.

use super::admm::Warm;
use serde::Serialize;

/// How the splitting route ran (`report.json`, `constraints.splitting`).
#[derive(Clone, Debug, Serialize, PartialEq)]
#[non_exhaustive]
pub struct SplittingReport {
    /// ADMM iterations (all accuracies).
    pub admm_iterations: usize,
    /// Conjugate-gradient iterations inside them.
    pub cg_iterations: usize,
    /// The ADMM's last relative primal and dual residuals.
    pub primal_residual: f64,
    /// The ADMM's final dual residual.
    pub dual_residual: f64,
    /// The final penalty $\rho$ (scaled problem).
    pub rho: f64,
    /// Time in the ADMM (ms).
    pub admm_ms: f64,
    /// Polish rounds (all accuracies).
    pub polish_rounds: usize,
    /// ADMM accuracies whose dense polish was left to a tighter ADMM: its clarabel solve
    /// was estimated to cost more than the ADMM had so far (module docs, **Polish**).
    pub polish_deferred: usize,
    /// Free components of the last polish (the dense solve's size).
    pub polish_unknowns: usize,
    /// Time in the polish (ms).
    pub polish_ms: f64,
    /// Active pairs and held patches at the answer.
    pub active_pairs: usize,
    /// Patches the polish held at a bound or a neighbour limit.
    pub held_patches: usize,
    /// With an L2 budget: the multiplier $\nu$ of the answer (scaled unknowns; 0 when the
    /// budget is slack) and the splitting solves its search took.
    pub budget_multiplier: Option<f64>,
    /// The splitting solves of the multiplier search (1 without a budget).
    pub solves: usize,
    /// Products with the weighted Hessian (ADMM, residuals, columns, gradients; module
    /// docs, **Weighted**); 0 on the unweighted objective, whose products are transforms
    /// in its eigenbasis.
    pub weighted_products: usize,
}

/// The answer of [`solve`](super::solve).
pub(crate) struct Split {
    pub x: Vec<f64>,
    /// $G\ge f(x) - f^\*$ (module docs).
    pub gap: f64,
    /// Solved (certified to the asked gap) or stopped at a limit with the gap above it.
    pub status: crate::solvers::kernels::QpStatus,
    pub report: SplittingReport,
    /// The ADMM's last state, a start for a nearby problem.
    pub warm: Warm,
}
