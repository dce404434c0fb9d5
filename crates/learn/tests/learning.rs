//! HER + DDPG (and SAC, TQC) must solve the bundled PointReach-v0 goal env, and DDPG must do
//! markedly worse without hindsight relabelling: the end-to-end check that every piece of the learner works together;
//! and a saved policy evaluates the same however its episodes are spread over envs.

use dynagoal_core::GoalEnv;
use dynagoal_core::point::{self, PointReach};
use dynagoal_learn::checkpoint::{CHECKPOINT_FILE, TrainState};
use dynagoal_learn::config::Algorithm;
use dynagoal_learn::config::{GoalSource, MeanActionEpisodes, RolloutSchedule, TrainConfig};
use dynagoal_learn::curriculum::EnvGoals;
use dynagoal_learn::evaluation::{
    EpisodeResult, Evaluation, EvaluationActions, evaluate, evaluate_episodes, reset_seeds,
};
use dynagoal_learn::metrics::{EpochMetrics, MetricSink};
use dynagoal_learn::policy::Policy;
use dynagoal_learn::replay::Relabel;
use dynagoal_learn::train::{POLICY_FILE, RunControl, TrainError, train};
use std::sync::atomic::{AtomicBool, Ordering};

/// Keeps every row in memory.
#[derive(Default)]
struct Rows(Vec<EpochMetrics>);

impl MetricSink for Rows {
    fn epoch(&mut self, metrics: &EpochMetrics) -> std::io::Result<()> {
        self.0.push(metrics.clone());
        Ok(())
    }
}

fn preset() -> TrainConfig {
    toml::from_str(include_str!("../../../configs/point_reach.toml")).unwrap()
}

fn run(config: TrainConfig, threads: usize, seed: u64, label: &str) -> Vec<EpochMetrics> {
    let envs: Vec<Box<dyn GoalEnv>> = (0..threads)
        .map(|_| Box::new(PointReach::new()) as Box<dyn GoalEnv>)
        .collect();
    let resolved = config
        .resolve(envs[0].spec(), GoalSource::Env, seed)
        .unwrap();
    let run_dir = std::env::temp_dir().join(format!(
        "dynagoal-{label}-{}-{seed}-{threads}",
        std::process::id()
    ));
    std::fs::create_dir_all(&run_dir).unwrap();
    let mut rows = Rows::default();
    let stop = AtomicBool::new(false);
    let control = RunControl {
        resume: None,
        config_toml: "",
        stop: &stop,
        coverage: None,
    };
    let summary = train(
        &resolved,
        envs,
        &point::REWARD,
        &mut EnvGoals,
        &mut rows,
        &run_dir,
        control,
    )
    .unwrap();
    assert!(run_dir.join("policy.safetensors").is_file());
    std::fs::remove_dir_all(&run_dir).unwrap();
    assert_eq!(rows.0.len(), resolved.config.schedule.epochs);
    assert_eq!(summary.env_steps, rows.0.last().unwrap().env_steps);
    rows.0
}

/// Final test success (over 100 episodes) of a PointReach run.
fn final_test_success(relabel: Relabel, seed: u64) -> f64 {
    let mut config = preset();
    config.replay.relabel = relabel;
    final_success_over_100_episodes(config, seed, "learning")
}

/// The last epoch's test success, over 100 evaluation episodes, of `config` on PointReach.
fn final_success_over_100_episodes(mut config: TrainConfig, seed: u64, label: &str) -> f64 {
    config.schedule.eval_episodes = 100;
    run(config, 2, seed, label).last().unwrap().test_success
}

#[test]
fn her_solves_point_reach_and_plain_ddpg_does_not() {
    let seeds = [0, 1];
    let with_her: Vec<f64> = seeds
        .iter()
        .map(|&seed| final_test_success(Relabel::Future { k: 4 }, seed))
        .collect();
    let without: Vec<f64> = seeds
        .iter()
        .map(|&seed| final_test_success(Relabel::None, seed))
        .collect();
    let mean = |values: &[f64]| values.iter().sum::<f64>() / values.len() as f64;
    println!("test success with HER {with_her:?}, without {without:?}");
    assert!(mean(&with_her) >= 0.9, "HER reached only {with_her:?}");
    assert!(
        mean(&without) <= mean(&with_her) - 0.5,
        "without HER {without:?} vs with {with_her:?}"
    );
}

#[test]
fn same_seed_gives_identical_metrics_whatever_the_thread_count() {
    let metrics = |threads: usize| {
        let mut config = preset();
        config.schedule.epochs = 2;
        config.schedule.rollout_threads = threads;
        timeless(&run(config, threads, 9, "determinism"))
    };
    let one = metrics(1);
    assert_eq!(one, metrics(1), "same seed, same thread count");
    assert_eq!(one, metrics(2), "one vs two rollout threads");
}

/// A one-epoch policy of `algo`, trained and saved by the loop, loaded back.
fn saved_policy(algo: Algorithm, label: &str) -> Policy {
    let mut config = preset();
    config.agent.algo = algo;
    config.schedule.epochs = 1;
    let env = PointReach::new();
    let resolved = config.resolve(env.spec(), GoalSource::Env, 4).unwrap();
    let run_dir = std::env::temp_dir().join(format!("dynagoal-{label}-{}", std::process::id()));
    std::fs::create_dir_all(&run_dir).unwrap();
    let stop = AtomicBool::new(false);
    let control = RunControl {
        resume: None,
        config_toml: "",
        stop: &stop,
        coverage: None,
    };
    let envs: Vec<Box<dyn GoalEnv>> = vec![Box::new(env)];
    train(
        &resolved,
        envs,
        &point::REWARD,
        &mut EnvGoals,
        &mut Rows::default(),
        &run_dir,
        control,
    )
    .unwrap();
    let (policy, _) = Policy::load(
        &run_dir.join(POLICY_FILE),
        dynagoal_core::point::POINT_REACH_ID,
    )
    .unwrap();
    std::fs::remove_dir_all(&run_dir).unwrap();
    policy
}

fn evaluate_on_envs(
    policy: &Policy,
    count: usize,
    episodes: usize,
    seed: u64,
    actions: EvaluationActions,
) -> Evaluation {
    let envs = (0..count)
        .map(|_| Box::new(PointReach::new()) as Box<dyn GoalEnv>)
        .collect();
    evaluate(policy, envs, episodes, seed, actions).unwrap()
}

#[test]
fn a_saved_policy_evaluates_the_same_on_one_env_or_several_and_with_the_observer_runner() {
    let policy = saved_policy(Algorithm::Ddpg, "evaluation");
    let (episodes, seed) = (11, 77);
    let on_envs = |count| {
        evaluate_on_envs(
            &policy,
            count,
            episodes,
            seed,
            EvaluationActions::Deterministic,
        )
    };
    let one = on_envs(1);
    assert_eq!(one.episodes.len(), episodes);
    assert_eq!(one, on_envs(3), "episode i on env i % 3");
    assert_eq!(one, on_envs(16), "more envs than episodes");
    let mut observed_steps = 0;
    let direct = evaluate_episodes(
        &policy,
        &mut PointReach::new(),
        0..episodes,
        reset_seeds(seed),
        EvaluationActions::Deterministic,
        |_, moment| observed_steps += usize::from(moment.outcome.is_some()),
    )
    .unwrap();
    assert_eq!(
        direct, one.episodes,
        "the video path runs the same episodes"
    );
    let steps: usize = direct.iter().map(|result| result.steps).sum();
    assert_eq!(observed_steps, steps);
    let successes = direct.iter().filter(|result| result.success).count();
    assert_eq!(one.success, successes as f64 / episodes as f64);
    // A deterministic actor has nothing to sample: `Sampled` runs the same episodes.
    assert_eq!(
        one,
        on_envs_sampled(&policy, 1, episodes, seed, 5),
        "DDPG acts deterministically when asked to sample"
    );
}

fn on_envs_sampled(
    policy: &Policy,
    count: usize,
    episodes: usize,
    seed: u64,
    action_seed: u64,
) -> Evaluation {
    let actions = EvaluationActions::Sampled { seed: action_seed };
    evaluate_on_envs(policy, count, episodes, seed, actions)
}

/// `dynagoal eval --stochastic`: a SAC actor's samples are the seed's alone (not the spread
/// over envs), and they are not its mean's episodes.
#[test]
fn a_sampled_evaluation_depends_on_its_seed_alone_and_is_not_the_deterministic_one() {
    let policy = saved_policy(Algorithm::Sac, "sampled-evaluation");
    let (episodes, seed) = (9, 78);
    let sampled = on_envs_sampled(&policy, 1, episodes, seed, 5);
    assert_eq!(sampled, on_envs_sampled(&policy, 3, episodes, seed, 5));
    assert_eq!(sampled, on_envs_sampled(&policy, 1, episodes, seed, 5));
    let per_episode = |evaluation: &Evaluation, value: fn(&EpisodeResult) -> f64| -> Vec<f64> {
        evaluation.episodes.iter().map(value).collect()
    };
    let distances = |evaluation: &Evaluation| per_episode(evaluation, |e| e.final_goal_distance);
    let initial = |evaluation: &Evaluation| per_episode(evaluation, |e| e.initial_goal_distance);
    let deterministic =
        evaluate_on_envs(&policy, 1, episodes, seed, EvaluationActions::Deterministic);
    assert_eq!(
        initial(&sampled),
        initial(&deterministic),
        "the same resets"
    );
    assert_ne!(distances(&sampled), distances(&deterministic));
    assert_ne!(
        distances(&sampled),
        distances(&on_envs_sampled(&policy, 1, episodes, seed, 6)),
        "another action seed, other draws"
    );
}

/// SAC and TQC + HER solve PointReach too, on the DDPG preset's schedule, batch and network
/// widths (not rl-zoo's Fetch recipe, which is sized for Fetch): the backbones run end to end
/// through the loop, the policy's squashed-Gaussian exploration and deterministic head included.
#[test]
fn sac_and_tqc_with_her_solve_point_reach() {
    for algo in [Algorithm::Sac, Algorithm::Tqc] {
        let mut config = preset();
        config.agent.algo = algo;
        config.sac.hidden = config.ddpg.hidden.clone();
        config.agent.clip_target = false;
        config.schedule.epochs = 6;
        config.schedule.eval_episodes = 100;
        let rows = run(config, 2, 0, algo.name());
        let success: Vec<f64> = rows.iter().map(|row| row.test_success).collect();
        println!("{} test success by epoch {success:?}", algo.name());
        assert!(
            *success.last().unwrap() >= 0.9,
            "{} reached only {success:?}",
            algo.name()
        );
        assert!(rows[0].statistic("temperature").is_some());
    }
}

/// Keeps every row and raises `stop` once cycle `cycle` of epoch `epoch` has finished, as a
/// signal handler would.
struct StopAfter<'a> {
    rows: Vec<EpochMetrics>,
    at: (usize, usize),
    stop: &'a AtomicBool,
}

impl MetricSink for StopAfter<'_> {
    fn epoch(&mut self, metrics: &EpochMetrics) -> std::io::Result<()> {
        self.rows.push(metrics.clone());
        Ok(())
    }
    fn cycle(&mut self, epoch: usize, cycle: usize) {
        if (epoch, cycle) == self.at {
            self.stop.store(true, Ordering::Relaxed);
        }
    }
}

/// What must not depend on timing: every row with its wall-clock columns zeroed, as text (so
/// that a NaN column, e.g. the distance of replaced goals when none was replaced, equals itself;
/// `{:?}` prints every f64 exactly).
fn timeless(rows: &[EpochMetrics]) -> Vec<String> {
    rows.iter()
        .map(|row| {
            format!(
                "{:?}",
                EpochMetrics {
                    wall_time_s: 0.0,
                    env_steps_per_s: 0.0,
                    phase_times: Default::default(),
                    ..row.clone()
                }
            )
        })
        .collect()
}

/// Mean-action training episodes (`schedule.mean_action_episodes`) act without the exploration
/// noise: a run whose every episode acts by the mean must not depend on the noise settings, an
/// exploring run must, and one in two by the mean is neither of them.
#[test]
fn mean_action_episodes_ignore_the_exploration_noise_and_exploring_ones_do_not() {
    let metrics = |mean_action: MeanActionEpisodes, noise: f32| {
        let mut config = preset();
        config.schedule.epochs = 2;
        config.schedule.mean_action_episodes = mean_action;
        config.agent.gaussian_noise = noise;
        config.agent.random_action_probability = f64::from(noise);
        timeless(&run(config, 2, 5, "mean-action"))
    };
    let all_mean = metrics(every(1), 0.2);
    assert_eq!(
        all_mean,
        metrics(every(1), 0.9),
        "the noise leaked into mean-action episodes"
    );
    let exploring = metrics(MeanActionEpisodes::Never, 0.2);
    assert_ne!(exploring, metrics(MeanActionEpisodes::Never, 0.9));
    let half = metrics(every(2), 0.2);
    assert_ne!(half, all_mean);
    assert_ne!(half, exploring);
}

/// Half the episodes acting by the mean still leaves HER enough exploration to solve PointReach.
#[test]
fn her_solves_point_reach_with_half_its_episodes_by_the_mean_action() {
    let mut config = preset();
    config.schedule.mean_action_episodes = every(2);
    let success = final_success_over_100_episodes(config, 0, "mean-action-learning");
    assert!(success >= 0.9, "test success {success}");
}

/// `schedule.mean_action_episodes = { every = k }`.
fn every(k: u64) -> MeanActionEpisodes {
    MeanActionEpisodes::Every(std::num::NonZeroU64::new(k).expect("k > 0"))
}

fn overlapped_preset() -> TrainConfig {
    let mut config = preset();
    config.schedule.rollouts = RolloutSchedule::Overlapped;
    config
}

/// The overlapped schedule runs episodes on another thread while the agent updates: its metrics
/// must still be a function of the seed alone (not of thread timing or the number of rollout
/// threads), and it must differ from the sequential schedule (the episodes it collects come from
/// a policy one cycle older), or the switch did nothing.
#[test]
fn overlapped_rollouts_are_deterministic_and_not_the_sequential_schedule() {
    let metrics = |mut config: TrainConfig, threads: usize| {
        config.schedule.epochs = 2;
        config.schedule.rollout_threads = threads;
        run(config, threads, 9, "overlapped")
    };
    let overlapped = metrics(overlapped_preset(), 1);
    let one = timeless(&overlapped);
    assert_eq!(
        one,
        timeless(&metrics(overlapped_preset(), 1)),
        "same seed, same threads"
    );
    assert_eq!(
        one,
        timeless(&metrics(overlapped_preset(), 2)),
        "one vs two rollout threads"
    );
    let sequential = metrics(preset(), 1);
    let env_steps =
        |rows: &[EpochMetrics]| rows.iter().map(|row| row.env_steps).collect::<Vec<_>>();
    assert_eq!(
        env_steps(&overlapped),
        env_steps(&sequential),
        "both schedules collect the same env steps an epoch"
    );
    let sequential = timeless(&sequential);
    assert_ne!(one, sequential, "the overlapped schedule changed nothing");
}

/// A run stopped in the middle of an epoch under the overlapped schedule (the next cycle's
/// episodes already collected and stored) resumes from its checkpoint to exactly the metrics of
/// an uninterrupted run.
#[test]
fn an_overlapped_run_stopped_mid_epoch_resumes_exactly() {
    let mut config = overlapped_preset();
    config.schedule.epochs = 2;
    let resolved = config
        .clone()
        .resolve(PointReach::new().spec(), GoalSource::Env, 5)
        .unwrap();
    let envs = || -> Vec<Box<dyn GoalEnv>> { vec![Box::new(PointReach::new())] };
    let uninterrupted = timeless(&run(config, 1, 5, "overlapped-reference"));

    let run_dir =
        std::env::temp_dir().join(format!("dynagoal-overlapped-resume-{}", std::process::id()));
    std::fs::create_dir_all(&run_dir).unwrap();
    let stop = AtomicBool::new(false);
    let cycles = resolved.config.schedule.cycles_per_epoch;
    assert!(
        cycles >= 3,
        "the test needs a cycle in the middle of an epoch"
    );
    let mut sink = StopAfter {
        rows: Vec::new(),
        at: (1, cycles / 2),
        stop: &stop,
    };
    let control = RunControl {
        resume: None,
        config_toml: "overlapped",
        stop: &stop,
        coverage: None,
    };
    let stopped = train(
        &resolved,
        envs(),
        &point::REWARD,
        &mut EnvGoals,
        &mut sink,
        &run_dir,
        control,
    );
    assert!(
        matches!(stopped, Err(TrainError::Interrupted { epoch: 1, cycle }) if cycle == cycles / 2 + 1),
        "{stopped:?}"
    );
    let (state, _) = TrainState::load(
        &run_dir.join(CHECKPOINT_FILE),
        dynagoal_core::point::POINT_REACH_ID,
        &|toml| toml == "overlapped",
    )
    .unwrap();
    let resumed_stop = AtomicBool::new(false);
    let control = RunControl {
        resume: Some(state),
        config_toml: "overlapped",
        stop: &resumed_stop,
        coverage: None,
    };
    let mut rows = Rows(sink.rows);
    train(
        &resolved,
        envs(),
        &point::REWARD,
        &mut EnvGoals,
        &mut rows,
        &run_dir,
        control,
    )
    .unwrap();
    std::fs::remove_dir_all(&run_dir).unwrap();
    assert_eq!(timeless(&rows.0), uninterrupted);
}

/// The overlapped schedule learns: PointReach solved like the sequential schedule solves it.
#[test]
fn her_solves_point_reach_with_overlapped_rollouts() {
    let success = final_success_over_100_episodes(overlapped_preset(), 0, "overlapped-learning");
    assert!(success >= 0.9, "overlapped HER reached only {success}");
}
