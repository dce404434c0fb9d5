//! `dynagoal`: the command-line edge. Parses arguments, turns errors into messages, and calls
//! the library crates; no learning or simulation logic lives here.

#![forbid(unsafe_code)]

mod commands;
mod config_file;
mod runs;
mod stats;

use clap::{Parser, Subcommand};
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
    /// Train DDPG + HER; writes a run directory (config.toml, metrics.csv, policy.safetensors).
    Train(commands::train::TrainArgs),
    /// Success rate of a run directory's saved policy on the env's own goals.
    Eval(commands::train::EvalArgs),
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
}

fn main() -> ExitCode {
    match try_main() {
        Ok(()) => ExitCode::SUCCESS,
        Err(error) => {
            eprintln!("error: {error:#}");
            ExitCode::FAILURE
        }
    }
}

fn try_main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    match cli.command {
        Command::Train(args) => commands::train::run_train(args),
        Command::Eval(args) => commands::train::run_eval(args),
        Command::Sweep(args) => commands::sweep::run(*args),
        Command::Plot { command } => commands::plot::run(command),
        Command::Report(args) => commands::report::run(args),
        Command::Env { command } => commands::env::run(command),
        Command::Bench { command } => commands::bench::run(command),
    }
}
