//! Several drones, one search: what a mission shares with the fleet and what it knows of the
//! others, sans-IO. The mission publishes its news ([`FleetNews`], as
//! `Action::Fleet`) and hears the others' ([`FleetMessage`], as `Event::Fleet`); the host
//! carries them (the daemon over Zenoh, the simulator on a simulated bus) and converts
//! positions and times into each mission's own frame and clock.

pub mod allocation;
mod state;

pub use allocation::DroneId;
pub use state::{AreaNotice, FleetState, LandingTurn, Separation, Verdict};

use crate::geo::Vec2;
use crate::phase::Phase;
use crate::planner::Sighting;
use crate::report::DetectionState;

/// How a mission takes part in a fleet.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FleetSettings {
    pub drone_id: DroneId,
    /// A member not heard for this long is gone: the others take over its cells.
    pub silence_timeout_s: f64,
    /// A look this old says nothing about a moving survivor: its cell may be flown again.
    pub look_staleness_s: f64,
    /// The mission's status goes out this often.
    pub status_interval_s: f64,
    /// This drone's altitude layer, 0 the lowest (its rank in the fleet), of `layers`:
    /// it flies `layer_spacing_m` above the layer below, so two drones of a fleet are
    /// always that far apart vertically wherever they are, except while climbing.
    pub layer: u16,
    pub layers: u16,
    pub layer_spacing_m: f64,
    /// The take-offs from a shared launch point go from the top layer down, one every
    /// this long: a drone climbs only once the one of the layer above is this much higher,
    /// so no climb crosses another drone. Kept by each drone's own clock from its checks
    /// passing, so it needs no network.
    pub take_off_stagger_s: f64,
    /// The horizontal keep-out around another drone less than a layer apart vertically
    /// (or landing, which comes down through every layer below it): no leg is flown into
    /// it, and landings at a shared home go one at a time.
    pub keep_out_m: f64,
    /// A member silent in the air is taken to be on its autopilot's return, over its home,
    /// for at most this long; 0: as long as this drone's own return would take from there,
    /// with a margin (`FleetState::presumed_return`).
    pub silent_return_s: f64,
}

impl FleetSettings {
    pub fn new(drone_id: DroneId) -> Self {
        Self {
            drone_id,
            silence_timeout_s: 5.0,
            look_staleness_s: 120.0,
            status_interval_s: 1.0,
            layer: 0,
            layers: 1,
            layer_spacing_m: 10.0,
            take_off_stagger_s: 5.0,
            keep_out_m: 15.0,
            silent_return_s: 0.0,
        }
    }

    /// Two drones closer than this vertically are in the same layer (80 % of the spacing:
    /// altitudes hold to a metre or two).
    pub fn same_layer_m(&self) -> f64 {
        0.8 * self.layer_spacing_m
    }

    /// How much higher than the search altitude this drone flies.
    pub fn layer_offset_m(&self) -> f64 {
        f64::from(self.layer) * self.layer_spacing_m
    }

    /// How long after its checks pass this drone takes off: the top layer first.
    pub fn take_off_delay_s(&self) -> f64 {
        let above = self.layers.saturating_sub(1).saturating_sub(self.layer);
        f64::from(above) * self.take_off_stagger_s
    }
}

/// A drone's state, as it tells the fleet.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MemberStatus {
    pub phase: Phase,
    pub position: Option<Vec2>,
    pub battery_percent: Option<f64>,
    /// Height above home, metres.
    pub altitude_m: Option<f64>,
    pub target: Option<Vec2>,
    /// Cells searched since the latest report.
    pub cells_searched: u32,
    /// The fingerprint of the area it flies (`Mission::area_fingerprint`), once it has one:
    /// a member flying another area is not counted in this drone's split.
    pub area: Option<u64>,
}

/// What one mission tells the others.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FleetNews {
    Status(MemberStatus),
    /// An observer report this drone accepted from the ground or a local process.
    Report(Sighting),
    /// The camera looked at the cell centred here and saw nobody.
    Looked {
        centre: Vec2,
    },
    /// This drone flies to look at the cell centred here next.
    Claim {
        centre: Vec2,
    },
    /// A detection of this drone: a question while it is asked about, then its answer (a
    /// false alarm, or a survivor confirmed). Only a confirmed one counts as found.
    Detection(SharedDetection),
}

/// A detection as a drone tells the fleet of it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SharedDetection {
    /// The sender's id for it (0: a survivor its camera found without asking): a sender
    /// and an id name one detection.
    pub id: u32,
    pub position: Vec2,
    /// 1-sigma horizontal uncertainty, metres: its zone is `ZONE_SIGMAS` of it across.
    pub sigma_m: f64,
    /// [`crate::report::class`] values.
    pub class_id: u32,
    pub confidence: f32,
    /// `Confirming` and `Unconfirmed` are a possible detection, which nobody goes home on.
    pub state: DetectionState,
}

impl SharedDetection {
    /// Whether the operator (or the policy, or a camera that knows) has answered it.
    pub fn is_possible(&self) -> bool {
        matches!(
            self.state,
            DetectionState::Confirming | DetectionState::Unconfirmed
        )
    }
}

/// News from another member, in the receiving mission's frame and clock.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FleetMessage {
    pub from: DroneId,
    /// When the sender sent it, on the receiver's clock.
    pub sent_s: f64,
    pub news: FleetNews,
}
