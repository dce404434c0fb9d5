//! The loop's counters: where a run is (epoch, cycle, steps) and the running means of a
//! half-finished epoch, exactly as a checkpoint stores them.

use crate::agent::Statistics;
use crate::curriculum::GoalDiagnostics;
use serde::{Deserialize, Serialize};

/// A running mean, kept as sum and count so it can be checkpointed exactly.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Mean {
    pub sum: f64,
    pub count: u64,
}

impl Mean {
    pub fn add(&mut self, value: f64) {
        self.sum += value;
        self.count += 1;
    }
    pub fn get(&self) -> f64 {
        if self.count == 0 {
            f64::NAN
        } else {
            self.sum / self.count as f64
        }
    }
}

/// Running means of an agent's named statistics, in the agent's order.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct StatisticMeans(Vec<(String, Mean)>);

impl StatisticMeans {
    /// Empty means for `names`.
    pub fn new(names: &[&str]) -> Self {
        Self(
            names
                .iter()
                .map(|name| (name.to_string(), Mean::default()))
                .collect(),
        )
    }

    /// Adds one update's values (the agent reports its names in [`Self::new`]'s order).
    pub fn add(&mut self, statistics: &Statistics) {
        debug_assert_eq!(statistics.len(), self.0.len());
        for ((name, mean), (reported, value)) in self.0.iter_mut().zip(statistics) {
            debug_assert_eq!(name, reported);
            mean.add(f64::from(*value));
        }
    }

    /// Each statistic's mean (NaN before its first value).
    pub fn get(&self) -> Vec<(String, f64)> {
        self.0
            .iter()
            .map(|(name, mean)| (name.clone(), mean.get()))
            .collect()
    }

    /// Whether these are the means of exactly `names`, in order.
    pub fn has_names(&self, names: &[&str]) -> bool {
        self.0.len() == names.len() && self.0.iter().zip(names).all(|((name, _), n)| name == n)
    }
}

/// Where the loop is, including the accumulators of a half-finished epoch.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Progress {
    /// The epoch and cycle to run next.
    pub epoch: usize,
    pub cycle: usize,
    pub env_steps: u64,
    pub episode_index: u64,
    /// Wall time spent before this checkpoint (cumulative over resumes).
    pub wall_time_s: f64,
    /// Wall time of the current epoch before this checkpoint.
    pub epoch_wall_time_s: f64,
    pub epoch_start_steps: u64,
    pub train_success: Mean,
    /// The agent's statistics of this epoch's updates.
    pub statistics: StatisticMeans,
    pub sim_warnings: u64,
    /// The last epoch's test success (`None` before the first evaluation or when undefined).
    pub test_success: Option<f64>,
    /// The epoch whose policy was saved last, if any.
    pub last_saved_epoch: Option<usize>,
    /// The half-finished epoch's goal diagnostics (absent in checkpoints from before them).
    #[serde(default)]
    pub goals: GoalDiagnostics,
}
