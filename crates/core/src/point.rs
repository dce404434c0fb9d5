//! `PointReach-v0`: a tiny pure-Rust goal env for fast learning tests.
//!
//! A point in the square [-1, 1]^2 moves by at most `STEP_SCALE` per axis per step; the goal is a
//! uniform point of the square. Sparse -1/0 reward like Fetch, so the learner's Fetch code path is
//! the one being tested. Observation = position; achieved goal = position.

use crate::env::{
    EnvError, EnvSpec, EpisodeClock, GoalEnv, GoalObservation, ResetOptions, StepOutcome,
    validate_reset,
};
use crate::reward::{GoalReward, RewardShape, SuccessBoundary};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

pub const POINT_REACH_ID: &str = "PointReach-v0";
/// Largest move per axis per step.
pub const STEP_SCALE: f64 = 0.2;
pub const MAX_EPISODE_STEPS: usize = 20;
pub const DISTANCE_THRESHOLD: f64 = 0.15;
/// Half-width of the square the initial position is drawn from.
pub const INITIAL_RANGE: f64 = 0.1;
/// Sparse -1/0 within [`DISTANCE_THRESHOLD`], Fetch's form.
pub const REWARD: GoalReward = GoalReward {
    shape: RewardShape::SparseNegative,
    threshold: DISTANCE_THRESHOLD,
    success_boundary: SuccessBoundary::Exclusive,
};

pub struct PointReach {
    spec: EnvSpec,
    rng: ChaCha8Rng,
    position: [f64; 2],
    goal: [f64; 2],
    clock: EpisodeClock,
}

impl Default for PointReach {
    fn default() -> Self {
        Self::new()
    }
}

impl PointReach {
    pub fn new() -> Self {
        Self::with_max_episode_steps(MAX_EPISODE_STEPS)
    }

    /// The env with another time limit (Gymnasium's `max_episode_steps` keyword).
    pub fn with_max_episode_steps(max_episode_steps: usize) -> Self {
        Self {
            spec: EnvSpec {
                id: POINT_REACH_ID.to_string(),
                observation_dim: 2,
                goal_dim: 2,
                action_dim: 2,
                action_low: -1.0,
                action_high: 1.0,
                max_episode_steps,
                dt: 1.0,
                reward: Some(REWARD),
                can_terminate: false,
                can_terminate_without_success: false,
                effector_position: None,
            },
            rng: ChaCha8Rng::seed_from_u64(0),
            position: [0.0; 2],
            goal: [0.0; 2],
            clock: EpisodeClock::new(max_episode_steps),
        }
    }

    fn write(&self, out: &mut GoalObservation) {
        out.observation.clear();
        out.observation.extend_from_slice(&self.position);
        out.achieved_goal.clear();
        out.achieved_goal.extend_from_slice(&self.position);
        out.desired_goal.clear();
        out.desired_goal.extend_from_slice(&self.goal);
    }
}

impl GoalEnv for PointReach {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, options: &ResetOptions, out: &mut GoalObservation) -> Result<(), EnvError> {
        validate_reset(&self.spec, options)?;
        if let Some(seed) = options.seed {
            self.rng = ChaCha8Rng::seed_from_u64(seed);
        }
        self.position = match options.initial_xy {
            Some(xy) => xy,
            None => [
                self.rng.random_range(-INITIAL_RANGE..INITIAL_RANGE),
                self.rng.random_range(-INITIAL_RANGE..INITIAL_RANGE),
            ],
        };
        self.goal = match &options.goal {
            Some(goal) => [goal[0], goal[1]],
            None => [
                self.rng.random_range(-1.0..1.0),
                self.rng.random_range(-1.0..1.0),
            ],
        };
        self.clock.start();
        self.write(out);
        Ok(())
    }

    fn set_goal(&mut self, goal: &[f64], out: &mut GoalObservation) -> Result<(), EnvError> {
        self.clock.check_set_goal(&self.spec, goal)?;
        self.goal = [goal[0], goal[1]];
        self.write(out);
        Ok(())
    }

    fn step(&mut self, action: &[f32], out: &mut GoalObservation) -> Result<StepOutcome, EnvError> {
        self.clock.check_step(&self.spec, action)?;
        for (position, &a) in self.position.iter_mut().zip(action) {
            let a = f64::from(a.clamp(self.spec.action_low, self.spec.action_high));
            *position = (*position + a * STEP_SCALE).clamp(-1.0, 1.0);
        }
        let truncated = self.clock.tick();
        self.write(out);
        Ok(StepOutcome {
            reward: REWARD.reward(&self.position, &self.goal),
            terminated: false,
            truncated,
            is_success: REWARD.is_success(&self.position, &self.goal),
            warning: None,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rollout(seed: u64) -> Vec<f64> {
        let mut env = PointReach::new();
        let mut obs = GoalObservation::for_spec(env.spec());
        env.reset(
            &ResetOptions {
                seed: Some(seed),
                ..Default::default()
            },
            &mut obs,
        )
        .unwrap();
        let mut trace = obs.desired_goal.clone();
        for t in 0..MAX_EPISODE_STEPS {
            let outcome = env.step(&[0.5, -0.25 * (t % 3) as f32], &mut obs).unwrap();
            assert_eq!(
                outcome.reward,
                REWARD.reward(&obs.achieved_goal, &obs.desired_goal)
            );
            assert_eq!(outcome.truncated, t + 1 == MAX_EPISODE_STEPS);
            trace.extend_from_slice(&obs.observation);
        }
        trace
    }

    #[test]
    fn same_seed_same_rollout() {
        assert_eq!(rollout(3), rollout(3));
        assert_ne!(rollout(3), rollout(4));
    }

    #[test]
    fn bad_action_is_rejected_and_state_kept() {
        let mut env = PointReach::new();
        let mut obs = GoalObservation::for_spec(env.spec());
        env.reset(
            &ResetOptions {
                seed: Some(1),
                ..Default::default()
            },
            &mut obs,
        )
        .unwrap();
        let before = obs.clone();
        assert!(matches!(
            env.step(&[f32::NAN, 0.0], &mut obs),
            Err(EnvError::NonFiniteAction { index: 0, .. })
        ));
        assert!(matches!(
            env.step(&[0.0], &mut obs),
            Err(EnvError::ActionLength { .. })
        ));
        assert_eq!(obs, before);
        env.step(&[0.0, 0.0], &mut obs).unwrap();
        assert_eq!(obs.observation, before.observation);
    }
}
