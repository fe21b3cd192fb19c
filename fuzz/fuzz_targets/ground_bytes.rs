//! Untrusted bytes from the ground radio: MAVLink framing, signature check, decoding, the
//! report forms and validation must never panic. `cargo +nightly fuzz run ground_bytes`.
#![no_main]

use libfuzzer_sys::fuzz_target;
use sarpilot::geo::{LatLon, MissionFrame, Vec2};
use sarpilot::planner::Grid;
use sarpilot::report::{ValidationConfig, Validator};
use sarpilot::vehicle::Signing;

const NOW_US: u64 = 1_800_000_000_000_000;

fuzz_target!(|data: &[u8]| {
    let Ok(area) = Grid::new(Vec2::new(-300.0, -300.0), 600.0, 600.0, 18.0) else {
        return;
    };
    let frame = MissionFrame::new(
        LatLon {
            lat_deg: 47.397_742,
            lon_deg: 8.545_594,
        },
        Vec2::ZERO,
    );
    for signing in [Signing::none(), Signing::new([7; 32], 0, true)] {
        let mut validator = Validator::new(ValidationConfig::default(), area.clone());
        sarpilot::ground::screen_bytes(data, &signing, &mut validator, &frame, NOW_US);
    }
});
