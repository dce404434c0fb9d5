//! Batch assembly: a HER sample from the replay buffer as the normalised rows an agent trains
//! on.

use super::TrainError;
use crate::agent::TransitionBatch;
use crate::config::ResolvedConfig;
use crate::policy::Policy;
use crate::replay::{EpisodeSource, TransitionSample};
use dynagoal_core::{BatchReward, EnvSpec};
use rand_chacha::ChaCha8Rng;

/// Training inputs assembled from a HER sample, reused across updates.
pub(super) struct TrainingBatch {
    sample: TransitionSample,
    inputs: Vec<f32>,
    next_inputs: Vec<f32>,
}

impl TrainingBatch {
    pub(super) fn new() -> Self {
        Self {
            sample: TransitionSample::default(),
            inputs: Vec::new(),
            next_inputs: Vec::new(),
        }
    }

    /// Samples from `source` and normalises `[observation, goal]` rows with the policy's stats.
    pub(super) fn sample(
        &mut self,
        source: &impl EpisodeSource,
        config: &ResolvedConfig,
        spec: &EnvSpec,
        reward: &dyn BatchReward,
        policy: &Policy,
        rng: &mut ChaCha8Rng,
    ) -> Result<TransitionBatch<'_>, TrainError> {
        let batch_size = config.config.agent.batch_size;
        source.sample_transitions(
            batch_size,
            config.config.replay.relabel,
            reward,
            rng,
            &mut self.sample,
        )?;
        let (observation_dim, goal_dim) = (spec.observation_dim, spec.goal_dim);
        let width = observation_dim + goal_dim;
        self.inputs.resize(batch_size * width, 0.0);
        self.next_inputs.resize(batch_size * width, 0.0);
        let normalize =
            |normalizer: &crate::normalizer::Normalizer, raw: &[f32], out: &mut [f32], column| {
                normalizer
                    .normalize_into_columns(raw, out, width, column)
                    .expect("widths match the spec");
            };
        normalize(
            &policy.observation_normalizer,
            &self.sample.observations,
            &mut self.inputs,
            0,
        );
        normalize(
            &policy.goal_normalizer,
            &self.sample.goals,
            &mut self.inputs,
            observation_dim,
        );
        normalize(
            &policy.observation_normalizer,
            &self.sample.next_observations,
            &mut self.next_inputs,
            0,
        );
        normalize(
            &policy.goal_normalizer,
            &self.sample.goals,
            &mut self.next_inputs,
            observation_dim,
        );
        Ok(TransitionBatch {
            inputs: &self.inputs,
            actions: &self.sample.actions,
            rewards: &self.sample.rewards,
            next_inputs: &self.next_inputs,
            bootstrap_mask: &self.sample.bootstrap_mask,
        })
    }
}
