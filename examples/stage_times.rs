//! Median stage times of repeated designs: `cargo run --release --example stage_times -- TARGET D [METHOD] [RUNS]`.
use eoshape::{design, DesignSettings, PatchGrid, Target};

#[global_allocator]
static ALLOC: eoshape::HugePages = eoshape::HugePages;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let target = match args.get(1).map(String::as_str) {
        None | Some("bump") => Target::Bump,
        Some(p) => Target::from_image_path(std::path::Path::new(p), false)?,
    };
    let d: usize = args.get(2).map_or(Ok(28), |s| s.parse())?;
    let method = args
        .get(3)
        .map_or(Ok(eoshape::Method::Spectral), |s| s.parse())?;
    let runs: usize = args.get(4).map_or(Ok(50), |s| s.parse())?;
    let settings = DesignSettings::default()
        .grid(PatchGrid::square(d))
        .method(method);
    let reports: Vec<_> = (0..runs)
        .map(|_| design(&target, &settings).map(|d| d.report))
        .collect::<Result<_, _>>()?;
    let med = |f: &dyn Fn(&eoshape::DesignReport) -> f64| {
        let mut v: Vec<f64> = reports.iter().map(f).collect();
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    println!(
        "D={d} {} M={}: target {:.3} gram {:.3} solve {:.3} evaluate {:.3} total {:.3} ms",
        method.name(),
        reports[0].modes,
        med(&|r| r.timings_ms.target),
        med(&|r| r.timings_ms.gram),
        med(&|r| r.timings_ms.solve),
        med(&|r| r.timings_ms.evaluate),
        med(&|r| r.timings_ms.total)
    );
    Ok(())
}
