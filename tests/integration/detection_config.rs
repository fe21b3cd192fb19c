//! `[detection]` and `[search] survivors` in `sarpilot check-config`: good values pass, bad
//! ones fail with exit 78 (EX_CONFIG) and a line naming the key.

use crate::config_cli::check;

#[test]
fn detection_keys_and_survivors_are_checked() {
    let (code, stdout, stderr) = check(
        "[search]\nsurvivors = \"unknown\"\n[detection]\non_unconfirmed = \"hold\"\n\
         confirm_timeout_s = 30.0\n",
        &[],
    );
    assert_eq!(code, 0, "{stderr}");
    assert!(stdout.contains("survivors = \"unknown\""), "{stdout}");
    assert!(stdout.contains("on_unconfirmed = \"hold\""), "{stdout}");
    let (code, stdout, stderr) = check("", &[("SARPILOT__SEARCH__SURVIVORS", "3")]);
    assert_eq!(code, 0, "{stderr}");
    assert!(stdout.contains("survivors = 3"), "{stdout}");
    for (name, text, key) in [
        (
            "policy",
            "[detection]\non_unconfirmed = \"maybe\"\n",
            "on_unconfirmed",
        ),
        (
            "timeout",
            "[detection]\nconfirm_timeout_s = 0.0\n",
            "detection.confirm_timeout_s",
        ),
        (
            "altitude",
            "[detection]\nconfirm_altitude_m = 1e300\n",
            "detection.confirm_altitude_m",
        ),
        (
            "ttl",
            "[detection]\nfalse_alarm_ttl_s = -1.0\n",
            "detection.false_alarm_ttl_s",
        ),
        (
            "sigma",
            "[detection]\nplaced_sigma_m = 0.0\n",
            "detection.placed_sigma_m",
        ),
        (
            "unknown-key",
            "[detection]\nconfirm_after_s = 3.0\n",
            "confirm_after_s",
        ),
        ("none", "[search]\nsurvivors = 0\n", "survivors"),
        ("many", "[search]\nsurvivors = 20000\n", "search.survivors"),
        ("word", "[search]\nsurvivors = \"several\"\n", "survivors"),
    ] {
        let (code, _, stderr) = check(text, &[]);
        assert_eq!(code, 78, "{name}: {text}: {stderr}");
        assert!(
            stderr.contains(key),
            "{text}: {stderr:?} does not name {key}"
        );
    }
}
