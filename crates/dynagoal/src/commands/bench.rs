//! `dynagoal bench`: throughput benchmarks. Numbers are medians over repeats because the shared
//! machines are noisy; every run prints its settings so a figure can be reproduced.

use anyhow::Context;
use clap::{Args, Subcommand};
use dynagoal_core::{EnvKwargs, GoalObservation, ResetOptions, SeedTree};
use dynagoal_envs::AssetDir;
use rand::Rng;
use std::path::PathBuf;
use std::time::Instant;

#[derive(Subcommand)]
pub enum BenchCommand {
    /// Env steps/s per task on one thread, beside the Python env's figure measured in the same run.
    Env(EnvBenchArgs),
    /// End-to-end training throughput (env steps/s including updates and evaluation) of the
    /// task's preset recipe; each epoch is one timed repeat.
    Train(TrainBenchArgs),
}

#[derive(Args)]
pub struct TrainBenchArgs {
    #[arg(long, default_value = "FetchPush-v4")]
    env: String,
    /// Timed epochs (after one warm-up epoch).
    #[arg(long, default_value_t = 3, allow_negative_numbers = true)]
    epochs: usize,
    /// Bundled presets to overlay, as for `dynagoal train` (e.g. her_1_worker: the recipe of the
    /// stable-baselines3 comparison).
    #[arg(long = "preset", value_name = "NAME")]
    presets: Vec<String>,
    /// Config overrides, as for `dynagoal train`.
    #[arg(long = "set", value_name = "KEY=VALUE", allow_hyphen_values = true)]
    overrides: Vec<String>,
    /// Rollout schedules to time, one after the other in this run (`schedule.rollouts`); the
    /// first is the baseline of the printed ratios.
    #[arg(long, value_delimiter = ',', default_value = "sequential,overlapped")]
    schedules: Vec<ScheduleArg>,
}

/// `schedule.rollouts`' values, as `bench train --schedules` takes them.
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
enum ScheduleArg {
    Sequential,
    Overlapped,
}

impl ScheduleArg {
    fn schedule(self) -> dynagoal_learn::config::RolloutSchedule {
        match self {
            ScheduleArg::Sequential => dynagoal_learn::config::RolloutSchedule::Sequential,
            ScheduleArg::Overlapped => dynagoal_learn::config::RolloutSchedule::Overlapped,
        }
    }
}

#[derive(Args)]
pub struct EnvBenchArgs {
    /// Env ids (comma-separated); default: the four sparse Fetch tasks.
    #[arg(long, value_delimiter = ',')]
    env: Vec<String>,
    /// Steps per timed repeat.
    #[arg(long, default_value_t = 5000, allow_negative_numbers = true)]
    steps: usize,
    #[arg(long, default_value_t = 5, allow_negative_numbers = true)]
    repeats: usize,
    /// Gymnasium's env keyword arguments as a JSON object, for every env benchmarked (and passed
    /// to the Python env as `gym.make(id, **kwargs)`).
    #[arg(long, value_name = "JSON")]
    env_kwargs: Option<String>,
    /// Python with gymnasium-robotics for the reference figure (scripts/reference_venv.sh makes
    /// one); default: .venv-reference/bin/python when it exists. `none` skips it.
    #[arg(long)]
    python: Option<String>,
}

pub fn run(command: BenchCommand) -> anyhow::Result<()> {
    match command {
        BenchCommand::Env(args) => bench_env(args),
        BenchCommand::Train(args) => bench_train(args),
    }
}

pub fn median(values: &mut [f64]) -> f64 {
    values.sort_by(f64::total_cmp);
    let n = values.len();
    if n % 2 == 1 {
        values[n / 2]
    } else {
        0.5 * (values[n / 2 - 1] + values[n / 2])
    }
}

fn rust_steps_per_second(
    id: &str,
    kwargs: &EnvKwargs,
    steps: usize,
    repeats: usize,
) -> anyhow::Result<Vec<f64>> {
    let mut env = dynagoal_envs::make_with(id, kwargs, &AssetDir::locate())?;
    let spec = env.spec().clone();
    let mut rng = SeedTree::new(0).rng("bench/actions");
    let mut observation = GoalObservation::for_spec(&spec);
    let mut action = vec![0.0f32; spec.action_dim];
    let mut run = |count: usize| -> anyhow::Result<f64> {
        env.reset(&ResetOptions::seeded(0), &mut observation)?;
        let start = Instant::now();
        for _ in 0..count {
            action
                .iter_mut()
                .for_each(|a| *a = rng.random_range(-1.0..1.0));
            let outcome = env.step(&action, &mut observation)?;
            if outcome.truncated || outcome.terminated {
                env.reset(&ResetOptions::default(), &mut observation)?;
            }
        }
        Ok(count as f64 / start.elapsed().as_secs_f64())
    };
    run(steps / 10)?;
    (0..repeats).map(|_| run(steps)).collect()
}

fn python_steps_per_second(
    python: &str,
    id: &str,
    kwargs: &EnvKwargs,
    steps: usize,
) -> anyhow::Result<f64> {
    let script =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../scripts/bench_python_env.py");
    let output = std::process::Command::new(python)
        .arg(&script)
        .arg(id)
        .arg(steps.to_string())
        .arg(serde_json::to_string(kwargs)?)
        .output()
        .with_context(|| format!("cannot run {python} {}", script.display()))?;
    anyhow::ensure!(
        output.status.success(),
        "Python bench failed: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    let report: serde_json::Value =
        serde_json::from_slice(&output.stdout).context("Python bench printed no JSON")?;
    report["steps_per_s_median"]
        .as_f64()
        .context("Python bench JSON has no steps_per_s_median")
}

fn bench_env(args: EnvBenchArgs) -> anyhow::Result<()> {
    let ids = if args.env.is_empty() {
        [
            "FetchReach-v4",
            "FetchPush-v4",
            "FetchPickAndPlace-v4",
            "FetchSlide-v4",
        ]
        .map(String::from)
        .to_vec()
    } else {
        args.env
    };
    let kwargs = crate::config_file::env_kwargs_arg(args.env_kwargs.as_deref())?;
    let default_python =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../.venv-reference/bin/python");
    let python = match args.python.as_deref() {
        Some("none") => None,
        Some(path) => Some(path.to_string()),
        None => default_python
            .exists()
            .then(|| default_python.display().to_string()),
    };
    println!(
        "env steps/s, one thread, random actions, {} steps x {} repeats (median [min, max])",
        args.steps, args.repeats
    );
    println!(
        "{:<24} {:>26} {:>12} {:>8}",
        "env", "dynagoal", "python", "ratio"
    );
    for id in &ids {
        let mut rates = rust_steps_per_second(id, &kwargs, args.steps, args.repeats)?;
        let rust = median(&mut rates);
        let (low, high) = (rates[0], rates[rates.len() - 1]);
        let python_rate = python
            .as_deref()
            .map(|python| python_steps_per_second(python, id, &kwargs, args.steps))
            .transpose()?;
        let (python_text, ratio_text) = match python_rate {
            Some(rate) => (format!("{rate:.0}"), format!("{:.2}x", rust / rate)),
            None => ("-".to_string(), "-".to_string()),
        };
        println!(
            "{id:<24} {:>26} {python_text:>12} {ratio_text:>8}",
            format!("{rust:.0} [{low:.0}, {high:.0}]")
        );
    }
    if python.is_none() {
        println!("(no Python reference: run scripts/reference_venv.sh, or pass --python)");
    }
    Ok(())
}

/// Keeps the per-epoch rates.
struct Rates(Vec<f64>);

impl dynagoal_learn::metrics::MetricSink for Rates {
    fn epoch(&mut self, metrics: &dynagoal_learn::metrics::EpochMetrics) -> std::io::Result<()> {
        self.0.push(metrics.env_steps_per_s);
        Ok(())
    }
}

fn bench_train(args: TrainBenchArgs) -> anyhow::Result<()> {
    let mut baseline = None;
    for schedule in &args.schedules {
        let value = bench_train_schedule(&args, schedule.schedule())?;
        let baseline = *baseline.get_or_insert(value);
        println!(
            "  {}: {:.2}x the {} schedule",
            schedule.schedule().name(),
            value / baseline,
            args.schedules[0].schedule().name()
        );
    }
    Ok(())
}

/// Trains one warm-up and `args.epochs` timed epochs with `schedule`; returns the median env
/// steps/s of the timed epochs.
fn bench_train_schedule(
    args: &TrainBenchArgs,
    schedule: dynagoal_learn::config::RolloutSchedule,
) -> anyhow::Result<f64> {
    let assets = AssetDir::locate();
    let mut overrides = args.overrides.clone();
    overrides.push(format!("schedule.epochs={}", args.epochs + 1));
    let mut config =
        crate::config_file::load_with_presets(&args.env, None, &args.presets, &overrides, None)?;
    config.schedule.rollouts = schedule;
    let probe = dynagoal_envs::make_with(&args.env, &config.env, &assets)?;
    let resolved = config.resolve(probe.spec(), dynagoal_learn::config::GoalSource::Env, 0)?;
    let schedule = &resolved.config.schedule;
    let threads = schedule.rollout_threads.min(schedule.episodes_per_cycle);
    let mut envs = vec![probe];
    for _ in 1..threads {
        envs.push(dynagoal_envs::make_with(
            &args.env,
            &resolved.config.env,
            &assets,
        )?);
    }
    let run_dir = std::env::temp_dir().join(format!("dynagoal-bench-train-{}", std::process::id()));
    std::fs::create_dir_all(&run_dir)?;
    println!(
        "{} ({} rollouts): {} cycles x ({} episodes, {} updates of batch {}), {} eval episodes per epoch, {} rollout threads, parallel update {}",
        resolved.env_id,
        schedule.rollouts.name(),
        schedule.cycles_per_epoch,
        schedule.episodes_per_cycle,
        resolved.config.agent.updates_per_cycle,
        resolved.config.agent.batch_size,
        schedule.eval_episodes,
        threads,
        resolved.config.ddpg.parallel_update,
    );
    let mut rates = Rates(Vec::new());
    let stop = std::sync::atomic::AtomicBool::new(false);
    let config_toml = String::new();
    let control = dynagoal_learn::train::RunControl {
        resume: None,
        config_toml: &config_toml,
        stop: &stop,
    };
    let result = dynagoal_learn::train::train(
        &resolved,
        envs,
        &mut dynagoal_learn::curriculum::EnvGoals,
        &mut rates,
        &run_dir,
        control,
    );
    std::fs::remove_dir_all(&run_dir).ok();
    result?;
    let mut timed = rates.0[1..].to_vec();
    let value = median(&mut timed);
    println!(
        "end-to-end env steps/s: median {value:.0} over {} epochs [{:.0}, {:.0}] (warm-up epoch {:.0})",
        timed.len(),
        timed[0],
        timed[timed.len() - 1],
        rates.0[0]
    );
    Ok(value)
}
