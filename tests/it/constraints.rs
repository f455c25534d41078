//! Hardware constraints on plain and scene designs, read back from the output files.

use crate::cli::{eoshape, one_line_error, read_json, scratch};
use crate::common::repo_path;

/// amplitudes.csv (or field.csv) rows, top row first.
fn grid_file(path: &std::path::Path) -> Vec<Vec<f64>> {
    std::fs::read_to_string(path)
        .expect("read")
        .lines()
        .map(|l| l.split(',').map(|v| v.parse().expect("number")).collect())
        .collect()
}

#[test]
#[expect(
    clippy::float_cmp,
    reason = "stuck and tied values are written as the numbers given"
)]
fn cli_limits_hold_in_the_written_amplitudes() {
    let out = scratch("limits");
    let o = eoshape(&[
        "design",
        &repo_path("targets/smooth-dimples.png")
            .display()
            .to_string(),
        "--resolution",
        "10",
        "--amplitude-max",
        "6",
        "--neighbour-max",
        "2.5",
        "--neighbour-diagonal",
        "--budget-l1",
        "250",
        "--stuck",
        "0,0,1.25",
        "--stuck",
        "9,9,-0.5",
        "--tie",
        "4,4:4,5:5,5",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let a = grid_file(&out.join("amplitudes.csv"));
    assert_eq!((a.len(), a[0].len()), (10, 10));
    let tol = 1e-9;
    for row in &a {
        for v in row {
            assert!(v.abs() <= 6.0 * (1.0 + tol), "{v}");
        }
    }
    for r in 0..10 {
        for c in 0..10 {
            let mut nb = vec![];
            if c + 1 < 10 {
                nb.push((r, c + 1));
            }
            if r + 1 < 10 {
                nb.push((r + 1, c));
                if c + 1 < 10 {
                    nb.push((r + 1, c + 1));
                }
                if c > 0 {
                    nb.push((r + 1, c - 1));
                }
            }
            for (r2, c2) in nb {
                let d = (a[r][c] - a[r2][c2]).abs();
                assert!(d <= 2.5 * (1.0 + tol), "[{r},{c}]-[{r2},{c2}]: {d}");
            }
        }
    }
    let l1: f64 = a.iter().flatten().map(|v| v.abs()).sum();
    assert!(l1 <= 250.0 * (1.0 + tol), "{l1}");
    assert_eq!(a[0][0], 1.25);
    assert_eq!(a[9][9], -0.5);
    assert_eq!(a[4][4], a[4][5]);
    assert_eq!(a[4][4], a[5][5]);
    let r = read_json(&out.join("report.json"));
    let c = &r["constraints"];
    assert_eq!(c["route"], "conic");
    assert_eq!(c["status"], "solved");
    assert_eq!(c["active"]["stuck"], 2);
    assert_eq!(c["active"]["tied_groups"], 1);
    assert!(c["active"]["neighbour"].as_u64().unwrap() > 0);
    assert!(c["max_violation"].as_f64().unwrap() <= 1e-9);
    let (e, free) = (
        r["rel_l2_error"].as_f64().unwrap(),
        r["unconstrained_rel_l2_error"].as_f64().unwrap(),
    );
    assert!(e > free, "{e} vs {free}");
}

#[test]
fn conflicting_limits_are_one_line_and_write_nothing() {
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (
            vec!["--amplitude-max", "1", "--stuck", "0,0,2"],
            "outside the bounds",
        ),
        (
            vec![
                "--budget-l1",
                "1",
                "--stuck",
                "0,0,0.75",
                "--stuck",
                "1,1,-0.75",
            ],
            "budget_l1",
        ),
        (
            vec!["--budget-l2", "0.1", "--stuck", "0,0,0.5"],
            "budget_l2",
        ),
        (
            vec![
                "--neighbour-max",
                "0.1",
                "--stuck",
                "0,0,0",
                "--stuck",
                "0,1,1",
            ],
            "neighbour_max",
        ),
        (
            vec!["--stuck", "0,0,1", "--stuck", "0,1,2", "--tie", "0,0:0,1"],
            "different values",
        ),
        (vec!["--stuck", "0,9,1"], "off the 4 x 4 grid"),
        (vec!["--tie", "0,0:x"], "--tie wants"),
        (vec!["--neighbour-max", "-1"], "neighbour_max"),
        (
            vec!["--amplitude-max", "1", "--method", "gauge"],
            "spectral",
        ),
    ];
    for (flags, want) in cases {
        let out = scratch("conflict");
        let mut args = vec!["design", "bump", "--resolution", "4"];
        args.extend(flags.iter().copied());
        let o_str = out.to_str().unwrap().to_string();
        args.extend(["--out", &o_str]);
        one_line_error(&eoshape(&args), want);
        assert!(!out.exists(), "{flags:?} wrote {}", out.display());
    }
}

#[test]
fn a_scene_takes_neighbour_limits_budgets_and_stuck_patches_in_its_units() {
    let path = repo_path("targets/step-channel.toml");
    let text = std::fs::read_to_string(&path).expect("scene");
    let extra = "neighbour_max = 4000.0\nbudget_l2 = 2.0e9\nstuck = [[0, 0, 2500.0]]\ntied = [[[10, 10], [10, 11]]]\n";
    let text = text.replace(
        "field_max = 1.0e4        # V/m\n",
        &format!("field_max = 1.0e4\nresolution_note = 0\n{extra}"),
    );
    // an unknown key is refused
    let bad = eoshape::Scene::from_toml(&text, &path);
    assert!(bad.is_err());
    let text = text
        .replace("resolution_note = 0\n", "")
        .replace("resolution = 28", "resolution = 12");
    let scene = eoshape::Scene::from_toml(&text, &path).expect("scene with limits");
    let target = crate::common::step_channel();
    let d = eoshape::design_scene(&scene, &target).expect("design");
    let r = &d.report;
    assert_eq!(r.solver.route, eoshape::Route::Conic);
    limits_hold(&d);
    let e = &d.per_patch;
    assert!(e.iter().map(|v| v * v).sum::<f64>() <= 2.0e9 * (1.0 + 1e-9));
    let used: f64 = e.iter().map(|v| v * v).sum();
    assert!(
        r.solver.active.neighbour > 0 && r.solver.active.budget_l2,
        "{:?} l2 used {used:e}",
        r.solver
    );
    assert!(r.rel_l2_error > r.unbounded_rel_l2_error);
}

#[test]
fn a_weight_image_counts_where_it_is_dark_and_is_reported() {
    let out = scratch("weighted");
    let o = eoshape(&[
        "design",
        &repo_path("targets/step-channel.png").display().to_string(),
        "--resolution",
        "12",
        "--weight",
        &repo_path("targets/step-channel-weight.pgm")
            .display()
            .to_string(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let r = read_json(&out.join("report.json"));
    let w = &r["weighted"];
    let (we, wu) = (
        w["weighted_rel_l2_error"].as_f64().unwrap(),
        w["unweighted_design_weighted_error"].as_f64().unwrap(),
    );
    // the weighted design is at least as good where it counts, and worse overall
    assert!(we <= wu * (1.0 + 1e-9), "{we} vs {wu}");
    assert!(
        r["rel_l2_error"].as_f64().unwrap() >= r["unconstrained_rel_l2_error"].as_f64().unwrap()
    );
    assert!(w["iterations"].as_u64().unwrap() > 0);
    // the solve stops on the estimated gap; the residual is what it reached
    assert!(w["gap_estimate"].as_f64().unwrap() <= 1e-6, "{w}");
    assert!(w["relative_residual"].as_f64().unwrap() < 1e-3, "{w}");
    let nodes = w["quadrature_nodes"].as_array().unwrap();
    assert!(nodes.iter().all(|g| g.as_u64().unwrap() % 280 == 0), "{w}");
    // weights with bounds: the constrained route on the weighted objective
    let out2 = scratch("weighted-bounded");
    let o = eoshape(&[
        "design",
        &repo_path("targets/step-channel.png").display().to_string(),
        "--resolution",
        "8",
        "--weight",
        &repo_path("targets/step-channel-weight.pgm")
            .display()
            .to_string(),
        "--amplitude-max",
        "3",
        "--out",
        out2.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let r = read_json(&out2.join("report.json"));
    assert!(r["weighted"]["weighted_rel_l2_error"].as_f64().unwrap() > 0.0);
    assert_eq!(r["constraints"]["status"], "solved");
    for row in grid_file(&out2.join("amplitudes.csv")) {
        for v in row {
            assert!(v.abs() <= 3.0 * (1.0 + 1e-9), "{v}");
        }
    }
    // a blank weight and a scene with a weight are refused
    let blank = std::env::temp_dir().join(format!("eoshape-white-{}.pgm", std::process::id()));
    let mut bytes = b"P5\n4 4\n255\n".to_vec();
    bytes.extend([255u8; 16]);
    std::fs::write(&blank, bytes).expect("write");
    let o = eoshape(&[
        "design",
        "bump",
        "--resolution",
        "4",
        "--weight",
        blank.to_str().unwrap(),
        "--out",
        scratch("blank").to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("zero everywhere"),
        "{err}"
    );
    let o = eoshape(&[
        "design",
        "--scene",
        repo_path("targets/step-channel.toml").to_str().unwrap(),
        "--weight",
        blank.to_str().unwrap(),
        "--out",
        scratch("sw").to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    let _ = std::fs::remove_file(&blank);
}

#[test]
fn a_scene_weight_of_ones_is_the_unweighted_scene_and_a_mask_is_reported() {
    let dir = std::env::temp_dir().join(format!("eoshape-scene-weight-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let mut black = b"P5\n1 1\n255\n".to_vec();
    black.push(0);
    std::fs::write(dir.join("ones.pgm"), black).expect("write");
    std::fs::copy(
        repo_path("targets/step-channel.png"),
        dir.join("step-channel.png"),
    )
    .expect("copy");
    std::fs::copy(
        repo_path("targets/step-channel-weight.pgm"),
        dir.join("step-channel-weight.pgm"),
    )
    .expect("copy");
    let text = std::fs::read_to_string(repo_path("targets/step-channel.toml"))
        .expect("scene")
        .replace("resolution = 28", "resolution = 10");
    let with = |w: &str| text.replace("height = 1e-6", &format!("height = 1e-6\nweight = \"{w}\""));
    let target = crate::common::step_channel();
    let path = dir.join("scene.toml");
    let plain = eoshape::Scene::from_toml(&text, &path).expect("scene");
    let ones = eoshape::Scene::from_toml(&with("ones.pgm"), &path).expect("scene");
    let a = eoshape::design_scene(&plain, &target).expect("plain");
    let b = eoshape::design_scene(&ones, &target).expect("ones");
    let (ea, eb) = (a.report.rel_l2_error, b.report.rel_l2_error);
    assert!(crate::common::rel(eb, ea) < 1e-7, "{eb} vs {ea}");
    let w = b.report.weighted.as_ref().expect("weighted");
    assert!(crate::common::rel(w.weighted_rel_l2_error, ea) < 1e-7);
    // a mask: the weighted error is reported and the bounds hold
    let masked = eoshape::Scene::from_toml(&with("step-channel-weight.pgm"), &path).expect("scene");
    let c = eoshape::design_scene(&masked, &target).expect("masked");
    let wc = c.report.weighted.as_ref().expect("weighted");
    assert!(wc.weighted_rel_l2_error > 0.0 && wc.weighted_rel_l2_error < 1.0);
    assert!(c.per_patch.iter().all(|v| v.abs() <= 1e4 * (1.0 + 1e-9)));
    let _ = std::fs::remove_dir_all(&dir);
}

/// The step channel with a neighbour limit, a stuck and a tied pair, at `d` patches a side.
fn limited_step_channel(d: usize) -> (eoshape::Scene, eoshape::Target) {
    let path = repo_path("targets/step-channel.toml");
    let text = std::fs::read_to_string(&path).expect("scene");
    let extra = "neighbour_max = 4000.0\nstuck = [[0, 0, 2500.0]]\ntied = [[[10, 10], [10, 11]]]\n";
    let text = text
        .replace(
            "field_max = 1.0e4        # V/m\n",
            &format!("field_max = 1.0e4\n{extra}"),
        )
        .replace("resolution = 28", &format!("resolution = {d}"));
    let scene = eoshape::Scene::from_toml(&text, &path).expect("scene with limits");
    let target = scene.open_target().expect("image");
    (scene, target)
}

/// Every limit of [`limited_step_channel`] holds to 1e-9 of its scale.
#[expect(
    clippy::float_cmp,
    reason = "tied patches share one number, not two close ones"
)]
fn limits_hold(d: &eoshape::SceneDesign) {
    let grid = d.grid;
    let e = &d.per_patch;
    let at = |row: usize, col: usize| e[(grid.ny - 1 - row) * grid.nx + col];
    assert!((at(0, 0) - 2500.0).abs() <= 1e-9 * 2500.0, "{}", at(0, 0));
    assert_eq!(at(10, 10), at(10, 11));
    let tol = 1e-9;
    assert!(e.iter().all(|v| v.abs() <= 1e4 * (1.0 + tol)));
    for q in 0..grid.ny {
        for p in 0..grid.nx {
            let i = q * grid.nx + p;
            if p + 1 < grid.nx {
                assert!((e[i] - e[i + 1]).abs() <= 4000.0 * (1.0 + tol));
            }
            if q + 1 < grid.ny {
                assert!((e[i] - e[i + grid.nx]).abs() <= 4000.0 * (1.0 + tol));
            }
        }
    }
}

#[test]
fn the_splitting_route_agrees_with_clarabel_where_both_run() {
    let (scene, target) = limited_step_channel(20);
    let dense = eoshape::design_scene_with(
        &scene,
        &target,
        &eoshape::BoundedSettings::default().route(eoshape::RouteChoice::Dense),
    );
    // 400 unknowns with neighbour limits: the splitting route by default
    let split = eoshape::design_scene(&scene, &target).expect("splitting");
    assert_eq!(split.report.solver.route, eoshape::Route::Splitting);
    limits_hold(&split);
    let dense = dense.expect("dense");
    assert_eq!(dense.report.solver.route, eoshape::Route::Conic);
    let (fs, fd) = (split.report.solver.objective, dense.report.solver.objective);
    assert!(
        ((fs - fd) / fd).abs() < 1e-7,
        "splitting {fs:.12e} vs {fd:.12e}"
    );
}

#[test]
fn above_the_dense_size_the_splitting_route_designs_and_certifies() {
    // 84 x 84 = 7056 unknowns, more than the dense routes take
    let (scene, target) = limited_step_channel(84);
    let d = eoshape::design_scene(&scene, &target).expect("design at D = 84");
    let s = &d.report.solver;
    assert_eq!(s.route, eoshape::Route::Splitting);
    limits_hold(&d);
    let asked = eoshape::BoundedSettings::default().gap_rel;
    assert!(
        s.optimality_gap <= asked * s.objective,
        "gap {:e} of {:e}",
        s.optimality_gap,
        s.objective
    );
    assert!(
        s.active.neighbour > 0 && s.active.lower + s.active.upper > 0,
        "{s:?}"
    );
    let sp = s.detail.splitting().expect("splitting account");
    assert!(sp.admm_iterations > 0 && sp.polish_rounds > 0);
    assert!(d.report.rel_l2_error > d.report.unbounded_rel_l2_error);
}

#[test]
fn the_splitting_route_stops_at_its_time_budget_and_says_so() {
    let (scene, target) = limited_step_channel(40);
    let tight = eoshape::BoundedSettings::default().time_budget_s(1e-6);
    let Err(e) = eoshape::design_scene_with(&scene, &target, &tight) else {
        panic!("out of time, yet solved");
    };
    let e = e.to_string();
    assert!(e.contains("time budget"), "{e}");
    for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        let s = eoshape::BoundedSettings::default().time_budget_s(bad);
        let Err(e) = eoshape::design_scene_with(&scene, &target, &s) else {
            panic!("time_budget_s = {bad} accepted");
        };
        let e = e.to_string();
        assert!(e.contains("time_budget_s"), "{e}");
    }
}

#[test]
fn the_cli_picks_the_qp_route_and_its_budget_for_constrained_designs_only() {
    let scene = repo_path("targets/step-channel.toml");
    let scene = scene.to_str().unwrap();
    let out = scratch("qp-route");
    let o_str = out.to_str().unwrap().to_string();
    for (args, want) in [
        (
            vec!["design", "bump", "--qp-route", "dense"],
            "constrained design",
        ),
        (
            vec!["design", "bump", "--time-budget", "5"],
            "constrained design",
        ),
        (vec!["design", "bump", "--full-qp"], "constrained design"),
        (
            vec![
                "design",
                "bump",
                "--amplitude-max",
                "5",
                "--time-budget",
                "0",
            ],
            "time_budget_s",
        ),
        (
            vec![
                "design",
                "--scene",
                scene,
                "--qp-route",
                "dense",
                "--full-qp",
            ],
            "cannot be used with",
        ),
        (
            vec!["design", "--scene", scene, "--time-budget", "-1"],
            "time_budget_s",
        ),
    ] {
        let mut a = args.clone();
        a.extend(["--out", &o_str]);
        one_line_error(&eoshape(&a), want);
        assert!(!out.exists(), "{args:?} wrote {}", out.display());
    }
    // the shipped scene by the splitting route, asked for
    let o = eoshape(&[
        "design",
        "--scene",
        scene,
        "--qp-route",
        "splitting",
        "--out",
        &o_str,
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let r = read_json(&out.join("report.json"));
    assert_eq!(r["solver"]["route"], "splitting");
    // a plain constrained design by each route it can be asked for (26 patches at each
    // bound, 12 free): one optimum
    let mut objectives = Vec::new();
    for (flags, route) in [
        (vec!["--qp-route", "auto"], "active_set"),
        (vec!["--qp-route", "splitting"], "splitting"),
        (vec!["--full-qp"], "conic"),
    ] {
        let o_dir = scratch(&format!("qp-route-plain-{route}"));
        let mut a = vec![
            "design",
            "bump",
            "--resolution",
            "8",
            "--amplitude-max",
            "5",
            "--out",
            o_dir.to_str().unwrap(),
        ];
        a.extend(flags);
        let o = eoshape(&a);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let r = read_json(&o_dir.join("report.json"));
        assert_eq!(r["constraints"]["route"], route, "{a:?}");
        objectives.push(r["constraints"]["objective"].as_f64().unwrap());
    }
    for f in &objectives[1..] {
        assert!(
            (f - objectives[0]).abs() <= 1e-9 * objectives[0],
            "{objectives:?}"
        );
    }
}

/// The shipped scene at `d` patches a side with the shipped weight and `extra` limits (TOML
/// lines of `[actuation]`), in a folder of its own.
fn weighted_step_channel(d: usize, extra: &str, tag: &str) -> (eoshape::Scene, eoshape::Target) {
    let dir = std::env::temp_dir().join(format!("eoshape-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    for f in ["step-channel.png", "step-channel-weight.pgm"] {
        std::fs::copy(repo_path(&format!("targets/{f}")), dir.join(f)).expect("copy");
    }
    let text = std::fs::read_to_string(repo_path("targets/step-channel.toml"))
        .expect("scene")
        .replace("resolution = 28", &format!("resolution = {d}"))
        .replace(
            "field_max = 1.0e4        # V/m\n",
            &format!("field_max = 1.0e4\n{extra}"),
        )
        .replace(
            "height = 1e-6",
            "height = 1e-6\nweight = \"step-channel-weight.pgm\"",
        );
    let scene = eoshape::Scene::from_toml(&text, &dir.join("scene.toml")).expect("scene");
    let target = scene.open_target().expect("image");
    (scene, target)
}

#[test]
fn the_weighted_active_set_route_answers_the_dense_weighted_route() {
    // 256 unknowns, one stuck: small enough for the dense route to build the weighted
    // Hessian from 256 products; the matrix-free route asked for
    let (scene, target) = weighted_step_channel(16, "stuck = [[0, 0, 2500.0]]\n", "wface");
    let with = |r| {
        eoshape::design_scene_with(
            &scene,
            &target,
            &eoshape::BoundedSettings::default().route(r),
        )
        .expect("weighted bounded design")
    };
    let dense = with(eoshape::RouteChoice::Dense);
    let face = with(eoshape::RouteChoice::Splitting);
    let (sd, sf) = (&dense.report.solver, &face.report.solver);
    assert_eq!(sd.route, eoshape::Route::ActiveSet);
    assert_eq!(sf.route, eoshape::Route::WeightedActiveSet);
    let (fd, ff) = (sd.objective, sf.objective);
    assert!(crate::common::rel(ff, fd) < 1e-9, "{ff:.12e} vs {fd:.12e}");
    // each certificate bounds the other's excess: f_face >= f* >= f_dense - G_dense
    let slack = 1e-12 * fd;
    assert!(ff >= fd - sd.optimality_gap - slack, "{ff:e} {fd:e} {sd:?}");
    assert!(fd >= ff - sf.optimality_gap - slack, "{ff:e} {fd:e} {sf:?}");
    let asked = eoshape::BoundedSettings::default().gap_rel;
    assert!(sf.optimality_gap <= asked * ff, "{sf:?}");
    let acc = sf.detail.weighted_active_set().expect("its account");
    assert!(
        acc.admm_iterations > 0 && acc.rounds > 0 && acc.columns > 0,
        "{acc:?}"
    );
    assert!(acc.free < 256 && acc.products > acc.columns, "{acc:?}");
    // the same weighted error, the limits held
    let (wd, wf) = (
        dense.report.weighted.as_ref().expect("weighted"),
        face.report.weighted.as_ref().expect("weighted"),
    );
    assert!(crate::common::rel(wf.weighted_rel_l2_error, wd.weighted_rel_l2_error) < 1e-8);
    let grid = face.grid;
    let e = &face.per_patch;
    assert!((e[(grid.ny - 1) * grid.nx] - 2500.0).abs() <= 1e-9 * 2500.0);
    assert!(e.iter().all(|v| v.abs() <= 1e4 * (1.0 + 1e-9)));
    assert!(
        sf.active.lower + sf.active.upper > 0 && sf.active.stuck == 1,
        "{sf:?}"
    );
}

#[test]
fn above_the_dense_size_a_weighted_design_refuses_what_no_route_takes() {
    // 81 x 81 = 6561 unknowns: an L1 and an L2 budget together on a weighted objective are
    // refused, naming why and the count, before any solve
    let (scene, target) =
        weighted_step_channel(81, "budget_l1 = 1.0e7\nbudget_l2 = 1.0e11\n", "wrefuse");
    let Err(e) = eoshape::design_scene(&scene, &target) else {
        panic!("two budgets above the dense size were designed");
    };
    let e = e.to_string();
    assert!(
        e.contains("one budget at a time") && e.contains("6561"),
        "{e}"
    );
}

/// The dense and splitting routes' answers to one weighted scene agree: objectives to
/// 1e-7, each certificate bounding the other's excess, the same weighted error.
fn weighted_routes_agree(dense: &eoshape::SceneDesign, split: &eoshape::SceneDesign) {
    let (sd, ss) = (&dense.report.solver, &split.report.solver);
    assert_eq!(ss.route, eoshape::Route::Splitting);
    assert_ne!(sd.route, eoshape::Route::Splitting);
    let (fd, fs) = (sd.objective, ss.objective);
    assert!(crate::common::rel(fs, fd) < 1e-7, "{fs:.12e} vs {fd:.12e}");
    let slack = 1e-12 * fd;
    assert!(fs >= fd - sd.optimality_gap - slack, "{fs:e} {fd:e} {sd:?}");
    assert!(fd >= fs - ss.optimality_gap - slack, "{fs:e} {fd:e} {ss:?}");
    let asked = eoshape::BoundedSettings::default().gap_rel;
    assert!(ss.optimality_gap <= asked * fs, "{ss:?}");
    let acc = ss.detail.splitting().expect("its account");
    assert!(
        acc.admm_iterations > 0 && acc.weighted_products > acc.admm_iterations,
        "{acc:?}"
    );
    let (wd, ws) = (
        dense.report.weighted.as_ref().expect("weighted"),
        split.report.weighted.as_ref().expect("weighted"),
    );
    assert!(crate::common::rel(ws.weighted_rel_l2_error, wd.weighted_rel_l2_error) < 1e-6);
}

#[test]
fn a_weighted_design_with_neighbour_limits_and_ties_takes_the_splitting_route() {
    // 256 unknowns with the shipped weight, a neighbour limit, a stuck and a tied pair: the
    // dense route builds the weighted Hessian from 256 products and hands clarabel the
    // whole problem; the splitting route, asked for, answers with products alone
    let extra = "neighbour_max = 4000.0\nstuck = [[0, 0, 2500.0]]\ntied = [[[10, 10], [10, 11]]]\n";
    let (scene, target) = weighted_step_channel(16, extra, "wsplit");
    let with = |r| {
        eoshape::design_scene_with(
            &scene,
            &target,
            &eoshape::BoundedSettings::default().route(r),
        )
        .expect("weighted limited design")
    };
    let dense = with(eoshape::RouteChoice::Dense);
    let split = with(eoshape::RouteChoice::Splitting);
    weighted_routes_agree(&dense, &split);
    limits_hold(&split);
    let ss = &split.report.solver;
    assert!(
        ss.active.neighbour > 0 && ss.active.stuck == 1 && ss.active.tied_groups == 1,
        "{ss:?}"
    );
}

#[test]
fn a_weighted_design_with_an_l2_budget_takes_the_splitting_route() {
    // a binding budget (about a third of what the bounded design spends) on the weighted
    // objective: the multiplier search over weighted splitting solves against clarabel's
    // second-order cone
    let (scene, target) = weighted_step_channel(16, "budget_l2 = 4.0e9\n", "wbudget");
    let with = |r| {
        eoshape::design_scene_with(
            &scene,
            &target,
            &eoshape::BoundedSettings::default().route(r),
        )
        .expect("weighted budget design")
    };
    let dense = with(eoshape::RouteChoice::Dense);
    let split = with(eoshape::RouteChoice::Splitting);
    weighted_routes_agree(&dense, &split);
    let used: f64 = split.per_patch.iter().map(|v| v * v).sum();
    assert!(used <= 4.0e9 * (1.0 + 1e-9), "{used:e}");
    assert!(
        split.report.solver.active.budget_l2,
        "{:?}",
        split.report.solver
    );
    let acc = split.report.solver.detail.splitting().expect("its account");
    assert!(
        acc.budget_multiplier.is_some_and(|nu| nu > 0.0) && acc.solves > 2,
        "{acc:?}"
    );
}

#[test]
fn a_weighted_design_takes_the_matrix_free_route_and_hands_loose_bounds_to_the_dense_one() {
    // D = 32 (1024 unknowns, where the weighted active-set route is the faster) with the
    // shipped weight: tight bounds by the matrix-free route; bounds so loose that its polish
    // would free most patches go to the dense route, which says why
    let target = crate::common::step_channel();
    let weight =
        eoshape::Weight::open(&repo_path("targets/step-channel-weight.pgm").to_string_lossy())
            .expect("weight");
    let at = |a: f64| {
        let s = eoshape::DesignSettings::default()
            .grid(eoshape::PatchGrid::square(32))
            .weight(Some(weight.clone()))
            .constraints(eoshape::Constraints::default().amplitude_max(Some(a)));
        eoshape::design(&target, &s).expect("weighted bounded design")
    };
    let tight = at(30.0);
    let c = tight.report.constraints.as_ref().expect("constraints");
    assert_eq!(c.route, eoshape::Route::WeightedActiveSet);
    assert!(c.splitting_fallback.is_none() && tight.report.warnings.is_empty());
    assert!(c.optimality_gap <= 1e-9 * c.objective, "{c:?}");
    let loose = at(1000.0);
    let c = loose.report.constraints.as_ref().expect("constraints");
    assert_eq!(c.route, eoshape::Route::ActiveSet);
    let why = c
        .splitting_fallback
        .as_deref()
        .expect("why the dense route answered");
    assert!(why.contains("more than a quarter"), "{why}");
    assert!(
        loose
            .report
            .warnings
            .iter()
            .any(|w| w.contains("matrix-free route did not answer")),
        "{:?}",
        loose.report.warnings
    );
    assert!(loose
        .amplitudes
        .iter()
        .all(|v| v.abs() <= 1000.0 * (1.0 + 1e-9)));
}

#[test]
fn the_splitting_polish_steps_to_its_face_where_the_interior_point_stops_short() {
    // the step channel at D = 40 with |a| <= 30 and a neighbour limit of 5: the face of
    // clarabel's interior point has its optimum outside a limit, and the polish used to
    // stop at a gap of 3e-8 (above the 1e-9 asked, so the design failed) after four ADMM
    // accuracies; the face steps certify it, at the dense route's objective
    let target = crate::common::step_channel();
    let at = |r| {
        let s = eoshape::DesignSettings::default()
            .grid(eoshape::PatchGrid::square(40))
            .constraints(
                eoshape::Constraints::default()
                    .amplitude_max(Some(30.0))
                    .neighbour_max(Some(5.0)),
            )
            .qp(eoshape::BoundedSettings::default().gap_rel(1e-9).route(r));
        eoshape::design(&target, &s).expect("limited design")
    };
    let split = at(eoshape::RouteChoice::Auto);
    let dense = at(eoshape::RouteChoice::Dense);
    let (cs, cd) = (
        split.report.constraints.as_ref().expect("constraints"),
        dense.report.constraints.as_ref().expect("constraints"),
    );
    assert_eq!(cs.route, eoshape::Route::Splitting);
    assert!(cs.optimality_gap <= 1e-9 * cs.objective, "{cs:?}");
    let slack = 1e-12 * cd.objective;
    assert!(cs.objective <= cd.objective + slack, "{cs:?} {cd:?}");
    assert!(cd.objective >= cs.objective - cs.optimality_gap - slack);
    let a = &split.amplitudes;
    assert!(a.iter().all(|v| v.abs() <= 30.0 * (1.0 + 1e-9)));
    for q in 0..40 {
        for p in 0..40 {
            let i = q * 40 + p;
            if p + 1 < 40 {
                assert!((a[i] - a[i + 1]).abs() <= 5.0 * (1.0 + 1e-9));
            }
            if q + 1 < 40 {
                assert!((a[i] - a[i + 40]).abs() <= 5.0 * (1.0 + 1e-9));
            }
        }
    }
}

#[test]
fn above_the_dense_size_an_l1_budget_takes_the_splitting_route() {
    // 81 x 81 = 6561 unknowns with a binding L1 budget: the multiplier search on the
    // splitting route's penalty, certified, the budget and the bounds met in the output
    let target = crate::common::step_channel();
    let s = eoshape::DesignSettings::default()
        .grid(eoshape::PatchGrid::square(81))
        .constraints(
            eoshape::Constraints::default()
                .amplitude_max(Some(3.0))
                .budget_l1(Some(3000.0)),
        );
    let d = eoshape::design(&target, &s).expect("L1 budget above the dense size");
    let c = d.report.constraints.as_ref().expect("constraints");
    assert_eq!(c.route, eoshape::Route::Splitting);
    assert!(c.optimality_gap <= 1e-9 * c.objective, "{c:?}");
    assert!(c.active.budget_l1, "{c:?}");
    let acc = c.detail.splitting().expect("its account");
    assert!(
        acc.budget_multiplier.is_some_and(|nu| nu > 0.0) && acc.solves > 2,
        "{acc:?}"
    );
    let used: f64 = d.amplitudes.iter().map(|v| v.abs()).sum();
    assert!(used <= 3000.0 * (1.0 + 1e-9), "{used}");
    // binding: the budget is spent to its rounding
    assert!(used >= 3000.0 * (1.0 - 1e-6), "{used}");
    assert!(d.amplitudes.iter().all(|v| v.abs() <= 3.0 * (1.0 + 1e-9)));
}

#[test]
fn an_l1_budget_by_the_splitting_route_answers_the_dense_cone() {
    // the step channel at D = 36 with |a| <= 30 and a binding L1 budget: the splitting
    // route's multiplier search (asked for) against clarabel's cone with the budget's
    // auxiliaries. Before the face's optimum was held to its patches' signs, a solve of
    // the search stopped at a gap of 1e-4 (a patch's penalty on the wrong side of zero)
    let target = crate::common::step_channel();
    let at = |r| {
        let s = eoshape::DesignSettings::default()
            .grid(eoshape::PatchGrid::square(36))
            .constraints(
                eoshape::Constraints::default()
                    .amplitude_max(Some(30.0))
                    .budget_l1(Some(648.0)),
            )
            .qp(eoshape::BoundedSettings::default().gap_rel(1e-9).route(r));
        eoshape::design(&target, &s).expect("L1 budget design")
    };
    let split = at(eoshape::RouteChoice::Splitting);
    let dense = at(eoshape::RouteChoice::Dense);
    let (cs, cd) = (
        split.report.constraints.as_ref().expect("constraints"),
        dense.report.constraints.as_ref().expect("constraints"),
    );
    assert_eq!(
        (cs.route, cd.route),
        (eoshape::Route::Splitting, eoshape::Route::Conic)
    );
    assert!(
        crate::common::rel(cs.objective, cd.objective) < 1e-7,
        "{cs:?} {cd:?}"
    );
    let slack = 1e-12 * cd.objective;
    assert!(cs.objective >= cd.objective - cd.optimality_gap - slack);
    assert!(cd.objective >= cs.objective - cs.optimality_gap - slack);
    assert!(cs.optimality_gap <= 1e-9 * cs.objective, "{cs:?}");
    let used: f64 = split.amplitudes.iter().map(|v| v.abs()).sum();
    assert!(
        used <= 648.0 * (1.0 + 1e-9) && cs.active.budget_l1,
        "{used}"
    );
}

#[test]
fn a_scalar_weight_outside_a_mask_fills_its_zero_region() {
    // a 0/1 mask with weight 1 outside it is the all-ones weight: the unweighted design; a
    // smaller weight outside lies between the masked and the unweighted designs' errors
    let target = crate::common::step_channel();
    let (w, h) = (40, 40);
    let values: Vec<f64> = (0..w * h)
        .map(|k| if k % w < 2 * w / 3 { 1.0 } else { 0.0 })
        .collect();
    let mask = eoshape::Weight::from_pixels(w, h, values).expect("mask");
    let at = |weight: Option<eoshape::Weight>| {
        let s = eoshape::DesignSettings::default()
            .grid(eoshape::PatchGrid::square(12))
            .weight(weight);
        eoshape::design(&target, &s).expect("design")
    };
    let plain = at(None);
    let ones = at(Some(mask.clone().outside(1.0).expect("outside")));
    let wr = ones.report.weighted.as_ref().expect("weighted");
    assert!(
        crate::common::rel(wr.weighted_rel_l2_error, plain.report.rel_l2_error) < 1e-9,
        "{} vs {}",
        wr.weighted_rel_l2_error,
        plain.report.rel_l2_error
    );
    let masked = at(Some(mask.clone()));
    let part = at(Some(mask.clone().outside(0.25).expect("outside")));
    // the plain error over the whole target: least for the unweighted design, most for
    // the masked one, which ignores a third of it
    let (e_plain, e_part, e_mask) = (
        plain.report.rel_l2_error,
        part.report.rel_l2_error,
        masked.report.rel_l2_error,
    );
    assert!(
        e_plain < e_part && e_part < e_mask,
        "{e_plain} {e_part} {e_mask}"
    );
    for bad in [-1.0, f64::NAN] {
        let e = mask.clone().outside(bad).unwrap_err().to_string();
        assert!(e.contains("outside the mask"), "{e}");
    }
}

#[test]
fn a_scene_takes_a_weight_outside_its_mask() {
    // target.weight_outside fills the weight image's zero region; without a weight it is
    // refused, naming the key
    let text = std::fs::read_to_string(repo_path("targets/step-channel.toml"))
        .expect("scene")
        .replace("resolution = 28", "resolution = 12");
    let path = repo_path("targets/step-channel.toml");
    let lone = text.replace("height = 1e-6", "height = 1e-6\nweight_outside = 0.5");
    let scene = eoshape::Scene::from_toml(&lone, &path).expect("it parses");
    let target = scene.open_target().expect("image");
    let e = eoshape::design_scene(&scene, &target)
        .map(|_| ())
        .unwrap_err()
        .to_string();
    assert!(e.contains("weight_outside"), "{e}");
    let design = |extra: &str| {
        let t = text.replace(
            "height = 1e-6",
            &format!("height = 1e-6\nweight = \"step-channel-weight.pgm\"\n{extra}"),
        );
        let scene = eoshape::Scene::from_toml(&t, &path).expect("scene");
        let target = scene.open_target().expect("image");
        eoshape::design_scene(&scene, &target).expect("weighted scene")
    };
    let masked = design("");
    let filled = design("weight_outside = 0.5");
    let (wm, wf) = (
        masked.report.weighted.as_ref().expect("weighted"),
        filled.report.weighted.as_ref().expect("weighted"),
    );
    // the region that did not count now does: the plain error falls
    assert!(
        filled.report.rel_l2_error < masked.report.rel_l2_error,
        "{} vs {}",
        filled.report.rel_l2_error,
        masked.report.rel_l2_error
    );
    assert!(
        crate::common::rel(wf.weighted_rel_l2_error, wm.weighted_rel_l2_error) > 1e-6,
        "{} vs {}",
        wf.weighted_rel_l2_error,
        wm.weighted_rel_l2_error
    );
}

#[test]
fn a_weighted_design_does_not_depend_on_the_weights_scale() {
    // the objective of c w is c times that of w: the same design for every c, from 1e-300
    // to 1e300 (issue 31: all-zero designs, "did not settle" and NaN residuals before)
    let target = crate::common::step_channel();
    let (w, h) = (40, 40);
    let shape: Vec<f64> = (0..w * h)
        .map(|k| if k % w < 2 * w / 3 { 1.0 } else { 0.2 })
        .collect();
    let at = |c: f64| {
        let values = shape.iter().map(|v| v * c).collect();
        let weight = eoshape::Weight::from_pixels(w, h, values).expect("weight");
        let s = eoshape::DesignSettings::default()
            .grid(eoshape::PatchGrid::square(10))
            .weight(Some(weight));
        eoshape::design(&target, &s).expect("design")
    };
    let base = at(1.0);
    let norm = base.amplitudes.iter().map(|a| a * a).sum::<f64>().sqrt();
    assert!(norm > 0.0 && base.report.rel_l2_error < 1.0);
    for c in [1e-300, 1e-100, 1e-10, 1e-7, 1e-5, 1e5, 1e150, 1e300] {
        let d = at(c);
        let diff = d
            .amplitudes
            .iter()
            .zip(&base.amplitudes)
            .map(|(a, b)| (a - b).powi(2))
            .sum::<f64>()
            .sqrt();
        assert!(diff <= 1e-9 * norm, "c = {c}: {diff} of {norm}");
        let r = d.report.weighted.as_ref().expect("weighted");
        assert!(r.relative_residual.is_none_or(f64::is_finite), "c = {c}");
    }
    // a huge weight outside a mask: the mask's region counts for (next to) nothing, the
    // rest fully; never a zero design
    let mask: Vec<f64> = shape
        .iter()
        .map(|v| if *v > 0.5 { 1.0 } else { 0.0 })
        .collect();
    for outside in [1.0, 1e150, 1e300] {
        let weight = eoshape::Weight::from_pixels(w, h, mask.clone())
            .expect("mask")
            .outside(outside)
            .expect("outside");
        let s = eoshape::DesignSettings::default()
            .grid(eoshape::PatchGrid::square(10))
            .weight(Some(weight));
        let d = eoshape::design(&target, &s).expect("design");
        assert!(d.amplitudes.iter().any(|a| *a != 0.0), "outside {outside}");
        assert!(d.report.rel_l2_error.is_finite());
    }
}
