//! SAC and TQC update throughput per kernel (f32 gemm, bf16 AMX) and thread count, at rl-zoo's
//! Fetch recipe (3 x 512 networks, 2 critics, TQC's 25 quantiles, batch 2048) on FetchPush's
//! shapes (input 28 = observation 25 + goal 3, action 4). The recipe takes one update per env
//! step, so updates/s bounds a TQC + HER run's env steps/s.
//! Run with `cargo bench -p dynagoal-learn --bench soft_update` (pin it, e.g. `taskset -c 0,1`,
//! for stable numbers).

use std::hint::black_box;
use std::time::Instant;

use dynagoal_learn::agent::{Agent, TransitionBatch};
use dynagoal_learn::nn::Kernel;
use dynagoal_learn::sac::{SacConfig, SoftActorCritic, TqcConfig};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const INPUT_DIM: usize = 28;
const ACTION_DIM: usize = 4;
const BATCH: usize = 2048;
const DISCOUNT: f32 = 0.95;
const REPETITIONS: usize = 3;
const UPDATES_PER_REPETITION: usize = 5;

fn main() {
    let mut kernels = vec![Kernel::F32];
    for kernel in [Kernel::AmxBf16, Kernel::Avx512Bf16] {
        match kernel.runs_here() {
            Ok(()) => kernels.push(kernel),
            Err(reason) => println!("no {} kernel here: {reason}", kernel.name()),
        }
    }
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut values = |count: usize, low: f32, high: f32| -> Vec<f32> {
        (0..count).map(|_| rng.random_range(low..high)).collect()
    };
    let (inputs, actions) = (
        values(BATCH * INPUT_DIM, -2.0, 2.0),
        values(BATCH * ACTION_DIM, -1.0, 1.0),
    );
    let (rewards, next_inputs) = (
        values(BATCH, -1.0, 0.0)
            .iter()
            .map(|r| r.round())
            .collect::<Vec<_>>(),
        values(BATCH * INPUT_DIM, -2.0, 2.0),
    );
    let mask = vec![1.0; BATCH];
    let batch = TransitionBatch {
        inputs: &inputs,
        actions: &actions,
        rewards: &rewards,
        next_inputs: &next_inputs,
        bootstrap_mask: &mask,
    };
    for name in ["sac", "tqc"] {
        for &kernel in &kernels {
            for parallel_update in [false, true] {
                let config = SacConfig {
                    parallel_update,
                    ..SacConfig::default()
                };
                let mut init = ChaCha8Rng::seed_from_u64(2);
                let built = if name == "sac" {
                    SoftActorCritic::sac(&config, INPUT_DIM, ACTION_DIM, DISCOUNT, &mut init)
                } else {
                    let tqc = TqcConfig::default();
                    SoftActorCritic::tqc(&config, &tqc, INPUT_DIM, ACTION_DIM, DISCOUNT, &mut init)
                };
                let mut agent = built.expect("default config is valid");
                agent.set_kernel(kernel).expect("kernel checked available");
                let mut noise = ChaCha8Rng::seed_from_u64(3);
                let mut run = |count: usize| {
                    for _ in 0..count {
                        black_box(agent.update(&batch, &mut noise).expect("finite losses"));
                    }
                };
                run(2);
                let mut rates: Vec<f64> = (0..REPETITIONS)
                    .map(|_| {
                        let start = Instant::now();
                        run(UPDATES_PER_REPETITION);
                        UPDATES_PER_REPETITION as f64 / start.elapsed().as_secs_f64()
                    })
                    .collect();
                rates.sort_by(f64::total_cmp);
                let threads = if parallel_update {
                    "one per critic"
                } else {
                    "1"
                };
                println!(
                    "{name} update, {kernel:>8}, batch {BATCH}, threads {threads}: median {:6.2} \
                     updates/s (min {:.2}, max {:.2}; {REPETITIONS} x {UPDATES_PER_REPETITION})",
                    rates[REPETITIONS / 2],
                    rates[0],
                    rates[REPETITIONS - 1],
                    kernel = format!("{kernel:?}"),
                );
            }
        }
    }
}
