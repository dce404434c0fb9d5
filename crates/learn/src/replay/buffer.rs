//! The ring of episode slots (baselines' `her/replay_buffer.py`).

use super::{Episode, EpisodeDims, EpisodeSource, EpisodeView, ReplayError};
use dynagoal_core::EnvSpec;
use serde::{Deserialize, Serialize};

/// baselines' `buffer_size`: one million transitions.
pub const DEFAULT_CAPACITY_TRANSITIONS: usize = 1_000_000;

/// Whole episodes in a ring of fixed-size slots; see the [module docs](super) for the layout.
///
/// Serialises as its [`ReplayBufferState`]; deserialising checks the state's invariants.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(try_from = "ReplayBufferState")]
pub struct ReplayBuffer {
    state: ReplayBufferState,
    /// Sum of the stored episodes' lengths, kept so that it is O(1) to read.
    transition_count: usize,
    /// The slot of the oldest stored episode, `episodes_stored_total % slot_count` once full and
    /// 0 before; kept so that finding a slot needs no division.
    oldest_slot: usize,
}

/// Everything a buffer holds, as plain data for checkpoints.
///
/// The ring position is not stored: slot `episodes_stored_total % slot_count` is written next,
/// and once the ring is full it also holds the oldest episode.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReplayBufferState {
    pub dims: EpisodeDims,
    pub max_episode_steps: usize,
    pub slot_count: usize,
    /// `slot_count x (max_episode_steps + 1) x observation_dim`.
    pub observations: Vec<f32>,
    /// `slot_count x (max_episode_steps + 1) x goal_dim`.
    pub achieved_goals: Vec<f32>,
    /// `slot_count x max_episode_steps x goal_dim`.
    pub desired_goals: Vec<f32>,
    /// `slot_count x max_episode_steps x action_dim`.
    pub actions: Vec<f32>,
    /// `slot_count`: steps of the episode in each slot, 0 for a slot never written.
    pub lengths: Vec<usize>,
    /// `slot_count`: whether the slot's episode ended in a true terminal.
    pub terminated: Vec<bool>,
    pub episodes_stored_total: u64,
    pub env_steps_stored_total: u64,
}

impl ReplayBuffer {
    /// A buffer of `capacity_transitions / max_episode_steps` episode slots (baselines rounds
    /// down the same way), all memory allocated now.
    pub fn new(
        dims: EpisodeDims,
        max_episode_steps: usize,
        capacity_transitions: usize,
    ) -> Result<Self, ReplayError> {
        if dims.observation_dim == 0 || dims.goal_dim == 0 || dims.action_dim == 0 {
            return Err(ReplayError::ZeroDim(dims));
        }
        if max_episode_steps == 0 {
            return Err(ReplayError::ZeroEpisodeSteps);
        }
        let slot_count = capacity_transitions / max_episode_steps;
        if slot_count == 0 {
            return Err(ReplayError::CapacityTooSmall {
                capacity_transitions,
                max_episode_steps,
            });
        }
        let states = slot_count * (max_episode_steps + 1);
        let steps = slot_count * max_episode_steps;
        Ok(Self {
            state: ReplayBufferState {
                dims,
                max_episode_steps,
                slot_count,
                observations: vec![0.0; states * dims.observation_dim],
                achieved_goals: vec![0.0; states * dims.goal_dim],
                desired_goals: vec![0.0; steps * dims.goal_dim],
                actions: vec![0.0; steps * dims.action_dim],
                lengths: vec![0; slot_count],
                terminated: vec![false; slot_count],
                episodes_stored_total: 0,
                env_steps_stored_total: 0,
            },
            transition_count: 0,
            oldest_slot: 0,
        })
    }

    pub fn for_spec(spec: &EnvSpec, capacity_transitions: usize) -> Result<Self, ReplayError> {
        Self::new(
            EpisodeDims::from_spec(spec),
            spec.max_episode_steps,
            capacity_transitions,
        )
    }

    /// Copies `episode` into the next slot, overwriting the oldest episode once full.
    pub fn store(&mut self, episode: &Episode) -> Result<(), ReplayError> {
        let state = &mut self.state;
        let dims = state.dims;
        if episode.dims() != dims {
            return Err(ReplayError::DimsMismatch {
                expected: dims,
                got: episode.dims(),
            });
        }
        let len = episode.len();
        if len == 0 {
            return Err(ReplayError::EmptyEpisode);
        }
        if len > state.max_episode_steps {
            return Err(ReplayError::EpisodeTooLong {
                len,
                max_episode_steps: state.max_episode_steps,
            });
        }

        let slot = (state.episodes_stored_total % state.slot_count as u64) as usize;
        let view = episode.view();
        let state_row = slot * (state.max_episode_steps + 1);
        let step_row = slot * state.max_episode_steps;
        copy_rows(
            &mut state.observations,
            state_row,
            dims.observation_dim,
            view.observations(),
        );
        copy_rows(
            &mut state.achieved_goals,
            state_row,
            dims.goal_dim,
            view.achieved_goals(),
        );
        copy_rows(
            &mut state.desired_goals,
            step_row,
            dims.goal_dim,
            view.desired_goals(),
        );
        copy_rows(
            &mut state.actions,
            step_row,
            dims.action_dim,
            view.actions(),
        );

        self.transition_count = self.transition_count - state.lengths[slot] + len;
        state.lengths[slot] = len;
        state.terminated[slot] = episode.terminated();
        state.episodes_stored_total += 1;
        state.env_steps_stored_total += len as u64;
        self.oldest_slot = oldest_slot(state);
        Ok(())
    }

    pub fn dims(&self) -> EpisodeDims {
        self.state.dims
    }

    pub fn max_episode_steps(&self) -> usize {
        self.state.max_episode_steps
    }

    /// Episodes the ring holds when full.
    pub fn capacity_episodes(&self) -> usize {
        self.state.slot_count
    }

    /// Transitions the ring holds when full of full-length episodes.
    pub fn capacity_transitions(&self) -> usize {
        self.state.slot_count * self.state.max_episode_steps
    }

    pub fn is_empty(&self) -> bool {
        self.state.episodes_stored_total == 0
    }

    /// Whether the next `store` overwrites the oldest episode.
    pub fn is_full(&self) -> bool {
        self.state.episodes_stored_total >= self.state.slot_count as u64
    }

    /// Episodes ever stored, overwritten ones included.
    pub fn episodes_stored_total(&self) -> u64 {
        self.state.episodes_stored_total
    }

    /// Environment steps ever stored, overwritten ones included.
    pub fn env_steps_stored_total(&self) -> u64 {
        self.state.env_steps_stored_total
    }

    /// The newest episodes that hold the most recent `env_steps` stored steps, oldest first.
    ///
    /// An episode counts when any of its steps is among the most recent `env_steps`, so the
    /// window's oldest episode may start before the window does, and the window holds at least
    /// `min(env_steps, transition_count())` transitions. `env_steps = 0` gives an empty window.
    pub fn recent_episodes(&self, env_steps: usize) -> EpisodeWindow<'_> {
        let stored = self.episode_count();
        let mut count = 0;
        let mut steps = 0;
        while count < stored && steps < env_steps {
            steps += self.state.lengths[self.slot_of(stored - 1 - count)];
            count += 1;
        }
        EpisodeWindow {
            buffer: self,
            first: stored - count,
            count,
            transition_count: steps,
        }
    }

    pub fn state(&self) -> &ReplayBufferState {
        &self.state
    }

    pub fn into_state(self) -> ReplayBufferState {
        self.state
    }

    /// Rebuilds a buffer from a checkpointed state, checking every invariant the buffer relies
    /// on, so that a corrupt state is an error here rather than a panic while sampling.
    pub fn from_state(state: ReplayBufferState) -> Result<Self, ReplayError> {
        let inconsistent = |message: String| Err(ReplayError::InconsistentState(message));
        let dims = state.dims;
        if dims.observation_dim == 0 || dims.goal_dim == 0 || dims.action_dim == 0 {
            return Err(ReplayError::ZeroDim(dims));
        }
        if state.max_episode_steps == 0 {
            return Err(ReplayError::ZeroEpisodeSteps);
        }
        if state.slot_count == 0 {
            return inconsistent("slot_count is 0".into());
        }
        let states = state.slot_count * (state.max_episode_steps + 1);
        let steps = state.slot_count * state.max_episode_steps;
        for (name, got, expected) in [
            (
                "observations",
                state.observations.len(),
                states * dims.observation_dim,
            ),
            (
                "achieved_goals",
                state.achieved_goals.len(),
                states * dims.goal_dim,
            ),
            (
                "desired_goals",
                state.desired_goals.len(),
                steps * dims.goal_dim,
            ),
            ("actions", state.actions.len(), steps * dims.action_dim),
            ("lengths", state.lengths.len(), state.slot_count),
            ("terminated", state.terminated.len(), state.slot_count),
        ] {
            if got != expected {
                return inconsistent(format!("{name} has {got} values, expected {expected}"));
            }
        }
        let written_slots = state.episodes_stored_total.min(state.slot_count as u64) as usize;
        for (slot, &len) in state.lengths.iter().enumerate() {
            let valid = if slot < written_slots {
                (1..=state.max_episode_steps).contains(&len)
            } else {
                len == 0
            };
            if !valid {
                return inconsistent(format!(
                    "slot {slot} has length {len} with {} episodes stored",
                    state.episodes_stored_total
                ));
            }
        }
        let transition_count: usize = state.lengths.iter().sum();
        if (transition_count as u64) > state.env_steps_stored_total {
            return inconsistent(format!(
                "{transition_count} transitions stored but env_steps_stored_total is {}",
                state.env_steps_stored_total
            ));
        }
        let oldest_slot = oldest_slot(&state);
        Ok(Self {
            state,
            transition_count,
            oldest_slot,
        })
    }

    /// The slot of episode `index` in insertion order (0 is the oldest still stored).
    #[inline]
    fn slot_of(&self, index: usize) -> usize {
        debug_assert!(index < self.state.slot_count);
        let slot = self.oldest_slot + index;
        if slot >= self.state.slot_count {
            slot - self.state.slot_count
        } else {
            slot
        }
    }
}

fn oldest_slot(state: &ReplayBufferState) -> usize {
    if state.episodes_stored_total >= state.slot_count as u64 {
        (state.episodes_stored_total % state.slot_count as u64) as usize
    } else {
        0
    }
}

impl Serialize for ReplayBuffer {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        self.state.serialize(serializer)
    }
}

impl TryFrom<ReplayBufferState> for ReplayBuffer {
    type Error = ReplayError;

    fn try_from(state: ReplayBufferState) -> Result<Self, Self::Error> {
        Self::from_state(state)
    }
}

impl EpisodeSource for ReplayBuffer {
    #[inline]
    fn episode_count(&self) -> usize {
        self.state
            .episodes_stored_total
            .min(self.state.slot_count as u64) as usize
    }

    #[inline]
    fn episode(&self, index: usize) -> EpisodeView<'_> {
        assert!(
            index < self.episode_count(),
            "episode {index} of {}",
            self.episode_count()
        );
        let state = &self.state;
        let dims = state.dims;
        let slot = self.slot_of(index);
        let state_row = slot * (state.max_episode_steps + 1);
        let step_row = slot * state.max_episode_steps;
        EpisodeView::from_storage(
            dims,
            state.lengths[slot],
            state.terminated[slot],
            &state.observations[state_row * dims.observation_dim..],
            &state.achieved_goals[state_row * dims.goal_dim..],
            &state.desired_goals[step_row * dims.goal_dim..],
            &state.actions[step_row * dims.action_dim..],
        )
    }

    #[inline]
    fn episode_len(&self, index: usize) -> usize {
        assert!(
            index < self.episode_count(),
            "episode {index} of {}",
            self.episode_count()
        );
        self.state.lengths[self.slot_of(index)]
    }

    fn sampling_dims(&self) -> Result<EpisodeDims, ReplayError> {
        // Every stored episode has at least one step and the buffer's dims, by `store`.
        if self.is_empty() {
            Err(ReplayError::NoEpisodes)
        } else {
            Ok(self.state.dims)
        }
    }

    fn transition_count(&self) -> usize {
        self.transition_count
    }
}

/// The most recent episodes of a buffer, oldest first; see [`ReplayBuffer::recent_episodes`].
#[derive(Clone, Copy, Debug)]
pub struct EpisodeWindow<'a> {
    buffer: &'a ReplayBuffer,
    /// Insertion-order index of the window's oldest episode in the buffer.
    first: usize,
    count: usize,
    transition_count: usize,
}

impl EpisodeWindow<'_> {
    /// The buffer's insertion-order index of the window's episode `index`.
    pub fn buffer_index(&self, index: usize) -> usize {
        self.first + index
    }
}

impl EpisodeSource for EpisodeWindow<'_> {
    #[inline]
    fn episode_count(&self) -> usize {
        self.count
    }

    #[inline]
    fn episode(&self, index: usize) -> EpisodeView<'_> {
        assert!(
            index < self.count,
            "episode {index} of a window of {}",
            self.count
        );
        self.buffer.episode(self.first + index)
    }

    #[inline]
    fn episode_len(&self, index: usize) -> usize {
        assert!(
            index < self.count,
            "episode {index} of a window of {}",
            self.count
        );
        self.buffer.episode_len(self.first + index)
    }

    fn sampling_dims(&self) -> Result<EpisodeDims, ReplayError> {
        if self.count == 0 {
            Err(ReplayError::NoEpisodes)
        } else {
            Ok(self.buffer.dims())
        }
    }

    fn transition_count(&self) -> usize {
        self.transition_count
    }
}

/// Writes `values` (whole rows of `width`) starting at row `first_row` of `target`.
fn copy_rows(target: &mut [f32], first_row: usize, width: usize, values: &[f32]) {
    target[first_row * width..][..values.len()].copy_from_slice(values);
}
