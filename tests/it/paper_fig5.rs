//! Paper §5, Fig. 5: the analytic bump (eq. 5.4) at lambda = 0 with D = 4, 6, 8.

use eoshape::{design, Design, DesignSettings, Method, PatchGrid, Target};

fn bump(d: usize, method: Method) -> Design {
    let s = DesignSettings::default()
        .grid(PatchGrid::square(d))
        .method(method);
    design(&Target::Bump, &s).expect("design")
}

#[test]
fn d4_peaks_four_percent_above_the_desired_height() {
    let r = bump(4, Method::Gauge).report;
    // paper: "amplitude only larger by 4% than the desired one"
    assert!((r.max - 1.040).abs() <= 0.003, "D = 4 max = {}", r.max);
}

#[test]
fn d6_and_d8_are_within_half_a_percent() {
    for d in [6, 8] {
        let r = bump(d, Method::Gauge).report;
        assert!((r.max - 1.0).abs() <= 0.005, "D = {d} max = {}", r.max);
    }
}

#[test]
fn numerical_rank_of_the_gram_matrix_is_d2_minus_d() {
    for d in [4, 6, 8] {
        let r = bump(d, Method::EigThreshold).report;
        assert_eq!(r.rank, d * d - d, "D = {d}");
        assert!(r.warnings.is_empty(), "{:?}", r.warnings);
        let g = bump(d, Method::Gauge).report;
        assert_eq!(g.rank, d * d - d);
    }
}

#[test]
fn both_methods_give_the_same_minimum_norm_design_at_low_resolution() {
    for d in [4, 6, 8] {
        let g = bump(d, Method::Gauge);
        let e = bump(d, Method::EigThreshold);
        let scale = g.amplitudes.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        for (a, b) in g.amplitudes.iter().zip(&e.amplitudes) {
            assert!((a - b).abs() <= 1e-8 * scale, "D = {d}: {a} vs {b}");
        }
        assert!((g.report.rel_l2_error - e.report.rel_l2_error).abs() <= 1e-10);
    }
}

#[test]
fn error_falls_as_resolution_grows() {
    let errs: Vec<f64> = [2, 4, 6, 8, 12]
        .iter()
        .map(|&d| bump(d, Method::Gauge).report.rel_l2_error)
        .collect();
    for w in errs.windows(2) {
        assert!(w[1] < w[0], "{errs:?}");
    }
}

#[test]
fn bump_design_has_the_targets_symmetries() {
    // The bump is even about x = pi/2 and y = pi/2; the forcing -int grad^4 d dx is odd in
    // x and even in y, and so is the minimum-norm design.
    let d = 6;
    let g = bump(d, Method::Gauge);
    let scale = g.amplitudes.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    for q in 0..d {
        for p in 0..d {
            let a = g.amplitude(p, q);
            assert!((a + g.amplitude(d - 1 - p, q)).abs() <= 1e-9 * scale);
            assert!((a - g.amplitude(p, d - 1 - q)).abs() <= 1e-9 * scale);
        }
    }
}
