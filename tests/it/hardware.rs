//! From a design to the hardware: the gauge's least-norm representative on every route,
//! `electrodes.csv`, and the node potentials of field hardware (`potentials.csv`).

use std::path::Path;

use eoshape::{
    design, design_scene, design_scene_with, BoundedSettings, DesignSettings, PatchGrid, Scene,
    SceneDesign,
};

use crate::cli::{eoshape, scratch};
use crate::common::{read_csv, repo_path, step_channel};

/// The shipped scene with `replace` applied to its text (the image path made absolute).
fn shipped_scene(replace: &[(&str, &str)]) -> Scene {
    let path = repo_path("targets/step-channel.toml");
    let mut text = std::fs::read_to_string(&path).expect("shipped scene");
    for (a, b) in replace {
        assert!(text.contains(a), "the shipped scene has no {a:?}");
        text = text.replace(a, b);
    }
    Scene::from_toml(&text, &path).expect("scene")
}

/// The thin-film device of the hardware issue: a 4 um film, fields up to 1e7 V/m.
fn thin_film(resolution: usize) -> Scene {
    shipped_scene(&[
        ("film_thickness = 100e-6", "film_thickness = 4e-6"),
        ("field_max = 1.0e4", "field_max = 1e7"),
        ("resolution = 28", &format!("resolution = {resolution}")),
    ])
}

fn rows(d: &SceneDesign) -> Vec<&[f64]> {
    d.per_patch.chunks(d.grid.nx).collect()
}

#[test]
fn bounds_that_do_not_bind_return_the_unbounded_minimum_norm_design() {
    let scene = thin_film(28);
    let target = step_channel();
    let d = design_scene(&scene, &target).expect("design");
    let r = &d.report;
    assert_eq!(r.bounds_active, 0);
    let sc = scene.scaling();
    let unb = design(
        &target,
        &DesignSettings::default()
            .grid(PatchGrid::square(28))
            .lambda(sc.lambda)
            .membrane(sc.membrane),
    )
    .expect("unbounded design");
    // a = -K zeta E / h: the unbounded fields
    let (k, h, zeta) = (sc.deformation_factor, scene.target.height, -0.07);
    let top = d.per_patch.iter().fold(0.0_f64, |a, v| a.max(v.abs()));
    for (e, a) in d.per_patch.iter().zip(&unb.amplitudes) {
        let want = -h * a / (k * zeta);
        assert!(
            (e - want).abs() <= 1e-9 * top,
            "{e} V/m against the unbounded {want}"
        );
    }
    // no row carries an offset: every x-row sums to zero
    for row in rows(&d) {
        let s: f64 = row.iter().sum();
        assert!(s.abs() <= 1e-10 * top * row.len() as f64, "row sum {s}");
    }
    // the issue's figure: the returned bottom row carried 2.77e5 V/m, 7.9 times the rest
    assert!(top < 3e4, "largest field {top} V/m");
    assert!(
        r.solver.optimality_gap == 0.0,
        "{}",
        r.solver.optimality_gap
    );
    assert!(r.warnings.iter().all(|w| !w.contains("certified")));
}

/// A bound-binding design on each route: every x-row is the least-norm member of its
/// gauge family, so a row whose sum is not zero leans on the bound that stops it.
#[test]
fn binding_bounds_give_least_norm_rows_on_every_route() {
    let scene = shipped_scene(&[
        ("resolution = 28", "resolution = 12"),
        ("field_max = 1.0e4", "field_max = 4.0e4"),
    ]);
    let target = step_channel();
    let routes = [
        ("active set", BoundedSettings::default()),
        (
            "full qp",
            BoundedSettings::from_choices(true, None, None).unwrap(),
        ),
        (
            "splitting",
            BoundedSettings::from_choices(false, Some(eoshape::RouteChoice::Splitting), None)
                .unwrap(),
        ),
    ];
    let mut errors = Vec::new();
    for (name, settings) in routes {
        let d = design_scene_with(&scene, &target, &settings).expect(name);
        let r = &d.report;
        assert!(
            r.bounds_active > 0 && r.bounds_active < r.patches,
            "{name}: {} of {} at a bound",
            r.bounds_active,
            r.patches
        );
        let fmax = 4.0e4;
        let near = |a: f64, b: f64| (a - b).abs() <= 1e-6 * fmax;
        let mut leaning = 0;
        for row in rows(&d) {
            let s: f64 = row.iter().sum();
            let max = row.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let min = row.iter().copied().fold(f64::INFINITY, f64::min);
            if s > 1e-6 * fmax {
                assert!(near(min, -fmax), "{name}: row sum {s} with min {min}");
                leaning += 1;
            } else if s < -1e-6 * fmax {
                assert!(near(max, fmax), "{name}: row sum {s} with max {max}");
                leaning += 1;
            }
        }
        let g = r.solver.gauge.as_ref().expect("gauge report");
        assert!(g.norm_after <= g.norm_before * (1.0 + 1e-12), "{name}");
        errors.push((name, r.rel_l2_error, leaning));
    }
    let (_, e0, _) = errors[0];
    for (name, e, _) in &errors {
        assert!(
            (e - e0).abs() <= 1e-6 * e0,
            "{name}: error {e} against {e0}"
        );
    }
}

#[test]
fn the_potentials_reproduce_the_field_with_the_least_peak() {
    for scene in [
        thin_film(16),
        shipped_scene(&[("resolution = 28", "resolution = 16")]),
    ] {
        let d = design_scene(&scene, &step_channel()).expect("design");
        let p = d
            .potentials
            .as_ref()
            .expect("field hardware has potentials");
        let top = d.per_patch.iter().fold(0.0_f64, |a, v| a.max(v.abs()));
        for (a, b) in p.field().iter().zip(&d.per_patch) {
            assert!((a - b).abs() <= 1e-12 * top, "{a} against {b}");
        }
        let pitch = scene.sheet.length / 16.0;
        assert!((p.pitch - pitch).abs() <= 1e-15 * pitch);
        // the zero-mean chain of each row: V_k = -pitch sum E, less its mean
        let mut zero_mean_peak = 0.0_f64;
        for row in rows(&d) {
            let mut v = vec![0.0];
            for e in row {
                v.push(v[v.len() - 1] - e * pitch);
            }
            let mean = v.iter().sum::<f64>() / v.len() as f64;
            zero_mean_peak = v
                .iter()
                .fold(zero_mean_peak, |a, x| a.max((x - mean).abs()));
        }
        let r = &d.report;
        let peak = r.voltage_peak_v.expect("peak");
        assert!(peak <= zero_mean_peak * (1.0 + 1e-12));
        assert!((peak - p.peak).abs() <= 1e-12 * peak);
        assert!(r.voltage_span_v.expect("span") >= peak * (2.0 - 1e-12));
    }
}

/// The shipped scene's text at `resolution`, its image path made absolute, with `edits`.
fn scene_text(resolution: usize, edits: &[(&str, &str)]) -> String {
    let mut text = std::fs::read_to_string(repo_path("targets/step-channel.toml"))
        .unwrap()
        .replace("resolution = 28", &format!("resolution = {resolution}"))
        .replace(
            "image = \"step-channel.png\"",
            &format!(
                "image = \"{}\"",
                repo_path("targets/step-channel.png").display()
            ),
        );
    for (a, b) in edits {
        text = text.replace(a, b);
    }
    text
}

/// Runs eoshape with `args` and `--quiet`, which must succeed.
fn run_ok(args: &[&str]) {
    let mut all = args.to_vec();
    all.push("--quiet");
    let o = eoshape(&all);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// `eoshape design --scene SCENE --out OUT`, which must succeed.
fn design_folder(scene: &Path, out: &Path) {
    run_ok(&[
        "design",
        "--scene",
        scene.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
}

/// `report.json` of a folder.
fn report_of(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).unwrap()).unwrap()
}

#[test]
fn a_scene_folder_holds_electrodes_and_potentials_that_match_its_field() {
    let dir = scratch("electrodes");
    let scene = dir.join("scene.toml");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(&scene, scene_text(10, &[])).unwrap();
    let out = dir.join("out");
    design_folder(&scene, &out);
    let report = report_of(&out);
    // field.csv: the image layout, first line the top row (y = l_y)
    let field: Vec<Vec<f64>> = crate::common::read_matrix(&out.join("field.csv"));
    let (header, electrodes) = read_csv(&out.join("electrodes.csv"));
    assert_eq!(header, "id,col,row,x,y,value,unit,status");
    assert_eq!(electrodes.len(), 100);
    let mut at_bound = 0;
    for e in &electrodes {
        let (col, row): (usize, usize) = (e[1].parse().unwrap(), e[2].parse().unwrap());
        let value: f64 = e[5].parse().unwrap();
        // row 1 at y = 0: the last line of field.csv
        assert_eq!(value.to_bits(), field[10 - row][col - 1].to_bits());
        let (x, y): (f64, f64) = (e[3].parse().unwrap(), e[4].parse().unwrap());
        assert!((x - (col as f64 - 0.5) * 0.004).abs() < 1e-15);
        assert!((y - (row as f64 - 0.5) * 0.004).abs() < 1e-15);
        assert_eq!(e[6], "V/m");
        match e[7].as_str() {
            "lower" => {
                assert!((value + 1e4).abs() < 1e-6);
                at_bound += 1;
            }
            "upper" => {
                assert!((value - 1e4).abs() < 1e-6);
                at_bound += 1;
            }
            "free" => assert!(value.abs() < 1e4),
            other => panic!("status {other} in a bounds-only design"),
        }
    }
    assert_eq!(at_bound, report["bounds_active"].as_u64().unwrap());
    let (header, nodes) = read_csv(&out.join("potentials.csv"));
    assert_eq!(header, "row,node,x,volts");
    assert_eq!(nodes.len(), 10 * 11);
    let volts = |r: usize, k: usize| -> f64 { nodes[(r - 1) * 11 + k][3].parse().unwrap() };
    let mut peak = 0.0_f64;
    for row in 1..=10 {
        for k in 1..=10 {
            let e = (volts(row, k - 1) - volts(row, k)) / 0.004;
            let want = field[10 - row][k - 1];
            assert!((e - want).abs() <= 1e-12 * 1e4, "{e} against {want}");
        }
        for k in 0..=10 {
            peak = peak.max(volts(row, k).abs());
        }
    }
    let reported = report["voltage_peak_v"].as_f64().unwrap();
    assert!((peak - reported).abs() <= 1e-12 * reported);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_plain_design_folder_lists_its_electrodes_with_their_limits() {
    let dir = scratch("plain-electrodes");
    let out = dir.join("out");
    run_ok(&[
        "design",
        "bump",
        "--resolution",
        "6",
        "--amplitude-max",
        "3",
        "--stuck",
        "0,0,1.5",
        "--out",
        out.to_str().unwrap(),
    ]);
    let (header, electrodes) = read_csv(&out.join("electrodes.csv"));
    assert_eq!(header, "id,col,row,x,y,value,unit,status");
    assert_eq!(electrodes.len(), 36);
    // --stuck 0,0 is the top-left patch: column 1, row 6 (y from 0 at row 1)
    let stuck: Vec<_> = electrodes.iter().filter(|e| e[7] == "stuck").collect();
    assert_eq!(stuck.len(), 1);
    assert_eq!((stuck[0][1].as_str(), stuck[0][2].as_str()), ("1", "6"));
    assert_eq!(stuck[0][5], "1.5");
    assert!(electrodes.iter().all(|e| e[6] == "1"));
    let _ = std::fs::remove_dir_all(&dir);
}

fn plain(target: &eoshape::Target, d: usize) -> eoshape::Design {
    design(
        target,
        &DesignSettings::default().grid(PatchGrid::square(d)),
    )
    .expect("design")
}

#[test]
fn a_design_says_when_it_is_implausible_and_only_then() {
    // the shipped step channel at D = 28 asks amplitudes of 6.5e4 for a target of height 1
    let d = plain(&step_channel(), 28);
    let big = |d: &eoshape::Design| {
        d.report
            .warnings
            .iter()
            .any(|w| w.contains("nearly cancelling"))
    };
    assert!(big(&d), "{:?}", d.report.warnings);
    assert!(d.report.amplitude_min < -6e4);
    // the paper's bump at D = 4 needs 17, about 4 times the broadest mode's 4: no warning
    let b = plain(&eoshape::Target::Bump, 4);
    assert!(
        !big(&b) && b.report.warnings.is_empty(),
        "{:?}",
        b.report.warnings
    );
    // bounded, the warning gives way to the bound
    let mut limits = eoshape::Constraints::default();
    limits.amplitude_max = Some(1e3);
    let bounded = design(
        &step_channel(),
        &DesignSettings::default()
            .grid(PatchGrid::square(12))
            .constraints(limits),
    )
    .expect("bounded");
    assert!(!big(&bounded));
    // an image twice as wide as the square sheet is stretched
    let wide = crate::common::bump_image(64, 32, 1.5, 1.5, 1.0);
    let w = plain(&wide, 8);
    assert!(
        w.report.warnings.iter().any(|s| s.contains("stretched")),
        "{:?}",
        w.report.warnings
    );
    let square = plain(&crate::common::bump_image(64, 64, 1.5, 1.5, 1.0), 8);
    assert!(square
        .report
        .warnings
        .iter()
        .all(|s| !s.contains("stretched")));
    // a fine ripple, sin 12x sin 12y, is out of reach of 8 x 8 patches
    let n = 96;
    let ripple = eoshape::Target::from_pixels(
        n,
        n,
        (0..n * n)
            .map(|k| {
                let (r, c) = ((k / n) as f64 + 0.5, (k % n) as f64 + 0.5);
                let s = std::f64::consts::PI / n as f64;
                (12.0 * c * s).sin() * (12.0 * r * s).sin()
            })
            .collect(),
    )
    .unwrap();
    let c = plain(&ripple, 8);
    assert!(c.report.rel_l2_error >= 0.9);
    assert!(c.report.warnings.iter().any(|s| s.contains("out of reach")));
}

#[test]
fn a_rectangular_resolution_on_the_command_line() {
    let dir = scratch("rect");
    let out = dir.join("out");
    run_ok(&[
        "design",
        "bump",
        "--resolution",
        "12x6",
        "--out",
        out.to_str().unwrap(),
    ]);
    let text = std::fs::read_to_string(out.join("amplitudes.csv")).unwrap();
    assert_eq!(text.lines().count(), 6);
    assert!(text.lines().all(|l| l.split(',').count() == 12));
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    assert_eq!(report["resolution"], serde_json::json!([12, 6]));
    for bad in ["12y6", "1x6", "0", "x6", "12x"] {
        let o = eoshape(&[
            "design",
            "bump",
            "--resolution",
            bad,
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(!o.status.success(), "{bad} was taken");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains("--resolution"), "{bad}: {err}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_sensitivity_block_matches_closed_forms_and_a_forward_run() {
    let scene = shipped_scene(&[("resolution = 28", "resolution = 12")]);
    let d = design_scene(&scene, &step_channel()).expect("design");
    let s = &d.report.sensitivity;
    let find = |p: eoshape::Parameter| {
        s.parameters
            .iter()
            .find(|x| x.parameter == p)
            .expect("every parameter")
    };
    // steady: h0 only through K ~ h0^-2, zeta linearly, the viscosity not at all
    let gap = find(eoshape::Parameter::Gap);
    assert!((gap.plus.peak - (1.1f64.powi(-2) - 1.0)).abs() < 1e-12);
    assert!((gap.minus.peak - (0.9f64.powi(-2) - 1.0)).abs() < 1e-12);
    assert!((gap.minus.rel_l2 - (0.9f64.powi(-2) - 1.0)).abs() < 1e-12);
    let zeta = find(eoshape::Parameter::Zeta);
    assert!((zeta.plus.peak - 0.1).abs() < 1e-12 && (zeta.minus.peak + 0.1).abs() < 1e-12);
    let mu = find(eoshape::Parameter::Viscosity);
    assert!(mu.plus.peak.abs() < 1e-15 && mu.minus.rel_l2.abs() < 1e-15);
    assert!(
        s.summary[0].contains("+23.5 % / -17.4 %"),
        "{}",
        s.summary[0]
    );
    // the tension moves K and lambda: replay the same slips through the forward model of
    // the perturbed sheet, its amplitudes -K' s / h
    let r = &d.report;
    let mut moved = scene.clone();
    moved.sheet.tension *= 1.1;
    let sc = moved.scaling();
    let h = scene.target.height;
    let grid = d.grid;
    let patches: Vec<eoshape::Patch> = (0..grid.ny)
        .flat_map(|q| (0..grid.nx).map(move |p| (p, q)))
        .map(|(p, q)| grid.patch(&sc.membrane, p, q))
        .collect();
    let amps: Vec<f64> = d
        .slip_products
        .iter()
        .map(|s| -sc.deformation_factor * s / h)
        .collect();
    let set = eoshape::PatchSet::steps(patches, &amps).unwrap();
    let mut fs = eoshape::ForwardSettings::default();
    fs.lambda = sc.lambda;
    fs.modes = Some(r.modes);
    fs.grid = d.rendered.nx;
    fs.membrane = sc.membrane;
    let f = eoshape::forward(&set, &fs).expect("forward");
    let want = h * f.report.d_max / r.deformation_max - 1.0;
    let got = find(eoshape::Parameter::Tension).plus.peak;
    assert!(
        (got - want).abs() < 1e-9,
        "{got} against the forward run's {want}"
    );
    assert!(got < -0.05, "a stiffer sheet rises less: {got}");
}

#[test]
fn forward_replays_a_scene_folder_in_metres() {
    let dir = scratch("replay");
    std::fs::create_dir_all(&dir).unwrap();
    let field = scene_text(10, &[]);
    let zeta = scene_text(
        10,
        &[
            ("hardware = \"field\"", "hardware = \"zeta\""),
            ("zeta = -0.07", "zeta_min = -0.1\nzeta_max = 0.05"),
        ],
    );
    for (name, text) in [("field", field), ("zeta", zeta)] {
        let scene = dir.join(format!("{name}.toml"));
        std::fs::write(&scene, text).unwrap();
        let (out, replay) = (dir.join(name), dir.join(format!("{name}-replay")));
        design_folder(&scene, &out);
        run_ok(&[
            "forward",
            "--design",
            out.to_str().unwrap(),
            "--out",
            replay.to_str().unwrap(),
        ]);
        let (a, b) = (report_of(&out), report_of(&replay));
        assert_eq!(b["units"], "si", "{name}");
        for key in ["deformation_max", "deformation_min"] {
            let (x, y) = (a[key].as_f64().unwrap(), b[key].as_f64().unwrap());
            assert!(
                (x - y).abs() <= 1e-9 * x.abs(),
                "{name} {key}: {x} against {y}"
            );
        }
        // metres, not the dimensionless units: the shipped device rises a fraction of a micron
        let top = b["deformation_max"].as_f64().unwrap();
        assert!(top > 1e-8 && top < 1e-5, "{name}: {top} m");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_hand_edited_electrode_table_replays_and_bad_tables_are_one_line() {
    let dir = scratch("electrode-replay");
    std::fs::create_dir_all(&dir).unwrap();
    let scene = dir.join("scene.toml");
    std::fs::write(&scene, scene_text(8, &[])).unwrap();
    let out = dir.join("design");
    design_folder(&scene, &out);
    let table = std::fs::read_to_string(out.join("electrodes.csv")).unwrap();
    let replay = |csv: &str, tag: &str| {
        let path = dir.join(format!("{tag}.csv"));
        std::fs::write(&path, csv).unwrap();
        let to = dir.join(tag);
        let o = eoshape(&[
            "forward",
            "--scene",
            scene.to_str().unwrap(),
            "--electrodes",
            path.to_str().unwrap(),
            "--out",
            to.to_str().unwrap(),
            "--quiet",
        ]);
        (o, to)
    };
    let read = report_of;
    // the table as written: the design's own deformation
    let (o, to) = replay(&table, "same");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (a, b) = (read(&out), read(&to));
    assert_eq!(b["units"], "si");
    let (x, y) = (
        a["deformation_max"].as_f64().unwrap(),
        b["deformation_max"].as_f64().unwrap(),
    );
    // the replay takes the forward model's own modes: agreement to the modal truncation
    assert!((x - y).abs() <= 1e-3 * x, "{x} against {y}");
    // by hand: every electrode off but one; the replay is linear in the table
    let single = |v: &str| -> String {
        let mut lines: Vec<String> = table.lines().map(str::to_string).collect();
        for l in lines.iter_mut().skip(1) {
            let mut f: Vec<String> = l.split(',').map(str::to_string).collect();
            f[5] = if f[0] == "28" { v.into() } else { "0".into() };
            *l = f.join(",");
        }
        lines.join("\n") + "\n"
    };
    let (o1, t1) = replay(&single("5000"), "edited1");
    let (o2, t2) = replay(&single("10000"), "edited2");
    assert!(o1.status.success() && o2.status.success());
    let (e1, e2) = (read(&t1), read(&t2));
    for key in ["deformation_max", "deformation_min"] {
        let (u, v) = (e1[key].as_f64().unwrap(), e2[key].as_f64().unwrap());
        assert!((2.0 * u - v).abs() <= 1e-12 * v.abs(), "{key}: {u} and {v}");
    }
    assert!((e2["deformation_max"].as_f64().unwrap() - x).abs() > 1e-2 * x);
    // bad tables: one line each
    let body: Vec<&str> = table.lines().collect();
    let cases = [
        (body[..body.len() - 1].join("\n"), "missing"),
        (format!("{}\n{}", table.trim_end(), body[1]), "twice"),
        (table.replace(",V/m,", ",V,"), "unit"),
        (table.replacen("\n1,1,1,", "\n1,9,1,", 1), "not in 1..=8"),
        (
            table.replacen("id,col,row", "id,column,row", 1),
            "no 'col' column",
        ),
    ];
    for (csv, needle) in cases {
        let (o, _) = replay(&csv, "bad");
        crate::cli::one_line_error(&o, needle);
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn zeta_hardware_with_a_gate_calibration_writes_gate_voltages() {
    let dir = scratch("gate");
    std::fs::create_dir_all(&dir).unwrap();
    // (a sub-table may follow [target] in TOML: appended, it leaves [actuation] whole)
    let zeta = |gate: &str| {
        scene_text(
            8,
            &[
                ("hardware = \"field\"", "hardware = \"zeta\""),
                (
                    "zeta = -0.07",
                    "zeta_min = -0.1\nzeta_max = 0.05\nfield = 8e3",
                ),
            ],
        ) + gate
            + "\n"
    };
    // the line zeta = -0.02 - 0.004 V_g, and the same line as a measured table
    std::fs::write(
        dir.join("gate.csv"),
        "gate_v,zeta_v\n-20,0.06\n0,-0.02\n25,-0.12\n",
    )
    .unwrap();
    for (name, gate) in [
        (
            "line",
            "[actuation.gate]\nzeta_at_zero = -0.02\nzeta_per_volt = -0.004",
        ),
        ("table", "[actuation.gate]\ntable = \"gate.csv\""),
    ] {
        let scene = dir.join(format!("{name}.toml"));
        std::fs::write(&scene, zeta(gate)).unwrap();
        let out = dir.join(name);
        design_folder(&scene, &out);
        let zetas: Vec<Vec<f64>> = crate::common::read_matrix(&out.join("zeta.csv"));
        let (_, electrodes) = read_csv(&out.join("electrodes.csv"));
        let mut peak = 0.0_f64;
        for e in &electrodes {
            let (col, row): (usize, usize) = (e[1].parse().unwrap(), e[2].parse().unwrap());
            let v: f64 = e[5].parse().unwrap();
            let z = zetas[8 - row][col - 1];
            assert!(
                (-0.02 - 0.004 * v - z).abs() < 1e-12,
                "{name}: {v} V sets {z}"
            );
            assert_eq!(e[6], "V");
            peak = peak.max(v.abs());
        }
        let report = report_of(&out);
        let reported = report["gate_peak_v"].as_f64().unwrap();
        assert!((reported - peak).abs() <= 1e-12 * peak, "{name}");
        // the gate table replays through the same calibration
        let replay = dir.join(format!("{name}-replay"));
        run_ok(&[
            "forward",
            "--scene",
            scene.to_str().unwrap(),
            "--electrodes",
            out.join("electrodes.csv").to_str().unwrap(),
            "--out",
            replay.to_str().unwrap(),
        ]);
        let (x, y) = (
            report["deformation_max"].as_f64().unwrap(),
            report_of(&replay)["deformation_max"].as_f64().unwrap(),
        );
        assert!((x - y).abs() <= 1e-3 * x.abs(), "{name}: {x} against {y}");
    }
    // bad calibrations: one line each
    std::fs::write(
        dir.join("bent.csv"),
        "gate_v,zeta_v\n0,0.1\n1,0.2\n2,0.15\n",
    )
    .unwrap();
    std::fs::write(dir.join("short.csv"), "gate_v,zeta_v\n0,0.1\n1,0.0\n").unwrap();
    let field_gate =
        scene_text(8, &[]) + "[actuation.gate]\nzeta_at_zero = 0.0\nzeta_per_volt = 0.01\n";
    let cases = [
        (zeta("[actuation.gate]\ntable = \"bent.csv\""), "monotone"),
        (
            zeta("[actuation.gate]\ntable = \"short.csv\""),
            "outside the gate table's range",
        ),
        (
            zeta("[actuation.gate]\nzeta_at_zero = 0.0\nzeta_per_volt = 0.0"),
            "not zero",
        ),
        (
            zeta("[actuation.gate]\nzeta_at_zero = nan\nzeta_per_volt = 0.01"),
            "finite",
        ),
        (field_gate, "does not apply to field hardware"),
    ];
    for (text, needle) in cases {
        refuses_scene(&dir, &text, needle);
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// `design --scene` of `text` (written in `dir`) fails in one line naming `needle` and
/// writes nothing.
fn refuses_scene(dir: &Path, text: &str, needle: &str) {
    let scene = dir.join("bad.toml");
    std::fs::write(&scene, text).unwrap();
    let out = dir.join("bad");
    let o = eoshape(&[
        "design",
        "--scene",
        scene.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    crate::cli::one_line_error(&o, needle);
    assert!(!out.exists(), "{needle}: a refused design wrote its folder");
}

#[test]
fn bounds_in_gate_volts_are_the_calibrations_image_of_the_supply() {
    let dir = scratch("gate-range");
    std::fs::create_dir_all(&dir).unwrap();
    // zeta = -0.02 - 0.004 V_g: gates in [-5, 10] V set zeta in [-0.06, 0.0] V
    let scene = |bounds: &str, gate: &str| {
        scene_text(
            8,
            &[
                ("hardware = \"field\"", "hardware = \"zeta\""),
                ("zeta = -0.07", &format!("{bounds}field = 8e3")),
            ],
        ) + "[actuation.gate]\nzeta_at_zero = -0.02\nzeta_per_volt = -0.004\n"
            + gate
            + "\n"
    };
    let by_gate = dir.join("gate.toml");
    std::fs::write(&by_gate, scene("", "gate_min = -5.0\ngate_max = 10.0")).unwrap();
    let by_zeta = dir.join("zeta.toml");
    std::fs::write(&by_zeta, scene("zeta_min = -0.06\nzeta_max = 0.0\n", "")).unwrap();
    // both, the zeta bounds tighter on one side: the intersection
    let both = dir.join("both.toml");
    std::fs::write(
        &both,
        scene(
            "zeta_min = -0.04\nzeta_max = 0.05\n",
            "gate_min = -5.0\ngate_max = 10.0",
        ),
    )
    .unwrap();
    let mut reports = vec![];
    for (name, path) in [("gate", &by_gate), ("zeta", &by_zeta), ("both", &both)] {
        let out = dir.join(name);
        design_folder(path, &out);
        let (_, electrodes) = read_csv(&out.join("electrodes.csv"));
        let (lo, hi) = if name == "both" {
            (-5.0, 5.0)
        } else {
            (-5.0, 10.0)
        };
        for e in &electrodes {
            let v: f64 = e[5].parse().unwrap();
            assert!(
                v >= lo - 1e-9 && v <= hi + 1e-9,
                "{name}: gate {v} V outside [{lo}, {hi}]"
            );
        }
        let r = report_of(&out);
        assert!(
            r["bounds_active"].as_u64().unwrap() > 0,
            "{name}: nothing binds"
        );
        reports.push(r);
    }
    // the gate range is the zeta range said in volts of the gate: the same design
    let (a, b) = (
        reports[0]["rel_l2_error"].as_f64().unwrap(),
        reports[1]["rel_l2_error"].as_f64().unwrap(),
    );
    assert!((a - b).abs() <= 1e-12 * a, "{a} against {b}");
    assert!(reports[2]["rel_l2_error"].as_f64().unwrap() >= a * (1.0 - 1e-12));
    for (text, needle) in [
        (scene("", "gate_min = -5.0"), "together"),
        (scene("", "gate_min = 5.0\ngate_max = -5.0"), "below"),
        (
            scene(
                "zeta_min = 0.01\nzeta_max = 0.05\n",
                "gate_min = -5.0\ngate_max = 10.0",
            ),
            "misses",
        ),
    ] {
        refuses_scene(&dir, &text, needle);
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// field.csv's rows (first line the top row) and potentials.csv's chains (row 1 first),
/// checked against each other: the drops reproduce the fields to 1e-12 of `field_max`,
/// no field passes it, and the statuses say which sit at it. The largest |V|.
fn chains_match_fields(out: &Path, d: usize, pitch: f64, field_max: f64) -> f64 {
    let field: Vec<Vec<f64>> = crate::common::read_matrix(&out.join("field.csv"));
    let (_, nodes) = read_csv(&out.join("potentials.csv"));
    let volts = |r: usize, k: usize| -> f64 { nodes[(r - 1) * (d + 1) + k][3].parse().unwrap() };
    let mut peak = 0.0_f64;
    for row in 1..=d {
        for k in 1..=d {
            let e = (volts(row, k - 1) - volts(row, k)) / pitch;
            let want = field[d - row][k - 1];
            assert!((e - want).abs() <= 1e-12 * field_max, "{e} against {want}");
            assert!(
                want.abs() <= field_max * (1.0 + 1e-12),
                "{want} past the bound"
            );
        }
        for k in 0..=d {
            peak = peak.max(volts(row, k).abs());
        }
    }
    let (_, electrodes) = read_csv(&out.join("electrodes.csv"));
    for e in &electrodes {
        let value: f64 = e[5].parse().unwrap();
        match e[7].as_str() {
            "lower" => assert!((value + field_max).abs() <= 1e-6 * field_max),
            "upper" => assert!((value - field_max).abs() <= 1e-6 * field_max),
            "free" => assert!(value.abs() < field_max),
            other => panic!("status {other} in a bounds-only design"),
        }
    }
    let reported = report_of(out)["voltage_peak_v"].as_f64().unwrap();
    assert!((peak - reported).abs() <= 1e-12 * reported);
    peak
}

#[test]
fn least_peak_chains_lower_the_supply_and_leave_the_sheet_alone() {
    let dir = scratch("least-peak");
    std::fs::create_dir_all(&dir).unwrap();
    // the field bound binding (1e4 V/m) and loose (1e6 V/m, a few patches at it)
    for field_max in ["1.0e4", "1.0e6"] {
        let fm: f64 = field_max.parse().unwrap();
        let mut peaks = vec![];
        let mut reports = vec![];
        for choice in ["least-norm", "least-peak"] {
            let scene = dir.join(format!("{choice}.toml"));
            std::fs::write(
                &scene,
                scene_text(
                    12,
                    &[(
                        "field_max = 1.0e4",
                        &format!("field_max = {field_max}\npotentials = \"{choice}\""),
                    )],
                ),
            )
            .unwrap();
            let out = dir.join(format!("{choice}-{field_max}"));
            design_folder(&scene, &out);
            peaks.push(chains_match_fields(&out, 12, 0.04 / 12.0, fm));
            let r = report_of(&out);
            // the replay of the shifted fields deforms the sheet as designed
            let replay = dir.join(format!("{choice}-{field_max}-replay"));
            run_ok(&[
                "forward",
                "--design",
                out.to_str().unwrap(),
                "--out",
                replay.to_str().unwrap(),
            ]);
            let fr = report_of(&replay);
            for key in ["deformation_max", "deformation_min"] {
                let (x, y) = (r[key].as_f64().unwrap(), fr[key].as_f64().unwrap());
                assert!(
                    (x - y).abs() <= 1e-9 * x.abs().max(y.abs()),
                    "{key}: {x} vs {y}"
                );
            }
            reports.push(r);
        }
        let (norm, peak) = (peaks[0], peaks[1]);
        eprintln!("field_max {field_max}: peak {norm:.3} V least-norm, {peak:.3} V least-peak");
        assert!(
            peak <= norm * (1.0 + 1e-12),
            "{field_max}: {peak} above {norm}"
        );
        for key in ["rel_l2_error", "deformation_max", "deformation_min"] {
            let (a, b) = (
                reports[0][key].as_f64().unwrap(),
                reports[1][key].as_f64().unwrap(),
            );
            assert!(
                (a - b).abs() <= 1e-9 * a.abs(),
                "{field_max} {key}: {a} against {b}"
            );
        }
    }
    // on zeta hardware there is no chain to choose
    let zeta = scene_text(
        8,
        &[
            (
                "hardware = \"field\"",
                "hardware = \"zeta\"\npotentials = \"least-peak\"",
            ),
            ("zeta = -0.07", "zeta_min = -0.1\nzeta_max = 0.05"),
        ],
    );
    refuses_scene(&dir, &zeta, "no chains");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_array_smaller_than_the_sheet_is_the_full_tiling_with_the_floor_around_it_dead() {
    let dir = scratch("array");
    std::fs::create_dir_all(&dir).unwrap();
    // 6 x 4 electrodes at a 4 mm pitch from (8 mm, 12 mm) on the 4 cm sheet: columns 2..8
    // and rows 3..7 (from y = 0) of its 10 x 10 tiling
    let placed = scene_text(
        10,
        &[(
            "resolution = 10",
            "resolution = [6, 4]\npitch = 4e-3\norigin = [8e-3, 12e-3]\ndead = [[1, 2]]\nstuck = [[0, 0, 5000.0]]",
        )],
    );
    let mut dead = vec![];
    for q in 0..10usize {
        for p in 0..10usize {
            if !(2..8).contains(&p) || !(3..7).contains(&q) {
                dead.push(format!("[{}, {p}]", 9 - q));
            }
        }
    }
    // the array's [1, 2] is its second row from the top, q = 3 + 2; [0, 0] its top left
    dead.push("[4, 4]".into());
    let explicit = scene_text(
        10,
        &[(
            "resolution = 10",
            &format!(
                "resolution = 10\ndead = [{}]\nstuck = [[3, 2, 5000.0]]",
                dead.join(", ")
            ),
        )],
    );
    let mut fields = vec![];
    let mut reports = vec![];
    for (name, text) in [("placed", &placed), ("explicit", &explicit)] {
        let scene = dir.join(format!("{name}.toml"));
        std::fs::write(&scene, text).unwrap();
        let out = dir.join(name);
        design_folder(&scene, &out);
        fields.push(std::fs::read_to_string(out.join("field.csv")).unwrap());
        reports.push(report_of(&out));
    }
    let parse = |t: &str| -> Vec<f64> {
        t.split([',', '\n'])
            .filter(|v| !v.is_empty())
            .map(|v| v.parse().unwrap())
            .collect()
    };
    let (a, b) = (parse(&fields[0]), parse(&fields[1]));
    assert_eq!(a.len(), 100);
    for (x, y) in a.iter().zip(&b) {
        assert!((x - y).abs() <= 1e-9 * 1e4, "{x} against {y}");
    }
    let (ea, eb) = (
        reports[0]["rel_l2_error"].as_f64().unwrap(),
        reports[1]["rel_l2_error"].as_f64().unwrap(),
    );
    assert!((ea - eb).abs() <= 1e-12 * ea, "{ea} against {eb}");
    // the stuck electrode and the floor outside the array as the report counts them
    assert_eq!(reports[0]["dead_patches"], reports[1]["dead_patches"]);
    assert_eq!(reports[0]["array"]["offset"], serde_json::json!([2, 3]));
    assert_eq!(reports[0]["array"]["size"], serde_json::json!([6, 4]));
    assert!(reports[1].get("array").is_none());
    // the placed array's folder replays in SI on its tiling
    let replay = dir.join("replay");
    run_ok(&[
        "forward",
        "--design",
        dir.join("placed").to_str().unwrap(),
        "--out",
        replay.to_str().unwrap(),
    ]);
    let (x, y) = (
        reports[0]["deformation_max"].as_f64().unwrap(),
        report_of(&replay)["deformation_max"].as_f64().unwrap(),
    );
    assert!((x - y).abs() <= 1e-9 * x.abs(), "{x} against {y}");
    assert!((a[3 * 10 + 2] - 5000.0).abs() < 1e-9);
    for (extra, needle) in [
        ("pitch = 3e-3", "not a whole number"),
        ("pitch = 4e-3\norigin = [1e-3, 0.0]", "not a whole number"),
        ("pitch = 4e-3\norigin = [20e-3, 0.0]", "run past"),
        ("origin = [8e-3, 0.0]", "give actuation.pitch"),
        ("pitch = 4e-3\nneighbour_max = 100.0", "not supported yet"),
        ("pitch = -4e-3", "pitch"),
    ] {
        let text = scene_text(
            10,
            &[("resolution = 10", &format!("resolution = [6, 4]\n{extra}"))],
        );
        refuses_scene(&dir, &text, needle);
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_readme_device_example_runs_as_written() {
    let readme = std::fs::read_to_string(repo_path("README.md")).unwrap();
    let block = readme
        .split("<!-- device-example -->\n```sh\n")
        .nth(1)
        .and_then(|rest| rest.split("\n```").next())
        .expect("the README's device example");
    let dir = scratch("readme-device");
    let lines: Vec<&str> = block.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(lines.len(), 3, "{block}");
    for line in &lines {
        let words: Vec<String> = line
            .split_whitespace()
            .skip(1)
            .map(|w| {
                if let Some(rest) = w.strip_prefix("out/") {
                    dir.join(rest).display().to_string()
                } else if w.starts_with("targets/") {
                    repo_path(w).display().to_string()
                } else {
                    w.to_string()
                }
            })
            .collect();
        assert!(line.starts_with("eoshape "), "{line}");
        let args: Vec<&str> = words.iter().map(String::as_str).collect();
        run_ok(&args);
    }
    let device = dir.join("device");
    let (header, electrodes) = read_csv(&device.join("electrodes.csv"));
    assert_eq!(header, "id,col,row,x,y,value,unit,status");
    assert_eq!(electrodes.len(), 28 * 28);
    let (header, _) = read_csv(&device.join("potentials.csv"));
    assert_eq!(header, "row,node,x,volts");
    let r = report_of(&device);
    assert!(r["voltage_peak_v"].as_f64().unwrap() > 0.0);
    for replay in ["device-replay", "device-edited"] {
        let fr = report_of(&dir.join(replay));
        let (x, y) = (
            r["deformation_max"].as_f64().unwrap(),
            fr["deformation_max"].as_f64().unwrap(),
        );
        // the hand-edited table is the CSV's printed digits: 1e-6 there
        let tol = if replay == "device-replay" {
            1e-9
        } else {
            1e-6
        };
        assert!((x - y).abs() <= tol * x.abs(), "{replay}: {x} against {y}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
