//! The memory estimate is an upper bound: over a matrix of routes and sizes, the largest
//! estimate a run checked before allocating (`--resources`) is at least the peak resident
//! memory of the process (its `VmHWM`, which `--resources` reads at exit).
//!
//! The peak is the process's own high-water mark, not `wait4`'s `ru_maxrss`: Linux carries
//! `ru_maxrss` across `exec` from the forking process, so a child of this test binary
//! (hundreds of MB while other tests run) would report the test binary's resident set. The
//! test checks that `ru_maxrss` is never below `VmHWM` (it bounds it from above).

use std::fmt::Write as _;
use std::io::Read;
use std::path::Path;
use std::process::{Command, Stdio};

use crate::common::repo_path;

/// Runs eoshape with `args` and `--resources --quiet`; returns (estimate, measured peak) in
/// bytes.
#[expect(
    clippy::zombie_processes,
    reason = "the child is reaped by wait4, for its rusage"
)]
fn estimate_and_peak(args: &[&str]) -> (f64, f64) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_eoshape"))
        .args(args)
        .args(["--resources", "--quiet"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn eoshape");
    let mut err = String::new();
    child
        .stderr
        .take()
        .expect("stderr")
        .read_to_string(&mut err)
        .expect("read stderr");
    let pid = libc::pid_t::try_from(child.id()).expect("pid");
    let mut status = 0;
    // SAFETY: wait4 on our own child, writing into the status and rusage given
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    let rc = unsafe { libc::wait4(pid, &raw mut status, 0, &raw mut usage) };
    assert_eq!(rc, pid, "wait4");
    assert!(
        libc::WIFEXITED(status) && libc::WEXITSTATUS(status) == 0,
        "{args:?} failed: {err}"
    );
    let line = err
        .lines()
        .find(|l| l.starts_with("resources:"))
        .unwrap_or_else(|| panic!("{args:?}: no resources line in {err}"));
    // "resources: estimated peak N bytes, measured peak M bytes"
    let numbers: Vec<f64> = line
        .split_whitespace()
        .filter_map(|w| w.parse::<f64>().ok())
        .collect();
    assert_eq!(numbers.len(), 2, "{line}");
    // ru_maxrss is in KiB on Linux; it carries the forking process's pages (module docs)
    let rusage_peak = usage.ru_maxrss as f64 * 1024.0;
    let peak = numbers[1];
    assert!(
        rusage_peak >= 0.98 * peak,
        "{args:?}: VmHWM {peak} above wait4's ru_maxrss {rusage_peak}"
    );
    (numbers[0], peak)
}

/// An 8-bit grey PNG of `n` x `n` pixels: a smooth dome.
fn big_png(path: &Path, n: u32) {
    let img = image::GrayImage::from_fn(n, n, |x, y| {
        let (u, v) = (
            f64::from(x) / f64::from(n) - 0.5,
            f64::from(y) / f64::from(n) - 0.4,
        );
        image::Luma([(255.0 * (1.0 - (-(u * u + v * v) / 0.02).exp())) as u8])
    });
    img.save(path).expect("png");
}

/// A float64 NPY of `n` x `n` values (numpy's v1 layout) into `out`.
fn npy_bytes(n: usize) -> Vec<u8> {
    let dict = format!("{{'descr': '<f8', 'fortran_order': False, 'shape': ({n}, {n}), }}");
    let mut header = dict.into_bytes();
    // magic (6) + version (2) + length (2) + header, padded with spaces to 64, newline
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(b' ');
    }
    header.push(b'\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend_from_slice(&u16::try_from(header.len()).expect("header").to_le_bytes());
    out.extend_from_slice(&header);
    for r in 0..n {
        for c in 0..n {
            let (u, v) = (c as f64 / n as f64 - 0.5, r as f64 / n as f64 - 0.4);
            out.extend_from_slice(&(-(u * u + v * v) / 0.02).exp().to_le_bytes());
        }
    }
    out
}

#[expect(
    clippy::too_many_lines,
    reason = "one table of routes and sizes, each run measured against its estimate in turn"
)]
#[test]
fn the_memory_estimate_bounds_the_measured_peak_over_routes_and_sizes() {
    let dir = tempfile::tempdir().expect("tempdir");
    let d = |name: &str| dir.path().join(name).to_string_lossy().into_owned();
    let repo = |rel: &str| repo_path(rel).to_string_lossy().into_owned();
    let step = repo("targets/step-channel.png");
    let bump_png = repo("targets/travelling-bump.png");
    let weight = repo("targets/step-channel-weight.pgm");
    let scene = repo("targets/step-channel.toml");
    let fig3 = repo("tests/data/fig3-two-squares.json");
    big_png(&dir.path().join("big.png"), 2500);
    let npy = npy_bytes(2000);
    std::fs::write(dir.path().join("big.npy"), &npy).expect("npy");
    {
        use std::io::Write;
        let f = std::fs::File::create(dir.path().join("big.npz")).expect("npz");
        let mut z = zip::ZipWriter::new(f);
        z.start_file(
            "t.npy",
            zip::write::SimpleFileOptions::default()
                .compression_method(zip::CompressionMethod::Deflated),
        )
        .expect("member");
        z.write_all(&npy).expect("npz data");
        z.finish().expect("npz");
    }
    drop(npy);
    let gapped = dir.path().join("gapped.toml");
    std::fs::write(
        &gapped,
        std::fs::read_to_string(&scene)
            .expect("scene")
            .replace(
                "field_max = 1.0e4",
                "field_max = 1.0e4\nelectrode_gap = 2e-4",
            )
            .replace(
                "image = \"step-channel.png\"",
                &format!("image = \"{step}\""),
            ),
    )
    .expect("gapped scene");
    let gapped = gapped.to_string_lossy().into_owned();
    let (big_png, big_npy, big_npz) = (d("big.png"), d("big.npy"), d("big.npz"));
    let cases: Vec<(&str, Vec<String>)> = vec![
        ("bump, spectral D = 28", vec!["design", "bump"]),
        ("step channel, D = 28", vec!["design", &step]),
        (
            "step channel, D = 256",
            vec!["design", &step, "--resolution", "256"],
        ),
        (
            "step channel, D = 512",
            vec!["design", &step, "--resolution", "512"],
        ),
        (
            "step channel, 64x16",
            vec!["design", &step, "--resolution", "64x16"],
        ),
        (
            // (edge to edge the full Gram matrix is singular: with gaps it is regular)
            "normal, gaps, D = 24",
            vec![
                "design",
                &step,
                "--resolution",
                "24",
                "--method",
                "normal",
                "--fill",
                "0.8",
            ],
        ),
        (
            "gauge, D = 32",
            vec!["design", &step, "--resolution", "32", "--method", "gauge"],
        ),
        (
            "orthogonal, D = 32",
            vec![
                "design",
                &step,
                "--resolution",
                "32",
                "--method",
                "orthogonal",
            ],
        ),
        (
            "eig-threshold, D = 32",
            vec![
                "design",
                &step,
                "--resolution",
                "32",
                "--method",
                "eig-threshold",
            ],
        ),
        (
            "tikhonov, D = 24",
            vec![
                "design",
                &step,
                "--resolution",
                "24",
                "--method",
                "tikhonov",
            ],
        ),
        (
            "bounds, active set D = 28",
            vec!["design", &step, "--amplitude-max", "1000"],
        ),
        (
            "neighbour limit, D = 20",
            vec![
                "design",
                &step,
                "--resolution",
                "20",
                "--neighbour-max",
                "500",
            ],
        ),
        (
            "weighted, D = 28",
            vec!["design", &step, "--weight", &weight],
        ),
        ("gaps, D = 28", vec!["design", &step, "--fill", "0.8"]),
        ("scene, D = 28", vec!["design", "--scene", &scene]),
        (
            "scene with gaps, D = 28",
            vec!["design", "--scene", &gapped],
        ),
        (
            "scene in time, bounded, D = 8, K = 4",
            vec![
                "design",
                "--scene",
                &scene,
                &bump_png,
                "--velocity",
                "2e-3,0",
                "--frame-count",
                "4",
                "--frame-interval",
                "1",
                "--resolution",
                "8",
            ],
        ),
        (
            "sequence, D = 16, K = 8",
            vec![
                "design",
                &bump_png,
                "--velocity",
                "4,0",
                "--frame-count",
                "8",
                "--frame-interval",
                "0.025",
                "--resolution",
                "16",
            ],
        ),
        (
            "sweep 2..64:8",
            vec!["sweep", &step, "--resolutions", "2..64:8"],
        ),
        ("forward, patches", vec!["forward", &fig3, "--time", "0.3"]),
        (
            "forward, times",
            vec!["forward", &fig3, "--times", "0..1:0.1"],
        ),
        (
            "stability, D = 4..24:4",
            vec!["stability", "--resolutions", "4..24:4"],
        ),
        ("axisym", vec!["axisym", "--alpha", "2", "--beta", "0.1"]),
        ("2500^2 PNG target", vec!["design", &big_png]),
        ("2000^2 NPY target", vec!["design", &big_npy]),
        (
            "2000^2 NPZ target",
            vec!["design", &big_npz, "--resolution", "64"],
        ),
    ]
    .into_iter()
    .map(|(name, args)| (name, args.into_iter().map(str::to_string).collect()))
    .collect();
    let mut table = String::new();
    let mut short = vec![];
    for (k, (name, mut args)) in cases.into_iter().enumerate() {
        args.extend(["--out".to_string(), d(&format!("out{k}"))]);
        let refs: Vec<&str> = args.iter().map(String::as_str).collect();
        let (estimate, peak) = estimate_and_peak(&refs);
        let _ = writeln!(
            table,
            "{name:40} estimate {:8.1} MB  peak {:8.1} MB  ({:.2}x)",
            estimate / 1e6,
            peak / 1e6,
            estimate / peak
        );
        if estimate < peak {
            short.push(name);
        }
    }
    println!("{table}");
    assert!(
        short.is_empty(),
        "the estimate falls short of the peak for {short:?}:\n{table}"
    );
}
