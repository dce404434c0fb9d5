//! Env invariants of the maze tasks (AntMaze and PointMaze), whatever the reference says. The
//! contract every env keeps (determinism, pure rewards, time limit, bad input) is checked by
//! tests/conformance.rs.

use dynagoal_core::env_kwargs::RewardType;
use dynagoal_core::{EnvKwargs, GoalEnv, GoalObservation, GoalReward, ResetOptions, SeedTree};
use dynagoal_envs::ant_maze::layout;
use dynagoal_envs::maze::{self, Cell};
use dynagoal_envs::maze_env::{DISTANCE_THRESHOLD, POSITION_NOISE_RANGE};
use dynagoal_envs::{AssetDir, MakeError, MazeEnv, MazeRobot, make_maze, valid_ids};
use rand::Rng;

fn env(id: &str) -> MazeEnv {
    make_maze(id, &EnvKwargs::default(), &AssetDir::locate()).unwrap()
}

fn env_with(id: &str, kwargs: EnvKwargs) -> MazeEnv {
    make_maze(id, &kwargs, &AssetDir::locate()).unwrap()
}

fn seeded(seed: u64) -> ResetOptions {
    ResetOptions {
        seed: Some(seed),
        ..Default::default()
    }
}

fn random_action(rng: &mut impl Rng) -> Vec<f32> {
    (0..8).map(|_| rng.random_range(-1.0..1.0)).collect()
}

#[test]
fn ant_maze_ids_build_with_the_registered_specs() {
    let ids: Vec<String> = valid_ids()
        .into_iter()
        .filter(|id| id.starts_with("AntMaze_"))
        .collect();
    assert_eq!(ids.len(), 40, "10 maps x sparse/dense x v5/v4");
    for id in [
        "AntMaze_UMaze-v5",
        "AntMaze_LargeDense-v5",
        "AntMaze_Medium_Diverse_G-v5",
    ] {
        assert!(ids.iter().any(|i| i == id), "{id} missing");
    }
    for id in &ids {
        let env = env(id);
        let spec = env.spec();
        assert_eq!(&spec.id, id);
        let v5 = id.ends_with("-v5");
        assert_eq!(spec.observation_dim, if v5 { 105 } else { 27 }, "{id}");
        assert_eq!((spec.goal_dim, spec.action_dim), (2, 8), "{id}");
        let long = id.contains("Medium") || id.contains("Large");
        assert_eq!(
            spec.max_episode_steps,
            if long { 1000 } else { 700 },
            "{id}"
        );
        assert!((spec.dt - 0.05).abs() < 1e-15, "{id}: dt {}", spec.dt);
        assert_eq!(spec.reward.unwrap().threshold, 0.45);
        assert!(!spec.can_terminate, "{id}: continuing by default");
        assert_eq!(spec.effector_position, None);
    }
}

#[test]
fn point_maze_ids_build_with_the_registered_specs() {
    let ids: Vec<String> = valid_ids()
        .into_iter()
        .filter(|id| id.starts_with("PointMaze_"))
        .collect();
    assert_eq!(ids.len(), 20, "10 maps x sparse/dense");
    for id in &ids {
        let env = env(id);
        let spec = env.spec();
        assert_eq!(&spec.id, id);
        assert!(id.ends_with("-v3"), "{id}");
        assert_eq!(
            (spec.observation_dim, spec.goal_dim, spec.action_dim),
            (4, 2, 2),
            "{id}"
        );
        let steps = if id.contains("Large") {
            800
        } else if id.contains("Medium") {
            600
        } else {
            300
        };
        assert_eq!(spec.max_episode_steps, steps, "{id}");
        assert!((spec.dt - 0.01).abs() < 1e-15, "{id}: dt {}", spec.dt);
        assert_eq!(spec.reward.unwrap().threshold, 0.45);
        assert!(!spec.can_terminate, "{id}: continuing by default");
        assert_eq!(spec.effector_position, Some(0..2));
    }
}

#[test]
fn success_is_within_0_45_and_the_goal_never_moves_by_default() {
    for id in ["AntMaze_UMaze-v5", "AntMaze_UMazeDense-v5"] {
        let mut env = env(id);
        let mut observation = GoalObservation::for_spec(env.spec());
        let mut rng = SeedTree::new(5).rng("actions");
        // Start on the goal, so that success occurs.
        let options = ResetOptions {
            seed: Some(1),
            goal: Some(vec![4.2, -3.9]),
            initial_xy: Some([4.0, -4.0]),
        };
        env.reset(&options, &mut observation).unwrap();
        let mut successes = 0;
        for _ in 0..200 {
            let outcome = env
                .step(&random_action(&mut rng), &mut observation)
                .unwrap();
            let (achieved, desired) = (&observation.achieved_goal, &observation.desired_goal);
            assert_eq!(
                outcome.is_success,
                GoalReward::distance(achieved, desired) <= DISTANCE_THRESHOLD
            );
            assert!(
                !outcome.terminated,
                "{id}: continuing task never terminates"
            );
            assert_eq!(
                desired,
                &[4.2, -3.9],
                "{id}: the goal never moves by default"
            );
            successes += usize::from(outcome.is_success);
        }
        assert!(successes > 0, "{id}: start on the goal should succeed");
    }
}

#[test]
fn sampled_goals_and_starts_follow_the_maze_rules() {
    for (map, robot) in maze::MAPS
        .into_iter()
        .flat_map(|map| [(map, "AntMaze_", "-v5"), (map, "PointMaze_", "-v3")])
        .map(|(map, prefix, version)| (map, format!("{prefix}{}{version}", map.name)))
    {
        check_sampling(&robot, map);
    }
}

fn check_sampling(id: &str, map: &maze::MazeMap) {
    {
        let mut env = env(id);
        let scaling = env.task().robot.scaling();
        let noise = POSITION_NOISE_RANGE * scaling;
        assert_eq!(env.maze().cells(), &map.grid()[..]);
        let maze = env.maze().clone();
        let mut observation = GoalObservation::for_spec(env.spec());
        let mut goal_cells = std::collections::BTreeSet::new();
        for seed in 0..200 {
            env.reset(&seeded(seed), &mut observation).unwrap();
            let goal = [observation.desired_goal[0], observation.desired_goal[1]];
            let start = [observation.achieved_goal[0], observation.achieved_goal[1]];
            let near = |locations: &[[f64; 2]], xy: [f64; 2]| {
                locations
                    .iter()
                    .position(|c| (xy[0] - c[0]).abs() <= noise && (xy[1] - c[1]).abs() <= noise)
            };
            let goal_cell = near(maze.goal_locations(), goal)
                .unwrap_or_else(|| panic!("{id}: goal {goal:?} is not near a goal cell"));
            goal_cells.insert(goal_cell);
            // Noise is less than half a cell, so the start's cell is the one it was drawn from.
            let (row, col) = maze.xy_cell(start).unwrap();
            assert_ne!(maze.cell(row, col), Cell::Wall, "{id}: start in a wall");
            let centre = maze.cell_xy(row, col);
            assert!(maze.reset_locations().contains(&centre), "{id}: start cell");
            assert!(
                GoalReward::distance(&centre, &goal) > 0.5 * scaling,
                "{id}: start cell {centre:?} within half a cell of goal {goal:?}"
            );
            assert!(near(&[centre], start).is_some());
            assert!(env.qvel().iter().all(|&v| v == 0.0), "{id}");
            if let MazeRobot::Ant(_) = env.task().robot {
                // The Ant starts at rest, upright, at its model height.
                assert_eq!(env.qpos()[2..7], [0.75, 1.0, 0.0, 0.0, 0.0], "{id}");
                assert!(
                    observation.observation[layout::CONTACT_FORCES]
                        .iter()
                        .all(|&f| f == 0.0),
                    "{id}: reset contact forces are zero (not computed by mj_forward)"
                );
            } else {
                assert_eq!(env.qpos(), &observation.observation[..2], "{id}");
            }
        }
        if maze.goal_locations().len() <= 8 {
            assert_eq!(
                goal_cells.len(),
                maze.goal_locations().len(),
                "{id}: goal cells"
            );
        }
    }
}

#[test]
fn explicit_goal_and_start_replace_the_sampled_ones() {
    let mut env = env("AntMaze_Medium-v5");
    let mut observation = GoalObservation::for_spec(env.spec());
    let options = ResetOptions {
        seed: Some(0),
        goal: Some(vec![-8.0, 12.0]),
        initial_xy: Some([-12.3, 11.6]),
    };
    env.reset(&options, &mut observation).unwrap();
    assert_eq!(observation.desired_goal, vec![-8.0, 12.0]);
    assert_eq!(observation.achieved_goal, vec![-12.3, 11.6]);
    assert_eq!(env.qpos()[..2], [-12.3, 11.6]);
    let qpos = env.qpos().to_vec();
    env.set_goal(&[-4.0, 8.0], &mut observation).unwrap();
    assert_eq!(observation.desired_goal, vec![-4.0, 8.0]);
    assert_eq!(env.qpos(), &qpos[..], "set_goal must not touch the state");
    let outcome = env.step(&[0.0; 8], &mut observation).unwrap();
    assert_eq!(observation.desired_goal, vec![-4.0, 8.0]);
    assert_eq!(
        outcome.reward,
        env.spec()
            .reward
            .unwrap()
            .reward(&observation.achieved_goal, &[-4.0, 8.0])
    );
    // A start but no goal: the goal is sampled; a goal but no start: the start is sampled away
    // from it.
    let start_only = ResetOptions {
        seed: Some(4),
        initial_xy: Some([-12.0, 12.0]),
        ..Default::default()
    };
    env.reset(&start_only, &mut observation).unwrap();
    assert_eq!(observation.achieved_goal, vec![-12.0, 12.0]);
    let goal_only = ResetOptions {
        seed: Some(4),
        goal: Some(vec![-12.0, 12.0]),
        ..Default::default()
    };
    env.reset(&goal_only, &mut observation).unwrap();
    assert!(GoalReward::distance(&observation.achieved_goal, &[-12.0, 12.0]) > 1.0);
}

#[test]
fn an_explicit_goal_on_the_only_start_cell_does_not_hang() {
    // Python's generate_reset_pos would loop forever here: Medium_Diverse_G starts only in cell
    // (1, 1). We fall back to the reset cells regardless of the distance.
    let mut env = env("AntMaze_Medium_Diverse_G-v5");
    let mut observation = GoalObservation::for_spec(env.spec());
    let start_cell = env.maze().cell_xy(1, 1);
    let options = ResetOptions {
        seed: Some(0),
        goal: Some(start_cell.to_vec()),
        initial_xy: None,
    };
    env.reset(&options, &mut observation).unwrap();
    assert!(GoalReward::distance(&observation.achieved_goal, &start_cell) <= 1.5);
}

#[test]
fn the_v4_observation_is_the_v5_one_without_contact_forces() {
    let mut v5 = env("AntMaze_UMaze-v5");
    let mut v4 = env("AntMaze_UMaze-v4");
    let (mut o5, mut o4) = (GoalObservation::default(), GoalObservation::default());
    v5.reset(&seeded(9), &mut o5).unwrap();
    v4.reset(&seeded(9), &mut o4).unwrap();
    let mut rng = SeedTree::new(9).rng("actions");
    for _ in 0..100 {
        let action = random_action(&mut rng);
        let s5 = v5.step(&action, &mut o5).unwrap();
        let s4 = v4.step(&action, &mut o4).unwrap();
        assert_eq!(o4.observation.len(), 27);
        assert_eq!(o4.observation[..], o5.observation[..27]);
        assert_eq!(
            (&o4.achieved_goal, &o4.desired_goal),
            (&o5.achieved_goal, &o5.desired_goal)
        );
        assert_eq!(s4, s5);
    }
}

fn options(continuing_task: bool, reset_target: bool) -> EnvKwargs {
    EnvKwargs {
        continuing_task: Some(continuing_task),
        reset_target: Some(reset_target),
        ..EnvKwargs::default()
    }
}

#[test]
fn episodic_task_terminates_when_the_goal_is_reached() {
    let mut env = env_with("AntMaze_UMaze-v5", options(false, false));
    assert!(env.spec().can_terminate);
    let mut observation = GoalObservation::default();
    let on_goal = ResetOptions {
        seed: Some(0),
        goal: Some(vec![-4.0, 4.0]),
        initial_xy: Some([-4.0, 4.0]),
    };
    env.reset(&on_goal, &mut observation).unwrap();
    let outcome = env.step(&[0.0; 8], &mut observation).unwrap();
    assert!(outcome.is_success && outcome.terminated);
    assert_eq!(outcome.reward, 1.0);
}

#[test]
fn reset_target_moves_a_reached_goal_after_the_step() {
    let mut env = env_with("AntMaze_UMaze-v5", options(true, true));
    assert!(!env.spec().can_terminate);
    let mut observation = GoalObservation::default();
    let on_goal = ResetOptions {
        seed: Some(0),
        goal: Some(vec![-4.0, 4.0]),
        initial_xy: Some([-4.0, 4.0]),
    };
    env.reset(&on_goal, &mut observation).unwrap();
    let outcome = env.step(&[0.0; 8], &mut observation).unwrap();
    // The step that reached the goal reports it (and is rewarded for it) with the old goal...
    assert!(outcome.is_success && !outcome.terminated);
    assert_eq!(observation.desired_goal, vec![-4.0, 4.0]);
    // ...and the goal is resampled at least 0.45 from the torso, shown from the next step on.
    let new_goal = env.goal();
    assert!(GoalReward::distance(&observation.achieved_goal, &new_goal) > DISTANCE_THRESHOLD);
    env.step(&[0.0; 8], &mut observation).unwrap();
    assert_eq!(observation.desired_goal, new_goal.to_vec());
    // Without reset_target (the default) the goal stays.
    let mut plain = env_with("AntMaze_UMaze-v5", EnvKwargs::default());
    plain.reset(&on_goal, &mut observation).unwrap();
    plain.step(&[0.0; 8], &mut observation).unwrap();
    assert_eq!(plain.goal(), [-4.0, 4.0]);
}

#[test]
fn dense_reward_is_exp_of_minus_the_distance() {
    let dense = EnvKwargs {
        reward_type: Some(RewardType::Dense),
        ..EnvKwargs::default()
    };
    let mut env = env_with("AntMaze_UMaze-v5", dense);
    assert_eq!(env.spec().id, "AntMaze_UMazeDense-v5");
    let mut observation = GoalObservation::default();
    let options = ResetOptions {
        seed: Some(0),
        goal: Some(vec![4.0, 4.0]),
        initial_xy: Some([-4.0, 4.0]),
    };
    env.reset(&options, &mut observation).unwrap();
    let outcome = env.step(&[0.0; 8], &mut observation).unwrap();
    let distance = GoalReward::distance(&observation.achieved_goal, &[4.0, 4.0]);
    assert!((distance - 8.0).abs() < 0.1);
    assert_eq!(outcome.reward, (-distance).exp());
}

#[test]
fn unknown_ids_list_the_valid_ones_and_missing_assets_name_the_fix() {
    let error = make_maze(
        "AntMaze_UMaze-v3",
        &EnvKwargs::default(),
        &AssetDir::locate(),
    )
    .err()
    .unwrap();
    assert!(matches!(error, MakeError::UnknownId { .. }));
    assert!(error.to_string().contains("AntMaze_UMaze-v5"));
    let missing = make_maze(
        "PointMaze_UMaze-v3",
        &EnvKwargs::default(),
        &AssetDir::new("/nonexistent"),
    )
    .err()
    .unwrap()
    .to_string();
    assert!(missing.contains("scripts/setup.sh"), "{missing}");
    assert!(dynagoal_envs::make("AntMaze_Large-v5", &AssetDir::locate()).is_ok());
}

fn kwargs(json: &str) -> EnvKwargs {
    serde_json::from_str(json).unwrap()
}

/// The fixed-start U-maze: start at one end of the U, goal at the other.
const FIXED_U_MAZE: &str =
    r#"{"maze_map": [[1,1,1,1,1],[1,"r",0,0,1],[1,1,1,0,1],[1,"g",0,0,1],[1,1,1,1,1]]}"#;

#[test]
fn a_custom_map_draws_starts_and_goals_from_its_r_and_g_cells() {
    for id in ["AntMaze_UMaze-v5", "PointMaze_UMaze-v3"] {
        let mut env = env_with(id, kwargs(FIXED_U_MAZE));
        assert_eq!(env.spec().id, id, "a custom map keeps the id");
        let maze = env.maze().clone();
        assert_eq!(maze.reset_locations(), &[maze.cell_xy(1, 1)]);
        assert_eq!(maze.goal_locations(), &[maze.cell_xy(3, 1)]);
        let noise = POSITION_NOISE_RANGE * env.task().robot.scaling();
        let mut observation = GoalObservation::default();
        for seed in 0..50 {
            env.reset(&ResetOptions::seeded(seed), &mut observation)
                .unwrap();
            for (xy, cell) in [
                (&observation.achieved_goal, maze.cell_xy(1, 1)),
                (&observation.desired_goal, maze.cell_xy(3, 1)),
            ] {
                assert!(
                    (xy[0] - cell[0]).abs() <= noise && (xy[1] - cell[1]).abs() <= noise,
                    "{id}: {xy:?} is not in the cell at {cell:?}"
                );
            }
        }
    }
    // "c" cells are both; other free cells are neither when some are named.
    let env = env_with(
        "PointMaze_Open-v3",
        kwargs(r#"{"maze_map": [[1,1,1,1,1],[1,"c",0,"g",1],[1,"r",0,"c",1],[1,1,1,1,1]]}"#),
    );
    let maze = env.maze();
    let at = |cells: &[(usize, usize)]| -> Vec<[f64; 2]> {
        cells.iter().map(|&(i, j)| maze.cell_xy(i, j)).collect()
    };
    assert_eq!(maze.goal_locations(), &at(&[(1, 3), (1, 1), (2, 3)])[..]);
    assert_eq!(maze.reset_locations(), &at(&[(2, 1), (1, 1), (2, 3)])[..]);
    assert_eq!(
        maze.wall_rectangles().len(),
        14,
        "the map's walls, not the registered map's"
    );
}

#[test]
fn kwargs_set_the_episode_and_reward_and_bad_ones_name_the_key_and_rule() {
    let env = env_with(
        "PointMaze_UMaze-v3",
        kwargs(r#"{"max_episode_steps": 25, "reward_type": "dense", "continuing_task": false}"#),
    );
    let spec = env.spec();
    assert_eq!(spec.max_episode_steps, 25);
    assert!(spec.can_terminate);
    assert_eq!(spec.id, "PointMaze_UMazeDense-v3");
    let error = |id: &str, json: &str| {
        dynagoal_envs::make_with(id, &kwargs(json), &AssetDir::locate())
            .err()
            .unwrap()
            .to_string()
    };
    let cases = [
        (
            "FetchPush-v4",
            r#"{"maze_map": [[1, 0, 1]]}"#,
            "maze_map does not apply to this env (it takes: reward_type, max_episode_steps)",
        ),
        (
            "PointReach-v0",
            r#"{"reward_type": "dense"}"#,
            "reward_type does not apply",
        ),
        (
            "AntMaze_UMaze-v5",
            r#"{"max_episode_steps": 0}"#,
            "max_episode_steps must be at least 1",
        ),
        (
            "PointMaze_UMaze-v3",
            r#"{"maze_map": [[1, 1, 1], [1, 0]]}"#,
            "maze_map row 1 has 2 cells but row 0 has 3",
        ),
        (
            "PointMaze_UMaze-v3",
            r#"{"maze_map": [[1, 1], [1, 1]]}"#,
            "maze_map has no free cell",
        ),
        (
            "PointMaze_UMaze-v3",
            r#"{"maze_map": [[1, 1, 1], [1, "r", 1], [1, 1, 1]]}"#,
            "maze_map leaves no goal cell",
        ),
        (
            "AntMaze_UMaze-v5",
            r#"{"maze_map": [[1, 1, 1, 1], [1, "c", "g", 1], [1, 1, 1, 1]]}"#,
            "maze_map's only start cell (1, 1) is also a goal cell",
        ),
        (
            "PointMaze_UMaze-v3",
            r#"{"include_cfrc_ext_in_observation": false}"#,
            "include_cfrc_ext_in_observation does not apply to this env (it takes: maze_map,",
        ),
        (
            "AntMaze_UMaze-v4",
            r#"{"frame_skip": 10}"#,
            "frame_skip does not apply",
        ),
        (
            "FetchReach-v4",
            r#"{"frame_skip": 10}"#,
            "frame_skip does not apply",
        ),
        (
            "AntMaze_UMaze-v5",
            r#"{"frame_skip": 0}"#,
            "frame_skip must be at least 1",
        ),
        (
            "PointMaze_UMaze-v3",
            r#"{"terminate_when_flipped": true}"#,
            "terminate_when_flipped does not apply to this env (it takes: maze_map,",
        ),
        (
            "FetchPush-v4",
            r#"{"terminate_when_flipped": true}"#,
            "terminate_when_flipped does not apply",
        ),
        (
            "PointReach-v0",
            r#"{"terminate_when_flipped": false}"#,
            "terminate_when_flipped does not apply",
        ),
    ];
    for (id, json, expected) in cases {
        let message = error(id, json);
        assert!(message.contains(expected), "{id} {json}: {message}");
        assert!(message.contains(id), "{message}");
    }
}

#[test]
fn ant_v5_options_set_the_observation_and_the_step_length() {
    let registered = env_with("AntMaze_UMaze-v5", EnvKwargs::default());
    assert_eq!(registered.spec().observation_dim, 105);
    let options = env_with(
        "AntMaze_UMaze-v5",
        kwargs(r#"{"include_cfrc_ext_in_observation": false, "frame_skip": 10}"#),
    );
    assert_eq!(options.spec().observation_dim, 27, "v4's 27 values");
    assert_eq!(options.spec().id, "AntMaze_UMaze-v5", "the id is kept");
    assert!((options.spec().dt - 2.0 * registered.spec().dt).abs() < 1e-12);
}

#[test]
fn is_flipped_reads_the_torso_orientation_not_its_height() {
    use dynagoal_envs::ant_maze::is_flipped;
    let qpos = |w: f64, x: f64, y: f64, z: f64| {
        let mut qpos = vec![0.0; 15];
        qpos[2] = 0.25;
        qpos[3..7].copy_from_slice(&[w, x, y, z]);
        qpos
    };
    let half = std::f64::consts::FRAC_1_SQRT_2;
    assert!(!is_flipped(&qpos(1.0, 0.0, 0.0, 0.0)), "upright");
    assert!(!is_flipped(&qpos(half, 0.0, 0.0, half)), "turned about z");
    let tilted_60 = (30.0f64.to_radians().cos(), 30.0f64.to_radians().sin());
    assert!(
        !is_flipped(&qpos(tilted_60.0, tilted_60.1, 0.0, 0.0)),
        "60 degrees on its side"
    );
    let tilted_120 = (60.0f64.to_radians().cos(), 60.0f64.to_radians().sin());
    assert!(
        is_flipped(&qpos(tilted_120.0, 0.0, tilted_120.1, 0.0)),
        "120 degrees"
    );
    assert!(is_flipped(&qpos(0.0, 1.0, 0.0, 0.0)), "on its back");
}

#[test]
fn terminate_when_flipped_ends_the_episode_of_an_ant_on_its_back_only_when_asked() {
    let mut observation = GoalObservation::default();
    let zero_action = [0.0f32; 8];
    for (json, ends) in [
        (r#"{"terminate_when_flipped": true}"#, true),
        (r#"{"terminate_when_flipped": false}"#, false),
        ("{}", false),
    ] {
        for id in ["AntMaze_UMaze-v5", "AntMaze_UMaze-v4"] {
            let mut env = env_with(id, kwargs(json));
            assert_eq!(
                env.spec().can_terminate_without_success,
                ends,
                "{id} {json}"
            );
            env.reset(&seeded(3), &mut observation).unwrap();
            let upright = env.step(&zero_action, &mut observation).unwrap();
            assert!(!upright.terminated, "{id} {json}: an upright Ant goes on");
            // On its back: the torso rotated half a turn about x, resting on the floor.
            let mut qpos = env.qpos().to_vec();
            qpos[2] = 0.3;
            qpos[3..7].copy_from_slice(&[0.0, 1.0, 0.0, 0.0]);
            let qvel = vec![0.0; env.qvel().len()];
            env.set_state(&qpos, &qvel).unwrap();
            let outcome = env.step(&zero_action, &mut observation).unwrap();
            assert_eq!(outcome.terminated, ends, "{id} {json}");
            assert!(!outcome.is_success && !outcome.truncated, "{id} {json}");
        }
    }
    let mut env = env_with("AntMaze_UMaze-v5", EnvKwargs::default());
    let message = env
        .set_state(&[0.0; 3], &[0.0; 14])
        .unwrap_err()
        .to_string();
    assert!(
        message.contains("lengths (15, 14), got (3, 14)"),
        "{message}"
    );
}
