//! SAC and TQC losses and gradients against an independent f64 reference (finite differences)
//! and against one update recorded from PyTorch autograd (sb3's losses), the temperature step, target averaging, checkpoints, thread independence, and a bandit each
//! must solve.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::*;
use crate::config::Algorithm;
use crate::nn::reference::{ReferenceMlp, central_differences, max_relative_error, to_f64};
use crate::test_batch::{BatchShape, OwnedBatch, fitted_goal_inputs, train_on_bandit};

/// Analytic (f32) gradients must match f64 central differences to this relative error.
const GRADIENT_TOLERANCE: f64 = 2e-3;
/// Entries below this magnitude are compared absolutely.
const GRADIENT_FLOOR: f64 = 1e-4;

const INPUT_DIM: usize = 5;
const ACTION_DIM: usize = 2;
const BATCH: usize = 8;
const DISCOUNT: f32 = 0.9;

fn small_config() -> SacConfig {
    SacConfig {
        hidden: vec![16, 12],
        // max_action != 1 exercises the critic's a / max_action input.
        max_action: 2.0,
        // Not 1, so the temperature's factor shows in every gradient.
        initial_temperature: 0.3,
        ..SacConfig::default()
    }
}

const SMALL_TQC: TqcConfig = TqcConfig {
    quantiles: 5,
    top_quantiles_to_drop_per_critic: 2,
};

fn agent(algorithm: Algorithm, rng: &mut ChaCha8Rng) -> SoftActorCritic {
    match algorithm {
        Algorithm::Sac => {
            SoftActorCritic::sac(&small_config(), INPUT_DIM, ACTION_DIM, DISCOUNT, rng)
        }
        Algorithm::Tqc => SoftActorCritic::tqc(
            &small_config(),
            &SMALL_TQC,
            INPUT_DIM,
            ACTION_DIM,
            DISCOUNT,
            rng,
        ),
        Algorithm::Ddpg => unreachable!("not a soft actor-critic"),
    }
    .expect("valid config")
}

const SHAPE: BatchShape = BatchShape {
    input_dim: INPUT_DIM,
    action_dim: ACTION_DIM,
    actions: -2.0..2.0,
    rewards: -1.0..0.0,
};

/// An agent whose target critics differ from the online ones, and fixed noise in its scratch.
fn prepared(algorithm: Algorithm, seed: u64) -> (SoftActorCritic, OwnedBatch) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut agent = agent(algorithm, &mut rng);
    for target in &mut agent.target_critics {
        for p in target.parameters_mut().iter_mut() {
            *p += rng.random_range(-0.2..0.2);
        }
    }
    let batch = OwnedBatch::random(&mut rng, BATCH, &SHAPE);
    let normal = |rng: &mut ChaCha8Rng| -> Vec<f32> {
        (0..BATCH * ACTION_DIM)
            .map(|_| StandardNormal.sample(rng))
            .collect()
    };
    agent.scratch.noise = normal(&mut rng);
    agent.scratch.next_noise = normal(&mut rng);
    (agent, batch)
}

/// The f64 reference: the same losses written loop by loop from the module docs.
struct Reference {
    kind: Critics,
    actor: ReferenceMlp,
    critics: Vec<ReferenceMlp>,
    temperature: f64,
    max_action: f64,
    inputs: Vec<f64>,
    actions: Vec<f64>,
    noise: Vec<f64>,
    /// Per transition: SAC one TD target, TQC the kept quantiles.
    targets: Vec<Vec<f64>>,
}

/// `(y, log pi)` per row of an actor output with `noise`.
fn squashed(output: &[f64], noise: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let (mut actions, mut log_probs) = (Vec::new(), Vec::new());
    for (row, noise) in output
        .chunks_exact(2 * ACTION_DIM)
        .zip(noise.chunks_exact(ACTION_DIM))
    {
        let mut log_prob = 0.0;
        for j in 0..ACTION_DIM {
            let log_std = row[ACTION_DIM + j].clamp(f64::from(LOG_STD_MIN), f64::from(LOG_STD_MAX));
            let y = (row[j] + log_std.exp() * noise[j]).tanh();
            log_prob += -0.5 * noise[j] * noise[j]
                - log_std
                - 0.5 * (2.0 * std::f64::consts::PI).ln()
                - (1.0 - y * y + 1e-6).ln();
            actions.push(y);
        }
        log_probs.push(log_prob);
    }
    (actions, log_probs)
}

fn critic_rows(inputs: &[f64], actions: &[f64], action_scale: f64) -> Vec<f64> {
    inputs
        .chunks_exact(INPUT_DIM)
        .zip(actions.chunks_exact(ACTION_DIM))
        .flat_map(|(input, action)| {
            let mut row = input.to_vec();
            row.extend(action.iter().map(|a| a / action_scale));
            row
        })
        .collect()
}

impl Reference {
    fn new(agent: &SoftActorCritic, batch: &OwnedBatch) -> Self {
        let actor = ReferenceMlp::from_mlp(&agent.actor);
        let temperature = f64::from(agent.temperature());
        let next_inputs = to_f64(&batch.next_inputs);
        let (next_actions, next_log_probs) = squashed(
            &actor.forward(&next_inputs),
            &to_f64(&agent.scratch.next_noise),
        );
        let next_rows = critic_rows(&next_inputs, &next_actions, 1.0);
        let next_values: Vec<Vec<f64>> = agent
            .target_critics
            .iter()
            .map(|target| ReferenceMlp::from_mlp(target).forward(&next_rows))
            .collect();
        let outputs = agent.kind.outputs();
        let targets = (0..BATCH)
            .map(|i| {
                let bootstrap = f64::from(DISCOUNT) * f64::from(batch.bootstrap_mask[i]);
                let reward = f64::from(batch.rewards[i]);
                let soft =
                    |value: f64| reward + bootstrap * (value - temperature * next_log_probs[i]);
                match agent.kind {
                    Critics::Minimum => {
                        vec![soft(
                            next_values
                                .iter()
                                .map(|values| values[i])
                                .fold(f64::INFINITY, f64::min),
                        )]
                    }
                    Critics::TruncatedQuantiles {
                        quantiles,
                        drop_per_critic,
                    } => {
                        let mut pooled: Vec<f64> = next_values
                            .iter()
                            .flat_map(|values| values[i * outputs..(i + 1) * outputs].to_vec())
                            .collect();
                        pooled.sort_by(f64::total_cmp);
                        pooled.truncate(next_values.len() * (quantiles - drop_per_critic));
                        pooled.into_iter().map(soft).collect()
                    }
                }
            })
            .collect();
        Self {
            kind: agent.kind,
            actor,
            critics: agent.critics.iter().map(ReferenceMlp::from_mlp).collect(),
            temperature,
            max_action: f64::from(agent.config.max_action),
            inputs: to_f64(&batch.inputs),
            actions: to_f64(&batch.actions),
            noise: to_f64(&agent.scratch.noise),
            targets,
        }
    }

    /// The whole critic loss with critic `index`'s parameters replaced by `parameters`.
    fn critic_loss(&self, index: usize, parameters: &[f64]) -> f64 {
        let rows = critic_rows(&self.inputs, &self.actions, self.max_action);
        let count = self.critics.len();
        let mut total = 0.0;
        for (k, critic) in self.critics.iter().enumerate() {
            let values = if k == index {
                critic.forward_with(parameters, &rows)
            } else {
                critic.forward(&rows)
            };
            total += match self.kind {
                Critics::Minimum => {
                    0.5 * (0..BATCH)
                        .map(|i| (values[i] - self.targets[i][0]).powi(2))
                        .sum::<f64>()
                        / BATCH as f64
                }
                Critics::TruncatedQuantiles { quantiles, .. } => {
                    let mut sum = 0.0;
                    for i in 0..BATCH {
                        let targets = &self.targets[i];
                        for m in 0..quantiles {
                            let fraction = (m as f64 + 0.5) / quantiles as f64;
                            for &target in targets {
                                let delta = target - values[i * quantiles + m];
                                let huber = if delta.abs() > 1.0 {
                                    delta.abs() - 0.5
                                } else {
                                    0.5 * delta * delta
                                };
                                let indicator = if delta < 0.0 { 1.0 } else { 0.0 };
                                sum += (fraction - indicator).abs() * huber;
                            }
                        }
                    }
                    sum / (BATCH * count * quantiles * self.targets[0].len()) as f64
                }
            };
        }
        total
    }

    /// (actor loss, mean Q) with the actor's parameters replaced by `parameters`.
    fn actor_loss(&self, parameters: &[f64]) -> (f64, f64) {
        let (actions, log_probs) = squashed(
            &self.actor.forward_with(parameters, &self.inputs),
            &self.noise,
        );
        let rows = critic_rows(&self.inputs, &actions, 1.0);
        let values: Vec<Vec<f64>> = self.critics.iter().map(|c| c.forward(&rows)).collect();
        let q: Vec<f64> = (0..BATCH)
            .map(|i| match self.kind {
                Critics::Minimum => values.iter().map(|v| v[i]).fold(f64::INFINITY, f64::min),
                Critics::TruncatedQuantiles { quantiles, .. } => {
                    values
                        .iter()
                        .map(|v| v[i * quantiles..(i + 1) * quantiles].iter().sum::<f64>())
                        .sum::<f64>()
                        / (values.len() * quantiles) as f64
                }
            })
            .collect();
        let mean_q = q.iter().sum::<f64>() / BATCH as f64;
        let loss = (0..BATCH)
            .map(|i| self.temperature * log_probs[i] - q[i])
            .sum::<f64>()
            / BATCH as f64;
        (loss, mean_q)
    }
}

fn check_gradients_against_the_reference(algorithm: Algorithm) {
    let (mut agent, batch) = prepared(algorithm, 10);
    let reference = Reference::new(&agent, &batch);
    let temperature = agent.temperature();
    agent.sample_policy_and_targets(&batch.view(), temperature);
    let expected_targets: Vec<f64> = reference.targets.iter().flatten().copied().collect();
    assert!(
        max_relative_error(&agent.scratch.targets, &expected_targets, 1.0) < 1e-5,
        "{algorithm:?} TD targets"
    );

    let critic_loss = agent.critic_gradients(&batch.view()).expect("finite");
    let expected_critic_loss = reference.critic_loss(0, &reference.critics[0].parameters);
    assert!(
        (f64::from(critic_loss) - expected_critic_loss).abs()
            <= 1e-5 * expected_critic_loss.max(1.0),
        "{algorithm:?} critic loss {critic_loss} vs {expected_critic_loss}"
    );
    for (index, critic) in reference.critics.iter().enumerate() {
        let numeric = central_differences(|p| reference.critic_loss(index, p), &critic.parameters);
        let error = max_relative_error(
            &agent.scratch.critics[index].gradient,
            &numeric,
            GRADIENT_FLOOR,
        );
        println!("{algorithm:?} critic {index} gradient: max relative error {error:.2e}");
        assert!(
            error < GRADIENT_TOLERANCE,
            "{algorithm:?} critic {index}: {error:e}"
        );
    }

    let (actor_loss, mean_q) = agent
        .actor_gradient(&batch.view(), temperature, BATCH)
        .expect("finite");
    let (expected_actor_loss, expected_mean_q) = reference.actor_loss(&reference.actor.parameters);
    for (name, actual, expected) in [
        ("actor loss", actor_loss, expected_actor_loss),
        ("mean Q", mean_q, expected_mean_q),
    ] {
        assert!(
            (f64::from(actual) - expected).abs() <= 1e-5 * expected.abs().max(1.0),
            "{algorithm:?} {name}: {actual} vs {expected}"
        );
    }
    let numeric = central_differences(|p| reference.actor_loss(p).0, &reference.actor.parameters);
    let error = max_relative_error(&agent.scratch.actor_gradient, &numeric, GRADIENT_FLOOR);
    println!("{algorithm:?} actor gradient: max relative error {error:.2e}");
    assert!(error < GRADIENT_TOLERANCE, "{algorithm:?} actor: {error:e}");
}

#[test]
fn sac_losses_and_gradients_match_the_f64_reference() {
    check_gradients_against_the_reference(Algorithm::Sac);
}

#[test]
fn tqc_losses_and_gradients_match_the_f64_reference() {
    check_gradients_against_the_reference(Algorithm::Tqc);
}

/// Adam's first step moves a parameter by `learning_rate` against the gradient's sign, so the
/// temperature's direction and size are known by hand: the gradient of
/// `-log_alpha * (mean log pi + target_entropy)` is `-(mean log pi + target_entropy)`.
#[test]
fn the_temperature_steps_towards_the_target_entropy() {
    for (target_entropy, rises) in [(-50.0, false), (50.0, true)] {
        let (mut agent, batch) = prepared(Algorithm::Sac, 11);
        agent.target_entropy = target_entropy;
        let before = agent.log_temperature[0];
        let stats = agent.update_with_noise(&batch.view()).expect("finite");
        let after = agent.log_temperature[0];
        let expected = before + if rises { 1.0 } else { -1.0 } * agent.config.learning_rate;
        assert!(
            (after - expected).abs() < 1e-6,
            "target entropy {target_entropy}: log alpha {before} -> {after}, expected {expected}"
        );
        // The update's losses used the temperature from before the step.
        assert_eq!(stats.temperature, before.exp());
    }
}

#[test]
fn targets_follow_the_critics_by_tau_after_every_update() {
    let (mut agent, batch) = prepared(Algorithm::Tqc, 12);
    let old_targets: Vec<Vec<f32>> = agent
        .target_critics
        .iter()
        .map(|target| target.parameters().to_vec())
        .collect();
    agent.update_with_noise(&batch.view()).expect("finite");
    let tau = agent.config.tau;
    for ((target, online), old) in agent
        .target_critics
        .iter()
        .zip(&agent.critics)
        .zip(&old_targets)
    {
        for ((&now, &online), &old) in target.parameters().iter().zip(online.parameters()).zip(old)
        {
            let expected = (1.0 - tau) * old + tau * online;
            assert!((now - expected).abs() <= 1e-6 * expected.abs().max(1.0));
        }
    }
}

fn run_updates(
    algorithm: Algorithm,
    parallel_update: bool,
    updates: usize,
) -> (Vec<SoftStats>, ComponentState) {
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let config = SacConfig {
        parallel_update,
        ..small_config()
    };
    let mut agent = match algorithm {
        Algorithm::Sac => SoftActorCritic::sac(&config, INPUT_DIM, ACTION_DIM, DISCOUNT, &mut rng),
        _ => SoftActorCritic::tqc(
            &config, &SMALL_TQC, INPUT_DIM, ACTION_DIM, DISCOUNT, &mut rng,
        ),
    }
    .expect("valid");
    let stats = (0..updates)
        .map(|_| {
            let batch = OwnedBatch::random(&mut rng, 32, &SHAPE);
            agent
                .update_with_rng(&batch.view(), &mut rng)
                .expect("finite")
        })
        .collect();
    (stats, agent.save_state())
}

#[test]
fn parallel_and_sequential_critic_updates_are_bit_identical() {
    for algorithm in [Algorithm::Sac, Algorithm::Tqc] {
        let (sequential_stats, sequential) = run_updates(algorithm, false, 4);
        let (parallel_stats, parallel) = run_updates(algorithm, true, 4);
        assert_eq!(sequential_stats, parallel_stats, "{algorithm:?}");
        assert_eq!(sequential, parallel, "{algorithm:?}");
    }
}

#[test]
fn a_restored_state_continues_exactly_and_wrong_states_change_nothing() {
    for algorithm in [Algorithm::Sac, Algorithm::Tqc] {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let mut trained = agent(algorithm, &mut rng);
        for _ in 0..3 {
            let batch = OwnedBatch::random(&mut rng, 16, &SHAPE);
            trained
                .update_with_rng(&batch.view(), &mut rng)
                .expect("finite");
        }
        let state = trained.save_state();
        let mut restored = agent(algorithm, &mut ChaCha8Rng::seed_from_u64(99));
        restored.load_state(&state).expect("same shapes");
        assert_eq!(restored.save_state(), state);
        let batch = OwnedBatch::random(&mut rng, 16, &SHAPE);
        let mut stream = rng.clone();
        let expected = trained
            .update_with_rng(&batch.view(), &mut rng)
            .expect("finite");
        let actual = restored
            .update_with_rng(&batch.view(), &mut stream)
            .expect("finite");
        assert_eq!(actual, expected, "{algorithm:?}");
        assert_eq!(restored.save_state(), trained.save_state());

        let mut truncated = state.clone();
        truncated.tensors.last_mut().expect("tensors").1.clear();
        let mut fresh = agent(algorithm, &mut ChaCha8Rng::seed_from_u64(7));
        let untouched = fresh.save_state();
        assert!(fresh.load_state(&truncated).is_err());
        assert_eq!(
            fresh.save_state(),
            untouched,
            "{algorithm:?}: a bad state changed the agent"
        );
    }
}

#[test]
fn configs_validate_and_deny_unknown_fields() {
    assert!(SacConfig::default().validate().is_ok());
    assert!(TqcConfig::default().validate().is_ok());
    let bad = SacConfig {
        tau: 1.5,
        ..SacConfig::default()
    };
    assert!(matches!(
        bad.validate(),
        Err(SacError::Config {
            field: "sac.tau",
            ..
        })
    ));
    for correlation in [1.0, -0.1, f32::NAN] {
        let bad = SacConfig {
            noise_correlation: correlation,
            ..SacConfig::default()
        };
        let message = bad.validate().unwrap_err().to_string();
        assert!(message.contains("sac.noise_correlation"), "{message}");
    }
    let too_many_dropped = TqcConfig {
        quantiles: 3,
        top_quantiles_to_drop_per_critic: 3,
    };
    assert!(too_many_dropped.validate().is_err());
    assert!(toml::from_str::<SacConfig>("learning_rat = 0.1").is_err());
    let parsed: SacConfig =
        toml::from_str("critics = 3\ntarget_entropy = { fixed = -1.5 }").unwrap();
    assert_eq!(parsed.critics, 3);
    assert_eq!(parsed.target_entropy, TargetEntropy::Fixed(-1.5));
}

/// A one-step bandit: reward -(a - 0.5)^2, no bootstrapping. The deterministic action
/// `tanh(mean)` must move to 0.5 (the entropy bonus widens the policy, not its mean, here).
#[test]
fn sac_and_tqc_learn_the_best_action_of_a_bandit() {
    for algorithm in [Algorithm::Sac, Algorithm::Tqc] {
        let mut rng = ChaCha8Rng::seed_from_u64(17);
        let config = SacConfig {
            hidden: vec![32, 32],
            ..SacConfig::default()
        };
        let mut agent = match algorithm {
            Algorithm::Sac => SoftActorCritic::sac(&config, 1, 1, 0.0, &mut rng),
            _ => SoftActorCritic::tqc(&config, &TqcConfig::default(), 1, 1, 0.0, &mut rng),
        }
        .expect("valid");
        train_on_bandit(&mut rng, |batch, rng| {
            agent.update_with_rng(batch, rng).expect("finite");
        });
        let mut workspace = agent.actor.workspace();
        let mean = agent.actor.forward(&[0.0], &mut workspace)[0];
        assert!(
            (mean.tanh() - 0.5).abs() < 0.1,
            "{algorithm:?} learned action {}",
            mean.tanh()
        );
    }
}

/// What curricula see: the mean over critics (and TQC's quantiles) of `Q(s, g, tanh(mean))`
/// on inputs normalised by the policy, against the f64 reference.
#[test]
fn goal_values_are_the_mean_critic_of_the_deterministic_action() {
    for algorithm in [Algorithm::Sac, Algorithm::Tqc] {
        let (agent, _) = prepared(algorithm, 13);
        let (observation_dim, goal_dim) = (3, INPUT_DIM - 3);
        let mut policy = Policy::new(Agent::actor(&agent), observation_dim, goal_dim);
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let (observations, goals, inputs) = fitted_goal_inputs(&mut policy, &mut rng, BATCH);
        let inputs = to_f64(&inputs);
        let output = ReferenceMlp::from_mlp(&agent.actor).forward(&inputs);
        let actions: Vec<f64> = output
            .chunks_exact(2 * ACTION_DIM)
            .flat_map(|row| {
                row[..ACTION_DIM]
                    .iter()
                    .map(|mean| mean.tanh())
                    .collect::<Vec<_>>()
            })
            .collect();
        let rows = critic_rows(&inputs, &actions, 1.0);
        let outputs = agent.kind.outputs();
        let mut expected = vec![0.0; BATCH];
        for critic in &agent.critics {
            let values = ReferenceMlp::from_mlp(critic).forward(&rows);
            for (q, row) in expected.iter_mut().zip(values.chunks_exact(outputs)) {
                *q += row.iter().sum::<f64>() / (agent.critics.len() * outputs) as f64;
            }
        }
        let mut scratch = crate::agent::GoalValueScratch::default();
        let mut q = Vec::new();
        agent
            .goal_values(&policy)
            .evaluate(&observations, &goals, &goals, &mut scratch, &mut q);
        assert!(
            max_relative_error(&q, &expected, 1e-3) < 1e-5,
            "{algorithm:?}: {q:?} vs {expected:?}"
        );
    }
}

/// One update recorded from PyTorch autograd (scripts/record_sac_reference.py: sb3's and
/// sb3-contrib's losses, in float64, with this module's small dimensions and settings).
#[derive(serde::Deserialize)]
struct TorchFixture {
    dimensions: TorchDimensions,
    settings: TorchSettings,
    updates: Vec<TorchUpdate>,
}

#[derive(serde::Deserialize)]
struct TorchDimensions {
    input_dim: usize,
    action_dim: usize,
    batch: usize,
    hidden: Vec<usize>,
    critics: usize,
    quantiles: usize,
    top_quantiles_to_drop_per_critic: usize,
}

#[derive(serde::Deserialize)]
struct TorchSettings {
    max_action: f32,
    discount: f32,
    tau: f32,
    learning_rate: f32,
    initial_temperature: f32,
}

#[derive(serde::Deserialize)]
struct TorchParameters {
    actor: Vec<f64>,
    critics: Vec<Vec<f64>>,
    target_critics: Vec<Vec<f64>>,
    log_temperature: f64,
}

#[derive(serde::Deserialize)]
struct TorchBatch {
    inputs: Vec<f32>,
    actions: Vec<f32>,
    rewards: Vec<f32>,
    next_inputs: Vec<f32>,
    bootstrap_mask: Vec<f32>,
    noise: Vec<f32>,
    next_noise: Vec<f32>,
}

#[derive(serde::Deserialize)]
struct TorchGradients {
    temperature: f64,
    critics: Vec<Vec<f64>>,
    actor: Vec<f64>,
}

#[derive(serde::Deserialize)]
struct TorchUpdate {
    algorithm: String,
    before: TorchParameters,
    batch: TorchBatch,
    statistics: std::collections::BTreeMap<String, f64>,
    gradients: TorchGradients,
    after: TorchParameters,
}

fn narrow(values: &[f64]) -> Vec<f32> {
    values.iter().map(|&v| v as f32).collect()
}

/// Largest `|ours - reference| / max(|reference|, floor)` over a buffer.
fn worst_error(ours: &[f32], reference: &[f64], floor: f64) -> f64 {
    assert_eq!(ours.len(), reference.len(), "buffer lengths differ");
    ours.iter()
        .zip(reference)
        .map(|(&a, &b)| (f64::from(a) - b).abs() / b.abs().max(floor))
        .fold(0.0, f64::max)
}

#[test]
fn sac_and_tqc_updates_match_one_recorded_from_pytorch() {
    let fixture: TorchFixture =
        serde_json::from_str(include_str!("torch_reference.json")).expect("fixture parses");
    let (dimensions, settings) = (&fixture.dimensions, &fixture.settings);
    // The fixture was recorded for this module's small agents.
    let config = small_config();
    assert_eq!(
        (
            dimensions.input_dim,
            dimensions.action_dim,
            dimensions.batch
        ),
        (INPUT_DIM, ACTION_DIM, BATCH)
    );
    assert_eq!(dimensions.hidden, config.hidden);
    assert_eq!(dimensions.critics, config.critics);
    assert_eq!(
        (
            dimensions.quantiles,
            dimensions.top_quantiles_to_drop_per_critic
        ),
        (
            SMALL_TQC.quantiles,
            SMALL_TQC.top_quantiles_to_drop_per_critic
        )
    );
    assert_eq!(
        (settings.max_action, settings.discount, settings.tau),
        (config.max_action, DISCOUNT, config.tau)
    );
    assert_eq!(
        (settings.learning_rate, settings.initial_temperature),
        (config.learning_rate, config.initial_temperature)
    );
    assert_eq!(fixture.updates.len(), 2);
    for update in &fixture.updates {
        let algorithm = match update.algorithm.as_str() {
            "sac" => Algorithm::Sac,
            "tqc" => Algorithm::Tqc,
            other => panic!("unknown algorithm {other}"),
        };
        let mut agent = agent(algorithm, &mut ChaCha8Rng::seed_from_u64(0));
        let before = &update.before;
        agent.actor.set_parameters(&narrow(&before.actor)).unwrap();
        for (critic, values) in agent.critics.iter_mut().zip(&before.critics) {
            critic.set_parameters(&narrow(values)).unwrap();
        }
        for (target, values) in agent.target_critics.iter_mut().zip(&before.target_critics) {
            target.set_parameters(&narrow(values)).unwrap();
        }
        agent.log_temperature = [before.log_temperature as f32];
        let batch = &update.batch;
        agent.scratch.noise = batch.noise.clone();
        agent.scratch.next_noise = batch.next_noise.clone();
        let stats = agent
            .update_with_noise(&TransitionBatch {
                inputs: &batch.inputs,
                actions: &batch.actions,
                rewards: &batch.rewards,
                next_inputs: &batch.next_inputs,
                bootstrap_mask: &batch.bootstrap_mask,
            })
            .unwrap();

        let name = algorithm.name();
        let check = |what: &str, error: f64, tolerance: f64| {
            assert!(
                error <= tolerance,
                "{name} {what}: error {error:e} vs PyTorch (tolerance {tolerance:e})"
            );
        };
        let statistic = |key: &str| update.statistics[key];
        for (key, ours) in [
            ("critic_loss", stats.critic_loss),
            ("actor_loss", stats.actor_loss),
            ("mean_q", stats.mean_q),
            ("temperature", stats.temperature),
            ("temperature_loss", stats.temperature_loss),
            ("entropy", stats.entropy),
        ] {
            check(key, worst_error(&[ours], &[statistic(key)], 1e-3), 1e-5);
        }
        // f32 arithmetic against float64 autograd: measured errors are 1e-8 to 1e-5.
        let gradients = &update.gradients;
        for (index, (critic, reference)) in agent
            .scratch
            .critics
            .iter()
            .zip(&gradients.critics)
            .enumerate()
        {
            check(
                &format!("critic {index} gradient"),
                worst_error(&critic.gradient, reference, 1e-3),
                1e-4,
            );
        }
        check(
            "actor gradient",
            worst_error(&agent.scratch.actor_gradient, &gradients.actor, 1e-3),
            1e-4,
        );
        // The temperature's gradient is what its Adam step used: -(mean log pi + target).
        let temperature_gradient = -(f64::from(-stats.entropy) + f64::from(agent.target_entropy));
        check(
            "temperature gradient",
            worst_error(
                &[temperature_gradient as f32],
                &[gradients.temperature],
                1e-3,
            ),
            1e-4,
        );
        // After the Adam steps and the Polyak step (Adam moves each parameter by ~1e-3; the
        // errors measured are ~5e-8).
        let after = &update.after;
        check(
            "actor after",
            worst_error(agent.actor.parameters(), &after.actor, 1.0),
            1e-6,
        );
        for (index, critic) in agent.critics.iter().enumerate() {
            check(
                &format!("critic {index} after"),
                worst_error(critic.parameters(), &after.critics[index], 1.0),
                1e-6,
            );
            check(
                &format!("target critic {index} after"),
                worst_error(
                    agent.target_critics[index].parameters(),
                    &after.target_critics[index],
                    1.0,
                ),
                1e-6,
            );
        }
        check(
            "log temperature after",
            worst_error(&agent.log_temperature, &[after.log_temperature], 1.0),
            1e-6,
        );
    }
}
