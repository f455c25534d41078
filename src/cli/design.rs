//! `eoshape design`.

use crate::cli::prelude::*;

/// The flags of `eoshape design`.
#[derive(clap::Args)]
pub(crate) struct DesignArgs {
    /// An image (black = raised), an array (.npy, .npz or .csv of heights, row 0 at
    /// y = 0 unless --flip-y), or `bump` for the paper's analytic target (eq. 5.4);
    /// overrides the scene's target when `--scene` is given.
    target: Option<String>,
    /// A device description (TOML, SI units): design zeta potentials or fields within
    /// the hardware's bounds.
    #[arg(long)]
    pub(crate) scene: Option<PathBuf>,
    /// D (a D x D grid) or DXxDY (e.g. 32x16: along x, then y); 28 unless a scene says
    /// otherwise.
    #[arg(long)]
    resolution: Option<PatchGrid>,
    /// Electrode width over pitch, F or FX,FY in (0, 1] [default: 1, edge to edge]; a
    /// scene takes [actuation] fill or electrode_gap instead.
    #[arg(long, allow_negative_numbers = true)]
    fill: Option<eoshape::Fill>,
    /// Modes per direction, or `auto` to converge the Gram matrix and right side.
    #[arg(long, default_value = "auto")]
    modes: String,
    /// Bending-to-stretching ratio lambda.
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    lambda: f64,
    /// Dimensionless time since switch-on (steady state when absent).
    #[arg(long, allow_negative_numbers = true)]
    time: Option<f64>,
    /// spectral (exact decoupling on the uniform grid, the default), normal,
    /// eig-threshold (the paper's route), gauge (exact gauge removal), orthogonal (QR of
    /// the gauge-free responses) or tikhonov (ridge).
    #[arg(long, default_value = "spectral", value_parser = method_parser())]
    method: Method,
    /// Ridge weight for `--method tikhonov` (chosen from the L-curve when absent).
    #[arg(long)]
    ridge: Option<f64>,
    #[command(flatten)]
    read: ReadArgs,
    /// Relative tolerance of `--modes auto`.
    #[arg(long, default_value_t = 1e-6)]
    tolerance: f64,
    /// Output folder (for a scene, `out/<scene name>-scene` when absent).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Nodes per side of deformation.npy and the pictures (edges included) [default: 4 per
    /// patch, at least 257, at most 2049]; the report's extremes are found on the modal
    /// series whatever the grid.
    #[arg(long, value_name = "N")]
    render: Option<usize>,
    /// A bounded (`--scene`) or constrained design: hand clarabel the full QP (no
    /// active-set reduction, no splitting).
    #[arg(long)]
    full_qp: bool,
    /// A bounded or constrained design: which routes may answer (`auto`: the dense ones at
    /// small sizes, the matrix-free ones (splitting; weighted active set) where they are
    /// faster or the only ones that fit).
    #[arg(long, value_parser = route_parser(), conflicts_with = "full_qp")]
    qp_route: Option<eoshape::RouteChoice>,
    /// A bounded or constrained design: wall-clock seconds the matrix-free routes may take
    /// [default: 600].
    #[arg(long, allow_negative_numbers = true)]
    time_budget: Option<f64>,
    #[command(flatten)]
    in_time: TimeDesign,
    #[command(flatten)]
    limits: Box<LimitArgs>,
}

pub(crate) fn scene(a: DesignArgs, scene_path: &Path) -> Result<ExitCode> {
    if a.in_time.any() {
        return scene_sequence(&a, scene_path);
    }
    let DesignArgs {
        target,
        resolution,
        fill,
        read,
        out,
        full_qp,
        qp_route,
        time_budget,
        limits,
        render: a_render,
        ..
    } = a;
    if !limits.constraints()?.is_empty() || limits.weight.is_some() {
        anyhow::bail!(
            "--amplitude-*, --neighbour-*, --budget-*, --stuck, --tie and --weight belong to a dimensionless design; a scene's limits go in its [actuation] table and its weight in [target]"
        );
    }
    if target.is_none() && (read.invert || read.flip_y) {
        anyhow::bail!(
            "--invert and --flip-y apply to a TARGET given on the command line; the scene's own target takes invert and flip_y in its [target] table"
        );
    }
    if fill.is_some() {
        anyhow::bail!(
            "--fill belongs to a dimensionless design; a scene takes [actuation] fill or electrode_gap"
        );
    }
    if a_render.is_some() {
        anyhow::bail!(
            "--render applies to a dimensionless design for now; a scene draws its pictures on the default grid (the report's extremes are on the modal series)"
        );
    }
    let mut scene = Scene::from_path(scene_path)?;
    at_resolution(&mut scene, resolution);
    if let Some(t) = target {
        scene.target.image = if t == "bump" {
            t
        } else {
            std::path::absolute(&t)?.display().to_string()
        };
        scene.target.invert = read.invert;
        scene.target.flip_y = read.flip_y;
    }
    scene.validate()?;
    let target = scene.open_target()?;
    let out = out.unwrap_or_else(|| {
        let stem = scene_path
            .file_stem()
            .map_or_else(|| "scene".into(), |s| s.to_string_lossy().into_owned());
        PathBuf::from("out").join(format!("{stem}-scene"))
    });
    let qp = eoshape::BoundedSettings::from_choices(full_qp, qp_route, time_budget)?;
    let (tp, wp) = (scene.target_path(), scene.weight_path());
    let mut inputs: Vec<(&str, &std::path::Path)> = vec![("scene", scene_path)];
    inputs.extend(tp.as_deref().map(|p| ("target", p)));
    inputs.extend(wp.as_deref().map(|p| ("weight", p)));
    check_out(&out, &inputs)?;
    let mut d = eoshape::design_scene_with(&scene, &target, &qp)?;
    d.report.provenance = provenance(&inputs)?;
    eoshape::write_scene_design(&out, &d, &target)?;
    emit_json(&d.report)?;
    for w in &d.report.warnings {
        warn(w);
    }
    let r = &d.report;
    let unit = d.hardware.unit();
    summary!(
        "bounded rel_l2_error = {:.4e} (unbounded {:.4e}), {} of {} patches at a bound, {} in [{:.4e}, {:.4e}] {unit}, deformation in [{:.4e}, {:.4e}] m, {:?} route {:?} in {} iterations on {} unknowns -> {}",
        r.rel_l2_error,
        r.unbounded_rel_l2_error,
        r.bounds_active,
        r.patches,
        d.per_patch_file(),
        r.per_patch_min,
        r.per_patch_max,
        r.deformation_min,
        r.deformation_max,
        r.solver.route,
        r.solver.status,
        r.solver.iterations,
        r.solver.unknowns,
        out.display()
    );
    Ok(ExitCode::SUCCESS)
}

pub(crate) fn plain(a: DesignArgs) -> Result<ExitCode> {
    if a.in_time.starts() {
        if !a.limits.constraints()?.is_empty() || a.limits.weight.is_some() {
            anyhow::bail!("a design in time takes no hardware limits or weight yet: drop --amplitude-*, --neighbour-*, --budget-*, --stuck, --tie and --weight");
        }
        return sequence(&a);
    }
    let DesignArgs {
        target,
        resolution,
        fill,
        modes,
        lambda,
        time,
        method,
        ridge,
        read,
        tolerance,
        out,
        full_qp,
        qp_route,
        time_budget,
        in_time,
        limits,
        render,
        ..
    } = a;
    let constraints = limits.constraints()?;
    if in_time.any() {
        anyhow::bail!(
            "--frame-count, --frame-interval, --frame-times, --frame-weights and --periodic belong to a design in time: give --frames or --velocity"
        );
    }
    let routed = full_qp || qp_route.is_some() || time_budget.is_some();
    if routed && constraints.is_empty() {
        anyhow::bail!(
            "--full-qp, --qp-route and --time-budget apply to a constrained design: give limits (--amplitude-max, --neighbour-max, ...) or a --scene"
        );
    }
    // the plain design's own certificate (gap_rel), the route as asked
    let qp = eoshape::BoundedSettings::from_choices(full_qp, qp_route, time_budget)?
        .gap_rel(DesignSettings::default().qp.gap_rel);
    let target =
        target.ok_or_else(|| anyhow::anyhow!("give a TARGET (an image or `bump`) or a --scene"))?;
    let out = out.ok_or_else(|| anyhow::anyhow!("--out DIR is required"))?;
    let resolution = resolution
        .unwrap_or(PatchGrid::square(28))
        .with_fill(fill.unwrap_or_default());
    let mut modes: Modes = modes.parse()?;
    if let Modes::Auto { tolerance: t } = &mut modes {
        *t = tolerance;
    }
    let settings = DesignSettings::default()
        .grid(resolution)
        .modes(modes)
        .lambda(lambda)
        .time(time)
        .method(method)
        .ridge(ridge)
        .render_points(render)
        .constraints(constraints)
        .qp(qp)
        .weight(
            limits
                .weight
                .as_deref()
                .map(|p| {
                    let w = eoshape::Weight::open(&p.to_string_lossy())?;
                    match limits.weight_outside {
                        Some(v) => w.outside(v),
                        None => Ok(w),
                    }
                })
                .transpose()?,
        );
    settings.validate()?;
    let target_path = PathBuf::from(&target);
    let mut inputs: Vec<(&str, &std::path::Path)> = vec![("target", &target_path)];
    inputs.extend(limits.weight.as_deref().map(|p| ("weight", p)));
    check_out(&out, &inputs)?;
    let target = Target::open(&target, read.options())?;
    let mut d = eoshape::design(&target, &settings)?;
    d.report.provenance = provenance(&inputs)?;
    eoshape::write_design(&out, &d, &target)?;
    emit_json(&d.report)?;
    for w in &d.report.warnings {
        warn(w);
    }
    let r = &d.report;
    summary!(
        "D = {}, M = {}, rel_l2_error = {:.6e}, max = {:.6}, min = {:.6}, amplitudes in [{:.4e}, {:.4e}], {:.1} ms -> {}",
        resolution,
        r.modes,
        r.rel_l2_error,
        r.max,
        r.min,
        r.amplitude_min,
        r.amplitude_max,
        r.timings_ms.total,
        out.display()
    );
    if let Some(w) = &r.weighted {
        let how = match (w.iterations, w.relative_residual) {
            (Some(i), Some(res)) => {
                format!("{i} CG iterations to a relative residual of {res:.1e}")
            }
            _ => "by the constrained route".to_string(),
        };
        summary!(
            "weighted: weighted_rel_l2_error = {:.6e} (the unweighted design's {:.6e}), {how}",
            w.weighted_rel_l2_error,
            w.unweighted_design_weighted_error,
        );
    }
    if let Some(c) = &r.constraints {
        let a = &c.active;
        summary!(
            "constrained ({:?} route, {:?}): unconstrained rel_l2_error = {:.6e}; at a bound {} lower / {} upper, {} neighbour pairs at the limit, budget_l1 {}, budget_l2 {}, {} stuck, {} tied groups; gap {:.1e}, max violation {:.1e}",
            c.route,
            c.status,
            r.unconstrained_rel_l2_error.unwrap_or(f64::NAN),
            a.lower,
            a.upper,
            a.neighbour,
            if a.budget_l1 { "active" } else { "slack" },
            if a.budget_l2 { "active" } else { "slack" },
            a.stuck,
            a.tied_groups,
            c.optimality_gap,
            c.max_violation
        );
    }
    if r.failed {
        return Ok(ExitCode::from(2));
    }
    Ok(ExitCode::SUCCESS)
}

/// `design --frames` / `--velocity`: the drive of a sequence of shapes.
/// `--resolution` over the scene's own.
fn at_resolution(scene: &mut Scene, resolution: Option<PatchGrid>) {
    if let Some(g) = resolution {
        scene.actuation.resolution = if g.nx == g.ny {
            ResolutionSpec::Square(g.nx)
        } else {
            ResolutionSpec::Grid([g.nx, g.ny])
        };
    }
}

/// `design --scene S --frames …` or `--velocity …`: a device's design in time, frame times
/// in seconds and velocities in m/s.
fn scene_sequence(a: &DesignArgs, scene_path: &Path) -> Result<ExitCode> {
    if !a.in_time.starts() {
        anyhow::bail!(
            "--frame-count, --frame-interval, --frame-times, --frame-weights and --periodic belong to a design in time: give --frames or --velocity"
        );
    }
    if !a.limits.constraints()?.is_empty() || a.limits.weight.is_some() {
        anyhow::bail!(
            "--amplitude-*, --neighbour-*, --budget-*, --stuck, --tie and --weight belong to a dimensionless design; a scene's limits go in its [actuation] table"
        );
    }
    if a.time.is_some() {
        anyhow::bail!(
            "--time does not apply to a design in time: give --frame-times or --frame-interval (seconds with --scene)"
        );
    }
    if a.fill.is_some() {
        anyhow::bail!(
            "--fill belongs to a dimensionless design; a scene takes [actuation] fill or electrode_gap"
        );
    }
    if a.method != Method::Spectral || a.ridge.is_some() {
        anyhow::bail!("a design in time is spectral: --method and --ridge do not apply");
    }
    if a.qp_route.is_some() || a.time_budget.is_some() {
        anyhow::bail!(
            "a device's design in time solves its bounded QP densely: --qp-route and --time-budget do not apply"
        );
    }
    if a.render.is_some() {
        anyhow::bail!(
            "--render applies to a dimensionless design for now; a scene draws its pictures on the default grid"
        );
    }
    let mut scene = Scene::from_path(scene_path)?;
    at_resolution(&mut scene, a.resolution);
    scene.validate()?;
    let own = if a.target.is_none() && a.in_time.velocity.is_some() {
        Some((scene.open_target()?, scene.target_path()))
    } else {
        None
    };
    let req = time_request(a, own)?;
    let settings = eoshape::SceneSequenceSettings::default()
        .frame_times_s(req.frame_times)
        .weights(req.weights)
        .periodic(a.in_time.periodic);
    let times = eoshape::scene_frame_times(&scene, &settings)?;
    let targets = match req.moving {
        Some(v) => eoshape::travelling_targets(
            &req.targets[0],
            &scene.scaling().membrane,
            eoshape::scene_velocity(&scene, v),
            &times,
        )?,
        None => req.targets,
    };
    let out = a.out.clone().unwrap_or_else(|| {
        let stem = scene_path
            .file_stem()
            .map_or_else(|| "scene".into(), |s| s.to_string_lossy().into_owned());
        PathBuf::from("out").join(format!("{stem}-sequence"))
    });
    let mut inputs: Vec<(&str, &std::path::Path)> = vec![("scene", scene_path)];
    inputs.extend(req.input_paths.iter().map(|p| ("target", p.as_path())));
    check_out(&out, &inputs)?;
    let qp = eoshape::BoundedSettings::from_choices(a.full_qp, None, None)?;
    let mut d = eoshape::design_scene_sequence(&scene, &targets, &settings, &qp)?;
    d.report.provenance = provenance(&inputs)?;
    eoshape::write_scene_sequence(&out, &d, &targets)?;
    emit_json(&d.report)?;
    for w in &d.report.warnings {
        warn(w);
    }
    let r = &d.report;
    let unit = r.unit;
    summary!(
        "K = {} frames{} over {:.4e} s, rel_l2_error = {:.4e} (unbounded {:.4e}, static floor {:.4e}), bounds {:?}: {} of {} patch-intervals at a bound, drive in [{:.4e}, {:.4e}] {unit}{} -> {}",
        r.frames,
        if r.periodic { " (periodic)" } else { "" },
        r.frame_times_s.last().copied().unwrap_or(0.0),
        r.rel_l2_error,
        r.unbounded_rel_l2_error,
        r.static_rel_l2_error,
        r.bounds,
        r.bounds_active,
        r.patch_intervals,
        r.per_patch_min,
        r.per_patch_max,
        r.voltage_peak_v
            .map_or(String::new(), |v| format!(", peak {v:.4e} V")),
        out.display()
    );
    Ok(ExitCode::SUCCESS)
}

/// The frames of a design in time as asked: the targets (or the one that moves and its
/// velocity, in the caller's units), the files read and the frame times.
struct TimeRequest {
    targets: Vec<Target>,
    moving: Option<(f64, f64)>,
    input_paths: Vec<PathBuf>,
    frame_times: Vec<f64>,
    weights: Option<Vec<f64>>,
}

/// Reads `--frames`/`--velocity` and the frame times; `own` is the target that moves when
/// no TARGET is given (a scene's).
fn time_request(a: &DesignArgs, own: Option<(Target, Option<PathBuf>)>) -> Result<TimeRequest> {
    let input_paths: Vec<PathBuf>;
    let (targets_in, moving) = match (&a.in_time.frames, &a.in_time.velocity) {
        (Some(_), Some(_)) => anyhow::bail!("give --frames or --velocity, not both"),
        (Some(list), None) => {
            if a.target.is_some() || a.in_time.frame_count.is_some() {
                anyhow::bail!(
                    "with --frames the targets are the frames: drop TARGET and --frame-count"
                );
            }
            let p = std::path::Path::new(list);
            let paths: Vec<PathBuf> = if p.is_dir() {
                let mut v: Vec<PathBuf> = std::fs::read_dir(p)
                    .map_err(|e| anyhow::anyhow!("cannot read {}: {e}", p.display()))?
                    .filter_map(|e| e.ok().map(|e| e.path()))
                    .filter(|x| {
                        x.extension().is_some_and(|e| {
                            e.eq_ignore_ascii_case("png") || e.eq_ignore_ascii_case("npy")
                        })
                    })
                    .collect();
                v.sort();
                if v.is_empty() {
                    anyhow::bail!("{} holds no PNG or NPY frames", p.display());
                }
                v
            } else {
                list.split(',').map(|s| PathBuf::from(s.trim())).collect()
            };
            let targets = paths
                .iter()
                .map(|p| Target::open(&p.to_string_lossy(), a.read.options()))
                .collect::<eoshape::Result<Vec<_>>>()?;
            input_paths = paths;
            (targets, None)
        }
        (None, Some(v)) => {
            let vel = eoshape::parse_numbers(v, "velocity")?;
            let [vx, vy] = vel[..] else {
                anyhow::bail!("--velocity takes two numbers vx,vy");
            };
            match (a.target.as_deref(), own) {
                (Some(t), _) => {
                    input_paths = vec![PathBuf::from(t)];
                    (vec![Target::open(t, a.read.options())?], Some((vx, vy)))
                }
                (None, Some((t, path))) => {
                    input_paths = path.into_iter().collect();
                    (vec![t], Some((vx, vy)))
                }
                (None, None) => anyhow::bail!("--velocity moves TARGET: give one"),
            }
        }
        (None, None) => anyhow::bail!("give --frames or --velocity"),
    };
    let count = match (moving, a.in_time.frame_count) {
        (Some(_), Some(k)) => k,
        (Some(_), None) => a
            .in_time
            .frame_times
            .as_deref()
            .map(|s| s.split(',').count())
            .ok_or_else(|| {
                anyhow::anyhow!("a moving target needs --frame-count (or --frame-times)")
            })?,
        (None, _) => targets_in.len(),
    };
    if count > eoshape::MAX_FRAMES {
        anyhow::bail!(
            "--frame-count {count}: at most {} frames",
            eoshape::MAX_FRAMES
        );
    }
    let frame_times = match (a.in_time.frame_interval, &a.in_time.frame_times) {
        (Some(_), Some(_)) => anyhow::bail!("give --frame-interval or --frame-times, not both"),
        (Some(dt), None) => {
            if !(dt.is_finite() && dt > 0.0) {
                anyhow::bail!("--frame-interval must be finite and positive (got {dt})");
            }
            (1..=count).map(|k| k as f64 * dt).collect()
        }
        (None, Some(s)) => eoshape::parse_numbers(s, "frame times")?,
        (None, None) => anyhow::bail!("give --frame-interval or --frame-times"),
    };
    if frame_times.len() != count {
        anyhow::bail!("{} frame times for {count} frames", frame_times.len());
    }
    Ok(TimeRequest {
        targets: targets_in,
        moving,
        input_paths,
        frame_times,
        weights: a
            .in_time
            .frame_weights
            .as_deref()
            .map(|w| eoshape::parse_numbers(w, "frame weights"))
            .transpose()?,
    })
}

fn sequence(a: &DesignArgs) -> Result<ExitCode> {
    if a.time.is_some() {
        anyhow::bail!(
            "--time does not apply to a design in time: give --frame-times or --frame-interval"
        );
    }
    if a.method != Method::Spectral
        || a.ridge.is_some()
        || a.full_qp
        || a.qp_route.is_some()
        || a.time_budget.is_some()
    {
        anyhow::bail!("a design in time is spectral: --method, --ridge, --full-qp, --qp-route and --time-budget do not apply");
    }
    let out = a
        .out
        .clone()
        .ok_or_else(|| anyhow::anyhow!("--out DIR is required"))?;
    let TimeRequest {
        targets: targets_in,
        moving,
        input_paths,
        frame_times,
        weights,
    } = time_request(a, None)?;
    let mut modes: Modes = a.modes.parse()?;
    if let Modes::Auto { tolerance: t } = &mut modes {
        *t = a.tolerance;
    }
    let settings = eoshape::SequenceSettings::default()
        .grid(
            a.resolution
                .unwrap_or(PatchGrid::square(28))
                .with_fill(a.fill.unwrap_or_default()),
        )
        .modes(modes)
        .lambda(a.lambda)
        .frame_times(frame_times)
        .weights(weights)
        .periodic(a.in_time.periodic)
        .render_points(a.render);
    settings.validate()?;
    let inputs: Vec<(&str, &std::path::Path)> = input_paths
        .iter()
        .map(|p| ("target", p.as_path()))
        .collect();
    check_out(&out, &inputs)?;
    let targets = match moving {
        Some(v) => eoshape::travelling_targets(
            &targets_in[0],
            &settings.membrane,
            v,
            &settings.frame_times,
        )?,
        None => targets_in,
    };
    let mut d = eoshape::design_sequence(&targets, &settings)?;
    d.report.provenance = provenance(&inputs)?;
    eoshape::write_sequence(&out, &d, &targets)?;
    emit_json(&d.report)?;
    for w in &d.report.warnings {
        warn(w);
    }
    let r = &d.report;
    summary!(
        "D = {}, K = {} frames{}, M = {}, rel_l2_error = {:.6e} (static floor {:.6e}), drive in [{:.4e}, {:.4e}], {:.1} ms -> {}",
        settings.grid.nx,
        r.frames,
        if r.periodic { " (periodic)" } else { "" },
        r.modes,
        r.rel_l2_error,
        r.static_rel_l2_error,
        r.amplitude_min,
        r.amplitude_max,
        r.timings_ms.total,
        out.display()
    );
    Ok(ExitCode::SUCCESS)
}
