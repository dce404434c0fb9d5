//! One episode: the [`Episode`] builder rollout code fills, and the borrowed [`EpisodeView`]
//! every episode store hands to the sampler.

use super::{EpisodeDims, EpisodeField, ReplayError};
use dynagoal_core::{EnvSpec, GoalObservation};

/// An episode being collected, in the buffer's layout but in owned vectors.
///
/// Filled as `begin` with the first observation, then one `push_step` per environment step;
/// `begin` clears the previous contents and keeps the allocations, so one `Episode` serves a
/// whole run. Every value is checked (length, finite as `f32`) before anything is written, so a
/// rejected step leaves the episode as it was.
#[derive(Clone, Debug, PartialEq)]
pub struct Episode {
    dims: EpisodeDims,
    /// `len + 1` rows once begun.
    observations: Vec<f32>,
    /// `len + 1` rows once begun, aligned with `observations`.
    achieved_goals: Vec<f32>,
    /// `len` rows: the goal shown in the observation the action was chosen from.
    desired_goals: Vec<f32>,
    /// `len` rows.
    actions: Vec<f32>,
    /// The goal of the newest observation, which becomes the desired goal of the next step.
    next_desired_goal: Vec<f32>,
    /// Steps recorded.
    len: usize,
    begun: bool,
    terminated: bool,
}

impl Episode {
    pub fn new(dims: EpisodeDims) -> Self {
        Self::with_capacity(dims, 0)
    }

    /// An empty episode with room for `max_episode_steps` steps, so filling it never allocates.
    pub fn with_capacity(dims: EpisodeDims, max_episode_steps: usize) -> Self {
        Self {
            dims,
            observations: Vec::with_capacity((max_episode_steps + 1) * dims.observation_dim),
            achieved_goals: Vec::with_capacity((max_episode_steps + 1) * dims.goal_dim),
            desired_goals: Vec::with_capacity(max_episode_steps * dims.goal_dim),
            actions: Vec::with_capacity(max_episode_steps * dims.action_dim),
            next_desired_goal: Vec::with_capacity(dims.goal_dim),
            len: 0,
            begun: false,
            terminated: false,
        }
    }

    pub fn for_spec(spec: &EnvSpec) -> Self {
        Self::with_capacity(EpisodeDims::from_spec(spec), spec.max_episode_steps)
    }

    /// Empties the episode, keeping its allocations.
    pub fn clear(&mut self) {
        self.observations.clear();
        self.achieved_goals.clear();
        self.desired_goals.clear();
        self.actions.clear();
        self.next_desired_goal.clear();
        self.len = 0;
        self.begun = false;
        self.terminated = false;
    }

    /// Starts the episode from the observation `reset` returned (clearing any previous one).
    pub fn begin<T: Copy + Into<f64>>(
        &mut self,
        observation: &[T],
        achieved_goal: &[T],
        desired_goal: &[T],
    ) -> Result<(), ReplayError> {
        let dims = self.dims;
        check_row(EpisodeField::Observation, observation, dims.observation_dim)?;
        check_row(EpisodeField::AchievedGoal, achieved_goal, dims.goal_dim)?;
        check_row(EpisodeField::DesiredGoal, desired_goal, dims.goal_dim)?;
        self.clear();
        extend_f32(&mut self.observations, observation);
        extend_f32(&mut self.achieved_goals, achieved_goal);
        extend_f32(&mut self.next_desired_goal, desired_goal);
        self.begun = true;
        Ok(())
    }

    /// [`begin`](Self::begin) from an environment's goal-dict observation.
    pub fn begin_from(&mut self, first: &GoalObservation) -> Result<(), ReplayError> {
        self.begin(
            &first.observation,
            &first.achieved_goal,
            &first.desired_goal,
        )
    }

    /// Records one step: `action` was taken from the newest observation, and the environment
    /// answered with the `next_*` observation. The desired goal stored for this step is the one
    /// of the observation the action was chosen from (baselines stores `g` at `t`, not `t + 1`).
    ///
    /// `terminated` is the environment's true terminal flag; pass `false` for a time-limit
    /// ending (`truncated`), which must stay bootstrappable.
    pub fn push_step<T: Copy + Into<f64>>(
        &mut self,
        action: &[f32],
        next_observation: &[T],
        next_achieved_goal: &[T],
        next_desired_goal: &[T],
        terminated: bool,
    ) -> Result<(), ReplayError> {
        if !self.begun {
            return Err(ReplayError::NotBegun);
        }
        if self.terminated {
            return Err(ReplayError::AlreadyTerminated);
        }
        let dims = self.dims;
        check_row(EpisodeField::Action, action, dims.action_dim)?;
        check_row(
            EpisodeField::Observation,
            next_observation,
            dims.observation_dim,
        )?;
        check_row(
            EpisodeField::AchievedGoal,
            next_achieved_goal,
            dims.goal_dim,
        )?;
        check_row(EpisodeField::DesiredGoal, next_desired_goal, dims.goal_dim)?;
        self.desired_goals
            .extend_from_slice(&self.next_desired_goal);
        self.actions.extend_from_slice(action);
        extend_f32(&mut self.observations, next_observation);
        extend_f32(&mut self.achieved_goals, next_achieved_goal);
        self.next_desired_goal.clear();
        extend_f32(&mut self.next_desired_goal, next_desired_goal);
        self.len += 1;
        self.terminated = terminated;
        Ok(())
    }

    /// [`push_step`](Self::push_step) from an environment's goal-dict observation.
    pub fn push_step_from(
        &mut self,
        action: &[f32],
        next: &GoalObservation,
        terminated: bool,
    ) -> Result<(), ReplayError> {
        self.push_step(
            action,
            &next.observation,
            &next.achieved_goal,
            &next.desired_goal,
            terminated,
        )
    }

    pub fn dims(&self) -> EpisodeDims {
        self.dims
    }

    /// Steps recorded so far.
    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    pub fn terminated(&self) -> bool {
        self.terminated
    }

    /// Whether `begin` was called since the last `clear`.
    pub fn is_begun(&self) -> bool {
        self.begun
    }

    pub fn view(&self) -> EpisodeView<'_> {
        EpisodeView {
            dims: self.dims,
            len: self.len(),
            terminated: self.terminated,
            observations: &self.observations,
            achieved_goals: &self.achieved_goals,
            desired_goals: &self.desired_goals,
            actions: &self.actions,
        }
    }
}

/// A borrowed, read-only episode: `len` steps, `len + 1` observations and achieved goals.
///
/// Only the replay module builds views, so the slice lengths always match `len` and `dims`. A view of
/// an [`Episode`] that was never begun has no observations; the sources reject those before
/// sampling.
#[derive(Clone, Copy, Debug)]
pub struct EpisodeView<'a> {
    dims: EpisodeDims,
    len: usize,
    terminated: bool,
    observations: &'a [f32],
    achieved_goals: &'a [f32],
    desired_goals: &'a [f32],
    actions: &'a [f32],
}

impl<'a> EpisodeView<'a> {
    /// Slices a storage slot; the caller guarantees `len` rows (`len + 1` for the per-state
    /// arrays) exist from the given offsets.
    #[inline]
    pub(super) fn from_storage(
        dims: EpisodeDims,
        len: usize,
        terminated: bool,
        observations: &'a [f32],
        achieved_goals: &'a [f32],
        desired_goals: &'a [f32],
        actions: &'a [f32],
    ) -> Self {
        Self {
            dims,
            len,
            terminated,
            observations: &observations[..(len + 1) * dims.observation_dim],
            achieved_goals: &achieved_goals[..(len + 1) * dims.goal_dim],
            desired_goals: &desired_goals[..len * dims.goal_dim],
            actions: &actions[..len * dims.action_dim],
        }
    }

    #[inline]
    pub fn dims(&self) -> EpisodeDims {
        self.dims
    }

    /// Number of steps (transitions).
    #[inline]
    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Whether the last step was a true terminal (not a time limit).
    #[inline]
    pub fn terminated(&self) -> bool {
        self.terminated
    }

    /// `(len + 1) x observation_dim`, row-major.
    pub fn observations(&self) -> &'a [f32] {
        self.observations
    }

    /// `(len + 1) x goal_dim`, row-major; row `t` is the achieved goal of observation `t`.
    pub fn achieved_goals(&self) -> &'a [f32] {
        self.achieved_goals
    }

    /// `len x goal_dim`, row-major; row `t` is the goal the policy pursued at step `t`.
    pub fn desired_goals(&self) -> &'a [f32] {
        self.desired_goals
    }

    /// `len x action_dim`, row-major.
    pub fn actions(&self) -> &'a [f32] {
        self.actions
    }

    /// Observation `t`, for `t` in `0..=len`.
    #[inline]
    pub fn observation(&self, t: usize) -> &'a [f32] {
        row(self.observations, t, self.dims.observation_dim)
    }

    /// Achieved goal of observation `t`, for `t` in `0..=len`.
    #[inline]
    pub fn achieved_goal(&self, t: usize) -> &'a [f32] {
        row(self.achieved_goals, t, self.dims.goal_dim)
    }

    /// Desired goal at step `t`, for `t` in `0..len`.
    #[inline]
    pub fn desired_goal(&self, t: usize) -> &'a [f32] {
        row(self.desired_goals, t, self.dims.goal_dim)
    }

    /// Action of step `t`, for `t` in `0..len`.
    #[inline]
    pub fn action(&self, t: usize) -> &'a [f32] {
        row(self.actions, t, self.dims.action_dim)
    }
}

#[inline]
fn row(values: &[f32], index: usize, width: usize) -> &[f32] {
    &values[index * width..(index + 1) * width]
}

fn check_row<T: Copy + Into<f64>>(
    field: EpisodeField,
    values: &[T],
    expected: usize,
) -> Result<(), ReplayError> {
    if values.len() != expected {
        return Err(ReplayError::Length {
            field,
            expected,
            got: values.len(),
        });
    }
    // Checked after the narrowing to f32: an f64 above f32::MAX would be stored as infinity.
    for (index, &value) in values.iter().enumerate() {
        let value: f64 = value.into();
        if !(value as f32).is_finite() {
            return Err(ReplayError::NonFinite {
                field,
                index,
                value,
            });
        }
    }
    Ok(())
}

fn extend_f32<T: Copy + Into<f64>>(target: &mut Vec<f32>, values: &[T]) {
    target.extend(values.iter().map(|&value| value.into() as f32));
}
