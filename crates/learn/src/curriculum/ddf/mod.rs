//! The paper's method: a dynamical distance function (DDF) trained on recent replay episodes,
//! and a goal generator that proposes, from each episode's first state, a replay state the DDF
//! predicts to be in the furthest distance bin — "difficult but achievable" (Prakash et al.
//! 2021, section 3.2, appendix A.1).
//!
//! Choices the paper leaves open are [`DdfConfig`] fields with the paper's behaviour (as we read
//! it) as the default; docs/implementation-notes.md lists each.

mod bins;
mod mixing;
mod model;
mod pairs;
mod selection;

pub use bins::{BinsError, DistanceBins};
pub use mixing::EnvGoalMix;
pub use model::{DistanceClassifier, StateNormalizer, softmax_cross_entropy};
pub use pairs::{PairDistance, PairSampling};
pub use selection::{Competence, CompetenceState, Frontier, SoftScore, select_by_quantile};

use mixing::{EnvGoalMixing, MixingSaved};

use crate::curriculum::{CurriculumContext, EpisodeReport, GoalProposer};
use crate::nn::{Kernel, NnError};
use crate::normalizer::{Normalizer, NormalizerState};
use crate::replay::{EpisodeSource, StateSample};
use crate::state::ComponentState;
use dynagoal_core::GoalObservation;
use rand::Rng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;
use std::time::Instant;

/// Which candidates the generator takes its goal from (one of them, uniformly).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum TargetBin {
    /// Those whose most likely bin is the furthest bin present among the candidates (the paper).
    Furthest,
    /// Those whose most likely bin is in `low..=high` (0-based); env goal when none is.
    Band { low: usize, high: usize },
    /// Those ranked, by `score` of their predicted distribution, in the band `quantile ± width / 2`
    /// of all candidates (e.g. quantile 0.9, width 0.2: the 80th to 100th percentile).
    Quantile {
        score: SoftScore,
        quantile: f64,
        width: f64,
    },
}

/// Where candidate goal states come from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CandidateSource {
    /// A random batch of the whole replay buffer (the paper: "a random batch of states from the
    /// replay buffer").
    Buffer,
    /// Only the episodes the DDF was trained on (the most recent `recent_steps`).
    Recent,
}

/// What the DDF takes as a state s.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DdfState {
    /// The observation with its achieved goal appended: the whole state for any goal env,
    /// including those whose observation leaves the achieved goal out (AntMaze's torso x-y).
    ObservationAndAchievedGoal,
    /// The observation alone; enough where it already holds the achieved goal (Fetch: the
    /// gripper and object positions are observation values).
    Observation,
}

/// How each retrain starts.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DdfInit {
    /// Fresh weights each time (our reading of "re-trained at fixed intervals").
    Scratch,
    /// Continue from the previous DDF's weights and optimiser state.
    WarmStart,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DdfConfig {
    /// Number of log-spaced distance bins K.
    pub bins: usize,
    pub state: DdfState,
    pub hidden: Vec<usize>,
    pub learning_rate: f32,
    /// Pairs per gradient step.
    pub batch_size: usize,
    /// Gradient steps per retrain.
    pub train_steps: usize,
    /// The DDF trains on episodes among the most recent this many env steps (paper: 1e5).
    pub recent_steps: usize,
    /// Env steps between retrains (paper: 5e4 to 1e5 depending on the env).
    pub retrain_every: usize,
    pub init: DdfInit,
    /// Split each training batch over two threads (faster; same gradient up to rounding).
    pub parallel_training: bool,
    /// Fraction of the recent episodes held out for validation.
    pub validation_fraction: f64,
    /// Pairs the validation accuracy and confusion matrix are computed on.
    pub validation_pairs: usize,
    /// Candidate states scored per proposal (B).
    pub candidates: usize,
    pub candidate_source: CandidateSource,
    /// Only candidates from episodes whose first achieved goal lies within this distance of the
    /// new episode's (the DDF is trained on pairs from one episode; across different starts its
    /// "distance from s0" is an extrapolation); all candidates when absent (the paper).
    pub candidate_start_radius: Option<f64>,
    /// How training pairs are drawn.
    pub pairs: PairSampling,
    pub target: TargetBin,
    /// Move the target out (in) while the success rate on proposed goals is high (low); a fixed
    /// target when absent (the paper). Needs a band or quantile target.
    pub competence: Option<Competence>,
    /// Move a quantile target continuously towards the distance where the agent reaches
    /// `target_success` of its proposed goals (the frontier variant); exclusive with
    /// `competence`.
    pub frontier: Option<Frontier>,
    /// Keep the env's own goal with OMEGA's probability alpha (mrl); never when absent (the
    /// paper).
    pub env_goal_mix: Option<EnvGoalMix>,
    /// Env steps before the first retrain (then one every `retrain_every`), so that an early
    /// phase exists; `retrain_every` when absent (the paper).
    pub first_retrain_at: Option<usize>,
}

impl Default for DdfConfig {
    fn default() -> Self {
        Self {
            bins: 5,
            state: DdfState::ObservationAndAchievedGoal,
            hidden: vec![256, 256],
            learning_rate: 1e-3,
            batch_size: 1024,
            train_steps: 500,
            recent_steps: 100_000,
            retrain_every: 50_000,
            init: DdfInit::Scratch,
            parallel_training: true,
            validation_fraction: 0.1,
            validation_pairs: 4096,
            candidates: 1024,
            candidate_source: CandidateSource::Buffer,
            candidate_start_radius: None,
            pairs: PairSampling::default(),
            target: TargetBin::Furthest,
            competence: None,
            frontier: None,
            env_goal_mix: None,
            first_retrain_at: None,
        }
    }
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum DdfConfigError {
    #[error(transparent)]
    Bins(#[from] BinsError),
    #[error("ddf.{field} = {value}: {reason}")]
    Invalid {
        field: &'static str,
        value: String,
        reason: &'static str,
    },
}

impl DdfConfig {
    /// Checks every value; `max_episode_steps` bounds the bin count.
    pub fn validate(&self, max_episode_steps: usize) -> Result<DistanceBins, DdfConfigError> {
        let check = |ok: bool, field, value: &dyn ToString, reason| {
            if ok {
                Ok(())
            } else {
                Err(DdfConfigError::Invalid {
                    field,
                    value: value.to_string(),
                    reason,
                })
            }
        };
        let bins = DistanceBins::new(max_episode_steps, self.bins)?;
        check(
            !self.hidden.is_empty() && !self.hidden.contains(&0),
            "hidden",
            &format!("{:?}", self.hidden),
            "needs at least one non-zero width",
        )?;
        check(
            self.learning_rate.is_finite() && self.learning_rate > 0.0,
            "learning_rate",
            &self.learning_rate,
            "must be > 0",
        )?;
        check(
            self.batch_size > 0,
            "batch_size",
            &self.batch_size,
            "must be at least 1",
        )?;
        check(
            self.train_steps > 0,
            "train_steps",
            &self.train_steps,
            "must be at least 1",
        )?;
        check(
            self.recent_steps >= max_episode_steps,
            "recent_steps",
            &self.recent_steps,
            "must cover at least one episode",
        )?;
        check(
            self.retrain_every > 0,
            "retrain_every",
            &self.retrain_every,
            "must be at least 1",
        )?;
        check(
            self.validation_fraction > 0.0 && self.validation_fraction <= 0.5,
            "validation_fraction",
            &self.validation_fraction,
            "must be in (0, 0.5]",
        )?;
        check(
            self.validation_pairs > 0,
            "validation_pairs",
            &self.validation_pairs,
            "must be at least 1",
        )?;
        check(
            self.candidates > 0,
            "candidates",
            &self.candidates,
            "must be at least 1",
        )?;
        match self.target {
            TargetBin::Furthest => {}
            TargetBin::Band { low, high } => check(
                low <= high && high < self.bins,
                "target.band",
                &format!("{low}..={high}"),
                "needs low <= high < bins",
            )?,
            TargetBin::Quantile {
                quantile, width, ..
            } => {
                check(
                    (0.0..=1.0).contains(&quantile),
                    "target.quantile.quantile",
                    &quantile,
                    "must be in [0, 1]",
                )?;
                check(
                    (0.0..=1.0).contains(&width),
                    "target.quantile.width",
                    &width,
                    "must be in [0, 1]",
                )?;
            }
        }
        check(
            (0.0..=1.0).contains(&self.pairs.anchored_share),
            "pairs.anchored_share",
            &self.pairs.anchored_share,
            "must be in [0, 1]",
        )?;
        if let Some(radius) = self.candidate_start_radius {
            check(
                radius.is_finite() && radius > 0.0,
                "candidate_start_radius",
                &radius,
                "must be > 0 (leave it out to keep every candidate)",
            )?;
        }
        if let Some(first) = self.first_retrain_at {
            check(first > 0, "first_retrain_at", &first, "must be at least 1")?;
        }
        if let Some(rule) = &self.competence {
            check(
                self.target != TargetBin::Furthest,
                "competence",
                &"set",
                "needs a target that can move: target = { band = ... } or { quantile = ... }",
            )?;
            check(
                0.0 <= rule.low && rule.low < rule.high && rule.high <= 1.0,
                "competence.low",
                &format!("{}..{}", rule.low, rule.high),
                "needs 0 <= low < high <= 1",
            )?;
            check(
                rule.window > 0,
                "competence.window",
                &rule.window,
                "must be at least 1",
            )?;
            check(
                rule.step.is_finite() && rule.step > 0.0,
                "competence.step",
                &rule.step,
                "must be > 0",
            )?;
        }
        if let Some(rule) = &self.frontier {
            check(
                matches!(self.target, TargetBin::Quantile { .. }),
                "frontier",
                &"set",
                "needs a quantile target: target = { quantile = { ... } }",
            )?;
            check(
                self.competence.is_none(),
                "frontier",
                &"set",
                "moves the target itself; leave competence out",
            )?;
            check(
                rule.target_success > 0.0 && rule.target_success < 1.0,
                "frontier.target_success",
                &rule.target_success,
                "must be in (0, 1)",
            )?;
            check(
                rule.rate.is_finite() && rule.rate > 0.0,
                "frontier.rate",
                &rule.rate,
                "must be > 0",
            )?;
        }
        if let Some((field, value, reason)) = self
            .env_goal_mix
            .as_ref()
            .and_then(EnvGoalMix::invalid_field)
        {
            return Err(DdfConfigError::Invalid {
                field,
                value,
                reason,
            });
        }
        Ok(bins)
    }
}

/// Counters behind the `ddf_*` columns of one epoch.
#[derive(Default, Serialize, Deserialize)]
struct EpochStats {
    episodes: u64,
    proposals: u64,
    proposed_successes: u64,
    chosen_bins: Vec<u64>,
    goal_distance_sum: f64,
    train_time_s: f64,
    propose_time_s: f64,
    /// Episodes that kept the env's goal by the mixing's draw (absent in older checkpoints).
    #[serde(default)]
    kept_env_goal: u64,
}

/// The result of the last retrain (`None` before the first, or when undefined).
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
struct RetrainReport {
    retrains: u64,
    validation_accuracy: Option<f64>,
    train_loss: Option<f64>,
}

/// The checkpointed part of [`DdfGoals`] besides the classifier's tensors.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct SavedState {
    next_retrain_at: u64,
    report: RetrainReport,
    stats: EpochStats,
    /// Adam step and observation normaliser of the classifier, when one has been trained.
    classifier: Option<(u64, NormalizerState)>,
    /// The classifier's achieved-goal normaliser, when its states have achieved goals.
    #[serde(default)]
    classifier_achieved_goal: Option<NormalizerState>,
    /// Where the competence rule has moved the target (absent in older checkpoints: unmoved).
    #[serde(default)]
    competence: CompetenceState,
    /// The env-goal mixing's scalars, when it is configured.
    #[serde(default)]
    env_goal_mix: Option<MixingSaved>,
}

const CLASSIFIER_PARAMETERS: &str = "classifier.parameters";
/// Its moments are `classifier.adam.first_moment` and `classifier.adam.second_moment`.
const CLASSIFIER_ADAM: &str = "classifier.adam";
/// The env goals the mixing remembers, row-major.
const ENV_GOALS: &str = "ddf.env_goals";

/// The DDF goal generator behind `--goals ddf`.
pub struct DdfGoals {
    config: DdfConfig,
    bins: DistanceBins,
    observation_dim: usize,
    goal_dim: usize,
    classifier: Option<DistanceClassifier>,
    /// What the classifier's matrix products run on.
    kernel: Kernel,
    next_retrain_at: u64,
    run_dir: PathBuf,
    candidates: StateSample,
    /// The candidates as DDF states.
    candidate_states: Vec<f32>,
    firsts: Vec<f32>,
    predicted: Vec<usize>,
    /// Predicted distributions and soft scores of the candidates (quantile targets).
    probabilities: Vec<f32>,
    scores: Vec<f32>,
    /// The candidates that pass the start-radius filter, as indices into `candidates`.
    eligible: Vec<usize>,
    chosen: Vec<usize>,
    competence: CompetenceState,
    mixing: Option<EnvGoalMixing>,
    pair_firsts: Vec<f32>,
    pair_seconds: Vec<f32>,
    labels: Vec<usize>,
    stats: EpochStats,
    report: RetrainReport,
}

impl DdfGoals {
    /// `run_dir` receives one confusion-matrix table per retrain.
    pub fn new(
        config: DdfConfig,
        bins: DistanceBins,
        observation_dim: usize,
        goal_dim: usize,
        run_dir: PathBuf,
    ) -> Self {
        let stats = EpochStats {
            chosen_bins: vec![0; bins.count()],
            ..Default::default()
        };
        Self {
            next_retrain_at: config.first_retrain_at.unwrap_or(config.retrain_every) as u64,
            mixing: config.env_goal_mix.as_ref().map(EnvGoalMixing::new),
            config,
            bins,
            observation_dim,
            goal_dim,
            classifier: None,
            kernel: Kernel::F32,
            run_dir,
            candidates: StateSample::default(),
            candidate_states: Vec::new(),
            firsts: Vec::new(),
            predicted: Vec::new(),
            probabilities: Vec::new(),
            scores: Vec::new(),
            eligible: Vec::new(),
            chosen: Vec::new(),
            competence: CompetenceState::default(),
            pair_firsts: Vec::new(),
            pair_seconds: Vec::new(),
            labels: Vec::new(),
            stats,
            report: RetrainReport::default(),
        }
    }

    /// Runs the classifier on `kernel` (f32 unless set); fails where that kernel cannot run.
    pub fn with_kernel(mut self, kernel: Kernel) -> Result<Self, NnError> {
        kernel.check_runs_here()?;
        self.kernel = kernel;
        if let Some(classifier) = self.classifier.as_mut() {
            classifier.set_kernel(kernel)?;
        }
        Ok(self)
    }

    pub fn bins(&self) -> &DistanceBins {
        &self.bins
    }

    fn with_achieved_goal(&self) -> bool {
        self.config.state == DdfState::ObservationAndAchievedGoal
    }

    /// Appends the DDF state of `observation` (with `achieved_goal`) to `out`.
    fn push_state(&self, observation: &[f32], achieved_goal: &[f32], out: &mut Vec<f32>) {
        out.extend_from_slice(&observation[..self.observation_dim]);
        if self.with_achieved_goal() {
            out.extend_from_slice(&achieved_goal[..self.goal_dim]);
        }
    }

    /// A fresh classifier's normalisers: copies of the agent's current ones.
    fn state_normalizer(&self, policy: &crate::policy::Policy) -> StateNormalizer {
        StateNormalizer {
            observation: policy.observation_normalizer.clone(),
            achieved_goal: self
                .with_achieved_goal()
                .then(|| policy.goal_normalizer.clone()),
        }
    }

    /// Samples `count` pairs `(s_i, s_j)`, `i < j`, of uniformly chosen episodes among `episodes`
    /// as `ddf.pairs` says, labelled `bin(j - i)`.
    fn sample_pairs(
        &mut self,
        source: &impl EpisodeSource,
        episodes: &[usize],
        count: usize,
        rng: &mut ChaCha8Rng,
    ) {
        let (mut firsts, mut seconds) = (
            std::mem::take(&mut self.pair_firsts),
            std::mem::take(&mut self.pair_seconds),
        );
        firsts.clear();
        seconds.clear();
        self.labels.clear();
        for _ in 0..count {
            let episode = source.episode(episodes[rng.random_range(0..episodes.len())]);
            let (i, j) = self.config.pairs.sample(&self.bins, episode.len(), rng);
            self.push_state(
                episode.observation(i),
                episode.achieved_goal(i),
                &mut firsts,
            );
            self.push_state(
                episode.observation(j),
                episode.achieved_goal(j),
                &mut seconds,
            );
            self.labels.push(self.bins.bin(j - i));
        }
        (self.pair_firsts, self.pair_seconds) = (firsts, seconds);
    }

    /// Trains the DDF on the recent window (paper: the most recent 1e5 steps) and writes the
    /// validation confusion matrix.
    fn retrain(&mut self, context: &CurriculumContext<'_>, rng: &mut ChaCha8Rng) {
        let start = Instant::now();
        let window = context.buffer.recent_episodes(self.config.recent_steps);
        let count = window.episode_count();
        if count < 2 {
            return;
        }
        let mut order: Vec<usize> = (0..count).collect();
        order.shuffle(rng);
        let validation_count =
            ((count as f64 * self.config.validation_fraction).round() as usize).clamp(1, count - 1);
        let (validation, training) = order.split_at(validation_count);
        let (validation, training) = (validation.to_vec(), training.to_vec());

        let normalizer = self.state_normalizer(context.policy);
        let fresh = self.classifier.is_none() || self.config.init == DdfInit::Scratch;
        if fresh {
            let mut classifier = DistanceClassifier::new(
                self.bins.count(),
                &self.config.hidden,
                self.config.learning_rate,
                normalizer,
                rng,
            );
            classifier
                .set_kernel(self.kernel)
                .expect("the kernel was checked in with_kernel");
            self.classifier = Some(classifier);
        } else if let Some(classifier) = self.classifier.as_mut() {
            classifier.set_normalizer(normalizer);
        }
        // On a thread of rayon's pool, like the agent's updates (train.rs `update`): the
        // two-thread steps' joins then start from inside it.
        let loss = rayon::scope(|_| {
            let mut loss = f32::NAN;
            for _ in 0..self.config.train_steps {
                self.sample_pairs(&window, &training, self.config.batch_size, rng);
                let classifier = self.classifier.as_mut().expect("created above");
                loss = classifier.train_step(
                    &self.pair_firsts,
                    &self.pair_seconds,
                    &self.labels,
                    self.config.parallel_training,
                );
            }
            loss
        });

        self.sample_pairs(&window, &validation, self.config.validation_pairs, rng);
        let classifier = self.classifier.as_mut().expect("created above");
        classifier.predict(&self.pair_firsts, &self.pair_seconds, &mut self.predicted);
        let k = self.bins.count();
        let mut confusion = vec![0u64; k * k];
        for (&truth, &predicted) in self.labels.iter().zip(&self.predicted) {
            confusion[truth * k + predicted] += 1;
        }
        let correct: u64 = (0..k).map(|b| confusion[b * k + b]).sum();
        self.report.retrains += 1;
        self.report.validation_accuracy = Some(correct as f64 / self.labels.len() as f64);
        self.report.train_loss = Some(f64::from(loss)).filter(|l| l.is_finite());
        if !classifier.parameters_are_finite() {
            // A diverged DDF must not steer the curriculum; fall back to env goals until the next retrain.
            self.classifier = None;
            self.report.validation_accuracy = None;
        }
        self.write_confusion(context.env_steps, &confusion);
        self.stats.train_time_s += start.elapsed().as_secs_f64();
    }

    fn write_confusion(&self, env_steps: u64, confusion: &[u64]) {
        let k = self.bins.count();
        let mut text = String::from(
            "# rows: true bin, columns: predicted bin; counts of validation pairs\ntrue_bin,distances",
        );
        for predicted in 0..k {
            text.push_str(&format!(",predicted_{predicted}"));
        }
        text.push('\n');
        for truth in 0..k {
            let (low, high) = self.bins.range(truth);
            text.push_str(&format!("{truth},{low}-{high}"));
            for predicted in 0..k {
                text.push_str(&format!(",{}", confusion[truth * k + predicted]));
            }
            text.push('\n');
        }
        let path = self
            .run_dir
            .join(format!("ddf_confusion_{env_steps:09}.csv"));
        // Diagnostics only: a failed write must not stop training, but it is reported.
        if let Err(error) = std::fs::write(&path, text) {
            eprintln!("warning: cannot write {}: {error}", path.display());
        }
    }

    /// The target after the competence rule's moves.
    fn effective_target(&self) -> TargetBin {
        let shift = self.competence.shift;
        match self.config.target {
            TargetBin::Furthest => TargetBin::Furthest,
            TargetBin::Band { low, high } => {
                // `shift_bounds` keeps the moved band inside 0..bins.
                let moved = |bin: usize| (bin as f64 + shift.round()) as usize;
                TargetBin::Band {
                    low: moved(low),
                    high: moved(high),
                }
            }
            TargetBin::Quantile {
                score,
                quantile,
                width,
            } => TargetBin::Quantile {
                score,
                quantile: (quantile + shift).clamp(0.0, 1.0),
                width,
            },
        }
    }

    /// How far the competence rule may move the target, and one move.
    fn shift_bounds_and_step(&self, quantile_step: f64) -> ((f64, f64), f64) {
        match self.config.target {
            TargetBin::Furthest => ((0.0, 0.0), 0.0),
            TargetBin::Band { low, high } => {
                ((-(low as f64), (self.bins.count() - 1 - high) as f64), 1.0)
            }
            TargetBin::Quantile { quantile, .. } => ((-quantile, 1.0 - quantile), quantile_step),
        }
    }

    /// Picks a goal for `initial`: `(goal, most likely bin of the pick)`, or `None` before the
    /// first retrain or when no candidate is in the target.
    fn choose(
        &mut self,
        initial: &GoalObservation,
        context: &CurriculumContext<'_>,
        rng: &mut ChaCha8Rng,
    ) -> Option<(Vec<f64>, usize)> {
        self.classifier.as_ref()?;
        let count = self.config.candidates;
        let mut eligible = std::mem::take(&mut self.eligible);
        let radius = self.config.candidate_start_radius;
        let sampled = match self.config.candidate_source {
            CandidateSource::Buffer => {
                let sampled = context
                    .buffer
                    .sample_states(count, rng, &mut self.candidates);
                if sampled.is_ok() {
                    collect_eligible(
                        context.buffer,
                        &self.candidates,
                        initial,
                        radius,
                        &mut eligible,
                    );
                }
                sampled
            }
            CandidateSource::Recent => {
                let window = context.buffer.recent_episodes(self.config.recent_steps);
                let sampled = window.sample_states(count, rng, &mut self.candidates);
                if sampled.is_ok() {
                    collect_eligible(&window, &self.candidates, initial, radius, &mut eligible);
                }
                sampled
            }
        };
        self.eligible = eligible;
        sampled.ok()?;
        if self.eligible.is_empty() {
            return None;
        }
        let initial_observation: Vec<f32> = initial.observation.iter().map(|&v| v as f32).collect();
        let initial_achieved_goal: Vec<f32> =
            initial.achieved_goal.iter().map(|&v| v as f32).collect();
        let (mut firsts, mut candidate_states) = (
            std::mem::take(&mut self.firsts),
            std::mem::take(&mut self.candidate_states),
        );
        firsts.clear();
        candidate_states.clear();
        let (observation_dim, goal_dim) = (self.observation_dim, self.goal_dim);
        for &candidate in &self.eligible {
            self.push_state(&initial_observation, &initial_achieved_goal, &mut firsts);
            self.push_state(
                &self.candidates.observations[candidate * observation_dim..][..observation_dim],
                &self.candidates.achieved_goals[candidate * goal_dim..][..goal_dim],
                &mut candidate_states,
            );
        }
        let target = self.effective_target();
        let bins = self.bins.count();
        let classifier = self.classifier.as_mut().expect("checked above");
        match target {
            TargetBin::Furthest | TargetBin::Band { .. } => {
                classifier.predict(&firsts, &candidate_states, &mut self.predicted);
                select_candidates(&self.predicted, target, &mut self.chosen);
            }
            TargetBin::Quantile {
                score,
                quantile,
                width,
            } => {
                classifier.predict_distribution(
                    &firsts,
                    &candidate_states,
                    &mut self.probabilities,
                );
                score.scores(&self.probabilities, bins, &mut self.scores);
                select_by_quantile(&self.scores, quantile, width, &mut self.chosen);
                self.predicted.clear();
                self.predicted
                    .extend(self.probabilities.chunks_exact(bins).map(most_likely));
            }
        }
        (self.firsts, self.candidate_states) = (firsts, candidate_states);
        if self.chosen.is_empty() {
            return None;
        }
        let pick = self.chosen[rng.random_range(0..self.chosen.len())];
        let candidate = self.eligible[pick];
        let goal = self.candidates.achieved_goals[candidate * goal_dim..][..goal_dim]
            .iter()
            .map(|&v| f64::from(v))
            .collect();
        Some((goal, self.predicted[pick]))
    }
}

/// The index of the largest probability (the first of equals).
fn most_likely(distribution: &[f32]) -> usize {
    distribution
        .iter()
        .enumerate()
        .fold((0, f32::NEG_INFINITY), |best, (k, &p)| {
            if p > best.1 { (k, p) } else { best }
        })
        .0
}

/// The candidates of `sample` (drawn from `source`) whose episode started within `radius` of
/// `initial`'s achieved goal; all of them without a radius.
fn collect_eligible(
    source: &impl EpisodeSource,
    sample: &StateSample,
    initial: &GoalObservation,
    radius: Option<f64>,
    eligible: &mut Vec<usize>,
) {
    eligible.clear();
    let count = sample.episode_indices.len();
    let Some(radius) = radius else {
        eligible.extend(0..count);
        return;
    };
    eligible.extend((0..count).filter(|&candidate| {
        let start = source
            .episode(sample.episode_indices[candidate])
            .achieved_goal(0);
        let squared: f64 = start
            .iter()
            .zip(&initial.achieved_goal)
            .map(|(&a, &b)| (f64::from(a) - b).powi(2))
            .sum();
        squared.sqrt() <= radius
    }));
}

/// The indices of the candidates whose predicted bin is the target: the furthest bin present,
/// or any bin of a band. The generator then picks one of them uniformly. A quantile target ranks
/// distributions, not bins ([`select_by_quantile`]), and selects nothing here.
pub fn select_candidates(predicted_bins: &[usize], target: TargetBin, chosen: &mut Vec<usize>) {
    chosen.clear();
    let (low, high) = match target {
        TargetBin::Furthest => match predicted_bins.iter().max() {
            Some(&furthest) => (furthest, furthest),
            None => return,
        },
        TargetBin::Band { low, high } => (low, high),
        TargetBin::Quantile { .. } => {
            debug_assert!(false, "quantile targets are selected by select_by_quantile");
            return;
        }
    };
    chosen.extend((0..predicted_bins.len()).filter(|&i| (low..=high).contains(&predicted_bins[i])));
}

impl GoalProposer for DdfGoals {
    fn propose(
        &mut self,
        initial: &GoalObservation,
        context: &CurriculumContext<'_>,
        rng: &mut ChaCha8Rng,
    ) -> Option<Vec<f64>> {
        let start = Instant::now();
        if let Some(mixing) = self.mixing.as_mut() {
            let capacity = context.buffer.capacity_episodes();
            if mixing.keep_env_goal(&initial.desired_goal, capacity, rng) {
                self.stats.kept_env_goal += 1;
                self.stats.propose_time_s += start.elapsed().as_secs_f64();
                return None;
            }
        }
        let choice = self.choose(initial, context, rng);
        self.stats.propose_time_s += start.elapsed().as_secs_f64();
        let (goal, bin) = choice?;
        self.stats.proposals += 1;
        self.stats.chosen_bins[bin] += 1;
        self.stats.goal_distance_sum +=
            dynagoal_core::GoalReward::distance(&goal, &initial.achieved_goal);
        Some(goal)
    }

    fn after_cycle(&mut self, context: &CurriculumContext<'_>, rng: &mut ChaCha8Rng) {
        if context.env_steps >= self.next_retrain_at {
            self.retrain(context, rng);
            while self.next_retrain_at <= context.env_steps {
                self.next_retrain_at += self.config.retrain_every as u64;
            }
        }
        if let (Some(mixing), Some(config)) =
            (self.mixing.as_mut(), self.config.env_goal_mix.as_ref())
        {
            mixing.after_cycle(config, context.buffer, context.env_steps, rng);
        }
    }

    fn record_outcome(&mut self, report: &EpisodeReport) {
        self.stats.episodes += 1;
        self.stats.proposed_successes += u64::from(report.proposed && report.final_success);
        if !report.proposed {
            return;
        }
        if let Some(rule) = self.config.competence.as_ref() {
            let (bounds, step) = self.shift_bounds_and_step(rule.step);
            self.competence
                .record(rule, step, bounds, report.final_success);
        } else if let Some(rule) = self.config.frontier.as_ref() {
            let (bounds, _) = self.shift_bounds_and_step(0.0);
            self.competence
                .record_frontier(rule, bounds, report.final_success);
        }
    }

    fn snapshot(
        &mut self,
        initial: &GoalObservation,
        context: &CurriculumContext<'_>,
        count: usize,
        rng: &mut ChaCha8Rng,
    ) -> Vec<Vec<f64>> {
        (0..count)
            .filter_map(|_| self.choose(initial, context, rng).map(|(goal, _)| goal))
            .collect()
    }

    fn save_state(&self) -> ComponentState {
        let saved = SavedState {
            next_retrain_at: self.next_retrain_at,
            report: self.report.clone(),
            stats: EpochStats {
                episodes: self.stats.episodes,
                proposals: self.stats.proposals,
                proposed_successes: self.stats.proposed_successes,
                chosen_bins: self.stats.chosen_bins.clone(),
                goal_distance_sum: self.stats.goal_distance_sum,
                train_time_s: self.stats.train_time_s,
                propose_time_s: self.stats.propose_time_s,
                kept_env_goal: self.stats.kept_env_goal,
            },
            classifier: self.classifier.as_ref().map(|c| {
                (
                    c.optimizer_state().step,
                    c.normalizer().observation.state().clone(),
                )
            }),
            classifier_achieved_goal: self
                .classifier
                .as_ref()
                .and_then(|c| c.normalizer().achieved_goal.as_ref())
                .map(|normalizer| normalizer.state().clone()),
            competence: self.competence.clone(),
            env_goal_mix: self.mixing.as_ref().map(EnvGoalMixing::saved),
        };
        let mut state = ComponentState::new(&saved, Vec::new());
        if let Some(mixing) = &self.mixing {
            state.push(
                ENV_GOALS,
                &mixing
                    .env_goals
                    .iter()
                    .flatten()
                    .copied()
                    .collect::<Vec<f32>>(),
            );
        }
        if let Some(classifier) = &self.classifier {
            state.push(CLASSIFIER_PARAMETERS, classifier.parameters());
            state.push_adam(CLASSIFIER_ADAM, classifier.optimizer_state());
        }
        state
    }

    fn load_state(&mut self, state: ComponentState) -> Result<(), String> {
        let saved: SavedState = state.meta("DDF state").map_err(|e| e.to_string())?;
        if saved.stats.chosen_bins.len() != self.bins.count() {
            return Err(format!(
                "DDF state has {} bins, the config {}",
                saved.stats.chosen_bins.len(),
                self.bins.count()
            ));
        }
        let missing = |error: crate::state::StateError| format!("DDF state: {error}");
        self.classifier = match saved.classifier {
            None => None,
            Some((step, observation_normalizer)) => {
                // The initial weights and statistics are overwritten by the restore below.
                let mut rng = <ChaCha8Rng as rand::SeedableRng>::seed_from_u64(0);
                let normalizer = StateNormalizer {
                    observation: Normalizer::new(self.observation_dim),
                    achieved_goal: self
                        .with_achieved_goal()
                        .then(|| Normalizer::new(self.goal_dim)),
                };
                let mut classifier = DistanceClassifier::new(
                    self.bins.count(),
                    &self.config.hidden,
                    self.config.learning_rate,
                    normalizer,
                    &mut rng,
                );
                classifier
                    .set_kernel(self.kernel)
                    .expect("the kernel was checked in with_kernel");
                let optimizer = state.adam(CLASSIFIER_ADAM, step, None).map_err(missing)?;
                classifier.restore(
                    state.tensor(CLASSIFIER_PARAMETERS).map_err(missing)?,
                    optimizer,
                    observation_normalizer,
                    saved.classifier_achieved_goal,
                )?;
                Some(classifier)
            }
        };
        if let Some(mixing) = self.mixing.as_mut() {
            let values = state
                .find(ENV_GOALS)
                .map(<[f32]>::to_vec)
                .unwrap_or_default();
            if !values.len().is_multiple_of(self.goal_dim) {
                return Err(format!(
                    "DDF state: {} env goal values for {}-D goals",
                    values.len(),
                    self.goal_dim
                ));
            }
            let env_goals = values
                .chunks_exact(self.goal_dim)
                .map(<[f32]>::to_vec)
                .collect();
            mixing.restore(saved.env_goal_mix.clone().unwrap_or_default(), env_goals);
        }
        self.next_retrain_at = saved.next_retrain_at;
        self.competence = saved.competence;
        self.report = saved.report;
        self.stats = saved.stats;
        Ok(())
    }

    fn take_epoch_metrics(&mut self) -> Vec<(String, f64)> {
        let stats = std::mem::replace(
            &mut self.stats,
            EpochStats {
                chosen_bins: vec![0; self.bins.count()],
                ..Default::default()
            },
        );
        let ratio = |a: u64, b: u64| {
            if b == 0 {
                f64::NAN
            } else {
                a as f64 / b as f64
            }
        };
        let mut metrics = vec![
            (
                "ddf_val_accuracy".to_string(),
                self.report.validation_accuracy.unwrap_or(f64::NAN),
            ),
            (
                "ddf_train_loss".to_string(),
                self.report.train_loss.unwrap_or(f64::NAN),
            ),
            ("ddf_retrains".to_string(), self.report.retrains as f64),
            (
                "ddf_proposed_fraction".to_string(),
                ratio(stats.proposals, stats.episodes),
            ),
            (
                "ddf_proposed_success".to_string(),
                ratio(stats.proposed_successes, stats.proposals),
            ),
            (
                "ddf_goal_distance".to_string(),
                if stats.proposals == 0 {
                    f64::NAN
                } else {
                    stats.goal_distance_sum / stats.proposals as f64
                },
            ),
            ("ddf_train_time_s".to_string(), stats.train_time_s),
            ("ddf_propose_time_s".to_string(), stats.propose_time_s),
        ];
        for (bin, &count) in stats.chosen_bins.iter().enumerate() {
            metrics.push((format!("ddf_bin_{bin}"), ratio(count, stats.proposals)));
        }
        if self.config.competence.is_some() || self.config.frontier.is_some() {
            metrics.push(("ddf_target_shift".to_string(), self.competence.shift));
        }
        if let Some(mixing) = &self.mixing {
            metrics.push(("ddf_env_goal_alpha".to_string(), mixing.alpha));
            metrics.push((
                "ddf_kept_env_goal".to_string(),
                ratio(stats.kept_env_goal, stats.kept_env_goal + stats.proposals),
            ));
        }
        metrics
    }
}

#[cfg(test)]
mod tests;
