//! The vehicle's recent pose, on the autopilot's boot clock, and that clock on the host's.
//!
//! ATTITUDE and LOCAL_POSITION_NED carry `time_boot_ms`, the autopilot's clock; a camera
//! frame carries the host's clock (CLOCK_MONOTONIC). [`BootClock`] relates the two from
//! arrival times: every message arrives some transport delay after its stamp, never before,
//! so the smallest `arrival - stamp` over a window is the offset plus the shortest delay (a
//! minimum filter: late messages, however late, do not move it). The window slides, so a
//! drift of the two crystals (tens of ppm) is followed. [`PoseHistory`] keeps a few seconds
//! of both messages and interpolates them at a frame's time.

use super::Attitude;
use std::collections::VecDeque;

/// A clock that goes back by more than this is a reboot: its history is dropped.
const REBOOT_BACKSTEP_MS: f64 = 2_000.0;

/// The offset between the autopilot's boot clock and the host's, by a sliding minimum.
#[derive(Debug, Clone)]
pub struct BootClock {
    /// Per bucket of host time: its start and the smallest `arrival - stamp` in it, µs.
    buckets: VecDeque<(u64, i64)>,
    bucket_us: u64,
    window: usize,
    last_stamp_ms: Option<u32>,
}

impl Default for BootClock {
    fn default() -> Self {
        Self::new(1_000_000, 20)
    }
}

impl BootClock {
    /// Minimum over `window` buckets of `bucket_us` of host time each.
    pub fn new(bucket_us: u64, window: usize) -> Self {
        Self {
            buckets: VecDeque::new(),
            bucket_us: bucket_us.max(1),
            window: window.max(1),
            last_stamp_ms: None,
        }
    }

    /// A message stamped `stamp_ms` by the autopilot arrived at `arrival_us` (host clock).
    pub fn observe(&mut self, stamp_ms: u32, arrival_us: u64) {
        if self
            .last_stamp_ms
            .is_some_and(|last| f64::from(stamp_ms) + REBOOT_BACKSTEP_MS < f64::from(last))
        {
            self.buckets.clear();
        }
        self.last_stamp_ms = Some(stamp_ms);
        let offset = i64::try_from(arrival_us).unwrap_or(i64::MAX) - i64::from(stamp_ms) * 1_000;
        let bucket = arrival_us - arrival_us % self.bucket_us;
        match self.buckets.back_mut() {
            Some((start, min)) if *start == bucket => *min = (*min).min(offset),
            Some((start, _)) if *start > bucket => {
                // The host clock went back (it is monotonic: only a test does this).
                self.buckets.clear();
                self.buckets.push_back((bucket, offset));
            }
            _ => {
                self.buckets.push_back((bucket, offset));
                while self.buckets.len() > self.window {
                    self.buckets.pop_front();
                }
            }
        }
    }

    /// Host time minus boot time, µs: `None` before the first message.
    pub fn offset_us(&self) -> Option<i64> {
        self.buckets.iter().map(|&(_, min)| min).min()
    }

    /// The autopilot's boot time (ms, fractional) at a host time (µs).
    pub fn boot_ms_at(&self, host_us: u64) -> Option<f64> {
        let offset = self.offset_us()?;
        Some((host_us as f64 - offset as f64) / 1_000.0)
    }
}

/// One ATTITUDE: the angles and their rates (rad/s, body axes, used to extrapolate a little).
#[derive(Debug, Clone, Copy, PartialEq)]
struct AttitudeSample {
    time_ms: f64,
    attitude: Attitude,
    rates: [f64; 3],
}

/// One LOCAL_POSITION_NED: position and velocity.
#[derive(Debug, Clone, Copy, PartialEq)]
struct PositionSample {
    time_ms: f64,
    ned: [f64; 3],
    velocity: [f64; 3],
}

/// The pose at one time, in the autopilot's local NED frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LocalPose {
    pub ned: [f64; 3],
    pub attitude: Attitude,
}

#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum PoseError {
    #[error("no {0} from the autopilot yet")]
    Missing(&'static str),
    #[error("the frame is {ms:.0} ms older than the pose history")]
    TooOld { ms: f64 },
    #[error("the frame is {ms:.0} ms newer than the latest {what}")]
    TooNew { what: &'static str, ms: f64 },
}

/// A few seconds of ATTITUDE and LOCAL_POSITION_NED on the boot clock.
#[derive(Debug, Clone)]
pub struct PoseHistory {
    attitudes: VecDeque<AttitudeSample>,
    positions: VecDeque<PositionSample>,
    /// How far back the history reaches.
    span_ms: f64,
    /// How far past the latest sample a frame may be (extrapolated with the rates).
    extrapolate_ms: f64,
}

impl Default for PoseHistory {
    fn default() -> Self {
        Self::new(5_000.0, 150.0)
    }
}

impl PoseHistory {
    pub fn new(span_ms: f64, extrapolate_ms: f64) -> Self {
        Self {
            attitudes: VecDeque::new(),
            positions: VecDeque::new(),
            span_ms,
            extrapolate_ms,
        }
    }

    /// ATTITUDE: angles (rad) and body rates (rad/s). Samples out of order are dropped; a
    /// clock that goes back (a reboot) starts the history again.
    pub fn push_attitude(&mut self, time_boot_ms: u32, attitude: Attitude, rates: [f64; 3]) {
        if !attitude.is_finite() || !rates.iter().all(|r| r.is_finite()) {
            return;
        }
        let time_ms = f64::from(time_boot_ms);
        push(
            &mut self.attitudes,
            AttitudeSample {
                time_ms,
                attitude,
                rates,
            },
            |s| s.time_ms,
            self.span_ms,
        );
    }

    /// LOCAL_POSITION_NED: position (m) and velocity (m/s), north, east, down.
    pub fn push_position(&mut self, time_boot_ms: u32, ned: [f64; 3], velocity: [f64; 3]) {
        if !ned.iter().chain(&velocity).all(|v| v.is_finite()) {
            return;
        }
        let time_ms = f64::from(time_boot_ms);
        push(
            &mut self.positions,
            PositionSample {
                time_ms,
                ned,
                velocity,
            },
            |s| s.time_ms,
            self.span_ms,
        );
    }

    /// The pose at `time_ms` on the boot clock: interpolated between the samples around
    /// it, or extrapolated a little past the latest.
    pub fn at(&self, time_ms: f64) -> Result<LocalPose, PoseError> {
        let attitude = around(
            &self.attitudes,
            time_ms,
            |s| s.time_ms,
            "ATTITUDE",
            self.extrapolate_ms,
        )
        .map(|found| match found {
            Around::Between(a, b, k) => Attitude {
                roll: lerp_angle(a.attitude.roll, b.attitude.roll, k),
                pitch: lerp_angle(a.attitude.pitch, b.attitude.pitch, k),
                yaw: lerp_angle(a.attitude.yaw, b.attitude.yaw, k),
            },
            Around::After(a, dt_ms) => {
                // Euler rates from body rates would need the angles; for the fraction of
                // a second allowed here, body rates are close enough near level.
                let dt = dt_ms / 1_000.0;
                Attitude {
                    roll: a.attitude.roll + a.rates[0] * dt,
                    pitch: a.attitude.pitch + a.rates[1] * dt,
                    yaw: a.attitude.yaw + a.rates[2] * dt,
                }
            }
        })?;
        let ned = around(
            &self.positions,
            time_ms,
            |s| s.time_ms,
            "LOCAL_POSITION_NED",
            self.extrapolate_ms,
        )
        .map(|found| match found {
            Around::Between(a, b, k) => [0, 1, 2].map(|i| a.ned[i] + (b.ned[i] - a.ned[i]) * k),
            Around::After(a, dt_ms) => {
                [0, 1, 2].map(|i| a.ned[i] + a.velocity[i] * dt_ms / 1_000.0)
            }
        })?;
        Ok(LocalPose { ned, attitude })
    }
}

fn push<T>(samples: &mut VecDeque<T>, sample: T, time: impl Fn(&T) -> f64, span_ms: f64) {
    let t = time(&sample);
    if let Some(last) = samples.back().map(&time) {
        if t + REBOOT_BACKSTEP_MS < last {
            samples.clear();
        } else if t <= last {
            return;
        }
    }
    samples.push_back(sample);
    while samples.front().is_some_and(|s| time(s) < t - span_ms) {
        samples.pop_front();
    }
}

enum Around<'a, T> {
    /// Between two samples, the fraction of the way from the first.
    Between(&'a T, &'a T, f64),
    /// This long (ms) past the latest.
    After(&'a T, f64),
}

fn around<'a, T>(
    samples: &'a VecDeque<T>,
    t: f64,
    time: impl Fn(&T) -> f64,
    what: &'static str,
    extrapolate_ms: f64,
) -> Result<Around<'a, T>, PoseError> {
    let (Some(first), Some(last)) = (samples.front(), samples.back()) else {
        return Err(PoseError::Missing(what));
    };
    if t < time(first) {
        return Err(PoseError::TooOld {
            ms: time(first) - t,
        });
    }
    if t >= time(last) {
        let ahead = t - time(last);
        return if ahead <= extrapolate_ms {
            Ok(Around::After(last, ahead))
        } else {
            Err(PoseError::TooNew { what, ms: ahead })
        };
    }
    // The first sample after t; the one before it is at or before t.
    let next = samples.partition_point(|s| time(s) <= t);
    let (a, b) = (&samples[next - 1], &samples[next]);
    let k = (t - time(a)) / (time(b) - time(a));
    Ok(Around::Between(a, b, k))
}

/// From `a` toward `b` by `k`, the short way round.
fn lerp_angle(a: f64, b: f64, k: f64) -> f64 {
    let d = (b - a).sin().atan2((b - a).cos());
    a + d * k
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_offset_is_the_fastest_arrival_and_late_ones_do_not_move_it() {
        let mut clock = BootClock::default();
        assert_eq!(clock.boot_ms_at(0), None);
        let offset_us: u64 = 7_000_000;
        // Delays of 3 to 40 ms, in a repeating pattern, at 50 Hz for 3 s.
        for i in 0..150u32 {
            let stamp_ms = 1_000 + i * 20;
            let delay_us = 3_000 + u64::from((i * 7_919) % 37) * 1_000;
            clock.observe(stamp_ms, u64::from(stamp_ms) * 1_000 + offset_us + delay_us);
        }
        assert_eq!(clock.offset_us(), Some(7_003_000));
        // A frame at host time 7.5 s + 3 ms was at boot time 500 ms.
        let at = clock.boot_ms_at(7_503_000).unwrap();
        assert!((at - 500.0).abs() < 1e-9, "{at}");
        // A burst of very late messages changes nothing.
        for i in 150..160u32 {
            let stamp_ms = 1_000 + i * 20;
            clock.observe(stamp_ms, u64::from(stamp_ms) * 1_000 + offset_us + 900_000);
        }
        assert_eq!(clock.offset_us(), Some(7_003_000));
    }

    #[test]
    fn the_window_follows_a_drifting_clock_and_a_reboot_starts_afresh() {
        let mut clock = BootClock::new(1_000_000, 5);
        // The autopilot's clock runs 100 ppm slow: the offset grows 100 µs a second.
        for s in 0..60u64 {
            for k in 0..10u64 {
                let host_us = s * 1_000_000 + k * 100_000;
                let stamp_ms = ((host_us as f64) * (1.0 - 1e-4) / 1_000.0) as u32;
                clock.observe(stamp_ms, host_us + 2_000);
            }
        }
        // After 60 s the offset is ~6 ms; a window of 5 s lags it by at most ~0.5 ms.
        let offset = clock.offset_us().unwrap();
        assert!((offset - 8_000).abs() <= 1_000, "{offset}");
        // A reboot: the boot clock starts at 0 again, 100 s of host time in.
        clock.observe(50, 100_000_000);
        assert_eq!(clock.offset_us(), Some(100_000_000 - 50_000));
    }

    fn level(yaw_deg: f64) -> Attitude {
        Attitude::from_degrees(0.0, 0.0, yaw_deg)
    }

    #[test]
    fn the_pose_is_interpolated_between_samples_and_extrapolated_a_little() {
        let mut history = PoseHistory::new(1_000.0, 100.0);
        assert_eq!(history.at(0.0), Err(PoseError::Missing("ATTITUDE")));
        history.push_attitude(1_000, level(350.0), [0.0, 0.0, 0.0]);
        history.push_attitude(
            1_020,
            Attitude::from_degrees(2.0, 0.0, 10.0),
            [0.0, 0.0, 1.0],
        );
        assert_eq!(
            history.at(1_010.0),
            Err(PoseError::Missing("LOCAL_POSITION_NED"))
        );
        history.push_position(1_000, [0.0, 0.0, -20.0], [10.0, 0.0, 0.0]);
        history.push_position(1_040, [0.4, 0.0, -20.0], [10.0, 0.0, 0.0]);
        let mid = history.at(1_010.0).unwrap();
        // Yaw across north: 350 -> 10 passes 0, not 180.
        let yaw = mid.attitude.yaw;
        assert!(yaw.sin().abs() < 1e-9 && yaw.cos() > 0.0, "{mid:?}");
        assert!((mid.attitude.roll.to_degrees() - 1.0).abs() < 1e-9);
        assert!((mid.ned[0] - 0.1).abs() < 1e-9);
        // 30 ms past the last attitude (1 rad/s of yaw) and 0 past the last position.
        let after = history.at(1_050.0).unwrap();
        assert!((after.attitude.yaw - (10f64.to_radians() + 0.03)).abs() < 1e-9);
        assert!((after.ned[0] - 0.5).abs() < 1e-9);
        assert_eq!(history.at(990.0), Err(PoseError::TooOld { ms: 10.0 }));
        assert!(matches!(
            history.at(1_200.0),
            Err(PoseError::TooNew {
                what: "ATTITUDE",
                ..
            })
        ));
        // Out of order: dropped. Old samples fall off the back.
        history.push_attitude(1_010, level(90.0), [0.0; 3]);
        assert!((history.at(1_010.0).unwrap().attitude.roll.to_degrees() - 1.0).abs() < 1e-9);
        history.push_attitude(2_500, level(0.0), [0.0; 3]);
        history.push_position(2_500, [0.0, 0.0, -20.0], [0.0; 3]);
        assert!(matches!(history.at(1_010.0), Err(PoseError::TooOld { .. })));
        // A reboot restarts the history.
        history.push_attitude(100, level(45.0), [0.0; 3]);
        history.push_position(100, [1.0, 2.0, -3.0], [0.0; 3]);
        let rebooted = history.at(100.0).unwrap();
        assert!((rebooted.attitude.yaw.to_degrees() - 45.0).abs() < 1e-9);
        // Garbage is not kept.
        history.push_attitude(
            300,
            Attitude {
                roll: f64::NAN,
                ..level(0.0)
            },
            [0.0; 3],
        );
        assert!(matches!(history.at(300.0), Err(PoseError::TooNew { .. })));
    }
}
