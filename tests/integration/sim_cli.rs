//! Runs the real `sarpilot sim` binary.

use serde_json::Value;

use crate::common::{sarpilot, sarpilot_ok};

#[test]
fn json_has_the_documented_fields() {
    let stdout = sarpilot_ok(&[
        "sim",
        "--scenario",
        "paper-ros-18x18-v0.3",
        "--strategies",
        "lawn-mower,weight-based",
        "--runs",
        "30",
        "--seed",
        "4",
        "--format",
        "json",
    ]);
    let v: Value = serde_json::from_slice(&stdout).unwrap();
    assert_eq!(v["scenario"], "paper-ros-18x18-v0.3");
    assert_eq!(v["runs"], 30);
    for name in ["lawn-mower", "weight-based"] {
        let s = &v["strategies"][name];
        for key in [
            "success_rate",
            "median_time_to_find_s",
            "p90_time_to_find_s",
            "median_time_after_report_s",
            "median_iterations",
            "mean_decision_time_us",
        ] {
            assert!(s[key].is_number(), "{name}.{key} in {s}");
        }
    }
}

#[test]
fn sim_flies_ardupilot_and_names_the_autopilot_in_the_table_and_the_csv() {
    let args = |flavour: &'static str, format: &'static str| {
        [
            "sim",
            "--scenario",
            "paper-ros-18x18-v0.3",
            "--strategies",
            "weight-based",
            "--runs",
            "6",
            "--flavour",
            flavour,
            "--format",
            format,
        ]
    };
    let table = String::from_utf8(sarpilot_ok(&args("ardupilot", "table"))).unwrap();
    assert!(table.contains("autopilot ardupilot"), "{table}");
    let csv = String::from_utf8(sarpilot_ok(&args("ardupilot", "csv"))).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let column = header
        .iter()
        .position(|h| *h == "flavour")
        .expect("a flavour column");
    let take_offs = header.iter().position(|h| *h == "take_offs").unwrap();
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 6);
    for row in &rows {
        assert_eq!(row[column], "ardupilot", "{row:?}");
        assert_eq!(row[take_offs], "1", "{row:?}");
    }
    // ArduPilot finds too: its take-off flies into the same search.
    let found = header.iter().position(|h| *h == "found").unwrap();
    assert!(rows.iter().any(|r| r[found] == "true"), "{csv}");
    let px4 = String::from_utf8(sarpilot_ok(&args("px4", "table"))).unwrap();
    assert!(px4.contains("autopilot px4"), "{px4}");
}

#[test]
fn out_dir_gets_runs_and_plots() {
    let dir = std::env::temp_dir().join(format!("sarpilot-sim-out-{}", std::process::id()));
    let out = sarpilot(&[
        "sim",
        "--scenario",
        "paper-ros-20x20-v0.6",
        "--runs",
        "20",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let runs = std::fs::read_to_string(dir.join("runs.csv")).unwrap();
    // A header and one line per run and strategy (all of them by default).
    let strategies = sarpilot::planner::StrategyKind::ALL.len();
    assert_eq!(runs.lines().count(), 1 + 20 * strategies);
    #[cfg(feature = "plot")]
    for file in [
        "cdf-time-to-find.png",
        "cdf-time-after-report.png",
        "trajectory-weight-based.png",
    ] {
        assert!(
            std::fs::metadata(dir.join(file)).unwrap().len() > 1000,
            "{file}"
        );
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn invalid_scenario_files_name_the_key() {
    let dir = std::env::temp_dir().join(format!("sarpilot-bad-scenario-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let good = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/scenarios/paper-ros-20x20-v0.6.toml"
    ))
    .unwrap();
    let cases = [
        ("speed_mps = 0.6", "speed_mps = -0.6", "survivor.speed_mps"),
        ("radius_m = 2", "radius_m = 2\nradius = 3", "radius"),
        ("dt_s = 0.05", "dt_s = 5", "sim.dt_s"),
    ];
    for (index, (from, to, key)) in cases.iter().enumerate() {
        let path = dir.join(format!("bad{index}.toml"));
        std::fs::write(&path, good.replacen(from, to, 1)).unwrap();
        let out = sarpilot(&["sim", "--scenario", path.to_str().unwrap(), "--runs", "1"]);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success());
        assert!(stderr.contains(key), "{to}: {stderr}");
        assert_eq!(stderr.lines().count(), 1, "{stderr}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn trace_prints_a_timeline() {
    let out = sarpilot(&[
        "sim",
        "--scenario",
        "paper-ros-20x20-v0.6",
        "--strategies",
        "weight-based",
        "--trace",
        "--run",
        "2",
    ]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("report from observer"), "{text}");
    assert!(text.contains("found the survivor"), "{text}");
}
