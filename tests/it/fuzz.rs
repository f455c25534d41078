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
