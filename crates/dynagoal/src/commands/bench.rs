//! `dynagoal bench`: throughput benchmarks. Numbers are medians over repeats because the shared
//! machines are noisy; every run prints its settings so a figure can be reproduced.

use anyhow::Context;
use clap::{Args, Subcommand};
use dynagoal_core::{EnvKwargs, GoalObservation, ResetOptions, SeedTree};
use dynagoal_envs::AssetDir;
use dynagoal_learn::config::{Algorithm, UpdateCount};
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
    /// Also time stable-baselines3 on the same recipe in this run, with this Python (the venv of
    /// scripts/torch_reference_venv.sh, which prints its path), and print dynagoal's ratio to it.
    #[arg(long, value_name = "PYTHON")]
    sb3: Option<String>,
    /// Timed env steps of the stable-baselines3 run (after a warm-up of two cycles). TQC/SAC
    /// with rl-zoo's recipe run at ~1-2 env steps/s there: give them ~100.
    #[arg(long, default_value_t = 2000)]
    sb3_steps: usize,
    /// torch threads of the stable-baselines3 run [default: the threads dynagoal's run uses:
    /// its rollout threads, or 2 with the two-thread update]. On an idle 2-core machine two were
    /// sb3's faster setting (DDPG 1-worker recipe: 181 vs 144 env steps/s); on a busy one, far
    /// slower: time on an idle machine.
    #[arg(long)]
    sb3_threads: Option<usize>,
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
    let kwargs = dynagoal_run::config_file::env_kwargs_arg(args.env_kwargs.as_deref())?;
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

/// Keeps the per-epoch rates, and where each epoch's time went.
#[derive(Default)]
struct Rates {
    rates: Vec<f64>,
    /// Per epoch: its wall time and its phases' (the loop's `*_time_s` columns).
    times: Vec<(f64, dynagoal_learn::metrics::PhaseTimes)>,
    last_wall_time_s: f64,
}

impl dynagoal_learn::metrics::MetricSink for Rates {
    fn epoch(&mut self, metrics: &dynagoal_learn::metrics::EpochMetrics) -> std::io::Result<()> {
        self.rates.push(metrics.env_steps_per_s);
        self.times.push((
            metrics.wall_time_s - self.last_wall_time_s,
            metrics.phase_times,
        ));
        self.last_wall_time_s = metrics.wall_time_s;
        Ok(())
    }
}

fn bench_train(args: TrainBenchArgs) -> anyhow::Result<()> {
    // A recipe stable-baselines3 cannot run fails before minutes of training, not after.
    if args.sb3.is_some() {
        sb3_recipe(&bench_config(&args, args.schedules[0].schedule())?)?;
    }
    let mut rates = Vec::new();
    for schedule in &args.schedules {
        let value = bench_train_schedule(&args, schedule.schedule())?;
        let baseline = *rates.first().unwrap_or(&value);
        println!(
            "  {}: {:.2}x the {} schedule",
            schedule.schedule().name(),
            value / baseline,
            args.schedules[0].schedule().name()
        );
        rates.push(value);
    }
    if let Some(python) = args.sb3.as_deref() {
        let resolved = bench_config(&args, args.schedules[0].schedule())?;
        let sb3 = sb3_steps_per_second(python, &resolved, &args)?;
        println!("stable-baselines3, same recipe: {sb3:.1} env steps/s");
        for (schedule, rate) in args.schedules.iter().zip(&rates) {
            println!(
                "  dynagoal {}: {:.2}x stable-baselines3",
                schedule.schedule().name(),
                rate / sb3
            );
        }
    }
    Ok(())
}

/// The resolved config `bench train` times: the task's presets, `--preset`s and `--set`s, one
/// warm-up epoch more than `--epochs`, and `schedule`.
fn bench_config(
    args: &TrainBenchArgs,
    schedule: dynagoal_learn::config::RolloutSchedule,
) -> anyhow::Result<dynagoal_learn::config::ResolvedConfig> {
    let mut overrides = args.overrides.clone();
    overrides.push(format!("schedule.epochs={}", args.epochs + 1));
    let mut config = dynagoal_run::config_file::load_with_presets(
        &args.env,
        None,
        &args.presets,
        &overrides,
        None,
    )?;
    config.schedule.rollouts = schedule;
    let probe = dynagoal_envs::make_with(&args.env, &config.env, &AssetDir::locate())?;
    Ok(config.resolve(probe.spec(), dynagoal_learn::config::GoalSource::Env, 0)?)
}

/// The command line of scripts/bench_sb3.py for the recipe `resolved` trains: the same loop,
/// networks, batch, discount, Polyak rate, learning rate, noise and HER k.
fn sb3_recipe(resolved: &dynagoal_learn::config::ResolvedConfig) -> anyhow::Result<Vec<String>> {
    use dynagoal_learn::replay::Relabel;
    let config = &resolved.config;
    let Relabel::Future { k } = config.replay.relabel else {
        anyhow::bail!(
            "the stable-baselines3 comparison needs HER \"future\" relabelling (its HerReplayBuffer); \
             this recipe has replay.relabel = none: drop --sb3 or the override"
        );
    };
    let join = |widths: &[usize]| {
        widths
            .iter()
            .map(usize::to_string)
            .collect::<Vec<_>>()
            .join(",")
    };
    let (hidden, learning_rate, tau, critics, max_action) = match config.agent.algo {
        Algorithm::Ddpg => {
            anyhow::ensure!(
                config.ddpg.actor_lr == config.ddpg.critic_lr,
                "stable-baselines3's DDPG has one learning rate; this recipe's actor_lr {} and \
                 critic_lr {} differ: set them equal to compare",
                config.ddpg.actor_lr,
                config.ddpg.critic_lr
            );
            (
                join(&config.ddpg.hidden),
                config.ddpg.actor_lr,
                1.0 - config.ddpg.polyak,
                2,
                config.ddpg.max_action,
            )
        }
        Algorithm::Sac | Algorithm::Tqc => (
            join(&config.sac.hidden),
            config.sac.learning_rate,
            config.sac.tau,
            config.sac.critics,
            config.sac.max_action,
        ),
    };
    // Gymnasium's AntMaze rejects dynagoal's flip termination: the script adds it as a wrapper.
    let mut env_kwargs = config.env.clone();
    let terminate_when_flipped = env_kwargs.terminate_when_flipped.take().unwrap_or(false);
    let mut recipe = vec![
        format!("--algo={}", config.agent.algo.name()),
        format!("--env={}", resolved.env_id),
        format!("--env-kwargs={}", serde_json::to_string(&env_kwargs)?),
        format!("--hidden={hidden}"),
        format!("--critics={critics}"),
        format!("--batch-size={}", config.agent.batch_size),
        format!("--gamma={}", resolved.derived.discount),
        format!("--tau={tau:.6}"),
        format!("--learning-rate={learning_rate}"),
        format!("--noise={}", config.agent.gaussian_noise),
        format!("--her-k={k}"),
        format!(
            "--episodes-per-cycle={}",
            config.schedule.episodes_per_cycle
        ),
        format!("--updates-per-cycle={}", config.agent.updates_per_cycle),
        // The actor's range as a share of the env's, which sb3 gets from a wrapper.
        format!("--action-scale={max_action}"),
    ];
    if terminate_when_flipped {
        recipe.push("--terminate-when-flipped".to_string());
    }
    if matches!(config.agent.update_count, UpdateCount::PerEnvStep) {
        // The same updates per env step, counted over full-length cycles' worth of steps
        // (sb3's train_freq in steps), so early-ending episodes do not get a cycle's updates.
        recipe.push(format!(
            "--cycle-steps={}",
            config.schedule.episodes_per_cycle * resolved.derived.max_episode_steps
        ));
    }
    recipe.push(format!(
        "--warmup={}",
        2 * config.schedule.episodes_per_cycle * resolved.derived.max_episode_steps
    ));
    Ok(recipe)
}

/// Whether the agent's update runs on two threads (each backbone has its own setting).
fn parallel_update(config: &dynagoal_learn::config::TrainConfig) -> bool {
    match config.agent.algo {
        Algorithm::Ddpg => config.ddpg.parallel_update,
        Algorithm::Sac | Algorithm::Tqc => config.sac.parallel_update,
    }
}

fn sb3_steps_per_second(
    python: &str,
    resolved: &dynagoal_learn::config::ResolvedConfig,
    args: &TrainBenchArgs,
) -> anyhow::Result<f64> {
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../scripts/bench_sb3.py");
    let schedule = &resolved.config.schedule;
    let update_threads = if parallel_update(&resolved.config) {
        2
    } else {
        1
    };
    let dynagoal_threads = schedule
        .rollout_threads
        .min(schedule.episodes_per_cycle)
        .max(update_threads);
    let threads = args.sb3_threads.unwrap_or(dynagoal_threads);
    let mut command = std::process::Command::new(python);
    command
        .arg(&script)
        .args(sb3_recipe(resolved)?)
        .arg(format!("--steps={}", args.sb3_steps))
        .arg(format!("--threads={threads}"));
    println!(
        "stable-baselines3 ({threads} torch threads, {} timed env steps): {}",
        args.sb3_steps,
        sb3_recipe(resolved)?.join(" ")
    );
    let output = command.output().with_context(|| {
        format!(
            "cannot run {python} {}: pass the venv's python, from scripts/torch_reference_venv.sh",
            script.display()
        )
    })?;
    anyhow::ensure!(
        output.status.success(),
        "the stable-baselines3 bench failed (is {python} the venv of scripts/torch_reference_venv.sh?): {}",
        String::from_utf8_lossy(&output.stderr)
    );
    let report: serde_json::Value = serde_json::from_slice(
        output
            .stdout
            .split(|&byte| byte == b'\n')
            .rfind(|line| !line.is_empty())
            .unwrap_or_default(),
    )
    .context("the stable-baselines3 bench printed no JSON")?;
    report["env_steps_per_s"]
        .as_f64()
        .context("the stable-baselines3 bench's JSON has no env_steps_per_s")
}

/// Trains one warm-up and `args.epochs` timed epochs with `schedule`; returns the median env
/// steps/s of the timed epochs.
fn bench_train_schedule(
    args: &TrainBenchArgs,
    schedule: dynagoal_learn::config::RolloutSchedule,
) -> anyhow::Result<f64> {
    let assets = AssetDir::locate();
    let resolved = bench_config(args, schedule)?;
    let schedule = &resolved.config.schedule;
    let threads = schedule.rollout_threads.min(schedule.episodes_per_cycle);
    let mut envs = Vec::new();
    for _ in 0..threads.max(1) {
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
        parallel_update(&resolved.config),
    );
    let mut rates = Rates::default();
    let stop = std::sync::atomic::AtomicBool::new(false);
    let config_toml = String::new();
    // A preset's coverage evaluation is part of its evaluation phase, so the bench runs it.
    let coverage = dynagoal_run::coverage_plan(&resolved)?;
    let control = dynagoal_learn::train::RunControl {
        resume: None,
        config_toml: &config_toml,
        stop: &stop,
        coverage: coverage.as_ref(),
    };
    let reward = envs[0]
        .spec()
        .reward
        .context("registered envs have a pure reward")?;
    let result = dynagoal_learn::train::train(
        &resolved,
        envs,
        &reward,
        &mut dynagoal_learn::curriculum::EnvGoals,
        &mut rates,
        &run_dir,
        control,
    );
    std::fs::remove_dir_all(&run_dir).ok();
    result?;
    let mut timed = rates.rates[1..].to_vec();
    let value = median(&mut timed);
    println!(
        "end-to-end env steps/s: median {value:.0} over {} epochs [{:.0}, {:.0}] (warm-up epoch {:.0})",
        timed.len(),
        timed[0],
        timed[timed.len() - 1],
        rates.rates[0]
    );
    let wall: f64 = rates.times[1..].iter().map(|(wall, _)| wall).sum();
    let share = |phase: fn(&dynagoal_learn::metrics::PhaseTimes) -> f64| {
        100.0
            * rates.times[1..]
                .iter()
                .map(|(_, times)| phase(times))
                .sum::<f64>()
            / wall
    };
    let (collect, update, evaluate) = (
        share(|times| times.collect_s),
        share(|times| times.update_s),
        share(|times| times.evaluate_s),
    );
    println!(
        "  wall time of the timed epochs: collect {collect:.1}%, update {update:.1}%{}, evaluate {evaluate:.1}%, the rest {:.1}%",
        if schedule.rollouts == dynagoal_learn::config::RolloutSchedule::Overlapped {
            " (with the next cycle's collection beside it)"
        } else {
            ""
        },
        100.0 - collect - update - evaluate,
    );
    Ok(value)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args(presets: &[&str]) -> TrainBenchArgs {
        TrainBenchArgs {
            env: "PointReach-v0".to_string(),
            epochs: 1,
            presets: presets.iter().map(|name| name.to_string()).collect(),
            overrides: Vec::new(),
            schedules: vec![ScheduleArg::Sequential],
            sb3: None,
            sb3_steps: 100,
            sb3_threads: None,
        }
    }

    fn resolved(presets: &[&str]) -> dynagoal_learn::config::ResolvedConfig {
        bench_config(
            &args(presets),
            dynagoal_learn::config::RolloutSchedule::Sequential,
        )
        .unwrap()
    }

    #[test]
    fn the_sb3_recipe_is_the_one_dynagoal_trains() {
        // PointReach's own preset (configs/point_reach.toml: 2 x 64, 20 updates a cycle, a
        // fixed 0.95), the 1-worker loop over it, baselines' polyak 0.95 as sb3's tau.
        let contains_all = |presets: &[&str], expected: &[&str]| {
            let recipe = sb3_recipe(&resolved(presets)).unwrap();
            for argument in expected {
                assert!(
                    recipe.contains(&argument.to_string()),
                    "{argument} not in {recipe:?}"
                );
            }
        };
        contains_all(
            &["her_1_worker"],
            &[
                "--algo=ddpg",
                "--env=PointReach-v0",
                "--env-kwargs={}",
                "--hidden=64,64",
                "--batch-size=256",
                "--gamma=0.95",
                "--tau=0.050000",
                "--learning-rate=0.001",
                "--noise=0.2",
                "--her-k=4",
                "--episodes-per-cycle=2",
                "--updates-per-cycle=20",
                "--warmup=80",
            ],
        );
        // AntMaze-v5's recipe: the actions x 0.4, the flip termination and the updates per env
        // step reach sb3; the key Gymnasium's AntMaze would reject does not.
        let antmaze = TrainBenchArgs {
            env: "AntMaze_UMaze-v5".to_string(),
            ..args(&[])
        };
        let recipe = sb3_recipe(
            &bench_config(
                &antmaze,
                dynagoal_learn::config::RolloutSchedule::Sequential,
            )
            .unwrap(),
        )
        .unwrap();
        for argument in [
            "--algo=sac",
            "--env-kwargs={\"include_cfrc_ext_in_observation\":false,\"frame_skip\":10}",
            "--hidden=256,256",
            "--gamma=0.99",
            "--updates-per-cycle=140",
            "--action-scale=0.4",
            "--terminate-when-flipped",
            "--cycle-steps=1400",
        ] {
            assert!(
                recipe.contains(&argument.to_string()),
                "{argument} not in {recipe:?}"
            );
        }
        contains_all(
            &["rl_zoo_tqc"],
            &[
                "--algo=tqc",
                "--hidden=512,512,512",
                "--batch-size=2048",
                "--gamma=0.95",
            ],
        );
    }

    #[test]
    fn a_recipe_sb3_cannot_run_is_a_clear_error() {
        let mut no_her = resolved(&["her_1_worker"]);
        no_her.config.replay.relabel = dynagoal_learn::replay::Relabel::None;
        let error = sb3_recipe(&no_her).unwrap_err().to_string();
        assert!(error.contains("relabel"), "{error}");

        let mut two_rates = resolved(&["her_1_worker"]);
        two_rates.config.ddpg.critic_lr = 3e-4;
        let error = sb3_recipe(&two_rates).unwrap_err().to_string();
        assert!(error.contains("critic_lr"), "{error}");

        let missing = TrainBenchArgs {
            sb3: Some("/nonexistent/python".to_string()),
            ..args(&["her_1_worker"])
        };
        let error = format!(
            "{:#}",
            sb3_steps_per_second(
                "/nonexistent/python",
                &resolved(&["her_1_worker"]),
                &missing
            )
            .unwrap_err()
        );
        assert!(error.contains("torch_reference_venv.sh"), "{error}");
    }
}
