//! `dynagoal sweep`: a grid of envs x goal sources x seeds, one `dynagoal train` process per
//! cell, `--jobs` at a time, into `OUT/<env>__<goals>__seed<S>/`, with `OUT/manifest.json`.
//!
//! Re-running a sweep continues it: finished cells (their run directory has `summary.json`) are
//! skipped, or extended with `train --resume --epochs N` when `--epochs` grew; a cell that
//! stopped after a checkpoint resumes exactly from it; one that stopped before its first
//! checkpoint starts over. The sweep's settings (config, presets, `--set`) must be those of the
//! sweep that made OUT, or resumed cells would silently keep the old ones.
//!
//! `--launcher slurm` submits the cells that are neither finished nor already in the queue as
//! one Slurm job array instead ([`super::slurm`]); `sweep status DIR` reports on either kind.

use super::cells::{Cell, CellState, MANIFEST_FILE, cell_state};
use super::slurm::{Launcher, SlurmArgs};
use super::train::{algorithm_parser, goal_source_parser};
use anyhow::{Context, bail};
use clap::{Args, Subcommand};
use dynagoal_learn::config::Algorithm;
use dynagoal_learn::config::GoalSource;
use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

#[derive(Args)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub struct SweepArgs {
    #[command(subcommand)]
    command: Option<SweepCommand>,
    /// Env ids, comma-separated.
    #[arg(long, value_delimiter = ',', required = true)]
    envs: Vec<String>,
    /// Goal sources, comma-separated (env, ddf, mega, omega).
    #[arg(long, value_parser = goal_source_parser(), value_delimiter = ',', default_value = "env")]
    goals: Vec<GoalSource>,
    /// Every cell's `train --algo` (ddpg, sac, tqc); default: the config's agent.algo.
    #[arg(long, value_parser = algorithm_parser())]
    algo: Option<Algorithm>,
    /// Seeds: a range `0-3`, a list `0,2,5`, or both `0-2,7`.
    #[arg(long, default_value = "0", allow_hyphen_values = true)]
    seeds: String,
    #[arg(long, allow_negative_numbers = true)]
    epochs: Option<usize>,
    #[arg(long)]
    config: Option<PathBuf>,
    #[arg(long = "preset", value_name = "NAME")]
    presets: Vec<String>,
    #[arg(long = "set", value_name = "KEY=VALUE", allow_hyphen_values = true)]
    overrides: Vec<String>,
    /// Env keyword arguments (JSON) for every cell, as `train --env-kwargs`.
    #[arg(long, value_name = "JSON")]
    env_kwargs: Option<String>,
    /// Every cell's `train --label` (one sweep directory per labelled variant).
    #[arg(long, value_name = "NAME")]
    label: Option<String>,
    /// Directory holding one run directory per cell.
    #[arg(long, required = true)]
    out: Option<PathBuf>,
    /// Cells trained at once; default: the number of cores (with slurm: no limit).
    #[arg(long, allow_negative_numbers = true)]
    jobs: Option<usize>,
    /// Where cells run: local processes, or one Slurm job array (needs a shared file system).
    #[arg(long, value_enum, default_value = "local")]
    launcher: Launcher,
    #[command(flatten)]
    slurm: SlurmArgs,
}

#[derive(Subcommand)]
enum SweepCommand {
    /// Each cell's state (finished, running, resumable, failed...) and squeue's view.
    Status {
        /// A directory made by `dynagoal sweep --out`.
        dir: PathBuf,
    },
}

/// `0-3,7` -> [0, 1, 2, 3, 7].
pub fn parse_seeds(text: &str) -> anyhow::Result<Vec<u64>> {
    let mut seeds = Vec::new();
    for part in text.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        match part.split_once('-') {
            Some((low, high)) => {
                let (low, high): (u64, u64) = (
                    low.parse()
                        .with_context(|| format!("--seeds: {low:?} is not a seed"))?,
                    high.parse()
                        .with_context(|| format!("--seeds: {high:?} is not a seed"))?,
                );
                if low > high {
                    bail!("--seeds: range {part} is empty");
                }
                seeds.extend(low..=high);
            }
            None => seeds.push(
                part.parse()
                    .with_context(|| format!("--seeds: {part:?} is not a seed"))?,
            ),
        }
    }
    if seeds.is_empty() {
        bail!("--seeds: no seeds given");
    }
    seeds.dedup();
    Ok(seeds)
}

/// How a pending cell is started.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Start {
    Fresh,
    Resume,
}

/// Refuses to continue a sweep directory made with other settings.
fn check_same_settings(out: &Path, manifest: &serde_json::Value) -> anyhow::Result<()> {
    let Ok(text) = std::fs::read_to_string(out.join(MANIFEST_FILE)) else {
        return Ok(());
    };
    let previous: serde_json::Value = serde_json::from_str(&text)
        .with_context(|| format!("{} is not valid JSON", out.join(MANIFEST_FILE).display()))?;
    for key in ["config", "algo", "presets", "set", "env_kwargs"] {
        if previous[key] != manifest[key] {
            bail!(
                "{} was made by a sweep with other settings ({key}: {} then, {} now); its unfinished cells would resume with the old ones: use a new --out, or the same settings",
                out.display(),
                previous[key],
                manifest[key]
            );
        }
    }
    Ok(())
}

/// `manifest` with the envs, goal sources, seeds and cells of the sweeps that wrote into `out`
/// before (a sweep run one seed at a time into one directory), earlier ones first, so the
/// manifest lists every cell the directory holds.
fn with_earlier_cells(out: &Path, manifest: serde_json::Value) -> serde_json::Value {
    let previous: Option<serde_json::Value> = std::fs::read_to_string(out.join(MANIFEST_FILE))
        .ok()
        .and_then(|text| serde_json::from_str(&text).ok());
    match previous {
        Some(previous) => merged_manifest(&previous, manifest),
        None => manifest,
    }
}

fn merged_manifest(
    previous: &serde_json::Value,
    mut manifest: serde_json::Value,
) -> serde_json::Value {
    for key in ["envs", "goals", "seeds", "cells"] {
        let mut union: Vec<serde_json::Value> =
            previous[key].as_array().cloned().unwrap_or_default();
        for value in manifest[key].as_array().cloned().unwrap_or_default() {
            if !union.contains(&value) {
                union.push(value);
            }
        }
        manifest[key] = serde_json::Value::Array(union);
    }
    manifest
}

/// The `dynagoal` arguments that run `cell` in `run_dir`.
fn train_arguments(cell: &Cell, start: Start, args: &SweepArgs, run_dir: &Path) -> Vec<OsString> {
    let mut arguments: Vec<OsString> = Vec::new();
    let mut push = |words: &[&str]| arguments.extend(words.iter().map(OsString::from));
    if start == Start::Resume {
        push(&["train", "--quiet", "--resume"]);
        arguments.push(run_dir.into());
        if let Some(epochs) = args.epochs {
            arguments.extend(["--epochs".into(), epochs.to_string().into()]);
        }
        return arguments;
    }
    push(&[
        "train",
        "--env",
        &cell.env,
        "--goals",
        cell.goals.name(),
        "--seed",
        &cell.seed.to_string(),
        "--quiet",
    ]);
    arguments.extend(["--run-dir".into(), run_dir.into()]);
    if let Some(epochs) = args.epochs {
        arguments.extend(["--epochs".into(), epochs.to_string().into()]);
    }
    if let Some(config) = &args.config {
        arguments.extend(["--config".into(), config.into()]);
    }
    if let Some(algo) = args.algo {
        arguments.extend(["--algo".into(), algo.name().into()]);
    }
    for preset in &args.presets {
        arguments.extend(["--preset".into(), preset.into()]);
    }
    for assignment in &args.overrides {
        arguments.extend(["--set".into(), assignment.into()]);
    }
    if let Some(json) = &args.env_kwargs {
        arguments.extend(["--env-kwargs".into(), json.into()]);
    }
    if let Some(label) = &args.label {
        arguments.extend(["--label".into(), label.into()]);
    }
    arguments
}

fn spawn(
    cell: &Cell,
    start: Start,
    args: &SweepArgs,
    run_dir: &Path,
    log: &Path,
) -> anyhow::Result<Child> {
    let executable = std::env::current_exe().context("cannot find the dynagoal executable")?;
    let mut command = Command::new(executable);
    command.args(train_arguments(cell, start, args, run_dir));
    let how = match start {
        Start::Fresh => "fresh",
        Start::Resume => "resume",
    };
    start_logged(command, cell, log, how)
}

fn start_logged(mut command: Command, cell: &Cell, log: &Path, how: &str) -> anyhow::Result<Child> {
    use std::io::Write;
    // Appends, so a resumed cell's log keeps what the interrupted run wrote; each attempt
    // starts with a `==` line, so `sweep status` reports only the latest attempt's error.
    let mut log_file = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(log)
        .with_context(|| format!("cannot create {}", log.display()))?;
    writeln!(log_file, "== dynagoal sweep: {how}, local process")?;
    command
        .stdin(Stdio::null())
        .stdout(log_file.try_clone()?)
        .stderr(log_file);
    command
        .spawn()
        .with_context(|| format!("cannot start the run {}", cell.name()))
}

pub fn run(args: SweepArgs) -> anyhow::Result<()> {
    if let Some(SweepCommand::Status { dir }) = &args.command {
        return super::sweep_status::run(dir);
    }
    let out = args.out.clone().context("--out is required")?;
    // Slurm tasks may start in another directory on another node: absolute paths only.
    let out = match args.launcher {
        Launcher::Local => out,
        Launcher::Slurm => std::path::absolute(&out)
            .with_context(|| format!("cannot make {} absolute", out.display()))?,
    };
    let slurm_options = match args.launcher {
        Launcher::Slurm => Some(args.slurm.resolve()?),
        Launcher::Local => None,
    };
    let seeds = parse_seeds(&args.seeds)?;
    let mut cells = Vec::new();
    for env in &args.envs {
        for goals in &args.goals {
            for &seed in &seeds {
                cells.push(Cell {
                    env: env.clone(),
                    goals: *goals,
                    seed,
                });
            }
        }
    }
    std::fs::create_dir_all(&out).with_context(|| format!("cannot create {}", out.display()))?;
    let logs = out.join("logs");
    std::fs::create_dir_all(&logs)?;
    let manifest = serde_json::json!({
        "envs": args.envs,
        "goals": args.goals.iter().map(|goals| goals.name()).collect::<Vec<_>>(),
        "seeds": seeds, "epochs": args.epochs,
        "config": args.config, "algo": args.algo.map(Algorithm::name), "presets": args.presets, "set": args.overrides,
        "env_kwargs": args.env_kwargs,
        "label": args.label,
        "cells": cells.iter().map(Cell::name).collect::<Vec<_>>(),
    });
    check_same_settings(&out, &manifest)?;
    let manifest = with_earlier_cells(&out, manifest);
    dynagoal_learn::fs::write_atomically(
        &out.join(MANIFEST_FILE),
        serde_json::to_string_pretty(&manifest)?.as_bytes(),
    )?;

    let jobs = args
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
        .max(1);
    let queue = match args.launcher {
        Launcher::Slurm => super::slurm::queue(&out),
        Launcher::Local => None,
    };
    let mut pending = Vec::new();
    for (index, cell) in cells.iter().enumerate() {
        let run_dir = out.join(cell.name());
        if let Some(task) = queue
            .as_ref()
            .and_then(|queue| queue.get(&index))
            .filter(|task| task.active())
        {
            println!(
                "queued   {} (slurm task {}: {})",
                cell.name(),
                task.task_id,
                task.state
            );
            continue;
        }
        match cell_state(&run_dir) {
            CellState::Finished { epochs } if args.epochs.is_none_or(|wanted| epochs >= wanted) => {
                println!("skip     {} (finished)", cell.name());
            }
            CellState::Finished { epochs } => {
                println!("extend   {} (finished at {epochs} epochs)", cell.name());
                pending.push((cell.clone(), Start::Resume));
            }
            CellState::Interrupted => {
                println!("resume   {} (from its checkpoint)", cell.name());
                pending.push((cell.clone(), Start::Resume));
            }
            CellState::Unfinished => {
                println!(
                    "restart  {} (stopped before its first checkpoint)",
                    cell.name()
                );
                std::fs::remove_dir_all(&run_dir)
                    .with_context(|| format!("cannot clear {}", run_dir.display()))?;
                pending.push((cell.clone(), Start::Fresh));
            }
            CellState::New => pending.push((cell.clone(), Start::Fresh)),
        }
    }
    if let Some(options) = &slurm_options {
        let indices: Vec<usize> = pending
            .iter()
            .filter_map(|(cell, _)| cells.iter().position(|c| c == cell))
            .collect();
        if indices.is_empty() {
            println!("nothing to submit: every cell is finished or in the queue");
            return Ok(());
        }
        let fresh = |index: usize| {
            let cell = &cells[index];
            train_arguments(cell, Start::Fresh, &args, &out.join(cell.name()))
        };
        let submission = super::slurm::Submission {
            out: &out,
            cells: &cells,
            pending: &indices,
            fresh_arguments: &fresh,
            epochs: args.epochs,
            jobs: args.jobs,
        };
        let job_id = super::slurm::submit(&submission, options)?;
        println!(
            "{}",
            super::slurm::describe_submission(&job_id, &indices, &out)
        );
        return Ok(());
    }
    let mut running: Vec<(Cell, Child)> = Vec::new();
    let mut failed = Vec::new();
    let mut queue = pending.into_iter();
    loop {
        while running.len() < jobs {
            let Some((cell, start)) = queue.next() else {
                break;
            };
            let run_dir = out.join(cell.name());
            let child = spawn(
                &cell,
                start,
                &args,
                &run_dir,
                &logs.join(format!("{}.log", cell.name())),
            )?;
            println!("start    {}", cell.name());
            running.push((cell, child));
        }
        if running.is_empty() {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(200));
        let mut index = 0;
        while index < running.len() {
            if let Some(status) = running[index].1.try_wait()? {
                let (cell, _) = running.swap_remove(index);
                if status.success() {
                    println!("done     {}", cell.name());
                } else {
                    println!(
                        "FAILED   {} (see {})",
                        cell.name(),
                        logs.join(format!("{}.log", cell.name())).display()
                    );
                    failed.push(cell.name());
                }
            } else {
                index += 1;
            }
        }
    }
    if !failed.is_empty() {
        bail!(
            "{} of {} cells failed: {}",
            failed.len(),
            cells.len(),
            failed.join(", ")
        );
    }
    println!("sweep complete: {} cells in {}", cells.len(), out.display());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seeds_parse_ranges_and_lists() {
        assert_eq!(parse_seeds("0-3").unwrap(), vec![0, 1, 2, 3]);
        assert_eq!(parse_seeds("0-2,7").unwrap(), vec![0, 1, 2, 7]);
        assert_eq!(parse_seeds("5").unwrap(), vec![5]);
        assert!(parse_seeds("3-1").is_err());
        assert!(parse_seeds("a").is_err());
        assert!(parse_seeds("").is_err());
    }
}
