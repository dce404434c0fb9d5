//! The goal-environment seam, after Gymnasium's `GoalEnv`.

use crate::reward::GoalReward;
use serde::{Deserialize, Serialize};

/// What a learner needs to know about an environment, fixed at construction.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EnvSpec {
    /// Gymnasium id, e.g. `FetchPush-v4`.
    pub id: String,
    pub observation_dim: usize,
    pub goal_dim: usize,
    pub action_dim: usize,
    /// Actions are clipped into `[action_low, action_high]` per dimension before use.
    pub action_low: f32,
    pub action_high: f32,
    /// Steps after which an episode is truncated (Gymnasium's `TimeLimit`).
    pub max_episode_steps: usize,
    /// Simulated seconds per step.
    pub dt: f64,
    /// The pure reward and success function the env's steps follow: every native env's, and
    /// the form a user declared for an env from outside Rust (a Python GoalEnv); `None` for
    /// such an env whose form is not declared, which relabels with its own batched
    /// `compute_reward` (a [`BatchReward`](crate::BatchReward)) and reports success itself.
    pub reward: Option<GoalReward>,
    /// Whether the task can end an episode early at its goal (`terminated`); the Fetch tasks
    /// never do.
    pub can_terminate: bool,
    /// Whether the env may also end an episode away from the goal, from its state alone (the
    /// Ant's `terminate_when_flipped`, dynagoal's extension). Such a `terminated` cannot be
    /// computed from goals, so [`EnvSpec::terminates`] never reports it.
    #[serde(default)]
    pub can_terminate_without_success: bool,
    /// Observation indices holding the end effector's position (Fetch: `grip_pos`), for plots.
    pub effector_position: Option<std::ops::Range<usize>>,
}

impl EnvSpec {
    /// Whether a step that ends with these goals terminates the episode: the task can terminate
    /// and the goal is reached (Gymnasium-Robotics' `compute_terminated`). Every env's `step`
    /// reports exactly this (the conformance kit checks it), so callers that only hold goals,
    /// such as a batched `compute_terminated`, agree with the env.
    pub fn terminates<T: Copy + Into<f64>>(&self, achieved_goal: &[T], desired_goal: &[T]) -> bool {
        self.can_terminate
            && self
                .reward
                .is_some_and(|reward| reward.is_success(achieved_goal, desired_goal))
    }
}

/// One observation in Gymnasium's goal-dict layout, as flat f64 vectors.
///
/// Environments write into a caller-owned value so that a step allocates nothing.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct GoalObservation {
    pub observation: Vec<f64>,
    pub achieved_goal: Vec<f64>,
    pub desired_goal: Vec<f64>,
}

impl GoalObservation {
    /// A zeroed observation sized for `spec`.
    pub fn for_spec(spec: &EnvSpec) -> Self {
        Self {
            observation: vec![0.0; spec.observation_dim],
            achieved_goal: vec![0.0; spec.goal_dim],
            desired_goal: vec![0.0; spec.goal_dim],
        }
    }
}

/// The result of one step, apart from the observation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepOutcome {
    pub reward: f64,
    pub terminated: bool,
    /// The time limit was hit with this step.
    pub truncated: bool,
    pub is_success: bool,
    /// Set when the simulator reported a problem during the step (the state may be unusable).
    pub warning: Option<SimWarning>,
}

/// A numerical problem the simulator reported and recovered from (MuJoCo's `mjWARN_*`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum SimWarning {
    /// NaN, inf or huge value in qpos, qvel or qacc; MuJoCo reset the state.
    Unstable,
    /// Too many contacts or constraints for the preallocated arena.
    ArenaFull,
    /// Any other MuJoCo warning.
    Other,
}

/// How to start an episode. `None` fields are sampled by the environment.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ResetOptions {
    /// Reseeds the environment's generator, like `env.reset(seed=...)`; `None` continues it.
    pub seed: Option<u64>,
    /// The goal to pursue instead of a sampled one (the curriculum's seam).
    pub goal: Option<Vec<f64>>,
    /// The task's free initial position instead of a sampled one: the object's xy for Fetch
    /// tasks with an object, the robot's xy (Ant torso, PointMaze ball) in mazes.
    pub initial_xy: Option<[f64; 2]>,
}

impl ResetOptions {
    /// Reseed and sample everything else, like `env.reset(seed=seed)`.
    pub fn seeded(seed: u64) -> Self {
        Self {
            seed: Some(seed),
            ..Default::default()
        }
    }
}

/// Errors an environment reports for bad input; the environment is left as it was.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum EnvError {
    #[error("action has {got} values, but {env_id} expects {expected}")]
    ActionLength {
        env_id: String,
        expected: usize,
        got: usize,
    },
    #[error(
        "action value {index} is {value}, which is not finite; actions must be finite numbers in [-1, 1]"
    )]
    NonFiniteAction { index: usize, value: f32 },
    #[error("goal has {got} values, but {env_id} goals have {expected}")]
    GoalLength {
        env_id: String,
        expected: usize,
        got: usize,
    },
    #[error("goal value {index} is {value}, which is not finite")]
    NonFiniteGoal { index: usize, value: f64 },
    #[error("{env_id} has no free initial position to set (it has no object)")]
    NoInitialPosition { env_id: String },
    #[error("initial position {value:?} is not finite")]
    NonFiniteInitialPosition { value: [f64; 2] },
    #[error("{0}: call reset before step")]
    NotReset(String),
    /// An env from outside Rust failed (a Python GoalEnv's `reset` or `step` raised, or returned
    /// something that is not a goal observation).
    #[error("{env_id}: {message}")]
    External { env_id: String, message: String },
}

/// A goal-conditioned environment with Gymnasium's semantics.
///
/// `step` after the time limit keeps simulating (it is the caller's job to reset), but reports
/// `truncated` from the limit step on.
pub trait GoalEnv: Send {
    fn spec(&self) -> &EnvSpec;

    /// Starts an episode and writes its first observation into `observation`.
    fn reset(
        &mut self,
        options: &ResetOptions,
        observation: &mut GoalObservation,
    ) -> Result<(), EnvError>;

    /// Replaces the current episode's desired goal (a curriculum choosing a goal from the
    /// episode's first state) and rewrites `observation` to show it. State is otherwise untouched.
    fn set_goal(&mut self, goal: &[f64], observation: &mut GoalObservation)
    -> Result<(), EnvError>;

    /// Applies `action`, advances one step and writes the next observation into `observation`.
    fn step(
        &mut self,
        action: &[f32],
        observation: &mut GoalObservation,
    ) -> Result<StepOutcome, EnvError>;
}

/// Checks an action's length and finiteness, the shared first line of every `step`.
pub fn validate_action(spec: &EnvSpec, action: &[f32]) -> Result<(), EnvError> {
    if action.len() != spec.action_dim {
        return Err(EnvError::ActionLength {
            env_id: spec.id.clone(),
            expected: spec.action_dim,
            got: action.len(),
        });
    }
    if let Some((index, &value)) = action.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(EnvError::NonFiniteAction { index, value });
    }
    Ok(())
}

/// Checks a reset's explicit goal and initial position, the shared first lines of every `reset`.
/// Whether an env has an initial position to set at all is the env's own check.
pub fn validate_reset(spec: &EnvSpec, options: &ResetOptions) -> Result<(), EnvError> {
    if let Some(goal) = &options.goal {
        validate_goal(spec, goal)?;
    }
    if let Some(xy) = options.initial_xy
        && !(xy[0].is_finite() && xy[1].is_finite())
    {
        return Err(EnvError::NonFiniteInitialPosition { value: xy });
    }
    Ok(())
}

/// Checks an explicit goal's length and finiteness.
pub fn validate_goal(spec: &EnvSpec, goal: &[f64]) -> Result<(), EnvError> {
    if goal.len() != spec.goal_dim {
        return Err(EnvError::GoalLength {
            env_id: spec.id.clone(),
            expected: spec.goal_dim,
            got: goal.len(),
        });
    }
    if let Some((index, &value)) = goal.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(EnvError::NonFiniteGoal { index, value });
    }
    Ok(())
}

/// The episode bookkeeping every env shares: whether an episode was started, how many steps it
/// has run, and Gymnasium's `TimeLimit` truncation. Envs call [`EpisodeClock::check_step`] and
/// [`EpisodeClock::check_set_goal`] first (so rejected input changes nothing), then
/// [`EpisodeClock::tick`] once per accepted step.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct EpisodeClock {
    max_episode_steps: usize,
    elapsed_steps: usize,
    started: bool,
}

impl EpisodeClock {
    pub fn new(max_episode_steps: usize) -> Self {
        Self {
            max_episode_steps,
            elapsed_steps: 0,
            started: false,
        }
    }

    /// A reset starts a new episode at step 0.
    pub fn start(&mut self) {
        self.elapsed_steps = 0;
        self.started = true;
    }

    /// The checks before a step: the action's length and finiteness, then that an episode runs.
    pub fn check_step(&self, spec: &EnvSpec, action: &[f32]) -> Result<(), EnvError> {
        validate_action(spec, action)?;
        self.check_started(spec)
    }

    /// The checks before `set_goal`: the goal's length and finiteness, then that an episode runs.
    pub fn check_set_goal(&self, spec: &EnvSpec, goal: &[f64]) -> Result<(), EnvError> {
        validate_goal(spec, goal)?;
        self.check_started(spec)
    }

    fn check_started(&self, spec: &EnvSpec) -> Result<(), EnvError> {
        if self.started {
            Ok(())
        } else {
            Err(EnvError::NotReset(spec.id.clone()))
        }
    }

    /// Counts one step; `true` (truncated) from the time-limit step on.
    pub fn tick(&mut self) -> bool {
        self.elapsed_steps += 1;
        self.elapsed_steps >= self.max_episode_steps
    }

    pub fn elapsed_steps(&self) -> usize {
        self.elapsed_steps
    }
}
