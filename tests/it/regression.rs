//! Regression suite on the reconstruction error: `tests/golden/core.json` holds
//! rel_l2_error, max, min and the amplitude norm for fixed (target, D, lambda, t, method)
//! cases. A value that moves past its tolerance fails the test.
//!
//! When a change is meant to move them, regenerate the file and see what moved:
//! `EOSHAPE_BLESS=1 scripts/test`.

use serde::{Deserialize, Serialize};
use std::f64::consts::PI;
use std::path::PathBuf;

use eoshape::{design, DesignSettings, Method, PatchGrid, Target};

/// Tolerances: the error is a minimum and stable to rounding; the extremes and the
/// amplitudes inherit the conditioning of the Gram matrix (~1e10 at D = 28), so they get
/// looser, stated bounds.
const REL_ERROR_TOL: f64 = 1e-6;
const EXTREME_ABS_TOL: f64 = 1e-5;
const AMP_NORM_REL_TOL: f64 = 1e-4;

#[derive(Serialize, Deserialize, Clone, Debug)]
struct Case {
    target: String,
    resolution: usize,
    lambda: f64,
    time: Option<f64>,
    method: String,
    rel_l2_error: f64,
    max: f64,
    min: f64,
    amplitude_norm: f64,
}

fn cases() -> Vec<(String, usize, f64, Option<f64>, Method)> {
    vec![
        ("step-channel.png".into(), 28, 0.0, None, Method::Gauge),
        ("step-channel.png".into(), 14, 1e-3, None, Method::Gauge),
        ("step-channel.png".into(), 14, 0.0, Some(0.5), Method::Gauge),
        ("bump".into(), 4, 0.0, None, Method::Gauge),
        ("bump".into(), 6, 0.0, None, Method::Gauge),
        ("bump".into(), 8, 0.0, None, Method::Gauge),
        ("bump".into(), 8, 1.0, None, Method::EigThreshold),
        ("smooth-dimples.png".into(), 12, 0.0, None, Method::Gauge),
        (
            "smooth-dimples.png".into(),
            12,
            1.0,
            None,
            Method::Orthogonal,
        ),
        ("thin-lines.png".into(), 20, 0.0, None, Method::Gauge),
        ("thin-lines.png".into(), 20, 1e-3, None, Method::Orthogonal),
        (
            "step-channel.png".into(),
            28,
            10.0,
            None,
            Method::Orthogonal,
        ),
        ("step-channel.png".into(), 16, 0.0, None, Method::Tikhonov),
        // the default route: exact decoupling, its own automatic modes (bounds, then the
        // a-posteriori doubling), so its numbers are the converged ones
        ("step-channel.png".into(), 28, 0.0, None, Method::Spectral),
        ("step-channel.png".into(), 28, 10.0, None, Method::Spectral),
        ("step-channel.png".into(), 14, 1e-3, None, Method::Spectral),
        (
            "step-channel.png".into(),
            14,
            0.0,
            Some(0.5),
            Method::Spectral,
        ),
        ("step-channel.png".into(), 64, 0.0, None, Method::Spectral),
        ("bump".into(), 4, 0.0, None, Method::Spectral),
        ("bump".into(), 8, 1.0, None, Method::Spectral),
        ("smooth-dimples.png".into(), 12, 1.0, None, Method::Spectral),
        ("thin-lines.png".into(), 20, 1e-3, None, Method::Spectral),
    ]
}

fn golden_path() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/golden/core.json")
}

fn run(target: &str, d: usize, lambda: f64, time: Option<f64>, method: Method) -> Case {
    let t = if target == "bump" {
        Target::Bump
    } else {
        let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("targets")
            .join(target);
        Target::from_image_path(&p, false).expect("shipped target")
    };
    let s = DesignSettings::default()
        .grid(PatchGrid::square(d))
        .lambda(lambda)
        .time(time)
        .method(method);
    let r = design(&t, &s).expect("design").report;
    Case {
        target: target.into(),
        resolution: d,
        lambda,
        time,
        method: method.name().into(),
        rel_l2_error: r.rel_l2_error,
        max: r.max,
        min: r.min,
        amplitude_norm: r.amplitude_norm,
    }
}

fn moved(old: &Case, new: &Case) -> Vec<String> {
    let mut out = Vec::new();
    let rel = |a: f64, b: f64| (a - b).abs() / b.abs().max(f64::MIN_POSITIVE);
    if rel(new.rel_l2_error, old.rel_l2_error) > REL_ERROR_TOL {
        out.push(format!(
            "rel_l2_error {} -> {}",
            old.rel_l2_error, new.rel_l2_error
        ));
    }
    if (new.max - old.max).abs() > EXTREME_ABS_TOL {
        out.push(format!("max {} -> {}", old.max, new.max));
    }
    if (new.min - old.min).abs() > EXTREME_ABS_TOL {
        out.push(format!("min {} -> {}", old.min, new.min));
    }
    if rel(new.amplitude_norm, old.amplitude_norm) > AMP_NORM_REL_TOL {
        out.push(format!(
            "amplitude_norm {} -> {}",
            old.amplitude_norm, new.amplitude_norm
        ));
    }
    out
}

#[test]
fn reconstruction_errors_match_the_golden_file() {
    let fresh: Vec<Case> = cases()
        .into_iter()
        .map(|(t, d, l, time, m)| run(&t, d, l, time, m))
        .collect();
    let bless = std::env::var_os("EOSHAPE_BLESS").is_some();
    let old: Vec<Case> = std::fs::read_to_string(golden_path())
        .ok()
        .and_then(|s| serde_json::from_str(&s).ok())
        .unwrap_or_default();
    let mut report = Vec::new();
    for new in &fresh {
        let key = |c: &Case| {
            (
                c.target.clone(),
                c.resolution,
                c.lambda.to_bits(),
                c.time.map(f64::to_bits),
                c.method.clone(),
            )
        };
        match old.iter().find(|o| key(o) == key(new)) {
            Some(o) => {
                for m in moved(o, new) {
                    report.push(format!(
                        "{} D={} lambda={} t={:?} {}: {m}",
                        new.target, new.resolution, new.lambda, new.time, new.method
                    ));
                }
            }
            None => report.push(format!(
                "{} D={} lambda={} t={:?} {}: new case",
                new.target, new.resolution, new.lambda, new.time, new.method
            )),
        }
    }
    if bless {
        let text = serde_json::to_string_pretty(&fresh).expect("serialise") + "\n";
        std::fs::write(golden_path(), text).expect("write golden file");
        eprintln!(
            "blessed {} cases; moved:\n{}",
            fresh.len(),
            report.join("\n")
        );
        return;
    }
    assert_eq!(
        old.len(),
        fresh.len(),
        "golden file has {} cases, suite has {}",
        old.len(),
        fresh.len()
    );
    assert!(
        report.is_empty(),
        "values moved past tolerance:\n{}",
        report.join("\n")
    );
}

/// The shipped device's bounded design (`targets/step-channel.toml`), in `tests/golden/scene.json`.
/// The deformation of a least-squares optimum is unique, its patch values are not (the
/// gauge), so the error and the deformation's extremes are held, not the patch values.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
struct SceneCase {
    scene: String,
    rel_l2_error: f64,
    unbounded_rel_l2_error: f64,
    deformation_max: f64,
    deformation_min: f64,
}

/// The interior-point solve stops at a 1e-8 duality gap.
const SCENE_REL_TOL: f64 = 1e-6;
const SCENE_EXTREME_REL_TOL: f64 = 1e-4;

#[test]
fn bounded_design_of_the_shipped_scene_matches_the_golden_file() {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("targets/step-channel.toml");
    let scene = eoshape::Scene::from_path(&path).expect("scene");
    let target =
        Target::from_image_path(&scene.target_path().expect("image"), false).expect("image");
    let r = eoshape::design_scene(&scene, &target)
        .expect("bounded design")
        .report;
    let fresh = SceneCase {
        scene: "step-channel.toml".into(),
        rel_l2_error: r.rel_l2_error,
        unbounded_rel_l2_error: r.unbounded_rel_l2_error,
        deformation_max: r.deformation_max,
        deformation_min: r.deformation_min,
    };
    let golden = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/golden/scene.json");
    if std::env::var_os("EOSHAPE_BLESS").is_some() {
        let old = std::fs::read_to_string(&golden).unwrap_or_default();
        std::fs::write(
            &golden,
            serde_json::to_string_pretty(&fresh).expect("json") + "\n",
        )
        .expect("write");
        eprintln!("blessed scene case (was: {})", old.trim());
        return;
    }
    let old: SceneCase =
        serde_json::from_str(&std::fs::read_to_string(&golden).expect("golden scene file"))
            .expect("golden json");
    let rel = |a: f64, b: f64| (a - b).abs() / b.abs();
    assert!(
        rel(fresh.rel_l2_error, old.rel_l2_error) <= SCENE_REL_TOL,
        "{fresh:?} vs {old:?}"
    );
    assert!(
        rel(fresh.unbounded_rel_l2_error, old.unbounded_rel_l2_error) <= SCENE_REL_TOL,
        "{fresh:?} vs {old:?}"
    );
    assert!(
        rel(fresh.deformation_max, old.deformation_max) <= SCENE_EXTREME_REL_TOL,
        "{fresh:?} vs {old:?}"
    );
    assert!(
        rel(fresh.deformation_min, old.deformation_min) <= SCENE_EXTREME_REL_TOL,
        "{fresh:?} vs {old:?}"
    );
    // the device cannot follow the unbounded design: the bounds bind and cost accuracy
    assert!(r.bounds_active > 0 && r.rel_l2_error > r.unbounded_rel_l2_error);
    for e in &eoshape::design_scene(&scene, &target)
        .expect("again")
        .per_patch
    {
        assert!(e.abs() <= 1.0e4 * (1.0 + 1e-9));
    }
}

/// Sequence designs in `tests/golden/sequence.json`: a bump travelling along x at D = 28
/// over K = 16 frames (from rest), and the same motion as a periodic drive at D = 16, K = 8.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
struct SequenceCase {
    name: String,
    rel_l2_error: f64,
    static_rel_l2_error: f64,
    /// The naive drive (each frame's steady design held): how far the sheet lags.
    held_rel_l2_error: f64,
    drive_overshoot: f64,
    frame_errors: Vec<f64>,
    modes: usize,
    drive_max_abs: f64,
}

fn sequence_cases() -> Vec<SequenceCase> {
    use eoshape::{design_sequence, travelling_targets, Membrane, SequenceSettings};
    let bump = crate::common::bump_image(280, 280, PI / 4.0, PI / 2.0, PI / 6.0);
    let run = |name: &str, d: usize, k: usize, dt: f64, periodic: bool| {
        let times: Vec<f64> = (1..=k).map(|f| f as f64 * dt).collect();
        let targets =
            travelling_targets(&bump, &Membrane::default(), (4.0, 0.0), &times).expect("frames");
        let s = SequenceSettings::default()
            .grid(PatchGrid::square(d))
            .frame_times(times)
            .periodic(periodic);
        let r = design_sequence(&targets, &s).expect("sequence").report;
        SequenceCase {
            name: name.into(),
            rel_l2_error: r.rel_l2_error,
            static_rel_l2_error: r.static_rel_l2_error,
            held_rel_l2_error: r.held_rel_l2_error,
            drive_overshoot: r.drive_overshoot,
            frame_errors: r
                .frame_errors
                .iter()
                .map(|f| f.rel_l2_error.unwrap_or(f64::NAN))
                .collect(),
            modes: r.modes,
            drive_max_abs: r.amplitude_max.abs().max(r.amplitude_min.abs()),
        }
    };
    vec![
        run(
            "travelling bump, D = 28, K = 16, dt = 0.025",
            28,
            16,
            0.025,
            false,
        ),
        run(
            "periodic travelling bump, D = 16, K = 8, dt = 0.05",
            16,
            8,
            0.05,
            true,
        ),
    ]
}

#[test]
fn sequence_errors_match_the_golden_file() {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/golden/sequence.json");
    let fresh = sequence_cases();
    if std::env::var_os("EOSHAPE_BLESS").is_some() {
        let text = serde_json::to_string_pretty(&fresh).expect("serialise") + "\n";
        std::fs::write(&path, text).expect("write golden file");
        return;
    }
    let old: Vec<SequenceCase> =
        serde_json::from_str(&std::fs::read_to_string(&path).expect("golden file"))
            .expect("golden json");
    assert_eq!(old.len(), fresh.len());
    let rel = |a: f64, b: f64| (a - b).abs() / b.abs().max(f64::MIN_POSITIVE);
    for (o, n) in old.iter().zip(&fresh) {
        assert_eq!(o.name, n.name);
        assert!(
            rel(n.rel_l2_error, o.rel_l2_error) < REL_ERROR_TOL,
            "{}: {} -> {}",
            o.name,
            o.rel_l2_error,
            n.rel_l2_error
        );
        assert!(
            rel(n.static_rel_l2_error, o.static_rel_l2_error) < REL_ERROR_TOL,
            "{}",
            o.name
        );
        assert!(
            rel(n.held_rel_l2_error, o.held_rel_l2_error) < REL_ERROR_TOL,
            "{}",
            o.name
        );
        assert!(
            rel(n.drive_overshoot, o.drive_overshoot) < AMP_NORM_REL_TOL,
            "{}",
            o.name
        );
        for (a, b) in n.frame_errors.iter().zip(&o.frame_errors) {
            assert!(
                rel(*a, *b) < REL_ERROR_TOL,
                "{}: frame error {b} -> {a}",
                o.name
            );
        }
        assert!(
            rel(n.drive_max_abs, o.drive_max_abs) < AMP_NORM_REL_TOL,
            "{}",
            o.name
        );
    }
}

/// Constrained designs in `tests/golden/constrained.json`: bounds with a neighbour limit on
/// the step channel, budgets with stuck and tied patches on the smooth dimples.
#[derive(Serialize, Deserialize, Clone, Debug)]
struct ConstrainedCase {
    name: String,
    route: String,
    rel_l2_error: f64,
    unconstrained_rel_l2_error: f64,
    amplitude_norm: f64,
    #[serde(default)]
    weighted_rel_l2_error: Option<f64>,
}

fn constrained_cases() -> Vec<ConstrainedCase> {
    let image = |name: &str| {
        let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("targets")
            .join(name);
        Target::from_image_path(&p, false).expect("target")
    };
    let weight = || {
        let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("targets/step-channel-weight.pgm");
        eoshape::Weight::from_image_path(&p).expect("weight")
    };
    let mut cases: Vec<(
        &str,
        &str,
        usize,
        eoshape::Constraints,
        Option<eoshape::Weight>,
    )> = vec![
        (
            "step channel D=16, |a| <= 2, neighbour 1",
            "step-channel.png",
            16,
            eoshape::Constraints::default()
                .amplitude_max(Some(2.0))
                .neighbour_max(Some(1.0)),
            None,
        ),
        (
            "step channel D=20, a in [-1, 3] (bounds only)",
            "step-channel.png",
            20,
            eoshape::Constraints::default()
                .amplitude_min(Some(-1.0))
                .amplitude_max(Some(3.0)),
            None,
        ),
        (
            "smooth dimples D=12, L1 40 and L2 30, stuck and tied",
            "smooth-dimples.png",
            12,
            eoshape::Constraints::default()
                .budget_l1(Some(40.0))
                .budget_l2(Some(30.0))
                .stuck(vec![(0, 0, 0.5), (11, 3, -0.25)])
                .tied(vec![vec![[5, 5], [5, 6], [6, 6]]]),
            None,
        ),
    ];
    cases.push((
        "step channel D=14, weighted (right third don't care)",
        "step-channel.png",
        14,
        eoshape::Constraints::default(),
        Some(weight()),
    ));
    cases
        .into_iter()
        .map(|(name, file, d, constraints, weight)| {
            let s = DesignSettings::default()
                .grid(PatchGrid::square(d))
                .constraints(constraints)
                .weight(weight);
            let r = design(&image(file), &s).expect("constrained design").report;
            let route = r
                .constraints
                .as_ref()
                .map_or("Weighted".to_string(), |c| format!("{:?}", c.route));
            ConstrainedCase {
                name: name.into(),
                route,
                weighted_rel_l2_error: r.weighted.as_ref().map(|w| w.weighted_rel_l2_error),
                rel_l2_error: r.rel_l2_error,
                unconstrained_rel_l2_error: r.unconstrained_rel_l2_error.expect("set"),
                amplitude_norm: r.amplitude_norm,
            }
        })
        .collect()
}

#[test]
fn constrained_errors_match_the_golden_file() {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/golden/constrained.json");
    let fresh = constrained_cases();
    if std::env::var_os("EOSHAPE_BLESS").is_some() {
        let text = serde_json::to_string_pretty(&fresh).expect("serialise") + "\n";
        std::fs::write(&path, text).expect("write golden file");
        return;
    }
    let old: Vec<ConstrainedCase> =
        serde_json::from_str(&std::fs::read_to_string(&path).expect("golden file"))
            .expect("golden json");
    assert_eq!(old.len(), fresh.len());
    let rel = |a: f64, b: f64| (a - b).abs() / b.abs().max(f64::MIN_POSITIVE);
    for (o, n) in old.iter().zip(&fresh) {
        assert_eq!((&o.name, &o.route), (&n.name, &n.route));
        // a constrained optimum is certified to 1e-9 in the squared error
        assert!(
            rel(n.rel_l2_error, o.rel_l2_error) < REL_ERROR_TOL,
            "{}: {} -> {}",
            o.name,
            o.rel_l2_error,
            n.rel_l2_error
        );
        assert!(
            rel(n.unconstrained_rel_l2_error, o.unconstrained_rel_l2_error) < REL_ERROR_TOL,
            "{}",
            o.name
        );
        assert!(
            rel(n.amplitude_norm, o.amplitude_norm) < AMP_NORM_REL_TOL,
            "{}: amplitude norm {} -> {}",
            o.name,
            o.amplitude_norm,
            n.amplitude_norm
        );
        match (o.weighted_rel_l2_error, n.weighted_rel_l2_error) {
            (Some(a), Some(b)) => assert!(rel(b, a) < REL_ERROR_TOL, "{}: {a} -> {b}", o.name),
            (None, None) => {}
            other => panic!("{}: weighted error {other:?}", o.name),
        }
    }
}
