//! SAC (Haarnoja et al. 2018) and TQC (Kuznetsov et al. 2020) as stable-baselines3's
//! `sac/sac.py` and sb3-contrib's `tqc/tqc.py` train them; one type, [`SoftActorCritic`], whose
//! critics are either SAC's ([`Critics::Minimum`]) or TQC's ([`Critics::TruncatedQuantiles`],
//! maths in [`crate::tqc`]).
//!
//! - Actor: an MLP from the normalised `[observation, goal]` row to `[mean, log_std]`
//!   (`2 x action_dim`, no output activation); `log_std` clamped to
//!   [[`LOG_STD_MIN`], [`LOG_STD_MAX`]]; a sample is `y = tanh(mean + exp(log_std) * noise)`,
//!   the action `max_action * y`, and
//!   `log pi = sum_j [-noise_j^2 / 2 - log_std_j - ln(2 pi) / 2 - ln(1 - y_j^2 + 1e-6)]`
//!   (sb3's `SquashedDiagGaussianDistribution` with `TanhBijector`'s epsilon).
//! - Critics: `N` MLPs of `[s, a / max_action]`, one value each (SAC) or `M` quantiles (TQC),
//!   with Polyak-averaged targets, `target = (1 - tau) target + tau online` after every update.
//! - Temperature `alpha = exp(log_alpha)`, tuned towards the target entropy (`-action_dim` by
//!   default): loss `-log_alpha * mean(log pi + target_entropy)`.
//!
//! One update, in sb3's order: sample `y ~ pi(s)`; step the temperature (the losses below use
//! the value from before that step); targets from the target critics at `y' ~ pi(s')`:
//! SAC `r + discount * mask * (min_k Q'_k - alpha log pi(y'|s'))`, TQC the same on the pooled,
//! sorted, truncated quantiles; step the critics (SAC: `1/2 sum_k mean (Q_k - target)^2`; TQC:
//! the quantile Huber loss); then the actor loss `mean(alpha log pi(y|s) - Q(s, y))` through the
//! *updated* critics (SAC: the minimum, TQC: the mean over critics and quantiles); step the
//! actor; average the targets.
//!
//! Deviations (docs/implementation-notes.md): the TD target can be clipped as DDPG's is
//! (`agent.clip_target`; rl-zoo's recipe presets turn it off, as sb3 has no clip); weights start
//! as [`crate::nn`] initialises them (Glorot-uniform, as baselines) rather than PyTorch's
//! default; Adam is baselines' (epsilon before the bias correction, [`crate::nn::Adam`]). A
//! non-finite loss or gradient stops the update with an error; one in the actor is only found
//! after the temperature and critic steps of that update were applied.

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use crate::agent::{
    ActorView, Agent, AgentError, BatchError, GoalValues, Statistics, TransitionBatch,
    write_critic_input,
};
use crate::nn::{self, Adam, InputGradient, Kernel, Mlp, MlpWorkspace, NnError};
use crate::policy::{ActorHead, Exploration, LOG_STD_MAX, LOG_STD_MIN, Policy};
use crate::state::{ComponentState, StateError};
use crate::tqc;

/// `TanhBijector`'s epsilon inside `ln(1 - tanh^2 + epsilon)`.
const TANH_LOG_EPSILON: f32 = 1e-6;
/// `ln(2 pi) / 2`, the Gaussian's normalising constant per dimension.
const HALF_LN_TWO_PI: f32 = 0.918_938_5;

/// The target entropy of the temperature tuning.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum TargetEntropy {
    /// `-action_dim` (sb3's `target_entropy = "auto"`).
    Auto,
    Fixed(f32),
}

/// SAC's networks, optimisers and temperature; TQC uses them too (with [`TqcConfig`]'s critics).
/// Defaults are rl-zoo's Fetch recipe (`hyperparams/tqc.yml`, FetchPush-v1: `net_arch=[512, 512,
/// 512]`, `n_critics=2`, `learning_rate=1e-3`, `tau=0.05`) and sb3's (`ent_coef="auto"`, which
/// starts at 1.0, `target_entropy="auto"`). The recipe's batch size, discount and update ratio
/// are the loop's (`[agent]`; `--algo sac|tqc` applies them, `configs/presets/rl_zoo_*.toml`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SacConfig {
    /// Hidden layer widths, for the actor and every critic.
    pub hidden: Vec<usize>,
    /// Adam step size of the actor, the critics and the temperature (sb3's one `learning_rate`).
    pub learning_rate: f32,
    /// Target averaging rate `tau`, in [0, 1], applied after every update.
    pub tau: f32,
    /// Number of critics (sb3's `n_critics`).
    pub critics: usize,
    /// The temperature `alpha` before any tuning.
    pub initial_temperature: f32,
    pub target_entropy: TargetEntropy,
    /// Largest action magnitude: actions are `max_action * tanh(.)`.
    pub max_action: f32,
    /// Correlation in [0, 1) of consecutive training steps' Gaussian draws within an episode
    /// (`ExplorationNoise`); 0, the default, is stable-baselines3's independent draws. Ours: an
    /// exploration option for legged robots, not part of SAC as published.
    pub noise_correlation: f32,
    /// Run each critic's passes (targets, loss and gradient, Adam step, the actor loss's
    /// forward and backward) on a thread of its own; the results are bit-identical to the
    /// sequential order.
    pub parallel_update: bool,
}

impl Default for SacConfig {
    fn default() -> Self {
        Self {
            hidden: vec![512, 512, 512],
            learning_rate: 1e-3,
            tau: 0.05,
            critics: 2,
            initial_temperature: 1.0,
            target_entropy: TargetEntropy::Auto,
            max_action: 1.0,
            noise_correlation: 0.0,
            parallel_update: true,
        }
    }
}

/// TQC's quantile critics; defaults are sb3-contrib's (`n_quantiles=25`,
/// `top_quantiles_to_drop_per_net=2`), which rl-zoo's Fetch recipe keeps.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TqcConfig {
    /// Quantiles per critic (`M`).
    pub quantiles: usize,
    /// Largest target quantiles dropped per critic (`d`): targets keep `N x (M - d)`.
    pub top_quantiles_to_drop_per_critic: usize,
}

impl Default for TqcConfig {
    fn default() -> Self {
        Self {
            quantiles: 25,
            top_quantiles_to_drop_per_critic: 2,
        }
    }
}

impl SacConfig {
    /// Checks every field; the constructors call it.
    pub fn validate(&self) -> Result<(), SacError> {
        let invalid = |field: &'static str, value: String, reason: &'static str| {
            Err(SacError::Config {
                field,
                value,
                reason,
            })
        };
        if self.hidden.is_empty() || self.hidden.contains(&0) {
            return invalid(
                "sac.hidden",
                format!("{:?}", self.hidden),
                "must list at least one non-zero layer width",
            );
        }
        for (field, value) in [
            ("sac.learning_rate", self.learning_rate),
            ("sac.initial_temperature", self.initial_temperature),
            ("sac.max_action", self.max_action),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return invalid(field, value.to_string(), "must be positive and finite");
            }
        }
        if !(0.0..=1.0).contains(&self.tau) {
            return invalid("sac.tau", self.tau.to_string(), "must lie in [0, 1]");
        }
        if !(0.0..1.0).contains(&self.noise_correlation) {
            return invalid(
                "sac.noise_correlation",
                self.noise_correlation.to_string(),
                "must lie in [0, 1) (0: independent draws)",
            );
        }
        if self.critics == 0 {
            return invalid("sac.critics", "0".into(), "must be at least 1");
        }
        if let TargetEntropy::Fixed(value) = self.target_entropy
            && !value.is_finite()
        {
            return invalid(
                "sac.target_entropy.fixed",
                value.to_string(),
                "must be finite",
            );
        }
        Ok(())
    }
}

impl TqcConfig {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), SacError> {
        if self.quantiles == 0 || self.top_quantiles_to_drop_per_critic >= self.quantiles {
            return Err(SacError::Config {
                field: "tqc.top_quantiles_to_drop_per_critic",
                value: format!(
                    "{} (of tqc.quantiles = {})",
                    self.top_quantiles_to_drop_per_critic, self.quantiles
                ),
                reason: "must be below the number of quantiles, which must be at least 1",
            });
        }
        Ok(())
    }
}

/// Errors of [`SoftActorCritic`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SacError {
    #[error("{field} = {value}: {reason}")]
    Config {
        field: &'static str,
        value: String,
        reason: &'static str,
    },
    #[error(transparent)]
    Network(#[from] NnError),
    #[error("SAC needs non-zero dimensions, got input_dim {input_dim}, action_dim {action_dim}")]
    Dimensions { input_dim: usize, action_dim: usize },
    /// Training diverged.
    #[error(
        "the {what} became NaN or infinite; training diverged (see the update's docs for what was applied)"
    )]
    NonFinite { what: &'static str },
    /// An update batch whose fields do not fit each other or the dimensions.
    #[error("SAC {0}")]
    Batch(#[from] BatchError),
}

impl From<SacError> for AgentError {
    fn from(error: SacError) -> Self {
        AgentError::backbone(error)
    }
}

/// What the critics are and how their targets combine.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Critics {
    /// SAC: one value per critic; targets and the actor take the minimum (clipped double Q).
    Minimum,
    /// TQC: `quantiles` per critic; targets drop the top `drop_per_critic` per critic of the
    /// pooled quantiles; the actor takes the mean.
    TruncatedQuantiles {
        quantiles: usize,
        drop_per_critic: usize,
    },
}

impl Critics {
    fn outputs(self) -> usize {
        match self {
            Critics::Minimum => 1,
            Critics::TruncatedQuantiles { quantiles, .. } => quantiles,
        }
    }
}

/// One critic's buffers for an update.
#[derive(Debug, Clone)]
struct CriticScratch {
    workspace: MlpWorkspace,
    output_gradient: Vec<f32>,
    gradient: Vec<f32>,
    input_gradient: Vec<f32>,
}

/// The update's buffers, grown to the largest batch and reused.
#[derive(Debug, Clone)]
struct Scratch {
    actor: MlpWorkspace,
    next_actor: MlpWorkspace,
    /// One per target critic.
    target_critics: Vec<MlpWorkspace>,
    critics: Vec<CriticScratch>,
    /// `batch x action_dim` standard normal draws for `pi(s)` and `pi(s')`.
    noise: Vec<f32>,
    next_noise: Vec<f32>,
    /// `y = tanh(u)` of the sample from `pi(s)` (the critic's action input), and its `log pi`.
    policy_actions: Vec<f32>,
    log_probs: Vec<f32>,
    next_actions: Vec<f32>,
    next_log_probs: Vec<f32>,
    /// SAC: the running minimum (`batch`); TQC: the pooled quantiles (`batch x N*M`).
    pooled: Vec<f32>,
    /// Per transition: SAC one target, TQC the kept quantiles.
    targets: Vec<f32>,
    action_gradient: Vec<f32>,
    actor_output_gradient: Vec<f32>,
    actor_gradient: Vec<f32>,
}

/// SAC or TQC; see the module docs.
#[derive(Debug, Clone)]
pub struct SoftActorCritic {
    /// `sac` or `tqc`: the prefix of its checkpoint tensors.
    name: &'static str,
    kind: Critics,
    config: SacConfig,
    input_dim: usize,
    action_dim: usize,
    discount: f32,
    /// `(low, high)` of the TD target (infinite when unclipped).
    target_clip: (f32, f32),
    target_entropy: f32,
    actor: Mlp,
    actor_optimizer: Adam,
    critics: Vec<Mlp>,
    target_critics: Vec<Mlp>,
    critic_optimizers: Vec<Adam>,
    log_temperature: [f32; 1],
    temperature_optimizer: Adam,
    scratch: Scratch,
}

/// Losses of one update.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct SoftStats {
    critic_loss: f32,
    actor_loss: f32,
    mean_q: f32,
    temperature: f32,
    temperature_loss: f32,
    entropy: f32,
}

const STATISTICS: [&str; 6] = [
    "critic_loss",
    "actor_loss",
    "mean_q",
    "temperature",
    "temperature_loss",
    "entropy",
];

impl SoftActorCritic {
    /// SAC with `config.critics` critics, for `discount` (no TD clip).
    pub fn sac(
        config: &SacConfig,
        input_dim: usize,
        action_dim: usize,
        discount: f32,
        rng: &mut impl Rng,
    ) -> Result<Self, SacError> {
        Self::new(
            "sac",
            Critics::Minimum,
            config,
            (input_dim, action_dim),
            discount,
            rng,
        )
    }

    /// TQC with `config.critics` critics of `tqc.quantiles` quantiles.
    pub fn tqc(
        config: &SacConfig,
        tqc: &TqcConfig,
        input_dim: usize,
        action_dim: usize,
        discount: f32,
        rng: &mut impl Rng,
    ) -> Result<Self, SacError> {
        tqc.validate()?;
        Self::new(
            "tqc",
            Critics::TruncatedQuantiles {
                quantiles: tqc.quantiles,
                drop_per_critic: tqc.top_quantiles_to_drop_per_critic,
            },
            config,
            (input_dim, action_dim),
            discount,
            rng,
        )
    }

    fn new(
        name: &'static str,
        kind: Critics,
        config: &SacConfig,
        (input_dim, action_dim): (usize, usize),
        discount: f32,
        rng: &mut impl Rng,
    ) -> Result<Self, SacError> {
        config.validate()?;
        if input_dim == 0 || action_dim == 0 {
            return Err(SacError::Dimensions {
                input_dim,
                action_dim,
            });
        }
        let layer_sizes = |input: usize, output: usize| {
            let mut sizes = vec![input];
            sizes.extend_from_slice(&config.hidden);
            sizes.push(output);
            sizes
        };
        let actor = Mlp::new(
            &layer_sizes(input_dim, 2 * action_dim),
            ActorHead::SquashedGaussian.output_activation(),
            rng,
        )?;
        let critics = (0..config.critics)
            .map(|_| {
                Mlp::new(
                    &layer_sizes(input_dim + action_dim, kind.outputs()),
                    nn::OutputActivation::Identity,
                    rng,
                )
            })
            .collect::<Result<Vec<_>, _>>()?;
        let scratch = Scratch {
            actor: actor.workspace(),
            next_actor: actor.inference_workspace(),
            target_critics: critics.iter().map(Mlp::inference_workspace).collect(),
            critics: critics
                .iter()
                .map(|critic| CriticScratch {
                    workspace: critic.workspace(),
                    output_gradient: Vec::new(),
                    gradient: vec![0.0; critic.parameter_count()],
                    input_gradient: Vec::new(),
                })
                .collect(),
            noise: Vec::new(),
            next_noise: Vec::new(),
            policy_actions: Vec::new(),
            log_probs: Vec::new(),
            next_actions: Vec::new(),
            next_log_probs: Vec::new(),
            pooled: Vec::new(),
            targets: Vec::new(),
            action_gradient: Vec::new(),
            actor_output_gradient: Vec::new(),
            actor_gradient: vec![0.0; actor.parameter_count()],
        };
        Ok(Self {
            name,
            kind,
            config: config.clone(),
            input_dim,
            action_dim,
            discount,
            target_clip: (f32::NEG_INFINITY, f32::INFINITY),
            target_entropy: match config.target_entropy {
                TargetEntropy::Auto => -(action_dim as f32),
                TargetEntropy::Fixed(value) => value,
            },
            actor_optimizer: Adam::new(actor.parameter_count(), config.learning_rate),
            critic_optimizers: critics
                .iter()
                .map(|critic| Adam::new(critic.parameter_count(), config.learning_rate))
                .collect(),
            target_critics: critics.clone(),
            critics,
            actor,
            log_temperature: [config.initial_temperature.ln()],
            temperature_optimizer: Adam::new(1, config.learning_rate),
            scratch,
        })
    }

    /// Clips TD targets to `(low, high)` (DDPG's `clip_return`; off by default).
    pub fn with_target_clip(mut self, target_clip: (f32, f32)) -> Self {
        self.target_clip = target_clip;
        self
    }

    /// The current temperature `alpha`.
    pub fn temperature(&self) -> f32 {
        self.log_temperature[0].exp()
    }

    fn check_batch(&self, batch: &TransitionBatch<'_>) -> Result<usize, SacError> {
        Ok(batch.rows(self.input_dim, self.action_dim)?)
    }

    /// One update with noise drawn from `rng` (current states first, then next states).
    pub(crate) fn update_with_rng(
        &mut self,
        batch: &TransitionBatch<'_>,
        rng: &mut impl Rng,
    ) -> Result<SoftStats, SacError> {
        let size = self.check_batch(batch)?;
        let count = size * self.action_dim;
        let Scratch {
            noise, next_noise, ..
        } = &mut self.scratch;
        for buffer in [noise, next_noise] {
            buffer.clear();
            buffer.extend((0..count).map(|_| -> f32 { StandardNormal.sample(rng) }));
        }
        self.update_with_noise(batch)
    }

    /// One update using the noise already in the scratch; see the module docs.
    pub(crate) fn update_with_noise(
        &mut self,
        batch: &TransitionBatch<'_>,
    ) -> Result<SoftStats, SacError> {
        let size = self.check_batch(batch)?;
        let temperature = self.temperature();
        let mean_log_prob = self.sample_policy_and_targets(batch, temperature);
        let critic_loss = self.critic_gradients(batch)?;
        // d/d log_alpha of -log_alpha * mean(log pi + target_entropy).
        let entropy_error = mean_log_prob + self.target_entropy;
        let temperature_loss = -self.log_temperature[0] * entropy_error;
        if !entropy_error.is_finite() {
            return Err(SacError::NonFinite {
                what: "policy log-probability",
            });
        }
        self.temperature_optimizer
            .step(&mut self.log_temperature, &[-entropy_error]);
        self.step_critics();
        let (actor_loss, mean_q) = self.actor_gradient(batch, temperature, size)?;
        self.actor_optimizer.step(
            &mut self.actor.parameters_mut(),
            &self.scratch.actor_gradient,
        );
        let polyak = 1.0 - self.config.tau;
        for (target, online) in self.target_critics.iter_mut().zip(&self.critics) {
            nn::polyak_average(&mut target.parameters_mut(), online.parameters(), polyak);
        }
        Ok(SoftStats {
            critic_loss,
            actor_loss,
            mean_q,
            temperature,
            temperature_loss,
            entropy: -mean_log_prob,
        })
    }

    /// Samples `y ~ pi(s)` and `y' ~ pi(s')` from the scratch noise, and the TD targets from the
    /// target critics at `y'`. Returns `mean(log pi(y|s))`.
    fn sample_policy_and_targets(&mut self, batch: &TransitionBatch<'_>, temperature: f32) -> f32 {
        let Self {
            kind,
            config,
            action_dim,
            input_dim,
            discount,
            target_clip: (clip_low, clip_high),
            actor,
            target_critics,
            scratch,
            ..
        } = self;
        let (action_dim, input_dim, discount) = (*action_dim, *input_dim, *discount);
        let parallel = config.parallel_update;
        let output = actor.forward(batch.inputs, &mut scratch.actor);
        sample_squashed(
            output,
            &scratch.noise,
            action_dim,
            &mut scratch.policy_actions,
            &mut scratch.log_probs,
        );
        let next_output = actor.forward(batch.next_inputs, &mut scratch.next_actor);
        sample_squashed(
            next_output,
            &scratch.next_noise,
            action_dim,
            &mut scratch.next_actions,
            &mut scratch.next_log_probs,
        );
        let size = batch.rewards.len();
        let outputs = kind.outputs();
        let critic_count = target_critics.len();
        match *kind {
            Critics::Minimum => scratch.pooled.clear(),
            Critics::TruncatedQuantiles { .. } => {
                scratch.pooled.resize(size * critic_count * outputs, 0.0)
            }
        }
        let next_actions = &scratch.next_actions;
        for_each_critic(
            parallel,
            target_critics.iter().zip(scratch.target_critics.iter_mut()),
            |(target, workspace)| {
                write_critic_input(
                    workspace.input_mut(size),
                    batch.next_inputs,
                    next_actions,
                    (input_dim, action_dim),
                    1.0,
                );
                target.forward_prepared(workspace);
            },
        );
        // Combined in critic order, so the threads change nothing.
        for (index, workspace) in scratch.target_critics.iter().enumerate() {
            let values = workspace.output();
            match *kind {
                Critics::Minimum if index == 0 => scratch.pooled.extend_from_slice(values),
                // f32::min would hide a NaN; this keeps it.
                Critics::Minimum => {
                    for (minimum, &value) in scratch.pooled.iter_mut().zip(values) {
                        if value < *minimum || value.is_nan() {
                            *minimum = value;
                        }
                    }
                }
                Critics::TruncatedQuantiles { .. } => {
                    for (row, pooled) in values
                        .chunks_exact(outputs)
                        .zip(scratch.pooled.chunks_exact_mut(critic_count * outputs))
                    {
                        pooled[index * outputs..(index + 1) * outputs].copy_from_slice(row);
                    }
                }
            }
        }
        let target = |reward: f32, mask: f32, value: f32, log_prob: f32| {
            (reward + discount * mask * (value - temperature * log_prob))
                .clamp(*clip_low, *clip_high)
        };
        scratch.targets.clear();
        match *kind {
            Critics::Minimum => {
                for i in 0..size {
                    scratch.targets.push(target(
                        batch.rewards[i],
                        batch.bootstrap_mask[i],
                        scratch.pooled[i],
                        scratch.next_log_probs[i],
                    ));
                }
            }
            Critics::TruncatedQuantiles {
                quantiles,
                drop_per_critic,
            } => {
                let kept = critic_count * (quantiles - drop_per_critic);
                for (i, pooled) in scratch
                    .pooled
                    .chunks_exact_mut(critic_count * outputs)
                    .enumerate()
                {
                    // A NaN would sort last and could be dropped: make it reach the loss.
                    if !nn::all_finite(pooled) {
                        pooled.fill(f32::NAN);
                    }
                    for &value in tqc::truncate(pooled, kept) {
                        scratch.targets.push(target(
                            batch.rewards[i],
                            batch.bootstrap_mask[i],
                            value,
                            scratch.next_log_probs[i],
                        ));
                    }
                }
            }
        }
        let sum: f64 = scratch.log_probs.iter().map(|&l| f64::from(l)).sum();
        (sum / size as f64) as f32
    }

    /// The critics' loss on the batch's actions against the scratch targets, and each critic's
    /// parameter gradient (in its scratch). Changes no parameter.
    fn critic_gradients(&mut self, batch: &TransitionBatch<'_>) -> Result<f32, SacError> {
        let Self {
            kind,
            config,
            input_dim,
            action_dim,
            critics,
            scratch,
            ..
        } = self;
        let (kind, dims, max_action) = (*kind, (*input_dim, *action_dim), config.max_action);
        let size = batch.rewards.len();
        let critic_count = critics.len();
        let targets = &scratch.targets;
        let one_critic = |critic: &Mlp, critic_scratch: &mut CriticScratch| -> f64 {
            write_critic_input(
                critic_scratch.workspace.input_mut(size),
                batch.inputs,
                batch.actions,
                dims,
                max_action,
            );
            let values = critic.forward_prepared(&mut critic_scratch.workspace);
            let output_gradient = &mut critic_scratch.output_gradient;
            output_gradient.resize(values.len(), 0.0);
            let loss = match kind {
                // 1/2 sum_k mean_i (Q_k - y)^2.
                Critics::Minimum => {
                    let mut sum = 0.0_f64;
                    for ((gradient, &q), &y) in output_gradient.iter_mut().zip(values).zip(targets)
                    {
                        let error = q - y;
                        sum += f64::from(error * error);
                        *gradient = error / size as f32;
                    }
                    0.5 * sum / size as f64
                }
                // The mean over samples, critics, quantiles and targets.
                Critics::TruncatedQuantiles { quantiles, .. } => {
                    let kept = targets.len() / size;
                    let scale = 1.0 / (size * critic_count * quantiles * kept) as f32;
                    let mut sum = 0.0_f64;
                    for ((current, row_targets), gradient) in values
                        .chunks_exact(quantiles)
                        .zip(targets.chunks_exact(kept))
                        .zip(output_gradient.chunks_exact_mut(quantiles))
                    {
                        sum += tqc::quantile_huber_sum(current, row_targets, gradient);
                        gradient.iter_mut().for_each(|g| *g *= scale);
                    }
                    sum * f64::from(scale)
                }
            };
            critic.backward(
                &mut critic_scratch.workspace,
                &critic_scratch.output_gradient,
                Some(&mut critic_scratch.gradient),
                None,
            );
            loss
        };
        let losses = for_each_critic(
            config.parallel_update,
            critics.iter().zip(scratch.critics.iter_mut()),
            |(critic, critic_scratch)| one_critic(critic, critic_scratch),
        );
        let loss = losses.iter().sum::<f64>() as f32;
        if !loss.is_finite() {
            return Err(SacError::NonFinite {
                what: "critic loss",
            });
        }
        if !scratch
            .critics
            .iter()
            .all(|critic| nn::all_finite(&critic.gradient))
        {
            return Err(SacError::NonFinite {
                what: "critic gradient",
            });
        }
        Ok(loss)
    }

    fn step_critics(&mut self) {
        let jobs = self
            .critics
            .iter_mut()
            .zip(&mut self.critic_optimizers)
            .zip(&self.scratch.critics);
        for_each_critic(
            self.config.parallel_update,
            jobs,
            |((critic, optimizer), critic_scratch)| {
                optimizer.step(&mut critic.parameters_mut(), &critic_scratch.gradient)
            },
        );
    }

    /// The actor loss `mean(alpha log pi - Q(s, y))` through the current critics and its
    /// parameter gradient (into the scratch), for the sample already drawn. Returns (loss,
    /// mean Q).
    fn actor_gradient(
        &mut self,
        batch: &TransitionBatch<'_>,
        temperature: f32,
        size: usize,
    ) -> Result<(f32, f32), SacError> {
        let Self {
            kind,
            config,
            input_dim,
            action_dim,
            actor,
            critics,
            scratch,
            ..
        } = self;
        let (kind, input_dim, action_dim) = (*kind, *input_dim, *action_dim);
        let parallel = config.parallel_update;
        let critic_count = critics.len();
        let outputs = kind.outputs();
        let policy_actions = &scratch.policy_actions;
        for_each_critic(
            parallel,
            critics.iter().zip(scratch.critics.iter_mut()),
            |(critic, critic_scratch)| {
                write_critic_input(
                    critic_scratch.workspace.input_mut(size),
                    batch.inputs,
                    policy_actions,
                    (input_dim, action_dim),
                    1.0,
                );
                critic.forward_prepared(&mut critic_scratch.workspace);
                critic_scratch.output_gradient.resize(size * outputs, 0.0);
            },
        );
        let batch_scale = 1.0 / size as f32;
        let mut q_sum = 0.0_f64;
        match kind {
            Critics::Minimum => {
                for i in 0..size {
                    // The first of equal minima, as torch.min picks it.
                    let mut chosen = 0;
                    let mut minimum = scratch.critics[0].workspace.output()[i];
                    for (index, critic_scratch) in scratch.critics.iter().enumerate().skip(1) {
                        let value = critic_scratch.workspace.output()[i];
                        if value < minimum {
                            (chosen, minimum) = (index, value);
                        }
                    }
                    q_sum += f64::from(minimum);
                    for (index, critic_scratch) in scratch.critics.iter_mut().enumerate() {
                        critic_scratch.output_gradient[i] =
                            if index == chosen { -batch_scale } else { 0.0 };
                    }
                }
            }
            Critics::TruncatedQuantiles { .. } => {
                let scale = batch_scale / (critic_count * outputs) as f32;
                for critic_scratch in scratch.critics.iter_mut() {
                    q_sum += critic_scratch
                        .workspace
                        .output()
                        .iter()
                        .map(|&q| f64::from(q))
                        .sum::<f64>()
                        / (critic_count * outputs) as f64;
                    critic_scratch.output_gradient.fill(-scale);
                }
            }
        }
        let mean_q = (q_sum / size as f64) as f32;
        let mean_log_prob =
            (scratch.log_probs.iter().map(|&l| f64::from(l)).sum::<f64>() / size as f64) as f32;
        let actor_loss = temperature * mean_log_prob - mean_q;

        // dL/dy through the critics, summed over them.
        for_each_critic(
            parallel,
            critics.iter().zip(scratch.critics.iter_mut()),
            |(critic, critic_scratch)| {
                critic_scratch.input_gradient.resize(size * action_dim, 0.0);
                critic.backward(
                    &mut critic_scratch.workspace,
                    &critic_scratch.output_gradient,
                    None,
                    Some(InputGradient {
                        columns: input_dim..input_dim + action_dim,
                        values: &mut critic_scratch.input_gradient,
                    }),
                );
            },
        );
        // Summed in critic order, so the threads change nothing.
        scratch.action_gradient.clear();
        scratch.action_gradient.resize(size * action_dim, 0.0);
        for critic_scratch in &scratch.critics {
            for (total, &part) in scratch
                .action_gradient
                .iter_mut()
                .zip(&critic_scratch.input_gradient)
            {
                *total += part;
            }
        }
        // Back through y = tanh(mean + std * noise) and log pi to [mean, log_std].
        let output = scratch.actor.output();
        scratch.actor_output_gradient.resize(output.len(), 0.0);
        let log_prob_scale = temperature * batch_scale;
        for ((gradient_row, output_row), (actions, (noise, action_gradient))) in scratch
            .actor_output_gradient
            .chunks_exact_mut(2 * action_dim)
            .zip(output.chunks_exact(2 * action_dim))
            .zip(
                scratch.policy_actions.chunks_exact(action_dim).zip(
                    scratch
                        .noise
                        .chunks_exact(action_dim)
                        .zip(scratch.action_gradient.chunks_exact(action_dim)),
                ),
            )
        {
            let (mean_gradient, log_std_gradient) = gradient_row.split_at_mut(action_dim);
            for j in 0..action_dim {
                let y = actions[j];
                let one_minus_square = 1.0 - y * y;
                // d/du of -ln(1 - tanh(u)^2 + eps), and of Q through dy/du = 1 - y^2.
                let through_u = log_prob_scale * 2.0 * y * one_minus_square
                    / (one_minus_square + TANH_LOG_EPSILON)
                    + action_gradient[j] * one_minus_square;
                mean_gradient[j] = through_u;
                let raw_log_std = output_row[action_dim + j];
                // The clamp passes gradient only inside its range.
                log_std_gradient[j] = if (LOG_STD_MIN..=LOG_STD_MAX).contains(&raw_log_std) {
                    through_u * raw_log_std.exp() * noise[j] - log_prob_scale
                } else {
                    0.0
                };
            }
        }
        actor.backward(
            &mut scratch.actor,
            &scratch.actor_output_gradient,
            Some(&mut scratch.actor_gradient),
            None,
        );
        if !actor_loss.is_finite() {
            return Err(SacError::NonFinite { what: "actor loss" });
        }
        if !nn::all_finite(&scratch.actor_gradient) {
            return Err(SacError::NonFinite {
                what: "actor gradient",
            });
        }
        Ok((actor_loss, mean_q))
    }

    fn prefix(&self) -> &'static str {
        self.name
    }
}

/// `y = tanh(mean + exp(clamp(log_std)) * noise)` and `log pi(y)` for each row of `output`
/// (`batch x [mean, log_std]`), into `actions` (`batch x action_dim`) and `log_probs` (`batch`).
fn sample_squashed(
    output: &[f32],
    noise: &[f32],
    action_dim: usize,
    actions: &mut Vec<f32>,
    log_probs: &mut Vec<f32>,
) {
    actions.clear();
    log_probs.clear();
    for (row, noise) in output
        .chunks_exact(2 * action_dim)
        .zip(noise.chunks_exact(action_dim))
    {
        let (means, log_stds) = row.split_at(action_dim);
        let mut log_prob = 0.0_f32;
        for ((&mean, &raw_log_std), &noise) in means.iter().zip(log_stds).zip(noise) {
            let log_std = raw_log_std.clamp(LOG_STD_MIN, LOG_STD_MAX);
            let y = (mean + log_std.exp() * noise).tanh();
            log_prob += -0.5 * noise * noise
                - log_std
                - HALF_LN_TWO_PI
                - (1.0 - y * y + TANH_LOG_EPSILON).ln();
            actions.push(y);
        }
        log_probs.push(log_prob);
    }
}

/// Runs `work` on every item, on the thread pool's threads when `parallel`, and returns the
/// results in order. The work is independent per critic, so the order changes nothing.
/// Persistent pool threads, not a thread spawned per call: on AMX a new thread's first tile
/// instruction makes Linux allocate its tile state, a cost paid at every update otherwise.
fn for_each_critic<T: Send, R: Send>(
    parallel: bool,
    items: impl Iterator<Item = T>,
    work: impl Fn(T) -> R + Sync + Send,
) -> Vec<R> {
    use rayon::prelude::*;
    if !parallel {
        return items.map(work).collect();
    }
    let items: Vec<T> = items.collect();
    items.into_par_iter().with_min_len(1).map(work).collect()
}

impl Agent for SoftActorCritic {
    fn actor(&self) -> ActorView<'_> {
        ActorView {
            network: &self.actor,
            head: ActorHead::SquashedGaussian,
            max_action: self.config.max_action,
        }
    }

    fn exploration(&self) -> Exploration {
        Exploration::SamplePolicy {
            noise_correlation: self.config.noise_correlation,
        }
    }

    fn update(
        &mut self,
        batch: &TransitionBatch<'_>,
        rng: &mut ChaCha8Rng,
    ) -> Result<Statistics, AgentError> {
        let stats = self.update_with_rng(batch, rng)?;
        Ok(STATISTICS
            .into_iter()
            .zip([
                stats.critic_loss,
                stats.actor_loss,
                stats.mean_q,
                stats.temperature,
                stats.temperature_loss,
                stats.entropy,
            ])
            .collect())
    }

    fn statistic_names(&self) -> &'static [&'static str] {
        &STATISTICS
    }

    /// Targets follow after every update, so a cycle ends with nothing left to do.
    fn end_cycle(&mut self) {}

    fn goal_values<'a>(&'a self, policy: &'a Policy) -> GoalValues<'a> {
        GoalValues::new(
            &self.actor,
            ActorHead::SquashedGaussian,
            &self.critics,
            policy,
        )
    }

    fn set_kernel(&mut self, kernel: Kernel) -> Result<(), AgentError> {
        let networks = std::iter::once(&mut self.actor)
            .chain(self.critics.iter_mut())
            .chain(self.target_critics.iter_mut());
        for network in networks {
            network.set_kernel(kernel).map_err(SacError::from)?;
        }
        Ok(())
    }

    fn save_state(&self) -> ComponentState {
        let prefix = self.prefix();
        let temperature = self.temperature_optimizer.state();
        let mut state = ComponentState::new(
            &serde_json::json!({
                "actor_adam_step": self.actor_optimizer.state().step,
                "critic_adam_steps": self
                    .critic_optimizers
                    .iter()
                    .map(|optimizer| optimizer.state().step)
                    .collect::<Vec<_>>(),
                "log_temperature_adam_step": temperature.step,
            }),
            Vec::new(),
        );
        state.push(format!("{prefix}.actor"), self.actor.parameters());
        state.push_adam(
            &format!("{prefix}.actor_adam"),
            self.actor_optimizer.state(),
        );
        for (index, ((critic, target), optimizer)) in self
            .critics
            .iter()
            .zip(&self.target_critics)
            .zip(&self.critic_optimizers)
            .enumerate()
        {
            state.push(format!("{prefix}.critic_{index}"), critic.parameters());
            state.push_adam(&format!("{prefix}.critic_{index}_adam"), optimizer.state());
            state.push(
                format!("{prefix}.target_critic_{index}"),
                target.parameters(),
            );
        }
        state.push(format!("{prefix}.log_temperature"), &self.log_temperature);
        state.push_adam(&format!("{prefix}.log_temperature_adam"), temperature);
        state
    }

    fn load_state(&mut self, state: &ComponentState) -> Result<(), AgentError> {
        let prefix = self.prefix();
        let sized = |name: &str, count: usize| state.sized(&format!("{prefix}.{name}"), count);
        let adam = |name: &str, step: u64, count: usize| {
            state.adam(&format!("{prefix}.{name}_adam"), step, Some(count))
        };
        let critic_steps: Vec<u64> = state
            .meta
            .get("critic_adam_steps")
            .and_then(|steps| serde_json::from_value(steps.clone()).ok())
            .filter(|steps: &Vec<u64>| steps.len() == self.critics.len())
            .ok_or_else(|| StateError("critic_adam_steps".into()))?;
        // Read and check everything before changing anything.
        let actor_count = self.actor.parameter_count();
        let actor = sized("actor", actor_count)?;
        let actor_adam = adam("actor", state.count("actor_adam_step")?, actor_count)?;
        let mut critics = Vec::new();
        for (index, critic) in self.critics.iter().enumerate() {
            let count = critic.parameter_count();
            critics.push((
                sized(&format!("critic_{index}"), count)?,
                sized(&format!("target_critic_{index}"), count)?,
                adam(&format!("critic_{index}"), critic_steps[index], count)?,
            ));
        }
        let log_temperature = sized("log_temperature", 1)?;
        let temperature_adam = adam(
            "log_temperature",
            state.count("log_temperature_adam_step")?,
            1,
        )?;
        self.actor.parameters_mut().copy_from_slice(&actor);
        self.actor_optimizer
            .set_state(actor_adam)
            .map_err(SacError::from)?;
        for ((values, target_values, optimizer_state), ((critic, target), optimizer)) in
            critics.into_iter().zip(
                self.critics
                    .iter_mut()
                    .zip(self.target_critics.iter_mut())
                    .zip(self.critic_optimizers.iter_mut()),
            )
        {
            critic.parameters_mut().copy_from_slice(&values);
            target.parameters_mut().copy_from_slice(&target_values);
            optimizer
                .set_state(optimizer_state)
                .map_err(SacError::from)?;
        }
        self.log_temperature[0] = log_temperature[0];
        self.temperature_optimizer
            .set_state(temperature_adam)
            .map_err(SacError::from)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests;
