//! Tests of the constrained dispatcher and its routes.

use super::*;
use crate::model::basis::{Membrane, ModalBasis};
use crate::model::patches::PatchGrid;
use crate::problem::constraints::Constraints;
use crate::problem::operator::SpectralQuadratic;
use crate::problem::spectral::SpectralProblem;
use crate::target::{CoefficientTable, Target};
use clarabel::algebra::CscMatrix;
use clarabel::solver::SupportedConeT;
use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver};
use proptest::prelude::*;

/// The operator of the bump (or the smooth dimples image) on a D x D grid at 8D modes.
pub(crate) fn operator(d: usize, dimples: bool) -> SpectralQuadratic {
    let grid = PatchGrid::square(d);
    let membrane = Membrane::default();
    let target = if dimples {
        let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("targets/smooth-dimples.png");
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
            clarabel::solver::SolverStatus::Solved | clarabel::solver::SolverStatus::AlmostSolved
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
        let free = solve_as_given((&op).into(), &l, opts()).unwrap();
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
        let s = got.report.detail.splitting().unwrap();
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
    let s = got.report.detail.splitting().unwrap();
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

#[test]
fn a_route_stopped_at_its_limit_comes_back_with_its_design_status_and_warning() {
    // the splitting route asked for a gap it cannot certify (zero), then the dense route
    // for comparison: the dispatcher hands back the splitting route's best design with
    // its status, and the status carries the warning a design shows
    let op = operator(7, true);
    let c = Constraints {
        neighbour_max: Some(0.5),
        amplitude_max: Some(2.0),
        ..Constraints::default()
    };
    let (lo, hi) = c.bounds();
    let l = Limits::new(&op.grid, &c, 1.0, "", lo, hi, &[], false).unwrap();
    let stopped = solve(
        &op,
        &l,
        SolveOptions {
            choice: RouteChoice::Splitting,
            gap_rel: 0.0,
            ..opts()
        },
    )
    .unwrap();
    let r = &stopped.report;
    assert_eq!(r.route, Route::Splitting);
    assert_eq!(r.status, QpStatus::StoppedAtLimit);
    assert!(r.optimality_gap > 0.0 && r.optimality_gap.is_finite());
    assert!(r.max_violation <= 1e-9, "violation {:e}", r.max_violation);
    let w = r.status.limit_warning(r.optimality_gap, r.objective);
    assert!(w.is_some_and(|w| w.contains("stopped at a limit")));
    assert!(QpStatus::Solved.limit_warning(1.0, 1.0).is_none());
    let f_plain = plain(&op, &c).0;
    assert!(
        r.objective - f_plain <= r.optimality_gap + 1e-9 * f_plain,
        "{} vs {f_plain}",
        r.objective
    );
}
