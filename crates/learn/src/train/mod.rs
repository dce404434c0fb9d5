//! The training loop: HER as in OpenAI baselines (`her/experiment/train.py`) on any off-policy
//! [`Agent`] (DDPG, SAC, TQC), one function that reads top to bottom — collect, store, update,
//! evaluate, log.
//!
//! Per epoch: `cycles_per_epoch` x [collect `episodes_per_cycle` episodes with the exploring
//! policy (goals from the proposer, else the env), store them and update the normalisers from
//! HER samples of just those episodes, run `updates_per_cycle` agent updates, the agent's
//! end-of-cycle step (DDPG's target networks), let the proposer refit], then evaluate the
//! deterministic policy on the env's own
//! goals, snapshot the goals, save the policy and log a row (with the `goals_*` diagnostics the
//! loop measures for every goal source).
//!
//! Everything the loop changes lives in one `LoopState` (besides the proposer, which keeps its
//! own state), so a checkpoint and a restore are one call each. The proposer sees the agent only
//! through a read-only [`CurriculumContext`].
//!
//! Determinism: every episode's reset seed and exploration stream are derived from the run seed
//! and the episode's index, and workers' results are gathered in episode order, so the metrics
//! do not depend on `rollout_threads` or on thread timing.

use crate::agent::{Agent, AgentError};
use crate::checkpoint::{CHECKPOINT_FILE, CheckpointError, TrainState};
use crate::config::{MeanActionEpisodes, ResolvedConfig, RolloutSchedule};
use crate::coverage::{COVERAGE_FILE, CoverageLog, evaluate_coverage};
use crate::curriculum::{
    CurriculumContext, EpisodeReport, GOALS_FILE, GoalProposer, GoalSnapshots,
};
use crate::evaluation::{EvaluationActions, evaluate_on};
use crate::metrics::{EpochMetrics, MetricSink, PhaseTimes};
use crate::policy::{Policy, PolicyError};
use crate::progress::{Mean, Progress, StatisticMeans};
use crate::registry::build_agent;
use crate::replay::{Episode, EpisodeSource, ReplayBuffer, ReplayError, TransitionSample};
use dynagoal_core::{BatchReward, CoveragePlan, EnvError, EnvSpec, GoalEnv, GoalReward, SeedTree};
use rand_chacha::ChaCha8Rng;
use std::borrow::Cow;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

mod batch;
mod rollout;

use batch::TrainingBatch;
use rollout::{EpisodeOutcome, EpisodePlan, GoalRecord, Worker, collect, workers_for};

/// The file a run directory keeps its latest policy in.
pub const POLICY_FILE: &str = "policy.safetensors";

#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    #[error("environment: {0}")]
    Env(#[from] EnvError),
    #[error("replay buffer: {0}")]
    Replay(#[from] ReplayError),
    #[error("epoch {epoch}: {source}; the last saved policy (end of epoch {last_saved}) is intact")]
    Diverged {
        epoch: usize,
        last_saved: String,
        source: AgentError,
    },
    #[error("could not set up the agent: {0}")]
    Setup(AgentError),
    #[error(transparent)]
    Policy(#[from] PolicyError),
    #[error("cannot write metrics: {0}")]
    Metrics(std::io::Error),
    #[error("cannot write goal snapshots: {0}")]
    Snapshots(std::io::Error),
    #[error("cannot write coverage results: {0}")]
    Coverage(std::io::Error),
    #[error("the envs do not match: {0}")]
    Envs(String),
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    #[error("cannot resume: {0}")]
    Resume(String),
    #[error("stopped at epoch {epoch}, cycle {cycle}; a checkpoint was written")]
    Interrupted { epoch: usize, cycle: usize },
}

/// What a finished run reports.
#[derive(Clone, Debug, PartialEq)]
pub struct TrainSummary {
    pub epochs: usize,
    pub env_steps: u64,
    pub final_test_success: f64,
    pub wall_time_s: f64,
}

/// baselines' `_update_normalizer`: HER-sample `T x n_episodes` transitions from just the new
/// episodes and feed their observations and (relabelled) goals to the normalisers.
fn update_normalizers(
    policy: &mut Policy,
    episodes: &[Episode],
    config: &ResolvedConfig,
    reward: &dyn BatchReward,
    sample: &mut TransitionSample,
    rng: &mut ChaCha8Rng,
) -> Result<(), TrainError> {
    let count = episodes.iter().map(Episode::len).sum();
    episodes.sample_transitions(count, config.config.replay.relabel, reward, rng, sample)?;
    policy
        .observation_normalizer
        .update(&sample.observations)
        .expect("observation width");
    policy
        .goal_normalizer
        .update(&sample.goals)
        .expect("goal width");
    policy.observation_normalizer.recompute_stats();
    policy.goal_normalizer.recompute_stats();
    Ok(())
}

/// Plans the next `count` episodes in episode order: resets `worker` to each one's start and asks
/// the proposer for its goal. Proposals read the state as it is now, so they are the same
/// whichever thread later runs the episodes; the episodes reset again from the same seed.
fn plan_episodes(
    count: usize,
    mean_action_episodes: MeanActionEpisodes,
    worker: &mut Worker,
    seeds: &SeedTree,
    state: &mut LoopState,
    proposer: &mut dyn GoalProposer,
) -> Result<Vec<EpisodePlan>, TrainError> {
    let mut plans = Vec::with_capacity(count);
    for _ in 0..count {
        let episode_index = state.progress.episode_index;
        let reset_seed = seeds.derive_seed(&format!("train/reset/{episode_index}"));
        worker.reset(reset_seed)?;
        let context = curriculum_context(
            state.agent.as_ref(),
            &state.policy,
            &state.buffer,
            &state.progress,
        );
        let goal = proposer.propose(&worker.observation, &context, &mut state.curriculum_rng);
        let initial = &worker.observation.achieved_goal;
        let env_goal_distance = GoalReward::distance(&worker.observation.desired_goal, initial);
        let record = match &goal {
            Some(goal) => GoalRecord {
                proposed: true,
                distance: GoalReward::distance(goal, initial),
                replaced_distance: Some(env_goal_distance),
            },
            None => GoalRecord {
                proposed: false,
                distance: env_goal_distance,
                replaced_distance: None,
            },
        };
        plans.push(EpisodePlan {
            reset_seed,
            goal,
            explore: !mean_action_episodes.acts_by_mean(episode_index),
            exploration: seeds.rng(&format!("train/exploration/{episode_index}")),
            record,
        });
        state.progress.episode_index += 1;
    }
    Ok(plans)
}

/// Adds collected episodes' outcomes to the epoch's statistics and tells the proposer, in
/// episode order.
fn record_outcomes(
    progress: &mut Progress,
    proposer: &mut dyn GoalProposer,
    outcomes: Vec<(EpisodeOutcome, GoalRecord)>,
) {
    for (outcome, record) in outcomes {
        progress
            .train_success
            .add(f64::from(u8::from(outcome.final_success)));
        progress.sim_warnings += outcome.sim_warnings;
        let report = EpisodeReport {
            proposed: record.proposed,
            reached_once: outcome.reached_once,
            final_success: outcome.final_success,
        };
        progress
            .goals
            .record(record.distance, record.replaced_distance, &report);
        proposer.record_outcome(&report);
    }
}

/// Stores the collected episodes and updates the normalisers from HER samples of them.
/// Episodes dropped for instability are empty and skipped; `episodes` is then refilled with
/// empty ones.
fn store(
    state: &mut LoopState,
    episodes: &mut Vec<Episode>,
    config: &ResolvedConfig,
    spec: &EnvSpec,
    reward: &dyn BatchReward,
    normalizer_sample: &mut TransitionSample,
) -> Result<(), TrainError> {
    let count = episodes.len();
    episodes.retain(|episode| !episode.is_empty());
    for episode in episodes.iter() {
        state.buffer.store(episode)?;
        state.progress.env_steps += episode.len() as u64;
    }
    if !episodes.is_empty() {
        update_normalizers(
            &mut state.policy,
            episodes,
            config,
            reward,
            normalizer_sample,
            &mut state.replay_rng,
        )?;
    }
    episodes.resize_with(count, || Episode::for_spec(spec));
    Ok(())
}

/// One cycle's agent updates on HER batches from the whole buffer.
///
/// They run on a thread of rayon's pool, where the agents' two-thread updates (`rayon::join`)
/// run their halves: a join from outside the pool hands its work to a pool thread and parks
/// the caller until it is done, two wake-ups per join and two joins per DDPG update. From
/// inside, the other pool thread steals the second half while still spinning from the last one.
fn update(
    state: &mut LoopState,
    batch: &mut TrainingBatch,
    config: &ResolvedConfig,
    spec: &EnvSpec,
    reward: &dyn BatchReward,
    epoch: usize,
) -> Result<(), TrainError> {
    rayon::scope(|_| update_here(state, batch, config, spec, reward, epoch))
}

fn update_here(
    state: &mut LoopState,
    batch: &mut TrainingBatch,
    config: &ResolvedConfig,
    spec: &EnvSpec,
    reward: &dyn BatchReward,
    epoch: usize,
) -> Result<(), TrainError> {
    let agent_config = &config.config.agent;
    let episodes = config.config.schedule.episodes_per_cycle;
    // The cycle's episodes are the buffer's newest (stored before its updates, in either
    // rollout schedule), which a resumed run reads back too.
    let stored = state.buffer.episode_count();
    let cycle_steps: usize = (stored.saturating_sub(episodes)..stored)
        .map(|index| state.buffer.episode_len(index))
        .sum();
    let updates = agent_config.update_count.updates(
        agent_config.updates_per_cycle,
        cycle_steps,
        episodes * spec.max_episode_steps,
    );
    for _ in 0..updates {
        let training_batch = batch.sample(
            &state.buffer,
            config,
            reward,
            &state.policy,
            &mut state.replay_rng,
        )?;
        // Agents that sample actions in their losses (SAC, TQC) draw from the replay stream,
        // which checkpoints hold; DDPG draws nothing from it.
        let statistics = state
            .agent
            .update(&training_batch, &mut state.replay_rng)
            .map_err(|source| TrainError::Diverged {
                epoch,
                last_saved: state
                    .progress
                    .last_saved_epoch
                    .map_or("none yet".to_string(), |e| e.to_string()),
                source,
            })?;
        state.progress.statistics.add(&statistics);
    }
    Ok(())
}

/// How a run starts and when it stops early.
pub struct RunControl<'a> {
    /// Continue from this checkpoint instead of starting fresh.
    pub resume: Option<TrainState<'static>>,
    /// The resolved config as saved in the run directory; checkpoints are tied to it.
    pub config_toml: &'a str,
    /// Set (by a signal handler) to stop at the next cycle boundary with a checkpoint.
    pub stop: &'a AtomicBool,
    /// The coverage plan evaluated when `coverage.enabled` (the binary builds it from the maze).
    pub coverage: Option<&'a CoveragePlan>,
}

/// Everything the loop changes as it runs besides the proposer: exactly what a checkpoint holds.
struct LoopState {
    agent: Box<dyn Agent>,
    policy: Policy,
    buffer: ReplayBuffer,
    replay_rng: ChaCha8Rng,
    curriculum_rng: ChaCha8Rng,
    progress: Progress,
}

impl LoopState {
    /// A fresh run: initial networks, empty buffer, RNGs derived from the seed.
    fn new(config: &ResolvedConfig, spec: &EnvSpec, seeds: &SeedTree) -> Result<Self, TrainError> {
        let agent = build_agent(config, spec, &mut seeds.rng("init")).map_err(TrainError::Setup)?;
        let policy = Policy::new(agent.actor(), spec.observation_dim, spec.goal_dim)
            .with_input(config.config.agent.policy_input);
        let statistics = StatisticMeans::new(agent.statistic_names());
        Ok(Self {
            agent,
            policy,
            buffer: ReplayBuffer::for_spec(spec, config.config.replay.capacity_transitions)?,
            replay_rng: seeds.rng("replay"),
            curriculum_rng: seeds.rng("curriculum"),
            progress: Progress {
                epoch: 0,
                cycle: 0,
                env_steps: 0,
                episode_index: 0,
                wall_time_s: 0.0,
                epoch_wall_time_s: 0.0,
                epoch_start_steps: 0,
                train_success: Mean::default(),
                statistics,
                sim_warnings: 0,
                test_success: None,
                last_saved_epoch: None,
                goals: Default::default(),
            },
        })
    }

    /// Continues from a checkpoint (the proposer restores its own part).
    fn restore(
        &mut self,
        state: TrainState<'static>,
        proposer: &mut dyn GoalProposer,
    ) -> Result<(), TrainError> {
        let invalid =
            |what: &str, message: String| TrainError::Resume(format!("{what}: {message}"));
        self.agent
            .load_state(&state.agent)
            .map_err(TrainError::Setup)?;
        if !state
            .progress
            .statistics
            .has_names(self.agent.statistic_names())
        {
            return Err(invalid(
                "progress",
                "its statistics are not this agent's".into(),
            ));
        }
        self.policy.sync_actor(self.agent.actor());
        self.policy
            .observation_normalizer
            .restore(state.observation_normalizer)
            .map_err(|e| invalid("observation normaliser", e.to_string()))?;
        self.policy
            .goal_normalizer
            .restore(state.goal_normalizer)
            .map_err(|e| invalid("goal normaliser", e.to_string()))?;
        self.buffer = ReplayBuffer::from_state(state.replay.into_owned())
            .map_err(|e| invalid("replay buffer", e.to_string()))?;
        proposer
            .load_state(state.proposer)
            .map_err(|e| invalid("goal proposer", e))?;
        self.replay_rng = state.replay_rng;
        self.curriculum_rng = state.curriculum_rng;
        self.progress = state.progress;
        Ok(())
    }

    /// The checkpoint of this state and `proposer`'s, for the run `env_id` / `config_toml`.
    fn checkpoint(
        &self,
        env_id: &str,
        config_toml: &str,
        proposer: &dyn GoalProposer,
    ) -> TrainState<'_> {
        TrainState {
            env_id: env_id.to_string(),
            config_toml: config_toml.to_string(),
            progress: self.progress.clone(),
            agent: self.agent.save_state(),
            observation_normalizer: self.policy.observation_normalizer.state().clone(),
            goal_normalizer: self.policy.goal_normalizer.state().clone(),
            replay: Cow::Borrowed(self.buffer.state()),
            replay_rng: self.replay_rng.clone(),
            curriculum_rng: self.curriculum_rng.clone(),
            proposer: proposer.save_state(),
        }
    }
}

/// What a proposer may read: the buffer, the actor, the critic; never anything to write.
fn curriculum_context<'a>(
    agent: &'a dyn Agent,
    policy: &'a Policy,
    buffer: &'a ReplayBuffer,
    progress: &Progress,
) -> CurriculumContext<'a> {
    CurriculumContext {
        buffer,
        policy,
        goal_values: agent.goal_values(policy),
        env_steps: progress.env_steps,
        epoch: progress.epoch,
    }
}

/// Trains on `envs` (one per rollout thread, all the same task), relabelling with `reward`
/// (the envs' own: a native env's `GoalReward`, a Python env's `compute_reward`), and writes the
/// policy, checkpoints and metrics into `run_dir`.
pub fn train(
    config: &ResolvedConfig,
    envs: Vec<Box<dyn GoalEnv>>,
    reward: &dyn BatchReward,
    proposer: &mut dyn GoalProposer,
    sink: &mut dyn MetricSink,
    run_dir: &Path,
    control: RunControl<'_>,
) -> Result<TrainSummary, TrainError> {
    let spec = envs
        .first()
        .ok_or_else(|| TrainError::Envs("no environments".into()))?
        .spec()
        .clone();
    if envs.iter().any(|env| env.spec() != &spec) {
        return Err(TrainError::Envs("rollout envs have different specs".into()));
    }
    let schedule = &config.config.schedule;
    let seeds = SeedTree::new(config.seed);

    let mut state = LoopState::new(config, &spec, &seeds)?;
    if let Some(checkpoint) = control.resume {
        state.restore(checkpoint, proposer)?;
    }
    let mut workers = workers_for(envs, &state.policy);
    let exploration = state.agent.exploration();
    let mut episodes: Vec<Episode> = (0..schedule.episodes_per_cycle)
        .map(|_| Episode::for_spec(&spec))
        .collect();
    let mut batch = TrainingBatch::new();
    let mut normalizer_sample = TransitionSample::default();
    let policy_path: PathBuf = run_dir.join(POLICY_FILE);
    let checkpoint_path: PathBuf = run_dir.join(CHECKPOINT_FILE);
    let mut snapshots = if state.progress.epoch > 0 || state.progress.cycle > 0 {
        GoalSnapshots::resume(run_dir.join(GOALS_FILE), state.progress.epoch)
            .map_err(TrainError::Snapshots)?
    } else {
        GoalSnapshots::new(run_dir.join(GOALS_FILE))
    };
    let snapshot_seed = seeds.derive_seed("snapshot/reset");
    let coverage_plan = control.coverage.filter(|_| config.config.coverage.enabled);
    let coverage_path = run_dir.join(COVERAGE_FILE);
    let mut coverage_log = if state.progress.epoch > 0 || state.progress.cycle > 0 {
        CoverageLog::resume(coverage_path, state.progress.epoch).map_err(TrainError::Coverage)?
    } else {
        CoverageLog::new(coverage_path)
    };
    let overlapped = schedule.rollouts == RolloutSchedule::Overlapped;
    let plan = |worker: &mut Worker, state: &mut LoopState, proposer: &mut dyn GoalProposer| {
        plan_episodes(
            schedule.episodes_per_cycle,
            schedule.mean_action_episodes,
            worker,
            &seeds,
            state,
            proposer,
        )
    };
    let store_new =
        |state: &mut LoopState, episodes: &mut Vec<Episode>, sample: &mut TransitionSample| {
            store(state, episodes, config, &spec, reward, sample)
        };

    // Wall time is the only state that is not restored exactly: it restarts from here.
    let session_start = Instant::now();
    let session_wall_offset = state.progress.wall_time_s;
    let mut epoch_start =
        Instant::now() - std::time::Duration::from_secs_f64(state.progress.epoch_wall_time_s);
    let checkpoint = |state: &mut LoopState,
                      epoch_start: &Instant,
                      proposer: &dyn GoalProposer|
     -> Result<(), TrainError> {
        state.progress.wall_time_s = session_wall_offset + session_start.elapsed().as_secs_f64();
        state.progress.epoch_wall_time_s = epoch_start.elapsed().as_secs_f64();
        state
            .checkpoint(&spec.id, control.config_toml, proposer)
            .save(&checkpoint_path)
            .map_err(TrainError::Checkpoint)
    };

    let mut phase_times = PhaseTimes::default();
    while state.progress.epoch < schedule.epochs {
        let epoch = state.progress.epoch;
        while state.progress.cycle < schedule.cycles_per_epoch {
            if control.stop.load(Ordering::Relaxed) {
                checkpoint(&mut state, &epoch_start, proposer)?;
                return Err(TrainError::Interrupted {
                    epoch,
                    cycle: state.progress.cycle,
                });
            }
            // 1. Collect and 2. store, unless the previous cycle collected these episodes
            // while it updated (the overlapped schedule).
            if !overlapped || state.progress.cycle == 0 {
                let collect_start = Instant::now();
                let plans = plan(&mut workers[0], &mut state, proposer)?;
                let outcomes = collect(
                    &mut workers,
                    &state.policy,
                    &exploration,
                    plans,
                    &mut episodes,
                )?;
                record_outcomes(&mut state.progress, proposer, outcomes);
                phase_times.collect_s += collect_start.elapsed().as_secs_f64();
                store_new(&mut state, &mut episodes, &mut normalizer_sample)?;
            }
            let update_start = Instant::now();
            // 3. Update: the agent on HER batches from the whole buffer. Overlapped: meanwhile
            // another thread collects the next cycle's episodes with the policy as it is now.
            let collect_next = overlapped && state.progress.cycle + 1 < schedule.cycles_per_epoch;
            if collect_next {
                let plans = plan(&mut workers[0], &mut state, proposer)?;
                let rollout_policy = state.policy.clone();
                let (outcomes, updated) = std::thread::scope(|scope| {
                    let (workers, episodes) = (&mut workers, &mut episodes);
                    let (rollout_policy, exploration) = (&rollout_policy, &exploration);
                    let collector = scope.spawn(move || {
                        collect(workers, rollout_policy, exploration, plans, episodes)
                    });
                    let updated = update(&mut state, &mut batch, config, &spec, reward, epoch);
                    (collector.join().expect("rollout thread panicked"), updated)
                });
                updated?;
                record_outcomes(&mut state.progress, proposer, outcomes?);
            } else {
                update(&mut state, &mut batch, config, &spec, reward, epoch)?;
            }
            phase_times.update_s += update_start.elapsed().as_secs_f64();
            // The agent's end-of-cycle step (DDPG's target networks).
            state.agent.end_cycle();
            state.policy.sync_actor(state.agent.actor());
            // 4. The proposer's per-cycle refit (the DDF retrains, MEGA refits its density).
            let context = curriculum_context(
                state.agent.as_ref(),
                &state.policy,
                &state.buffer,
                &state.progress,
            );
            proposer.after_cycle(&context, &mut state.curriculum_rng);
            if collect_next {
                store_new(&mut state, &mut episodes, &mut normalizer_sample)?;
            }
            state.progress.cycle += 1;
            sink.cycle(epoch, state.progress.cycle - 1);
        }

        // 5. Evaluate the deterministic policy on the env's own goals.
        let evaluate_start = Instant::now();
        let evaluation = evaluate_on(
            &mut workers,
            &state.policy,
            schedule.eval_episodes,
            |index| seeds.derive_seed(&format!("eval/reset/{epoch}/{index}")),
            EvaluationActions::Deterministic,
        )?;
        // 5b. Coverage (mazes): the same policy from a fixed start to every goal of the plan.
        let mut coverage_metrics = Vec::new();
        if let Some(plan) = coverage_plan {
            let (mut coverage, mut far_coverage) = (f64::NAN, f64::NAN);
            if config.config.coverage.due(epoch, schedule.epochs) {
                let seed = seeds.derive_seed(&format!("coverage/{epoch}"));
                let result = evaluate_coverage(
                    &state.policy,
                    &mut workers,
                    plan,
                    seed,
                    EvaluationActions::Deterministic,
                )?;
                coverage_log
                    .append((epoch, state.progress.env_steps), plan, &result)
                    .map_err(TrainError::Coverage)?;
                (coverage, far_coverage) = (result.coverage, result.far_coverage);
            }
            coverage_metrics.push(("coverage".to_string(), coverage));
            coverage_metrics.push(("coverage_far".to_string(), far_coverage));
        }
        phase_times.evaluate_s = evaluate_start.elapsed().as_secs_f64();
        state.progress.sim_warnings += evaluation.sim_warnings;
        let test_success = evaluation.success;
        state.progress.test_success = test_success.is_finite().then_some(test_success);

        // 6. Goal snapshot (the paper's Figures 4-5): from one fixed initial state, the goals the
        // proposer would give, beside the env's own goals of as many resets.
        let snapshot_config = &config.config.snapshots;
        if snapshot_config.due(epoch) {
            let count = snapshot_config.goals;
            let worker = &mut workers[0];
            let mut env_goals = Vec::with_capacity(count);
            for index in 0..count {
                worker.reset(seeds.derive_seed(&format!("snapshot/env/{epoch}/{index}")))?;
                env_goals.push(worker.observation.desired_goal.clone());
            }
            worker.reset(snapshot_seed)?;
            let context = curriculum_context(
                state.agent.as_ref(),
                &state.policy,
                &state.buffer,
                &state.progress,
            );
            let proposed = proposer.snapshot(
                &worker.observation,
                &context,
                count,
                &mut seeds.rng(&format!("snapshot/{epoch}")),
            );
            snapshots
                .append(
                    (epoch, state.progress.env_steps),
                    &worker.observation,
                    spec.effector_position.clone(),
                    &env_goals,
                    &proposed,
                )
                .map_err(TrainError::Snapshots)?;
        }

        // 7. Save, log, and checkpoint.
        state.policy.save(&policy_path, &spec.id)?;
        let progress = &mut state.progress;
        progress.last_saved_epoch = Some(epoch);
        let mut extra = coverage_metrics;
        extra.extend(progress.goals.take_metrics());
        extra.extend(proposer.take_epoch_metrics());
        let metrics = EpochMetrics {
            epoch,
            env_steps: progress.env_steps,
            wall_time_s: session_wall_offset + session_start.elapsed().as_secs_f64(),
            train_success: progress.train_success.get(),
            test_success,
            statistics: progress.statistics.get(),
            env_steps_per_s: (progress.env_steps - progress.epoch_start_steps) as f64
                / epoch_start.elapsed().as_secs_f64(),
            sim_warnings: progress.sim_warnings,
            phase_times: std::mem::take(&mut phase_times),
            extra,
        };
        sink.epoch(&metrics).map_err(TrainError::Metrics)?;
        progress.epoch += 1;
        progress.cycle = 0;
        progress.epoch_start_steps = progress.env_steps;
        progress.train_success = Mean::default();
        progress.statistics = StatisticMeans::new(state.agent.statistic_names());
        progress.sim_warnings = 0;
        epoch_start = Instant::now();
        let due = schedule
            .checkpoint_every
            .is_some_and(|every| progress.epoch.is_multiple_of(every.get()));
        if due || progress.epoch == schedule.epochs {
            checkpoint(&mut state, &epoch_start, proposer)?;
        }
    }
    Ok(TrainSummary {
        epochs: schedule.epochs,
        env_steps: state.progress.env_steps,
        final_test_success: state.progress.test_success.unwrap_or(f64::NAN),
        wall_time_s: session_wall_offset + session_start.elapsed().as_secs_f64(),
    })
}
