//! The spectral design: the structure it rests on (the Gram matrix is diagonal in a
//! DCT-II x DST-II basis), its agreement with the dense QR route, the gauge, and scale.

use eoshape::{
    design, patch_response, DesignSettings, Membrane, Method, ModalBasis, Modes, PatchGrid, Target,
};
use proptest::prelude::*;
use std::f64::consts::PI;

pub(crate) fn rect() -> Membrane {
    Membrane {
        length: 2.0,
        width: 1.3,
    }
}

/// A deterministic, signed, non-separable test image.
pub(crate) fn image(w: usize, h: usize, seed: usize) -> Target {
    let values = (0..w * h)
        .map(|i| (((i + seed) * 7919 + 17 * seed) % 211) as f64 / 105.0 - 0.6)
        .collect();
    Target::from_pixels(w, h, values).expect("image")
}

fn max_abs(v: &[f64]) -> f64 {
    v.iter().fold(0.0f64, |a, x| a.max(x.abs()))
}

/// $V^\top A V$ for the dense Gram matrix $A$ (from the public forward model) and the
/// columns $v_{jl}(p, q) = \cos(j\theta_p)\sin(l\varphi_q)$.
pub(crate) fn transformed_gram(grid: &PatchGrid, basis: &ModalBasis) -> Vec<Vec<f64>> {
    let (dx, dy) = (grid.nx, grid.ny);
    let patches: Vec<_> = (0..dy)
        .flat_map(|q| (0..dx).map(move |p| (p, q)))
        .map(|(p, q)| grid.patch(&basis.membrane, p, q))
        .collect();
    let parseval = basis.membrane.length * basis.membrane.width / 4.0;
    // responses of each basis vector v_jl directly (linearity of the forward model)
    let responses: Vec<Vec<f64>> = (1..=dy)
        .flat_map(|l| (0..dx).map(move |j| (j, l)))
        .map(|(j, l)| {
            let a: Vec<f64> = (0..dy)
                .flat_map(|q| (0..dx).map(move |p| (p, q)))
                .map(|(p, q)| {
                    let th = (2 * p + 1) as f64 * PI / (2.0 * dx as f64);
                    let ph = (2 * q + 1) as f64 * PI / (2.0 * dy as f64);
                    (j as f64 * th).cos() * (l as f64 * ph).sin()
                })
                .collect();
            let c = patch_response(basis, &patches, &a);
            (0..c.ncols())
                .flat_map(|n| (0..c.nrows()).map(move |m| (m, n)))
                .map(|(m, n)| c[(m, n)])
                .collect()
        })
        .collect();
    responses
        .iter()
        .map(|ri| {
            responses
                .iter()
                .map(|rj| parseval * ri.iter().zip(rj).map(|(a, b)| a * b).sum::<f64>())
                .collect()
        })
        .collect()
}

#[test]
fn the_gram_matrix_is_diagonal_in_the_dct_dst_basis_and_spectral_equals_orthogonal() {
    for (dx, dy) in [(4usize, 4usize), (7, 5), (12, 12)] {
        let grid = PatchGrid::new(dx, dy);
        let m = 3 * dx.max(dy);
        for lambda in [0.0, 1e-3, 10.0] {
            for time in [None, Some(0.05)] {
                let basis = ModalBasis {
                    membrane: rect(),
                    modes_x: m,
                    modes_y: m,
                    lambda,
                    time,
                };
                let g = transformed_gram(&grid, &basis);
                let diag = (0..g.len()).map(|i| g[i][i]).fold(0.0f64, f64::max);
                let mut off = 0.0f64;
                for (i, row) in g.iter().enumerate() {
                    for (k, v) in row.iter().enumerate() {
                        if i != k {
                            off = off.max(v.abs());
                        }
                    }
                    // the j = 0 column (the gauge) drives nothing
                    if i % dx == 0 {
                        assert!(
                            row[i].abs() <= 1e-12 * diag,
                            "gauge class {i}: {:e}",
                            row[i]
                        );
                    }
                }
                assert!(
                    off <= 1e-12 * diag,
                    "{dx}x{dy} lambda={lambda} t={time:?}: off-diagonal {:e} of {diag:e}",
                    off / diag
                );

                let target = image(9, 7, dx + dy);
                let run = |method| {
                    let s = DesignSettings::default()
                        .grid(grid)
                        .modes(Modes::Fixed(m))
                        .lambda(lambda)
                        .time(time)
                        .method(method)
                        .membrane(rect());
                    design(&target, &s).expect("design")
                };
                let sp = run(Method::Spectral);
                let or = run(Method::Orthogonal);
                let scale = max_abs(&or.amplitudes);
                let dev = crate::common::max_abs_diff(&sp.amplitudes, &or.amplitudes);
                assert!(
                    dev <= 1e-8 * scale,
                    "{dx}x{dy} lambda={lambda} t={time:?}: amplitudes differ by {:e} of max",
                    dev / scale
                );
                let (es, eo) = (sp.report.rel_l2_error, or.report.rel_l2_error);
                assert!(
                    (es - eo).abs() <= 1e-10 * eo,
                    "{dx}x{dy} lambda={lambda} t={time:?}: error {es} vs {eo}"
                );
                assert_eq!(sp.report.rank, grid.gauge_free_dim());
                // (a target of another aspect than the 2 x 1.3 membrane is stretched, and at
                // lambda = 10 its amplitudes pass 10^3 times the broadest mode's slip: the
                // design says so, and nothing else)
                assert!(
                    sp.report
                        .warnings
                        .iter()
                        .all(|w| w.contains("stretched") || w.contains("nearly cancelling")),
                    "{:?}",
                    sp.report.warnings
                );
            }
        }
    }
}

#[test]
fn the_spectral_condition_is_the_exact_condition_of_the_reduced_gram() {
    // The eigenvalues of the gauge-reduced Gram matrix, from the dense matrix, against the
    // closed form the spectral solve reports.
    let grid = PatchGrid::new(5, 4);
    let basis = ModalBasis {
        membrane: rect(),
        modes_x: 15,
        modes_y: 15,
        lambda: 1e-3,
        time: None,
    };
    let patches: Vec<_> = (0..4)
        .flat_map(|q| (0..5).map(move |p| (p, q)))
        .map(|(p, q)| grid.patch(&basis.membrane, p, q))
        .collect();
    let parseval = 2.0 * 1.3 / 4.0;
    let cols: Vec<Vec<f64>> = (0..20)
        .map(|i| {
            let mut a = vec![0.0; 20];
            a[i] = 1.0;
            let c = patch_response(&basis, &patches, &a);
            (0..15)
                .flat_map(|n| (0..15).map(move |m| (m, n)))
                .map(|(m, n)| c[(m, n)])
                .collect()
        })
        .collect();
    let a = faer::Mat::from_fn(20, 20, |i, j| {
        parseval
            * cols[i]
                .iter()
                .zip(&cols[j])
                .map(|(x, y)| x * y)
                .sum::<f64>()
    });
    let mut ev: Vec<f64> = a
        .self_adjoint_eigenvalues(faer::Side::Lower)
        .expect("evd")
        .into_iter()
        .collect();
    ev.sort_by(f64::total_cmp);
    // four gauge directions, then the 16 positive ones
    let top = ev[19];
    assert!(ev[..4].iter().all(|v| v.abs() < 1e-12 * top));
    let exact = top / ev[4];
    let s = DesignSettings::default()
        .grid(grid)
        .modes(Modes::Fixed(15))
        .lambda(1e-3)
        .membrane(rect());
    let d = design(&image(6, 6, 3), &s).expect("design");
    let reported = d.report.condition_estimate.expect("condition");
    assert!(
        (reported - exact).abs() <= 1e-6 * exact,
        "{reported:e} vs {exact:e}"
    );
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, rng_seed: proptest::test_runner::RngSeed::Fixed(10), ..ProptestConfig::default() })]

    /// Over random uniform grids, membranes and targets: every x-row of the spectral
    /// design sums to zero (the minimum-norm gauge), a constant added along an x-row
    /// changes no deformation, and the design equals the dense QR route's.
    #[test]
    fn spectral_designs_are_gauge_free_and_equal_the_qr_route(
        dx in 2usize..10,
        dy in 1usize..9,
        w in 1usize..13,
        h in 1usize..13,
        seed in 0usize..1000,
        lambda in prop_oneof![Just(0.0), 1e-4f64..20.0],
        lx in 0.5f64..4.0,
        ly in 0.5f64..4.0,
    ) {
        let membrane = Membrane { length: lx, width: ly };
        let grid = PatchGrid::new(dx, dy);
        let target = image(w, h, seed);
        prop_assume!(target.norm_sq(&membrane) > 0.0);
        let m = 2 * dx.max(dy) + 3;
        let run = |method| {
            let s = DesignSettings::default().grid(grid).modes(Modes::Fixed(m)).lambda(lambda).method(method).membrane(membrane);
            design(&target, &s).expect("design")
        };
        let sp = run(Method::Spectral);
        let scale = max_abs(&sp.amplitudes).max(f64::MIN_POSITIVE);
        for q in 0..dy {
            let row: f64 = (0..dx).map(|p| sp.amplitude(p, q)).sum();
            prop_assert!(row.abs() <= 1e-12 * scale * dx as f64, "row {q} sums to {row:e}");
        }
        let basis = ModalBasis { membrane, modes_x: m, modes_y: m, lambda, time: None };
        let patches: Vec<_> = (0..dy)
            .flat_map(|q| (0..dx).map(move |p| (p, q)))
            .map(|(p, q)| grid.patch(&membrane, p, q))
            .collect();
        let shifted: Vec<f64> = sp
            .amplitudes
            .iter()
            .enumerate()
            .map(|(i, a)| a + (i / dx) as f64 * scale)
            .collect();
        let d0 = patch_response(&basis, &patches, &sp.amplitudes);
        let d1 = patch_response(&basis, &patches, &shifted);
        let dscale = d0.norm_max().max(f64::MIN_POSITIVE);
        prop_assert!((&d0 - &d1).norm_max() <= 1e-9 * dscale * (dy as f64 + 1.0));
        let or = run(Method::Orthogonal);
        let dev = crate::common::max_abs_diff(&sp.amplitudes, &or.amplitudes);
        prop_assert!(dev <= 1e-7 * scale, "amplitudes differ by {:e} of max", dev / scale);
        let (es, eo) = (sp.report.rel_l2_error, or.report.rel_l2_error);
        prop_assert!((es - eo).abs() <= 1e-9 * eo.max(1e-12), "{es} vs {eo}");
    }
}

#[test]
fn auto_modes_meet_their_bounds_and_approach_the_converged_error() {
    let target =
        Target::from_image_path(&crate::common::repo_path("targets/step-channel.png"), false)
            .expect("target");
    for lambda in [0.0, 10.0] {
        let s = DesignSettings::default()
            .grid(PatchGrid::square(28))
            .lambda(lambda);
        let d = design(&target, &s).expect("design");
        let r = &d.report;
        assert_eq!(r.method, "spectral");
        assert_eq!(r.modes, r.evaluation_modes);
        assert!(r.gram_tail.expect("bound") <= 1e-6 && r.rhs_tail.expect("bound") <= 1e-6);
        // four times the modes: the error moves by far less than the tolerance
        let fine = design(&target, &s.clone().modes(Modes::Fixed(4 * r.modes))).expect("design");
        let moved = (fine.report.rel_l2_error - r.rel_l2_error).abs() / r.rel_l2_error;
        assert!(moved < 1e-6, "lambda={lambda}: moved {moved:e}");
    }
}

#[test]
fn a_million_patch_grid_is_refused_by_dense_methods_before_it_allocates() {
    let s = DesignSettings::default()
        .grid(PatchGrid::square(256))
        .method(Method::Gauge);
    let t0 = std::time::Instant::now();
    // the gauge-reduced Gram matrix at D = 256 alone is (255 * 256)^2 doubles = 34 GB
    let err = design(&Target::Bump, &s).expect_err("too large");
    let msg = err.to_string();
    assert!(
        msg.contains("too large") && msg.contains("resolution"),
        "{msg}"
    );
    assert!(t0.elapsed().as_secs_f64() < 5.0);
}

/// $\int_0^\pi b(x)\sin(mx)\,dx$ of the bump's factor $b = (2/\pi)^6x^3(\pi-x)^3$, in
/// closed form by parts (written here apart from the library's): $P = x^3(\pi-x)^3$ has
/// $P = P'' = 0$ at both ends, $P'''' = -72\pi^2$ there and $P^{(6)} = -720$, so the
/// integral is $(2/\pi)^6(1 - (-1)^m)(1440/m^7 - 144\pi^2/m^5)/2\cdot 2$: zero for even $m$.
fn bump_integral(m: usize) -> f64 {
    if m % 2 == 0 {
        return 0.0;
    }
    let k = m as f64;
    (2.0 / PI).powi(6) * (1440.0 / k.powi(7) - 144.0 * PI * PI / k.powi(5))
}

/// The bump's reported error is its direct residual: the design's amplitudes driven through
/// the forward model (patch responses, not the spectral classes) to more modes than the
/// design used, against the target's coefficients from the closed form above, plus the
/// target's energy beyond those modes summed term by term (no subtraction from its norm).
/// Before the target's tail was summed directly, the report was off by 3e-9 (relative) at
/// D = 8, 2.1e-4 at D = 28 and 22 % at D = 64, where the error squared (1.7e-13) is at the
/// rounding of $\|t\|^2 - \sum t^2$; now by 3e-10, 6e-11 and 3e-11. What is left is the
/// design's own deformation beyond its modes, which the report leaves out, so the tolerance
/// is 2e-9, not rounding.
#[test]
fn the_bumps_reported_error_is_its_direct_residual() {
    // one-axis sums of I(m)^2: over 1..=k, and beyond k (terms fall like m^-10)
    let head = |k: usize| -> f64 { (1..=k).map(|m| bump_integral(m).powi(2)).sum() };
    let beyond = |k: usize| -> f64 { (k + 1..=k + 64 * k).map(|m| bump_integral(m).powi(2)).sum() };
    for d in [8usize, 28, 64] {
        let grid = PatchGrid::square(d);
        let des = design(&Target::Bump, &DesignSettings::default().grid(grid)).unwrap();
        let m = Membrane::default();
        let k = 1024.max(des.report.modes + 64);
        let patches: Vec<eoshape::Patch> = (0..d)
            .flat_map(|q| (0..d).map(move |p| (p, q)))
            .map(|(p, q)| grid.patch(&m, p, q))
            .collect();
        let set = eoshape::PatchSet::steps(patches, &des.amplitudes).unwrap();
        let mut fs = eoshape::ForwardSettings::default();
        fs.modes = Some(k);
        fs.grid = 33;
        let c = eoshape::forward(&set, &fs).unwrap().deformation.coeffs;
        // t_mn = (4/pi^2) I(m) I(n)
        let ii: Vec<f64> = (1..=k)
            .map(|j| 4.0 / (PI * PI) * bump_integral(j))
            .collect();
        let i1: Vec<f64> = (1..=k).map(bump_integral).collect();
        let mut resid = 0.0;
        for n in 0..k {
            for mm in 0..k {
                resid += (c[(mm, n)] - ii[mm] * i1[n]).powi(2);
            }
        }
        let s = 4.0 / (PI * PI);
        let (h, b) = (head(k), beyond(k));
        let tail = s * s * (h * b + b * (h + b));
        let w = PI * PI / 4.0;
        // |t|^2 by Parseval on the same sums: (pi^2/4) s^2 (sum_m I^2)^2
        let norm_sq = w * s * s * (h + b) * (h + b);
        let direct = (w * (resid + tail) / norm_sq).sqrt();
        let reported = des.report.rel_l2_error;
        assert!(
            ((reported - direct) / direct).abs() < 2e-9,
            "D = {d}: reported {reported:e}, direct {direct:e} (M = {}, {k} modes here)",
            des.report.modes
        );
    }
}

/// The largest value of a modal field by sampling alone: the best node of a fine grid, then
/// ever smaller 11 x 11 patterns of point values around the best sample (no derivatives,
/// no Newton), down to spacings where a sample misses the top by $h^2 f''/8 < 10^{-14}$.
fn sampled_max(f: &eoshape::ModalField, sign: f64) -> (f64, f64, f64) {
    let n = 1025;
    let g = f.evaluate(n, n);
    let (lx, ly) = (f.membrane.length, f.membrane.width);
    let (mut bx, mut by, mut best) = (0.0, 0.0, 0.0);
    for iy in 0..n {
        for ix in 0..n {
            let v = sign * g.at(ix, iy);
            if v > best {
                (bx, by, best) = (
                    ix as f64 * lx / (n - 1) as f64,
                    iy as f64 * ly / (n - 1) as f64,
                    v,
                );
            }
        }
    }
    let mut s = lx / (n - 1) as f64;
    while s > 1e-9 * lx {
        let (cx, cy) = (bx, by);
        for j in -5i32..=5 {
            for i in -5i32..=5 {
                let (x, y) = (
                    (cx + f64::from(i) * s).clamp(0.0, lx),
                    (cy + f64::from(j) * s).clamp(0.0, ly),
                );
                let v = sign * f.value_at(x, y);
                if v > best {
                    (bx, by, best) = (x, y, v);
                }
            }
        }
        s *= 0.3;
    }
    (bx, by, sign * best)
}

/// The report's extremes are those of the modal series, not of the render grid's nodes:
/// they agree with a derivative-free search of the series (a 1025² grid, then shrinking
/// patterns of point values) to 1e-9 of the peak, for a smooth target, the step channel
/// (a plateau with ripples) and a signed pixel image, and no node of the fine grid lies
/// beyond them. An extreme below 1e-3 of the peak (the bump's least value, the ringing of
/// the truncated series in a dip narrower than a render cell beside an edge, about 1e-6 of
/// the peak at D = 28) is not sought there, as the documentation says: it is only checked
/// to be the series' value where it is reported, and no less extreme than the grid's.
#[test]
fn the_reported_extremes_are_the_modal_series_extremes() {
    let cases = [
        ("bump", Target::Bump),
        ("step channel", crate::common::step_channel()),
        ("image", image(9, 7, 3)),
    ];
    for (name, target) in &cases {
        for d in [8usize, 28] {
            let des = design(
                target,
                &DesignSettings::default().grid(PatchGrid::square(d)),
            )
            .unwrap();
            let f = &des.deformation;
            let r = &des.report;
            let peak = r.max.abs().max(r.min.abs());
            let fine = f.evaluate(1025, 1025);
            for (sign, got, at, node, grid) in [
                (
                    1.0,
                    r.max,
                    r.deformation_max_at,
                    fine.max(),
                    des.rendered.max(),
                ),
                (
                    -1.0,
                    r.min,
                    r.deformation_min_at,
                    fine.min(),
                    des.rendered.min(),
                ),
            ] {
                let there = f.value_at(at[0], at[1]);
                assert!(
                    (there - got).abs() <= 1e-12 * peak,
                    "{name} D = {d}: the series is {there:e} where {got:e} is reported"
                );
                // (the grid is summed by transforms, the point by a product: rounding apart)
                assert!(
                    sign * got >= sign * grid - 1e-14 * peak,
                    "{name} D = {d}: {got:e} short of the grid's {grid:e}"
                );
                if got.abs() < 1e-3 * peak {
                    continue;
                }
                assert!(
                    sign * node <= sign * got + 1e-12 * peak,
                    "{name} D = {d}: a node at {node:e} beyond the reported {got:e}"
                );
                let (x, y, v) = sampled_max(f, sign);
                assert!(
                    (got - v).abs() <= 1e-9 * peak,
                    "{name} D = {d} sign {sign}: reported {got:e} at {at:?}, sampled {v:e} at ({x}, {y})"
                );
            }
            // the render grid's nodes miss the top by more than rounding: the refinement did work
            if *name == "step channel" && d == 28 {
                assert!(r.max - des.rendered.max() > 1e-4 * peak);
            }
        }
    }
}

/// The default render grid stops at 2049 nodes a side however fine the patches, and
/// `render_points` asks for another.
#[test]
fn the_render_grid_follows_the_pictures_not_the_patches() {
    let s = |d: usize| DesignSettings::default().grid(PatchGrid::square(d));
    assert_eq!(s(8).render_nodes(), 257);
    assert_eq!(s(100).render_nodes(), 401);
    assert_eq!(s(512).render_nodes(), 2049);
    assert_eq!(s(4000).render_nodes(), eoshape::RENDER_NODES_MAX);
    assert_eq!(s(4000).render_points(Some(5000)).render_nodes(), 5000);
    let des = design(&Target::Bump, &s(8).render_points(Some(65))).unwrap();
    assert_eq!((des.rendered.nx, des.rendered.ny), (65, 65));
    assert_eq!(des.report.render_points, 65);
}

/// A coarse render grid does not coarsen the extremes: they are sought from a grid of 4
/// nodes a patch whatever the render (at D = 35 the step channel's maximum, seeded from 2
/// nodes a patch, came out 1.1 % low).
#[test]
fn the_extremes_do_not_follow_a_coarse_render_grid() {
    let step = crate::common::step_channel();
    let s = DesignSettings::default().grid(PatchGrid::square(35));
    let fine = design(&step, &s).unwrap().report;
    let coarse = design(&step, &s.clone().render_points(Some(65)))
        .unwrap()
        .report;
    assert_eq!(coarse.render_points, 65);
    for (a, b) in [(coarse.max, fine.max), (coarse.min, fine.min)] {
        assert!((a - b).abs() <= 1e-12 * fine.max.abs(), "{a} vs {b}");
    }
    assert!(coarse
        .warnings
        .iter()
        .all(|w| !w.contains("grid nodes a patch")));
}
