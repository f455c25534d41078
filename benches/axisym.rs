//! Speed of the nonlinear axisymmetric model (§6): a steady solve at alpha = 10,
//! beta = 0.5 to a 1e-10 refinement tolerance, a transient to t = 4 at beta = 0.5, and the
//! Fig. 9 sweep (3 beta x 30 alpha by continuation).

use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;

use eoshape::{solve_steady, solve_transient, sweep_alpha, AxisymSettings};

fn bench_axisym(c: &mut Criterion) {
    let mut g = c.benchmark_group("axisym");
    g.sample_size(20);
    let steady = AxisymSettings::default().alpha(10.0).beta(0.5);
    g.bench_function("steady alpha=10 beta=0.5", |b| {
        b.iter(|| solve_steady(black_box(&steady)).expect("steady"));
    });
    let transient = AxisymSettings::default().beta(0.5).time(Some(4.0));
    g.bench_function("transient to t=4, beta=0.5", |b| {
        b.iter(|| solve_transient(black_box(&transient), &[]).expect("transient"));
    });
    let alphas: Vec<f64> = (0..30)
        .map(|k| 10f64.powf(-2.0 + 7.0 * k as f64 / 29.0))
        .collect();
    g.bench_function("Fig. 9 sweep, 3 beta x 30 alpha", |b| {
        b.iter(|| {
            for beta in [0.1, 0.5, 1.0] {
                let s = AxisymSettings::default().beta(beta);
                black_box(sweep_alpha(&s, &alphas).expect("sweep"));
            }
        });
    });
    g.finish();
}

criterion_group!(benches, bench_axisym);
criterion_main!(benches);
