//! Coverage: GoalGAN's measure of a goal-reaching policy on a maze (Florensa et al. 2018), the
//! mean success over a grid of goals that covers every free cell, from a fixed start.
//!
//! The plan is data: which start and goal each deterministic episode uses, which cell the goal
//! lies in and whether that cell is in the far region. The envs crate builds it from a maze's map
//! (it alone knows the geometry); the learner runs it; the binary plots it. Nothing here knows
//! about MuJoCo or about learning.

use serde::{Deserialize, Serialize};

/// One coverage episode: start at `start`, pursue `goal`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CoveragePoint {
    /// The robot's initial xy (set exactly: no position noise).
    pub start: [f64; 2],
    /// The goal (set exactly: no position noise).
    pub goal: Vec<f64>,
    /// The maze cell `(row, col)` holding the goal, rows from the top.
    pub cell: [usize; 2],
    /// Whether the goal's cell is in the far region: at least two thirds of the longest
    /// shortest path (in cells) from the start's cell.
    pub far: bool,
}

/// Every episode of one coverage evaluation, in a fixed order (starts, then cells row-major,
/// then the points of a cell row-major).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct CoveragePlan {
    pub points: Vec<CoveragePoint>,
}

/// What one coverage evaluation measured.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CoverageResult {
    /// Mean success over every point.
    pub coverage: f64,
    /// Mean success over the far region's points (NaN when it has none).
    pub far_coverage: f64,
    /// Success of each point, in the plan's order.
    pub successes: Vec<bool>,
}

impl CoverageResult {
    /// Summarises per-point successes (in `plan`'s order).
    pub fn new(plan: &CoveragePlan, successes: Vec<bool>) -> Self {
        assert_eq!(plan.points.len(), successes.len(), "one success per point");
        let mean = |selected: &mut dyn Iterator<Item = bool>| {
            let (mut hits, mut count) = (0usize, 0usize);
            for success in selected {
                hits += usize::from(success);
                count += 1;
            }
            if count == 0 {
                f64::NAN
            } else {
                hits as f64 / count as f64
            }
        };
        let coverage = mean(&mut successes.iter().copied());
        let far_coverage = mean(
            &mut plan
                .points
                .iter()
                .zip(&successes)
                .filter(|(point, _)| point.far)
                .map(|(_, &success)| success),
        );
        Self {
            coverage,
            far_coverage,
            successes,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn point(far: bool) -> CoveragePoint {
        CoveragePoint {
            start: [0.0, 0.0],
            goal: vec![1.0, 1.0],
            cell: [1, 1],
            far,
        }
    }

    #[test]
    fn coverage_is_the_mean_success_and_far_coverage_that_of_the_far_points() {
        let plan = CoveragePlan {
            points: vec![point(false), point(false), point(true), point(true)],
        };
        let result = CoverageResult::new(&plan, vec![true, true, true, false]);
        assert_eq!(result.coverage, 0.75);
        assert_eq!(result.far_coverage, 0.5);
    }

    #[test]
    fn far_coverage_is_nan_without_far_points() {
        let plan = CoveragePlan {
            points: vec![point(false)],
        };
        let result = CoverageResult::new(&plan, vec![false]);
        assert_eq!(result.coverage, 0.0);
        assert!(result.far_coverage.is_nan());
    }
}
