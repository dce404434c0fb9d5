//! The HER sampler (baselines' `her_sampler.py`), over any [`EpisodeSource`].
//!
//! Draw order per sample, the same for every source so that equal episodes and equal RNG states
//! give equal batches: episode index, step `t`, then (only when relabelling is on) the relabel
//! coin, then (only for relabelled samples) the future offset. baselines draws each of these as
//! one vector for the whole batch; the distribution is the same, the stream order is not.

use super::{Episode, EpisodeDims, EpisodeView, Relabel, ReplayError};
use dynagoal_core::BatchReward;
use rand::Rng;

/// Read-only access to a set of whole episodes, in insertion order (index 0 is the oldest).
pub trait EpisodeSource {
    fn episode_count(&self) -> usize;

    /// Episode `index`, for `index` in `0..episode_count()`; panics outside that range.
    fn episode(&self, index: usize) -> EpisodeView<'_>;

    /// The dims all episodes share, once it is known they can be sampled: at least one episode,
    /// each with at least one step, all with the same dims.
    fn sampling_dims(&self) -> Result<EpisodeDims, ReplayError>;

    /// Steps of episode `index`; a source may answer this without building a view.
    fn episode_len(&self, index: usize) -> usize {
        self.episode(index).len()
    }

    /// Transitions (steps) over all episodes.
    fn transition_count(&self) -> usize {
        self.iter_episodes().map(|episode| episode.len()).sum()
    }

    /// The episodes oldest to newest.
    fn iter_episodes(&self) -> impl ExactSizeIterator<Item = EpisodeView<'_>> {
        (0..self.episode_count()).map(|index| self.episode(index))
    }

    /// Fills `out` with `batch_size` transitions, relabelled as `relabel` says.
    ///
    /// As baselines: the episode is uniform over episodes and `t` uniform over its steps (so
    /// with equal-length episodes, uniform over transitions); a relabelled goal is the achieved
    /// goal `t + 1 + floor(U * (len - t))`, always in `t + 1..=len` of the same episode; every
    /// reward, relabelled or not, is `reward(achieved_goal[t + 1], goal)`, all of a batch in one
    /// call of `reward` (a Python `compute_reward` costs a call, not a row). The bootstrap mask is
    /// 0 only for the last step of a terminated episode. Termination is treated as independent of
    /// the goal (a fall, not a success), so it is kept for relabelled goals too.
    ///
    /// `out` is resized on the first call (or when the batch shape changes) and reused after.
    fn sample_transitions<R: Rng + ?Sized>(
        &self,
        batch_size: usize,
        relabel: Relabel,
        reward: &dyn BatchReward,
        rng: &mut R,
        out: &mut TransitionSample,
    ) -> Result<(), ReplayError> {
        let dims = self.sampling_dims()?;
        out.resize(batch_size, dims);
        let relabel_probability = relabel.relabel_probability();
        let episode_count = self.episode_count();

        // Two passes: every random draw first, in the documented order, then the copies. The
        // copy pass has no dependency between iterations, so the CPU overlaps the cache misses of
        // several samples; interleaved with the draws it overlapped far fewer (4864 samples from
        // a full 1e6-transition buffer: 1.4 ms in one pass, 1.0 ms in two).
        for i in 0..batch_size {
            let episode_index = rng.random_range(0..episode_count);
            let len = self.episode_len(episode_index);
            let t = rng.random_range(0..len);
            out.episode_indices[i] = episode_index;
            out.time_steps[i] = t;
            out.future_time_steps[i] =
                if relabel_probability > 0.0 && rng.random::<f64>() < relabel_probability {
                    Some(future_time_step(t, len, rng.random::<f64>()))
                } else {
                    None
                };
        }

        for i in 0..batch_size {
            let episode = self.episode(out.episode_indices[i]);
            let t = out.time_steps[i];
            let next_achieved_goal = episode.achieved_goal(t + 1);
            let goal = match out.future_time_steps[i] {
                Some(future_t) => episode.achieved_goal(future_t),
                None => episode.desired_goal(t),
            };
            copy_row(&mut out.observations, i, episode.observation(t));
            copy_row(&mut out.next_observations, i, episode.observation(t + 1));
            copy_row(&mut out.actions, i, episode.action(t));
            copy_row(&mut out.goals, i, goal);
            copy_row(&mut out.achieved_goals, i, episode.achieved_goal(t));
            copy_row(&mut out.next_achieved_goals, i, next_achieved_goal);
            let ends_for_real = episode.terminated() && t + 1 == episode.len();
            out.bootstrap_mask[i] = if ends_for_real { 0.0 } else { 1.0 };
        }
        reward.rewards(
            &out.next_achieved_goals,
            &out.goals,
            dims.goal_dim,
            &mut out.rewards,
        )?;
        Ok(())
    }

    /// Fills `out` with `count` stored states (observation and achieved goal), the episode
    /// uniform and the state uniform over its `len + 1` observations. The goal curriculum scores
    /// these as candidate goals.
    fn sample_states<R: Rng + ?Sized>(
        &self,
        count: usize,
        rng: &mut R,
        out: &mut StateSample,
    ) -> Result<(), ReplayError> {
        let dims = self.sampling_dims()?;
        out.resize(count, dims);
        let episode_count = self.episode_count();
        for i in 0..count {
            let episode_index = rng.random_range(0..episode_count);
            let episode = self.episode(episode_index);
            let t = rng.random_range(0..=episode.len());
            copy_row(&mut out.observations, i, episode.observation(t));
            copy_row(&mut out.achieved_goals, i, episode.achieved_goal(t));
            out.episode_indices[i] = episode_index;
            out.time_steps[i] = t;
        }
        Ok(())
    }
}

/// Writes `values` as row `index` of `target`, rows as wide as `values`.
#[inline(always)]
fn copy_row(target: &mut [f32], index: usize, values: &[f32]) {
    let width = values.len();
    target[index * width..][..width].copy_from_slice(values);
}

/// baselines' `t + 1 + int(U * (T - t))` with `U` uniform in `[0, 1)`.
#[inline]
fn future_time_step(t: usize, len: usize, uniform: f64) -> usize {
    let remaining = len - t;
    // U < 1 keeps the exact product below `remaining`; the `min` only guards against rounding.
    let offset = ((uniform * remaining as f64) as usize).min(remaining - 1);
    t + 1 + offset
}

impl EpisodeSource for [Episode] {
    fn episode_count(&self) -> usize {
        self.len()
    }

    fn episode(&self, index: usize) -> EpisodeView<'_> {
        self[index].view()
    }

    fn sampling_dims(&self) -> Result<EpisodeDims, ReplayError> {
        let first = self.first().ok_or(ReplayError::NoEpisodes)?;
        let expected = first.dims();
        for episode in self {
            if episode.dims() != expected {
                return Err(ReplayError::DimsMismatch {
                    expected,
                    got: episode.dims(),
                });
            }
            if episode.is_empty() {
                return Err(ReplayError::EmptyEpisode);
            }
        }
        Ok(expected)
    }
}

/// So that generic code can take `&episodes` without `.as_slice()`.
impl EpisodeSource for Vec<Episode> {
    fn episode_count(&self) -> usize {
        self.as_slice().episode_count()
    }

    fn episode(&self, index: usize) -> EpisodeView<'_> {
        self.as_slice().episode(index)
    }

    fn sampling_dims(&self) -> Result<EpisodeDims, ReplayError> {
        self.as_slice().sampling_dims()
    }
}

/// A batch of transitions, row-major, in caller-owned vectors that are reused between batches.
///
/// Row `i` of every field belongs to the same transition. Resizing happens inside the sampler;
/// the public vectors are there to be read (and may be taken, at the cost of a reallocation).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TransitionSample {
    batch_size: usize,
    dims: EpisodeDims,
    /// `batch_size x observation_dim`: the observation the action was taken from.
    pub observations: Vec<f32>,
    /// `batch_size x observation_dim`: the observation after the step.
    pub next_observations: Vec<f32>,
    /// `batch_size x goal_dim`: the goal trained on, relabelled or stored.
    pub goals: Vec<f32>,
    /// `batch_size x action_dim`.
    pub actions: Vec<f32>,
    /// `batch_size`: `reward(next_achieved_goals[i], goals[i])`.
    pub rewards: Vec<f32>,
    /// `batch_size`: 0 where the transition ended the episode for real, else 1; multiplies the
    /// discounted next value in the TD target.
    pub bootstrap_mask: Vec<f32>,
    /// `batch_size x goal_dim`: the achieved goal of `observations` (an input of the networks
    /// under `agent.policy_input = "observation_achieved_desired_goal"`).
    pub achieved_goals: Vec<f32>,
    /// `batch_size x goal_dim`: the achieved goal after the step.
    pub next_achieved_goals: Vec<f32>,
    /// `batch_size`: the episode of each transition, an index into the sampled source.
    pub episode_indices: Vec<usize>,
    /// `batch_size`: the step `t` of each transition within its episode.
    pub time_steps: Vec<usize>,
    /// `batch_size`: the achieved-goal index the goal was taken from, or `None` where the stored
    /// desired goal was kept.
    pub future_time_steps: Vec<Option<usize>>,
}

impl TransitionSample {
    pub fn batch_size(&self) -> usize {
        self.batch_size
    }

    pub fn dims(&self) -> EpisodeDims {
        self.dims
    }

    /// How many transitions of the batch carry a relabelled goal.
    pub fn relabelled_count(&self) -> usize {
        self.future_time_steps
            .iter()
            .filter(|future_t| future_t.is_some())
            .count()
    }

    fn resize(&mut self, batch_size: usize, dims: EpisodeDims) {
        self.batch_size = batch_size;
        self.dims = dims;
        // `Vec::resize` to an unchanged length neither allocates nor writes.
        self.observations
            .resize(batch_size * dims.observation_dim, 0.0);
        self.next_observations
            .resize(batch_size * dims.observation_dim, 0.0);
        self.goals.resize(batch_size * dims.goal_dim, 0.0);
        self.actions.resize(batch_size * dims.action_dim, 0.0);
        self.rewards.resize(batch_size, 0.0);
        self.bootstrap_mask.resize(batch_size, 0.0);
        self.achieved_goals.resize(batch_size * dims.goal_dim, 0.0);
        self.next_achieved_goals
            .resize(batch_size * dims.goal_dim, 0.0);
        self.episode_indices.resize(batch_size, 0);
        self.time_steps.resize(batch_size, 0);
        self.future_time_steps.resize(batch_size, None);
    }
}

/// Stored states drawn as curriculum candidates, row-major, reused between draws.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct StateSample {
    count: usize,
    dims: EpisodeDims,
    /// `count x observation_dim`.
    pub observations: Vec<f32>,
    /// `count x goal_dim`: the achieved goal of each observation.
    pub achieved_goals: Vec<f32>,
    /// `count`: the episode of each state, an index into the sampled source.
    pub episode_indices: Vec<usize>,
    /// `count`: the observation index within its episode, in `0..=len`.
    pub time_steps: Vec<usize>,
}

impl StateSample {
    pub fn count(&self) -> usize {
        self.count
    }

    pub fn dims(&self) -> EpisodeDims {
        self.dims
    }

    fn resize(&mut self, count: usize, dims: EpisodeDims) {
        self.count = count;
        self.dims = dims;
        self.observations.resize(count * dims.observation_dim, 0.0);
        self.achieved_goals.resize(count * dims.goal_dim, 0.0);
        self.episode_indices.resize(count, 0);
        self.time_steps.resize(count, 0);
    }
}

#[cfg(test)]
mod tests {
    use super::future_time_step;

    #[test]
    fn future_time_step_covers_exactly_t_plus_one_to_len() {
        let below_one = 1.0 - f64::EPSILON / 2.0;
        for len in 1..200 {
            for t in 0..len {
                assert_eq!(future_time_step(t, len, 0.0), t + 1);
                assert_eq!(future_time_step(t, len, below_one), len);
            }
        }
    }
}
