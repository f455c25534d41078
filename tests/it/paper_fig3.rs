//! Paper §3, Fig. 3: two oppositely actuated squares (L = pi/10).

use crate::common::{fig3_pair, rel};
use eoshape::{forward, ForwardSettings};

/// Rounds to two significant digits.
fn two_digits(v: f64) -> f64 {
    let e = v.abs().log10().floor();
    let s = 10f64.powf(e - 1.0);
    (v / s).round() * s
}

fn steady(lambda: f64, modes: usize, grid: usize) -> eoshape::ForwardReport {
    let s = ForwardSettings::default()
        .lambda(lambda)
        .modes(Some(modes))
        .grid(grid);
    forward(&fig3_pair(), &s).expect("forward").report
}

#[test]
fn steady_deformation_maximum_matches_the_paper_to_two_digits() {
    // The deformation series converges fast (coefficients ~ 1/(n k^4)); 128 modes on a
    // 257-node grid put the node maximum well inside the quoted two digits.
    let lo = steady(1e-3, 128, 257);
    let hi = steady(10.0, 128, 257);
    assert!(
        (two_digits(lo.d_max) - 3.7e-2).abs() < 1e-12,
        "lambda = 1e-3: d_max = {}",
        lo.d_max
    );
    assert!(
        (two_digits(hi.d_max) - 1.2e-3).abs() < 1e-12,
        "lambda = 10: d_max = {}",
        hi.d_max
    );
}

#[test]
fn steady_pressure_maximum_within_three_percent() {
    // The pressure series converges slowly (coefficients ~ 1/(n k^2)): 256 modes per
    // direction on a 257-node grid.
    let r = steady(1e-3, 256, 257);
    assert!(rel(r.p_max, 0.34) < 0.03, "p_max = {}", r.p_max);
}

/// The time at which `f(t)` first reaches half of `f(inf)`, by bisection in log t.
fn half_time(f: impl Fn(Option<f64>) -> f64) -> f64 {
    let target = 0.5 * f(None);
    let (mut lo, mut hi) = (1e-7f64, 10.0f64);
    for _ in 0..50 {
        let mid = (lo * hi).sqrt();
        if f(Some(mid)) < target {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    (lo * hi).sqrt()
}

#[test]
fn pressure_rises_two_orders_of_magnitude_faster_than_the_deformation() {
    let run = |time: Option<f64>, modes: usize| {
        let s = ForwardSettings::default()
            .lambda(1e-3)
            .time(time)
            .modes(Some(modes))
            .grid(129);
        forward(&fig3_pair(), &s).expect("forward").report
    };
    let t_p = half_time(|t| run(t, 128).p_max);
    let t_d = half_time(|t| run(t, 64).d_max);
    eprintln!("half-times: pressure {t_p:.4e}, deformation {t_d:.4e}");
    // The paper quotes t = 1e-3 for the pressure and t = 0.7e-1 for the deformation,
    // one significant digit each.
    assert!((0.5e-3..1.5e-3).contains(&t_p), "pressure half-time {t_p}");
    assert!((0.065..0.075).contains(&t_d), "deformation half-time {t_d}");
}
