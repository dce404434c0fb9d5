//! Replays trajectories recorded from the Python reference (gymnasium-robotics 1.4.2 on
//! MuJoCo 3.17.0, see tests/golden/README.md) and checks the port step for step:
//! positions (qpos and the position fields of the observation) within 1e-9, every other value
//! within 1e-6, rewards and is_success identical.

mod common;

use dynagoal_core::{GoalEnv, GoalObservation, ResetOptions};
use dynagoal_envs::fetch::layout;
use dynagoal_envs::{AssetDir, make_fetch};
use serde::Deserialize;

const POSITION_TOLERANCE: f64 = 1e-9;
const VALUE_TOLERANCE: f64 = 1e-6;

#[derive(Deserialize)]
struct Fixture {
    env_id: String,
    scenario: String,
    object_xy: Option<[f64; 2]>,
    goal: [f64; 3],
    actions: Vec<Vec<f32>>,
    steps: Vec<Step>,
}

#[derive(Deserialize)]
struct Step {
    observation: Vec<f64>,
    achieved_goal: Vec<f64>,
    desired_goal: Vec<f64>,
    reward: Option<f64>,
    is_success: Option<bool>,
    truncated: Option<bool>,
    qpos: Vec<f64>,
    qvel: Vec<f64>,
}

fn check_step(
    context: &str,
    has_object: bool,
    got: &GoalObservation,
    qpos: &[f64],
    qvel: &[f64],
    want: &Step,
) -> f64 {
    let position_ranges = if has_object {
        vec![
            layout::GRIP_POS,
            layout::OBJECT_POS,
            layout::OBJECT_REL_POS,
            layout::GRIPPER_STATE,
        ]
    } else {
        vec![layout::REACH_GRIP_POS, layout::REACH_GRIPPER_STATE]
    };
    let mut worst = 0.0f64;
    let mut check = |name: &str, got: &[f64], want: &[f64], tolerance: f64| {
        let difference = common::max_abs_difference(got, want, &format!("{context} {name}"));
        assert!(
            difference <= tolerance,
            "{context}: {name} differs by {difference:e} (> {tolerance:e})\n got {got:?}\nwant {want:?}"
        );
        worst = worst.max(difference);
    };
    check("qpos", qpos, &want.qpos, POSITION_TOLERANCE);
    check("qvel", qvel, &want.qvel, VALUE_TOLERANCE);
    check(
        "observation",
        &got.observation,
        &want.observation,
        VALUE_TOLERANCE,
    );
    for range in position_ranges {
        check(
            "observation positions",
            &got.observation[range.clone()],
            &want.observation[range],
            POSITION_TOLERANCE,
        );
    }
    check(
        "achieved_goal",
        &got.achieved_goal,
        &want.achieved_goal,
        POSITION_TOLERANCE,
    );
    check("desired_goal", &got.desired_goal, &want.desired_goal, 0.0);
    worst
}

#[test]
fn rust_port_matches_the_python_reference_step_for_step() {
    let fixtures = common::fixtures::<Fixture>("golden");
    assert!(
        fixtures.len() >= 4,
        "expected golden fixtures for every Fetch task"
    );
    let assets = AssetDir::locate();
    let mut covered = std::collections::BTreeSet::new();
    for (path, fixture) in fixtures {
        let context = format!(
            "{} ({})",
            fixture.env_id,
            path.file_name().unwrap().to_string_lossy()
        );
        let mut env = make_fetch(&fixture.env_id, &assets).unwrap();
        let has_object = env.task().has_object;
        let mut observation = GoalObservation::for_spec(env.spec());
        let options = ResetOptions {
            seed: Some(0),
            goal: Some(fixture.goal.to_vec()),
            initial_xy: fixture.object_xy,
        };
        env.reset(&options, &mut observation).unwrap();
        assert_eq!(
            fixture.steps.len(),
            fixture.actions.len() + 1,
            "{context}: steps"
        );
        let mut worst = check_step(
            &format!("{context} reset"),
            has_object,
            &observation,
            env.qpos(),
            env.qvel(),
            &fixture.steps[0],
        );
        let mut successes = 0;
        for (t, (action, want)) in fixture.actions.iter().zip(&fixture.steps[1..]).enumerate() {
            let outcome = env.step(action, &mut observation).unwrap();
            let step_context = format!("{context} step {}", t + 1);
            worst = worst.max(check_step(
                &step_context,
                has_object,
                &observation,
                env.qpos(),
                env.qvel(),
                want,
            ));
            assert_eq!(Some(outcome.reward), want.reward, "{step_context}: reward");
            assert_eq!(
                Some(outcome.is_success),
                want.is_success,
                "{step_context}: is_success"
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
            "{context} [{}]: {} steps, max abs difference {worst:e}, {successes} successes",
            fixture.scenario,
            fixture.actions.len()
        );
        covered.insert(fixture.env_id.clone());
    }
    for task in [
        "FetchReach-v4",
        "FetchPush-v4",
        "FetchPickAndPlace-v4",
        "FetchSlide-v4",
    ] {
        assert!(covered.contains(task), "no golden fixture for {task}");
    }
}
