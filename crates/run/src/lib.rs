//! One dynagoal run, as both front ends start it: `dynagoal train` (the binary: argument
//! parsing, printing, the terminal progress bar, signals) and `dynagoal.train` (the Python
//! package: argument conversion, the GIL, exceptions). Everything a run *is* lives here, once:
//! config files, presets and `--set` overlays ([`config_file`]), the run directory and its
//! rules ([`run_dir`]), fresh and resumed starts and the call into the training loop with its
//! sinks ([`start`]), and where envs come from ([`env_source`]: the registry, or a factory from
//! outside it, such as a Python GoalEnv's adapter).
//!
//! Libraries below: `dynagoal-core` (the vocabulary), `dynagoal-envs` (the registry),
//! `dynagoal-learn` (the loop). This crate prints nothing and reads no signals: notices go to
//! the caller's `notify`, stopping is the caller's flag.

#![forbid(unsafe_code)]

pub mod config_file;
pub mod env_source;
mod error;
pub mod run_dir;
pub mod start;

pub use env_source::{CheckedReward, EnvFactory, EnvSource};
pub use error::{RunError, error_message};
pub use run_dir::{
    CONFIG_FILE, Front, METRICS_FILE, RUNNING_FILE, SUMMARY_FILE, host_name, read_resolved,
    read_running_marker,
};
pub use start::{
    FreshRun, Notice, PreparedRun, Resumption, RunOutcome, Start, TrainOptions, coverage_plan,
};
