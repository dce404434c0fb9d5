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
//! - its whole state as named tensors plus JSON ([`AgentState`]), for checkpoints.
//!
//! [`crate::registry::build_agent`] is the one place an [`Algorithm`] becomes an agent: adding a backbone is one
//! module implementing [`Agent`] and one [`Algorithm`] variant (with its arm there).

use crate::ddpg::DdpgError;
use crate::nn::{Kernel, Mlp, MlpWorkspace};
pub use crate::policy::ActorView;
use crate::policy::{ActorHead, Exploration, Policy};
use crate::sac::SacError;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// The off-policy backbones (`--algo`, `agent.algo`), named as rl-zoo names them.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Algorithm {
    /// DDPG + HER as in OpenAI baselines (the paper's backbone).
    #[default]
    Ddpg,
    /// Soft actor-critic (Haarnoja et al. 2018) with twin critics and a tuned temperature.
    Sac,
    /// Truncated quantile critics (Kuznetsov et al. 2020) on SAC's actor and temperature.
    Tqc,
}

impl Algorithm {
    pub const ALL: [Algorithm; 3] = [Algorithm::Ddpg, Algorithm::Sac, Algorithm::Tqc];

    pub fn name(self) -> &'static str {
        match self {
            Algorithm::Ddpg => "ddpg",
            Algorithm::Sac => "sac",
            Algorithm::Tqc => "tqc",
        }
    }
}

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

/// Errors of any agent.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AgentError {
    #[error(transparent)]
    Ddpg(#[from] DdpgError),
    #[error(transparent)]
    Sac(#[from] SacError),
    /// A checkpoint's agent part does not fit this agent.
    #[error("agent state: {0}")]
    State(String),
}

/// An agent's checkpoint part: named f32 tensors and a JSON value for the small rest (optimiser
/// step counts, the temperature). Tensor names are global in the checkpoint, so each agent
/// prefixes its own (`ddpg.`, `sac.`, `tqc.`).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct AgentState {
    pub meta: serde_json::Value,
    pub tensors: Vec<(String, Vec<f32>)>,
}

impl AgentState {
    /// The tensor called `name`; an error names it when it is missing.
    pub fn tensor(&self, name: &str) -> Result<&[f32], AgentError> {
        self.tensors
            .iter()
            .find(|(candidate, _)| candidate == name)
            .map(|(_, values)| values.as_slice())
            .ok_or_else(|| AgentError::State(format!("no tensor {name}")))
    }

    /// The JSON number at `key`, as u64.
    pub fn count(&self, key: &str) -> Result<u64, AgentError> {
        self.meta
            .get(key)
            .and_then(serde_json::Value::as_u64)
            .ok_or_else(|| AgentError::State(format!("no count {key}")))
    }

    /// The JSON number at `key`, as f32.
    pub fn number(&self, key: &str) -> Result<f32, AgentError> {
        self.meta
            .get(key)
            .and_then(serde_json::Value::as_f64)
            .map(|value| value as f32)
            .ok_or_else(|| AgentError::State(format!("no number {key}")))
    }
}

/// An off-policy goal-conditioned learner; see the module docs.
pub trait Agent: Send {
    fn algorithm(&self) -> Algorithm;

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
    fn save_state(&self) -> AgentState;

    /// Restores [`Agent::save_state`]; every length is checked before anything changes.
    fn load_state(&mut self, state: &AgentState) -> Result<(), AgentError>;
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
    /// (`batch x observation_dim`) and `goals` (`batch x goal_dim`).
    ///
    /// # Panics
    /// If the widths do not match the policy's or the row counts differ.
    pub fn evaluate(
        &self,
        observations: &[f32],
        goals: &[f32],
        scratch: &mut GoalValueScratch,
        q_out: &mut Vec<f32>,
    ) {
        let policy = self.policy;
        let (observation_dim, goal_dim) = (policy.observation_dim(), policy.goal_dim());
        let batch = observations.len() / observation_dim;
        assert_eq!(goals.len(), batch * goal_dim, "one goal per observation");
        let width = observation_dim + goal_dim;
        scratch.inputs.resize(batch * width, 0.0);
        policy
            .observation_normalizer
            .normalize_into_columns(observations, &mut scratch.inputs, width, 0)
            .expect("observation width matches the policy");
        policy
            .goal_normalizer
            .normalize_into_columns(goals, &mut scratch.inputs, width, observation_dim)
            .expect("goal width matches the policy");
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
