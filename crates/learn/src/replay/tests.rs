//! The HER replay buffer against the semantics of baselines' `her_sampler.py`, through the
//! public API only.
//!
//! Episodes here carry their identity in their values, so every sampled row can be traced back:
//! observation `t` of episode `id` is `[id, t, 100 id + t]`, its achieved goal `[id, t]`, the
//! desired goal `[id, DESIRED_Y]` and action `t` is `[1000 id + t]`. Achieved goals of one episode
//! are 1 apart, so a sparse reward with threshold 0.5 is 0 exactly when the goal is the next
//! achieved goal.

use crate::replay::{
    Episode, EpisodeDims, EpisodeField, EpisodeSource, Relabel, ReplayBuffer, ReplayError,
    StateSample, TransitionSample,
};
use dynagoal_core::{GoalObservation, GoalReward, RewardShape, SuccessBoundary};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

const DIMS: EpisodeDims = EpisodeDims {
    observation_dim: 3,
    goal_dim: 2,
    action_dim: 1,
};
/// The desired goal's second coordinate: achieved goal 2 of the same episode, so the stored
/// reward is 0 for step 1 and -1 elsewhere.
const DESIRED_Y: f64 = 2.0;
const SPARSE: GoalReward = GoalReward {
    shape: RewardShape::SparseNegative,
    threshold: 0.5,
    success_boundary: SuccessBoundary::Exclusive,
};

fn observation(id: usize, t: usize) -> [f64; 3] {
    [id as f64, t as f64, (100 * id + t) as f64]
}

fn achieved_goal(id: usize, t: usize) -> [f64; 2] {
    [id as f64, t as f64]
}

fn desired_goal(id: usize) -> [f64; 2] {
    [id as f64, DESIRED_Y]
}

fn episode(id: usize, len: usize, terminated: bool) -> Episode {
    let mut episode = Episode::with_capacity(DIMS, len);
    episode
        .begin(
            &observation(id, 0),
            &achieved_goal(id, 0),
            &desired_goal(id),
        )
        .unwrap();
    for t in 0..len {
        episode
            .push_step(
                &[(1000 * id + t) as f32],
                &observation(id, t + 1),
                &achieved_goal(id, t + 1),
                &desired_goal(id),
                terminated && t + 1 == len,
            )
            .unwrap();
    }
    episode
}

fn buffer_of(max_episode_steps: usize, capacity: usize, episodes: &[Episode]) -> ReplayBuffer {
    let mut buffer = ReplayBuffer::new(DIMS, max_episode_steps, capacity).unwrap();
    for episode in episodes {
        buffer.store(episode).unwrap();
    }
    buffer
}

/// The episode id encoded in an observation or goal row.
fn id_of(row: &[f32]) -> usize {
    row[0] as usize
}

fn stored_ids(source: &impl EpisodeSource) -> Vec<usize> {
    source
        .iter_episodes()
        .map(|episode| id_of(episode.observation(0)))
        .collect()
}

fn row(values: &[f32], index: usize, width: usize) -> &[f32] {
    &values[index * width..(index + 1) * width]
}

/// Checks every row of `sample` against the episode and step it claims to come from.
fn check_rows_trace_back(source: &impl EpisodeSource, sample: &TransitionSample) {
    let EpisodeDims {
        observation_dim,
        goal_dim,
        action_dim,
    } = DIMS;
    for i in 0..sample.batch_size() {
        let episode = source.episode(sample.episode_indices[i]);
        let t = sample.time_steps[i];
        assert!(t < episode.len());
        assert_eq!(
            row(&sample.observations, i, observation_dim),
            episode.observation(t)
        );
        assert_eq!(
            row(&sample.next_observations, i, observation_dim),
            episode.observation(t + 1)
        );
        assert_eq!(row(&sample.actions, i, action_dim), episode.action(t));
        assert_eq!(
            row(&sample.next_achieved_goals, i, goal_dim),
            episode.achieved_goal(t + 1)
        );
        let expected_goal = match sample.future_time_steps[i] {
            Some(future_t) => episode.achieved_goal(future_t),
            None => episode.desired_goal(t),
        };
        assert_eq!(row(&sample.goals, i, goal_dim), expected_goal);
    }
}

#[test]
fn wrap_around_overwrites_the_oldest_episode_whole() {
    let lengths = [4, 2, 3, 1, 4];
    let episodes: Vec<Episode> = lengths
        .iter()
        .enumerate()
        .map(|(id, &len)| episode(id, len, false))
        .collect();
    // 12 transitions of 4-step episodes: 3 slots.
    let mut buffer = ReplayBuffer::new(DIMS, 4, 12).unwrap();
    assert_eq!(buffer.capacity_episodes(), 3);
    assert_eq!(buffer.capacity_transitions(), 12);

    for episode in &episodes[..3] {
        assert!(!buffer.is_full());
        buffer.store(episode).unwrap();
    }
    assert!(buffer.is_full());
    assert_eq!(stored_ids(&buffer), [0, 1, 2]);
    assert_eq!(buffer.transition_count(), 9);

    // Episode 3 (1 step) replaces episode 0 (4 steps): nothing of episode 0 may remain visible.
    buffer.store(&episodes[3]).unwrap();
    assert_eq!(stored_ids(&buffer), [1, 2, 3]);
    assert_eq!(buffer.transition_count(), 2 + 3 + 1);
    buffer.store(&episodes[4]).unwrap();
    assert_eq!(stored_ids(&buffer), [2, 3, 4]);
    assert_eq!(buffer.episode_count(), 3);
    assert_eq!(buffer.transition_count(), 3 + 1 + 4);
    assert_eq!(buffer.episodes_stored_total(), 5);
    assert_eq!(buffer.env_steps_stored_total(), 14);

    for (stored, original) in buffer.iter_episodes().zip(&episodes[2..]) {
        let original = original.view();
        assert_eq!(stored.len(), original.len());
        assert_eq!(stored.observations(), original.observations());
        assert_eq!(stored.achieved_goals(), original.achieved_goals());
        assert_eq!(stored.desired_goals(), original.desired_goals());
        assert_eq!(stored.actions(), original.actions());
    }

    // Recent windows: any episode with a step among the most recent N counts.
    let window_ids = |env_steps| stored_ids(&buffer.recent_episodes(env_steps));
    assert_eq!(window_ids(0), Vec::<usize>::new());
    assert_eq!(window_ids(1), [4]);
    assert_eq!(window_ids(4), [4]);
    assert_eq!(window_ids(5), [3, 4]);
    assert_eq!(window_ids(6), [2, 3, 4]);
    assert_eq!(window_ids(1000), [2, 3, 4]);
    let window = buffer.recent_episodes(5);
    assert_eq!(window.transition_count(), 5);
    assert_eq!(window.buffer_index(0), 1);

    // Sampling after the wrap only sees the stored episodes.
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut sample = TransitionSample::default();
    buffer
        .sample_transitions(2000, Relabel::default(), &SPARSE, &mut rng, &mut sample)
        .unwrap();
    check_rows_trace_back(&buffer, &sample);
    for i in 0..sample.batch_size() {
        assert!([2, 3, 4].contains(&id_of(row(&sample.observations, i, 3))));
    }
}

#[test]
fn future_goals_come_from_the_same_episode_after_the_step() {
    let episodes: Vec<Episode> = [1, 5, 2, 5, 3]
        .iter()
        .enumerate()
        .map(|(id, &len)| episode(id, len, false))
        .collect();
    let buffer = buffer_of(5, 100, &episodes);
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let mut sample = TransitionSample::default();
    buffer
        .sample_transitions(20_000, Relabel::default(), &SPARSE, &mut rng, &mut sample)
        .unwrap();
    check_rows_trace_back(&buffer, &sample);
    for i in 0..sample.batch_size() {
        let episode = buffer.episode(sample.episode_indices[i]);
        let t = sample.time_steps[i];
        if let Some(future_t) = sample.future_time_steps[i] {
            assert!(
                (t + 1..=episode.len()).contains(&future_t),
                "t {t}, future {future_t}"
            );
            assert_eq!(
                id_of(row(&sample.goals, i, 2)),
                id_of(episode.observation(0))
            );
        }
    }
}

#[test]
fn rewards_are_the_pure_reward_of_the_next_achieved_goal_and_the_goal() {
    let episodes: Vec<Episode> = (0..4).map(|id| episode(id, 6, false)).collect();
    let buffer = buffer_of(6, 60, &episodes);
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut sample = TransitionSample::default();
    buffer
        .sample_transitions(5000, Relabel::default(), &SPARSE, &mut rng, &mut sample)
        .unwrap();
    for i in 0..sample.batch_size() {
        let episode = buffer.episode(sample.episode_indices[i]);
        let t = sample.time_steps[i];
        let goal = row(&sample.goals, i, 2);
        assert_eq!(
            f64::from(sample.rewards[i]),
            SPARSE.reward(episode.achieved_goal(t + 1), goal)
        );
        // The same fact without the reward function: achieved goals are 1 apart, so the goal is
        // reached exactly when it is the next achieved goal.
        let reached = match sample.future_time_steps[i] {
            Some(future_t) => future_t == t + 1,
            None => t + 1 == DESIRED_Y as usize,
        };
        assert_eq!(sample.rewards[i], if reached { 0.0 } else { -1.0 });
    }
}

#[test]
fn no_relabelling_keeps_the_stored_goal_and_the_step_reward() {
    let episodes: Vec<Episode> = (0..3).map(|id| episode(id, 5, false)).collect();
    let buffer = buffer_of(5, 50, &episodes);
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let mut sample = TransitionSample::default();
    buffer
        .sample_transitions(3000, Relabel::None, &SPARSE, &mut rng, &mut sample)
        .unwrap();
    assert_eq!(sample.relabelled_count(), 0);
    check_rows_trace_back(&buffer, &sample);
    for i in 0..sample.batch_size() {
        let id = sample.episode_indices[i];
        let t = sample.time_steps[i];
        assert_eq!(row(&sample.goals, i, 2), [id as f32, DESIRED_Y as f32]);
        // What the environment reported for this step, from its f64 values.
        let step_reward = SPARSE.reward(&achieved_goal(id, t + 1), &desired_goal(id));
        assert_eq!(f64::from(sample.rewards[i]), step_reward);
    }
}

/// The relabelled count of n samples is Binomial(n, p); with n = 20,000 its standard deviation
/// is at most sqrt(0.25 / n) = 0.0035 in the fraction. A 5-sigma bound fails for a correct
/// sampler with probability below 1e-6 whatever the seed, and still catches p off by 0.02.
#[test]
fn relabelled_fraction_is_k_over_k_plus_one() {
    let episodes: Vec<Episode> = (0..10).map(|id| episode(id, 50, false)).collect();
    let buffer = buffer_of(50, 1000, &episodes);
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut sample = TransitionSample::default();
    let n = 20_000;
    for (k, p) in [(4, 0.8), (1, 0.5), (0, 0.0)] {
        let relabel = Relabel::Future { k };
        assert!((relabel.relabel_probability() - p).abs() < 1e-12);
        buffer
            .sample_transitions(n, relabel, &SPARSE, &mut rng, &mut sample)
            .unwrap();
        let fraction = sample.relabelled_count() as f64 / n as f64;
        let sigma = (p * (1.0 - p) / n as f64).sqrt();
        assert!(
            (fraction - p).abs() <= 5.0 * sigma,
            "k {k}: fraction {fraction}, expected {p}"
        );
    }
    assert_eq!(Relabel::default(), Relabel::Future { k: 4 });
}

/// Given t, the future index is uniform over t + 1..=len. Each (t, future) cell count is
/// Binomial(n, 1 / (len (len - t))); each is held to 5 sigma (30 cells, so a false failure is
/// below 1e-5).
#[test]
fn future_index_is_uniform_over_the_rest_of_the_episode() {
    let len = 5;
    let episodes = [episode(0, len, false)];
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    let mut sample = TransitionSample::default();
    let n = 60_000;
    // k this large makes relabelling all but certain; the unrelabelled few are skipped.
    let relabel = Relabel::Future { k: u32::MAX };
    episodes
        .sample_transitions(n, relabel, &SPARSE, &mut rng, &mut sample)
        .unwrap();
    let mut counts = vec![vec![0usize; len + 1]; len];
    for i in 0..n {
        if let Some(future_t) = sample.future_time_steps[i] {
            counts[sample.time_steps[i]][future_t] += 1;
        }
    }
    let relabelled = sample.relabelled_count() as f64;
    for (t, row) in counts.iter().enumerate() {
        for (future_t, &count) in row.iter().enumerate() {
            if future_t <= t {
                assert_eq!(count, 0);
                continue;
            }
            let p = 1.0 / (len * (len - t)) as f64;
            let expected = relabelled * p;
            let sigma = (relabelled * p * (1.0 - p)).sqrt();
            let deviation = (count as f64 - expected).abs();
            assert!(
                deviation <= 5.0 * sigma,
                "t {t}, future {future_t}: {count} vs {expected}"
            );
        }
    }
}

#[test]
fn only_the_last_step_of_a_terminated_episode_stops_bootstrapping() {
    let terminated = episode(0, 3, true);
    let truncated = episode(1, 3, false);
    assert!(terminated.terminated());
    assert!(!truncated.terminated());
    let buffer = buffer_of(3, 30, &[terminated, truncated]);
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut sample = TransitionSample::default();
    buffer
        .sample_transitions(2000, Relabel::default(), &SPARSE, &mut rng, &mut sample)
        .unwrap();
    let mut seen_terminal = false;
    let mut seen_truncated_end = false;
    for i in 0..sample.batch_size() {
        let is_last = sample.time_steps[i] == 2;
        let from_terminated = sample.episode_indices[i] == 0;
        let expected = if from_terminated && is_last { 0.0 } else { 1.0 };
        assert_eq!(sample.bootstrap_mask[i], expected);
        seen_terminal |= from_terminated && is_last;
        seen_truncated_end |= !from_terminated && is_last;
    }
    assert!(seen_terminal && seen_truncated_end);
}

fn sample_with_seed(
    source: &(impl EpisodeSource + ?Sized),
    relabel: Relabel,
    seed: u64,
) -> TransitionSample {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut sample = TransitionSample::default();
    source
        .sample_transitions(500, relabel, &SPARSE, &mut rng, &mut sample)
        .unwrap();
    sample
}

#[test]
fn fresh_episodes_sample_like_a_buffer_holding_them() {
    let fresh: Vec<Episode> = [4, 1, 3]
        .iter()
        .map(|&len| episode(10 + len, len, len == 3))
        .collect();
    // Two older episodes are pushed out first, so the ring starts mid-array.
    let mut buffer = ReplayBuffer::new(DIMS, 4, 12).unwrap();
    buffer.store(&episode(0, 2, false)).unwrap();
    buffer.store(&episode(1, 4, false)).unwrap();
    for episode in &fresh {
        buffer.store(episode).unwrap();
    }
    assert_eq!(stored_ids(&buffer), stored_ids(&fresh));
    let window = buffer.recent_episodes(8);
    assert_eq!(stored_ids(&window), stored_ids(&fresh));

    for relabel in [Relabel::None, Relabel::Future { k: 4 }] {
        let from_fresh = sample_with_seed(fresh.as_slice(), relabel, 8);
        assert_eq!(from_fresh, sample_with_seed(&buffer, relabel, 8));
        assert_eq!(from_fresh, sample_with_seed(&window, relabel, 8));
    }

    let mut states_fresh = StateSample::default();
    let mut states_buffer = StateSample::default();
    fresh
        .sample_states(300, &mut ChaCha8Rng::seed_from_u64(9), &mut states_fresh)
        .unwrap();
    buffer
        .sample_states(300, &mut ChaCha8Rng::seed_from_u64(9), &mut states_buffer)
        .unwrap();
    assert_eq!(states_fresh, states_buffer);
}

#[test]
fn sampling_states_covers_every_stored_observation() {
    let episodes: Vec<Episode> = [2, 3]
        .iter()
        .enumerate()
        .map(|(id, &len)| episode(id, len, false))
        .collect();
    let buffer = buffer_of(3, 30, &episodes);
    let mut rng = ChaCha8Rng::seed_from_u64(10);
    let mut states = StateSample::default();
    buffer.sample_states(1000, &mut rng, &mut states).unwrap();
    assert_eq!(states.count(), 1000);
    let mut seen = [[false; 4]; 2];
    for i in 0..states.count() {
        let episode = buffer.episode(states.episode_indices[i]);
        let t = states.time_steps[i];
        assert!(t <= episode.len());
        assert_eq!(row(&states.observations, i, 3), episode.observation(t));
        assert_eq!(row(&states.achieved_goals, i, 2), episode.achieved_goal(t));
        seen[states.episode_indices[i]][t] = true;
    }
    // Every state, the final observation after the last step included (episode 0 has 3).
    assert_eq!(seen, [[true, true, true, false], [true; 4]]);

    // A window samples only its own episodes.
    buffer
        .recent_episodes(1)
        .sample_states(200, &mut rng, &mut states)
        .unwrap();
    for i in 0..states.count() {
        assert_eq!(id_of(row(&states.observations, i, 3)), 1);
    }
}

#[test]
fn bad_input_is_an_error_and_changes_nothing() {
    let mut buffer = ReplayBuffer::new(DIMS, 3, 30).unwrap();
    buffer.store(&episode(0, 3, false)).unwrap();

    let too_long = episode(1, 4, false);
    assert_eq!(
        buffer.store(&too_long),
        Err(ReplayError::EpisodeTooLong {
            len: 4,
            max_episode_steps: 3
        })
    );
    let other_dims = EpisodeDims {
        observation_dim: 4,
        ..DIMS
    };
    let mut wrong_dims = Episode::new(other_dims);
    wrong_dims
        .begin(&[0.0f32; 4], &[0.0f32; 2], &[0.0f32; 2])
        .unwrap();
    wrong_dims
        .push_step(&[0.0], &[0.0f32; 4], &[0.0f32; 2], &[0.0f32; 2], false)
        .unwrap();
    assert_eq!(
        buffer.store(&wrong_dims),
        Err(ReplayError::DimsMismatch {
            expected: DIMS,
            got: other_dims
        })
    );
    let mut empty = Episode::new(DIMS);
    assert_eq!(buffer.store(&empty), Err(ReplayError::EmptyEpisode));
    empty
        .begin(&observation(2, 0), &achieved_goal(2, 0), &desired_goal(2))
        .unwrap();
    assert_eq!(buffer.store(&empty), Err(ReplayError::EmptyEpisode));
    assert_eq!(buffer.episodes_stored_total(), 1);
    assert_eq!(buffer.env_steps_stored_total(), 3);
    assert_eq!(stored_ids(&buffer), [0]);

    // The builder checks each row before writing any of it.
    let mut building = Episode::new(DIMS);
    let step = |episode: &mut Episode, action: &[f32], next_observation: &[f64]| {
        episode.push_step(
            action,
            next_observation,
            &achieved_goal(3, 1),
            &desired_goal(3),
            false,
        )
    };
    assert_eq!(
        step(&mut building, &[0.0], &observation(3, 1)),
        Err(ReplayError::NotBegun)
    );
    building
        .begin(&observation(3, 0), &achieved_goal(3, 0), &desired_goal(3))
        .unwrap();
    assert_eq!(
        step(&mut building, &[0.0, 0.0], &observation(3, 1)),
        Err(ReplayError::Length {
            field: EpisodeField::Action,
            expected: 1,
            got: 2
        })
    );
    // NaN, and an f64 that overflows f32 (stored, it would be infinite).
    assert!(matches!(
        step(&mut building, &[0.0], &[0.0, f64::NAN, 0.0]),
        Err(ReplayError::NonFinite {
            field: EpisodeField::Observation,
            index: 1,
            ..
        })
    ));
    assert!(matches!(
        step(&mut building, &[0.0], &[0.0, 1e39, 0.0]),
        Err(ReplayError::NonFinite {
            field: EpisodeField::Observation,
            index: 1,
            ..
        })
    ));
    assert!(building.is_empty());
    building
        .push_step(
            &[0.0],
            &observation(3, 1),
            &achieved_goal(3, 1),
            &desired_goal(3),
            true,
        )
        .unwrap();
    assert_eq!(
        step(&mut building, &[0.0], &observation(3, 2)),
        Err(ReplayError::AlreadyTerminated)
    );
    assert_eq!(building.len(), 1);

    assert_eq!(
        ReplayBuffer::new(DIMS, 50, 49).unwrap_err(),
        ReplayError::CapacityTooSmall {
            capacity_transitions: 49,
            max_episode_steps: 50,
        }
    );
    assert_eq!(
        ReplayBuffer::new(DIMS, 0, 49).unwrap_err(),
        ReplayError::ZeroEpisodeSteps
    );

    // Nothing to sample is an error, not a panic.
    let mut sample = TransitionSample::default();
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let empty_buffer = ReplayBuffer::new(DIMS, 3, 30).unwrap();
    let relabel = Relabel::default();
    assert_eq!(
        empty_buffer.sample_transitions(8, relabel, &SPARSE, &mut rng, &mut sample),
        Err(ReplayError::NoEpisodes)
    );
    let no_episodes: &[Episode] = &[];
    assert_eq!(
        no_episodes.sample_transitions(8, relabel, &SPARSE, &mut rng, &mut sample),
        Err(ReplayError::NoEpisodes)
    );
    let with_unfinished = [episode(0, 2, false), empty];
    assert_eq!(
        with_unfinished.sample_transitions(8, relabel, &SPARSE, &mut rng, &mut sample),
        Err(ReplayError::EmptyEpisode)
    );
}

#[test]
fn goal_observations_store_the_goal_the_action_was_chosen_for() {
    // The goal changes after step 0; step 0 must keep the goal of observation 0.
    let mut observation = GoalObservation {
        observation: observation(0, 0).to_vec(),
        achieved_goal: achieved_goal(0, 0).to_vec(),
        desired_goal: vec![7.0, 7.0],
    };
    let mut episode = Episode::new(DIMS);
    episode.begin_from(&observation).unwrap();
    for t in 0..2 {
        observation.observation = self::observation(0, t + 1).to_vec();
        observation.achieved_goal = achieved_goal(0, t + 1).to_vec();
        observation.desired_goal = vec![8.0 + t as f64, 8.0];
        episode
            .push_step_from(&[t as f32], &observation, false)
            .unwrap();
    }
    let view = episode.view();
    assert_eq!(view.len(), 2);
    assert_eq!(view.desired_goals(), [7.0, 7.0, 8.0, 8.0]);
    assert_eq!(view.observation(2), [0.0, 2.0, 2.0]);
    assert_eq!(view.achieved_goal(2), [0.0, 2.0]);

    // `begin` starts over and keeps the allocations.
    episode.begin_from(&observation).unwrap();
    assert!(episode.is_begun() && episode.is_empty());
}

#[test]
fn a_reused_sample_is_not_reallocated() {
    let buffer = buffer_of(5, 50, &[episode(0, 5, false), episode(1, 5, true)]);
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    let mut sample = TransitionSample::default();
    let relabel = Relabel::default();
    buffer
        .sample_transitions(256, relabel, &SPARSE, &mut rng, &mut sample)
        .unwrap();
    let pointers = (
        sample.observations.as_ptr(),
        sample.goals.as_ptr(),
        sample.rewards.as_ptr(),
    );
    buffer
        .sample_transitions(256, relabel, &SPARSE, &mut rng, &mut sample)
        .unwrap();
    assert_eq!(
        pointers,
        (
            sample.observations.as_ptr(),
            sample.goals.as_ptr(),
            sample.rewards.as_ptr()
        )
    );
    assert_eq!(sample.observations.len(), 256 * 3);
    assert_eq!(sample.goals.len(), 256 * 2);
    // A smaller batch shrinks in place.
    buffer
        .sample_transitions(16, relabel, &SPARSE, &mut rng, &mut sample)
        .unwrap();
    assert_eq!(
        (sample.batch_size(), sample.observations.len()),
        (16, 16 * 3)
    );
    assert_eq!(sample.observations.as_ptr(), pointers.0);
}

#[test]
fn checkpoint_state_round_trips_and_corruption_is_caught() {
    let mut buffer = ReplayBuffer::new(DIMS, 4, 12).unwrap();
    for (id, len) in [(0, 4), (1, 2), (2, 3), (3, 1)] {
        buffer.store(&episode(id, len, id == 2)).unwrap();
    }
    let state = buffer.clone().into_state();
    let restored = ReplayBuffer::from_state(state.clone()).unwrap();
    assert_eq!(restored, buffer);
    assert_eq!(stored_ids(&restored), [1, 2, 3]);
    assert_eq!(restored.transition_count(), 6);
    assert_eq!(restored.env_steps_stored_total(), 10);

    let mut too_long = state.clone();
    too_long.lengths[1] = 5;
    assert!(matches!(
        ReplayBuffer::from_state(too_long),
        Err(ReplayError::InconsistentState(_))
    ));
    let mut short_array = state.clone();
    short_array.observations.pop();
    assert!(matches!(
        ReplayBuffer::from_state(short_array),
        Err(ReplayError::InconsistentState(_))
    ));
    let mut unwritten_slot = ReplayBuffer::new(DIMS, 4, 12).unwrap().into_state();
    unwritten_slot.lengths[2] = 1;
    assert!(matches!(
        ReplayBuffer::from_state(unwritten_slot),
        Err(ReplayError::InconsistentState(_))
    ));
}

/// A batched reward from outside Rust (a Python `compute_reward`): counts its calls and fails
/// on request.
struct CountingReward {
    calls: std::sync::atomic::AtomicUsize,
    fail: bool,
}

impl dynagoal_core::BatchReward for CountingReward {
    fn rewards(
        &self,
        achieved_goals: &[f32],
        desired_goals: &[f32],
        goal_dim: usize,
        rewards: &mut [f32],
    ) -> Result<(), dynagoal_core::RewardError> {
        self.calls
            .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        if self.fail {
            return Err(dynagoal_core::RewardError("compute_reward raised".into()));
        }
        SPARSE.reward_batch(achieved_goals, desired_goals, goal_dim, rewards);
        Ok(())
    }

    fn reward_range(&self) -> (f64, f64) {
        (f64::NEG_INFINITY, f64::INFINITY)
    }
}

#[test]
fn a_batched_reward_is_called_once_per_batch_and_its_error_is_the_samplers() {
    let episodes: Vec<Episode> = (0..4).map(|id| episode(id, 5, false)).collect();
    let buffer = buffer_of(5, 100, &episodes);
    let (mut rng, mut pure_rng) = (ChaCha8Rng::seed_from_u64(9), ChaCha8Rng::seed_from_u64(9));
    let (mut sample, mut pure) = (TransitionSample::default(), TransitionSample::default());
    let batched = CountingReward {
        calls: Default::default(),
        fail: false,
    };
    for _ in 0..3 {
        buffer
            .sample_transitions(64, Relabel::default(), &batched, &mut rng, &mut sample)
            .unwrap();
        buffer
            .sample_transitions(64, Relabel::default(), &SPARSE, &mut pure_rng, &mut pure)
            .unwrap();
        assert_eq!(sample, pure, "the same rows and rewards as the pure reward");
    }
    assert_eq!(batched.calls.into_inner(), 3, "one call per batch");
    let failing = CountingReward {
        calls: Default::default(),
        fail: true,
    };
    let error = buffer
        .sample_transitions(8, Relabel::default(), &failing, &mut rng, &mut sample)
        .unwrap_err();
    assert_eq!(
        error.to_string(),
        "the rewards of sampled goals: compute_reward raised"
    );
}
