//! The reference detector (`sarpilot-detector`) as it runs on board: frames with a hot spot,
//! written here, found by the built binary and published over iceoryx2 to a real daemon,
//! which places the spot on the ground from vehicle-sim's pose. And its ffmpeg path, through
//! a stand-in that writes raw frames as ffmpeg would, and without any ffmpeg at all.

use crate::common::daemon::{Daemon, Running, SMALL_AREA, VehicleSim};
use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

const DETECTOR: &str = env!("CARGO_BIN_EXE_sarpilot-detector");

/// A grey frame: noise of +-4 around 60 from a fixed LCG, and optionally a disc of radius
/// `r` at 220 centred on the pixel `(cx, cy)`.
fn frame(width: u32, height: u32, spot: Option<(u32, u32, u32)>, seed: u64) -> Vec<u8> {
    let mut state = seed;
    let mut pixels: Vec<u8> = (0..width * height)
        .map(|_| {
            state = state
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            56 + ((state >> 33) % 9) as u8
        })
        .collect();
    if let Some((cx, cy, r)) = spot {
        for y in cy - r..=cy + r {
            for x in cx - r..=cx + r {
                let (dx, dy) = (x.abs_diff(cx), y.abs_diff(cy));
                if dx * dx + dy * dy <= r * r {
                    pixels[(y * width + x) as usize] = 220;
                }
            }
        }
    }
    pixels
}

/// A binary PGM (P5), as a thermal camera's tools write them.
fn write_pgm(path: &Path, width: u32, height: u32, pixels: &[u8]) {
    let mut bytes = format!("P5\n{width} {height}\n255\n").into_bytes();
    bytes.extend_from_slice(pixels);
    std::fs::write(path, bytes).expect("frame written");
}

/// The first `(x, y)` after `marker` in `line`.
fn pair_after(line: &str, marker: &str) -> Option<(f64, f64)> {
    let rest = &line[line.find(marker)? + marker.len()..];
    let inside = &rest[..rest.find(')')?];
    let (x, y) = inside.split_once(',')?;
    Some((x.trim().parse().ok()?, y.trim().parse().ok()?))
}

#[test]
fn the_detector_finds_a_hot_spot_in_frames_and_the_daemon_places_it() {
    let sim = VehicleSim::start("px4", &[]);
    let camera = "[camera]\nwidth_px = 640\nheight_px = 512\nhorizontal_fov_deg = 60.0\n";
    let daemon = Daemon::new("detector", &sim, &format!("{SMALL_AREA}\n{camera}"));
    let _running = Running(daemon.spawn());
    daemon.wait_for_phase("patrol");

    // Up at patrol height, where a pose places the spot (the status says so).
    let node = sarpilot::ipc::node(&daemon.ipc_directory).expect("node");
    let status = sarpilot::ipc::status_subscriber(&node, &daemon.ipc_root).expect("status");
    let deadline = Instant::now() + Duration::from_secs(30);
    loop {
        if let Ok(Some(sample)) = status.receive()
            && sample.payload().0.relative_alt_m > 8.0
        {
            break;
        }
        assert!(Instant::now() < deadline, "no status at patrol height");
        std::thread::sleep(Duration::from_millis(50));
    }

    // A frame of noise alone, then three with a hot spot in the image's middle.
    let frames = daemon.dir.join("frames");
    std::fs::create_dir_all(&frames).expect("frames folder");
    write_pgm(
        &frames.join("frame-00.pgm"),
        640,
        512,
        &frame(640, 512, None, 1),
    );
    for k in 1..=3u64 {
        let pixels = frame(640, 512, Some((320, 256, 6)), 1 + k);
        write_pgm(&frames.join(format!("frame-{k:02}.pgm")), 640, 512, &pixels);
    }
    // Service root and iceoryx2 directory from the daemon's own configuration file. Twice,
    // as a detector restarted in flight: its numbers go on from where the first left off.
    for run in 0..2 {
        let sequence = detect_once(&daemon, &frames);
        // The daemon placed it under the vehicle, give or take its tilt (camera_e2e's
        // bound), and took it through the same checks as any detection.
        let placed = format!("image detection {sequence} of detector 100 (hot spot");
        daemon.wait_for_log(&placed);
        daemon.wait_for_log(&format!(
            "detection {sequence} of detector 100 via ipc accepted"
        ));
        let log = daemon.log();
        let line = log
            .lines()
            .find(|l| l.contains(&placed))
            .unwrap_or_else(|| panic!("run {run}: {log}"));
        let at = pair_after(line, "placed at (").expect("a placed position");
        let from = pair_after(line, "seen from (").expect("the vehicle's position");
        let off = (at.0 - from.0).hypot(at.1 - from.1);
        assert!(off < 3.5, "{line}");
        assert!(from.0.abs() <= 100.0 && from.1.abs() <= 100.0, "{line}");
    }
    let log = daemon.log();
    assert!(
        !log.contains("of detector 100 not placed")
            && !log.contains("of detector 100 via ipc rejected"),
        "a detection was refused:\n{log}"
    );
}

/// Runs the detector over `frames` against `daemon`; returns the one detection's sequence.
fn detect_once(daemon: &Daemon, frames: &Path) -> u32 {
    let output = Command::new(DETECTOR)
        .arg("--images")
        .arg(frames)
        .arg("--config")
        .arg(&daemon.config)
        .args(["--fps", "20", "--wait-for-daemon", "20"])
        .output()
        .expect("sarpilot-detector runs");
    let stdout = String::from_utf8_lossy(&output.stdout);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "{stdout}\n{stderr}");
    assert!(
        stderr.contains(&format!(
            "publishing on {}/image-detections",
            daemon.ipc_root
        )),
        "{stderr}"
    );
    // The spot is in three frames 50 ms apart: the daemon takes one detection a second from
    // a detector, so the first frame's is published and the next two wait.
    let lines: Vec<&str> = stdout.lines().collect();
    assert_eq!(lines.len(), 1, "one detection:\n{stdout}");
    let line = lines[0];
    assert!(
        line.starts_with("frame-01.pgm: hot spot at (314, 250)-(327, 263) px of 640x512, 113 px"),
        "{line}"
    );
    line.strip_suffix(" to 1 subscriber(s)")
        .and_then(|rest| rest.rsplit(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("not delivered to the daemon: {line}"))
}

/// A stand-in for ffmpeg: records its arguments, then writes `frames` (raw) to its output.
fn fake_ffmpeg(dir: &Path, frames: &Path) -> std::path::PathBuf {
    use std::os::unix::fs::PermissionsExt;
    let script = dir.join("ffmpeg");
    let text = format!(
        "#!/bin/sh\necho \"$@\" > '{args}'\nexec cat '{frames}'\n",
        args = dir.join("args").display(),
        frames = frames.display()
    );
    std::fs::write(&script, text).expect("script written");
    std::fs::set_permissions(&script, std::fs::Permissions::from_mode(0o755)).expect("mode");
    script
}

#[test]
fn the_detector_reads_ffmpeg_frames_from_a_pipe_and_says_when_ffmpeg_is_missing() {
    let dir = std::env::temp_dir().join(format!("sarpilot-detector-ffmpeg-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("test folder");
    // Two 64x48 frames back to back, the second with a spot: what `-f rawvideo -pix_fmt gray`
    // writes.
    let mut raw = frame(64, 48, None, 7);
    raw.extend(frame(64, 48, Some((40, 20, 3)), 8));
    let frames = dir.join("frames.raw");
    std::fs::write(&frames, &raw).expect("raw frames");
    let config = dir.join("sarpilot.toml");
    std::fs::write(&config, "").expect("empty config: the defaults");
    let ffmpeg = fake_ffmpeg(&dir, &frames);
    let root = format!("sarpilot-test-detector-ffmpeg-{}", std::process::id());
    let ipc_directory = dir.join("iceoryx2").display().to_string();
    let detector = |extra: &[&str]| {
        Command::new(DETECTOR)
            .arg("--config")
            .arg(&config)
            .args(["--ipc-root", &root, "--ipc-directory", &ipc_directory])
            .args(["--wait-for-daemon", "0", "--fps", "0", "--size", "64x48"])
            .args(extra)
            .output()
            .expect("sarpilot-detector runs")
    };

    let output = detector(&[
        "--video",
        "flight.mp4",
        "--ffmpeg",
        ffmpeg.to_str().expect("path"),
    ]);
    let stdout = String::from_utf8_lossy(&output.stdout);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "{stdout}\n{stderr}");
    // No daemon here: published, to nobody.
    let line = stdout.trim();
    assert!(
        line.starts_with(
            "frame 2: hot spot at (37, 17)-(44, 24) px of 64x48, 29 px, confidence 0.90: detection "
        ),
        "{stdout}\n{stderr}"
    );
    assert!(line.ends_with(" to 0 subscriber(s)"), "{line}");
    let args = std::fs::read_to_string(dir.join("args")).expect("ffmpeg's arguments");
    assert!(args.contains("-i flight.mp4"), "{args}");
    assert!(args.contains("scale=64:48"), "{args}");
    assert!(args.contains("-f rawvideo -pix_fmt gray pipe:1"), "{args}");

    // Half a frame, then the end: a broken stream, not a short video.
    std::fs::write(&frames, &raw[..64 * 48 + 100]).expect("cut frames");
    let output = detector(&[
        "--video",
        "flight.mp4",
        "--ffmpeg",
        ffmpeg.to_str().expect("path"),
    ]);
    assert!(!output.status.success());
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(stderr.contains("ended 100 bytes into a frame"), "{stderr}");

    let output = detector(&[
        "--camera",
        "/dev/video0",
        "--ffmpeg",
        dir.join("no-such-ffmpeg").to_str().expect("path"),
    ]);
    assert!(!output.status.success());
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        stderr.contains("not found") && stderr.contains("apt install ffmpeg"),
        "{stderr}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
