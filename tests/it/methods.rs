//! The solver family: where each method holds and where it fails, and that it says so.

use eoshape::{design, Design, DesignSettings, Method, PatchGrid, Target};

fn step() -> Target {
    Target::from_image_path(&crate::common::repo_path("targets/step-channel.png"), false)
        .expect("target")
}

fn run(t: &Target, d: usize, lambda: f64, method: Method) -> Design {
    let s = DesignSettings::default()
        .grid(PatchGrid::square(d))
        .lambda(lambda)
        .method(method);
    design(t, &s).expect("design")
}

#[test]
fn orthogonal_reaches_the_best_error_for_every_lambda_up_to_d28() {
    for (name, t) in [("bump", Target::Bump), ("step channel", step())] {
        for d in [8, 16, 28] {
            for lambda in [0.0, 1e-3, 1.0, 10.0] {
                let errs: Vec<(Method, f64)> =
                    [Method::Gauge, Method::Orthogonal, Method::EigThreshold]
                        .into_iter()
                        .map(|m| (m, run(&t, d, lambda, m).report.rel_l2_error))
                        .collect();
                let best = errs.iter().map(|e| e.1).fold(f64::INFINITY, f64::min);
                let orth = errs[1].1;
                assert!(
                    orth <= best * 1.01,
                    "{name} D={d} lambda={lambda}: orthogonal {orth} vs best {best} ({errs:?})"
                );
            }
        }
    }
}

#[test]
fn eig_threshold_loses_rank_at_lambda_10_and_says_so() {
    let r = run(&Target::Bump, 28, 10.0, Method::EigThreshold).report;
    assert!(r.rank < 756, "rank {}", r.rank);
    assert!(
        r.warnings.iter().any(|w| w.contains("rank")),
        "{:?}",
        r.warnings
    );
    let g = run(&Target::Bump, 28, 10.0, Method::Orthogonal).report;
    assert_eq!(g.rank, 756);
    // at lambda = 10 the bump's D = 28 design asks 1.1e3 times the broadest mode's slip,
    // and says so; nothing else
    assert!(
        g.warnings.iter().all(|w| w.contains("nearly cancelling")),
        "{:?}",
        g.warnings
    );
}

#[test]
fn normal_equations_without_gauge_removal_report_their_breakdown() {
    let r = run(&Target::Bump, 8, 0.0, Method::Normal).report;
    assert!(r.failed);
    assert!(
        r.warnings.iter().any(|w| w.contains("broke down")),
        "{:?}",
        r.warnings
    );
    assert_eq!(r.rank, 0);
    assert!((r.rel_l2_error - 1.0).abs() < 1e-12);
}

#[test]
fn every_design_reports_condition_rank_and_residual() {
    for m in [
        Method::EigThreshold,
        Method::Gauge,
        Method::Orthogonal,
        Method::Tikhonov,
    ] {
        let r = run(&Target::Bump, 10, 1e-3, m).report;
        assert!(r.condition_estimate.is_some_and(|c| c >= 1.0), "{m:?}");
        let res = r.residual_check.expect("residual");
        assert!(res < 1e-9, "{m:?}: residual {res:e}");
        assert!(r.rank > 0);
    }
    // the gauge-reduced Gram matrix squares the conditioning of the responses
    let g = run(&Target::Bump, 20, 0.0, Method::Gauge)
        .report
        .condition_estimate
        .unwrap();
    let o = run(&Target::Bump, 20, 0.0, Method::Orthogonal)
        .report
        .condition_estimate
        .unwrap();
    assert!(g > 100.0 * o, "gauge {g:e} vs orthogonal {o:e}");
}

#[test]
fn tikhonov_reports_its_weight_and_trades_error_for_amplitude() {
    let t = Target::Bump;
    let auto = run(&t, 8, 0.0, Method::Tikhonov).report;
    assert!(auto.ridge.is_some_and(|mu| mu > 0.0));
    let mut last = (f64::INFINITY, 0.0);
    for mu in [1e-14, 1e-11, 1e-8] {
        let s = DesignSettings::default()
            .grid(PatchGrid::square(8))
            .method(Method::Tikhonov)
            .ridge(Some(mu));
        let r = design(&t, &s).expect("design").report;
        assert_eq!(r.ridge, Some(mu));
        assert!(
            r.amplitude_norm < last.0,
            "amplitudes must shrink as the ridge grows"
        );
        assert!(
            r.rel_l2_error >= last.1 * (1.0 - 1e-9),
            "error must grow as the ridge grows"
        );
        last = (r.amplitude_norm, r.rel_l2_error);
    }
    let bad = DesignSettings::default()
        .method(Method::Tikhonov)
        .ridge(Some(-1.0));
    assert!(design(&t, &bad).is_err());
    // a ridge another method would ignore is refused, naming the method
    let ignored = DesignSettings::default().ridge(Some(1e-8));
    let e = design(&t, &ignored).err().map(|e| e.to_string());
    assert!(
        e.as_deref()
            .is_some_and(|e| e.contains("ridge") && e.contains("spectral")),
        "{e:?}"
    );
}

#[test]
fn bounded_is_not_a_method_but_a_scene_design() {
    // every method names itself back; `bounded` is refused with where it lives
    for m in Method::ALL {
        assert_eq!(m.name().parse::<Method>().ok(), Some(m));
    }
    let e = "bounded".parse::<Method>().unwrap_err().to_string();
    assert!(e.contains("--scene"), "{e}");
    let e = "qr".parse::<Method>().unwrap_err().to_string();
    assert!(e.contains("tikhonov"), "{e}");
}

/// At D = 28, lambda = 10 the gauge-reduced Gram matrix's condition (7.6e15) passes
/// 1e-3 / eps: the gauge route says so and answers by the orthogonal method, whose
/// amplitudes it then reports exactly.
#[test]
fn gauge_falls_back_when_its_condition_says_accuracy_is_lost() {
    let t = Target::Bump;
    let g = run(&t, 28, 10.0, Method::Gauge);
    let o = run(&t, 28, 10.0, Method::Orthogonal);
    assert!(
        g.report.warnings.iter().any(|w| w.contains("kappa eps")),
        "{:?}",
        g.report.warnings
    );
    assert_eq!(g.amplitudes, o.amplitudes);
    let cond = g.report.condition_estimate.unwrap();
    assert!(cond * f64::EPSILON < 1e-3, "{cond:e}");
    // at lambda = 0 the Gram matrix is well enough conditioned: no fallback
    let g0 = run(&t, 28, 0.0, Method::Gauge);
    assert!(
        !g0.report.warnings.iter().any(|w| w.contains("kappa eps")),
        "{:?}",
        g0.report.warnings
    );
    assert!(g0.report.residual_check.unwrap() < 1e-12);
}
