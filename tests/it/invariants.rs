//! Invariants of the forward model and the design: linearity, gauge invariance, symmetry,
//! and the minimum-norm property, over seeded random inputs (proptest).

use eoshape::{design, patch_response, DesignSettings, Membrane, ModalBasis, PatchGrid, Target};
use proptest::prelude::*;

fn basis(m: usize, lambda: f64, time: Option<f64>) -> ModalBasis {
    ModalBasis {
        membrane: Membrane::default(),
        modes_x: m,
        modes_y: m,
        lambda,
        time,
    }
}

fn grid_patches(grid: &PatchGrid) -> Vec<eoshape::Patch> {
    let m = Membrane::default();
    (0..grid.ny)
        .flat_map(|q| (0..grid.nx).map(move |p| (p, q)))
        .map(|(p, q)| grid.patch(&m, p, q))
        .collect()
}

fn max_abs(m: &faer::Mat<f64>) -> f64 {
    let mut r = 0.0f64;
    for j in 0..m.ncols() {
        for i in 0..m.nrows() {
            r = r.max(m[(i, j)].abs());
        }
    }
    r
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, rng_seed: proptest::test_runner::RngSeed::Fixed(7), ..ProptestConfig::default() })]

    #[test]
    fn response_is_linear_in_the_amplitudes(
        a in proptest::collection::vec(-5.0f64..5.0, 12),
        b in proptest::collection::vec(-5.0f64..5.0, 12),
        alpha in -3.0f64..3.0,
        lambda in 0.0f64..10.0,
    ) {
        let grid = PatchGrid::new(4, 3);
        let patches = grid_patches(&grid);
        let bs = basis(20, lambda, None);
        let combo: Vec<f64> = a.iter().zip(&b).map(|(x, y)| alpha * x + y).collect();
        let lhs = patch_response(&bs, &patches, &combo);
        let ra = patch_response(&bs, &patches, &a);
        let rb = patch_response(&bs, &patches, &b);
        let mut rhs = ra.clone();
        for j in 0..rhs.ncols() { for i in 0..rhs.nrows() { rhs[(i, j)] = alpha * ra[(i, j)] + rb[(i, j)]; } }
        let diff = &lhs - &rhs;
        prop_assert!(max_abs(&diff) <= 1e-12 * (1.0 + max_abs(&rhs)));
    }

    #[test]
    fn a_constant_added_along_an_x_row_changes_no_deformation(
        a in proptest::collection::vec(-5.0f64..5.0, 15),
        shift in proptest::collection::vec(-100.0f64..100.0, 3),
        lambda in 0.0f64..10.0,
        time in proptest::option::of(0.001f64..2.0),
    ) {
        let grid = PatchGrid::new(5, 3);
        let patches = grid_patches(&grid);
        let bs = basis(30, lambda, time);
        let shifted: Vec<f64> = a.iter().enumerate().map(|(i, v)| v + shift[i / 5]).collect();
        let d0 = patch_response(&bs, &patches, &a);
        let d1 = patch_response(&bs, &patches, &shifted);
        let diff = &d1 - &d0;
        // the gauge cancels exactly up to rounding of terms of size |shift|
        prop_assert!(max_abs(&diff) <= 1e-12 * 100.0, "moved by {}", max_abs(&diff));
    }

    #[test]
    fn mirroring_the_patches_in_x_mirrors_the_deformation_with_opposite_sign(
        a in proptest::collection::vec(-5.0f64..5.0, 9),
    ) {
        // f -> -f(pi - x) maps d(x, y) -> d(pi - x, y): coefficients c_mn -> (-1)^(m+1) c_mn.
        let grid = PatchGrid::square(3);
        let patches = grid_patches(&grid);
        let bs = basis(16, 0.5, None);
        let mirrored: Vec<f64> = (0..9).map(|i| { let (p, q) = (i % 3, i / 3); -a[q * 3 + (2 - p)] }).collect();
        let d0 = patch_response(&bs, &patches, &a);
        let d1 = patch_response(&bs, &patches, &mirrored);
        for j in 0..16 { for i in 0..16 {
            let sign = if i % 2 == 0 { 1.0 } else { -1.0 };
            prop_assert!((d1[(i, j)] - sign * d0[(i, j)]).abs() <= 1e-13);
        } }
    }
}

#[test]
fn minimum_norm_amplitudes_sum_to_zero_along_every_x_row() {
    let step = Target::from_image_path(
        &std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("targets/step-channel.png"),
        false,
    )
    .expect("shipped target");
    for (target, d) in [(Target::Bump, 7), (step, 14)] {
        let s = DesignSettings::default().grid(PatchGrid::square(d));
        let g = design(&target, &s).expect("design");
        let scale = g.amplitudes.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        for q in 0..d {
            let row: f64 = (0..d).map(|p| g.amplitude(p, q)).sum();
            assert!(
                row.abs() <= 1e-12 * scale * d as f64,
                "row {q} sums to {row}"
            );
        }
    }
}

#[test]
fn rectangular_grids_and_membranes_are_supported() {
    // A 2:1 membrane with a 6 x 3 grid: the gauge is one constant per x-row of 6 patches.
    let s = DesignSettings::default()
        .grid(PatchGrid::new(6, 3))
        .membrane(Membrane {
            length: 2.0 * std::f64::consts::PI,
            width: std::f64::consts::PI,
        });
    let g = design(&Target::Bump, &s).expect("design");
    assert_eq!(g.report.rank, 15);
    assert!(g.report.rel_l2_error < 0.2, "{}", g.report.rel_l2_error);
    assert!((g.report.max - 1.0).abs() < 0.1, "{}", g.report.max);
}
