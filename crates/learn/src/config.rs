//! The training configuration: one typed tree, one `Default` (the OpenAI-baselines HER recipe
//! with one worker), `deny_unknown_fields` everywhere, validated once into a [`ResolvedConfig`]
//! that is saved in every run directory.

use crate::coverage::CoverageConfig;
use crate::curriculum::SnapshotConfig;
use crate::curriculum::ddf::{DdfConfig, DistanceBins};
use crate::curriculum::mega::MegaConfig;
use crate::ddpg::DdpgConfig;
use crate::nn::{Kernel, KernelChoice};
use crate::policy::PolicyInput;
use crate::replay::Relabel;
use crate::sac::{SacConfig, TqcConfig};
use dynagoal_core::{EnvKwargs, EnvSpec};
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

    /// One line, without a final stop, for a user choosing one (`--algo`'s help).
    pub fn description(self) -> &'static str {
        match self {
            Algorithm::Ddpg => "DDPG + HER as in OpenAI baselines (the paper's backbone)",
            Algorithm::Sac => "Soft actor-critic with twin critics and a tuned temperature",
            Algorithm::Tqc => "Truncated quantile critics on SAC's actor (rl-zoo's Fetch backbone)",
        }
    }
}

/// The backbone a name names (`--algo`, `dynagoal.train(algo=...)`): one list, [`Algorithm::ALL`].
impl std::str::FromStr for Algorithm {
    type Err = UnknownName;

    fn from_str(name: &str) -> Result<Self, UnknownName> {
        UnknownName::find("algorithm", name, &Self::ALL, |algo| algo.name())
    }
}

/// A name that names nothing in its list (`--goals omegaa`, `goals="omegaa"`), with the list.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("unknown {what} {name:?}; {what}s: {}", known.join(", "))]
pub struct UnknownName {
    pub what: &'static str,
    pub name: String,
    pub known: Vec<&'static str>,
}

impl UnknownName {
    /// The item of `all` called `name`, or the error listing their names.
    fn find<T: Copy>(
        what: &'static str,
        name: &str,
        all: &[T],
        name_of: impl Fn(T) -> &'static str,
    ) -> Result<T, UnknownName> {
        all.iter()
            .copied()
            .find(|item| name_of(*item) == name)
            .ok_or_else(|| UnknownName {
                what,
                name: name.to_string(),
                known: all.iter().map(|item| name_of(*item)).collect(),
            })
    }
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainConfig {
    /// DDPG's networks and optimisers (`agent.algo = "ddpg"`).
    pub ddpg: DdpgConfig,
    /// SAC's networks, optimisers and temperature; TQC's too (`agent.algo = "sac"` or `"tqc"`).
    pub sac: SacConfig,
    /// TQC's quantile critics (`agent.algo = "tqc"`).
    pub tqc: TqcConfig,
    pub agent: AgentConfig,
    pub replay: ReplayConfig,
    pub schedule: ScheduleConfig,
    /// The DDF goal generator (`--goals ddf` only).
    pub ddf: DdfConfig,
    /// MEGA and OMEGA (`--goals mega`, `--goals omega` only).
    pub mega: MegaConfig,
    /// Goal snapshots (`goals.csv`), for every goal source.
    pub snapshots: SnapshotConfig,
    /// The per-epoch coverage evaluation on mazes (`coverage.csv`, the `coverage` columns).
    pub coverage: CoverageConfig,
    /// Gymnasium's env keyword arguments (`[env]`, `--env-kwargs`): the env is built from the
    /// id and these, so a resumed, evaluated or swept run rebuilds the same env.
    pub env: EnvKwargs,
    /// How the networks compute.
    pub nn: NnConfig,
}

/// The neural-network kernels, for every network (actor, critic, targets, DDF classifier).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NnConfig {
    /// `auto` (AMX bf16 where the CPU and OS allow it, else f32), `f32`, `amx_bf16`, or
    /// `amx_bf16_f32_first_layer` (AMX with each network's first forward product in f32). The
    /// binary's `DYNAGOAL_NN_KERNEL` environment variable overrides it.
    pub kernel: KernelChoice,
}

/// How the TD discount is chosen.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Discount {
    /// `1 - 1/T` for episodes of T steps (baselines' `gamma = 1 - 1/T`: 0.98 for Fetch).
    FromHorizon,
    Fixed(f64),
}

/// How many agent updates a cycle runs.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum UpdateCount {
    /// `updates_per_cycle` every cycle, however many env steps its episodes took (baselines'
    /// `n_batches`).
    #[default]
    Fixed,
    /// `updates_per_cycle` for a cycle of full-length episodes, scaled by the share of those env
    /// steps that the cycle's episodes took (rounded, at least one): episodes that terminate
    /// early keep the update-to-data ratio, as stable-baselines3's updates per env step do.
    /// Without it, an Ant that flips after 30 steps would get 700 updates for 60 transitions.
    PerEnvStep,
}

impl UpdateCount {
    /// The updates for a cycle whose episodes took `env_steps` of a possible `full_steps`.
    pub fn updates(self, updates_per_cycle: usize, env_steps: usize, full_steps: usize) -> usize {
        match self {
            UpdateCount::Fixed => updates_per_cycle,
            UpdateCount::PerEnvStep => {
                // Integer rounding, half up: exact, where floats put 700 x 701 / 1400 below 350.5.
                let full_steps = full_steps.max(1);
                let scaled = updates_per_cycle * env_steps.min(full_steps);
                ((scaled + full_steps / 2) / full_steps).max(1)
            }
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AgentConfig {
    /// The backbone (`--algo`): `ddpg` (the default, the paper's), `sac` or `tqc`.
    pub algo: Algorithm,
    /// Transitions per gradient step.
    pub batch_size: usize,
    /// Gradient steps per cycle (baselines' `n_batches`); see `update_count`.
    pub updates_per_cycle: usize,
    /// Whether a cycle of shorter, terminated episodes runs fewer updates.
    pub update_count: UpdateCount,
    /// What the networks see of a goal observation: `observation_desired_goal` (baselines') or
    /// `observation_achieved_desired_goal` (every key, as stable-baselines3's
    /// `MultiInputPolicy`; AntMaze needs it, its observation lacks the Ant's x and y).
    pub policy_input: PolicyInput,
    pub discount: Discount,
    /// Clip TD targets to the returns the env's reward range allows (baselines' `clip_return`;
    /// stable-baselines3 has no such clip, and the `rl_zoo_*` presets turn it off).
    pub clip_target: bool,
    /// Std of the Gaussian exploration noise, in units of the action bound (`noise_eps`; DDPG
    /// only, SAC and TQC sample their policy).
    pub gaussian_noise: f32,
    /// Probability of replacing an action by a uniform random one (`random_eps`; DDPG only).
    pub random_action_probability: f64,
}

impl Default for AgentConfig {
    fn default() -> Self {
        Self {
            algo: Algorithm::Ddpg,
            batch_size: 256,
            updates_per_cycle: 40,
            update_count: UpdateCount::Fixed,
            policy_input: PolicyInput::ObservationDesiredGoal,
            discount: Discount::FromHorizon,
            clip_target: true,
            gaussian_noise: 0.2,
            random_action_probability: 0.3,
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ReplayConfig {
    pub capacity_transitions: usize,
    pub relabel: Relabel,
}

impl Default for ReplayConfig {
    fn default() -> Self {
        Self {
            capacity_transitions: 1_000_000,
            relabel: Relabel::Future { k: 4 },
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ScheduleConfig {
    pub epochs: usize,
    /// Cycles per epoch (baselines' `n_cycles`: 50, or 10 for FetchReach).
    pub cycles_per_epoch: usize,
    /// Training episodes collected per cycle (baselines: 2 per MPI worker).
    pub episodes_per_cycle: usize,
    /// Deterministic-policy episodes on the env's own goals after each epoch.
    pub eval_episodes: usize,
    /// Threads that step environments; results do not depend on it.
    pub rollout_threads: usize,
    /// Whether a cycle's episodes are collected before its updates or during the previous
    /// cycle's updates.
    pub rollouts: RolloutSchedule,
    /// Write a checkpoint every this many epochs (and at the end); none when absent.
    pub checkpoint_every: Option<std::num::NonZeroUsize>,
    /// Training episodes acted by the policy's mean action instead of exploring, recorded and
    /// learned from like the others (dynagoal's extension; off by default).
    pub mean_action_episodes: MeanActionEpisodes,
}

impl Default for ScheduleConfig {
    fn default() -> Self {
        Self {
            epochs: 50,
            cycles_per_epoch: 50,
            episodes_per_cycle: 2,
            eval_episodes: 10,
            rollout_threads: 2,
            rollouts: RolloutSchedule::Sequential,
            checkpoint_every: std::num::NonZeroUsize::new(1),
            mean_action_episodes: MeanActionEpisodes::Never,
        }
    }
}

/// Which training episodes act by the policy's mean action (`schedule.mean_action_episodes`).
/// A policy trained only on exploring rollouts may, acting by its mean, reach states those
/// rollouts never visit and hold still there (the AntMaze stall in docs/results.md): recording
/// some mean-action episodes puts those states and their outcome into the replay.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MeanActionEpisodes {
    /// Every training episode explores (OpenAI baselines, stable-baselines3).
    #[default]
    Never,
    /// Training episodes `every - 1`, `2 every - 1`, ... (counted from the run's first episode)
    /// act by the mean action: `{ every = 4 }` makes one in four.
    Every(std::num::NonZeroU64),
}

impl MeanActionEpisodes {
    /// Whether training episode `episode_index` (0-based over the whole run) acts by the mean.
    pub fn acts_by_mean(self, episode_index: u64) -> bool {
        match self {
            MeanActionEpisodes::Never => false,
            MeanActionEpisodes::Every(every) => (episode_index + 1).is_multiple_of(every.get()),
        }
    }
}

/// When training episodes are collected relative to the updates (`schedule.rollouts`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RolloutSchedule {
    /// OpenAI baselines' order: each cycle collects its episodes with the current policy, then
    /// updates; each phase has the machine to itself.
    #[default]
    Sequential,
    /// Cycle c's updates run while cycle c + 1's episodes are collected, on another thread,
    /// with the policy from before cycle c's updates (one cycle staler than `sequential`). An
    /// epoch's first cycle collects before it updates, so no episode is in flight at an epoch
    /// boundary and every epoch collects and updates as much as in `sequential`.
    Overlapped,
}

impl RolloutSchedule {
    pub fn name(self) -> &'static str {
        match self {
            RolloutSchedule::Sequential => "sequential",
            RolloutSchedule::Overlapped => "overlapped",
        }
    }
}

/// Where training goals come from (`--goals`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GoalSource {
    /// The environment's own random goals (the HER baseline).
    Env,
    /// The DDF goal generator (the paper's method).
    Ddf,
    /// MEGA (Pitis et al. 2020): the least dense achieved goal the critic deems reachable.
    Mega,
    /// OMEGA: MEGA mixed with the env's goals by the alpha rule of Pitis et al. 2020.
    Omega,
}

impl GoalSource {
    pub const ALL: [GoalSource; 4] = [
        GoalSource::Env,
        GoalSource::Ddf,
        GoalSource::Mega,
        GoalSource::Omega,
    ];

    pub fn name(self) -> &'static str {
        match self {
            GoalSource::Env => "env",
            GoalSource::Ddf => "ddf",
            GoalSource::Mega => "mega",
            GoalSource::Omega => "omega",
        }
    }

    /// One line, without a final stop, for a user choosing one (`--goals`' help).
    pub fn description(self) -> &'static str {
        match self {
            GoalSource::Env => "The env's own random goals (the HER baseline)",
            GoalSource::Ddf => {
                "Goals from the dynamical-distance goal generator (the paper's method)"
            }
            GoalSource::Mega => {
                "MEGA: the least dense achieved goal the critic deems reachable (Pitis et al. 2020)"
            }
            GoalSource::Omega => "OMEGA: MEGA mixed with the env's goals (Pitis et al. 2020)",
        }
    }
}

/// The goal source a name names (`--goals`, `dynagoal.train(goals=...)`): one list,
/// [`GoalSource::ALL`].
impl std::str::FromStr for GoalSource {
    type Err = UnknownName;

    fn from_str(name: &str) -> Result<Self, UnknownName> {
        UnknownName::find("goal source", name, &Self::ALL, |goals| goals.name())
    }
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ConfigError {
    #[error("{field} = {value}: {reason}")]
    Invalid {
        field: &'static str,
        value: String,
        reason: &'static str,
    },
    #[error("ddpg: {0}")]
    Ddpg(String),
    #[error(transparent)]
    Sac(#[from] crate::sac::SacError),
    #[error(transparent)]
    Ddf(#[from] crate::curriculum::ddf::DdfConfigError),
    #[error(transparent)]
    Mega(#[from] crate::curriculum::mega::MegaConfigError),
    #[error(transparent)]
    Kernel(#[from] crate::nn::NnError),
}

fn check(
    ok: bool,
    field: &'static str,
    value: impl ToString,
    reason: &'static str,
) -> Result<(), ConfigError> {
    if ok {
        Ok(())
    } else {
        Err(ConfigError::Invalid {
            field,
            value: value.to_string(),
            reason,
        })
    }
}

/// A validated config plus everything derived from it and the env, saved as `config.toml`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ResolvedConfig {
    pub env_id: String,
    pub goals: GoalSource,
    pub seed: u64,
    /// What reports and plots call this run's method (`--label`, e.g. a DDF variant's preset);
    /// its goal source when absent. Changes no result.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub label: Option<String>,
    pub config: TrainConfig,
    pub derived: Derived,
}

impl ResolvedConfig {
    /// What reports, plots and default run directories call this run's method: its label, else
    /// its goal source, followed by `+sac` / `+tqc` on those backbones (`env+tqc`), so runs of
    /// two backbones never pool.
    pub fn method(&self) -> String {
        match (&self.label, self.config.agent.algo) {
            (Some(label), _) => label.clone(),
            (None, Algorithm::Ddpg) => self.goals.name().to_string(),
            (None, algo) => format!("{}+{}", self.goals.name(), algo.name()),
        }
    }

    /// Settings a resumed run may change: how long it runs and how it uses the machine. None of
    /// them changes a run's results (`schedule.epochs` only bounds the training loop; thread
    /// counts are tested to give identical metrics), so a resumed run with other values
    /// continues exactly as an uninterrupted run with them would have. The names of the one
    /// table that also says how [`Self::same_run_as`] ignores each.
    pub const RESUME_SETTINGS: [&'static str; RESUME_TABLE.len()] = {
        let mut names = [""; RESUME_TABLE.len()];
        let mut index = 0;
        while index < names.len() {
            names[index] = RESUME_TABLE[index].0;
            index += 1;
        }
        names
    };

    /// Whether `other` is the same run up to the [`Self::RESUME_SETTINGS`] and the kernel the
    /// run moved to (see [`Self::kernel_on_resume`]): a checkpoint written before a move
    /// belongs to the run continued after it.
    pub fn same_run_as(&self, other: &ResolvedConfig) -> bool {
        let mut other = other.clone();
        other.derived.nn_kernel = self.derived.nn_kernel;
        other.derived.nn_kernel_fallback = self.derived.nn_kernel_fallback.clone();
        for (_, copy) in RESUME_TABLE {
            copy(&mut other, self);
        }
        *self == other
    }
}

/// Copies one resume-safe setting from the second config into the first.
type CopySetting = fn(&mut ResolvedConfig, &ResolvedConfig);

/// Each setting a resumed run may change, with how to copy it from one config into another.
const RESUME_TABLE: [(&str, CopySetting); 5] = [
    ("schedule.epochs", |to, from| {
        to.config.schedule.epochs = from.config.schedule.epochs;
    }),
    ("schedule.rollout_threads", |to, from| {
        to.config.schedule.rollout_threads = from.config.schedule.rollout_threads;
    }),
    ("schedule.checkpoint_every", |to, from| {
        to.config.schedule.checkpoint_every = from.config.schedule.checkpoint_every;
    }),
    ("ddpg.parallel_update", |to, from| {
        to.config.ddpg.parallel_update = from.config.ddpg.parallel_update;
    }),
    ("sac.parallel_update", |to, from| {
        to.config.sac.parallel_update = from.config.sac.parallel_update;
    }),
];

/// What resuming a run does with the kernel it recorded, on a machine where that kernel is or
/// is not `available`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum KernelOnResume {
    /// The recorded kernel runs here: keep it, so the run continues exactly.
    Keep,
    /// The run recorded a bf16 kernel that cannot run here, and its `nn.kernel` is `auto`
    /// (which asks for the fastest kernel the machine has): continue on f32. From here on its
    /// results differ from a continuation where the kernel runs, as any run's do across CPUs.
    FallBackToF32 { recorded: Kernel, reason: String },
    /// The run asked for a bf16 kernel by name, which cannot run here.
    Refuse { recorded: Kernel, reason: String },
}

impl ResolvedConfig {
    /// Decides [`KernelOnResume`] for this run given whether its recorded kernel is
    /// `available` here (`Kernel::runs_here`; a Slurm task requeued onto a node without AMX or
    /// AVX512-BF16, a run copied to another machine).
    pub fn kernel_on_resume(&self, available: Result<(), &str>) -> KernelOnResume {
        let recorded = self.derived.nn_kernel;
        match available {
            _ if !recorded.uses_bf16() => KernelOnResume::Keep,
            Ok(()) => KernelOnResume::Keep,
            Err(reason) if self.config.nn.kernel == KernelChoice::Auto => {
                KernelOnResume::FallBackToF32 {
                    recorded,
                    reason: reason.to_string(),
                }
            }
            Err(reason) => KernelOnResume::Refuse {
                recorded,
                reason: reason.to_string(),
            },
        }
    }
}

/// Values computed once from the config and the env spec.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Derived {
    pub discount: f64,
    /// TD targets are clipped to `[low, high]`; `None` when unclipped or unbounded.
    pub target_clip_low: Option<f64>,
    pub target_clip_high: Option<f64>,
    pub observation_dim: usize,
    pub goal_dim: usize,
    pub action_dim: usize,
    pub max_episode_steps: usize,
    pub env_steps_per_epoch: usize,
    /// The DDF's distance bins (inclusive upper distance of each), for `--goals ddf`.
    pub ddf_bins: Option<DistanceBins>,
    /// The kernel `nn.kernel` resolved to on the machine that started the run (runs from
    /// before kernels existed read as f32, which is what they ran).
    #[serde(default)]
    pub nn_kernel: Kernel,
    /// Why `nn.kernel = "auto"` fell back to f32, if it did.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub nn_kernel_fallback: Option<String>,
}

impl TrainConfig {
    /// Validates every value once and derives what depends on the env.
    pub fn resolve(
        self,
        spec: &EnvSpec,
        goals: GoalSource,
        seed: u64,
    ) -> Result<ResolvedConfig, ConfigError> {
        match self.agent.algo {
            Algorithm::Ddpg => self
                .ddpg
                .validate()
                .map_err(|e| ConfigError::Ddpg(e.to_string()))?,
            Algorithm::Sac => self.sac.validate()?,
            Algorithm::Tqc => {
                self.sac.validate()?;
                self.tqc.validate()?;
            }
        }
        let agent = &self.agent;
        check(
            agent.batch_size > 0,
            "agent.batch_size",
            agent.batch_size,
            "must be at least 1",
        )?;
        check(
            agent.updates_per_cycle > 0,
            "agent.updates_per_cycle",
            agent.updates_per_cycle,
            "must be at least 1",
        )?;
        check(
            agent.gaussian_noise.is_finite() && agent.gaussian_noise >= 0.0,
            "agent.gaussian_noise",
            agent.gaussian_noise,
            "must be a finite number >= 0",
        )?;
        check(
            (0.0..=1.0).contains(&agent.random_action_probability),
            "agent.random_action_probability",
            agent.random_action_probability,
            "must be in [0, 1]",
        )?;
        let discount = match agent.discount {
            Discount::FromHorizon => 1.0 - 1.0 / spec.max_episode_steps as f64,
            Discount::Fixed(value) => {
                check(
                    value > 0.0 && value < 1.0,
                    "agent.discount.fixed",
                    value,
                    "must be in (0, 1)",
                )?;
                value
            }
        };
        let replay = &self.replay;
        check(
            replay.capacity_transitions >= spec.max_episode_steps,
            "replay.capacity_transitions",
            replay.capacity_transitions,
            "must hold at least one episode",
        )?;
        let schedule = &self.schedule;
        check(
            schedule.epochs > 0,
            "schedule.epochs",
            schedule.epochs,
            "must be at least 1",
        )?;
        check(
            schedule.cycles_per_epoch > 0,
            "schedule.cycles_per_epoch",
            schedule.cycles_per_epoch,
            "must be at least 1",
        )?;
        check(
            schedule.episodes_per_cycle > 0,
            "schedule.episodes_per_cycle",
            schedule.episodes_per_cycle,
            "must be at least 1",
        )?;
        check(
            schedule.rollout_threads > 0,
            "schedule.rollout_threads",
            schedule.rollout_threads,
            "must be at least 1",
        )?;
        // Returns of a never-ending episode lie in [r_min, r_max] / (1 - discount).
        // An env whose reward form Rust does not know (a Python env's undeclared
        // `compute_reward`) has no known range: its targets go unclipped.
        let (reward_low, reward_high) = spec
            .reward
            .map_or((f64::NEG_INFINITY, f64::INFINITY), |reward| {
                reward.reward_range()
            });
        let horizon = 1.0 / (1.0 - discount);
        let bound = |r: f64| (agent.clip_target && r.is_finite()).then_some(r * horizon);
        check(
            self.snapshots.goals > 0,
            "snapshots.goals",
            self.snapshots.goals,
            "must be at least 1",
        )?;
        let coverage = &self.coverage;
        check(
            coverage.points_per_cell_side > 0,
            "coverage.points_per_cell_side",
            coverage.points_per_cell_side,
            "must be at least 1 (1 = each free cell's centre, 4 = GoalGAN's 4 x 4 per cell)",
        )?;
        if let Some(start) = coverage.start {
            check(
                start.iter().all(|value| value.is_finite()),
                "coverage.start",
                format!("{start:?}"),
                "must be two finite numbers [x, y]",
            )?;
        }
        let ddf_bins = match goals {
            GoalSource::Ddf => Some(self.ddf.validate(spec.max_episode_steps)?),
            GoalSource::Env => None,
            GoalSource::Mega | GoalSource::Omega => {
                self.mega.validate()?;
                None
            }
        };
        // The first resolution makes Linux's AMX permission request; the binary resolves
        // before any thread exists.
        let kernel = self.nn.kernel.resolve()?;
        let derived = Derived {
            discount,
            target_clip_low: bound(reward_low),
            target_clip_high: bound(reward_high),
            observation_dim: spec.observation_dim,
            goal_dim: spec.goal_dim,
            action_dim: spec.action_dim,
            max_episode_steps: spec.max_episode_steps,
            env_steps_per_epoch: schedule.cycles_per_epoch
                * schedule.episodes_per_cycle
                * spec.max_episode_steps,
            ddf_bins,
            nn_kernel: kernel.kernel,
            nn_kernel_fallback: kernel.fallback_reason,
        };
        Ok(ResolvedConfig {
            env_id: spec.id.clone(),
            goals,
            seed,
            label: None,
            config: self,
            derived,
        })
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn per_env_step_updates_keep_the_update_to_data_ratio_and_fixed_ones_do_not() {
        // 700 updates for 2 x 700 steps: full episodes get them all, shorter ones their share.
        assert_eq!(UpdateCount::PerEnvStep.updates(700, 1400, 1400), 700);
        assert_eq!(UpdateCount::PerEnvStep.updates(700, 60, 1400), 30);
        assert_eq!(
            UpdateCount::PerEnvStep.updates(700, 701, 1400),
            351,
            "rounded"
        );
        assert_eq!(
            UpdateCount::PerEnvStep.updates(700, 1, 1400),
            1,
            "at least one"
        );
        assert_eq!(UpdateCount::Fixed.updates(700, 60, 1400), 700);
        let parsed: AgentConfig = toml::from_str(r#"update_count = "per_env_step""#).unwrap();
        assert_eq!(parsed.update_count, UpdateCount::PerEnvStep);
        assert_eq!(AgentConfig::default().update_count, UpdateCount::Fixed);
    }

    #[test]
    fn every_goal_source_and_backbone_parses_from_its_name_and_others_are_named() {
        use super::{Algorithm, GoalSource};
        for goals in GoalSource::ALL {
            assert_eq!(goals.name().parse::<GoalSource>(), Ok(goals));
        }
        for algo in Algorithm::ALL {
            assert_eq!(algo.name().parse::<Algorithm>(), Ok(algo));
        }
        let error = "omegaa".parse::<GoalSource>().unwrap_err().to_string();
        assert_eq!(
            error,
            "unknown goal source \"omegaa\"; goal sources: env, ddf, mega, omega"
        );
        let error = "ppo".parse::<Algorithm>().unwrap_err().to_string();
        assert_eq!(
            error,
            "unknown algorithm \"ppo\"; algorithms: ddpg, sac, tqc"
        );
    }

    use super::*;
    use dynagoal_core::GoalEnv;
    use dynagoal_core::point::PointReach;

    fn resolved(config: TrainConfig) -> ResolvedConfig {
        config
            .resolve(PointReach::new().spec(), GoalSource::Env, 3)
            .unwrap()
    }

    #[test]
    fn mean_action_episodes_are_every_kth_from_the_first_and_parse_from_a_table() {
        let every = |k: u64| MeanActionEpisodes::Every(std::num::NonZeroU64::new(k).unwrap());
        let chosen = |episodes: MeanActionEpisodes| -> Vec<u64> {
            (0..12)
                .filter(|&index| episodes.acts_by_mean(index))
                .collect()
        };
        assert_eq!(chosen(MeanActionEpisodes::Never), Vec::<u64>::new());
        assert_eq!(chosen(every(1)), (0..12).collect::<Vec<_>>());
        assert_eq!(chosen(every(4)), vec![3, 7, 11]);

        let parsed = |text: &str| toml::from_str::<TrainConfig>(text);
        let schedule = parsed("[schedule]\nmean_action_episodes = { every = 4 }\n").unwrap();
        assert_eq!(schedule.schedule.mean_action_episodes, every(4));
        let never = parsed("[schedule]\nmean_action_episodes = \"never\"\n").unwrap();
        assert_eq!(never.schedule, ScheduleConfig::default());
        let zero = parsed("[schedule]\nmean_action_episodes = { every = 0 }\n")
            .unwrap_err()
            .to_string();
        assert!(zero.contains("mean_action_episodes"), "{zero}");
        // A resumed run may not switch it: the episodes it changes are the run's data.
        let mut switched = TrainConfig::default();
        switched.schedule.mean_action_episodes = every(2);
        assert!(!resolved(TrainConfig::default()).same_run_as(&resolved(switched)));
    }

    #[test]
    fn a_run_is_the_same_run_with_more_epochs_or_threads_but_not_with_other_settings() {
        let base = resolved(TrainConfig::default());
        let mut longer = TrainConfig::default();
        longer.schedule.epochs += 10;
        longer.schedule.rollout_threads += 1;
        longer.ddpg.parallel_update = !longer.ddpg.parallel_update;
        assert!(base.same_run_as(&resolved(longer.clone())));
        assert!(resolved(longer).same_run_as(&base));

        let mut other_batch = TrainConfig::default();
        other_batch.agent.batch_size += 1;
        assert!(!base.same_run_as(&resolved(other_batch)));
        let mut other_seed = base.clone();
        other_seed.seed += 1;
        assert!(!base.same_run_as(&other_seed));
    }

    #[test]
    fn a_resumed_run_keeps_a_kernel_that_runs_and_leaves_bf16_only_where_auto_chose_it() {
        let mut run = resolved(TrainConfig::default());
        let missing = Err("no AMX here");
        run.derived.nn_kernel = Kernel::F32;
        assert_eq!(run.kernel_on_resume(missing), KernelOnResume::Keep);
        assert_eq!(run.kernel_on_resume(Ok(())), KernelOnResume::Keep);

        run.derived.nn_kernel = Kernel::AmxBf16F32FirstLayer;
        assert_eq!(run.kernel_on_resume(Ok(())), KernelOnResume::Keep);
        assert_eq!(run.config.nn.kernel, KernelChoice::Auto);
        assert_eq!(
            run.kernel_on_resume(missing),
            KernelOnResume::FallBackToF32 {
                recorded: Kernel::AmxBf16F32FirstLayer,
                reason: "no AMX here".into()
            }
        );
        // The run continued on f32 is still the run its checkpoints were written by.
        let mut moved = run.clone();
        moved.derived.nn_kernel = Kernel::F32;
        moved.derived.nn_kernel_fallback = Some("no AMX here".into());
        assert!(moved.same_run_as(&run) && run.same_run_as(&moved));

        run.config.nn.kernel = KernelChoice::AmxBf16;
        run.derived.nn_kernel = Kernel::AmxBf16;
        assert_eq!(
            run.kernel_on_resume(missing),
            KernelOnResume::Refuse {
                recorded: Kernel::AmxBf16,
                reason: "no AMX here".into()
            }
        );

        // The AVX512-BF16 kernels follow the same rules.
        let no_avx512 = Err("no AVX512-BF16 here");
        run.config.nn.kernel = KernelChoice::Auto;
        run.derived.nn_kernel = Kernel::Avx512Bf16F32FirstLayer;
        assert_eq!(run.kernel_on_resume(Ok(())), KernelOnResume::Keep);
        assert_eq!(
            run.kernel_on_resume(no_avx512),
            KernelOnResume::FallBackToF32 {
                recorded: Kernel::Avx512Bf16F32FirstLayer,
                reason: "no AVX512-BF16 here".into()
            }
        );
        run.config.nn.kernel = KernelChoice::Avx512Bf16;
        run.derived.nn_kernel = Kernel::Avx512Bf16;
        assert_eq!(
            run.kernel_on_resume(no_avx512),
            KernelOnResume::Refuse {
                recorded: Kernel::Avx512Bf16,
                reason: "no AVX512-BF16 here".into()
            }
        );
    }
}
