//! The hardware-sensible representative of a constrained design: among the designs that
//! deform the sheet identically, the one of least norm.
//!
//! On the full tiling the x-factors of one x-row telescope, $\sum_p X_p(m) = 0$
//! ([`crate::model::patches`]), so adding a constant $c_r$ to every patch of x-row $r$
//! changes no deformation (the gauge of §5, rank $A = D^2 - D$). Every objective here, plain
//! or weighted, sees only the deformation, so a constrained solve returns some member
//! $x + Gc$ of a family of equal objective, and an interior-point or splitting route is
//! free to return one whose rows carry offsets that the hardware pays for (a field along
//! a whole row, volts across its chain) and the sheet does not feel. This step picks
//! $$\min_c \\|x + Gc\\|_2^2 = \sum_r \big(n_r c_r^2 + 2c_r s_r\big) + \\|x\\|^2
//!   \quad\text{subject to every limit on } x + Gc,$$
//! $n_r$ the patches and $s_r = \sum_{i\in r} x_i$ of row class $r$ (rows joined by a tied
//! group across rows share one $c$; a row holding a stuck or dead patch keeps $c_r = 0$).
//! - **Bounds alone** (and ties): separable, $c_r = \mathrm{clamp}(-s_r/n_r,\ [\ell - \min_r x,\ u - \max_r x])$,
//!   the exact least-norm representative. A design where no bound binds thus comes back
//!   with every x-row summing to zero: the unbounded minimum-norm design.
//! - **Neighbour limits** couple adjacent rows through $c_r - c_{r'}\in[-\delta - \min d,\ \delta - \max d]$
//!   over their pairs' differences $d = x_i - x_j$: a QP in the row classes alone
//!   (clarabel, a few $D_y$ unknowns), then scaled back along the segment from $c = 0$
//!   (feasible) to the largest step every limit admits exactly.
//! - **An L1 budget** $\sum|x_i + c_r|\le P_1$ is convex in $c$: the same step back, by
//!   bisection, then row-by-row descent sweeps, each row moved to the point of its
//!   feasible interval nearest its own minimiser.
//! - **An L2 budget** needs nothing: the representative's norm is at most the design's.
//!
//! The objective does not move (the report's objective is measured after this step).

use serde::Serialize;

use crate::problem::constraints::{Limits, Reduction};

/// How the representative was chosen (`report.json`, `constraints.gauge.route`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum GaugeRoute {
    /// Every row class was fixed (stuck or dead patches in each): nothing to choose.
    Fixed,
    /// The separable closed form (bounds and ties): exactly the least-norm design.
    Closed,
    /// The QP in the row classes (neighbour limits): least norm to clarabel's tolerance.
    Qp,
    /// A feasible descent (an L1 budget, or a QP answer scaled back to feasibility): no
    /// single row can lower the norm further, not certified least norm.
    Descent,
}

/// What the gauge step did (`report.json`, `constraints.gauge`).
#[derive(Clone, Debug, Serialize)]
pub struct GaugeReport {
    /// How the representative was chosen.
    pub route: GaugeRoute,
    /// Row classes (x-rows, joined by ties across rows) free to shift.
    pub free_rows: usize,
    /// Row classes whose shift is not zero.
    pub rows_shifted: usize,
    /// The largest |shift| of a row, in the constraints' unit.
    pub largest_shift: f64,
    /// $\\|x\\|_2$ of the route's answer, in the constraints' unit.
    pub norm_before: f64,
    /// $\\|x\\|_2$ of the representative returned.
    pub norm_after: f64,
}

/// Descent sweeps at most (each row once per sweep).
const SWEEPS: usize = 200;

/// Row classes of the grid: a class per x-row, joined by tied groups across rows; `None`
/// for a class fixed by a stuck or dead patch.
struct Classes {
    /// Class of each row.
    of_row: Vec<usize>,
    /// Whether each class may shift.
    free: Vec<bool>,
    count: usize,
}

fn classes(limits: &Limits, red: &Reduction) -> Classes {
    let (nx, ny) = (limits.grid.nx, limits.grid.ny);
    let mut parent: Vec<usize> = (0..ny).collect();
    let find = crate::problem::constraints::find_root;
    for g in red.groups.iter().filter(|g| g.len() > 1) {
        for w in g.windows(2) {
            let (a, b) = (find(&mut parent, w[0] / nx), find(&mut parent, w[1] / nx));
            if a != b {
                parent[a.max(b)] = a.min(b);
            }
        }
    }
    let mut id = vec![usize::MAX; ny];
    let mut of_row = vec![0; ny];
    let mut count = 0;
    for (r, class) in of_row.iter_mut().enumerate() {
        let root = find(&mut parent, r);
        if id[root] == usize::MAX {
            id[root] = count;
            count += 1;
        }
        *class = id[root];
    }
    let mut free = vec![true; count];
    for (i, k) in red.unknown.iter().enumerate() {
        if k.is_none() {
            free[of_row[i / nx]] = false;
        }
    }
    Classes {
        of_row,
        free,
        count,
    }
}

/// Moves `x` (a feasible answer of `limits`, shared-field fraction `e`) to its least-norm
/// representative in the gauge (module docs).
pub(crate) fn least_norm(x: &mut [f64], e: f64, limits: &Limits, red: &Reduction) -> GaugeReport {
    let scale = if limits.homogeneous { e } else { 1.0 };
    let unit = limits.alpha.abs();
    let norm = |x: &[f64]| x.iter().map(|v| v * v).sum::<f64>().sqrt() * unit;
    let norm_before = norm(x);
    let nx = limits.grid.nx;
    let cl = classes(limits, red);
    let k = cl.count;
    let class_of = |i: usize| cl.of_row[i / nx];
    let (lo, hi) = (
        (limits.lo * scale).min(limits.hi * scale),
        (limits.lo * scale).max(limits.hi * scale),
    );
    // per class: patches, sum, extremes
    let mut n = vec![0.0; k];
    let mut s = vec![0.0; k];
    let mut min = vec![f64::INFINITY; k];
    let mut max = vec![f64::NEG_INFINITY; k];
    for (i, &v) in x.iter().enumerate() {
        let c = class_of(i);
        n[c] += 1.0;
        s[c] += v;
        min[c] = min[c].min(v);
        max[c] = max[c].max(v);
    }
    // the box's interval for each class (0 inside it: x is feasible, to rounding)
    let interval: Vec<(f64, f64)> = (0..k)
        .map(|c| {
            if cl.free[c] {
                ((lo - min[c]).min(0.0), (hi - max[c]).max(0.0))
            } else {
                (0.0, 0.0)
            }
        })
        .collect();
    let free_rows = cl.free.iter().filter(|f| **f).count();
    let own = |c: usize| (-s[c] / n[c]).clamp(interval[c].0, interval[c].1);
    let mut shift = vec![0.0; k];
    let route = if free_rows == 0 {
        GaugeRoute::Fixed
    } else if limits.neighbour.is_none() && limits.l1.is_none() {
        for (c, v) in shift.iter_mut().enumerate() {
            *v = own(c);
        }
        GaugeRoute::Closed
    } else {
        let pairs = limits
            .neighbour
            .map(|d| class_pairs(x, limits, &class_of, d * scale))
            .unwrap_or_default();
        let l1 = limits.l1.map(|p| p * scale);
        let qp = if pairs.is_empty() {
            None
        } else {
            class_qp(&n, &s, &interval, &cl.free, &pairs)
        };
        let solved = qp.is_some();
        let candidate = qp.unwrap_or_else(|| (0..k).map(own).collect());
        let theta = step_back(x, &class_of, &candidate, &interval, &pairs, l1);
        for (v, c) in shift.iter_mut().zip(&candidate) {
            *v = theta * c;
        }
        let exact = solved && theta >= 1.0 && l1.is_none();
        if !exact {
            descend(
                x, &class_of, &mut shift, &n, &s, &interval, &cl.free, &pairs, l1,
            );
        }
        if exact {
            GaugeRoute::Qp
        } else {
            GaugeRoute::Descent
        }
    };
    for (i, v) in x.iter_mut().enumerate() {
        *v += shift[class_of(i)];
    }
    // a shift below the rounding of the design's values is no shift
    let floor = 1e-12 * x.iter().fold(0.0_f64, |a, v| a.max(v.abs()));
    GaugeReport {
        route,
        free_rows,
        rows_shifted: shift.iter().filter(|c| c.abs() > floor).count(),
        largest_shift: shift.iter().fold(0.0_f64, |a, c| a.max(c.abs())) * unit,
        norm_before,
        norm_after: norm(x),
    }
}

/// A neighbour limit between two row classes: $c_a - c_b \in$ [`lo`, `hi`].
#[derive(Clone, Copy, Debug)]
struct ClassPair {
    a: usize,
    b: usize,
    lo: f64,
    hi: f64,
}

/// The neighbour pairs across row classes, one interval per ordered pair of classes.
fn class_pairs(
    x: &[f64],
    limits: &Limits,
    class_of: &dyn Fn(usize) -> usize,
    delta: f64,
) -> Vec<ClassPair> {
    let mut map = std::collections::BTreeMap::<(usize, usize), (f64, f64)>::new();
    for (i, j) in limits.pairs() {
        let (ci, cj) = (class_of(i), class_of(j));
        if ci == cj {
            continue;
        }
        // x_i + c_ci - x_j - c_cj in [-delta, delta], as c_a - c_b with a < b
        let (a, b, d) = if ci < cj {
            (ci, cj, x[i] - x[j])
        } else {
            (cj, ci, x[j] - x[i])
        };
        let e = map
            .entry((a, b))
            .or_insert((f64::INFINITY, f64::NEG_INFINITY));
        e.0 = e.0.min(d);
        e.1 = e.1.max(d);
    }
    map.into_iter()
        .map(|((a, b), (dmin, dmax))| ClassPair {
            a,
            b,
            // 0 inside (x is feasible, to rounding)
            lo: (-delta - dmin).min(0.0),
            hi: (delta - dmax).max(0.0),
        })
        .collect()
}

/// The row classes' QP (module docs) by clarabel; `None` where it does not solve.
fn class_qp(
    n: &[f64],
    s: &[f64],
    interval: &[(f64, f64)],
    free: &[bool],
    pairs: &[ClassPair],
) -> Option<Vec<f64>> {
    use clarabel::algebra::CscMatrix;
    use clarabel::solver::SupportedConeT;
    let k = n.len();
    // min sum n c^2 + 2 s c  =  1/2 c' (2 diag n) c + (2 s)' c
    let p = CscMatrix::new(
        k,
        k,
        (0..=k).collect(),
        (0..k).collect(),
        n.iter().map(|v| 2.0 * v).collect(),
    );
    let q: Vec<f64> = s.iter().map(|v| 2.0 * v).collect();
    let (mut ti, mut tj, mut tv, mut b) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut row = 0;
    let mut push = |entries: &[(usize, f64)], rhs: f64| {
        if rhs.is_finite() {
            for &(j, v) in entries {
                ti.push(row);
                tj.push(j);
                tv.push(v);
            }
            b.push(rhs);
            row += 1;
        }
    };
    for c in 0..k {
        let (l, u) = if free[c] { interval[c] } else { (0.0, 0.0) };
        push(&[(c, 1.0)], u);
        push(&[(c, -1.0)], -l);
    }
    for pr in pairs {
        push(&[(pr.a, 1.0), (pr.b, -1.0)], pr.hi);
        push(&[(pr.a, -1.0), (pr.b, 1.0)], -pr.lo);
    }
    let a = CscMatrix::new_from_triplets(row, k, ti, tj, tv);
    let first = crate::solvers::qp::Attempt {
        gap_abs: 1e-12 * q.iter().map(|v| v.abs()).fold(1.0, f64::max),
        feas: None,
        refine: true,
        max_iter: 200,
    };
    let sol = crate::solvers::qp::clarabel_solve(
        &p,
        &q,
        &a,
        &b,
        &[SupportedConeT::NonnegativeConeT(row)],
        first,
    )
    .ok()?;
    let ok = matches!(
        sol.status,
        clarabel::solver::SolverStatus::Solved | clarabel::solver::SolverStatus::AlmostSolved
    );
    (ok && sol.x.iter().all(|v| v.is_finite())).then_some(sol.x)
}

/// $\sum_i |x_i + c_{r(i)}|$ over the grid.
fn l1_of(x: &[f64], class_of: &dyn Fn(usize) -> usize, c: &[f64]) -> f64 {
    x.iter()
        .enumerate()
        .map(|(i, v)| (v + c[class_of(i)]).abs())
        .sum()
}

/// The largest $\theta\in[0, 1]$ with $\theta c$ admissible ($c = 0$ is): exact for the
/// linear limits (the box's intervals and the pairs), by bisection for L1.
fn step_back(
    x: &[f64],
    class_of: &dyn Fn(usize) -> usize,
    c: &[f64],
    interval: &[(f64, f64)],
    pairs: &[ClassPair],
    l1: Option<f64>,
) -> f64 {
    let mut theta: f64 = 1.0;
    for (&v, &(a, b)) in c.iter().zip(interval) {
        if v > b {
            theta = theta.min(b / v);
        } else if v < a {
            theta = theta.min(a / v);
        }
    }
    for pr in pairs {
        let d = c[pr.a] - c[pr.b];
        if d > pr.hi {
            theta = theta.min(pr.hi / d);
        } else if d < pr.lo {
            theta = theta.min(pr.lo / d);
        }
    }
    theta = theta.max(0.0);
    if let Some(p) = l1 {
        let at = |t: f64| {
            let ct: Vec<f64> = c.iter().map(|v| t * v).collect();
            l1_of(x, class_of, &ct)
        };
        let allowed = p.max(at(0.0));
        if at(theta) > allowed {
            let (mut a, mut b) = (0.0, theta);
            for _ in 0..60 {
                let m = 0.5 * (a + b);
                if at(m) <= allowed {
                    a = m;
                } else {
                    b = m;
                }
            }
            theta = a;
        }
    }
    theta
}

/// Row-by-row descent (module docs): each free class to the point of its feasible interval
/// (given the other classes) nearest its own minimiser, while any moves.
#[allow(clippy::too_many_arguments)]
fn descend(
    x: &[f64],
    class_of: &dyn Fn(usize) -> usize,
    c: &mut [f64],
    n: &[f64],
    s: &[f64],
    interval: &[(f64, f64)],
    free: &[bool],
    pairs: &[ClassPair],
    l1: Option<f64>,
) {
    let k = c.len();
    let mut members: Vec<Vec<usize>> = vec![Vec::new(); k];
    for i in 0..x.len() {
        members[class_of(i)].push(i);
    }
    let row_l1 = |cl: usize, v: f64| members[cl].iter().map(|&i| (x[i] + v).abs()).sum::<f64>();
    let mut total = l1.map(|_| l1_of(x, class_of, c));
    let mut touching: Vec<Vec<usize>> = vec![Vec::new(); k];
    for (t, pr) in pairs.iter().enumerate() {
        touching[pr.a].push(t);
        touching[pr.b].push(t);
    }
    let scale = x
        .iter()
        .fold(0.0_f64, |a, v| a.max(v.abs()))
        .max(f64::MIN_POSITIVE);
    for _ in 0..SWEEPS {
        let mut moved: f64 = 0.0;
        for cl in (0..k).filter(|&cl| free[cl]) {
            let (mut a, mut b) = interval[cl];
            for &t in &touching[cl] {
                let pr = pairs[t];
                // c_a - c_b in [lo, hi]
                if pr.a == cl {
                    a = a.max(pr.lo + c[pr.b]);
                    b = b.min(pr.hi + c[pr.b]);
                } else {
                    a = a.max(c[pr.a] - pr.hi);
                    b = b.min(c[pr.a] - pr.lo);
                }
            }
            let now = c[cl];
            // the current value is feasible: keep it inside what rounding leaves
            let (a, b) = (a.min(now), b.max(now));
            let mut to = (-s[cl] / n[cl]).clamp(a, b);
            if let (Some(p), Some(tot)) = (l1, total.as_mut()) {
                let mine = row_l1(cl, now);
                let allowed = (p - (*tot - mine)).max(mine);
                if row_l1(cl, to) > allowed {
                    let (mut u, mut w) = (now, to);
                    for _ in 0..60 {
                        let m = 0.5 * (u + w);
                        if row_l1(cl, m) <= allowed {
                            u = m;
                        } else {
                            w = m;
                        }
                    }
                    to = u;
                }
                *tot += row_l1(cl, to) - mine;
            }
            moved = moved.max((to - now).abs());
            c[cl] = to;
        }
        if moved <= 1e-15 * scale {
            break;
        }
    }
}

/// The unconstrained minimiser `x` moved by the gauge into the box of `limits` (bounds
/// alone, nothing stuck, dead or tied, the field fixed), where every x-row fits: a row
/// fits when its spread $\max_r x - \min_r x$ is at most $u - \ell$, and then
/// $c_r = \mathrm{clamp}(-s_r/n_r,\ [\ell - \min_r x,\ u - \max_r x])$ is its least-norm shift
/// (module docs). The result is an exact optimum of the bounded problem (gap 0): its
/// objective is the unconstrained minimum. `None` where some row does not fit.
pub(crate) fn shift_into_box(mut x: Vec<f64>, limits: &Limits) -> Option<Vec<f64>> {
    let nx = limits.grid.nx;
    let (lo, hi) = (limits.lo, limits.hi);
    for row in x.chunks_mut(nx) {
        let (min, max) = row
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
                (a.min(v), b.max(v))
            });
        let (a, b) = (lo - min, hi - max);
        if a > b {
            return None;
        }
        let mean = row.iter().sum::<f64>() / row.len() as f64;
        let c = (-mean).clamp(a, b);
        for v in row.iter_mut() {
            *v = (*v + c).clamp(lo, hi);
        }
    }
    Some(x)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::patches::PatchGrid;
    use crate::problem::constraints::Constraints;

    /// A seeded stream of values in [0, 1).
    fn stream(s: u64) -> impl FnMut() -> f64 {
        let mut rng = crate::vector::Lcg(s);
        move || 0.5 * (rng.next() + 1.0)
    }

    fn limits(grid: PatchGrid, c: &Constraints) -> (Limits, Reduction) {
        let (lo, hi) = c.bounds();
        let l = Limits::new(&grid, c, 1.0, "", lo, hi, &[], false).unwrap();
        let r = l.reduce().unwrap();
        (l, r)
    }

    /// Each row moved by one constant, every limit held, the norm not raised.
    fn check_shift(grid: PatchGrid, c: &Constraints, before: &[f64], after: &[f64]) {
        let nx = grid.nx;
        for (rb, ra) in before.chunks(nx).zip(after.chunks(nx)) {
            let d0 = ra[0] - rb[0];
            for (b, a) in rb.iter().zip(ra) {
                assert!((a - b - d0).abs() <= 1e-12, "not one shift per row");
            }
        }
        let (lo, hi) = c.bounds();
        for v in after {
            assert!(
                *v >= lo - 1e-12 && *v <= hi + 1e-12,
                "{v} outside [{lo}, {hi}]"
            );
        }
        if let Some(d) = c.neighbour_max {
            let (l, _) = limits(grid, c);
            for (i, j) in l.pairs() {
                assert!((after[i] - after[j]).abs() <= d * (1.0 + 1e-9) + 1e-12);
            }
        }
        if let Some(p) = c.budget_l1 {
            assert!(after.iter().map(|v| v.abs()).sum::<f64>() <= p * (1.0 + 1e-12));
        }
        let n = |x: &[f64]| x.iter().map(|v| v * v).sum::<f64>();
        assert!(n(after) <= n(before) * (1.0 + 1e-12));
    }

    #[test]
    fn bounds_alone_give_the_least_norm_rows_exactly() {
        let mut rnd = stream(3);
        for case in 0..50 {
            let grid = PatchGrid::new(6, 5);
            let (lo, hi) = (-1.0, 1.0);
            // rows of spread below the box, placed anywhere inside it
            let x: Vec<f64> = (0..grid.ny)
                .flat_map(|_| {
                    let spread = 2.0 * rnd();
                    let base = lo + (hi - lo - spread) * rnd();
                    (0..grid.nx)
                        .map(|_| base + spread * rnd())
                        .collect::<Vec<_>>()
                })
                .collect();
            let c = Constraints {
                amplitude_min: Some(lo),
                amplitude_max: Some(hi),
                ..Constraints::default()
            };
            let (l, r) = limits(grid, &c);
            let mut y = x.clone();
            let rep = least_norm(&mut y, 1.0, &l, &r);
            assert_eq!(rep.route, GaugeRoute::Closed);
            check_shift(grid, &c, &x, &y);
            // the optimality of each row's 1-D problem: a row that does not sum to zero
            // leans on the bound that stops it
            for row in y.chunks(grid.nx) {
                let s: f64 = row.iter().sum();
                let max = row.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                let min = row.iter().copied().fold(f64::INFINITY, f64::min);
                if s > 1e-12 {
                    assert!(
                        (min - lo).abs() < 1e-12,
                        "case {case}: sum {s} yet min {min}"
                    );
                } else if s < -1e-12 {
                    assert!(
                        (max - hi).abs() < 1e-12,
                        "case {case}: sum {s} yet max {max}"
                    );
                }
            }
        }
    }

    #[test]
    fn a_row_with_a_stuck_patch_keeps_its_place_and_ties_join_rows() {
        let grid = PatchGrid::new(4, 3);
        let x: Vec<f64> = (0..12).map(|i| 0.1 * i as f64).collect();
        let c = Constraints {
            amplitude_max: Some(5.0),
            // [row, col] in the amplitudes.csv layout: row 0 = top = q = 2
            stuck: vec![(0, 1, 0.9)],
            tied: vec![vec![[1, 0], [2, 3]]],
            ..Constraints::default()
        };
        let mut x = x;
        x[2 * 4 + 1] = 0.9;
        x[3] = x[4];
        let (l, r) = limits(grid, &c);
        let mut y = x.clone();
        let rep = least_norm(&mut y, 1.0, &l, &r);
        check_shift(grid, &c, &x, &y);
        assert_eq!(
            rep.free_rows, 1,
            "rows 0 and 1 tied into one class, row 2 stuck"
        );
        assert!((y[9] - 0.9).abs() < 1e-15, "the stuck row moved");
        assert!((y[3] - y[4]).abs() < 1e-12, "the tie broke");
        // the joined class {q = 0, 1} sums to zero
        assert!(y[..8].iter().sum::<f64>().abs() < 1e-12);
    }

    /// The row classes' QP with one constraint per patch pair (not aggregated), solved on
    /// its own by clarabel: the reference for the neighbour route.
    fn reference(grid: PatchGrid, c: &Constraints, x: &[f64]) -> f64 {
        use clarabel::algebra::CscMatrix;
        use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, SupportedConeT};
        let (l, _) = limits(grid, c);
        let (k, nx) = (grid.ny, grid.nx);
        let p = CscMatrix::new(
            k,
            k,
            (0..=k).collect(),
            (0..k).collect(),
            vec![2.0 * nx as f64; k],
        );
        let q: Vec<f64> = x.chunks(nx).map(|r| 2.0 * r.iter().sum::<f64>()).collect();
        let (mut ti, mut tj, mut tv, mut b) = (vec![], vec![], vec![], vec![]);
        let mut row = 0;
        let (lo, hi) = c.bounds();
        for (i, &v) in x.iter().enumerate() {
            for (sign, rhs) in [(1.0, hi - v), (-1.0, v - lo)] {
                ti.push(row);
                tj.push(i / nx);
                tv.push(sign);
                b.push(rhs);
                row += 1;
            }
        }
        let d = c.neighbour_max.unwrap();
        for (i, j) in l.pairs() {
            let (ri, rj) = (i / nx, j / nx);
            if ri == rj {
                continue;
            }
            for sign in [1.0, -1.0] {
                ti.extend([row, row]);
                tj.extend([ri, rj]);
                tv.extend([sign, -sign]);
                b.push(d - sign * (x[i] - x[j]));
                row += 1;
            }
        }
        let a = CscMatrix::new_from_triplets(row, k, ti, tj, tv);
        let settings = DefaultSettingsBuilder::default()
            .verbose(false)
            .tol_gap_abs(1e-12)
            .tol_gap_rel(1e-12)
            .build()
            .unwrap();
        let cones = [SupportedConeT::NonnegativeConeT(row)];
        let mut s = DefaultSolver::new(&p, &q, &a, &b, &cones, settings).unwrap();
        s.solve();
        let y: Vec<f64> = x
            .iter()
            .enumerate()
            .map(|(i, v)| v + s.solution.x[i / nx])
            .collect();
        y.iter().map(|v| v * v).sum()
    }

    #[test]
    fn neighbour_limits_reach_the_row_qps_least_norm() {
        let mut rnd = stream(11);
        for diagonal in [false, true] {
            for _ in 0..20 {
                let grid = PatchGrid::new(5, 6);
                let x: Vec<f64> = (0..grid.len()).map(|_| rnd() - 0.5 + 0.3).collect();
                let mut c = Constraints {
                    amplitude_min: Some(-1.0),
                    amplitude_max: Some(1.0),
                    neighbour_max: Some(1.0),
                    neighbour_diagonal: diagonal,
                    ..Constraints::default()
                };
                let (l, _) = limits(grid, &c);
                // the limit as tight as x allows: pairs at it couple the rows
                let widest = l
                    .pairs()
                    .iter()
                    .map(|&(i, j)| (x[i] - x[j]).abs())
                    .fold(0.0, f64::max);
                c.neighbour_max = Some(widest);
                let (l, r) = limits(grid, &c);
                let mut y = x.clone();
                let rep = least_norm(&mut y, 1.0, &l, &r);
                check_shift(grid, &c, &x, &y);
                let best = reference(grid, &c, &x);
                let got: f64 = y.iter().map(|v| v * v).sum();
                assert!(
                    got <= best * (1.0 + 1e-7) + 1e-12,
                    "{:?}: |y|^2 {got} against the reference {best}",
                    rep.route
                );
            }
        }
    }

    #[test]
    fn an_l1_budget_is_kept_while_the_norm_falls() {
        let mut rnd = stream(5);
        for _ in 0..20 {
            let grid = PatchGrid::new(4, 5);
            let x: Vec<f64> = (0..grid.len()).map(|_| rnd() + 0.2).collect();
            let used: f64 = x.iter().map(|v| v.abs()).sum();
            let c = Constraints {
                amplitude_max: Some(2.0),
                budget_l1: Some(used),
                ..Constraints::default()
            };
            let (l, r) = limits(grid, &c);
            let mut y = x.clone();
            let rep = least_norm(&mut y, 1.0, &l, &r);
            assert_eq!(rep.route, GaugeRoute::Descent);
            check_shift(grid, &c, &x, &y);
            // every row positive: centring lowers both norms, so the rows reach zero sums
            for row in y.chunks(grid.nx) {
                assert!(row.iter().sum::<f64>().abs() < 1e-9);
            }
        }
    }

    #[test]
    fn a_row_that_fits_is_shifted_into_the_box_and_one_that_does_not_is_refused() {
        let grid = PatchGrid::new(3, 2);
        let c = Constraints {
            amplitude_min: Some(0.0),
            amplitude_max: Some(1.0),
            ..Constraints::default()
        };
        let (l, _) = limits(grid, &c);
        let fits = shift_into_box(vec![-2.0, -1.5, -1.2, 3.0, 3.1, 3.9], &l).unwrap();
        for v in &fits {
            assert!((0.0..=1.0).contains(v));
        }
        assert!(shift_into_box(vec![-2.0, 0.0, 0.1, 0.0, 0.0, 0.0], &l).is_none());
    }
}
