//! Coverage evaluation (GoalGAN's measure on mazes): the deterministic policy from a fixed
//! start to every goal of a [`CoveragePlan`], success as the env defines it (`is_success` at the
//! episode's last step, as every evaluation here). The plan comes from the caller (the binary
//! builds it from the maze's map); this module only runs it, so the learner stays free of maze
//! geometry and of MuJoCo.

use crate::evaluation::{EvaluationActions, evaluate_spread};
use crate::metrics::EpochRowsFile;
use crate::policy::Policy;
use dynagoal_core::{CoveragePlan, CoverageResult, EnvError, GoalEnv, ResetOptions, SeedTree};
use serde::{Deserialize, Serialize};
use std::io::Write as _;
use std::num::NonZeroUsize;
use std::path::PathBuf;

/// The run directory's per-point coverage results, one row per point per evaluated epoch
/// (`dynagoal plot coverage` draws them).
pub const COVERAGE_FILE: &str = "coverage.csv";

/// The per-epoch coverage evaluation (`[coverage]`); off unless a maze preset turns it on.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CoverageConfig {
    /// Run a coverage evaluation after each due epoch (maze envs only).
    pub enabled: bool,
    /// `K`: goals per free cell are a `K x K` lattice over where Gymnasium places goals in it.
    pub points_per_cell_side: usize,
    /// The fixed start `[x, y]`; absent: the map's `"r"` cells.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub start: Option<[f64; 2]>,
    /// Evaluate every this many epochs (and after the last).
    pub every: NonZeroUsize,
}

impl Default for CoverageConfig {
    fn default() -> Self {
        Self {
            enabled: false,
            points_per_cell_side: 2,
            start: None,
            every: NonZeroUsize::MIN,
        }
    }
}

impl CoverageConfig {
    /// Whether epoch `epoch` (0-based) of a run of `epochs` evaluates coverage.
    pub fn due(&self, epoch: usize, epochs: usize) -> bool {
        self.enabled && ((epoch + 1).is_multiple_of(self.every.get()) || epoch + 1 == epochs)
    }
}

/// The reset of coverage episode `index`: the plan's start and goal, and a seed for whatever
/// else the env draws (nothing, for the mazes: both are set exactly).
fn coverage_reset(plan: &CoveragePlan, seeds: &SeedTree, index: usize) -> ResetOptions {
    let point = &plan.points[index];
    ResetOptions {
        seed: Some(seeds.derive_seed(&format!("coverage/reset/{index}"))),
        goal: Some(point.goal.clone()),
        initial_xy: Some(point.start),
    }
}

/// Runs every episode of `plan` with `policy` acting by `actions`, spread over `workers` (point
/// `i` on env `i % workers.len()`, all in parallel); the results depend on neither the number of
/// envs nor their order. `seed` derives the episodes' reset seeds.
pub fn evaluate_coverage<W: AsMut<dyn GoalEnv> + Send>(
    policy: &Policy,
    workers: &mut [W],
    plan: &CoveragePlan,
    seed: u64,
    actions: EvaluationActions,
) -> Result<CoverageResult, EnvError> {
    let seeds = SeedTree::new(seed);
    let reset = |index| coverage_reset(plan, &seeds, index);
    let results = evaluate_spread(workers, policy, plan.points.len(), reset, actions)?;
    let successes = results.iter().map(|result| result.success).collect();
    Ok(CoverageResult::new(plan, successes))
}

/// `coverage.csv`: every evaluated point's result, appended each evaluated epoch.
pub struct CoverageLog {
    rows: EpochRowsFile,
}

const HEADER: &str = "epoch,env_steps,point,start_x,start_y,goal_x,goal_y,row,col,far,success";

impl CoverageLog {
    pub fn new(path: PathBuf) -> Self {
        Self {
            rows: EpochRowsFile::new(path, HEADER),
        }
    }

    /// Continues a resumed run's log, dropping the rows of epochs from `next_epoch` on (they
    /// are evaluated again).
    pub fn resume(path: PathBuf, next_epoch: usize) -> std::io::Result<Self> {
        Ok(Self {
            rows: EpochRowsFile::resume(path, HEADER, next_epoch)?,
        })
    }

    pub fn append(
        &mut self,
        (epoch, env_steps): (usize, u64),
        plan: &CoveragePlan,
        result: &CoverageResult,
    ) -> std::io::Result<()> {
        let file = self.rows.writer()?;
        let mut rows = String::new();
        for (index, (point, success)) in plan.points.iter().zip(&result.successes).enumerate() {
            use std::fmt::Write as _;
            let _ = writeln!(
                rows,
                "{epoch},{env_steps},{index},{},{},{},{},{},{},{},{}",
                point.start[0],
                point.start[1],
                point.goal[0],
                point.goal[1],
                point.cell[0],
                point.cell[1],
                u8::from(point.far),
                u8::from(*success),
            );
        }
        file.write_all(rows.as_bytes())?;
        file.flush()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::{Mlp, OutputActivation};
    use crate::policy::{ActorHead, ActorView};
    use dynagoal_core::CoveragePoint;
    use dynagoal_core::point::PointReach;
    use rand::SeedableRng;

    /// A scripted policy for PointReach (a point in [-1, 1]^2 moving up to 0.2 per axis per
    /// step): one linear layer with tanh, `action = tanh(5 (goal - position))` (a step of about the remaining distance near the goal), so it heads
    /// straight for its goal and stops on it.
    fn go_to_goal_policy() -> Policy {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
        let mut network = Mlp::new(&[4, 2], OutputActivation::Tanh, &mut rng).unwrap();
        // Inputs [x, y, goal_x, goal_y] to units [action_x, action_y], row-major, then biases.
        let gain = 5.0;
        #[rustfmt::skip]
        let parameters = [
            -gain, 0.0,
            0.0, -gain,
            gain, 0.0,
            0.0, gain,
            0.0, 0.0,
        ];
        network.set_parameters(&parameters).unwrap();
        let actor = ActorView {
            network: &network,
            head: ActorHead::Deterministic,
            max_action: 1.0,
        };
        Policy::new(actor, 2, 2)
    }

    fn plan(goals: &[[f64; 2]]) -> CoveragePlan {
        CoveragePlan {
            points: goals
                .iter()
                .map(|&[x, y]| CoveragePoint {
                    start: [0.0, 0.0],
                    goal: vec![x, y],
                    cell: [0, 0],
                    far: x.abs().max(y.abs()) > 0.75,
                })
                .collect(),
        }
    }

    #[test]
    fn a_scripted_policy_covers_the_goals_it_can_reach_and_no_others() {
        // Reachable inside the square; unreachable outside it, where the point stops at the edge.
        let plan = plan(&[[0.5, 0.0], [-0.9, 0.9], [1.5, 0.0], [0.0, -1.6], [0.2, 0.3]]);
        let policy = go_to_goal_policy();
        let mut envs: Vec<Box<dyn GoalEnv>> =
            vec![Box::new(PointReach::new()), Box::new(PointReach::new())];
        let result = evaluate_coverage(
            &policy,
            &mut envs,
            &plan,
            7,
            EvaluationActions::Deterministic,
        )
        .unwrap();
        assert_eq!(result.successes, vec![true, true, false, false, true]);
        assert_eq!(result.coverage, 0.6);
        assert!((result.far_coverage - 1.0 / 3.0).abs() < 1e-12);
        // The same on one env: the spread over envs changes nothing.
        let mut one: Vec<Box<dyn GoalEnv>> = vec![Box::new(PointReach::new())];
        assert_eq!(
            evaluate_coverage(
                &policy,
                &mut one,
                &plan,
                7,
                EvaluationActions::Deterministic
            )
            .unwrap(),
            result
        );
    }

    #[test]
    fn coverage_is_due_every_k_epochs_and_after_the_last() {
        let config = CoverageConfig {
            enabled: true,
            every: NonZeroUsize::new(3).unwrap(),
            ..Default::default()
        };
        let due: Vec<usize> = (0..7).filter(|&epoch| config.due(epoch, 7)).collect();
        assert_eq!(due, vec![2, 5, 6]);
        assert!(!CoverageConfig::default().due(0, 1), "off by default");
    }
}
