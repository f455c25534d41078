//! Speed of the core pipeline: `design` of the shipped step channel at D = 28 with auto
//! modes, spectral (the default) against the dense gauge route and the paper's route
//! (every patch response on a 281 x 281 grid, A and b by quadrature), measured in the same
//! run; then the spectral design at D = 128 and at D = 1024 on a generated 1536 x 1536
//! image.

use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;
use std::path::Path;
use std::time::Duration;

/// The binary's allocator, so the benchmarks measure what `eoshape` runs.
#[global_allocator]
static ALLOC: eoshape::HugePages = eoshape::HugePages;

use eoshape::{design, quadrature_gram, DesignSettings, ModalBasis, PatchGrid, Target};

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn step_channel() -> Target {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("targets/step-channel.png");
    Target::from_image_path(&path, false).expect("shipped target")
}

/// A generated `n` x `n` image: a disc, a ring and a bar (signed values).
fn generated(n: usize) -> Target {
    let values = (0..n * n)
        .map(|i| {
            let (x, y) = ((i % n) as f64 / n as f64, (i / n) as f64 / n as f64);
            let r = ((x - 0.4).powi(2) + (y - 0.55).powi(2)).sqrt();
            let disc = if r < 0.15 { 1.0 } else { 0.0 };
            let ring = if (r - 0.3).abs() < 0.02 { -0.5 } else { 0.0 };
            let bar = if (0.7..0.8).contains(&x) && y > 0.2 {
                0.8
            } else {
                0.0
            };
            disc + ring + bar
        })
        .collect();
    Target::from_pixels(n, n, values).expect("generated target")
}

fn stage_line(name: &str, target: &Target, settings: &DesignSettings, runs: usize) {
    let runs: Vec<_> = (0..runs)
        .map(|_| design(target, settings).expect("design").report)
        .collect();
    let stage = |f: &dyn Fn(&eoshape::DesignReport) -> f64| median(runs.iter().map(f).collect());
    eprintln!(
        "{name} (M = {}): median stages ms: target {:.2}, modes+sums {:.2}, synthesis {:.2}, evaluate {:.2}, total {:.2}",
        runs[0].modes,
        stage(&|r| r.timings_ms.target),
        stage(&|r| r.timings_ms.gram),
        stage(&|r| r.timings_ms.solve),
        stage(&|r| r.timings_ms.evaluate),
        stage(&|r| r.timings_ms.total),
    );
}

fn bench_spectral_scale(c: &mut Criterion) {
    let step = step_channel();
    let s128 = DesignSettings::default().grid(PatchGrid::square(128));
    stage_line("spectral step channel D=128", &step, &s128, 10);
    let big = generated(1536);
    let s1024 = DesignSettings::default().grid(PatchGrid::square(1024));
    stage_line("spectral 1536^2 image D=1024", &big, &s1024, 3);
    let mut g = c.benchmark_group("spectral-scale");
    g.sample_size(10);
    g.bench_function("step channel D=128 (auto modes)", |b| {
        b.iter(|| design(black_box(&step), black_box(&s128)).expect("design"));
    });
    g.measurement_time(Duration::from_secs(20));
    g.bench_function("1536x1536 image D=1024 (auto modes)", |b| {
        b.iter(|| design(black_box(&big), black_box(&s1024)).expect("design"));
    });
    g.finish();
}

fn bench_design(c: &mut Criterion) {
    let target = step_channel();
    let settings = DesignSettings::default().grid(PatchGrid::square(28));
    let gauge = settings.clone().method(eoshape::Method::Gauge);
    // per-stage medians from the library's own stage timers
    stage_line("step channel D=28", &target, &settings, 60);
    // the paper's route at the dense route's mode count (as in earlier sessions' runs)
    let modes = design(&target, &gauge).expect("design").report.modes;
    let mut g = c.benchmark_group("step-channel-D28");
    g.bench_function("design, spectral (default, auto modes)", |b| {
        b.iter(|| design(black_box(&target), black_box(&settings)).expect("design"));
    });
    // the extremes of the design: on the render grid's nodes (what the report gave
    // before) against Newton on the modal series from the grid's best nodes
    let d = design(&target, &settings).expect("design");
    g.bench_function("extremes on the render grid's nodes (baseline)", |b| {
        b.iter(|| (black_box(&d.rendered).max(), black_box(&d.rendered).min()));
    });
    g.bench_function("extremes on the modal series", |b| {
        b.iter(|| black_box(&d.deformation).extremes(black_box(&d.rendered)));
    });
    g.bench_function("design, gauge (dense Gram, auto modes)", |b| {
        b.iter(|| design(black_box(&target), black_box(&gauge)).expect("design"));
    });
    let basis = ModalBasis {
        membrane: settings.membrane,
        modes_x: modes,
        modes_y: modes,
        lambda: 0.0,
        time: None,
    };
    g.sample_size(10);
    g.measurement_time(Duration::from_secs(30));
    g.bench_function("paper route: A and b by quadrature on 281x281", |b| {
        b.iter(|| quadrature_gram(&settings.grid, black_box(&basis), &target, 281));
    });
    g.finish();
}

fn bench_bounded(c: &mut Criterion) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("targets/step-channel.toml");
    let scene = eoshape::Scene::from_path(&path).expect("shipped scene");
    let target = step_channel();
    let r = eoshape::design_scene(&scene, &target)
        .expect("bounded")
        .report;
    eprintln!(
        "bounded step channel D=28: rel error {:.4} (unbounded {:.4}), {} patches at a bound, {} QP iterations, {:?}",
        r.rel_l2_error, r.unbounded_rel_l2_error, r.bounds_active, r.solver.iterations, r.solver.route
    );
    let mut g = c.benchmark_group("step-channel-D28-bounded");
    g.sample_size(20);
    g.measurement_time(Duration::from_secs(15));
    g.bench_function(
        "design_scene (active set + clarabel on the free patches)",
        |b| {
            b.iter(|| {
                eoshape::design_scene(black_box(&scene), black_box(&target)).expect("bounded")
            });
        },
    );
    // baseline: clarabel on the full 784-unknown QP
    let full = eoshape::BoundedSettings::default().active_set(false);
    g.bench_function("design_scene, full QP to clarabel (baseline)", |b| {
        b.iter(|| {
            eoshape::design_scene_with(black_box(&scene), black_box(&target), &full)
                .expect("bounded")
        });
    });
    // the same device with a neighbour limit of 4000 V/m: the splitting route, against
    // clarabel on the whole reduced problem (the conic route) as the baseline
    let mut limited = scene.clone();
    limited.actuation.neighbour_max = Some(4000.0);
    g.bench_function("design_scene with neighbour_max (splitting route)", |b| {
        b.iter(|| eoshape::design_scene(black_box(&limited), black_box(&target)).expect("bounded"));
    });
    let dense = eoshape::BoundedSettings::default().route(eoshape::RouteChoice::Dense);
    g.bench_function(
        "design_scene with neighbour_max (conic route, baseline)",
        |b| {
            b.iter(|| {
                eoshape::design_scene_with(black_box(&limited), black_box(&target), &dense)
                    .expect("bounded")
            });
        },
    );
    g.bench_function("unbounded design of the same scene", |b| {
        let sc = scene.scaling();
        let s = DesignSettings::default()
            .grid(PatchGrid::square(28))
            .lambda(sc.lambda)
            .membrane(sc.membrane);
        b.iter(|| design(black_box(&target), black_box(&s)).expect("design"));
    });
    g.finish();
    // 16 384 patches, the field bounds binding on most, and the neighbour limit
    let mut big = limited.clone();
    big.actuation.resolution = eoshape::ResolutionSpec::Square(128);
    let r = eoshape::design_scene(&big, &target).expect("D=128").report;
    eprintln!(
        "step channel D=128 with neighbour_max: rel error {:.6}, {:?}, objective {:.10e}, gap {:.2e} ({:.1e} of it), {} at a bound, {} neighbour pairs at the limit",
        r.rel_l2_error,
        r.solver.route,
        r.solver.objective,
        r.solver.optimality_gap,
        r.solver.optimality_gap / r.solver.objective,
        r.bounds_active,
        r.solver.active.neighbour
    );
    let mut g = c.benchmark_group("step-channel-D128-bounded");
    g.sample_size(10);
    g.measurement_time(Duration::from_secs(40));
    g.bench_function("design_scene with neighbour_max (splitting route)", |b| {
        b.iter(|| eoshape::design_scene(black_box(&big), black_box(&target)).expect("bounded"));
    });
    g.finish();
}

fn bench_methods(c: &mut Criterion) {
    let target = step_channel();
    let mut g = c.benchmark_group("step-channel-D28-methods");
    g.sample_size(10);
    g.measurement_time(Duration::from_secs(10));
    for lambda in [0.0, 10.0] {
        for method in [eoshape::Method::Gauge, eoshape::Method::Orthogonal] {
            let s = DesignSettings::default()
                .grid(PatchGrid::square(28))
                .lambda(lambda)
                .method(method);
            g.bench_function(format!("{} lambda={lambda}", method.name()), |b| {
                b.iter(|| design(black_box(&target), black_box(&s)).expect("design"));
            });
        }
    }
    g.finish();
}

fn bench_sweep(c: &mut Criterion) {
    let target = step_channel();
    let settings = eoshape::SweepSettings::default().resolutions((2..=32).collect());
    let mut g = c.benchmark_group("step-channel-sweep");
    g.sample_size(10);
    g.measurement_time(Duration::from_secs(15));
    g.bench_function("sweep D=2..32, auto modes, with charts", |b| {
        b.iter(|| {
            let s = eoshape::sweep(black_box(&target), &settings, &|| {}).expect("sweep");
            black_box(s.charts().expect("charts"))
        });
    });
    g.finish();
}

/// The weighted (masked) design of the step channel at D = 128 with the shipped weight
/// (right third don't care, top rows half weight), against the unweighted design of the
/// same target in the same run.
fn bench_weighted(c: &mut Criterion) {
    let step = step_channel();
    let weight_path = Path::new(env!("CARGO_MANIFEST_DIR")).join("targets/step-channel-weight.pgm");
    let weight = eoshape::Weight::open(&weight_path.to_string_lossy()).expect("shipped weight");
    let plain = DesignSettings::default().grid(PatchGrid::square(128));
    let weighted = plain.clone().weight(Some(weight));
    let r = design(&step, &weighted).expect("weighted design").report;
    if let Some(w) = &r.weighted {
        eprintln!(
            "weighted D=128 (M = {}): error {:.9} (+- {:.1e}), unweighted design's {:.9}; {:?} CG iterations, {:?} corrections, gap {:.1e}, nodes {:?}",
            r.modes,
            w.weighted_rel_l2_error,
            w.weighted_error_uncertainty.unwrap_or(f64::NAN),
            w.unweighted_design_weighted_error,
            w.iterations,
            w.refinements,
            w.gap_estimate.unwrap_or(f64::NAN),
            w.quadrature_nodes
        );
    }
    let mut g = c.benchmark_group("weighted");
    g.sample_size(10);
    g.bench_function("step channel D=128, masked (auto modes)", |b| {
        b.iter(|| design(black_box(&step), black_box(&weighted)).expect("design"));
    });
    g.bench_function("step channel D=128, unweighted (baseline)", |b| {
        b.iter(|| design(black_box(&step), black_box(&plain)).expect("design"));
    });
    g.finish();
}

/// One group of weighted step-channel designs (the shipped weight) under `limits`: each
/// case a name, a resolution and a route; the route, objective, gap and account of each
/// printed from one run first.
fn weighted_group(
    c: &mut Criterion,
    group: &str,
    limits: &eoshape::Constraints,
    cases: &[(&str, usize, eoshape::RouteChoice)],
) {
    let step = step_channel();
    let weight_path = Path::new(env!("CARGO_MANIFEST_DIR")).join("targets/step-channel-weight.pgm");
    let weight = eoshape::Weight::open(&weight_path.to_string_lossy()).expect("shipped weight");
    let settings: Vec<(&str, DesignSettings)> = cases
        .iter()
        .map(|(name, d, route)| {
            let s = DesignSettings::default();
            let qp = s.qp.clone().route(*route);
            let s = s
                .grid(PatchGrid::square(*d))
                .weight(Some(weight.clone()))
                .constraints(limits.clone())
                .qp(qp);
            (*name, s)
        })
        .collect();
    for (name, s) in &settings {
        let r = design(&step, s)
            .expect("weighted constrained design")
            .report;
        if let Some(c) = &r.constraints {
            eprintln!(
                "{name}: route {:?}, objective {:.12}, gap {:.1e}, {:?} {:?}",
                c.route,
                c.objective,
                c.optimality_gap,
                c.detail.weighted_active_set(),
                c.detail.splitting()
            );
        }
    }
    let mut g = c.benchmark_group(group);
    g.sample_size(10);
    for (name, s) in &settings {
        g.bench_function(*name, |b| {
            b.iter(|| design(black_box(&step), black_box(s)).expect("design"));
        });
    }
    g.finish();
}

/// Bounds on the weighted design (|a| <= 30): the weighted active-set route at D = 64
/// against the dense route in the same run, and at D = 128, where the dense route does not
/// fit.
fn bench_weighted_bounded(c: &mut Criterion) {
    use eoshape::RouteChoice::{Auto, Dense};
    weighted_group(
        c,
        "weighted-bounded",
        &eoshape::Constraints::default().amplitude_max(Some(30.0)),
        &[
            ("D=64, weighted active set", 64, Auto),
            ("D=64, dense (baseline)", 64, Dense),
            ("D=128, weighted active set", 128, Auto),
        ],
    );
}

/// A weighted design with a neighbour limit (|a| <= 30, 5 between neighbours): the
/// splitting route on the weighted objective at D = 48 against the dense conic route in the
/// same run, and at D = 128, where the dense routes do not fit.
fn bench_weighted_limited(c: &mut Criterion) {
    use eoshape::RouteChoice::{Auto, Dense};
    weighted_group(
        c,
        "weighted-limited",
        &eoshape::Constraints::default()
            .amplitude_max(Some(30.0))
            .neighbour_max(Some(5.0)),
        &[
            ("D=48, splitting", 48, Auto),
            ("D=48, dense conic (baseline)", 48, Dense),
            ("D=128, splitting", 128, Auto),
        ],
    );
}

criterion_group!(
    benches,
    bench_design,
    bench_weighted,
    bench_weighted_bounded,
    bench_weighted_limited,
    bench_spectral_scale,
    bench_bounded,
    bench_methods,
    bench_sweep
);
criterion_main!(benches);
