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
