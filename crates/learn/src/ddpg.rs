//! DDPG as baselines' `her/ddpg.py` + `her/actor_critic.py` run it for HER.
//!
//! - Actor `pi(s) = max_u * tanh(MLP(s))`, critic `Q(s, a) = MLP([s, a / max_u])`, where `s` is
//!   the already-normalised `[observation, goal]` row; hidden layers ReLU (see [`crate::nn`]).
//! - Target networks start as copies of the online ones and follow them by polyak averaging,
//!   `target = polyak * target + (1 - polyak) * online`, once per cycle ([`Ddpg::update_target`]).
//! - One update on a batch: `y = clip(r + discount * mask * Q_target(s', pi_target(s')), low,
//!   high)`; critic loss `mean((y - Q(s, a))^2)` with `y` held fixed; actor loss
//!   `-mean(Q(s, pi(s))) + action_l2 * mean((pi(s) / max_u)^2)`.
//! - Both gradients come from the same batch and the *pre-update* critic; only then are both
//!   Adam steps applied (baselines evaluates both in one `sess.run`, then steps `Q_adam` and
//!   `pi_adam`).
//!
//! Deviations from baselines: the per-sample `bootstrap_mask` (all ones reproduces baselines,
//! whose Fetch episodes only time out); a non-finite loss or gradient is reported as an error
//! naming the network instead of silently training on NaN, and the update is then not applied.

use rand::Rng;
use serde::{Deserialize, Serialize};

pub use crate::agent::TransitionBatch;
use crate::agent::{
    ActorView, Agent, AgentError, BatchError, GoalValues, Statistics, write_critic_input,
};
use crate::nn::{
    self, Adam, AdamState, InputGradient, Kernel, Mlp, MlpWorkspace, NnError, OutputActivation,
};
use crate::policy::{ActorHead, Exploration, Policy};
use crate::state::ComponentState;
use rand_chacha::ChaCha8Rng;

/// Hyperparameters of the networks and optimisers. Defaults are baselines' HER values
/// (`her/experiment/config.py`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DdpgConfig {
    /// Hidden layer widths, for actor and critic alike (baselines: `layers` x `hidden`).
    pub hidden: Vec<usize>,
    /// Adam step size of the actor (`pi_lr`).
    pub actor_lr: f32,
    /// Adam step size of the critic (`Q_lr`).
    pub critic_lr: f32,
    /// Weight of the old target in polyak averaging (`polyak`), in [0, 1].
    pub polyak: f32,
    /// Weight of the action penalty `mean((pi / max_u)^2)` in the actor loss (`action_l2`).
    pub action_l2: f32,
    /// Largest action magnitude (`max_u`); the actor outputs `max_action * tanh(.)`.
    pub max_action: f32,
    /// Compute the critic's and the actor's gradients (and Adam steps) on two threads. The
    /// results are bit-identical to the sequential order; it only changes the speed.
    pub parallel_update: bool,
}

impl Default for DdpgConfig {
    fn default() -> Self {
        Self {
            hidden: vec![256, 256, 256],
            actor_lr: 1e-3,
            critic_lr: 1e-3,
            polyak: 0.95,
            action_l2: 1.0,
            max_action: 1.0,
            parallel_update: true,
        }
    }
}

/// A [`DdpgConfig`] value out of range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DdpgConfigError {
    /// `hidden` is empty or has a zero width.
    #[error("ddpg.hidden must list at least one non-zero layer width, got {0:?}")]
    Hidden(Vec<usize>),
    /// A learning rate or `max_action` that is not a positive finite number.
    #[error("ddpg.{field} must be positive and finite, got {value}")]
    NotPositive {
        /// The config field.
        field: &'static str,
        /// Its value.
        value: f32,
    },
    /// `polyak` outside [0, 1].
    #[error("ddpg.polyak must lie in [0, 1], got {0}")]
    Polyak(f32),
    /// `action_l2` negative or not finite.
    #[error("ddpg.action_l2 must be finite and >= 0, got {0}")]
    ActionL2(f32),
}

impl DdpgConfig {
    /// Checks every field; [`Ddpg::new`] calls it.
    pub fn validate(&self) -> Result<(), DdpgConfigError> {
        if self.hidden.is_empty() || self.hidden.contains(&0) {
            return Err(DdpgConfigError::Hidden(self.hidden.clone()));
        }
        for (field, value) in [
            ("actor_lr", self.actor_lr),
            ("critic_lr", self.critic_lr),
            ("max_action", self.max_action),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(DdpgConfigError::NotPositive { field, value });
            }
        }
        if !(0.0..=1.0).contains(&self.polyak) {
            return Err(DdpgConfigError::Polyak(self.polyak));
        }
        if !(self.action_l2.is_finite() && self.action_l2 >= 0.0) {
            return Err(DdpgConfigError::ActionL2(self.action_l2));
        }
        Ok(())
    }
}

/// The two trained networks, as named in errors and logs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Component {
    /// The policy network.
    Actor,
    /// The Q network.
    Critic,
}

impl std::fmt::Display for Component {
    fn fmt(&self, formatter: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        formatter.write_str(match self {
            Self::Actor => "actor",
            Self::Critic => "critic",
        })
    }
}

/// What went non-finite.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Quantity {
    /// The loss value.
    Loss,
    /// Some entry of the parameter gradient.
    Gradient,
}

impl std::fmt::Display for Quantity {
    fn fmt(&self, formatter: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        formatter.write_str(match self {
            Self::Loss => "loss",
            Self::Gradient => "gradient",
        })
    }
}

/// The four networks, for checkpoint access.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Network {
    /// Online policy.
    Actor,
    /// Online Q function.
    Critic,
    /// Polyak-averaged policy used in the TD target.
    TargetActor,
    /// Polyak-averaged Q function used in the TD target.
    TargetCritic,
}

/// Errors of [`Ddpg`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DdpgError {
    /// The configuration failed [`DdpgConfig::validate`].
    #[error(transparent)]
    Config(#[from] DdpgConfigError),
    /// A network could not be built or given state (sizes, lengths).
    #[error(transparent)]
    Network(#[from] NnError),
    /// `input_dim` or `action_dim` is zero.
    #[error("DDPG needs non-zero dimensions, got input_dim {input_dim}, action_dim {action_dim}")]
    Dimensions {
        /// Width of a normalised `[observation, goal]` row.
        input_dim: usize,
        /// Width of an action.
        action_dim: usize,
    },
    /// Training diverged: the update was not applied, parameters are those before it.
    #[error(
        "the {component} {quantity} became NaN or infinite; training diverged and the update was not applied"
    )]
    NonFinite {
        /// Which network.
        component: Component,
        /// Loss or gradient.
        quantity: Quantity,
    },
    /// A buffer whose length does not fit the others.
    #[error("{what} has {actual} values, expected {expected}")]
    Length {
        /// Which buffer.
        what: &'static str,
        /// What the dimensions imply.
        expected: usize,
        /// What was handed in.
        actual: usize,
    },
    /// A row-major buffer that is not a whole number of rows.
    #[error("{what} has {length} values, not a whole number of rows of {width}")]
    Rows {
        /// Which buffer.
        what: &'static str,
        /// Its length.
        length: usize,
        /// The row width the dimensions imply.
        width: usize,
    },
    /// An update batch whose fields do not fit each other or the dimensions.
    #[error("DDPG {0}")]
    Batch(#[from] BatchError),
    /// A discount outside [0, 1].
    #[error("discount must lie in [0, 1], got {0}")]
    Discount(f32),
    /// A TD-target clip range with `low > high` or NaN.
    #[error("TD target clip range must have low <= high and no NaN, got ({low}, {high})")]
    TargetClip {
        /// Lower bound.
        low: f32,
        /// Upper bound.
        high: f32,
    },
}

/// Losses of one update, measured before its Adam steps.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UpdateStats {
    /// `mean((y - Q(s, a))^2)`.
    pub critic_loss: f32,
    /// `-mean(Q(s, pi(s))) + action_l2 * mean((pi(s) / max_u)^2)`.
    pub actor_loss: f32,
    /// `mean(Q(s, pi(s)))`, the value baselines' `_grads` reports.
    pub mean_q: f32,
}

/// Everything a checkpoint needs to continue training.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DdpgSnapshot {
    /// Flat parameters of the online policy.
    pub actor: Vec<f32>,
    /// Flat parameters of the online Q function.
    pub critic: Vec<f32>,
    /// Flat parameters of the target policy.
    pub target_actor: Vec<f32>,
    /// Flat parameters of the target Q function.
    pub target_critic: Vec<f32>,
    /// Adam state of the actor.
    pub actor_optimizer: AdamState,
    /// Adam state of the critic.
    pub critic_optimizer: AdamState,
}

/// Activations kept between the forward and backward passes of one update.
#[derive(Debug, Clone)]
struct Workspaces {
    /// Online actor on `s` (its backward gives the actor gradient).
    actor: MlpWorkspace,
    /// Online critic on `(s, a / max_u)` (its backward gives the critic gradient).
    critic_batch_action: MlpWorkspace,
    /// Online critic on `(s, pi(s) / max_u)` (its backward gives `dQ/da` for the actor).
    critic_policy_action: MlpWorkspace,
    target_actor: MlpWorkspace,
    target_critic: MlpWorkspace,
    /// For [`Ddpg::act`] and [`Ddpg::q_values`], so they never disturb an update's state.
    inference_actor: MlpWorkspace,
    inference_critic: MlpWorkspace,
}

/// Per-update buffers, grown to the largest batch and reused.
#[derive(Debug, Clone, Default)]
struct UpdateBuffers {
    td_targets: Vec<f32>,
    critic_output_gradient: Vec<f32>,
    policy_q_gradient: Vec<f32>,
    action_gradient: Vec<f32>,
    actor_output_gradient: Vec<f32>,
    actor_gradient: Vec<f32>,
    critic_gradient: Vec<f32>,
}

/// DDPG agent: online and target actor and critic with their Adam optimisers.
#[derive(Debug, Clone)]
pub struct Ddpg {
    config: DdpgConfig,
    input_dim: usize,
    action_dim: usize,
    actor: Mlp,
    critic: Mlp,
    target_actor: Mlp,
    target_critic: Mlp,
    actor_optimizer: Adam,
    critic_optimizer: Adam,
    workspaces: Workspaces,
    buffers: UpdateBuffers,
}

impl Ddpg {
    /// Fresh networks for `input_dim`-wide normalised `[observation, goal]` rows and
    /// `action_dim`-wide actions. The actor is initialised first, then the critic, from `rng`;
    /// the targets are copies.
    pub fn new(
        config: &DdpgConfig,
        input_dim: usize,
        action_dim: usize,
        rng: &mut impl Rng,
    ) -> Result<Self, DdpgError> {
        config.validate()?;
        if input_dim == 0 || action_dim == 0 {
            return Err(DdpgError::Dimensions {
                input_dim,
                action_dim,
            });
        }
        let layer_sizes = |input: usize, output: usize| {
            let mut sizes = Vec::with_capacity(config.hidden.len() + 2);
            sizes.push(input);
            sizes.extend_from_slice(&config.hidden);
            sizes.push(output);
            sizes
        };
        let actor = Mlp::new(
            &layer_sizes(input_dim, action_dim),
            OutputActivation::Tanh,
            rng,
        )?;
        let critic = Mlp::new(
            &layer_sizes(input_dim + action_dim, 1),
            OutputActivation::Identity,
            rng,
        )?;
        let workspaces = Workspaces {
            actor: actor.workspace(),
            critic_batch_action: critic.workspace(),
            // Differentiated in its input only (dQ/da for the actor).
            critic_policy_action: critic.inference_workspace(),
            target_actor: actor.inference_workspace(),
            target_critic: critic.inference_workspace(),
            inference_actor: actor.inference_workspace(),
            inference_critic: critic.inference_workspace(),
        };
        let buffers = UpdateBuffers {
            actor_gradient: vec![0.0; actor.parameter_count()],
            critic_gradient: vec![0.0; critic.parameter_count()],
            ..UpdateBuffers::default()
        };
        Ok(Self {
            config: config.clone(),
            input_dim,
            action_dim,
            actor_optimizer: Adam::new(actor.parameter_count(), config.actor_lr),
            critic_optimizer: Adam::new(critic.parameter_count(), config.critic_lr),
            target_actor: actor.clone(),
            target_critic: critic.clone(),
            actor,
            critic,
            workspaces,
            buffers,
        })
    }

    /// Runs all four networks' products on `kernel` (f32 unless set); changes nothing on error.
    pub fn set_kernel(&mut self, kernel: Kernel) -> Result<(), DdpgError> {
        for network in [
            &mut self.actor,
            &mut self.critic,
            &mut self.target_actor,
            &mut self.target_critic,
        ] {
            network.set_kernel(kernel)?;
        }
        Ok(())
    }

    /// The kernel the networks run on.
    pub fn kernel(&self) -> Kernel {
        self.actor.kernel()
    }

    /// The configuration this agent was built with.
    pub fn config(&self) -> &DdpgConfig {
        &self.config
    }

    /// Width of a normalised `[observation, goal]` row.
    pub fn input_dim(&self) -> usize {
        self.input_dim
    }

    /// Width of an action.
    pub fn action_dim(&self) -> usize {
        self.action_dim
    }

    /// The deterministic policy `max_action * tanh(MLP(s))` on a batch: `inputs` is
    /// `batch x input_dim` (batch inferred), `actions_out` `batch x action_dim`.
    pub fn act(&mut self, inputs: &[f32], actions_out: &mut [f32]) -> Result<(), DdpgError> {
        let batch = self.rows("inputs", inputs, self.input_dim)?;
        expect_length("actions_out", batch * self.action_dim, actions_out.len())?;
        let max_action = self.config.max_action;
        let squashed = self
            .actor
            .forward(inputs, &mut self.workspaces.inference_actor);
        for (action, &y) in actions_out.iter_mut().zip(squashed) {
            *action = max_action * y;
        }
        Ok(())
    }

    /// The online critic `Q(s, a)` on a batch: `inputs` `batch x input_dim`, `actions`
    /// `batch x action_dim`, `q_out` `batch`.
    pub fn q_values(
        &mut self,
        inputs: &[f32],
        actions: &[f32],
        q_out: &mut [f32],
    ) -> Result<(), DdpgError> {
        let batch = self.rows("inputs", inputs, self.input_dim)?;
        expect_length("actions", batch * self.action_dim, actions.len())?;
        expect_length("q_out", batch, q_out.len())?;
        let workspace = &mut self.workspaces.inference_critic;
        write_critic_input(
            workspace.input_mut(batch),
            inputs,
            actions,
            (self.input_dim, self.action_dim),
            self.config.max_action,
        );
        q_out.copy_from_slice(self.critic.forward_prepared(workspace));
        Ok(())
    }

    /// One DDPG update of actor and critic on `batch`; see the module docs. `target_clip` is
    /// `(low, high)` for the TD target (Fetch's -1/0 rewards: `(-1 / (1 - discount), 0)`).
    /// On error nothing has changed.
    pub fn update(
        &mut self,
        batch: &TransitionBatch<'_>,
        discount: f32,
        target_clip: (f32, f32),
    ) -> Result<UpdateStats, DdpgError> {
        let stats = self.compute_gradients(batch, discount, target_clip)?;
        let Self {
            config,
            actor,
            critic,
            actor_optimizer,
            critic_optimizer,
            buffers,
            ..
        } = self;
        let (critic_gradient, actor_gradient) = (&buffers.critic_gradient, &buffers.actor_gradient);
        let mut critic_step =
            move || critic_optimizer.step(&mut critic.parameters_mut(), critic_gradient);
        let mut actor_step =
            move || actor_optimizer.step(&mut actor.parameters_mut(), actor_gradient);
        if config.parallel_update {
            // On the thread pool's persistent threads (see compute_gradients).
            rayon::join(critic_step, actor_step);
        } else {
            critic_step();
            actor_step();
        }
        Ok(stats)
    }

    /// Moves the target networks towards the online ones by polyak averaging.
    pub fn update_target(&mut self) {
        let polyak = self.config.polyak;
        nn::polyak_average(
            &mut self.target_actor.parameters_mut(),
            self.actor.parameters(),
            polyak,
        );
        nn::polyak_average(
            &mut self.target_critic.parameters_mut(),
            self.critic.parameters(),
            polyak,
        );
    }

    /// Flat parameters of one network (layout: [`crate::nn`]).
    pub fn parameters(&self, network: Network) -> &[f32] {
        self.network(network).parameters()
    }

    /// Replaces one network's flat parameters.
    pub fn set_parameters(&mut self, network: Network, values: &[f32]) -> Result<(), DdpgError> {
        let what = network_name(network);
        let target = match network {
            Network::Actor => &mut self.actor,
            Network::Critic => &mut self.critic,
            Network::TargetActor => &mut self.target_actor,
            Network::TargetCritic => &mut self.target_critic,
        };
        expect_length(what, target.parameter_count(), values.len())?;
        target.parameters_mut().copy_from_slice(values);
        Ok(())
    }

    /// All parameters and optimiser states.
    pub fn snapshot(&self) -> DdpgSnapshot {
        DdpgSnapshot {
            actor: self.actor.parameters().to_vec(),
            critic: self.critic.parameters().to_vec(),
            target_actor: self.target_actor.parameters().to_vec(),
            target_critic: self.target_critic.parameters().to_vec(),
            actor_optimizer: self.actor_optimizer.state().clone(),
            critic_optimizer: self.critic_optimizer.state().clone(),
        }
    }

    /// Restores a [`Ddpg::snapshot`]. Every length is checked before anything changes.
    pub fn restore(&mut self, snapshot: &DdpgSnapshot) -> Result<(), DdpgError> {
        let actor_count = self.actor.parameter_count();
        let critic_count = self.critic.parameter_count();
        for (what, expected, actual) in [
            ("snapshot.actor", actor_count, snapshot.actor.len()),
            ("snapshot.critic", critic_count, snapshot.critic.len()),
            (
                "snapshot.target_actor",
                actor_count,
                snapshot.target_actor.len(),
            ),
            (
                "snapshot.target_critic",
                critic_count,
                snapshot.target_critic.len(),
            ),
            (
                "snapshot.actor_optimizer.first_moment",
                actor_count,
                snapshot.actor_optimizer.first_moment.len(),
            ),
            (
                "snapshot.actor_optimizer.second_moment",
                actor_count,
                snapshot.actor_optimizer.second_moment.len(),
            ),
            (
                "snapshot.critic_optimizer.first_moment",
                critic_count,
                snapshot.critic_optimizer.first_moment.len(),
            ),
            (
                "snapshot.critic_optimizer.second_moment",
                critic_count,
                snapshot.critic_optimizer.second_moment.len(),
            ),
        ] {
            expect_length(what, expected, actual)?;
        }
        self.actor.parameters_mut().copy_from_slice(&snapshot.actor);
        self.critic
            .parameters_mut()
            .copy_from_slice(&snapshot.critic);
        self.target_actor
            .parameters_mut()
            .copy_from_slice(&snapshot.target_actor);
        self.target_critic
            .parameters_mut()
            .copy_from_slice(&snapshot.target_critic);
        // Lengths were checked above, so these cannot fail half-way.
        self.actor_optimizer
            .set_state(snapshot.actor_optimizer.clone())?;
        self.critic_optimizer
            .set_state(snapshot.critic_optimizer.clone())?;
        Ok(())
    }

    fn network(&self, network: Network) -> &Mlp {
        match network {
            Network::Actor => &self.actor,
            Network::Critic => &self.critic,
            Network::TargetActor => &self.target_actor,
            Network::TargetCritic => &self.target_critic,
        }
    }

    fn rows(&self, what: &'static str, values: &[f32], width: usize) -> Result<usize, DdpgError> {
        if values.len().is_multiple_of(width) {
            Ok(values.len() / width)
        } else {
            Err(DdpgError::Rows {
                what,
                length: values.len(),
                width,
            })
        }
    }

    /// Losses of `batch` and both parameter gradients (into `buffers.critic_gradient` and
    /// `buffers.actor_gradient`), all from the current, pre-update networks.
    pub(crate) fn compute_gradients(
        &mut self,
        batch: &TransitionBatch<'_>,
        discount: f32,
        target_clip: (f32, f32),
    ) -> Result<UpdateStats, DdpgError> {
        let batch_size = self.check_batch(batch)?;
        if !(0.0..=1.0).contains(&discount) {
            return Err(DdpgError::Discount(discount));
        }
        let (clip_low, clip_high) = target_clip;
        if clip_low.is_nan() || clip_high.is_nan() || clip_low > clip_high {
            return Err(DdpgError::TargetClip {
                low: clip_low,
                high: clip_high,
            });
        }
        let Self {
            config,
            input_dim,
            action_dim,
            actor,
            critic,
            target_actor,
            target_critic,
            workspaces,
            buffers,
            ..
        } = self;
        let (input_dim, action_dim) = (*input_dim, *action_dim);
        let batch_scale = 1.0 / batch_size as f32;
        for buffer in [
            &mut buffers.td_targets,
            &mut buffers.critic_output_gradient,
            &mut buffers.policy_q_gradient,
        ] {
            buffer.resize(batch_size, 0.0);
        }
        for buffer in [
            &mut buffers.action_gradient,
            &mut buffers.actor_output_gradient,
        ] {
            buffer.resize(batch_size * action_dim, 0.0);
        }

        let UpdateBuffers {
            td_targets,
            critic_output_gradient,
            policy_q_gradient,
            action_gradient,
            actor_output_gradient,
            actor_gradient,
            critic_gradient,
        } = buffers;
        let Workspaces {
            actor: actor_workspace,
            critic_batch_action,
            critic_policy_action,
            target_actor: target_actor_workspace,
            target_critic: target_critic_workspace,
            ..
        } = workspaces;
        let (critic, actor, config) = (&*critic, &*actor, &*config);

        // The critic's and the actor's gradients read only the pre-update networks, so the two
        // halves are independent and, when `parallel_update` is on, run on two cores. The
        // arithmetic is the same either way (bit for bit: no reduction crosses the halves).
        let mut critic_half = move || -> f32 {
            // TD target from the target networks. The actor's tanh output is already
            // pi / max_u, which is what the critic takes.
            let next_policy = target_actor.forward(batch.next_inputs, target_actor_workspace);
            write_critic_input(
                target_critic_workspace.input_mut(batch_size),
                batch.next_inputs,
                next_policy,
                (input_dim, action_dim),
                1.0,
            );
            let next_q = target_critic.forward_prepared(target_critic_workspace);
            for (((target, &reward), &mask), &q) in td_targets
                .iter_mut()
                .zip(batch.rewards)
                .zip(batch.bootstrap_mask)
                .zip(next_q)
            {
                // clamp, unlike max/min, keeps a NaN visible.
                *target = (reward + discount * mask * q).clamp(clip_low, clip_high);
            }

            // Critic: mean squared TD error on the batch's actions; the target is a constant.
            write_critic_input(
                critic_batch_action.input_mut(batch_size),
                batch.inputs,
                batch.actions,
                (input_dim, action_dim),
                config.max_action,
            );
            let q = critic.forward_prepared(critic_batch_action);
            let mut squared_error_sum = 0.0_f64;
            for ((gradient, &q), &target) in critic_output_gradient
                .iter_mut()
                .zip(q)
                .zip(td_targets.iter())
            {
                let error = q - target;
                squared_error_sum += f64::from(error * error);
                *gradient = 2.0 * error * batch_scale;
            }
            critic.backward(
                critic_batch_action,
                critic_output_gradient,
                Some(critic_gradient),
                None,
            );
            (squared_error_sum / batch_size as f64) as f32
        };

        let mut actor_half = move || -> (f32, f32) {
            // Actor: through the same, not yet updated critic.
            let policy = actor.forward(batch.inputs, actor_workspace);
            write_critic_input(
                critic_policy_action.input_mut(batch_size),
                batch.inputs,
                policy,
                (input_dim, action_dim),
                1.0,
            );
            let policy_q = critic.forward_prepared(critic_policy_action);
            let mean_q =
                (policy_q.iter().map(|&q| f64::from(q)).sum::<f64>() / batch_size as f64) as f32;
            let squared_action_sum: f64 = policy.iter().map(|&y| f64::from(y * y)).sum();
            let action_count = (batch_size * action_dim) as f32;
            let actor_loss =
                -mean_q + config.action_l2 * (squared_action_sum / f64::from(action_count)) as f32;
            // d(-mean Q)/dQ_i = -1/batch; only dQ/d(action columns) is needed, not the critic's
            // parameter gradient.
            policy_q_gradient.fill(-batch_scale);
            critic.backward(
                critic_policy_action,
                policy_q_gradient,
                None,
                Some(InputGradient {
                    columns: input_dim..input_dim + action_dim,
                    values: action_gradient,
                }),
            );
            // The actor network's output y = tanh(.) is pi / max_u, the critic's action input,
            // and the penalty is action_l2 * mean(y^2).
            let penalty_scale = 2.0 * config.action_l2 / action_count;
            for ((gradient, &through_critic), &y) in actor_output_gradient
                .iter_mut()
                .zip(action_gradient.iter())
                .zip(actor_workspace.output())
            {
                *gradient = through_critic + penalty_scale * y;
            }
            actor.backward(
                actor_workspace,
                actor_output_gradient,
                Some(actor_gradient),
                None,
            );
            (actor_loss, mean_q)
        };

        let (critic_loss, (actor_loss, mean_q)) = if config.parallel_update {
            // Persistent pool threads, not a thread spawned per update: on AMX a new thread's
            // first tile instruction makes Linux allocate its tile state, which cost the
            // two-thread update a third of its speed at batch 256.
            rayon::join(critic_half, actor_half)
        } else {
            (critic_half(), actor_half())
        };
        let (critic_gradient, actor_gradient) = (&buffers.critic_gradient, &buffers.actor_gradient);

        // Critic first: a NaN in the critic also poisons the actor's gradient.
        for (component, loss, gradient) in [
            (Component::Critic, critic_loss, critic_gradient),
            (Component::Actor, actor_loss, actor_gradient),
        ] {
            if !loss.is_finite() {
                return Err(DdpgError::NonFinite {
                    component,
                    quantity: Quantity::Loss,
                });
            }
            if !nn::all_finite(gradient) {
                return Err(DdpgError::NonFinite {
                    component,
                    quantity: Quantity::Gradient,
                });
            }
        }
        Ok(UpdateStats {
            critic_loss,
            actor_loss,
            mean_q,
        })
    }

    fn check_batch(&self, batch: &TransitionBatch<'_>) -> Result<usize, DdpgError> {
        Ok(batch.rows(self.input_dim, self.action_dim)?)
    }
}

fn network_name(network: Network) -> &'static str {
    match network {
        Network::Actor => "actor parameters",
        Network::Critic => "critic parameters",
        Network::TargetActor => "target actor parameters",
        Network::TargetCritic => "target critic parameters",
    }
}

fn expect_length(what: &'static str, expected: usize, actual: usize) -> Result<(), DdpgError> {
    if expected == actual {
        Ok(())
    } else {
        Err(DdpgError::Length {
            what,
            expected,
            actual,
        })
    }
}

impl Ddpg {
    /// The online actor as the policy deploys it.
    pub fn actor_view(&self) -> ActorView<'_> {
        ActorView {
            network: &self.actor,
            head: ActorHead::Deterministic,
            max_action: self.config.max_action,
        }
    }

    /// `Q(s, g, pi(s, g))` of the online actor and critic, on raw observations and goals
    /// normalised by `policy`.
    pub fn goal_values<'a>(&'a self, policy: &'a Policy) -> GoalValues<'a> {
        GoalValues::new(
            &self.actor,
            ActorHead::Deterministic,
            std::slice::from_ref(&self.critic),
            policy,
        )
    }
}

/// The checkpoint tensor names of [`DdpgSnapshot`]'s arrays, as checkpoints have always
/// named them (so runs from before the agent seam resume).
pub const DDPG_TENSORS: [&str; 8] = [
    "ddpg.actor",
    "ddpg.critic",
    "ddpg.target_actor",
    "ddpg.target_critic",
    "ddpg.actor_adam.first_moment",
    "ddpg.actor_adam.second_moment",
    "ddpg.critic_adam.first_moment",
    "ddpg.critic_adam.second_moment",
];

impl DdpgSnapshot {
    /// As named tensors (in [`DDPG_TENSORS`] order) and the two Adam step counts.
    pub fn to_state(&self) -> ComponentState {
        let mut state = ComponentState::new(
            &serde_json::json!({
                "actor_adam_step": self.actor_optimizer.step,
                "critic_adam_step": self.critic_optimizer.step,
            }),
            Vec::new(),
        );
        let [actor, critic, target_actor, target_critic, ..] = DDPG_TENSORS;
        state.push(actor, &self.actor);
        state.push(critic, &self.critic);
        state.push(target_actor, &self.target_actor);
        state.push(target_critic, &self.target_critic);
        state.push_adam(ACTOR_ADAM, &self.actor_optimizer);
        state.push_adam(CRITIC_ADAM, &self.critic_optimizer);
        state
    }

    /// The inverse of [`DdpgSnapshot::to_state`]; [`Ddpg::restore`] checks the lengths.
    pub fn from_state(state: &ComponentState) -> Result<Self, AgentError> {
        let tensor = |index: usize| state.tensor(DDPG_TENSORS[index]).map(<[f32]>::to_vec);
        Ok(Self {
            actor: tensor(0)?,
            critic: tensor(1)?,
            target_actor: tensor(2)?,
            target_critic: tensor(3)?,
            actor_optimizer: state.adam(ACTOR_ADAM, state.count("actor_adam_step")?, None)?,
            critic_optimizer: state.adam(CRITIC_ADAM, state.count("critic_adam_step")?, None)?,
        })
    }
}

/// The prefixes of the optimisers' moments in [`DDPG_TENSORS`].
const ACTOR_ADAM: &str = "ddpg.actor_adam";
const CRITIC_ADAM: &str = "ddpg.critic_adam";

impl From<DdpgError> for AgentError {
    fn from(error: DdpgError) -> Self {
        AgentError::backbone(error)
    }
}

/// DDPG + HER as the loop runs it: the update with the run's discount and TD clip, polyak
/// targets once per cycle, baselines' exploration.
#[derive(Debug, Clone)]
pub struct DdpgAgent {
    pub ddpg: Ddpg,
    pub discount: f32,
    /// `(low, high)` of the TD target.
    pub target_clip: (f32, f32),
    pub exploration: Exploration,
}

/// [`UpdateStats`]' fields, in order: the columns DDPG runs have always had.
const DDPG_STATISTICS: [&str; 3] = ["critic_loss", "actor_loss", "mean_q"];

impl Agent for DdpgAgent {
    fn actor(&self) -> ActorView<'_> {
        self.ddpg.actor_view()
    }

    fn exploration(&self) -> Exploration {
        self.exploration
    }

    fn update(
        &mut self,
        batch: &TransitionBatch<'_>,
        _rng: &mut ChaCha8Rng,
    ) -> Result<Statistics, AgentError> {
        let stats = self.ddpg.update(batch, self.discount, self.target_clip)?;
        Ok(DDPG_STATISTICS
            .into_iter()
            .zip([stats.critic_loss, stats.actor_loss, stats.mean_q])
            .collect())
    }

    fn statistic_names(&self) -> &'static [&'static str] {
        &DDPG_STATISTICS
    }

    fn end_cycle(&mut self) {
        self.ddpg.update_target();
    }

    fn goal_values<'a>(&'a self, policy: &'a Policy) -> GoalValues<'a> {
        self.ddpg.goal_values(policy)
    }

    fn set_kernel(&mut self, kernel: Kernel) -> Result<(), AgentError> {
        Ok(self.ddpg.set_kernel(kernel)?)
    }

    fn save_state(&self) -> ComponentState {
        self.ddpg.snapshot().to_state()
    }

    fn load_state(&mut self, state: &ComponentState) -> Result<(), AgentError> {
        Ok(self.ddpg.restore(&DdpgSnapshot::from_state(state)?)?)
    }
}

#[cfg(test)]
mod tests;
