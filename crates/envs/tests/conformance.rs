//! Every registered environment passes the conformance kit (`dynagoal_core::conformance`): a
//! new env gets these checks by being registered in `dynagoal_envs::valid_ids`. One test per
//! id family, so that they run in parallel.

use dynagoal_core::conformance::check_env;
use dynagoal_envs::{AssetDir, make, valid_ids};

fn check_family(prefix: &str) {
    let assets = AssetDir::locate();
    let ids: Vec<String> = valid_ids()
        .into_iter()
        .filter(|id| id.starts_with(prefix))
        .collect();
    assert!(!ids.is_empty(), "no {prefix}* ids registered");
    for id in ids {
        check_env(&mut || make(&id, &assets).unwrap());
    }
}

#[test]
fn fetch_envs_conform() {
    check_family("Fetch");
}

#[test]
fn ant_maze_envs_conform() {
    check_family("AntMaze_");
}

#[test]
fn point_maze_envs_conform() {
    check_family("PointMaze_");
}

#[test]
fn point_reach_conforms() {
    check_family("PointReach");
}

#[test]
fn envs_built_with_kwargs_conform() {
    let assets = AssetDir::locate();
    let fixed_u_maze =
        r#""maze_map": [[1,1,1,1,1],[1,"r",0,0,1],[1,1,1,0,1],[1,"g",0,0,1],[1,1,1,1,1]]"#;
    for (id, json) in [
        ("PointMaze_UMaze-v3", format!("{{{fixed_u_maze}}}")),
        (
            "AntMaze_UMaze-v5",
            format!("{{{fixed_u_maze}, \"max_episode_steps\": 50}}"),
        ),
        (
            "PointMaze_Open-v3",
            r#"{"continuing_task": false}"#.to_string(),
        ),
        (
            "PointMaze_Medium_Diverse_GR-v3",
            r#"{"reset_target": true, "reward_type": "dense", "max_episode_steps": 40}"#
                .to_string(),
        ),
        (
            "FetchReach-v4",
            r#"{"reward_type": "dense", "max_episode_steps": 7}"#.to_string(),
        ),
        ("PointReach-v0", r#"{"max_episode_steps": 3}"#.to_string()),
        (
            "AntMaze_Open-v5",
            r#"{"terminate_when_flipped": true, "include_cfrc_ext_in_observation": false, "frame_skip": 10, "continuing_task": false}"#
                .to_string(),
        ),
    ] {
        let kwargs: dynagoal_core::EnvKwargs = serde_json::from_str(&json).unwrap();
        check_env(&mut || dynagoal_envs::make_with(id, &kwargs, &assets).unwrap());
    }
}
