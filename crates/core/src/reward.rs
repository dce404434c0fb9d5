//! Goal rewards as pure, batchable functions of (achieved_goal, desired_goal).
//!
//! Gymnasium-Robotics computes rewards and success with slightly different comparisons: the Fetch
//! tasks reward `-(d > threshold)` but report success for `d < threshold`, while the maze tasks use
//! `d <= threshold` for both. [`SuccessBoundary`] keeps that difference explicit so the port stays
//! exact at the boundary.
//!
//! Learners relabel goals through [`BatchReward`]: a batched function of goal pairs, never an
//! env. Every native env's reward is a [`GoalReward`], which is one; an env from outside Rust (a
//! Python GoalEnv) supplies its own batched function.

use serde::{Deserialize, Serialize};

/// How a distance between achieved and desired goal becomes a reward.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum RewardShape {
    /// `0` when `d <= threshold`, else `-1` (Fetch `reward_type="sparse"`).
    SparseNegative,
    /// `1` when `d <= threshold`, else `0` (maze `reward_type="sparse"`).
    SparseZeroOne,
    /// `-d` (Fetch `reward_type="dense"`).
    DenseNegativeDistance,
    /// `exp(-d)` (maze `reward_type="dense"`).
    DenseExpNegativeDistance,
}

impl RewardShape {
    pub const ALL: [RewardShape; 4] = [
        RewardShape::SparseNegative,
        RewardShape::SparseZeroOne,
        RewardShape::DenseNegativeDistance,
        RewardShape::DenseExpNegativeDistance,
    ];

    /// The name users give it (Python's `dynagoal.RewardForm(shape=...)`, the env spec dict).
    pub fn name(self) -> &'static str {
        match self {
            RewardShape::SparseNegative => "sparse_negative",
            RewardShape::SparseZeroOne => "sparse_zero_one",
            RewardShape::DenseNegativeDistance => "dense_negative_distance",
            RewardShape::DenseExpNegativeDistance => "dense_exp_negative_distance",
        }
    }

    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|shape| shape.name() == name)
    }

    /// Gymnasium-Robotics' success comparison for the tasks with this shape: Fetch's
    /// (negative rewards) is strict, the mazes' (0/1 and exp) is not.
    pub fn gymnasium_success_boundary(self) -> SuccessBoundary {
        match self {
            RewardShape::SparseNegative | RewardShape::DenseNegativeDistance => {
                SuccessBoundary::Exclusive
            }
            RewardShape::SparseZeroOne | RewardShape::DenseExpNegativeDistance => {
                SuccessBoundary::Inclusive
            }
        }
    }
}

/// Whether a goal exactly `threshold` away counts as reached for `is_success`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum SuccessBoundary {
    /// `d < threshold` (Fetch).
    Exclusive,
    /// `d <= threshold` (maze).
    Inclusive,
}

/// The pure reward and success function of a goal-conditioned task.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct GoalReward {
    pub shape: RewardShape,
    /// Distance (metres) under which a goal counts as reached.
    pub threshold: f64,
    pub success_boundary: SuccessBoundary,
}

impl GoalReward {
    /// Euclidean distance, summed in index order like `np.linalg.norm` on a short vector.
    #[inline]
    pub fn distance<T: Copy + Into<f64>>(achieved_goal: &[T], desired_goal: &[T]) -> f64 {
        debug_assert_eq!(achieved_goal.len(), desired_goal.len());
        achieved_goal
            .iter()
            .zip(desired_goal)
            .map(|(&a, &d)| {
                let diff = a.into() - d.into();
                diff * diff
            })
            .sum::<f64>()
            .sqrt()
    }

    #[inline]
    pub fn reward_from_distance(&self, distance: f64) -> f64 {
        let reached = distance <= self.threshold;
        match self.shape {
            RewardShape::SparseNegative => {
                if reached {
                    0.0
                } else {
                    -1.0
                }
            }
            RewardShape::SparseZeroOne => {
                if reached {
                    1.0
                } else {
                    0.0
                }
            }
            RewardShape::DenseNegativeDistance => -distance,
            RewardShape::DenseExpNegativeDistance => (-distance).exp(),
        }
    }

    #[inline]
    pub fn success_from_distance(&self, distance: f64) -> bool {
        match self.success_boundary {
            SuccessBoundary::Exclusive => distance < self.threshold,
            SuccessBoundary::Inclusive => distance <= self.threshold,
        }
    }

    #[inline]
    pub fn reward<T: Copy + Into<f64>>(&self, achieved_goal: &[T], desired_goal: &[T]) -> f64 {
        self.reward_from_distance(Self::distance(achieved_goal, desired_goal))
    }

    #[inline]
    pub fn is_success<T: Copy + Into<f64>>(&self, achieved_goal: &[T], desired_goal: &[T]) -> bool {
        self.success_from_distance(Self::distance(achieved_goal, desired_goal))
    }

    /// Rewards for a batch of goal pairs laid out row-major, `goal_dim` values a row.
    pub fn reward_batch<T: Copy + Into<f64>>(
        &self,
        achieved_goals: &[T],
        desired_goals: &[T],
        goal_dim: usize,
        rewards: &mut [f32],
    ) {
        assert_eq!(achieved_goals.len(), desired_goals.len());
        assert_eq!(achieved_goals.len(), rewards.len() * goal_dim);
        for ((achieved, desired), reward) in achieved_goals
            .chunks_exact(goal_dim)
            .zip(desired_goals.chunks_exact(goal_dim))
            .zip(rewards.iter_mut())
        {
            *reward = self.reward(achieved, desired) as f32;
        }
    }

    /// The smallest and largest reward one step can give; the learner clips TD targets with it.
    /// Dense negative distance has no finite lower bound, so its range is (-inf, 0].
    pub fn reward_range(&self) -> (f64, f64) {
        match self.shape {
            RewardShape::SparseNegative => (-1.0, 0.0),
            RewardShape::SparseZeroOne => (0.0, 1.0),
            RewardShape::DenseNegativeDistance => (f64::NEG_INFINITY, 0.0),
            RewardShape::DenseExpNegativeDistance => (0.0, 1.0),
        }
    }
}

/// Rewards of goal pairs, a batch at a time: what a learner relabels goals with. It must be a
/// pure function of the pairs (the same pairs give the same rewards, whenever and wherever it is
/// called), as Gymnasium-Robotics' `compute_reward` is; it may be called from any thread.
pub trait BatchReward: Send + Sync {
    /// Writes the rewards of `rewards.len()` goal pairs, laid out row-major, `goal_dim` values a
    /// row.
    fn rewards(
        &self,
        achieved_goals: &[f32],
        desired_goals: &[f32],
        goal_dim: usize,
        rewards: &mut [f32],
    ) -> Result<(), RewardError>;

    /// The smallest and largest reward one step can give (infinite where unknown); the learner
    /// clips TD targets with the finite ends.
    fn reward_range(&self) -> (f64, f64);
}

/// A batched reward function that failed (a Python `compute_reward` that raised or returned
/// the wrong shape): what went wrong, in words.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{0}")]
pub struct RewardError(pub String);

impl BatchReward for GoalReward {
    fn rewards(
        &self,
        achieved_goals: &[f32],
        desired_goals: &[f32],
        goal_dim: usize,
        rewards: &mut [f32],
    ) -> Result<(), RewardError> {
        self.reward_batch(achieved_goals, desired_goals, goal_dim, rewards);
        Ok(())
    }

    fn reward_range(&self) -> (f64, f64) {
        GoalReward::reward_range(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const FETCH: GoalReward = GoalReward {
        shape: RewardShape::SparseNegative,
        threshold: 0.05,
        success_boundary: SuccessBoundary::Exclusive,
    };

    #[test]
    fn fetch_sparse_reward_and_success_differ_only_at_the_boundary() {
        assert_eq!(FETCH.reward(&[0.0, 0.0, 0.0], &[0.04, 0.0, 0.0]), 0.0);
        assert!(FETCH.is_success(&[0.0, 0.0, 0.0], &[0.04, 0.0, 0.0]));
        assert_eq!(FETCH.reward(&[0.0, 0.0, 0.0], &[0.06, 0.0, 0.0]), -1.0);
        assert!(!FETCH.is_success(&[0.0, 0.0, 0.0], &[0.06, 0.0, 0.0]));
        assert_eq!(FETCH.reward_from_distance(0.05), 0.0);
        assert!(!FETCH.success_from_distance(0.05));
    }

    #[test]
    fn maze_rewards_are_zero_one_and_exp() {
        let sparse = GoalReward {
            shape: RewardShape::SparseZeroOne,
            threshold: 0.45,
            success_boundary: SuccessBoundary::Inclusive,
        };
        assert_eq!(sparse.reward_from_distance(0.45), 1.0);
        assert!(sparse.success_from_distance(0.45));
        assert_eq!(sparse.reward_from_distance(0.46), 0.0);
        let dense = GoalReward {
            shape: RewardShape::DenseExpNegativeDistance,
            ..sparse
        };
        assert!((dense.reward(&[0.0, 0.0], &[3.0, 4.0]) - (-5.0f64).exp()).abs() < 1e-15);
    }

    #[test]
    fn batch_matches_single() {
        let achieved = [0.0f32, 0.0, 0.0, 1.0, 1.0, 1.0];
        let desired = [0.01f32, 0.0, 0.0, 0.0, 0.0, 0.0];
        let mut rewards = [9.0f32; 2];
        FETCH.reward_batch(&achieved, &desired, 3, &mut rewards);
        assert_eq!(rewards, [0.0, -1.0]);
    }
}
