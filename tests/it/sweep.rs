//! Resolution sweeps: one row per combination, error falling with D, valid charts.

use eoshape::{sweep, Method, Modes, SweepSettings, Target};

#[test]
fn one_finite_row_per_combination_and_error_falls_for_the_bump() {
    let s = SweepSettings::default()
        .resolutions(vec![2, 4, 6, 8])
        .modes(vec![Modes::default(), Modes::Fixed(40)])
        .lambdas(vec![0.0, 1.0])
        .methods(vec![Method::Gauge, Method::Orthogonal]);
    let out = sweep(&Target::Bump, &s, &|| {}).expect("sweep");
    assert_eq!(out.rows.len(), 4 * 2 * 2 * 2);
    for r in &out.rows {
        for v in [
            r.rel_l2_error,
            r.max,
            r.min,
            r.amplitude_min,
            r.amplitude_max,
            r.compute_ms,
        ] {
            assert!(v.is_finite(), "{r:?}");
        }
    }
    for (l, m, setting) in [(0.0_f64, "gauge", "auto"), (1.0, "orthogonal", "40")] {
        let mut errs: Vec<(usize, f64)> = out
            .rows
            .iter()
            .filter(|r| {
                r.lambda.to_bits() == l.to_bits() && r.method == m && r.modes_setting == setting
            })
            .map(|r| (r.resolution, r.rel_l2_error))
            .collect();
        errs.sort_by_key(|e| e.0);
        for w in errs.windows(2) {
            assert!(w[1].1 < w[0].1, "{errs:?}");
        }
    }
    assert_eq!(out.csv().lines().count(), 1 + out.rows.len());
    let coarsest = out.coarsest(0.01);
    assert!(
        coarsest.iter().all(|c| c.3 == Some(6) || c.3 == Some(8)),
        "{coarsest:?}"
    );
}

#[test]
fn every_chart_is_a_valid_png_and_svg_with_content() {
    let s = SweepSettings::default().resolutions(vec![2, 4, 6]);
    let out = sweep(&Target::Bump, &s, &|| {}).expect("sweep");
    let charts = out.charts().expect("charts");
    let names: Vec<&str> = charts.iter().map(|c| c.0.as_str()).collect();
    for n in ["error", "speed-accuracy", "modes"] {
        assert!(
            names.contains(&format!("{n}.png").as_str())
                && names.contains(&format!("{n}.svg").as_str())
        );
    }
    for (name, bytes) in &charts {
        if std::path::Path::new(name).extension() == Some("png".as_ref()) {
            let img = image::load_from_memory(bytes).expect("png decodes");
            let size = match name.as_str() {
                "error.png" => (1400, 600),
                _ => (900, 650),
            };
            assert_eq!((img.width(), img.height()), size, "{name}");
            let mut colours: Vec<[u8; 3]> = img.to_rgb8().pixels().map(|p| p.0).collect();
            colours.sort_unstable();
            colours.dedup();
            assert!(colours.len() > 8, "{name} looks blank");
        } else {
            let text = String::from_utf8(bytes.clone()).expect("utf8");
            assert!(text.starts_with("<svg") && text.contains("<text"), "{name}");
            let size = match name.as_str() {
                "error.svg" => "width=\"1400\" height=\"600\"",
                _ => "width=\"900\" height=\"650\"",
            };
            assert!(
                text[..200.min(text.len())].contains(size),
                "{name}: {}",
                &text[..120.min(text.len())]
            );
        }
    }
}
