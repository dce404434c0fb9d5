//! How far the bf16 AMX kernel's numbers are from f32's on a trained DDPG critic, beside the
//! minibatch noise SGD already lives with.
//!
//! Takes a run's checkpoint (its critic, normalisers and replay buffer), draws batches of 256
//! stored transitions (the env's goals, no relabelling: a diagnostic, not the training
//! distribution), builds the critic's inputs `[o, g, u / max_u]` as training does, and runs the
//! actor's pass through the critic, `d(mean Q)/d(parameters)` and `dQ/d(action)`, on both
//! kernels with the same weights. Printed per quantity: the bf16 kernel's relative error
//! `||bf16 - f32|| / ||f32||`, and for scale the relative difference between the f32 results of
//! two independent batches.
//!
//! Run with `cargo bench -p dynagoal-learn --bench precision -- RUN_DIR/checkpoint.safetensors`
//! (a DDPG run; without an argument it says so and exits).

use dynagoal_learn::checkpoint::TrainState;
use dynagoal_learn::config::ResolvedConfig;
use dynagoal_learn::nn::{InputGradient, Kernel, Mlp, OutputActivation};
use dynagoal_learn::normalizer::Normalizer;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const BATCH: usize = 256;
const BATCHES: usize = 20;

fn main() {
    let Some(path) = std::env::args().skip(1).find(|arg| !arg.starts_with('-')) else {
        println!("precision: give a DDPG run's checkpoint.safetensors (see the bench's docs)");
        return;
    };
    // The all-bf16 kernel of this machine: AMX, else AVX512-BF16.
    let Some(bf16_kernel) = [Kernel::AmxBf16, Kernel::Avx512Bf16]
        .into_iter()
        .find(|kernel| kernel.runs_here().is_ok())
    else {
        println!(
            "precision: no bf16 kernel here (AMX: {:?}; AVX512-BF16: {:?})",
            Kernel::AmxBf16.runs_here(),
            Kernel::Avx512Bf16.runs_here()
        );
        return;
    };
    let bytes = std::fs::read(&path).unwrap_or_else(|e| panic!("cannot read {path}: {e}"));
    let (state, _) = TrainState::from_bytes(&bytes, &path, None)
        .unwrap_or_else(|e| panic!("{path} is not a checkpoint: {e}"));
    let resolved: ResolvedConfig =
        toml::from_str(&state.config_toml).expect("the checkpoint's config parses");
    let critic_parameters = state
        .agent
        .tensor("ddpg.critic")
        .expect("a DDPG checkpoint (ddpg.critic)");
    let replay = &state.replay;
    let dims = replay.dims;
    let input_dim = dims.observation_dim + dims.goal_dim;
    let mut sizes = vec![input_dim + dims.action_dim];
    sizes.extend(&resolved.config.ddpg.hidden);
    sizes.push(1);
    let mut unused = ChaCha8Rng::seed_from_u64(0);
    let mut f32_critic =
        Mlp::new(&sizes, OutputActivation::Identity, &mut unused).expect("valid sizes");
    f32_critic
        .set_parameters(critic_parameters)
        .expect("the critic's shape matches its config");
    let mut bf16_critic = f32_critic.clone();
    bf16_critic.set_kernel(bf16_kernel).expect("checked above");
    let mut observation_normalizer = Normalizer::new(dims.observation_dim);
    observation_normalizer
        .restore(state.observation_normalizer.clone())
        .expect("normaliser width");
    let mut goal_normalizer = Normalizer::new(dims.goal_dim);
    goal_normalizer
        .restore(state.goal_normalizer.clone())
        .expect("normaliser width");
    let max_action = resolved.config.ddpg.max_action;

    let used_slots = replay.episodes_stored_total.min(replay.slot_count as u64) as usize;
    let steps = replay.max_episode_steps;
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut draw_batch = || -> Vec<f32> {
        let mut inputs = Vec::with_capacity(BATCH * sizes[0]);
        let mut normalised = vec![0.0; dims.observation_dim.max(dims.goal_dim)];
        for _ in 0..BATCH {
            let slot = rng.random_range(0..used_slots);
            let t = rng.random_range(0..replay.lengths[slot]);
            let observation = &replay.observations
                [(slot * (steps + 1) + t) * dims.observation_dim..][..dims.observation_dim];
            let goal = &replay.desired_goals[(slot * steps + t) * dims.goal_dim..][..dims.goal_dim];
            let action = &replay.actions[(slot * steps + t) * dims.action_dim..][..dims.action_dim];
            let out = &mut normalised[..dims.observation_dim];
            observation_normalizer
                .normalize_into(observation, out)
                .expect("width");
            inputs.extend_from_slice(out);
            let out = &mut normalised[..dims.goal_dim];
            goal_normalizer.normalize_into(goal, out).expect("width");
            inputs.extend_from_slice(out);
            inputs.extend(action.iter().map(|&u| u / max_action));
        }
        inputs
    };

    let layers = sizes.len() - 1;
    let mut rows: Vec<(String, Vec<f64>, Vec<f64>)> = Vec::new();
    let mut record = |name: String, kernel_error: f64, batch_difference: f64| match rows
        .iter_mut()
        .find(|(n, _, _)| *n == name)
    {
        Some((_, errors, differences)) => {
            errors.push(kernel_error);
            differences.push(batch_difference);
        }
        None => rows.push((name, vec![kernel_error], vec![batch_difference])),
    };
    for _ in 0..BATCHES {
        let (first, second) = (draw_batch(), draw_batch());
        let f32_first = actor_pass(&f32_critic, &first, input_dim, dims.action_dim);
        let f32_second = actor_pass(&f32_critic, &second, input_dim, dims.action_dim);
        let bf16_first = actor_pass(&bf16_critic, &first, input_dim, dims.action_dim);
        record(
            "Q (forward)".into(),
            relative_difference(&bf16_first.q, &f32_first.q),
            relative_difference(&f32_second.q, &f32_first.q),
        );
        record(
            "dQ/da (the actor's signal)".into(),
            relative_difference(&bf16_first.action_gradient, &f32_first.action_gradient),
            relative_difference(&f32_second.action_gradient, &f32_first.action_gradient),
        );
        let mut offset = 0;
        for layer in 0..layers {
            let weights = sizes[layer] * sizes[layer + 1];
            let span = offset..offset + weights;
            record(
                format!(
                    "dW layer {} ({} x {})",
                    layer + 1,
                    sizes[layer],
                    sizes[layer + 1]
                ),
                relative_difference(
                    &bf16_first.parameter_gradient[span.clone()],
                    &f32_first.parameter_gradient[span.clone()],
                ),
                relative_difference(
                    &f32_second.parameter_gradient[span.clone()],
                    &f32_first.parameter_gradient[span],
                ),
            );
            offset += weights + sizes[layer + 1];
        }
    }
    println!(
        "{path}: critic {sizes:?}, {BATCHES} pairs of batches of {BATCH} stored transitions; medians over the batches"
    );
    println!("| quantity | bf16 kernel vs f32, same batch | f32, batch vs another batch |");
    println!("|---|---|---|");
    for (name, mut errors, mut differences) in rows {
        println!(
            "| {name} | {:.2e} | {:.2e} |",
            median(&mut errors),
            median(&mut differences)
        );
    }

    // Which rounding makes dQ/da's error: the pass in f64 with bf16 rounding switched on where
    // the kernel rounds, one place at a time, against the f64 pass with none.
    let network = Emulated::new(&sizes, critic_parameters);
    let variants = [
        (
            "the critic's input (layer 1's operand)",
            [true, false, false, false, false],
        ),
        ("hidden activations", [false, true, false, false, false]),
        ("W, forward", [false, false, true, false, false]),
        ("all forward operands", [true, true, true, false, false]),
        ("W^T, backward", [false, false, false, true, false]),
        ("deltas, backward", [false, false, false, false, true]),
        ("everywhere the kernel rounds", [true; 5]),
    ]
    .map(|(name, places)| (name, Rounding::new(places)))
    .into_iter()
    .chain([(
        "everywhere but layer 1's forward product",
        Rounding::new([true; 5]).with_exact_first_layer(),
    )])
    .collect::<Vec<_>>();
    let mut errors = vec![Vec::new(); variants.len()];
    for _ in 0..BATCHES {
        let inputs = draw_batch();
        let exact = network.action_gradient(&inputs, input_dim, dims.action_dim, Rounding::NONE);
        for (errors, (_, rounding)) in errors.iter_mut().zip(&variants) {
            let rounded = network.action_gradient(&inputs, input_dim, dims.action_dim, *rounding);
            errors.push(relative_difference_f64(&rounded, &exact));
        }
    }
    println!(
        "dQ/da in f64 with bf16 rounding in one place (relative error vs no rounding, median):"
    );
    println!("| bf16 rounding of | dQ/da relative error |");
    println!("|---|---|");
    for ((name, _), errors) in variants.iter().zip(&mut errors) {
        println!("| {name} | {:.2e} |", median(errors));
    }
}

/// Where the emulated pass rounds to bf16.
#[derive(Clone, Copy)]
struct Rounding {
    /// The first layer's input (the normalised observation, goal and action).
    input: bool,
    /// Hidden activations, as the next layer's operand.
    hidden: bool,
    /// `W` in the forward products.
    forward_weights: bool,
    /// `W^T` in the backward products.
    backward_weights: bool,
    /// The deltas in the backward products.
    backward_deltas: bool,
    /// Layer 1's forward product exact whatever the flags above say (a kernel that keeps the
    /// first layer's forward product in f32).
    exact_first_layer: bool,
}

impl Rounding {
    const NONE: Self = Self::new([false; 5]);

    const fn new(
        [
            input,
            hidden,
            forward_weights,
            backward_weights,
            backward_deltas,
        ]: [bool; 5],
    ) -> Self {
        Self {
            input,
            hidden,
            forward_weights,
            backward_weights,
            backward_deltas,
            exact_first_layer: false,
        }
    }

    const fn with_exact_first_layer(self) -> Self {
        Self {
            exact_first_layer: true,
            ..self
        }
    }
}

/// Round to nearest even at bf16's 8 significant bits (no NaNs or infinities in these values).
fn bf16(value: f64) -> f64 {
    let bits = (value as f32).to_bits();
    let rounded = (bits + 0x7fff + ((bits >> 16) & 1)) & 0xffff_0000;
    f64::from(f32::from_bits(rounded))
}

/// The critic's layers in f64, in the flat layout of `nn` (per layer `W` row-major, then `b`).
struct Emulated {
    sizes: Vec<usize>,
    weights: Vec<Vec<f64>>,
    biases: Vec<Vec<f64>>,
}

impl Emulated {
    fn new(sizes: &[usize], parameters: &[f32]) -> Self {
        let (mut weights, mut biases, mut offset) = (Vec::new(), Vec::new(), 0);
        for pair in sizes.windows(2) {
            let count = pair[0] * pair[1];
            let values = |range: std::ops::Range<usize>| -> Vec<f64> {
                parameters[range].iter().map(|&v| f64::from(v)).collect()
            };
            weights.push(values(offset..offset + count));
            biases.push(values(offset + count..offset + count + pair[1]));
            offset += count + pair[1];
        }
        Self {
            sizes: sizes.to_vec(),
            weights,
            biases,
        }
    }

    /// `d(mean Q)/d(action)` per row, `batch x action_dim`.
    fn action_gradient(
        &self,
        inputs: &[f32],
        input_dim: usize,
        action_dim: usize,
        rounding: Rounding,
    ) -> Vec<f64> {
        let sizes = &self.sizes;
        let layers = sizes.len() - 1;
        let maybe = |round: bool, value: f64| if round { bf16(value) } else { value };
        let mut activations: Vec<Vec<f64>> = vec![inputs.iter().map(|&v| f64::from(v)).collect()];
        for layer in 0..layers {
            let (width_in, width_out) = (sizes[layer], sizes[layer + 1]);
            let input = &activations[layer];
            let mut output = vec![0.0; BATCH * width_out];
            for row in 0..BATCH {
                for j in 0..width_out {
                    let mut sum = 0.0;
                    for i in 0..width_in {
                        let exact = layer == 0 && rounding.exact_first_layer;
                        let round_input = if layer == 0 {
                            rounding.input
                        } else {
                            rounding.hidden
                        };
                        sum += maybe(round_input && !exact, input[row * width_in + i])
                            * maybe(
                                rounding.forward_weights && !exact,
                                self.weights[layer][i * width_out + j],
                            );
                    }
                    let z = sum + self.biases[layer][j];
                    output[row * width_out + j] = if layer + 1 < layers { z.max(0.0) } else { z };
                }
            }
            activations.push(output);
        }
        let mut delta = vec![1.0 / BATCH as f64; BATCH];
        for layer in (0..layers).rev() {
            let (width_in, width_out) = (sizes[layer], sizes[layer + 1]);
            let mut previous = vec![0.0; BATCH * width_in];
            for row in 0..BATCH {
                for i in 0..width_in {
                    let mut sum = 0.0;
                    for j in 0..width_out {
                        sum += maybe(rounding.backward_deltas, delta[row * width_out + j])
                            * maybe(
                                rounding.backward_weights,
                                self.weights[layer][i * width_out + j],
                            );
                    }
                    let active = layer == 0 || activations[layer][row * width_in + i] > 0.0;
                    previous[row * width_in + i] = if active { sum } else { 0.0 };
                }
            }
            delta = previous;
        }
        (0..BATCH)
            .flat_map(|row| {
                let start = row * sizes[0] + input_dim;
                delta[start..start + action_dim].to_vec()
            })
            .collect()
    }
}

fn relative_difference_f64(values: &[f64], reference: &[f64]) -> f64 {
    let (mut difference, mut norm) = (0.0_f64, 0.0_f64);
    for (&value, &expected) in values.iter().zip(reference) {
        difference += (value - expected).powi(2);
        norm += expected.powi(2);
    }
    (difference / norm).sqrt()
}

struct ActorPass {
    q: Vec<f32>,
    action_gradient: Vec<f32>,
    parameter_gradient: Vec<f32>,
}

/// The critic's part of the actor's update: Q, then the gradient of `mean Q` in the parameters
/// and in the action columns.
fn actor_pass(critic: &Mlp, inputs: &[f32], input_dim: usize, action_dim: usize) -> ActorPass {
    let mut workspace = critic.workspace();
    let q = critic.forward(inputs, &mut workspace).to_vec();
    let output_gradient = vec![1.0 / BATCH as f32; BATCH];
    let mut parameter_gradient = vec![0.0; critic.parameter_count()];
    let mut action_gradient = vec![0.0; BATCH * action_dim];
    critic.backward(
        &mut workspace,
        &output_gradient,
        Some(&mut parameter_gradient),
        Some(InputGradient {
            columns: input_dim..input_dim + action_dim,
            values: &mut action_gradient,
        }),
    );
    ActorPass {
        q,
        action_gradient,
        parameter_gradient,
    }
}

fn relative_difference(values: &[f32], reference: &[f32]) -> f64 {
    let (mut difference, mut norm) = (0.0_f64, 0.0_f64);
    for (&value, &expected) in values.iter().zip(reference) {
        difference += (f64::from(value) - f64::from(expected)).powi(2);
        norm += f64::from(expected).powi(2);
    }
    (difference / norm).sqrt()
}

fn median(values: &mut [f64]) -> f64 {
    values.sort_by(f64::total_cmp);
    values[values.len() / 2]
}
