//! Times HER sampling on a full Fetch-sized buffer: `cargo run --release -p dynagoal-learn
//! --example replay_sampling`. A printout, not a test: timings depend on the machine.

use dynagoal_core::{GoalReward, RewardShape, SuccessBoundary};
use dynagoal_learn::replay::{
    DEFAULT_CAPACITY_TRANSITIONS, Episode, EpisodeDims, EpisodeSource, Relabel, ReplayBuffer,
    StateSample, TransitionSample,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::time::Instant;

/// FetchPush's layout.
const DIMS: EpisodeDims = EpisodeDims {
    observation_dim: 25,
    goal_dim: 3,
    action_dim: 4,
};
const MAX_EPISODE_STEPS: usize = 50;
const FETCH_REWARD: GoalReward = GoalReward {
    shape: RewardShape::SparseNegative,
    threshold: 0.05,
    success_boundary: SuccessBoundary::Exclusive,
};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    // An optional first argument sets the capacity in transitions, to tell memory from compute.
    let capacity = match std::env::args().nth(1) {
        Some(argument) => argument.parse()?,
        None => DEFAULT_CAPACITY_TRANSITIONS,
    };
    let mut buffer = ReplayBuffer::new(DIMS, MAX_EPISODE_STEPS, capacity)?;
    let mut episode = Episode::with_capacity(DIMS, MAX_EPISODE_STEPS);
    let mut random_row = |n: usize| -> Vec<f32> { (0..n).map(|_| rng.random::<f32>()).collect() };
    let started = Instant::now();
    for _ in 0..buffer.capacity_episodes() {
        let desired_goal = random_row(3);
        episode.begin(&random_row(25), &random_row(3), &desired_goal)?;
        for _ in 0..MAX_EPISODE_STEPS {
            episode.push_step(
                &random_row(4),
                &random_row(25),
                &random_row(3),
                &desired_goal,
                false,
            )?;
        }
        buffer.store(&episode)?;
    }
    println!(
        "filled {} episodes ({} transitions) in {:.2?}",
        buffer.episode_count(),
        buffer.transition_count(),
        started.elapsed()
    );

    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut sample = TransitionSample::default();
    for batch_size in [256, 4864] {
        for relabel in [Relabel::None, Relabel::default()] {
            let mut times = Vec::new();
            for _ in 0..2000 {
                let started = Instant::now();
                buffer.sample_transitions(
                    batch_size,
                    relabel,
                    &FETCH_REWARD,
                    &mut rng,
                    &mut sample,
                )?;
                times.push(started.elapsed().as_secs_f64() * 1e6);
            }
            report(
                &format!("sample_transitions batch {batch_size} {relabel:?}"),
                &mut times,
            );
        }
    }

    let mut states = StateSample::default();
    let mut times = Vec::new();
    for _ in 0..2000 {
        let started = Instant::now();
        let window = buffer.recent_episodes(100_000);
        window.sample_states(1024, &mut rng, &mut states)?;
        times.push(started.elapsed().as_secs_f64() * 1e6);
    }
    report("recent_episodes(1e5) + sample_states 1024", &mut times);
    Ok(())
}

fn report(label: &str, times_us: &mut [f64]) {
    times_us.sort_by(f64::total_cmp);
    let mean = times_us.iter().sum::<f64>() / times_us.len() as f64;
    let median = times_us[times_us.len() / 2];
    let p95 = times_us[times_us.len() * 95 / 100];
    println!("{label}: median {median:.1} us, mean {mean:.1} us, p95 {p95:.1} us");
}
