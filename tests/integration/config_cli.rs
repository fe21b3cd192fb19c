//! `sarpilot check-config`: the shipped default passes; each bad config fails with exit 78
//! (EX_CONFIG) and one line naming the key.

use std::process::Command;

const BIN: &str = env!("CARGO_BIN_EXE_sarpilot");
const SHIPPED: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/deploy/sarpilot.toml");

pub(crate) fn check(text: &str, env: &[(&str, &str)]) -> (i32, String, String) {
    let dir = std::env::temp_dir().join(format!(
        "sarpilot-config-{}-{}",
        std::process::id(),
        text.len()
    ));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(format!(
        "{:x}.toml",
        text.bytes()
            .fold(0u64, |h, b| h.wrapping_mul(31).wrapping_add(u64::from(b)))
    ));
    std::fs::write(&path, text).unwrap();
    let mut command = Command::new(BIN);
    command.args(["check-config", "--config", path.to_str().unwrap()]);
    for (k, v) in env {
        command.env(k, v);
    }
    let out = command.output().unwrap();
    let _ = std::fs::remove_file(&path);
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn the_shipped_default_config_is_valid_and_documents_every_key() {
    let shipped = std::fs::read_to_string(SHIPPED).unwrap();
    let (code, stdout, stderr) = check(&shipped, &[]);
    assert_eq!(code, 0, "{stderr}");
    // Every key of the effective configuration appears in the shipped, commented file.
    for line in stdout.lines().filter(|l| l.contains(" = ")) {
        let key = line.split(" = ").next().unwrap().trim();
        assert!(
            shipped.contains(&format!("{key} = ")),
            "{key} is not documented in deploy/sarpilot.toml"
        );
    }
    // And what to set on the autopilot itself, for both.
    for parameter in ["COM_OBL_RC_ACT", "MAV_n_FORWARD", "SRn_*", "FLTMODEn"] {
        assert!(stdout.contains(parameter), "{parameter} missing:\n{stdout}");
    }
}

#[test]
fn the_environment_overrides_the_file() {
    let (code, stdout, stderr) = check(
        "[search]\naltitude_m = 20.0\n",
        &[("SARPILOT__SEARCH__ALTITUDE_M", "35.5")],
    );
    assert_eq!(code, 0, "{stderr}");
    assert!(stdout.contains("altitude_m = 35.5"), "{stdout}");
}

/// A config file, environment overrides, and the key the error must name.
type BadConfig<'a> = (&'a str, &'a [(&'a str, &'a str)], &'a str);

#[test]
fn bad_configs_fail_with_ex_config_and_name_the_key() {
    let cases: &[BadConfig] = &[
        ("[search]\ncolour = 3\n", &[], "colour"),
        ("[ipc]\ndirectory = \"run/here\"\n", &[], "ipc.directory"),
        ("[serach]\nwidth_m = 3\n", &[], "serach"),
        ("[search]\nwidth_m = \"wide\"\n", &[], "search.width_m"),
        ("[search]\nwidth_m = -600.0\n", &[], "search.width_m"),
        (
            "[vehicle]\nsetpoint_rate_hz = 200.0\n",
            &[],
            "vehicle.setpoint_rate_hz",
        ),
        (
            "[vehicle]\nsetpoint_rate_hz = 1.0\n",
            &[],
            "vehicle.setpoint_rate_hz",
        ),
        (
            "[vehicle]\nurl = \"carrier-pigeon:1\"\n",
            &[],
            "vehicle.url",
        ),
        (
            "[search]\ncruise_speed_mps = 0.0\n",
            &[],
            "search.cruise_speed_mps",
        ),
        (
            "[failsafe]\ngeofence_margin_m = -5.0\n",
            &[],
            "failsafe.geofence_margin_m",
        ),
        (
            "[failsafe]\nbattery_reserve_percent = 120.0\n",
            &[],
            "failsafe.battery_reserve_percent",
        ),
        ("[search]\nstrategy = \"zigzag\"\n", &[], "zigzag"),
        ("[log]\nlevel = \"loud\"\n", &[], "log.level"),
        ("[ground]\nurl = \"pigeon:coop\"\n", &[], "ground.url"),
        (
            "[ground]\nrequire_signing = true\n",
            &[],
            "ground.require_signing",
        ),
        (
            "[ground]\nstatus_rate_hz = 0\n",
            &[],
            "ground.status_rate_hz",
        ),
        ("[reports]\nmax_age_s = -5\n", &[], "reports.max_age_s"),
        (
            "[reports]\nmin_detection_confidence = 2.0\n",
            &[],
            "reports.min_detection_confidence",
        ),
        ("[reports]\nmax_senders = 0\n", &[], "reports.max_senders"),
        (
            "[camera]\nhorizontal_fov_deg = 200.0\n",
            &[],
            "camera.horizontal_fov_deg",
        ),
        (
            "[camera]\nmount_pitch_deg = -120.0\n",
            &[],
            "camera.mount_pitch_deg",
        ),
        ("[camera]\ncx_px = 900.0\n", &[], "camera.cx_px"),
        ("[camera]\nfy_px = 500.0\n", &[], "camera.fy_px"),
        ("[camera]\nwidth_px = 0\n", &[], "camera.width_px"),
        (
            "[reports]\nmax_senders = 10000000\n",
            &[],
            "reports.max_senders",
        ),
        (
            "[ground]\nsigning_key_file = \"/nonexistent/key\"\n",
            &[],
            "ground.signing_key_file",
        ),
        ("[search\nwidth_m = 3\n", &[], "TOML"),
        // Values a timer or the map cannot hold (they passed, then panicked or flew to -inf).
        (
            "[vehicle]\nheartbeat_timeout_s = 1e300\n",
            &[],
            "vehicle.heartbeat_timeout_s",
        ),
        (
            "[vehicle]\ncommand_timeout_s = 1e20\n",
            &[],
            "vehicle.command_timeout_s",
        ),
        ("[vehicle]\nsystem_id = 0\n", &[], "vehicle.system_id"),
        (
            "[search]\nwidth_m = 1e300\nheight_m = 1e300\ncell_m = 1e299\n",
            &[],
            "search.width_m",
        ),
        (
            "[search]\nfound_hover_s = nan\n",
            &[],
            "search.found_hover_s",
        ),
        (
            "[search]\nfound_hover_s = -5.0\n",
            &[],
            "search.found_hover_s",
        ),
        (
            "[search]\naltitude_m = 100000.0\n",
            &[],
            "search.altitude_m",
        ),
        ("[search]\norigin_m = [1e9, 0.0]\n", &[], "search.origin_m"),
        // The rectangle is held to the limits a drawn area is: one zero too many in
        // `origin_m`, or in its size.
        (
            "[search]\norigin_m = [50000.0, 50000.0]\n",
            &[],
            "farther than the maximum transit of 2000 m",
        ),
        (
            "[search]\nwidth_m = 100000.0\nheight_m = 100000.0\n",
            &[],
            "above the maximum of 10",
        ),
        (
            "[search]\norigin_m = [-300.0, -300.0, 20.0]\n",
            &[],
            "origin_m",
        ),
        (
            "[vehicle]\nurl = \"udpout:127.0.0.1:99999\"\n",
            &[],
            "vehicle.url",
        ),
        ("[vehicle]\nurl = \"udpin::\"\n", &[], "vehicle.url"),
        (
            "[ground]\nurl = \"serial:/dev/ttyUSB0:0\"\n",
            &[],
            "ground.url",
        ),
        ("[ipc]\nservice_root = \"\"\n", &[], "ipc.service_root"),
        (
            "[virtual_survivor]\nstart_m = [nan, 0.0]\nheading_deg = 90.0\nspeed_mps = 1.0\n",
            &[],
            "virtual_survivor.start_m",
        ),
        (
            "[virtual_survivor]\nstart_m = [0.0, 0.0]\nheading_deg = nan\nspeed_mps = 1.0\n",
            &[],
            "virtual_survivor.heading_deg",
        ),
        // Not a directory: a read-only one cannot be shown to root, which may write anyway.
        ("[state]\ndir = \"/dev/null/sarpilot\"\n", &[], "state.dir"),
        (
            "",
            &[("SARPILOT__FAILSAFE__FLIGHT_TIME_LIMIT_S", "-1")],
            "failsafe.flight_time_limit_s",
        ),
    ];
    for (text, env, key) in cases {
        let (code, _, stderr) = check(text, env);
        assert_eq!(code, 78, "{text:?}: {stderr}");
        assert!(stderr.contains(key), "{text:?}: {stderr}");
        assert_eq!(stderr.trim_end().lines().count(), 1, "{text:?}: {stderr}");
    }
}

#[test]
fn a_missing_file_is_a_config_error() {
    let out = Command::new(BIN)
        .args(["check-config", "--config", "/nonexistent/sarpilot.toml"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(78));
}

#[test]
fn a_signing_key_others_can_read_is_refused() {
    use std::os::unix::fs::PermissionsExt;
    let dir = std::env::temp_dir().join(format!("sarpilot-key-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let key = dir.join("ground.key");
    std::fs::write(&key, "ab".repeat(32)).unwrap();
    let config = format!(
        "[ground]\nsigning_key_file = \"{}\"\nrequire_signing = true\n",
        key.display()
    );
    for (mode, expected) in [(0o644, 78), (0o640, 78), (0o600, 0)] {
        std::fs::set_permissions(&key, std::fs::Permissions::from_mode(mode)).unwrap();
        let (code, _, stderr) = check(&config, &[]);
        assert_eq!(code, expected, "mode {mode:o}: {stderr}");
        if expected == 78 {
            assert!(stderr.contains("ground.signing_key_file"), "{stderr}");
            assert!(stderr.contains("0600"), "{stderr}");
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// `systemctl reload` runs the unit's ExecReload= lines in order and fails at the first that
/// fails: the check of the file comes before the signal, so a bad file fails the reload and
/// leaves the daemon alone. Run here as systemd would, with this build's binary.
#[test]
fn a_reload_checks_the_file_before_it_signals_the_daemon() {
    let unit = include_str!("../../systemd/sarpilot.service");
    let reloads: Vec<Vec<&str>> = unit
        .lines()
        .filter_map(|l| l.strip_prefix("ExecReload="))
        .map(|l| l.split_whitespace().collect())
        .collect();
    assert_eq!(reloads.len(), 2, "{reloads:?}");
    assert_eq!(reloads[0][..2], ["/usr/bin/sarpilot", "check-config"]);
    assert_eq!(reloads[1], ["/bin/kill", "-HUP", "$MAINPID"]);
    let dir = std::env::temp_dir().join(format!("sarpilot-reload-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let run_check = |text: &str| {
        let path = dir.join("sarpilot.toml");
        std::fs::write(&path, text).unwrap();
        let args: Vec<String> = reloads[0][1..]
            .iter()
            .map(|a| a.replace("/etc/sarpilot/sarpilot.toml", path.to_str().unwrap()))
            .collect();
        Command::new(BIN)
            .args(&args)
            .output()
            .expect("check-config runs")
    };
    let good = run_check(&std::fs::read_to_string(SHIPPED).unwrap());
    assert!(
        good.status.success(),
        "{}",
        String::from_utf8_lossy(&good.stderr)
    );
    let bad = run_check("[failsafe]\nbattery_reserve_percent = 150\n");
    assert_eq!(bad.status.code(), Some(78));
    let _ = std::fs::remove_dir_all(&dir);
}

/// `check-config --vehicle URL` against a live autopilot (vehicle-sim): what it does if the
/// daemon dies, and exit 78 where it would not come home.
fn check_vehicle(flavour: &str, sim_args: &[&str], env: &[(&str, &str)]) -> (i32, String, String) {
    let sim = crate::common::daemon::VehicleSim::start(flavour, sim_args);
    let mut command = Command::new(BIN);
    command.args([
        "check-config",
        "--config",
        SHIPPED,
        "--vehicle",
        &format!("udpout:127.0.0.1:{}", sim.port),
    ]);
    for (k, v) in env {
        command.env(k, v);
    }
    let out = command.output().unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn check_config_against_a_live_autopilot_names_an_unsafe_companion_loss_setting() {
    for (flavour, args, parameter) in [
        (
            "px4",
            &["--param", "COM_OBL_RC_ACT=0"][..],
            "COM_OBL_RC_ACT",
        ),
        ("ardupilot", &["--param", "SCR_ENABLE=0"][..], "SCR_ENABLE"),
        (
            "ardupilot",
            &["--param", "SARC_ENABLE=0"][..],
            "SARC_ENABLE",
        ),
    ] {
        let (code, stdout, stderr) = check_vehicle(flavour, args, &[]);
        assert_eq!(code, 78, "{flavour} {args:?}: {stdout}\n{stderr}");
        assert!(
            stderr.contains(&format!("set {parameter} ")),
            "{flavour}: {stderr}"
        );
        assert!(stdout.contains("companion loss:"), "{stdout}");
        // Accepted by the configuration: said, and not a failure.
        let accepted = [("SARPILOT__CONTROL__ACCEPT_UNSAFE_COMPANION_LOSS", "true")];
        let (code, stdout, stderr) = check_vehicle(flavour, args, &accepted);
        assert_eq!(code, 0, "{stdout}\n{stderr}");
        assert!(stdout.contains("accepted by"), "{stdout}");
    }
}

#[test]
fn check_config_against_a_live_autopilot_set_as_documented_passes() {
    for (flavour, says) in [
        ("px4", "PX4 returns home"),
        ("ardupilot", "the companion-loss script returns"),
    ] {
        let (code, stdout, stderr) = check_vehicle(flavour, &[], &[]);
        assert_eq!(code, 0, "{flavour}: {stdout}\n{stderr}");
        assert!(stdout.contains(says), "{flavour}: {stdout}");
    }
}

/// A numeric key's range: section, key, lowest and highest accepted value, whether it is an
/// integer, and other lines the section needs for the key to be checked at all.
struct Range {
    section: &'static str,
    key: &'static str,
    low: f64,
    high: f64,
    integer: bool,
    context: &'static str,
}

const fn range(section: &'static str, key: &'static str, low: f64, high: f64) -> Range {
    Range {
        section,
        key,
        low,
        high,
        integer: false,
        context: "",
    }
}

const SURVIVOR: &str = "start_m = [0.0, 0.0]\nheading_deg = 90.0\nspeed_mps = 1.0\n";
/// A fleet enabled, unsigned by choice: the ranges are checked, not the key.
const FLEET: &str = "enabled = true\nrequire_signing = false\nmulticast_scouting = true\n";

/// Every numeric key with a range of its own (the search area's size and cells, the observers
/// and the battery reserve's open bound are tested above).
const RANGES: &[Range] = &[
    range("vehicle", "setpoint_rate_hz", 5.0, 50.0),
    range("vehicle", "heartbeat_timeout_s", 0.5, 60.0),
    range("vehicle", "command_timeout_s", 0.05, 30.0),
    Range {
        integer: true,
        ..range("vehicle", "command_retries", 0.0, 10.0)
    },
    Range {
        integer: true,
        ..range("vehicle", "system_id", 1.0, 255.0)
    },
    range("search", "altitude_m", 1.0, 500.0),
    range("search", "cruise_speed_mps", 0.5, 40.0),
    range("search", "acceptance_radius_m", 0.1, 50.0),
    range("search", "turn_accel_mps2", 0.1, 20.0),
    range("search", "found_hover_s", 0.0, 3600.0),
    range("failsafe", "flight_time_limit_s", 1.0, 86_400.0),
    range("failsafe", "geofence_margin_m", 0.0, 10_000.0),
    range("failsafe", "battery_drain_percent_per_min", 0.1, 100.0),
    range("failsafe", "position_timeout_s", 0.1, 60.0),
    range("failsafe", "ground_link_timeout_s", 0.0, 3600.0),
    range("failsafe", "link_regained_grace_s", 0.0, 600.0),
    range("ground", "status_rate_hz", 0.1, 10.0),
    Range {
        context: "enabled = true\nrequire_signing = false\nmulticast_scouting = true\nstatus_interval_s = 0.1\n",
        ..range("fleet", "silence_timeout_s", 0.5, 600.0)
    },
    Range {
        context: FLEET,
        ..range("fleet", "look_staleness_s", 1.0, 3600.0)
    },
    Range {
        context: "enabled = true\nrequire_signing = false\nmulticast_scouting = true\nsilence_timeout_s = 600.0\n",
        ..range("fleet", "status_interval_s", 0.1, 60.0)
    },
    range("reports", "area_margin_m", 0.0, 10_000.0),
    range("reports", "max_future_s", 0.0, 60.0),
    range("reports", "max_age_s", 1.0, 86_400.0),
    range("reports", "min_interval_s", 0.0, 600.0),
    range("reports", "max_speed_mps", 0.0, 50.0),
    range("reports", "min_detection_confidence", 0.0, 1.0),
    Range {
        integer: true,
        ..range("reports", "max_senders", 1.0, 65_536.0)
    },
    Range {
        context: SURVIVOR,
        ..range("virtual_survivor", "heading_deg", 0.0, 360.0)
    },
    Range {
        context: SURVIVOR,
        ..range("virtual_survivor", "speed_mps", 0.0, 50.0)
    },
    Range {
        context: SURVIVOR,
        ..range("virtual_survivor", "observer_radius_m", 0.1, 100_000.0)
    },
    Range {
        context: SURVIVOR,
        ..range("virtual_survivor", "report_at_s", 0.0, 86_400.0)
    },
    Range {
        context: SURVIVOR,
        ..range("virtual_survivor", "time_scale", 0.01, 1000.0)
    },
    Range {
        context: SURVIVOR,
        ..range("virtual_survivor", "heading_noise_deg", 0.0, 180.0)
    },
];

fn parse_with(r: &Range, value: f64) -> Result<(), String> {
    let value = if r.integer {
        format!("{}", value as i64)
    } else if value.is_nan() {
        "nan".to_string()
    } else {
        format!("{value:?}")
    };
    // The context without the key itself (a key given twice is a TOML error).
    let context: String = r
        .context
        .lines()
        .filter(|l| !l.starts_with(&format!("{} = ", r.key)))
        .map(|l| format!("{l}\n"))
        .collect();
    let text = format!("[{}]\n{context}{} = {value}\n", r.section, r.key);
    sarpilot::daemon::DaemonConfig::parse(&text)
        .map(drop)
        .map_err(|e| e.to_string())
}

/// Each key's comment in the shipped file: the comment lines above it and any after it.
fn documentation(shipped: &str, section: &str, key: &str) -> String {
    let lines: Vec<&str> = shipped.lines().collect();
    let start = lines
        .iter()
        .position(|l| l.trim_start_matches(['#', ' ']) == format!("[{section}]"))
        .unwrap_or_else(|| panic!("no [{section}] in deploy/sarpilot.toml"));
    let at = (start + 1..lines.len())
        .find(|&i| {
            lines[i]
                .trim_start_matches(['#', ' '])
                .starts_with(&format!("{key} = "))
        })
        .unwrap_or_else(|| panic!("no {section}.{key} in deploy/sarpilot.toml"));
    let mut text: Vec<&str> = lines[start + 1..at]
        .iter()
        .rev()
        .take_while(|l| l.starts_with('#') && !l.contains(" = "))
        .map(|l| l.trim_start_matches(['#', ' ']))
        .collect();
    text.reverse();
    let line = lines[at].trim_start_matches(['#', ' ']);
    text.extend(line.split_once('#').map(|(_, comment)| comment.trim()));
    text.join(" ")
}

/// Each key accepts its range's ends and refuses what lies past them (1e300 among it) with a
/// message naming the key and the range; deploy/sarpilot.toml states the same range.
#[test]
fn every_numeric_key_is_bounded_and_its_range_documented() {
    let shipped = std::fs::read_to_string(SHIPPED).unwrap();
    for r in RANGES {
        let name = format!("{}.{}", r.section, r.key);
        let stated = format!("{} to {}", r.low, r.high);
        let doc = documentation(&shipped, r.section, r.key);
        assert!(
            doc.contains(&stated),
            "deploy/sarpilot.toml does not give {name} the range {stated}: {doc:?}"
        );
        for value in [r.low, r.high] {
            if let Err(e) = parse_with(r, value) {
                panic!("{name} = {value} is in range, refused: {e}");
            }
        }
        let step = if r.integer {
            1.0
        } else {
            ((r.high - r.low) * 0.01).max(0.001)
        };
        let mut outside = vec![r.high + step];
        if !r.integer {
            outside.extend([1e300, f64::NAN]);
        }
        // Below an unsigned integer's 0 is a type error, named by the parser.
        if !(r.integer && r.low == 0.0) {
            outside.push(r.low - step);
        }
        // Above a u8's 255 is a type error too.
        if r.key == "system_id" {
            outside.retain(|&v| v < 256.0);
        }
        for value in outside {
            let error = match parse_with(r, value) {
                Ok(()) => panic!("{name} = {value} is out of range, accepted"),
                Err(e) => e,
            };
            let range = format!("between {} and {}", r.low, r.high);
            assert!(
                error.contains(&name) && error.contains(&range),
                "{name} = {value}: {error:?} does not name the key and the range {range}"
            );
        }
    }
}
