//! Runs the real `sarpilot plan` binary.

use serde_json::Value;

use crate::common::{sarpilot, sarpilot_ok};

#[test]
fn json_plan_of_a_20_by_20_area() {
    let stdout = sarpilot_ok(&[
        "plan",
        "--width",
        "20",
        "--height",
        "20",
        "--cell",
        "1",
        "--survivor",
        "10.5,10.5",
        "--heading",
        "45",
        "--format",
        "json",
    ]);
    let plan: Value = serde_json::from_slice(&stdout).unwrap();
    let n = plan["n"].as_u64().unwrap();
    assert_eq!(n, 10);
    let w = &plan["weights"];
    let w1 = n.pow(3) + n + n.pow(2) + n.pow(3);
    assert_eq!(w["w1"].as_u64(), Some(w1));
    assert_eq!(w["w2"].as_u64(), Some((w1 - n) / n));
    assert_eq!(w["w3"].as_u64(), Some((w1 - n - n * n) / (n * n)));
    assert_eq!(w["w4"].as_u64(), Some(1));
    assert_eq!(w["w5"].as_u64(), Some(w1 * n + 1));

    let waypoints = plan["waypoints"].as_array().unwrap();
    assert_eq!(waypoints.len(), 400);
    let unique: std::collections::HashSet<(u64, u64)> = waypoints
        .iter()
        .map(|p| (p["col"].as_u64().unwrap(), p["row"].as_u64().unwrap()))
        .collect();
    assert_eq!(unique.len(), 400);
    assert_eq!(waypoints[0]["quadrant"], "survivor");
    assert_eq!(waypoints[0]["weight"].as_u64(), Some(w1 * n + 1));
    assert_eq!(
        (waypoints[0]["x"].as_f64(), waypoints[0]["y"].as_f64()),
        (Some(10.5), Some(10.5))
    );
    let weights: Vec<u64> = waypoints
        .iter()
        .map(|p| p["weight"].as_u64().unwrap())
        .collect();
    assert!(weights.windows(2).all(|p| p[0] >= p[1]));
    assert!(plan["path_length_m"].as_f64().unwrap() >= 399.0);
}

#[test]
fn csv_and_summary_formats() {
    let out = sarpilot(&[
        "plan",
        "--cell",
        "2",
        "--survivor",
        "3,3",
        "--heading",
        "270",
        "--format",
        "csv",
        "--strategy",
        "lawn-mower",
        "--start",
        "20,0",
    ]);
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("x,y,col,row,ring,quadrant,weight"));
    assert_eq!(
        lines
            .next()
            .map(|l| l.split(',').take(2).collect::<Vec<_>>()),
        Some(vec!["19.0", "1.0"])
    );
    assert_eq!(text.lines().count(), 101);

    let out = sarpilot(&[
        "plan",
        "--survivor",
        "3,3",
        "--heading",
        "10",
        "--cell",
        "1",
    ]);
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.contains("waypoints     400"), "{text}");
    assert!(text.contains("W1 "), "{text}");
}

#[test]
fn bad_input_fails_with_a_one_line_error_naming_the_argument() {
    let cases: &[(&[&str], &str)] = &[
        (&["--survivor", "30,3", "--heading", "1"], "--survivor"),
        (&["--survivor", "nan,3", "--heading", "1"], "--survivor"),
        (&["--survivor", "3,3", "--heading", "inf"], "--heading"),
        (
            &["--survivor", "3,3", "--heading", "1", "--cell", "0"],
            "--cell",
        ),
        (
            &["--survivor", "3,3", "--heading", "1", "--cell", "-2"],
            "--cell",
        ),
        (
            &[
                "--survivor",
                "3,3",
                "--heading",
                "1",
                "--width",
                "1e9",
                "--cell",
                "0.01",
            ],
            "--cell",
        ),
        (
            &["--survivor", "3,3", "--heading", "1", "--width", "0"],
            "--width",
        ),
        (
            &["--survivor", "3,3", "--heading", "1", "--start", "x,1"],
            "--start",
        ),
        (
            &["--survivor", "3,3", "--heading", "1", "--plot", "out.gif"],
            "--plot",
        ),
    ];
    for (args, flag) in cases {
        let mut all = vec!["plan"];
        all.extend_from_slice(args);
        let out = sarpilot(&all);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} should fail");
        assert!(stderr.contains(flag), "{args:?}: {stderr}");
        assert!(!stderr.contains("panicked"), "{args:?}: {stderr}");
        assert!(
            stderr.lines().next().unwrap_or("").starts_with("error:"),
            "{stderr}"
        );
    }
}

#[cfg(feature = "plot")]
#[test]
fn plots_png_and_svg() {
    let dir = std::env::temp_dir().join(format!("sarpilot-plot-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for name in ["plan.png", "plan.svg"] {
        let path = dir.join(name);
        let out = sarpilot(&[
            "plan",
            "--survivor",
            "4,14",
            "--heading",
            "120",
            "--cell",
            "1",
            "--plot",
            path.to_str().unwrap(),
        ]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        assert!(std::fs::metadata(&path).unwrap().len() > 1000);
    }
    std::fs::remove_dir_all(&dir).ok();
}
