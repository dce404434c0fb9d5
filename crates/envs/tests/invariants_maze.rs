//! Env invariants of the AntMaze tasks, whatever the reference says. The contract every env
//! keeps (determinism, pure rewards, time limit, bad input) is checked by tests/conformance.rs.

use dynagoal_core::{GoalEnv, GoalObservation, GoalReward, ResetOptions, SeedTree};
use dynagoal_envs::ant_maze::{
    DISTANCE_THRESHOLD, MAZE_SIZE_SCALING, MIN_RESET_GOAL_DISTANCE, POSITION_NOISE_RANGE, layout,
};
use dynagoal_envs::maze::{self, Cell};
use dynagoal_envs::{
    AntMazeEnv, AntMazeOptions, AntMazeVersion, AssetDir, MakeError, MazeRewardType, make_ant_maze,
    valid_ids,
};
use rand::Rng;

fn env(id: &str) -> AntMazeEnv {
    make_ant_maze(id, &AssetDir::locate()).unwrap()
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
fn registered_ids_build_with_the_registered_specs() {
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
        assert_eq!(spec.reward.threshold, 0.45);
        assert!(!spec.can_terminate, "{id}: continuing by default");
        assert_eq!(spec.effector_position, None);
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
    let noise = POSITION_NOISE_RANGE * MAZE_SIZE_SCALING;
    for map in maze::MAPS {
        let id = format!("AntMaze_{}-v5", map.name);
        let mut env = env(&id);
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
                GoalReward::distance(&centre, &goal) > MIN_RESET_GOAL_DISTANCE,
                "{id}: start cell {centre:?} within 2 m of goal {goal:?}"
            );
            assert!(near(&[centre], start).is_some());
            // The Ant starts at rest, upright, at its model height.
            assert_eq!(env.qpos()[2..7], [0.75, 1.0, 0.0, 0.0, 0.0], "{id}");
            assert!(env.qvel().iter().all(|&v| v == 0.0), "{id}");
            assert!(
                observation.observation[layout::CONTACT_FORCES]
                    .iter()
                    .all(|&f| f == 0.0),
                "{id}: reset contact forces are zero (not computed by mj_forward)"
            );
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

fn options(continuing_task: bool, reset_target: bool) -> AntMazeOptions {
    AntMazeOptions {
        continuing_task,
        reset_target,
        ..AntMazeOptions::default()
    }
}

#[test]
fn episodic_task_terminates_when_the_goal_is_reached() {
    let assets = AssetDir::locate();
    let mut env = AntMazeEnv::new(&maze::U_MAZE, options(false, false), &assets).unwrap();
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
    let assets = AssetDir::locate();
    let mut env = AntMazeEnv::new(&maze::U_MAZE, options(true, true), &assets).unwrap();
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
    let mut plain = AntMazeEnv::new(&maze::U_MAZE, AntMazeOptions::default(), &assets).unwrap();
    plain.reset(&on_goal, &mut observation).unwrap();
    plain.step(&[0.0; 8], &mut observation).unwrap();
    assert_eq!(plain.goal(), [-4.0, 4.0]);
}

#[test]
fn dense_reward_is_exp_of_minus_the_distance() {
    let assets = AssetDir::locate();
    let dense = AntMazeOptions {
        reward_type: MazeRewardType::Dense,
        version: AntMazeVersion::V5,
        ..AntMazeOptions::default()
    };
    let mut env = AntMazeEnv::new(&maze::U_MAZE, dense, &assets).unwrap();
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
    let error = make_ant_maze("AntMaze_UMaze-v3", &AssetDir::locate())
        .err()
        .unwrap();
    assert!(matches!(error, MakeError::UnknownId { .. }));
    assert!(error.to_string().contains("AntMaze_UMaze-v5"));
    let missing = make_ant_maze("AntMaze_UMaze-v5", &AssetDir::new("/nonexistent"))
        .err()
        .unwrap()
        .to_string();
    assert!(missing.contains("scripts/setup.sh"), "{missing}");
    assert!(dynagoal_envs::make("AntMaze_Large-v5", &AssetDir::locate()).is_ok());
}
