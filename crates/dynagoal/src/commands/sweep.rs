//! `dynagoal sweep`: a grid of envs x goal sources x seeds, one `dynagoal train` process per
//! cell, `--jobs` at a time, into `OUT/<env>__<goals>__seed<S>/`, with `OUT/manifest.json`.
//!
//! Re-running skips finished cells (their run directory has `summary.json`). A cell that
//! started but did not finish is restarted from scratch, and the sweep says so: exact resume
//! from checkpoints is not implemented yet.

use super::train::{CONFIG_FILE, SUMMARY_FILE};
use anyhow::{Context, bail};
use clap::Args;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

pub const MANIFEST_FILE: &str = "manifest.json";

#[derive(Args)]
pub struct SweepArgs {
    /// Env ids, comma-separated.
    #[arg(long, value_delimiter = ',', required = true)]
    envs: Vec<String>,
    /// Goal sources, comma-separated (env, ddf).
    #[arg(long, value_delimiter = ',', default_value = "env")]
    goals: Vec<String>,
    /// Seeds: a range `0-3`, a list `0,2,5`, or both `0-2,7`.
    #[arg(long, default_value = "0")]
    seeds: String,
    #[arg(long)]
    epochs: Option<usize>,
    #[arg(long)]
    config: Option<PathBuf>,
    #[arg(long = "preset", value_name = "NAME")]
    presets: Vec<String>,
    #[arg(long = "set", value_name = "KEY=VALUE")]
    overrides: Vec<String>,
    /// Directory holding one run directory per cell.
    #[arg(long)]
    out: PathBuf,
    /// Cells trained at once; default: the number of cores.
    #[arg(long)]
    jobs: Option<usize>,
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

#[derive(Clone, Debug, PartialEq)]
pub struct Cell {
    pub env: String,
    pub goals: String,
    pub seed: u64,
}

impl Cell {
    pub fn name(&self) -> String {
        format!("{}__{}__seed{}", self.env, self.goals, self.seed)
    }
}

/// What to do with a cell's run directory.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CellState {
    Finished,
    /// Started earlier and stopped before the end.
    Unfinished,
    New,
}

pub fn cell_state(run_dir: &Path) -> CellState {
    if run_dir.join(SUMMARY_FILE).is_file() {
        CellState::Finished
    } else if run_dir.join(CONFIG_FILE).exists() {
        CellState::Unfinished
    } else {
        CellState::New
    }
}

fn spawn(cell: &Cell, args: &SweepArgs, run_dir: &Path, log: &Path) -> anyhow::Result<Child> {
    let executable = std::env::current_exe().context("cannot find the dynagoal executable")?;
    let mut command = Command::new(executable);
    command.args([
        "train",
        "--env",
        &cell.env,
        "--goals",
        &cell.goals,
        "--seed",
        &cell.seed.to_string(),
        "--quiet",
    ]);
    command.arg("--run-dir").arg(run_dir);
    if let Some(epochs) = args.epochs {
        command.args(["--epochs", &epochs.to_string()]);
    }
    if let Some(config) = &args.config {
        command.arg("--config").arg(config);
    }
    for preset in &args.presets {
        command.args(["--preset", preset]);
    }
    for assignment in &args.overrides {
        command.args(["--set", assignment]);
    }
    let log_file =
        std::fs::File::create(log).with_context(|| format!("cannot create {}", log.display()))?;
    command
        .stdin(Stdio::null())
        .stdout(log_file.try_clone()?)
        .stderr(log_file);
    command
        .spawn()
        .with_context(|| format!("cannot start the run {}", cell.name()))
}

pub fn run(args: SweepArgs) -> anyhow::Result<()> {
    let seeds = parse_seeds(&args.seeds)?;
    for goals in &args.goals {
        if !["env", "ddf"].contains(&goals.as_str()) {
            bail!("--goals: unknown goal source {goals:?}; valid: env, ddf");
        }
    }
    let mut cells = Vec::new();
    for env in &args.envs {
        for goals in &args.goals {
            for &seed in &seeds {
                cells.push(Cell {
                    env: env.clone(),
                    goals: goals.clone(),
                    seed,
                });
            }
        }
    }
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;
    let logs = args.out.join("logs");
    std::fs::create_dir_all(&logs)?;
    let manifest = serde_json::json!({
        "envs": args.envs, "goals": args.goals, "seeds": seeds, "epochs": args.epochs,
        "config": args.config, "presets": args.presets, "set": args.overrides,
        "cells": cells.iter().map(Cell::name).collect::<Vec<_>>(),
    });
    dynagoal_learn::policy::write_atomically(
        &args.out.join(MANIFEST_FILE),
        serde_json::to_string_pretty(&manifest)?.as_bytes(),
    )?;

    let jobs = args
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
        .max(1);
    let mut pending = Vec::new();
    for cell in &cells {
        let run_dir = args.out.join(cell.name());
        match cell_state(&run_dir) {
            CellState::Finished => println!("skip     {} (finished)", cell.name()),
            CellState::Unfinished => {
                println!(
                    "restart  {} (unfinished; resume from checkpoints is not implemented yet, so it starts over)",
                    cell.name()
                );
                std::fs::remove_dir_all(&run_dir)
                    .with_context(|| format!("cannot clear {}", run_dir.display()))?;
                pending.push(cell.clone());
            }
            CellState::New => pending.push(cell.clone()),
        }
    }
    let mut running: Vec<(Cell, Child)> = Vec::new();
    let mut failed = Vec::new();
    let mut queue = pending.into_iter();
    loop {
        while running.len() < jobs {
            let Some(cell) = queue.next() else { break };
            let run_dir = args.out.join(cell.name());
            let child = spawn(
                &cell,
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
    println!(
        "sweep complete: {} cells in {}",
        cells.len(),
        args.out.display()
    );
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

    #[test]
    fn cells_are_finished_unfinished_or_new() {
        let dir = std::env::temp_dir().join(format!("dynagoal-sweep-state-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        assert_eq!(cell_state(&dir.join("missing")), CellState::New);
        std::fs::write(dir.join(CONFIG_FILE), "").unwrap();
        assert_eq!(cell_state(&dir), CellState::Unfinished);
        std::fs::write(dir.join(SUMMARY_FILE), "{}").unwrap();
        assert_eq!(cell_state(&dir), CellState::Finished);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
