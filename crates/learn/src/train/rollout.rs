//! The rollout engine: rollout threads (one env each), the episodes they run with the policy
//! (exploring and recorded for training, or deterministic), in waves of one episode per
//! thread, gathered in episode order.

use super::TrainError;
use crate::policy::{Exploration, ExplorationNoise, Policy, PolicyScratch};
use crate::replay::Episode;
use dynagoal_core::{EnvError, GoalEnv, GoalObservation, ResetOptions, SimWarning};
use rand_chacha::ChaCha8Rng;

/// An environment with the buffers one rollout thread needs.
pub(super) struct Worker {
    pub(super) env: Box<dyn GoalEnv>,
    pub(super) observation: GoalObservation,
    pub(super) scratch: PolicyScratch,
    pub(super) action: Vec<f32>,
    pub(super) noise: ExplorationNoise,
}

impl Worker {
    /// Starts an episode from a derived seed (every episode's seed, so no env state carries over).
    pub(super) fn reset(&mut self, seed: u64) -> Result<(), EnvError> {
        self.env
            .reset(&ResetOptions::seeded(seed), &mut self.observation)
    }
}

/// How one episode ended.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct EpisodeOutcome {
    pub(super) final_success: bool,
    /// `is_success` at some step: the goal was reached at least once.
    pub(super) reached_once: bool,
    pub(super) sim_warnings: u64,
    /// The simulator went unstable (and reset itself): the episode was cut short and its
    /// recording dropped, since its last transition is a teleport.
    pub(super) unstable: bool,
}

/// Runs `worker`'s current episode (already reset) to its end, recording it into `episode` if
/// given. With `exploration` the actions are perturbed; without, they are the policy's mean.
pub(super) fn run_episode(
    worker: &mut Worker,
    policy: &Policy,
    mut exploration: Option<(&Exploration, &mut ChaCha8Rng)>,
    mut episode: Option<&mut Episode>,
) -> Result<EpisodeOutcome, TrainError> {
    let mut outcome = EpisodeOutcome::default();
    if let Some(episode) = episode.as_deref_mut() {
        episode.begin_from(&worker.observation)?;
    }
    worker.noise.start_episode();
    loop {
        match exploration.as_mut() {
            Some((exploration, rng)) => policy.explore(
                &worker.observation,
                exploration,
                &mut worker.scratch,
                (rng, &mut worker.noise),
                &mut worker.action,
            ),
            None => policy.act(&worker.observation, &mut worker.scratch, &mut worker.action),
        }
        let step = worker.env.step(&worker.action, &mut worker.observation)?;
        outcome.sim_warnings += u64::from(step.warning.is_some());
        if step.warning == Some(SimWarning::Unstable) {
            outcome.unstable = true;
            if let Some(episode) = episode {
                episode.clear();
            }
            return Ok(outcome);
        }
        outcome.reached_once |= step.is_success;
        if let Some(episode) = episode.as_deref_mut() {
            episode.push_step_from(&worker.action, &worker.observation, step.terminated)?;
        }
        if step.terminated || step.truncated {
            outcome.final_success = step.is_success;
            return Ok(outcome);
        }
    }
}

/// Runs one episode per `(worker, job)` pair, in parallel when there is more than one.
pub(super) fn run_wave<J: Send>(
    workers: &mut [Worker],
    jobs: Vec<J>,
    run: impl Fn(&mut Worker, J) -> Result<EpisodeOutcome, TrainError> + Sync,
) -> Result<Vec<EpisodeOutcome>, TrainError> {
    if jobs.len() == 1 {
        let job = jobs.into_iter().next().expect("one job");
        return Ok(vec![run(&mut workers[0], job)?]);
    }
    std::thread::scope(|scope| {
        let handles: Vec<_> = workers
            .iter_mut()
            .zip(jobs)
            .map(|(worker, job)| {
                let run = &run;
                scope.spawn(move || run(worker, job))
            })
            .collect();
        handles
            .into_iter()
            .map(|handle| handle.join().expect("rollout thread panicked"))
            .collect()
    })
}

/// One training episode, planned in episode order before it runs: where it starts, the goal the
/// proposer gave it, whether it explores, its exploration stream, and the goal distances the
/// diagnostics record.
pub(super) struct EpisodePlan {
    pub(super) reset_seed: u64,
    pub(super) goal: Option<Vec<f64>>,
    /// False for the episodes that act by the mean action (`schedule.mean_action_episodes`).
    pub(super) explore: bool,
    pub(super) exploration: ChaCha8Rng,
    pub(super) record: GoalRecord,
}

/// What the goal diagnostics record of an episode's goal.
#[derive(Clone, Copy, Debug)]
pub(super) struct GoalRecord {
    pub(super) proposed: bool,
    /// From the initial achieved goal.
    pub(super) distance: f64,
    /// The distance of the env goal a proposal replaced.
    pub(super) replaced_distance: Option<f64>,
}

/// Runs the planned episodes with the exploring `policy`, in waves of one episode per worker,
/// recording episode `i` into `episodes[i]`. Returns each outcome with its plan's record, in
/// episode order.
pub(super) fn collect(
    workers: &mut [Worker],
    policy: &Policy,
    exploration: &Exploration,
    plans: Vec<EpisodePlan>,
    episodes: &mut [Episode],
) -> Result<Vec<(EpisodeOutcome, GoalRecord)>, TrainError> {
    let mut outcomes = Vec::with_capacity(plans.len());
    let mut plans = plans.into_iter();
    for wave in episodes.chunks_mut(workers.len()) {
        let jobs: Vec<_> = wave.iter_mut().zip(plans.by_ref()).collect();
        let records: Vec<_> = jobs.iter().map(|(_, plan)| plan.record).collect();
        let wave_outcomes = run_wave(workers, jobs, |worker, (episode, mut plan)| {
            worker.reset(plan.reset_seed)?;
            if let Some(goal) = &plan.goal {
                worker.env.set_goal(goal, &mut worker.observation)?;
            }
            let exploration = plan.explore.then_some((exploration, &mut plan.exploration));
            run_episode(worker, policy, exploration, Some(episode))
        })?;
        outcomes.extend(wave_outcomes.into_iter().zip(records));
    }
    Ok(outcomes)
}

pub(super) fn workers_for(envs: Vec<Box<dyn GoalEnv>>, policy: &Policy) -> Vec<Worker> {
    envs.into_iter()
        .map(|env| Worker {
            observation: GoalObservation::for_spec(env.spec()),
            action: vec![0.0; env.spec().action_dim],
            scratch: policy.scratch(),
            noise: ExplorationNoise::default(),
            env,
        })
        .collect()
}

impl AsMut<dyn GoalEnv> for Worker {
    fn as_mut(&mut self) -> &mut (dyn GoalEnv + 'static) {
        self.env.as_mut()
    }
}
