//! The nonlinear axisymmetric model of §6 against its closed forms and the paper's claims.

use eoshape::axisym::asymptotic::Asymptotics;
use eoshape::{solve_steady, solve_transient, sweep_alpha, AxisymSettings, Forcing};

fn asym() -> Asymptotics {
    Asymptotics {
        vr: -2.0,
        nu: 0.5,
        radius: 2.0,
    }
}

#[test]
fn without_nonlinearity_steady_and_transient_are_the_closed_form() {
    let a = asym();
    let steady = solve_steady(&AxisymSettings::default()).expect("steady");
    let scale = a.d0(0.0, None).abs();
    for (r, d) in steady.profiles.r.iter().zip(&steady.profiles.d) {
        assert!((d - a.d0(*r, None)).abs() < 1e-8 * scale, "r = {r}");
    }
    assert!(steady.report.residual < 1e-10);
    for t in [0.05, 0.5, 2.0] {
        let s = AxisymSettings::default().time(Some(t));
        let (tr, _) = solve_transient(&s, &[]).expect("transient");
        let exact = a.d0(0.0, Some(t));
        assert!(
            (tr.report.d_max - exact).abs() < 1e-8 * exact.abs(),
            "t = {t}: {} vs {exact}",
            tr.report.d_max
        );
        for (r, d) in tr.profiles.r.iter().zip(&tr.profiles.d) {
            assert!(
                (d - a.d0(*r, Some(t))).abs() < 1e-8 * scale,
                "t = {t}, r = {r}"
            );
        }
        assert!((tr.report.tension_max - 1.0).abs() < 1e-15);
        assert!(tr.report.volume_balance.expect("balance") < 1e-6);
    }
}

#[test]
fn small_alpha_departs_from_first_order_like_alpha_squared() {
    let a = asym();
    let alphas = [0.01, 0.02, 0.04, 0.08];
    let mut dd = vec![];
    let mut dt = vec![];
    for &alpha in &alphas {
        let r = solve_steady(&AxisymSettings::default().alpha(alpha))
            .expect("steady")
            .report;
        let d1 = a.d0(0.0, None) + alpha * a.d1_steady(0.0);
        let t1 = 1.0 + alpha * a.t1_max(None);
        assert_eq!(r.d1_max, Some(d1));
        dd.push((r.d_max - d1).abs());
        dt.push((r.tension_max - t1).abs());
    }
    // least-squares slope of log|error| against log alpha
    let slope = |e: &[f64]| {
        let xs: Vec<f64> = alphas.iter().map(|a| a.ln()).collect();
        let ys: Vec<f64> = e.iter().map(|v| v.ln()).collect();
        let (mx, my) = (xs.iter().sum::<f64>() / 4.0, ys.iter().sum::<f64>() / 4.0);
        let num: f64 = xs.iter().zip(&ys).map(|(x, y)| (x - mx) * (y - my)).sum();
        let den: f64 = xs.iter().map(|x| (x - mx).powi(2)).sum();
        num / den
    };
    let (sd, st) = (slope(&dd), slope(&dt));
    assert!((sd - 2.0).abs() < 0.05, "deflection slope {sd}");
    assert!((st - 2.0).abs() < 0.05, "tension slope {st}");
}

#[test]
fn the_transient_settles_on_the_steady_state() {
    for beta in [0.1, 0.5] {
        let steady = solve_steady(&AxisymSettings::default().beta(beta))
            .expect("steady")
            .report;
        let (tr, _) = solve_transient(&AxisymSettings::default().beta(beta).time(Some(25.0)), &[])
            .expect("transient");
        let rel = (tr.report.d_max - steady.d_max).abs() / steady.d_max;
        assert!(
            rel < 1e-8,
            "beta = {beta}: {} vs {}",
            tr.report.d_max,
            steady.d_max
        );
        assert!(tr.report.refinement_change < 1e-6);
    }
    // finite alpha too: the DAE with the tension rows
    let s = AxisymSettings::default().alpha(2.0).beta(0.1);
    let steady = solve_steady(&s).expect("steady").report;
    let (tr, _) = solve_transient(&s.time(Some(25.0)), &[]).expect("transient");
    assert!((tr.report.d_max - steady.d_max).abs() < 1e-8 * steady.d_max);
    assert!((tr.report.tension_max - steady.tension_max).abs() < 1e-8 * steady.tension_max);
}

#[test]
fn fig8d_the_leading_order_is_within_12_percent_at_beta_0_1_only_without_induced_tension() {
    let a = asym();
    let gap = |alpha: f64| {
        let r = solve_steady(&AxisymSettings::default().alpha(alpha).beta(0.1))
            .expect("steady")
            .report;
        (r.d_max - a.d0(0.0, None)).abs() / r.d_max
    };
    // measured: 0.0831, 0.407, 0.844 (the paper's "<~ 12 % up to beta = 0.1" holds for alpha = 0)
    let (g0, g2, g8) = (gap(0.0), gap(2.0), gap(8.0));
    assert!(g0 < 0.12, "{g0}");
    assert!((g0 - 0.0831).abs() < 5e-4 && (g2 - 0.407).abs() < 5e-4 && (g8 - 0.844).abs() < 5e-4);
}

#[test]
fn fig9_local_slopes_approach_minus_and_plus_one_third() {
    let alphas: Vec<f64> = (0..=8).map(|k| 10f64.powf(1.0 + 0.5 * k as f64)).collect();
    for (b, beta) in [0.1, 0.5, 1.0].into_iter().enumerate() {
        let rows = sweep_alpha(&AxisymSettings::default().beta(beta), &alphas).expect("sweep");
        let slope = |f: &dyn Fn(&eoshape::AxisymReport) -> f64, k: usize| {
            (f(&rows[k + 1]) / f(&rows[k])).ln() / (rows[k + 1].alpha / rows[k].alpha).ln()
        };
        let d: Vec<f64> = (0..8).map(|k| slope(&|r| r.beta_d_max, k)).collect();
        let t: Vec<f64> = (0..8).map(|k| slope(&|r| r.tension_max, k)).collect();
        // the deflection's slope falls toward -1/3 decade by decade
        for w in d.windows(2) {
            assert!(w[1] < w[0] && w[1] > -1.0 / 3.0, "beta {beta}: {d:?}");
        }
        if b == 0 {
            assert!((d[7] + 1.0 / 3.0).abs() < 0.01, "{d:?}");
            assert!((t[7] - 1.0 / 3.0).abs() < 0.01, "{t:?}");
            for w in t.windows(2) {
                assert!(w[1] > w[0] && w[1] < 1.0 / 3.0, "{t:?}");
            }
        }
    }
}

#[test]
fn bad_parameters_get_one_clear_error() {
    let cases = [
        AxisymSettings::default().beta(-0.1),
        AxisymSettings::default().alpha(f64::NAN),
        AxisymSettings::default().nu(0.6),
        AxisymSettings::default().nu(-1.0),
        AxisymSettings::default().radius(0.0),
        AxisymSettings::default().time(Some(-1.0)),
        AxisymSettings::default().forcing(Forcing::Samples {
            r: vec![0.0, 1.0, 2.0],
            slip: vec![0.5, 1.0, 0.0],
        }),
    ];
    for s in cases {
        let e = solve_steady(&s).unwrap_err().to_string();
        assert!(e.starts_with("invalid input") && !e.contains('\n'), "{e}");
    }
    // a negative deflection that thins the film until no steady state is found: a clear
    // error, never an unconverged answer
    let e = solve_steady(
        &AxisymSettings::default()
            .beta(2.0)
            .forcing(Forcing::Bessel { vr: 2.0 }),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("did not converge") && !e.contains('\n'), "{e}");
}

#[test]
fn a_sampled_bessel_profile_converges_to_the_closed_form_forcing() {
    // the Bessel actuation given as 2001 samples: the answer differs by the interpolation
    let a = asym();
    let r: Vec<f64> = (0..=2000).map(|k| 2.0 * k as f64 / 2000.0).collect();
    let slip: Vec<f64> = r
        .iter()
        .map(|x| -2.0 * libm_j1(eoshape::axisym::asymptotic::CHI1 * x / 2.0))
        .collect();
    let s = AxisymSettings::default()
        .forcing(Forcing::Samples { r, slip })
        .tolerance(1e-6);
    let d = solve_steady(&s).expect("sampled").report.d_max;
    assert!((d - a.d0(0.0, None)).abs() < 1e-5 * d, "{d}");
}

/// J1 by its power series (an independent check of the library's libm use).
fn libm_j1(x: f64) -> f64 {
    let mut term = x / 2.0;
    let mut sum = term;
    for k in 1..40 {
        term *= -(x * x / 4.0) / (k as f64 * (k + 1) as f64);
        sum += term;
    }
    sum
}

#[test]
fn a_scene_outside_the_linear_regime_gets_an_axisymmetric_estimate() {
    let path = crate::common::repo_path("targets/step-channel.toml");
    let text = std::fs::read_to_string(&path).expect("scene");
    let target = eoshape::Target::from_image_path(
        &crate::common::repo_path("targets/step-channel.png"),
        false,
    )
    .expect("image");
    // the shipped device: well inside the linear regime, no estimate
    let scene = eoshape::Scene::from_toml(&text, &path).expect("scene");
    let d = eoshape::design_scene(&scene, &target).expect("design");
    assert!(d.report.validity.nonlinear_estimate.is_none());
    // a 4 um film and fields to 10^7 V/m: the 1 um target is a quarter of the film
    let thin = text
        .replace("film_thickness = 100e-6", "film_thickness = 4e-6")
        .replace("field_max = 1.0e4", "field_max = 1.0e7");
    let scene = eoshape::Scene::from_toml(&thin, &path).expect("scene");
    let d = eoshape::design_scene(&scene, &target).expect("design");
    let v = &d.report.validity;
    assert!(v.deflection_to_gap > 0.1, "{}", v.deflection_to_gap);
    let e = v.nonlinear_estimate.as_ref().expect("an estimate");
    assert_eq!(e.kind, "axisymmetric estimate");
    assert!((e.beta - v.deflection_to_gap).abs() < 1e-12);
    // a thicker film under the raised sheet carries less pressure: the sheet falls short
    assert!(
        e.deflection_ratio > 0.0 && e.deflection_ratio < 1.0,
        "{}",
        e.deflection_ratio
    );
    assert!(e.tension_ratio >= 1.0);
    assert!(d
        .report
        .warnings
        .iter()
        .any(|w| w.contains("axisymmetric estimate")));
}

#[test]
fn the_transient_resolves_tiny_times_and_refuses_below_them() {
    // from rest d grows as t: at tiny times the nonlinear sheet is the linear one to many
    // digits, d_max = d0(0, t) (eq. 6.12); issue 31 found 9.65e-21 against 2.40e-20 at
    // t = 1e-20, and 30 orders off at 1e-50, reported quietly
    for t in [1e-6, 1e-20, 1e-50, eoshape::axisym::MIN_TIME] {
        let s = AxisymSettings::default().alpha(1.0).beta(0.1).time(Some(t));
        let (tr, _) = solve_transient(&s, &[]).expect("transient");
        let lin = tr.report.d0_max.expect("Bessel actuation");
        assert!(
            (tr.report.d_max - lin).abs() <= 1e-6 * lin.abs(),
            "t = {t}: {} against {lin}",
            tr.report.d_max
        );
        let balance = tr.report.volume_balance.expect("balance");
        assert!(balance < 1e-6, "t = {t}: volume balance {balance}");
        assert!(tr.report.refinement_change < 1e-8, "t = {t}");
        assert!(
            tr.report.warnings.is_empty(),
            "t = {t}: {:?}",
            tr.report.warnings
        );
    }
    // the volume balance holds at ordinary times too (it was 0.17 from a missing first
    // flux in its quadrature)
    for t in [1e-3, 0.1, 1.0] {
        let s = AxisymSettings::default().alpha(1.0).beta(0.1).time(Some(t));
        let (tr, _) = solve_transient(&s, &[]).expect("transient");
        assert!(tr.report.volume_balance.expect("balance") < 1e-6, "t = {t}");
    }
    let below = AxisymSettings::default().time(Some(1e-150));
    let e = solve_transient(&below, &[]).unwrap_err().to_string();
    assert!(e.contains("smallest the transient resolves"), "{e}");
}
