//! MAVProxy (from PyPI, installed by `.ci/setup`) with the package's `sarpilot` module,
//! headless, as an operator's ground station on the drone's own radio link: MAVProxy's own
//! signing, reports typed at its prompt (coordinates, and `here` after a map click), an
//! abort, and the phase changes the module prints from SEARCH_STATUS.

use crate::common::daemon::{Daemon, Running, VehicleSim};
use crate::common::mavproxy::Console;
use std::process::Command;
// One word: MAVProxy splits its commands at spaces.
const PASSPHRASE: &str = "flood-search-team-7";

#[test]
fn mavproxy_sends_signed_reports_and_an_abort_and_shows_the_phases() {
    let sim = VehicleSim::start("px4", &[]);
    // MAVProxy's key is sha256 of the passphrase; the drone's key file holds it in hex.
    let hashed = Command::new("python3")
        .args([
            "-c",
            "import hashlib, sys; print(hashlib.sha256(sys.argv[1].encode()).hexdigest())",
            PASSPHRASE,
        ])
        .output()
        .expect("python3 runs");
    let key_hex = String::from_utf8_lossy(&hashed.stdout).trim().to_string();
    let (daemon, ground_port) = Daemon::with_signed_ground("mavproxy", &sim, &key_hex);
    let _running = Running(daemon.spawn());
    daemon.wait_for_phase("patrol");

    let (mut console, _mavproxy) = Console::start(
        ground_port,
        &daemon.dir.join("mavproxy"),
        &format!("signing key {PASSPHRASE}; module load sarpilot"),
    );
    let log = || daemon.log();

    let patrol = console.wait_for("sarpilot status: patrol", &log);
    // SMALL_AREA: 180 m by 180 m in 18 m cells.
    assert!(patrol.contains("area 0.03 km2 in 100 cells"), "{patrol}");
    // The configured rectangle has nothing to read again: refused, with the reason.
    console.type_line("sar reload");
    let reload = console.wait_for("operator reload: ", &log);
    assert!(
        reload.contains("denied (reload: area is the configured rectangle)"),
        "{reload}"
    );
    let first = crate::common::near_home(50.0, 40.0);
    console.type_line(&format!(
        "sar report {} {} 90 0.5",
        first.lat_deg, first.lon_deg
    ));
    console.wait_for("heading 90: accepted", &log);
    let dash = console.wait_for("sarpilot status: dash", &log);
    assert!(dash.contains("reports 1 accepted 0 rejected"), "{dash}");

    // One the drone refuses (5 km outside the area), and at once, as a quick operator types
    // it, one at the map's last click: the module sends them in turn, and the second again if
    // the drone says it came too soon after the first (one report per observer a second).
    let far = crate::common::near_home(5000.0, 0.0);
    let second = crate::common::near_home(-40.0, 30.0);
    console.type_line(&format!("sar report {} {} 270", far.lat_deg, far.lon_deg));
    console.type_line(&format!("click {} {}", second.lat_deg, second.lon_deg));
    console.type_line("sar report here 180");
    let refused = console.wait_for("heading 270: ", &log);
    assert!(!refused.contains("accepted"), "{refused}");
    console.wait_for("heading 180: accepted", &log);

    console.type_line("sar abort");
    console.wait_for("operator abort: accepted", &log);
    let returning = console.wait_for("sarpilot status: returning", &log);
    // Two accepted; the far one refused, and maybe a "too soon" the module sent again.
    assert!(returning.contains("reports 2 accepted"), "{returning}");
    assert!(!returning.contains("0 rejected"), "{returning}");

    let daemon_log = daemon.log();
    assert_eq!(
        daemon_log.matches("via ground-link accepted").count(),
        2,
        "{daemon_log}"
    );
    assert!(
        !daemon_log.contains("REJECT_REASON=unsigned"),
        "{daemon_log}"
    );
    let record = daemon.record().expect("a record");
    let sightings = record["sightings"].as_array().expect("sightings");
    assert_eq!(sightings.len(), 2);
    let y = sightings[1]["sighting"]["position"]["y"]
        .as_f64()
        .expect("y");
    assert!((y - 30.0).abs() < 0.5, "{}", sightings[1]);
}
