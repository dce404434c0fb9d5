//! DDPG losses and gradients against an independent f64 reference, update order, target
//! averaging, divergence reporting, checkpoints, and a bandit it must solve.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::*;
use crate::agent::{BatchError, GoalValueScratch};
use crate::nn::reference::{ReferenceMlp, central_differences, max_relative_error, to_f64};
use crate::test_batch::{BatchShape, OwnedBatch, fitted_goal_inputs, train_on_bandit};

/// Analytic (f32) gradients must match f64 central differences to this relative error.
const GRADIENT_TOLERANCE: f64 = 1e-3;
/// Entries below this magnitude are compared absolutely.
const GRADIENT_FLOOR: f64 = 1e-4;

const INPUT_DIM: usize = 5;
const ACTION_DIM: usize = 2;
const BATCH: usize = 8;
const DISCOUNT: f32 = 0.9;
/// Fetch-style clip for -1/0 rewards: [-1 / (1 - discount), 0].
const CLIP: (f32, f32) = (-10.0, 0.0);

fn small_config() -> DdpgConfig {
    DdpgConfig {
        hidden: vec![16, 12],
        // max_u != 1 exercises every division by it.
        max_action: 2.0,
        action_l2: 0.7,
        ..DdpgConfig::default()
    }
}

/// Actions within the actor's bound; positive rewards too, so that some TD targets hit the
/// upper clip at 0.
fn shape(max_action: f32) -> BatchShape {
    BatchShape {
        input_dim: INPUT_DIM,
        action_dim: ACTION_DIM,
        actions: -max_action..max_action,
        rewards: -1.0..0.5,
    }
}

/// An agent whose targets differ from the online networks, so that the TD target depends on
/// the target parameters only (as it must).
fn agent_with_distinct_targets(rng: &mut impl Rng) -> Ddpg {
    let mut agent = Ddpg::new(&small_config(), INPUT_DIM, ACTION_DIM, rng).expect("valid config");
    for network in [Network::TargetActor, Network::TargetCritic] {
        let noisy: Vec<f32> = agent
            .parameters(network)
            .iter()
            .map(|&p| p + rng.random_range(-0.2..0.2))
            .collect();
        agent.set_parameters(network, &noisy).expect("same length");
    }
    // Non-zero biases in the online networks as well.
    for network in [Network::Actor, Network::Critic] {
        let noisy: Vec<f32> = agent
            .parameters(network)
            .iter()
            .map(|&p| p + rng.random_range(-0.1..0.1))
            .collect();
        agent.set_parameters(network, &noisy).expect("same length");
    }
    agent
}

/// baselines' losses in f64, written from the formulas, on reference copies of the networks.
struct ReferenceDdpg {
    actor: ReferenceMlp,
    critic: ReferenceMlp,
    max_action: f64,
    action_l2: f64,
    inputs: Vec<f64>,
    actions: Vec<f64>,
    td_targets: Vec<f64>,
    clipped_targets: usize,
}

impl ReferenceDdpg {
    fn new(agent: &Ddpg, batch: &OwnedBatch) -> Self {
        let config = agent.config();
        let max_action = f64::from(config.max_action);
        let target_actor = ReferenceMlp::from_mlp(&agent.target_actor);
        let target_critic = ReferenceMlp::from_mlp(&agent.target_critic);
        let next_inputs = to_f64(&batch.next_inputs);
        // pi'(s') = max_u tanh(.); the critic sees pi' / max_u.
        let next_actions: Vec<f64> = target_actor
            .forward(&next_inputs)
            .iter()
            .map(|y| max_action * y)
            .collect();
        let next_q = target_critic.forward(&critic_rows(&next_inputs, &next_actions, max_action));
        let (low, high) = (f64::from(CLIP.0), f64::from(CLIP.1));
        let mut clipped_targets = 0;
        let td_targets = (0..batch.rewards.len())
            .map(|i| {
                let raw = f64::from(batch.rewards[i])
                    + f64::from(DISCOUNT) * f64::from(batch.bootstrap_mask[i]) * next_q[i];
                if raw < low || raw > high {
                    clipped_targets += 1;
                }
                raw.clamp(low, high)
            })
            .collect();
        Self {
            actor: ReferenceMlp::from_mlp(&agent.actor),
            critic: ReferenceMlp::from_mlp(&agent.critic),
            max_action,
            action_l2: f64::from(config.action_l2),
            inputs: to_f64(&batch.inputs),
            actions: to_f64(&batch.actions),
            td_targets,
            clipped_targets,
        }
    }

    fn critic_loss(&self, critic_parameters: &[f64]) -> f64 {
        let rows = critic_rows(&self.inputs, &self.actions, self.max_action);
        let q = self.critic.forward_with(critic_parameters, &rows);
        q.iter()
            .zip(&self.td_targets)
            .map(|(q, y)| (y - q).powi(2))
            .sum::<f64>()
            / q.len() as f64
    }

    /// (actor loss, mean Q(s, pi(s))).
    fn actor_loss(&self, actor_parameters: &[f64]) -> (f64, f64) {
        let policy: Vec<f64> = self
            .actor
            .forward_with(actor_parameters, &self.inputs)
            .iter()
            .map(|y| self.max_action * y)
            .collect();
        let q = self
            .critic
            .forward(&critic_rows(&self.inputs, &policy, self.max_action));
        let mean_q = q.iter().sum::<f64>() / q.len() as f64;
        let penalty = policy
            .iter()
            .map(|p| (p / self.max_action).powi(2))
            .sum::<f64>()
            / policy.len() as f64;
        (-mean_q + self.action_l2 * penalty, mean_q)
    }
}

fn critic_rows(inputs: &[f64], actions: &[f64], max_action: f64) -> Vec<f64> {
    inputs
        .chunks_exact(INPUT_DIM)
        .zip(actions.chunks_exact(ACTION_DIM))
        .flat_map(|(input, action)| {
            input
                .iter()
                .copied()
                .chain(action.iter().map(|a| a / max_action))
                .collect::<Vec<_>>()
        })
        .collect()
}

#[test]
fn losses_and_gradients_match_f64_reference() {
    let mut rng = ChaCha8Rng::seed_from_u64(10);
    let mut agent = agent_with_distinct_targets(&mut rng);
    let batch = OwnedBatch::random(&mut rng, BATCH, &shape(agent.config().max_action));
    let reference = ReferenceDdpg::new(&agent, &batch);
    assert!(
        reference.clipped_targets > 0 && reference.clipped_targets < BATCH,
        "the batch should exercise both sides of the TD clip, {} of {BATCH} clipped",
        reference.clipped_targets
    );

    let stats = agent
        .compute_gradients(&batch.view(), DISCOUNT, CLIP)
        .expect("finite");
    let expected_critic_loss = reference.critic_loss(&reference.critic.parameters);
    let (expected_actor_loss, expected_mean_q) = reference.actor_loss(&reference.actor.parameters);
    for (name, actual, expected) in [
        ("critic loss", stats.critic_loss, expected_critic_loss),
        ("actor loss", stats.actor_loss, expected_actor_loss),
        ("mean Q", stats.mean_q, expected_mean_q),
    ] {
        assert!(
            (f64::from(actual) - expected).abs() <= 1e-5 * expected.abs().max(1.0),
            "{name}: {actual} vs {expected}"
        );
    }

    let numeric_critic =
        central_differences(|p| reference.critic_loss(p), &reference.critic.parameters);
    let numeric_actor =
        central_differences(|p| reference.actor_loss(p).0, &reference.actor.parameters);
    let critic_error = max_relative_error(
        &agent.buffers.critic_gradient,
        &numeric_critic,
        GRADIENT_FLOOR,
    );
    let actor_error = max_relative_error(
        &agent.buffers.actor_gradient,
        &numeric_actor,
        GRADIENT_FLOOR,
    );
    println!(
        "max relative error: critic gradient {critic_error:.2e}, actor gradient {actor_error:.2e}"
    );
    assert!(
        critic_error < GRADIENT_TOLERANCE,
        "critic gradient: {critic_error:e}"
    );
    assert!(
        actor_error < GRADIENT_TOLERANCE,
        "actor gradient: {actor_error:e}"
    );
}

/// Both gradients come from the pre-update networks; the update then applies one Adam step
/// each, and nothing else changes.
#[test]
fn update_steps_both_networks_from_pre_update_gradients() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut agent = agent_with_distinct_targets(&mut rng);
    let batch = OwnedBatch::random(&mut rng, BATCH, &shape(agent.config().max_action));

    let mut expected = agent.clone();
    expected
        .compute_gradients(&batch.view(), DISCOUNT, CLIP)
        .expect("finite");
    let (actor_gradient, critic_gradient) = (
        expected.buffers.actor_gradient.clone(),
        expected.buffers.critic_gradient.clone(),
    );
    let mut actor_parameters = agent.parameters(Network::Actor).to_vec();
    let mut critic_parameters = agent.parameters(Network::Critic).to_vec();
    let mut actor_adam = Adam::new(actor_parameters.len(), agent.config().actor_lr);
    let mut critic_adam = Adam::new(critic_parameters.len(), agent.config().critic_lr);
    actor_adam.step(&mut actor_parameters, &actor_gradient);
    critic_adam.step(&mut critic_parameters, &critic_gradient);

    let targets_before = (
        agent.parameters(Network::TargetActor).to_vec(),
        agent.parameters(Network::TargetCritic).to_vec(),
    );
    agent.update(&batch.view(), DISCOUNT, CLIP).expect("finite");
    assert_eq!(
        agent.parameters(Network::Actor),
        actor_parameters.as_slice()
    );
    assert_eq!(
        agent.parameters(Network::Critic),
        critic_parameters.as_slice()
    );
    assert_eq!(
        agent.parameters(Network::TargetActor),
        targets_before.0.as_slice()
    );
    assert_eq!(
        agent.parameters(Network::TargetCritic),
        targets_before.1.as_slice()
    );
    assert_eq!(agent.snapshot().actor_optimizer, *actor_adam.state());
    assert_eq!(agent.snapshot().critic_optimizer, *critic_adam.state());
}

#[test]
fn targets_start_as_copies_and_follow_by_polyak() {
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    let mut agent = Ddpg::new(&small_config(), INPUT_DIM, ACTION_DIM, &mut rng).expect("valid");
    assert_eq!(
        agent.parameters(Network::TargetActor),
        agent.parameters(Network::Actor)
    );
    assert_eq!(
        agent.parameters(Network::TargetCritic),
        agent.parameters(Network::Critic)
    );

    let batch = OwnedBatch::random(&mut rng, BATCH, &shape(agent.config().max_action));
    agent.update(&batch.view(), DISCOUNT, CLIP).expect("finite");
    let before = agent.snapshot();
    agent.update_target();
    for (online, target_before, target_after) in [
        (
            &before.actor,
            &before.target_actor,
            agent.parameters(Network::TargetActor),
        ),
        (
            &before.critic,
            &before.target_critic,
            agent.parameters(Network::TargetCritic),
        ),
    ] {
        for ((&o, &t), &after) in online.iter().zip(target_before).zip(target_after) {
            let expected = 0.95 * f64::from(t) + 0.05 * f64::from(o);
            assert!(
                (f64::from(after) - expected).abs() < 1e-7,
                "{after} vs {expected}"
            );
        }
    }
}

#[test]
fn divergence_names_the_network_and_leaves_parameters_untouched() {
    let mut rng = ChaCha8Rng::seed_from_u64(13);
    let mut agent = Ddpg::new(&small_config(), INPUT_DIM, ACTION_DIM, &mut rng).expect("valid");
    let mut batch = OwnedBatch::random(&mut rng, BATCH, &shape(agent.config().max_action));
    let before = agent.snapshot();

    batch.rewards[3] = f32::NAN;
    let error = agent
        .update(&batch.view(), DISCOUNT, CLIP)
        .expect_err("NaN reward");
    assert_eq!(
        error,
        DdpgError::NonFinite {
            component: Component::Critic,
            quantity: Quantity::Loss
        }
    );
    assert!(error.to_string().contains("critic loss"), "{error}");
    assert_eq!(agent.snapshot(), before);

    // A broken actor weight leaves the critic loss finite (the TD target uses the target actor)
    // but not the actor loss.
    batch.rewards[3] = -1.0;
    let mut actor = before.actor.clone();
    actor[0] = f32::INFINITY;
    agent
        .set_parameters(Network::Actor, &actor)
        .expect("same length");
    let error = agent
        .update(&batch.view(), DISCOUNT, CLIP)
        .expect_err("infinite weight");
    assert!(
        matches!(
            error,
            DdpgError::NonFinite {
                component: Component::Actor,
                ..
            }
        ),
        "{error:?}"
    );
    assert!(error.to_string().starts_with("the actor "), "{error}");
}

#[test]
fn bad_batches_and_arguments_are_typed_errors() {
    let mut rng = ChaCha8Rng::seed_from_u64(14);
    let mut agent = Ddpg::new(&small_config(), INPUT_DIM, ACTION_DIM, &mut rng).expect("valid");
    let batch = OwnedBatch::random(&mut rng, BATCH, &shape(agent.config().max_action));
    let mut short = batch.view();
    short.rewards = &batch.rewards[1..];
    assert!(matches!(
        agent.update(&short, DISCOUNT, CLIP),
        Err(DdpgError::Batch(BatchError::Length {
            what: "batch.rewards",
            ..
        }))
    ));
    let mut ragged = batch.view();
    ragged.inputs = &batch.inputs[1..];
    assert!(matches!(
        agent.update(&ragged, DISCOUNT, CLIP),
        Err(DdpgError::Batch(BatchError::Rows {
            what: "batch.inputs",
            ..
        }))
    ));
    let mut empty = batch.view();
    empty.inputs = &[];
    assert_eq!(
        agent.update(&empty, DISCOUNT, CLIP),
        Err(DdpgError::Batch(BatchError::Empty))
    );
    assert_eq!(
        agent.update(&batch.view(), 1.5, CLIP),
        Err(DdpgError::Discount(1.5))
    );
    assert!(matches!(
        agent.update(&batch.view(), DISCOUNT, (0.0, -1.0)),
        Err(DdpgError::TargetClip { .. })
    ));
    let mut actions = vec![0.0; 3];
    assert!(matches!(
        agent.act(&batch.inputs, &mut actions),
        Err(DdpgError::Length { .. })
    ));
    assert!(matches!(
        Ddpg::new(&small_config(), 0, ACTION_DIM, &mut rng),
        Err(DdpgError::Dimensions { .. })
    ));
}

#[test]
fn act_and_q_values_are_the_online_networks() {
    let mut rng = ChaCha8Rng::seed_from_u64(15);
    let mut agent = agent_with_distinct_targets(&mut rng);
    let batch = OwnedBatch::random(&mut rng, BATCH, &shape(agent.config().max_action));
    let max_action = f64::from(agent.config().max_action);
    let mut actions = vec![0.0; BATCH * ACTION_DIM];
    agent
        .act(&batch.inputs, &mut actions)
        .expect("shapes match");
    let expected: Vec<f64> = ReferenceMlp::from_mlp(&agent.actor)
        .forward(&to_f64(&batch.inputs))
        .iter()
        .map(|y| max_action * y)
        .collect();
    assert!(max_relative_error(&actions, &expected, 1e-3) < 1e-5);
    assert!(actions.iter().all(|a| f64::from(a.abs()) <= max_action));

    let mut q = vec![0.0; BATCH];
    agent
        .q_values(&batch.inputs, &batch.actions, &mut q)
        .expect("shapes match");
    let expected_q = ReferenceMlp::from_mlp(&agent.critic).forward(&critic_rows(
        &to_f64(&batch.inputs),
        &to_f64(&batch.actions),
        max_action,
    ));
    assert!(max_relative_error(&q, &expected_q, 1e-3) < 1e-5);
}

#[test]
fn goal_values_are_the_critic_of_the_policy_action_on_normalised_inputs() {
    let mut rng = ChaCha8Rng::seed_from_u64(17);
    let agent = agent_with_distinct_targets(&mut rng);
    let (observation_dim, goal_dim) = (3, INPUT_DIM - 3);
    let mut policy = crate::policy::Policy::new(agent.actor_view(), observation_dim, goal_dim);
    // Non-trivial normalisers, so that raw and normalised inputs differ.
    let (observations, goals, inputs) = fitted_goal_inputs(&mut policy, &mut rng, BATCH);
    let mut inference = agent.clone();
    let mut actions = vec![0.0; BATCH * ACTION_DIM];
    inference.act(&inputs, &mut actions).unwrap();
    let mut expected = vec![0.0; BATCH];
    inference
        .q_values(&inputs, &actions, &mut expected)
        .unwrap();

    let mut scratch = GoalValueScratch::default();
    let mut q = Vec::new();
    agent
        .goal_values(&policy)
        .evaluate(&observations, &goals, &goals, &mut scratch, &mut q);
    let expected: Vec<f64> = expected.iter().map(|&v| f64::from(v)).collect();
    assert!(max_relative_error(&q, &expected, 1e-3) < 1e-5);
    // The scratch is reused for another batch size.
    agent.goal_values(&policy).evaluate(
        &observations[..observation_dim],
        &goals[..goal_dim],
        &goals[..goal_dim],
        &mut scratch,
        &mut q,
    );
    assert_eq!(q.len(), 1);
    assert!(max_relative_error(&q, &expected[..1], 1e-3) < 1e-5);
}

#[test]
fn snapshot_round_trips_and_rejects_wrong_lengths() {
    let mut rng = ChaCha8Rng::seed_from_u64(16);
    let mut agent = Ddpg::new(&small_config(), INPUT_DIM, ACTION_DIM, &mut rng).expect("valid");
    let batch = OwnedBatch::random(&mut rng, BATCH, &shape(agent.config().max_action));
    agent.update(&batch.view(), DISCOUNT, CLIP).expect("finite");
    agent.update_target();
    let snapshot = agent.snapshot();

    let mut restored = Ddpg::new(&small_config(), INPUT_DIM, ACTION_DIM, &mut rng).expect("valid");
    assert_ne!(restored.snapshot(), snapshot);
    restored.restore(&snapshot).expect("same shapes");
    assert_eq!(restored.snapshot(), snapshot);
    // Same state, same next update.
    let next = agent.update(&batch.view(), DISCOUNT, CLIP).expect("finite");
    assert_eq!(
        restored
            .update(&batch.view(), DISCOUNT, CLIP)
            .expect("finite"),
        next
    );

    let mut bad = snapshot.clone();
    bad.critic_optimizer.second_moment.pop();
    let before = restored.snapshot();
    assert!(matches!(
        restored.restore(&bad),
        Err(DdpgError::Length {
            what: "snapshot.critic_optimizer.second_moment",
            ..
        })
    ));
    assert_eq!(
        restored.snapshot(),
        before,
        "a failed restore changes nothing"
    );
    assert!(matches!(
        restored.set_parameters(Network::TargetCritic, &[0.0; 3]),
        Err(DdpgError::Length { .. })
    ));
}

#[test]
fn config_defaults_validation_and_serde() {
    let config = DdpgConfig::default();
    assert_eq!(config.hidden, vec![256, 256, 256]);
    assert_eq!((config.actor_lr, config.critic_lr), (1e-3, 1e-3));
    assert_eq!(
        (config.polyak, config.action_l2, config.max_action),
        (0.95, 1.0, 1.0)
    );
    assert_eq!(config.validate(), Ok(()));

    let invalid = [
        (
            DdpgConfig {
                hidden: vec![],
                ..DdpgConfig::default()
            },
            "hidden",
        ),
        (
            DdpgConfig {
                hidden: vec![64, 0],
                ..DdpgConfig::default()
            },
            "hidden",
        ),
        (
            DdpgConfig {
                actor_lr: 0.0,
                ..DdpgConfig::default()
            },
            "actor_lr",
        ),
        (
            DdpgConfig {
                critic_lr: f32::NAN,
                ..DdpgConfig::default()
            },
            "critic_lr",
        ),
        (
            DdpgConfig {
                max_action: -1.0,
                ..DdpgConfig::default()
            },
            "max_action",
        ),
        (
            DdpgConfig {
                polyak: 1.5,
                ..DdpgConfig::default()
            },
            "polyak",
        ),
        (
            DdpgConfig {
                action_l2: -0.1,
                ..DdpgConfig::default()
            },
            "action_l2",
        ),
    ];
    for (config, field) in invalid {
        let error = config.validate().expect_err(field);
        assert!(error.to_string().contains(field), "{error}");
    }

    let parsed: DdpgConfig =
        serde_json::from_str(r#"{"hidden": [64, 64], "polyak": 0.9}"#).expect("valid JSON");
    assert_eq!(
        parsed,
        DdpgConfig {
            hidden: vec![64, 64],
            polyak: 0.9,
            ..DdpgConfig::default()
        }
    );
    assert!(serde_json::from_str::<DdpgConfig>(r#"{"polyack": 0.9}"#).is_err());
}

/// A one-step bandit: reward -(a - 0.5)^2, no bootstrapping. The actor must move to a = 0.5.
#[test]
fn learns_the_best_action_of_a_bandit() {
    let mut rng = ChaCha8Rng::seed_from_u64(17);
    let config = DdpgConfig {
        hidden: vec![32, 32],
        action_l2: 0.0,
        ..DdpgConfig::default()
    };
    let mut agent = Ddpg::new(&config, 1, 1, &mut rng).expect("valid");
    train_on_bandit(&mut rng, |batch, _| {
        agent.update(batch, 0.0, (-10.0, 10.0)).expect("finite");
    });
    let mut action = [0.0];
    agent.act(&[0.0], &mut action).expect("shapes match");
    assert!(
        (action[0] - 0.5).abs() < 0.05,
        "learned action {}",
        action[0]
    );
}

#[test]
fn parallel_and_sequential_updates_are_bit_identical() {
    let run = |parallel_update: bool| {
        let mut rng = ChaCha8Rng::seed_from_u64(21);
        let config = DdpgConfig {
            parallel_update,
            ..small_config()
        };
        let mut agent = Ddpg::new(&config, INPUT_DIM, ACTION_DIM, &mut rng).expect("valid config");
        let mut stats = Vec::new();
        for _ in 0..5 {
            let batch = OwnedBatch::random(&mut rng, 32, &shape(config.max_action));
            let update = agent
                .update(&batch.view(), 0.9, (-10.0, 0.0))
                .expect("finite");
            stats.push((update.critic_loss, update.actor_loss, update.mean_q));
            agent.update_target();
        }
        (stats, agent.snapshot())
    };
    let (sequential_stats, sequential) = run(false);
    let (parallel_stats, parallel) = run(true);
    assert_eq!(sequential_stats, parallel_stats);
    assert_eq!(sequential, parallel);
}

/// On each bf16 kernel that runs here: losses and both gradients against the f64 reference
/// within bf16 precision (norm-relative), and the two-thread update still bit-identical to one
/// thread.
#[test]
fn bf16_update_matches_the_reference_within_bf16_precision_and_threads_do_not_matter() {
    for kernel in [Kernel::AmxBf16, Kernel::Avx512Bf16] {
        match kernel.runs_here() {
            Ok(()) => bf16_update_matches_the_reference(kernel),
            Err(reason) => println!("skipping the {} DDPG test: {reason}", kernel.name()),
        }
    }
}

fn bf16_update_matches_the_reference(kernel: Kernel) {
    let mut rng = ChaCha8Rng::seed_from_u64(10);
    let mut agent = agent_with_distinct_targets(&mut rng);
    agent.set_kernel(kernel).expect("kernel runs here");
    let batch = OwnedBatch::random(&mut rng, BATCH, &shape(agent.config().max_action));
    let reference = ReferenceDdpg::new(&agent, &batch);
    let stats = agent
        .compute_gradients(&batch.view(), DISCOUNT, CLIP)
        .expect("finite");
    let (expected_actor_loss, expected_mean_q) = reference.actor_loss(&reference.actor.parameters);
    for (name, actual, expected) in [
        (
            "critic loss",
            stats.critic_loss,
            reference.critic_loss(&reference.critic.parameters),
        ),
        ("actor loss", stats.actor_loss, expected_actor_loss),
        ("mean Q", stats.mean_q, expected_mean_q),
    ] {
        assert!(
            (f64::from(actual) - expected).abs() <= 2e-2 * expected.abs().max(0.1),
            "{name}: {actual} vs {expected}"
        );
    }
    let norm_error = |analytic: &[f32], numeric: &[f64]| -> f64 {
        let difference: f64 = analytic
            .iter()
            .zip(numeric)
            .map(|(&a, &n)| (f64::from(a) - n).powi(2))
            .sum();
        (difference / numeric.iter().map(|n| n * n).sum::<f64>()).sqrt()
    };
    let critic_error = norm_error(
        &agent.buffers.critic_gradient,
        &central_differences(|p| reference.critic_loss(p), &reference.critic.parameters),
    );
    let actor_error = norm_error(
        &agent.buffers.actor_gradient,
        &central_differences(|p| reference.actor_loss(p).0, &reference.actor.parameters),
    );
    println!("norm-relative error: critic gradient {critic_error:.2e}, actor {actor_error:.2e}");
    assert!(critic_error < 2e-2, "critic gradient: {critic_error:e}");
    assert!(actor_error < 2e-2, "actor gradient: {actor_error:e}");

    let run = |parallel_update: bool| {
        let mut rng = ChaCha8Rng::seed_from_u64(21);
        let config = DdpgConfig {
            parallel_update,
            ..small_config()
        };
        let mut agent = Ddpg::new(&config, INPUT_DIM, ACTION_DIM, &mut rng).expect("valid config");
        agent.set_kernel(kernel).expect("kernel runs here");
        let mut stats = Vec::new();
        for _ in 0..5 {
            let batch = OwnedBatch::random(&mut rng, 32, &shape(config.max_action));
            let update = agent
                .update(&batch.view(), 0.9, (-10.0, 0.0))
                .expect("finite");
            stats.push((update.critic_loss, update.actor_loss, update.mean_q));
            agent.update_target();
        }
        (stats, agent.snapshot())
    };
    assert_eq!(run(false), run(true));
}
