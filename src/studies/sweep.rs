//! Resolution sweeps: every combination of D, modes, lambda and method, run in parallel,
//! with the charts that tell a user which D is good enough and what each millisecond buys.

use crate::stopwatch::Stopwatch;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::design::{design, DesignSettings, Modes};
use crate::error::{invalid, Result};
use crate::model::basis::Membrane;
use crate::model::patches::{Fill, PatchGrid};
use crate::solvers::solve::Method;
use crate::target::Target;

/// What to sweep.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[non_exhaustive]
pub struct SweepSettings {
    /// Resolutions D to run.
    pub resolutions: Vec<usize>,
    /// Mode settings to run.
    pub modes: Vec<Modes>,
    /// $\lambda$ values to run.
    pub lambdas: Vec<f64>,
    /// Methods to run.
    pub methods: Vec<Method>,
    /// Dimensionless time; `None` is the steady state.
    pub time: Option<f64>,
    /// The membrane's sides.
    pub membrane: Membrane,
    /// The electrodes' width over the pitch at every resolution.
    #[serde(default)]
    pub fill: Fill,
}

impl Default for SweepSettings {
    fn default() -> Self {
        SweepSettings {
            resolutions: (2..=32).collect(),
            modes: vec![Modes::default()],
            lambdas: vec![0.0],
            methods: vec![Method::Spectral],
            time: None,
            membrane: Membrane::default(),
            fill: Fill::FULL,
        }
    }
}

impl SweepSettings {
    /// Checks every list is non-empty and every combination is a valid design.
    pub fn validate(&self) -> Result<()> {
        if self.resolutions.is_empty()
            || self.modes.is_empty()
            || self.lambdas.is_empty()
            || self.methods.is_empty()
        {
            return Err(invalid(
                "the sweep needs at least one resolution, modes setting, lambda and method",
            ));
        }
        for c in self.combinations() {
            c.validate()?;
        }
        Ok(())
    }

    fn combinations(&self) -> Vec<DesignSettings> {
        let mut out = Vec::new();
        for &d in &self.resolutions {
            for &modes in &self.modes {
                for &lambda in &self.lambdas {
                    for &method in &self.methods {
                        out.push(DesignSettings {
                            grid: PatchGrid::square(d).with_fill(self.fill),
                            modes,
                            lambda,
                            time: self.time,
                            method,
                            membrane: self.membrane,
                            ..DesignSettings::default()
                        });
                    }
                }
            }
        }
        out
    }
}

fn modes_name(m: &Modes) -> String {
    match m {
        Modes::Auto { .. } => "auto".into(),
        Modes::Fixed(m) => m.to_string(),
    }
}

/// One run of the sweep (a row of `sweep.csv`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SweepRow {
    /// D.
    pub resolution: usize,
    /// The modes setting (`auto` or M) and the M used.
    pub modes_setting: String,
    /// Modes of the problem.
    pub modes: usize,
    /// $\lambda$.
    pub lambda: f64,
    /// The method (its CLI name).
    pub method: String,
    /// $\\|d - t\\| / \\|t\\|$.
    pub rel_l2_error: f64,
    /// Largest deformation on the render grid.
    pub max: f64,
    /// Smallest deformation on the render grid.
    pub min: f64,
    /// Smallest patch amplitude.
    pub amplitude_min: f64,
    /// Largest patch amplitude.
    pub amplitude_max: f64,
    /// Wall time of the design (ms).
    pub compute_ms: f64,
}

/// The sweep's rows and the error-against-modes study at one D.
#[derive(Clone, Debug, Serialize)]
pub struct Sweep {
    /// One row per design.
    pub rows: Vec<SweepRow>,
    /// D of the modes study (the largest swept).
    pub modes_study_resolution: usize,
    /// (lambda, M, rel_l2_error) at that D with the first method.
    pub modes_study: Vec<(f64, usize, f64)>,
}

/// One design of a sweep: a row of `sweep.csv`, or a point of the modes study.
enum Job {
    Row(DesignSettings),
    Study(DesignSettings),
}

/// What one job produced.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
enum Outcome {
    Row(SweepRow),
    /// (lambda, M, rel_l2_error) of the modes study.
    Study(f64, usize, f64),
}

impl SweepSettings {
    /// D of the modes study (the largest swept).
    fn study_resolution(&self) -> usize {
        self.resolutions.iter().copied().max().unwrap_or(2)
    }

    /// Every design of the sweep in a fixed order: the rows, then the modes study at the
    /// largest D with the first method.
    fn jobs(&self) -> Vec<Job> {
        let mut jobs: Vec<Job> = self.combinations().into_iter().map(Job::Row).collect();
        let d = self.study_resolution();
        let method = self.methods[0];
        for &lambda in &self.lambdas {
            for f in STUDY_FACTORS {
                jobs.push(Job::Study(DesignSettings {
                    grid: PatchGrid::square(d).with_fill(self.fill),
                    modes: Modes::Fixed(((d as f64) * f).round() as usize),
                    lambda,
                    time: self.time,
                    method,
                    membrane: self.membrane,
                    ..DesignSettings::default()
                }));
            }
        }
        jobs
    }

    /// How many designs the sweep runs (its rows and its modes study).
    pub fn job_count(&self) -> usize {
        self.jobs().len()
    }

    /// The SHA-256 that names this sweep of `target`: parts of one sweep share it.
    pub fn hash(&self, target: &Target) -> String {
        self.hash_with(&target_sha256(target))
    }

    /// The sweep's hash from the target's own ([`target_sha256`]): what `merge` checks a
    /// part's settings against.
    fn hash_with(&self, target_sha256: &str) -> String {
        use sha2::{Digest, Sha256};
        let mut h = Sha256::new();
        // Debug of f64 is the shortest text that reads back to the same double
        h.update(format!("{self:?}").as_bytes());
        h.update(b" target ");
        h.update(target_sha256.as_bytes());
        crate::provenance::hex(&h.finalize())
    }

    /// How many jobs [`SweepSettings::jobs`] makes, counted without making them (`None`
    /// past `usize`).
    fn counted_jobs(&self) -> Option<usize> {
        self.resolutions
            .len()
            .checked_mul(self.modes.len())?
            .checked_mul(self.lambdas.len())?
            .checked_mul(self.methods.len())?
            .checked_add(self.lambdas.len().checked_mul(STUDY_FACTORS.len())?)
    }
}

/// The SHA-256 of a target's values (the bump by its name).
fn target_sha256(target: &Target) -> String {
    use sha2::{Digest, Sha256};
    let mut h = Sha256::new();
    match target {
        Target::Bump => h.update(b"bump"),
        Target::Image(img) => {
            h.update(format!("image {}x{}", img.width(), img.height()).as_bytes());
            for v in img.iter() {
                h.update(v.to_le_bytes());
            }
        }
    }
    crate::provenance::hex(&h.finalize())
}

/// The modes study's M as multiples of D.
const STUDY_FACTORS: [f64; 7] = [1.0, 1.5, 2.0, 3.0, 4.0, 6.0, 8.0];

impl SweepSettings {}

fn run_job(target: &Target, job: &Job) -> Result<Outcome> {
    match job {
        Job::Row(s) => {
            let t = Stopwatch::start();
            let r = design(target, s)?.report;
            Ok(Outcome::Row(SweepRow {
                resolution: s.grid.nx,
                modes_setting: modes_name(&s.modes),
                modes: r.modes,
                lambda: s.lambda,
                method: s.method.name().to_string(),
                rel_l2_error: r.rel_l2_error,
                max: r.max,
                min: r.min,
                amplitude_min: r.amplitude_min,
                amplitude_max: r.amplitude_max,
                compute_ms: t.ms(),
            }))
        }
        Job::Study(s) => {
            let m = match s.modes {
                Modes::Fixed(m) => m,
                Modes::Auto { .. } => 0,
            };
            let r = design(target, s)?.report;
            Ok(Outcome::Study(s.lambda, m, r.rel_l2_error))
        }
    }
}

/// The `index`-th of `count` deterministic slices of a sweep (1-based: `1/4` … `4/4`):
/// job $k$ of the sweep's fixed order belongs to slice $(k \bmod N) + 1$, so every slice
/// gets a share of the large resolutions.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// This part, from 1.
    pub index: usize,
    /// Parts in all.
    pub count: usize,
}

impl Shard {
    /// A validated shard `index/count`.
    pub fn new(index: usize, count: usize) -> Result<Shard> {
        if count == 0 || index == 0 || index > count {
            return Err(invalid(format!(
                "shard {index}/{count} does not exist: give I/N with 1 <= I <= N"
            )));
        }
        Ok(Shard { index, count })
    }

    /// The shard of a Slurm job-array task: `SLURM_ARRAY_TASK_ID` counted from
    /// `SLURM_ARRAY_TASK_MIN` (default 0) among `SLURM_ARRAY_TASK_COUNT`; `None` outside one.
    pub fn from_slurm(var: &dyn Fn(&str) -> Option<String>) -> Result<Option<Shard>> {
        let (Some(id), Some(count)) = (var("SLURM_ARRAY_TASK_ID"), var("SLURM_ARRAY_TASK_COUNT"))
        else {
            return Ok(None);
        };
        let num = |name: &str, v: &str| {
            v.trim()
                .parse::<usize>()
                .map_err(|_| invalid(format!("{name} = '{v}' is not a non-negative integer")))
        };
        let id = num("SLURM_ARRAY_TASK_ID", &id)?;
        let count = num("SLURM_ARRAY_TASK_COUNT", &count)?;
        let min = match var("SLURM_ARRAY_TASK_MIN") {
            Some(m) => num("SLURM_ARRAY_TASK_MIN", &m)?,
            None => 0,
        };
        let index = id.checked_sub(min).ok_or_else(|| {
            invalid(format!(
                "SLURM_ARRAY_TASK_ID {id} is below SLURM_ARRAY_TASK_MIN {min}"
            ))
        })?;
        Shard::new(index + 1, count).map(Some)
    }

    /// How many of `jobs` designs this shard runs.
    pub fn share(&self, jobs: usize) -> usize {
        (jobs + self.count - self.index) / self.count
    }

    fn owns(&self, job: usize) -> bool {
        job % self.count == self.index - 1
    }
}

impl std::str::FromStr for Shard {
    type Err = crate::error::Error;
    fn from_str(s: &str) -> Result<Shard> {
        let bad = || invalid(format!("a shard is I/N, e.g. 1/4 (got '{s}')"));
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let i = i.trim().parse().map_err(|_| bad())?;
        let n = n.trim().parse().map_err(|_| bad())?;
        Shard::new(i, n)
    }
}

/// One shard's results (`sweep-part.json`), merged by [`merge_parts`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SweepPart {
    /// [`SweepSettings::hash`] of the sweep.
    pub sweep_hash: String,
    /// The sweep's settings (hashed into `sweep_hash` with `target_sha256`): what every
    /// row is checked against when the parts are merged.
    pub settings: SweepSettings,
    /// SHA-256 of the target's values.
    pub target_sha256: String,
    /// Which part of the sweep this is.
    pub shard: Shard,
    /// Jobs of the whole sweep.
    pub jobs: usize,
    /// D of the modes study.
    pub modes_study_resolution: usize,
    /// (job index, outcome) of this shard's jobs.
    outcomes: Vec<(usize, Outcome)>,
}

fn run_jobs(
    target: &Target,
    jobs: &[(usize, &Job)],
    tick: &(dyn Fn() + Sync),
) -> Result<Vec<(usize, Outcome)>> {
    // every design must fit before any starts: a sweep is refused whole, up front
    let mut seconds = Vec::with_capacity(jobs.len());
    for (_, job) in jobs {
        let (Job::Row(s) | Job::Study(s)) = job;
        seconds.push(crate::design::check_resources(target, s)?.seconds);
    }
    crate::resources::ensure_total_time("the sweep", &seconds)?;
    jobs.par_iter()
        .map(|(k, job)| {
            let out = run_job(target, job);
            tick();
            out.map(|o| (*k, o))
        })
        .collect()
}

fn assemble(settings_d: usize, mut outcomes: Vec<(usize, Outcome)>) -> Sweep {
    outcomes.sort_by_key(|(k, _)| *k);
    let mut rows = Vec::new();
    let mut study = Vec::new();
    for (_, o) in outcomes {
        match o {
            Outcome::Row(r) => rows.push(r),
            Outcome::Study(l, m, e) => study.push((l, m, e)),
        }
    }
    Sweep {
        rows,
        modes_study_resolution: settings_d,
        modes_study: study,
    }
}

/// Runs the sweep; `tick` is called after each run (for a progress bar).
///
/// ```
/// use eoshape::{sweep, SweepSettings, Target};
/// let settings = SweepSettings::default().resolutions(vec![4, 8]);
/// let result = sweep(&Target::Bump, &settings, &|| {}).unwrap();
/// assert_eq!(result.rows.len(), 2);
/// // more patches fit the bump better
/// assert!(result.rows[1].rel_l2_error < result.rows[0].rel_l2_error);
/// ```
pub fn sweep(target: &Target, settings: &SweepSettings, tick: &(dyn Fn() + Sync)) -> Result<Sweep> {
    target.validate()?;
    settings.validate()?;
    let jobs = settings.jobs();
    let all: Vec<(usize, &Job)> = jobs.iter().enumerate().collect();
    let outcomes = run_jobs(target, &all, tick)?;
    Ok(assemble(settings.study_resolution(), outcomes))
}

/// Runs one shard of the sweep.
pub fn sweep_shard(
    target: &Target,
    settings: &SweepSettings,
    shard: Shard,
    tick: &(dyn Fn() + Sync),
) -> Result<SweepPart> {
    target.validate()?;
    settings.validate()?;
    let shard = Shard::new(shard.index, shard.count)?;
    let jobs = settings.jobs();
    let mine: Vec<(usize, &Job)> = jobs
        .iter()
        .enumerate()
        .filter(|(k, _)| shard.owns(*k))
        .collect();
    let target_sha256 = target_sha256(target);
    Ok(SweepPart {
        sweep_hash: settings.hash_with(&target_sha256),
        settings: settings.clone(),
        target_sha256,
        shard,
        jobs: jobs.len(),
        modes_study_resolution: settings.study_resolution(),
        outcomes: run_jobs(target, &mine, tick)?,
    })
}

impl SweepPart {
    /// Reads `sweep-part.json` (refused before it is read when parsing it would pass the
    /// memory available).
    pub fn from_path(path: &std::path::Path) -> Result<SweepPart> {
        let len = std::fs::metadata(path)
            .map_err(|e| crate::error::io_err(format!("cannot read {}", path.display()), e))?
            .len();
        // the parsed rows take a few times the text
        crate::resources::ensure_bytes(&format!("reading {}", path.display()), 4.0 * len as f64)?;
        let text = std::fs::read_to_string(path)
            .map_err(|e| crate::error::io_err(format!("cannot read {}", path.display()), e))?;
        serde_json::from_str(&text)
            .map_err(|e| crate::error::parse_error(path, format!("not a sweep part: {e}")))
    }

    /// Jobs this part ran.
    pub fn len(&self) -> usize {
        self.outcomes.len()
    }

    /// Whether this part ran no job (a shard beyond the sweep's job count).
    pub fn is_empty(&self) -> bool {
        self.outcomes.is_empty()
    }
}

/// The first characters of a hash, for a message.
fn short_hash(h: &str) -> String {
    h.chars().take(12).collect()
}

/// Combines the parts of one sweep into the sweep: refuses parts of different sweeps,
/// a part whose settings are not the ones its hash names, a shard given twice or missing,
/// jobs missing, repeated or outside a part's slice, and every row that is not the design
/// its job names or whose numbers are out of their ranges. Nothing is allocated by a count
/// a part declares before that count is checked against what the parts hold.
pub fn merge_parts(parts: &[SweepPart]) -> Result<Sweep> {
    let first = parts
        .first()
        .ok_or_else(|| invalid("merge needs at least one part"))?;
    for p in parts {
        let name = format!("shard {}/{}", p.shard.index, p.shard.count);
        if p.settings.hash_with(&p.target_sha256) != p.sweep_hash {
            return Err(invalid(format!(
                "{name}: its settings are not the ones its sweep_hash {} names (edited by hand?): rerun that shard",
                short_hash(&p.sweep_hash)
            )));
        }
        if p.sweep_hash != first.sweep_hash {
            return Err(invalid(format!(
                "{name} is of a different sweep (settings or target hash {} against {})",
                short_hash(&p.sweep_hash),
                short_hash(&first.sweep_hash)
            )));
        }
        if p.jobs != first.jobs || p.modes_study_resolution != first.modes_study_resolution {
            return Err(invalid(format!(
                "{name} counts {} jobs (modes study at D = {}) where shard {}/{} counts {} (D = {})",
                p.jobs,
                p.modes_study_resolution,
                first.shard.index,
                first.shard.count,
                first.jobs,
                first.modes_study_resolution
            )));
        }
        if p.shard.count != first.shard.count {
            return Err(invalid(format!(
                "parts split the sweep differently ({}/{} and {}/{})",
                p.shard.index, p.shard.count, first.shard.index, first.shard.count
            )));
        }
        Shard::new(p.shard.index, p.shard.count)?;
    }
    let n = first.shard.count;
    if n > parts.len() {
        // a shard is missing: name the first, without a table of all n
        let mut given: Vec<usize> = parts.iter().map(|p| p.shard.index).collect();
        given.sort_unstable();
        given.dedup();
        let missing = given
            .iter()
            .enumerate()
            .find(|(k, i)| **i != k + 1)
            .map_or(given.len() + 1, |(k, _)| k + 1);
        return Err(invalid(format!(
            "shard {missing}/{n} is missing: merge needs all {n} parts"
        )));
    }
    let mut seen_shard = vec![false; n];
    for p in parts {
        let i = p.shard.index;
        if std::mem::replace(&mut seen_shard[i - 1], true) {
            return Err(invalid(format!("shard {i}/{n} is given twice")));
        }
    }
    if let Some(i) = seen_shard.iter().position(|s| !s) {
        return Err(invalid(format!(
            "shard {}/{n} is missing: merge needs all {n} parts",
            i + 1
        )));
    }
    let held: usize = parts.iter().map(SweepPart::len).sum();
    let settings = &first.settings;
    if held != first.jobs || settings.counted_jobs() != Some(first.jobs) {
        return Err(invalid(format!(
            "the parts hold {held} jobs; the sweep has {} by its settings and {} by its parts' count",
            settings
                .counted_jobs()
                .map_or_else(|| "too many".to_string(), |c| c.to_string()),
            first.jobs
        )));
    }
    settings.validate()?;
    if settings.study_resolution() != first.modes_study_resolution {
        return Err(invalid(format!(
            "the parts' modes study is at D = {}, their settings' at D = {}",
            first.modes_study_resolution,
            settings.study_resolution()
        )));
    }
    let jobs = settings.jobs();
    let mut seen_job = vec![false; first.jobs];
    let mut outcomes = Vec::with_capacity(first.jobs);
    for p in parts {
        for (k, o) in &p.outcomes {
            if *k >= first.jobs || !p.shard.owns(*k) {
                return Err(invalid(format!(
                    "shard {}/{n} holds job {k}, which is not in its slice",
                    p.shard.index
                )));
            }
            if std::mem::replace(&mut seen_job[*k], true) {
                return Err(invalid(format!("job {k} appears twice")));
            }
            check_outcome(&jobs[*k], o).map_err(|why| {
                invalid(format!(
                    "shard {}/{n}, job {k}: {why}: the part was edited or damaged; rerun that shard",
                    p.shard.index
                ))
            })?;
            outcomes.push((*k, o.clone()));
        }
    }
    if let Some(k) = seen_job.iter().position(|s| !s) {
        return Err(invalid(format!("job {k} is missing from the parts")));
    }
    Ok(assemble(first.modes_study_resolution, outcomes))
}

/// Whether `outcome` is the design `job` names, with its numbers in their ranges.
fn check_outcome(job: &Job, outcome: &Outcome) -> std::result::Result<(), String> {
    let error_ok = |e: f64| e.is_finite() && e >= 0.0;
    match (job, outcome) {
        (Job::Row(s), Outcome::Row(r)) => {
            let want = (
                s.grid.nx,
                modes_name(&s.modes),
                s.lambda.to_bits(),
                s.method.name(),
            );
            let got = (
                r.resolution,
                r.modes_setting.clone(),
                r.lambda.to_bits(),
                r.method.as_str(),
            );
            if want != got {
                return Err(format!(
                    "the row is D = {}, modes {:?}, lambda = {}, method {:?}, but the job is D = {}, modes {}, lambda = {}, {}",
                    r.resolution, r.modes_setting, r.lambda, r.method, s.grid.nx, want.1, s.lambda, want.3
                ));
            }
            if !error_ok(r.rel_l2_error) || !error_ok(r.compute_ms) || r.modes == 0 {
                return Err(format!(
                    "rel_l2_error {}, compute_ms {} and modes {} must be finite, non-negative and modes positive",
                    r.rel_l2_error, r.compute_ms, r.modes
                ));
            }
            if ![r.max, r.min, r.amplitude_min, r.amplitude_max]
                .iter()
                .all(|v| v.is_finite())
                || r.min > r.max
                || r.amplitude_min > r.amplitude_max
            {
                return Err("its extremes are not finite or are out of order".into());
            }
            Ok(())
        }
        (Job::Study(s), Outcome::Study(lambda, m, e)) => {
            let want_m = match s.modes {
                Modes::Fixed(m) => m,
                Modes::Auto { .. } => 0,
            };
            if lambda.to_bits() != s.lambda.to_bits() || *m != want_m || !error_ok(*e) {
                return Err(format!(
                    "the modes-study entry (lambda = {lambda}, M = {m}, error {e}) is not the job's (lambda = {}, M = {want_m}) with a finite error",
                    s.lambda
                ));
            }
            Ok(())
        }
        _ => Err("a row where the job is of the modes study, or the reverse".into()),
    }
}

impl Sweep {
    /// `sweep.csv` (RFC 4180: a field with a comma or quote is quoted).
    pub fn csv(&self) -> String {
        let head = [
            "resolution",
            "modes",
            "modes_setting",
            "lambda",
            "method",
            "rel_l2_error",
            "max",
            "min",
            "amplitude_min",
            "amplitude_max",
            "compute_ms",
        ];
        super::csv_text(
            &head,
            self.rows.iter().map(|r| {
                vec![
                    r.resolution.to_string(),
                    r.modes.to_string(),
                    r.modes_setting.clone(),
                    r.lambda.to_string(),
                    r.method.clone(),
                    format!("{:e}", r.rel_l2_error),
                    format!("{:e}", r.max),
                    format!("{:e}", r.min),
                    format!("{:e}", r.amplitude_min),
                    format!("{:e}", r.amplitude_max),
                    format!("{:.3}", r.compute_ms),
                ]
            }),
        )
    }

    /// The coarsest D whose error is at most `max_error`, for each (lambda, method, modes).
    pub fn coarsest(&self, max_error: f64) -> Vec<(f64, String, String, Option<usize>)> {
        let mut keys: Vec<(f64, String, String)> = Vec::new();
        for r in &self.rows {
            let k = (r.lambda, r.method.clone(), r.modes_setting.clone());
            if !keys.contains(&k) {
                keys.push(k);
            }
        }
        keys.into_iter()
            .map(|(l, m, s)| {
                let d = self
                    .rows
                    .iter()
                    .filter(|r| {
                        r.lambda.to_bits() == l.to_bits()
                            && r.method == m
                            && r.modes_setting == s
                            && r.rel_l2_error <= max_error
                    })
                    .map(|r| r.resolution)
                    .min();
                (l, m, s, d)
            })
            .collect()
    }
}
