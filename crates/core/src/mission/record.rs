//! What survives a crash: the mission's state as written to the state directory.

use super::{DetectionRecord, FalseAlarm, Phase, SurvivorRecord};
use crate::geo::Vec2;
use crate::planner::{Cell, Sighting, StrategyKind};
use serde::{Deserialize, Serialize};

/// Bumped whenever the record's meaning changes; a record of another version is not trusted.
pub const RECORD_VERSION: u32 = 1;

/// A sighting and where the drone was when it planned from it: with the strategy, enough to
/// rebuild the same plan (planning is deterministic).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SightingRecord {
    pub sighting: Sighting,
    pub uav_at: Vec2,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MissionRecord {
    pub version: u32,
    pub phase: Phase,
    pub strategy: StrategyKind,
    pub sightings: Vec<SightingRecord>,
    /// Cells searched since the latest sighting.
    pub searched: Vec<Cell>,
    pub target: Option<Vec2>,
    pub flight_time_s: f64,
    pub return_reason: Option<String>,
    /// The fingerprint of the area searched: a restart over another area does not trust
    /// `searched`. Absent in records written before areas had one.
    #[serde(default)]
    pub area_fingerprint: Option<u64>,
    /// The id the next detection gets: ids stay unique across restarts, so an operator's
    /// late answer names the detection it meant.
    #[serde(default)]
    pub next_detection_id: u32,
    /// The detections asked about, and their answers.
    #[serde(default)]
    pub detections: Vec<DetectionRecord>,
    /// The survivors found: where, when, who confirmed.
    #[serde(default)]
    pub survivors: Vec<SurvivorRecord>,
    /// Rejected zones still holding.
    #[serde(default)]
    pub false_alarms: Vec<FalseAlarm>,
    /// When it was written, on the host's wall clock (the daemon: UTC seconds since 1970;
    /// the simulator: its world's time), so that a restart in the air counts the time the
    /// daemon was down in the flight time. Absent in records written before it was kept, or
    /// by a host with no wall clock: the time down is then not counted.
    #[serde(default)]
    pub written_at_s: Option<f64>,
    /// The mission clock when it was written: a restarted daemon's clock goes on from it (and
    /// the time down), so the times in the record keep their meaning. Absent in older records.
    #[serde(default)]
    pub mission_time_s: Option<f64>,
    /// Reports that came while the drone did not search (a return, a takeover), kept for
    /// the operator's resume. Absent in older records.
    #[serde(default)]
    pub kept_reports: Vec<Sighting>,
}
