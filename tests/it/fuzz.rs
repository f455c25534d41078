//! Seeded fuzzing of the command line: argument vectors, PATCHES.json, scene TOML and image
//! bytes. Every run must end within its budget, without a panic or a signal, with one
//! error line whenever it fails, and with its output folder complete or absent (and no
//! staging folder left beside it).
//!
//! `EOSHAPE_FUZZ_CASES` sets the cases per input class (default 150; `scripts/test` runs
//! 1000, a long run e.g. `EOSHAPE_FUZZ_CASES=20000 scripts/test`).

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use proptest::prelude::*;
use proptest::test_runner::{Config, RngAlgorithm, TestRng, TestRunner};

use crate::common::repo_path;

/// Wall-clock budget of one fuzzed run.
const BUDGET: Duration = Duration::from_secs(60);

fn cases() -> u32 {
    std::env::var("EOSHAPE_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(150)
}

fn runner(seed: u8) -> TestRunner {
    let config = Config {
        cases: cases(),
        failure_persistence: None,
        max_shrink_iters: 16,
        ..Config::default()
    };
    TestRunner::new_with_rng(
        config,
        TestRng::from_seed(RngAlgorithm::ChaCha, &[seed; 32]),
    )
}

/// Runs the CLI with `args` (`OUT` replaced by a fresh folder) and checks the contract.
fn check_run(args: &[String]) -> Result<(), TestCaseError> {
    let dir = tempfile::tempdir().map_err(|e| TestCaseError::fail(e.to_string()))?;
    let out = dir.path().join("out");
    let args: Vec<String> = args
        .iter()
        .map(|a| a.replace("OUT", &out.display().to_string()))
        .collect();
    let mut child = Command::new(env!("CARGO_BIN_EXE_eoshape"))
        .args(&args)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| TestCaseError::fail(e.to_string()))?;
    let start = Instant::now();
    let status = loop {
        if let Some(s) = child
            .try_wait()
            .map_err(|e| TestCaseError::fail(e.to_string()))?
        {
            break s;
        }
        if start.elapsed() > BUDGET {
            let _ = child.kill();
            let _ = child.wait();
            return Err(TestCaseError::fail(format!(
                "ran past {BUDGET:?}: eoshape {}",
                args.join(" ")
            )));
        }
        std::thread::sleep(Duration::from_millis(2));
    };
    let mut err = String::new();
    if let Some(mut e) = child.stderr.take() {
        let _ = e.read_to_string(&mut err);
    }
    let cmd = args.join(" ");
    prop_assert!(
        status.code().is_some(),
        "killed by a signal: eoshape {cmd}\n{err}"
    );
    prop_assert!(status.code() != Some(101), "panicked: eoshape {cmd}\n{err}");
    let leftovers: Vec<String> = std::fs::read_dir(dir.path())
        .map(|r| {
            r.filter_map(std::result::Result::ok)
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .filter(|n| n != "out")
                .collect()
        })
        .unwrap_or_default();
    prop_assert!(
        leftovers.is_empty(),
        "left {leftovers:?} beside the folder: eoshape {cmd}"
    );
    if status.success() {
        // a successful run that writes a folder writes a whole one
        if out.exists() {
            let files: Vec<String> = std::fs::read_dir(&out)
                .map_err(|e| TestCaseError::fail(e.to_string()))?
                .filter_map(std::result::Result::ok)
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .collect();
            let complete = files.iter().any(|f| {
                matches!(
                    f.as_str(),
                    "report.json" | "sweep.csv" | "sweep-part.json" | "stability.csv"
                )
            });
            prop_assert!(complete, "incomplete folder {files:?}: eoshape {cmd}");
            prop_assert!(
                !files.iter().any(|f| f.starts_with('.')),
                "temporary files {files:?}: eoshape {cmd}"
            );
        }
    } else {
        let lines: Vec<&str> = err.trim().lines().collect();
        prop_assert!(!lines.is_empty(), "failed without a message: eoshape {cmd}");
        prop_assert_eq!(
            lines.iter().filter(|l| !l.starts_with("warning:")).count(),
            1,
            "not one error line: eoshape {}\n{}",
            cmd,
            err
        );
        prop_assert!(
            !out.exists(),
            "a failed run wrote {}: eoshape {cmd}",
            out.display()
        );
    }
    Ok(())
}

/// Numbers a hostile user types.
fn number() -> impl Strategy<Value = String> {
    prop_oneof![
        Just("0".to_string()),
        Just("-1".to_string()),
        Just("1e308".to_string()),
        Just("-1e308".to_string()),
        Just("5e-324".to_string()),
        Just("NaN".to_string()),
        Just("inf".to_string()),
        Just("-inf".to_string()),
        Just("18446744073709551615".to_string()),
        Just("x".to_string()),
        Just(String::new()),
        (-3.0f64..3.0).prop_map(|v| format!("{v}")),
        (0.0f64..1.0).prop_map(|v| format!("{:e}", v * 1e-3)),
        (1u32..12).prop_map(|v| v.to_string()),
    ]
}

/// Sizes: small valid ones and ones far beyond the machine.
fn size() -> impl Strategy<Value = String> {
    prop_oneof![
        (0u32..10).prop_map(|v| v.to_string()),
        Just("17".to_string()),
        Just("100000".to_string()),
        Just("18446744073709551615".to_string()),
        Just("-3".to_string()),
        Just("2.5".to_string()),
    ]
}

fn flag() -> impl Strategy<Value = Vec<String>> {
    let with = |name: &'static str, v: BoxedStrategy<String>| {
        v.prop_map(move |x| vec![name.to_string(), x])
    };
    prop_oneof![
        with("--lambda", number().boxed()),
        with("--time", number().boxed()),
        with(
            "--modes",
            prop_oneof![size(), Just("auto".to_string())].boxed()
        ),
        with("--tolerance", number().boxed()),
        with(
            "--method",
            prop_oneof![
                Just("spectral".to_string()),
                Just("tikhonov".to_string()),
                Just("gauge".to_string()),
                Just("eig-threshold".to_string()),
                Just("bogus".to_string()),
            ]
            .boxed()
        ),
        with("--ridge", number().boxed()),
        with("--amplitude-max", number().boxed()),
        with("--amplitude-min", number().boxed()),
        with("--neighbour-max", number().boxed()),
        with("--budget-l1", number().boxed()),
        with("--budget-l2", number().boxed()),
        with(
            "--stuck",
            (0u32..6, 0u32..6, number())
                .prop_map(|(r, c, v)| format!("{r},{c},{v}"))
                .boxed()
        ),
        with(
            "--tie",
            (0u32..6, 0u32..6, 0u32..6)
                .prop_map(|(a, b, c)| format!("{a},{b}:{c},{a}"))
                .boxed()
        ),
        with("--grid", size().boxed()),
        with("--max-error", number().boxed()),
        with("--alpha", number().boxed()),
        with("--beta", number().boxed()),
        with("--vr", number().boxed()),
        with("--radius", number().boxed()),
        with("--nu", number().boxed()),
        with("--shard", "[0-6]/[0-5]".boxed()),
        with("--frame-interval", number().boxed()),
        with("--frame-count", size().boxed()),
        with(
            "--velocity",
            (number(), number())
                .prop_map(|(a, b)| format!("{a},{b}"))
                .boxed()
        ),
        Just(vec!["--invert".to_string()]),
        Just(vec!["--flip-y".to_string()]),
        Just(vec!["--periodic".to_string()]),
        Just(vec!["--json".to_string()]),
        Just(vec!["--full-qp".to_string()]),
    ]
}

fn target() -> impl Strategy<Value = String> {
    prop_oneof![
        Just("bump".to_string()),
        Just(repo_path("targets/thin-lines.png").display().to_string()),
        Just(repo_path("targets/step-channel.png").display().to_string()),
        Just("/nonexistent.png".to_string()),
        Just(repo_path("targets/step-channel.toml").display().to_string()),
    ]
}

fn command() -> impl Strategy<Value = Vec<String>> {
    let design =
        (target(), 0u32..9, prop::collection::vec(flag(), 0..5)).prop_map(|(t, d, flags)| {
            let mut v = vec!["design".into(), t, "--resolution".into(), d.to_string()];
            v.extend(flags.into_iter().flatten());
            v
        });
    // resolutions up to 19: a dense method's sweep to D = 52 is minutes of honest work
    // (the D^4 Gram matrix and its eigendecomposition per row), not a hang
    let sweep = (
        target(),
        "[0-9]\\.\\.(1[0-9]|[0-9])(:[0-3])?",
        prop::collection::vec(flag(), 0..3),
    )
        .prop_map(|(t, r, flags)| {
            let mut v = vec!["sweep".into(), t, "--resolutions".into(), r];
            v.extend(flags.into_iter().flatten());
            v
        });
    let forward = (prop::collection::vec(flag(), 0..4), 2u32..40).prop_map(|(flags, g)| {
        let mut v = vec![
            "forward".into(),
            repo_path("tests/data/fig3-two-squares.json")
                .display()
                .to_string(),
            "--grid".into(),
            g.to_string(),
        ];
        v.extend(flags.into_iter().flatten());
        v
    });
    let axisym = prop::collection::vec(flag(), 0..4).prop_map(|flags| {
        let mut v = vec!["axisym".to_string()];
        v.extend(flags.into_iter().flatten());
        v
    });
    let scene = (0u32..9, prop::collection::vec(flag(), 0..3)).prop_map(|(d, flags)| {
        let mut v = vec![
            "design".into(),
            "--scene".into(),
            repo_path("targets/step-channel.toml").display().to_string(),
            "--resolution".into(),
            d.to_string(),
        ];
        v.extend(flags.into_iter().flatten());
        v
    });
    prop_oneof![4 => design, 1 => sweep, 2 => forward, 1 => axisym, 2 => scene].prop_map(|mut v| {
        v.extend(["--out".to_string(), "OUT".to_string()]);
        v
    })
}

fn report(name: &str, ran: u32) {
    eprintln!("fuzz {name}: {ran} cases, 0 failures");
}

#[test]
fn fuzz_command_lines() {
    let mut r = runner(1);
    r.run(&command(), |args| check_run(&args))
        .unwrap_or_else(|e| panic!("{e}"));
    report("command lines", cases());
}

fn write_in(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap_or_else(|e| panic!("{e}"));
    p
}

fn json_number() -> impl Strategy<Value = String> {
    prop_oneof![
        (0.0f64..3.2).prop_map(|v| format!("{v}")),
        Just("-1".to_string()),
        Just("1e308".to_string()),
        Just("1.7e308".to_string()),
        Just("0".to_string()),
        Just("\"a\"".to_string()),
        Just("null".to_string()),
        Just("1e-320".to_string()),
    ]
}

#[test]
fn fuzz_patch_files() {
    let patch = (
        json_number(),
        json_number(),
        json_number(),
        json_number(),
        prop_oneof![
            Just(String::new()),
            (json_number(), json_number()).prop_map(|(a, b)| format!(
                r#", "drive": {{"times": [0, {a}], "values": [1, {b}]}}"#
            )),
            (json_number(), json_number())
                .prop_map(|(a, b)| format!(r#", "sine": {{"amplitude": {a}, "omega": {b}}}"#)),
        ],
    )
        .prop_map(|(cx, cy, h, a, extra)| {
            format!(r#"{{"cx": {cx}, "cy": {cy}, "half_width": {h}, "amplitude": {a}{extra}}}"#)
        });
    let file = (
        prop::collection::vec(patch, 0..4),
        prop_oneof![Just(None), "[ -~]{0,12}".prop_map(Some)],
    )
        .prop_map(|(ps, junk)| {
            let body = format!(r#"{{"patches": [{}]}}"#, ps.join(", "));
            match junk {
                None => body,
                Some(j) => format!("{}{j}", &body[..body.len() / 2]),
            }
        });
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let mut r = runner(2);
    r.run(
        &(file, prop::option::of("[0-9.,:]{1,12}")),
        |(text, times)| {
            let p = write_in(dir.path(), "patches.json", text.as_bytes());
            let mut args = vec![
                "forward".to_string(),
                p.display().to_string(),
                "--grid".into(),
                "33".into(),
            ];
            if let Some(t) = times {
                args.extend(["--times".to_string(), t]);
            }
            args.extend(["--out".to_string(), "OUT".to_string()]);
            check_run(&args)
        },
    )
    .unwrap_or_else(|e| panic!("{e}"));
    report("PATCHES.json", cases());
}

#[test]
fn fuzz_scene_files() {
    let shipped = std::fs::read_to_string(repo_path("targets/step-channel.toml"))
        .unwrap_or_else(|e| panic!("{e}"));
    let lines: Vec<String> = shipped.lines().map(str::to_string).collect();
    let n = lines.len();
    let image = repo_path("targets/step-channel.png").display().to_string();
    let edit = prop_oneof![
        (0..n, json_number()).prop_map(|(i, v)| (i, 0u8, v)),
        (0..n).prop_map(|i| (i, 1u8, String::new())),
        (0..n, "[a-z_]{1,10} = [0-9a-z\"\\[\\], .-]{0,12}").prop_map(|(i, v)| (i, 2u8, v)),
    ];
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let mut r = runner(3);
    r.run(&prop::collection::vec(edit, 1..4), |edits| {
        let mut l = lines.clone();
        for (i, kind, v) in &edits {
            match kind {
                0 => {
                    if let Some((key, _)) = l[*i].split_once('=') {
                        l[*i] = format!("{key}= {v}");
                    }
                }
                1 => l[*i] = String::new(),
                _ => l[*i] = v.clone(),
            }
        }
        let text = l
            .join("\n")
            .replace("\"step-channel.png\"", &format!("\"{image}\""))
            .replace("resolution = 28", "resolution = 8");
        let p = write_in(dir.path(), "scene.toml", text.as_bytes());
        check_run(&[
            "design".into(),
            "--scene".into(),
            p.display().to_string(),
            "--out".into(),
            "OUT".into(),
        ])
    })
    .unwrap_or_else(|e| panic!("{e}"));
    report("scene TOML", cases());
}

#[test]
fn fuzz_image_bytes() {
    let png = std::fs::read(repo_path("targets/thin-lines.png")).unwrap_or_else(|e| panic!("{e}"));
    let mutation = prop_oneof![
        // flipped bytes
        prop::collection::vec((0..png.len(), any::<u8>()), 1..6).prop_map(|m| (0u8, m, 0usize)),
        // truncated
        (0..png.len()).prop_map(|k| (1u8, vec![], k)),
        // random bytes
        prop::collection::vec((0..64usize, any::<u8>()), 0..64).prop_map(|m| (2u8, m, 0usize)),
    ];
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let mut r = runner(4);
    r.run(&mutation, |(kind, edits, cut)| {
        let bytes = match kind {
            0 => {
                let mut b = png.clone();
                for (i, v) in edits {
                    b[i] = v;
                }
                b
            }
            1 => png[..cut].to_vec(),
            _ => edits.iter().map(|(_, v)| *v).collect(),
        };
        let p = write_in(dir.path(), "target.png", &bytes);
        check_run(&[
            "design".into(),
            p.display().to_string(),
            "--resolution".into(),
            "4".into(),
            "--out".into(),
            "OUT".into(),
        ])
    })
    .unwrap_or_else(|e| panic!("{e}"));
    report("image bytes", cases());
}

/// The bytes of a file header that declares `w` x `h` (or a header of `len` bytes): NPY v1,
/// v2 and v3, PGM (binary and text), PNG (a valid IHDR chunk, no data) and TIFF (the
/// width and length tags, no strips), each followed by `tail` bytes.
pub(crate) fn header_bytes(kind: u8, w: u32, h: u32, len: u32, tail: &[u8]) -> (String, Vec<u8>) {
    let mut b = Vec::new();
    let name = match kind % 6 {
        0 | 1 => {
            let version = if kind % 6 == 0 {
                1u8
            } else {
                2 + (len % 2) as u8
            };
            b.extend(b"\x93NUMPY");
            b.extend([version, 0]);
            let dict = format!("{{'descr': '<f8', 'fortran_order': False, 'shape': ({w}, {h}), }}");
            if version == 1 {
                b.extend(((len % 65_536) as u16).to_le_bytes());
            } else {
                b.extend(len.to_le_bytes());
            }
            b.extend(dict.as_bytes());
            "h.npy"
        }
        2 => {
            b.extend(format!("P5\n{w} {h}\n255\n").as_bytes());
            "h.pgm"
        }
        3 => {
            b.extend(format!("P2\n{w} {h}\n255\n").as_bytes());
            "h.pgm"
        }
        4 => {
            let mut ihdr = b"IHDR".to_vec();
            ihdr.extend(w.max(1).to_be_bytes());
            ihdr.extend(h.max(1).to_be_bytes());
            ihdr.extend([8, 0, 0, 0, 0]);
            b.extend(b"\x89PNG\r\n\x1a\n");
            b.extend(13u32.to_be_bytes());
            b.extend(&ihdr);
            let mut c = 0xffff_ffffu32;
            for &x in &ihdr {
                c ^= u32::from(x);
                for _ in 0..8 {
                    c = if c & 1 == 1 {
                        0xedb8_8320 ^ (c >> 1)
                    } else {
                        c >> 1
                    };
                }
            }
            b.extend((!c).to_be_bytes());
            "h.png"
        }
        _ => {
            // little-endian TIFF, one IFD: width, length, 8 bits, one sample
            b.extend(b"II*\0");
            b.extend(8u32.to_le_bytes());
            let tags: [(u16, u16, u32); 4] = [(256, 4, w), (257, 4, h), (258, 3, 8), (277, 3, 1)];
            b.extend((tags.len() as u16).to_le_bytes());
            for (tag, kind, value) in tags {
                b.extend(tag.to_le_bytes());
                b.extend(kind.to_le_bytes());
                b.extend(1u32.to_le_bytes());
                b.extend(value.to_le_bytes());
            }
            b.extend(0u32.to_le_bytes());
            "h.tif"
        }
    };
    b.extend(tail);
    (name.to_string(), b)
}

/// Headers declaring any size (up to 4 G x 4 G pixels, headers of up to 4 GB) in files of a
/// few hundred bytes: each refused (or read, when it is what it says) within the budget,
/// under a 2 GB address-space limit, so an allocation sized by the header alone would end
/// the run by a signal and fail the case.
#[cfg(target_os = "linux")]
#[test]
fn fuzz_file_headers() {
    use std::os::unix::process::CommandExt;
    let cases = (cases() / 2).max(1);
    let strategy = (
        any::<u8>(),
        prop_oneof![1u32..64, any::<u32>()],
        prop_oneof![1u32..64, any::<u32>()],
        prop_oneof![0u32..256, any::<u32>()],
        prop::collection::vec(any::<u8>(), 0..256),
    );
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let mut r = TestRunner::new_with_rng(
        Config {
            cases,
            failure_persistence: None,
            max_shrink_iters: 16,
            ..Config::default()
        },
        TestRng::from_seed(RngAlgorithm::ChaCha, &[7; 32]),
    );
    r.run(&strategy, |(kind, w, h, len, tail)| {
        let (name, bytes) = header_bytes(kind, w, h, len, &tail);
        let p = write_in(dir.path(), &name, &bytes);
        let out = dir.path().join("out");
        let _ = std::fs::remove_dir_all(&out);
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_eoshape"));
        cmd.args(["design", &p.display().to_string(), "--resolution", "4"])
            .args(["--out", &out.display().to_string()])
            .stdout(Stdio::null())
            .stderr(Stdio::piped());
        // SAFETY: only setrlimit between fork and exec
        unsafe {
            cmd.pre_exec(|| {
                let lim = libc::rlimit {
                    rlim_cur: 2 << 30,
                    rlim_max: 2 << 30,
                };
                if libc::setrlimit(libc::RLIMIT_AS, &raw const lim) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                Ok(())
            });
        }
        let start = Instant::now();
        let o = cmd
            .output()
            .map_err(|e| TestCaseError::fail(e.to_string()))?;
        let err = String::from_utf8_lossy(&o.stderr);
        prop_assert!(
            o.status.code().is_some(),
            "killed by a signal: {name} {w} x {h}, header {len}\n{err}"
        );
        prop_assert!(
            o.status.code() != Some(101),
            "panicked: {name} {w} x {h}\n{err}"
        );
        prop_assert!(
            start.elapsed() < Duration::from_secs(20),
            "{name} {w} x {h}: too slow"
        );
        if !o.status.success() {
            prop_assert_eq!(err.trim().lines().count(), 1, "{}", err);
            prop_assert!(!out.exists());
        }
        Ok(())
    })
    .unwrap_or_else(|e| panic!("{e}"));
    report("file headers", cases);
}

/// What an `--out` folder may hold before a run: nothing, an empty folder, an earlier
/// result, and that result with a file of the user's added (a plain, hidden or nested one),
/// one of its files edited or removed, or its mode changed. A run replaces only what
/// eoshape provably wrote: with anything of the user's there it fails in one line and the
/// folder is byte for byte as it was; otherwise it succeeds, keeps the folder's mode, and
/// leaves nothing beside it.
#[cfg(unix)]
#[test]
fn fuzz_folder_states() {
    use std::os::unix::fs::PermissionsExt;
    let cases = (cases() / 4).max(1);
    let strategy = (
        0u8..3,
        prop::collection::vec((0u8..5, "[a-z.]{1,8}", any::<u8>()), 0..3),
        prop_oneof![Just(0o755u32), Just(0o700), Just(0o750)],
    );
    let bin = env!("CARGO_BIN_EXE_eoshape");
    let mut r = TestRunner::new_with_rng(
        Config {
            cases,
            failure_persistence: None,
            max_shrink_iters: 8,
            ..Config::default()
        },
        TestRng::from_seed(RngAlgorithm::ChaCha, &[9; 32]),
    );
    r.run(&strategy, |(start, edits, mode)| {
        let dir = tempfile::tempdir().map_err(|e| TestCaseError::fail(e.to_string()))?;
        let out = dir.path().join("out");
        let design = |d: &str| {
            Command::new(bin)
                .args(["--quiet", "design", "bump", "--resolution", d])
                .args(["--out", &out.display().to_string()])
                .output()
                .map_err(|e| TestCaseError::fail(e.to_string()))
        };
        match start {
            0 => {}
            1 => std::fs::create_dir(&out).map_err(|e| TestCaseError::fail(e.to_string()))?,
            _ => {
                prop_assert!(design("4")?.status.success());
            }
        }
        let mut foreign = false;
        if out.exists() {
            for (kind, name, byte) in &edits {
                let name = name.trim_matches('.');
                let name = if name.is_empty() { "x" } else { name };
                match kind {
                    // a file of the user's, plain or hidden
                    0 | 1 => {
                        let n = if *kind == 1 {
                            format!(".{name}")
                        } else {
                            name.to_string()
                        };
                        if n != eoshape::MANIFEST && std::fs::write(out.join(&n), [*byte]).is_ok() {
                            foreign = true;
                        }
                    }
                    // a sub-folder with a file in it
                    2 => {
                        let sub = out.join(format!("{name}.d"));
                        if std::fs::create_dir_all(&sub).is_ok()
                            && std::fs::write(sub.join("keep"), [*byte]).is_ok()
                        {
                            foreign = true;
                        }
                    }
                    // an eoshape file edited, or removed
                    3 | 4 if start == 2 => {
                        let f = out.join("electrodes.csv");
                        if f.exists() {
                            if *kind == 3 {
                                let mut b = std::fs::read(&f).unwrap_or_default();
                                b.push(*byte);
                                let _ = std::fs::write(&f, b);
                                foreign = true;
                            } else {
                                let _ = std::fs::remove_file(&f);
                            }
                        }
                    }
                    _ => {}
                }
            }
            let _ = std::fs::set_permissions(&out, std::fs::Permissions::from_mode(mode));
        }
        let before = snapshot_tree(&out);
        let o = design("5")?;
        let err = String::from_utf8_lossy(&o.stderr);
        if foreign {
            prop_assert!(
                !o.status.success(),
                "replaced a folder holding the user's files"
            );
            prop_assert_eq!(err.trim().lines().count(), 1, "{}", err);
            prop_assert!(snapshot_tree(&out) == before, "the user's folder changed");
        } else {
            prop_assert!(o.status.success(), "{}", err);
            prop_assert!(out.join(eoshape::MANIFEST).exists());
            if start > 0 {
                let m = std::fs::metadata(&out)
                    .map_err(|e| TestCaseError::fail(e.to_string()))?
                    .permissions()
                    .mode()
                    & 0o777;
                prop_assert_eq!(m, mode, "the folder's mode changed");
            }
        }
        let beside: Vec<String> = std::fs::read_dir(dir.path())
            .map_err(|e| TestCaseError::fail(e.to_string()))?
            .filter_map(std::result::Result::ok)
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .filter(|n| n != "out")
            .collect();
        prop_assert!(beside.is_empty(), "left beside: {:?}", beside);
        Ok(())
    })
    .unwrap_or_else(|e| panic!("{e}"));
    report("folder states", cases);
}

/// Every file below `dir` (relative path, bytes), sorted; empty when there is no folder.
fn snapshot_tree(dir: &Path) -> Vec<(String, Vec<u8>)> {
    fn walk(root: &Path, dir: &Path, out: &mut Vec<(String, Vec<u8>)>) {
        let Ok(entries) = std::fs::read_dir(dir) else {
            return;
        };
        for e in entries.flatten() {
            let p = e.path();
            if p.is_dir() {
                walk(root, &p, out);
            } else {
                let rel = p
                    .strip_prefix(root)
                    .map_or_else(|_| p.clone(), Path::to_path_buf);
                out.push((
                    rel.display().to_string(),
                    std::fs::read(&p).unwrap_or_default(),
                ));
            }
        }
    }
    let mut v = Vec::new();
    walk(dir, dir, &mut v);
    v.sort();
    v
}
