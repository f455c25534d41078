//! The `eoshape` binary: outputs, layouts and error paths.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::atomic::{AtomicUsize, Ordering};

use crate::common::repo_path;

pub(crate) fn scratch(name: &str) -> PathBuf {
    static N: AtomicUsize = AtomicUsize::new(0);
    let dir = std::env::temp_dir().join(format!(
        "eoshape-cli-{}-{}-{name}",
        std::process::id(),
        N.fetch_add(1, Ordering::SeqCst)
    ));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

pub(crate) fn eoshape(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_eoshape"))
        .args(args)
        .output()
        .expect("run eoshape")
}

/// `o` failed with one line on stderr that contains `needle`.
pub(crate) fn one_line_error(o: &Output, needle: &str) {
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "expected a failure: {err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(err.contains(needle), "wanted {needle:?}: {err}");
}

/// A path as the `&str` a command line takes.
pub(crate) fn s(p: &Path) -> &str {
    p.to_str().expect("a UTF-8 path")
}

/// The names in `dir`, sorted.
pub(crate) fn names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .expect("read dir")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

/// `dir/a.npy`: a 4 x 4 array of ones (amplitudes for a forward run).
pub(crate) fn ones_npy(dir: &Path) -> PathBuf {
    let amps = dir.join("a.npy");
    let bytes = eoshape::Array2::new(4, 4, vec![1.0; 16])
        .and_then(|a| a.npy())
        .expect("npy");
    std::fs::write(&amps, bytes).expect("write a.npy");
    amps
}

/// A `design bump` at resolution `d` into `out`, which must succeed.
pub(crate) fn design_bump(out: &Path, d: &str) {
    let o = eoshape(&[
        "--quiet",
        "design",
        "bump",
        "--resolution",
        d,
        "--out",
        s(out),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

pub(crate) fn read_json(p: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(p).expect("read")).expect("json")
}

#[test]
fn design_writes_amplitudes_report_and_map() {
    let out = scratch("design");
    let o = eoshape(&[
        "design",
        "bump",
        "--resolution",
        "4",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let csv = std::fs::read_to_string(out.join("amplitudes.csv")).expect("csv");
    let rows: Vec<Vec<f64>> = csv
        .lines()
        .map(|l| l.split(',').map(|v| v.parse().expect("number")).collect())
        .collect();
    assert_eq!(rows.len(), 4);
    assert!(rows.iter().all(|r| r.len() == 4));
    let r = read_json(&out.join("report.json"));
    for key in [
        "resolution",
        "modes",
        "lambda",
        "time",
        "method",
        "rel_l2_error",
        "deformation_max",
        "deformation_min",
        "amplitude_min",
        "eoshape_version",
        "command",
        "inputs",
        "amplitude_max",
        "rank",
    ] {
        assert!(r.get(key).is_some(), "report lacks {key}");
    }
    for key in ["target", "gram", "solve", "evaluate", "total"] {
        assert!(r["timings_ms"].get(key).is_some(), "timings lack {key}");
    }
    assert_eq!(r["resolution"], 4);
    assert!(r["time"].is_null());
    assert_eq!(r["method"], "spectral");
    assert_eq!(r["rank"], 12);
    let amin = rows.iter().flatten().fold(f64::INFINITY, |a, &b| a.min(b));
    assert!((amin - r["amplitude_min"].as_f64().unwrap()).abs() <= 1e-12 * amin.abs());
    for f in ["deformation.png", "cross-sections.png", "amplitudes.png"] {
        let png = image::open(out.join(f)).expect("png");
        let mut colours: Vec<[u8; 3]> = png.to_rgb8().pixels().map(|p| p.0).collect();
        colours.sort_unstable();
        colours.dedup();
        assert!(colours.len() > 8, "{f} looks blank");
    }
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn amplitudes_csv_is_laid_out_like_the_image() {
    // first line = top row (largest y), first column = smallest x
    let target = repo_path("targets/step-channel.png");
    let out = scratch("layout");
    let o = eoshape(&[
        "design",
        target.to_str().unwrap(),
        "--resolution",
        "6",
        "--modes",
        "40",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let t = eoshape::Target::from_image_path(&target, false).expect("target");
    let s = eoshape::DesignSettings::default()
        .grid(eoshape::PatchGrid::square(6))
        .modes(eoshape::Modes::Fixed(40));
    let d = eoshape::design(&t, &s).expect("design");
    let csv = std::fs::read_to_string(out.join("amplitudes.csv")).expect("csv");
    let first: Vec<f64> = csv
        .lines()
        .next()
        .unwrap()
        .split(',')
        .map(|v| v.parse().unwrap())
        .collect();
    for (p, v) in first.iter().enumerate() {
        let want = d.amplitude(p, 5);
        assert!(
            (v - want).abs() <= 1e-12 * want.abs().max(1.0),
            "column {p}"
        );
    }
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn forward_writes_extremes_and_both_maps() {
    let out = scratch("forward");
    let patches = repo_path("tests/data/fig3-two-squares.json");
    let o = eoshape(&[
        "forward",
        patches.to_str().unwrap(),
        "--lambda",
        "0.001",
        "--grid",
        "129",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let r = read_json(&out.join("report.json"));
    let d_max = r["deformation_max"].as_f64().unwrap();
    assert!((d_max - 3.66e-2).abs() < 1e-3, "{d_max}");
    for key in ["deformation_min", "pressure_max", "pressure_min"] {
        assert!(r[key].as_f64().is_some(), "{key}");
    }
    for f in ["deformation.png", "pressure.png"] {
        assert!(image::open(out.join(f)).is_ok(), "{f}");
    }
    let _ = std::fs::remove_dir_all(&out);
}

/// Runs a command that must fail: non-zero exit, one line on stderr, nothing in `out`.
fn must_fail(args: &[&str], out: &Path, expect: &str) {
    let o = eoshape(args);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{args:?} succeeded");
    assert_eq!(stderr.trim_end().lines().count(), 1, "{args:?}: {stderr}");
    assert!(stderr.to_lowercase().contains(expect), "{args:?}: {stderr}");
    let left = std::fs::read_dir(out).map_or(0, std::iter::Iterator::count);
    assert_eq!(left, 0, "{args:?} left files in {}", out.display());
}

#[test]
fn bad_input_is_one_clear_line_and_leaves_nothing() {
    let dir = scratch("bad");
    std::fs::create_dir_all(&dir).unwrap();
    let corrupt = dir.join("corrupt.png");
    std::fs::write(&corrupt, b"\x89PNG\r\n\x1a\nthis is not a png").unwrap();
    let bad_json = dir.join("bad.json");
    std::fs::write(&bad_json, "{\"patches\": [ {\"cx\": 1.0, ").unwrap();
    let outside = dir.join("outside.json");
    std::fs::write(
        &outside,
        r#"{"patches": [{"cx": 3.1, "cy": 1.0, "half_width": 0.2, "amplitude": 1.0}]}"#,
    )
    .unwrap();
    let out = dir.join("out");
    let o = out.to_str().unwrap();
    let fig3 = repo_path("tests/data/fig3-two-squares.json");
    let f3 = fig3.to_str().unwrap();
    must_fail(
        &[
            "design",
            dir.join("missing.png").to_str().unwrap(),
            "--out",
            o,
        ],
        &out,
        "cannot read image",
    );
    must_fail(
        &["design", corrupt.to_str().unwrap(), "--out", o],
        &out,
        "cannot read image",
    );
    must_fail(
        &["design", "bump", "--full-qp", "--out", o],
        &out,
        "--scene",
    );
    must_fail(
        &["design", "bump", "--resolution", "0", "--out", o],
        &out,
        "resolution",
    );
    must_fail(
        &[
            "design",
            "bump",
            "--resolution",
            "8",
            "--modes",
            "5",
            "--out",
            o,
        ],
        &out,
        "modes",
    );
    must_fail(
        &["design", "bump", "--modes", "many", "--out", o],
        &out,
        "modes",
    );
    must_fail(
        &["design", "bump", "--lambda", "-1", "--out", o],
        &out,
        "lambda",
    );
    must_fail(
        &["design", "bump", "--time", "-0.5", "--out", o],
        &out,
        "time",
    );
    must_fail(
        &["design", "bump", "--method", "magic", "--out", o],
        &out,
        "method",
    );
    must_fail(
        &["forward", bad_json.to_str().unwrap(), "--out", o],
        &out,
        "cannot parse",
    );
    must_fail(
        &["forward", outside.to_str().unwrap(), "--out", o],
        &out,
        "outside the membrane",
    );
    must_fail(
        &["forward", f3, "--lambda", "-2", "--out", o],
        &out,
        "lambda",
    );
    must_fail(&["forward", f3, "--time", "-1", "--out", o], &out, "time");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn scene_design_writes_fields_in_volts_per_metre() {
    let out = scratch("scene");
    let scene = repo_path("targets/step-channel.toml");
    let o = eoshape(&[
        "design",
        "--scene",
        scene.to_str().unwrap(),
        "--resolution",
        "6",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let csv = std::fs::read_to_string(out.join("field.csv")).expect("field.csv");
    let rows: Vec<Vec<f64>> = csv
        .lines()
        .map(|l| l.split(',').map(|v| v.parse().expect("number")).collect())
        .collect();
    assert_eq!(rows.len(), 6);
    assert!(rows.iter().flatten().all(|e| e.abs() <= 1e4 * (1.0 + 1e-9)));
    let r = read_json(&out.join("report.json"));
    for key in [
        "rel_l2_error",
        "unbounded_rel_l2_error",
        "bounds_active",
        "deformation_max",
        "deformation_min",
        "scaling",
        "validity",
        "solver",
    ] {
        assert!(r.get(key).is_some(), "report lacks {key}");
    }
    for key in ["alpha", "deflection_to_gap", "epsilon", "warnings"] {
        assert!(r["validity"].get(key).is_some(), "validity lacks {key}");
    }
    for key in [
        "lambda",
        "t_star",
        "l_star",
        "epsilon",
        "deformation_factor",
    ] {
        assert!(r["scaling"].get(key).is_some(), "scaling lacks {key}");
    }
    // clarabel's iterations are counted where it ran: unless the predictor's own point
    // was certified (no clarabel round)
    let rounds = r["solver"]["active_set"]["rounds"].as_u64().unwrap();
    assert!(rounds == 0 || r["solver"]["iterations"].as_u64().unwrap() > 0);
    assert_eq!(r["solver"]["route"], "active_set");
    assert_eq!(r["solver"]["status"], "solved");
    for key in ["rounds", "reduced_unknowns", "full_qp", "optimality_gap"] {
        assert!(
            r["solver"]["active_set"].get(key).is_some(),
            "solver.active_set lacks {key}"
        );
    }
    assert!(out.join("deformation.png").exists());
    // the bump overrides the scene's image
    let out2 = scratch("scene-bump");
    let o = eoshape(&[
        "design",
        "bump",
        "--scene",
        scene.to_str().unwrap(),
        "--resolution",
        "4",
        "--out",
        out2.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let _ = std::fs::remove_dir_all(&out);
    let _ = std::fs::remove_dir_all(&out2);
}

#[test]
fn an_infeasible_scene_is_one_line_and_leaves_nothing() {
    let dir = scratch("bad-scene");
    std::fs::create_dir_all(&dir).unwrap();
    let text = std::fs::read_to_string(repo_path("targets/step-channel.toml"))
        .unwrap()
        .replace("\nzeta = -0.07", "\n# zeta = -0.07")
        .replace(
            "hardware = \"field\"",
            "hardware = \"zeta\"\nzeta_min = 0.1\nzeta_max = -0.1",
        );
    let bad = dir.join("bad.toml");
    std::fs::write(&bad, text).unwrap();
    let out = dir.join("out");
    must_fail(
        &[
            "design",
            "--scene",
            bad.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
        &out,
        "exceeds actuation.zeta_max",
    );
    let typo = dir.join("typo.toml");
    std::fs::write(&typo, "[sheet]\nlenght = 1.0\n").unwrap();
    must_fail(
        &[
            "design",
            "--scene",
            typo.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
        &out,
        "cannot parse",
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn stability_writes_csv_and_charts_and_rejects_bad_specs() {
    let out = scratch("stability");
    let o = eoshape(&[
        "stability",
        "--resolutions",
        "4,6",
        "--lambda",
        "0,10",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let csv = std::fs::read_to_string(out.join("stability.csv")).expect("csv");
    assert_eq!(csv.lines().count(), 1 + 2 * 2 * 6);
    assert!(image::open(out.join("stability.png")).is_ok());
    assert!(std::fs::read_to_string(out.join("stability.svg"))
        .unwrap()
        .contains("<svg"));
    let bad_out = out.join("bad");
    for spec in ["0..4", "8..2", "a"] {
        must_fail(
            &[
                "stability",
                "--resolutions",
                spec,
                "--out",
                bad_out.to_str().unwrap(),
            ],
            &bad_out,
            "spec",
        );
    }
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn sweep_writes_csv_and_charts_names_the_coarsest_d_and_rejects_bad_specs() {
    let out = scratch("sweep");
    let o = eoshape(&[
        "sweep",
        "bump",
        "--resolutions",
        "2..8:2",
        "--max-error",
        "0.01",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains("coarsest D with rel_l2_error <= 0.01: 8"),
        "{stdout}"
    );
    let csv = std::fs::read_to_string(out.join("sweep.csv")).expect("csv");
    assert_eq!(csv.lines().count(), 1 + 4);
    for f in ["error", "speed-accuracy", "modes"] {
        assert!(image::open(out.join(format!("{f}.png"))).is_ok());
        assert!(out.join(format!("{f}.svg")).exists());
    }
    let bad_out = out.join("bad");
    for spec in ["0..4", "8..2", "a"] {
        must_fail(
            &[
                "sweep",
                "bump",
                "--resolutions",
                spec,
                "--out",
                bad_out.to_str().unwrap(),
            ],
            &bad_out,
            "spec",
        );
    }
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn a_design_too_large_for_the_memory_is_refused_in_one_line_before_it_allocates() {
    let dir = scratch("too-large");
    let out = dir.join("out");
    let o = Command::new(env!("CARGO_BIN_EXE_eoshape"))
        .args([
            "design",
            "bump",
            "--resolution",
            "64",
            "--method",
            "gauge",
            "--out",
            out.to_str().unwrap(),
        ])
        .env("EOSHAPE_MEMORY_LIMIT", "50e6")
        .output()
        .expect("run");
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert_eq!(stderr.trim_end().lines().count(), 1, "{stderr}");
    assert!(
        stderr.contains("too large") && stderr.contains("the largest that fits is resolution"),
        "{stderr}"
    );
    assert!(!out.exists());
    // the spectral route needs a few MB at the same D and runs
    let o = Command::new(env!("CARGO_BIN_EXE_eoshape"))
        .args([
            "design",
            "bump",
            "--resolution",
            "64",
            "--out",
            out.to_str().unwrap(),
        ])
        .env("EOSHAPE_MEMORY_LIMIT", "50e6")
        .output()
        .expect("run");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let _ = std::fs::remove_dir_all(&dir);
}

/// `--method` takes the methods by name, comma lists where a command runs several, and
/// refuses any other word on one line that lists them.
#[test]
fn methods_are_clap_values_listed_in_help_and_errors() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("o");
    let out = out.to_str().unwrap();
    let o = eoshape(&["design", "bump", "--method", "magic", "--out", out]);
    one_line_error(
        &o,
        "possible values: spectral, normal, eig-threshold, gauge",
    );
    let o = eoshape(&[
        "sweep",
        "bump",
        "--resolutions",
        "4",
        "--method",
        "gauge,foo",
        "--out",
        out,
    ]);
    one_line_error(&o, "invalid value 'foo'");
    let o = eoshape(&[
        "sweep",
        "bump",
        "--resolutions",
        "4,6",
        "--method",
        "gauge,orthogonal",
        "--quiet",
        "--out",
        out,
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let csv = std::fs::read_to_string(dir.path().join("o/sweep.csv")).unwrap();
    assert_eq!(
        csv.lines().filter(|l| l.contains(",gauge,")).count(),
        2,
        "{csv}"
    );
    assert_eq!(
        csv.lines().filter(|l| l.contains(",orthogonal,")).count(),
        2,
        "{csv}"
    );
    let help = String::from_utf8_lossy(&eoshape(&["design", "--help"]).stdout).into_owned();
    assert!(
        help.contains("[possible values: spectral, normal"),
        "{help}"
    );
}

#[test]
fn strict_turns_a_warning_into_exit_status_three_and_keeps_the_results() {
    let out = scratch("strict");
    let target = repo_path("targets/step-channel.png");
    // the unbounded step channel at D = 28 warns of its large, nearly cancelling amplitudes
    let args = |strict: bool| {
        let mut a = vec![];
        if strict {
            a.push("--strict");
        }
        a.extend([
            "--quiet",
            "design",
            s(&target),
            "--resolution",
            "28",
            "--out",
            s(&out),
        ]);
        a
    };
    let o = eoshape(&args(false));
    assert_eq!(o.status.code(), Some(0));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(stderr.starts_with("warning: "), "{stderr}");
    let o = eoshape(&args(true));
    assert_eq!(
        o.status.code(),
        Some(3),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let stderr = String::from_utf8_lossy(&o.stderr);
    let last = stderr.lines().last().unwrap_or("");
    assert!(
        last.starts_with("error: --strict: the run gave 1 warning"),
        "{stderr}"
    );
    assert!(out.join("report.json").exists() && out.join("amplitudes.npy").exists());
    // a run without a warning passes
    let quiet = scratch("strict-clean");
    let o = eoshape(&[
        "--strict",
        "--quiet",
        "design",
        "bump",
        "--resolution",
        "8",
        "--out",
        s(&quiet),
    ]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(o.stderr.is_empty());
    let _ = std::fs::remove_dir_all(&out);
    let _ = std::fs::remove_dir_all(&quiet);
}

/// The flags and arguments of `help`'s text (`-h`) that carry no description.
fn undescribed(help: &str) -> Vec<String> {
    let lines: Vec<&str> = help.lines().collect();
    let mut empty = Vec::new();
    for (i, line) in lines.iter().enumerate() {
        let t = line.trim_start();
        let indent = line.len() - t.len();
        if indent == 0 || !(t.starts_with('-') || t.starts_with('[') || t.starts_with('<')) {
            continue;
        }
        // the flag and its value name end at the first run of two spaces
        let rest = t.split_once("  ").map_or("", |(_, r)| r.trim());
        let next = lines.get(i + 1).copied().unwrap_or("");
        let next_t = next.trim_start();
        let below = next.len() - next_t.len() > indent + 2 && !next_t.is_empty();
        if rest.is_empty() && !below {
            empty.push(t.to_string());
        }
    }
    empty
}

/// Every subcommand's help describes every flag and argument, and the global flags stand
/// under their own heading instead of among each subcommand's own.
#[test]
fn every_flag_of_every_subcommand_is_described() {
    let top = String::from_utf8_lossy(&eoshape(&["--help"]).stdout).into_owned();
    let commands: Vec<String> = top
        .lines()
        .skip_while(|l| !l.starts_with("Commands:"))
        .skip(1)
        .take_while(|l| l.starts_with("  "))
        .filter_map(|l| l.split_whitespace().next().map(str::to_string))
        .filter(|c| c != "help")
        .collect();
    assert!(commands.len() >= 8, "{top}");
    assert!(undescribed(&top).is_empty(), "{top}");
    // the parser finds an undescribed flag where there is one
    assert_eq!(
        undescribed("Options:\n      --out <OUT>\n  -h, --help  Print help\n"),
        ["--out <OUT>"]
    );
    for c in &commands {
        for flag in ["-h", "--help"] {
            let o = eoshape(&[c, flag]);
            assert!(o.status.success(), "{c} {flag}");
            let help = String::from_utf8_lossy(&o.stdout).into_owned();
            assert_eq!(
                undescribed(&help),
                Vec::<String>::new(),
                "{c} {flag}:\n{help}"
            );
            let own = help
                .split("Global options:")
                .next()
                .unwrap_or_default()
                .to_string();
            for global in ["--memory-limit", "--time-limit", "--strict", "--resources"] {
                assert!(help.contains(global), "{c}: {global}");
                assert!(!own.contains(global), "{c}: {global} among its own flags");
            }
        }
    }
}

/// `--render N` sets the grid of deformation.npy and the pictures; the report's extremes
/// do not depend on it (they are the series'), and a scene refuses the flag in one line.
#[test]
fn render_sets_the_grid_and_not_the_extremes() {
    let mut peaks = vec![];
    for n in ["33", "129"] {
        let out = scratch(&format!("render-{n}"));
        let o = eoshape(&[
            "design",
            "bump",
            "--resolution",
            "6",
            "--render",
            n,
            "--out",
            s(&out),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let r = read_json(&out.join("report.json"));
        let n: u64 = n.parse().unwrap();
        assert_eq!(r["render_points"].as_u64(), Some(n));
        let bytes = std::fs::metadata(out.join("deformation.npy"))
            .unwrap()
            .len();
        assert!(
            bytes >= 8 * n * n && bytes < 8 * n * n + 256,
            "{bytes} bytes for {n}²"
        );
        peaks.push(r["deformation_max"].as_f64().unwrap());
        let _ = std::fs::remove_dir_all(&out);
    }
    assert!((peaks[0] - peaks[1]).abs() <= 1e-12 * peaks[1], "{peaks:?}");
    let scene = repo_path("targets/step-channel.toml");
    let out = scratch("render-scene");
    one_line_error(
        &eoshape(&[
            "design",
            "--scene",
            s(&scene),
            "--render",
            "65",
            "--out",
            s(&out),
        ]),
        "--render applies to a dimensionless design",
    );
    assert!(!out.exists());
}
