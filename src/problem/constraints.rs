//! What real hardware imposes on a design: bounds, neighbour limits, budgets, stuck and tied
//! patches.
//!
//! For amplitudes $a$ (a plain design) or per-patch hardware values $v$ (a scene: fields in
//! V/m or zeta potentials in V), the constraints are
//! - bounds $a_{\min}\le a_i\le a_{\max}$ (`amplitude_max` alone means $|a_i|\le a_{\max}$);
//! - neighbour limits $|a_i - a_j|\le\delta$ over edge-adjacent pairs in $x$ and $y$ (and the
//!   diagonal pairs with `neighbour_diagonal`);
//! - budgets $\sum_i|a_i|\le P_1$ and $\sum_i a_i^2\le P_2$ (a second-order cone);
//! - stuck patches $a_i = v_i$ and tied groups sharing one amplitude, which remove unknowns.
//!
//! Rows and columns are those of `amplitudes.csv` (row 0 the top row, column 0 the left).
//! Every conflict that makes the set empty before any solve (a stuck value outside its bounds,
//! two stuck values in one tied group, stuck neighbours further apart than $\delta$, stuck
//! patches that already spend more than a budget) is refused with one line naming it.

use serde::{Deserialize, Serialize};

use crate::error::{invalid, Result};
use crate::model::patches::PatchGrid;

/// The hardware's limits on a design (module docs); the default constrains nothing.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[non_exhaustive]
pub struct Constraints {
    /// Lower bound on every amplitude.
    pub amplitude_min: Option<f64>,
    /// Upper bound on every amplitude; alone, $|a_i|\le$ it.
    pub amplitude_max: Option<f64>,
    /// $|a_i - a_j|\le\delta$ over edge-adjacent patches.
    pub neighbour_max: Option<f64>,
    /// The neighbour limit also binds diagonal pairs.
    #[serde(default)]
    pub neighbour_diagonal: bool,
    /// $\sum_i|a_i|\le P_1$.
    pub budget_l1: Option<f64>,
    /// $\sum_i a_i^2\le P_2$.
    pub budget_l2: Option<f64>,
    /// `(row, col, value)`: patches stuck at a value.
    #[serde(default)]
    pub stuck: Vec<(usize, usize, f64)>,
    /// Groups of `[row, col]` patches wired together (one amplitude per group).
    #[serde(default)]
    pub tied: Vec<Vec<[usize; 2]>>,
}

impl Constraints {
    /// Whether anything is constrained.
    pub fn is_empty(&self) -> bool {
        self.amplitude_min.is_none()
            && self.amplitude_max.is_none()
            && self.neighbour_max.is_none()
            && self.budget_l1.is_none()
            && self.budget_l2.is_none()
            && self.stuck.is_empty()
            && self.tied.is_empty()
    }

    /// The bounds $[a_{\min}, a_{\max}]$ (infinite where absent).
    pub fn bounds(&self) -> (f64, f64) {
        match (self.amplitude_min, self.amplitude_max) {
            (None, None) => (f64::NEG_INFINITY, f64::INFINITY),
            (Some(lo), None) => (lo, f64::INFINITY),
            (None, Some(hi)) => (-hi, hi),
            (Some(lo), Some(hi)) => (lo, hi),
        }
    }

    /// Checks every value on `grid` (the conflicts between them are checked when the
    /// problem is reduced for a solve).
    pub fn validate(&self, grid: &PatchGrid) -> Result<()> {
        for (name, v) in [
            ("amplitude_min", self.amplitude_min),
            ("amplitude_max", self.amplitude_max),
        ] {
            if let Some(v) = v {
                if !v.is_finite() {
                    return Err(invalid(format!("{name} must be finite (got {v})")));
                }
            }
        }
        if let (None, Some(hi)) = (self.amplitude_min, self.amplitude_max) {
            if hi < 0.0 {
                return Err(invalid(format!(
                    "amplitude_max alone bounds |a|: it must not be negative (got {hi})"
                )));
            }
        }
        let (lo, hi) = self.bounds();
        if lo > hi {
            return Err(invalid(format!(
                "amplitude_min ({lo}) exceeds amplitude_max ({hi}): no amplitude fits"
            )));
        }
        if let Some(d) = self.neighbour_max {
            if !(d.is_finite() && d >= 0.0) {
                return Err(invalid(format!(
                    "neighbour_max must be finite and non-negative (got {d})"
                )));
            }
        }
        if self.neighbour_diagonal && self.neighbour_max.is_none() {
            return Err(invalid("neighbour_diagonal needs neighbour_max"));
        }
        for (name, v) in [("budget_l1", self.budget_l1), ("budget_l2", self.budget_l2)] {
            if let Some(v) = v {
                if !(v.is_finite() && v >= 0.0) {
                    return Err(invalid(format!(
                        "{name} must be finite and non-negative (got {v})"
                    )));
                }
            }
        }
        for (row, col, v) in &self.stuck {
            on_grid(grid, *row, *col, "stuck patch")?;
            if !v.is_finite() {
                return Err(invalid(format!(
                    "stuck patch [{row}, {col}] has a non-finite value ({v})"
                )));
            }
        }
        for group in &self.tied {
            if group.len() < 2 {
                return Err(invalid(format!(
                    "a tied group needs at least two patches (got {group:?})"
                )));
            }
            for [row, col] in group {
                on_grid(grid, *row, *col, "tied patch")?;
            }
        }
        Ok(())
    }
}

fn on_grid(grid: &PatchGrid, row: usize, col: usize, what: &str) -> Result<()> {
    if row >= grid.ny || col >= grid.nx {
        return Err(invalid(format!(
            "{what} [{row}, {col}] is off the {} x {} grid (rows 0..{}, columns 0..{})",
            grid.nx, grid.ny, grid.ny, grid.nx
        )));
    }
    Ok(())
}

/// Which limit holds a patch at the answer (`electrodes.csv`, `status`): the first that
/// applies of dead, stuck, at a bound, at a neighbour limit, tied, under a binding budget.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PatchStatus {
    /// Nothing holds it.
    #[default]
    Free,
    /// At its lower bound.
    Lower,
    /// At its upper bound.
    Upper,
    /// A dead patch, held at zero.
    Dead,
    /// Stuck at a value.
    Stuck,
    /// Wired to other patches (one value for the group), at no bound.
    Tied,
    /// In a neighbour pair at $|a_i - a_j| = \delta$.
    Neighbour,
    /// Free of the above while a budget binds.
    Budget,
}

impl PatchStatus {
    /// The name in `electrodes.csv`.
    pub fn name(self) -> &'static str {
        match self {
            PatchStatus::Free => "free",
            PatchStatus::Lower => "lower",
            PatchStatus::Upper => "upper",
            PatchStatus::Dead => "dead",
            PatchStatus::Stuck => "stuck",
            PatchStatus::Tied => "tied",
            PatchStatus::Neighbour => "neighbour",
            PatchStatus::Budget => "budget",
        }
    }
}

/// Patch index $qD_x + p$ of a `[row, col]` in the amplitudes.csv layout.
pub(crate) fn index_of(grid: &PatchGrid, row: usize, col: usize) -> usize {
    (grid.ny - 1 - row) * grid.nx + col
}

/// `[row, col]` of patch index $qD_x + p$.
pub(crate) fn cell_of(grid: &PatchGrid, i: usize) -> [usize; 2] {
    [grid.ny - 1 - i / grid.nx, i % grid.nx]
}

/// Parses `row,col,value` (the CLI's `--stuck`).
pub fn parse_stuck(s: &str) -> Result<(usize, usize, f64)> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    let bad = || invalid(format!("--stuck wants row,col,value (got '{s}')"));
    if parts.len() != 3 {
        return Err(bad());
    }
    Ok((
        parts[0].parse().map_err(|_| bad())?,
        parts[1].parse().map_err(|_| bad())?,
        parts[2].parse().map_err(|_| bad())?,
    ))
}

/// Parses `row,col:row,col:…` (the CLI's `--tie`).
pub fn parse_tie(s: &str) -> Result<Vec<[usize; 2]>> {
    let bad = || invalid(format!("--tie wants row,col:row,col:... (got '{s}')"));
    s.split(':')
        .map(|cell| {
            let rc: Vec<&str> = cell.split(',').map(str::trim).collect();
            if rc.len() != 2 {
                return Err(bad());
            }
            Ok([
                rc[0].parse().map_err(|_| bad())?,
                rc[1].parse().map_err(|_| bad())?,
            ])
        })
        .collect()
}

/// The constraints in the solver's unknowns $x = v/\alpha$ (module docs of
/// [`crate::solvers::constrained`]). With `homogeneous` (a scene whose shared field is free) every
/// constant is multiplied by the field fraction $e\in[0, 1]$.
#[derive(Clone, Debug)]
pub(crate) struct Limits {
    pub grid: PatchGrid,
    pub lo: f64,
    pub hi: f64,
    pub neighbour: Option<f64>,
    pub diagonal: bool,
    pub l1: Option<f64>,
    pub l2: Option<f64>,
    /// (patch index, value), sorted by index, one entry per patch.
    pub stuck: Vec<(usize, f64)>,
    pub tied: Vec<Vec<usize>>,
    pub homogeneous: bool,
    /// $v = \alpha x$: for messages in the user's units.
    pub alpha: f64,
    /// The user's unit ("" for amplitudes).
    pub unit: &'static str,
    /// Dead patches (indices, sorted): stuck at zero, told apart from the user's stuck ones.
    pub dead: Vec<usize>,
}

/// The unknowns left once stuck and tied patches are taken out.
#[derive(Clone, Debug)]
pub(crate) struct Reduction {
    /// The unknown of each patch, or `None` for a constant (stuck) patch.
    pub unknown: Vec<Option<usize>>,
    /// The constant of each stuck patch (0 elsewhere), times $e$ when homogeneous.
    pub constant: Vec<f64>,
    /// The patches of each unknown.
    pub groups: Vec<Vec<usize>>,
}

impl Limits {
    /// The limits of `c` for values $v = \alpha x$, with `dead` patches (indices) stuck at 0
    /// and the box `(lo, hi)` in the unknowns $x$.
    #[allow(clippy::too_many_arguments)]
    #[expect(
        clippy::float_cmp,
        reason = "two stuck values of one patch conflict unless they are the same number"
    )]
    pub fn new(
        grid: &PatchGrid,
        c: &Constraints,
        alpha: f64,
        unit: &'static str,
        lo: f64,
        hi: f64,
        dead: &[usize],
        homogeneous: bool,
    ) -> Result<Limits> {
        c.validate(grid)?;
        let a = alpha.abs();
        if !(a.is_finite() && a > 0.0) {
            return Err(invalid(format!(
                "the unit scale {alpha} of the constraints is not finite and non-zero"
            )));
        }
        let mut stuck: Vec<(usize, f64)> = dead.iter().map(|&i| (i, 0.0)).collect();
        stuck.extend(
            c.stuck
                .iter()
                .map(|(r, col, v)| (index_of(grid, *r, *col), v / alpha)),
        );
        stuck.sort_by_key(|s| s.0);
        let mut dedup: Vec<(usize, f64)> = Vec::with_capacity(stuck.len());
        for (i, v) in stuck {
            match dedup.last() {
                Some(&(j, w)) if j == i => {
                    if w != v {
                        let [r, col] = cell_of(grid, i);
                        return Err(invalid(format!(
                            "patch [{r}, {col}] is stuck at two values ({} and {}{unit})",
                            w * alpha,
                            v * alpha
                        )));
                    }
                }
                _ => dedup.push((i, v)),
            }
        }
        Ok(Limits {
            grid: *grid,
            lo,
            hi,
            neighbour: c.neighbour_max.map(|d| d / a),
            diagonal: c.neighbour_diagonal,
            l1: c.budget_l1.map(|p| p / a),
            l2: c.budget_l2.map(|p| p / (a * a)),
            stuck: dedup,
            tied: c
                .tied
                .iter()
                .map(|g| g.iter().map(|[r, col]| index_of(grid, *r, *col)).collect())
                .collect(),
            homogeneous,
            alpha,
            unit,
            dead: {
                let mut d = dead.to_vec();
                d.sort_unstable();
                d.dedup();
                d
            },
        })
    }

    /// These limits with the shared field fixed at its bound, when that loses nothing: a
    /// free field whose limits admit a uniform value $x = c\mathbf 1$ (in the box, equal to
    /// every stuck value, within both budgets; neighbour limits and ties always admit it).
    /// A uniform value moves nothing (every x-row constant: the gauge), so with the feasible
    /// set $eC$ at field fraction $e$, $ey + (1 - e)c\mathbf 1\in C$ deforms the sheet as
    /// $ey$ does, and $e = 1$ is optimal ([`crate::solvers::constrained`]).
    #[expect(
        clippy::float_cmp,
        reason = "a uniform value must equal every stuck value, which are copies of the user's"
    )]
    pub fn at_full_field(&self) -> Option<Limits> {
        if !self.homogeneous {
            return None;
        }
        // the uniform value of least magnitude the box allows, or the stuck patches' one
        let c = match self.stuck.first() {
            Some(&(_, v)) => v,
            None if self.lo > 0.0 => self.lo,
            None if self.hi < 0.0 => self.hi,
            None => 0.0,
        };
        let n = self.grid.len() as f64;
        let admits = c >= self.lo
            && c <= self.hi
            && self.stuck.iter().all(|(_, v)| *v == c)
            && self.l1.is_none_or(|p| n * c.abs() <= p)
            && self.l2.is_none_or(|p| n * c * c <= p);
        admits.then(|| Limits {
            homogeneous: false,
            ..self.clone()
        })
    }

    /// Whether only the box (and stuck or tied patches) constrain the unknowns.
    pub fn box_only(&self) -> bool {
        self.neighbour.is_none() && self.l1.is_none() && self.l2.is_none()
    }

    /// Whether the box is finite.
    pub fn bounded(&self) -> bool {
        self.lo.is_finite() && self.hi.is_finite()
    }

    /// Edge-adjacent (and with `diagonal`, diagonal) pairs of patch indices.
    pub fn pairs(&self) -> Vec<(usize, usize)> {
        let (dx, dy) = (self.grid.nx, self.grid.ny);
        let mut out = Vec::new();
        for q in 0..dy {
            for p in 0..dx {
                let i = q * dx + p;
                if p + 1 < dx {
                    out.push((i, i + 1));
                }
                if q + 1 < dy {
                    out.push((i, i + dx));
                }
                if self.diagonal && p + 1 < dx && q + 1 < dy {
                    out.push((i, i + dx + 1));
                    out.push((i + 1, i + dx));
                }
            }
        }
        out
    }

    fn user(&self, x: f64) -> String {
        format!("{}{}", x * self.alpha, self.unit)
    }

    /// Takes stuck and tied patches out (module docs), refusing an empty set.
    #[expect(
        clippy::float_cmp,
        reason = "tied patches stuck at two values conflict unless they are the same number"
    )]
    pub fn reduce(&self) -> Result<Reduction> {
        let find = find_root;
        let grid = &self.grid;
        let n = grid.len();
        // union-find over the tied groups
        let mut parent: Vec<usize> = (0..n).collect();
        for g in &self.tied {
            for w in g.windows(2) {
                let (a, b) = (find(&mut parent, w[0]), find(&mut parent, w[1]));
                if a != b {
                    parent[a.max(b)] = a.min(b);
                }
            }
        }
        let roots: Vec<usize> = (0..n).map(|i| find(&mut parent, i)).collect();
        // a stuck value spreads over its group
        let mut value: Vec<Option<(f64, usize)>> = vec![None; n];
        for &(i, v) in &self.stuck {
            let r = roots[i];
            match value[r] {
                Some((w, j)) if w != v => {
                    let (a, b) = (cell_of(grid, j), cell_of(grid, i));
                    return Err(invalid(format!(
                        "patches {a:?} and {b:?} are tied together but stuck at different values ({} and {})",
                        self.user(w),
                        self.user(v)
                    )));
                }
                _ => value[r] = Some((v, i)),
            }
        }
        let (lo, hi) = (self.lo, self.hi);
        let mut unknown = vec![None; n];
        let mut constant = vec![0.0; n];
        let mut groups: Vec<Vec<usize>> = Vec::new();
        let mut id_of_root: Vec<Option<usize>> = vec![None; n];
        for i in 0..n {
            let r = roots[i];
            if let Some((v, j)) = value[r] {
                if !(lo <= v && v <= hi) {
                    let [row, col] = cell_of(grid, j);
                    // in the user's units, low to high (a negative scale flips them)
                    let (a, b) = (lo * self.alpha, hi * self.alpha);
                    return Err(invalid(format!(
                        "patch [{row}, {col}] is stuck at {}, outside the bounds [{}{u}, {}{u}]",
                        self.user(v),
                        a.min(b),
                        a.max(b),
                        u = self.unit
                    )));
                }
                constant[i] = v;
            } else {
                let k = *id_of_root[r].get_or_insert_with(|| {
                    groups.push(Vec::new());
                    groups.len() - 1
                });
                unknown[i] = Some(k);
                groups[k].push(i);
            }
        }
        if let Some(d) = self.neighbour {
            for (i, j) in self.pairs() {
                if unknown[i].is_none()
                    && unknown[j].is_none()
                    && (constant[i] - constant[j]).abs() > d * (1.0 + 1e-12)
                {
                    let (a, b) = (cell_of(grid, i), cell_of(grid, j));
                    return Err(invalid(format!(
                        "neighbouring patches {a:?} and {b:?} are stuck {} apart, more than neighbour_max = {}",
                        self.user((constant[i] - constant[j]).abs()),
                        self.user(d)
                    )));
                }
            }
        }
        let fixed: Vec<f64> = (0..n)
            .filter(|i| unknown[*i].is_none())
            .map(|i| constant[i])
            .collect();
        if let Some(p) = self.l1 {
            let used: f64 = fixed.iter().map(|v| v.abs()).sum();
            if used > p * (1.0 + 1e-12) {
                return Err(invalid(format!(
                    "budget_l1 = {} is below the sum of |value| = {} that the stuck patches already use",
                    self.user(p),
                    self.user(used)
                )));
            }
        }
        if let Some(p) = self.l2 {
            let used: f64 = fixed.iter().map(|v| v * v).sum();
            if used > p * (1.0 + 1e-12) {
                let a2 = self.alpha * self.alpha;
                return Err(invalid(format!(
                    "budget_l2 = {}{} is below the sum of value^2 = {}{} that the stuck patches already use",
                    p * a2,
                    sq_unit(self.unit),
                    used * a2,
                    sq_unit(self.unit)
                )));
            }
        }
        Ok(Reduction {
            unknown,
            constant,
            groups,
        })
    }
}

/// The root of `i` in a union-find forest (`parent[r] == r` at a root), halving the path.
pub(crate) fn find_root(parent: &mut [usize], mut i: usize) -> usize {
    while parent[i] != i {
        parent[i] = parent[parent[i]];
        i = parent[i];
    }
    i
}

fn sq_unit(unit: &str) -> String {
    if unit.is_empty() {
        String::new()
    } else {
        format!(" ({})^2", unit.trim())
    }
}

impl Reduction {
    /// Each patch's bounds: `[lo, hi]`, or its one value where it is fixed (stuck or dead).
    pub fn patch_bounds(&self, lo: f64, hi: f64) -> (Vec<f64>, Vec<f64>) {
        self.unknown
            .iter()
            .zip(&self.constant)
            .map(|(k, c)| if k.is_none() { (*c, *c) } else { (lo, hi) })
            .unzip()
    }

    /// Number of unknowns.
    pub fn len(&self) -> usize {
        self.groups.len()
    }

    /// The patch values of unknowns `u` (with field fraction `e`).
    pub fn expand(&self, u: &[f64], e: f64) -> Vec<f64> {
        self.unknown
            .iter()
            .zip(&self.constant)
            .map(|(k, c)| match k {
                Some(k) => u[*k],
                None => c * e,
            })
            .collect()
    }

    /// The unknowns nearest to patch values `x` in least squares: each group's mean (the
    /// inverse of [`Reduction::expand`] on values it can give).
    pub fn restrict(&self, x: &[f64]) -> Vec<f64> {
        self.groups
            .iter()
            .map(|g| g.iter().map(|&i| x[i]).sum::<f64>() / g.len().max(1) as f64)
            .collect()
    }

    /// Number of stuck patches.
    pub fn stuck(&self) -> usize {
        self.unknown.iter().filter(|k| k.is_none()).count()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn limits(c: &Constraints) -> Result<Reduction> {
        let grid = PatchGrid::square(4);
        let (lo, hi) = c.bounds();
        Limits::new(&grid, c, 1.0, "", lo, hi, &[], false)?.reduce()
    }

    #[test]
    #[expect(
        clippy::float_cmp,
        reason = "stuck values are copied into the reduction, not computed"
    )]
    fn ties_merge_and_stuck_values_spread_over_their_group() {
        let c = Constraints {
            tied: vec![
                vec![[0, 0], [0, 1]],
                vec![[0, 1], [1, 1]],
                vec![[3, 3], [2, 3]],
            ],
            stuck: vec![(2, 3, 0.5), (2, 3, 0.5)],
            ..Constraints::default()
        };
        let r = limits(&c).unwrap();
        // 16 patches: one group of 3, one stuck pair (2 constants), 11 singletons
        assert_eq!(r.len(), 12);
        assert_eq!(r.stuck(), 2);
        let grid = PatchGrid::square(4);
        let k = r.unknown[index_of(&grid, 0, 0)];
        assert!(k.is_some());
        assert_eq!(r.unknown[index_of(&grid, 1, 1)], k);
        assert_eq!(r.constant[index_of(&grid, 3, 3)], 0.5);
        let a = r.expand(&[2.0; 12], 1.0);
        assert_eq!(a[index_of(&grid, 3, 3)], 0.5);
        assert_eq!(a[index_of(&grid, 0, 1)], 2.0);
    }

    #[test]
    fn conflicts_are_refused_with_a_line_naming_them() {
        let cases: Vec<(Constraints, &str)> = vec![
            (
                Constraints {
                    amplitude_max: Some(1.0),
                    stuck: vec![(0, 0, 2.0)],
                    ..Constraints::default()
                },
                "outside the bounds",
            ),
            (
                Constraints {
                    stuck: vec![(0, 0, 1.0), (0, 1, -1.0)],
                    tied: vec![vec![[0, 0], [0, 1]]],
                    ..Constraints::default()
                },
                "stuck at different values",
            ),
            (
                Constraints {
                    stuck: vec![(0, 0, 1.0), (0, 0, 2.0)],
                    ..Constraints::default()
                },
                "stuck at two values",
            ),
            (
                Constraints {
                    neighbour_max: Some(0.5),
                    stuck: vec![(0, 0, 1.0), (0, 1, 0.0)],
                    ..Constraints::default()
                },
                "neighbour_max",
            ),
            (
                Constraints {
                    budget_l1: Some(1.0),
                    stuck: vec![(0, 0, 0.75), (2, 1, -0.75)],
                    ..Constraints::default()
                },
                "budget_l1",
            ),
            (
                Constraints {
                    budget_l2: Some(0.5),
                    stuck: vec![(0, 0, 0.75)],
                    ..Constraints::default()
                },
                "budget_l2",
            ),
            (
                Constraints {
                    amplitude_min: Some(1.0),
                    amplitude_max: Some(0.5),
                    ..Constraints::default()
                },
                "exceeds",
            ),
            (
                Constraints {
                    stuck: vec![(4, 0, 0.0)],
                    ..Constraints::default()
                },
                "off the 4 x 4 grid",
            ),
            (
                Constraints {
                    tied: vec![vec![[1, 1]]],
                    ..Constraints::default()
                },
                "at least two",
            ),
        ];
        for (c, want) in cases {
            let e = limits(&c).expect_err(want).to_string();
            assert!(e.contains(want), "{e} lacks '{want}'");
            assert!(!e.contains('\n'));
        }
    }

    #[test]
    fn cli_forms_parse_and_bad_ones_are_refused() {
        assert_eq!(parse_stuck("3, 4,-0.5").unwrap(), (3, 4, -0.5));
        assert_eq!(parse_tie("0,1:2,3").unwrap(), vec![[0, 1], [2, 3]]);
        for bad in ["3,4", "a,b,c", "1,2,3,4"] {
            assert!(parse_stuck(bad).is_err());
        }
        for bad in ["0,1:2", "x,1:2,3"] {
            assert!(parse_tie(bad).is_err());
        }
    }

    #[test]
    fn pairs_count_edges_and_diagonals() {
        let grid = PatchGrid::new(3, 2);
        let c = Constraints {
            neighbour_max: Some(1.0),
            ..Constraints::default()
        };
        let l = Limits::new(&grid, &c, 1.0, "", -1.0, 1.0, &[], false).unwrap();
        assert_eq!(l.pairs().len(), 2 * 2 + 3);
        let c = Constraints {
            neighbour_diagonal: true,
            ..c
        };
        let l = Limits::new(&grid, &c, 1.0, "", -1.0, 1.0, &[], false).unwrap();
        assert_eq!(l.pairs().len(), 7 + 2 * 2);
    }
}
