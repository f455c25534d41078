//! One way to time a step: the milliseconds every report's timings hold.

use std::time::Instant;

/// A started clock.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Stopwatch(Instant);

impl Stopwatch {
    /// Starts now.
    pub fn start() -> Stopwatch {
        Stopwatch(Instant::now())
    }

    /// Milliseconds since the start.
    pub fn ms(&self) -> f64 {
        self.0.elapsed().as_secs_f64() * 1e3
    }

    /// The instant it started (for deadlines reckoned from it).
    pub fn started(&self) -> Instant {
        self.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_stopwatch_counts_up_in_milliseconds() {
        let w = Stopwatch::start();
        std::thread::sleep(std::time::Duration::from_millis(20));
        let ms = w.ms();
        assert!(ms >= 20.0, "{ms}");
        let since = w.started().elapsed().as_secs_f64() * 1e3;
        assert!(
            since >= ms && since - ms < 1e3,
            "{ms} ms against {since} ms"
        );
    }
}
