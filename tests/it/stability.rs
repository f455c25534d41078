//! The stability study and its outputs.

use eoshape::{stability, StabilitySettings, Target};

#[test]
fn study_has_every_point_and_marks_failures() {
    let s = StabilitySettings::default()
        .resolutions(vec![4, 8])
        .lambdas(vec![0.0, 10.0]);
    let study = stability(&Target::Bump, &s).expect("study");
    assert_eq!(study.rows.len(), 2 * 2 * 6);
    for r in &study.rows {
        if r.method == "orthogonal" {
            // the QR route solves the reference's own problem: same amplitudes
            assert!(r.amplitude_deviation < 1e-6, "{r:?}");
        }
        if r.method == "spectral" {
            assert_eq!(r.status, eoshape::StabilityStatus::Ok, "{r:?}");
            assert!(r.excess_error.abs() <= 1e-3, "{r:?}");
        }
        if r.method == "normal" {
            assert_eq!(r.status, eoshape::StabilityStatus::Breakdown);
        }
        if r.method == "orthogonal" {
            assert_eq!(r.status, eoshape::StabilityStatus::Ok, "{r:?}");
            assert!(r.excess_error <= 0.01);
        }
        assert!(r.best_rel_l2_error.is_finite() && r.best_rel_l2_error > 0.0);
    }
    let csv = study.csv();
    assert_eq!(csv.lines().count(), 1 + study.rows.len());
    let png = image::load_from_memory(&study.chart_png().expect("png")).expect("decodes");
    assert_eq!((png.width(), png.height()), (1200, 900));
    let rgb = png.to_rgb8();
    let mut colours: Vec<[u8; 3]> = rgb.pixels().map(|p| p.0).collect();
    colours.sort_unstable();
    colours.dedup();
    assert!(colours.len() > 8, "chart looks blank");
    let svg = study.chart_svg().expect("svg");
    assert!(svg.starts_with("<svg") && svg.contains("<text") && svg.contains("orthogonal"));
}

#[test]
fn bad_study_settings_are_errors() {
    let s = StabilitySettings::default().methods(vec![]);
    assert!(stability(&Target::Bump, &s).is_err());
    let s = StabilitySettings::default().resolutions(vec![1]);
    assert!(stability(&Target::Bump, &s).is_err());
    for bad in ["0..4", "8..2", "a"] {
        assert!(eoshape::parse_resolutions(bad).is_err(), "{bad}");
    }
}
