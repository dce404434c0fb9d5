//! The run directory: its file names, the "already holds a run" rule, the resolved config it
//! keeps, the running marker and the summary of a finished run.

use crate::RunError;
use dynagoal_learn::config::ResolvedConfig;
use dynagoal_learn::fs::write_atomically;
use dynagoal_learn::train::TrainSummary;
use std::path::{Path, PathBuf};

pub const CONFIG_FILE: &str = "config.toml";
pub const METRICS_FILE: &str = "metrics.csv";
/// Written when a run finishes; its presence marks a finished run (the sweep skips those).
pub const SUMMARY_FILE: &str = "summary.json";
/// `HOST PID` of the process training a run, removed when it ends (`sweep status` reads it; a
/// SIGKILL leaves it, and a dead pid on the same host says so).
pub const RUNNING_FILE: &str = "running";

/// Who started a run, for the commands an error or a notice tells the user to run next.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Front {
    /// The command line, invoked as `program` (`./dynagoal`, `dynagoal`).
    Cli { program: String },
    /// Python's `dynagoal.train`.
    Python,
}

impl Front {
    /// How to continue the run in `run_dir`.
    pub fn resume_command(&self, run_dir: &Path) -> String {
        match self {
            Front::Cli { program } => format!("{program} train --resume {}", run_dir.display()),
            Front::Python => format!("dynagoal.train(resume={:?})", run_dir.display().to_string()),
        }
    }
}

/// This machine's name, as the running marker records it.
pub fn host_name() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .map_or_else(|_| "unknown".into(), |name| name.trim().to_string())
}

/// The host and pid a running marker names.
pub fn read_running_marker(path: &Path) -> Option<(String, u32)> {
    let text = std::fs::read_to_string(path).ok()?;
    let (host, pid) = text.trim().rsplit_once(' ')?;
    Some((host.to_string(), pid.parse().ok()?))
}

/// Removes the running marker when training ends, however it ends.
pub(crate) struct RunningMarker(PathBuf);

impl RunningMarker {
    pub(crate) fn create(run_dir: &Path) -> Self {
        let path = run_dir.join(RUNNING_FILE);
        // Only `sweep status` reads it: a run dir that refuses it still trains.
        let _ = std::fs::write(&path, format!("{} {}", host_name(), std::process::id()));
        Self(path)
    }
}

impl Drop for RunningMarker {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

/// `YYYYMMDD-HHMMSS` in UTC, for default run-directory names.
pub(crate) fn utc_timestamp() -> String {
    let seconds = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let (days, rest) = (seconds / 86_400, seconds % 86_400);
    // Civil date from days since 1970-01-01 (Howard Hinnant's algorithm).
    let z = days as i64 + 719_468;
    let era = z.div_euclid(146_097);
    let day_of_era = z - era * 146_097;
    let year_of_era =
        (day_of_era - day_of_era / 1460 + day_of_era / 36_524 - day_of_era / 146_096) / 365;
    let day_of_year = day_of_era - (365 * year_of_era + year_of_era / 4 - year_of_era / 100);
    let month_index = (5 * day_of_year + 2) / 153;
    let day = day_of_year - (153 * month_index + 2) / 5 + 1;
    let month = if month_index < 10 {
        month_index + 3
    } else {
        month_index - 9
    };
    let year = year_of_era + era * 400 + i64::from(month <= 2);
    format!(
        "{year:04}{month:02}{day:02}-{:02}{:02}{:02}",
        rest / 3600,
        rest % 3600 / 60,
        rest % 60
    )
}

/// `runs/<env>__<method>__seed<S>__<UTC time>/`; an id's `/` or `:` (a Gymnasium namespace,
/// an env from outside the registry) becomes `_`, so that the run is one directory.
pub(crate) fn default_run_dir(resolved: &ResolvedConfig) -> PathBuf {
    let env = resolved.env_id.replace(['/', ':'], "_");
    PathBuf::from("runs").join(format!(
        "{env}__{}__seed{}__{}",
        resolved.method(),
        resolved.seed,
        utc_timestamp()
    ))
}

/// Creates the run directory, refusing to overwrite an earlier run's results.
pub(crate) fn prepare_run_dir(path: &Path, front: &Front) -> Result<(), RunError> {
    if path.join(METRICS_FILE).exists() || path.join(CONFIG_FILE).exists() {
        let dir = path.display();
        let resume = front.resume_command(path);
        let message = match front {
            Front::Cli { .. } => format!(
                "{dir} already holds a run; to continue it: {resume} (add --epochs N to extend \
                 it to N epochs); to start another, pass another --run-dir"
            ),
            Front::Python => format!(
                "{dir} already holds a run; to continue it: {resume} (add epochs=N to extend it \
                 to N epochs); to start another, pass another run_dir"
            ),
        };
        return Err(RunError::RunDirTaken { message });
    }
    std::fs::create_dir_all(path).map_err(|source| RunError::CreateRunDir {
        path: path.to_path_buf(),
        source,
    })
}

/// The resolved config as `config.toml` text. Arrays stay on one line (toml's "pretty" style
/// writes one value per line, which turns an `[env] maze_map` into a column of numbers).
pub(crate) fn resolved_text(resolved: &ResolvedConfig) -> Result<String, RunError> {
    toml::to_string(resolved).map_err(RunError::SerialiseResolved)
}

/// Writes `text` as the run directory's `config.toml`.
pub(crate) fn write_config(run_dir: &Path, text: &str) -> Result<(), RunError> {
    write_atomically(&run_dir.join(CONFIG_FILE), text.as_bytes()).map_err(|source| {
        RunError::RunDirNotWritable {
            path: run_dir.to_path_buf(),
            source,
        }
    })
}

/// Reads a run directory's resolved config, returning it with its exact text.
pub fn read_resolved(run_dir: &Path) -> Result<(ResolvedConfig, String), RunError> {
    let path = run_dir.join(CONFIG_FILE);
    let text = std::fs::read_to_string(&path).map_err(|source| RunError::NotARunDir {
        path: run_dir.to_path_buf(),
        file: CONFIG_FILE,
        source,
    })?;
    let resolved =
        toml::from_str(&text).map_err(|source| RunError::BadResolvedConfig { path, source })?;
    Ok((resolved, text))
}

/// Writes `summary.json`, which marks the run finished.
pub(crate) fn write_summary(run_dir: &Path, summary: &TrainSummary) -> Result<(), RunError> {
    let json = serde_json::json!({
        "epochs": summary.epochs,
        "env_steps": summary.env_steps,
        "final_test_success": summary.final_test_success,
        "wall_time_s": summary.wall_time_s,
    });
    write_atomically(&run_dir.join(SUMMARY_FILE), json.to_string().as_bytes()).map_err(|source| {
        RunError::WriteSummary {
            file: SUMMARY_FILE,
            source,
        }
    })
}

/// A label names a method in Markdown tables, legends and directory names: keep it to
/// characters that are safe in all three.
pub(crate) fn check_label(label: &str) -> Result<(), RunError> {
    let allowed = |c: char| c.is_ascii_alphanumeric() || "_-.+".contains(c);
    if label.is_empty() || !label.chars().all(allowed) {
        return Err(RunError::Label {
            label: label.to_string(),
        });
    }
    Ok(())
}
