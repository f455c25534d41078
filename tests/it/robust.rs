//! Output folders replaced whole and never mixed, symlinks refused, and numbers beyond
//! double precision refused instead of written.

use std::path::Path;
use std::process::Command;

use crate::cli::{eoshape, names, one_line_error, read_json, s};
use crate::common::repo_path;

#[test]
fn a_new_run_replaces_the_folder_whole() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let image = repo_path("targets/step-channel.png");
    let o = eoshape(&["design", s(&image), "--resolution", "6", "--out", s(&out)]);
    assert!(o.status.success());
    assert!(out.join("cross-sections.png").exists());
    // a scene design into the same folder: none of the image design's files stay
    let o = eoshape(&[
        "design",
        "--scene",
        s(&repo_path("targets/step-channel.toml")),
        "--resolution",
        "6",
        "--out",
        s(&out),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(
        names(&out),
        [
            "cross-sections.png",
            "deformation.npy",
            "deformation.png",
            "electrodes.csv",
            "electrodes.png",
            "eoshape-manifest.json",
            "field.csv",
            "field.npy",
            "potentials.csv",
            "potentials.png",
            "report.json"
        ]
    );
    // nothing but the folder itself is left beside it
    assert_eq!(names(dir.path()), ["out"]);
}

#[test]
fn folders_and_links_eoshape_did_not_write_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let outside = dir.path().join("outside.txt");
    std::fs::write(&outside, "keep me").unwrap();
    // a planted link inside an earlier result
    let out = dir.path().join("out");
    std::fs::create_dir(&out).unwrap();
    std::os::unix::fs::symlink(&outside, out.join("report.json")).unwrap();
    one_line_error(
        &eoshape(&["design", "bump", "--resolution", "4", "--out", s(&out)]),
        "did not write",
    );
    // the output folder itself a link
    let link = dir.path().join("link");
    std::os::unix::fs::symlink(dir.path(), &link).unwrap();
    one_line_error(
        &eoshape(&["design", "bump", "--resolution", "4", "--out", s(&link)]),
        "is a symbolic link",
    );
    // a folder of the user's own files is never replaced
    let mine = dir.path().join("mine");
    std::fs::create_dir(&mine).unwrap();
    std::fs::write(mine.join("notes.txt"), "mine").unwrap();
    one_line_error(
        &eoshape(&["design", "bump", "--resolution", "4", "--out", s(&mine)]),
        "notes.txt",
    );
    assert_eq!(std::fs::read_to_string(&outside).unwrap(), "keep me");
    assert_eq!(names(&mine), ["notes.txt"]);
    assert!(std::fs::symlink_metadata(out.join("report.json"))
        .unwrap()
        .file_type()
        .is_symlink());
}

#[test]
fn concurrent_writers_leave_one_complete_set() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let bin = env!("CARGO_BIN_EXE_eoshape");
    let expected = [
        "amplitudes.csv",
        "amplitudes.npy",
        "amplitudes.png",
        "cross-sections.png",
        "deformation.npy",
        "deformation.png",
        "electrodes.csv",
        "eoshape-manifest.json",
        "report.json",
    ];
    for round in 0..20 {
        // one slow writer (a larger render grid) and one fast, started together
        let slow = Command::new(bin)
            .args(["--quiet", "design", "bump", "--resolution", "24"])
            .args(["--out", s(&out)])
            .spawn()
            .unwrap();
        let fast = Command::new(bin)
            .args(["--quiet", "design", "bump", "--resolution", "5"])
            .args(["--out", s(&out)])
            .spawn()
            .unwrap();
        for mut child in [slow, fast] {
            assert!(child.wait().unwrap().success(), "round {round}");
        }
        assert_eq!(names(&out), expected, "round {round}");
        let r = read_json(&out.join("report.json"));
        let d = r["resolution"].as_u64().unwrap() as usize;
        let csv = std::fs::read_to_string(out.join("amplitudes.csv")).unwrap();
        assert_eq!(csv.lines().count(), d, "round {round}: mixed files");
        let (grid, _) = eoshape::read_amplitudes(s(&out.join("amplitudes.npy")), None).unwrap();
        assert_eq!((grid.nx, grid.ny), (d, d), "round {round}: mixed files");
        assert_eq!(names(dir.path()), ["out"], "round {round}: staging left");
    }
}

#[test]
fn numbers_beyond_double_precision_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    one_line_error(
        &eoshape(&[
            "design",
            "bump",
            "--resolution",
            "4",
            "--modes",
            "8",
            "--lambda",
            "1e251",
            "--time",
            "1e-172",
            "--method",
            "tikhonov",
            "--out",
            s(&out),
        ]),
        "beyond double precision",
    );
    let scene = std::fs::read_to_string(repo_path("targets/step-channel.toml")).unwrap();
    let image = repo_path("targets/step-channel.png");
    for (from, to) in [
        ("permittivity = 7.08e-10", "permittivity = 1e300"),
        ("height = 1e-6 ", "height = 5e-324 "),
        ("film_thickness = 100e-6 ", "film_thickness = 1e-200 "),
        ("field_max = 1.0e4 ", "field_max = 1e300 "),
        ("tension = 15.0 ", "tension = 1e-300 "),
    ] {
        assert!(scene.contains(from), "{from}");
        let text = scene
            .replace(from, to)
            .replace("\"step-channel.png\"", &format!("\"{}\"", image.display()));
        let path = dir.path().join("scene.toml");
        std::fs::write(&path, text).unwrap();
        one_line_error(
            &eoshape(&["design", "--scene", s(&path), "--out", s(&out)]),
            "double precision",
        );
    }
    let patches = dir.path().join("p.json");
    std::fs::write(
        &patches,
        r#"{"patches": [{"cx": 1.5, "cy": 1.5, "half_width": 0.3, "amplitude": 1.7e308},
                        {"cx": 1.6, "cy": 1.5, "half_width": 0.3, "amplitude": 1.7e308}]}"#,
    )
    .unwrap();
    one_line_error(
        &eoshape(&["forward", s(&patches), "--out", s(&out)]),
        "beyond double precision",
    );
    assert!(!out.exists());
}

#[test]
fn hand_built_values_of_the_public_api_are_refused_not_panicked_on() {
    let settings = eoshape::DesignSettings::default().grid(eoshape::PatchGrid::square(4));
    // an image whose size does not match its values, or with a NaN, cannot be built
    let e = eoshape::Target::from_pixels(3, 3, vec![1.0; 4])
        .unwrap_err()
        .to_string();
    assert!(e.contains("width*height"), "{e}");
    assert!(eoshape::PixelImage::new(1, 1, vec![f64::NAN]).is_err());
    // a blank one can, and every entry point refuses it
    let blank = eoshape::Target::from_pixels(3, 3, vec![0.0; 9]).unwrap();
    assert!(eoshape::design(&blank, &settings).is_err());
    assert!(eoshape::sweep(&blank, &eoshape::SweepSettings::default(), &|| {}).is_err());
    let set = eoshape::PatchSet {
        patches: vec![eoshape::Patch::square(1.0, 1.0, 0.2); 2],
        drives: vec![eoshape::Drive::step(1.0).unwrap()],
    };
    let e = eoshape::forward(&set, &eoshape::ForwardSettings::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("2 patches but 1 drives"), "{e}");
    // a constrained design's solver settings, assigned by hand, are checked before use
    let bump = eoshape::Target::Bump;
    for (qp, want) in [
        (
            eoshape::BoundedSettings::default().gap_rel(f64::NAN),
            "gap_rel",
        ),
        (
            eoshape::BoundedSettings::default().time_budget_s(-1.0),
            "time_budget_s",
        ),
    ] {
        let e = eoshape::design(&bump, &settings.clone().qp(qp))
            .unwrap_err()
            .to_string();
        assert!(e.contains(want), "{e}");
    }
}

/// Two findings of the long fuzz run, kept: a forward run of patches at a mode count past
/// the machine panicked in an allocation, and a parser's message quoting a newline came out
/// on two lines.
#[test]
fn fuzz_findings_stay_fixed() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    one_line_error(
        &eoshape(&[
            "forward",
            s(&repo_path("tests/data/fig3-two-squares.json")),
            "--grid",
            "2",
            "--modes",
            "100000",
            "--out",
            s(&out),
        ]),
        "request too large",
    );
    let p = dir.path().join("p.json");
    std::fs::write(&p, "{\"patch\n\": 1}").unwrap();
    one_line_error(
        &eoshape(&["forward", s(&p), "--out", s(&out)]),
        "cannot parse",
    );
    assert!(!out.exists());
}

#[test]
fn a_huge_image_is_refused_from_its_header() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("big.png");
    // 4000 x 4000 grey, a few kB compressed: 16 MB decoded (held as they are)
    image::GrayImage::from_pixel(4000, 4000, image::Luma([0u8]))
        .save(&path)
        .unwrap();
    assert!(std::fs::metadata(&path).unwrap().len() < 200_000);
    let out = dir.path().join("out");
    // 30 MB: the process itself takes 16 MiB of it (resources::BASE_BYTES), the image
    // would take its 16 MB and more
    let o = Command::new(env!("CARGO_BIN_EXE_eoshape"))
        .env("EOSHAPE_MEMORY_LIMIT", "30000000")
        .args(["design", s(&path), "--resolution", "4", "--out", s(&out)])
        .output()
        .unwrap();
    one_line_error(&o, "reading the 4000 x 4000 image");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("the largest that fits is pixels"), "{err}");
    assert!(!out.exists());
}

/// The size reproducers of the issue: each ends in one clean line (or, where the request
/// fits, a correct answer) within seconds.
#[test]
fn size_reproducers_end_cleanly() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let amps = crate::cli::ones_npy(dir.path());
    for args in [
        vec!["design", "bump", "--resolution", "4", "--modes", "100000"],
        vec!["design", "bump", "--modes", "18446744073709551615"],
        vec!["design", "bump", "--resolution", "100000"],
        vec!["design", "bump", "--resolution", "400", "--method", "gauge"],
        vec!["forward", "--amplitudes", s(&amps), "--grid", "100000"],
        vec!["forward", "--amplitudes", s(&amps), "--modes", "100000"],
        vec!["sweep", "bump", "--resolutions", "2..100000:50000"],
    ] {
        let start = std::time::Instant::now();
        let mut a = args.clone();
        a.extend(["--out", s(&out)]);
        one_line_error(&eoshape(&a), "request too large");
        assert!(start.elapsed().as_secs_f64() < 10.0, "{args:?}");
        assert!(!out.exists(), "{args:?}");
    }
    // what fits runs: D = 200 (12.7 GB asked once) and the sweep that exited 101
    let o = eoshape(&["design", "bump", "--resolution", "200", "--out", s(&out)]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = eoshape(&[
        "sweep",
        "bump",
        "--resolutions",
        "2..200:66",
        "--out",
        s(&out),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn a_blank_study_and_an_all_dead_device_are_refused_up_front() {
    let dir = tempfile::tempdir().unwrap();
    let blank = dir.path().join("blank.png");
    image::GrayImage::from_pixel(16, 16, image::Luma([255u8]))
        .save(&blank)
        .unwrap();
    let out = dir.path().join("out");
    one_line_error(
        &eoshape(&[
            "stability",
            s(&blank),
            "--resolutions",
            "4",
            "--out",
            s(&out),
        ]),
        "blank",
    );
    let scene = std::fs::read_to_string(repo_path("targets/step-channel.toml"))
        .unwrap()
        .replace(
            "resolution = 28",
            "resolution = 2\ndead = [[0, 0], [0, 1], [1, 0], [1, 1], [1, 1]]",
        )
        .replace(
            "\"step-channel.png\"",
            &format!("\"{}\"", repo_path("targets/step-channel.png").display()),
        );
    let path = dir.path().join("dead.toml");
    std::fs::write(&path, scene).unwrap();
    one_line_error(
        &eoshape(&["design", "--scene", s(&path), "--out", s(&out)]),
        "all 4 patches are dead",
    );
    assert!(!out.exists());
}

/// A sweep stops at its first failed design: the other workers start nothing new.
#[test]
fn a_sweep_stops_at_its_first_error() {
    use std::sync::atomic::{AtomicUsize, Ordering};
    let settings = eoshape::SweepSettings::default()
        .resolutions((2..=60).collect())
        .lambdas(vec![1e300, 0.0]);
    let ran = AtomicUsize::new(0);
    let e = eoshape::sweep(&eoshape::Target::Bump, &settings, &|| {
        ran.fetch_add(1, Ordering::Relaxed);
    })
    .unwrap_err();
    assert!(e.to_string().contains("did not converge"), "{e}");
    let total = 2 * 59 + 7 * 2;
    let ran = ran.into_inner();
    assert!(
        ran < total / 4,
        "{ran} of {total} designs ran after the first error"
    );
}

#[test]
fn huge_and_tiny_numbers_print_short_in_errors() {
    let out = std::env::temp_dir().join(format!("eoshape-tidy-{}", std::process::id()));
    let o = eoshape(&[
        "design",
        "bump",
        "--resolution",
        "4",
        "--amplitude-max",
        "1e300",
        "--amplitude-min",
        "2e300",
        "--out",
        s(&out),
    ]);
    one_line_error(&o, "amplitude_min (2e300) exceeds amplitude_max (1e300)");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.len() < 200, "{err}");
    assert!(!out.exists());
}

/// Every file below `dir` with its bytes, by relative path.
fn snapshot(dir: &Path) -> Vec<(String, Vec<u8>)> {
    names(dir)
        .into_iter()
        .map(|n| {
            let bytes = std::fs::read(dir.join(&n)).expect("read file");
            (n, bytes)
        })
        .collect()
}

/// A file-size limit mid-write (the shell's `ulimit -f`; a full quota fails the same way):
/// one line and a non-zero exit, the earlier result in that place whole and unchanged, and
/// nothing new beside it (no half folder, no staging directory).
#[cfg(target_os = "linux")]
#[test]
fn a_write_cut_off_by_a_file_size_limit_leaves_the_old_result_and_nothing_new() {
    use std::os::unix::process::CommandExt;
    let parent = crate::cli::scratch("fsize");
    std::fs::create_dir_all(&parent).expect("scratch");
    let out = parent.join("result");
    let out_s = out.to_str().unwrap();
    let first = eoshape(&[
        "design",
        "bump",
        "--resolution",
        "8",
        "--out",
        out_s,
        "--quiet",
    ]);
    assert!(
        first.status.success(),
        "{}",
        String::from_utf8_lossy(&first.stderr)
    );
    let before = snapshot(&out);
    assert!(
        before.iter().any(|(_, b)| b.len() > 64 * 1024),
        "a file must pass the limit"
    );
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_eoshape"));
    cmd.args([
        "design",
        "bump",
        "--resolution",
        "32",
        "--out",
        out_s,
        "--quiet",
    ]);
    // SAFETY: between fork and exec only async-signal-safe calls (signal, setrlimit)
    unsafe {
        cmd.pre_exec(|| {
            // no SIG_IGN here: eoshape itself turns SIGXFSZ into a failed write (EFBIG)
            let lim = libc::rlimit {
                rlim_cur: 64 * 1024,
                rlim_max: 64 * 1024,
            };
            if libc::setrlimit(libc::RLIMIT_FSIZE, &raw const lim) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
    let o = cmd.output().expect("run eoshape");
    one_line_error(&o, "File too large");
    assert_eq!(snapshot(&out), before, "the earlier result changed");
    let names = names(&parent);
    assert_eq!(
        names,
        vec!["result".to_string()],
        "left beside the result: {names:?}"
    );
    let _ = std::fs::remove_dir_all(&parent);
}

/// The time model refuses, before anything runs, what would pass `--time-limit`, naming
/// the largest resolution that fits; the memory limit takes sizes with suffixes.
#[test]
fn time_and_memory_limits_refuse_up_front() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let run = |args: &[&str]| {
        let start = std::time::Instant::now();
        let o = Command::new(env!("CARGO_BIN_EXE_eoshape"))
            .args(args)
            .args(["--out", s(&out)])
            .output()
            .unwrap();
        (o, start.elapsed().as_secs_f64())
    };
    // an orthogonal design at D = 96 is minutes of QR (11 min by the model)
    let (o, secs) = run(&[
        "--time-limit",
        "5",
        "design",
        "bump",
        "--resolution",
        "96",
        "--method",
        "orthogonal",
    ]);
    one_line_error(&o, "past the time limit of 5.0 s");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("the largest that fits is resolution"), "{err}");
    assert!(secs < 5.0, "refused after {secs} s");
    assert!(!out.exists());
    // the largest that fits does fit
    let d: usize = err
        .rsplit("resolution ")
        .next()
        .and_then(|t| t.trim().parse().ok())
        .unwrap_or_else(|| panic!("no resolution in {err}"));
    assert!((20..96).contains(&d), "{err}");
    // a sweep whose every run fits (about 0.9 s each) is refused whole, by its total
    let (o, _) = run(&[
        "--time-limit",
        "2",
        "sweep",
        "bump",
        "--resolutions",
        "64",
        "--method",
        "gauge",
        "--lambda",
        "0,1,2,3,4,5",
    ]);
    one_line_error(&o, "the sweep");
    assert!(String::from_utf8_lossy(&o.stderr).contains("past the time limit"));
    assert!(!out.exists());
    // a forward run is modelled by its grid
    let patches = dir.path().join("p.json");
    std::fs::write(
        &patches,
        r#"{"patches": [{"cx": 1.0, "cy": 1.2, "half_width": 0.2, "amplitude": 1.0}]}"#,
    )
    .unwrap();
    let (o, secs) = run(&[
        "--time-limit",
        "1",
        "forward",
        s(&patches),
        "--grid",
        "20000",
    ]);
    one_line_error(&o, "a forward run at grid 20000");
    assert!(String::from_utf8_lossy(&o.stderr).contains("the largest that fits is grid"));
    assert!(secs < 5.0, "refused after {secs} s");
    // sizes with suffixes; a bad one is refused by the parser
    let (o, _) = run(&[
        "--memory-limit",
        "1M",
        "design",
        "bump",
        "--resolution",
        "64",
        "--method",
        "gauge",
    ]);
    one_line_error(&o, "1.0 MB is available");
    let (o, _) = run(&["--memory-limit", "4X", "design", "bump"]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("unknown size suffix"));
    let (o, _) = run(&["--time-limit", "0", "design", "bump"]);
    assert!(!o.status.success());
    // within the limits the run goes ahead and reports its estimate
    let (o, _) = run(&[
        "--time-limit",
        "60",
        "--memory-limit",
        "2G",
        "design",
        "bump",
        "--resolution",
        "16",
        "--method",
        "gauge",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let report = read_json(&out.join("report.json"));
    let est = report["estimate"]["seconds"].as_f64().unwrap();
    assert!(est > 0.0 && est < 60.0, "{est}");
    assert!(report["estimate"]["bytes"].as_f64().unwrap() > 0.0);
}

/// Errors of other libraries stay attached as sources, not flattened into "invalid input".
#[test]
fn errors_carry_their_causes() {
    use std::error::Error as _;
    let dir = tempfile::tempdir().unwrap();
    let png = dir.path().join("x.png");
    std::fs::write(&png, b"\x89PNG\r\n\x1a\nnot really").unwrap();
    let e = eoshape::Target::open(s(&png), eoshape::TargetOptions::default()).unwrap_err();
    assert!(matches!(e, eoshape::Error::Image { .. }), "{e:?}");
    assert!(e.source().is_some(), "{e:?}");
    let json = dir.path().join("p.json");
    let e = eoshape::PatchSet::from_json("{", &json).unwrap_err();
    assert!(matches!(e, eoshape::Error::Parse { .. }), "{e:?}");
    assert!(
        e.source()
            .and_then(|c| c.downcast_ref::<serde_json::Error>())
            .is_some(),
        "{e:?}"
    );
    let toml = dir.path().join("s.toml");
    let e = eoshape::Scene::from_toml("[sheet]\nthickness = \n", &toml).unwrap_err();
    let msg = e.to_string();
    assert!(msg.contains("line 2") && !msg.contains('\n'), "{msg}");
}

/// A zero limit has one feasible answer: the report shows it exactly (issue 31 found
/// violations of 2.6e294 and 7.0e294 over a zero scale).
#[test]
fn zero_limits_give_their_one_feasible_design_exactly() {
    let dir = tempfile::tempdir().unwrap();
    for (flag, all_zero) in [
        ("--neighbour-max", false),
        ("--budget-l1", true),
        ("--budget-l2", true),
    ] {
        let out = dir.path().join(flag.trim_start_matches('-'));
        let o = eoshape(&[
            "--quiet",
            "design",
            "bump",
            "--resolution",
            "8",
            flag,
            "0",
            "--out",
            s(&out),
        ]);
        assert!(
            o.status.success(),
            "{flag}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        let r = read_json(&out.join("report.json"));
        let c = &r["constraints"];
        assert_eq!(c["max_violation"].as_f64(), Some(0.0), "{flag}: {c}");
        let arr = eoshape::read_array(s(&out.join("amplitudes.npy"))).unwrap();
        let first = arr.values[0];
        for v in &arr.values {
            if all_zero {
                assert_eq!(v.abs().to_bits(), 0, "{flag}: {v}");
            } else {
                assert_eq!(v.to_bits(), first.to_bits(), "{flag}: {v} against {first}");
            }
        }
        // a uniform slip deforms nothing
        let e = r["rel_l2_error"].as_f64().unwrap();
        assert!((e - 1.0).abs() < 1e-9, "{flag}: {e}");
    }
}
