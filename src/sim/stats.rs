//! Aggregates of many runs: success rate with a 95% interval, time-to-find quantiles.

use super::run::RunOutcome;
use serde::Serialize;

/// Per-strategy figures over all runs of a scenario.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StrategySummary {
    pub runs: usize,
    pub found: usize,
    pub success_rate: f64,
    /// Wilson score interval, 95%.
    pub success_rate_ci95: [f64; 2],
    pub median_time_to_find_s: Option<f64>,
    pub p90_time_to_find_s: Option<f64>,
    pub mean_time_to_find_s: Option<f64>,
    pub median_time_after_report_s: Option<f64>,
    pub p90_time_after_report_s: Option<f64>,
    pub mean_time_after_report_s: Option<f64>,
    pub reported_runs: usize,
    pub median_distance_flown_m: Option<f64>,
    pub median_iterations: Option<f64>,
    pub mean_decision_time_us: f64,
}

impl StrategySummary {
    pub fn of(outcomes: &[&RunOutcome]) -> Self {
        let runs = outcomes.len();
        let found: Vec<&&RunOutcome> = outcomes.iter().filter(|o| o.found).collect();
        let times: Vec<f64> = found.iter().filter_map(|o| o.time_to_find_s).collect();
        let after: Vec<f64> = found.iter().filter_map(|o| o.time_after_report_s).collect();
        let distance: Vec<f64> = found.iter().map(|o| o.distance_flown_m).collect();
        let iterations: Vec<f64> = found.iter().map(|o| o.iterations as f64).collect();
        let decisions: u64 = outcomes.iter().map(|o| o.decisions).sum();
        let decision_time: f64 = outcomes.iter().map(|o| o.decision_time_s).sum();
        Self {
            runs,
            found: found.len(),
            success_rate: ratio(found.len(), runs),
            success_rate_ci95: wilson_interval(found.len(), runs),
            median_time_to_find_s: quantile(&times, 0.5),
            p90_time_to_find_s: quantile(&times, 0.9),
            mean_time_to_find_s: mean(&times),
            median_time_after_report_s: quantile(&after, 0.5),
            p90_time_after_report_s: quantile(&after, 0.9),
            mean_time_after_report_s: mean(&after),
            reported_runs: outcomes
                .iter()
                .filter(|o| o.first_report_s.is_some())
                .count(),
            median_distance_flown_m: quantile(&distance, 0.5),
            median_iterations: quantile(&iterations, 0.5),
            mean_decision_time_us: if decisions == 0 {
                0.0
            } else {
                decision_time / decisions as f64 * 1e6
            },
        }
    }
}

fn ratio(part: usize, whole: usize) -> f64 {
    if whole == 0 {
        0.0
    } else {
        part as f64 / whole as f64
    }
}

/// The Wilson score interval for a binomial proportion at 95% (z = 1.96).
pub fn wilson_interval(successes: usize, trials: usize) -> [f64; 2] {
    if trials == 0 {
        return [0.0, 1.0];
    }
    let z = 1.959_963_984_540_054_f64;
    let n = trials as f64;
    let p = successes as f64 / n;
    let denominator = 1.0 + z * z / n;
    let centre = (p + z * z / (2.0 * n)) / denominator;
    let half = z * (p * (1.0 - p) / n + z * z / (4.0 * n * n)).sqrt() / denominator;
    [(centre - half).max(0.0), (centre + half).min(1.0)]
}

/// Linear-interpolated quantile (type 7, as numpy's default); `None` for no data.
pub fn quantile(values: &[f64], q: f64) -> Option<f64> {
    if values.is_empty() {
        return None;
    }
    let mut sorted = values.to_vec();
    sorted.sort_by(f64::total_cmp);
    let position = q.clamp(0.0, 1.0) * (sorted.len() - 1) as f64;
    let low = position.floor() as usize;
    let high = position.ceil() as usize;
    Some(sorted[low] + (sorted[high] - sorted[low]) * (position - low as f64))
}

pub fn mean(values: &[f64]) -> Option<f64> {
    (!values.is_empty()).then(|| values.iter().sum::<f64>() / values.len() as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_match_numpy() {
        let v = [1.0, 2.0, 3.0, 4.0];
        assert_eq!(quantile(&v, 0.5), Some(2.5));
        assert!((quantile(&v, 0.9).unwrap() - 3.7).abs() < 1e-12);
        assert_eq!(quantile(&[], 0.5), None);
        assert_eq!(mean(&v), Some(2.5));
    }

    #[test]
    fn wilson_interval_known_values() {
        // 50 of 100: 0.404 .. 0.596.
        let [lo, hi] = wilson_interval(50, 100);
        assert!(
            (lo - 0.4038).abs() < 1e-3 && (hi - 0.5962).abs() < 1e-3,
            "{lo} {hi}"
        );
        let [lo, hi] = wilson_interval(10, 10);
        assert!(
            (hi - 1.0).abs() < 1e-9 && lo > 0.69 && lo < 0.73,
            "{lo} {hi}"
        );
    }
}
