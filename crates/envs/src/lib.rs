//! MuJoCo-backed goal environments: the Gymnasium-Robotics Fetch tasks (v4), AntMaze tasks
//! (v5, and v4's observation) and PointMaze tasks (v3).
//!
//! Boundaries: this crate knows nothing of learning; it is the only crate that links MuJoCo, and
//! [`sim`] and [`render`] are its only modules with `unsafe`. Environments are built by Gymnasium
//! id with [`make`], or with Gymnasium's keyword arguments ([`EnvKwargs`]) with [`make_with`];
//! [`make_renderable_with`] builds one that MuJoCo can draw.

#![deny(unsafe_code)]

pub mod ant_maze;
pub mod assets;
pub mod coverage;
pub mod fetch;
pub mod maze;
pub mod maze_env;
pub mod point_maze;
#[allow(unsafe_code)] // MuJoCo's renderer and the EGL context; see the module's invariants.
pub mod render;
#[allow(unsafe_code)] // The MuJoCo FFI boundary; see the module's invariants.
mod sim;

pub use ant_maze::AntMazeVersion;
pub use assets::AssetDir;
pub use fetch::{FetchEnv, FetchRewardType, FetchTask};
pub use maze::MazeMap;
pub use maze_env::{MazeEnv, MazeRewardType, MazeRobot, MazeTask};
pub use sim::SimError;

use dynagoal_core::env_kwargs::RewardType;
use dynagoal_core::point::{POINT_REACH_ID, PointReach};
use dynagoal_core::{EnvKwargs, GoalEnv};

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
    Maze {
        id: String,
        source: maze_env::MazeError,
    },
    #[error("env kwargs for {id}: {source}")]
    Kwargs { id: String, source: EnvKwargsError },
}

/// Keyword arguments an env does not take, or values it refuses.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum EnvKwargsError {
    #[error("{key} does not apply to this env (it takes: {accepted})")]
    NotForEnv {
        key: &'static str,
        accepted: &'static str,
    },
    #[error("max_episode_steps must be at least 1")]
    ZeroEpisodeSteps,
    #[error("frame_skip must be at least 1 (Ant-v5's default is 5)")]
    ZeroFrameSkip,
    #[error(transparent)]
    Map(#[from] maze::MazeMapError),
}

const FETCH_KWARGS: &str = "reward_type, max_episode_steps";
const POINT_REACH_KWARGS: &str = "max_episode_steps";
const MAZE_KWARGS: &str = "maze_map, continuing_task, reset_target, reward_type, max_episode_steps";
const ANT_MAZE_V4_KWARGS: &str = "maze_map, continuing_task, reset_target, reward_type, \
    max_episode_steps, terminate_when_flipped (dynagoal's)";
const ANT_MAZE_V5_KWARGS: &str = "maze_map, continuing_task, reset_target, reward_type, \
    max_episode_steps, include_cfrc_ext_in_observation, frame_skip, terminate_when_flipped \
    (dynagoal's)";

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
    ids.extend(registered_mazes().map(|task| task.id()));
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

/// Every registered maze task: PointMaze v3 (each map, sparse and dense), then AntMaze v5 and
/// v4 (each map, sparse and dense), with the registered defaults otherwise.
fn registered_mazes() -> impl Iterator<Item = MazeTask> {
    let robots = [
        MazeRobot::Point,
        MazeRobot::Ant(AntMazeVersion::V5),
        MazeRobot::Ant(AntMazeVersion::V4),
    ];
    let rewards = [MazeRewardType::Sparse, MazeRewardType::Dense];
    robots.into_iter().flat_map(move |robot| {
        maze::MAPS.into_iter().flat_map(move |map| {
            rewards
                .into_iter()
                .map(move |reward_type| MazeTask::registered(robot, map, reward_type))
        })
    })
}

fn is_maze_id(id: &str) -> bool {
    id.starts_with("AntMaze_") || id.starts_with("PointMaze_")
}

/// Builds an environment that MuJoCo can render (every Fetch and maze id), with Gymnasium's
/// keyword arguments as [`make_with`] takes them.
pub fn make_renderable_with(
    id: &str,
    kwargs: &EnvKwargs,
    assets: &AssetDir,
) -> Result<Box<dyn render::RenderableEnv>, MakeError> {
    if id == POINT_REACH_ID {
        return Err(MakeError::NotRenderable { id: id.to_string() });
    }
    if is_maze_id(id) {
        return Ok(Box::new(make_maze(id, kwargs, assets)?));
    }
    Ok(Box::new(make_fetch_with(id, kwargs, assets)?))
}

/// [`make_renderable_with`] the registered configuration.
pub fn make_renderable(
    id: &str,
    assets: &AssetDir,
) -> Result<Box<dyn render::RenderableEnv>, MakeError> {
    make_renderable_with(id, &EnvKwargs::default(), assets)
}

/// Builds an environment from its Gymnasium id, e.g. `FetchPush-v4` or `PointMaze_UMaze-v3`.
pub fn make(id: &str, assets: &AssetDir) -> Result<Box<dyn GoalEnv>, MakeError> {
    make_with(id, &EnvKwargs::default(), assets)
}

/// Builds an environment as `gym.make(id, **kwargs)` does: the registered configuration with
/// the given keyword arguments replacing its values. A key the env does not take, or a value
/// it refuses, is an error naming the key and the rule.
pub fn make_with(
    id: &str,
    kwargs: &EnvKwargs,
    assets: &AssetDir,
) -> Result<Box<dyn GoalEnv>, MakeError> {
    if id == POINT_REACH_ID {
        let kwargs_error = |source| MakeError::Kwargs {
            id: id.to_string(),
            source,
        };
        if let Some(key) = kwargs
            .keys()
            .into_iter()
            .find(|&key| key != "max_episode_steps")
        {
            return Err(kwargs_error(EnvKwargsError::NotForEnv {
                key,
                accepted: POINT_REACH_KWARGS,
            }));
        }
        let steps =
            episode_steps(kwargs, dynagoal_core::point::MAX_EPISODE_STEPS).map_err(kwargs_error)?;
        return Ok(Box::new(PointReach::with_max_episode_steps(steps)));
    }
    if is_maze_id(id) {
        return Ok(Box::new(make_maze(id, kwargs, assets)?));
    }
    Ok(Box::new(make_fetch_with(id, kwargs, assets)?))
}

/// The time limit `id` is registered with (Gymnasium's `max_episode_steps`), without building
/// the env; what [`make`] gives `spec().max_episode_steps`.
pub fn registered_max_episode_steps(id: &str) -> Result<usize, MakeError> {
    if id == POINT_REACH_ID {
        return Ok(dynagoal_core::point::MAX_EPISODE_STEPS);
    }
    if is_maze_id(id) {
        return maze_task(id, &EnvKwargs::default()).map(|task| task.max_episode_steps);
    }
    let is_fetch = fetch::TASKS.iter().any(|task| {
        task.id(FetchRewardType::Sparse) == id || task.id(FetchRewardType::Dense) == id
    });
    if is_fetch {
        Ok(fetch::MAX_EPISODE_STEPS)
    } else {
        Err(MakeError::UnknownId { id: id.to_string() })
    }
}

/// `max_episode_steps` from the kwargs, else the registered one.
fn episode_steps(kwargs: &EnvKwargs, registered: usize) -> Result<usize, EnvKwargsError> {
    match kwargs.max_episode_steps {
        Some(0) => Err(EnvKwargsError::ZeroEpisodeSteps),
        Some(steps) => Ok(steps),
        None => Ok(registered),
    }
}

/// The maze task a maze id and kwargs describe, checked (the map included) without building the
/// env, e.g. `AntMaze_UMaze-v5` with `{"maze_map": [[1, 1, 1, 1], [1, "r", "g", 1], ...]}`.
pub fn maze_task(id: &str, kwargs: &EnvKwargs) -> Result<MazeTask, MakeError> {
    let mut task = registered_mazes()
        .find(|task| task.id() == id)
        .ok_or_else(|| MakeError::UnknownId { id: id.to_string() })?;
    let kwargs_error = |source| MakeError::Kwargs {
        id: id.to_string(),
        source,
    };
    if let Some(cells) = &kwargs.maze_map {
        maze::Maze::new(
            cells.clone(),
            task.robot.scaling(),
            task.robot.wall_height(),
        )
        .map_err(|error| kwargs_error(error.into()))?;
        task.cells = cells.clone();
    }
    task.continuing_task = kwargs.continuing_task.unwrap_or(task.continuing_task);
    task.reset_target = kwargs.reset_target.unwrap_or(task.reset_target);
    if let Some(reward_type) = kwargs.reward_type {
        task.reward_type = match reward_type {
            RewardType::Sparse => MazeRewardType::Sparse,
            RewardType::Dense => MazeRewardType::Dense,
        };
    }
    task.max_episode_steps = episode_steps(kwargs, task.max_episode_steps).map_err(kwargs_error)?;
    // Gymnasium-Robotics forwards AntMaze-v5's extra kwargs to Ant-v5; v4 and PointMaze take
    // none of these.
    let ant_v5 = task.robot == MazeRobot::Ant(AntMazeVersion::V5);
    let ant = matches!(task.robot, MazeRobot::Ant(_));
    let accepted = match task.robot {
        MazeRobot::Ant(AntMazeVersion::V5) => ANT_MAZE_V5_KWARGS,
        MazeRobot::Ant(AntMazeVersion::V4) => ANT_MAZE_V4_KWARGS,
        MazeRobot::Point => MAZE_KWARGS,
    };
    if kwargs.terminate_when_flipped.is_some() && !ant {
        return Err(kwargs_error(EnvKwargsError::NotForEnv {
            key: "terminate_when_flipped",
            accepted,
        }));
    }
    task.terminate_when_flipped = kwargs.terminate_when_flipped.unwrap_or(false);
    for (key, given) in [
        (
            "include_cfrc_ext_in_observation",
            kwargs.include_cfrc_ext_in_observation.is_some(),
        ),
        ("frame_skip", kwargs.frame_skip.is_some()),
    ] {
        if given && !ant_v5 {
            return Err(kwargs_error(EnvKwargsError::NotForEnv { key, accepted }));
        }
    }
    if let Some(include) = kwargs.include_cfrc_ext_in_observation {
        task.contact_forces_in_observation = include;
    }
    match kwargs.frame_skip {
        Some(0) => return Err(kwargs_error(EnvKwargsError::ZeroFrameSkip)),
        Some(frame_skip) => task.frame_skip = frame_skip,
        None => {}
    }
    Ok(task)
}

/// Builds a maze environment (AntMaze or PointMaze) as its concrete type, e.g.
/// `AntMaze_Medium_Diverse_GDense-v5`, `AntMaze_Large-v4` (27-value observation) or
/// `PointMaze_UMaze-v3`, with Gymnasium's keyword arguments.
pub fn make_maze(id: &str, kwargs: &EnvKwargs, assets: &AssetDir) -> Result<MazeEnv, MakeError> {
    let task = maze_task(id, kwargs)?;
    MazeEnv::new(task, assets).map_err(|source| MakeError::Maze {
        id: id.to_string(),
        source,
    })
}

/// The walls of a maze id's map (with its kwargs) as world rectangles `[x_min, y_min, x_max,
/// y_max]`, for drawing goals over the maze; `None` for other ids or invalid kwargs. Needs no
/// assets.
pub fn maze_walls(id: &str, kwargs: &EnvKwargs) -> Option<Vec<[f64; 4]>> {
    let task = maze_task(id, kwargs).ok()?;
    let maze = maze::Maze::new(task.cells, task.robot.scaling(), task.robot.wall_height()).ok()?;
    Some(maze.wall_rectangles())
}

/// Builds a Fetch environment as its concrete type (tests and benchmarks read its MuJoCo state).
pub fn make_fetch(id: &str, assets: &AssetDir) -> Result<FetchEnv, MakeError> {
    make_fetch_with(id, &EnvKwargs::default(), assets)
}

/// A Fetch environment with Gymnasium's keyword arguments (`reward_type`, `max_episode_steps`).
pub fn make_fetch_with(
    id: &str,
    kwargs: &EnvKwargs,
    assets: &AssetDir,
) -> Result<FetchEnv, MakeError> {
    let kwargs_error = |source| MakeError::Kwargs {
        id: id.to_string(),
        source,
    };
    for task in fetch::TASKS {
        for registered_reward in [FetchRewardType::Sparse, FetchRewardType::Dense] {
            if task.id(registered_reward) != id {
                continue;
            }
            if let Some(key) = kwargs
                .keys()
                .into_iter()
                .find(|&key| key != "reward_type" && key != "max_episode_steps")
            {
                return Err(kwargs_error(EnvKwargsError::NotForEnv {
                    key,
                    accepted: FETCH_KWARGS,
                }));
            }
            let reward_type = match kwargs.reward_type {
                Some(RewardType::Sparse) => FetchRewardType::Sparse,
                Some(RewardType::Dense) => FetchRewardType::Dense,
                None => registered_reward,
            };
            let steps = episode_steps(kwargs, fetch::MAX_EPISODE_STEPS).map_err(kwargs_error)?;
            return FetchEnv::new(task, reward_type, assets)
                .map(|env| env.with_max_episode_steps(steps))
                .map_err(|source| MakeError::Fetch {
                    id: id.to_string(),
                    source,
                });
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
        assert!(message("PointMaze_UMaze-v4").contains("(did you mean \"PointMaze_UMaze-v3\"?)"));
        assert!(message("HalfCheetah-v5").contains("valid ids: FetchReach-v4"));
        assert!(!message("HalfCheetah-v5").contains("did you mean"));
    }
}
