//! MuJoCo-backed goal environments: the Gymnasium-Robotics Fetch tasks (v4).
//!
//! Boundaries: this crate knows nothing of learning; it is the only crate that links MuJoCo, and
//! [`sim`] is its only module with `unsafe`. Environments are built by Gymnasium id with [`make`].

pub mod assets;
pub mod fetch;
mod sim;

pub use assets::AssetDir;
pub use fetch::{FetchEnv, FetchRewardType, FetchTask};
pub use sim::SimError;

use dynagoal_core::GoalEnv;
use dynagoal_core::point::{POINT_REACH_ID, PointReach};

#[derive(Debug, thiserror::Error)]
pub enum MakeError {
    #[error("unknown environment id {id:?}; valid ids: {}", valid_ids().join(", "))]
    UnknownId { id: String },
    #[error("could not build {id}: {source}")]
    Fetch {
        id: String,
        source: fetch::FetchError,
    },
}

/// Every id [`make`] accepts.
pub fn valid_ids() -> Vec<String> {
    let mut ids: Vec<String> = fetch::TASKS
        .iter()
        .flat_map(|task| {
            [
                task.id(FetchRewardType::Sparse),
                task.id(FetchRewardType::Dense),
            ]
        })
        .collect();
    ids.push(POINT_REACH_ID.to_string());
    ids
}

/// Builds an environment from its Gymnasium id, e.g. `FetchPush-v4` or `FetchReachDense-v4`.
pub fn make(id: &str, assets: &AssetDir) -> Result<Box<dyn GoalEnv>, MakeError> {
    if id == POINT_REACH_ID {
        return Ok(Box::new(PointReach::new()));
    }
    Ok(Box::new(make_fetch(id, assets)?))
}

/// Builds a Fetch environment as its concrete type (tests and benchmarks read its MuJoCo state).
pub fn make_fetch(id: &str, assets: &AssetDir) -> Result<FetchEnv, MakeError> {
    for task in fetch::TASKS {
        for reward_type in [FetchRewardType::Sparse, FetchRewardType::Dense] {
            if task.id(reward_type) == id {
                return FetchEnv::new(task, reward_type, assets).map_err(|source| {
                    MakeError::Fetch {
                        id: id.to_string(),
                        source,
                    }
                });
            }
        }
    }
    Err(MakeError::UnknownId { id: id.to_string() })
}
