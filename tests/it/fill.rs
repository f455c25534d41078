//! Electrodes with gaps (fill factor F < 1): the Gram matrix stays diagonal in the DCT-II x
//! DST-II basis, the row constants wake as tiny nearly-gauge classes that the routes hold
//! at zero or, where holding costs more than 1e-3 of the optimum, shrink to the least that
//! come within it, and the forward model stays exact for any amplitudes.

use crate::cli::{eoshape, one_line_error, read_json, s, scratch};
use crate::spectral::{image, rect, transformed_gram};
use crate::time::{mat_rel, random_drive, settings};
use eoshape::spectral::RowConstants;
use eoshape::{
    design, forward_driven, Actuators, DesignSettings, Fill, Method, ModalBasis, Modes, PatchGrid,
};

/// The largest eigenvalue of the row-constant classes over the largest of all, from the
/// transformed dense Gram matrix (whose basis columns have norms $c_js_l$).
fn held_relative_eigenvalue(g: &[Vec<f64>], dx: usize, dy: usize) -> f64 {
    let norm = |i: usize| {
        let (j, l) = (i % dx, i / dx + 1);
        let cj = if j == 0 { dx as f64 } else { 0.5 * dx as f64 };
        let sl = if l == dy { dy as f64 } else { 0.5 * dy as f64 };
        cj * sl
    };
    let ev: Vec<f64> = (0..g.len()).map(|i| g[i][i] / norm(i)).collect();
    let top = ev.iter().copied().fold(0.0f64, f64::max);
    let held = (0..dy).map(|l| ev[l * dx]).fold(0.0f64, f64::max);
    held / top
}

#[test]
fn with_gaps_the_gram_matrix_stays_diagonal_and_the_row_constants_barely_drive() {
    let mut seen = vec![];
    for (fi, f) in [0.8, 0.5].into_iter().enumerate() {
        for (dx, dy) in [(4usize, 4usize), (7, 5), (8, 8)] {
            for (li, lambda) in [0.0, 1e-3].into_iter().enumerate() {
                let grid = PatchGrid::new(dx, dy).with_fill(Fill { x: f, y: 0.9 });
                let m = 5 * dx.max(dy);
                let basis = ModalBasis {
                    membrane: rect(),
                    modes_x: m,
                    modes_y: m,
                    lambda,
                    time: None,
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
                }
                assert!(
                    off <= 1e-12 * diag,
                    "F = {f}, {dx}x{dy}, lambda = {lambda}: off-diagonal {:e} of the largest",
                    off / diag
                );
                // the row constants drive, but next to nothing: full rank, tiny eigenvalues,
                // and the report's closed form is the dense Gram matrix's
                let rel = held_relative_eigenvalue(&g, dx, dy);
                let s = DesignSettings::default()
                    .grid(grid)
                    .modes(Modes::Fixed(m))
                    .lambda(lambda)
                    .membrane(rect());
                let r = design(&image(9, 7, dx), &s).expect("design").report;
                let reported = r.near_gauge.expect("gaps report").relative_eigenvalue;
                assert!(
                    (reported - rel).abs() <= 1e-9 * rel,
                    "F = {f}, {dx}x{dy}, lambda = {lambda}: reported {reported:e}, dense {rel:e}"
                );
                assert!(
                    rel > 0.0 && rel < 1e-3,
                    "F = {f}, {dx}x{dy}, lambda = {lambda}: relative eigenvalue {rel:e}"
                );
                seen.push((fi, dx * dy, li, rel));
            }
        }
    }
    // measured (rect 2 x 1.3, M = 5D, F_y = 0.9): 4.9e-5 at 4x4, 8.2e-7 at 8x8 for F = 0.8
    // and 3.5e-4 at 4x4 for F = 0.5: finer grids and narrower gaps drive them less
    for &(f, n, lambda, rel) in &seen {
        for &(f2, n2, lambda2, rel2) in &seen {
            if lambda == lambda2 && f == f2 && n2 > n {
                assert!(
                    rel2 < rel,
                    "fill index {f}: {rel2:e} at {n2} patches, {rel:e} at {n}"
                );
            }
            // fill index 1 (F = 0.5) is the wider gap
            if lambda == lambda2 && n == n2 && f2 > f {
                assert!(
                    rel2 > rel,
                    "{n} patches: {rel2:e} at the wider gap, {rel:e} at the narrower"
                );
            }
        }
    }
}

/// Each x-row's mean: the row-constant classes of a design.
fn row_means(a: &[f64], dx: usize) -> Vec<f64> {
    a.chunks(dx)
        .map(|r| r.iter().sum::<f64>() / dx as f64)
        .collect()
}

/// The amplitudes with each x-row's mean taken out (the row-constant classes removed).
fn centred(a: &[f64], dx: usize) -> Vec<f64> {
    a.chunks(dx)
        .flat_map(|r| {
            let m = r.iter().sum::<f64>() / dx as f64;
            r.iter().map(move |v| v - m)
        })
        .collect()
}

#[test]
fn with_gaps_the_spectral_design_is_the_dense_one_on_every_class_but_the_row_constants() {
    for f in [0.8, 0.5] {
        for (dx, dy) in [(6usize, 6usize), (7, 5), (12, 12)] {
            let grid = PatchGrid::new(dx, dy).with_fill(Fill { x: f, y: f });
            let m = 4 * dx.max(dy);
            let target = image(9, 7, dx + dy);
            let run = |method| {
                let s = DesignSettings::default()
                    .grid(grid)
                    .modes(Modes::Fixed(m))
                    .method(method)
                    .membrane(rect());
                design(&target, &s).expect("design")
            };
            let sp = run(Method::Spectral);
            // the orthogonal route removes the row constants exactly (Helmert basis): it is
            // the spectral design with its row-constant classes taken out
            let or = run(Method::Orthogonal);
            let scale = or.amplitudes.iter().fold(0.0f64, |a, v| a.max(v.abs()));
            let dev = crate::common::max_abs_diff(&centred(&sp.amplitudes, dx), &or.amplitudes);
            assert!(
                dev <= 1e-8 * scale,
                "F = {f}, {dx}x{dy}: amplitudes differ by {:e} of max",
                dev / scale
            );
            let ng = sp.report.near_gauge.expect("a near-gauge report with gaps");
            assert_eq!(ng.classes, dy);
            assert_eq!(sp.report.fill, Some(Fill::uniform(f)));
            let (es, eo) = (sp.report.rel_l2_error, or.report.rel_l2_error);
            let held = ng.held_rel_l2_error.expect("unconstrained");
            assert!(
                (held - eo).abs() <= 1e-8 * eo,
                "F = {f}, {dx}x{dy}: held error {held} vs orthogonal {eo}"
            );
            let means = row_means(&sp.amplitudes, dx);
            let top = means.iter().fold(0.0f64, |a, v| a.max(v.abs()));
            assert!((top - ng.row_constant_max).abs() <= 1e-12 * scale.max(top));
            match ng.row_constants {
                RowConstants::Held => {
                    // every x-row sums to zero, as at full fill
                    assert!(top <= 1e-12 * scale, "F = {f}, {dx}x{dy}: row mean {top:e}");
                    assert!(
                        (es - eo).abs() <= 1e-8 * eo,
                        "F = {f}, {dx}x{dy}: {es} vs {eo}"
                    );
                }
                RowConstants::Least => {
                    assert!(
                        top > 0.0 && es < eo,
                        "F = {f}, {dx}x{dy}: {es} vs held {eo}"
                    );
                }
            }
        }
    }
}

#[test]
fn with_gaps_the_design_comes_within_1e_3_of_the_optimum_with_the_least_row_constants() {
    // the full least squares (every class fitted) by Cholesky of the full Gram matrix,
    // which gaps make regular; against it the spectral design and the report's closed forms
    let mut least_seen = 0;
    for (name, target, f, d) in [
        ("pixels 9x7", image(9, 7, 3), 0.8, 8),
        ("pixels 9x7", image(9, 7, 3), 0.5, 8),
        ("pixels 9x7", image(9, 7, 3), 0.5, 4),
        ("step channel", crate::common::step_channel(), 0.8, 12),
        ("step channel", crate::common::step_channel(), 0.5, 12),
    ] {
        let grid = PatchGrid::square(d).with_fill(Fill::uniform(f));
        let run = |method| {
            let s = DesignSettings::default()
                .grid(grid)
                .modes(Modes::Fixed(6 * d))
                .method(method);
            design(&target, &s).expect("design")
        };
        let sp = run(Method::Spectral);
        let full = run(Method::Normal);
        let held = run(Method::Orthogonal);
        let (es, ef, eh) = (
            sp.report.rel_l2_error,
            full.report.rel_l2_error,
            held.report.rel_l2_error,
        );
        let ng = sp.report.near_gauge.expect("near gauge");
        let fitted = ng.fitted_rel_l2_error.expect("unconstrained");
        assert!(
            (fitted - ef).abs() <= 1e-8 * ef,
            "{name} F = {f}: the closed-form optimum {fitted} against the dense {ef}"
        );
        assert!(
            (ng.held_rel_l2_error.expect("held") - eh).abs() <= 1e-8 * eh,
            "{name} F = {f}: the held error against the orthogonal route's"
        );
        // never more than 1e-3 above the optimum, never below it
        assert!(
            es <= ef * (1.0 + 1e-3) * (1.0 + 1e-9) && es >= ef * (1.0 - 1e-9),
            "{name} F = {f}: {es} against the optimum {ef}"
        );
        // the row constants are fitted exactly when holding them misses by more than 1e-3,
        // and then only as far as the tolerance: the error sits on it
        let needs = eh > ef * (1.0 + 1e-3);
        assert_eq!(
            ng.row_constants == RowConstants::Least,
            needs,
            "{name} F = {f}: held {eh}, optimum {ef}"
        );
        if needs {
            least_seen += 1;
            assert!(
                (es / ef - (1.0 + 1e-3)).abs() <= 1e-6,
                "{name} F = {f}: {es} is not at the tolerance above {ef}"
            );
            // least: smaller row constants (in the L2 norm over rows) than the full fit's
            let norm = |a: &[f64]| row_means(a, d).iter().map(|v| v * v).sum::<f64>().sqrt();
            let (ns, nf) = (norm(&sp.amplitudes), norm(&full.amplitudes));
            assert!(
                ns < nf,
                "{name} F = {f}: row constants {ns:e} against the full fit's {nf:e}"
            );
            // (that no smaller row constants reach the tolerance is the unit test of
            // least_row_constants)
        } else {
            assert!(ng.row_constant_max <= 1e-12 * sp.report.amplitude_max.abs().max(1.0));
        }
        // the full fit moves the amplitudes from the held design within the reported bound
        let dmax = crate::common::max_abs_diff(&held.amplitudes, &full.amplitudes);
        assert!(
            dmax > 0.0 && dmax <= ng.fitted_amplitude * (1.0 + 1e-9),
            "{name} F = {f}: the fitted classes moved the amplitudes by {dmax:e}, the report bounds it by {:e}",
            ng.fitted_amplitude
        );
    }
    assert!(least_seen >= 2, "the cases exercise the fit");
}

#[test]
fn with_gaps_the_grid_recursion_equals_the_sum_over_patches_for_any_amplitudes() {
    // random drives: their x-rows do not sum to zero, so the row constants drive too
    let grid = PatchGrid::new(5, 4).with_fill(Fill { x: 0.7, y: 0.85 });
    let drive = random_drive(grid, &[0.0, 0.02, 0.3], 11);
    let set = drive
        .patch_set(&eoshape::Membrane::default())
        .expect("patch set");
    let s = settings(None, 41, 33);
    let fa = forward_driven(Actuators::Grid(&drive), &s).expect("grid");
    let fb = forward_driven(Actuators::Patches(&set), &s).expect("patches");
    let rel = mat_rel(&fa.deformation.coeffs, &fb.deformation.coeffs);
    assert!(rel < 1e-12, "{rel:e}");
    // and it differs from the full-fill response: the gaps are seen
    let full = random_drive(PatchGrid::new(5, 4), &[0.0, 0.02, 0.3], 11);
    let fc = forward_driven(Actuators::Grid(&full), &s).expect("full");
    assert!(mat_rel(&fa.deformation.coeffs, &fc.deformation.coeffs) > 1e-3);
}

#[test]
fn fill_on_the_command_line_designs_replays_and_refuses_bad_values() {
    let d = scratch("fill-design");
    let o = eoshape(&[
        "--quiet",
        "design",
        "bump",
        "--resolution",
        "10",
        "--fill",
        "0.8,0.6",
        "--amplitude-max",
        "3",
        "--out",
        s(&d),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let r = read_json(&d.join("report.json"));
    assert_eq!(r["fill"]["x"], 0.8);
    assert_eq!(r["fill"]["y"], 0.6);
    assert_eq!(r["near_gauge"]["classes"], 10);
    // the replay reads the fill from the report and reproduces the extremes
    let f = scratch("fill-forward");
    let o = eoshape(&["--quiet", "forward", "--design", s(&d), "--out", s(&f)]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let fr = read_json(&f.join("report.json"));
    let scale = r["deformation_max"].as_f64().unwrap().abs();
    for key in ["deformation_max", "deformation_min"] {
        let (x, y) = (r[key].as_f64().unwrap(), fr[key].as_f64().unwrap());
        assert!((x - y).abs() <= 1e-9 * scale, "{key}: {x} vs {y}");
    }
    for bad in ["0", "1.5", "-0.2", "nan", "a", "0.5,", "0.5,0"] {
        let out = scratch("fill-bad");
        let o = eoshape(&[
            "design",
            "bump",
            "--resolution",
            "4",
            "--fill",
            bad,
            "--out",
            s(&out),
        ]);
        one_line_error(&o, "fill");
        assert!(!out.exists());
    }
    std::fs::remove_dir_all(&d).ok();
    std::fs::remove_dir_all(&f).ok();
}

/// The shipped step-channel scene at resolution 12 with `extra` lines in `[actuation]`,
/// written where its image is found.
fn gapped_scene(dir: &std::path::Path, extra: &str) -> std::path::PathBuf {
    let image = crate::common::repo_path("targets/step-channel.png");
    let text = std::fs::read_to_string(crate::common::repo_path("targets/step-channel.toml"))
        .expect("scene")
        .replace("resolution = 28", &format!("resolution = 12\n{extra}"))
        .replace(
            "\"step-channel.png\"",
            &format!("{:?}", image.display().to_string()),
        );
    std::fs::create_dir_all(dir).expect("scratch");
    let path = dir.join("scene.toml");
    std::fs::write(&path, text).expect("write scene");
    path
}

#[test]
fn a_scene_takes_the_electrode_gap_in_metres_and_replays_it() {
    let dir = scratch("fill-scene");
    // 4 cm over 12 electrodes: a pitch of 3.333 mm, so a 0.5 mm gap fills 0.85
    let scene = gapped_scene(&dir, "electrode_gap = 0.5e-3");
    let out = dir.join("gap");
    let o = eoshape(&["--quiet", "design", "--scene", s(&scene), "--out", s(&out)]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let r = read_json(&out.join("report.json"));
    let fill = r["fill"]["x"].as_f64().expect("the report's fill");
    assert!(
        (fill - (1.0 - 0.5e-3 * 12.0 / 0.04)).abs() < 1e-12,
        "{fill}"
    );
    assert_eq!(r["fill"]["y"].as_f64(), Some(fill));
    // the same electrodes said as a fill factor give the same design
    let scene_f = gapped_scene(&dir.join("f"), &format!("fill = {fill:?}"));
    let out_f = dir.join("fill");
    let o = eoshape(&[
        "--quiet",
        "design",
        "--scene",
        s(&scene_f),
        "--out",
        s(&out_f),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rf = read_json(&out_f.join("report.json"));
    assert_eq!(r["rel_l2_error"], rf["rel_l2_error"]);
    // and edge-to-edge electrodes a different one
    let scene_full = gapped_scene(&dir.join("full"), "");
    let out_full = dir.join("edge");
    let o = eoshape(&[
        "--quiet",
        "design",
        "--scene",
        s(&scene_full),
        "--out",
        s(&out_full),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rfull = read_json(&out_full.join("report.json"));
    assert!(rfull.get("fill").is_none());
    assert_ne!(r["rel_l2_error"], rfull["rel_l2_error"]);
    // the replay in SI reads the scene and its gaps back
    let replay = dir.join("replay");
    let o = eoshape(&[
        "--quiet",
        "forward",
        "--design",
        s(&out),
        "--out",
        s(&replay),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let fr = read_json(&replay.join("report.json"));
    for key in ["deformation_max", "deformation_min"] {
        let (x, y) = (
            r[key].as_f64().expect("design extreme"),
            fr[key].as_f64().expect("replay extreme"),
        );
        assert!(
            (x - y).abs() <= 1e-9 * x.abs().max(y.abs()),
            "{key}: {x} vs {y}"
        );
    }
    for (extra, needle) in [
        ("electrode_gap = 0.5e-3\nfill = 0.8", "not both"),
        ("electrode_gap = 4e-3", "no electrode"),
        ("electrode_gap = -1e-3", "electrode gap"),
        ("fill = 1.2", "fill"),
        ("fill = [0.8, 0]", "fill"),
    ] {
        let bad = gapped_scene(&dir.join("bad"), extra);
        let o = eoshape(&[
            "design",
            "--scene",
            s(&bad),
            "--out",
            s(&dir.join("nothing")),
        ]);
        one_line_error(&o, needle);
        assert!(!dir.join("nothing").exists());
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn sweep_and_forward_take_the_fill_too() {
    let dir = scratch("fill-sweep");
    let sweep = dir.join("sweep");
    let o = eoshape(&[
        "--quiet",
        "sweep",
        "bump",
        "--resolutions",
        "4,6",
        "--fill",
        "0.8",
        "--out",
        s(&sweep),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = std::fs::read_to_string(sweep.join("sweep.csv")).expect("sweep.csv");
    let row6: Vec<&str> = text
        .lines()
        .find(|l| l.starts_with("6,"))
        .expect("the D = 6 row")
        .split(',')
        .collect();
    let swept: f64 = row6[5].parse().expect("rel_l2_error");
    let one = dir.join("one");
    let o = eoshape(&[
        "--quiet",
        "design",
        "bump",
        "--resolution",
        "6",
        "--fill",
        "0.8",
        "--out",
        s(&one),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let r = read_json(&one.join("report.json"));
    let designed = r["rel_l2_error"].as_f64().expect("error");
    assert!(
        (swept - designed).abs() <= 1e-12 * designed,
        "{swept} against {designed}"
    );
    // the amplitudes replayed with their fill give the design's extremes; without, not
    let amps = one.join("amplitudes.npy");
    let replay = |fill: Option<&str>, name: &str| {
        let out = dir.join(name);
        let (m, n) = (
            r["evaluation_modes"].to_string(),
            r["render_points"].to_string(),
        );
        let mut args = vec!["--quiet", "forward", "--amplitudes", s(&amps)];
        args.extend(["--modes", m.as_str(), "--grid", n.as_str()]);
        if let Some(f) = fill {
            args.extend(["--fill", f]);
        }
        args.extend(["--out", s(&out)]);
        let args: Vec<String> = args.iter().map(|a| (*a).to_string()).collect();
        let refs: Vec<&str> = args.iter().map(String::as_str).collect();
        let o = eoshape(&refs);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        read_json(&out.join("report.json"))["deformation_max"]
            .as_f64()
            .expect("extreme")
    };
    let want = r["deformation_max"].as_f64().expect("extreme");
    let with = replay(Some("0.8"), "with");
    assert!(
        (with - want).abs() <= 1e-9 * want.abs(),
        "{with} against {want}"
    );
    let without = replay(None, "without");
    assert!(
        (without - want).abs() > 1e-4 * want.abs(),
        "{without} against {want}"
    );
    std::fs::remove_dir_all(&dir).ok();
}
