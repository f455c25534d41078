//! Speed of actuation in time at D = 28: the forward run of a 1000-step grid drive with
//! frames on a 257 x 257 grid every 50 steps, and the sequence design of a travelling bump
//! over K = 16 frames (auto modes and fixed M = 56).

use criterion::{criterion_group, criterion_main, Criterion};
use std::f64::consts::PI;
use std::hint::black_box;
use std::time::Duration;

#[global_allocator]
static ALLOC: eoshape::HugePages = eoshape::HugePages;

use eoshape::{
    design_sequence, forward_series, travelling_targets, Actuators, DriveGrid, ForwardSettings,
    Membrane, Modes, PatchGrid, SequenceSettings, Target,
};

/// A 280 x 280 image of the bump $(1-u^2)^3(1-v^2)^3$, half-width pi/6, at (pi/4, pi/2).
fn bump_image() -> Target {
    let (n, half) = (280usize, PI / 6.0);
    let b = |s: f64| {
        let u = s / half;
        if u.abs() < 1.0 {
            (1.0 - u * u).powi(3)
        } else {
            0.0
        }
    };
    let values = (0..n * n)
        .map(|i| {
            let (r, c) = (i / n, i % n);
            let x = PI * (c as f64 + 0.5) / n as f64;
            let y = PI * (n as f64 - r as f64 - 0.5) / n as f64;
            b(x - PI / 4.0) * b(y - PI / 2.0)
        })
        .collect();
    Target::from_pixels(n, n, values).expect("bump image")
}

fn bench_time(c: &mut Criterion) {
    let grid = PatchGrid::square(28);
    // 1000 steps of 1e-3: a checkerboard of travelling phases
    let times: Vec<f64> = (0..1000).map(|k| k as f64 * 1e-3).collect();
    let values: Vec<Vec<f64>> = times
        .iter()
        .map(|t| {
            (0..grid.len())
                .map(|i| ((i % 28) as f64 * 0.4 - 40.0 * t).sin())
                .collect()
        })
        .collect();
    let drive = DriveGrid::new(grid, times, values).expect("drive");
    let frames: Vec<f64> = (1..=20).map(|f| f as f64 * 0.05).collect();
    let fs = ForwardSettings::default();
    let mut g = c.benchmark_group("time-D28");
    g.measurement_time(Duration::from_secs(8));
    g.sample_size(20);
    g.bench_function("forward, 1000-step drive, 20 frames on 257x257", |b| {
        b.iter(|| {
            forward_series(Actuators::Grid(black_box(&drive)), &fs, &frames).expect("forward")
        });
    });
    let bump = bump_image();
    let times: Vec<f64> = (1..=16).map(|f| f as f64 * 0.025).collect();
    let targets =
        travelling_targets(&bump, &Membrane::default(), (4.0, 0.0), &times).expect("frames");
    let auto = SequenceSettings::default()
        .grid(grid)
        .frame_times(times.clone());
    let fixed = auto.clone().modes(Modes::Fixed(56));
    g.bench_function("sequence design, travelling bump K=16 (auto modes)", |b| {
        b.iter(|| design_sequence(black_box(&targets), &auto).expect("sequence"));
    });
    g.bench_function("sequence design, travelling bump K=16 (M = 56)", |b| {
        b.iter(|| design_sequence(black_box(&targets), &fixed).expect("sequence"));
    });
    g.finish();
}

criterion_group!(benches, bench_time);
criterion_main!(benches);
