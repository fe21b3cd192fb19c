//! An image detection, a box in a camera frame, published over iceoryx2 by another process
//! as a detector would: the daemon places it on the ground from vehicle-sim's ATTITUDE and
//! LOCAL_POSITION_NED at the frame's time, and the mission asks the operator about it.

use crate::common::daemon::{Daemon, Running, SMALL_AREA, VehicleSim};
use sarpilot::report::{ImageDetection, class};
use std::time::{Duration, Instant};

/// The first `(x, y)` after `marker` in `line`.
fn pair_after(line: &str, marker: &str) -> Option<(f64, f64)> {
    let rest = &line[line.find(marker)? + marker.len()..];
    let inside = &rest[..rest.find(')')?];
    let (x, y) = inside.split_once(',')?;
    Some((x.trim().parse().ok()?, y.trim().parse().ok()?))
}

fn phase(daemon: &Daemon) -> Option<String> {
    daemon
        .record()
        .and_then(|r| r["phase"].as_str().map(str::to_string))
}

#[test]
fn an_image_detection_from_another_process_is_placed_and_asked_about() {
    let sim = VehicleSim::start("px4", &[]);
    let camera = "[camera]\nwidth_px = 640\nheight_px = 512\nhorizontal_fov_deg = 60.0\n";
    let daemon = Daemon::new("camera", &sim, &format!("{SMALL_AREA}\n{camera}"));
    let _running = Running(daemon.spawn());
    daemon.wait_for_phase("patrol");

    let (root, directory) = (daemon.ipc_root.clone(), daemon.ipc_directory.clone());
    let node = sarpilot::ipc::node(&directory).expect("node");
    let status = sarpilot::ipc::status_subscriber(&node, &root).expect("status subscriber");
    let images = sarpilot::ipc::Sender::<ImageDetection>::open(&node, &root, "image-detections")
        .expect("image detections publisher");
    // The daemon is connected once its status arrives; the vehicle is up at patrol height.
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        if let Ok(Some(sample)) = status.receive()
            && sample.payload().0.relative_alt_m > 8.0
        {
            break;
        }
        assert!(Instant::now() < deadline, "no status on {root}/status");
        std::thread::sleep(Duration::from_millis(50));
    }

    let centre = |sequence, frame_time_us| ImageDetection {
        frame_time_us,
        detector_id: 5,
        sequence,
        x_min_px: 310.0,
        y_min_px: 246.0,
        x_max_px: 330.0,
        y_max_px: 266.0,
        image_width_px: 640,
        image_height_px: 512,
        class_id: class::PERSON,
        confidence: 0.9,
    };
    // A box outside the image is refused with its reason and changes nothing.
    let outside = ImageDetection {
        x_max_px: 700.0,
        ..centre(1, sarpilot::ipc::monotonic_us())
    };
    assert_eq!(images.send(outside).expect("sent"), 1);
    let deadline = Instant::now() + Duration::from_secs(10);
    while !daemon
        .log()
        .contains("image detection 1 of detector 5 not placed: bad box")
    {
        assert!(
            Instant::now() < deadline,
            "the bad box was not refused:\n{}",
            daemon.log()
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    assert_eq!(phase(&daemon).as_deref(), Some("patrol"));

    // A frame exposed 30 ms ago (the detector's latency), the box in the image's middle.
    let frame_time_us = sarpilot::ipc::monotonic_us().saturating_sub(30_000);
    assert_eq!(images.send(centre(2, frame_time_us)).expect("sent"), 1);
    let deadline = Instant::now() + Duration::from_secs(20);
    while !matches!(phase(&daemon).as_deref(), Some("confirming")) {
        assert!(
            Instant::now() < deadline,
            "the image detection was not asked about:\n{}",
            daemon.log()
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    let log = daemon.log();
    let line = log
        .lines()
        .find(|l| l.contains("image detection 2 of detector 5"))
        .unwrap_or_else(|| panic!("no placement logged:\n{log}"));
    let placed = pair_after(line, "placed at (").expect("a placed position");
    let from = pair_after(line, "seen from (").expect("the vehicle's position");
    // Straight down, the middle of the image is under the vehicle, give or take its tilt
    // (up to 17 deg at the sim's 3 m/s² at 10 m: 3 m).
    let off = (placed.0 - from.0).hypot(placed.1 - from.1);
    assert!(off < 3.5, "{line}");
    // The vehicle was where it patrols, not at home or nowhere.
    assert!(from.0.abs() <= 100.0 && from.1.abs() <= 100.0, "{line}");
    let height: f64 = line
        .split(" m up")
        .next()
        .and_then(|before| before.rsplit(' ').next())
        .and_then(|h| h.parse().ok())
        .unwrap_or_else(|| panic!("no height in {line}"));
    assert!((8.0..=12.0).contains(&height), "{line}");
    let found = log
        .lines()
        .find_map(|l| pair_after(l, "detection 1 at ("))
        .unwrap_or_else(|| panic!("no detection asked about:\n{log}"));
    assert!(
        (found.0 - placed.0).abs() < 0.11 && (found.1 - placed.1).abs() < 0.11,
        "placed at {placed:?}, found at {found:?}"
    );
}
