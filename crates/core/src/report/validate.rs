//! The checks every report and detection passes, whatever its input, before the mission sees
//! it. A rejection names its reason; nothing here panics on what a sender can put in a report.

use super::{Detection, ObserverReport};
use crate::area::Area;
use crate::geo::{LatLon, MissionFrame, Vec2};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;

/// Limits of the checks (`[reports]` in the configuration).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ValidationConfig {
    /// A report may lie this far outside the search area (a survivor walking in).
    pub area_margin_m: f64,
    /// Sender clocks may run this far ahead of ours.
    pub max_future_s: f64,
    /// Older reports are rejected: the survivor has moved on too far.
    pub max_age_s: f64,
    /// At most one accepted report per observer (or detection per detector) this often.
    pub min_interval_s: f64,
    /// Fastest plausible survivor, m/s (a swimmer drifting in a current).
    pub max_speed_mps: f64,
    /// Detections below this confidence are not acted on.
    pub min_detection_confidence: f32,
    /// Distinct observers and detectors remembered; a new one beyond this makes the table
    /// forget the one silent longest, so a flood of ids neither grows memory nor locks out
    /// a new observer.
    pub max_senders: usize,
}

impl Default for ValidationConfig {
    fn default() -> Self {
        Self {
            area_margin_m: 200.0,
            max_future_s: 5.0,
            max_age_s: 600.0,
            min_interval_s: 1.0,
            max_speed_mps: 10.0,
            min_detection_confidence: 0.5,
            max_senders: 256,
        }
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Rejection {
    #[error("{0} is not a finite number")]
    NotFinite(&'static str),
    #[error("latitude {0} is outside [-90, 90]")]
    LatitudeOutOfRange(f64),
    #[error("longitude {0} is outside [-180, 180]")]
    LongitudeOutOfRange(f64),
    #[error("heading {0} is outside [0, 360)")]
    HeadingOutOfRange(f32),
    #[error("{field} {value} is outside [0, {max}]")]
    OutOfRange {
        field: &'static str,
        value: f32,
        max: f64,
    },
    #[error("position is {distance_m:.0} m outside the search area (margin {margin_m:.0} m)")]
    OutsideArea { distance_m: f64, margin_m: f64 },
    #[error("time is {ahead_s:.1} s in the future (tolerance {tolerance_s:.1} s)")]
    InFuture { ahead_s: f64, tolerance_s: f64 },
    #[error("report is {age_s:.0} s old (limit {limit_s:.0} s)")]
    TooOld { age_s: f64, limit_s: f64 },
    #[error("sequence {sequence} of sender {sender} replayed (last accepted {last})")]
    Replayed {
        sender: u32,
        sequence: u32,
        last: u32,
    },
    #[error(
        "sender {sender} rate-limited: {since_s:.2} s since its last accepted (minimum {min_s:.2} s)"
    )]
    RateLimited {
        sender: u32,
        since_s: f64,
        min_s: f64,
    },
    #[error("confidence {confidence} is below the threshold {threshold}")]
    LowConfidence { confidence: f32, threshold: f32 },
    #[error("home position not known yet: cannot place the report")]
    NoHome,
    #[error("unsigned message on a link that requires signing")]
    Unsigned,
    #[error("bad signature")]
    BadSignature,
    #[error("signature timestamp replayed or too old")]
    StaleSignature,
    #[error("signature timestamp ahead of our clock (a sender's clock set wrong)")]
    FutureSignature,
    #[error("unknown operator command {0}")]
    UnknownCommand(f32),
}

impl Rejection {
    /// A short stable name, for the journal's REJECT_REASON field and counters.
    pub fn kind(&self) -> &'static str {
        match self {
            Rejection::NotFinite(_) => "not-finite",
            Rejection::LatitudeOutOfRange(_) | Rejection::LongitudeOutOfRange(_) => {
                "coordinate-out-of-range"
            }
            Rejection::HeadingOutOfRange(_) => "heading-out-of-range",
            Rejection::OutOfRange { .. } => "value-out-of-range",
            Rejection::OutsideArea { .. } => "outside-area",
            Rejection::InFuture { .. } => "in-future",
            Rejection::TooOld { .. } => "too-old",
            Rejection::Replayed { .. } => "sequence-replayed",
            Rejection::RateLimited { .. } => "rate-limited",
            Rejection::LowConfidence { .. } => "low-confidence",
            Rejection::NoHome => "no-home",
            Rejection::Unsigned => "unsigned",
            Rejection::BadSignature => "bad-signature",
            Rejection::StaleSignature => "stale-signature",
            Rejection::FutureSignature => "future-signature",
            Rejection::UnknownCommand(_) => "unknown-command",
        }
    }

    /// Worth sending again later (MAV_RESULT_TEMPORARILY_REJECTED rather than DENIED).
    pub fn is_temporary(&self) -> bool {
        matches!(self, Rejection::NoHome | Rejection::RateLimited { .. })
    }
}

/// A report that passed, in the mission's frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Accepted {
    pub position: Vec2,
    pub heading_deg: f64,
    /// How long ago the sighting was, by our clock.
    pub age_s: f64,
    pub speed_mps: Option<f64>,
    pub position_sigma_m: Option<f64>,
    pub heading_sigma_deg: Option<f64>,
}

#[derive(Debug, Clone, Copy)]
struct SenderState {
    last_sequence: u32,
    last_accepted_us: u64,
}

/// The checks with their memory: last sequence and time per observer and per detector.
pub struct Validator {
    config: ValidationConfig,
    area: Area,
    observers: HashMap<u32, SenderState>,
    detectors: HashMap<u32, SenderState>,
}

impl Validator {
    pub fn new(config: ValidationConfig, area: Area) -> Self {
        Self {
            config,
            area,
            observers: HashMap::new(),
            detectors: HashMap::new(),
        }
    }

    /// The search area reports are placed in.
    pub fn area(&self) -> &Area {
        &self.area
    }

    /// A new search area (the fence or the file changed in flight): later reports are
    /// placed in it.
    pub fn set_area(&mut self, area: Area) {
        self.area = area;
    }

    /// Observers and detectors remembered now.
    pub fn senders(&self) -> usize {
        self.observers.len() + self.detectors.len()
    }

    pub fn config(&self) -> &ValidationConfig {
        &self.config
    }

    /// Checks a report at `now_us` (our UTC clock); `frame` places it relative to home.
    pub fn check_report(
        &mut self,
        report: &ObserverReport,
        frame: Option<&MissionFrame>,
        now_us: u64,
    ) -> Result<Accepted, Rejection> {
        let heading = report.heading_deg;
        if !heading.is_finite() {
            return Err(Rejection::NotFinite("heading"));
        }
        if !(0.0..360.0).contains(&heading) {
            return Err(Rejection::HeadingOutOfRange(heading));
        }
        let speed = optional(report.speed_mps, "speed", self.config.max_speed_mps)?;
        let position_sigma = optional(report.position_sigma_m, "position sigma", 10_000.0)?;
        let heading_sigma = optional(report.heading_sigma_deg, "heading sigma", 180.0)?;
        // Within the margin, a report is taken to the nearest point of the area: the search
        // cannot leave the area, and the planner would otherwise drop what the ground was
        // told was accepted.
        let position = clamp_into(&self.area, self.place(report.lat_e7, report.lon_e7, frame)?);
        let age_s = self.age(report.time_usec, now_us)?;
        let config = &self.config;
        admit(
            &mut self.observers,
            config,
            report.observer_id,
            report.sequence,
            now_us,
        )?;
        Ok(Accepted {
            position,
            heading_deg: f64::from(heading),
            age_s,
            speed_mps: speed,
            position_sigma_m: position_sigma,
            heading_sigma_deg: heading_sigma,
        })
    }

    /// Checks a detection; returns where the survivor is, in the mission's frame.
    pub fn check_detection(
        &mut self,
        detection: &Detection,
        frame: Option<&MissionFrame>,
        now_us: u64,
    ) -> Result<Vec2, Rejection> {
        let confidence = detection.confidence;
        if !confidence.is_finite() {
            return Err(Rejection::NotFinite("confidence"));
        }
        if !(0.0..=1.0).contains(&confidence) {
            return Err(Rejection::OutOfRange {
                field: "confidence",
                value: confidence,
                max: 1.0,
            });
        }
        let position = self.place(detection.lat_e7, detection.lon_e7, frame)?;
        self.age(detection.time_usec, now_us)?;
        let threshold = self.config.min_detection_confidence;
        if confidence < threshold {
            return Err(Rejection::LowConfidence {
                confidence,
                threshold,
            });
        }
        let config = &self.config;
        admit(
            &mut self.detectors,
            config,
            detection.detector_id,
            detection.sequence,
            now_us,
        )?;
        Ok(position)
    }

    fn place(
        &self,
        lat_e7: i32,
        lon_e7: i32,
        frame: Option<&MissionFrame>,
    ) -> Result<Vec2, Rejection> {
        let point = LatLon {
            lat_deg: f64::from(lat_e7) * 1e-7,
            lon_deg: f64::from(lon_e7) * 1e-7,
        };
        if !(-90.0..=90.0).contains(&point.lat_deg) {
            return Err(Rejection::LatitudeOutOfRange(point.lat_deg));
        }
        if !(-180.0..=180.0).contains(&point.lon_deg) {
            return Err(Rejection::LongitudeOutOfRange(point.lon_deg));
        }
        let frame = frame.ok_or(Rejection::NoHome)?;
        let position = frame.to_mission(point);
        let distance_m = distance_outside(&self.area, position);
        let margin_m = self.config.area_margin_m;
        if distance_m.is_nan() || distance_m > margin_m {
            return Err(Rejection::OutsideArea {
                distance_m,
                margin_m,
            });
        }
        Ok(position)
    }

    fn age(&self, time_us: u64, now_us: u64) -> Result<f64, Rejection> {
        // Signed difference in seconds; u64 microseconds fit an f64 to well under 1 µs.
        let age_s = (now_us as f64 - time_us as f64) * 1e-6;
        if -age_s > self.config.max_future_s {
            return Err(Rejection::InFuture {
                ahead_s: -age_s,
                tolerance_s: self.config.max_future_s,
            });
        }
        if age_s > self.config.max_age_s {
            return Err(Rejection::TooOld {
                age_s,
                limit_s: self.config.max_age_s,
            });
        }
        Ok(age_s.max(0.0))
    }
}

/// NaN means "not given"; anything else must be finite and within [0, max].
fn optional(value: f32, field: &'static str, max: f64) -> Result<Option<f64>, Rejection> {
    if value.is_nan() {
        return Ok(None);
    }
    if !value.is_finite() {
        return Err(Rejection::NotFinite(field));
    }
    if !(0.0..=max).contains(&f64::from(value)) {
        return Err(Rejection::OutOfRange { field, value, max });
    }
    Ok(Some(f64::from(value)))
}

/// Sequence and rate checks for one sender; records the sender when it passes. A sender
/// silent for longer than a report may be old is forgotten (its sequence too): nothing it sent
/// can pass the age check again, so that opens no replay, and a sequence of u32::MAX does not
/// lock anyone out for the rest of the flight. A full table forgets the sender silent the
/// longest: a flood of ids (possible only without signing, where anyone may report anyway)
/// must not lock out a real observer; a replay of a forgotten sender's report repeats a
/// sighting the mission already has.
fn admit(
    senders: &mut HashMap<u32, SenderState>,
    config: &ValidationConfig,
    sender: u32,
    sequence: u32,
    now_us: u64,
) -> Result<(), Rejection> {
    let forget_before_us =
        now_us.saturating_sub(((config.max_age_s + config.max_future_s) * 1e6) as u64);
    match senders.get(&sender) {
        Some(known) if known.last_accepted_us >= forget_before_us => {
            if sequence <= known.last_sequence {
                return Err(Rejection::Replayed {
                    sender,
                    sequence,
                    last: known.last_sequence,
                });
            }
            let since_s = now_us.saturating_sub(known.last_accepted_us) as f64 * 1e-6;
            if since_s < config.min_interval_s {
                return Err(Rejection::RateLimited {
                    sender,
                    since_s,
                    min_s: config.min_interval_s,
                });
            }
        }
        Some(_) => {}
        None if senders.len() >= config.max_senders => {
            let stalest = senders
                .iter()
                .min_by_key(|(_, s)| s.last_accepted_us)
                .map(|(id, _)| *id);
            if let Some(id) = stalest {
                senders.remove(&id);
            }
        }
        None => {}
    }
    senders.insert(
        sender,
        SenderState {
            last_sequence: sequence,
            last_accepted_us: now_us,
        },
    );
    Ok(())
}

/// The point of the area's polygon nearest `point`.
fn clamp_into(area: &Area, point: Vec2) -> Vec2 {
    area.clamp(point)
}

/// How far `point` lies outside the area's polygon; 0 inside, NaN for a point that is not
/// finite.
fn distance_outside(area: &Area, point: Vec2) -> f64 {
    if point.is_finite() {
        area.distance_outside(point)
    } else {
        f64::NAN
    }
}

#[cfg(test)]
mod tests;
