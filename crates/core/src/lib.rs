//! The vocabulary every other dynagoal crate speaks.
//!
//! Invariants this crate states and every environment must keep:
//! - The step reward equals [`GoalReward::reward`] of (achieved_goal, desired_goal) after the step,
//!   and `is_success` equals [`GoalReward::is_success`] of the same pair. Learning code relabels
//!   goals with that same pure function and never calls back into an environment. (An env from
//!   outside Rust whose form is not declared brings its own pure, batched [`BatchReward`].)
//! - The same seed and the same actions give the same trajectory, bit for bit.
//! - A rejected action (wrong length, NaN, inf) leaves the environment untouched.
//!
//! Nothing here knows about MuJoCo or about learning.

#![forbid(unsafe_code)]

pub mod conformance;
pub mod coverage;
pub mod env;
pub mod env_kwargs;
pub mod point;
pub mod reward;
pub mod seed;
pub mod vector;

pub use coverage::{CoveragePlan, CoveragePoint, CoverageResult};
pub use env::{
    EnvError, EnvSpec, EpisodeClock, GoalEnv, GoalObservation, ResetOptions, SimWarning,
    StepOutcome,
};
pub use env_kwargs::EnvKwargs;
pub use reward::{BatchReward, GoalReward, RewardError, RewardShape, SuccessBoundary};
pub use seed::SeedTree;
pub use vector::{AutoresetMode, VectorEnv, VectorError};
