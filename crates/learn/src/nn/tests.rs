//! Forward against the f64 reference, backward against f64 central finite differences.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::reference::{
    ReferenceMlp, central_differences, forward_and_gradients, max_relative_error, to_f64,
};
use super::*;

/// Analytic (f32) gradients must match f64 central differences to this relative error.
pub(crate) const GRADIENT_TOLERANCE: f64 = 1e-3;
/// Below this magnitude a gradient entry is compared absolutely (f32 round-off of the
/// backward pass is ~1e-7 of the largest terms it sums).
pub(crate) const GRADIENT_FLOOR: f64 = 1e-4;

const SIZES: [usize; 4] = [5, 7, 6, 3];
const BATCH: usize = 4;

fn random_values(rng: &mut impl Rng, count: usize, scale: f32) -> Vec<f32> {
    (0..count)
        .map(|_| rng.random_range(-scale..scale))
        .collect()
}

/// A network whose biases are non-zero too, so that their gradients are exercised.
fn test_network(activation: OutputActivation, rng: &mut impl Rng) -> Mlp {
    let mut mlp = Mlp::new(&SIZES, activation, rng).expect("valid sizes");
    let noisy = random_values(rng, mlp.parameter_count(), 0.3);
    for (parameter, noise) in mlp.parameters_mut().iter_mut().zip(noisy) {
        *parameter += noise;
    }
    mlp
}

#[test]
fn forward_matches_naive_f64_reference() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    for activation in [OutputActivation::Identity, OutputActivation::Tanh] {
        let mlp = test_network(activation, &mut rng);
        let input = random_values(&mut rng, BATCH * SIZES[0], 2.0);
        let mut workspace = mlp.workspace();
        let output = mlp.forward(&input, &mut workspace).to_vec();
        let expected = ReferenceMlp::from_mlp(&mlp).forward(&to_f64(&input));
        let error = max_relative_error(&output, &expected, 1e-3);
        assert!(
            error < 1e-5,
            "{activation:?}: forward relative error {error:e}"
        );
    }
}

/// Loss = sum_ij c_ij y_ij, so dLoss/dy = c; compares dLoss/dparameters and dLoss/dinput.
#[test]
fn gradients_match_central_differences() {
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    for activation in [OutputActivation::Identity, OutputActivation::Tanh] {
        let mlp = test_network(activation, &mut rng);
        let input = random_values(&mut rng, BATCH * SIZES[0], 2.0);
        let loss_weights = random_values(&mut rng, BATCH * SIZES[3], 1.0);

        let mut workspace = mlp.workspace();
        let (_, parameter_gradient, input_gradient) =
            forward_and_gradients(&mlp, &mut workspace, &input, &loss_weights);

        let reference = ReferenceMlp::from_mlp(&mlp);
        let input_f64 = to_f64(&input);
        let weights_f64 = to_f64(&loss_weights);
        let loss =
            |output: Vec<f64>| -> f64 { output.iter().zip(&weights_f64).map(|(y, c)| y * c).sum() };
        let numeric_parameters = central_differences(
            |parameters| loss(reference.forward_with(parameters, &input_f64)),
            &reference.parameters,
        );
        let numeric_input = central_differences(
            |probe| loss(reference.forward_with(&reference.parameters, probe)),
            &input_f64,
        );
        let parameter_error =
            max_relative_error(&parameter_gradient, &numeric_parameters, GRADIENT_FLOOR);
        let input_error = max_relative_error(&input_gradient, &numeric_input, GRADIENT_FLOOR);
        println!(
            "{activation:?}: max relative error parameters {parameter_error:.2e}, input {input_error:.2e}"
        );
        assert!(
            parameter_error < GRADIENT_TOLERANCE,
            "{activation:?} parameters: {parameter_error:e}"
        );
        assert!(
            input_error < GRADIENT_TOLERANCE,
            "{activation:?} input: {input_error:e}"
        );

        // Asking for some input columns only gives those columns of the full input gradient,
        // and asking for no parameter gradient leaves the input gradient unchanged.
        let columns = 2..4;
        let mut partial = vec![f32::NAN; BATCH * columns.len()];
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
            .chunks_exact(SIZES[0])
            .flat_map(|row| row[columns.clone()].to_vec())
            .collect();
        assert_eq!(partial, expected);
    }
}

#[test]
fn workspace_survives_batch_size_changes() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mlp = test_network(OutputActivation::Tanh, &mut rng);
    let big = random_values(&mut rng, 9 * SIZES[0], 1.0);
    let mut fresh = mlp.workspace();
    let expected_big = mlp.forward(&big, &mut fresh).to_vec();
    let expected_one = mlp.forward(&big[..SIZES[0]], &mut mlp.workspace()).to_vec();

    let mut reused = mlp.workspace();
    assert_eq!(mlp.forward(&big, &mut reused), expected_big.as_slice());
    assert_eq!(
        mlp.forward(&big[..SIZES[0]], &mut reused),
        expected_one.as_slice()
    );
    assert_eq!(mlp.forward(&big, &mut reused), expected_big.as_slice());
    assert_eq!(reused.batch(), 9);
}

#[test]
fn initialisation_is_glorot_uniform_with_zero_biases() {
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let sizes = [64, 256, 1];
    let mlp = Mlp::new(&sizes, OutputActivation::Identity, &mut rng).expect("valid sizes");
    let mut offset = 0;
    for pair in sizes.windows(2) {
        let (fan_in, fan_out) = (pair[0], pair[1]);
        let limit = (6.0 / (fan_in + fan_out) as f64).sqrt();
        let weights = &mlp.parameters()[offset..offset + fan_in * fan_out];
        let bias =
            &mlp.parameters()[offset + fan_in * fan_out..offset + fan_in * fan_out + fan_out];
        offset += fan_in * fan_out + fan_out;
        assert!(weights.iter().all(|&w| f64::from(w).abs() < limit));
        assert!(bias.iter().all(|&b| b == 0.0));
        // U(-l, l) has variance l^2 / 3.
        let variance =
            weights.iter().map(|&w| f64::from(w).powi(2)).sum::<f64>() / weights.len() as f64;
        let expected = limit * limit / 3.0;
        assert!(
            (variance / expected - 1.0).abs() < 0.1,
            "variance {variance} vs {expected}"
        );
    }
    assert_eq!(offset, mlp.parameter_count());

    // Same seed, same network.
    let again = Mlp::new(
        &sizes,
        OutputActivation::Identity,
        &mut ChaCha8Rng::seed_from_u64(4),
    )
    .expect("valid sizes");
    assert_eq!(again, mlp);
}

#[test]
fn rejects_bad_sizes_and_parameter_lengths() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    assert!(matches!(
        Mlp::new(&[3], OutputActivation::Identity, &mut rng),
        Err(NnError::LayerSizes { .. })
    ));
    assert!(matches!(
        Mlp::new(&[3, 0, 2], OutputActivation::Identity, &mut rng),
        Err(NnError::LayerSizes { .. })
    ));
    let mut mlp = Mlp::new(&[3, 2], OutputActivation::Identity, &mut rng).expect("valid sizes");
    assert_eq!(
        mlp.set_parameters(&[0.0; 7]),
        Err(NnError::Length {
            expected: 8,
            actual: 7
        })
    );
    mlp.set_parameters(&[1.0; 8]).expect("right length");
    assert_eq!(mlp.parameters(), &[1.0; 8]);
}

#[test]
fn all_finite_finds_nan_and_infinity_anywhere() {
    let mut values = vec![1.5_f32; 37];
    assert!(all_finite(&values));
    for position in [0, 15, 16, 31, 32, 36] {
        for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
            let saved = values[position];
            values[position] = bad;
            assert!(!all_finite(&values), "{bad} at {position}");
            values[position] = saved;
        }
    }
    assert!(all_finite(&[]));
}

/// Messages name kernels as configs spell them.
#[test]
fn kernel_names_are_the_config_spellings() {
    for kernel in [
        Kernel::F32,
        Kernel::AmxBf16,
        Kernel::AmxBf16F32FirstLayer,
        Kernel::Avx512Bf16,
        Kernel::Avx512Bf16F32FirstLayer,
    ] {
        let serialised = serde_json::to_value(kernel).expect("a unit variant serialises");
        assert_eq!(serialised.as_str(), Some(kernel.name()));
    }
}
