//! Batch assembly: a HER sample from the replay buffer as the normalised rows an agent trains
//! on.

use super::TrainError;
use crate::agent::TransitionBatch;
use crate::config::ResolvedConfig;
use crate::policy::Policy;
use crate::replay::{EpisodeSource, TransitionSample};
use dynagoal_core::BatchReward;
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

    /// Samples from `source` and writes the policy's normalised input rows (`agent.policy_input`).
    pub(super) fn sample(
        &mut self,
        source: &impl EpisodeSource,
        config: &ResolvedConfig,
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
        policy.write_input_rows(
            &self.sample.observations,
            &self.sample.achieved_goals,
            &self.sample.goals,
            &mut self.inputs,
        );
        policy.write_input_rows(
            &self.sample.next_observations,
            &self.sample.next_achieved_goals,
            &self.sample.goals,
            &mut self.next_inputs,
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
