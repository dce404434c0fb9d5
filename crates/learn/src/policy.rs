//! The deployable policy: the actor network and the observation and goal normalisers, which
//! together map a goal observation to an action. Training owns one and keeps it in sync with the
//! DDPG actor; rollout threads share it read-only, each with its own [`PolicyScratch`].
//!
//! The actor's head ([`ActorHead`]) says how its outputs become an action: DDPG's deterministic
//! `max_action * tanh(output)`, or SAC's squashed Gaussian (outputs `[mean, log_std]`, action
//! `max_action * tanh(mean)` when deterministic, `max_action * tanh(mean + std * noise)` when
//! exploring). Exploration ([`Exploration`]) is the agent's rule, applied here so that every
//! rollout thread explores with its own scratch and random stream.
//!
//! Saved as safetensors (`policy.safetensors`): tensors `actor` (the flat parameters, layout in
//! [`crate::nn`]) and the normalisers' running sums; metadata holds the format version, the env
//! id, the network shape, the head (`actor_head`; files without it are DDPG's) and the input
//! layout (`policy_input`, [`PolicyInput`]; files without it see the observation and the goal). Writes go to a temp file, are fsynced, then renamed, so a crash
//! mid-write leaves the previous file intact. Every tensor and the metadata carry a CRC-32
//! checked on load (format version 2); version-1 files, from before checksums, load unverified.

use crate::nn::{Mlp, MlpWorkspace, OutputActivation};
use crate::normalizer::{Normalizer, NormalizerState};
use crate::tensor_file::{Integrity, TensorReader, TensorWriter};
use dynagoal_core::GoalObservation;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};
use std::path::Path;

pub const POLICY_FORMAT: &str = "dynagoal-policy";
/// 2: checksums required; 1 (before checksums) is still read, unverified.
pub const POLICY_FORMAT_VERSION: u32 = 2;
const UNCHECKED_FORMAT_VERSION: &str = "1";

#[derive(Debug, thiserror::Error)]
pub enum PolicyError {
    #[error("cannot write {path}: {source}")]
    Write {
        path: String,
        source: std::io::Error,
    },
    #[error("cannot read {path}: {source}")]
    Read {
        path: String,
        source: std::io::Error,
    },
    #[error("{path} is not a dynagoal policy file ({reason}); it may be truncated or corrupt")]
    Corrupt { path: String, reason: String },
    #[error("{path} is a policy for {found}, not {expected}")]
    WrongEnv {
        path: String,
        found: String,
        expected: String,
    },
}

/// Bounds of a squashed-Gaussian actor's log standard deviation (stable-baselines3's
/// `LOG_STD_MIN`, `LOG_STD_MAX` in `sac/policies.py`), applied as a clamp.
pub const LOG_STD_MIN: f32 = -20.0;
pub const LOG_STD_MAX: f32 = 2.0;

/// An agent's actor as the policy deploys it (what [`Policy::new`] and [`Policy::sync_actor`]
/// copy).
#[derive(Clone, Copy)]
pub struct ActorView<'a> {
    pub network: &'a Mlp,
    pub head: ActorHead,
    pub max_action: f32,
}

/// How an actor's outputs become an action.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ActorHead {
    /// DDPG: the network ends in tanh; the action is `max_action * output`.
    Deterministic,
    /// SAC / TQC: the network outputs `[mean, log_std]` (`2 x action_dim`, no activation); the
    /// action is `max_action * tanh(mean + std * noise)`, with noise 0 when deterministic.
    SquashedGaussian,
}

impl ActorHead {
    /// The name in policy files.
    pub fn name(self) -> &'static str {
        match self {
            ActorHead::Deterministic => "deterministic",
            ActorHead::SquashedGaussian => "squashed_gaussian",
        }
    }

    fn from_name(name: &str) -> Option<Self> {
        [ActorHead::Deterministic, ActorHead::SquashedGaussian]
            .into_iter()
            .find(|head| head.name() == name)
    }

    /// The activation the network ends in.
    pub fn output_activation(self) -> OutputActivation {
        match self {
            ActorHead::Deterministic => OutputActivation::Tanh,
            ActorHead::SquashedGaussian => OutputActivation::Identity,
        }
    }

    /// The action width of a network with `output_dim` outputs.
    pub fn action_dim(self, output_dim: usize) -> usize {
        match self {
            ActorHead::Deterministic => output_dim,
            ActorHead::SquashedGaussian => output_dim / 2,
        }
    }

    /// The deterministic actions divided by `max_action` (in [-1, 1]), for the rows of
    /// `output` (`batch x output_dim`), into `actions` (resized to `batch x action_dim`).
    pub fn unit_actions_into(self, output: &[f32], action_dim: usize, actions: &mut Vec<f32>) {
        actions.clear();
        match self {
            ActorHead::Deterministic => actions.extend_from_slice(output),
            ActorHead::SquashedGaussian => {
                for row in output.chunks_exact(2 * action_dim) {
                    actions.extend(row[..action_dim].iter().map(|mean| mean.tanh()));
                }
            }
        }
    }
}

/// How training episodes explore.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Exploration {
    /// baselines' `_random_action` mix around a deterministic actor: Gaussian noise, clip,
    /// then with probability `random_action_probability` a uniform random action instead.
    NoisyDeterministic {
        /// Noise std in units of `action_bound` (`noise_eps`).
        gaussian_noise: f32,
        /// `random_eps`.
        random_action_probability: f64,
        action_bound: f32,
    },
    /// Sample the squashed Gaussian (SAC, TQC), with the standard normal draws of consecutive
    /// steps correlated by `noise_correlation` ([`ExplorationNoise`]; 0 draws them
    /// independently, as stable-baselines3 does).
    SamplePolicy { noise_correlation: f32 },
}

/// The standard normal draws of one episode's sampled actions: a stationary AR(1) sequence per
/// action dimension, `e_0 ~ N(0, 1)`, `e_t = rho e_(t-1) + sqrt(1 - rho^2) xi_t`, so every step's
/// draw is still N(0, 1) (the policy's marginal is unchanged) while consecutive draws are
/// correlated by `rho`. A policy that samples white noise jitters a legged robot in place;
/// correlated draws hold a push for ~1 / (1 - rho) steps (the Ornstein-Uhlenbeck noise of DDPG,
/// applied inside SAC's Gaussian; Eberhard et al. 2023 measure its gains with coloured noise).
/// With `rho = 0` the draws are exactly the independent ones, in the same order.
#[derive(Clone, Debug, Default)]
pub struct ExplorationNoise {
    previous: Vec<f32>,
}

impl ExplorationNoise {
    /// Forgets the last draws: the next one starts a new episode's sequence.
    pub fn start_episode(&mut self) {
        self.previous.clear();
    }

    /// The next draws, one per action dimension, into `out`.
    fn draw(&mut self, correlation: f32, rng: &mut ChaCha8Rng, out: &mut [f32]) {
        let fresh = (1.0 - correlation * correlation).sqrt();
        let first = self.previous.len() != out.len();
        for (index, draw) in out.iter_mut().enumerate() {
            let xi: f32 = StandardNormal.sample(rng);
            *draw = if first {
                xi
            } else {
                correlation * self.previous[index] + fresh * xi
            };
        }
        self.previous.clear();
        self.previous.extend_from_slice(out);
    }
}

impl Exploration {
    fn perturb(&self, action: &mut [f32], rng: &mut ChaCha8Rng) {
        let Exploration::NoisyDeterministic {
            gaussian_noise,
            random_action_probability,
            action_bound: bound,
        } = *self
        else {
            return;
        };
        for a in action.iter_mut() {
            let noise: f32 = StandardNormal.sample(rng);
            *a = (*a + gaussian_noise * bound * noise).clamp(-bound, bound);
        }
        // Faithful: baselines draws the coin once per action vector, then replaces all of it.
        if rng.random::<f64>() < random_action_probability {
            for a in action.iter_mut() {
                *a = rng.random_range(-bound..bound);
            }
        }
    }
}

/// What the actor and the critics see of a goal observation (`agent.policy_input`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PolicyInput {
    /// `[observation, desired goal]`, OpenAI baselines' HER: enough where the observation holds
    /// the achieved goal (Fetch's gripper and object, PointMaze's ball).
    #[default]
    ObservationDesiredGoal,
    /// `[observation, achieved goal, desired goal]`: every key of the goal observation, as
    /// stable-baselines3's `MultiInputPolicy` concatenates them. Needed where the observation
    /// leaves the achieved goal out: Gymnasium's AntMaze observation drops the torso's x and y,
    /// so without it the networks cannot tell where the Ant is relative to its goal.
    ObservationAchievedDesiredGoal,
}

impl PolicyInput {
    pub const ALL: [PolicyInput; 2] = [
        PolicyInput::ObservationDesiredGoal,
        PolicyInput::ObservationAchievedDesiredGoal,
    ];

    pub fn name(self) -> &'static str {
        match self {
            PolicyInput::ObservationDesiredGoal => "observation_desired_goal",
            PolicyInput::ObservationAchievedDesiredGoal => "observation_achieved_desired_goal",
        }
    }

    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|input| input.name() == name)
    }

    /// The networks' input width for these dimensions.
    pub fn width(self, observation_dim: usize, goal_dim: usize) -> usize {
        match self {
            PolicyInput::ObservationDesiredGoal => observation_dim + goal_dim,
            PolicyInput::ObservationAchievedDesiredGoal => observation_dim + 2 * goal_dim,
        }
    }
}

#[derive(Clone, Debug)]
pub struct Policy {
    actor: Mlp,
    head: ActorHead,
    input: PolicyInput,
    pub observation_normalizer: Normalizer,
    pub goal_normalizer: Normalizer,
    max_action: f32,
}

/// Per-thread buffers for [`Policy::act`].
pub struct PolicyScratch {
    input: Vec<f32>,
    raw: Vec<f32>,
    workspace: MlpWorkspace,
}

impl Policy {
    /// The policy of an agent's current actor with fresh normalisers, on
    /// [`PolicyInput::ObservationDesiredGoal`] ([`Policy::with_input`] for another).
    pub fn new(actor: ActorView<'_>, observation_dim: usize, goal_dim: usize) -> Self {
        let mut actor_network = actor.network.clone();
        // The policy acts on one row at a time, where the f32 kernel is the faster one; the
        // values it computes are the same up to the bf16 rounding of the products.
        actor_network
            .set_kernel(crate::nn::Kernel::F32)
            .expect("the f32 kernel is always available");
        Self {
            actor: actor_network,
            head: actor.head,
            input: PolicyInput::default(),
            observation_normalizer: Normalizer::new(observation_dim),
            goal_normalizer: Normalizer::new(goal_dim),
            max_action: actor.max_action,
        }
    }

    /// Copies the online actor's parameters after an update phase.
    pub fn sync_actor(&mut self, actor: ActorView<'_>) {
        self.actor
            .set_parameters(actor.network.parameters())
            .expect("same actor shape");
    }

    /// The same policy on `input`, whose width the actor was built for (the registry builds
    /// the agent from the same config).
    pub fn with_input(mut self, input: PolicyInput) -> Self {
        self.input = input;
        self
    }

    pub fn head(&self) -> ActorHead {
        self.head
    }

    pub fn input(&self) -> PolicyInput {
        self.input
    }

    /// The width of the rows the actor and critics take.
    pub fn input_dim(&self) -> usize {
        self.input.width(self.observation_dim(), self.goal_dim())
    }

    pub fn observation_dim(&self) -> usize {
        self.observation_normalizer.dim()
    }
    pub fn goal_dim(&self) -> usize {
        self.goal_normalizer.dim()
    }
    pub fn action_dim(&self) -> usize {
        self.head.action_dim(self.actor.output_dim())
    }
    pub fn actor_parameters(&self) -> &[f32] {
        self.actor.parameters()
    }

    pub fn scratch(&self) -> PolicyScratch {
        PolicyScratch {
            input: vec![0.0; self.input_dim()],
            raw: Vec::with_capacity(self.observation_dim()),
            workspace: self.actor.inference_workspace(),
        }
    }

    /// Writes one goal observation's input row (normalised observation, then the normalised
    /// achieved goal where [`PolicyInput`] asks for it, then the normalised desired goal) into
    /// `input`.
    pub fn write_input(
        &self,
        observation: &GoalObservation,
        raw: &mut Vec<f32>,
        input: &mut [f32],
    ) {
        let observation_dim = self.observation_dim();
        raw.clear();
        raw.extend(observation.observation.iter().map(|&v| v as f32));
        self.observation_normalizer
            .normalize_into(raw, &mut input[..observation_dim])
            .expect("observation width matches the spec");
        let mut column = observation_dim;
        if self.input == PolicyInput::ObservationAchievedDesiredGoal {
            raw.clear();
            raw.extend(observation.achieved_goal.iter().map(|&v| v as f32));
            self.goal_normalizer
                .normalize_into(raw, &mut input[column..column + self.goal_dim()])
                .expect("achieved goal width matches the spec");
            column += self.goal_dim();
        }
        raw.clear();
        raw.extend(observation.desired_goal.iter().map(|&v| v as f32));
        self.goal_normalizer
            .normalize_into(raw, &mut input[column..])
            .expect("goal width matches the spec");
    }

    /// Writes input rows for row-major `observations`, their `achieved_goals` (read only under
    /// [`PolicyInput::ObservationAchievedDesiredGoal`]) and the `goals` pursued, into `out`
    /// (resized to `rows x input_dim`). Achieved goals share the goal normaliser: they live in
    /// the same space as the goals HER relabels with them.
    ///
    /// # Panics
    /// If a width does not match the policy's.
    pub fn write_input_rows(
        &self,
        observations: &[f32],
        achieved_goals: &[f32],
        goals: &[f32],
        out: &mut Vec<f32>,
    ) {
        let (observation_dim, goal_dim) = (self.observation_dim(), self.goal_dim());
        let width = self.input_dim();
        let rows = observations.len() / observation_dim;
        out.resize(rows * width, 0.0);
        self.observation_normalizer
            .normalize_into_columns(observations, out, width, 0)
            .expect("observation width matches the policy");
        let mut column = observation_dim;
        if self.input == PolicyInput::ObservationAchievedDesiredGoal {
            self.goal_normalizer
                .normalize_into_columns(achieved_goals, out, width, column)
                .expect("achieved goal width matches the policy");
            column += goal_dim;
        }
        self.goal_normalizer
            .normalize_into_columns(goals, out, width, column)
            .expect("goal width matches the policy");
    }

    /// The deterministic action: `max_action * tanh(.)` of the actor's output (DDPG) or of its
    /// mean (SAC, TQC), on the normalised observation and goal.
    pub fn act(
        &self,
        observation: &GoalObservation,
        scratch: &mut PolicyScratch,
        action: &mut [f32],
    ) {
        self.write_input(observation, &mut scratch.raw, &mut scratch.input);
        let output = self.actor.forward(&scratch.input, &mut scratch.workspace);
        match self.head {
            ActorHead::Deterministic => {
                for (a, &y) in action.iter_mut().zip(output) {
                    *a = self.max_action * y;
                }
            }
            ActorHead::SquashedGaussian => {
                for (a, &mean) in action.iter_mut().zip(output) {
                    *a = self.max_action * mean.tanh();
                }
            }
        }
    }

    /// A training action under `exploration`, drawing from `rng`; `noise` carries the
    /// episode's draws from step to step (call [`ExplorationNoise::start_episode`] at a reset).
    pub fn explore(
        &self,
        observation: &GoalObservation,
        exploration: &Exploration,
        scratch: &mut PolicyScratch,
        (rng, noise): (&mut ChaCha8Rng, &mut ExplorationNoise),
        action: &mut [f32],
    ) {
        match (exploration, self.head) {
            (Exploration::SamplePolicy { noise_correlation }, ActorHead::SquashedGaussian) => {
                noise.draw(*noise_correlation, rng, action);
                self.write_input(observation, &mut scratch.raw, &mut scratch.input);
                let output = self.actor.forward(&scratch.input, &mut scratch.workspace);
                let (means, log_stds) = output.split_at(action.len());
                for ((a, &mean), &log_std) in action.iter_mut().zip(means).zip(log_stds) {
                    let noise = *a;
                    let std = log_std.clamp(LOG_STD_MIN, LOG_STD_MAX).exp();
                    *a = self.max_action * (mean + std * noise).tanh();
                }
            }
            // A deterministic actor has nothing to sample: it explores by noise alone.
            _ => {
                self.act(observation, scratch, action);
                exploration.perturb(action, rng);
            }
        }
    }

    /// Saves atomically to `path` (temp file in the same directory, fsync, rename).
    pub fn save(&self, path: &Path, env_id: &str) -> Result<(), PolicyError> {
        let observation = self.observation_normalizer.state();
        let goal = self.goal_normalizer.state();
        let mut file = TensorWriter::default();
        file.f32s("actor", self.actor.parameters());
        file.f64s("observation_sum", &observation.sum);
        file.f64s("observation_sum_squares", &observation.sum_squares);
        file.f64s("goal_sum", &goal.sum);
        file.f64s("goal_sum_squares", &goal.sum_squares);
        file.meta("format", POLICY_FORMAT);
        file.meta("format_version", POLICY_FORMAT_VERSION.to_string());
        file.meta("env_id", env_id);
        file.meta(
            "actor_layers",
            serde_json::to_string(self.actor.layer_sizes()).expect("plain list"),
        );
        file.meta("max_action", self.max_action.to_string());
        file.meta("actor_head", self.head.name());
        file.meta("policy_input", self.input.name());
        file.meta("observation_count", observation.count.to_string());
        file.meta("goal_count", goal.count.to_string());
        file.write(path).map_err(|source| PolicyError::Write {
            path: path.display().to_string(),
            source,
        })
    }

    /// Loads a policy saved by [`Policy::save`], checking its checksums and that it is one for
    /// `expected_env_id`; [`Integrity::Unchecked`] for a file from before checksums.
    pub fn load(path: &Path, expected_env_id: &str) -> Result<(Self, Integrity), PolicyError> {
        let display = path.display().to_string();
        let bytes = std::fs::read(path).map_err(|source| PolicyError::Read {
            path: display.clone(),
            source,
        })?;
        Self::from_bytes(&bytes, &display, expected_env_id)
    }

    /// Loads a policy saved by [`Policy::save`] for whichever env it names, checking its
    /// checksums: the policy, that env's id, and the file's [`Integrity`].
    pub fn load_any(path: &Path) -> Result<(Self, String, Integrity), PolicyError> {
        let display = path.display().to_string();
        let bytes = std::fs::read(path).map_err(|source| PolicyError::Read {
            path: display.clone(),
            source,
        })?;
        Self::parse(&bytes, &display, None)
    }

    /// Parses policy bytes (`display` names them in errors). Never panics on bad input.
    pub fn from_bytes(
        bytes: &[u8],
        display: &str,
        expected_env_id: &str,
    ) -> Result<(Self, Integrity), PolicyError> {
        let (policy, _, integrity) = Self::parse(bytes, display, Some(expected_env_id))?;
        Ok((policy, integrity))
    }

    /// The policy in `bytes`, the env id it was saved for (which must be `expected_env_id` when
    /// one is given), and its integrity.
    fn parse(
        bytes: &[u8],
        display: &str,
        expected_env_id: Option<&str>,
    ) -> Result<(Self, String, Integrity), PolicyError> {
        let display = display.to_string();
        let corrupt = |reason: String| PolicyError::Corrupt {
            path: display.clone(),
            reason,
        };
        let file = TensorReader::parse(bytes).map_err(corrupt)?;
        if file.meta("format").map_err(corrupt)? != POLICY_FORMAT {
            return Err(corrupt("wrong format tag".into()));
        }
        let version = file.meta("format_version").map_err(corrupt)?;
        if version == POLICY_FORMAT_VERSION.to_string() {
            if file.integrity() == Integrity::Unchecked {
                return Err(corrupt("its checksums are missing".into()));
            }
        } else if version != UNCHECKED_FORMAT_VERSION {
            return Err(corrupt(format!(
                "format version {version}, this build reads {UNCHECKED_FORMAT_VERSION} and {POLICY_FORMAT_VERSION}"
            )));
        }
        let env_id = file.meta("env_id").map_err(corrupt)?.to_string();
        if let Some(expected) = expected_env_id
            && env_id != expected
        {
            return Err(PolicyError::WrongEnv {
                path: display,
                found: env_id,
                expected: expected.to_string(),
            });
        }
        let layers: Vec<usize> = serde_json::from_str(file.meta("actor_layers").map_err(corrupt)?)
            .map_err(|e| corrupt(e.to_string()))?;
        let number = |key: &str| -> Result<f64, PolicyError> {
            file.meta(key)
                .map_err(corrupt)?
                .parse::<f64>()
                .map_err(|_| corrupt(format!("{key} is not a number")))
        };
        let max_action = number("max_action")? as f32;
        // Files from before SAC hold DDPG's actor and no head.
        let head = match file.meta("actor_head") {
            Ok(name) => ActorHead::from_name(name)
                .ok_or_else(|| corrupt(format!("unknown actor_head {name:?}")))?,
            Err(_) => ActorHead::Deterministic,
        };
        // The initial weights are overwritten by the saved ones just below.
        let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(0);
        let mut actor = Mlp::new(&layers, head.output_activation(), &mut rng)
            .map_err(|e| corrupt(e.to_string()))?;
        actor
            .set_parameters(&file.f32s("actor").map_err(corrupt)?)
            .map_err(|e| corrupt(e.to_string()))?;
        let normalizer = |prefix: &str, count_key: &str| -> Result<Normalizer, PolicyError> {
            let state = NormalizerState {
                sum: file.f64s(&format!("{prefix}_sum")).map_err(corrupt)?,
                sum_squares: file
                    .f64s(&format!("{prefix}_sum_squares"))
                    .map_err(corrupt)?,
                count: number(count_key)?,
            };
            let mut normalizer = Normalizer::new(state.sum.len());
            normalizer
                .restore(state)
                .map_err(|e| corrupt(e.to_string()))?;
            Ok(normalizer)
        };
        let observation_normalizer = normalizer("observation", "observation_count")?;
        let goal_normalizer = normalizer("goal", "goal_count")?;
        // Files from before the option see the observation and the desired goal.
        let input = match file.meta("policy_input") {
            Ok(name) => PolicyInput::from_name(name)
                .ok_or_else(|| corrupt(format!("unknown policy_input {name:?}")))?,
            Err(_) => PolicyInput::ObservationDesiredGoal,
        };
        if layers[0] != input.width(observation_normalizer.dim(), goal_normalizer.dim()) {
            return Err(corrupt(
                "actor input width does not match the normalisers".into(),
            ));
        }
        if head == ActorHead::SquashedGaussian && !layers[layers.len() - 1].is_multiple_of(2) {
            return Err(corrupt(
                "a squashed-Gaussian actor needs an even output width (mean, log_std)".into(),
            ));
        }
        let policy = Self {
            actor,
            head,
            input,
            observation_normalizer,
            goal_normalizer,
            max_action,
        };
        Ok((policy, env_id, file.integrity()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn draws(correlation: f32, steps: usize, seed: u64) -> Vec<[f32; 2]> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut noise = ExplorationNoise::default();
        (0..steps)
            .map(|_| {
                let mut out = [0.0; 2];
                noise.draw(correlation, &mut rng, &mut out);
                out
            })
            .collect()
    }

    #[test]
    fn uncorrelated_draws_are_the_independent_ones_in_the_same_order() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let independent: Vec<f32> = (0..20).map(|_| StandardNormal.sample(&mut rng)).collect();
        let drawn: Vec<f32> = draws(0.0, 10, 5).into_iter().flatten().collect();
        assert_eq!(drawn, independent);
    }

    #[test]
    fn correlated_draws_keep_a_unit_normal_marginal_and_the_asked_correlation() {
        let correlation = 0.9;
        let sequence = draws(correlation, 200_000, 11);
        for dimension in 0..2 {
            let values: Vec<f64> = sequence.iter().map(|d| f64::from(d[dimension])).collect();
            let n = values.len() as f64;
            let mean = values.iter().sum::<f64>() / n;
            let variance = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
            let lag_one = values
                .windows(2)
                .map(|pair| (pair[0] - mean) * (pair[1] - mean))
                .sum::<f64>()
                / (n - 1.0)
                / variance;
            // AR(1) with rho 0.9: the mean's std is ~sqrt(19 / n) = 0.01, the variance's ~0.02.
            assert!(mean.abs() < 0.05, "mean {mean}");
            assert!((variance - 1.0).abs() < 0.08, "variance {variance}");
            assert!(
                (lag_one - 0.9).abs() < 0.01,
                "lag-one correlation {lag_one}"
            );
        }
    }

    #[test]
    fn a_new_episode_starts_from_a_fresh_draw() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut noise = ExplorationNoise::default();
        let mut out = [0.0f32; 2];
        noise.draw(0.99, &mut rng, &mut out);
        noise.start_episode();
        let mut after_reset = [0.0f32; 2];
        noise.draw(0.99, &mut rng, &mut after_reset);
        let mut reference = ChaCha8Rng::seed_from_u64(3);
        let skipped: [f32; 2] = [
            StandardNormal.sample(&mut reference),
            StandardNormal.sample(&mut reference),
        ];
        assert_eq!(out, skipped);
        let fresh: [f32; 2] = [
            StandardNormal.sample(&mut reference),
            StandardNormal.sample(&mut reference),
        ];
        assert_eq!(after_reset, fresh, "no memory of the previous episode");
    }

    /// A deterministic policy on `input` for 3-wide observations and 2-wide goals, with
    /// normalisers fitted to a few rows.
    fn small_policy(input: PolicyInput) -> Policy {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let actor = Mlp::new(
            &[input.width(3, 2), 8, 2],
            ActorHead::Deterministic.output_activation(),
            &mut rng,
        )
        .unwrap();
        let mut observation_normalizer = Normalizer::new(3);
        observation_normalizer
            .update(&[1.0, 2.0, 3.0, -1.0, 0.5, 4.0])
            .unwrap();
        observation_normalizer.recompute_stats();
        let mut goal_normalizer = Normalizer::new(2);
        goal_normalizer.update(&[2.0, -3.0, 0.0, 1.0]).unwrap();
        goal_normalizer.recompute_stats();
        Policy {
            actor,
            head: ActorHead::Deterministic,
            input,
            observation_normalizer,
            goal_normalizer,
            max_action: 1.0,
        }
    }

    fn goal_observation(shift: f64) -> GoalObservation {
        GoalObservation {
            observation: vec![0.5 + shift, -2.0, 1.0],
            achieved_goal: vec![3.0, shift],
            desired_goal: vec![-1.0, 2.0 - shift],
        }
    }

    fn normalized(normalizer: &Normalizer, raw: &[f64]) -> Vec<f32> {
        let raw: Vec<f32> = raw.iter().map(|&v| v as f32).collect();
        let mut out = vec![0.0; raw.len()];
        normalizer.normalize_into(&raw, &mut out).unwrap();
        out
    }

    #[test]
    fn each_input_layout_writes_its_keys_in_order_for_one_row_and_for_a_batch() {
        let rows = [goal_observation(0.0), goal_observation(1.5)];
        for input in PolicyInput::ALL {
            let policy = small_policy(input);
            let mut expected_rows = Vec::new();
            for row in &rows {
                let mut expected = normalized(&policy.observation_normalizer, &row.observation);
                if input == PolicyInput::ObservationAchievedDesiredGoal {
                    expected.extend(normalized(&policy.goal_normalizer, &row.achieved_goal));
                }
                expected.extend(normalized(&policy.goal_normalizer, &row.desired_goal));
                assert_eq!(expected.len(), policy.input_dim(), "{input:?}");

                let mut scratch = policy.scratch();
                policy.write_input(row, &mut scratch.raw, &mut scratch.input);
                assert_eq!(scratch.input, expected, "{input:?}: one row");
                expected_rows.extend(expected);
            }
            let column = |select: fn(&GoalObservation) -> &Vec<f64>| -> Vec<f32> {
                rows.iter()
                    .flat_map(|row| select(row).iter().map(|&v| v as f32))
                    .collect()
            };
            let mut batch = Vec::new();
            policy.write_input_rows(
                &column(|row| &row.observation),
                &column(|row| &row.achieved_goal),
                &column(|row| &row.desired_goal),
                &mut batch,
            );
            assert_eq!(batch, expected_rows, "{input:?}: a batch");
        }
        assert_eq!(PolicyInput::ObservationDesiredGoal.width(3, 2), 5);
        assert_eq!(PolicyInput::ObservationAchievedDesiredGoal.width(3, 2), 7);
    }

    #[test]
    fn the_achieved_goal_changes_the_action_only_where_the_input_holds_it() {
        let act = |policy: &Policy, achieved_x: f64| {
            let mut observation = goal_observation(0.0);
            observation.achieved_goal[0] = achieved_x;
            let mut scratch = policy.scratch();
            let mut action = [0.0f32; 2];
            policy.act(&observation, &mut scratch, &mut action);
            action
        };
        let baselines = small_policy(PolicyInput::ObservationDesiredGoal);
        assert_eq!(act(&baselines, 3.0), act(&baselines, -5.0));
        let every_key = small_policy(PolicyInput::ObservationAchievedDesiredGoal);
        assert_ne!(act(&every_key, 3.0), act(&every_key, -5.0));
    }

    #[test]
    fn a_saved_policy_keeps_its_input_layout() {
        let directory =
            std::env::temp_dir().join(format!("dynagoal-policy-input-{}", std::process::id()));
        std::fs::create_dir_all(&directory).unwrap();
        for input in PolicyInput::ALL {
            let policy = small_policy(input);
            let path = directory.join(format!("{}.safetensors", input.name()));
            policy.save(&path, "Test-v0").unwrap();
            let (loaded, _) = Policy::load(&path, "Test-v0").unwrap();
            assert_eq!(loaded.input(), input);
            let observation = goal_observation(0.7);
            let (mut a, mut b) = ([0.0f32; 2], [0.0f32; 2]);
            policy.act(&observation, &mut policy.scratch(), &mut a);
            loaded.act(&observation, &mut loaded.scratch(), &mut b);
            assert_eq!(a, b, "{input:?}");
        }
        std::fs::remove_dir_all(&directory).unwrap();
    }
}
