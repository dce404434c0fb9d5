//! `dynagoal train`: the command line of a run (`dynagoal_run` is the run itself: config
//! resolution, run directory, resume, the training call), its progress bar, Ctrl-C and the
//! summary it prints.

use anyhow::Context;
use clap::Args;
use clap::builder::{PossibleValue, PossibleValuesParser, TypedValueParser};
use dynagoal_envs::AssetDir;
use dynagoal_learn::config::{Algorithm, GoalSource};
use dynagoal_learn::evaluation::{Z_95, wilson_interval};
use dynagoal_learn::metrics::{EpochMetrics, MetricSink};
use dynagoal_learn::train::TrainSummary;
use dynagoal_run::{
    EnvSource, FreshRun, Front, Notice, Resumption, RunOutcome, Start, TrainOptions, config_file,
};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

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
    #[arg(long, value_parser = goal_source_parser(), default_value = "env")]
    goals: GoalSource,
    /// The backbone: ddpg (baselines' DDPG + HER, the default), sac or tqc (each with rl-zoo's
    /// Fetch recipe, configs/presets/rl_zoo_<algo>.toml, applied before --preset and --set).
    /// Default: the config's agent.algo.
    #[arg(long, value_parser = algorithm_parser(), conflicts_with = "resume")]
    algo: Option<Algorithm>,
    #[arg(long, default_value_t = 0, allow_negative_numbers = true)]
    seed: u64,
    /// TOML config; default: the task's preset from configs/.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Overlay a bundled preset from configs/presets/ (her_1_worker, her_8_workers, her_19_workers,
    /// paper_ddf, ddf_balanced, ddf_competence, ddf_frontier, rl_zoo_sac, rl_zoo_tqc, sac_8_workers,
    /// tqc_8_workers, pointmaze_her_ddpg, antmaze_her_ddpg) or a task config of configs/ by name;
    /// repeatable, applied before --set.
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

/// `--goals`' values: the library's list of goal sources ([`GoalSource::ALL`]), so that a new
/// goal source needs no change here.
pub fn goal_source_parser() -> impl TypedValueParser<Value = GoalSource> {
    let values =
        GoalSource::ALL.map(|goals| PossibleValue::new(goals.name()).help(goals.description()));
    PossibleValuesParser::new(values).map(|name| {
        name.parse::<GoalSource>()
            .expect("a possible value names a goal source")
    })
}

/// `--algo`'s values: the library's list of backbones ([`Algorithm::ALL`]).
pub fn algorithm_parser() -> impl TypedValueParser<Value = Algorithm> {
    let values =
        Algorithm::ALL.map(|algo| PossibleValue::new(algo.name()).help(algo.description()));
    PossibleValuesParser::new(values).map(|name| {
        name.parse::<Algorithm>()
            .expect("a possible value names a backbone")
    })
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

/// What `--resume` or `--env` and the options ask for.
fn start(args: TrainArgs) -> anyhow::Result<Start> {
    if let Some(run_dir) = args.resume {
        return Ok(Start::Resume(Resumption {
            run_dir,
            overrides: args.overrides,
            epochs: args.epochs,
            env: None,
        }));
    }
    let id = args
        .env
        .context("--env is required (or --resume RUN_DIR)")?;
    let env_kwargs = args
        .env_kwargs
        .as_deref()
        .map(config_file::parse_env_kwargs)
        .transpose()?;
    Ok(Start::Fresh(FreshRun {
        env: EnvSource::Registered { id },
        goals: args.goals,
        algo: args.algo,
        seed: args.seed,
        config: args.config,
        presets: args.presets,
        overrides: args.overrides,
        epochs: args.epochs,
        env_kwargs,
        label: args.label,
        run_dir: args.run_dir,
    }))
}

pub fn run_train(args: TrainArgs) -> anyhow::Result<()> {
    let (quiet, tensorboard) = (args.quiet, !args.no_tensorboard);
    let program = program_name();
    let front = Front::Cli {
        program: program.clone(),
    };
    let prepared =
        start(args)?.prepare(&front, AssetDir::locate(), &mut |notice| match notice {
            Notice::Warning(warning) => eprintln!("warning: {warning}"),
            Notice::Note(note) => eprintln!("{note}"),
        })?;
    let resolved = &prepared.resolved;
    let run_dir = prepared.run_dir.clone();
    let schedule = resolved.config.schedule.clone();
    let bar = if quiet {
        ProgressBar::hidden()
    } else {
        let bar = ProgressBar::new((schedule.epochs * schedule.cycles_per_epoch) as u64);
        bar.set_style(
            ProgressStyle::with_template("{prefix} [{bar:30}] {percent:>3}% {msg} | ETA {eta}")
                .expect("static template")
                .progress_chars("=> "),
        );
        let verb = if prepared.is_resumed() {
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
    let progress = ProgressSink {
        bar: bar.clone(),
        cycles_per_epoch: schedule.cycles_per_epoch,
    };

    // Ctrl-C and SIGTERM finish the current cycle, write a checkpoint and stop.
    let stop = Arc::new(AtomicBool::new(false));
    let handler_stop = Arc::clone(&stop);
    // Only one handler per process; a second `train` in the same process keeps the first.
    let _ = ctrlc::set_handler(move || handler_stop.store(true, Ordering::Relaxed));
    let result = prepared.train(TrainOptions {
        tensorboard,
        sinks: vec![Box::new(progress)],
        stop: &stop,
    });
    bar.finish_and_clear();
    match result? {
        RunOutcome::Finished(summary) => {
            if !quiet {
                print!(
                    "{}",
                    end_of_run_summary(&summary, schedule.eval_episodes, &run_dir, &program)
                );
            }
            Ok(())
        }
        RunOutcome::Interrupted { epoch, cycle } => {
            eprintln!(
                "interrupted at epoch {epoch}, cycle {cycle}; checkpoint written. Resume with: {}",
                front.resume_command(&run_dir)
            );
            std::process::exit(130);
        }
    }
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
    fn goals_and_algo_take_every_name_of_the_librarys_lists() {
        use clap::Parser;
        #[derive(Parser)]
        struct Probe {
            #[arg(long, value_parser = goal_source_parser())]
            goals: GoalSource,
            #[arg(long, value_parser = algorithm_parser())]
            algo: Algorithm,
        }
        for (goals, algo) in GoalSource::ALL
            .into_iter()
            .zip(Algorithm::ALL.into_iter().cycle())
        {
            let probe =
                Probe::try_parse_from(["probe", "--goals", goals.name(), "--algo", algo.name()])
                    .unwrap();
            assert_eq!((probe.goals, probe.algo), (goals, algo));
        }
        assert!(Probe::try_parse_from(["probe", "--goals", "omegaa", "--algo", "sac"]).is_err());
    }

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
