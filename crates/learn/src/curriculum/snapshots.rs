//! Goal snapshots (`goals.csv`), the paper's Figures 4-5 for every goal source: every
//! `snapshots.every` epochs, from one fixed initial state, the goals the proposer would give and
//! the env's own goals beside them.

use crate::metrics::EpochRowsFile;
use dynagoal_core::GoalObservation;
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::num::NonZeroUsize;
use std::ops::Range;
use std::path::PathBuf;

/// Goal snapshots of a run: `epoch,env_steps,kind,x,y,z`.
pub const GOALS_FILE: &str = "goals.csv";

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SnapshotConfig {
    /// Record a snapshot every this many epochs; none when absent.
    pub every: Option<NonZeroUsize>,
    /// Goals per snapshot: this many proposals, and this many env goals.
    pub goals: usize,
}

impl Default for SnapshotConfig {
    fn default() -> Self {
        Self {
            every: NonZeroUsize::new(5),
            goals: 100,
        }
    }
}

impl SnapshotConfig {
    /// Whether a snapshot is due at the end of `epoch` (0-based).
    pub fn due(&self, epoch: usize) -> bool {
        self.every
            .is_some_and(|every| (epoch + 1).is_multiple_of(every.get()))
    }
}

/// Appends goal snapshots to `goals.csv`. Each snapshot writes the initial state's gripper
/// (when the env names one) and achieved goal, the env's goals (`env_goal`), then the proposed
/// goals (`proposed_goal`); `z` is empty for 2-D goals.
pub struct GoalSnapshots {
    rows: EpochRowsFile,
}

const HEADER: &str = "epoch,env_steps,kind,x,y,z";

impl GoalSnapshots {
    pub fn new(path: PathBuf) -> Self {
        Self {
            rows: EpochRowsFile::new(path, HEADER),
        }
    }

    /// Continues a resumed run's `goals.csv`, dropping snapshots from `next_epoch` on.
    pub fn resume(path: PathBuf, next_epoch: usize) -> std::io::Result<Self> {
        Ok(Self {
            rows: EpochRowsFile::resume(path, HEADER, next_epoch)?,
        })
    }

    pub fn append(
        &mut self,
        (epoch, env_steps): (usize, u64),
        initial: &GoalObservation,
        effector_position: Option<Range<usize>>,
        env_goals: &[Vec<f64>],
        proposed_goals: &[Vec<f64>],
    ) -> std::io::Result<()> {
        let file = self.rows.writer()?;
        let mut row = |kind: &str, point: &[f64]| -> std::io::Result<()> {
            let z = point.get(2).map_or(String::new(), |z| z.to_string());
            writeln!(
                file,
                "{epoch},{env_steps},{kind},{},{},{z}",
                point[0], point[1]
            )
        };
        if let Some(range) = effector_position {
            row("initial_gripper", &initial.observation[range])?;
        }
        row("initial_achieved_goal", &initial.achieved_goal)?;
        for goal in env_goals {
            row("env_goal", goal)?;
        }
        for goal in proposed_goals {
            row("proposed_goal", goal)?;
        }
        file.flush()
    }
}
