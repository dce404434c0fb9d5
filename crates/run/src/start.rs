//! Starting a run, fresh or resumed, and training it: the part of `dynagoal train` that is not
//! the command line, so that `dynagoal.train` is the same run (config resolution, run
//! directory, resume rules, sinks, summary).

use crate::config_file;
use crate::env_source::EnvSource;
use crate::run_dir::{
    Front, METRICS_FILE, RunningMarker, SUMMARY_FILE, check_label, default_run_dir,
    prepare_run_dir, read_resolved, resolved_text, write_config, write_summary,
};
use crate::{EnvFactory, RunError};
use dynagoal_core::{CoveragePlan, EnvKwargs};
use dynagoal_envs::AssetDir;
use dynagoal_learn::checkpoint::TrainState;
use dynagoal_learn::config::{Algorithm, GoalSource, KernelOnResume, ResolvedConfig, TrainConfig};
use dynagoal_learn::metrics::{CsvSink, MetricSink};
use dynagoal_learn::nn::Kernel;
use dynagoal_learn::registry::build_proposer;
use dynagoal_learn::tensorboard::TensorBoardSink;
use dynagoal_learn::train::{RunControl, TrainError, TrainSummary, train};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

/// A new run: what `dynagoal train --env ...` and `dynagoal.train(env=...)` take.
pub struct FreshRun {
    pub env: EnvSource,
    pub goals: GoalSource,
    /// The backbone's recipe (`--algo`), applied before the presets and overrides; default:
    /// the config's `agent.algo`.
    pub algo: Option<Algorithm>,
    pub seed: u64,
    /// A TOML config instead of the task's preset.
    pub config: Option<PathBuf>,
    /// Overlays of `configs/presets/` or task configs of `configs/`, by name, in order.
    pub presets: Vec<String>,
    /// `dotted.key=value` assignments, applied after the presets.
    pub overrides: Vec<String>,
    /// Shorthand for `schedule.epochs=N`, applied last.
    pub epochs: Option<usize>,
    /// Gymnasium's env kwargs over the config's `[env]` (registered envs only).
    pub env_kwargs: Option<EnvKwargs>,
    /// What reports and plots call the method (default: the goal source).
    pub label: Option<String>,
    /// Default: `runs/<env>__<method>__seed<S>__<UTC time>/`.
    pub run_dir: Option<PathBuf>,
}

/// Continuing a run from its last checkpoint.
pub struct Resumption {
    pub run_dir: PathBuf,
    /// Only [`ResolvedConfig::RESUME_SETTINGS`] may change.
    pub overrides: Vec<String>,
    /// The run's new total length.
    pub epochs: Option<usize>,
    /// The envs of a run of an env from outside the registry (which the run directory cannot
    /// rebuild); `None` for a registered env.
    pub env: Option<Arc<dyn EnvFactory>>,
}

pub enum Start {
    Fresh(FreshRun),
    Resume(Resumption),
}

/// A run ready to train: its directory exists and holds its `config.toml`; a resumed run has
/// its checkpoint loaded.
pub struct PreparedRun {
    pub resolved: ResolvedConfig,
    pub run_dir: PathBuf,
    resolved_text: String,
    resume: Option<TrainState<'static>>,
    env: EnvSource,
    assets: AssetDir,
}

/// Something the user should hear about while a run is prepared, one sentence: a warning (a
/// checkpoint fallback, an ignored kernel variable) or a plain note (the kernel `auto` chose).
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Notice {
    Warning(String),
    Note(String),
}

/// How a training call ended, when it did not fail.
#[derive(Clone, Debug, PartialEq)]
pub enum RunOutcome {
    /// Every epoch ran; `summary.json` is written.
    Finished(TrainSummary),
    /// Stopped on request at a cycle boundary, with a checkpoint written.
    Interrupted { epoch: usize, cycle: usize },
}

/// Where metrics go besides `metrics.csv`, and when to stop.
pub struct TrainOptions<'a> {
    /// Write the TensorBoard event file (`metrics.csv` has the same numbers).
    pub tensorboard: bool,
    /// The caller's sinks (a progress bar), after the CSV and TensorBoard ones.
    pub sinks: Vec<Box<dyn MetricSink + 'a>>,
    /// Set (by a signal handler, by Python's Ctrl-C) to stop at the next cycle boundary with a
    /// checkpoint.
    pub stop: &'a AtomicBool,
}

impl Start {
    /// Resolves the config and prepares the run directory: a fresh run gets its `config.toml`,
    /// a resumed one its checkpoint (and, when its settings change, its new `config.toml`).
    /// Nothing trains yet; errors here leave no run directory behind for a fresh run.
    /// Registered envs load their models from `assets`. `notify` hears each [`Notice`] when it
    /// arises (before any later error).
    pub fn prepare(
        self,
        front: &Front,
        assets: AssetDir,
        notify: &mut dyn FnMut(Notice),
    ) -> Result<PreparedRun, RunError> {
        match self {
            Start::Fresh(fresh) => prepare_fresh(fresh, front, assets, notify),
            Start::Resume(resumption) => prepare_resume(resumption, assets, notify),
        }
    }
}

fn prepare_fresh(
    fresh: FreshRun,
    front: &Front,
    assets: AssetDir,
    notify: &mut dyn FnMut(Notice),
) -> Result<PreparedRun, RunError> {
    let env_id = fresh.env.id().to_string();
    if let EnvSource::External(_) = &fresh.env {
        if dynagoal_envs::valid_ids().contains(&env_id) {
            return Err(RunError::ExternalIdIsRegistered { id: env_id });
        }
        if fresh.env_kwargs.is_some() {
            return Err(RunError::EnvKwargsForExternalEnv { env_id });
        }
    }
    let (mut presets, mut overrides) = fresh.algo.map(config_file::algo_layers).unwrap_or_default();
    presets.extend(fresh.presets);
    overrides.extend(fresh.overrides);
    if let Some(epochs) = fresh.epochs {
        overrides.push(format!("schedule.epochs={epochs}"));
    }
    let config = config_file::load_with_presets(
        &env_id,
        fresh.config.as_deref(),
        &presets,
        &overrides,
        fresh.env_kwargs.as_ref(),
    )?;
    let probe = fresh.env.make(&config.env, &assets)?;
    let mut resolved = config
        .resolve(probe.spec(), fresh.goals, fresh.seed)
        .map_err(RunError::InvalidConfig)?;
    if let Some(label) = &fresh.label {
        check_label(label)?;
    }
    resolved.label = fresh.label;
    // A coverage table the env cannot honour is refused before a run directory exists.
    coverage_plan(&resolved)?;
    let run_dir = fresh.run_dir.unwrap_or_else(|| default_run_dir(&resolved));
    prepare_run_dir(&run_dir, front)?;
    let text = resolved_text(&resolved)?;
    write_config(&run_dir, &text)?;
    kernel_fallback_notice(&resolved, notify);
    Ok(PreparedRun {
        resolved,
        run_dir,
        resolved_text: text,
        resume: None,
        env: fresh.env,
        assets,
    })
}

/// The envs of a run being resumed: the registry rebuilds a registered env from the run's
/// config; an env from outside it must be given again, and be the same env.
fn resumed_env(
    run_dir: &Path,
    resolved: &ResolvedConfig,
    given: Option<Arc<dyn EnvFactory>>,
) -> Result<EnvSource, RunError> {
    let registered = dynagoal_envs::valid_ids().contains(&resolved.env_id);
    match given {
        Some(factory) if factory.id() == resolved.env_id && !registered => {
            Ok(EnvSource::External(factory))
        }
        Some(factory) => Err(RunError::ResumeWithAnotherEnv {
            run_dir: run_dir.to_path_buf(),
            recorded: resolved.env_id.clone(),
            given: factory.id().to_string(),
        }),
        None if registered => Ok(EnvSource::Registered {
            id: resolved.env_id.clone(),
        }),
        None => Err(RunError::ResumeNeedsItsEnv {
            run_dir: run_dir.to_path_buf(),
            env_id: resolved.env_id.clone(),
        }),
    }
}

/// Loads the config and checkpoint of a run to resume, applying `epochs` and the overrides that
/// [`ResolvedConfig::RESUME_SETTINGS`] allows; an extended run gets its new config.toml and
/// loses its summary.json (it is unfinished again).
fn prepare_resume(
    resumption: Resumption,
    assets: AssetDir,
    notify: &mut dyn FnMut(Notice),
) -> Result<PreparedRun, RunError> {
    let run_dir = resumption.run_dir;
    let (mut resolved, mut text) = read_resolved(&run_dir)?;
    let env = resumed_env(&run_dir, &resolved, resumption.env)?;
    // The checkpoint may differ from config.toml in the resume settings (an extension can be
    // interrupted before its first checkpoint); in nothing else.
    let config_matches = |written: &str| {
        toml::from_str::<ResolvedConfig>(written)
            .is_ok_and(|written| written.same_run_as(&resolved))
    };
    let resumed = TrainState::load_for_resume(&run_dir, &resolved.env_id, &config_matches)?;
    for warning in resumed.warnings {
        notify(Notice::Warning(warning));
    }
    let state = resumed.state;
    if move_off_a_kernel_that_cannot_run(&run_dir, &mut resolved, notify)? {
        text = resolved_text(&resolved)?;
        write_config(&run_dir, &text)?;
    }
    notice_if_kernel_variable_is_ignored(&resolved, notify)?;
    let mut overrides = resumption.overrides;
    if let Some(epochs) = resumption.epochs {
        overrides.push(format!("schedule.epochs={epochs}"));
    }
    if !overrides.is_empty() {
        resolved = with_resume_settings(&run_dir, resolved, &overrides, &state, &env, &assets)?;
        text = resolved_text(&resolved)?;
        write_config(&run_dir, &text)?;
        let reached = reached_epoch(&state);
        if resolved.config.schedule.epochs > reached {
            match std::fs::remove_file(run_dir.join(SUMMARY_FILE)) {
                Err(error) if error.kind() != std::io::ErrorKind::NotFound => {
                    return Err(RunError::RemoveSummary(error));
                }
                _ => {}
            }
        }
    }
    kernel_fallback_notice(&resolved, notify);
    Ok(PreparedRun {
        resolved,
        run_dir,
        resolved_text: text,
        resume: Some(state),
        env,
        assets,
    })
}

/// The epochs a checkpoint has reached: one inside an epoch needs that epoch finished too.
fn reached_epoch(state: &TrainState<'_>) -> usize {
    state.progress.epoch + usize::from(state.progress.cycle > 0)
}

/// `resolved` with `overrides` applied, each of which must be a resume setting.
fn with_resume_settings(
    run_dir: &Path,
    resolved: ResolvedConfig,
    overrides: &[String],
    state: &TrainState<'_>,
    env: &EnvSource,
    assets: &AssetDir,
) -> Result<ResolvedConfig, RunError> {
    for assignment in overrides {
        let key = assignment.split_once('=').map_or("", |(key, _)| key.trim());
        if !ResolvedConfig::RESUME_SETTINGS.contains(&key) {
            return Err(RunError::ResumeOverride {
                assignment: assignment.clone(),
                allowed: ResolvedConfig::RESUME_SETTINGS.join(", "),
            });
        }
    }
    let mut table = toml::Table::try_from(&resolved.config).map_err(RunError::SerialiseConfig)?;
    for assignment in overrides {
        config_file::apply_override(&mut table, assignment)?;
    }
    let config: TrainConfig = table.try_into().map_err(RunError::OverrideValue)?;
    let probe = env.make(&resolved.config.env, assets)?;
    let mut changed = config
        .resolve(probe.spec(), resolved.goals, resolved.seed)
        .map_err(RunError::InvalidConfig)?;
    changed.label = resolved.label.clone();
    // A resumed run keeps the kernel it recorded (or moved to above): resolving `auto` again
    // could pick another one on this machine and change the run's results.
    changed.derived.nn_kernel = resolved.derived.nn_kernel;
    changed.derived.nn_kernel_fallback = resolved.derived.nn_kernel_fallback.clone();
    debug_assert!(changed.same_run_as(&resolved));
    let reached = reached_epoch(state);
    if changed.config.schedule.epochs < reached {
        return Err(RunError::EpochsBelowReached {
            run_dir: run_dir.to_path_buf(),
            reached,
        });
    }
    Ok(changed)
}

/// `nn.kernel = auto` fell back from the fastest kernel: say which one runs and why.
fn kernel_fallback_notice(resolved: &ResolvedConfig, notify: &mut dyn FnMut(Notice)) {
    if let Some(reason) = &resolved.derived.nn_kernel_fallback {
        notify(Notice::Note(format!(
            "nn.kernel = auto: the {} kernel runs: {reason}",
            resolved.derived.nn_kernel.name()
        )));
    }
}

/// A resumed run keeps the kernel it recorded (another kernel would change its results), so a
/// [`config_file::KERNEL_VARIABLE`] asking for a different one is ignored: say so, rather than
/// leave a user believing the run moved to it.
fn notice_if_kernel_variable_is_ignored(
    resolved: &ResolvedConfig,
    notify: &mut dyn FnMut(Notice),
) -> Result<(), RunError> {
    let Some(choice) = config_file::kernel_from_environment()? else {
        return Ok(());
    };
    let recorded = resolved.derived.nn_kernel;
    if choice.resolve().map(|wanted| wanted.kernel) != Ok(recorded) {
        notify(Notice::Warning(format!(
            "{}={} is ignored: a resumed run keeps the kernel it recorded ({}); start a new run to change it",
            config_file::KERNEL_VARIABLE,
            std::env::var(config_file::KERNEL_VARIABLE).unwrap_or_default(),
            recorded.name(),
        )));
    }
    Ok(())
}

/// A run that recorded an AMX kernel, resumed where AMX cannot run: with `nn.kernel = auto`
/// it continues on f32 (returns true: `resolved` now says so), with AMX asked for by name it
/// stops with what to do. Either way it says so.
fn move_off_a_kernel_that_cannot_run(
    run_dir: &Path,
    resolved: &mut ResolvedConfig,
    notify: &mut dyn FnMut(Notice),
) -> Result<bool, RunError> {
    match resolved.kernel_on_resume(resolved.derived.nn_kernel.runs_here()) {
        KernelOnResume::Keep => Ok(false),
        KernelOnResume::FallBackToF32 { recorded, reason } => {
            notify(Notice::Warning(format!(
                "{} ran on the {} kernel, which cannot run here ({reason}); as its nn.kernel is auto it continues on f32 (from here on its results differ from a continuation on a machine where it runs)",
                run_dir.display(),
                recorded.name(),
            )));
            resolved.derived.nn_kernel = Kernel::F32;
            resolved.derived.nn_kernel_fallback = Some(reason);
            Ok(true)
        }
        KernelOnResume::Refuse { recorded, reason } => Err(RunError::KernelCannotRun {
            run_dir: run_dir.to_path_buf(),
            kernel: recorded.name(),
            reason,
        }),
    }
}

/// The maze coverage plan a run's `[coverage]` table asks for (`None` when it is off).
pub fn coverage_plan(resolved: &ResolvedConfig) -> Result<Option<CoveragePlan>, RunError> {
    let coverage = &resolved.config.coverage;
    if !coverage.enabled {
        return Ok(None);
    }
    let plan = dynagoal_envs::coverage::coverage_plan(
        &resolved.env_id,
        &resolved.config.env,
        coverage.points_per_cell_side,
        coverage.start,
    )?;
    Ok(Some(plan))
}

impl PreparedRun {
    pub fn is_resumed(&self) -> bool {
        self.resume.is_some()
    }

    /// Cycles a resumed run has already done (0 for a fresh one), for a progress bar.
    pub fn cycles_done(&self) -> usize {
        self.resume.as_ref().map_or(0, |state| {
            state.progress.epoch * self.resolved.config.schedule.cycles_per_epoch
                + state.progress.cycle
        })
    }

    /// Trains the run to its last epoch (or until `options.stop`), writing `metrics.csv`, the
    /// TensorBoard events, checkpoints, the policy and, when it finishes, `summary.json`.
    pub fn train(self, options: TrainOptions<'_>) -> Result<RunOutcome, RunError> {
        let Self {
            resolved,
            run_dir,
            resolved_text,
            resume,
            env,
            assets,
            ..
        } = self;
        let coverage = coverage_plan(&resolved)?;
        let schedule = &resolved.config.schedule;
        let threads = schedule.rollout_threads.min(schedule.episodes_per_cycle);
        let envs = (0..threads)
            .map(|_| env.make(&resolved.config.env, &assets))
            .collect::<Result<Vec<_>, _>>()?;
        let reward = env.reward(envs[0].as_ref())?;

        let mut proposer = build_proposer(&resolved, &run_dir)?;
        let metrics_path = run_dir.join(METRICS_FILE);
        let csv = match &resume {
            Some(state) => CsvSink::resume(&metrics_path, state.progress.epoch),
            None => CsvSink::create(&metrics_path),
        }
        .map_err(RunError::Metrics)?;
        let mut sinks: Vec<Box<dyn MetricSink + '_>> = vec![Box::new(csv)];
        if options.tensorboard {
            let resumed_at = resume.as_ref().map(|state| state.progress.env_steps);
            let tensorboard = TensorBoardSink::create(&run_dir, resumed_at).map_err(|source| {
                RunError::TensorBoard {
                    run_dir: run_dir.clone(),
                    source,
                }
            })?;
            sinks.push(Box::new(tensorboard));
        }
        sinks.extend(options.sinks);
        let control = RunControl {
            resume,
            config_toml: &resolved_text,
            stop: options.stop,
            coverage: coverage.as_ref(),
        };
        let marker = RunningMarker::create(&run_dir);
        let result = train(
            &resolved,
            envs,
            reward.as_ref(),
            proposer.as_mut(),
            &mut sinks,
            &run_dir,
            control,
        );
        drop(marker);
        match result {
            Ok(summary) => {
                write_summary(&run_dir, &summary)?;
                Ok(RunOutcome::Finished(summary))
            }
            Err(TrainError::Interrupted { epoch, cycle }) => {
                Ok(RunOutcome::Interrupted { epoch, cycle })
            }
            Err(error) => Err(error.into()),
        }
    }
}
