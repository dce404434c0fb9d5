//! Single-thread DDPG update throughput and batch-1 actor latency.
//!
//! Shapes of FetchPush: input 28 (observation 25 + goal 3), action 4, baselines' 3 x 256 networks.
//! Batch 256 is baselines' batch; 4864 = 19 x 256 is one batch per published MPI worker.
//! Run with `cargo bench -p dynagoal-learn --bench update` (pin it, e.g. `taskset -c 1`, for
//! stable numbers).

use std::hint::black_box;
use std::time::Instant;

use dynagoal_learn::ddpg::{Ddpg, DdpgConfig, TransitionBatch};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const INPUT_DIM: usize = 28;
const ACTION_DIM: usize = 4;
const DISCOUNT: f32 = 0.98;
const REPETITIONS: usize = 7;

struct RandomBatch {
    inputs: Vec<f32>,
    actions: Vec<f32>,
    rewards: Vec<f32>,
    next_inputs: Vec<f32>,
    bootstrap_mask: Vec<f32>,
}

impl RandomBatch {
    fn new(batch: usize, rng: &mut impl Rng) -> Self {
        let mut values = |count: usize, low: f32, high: f32| -> Vec<f32> {
            (0..count).map(|_| rng.random_range(low..high)).collect()
        };
        Self {
            inputs: values(batch * INPUT_DIM, -2.0, 2.0),
            actions: values(batch * ACTION_DIM, -1.0, 1.0),
            rewards: values(batch, -1.0, 0.0).iter().map(|r| r.round()).collect(),
            next_inputs: values(batch * INPUT_DIM, -2.0, 2.0),
            bootstrap_mask: vec![1.0; batch],
        }
    }

    fn view(&self) -> TransitionBatch<'_> {
        TransitionBatch {
            inputs: &self.inputs,
            actions: &self.actions,
            rewards: &self.rewards,
            next_inputs: &self.next_inputs,
            bootstrap_mask: &self.bootstrap_mask,
        }
    }
}

/// Median, min and max of `samples`.
fn summary(mut samples: Vec<f64>) -> (f64, f64, f64) {
    samples.sort_by(f64::total_cmp);
    (
        samples[samples.len() / 2],
        samples[0],
        samples[samples.len() - 1],
    )
}

fn bench_updates(
    batch: usize,
    updates_per_repetition: usize,
    parallel_update: bool,
    rng: &mut ChaCha8Rng,
) {
    let config = DdpgConfig {
        parallel_update,
        ..DdpgConfig::default()
    };
    let mut agent =
        Ddpg::new(&config, INPUT_DIM, ACTION_DIM, rng).expect("default config is valid");
    let threads = if parallel_update {
        "2 threads"
    } else {
        "1 thread "
    };
    let data = RandomBatch::new(batch, rng);
    let clip = (-1.0 / (1.0 - DISCOUNT), 0.0);
    let mut run = |count: usize| {
        for _ in 0..count {
            black_box(
                agent
                    .update(&data.view(), DISCOUNT, clip)
                    .expect("finite losses"),
            );
        }
    };
    run(updates_per_repetition.div_ceil(2).max(3));
    let rates: Vec<f64> = (0..REPETITIONS)
        .map(|_| {
            let start = Instant::now();
            run(updates_per_repetition);
            updates_per_repetition as f64 / start.elapsed().as_secs_f64()
        })
        .collect();
    let (median, min, max) = summary(rates);
    println!(
        "ddpg update, batch {batch:>5}, {threads}: median {median:8.2} updates/s (min {min:.2}, max {max:.2}; \
         {REPETITIONS} x {updates_per_repetition} updates)"
    );
}

fn bench_actor_latency(rng: &mut ChaCha8Rng) {
    const CALLS: usize = 20_000;
    let mut agent = Ddpg::new(&DdpgConfig::default(), INPUT_DIM, ACTION_DIM, rng)
        .expect("default config is valid");
    let input: Vec<f32> = (0..INPUT_DIM)
        .map(|_| rng.random_range(-2.0..2.0))
        .collect();
    let mut action = [0.0_f32; ACTION_DIM];
    let mut run = |count: usize| {
        for _ in 0..count {
            agent
                .act(black_box(&input), &mut action)
                .expect("shapes match");
            black_box(&action);
        }
    };
    run(CALLS / 4);
    let latencies: Vec<f64> = (0..REPETITIONS)
        .map(|_| {
            let start = Instant::now();
            run(CALLS);
            start.elapsed().as_secs_f64() * 1e6 / CALLS as f64
        })
        .collect();
    let (median, min, max) = summary(latencies);
    println!(
        "actor, batch 1:          median {median:8.2} us/call (min {min:.2}, max {max:.2}; \
         {REPETITIONS} x {CALLS} calls)"
    );
}

/// Runs everything, or only the parts named on the command line (`256`, `4864`, `actor`), e.g.
/// `cargo bench -p dynagoal-learn --bench update -- 256` to profile one shape.
fn main() {
    let selected: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with('-'))
        .collect();
    let wanted = |name: &str| selected.is_empty() || selected.iter().any(|s| s == name);
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    for parallel_update in [false, true] {
        if wanted("256") {
            bench_updates(256, 200, parallel_update, &mut rng);
        }
        if wanted("4864") {
            bench_updates(4864, 10, parallel_update, &mut rng);
        }
    }
    if wanted("actor") {
        bench_actor_latency(&mut rng);
    }
}
