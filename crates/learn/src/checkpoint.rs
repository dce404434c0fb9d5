//! Checkpoints: everything the training loop needs to continue exactly where it stopped, in one
//! safetensors file (`checkpoint.safetensors`) written atomically (temp file, fsync, rename), so
//! a crash mid-write leaves the previous checkpoint valid.
//!
//! Integrity: every tensor and the metadata carry a CRC-32 ([`crate::tensor_file`]), checked on
//! load, and the file a save replaces is kept as `checkpoint.previous.safetensors`. Resuming
//! ([`TrainState::load_for_resume`]) uses the latest checkpoint that passes its checks: a corrupt,
//! truncated or missing latest one is reported and the previous one used; when neither is
//! usable the run refuses, naming both. Files of format version 1 (before checksums) load with a
//! warning that they could not be verified; version 2 requires the checksums.
//!
//! Large arrays (the agent's networks and Adam moments, normaliser sums, the replay buffer's used
//! slots, the proposer's tensors) are tensors; everything else (counters, RNG states, the resolved config
//! it was written for) is JSON in the header metadata. The format carries a version; a file of
//! another version, another env or another config is refused with a message saying so.

use crate::ddpg::DDPG_TENSORS;
use crate::fs::sync_directory;
use crate::normalizer::NormalizerState;
use crate::progress::Progress;
use crate::replay::{EpisodeDims, ReplayBufferState};
use crate::state::ComponentState;
use crate::tensor_file::{Integrity, TensorReader, TensorWriter};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::borrow::Cow;
use std::path::{Path, PathBuf};

pub const CHECKPOINT_FILE: &str = "checkpoint.safetensors";
/// The checkpoint before the latest, kept in case the latest is damaged.
pub const PREVIOUS_CHECKPOINT_FILE: &str = "checkpoint.previous.safetensors";
/// Where a damaged latest checkpoint is moved when a resume falls back to the previous one, so
/// the next save does not keep it as "previous".
pub const DAMAGED_CHECKPOINT_FILE: &str = "checkpoint.damaged.safetensors";

/// The file a save to `latest` keeps the replaced checkpoint in.
pub fn previous_checkpoint_path(latest: &Path) -> PathBuf {
    latest.with_file_name(PREVIOUS_CHECKPOINT_FILE)
}

/// Whether `run_dir` holds a checkpoint file (latest or previous), valid or not.
pub fn has_checkpoint(run_dir: &Path) -> bool {
    run_dir.join(CHECKPOINT_FILE).is_file() || run_dir.join(PREVIOUS_CHECKPOINT_FILE).is_file()
}

/// What a checkpoint must belong to: an env id, and a test its resolved config (TOML) must pass.
pub type Expected<'a> = (&'a str, &'a dyn Fn(&str) -> bool);
pub const CHECKPOINT_FORMAT: &str = "dynagoal-checkpoint";
/// 2: checksums required; 1 (before checksums) is still read, unverified.
pub const CHECKPOINT_FORMAT_VERSION: u32 = 2;
const UNCHECKED_FORMAT_VERSION: &str = "1";

#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    #[error("cannot write checkpoint {path}: {source}; {}", describe_kept(.kept))]
    Write {
        path: String,
        source: std::io::Error,
        /// The file holding the last checkpoint written before this one, if any.
        kept: Option<String>,
    },
    #[error("cannot read checkpoint {path}: {source}")]
    Read {
        path: String,
        source: std::io::Error,
    },
    #[error(
        "checkpoint {path} is corrupt or truncated ({reason}); start a new run or restore a backup"
    )]
    Corrupt { path: String, reason: String },
    #[error(
        "checkpoint {path} was written for another {what}; resume only with the config.toml of the run that wrote it"
    )]
    Mismatch { path: String, what: &'static str },
    #[error(
        "{run_dir} has no checkpoint (it stopped before its first one); start the run again with a new --run-dir"
    )]
    Missing { run_dir: String },
    #[error(
        "{run_dir} has no usable checkpoint: {latest}; {previous}. Start the run again with a new --run-dir (a sweep restarts the cell when its run directory is deleted)"
    )]
    NoneUsable {
        run_dir: String,
        latest: String,
        previous: String,
    },
}

fn describe_kept(kept: &Option<String>) -> String {
    match kept {
        Some(path) => format!(
            "the last checkpoint written, {path}, is unchanged and `train --resume` continues from it"
        ),
        None => "no earlier checkpoint of this run exists, so it cannot be resumed yet".into(),
    }
}

/// A checkpoint chosen for resuming, with what the caller should tell the user.
#[derive(Debug)]
pub struct Resumed {
    pub state: TrainState<'static>,
    pub path: PathBuf,
    /// Fallbacks and unverifiable files, one sentence each.
    pub warnings: Vec<String>,
}

/// Everything a checkpoint holds. The replay buffer, by far the largest part, is borrowed when
/// saving (the training loop's own buffer, written straight to the file) and owned when loaded.
#[derive(Clone, Debug, PartialEq)]
pub struct TrainState<'a> {
    pub env_id: String,
    /// The resolved config (TOML) the run was started with.
    pub config_toml: String,
    pub progress: Progress,
    pub agent: ComponentState,
    pub observation_normalizer: NormalizerState,
    pub goal_normalizer: NormalizerState,
    pub replay: Cow<'a, ReplayBufferState>,
    pub replay_rng: ChaCha8Rng,
    pub curriculum_rng: ChaCha8Rng,
    pub proposer: ComponentState,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ReplayMeta {
    dims: EpisodeDims,
    max_episode_steps: usize,
    slot_count: usize,
    /// Slots whose arrays are stored (the rest are zero).
    used_slots: usize,
    lengths: Vec<usize>,
    terminated: Vec<bool>,
    episodes_stored_total: u64,
    env_steps_stored_total: u64,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Meta {
    env_id: String,
    config_toml: String,
    progress: Progress,
    replay: ReplayMeta,
    replay_rng: ChaCha8Rng,
    curriculum_rng: ChaCha8Rng,
    agent: serde_json::Value,
    agent_tensors: Vec<String>,
    observation_count: f64,
    goal_count: f64,
    proposer: serde_json::Value,
    proposer_tensors: Vec<String>,
}

impl TrainState<'_> {
    pub fn save(&self, path: &Path) -> Result<(), CheckpointError> {
        let previous = previous_checkpoint_path(path);
        // Evaluated when a step fails, so the message says what is true at that moment.
        let last_written = || {
            [path, previous.as_path()]
                .into_iter()
                .find(|candidate| candidate.is_file())
                .map(|found| found.display().to_string())
        };
        let write_error = |source| CheckpointError::Write {
            path: path.display().to_string(),
            source,
            kept: last_written(),
        };
        let replay = &self.replay;
        let used_slots = replay.episodes_stored_total.min(replay.slot_count as u64) as usize;
        let (dims, steps) = (replay.dims, replay.max_episode_steps);
        let mut file = TensorWriter::default();
        for (name, values) in &self.agent.tensors {
            file.f32s(name.clone(), values);
        }
        file.f64s(
            "normalizer.observation.sum",
            &self.observation_normalizer.sum,
        );
        file.f64s(
            "normalizer.observation.sum_squares",
            &self.observation_normalizer.sum_squares,
        );
        file.f64s("normalizer.goal.sum", &self.goal_normalizer.sum);
        file.f64s(
            "normalizer.goal.sum_squares",
            &self.goal_normalizer.sum_squares,
        );
        // Only the slots written so far: a fresh 1e6 buffer is mostly zeros.
        file.f32s(
            "replay.observations",
            &replay.observations[..used_slots * (steps + 1) * dims.observation_dim],
        );
        file.f32s(
            "replay.achieved_goals",
            &replay.achieved_goals[..used_slots * (steps + 1) * dims.goal_dim],
        );
        file.f32s(
            "replay.desired_goals",
            &replay.desired_goals[..used_slots * steps * dims.goal_dim],
        );
        file.f32s(
            "replay.actions",
            &replay.actions[..used_slots * steps * dims.action_dim],
        );
        for (name, values) in &self.proposer.tensors {
            file.f32s(format!("proposer.{name}"), values);
        }
        let meta = Meta {
            env_id: self.env_id.clone(),
            config_toml: self.config_toml.clone(),
            progress: self.progress.clone(),
            replay: ReplayMeta {
                dims,
                max_episode_steps: steps,
                slot_count: replay.slot_count,
                used_slots,
                lengths: replay.lengths.clone(),
                terminated: replay.terminated.clone(),
                episodes_stored_total: replay.episodes_stored_total,
                env_steps_stored_total: replay.env_steps_stored_total,
            },
            replay_rng: self.replay_rng.clone(),
            curriculum_rng: self.curriculum_rng.clone(),
            agent: self.agent.meta.clone(),
            agent_tensors: self
                .agent
                .tensors
                .iter()
                .map(|(name, _)| name.clone())
                .collect(),
            observation_count: self.observation_normalizer.count,
            goal_count: self.goal_normalizer.count,
            proposer: self.proposer.meta.clone(),
            proposer_tensors: self
                .proposer
                .tensors
                .iter()
                .map(|(name, _)| name.clone())
                .collect(),
        };
        file.meta("format", CHECKPOINT_FORMAT);
        file.meta("format_version", CHECKPOINT_FORMAT_VERSION.to_string());
        file.meta(
            "state",
            serde_json::to_string(&meta).map_err(|e| write_error(std::io::Error::other(e)))?,
        );
        let temporary = file.write_temporary(path).map_err(write_error)?;
        let rotate = || -> std::io::Result<()> {
            if path.is_file() {
                std::fs::rename(path, &previous)?;
            }
            std::fs::rename(&temporary, path)
        };
        if let Err(error) = rotate() {
            let _ = std::fs::remove_file(&temporary);
            return Err(write_error(error));
        }
        sync_directory(path);
        Ok(())
    }

    /// The state to resume `run_dir` from: its latest checkpoint if that passes every check,
    /// else the previous one (the damaged latest is moved to [`DAMAGED_CHECKPOINT_FILE`], and a
    /// warning names both files). A checkpoint of another env or config is an error, never a
    /// reason to fall back.
    pub fn load_for_resume(
        run_dir: &Path,
        env_id: &str,
        config_matches: &dyn Fn(&str) -> bool,
    ) -> Result<Resumed, CheckpointError> {
        let latest = run_dir.join(CHECKPOINT_FILE);
        let previous = run_dir.join(PREVIOUS_CHECKPOINT_FILE);
        if !latest.exists() && !previous.exists() {
            return Err(CheckpointError::Missing {
                run_dir: run_dir.display().to_string(),
            });
        }
        let unverified = |path: &Path| {
            format!(
                "{} predates checkpoint checksums (format version 1): its data cannot be verified",
                path.display()
            )
        };
        let problem = |path: &Path, error: CheckpointError| match error {
            CheckpointError::Read { source, .. }
                if source.kind() == std::io::ErrorKind::NotFound =>
            {
                format!("{} does not exist", path.display())
            }
            // What happened only: the advice of a refusal does not fit a resume that goes on.
            CheckpointError::Corrupt { path, reason } => {
                format!("checkpoint {path} is corrupt or truncated ({reason})")
            }
            other => other.to_string(),
        };
        let latest_error = match Self::load(&latest, env_id, config_matches) {
            Ok((state, integrity)) => {
                let warnings = match integrity {
                    Integrity::Verified => Vec::new(),
                    Integrity::Unchecked => vec![unverified(&latest)],
                };
                return Ok(Resumed {
                    state,
                    path: latest,
                    warnings,
                });
            }
            Err(mismatch @ CheckpointError::Mismatch { .. }) => return Err(mismatch),
            Err(error) => problem(&latest, error),
        };
        match Self::load(&previous, env_id, config_matches) {
            Ok((state, integrity)) => {
                let mut warnings = Vec::new();
                let moved = latest.is_file()
                    && std::fs::rename(&latest, run_dir.join(DAMAGED_CHECKPOINT_FILE)).is_ok();
                let kept = if moved {
                    format!(" (kept as {DAMAGED_CHECKPOINT_FILE})")
                } else {
                    String::new()
                };
                warnings.push(format!(
                    "{latest_error}{kept}; resuming from the previous checkpoint {} (epoch {}, cycle {})",
                    previous.display(),
                    state.progress.epoch,
                    state.progress.cycle
                ));
                if integrity == Integrity::Unchecked {
                    warnings.push(unverified(&previous));
                }
                Ok(Resumed {
                    state,
                    path: previous,
                    warnings,
                })
            }
            Err(mismatch @ CheckpointError::Mismatch { .. }) => Err(mismatch),
            Err(error) => Err(CheckpointError::NoneUsable {
                run_dir: run_dir.display().to_string(),
                latest: latest_error,
                previous: problem(&previous, error),
            }),
        }
    }

    /// Loads a checkpoint and checks it belongs to `env_id` and to a config that
    /// `config_matches` accepts (given the resolved config TOML the checkpoint was written with;
    /// the caller decides what may differ, e.g. the number of epochs of an extended run).
    pub fn load(
        path: &Path,
        env_id: &str,
        config_matches: &dyn Fn(&str) -> bool,
    ) -> Result<(TrainState<'static>, Integrity), CheckpointError> {
        let display = path.display().to_string();
        let bytes = std::fs::read(path).map_err(|source| CheckpointError::Read {
            path: display.clone(),
            source,
        })?;
        Self::from_bytes(&bytes, &display, Some((env_id, config_matches)))
    }

    /// Parses checkpoint bytes; `display` names the source in errors; `expected` is the env id
    /// it must belong to and the test its config must pass (`None` accepts any, for inspection
    /// and fuzzing). Checks every checksum first; never panics on bad input.
    pub fn from_bytes(
        bytes: &[u8],
        display: &str,
        expected: Option<Expected<'_>>,
    ) -> Result<(TrainState<'static>, Integrity), CheckpointError> {
        let display = display.to_string();
        let corrupt = |reason: String| CheckpointError::Corrupt {
            path: display.clone(),
            reason,
        };
        let file = TensorReader::parse(bytes).map_err(corrupt)?;
        let field = |key: &str| file.meta(key).map(str::to_string).map_err(corrupt);
        if field("format")? != CHECKPOINT_FORMAT {
            return Err(corrupt("not a dynagoal checkpoint".into()));
        }
        let version = field("format_version")?;
        let integrity = file.integrity();
        if version == CHECKPOINT_FORMAT_VERSION.to_string() {
            if integrity == Integrity::Unchecked {
                return Err(corrupt("its checksums are missing".into()));
            }
        } else if version != UNCHECKED_FORMAT_VERSION {
            return Err(corrupt(format!(
                "format version {version}, this build reads {UNCHECKED_FORMAT_VERSION} and {CHECKPOINT_FORMAT_VERSION}"
            )));
        }
        let mut meta_json: serde_json::Value =
            serde_json::from_str(&field("state")?).map_err(|e| corrupt(e.to_string()))?;
        upgrade_pre_agent_meta(&mut meta_json);
        let meta: Meta = serde_json::from_value(meta_json).map_err(|e| corrupt(e.to_string()))?;
        if let Some((env_id, config_matches)) = expected {
            if meta.env_id != env_id {
                return Err(CheckpointError::Mismatch {
                    path: display,
                    what: "env",
                });
            }
            if !config_matches(&meta.config_toml) {
                return Err(CheckpointError::Mismatch {
                    path: display,
                    what: "config",
                });
            }
        }
        let f32s = |name: &str| file.f32s(name).map_err(corrupt);
        let f64s = |name: &str| file.f64s(name).map_err(corrupt);
        let replay_meta = &meta.replay;
        let (dims, steps, slots) = (
            replay_meta.dims,
            replay_meta.max_episode_steps,
            replay_meta.slot_count,
        );
        // A hostile header could ask for absurd sizes: bound them before allocating.
        const MAX_REPLAY_VALUES: usize = 1 << 33;
        let padded = |name: &str, row: usize| -> Result<Vec<f32>, CheckpointError> {
            let mut values = f32s(name)?;
            let total = slots
                .checked_mul(row)
                .filter(|&total| total <= MAX_REPLAY_VALUES);
            let used = replay_meta.used_slots.checked_mul(row);
            let (Some(total), Some(used)) = (total, used) else {
                return Err(corrupt(format!("{name}: implausible replay size")));
            };
            if values.len() != used || replay_meta.used_slots > slots {
                return Err(corrupt(format!(
                    "{name} has {} values for {} used slots",
                    values.len(),
                    replay_meta.used_slots
                )));
            }
            values.resize(total, 0.0);
            Ok(values)
        };
        let replay = ReplayBufferState {
            dims,
            max_episode_steps: steps,
            slot_count: slots,
            observations: padded("replay.observations", (steps + 1) * dims.observation_dim)?,
            achieved_goals: padded("replay.achieved_goals", (steps + 1) * dims.goal_dim)?,
            desired_goals: padded("replay.desired_goals", steps * dims.goal_dim)?,
            actions: padded("replay.actions", steps * dims.action_dim)?,
            lengths: replay_meta.lengths.clone(),
            terminated: replay_meta.terminated.clone(),
            episodes_stored_total: replay_meta.episodes_stored_total,
            env_steps_stored_total: replay_meta.env_steps_stored_total,
        };
        let agent = ComponentState {
            meta: meta.agent,
            tensors: meta
                .agent_tensors
                .iter()
                .map(|name| Ok((name.clone(), f32s(name)?)))
                .collect::<Result<Vec<_>, CheckpointError>>()?,
        };
        let proposer_tensors = meta
            .proposer_tensors
            .iter()
            .map(|name| Ok((name.clone(), f32s(&format!("proposer.{name}"))?)))
            .collect::<Result<Vec<_>, CheckpointError>>()?;
        let state = TrainState {
            env_id: meta.env_id,
            config_toml: meta.config_toml,
            progress: meta.progress,
            agent,
            observation_normalizer: NormalizerState {
                sum: f64s("normalizer.observation.sum")?,
                sum_squares: f64s("normalizer.observation.sum_squares")?,
                count: meta.observation_count,
            },
            goal_normalizer: NormalizerState {
                sum: f64s("normalizer.goal.sum")?,
                sum_squares: f64s("normalizer.goal.sum_squares")?,
                count: meta.goal_count,
            },
            replay: Cow::Owned(replay),
            replay_rng: meta.replay_rng,
            curriculum_rng: meta.curriculum_rng,
            proposer: ComponentState {
                meta: meta.proposer,
                tensors: proposer_tensors,
            },
        };
        Ok((state, integrity))
    }
}

/// Rewrites the metadata of a checkpoint from before the agent seam (DDPG only: its Adam step
/// counts at the top level, fixed tensor names, three loss accumulators in the progress) into
/// the current layout, so such runs still resume. Current metadata is left as it is.
fn upgrade_pre_agent_meta(meta: &mut serde_json::Value) {
    let Some(object) = meta.as_object_mut() else {
        return;
    };
    if !object.contains_key("agent_tensors") {
        let mut agent = serde_json::Map::new();
        for key in ["actor_adam_step", "critic_adam_step"] {
            if let Some(value) = object.remove(key) {
                agent.insert(key.to_string(), value);
            }
        }
        object.insert("agent".into(), agent.into());
        object.insert("agent_tensors".into(), serde_json::json!(DDPG_TENSORS));
    }
    if let Some(progress) = object
        .get_mut("progress")
        .and_then(serde_json::Value::as_object_mut)
        && !progress.contains_key("statistics")
    {
        let statistics: Vec<serde_json::Value> = ["critic_loss", "actor_loss", "mean_q"]
            .into_iter()
            .filter_map(|name| {
                let mean = progress.remove(name)?;
                Some(serde_json::json!([name, mean]))
            })
            .collect();
        progress.insert("statistics".into(), statistics.into());
    }
}
