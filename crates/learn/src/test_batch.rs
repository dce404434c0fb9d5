//! One random transition batch for the agents' unit tests (DDPG, SAC, TQC), so each test module
//! states only the ranges its losses need.

use crate::agent::TransitionBatch;
use crate::policy::Policy;
use rand::Rng;
use std::ops::Range;

pub fn random_values(rng: &mut impl Rng, count: usize, range: Range<f32>) -> Vec<f32> {
    (0..count)
        .map(|_| rng.random_range(range.clone()))
        .collect()
}

/// A batch that owns its columns; `view` lends it to an agent's update.
pub struct OwnedBatch {
    pub inputs: Vec<f32>,
    pub actions: Vec<f32>,
    pub rewards: Vec<f32>,
    pub next_inputs: Vec<f32>,
    pub bootstrap_mask: Vec<f32>,
}

/// The shape and value ranges of a random batch; inputs are drawn from [-2, 2).
pub struct BatchShape {
    pub input_dim: usize,
    pub action_dim: usize,
    pub actions: Range<f32>,
    pub rewards: Range<f32>,
}

impl OwnedBatch {
    /// Draws inputs, actions, rewards, next inputs in that order; one transition in four is
    /// terminal (bootstrap mask 0).
    pub fn random(rng: &mut impl Rng, batch: usize, shape: &BatchShape) -> Self {
        Self {
            inputs: random_values(rng, batch * shape.input_dim, -2.0..2.0),
            actions: random_values(rng, batch * shape.action_dim, shape.actions.clone()),
            rewards: random_values(rng, batch, shape.rewards.clone()),
            next_inputs: random_values(rng, batch * shape.input_dim, -2.0..2.0),
            bootstrap_mask: (0..batch)
                .map(|i| if i % 4 == 1 { 0.0 } else { 1.0 })
                .collect(),
        }
    }

    pub fn view(&self) -> TransitionBatch<'_> {
        TransitionBatch {
            inputs: &self.inputs,
            actions: &self.actions,
            rewards: &self.rewards,
            next_inputs: &self.next_inputs,
            bootstrap_mask: &self.bootstrap_mask,
        }
    }
}

/// 1,500 updates on a one-step bandit (no state, terminal transitions) whose reward
/// -(a - 0.5)^2 peaks at the action 0.5: an agent that learns ends acting near 0.5.
pub fn train_on_bandit<R: Rng>(rng: &mut R, mut update: impl FnMut(&TransitionBatch<'_>, &mut R)) {
    let batch_size = 64;
    let inputs = vec![0.0; batch_size];
    let mask = vec![0.0; batch_size];
    for _ in 0..1500 {
        let actions = random_values(rng, batch_size, -1.0..1.0);
        let rewards: Vec<f32> = actions.iter().map(|a| -(a - 0.5).powi(2)).collect();
        let batch = TransitionBatch {
            inputs: &inputs,
            actions: &actions,
            rewards: &rewards,
            next_inputs: &inputs,
            bootstrap_mask: &mask,
        };
        update(&batch, rng);
    }
}

/// `batch` random observations and goals, `policy`'s normalisers fitted to them (so that raw and
/// normalised inputs differ), and their normalised `[observation, goal]` rows: the inputs of a
/// goal-value check. Returns `(observations, goals, inputs)`.
pub fn fitted_goal_inputs(
    policy: &mut Policy,
    rng: &mut impl Rng,
    batch: usize,
) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
    let (observation_dim, goal_dim) = (policy.observation_dim(), policy.goal_dim());
    let observations = random_values(rng, batch * observation_dim, -3.0..3.0);
    let goals = random_values(rng, batch * goal_dim, 0.5..2.0);
    for (normalizer, values) in [
        (&mut policy.observation_normalizer, &observations),
        (&mut policy.goal_normalizer, &goals),
    ] {
        normalizer.update(values).unwrap();
        normalizer.recompute_stats();
    }
    let width = observation_dim + goal_dim;
    let mut inputs = vec![0.0; batch * width];
    policy
        .observation_normalizer
        .normalize_into_columns(&observations, &mut inputs, width, 0)
        .unwrap();
    policy
        .goal_normalizer
        .normalize_into_columns(&goals, &mut inputs, width, observation_dim)
        .unwrap();
    (observations, goals, inputs)
}
