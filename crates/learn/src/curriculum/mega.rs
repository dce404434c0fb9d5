//! MEGA and OMEGA (Pitis et al. 2020, "Maximum Entropy Gain Exploration for Long Horizon
//! Multi-goal Reinforcement Learning") as the mrl library implements them
//! (`mrl/modules/curiosity.py`: `AchievedGoalCuriosity`, `DensityAchievedGoalCuriosity`,
//! `CuriosityAlphaMixtureModule`; `mrl/modules/density.py`: `RawKernelDensity`).
//!
//! MEGA, at each training episode's start: sample achieved goals from the whole buffer, score
//! each by the critic `Q(s0, g, pi(s0, g))` and by a Gaussian kernel density of the achieved
//! goals; among the candidates with `Q >= cutoff` take the least dense, else the highest-Q one.
//! The cutoff adapts to the recent intrinsic success rate (the training goal reached at least
//! once). OMEGA keeps the env's goal with probability alpha (unless its Q is below the cutoff),
//! alpha measuring how far the achieved goals are from covering the desired ones.
//!
//! Every constant is a [`MegaConfig`] field with mrl's default; where our loop differs from
//! mrl's (refits per cycle rather than per env step, our DDPG+HER backbone),
//! docs/implementation-notes.md says so.

use crate::agent::GoalValueScratch;
use crate::curriculum::density::desired_goal_alpha;
pub use crate::curriculum::density::{KernelDensity, omega_alpha};
use crate::curriculum::{CurriculumContext, EpisodeReport, GoalProposer};
use crate::replay::{EpisodeSource, ReplayBuffer, StateSample};
use crate::state::ComponentState;
use dynagoal_core::GoalObservation;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;
use std::time::Instant;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MegaConfig {
    /// Achieved goals sampled from the buffer and scored per episode (mrl
    /// `experiments/mega/commands_for_experiments.txt`: `--num_sampled_ags 100`; the class
    /// default `num_sampled_ags` is 500).
    pub candidates: usize,
    /// Achieved goals the density model is fitted on (`RawKernelDensity(samples=10000)` in
    /// `train_mega.py`).
    pub density_samples: usize,
    /// Gaussian kernel bandwidth on standardised goals (`train_mega.py --bandwidth 0.1`).
    pub bandwidth: f64,
    /// Added to each dimension's standard deviation when standardising (`density.py`:
    /// `np.std(...) + 1e-4`).
    pub standardize_epsilon: f64,
    /// Env steps between density refits, checked after each cycle (`train_mega.py`:
    /// `optimize_every=1` optimisation call, which `protoge_config` makes every env step; so
    /// every cycle here).
    pub density_refit_every: u64,
    /// The cutoff's start and ceiling (`continuous_off_policy.py`: `initial_cutoff = -3`).
    pub initial_cutoff: f64,
    /// The lowest cutoff is `-(1 - r^(f T)) / (1 - r)` with this `f` (`curiosity.py`:
    /// `max_steps * 0.8`) and `r = min(gamma, lowest_cutoff_discount_cap)`.
    pub lowest_cutoff_horizon_fraction: f64,
    /// `curiosity.py`: `r = min(gamma, 0.99)`.
    pub lowest_cutoff_discount_cap: f64,
    /// Recent intrinsic successes the cutoff adapts on (`curiosity.py`: `deque(maxlen=10)`).
    pub cutoff_window: usize,
    /// A full window's mean at or below this raises the cutoff (`cutoff_success_threshold[0]`
    /// = 0.3): easier goals.
    pub cutoff_raise_at: f64,
    /// A full window's mean at or above this lowers the cutoff (`cutoff_success_threshold[1]` =
    /// 0.7): harder goals allowed.
    pub cutoff_lower_at: f64,
    /// How far the cutoff moves per change (`curiosity.py`: 1).
    pub cutoff_step: f64,
    /// OMEGA: env steps between alpha refits, checked after each cycle
    /// (`CuriosityAlphaMixtureModule(optimize_every=100)` optimisation calls, one per env step).
    pub alpha_refit_every: u64,
    /// OMEGA: desired goals the desired-goal density is fitted on (`num_samples = 1000`).
    pub alpha_desired_goal_samples: usize,
    /// OMEGA: `alpha = 1 / max(beta + mean log p_dg - mean log p_ag, 1)`
    /// (`continuous_off_policy.py`: `curiosity_beta = -3`).
    pub alpha_beta: f64,
}

impl Default for MegaConfig {
    fn default() -> Self {
        Self {
            candidates: 100,
            density_samples: 10_000,
            bandwidth: 0.1,
            standardize_epsilon: 1e-4,
            density_refit_every: 1,
            initial_cutoff: -3.0,
            lowest_cutoff_horizon_fraction: 0.8,
            lowest_cutoff_discount_cap: 0.99,
            cutoff_window: 10,
            cutoff_raise_at: 0.3,
            cutoff_lower_at: 0.7,
            cutoff_step: 1.0,
            alpha_refit_every: 100,
            alpha_desired_goal_samples: 1000,
            alpha_beta: -3.0,
        }
    }
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum MegaConfigError {
    #[error("mega.{field} = {value}: {reason}")]
    Invalid {
        field: &'static str,
        value: String,
        reason: &'static str,
    },
}

impl MegaConfig {
    pub fn validate(&self) -> Result<(), MegaConfigError> {
        let check = |ok: bool, field, value: &dyn ToString, reason| {
            if ok {
                Ok(())
            } else {
                Err(MegaConfigError::Invalid {
                    field,
                    value: value.to_string(),
                    reason,
                })
            }
        };
        let positive = |value: f64| value.is_finite() && value > 0.0;
        check(
            self.candidates > 0,
            "candidates",
            &self.candidates,
            "must be at least 1",
        )?;
        check(
            self.density_samples > 0,
            "density_samples",
            &self.density_samples,
            "must be at least 1",
        )?;
        check(
            positive(self.bandwidth),
            "bandwidth",
            &self.bandwidth,
            "must be > 0",
        )?;
        check(
            self.standardize_epsilon.is_finite() && self.standardize_epsilon >= 0.0,
            "standardize_epsilon",
            &self.standardize_epsilon,
            "must be >= 0",
        )?;
        check(
            self.density_refit_every > 0,
            "density_refit_every",
            &self.density_refit_every,
            "must be at least 1",
        )?;
        check(
            self.initial_cutoff.is_finite(),
            "initial_cutoff",
            &self.initial_cutoff,
            "must be finite",
        )?;
        check(
            positive(self.lowest_cutoff_horizon_fraction),
            "lowest_cutoff_horizon_fraction",
            &self.lowest_cutoff_horizon_fraction,
            "must be > 0",
        )?;
        check(
            positive(self.lowest_cutoff_discount_cap) && self.lowest_cutoff_discount_cap <= 1.0,
            "lowest_cutoff_discount_cap",
            &self.lowest_cutoff_discount_cap,
            "must be in (0, 1]",
        )?;
        check(
            self.cutoff_window > 0,
            "cutoff_window",
            &self.cutoff_window,
            "must be at least 1",
        )?;
        check(
            (0.0..=1.0).contains(&self.cutoff_raise_at)
                && (0.0..=1.0).contains(&self.cutoff_lower_at)
                && self.cutoff_raise_at < self.cutoff_lower_at,
            "cutoff_raise_at",
            &format!(
                "{} (cutoff_lower_at = {})",
                self.cutoff_raise_at, self.cutoff_lower_at
            ),
            "needs 0 <= cutoff_raise_at < cutoff_lower_at <= 1",
        )?;
        check(
            positive(self.cutoff_step),
            "cutoff_step",
            &self.cutoff_step,
            "must be > 0",
        )?;
        check(
            self.alpha_refit_every > 0,
            "alpha_refit_every",
            &self.alpha_refit_every,
            "must be at least 1",
        )?;
        check(
            self.alpha_desired_goal_samples > 0,
            "alpha_desired_goal_samples",
            &self.alpha_desired_goal_samples,
            "must be at least 1",
        )?;
        check(
            self.alpha_beta.is_finite(),
            "alpha_beta",
            &self.alpha_beta,
            "must be finite",
        )
    }
}

/// mrl's self-adjusting Q cutoff (`AchievedGoalCuriosity`): candidates with `Q < value` are not
/// viable goals. It starts at (and never rises above) `initial_cutoff`; a full window of recent
/// intrinsic successes moves it down (mean >= `cutoff_lower_at`) or up (<= `cutoff_raise_at`) by
/// a step and clears the window. It never falls below `lower_bound`, which itself follows the
/// lowest candidate Q seen, but never below `floor = -(1 - r^(f T)) / (1 - r)`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Cutoff {
    pub value: f64,
    pub lower_bound: f64,
    pub floor: f64,
    window: VecDeque<bool>,
}

impl Cutoff {
    pub fn new(config: &MegaConfig, discount: f64, max_episode_steps: usize) -> Self {
        let horizon = max_episode_steps as f64 * config.lowest_cutoff_horizon_fraction;
        let floor = if discount < 1.0 {
            let r = discount.min(config.lowest_cutoff_discount_cap);
            -(1.0 - r.powf(horizon)) / (1.0 - r)
        } else {
            -horizon
        };
        let lower_bound = config.initial_cutoff.max(floor);
        Self {
            value: lower_bound,
            lower_bound,
            floor,
            window: VecDeque::with_capacity(config.cutoff_window),
        }
    }

    /// Remembers one episode's intrinsic success (the window keeps the most recent ones).
    pub fn record(&mut self, reached_once: bool, config: &MegaConfig) {
        if self.window.len() == config.cutoff_window {
            self.window.pop_front();
        }
        self.window.push_back(reached_once);
    }

    /// With a full window, follows the candidates' lowest Q and moves the cutoff.
    pub fn adapt(&mut self, lowest_candidate_q: f64, config: &MegaConfig) {
        if self.window.len() < config.cutoff_window {
            return;
        }
        self.lower_bound = self.floor.max(lowest_candidate_q.min(self.lower_bound));
        let success = self.window.iter().filter(|&&s| s).count() as f64 / self.window.len() as f64;
        if success >= config.cutoff_lower_at {
            self.value = self.lower_bound.max(self.value - config.cutoff_step);
            self.window.clear();
        } else if success <= config.cutoff_raise_at {
            self.value =
                (config.initial_cutoff.min(self.value + config.cutoff_step)).max(self.floor);
            self.window.clear();
        }
    }
}

/// MEGA's pick: the index of the least dense candidate among those with `Q >= cutoff`; when
/// none is viable, the highest-Q candidate (mrl scores non-viable ones `-1e-8 Q`). Ties go to
/// the first. `None` only without candidates.
pub fn choose_candidate(q_values: &[f32], log_densities: &[f64], cutoff: f64) -> Option<usize> {
    let viable = |i: &usize| f64::from(q_values[*i]) >= cutoff;
    let first_min = |best: Option<usize>, i: usize, key: &dyn Fn(usize) -> f64| match best {
        Some(b) if key(b) <= key(i) => Some(b),
        _ => Some(i),
    };
    let least_dense = (0..q_values.len())
        .filter(viable)
        .fold(None, |best, i| first_min(best, i, &|j| log_densities[j]));
    least_dense.or_else(|| {
        (0..q_values.len()).fold(None, |best, i| {
            first_min(best, i, &|j| -f64::from(q_values[j]))
        })
    })
}

/// MEGA or OMEGA.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Variant {
    Mega,
    Omega,
}

/// Counters behind the `mega_*` / `omega_*` columns of one epoch.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct EpochStats {
    proposals: u64,
    viable_fraction_sum: f64,
    no_viable: u64,
    chosen_q_sum: f64,
    chosen_log_density_sum: f64,
    /// OMEGA: episodes where the env's goal was kept.
    kept_env_goal: u64,
    propose_time_s: f64,
    refit_time_s: f64,
}

/// The checkpointed state besides the density's samples.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct SavedState {
    cutoff: Cutoff,
    alpha: f64,
    next_density_refit_at: u64,
    next_alpha_refit_at: u64,
    stats: EpochStats,
}

const DENSITY_SAMPLES: &str = "density.samples";
const ENV_GOALS: &str = "omega.env_goals";

/// What one scoring of candidates chose.
struct Choice {
    goal: Vec<f64>,
    q: f64,
    log_density: f64,
    viable_fraction: f64,
    /// OMEGA: Q of the env's own goal.
    env_goal_q: Option<f64>,
}

/// The MEGA / OMEGA proposer behind `--goals mega` and `--goals omega`.
pub struct MegaGoals {
    config: MegaConfig,
    variant: Variant,
    goal_dim: usize,
    cutoff: Cutoff,
    /// OMEGA's probability of keeping the env's goal; 0 before its first fit (mrl's start).
    alpha: f64,
    density: Option<KernelDensity>,
    /// OMEGA: the env's own goal of each training episode, oldest first, as many as the buffer
    /// holds episodes. The buffer stores the goals trained on (proposals included); alpha
    /// compares the achieved goals with the env's goals (mrl's `dg`, not its `bg`).
    env_goals: VecDeque<Vec<f32>>,
    next_density_refit_at: u64,
    next_alpha_refit_at: u64,
    stats: EpochStats,
    candidates: StateSample,
    observations: Vec<f32>,
    /// The initial achieved goal, once per row (an input where the policy takes it).
    initial_achieved: Vec<f32>,
    goals: Vec<f32>,
    q_values: Vec<f32>,
    log_densities: Vec<f64>,
    standardized: Vec<f64>,
    value_scratch: GoalValueScratch,
}

impl MegaGoals {
    pub fn new(
        config: MegaConfig,
        variant: Variant,
        goal_dim: usize,
        discount: f64,
        max_episode_steps: usize,
    ) -> Self {
        Self {
            cutoff: Cutoff::new(&config, discount, max_episode_steps),
            alpha: 0.0,
            density: None,
            env_goals: VecDeque::new(),
            next_density_refit_at: config.density_refit_every,
            next_alpha_refit_at: config.alpha_refit_every,
            config,
            variant,
            goal_dim,
            stats: EpochStats::default(),
            candidates: StateSample::default(),
            observations: Vec::new(),
            initial_achieved: Vec::new(),
            goals: Vec::new(),
            q_values: Vec::new(),
            log_densities: Vec::new(),
            standardized: Vec::new(),
            value_scratch: GoalValueScratch::default(),
        }
    }

    pub fn cutoff(&self) -> &Cutoff {
        &self.cutoff
    }
    pub fn alpha(&self) -> f64 {
        self.alpha
    }
    pub fn density(&self) -> Option<&KernelDensity> {
        self.density.as_ref()
    }

    /// Scores fresh candidates from `initial`; with `adapt`, moves the cutoff first (mrl adapts
    /// it on the candidates' Q before judging them). `None` before the first density fit.
    fn choose(
        &mut self,
        initial: &GoalObservation,
        context: &CurriculumContext<'_>,
        rng: &mut ChaCha8Rng,
        adapt: bool,
    ) -> Option<Choice> {
        let density = self.density.as_ref()?;
        let count = self.config.candidates;
        context
            .buffer
            .sample_states(count, rng, &mut self.candidates)
            .ok()?;
        let with_env_goal = self.variant == Variant::Omega;
        let rows = count + usize::from(with_env_goal);
        self.observations.clear();
        for _ in 0..rows {
            self.observations
                .extend(initial.observation.iter().map(|&v| v as f32));
        }
        self.initial_achieved.clear();
        for _ in 0..rows {
            self.initial_achieved
                .extend(initial.achieved_goal.iter().map(|&v| v as f32));
        }
        self.goals.clear();
        self.goals
            .extend_from_slice(&self.candidates.achieved_goals);
        if with_env_goal {
            self.goals
                .extend(initial.desired_goal.iter().map(|&v| v as f32));
        }
        context.goal_values.evaluate(
            &self.observations,
            &self.initial_achieved,
            &self.goals,
            &mut self.value_scratch,
            &mut self.q_values,
        );
        let candidate_q = &self.q_values[..count];
        if adapt {
            let lowest = candidate_q
                .iter()
                .map(|&q| f64::from(q))
                .fold(f64::INFINITY, f64::min);
            self.cutoff.adapt(lowest, &self.config);
        }
        self.log_densities.clear();
        for goal in self.candidates.achieved_goals.chunks_exact(self.goal_dim) {
            density.standardize(goal, &mut self.standardized);
            self.log_densities
                .push(density.log_density_standardized(&self.standardized));
        }
        let cutoff = self.cutoff.value;
        let pick = choose_candidate(candidate_q, &self.log_densities, cutoff)?;
        let viable = candidate_q
            .iter()
            .filter(|&&q| f64::from(q) >= cutoff)
            .count();
        let goal = self.candidates.achieved_goals[pick * self.goal_dim..][..self.goal_dim]
            .iter()
            .map(|&v| f64::from(v))
            .collect();
        Some(Choice {
            goal,
            q: f64::from(candidate_q[pick]),
            log_density: self.log_densities[pick],
            viable_fraction: viable as f64 / count as f64,
            env_goal_q: with_env_goal.then(|| f64::from(self.q_values[count])),
        })
    }

    /// Refits the achieved-goal density on fresh samples of the whole buffer.
    fn refit_density(&mut self, buffer: &ReplayBuffer, rng: &mut ChaCha8Rng) {
        if buffer
            .sample_states(self.config.density_samples, rng, &mut self.candidates)
            .is_err()
        {
            return;
        }
        self.density = Some(KernelDensity::fit(
            self.candidates.achieved_goals.clone(),
            self.goal_dim,
            self.config.bandwidth,
            self.config.standardize_epsilon,
        ));
    }

    /// OMEGA: sets alpha from a density of the env's desired goals (drawn from those of the
    /// episodes the buffer holds, standardised as the achieved-goal density) and the
    /// achieved-goal density, both at those goals.
    fn refit_alpha(&mut self, rng: &mut ChaCha8Rng) {
        let Some(achieved) = self.density.as_ref() else {
            return;
        };
        if let Some(alpha) = desired_goal_alpha(
            achieved,
            &self.env_goals,
            self.config.alpha_desired_goal_samples,
            self.config.alpha_beta,
            rng,
        ) {
            self.alpha = alpha;
        }
    }
}

impl GoalProposer for MegaGoals {
    fn propose(
        &mut self,
        initial: &GoalObservation,
        context: &CurriculumContext<'_>,
        rng: &mut ChaCha8Rng,
    ) -> Option<Vec<f64>> {
        let start = Instant::now();
        if self.variant == Variant::Omega {
            if self.env_goals.len() >= context.buffer.capacity_episodes() {
                self.env_goals.pop_front();
            }
            self.env_goals
                .push_back(initial.desired_goal.iter().map(|&v| v as f32).collect());
        }
        let choice = self.choose(initial, context, rng, true);
        let result = choice.and_then(|choice| {
            if let Some(env_goal_q) = choice.env_goal_q {
                // OMEGA (mrl: replace when U > alpha or the env goal's Q is below the cutoff).
                let replace = rng.random::<f64>() > self.alpha || env_goal_q < self.cutoff.value;
                if !replace {
                    self.stats.kept_env_goal += 1;
                    return None;
                }
            }
            self.stats.proposals += 1;
            self.stats.viable_fraction_sum += choice.viable_fraction;
            self.stats.no_viable += u64::from(choice.viable_fraction == 0.0);
            self.stats.chosen_q_sum += choice.q;
            self.stats.chosen_log_density_sum += choice.log_density;
            Some(choice.goal)
        });
        self.stats.propose_time_s += start.elapsed().as_secs_f64();
        result
    }

    fn after_cycle(&mut self, context: &CurriculumContext<'_>, rng: &mut ChaCha8Rng) {
        let start = Instant::now();
        if context.env_steps >= self.next_density_refit_at {
            self.refit_density(context.buffer, rng);
            while self.next_density_refit_at <= context.env_steps {
                self.next_density_refit_at += self.config.density_refit_every;
            }
        }
        if self.variant == Variant::Omega && context.env_steps >= self.next_alpha_refit_at {
            self.refit_alpha(rng);
            while self.next_alpha_refit_at <= context.env_steps {
                self.next_alpha_refit_at += self.config.alpha_refit_every;
            }
        }
        self.stats.refit_time_s += start.elapsed().as_secs_f64();
    }

    fn record_outcome(&mut self, report: &EpisodeReport) {
        // mrl counts every training episode, whatever its goal's source.
        self.cutoff.record(report.reached_once, &self.config);
    }

    fn snapshot(
        &mut self,
        initial: &GoalObservation,
        context: &CurriculumContext<'_>,
        count: usize,
        rng: &mut ChaCha8Rng,
    ) -> Vec<Vec<f64>> {
        (0..count)
            .filter_map(|_| self.choose(initial, context, rng, false))
            .map(|choice| choice.goal)
            .collect()
    }

    fn save_state(&self) -> ComponentState {
        let saved = SavedState {
            cutoff: self.cutoff.clone(),
            alpha: self.alpha,
            next_density_refit_at: self.next_density_refit_at,
            next_alpha_refit_at: self.next_alpha_refit_at,
            stats: self.stats.clone(),
        };
        let mut tensors: Vec<(String, Vec<f32>)> = self
            .density
            .iter()
            .map(|density| (DENSITY_SAMPLES.to_string(), density.samples().to_vec()))
            .collect();
        if self.variant == Variant::Omega {
            tensors.push((
                ENV_GOALS.to_string(),
                self.env_goals.iter().flatten().copied().collect(),
            ));
        }
        ComponentState::new(&saved, tensors)
    }

    fn load_state(&mut self, state: ComponentState) -> Result<(), String> {
        let saved: SavedState = state.meta("MEGA state").map_err(|e| e.to_string())?;
        let tensor = |name: &str| state.find(name).map(<[f32]>::to_vec);
        let env_goals = tensor(ENV_GOALS).unwrap_or_default();
        if !env_goals.len().is_multiple_of(self.goal_dim) {
            return Err(format!(
                "OMEGA state: {} env goal values for {}-D goals",
                env_goals.len(),
                self.goal_dim
            ));
        }
        self.env_goals = env_goals
            .chunks_exact(self.goal_dim)
            .map(<[f32]>::to_vec)
            .collect();
        self.density = match tensor(DENSITY_SAMPLES) {
            None => None,
            Some(samples) if samples.is_empty() || !samples.len().is_multiple_of(self.goal_dim) => {
                return Err(format!(
                    "MEGA state: {} density samples for {}-D goals",
                    samples.len(),
                    self.goal_dim
                ));
            }
            Some(samples) => Some(KernelDensity::fit(
                samples,
                self.goal_dim,
                self.config.bandwidth,
                self.config.standardize_epsilon,
            )),
        };
        self.cutoff = saved.cutoff;
        self.alpha = saved.alpha;
        self.next_density_refit_at = saved.next_density_refit_at;
        self.next_alpha_refit_at = saved.next_alpha_refit_at;
        self.stats = saved.stats;
        Ok(())
    }

    fn take_epoch_metrics(&mut self) -> Vec<(String, f64)> {
        let stats = std::mem::take(&mut self.stats);
        let per_proposal = |sum: f64| {
            if stats.proposals == 0 {
                f64::NAN
            } else {
                sum / stats.proposals as f64
            }
        };
        let mut metrics = vec![
            ("mega_cutoff".to_string(), self.cutoff.value),
            (
                "mega_cutoff_lower_bound".to_string(),
                self.cutoff.lower_bound,
            ),
            (
                "mega_viable_fraction".to_string(),
                per_proposal(stats.viable_fraction_sum),
            ),
            (
                "mega_no_viable_share".to_string(),
                per_proposal(stats.no_viable as f64),
            ),
            (
                "mega_chosen_q".to_string(),
                per_proposal(stats.chosen_q_sum),
            ),
            (
                "mega_chosen_log_density".to_string(),
                per_proposal(stats.chosen_log_density_sum),
            ),
        ];
        if self.variant == Variant::Omega {
            let decided = stats.proposals + stats.kept_env_goal;
            metrics.push(("omega_alpha".to_string(), self.alpha));
            metrics.push((
                "omega_kept_env_goal".to_string(),
                if decided == 0 {
                    f64::NAN
                } else {
                    stats.kept_env_goal as f64 / decided as f64
                },
            ));
        }
        metrics.push(("mega_propose_time_s".to_string(), stats.propose_time_s));
        metrics.push(("mega_refit_time_s".to_string(), stats.refit_time_s));
        metrics
    }
}

#[cfg(test)]
mod tests;
