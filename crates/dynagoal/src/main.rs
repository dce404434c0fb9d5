//! `dynagoal`: the command-line edge. Parses arguments, turns errors into messages, and calls
//! the library crates; no learning or simulation logic lives here.

#![forbid(unsafe_code)]

mod commands;
mod cpu;
mod help;
mod numbers;
mod runs;
mod stats;
mod video;

use clap::{CommandFactory, FromArgMatches, Parser, Subcommand};
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "dynagoal",
    version,
    about = "Goal-conditioned RL with a dynamical-distance goal curriculum"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Train DDPG, SAC or TQC + HER with a goal source; writes a run directory (config.toml, metrics.csv, policy.safetensors).
    Train(commands::train::TrainArgs),
    /// Success rate (with its 95% interval), return and goal distance of a run directory's
    /// saved policy on the env's own goals; optionally a video of the episodes.
    Eval(commands::eval::EvalArgs),
    /// Figures from run directories (learning curves, goal snapshots).
    Plot {
        #[command(subcommand)]
        command: commands::plot::PlotCommand,
    },
    /// A Markdown summary of run directories.
    Report(commands::report::ReportArgs),
    /// Train a grid of envs x goal sources x seeds, one process (or Slurm task) per cell;
    /// `sweep status DIR` reports on one.
    Sweep(Box<commands::sweep::SweepArgs>),
    /// Inspect and cross-check environments.
    Env {
        #[command(subcommand)]
        command: commands::env::EnvCommand,
    },
    /// Benchmarks (speed targets are shown here, never in tests).
    Bench {
        #[command(subcommand)]
        command: commands::bench::BenchCommand,
    },
    /// Print a shell completion script (bash, zsh, fish, elvish, powershell).
    Completions {
        #[arg(value_enum)]
        shell: clap_complete::Shell,
    },
}

/// The command line with every subcommand's worked examples.
fn cli_command() -> clap::Command {
    help::with_examples(Cli::command())
}

fn main() -> ExitCode {
    // First, before any vectorised code: a binary built for another CPU says so instead of
    // dying of SIGILL.
    if !cpu::built_for_this_cpu() {
        return ExitCode::FAILURE;
    }
    match try_main() {
        Ok(()) => ExitCode::SUCCESS,
        Err(error) => {
            eprintln!("error: {}", error_message(&error));
            ExitCode::FAILURE
        }
    }
}

/// The error and its causes, each said once (as the Python package says them).
fn error_message(error: &anyhow::Error) -> String {
    dynagoal_run::error_message(error.as_ref())
}

fn try_main() -> anyhow::Result<()> {
    let cli =
        Cli::from_arg_matches(&cli_command().get_matches()).unwrap_or_else(|error| error.exit());
    match cli.command {
        Command::Train(args) => commands::train::run_train(args),
        Command::Eval(args) => commands::eval::run(args),
        Command::Sweep(args) => commands::sweep::run(*args),
        Command::Plot { command } => commands::plot::run(command),
        Command::Report(args) => commands::report::run(args),
        Command::Env { command } => commands::env::run(command),
        Command::Bench { command } => commands::bench::run(command),
        Command::Completions { shell } => {
            clap_complete::generate(
                shell,
                &mut cli_command(),
                "dynagoal",
                &mut std::io::stdout(),
            );
            Ok(())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every subcommand, as its path of names.
    fn subcommand_paths(command: &clap::Command, path: Vec<String>, out: &mut Vec<Vec<String>>) {
        for sub in command.get_subcommands() {
            let mut sub_path = path.clone();
            sub_path.push(sub.get_name().to_string());
            out.push(sub_path.clone());
            subcommand_paths(sub, sub_path, out);
        }
    }

    #[test]
    fn an_error_names_each_cause_once() {
        // As a library error whose message shows its source: the source is said once.
        let error = anyhow::anyhow!("maze_map has no free cell")
            .context("env kwargs for PointMaze_UMaze-v3: maze_map has no free cell")
            .context("invalid config");
        assert_eq!(
            error_message(&error),
            "invalid config: env kwargs for PointMaze_UMaze-v3: maze_map has no free cell"
        );
        let plain = anyhow::anyhow!("no such file").context("cannot read config.toml");
        assert_eq!(
            error_message(&plain),
            "cannot read config.toml: no such file"
        );
    }

    #[test]
    fn every_subcommand_help_ends_with_examples_that_parse() {
        // The root's help, then every subcommand's.
        let mut paths = vec![Vec::new()];
        subcommand_paths(&cli_command(), Vec::new(), &mut paths);
        for path in paths
            .iter()
            .filter(|path| path.first().is_none_or(|name| name != "help"))
        {
            let mut command = cli_command();
            let mut sub = &mut command;
            for name in path {
                sub = sub.find_subcommand_mut(name).unwrap();
            }
            let help = sub.render_long_help().to_string();
            let examples = help
                .split("Examples:")
                .nth(1)
                .unwrap_or_else(|| panic!("{path:?} has no examples"));
            let lines = examples
                .lines()
                .filter(|line| line.trim_start().starts_with("dynagoal "));
            assert!(
                (1..=3).contains(&lines.clone().count()),
                "{path:?}: {examples}"
            );
            for line in lines {
                let words: Vec<&str> = line.split_whitespace().collect();
                assert!(
                    words[1..].starts_with(&path.iter().map(String::as_str).collect::<Vec<_>>()),
                    "{path:?}: {line}"
                );
                if let Err(error) = cli_command().try_get_matches_from(&words) {
                    panic!("{path:?}: example {line:?} does not parse: {error}");
                }
            }
        }
        assert!(
            help::example_lines().count() >= 2 * 8,
            "two or more per top-level command"
        );
    }
}
