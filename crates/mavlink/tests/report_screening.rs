//! Property tests of what untrusted radio datagrams go through (`ground::screen_datagram`:
//! the daemon's framing and `GroundHandler::handle`, as in the cargo-fuzz target in fuzz/):
//! arbitrary and mutated frames never panic, and a valid signed report still passes among
//! garbage.

use proptest::prelude::*;
use sarpilot_core::area::Area;
use sarpilot_core::geo::{LatLon, MissionFrame, Vec2};
use sarpilot_core::report::{ValidationConfig, Validator, to_e7};
use sarpilot_mavlink::clock::utc_now_us;
use sarpilot_mavlink::dialect::OBSERVER_REPORT_DATA;
use sarpilot_mavlink::ground::{GroundHandler, ValidatingSink, screen_datagram};
use sarpilot_mavlink::vehicle::{Message, Signing};
use std::sync::Arc;

fn frame() -> MissionFrame {
    MissionFrame::new(
        LatLon {
            lat_deg: 47.397_742,
            lon_deg: 8.545_594,
        },
        Vec2::ZERO,
    )
}

/// How many reports in `bytes` a fresh daemon-side handler with `signing` accepts.
fn screen_bytes(bytes: &[u8], signing: Signing) -> u32 {
    let area = Area::rectangle(Vec2::new(-300.0, -300.0), 600.0, 600.0).expect("area");
    let validator = Validator::new(ValidationConfig::default(), area);
    let sink = Arc::new(ValidatingSink::new(validator, frame()));
    let handler = GroundHandler::new(sink.clone(), Arc::new(signing), 1);
    screen_datagram(bytes, &handler);
    sink.accepted()
}

fn report_bytes(signing: &Signing, observer: u32) -> Vec<u8> {
    let at = frame().to_global(Vec2::new(10.0, 20.0));
    let message = Message::OBSERVER_REPORT(OBSERVER_REPORT_DATA {
        time_usec: utc_now_us(),
        observer_id: observer,
        sequence: 1,
        lat: to_e7(at.lat_deg).expect("lat"),
        lon: to_e7(at.lon_deg).expect("lon"),
        heading: 90.0,
        speed: f32::NAN,
        position_sigma: f32::NAN,
        heading_sigma: f32::NAN,
        target_system: 1,
        target_component: 191,
    });
    let header = mavlink::MavHeader {
        system_id: 255,
        component_id: 190,
        sequence: 0,
    };
    match signing.frame(header, &message) {
        mavlink_core::MAVLinkMessageRaw::V2(raw) => raw.raw_bytes().to_vec(),
        mavlink_core::MAVLinkMessageRaw::V1(raw) => raw.raw_bytes().to_vec(),
    }
}

#[test]
fn a_valid_report_passes_and_each_signing_mode_decides() {
    let key = [7u8; 32];
    let signed = report_bytes(&Signing::new(key, 0, true), 1);
    let unsigned = report_bytes(&Signing::none(), 2);
    let strict = || Signing::new(key, 0, true);
    assert_eq!(screen_bytes(&signed, strict()), 1);
    assert_eq!(screen_bytes(&unsigned, strict()), 0);
    assert_eq!(screen_bytes(&unsigned, Signing::none()), 1);
}

proptest! {
    #[test]
    fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..600)) {
        for signing in [Signing::none(), Signing::new([7; 32], 0, true)] {
            screen_bytes(&bytes, signing);
        }
    }

    /// Garbage without a start-of-frame byte is skipped. (A stray 0xFD/0xFE before a report
    /// opens a bogus frame whose length can run past the report: MAVLink framing cannot tell,
    /// only the checksum fails, and the sender's resend is what gets through.)
    #[test]
    fn a_valid_report_survives_garbage_around_it(
        before in proptest::collection::vec(any::<u8>().prop_filter("no STX", |b| *b < 0xFD), 0..100),
        after in proptest::collection::vec(any::<u8>(), 0..100),
    ) {
        let signing = Signing::none();
        let mut bytes = before;
        bytes.extend(report_bytes(&signing, 1));
        bytes.extend(after);
        let passed = screen_bytes(&bytes, signing);
        prop_assert!(passed >= 1, "no report passed");
    }

    #[test]
    fn flipped_bytes_in_a_signed_report_never_pass(index in 0usize..60, flip in 1u8..=255) {
        let key = [7u8; 32];
        let mut bytes = report_bytes(&Signing::new(key, 0, true), 1);
        let index = index % bytes.len();
        bytes[index] ^= flip;
        let strict = Signing::new(key, 0, true);
        let passed = screen_bytes(&bytes, strict);
        prop_assert_eq!(passed, 0);
    }
}
