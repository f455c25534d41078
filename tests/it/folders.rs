//! Issue 31, data loss: an output folder is replaced only when eoshape provably wrote it
//! (its manifest), never holds the run's input, keeps its mode, and a killed run's staging
//! folder is removed by the next; closed pipes and full devices end in an error, not a
//! panic.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use crate::cli::{eoshape, names, one_line_error, s};
use crate::common::repo_path;

/// Every file of `dir` with its bytes.
fn snapshot(dir: &Path) -> Vec<(String, Vec<u8>)> {
    names(dir)
        .into_iter()
        .map(|n| {
            let b = std::fs::read(dir.join(&n)).unwrap_or_default();
            (n, b)
        })
        .collect()
}

/// A small design into `out`, which must succeed.
fn design(out: &Path) {
    let o = eoshape(&[
        "--quiet",
        "design",
        "bump",
        "--resolution",
        "4",
        "--out",
        s(out),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn a_user_file_in_an_earlier_result_stops_the_run_and_nothing_is_touched() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    design(&out);
    assert!(names(&out).contains(&eoshape::MANIFEST.to_string()));
    // a rerun into its own result is fine
    design(&out);
    for (file, what) in [
        ("measurements.csv", "1,2,3\n"),
        ("holiday.png", "\u{89}PNG"),
        ("config.json", "{}"),
        (".secret.csv", "hidden"),
    ] {
        std::fs::write(out.join(file), what).unwrap();
        let before = snapshot(&out);
        let o = eoshape(&["design", "bump", "--resolution", "5", "--out", s(&out)]);
        one_line_error(&o, file);
        assert_eq!(snapshot(&out), before, "{file}: the folder changed");
        assert_eq!(names(dir.path()), ["out"], "{file}: something left beside");
        std::fs::remove_file(out.join(file)).unwrap();
    }
    // a file of eoshape's edited by hand is the user's now
    std::fs::write(out.join("electrodes.csv"), "id,col,row\n").unwrap();
    let o = eoshape(&["design", "bump", "--resolution", "5", "--out", s(&out)]);
    one_line_error(
        &o,
        "electrodes.csv, which was changed since eoshape wrote it",
    );
    // a folder of eoshape-looking files without a manifest is not provably ours
    let old = dir.path().join("old");
    std::fs::create_dir(&old).unwrap();
    std::fs::write(old.join("report.json"), "{}").unwrap();
    let o = eoshape(&["design", "bump", "--resolution", "5", "--out", s(&old)]);
    one_line_error(&o, eoshape::MANIFEST);
    assert_eq!(names(&old), ["report.json"]);
}

#[test]
fn a_run_never_replaces_the_folder_it_reads() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path().join("d");
    design(&d);
    let before = snapshot(&d);
    // forward --design D --out D
    one_line_error(
        &eoshape(&["forward", "--design", s(&d), "--out", s(&d)]),
        "holds the input",
    );
    // the target inside --out, even one eoshape wrote there
    one_line_error(
        &eoshape(&[
            "design",
            s(&d.join("deformation.png")),
            "--resolution",
            "4",
            "--out",
            s(&d),
        ]),
        "holds the input",
    );
    // the same through another spelling of the path
    let other = dir.path().join("x").join("..").join("d");
    one_line_error(
        &eoshape(&["forward", "--design", s(&d), "--out", s(&other)]),
        "holds the input",
    );
    assert_eq!(snapshot(&d), before);
    // merge p1 p2 --out p1
    let bump = "bump";
    let mut parts = Vec::new();
    for i in 1..=2 {
        let p = dir.path().join(format!("p{i}"));
        let o = eoshape(&[
            "--quiet",
            "sweep",
            bump,
            "--resolutions",
            "4,5",
            "--shard",
            &format!("{i}/2"),
            "--out",
            s(&p),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        parts.push(p);
    }
    let before = snapshot(&parts[0]);
    one_line_error(
        &eoshape(&["merge", s(&parts[0]), s(&parts[1]), "--out", s(&parts[0])]),
        "holds the input",
    );
    assert_eq!(snapshot(&parts[0]), before);
}

#[cfg(unix)]
#[test]
fn a_replaced_folder_keeps_its_mode() {
    use std::os::unix::fs::PermissionsExt;
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    design(&out);
    std::fs::set_permissions(&out, std::fs::Permissions::from_mode(0o700)).unwrap();
    design(&out);
    let mode = std::fs::metadata(&out).unwrap().permissions().mode() & 0o777;
    assert_eq!(mode, 0o700, "{mode:o}");
}

#[test]
fn a_killed_runs_staging_folder_is_removed_by_the_next_run_and_a_users_file_is_not() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    design(&out);
    // what a run killed mid-write leaves: its manifest and a file cut short, named after
    // `out` and a process that is gone
    let dead = 2_000_000_000u32;
    let left = dir
        .path()
        .join(format!(".out.eoshape-staging-{dead}-Ab3xYz"));
    std::fs::create_dir(&left).unwrap();
    std::fs::copy(out.join(eoshape::MANIFEST), left.join(eoshape::MANIFEST)).unwrap();
    let report = std::fs::read(out.join("report.json")).unwrap();
    std::fs::write(left.join("report.json"), &report[..report.len() / 2]).unwrap();
    // the same, but the user has put a file of theirs in it: it stays
    let kept = dir
        .path()
        .join(format!(".out.eoshape-staging-{dead}-Qq1234"));
    std::fs::create_dir(&kept).unwrap();
    std::fs::copy(out.join(eoshape::MANIFEST), kept.join(eoshape::MANIFEST)).unwrap();
    std::fs::write(kept.join("mine.txt"), "mine").unwrap();
    design(&out);
    assert!(!left.exists(), "the leftover stayed");
    assert_eq!(names(&kept), [eoshape::MANIFEST, "mine.txt"]);
    // a real kill, mid-run, at a spread of moments: the next run leaves only `out`
    std::fs::remove_dir_all(&kept).unwrap();
    for delay_ms in [5u64, 40, 120, 250] {
        let mut child = Command::new(env!("CARGO_BIN_EXE_eoshape"))
            .args([
                "--quiet",
                "design",
                "bump",
                "--resolution",
                "96",
                "--out",
                s(&out),
            ])
            .spawn()
            .unwrap();
        std::thread::sleep(std::time::Duration::from_millis(delay_ms));
        let _ = child.kill();
        let _ = child.wait();
        design(&out);
        assert_eq!(names(dir.path()), ["out"], "killed after {delay_ms} ms");
    }
}

#[test]
fn a_file_added_while_a_run_writes_is_never_deleted() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    design(&out);
    // a slower run (its pictures take a while), the user's file dropped in at a spread of
    // moments: either the run refuses or the file was there before the run began and the
    // run refused up front; in no case is the file gone
    for (round, delay_ms) in [0u64, 30, 80, 150, 300, 600].into_iter().enumerate() {
        let child = Command::new(env!("CARGO_BIN_EXE_eoshape"))
            .args([
                "--quiet",
                "design",
                "bump",
                "--resolution",
                "64",
                "--out",
                s(&out),
            ])
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        std::thread::sleep(std::time::Duration::from_millis(delay_ms));
        let notes = out.join("notes.txt");
        // the folder may be mid-swap for an instant: then it is briefly the new one
        let _ = std::fs::write(&notes, format!("round {round}"));
        let o = child.wait_with_output().unwrap();
        let all: Vec<PathBuf> = walk(dir.path());
        let found: Vec<&PathBuf> = all
            .iter()
            .filter(|p| p.file_name().is_some_and(|n| n == "notes.txt"))
            .collect();
        assert_eq!(
            found.len(),
            1,
            "round {round}: notes.txt lost or doubled: {all:?}"
        );
        assert_eq!(
            std::fs::read_to_string(found[0]).unwrap(),
            format!("round {round}")
        );
        if !o.status.success() {
            let err = String::from_utf8_lossy(&o.stderr);
            assert!(err.contains("notes.txt"), "round {round}: {err}");
        }
        std::fs::remove_file(found[0]).unwrap();
        assert_eq!(names(dir.path()), ["out"], "round {round}");
    }
}

fn walk(dir: &Path) -> Vec<PathBuf> {
    let mut v = Vec::new();
    for e in std::fs::read_dir(dir).unwrap().flatten() {
        let p = e.path();
        if p.is_dir() {
            v.extend(walk(&p));
        } else {
            v.push(p);
        }
    }
    v
}

#[test]
fn a_long_folder_name_and_a_name_that_is_not_utf8_are_written() {
    let dir = tempfile::tempdir().unwrap();
    let long = dir.path().join("r".repeat(240));
    design(&long);
    design(&long);
    assert_eq!(names(dir.path()), ["r".repeat(240)]);
    #[cfg(unix)]
    {
        use std::os::unix::ffi::OsStrExt;
        let odd = dir
            .path()
            .join(std::ffi::OsStr::from_bytes(b"out-\xff\xfe"));
        let o = Command::new(env!("CARGO_BIN_EXE_eoshape"))
            .args(["--quiet", "design", "bump", "--resolution", "4", "--out"])
            .arg(&odd)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        assert!(odd.join("report.json").exists());
    }
}

#[cfg(target_os = "linux")]
#[test]
fn a_closed_pipe_or_a_full_device_is_an_error_not_a_panic() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let run = |stdout: Stdio, stderr: Stdio, json: bool| {
        let mut c = Command::new(env!("CARGO_BIN_EXE_eoshape"));
        if json {
            c.arg("--json");
        }
        c.args(["design", "bump", "--resolution", "4", "--out", s(&out)])
            .stdout(stdout)
            .stderr(stderr)
            .output()
            .unwrap()
    };
    let full = || {
        std::fs::OpenOptions::new()
            .write(true)
            .open("/dev/full")
            .unwrap()
    };
    // stdout a full device: the folder is complete, the exit says the summary was lost
    let o = run(Stdio::from(full()), Stdio::piped(), false);
    one_line_error(&o, "cannot write to stdout");
    assert!(out.join("report.json").exists());
    // stderr a full device too: no panic (exit 101), no abort, just a failure code
    let o = run(Stdio::from(full()), Stdio::from(full()), true);
    assert_eq!(o.status.code(), Some(1));
    // a pipe closed before the run writes: `eoshape ... | true`
    let mut c = Command::new(env!("CARGO_BIN_EXE_eoshape"))
        .args([
            "--json",
            "design",
            "bump",
            "--resolution",
            "4",
            "--out",
            s(&out),
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(c.stdout.take());
    let o = c.wait_with_output().unwrap();
    one_line_error(&o, "cannot write to stdout");
    assert!(!String::from_utf8_lossy(&o.stderr).contains("panicked"));
    assert_eq!(names(dir.path()), ["out"]);
    // the checked-in target is untouched by all this
    assert!(repo_path("targets/step-channel.png").exists());
}
