//! Physical scenes: the scaling of §2.1/§4 against the paper's closed forms (Fig. 4), the
//! bounded design (gauge use, binding bounds against an independent solver), validation.

use std::f64::consts::PI;
use std::path::Path;

use eoshape::{
    design, design_scene, design_scene_with, patch_response, BoundedSettings, DesignSettings,
    Fluid, Hardware, ModalBasis, PatchGrid, Scene, Sheet, Target,
};

/// Fig. 4's device with a given sheet thickness.
fn fig4(thickness: f64) -> (Sheet, Fluid) {
    (
        Sheet {
            length: 0.04,
            width: 0.04,
            thickness,
            youngs_modulus: 0.3e9,
            poisson_ratio: 0.5,
            tension: 15.0,
        },
        Fluid {
            film_thickness: 100e-6,
            viscosity: 1e-3,
            permittivity: 7.08e-10,
        },
    )
}

/// Eqs. (4.3) and (4.5), written out as in the paper.
pub(crate) fn closed_form(
    s: &Sheet,
    f: &Fluid,
    kx: f64,
    ky: f64,
    zeta0: f64,
    e: f64,
) -> (f64, f64) {
    let b = s.youngs_modulus * s.thickness.powi(3) / (12.0 * (1.0 - s.poisson_ratio.powi(2)));
    let q = (kx / s.length).powi(2) + (ky / s.width).powi(2);
    let den = q * q * (PI * PI * b * q + s.tension);
    let d0 = -6.0 * f.permittivity * zeta0 * e / (PI.powi(3) * f.film_thickness.powi(2))
        * (kx / s.length)
        / den;
    let tau0 = 12.0 * f.viscosity / (PI.powi(4) * f.film_thickness.powi(3)) / den;
    (d0, tau0)
}

#[test]
fn fig4_amplitude_and_timescale_match_the_closed_forms() {
    for h in [10e-6, 100e-6, 1e-3] {
        let (s, f) = fig4(h);
        let sc = eoshape::Scaling::new(&s, &f);
        for kx in [1.0, 2.0, 5.0, 13.0, 40.0, 100.0] {
            let (d0, tau0) = closed_form(&s, &f, kx, 1.0, -0.07, 1e4);
            let d = sc.sine_amplitude(kx, 1.0, -0.07, 1e4);
            let t = sc.sine_timescale(kx, 1.0);
            assert!(
                crate::common::rel(d, d0) < 1e-12,
                "h={h} kx={kx}: {d} vs {d0}"
            );
            assert!(
                crate::common::rel(t, tau0) < 1e-12,
                "h={h} kx={kx}: {t} vs {tau0}"
            );
        }
    }
}

fn slope(f: impl Fn(f64) -> f64, k: f64) -> f64 {
    let r = 1.01;
    (f(k * r).abs().ln() - f(k / r).abs().ln()) / (2.0 * r.ln())
}

#[test]
fn fig4_scaling_laws_in_the_tension_and_bending_regimes() {
    // 10 um: tension dominated throughout (pi^2 B kx^2 << T l^2): d0 ~ kx^-3, tau0 ~ kx^-4
    let (s, f) = fig4(10e-6);
    let sc = eoshape::Scaling::new(&s, &f);
    for kx in [10.0, 20.0, 30.0] {
        let sd = slope(|k| sc.sine_amplitude(k, 1.0, -0.07, 1e4), kx);
        let st = slope(|k| sc.sine_timescale(k, 1.0), kx);
        assert!((sd + 3.0).abs() < 0.05, "10 um, kx={kx}: d0 slope {sd}");
        assert!((st + 4.0).abs() < 0.05, "10 um, kx={kx}: tau0 slope {st}");
    }
    // 1 mm: bending dominated: kx^-5, kx^-6
    let (s, f) = fig4(1e-3);
    let sc = eoshape::Scaling::new(&s, &f);
    for kx in [30.0, 60.0, 100.0] {
        let sd = slope(|k| sc.sine_amplitude(k, 1.0, -0.07, 1e4), kx);
        let st = slope(|k| sc.sine_timescale(k, 1.0), kx);
        assert!((sd + 5.0).abs() < 0.05, "1 mm, kx={kx}: d0 slope {sd}");
        assert!((st + 6.0).abs() < 0.05, "1 mm, kx={kx}: tau0 slope {st}");
    }
}

fn scene_text(extra_actuation: &str, target: &str) -> String {
    format!(
        r"
[sheet]
length = 0.04
width = 0.04
thickness = 10e-6
youngs_modulus = 0.3e9
poisson_ratio = 0.5
tension = 15.0
[fluid]
film_thickness = 100e-6
viscosity = 1e-3
permittivity = 7.08e-10
[actuation]
{extra_actuation}
[target]
{target}
"
    )
}

fn scene(extra_actuation: &str, target: &str) -> Scene {
    Scene::from_toml(&scene_text(extra_actuation, target), Path::new("test.toml")).expect("scene")
}

/// A lopsided ridge (steep on the left, gentle on the right): its forcing is not
/// antisymmetric along x, so the min-norm rows are not centred between their extremes.
fn blob() -> Target {
    let n = 48;
    let values = (0..n * n)
        .map(|k| {
            let (r, c) = ((k / n) as f64, (k % n) as f64);
            let wx = if c < 14.0 { 2.0 } else { 14.0 };
            let d2 = ((c - 14.0) / wx).powi(2) + ((r - 24.0) / 10.0).powi(2);
            (-d2).exp()
        })
        .collect();
    Target::from_pixels(n, n, values).expect("blob")
}

#[test]
fn a_row_wise_gauge_shift_brings_the_min_norm_design_into_the_bounds() {
    let height = 1e-7;
    let probe = scene(
        "resolution = 6\nhardware = \"field\"\nzeta = -0.07\nfield_max = 1e12",
        &format!("image = \"blob\"\nheight = {height}"),
    );
    let target = blob();
    let sc = probe.scaling();
    // the unbounded min-norm design, in V/m
    let unb = design(
        &target,
        &DesignSettings::default()
            .grid(PatchGrid::square(6))
            .lambda(sc.lambda)
            .membrane(sc.membrane),
    )
    .expect("design");
    let field = |a: f64| -height * a / sc.deformation_factor / -0.07;
    let fields: Vec<f64> = unb.amplitudes.iter().map(|&a| field(a)).collect();
    let max_abs = fields.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let half_range = (0..6)
        .map(|q| {
            let row = &fields[q * 6..q * 6 + 6];
            let (lo, hi) = row
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), v| {
                    (l.min(*v), h.max(*v))
                });
            0.5 * (hi - lo)
        })
        .fold(0.0, f64::max);
    assert!(
        half_range < 0.9 * max_abs,
        "test needs an asymmetric design"
    );
    let field_max = 0.5 * (half_range + max_abs);
    let bounded = scene(
        &format!("resolution = 6\nhardware = \"field\"\nzeta = -0.07\nfield_max = {field_max}"),
        &format!("image = \"blob\"\nheight = {height}"),
    );
    let d = design_scene(&bounded, &target).expect("bounded design");
    let r = &d.report;
    assert!(
        max_abs > field_max,
        "the min-norm design must break the bound"
    );
    assert!(
        r.rel_l2_error <= r.unbounded_rel_l2_error * (1.0 + 1e-6),
        "bounded {} vs unbounded {}",
        r.rel_l2_error,
        r.unbounded_rel_l2_error
    );
    for e in &d.per_patch {
        assert!(e.abs() <= field_max * (1.0 + 1e-9), "{e} > {field_max}");
    }
}

/// Accelerated projected gradient for min |C x - r|^2 over lo <= x <= hi.
fn projected_gradient(c: &[Vec<f64>], r: &[f64], lo: f64, hi: f64) -> (Vec<f64>, f64) {
    let n = c.len();
    let m = r.len();
    // Lipschitz constant of the gradient: 2 |C|^2 <= 2 |C|_F^2
    let lip = 2.0 * c.iter().flatten().map(|v| v * v).sum::<f64>();
    let obj = |x: &[f64]| -> f64 {
        (0..m)
            .map(|k| ((0..n).map(|i| c[i][k] * x[i]).sum::<f64>() - r[k]).powi(2))
            .sum()
    };
    let grad = |x: &[f64]| -> Vec<f64> {
        let res: Vec<f64> = (0..m)
            .map(|k| (0..n).map(|i| c[i][k] * x[i]).sum::<f64>() - r[k])
            .collect();
        (0..n)
            .map(|i| 2.0 * (0..m).map(|k| c[i][k] * res[k]).sum::<f64>())
            .collect()
    };
    let mut x = vec![0.0; n];
    let mut y = x.clone();
    let mut t = 1.0f64;
    for _ in 0..20_000 {
        let g = grad(&y);
        let xn: Vec<f64> = (0..n).map(|i| (y[i] - g[i] / lip).clamp(lo, hi)).collect();
        let tn = 0.5 * (1.0 + (1.0 + 4.0 * t * t).sqrt());
        y = (0..n)
            .map(|i| xn[i] + (t - 1.0) / tn * (xn[i] - x[i]))
            .collect();
        x = xn;
        t = tn;
    }
    let o = obj(&x);
    (x, o)
}

#[test]
fn binding_bounds_match_an_independent_bounded_least_squares() {
    // D = 3 with the bump: in modal space (M = 40) the objective is |C s - t|^2 with C the
    // patch responses and t the bump's sine coefficients (by quadrature here).
    let height = 1e-6;
    let field_max = 500.0;
    let s = scene(
        &format!("resolution = 3\nhardware = \"field\"\nzeta = -0.07\nfield_max = {field_max}"),
        &format!("image = \"bump\"\nheight = {height}"),
    );
    let d = design_scene(&s, &Target::Bump).expect("design");
    assert!(d.report.bounds_active > 0, "bounds must bind");
    let sc = s.scaling();
    let m = 40;
    let basis = ModalBasis {
        membrane: sc.membrane,
        modes_x: m,
        modes_y: m,
        lambda: sc.lambda,
        time: None,
    };
    let grid = PatchGrid::square(3);
    let w = (PI * PI / 4.0f64).sqrt(); // Parseval weight, square root
                                       // x_i = E_i / field_max; deformation / height = sum_i kappa x_i d_i
    let kappa = -sc.deformation_factor * -0.07 * field_max / height;
    let cols: Vec<Vec<f64>> = (0..9)
        .map(|i| {
            let patch = grid.patch(&sc.membrane, i % 3, i / 3);
            let r = patch_response(&basis, &[patch], &[kappa]);
            (0..m * m).map(|k| w * r[(k % m, k / m)]).collect()
        })
        .collect();
    // bump coefficients by Simpson quadrature of the separable factors
    let one_d = |j: usize| {
        let n = 4000;
        let h = PI / n as f64;
        let f =
            |x: f64| (2.0 / PI).powi(6) * x.powi(3) * (PI - x).powi(3) * ((j + 1) as f64 * x).sin();
        let mut acc = f(0.0) + f(PI);
        for i in 1..n {
            acc += if i % 2 == 1 { 4.0 } else { 2.0 } * f(i as f64 * h);
        }
        acc * h / 3.0 * 2.0 / PI
    };
    let c1: Vec<f64> = (0..m).map(one_d).collect();
    let t: Vec<f64> = (0..m * m).map(|k| w * c1[k % m] * c1[k / m]).collect();
    let norm_sq = ((2.0 / PI).powi(12) * PI.powi(13) * 518_400.0 / 6_227_020_800.0).powi(2);
    let (x, obj) = projected_gradient(&cols, &t, -1.0, 1.0);
    // objective relative to the target's norm, including its tail beyond M
    let tail = norm_sq - t.iter().map(|v| v * v).sum::<f64>();
    let reference = (obj + tail) / norm_sq;
    let ours = d.report.rel_l2_error.powi(2);
    assert!(
        crate::common::rel(ours, reference) < 1e-6,
        "clarabel {ours} vs projected gradient {reference} (x = {x:?})"
    );
    for e in &d.per_patch {
        assert!(e.abs() <= field_max * (1.0 + 1e-9));
    }
}

#[test]
fn zeta_hardware_with_free_field_keeps_both_bounds() {
    let s = scene(
        "resolution = 4\nhardware = \"zeta\"\nzeta_min = -0.05\nzeta_max = 0.02\nfield_max = 5e3",
        "image = \"bump\"\nheight = 1e-6",
    );
    let d = design_scene(&s, &Target::Bump).expect("design");
    let e = d.report.shared_field.expect("shared field");
    assert!(e > 0.0 && e <= 5e3 * (1.0 + 1e-9), "{e}");
    for z in &d.per_patch {
        assert!(
            *z >= -0.05 * (1.0 + 1e-9) && *z <= 0.02 * (1.0 + 1e-9),
            "{z}"
        );
    }
    assert!(d.report.rel_l2_error >= d.report.unbounded_rel_l2_error * (1.0 - 1e-6));
}

/// Zeta hardware with a free shared field and limits that admit a uniform zeta (here 0):
/// the splitting route takes it (the field is fixed at its bound, which loses nothing) and
/// agrees with the dense route, whose QP keeps the field as an unknown only when it must.
#[test]
fn a_free_field_takes_the_splitting_route_and_agrees_with_the_dense_one() {
    let target = crate::common::step_channel();
    let s = scene(
        "resolution = 16\nhardware = \"zeta\"\nzeta_min = -0.1\nzeta_max = 0.05\nfield_max = 1e4\nneighbour_max = 0.02",
        "image = \"bump\"\nheight = 1e-6",
    );
    let run = |route: eoshape::RouteChoice| {
        design_scene_with(&s, &target, &BoundedSettings::default().route(route))
            .expect("design")
            .report
    };
    let (split, dense) = (
        run(eoshape::RouteChoice::Splitting),
        run(eoshape::RouteChoice::Dense),
    );
    assert_eq!(split.solver.route, eoshape::Route::Splitting);
    assert_ne!(dense.solver.route, eoshape::Route::Splitting);
    let (a, b) = (split.solver.objective, dense.solver.objective);
    assert!((a - b).abs() <= 1e-6 * a, "splitting {a}, dense {b}");
    assert!(split.solver.optimality_gap <= 1e-6 * a);
    // the full field, reported as the shared field
    let e = split.shared_field.expect("a shared field");
    assert!((e - 1e4).abs() <= 1e-9 * 1e4, "{e}");
}

/// An L2 budget (the Joule heating) on a field-limited device: the splitting route's
/// multiplier search and the dense conic route reach the same optimum, the budget binds
/// and holds in the per-patch fields.
#[test]
fn an_l2_budget_by_its_multiplier_agrees_with_the_dense_cone() {
    let target = crate::common::step_channel();
    let p = 2e10;
    let s = scene(
        &format!(
            "resolution = 20\nhardware = \"field\"\nzeta = -0.07\nfield_max = 1e4\nbudget_l2 = {p}"
        ),
        "image = \"bump\"\nheight = 1e-6",
    );
    let run = |route: eoshape::RouteChoice| {
        design_scene_with(&s, &target, &BoundedSettings::default().route(route)).expect("design")
    };
    let (split, dense) = (
        run(eoshape::RouteChoice::Splitting),
        run(eoshape::RouteChoice::Dense),
    );
    assert_eq!(split.report.solver.route, eoshape::Route::Splitting);
    assert_eq!(dense.report.solver.route, eoshape::Route::Conic);
    let (a, b) = (split.report.solver.objective, dense.report.solver.objective);
    assert!((a - b).abs() <= 1e-7 * a, "splitting {a}, dense {b}");
    let spent: f64 = split.per_patch.iter().map(|e| e * e).sum();
    assert!(
        split.report.solver.active.budget_l2,
        "{:?}",
        split.report.solver
    );
    assert!(
        spent <= p * (1.0 + 1e-9) && spent >= p * (1.0 - 1e-6),
        "{spent} against {p}"
    );
    assert!(split
        .per_patch
        .iter()
        .all(|e| e.abs() <= 1e4 * (1.0 + 1e-9)));
    let sp = split.report.solver.detail.splitting().expect("its account");
    assert!(
        sp.solves > 1 && sp.budget_multiplier.is_some_and(|nu| nu > 0.0),
        "{sp:?}"
    );
}

#[test]
#[expect(clippy::float_cmp, reason = "a dead patch is exactly zero, not small")]
fn dead_patches_stay_at_zero() {
    let s = scene(
        "resolution = 4\nhardware = \"field\"\nzeta = -0.07\nfield_max = 1e8\ndead = [[0, 0], [2, 3]]",
        "image = \"bump\"\nheight = 1e-6",
    );
    let d = design_scene(&s, &Target::Bump).expect("design");
    // [row, col] in the csv layout: row 0 is the top (q = 3)
    assert_eq!(d.per_patch[3 * 4], 0.0);
    assert_eq!(d.per_patch[4 + 3], 0.0);
    let csv = d.per_patch_csv();
    let first: Vec<f64> = csv
        .lines()
        .next()
        .unwrap()
        .split(',')
        .map(|v| v.parse().unwrap())
        .collect();
    assert_eq!(first[0], 0.0);
}

#[test]
fn the_report_states_scaling_and_validity() {
    let s = scene(
        "resolution = 4\nhardware = \"field\"\nzeta = -0.07\nfield_max = 1e4",
        "image = \"bump\"\nheight = 1e-6\ntime = 5.0",
    );
    let d = design_scene(&s, &Target::Bump).expect("design");
    let r = &d.report;
    let sc = s.scaling();
    assert!(
        crate::common::rel(
            r.scaling.t_star,
            12e-3 * (0.04 / PI).powi(4) / (15.0 * 1e-12)
        ) < 1e-12
    );
    assert!(crate::common::rel(r.time.unwrap(), 5.0 / sc.t_star) < 1e-12);
    assert!(r.validity.alpha >= 0.0 && r.validity.deflection_to_gap >= 0.0);
    assert!(crate::common::rel(r.validity.epsilon, 100e-6 / (0.04 / PI)) < 1e-12);
    // a huge target on a slack sheet breaks the small-deflection assumption, and says so
    let big = Scene::from_toml(
        &scene_text(
            "resolution = 4\nhardware = \"field\"\nzeta = -0.07\nfield_max = 1e9",
            "image = \"bump\"\nheight = 50e-6",
        )
        .replace("tension = 15.0", "tension = 0.5"),
        Path::new("t.toml"),
    )
    .expect("scene");
    let d = design_scene(&big, &Target::Bump).expect("design");
    assert!(d.report.validity.deflection_to_gap > 0.1);
    assert!(
        d.report.validity.warnings.iter().any(|w| w.contains("h0")),
        "{:?}",
        d.report.validity.warnings
    );
    assert!(d.report.warnings.len() >= d.report.validity.warnings.len());
}

#[test]
fn unphysical_or_infeasible_scenes_are_errors() {
    let ok_act = "resolution = 4\nhardware = \"field\"\nzeta = -0.07\nfield_max = 1e4";
    let tgt = "image = \"bump\"\nheight = 1e-6";
    let bad = [
        (scene_text("resolution = 4\nhardware = \"zeta\"\nzeta_min = 0.1\nzeta_max = -0.1\nfield_max = 1e4", tgt), "zeta_min"),
        (scene_text("resolution = 4\nhardware = \"field\"\nzeta = -0.07\nfield_max = 0.0", tgt), "field_max"),
        (scene_text("resolution = 4\nhardware = \"field\"\nzeta = -0.07\nfield_max = -5.0", tgt), "field_max"),
        (scene_text(ok_act, tgt).replace("tension = 15.0", "tension = -1.0"), "tension"),
        (scene_text(ok_act, tgt).replace("film_thickness = 100e-6", "film_thickness = nan"), "film_thickness"),
        (scene_text(ok_act, tgt).replace("poisson_ratio = 0.5", "poisson_ratio = 0.6"), "poisson"),
        (scene_text(ok_act, tgt).replace("poisson_ratio = 0.5", "poisson_ratio = -1.0"), "poisson"),
        (scene_text(&format!("{ok_act}\ndead = [[4, 0]]"), tgt), "dead"),
        (scene_text(ok_act, "image = \"bump\"\nheight = -1e-6"), "height"),
        (scene_text("resolution = 4\nhardware = \"zeta\"\nzeta_min = -0.1\nzeta_max = 0.1\nfield_max = 1e3\nfield = 2e3", tgt), "field"),
        (scene_text("resolution = 0\nhardware = \"field\"\nzeta = -0.07\nfield_max = 1e4", tgt), "resolution"),
    ];
    for (text, key) in bad {
        let s = Scene::from_toml(&text, Path::new("bad.toml")).expect("parses");
        let e = design_scene(&s, &Target::Bump).expect_err(key);
        assert!(e.to_string().contains(key), "{key}: {e}");
    }
    // a value of the other kind of hardware, or a missing one, is refused when parsed
    for (act, key) in [
        (format!("{ok_act}\nzeta_min = -0.1"), "zeta_min does not apply to field hardware"),
        (format!("{ok_act}\nfield = 1e3"), "field does not apply to field hardware"),
        (
            "resolution = 4\nhardware = \"zeta\"\nzeta = -0.07\nzeta_min = -0.1\nzeta_max = 0.1\nfield_max = 1e4".into(),
            "zeta does not apply to zeta hardware",
        ),
        (
            "resolution = 4\nhardware = \"field\"\nfield_max = 1e4".into(),
            "actuation.zeta is required",
        ),
        (
            "resolution = 4\nhardware = \"zeta\"\nzeta_max = 0.1\nfield_max = 1e4".into(),
            "zeta_min and actuation.zeta_max are required",
        ),
    ] {
        let e = Scene::from_toml(&scene_text(&act, tgt), Path::new("bad.toml")).expect_err(key);
        assert!(e.to_string().contains(key), "{key}: {e}");
        assert!(e.to_string().contains("bad.toml"), "{e}");
    }
    // written back out, a scene reads back the same, for both kinds of hardware
    for act in [
        ok_act.to_string(),
        "resolution = [4, 3]\nhardware = \"zeta\"\nzeta_min = -0.1\nzeta_max = 0.05\nfield_max = 1e4\nfield = 5e3\nbudget_l2 = 2.0\nstuck = [[0, 1, 0.01]]".into(),
    ] {
        let s = scene(&act, tgt);
        let text = toml::to_string(&s).expect("a scene serialises");
        let back = Scene::from_toml(&text, Path::new("back.toml")).expect("and parses back");
        assert_eq!(back.actuation, s.actuation);
    }
    let typo = scene_text(ok_act, tgt).replace("film_thickness =", "film_thicknes =");
    assert!(Scene::from_toml(&typo, Path::new("typo.toml")).is_err());
    let s = scene(ok_act, tgt);
    assert_eq!(
        s.actuation.hardware,
        Hardware::Field {
            zeta: -0.07,
            field_max: 1e4
        }
    );
}

/// The shipped step channel (field hardware) and the same device with zeta hardware and a
/// free shared field, at D = 28: the active-set reduction (the default) and clarabel on the
/// full QP give the same optimum; the reduction's certificate holds and it is the path taken.
#[test]
fn the_active_set_reduction_gives_the_full_qp_optimum_on_the_shipped_device() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("targets/step-channel.toml");
    let shipped = Scene::from_path(&path).expect("shipped scene");
    let target =
        Target::from_image_path(&shipped.target_path().expect("image"), false).expect("image");
    let mut zeta = shipped.clone();
    zeta.actuation.hardware = Hardware::Zeta {
        zeta_min: -0.1,
        zeta_max: 0.05,
        field_max: shipped.actuation.hardware.field_max(),
        field: None,
    };
    for s in [&shipped, &zeta] {
        let fast = design_scene(s, &target).expect("active set").report;
        let full = design_scene_with(s, &target, &BoundedSettings::default().active_set(false))
            .expect("full QP")
            .report;
        let a = fast
            .solver
            .detail
            .active_set()
            .expect("the active-set route");
        assert_eq!(fast.solver.route, eoshape::Route::ActiveSet);
        assert!(!a.full_qp && a.reduced_unknowns < 100, "{a:?}");
        // the full QP goes to clarabel whole, with every cone
        assert_eq!(full.solver.route, eoshape::Route::Conic);
        let (ff, fu) = (fast.solver.objective, full.solver.objective);
        let (ga, gb) = (fast.solver.optimality_gap, full.solver.optimality_gap);
        // both are within their certified gaps of the one optimum
        assert!(ff - fu <= ga + 1e-12, "{ff} vs {fu} ({a:?})");
        assert!(fu - ff <= gb + 1e-12, "{ff} vs {fu} (gap {gb})");
        assert!(a.optimality_gap <= 1e-8 * ff, "{a:?}");
        assert!(crate::common::rel(ff, fu) < 1e-8, "{ff} vs {fu}");
        assert!(fast.bounds_active >= full.bounds_active);
    }
}

/// The keys a table of the scene parser takes, read from its refusal of an unknown key
/// (`expected one of `a`, `b`, ...`), so that the list is the parser's own.
fn parser_keys(shipped: &str, table: &str) -> Vec<String> {
    let text = if table.is_empty() {
        format!("{shipped}\n[zz_unknown]\nx = 1\n")
    } else if table == "actuation.gate" {
        format!("{shipped}\n[actuation.gate]\nzz_unknown = 1\n")
    } else {
        shipped.replacen(
            &format!("[{table}]\n"),
            &format!("[{table}]\nzz_unknown = 1\n"),
            1,
        )
    };
    let err = Scene::from_toml(&text, Path::new("scene.toml"))
        .expect_err("an unknown key is refused")
        .to_string();
    let expected = err
        .split_once("expected")
        .unwrap_or_else(|| panic!("{table}: {err}"))
        .1;
    expected
        .split('`')
        .skip(1)
        .step_by(2)
        .map(|k| {
            if table.is_empty() {
                k.to_string()
            } else {
                format!("{table}.{k}")
            }
        })
        .collect()
}

/// `docs/scene.md` lists every key the scene parser takes, and nothing it does not read
/// except the deprecated alias `fluid.gap`, which parses to the same scene with a
/// deprecation line.
#[test]
fn the_scene_reference_lists_every_key_the_parser_takes() {
    let page = std::fs::read_to_string(crate::common::repo_path("docs/scene.md")).unwrap();
    let documented: std::collections::BTreeSet<String> = page
        .lines()
        .filter_map(|l| l.strip_prefix("| `"))
        .filter_map(|l| l.split_once('`').map(|(k, _)| k.to_string()))
        .collect();
    let shipped =
        std::fs::read_to_string(crate::common::repo_path("targets/step-channel.toml")).unwrap();
    let tables = parser_keys(&shipped, "");
    assert_eq!(tables, ["sheet", "fluid", "actuation", "target"]);
    let mut accepted = std::collections::BTreeSet::new();
    for table in tables.iter().map(String::as_str).chain(["actuation.gate"]) {
        let keys = parser_keys(&shipped, table);
        assert!(keys.len() >= 3, "{table}: {keys:?}");
        accepted.extend(keys);
    }
    let missing: Vec<_> = accepted.difference(&documented).collect();
    assert!(
        missing.is_empty(),
        "keys docs/scene.md does not list: {missing:?}"
    );
    let extra: Vec<_> = documented.difference(&accepted).collect();
    assert!(
        extra.iter().all(|k| *k == "fluid.gap"),
        "keys docs/scene.md lists that the parser refuses: {extra:?}"
    );
    // the deprecated name reads as the new one, with one line saying so
    let new = Scene::from_toml(&shipped, Path::new("scene.toml")).unwrap();
    assert!(new.deprecations.is_empty());
    let old = Scene::from_toml(
        &shipped.replace("film_thickness = ", "gap = "),
        Path::new("scene.toml"),
    )
    .unwrap();
    assert_eq!(old.fluid, new.fluid);
    assert_eq!(old.deprecations.len(), 1, "{:?}", old.deprecations);
    assert!(old.deprecations[0].contains("fluid.film_thickness"));
    let both = Scene::from_toml(
        &shipped.replace("film_thickness = ", "gap = 1e-4\nfilm_thickness = "),
        Path::new("scene.toml"),
    );
    assert!(both.is_err(), "both names at once");
    let design = design_scene(&old, &Target::Bump).unwrap();
    assert!(
        design
            .report
            .warnings
            .iter()
            .any(|w| w.contains("fluid.gap is deprecated")),
        "{:?}",
        design.report.warnings
    );
}
