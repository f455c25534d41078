//! What a request needs of the machine, checked before anything large is allocated.
//!
//! Each route estimates its peak memory from its settings; a request whose estimate passes
//! the memory available now (`MemAvailable` of `/proc/meminfo`, or the
//! `EOSHAPE_MEMORY_LIMIT` environment variable in bytes when set) is refused with one line
//! naming the setting and the largest value that fits.

use crate::error::{Error, Result};

/// Bytes the process may use: `EOSHAPE_MEMORY_LIMIT`, else the kernel's estimate of the
/// memory available without swapping; `None` when neither is known.
pub(crate) fn available_bytes() -> Option<f64> {
    if let Some(v) = std::env::var("EOSHAPE_MEMORY_LIMIT")
        .ok()
        .and_then(|s| s.trim().parse::<f64>().ok())
        .filter(|v| v.is_finite() && *v > 0.0)
    {
        return Some(v);
    }
    let info = std::fs::read_to_string("/proc/meminfo").ok()?;
    info.lines()
        .find_map(|l| l.strip_prefix("MemAvailable:"))
        .and_then(|rest| {
            rest.trim()
                .trim_end_matches("kB")
                .trim()
                .parse::<f64>()
                .ok()
        })
        .map(|kb| kb * 1024.0)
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
    let Some(avail) = available_bytes() else {
        return Ok(());
    };
    let bytes = need(value);
    if bytes <= avail {
        return Ok(());
    }
    // largest value that fits, by bisection on the monotone estimate
    let (mut lo, mut hi) = (0usize, value);
    while hi - lo > 1 {
        let mid = lo + (hi - lo) / 2;
        if need(mid) <= avail {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let fits = if lo == 0 || need(lo) > avail {
        "no value fits".to_string()
    } else {
        format!("the largest that fits is {setting} {lo}")
    };
    Err(Error::TooLarge(format!(
        "{route} at {setting} {value} needs about {} but {} is available; {fits}",
        format_bytes(bytes),
        format_bytes(avail)
    )))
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
