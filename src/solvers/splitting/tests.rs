//! Tests of the splitting route's parts: the difference operator and its transpose, the
//! union-find of a polish, the certificate as a bound, warm starts and the deadline. The
//! route against a plain clarabel problem is tested with the dispatcher
//! (`solvers::constrained`).

use std::time::{Duration, Instant};

use super::components::Components;
use super::problem::Problem;
use super::solve;
use crate::error::Error;
use crate::problem::constraints::{Constraints, Limits};
use crate::problem::operator::SpectralQuadratic;
use crate::solvers::constrained::tests::operator;
use crate::solvers::kernels::QpStatus;
use crate::vector::Lcg;

fn limits(op: &SpectralQuadratic, c: &Constraints) -> Limits {
    let (lo, hi) = c.bounds();
    Limits::new(&op.grid, c, 1.0, "", lo, hi, &[], false).unwrap()
}

fn far() -> Instant {
    Instant::now() + Duration::from_secs(600)
}

#[test]
fn the_difference_operator_and_its_transpose_are_adjoint() {
    let op = operator(6, false);
    let c = Constraints {
        amplitude_max: Some(3.0),
        neighbour_max: Some(0.7),
        neighbour_diagonal: true,
        tied: vec![vec![[0, 0], [2, 3], [5, 5]]],
        ..Constraints::default()
    };
    let l = limits(&op, &c);
    let red = l.reduce().unwrap();
    let prob = Problem::new(&op, None, 0.0, &l, &red, false).unwrap();
    // 36 patches on a 6 x 6 grid: 60 edge pairs and 50 diagonal ones, and the tie's two
    assert!(prob.pairs.len() > 100, "{} pairs", prob.pairs.len());
    assert_eq!(prob.pairs.iter().filter(|p| p.tie).count(), 2);
    let mut rng = Lcg(11);
    for _ in 0..5 {
        let x: Vec<f64> = (0..prob.n()).map(|_| rng.next()).collect();
        let w: Vec<f64> = (0..prob.pairs.len()).map(|_| rng.next()).collect();
        let dx = prob.diff(&x);
        let mut dtw = vec![0.0; prob.n()];
        prob.add_diff_t(&w, &mut dtw);
        let lhs: f64 = dx.iter().zip(&w).map(|(a, b)| a * b).sum();
        let rhs: f64 = x.iter().zip(&dtw).map(|(a, b)| a * b).sum();
        assert!(
            (lhs - rhs).abs() <= 1e-13 * lhs.abs().max(1.0),
            "{lhs} vs {rhs}"
        );
        // and each row is x_i - x_j
        for (k, p) in prob.pairs.iter().enumerate() {
            assert_eq!(dx[k].to_bits(), (x[p.i] - x[p.j]).to_bits());
        }
    }
}

#[test]
fn components_keep_their_offsets_and_refuse_a_contradiction() {
    let mut c = Components::new(5);
    // x0 - x1 = 2, x1 - x2 = -1, so x0 - x2 = 1
    assert_eq!(c.join(0, 1, 2.0, 1e-12), Some(true));
    assert_eq!(c.join(1, 2, -1.0, 1e-12), Some(true));
    let (r0, o0) = c.find(0);
    let (r2, o2) = c.find(2);
    assert_eq!(r0, r2);
    assert!((o0 - o2 - 1.0).abs() < 1e-15);
    // the same relation again changes nothing; a contradicting one is refused
    assert_eq!(c.join(0, 2, 1.0, 1e-12), Some(false));
    assert_eq!(c.join(0, 2, 1.5, 1e-12), None);
    // fixing x2 = 4 fixes x0 = 5: asking x0 = 5 agrees, x0 = 6 does not
    assert!(c.fix(2, 4.0, 1e-12));
    assert!(c.fix(0, 5.0, 1e-12));
    assert!(!c.fix(0, 6.0, 1e-12));
    // two fixed components joined against their values are refused
    assert!(c.fix(3, 0.0, 1e-12));
    assert_eq!(c.join(3, 0, 1.0, 1e-12), None);
    assert_eq!(c.join(3, 0, -5.0, 1e-12), Some(true));
    assert_eq!(c.find(4), (4, 0.0));
}

/// The certified gap bounds how far the answer is from the optimum: the answer of a looser
/// gap asked is no more than its gap above the answer of a tight one, which is itself
/// within its own gap of every feasible point's objective.
#[test]
fn the_certified_gap_bounds_the_excess_over_the_optimum() {
    let op = operator(8, true);
    let c = Constraints {
        amplitude_max: Some(2.0),
        neighbour_max: Some(0.5),
        ..Constraints::default()
    };
    let l = limits(&op, &c);
    let red = l.reduce().unwrap();
    let tight = solve(&op, None, 0.0, &l, &red, 1e-12, far(), false, None).unwrap();
    let loose = solve(&op, None, 0.0, &l, &red, 1e-4, far(), false, None).unwrap();
    let f = |x: &[f64]| op.objective(x);
    let (ft, fl) = (f(&tight.x), f(&loose.x));
    assert!(tight.gap <= 1e-12 * ft + 1e-15, "gap {:e}", tight.gap);
    assert!(loose.gap <= 1e-4 * fl, "gap {:e}", loose.gap);
    assert!(
        fl - ft <= loose.gap + 1e-12 * ft,
        "{fl} - {ft} > {:e}",
        loose.gap
    );
    assert!(
        ft - fl <= tight.gap + 1e-12 * ft,
        "{ft} - {fl} > {:e}",
        tight.gap
    );
    // feasible points nearby (the answer pulled towards zero, which every limit admits)
    // are never below the tight answer by more than its gap
    for s in [0.9, 0.99, 0.999] {
        let y: Vec<f64> = tight.x.iter().map(|v| s * v).collect();
        assert!(f(&y) >= ft - tight.gap - 1e-12 * ft, "scale {s}");
    }
}

#[test]
fn a_warm_start_from_an_answer_takes_fewer_iterations_to_the_same_answer() {
    let op = operator(8, false);
    let c = Constraints {
        amplitude_max: Some(12.0),
        neighbour_max: Some(3.0),
        ..Constraints::default()
    };
    let l = limits(&op, &c);
    let red = l.reduce().unwrap();
    let cold = solve(&op, None, 0.0, &l, &red, 1e-10, far(), false, None).unwrap();
    let warm = solve(
        &op,
        None,
        0.0,
        &l,
        &red,
        1e-10,
        far(),
        false,
        Some(&cold.warm),
    )
    .unwrap();
    assert!(
        warm.report.admm_iterations < cold.report.admm_iterations,
        "warm {} vs cold {}",
        warm.report.admm_iterations,
        cold.report.admm_iterations
    );
    let (fc, fw) = (op.objective(&cold.x), op.objective(&warm.x));
    assert!((fc - fw).abs() <= cold.gap + warm.gap + 1e-12 * fc);
}

#[test]
fn a_deadline_already_past_stops_short_and_says_so() {
    let op = operator(6, false);
    let c = Constraints {
        amplitude_max: Some(2.0),
        neighbour_max: Some(0.1),
        ..Constraints::default()
    };
    let l = limits(&op, &c);
    let red = l.reduce().unwrap();
    let past = Instant::now();
    std::thread::sleep(Duration::from_millis(2));
    match solve(&op, None, 0.0, &l, &red, 1e-12, past, false, None) {
        Err(Error::StoppedShort(m)) => assert!(m.contains("time budget"), "{m}"),
        Err(e) => panic!("another error: {e}"),
        Ok(s) => panic!("answered past its deadline: {:?}", s.report),
    }
}

#[test]
fn an_unreachable_gap_returns_the_best_design_stopped_at_the_limit() {
    // gap_rel = 0 asks a certificate of exactly zero: the route polishes every accuracy,
    // then hands back its best design, feasible, with the gap it did certify
    let op = operator(8, true);
    let c = Constraints {
        amplitude_max: Some(2.0),
        neighbour_max: Some(0.5),
        ..Constraints::default()
    };
    let l = limits(&op, &c);
    let red = l.reduce().unwrap();
    let tight = solve(&op, None, 0.0, &l, &red, 1e-12, far(), false, None).unwrap();
    assert_eq!(tight.status, QpStatus::Solved);
    let stopped = solve(&op, None, 0.0, &l, &red, 0.0, far(), false, None).unwrap();
    assert_eq!(stopped.status, QpStatus::StoppedAtLimit);
    assert!(
        stopped.gap > 0.0 && stopped.gap.is_finite(),
        "{:e}",
        stopped.gap
    );
    for v in &stopped.x {
        assert!(v.abs() <= 2.0, "{v} outside the box");
    }
    for (i, j) in l.pairs() {
        let d = (stopped.x[i] - stopped.x[j]).abs();
        assert!(d <= 0.5 + 1e-9, "pair ({i}, {j}) differs by {d}");
    }
    // its gap bounds its excess over the certified answer
    let (fs, ft) = (op.objective(&stopped.x), op.objective(&tight.x));
    assert!(
        fs - ft <= stopped.gap + tight.gap + 1e-12 * ft,
        "{fs} - {ft}"
    );
}
