//! The agent seam: what the training loop needs from an off-policy backbone, and nothing more.
//!
//! An [`Agent`] owns its networks, optimisers and targets. The loop asks it for
//! - its actor ([`Agent::actor`]) and exploration rule ([`Agent::exploration`]): the deployable
//!   [`Policy`] copies the actor after every update phase and acts with it, deterministically
//!   for evaluation and exploring for training, on every rollout thread at once (so acting does
//!   not go through `&mut Agent`);
//! - one update from a sampled batch ([`Agent::update`]), returning named statistics (always
//!   [`Agent::statistic_names`], in that order), which the loop averages per epoch into
//!   `metrics.csv` columns; sinks know no algorithm;
//! - the per-cycle hook ([`Agent::end_cycle`]: DDPG's polyak step; SAC and TQC average their
//!   targets after every gradient step, as stable-baselines3 does, and do nothing here);
//! - the batched, read-only critic view curricula use ([`GoalValues`]);
//! - its whole state as named tensors plus JSON ([`ComponentState`]), for checkpoints.
//!
//! This seam names no backbone: [`crate::registry::build_agent`] is the one place an algorithm
//! becomes an agent, and backbones' errors reach the loop boxed in [`AgentError`].

use crate::nn::{Kernel, Mlp, MlpWorkspace};
pub use crate::policy::ActorView;
use crate::policy::{ActorHead, Exploration, Policy};
use crate::state::{ComponentState, StateError};
use rand_chacha::ChaCha8Rng;

/// One training batch: row `i` of every field is one transition. All inputs are already
/// normalised `[observation, goal]` rows (see [`crate::normalizer`]).
#[derive(Debug, Clone, Copy)]
pub struct TransitionBatch<'a> {
    /// `batch x input_dim`: normalised `[observation, goal]` before the step.
    pub inputs: &'a [f32],
    /// `batch x action_dim`: the actions taken, in `[-max_action, max_action]`.
    pub actions: &'a [f32],
    /// `batch`: rewards.
    pub rewards: &'a [f32],
    /// `batch x input_dim`: normalised `[next observation, goal]`.
    pub next_inputs: &'a [f32],
    /// `batch`: 1.0 to bootstrap from the next state, 0.0 only for true terminal transitions
    /// (never for time-outs).
    pub bootstrap_mask: &'a [f32],
}

/// Named values of one update, in [`Agent::statistic_names`] order.
pub type Statistics = Vec<(&'static str, f32)>;

/// Errors of any agent: its backbone's own (boxed, so this seam names no backbone), a batch
/// that does not fit, or a checkpoint part that does not fit.
#[derive(Debug, Clone, thiserror::Error)]
pub enum AgentError {
    #[error(transparent)]
    Backbone(std::sync::Arc<dyn std::error::Error + Send + Sync>),
    /// A checkpoint's agent part does not fit this agent.
    #[error("agent state: {0}")]
    State(#[from] StateError),
}

impl AgentError {
    /// `error`, from the backbone that raised it.
    pub fn backbone(error: impl std::error::Error + Send + Sync + 'static) -> Self {
        Self::Backbone(std::sync::Arc::new(error))
    }

    /// The backbone's error, if it is an `E`.
    pub fn downcast_ref<E: std::error::Error + 'static>(&self) -> Option<&E> {
        match self {
            Self::Backbone(error) => error.downcast_ref(),
            Self::State(_) => None,
        }
    }
}

/// A [`TransitionBatch`] whose fields do not have the same number of rows.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BatchError {
    #[error("update on an empty batch")]
    Empty,
    /// A row-major buffer that is not a whole number of rows.
    #[error("{what} has {length} values, not a whole number of rows of {width}")]
    Rows {
        what: &'static str,
        length: usize,
        width: usize,
    },
    /// A buffer whose length does not fit the others.
    #[error("{what} has {actual} values, expected {expected}")]
    Length {
        what: &'static str,
        expected: usize,
        actual: usize,
    },
}

impl TransitionBatch<'_> {
    /// The number of transitions, after checking that every field holds that many rows
    /// (`input_dim` wide for the inputs, `action_dim` for the actions, one value otherwise).
    pub fn rows(&self, input_dim: usize, action_dim: usize) -> Result<usize, BatchError> {
        if !self.inputs.len().is_multiple_of(input_dim) {
            return Err(BatchError::Rows {
                what: "batch.inputs",
                length: self.inputs.len(),
                width: input_dim,
            });
        }
        let size = self.inputs.len() / input_dim;
        if size == 0 {
            return Err(BatchError::Empty);
        }
        for (what, expected, actual) in [
            ("batch.actions", size * action_dim, self.actions.len()),
            ("batch.rewards", size, self.rewards.len()),
            (
                "batch.next_inputs",
                size * input_dim,
                self.next_inputs.len(),
            ),
            ("batch.bootstrap_mask", size, self.bootstrap_mask.len()),
        ] {
            if expected != actual {
                return Err(BatchError::Length {
                    what,
                    expected,
                    actual,
                });
            }
        }
        Ok(size)
    }
}

/// An off-policy goal-conditioned learner; see the module docs.
pub trait Agent: Send {
    /// The online actor, which [`Policy::new`] and [`Policy::sync_actor`] copy.
    fn actor(&self) -> ActorView<'_>;

    /// How training episodes explore around (or sample from) the actor.
    fn exploration(&self) -> Exploration;

    /// One gradient update on `batch`. `rng` is the loop's replay stream (checkpointed), for
    /// agents that sample actions in their losses. On a non-finite loss or gradient, an error.
    fn update(
        &mut self,
        batch: &TransitionBatch<'_>,
        rng: &mut ChaCha8Rng,
    ) -> Result<Statistics, AgentError>;

    /// The names [`Agent::update`] reports, in order: the agent's `metrics.csv` columns.
    fn statistic_names(&self) -> &'static [&'static str];

    /// Called once per cycle, after its updates.
    fn end_cycle(&mut self);

    /// `Q(s, g, deterministic action)` for curricula, on raw observations normalised by `policy`.
    fn goal_values<'a>(&'a self, policy: &'a Policy) -> GoalValues<'a>;

    /// Runs every network's products on `kernel`.
    fn set_kernel(&mut self, kernel: Kernel) -> Result<(), AgentError>;

    /// Everything needed to continue training exactly.
    fn save_state(&self) -> ComponentState;

    /// Restores [`Agent::save_state`]; every length is checked before anything changes.
    fn load_state(&mut self, state: &ComponentState) -> Result<(), AgentError>;
}

/// Writes critic input rows `[inputs_i, actions_i / action_scale]` into `destination`
/// (`batch x (input_dim + action_dim)`, batch from `inputs`).
pub(crate) fn write_critic_input(
    destination: &mut [f32],
    inputs: &[f32],
    actions: &[f32],
    (input_dim, action_dim): (usize, usize),
    action_scale: f32,
) {
    debug_assert_eq!(
        destination.len() / (input_dim + action_dim),
        inputs.len() / input_dim
    );
    for ((row, input), action) in destination
        .chunks_exact_mut(input_dim + action_dim)
        .zip(inputs.chunks_exact(input_dim))
        .zip(actions.chunks_exact(action_dim))
    {
        let (input_part, action_part) = row.split_at_mut(input_dim);
        input_part.copy_from_slice(input);
        for (out, &a) in action_part.iter_mut().zip(action) {
            *out = a / action_scale;
        }
    }
}

/// The agent's value of pursuing a goal, `Q(s, g, a*(s, g))` with the online actor's
/// deterministic action `a*` and the online critics (the mean over critics and their outputs:
/// DDPG's one critic, SAC's twins, TQC's quantiles), for curricula (MEGA's reachability cutoff).
/// Read-only: it borrows the agent and the policy's normalisers, and every buffer it needs is
/// the caller's [`GoalValueScratch`].
#[derive(Clone, Copy)]
pub struct GoalValues<'a> {
    actor: &'a Mlp,
    head: ActorHead,
    critics: &'a [Mlp],
    policy: &'a Policy,
}

/// Buffers for [`GoalValues::evaluate`], grown to the largest batch seen.
#[derive(Debug, Clone, Default)]
pub struct GoalValueScratch {
    inputs: Vec<f32>,
    actions: Vec<f32>,
    actor: Option<MlpWorkspace>,
    critic: Option<MlpWorkspace>,
}

impl<'a> GoalValues<'a> {
    /// The view of `critics` (all of one shape) on `actor`'s deterministic action.
    pub fn new(actor: &'a Mlp, head: ActorHead, critics: &'a [Mlp], policy: &'a Policy) -> Self {
        assert!(!critics.is_empty(), "goal values need a critic");
        Self {
            actor,
            head,
            critics,
            policy,
        }
    }

    /// `q_out[i] = Q(s_i, g_i, a*(s_i, g_i))` for the rows of raw `observations`
    /// (`batch x observation_dim`), their `achieved_goals` (`batch x goal_dim`, read where the
    /// policy's input holds them) and `goals` (`batch x goal_dim`).
    ///
    /// # Panics
    /// If the widths do not match the policy's or the row counts differ.
    pub fn evaluate(
        &self,
        observations: &[f32],
        achieved_goals: &[f32],
        goals: &[f32],
        scratch: &mut GoalValueScratch,
        q_out: &mut Vec<f32>,
    ) {
        let policy = self.policy;
        let batch = observations.len() / policy.observation_dim();
        assert_eq!(
            goals.len(),
            batch * policy.goal_dim(),
            "one goal per observation"
        );
        let width = policy.input_dim();
        policy.write_input_rows(observations, achieved_goals, goals, &mut scratch.inputs);
        let actor_workspace = scratch
            .actor
            .get_or_insert_with(|| self.actor.inference_workspace());
        let critic_workspace = scratch
            .critic
            .get_or_insert_with(|| self.critics[0].inference_workspace());
        // The critics take a / max_action, which is the head's squashed output.
        let output = self.actor.forward(&scratch.inputs, actor_workspace);
        let action_dim = self.head.action_dim(self.actor.output_dim());
        self.head
            .unit_actions_into(output, action_dim, &mut scratch.actions);
        let outputs = self.critics[0].output_dim();
        q_out.clear();
        for (index, critic) in self.critics.iter().enumerate() {
            write_critic_input(
                critic_workspace.input_mut(batch),
                &scratch.inputs,
                &scratch.actions,
                (width, action_dim),
                1.0,
            );
            let values = critic.forward_prepared(critic_workspace);
            if index == 0 && outputs == 1 {
                // DDPG's single value, copied as it is.
                q_out.extend_from_slice(values);
            } else {
                q_out.resize(batch, 0.0);
                for (q, row) in q_out.iter_mut().zip(values.chunks_exact(outputs)) {
                    *q += row.iter().sum::<f32>();
                }
            }
        }
        let count = self.critics.len() * outputs;
        if count > 1 {
            let scale = 1.0 / count as f32;
            q_out.iter_mut().for_each(|q| *q *= scale);
        }
    }
}
