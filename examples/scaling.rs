//! Compute time and peak memory of a design against the resolution D, for the spectral
//! route and the dense gauge and orthogonal routes, each as far as it fits in a time limit.
//!
//! `cargo run --release --example scaling` runs every point in a child process of its own
//! (so that its peak resident memory, `VmHWM`, is the point's alone), on the shipped step
//! channel with auto modes, and writes `docs/figures/scaling.csv` and `scaling.png`.
//! A method stops at the first D that fails, is refused, or passes `LIMIT_S` seconds.

use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

use eoshape::{chart_png, design, DesignSettings, Method, Panel, PatchGrid, Series, Target};

const LIMIT_S: f64 = 120.0;

/// The binary's allocator, so the points are what `eoshape` runs.
#[global_allocator]
static ALLOC: eoshape::HugePages = eoshape::HugePages;

fn peak_rss_mb() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find_map(|l| l.strip_prefix("VmHWM:"))
                .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<f64>().ok())
        })
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

fn child(method: &str, d: usize) -> Result<(), Box<dyn std::error::Error>> {
    let target = Target::from_image_path(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("targets/step-channel.png"),
        false,
    )?;
    let s = DesignSettings::default()
        .grid(PatchGrid::square(d))
        .method(method.parse()?);
    let t = Instant::now();
    let r = design(&target, &s)?.report;
    let ms = t.elapsed().as_secs_f64() * 1e3;
    println!(
        "{method},{d},{},{ms:.3},{:.1},{:e}",
        r.modes,
        peak_rss_mb(),
        r.rel_l2_error
    );
    Ok(())
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    if args.len() == 4 && args[1] == "child" {
        return child(&args[2], args[3].parse()?);
    }
    let exe = std::env::current_exe()?;
    let resolutions = [8usize, 16, 32, 64, 128, 256, 512, 1024];
    let mut rows = vec![];
    for method in [Method::Spectral, Method::Gauge, Method::Orthogonal] {
        for &d in &resolutions {
            let start = Instant::now();
            let mut c = Command::new(&exe)
                .args(["child", method.name(), &d.to_string()])
                .stdout(std::process::Stdio::piped())
                .stderr(std::process::Stdio::piped())
                .spawn()?;
            let out = loop {
                if let Some(status) = c.try_wait()? {
                    break Some(status);
                }
                if start.elapsed().as_secs_f64() > LIMIT_S {
                    let _ = c.kill();
                    let _ = c.wait();
                    break None;
                }
                std::thread::sleep(Duration::from_millis(20));
            };
            let o = c.wait_with_output()?;
            let line = String::from_utf8_lossy(&o.stdout).trim().to_string();
            match out {
                Some(s) if s.success() && !line.is_empty() => {
                    eprintln!("{line}");
                    rows.push(line);
                }
                Some(_) => {
                    eprintln!(
                        "{} D={d}: stopped ({})",
                        method.name(),
                        String::from_utf8_lossy(&o.stderr).trim()
                    );
                    break;
                }
                None => {
                    eprintln!("{} D={d}: over {LIMIT_S} s, stopped", method.name());
                    break;
                }
            }
        }
    }
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/figures");
    std::fs::create_dir_all(&dir)?;
    let mut csv = String::from("method,resolution,modes,compute_ms,peak_rss_mb,rel_l2_error\n");
    for r in &rows {
        csv.push_str(r);
        csv.push('\n');
    }
    std::fs::write(dir.join("scaling.csv"), csv)?;
    let parsed: Vec<(String, f64, f64, f64)> = rows
        .iter()
        .filter_map(|r| {
            let f: Vec<&str> = r.split(',').collect();
            Some((
                f.first()?.to_string(),
                f.get(1)?.parse().ok()?,
                f.get(3)?.parse().ok()?,
                f.get(4)?.parse().ok()?,
            ))
        })
        .collect();
    let series = |col: usize| -> Vec<Series> {
        ["spectral", "gauge", "orthogonal"]
            .iter()
            .map(|m| {
                let points: Vec<(f64, f64)> = parsed
                    .iter()
                    .filter(|p| p.0 == *m)
                    .map(|p| (p.1, if col == 2 { p.2 } else { p.3 }))
                    .collect();
                Series {
                    name: m.to_string(),
                    failed: vec![false; points.len()],
                    points,
                    line: true,
                }
            })
            .collect()
    };
    let panels = vec![
        Panel {
            title: "design compute time (step channel, auto modes)".into(),
            x_label: "D (patches per side)".into(),
            y_label: "ms".into(),
            series: series(2),
            log_x: true,
            log_y: true,
        },
        Panel {
            title: "peak resident memory of the process".into(),
            x_label: "D (patches per side)".into(),
            y_label: "MB".into(),
            series: series(3),
            log_x: true,
            log_y: true,
        },
    ];
    std::fs::write(dir.join("scaling.png"), chart_png(&panels, 2, 1400, 560)?)?;
    eprintln!("wrote {}", dir.join("scaling.png").display());
    Ok(())
}
