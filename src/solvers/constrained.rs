//! The constrained design: the spectral objective ([`crate::problem::operator`]) under the hardware's
//! limits ([`crate::problem::constraints`]), solved as what each constraint is.
//!
//! In the unknowns $u$ left after stuck and tied patches are taken out, $x = Bu + x_0$ ($B$
//! the 0/1 group matrix, $x_0$ the stuck values; with a free shared field $x = Bu + x_0e$),
//! the problem is
//! $$\min_u\ \tfrac12 u^\top B^\top PBu + (B^\top(Px_0 + q))^\top u + \text{const}$$
//! subject to
//! - bounds $\ell\le u_k\le h$ (times $e$ when homogeneous): nonnegative-cone rows;
//! - neighbour limits $\pm(x_i - x_j)\le\delta$: two linear rows per pair;
//! - $\sum|x_i|\le P_1$: auxiliaries $t_k\ge|u_k|$ and $\sum_k|G_k|t_k\le P_1 - \sum_{\text{stuck}}|x_{0i}|$;
//! - $\sum x_i^2\le P_2$: the second-order cone $\big\\|(\sqrt{|G_k|}u_k,\ \\|x_0\\|)\big\\|\le\sqrt{P_2}$;
//!
//! with $B^\top PB$ assembled in $O(D^4)$ from the spectral operator
//! ([`SpectralQuadratic::dense`]), never from a quadrature. Routes ([`Route`]):
//! - `spectral`: nothing binds but stuck or tied patches, or nothing at all: the closed
//!   form of [`crate::problem::spectral`] (nothing stuck or tied) or the least-norm solve of the
//!   reduced normal equations;
//! - `active_set`: bounds only: the active-set reduction and Frank–Wolfe certificate of
//!   [`crate::solvers::qp`];
//! - `conic`: anything else: clarabel on the reduced problem with every cone above; its
//!   certificate is clarabel's primal–dual gap;
//! - `splitting`: above [`DENSE_MAX`] unknowns (or when asked), bounds, neighbour limits,
//!   stuck and tied patches and an L2 budget: [`crate::solvers::splitting`], certified by
//!   its Lagrangian gap on the full problem; on a weighted objective by its products,
//!   preconditioned by the unweighted operator (from [`WEIGHTED_SPLIT_MIN`] unknowns);
//! - `weighted_active_set`: bounds and stuck patches on a weighted objective from
//!   [`FACE_MIN`] unknowns: [`crate::solvers::face`].
//!
//! **A free shared field.** At field fraction $e\in[0, 1]$ every limit scales with it: the
//! feasible set is $eC$, $C$ the set at the full field. A uniform amplitude $c\mathbf 1$
//! moves nothing (it is constant along every x-row, the gauge). When $c\mathbf 1\in C$ for
//! some $c$ (in the box, equal to every stuck value, within the budgets; neighbour limits
//! and ties always admit it), convexity puts $ey + (1 - e)c\mathbf 1$ in $C$ for every
//! $y\in C$, and it deforms the sheet exactly as $ey$ does: the full field reaches every
//! shape a weaker one does, so the problem is solved with $e = 1$ fixed, by any route, the
//! splitting route included. Only patches stuck at two different values (or a uniform value
//! the budgets cannot pay for) keep $e$ an unknown, on the dense routes.

use crate::stopwatch::Stopwatch;
use clarabel::algebra::CscMatrix;
use clarabel::solver::SupportedConeT;
use faer::Mat;
use serde::Serialize;

use crate::error::{invalid, Error, Result};
use crate::problem::constraints::{Limits, PatchStatus, Reduction};
use crate::problem::operator::SpectralQuadratic;
pub(crate) use crate::solvers::kernels::QpStatus;
use crate::solvers::kernels::POLISH_MAX;
use crate::solvers::qp::{solve_bounded, ActiveSetReport, Bounds, Qp};
use crate::solvers::solve::matvec;

/// Largest number of unknowns the dense routes take (their matrix is $n^2$ doubles).
pub(crate) const DENSE_MAX: usize = 6400;
/// Unknowns from which the splitting route answers a problem with neighbour limits or
/// ties (measured on the step channel: 0.08 s against clarabel's 0.12 s at D = 16, 0.16 s
/// against 0.89 s at D = 28, 0.8 s against 50 s at D = 64).
const SPLIT_CONIC_MIN: usize = 256;
/// Unknowns above which it answers bounds alone (0.22 s against the active-set route's
/// 0.28 s at D = 64, 0.12 s against 0.10 s at D = 48).
const SPLIT_BOX_MIN: usize = 4096;
/// Unknowns from which the weighted active-set route answers a weighted objective with
/// bounds (the step channel with the shipped weight and |a| <= 30: 0.70 s against the
/// dense route's 0.23 s at D = 16, 0.82 s against 0.98 s at D = 32, 0.97 s against 2.6 s
/// at D = 48).
const FACE_MIN: usize = 1024;
/// Whether a budget's multiplier search on `nu` unknowns is reckoned faster than the
/// dense conic route.
fn budget_search_faster(nu: usize) -> bool {
    let n = nu as f64;
    BUDGET_SOLVES * crate::resources::cost::splitting(n) < crate::resources::cost::dense_qp(n)
}

/// Splitting solves a budget's multiplier search is reckoned to take (the time model;
/// 10 to 12 in the tests and at D = 40 and 64; the search itself stops at
/// [`BUDGET_SOLVES_MAX`]).
const BUDGET_SOLVES: f64 = 20.0;
/// Splitting solves the multiplier search may take.
const BUDGET_SOLVES_MAX: usize = 80;

/// Why the splitting route does not take the problem, or `None` when it does (the
/// unweighted or weighted objective, a fixed field, finite bounds or an L2 budget, at most
/// one budget).
fn splitting_refusal(limits: &Limits) -> Option<&'static str> {
    if limits.at_full_field().is_none() && limits.homogeneous {
        Some("needs a fixed field, or a free one whose limits admit a uniform value (here stuck patches hold two different values, or the budgets cannot pay for one)")
    } else if !limits.bounded() && limits.l2.is_none() {
        Some("needs finite bounds on every patch (amplitude_min and amplitude_max, or amplitude_max alone, or an L2 budget)")
    } else if limits.l1.is_some() && limits.l2.is_some() {
        Some("takes one budget at a time (here an L1 and an L2 budget)")
    } else {
        None
    }
}

/// Which solver answered.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum Route {
    /// The closed-form spectral solve (or the reduced normal equations): nothing binds.
    Spectral,
    /// Bounds only: the active-set reduction with clarabel on the free patches.
    ActiveSet,
    /// clarabel on the whole reduced problem with every cone.
    Conic,
    /// Bounds and neighbour limits above the dense routes' size: ADMM on the spectral
    /// operator, an equality polish and a Lagrangian certificate ([`SplittingReport`](crate::SplittingReport) says how it ran).
    Splitting,
    /// Bounds on a weighted objective with no dense matrix: ADMM whose $x$-step is
    /// conjugate gradients preconditioned by the unweighted solve, a polish on the free
    /// patches from columns of the Hessian and a Frank–Wolfe certificate
    /// ([`FaceReport`](crate::FaceReport) says how it ran).
    WeightedActiveSet,
}

/// What binds at the answer (`report.json`, `constraints.active`).
#[derive(Clone, Debug, Default, Serialize, PartialEq)]
pub struct ActiveConstraints {
    /// Unknowns (patches or tied groups) at the lower bound of their value (V/m or V in a
    /// scene: a negative zeta puts the largest slip at the lowest field).
    pub lower: usize,
    /// Unknowns at their upper bound.
    pub upper: usize,
    /// Neighbour pairs at $|a_i - a_j| = \delta$.
    pub neighbour: usize,
    /// Whether $\sum|a_i| \le P$ binds.
    pub budget_l1: bool,
    /// Whether $\sum a_i^2 \le P$ binds.
    pub budget_l2: bool,
    /// Patches stuck (dead patches included) and tied groups.
    pub stuck: usize,
    /// Groups of tied patches.
    pub tied_groups: usize,
}

/// The constrained solve (`report.json`, `constraints`).
#[derive(Clone, Debug, Serialize)]
#[non_exhaustive]
pub struct ConstraintReport {
    /// Which route answered.
    pub route: Route,
    /// How the solver ended.
    pub status: QpStatus,
    /// Unknowns of the reduced problem (groups, plus the shared field when free).
    pub unknowns: usize,
    /// clarabel's interior-point iterations (all rounds).
    pub iterations: u32,
    /// The squared relative error over the solve's modes at the answer.
    pub objective: f64,
    /// An upper bound on how far `objective` is above the optimum (0 for the closed forms).
    pub optimality_gap: f64,
    /// The largest violation of any constraint relative to its scale (0 when all hold).
    pub max_violation: f64,
    /// What binds at the answer, per kind.
    pub active: ActiveConstraints,
    /// The active-set route's account.
    pub active_set: Option<ActiveSetReport>,
    /// The splitting route's account.
    pub splitting: Option<crate::solvers::splitting::SplittingReport>,
    /// The weighted active-set route's account.
    pub weighted_active_set: Option<crate::solvers::face::FaceReport>,
    /// Why the matrix-free route tried first (the splitting route on bounds alone, the
    /// weighted active-set route on a weighted objective) did not answer a problem the
    /// dense route then answered (`None` when it was not tried or answered).
    pub splitting_fallback: Option<String>,
    /// The least-norm representative among the designs of equal deformation (the gauge,
    /// module docs of `solvers::gauge`): how the rows were shifted.
    pub gauge: Option<crate::solvers::gauge::GaugeReport>,
    /// Wall time of the constrained solve (ms).
    pub solve_ms: f64,
    /// Which limit holds each patch (index $qD_x + p$): `electrodes.csv`, not the report.
    #[serde(skip)]
    pub patch_status: Vec<crate::problem::constraints::PatchStatus>,
}

impl ConstraintReport {
    /// The warning that the dense route answered for the splitting one, when it did.
    pub(crate) fn fallback_warning(&self) -> Option<String> {
        self.splitting_fallback
            .as_ref()
            .map(|why| format!("the matrix-free route did not answer ({why}); the dense route did"))
    }
}

/// A certificate's gap (relative to the objective) below which no warning is worth a line,
/// whatever was asked: the report still gives it.
pub(crate) const GAP_WORTH_A_LINE: f64 = 1e-8;

/// The answer: unknowns per patch, the shared field fraction, the report.
pub(crate) struct Constrained {
    pub x: Vec<f64>,
    pub e: f64,
    pub report: ConstraintReport,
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
    /// reduction); `route` is `auto`, `dense` or `splitting` (not with `full_qp`);
    /// `time_budget_s` the splitting route's wall-clock seconds (600 when absent). Validated.
    pub fn from_choices(
        full_qp: bool,
        route: Option<&str>,
        time_budget_s: Option<f64>,
    ) -> Result<BoundedSettings> {
        let route = match (full_qp, route) {
            (true, Some(_)) => {
                return Err(invalid(
                    "full_qp and qp_route both choose the route: give one",
                ))
            }
            (true, None) => RouteChoice::Dense,
            (false, Some(r)) => r.parse()?,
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

/// An objective $\tfrac12x^\top Px + q^\top x + 1$ the routes can solve: the spectral one,
/// or a weighted one ([`crate::problem::weights`]).
pub(crate) trait Quadratic {
    fn len(&self) -> usize;
    /// $q$.
    fn linear(&self) -> Vec<f64>;
    /// The dense $P$.
    fn dense(&self) -> Mat<f64>;
    fn objective(&self, x: &[f64]) -> f64;
    /// The unconstrained minimiser (of least norm where $P$ is singular).
    fn minimiser(&self) -> Result<Vec<f64>>;
    /// The spectral operator, when the objective is one (the splitting route needs it).
    fn spectral(&self) -> Option<&SpectralQuadratic> {
        None
    }
    /// The weighted objective, when the objective is one (the weighted active-set route
    /// needs it).
    fn weighted(&self) -> Option<&crate::problem::weights::WeightedObjective<'_, '_>> {
        None
    }
}

impl Quadratic for SpectralQuadratic {
    fn len(&self) -> usize {
        SpectralQuadratic::len(self)
    }
    fn linear(&self) -> Vec<f64> {
        self.q.clone()
    }
    fn dense(&self) -> Mat<f64> {
        SpectralQuadratic::dense(self)
    }
    fn objective(&self, x: &[f64]) -> f64 {
        SpectralQuadratic::objective(self, x)
    }
    fn minimiser(&self) -> Result<Vec<f64>> {
        Ok(SpectralQuadratic::minimiser(self))
    }
    fn spectral(&self) -> Option<&SpectralQuadratic> {
        Some(self)
    }
}

impl Quadratic for crate::problem::weights::WeightedObjective<'_, '_> {
    fn len(&self) -> usize {
        self.patches()
    }
    fn linear(&self) -> Vec<f64> {
        let k = self.kappa;
        self.linear_term().iter().map(|v| k * v).collect()
    }
    fn dense(&self) -> Mat<f64> {
        let mut p = crate::problem::weights::WeightedObjective::dense(self);
        p *= faer::Scale(self.kappa * self.kappa);
        p
    }
    fn objective(&self, x: &[f64]) -> f64 {
        let a: Vec<f64> = x.iter().map(|v| self.kappa * v).collect();
        crate::problem::weights::WeightedObjective::objective(self, &a)
    }
    fn minimiser(&self) -> Result<Vec<f64>> {
        let a = self.solve(None)?.x;
        Ok(a.iter().map(|v| v / self.kappa).collect())
    }
    fn weighted(&self) -> Option<&crate::problem::weights::WeightedObjective<'_, '_>> {
        Some(self)
    }
}

/// Unknowns from which the splitting route answers a weighted objective with neighbour
/// limits, ties or an L2 budget (the dense routes first build the weighted Hessian from
/// one product per unknown; the step channel with the shipped weight, $|a_i|\le30$ and
/// $\delta = 5$: 15 s against the dense conic route's 6.5 s at D = 40, 5.0 s against
/// 14 s at D = 48, 3.8 s against 26 s at D = 56, 7.6 s against 55 s at D = 64).
const WEIGHTED_SPLIT_MIN: usize = 2048;
/// Products the splitting route takes on a weighted objective, about.
const SPLIT_PRODUCTS: f64 = 3000.0;

/// Products the weighted active-set route takes, about (the step channel with the shipped
/// weight: 871 at D = 64, 1214 at D = 128; smooth dimples at D = 64, 1303).
const FACE_PRODUCTS: f64 = 1500.0;

/// Seconds [`solve`] is estimated to take on a weighted objective of `nu` unknowns whose
/// product costs `product` seconds: the weighted active-set route for bounds alone from
/// [`FACE_MIN`]; for other limits the smaller of the splitting route's (a budget's
/// search a multiple of it; chosen from [`WEIGHTED_SPLIT_MIN`]) and the dense routes',
/// which first build $P$ from `nu` products.
pub(crate) fn weighted_route_seconds(nu: usize, box_only: bool, budget: bool, product: f64) -> f64 {
    if box_only && nu >= FACE_MIN {
        FACE_PRODUCTS * product
    } else {
        let dense = nu as f64 * product + route_seconds(nu, box_only, false, false);
        if box_only {
            dense
        } else {
            // the smaller of two growing costs, so the estimate grows too (the route
            // switches near where they cross)
            let split = SPLIT_PRODUCTS * product * if budget { BUDGET_SOLVES } else { 1.0 };
            dense.min(split)
        }
    }
}

/// Seconds [`solve`]'s route is estimated to take on `nu` unknowns
/// ([`crate::resources::cost`]): the splitting route where it answers, else the
/// active-set route for bounds alone or clarabel's dense conic QP.
pub(crate) fn route_seconds(nu: usize, box_only: bool, takes_splitting: bool, budget: bool) -> f64 {
    use crate::resources::cost;
    let n = nu as f64;
    if budget {
        // the dense conic route or the multiplier search, whichever is the faster: the
        // smaller of two growing costs, so the estimate grows too
        return if takes_splitting {
            cost::dense_qp(n).min(BUDGET_SOLVES * cost::splitting(n))
        } else {
            cost::dense_qp(n)
        };
    }
    // (past DENSE_MAX a problem the splitting route does not take is refused; its
    // estimate stays the dense route's, which keeps the estimate growing with nu)
    let split = takes_splitting
        && (nu > SPLIT_BOX_MIN || (!box_only && nu >= SPLIT_CONIC_MIN) || nu > DENSE_MAX);
    if split {
        cost::splitting(n)
    } else if box_only {
        cost::cholesky(n)
    } else {
        cost::dense_qp(n)
    }
}

/// Solves the constrained design of `op` under `limits` (module docs): a free shared field
/// whose limits admit zero is fixed at its bound first ([`Limits::at_full_field`]).
pub(crate) fn solve(
    op: &dyn Quadratic,
    limits: &Limits,
    opts: SolveOptions,
) -> Result<Constrained> {
    match limits.at_full_field() {
        Some(full) => solve_as_given(op, &full, opts),
        None => solve_as_given(op, limits, opts),
    }
}

/// [`solve`] with the shared field left as `limits` has it.
fn solve_as_given(op: &dyn Quadratic, limits: &Limits, opts: SolveOptions) -> Result<Constrained> {
    let clock = Stopwatch::start();
    let red = limits.reduce()?;
    let n = op.len();
    let nothing_reduced = red.len() == n;
    let unbounded = !(limits.lo.is_finite() || limits.hi.is_finite());
    if unbounded && limits.box_only() && nothing_reduced {
        let x = op.minimiser()?;
        return spectral_finish(op, limits, &red, x, clock);
    }
    if op.spectral().is_some() && limits.box_only() && nothing_reduced && !limits.homogeneous {
        // bounds the minimum-norm design fits within once its rows are shifted: that is
        // the optimum, exactly (the closed form costs one pass over the spectral sums)
        if let Some(x) = crate::solvers::gauge::shift_into_box(op.minimiser()?, limits) {
            return spectral_finish(op, limits, &red, x, clock);
        }
    }
    let nu = red.len();
    let mut fallback = None;
    if let Some(w) = op.weighted() {
        let takes = crate::solvers::face::refusal(limits, &red).is_none();
        // (a problem it does not take goes to the splitting route, which names why)
        if takes && matrix_free(opts.choice, takes, nu >= FACE_MIN, nu) {
            // within the dense routes' size, chosen for speed: where it stops short (bounds
            // too loose for its polish, an ADMM past the dense route's cost, or no
            // certificate), the dense route answers
            let handover = opts.choice == RouteChoice::Auto && nu <= DENSE_MAX;
            let answer = weighted_active_set(w, limits, &red, opts, clock, handover);
            if let Some(answer) = handed_over(answer, handover, clock, opts, &mut fallback) {
                return answer;
            }
        } else if !takes {
            // neighbour limits, ties or an L2 budget: the splitting route on the weighted
            // objective (refusing, naming why, what it does not take above the dense size)
            let takes = splitting_refusal(limits).is_none();
            if matrix_free(opts.choice, takes, nu >= WEIGHTED_SPLIT_MIN, nu) {
                let handover = opts.choice == RouteChoice::Auto && nu <= DENSE_MAX;
                let answer = splitting(op, limits, &red, opts, clock, handover);
                if let Some(answer) = handed_over(answer, handover, clock, opts, &mut fallback) {
                    return answer;
                }
            }
        }
        let mut c = dense_routes(op, limits, &red, opts, clock)?;
        c.report.splitting_fallback = fallback;
        return Ok(c);
    }
    let takes = splitting_refusal(limits).is_none();
    let conic_like = !limits.box_only();
    let faster = if limits.l1.is_some() || limits.l2.is_some() {
        // a budget's multiplier search where the time model puts it ahead of the dense
        // conic route (from about D = 37; measured on the step-channel scene with a
        // binding L2 budget: 2.3 s against 9.4 s at D = 40, 4.2 s against 82 s at D = 64)
        budget_search_faster(nu)
    } else {
        nu > SPLIT_BOX_MIN || (conic_like && nu >= SPLIT_CONIC_MIN)
    };
    if matrix_free(opts.choice, takes, faster, nu) {
        // refuses, naming why, what it does not take above the dense routes' size.
        // Chosen for speed and within the dense routes' size: where the splitting stops
        // short (bounds alone: loose bounds whose polish is too large or would free more
        // than a quarter of the unknowns; or no certificate), the dense route answers
        // instead, unless the time budget is spent
        let handover = opts.choice == RouteChoice::Auto
            && nu <= DENSE_MAX
            && (opts.active_set || !limits.box_only());
        let answer = splitting(op, limits, &red, opts, clock, handover);
        if let Some(answer) = handed_over(answer, handover, clock, opts, &mut fallback) {
            return answer;
        }
    }
    let mut c = dense_routes(op, limits, &red, opts, clock)?;
    c.report.splitting_fallback = fallback;
    Ok(c)
}

/// Whether a matrix-free route is tried, by `choice`: under auto where it `takes` the
/// problem and is reckoned `faster`, as asked, and always above [`DENSE_MAX`] unknowns
/// (where it refuses, naming why, what it does not take).
fn matrix_free(choice: RouteChoice, takes: bool, faster: bool, nu: usize) -> bool {
    match choice {
        RouteChoice::Auto => (takes && faster) || nu > DENSE_MAX,
        RouteChoice::Splitting => takes || nu > DENSE_MAX,
        RouteChoice::Dense => false,
    }
}

/// Whether a matrix-free route's `answer` goes to the dense route (with `handover`, where
/// it stopped short or found its polish too large and the time budget is not spent):
/// `None`, the reason in `fallback`; else the answer to return.
fn handed_over(
    answer: Result<Constrained>,
    handover: bool,
    clock: Stopwatch,
    opts: SolveOptions,
    fallback: &mut Option<String>,
) -> Option<Result<Constrained>> {
    let in_time = std::time::Instant::now() < clock.started() + opts.time_budget;
    match answer {
        Err(Error::StoppedShort(why) | Error::TooLarge(why)) if handover && in_time => {
            // (the dense route writes what the matrix-free one did not)
            *fallback = Some(why.trim_end_matches("; nothing was written").to_string());
            None
        }
        other => Some(other),
    }
}

/// The dense routes of [`solve_as_given`]: the active-set reduction for bounds alone,
/// clarabel's conic QP otherwise.
fn dense_routes(
    op: &dyn Quadratic,
    limits: &Limits,
    red: &Reduction,
    opts: SolveOptions,
    clock: Stopwatch,
) -> Result<Constrained> {
    let n = op.len();
    let nu = red.len();
    let unbounded = !(limits.lo.is_finite() || limits.hi.is_finite());
    if nu > DENSE_MAX {
        return Err(Error::TooLarge(format!(
            "the constrained design has {nu} unknowns and its dense routes take at most {DENSE_MAX}: lower the resolution or let the splitting route answer"
        )));
    }
    let box_only = limits.box_only();
    crate::resources::ensure_within(
        "unknowns",
        n,
        &|m| crate::resources::Estimate {
            bytes: 8.0 * 3.0 * (m as f64).powi(2),
            seconds: route_seconds(m, box_only, false, false),
        },
        "the constrained design",
    )?;
    // the unconstrained optimum bounds every constrained objective from below
    let minimiser = op.minimiser()?;
    let floor = op.objective(&minimiser).max(0.0);
    let p = op.dense();
    let sys = reduce(p, &op.linear(), red, limits.homogeneous);
    let simple_cone = !limits.homogeneous || red.constant.iter().all(|c| *c == 0.0);
    if unbounded && limits.box_only() {
        // stuck or tied only: the least-norm solution of the reduced normal equations
        let minus_q: Vec<f64> = sys.q.iter().map(|v| -v).collect();
        let u = crate::solvers::solve::solve_eig_threshold(&sys.p, &minus_q)?.x;
        return spectral_finish(op, limits, red, red.expand(&u, 1.0), clock);
    }
    if limits.box_only() && limits.bounded() && simple_cone && opts.active_set {
        let bounds = if limits.homogeneous {
            Bounds::Cone {
                lo: limits.lo,
                hi: limits.hi,
            }
        } else {
            Bounds::Box {
                lo: limits.lo,
                hi: limits.hi,
            }
        };
        let start = red.restrict(&minimiser);
        let qp = Qp {
            p: &sys.p,
            q: &sys.q,
            constant: sys.constant,
            bounds,
            gap_rel: opts.gap_rel,
            floor,
            start: Some(&start),
        };
        let s = solve_bounded(&qp, true)?;
        let status = QpStatus::from_clarabel(s.status)?;
        let x = red.expand(&s.x, s.e);
        let gap = s.active_set.optimality_gap;
        return finish(
            op,
            limits,
            red,
            x,
            s.e,
            Route::ActiveSet,
            status,
            s.iterations,
            gap,
            Some(s.active_set),
            clock,
        );
    }
    let tol_abs = (opts.gap_rel * floor).max(1e-15);
    let (u, e, status, iterations, gap) = conic(&sys, limits, red, tol_abs)?;
    let x = red.expand(&u, e);
    finish(
        op,
        limits,
        red,
        x,
        e,
        Route::Conic,
        status,
        iterations,
        gap,
        None,
        clock,
    )
}

/// The splitting route ([`crate::solvers::splitting`]): what it takes, or one line saying why not;
/// with `handover`, a polish too large for it is left to the dense route (an error the caller
/// takes up).
fn splitting(
    op: &dyn Quadratic,
    limits: &Limits,
    red: &Reduction,
    opts: SolveOptions,
    clock: Stopwatch,
    handover: bool,
) -> Result<Constrained> {
    let nu = red.len();
    if let Some(why) = splitting_refusal(limits) {
        return Err(Error::TooLarge(format!(
            "the constrained design has {nu} unknowns, more than the {DENSE_MAX} of its dense route, and the splitting route that takes larger ones {why}: lower the resolution"
        )));
    }
    let solves = if limits.l1.is_some() || limits.l2.is_some() {
        BUDGET_SOLVES
    } else {
        1.0
    };
    let deadline = clock.started() + opts.time_budget;
    let run = |base: &SpectralQuadratic,
               weighted: Option<crate::solvers::splitting::Weighted>|
     -> Result<crate::solvers::splitting::Split> {
        match Budget::of(limits) {
            Some(b) => budget_search(base, weighted, limits, red, b, opts.gap_rel, deadline),
            None => crate::solvers::splitting::solve(
                base,
                weighted,
                0.0,
                limits,
                red,
                opts.gap_rel,
                deadline,
                handover,
                None,
            ),
        }
    };
    let s = if let Some(w) = op.weighted() {
        let nodes = (w.nodes.0 * w.nodes.1) as f64;
        crate::resources::ensure_within(
            "unknowns",
            op.len(),
            &|m| {
                // the polish's columns and dense solve, the ADMM's vectors; its products,
                // two transforms on the nodes each
                let cols = POLISH_MAX as f64;
                crate::resources::Estimate {
                    bytes: 8.0 * cols * (m as f64 + 3.0 * cols) + 8.0 * 40.0 * m as f64,
                    seconds: solves
                        * crate::resources::cost::transforms(nodes, 2.0 * SPLIT_PRODUCTS),
                }
            },
            "the weighted constrained design's splitting route",
        )?;
        let parts = crate::solvers::face::parts(w);
        let product = |x: &[f64]| crate::solvers::face::product(w, x);
        let columns = std::cell::RefCell::new(std::collections::HashMap::new());
        let products = std::cell::Cell::new(0);
        let weighted = crate::solvers::splitting::Weighted {
            product: &product,
            q: &parts.q,
            shift: 0.0,
            transform_rounding: parts.transform_rounding,
            columns: &columns,
            products: &products,
        };
        run(&parts.unweighted, Some(weighted))?
    } else {
        let Some(spec) = op.spectral() else {
            return Err(Error::LinearAlgebra(
                "the splitting route was handed an objective with no spectral operator".into(),
            ));
        };
        crate::resources::ensure_within(
            "unknowns",
            op.len(),
            &|m| {
                let side = (m as f64).sqrt().ceil() as usize;
                crate::resources::Estimate {
                    bytes: SpectralQuadratic::table_bytes(
                        &crate::model::patches::PatchGrid::square(side),
                    ) + 8.0 * (POLISH_MAX as f64).powi(2) * 2.0
                        + 8.0 * 40.0 * m as f64,
                    seconds: crate::resources::cost::splitting(m as f64) * solves,
                }
            },
            "the constrained design's splitting route",
        )?;
        run(spec, None)?
    };
    let mut c = certified(
        op,
        limits,
        red,
        s.x,
        (Route::Splitting, s.report.admm_iterations),
        s.gap,
        clock,
    )?;
    c.report.splitting = Some(s.report);
    Ok(c)
}

/// The weighted active-set route ([`crate::solvers::face`]) on a problem its
/// [`crate::solvers::face::refusal`] takes (the caller checks; what it does not take goes to
/// the splitting route, which names why); with `handover`, a polish too large for it is left
/// to the dense route (an error the caller takes up).
fn weighted_active_set(
    w: &crate::problem::weights::WeightedObjective,
    limits: &Limits,
    red: &Reduction,
    opts: SolveOptions,
    clock: Stopwatch,
    handover: bool,
) -> Result<Constrained> {
    let n = w.patches();
    let nodes = (w.nodes.0 * w.nodes.1) as f64;
    crate::resources::ensure_within(
        "unknowns",
        n,
        &|m| {
            // the polish's columns and dense solve, the ADMM's vectors; its products, two
            // transforms on the nodes each
            let cols = POLISH_MAX as f64;
            crate::resources::Estimate {
                bytes: 8.0 * cols * (m as f64 + 3.0 * cols) + 8.0 * 20.0 * m as f64,
                seconds: crate::resources::cost::transforms(nodes, 2.0 * FACE_PRODUCTS),
            }
        },
        "the weighted constrained design",
    )?;
    let deadline = clock.started() + opts.time_budget;
    let s = crate::solvers::face::solve(w, limits, red, opts.gap_rel, deadline, handover)?;
    let mut c = certified(
        w,
        limits,
        red,
        s.x,
        (Route::WeightedActiveSet, s.report.rounds),
        s.gap,
        clock,
    )?;
    c.report.weighted_active_set = Some(s.report);
    Ok(c)
}

/// [`finish`] for a matrix-free route's certified answer `x` at a fixed field: the route
/// and its iteration count, the gap.
fn certified(
    op: &dyn Quadratic,
    limits: &Limits,
    red: &Reduction,
    x: Vec<f64>,
    (route, iterations): (Route, usize),
    gap: f64,
    clock: Stopwatch,
) -> Result<Constrained> {
    let iterations = u32::try_from(iterations).unwrap_or(u32::MAX);
    finish(
        op,
        limits,
        red,
        x,
        1.0,
        route,
        QpStatus::Solved,
        iterations,
        gap,
        None,
        clock,
    )
}

/// A budget the splitting route takes by its multiplier: $\sum x_i^2\le P$ or
/// $\sum|x_i|\le P$.
#[derive(Clone, Copy, Debug)]
enum Budget {
    L1(f64),
    L2(f64),
}

impl Budget {
    /// The budget of `limits` (the splitting route takes one at a time).
    fn of(limits: &Limits) -> Option<Budget> {
        match (limits.l1, limits.l2) {
            (_, Some(p)) => Some(Budget::L2(p)),
            (Some(p), None) => Some(Budget::L1(p)),
            (None, None) => None,
        }
    }

    fn name(self) -> &'static str {
        match self {
            Budget::L1(_) => "L1",
            Budget::L2(_) => "L2",
        }
    }

    /// What it counts of `x`: $\\|x\\|^2$ or $\\|x\\|_1$.
    fn norm(self, x: &[f64]) -> f64 {
        match self {
            Budget::L1(_) => x.iter().map(|v| v.abs()).sum(),
            Budget::L2(_) => x.iter().map(|v| v * v).sum(),
        }
    }
}

/// A budget by its multiplier: for $\nu\ge0$ the splitting route solves
/// $\min_{x\in S}E(x) + \nu N(x)$ ($S$ the box, neighbour limits, stuck and tied patches)
/// to a certified gap $G_\nu$, with $N(x) = \\|x\\|^2$ (an L2 budget: the operator shifted
/// by $2\nu$, still diagonal in the eigenbasis) or $N(x) = \\|x\\|\_1$ (an L1 budget: the
/// route's penalty, [`crate::solvers::splitting`], **L1**). Weak duality,
/// $f^\*\ge\min_{S}E + \nu(N(x) - P)$, bounds the answer's gap by
/// $G_\nu + \nu(P - N(x_\nu))$ once $N(x_\nu)\le P$; $N(x_\nu)$ falls as $\nu$ grows, so
/// a bracketed search (regula falsi, Illinois) on $\nu$ drives that below the tolerance.
/// The box is kept within what the budget implies ($|x_i|\le\sqrt P$ or $|x_i|\le P$), so
/// a budget alone takes the route too.
fn budget_search(
    spec: &SpectralQuadratic,
    weighted: Option<crate::solvers::splitting::Weighted>,
    limits: &Limits,
    red: &Reduction,
    budget: Budget,
    gap_rel: f64,
    deadline: std::time::Instant,
) -> Result<crate::solvers::splitting::Split> {
    let (p, r) = match budget {
        Budget::L1(p) => (p, p),
        Budget::L2(p) => (p, p.sqrt()),
    };
    let inner = Limits {
        l1: None,
        l2: None,
        lo: limits.lo.max(-r),
        hi: limits.hi.min(r),
        ..limits.clone()
    };
    let solves = std::cell::Cell::new(0usize);
    // each solve starts from the last one's ADMM state, at a nearby multiplier
    let warm: std::cell::RefCell<Option<crate::solvers::splitting::Warm>> =
        std::cell::RefCell::new(None);
    // E(x), the objective without the multiplier's term
    let energy = |x: &[f64]| -> f64 {
        match weighted {
            Some(w) => {
                let px = (w.product)(x);
                w.products.set(w.products.get() + 1);
                1.0 + x
                    .iter()
                    .zip(px.iter().zip(w.q))
                    .map(|(xi, (pi, qi))| xi * (0.5 * pi + qi))
                    .sum::<f64>()
            }
            None => spec.objective(x),
        }
    };
    // the inner tolerance is relative to E + nu |x|^2; half the outer one relative to E
    // (the ratio of the two from the latest solve)
    let ratio = std::cell::Cell::new(1.0_f64);
    let at = |nu: f64| -> Result<(crate::solvers::splitting::Split, f64)> {
        solves.set(solves.get() + 1);
        let (op, w, l1) = match budget {
            Budget::L2(_) if nu > 0.0 => (
                spec.shifted(nu),
                weighted.map(|w| crate::solvers::splitting::Weighted {
                    shift: 2.0 * nu,
                    ..w
                }),
                0.0,
            ),
            Budget::L2(_) => (spec.clone(), weighted, 0.0),
            Budget::L1(_) => (spec.clone(), weighted, nu),
        };
        let inner_gap = if nu > 0.0 {
            0.5 * gap_rel * ratio.get()
        } else {
            gap_rel
        };
        let last = warm.take();
        let s = crate::solvers::splitting::solve(
            &op,
            w,
            l1,
            &inner,
            red,
            inner_gap,
            deadline,
            false,
            last.as_ref(),
        )?;
        warm.replace(Some(s.warm.clone()));
        let norm = budget.norm(&s.x);
        let e = energy(&s.x);
        let f = e + nu * norm;
        if e > 0.0 && f > 0.0 {
            ratio.set((e / f).min(1.0));
        }
        Ok((s, norm))
    };
    let done = |mut s: crate::solvers::splitting::Split, nu: f64, slack: f64| {
        s.gap += slack;
        if let Some(w) = weighted {
            s.report.weighted_products = w.products.get();
        }
        s.report.budget_multiplier = Some(nu);
        s.report.solves = solves.get();
        s
    };
    // without the multiplier the problem may be the harder one (a loose box with no
    // penalty to steady it): where that solve stops short, the search goes on as if the
    // budget binds, its excess at zero unknown (bisection until the secant has two ends)
    let f_lo0 = match at(0.0) {
        Ok((s0, n0)) if n0 <= p => return Ok(done(s0, 0.0, 0.0)),
        Ok((_, n0)) => n0 - p,
        Err(Error::StoppedShort(_)) => f64::INFINITY,
        Err(e) => return Err(e),
    };
    // a bracket: the norm's excess f > 0 at lo, f <= 0 at hi
    // the multiplier's scale: the curvature for an L2 budget; for an L1 budget the
    // gradient at zero, past which zero is optimal wherever the box holds it
    let scale = match budget {
        Budget::L2(_) => spec.eigenvalues().iter().fold(0.0_f64, |m, v| m.max(*v)),
        Budget::L1(_) => weighted
            .map_or(&spec.q[..], |w| w.q)
            .iter()
            .fold(0.0_f64, |m, v| m.max(v.abs())),
    };
    let (mut lo, mut f_lo) = (0.0, f_lo0);
    let mut nu = 1e-3 * scale.max(f64::MIN_POSITIVE);
    // (f_hi, the secant's value at hi, may be halved; excess_hi is the true one)
    let (mut hi, mut f_hi, mut s_hi) = loop {
        let (s, n) = at(nu)?;
        if n <= p {
            break (nu, n - p, s);
        }
        (lo, f_lo) = (nu, n - p);
        nu *= 10.0;
        if !(nu.is_finite() && nu <= 1e12 * scale.max(1.0)) || solves.get() >= BUDGET_SOLVES_MAX {
            return Err(Error::StoppedShort(format!(
                "the {} budget's multiplier search found no multiplier that meets the budget {p:.3e} (in the solver's units); nothing was written",
                budget.name()
            )));
        }
    };
    let objective = |s: &crate::solvers::splitting::Split| energy(&s.x).max(0.0);
    // which end the last step replaced (+1 hi, -1 lo): a second in a row halves the other's
    // excess (Illinois), so a stale end cannot stall the search
    let mut last = 0i8;
    let mut excess_hi = f_hi;
    loop {
        // the answer at hi is feasible; its gap is the inner one plus nu (P - |x|^2)
        let slack = hi * (-excess_hi);
        if s_hi.gap + slack <= gap_rel * objective(&s_hi) {
            return Ok(done(s_hi, hi, slack));
        }
        if solves.get() >= BUDGET_SOLVES_MAX || std::time::Instant::now() >= deadline {
            return Err(Error::StoppedShort(format!(
                "the {} budget's multiplier search stopped after {} splitting solves with the gap at {:.2e} of the objective, above {gap_rel:.0e}; nothing was written",
                budget.name(),
                solves.get(),
                (s_hi.gap + slack) / objective(&s_hi).max(f64::MIN_POSITIVE)
            )));
        }
        let mut nu = lo + (hi - lo) * f_lo / (f_lo - f_hi);
        if !(nu > lo && nu < hi) {
            nu = 0.5 * (lo + hi);
        }
        let (s, n) = at(nu)?;
        if n <= p {
            (hi, f_hi, s_hi) = (nu, n - p, s);
            excess_hi = f_hi;
            if last == 1 {
                f_lo *= 0.5;
            }
            last = 1;
        } else {
            (lo, f_lo) = (nu, n - p);
            if last == -1 {
                f_hi *= 0.5;
            }
            last = -1;
        }
    }
}

/// The reduced quadratic: $B^\top PB$, its linear term, and (homogeneous) the column of $e$.
struct Reduced {
    p: Mat<f64>,
    q: Vec<f64>,
    constant: f64,
    /// Homogeneous: $B^\top Px_0$, $x_0^\top Px_0$ and $q^\top x_0$ (the $e$ row of the Hessian
    /// and its linear term).
    pe: Vec<f64>,
    pee: f64,
    qe: f64,
}

fn reduce(p: Mat<f64>, q: &[f64], red: &Reduction, homogeneous: bool) -> Reduced {
    let n = q.len();
    let nu = red.len();
    let x0 = &red.constant;
    let px0 = if x0.iter().all(|v| *v == 0.0) {
        vec![0.0; n]
    } else {
        matvec(&p, x0)
    };
    let x0px0: f64 = x0.iter().zip(&px0).map(|(a, b)| a * b).sum();
    let qx0: f64 = x0.iter().zip(q).map(|(a, b)| a * b).sum();
    let pu = if nu == n && red.groups.iter().enumerate().all(|(k, g)| g == &[k]) {
        p
    } else {
        // rows summed by group, then columns
        let mut rows = Mat::<f64>::zeros(nu, n);
        for (k, g) in red.groups.iter().enumerate() {
            for &i in g {
                for c in 0..n {
                    rows[(k, c)] += p[(i, c)];
                }
            }
        }
        Mat::from_fn(nu, nu, |a, b| {
            red.groups[b].iter().map(|&c| rows[(a, c)]).sum()
        })
    };
    let gsum = |v: &[f64]| -> Vec<f64> {
        red.groups
            .iter()
            .map(|g| g.iter().map(|&i| v[i]).sum())
            .collect()
    };
    let mut qu = gsum(q);
    let pe = gsum(&px0);
    let mut constant = 1.0;
    if !homogeneous {
        for (a, b) in qu.iter_mut().zip(&pe) {
            *a += b;
        }
        constant += 0.5 * x0px0 + qx0;
    }
    Reduced {
        p: pu,
        q: qu,
        constant,
        pe,
        pee: x0px0,
        qe: qx0,
    }
}

/// clarabel on the reduced problem with every cone (module docs). Returns the unknowns,
/// $e$, the status, iterations and clarabel's primal–dual gap (in the objective's units).
fn conic(
    sys: &Reduced,
    limits: &Limits,
    red: &Reduction,
    tol_abs: f64,
) -> Result<(Vec<f64>, f64, QpStatus, u32, f64)> {
    let nu = red.len();
    let hom = limits.homogeneous;
    let ie = nu; // column of e (when homogeneous)
    let it0 = nu + usize::from(hom); // first L1 auxiliary
    let nv = it0 + if limits.l1.is_some() { nu } else { 0 };
    // objective, upper triangle by columns
    let mut colptr = vec![0usize];
    let (mut rowval, mut nzval) = (Vec::new(), Vec::new());
    for b in 0..nu {
        let col = sys.p.col_as_slice(b);
        for (a, v) in col.iter().enumerate().take(b + 1) {
            rowval.push(a);
            nzval.push(*v);
        }
        colptr.push(rowval.len());
    }
    let mut qv = sys.q.clone();
    if hom {
        for (a, v) in sys.pe.iter().enumerate() {
            rowval.push(a);
            nzval.push(*v);
        }
        rowval.push(ie);
        nzval.push(sys.pee);
        colptr.push(rowval.len());
        qv.push(sys.qe);
    }
    while colptr.len() < nv + 1 {
        colptr.push(rowval.len());
    }
    qv.resize(nv, 0.0);
    let pm = CscMatrix::new(nv, nv, colptr, rowval, nzval);

    // A z + s = b, s in the cones
    let (mut ti, mut tj, mut tv, mut bv) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut row = 0usize;
    // one row sum_i c_i x_i <= bound (times e when homogeneous)
    let mut lin = |coef: &[(usize, f64)], aux: &[(usize, f64)], bound: f64| {
        let mut konst = 0.0;
        for &(i, c) in coef {
            match red.unknown[i] {
                Some(k) => {
                    ti.push(row);
                    tj.push(k);
                    tv.push(c);
                }
                None => konst += c * red.constant[i],
            }
        }
        for &(j, c) in aux {
            ti.push(row);
            tj.push(j);
            tv.push(c);
        }
        if hom {
            ti.push(row);
            tj.push(ie);
            tv.push(konst - bound);
            bv.push(0.0);
        } else {
            bv.push(bound - konst);
        }
        row += 1;
    };
    for g in &red.groups {
        let i = g[0];
        if limits.hi.is_finite() {
            lin(&[(i, 1.0)], &[], limits.hi);
        }
        if limits.lo.is_finite() {
            lin(&[(i, -1.0)], &[], -limits.lo);
        }
    }
    if let Some(d) = limits.neighbour {
        for (i, j) in limits.pairs() {
            let same = matches!((red.unknown[i], red.unknown[j]), (Some(a), Some(b)) if a == b);
            if same || (red.unknown[i].is_none() && red.unknown[j].is_none()) {
                continue;
            }
            lin(&[(i, 1.0), (j, -1.0)], &[], d);
            lin(&[(i, -1.0), (j, 1.0)], &[], d);
        }
    }
    if let Some(p1) = limits.l1 {
        for (k, g) in red.groups.iter().enumerate() {
            lin(&[(g[0], 1.0)], &[(it0 + k, -1.0)], 0.0);
            lin(&[(g[0], -1.0)], &[(it0 + k, -1.0)], 0.0);
        }
        let used: f64 = (0..red.unknown.len())
            .filter(|i| red.unknown[*i].is_none())
            .map(|i| red.constant[i].abs())
            .sum();
        let aux: Vec<(usize, f64)> = red
            .groups
            .iter()
            .enumerate()
            .map(|(k, g)| (it0 + k, g.len() as f64))
            .collect();
        lin(&[], &aux, p1 - used);
    }
    if hom {
        for (c, b) in [(1.0, 1.0), (-1.0, 0.0)] {
            ti.push(row);
            tj.push(ie);
            tv.push(c);
            bv.push(b);
            row += 1;
        }
    }
    let n_lin = row;
    let mut cones = vec![SupportedConeT::NonnegativeConeT(n_lin)];
    if let Some(p2) = limits.l2 {
        let r = p2.sqrt();
        // s_0 = sqrt(P2) (e), s_k = sqrt|G_k| u_k, s_last = |x0| (e)
        let stuck_norm = red
            .constant
            .iter()
            .zip(&red.unknown)
            .filter(|(_, k)| k.is_none())
            .map(|(c, _)| c * c)
            .sum::<f64>()
            .sqrt();
        let start = row;
        if hom {
            ti.push(row);
            tj.push(ie);
            tv.push(-r);
            bv.push(0.0);
        } else {
            bv.push(r);
        }
        row += 1;
        for (k, g) in red.groups.iter().enumerate() {
            ti.push(row);
            tj.push(k);
            tv.push(-(g.len() as f64).sqrt());
            bv.push(0.0);
            row += 1;
        }
        if stuck_norm > 0.0 {
            if hom {
                ti.push(row);
                tj.push(ie);
                tv.push(-stuck_norm);
                bv.push(0.0);
            } else {
                bv.push(stuck_norm);
            }
            row += 1;
        }
        cones.push(SupportedConeT::SecondOrderConeT(row - start));
    }
    let am = CscMatrix::new_from_triplets(row, nv, ti, tj, tv);
    let sol = crate::solvers::qp::clarabel_solve(
        &pm,
        &qv,
        &am,
        &bv,
        &cones,
        crate::solvers::qp::Attempt {
            gap_abs: tol_abs,
            feas: Some(1e-10),
            refine: true,
            max_iter: 400,
        },
    )?;
    let status = QpStatus::from_clarabel(sol.status)?;
    let e = if hom { sol.x[ie].clamp(0.0, 1.0) } else { 1.0 };
    let gap = (sol.obj_val - sol.obj_val_dual).abs();
    Ok((sol.x[..nu].to_vec(), e, status, sol.iterations, gap))
}

/// [`finish`] for the closed forms (nothing binds but the reduction).
fn spectral_finish(
    op: &dyn Quadratic,
    limits: &Limits,
    red: &Reduction,
    x: Vec<f64>,
    clock: Stopwatch,
) -> Result<Constrained> {
    let solved = QpStatus::Solved;
    finish(
        op,
        limits,
        red,
        x,
        1.0,
        Route::Spectral,
        solved,
        0,
        0.0,
        None,
        clock,
    )
}

/// A limit of exactly zero has one feasible answer, which an interior-point solve only
/// approaches: a zero budget makes every free patch 0, a zero neighbour limit makes the
/// patches its pairs join equal (the value of a fixed patch among them, else their mean).
/// The answer is put there exactly, so that its violation is 0, not a residue over a zero
/// scale.
fn project_zero_limits(x: &mut [f64], limits: &Limits, red: &Reduction) {
    let zero = |v: Option<f64>| v.is_some_and(|v| v == 0.0);
    if zero(limits.l1) || zero(limits.l2) {
        for (v, k) in x.iter_mut().zip(&red.unknown) {
            if k.is_some() {
                *v = 0.0;
            }
        }
    }
    if zero(limits.neighbour) {
        let mut parent: Vec<usize> = (0..x.len()).collect();
        for (i, j) in limits.pairs() {
            let (a, b) = (
                crate::problem::constraints::find_root(&mut parent, i),
                crate::problem::constraints::find_root(&mut parent, j),
            );
            if a != b {
                parent[a.max(b)] = a.min(b);
            }
        }
        // per component: (sum, count) of the free patches, and a fixed patch's value
        let mut sums = vec![(0.0, 0usize, None::<f64>); x.len()];
        for (i, (v, k)) in x.iter().zip(&red.unknown).enumerate() {
            let r = crate::problem::constraints::find_root(&mut parent, i);
            if k.is_some() {
                sums[r].0 += v;
                sums[r].1 += 1;
            } else {
                sums[r].2.get_or_insert(*v);
            }
        }
        for (i, (v, k)) in x.iter_mut().zip(&red.unknown).enumerate() {
            if k.is_some() {
                let r = crate::problem::constraints::find_root(&mut parent, i);
                let (sum, n, fixed) = sums[r];
                *v = fixed.unwrap_or(sum / n.max(1) as f64);
            }
        }
    }
}

/// Projects onto the box, measures what binds and how far anything is violated, reports.
#[allow(clippy::too_many_arguments)]
fn finish(
    op: &dyn Quadratic,
    limits: &Limits,
    red: &Reduction,
    mut x: Vec<f64>,
    e: f64,
    route: Route,
    status: QpStatus,
    iterations: u32,
    gap: f64,
    active_set: Option<ActiveSetReport>,
    clock: Stopwatch,
) -> Result<Constrained> {
    let s = if limits.homogeneous { e } else { 1.0 };
    let (lo, hi) = (
        (limits.lo * s).min(limits.hi * s),
        (limits.lo * s).max(limits.hi * s),
    );
    for (v, k) in x.iter_mut().zip(&red.unknown) {
        if k.is_some() {
            *v = v.clamp(lo, hi);
        }
    }
    if x.iter().any(|v| !v.is_finite()) {
        return Err(Error::LinearAlgebra(
            "the constrained design produced non-finite amplitudes".into(),
        ));
    }
    project_zero_limits(&mut x, limits, red);
    let gauge = crate::solvers::gauge::least_norm(&mut x, e, limits, red);
    let span = if limits.bounded() {
        (hi - lo).abs()
    } else {
        0.0
    };
    let near = |a: f64, b: f64, scale: f64| (a - b).abs() <= 1e-7 * scale.max(f64::MIN_POSITIVE);
    let mut active = ActiveConstraints {
        stuck: red.stuck(),
        tied_groups: red.groups.iter().filter(|g| g.len() > 1).count(),
        ..ActiveConstraints::default()
    };
    let mut viol: f64 = 0.0;
    let mut patch_status = vec![PatchStatus::Free; x.len()];
    // lower and upper in the user's values v = alpha x (a negative zeta flips them)
    let flip = limits.alpha < 0.0;
    for g in &red.groups {
        let v = x[g[0]];
        let scale = span.max(v.abs()).max(lo.abs()).max(hi.abs());
        let at = if lo.is_finite() && near(v, lo, scale) {
            if flip {
                active.upper += 1;
                PatchStatus::Upper
            } else {
                active.lower += 1;
                PatchStatus::Lower
            }
        } else if hi.is_finite() && near(v, hi, scale) {
            if flip {
                active.lower += 1;
                PatchStatus::Lower
            } else {
                active.upper += 1;
                PatchStatus::Upper
            }
        } else if g.len() > 1 {
            PatchStatus::Tied
        } else {
            PatchStatus::Free
        };
        for &i in g {
            patch_status[i] = at;
        }
    }
    for (i, k) in red.unknown.iter().enumerate() {
        if k.is_none() {
            patch_status[i] = if limits.dead.binary_search(&i).is_ok() {
                PatchStatus::Dead
            } else {
                PatchStatus::Stuck
            };
        }
    }
    if let Some(d) = limits.neighbour {
        let d = d * s;
        for (i, j) in limits.pairs() {
            let diff = (x[i] - x[j]).abs();
            viol = viol.max((diff - d) / d.max(f64::MIN_POSITIVE));
            let both_fixed = red.unknown[i].is_none() && red.unknown[j].is_none();
            let same = red.unknown[i].is_some() && red.unknown[i] == red.unknown[j];
            if !both_fixed && !same && near(diff, d, d) {
                active.neighbour += 1;
                for k in [i, j] {
                    if matches!(patch_status[k], PatchStatus::Free | PatchStatus::Tied) {
                        patch_status[k] = PatchStatus::Neighbour;
                    }
                }
            }
        }
    }
    if let Some(p) = limits.l1 {
        let p = p * s;
        let used: f64 = x.iter().map(|v| v.abs()).sum();
        viol = viol.max((used - p) / p.max(f64::MIN_POSITIVE));
        active.budget_l1 = near(used, p, p);
    }
    if let Some(p) = limits.l2 {
        let p = p * s * s;
        let used: f64 = x.iter().map(|v| v * v).sum();
        viol = viol.max((used - p) / p.max(f64::MIN_POSITIVE));
        active.budget_l2 = near(used, p, p);
    }
    if active.budget_l1 || active.budget_l2 {
        for st in &mut patch_status {
            if *st == PatchStatus::Free {
                *st = PatchStatus::Budget;
            }
        }
    }
    if !viol.is_finite() {
        return Err(Error::NonFinite(format!(
            "the constrained design's largest violation is {viol}: its limits are beyond double precision"
        )));
    }
    let objective = op.objective(&x);
    Ok(Constrained {
        report: ConstraintReport {
            route,
            status,
            unknowns: red.len() + usize::from(limits.homogeneous),
            iterations,
            objective,
            optimality_gap: gap.max(0.0),
            max_violation: viol.max(0.0),
            active,
            active_set,
            splitting: None,
            weighted_active_set: None,
            splitting_fallback: None,
            gauge: Some(gauge),
            solve_ms: clock.ms(),
            patch_status,
        },
        x,
        e,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::basis::{Membrane, ModalBasis};
    use crate::model::patches::PatchGrid;
    use crate::problem::constraints::Constraints;
    use crate::problem::spectral::SpectralProblem;
    use crate::target::{CoefficientTable, Target};
    use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver};
    use proptest::prelude::*;

    /// The operator of the bump (or the smooth dimples image) on a D x D grid at 8D modes.
    fn operator(d: usize, dimples: bool) -> SpectralQuadratic {
        let grid = PatchGrid::square(d);
        let membrane = Membrane::default();
        let target = if dimples {
            let p =
                std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("targets/smooth-dimples.png");
            Target::from_image_path(&p, false).unwrap()
        } else {
            Target::Bump
        };
        let m = 8 * d;
        let basis = ModalBasis::square(membrane, m, 0.0, None);
        let table = CoefficientTable::new(&target, &membrane, usize::MAX);
        let p = SpectralProblem::new(&grid, &basis, table.reader(m, m).unwrap());
        SpectralQuadratic::new(
            &grid,
            &p.sums,
            membrane.parseval(),
            target.norm_sq(&membrane),
            1.0,
        )
    }

    /// The same problem handed to clarabel as plainly as it is stated: every patch an
    /// unknown, P column by column from the operator (not its O(D^4) dense form), stuck and
    /// tied patches as equality rows, |a_i| <= t_i for L1, the cone on a itself for L2.
    fn plain(op: &SpectralQuadratic, c: &Constraints) -> (f64, Vec<f64>) {
        let grid = op.grid;
        let n = op.len();
        let l1 = c.budget_l1.is_some();
        let nv = n + if l1 { n } else { 0 };
        let (mut colptr, mut rowval, mut nzval) = (vec![0usize], vec![], vec![]);
        for j in 0..n {
            let mut e = vec![0.0; n];
            e[j] = 1.0;
            let col = op.apply(&e);
            for (i, v) in col.iter().enumerate().take(j + 1) {
                rowval.push(i);
                nzval.push(*v);
            }
            colptr.push(rowval.len());
        }
        while colptr.len() < nv + 1 {
            colptr.push(rowval.len());
        }
        let pm = CscMatrix::new(nv, nv, colptr, rowval, nzval);
        let mut q = op.q.clone();
        q.resize(nv, 0.0);
        let (mut ti, mut tj, mut tv, mut b) = (vec![], vec![], vec![], vec![]);
        let mut row = 0;
        let idx = |r: usize, col: usize| (grid.ny - 1 - r) * grid.nx + col;
        // equalities first (zero cone)
        for &(r, col, v) in &c.stuck {
            ti.push(row);
            tj.push(idx(r, col));
            tv.push(1.0);
            b.push(v);
            row += 1;
        }
        for g in &c.tied {
            for w in g.windows(2) {
                ti.extend([row, row]);
                tj.extend([idx(w[0][0], w[0][1]), idx(w[1][0], w[1][1])]);
                tv.extend([1.0, -1.0]);
                b.push(0.0);
                row += 1;
            }
        }
        let n_eq = row;
        let (lo, hi) = c.bounds();
        for i in 0..n {
            if hi.is_finite() {
                ti.push(row);
                tj.push(i);
                tv.push(1.0);
                b.push(hi);
                row += 1;
            }
            if lo.is_finite() {
                ti.push(row);
                tj.push(i);
                tv.push(-1.0);
                b.push(-lo);
                row += 1;
            }
        }
        if let Some(dl) = c.neighbour_max {
            let (dx, dy) = (grid.nx, grid.ny);
            for qq in 0..dy {
                for p in 0..dx {
                    let i = qq * dx + p;
                    let mut js = vec![];
                    if p + 1 < dx {
                        js.push(i + 1);
                    }
                    if qq + 1 < dy {
                        js.push(i + dx);
                    }
                    let mut pairs: Vec<(usize, usize)> = js.into_iter().map(|j| (i, j)).collect();
                    if c.neighbour_diagonal && p + 1 < dx && qq + 1 < dy {
                        pairs.extend([(i, i + dx + 1), (i + 1, i + dx)]);
                    }
                    for (i, j) in pairs {
                        for s in [1.0, -1.0] {
                            ti.extend([row, row]);
                            tj.extend([i, j]);
                            tv.extend([s, -s]);
                            b.push(dl);
                            row += 1;
                        }
                    }
                }
            }
        }
        if let Some(p1) = c.budget_l1 {
            for i in 0..n {
                for s in [1.0, -1.0] {
                    ti.extend([row, row]);
                    tj.extend([i, n + i]);
                    tv.extend([s, -1.0]);
                    b.push(0.0);
                    row += 1;
                }
            }
            for i in 0..n {
                ti.push(row);
                tj.push(n + i);
                tv.push(1.0);
            }
            b.push(p1);
            row += 1;
        }
        let n_lin = row - n_eq;
        let mut cones = vec![
            SupportedConeT::ZeroConeT(n_eq),
            SupportedConeT::NonnegativeConeT(n_lin),
        ];
        if let Some(p2) = c.budget_l2 {
            b.push(p2.sqrt());
            row += 1;
            for i in 0..n {
                ti.push(row);
                tj.push(i);
                tv.push(-1.0);
                b.push(0.0);
                row += 1;
            }
            cones.push(SupportedConeT::SecondOrderConeT(n + 1));
        }
        let am = CscMatrix::new_from_triplets(row, nv, ti, tj, tv);
        let settings = DefaultSettingsBuilder::default()
            .verbose(false)
            .tol_gap_abs(1e-13)
            .tol_gap_rel(1e-13)
            .tol_feas(1e-11)
            .max_iter(500)
            .build()
            .unwrap();
        let mut s = DefaultSolver::new(&pm, &q, &am, &b, &cones, settings).unwrap();
        s.solve();
        assert!(
            matches!(
                s.solution.status,
                clarabel::solver::SolverStatus::Solved
                    | clarabel::solver::SolverStatus::AlmostSolved
            ),
            "{:?}",
            s.solution.status
        );
        let x = s.solution.x[..n].to_vec();
        (op.objective(&x), x)
    }

    fn opts() -> SolveOptions {
        SolveOptions {
            gap_rel: 1e-9,
            active_set: true,
            choice: RouteChoice::Auto,
            time_budget: std::time::Duration::from_secs(600),
        }
    }

    fn ours(op: &SpectralQuadratic, c: &Constraints) -> Constrained {
        let (lo, hi) = c.bounds();
        let l = Limits::new(&op.grid, c, 1.0, "", lo, hi, &[], false).unwrap();
        solve(op, &l, opts()).unwrap()
    }

    /// Every constraint of `c` holds at `x` to 1e-9 of its scale.
    #[expect(
        clippy::float_cmp,
        reason = "stuck and tied patches are set from one value, not solved for"
    )]
    fn holds(c: &Constraints, grid: &PatchGrid, x: &[f64]) {
        let (lo, hi) = c.bounds();
        let tol = |s: f64| 1e-9 * s.abs().max(1e-300);
        for v in x {
            assert!(
                *v >= lo - tol(lo) && *v <= hi + tol(hi),
                "{v} outside [{lo}, {hi}]"
            );
        }
        let idx = |r: usize, col: usize| (grid.ny - 1 - r) * grid.nx + col;
        for &(r, col, v) in &c.stuck {
            assert_eq!(x[idx(r, col)], v, "stuck [{r}, {col}]");
        }
        for g in &c.tied {
            let a = x[idx(g[0][0], g[0][1])];
            for cell in g {
                assert_eq!(x[idx(cell[0], cell[1])], a, "tied {cell:?}");
            }
        }
        if let Some(d) = c.neighbour_max {
            let l = Limits::new(grid, c, 1.0, "", lo, hi, &[], false).unwrap();
            for (i, j) in l.pairs() {
                assert!((x[i] - x[j]).abs() <= d + tol(d), "pair {i} {j}");
            }
        }
        if let Some(p) = c.budget_l1 {
            assert!(x.iter().map(|v| v.abs()).sum::<f64>() <= p + tol(p));
        }
        if let Some(p) = c.budget_l2 {
            assert!(x.iter().map(|v| v * v).sum::<f64>() <= p + tol(p));
        }
    }

    /// A free shared field whose limits admit a uniform value: the e-route (e an unknown of
    /// the dense QP) and the full field (e = 1 fixed) reach the same optimum, for boxes (one
    /// sign too), neighbour limits, both budgets and dead patches. With patches stuck at two
    /// values no uniform value fits and the full field is not optimal: the e-route does
    /// strictly better, so that case keeps e free.
    #[test]
    fn a_free_field_whose_limits_admit_a_uniform_value_is_optimal_at_full_strength() {
        let op = operator(6, true);
        let base = Constraints::default();
        let cases = [
            (-0.4, 1.0, base.clone(), vec![]),
            (
                -1.0,
                0.5,
                Constraints {
                    neighbour_max: Some(0.3),
                    ..base.clone()
                },
                vec![0, 7],
            ),
            (
                -1.0,
                1.0,
                Constraints {
                    budget_l2: Some(2.0),
                    ..base.clone()
                },
                vec![],
            ),
            (
                -0.6,
                0.6,
                Constraints {
                    budget_l1: Some(5.0),
                    neighbour_max: Some(0.5),
                    ..base.clone()
                },
                vec![3],
            ),
            // one sign: the uniform value 0.2 (every patch at its lower bound) moves nothing
            (
                0.2,
                1.0,
                Constraints {
                    neighbour_max: Some(0.1),
                    ..base.clone()
                },
                vec![],
            ),
        ];
        for (lo, hi, c, dead) in cases {
            let l = Limits::new(&op.grid, &c, 1.0, "", lo, hi, &dead, true).unwrap();
            assert!(l.at_full_field().is_some());
            let free = solve_as_given(&op, &l, opts()).unwrap();
            let full = solve(&op, &l, opts()).unwrap();
            assert_eq!(full.e.to_bits(), 1f64.to_bits(), "{c:?}");
            let (fo, fr) = (free.report.objective, full.report.objective);
            assert!(
                (fo - fr).abs() <= 1e-7 * fo.max(fr),
                "{c:?}: e free {fo} (e = {}), e = 1 {fr}",
                free.e
            );
        }
        // two patches stuck at opposite values ten times what the design needs, and an L1
        // budget that leaves the rest too little to cancel them: no uniform value fits,
        // full strength overshoots and a weaker field does better
        let need = op.minimiser().iter().fold(0.0_f64, |m, v| m.max(v.abs()));
        let s = 10.0 * need;
        let stuck = Constraints {
            stuck: vec![(2, 2, s), (3, 3, -s)],
            budget_l1: Some(2.0 * s + need),
            ..base.clone()
        };
        let l = Limits::new(&op.grid, &stuck, 1.0, "", -s, s, &[], true).unwrap();
        assert!(l.at_full_field().is_none());
        let free = solve(&op, &l, opts()).unwrap();
        let fixed = Limits {
            homogeneous: false,
            ..l.clone()
        };
        let full = solve(&op, &fixed, opts()).unwrap();
        assert!(free.e < 1.0, "e = {}", free.e);
        assert!(
            free.report.objective < full.report.objective * (1.0 - 1e-6),
            "{} against {}",
            free.report.objective,
            full.report.objective
        );
    }

    #[test]
    fn each_constraint_matches_a_plain_clarabel_problem() {
        let base = Constraints::default();
        let cases: Vec<(usize, bool, Constraints, Route)> = vec![
            (
                6,
                false,
                Constraints {
                    amplitude_max: Some(12.0),
                    ..base.clone()
                },
                Route::ActiveSet,
            ),
            (
                6,
                false,
                Constraints {
                    amplitude_min: Some(-3.0),
                    amplitude_max: Some(8.0),
                    ..base.clone()
                },
                Route::ActiveSet,
            ),
            (
                6,
                false,
                Constraints {
                    neighbour_max: Some(4.0),
                    ..base.clone()
                },
                Route::Conic,
            ),
            (
                7,
                true,
                Constraints {
                    neighbour_max: Some(0.5),
                    amplitude_max: Some(2.0),
                    ..base.clone()
                },
                Route::Conic,
            ),
            (
                6,
                false,
                Constraints {
                    budget_l1: Some(60.0),
                    ..base.clone()
                },
                Route::Conic,
            ),
            (
                6,
                false,
                Constraints {
                    budget_l2: Some(400.0),
                    ..base.clone()
                },
                Route::Conic,
            ),
            (
                8,
                true,
                Constraints {
                    budget_l2: Some(3.0),
                    budget_l1: Some(9.0),
                    ..base.clone()
                },
                Route::Conic,
            ),
            (
                6,
                false,
                Constraints {
                    stuck: vec![(0, 0, 1.5), (3, 2, -4.0)],
                    tied: vec![vec![[1, 1], [1, 2], [2, 2]], vec![[5, 0], [0, 5]]],
                    ..base.clone()
                },
                Route::Spectral,
            ),
            (
                6,
                false,
                Constraints {
                    amplitude_max: Some(10.0),
                    stuck: vec![(0, 0, 1.5)],
                    tied: vec![vec![[2, 2], [2, 3]]],
                    ..base.clone()
                },
                Route::ActiveSet,
            ),
            (
                8,
                true,
                Constraints {
                    neighbour_max: Some(0.8),
                    budget_l2: Some(5.0),
                    stuck: vec![(4, 4, 0.3)],
                    tied: vec![vec![[0, 0], [7, 7]]],
                    ..base.clone()
                },
                Route::Conic,
            ),
        ];
        for (d, dimples, c, route) in cases {
            let op = operator(d, dimples);
            let got = ours(&op, &c);
            let (f_plain, _) = plain(&op, &c);
            let f = got.report.objective;
            eprintln!(
                "{:?} {:?}: ours {f:.12e} plain {f_plain:.12e}",
                got.report.route, got.report.active
            );
            assert_eq!(got.report.route, route, "{c:?}");
            assert!(
                ((f - f_plain) / f_plain).abs() < 1e-7,
                "{c:?}: ours {f:.12e} vs plain {f_plain:.12e}"
            );
            holds(&c, &op.grid, &got.x);
            assert!(got.report.max_violation <= 1e-9, "{:?}", got.report);
            // something binds: each case is built so its constraints cost error
            let free = op.objective(&op.minimiser());
            assert!(
                f > free * (1.0 + 1e-6),
                "{c:?}: {f} vs unconstrained {free}"
            );
        }
    }

    /// The splitting route's answer to `c` (asked for by name, and it must be the one that
    /// answers) and the plain clarabel problem's objective.
    fn split_and_plain(op: &SpectralQuadratic, c: &Constraints) -> (Constrained, f64) {
        let (lo, hi) = c.bounds();
        let l = Limits::new(&op.grid, c, 1.0, "", lo, hi, &[], false).unwrap();
        let got = solve(
            op,
            &l,
            SolveOptions {
                choice: RouteChoice::Splitting,
                ..opts()
            },
        )
        .unwrap();
        assert_eq!(got.report.route, Route::Splitting, "{c:?}");
        (got, plain(op, c).0)
    }

    #[test]
    fn the_splitting_route_answers_the_plain_problem_and_its_gap_bounds_the_excess() {
        let base = Constraints::default();
        let cases: Vec<(usize, bool, Constraints)> = vec![
            (
                6,
                false,
                Constraints {
                    amplitude_max: Some(12.0),
                    ..base.clone()
                },
            ),
            (
                7,
                true,
                Constraints {
                    neighbour_max: Some(0.5),
                    amplitude_max: Some(2.0),
                    ..base.clone()
                },
            ),
            (
                8,
                false,
                Constraints {
                    neighbour_max: Some(3.0),
                    neighbour_diagonal: true,
                    amplitude_min: Some(-4.0),
                    amplitude_max: Some(9.0),
                    ..base.clone()
                },
            ),
            (8, true, stuck_and_tied(&base)),
        ];
        for (d, dimples, c) in cases {
            let op = operator(d, dimples);
            let (got, f_plain) = split_and_plain(&op, &c);
            let f = got.report.objective;
            assert!(
                ((f - f_plain) / f_plain).abs() < 1e-7,
                "{c:?}: ours {f:.12e} vs plain {f_plain:.12e}"
            );
            holds(&c, &op.grid, &got.x);
            assert!(got.report.max_violation <= 1e-9, "{:?}", got.report);
            // the certificate: f - f* <= gap, and f* <= f_plain
            let gap = got.report.optimality_gap;
            assert!(gap <= 1e-9 * f, "{c:?}: gap {gap:e}");
            assert!(
                f - f_plain <= gap + 1e-10 * f,
                "{c:?}: {f} - {f_plain} > {gap:e}"
            );
            let s = got.report.splitting.as_ref().unwrap();
            assert!(s.admm_iterations > 0 && s.polish_rounds > 0, "{s:?}");
        }
    }

    /// The D = 8 case the splitting tests share: a neighbour limit and a box with stuck
    /// patches and two tied groups.
    fn stuck_and_tied(base: &Constraints) -> Constraints {
        Constraints {
            neighbour_max: Some(0.8),
            amplitude_max: Some(3.0),
            stuck: vec![(4, 4, 0.3), (0, 7, -1.0)],
            tied: vec![vec![[0, 0], [7, 7]], vec![[2, 2], [2, 3], [5, 1]]],
            ..base.clone()
        }
    }

    /// An L2 budget by the multiplier search: a budget alone (the box it implies), with a
    /// box and neighbour limits, with stuck and tied patches, and slack (no search): each
    /// against the plain clarabel problem with the cone, to 1e-7, every constraint met.
    #[test]
    fn the_splitting_route_takes_an_l2_budget_by_its_multiplier() {
        let base = Constraints::default();
        let mut cases = vec![(6, false, base.clone(), 0.5)];
        cases.extend(budget_cases(&base));
        for (d, dimples, c, share) in cases {
            let op = operator(d, dimples);
            // the budget a share of what the design spends without it
            let free = if c.is_empty() {
                op.minimiser()
            } else {
                plain(&op, &c).1
            };
            let spent: f64 = free.iter().map(|v| v * v).sum();
            let c = Constraints {
                budget_l2: Some(share * spent),
                ..c
            };
            // within 1e-6 of clarabel's (it stops just inside the cone of the budget alone,
            // whose P is singular along the gauge: 2e-7 above ours there, with our gap
            // certified at 2e-11; the other cases agree to 3e-10)
            budget_answers_the_plain_problem(&op, &c, share < 1.0, 1e-6);
        }
    }

    /// Budget cases both budgets' tests run (resolution, the dimples target or the bump,
    /// the other limits, the budget's share of what the design spends without it): with a
    /// box and neighbour limits, with stuck and tied patches, and slack.
    fn budget_cases(base: &Constraints) -> Vec<(usize, bool, Constraints, f64)> {
        vec![
            (
                7,
                true,
                Constraints {
                    neighbour_max: Some(0.5),
                    amplitude_max: Some(2.0),
                    ..base.clone()
                },
                0.5,
            ),
            (8, true, stuck_and_tied(base), 0.6),
            (
                6,
                true,
                Constraints {
                    amplitude_max: Some(2.0),
                    ..base.clone()
                },
                10.0,
            ),
        ]
    }

    /// The splitting route's answer to the budget of `c` against the plain clarabel
    /// problem: never worse, within `tol` (relative), every constraint met, the plain
    /// optimum within its gap; with `binding`, a positive multiplier found by a search.
    fn budget_answers_the_plain_problem(
        op: &SpectralQuadratic,
        c: &Constraints,
        binding: bool,
        tol: f64,
    ) {
        let (got, f_plain) = split_and_plain(op, c);
        let f = got.report.objective;
        assert!(
            f <= f_plain * (1.0 + 1e-9),
            "{c:?}: ours {f:.12e} vs plain {f_plain:.12e}"
        );
        assert!(
            ((f - f_plain) / f_plain).abs() < tol,
            "{c:?}: ours {f:.12e} vs plain {f_plain:.12e}"
        );
        holds(c, &op.grid, &got.x);
        let gap = got.report.optimality_gap;
        assert!(
            f - f_plain <= gap + 1e-10 * f,
            "{c:?}: {f} - {f_plain} > {gap:e}"
        );
        let s = got.report.splitting.as_ref().unwrap();
        let nu = s.budget_multiplier.expect("a multiplier");
        let active = &got.report.active;
        if binding {
            assert!(
                (active.budget_l1 || active.budget_l2) && nu > 0.0,
                "{:?}",
                got.report
            );
            assert!(s.solves > 1);
        } else {
            assert!(nu == 0.0 && s.solves == 1, "{s:?}");
        }
    }

    /// An L1 budget by the multiplier search on the route's penalty: with a box, with a box
    /// and neighbour limits, with stuck and tied patches, and slack (no search): each against
    /// the plain clarabel problem with the budget's auxiliaries, to 1e-7, every constraint
    /// met.
    #[test]
    fn the_splitting_route_takes_an_l1_budget_by_its_multiplier() {
        let base = Constraints::default();
        let mut cases = vec![(
            6,
            false,
            Constraints {
                amplitude_max: Some(2.0),
                ..base.clone()
            },
            0.4,
        )];
        cases.extend(budget_cases(&base));
        for (d, dimples, c, share) in cases {
            let op = operator(d, dimples);
            let spent: f64 = plain(&op, &c).1.iter().map(|v| v.abs()).sum();
            let c = Constraints {
                budget_l1: Some(share * spent),
                ..c
            };
            budget_answers_the_plain_problem(&op, &c, share < 1.0, 1e-7);
        }
    }

    #[test]
    fn the_splitting_route_refuses_what_it_does_not_take_above_the_dense_size() {
        // 81 x 81 = 6561 unknowns: above the dense routes
        let grid = PatchGrid::square(81);
        let sums = crate::problem::spectral::Sums {
            modes: 0,
            numer: vec![1.0; grid.len()],
            denom: vec![1.0; grid.len()],
            kappa_sq: 0.0,
            t_sq: 0.0,
            held_numer: vec![],
            held_denom: vec![],
        };
        let op = SpectralQuadratic::new(&grid, &sums, 1.0, 1.0, 1.0);
        let cases = [
            (
                Constraints {
                    amplitude_max: Some(1.0),
                    budget_l1: Some(10.0),
                    budget_l2: Some(10.0),
                    ..Constraints::default()
                },
                "one budget at a time",
            ),
            (
                Constraints {
                    neighbour_max: Some(1.0),
                    ..Constraints::default()
                },
                "finite bounds",
            ),
        ];
        for (c, why) in cases {
            let (lo, hi) = c.bounds();
            let l = Limits::new(&grid, &c, 1.0, "", lo, hi, &[], false).unwrap();
            let e = solve(&op, &l, opts()).err().expect("refused").to_string();
            assert!(e.contains(why) && e.contains("6561"), "{e}");
        }
        // a free shared field is fixed at its bound where that loses nothing; with patches
        // stuck at two values it cannot be, and the splitting route refuses it
        let c = Constraints {
            amplitude_max: Some(1.0),
            stuck: vec![(0, 0, 0.5), (1, 1, -0.5)],
            ..Constraints::default()
        };
        let l = Limits::new(&grid, &c, 1.0, "", -1.0, 1.0, &[], true).unwrap();
        let e = solve(&op, &l, opts()).err().expect("refused").to_string();
        assert!(e.contains("fixed field") && e.contains("6559"), "{e}");
    }

    #[test]
    fn the_full_qp_route_answers_the_active_set_route() {
        let op = operator(8, false);
        let c = Constraints {
            amplitude_max: Some(9.0),
            ..Constraints::default()
        };
        let (lo, hi) = c.bounds();
        let l = Limits::new(&op.grid, &c, 1.0, "", lo, hi, &[], false).unwrap();
        let a = solve(&op, &l, opts()).unwrap();
        let b = solve(
            &op,
            &l,
            SolveOptions {
                active_set: false,
                ..opts()
            },
        )
        .unwrap();
        assert_eq!(
            (a.report.route, b.report.route),
            (Route::ActiveSet, Route::Conic)
        );
        let (fa, fb) = (a.report.objective, b.report.objective);
        assert!(((fa - fb) / fb).abs() < 1e-7, "{fa} vs {fb}");
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 24, rng_seed: proptest::test_runner::RngSeed::Fixed(5), ..ProptestConfig::default() })]
        /// A looser limit never costs error, and no limit beats the unconstrained optimum.
        #[test]
        fn looser_limits_never_cost_error(bound in 1.0f64..30.0, delta in 0.5f64..10.0, kind in 0usize..3) {
            let op = operator(5, false);
            let make = |s: f64| match kind {
                0 => Constraints { amplitude_max: Some(bound * s), ..Constraints::default() },
                1 => Constraints { neighbour_max: Some(delta * s), ..Constraints::default() },
                _ => Constraints { budget_l2: Some(100.0 * bound * s), ..Constraints::default() },
            };
            let tight = ours(&op, &make(1.0)).report.objective;
            let loose = ours(&op, &make(1.5)).report.objective;
            let free = op.objective(&op.minimiser());
            prop_assert!(loose <= tight * (1.0 + 1e-7) + 1e-12, "{loose} > {tight}");
            prop_assert!(free <= loose * (1.0 + 1e-7) + 1e-12, "{free} > {loose}");
        }
    }
}
