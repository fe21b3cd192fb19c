//! Mission time for the host: the system's monotonic clock in `sarpilot run`, the simulated
//! vehicle's in the demo, so the same mission flies in vehicle time at any speed-up with no
//! limit scaled by hand.

use std::sync::Arc;
use std::time::Instant;

#[derive(Clone)]
pub enum Clock {
    /// `base_s` plus the seconds since `started`.
    System { started: Instant, base_s: f64 },
    /// Seconds as the source reads them (a simulated vehicle's clock).
    Source(Arc<dyn Fn() -> f64 + Send + Sync>),
}

impl Clock {
    /// The system's clock, from 0 now.
    pub fn system() -> Self {
        Self::system_from(0.0)
    }

    /// The system's clock, reading `base_s` now.
    pub fn system_from(base_s: f64) -> Self {
        Clock::System {
            started: Instant::now(),
            base_s: if base_s.is_finite() {
                base_s.max(0.0)
            } else {
                0.0
            },
        }
    }

    /// The system's clock for a daemon restarted from a record written at mission time
    /// `record_mission_s`, at `record_wall_s` on the wall clock, which reads `wall_now_s`:
    /// it goes on from the record's time plus the time down, so the times the record holds
    /// (its reports', its detections') keep their ages. A restart otherwise began again at
    /// 0, and a report 300 s old was taken as made 300 s in the future. Without both stamps,
    /// or with a wall clock that went back (not set yet, after a reboot), from the record's
    /// time alone.
    pub fn continuing(
        record_mission_s: Option<f64>,
        record_wall_s: Option<f64>,
        wall_now_s: Option<f64>,
    ) -> Self {
        let Some(mission) = record_mission_s.filter(|t| t.is_finite() && *t >= 0.0) else {
            return Self::system();
        };
        let down = match (record_wall_s, wall_now_s) {
            (Some(then), Some(now)) if (now - then).is_finite() => (now - then).max(0.0),
            _ => 0.0,
        };
        Self::system_from(mission + down)
    }

    pub fn now_s(&self) -> f64 {
        match self {
            Clock::System { started, base_s } => base_s + started.elapsed().as_secs_f64(),
            Clock::Source(read) => read(),
        }
    }

    /// The wall clock less this clock, read now: what the mission stamps its records with
    /// (`Mission::set_wall_clock`), so a restart in the air counts the time the daemon was
    /// down. The system's: UTC seconds since 1970 (none before 1970, a clock never set). A
    /// source's: its own time, which goes on while a daemon reading it restarts.
    pub fn wall_clock_offset_s(&self) -> Option<f64> {
        match self {
            Clock::System { .. } => wall_clock_now_s().map(|wall| wall - self.now_s()),
            Clock::Source(_) => Some(0.0),
        }
    }

    /// This clock as a function, for the vehicle link to stamp telemetry on: every age the
    /// mission reads is then in mission seconds.
    pub fn reader(&self) -> crate::vehicle::LinkClock {
        match self {
            Clock::System { started, base_s } => {
                let (started, base_s) = (*started, *base_s);
                Arc::new(move || base_s + started.elapsed().as_secs_f64())
            }
            Clock::Source(read) => read.clone(),
        }
    }
}

/// UTC seconds since 1970 on the system's wall clock; none before 1970 (a clock never set).
pub fn wall_clock_now_s() -> Option<f64> {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .ok()
        .map(|since| since.as_secs_f64())
}

impl std::fmt::Debug for Clock {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Clock::System { started, base_s } => {
                write!(f, "Clock::System({started:?} at {base_s} s)")
            }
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

    #[test]
    fn a_restarted_clock_goes_on_from_the_records_time_and_the_time_down() {
        let near = |clock: Clock, expected: f64| (clock.now_s() - expected).abs() < 0.5;
        // Written at 300 s of mission time, 39 s ago on the wall clock.
        assert!(near(
            Clock::continuing(Some(300.0), Some(1e9), Some(1e9 + 39.0)),
            339.0
        ));
        // The wall clock went back (not set yet after a reboot): no time down counted.
        assert!(near(
            Clock::continuing(Some(300.0), Some(1e9), Some(5.0)),
            300.0
        ));
        assert!(near(Clock::continuing(Some(300.0), None, None), 300.0));
        // An older record without its mission time, or a garbled one: from 0, as before.
        assert!(near(
            Clock::continuing(None, Some(1e9), Some(1e9 + 39.0)),
            0.0
        ));
        assert!(near(Clock::continuing(Some(f64::NAN), None, None), 0.0));
        assert!(near(Clock::continuing(Some(-5.0), None, None), 0.0));
        assert!(near(
            Clock::continuing(Some(f64::INFINITY), None, None),
            0.0
        ));
        // Its offset to the wall clock follows.
        let offset = Clock::continuing(Some(300.0), None, None).wall_clock_offset_s();
        let plain = Clock::system().wall_clock_offset_s();
        assert!(
            matches!((offset, plain), (Some(o), Some(p)) if (p - o - 300.0).abs() < 0.5),
            "{offset:?} {plain:?}"
        );
    }
}
