//! What a request needs of the machine, checked before anything large is allocated or
//! any long computation starts.
//!
//! Each route estimates its peak memory and its time from its settings. A request whose
//! memory estimate passes the memory available (the smallest of the limit set by
//! [`set_limits`], e.g. the CLI's `--memory-limit`, else the `EOSHAPE_MEMORY_LIMIT`
//! environment variable; `MemAvailable` of `/proc/meminfo`; what `RLIMIT_AS` leaves; what
//! the cgroup's `memory.max` leaves), or whose time estimate passes a time limit
//! (`--time-limit`, [`set_limits`] or `EOSHAPE_TIME_LIMIT`; none by default), is refused
//! with one line naming the setting and the largest value that fits.
//!
//! The time model ([`cost`]) counts the floating-point work of each route's dominant
//! kernels and divides by rates measured on the 2-core machine this project is built on;
//! it is meant to be right within a factor of about two there, and it scales with neither
//! more cores nor a faster machine.

use crate::error::{invalid, Error, Result};
use serde::{Deserialize, Serialize};

/// Limits a caller sets for the whole process (the CLI's `--memory-limit` and
/// `--time-limit`, Python's `eoshape.set_limits`); `None` leaves the environment
/// variable or the machine to decide.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[non_exhaustive]
pub struct Limits {
    /// Bytes a request may use at its peak.
    pub memory_bytes: Option<f64>,
    /// Seconds a request may be estimated to take.
    pub seconds: Option<f64>,
}

impl Limits {
    /// Each limit, when set, must be finite and positive.
    pub fn validate(&self) -> Result<()> {
        for (name, v) in [
            ("memory limit", self.memory_bytes),
            ("time limit", self.seconds),
        ] {
            if let Some(v) = v {
                if !(v.is_finite() && v > 0.0) {
                    return Err(invalid(format!(
                        "the {name} must be finite and positive (got {v})"
                    )));
                }
            }
        }
        Ok(())
    }
}

static LIMITS: std::sync::RwLock<Limits> = std::sync::RwLock::new(Limits {
    memory_bytes: None,
    seconds: None,
});

/// Sets the process-wide limits every later request is checked against.
pub fn set_limits(limits: Limits) -> Result<()> {
    limits.validate()?;
    match LIMITS.write() {
        Ok(mut l) => *l = limits,
        Err(poisoned) => *poisoned.into_inner() = limits,
    }
    Ok(())
}

/// The limits set by [`set_limits`].
pub fn limits() -> Limits {
    match LIMITS.read() {
        Ok(l) => *l,
        Err(poisoned) => *poisoned.into_inner(),
    }
}

/// A size in bytes: a positive number, optionally with a suffix K, M, G or T (powers of
/// 1024), e.g. `4G`, `512M`, `1e9`.
pub fn parse_bytes(s: &str) -> Result<f64> {
    let t = s.trim();
    let (num, scale) = match t.char_indices().last() {
        Some((i, c)) if c.is_ascii_alphabetic() => {
            let power = match c.to_ascii_uppercase() {
                'K' => 1,
                'M' => 2,
                'G' => 3,
                'T' => 4,
                _ => {
                    return Err(invalid(format!(
                        "'{s}': unknown size suffix '{c}' (use K, M, G or T)"
                    )))
                }
            };
            (&t[..i], 1024f64.powi(power))
        }
        _ => (t, 1.0),
    };
    let v: f64 = num
        .trim()
        .parse()
        .map_err(|_| invalid(format!("'{s}' is not a size in bytes (e.g. 4G)")))?;
    let bytes = v * scale;
    if bytes.is_finite() && bytes > 0.0 {
        Ok(bytes)
    } else {
        Err(invalid(format!(
            "the memory limit must be finite and positive (got {s})"
        )))
    }
}

/// A duration in seconds: a positive number, optionally with a suffix `s`, `min` or `h`
/// (e.g. `90`, `5s`, `2min`, `1.5h`).
pub fn parse_seconds(s: &str) -> Result<f64> {
    let t = s.trim();
    let (num, scale) = if let Some(n) = t.strip_suffix("min") {
        (n, 60.0)
    } else if let Some(n) = t.strip_suffix('h') {
        (n, 3600.0)
    } else if let Some(n) = t.strip_suffix('s') {
        (n, 1.0)
    } else {
        (t, 1.0)
    };
    match num.trim().parse::<f64>() {
        Ok(v) if (v * scale).is_finite() && v > 0.0 => Ok(v * scale),
        _ => Err(invalid(format!(
            "the time limit must be a finite positive number of seconds, e.g. 90, 5s, 2min or 1.5h (got {s})"
        ))),
    }
}

impl Limits {
    /// The limits of the environment: `EOSHAPE_MEMORY_LIMIT` ([`parse_bytes`]) and
    /// `EOSHAPE_TIME_LIMIT` ([`parse_seconds`]); a value that does not parse is an error
    /// naming the variable (an unset or empty one is no limit).
    pub fn from_env() -> Result<Limits> {
        let read = |name: &str, parse: fn(&str) -> Result<f64>| -> Result<Option<f64>> {
            match std::env::var(name) {
                Ok(v) if v.trim().is_empty() => Ok(None),
                Ok(v) => parse(&v)
                    .map(Some)
                    .map_err(|e| invalid(format!("{name}={v}: {}", strip_invalid(&e)))),
                Err(std::env::VarError::NotPresent) => Ok(None),
                Err(std::env::VarError::NotUnicode(_)) => {
                    Err(invalid(format!("{name} is not valid UTF-8")))
                }
            }
        };
        Ok(Limits {
            memory_bytes: read("EOSHAPE_MEMORY_LIMIT", parse_bytes)?,
            seconds: read("EOSHAPE_TIME_LIMIT", parse_seconds)?,
        })
    }
}

/// An `Invalid` error's message without its "invalid input: " head.
fn strip_invalid(e: &Error) -> String {
    match e {
        Error::Invalid(m) => m.clone(),
        other => other.to_string(),
    }
}

/// Bytes the process may use: the smallest of the limit set ([`set_limits`], else
/// `EOSHAPE_MEMORY_LIMIT`), the kernel's estimate of the memory available without swapping
/// (`MemAvailable`), what the address-space limit (`RLIMIT_AS`) leaves beyond what the
/// process maps already, and what its cgroup's `memory.max` leaves beyond its
/// `memory.current`; `None` when none is known.
pub(crate) fn available_bytes() -> Option<f64> {
    let user = limits()
        .memory_bytes
        .or_else(|| Limits::from_env().ok().and_then(|l| l.memory_bytes));
    [user, mem_available(), address_space_left(), cgroup_left()]
        .into_iter()
        .flatten()
        .reduce(f64::min)
}

/// A `/proc` line's value in kB, in bytes.
fn kb_field(text: &str, key: &str) -> Option<f64> {
    text.lines()
        .find_map(|l| l.strip_prefix(key))
        .and_then(|rest| {
            rest.trim()
                .trim_end_matches("kB")
                .trim()
                .parse::<f64>()
                .ok()
        })
        .map(|kb| kb * 1024.0)
}

fn mem_available() -> Option<f64> {
    kb_field(
        &std::fs::read_to_string("/proc/meminfo").ok()?,
        "MemAvailable:",
    )
}

/// `RLIMIT_AS` less the process's mapped size (`VmSize`), when there is such a limit.
fn address_space_left() -> Option<f64> {
    #[cfg(target_os = "linux")]
    {
        let mut lim = libc::rlimit {
            rlim_cur: 0,
            rlim_max: 0,
        };
        // SAFETY: getrlimit writes the struct it is given
        if unsafe { libc::getrlimit(libc::RLIMIT_AS, &raw mut lim) } != 0
            || lim.rlim_cur == libc::RLIM_INFINITY
        {
            return None;
        }
        let mapped = std::fs::read_to_string("/proc/self/status")
            .ok()
            .and_then(|s| kb_field(&s, "VmSize:"))
            .unwrap_or(0.0);
        Some((lim.rlim_cur as f64 - mapped).max(0.0))
    }
    #[cfg(not(target_os = "linux"))]
    None
}

/// The cgroup (v2) `memory.max` less `memory.current`, when the group has a limit.
fn cgroup_left() -> Option<f64> {
    let groups = std::fs::read_to_string("/proc/self/cgroup").ok()?;
    let path = groups.lines().find_map(|l| l.strip_prefix("0::"))?;
    let dir = std::path::Path::new("/sys/fs/cgroup").join(path.trim_start_matches('/'));
    let max = std::fs::read_to_string(dir.join("memory.max")).ok()?;
    let max: f64 = max.trim().parse().ok()?; // "max" is no limit
    let current: f64 = std::fs::read_to_string(dir.join("memory.current"))
        .ok()
        .and_then(|s| s.trim().parse().ok())
        .unwrap_or(0.0);
    Some((max - current).max(0.0))
}

/// Seconds a request may take: the limit set, else `EOSHAPE_TIME_LIMIT`; `None` (no
/// limit) by default.
pub(crate) fn available_seconds() -> Option<f64> {
    limits()
        .seconds
        .or_else(|| Limits::from_env().ok().and_then(|l| l.seconds))
}

/// Refuses a run of `route` whose estimate `e` passes the memory available or the time
/// limit (a route with no setting to name a largest value of).
pub(crate) fn ensure_estimate(route: &str, e: Estimate) -> Result<()> {
    ensure_bytes(route, e.bytes)?;
    if let Some(limit) = available_seconds() {
        if e.seconds > limit {
            return Err(Error::TooLarge(format!(
                "{route} is estimated to take {} on this machine, past the time limit of {}",
                format_seconds(e.seconds),
                format_seconds(limit)
            )));
        }
    }
    Ok(())
}

/// Bytes the process itself takes before any request: its code, the threads' stacks, the
/// allocator's arenas and the embedded font (a trivial design peaks at 13 MB here). Every
/// estimate is checked with it added.
pub(crate) const BASE_BYTES: f64 = 16.0 * 1024.0 * 1024.0;

/// The largest memory estimate checked so far (f64 bits).
static LARGEST: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);

fn record(bytes: f64) {
    use std::sync::atomic::Ordering;
    if bytes.is_finite() && bytes > 0.0 {
        // nonnegative f64 order as their bits do
        LARGEST.fetch_max(bytes.to_bits(), Ordering::Relaxed);
    }
}

/// The largest memory estimate (bytes) any stage of this process checked before it
/// allocated: what the process was estimated to need at its peak.
pub fn largest_estimate_bytes() -> f64 {
    f64::from_bits(LARGEST.load(std::sync::atomic::Ordering::Relaxed))
}

/// The peak resident memory of this process so far (bytes), where the platform tells: on
/// Linux the high-water mark of its address space (`VmHWM` of `/proc/self/status`), which
/// starts afresh at `exec`. (`getrusage`'s `ru_maxrss` does not: it carries over the
/// resident set of the process that forked it, so a run started from a large process
/// would report that one's.)
pub fn peak_resident_bytes() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: f64 = line
        .trim_start_matches("VmHWM:")
        .trim()
        .trim_end_matches("kB")
        .trim()
        .parse()
        .ok()?;
    Some(kib * 1024.0)
}

/// Refuses, before it is allocated, a buffer of `bytes` for `what` that passes the memory
/// available.
pub(crate) fn ensure_bytes(what: &str, bytes: f64) -> Result<()> {
    let bytes = bytes + BASE_BYTES;
    if let Some(avail) = available_bytes() {
        if bytes > avail {
            return Err(Error::TooLarge(format!(
                "{what} needs about {} but {} is available",
                format_bytes(bytes),
                format_bytes(avail)
            )));
        }
    }
    // what went ahead (a refused check, which a caller may answer with a smaller
    // request, does not count)
    record(bytes);
    Ok(())
}

/// What a request is estimated to need: its peak bytes and its seconds on this machine.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Estimate {
    /// Peak bytes (an estimate that errs high).
    pub bytes: f64,
    /// Seconds of work (the time model of the flop counts of each route over the rates
    /// measured on this project's 2-core machine).
    pub seconds: f64,
}

/// Human-readable seconds.
pub(crate) fn format_seconds(s: f64) -> String {
    if s < 1.0 {
        format!("{:.0} ms", s * 1e3)
    } else if s < 120.0 {
        format!("{s:.1} s")
    } else if s < 7200.0 {
        format!("{:.1} min", s / 60.0)
    } else {
        format!("{:.1} h", s / 3600.0)
    }
}

/// Human-readable bytes.
pub(crate) fn format_bytes(b: f64) -> String {
    const UNITS: [&str; 5] = ["B", "KB", "MB", "GB", "TB"];
    let mut v = b;
    let mut u = 0;
    while v >= 1024.0 && u + 1 < UNITS.len() {
        v /= 1024.0;
        u += 1;
    }
    format!("{v:.1} {}", UNITS[u])
}

/// Refuses a request that needs `need(value)` bytes at `value` of the named setting when
/// that passes what is available; the message names the largest value that fits
/// (`need` must grow with the value).
pub(crate) fn ensure_fits(
    setting: &str,
    value: usize,
    need: &dyn Fn(usize) -> f64,
    route: &str,
) -> Result<()> {
    ensure_within(
        setting,
        value,
        &|v| Estimate {
            bytes: need(v),
            seconds: 0.0,
        },
        route,
    )
}

/// The largest value in `0..value` for which `fits` holds (by bisection on a monotone
/// estimate), as a clause for a message.
fn largest_that_fits(setting: &str, value: usize, fits: &dyn Fn(usize) -> bool) -> String {
    let (mut lo, mut hi) = (0usize, value);
    while hi - lo > 1 {
        let mid = lo + (hi - lo) / 2;
        if fits(mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    if lo == 0 || !fits(lo) {
        "no value fits".to_string()
    } else {
        format!("the largest that fits is {setting} {lo}")
    }
}

/// Refuses a request whose estimate at `value` of the named setting passes the memory
/// available or the time limit; the message names the largest value that fits (`need`
/// must grow with the value).
pub(crate) fn ensure_within(
    setting: &str,
    value: usize,
    need: &dyn Fn(usize) -> Estimate,
    route: &str,
) -> Result<()> {
    let with_base = |v: usize| {
        let e = need(v);
        Estimate {
            bytes: e.bytes + BASE_BYTES,
            seconds: e.seconds,
        }
    };
    let e = with_base(value);
    if let Some(avail) = available_bytes() {
        if e.bytes > avail {
            let fits = largest_that_fits(setting, value, &|v| with_base(v).bytes <= avail);
            return Err(Error::TooLarge(format!(
                "{route} at {setting} {value} needs about {} but {} is available; {fits}",
                format_bytes(e.bytes),
                format_bytes(avail)
            )));
        }
    }
    if let Some(limit) = available_seconds() {
        if e.seconds > limit {
            let fits = largest_that_fits(setting, value, &|v| need(v).seconds <= limit);
            return Err(Error::TooLarge(format!(
                "{route} at {setting} {value} is estimated to take {} on this machine, past the time limit of {}; {fits}",
                format_seconds(e.seconds),
                format_seconds(limit)
            )));
        }
    }
    record(e.bytes);
    Ok(())
}

/// Refuses a study of many runs whose estimated seconds, summed and shared over the
/// worker threads, pass the time limit.
pub(crate) fn ensure_total_time(route: &str, seconds: &[f64]) -> Result<()> {
    let Some(limit) = available_seconds() else {
        return Ok(());
    };
    let threads = rayon::current_num_threads().max(1) as f64;
    let longest = seconds.iter().copied().fold(0.0, f64::max);
    let total = (seconds.iter().sum::<f64>() / threads).max(longest);
    if total > limit {
        return Err(Error::TooLarge(format!(
            "{route} ({} runs) is estimated to take {} on this machine, past the time limit of {} (its longest run: {}); drop its largest runs",
            seconds.len(),
            format_seconds(total),
            format_seconds(limit),
            format_seconds(longest)
        )));
    }
    Ok(())
}

/// The time model: seconds of each dominant kernel on this project's 2-core machine.
///
/// Rates are floating-point operations per second, read off release builds of eoshape's
/// own routes at D = 16..80 (gauge, normal, eig-threshold, orthogonal and tikhonov
/// designs of the bump, the spectral design of a 16 000² image, the step-channel scene's
/// bounded routes); the blocked factorisations reach their rate only at a few thousand
/// unknowns, hence the saturating factors.
pub(crate) mod cost {
    /// A Cholesky factorisation of order $n$: $n^3/3$ at up to 50 GFLOP/s.
    pub fn cholesky(n: f64) -> f64 {
        n.powi(3) / 3.0 / (50e9 * n / (n + 2000.0))
    }

    /// A symmetric eigendecomposition of order $n$ (vectors too): $n^3$ at up to
    /// 6 GFLOP/s.
    pub fn eigen(n: f64) -> f64 {
        n.powi(3) / (6e9 * n / (n + 1000.0))
    }

    /// A column-pivoted QR of an $r\times c$ matrix: $2c^2(r - c/3)$ at 8.5 GFLOP/s.
    pub fn qr(r: f64, c: f64) -> f64 {
        (2.0 * c * c * (r - c / 3.0)).max(0.0) / 8.5e9
    }

    /// A Gram matrix of order $n$ over $m$ modes per direction: $n^2 m$ at 8 GFLOP/s.
    pub fn gram(n: f64, m: f64) -> f64 {
        n * n * m / 8e9
    }

    /// `count` real transforms of length `len`: $len\\,\log_2 len$ each at $10^9$ per
    /// second.
    pub fn transforms(len: f64, count: f64) -> f64 {
        count * len * len.max(2.0).log2() / 1e9
    }

    /// A dense conic QP of $n$ unknowns (clarabel, about 20 interior-point steps on
    /// dense data): $20\\,n^3/3$ at 5 GFLOP/s.
    pub fn dense_qp(n: f64) -> f64 {
        20.0 * n.powi(3) / 3.0 / 5e9
    }

    /// A field of $m^2$ modes drawn on an $n\times n$ grid (by transforms), with $p$
    /// patches' sine integrals: $1.5\cdot 10^{-7}\,n^2 + 10^{-9}\,m^2 p$ seconds (forward
    /// runs of two patches: n = 1000 and 2000 at m = n - 1, 0.17 and 0.70 s; n = 500 and 2000
    /// at m = 200 and 800, 26–33 ms and 0.45–0.55 s).
    pub fn field_on_grid(m: f64, n: f64, p: f64) -> f64 {
        1.5e-7 * n * n + 1e-9 * m * m * p
    }

    /// The splitting route on $n$ patches (ADMM with spectral steps, then the polish):
    /// $1.6\cdot 10^{-5}\\,n\log_2 n$ seconds, as measured at D = 64 and 128 with
    /// neighbour limits (tighter limits take longer; the route's own time budget bounds
    /// it).
    pub fn splitting(n: f64) -> f64 {
        1.6e-5 * n * n.max(2.0).log2()
    }
}

/// Parallelism for a dense factorisation of order `n`: on this class of machine the
/// threads cost more than they save below a few thousand unknowns.
pub(crate) fn par_for(n: usize) -> faer::Par {
    if n <= 2048 {
        faer::Par::Seq
    } else {
        faer::get_global_parallelism()
    }
}
