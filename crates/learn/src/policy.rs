//! The deployable policy: the actor network and the observation and goal normalisers, which
//! together map a goal observation to an action. Training owns one and keeps it in sync with the
//! DDPG actor; rollout threads share it read-only, each with its own [`PolicyScratch`].
//!
//! Saved as safetensors (`policy.safetensors`): tensors `actor` (the flat parameters, layout in
//! [`crate::nn`]) and the normalisers' running sums; metadata holds the format version, the env
//! id and the network shape. Writes go to a temp file, are fsynced, then renamed, so a crash
//! mid-write leaves the previous file intact. Every tensor and the metadata carry a CRC-32
//! checked on load (format version 2); version-1 files, from before checksums, load unverified.

use crate::ddpg::{Ddpg, Network};
use crate::nn::{Mlp, MlpWorkspace, OutputActivation};
use crate::normalizer::{Normalizer, NormalizerState};
use crate::tensor_file::{Integrity, TensorReader, TensorWriter};
use dynagoal_core::GoalObservation;
use std::io::Write;
use std::path::Path;

pub const POLICY_FORMAT: &str = "dynagoal-policy";
/// 2: checksums required; 1 (before checksums) is still read, unverified.
pub const POLICY_FORMAT_VERSION: u32 = 2;
const UNCHECKED_FORMAT_VERSION: &str = "1";

#[derive(Debug, thiserror::Error)]
pub enum PolicyError {
    #[error("cannot write {path}: {source}")]
    Write {
        path: String,
        source: std::io::Error,
    },
    #[error("cannot read {path}: {source}")]
    Read {
        path: String,
        source: std::io::Error,
    },
    #[error("{path} is not a dynagoal policy file ({reason}); it may be truncated or corrupt")]
    Corrupt { path: String, reason: String },
    #[error("{path} is a policy for {found}, not {expected}")]
    WrongEnv {
        path: String,
        found: String,
        expected: String,
    },
}

#[derive(Clone, Debug)]
pub struct Policy {
    actor: Mlp,
    pub observation_normalizer: Normalizer,
    pub goal_normalizer: Normalizer,
    max_action: f32,
}

/// Per-thread buffers for [`Policy::act`].
pub struct PolicyScratch {
    input: Vec<f32>,
    raw: Vec<f32>,
    workspace: MlpWorkspace,
}

impl Policy {
    /// The policy of `ddpg`'s current actor with fresh normalisers.
    pub fn from_ddpg(
        ddpg: &Ddpg,
        observation_dim: usize,
        goal_dim: usize,
        actor_layers: &[usize],
    ) -> Self {
        let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(0); // overwritten below
        let mut actor = Mlp::new(actor_layers, OutputActivation::Tanh, &mut rng)
            .expect("DDPG validated the layer sizes");
        actor
            .set_parameters(ddpg.parameters(Network::Actor))
            .expect("same actor shape");
        Self {
            actor,
            observation_normalizer: Normalizer::new(observation_dim),
            goal_normalizer: Normalizer::new(goal_dim),
            max_action: ddpg.config().max_action,
        }
    }

    /// Copies the online actor's parameters after an update phase.
    pub fn sync_actor(&mut self, ddpg: &Ddpg) {
        self.actor
            .set_parameters(ddpg.parameters(Network::Actor))
            .expect("same actor shape");
    }

    pub fn observation_dim(&self) -> usize {
        self.observation_normalizer.dim()
    }
    pub fn goal_dim(&self) -> usize {
        self.goal_normalizer.dim()
    }
    pub fn action_dim(&self) -> usize {
        self.actor.output_dim()
    }
    pub fn actor_parameters(&self) -> &[f32] {
        self.actor.parameters()
    }

    pub fn scratch(&self) -> PolicyScratch {
        PolicyScratch {
            input: vec![0.0; self.observation_dim() + self.goal_dim()],
            raw: Vec::with_capacity(self.observation_dim()),
            workspace: self.actor.workspace(),
        }
    }

    /// Writes `[normalised observation, normalised goal]` for one goal observation into `input`.
    pub fn write_input(
        &self,
        observation: &GoalObservation,
        raw: &mut Vec<f32>,
        input: &mut [f32],
    ) {
        let observation_dim = self.observation_dim();
        raw.clear();
        raw.extend(observation.observation.iter().map(|&v| v as f32));
        self.observation_normalizer
            .normalize_into(raw, &mut input[..observation_dim])
            .expect("observation width matches the spec");
        raw.clear();
        raw.extend(observation.desired_goal.iter().map(|&v| v as f32));
        self.goal_normalizer
            .normalize_into(raw, &mut input[observation_dim..])
            .expect("goal width matches the spec");
    }

    /// The deterministic action `max_action * tanh(actor(normalised o, g))`.
    pub fn act(
        &self,
        observation: &GoalObservation,
        scratch: &mut PolicyScratch,
        action: &mut [f32],
    ) {
        self.write_input(observation, &mut scratch.raw, &mut scratch.input);
        let output = self.actor.forward(&scratch.input, &mut scratch.workspace);
        for (a, &y) in action.iter_mut().zip(output) {
            *a = self.max_action * y;
        }
    }

    /// Saves atomically to `path` (temp file in the same directory, fsync, rename).
    pub fn save(&self, path: &Path, env_id: &str) -> Result<(), PolicyError> {
        let observation = self.observation_normalizer.state();
        let goal = self.goal_normalizer.state();
        let mut file = TensorWriter::default();
        file.f32s("actor", self.actor.parameters());
        file.f64s("observation_sum", &observation.sum);
        file.f64s("observation_sum_squares", &observation.sum_squares);
        file.f64s("goal_sum", &goal.sum);
        file.f64s("goal_sum_squares", &goal.sum_squares);
        file.meta("format", POLICY_FORMAT);
        file.meta("format_version", POLICY_FORMAT_VERSION.to_string());
        file.meta("env_id", env_id);
        file.meta(
            "actor_layers",
            serde_json::to_string(self.actor.layer_sizes()).expect("plain list"),
        );
        file.meta("max_action", self.max_action.to_string());
        file.meta("observation_count", observation.count.to_string());
        file.meta("goal_count", goal.count.to_string());
        file.write(path).map_err(|source| PolicyError::Write {
            path: path.display().to_string(),
            source,
        })
    }

    /// Loads a policy saved by [`Policy::save`], checking its checksums and that it is one for
    /// `expected_env_id`; [`Integrity::Unchecked`] for a file from before checksums.
    pub fn load(path: &Path, expected_env_id: &str) -> Result<(Self, Integrity), PolicyError> {
        let display = path.display().to_string();
        let bytes = std::fs::read(path).map_err(|source| PolicyError::Read {
            path: display.clone(),
            source,
        })?;
        Self::from_bytes(&bytes, &display, expected_env_id)
    }

    /// Parses policy bytes (`display` names them in errors). Never panics on bad input.
    pub fn from_bytes(
        bytes: &[u8],
        display: &str,
        expected_env_id: &str,
    ) -> Result<(Self, Integrity), PolicyError> {
        let display = display.to_string();
        let corrupt = |reason: String| PolicyError::Corrupt {
            path: display.clone(),
            reason,
        };
        let file = TensorReader::parse(bytes).map_err(corrupt)?;
        if file.meta("format").map_err(corrupt)? != POLICY_FORMAT {
            return Err(corrupt("wrong format tag".into()));
        }
        let version = file.meta("format_version").map_err(corrupt)?;
        if version == POLICY_FORMAT_VERSION.to_string() {
            if file.integrity() == Integrity::Unchecked {
                return Err(corrupt("its checksums are missing".into()));
            }
        } else if version != UNCHECKED_FORMAT_VERSION {
            return Err(corrupt(format!(
                "format version {version}, this build reads {UNCHECKED_FORMAT_VERSION} and {POLICY_FORMAT_VERSION}"
            )));
        }
        let env_id = file.meta("env_id").map_err(corrupt)?;
        if env_id != expected_env_id {
            return Err(PolicyError::WrongEnv {
                path: display,
                found: env_id.to_string(),
                expected: expected_env_id.to_string(),
            });
        }
        let layers: Vec<usize> = serde_json::from_str(file.meta("actor_layers").map_err(corrupt)?)
            .map_err(|e| corrupt(e.to_string()))?;
        let number = |key: &str| -> Result<f64, PolicyError> {
            file.meta(key)
                .map_err(corrupt)?
                .parse::<f64>()
                .map_err(|_| corrupt(format!("{key} is not a number")))
        };
        let max_action = number("max_action")? as f32;
        // The initial weights are overwritten by the saved ones just below.
        let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(0);
        let mut actor = Mlp::new(&layers, OutputActivation::Tanh, &mut rng)
            .map_err(|e| corrupt(e.to_string()))?;
        actor
            .set_parameters(&file.f32s("actor").map_err(corrupt)?)
            .map_err(|e| corrupt(e.to_string()))?;
        let normalizer = |prefix: &str, count_key: &str| -> Result<Normalizer, PolicyError> {
            let state = NormalizerState {
                sum: file.f64s(&format!("{prefix}_sum")).map_err(corrupt)?,
                sum_squares: file
                    .f64s(&format!("{prefix}_sum_squares"))
                    .map_err(corrupt)?,
                count: number(count_key)?,
            };
            let mut normalizer = Normalizer::new(state.sum.len());
            normalizer
                .restore(state)
                .map_err(|e| corrupt(e.to_string()))?;
            Ok(normalizer)
        };
        let observation_normalizer = normalizer("observation", "observation_count")?;
        let goal_normalizer = normalizer("goal", "goal_count")?;
        if layers[0] != observation_normalizer.dim() + goal_normalizer.dim() {
            return Err(corrupt(
                "actor input width does not match the normalisers".into(),
            ));
        }
        let policy = Self {
            actor,
            observation_normalizer,
            goal_normalizer,
            max_action,
        };
        Ok((policy, file.integrity()))
    }
}

/// Writes `bytes` to `path` via a temp file in the same directory, fsync and rename. On failure
/// the temp file is removed (a full disk keeps no half-written copy) and `path` is unchanged.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let temporary = write_temporary(path, bytes)?;
    if let Err(error) = std::fs::rename(&temporary, path) {
        let _ = std::fs::remove_file(&temporary);
        return Err(error);
    }
    sync_directory(path);
    Ok(())
}

/// Writes and fsyncs `bytes` into `.<name>.tmp` beside `path`, returning its path; on failure
/// removes it.
pub fn write_temporary(path: &Path, bytes: &[u8]) -> std::io::Result<std::path::PathBuf> {
    let directory = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let file_name = path
        .file_name()
        .ok_or_else(|| std::io::Error::other("path has no file name"))?;
    let temporary = directory.join(format!(".{}.tmp", file_name.to_string_lossy()));
    let written = std::fs::File::create(&temporary).and_then(|mut file| {
        file.write_all(bytes)?;
        file.sync_all()
    });
    match written {
        Ok(()) => Ok(temporary),
        Err(error) => {
            let _ = std::fs::remove_file(&temporary);
            Err(error)
        }
    }
}

/// Persists renames in `path`'s directory; not all filesystems allow fsync on a directory.
pub fn sync_directory(path: &Path) {
    let directory = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    if let Ok(dir) = std::fs::File::open(directory) {
        let _ = dir.sync_all();
    }
}
