//! The DDF on a chain with known step distances, and the generator's choice of bin.

use super::*;
use crate::ddpg::{Ddpg, DdpgConfig};
use crate::policy::Policy;
use crate::replay::{Episode, EpisodeDims, ReplayBuffer};
use rand::SeedableRng;

const T: usize = 50;

/// Where a chain episode keeps its position.
#[derive(Clone, Copy)]
enum ChainLayout {
    /// Observation `[position, noise]`, achieved goal `[position]` (Fetch-like: the observation
    /// holds the achieved goal).
    PositionInObservation,
    /// Observation `[noise]`, achieved goal `[position]` (AntMaze-like: the torso x-y is only in
    /// the achieved goal).
    PositionOnlyInAchievedGoal,
}

impl ChainLayout {
    fn observation_dim(self) -> usize {
        match self {
            Self::PositionInObservation => 2,
            Self::PositionOnlyInAchievedGoal => 1,
        }
    }

    fn observation(self, position: f32, noise: f32) -> Vec<f32> {
        match self {
            Self::PositionInObservation => vec![position, noise],
            Self::PositionOnlyInAchievedGoal => vec![noise],
        }
    }
}

/// A buffer of chain episodes: the state moves by one unit per step from a random start, so the
/// step distance between two states of an episode is their difference in units.
fn chain_buffer(episodes: usize, rng: &mut ChaCha8Rng) -> ReplayBuffer {
    chain_buffer_with(ChainLayout::PositionInObservation, episodes, rng)
}

fn chain_buffer_with(layout: ChainLayout, episodes: usize, rng: &mut ChaCha8Rng) -> ReplayBuffer {
    let dims = EpisodeDims {
        observation_dim: layout.observation_dim(),
        goal_dim: 1,
        action_dim: 1,
    };
    let mut buffer = ReplayBuffer::new(dims, T, episodes * T).unwrap();
    let mut episode = Episode::new(dims);
    for _ in 0..episodes {
        let start: f32 = rng.random_range(-1.0..1.0);
        let position = |t: usize| start + t as f32 * 0.04;
        // A second, constant feature per episode the DDF must learn to ignore.
        let noise: f32 = rng.random_range(-1.0..1.0);
        episode
            .begin(
                &layout.observation(position(0), noise),
                &[position(0)],
                &[0.0],
            )
            .unwrap();
        for t in 1..=T {
            episode
                .push_step(
                    &[0.0],
                    &layout.observation(position(t), noise),
                    &[position(t)],
                    &[0.0],
                    false,
                )
                .unwrap();
        }
        buffer.store(&episode).unwrap();
    }
    buffer
}

/// A small agent: what a curriculum context borrows.
struct Agent {
    ddpg: Ddpg,
    policy: Policy,
}

fn small_policy(observation_dim: usize, goal_dim: usize, rng: &mut ChaCha8Rng) -> Agent {
    let config = DdpgConfig {
        hidden: vec![4],
        ..DdpgConfig::default()
    };
    let ddpg = Ddpg::new(&config, observation_dim + goal_dim, 1, rng).unwrap();
    let policy = Policy::new(ddpg.actor_view(), observation_dim, goal_dim);
    Agent { ddpg, policy }
}

fn metric(metrics: &[(String, f64)], name: &str) -> f64 {
    metrics.iter().find(|(n, _)| n == name).unwrap().1
}

fn chain_context<'a>(buffer: &'a ReplayBuffer, agent: &'a Agent) -> CurriculumContext<'a> {
    CurriculumContext {
        buffer,
        policy: &agent.policy,
        goal_values: agent.ddpg.goal_values(&agent.policy),
        env_steps: (200 * T) as u64,
        epoch: 0,
    }
}

/// A DDF trained once (one retrain) on 200 chain episodes of `layout`, with what it was
/// trained on and the epoch metrics of that retrain.
struct TrainedChain {
    goals: DdfGoals,
    metrics: Vec<(String, f64)>,
    buffer: ReplayBuffer,
    policy: Agent,
    run_dir: std::path::PathBuf,
    rng: ChaCha8Rng,
}

impl TrainedChain {
    fn new(layout: ChainLayout, state: DdfState, seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let buffer = chain_buffer_with(layout, 200, &mut rng);
        let policy = small_policy(layout.observation_dim(), 1, &mut rng);
        let config = DdfConfig {
            state,
            hidden: vec![64, 64],
            batch_size: 256,
            train_steps: 1500,
            retrain_every: 1,
            recent_steps: 200 * T,
            ..DdfConfig::default()
        };
        let bins = config.validate(T).unwrap();
        // Tests run in parallel and several train the same chain: each instance gets its own
        // directory, or one test's drop would delete the files another is about to read.
        static INSTANCE: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
        let instance = INSTANCE.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let run_dir = std::env::temp_dir().join(format!(
            "dynagoal-ddf-chain-{}-{instance}-{seed}-{}-{state:?}",
            std::process::id(),
            layout.observation_dim()
        ));
        std::fs::create_dir_all(&run_dir).unwrap();
        let mut goals = DdfGoals::new(config, bins, layout.observation_dim(), 1, run_dir.clone());
        goals.after_cycle(&chain_context(&buffer, &policy), &mut rng);
        let metrics = goals.take_epoch_metrics();
        Self {
            goals,
            metrics,
            buffer,
            policy,
            run_dir,
            rng,
        }
    }

    fn accuracy(&self) -> f64 {
        metric(&self.metrics, "ddf_val_accuracy")
    }
}

impl Drop for TrainedChain {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.run_dir);
    }
}

#[test]
fn ddf_learns_step_distances_on_a_chain() {
    let mut chain = TrainedChain::new(
        ChainLayout::PositionInObservation,
        DdfState::ObservationAndAchievedGoal,
        5,
    );
    let accuracy = chain.accuracy();
    // Log bins of a deterministic chain are learnable up to the pairs right at a bin edge; 0.9
    // leaves room for those and fails clearly for a DDF that learnt nothing (~0.39 by chance,
    // see the next test).
    assert!(accuracy >= 0.9, "validation accuracy {accuracy}");
    assert_eq!(metric(&chain.metrics, "ddf_retrains"), 1.0);
    let confusion = std::fs::read_to_string(
        chain
            .run_dir
            .join(format!("ddf_confusion_{:09}.csv", 200 * T)),
    )
    .unwrap();
    assert_eq!(confusion.lines().count(), 2 + 5, "{confusion}");

    // From the first state of a chain, the furthest predicted bin is the last one, and the
    // proposed goal is a state at least 20 steps away (its achieved goal is its position).
    let start = [-0.5f64, 0.3];
    let initial = GoalObservation {
        observation: start.to_vec(),
        achieved_goal: vec![start[0]],
        desired_goal: vec![0.0],
    };
    let context = chain_context(&chain.buffer, &chain.policy);
    let mut far = 0;
    for _ in 0..20 {
        let goal = chain
            .goals
            .propose(&initial, &context, &mut chain.rng)
            .expect("trained DDF proposes");
        far += usize::from(goal[0] - start[0] >= 19.0 * 0.04);
    }
    let metrics = chain.goals.take_epoch_metrics();
    assert!(far >= 18, "only {far}/20 proposals were >= 19 steps ahead");
    assert!(metric(&metrics, "ddf_bin_4") > 0.9, "{metrics:?}");
}

#[test]
fn the_ddf_sees_a_position_that_only_the_achieved_goal_holds() {
    // With no position in its input the best a classifier can do is the commonest bin of a
    // uniformly drawn pair (i < j of one episode's T + 1 states).
    let bins = DdfConfig::default().validate(T).unwrap();
    let mut per_bin = vec![0usize; bins.count()];
    for i in 0..=T {
        for j in i + 1..=T {
            per_bin[bins.bin(j - i)] += 1;
        }
    }
    let pairs: usize = per_bin.iter().sum();
    let chance = *per_bin.iter().max().unwrap() as f64 / pairs as f64;

    let accuracy = |layout, state| TrainedChain::new(layout, state, 11).accuracy();
    use ChainLayout::{PositionInObservation, PositionOnlyInAchievedGoal};
    let with_goal = accuracy(
        PositionOnlyInAchievedGoal,
        DdfState::ObservationAndAchievedGoal,
    );
    assert!(
        with_goal >= 0.9,
        "accuracy {with_goal} with the achieved goal"
    );
    let observation_only = accuracy(PositionOnlyInAchievedGoal, DdfState::Observation);
    assert!(
        observation_only <= chance + 0.05,
        "observation-only accuracy {observation_only} beats chance {chance}: the chain leaks position"
    );
    // Where the observation holds the position, the observation alone suffices.
    let fetch_like = accuracy(PositionInObservation, DdfState::Observation);
    assert!(
        fetch_like >= 0.9,
        "accuracy {fetch_like} from the observation alone"
    );
}

#[test]
fn generator_takes_the_furthest_bin_present_or_the_band() {
    let mut chosen = Vec::new();
    select_candidates(&[0, 3, 1, 3, 2], TargetBin::Furthest, &mut chosen);
    assert_eq!(chosen, vec![1, 3]);
    select_candidates(&[0, 1, 1, 0], TargetBin::Furthest, &mut chosen);
    assert_eq!(chosen, vec![1, 2]);
    select_candidates(
        &[0, 3, 1, 3, 2],
        TargetBin::Band { low: 1, high: 2 },
        &mut chosen,
    );
    assert_eq!(chosen, vec![2, 4]);
    select_candidates(&[0, 0], TargetBin::Band { low: 3, high: 4 }, &mut chosen);
    assert!(chosen.is_empty());
    select_candidates(&[], TargetBin::Furthest, &mut chosen);
    assert!(chosen.is_empty());
}

#[test]
fn no_goal_before_the_first_retrain_and_config_errors_name_the_field() {
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    let buffer = chain_buffer(4, &mut rng);
    let policy = small_policy(2, 1, &mut rng);
    let config = DdfConfig {
        retrain_every: 1_000_000,
        ..DdfConfig::default()
    };
    let bins = config.validate(T).unwrap();
    let mut goals = DdfGoals::new(config, bins, 2, 1, std::env::temp_dir());
    let context = CurriculumContext {
        env_steps: 200,
        ..chain_context(&buffer, &policy)
    };
    goals.after_cycle(&context, &mut rng);
    let initial = GoalObservation {
        observation: vec![0.0, 0.0],
        achieved_goal: vec![0.0],
        desired_goal: vec![0.0],
    };
    assert_eq!(goals.propose(&initial, &context, &mut rng), None);

    assert!(matches!(
        DdfConfig {
            bins: 0,
            ..DdfConfig::default()
        }
        .validate(T),
        Err(DdfConfigError::Bins(_))
    ));
    assert!(matches!(
        DdfConfig {
            bins: 51,
            ..DdfConfig::default()
        }
        .validate(T),
        Err(DdfConfigError::Bins(_))
    ));
    let band = DdfConfig {
        target: TargetBin::Band { low: 3, high: 7 },
        ..DdfConfig::default()
    };
    assert!(
        band.validate(T)
            .unwrap_err()
            .to_string()
            .contains("ddf.target.band")
    );
}

fn chain_start(start: f64) -> GoalObservation {
    GoalObservation {
        observation: vec![start, 0.3],
        achieved_goal: vec![start],
        desired_goal: vec![0.0],
    }
}

#[test]
fn quantile_targets_rank_by_the_predicted_distribution() {
    let mut chain = TrainedChain::new(
        ChainLayout::PositionInObservation,
        DdfState::ObservationAndAchievedGoal,
        5,
    );
    let initial = chain_start(-0.5);
    let mean_distance = |goals: &mut DdfGoals, rng: &mut ChaCha8Rng, target| {
        goals.config.target = target;
        let context = chain_context(&chain.buffer, &chain.policy);
        let distances: Vec<f64> = (0..40)
            .map(|_| {
                let goal = goals.propose(&initial, &context, rng).expect("trained");
                goal[0] - initial.achieved_goal[0]
            })
            .collect();
        distances.iter().sum::<f64>() / distances.len() as f64
    };
    let quantile = |score, quantile| TargetBin::Quantile {
        score,
        quantile,
        width: 0.1,
    };
    for score in [SoftScore::ExpectedBin, SoftScore::FurthestProbability] {
        let far = mean_distance(&mut chain.goals, &mut chain.rng, quantile(score, 0.95));
        let near = mean_distance(&mut chain.goals, &mut chain.rng, quantile(score, 0.05));
        // The top 10% by predicted distance lie at least ~20 steps (0.8) ahead; the bottom 10%
        // are states at or behind the start.
        assert!(far >= 19.0 * 0.04, "{score:?}: far proposals {far}");
        assert!(near < 0.2, "{score:?}: near proposals {near}");
    }
}

#[test]
fn a_start_radius_keeps_candidates_from_episodes_that_began_nearby() {
    let mut chain = TrainedChain::new(
        ChainLayout::PositionInObservation,
        DdfState::ObservationAndAchievedGoal,
        5,
    );
    let initial = chain_start(-0.5);
    let context = chain_context(&chain.buffer, &chain.policy);
    chain.goals.config.candidate_start_radius = Some(0.05);
    for _ in 0..20 {
        chain.goals.propose(&initial, &context, &mut chain.rng);
        for &candidate in &chain.goals.eligible {
            let episode = chain.goals.candidates.episode_indices[candidate];
            let start = chain.buffer.episode(episode).achieved_goal(0)[0];
            assert!((f64::from(start) + 0.5).abs() <= 0.05, "start {start}");
        }
        let eligible = chain.goals.eligible.len();
        assert!(eligible > 0 && eligible < 1024 / 4, "{eligible} eligible");
    }
    // Without a radius every candidate is eligible.
    chain.goals.config.candidate_start_radius = None;
    chain.goals.propose(&initial, &context, &mut chain.rng);
    assert_eq!(chain.goals.eligible.len(), 1024);
}

/// A training episode's report: whether its goal was proposed, and reached at the end.
fn outcome(proposed: bool, final_success: bool) -> crate::curriculum::EpisodeReport {
    crate::curriculum::EpisodeReport {
        proposed,
        reached_once: final_success,
        final_success,
    }
}

/// A generator over a small chain buffer, not yet trained.
fn untrained(config: DdfConfig) -> (DdfGoals, ReplayBuffer, Agent, ChaCha8Rng) {
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    let buffer = chain_buffer(8, &mut rng);
    let policy = small_policy(2, 1, &mut rng);
    let bins = config.validate(T).unwrap();
    let goals = DdfGoals::new(config, bins, 2, 1, std::env::temp_dir());
    (goals, buffer, policy, rng)
}

#[test]
fn the_first_retrain_can_come_early() {
    let config = DdfConfig {
        first_retrain_at: Some(100),
        retrain_every: 1_000_000,
        train_steps: 2,
        batch_size: 16,
        validation_pairs: 16,
        ..DdfConfig::default()
    };
    let (mut goals, buffer, policy, mut rng) = untrained(config);
    let at = |env_steps| CurriculumContext {
        env_steps,
        ..chain_context(&buffer, &policy)
    };
    goals.after_cycle(&at(50), &mut rng);
    assert_eq!(metric(&goals.take_epoch_metrics(), "ddf_retrains"), 0.0);
    goals.after_cycle(&at(100), &mut rng);
    assert_eq!(metric(&goals.take_epoch_metrics(), "ddf_retrains"), 1.0);
    assert_eq!(
        goals.next_retrain_at,
        100 + 1_000_000,
        "then every retrain_every"
    );
    // The default waits for `retrain_every`.
    let (goals, ..) = untrained(DdfConfig::default());
    assert_eq!(goals.next_retrain_at, 50_000);
}

#[test]
fn competence_moves_the_target_and_survives_a_checkpoint() {
    let config = DdfConfig {
        target: TargetBin::Quantile {
            score: SoftScore::ExpectedBin,
            quantile: 0.5,
            width: 0.2,
        },
        competence: Some(Competence::default()),
        ..DdfConfig::default()
    };
    let (mut goals, ..) = untrained(config.clone());
    for _ in 0..10 {
        goals.record_outcome(&outcome(true, true));
    }
    // Episodes with the env's goal do not count.
    for _ in 0..10 {
        goals.record_outcome(&outcome(false, false));
    }
    let TargetBin::Quantile { quantile, .. } = goals.effective_target() else {
        panic!("a quantile target");
    };
    assert!((quantile - 0.6).abs() < 1e-12, "{quantile}");
    assert!((metric(&goals.take_epoch_metrics(), "ddf_target_shift") - 0.1).abs() < 1e-12);
    let saved = goals.save_state();
    let (mut restored, ..) = untrained(config);
    restored.load_state(saved).unwrap();
    assert_eq!(restored.competence, goals.competence);

    // A band moves one bin a step and stays inside the bins.
    let (mut banded, ..) = untrained(DdfConfig {
        target: TargetBin::Band { low: 1, high: 2 },
        competence: Some(Competence::default()),
        ..DdfConfig::default()
    });
    for _ in 0..10 {
        banded.record_outcome(&outcome(true, true));
    }
    assert_eq!(
        banded.effective_target(),
        TargetBin::Band { low: 2, high: 3 }
    );
    for _ in 0..50 {
        banded.record_outcome(&outcome(true, true));
    }
    assert_eq!(
        banded.effective_target(),
        TargetBin::Band { low: 3, high: 4 }
    );
    for _ in 0..100 {
        banded.record_outcome(&outcome(true, false));
    }
    assert_eq!(
        banded.effective_target(),
        TargetBin::Band { low: 0, high: 1 }
    );
}

#[test]
fn variant_config_errors_name_the_field() {
    let error = |config: DdfConfig| config.validate(T).unwrap_err().to_string();
    let message = error(DdfConfig {
        competence: Some(Competence::default()),
        ..DdfConfig::default()
    });
    assert!(
        message.contains("ddf.competence") && message.contains("band"),
        "{message}"
    );
    let message = error(DdfConfig {
        pairs: PairSampling {
            anchored_share: 1.5,
            ..PairSampling::default()
        },
        ..DdfConfig::default()
    });
    assert!(message.contains("ddf.pairs.anchored_share"), "{message}");
    let message = error(DdfConfig {
        target: TargetBin::Quantile {
            score: SoftScore::ExpectedBin,
            quantile: 1.5,
            width: 0.1,
        },
        ..DdfConfig::default()
    });
    assert!(
        message.contains("ddf.target.quantile.quantile"),
        "{message}"
    );
    let message = error(DdfConfig {
        candidate_start_radius: Some(0.0),
        ..DdfConfig::default()
    });
    assert!(message.contains("ddf.candidate_start_radius"), "{message}");
    let message = error(DdfConfig {
        competence: Some(Competence {
            low: 0.8,
            high: 0.2,
            ..Competence::default()
        }),
        target: TargetBin::Band { low: 0, high: 1 },
        ..DdfConfig::default()
    });
    assert!(message.contains("ddf.competence.low"), "{message}");
}

fn frontier_config() -> DdfConfig {
    DdfConfig {
        target: TargetBin::Quantile {
            score: SoftScore::ExpectedBin,
            quantile: 0.5,
            width: 0.2,
        },
        frontier: Some(Frontier {
            target_success: 0.5,
            rate: 0.02,
        }),
        ..DdfConfig::default()
    }
}

#[test]
fn the_frontier_moves_the_quantile_continuously_and_survives_a_checkpoint() {
    let (mut goals, ..) = untrained(frontier_config());
    for _ in 0..10 {
        goals.record_outcome(&outcome(true, true));
    }
    // Episodes with the env's goal do not count.
    for _ in 0..10 {
        goals.record_outcome(&outcome(false, false));
    }
    let quantile = |goals: &DdfGoals| match goals.effective_target() {
        TargetBin::Quantile { quantile, .. } => quantile,
        other => panic!("a quantile target, not {other:?}"),
    };
    // Ten successes at rate 0.02 and target 0.5: out by 10 * 0.02 * 0.5.
    assert!(
        (quantile(&goals) - 0.6).abs() < 1e-12,
        "{}",
        quantile(&goals)
    );
    goals.record_outcome(&outcome(true, false));
    assert!(
        (quantile(&goals) - 0.59).abs() < 1e-12,
        "one failure: in by 0.01"
    );
    let metrics = goals.take_epoch_metrics();
    assert!((metric(&metrics, "ddf_target_shift") - 0.09).abs() < 1e-12);
    let saved = goals.save_state();
    let (mut restored, ..) = untrained(frontier_config());
    restored.load_state(saved).unwrap();
    assert_eq!(restored.competence, goals.competence);
    // Bounded by the ranking: never past the furthest candidates.
    for _ in 0..200 {
        restored.record_outcome(&outcome(true, true));
    }
    assert_eq!(quantile(&restored), 1.0);
}

#[test]
fn mixing_keeps_the_env_goal_with_probability_alpha_and_fits_alpha_on_coverage() {
    let config = DdfConfig {
        env_goal_mix: Some(EnvGoalMix {
            achieved_goal_samples: 400,
            desired_goal_samples: 200,
            ..EnvGoalMix::default()
        }),
        ..frontier_config()
    };
    let (mut goals, buffer, policy, mut rng) = untrained(config.clone());
    let context = chain_context(&buffer, &policy);
    // Alpha 0 before the first fit; untrained, the DDF proposes nothing either.
    for _ in 0..20 {
        assert_eq!(goals.propose(&chain_start(0.0), &context, &mut rng), None);
    }
    let metrics = goals.take_epoch_metrics();
    assert_eq!(metric(&metrics, "ddf_env_goal_alpha"), 0.0);
    assert!(
        metric(&metrics, "ddf_kept_env_goal").is_nan(),
        "no goal kept by the draw and none proposed"
    );
    let mixing = goals.mixing.as_mut().unwrap();
    assert_eq!(
        mixing.env_goals.len(),
        8,
        "as many env goals as the buffer holds episodes"
    );
    // Desired goals where the chain's states are: covered, so alpha is large.
    mixing.env_goals = (0..8).map(|i| vec![-1.0 + 0.25 * i as f32]).collect();
    goals.after_cycle(&context, &mut rng);
    let covered_alpha = goals.mixing.as_ref().unwrap().alpha;
    assert!(covered_alpha > 0.2, "{covered_alpha}");
    // With alpha 1 every episode keeps its env goal.
    goals.mixing.as_mut().unwrap().alpha = 1.0;
    for _ in 0..20 {
        assert_eq!(goals.propose(&chain_start(0.0), &context, &mut rng), None);
    }
    assert_eq!(
        metric(&goals.take_epoch_metrics(), "ddf_kept_env_goal"),
        1.0
    );
    // Desired goals far outside what was achieved: alpha small, refit on the next due cycle.
    let mixing = goals.mixing.as_mut().unwrap();
    mixing.env_goals = (0..8).map(|_| vec![50.0]).collect();
    let later = CurriculumContext {
        env_steps: context.env_steps + 100,
        ..chain_context(&buffer, &policy)
    };
    goals.after_cycle(&later, &mut rng);
    let alpha = goals.mixing.as_ref().unwrap().alpha;
    assert!(
        alpha > 0.0 && alpha < 0.01,
        "{alpha} (covered: {covered_alpha})"
    );
    // The mixing's state survives a checkpoint.
    let saved = goals.save_state();
    let (mut restored, ..) = untrained(config);
    restored.load_state(saved).unwrap();
    let (a, b) = (restored.mixing.unwrap(), goals.mixing.unwrap());
    assert_eq!(
        (a.alpha, a.next_refit_at, a.env_goals),
        (b.alpha, b.next_refit_at, b.env_goals)
    );
}

#[test]
fn frontier_and_mixing_config_errors_name_the_field() {
    let error = |config: DdfConfig| config.validate(T).unwrap_err().to_string();
    let message = error(DdfConfig {
        target: TargetBin::Band { low: 0, high: 1 },
        ..frontier_config()
    });
    assert!(
        message.contains("ddf.frontier") && message.contains("quantile"),
        "{message}"
    );
    let message = error(DdfConfig {
        competence: Some(Competence::default()),
        ..frontier_config()
    });
    assert!(
        message.contains("ddf.frontier") && message.contains("competence"),
        "{message}"
    );
    let message = error(DdfConfig {
        frontier: Some(Frontier {
            target_success: 1.0,
            rate: 0.02,
        }),
        ..frontier_config()
    });
    assert!(message.contains("ddf.frontier.target_success"), "{message}");
    let message = error(DdfConfig {
        env_goal_mix: Some(EnvGoalMix {
            bandwidth: 0.0,
            ..EnvGoalMix::default()
        }),
        ..DdfConfig::default()
    });
    assert!(message.contains("ddf.env_goal_mix.bandwidth"), "{message}");
}
