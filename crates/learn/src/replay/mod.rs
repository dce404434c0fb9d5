//! Episode replay with Hindsight Experience Replay relabelling at sampling time.
//!
//! A port of OpenAI baselines' `her/replay_buffer.py` and `her/her_sampler.py` (Andrychowicz et
//! al. 2017, section 3.3 and the "future" strategy of section 4.5), with stable-baselines3's
//! habits from `her/her_replay_buffer.py`: whole episodes addressed by index, goals relabelled by
//! index arithmetic when a batch is drawn (relabelled copies are never stored), the strategy an
//! enum and batches with named fields.
//!
//! # Layout
//! [`ReplayBuffer`] is a ring of `capacity_transitions / max_episode_steps` episode slots over
//! flat, preallocated `f32` arrays. Slot `s` of a buffer with `T = max_episode_steps` holds
//! - `observations`: rows `s * (T + 1) ..`, `len + 1` of them used (the last is the observation
//!   after the last step),
//! - `achieved_goals`: rows `s * (T + 1) ..`, `len + 1` used, aligned with the observations,
//! - `desired_goals`: rows `s * T ..`, `len` used (the goal the policy saw when acting),
//! - `actions`: rows `s * T ..`, `len` used,
//!
//! plus the slot's `len` and whether its last step was a true terminal. Rows past `len` are stale
//! and never read. An [`Episode`] is the same layout for one episode in owned, growable vectors:
//! rollout code fills it step by step and hands it to [`ReplayBuffer::store`].
//!
//! # Invariants
//! - Only whole episodes of `1..=T` steps are stored; when the ring is full the oldest episode is
//!   overwritten as a whole, so no sample ever mixes two episodes.
//! - Episodes are addressed in insertion order: index 0 is the oldest one still stored. The ring
//!   position follows from the total number of episodes ever stored, so it is not kept twice.
//! - `terminated` means the environment ended the episode; a time-limit ending is not terminal,
//!   and such a last transition bootstraps like any other.
//! - Rewards are never read from storage: every sample recomputes its reward with the caller's
//!   pure, batched [`BatchReward`](dynagoal_core::BatchReward) (a native env's
//!   [`GoalReward`](dynagoal_core::GoalReward), or a Python env's `compute_reward`, one call per
//!   batch) from the next achieved goal and the (possibly relabelled) goal, as baselines does.
//!   The buffer never calls an environment.
//!
//! # Sampling
//! [`EpisodeSource`] is the read-only view the sampler needs. The buffer, a window of its most
//! recent episodes ([`ReplayBuffer::recent_episodes`]) and a plain `[Episode]` slice (freshly
//! collected episodes, which baselines passes through the HER sampler to update the observation
//! normaliser) all implement it, so they are sampled by the same code with the same draws.

mod buffer;
mod episode;
mod sample;
#[cfg(test)]
mod tests;

pub use buffer::{DEFAULT_CAPACITY_TRANSITIONS, EpisodeWindow, ReplayBuffer, ReplayBufferState};
pub use episode::{Episode, EpisodeView};
pub use sample::{EpisodeSource, StateSample, TransitionSample};

use dynagoal_core::EnvSpec;
use serde::{Deserialize, Serialize};

/// The row widths of every array an episode stores.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EpisodeDims {
    pub observation_dim: usize,
    pub goal_dim: usize,
    pub action_dim: usize,
}

impl EpisodeDims {
    pub fn from_spec(spec: &EnvSpec) -> Self {
        Self {
            observation_dim: spec.observation_dim,
            goal_dim: spec.goal_dim,
            action_dim: spec.action_dim,
        }
    }
}

/// Which goal a sampled transition is trained on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "strategy", rename_all = "snake_case", deny_unknown_fields)]
pub enum Relabel {
    /// Always the desired goal stored with the transition.
    None,
    /// HER "future": with probability `k / (k + 1)` the goal is replaced by an achieved goal of
    /// the same episode, uniformly chosen after the transition (baselines' `replay_k`).
    Future { k: u32 },
}

impl Default for Relabel {
    /// baselines' `replay_strategy = "future"`, `replay_k = 4`: 80% of samples relabelled.
    fn default() -> Self {
        Relabel::Future { k: 4 }
    }
}

impl Relabel {
    /// The probability that a sample's goal is relabelled (baselines' `future_p`).
    pub fn relabel_probability(self) -> f64 {
        match self {
            Relabel::None => 0.0,
            Relabel::Future { k } => 1.0 - 1.0 / (1.0 + f64::from(k)),
        }
    }
}

/// Which stored array a value belongs to, for error messages.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EpisodeField {
    Observation,
    AchievedGoal,
    DesiredGoal,
    Action,
}

impl std::fmt::Display for EpisodeField {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            EpisodeField::Observation => "observation",
            EpisodeField::AchievedGoal => "achieved_goal",
            EpisodeField::DesiredGoal => "desired_goal",
            EpisodeField::Action => "action",
        })
    }
}

/// Bad input to an episode, the buffer or the sampler; whatever was given is left unchanged.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ReplayError {
    #[error("{field} has {got} values, but this episode layout expects {expected}")]
    Length {
        field: EpisodeField,
        expected: usize,
        got: usize,
    },
    #[error("{field} value {index} is {value}, which is not a finite f32")]
    NonFinite {
        field: EpisodeField,
        index: usize,
        value: f64,
    },
    #[error("the episode has no first observation; call `begin` before `push_step`")]
    NotBegun,
    #[error("the episode already terminated; call `begin` to start the next one")]
    AlreadyTerminated,
    #[error("the episode has no steps; only episodes with at least one transition are stored")]
    EmptyEpisode,
    #[error("the episode has {len} steps, more than max_episode_steps = {max_episode_steps}")]
    EpisodeTooLong {
        len: usize,
        max_episode_steps: usize,
    },
    #[error("episode dims {got:?} differ from {expected:?}")]
    DimsMismatch {
        expected: EpisodeDims,
        got: EpisodeDims,
    },
    #[error("observation_dim, goal_dim and action_dim must be at least 1, got {0:?}")]
    ZeroDim(EpisodeDims),
    #[error("max_episode_steps must be at least 1")]
    ZeroEpisodeSteps,
    #[error(
        "a capacity of {capacity_transitions} transitions holds no episode of \
         {max_episode_steps} steps"
    )]
    CapacityTooSmall {
        capacity_transitions: usize,
        max_episode_steps: usize,
    },
    #[error("there are no episodes to sample from")]
    NoEpisodes,
    #[error("replay buffer state is inconsistent: {0}")]
    InconsistentState(String),
    #[error("the rewards of sampled goals: {0}")]
    Reward(#[from] dynagoal_core::RewardError),
}
