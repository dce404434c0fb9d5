//! What can stop a run before, while or after it trains, each error naming the input or the
//! file at fault; the edges (the binary's `error:` line, the Python exception) show the error
//! with its causes ([`error_message`]).

use dynagoal_core::EnvError;
use dynagoal_learn::checkpoint::CheckpointError;
use dynagoal_learn::config::{ConfigError, UnknownName};
use dynagoal_learn::train::TrainError;
use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error("unknown preset {name:?}; presets: {known}")]
    UnknownPreset { name: String, known: String },
    #[error("cannot read config {path}")]
    ReadConfig {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{origin} is not valid TOML")]
    ConfigToml {
        origin: String,
        #[source]
        source: toml::de::Error,
    },
    #[error("invalid config (from {origin} and --set)")]
    ConfigValues {
        origin: String,
        #[source]
        source: toml::de::Error,
    },
    #[error(
        "{variable}={value:?}: expected auto, f32, amx_bf16, amx_bf16_f32_first_layer, avx512_bf16 or avx512_bf16_f32_first_layer"
    )]
    KernelVariable {
        variable: &'static str,
        value: String,
    },
    #[error("--set {assignment:?}: {problem}")]
    Override { assignment: String, problem: String },
    #[error("invalid --set value")]
    OverrideValue(#[source] toml::de::Error),
    #[error(
        "--set {assignment:?} would change the results of the run being resumed; with --resume only {allowed} may change (start a new run for anything else)"
    )]
    ResumeOverride { assignment: String, allowed: String },
    #[error(
        "--env-kwargs {json:?} is not a valid JSON object of env kwargs (maze_map, continuing_task, reset_target, reward_type, max_episode_steps)"
    )]
    EnvKwargs {
        json: String,
        #[source]
        source: serde_json::Error,
    },
    #[error(
        "env kwargs are the keyword arguments of dynagoal's registered envs; {env_id} is made by its own factory (give it its arguments there)"
    )]
    EnvKwargsForExternalEnv { env_id: String },
    #[error(
        "{id} is a registered id; an env from outside dynagoal's registry needs another id, so that its runs are never taken for the registered env's"
    )]
    ExternalIdIsRegistered { id: String },
    #[error(
        "{run_dir} trained {env_id}, an env from outside dynagoal's registry: give the same env again to resume it"
    )]
    ResumeNeedsItsEnv { run_dir: PathBuf, env_id: String },
    #[error("{run_dir} trained {recorded}, but the env given to resume it is {given}")]
    ResumeWithAnotherEnv {
        run_dir: PathBuf,
        recorded: String,
        given: String,
    },
    #[error("--label {label:?}: use letters, digits and _ - . + only (e.g. --label ddf_balanced)")]
    Label { label: String },
    #[error("{message}")]
    RunDirTaken { message: String },
    #[error("cannot create run directory {}", path.display())]
    CreateRunDir {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("run directory {} is not writable", path.display())]
    RunDirNotWritable {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{} is not a run directory (no {file})", path.display())]
    NotARunDir {
        path: PathBuf,
        file: &'static str,
        #[source]
        source: std::io::Error,
    },
    #[error("{} is not a valid resolved config", path.display())]
    BadResolvedConfig {
        path: PathBuf,
        #[source]
        source: toml::de::Error,
    },
    #[error("cannot serialise the resolved config")]
    SerialiseResolved(#[source] toml::ser::Error),
    #[error("cannot serialise the config")]
    SerialiseConfig(#[source] toml::ser::Error),
    #[error(
        "{} was started with nn.kernel = \"{kernel}\", which cannot run here ({reason}): resume it on a machine where it runs (runs started with nn.kernel = \"auto\" continue on f32 where their kernel is missing)",
        run_dir.display()
    )]
    KernelCannotRun {
        run_dir: PathBuf,
        kernel: &'static str,
        reason: String,
    },
    #[error(
        "{} has reached epoch {reached}; --epochs is the run's new total length and must be at least {reached}",
        run_dir.display()
    )]
    EpochsBelowReached { run_dir: PathBuf, reached: usize },
    #[error("cannot remove the old summary.json")]
    RemoveSummary(#[source] std::io::Error),
    #[error("cannot write {file}")]
    WriteSummary {
        file: &'static str,
        #[source]
        source: std::io::Error,
    },
    #[error(
        "cannot create a TensorBoard event file in {} (--no-tensorboard skips it)",
        run_dir.display()
    )]
    TensorBoard {
        run_dir: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error(transparent)]
    Metrics(std::io::Error),
    #[error("invalid config")]
    InvalidConfig(#[source] ConfigError),
    #[error(transparent)]
    UnknownName(#[from] UnknownName),
    #[error(transparent)]
    Make(#[from] dynagoal_envs::MakeError),
    #[error(transparent)]
    Env(#[from] EnvError),
    #[error(transparent)]
    Coverage(#[from] dynagoal_envs::coverage::CoverageError),
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    #[error(transparent)]
    Proposer(#[from] dynagoal_learn::registry::CurriculumError),
    #[error(transparent)]
    Train(#[from] TrainError),
}

/// The error and its causes, each said once: library errors often already show their source
/// in their own message (`"env kwargs for {id}: {source}"`), which a plain chain would repeat.
pub fn error_message(error: &(dyn std::error::Error + 'static)) -> String {
    let mut message = error.to_string();
    for cause in std::iter::successors(error.source(), |cause| cause.source()) {
        let text = cause.to_string();
        if !message.contains(&text) {
            message.push_str(": ");
            message.push_str(&text);
        }
    }
    message
}
