//! MuJoCo-backed goal environments: the Gymnasium-Robotics Fetch tasks (v4) and AntMaze tasks
//! (v5, and v4's observation).
//!
//! Boundaries: this crate knows nothing of learning; it is the only crate that links MuJoCo, and
//! [`sim`] is its only module with `unsafe`. Environments are built by Gymnasium id with [`make`].

#![deny(unsafe_code)]

pub mod ant_maze;
pub mod assets;
pub mod fetch;
pub mod maze;
#[allow(unsafe_code)] // MuJoCo's renderer and the EGL context; see the module's invariants.
pub mod render;
#[allow(unsafe_code)] // The MuJoCo FFI boundary; see the module's invariants.
mod sim;

pub use ant_maze::{AntMazeEnv, AntMazeOptions, AntMazeVersion, MazeRewardType};
pub use assets::AssetDir;
pub use fetch::{FetchEnv, FetchRewardType, FetchTask};
pub use maze::MazeMap;
pub use sim::SimError;

use dynagoal_core::GoalEnv;
use dynagoal_core::point::{POINT_REACH_ID, PointReach};

#[derive(Debug, thiserror::Error)]
pub enum MakeError {
    #[error("unknown environment id {id:?}{}; valid ids: {}", suggestion(id), valid_ids().join(", "))]
    UnknownId { id: String },
    #[error("could not build {id}: {source}")]
    Fetch {
        id: String,
        source: fetch::FetchError,
    },
    #[error("{id} is not simulated by MuJoCo and cannot be rendered")]
    NotRenderable { id: String },
    #[error("could not build {id}: {source}")]
    AntMaze {
        id: String,
        source: ant_maze::AntMazeError,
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
    ids.extend(ant_maze_configurations().map(|(map, options)| options.id(map)));
    ids.push(POINT_REACH_ID.to_string());
    ids
}

/// `" (did you mean \"FetchPush-v4\"?)"` for the valid id nearest to `id` by edit distance
/// (case-insensitive), when it is close enough to be a typo or an old version; else empty.
fn suggestion(id: &str) -> String {
    let id = id.to_lowercase();
    let nearest = valid_ids()
        .into_iter()
        .map(|valid| (edit_distance(&id, &valid.to_lowercase()), valid))
        .min_by_key(|(distance, _)| *distance);
    match nearest {
        Some((distance, valid)) if distance <= 3.max(id.len() / 4) => {
            format!(" (did you mean {valid:?}?)")
        }
        _ => String::new(),
    }
}

/// Levenshtein distance over chars.
fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut previous: Vec<usize> = (0..=b.len()).collect();
    for (i, a_char) in a.chars().enumerate() {
        let mut current = vec![i + 1; b.len() + 1];
        for (j, &b_char) in b.iter().enumerate() {
            let substitution = previous[j] + usize::from(a_char != b_char);
            current[j + 1] = substitution.min(previous[j + 1] + 1).min(current[j] + 1);
        }
        previous = current;
    }
    previous[b.len()]
}

/// Every registered AntMaze (map, options): each map, sparse and dense, v5 and v4, with the
/// registered defaults otherwise.
fn ant_maze_configurations() -> impl Iterator<Item = (&'static MazeMap, AntMazeOptions)> {
    let versions = [AntMazeVersion::V5, AntMazeVersion::V4];
    let rewards = [MazeRewardType::Sparse, MazeRewardType::Dense];
    versions.into_iter().flat_map(move |version| {
        maze::MAPS.into_iter().flat_map(move |map| {
            rewards.into_iter().map(move |reward_type| {
                let options = AntMazeOptions {
                    reward_type,
                    version,
                    ..AntMazeOptions::default()
                };
                (map, options)
            })
        })
    })
}

/// Builds an environment from its Gymnasium id, e.g. `FetchPush-v4` or `FetchReachDense-v4`.
pub fn make(id: &str, assets: &AssetDir) -> Result<Box<dyn GoalEnv>, MakeError> {
    if id == POINT_REACH_ID {
        return Ok(Box::new(PointReach::new()));
    }
    if id.starts_with("AntMaze_") {
        return Ok(Box::new(make_ant_maze(id, assets)?));
    }
    Ok(Box::new(make_fetch(id, assets)?))
}

/// Builds an environment that MuJoCo can render (every Fetch and AntMaze id).
pub fn make_renderable(
    id: &str,
    assets: &AssetDir,
) -> Result<Box<dyn render::RenderableEnv>, MakeError> {
    if id == POINT_REACH_ID {
        return Err(MakeError::NotRenderable { id: id.to_string() });
    }
    if id.starts_with("AntMaze_") {
        return Ok(Box::new(make_ant_maze(id, assets)?));
    }
    Ok(Box::new(make_fetch(id, assets)?))
}

/// Builds an AntMaze environment as its concrete type, e.g. `AntMaze_UMaze-v5`,
/// `AntMaze_Medium_Diverse_GDense-v5` or `AntMaze_Large-v4` (27-value observation).
pub fn make_ant_maze(id: &str, assets: &AssetDir) -> Result<AntMazeEnv, MakeError> {
    let (map, options) = ant_maze_configurations()
        .find(|(map, options)| options.id(map) == id)
        .ok_or_else(|| MakeError::UnknownId { id: id.to_string() })?;
    AntMazeEnv::new(map, options, assets).map_err(|source| MakeError::AntMaze {
        id: id.to_string(),
        source,
    })
}

/// The walls of an AntMaze id's map as world rectangles `[x_min, y_min, x_max, y_max]` (for
/// drawing goals over the maze); `None` for other ids. Needs no assets.
pub fn maze_walls(id: &str) -> Option<Vec<[f64; 4]>> {
    let (map, _) = ant_maze_configurations().find(|(map, options)| options.id(map) == id)?;
    let maze = maze::Maze::new(map, ant_maze::MAZE_SIZE_SCALING, ant_maze::MAZE_HEIGHT);
    Some(maze.wall_rectangles())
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unknown_ids_suggest_the_nearest_valid_one_when_it_is_close() {
        assert_eq!(edit_distance("kitten", "sitting"), 3);
        assert_eq!(edit_distance("", "abc"), 3);
        let message = |id: &str| MakeError::UnknownId { id: id.into() }.to_string();
        assert!(message("FetchPush-v5").contains("(did you mean \"FetchPush-v4\"?)"));
        assert!(message("fetchreach-v4").contains("(did you mean \"FetchReach-v4\"?)"));
        assert!(message("AntMaze_UMaze-v3").contains("(did you mean \"AntMaze_UMaze-v5\"?)"));
        assert!(message("HalfCheetah-v5").contains("valid ids: FetchReach-v4"));
        assert!(!message("HalfCheetah-v5").contains("did you mean"));
    }
}
