//! The one evaluation episode runner: the training loop's test episodes (one env per rollout
//! thread, [`crate::train`]) and a saved policy's evaluation (`dynagoal eval`, with or without a
//! video) both run [`evaluate_episodes`]. Per-episode results, and a summary that states its
//! uncertainty (a 95% Wilson score interval on the success rate; the one Wilson implementation,
//! which the report uses too).
//!
//! Episode `i` is reset from `reset_seed(i)`, so an evaluation is reproducible, the first N
//! episodes of a longer one are the same N episodes, and the episodes may be spread over envs
//! in any way without changing a result. The policy acts deterministically unless asked to
//! sample ([`EvaluationActions`]); success is `is_success` at the episode's last step (as
//! baselines' `test/success_rate`). An episode whose simulation goes unstable ends there, failed.

use crate::policy::{Exploration, ExplorationNoise, Policy};
use dynagoal_core::{
    EnvError, GoalEnv, GoalObservation, GoalReward, ResetOptions, SeedTree, SimWarning,
};
use serde::Serialize;

/// How the evaluated policy acts.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum EvaluationActions {
    /// The actor's action (a SAC or TQC actor's mean): baselines' test episodes,
    /// stable-baselines3's `deterministic=True`. The training loop's evaluation and coverage.
    #[default]
    Deterministic,
    /// A fresh sample of a SAC or TQC actor's squashed Gaussian at every step, independent draws
    /// (stable-baselines3's `deterministic=False`): the training episodes' action distribution.
    /// Episode `i` draws from `SeedTree::new(seed).rng("evaluate/actions/{i}")`, so the results
    /// still do not depend on how episodes are spread over envs. A DDPG actor has nothing to
    /// sample and acts deterministically.
    Sampled { seed: u64 },
}

impl EvaluationActions {
    pub fn name(self) -> &'static str {
        match self {
            EvaluationActions::Deterministic => "deterministic",
            EvaluationActions::Sampled { .. } => "sampled",
        }
    }
}

/// The standard normal quantile of 0.975: a two-sided 95% interval.
pub const Z_95: f64 = 1.959_963_984_540_054;

/// The Wilson score interval for `successes` out of `trials` at normal quantile `z`
/// (Wilson 1927): unlike the normal approximation it stays inside [0, 1] and is not empty at 0
/// or `trials` successes. `(0, 1)` for no trials.
pub fn wilson_interval(successes: usize, trials: usize, z: f64) -> (f64, f64) {
    if trials == 0 {
        return (0.0, 1.0);
    }
    let n = trials as f64;
    let p = successes as f64 / n;
    let z2 = z * z;
    let centre = (p + z2 / (2.0 * n)) / (1.0 + z2 / n);
    let half_width = z / (1.0 + z2 / n) * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt();
    (
        (centre - half_width).max(0.0),
        (centre + half_width).min(1.0),
    )
}

/// One evaluation episode's outcome.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct EpisodeResult {
    pub success: bool,
    /// Undiscounted sum of rewards.
    pub episode_return: f64,
    /// Distance between the achieved and desired goal after the reset: beside the final one, it
    /// says whether a failing policy moved towards its goals at all.
    pub initial_goal_distance: f64,
    /// Distance between the achieved and desired goal after the last step.
    pub final_goal_distance: f64,
    /// Whether the env ended the episode (`terminated`) away from the goal, e.g. an Ant that
    /// flipped under `terminate_when_flipped`.
    pub terminated_without_success: bool,
    pub steps: usize,
    /// MuJoCo warnings seen in the episode.
    pub sim_warnings: u64,
}

/// Where an evaluation is, for an observer (a video recorder): after a reset (`step` 0,
/// `outcome` `None`) or after each step.
#[derive(Clone, Copy, Debug)]
pub struct EvaluationMoment {
    pub episode: usize,
    pub step: usize,
    pub outcome: Option<dynagoal_core::StepOutcome>,
}

/// The reset seeds of a saved policy's evaluation from one evaluation seed: episode `i` gets
/// `evaluate/reset/{i}`.
pub fn reset_seeds(seed: u64) -> impl Fn(usize) -> u64 + Sync {
    let seeds = SeedTree::new(seed);
    move |episode| seeds.derive_seed(&format!("evaluate/reset/{episode}"))
}

/// Runs the evaluation episodes `episodes` (indices; episode `i` reset with `reset_seed(i)`) on
/// `env`, calling `observe` with the env after each reset and each step. The results are in the
/// order of `episodes`.
pub fn evaluate_episodes<E: GoalEnv + ?Sized>(
    policy: &Policy,
    env: &mut E,
    episodes: impl IntoIterator<Item = usize>,
    reset_seed: impl Fn(usize) -> u64,
    actions: EvaluationActions,
    observe: impl FnMut(&mut E, EvaluationMoment),
) -> Result<Vec<EpisodeResult>, EnvError> {
    let reset = |episode| ResetOptions::seeded(reset_seed(episode));
    evaluate_episodes_reset_by(policy, env, episodes, reset, actions, observe)
}

/// [`evaluate_episodes`] with each episode's whole reset given (`reset(i)`): a coverage
/// evaluation sets the start and the goal as well as the seed.
pub fn evaluate_episodes_reset_by<E: GoalEnv + ?Sized>(
    policy: &Policy,
    env: &mut E,
    episodes: impl IntoIterator<Item = usize>,
    reset: impl Fn(usize) -> ResetOptions,
    actions: EvaluationActions,
    mut observe: impl FnMut(&mut E, EvaluationMoment),
) -> Result<Vec<EpisodeResult>, EnvError> {
    let mut observation = GoalObservation::for_spec(env.spec());
    let mut scratch = policy.scratch();
    let mut action = vec![0.0; env.spec().action_dim];
    let sampling = Exploration::SamplePolicy {
        noise_correlation: 0.0,
    };
    let mut noise = ExplorationNoise::default();
    let episodes = episodes.into_iter();
    let mut results = Vec::with_capacity(episodes.size_hint().0);
    for episode in episodes {
        env.reset(&reset(episode), &mut observation)?;
        let mut action_rng = match actions {
            EvaluationActions::Deterministic => None,
            EvaluationActions::Sampled { seed } => {
                Some(SeedTree::new(seed).rng(&format!("evaluate/actions/{episode}")))
            }
        };
        let initial_goal_distance =
            GoalReward::distance(&observation.achieved_goal, &observation.desired_goal);
        observe(
            env,
            EvaluationMoment {
                episode,
                step: 0,
                outcome: None,
            },
        );
        let mut episode_return = 0.0;
        let mut sim_warnings = 0;
        let mut step = 0;
        loop {
            match &mut action_rng {
                None => policy.act(&observation, &mut scratch, &mut action),
                Some(rng) => policy.explore(
                    &observation,
                    &sampling,
                    &mut scratch,
                    (rng, &mut noise),
                    &mut action,
                ),
            }
            let outcome = env.step(&action, &mut observation)?;
            step += 1;
            episode_return += outcome.reward;
            sim_warnings += u64::from(outcome.warning.is_some());
            observe(
                env,
                EvaluationMoment {
                    episode,
                    step,
                    outcome: Some(outcome),
                },
            );
            // The simulator reset itself: the episode ends here, failed.
            let unstable = outcome.warning == Some(SimWarning::Unstable);
            if unstable || outcome.terminated || outcome.truncated {
                results.push(EpisodeResult {
                    success: outcome.is_success && !unstable,
                    episode_return,
                    initial_goal_distance,
                    final_goal_distance: GoalReward::distance(
                        &observation.achieved_goal,
                        &observation.desired_goal,
                    ),
                    terminated_without_success: outcome.terminated && !outcome.is_success,
                    steps: step,
                    sim_warnings,
                });
                break;
            }
        }
    }
    Ok(results)
}

/// What `dynagoal eval` reports.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct EvaluationSummary {
    pub episodes: usize,
    pub successes: usize,
    pub success_rate: f64,
    /// 95% Wilson interval of the success rate.
    pub success_interval_95: [f64; 2],
    pub mean_return: f64,
    pub mean_initial_goal_distance: f64,
    pub mean_final_goal_distance: f64,
    /// Episodes the env ended away from the goal (an Ant that flipped, with
    /// `terminate_when_flipped`).
    pub terminated_without_success: usize,
}

impl EvaluationSummary {
    pub fn from_episodes(results: &[EpisodeResult]) -> Self {
        let episodes = results.len();
        let successes = results.iter().filter(|result| result.success).count();
        let mean = |value: fn(&EpisodeResult) -> f64| {
            results.iter().map(value).sum::<f64>() / episodes.max(1) as f64
        };
        let (low, high) = wilson_interval(successes, episodes, Z_95);
        Self {
            episodes,
            successes,
            success_rate: successes as f64 / episodes.max(1) as f64,
            success_interval_95: [low, high],
            mean_return: mean(|result| result.episode_return),
            mean_initial_goal_distance: mean(|result| result.initial_goal_distance),
            mean_final_goal_distance: mean(|result| result.final_goal_distance),
            terminated_without_success: results
                .iter()
                .filter(|result| result.terminated_without_success)
                .count(),
        }
    }
}

/// The result of an evaluation.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Evaluation {
    /// Share of episodes that ended in success (`is_success` at the last step).
    pub success: f64,
    /// MuJoCo warnings seen.
    pub sim_warnings: u64,
    /// Every episode's result, in episode order.
    pub episodes: Vec<EpisodeResult>,
}

/// Episodes `0..episodes` of `policy` acting by `actions`, episode `i` reset with `reset(i)` and
/// run by env `i % envs` (all in parallel), results in episode order. Each episode's reset says
/// everything it depends on and the runner keeps no state between episodes, so the results do
/// not depend on the number of envs. The loop's evaluation and coverage both run through it.
pub fn evaluate_spread<W: AsMut<dyn GoalEnv> + Send>(
    workers: &mut [W],
    policy: &Policy,
    episodes: usize,
    reset: impl Fn(usize) -> ResetOptions + Sync,
    actions: EvaluationActions,
) -> Result<Vec<EpisodeResult>, EnvError> {
    let lanes = workers.len().min(episodes);
    let run = |lane: usize, worker: &mut W| {
        let indices = (lane..episodes).step_by(lanes);
        evaluate_episodes_reset_by(policy, worker.as_mut(), indices, &reset, actions, |_, _| {})
    };
    let per_lane: Vec<Vec<EpisodeResult>> = match lanes {
        0 => Vec::new(),
        1 => vec![run(0, &mut workers[0])?],
        _ => std::thread::scope(|scope| {
            let handles: Vec<_> = workers[..lanes]
                .iter_mut()
                .enumerate()
                .map(|(lane, worker)| {
                    let run = &run;
                    scope.spawn(move || run(lane, worker))
                })
                .collect();
            handles
                .into_iter()
                .map(|handle| handle.join().expect("evaluation thread panicked"))
                .collect::<Result<_, _>>()
        })?,
    };
    Ok((0..episodes)
        .map(|index| per_lane[index % lanes][index / lanes])
        .collect())
}

/// The one evaluation: `episodes` episodes of `policy` acting by `actions` on the env's own goals,
/// episode `i` reset with `reset_seed(i)` and run by env `i % envs` (all in parallel).
/// Episodes are reset by seed and the runner keeps no state between them, so the results do not
/// depend on the number of workers.
pub fn evaluate_on<W: AsMut<dyn GoalEnv> + Send>(
    workers: &mut [W],
    policy: &Policy,
    episodes: usize,
    reset_seed: impl Fn(usize) -> u64 + Sync,
    actions: EvaluationActions,
) -> Result<Evaluation, EnvError> {
    let reset = |episode| ResetOptions::seeded(reset_seed(episode));
    let results = evaluate_spread(workers, policy, episodes, reset, actions)?;
    let successes = results.iter().filter(|result| result.success).count();
    Ok(Evaluation {
        // NaN for no episodes, as the loop's other undefined means.
        success: if results.is_empty() {
            f64::NAN
        } else {
            successes as f64 / results.len() as f64
        },
        sim_warnings: results.iter().map(|result| result.sim_warnings).sum(),
        episodes: results,
    })
}

/// A saved policy on the env's own goals: the loop's evaluation over `episodes` episodes (one
/// per env at a time), reset seeds derived from `seed` ([`reset_seeds`]).
pub fn evaluate(
    policy: &Policy,
    mut envs: Vec<Box<dyn GoalEnv>>,
    episodes: usize,
    seed: u64,
    actions: EvaluationActions,
) -> Result<Evaluation, EvaluationError> {
    if envs.is_empty() {
        return Err(EvaluationError::NoEnvironments);
    }
    Ok(evaluate_on(
        &mut envs,
        policy,
        episodes,
        reset_seeds(seed),
        actions,
    )?)
}

#[derive(Debug, thiserror::Error)]
pub enum EvaluationError {
    #[error("environment: {0}")]
    Env(#[from] EnvError),
    #[error("the envs do not match: no environments")]
    NoEnvironments,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn assert_close(actual: (f64, f64), expected: (f64, f64)) {
        assert!(
            (actual.0 - expected.0).abs() < 5e-5 && (actual.1 - expected.1).abs() < 5e-5,
            "{actual:?} vs {expected:?}"
        );
    }

    #[test]
    fn wilson_intervals_match_published_values() {
        // Newcombe (1998), "Two-sided confidence intervals for the single proportion",
        // Statistics in Medicine 17, Table I, method 3 (score interval without correction).
        assert_close(wilson_interval(81, 263, Z_95), (0.2553, 0.3662));
        assert_close(wilson_interval(15, 148, Z_95), (0.0624, 0.1605));
        assert_close(wilson_interval(0, 20, Z_95), (0.0, 0.1611));
        assert_close(wilson_interval(1, 29, Z_95), (0.0061, 0.1718));
        // Symmetry: k of n and n - k of n mirror each other.
        let (low, high) = wilson_interval(3, 10, Z_95);
        assert_close(wilson_interval(7, 10, Z_95), (1.0 - high, 1.0 - low));
        assert_eq!(wilson_interval(0, 0, Z_95), (0.0, 1.0));
    }

    #[test]
    fn wilson_intervals_narrow_with_more_trials_and_hold_the_rate() {
        let (low_10, high_10) = wilson_interval(9, 10, Z_95);
        let (low_1000, high_1000) = wilson_interval(900, 1000, Z_95);
        assert!(low_10 < low_1000 && high_1000 < high_10);
        assert!(low_1000 < 0.9 && 0.9 < high_1000);
    }

    #[test]
    fn a_summary_averages_the_episodes() {
        let episode = |success, episode_return, final_goal_distance| EpisodeResult {
            success,
            episode_return,
            initial_goal_distance: 0.1,
            final_goal_distance,
            terminated_without_success: !success && episode_return < -40.0,
            steps: 50,
            sim_warnings: 0,
        };
        let summary = EvaluationSummary::from_episodes(&[
            episode(true, -10.0, 0.01),
            episode(false, -50.0, 0.2),
            episode(true, -20.0, 0.03),
            episode(true, -4.0, 0.02),
        ]);
        assert_eq!((summary.episodes, summary.successes), (4, 3));
        assert_eq!(summary.success_rate, 0.75);
        assert_eq!(summary.mean_return, -21.0);
        assert!((summary.mean_final_goal_distance - 0.065).abs() < 1e-12);
        assert!((summary.mean_initial_goal_distance - 0.1).abs() < 1e-12);
        assert_eq!(summary.terminated_without_success, 1);
        let (low, high) = wilson_interval(3, 4, Z_95);
        assert_eq!(summary.success_interval_95, [low, high]);
    }
}
