//! Issue 31, sizes and silent answers: every count and header a user can give is checked
//! before it sizes an allocation, every limit is honoured (the environment's too, and the
//! address-space limit), and the unclear messages name the input and the fix.

use std::path::Path;
use std::process::{Command, Output};

use crate::cli::{eoshape, one_line_error, read_json};

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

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
    let amps = dir.path().join("a.npy");
    std::fs::write(
        &amps,
        eoshape::Array2::new(4, 4, vec![1.0; 16])
            .unwrap()
            .npy()
            .unwrap(),
    )
    .unwrap();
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
            vec!["stability", "--resolutions", "300", "--methods", "gauge"],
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
    // NPY v2 declaring a 4 GB header, in 28 bytes
    let npy = dir.path().join("v2.npy");
    let mut b = b"\x93NUMPY\x02\x00".to_vec();
    b.extend(4_000_000_000u32.to_le_bytes());
    b.extend([0u8; 16]);
    std::fs::write(&npy, &b).unwrap();
    // a 120-byte PGM declaring 100000 x 100000
    let pgm = dir.path().join("big.pgm");
    let mut b = b"P5\n100000 100000\n255\n".to_vec();
    b.resize(120, 0);
    std::fs::write(&pgm, &b).unwrap();
    // a PNG of a header and nothing else, declaring 100000 x 100000
    let png = dir.path().join("big.png");
    let mut p = b"\x89PNG\r\n\x1a\n".to_vec();
    let mut ihdr = b"IHDR".to_vec();
    ihdr.extend(100_000u32.to_be_bytes());
    ihdr.extend(100_000u32.to_be_bytes());
    ihdr.extend([8, 0, 0, 0, 0]);
    p.extend(13u32.to_be_bytes());
    p.extend(&ihdr);
    p.extend(crc32(&ihdr).to_be_bytes());
    std::fs::write(&png, &p).unwrap();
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

/// CRC-32 (IEEE) of a PNG chunk's type and data.
fn crc32(bytes: &[u8]) -> u32 {
    let mut c = 0xffff_ffffu32;
    for &b in bytes {
        c ^= u32::from(b);
        for _ in 0..8 {
            c = if c & 1 == 1 {
                0xedb8_8320 ^ (c >> 1)
            } else {
                c >> 1
            };
        }
    }
    !c
}

#[test]
fn every_forward_path_checks_its_grid() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let amps = dir.path().join("a.npy");
    std::fs::write(
        &amps,
        eoshape::Array2::new(4, 4, vec![1.0; 16])
            .unwrap()
            .npy()
            .unwrap(),
    )
    .unwrap();
    let drive = dir.path().join("d.csv");
    std::fs::write(&drive, "t,a\n0,1\n").unwrap();
    let design = dir.path().join("design");
    let o = eoshape(&[
        "--quiet",
        "design",
        "bump",
        "--resolution",
        "4",
        "--out",
        s(&design),
    ]);
    assert!(o.status.success());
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
