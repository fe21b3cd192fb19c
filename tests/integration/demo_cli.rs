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

/// What a demo said of its run: when the (first) survivor was found, `None` if not, and
/// how many survivors were found and confirmed.
fn demo_story(args: &[&str]) -> (Option<f64>, usize, String) {
    let out = Command::new(BIN)
        .arg("demo")
        .args(args)
        .output()
        .expect("demo runs");
    let stdout = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(
        out.status.success() && stdout.contains("ended landed"),
        "demo {args:?}:\n{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let result = stdout
        .lines()
        .find(|l| l.starts_with("result: "))
        .unwrap_or_default()
        .to_string();
    let found_s = result
        .split_once(" m after ")
        .and_then(|(_, rest)| rest.split_once(" s simulated"))
        .and_then(|(t, _)| t.parse::<f64>().ok());
    let confirmed = stdout.matches("survivor found at (").count();
    (found_s, confirmed, stdout)
}

/// A shipped scenario with a shorter flight, as a file, so that a run the simulator does not
/// find ends soon in the demo too.
fn shortened(
    name: &str,
    flight_time_s: f64,
    dir: &std::path::Path,
) -> (String, sarpilot::sim::Scenario) {
    let mut scenario = sarpilot::sim::Scenario::load(name).expect("shipped");
    scenario.uav.flight_time_s = flight_time_s;
    scenario.name = format!("{name}-short");
    let path = dir.join(format!("{name}-short.toml"));
    std::fs::write(&path, toml::to_string(&scenario).expect("toml")).unwrap();
    (path.display().to_string(), scenario)
}

#[test]
fn the_demo_tells_the_same_story_as_sim_for_the_same_run() {
    // The runs where the demo and sim once disagreed (Table 1.1 at 2 m/s, seed 777, runs 1,
    // 3 and 4: sim found at 90 s, the demo at 935 s), and a wandering survivor, whose random
    // walk the demo's world draws as sim's does. Each flight cut to 5 minutes, at 10x: the
    // take-off's protocol steps still wait on the wall clock (PX4's 1.2 s pre-stream).
    let dir = std::env::temp_dir().join(format!("sarpilot-demo-sim-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let cases = [
        ("paper-table-1.1-v2.0", 777, [1, 3, 4]),
        ("wandering-v1.0", 1, [0, 2, 5]),
    ];
    let mut runs = Vec::new();
    for (name, seed, numbers) in cases {
        let (path, scenario) = shortened(name, 300.0, &dir);
        let grid = scenario.grid().unwrap();
        for run in numbers {
            let sim = sarpilot::sim::run_once(
                &scenario,
                &grid,
                sarpilot::planner::StrategyKind::WeightBased,
                seed,
                run,
                None,
            );
            runs.push((path.clone(), seed, run, sim.time_to_find_s));
        }
    }
    // Side by side: each mostly waits on its simulated clock.
    let stories: Vec<_> = std::thread::scope(|s| {
        let handles: Vec<_> = runs
            .iter()
            .map(|(path, seed, run, _)| {
                s.spawn(move || {
                    let (seed, run) = (seed.to_string(), run.to_string());
                    demo_story(&[
                        "--scenario",
                        path,
                        "--seed",
                        &seed,
                        "--run",
                        &run,
                        "--speedup",
                        "10",
                    ])
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    for ((path, seed, run, sim), (demo, _, stdout)) in runs.iter().zip(&stories) {
        let what = format!("{path} seed {seed} run {run}: sim {sim:?}, demo {demo:?}");
        eprintln!("{what}");
        match (sim, demo) {
            (Some(sim), Some(demo)) => {
                assert!((demo - sim).abs() <= 0.25 * sim + 15.0, "{what}\n{stdout}")
            }
            (None, None) => {}
            _ => panic!("found in one and not the other: {what}\n{stdout}"),
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn two_survivors_are_both_found_and_confirmed_in_one_flight() {
    // The first run whose two survivors the simulator finds early: the demo finds and its
    // operator confirms both, over the radio, and the mission ends.
    let mut scenario = sarpilot::sim::Scenario::load("paper-table-1.1-v0.6").unwrap();
    scenario.survivor.survivors = 2;
    let grid = scenario.grid().unwrap();
    let run = (0..200)
        .find(|&run| {
            let o = sarpilot::sim::run_once(
                &scenario,
                &grid,
                sarpilot::planner::StrategyKind::WeightBased,
                1,
                run,
                None,
            );
            o.all_found_s.is_some_and(|t| t < 300.0)
        })
        .expect("a run with both found early");
    let run = run.to_string();
    let (first, confirmed, stdout) = demo_story(&[
        "--scenario",
        "paper-table-1.1-v0.6",
        "--survivors",
        "2",
        "--seed",
        "1",
        "--run",
        &run,
        "--speedup",
        "20",
    ]);
    assert!(first.is_some(), "{stdout}");
    assert_eq!(confirmed, 2, "{stdout}");
    assert!(
        stdout.contains("2 of 2 survivors found and confirmed"),
        "{stdout}"
    );
    assert_eq!(
        stdout.matches("operator: sar confirm").count(),
        2,
        "{stdout}"
    );
    assert!(stdout.contains("all 2 survivors found"), "{stdout}");
}
