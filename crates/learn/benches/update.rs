//! DDPG update throughput per kernel (f32 gemm, bf16 on AMX or AVX512-BF16) and thread count,
//! and batch-1 actor latency.
//!
//! Shapes of FetchPush: input 28 (observation 25 + goal 3), action 4, baselines' 3 x 256 networks.
//! Batch 256 is baselines' batch; 2048 = 8 x 256 the 8-worker recipe's; 4864 = 19 x 256 (on
//! request) one batch per published MPI worker.
//! Run with `cargo bench -p dynagoal-learn --bench update` (pin it, e.g. `taskset -c 1`, for
//! stable numbers); arguments pick batches (`256`, `2048`, `4864`, `actor`) and kernels (`f32`,
//! `amx`, `avx512`, and on request only `f32_first_layer`: each bf16 kernel that runs here in its
//! f32-first-layer variant). The kernels of one batch and thread count are timed interleaved,
//! repetition by repetition, so a shared machine's varying load hits them alike.

use std::hint::black_box;
use std::time::Instant;

use dynagoal_learn::ddpg::{Ddpg, DdpgConfig, TransitionBatch};
use dynagoal_learn::nn::{self, Kernel};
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

/// Multiply-adds of one DDPG update's matrix products: five forward passes (target actor,
/// target critic, critic on the batch's actions, actor, critic on the policy's actions), the
/// critic's and the actor's parameter gradients, and the deltas back to each network's input
/// (only the action columns for the critic on the policy's actions).
fn update_multiply_adds(hidden: &[usize]) -> usize {
    let sizes = |input: usize, output: usize| -> Vec<usize> {
        let mut sizes = vec![input];
        sizes.extend_from_slice(hidden);
        sizes.push(output);
        sizes
    };
    let products = |sizes: &[usize]| -> usize { sizes.windows(2).map(|w| w[0] * w[1]).sum() };
    let actor = sizes(INPUT_DIM, ACTION_DIM);
    let critic = sizes(INPUT_DIM + ACTION_DIM, 1);
    let (actor_all, critic_all) = (products(&actor), products(&critic));
    let (actor_first, critic_first) = (actor[0] * actor[1], critic[0] * critic[1]);
    let forward = 2 * actor_all + 3 * critic_all;
    let critic_backward = critic_all + (critic_all - critic_first);
    let policy_backward = (critic_all - critic_first) + ACTION_DIM * critic[1];
    let actor_backward = actor_all + (actor_all - actor_first);
    forward + critic_backward + policy_backward + actor_backward
}

/// Updates/s of one batch size and thread count on each of `kernels`, timed interleaved: each
/// repetition runs every kernel once in turn.
fn bench_updates(
    batch: usize,
    updates_per_repetition: usize,
    kernels: &[Kernel],
    parallel_update: bool,
    rng: &mut ChaCha8Rng,
) -> Vec<Rate> {
    let config = DdpgConfig {
        parallel_update,
        ..DdpgConfig::default()
    };
    let agent = Ddpg::new(&config, INPUT_DIM, ACTION_DIM, rng).expect("default config is valid");
    let mut agents: Vec<Ddpg> = kernels
        .iter()
        .map(|&kernel| {
            let mut agent = agent.clone();
            agent.set_kernel(kernel).expect("kernel checked available");
            agent
        })
        .collect();
    let data = RandomBatch::new(batch, rng);
    let clip = (-1.0 / (1.0 - DISCOUNT), 0.0);
    let run = |agent: &mut Ddpg, count: usize| {
        for _ in 0..count {
            black_box(
                agent
                    .update(&data.view(), DISCOUNT, clip)
                    .expect("finite losses"),
            );
        }
    };
    // On a thread of rayon's pool, where the training loop runs its updates (`train::update`):
    // the two-thread update's joins then start from inside the pool.
    let samples: Vec<Vec<(f64, f64)>> = rayon::scope(|_| {
        for agent in &mut agents {
            run(agent, updates_per_repetition.div_ceil(2).max(3));
        }
        let mut samples = vec![Vec::new(); kernels.len()];
        for _ in 0..REPETITIONS {
            for (agent, samples) in agents.iter_mut().zip(&mut samples) {
                let (start, start_cpu) = (Instant::now(), thread_cpu_seconds());
                run(agent, updates_per_repetition);
                let count = updates_per_repetition as f64;
                samples.push((
                    count / start.elapsed().as_secs_f64(),
                    count / (thread_cpu_seconds() - start_cpu),
                ));
            }
        }
        samples
    });
    let threads = if parallel_update { 2 } else { 1 };
    kernels
        .iter()
        .zip(samples)
        .map(|(kernel, samples)| {
            let (wall, cpu): (Vec<f64>, Vec<f64>) = samples.into_iter().unzip();
            let (median, min, max) = summary(wall);
            let (cpu_median, _, _) = summary(cpu);
            println!(
                "ddpg update, {kernel:>8}, batch {batch:>5}, {threads} thread(s): median {median:8.2} updates/s \
                 (min {min:.2}, max {max:.2}; {REPETITIONS} x {updates_per_repetition} updates); \
                 {cpu_median:.2} per CPU-second of the thread running them",
                kernel = format!("{kernel:?}"),
            );
            Rate {
                wall: median,
                cpu: (!parallel_update).then_some(cpu_median),
            }
        })
        .collect()
}

/// Updates per second of wall time, and (one thread only) per second the thread ran: on a
/// shared machine the second is what the code costs, whatever the other load.
#[derive(Clone, Copy)]
struct Rate {
    wall: f64,
    cpu: Option<f64>,
}

/// Seconds the calling thread has run on a CPU (Linux `/proc/thread-self/schedstat`, ns).
fn thread_cpu_seconds() -> f64 {
    let text = std::fs::read_to_string("/proc/thread-self/schedstat").unwrap_or_default();
    let nanoseconds: f64 = text
        .split_whitespace()
        .next()
        .and_then(|field| field.parse().ok())
        .unwrap_or(f64::NAN);
    nanoseconds * 1e-9
}

/// GFLOP/s of `kernel` on one product shape (operands prepared once), median over repeats,
/// per wall and per CPU second.
fn product_rate(kernel: Kernel, shape: (usize, usize, usize)) -> Option<(f64, f64)> {
    let (rows, depth, columns) = shape;
    let flops_each = 2.0 * (rows * depth * columns) as f64;
    // About 20 ms of work per repeat at ~500 GFLOP/s.
    let products = ((1e10 / flops_each) as usize).clamp(3, 20_000);
    nn::kernel_products(kernel, shape, products.div_ceil(4)).ok()?;
    let (wall, cpu): (Vec<f64>, Vec<f64>) = (0..REPETITIONS)
        .map(|_| {
            let (start, start_cpu) = (Instant::now(), thread_cpu_seconds());
            nn::kernel_products(kernel, shape, products).ok();
            let flops = flops_each * products as f64;
            (
                flops / start.elapsed().as_secs_f64() / 1e9,
                flops / (thread_cpu_seconds() - start_cpu) / 1e9,
            )
        })
        .unzip();
    Some((summary(wall).0, summary(cpu).0))
}

/// The bf16 peak: 256^3 on pre-packed bf16 operands on `kernel` (AMX tiles, or AVX512-BF16
/// where AMX is missing). Measured twice, keeping the second: on AMX the first runs partly
/// before the tile unit is at full speed (seen here as ~40% lower).
fn bf16_peak(kernel: Kernel) -> Option<(f64, f64)> {
    product_rate(kernel, (256, 256, 256))?;
    product_rate(kernel, (256, 256, 256))
}

/// Each kernel on the update's product shapes at `batch` rows (operands prepared, so this is
/// the products alone, without the conversions the MLP fuses into its passes).
fn bench_shapes(batch: usize, kernels: &[Kernel]) {
    let shapes = [
        ("hidden forward / delta W^T", (batch, 256, 256)),
        ("input layer forward (critic)", (batch, 32, 256)),
        ("actor output forward", (batch, 256, 4)),
        ("critic output forward", (batch, 256, 1)),
        ("delta W^T through the actor output", (batch, 4, 256)),
        ("hidden weight gradient", (256, batch, 256)),
        ("input layer weight gradient", (32, batch, 256)),
        ("actor output weight gradient", (256, batch, 4)),
    ];
    println!(
        "\n| product at batch {batch} | rows x depth x columns | GFLOP/s per CPU-second: {} |",
        kernels
            .iter()
            .map(|k| format!("{k:?}"))
            .collect::<Vec<_>>()
            .join(" | ")
    );
    println!("|---|---|{}", "---|".repeat(kernels.len()));
    for (name, shape) in shapes {
        let rates: Vec<String> = kernels
            .iter()
            .map(|&kernel| {
                product_rate(kernel, shape).map_or("-".into(), |(_, cpu)| format!("{cpu:.0}"))
            })
            .collect();
        println!(
            "| {name} | {} x {} x {} | {} |",
            shape.0,
            shape.1,
            shape.2,
            rates.join(" | ")
        );
    }
}

fn bench_actor_latency(kernel: Kernel, rng: &mut ChaCha8Rng) {
    const CALLS: usize = 20_000;
    let mut agent = Ddpg::new(&DdpgConfig::default(), INPUT_DIM, ACTION_DIM, rng)
        .expect("default config is valid");
    agent.set_kernel(kernel).expect("kernel checked available");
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
        "actor, {kernel:>8}, batch 1: median {median:8.2} us/call (min {min:.2}, max {max:.2}; \
         {REPETITIONS} x {CALLS} calls)",
        kernel = format!("{kernel:?}"),
    );
}

/// Runs everything, or only the parts named on the command line (`256`, `2048`, `4864`, `actor`,
/// `shapes` (on request: each kernel on the update's product shapes), and `f32` / `amx` for one
/// kernel), e.g. `cargo bench -p dynagoal-learn --bench update -- 256`.
/// Ends with a table: updates/s per kernel and thread count, GFLOP/s of the update's matrix
/// products, their share of the bf16 peak measured in the same run, and each kernel / f32.
fn main() {
    let selected: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with('-'))
        .collect();
    let named = |names: &[&str]| selected.iter().any(|s| names.contains(&s.as_str()));
    let wanted = |name: &str| !named(&["256", "2048", "4864", "actor"]) || named(&[name]);
    let kernel_wanted = |name: &str| {
        // `f32_first_layer` (the bf16 kernels keeping each network's first forward product in
        // f32) only on request.
        (name != "f32_first_layer" && !named(&["f32", "amx", "avx512", "f32_first_layer"]))
            || named(&[name])
    };
    let mut kernels = Vec::new();
    if kernel_wanted("f32") {
        kernels.push(Kernel::F32);
    }
    for (name, kernel, mixed) in [
        ("amx", Kernel::AmxBf16, Kernel::AmxBf16F32FirstLayer),
        (
            "avx512",
            Kernel::Avx512Bf16,
            Kernel::Avx512Bf16F32FirstLayer,
        ),
    ] {
        match kernel.runs_here() {
            Ok(()) => {
                if kernel_wanted(name) {
                    kernels.push(kernel);
                }
                if kernel_wanted("f32_first_layer") {
                    kernels.push(mixed);
                }
            }
            Err(reason) => println!("{} kernel skipped: {reason}", kernel.name()),
        }
    }
    let peak_kernel = [Kernel::AmxBf16, Kernel::Avx512Bf16]
        .into_iter()
        .find(|kernel| kernel.runs_here().is_ok());
    let peak = peak_kernel.and_then(bf16_peak);
    if let (Some(kernel), Some((wall, cpu))) = (peak_kernel, peak) {
        println!(
            "bf16 peak ({}), 256^3 on pre-packed bf16 operands: {wall:.0} GFLOP/s ({cpu:.0} per CPU-second)",
            kernel.name()
        );
    }
    let flops_per_update = 2.0 * update_multiply_adds(&DdpgConfig::default().hidden) as f64;
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let mut rows = Vec::new();
    for (batch, updates) in [(256, 200), (2048, 25), (4864, 10)] {
        if !wanted(&batch.to_string()) || (batch == 4864 && !named(&["4864"])) {
            continue;
        }
        for parallel_update in [false, true] {
            let rates = bench_updates(batch, updates, &kernels, parallel_update, &mut rng);
            for (&kernel, rate) in kernels.iter().zip(rates) {
                rows.push((batch, parallel_update, kernel, rate));
            }
        }
    }
    if !rows.is_empty() {
        println!(
            "\n| batch | threads | kernel | updates/s (wall) | vs f32 | per CPU-second | vs f32 | GFLOP/s (per CPU-s) | share of bf16 peak (per CPU-s) |"
        );
        println!("|---|---|---|---|---|---|---|---|---|");
    }
    for &(batch, parallel_update, kernel, rate) in &rows {
        let baseline = rows
            .iter()
            .find(|r| r.0 == batch && r.1 == parallel_update && r.2 == Kernel::F32)
            .map(|r| r.3);
        let ratio = |value: Option<f64>, base: Option<f64>| match (value, base) {
            (Some(value), Some(base)) => format!("{:.2}x", value / base),
            _ => "-".to_string(),
        };
        let (cpu_rate, gflops, share) = match rate.cpu {
            Some(cpu) => {
                let gflops = cpu * flops_per_update * batch as f64 / 1e9;
                let share = peak.map_or("-".to_string(), |(_, peak)| {
                    format!("{:.1}%", 100.0 * gflops / peak)
                });
                (format!("{cpu:.1}"), format!("{gflops:.0}"), share)
            }
            None => ("-".to_string(), "-".to_string(), "-".to_string()),
        };
        println!(
            "| {batch} | {} | {kernel:?} | {:.1} | {} | {cpu_rate} | {} | {gflops} | {share} |",
            if parallel_update { 2 } else { 1 },
            rate.wall,
            ratio(Some(rate.wall), baseline.map(|b| b.wall)),
            ratio(rate.cpu, baseline.and_then(|b| b.cpu)),
        );
    }
    if named(&["shapes"]) {
        for batch in [256, 2048] {
            bench_shapes(batch, &kernels);
        }
    }
    if wanted("actor") {
        for &kernel in &kernels {
            bench_actor_latency(kernel, &mut rng);
        }
    }
}
