//! Arrays in and out, read-back of designs, provenance, --json/--quiet and sharded sweeps.

use std::path::Path;

use crate::cli::{eoshape, one_line_error, read_json};
use crate::common::repo_path;
use eoshape::{
    merge_parts, sweep, sweep_shard, Array2, DesignSettings, Modes, PatchGrid, SavedDesign, Shard,
    SweepSettings, Target, TargetOptions,
};

fn ok(o: &std::process::Output) {
    assert!(
        o.status.success(),
        "stdout {}\nstderr {}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// A signed 20 x 30 surface, seeded.
fn signed_array() -> Array2 {
    let (rows, cols) = (20, 30);
    let mut state = 0x9e37_79b9_7f4a_7c15_u64;
    let values = (0..rows * cols)
        .map(|i| {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let noise = (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
            let (r, c) = ((i / cols) as f64, (i % cols) as f64);
            (c / 29.0 * std::f64::consts::PI).sin() * (r / 19.0 - 0.4) + 0.1 * noise
        })
        .collect();
    Array2::new(rows, cols, values).unwrap()
}

#[test]
#[expect(
    clippy::float_cmp,
    reason = "the CLI and the library run the same arithmetic; JSON round-trips doubles"
)]
fn signed_npy_target_is_the_librarys_design_and_row_zero_is_y_zero() {
    let dir = tempfile::tempdir().unwrap();
    let a = signed_array();
    let npy = dir.path().join("t.npy");
    std::fs::write(&npy, a.npy().unwrap()).unwrap();
    let out = dir.path().join("out");
    ok(&eoshape(&[
        "design",
        s(&npy),
        "--resolution",
        "6",
        "--out",
        s(&out),
    ]));
    let settings = DesignSettings::default().grid(PatchGrid::square(6));
    let lib = eoshape::design(&Target::from_array(&a).unwrap(), &settings).unwrap();
    let r = read_json(&out.join("report.json"));
    assert_eq!(r["rel_l2_error"].as_f64().unwrap(), lib.report.rel_l2_error);
    assert!(lib.report.min < 0.0 && lib.report.max > 0.0);
    let (grid, back) = eoshape::read_amplitudes(s(&out.join("amplitudes.npy")), None).unwrap();
    assert_eq!(grid, PatchGrid::square(6));
    assert_eq!(back, lib.amplitudes);
    // the picture-layout CSV reads back to the same amplitudes
    let (_, csv) = eoshape::read_amplitudes(s(&out.join("amplitudes.csv")), None).unwrap();
    assert_eq!(csv, lib.amplitudes);
    // row 0 = y = 0: the array's first row is the image's last
    let Target::Image(img) = Target::from_array(&a).unwrap() else {
        panic!("an array is an image target")
    };
    let (values, width) = (img.values(), img.width());
    assert_eq!(&values[values.len() - width..], &a.values[..width]);
    // --flip-y reads an array stored top row first
    let flipped = dir.path().join("f.npy");
    std::fs::write(&flipped, a.flipped_rows().npy().unwrap()).unwrap();
    let t = Target::open(s(&flipped), TargetOptions::default().flip_y(true)).unwrap();
    assert_eq!(t, Target::from_array(&a).unwrap());
}

#[test]
fn csv_and_npz_targets_and_their_errors() {
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("t.csv");
    std::fs::write(&csv, "# heights\n0, 1, -0.5\n2, 0.25, 1e-3\n").unwrap();
    let a = eoshape::read_array(s(&csv)).unwrap();
    assert_eq!((a.rows, a.cols), (2, 3));
    assert_eq!(a.values, vec![0.0, 1.0, -0.5, 2.0, 0.25, 1e-3]);
    let ragged = dir.path().join("r.csv");
    std::fs::write(&ragged, "1,2\n3\n").unwrap();
    let out = dir.path().join("o");
    one_line_error(
        &eoshape(&["design", s(&ragged), "--out", s(&out)]),
        "row 2 has 1 values",
    );
    let word = dir.path().join("w.csv");
    std::fs::write(&word, "1,x\n").unwrap();
    one_line_error(
        &eoshape(&["design", s(&word), "--out", s(&out)]),
        "'x' is not a number",
    );
    one_line_error(
        &eoshape(&["design", s(&csv), "--invert", "--out", s(&out)]),
        "--invert applies to images",
    );
    one_line_error(
        &eoshape(&[
            "design",
            s(&repo_path("targets/step-channel.png")),
            "--flip-y",
            "--out",
            s(&out),
        ]),
        "--flip-y applies to arrays",
    );
    assert!(!out.exists());
}

#[test]
fn forward_design_reproduces_the_reported_extremes() {
    let dir = tempfile::tempdir().unwrap();
    for (k, args) in [
        vec!["bump", "--resolution", "10"],
        vec![
            "targets/step-channel.png",
            "--resolution",
            "8",
            "--lambda",
            "0.01",
            "--time",
            "0.4",
        ],
    ]
    .into_iter()
    .enumerate()
    {
        let d = dir.path().join(format!("d{k}"));
        let f = dir.path().join(format!("f{k}"));
        let mut a: Vec<String> = vec!["design".into()];
        a.extend(args.iter().map(|x| {
            if x.starts_with("targets/") {
                repo_path(x).display().to_string()
            } else {
                x.to_string()
            }
        }));
        a.extend(["--out".into(), s(&d).into()]);
        ok(&eoshape(&a.iter().map(String::as_str).collect::<Vec<_>>()));
        ok(&eoshape(&["forward", "--design", s(&d), "--out", s(&f)]));
        let (dr, fr) = (
            read_json(&d.join("report.json")),
            read_json(&f.join("report.json")),
        );
        let scale = dr["deformation_max"]
            .as_f64()
            .unwrap()
            .abs()
            .max(dr["deformation_min"].as_f64().unwrap().abs());
        for key in ["deformation_max", "deformation_min"] {
            let (x, y) = (dr[key].as_f64().unwrap(), fr[key].as_f64().unwrap());
            assert!((x - y).abs() <= 1e-12 * scale, "{key}: {x} vs {y}");
        }
        assert_eq!(fr["modes"], dr["evaluation_modes"]);
        assert_eq!(fr["grid"], dr["render_points"]);
        // the inputs the forward run read, hashed
        let inputs = fr["inputs"].as_array().unwrap();
        assert_eq!(inputs.len(), 2, "{inputs:?}");
        let saved = SavedDesign::from_folder(&d).unwrap();
        assert_eq!(saved.settings.time, dr["time"].as_f64());
    }
    // a CSV of the wrong shape for --resolution, and a folder that is not a design
    let out = dir.path().join("x");
    one_line_error(
        &eoshape(&[
            "forward",
            "--amplitudes",
            s(&dir.path().join("d0/amplitudes.csv")),
            "--resolution",
            "9",
            "--out",
            s(&out),
        ]),
        "holds a 10 x 10 grid",
    );
    std::fs::create_dir_all(dir.path().join("empty")).unwrap();
    one_line_error(
        &eoshape(&[
            "forward",
            "--design",
            s(&dir.path().join("empty")),
            "--out",
            s(&out),
        ]),
        "cannot read",
    );
    assert!(!out.exists());
}

#[test]
fn provenance_json_and_quiet() {
    let dir = tempfile::tempdir().unwrap();
    let target = repo_path("targets/thin-lines.png");
    let out = dir.path().join("d");
    let o = eoshape(&[
        "design",
        s(&target),
        "--resolution",
        "6",
        "--json",
        "--out",
        s(&out),
    ]);
    ok(&o);
    let printed: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let written = read_json(&out.join("report.json"));
    // the same report, but for the timings of the write itself (none are in it)
    assert_eq!(printed, written);
    assert_eq!(written["eoshape_version"], env!("CARGO_PKG_VERSION"));
    assert!(written["command"]
        .as_array()
        .unwrap()
        .iter()
        .any(|a| a == "--json"));
    let input = &written["inputs"][0];
    assert_eq!(input["role"], "target");
    assert_eq!(
        input["sha256"],
        eoshape::InputFile::new("t", &target).unwrap().sha256
    );
    let q = eoshape(&[
        "--quiet",
        "design",
        "bump",
        "--resolution",
        "4",
        "--out",
        s(&out),
    ]);
    ok(&q);
    assert!(q.stdout.is_empty());
}

fn small_sweep() -> SweepSettings {
    SweepSettings::default()
        .resolutions((2..=9).collect())
        .modes(vec![Modes::default(), Modes::Fixed(40)])
        .lambdas(vec![0.0, 0.01])
}

fn without_timing(mut rows: Vec<eoshape::SweepRow>) -> Vec<eoshape::SweepRow> {
    for r in &mut rows {
        r.compute_ms = 0.0;
    }
    rows
}

#[test]
fn four_shards_merge_to_the_unsharded_sweep() {
    let settings = small_sweep();
    let target = Target::Bump;
    let whole = sweep(&target, &settings, &|| {}).unwrap();
    let parts: Vec<_> = (1..=4)
        .map(|i| sweep_shard(&target, &settings, Shard::new(i, 4).unwrap(), &|| {}).unwrap())
        .collect();
    // every slice has a share, and the slices are disjoint and complete
    assert!(parts.iter().all(|p| !p.is_empty()));
    assert_eq!(
        parts.iter().map(eoshape::SweepPart::len).sum::<usize>(),
        parts[0].jobs
    );
    let merged = merge_parts(&parts).unwrap();
    assert_eq!(
        without_timing(merged.rows),
        without_timing(whole.rows.clone())
    );
    assert_eq!(merged.modes_study, whole.modes_study);
    // any order of the parts
    let mut reversed = parts.clone();
    reversed.reverse();
    assert_eq!(
        merge_parts(&reversed).unwrap().modes_study,
        whole.modes_study
    );
    // through the files and the CLI, one after another
    let dir = tempfile::tempdir().unwrap();
    let mut dirs = Vec::new();
    for i in 1..=4 {
        let d = dir.path().join(format!("part{i}"));
        ok(&eoshape(&[
            "sweep",
            "bump",
            "--resolutions",
            "2..9",
            "--modes",
            "auto,40",
            "--lambda",
            "0,0.01",
            "--shard",
            &format!("{i}/4"),
            "--out",
            s(&d),
        ]));
        dirs.push(d);
    }
    let merged_dir = dir.path().join("merged");
    let mut args = vec!["merge".to_string()];
    args.extend(dirs.iter().map(|d| s(d).to_string()));
    args.extend(["--out".into(), s(&merged_dir).into()]);
    ok(&eoshape(
        &args.iter().map(String::as_str).collect::<Vec<_>>(),
    ));
    let text = std::fs::read_to_string(merged_dir.join("sweep.csv")).unwrap();
    let strip = |t: &str| -> Vec<String> {
        t.lines()
            .map(|l| l.rsplit_once(',').map(|(a, _)| a.to_string()).unwrap())
            .collect()
    };
    assert_eq!(strip(&text), strip(&whole.csv()));
    for chart in ["error.png", "modes.png", "speed-accuracy.png"] {
        assert!(merged_dir.join(chart).exists(), "{chart}");
    }
}

#[test]
fn bad_shards_and_mismatched_parts_are_refused() {
    for spec in ["0/4", "5/4", "1/0", "x/4", "3"] {
        let e = spec.parse::<Shard>().unwrap_err().to_string();
        assert!(e.contains("shard"), "{spec}: {e}");
    }
    let settings = small_sweep();
    let part = |i: usize, s: &SweepSettings, t: &Target| {
        sweep_shard(t, s, Shard::new(i, 3).unwrap(), &|| {}).unwrap()
    };
    let t = Target::Bump;
    let ps: Vec<_> = (1..=3).map(|i| part(i, &settings, &t)).collect();
    let err = |v: &[eoshape::SweepPart]| merge_parts(v).unwrap_err().to_string();
    assert!(err(&ps[..2]).contains("shard 3/3 is missing"));
    assert!(err(&[ps[0].clone(), ps[0].clone(), ps[2].clone()]).contains("given twice"));
    let other = small_sweep().lambdas(vec![0.0, 0.02]);
    let foreign = part(3, &other, &t);
    assert!(err(&[ps[0].clone(), ps[1].clone(), foreign]).contains("different sweep"));
    let other_target = crate::common::bump_image(16, 16, 1.5, 1.5, 1.0);
    let foreign = part(3, &settings, &other_target);
    assert!(err(&[ps[0].clone(), ps[1].clone(), foreign]).contains("different sweep"));
    assert!(merge_parts(&[]).is_err());
    // parts edited by hand: every count checked before it sizes anything, every row
    // against the job its settings name, no panic on any of them
    let json: Vec<serde_json::Value> = ps
        .iter()
        .map(|p| serde_json::to_value(p).unwrap())
        .collect();
    let tampered = |k: usize, edit: &dyn Fn(&mut serde_json::Value)| {
        let mut v = json.clone();
        edit(&mut v[k]);
        let parts: Vec<eoshape::SweepPart> = v
            .into_iter()
            .map(|x| serde_json::from_value(x).unwrap())
            .collect();
        merge_parts(&parts).unwrap_err().to_string()
    };
    let huge = serde_json::json!(1_000_000_000_000_000u64);
    let max = serde_json::json!(u64::MAX);
    for (what, e) in [
        (
            "shard count 1e15",
            tampered(0, &|p| p["shard"]["count"] = huge.clone()),
        ),
        (
            "shard count max",
            tampered(0, &|p| p["shard"]["count"] = max.clone()),
        ),
        ("jobs 1e15", tampered(1, &|p| p["jobs"] = huge.clone())),
        ("jobs max", tampered(1, &|p| p["jobs"] = max.clone())),
        ("all jobs 1e15", {
            let mut v = json.clone();
            for p in &mut v {
                p["jobs"] = huge.clone();
            }
            let parts: Vec<eoshape::SweepPart> = v
                .into_iter()
                .map(|x| serde_json::from_value(x).unwrap())
                .collect();
            merge_parts(&parts).unwrap_err().to_string()
        }),
        (
            "non-ASCII hash",
            tampered(2, &|p| p["sweep_hash"] = "ééééééééééééé".into()),
        ),
        (
            "settings",
            tampered(0, &|p| p["settings"]["lambdas"][0] = 0.5.into()),
        ),
    ] {
        assert!(!e.is_empty(), "{what}");
    }
    // a row: the first outcome of shard 1 is job 0, a row of the sweep
    let row = |edit: &dyn Fn(&mut serde_json::Value)| {
        tampered(0, &|p| edit(&mut p["outcomes"][0][1]["Row"]))
    };
    for (what, e) in [
        ("resolution 0", row(&|r| r["resolution"] = 0.into())),
        (
            "resolution 1e18",
            row(&|r| r["resolution"] = serde_json::json!(1_000_000_000_000_000_000u64)),
        ),
        ("lambda -1", row(&|r| r["lambda"] = (-1.0).into())),
        (
            "negative error",
            row(&|r| r["rel_l2_error"] = (-0.5).into()),
        ),
        ("negative time", row(&|r| r["compute_ms"] = (-3.0).into())),
        ("method", row(&|r| r["method"] = "spectral,\nnormal".into())),
    ] {
        assert!(
            e.contains("job 0") || e.contains("is the design"),
            "{what}: {e}"
        );
    }
    // Slurm's job-array variables, counted from their minimum
    let env = |id: &'static str, min: Option<&'static str>| {
        move |k: &str| match k {
            "SLURM_ARRAY_TASK_ID" => Some(id.to_string()),
            "SLURM_ARRAY_TASK_COUNT" => Some("4".to_string()),
            "SLURM_ARRAY_TASK_MIN" => min.map(str::to_string),
            _ => None,
        }
    };
    assert_eq!(
        Shard::from_slurm(&env("0", None)).unwrap(),
        Some(Shard::new(1, 4).unwrap())
    );
    assert_eq!(
        Shard::from_slurm(&env("4", Some("1"))).unwrap(),
        Some(Shard::new(4, 4).unwrap())
    );
    assert!(Shard::from_slurm(&env("4", None)).is_err());
    assert_eq!(Shard::from_slurm(&|_| None).unwrap(), None);
}

#[test]
fn runs_refuse_the_flags_they_would_ignore() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("o");
    let scene = repo_path("targets/step-channel.toml");
    let o = eoshape(&[
        "design",
        "--scene",
        s(&scene),
        "--method",
        "tikhonov",
        "--lambda",
        "5",
        "--modes",
        "7",
        "--ridge",
        "3",
        "--tolerance",
        "0.5",
        "--out",
        s(&out),
    ]);
    one_line_error(
        &o,
        "--modes, --lambda, --method, --ridge, --tolerance do not apply with --scene",
    );
    one_line_error(
        &eoshape(&[
            "sweep",
            "bump",
            "--scene",
            s(&scene),
            "--time",
            "1",
            "--resolutions",
            "4",
            "--out",
            s(&out),
        ]),
        "--time does not apply with --scene",
    );
    assert!(!out.exists());
    // flags the other settings of a plain design would ignore
    for (extra, want) in [
        (
            &["--ridge", "3"][..],
            "ridge (--ridge) is the weight of method tikhonov",
        ),
        (
            &["--method", "gauge", "--ridge", "3"][..],
            "ridge (--ridge) is the weight of method tikhonov",
        ),
        (
            &["--modes", "40", "--tolerance", "1e-3"][..],
            "tolerance (--tolerance) is the tolerance of modes auto",
        ),
    ] {
        let mut a = vec!["design", "bump", "--resolution", "4", "--out", s(&out)];
        a.extend_from_slice(extra);
        one_line_error(&eoshape(&a), want);
        assert!(!out.exists());
    }
    // and what they apply to runs
    let o = eoshape(&[
        "design",
        "bump",
        "--resolution",
        "4",
        "--method",
        "tikhonov",
        "--ridge",
        "3",
        "--modes",
        "auto",
        "--tolerance",
        "1e-4",
        "--out",
        s(&out),
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn completions_and_man_page() {
    for shell in ["bash", "zsh", "fish"] {
        let o = eoshape(&["completions", shell]);
        ok(&o);
        let text = String::from_utf8_lossy(&o.stdout);
        assert!(text.contains("merge") && text.contains("flip-y"), "{shell}");
    }
    let o = eoshape(&["man"]);
    ok(&o);
    let page = String::from_utf8_lossy(&o.stdout);
    assert!(page.contains(".TH eoshape 1"), "{page}");
    one_line_error(
        &eoshape(&["completions", "tcsh"]),
        "invalid value 'tcsh' for '<SHELL>' [possible values: bash",
    );
}
