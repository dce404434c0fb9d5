//! Env invariants that hold for every Fetch task, whatever the reference says.

use dynagoal_core::{EnvError, GoalEnv, GoalObservation, ResetOptions, SeedTree};
use dynagoal_envs::fetch::{MIN_OBJECT_GRIPPER_DISTANCE, TARGET_AIR_HEIGHT, layout};
use dynagoal_envs::{AssetDir, FetchEnv, MakeError, make_fetch, valid_ids};
use rand::Rng;

fn fetch_ids() -> Vec<String> {
    valid_ids()
        .into_iter()
        .filter(|id| id.starts_with("Fetch"))
        .collect()
}

fn env(id: &str) -> FetchEnv {
    make_fetch(id, &AssetDir::locate()).unwrap()
}

/// Random-action episode under `seed`: every observation value, reward and success flag.
fn trace(env: &mut FetchEnv, seed: u64) -> Vec<f64> {
    let mut rng = SeedTree::new(seed).rng("actions");
    let mut observation = GoalObservation::for_spec(env.spec());
    env.reset(
        &ResetOptions {
            seed: Some(seed),
            ..Default::default()
        },
        &mut observation,
    )
    .unwrap();
    let mut trace = observation.observation.clone();
    trace.extend(&observation.desired_goal);
    for _ in 0..env.spec().max_episode_steps {
        let action: Vec<f32> = (0..4).map(|_| rng.random_range(-1.0..1.0)).collect();
        let outcome = env.step(&action, &mut observation).unwrap();
        trace.extend(&observation.observation);
        trace.extend([outcome.reward, f64::from(u8::from(outcome.is_success))]);
    }
    trace
}

#[test]
fn same_seed_gives_an_identical_rollout() {
    for id in fetch_ids() {
        let mut first = env(&id);
        let a = trace(&mut first, 11);
        // A second episode on the same env, and a fresh env, both reproduce it bit for bit.
        let b = trace(&mut first, 11);
        let c = trace(&mut env(&id), 11);
        assert_eq!(a, b, "{id}: reset did not restore the initial state");
        assert_eq!(a, c, "{id}: fresh env differs");
        assert_ne!(a, trace(&mut first, 12), "{id}: seed has no effect");
    }
}

#[test]
fn step_reward_and_success_are_the_pure_functions_of_the_goals() {
    for id in fetch_ids() {
        let mut env = env(&id);
        let reward = env.spec().reward;
        let mut observation = GoalObservation::for_spec(env.spec());
        let mut rng = SeedTree::new(5).rng("actions");
        for episode in 0..3 {
            env.reset(
                &ResetOptions {
                    seed: Some(episode),
                    ..Default::default()
                },
                &mut observation,
            )
            .unwrap();
            for t in 0..env.spec().max_episode_steps {
                let action: Vec<f32> = (0..4).map(|_| rng.random_range(-1.0..1.0)).collect();
                let outcome = env.step(&action, &mut observation).unwrap();
                assert_eq!(
                    outcome.reward,
                    reward.reward(&observation.achieved_goal, &observation.desired_goal),
                    "{id}"
                );
                assert_eq!(
                    outcome.is_success,
                    reward.is_success(&observation.achieved_goal, &observation.desired_goal),
                    "{id}"
                );
                assert!(!outcome.terminated, "{id}: Fetch never terminates");
                assert_eq!(outcome.truncated, t + 1 == 50, "{id}: time limit");
            }
        }
    }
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
fn bad_actions_are_rejected_and_leave_the_state_untouched() {
    let mut env = env("FetchPickAndPlace-v4");
    let mut observation = GoalObservation::for_spec(env.spec());
    assert!(matches!(
        env.step(&[0.0; 4], &mut observation),
        Err(EnvError::NotReset(_))
    ));
    env.reset(
        &ResetOptions {
            seed: Some(3),
            ..Default::default()
        },
        &mut observation,
    )
    .unwrap();
    env.step(&[0.1, 0.2, -0.3, 0.5], &mut observation).unwrap();
    let (qpos, qvel, before) = (
        env.qpos().to_vec(),
        env.qvel().to_vec(),
        observation.clone(),
    );
    for bad in [
        vec![f32::NAN, 0.0, 0.0, 0.0],
        vec![0.0, f32::INFINITY, 0.0, 0.0],
        vec![0.0; 3],
        vec![0.0; 5],
    ] {
        assert!(
            env.step(&bad, &mut observation).is_err(),
            "{bad:?} accepted"
        );
    }
    assert_eq!(
        (env.qpos(), env.qvel(), &observation),
        (&qpos[..], &qvel[..], &before)
    );
    let bad_goal = ResetOptions {
        goal: Some(vec![1.0, f64::NAN, 0.4]),
        ..Default::default()
    };
    assert!(matches!(
        env.reset(&bad_goal, &mut observation),
        Err(EnvError::NonFiniteGoal { index: 1, .. })
    ));
    assert_eq!(env.qpos(), &qpos[..]);
    // Out-of-range actions are clipped, like Gymnasium: 5.0 acts as 1.0.
    let mut a = make_fetch("FetchPush-v4", &AssetDir::locate()).unwrap();
    let mut b = make_fetch("FetchPush-v4", &AssetDir::locate()).unwrap();
    let (mut oa, mut ob) = (observation.clone(), observation.clone());
    a.reset(
        &ResetOptions {
            seed: Some(1),
            ..Default::default()
        },
        &mut oa,
    )
    .unwrap();
    b.reset(
        &ResetOptions {
            seed: Some(1),
            ..Default::default()
        },
        &mut ob,
    )
    .unwrap();
    a.step(&[5.0, -7.0, 1.0, 0.0], &mut oa).unwrap();
    b.step(&[1.0, -1.0, 1.0, 0.0], &mut ob).unwrap();
    assert_eq!(oa, ob);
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
