//! How the QP of a scene is solved: the route choice and the bounded settings.

use serde::Serialize;

use crate::error::{invalid, Error, Result};

/// Which family of routes a constrained design may take.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RouteChoice {
    /// The dense routes at small sizes, the splitting route where it is faster or the only
    /// one that fits.
    #[default]
    Auto,
    /// The dense routes only (refused above 6400 unknowns).
    Dense,
    /// The matrix-free routes wherever they take the problem: the splitting route, and for a
    /// weighted objective the weighted active-set route.
    Splitting,
}

impl std::str::FromStr for RouteChoice {
    type Err = Error;
    /// `auto`, `dense` or `splitting`.
    fn from_str(s: &str) -> Result<RouteChoice> {
        match s {
            "auto" => Ok(RouteChoice::Auto),
            "dense" => Ok(RouteChoice::Dense),
            "splitting" => Ok(RouteChoice::Splitting),
            other => Err(invalid(format!(
                "unknown QP route {other:?}: auto, dense or splitting"
            ))),
        }
    }
}

/// How the QP of a scene is solved.
///
/// With `active_set` (the default): a primal active-set method for bounded-variable least
/// squares in Gram form (Stark & Parker 1995) proposes which patches sit at which bound;
/// clarabel solves the QP over the other patches (and the shared field, when free) with
/// those held; the Frank–Wolfe gap
/// $G = g^\top x - \min_{y\ \text{admissible}} g^\top y \ge f(x) - f^\*$, $g = Px + q$, of
/// the full problem certifies the answer, and while $G >$ `gap_rel`$\\,f$ the held patches
/// that contribute to $G$ are freed and clarabel solves again; a predictor that ends with
/// every multiplier of the right sign and a certified point needs no clarabel solve at
/// all. When the predictor would spend more than the full QP's work (very loose bounds),
/// when the rounds would free more than half, or after six rounds,
/// clarabel gets the full QP. The answer is the same optimum either way; the report's
/// `solver.active_set` says which route ran.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[non_exhaustive]
pub struct BoundedSettings {
    /// Reduce the QP to the patches an active-set predictor leaves free and certify the
    /// answer on the full problem (the default); `false` hands clarabel the full QP.
    pub active_set: bool,
    /// Relative optimality asked of the answer: the Frank–Wolfe gap (an upper bound on how
    /// much lower the squared relative error could go) at most `gap_rel` times it.
    pub gap_rel: f64,
    /// Which routes may answer: by default the dense ones at small sizes and the splitting
    /// route ([`crate::Route::Splitting`]) where it is faster or the only one that fits.
    pub route: RouteChoice,
    /// Wall-clock seconds the splitting route may take before it stops short (an error
    /// naming what it reached; nothing is written).
    pub time_budget_s: f64,
}

impl Default for BoundedSettings {
    fn default() -> Self {
        BoundedSettings {
            active_set: true,
            gap_rel: 1e-8,
            route: RouteChoice::Auto,
            time_budget_s: 600.0,
        }
    }
}

impl BoundedSettings {
    /// The settings of `--full-qp`, `--qp-route` and `--time-budget` (the CLI's and
    /// Python's): `full_qp` hands clarabel the whole QP (the dense routes, no active-set
    /// reduction); `route` chooses the routes (not with `full_qp`);
    /// `time_budget_s` the splitting route's wall-clock seconds (600 when absent). Validated.
    pub fn from_choices(
        full_qp: bool,
        route: Option<RouteChoice>,
        time_budget_s: Option<f64>,
    ) -> Result<BoundedSettings> {
        let route = match (full_qp, route) {
            (true, Some(_)) => {
                return Err(invalid(
                    "full_qp and qp_route both choose the route: give one",
                ))
            }
            (true, None) => RouteChoice::Dense,
            (false, Some(r)) => r,
            (false, None) => RouteChoice::Auto,
        };
        let s = BoundedSettings {
            active_set: !full_qp,
            route,
            time_budget_s: time_budget_s.unwrap_or(BoundedSettings::default().time_budget_s),
            ..BoundedSettings::default()
        };
        s.validate()?;
        Ok(s)
    }

    /// Refuses a budget that is not finite and positive.
    pub fn validate(&self) -> Result<()> {
        if !(self.gap_rel.is_finite() && (1e-14..=1e-2).contains(&self.gap_rel)) {
            return Err(invalid(format!(
                "gap_rel must lie in [1e-14, 1e-2], got {}",
                self.gap_rel
            )));
        }
        if !(self.time_budget_s.is_finite() && self.time_budget_s > 0.0) {
            return Err(invalid(format!(
                "time_budget_s must be finite and positive, got {}",
                self.time_budget_s
            )));
        }
        Ok(())
    }
}

/// Settings shared by the routes.
#[derive(Clone, Copy, Debug)]
pub(crate) struct SolveOptions {
    pub gap_rel: f64,
    /// The active-set route (false: bounds go to clarabel whole).
    pub active_set: bool,
    /// Which family of routes may answer.
    pub choice: RouteChoice,
    /// Wall clock the matrix-free routes may take.
    pub time_budget: std::time::Duration,
}
