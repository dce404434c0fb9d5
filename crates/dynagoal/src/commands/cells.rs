//! A sweep's cells and their run directories' states: what `sweep`, its Slurm launcher and
//! `sweep status` all read, kept below the three so that none imports another in a circle.

use dynagoal_learn::checkpoint::has_checkpoint;
use dynagoal_learn::config::GoalSource;
use dynagoal_run::{CONFIG_FILE, SUMMARY_FILE};
use std::path::Path;

pub const MANIFEST_FILE: &str = "manifest.json";

#[derive(Clone, Debug, PartialEq)]
pub struct Cell {
    pub env: String,
    pub goals: GoalSource,
    pub seed: u64,
}

impl Cell {
    pub fn name(&self) -> String {
        format!("{}__{}__seed{}", self.env, self.goals.name(), self.seed)
    }
}

/// What to do with a cell's run directory.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CellState {
    /// Finished with this many epochs.
    Finished {
        epochs: usize,
    },
    /// Started earlier and stopped after writing a checkpoint.
    Interrupted,
    /// Started earlier and stopped before its first checkpoint.
    Unfinished,
    New,
}

pub fn cell_state(run_dir: &Path) -> CellState {
    let summary = std::fs::read_to_string(run_dir.join(SUMMARY_FILE)).ok();
    let finished_epochs = summary
        .and_then(|text| serde_json::from_str::<serde_json::Value>(&text).ok())
        .and_then(|summary| summary["epochs"].as_u64());
    if let Some(epochs) = finished_epochs {
        CellState::Finished {
            epochs: epochs as usize,
        }
    } else if has_checkpoint(run_dir) {
        CellState::Interrupted
    } else if run_dir.join(CONFIG_FILE).exists() {
        CellState::Unfinished
    } else {
        CellState::New
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use dynagoal_learn::checkpoint::CHECKPOINT_FILE;

    #[test]
    fn cells_are_finished_interrupted_unfinished_or_new() {
        let dir = std::env::temp_dir().join(format!("dynagoal-sweep-state-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        assert_eq!(cell_state(&dir.join("missing")), CellState::New);
        std::fs::write(dir.join(CONFIG_FILE), "").unwrap();
        assert_eq!(cell_state(&dir), CellState::Unfinished);
        std::fs::write(dir.join(CHECKPOINT_FILE), "").unwrap();
        assert_eq!(cell_state(&dir), CellState::Interrupted);
        std::fs::write(dir.join(SUMMARY_FILE), r#"{"epochs":3}"#).unwrap();
        assert_eq!(cell_state(&dir), CellState::Finished { epochs: 3 });
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
