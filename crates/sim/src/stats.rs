//! Aggregates of many runs: success rate with a 95% interval, and time to find as a censored
//! distribution: a run not found counts as not found within its flight (Kaplan-Meier), so
//! the medians do not hide failures.

use crate::run::RunOutcome;
use serde::Serialize;

/// Per-strategy figures over all runs of a scenario.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StrategySummary {
    pub runs: usize,
    pub found: usize,
    pub success_rate: f64,
    /// Wilson score interval, 95%.
    pub success_rate_ci95: [f64; 2],
    /// Over all runs, a run not found counting as not found within the flight time; `None`
    /// when fewer than half (a tenth) of the runs found the survivor.
    pub median_time_to_find_s: Option<f64>,
    pub p90_time_to_find_s: Option<f64>,
    /// Among the runs that found the survivor.
    pub mean_time_to_find_s: Option<f64>,
    /// Over the runs that got a report (Kaplan-Meier: a run not found is censored at the
    /// flight time left after its report).
    pub median_time_after_report_s: Option<f64>,
    pub p90_time_after_report_s: Option<f64>,
    /// Among the runs found after a report.
    pub mean_time_after_report_s: Option<f64>,
    pub reported_runs: usize,
    pub reported_share: f64,
    /// Among the runs that found the survivor.
    pub median_distance_flown_m: Option<f64>,
    pub median_iterations: Option<f64>,
    /// Of all the fleet's looks, the share at a cell looked at within the staleness window
    /// since the latest report.
    pub repeat_look_share: f64,
    /// Time of one `Mission::handle` call (the whole decision: looks, replanning, failsafes).
    pub mean_decision_time_us: f64,
    pub max_decision_time_us: f64,
    /// Over all runs, of every two drones in the air at once: the closest horizontal
    /// approach while less than 8 m apart vertically, and the least vertical distance
    /// while less than 15 m apart horizontally (`None`: never that close).
    pub min_horizontal_separation_m: Option<f64>,
    pub min_vertical_separation_m: Option<f64>,
    /// Targets set outside the area while searching or inside a no-fly zone, over all runs.
    pub targets_outside: u64,
    /// Survivors a run holds (the scenario's), and the share of runs that found them all
    /// within the flight, with its 95% interval.
    pub survivors: u32,
    pub all_found: usize,
    pub all_found_rate: f64,
    pub all_found_rate_ci95: [f64; 2],
    /// Time to the last survivor over all runs (Kaplan-Meier, a run that did not find them
    /// all counting as not within the flight).
    pub median_all_found_s: Option<f64>,
    pub p90_all_found_s: Option<f64>,
    /// Survivors found a run, on average.
    pub mean_survivors_found: f64,
    /// False alarms a flight, the time lost to them (detection to searching again) a
    /// flight, detections nobody answered a flight, and false alarms taken for survivors.
    pub mean_false_alarms: f64,
    pub mean_false_alarm_time_s: f64,
    pub mean_unconfirmed: f64,
    pub false_finds: u64,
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
        let to_find: Vec<(f64, bool)> = outcomes
            .iter()
            .map(|o| (o.time_to_find_s.unwrap_or(o.flight_time_s), o.found))
            .collect();
        let after_report: Vec<(f64, bool)> = outcomes
            .iter()
            .filter_map(|o| {
                let report = o.first_report_s?;
                Some(match o.time_after_report_s {
                    Some(after) => (after, true),
                    None => ((o.flight_time_s - report).max(0.0), false),
                })
            })
            .collect();
        let reported_runs = after_report.len();
        let all_found = outcomes.iter().filter(|o| o.all_found_s.is_some()).count();
        let to_all: Vec<(f64, bool)> = outcomes
            .iter()
            .map(|o| {
                (
                    o.all_found_s.unwrap_or(o.flight_time_s),
                    o.all_found_s.is_some(),
                )
            })
            .collect();
        let per_run = |f: &dyn Fn(&RunOutcome) -> f64| {
            mean(&outcomes.iter().map(|o| f(o)).collect::<Vec<_>>()).unwrap_or(0.0)
        };
        Self {
            runs,
            found: found.len(),
            success_rate: ratio(found.len(), runs),
            success_rate_ci95: wilson_interval(found.len(), runs),
            median_time_to_find_s: km_quantile(&to_find, 0.5),
            p90_time_to_find_s: km_quantile(&to_find, 0.9),
            mean_time_to_find_s: mean(&times),
            median_time_after_report_s: km_quantile(&after_report, 0.5),
            p90_time_after_report_s: km_quantile(&after_report, 0.9),
            mean_time_after_report_s: mean(&after),
            reported_runs,
            reported_share: ratio(reported_runs, runs),
            median_distance_flown_m: quantile(&distance, 0.5),
            median_iterations: quantile(&iterations, 0.5),
            repeat_look_share: ratio(
                outcomes.iter().map(|o| o.repeat_looks as usize).sum(),
                outcomes.iter().map(|o| o.looks as usize).sum(),
            ),
            mean_decision_time_us: if decisions == 0 {
                0.0
            } else {
                decision_time / decisions as f64 * 1e6
            },
            max_decision_time_us: outcomes
                .iter()
                .map(|o| o.decision_max_s * 1e6)
                .fold(0.0, f64::max),
            min_horizontal_separation_m: outcomes
                .iter()
                .filter_map(|o| o.min_horizontal_m)
                .reduce(f64::min),
            min_vertical_separation_m: outcomes
                .iter()
                .filter_map(|o| o.min_vertical_m)
                .reduce(f64::min),
            targets_outside: outcomes.iter().map(|o| o.targets_outside).sum(),
            survivors: outcomes.iter().map(|o| o.survivors).max().unwrap_or(1),
            all_found,
            all_found_rate: ratio(all_found, runs),
            all_found_rate_ci95: wilson_interval(all_found, runs),
            median_all_found_s: km_quantile(&to_all, 0.5),
            p90_all_found_s: km_quantile(&to_all, 0.9),
            mean_survivors_found: per_run(&|o| f64::from(o.survivors_found)),
            mean_false_alarms: per_run(&|o| f64::from(o.false_alarms)),
            mean_false_alarm_time_s: per_run(&|o| o.false_alarm_time_s),
            mean_unconfirmed: per_run(&|o| f64::from(o.unconfirmed)),
            false_finds: outcomes.iter().map(|o| u64::from(o.false_finds)).sum(),
        }
    }
}

/// The Kaplan-Meier estimate of the share found by each time: `(time, found)` per run, a run
/// not found being censored at its time. Returns the steps `(time, share found)`.
pub fn kaplan_meier(samples: &[(f64, bool)]) -> Vec<(f64, f64)> {
    let mut sorted = samples.to_vec();
    // Events before censorings at the same time, as is usual.
    sorted.sort_by(|a, b| a.0.total_cmp(&b.0).then(b.1.cmp(&a.1)));
    let mut at_risk = sorted.len() as f64;
    let mut surviving = 1.0;
    let mut steps = Vec::new();
    let mut i = 0;
    while i < sorted.len() {
        let time = sorted[i].0;
        let (mut events, mut leaving) = (0.0, 0.0);
        while i < sorted.len() && sorted[i].0 == time {
            if sorted[i].1 {
                events += 1.0;
            }
            leaving += 1.0;
            i += 1;
        }
        if events > 0.0 {
            surviving *= 1.0 - events / at_risk;
            steps.push((time, 1.0 - surviving));
        }
        at_risk -= leaving;
    }
    steps
}

/// The first time by which a share `q` of the runs has found the survivor, by Kaplan-Meier;
/// `None` if that share is not reached within the runs' times.
pub fn km_quantile(samples: &[(f64, bool)], q: f64) -> Option<f64> {
    kaplan_meier(samples)
        .into_iter()
        .find(|&(_, found)| found >= q - 1e-12)
        .map(|(time, _)| time)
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
    fn kaplan_meier_counts_the_runs_not_found() {
        // 4 runs of 100 s: found at 10 and 30, two not found. Half found by 30 s; a median
        // over the found runs only would say 20 s.
        let runs = [(10.0, true), (100.0, false), (30.0, true), (100.0, false)];
        assert_eq!(km_quantile(&runs, 0.5), Some(30.0));
        assert_eq!(km_quantile(&runs, 0.9), None);
        // Censored early: the run that left at 20 s no longer counts from then on.
        let censored = [(10.0, true), (20.0, false), (30.0, true), (40.0, true)];
        let steps = kaplan_meier(&censored);
        assert_eq!(steps[0], (10.0, 0.25));
        // After the censoring 2 are at risk: 0.75 * 1/2 left.
        assert!((steps[1].1 - 0.625).abs() < 1e-12, "{steps:?}");
        assert_eq!(steps[2], (40.0, 1.0));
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
