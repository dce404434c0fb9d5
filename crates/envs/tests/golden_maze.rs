//! Replays AntMaze and PointMaze trajectories recorded from the Python reference
//! (gymnasium-robotics 1.4.2 on Gymnasium 1.4.0 and MuJoCo 3.17.0; `scripts/record_golden.py
//! mazes`, see tests/golden/README.md), registered ids and custom `maze_map`s alike, and checks
//! the port step for step: qpos (and so the position part of the observation, and the achieved
//! goal) within 1e-9, every other value within 1e-6, is_success, terminated, truncated and sparse
//! rewards identical, dense rewards within 1 ulp (see `check_reward`).

mod common;

use dynagoal_core::{EnvKwargs, GoalEnv, GoalObservation, ResetOptions, RewardShape};
use dynagoal_envs::{AssetDir, MazeEnv, MazeRobot, ant_maze, make_maze, point_maze};
use serde::Deserialize;
use std::ops::Range;

const POSITION_TOLERANCE: f64 = 1e-9;
const VALUE_TOLERANCE: f64 = 1e-6;

#[derive(Deserialize)]
struct Fixture {
    env_id: String,
    scenario: String,
    /// `gym.make(env_id, **env_kwargs)`; absent or `{}` for the registered configuration.
    #[serde(default)]
    env_kwargs: EnvKwargs,
    reset_seed: u64,
    start_xy: [f64; 2],
    goal: [f64; 2],
    actions: Vec<Vec<f32>>,
    steps: Vec<Step>,
}

/// One observation; the Ant's qpos is `achieved_goal ++ observation[0..13]` and its qvel
/// `observation[13..27]`, the ball's `observation[0..2]` and `observation[2..4]`, so the fixture
/// does not repeat them.
#[derive(Deserialize)]
struct Step {
    observation: Vec<f64>,
    achieved_goal: Vec<f64>,
    desired_goal: Vec<f64>,
    reward: Option<f64>,
    is_success: Option<bool>,
    terminated: Option<bool>,
    truncated: Option<bool>,
}

/// Largest differences seen: (positions, everything else).
#[derive(Default)]
struct Worst {
    position: f64,
    value: f64,
}

/// Where qpos and qvel sit in a robot's observation, and the qpos values before them.
fn layout(robot: MazeRobot) -> (Range<usize>, Range<usize>, usize) {
    match robot {
        MazeRobot::Ant(_) => (ant_maze::layout::QPOS, ant_maze::layout::QVEL, 2),
        MazeRobot::Point => (point_maze::layout::QPOS, point_maze::layout::QVEL, 0),
    }
}

fn check_step(context: &str, env: &MazeEnv, got: &GoalObservation, want: &Step, worst: &mut Worst) {
    let check = |name: &str, got: &[f64], want: &[f64], tolerance: f64| {
        let difference = common::max_abs_difference(got, want, &format!("{context} {name}"));
        assert!(
            difference <= tolerance,
            "{context}: {name} differs by {difference:e} (> {tolerance:e})\n got {got:?}\nwant {want:?}"
        );
        difference
    };
    let (qpos_range, qvel_range, qpos_outside) = layout(env.task().robot);
    let want_qpos: Vec<f64> = want.achieved_goal[..qpos_outside]
        .iter()
        .chain(&want.observation[qpos_range.clone()])
        .copied()
        .collect();
    let position = [
        check("qpos", env.qpos(), &want_qpos, POSITION_TOLERANCE),
        check(
            "observation qpos",
            &got.observation[qpos_range.clone()],
            &want.observation[qpos_range],
            POSITION_TOLERANCE,
        ),
        check(
            "achieved_goal",
            &got.achieved_goal,
            &want.achieved_goal,
            POSITION_TOLERANCE,
        ),
    ];
    let value = [
        check(
            "qvel",
            env.qvel(),
            &want.observation[qvel_range],
            VALUE_TOLERANCE,
        ),
        check(
            "observation",
            &got.observation,
            &want.observation,
            VALUE_TOLERANCE,
        ),
    ];
    check("desired_goal", &got.desired_goal, &want.desired_goal, 0.0);
    worst.position = position.into_iter().fold(worst.position, f64::max);
    worst.value = value.into_iter().fold(worst.value, f64::max);
}

/// Sparse rewards must be identical. The dense `exp(-d)` is libm's `exp` here and NumPy's SIMD
/// `exp` in Python, which differ in the last bit for about 5% of arguments (the distance itself
/// is identical), so dense rewards may differ by 1 ulp.
fn check_reward(context: &str, dense: bool, got: f64, want: f64) {
    if dense {
        let difference = (got - want).abs();
        assert!(
            difference <= f64::EPSILON * want.abs(),
            "{context}: dense reward {got:e} vs {want:e} (more than 1 ulp apart)"
        );
    } else {
        assert_eq!(got, want, "{context}: reward");
    }
}

#[test]
fn mazes_match_the_python_reference_step_for_step() {
    let mut fixtures = common::fixtures::<Fixture>("golden/antmaze");
    fixtures.extend(common::fixtures::<Fixture>("golden/pointmaze"));
    let assets = AssetDir::locate();
    let mut covered = std::collections::BTreeSet::new();
    for (path, fixture) in fixtures {
        let context = format!(
            "{} ({})",
            fixture.env_id,
            path.file_name().unwrap().to_string_lossy()
        );
        let mut env = make_maze(&fixture.env_id, &fixture.env_kwargs, &assets).unwrap();
        let dense = env.spec().reward.unwrap().shape == RewardShape::DenseExpNegativeDistance;
        let mut observation = GoalObservation::for_spec(env.spec());
        let options = ResetOptions {
            seed: Some(fixture.reset_seed),
            goal: Some(fixture.goal.to_vec()),
            initial_xy: Some(fixture.start_xy),
        };
        env.reset(&options, &mut observation).unwrap();
        assert_eq!(
            fixture.steps.len(),
            fixture.actions.len() + 1,
            "{context}: steps"
        );
        let mut worst = Worst::default();
        check_step(
            &format!("{context} reset"),
            &env,
            &observation,
            &fixture.steps[0],
            &mut worst,
        );
        let mut successes = 0;
        for (t, (action, want)) in fixture.actions.iter().zip(&fixture.steps[1..]).enumerate() {
            let outcome = env.step(action, &mut observation).unwrap();
            let step_context = format!("{context} step {}", t + 1);
            check_step(&step_context, &env, &observation, want, &mut worst);
            check_reward(&step_context, dense, outcome.reward, want.reward.unwrap());
            assert_eq!(
                Some(outcome.is_success),
                want.is_success,
                "{step_context}: is_success"
            );
            assert_eq!(
                Some(outcome.terminated),
                want.terminated,
                "{step_context}: terminated"
            );
            assert_eq!(
                Some(outcome.truncated),
                want.truncated,
                "{step_context}: truncated"
            );
            assert_eq!(
                outcome.warning, None,
                "{step_context}: unexpected MuJoCo warning"
            );
            successes += usize::from(outcome.is_success);
        }
        println!(
            "{context} [{}]: {} steps, max abs difference qpos {:e}, other values {:e}, {successes} successes",
            fixture.scenario,
            fixture.actions.len(),
            worst.position,
            worst.value,
        );
        let custom = if fixture.env_kwargs.maze_map.is_some() {
            " custom map"
        } else {
            ""
        };
        covered.insert(format!("{}{custom}", fixture.env_id));
    }
    for id in [
        "AntMaze_UMaze-v5",
        "AntMaze_UMazeDense-v5",
        "AntMaze_UMaze-v4",
        "AntMaze_Medium-v5",
        "AntMaze_UMaze-v5 custom map",
        "PointMaze_UMaze-v3",
        "PointMaze_UMazeDense-v3",
        "PointMaze_Medium-v3",
        "PointMaze_Large-v3",
        "PointMaze_Medium_Diverse_GR-v3",
        "PointMaze_UMaze-v3 custom map",
        "PointMaze_Medium-v3 custom map",
    ] {
        assert!(covered.contains(id), "no golden fixture for {id}");
    }
}
