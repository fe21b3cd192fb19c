//! Mission time for the host: the system's monotonic clock in `sarpilot run`, the simulated
//! vehicle's in the demo, so the same mission flies in vehicle time at any speed-up with no
//! limit scaled by hand.

use std::sync::Arc;
use std::time::Instant;

#[derive(Clone)]
pub enum Clock {
    /// Seconds since this instant.
    System(Instant),
    /// Seconds as the source reads them (a simulated vehicle's clock).
    Source(Arc<dyn Fn() -> f64 + Send + Sync>),
}

impl Clock {
    /// The system's clock, from now.
    pub fn system() -> Self {
        Clock::System(Instant::now())
    }

    pub fn now_s(&self) -> f64 {
        match self {
            Clock::System(started) => started.elapsed().as_secs_f64(),
            Clock::Source(read) => read(),
        }
    }

    /// The wall clock less this clock, read now: what the mission stamps its records with
    /// (`Mission::set_wall_clock`), so a restart in the air counts the time the daemon was
    /// down. The system's: UTC seconds since 1970 (none before 1970, a clock never set). A
    /// source's: its own time, which goes on while a daemon reading it restarts.
    pub fn wall_clock_offset_s(&self) -> Option<f64> {
        match self {
            Clock::System(started) => std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .ok()
                .map(|since| since.as_secs_f64() - started.elapsed().as_secs_f64()),
            Clock::Source(_) => Some(0.0),
        }
    }

    /// This clock as a function, for the vehicle link to stamp telemetry on: every age the
    /// mission reads is then in mission seconds.
    pub fn reader(&self) -> crate::vehicle::LinkClock {
        match self {
            Clock::System(started) => {
                let started = *started;
                Arc::new(move || started.elapsed().as_secs_f64())
            }
            Clock::Source(read) => read.clone(),
        }
    }
}

impl std::fmt::Debug for Clock {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Clock::System(started) => write!(f, "Clock::System({started:?})"),
            Clock::Source(_) => f.write_str("Clock::Source"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_source_clock_reads_its_source() {
        let clock = Clock::Source(Arc::new(|| 42.5));
        assert_eq!(clock.now_s(), 42.5);
        assert_eq!(clock.wall_clock_offset_s(), Some(0.0));
        assert!(Clock::system().now_s() >= 0.0);
        // The system's: UTC, well after 2020 on any clock that was ever set.
        let offset = Clock::system().wall_clock_offset_s();
        assert!(offset.is_some_and(|o| o > 1.5e9), "{offset:?}");
    }
}
