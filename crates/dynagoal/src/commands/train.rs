//! `dynagoal train` and `dynagoal eval`: config resolution, run directory, progress display.

use crate::config_file;
use anyhow::{Context, bail};
use clap::Args;
use dynagoal_core::CoveragePlan;
use dynagoal_envs::AssetDir;
use dynagoal_learn::checkpoint::TrainState;
use dynagoal_learn::config::Algorithm;
use dynagoal_learn::config::{GoalSource, KernelOnResume, ResolvedConfig, TrainConfig};
use dynagoal_learn::evaluation::{Z_95, wilson_interval};
use dynagoal_learn::fs::write_atomically;
use dynagoal_learn::metrics::{CsvSink, EpochMetrics, MetricSink};
use dynagoal_learn::nn::Kernel;
use dynagoal_learn::registry::build_proposer;
use dynagoal_learn::tensorboard::TensorBoardSink;
use dynagoal_learn::train::{RunControl, TrainError, TrainSummary, train};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

pub const CONFIG_FILE: &str = "config.toml";
pub const METRICS_FILE: &str = "metrics.csv";
/// Written when a run finishes; its presence marks a finished run (the sweep skips those).
pub const SUMMARY_FILE: &str = "summary.json";
/// `HOST PID` of the `train` process working on a run, removed when it exits (`sweep status`
/// reads it; a SIGKILL leaves it, and a dead pid on the same host says so).
pub const RUNNING_FILE: &str = "running";

/// This machine's name, as the running marker records it.
pub fn host_name() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .map_or_else(|_| "unknown".into(), |name| name.trim().to_string())
}

/// The host and pid a running marker names.
pub fn read_running_marker(path: &Path) -> Option<(String, u32)> {
    let text = std::fs::read_to_string(path).ok()?;
    let (host, pid) = text.trim().rsplit_once(' ')?;
    Some((host.to_string(), pid.parse().ok()?))
}

/// Removes the running marker when training ends, however it ends.
struct RunningMarker(PathBuf);

impl RunningMarker {
    fn create(run_dir: &Path) -> Self {
        let path = run_dir.join(RUNNING_FILE);
        // Only `sweep status` reads it: a run dir that refuses it still trains.
        let _ = std::fs::write(&path, format!("{} {}", host_name(), std::process::id()));
        Self(path)
    }
}

impl Drop for RunningMarker {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

#[derive(Args)]
pub struct TrainArgs {
    /// Gymnasium id, e.g. FetchPush-v4.
    #[arg(long, required_unless_present = "resume")]
    env: Option<String>,
    /// Continue the run in RUN_DIR from its last checkpoint (other options come from its
    /// config.toml); with --epochs N, extend it (finished or not) to N epochs.
    /// --set may change only what leaves the results alone (the epochs, threads and checkpoint
    /// interval).
    #[arg(long, value_name = "RUN_DIR", conflicts_with_all = ["env", "config", "presets", "run_dir", "env_kwargs", "label"])]
    resume: Option<PathBuf>,
    /// Where training goals come from.
    #[arg(long, value_enum, default_value = "env")]
    goals: GoalsArg,
    /// The backbone: ddpg (baselines' DDPG + HER, the default), sac or tqc (each with rl-zoo's
    /// Fetch recipe, configs/presets/rl_zoo_<algo>.toml, applied before --preset and --set).
    /// Default: the config's agent.algo.
    #[arg(long, value_enum, conflicts_with = "resume")]
    algo: Option<AlgoArg>,
    #[arg(long, default_value_t = 0, allow_negative_numbers = true)]
    seed: u64,
    /// TOML config; default: the task's preset from configs/.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Overlay a bundled preset from configs/presets/ (her_1_worker, her_8_workers, her_19_workers,
    /// paper_ddf, ddf_balanced, ddf_competence, rl_zoo_sac, rl_zoo_tqc, sac_8_workers,
    /// tqc_8_workers, pointmaze_her_ddpg) or a task config of configs/ by name; repeatable,
    /// applied before --set.
    #[arg(long = "preset", value_name = "NAME")]
    presets: Vec<String>,
    /// Shorthand for --set schedule.epochs=N; with --resume, the new total length of the run.
    #[arg(long, allow_negative_numbers = true)]
    epochs: Option<usize>,
    /// Override any config value by dotted path, e.g. --set agent.batch_size=512.
    #[arg(long = "set", value_name = "KEY=VALUE", allow_hyphen_values = true)]
    overrides: Vec<String>,
    /// Gymnasium's env keyword arguments as a JSON object, over the config's [env] table, e.g.
    /// '{"maze_map": [[1,1,1,1],[1,"r","g",1],[1,1,1,1]], "max_episode_steps": 200}'.
    #[arg(long, value_name = "JSON")]
    env_kwargs: Option<String>,
    /// What `report` and `plot` call this run's method (default: the goal source), e.g.
    /// `ddf_balanced` for a DDF variant; letters, digits, `_`, `-`, `.` and `+`.
    #[arg(long, value_name = "NAME")]
    label: Option<String>,
    /// Default: runs/<env>__<label or goals>__seed<S>__<UTC time>/.
    #[arg(long)]
    run_dir: Option<PathBuf>,
    /// Print only errors.
    #[arg(long)]
    quiet: bool,
    /// Do not write the TensorBoard event file (metrics.csv has the same numbers).
    #[arg(long)]
    no_tensorboard: bool,
}

#[derive(Clone, Copy, clap::ValueEnum)]
pub enum AlgoArg {
    /// DDPG + HER as in OpenAI baselines (the paper's backbone).
    Ddpg,
    /// Soft actor-critic with twin critics and a tuned temperature.
    Sac,
    /// Truncated quantile critics on SAC's actor (rl-zoo's Fetch backbone).
    Tqc,
}

impl From<AlgoArg> for Algorithm {
    fn from(algo: AlgoArg) -> Self {
        match algo {
            AlgoArg::Ddpg => Algorithm::Ddpg,
            AlgoArg::Sac => Algorithm::Sac,
            AlgoArg::Tqc => Algorithm::Tqc,
        }
    }
}

#[derive(Clone, Copy, clap::ValueEnum)]
pub enum GoalsArg {
    /// The env's own random goals (the HER baseline).
    Env,
    /// Goals from the dynamical-distance goal generator (the paper's method).
    Ddf,
    /// MEGA: the least dense achieved goal the critic deems reachable (Pitis et al. 2020).
    Mega,
    /// OMEGA: MEGA mixed with the env's goals (Pitis et al. 2020).
    Omega,
}

impl From<GoalsArg> for GoalSource {
    fn from(value: GoalsArg) -> Self {
        match value {
            GoalsArg::Env => GoalSource::Env,
            GoalsArg::Ddf => GoalSource::Ddf,
            GoalsArg::Mega => GoalSource::Mega,
            GoalsArg::Omega => GoalSource::Omega,
        }
    }
}

/// `YYYYMMDD-HHMMSS` in UTC, for default run-directory names.
fn utc_timestamp() -> String {
    let seconds = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let (days, rest) = (seconds / 86_400, seconds % 86_400);
    // Civil date from days since 1970-01-01 (Howard Hinnant's algorithm).
    let z = days as i64 + 719_468;
    let era = z.div_euclid(146_097);
    let day_of_era = z - era * 146_097;
    let year_of_era =
        (day_of_era - day_of_era / 1460 + day_of_era / 36_524 - day_of_era / 146_096) / 365;
    let day_of_year = day_of_era - (365 * year_of_era + year_of_era / 4 - year_of_era / 100);
    let month_index = (5 * day_of_year + 2) / 153;
    let day = day_of_year - (153 * month_index + 2) / 5 + 1;
    let month = if month_index < 10 {
        month_index + 3
    } else {
        month_index - 9
    };
    let year = year_of_era + era * 400 + i64::from(month <= 2);
    format!(
        "{year:04}{month:02}{day:02}-{:02}{:02}{:02}",
        rest / 3600,
        rest % 3600 / 60,
        rest % 60
    )
}

/// The program as the user invoked it, for the commands we print: the front-door script says
/// how it was called (`./dynagoal`, in `DYNAGOAL_PROGRAM`); otherwise the binary's own `argv[0]`
/// (`dynagoal` from PATH, or the path it was run by).
pub fn program_name() -> String {
    std::env::var("DYNAGOAL_PROGRAM")
        .ok()
        .filter(|name| !name.is_empty())
        .or_else(|| std::env::args().next())
        .unwrap_or_else(|| "dynagoal".to_string())
}

/// Creates the run directory, refusing to overwrite an earlier run's results.
fn prepare_run_dir(path: &Path) -> anyhow::Result<()> {
    if path.join(METRICS_FILE).exists() || path.join(CONFIG_FILE).exists() {
        let (dir, program) = (path.display(), program_name());
        bail!(
            "{dir} already holds a run; to continue it: {program} train --resume {dir} (add \
             --epochs N to extend it to N epochs); to start another, pass another --run-dir"
        );
    }
    std::fs::create_dir_all(path)
        .with_context(|| format!("cannot create run directory {}", path.display()))?;
    Ok(())
}

/// The progress bar: one tick per cycle, the last epoch's test success and training-goal
/// distance in the message.
struct ProgressSink {
    bar: ProgressBar,
    cycles_per_epoch: usize,
}

impl MetricSink for ProgressSink {
    fn epoch(&mut self, metrics: &EpochMetrics) -> std::io::Result<()> {
        let extra = |name: &str| {
            metrics
                .extra
                .iter()
                .find(|(n, _)| n == name)
                .map(|(_, value)| *value)
        };
        let ddf = extra("ddf_val_accuracy").map_or(String::new(), |accuracy| {
            format!(" ddf acc {accuracy:.2} |")
        });
        let cutoff =
            extra("mega_cutoff").map_or(String::new(), |cutoff| format!("  cutoff {cutoff:.1}"));
        let goal_distance = extra("goals_distance_p50").unwrap_or(f64::NAN);
        self.bar.set_message(format!(
            "test {:.3} train {:.3} |{ddf} goal d50 {goal_distance:.3} | {:.0} steps/s",
            metrics.test_success, metrics.train_success, metrics.env_steps_per_s
        ));
        // The replaced env goals' distance only exists when something was proposed.
        let replaced = extra("goals_replaced_distance_p50")
            .filter(|distance| distance.is_finite())
            .map_or(String::new(), |distance| format!(" (env {distance:.3})"));
        self.bar.println(format!(
            "epoch {:>3}  env_steps {:>8}  test_success {:.3}  train_success {:.3}  critic_loss {:.4}  mean_q {:.2}  goal_d50 {goal_distance:.3}{replaced}  proposed {:.2}  reached_once {:.2}{cutoff}",
            metrics.epoch,
            metrics.env_steps,
            metrics.test_success,
            metrics.train_success,
            // Every agent reports these two; the others are in metrics.csv.
            metrics.statistic("critic_loss").unwrap_or(f64::NAN),
            metrics.statistic("mean_q").unwrap_or(f64::NAN),
            extra("goals_proposed_fraction").unwrap_or(f64::NAN),
            extra("goals_reached_once").unwrap_or(f64::NAN),
        ));
        Ok(())
    }

    fn cycle(&mut self, epoch: usize, cycle: usize) {
        self.bar
            .set_position((epoch * self.cycles_per_epoch + cycle + 1) as u64);
        self.bar.set_prefix(format!("epoch {}", epoch));
    }
}

/// The resolved config as `config.toml` text. Arrays stay on one line (toml's "pretty" style
/// writes one value per line, which turns an `[env] maze_map` into a column of numbers).
fn resolved_text(resolved: &ResolvedConfig) -> anyhow::Result<String> {
    toml::to_string(resolved).context("cannot serialise the resolved config")
}

/// Reads a run directory's resolved config, returning it with its exact text.
pub fn read_resolved(run_dir: &Path) -> anyhow::Result<(ResolvedConfig, String)> {
    let path = run_dir.join(CONFIG_FILE);
    let text = std::fs::read_to_string(&path).with_context(|| {
        format!(
            "{} is not a run directory (no {CONFIG_FILE})",
            run_dir.display()
        )
    })?;
    let resolved = toml::from_str(&text)
        .with_context(|| format!("{} is not a valid resolved config", path.display()))?;
    Ok((resolved, text))
}

/// A resumed run keeps the kernel it recorded (another kernel would change its results), so a
/// [`config_file::KERNEL_VARIABLE`] asking for a different one is ignored: say so, rather than
/// leave a user believing the run moved to it.
fn warn_if_kernel_variable_is_ignored(resolved: &ResolvedConfig) -> anyhow::Result<()> {
    let Some(choice) = config_file::kernel_from_environment()? else {
        return Ok(());
    };
    let recorded = resolved.derived.nn_kernel;
    if choice.resolve().map(|wanted| wanted.kernel) != Ok(recorded) {
        eprintln!(
            "warning: {}={} is ignored: a resumed run keeps the kernel it recorded ({}); start a new run to change it",
            config_file::KERNEL_VARIABLE,
            std::env::var(config_file::KERNEL_VARIABLE).unwrap_or_default(),
            recorded.name(),
        );
    }
    Ok(())
}

/// A run that recorded an AMX kernel, resumed where AMX cannot run: with `nn.kernel = auto`
/// it continues on f32 (returns true: `resolved` now says so), with AMX asked for by name it
/// stops with what to do. Either way it says so.
fn move_off_a_kernel_that_cannot_run(
    run_dir: &Path,
    resolved: &mut ResolvedConfig,
) -> anyhow::Result<bool> {
    match resolved.kernel_on_resume(resolved.derived.nn_kernel.runs_here()) {
        KernelOnResume::Keep => Ok(false),
        KernelOnResume::FallBackToF32 { recorded, reason } => {
            eprintln!(
                "warning: {} ran on the {} kernel, which cannot run here ({reason}); as its nn.kernel is auto it continues on f32 (from here on its results differ from a continuation on a machine where it runs)",
                run_dir.display(),
                recorded.name(),
            );
            resolved.derived.nn_kernel = Kernel::F32;
            resolved.derived.nn_kernel_fallback = Some(reason);
            Ok(true)
        }
        KernelOnResume::Refuse { recorded, reason } => bail!(
            "{} was started with nn.kernel = \"{}\", which cannot run here ({reason}): resume it on a machine where it runs (runs started with nn.kernel = \"auto\" continue on f32 where their kernel is missing)",
            run_dir.display(),
            recorded.name(),
        ),
    }
}

/// Loads the config and checkpoint of a run to resume, applying `--epochs` and the `--set`
/// overrides that [`ResolvedConfig::RESUME_SETTINGS`] allows; an extended run gets its new
/// config.toml and loses its summary.json (it is unfinished again).
fn prepare_resume(
    run_dir: &Path,
    args: &TrainArgs,
) -> anyhow::Result<(ResolvedConfig, String, TrainState<'static>)> {
    let (mut resolved, mut text) = read_resolved(run_dir)?;
    // The checkpoint may differ from config.toml in the resume settings (an extension can be
    // interrupted before its first checkpoint); in nothing else.
    let config_matches = |written: &str| {
        toml::from_str::<ResolvedConfig>(written)
            .is_ok_and(|written| written.same_run_as(&resolved))
    };
    let resumed = TrainState::load_for_resume(run_dir, &resolved.env_id, &config_matches)?;
    for warning in &resumed.warnings {
        eprintln!("warning: {warning}");
    }
    let state = resumed.state;
    if move_off_a_kernel_that_cannot_run(run_dir, &mut resolved)? {
        text = resolved_text(&resolved)?;
        write_atomically(&run_dir.join(CONFIG_FILE), text.as_bytes())
            .with_context(|| format!("run directory {} is not writable", run_dir.display()))?;
    }
    warn_if_kernel_variable_is_ignored(&resolved)?;
    let mut overrides = args.overrides.clone();
    if let Some(epochs) = args.epochs {
        overrides.push(format!("schedule.epochs={epochs}"));
    }
    if overrides.is_empty() {
        return Ok((resolved, text, state));
    }
    for assignment in &overrides {
        let key = assignment.split_once('=').map_or("", |(key, _)| key.trim());
        if !ResolvedConfig::RESUME_SETTINGS.contains(&key) {
            bail!(
                "--set {assignment:?} would change the results of the run being resumed; with --resume only {} may change (start a new run for anything else)",
                ResolvedConfig::RESUME_SETTINGS.join(", ")
            );
        }
    }
    let mut table =
        toml::Table::try_from(&resolved.config).context("cannot serialise the config")?;
    for assignment in &overrides {
        config_file::apply_override(&mut table, assignment)?;
    }
    let config: TrainConfig = table.try_into().context("invalid --set value")?;
    let probe =
        dynagoal_envs::make_with(&resolved.env_id, &resolved.config.env, &AssetDir::locate())?;
    let mut changed = config
        .resolve(probe.spec(), resolved.goals, resolved.seed)
        .context("invalid config")?;
    changed.label = resolved.label.clone();
    // A resumed run keeps the kernel it recorded (or moved to above): resolving `auto` again
    // could pick another one on this machine and change the run's results.
    changed.derived.nn_kernel = resolved.derived.nn_kernel;
    changed.derived.nn_kernel_fallback = resolved.derived.nn_kernel_fallback.clone();
    debug_assert!(changed.same_run_as(&resolved));
    // A checkpoint inside an epoch needs that epoch finished too.
    let reached = state.progress.epoch + usize::from(state.progress.cycle > 0);
    if changed.config.schedule.epochs < reached {
        bail!(
            "{} has reached epoch {reached}; --epochs is the run's new total length and must be at least {reached}",
            run_dir.display(),
        );
    }
    resolved = changed;
    text = resolved_text(&resolved)?;
    write_atomically(&run_dir.join(CONFIG_FILE), text.as_bytes())
        .with_context(|| format!("run directory {} is not writable", run_dir.display()))?;
    if resolved.config.schedule.epochs > reached {
        match std::fs::remove_file(run_dir.join(SUMMARY_FILE)) {
            Err(error) if error.kind() != std::io::ErrorKind::NotFound => {
                return Err(error).context("cannot remove the old summary.json");
            }
            _ => {}
        }
    }
    Ok((resolved, text, state))
}

/// The maze coverage plan a run's `[coverage]` table asks for (`None` when it is off).
pub fn coverage_plan(resolved: &ResolvedConfig) -> anyhow::Result<Option<CoveragePlan>> {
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

/// A label names a method in Markdown tables, legends and directory names: keep it to
/// characters that are safe in all three.
fn check_label(label: &str) -> anyhow::Result<()> {
    let allowed = |c: char| c.is_ascii_alphanumeric() || "_-.+".contains(c);
    if label.is_empty() || !label.chars().all(allowed) {
        bail!(
            "--label {label:?}: use letters, digits and _ - . + only (e.g. --label ddf_balanced)"
        );
    }
    Ok(())
}

pub fn run_train(args: TrainArgs) -> anyhow::Result<()> {
    let assets = AssetDir::locate();
    let (resolved, resolved_text, run_dir, resume) = match &args.resume {
        Some(run_dir) => {
            let (resolved, text, state) = prepare_resume(run_dir, &args)?;
            (resolved, text, run_dir.clone(), Some(state))
        }
        None => {
            let env_id = args
                .env
                .clone()
                .context("--env is required (or --resume RUN_DIR)")?;
            let goals = GoalSource::from(args.goals);
            let (mut presets, mut overrides) = args
                .algo
                .map(|algo| config_file::algo_layers(algo.into()))
                .unwrap_or_default();
            presets.extend(args.presets.iter().cloned());
            overrides.extend(args.overrides.iter().cloned());
            if let Some(epochs) = args.epochs {
                overrides.push(format!("schedule.epochs={epochs}"));
            }
            let env_kwargs = args
                .env_kwargs
                .as_deref()
                .map(config_file::parse_env_kwargs)
                .transpose()?;
            let config = config_file::load_with_presets(
                &env_id,
                args.config.as_deref(),
                &presets,
                &overrides,
                env_kwargs.as_ref(),
            )?;
            let probe = dynagoal_envs::make_with(&env_id, &config.env, &assets)?;
            let mut resolved = config
                .resolve(probe.spec(), goals, args.seed)
                .context("invalid config")?;
            if let Some(label) = &args.label {
                check_label(label)?;
            }
            resolved.label = args.label.clone();
            // A coverage table the env cannot honour is refused before a run directory exists.
            coverage_plan(&resolved)?;
            let run_dir = args.run_dir.clone().unwrap_or_else(|| {
                PathBuf::from("runs").join(format!(
                    "{env_id}__{}__seed{}__{}",
                    resolved.method(),
                    args.seed,
                    utc_timestamp()
                ))
            });
            prepare_run_dir(&run_dir)?;
            let text = resolved_text(&resolved)?;
            write_atomically(&run_dir.join(CONFIG_FILE), text.as_bytes())
                .with_context(|| format!("run directory {} is not writable", run_dir.display()))?;
            (resolved, text, run_dir, None)
        }
    };
    if let Some(reason) = &resolved.derived.nn_kernel_fallback {
        eprintln!(
            "nn.kernel = auto: the {} kernel runs: {reason}",
            resolved.derived.nn_kernel.name()
        );
    }
    let coverage = coverage_plan(&resolved)?;
    let schedule = &resolved.config.schedule;
    let threads = schedule.rollout_threads.min(schedule.episodes_per_cycle);
    let envs = (0..threads)
        .map(|_| dynagoal_envs::make_with(&resolved.env_id, &resolved.config.env, &assets))
        .collect::<Result<Vec<_>, _>>()?;

    let mut proposer = build_proposer(&resolved, &run_dir)?;
    let metrics_path = run_dir.join(METRICS_FILE);
    let csv = match &resume {
        Some(state) => CsvSink::resume(&metrics_path, state.progress.epoch)?,
        None => CsvSink::create(&metrics_path)?,
    };
    let mut sinks: Vec<Box<dyn MetricSink>> = vec![Box::new(csv)];
    if !args.no_tensorboard {
        let resumed_at = resume.as_ref().map(|state| state.progress.env_steps);
        let tensorboard = TensorBoardSink::create(&run_dir, resumed_at).with_context(|| {
            format!(
                "cannot create a TensorBoard event file in {} (--no-tensorboard skips it)",
                run_dir.display()
            )
        })?;
        sinks.push(Box::new(tensorboard));
    }
    let bar = if args.quiet {
        ProgressBar::hidden()
    } else {
        let bar = ProgressBar::new((schedule.epochs * schedule.cycles_per_epoch) as u64);
        bar.set_style(
            ProgressStyle::with_template("{prefix} [{bar:30}] {percent:>3}% {msg} | ETA {eta}")
                .expect("static template")
                .progress_chars("=> "),
        );
        let verb = if resume.is_some() {
            "resuming"
        } else {
            "training"
        };
        bar.println(format!(
            "{verb} {} ({} goals, seed {}) -> {}",
            resolved.env_id,
            resolved.goals.name(),
            resolved.seed,
            run_dir.display()
        ));
        bar
    };
    sinks.push(Box::new(ProgressSink {
        bar: bar.clone(),
        cycles_per_epoch: schedule.cycles_per_epoch,
    }));

    // Ctrl-C and SIGTERM finish the current cycle, write a checkpoint and stop.
    let stop = Arc::new(AtomicBool::new(false));
    let handler_stop = Arc::clone(&stop);
    // Only one handler per process; a second `train` in the same process keeps the first.
    let _ = ctrlc::set_handler(move || handler_stop.store(true, Ordering::Relaxed));
    let control = RunControl {
        resume,
        config_toml: &resolved_text,
        stop: &stop,
        coverage: coverage.as_ref(),
    };
    let marker = RunningMarker::create(&run_dir);
    let reward = envs[0]
        .spec()
        .reward
        .context("registered envs have a pure reward")?;
    let result = train(
        &resolved,
        envs,
        &reward,
        proposer.as_mut(),
        &mut sinks,
        &run_dir,
        control,
    );
    drop(marker);
    bar.finish_and_clear();
    let summary = match result {
        Ok(summary) => summary,
        Err(TrainError::Interrupted { epoch, cycle }) => {
            eprintln!(
                "interrupted at epoch {epoch}, cycle {cycle}; checkpoint written. Resume with: {} train --resume {}",
                program_name(),
                run_dir.display()
            );
            std::process::exit(130);
        }
        Err(error) => return Err(error.into()),
    };
    let summary_json = serde_json::json!({
        "epochs": summary.epochs,
        "env_steps": summary.env_steps,
        "final_test_success": summary.final_test_success,
        "wall_time_s": summary.wall_time_s,
    });
    write_atomically(
        &run_dir.join(SUMMARY_FILE),
        summary_json.to_string().as_bytes(),
    )
    .with_context(|| format!("cannot write {SUMMARY_FILE}"))?;
    if !args.quiet {
        print!(
            "{}",
            end_of_run_summary(&summary, schedule.eval_episodes, &run_dir, &program_name())
        );
    }
    Ok(())
}

/// What a user needs when a run ends: how good the policy is (with the interval its few test
/// episodes allow), what it cost, and the next commands.
fn end_of_run_summary(
    summary: &TrainSummary,
    eval_episodes: usize,
    run_dir: &Path,
    program: &str,
) -> String {
    let successes = (summary.final_test_success * eval_episodes as f64).round() as usize;
    let (low, high) = wilson_interval(successes, eval_episodes, Z_95);
    let minutes = summary.wall_time_s / 60.0;
    let dir = run_dir.display();
    format!(
        "done: {epochs} epochs, {steps} env steps in {minutes:.1} min\n\
         final test success {success:.3} [{low:.3}, {high:.3}] (95% Wilson, {eval_episodes} episodes of the last epoch)\n\
         run directory: {dir}\n\
         next:\n  \
           {program} eval {dir} --episodes 200          # success over 200 fresh episodes, with its interval\n  \
           {program} plot curves {dir}                  # the learning curve (PNG + SVG)\n  \
           {program} eval {dir} --episodes 3 --video policy.gif   # watch it\n",
        epochs = summary.epochs,
        steps = summary.env_steps,
        success = summary.final_test_success,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn end_of_run_summary_states_the_interval_and_the_next_commands() {
        let summary = TrainSummary {
            epochs: 20,
            env_steps: 800_000,
            final_test_success: 0.9,
            wall_time_s: 1_020.0,
        };
        let text = end_of_run_summary(&summary, 10, Path::new("runs/push"), "./dynagoal");
        // 9 of 10: Wilson 95% is [0.596, 0.982].
        assert!(
            text.contains("final test success 0.900 [0.596, 0.982]"),
            "{text}"
        );
        assert!(text.contains("800000 env steps in 17.0 min"), "{text}");
        // The commands as the user can run them: with the program as it was invoked.
        for command in [
            "  ./dynagoal eval runs/push --episodes 200",
            "  ./dynagoal plot curves runs/push",
            "  ./dynagoal eval runs/push --episodes 3 --video policy.gif",
        ] {
            assert!(text.contains(command), "{command} missing from {text}");
        }
    }
}
