//! `dynagoal sweep status DIR`: each cell's state from its run directory and log (finished,
//! running, resumable, failed with its last error line, ...), plus squeue's view of the sweep's
//! Slurm tasks where squeue is available.

use super::cells::{CellState, MANIFEST_FILE, cell_state};
use super::slurm::{self, QueuedTask};
use anyhow::Context;
use dynagoal_run::{CONFIG_FILE, METRICS_FILE, RUNNING_FILE, host_name, read_running_marker};
use std::path::Path;

/// What `status` says about one cell.
#[derive(Clone, Debug, PartialEq)]
pub enum CellStatus {
    Finished {
        epochs: usize,
    },
    /// In the Slurm queue: pending, running or winding down.
    Queued(QueuedTask),
    /// A `train` process is working on it (from its run directory's marker).
    Running {
        host: String,
        pid: u32,
    },
    /// Its last attempt ended with this error line.
    Failed {
        error: String,
        resumable: bool,
    },
    /// Stopped after a checkpoint; the next sweep resumes it.
    Resumable {
        epochs_logged: usize,
    },
    /// Stopped before its first checkpoint; the next sweep starts it over.
    Restarts,
    NotStarted,
}

impl CellStatus {
    pub fn label(&self) -> &'static str {
        match self {
            Self::Finished { .. } => "finished",
            Self::Queued(task) if task.state == "RUNNING" => "running",
            Self::Queued(_) => "queued",
            Self::Running { .. } => "running",
            Self::Failed { .. } => "failed",
            Self::Resumable { .. } => "resumable",
            Self::Restarts => "restarts",
            Self::NotStarted => "not started",
        }
    }

    fn detail(&self) -> String {
        match self {
            Self::Finished { epochs } => format!("{epochs} epochs"),
            Self::Queued(task) if task.reason == "None" => {
                format!("slurm task {} ({})", task.task_id, task.state)
            }
            Self::Queued(task) => format!(
                "slurm task {} ({}: {})",
                task.task_id, task.state, task.reason
            ),
            Self::Running { host, pid } => format!("on {host}, pid {pid}"),
            Self::Failed {
                error,
                resumable: true,
            } => {
                format!("{error} (resumable from its checkpoint)")
            }
            Self::Failed { error, .. } => error.clone(),
            Self::Resumable { epochs_logged } => format!("{epochs_logged} epochs logged"),
            Self::Restarts => "stopped before its first checkpoint".into(),
            Self::NotStarted => String::new(),
        }
    }
}

impl std::fmt::Display for CellStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:<11} {}", self.label(), self.detail())
    }
}

/// The last line of a cell's log if it is an error (each attempt starts with a `==` line, so an
/// old error is not reported after a later attempt).
fn last_error(log: &Path) -> Option<String> {
    let text = std::fs::read_to_string(log).ok()?;
    let last = text.lines().rev().find(|line| !line.trim().is_empty())?;
    last.starts_with("error:").then(|| last.trim().to_string())
}

fn epochs_logged(run_dir: &Path) -> usize {
    std::fs::read_to_string(run_dir.join(METRICS_FILE))
        .map_or(0, |text| text.lines().count().saturating_sub(1))
}

/// Whether the process a running marker names is alive (only checkable on its own host).
fn marker_alive(host: &str, pid: u32) -> Option<bool> {
    (host == host_name()).then(|| Path::new(&format!("/proc/{pid}")).exists())
}

pub fn cell_status(run_dir: &Path, log: &Path, queued: Option<&QueuedTask>) -> CellStatus {
    let state = cell_state(run_dir);
    if let CellState::Finished { epochs } = state {
        return CellStatus::Finished { epochs };
    }
    if let Some(task) = queued.filter(|task| task.active()) {
        return CellStatus::Queued(task.clone());
    }
    if let Some((host, pid)) = read_running_marker(&run_dir.join(RUNNING_FILE)) {
        // A marker of a dead process on this host was left by a kill; one of another host
        // cannot be checked from here and is believed.
        if marker_alive(&host, pid) != Some(false) {
            return CellStatus::Running { host, pid };
        }
    }
    let resumable = state == CellState::Interrupted;
    if let Some(error) = last_error(log) {
        return CellStatus::Failed { error, resumable };
    }
    match state {
        CellState::Interrupted => CellStatus::Resumable {
            epochs_logged: epochs_logged(run_dir),
        },
        CellState::Unfinished => CellStatus::Restarts,
        _ => CellStatus::NotStarted,
    }
}

pub fn run(dir: &Path) -> anyhow::Result<()> {
    let manifest_path = dir.join(MANIFEST_FILE);
    let text = std::fs::read_to_string(&manifest_path).with_context(|| {
        format!(
            "{} is not a sweep directory (no {MANIFEST_FILE})",
            dir.display()
        )
    })?;
    let manifest: serde_json::Value = serde_json::from_str(&text)
        .with_context(|| format!("{} is not valid JSON", manifest_path.display()))?;
    let cells: Vec<String> = manifest["cells"]
        .as_array()
        .context("manifest.json has no cells")?
        .iter()
        .filter_map(|cell| cell.as_str().map(str::to_string))
        .collect();
    let absolute = std::path::absolute(dir).unwrap_or_else(|_| dir.to_path_buf());
    let submitted_to_slurm = dir.join(slurm::SCRIPT_FILE).exists();
    let queue = if submitted_to_slurm {
        slurm::queue(&absolute)
    } else {
        None
    };
    let earlier = earlier_cells(dir, &cells);
    let width = cells
        .iter()
        .chain(&earlier)
        .map(String::len)
        .max()
        .unwrap_or(0);
    let mut counts = std::collections::BTreeMap::<&str, usize>::new();
    for (index, name) in cells.iter().enumerate() {
        let log = dir.join("logs").join(format!("{name}.log"));
        let queued = queue.as_ref().and_then(|queue| queue.get(&index));
        let status = cell_status(&dir.join(name), &log, queued);
        *counts.entry(status.label()).or_default() += 1;
        println!("{name:<width$}  {}", status.to_string().trim_end());
    }
    for name in &earlier {
        let log = dir.join("logs").join(format!("{name}.log"));
        let status = cell_status(&dir.join(name), &log, None);
        *counts.entry(status.label()).or_default() += 1;
        println!(
            "{name:<width$}  {} (an earlier sweep's cell)",
            status.to_string().trim_end()
        );
    }
    let summary: Vec<String> = counts
        .iter()
        .map(|(key, count)| format!("{count} {key}"))
        .collect();
    println!(
        "{} cells: {}",
        cells.len() + earlier.len(),
        summary.join(", ")
    );
    if submitted_to_slurm && queue.is_none() {
        println!("(squeue is not available here: the scheduler's view is not shown)");
    }
    Ok(())
}

/// Run directories in `dir` that `cells` (the last sweep's manifest) does not name: the cells of
/// earlier sweeps into the same directory (one sweep per seed, say), which each rewrote the
/// manifest with its own cells. Sorted by name.
fn earlier_cells(dir: &Path, cells: &[String]) -> Vec<String> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut earlier: Vec<String> = entries
        .filter_map(Result::ok)
        .filter(|entry| entry.path().join(CONFIG_FILE).is_file())
        .filter_map(|entry| entry.file_name().into_string().ok())
        .filter(|name| !cells.contains(name))
        .collect();
    earlier.sort();
    earlier
}

#[cfg(test)]
mod tests {
    use super::*;
    use dynagoal_learn::checkpoint::CHECKPOINT_FILE;
    use dynagoal_run::SUMMARY_FILE;

    #[test]
    fn cells_of_earlier_sweeps_into_the_directory_are_found() {
        let dir = std::env::temp_dir().join(format!("dynagoal-earlier-{}", std::process::id()));
        for name in [
            "Env__env__seed1",
            "Env__env__seed2",
            "logs",
            "Env__env__seed3",
        ] {
            std::fs::create_dir_all(dir.join(name)).unwrap();
        }
        for name in ["Env__env__seed1", "Env__env__seed2"] {
            std::fs::write(dir.join(name).join(CONFIG_FILE), "").unwrap();
        }
        // seed3 never started (no config.toml): only a manifest could name it.
        let manifest = ["Env__env__seed2".to_string()];
        assert_eq!(earlier_cells(&dir, &manifest), vec!["Env__env__seed1"]);
        assert_eq!(
            earlier_cells(&dir.join("missing"), &manifest),
            Vec::<String>::new()
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn status_comes_from_the_run_directory_the_log_and_the_queue() {
        let dir = std::env::temp_dir().join(format!("dynagoal-status-{}", std::process::id()));
        let run_dir = dir.join("cell");
        let log = dir.join("cell.log");
        std::fs::create_dir_all(&run_dir).unwrap();
        assert_eq!(cell_status(&run_dir, &log, None), CellStatus::NotStarted);
        std::fs::write(run_dir.join(CONFIG_FILE), "").unwrap();
        assert_eq!(cell_status(&run_dir, &log, None), CellStatus::Restarts);
        std::fs::write(run_dir.join(CHECKPOINT_FILE), "").unwrap();
        std::fs::write(run_dir.join("metrics.csv"), "epoch\n0\n1\n").unwrap();
        assert_eq!(
            cell_status(&run_dir, &log, None),
            CellStatus::Resumable { epochs_logged: 2 }
        );
        std::fs::write(
            &log,
            "== start\nerror: cannot write checkpoint x: disk full\n",
        )
        .unwrap();
        assert_eq!(
            cell_status(&run_dir, &log, None),
            CellStatus::Failed {
                error: "error: cannot write checkpoint x: disk full".into(),
                resumable: true
            }
        );
        // A later attempt hides the old error.
        std::fs::write(&log, "error: old\n== resume\n").unwrap();
        assert!(matches!(
            cell_status(&run_dir, &log, None),
            CellStatus::Resumable { .. }
        ));
        let task = QueuedTask {
            task_id: "7_0".into(),
            state: "PENDING".into(),
            reason: "BeginTime".into(),
        };
        assert_eq!(
            cell_status(&run_dir, &log, Some(&task)),
            CellStatus::Queued(task.clone())
        );
        // This process is alive on this host: running.
        let marker = format!("{} {}", dynagoal_run::host_name(), std::process::id());
        std::fs::write(run_dir.join(RUNNING_FILE), marker).unwrap();
        assert!(matches!(
            cell_status(&run_dir, &log, None),
            CellStatus::Running { .. }
        ));
        std::fs::write(run_dir.join(SUMMARY_FILE), r#"{"epochs":3}"#).unwrap();
        assert_eq!(
            cell_status(&run_dir, &log, Some(&task)),
            CellStatus::Finished { epochs: 3 }
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
