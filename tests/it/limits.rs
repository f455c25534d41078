//! Issue 31, sizes and silent answers: every count and header a user can give is checked
//! before it sizes an allocation, every limit is honoured (the environment's too, and the
//! address-space limit), and the unclear messages name the input and the fix.

use std::process::{Command, Output};

use crate::cli::{eoshape, one_line_error, read_json, s};

/// The run failed cleanly: one line with `needle`, exit 1 or 2, no panic, no abort.
fn refused(o: &Output, needle: &str) {
    one_line_error(o, needle);
    assert!(matches!(o.status.code(), Some(1 | 2)), "{:?}", o.status);
}

#[test]
fn counts_past_their_limits_are_refused_before_they_allocate() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let o = s(&out);
    let amps = crate::cli::ones_npy(dir.path());
    for (args, needle) in [
        (
            vec![
                "design",
                "bump",
                "--velocity",
                "4,0",
                "--frame-count",
                "18446744073709551615",
                "--frame-interval",
                "0.1",
            ],
            "at most 1024 frames",
        ),
        (
            vec![
                "design",
                "bump",
                "--velocity",
                "4,0",
                "--frame-count",
                "1000000000",
                "--frame-interval",
                "0.1",
            ],
            "at most 1024 frames",
        ),
        (
            vec!["sweep", "bump", "--resolutions", "2..18446744073709551615"],
            "at most 100000",
        ),
        (
            vec!["sweep", "bump", "--resolutions", "2..1000000000"],
            "at most 100000",
        ),
        (
            vec!["stability", "bump", "--resolutions", "2..1000000000"],
            "at most 100000",
        ),
        (
            vec!["stability", "--resolutions", "300", "--method", "gauge"],
            "request too large",
        ),
        (
            vec![
                "forward",
                "--times",
                "0..1:1e-300",
                "--amplitudes",
                s(&amps),
            ],
            "give a larger step",
        ),
    ] {
        let mut a = args.clone();
        a.extend(["--out", o]);
        let start = std::time::Instant::now();
        refused(&eoshape(&a), needle);
        assert!(start.elapsed().as_secs_f64() < 10.0, "{args:?}");
        assert!(!out.exists(), "{args:?}");
    }
}

#[test]
fn file_headers_declaring_huge_sizes_are_refused_from_the_header() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let file = |kind: u8, w: u32, h: u32, len: u32, tail: usize| {
        let (name, bytes) = crate::fuzz::header_bytes(kind, w, h, len, &vec![0u8; tail]);
        let p = dir.path().join(format!("big-{name}"));
        std::fs::write(&p, bytes).unwrap();
        p
    };
    // NPY v2 declaring a 4 GB header; a 120-byte PGM and a bare PNG header declaring
    // 100000 x 100000
    let npy = file(1, 4, 4, 4_000_000_000, 16);
    let pgm = file(2, 100_000, 100_000, 0, 99);
    let png = file(4, 100_000, 100_000, 0, 0);
    for (file, needle) in [
        (&npy, "NPY header declares"),
        (&pgm, "more than its 120 bytes can hold"),
        (&png, "cannot read image"),
    ] {
        let start = std::time::Instant::now();
        let o = Command::new(env!("CARGO_BIN_EXE_eoshape"))
            .args([
                "--memory-limit",
                "100M",
                "design",
                s(file),
                "--out",
                s(&out),
            ])
            .output()
            .unwrap();
        refused(&o, needle);
        assert!(start.elapsed().as_secs_f64() < 5.0, "{file:?}");
    }
}

#[test]
fn every_forward_path_checks_its_grid() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let amps = crate::cli::ones_npy(dir.path());
    let drive = dir.path().join("d.csv");
    std::fs::write(&drive, "t,a\n0,1\n").unwrap();
    let design = dir.path().join("design");
    crate::cli::design_bump(&design, "4");
    // a report claiming a huge render grid
    let report = design.join("report.json");
    let mut r = read_json(&report);
    r["render_points"] = 100_000.into();
    std::fs::write(&report, serde_json::to_string(&r).unwrap()).unwrap();
    for args in [
        vec![
            "forward",
            "--amplitudes",
            s(&amps),
            "--grid",
            "60000",
            "--modes",
            "10",
        ],
        vec![
            "forward",
            "--amplitudes",
            s(&amps),
            "--grid",
            "60000",
            "--time",
            "0.1",
        ],
        vec!["forward", "--design", s(&design)],
    ] {
        let mut a = vec!["--memory-limit", "2G"];
        a.extend(args.iter().copied());
        a.extend(["--out", s(&out)]);
        refused(&eoshape(&a), "request too large");
        assert!(!out.exists(), "{args:?}");
    }
}

#[test]
fn limits_in_the_environment_are_read_or_refused_never_ignored() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let run = |var: &str, value: &str, d: &str| {
        Command::new(env!("CARGO_BIN_EXE_eoshape"))
            .env(var, value)
            .args(["design", "bump", "--resolution", d, "--out", s(&out)])
            .output()
            .unwrap()
    };
    for bad in ["lots", "-5", "0", "1Q"] {
        refused(
            &run("EOSHAPE_MEMORY_LIMIT", bad, "4"),
            "EOSHAPE_MEMORY_LIMIT",
        );
    }
    refused(
        &run("EOSHAPE_TIME_LIMIT", "soon", "4"),
        "EOSHAPE_TIME_LIMIT",
    );
    // a tiny limit with a suffix is a limit: the run is refused, not run
    refused(
        &run("EOSHAPE_MEMORY_LIMIT", "1K", "64"),
        "request too large",
    );
    // seconds with a suffix are read as seconds
    refused(&run("EOSHAPE_TIME_LIMIT", "5ms", "4"), "EOSHAPE_TIME_LIMIT");
    refused(
        &run("EOSHAPE_TIME_LIMIT", "0.001s", "4096"),
        "past the time limit",
    );
    assert!(!out.exists());
    assert!((eoshape::parse_seconds("2min").unwrap() - 120.0).abs() < 1e-12);
    assert!((eoshape::parse_bytes("1K").unwrap() - 1024.0).abs() < 1e-12);
}

/// `prlimit --as`: the address-space limit is part of the memory available.
#[cfg(target_os = "linux")]
#[test]
fn the_address_space_limit_is_honoured() {
    use std::os::unix::process::CommandExt;
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_eoshape"));
    cmd.args(["design", "bump", "--resolution", "2048", "--out", s(&out)]);
    // SAFETY: only setrlimit between fork and exec
    unsafe {
        cmd.pre_exec(|| {
            let lim = libc::rlimit {
                rlim_cur: 1_500_000_000,
                rlim_max: 1_500_000_000,
            };
            if libc::setrlimit(libc::RLIMIT_AS, &raw const lim) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
    let o = cmd.output().unwrap();
    refused(&o, "request too large");
    assert!(!out.exists());
}

#[test]
fn unclear_inputs_get_a_line_that_names_them() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let o = s(&out);
    // a negative lambda is a value, not a flag
    refused(
        &eoshape(&[
            "sweep",
            "bump",
            "--lambda",
            "-1e-300",
            "--resolutions",
            "4",
            "--out",
            o,
        ]),
        "lambda must be finite and non-negative",
    );
    // --invert without a TARGET would be ignored by a scene design
    let scene = crate::common::repo_path("targets/step-channel.toml");
    refused(
        &eoshape(&["design", "--scene", s(&scene), "--invert", "--out", o]),
        "--invert and --flip-y apply to a TARGET",
    );
    // dead = [[0, 1, 2, 3]] is not a [row, col] pair
    let text = std::fs::read_to_string(&scene)
        .unwrap()
        .replace(
            "\"step-channel.png\"",
            &format!("{:?}", crate::common::repo_path("targets/step-channel.png")),
        )
        .replace("[actuation]", "[actuation]\ndead = [[0, 1, 2, 3]]");
    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, text).unwrap();
    refused(
        &eoshape(&["design", "--scene", s(&bad), "--out", o]),
        "is not a [row, col] pair",
    );
    // a folder whose name holds ".npz:" is a folder, not an archive member
    let odd = dir.path().join("runs.npz:v1");
    let st = eoshape(&[
        "--quiet",
        "design",
        "bump",
        "--resolution",
        "4",
        "--out",
        s(&odd),
    ]);
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    let st = eoshape(&["--quiet", "forward", "--design", s(&odd), "--out", o]);
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
}

/// A grid drive's breakpoints count in the time estimate (issue 31: a 20 000-breakpoint
/// drive ran past `--time-limit 0.001`; its coefficients took 0.4 s of a 0.72 s run here).
#[test]
fn a_long_drive_counts_in_the_time_estimate() {
    use std::fmt::Write as _;
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let drive = dir.path().join("drive.csv");
    let mut text = String::from("t");
    for i in 0..16 {
        let _ = write!(text, ",a{i}");
    }
    text.push('\n');
    for k in 0..20_000 {
        let _ = write!(text, "{}", f64::from(k) * 1e-4);
        for i in 0..16 {
            text.push_str(if (i + k) % 3 == 0 { ",1" } else { ",-0.5" });
        }
        text.push('\n');
    }
    std::fs::write(&drive, text).unwrap();
    let run = |limit: &str| {
        eoshape(&[
            "--time-limit",
            limit,
            "forward",
            "--drive",
            s(&drive),
            "--time",
            "2",
            "--modes",
            "64",
            "--out",
            s(&out),
        ])
    };
    refused(&run("0.1"), "past the time limit");
    assert!(!out.exists());
    let o = run("60");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// `axisym` takes the limits every subcommand takes.
#[test]
fn axisym_honours_the_limits() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    refused(
        &eoshape(&["--memory-limit", "1M", "axisym", "--out", s(&out)]),
        "request too large",
    );
    refused(
        &eoshape(&[
            "--time-limit",
            "0.001",
            "axisym",
            "--time",
            "1",
            "--out",
            s(&out),
        ]),
        "past the time limit",
    );
    assert!(!out.exists());
    let o = eoshape(&["--time-limit", "5", "axisym", "--out", s(&out)]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}
