//! What the constrained routes share and none of them owns: the status of a finished
//! solve, preconditioned conjugate gradients (`cg.rs`), the one ADMM engine with its
//! constants (`admm.rs`) and the rounding of a transform-based gradient. This folder uses
//! no route; the routes (`constrained`, `face`, `splitting`) use it.

use clarabel::solver::SolverStatus;
use serde::Serialize;

use crate::error::{invalid, Error, Result};
pub(crate) use crate::vector::dot;

pub(crate) mod admm;
mod cg;

pub(crate) use self::admm::{iterate, AdmmState, AdmmStop, Splitting, XStep, EPS, SIGMA};
pub(crate) use self::cg::preconditioned_cg;

/// Free components a dense polish takes.
pub(crate) const POLISH_MAX: usize = 6400;
/// Roundings of the gap below which no gap is asked on a weighted objective.
pub(crate) const ROUNDINGS: f64 = 8.0;

/// How the solver ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum QpStatus {
    /// Solved to the asked tolerances.
    Solved,
    /// Solved to reduced tolerances (a warning says so).
    AlmostSolved,
    /// A matrix-free route stopped at a limit (its time budget, its rounds at every ADMM
    /// tolerance, or a budget's multiplier search out of solves) with a feasible design
    /// whose certified optimality gap, `optimality_gap` in the report, is above the one
    /// asked: the design is returned with a warning, and the caller decides.
    StoppedAtLimit,
}

impl QpStatus {
    /// The warning a design with this status carries, if any.
    pub(crate) fn limit_warning(self, gap: f64, objective: f64) -> Option<String> {
        (self == QpStatus::StoppedAtLimit).then(|| {
            format!(
                "the constrained solve stopped at a limit (time budget or rounds) before certifying its answer: the design is feasible, its objective within {:.1e} of the optimum ({:.1e} relative); a larger time budget may certify it",
                gap,
                gap / objective.max(f64::MIN_POSITIVE)
            )
        })
    }
}

impl QpStatus {
    /// Maps clarabel's status; a solver that stopped short is an error naming why.
    pub(crate) fn from_clarabel(s: SolverStatus) -> Result<QpStatus> {
        match s {
            SolverStatus::Solved => Ok(QpStatus::Solved),
            SolverStatus::AlmostSolved => Ok(QpStatus::AlmostSolved),
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => Err(invalid(
                "the constraints admit no design (the QP is infeasible)",
            )),
            other => Err(Error::StoppedShort(format!(
                "the constrained design's QP stopped short ({other:?}); nothing was written"
            ))),
        }
    }
}

/// The rounding $r_i$ of a transform-based gradient $g_i$ (the face route's module docs,
/// **Certificate**), `gn` $= \|Px\|_2$.
pub(crate) fn gradient_rounding(g: f64, q: f64, gn: f64, transform_rounding: f64) -> f64 {
    f64::EPSILON * ((g - q).abs() + q.abs() + transform_rounding * gn)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clarabel_statuses_map_to_a_status_or_a_named_refusal() {
        assert_eq!(
            QpStatus::from_clarabel(SolverStatus::Solved).ok(),
            Some(QpStatus::Solved)
        );
        assert_eq!(
            QpStatus::from_clarabel(SolverStatus::AlmostSolved).ok(),
            Some(QpStatus::AlmostSolved)
        );
        assert!(matches!(
            QpStatus::from_clarabel(SolverStatus::PrimalInfeasible),
            Err(Error::Invalid(_))
        ));
        assert!(matches!(
            QpStatus::from_clarabel(SolverStatus::MaxIterations),
            Err(Error::StoppedShort(_))
        ));
    }
}
