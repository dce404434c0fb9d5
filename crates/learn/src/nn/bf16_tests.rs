//! The bf16 kernels (AMX tiles and AVX512-BF16) against f64 references. Each test runs on every
//! bf16 kernel this machine has and says which it skips and why (CI runs on AMX machines; AMD
//! Zen 4 and later run the AVX512-BF16 kernel).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::bf16::{Bf16Packed, Bf16Rows, through_bf16};
use super::reference::{ReferenceMlp, central_differences, forward_and_gradients, to_f64};
use super::*;

/// Those of `kernels` that run here; prints why the calling test skips the others.
fn runnable(test: &str, kernels: &[Kernel]) -> Vec<Kernel> {
    kernels
        .iter()
        .copied()
        .filter(|kernel| match kernel.runs_here() {
            Ok(()) => true,
            Err(reason) => {
                println!("{test}: skipping {}: {reason}", kernel.name());
                false
            }
        })
        .collect()
}

/// The all-bf16 kernels, one per instruction set.
const ALL_BF16: [Kernel; 2] = [Kernel::AmxBf16, Kernel::Avx512Bf16];
/// The kernels keeping the first layer's forward product in f32, beside their all-bf16 twins.
const F32_FIRST_LAYER: [(Kernel, Kernel); 2] = [
    (Kernel::AmxBf16F32FirstLayer, Kernel::AmxBf16),
    (Kernel::Avx512Bf16F32FirstLayer, Kernel::Avx512Bf16),
];

fn random_values(rng: &mut impl Rng, count: usize) -> Vec<f32> {
    (0..count).map(|_| rng.random_range(-2.0..2.0)).collect()
}

/// `max |c - exact| / sum_k |a b|` over the output, where `exact` is the f64 product of the
/// bf16-rounded operands: what is left is the kernel's f32 accumulation alone.
fn product_error(
    output: &[f32],
    a: &[f32],
    b: &[f32],
    (rows, depth, columns): (usize, usize, usize),
) -> f64 {
    let a: Vec<f64> = a.iter().map(|&x| f64::from(through_bf16(x))).collect();
    let b: Vec<f64> = b.iter().map(|&x| f64::from(through_bf16(x))).collect();
    let mut worst = 0.0_f64;
    for i in 0..rows {
        for j in 0..columns {
            let (mut exact, mut magnitude) = (0.0, 0.0);
            for k in 0..depth {
                let term = a[i * depth + k] * b[k * columns + j];
                exact += term;
                magnitude += term.abs();
            }
            let error = (f64::from(output[i * columns + j]) - exact).abs();
            worst = worst.max(error / magnitude.max(1e-30));
        }
    }
    worst
}

/// Every operand layout the MLP uses, on ragged shapes: A from rows and from a transpose, B
/// from rows and from a transpose.
#[test]
fn kernel_matches_f64_product_of_the_rounded_operands_on_ragged_shapes() {
    let test = "kernel_matches_f64_product_of_the_rounded_operands_on_ragged_shapes";
    for kernel in runnable(test, &ALL_BF16) {
        product_matches_f64_on_ragged_shapes(kernel);
    }
}

fn product_matches_f64_on_ragged_shapes(kernel: Kernel) {
    let products = kernel.bf16_products().expect("a bf16 kernel");
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let widths = [1, 4, 28, 33, 256];
    let mut worst = 0.0_f64;
    for rows in [1, 17, 256, 2048] {
        for depth in widths {
            for columns in widths {
                let a = random_values(&mut rng, rows * depth);
                let b = random_values(&mut rng, depth * columns);
                let a_transposed: Vec<f32> = (0..depth * rows)
                    .map(|index| a[(index % rows) * depth + index / rows])
                    .collect();
                let b_transposed: Vec<f32> = (0..columns * depth)
                    .map(|index| b[(index % depth) * columns + index / depth])
                    .collect();
                let mut a_rows = Bf16Rows::default();
                a_rows.fill_from(&a, rows, depth);
                let mut a_from_transpose = Bf16Rows::default();
                a_from_transpose.fill_from_transpose(&a_transposed, rows, depth);
                let mut b_packed = Bf16Packed::default();
                b_packed.fill_from(&b, depth, columns);
                let mut b_from_transpose = Bf16Packed::default();
                b_from_transpose.fill_from_transpose(&b_transposed, depth, columns);

                let mut output = vec![f32::NAN; rows * columns];
                products.matmul(&mut output, &a_rows, &b_packed);
                let error = product_error(&output, &a, &b, (rows, depth, columns));
                assert!(
                    error < 1e-6,
                    "{rows} x {depth} x {columns}: relative error {error:e}"
                );
                worst = worst.max(error);
                let mut again = vec![f32::NAN; rows * columns];
                products.matmul(&mut again, &a_from_transpose, &b_from_transpose);
                assert_eq!(
                    again, output,
                    "{rows} x {depth} x {columns}: transposed operands"
                );
            }
        }
    }
    println!(
        "{}: worst error relative to sum |a b|: {worst:.2e}",
        kernel.name()
    );
}

/// A network with non-zero biases, on `kernel`.
fn network_on(kernel: Kernel, sizes: &[usize], activation: OutputActivation, seed: u64) -> Mlp {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut mlp = Mlp::new(sizes, activation, &mut rng).expect("valid sizes");
    let noise: Vec<f32> = (0..mlp.parameter_count())
        .map(|_| rng.random_range(-0.1..0.1))
        .collect();
    for (parameter, noise) in mlp.parameters_mut().iter_mut().zip(noise) {
        *parameter += noise;
    }
    mlp.set_kernel(kernel).expect("kernel runs here");
    mlp
}

/// `||x - y|| / ||y||`.
fn norm_relative_error(x: &[f32], y: &[f64]) -> f64 {
    assert_eq!(x.len(), y.len());
    let difference: f64 = x
        .iter()
        .zip(y)
        .map(|(&x, &y)| (f64::from(x) - y).powi(2))
        .sum();
    let norm: f64 = y.iter().map(|y| y * y).sum();
    (difference / norm).sqrt()
}

/// bf16 keeps 8 significant bits (relative rounding <= 2^-9 ~ 2e-3); over a few layers of
/// products of rounded operands the error stays below ~4 units of that, in norm.
const BF16_TOLERANCE: f64 = 1e-2;

#[test]
fn bf16_network_gradients_match_central_differences() {
    let kernels = runnable(
        "bf16_network_gradients_match_central_differences",
        &[
            Kernel::AmxBf16,
            Kernel::AmxBf16F32FirstLayer,
            Kernel::Avx512Bf16,
            Kernel::Avx512Bf16F32FirstLayer,
        ],
    );
    let sizes = [28, 33, 17, 4];
    let batch = 17;
    let cases = [OutputActivation::Identity, OutputActivation::Tanh]
        .into_iter()
        .flat_map(|activation| kernels.iter().map(move |&kernel| (activation, kernel)));
    for (activation, kernel) in cases {
        let mlp = network_on(kernel, &sizes, activation, 21);
        let mut rng = ChaCha8Rng::seed_from_u64(22);
        let input = random_values(&mut rng, batch * sizes[0]);
        let loss_weights = random_values(&mut rng, batch * sizes[3]);

        let mut workspace = mlp.workspace();
        let (output, parameter_gradient, input_gradient) =
            forward_and_gradients(&mlp, &mut workspace, &input, &loss_weights);

        let reference = ReferenceMlp::from_mlp(&mlp);
        let input_f64 = to_f64(&input);
        let weights_f64 = to_f64(&loss_weights);
        let loss =
            |output: Vec<f64>| -> f64 { output.iter().zip(&weights_f64).map(|(y, c)| y * c).sum() };
        let output_error = norm_relative_error(&output, &reference.forward(&input_f64));
        let numeric_parameters = central_differences(
            |parameters| loss(reference.forward_with(parameters, &input_f64)),
            &reference.parameters,
        );
        let numeric_input = central_differences(
            |probe| loss(reference.forward_with(&reference.parameters, probe)),
            &input_f64,
        );
        let parameter_error = norm_relative_error(&parameter_gradient, &numeric_parameters);
        let input_error = norm_relative_error(&input_gradient, &numeric_input);
        println!(
            "{activation:?} {kernel:?}: norm-relative error output {output_error:.2e}, parameters {parameter_error:.2e}, input {input_error:.2e}"
        );
        for (what, error) in [
            ("output", output_error),
            ("parameter gradient", parameter_error),
            ("input gradient", input_error),
        ] {
            assert!(
                error < BF16_TOLERANCE,
                "{activation:?} {kernel:?} {what}: {error:e}"
            );
        }

        // Some input columns only: exactly those columns of the full input gradient.
        let columns = 24..28;
        let mut partial = vec![f32::NAN; batch * columns.len()];
        mlp.backward(
            &mut workspace,
            &loss_weights,
            None,
            Some(InputGradient {
                columns: columns.clone(),
                values: &mut partial,
            }),
        );
        let expected: Vec<f32> = input_gradient
            .chunks_exact(sizes[0])
            .flat_map(|row| row[columns.clone()].to_vec())
            .collect();
        assert_eq!(partial, expected);
    }
}

/// The bf16 copies follow every way parameters change: the guard of `parameters_mut`,
/// `set_parameters`, and switching kernels back and forth.
#[test]
fn packed_weights_follow_parameter_changes() {
    for kernel in runnable("packed_weights_follow_parameter_changes", &ALL_BF16) {
        packed_weights_follow_parameter_changes_on(kernel);
    }
}

fn packed_weights_follow_parameter_changes_on(kernel: Kernel) {
    let sizes = [5, 40, 3];
    let mut mlp = network_on(kernel, &sizes, OutputActivation::Identity, 31);
    let mut rng = ChaCha8Rng::seed_from_u64(32);
    let input = random_values(&mut rng, 9 * sizes[0]);
    let before = mlp.forward(&input, &mut mlp.workspace()).to_vec();
    for parameter in mlp.parameters_mut().iter_mut() {
        *parameter *= -0.5;
    }
    let after = mlp.forward(&input, &mut mlp.workspace()).to_vec();
    let mut fresh = Mlp::new(&sizes, OutputActivation::Identity, &mut rng).expect("valid sizes");
    fresh.set_kernel(kernel).expect("kernel runs here");
    fresh.set_parameters(mlp.parameters()).expect("same sizes");
    assert_eq!(
        fresh.forward(&input, &mut fresh.workspace()),
        after.as_slice()
    );
    assert_ne!(before, after);

    let mut f32_copy = mlp.clone();
    f32_copy.set_kernel(Kernel::F32).expect("f32 always runs");
    let f32_output = f32_copy.forward(&input, &mut f32_copy.workspace()).to_vec();
    let f32_f64 = to_f64(&f32_output);
    assert!(norm_relative_error(&after, &f32_f64) < BF16_TOLERANCE);
    f32_copy.set_kernel(kernel).expect("kernel runs here");
    assert_eq!(f32_copy, mlp);
}

/// `auto` picks AMX, else AVX512-BF16, else f32 (each bf16 kernel in its f32-first-layer
/// variant) and says why it passed over AMX; a kernel named explicitly resolves to itself or to
/// an error naming it and what is missing.
#[test]
fn kernel_choice_resolves_to_what_can_run() {
    assert_eq!(
        KernelChoice::F32.resolve(),
        Ok(ResolvedKernel {
            kernel: Kernel::F32,
            fallback_reason: None
        })
    );
    let auto = KernelChoice::Auto.resolve().expect("auto always resolves");
    let (amx, avx512) = (amx::available(), avx512_bf16::available());
    let expected = match (amx, avx512) {
        (Ok(()), _) => Kernel::AmxBf16F32FirstLayer,
        (Err(_), Ok(())) => Kernel::Avx512Bf16F32FirstLayer,
        (Err(_), Err(_)) => Kernel::F32,
    };
    assert_eq!(auto.kernel, expected);
    let reason = auto.fallback_reason.clone().unwrap_or_default();
    match amx {
        Ok(()) => assert_eq!(auto.fallback_reason, None),
        Err(missing) => assert!(reason.contains(missing), "{reason}"),
    }
    if let (Err(_), Err(missing)) = (amx, avx512) {
        assert!(reason.contains(missing), "{reason}");
    }
    for (choice, kernel, available) in [
        (KernelChoice::AmxBf16, Kernel::AmxBf16, amx),
        (
            KernelChoice::AmxBf16F32FirstLayer,
            Kernel::AmxBf16F32FirstLayer,
            amx,
        ),
        (KernelChoice::Avx512Bf16, Kernel::Avx512Bf16, avx512),
        (
            KernelChoice::Avx512Bf16F32FirstLayer,
            Kernel::Avx512Bf16F32FirstLayer,
            avx512,
        ),
    ] {
        let expected = match available {
            Ok(()) => Ok(ResolvedKernel {
                kernel,
                fallback_reason: None,
            }),
            Err(reason) => Err(NnError::KernelUnavailable { kernel, reason }),
        };
        assert_eq!(choice.resolve(), expected, "{choice:?}");
        assert_eq!(kernel.runs_here(), available, "{kernel:?}");
    }
}

/// The bf16 network's arithmetic in f64: every operand rounded to bf16 where the kernel rounds
/// it, products and sums exact. Against it only the kernel's f32 accumulation differs, so a
/// wrong row, column or block in any pass shows as an error far above that.
struct Bf16Emulation {
    output: Vec<f64>,
    parameter_gradient: Vec<f64>,
    input_gradient: Vec<f64>,
}

fn emulate_bf16_network(
    mlp: &Mlp,
    input: &[f32],
    output_gradient: &[f32],
    batch: usize,
) -> Bf16Emulation {
    let round = |x: f64| f64::from(through_bf16(x as f32));
    let parameters = mlp.parameters();
    let last = mlp.layers.len() - 1;
    // activations[l] is layer l's input (f32 values, as stored by the kernel's passes).
    let mut activations: Vec<Vec<f64>> = vec![to_f64(input)];
    for (index, layer) in mlp.layers.iter().enumerate() {
        let a = &activations[index];
        let weights = &parameters[layer.weights()];
        let bias = &parameters[layer.bias()];
        let mut out = vec![0.0; batch * layer.outputs];
        for row in 0..batch {
            for unit in 0..layer.outputs {
                let mut z: f64 = (0..layer.inputs)
                    .map(|k| {
                        round(a[row * layer.inputs + k])
                            * f64::from(through_bf16(weights[k * layer.outputs + unit]))
                    })
                    .sum();
                z += f64::from(bias[unit]);
                out[row * layer.outputs + unit] = if index < last {
                    z.max(0.0)
                } else if mlp.output_activation == OutputActivation::Tanh {
                    z.tanh()
                } else {
                    z
                };
            }
        }
        activations.push(out);
    }
    let output = activations[last + 1].clone();
    let mut delta: Vec<f64> = output
        .iter()
        .zip(output_gradient)
        .map(|(&y, &g)| match mlp.output_activation {
            OutputActivation::Tanh => f64::from(g) * (1.0 - y * y),
            OutputActivation::Identity => f64::from(g),
        })
        .collect();
    let mut parameter_gradient = vec![0.0; mlp.parameter_count()];
    let mut input_gradient = Vec::new();
    for index in (0..=last).rev() {
        let layer = mlp.layers[index];
        let a = &activations[index];
        let weights = &parameters[layer.weights()];
        for k in 0..layer.inputs {
            for unit in 0..layer.outputs {
                parameter_gradient[layer.weight_offset + k * layer.outputs + unit] = (0..batch)
                    .map(|row| {
                        round(a[row * layer.inputs + k]) * round(delta[row * layer.outputs + unit])
                    })
                    .sum();
            }
        }
        for unit in 0..layer.outputs {
            parameter_gradient[layer.bias_offset() + unit] = (0..batch)
                .map(|row| delta[row * layer.outputs + unit])
                .sum();
        }
        let mut previous = vec![0.0; batch * layer.inputs];
        for row in 0..batch {
            for k in 0..layer.inputs {
                let back: f64 = (0..layer.outputs)
                    .map(|unit| {
                        round(delta[row * layer.outputs + unit])
                            * f64::from(through_bf16(weights[k * layer.outputs + unit]))
                    })
                    .sum();
                let active = index == 0 || a[row * layer.inputs + k] > 0.0;
                previous[row * layer.inputs + k] = if active { back } else { 0.0 };
            }
        }
        if index == 0 {
            input_gradient = previous;
        } else {
            delta = previous;
        }
    }
    Bf16Emulation {
        output,
        parameter_gradient,
        input_gradient,
    }
}

/// Batches of several 32-row blocks (and ragged last blocks) through the block-wise passes
/// match the network's arithmetic emulated in f64, and an inference workspace, which builds
/// the weight gradients' transposed operands in the backward pass instead of the forward, gives
/// the training workspace's results bit for bit.
#[test]
fn block_wise_passes_match_the_emulated_bf16_network_and_inference_workspaces() {
    let test = "block_wise_passes_match_the_emulated_bf16_network_and_inference_workspaces";
    for kernel in runnable(test, &ALL_BF16) {
        block_wise_passes_match_the_emulation_on(kernel);
    }
}

fn block_wise_passes_match_the_emulation_on(kernel: Kernel) {
    let sizes = [28, 70, 33, 4];
    for batch in [1, 31, 32, 33, 70, 257] {
        let mlp = network_on(kernel, &sizes, OutputActivation::Tanh, 41);
        let mut rng = ChaCha8Rng::seed_from_u64(42 + batch as u64);
        let input = random_values(&mut rng, batch * sizes[0]);
        let loss_weights = random_values(&mut rng, batch * sizes[3]);
        let gradients = |mut workspace: MlpWorkspace| {
            forward_and_gradients(&mlp, &mut workspace, &input, &loss_weights)
        };
        let training = gradients(mlp.workspace());
        let inference = gradients(mlp.inference_workspace());
        assert_eq!(training, inference, "{kernel:?} batch {batch}");
        let emulated = emulate_bf16_network(&mlp, &input, &loss_weights, batch);
        for (what, amx, exact) in [
            ("output", &training.0, &emulated.output),
            (
                "parameter gradient",
                &training.1,
                &emulated.parameter_gradient,
            ),
            ("input gradient", &training.2, &emulated.input_gradient),
        ] {
            let error = norm_relative_error(amx, exact);
            assert!(error < 1e-6, "{kernel:?} batch {batch} {what}: {error:e}");
        }
    }
}

/// With `AmxBf16F32FirstLayer` the first layer's output is the f32 kernel's, bit for bit (the
/// same product of unrounded operands), and the layers after it run on the tiles: the outputs
/// differ from both other kernels' by no more than bf16 allows. Ragged batches exercise the
/// last, partial block of rows.
#[test]
fn f32_first_layer_matches_the_f32_kernel_there_and_bf16_after() {
    for (mixed_kernel, bf16_kernel) in F32_FIRST_LAYER {
        match mixed_kernel.runs_here() {
            Ok(()) => f32_first_layer_matches_on(mixed_kernel, bf16_kernel),
            Err(reason) => println!("skipping {}: {reason}", mixed_kernel.name()),
        }
    }
}

fn f32_first_layer_matches_on(mixed_kernel: Kernel, bf16_kernel: Kernel) {
    let sizes = [28, 256, 33, 4];
    for batch in [1, 17, 33, 256] {
        let mut rng = ChaCha8Rng::seed_from_u64(40 + batch as u64);
        let input = random_values(&mut rng, batch * sizes[0]);
        let f32_network = network_on(Kernel::F32, &sizes, OutputActivation::Identity, 41);
        let mut mixed = f32_network.clone();
        mixed.set_kernel(mixed_kernel).expect("kernel runs here");
        let mut bf16 = f32_network.clone();
        bf16.set_kernel(bf16_kernel).expect("kernel runs here");

        let mut f32_workspace = f32_network.workspace();
        let f32_output = f32_network.forward(&input, &mut f32_workspace).to_vec();
        let mut mixed_workspace = mixed.workspace();
        let mixed_output = mixed.forward(&input, &mut mixed_workspace).to_vec();
        let hidden = batch * sizes[1];
        assert_eq!(
            mixed_workspace.activations[1][..hidden],
            f32_workspace.activations[1][..hidden],
            "batch {batch}: the first layer's activations are the f32 kernel's"
        );
        let mut bf16_workspace = bf16.workspace();
        let bf16_output = bf16.forward(&input, &mut bf16_workspace).to_vec();
        let reference: Vec<f64> = f32_output.iter().map(|&y| f64::from(y)).collect();
        let mixed_error = norm_relative_error(&mixed_output, &reference);
        let bf16_error = norm_relative_error(&bf16_output, &reference);
        assert!(
            mixed_error < BF16_TOLERANCE,
            "batch {batch}: {mixed_error:e}"
        );
        assert_ne!(
            mixed_output, bf16_output,
            "batch {batch}: the first layer is not bf16"
        );
        println!(
            "batch {batch}: output error vs f32, f32 first layer {mixed_error:.2e}, all bf16 {bf16_error:.2e}"
        );
    }
}
