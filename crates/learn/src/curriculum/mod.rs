//! The goal-proposer seam: at the start of each training episode a proposer may replace the
//! env's goal. The HER baseline ([`EnvGoals`]) never does; the DDF generator (paper section 3.2,
//! [`ddf`]) and MEGA / OMEGA ([`mega`]) plug in here. Evaluation never consults a proposer.
//!
//! A proposer reads, never writes, what curricula in the literature use ([`CurriculumContext`]):
//! the replay buffer, the actor, and the critic as `Q(s, g, pi(s, g))`. It owns its hooks (the
//! per-cycle refit, the per-episode outcome, per-epoch metrics and snapshots) and its checkpoint
//! state. The seam names no goal source: [`crate::registry::build_proposer`] is the one place a
//! goal source becomes a proposer. This module never imports from the training loop.

pub mod ddf;
pub mod density;
mod diagnostics;
pub mod mega;
mod snapshots;

pub use diagnostics::GoalDiagnostics;
pub use snapshots::{GOALS_FILE, GoalSnapshots, SnapshotConfig};

use crate::agent::GoalValues;
use crate::policy::Policy;
use crate::replay::ReplayBuffer;
use crate::state::ComponentState;
use dynagoal_core::GoalObservation;
use rand_chacha::ChaCha8Rng;

/// What a proposer may read when it chooses a goal or updates itself.
pub struct CurriculumContext<'a> {
    pub buffer: &'a ReplayBuffer,
    /// The actor and the normalisers the agent acts with.
    pub policy: &'a Policy,
    /// The critic of the policy's own action, batched, with caller-owned scratch.
    pub goal_values: GoalValues<'a>,
    /// Env steps collected so far.
    pub env_steps: u64,
    pub epoch: usize,
}

/// How a training episode went, as far as its training goal is concerned.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct EpisodeReport {
    /// The proposer chose this episode's goal (rather than keeping the env's).
    pub proposed: bool,
    /// The training goal was reached at some step (mrl's "intrinsic success").
    pub reached_once: bool,
    /// The training goal was reached at the last step (`is_success` at the end).
    pub final_success: bool,
}

pub trait GoalProposer {
    /// A goal for the episode that starts at `initial`, or `None` to keep the env's own goal.
    fn propose(
        &mut self,
        initial: &GoalObservation,
        context: &CurriculumContext<'_>,
        rng: &mut ChaCha8Rng,
    ) -> Option<Vec<f64>>;

    /// Called after each cycle's updates (refits happen here when due).
    fn after_cycle(&mut self, _context: &CurriculumContext<'_>, _rng: &mut ChaCha8Rng) {}

    /// How each training episode ended, in episode order.
    fn record_outcome(&mut self, _report: &EpisodeReport) {}

    /// `count` goals for the goal-snapshot figure (paper, Figures 4 and 5), proposed from
    /// `initial`; empty when this proposer keeps the env's goals. Must change neither the
    /// proposer's state nor its epoch metrics.
    fn snapshot(
        &mut self,
        _initial: &GoalObservation,
        _context: &CurriculumContext<'_>,
        _count: usize,
        _rng: &mut ChaCha8Rng,
    ) -> Vec<Vec<f64>> {
        Vec::new()
    }

    /// Everything needed to continue exactly after a checkpoint.
    fn save_state(&self) -> ComponentState {
        ComponentState::default()
    }

    /// Restores what [`GoalProposer::save_state`] wrote.
    fn load_state(&mut self, _state: ComponentState) -> Result<(), String> {
        Ok(())
    }

    /// Extra per-epoch metrics (always the same names in the same order), reset by the call.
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
