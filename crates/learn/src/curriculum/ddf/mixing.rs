//! The env's goals mixed into a DDF curriculum as OMEGA mixes them (mrl
//! `CuriosityAlphaMixtureModule`): each episode keeps the env's own goal with probability alpha,
//! and alpha grows as the achieved goals come to cover the env's desired goals (two kernel
//! densities, [`crate::curriculum::density`]). Without it a curriculum never trains on the goals
//! it is evaluated on once its proposals have outgrown them.

use crate::curriculum::density::{KernelDensity, desired_goal_alpha};
use crate::replay::{EpisodeSource, ReplayBuffer, StateSample};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

/// OMEGA's constants (mrl's defaults, as `MegaConfig` names them) for the DDF's mixing.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EnvGoalMix {
    /// Achieved goals the achieved-goal density is fitted on (`mega.density_samples`).
    pub achieved_goal_samples: usize,
    /// Env goals the desired-goal density is fitted on (`mega.alpha_desired_goal_samples`).
    pub desired_goal_samples: usize,
    /// Gaussian kernel bandwidth on standardised goals (`mega.bandwidth`).
    pub bandwidth: f64,
    /// Added to each dimension's standard deviation (`mega.standardize_epsilon`).
    pub standardize_epsilon: f64,
    /// `alpha = 1 / max(beta + mean log p_dg - mean log p_ag, 1)` (`mega.alpha_beta`).
    pub beta: f64,
    /// Env steps between refits of both densities and alpha, checked after each cycle
    /// (`mega.alpha_refit_every`).
    pub refit_every: u64,
}

impl Default for EnvGoalMix {
    fn default() -> Self {
        Self {
            achieved_goal_samples: 10_000,
            desired_goal_samples: 1000,
            bandwidth: 0.1,
            standardize_epsilon: 1e-4,
            beta: -3.0,
            refit_every: 100,
        }
    }
}

impl EnvGoalMix {
    /// The first invalid field, as `(field, value, reason)`.
    pub(super) fn invalid_field(&self) -> Option<(&'static str, String, &'static str)> {
        if self.achieved_goal_samples == 0 {
            return Some((
                "env_goal_mix.achieved_goal_samples",
                "0".into(),
                "must be at least 1",
            ));
        }
        if self.desired_goal_samples == 0 {
            return Some((
                "env_goal_mix.desired_goal_samples",
                "0".into(),
                "must be at least 1",
            ));
        }
        if !(self.bandwidth.is_finite() && self.bandwidth > 0.0) {
            return Some((
                "env_goal_mix.bandwidth",
                self.bandwidth.to_string(),
                "must be > 0",
            ));
        }
        if !(self.standardize_epsilon.is_finite() && self.standardize_epsilon >= 0.0) {
            return Some((
                "env_goal_mix.standardize_epsilon",
                self.standardize_epsilon.to_string(),
                "must be >= 0",
            ));
        }
        if !self.beta.is_finite() {
            return Some(("env_goal_mix.beta", self.beta.to_string(), "must be finite"));
        }
        if self.refit_every == 0 {
            return Some(("env_goal_mix.refit_every", "0".into(), "must be at least 1"));
        }
        None
    }
}

/// What the mixing remembers between episodes (its scalars are checkpointed as
/// [`MixingSaved`], the env goals as a tensor).
#[derive(Debug, Default)]
pub(super) struct EnvGoalMixing {
    /// The env's own goal of each training episode, oldest first, as many as the buffer holds
    /// episodes (the buffer stores the goals trained on, proposals included).
    pub env_goals: VecDeque<Vec<f32>>,
    /// The probability of keeping the env's goal; 0 before the first fit (OMEGA's start).
    pub alpha: f64,
    pub next_refit_at: u64,
    samples: StateSample,
}

/// The mixing's checkpointed scalars.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct MixingSaved {
    pub alpha: f64,
    pub next_refit_at: u64,
}

impl EnvGoalMixing {
    pub fn new(config: &EnvGoalMix) -> Self {
        Self {
            next_refit_at: config.refit_every,
            ..Self::default()
        }
    }

    pub fn saved(&self) -> MixingSaved {
        MixingSaved {
            alpha: self.alpha,
            next_refit_at: self.next_refit_at,
        }
    }

    pub fn restore(&mut self, saved: MixingSaved, env_goals: VecDeque<Vec<f32>>) {
        self.alpha = saved.alpha;
        self.next_refit_at = saved.next_refit_at;
        self.env_goals = env_goals;
    }

    /// Remembers this episode's env goal, then draws whether to keep it (probability alpha).
    pub fn keep_env_goal(
        &mut self,
        desired_goal: &[f64],
        capacity_episodes: usize,
        rng: &mut ChaCha8Rng,
    ) -> bool {
        if self.env_goals.len() >= capacity_episodes {
            self.env_goals.pop_front();
        }
        self.env_goals
            .push_back(desired_goal.iter().map(|&v| v as f32).collect());
        rng.random::<f64>() < self.alpha
    }

    /// Refits both densities and alpha when due.
    pub fn after_cycle(
        &mut self,
        config: &EnvGoalMix,
        buffer: &ReplayBuffer,
        env_steps: u64,
        rng: &mut ChaCha8Rng,
    ) {
        if env_steps < self.next_refit_at {
            return;
        }
        while self.next_refit_at <= env_steps {
            self.next_refit_at += config.refit_every;
        }
        if buffer
            .sample_states(config.achieved_goal_samples, rng, &mut self.samples)
            .is_err()
        {
            return;
        }
        let achieved = KernelDensity::fit(
            self.samples.achieved_goals.clone(),
            self.samples.dims().goal_dim,
            config.bandwidth,
            config.standardize_epsilon,
        );
        if let Some(alpha) = desired_goal_alpha(
            &achieved,
            &self.env_goals,
            config.desired_goal_samples,
            config.beta,
            rng,
        ) {
            self.alpha = alpha;
        }
    }
}
