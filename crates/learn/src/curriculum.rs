//! The goal-proposer seam: at the start of each training episode a proposer may replace the
//! env's goal. The HER baseline ([`EnvGoals`]) never does; the DDF generator (paper section 3.2)
//! and later MEGA plug in here. Evaluation never consults a proposer.

use crate::policy::Policy;
use crate::replay::ReplayBuffer;
use dynagoal_core::GoalObservation;
use rand_chacha::ChaCha8Rng;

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

    /// Extra per-epoch metrics (`ddf_*` columns), cleared by the call.
    fn take_epoch_metrics(&mut self) -> Vec<(&'static str, f64)> {
        Vec::new()
    }
}

/// The baseline: train on the env's own random goals.
#[derive(Debug, Default)]
pub struct EnvGoals;

impl GoalProposer for EnvGoals {
    fn propose(&mut self, _: &GoalObservation, _: &CurriculumContext<'_>, _: &mut ChaCha8Rng) -> Option<Vec<f64>> {
        None
    }
}
