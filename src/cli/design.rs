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
    /// Modes per direction, or `auto` to converge the Gram matrix and right side
    /// [default: auto].
    #[arg(long)]
    modes: Option<eoshape::ModesSpec>,
    /// Bending-to-stretching ratio lambda [default: 0].
    #[arg(long, allow_negative_numbers = true)]
    lambda: Option<f64>,
    /// Dimensionless time since switch-on (steady state when absent).
    #[arg(long, allow_negative_numbers = true)]
    time: Option<f64>,
    /// spectral (exact decoupling on the uniform grid, the default), normal,
    /// eig-threshold (the paper's route), gauge (exact gauge removal), orthogonal (QR of
    /// the gauge-free responses) or tikhonov (ridge).
    #[arg(long, value_parser = method_parser())]
    method: Option<Method>,
    /// Ridge weight for `--method tikhonov` (chosen from the L-curve when absent).
    #[arg(long)]
    ridge: Option<f64>,
    #[command(flatten)]
    read: ReadArgs,
    /// Relative tolerance of `--modes auto` [default: 1e-6].
    #[arg(long)]
    tolerance: Option<f64>,
    /// Output folder: report.json, amplitudes.csv/.npy, deformation.npy and the pictures
    /// (drive.csv and frames for a design in time). Required, except with a --scene,
    /// whose design goes to `out/<scene name>-scene` (`-sequence` in time) when absent.
    #[arg(long, required_unless_present = "scene")]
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

/// What `eoshape design` was asked for, chosen once from its flags: each mode refuses,
/// by field, the flags that belong to another.
enum Mode {
    /// A dimensionless design of TARGET, constrained or weighted.
    Plain,
    /// A dimensionless design in time (`--frames`, `--velocity`).
    Sequence,
    /// The bounded design of a device (`--scene`).
    Scene(PathBuf),
    /// A device's design in time (`--scene` with `--frames` or `--velocity`).
    SceneSequence(PathBuf),
}

impl DesignArgs {
    fn mode(&mut self) -> Mode {
        match (self.scene.take(), self.in_time.starts()) {
            (Some(path), true) => Mode::SceneSequence(path),
            (Some(path), false) => Mode::Scene(path),
            (None, true) => Mode::Sequence,
            (None, false) => Mode::Plain,
        }
    }

    /// The flags a scene sets itself (its physics, and a spectral bounded design).
    fn scene_refuses(&self) -> Result<()> {
        let given: Vec<&str> = [
            ("--modes", self.modes.is_some()),
            ("--lambda", self.lambda.is_some()),
            ("--time", self.time.is_some()),
            ("--method", self.method.is_some()),
            ("--ridge", self.ridge.is_some()),
            ("--tolerance", self.tolerance.is_some()),
        ]
        .into_iter()
        .filter_map(|(flag, on)| on.then_some(flag))
        .collect();
        if given.is_empty() {
            return Ok(());
        }
        anyhow::bail!(
            "{} {} not apply with --scene: the scene file sets the physics, and a scene design is the spectral bounded design (edit the scene, or drop --scene)",
            given.join(", "),
            if given.len() == 1 { "does" } else { "do" },
        )
    }

    /// The request of a plain design.
    fn design_spec(&self) -> Result<eoshape::DesignSpec> {
        let mut spec = eoshape::DesignSpec::default();
        spec.resolution = self.resolution.map(|g| [g.nx, g.ny]);
        spec.fill = self.fill;
        spec.modes = self.modes.unwrap_or_default();
        spec.tolerance = self.tolerance;
        spec.lambda = self.lambda.unwrap_or(0.0);
        spec.time = self.time;
        spec.method = self.method;
        spec.ridge = self.ridge;
        spec.render = self.render;
        spec.full_qp = self.full_qp;
        spec.qp_route = self.qp_route;
        spec.time_budget = self.time_budget;
        spec.constraints = self.limits.constraints()?;
        spec.weight_outside = self.limits.weight_outside;
        Ok(spec)
    }

    /// The request of a design in time.
    fn sequence_spec(&self) -> Result<eoshape::SequenceSpec> {
        let t = &self.in_time;
        let mut spec = eoshape::SequenceSpec::default();
        spec.resolution = self.resolution.map(|g| [g.nx, g.ny]);
        spec.fill = self.fill;
        spec.modes = self.modes.unwrap_or_default();
        spec.tolerance = self.tolerance;
        spec.lambda = self.lambda.unwrap_or(0.0);
        spec.render = self.render;
        spec.frame_times = t.frame_times.clone().map(|n| n.0);
        spec.frame_interval = t.frame_interval;
        spec.frame_count = t.frame_count;
        spec.frame_weights = t.frame_weights.clone().map(|n| n.0);
        spec.periodic = t.periodic;
        spec.velocity = match &t.velocity {
            Some(v) => match v.0[..] {
                [vx, vy] => Some([vx, vy]),
                _ => anyhow::bail!("--velocity takes two numbers vx,vy"),
            },
            None => None,
        };
        Ok(spec)
    }
}

/// `eoshape design`, in the mode its flags choose.
pub(crate) fn run(mut a: DesignArgs) -> Result<ExitCode> {
    match a.mode() {
        Mode::Plain => plain(a),
        Mode::Sequence => sequence(&a),
        Mode::Scene(path) => scene(a, &path),
        Mode::SceneSequence(path) => scene_sequence(&a, &path),
    }
}

fn scene(a: DesignArgs, scene_path: &Path) -> Result<ExitCode> {
    a.scene_refuses()?;
    if a.in_time.any() {
        anyhow::bail!(
            "--frame-count, --frame-interval, --frame-times, --frame-weights and --periodic belong to a design in time: give --frames or --velocity"
        );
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

fn plain(a: DesignArgs) -> Result<ExitCode> {
    if a.in_time.any() {
        anyhow::bail!(
            "--frame-count, --frame-interval, --frame-times, --frame-weights and --periodic belong to a design in time: give --frames or --velocity"
        );
    }
    let spec = a.design_spec()?;
    let weight = a
        .limits
        .weight
        .as_deref()
        .map(|p| eoshape::Weight::open(&p.to_string_lossy()))
        .transpose()?;
    let settings = spec.settings(weight)?;
    let resolution = settings.grid;
    let DesignArgs {
        target,
        read,
        out,
        limits,
        ..
    } = a;
    let target =
        target.ok_or_else(|| anyhow::anyhow!("give a TARGET (an image or `bump`) or a --scene"))?;
    let out = out.ok_or_else(|| anyhow::anyhow!("--out DIR is required"))?;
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
    a.scene_refuses()?;
    if !a.limits.constraints()?.is_empty() || a.limits.weight.is_some() {
        anyhow::bail!(
            "--amplitude-*, --neighbour-*, --budget-*, --stuck, --tie and --weight belong to a dimensionless design; a scene's limits go in its [actuation] table"
        );
    }
    if a.fill.is_some() {
        anyhow::bail!(
            "--fill belongs to a dimensionless design; a scene takes [actuation] fill or electrode_gap"
        );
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
    let spec = a.sequence_spec()?;
    let (given, input_paths) = frames_given(a, own)?;
    let settings = eoshape::SceneSequenceSettings::default()
        .frame_times_s(spec.frame_times(given.len())?)
        .weights(spec.frame_weights.clone())
        .periodic(spec.periodic);
    let times = eoshape::scene_frame_times(&scene, &settings)?;
    let targets = match (spec.velocity, &given[..]) {
        (Some([vx, vy]), [one]) => eoshape::travelling_targets(
            one,
            &scene.scaling().membrane,
            eoshape::scene_velocity(&scene, (vx, vy)),
            &times,
        )?,
        _ => given,
    };
    let out = a.out.clone().unwrap_or_else(|| {
        let stem = scene_path
            .file_stem()
            .map_or_else(|| "scene".into(), |s| s.to_string_lossy().into_owned());
        PathBuf::from("out").join(format!("{stem}-sequence"))
    });
    let mut inputs: Vec<(&str, &std::path::Path)> = vec![("scene", scene_path)];
    inputs.extend(input_paths.iter().map(|p| ("target", p.as_path())));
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

/// The targets of a design in time as given, and the files read: `--frames` (a list, or a
/// folder's PNG and NPY files in name order), or the one TARGET that `--velocity` moves
/// (`own`, a scene's, when none is given).
fn frames_given(
    a: &DesignArgs,
    own: Option<(Target, Option<PathBuf>)>,
) -> Result<(Vec<Target>, Vec<PathBuf>)> {
    match (&a.in_time.frames, &a.in_time.velocity) {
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
            Ok((targets, paths))
        }
        (None, Some(_)) => match (a.target.as_deref(), own) {
            (Some(t), _) => Ok((
                vec![Target::open(t, a.read.options())?],
                vec![PathBuf::from(t)],
            )),
            (None, Some((t, path))) => Ok((vec![t], path.into_iter().collect())),
            (None, None) => anyhow::bail!("--velocity moves TARGET: give one"),
        },
        (None, None) => anyhow::bail!("give --frames or --velocity"),
    }
}

fn sequence(a: &DesignArgs) -> Result<ExitCode> {
    if !a.limits.constraints()?.is_empty() || a.limits.weight.is_some() {
        anyhow::bail!("a design in time takes no hardware limits or weight yet: drop --amplitude-*, --neighbour-*, --budget-*, --stuck, --tie and --weight");
    }
    if a.time.is_some() {
        anyhow::bail!(
            "--time does not apply to a design in time: give --frame-times or --frame-interval"
        );
    }
    if a.method.is_some_and(|m| m != Method::Spectral)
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
    let spec = a.sequence_spec()?;
    let (given, input_paths) = frames_given(a, None)?;
    let settings = spec.settings(given.len())?;
    let inputs: Vec<(&str, &std::path::Path)> = input_paths
        .iter()
        .map(|p| ("target", p.as_path()))
        .collect();
    check_out(&out, &inputs)?;
    let targets = spec.targets(given, &settings)?;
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
