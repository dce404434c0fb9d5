//! What a curriculum does to the training goals, measured the same way for every goal source
//! (the env's included, so the baseline has the same columns): per epoch, the spread of the
//! distance from each training episode's initial achieved goal to its training goal, beside the
//! same for the env goals that proposals replaced; the share of proposed goals; and intrinsic
//! success (the training goal reached at least once, and at the end).

use crate::curriculum::EpisodeReport;
use serde::{Deserialize, Serialize};

/// The accumulators of one epoch; checkpointed with the loop's progress.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GoalDiagnostics {
    /// `|training goal - initial achieved goal|` of every training episode.
    goal_distances: Vec<f64>,
    /// `|env goal - initial achieved goal|` of the episodes whose env goal was replaced.
    replaced_distances: Vec<f64>,
    episodes: u64,
    proposed: u64,
    reached_once: u64,
    reached_final: u64,
}

/// The percentiles reported per epoch.
const PERCENTILES: [(&str, f64); 3] = [("p10", 10.0), ("p50", 50.0), ("p90", 90.0)];

impl GoalDiagnostics {
    /// One training episode: the distances of its training goal and (when proposed) of the env
    /// goal it replaced, both from the initial achieved goal.
    pub fn record(
        &mut self,
        goal_distance: f64,
        replaced_distance: Option<f64>,
        report: &EpisodeReport,
    ) {
        self.goal_distances.push(goal_distance);
        self.replaced_distances.extend(replaced_distance);
        self.episodes += 1;
        self.proposed += u64::from(report.proposed);
        self.reached_once += u64::from(report.reached_once);
        self.reached_final += u64::from(report.final_success);
    }

    /// The epoch's columns (`goals_*`, always the same names), resetting the accumulators.
    pub fn take_metrics(&mut self) -> Vec<(String, f64)> {
        let mut taken = std::mem::take(self);
        let mut metrics = Vec::with_capacity(9);
        for (prefix, distances) in [
            ("goals_distance", &mut taken.goal_distances),
            ("goals_replaced_distance", &mut taken.replaced_distances),
        ] {
            distances.sort_by(f64::total_cmp);
            for (name, p) in PERCENTILES {
                metrics.push((format!("{prefix}_{name}"), percentile(distances, p)));
            }
        }
        let share = |count: u64| {
            if taken.episodes == 0 {
                f64::NAN
            } else {
                count as f64 / taken.episodes as f64
            }
        };
        metrics.push(("goals_proposed_fraction".into(), share(taken.proposed)));
        metrics.push(("goals_reached_once".into(), share(taken.reached_once)));
        metrics.push(("goals_reached_final".into(), share(taken.reached_final)));
        metrics
    }
}

/// The `p`-th percentile (0..=100) of sorted values, interpolated linearly between the closest
/// ranks (NumPy's default); NaN for no values.
pub fn percentile(sorted: &[f64], p: f64) -> f64 {
    match sorted.len() {
        0 => f64::NAN,
        1 => sorted[0],
        n => {
            let rank = p / 100.0 * (n - 1) as f64;
            let below = rank.floor() as usize;
            let above = (below + 1).min(n - 1);
            let fraction = rank - below as f64;
            sorted[below] + (sorted[above] - sorted[below]) * fraction
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_interpolate_between_ranks_as_numpy_does() {
        // numpy.percentile([1, 2, 3, 4, 10], [10, 50, 90]) == [1.4, 3.0, 7.6]
        let sorted = [1.0, 2.0, 3.0, 4.0, 10.0];
        let close = |a: f64, b: f64| (a - b).abs() < 1e-12;
        assert!(close(percentile(&sorted, 10.0), 1.4));
        assert!(close(percentile(&sorted, 50.0), 3.0));
        assert!(close(percentile(&sorted, 90.0), 7.6));
        assert_eq!(percentile(&[2.5], 90.0), 2.5);
        assert!(percentile(&[], 50.0).is_nan());
    }

    #[test]
    fn epoch_columns_separate_proposed_goals_from_the_env_goals_they_replaced() {
        let mut diagnostics = GoalDiagnostics::default();
        let report = |proposed, reached_once, final_success| EpisodeReport {
            proposed,
            reached_once,
            final_success,
        };
        diagnostics.record(0.1, None, &report(false, true, true));
        diagnostics.record(0.3, Some(0.5), &report(true, true, false));
        diagnostics.record(0.2, Some(0.7), &report(true, false, false));
        diagnostics.record(0.4, None, &report(false, false, false));
        let metrics = diagnostics.take_metrics();
        let value = |name: &str| metrics.iter().find(|(n, _)| n == name).unwrap().1;
        let close = |name: &str, expected: f64| {
            assert!(
                (value(name) - expected).abs() < 1e-12,
                "{name}: {}",
                value(name)
            );
        };
        close("goals_distance_p50", 0.25);
        close("goals_replaced_distance_p50", 0.6);
        close("goals_replaced_distance_p10", 0.52);
        assert_eq!(value("goals_proposed_fraction"), 0.5);
        assert_eq!(value("goals_reached_once"), 0.5);
        assert_eq!(value("goals_reached_final"), 0.25);
        // Taking resets: an epoch without episodes has NaN everywhere, the same columns.
        let empty = diagnostics.take_metrics();
        assert_eq!(empty.len(), metrics.len());
        assert!(empty.iter().all(|(_, value)| value.is_nan()));
    }
}
