//! Where a run's envs come from: the registry (an id and its kwargs), or a factory from outside
//! it (a Python GoalEnv's adapter), and the reward the learner relabels with for each.

use crate::RunError;
use dynagoal_core::{BatchReward, EnvError, EnvKwargs, GoalEnv, GoalReward, RewardError};
use dynagoal_envs::AssetDir;
use std::sync::{Arc, OnceLock};

/// Envs from outside the registry, built on demand: one to read the spec from, one per
/// rollout thread. The loop sees them only as `GoalEnv`s and their reward only as a
/// [`BatchReward`], so the learner never learns where they come from.
pub trait EnvFactory: Send + Sync {
    /// The id a run records (`config.toml`'s `env_id`, the policy's env); never a registered id.
    fn id(&self) -> &str;

    /// A fresh env.
    fn make(&self) -> Result<Box<dyn GoalEnv>, EnvError>;

    /// What relabelling computes rewards with: a pure, batched function of goal pairs (never
    /// the env object), e.g. a Python env's `compute_reward`, or a declared form checked
    /// against it ([`CheckedReward`]).
    fn reward(&self) -> Arc<dyn BatchReward>;
}

/// The envs a run trains on.
#[derive(Clone)]
pub enum EnvSource {
    /// A registered id, built by `dynagoal_envs::make_with` from the run's `[env]` kwargs.
    Registered { id: String },
    /// Envs from outside the registry.
    External(Arc<dyn EnvFactory>),
}

impl EnvSource {
    pub fn id(&self) -> &str {
        match self {
            EnvSource::Registered { id } => id,
            EnvSource::External(factory) => factory.id(),
        }
    }

    /// A fresh env; a registered one with `kwargs`.
    pub(crate) fn make(
        &self,
        kwargs: &EnvKwargs,
        assets: &AssetDir,
    ) -> Result<Box<dyn GoalEnv>, RunError> {
        match self {
            EnvSource::Registered { id } => Ok(dynagoal_envs::make_with(id, kwargs, assets)?),
            EnvSource::External(factory) => Ok(factory.make()?),
        }
    }

    /// The reward to relabel with, for envs like `probe`.
    pub(crate) fn reward(&self, probe: &dyn GoalEnv) -> Result<Arc<dyn BatchReward>, RunError> {
        match self {
            EnvSource::Registered { .. } => match probe.spec().reward {
                Some(reward) => Ok(Arc::new(reward)),
                None => Err(RunError::Env(EnvError::External {
                    env_id: probe.spec().id.clone(),
                    message: "a registered env without a pure reward".into(),
                })),
            },
            EnvSource::External(factory) => Ok(factory.reward()),
        }
    }
}

/// A reward form a user declared for an env from outside Rust, checked once against the env's
/// own batched reward: the first batch is computed both ways and must agree (the declared form
/// is then computed in Rust, the env's function never called again). A wrong declaration would
/// otherwise train on rewards the env never gives.
pub struct CheckedReward {
    declared: GoalReward,
    reference: Arc<dyn BatchReward>,
    checked: OnceLock<Result<(), RewardError>>,
}

impl CheckedReward {
    pub fn new(declared: GoalReward, reference: Arc<dyn BatchReward>) -> Self {
        Self {
            declared,
            reference,
            checked: OnceLock::new(),
        }
    }

    fn check(
        &self,
        achieved_goals: &[f32],
        desired_goals: &[f32],
        goal_dim: usize,
        declared: &[f32],
    ) -> Result<(), RewardError> {
        let mut reference = vec![0.0; declared.len()];
        self.reference
            .rewards(achieved_goals, desired_goals, goal_dim, &mut reference)?;
        // Both sides see the same f32 goals; a distance summed in another order may differ in
        // the last bits, which a dense reward shows.
        let agree = |a: f32, b: f32| (a - b).abs() <= 1e-5 * a.abs().max(b.abs()).max(1.0);
        match declared
            .iter()
            .zip(&reference)
            .position(|(&a, &b)| !agree(a, b))
        {
            None => Ok(()),
            Some(row) => {
                let goals = |values: &[f32]| values[row * goal_dim..][..goal_dim].to_vec();
                Err(RewardError(format!(
                    "the declared reward ({:?}, threshold {}) disagrees with the env's \
                     compute_reward on the first batch: for achieved goal {:?} and desired goal \
                     {:?} it gives {} and compute_reward {} ({} of {} pairs differ); declare the \
                     form the env computes, or none",
                    self.declared.shape,
                    self.declared.threshold,
                    goals(achieved_goals),
                    goals(desired_goals),
                    declared[row],
                    reference[row],
                    declared
                        .iter()
                        .zip(&reference)
                        .filter(|(a, b)| !agree(**a, **b))
                        .count(),
                    declared.len(),
                )))
            }
        }
    }
}

impl BatchReward for CheckedReward {
    fn rewards(
        &self,
        achieved_goals: &[f32],
        desired_goals: &[f32],
        goal_dim: usize,
        rewards: &mut [f32],
    ) -> Result<(), RewardError> {
        self.declared
            .reward_batch(achieved_goals, desired_goals, goal_dim, rewards);
        self.checked
            .get_or_init(|| self.check(achieved_goals, desired_goals, goal_dim, rewards))
            .clone()
    }

    fn reward_range(&self) -> (f64, f64) {
        self.declared.reward_range()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use dynagoal_core::{RewardShape, SuccessBoundary};

    const FETCH: GoalReward = GoalReward {
        shape: RewardShape::SparseNegative,
        threshold: 0.05,
        success_boundary: SuccessBoundary::Exclusive,
    };

    /// A reference that counts its calls.
    struct Counting(GoalReward, std::sync::atomic::AtomicUsize);

    impl BatchReward for Counting {
        fn rewards(
            &self,
            achieved_goals: &[f32],
            desired_goals: &[f32],
            goal_dim: usize,
            rewards: &mut [f32],
        ) -> Result<(), RewardError> {
            self.1.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            self.0
                .reward_batch(achieved_goals, desired_goals, goal_dim, rewards);
            Ok(())
        }

        fn reward_range(&self) -> (f64, f64) {
            (f64::NEG_INFINITY, f64::INFINITY)
        }
    }

    #[test]
    fn a_declared_reward_is_checked_on_the_first_batch_only() {
        let achieved = [0.0f32, 0.0, 0.0, 1.0, 1.0, 1.0];
        let desired = [0.01f32, 0.0, 0.0, 0.0, 0.0, 0.0];
        let mut rewards = [9.0f32; 2];
        let reference = Arc::new(Counting(FETCH, Default::default()));
        let checked = CheckedReward::new(FETCH, reference.clone());
        for _ in 0..3 {
            checked
                .rewards(&achieved, &desired, 3, &mut rewards)
                .unwrap();
            assert_eq!(rewards, [0.0, -1.0]);
        }
        assert_eq!(reference.1.load(std::sync::atomic::Ordering::Relaxed), 1);
        assert_eq!(checked.reward_range(), (-1.0, 0.0));

        // The env computes 0/1 rewards (a maze's form) but -1/0 was declared: every batch fails.
        let maze = GoalReward {
            shape: RewardShape::SparseZeroOne,
            ..FETCH
        };
        let wrong = CheckedReward::new(FETCH, Arc::new(Counting(maze, Default::default())));
        for _ in 0..2 {
            let error = wrong
                .rewards(&achieved, &desired, 3, &mut rewards)
                .unwrap_err()
                .to_string();
            assert!(
                error.contains("disagrees with the env's compute_reward")
                    && error.contains("2 of 2 pairs"),
                "{error}"
            );
        }
    }
}
