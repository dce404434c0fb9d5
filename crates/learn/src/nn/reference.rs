//! Test-only f64 reference for gradient checks: a naive MLP forward that re-derives the
//! parameter layout from the module docs (it shares no code with [`super::Mlp`]) and central
//! finite differences.

use super::{InputGradient, Mlp, MlpWorkspace, OutputActivation};

/// An f64 copy of an [`Mlp`]'s weights with a naive, loop-by-loop forward pass.
#[derive(Debug, Clone)]
pub(crate) struct ReferenceMlp {
    pub(crate) sizes: Vec<usize>,
    pub(crate) output_activation: OutputActivation,
    pub(crate) parameters: Vec<f64>,
}

impl ReferenceMlp {
    pub(crate) fn from_mlp(mlp: &Mlp) -> Self {
        Self {
            sizes: mlp.layer_sizes().to_vec(),
            output_activation: mlp.output_activation(),
            parameters: mlp.parameters().iter().map(|&p| f64::from(p)).collect(),
        }
    }

    /// Output rows for `input` (`batch x sizes[0]`), evaluated with `parameters`.
    pub(crate) fn forward_with(&self, parameters: &[f64], input: &[f64]) -> Vec<f64> {
        let input_dim = self.sizes[0];
        let batch = input.len() / input_dim;
        let layer_count = self.sizes.len() - 1;
        let mut current = input.to_vec();
        let mut offset = 0;
        for layer in 0..layer_count {
            let (fan_in, fan_out) = (self.sizes[layer], self.sizes[layer + 1]);
            let weights = &parameters[offset..offset + fan_in * fan_out];
            let bias = &parameters[offset + fan_in * fan_out..offset + fan_in * fan_out + fan_out];
            offset += fan_in * fan_out + fan_out;
            let mut next = vec![0.0; batch * fan_out];
            for row in 0..batch {
                for unit in 0..fan_out {
                    let mut z = bias[unit];
                    for i in 0..fan_in {
                        z += current[row * fan_in + i] * weights[i * fan_out + unit];
                    }
                    next[row * fan_out + unit] = if layer + 1 < layer_count {
                        z.max(0.0)
                    } else {
                        match self.output_activation {
                            OutputActivation::Identity => z,
                            OutputActivation::Tanh => z.tanh(),
                        }
                    };
                }
            }
            current = next;
        }
        assert_eq!(
            offset,
            parameters.len(),
            "reference layout covers all parameters"
        );
        current
    }

    pub(crate) fn forward(&self, input: &[f64]) -> Vec<f64> {
        self.forward_with(&self.parameters, input)
    }
}

/// Step for central differences: small enough that the O(h^2) error is ~1e-10, large enough that
/// f64 round-off (~1e-16 / h) stays far below it.
pub(crate) const FINITE_DIFFERENCE_STEP: f64 = 1e-5;

/// `d loss / d x_j` by central differences, for every `j`.
pub(crate) fn central_differences(mut loss: impl FnMut(&[f64]) -> f64, x: &[f64]) -> Vec<f64> {
    let mut probe = x.to_vec();
    (0..x.len())
        .map(|j| {
            probe[j] = x[j] + FINITE_DIFFERENCE_STEP;
            let up = loss(&probe);
            probe[j] = x[j] - FINITE_DIFFERENCE_STEP;
            let down = loss(&probe);
            probe[j] = x[j];
            (up - down) / (2.0 * FINITE_DIFFERENCE_STEP)
        })
        .collect()
}

/// `max_j |analytic_j - numeric_j| / max(|numeric_j|, floor)`: relative error, with an absolute
/// floor so that entries that are (near) zero are compared absolutely.
pub(crate) fn max_relative_error(analytic: &[f32], numeric: &[f64], floor: f64) -> f64 {
    assert_eq!(analytic.len(), numeric.len());
    analytic
        .iter()
        .zip(numeric)
        .map(|(&a, &n)| (f64::from(a) - n).abs() / n.abs().max(floor))
        .fold(0.0, f64::max)
}

pub(crate) fn to_f64(values: &[f32]) -> Vec<f64> {
    values.iter().map(|&v| f64::from(v)).collect()
}

/// One forward and one backward pass of `input` on `workspace` for the loss `sum c y` with
/// `c = loss_weights`: the output, dLoss/dparameters and dLoss/dinput (every input column).
pub(crate) fn forward_and_gradients(
    mlp: &Mlp,
    workspace: &mut MlpWorkspace,
    input: &[f32],
    loss_weights: &[f32],
) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
    let output = mlp.forward(input, workspace).to_vec();
    let mut parameter_gradient = vec![f32::NAN; mlp.parameter_count()];
    let mut input_gradient = vec![f32::NAN; input.len()];
    mlp.backward(
        workspace,
        loss_weights,
        Some(&mut parameter_gradient),
        Some(InputGradient {
            columns: 0..mlp.input_dim(),
            values: &mut input_gradient,
        }),
    );
    (output, parameter_gradient, input_gradient)
}
