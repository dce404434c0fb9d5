//! Env invariants of the Fetch tasks, whatever the reference says. The contract every env
//! keeps (determinism, pure rewards, time limit, bad input) is checked by tests/conformance.rs.

use dynagoal_core::{EnvError, GoalEnv, GoalObservation, ResetOptions};
use dynagoal_envs::fetch::{MIN_OBJECT_GRIPPER_DISTANCE, TARGET_AIR_HEIGHT, layout};
use dynagoal_envs::{AssetDir, FetchEnv, MakeError, make_fetch, valid_ids};

fn fetch_ids() -> Vec<String> {
    valid_ids()
        .into_iter()
        .filter(|id| id.starts_with("Fetch"))
        .collect()
}

fn env(id: &str) -> FetchEnv {
    make_fetch(id, &AssetDir::locate()).unwrap()
}

#[test]
fn sampled_goals_and_objects_stay_in_their_documented_ranges() {
    for id in fetch_ids() {
        let mut env = env(&id);
        let task = env.task().clone();
        let centre = env.initial_gripper_xpos();
        let mut observation = GoalObservation::for_spec(env.spec());
        let mut goal_in_air = 0;
        let episodes = 300;
        for seed in 0..episodes {
            env.reset(
                &ResetOptions {
                    seed: Some(seed),
                    ..Default::default()
                },
                &mut observation,
            )
            .unwrap();
            let goal = &observation.desired_goal;
            for axis in 0..2 {
                let offset = goal[axis] - centre[axis] - task.target_offset[axis];
                assert!(
                    offset.abs() <= task.target_range,
                    "{id}: goal axis {axis} offset {offset}"
                );
            }
            if task.has_object {
                let object = &observation.observation[layout::OBJECT_POS];
                let dx = object[0] - centre[0];
                let dy = object[1] - centre[1];
                assert!(
                    dx.abs() <= task.object_range && dy.abs() <= task.object_range,
                    "{id}: object {object:?}"
                );
                assert!(
                    (dx * dx + dy * dy).sqrt() >= MIN_OBJECT_GRIPPER_DISTANCE,
                    "{id}: object too close"
                );
                // Goals sit at the resting height of the object (measured once at set-up, so within 1e-6 of
                // the reset kinematics), or up to 0.45 above it.
                let height = goal[2] - object[2];
                assert!(
                    height.abs() < 1e-6
                        || (task.target_in_the_air && height > 0.0 && height <= TARGET_AIR_HEIGHT),
                    "{id}: goal height {height}"
                );
                goal_in_air += usize::from(height > 1e-6);
            } else {
                assert!(
                    (goal[2] - centre[2]).abs() <= task.target_range,
                    "{id}: goal z"
                );
            }
        }
        if task.has_object && task.target_in_the_air {
            // About half the goals are in the air; 300 draws put the count within 110..190 with
            // probability > 1 - 1e-6.
            assert!(
                (110..190).contains(&goal_in_air),
                "{id}: {goal_in_air} in-air goals"
            );
        }
    }
}

#[test]
fn explicit_goal_and_object_replace_the_sampled_ones() {
    let mut env = env("FetchPush-v4");
    let mut observation = GoalObservation::for_spec(env.spec());
    let options = ResetOptions {
        seed: Some(0),
        goal: Some(vec![1.3, 0.8, 0.5]),
        initial_xy: Some([1.2, 0.7]),
    };
    env.reset(&options, &mut observation).unwrap();
    assert_eq!(observation.desired_goal, vec![1.3, 0.8, 0.5]);
    assert_eq!(&observation.observation[3..5], &[1.2, 0.7]);
    let qpos = env.qpos().to_vec();
    env.set_goal(&[1.35, 0.75, 0.43], &mut observation).unwrap();
    assert_eq!(observation.desired_goal, vec![1.35, 0.75, 0.43]);
    assert_eq!(env.qpos(), &qpos[..], "set_goal must not touch the state");
    let outcome = env.step(&[0.0; 4], &mut observation).unwrap();
    assert_eq!(observation.desired_goal, vec![1.35, 0.75, 0.43]);
    assert_eq!(
        outcome.reward,
        env.spec()
            .reward
            .unwrap()
            .reward(&observation.achieved_goal, &[1.35, 0.75, 0.43])
    );
    assert!(env.set_goal(&[1.0, 2.0], &mut observation).is_err());
    assert!(matches!(
        make_fetch("FetchReach-v4", &AssetDir::locate())
            .unwrap()
            .reset(&options, &mut observation),
        Err(EnvError::NoInitialPosition { .. })
    ));
}

#[test]
fn unknown_ids_list_the_valid_ones_and_missing_assets_name_the_fix() {
    let error = make_fetch("FetchPushh-v4", &AssetDir::locate())
        .err()
        .unwrap();
    assert!(matches!(error, MakeError::UnknownId { .. }));
    let message = error.to_string();
    for id in valid_ids() {
        assert!(message.contains(&id), "{message}");
    }
    let missing = make_fetch("FetchPush-v4", &AssetDir::new("/nonexistent"))
        .err()
        .unwrap()
        .to_string();
    assert!(missing.contains("scripts/setup.sh"), "{missing}");
}
