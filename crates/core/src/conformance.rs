//! The conformance kit: one generic set of checks that every [`GoalEnv`] must pass, after
//! Gymnasium's `check_env` (`gymnasium/utils/env_checker.py`).
//!
//! [`check_env`] builds fresh environments with a factory and checks the [`GoalEnv`] contract
//! through the trait alone: spec consistency, "reset before step", determinism by seed, the step
//! reward and success equal to the pure [`crate::GoalReward`] of the new goals, the time limit and
//! the flags, rejected input leaving the state untouched, `set_goal` changing only the desired
//! goal, explicit reset goals, and out-of-range actions acting as the bounds. Family-specific
//! facts (sampling ranges, physics) stay in each family's own tests.
//!
//! It is a test kit: a broken rule panics with a message naming the env and the rule.

use crate::env::{EnvError, GoalEnv, GoalObservation, ResetOptions, StepOutcome};
use crate::seed::SeedTree;
use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// Builds a fresh environment, the same one every call.
pub type EnvFactory<'a> = dyn FnMut() -> Box<dyn GoalEnv> + 'a;

/// Steps of the determinism traces (or the episode length, when shorter).
const TRACE_STEPS: usize = 60;

/// Runs every check on environments built by `make`; panics on the first broken rule.
///
/// Three environments are built (building compiles a model, which can dominate the time): every
/// check after the first starts with a seeded reset, so the two reused ones carry nothing over.
pub fn check_env(make: &mut EnvFactory<'_>) {
    let mut env = make();
    let mut twin = make();
    check_spec_and_reset_before_step(env.as_mut());
    check_determinism(env.as_mut(), make().as_mut());
    check_rewards_flags_and_time_limit(env.as_mut());
    check_bad_input_leaves_the_state_untouched(env.as_mut(), twin.as_mut());
    check_set_goal_changes_only_the_desired_goal(env.as_mut(), twin.as_mut());
    check_explicit_goal(env.as_mut());
    check_out_of_range_actions_act_as_the_bounds(env.as_mut(), twin.as_mut());
}

fn seeded(seed: u64) -> ResetOptions {
    ResetOptions::seeded(seed)
}

fn random_action(env: &dyn GoalEnv, rng: &mut ChaCha8Rng) -> Vec<f32> {
    let spec = env.spec();
    (0..spec.action_dim)
        .map(|_| rng.random_range(spec.action_low..spec.action_high))
        .collect()
}

/// Everything an episode under `seed` shows: each observation and every outcome field.
fn trace(env: &mut dyn GoalEnv, seed: u64, steps: usize) -> Vec<f64> {
    let mut rng = SeedTree::new(seed).rng("conformance actions");
    let mut observation = GoalObservation::for_spec(env.spec());
    env.reset(&seeded(seed), &mut observation).unwrap();
    let mut trace = flatten(&observation);
    for _ in 0..steps {
        let action = random_action(env, &mut rng);
        let outcome = env.step(&action, &mut observation).unwrap();
        trace.extend(flatten(&observation));
        trace.extend(outcome_values(&outcome));
    }
    trace
}

fn flatten(observation: &GoalObservation) -> Vec<f64> {
    let mut values = observation.observation.clone();
    values.extend(&observation.achieved_goal);
    values.extend(&observation.desired_goal);
    values
}

fn outcome_values(outcome: &StepOutcome) -> [f64; 4] {
    let flag = |b: bool| f64::from(u8::from(b));
    [
        outcome.reward,
        flag(outcome.terminated),
        flag(outcome.truncated),
        flag(outcome.is_success),
    ]
}

/// `env` must be fresh (never reset).
fn check_spec_and_reset_before_step(env: &mut dyn GoalEnv) {
    let spec = env.spec().clone();
    let id = &spec.id;
    assert!(
        spec.observation_dim > 0 && spec.goal_dim > 0 && spec.action_dim > 0,
        "{id}: every dimension must be at least 1"
    );
    assert!(
        spec.action_low < spec.action_high,
        "{id}: action bounds {} .. {}",
        spec.action_low,
        spec.action_high
    );
    assert!(spec.max_episode_steps > 0, "{id}: max_episode_steps is 0");
    assert!(spec.dt.is_finite() && spec.dt > 0.0, "{id}: dt {}", spec.dt);
    let mut observation = GoalObservation::for_spec(&spec);
    assert!(
        matches!(
            env.step(&vec![0.0; spec.action_dim], &mut observation),
            Err(EnvError::NotReset(_))
        ),
        "{id}: step before reset must fail with NotReset"
    );
    assert!(
        matches!(
            env.set_goal(&vec![0.0; spec.goal_dim], &mut observation),
            Err(EnvError::NotReset(_))
        ),
        "{id}: set_goal before reset must fail with NotReset"
    );
    // Reset fills a default (empty) observation to the spec's sizes, with finite values.
    let mut observation = GoalObservation::default();
    env.reset(&seeded(0), &mut observation).unwrap();
    assert_eq!(
        (
            observation.observation.len(),
            observation.achieved_goal.len(),
            observation.desired_goal.len()
        ),
        (spec.observation_dim, spec.goal_dim, spec.goal_dim),
        "{id}: reset observation sizes"
    );
    assert!(
        flatten(&observation).iter().all(|v| v.is_finite()),
        "{id}: reset observation is not finite"
    );
}

fn check_determinism(env: &mut dyn GoalEnv, fresh: &mut dyn GoalEnv) {
    let id = env.spec().id.clone();
    let steps = TRACE_STEPS.min(env.spec().max_episode_steps);
    let first = trace(env, 11, steps);
    assert_eq!(
        first,
        trace(env, 11, steps),
        "{id}: a second episode with the same seed differs (reset did not restore the state)"
    );
    assert_eq!(
        first,
        trace(fresh, 11, steps),
        "{id}: a fresh env with the same seed differs"
    );
    assert_ne!(
        first,
        trace(env, 12, steps),
        "{id}: the reset seed has no effect"
    );
}

fn check_rewards_flags_and_time_limit(env: &mut dyn GoalEnv) {
    let spec = env.spec().clone();
    let id = &spec.id;
    let mut rng = SeedTree::new(5).rng("conformance actions");
    let mut observation = GoalObservation::for_spec(&spec);
    env.reset(&seeded(5), &mut observation).unwrap();
    // Start on the goal, so that success (and both reward values of a sparse reward) can occur.
    let here = observation.achieved_goal.clone();
    env.set_goal(&here, &mut observation).unwrap();
    let mut successes = 0;
    // One step past the limit: `truncated` stays set, stepping goes on.
    for t in 1..=spec.max_episode_steps + 1 {
        let action = random_action(env, &mut rng);
        let outcome = env.step(&action, &mut observation).unwrap();
        let (achieved, desired) = (&observation.achieved_goal, &observation.desired_goal);
        // An env whose reward form is unknown to Rust (a Python GoalEnv's) has no pure
        // reward to compare with.
        if let Some(reward) = spec.reward {
            assert_eq!(
                outcome.reward,
                reward.reward(achieved, desired),
                "{id} step {t}: reward is not the pure goal reward"
            );
            assert_eq!(
                outcome.is_success,
                reward.is_success(achieved, desired),
                "{id} step {t}: is_success is not the pure goal success"
            );
        }
        let goal_termination = spec.terminates(achieved, desired);
        if spec.can_terminate_without_success {
            assert!(
                outcome.terminated || !goal_termination,
                "{id} step {t}: the goal is reached and can end the episode, but terminated is false"
            );
        } else {
            assert_eq!(
                outcome.terminated, goal_termination,
                "{id} step {t}: terminated is not the spec's goal termination (can_terminate {})",
                spec.can_terminate
            );
        }
        assert_eq!(
            outcome.truncated,
            t >= spec.max_episode_steps,
            "{id} step {t}: truncated must be set from step {} on",
            spec.max_episode_steps
        );
        assert!(
            flatten(&observation).iter().all(|v| v.is_finite()),
            "{id} step {t}: observation is not finite"
        );
        successes += usize::from(outcome.is_success);
        if outcome.terminated {
            break;
        }
    }
    assert!(
        successes > 0,
        "{id}: an episode started on its goal never succeeded"
    );
}

fn check_bad_input_leaves_the_state_untouched(env: &mut dyn GoalEnv, twin: &mut dyn GoalEnv) {
    let spec = env.spec().clone();
    let id = &spec.id;
    let mut rng = SeedTree::new(3).rng("conformance actions");
    let first = random_action(env, &mut rng);
    let second = random_action(env, &mut rng);
    let mut observation = GoalObservation::for_spec(&spec);
    let mut twin_observation = GoalObservation::for_spec(&spec);
    env.reset(&seeded(3), &mut observation).unwrap();
    env.step(&first, &mut observation).unwrap();
    twin.reset(&seeded(3), &mut twin_observation).unwrap();
    twin.step(&first, &mut twin_observation).unwrap();
    let before = observation.clone();
    let n = spec.action_dim;
    let mut bad_actions = vec![vec![0.0; n - 1], vec![0.0; n + 1]];
    for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
        let mut action = vec![0.0; n];
        action[n - 1] = bad;
        bad_actions.push(action);
    }
    for action in &bad_actions {
        assert!(
            env.step(action, &mut observation).is_err(),
            "{id}: action {action:?} was accepted"
        );
    }
    let g = spec.goal_dim;
    let mut nan_goal = vec![0.0; g];
    nan_goal[0] = f64::NAN;
    let bad_goals = [nan_goal, vec![0.0; g + 1], vec![0.0; g - 1]];
    for goal in &bad_goals {
        assert!(
            env.set_goal(goal, &mut observation).is_err(),
            "{id}: set_goal {goal:?} was accepted"
        );
        let options = ResetOptions {
            seed: Some(4),
            goal: Some(goal.clone()),
            initial_xy: None,
        };
        assert!(
            env.reset(&options, &mut observation).is_err(),
            "{id}: reset goal {goal:?} was accepted"
        );
    }
    let bad_start = ResetOptions {
        seed: Some(4),
        goal: None,
        initial_xy: Some([f64::INFINITY, 0.0]),
    };
    assert!(
        env.reset(&bad_start, &mut observation).is_err(),
        "{id}: an infinite initial position was accepted"
    );
    assert_eq!(
        observation, before,
        "{id}: rejected input changed the observation"
    );
    // Still the same episode: the next step continues from the untouched state.
    let outcome = env.step(&second, &mut observation).unwrap();
    let twin_outcome = twin.step(&second, &mut twin_observation).unwrap();
    assert_eq!(
        (observation, outcome),
        (twin_observation, twin_outcome),
        "{id}: rejected input changed the state"
    );
}

fn check_set_goal_changes_only_the_desired_goal(env: &mut dyn GoalEnv, twin: &mut dyn GoalEnv) {
    let spec = env.spec().clone();
    let id = &spec.id;
    let mut rng = SeedTree::new(7).rng("conformance actions");
    let action = random_action(env, &mut rng);
    let mut observation = GoalObservation::for_spec(&spec);
    let mut twin_observation = GoalObservation::for_spec(&spec);
    env.reset(&seeded(7), &mut observation).unwrap();
    twin.reset(&seeded(7), &mut twin_observation).unwrap();
    // A goal a little off the start: reachable in every env, and not the sampled one.
    let goal: Vec<f64> = observation.achieved_goal.iter().map(|v| v + 0.01).collect();
    let before = observation.clone();
    env.set_goal(&goal, &mut observation).unwrap();
    assert_eq!(observation.desired_goal, goal, "{id}: set_goal not shown");
    assert_eq!(
        (&observation.observation, &observation.achieved_goal),
        (&before.observation, &before.achieved_goal),
        "{id}: set_goal changed more than the desired goal"
    );
    let outcome = env.step(&action, &mut observation).unwrap();
    twin.step(&action, &mut twin_observation).unwrap();
    assert_eq!(
        observation.desired_goal, goal,
        "{id}: the set goal was lost"
    );
    if let Some(reward) = spec.reward {
        assert_eq!(
            outcome.reward,
            reward.reward(&observation.achieved_goal, &goal),
            "{id}: reward after set_goal"
        );
    }
    assert_eq!(
        (&observation.observation, &observation.achieved_goal),
        (
            &twin_observation.observation,
            &twin_observation.achieved_goal
        ),
        "{id}: set_goal changed the dynamics"
    );
}

fn check_explicit_goal(env: &mut dyn GoalEnv) {
    let spec = env.spec().clone();
    let mut observation = GoalObservation::for_spec(&spec);
    env.reset(&seeded(8), &mut observation).unwrap();
    let goal: Vec<f64> = observation.desired_goal.iter().map(|v| v + 0.02).collect();
    let options = ResetOptions {
        seed: Some(8),
        goal: Some(goal.clone()),
        initial_xy: None,
    };
    env.reset(&options, &mut observation).unwrap();
    assert_eq!(
        observation.desired_goal, goal,
        "{}: the explicit reset goal was not used",
        spec.id
    );
}

fn check_out_of_range_actions_act_as_the_bounds(env: &mut dyn GoalEnv, twin: &mut dyn GoalEnv) {
    let spec = env.spec().clone();
    let (low, high) = (spec.action_low, spec.action_high);
    let mut observation = GoalObservation::for_spec(&spec);
    let mut twin_observation = GoalObservation::for_spec(&spec);
    env.reset(&seeded(1), &mut observation).unwrap();
    twin.reset(&seeded(1), &mut twin_observation).unwrap();
    let mut rng = SeedTree::new(1).rng("conformance actions");
    for _ in 0..5 {
        // Values up to 5 times past the bounds, some inside them.
        let wide: Vec<f32> = (0..spec.action_dim)
            .map(|_| rng.random_range(5.0 * low..5.0 * high))
            .collect();
        let clipped: Vec<f32> = wide.iter().map(|a| a.clamp(low, high)).collect();
        let outcome = env.step(&wide, &mut observation).unwrap();
        let twin_outcome = twin.step(&clipped, &mut twin_observation).unwrap();
        assert_eq!(
            (&observation, outcome),
            (&twin_observation, twin_outcome),
            "{}: out-of-range actions must act as the clipped ones",
            spec.id
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::point::PointReach;

    #[test]
    fn point_reach_conforms() {
        check_env(&mut || Box::new(PointReach::new()));
    }

    /// An env that never truncates must fail the kit.
    struct NoTimeLimit(PointReach);

    impl GoalEnv for NoTimeLimit {
        fn spec(&self) -> &crate::EnvSpec {
            self.0.spec()
        }
        fn reset(
            &mut self,
            options: &ResetOptions,
            observation: &mut GoalObservation,
        ) -> Result<(), EnvError> {
            self.0.reset(options, observation)
        }
        fn set_goal(
            &mut self,
            goal: &[f64],
            observation: &mut GoalObservation,
        ) -> Result<(), EnvError> {
            self.0.set_goal(goal, observation)
        }
        fn step(
            &mut self,
            action: &[f32],
            observation: &mut GoalObservation,
        ) -> Result<StepOutcome, EnvError> {
            let mut outcome = self.0.step(action, observation)?;
            outcome.truncated = false;
            Ok(outcome)
        }
    }

    #[test]
    #[should_panic(expected = "truncated must be set from step 20 on")]
    fn an_env_without_a_time_limit_fails() {
        check_env(&mut || Box::new(NoTimeLimit(PointReach::new())));
    }
}
