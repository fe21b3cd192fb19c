//! Untrusted datagrams from the ground radio, through what the daemon runs on them: framing,
//! decoding and `GroundHandler::handle` (signature, addressing, both report forms, operator
//! commands, the resend window, validation) must never panic.
//! `cargo +nightly fuzz run ground_bytes`.
#![no_main]

use libfuzzer_sys::fuzz_target;
use sarpilot::geo::{LatLon, MissionFrame, Vec2};
use sarpilot::ground::{GroundHandler, ValidatingSink, screen_datagram};
use sarpilot::area::Area;
use sarpilot::report::{ValidationConfig, Validator};
use sarpilot::vehicle::Signing;
use std::sync::Arc;

fuzz_target!(|data: &[u8]| {
    let Ok(area) = Area::rectangle(Vec2::new(-300.0, -300.0), 600.0, 600.0) else {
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
        let sink = Arc::new(ValidatingSink::new(
            Validator::new(ValidationConfig::default(), area.clone()),
            frame,
        ));
        let handler = GroundHandler::new(sink, Arc::new(signing), 1);
        screen_datagram(data, &handler);
    }
});
