//! Actuation in time: drives, their exact modal responses and sequence designs.

use std::f64::consts::PI;

use eoshape::{
    design, design_sequence, forward, forward_driven, forward_series, Actuators, DesignSettings,
    Drive, DriveGrid, ForwardSettings, Modes, PatchGrid, PatchSet, SequenceSettings, Sine, Steps,
    Target,
};

use crate::common::{bump_image, fig3_pair, repo_path};

pub(crate) fn settings(time: Option<f64>, modes: usize, grid: usize) -> ForwardSettings {
    ForwardSettings::default()
        .time(time)
        .modes(Some(modes))
        .grid(grid)
}

fn with_drives(drives: Vec<Drive>) -> PatchSet {
    PatchSet {
        patches: fig3_pair().patches,
        drives,
    }
}

/// max |a - b| over max |b|.
pub(crate) fn mat_rel(a: &faer::Mat<f64>, b: &faer::Mat<f64>) -> f64 {
    let mut d = 0.0f64;
    let mut s = 0.0f64;
    for j in 0..b.ncols() {
        for i in 0..b.nrows() {
            d = d.max((a[(i, j)] - b[(i, j)]).abs());
            s = s.max(b[(i, j)].abs());
        }
    }
    d / s
}

fn steps(times: &[f64], values: &[f64]) -> Drive {
    Steps::new(times.to_vec(), values.to_vec())
        .expect("valid steps")
        .into()
}

#[test]
fn a_constant_drive_is_the_step_response_of_the_core_pipeline() {
    // held at 1 from 0, restated at 0.3: the time path, not the step shortcut
    let set = with_drives(vec![
        steps(&[0.0, 0.3], &[1.0, 1.0]),
        steps(&[0.0, 0.3], &[-1.0, -1.0]),
    ]);
    for t in [0.05, 0.3, 0.9] {
        let s = settings(Some(t), 64, 65);
        let a = forward(&set, &s).expect("driven");
        let b = forward(&fig3_pair(), &s).expect("step");
        let e = mat_rel(&a.deformation.coeffs, &b.deformation.coeffs);
        assert!(e < 1e-14, "t = {t}: {e:e}");
    }
    let steady = forward(&set, &settings(None, 64, 65)).expect("steady");
    let b = forward(&fig3_pair(), &settings(None, 64, 65)).expect("steady step");
    assert!(mat_rel(&steady.deformation.coeffs, &b.deformation.coeffs) < 1e-14);
}

#[test]
fn superposition_and_time_shift_hold() {
    let a = vec![steps(&[0.0, 0.1], &[2.0, -0.5]), steps(&[0.05], &[1.0])];
    let b: Vec<Drive> = vec![
        Sine::new(0.7, 40.0, 0.3).expect("sine").into(),
        Sine::new(-1.1, 5.0, 1.0).expect("sine").into(),
    ];
    let sum: Vec<Drive> = a
        .iter()
        .cloned()
        .zip(b.iter().cloned())
        .map(|(x, y)| x.plus(y))
        .collect();
    for t in [0.02, 0.11, 0.6] {
        let s = settings(Some(t), 48, 49);
        let fa = forward(&with_drives(a.clone()), &s).expect("a");
        let fb = forward(&with_drives(b.clone()), &s).expect("b");
        let fs = forward(&with_drives(sum.clone()), &s).expect("a + b");
        let ab = &fa.deformation.coeffs + &fb.deformation.coeffs;
        assert!(mat_rel(&fs.deformation.coeffs, &ab) < 1e-13, "t = {t}");
    }
    // the same drive started 0.25 later answers 0.25 later
    let tau = 0.25;
    let shifted = vec![
        steps(&[tau, 0.1 + tau], &[2.0, -0.5]),
        steps(&[0.05 + tau], &[1.0]),
    ];
    for t in [0.03, 0.2] {
        let f0 = forward(&with_drives(a.clone()), &settings(Some(t), 48, 49)).expect("a");
        let f1 = forward(
            &with_drives(shifted.clone()),
            &settings(Some(t + tau), 48, 49),
        )
        .expect("shifted");
        assert!(mat_rel(&f1.deformation.coeffs, &f0.deformation.coeffs) < 1e-12);
    }
}

#[test]
fn switching_off_decays_each_mode_like_its_rate() {
    let off = 0.2;
    let set = with_drives(vec![
        steps(&[0.0, off], &[1.0, 0.0]),
        steps(&[0.0, off], &[-1.0, 0.0]),
    ]);
    let at_off = forward(&fig3_pair(), &settings(Some(off), 40, 41)).expect("on");
    for t in [0.21, 0.3, 0.8] {
        let f = forward(&set, &settings(Some(t), 40, 41)).expect("off");
        let basis = eoshape::ModalBasis {
            membrane: eoshape::Membrane::default(),
            modes_x: 40,
            modes_y: 40,
            lambda: 0.0,
            time: None,
        };
        let expect = faer::Mat::from_fn(40, 40, |i, j| {
            at_off.deformation.coeffs[(i, j)] * (-basis.rate(i + 1, j + 1) * (t - off)).exp()
        });
        let d = &f.deformation.coeffs - &expect;
        let scale = at_off.deformation.coeffs.norm_max();
        assert!(d.norm_max() < 1e-14 * scale, "t = {t}");
    }
}

#[test]
fn a_square_wave_on_the_fig3_pair_matches_fine_time_stepping() {
    // square wave of period 0.1 on the two squares (+ and -), read at t = 0.37; the modal
    // ODEs c' = -F (c - c_s u(t)) integrated independently by RK4 with steps F h <= 0.02
    let m = 12;
    let period = 0.1;
    let switches: Vec<f64> = (0..8).map(|k| k as f64 * period / 2.0).collect();
    let vals: Vec<f64> = (0..8)
        .map(|k| if k % 2 == 0 { 1.0 } else { -1.0 })
        .collect();
    let neg: Vec<f64> = vals.iter().map(|v| -v).collect();
    let set = with_drives(vec![steps(&switches, &vals), steps(&switches, &neg)]);
    let t_end = 0.37;
    let s = settings(Some(t_end), m, 129);
    let exact = forward(&set, &s).expect("square wave");
    let steady = forward(&fig3_pair(), &settings(None, m, 129)).expect("steady");
    let basis = eoshape::ModalBasis {
        membrane: eoshape::Membrane::default(),
        modes_x: m,
        modes_y: m,
        lambda: 0.0,
        time: None,
    };
    let u = |t: f64| {
        let k = switches.iter().rposition(|s| *s <= t).unwrap_or(0);
        vals[k]
    };
    let mut coeffs = faer::Mat::<f64>::zeros(m, m);
    let mut edges = switches.clone();
    edges.push(t_end);
    edges.retain(|e| *e <= t_end);
    for j in 0..m {
        for i in 0..m {
            let f = basis.rate(i + 1, j + 1);
            let cs = steady.deformation.coeffs[(i, j)];
            let mut c = 0.0;
            for w in edges.windows(2) {
                let v = cs * u(w[0]);
                let n = ((f * (w[1] - w[0])) / 0.02).ceil() as usize + 4;
                let h = (w[1] - w[0]) / n as f64;
                for _ in 0..n {
                    let g = |c: f64| -f * (c - v);
                    let k1 = g(c);
                    let k2 = g(c + 0.5 * h * k1);
                    let k3 = g(c + 0.5 * h * k2);
                    let k4 = g(c + h * k3);
                    c += h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
                }
            }
            coeffs[(i, j)] = c;
        }
    }
    assert!(mat_rel(&coeffs, &exact.deformation.coeffs) < 1e-8);
    // the report's extremes are the series', found from the grid's best nodes: the same here
    let stepped = eoshape::ModalField {
        membrane: eoshape::Membrane::default(),
        coeffs,
    };
    let stepped = stepped.extremes(&stepped.evaluate(129, 129));
    let (a, b) = (stepped.max.value, exact.report.d_max);
    assert!((a - b).abs() < 1e-8 * b.abs(), "d_max {a} vs {b}");
    let (a, b) = (stepped.min.value, exact.report.d_min);
    assert!((a - b).abs() < 1e-8 * b.abs(), "d_min {a} vs {b}");
}

/// A seeded random grid drive.
pub(crate) fn random_drive(grid: PatchGrid, times: &[f64], seed: u64) -> DriveGrid {
    let mut x = seed;
    let mut next = || {
        x = x
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((x >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    };
    let values = times
        .iter()
        .map(|_| (0..grid.len()).map(|_| next()).collect())
        .collect();
    DriveGrid::new(grid, times.to_vec(), values).expect("valid drive")
}

#[test]
fn the_spectral_grid_recursion_equals_the_sum_over_patches() {
    let grid = PatchGrid::new(5, 4);
    let drive = random_drive(grid, &[0.0, 0.013, 0.05, 0.051, 0.2], 7);
    let set = drive
        .patch_set(&eoshape::Membrane::default())
        .expect("patch set");
    let times = [0.004, 0.013, 0.03, 0.0505, 0.12, 0.6];
    let s = settings(None, 37, 33);
    let a = forward_series(Actuators::Grid(&drive), &s, &times).expect("grid");
    let b = forward_series(Actuators::Patches(&set), &s, &times).expect("patches");
    for (ra, rb) in a.report.rows.iter().zip(&b.report.rows) {
        for (x, y) in [
            (ra.d_max, rb.d_max),
            (ra.d_min, rb.d_min),
            (ra.p_max, rb.p_max),
        ] {
            assert!(
                (x - y).abs() <= 1e-12 * y.abs().max(1e-3),
                "t = {}: {x} vs {y}",
                ra.time
            );
        }
    }
    // the steady state: the last values held
    let fa = forward_driven(Actuators::Grid(&drive), &s).expect("steady grid");
    let fb = forward_driven(Actuators::Patches(&set), &s).expect("steady patches");
    assert!(mat_rel(&fa.deformation.coeffs, &fb.deformation.coeffs) < 1e-12);
}

#[test]
fn drive_csv_round_trips() {
    let grid = PatchGrid::new(3, 2);
    let drive = random_drive(grid, &[0.0, 0.5, 1.25], 3);
    let text = drive.to_csv();
    let back = DriveGrid::from_csv(&text, std::path::Path::new("d.csv"), Some(grid)).expect("read");
    assert_eq!(back, drive);
    // the square grid is implied by the column count
    let sq = random_drive(PatchGrid::square(3), &[0.0, 1.0], 5);
    let back =
        DriveGrid::from_csv(&sq.to_csv(), std::path::Path::new("d.csv"), None).expect("read");
    assert_eq!(back, sq);
    for bad in [
        "time,a,b,c,d\n0,1,2,3,4\n0.5,1,2,3\n",     // ragged
        "time,a,b,c,d\n0.5,1,2,3,4\n0.2,1,2,3,4\n", // unsorted
        "time,a,b,c,d\n-1,1,2,3,4\n",               // negative time
        "time,a,b,c,d\n0,1,NaN,3,4\n",              // NaN
        "time,a,b\n0,1,2\n",                        // 2 patches: not square
    ] {
        let e = DriveGrid::from_csv(bad, std::path::Path::new("d.csv"), None).unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.starts_with("cannot parse d.csv") && !msg.contains('\n'),
            "{msg}"
        );
    }
}

fn sequence_settings(grid: usize, times: Vec<f64>, modes: usize) -> SequenceSettings {
    SequenceSettings::default()
        .grid(PatchGrid::square(grid))
        .modes(Modes::Fixed(modes))
        .frame_times(times)
}

#[test]
fn a_one_frame_sequence_is_the_design_at_that_time() {
    let target =
        Target::from_image_path(&repo_path("targets/step-channel.png"), false).expect("image");
    for (lambda, t) in [(0.0, 0.5), (1e-3, 0.02), (10.0, 3.0)] {
        let mut s = sequence_settings(14, vec![t], 56);
        s.lambda = lambda;
        let seq = design_sequence(std::slice::from_ref(&target), &s).expect("sequence");
        let one = design(
            &target,
            &DesignSettings::default()
                .grid(PatchGrid::square(14))
                .modes(Modes::Fixed(56))
                .lambda(lambda)
                .time(Some(t)),
        )
        .expect("design");
        let e = seq.report.frame_errors[0].rel_l2_error.expect("error");
        assert!(
            (e - one.report.rel_l2_error).abs() < 1e-12,
            "{e} vs {}",
            one.report.rel_l2_error
        );
        let scale = one.amplitudes.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        for (a, b) in seq.drive.values(0).iter().zip(&one.amplitudes) {
            assert!((a - b).abs() < 1e-9 * scale);
        }
    }
}

fn moving_bumps(k: usize, dt: f64) -> (Vec<Target>, Vec<f64>) {
    let times: Vec<f64> = (1..=k).map(|f| f as f64 * dt).collect();
    let targets = times
        .iter()
        .map(|t| bump_image(64, 64, PI / 4.0 + 3.0 * t, PI / 2.0, PI / 5.0))
        .collect();
    (targets, times)
}

#[test]
fn the_designed_drive_played_forward_gives_the_designed_frames() {
    let (targets, times) = moving_bumps(6, 0.03);
    let s = sequence_settings(8, times.clone(), 40);
    let seq = design_sequence(&targets, &s).expect("sequence");
    let coeffs = eoshape_coefficients(&seq.drive, &times, 40);
    for (f, c) in coeffs.iter().enumerate() {
        let e = mat_rel(c, &seq.frames[f].coeffs);
        assert!(e < 1e-11, "frame {f}: {e:e}");
    }
}

/// The deformation's coefficients of a grid drive at `times`, through the forward path.
fn eoshape_coefficients(drive: &DriveGrid, times: &[f64], modes: usize) -> Vec<faer::Mat<f64>> {
    times
        .iter()
        .map(|t| {
            forward_driven(Actuators::Grid(drive), &settings(Some(*t), modes, 9))
                .expect("forward")
                .deformation
                .coeffs
        })
        .collect()
}

#[test]
fn a_periodic_design_is_the_periodic_steady_state_of_its_drive() {
    let (targets, times) = moving_bumps(5, 0.04);
    let mut s = sequence_settings(6, times.clone(), 30);
    s.periodic = true;
    let seq = design_sequence(&targets, &s).expect("periodic");
    // play the period 60 times (e^{-F(1,1) 60 P} = e^{-48}) and read the last one
    let period = times[times.len() - 1];
    let reps = 60;
    let mut t_all = vec![];
    let mut v_all = vec![];
    for r in 0..reps {
        for (k, tau) in seq.drive.times().iter().enumerate() {
            t_all.push(r as f64 * period + tau);
            v_all.push(seq.drive.values(k).to_vec());
        }
    }
    let long = DriveGrid::new(seq.drive.grid(), t_all, v_all).expect("repeated drive");
    let last: Vec<f64> = times
        .iter()
        .map(|t| (reps - 1) as f64 * period + t)
        .collect();
    let coeffs = eoshape_coefficients(&long, &last, 30);
    for (f, c) in coeffs.iter().enumerate() {
        let e = mat_rel(c, &seq.frames[f].coeffs);
        assert!(e < 1e-9, "frame {f}: {e:e}");
    }
}

#[test]
#[expect(
    clippy::float_cmp,
    reason = "a zero-weight frame must change nothing, not a little"
)]
fn a_zero_weight_frame_does_not_steer_the_design() {
    let (mut targets, times) = moving_bumps(4, 0.05);
    let mut s = sequence_settings(6, times, 24);
    s.weights = Some(vec![1.0, 0.0, 1.0, 2.0]);
    let a = design_sequence(&targets, &s).expect("a");
    targets[1] = bump_image(64, 64, 2.0, 1.0, 0.4);
    let b = design_sequence(&targets, &s).expect("b");
    assert_eq!(a.drive, b.drive);
    assert_eq!(a.report.rel_l2_error, b.report.rel_l2_error);
    // and a frame that cannot be reached in time reports an error above its static floor
    let (targets, _) = moving_bumps(2, 0.05);
    let fast =
        design_sequence(&targets, &sequence_settings(6, vec![1e-4, 2e-4], 24)).expect("fast");
    let f = &fast.report.frame_errors[0];
    assert!(f.rel_l2_error.expect("e") >= f.static_rel_l2_error.expect("s") - 1e-12);
    assert!(fast.report.drive_overshoot > 10.0);
    assert!(!fast.report.warnings.is_empty());
}

#[test]
fn bad_sequences_get_one_clear_error() {
    let (targets, times) = moving_bumps(3, 0.1);
    let cases: Vec<(SequenceSettings, usize)> = vec![
        (sequence_settings(6, vec![0.2, 0.1, 0.3], 24), 3),
        (sequence_settings(6, vec![0.0, 0.1, 0.3], 24), 3),
        (sequence_settings(6, vec![0.1, f64::NAN, 0.3], 24), 3),
        (sequence_settings(6, times.clone(), 24), 2),
        (
            (sequence_settings(6, times.clone(), 24)).weights(Some(vec![1.0, 1.0])),
            3,
        ),
        (
            (sequence_settings(6, times.clone(), 24)).weights(Some(vec![0.0, 0.0, 0.0])),
            3,
        ),
        (sequence_settings(6, times.clone(), 4), 3),
    ];
    for (s, n) in cases {
        let e = design_sequence(&targets[..n], &s).unwrap_err().to_string();
        assert!(e.starts_with("invalid input") && !e.contains('\n'), "{e}");
    }
}

mod cli {
    use crate::cli::{eoshape, read_json, scratch};
    use crate::common::repo_path;

    fn fails_with_one_line(args: &[&str], needle: &str) {
        let o = eoshape(args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{args:?}: {err}");
        assert_eq!(err.trim().lines().count(), 1, "{err}");
        assert!(err.contains(needle), "{err}");
    }

    #[test]
    fn a_designed_sequence_plays_back_through_forward() {
        let out = scratch("seq");
        let o = eoshape(&[
            "design",
            repo_path("targets/smooth-dimples.png").to_str().unwrap(),
            "--resolution",
            "8",
            "--velocity",
            "1.5,0",
            "--frame-count",
            "4",
            "--frame-interval",
            "0.05",
            "--modes",
            "32",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        for f in [
            "drive.csv",
            "report.json",
            "errors.png",
            "animation.gif",
            "frame-00.png",
            "frame-03.png",
        ] {
            assert!(out.join(f).exists(), "{f}");
        }
        let r = read_json(&out.join("report.json"));
        assert_eq!(r["frames"], 4);
        let fwd = scratch("seq-fwd");
        let o = eoshape(&[
            "forward",
            "--drive",
            out.join("drive.csv").to_str().unwrap(),
            "--times",
            "0.05,0.1,0.15,0.2",
            "--modes",
            "32",
            "--grid",
            "257",
            "--out",
            fwd.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let s = read_json(&fwd.join("report.json"));
        // the same modes, the same render grid: the extremes of every frame agree
        for f in 0..4 {
            let a = s["rows"][f]["d_max"].as_f64().unwrap();
            let b = r["frame_errors"][f]["max"].as_f64().unwrap();
            assert!((a - b).abs() < 1e-9 * b.abs(), "frame {f}: {a} vs {b}");
        }
        for f in [
            "timeseries.csv",
            "timeseries.png",
            "animation.gif",
            "cross-sections.png",
            "frame-0000.png",
        ] {
            assert!(fwd.join(f).exists(), "{f}");
        }
    }

    #[test]
    fn bad_drives_and_time_flags_get_one_clear_line() {
        let dir = scratch("bad-drive");
        std::fs::create_dir_all(&dir).unwrap();
        let p = |name: &str, text: &str| {
            let f = dir.join(name);
            std::fs::write(&f, text).unwrap();
            f.to_str().unwrap().to_string()
        };
        let patch = |extra: &str| {
            format!(r#"{{"patches": [{{"cx": 1.5, "cy": 1.5, "half_width": 0.3, {extra}}}]}}"#)
        };
        let out = dir.join("out");
        let out = out.to_str().unwrap();
        let unsorted = p(
            "unsorted.json",
            &patch(r#""drive": {"times": [0, 0.5, 0.2], "values": [1, 2, 3]}"#),
        );
        fails_with_one_line(
            &["forward", &unsorted, "--time", "1", "--out", out],
            "increase strictly",
        );
        let negative = p(
            "negative.json",
            &patch(r#""drive": {"times": [-1], "values": [1]}"#),
        );
        fails_with_one_line(
            &["forward", &negative, "--time", "1", "--out", out],
            "non-negative",
        );
        let count = p(
            "count.json",
            &patch(r#""drive": {"times": [0, 1], "values": [1]}"#),
        );
        fails_with_one_line(
            &["forward", &count, "--time", "1", "--out", out],
            "one value per time",
        );
        let none = p("none.json", &patch(r#""cy2": 1"#));
        fails_with_one_line(&["forward", &none, "--out", out], "cannot parse");
        let sine = p(
            "sine.json",
            &patch(r#""sine": {"amplitude": 1, "omega": 3}"#),
        );
        fails_with_one_line(&["forward", &sine, "--out", out], "no steady state");
        fails_with_one_line(
            &[
                "forward", &sine, "--time", "1", "--times", "1,2", "--out", out,
            ],
            "not both",
        );
        fails_with_one_line(
            &["forward", &sine, "--times", "0.2,0.1", "--out", out],
            "increase strictly",
        );
        let csv = p("drive.csv", "time,a,b,c,d\n0,1,2,3,4\n0.5,1,2,NaN,4\n");
        fails_with_one_line(
            &["forward", "--drive", &csv, "--time", "1", "--out", out],
            "finite",
        );
        let csv = p("wrong.csv", "time,a,b,c\n0,1,2,3\n");
        fails_with_one_line(
            &["forward", "--drive", &csv, "--time", "1", "--out", out],
            "not a square grid",
        );
        fails_with_one_line(
            &[
                "forward",
                "--drive",
                &csv,
                "--resolution",
                "4",
                "--time",
                "1",
                "--out",
                out,
            ],
            "for a 4 x 4 grid",
        );
        fails_with_one_line(
            &[
                "design",
                "bump",
                "--velocity",
                "1,0",
                "--frame-count",
                "3",
                "--frame-interval",
                "0.1",
                "--out",
                out,
            ],
            "must be an image",
        );
        fails_with_one_line(
            &["design", "bump", "--frame-interval", "0.1", "--out", out],
            "belong to a design in time",
        );
        assert!(!std::path::Path::new(out).exists(), "nothing written");
    }
}

#[test]
fn a_scene_reports_its_time_scales_in_seconds() {
    let scene = eoshape::Scene::from_path(&repo_path("targets/step-channel.toml")).expect("scene");
    let target =
        Target::from_image_path(&repo_path("targets/step-channel.png"), false).expect("image");
    let d = eoshape::design_scene(&scene, &target).expect("design");
    let ts = d.report.time_scales_s;
    // eq. (4.5) for the broadest mode (1, 1), written out as in the paper
    let (_, tau11) = crate::scene::closed_form(&scene.sheet, &scene.fluid, 1.0, 1.0, 1.0, 1.0);
    assert!(
        crate::common::rel(ts.slowest_s, tau11) < 1e-12,
        "{} vs {tau11}",
        ts.slowest_s
    );
    assert!(crate::common::rel(ts.slowest_corner_rad_s * ts.slowest_s, 1.0) < 1e-14);
    // a patch-wide feature: k = pi D / l along one axis
    let dpatch = d.grid.nx as f64;
    let (_, taup) = crate::scene::closed_form(&scene.sheet, &scene.fluid, dpatch, 0.0, 1.0, 1.0);
    assert!(
        crate::common::rel(ts.patch_scale_s, taup) < 1e-12,
        "{} vs {taup}",
        ts.patch_scale_s
    );
    assert!(ts.amplitude_ratio < 1e-2 && ts.amplitude_ratio > 0.0);
}

#[test]
fn a_series_ticks_once_per_output_time_and_its_estimate_grows_with_them() {
    let grid = PatchGrid::new(4, 3);
    let drive = random_drive(grid, &[0.0, 0.02, 0.1], 5);
    let s = settings(None, 29, 21);
    let times: Vec<f64> = (1..=37).map(|k| 0.005 * f64::from(k)).collect();
    let ticks = std::sync::atomic::AtomicUsize::new(0);
    let with = eoshape::forward_series_with(Actuators::Grid(&drive), &s, &times, &|| {
        ticks.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    })
    .expect("series");
    assert_eq!(ticks.into_inner(), times.len());
    let plain = forward_series(Actuators::Grid(&drive), &s, &times).expect("series");
    for (a, b) in with.report.rows.iter().zip(&plain.report.rows) {
        assert_eq!(a.d_max.to_bits(), b.d_max.to_bits());
    }
    // and writing it ticks once per frame drawn
    let dir = crate::cli::scratch("series-ticks");
    let drawn = std::sync::atomic::AtomicUsize::new(0);
    eoshape::write_series_with(&dir, &with, &|| {
        drawn.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    })
    .expect("write");
    assert_eq!(drawn.into_inner(), times.len());
    assert!(dir
        .join(format!("frame-{:04}.png", times.len() - 1))
        .exists());
    std::fs::remove_dir_all(&dir).ok();
    let e1 = eoshape::series_estimate(Actuators::Grid(&drive), &s, 1000);
    let e2 = eoshape::series_estimate(Actuators::Grid(&drive), &s, 100_000);
    assert!(e2.seconds > 50.0 * e1.seconds && e2.bytes > 50.0 * e1.bytes);
}
