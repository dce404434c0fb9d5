//! The goal-proposer seam: at the start of each training episode a proposer may replace the
//! env's goal. The HER baseline ([`EnvGoals`]) never does; the DDF generator (paper section 3.2)
//! and later MEGA plug in here. Evaluation never consults a proposer.

use crate::checkpoint::ProposerState;
use crate::policy::Policy;
use crate::replay::ReplayBuffer;
use dynagoal_core::GoalObservation;
use rand_chacha::ChaCha8Rng;
use std::io::Write;
use std::ops::Range;
use std::path::PathBuf;

/// Goal snapshots of a run (`--goals ddf`): `epoch,env_steps,kind,x,y,z`.
pub const GOALS_FILE: &str = "goals.csv";

/// What a proposer may read when it chooses a goal or updates itself.
pub struct CurriculumContext<'a> {
    pub buffer: &'a ReplayBuffer,
    pub policy: &'a Policy,
    /// Env steps collected so far.
    pub env_steps: u64,
    pub epoch: usize,
}

pub trait GoalProposer {
    /// A goal for the episode that starts at `initial`, or `None` to keep the env's own goal.
    fn propose(
        &mut self,
        initial: &GoalObservation,
        context: &CurriculumContext<'_>,
        rng: &mut ChaCha8Rng,
    ) -> Option<Vec<f64>>;

    /// Called after each cycle's updates (the DDF retrains here when it is due).
    fn after_cycle(&mut self, _context: &CurriculumContext<'_>, _rng: &mut ChaCha8Rng) {}

    /// How a training episode ended: `proposed` when this proposer chose its goal.
    fn record_outcome(&mut self, _proposed: bool, _final_success: bool) {}

    /// Goals for the goal-snapshot figure (paper, Figures 4 and 5), proposed from `initial` at
    /// the end of `epoch`; empty when none are due. Does not count towards the epoch metrics.
    fn snapshot(
        &mut self,
        _epoch: usize,
        _initial: &GoalObservation,
        _context: &CurriculumContext<'_>,
        _rng: &mut ChaCha8Rng,
    ) -> Vec<Vec<f64>> {
        Vec::new()
    }

    /// Everything needed to continue exactly after a checkpoint.
    fn save_state(&self) -> ProposerState {
        ProposerState::default()
    }

    /// Restores what [`GoalProposer::save_state`] wrote.
    fn load_state(&mut self, _state: ProposerState) -> Result<(), String> {
        Ok(())
    }

    /// Extra per-epoch metrics (`ddf_*` columns, always the same names in the same order),
    /// reset by the call.
    fn take_epoch_metrics(&mut self) -> Vec<(String, f64)> {
        Vec::new()
    }
}

/// The baseline: train on the env's own random goals.
#[derive(Debug, Default)]
pub struct EnvGoals;

impl GoalProposer for EnvGoals {
    fn propose(
        &mut self,
        _: &GoalObservation,
        _: &CurriculumContext<'_>,
        _: &mut ChaCha8Rng,
    ) -> Option<Vec<f64>> {
        None
    }
}

/// Appends goal snapshots to `goals.csv`. Each snapshot writes the initial state's gripper
/// (when the env names one) and achieved goal, then the proposed goals; `z` is empty for 2-D
/// goals.
pub struct GoalSnapshots {
    path: PathBuf,
    file: Option<std::fs::File>,
}

impl GoalSnapshots {
    pub fn new(path: PathBuf) -> Self {
        Self { path, file: None }
    }

    /// Continues a resumed run's `goals.csv`, dropping snapshots from `next_epoch` on.
    pub fn resume(path: PathBuf, next_epoch: usize) -> std::io::Result<Self> {
        let Ok(text) = std::fs::read_to_string(&path) else {
            return Ok(Self::new(path));
        };
        let kept = crate::metrics::keep_rows_before_epoch(&text, next_epoch);
        crate::policy::write_atomically(&path, kept.as_bytes())?;
        let file = std::fs::OpenOptions::new().append(true).open(&path)?;
        Ok(Self {
            path,
            file: Some(file),
        })
    }

    pub fn append(
        &mut self,
        epoch: usize,
        env_steps: u64,
        initial: &GoalObservation,
        effector_position: Option<Range<usize>>,
        goals: &[Vec<f64>],
    ) -> Result<(), crate::train::TrainError> {
        let error = crate::train::TrainError::Snapshots;
        if self.file.is_none() {
            let mut file = std::fs::File::create(&self.path).map_err(error)?;
            writeln!(file, "epoch,env_steps,kind,x,y,z").map_err(error)?;
            self.file = Some(file);
        }
        let file = self.file.as_mut().expect("opened above");
        let mut row = |kind: &str, point: &[f64]| -> std::io::Result<()> {
            let z = point.get(2).map_or(String::new(), |z| z.to_string());
            writeln!(
                file,
                "{epoch},{env_steps},{kind},{},{},{z}",
                point[0], point[1]
            )
        };
        if let Some(range) = effector_position {
            row("initial_gripper", &initial.observation[range]).map_err(error)?;
        }
        row("initial_achieved_goal", &initial.achieved_goal).map_err(error)?;
        for goal in goals {
            row("proposed_goal", goal).map_err(error)?;
        }
        file.flush().map_err(error)
    }
}
