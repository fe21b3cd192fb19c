//! Where a detection's question to the operator stands. In the report types because the
//! mission, the fleet's news and the record all carry it.

use serde::{Deserialize, Serialize};

/// Where a detection's question to the operator stands: the mission asks it, the fleet's
/// news and the record carry it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DetectionState {
    /// The drone is over it, waiting for the answer.
    Confirming,
    /// Nobody answered in time; it may still be answered by id.
    Unconfirmed,
    Confirmed,
    Rejected,
    /// It came while another was asked about: asked next, once the search is back (it may
    /// be answered by id before).
    Queued,
}

impl DetectionState {
    pub fn name(self) -> &'static str {
        match self {
            DetectionState::Confirming => "confirming",
            DetectionState::Unconfirmed => "unconfirmed",
            DetectionState::Confirmed => "confirmed",
            DetectionState::Rejected => "rejected",
            DetectionState::Queued => "queued",
        }
    }

    /// Still a question: asked now, waiting its turn, or unanswered.
    pub fn is_open(self) -> bool {
        matches!(
            self,
            DetectionState::Confirming | DetectionState::Queued | DetectionState::Unconfirmed
        )
    }
}
