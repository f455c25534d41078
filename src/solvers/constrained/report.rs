//! What a constrained solve reports: the route that answered, what binds at the answer,
//! and the route's own report (`report.json`, `constraints`).

use serde::Serialize;

use crate::solvers::kernels::QpStatus;
use crate::solvers::qp::ActiveSetReport;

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
    /// The answering route's own account (in `report.json` as `active_set`, `splitting`
    /// and `weighted_active_set`, the one that ran given, the others null).
    #[serde(flatten)]
    pub detail: RouteDetail,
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

/// The account of the route that answered, where it keeps one.
#[derive(Clone, Debug, Default)]
#[non_exhaustive]
pub enum RouteDetail {
    /// A route with no account of its own (the closed forms, the conic route).
    #[default]
    None,
    /// The active-set route's.
    ActiveSet(ActiveSetReport),
    /// The splitting route's.
    Splitting(crate::solvers::splitting::SplittingReport),
    /// The weighted active-set route's.
    WeightedActiveSet(crate::solvers::face::FaceReport),
}

impl serde::Serialize for RouteDetail {
    /// As three keys, `active_set`, `splitting` and `weighted_active_set`, the route's own
    /// given and the others null (the shape `report.json` has always had).
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        let mut map = serializer.serialize_map(Some(3))?;
        map.serialize_entry("active_set", &self.active_set())?;
        map.serialize_entry("splitting", &self.splitting())?;
        map.serialize_entry("weighted_active_set", &self.weighted_active_set())?;
        map.end()
    }
}

impl RouteDetail {
    /// The active-set route's account, when it answered.
    pub fn active_set(&self) -> Option<&ActiveSetReport> {
        match self {
            RouteDetail::ActiveSet(r) => Some(r),
            _ => None,
        }
    }

    /// The splitting route's account, when it answered.
    pub fn splitting(&self) -> Option<&crate::solvers::splitting::SplittingReport> {
        match self {
            RouteDetail::Splitting(r) => Some(r),
            _ => None,
        }
    }

    /// The weighted active-set route's account, when it answered.
    pub fn weighted_active_set(&self) -> Option<&crate::solvers::face::FaceReport> {
        match self {
            RouteDetail::WeightedActiveSet(r) => Some(r),
            _ => None,
        }
    }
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
