//! The layouts of the `#[repr(C)]` types as a C or C++ publisher on iceoryx2 declares them:
//!
//! ```c
//! typedef struct {
//!     uint64_t time_usec; uint32_t observer_id; uint32_t sequence; int32_t lat_e7;
//!     int32_t lon_e7; float heading_deg; float speed_mps; float position_sigma_m;
//!     float heading_sigma_deg;
//! } ObserverReport;                                  /* 40 bytes, aligned to 8 */
//! typedef struct {
//!     uint64_t time_usec; uint32_t detector_id; uint32_t sequence; int32_t lat_e7;
//!     int32_t lon_e7; float confidence; uint32_t reserved;
//! } Detection;                                       /* 32 bytes, aligned to 8 */
//! typedef struct {
//!     uint32_t time_boot_ms; uint8_t phase; uint8_t reserved[3]; int32_t lat_e7;
//!     int32_t lon_e7; float relative_alt_m; int32_t search_lat_e7; int32_t search_lon_e7;
//!     uint32_t cells_searched; uint32_t reports_accepted; uint32_t reports_rejected;
//!     uint32_t detections; float flight_time_s;
//! } SearchStatus;                                    /* 48 bytes, aligned to 4 */
//! ```
//!
//! The offsets below are what gcc gives those declarations on x86_64, and the same on
//! aarch64 and armhf (the AAPCS aligns a 64-bit integer to 8, as x86_64 does). A field
//! added, moved or retyped on the Rust side breaks every C program already flying, so it
//! must fail here first.

use super::{Detection, ObserverReport, SearchStatus};
use std::mem::{align_of, offset_of, size_of};

/// Size, alignment and every field's offset, each against the C value.
fn check(
    name: &str,
    size: usize,
    align: usize,
    c_size: usize,
    c_align: usize,
    fields: &[(&str, usize, usize)],
) {
    assert_eq!(size, c_size, "{name}: size");
    assert_eq!(align, c_align, "{name}: alignment");
    for &(field, rust, c) in fields {
        assert_eq!(rust, c, "{name}.{field}: offset");
    }
}

#[test]
fn observer_report_is_laid_out_as_in_c() {
    check(
        "ObserverReport",
        size_of::<ObserverReport>(),
        align_of::<ObserverReport>(),
        40,
        8,
        &[
            ("time_usec", offset_of!(ObserverReport, time_usec), 0),
            ("observer_id", offset_of!(ObserverReport, observer_id), 8),
            ("sequence", offset_of!(ObserverReport, sequence), 12),
            ("lat_e7", offset_of!(ObserverReport, lat_e7), 16),
            ("lon_e7", offset_of!(ObserverReport, lon_e7), 20),
            ("heading_deg", offset_of!(ObserverReport, heading_deg), 24),
            ("speed_mps", offset_of!(ObserverReport, speed_mps), 28),
            (
                "position_sigma_m",
                offset_of!(ObserverReport, position_sigma_m),
                32,
            ),
            (
                "heading_sigma_deg",
                offset_of!(ObserverReport, heading_sigma_deg),
                36,
            ),
        ],
    );
}

#[test]
fn detection_is_laid_out_as_in_c() {
    check(
        "Detection",
        size_of::<Detection>(),
        align_of::<Detection>(),
        32,
        8,
        &[
            ("time_usec", offset_of!(Detection, time_usec), 0),
            ("detector_id", offset_of!(Detection, detector_id), 8),
            ("sequence", offset_of!(Detection, sequence), 12),
            ("lat_e7", offset_of!(Detection, lat_e7), 16),
            ("lon_e7", offset_of!(Detection, lon_e7), 20),
            ("confidence", offset_of!(Detection, confidence), 24),
            ("reserved", offset_of!(Detection, reserved), 28),
        ],
    );
}

#[test]
fn search_status_is_laid_out_as_in_c() {
    check(
        "SearchStatus",
        size_of::<SearchStatus>(),
        align_of::<SearchStatus>(),
        48,
        4,
        &[
            ("time_boot_ms", offset_of!(SearchStatus, time_boot_ms), 0),
            ("phase", offset_of!(SearchStatus, phase), 4),
            ("reserved", offset_of!(SearchStatus, reserved), 5),
            ("lat_e7", offset_of!(SearchStatus, lat_e7), 8),
            ("lon_e7", offset_of!(SearchStatus, lon_e7), 12),
            (
                "relative_alt_m",
                offset_of!(SearchStatus, relative_alt_m),
                16,
            ),
            ("search_lat_e7", offset_of!(SearchStatus, search_lat_e7), 20),
            ("search_lon_e7", offset_of!(SearchStatus, search_lon_e7), 24),
            (
                "cells_searched",
                offset_of!(SearchStatus, cells_searched),
                28,
            ),
            (
                "reports_accepted",
                offset_of!(SearchStatus, reports_accepted),
                32,
            ),
            (
                "reports_rejected",
                offset_of!(SearchStatus, reports_rejected),
                36,
            ),
            ("detections", offset_of!(SearchStatus, detections), 40),
            ("flight_time_s", offset_of!(SearchStatus, flight_time_s), 44),
        ],
    );
}

/// No padding the C side would have to guess: the fields fill each type exactly.
#[test]
fn the_types_have_no_padding() {
    let observer = 8 + 4 * 8;
    let detection = 8 + 4 * 6;
    let status = 4 + 1 + 3 + 4 * 10;
    assert_eq!(size_of::<ObserverReport>(), observer);
    assert_eq!(size_of::<Detection>(), detection);
    assert_eq!(size_of::<SearchStatus>(), status);
}
