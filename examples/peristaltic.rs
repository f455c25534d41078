//! A peristaltic wave in the step channel: a constriction that travels along the channel,
//! designed as a periodic drive (the sheet's periodic steady state), D = 28, K = 16 frames.
//!
//! The target of frame f is the channel's walls (`targets/step-channel.png`, value 1) with a
//! bump $(1-u^2)^3(1-v^2)^3$ of height 0.6 on the channel's centre line, at
//! $x = x_0 + vt_f$. Writes the design to `out/peristaltic/` and copies the animation, the
//! error chart and the first frame to `docs/figures/peristaltic-*`; then repeats the design
//! for periods from 40 times to a hundredth of the broadest mode's time scale and prints
//! what each costs in drive (the sheet follows only by pushing harder).
//!
//! Run: `cargo run --release --example peristaltic [-- OUT_DIR]` (default `docs/figures`).

use std::f64::consts::PI;
use std::path::{Path, PathBuf};

use eoshape::{design_sequence, write_sequence, FigureData, PatchGrid, SequenceSettings, Target};

fn frames(walls: &Target, times: &[f64], period: f64) -> eoshape::Result<Vec<Target>> {
    let Target::Image(walls) = walls else {
        return Err(eoshape::Error::Invalid("the walls must be an image".into()));
    };
    let (w, h) = (walls.width(), walls.height());
    let values = walls.values();
    let (x0, x1) = (0.35, PI - 0.35);
    let (hx, hy, height_of_bump) = (PI / 10.0, 0.5, 0.6);
    let b = |s: f64, half: f64| {
        let u = s / half;
        if u.abs() < 1.0 {
            (1.0 - u * u).powi(3)
        } else {
            0.0
        }
    };
    times
        .iter()
        .map(|t| {
            // once along the channel per period
            let cx = x0 + (x1 - x0) * (t / period);
            let mut v = values.clone();
            for r in 0..h {
                let y = PI * (h as f64 - r as f64 - 0.5) / h as f64;
                for c in 0..w {
                    let x = PI * (c as f64 + 0.5) / w as f64;
                    let bump = height_of_bump * b(x - cx, hx) * b(y - PI / 2.0, hy);
                    let p = &mut v[r * w + c];
                    *p = p.max(bump);
                }
            }
            Target::from_pixels(w, h, v)
        })
        .collect()
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let walls = Target::from_image_path(&root.join("targets/step-channel.png"), false)?;
    let k = 16;
    let design_for = |period: f64| -> eoshape::Result<(Vec<Target>, eoshape::SequenceDesign)> {
        let times: Vec<f64> = (1..=k).map(|f| f as f64 * period / k as f64).collect();
        let targets = frames(&walls, &times, period)?;
        let s = SequenceSettings::default()
            .grid(PatchGrid::square(28))
            .frame_times(times)
            .periodic(true);
        let d = design_sequence(&targets, &s)?;
        Ok((targets, d))
    };
    let (targets, d) = design_for(1.0)?;
    // OUT_DIR (default docs/figures) takes the figures; the design's folder goes to
    // out/peristaltic beside the repository's root, or with OUT_DIR to a scratch folder
    let scratch = tempfile::tempdir()?;
    let (figs, out) = match std::env::args().nth(1) {
        Some(dir) => (PathBuf::from(dir), scratch.path().join("peristaltic")),
        None => (root.join("docs/figures"), root.join("out/peristaltic")),
    };
    FigureData::start();
    write_sequence(&out, &d, &targets)?;
    // one digest for the folder's pictures (frames, the error chart, the animation)
    let digest = FigureData::take().unwrap_or_default();
    FigureData::stop();
    std::fs::create_dir_all(&figs)?;
    for (from, to) in [
        ("animation.gif", "peristaltic.gif"),
        ("errors.png", "peristaltic-errors.png"),
        ("frame-00.png", "peristaltic-frame.png"),
    ] {
        std::fs::copy(out.join(from), figs.join(to))?;
    }
    println!("figure-data peristaltic.gif+peristaltic-errors.png+peristaltic-frame.png {digest}");
    let r = &d.report;
    println!(
        "period 1: rel_l2_error {:.4} (static floor {:.4}), M = {}, drive in [{:.3e}, {:.3e}], {:.1} ms",
        r.rel_l2_error,
        r.static_rel_l2_error,
        r.modes,
        r.amplitude_min,
        r.amplitude_max,
        r.timings_ms.total
    );
    println!(
        "broadest mode settles in {:.3}; a patch-wide feature in {:.2e} with {:.1e} of the amplitude",
        r.time_scales.slowest, r.time_scales.patch_scale, r.time_scales.amplitude_ratio
    );
    println!("period | rel_l2_error | static floor | held (naive) | drive max |a| | overshoot");
    for period in [10.0, 1.0, 0.1, 0.01, 0.0025] {
        let (_, d) = design_for(period)?;
        let r = &d.report;
        println!(
            "{period} | {:.4} | {:.4} | {:.4} | {:.3e} | {:.2}",
            r.rel_l2_error,
            r.static_rel_l2_error,
            r.held_rel_l2_error,
            r.amplitude_max.abs().max(r.amplitude_min.abs()),
            r.drive_overshoot
        );
    }
    Ok(())
}
