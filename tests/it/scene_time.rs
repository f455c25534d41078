//! A device's design in time (`design --scene … --frames/--velocity`): frame times in
//! seconds, the drive in V/m within the hardware's bounds, and its files.

use eoshape::{
    design_scene_sequence, design_sequence, scene_frame_times, scene_velocity, travelling_targets,
    BoundedSettings, PatchGrid, Scene, SceneSequenceDesign, SceneSequenceSettings, SequenceBounds,
    SequenceSettings, Target,
};

use crate::cli::{eoshape, scratch};
use crate::common::{bump_image, read_csv, repo_path};

/// The shipped scene at `resolution` with `edits` applied to its text.
fn scene(resolution: usize, edits: &[(&str, &str)]) -> Scene {
    let path = repo_path("targets/step-channel.toml");
    let mut text = std::fs::read_to_string(&path).expect("shipped scene");
    text = text.replace("resolution = 28", &format!("resolution = {resolution}"));
    for (a, b) in edits {
        assert!(text.contains(a), "the shipped scene has no {a:?}");
        text = text.replace(a, b);
    }
    Scene::from_toml(&text, &path).expect("scene")
}

/// A bump moving along x at 2 mm/s, frames at 1, 2, ..., k s.
fn moving_bump(scene: &Scene, k: usize) -> (Vec<Target>, SceneSequenceSettings) {
    let settings =
        SceneSequenceSettings::default().frame_times_s((1..=k).map(|i| i as f64).collect());
    let times = scene_frame_times(scene, &settings).expect("times");
    let v = scene_velocity(scene, (2e-3, 0.0));
    let bump = bump_image(64, 64, 1.0, 1.5, 0.6);
    let targets = travelling_targets(&bump, &scene.scaling().membrane, v, &times).expect("targets");
    (targets, settings)
}

fn design(scene: &Scene, k: usize, qp: &BoundedSettings) -> SceneSequenceDesign {
    let (targets, settings) = moving_bump(scene, k);
    design_scene_sequence(scene, &targets, &settings, qp).expect("scene sequence")
}

#[test]
fn the_velocity_and_times_of_a_scene_are_its_scaling() {
    let s = scene(8, &[]);
    let sc = s.scaling();
    let settings = SceneSequenceSettings::default().frame_times_s(vec![0.5, 2.0]);
    let t = scene_frame_times(&s, &settings).unwrap();
    assert!((t[0] * sc.t_star - 0.5).abs() < 1e-15 && (t[1] * sc.t_star - 2.0).abs() < 1e-14);
    // v m/s for t s moves a shape v t metres: (v t / l*) membrane units in t / t*
    let (vx, vy) = scene_velocity(&s, (2e-3, -1e-3));
    assert!(((vx * t[1]) * sc.l_star - 2e-3 * 2.0).abs() < 1e-15);
    assert!(((vy * t[1]) * sc.l_star + 1e-3 * 2.0).abs() < 1e-15);
}

#[test]
fn a_sequence_within_the_bounds_is_the_scaled_dimensionless_design() {
    // fields up to 1e7 V/m: nothing binds
    let s = scene(8, &[("field_max = 1.0e4", "field_max = 1e7")]);
    let d = design(&s, 4, &BoundedSettings::default());
    let r = &d.report;
    assert_eq!(r.bounds, SequenceBounds::Inactive);
    assert_eq!(r.bounds_active, 0);
    assert!(r.qp.is_none());
    assert_eq!(r.rel_l2_error.to_bits(), r.unbounded_rel_l2_error.to_bits());
    let sc = s.scaling();
    let (targets, settings) = moving_bump(&s, 4);
    let plain = design_sequence(
        &targets,
        &SequenceSettings::default()
            .grid(PatchGrid::square(8))
            .lambda(sc.lambda)
            .membrane(sc.membrane)
            .frame_times(scene_frame_times(&s, &settings).unwrap()),
    )
    .expect("plain sequence");
    assert!((plain.report.rel_l2_error - r.rel_l2_error).abs() <= 1e-12);
    // a = -K zeta E / h per patch and interval
    let (k, h, zeta) = (sc.deformation_factor, s.target.height, -0.07);
    let top = d
        .per_patch
        .iter()
        .flatten()
        .fold(0.0_f64, |a, v| a.max(v.abs()));
    assert!(top > 0.0 && top < 1e7);
    for (f, fields) in d.per_patch.iter().enumerate() {
        for (e, a) in fields.iter().zip(plain.drive.values(f)) {
            let want = -h * a / (k * zeta);
            assert!((e - want).abs() <= 1e-12 * top, "{e} against {want}");
        }
    }
    assert_eq!(d.drive_times_s, vec![0.0, 1.0, 2.0, 3.0]);
    // every x-row sums to zero (the gauge held at zero)
    for fields in &d.per_patch {
        for row in fields.chunks(8) {
            assert!(row.iter().sum::<f64>().abs() <= 1e-9 * top);
        }
    }
}

#[test]
fn a_sequence_past_the_bounds_is_the_certified_bounded_optimum() {
    // the shipped 1e4 V/m: the least-squares drive of the moving bump needs about 10x that
    let s = scene(8, &[]);
    let d = design(&s, 4, &BoundedSettings::default());
    let r = &d.report;
    assert_eq!(r.bounds, SequenceBounds::Enforced);
    assert!(r.unbounded_per_patch_max_abs > 1e4);
    let fmax = 1e4;
    for v in d.per_patch.iter().flatten() {
        assert!(v.abs() <= fmax * (1.0 + 1e-12), "{v} past the bound");
    }
    assert!(r.bounds_active > 0);
    let qp = r.qp.as_ref().expect("the QP ran");
    // the QP's objective is the squared relative error that the evaluation of the drive
    // written reports (the assembled Hessian is the sequence's operator)
    let f = qp.active_set.objective;
    assert!(
        (f - r.rel_l2_error.powi(2)).abs() <= 1e-9 * f,
        "QP objective {f} against the evaluated error squared {}",
        r.rel_l2_error.powi(2)
    );
    // certified: the Frank-Wolfe gap bounds f - f*
    assert!(qp.active_set.optimality_gap <= 1e-6 * f);
    assert!(r.rel_l2_error > r.unbounded_rel_l2_error);
    // the full QP by clarabel lands on the same optimum
    let full = design(
        &s,
        4,
        &BoundedSettings::from_choices(true, None, None).unwrap(),
    );
    assert!(
        (full.report.rel_l2_error - r.rel_l2_error).abs() <= 1e-6 * r.rel_l2_error,
        "active set {} against the full QP {}",
        r.rel_l2_error,
        full.report.rel_l2_error
    );
    // the least-norm member of each row's gauge family: a row keeps a mean only where a
    // field at a bound stops the shift
    for fields in &d.per_patch {
        for row in fields.chunks(8) {
            let mean = row.iter().sum::<f64>() / 8.0;
            let pinned = row.iter().any(|v| (v.abs() - fmax).abs() <= 1e-6 * fmax);
            assert!(mean.abs() <= 1e-9 * fmax || pinned, "row mean {mean}");
        }
    }
    // potentials reproduce every interval's fields
    let pots = d.potentials.as_ref().expect("field hardware");
    assert_eq!(pots.len(), 4);
    for (p, fields) in pots.iter().zip(&d.per_patch) {
        for (a, b) in p.field().iter().zip(fields) {
            assert!((a - b).abs() <= 1e-12 * fmax);
        }
    }
    let peak = pots.iter().map(|p| p.peak).fold(0.0, f64::max);
    assert_eq!(r.voltage_peak_v, Some(peak));
}

#[test]
fn zeta_hardware_in_time_stays_in_its_zeta_range() {
    let s = scene(
        6,
        &[(
            "hardware = \"field\"\nzeta = -0.07             # V",
            "hardware = \"zeta\"\nzeta_min = -0.1\nzeta_max = 0.05\nfield = 8e3",
        )],
    );
    let d = design(&s, 3, &BoundedSettings::default());
    assert_eq!(d.report.unit, "V");
    for v in d.per_patch.iter().flatten() {
        assert!(
            *v >= -0.1 * (1.0 + 1e-12) && *v <= 0.05 * (1.0 + 1e-12),
            "{v}"
        );
    }
    assert!(d.potentials.is_none());
}

#[test]
fn what_a_sequence_cannot_honour_is_refused_in_one_line() {
    let cases: [(&[(&str, &str)], &str); 4] = [
        (
            &[(
                "zeta = -0.07             # V",
                "zeta = -0.07\ndead = [[0, 0]]",
            )],
            "dead",
        ),
        (
            &[(
                "zeta = -0.07             # V",
                "zeta = -0.07\nneighbour_max = 100.0",
            )],
            "neighbour_max",
        ),
        (
            &[("height = 1e-6", "height = 1e-6\ntime = 2.0")],
            "[target] time",
        ),
        (
            &[(
                "zeta = -0.07             # V",
                "zeta = -0.07\npotentials = \"least-peak\"",
            )],
            "least-peak",
        ),
    ];
    for (edits, word) in cases {
        let s = scene(6, edits);
        let (targets, settings) = moving_bump(&s, 2);
        let e = design_scene_sequence(&s, &targets, &settings, &BoundedSettings::default())
            .expect_err("refused")
            .to_string();
        assert!(e.contains(word) && !e.contains('\n'), "{e}");
    }
}

#[test]
fn the_cli_designs_a_moving_shape_for_a_device_in_seconds_and_volts() {
    let dir = scratch("scene-time");
    let out = dir.join("out");
    let scene = repo_path("targets/step-channel.toml");
    let bump = repo_path("targets/travelling-bump.png");
    let moving = [
        "design",
        "--scene",
        scene.to_str().unwrap(),
        bump.to_str().unwrap(),
        "--velocity",
        "2e-3,0",
        "--frame-count",
        "3",
        "--frame-interval",
        "1.5",
    ];
    let mut args = moving.to_vec();
    args.extend([
        "--resolution",
        "6",
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    let o = eoshape(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    assert_eq!(report["frames"], 3);
    assert_eq!(report["frame_times_s"], serde_json::json!([1.5, 3.0, 4.5]));
    assert_eq!(report["unit"], "V/m");
    let (header, drive) = read_csv(&out.join("drive.csv"));
    assert!(
        header.starts_with("time [s],r0c0 [V/m],r0c1 [V/m]"),
        "{header}"
    );
    assert_eq!(drive.len(), 3);
    let times: Vec<f64> = drive.iter().map(|r| r[0].parse().unwrap()).collect();
    assert_eq!(times, vec![0.0, 1.5, 3.0]);
    let (eh, electrodes) = read_csv(&out.join("electrodes.csv"));
    assert_eq!(eh, "frame,t_start,t_end,id,col,row,x,y,value,unit,status");
    assert_eq!(electrodes.len(), 3 * 36);
    // drive.csv runs top row first (r0 = electrode row 6), electrodes.csv from row 1
    for e in &electrodes {
        let frame: usize = e[0].parse().unwrap();
        let (col, row): (usize, usize) = (e[4].parse().unwrap(), e[5].parse().unwrap());
        let v: f64 = e[8].parse().unwrap();
        let in_drive: f64 = drive[frame - 1][1 + (6 - row) * 6 + (col - 1)]
            .parse()
            .unwrap();
        assert_eq!(v.to_bits(), in_drive.to_bits());
        assert_eq!(e[9], "V/m");
    }
    let (ph, pots) = read_csv(&out.join("potentials.csv"));
    assert_eq!(ph, "frame,t_start,t_end,row,node,x,volts");
    assert_eq!(pots.len(), 3 * 6 * 7);
    for f in [
        "frame-00.png",
        "frame-02.png",
        "errors.png",
        "animation.gif",
    ] {
        assert!(out.join(f).is_file(), "{f}");
    }
    // neither the folder nor its drive.csv passes for a dimensionless drive
    for args in [
        vec!["forward", "--design", out.to_str().unwrap()],
        vec![
            "forward",
            "--drive",
            out.join("drive.csv").to_str().unwrap().to_string().leak(),
            "--time",
            "1",
        ],
    ] {
        let replay = dir.join("replay");
        let mut all = args.clone();
        all.extend(["--out", replay.to_str().unwrap()]);
        let o = eoshape(&all);
        assert!(
            !o.status.success(),
            "{args:?} replayed a device's drive as dimensionless"
        );
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            err.contains("in time") && err.trim().lines().count() == 1,
            "{err}"
        );
        assert!(!replay.exists());
    }
    // what the sequence does not take with a scene is refused before anything is written
    let refused = dir.join("refused");
    let mut args = moving.to_vec();
    args.extend([
        "--qp-route",
        "splitting",
        "--out",
        refused.to_str().unwrap(),
    ]);
    let o = eoshape(&args);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("--qp-route") && err.trim().lines().count() == 1,
        "{err}"
    );
    assert!(!refused.exists());
    let _ = std::fs::remove_dir_all(&dir);
}
