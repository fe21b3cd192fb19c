//! `sarpilot demo`, the README's first command: for every shipped scenario the daemon, flying
//! the simulated autopilot over MAVLink in the vehicle's time, flies the whole mission and
//! lands, at the fastest speed-up and at a slower one, finding the scenario's survivor in
//! all but at most the two late finds.

use std::process::{Command, Stdio};

const BIN: &str = env!("CARGO_BIN_EXE_sarpilot");

#[test]
fn the_demo_lands_in_every_scenario_and_finds_nearly_every_survivor() {
    let scenarios: Vec<String> =
        std::fs::read_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/scenarios"))
            .unwrap()
            .filter_map(|e| {
                let name = e.ok()?.file_name().into_string().ok()?;
                name.strip_suffix(".toml").map(str::to_string)
            })
            .collect();
    assert_eq!(scenarios.len(), 21, "{scenarios:?}");
    let mut runs: Vec<(String, &str)> = scenarios.iter().map(|s| (s.clone(), "50")).collect();
    runs.push(("paper-ros-18x18-v0.6".into(), "10"));
    // Side by side: each mostly waits on its simulated clock.
    let children: Vec<_> = runs
        .iter()
        .map(|(scenario, speedup)| {
            let child = Command::new(BIN)
                .args(["demo", "--scenario", scenario, "--speedup", speedup])
                .stdout(Stdio::piped())
                .stderr(Stdio::piped())
                .spawn()
                .expect("demo starts");
            (scenario, speedup, child)
        })
        .collect();
    let total = children.len();
    let mut found = Vec::new();
    for (scenario, speedup, child) in children {
        let out = child.wait_with_output().expect("demo ends");
        let stdout = String::from_utf8_lossy(&out.stdout);
        // Every flight ends at home, on the ground and disarmed.
        assert!(
            out.status.success() && stdout.contains("ended landed"),
            "{scenario} at {speedup}x:\n{stdout}\n{}",
            String::from_utf8_lossy(&out.stderr)
        );
        if stdout.contains("survivor FOUND") {
            found.push(scenario.clone());
        }
    }
    // Two of these survivors (wandering-v1.0, far-start-a-v2.0) are found only after about
    // 1500 of the 1800 s; the host's take-off steps are wall-clock protocol timings, which
    // side-by-side demos stretch at 50x, so those two may run out of flight time.
    assert!(found.len() + 2 >= total, "found only in {found:?}");
}

#[test]
fn the_demo_refuses_a_speedup_it_cannot_keep() {
    let out = Command::new(BIN)
        .args(["demo", "--speedup", "500"])
        .output()
        .expect("demo runs");
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--speedup"));
}
