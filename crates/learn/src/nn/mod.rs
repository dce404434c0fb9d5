//! Hand-written multilayer perceptrons on the `gemm` crate: forward, backward, Adam, polyak.
//!
//! This is the network of baselines' `her/util.py::nn`: dense layers with ReLU between them and
//! no activation after the last one (the caller may ask for `tanh` there, as the actor does).
//! Weights start Glorot-uniform and biases at zero, as `tf.layers.dense` with
//! `xavier_initializer()` does in baselines.
//!
//! # Parameter layout (the invariant every flat buffer here shares)
//! A network with layer sizes `[d_0, d_1, ..., d_L]` keeps all its parameters in one `Vec<f32>`:
//! for each layer `l = 1..=L` in order, first its weight matrix `W_l` of shape `d_{l-1} x d_l`,
//! row-major (the weight from input `i` to unit `j` at `offset_l + i * d_l + j`, the shape of a
//! TF `dense` kernel), then its bias `b_l` (`d_l` values). Gradients, Adam moments and target
//! networks use the same layout, so optimisers and polyak averaging are plain element-wise loops,
//! and the order is that of baselines' `flatten_grads` (kernel, bias, per layer).
//!
//! Batches are row-major `batch x dim` matrices. A layer computes `a_l = f(a_{l-1} W_l + b_l)`.
//!
//! # Kernels
//! Every matrix product runs on one of three kernels, chosen per network ([`Mlp::set_kernel`]):
//! [`Kernel::F32`], the `gemm` crate in f32, or one of two bf16 kernels that multiply bf16
//! operands with f32 accumulation (forward `a W`, and both backward products `a^T delta` and
//! `delta W^T`): [`Kernel::AmxBf16`] on Intel AMX tiles, [`Kernel::Avx512Bf16`] on AVX512-BF16's
//! `vdpbf16ps` (CPUs without tiles). Both read the same operand layouts and share every pass
//! around the products, so they differ only in how f32 sums are ordered. With bf16 the network
//! keeps bf16 packed copies of `W` and `W^T`, refreshed whenever its parameters change (once per
//! optimiser step, through [`ParametersMut`]). A hidden layer's product exists in f32 only 32
//! rows at a time: the one bias + ReLU pass over each block writes the bf16 activation (the next
//! product's operand, and ReLU' for the backward pass) and, in a training workspace, its
//! transpose (the weight gradient's operand). Parameters, gradients, Adam moments, the output
//! layer and losses stay f32.
//!
//! # Backend boundary
//! [`Mlp`] (parameters), [`MlpWorkspace`] (activations of one batch), [`Adam`] and
//! [`polyak_average`] are the whole interface the learning code uses; a GPU backend would
//! provide the same four things with device buffers behind them.

#[allow(unsafe_code)] // AMX detection and the tile kernel (`asm!`), bounds-checked first.
mod amx;
#[allow(unsafe_code)] // AVX-512 detection and the `vdpbf16ps` kernel, bounds-checked first.
mod avx512_bf16;
mod bf16;
#[allow(unsafe_code)] // The one call into the gemm crate's raw-pointer API, bounds-checked first.
mod matmul;
mod optim;
#[cfg(test)]
pub(crate) mod reference;

use std::ops::{Deref, DerefMut, Range};

use rand::Rng;
use serde::{Deserialize, Serialize};

use bf16::{Bf16Packed, Bf16Rows, round_to_bf16};
use matmul::{MatrixView, matmul};
pub use optim::{ADAM_BETA1, ADAM_BETA2, ADAM_EPSILON, Adam, AdamState, polyak_average};

/// Errors for values handed in from outside (configurations, checkpoints).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum NnError {
    /// Fewer than two layer sizes, or a zero size.
    #[error(
        "an MLP needs at least an input and an output size, all non-zero; got layer sizes {sizes:?}"
    )]
    LayerSizes {
        /// The sizes that were asked for.
        sizes: Vec<usize>,
    },
    /// A flat buffer of the wrong length.
    #[error("flat buffer has {actual} values, the network has {expected}")]
    Length {
        /// The network's parameter count.
        expected: usize,
        /// The length handed in.
        actual: usize,
    },
    /// A bf16 kernel was asked for where it cannot run.
    #[error(
        "nn.kernel asks for the {} kernel, which cannot run here: {reason}; use \"auto\" (the fastest kernel this machine has) or \"f32\"",
        kernel.name()
    )]
    KernelUnavailable {
        /// The kernel asked for.
        kernel: Kernel,
        /// What the detection found missing.
        reason: &'static str,
    },
}

/// The matrix-product kernel a network runs on (see the module docs).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Kernel {
    /// f32 products on the `gemm` crate (bit-identical to the code before AMX existed).
    #[default]
    F32,
    /// bf16 products on AMX tiles with f32 accumulation.
    AmxBf16,
    /// [`Kernel::AmxBf16`] but the first layer's forward product in f32 (its input and weights
    /// unrounded): where bf16 rounding moves the critic's action gradient most (`cargo bench
    /// --bench precision`, docs/results.md).
    AmxBf16F32FirstLayer,
    /// bf16 products on AVX512-BF16 (`vdpbf16ps`) with f32 accumulation, for CPUs without AMX.
    Avx512Bf16,
    /// [`Kernel::Avx512Bf16`] with the first layer's forward product in f32, as
    /// [`Kernel::AmxBf16F32FirstLayer`].
    Avx512Bf16F32FirstLayer,
}

/// Which instructions a bf16 kernel's products run on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Bf16Products {
    Amx,
    Avx512,
}

impl Bf16Products {
    /// Whether these instructions can run here (`Err` says why not).
    fn available(self) -> Result<(), &'static str> {
        match self {
            Self::Amx => amx::available(),
            Self::Avx512 => avx512_bf16::available(),
        }
    }

    /// `output = a b`.
    fn matmul(self, output: &mut [f32], a: &Bf16Rows, b: &Bf16Packed) {
        match self {
            Self::Amx => amx::matmul_bf16(output, a, b),
            Self::Avx512 => avx512_bf16::matmul_bf16(output, a, b),
        }
    }

    /// `a b` handed to `finish_rows` 32 rows at a time through `block` (see
    /// `amx::matmul_bf16_blocks`).
    fn matmul_blocks(
        self,
        a: &Bf16Rows,
        b: &Bf16Packed,
        block: &mut [f32],
        finish_rows: impl FnMut(Range<usize>, &mut [f32]),
    ) {
        match self {
            Self::Amx => amx::matmul_bf16_blocks(a, b, block, finish_rows),
            Self::Avx512 => avx512_bf16::matmul_bf16_blocks(a, b, block, finish_rows),
        }
    }
}

impl Kernel {
    /// The name configs and `derived.nn_kernel` spell it with.
    pub fn name(self) -> &'static str {
        match self {
            Self::F32 => "f32",
            Self::AmxBf16 => "amx_bf16",
            Self::AmxBf16F32FirstLayer => "amx_bf16_f32_first_layer",
            Self::Avx512Bf16 => "avx512_bf16",
            Self::Avx512Bf16F32FirstLayer => "avx512_bf16_f32_first_layer",
        }
    }

    /// Whether the products run in bf16 (and need a CPU extension to run).
    pub fn uses_bf16(self) -> bool {
        self != Self::F32
    }

    /// Whether this kernel can run in this process (`Err` says what is missing). The first
    /// call for an AMX kernel makes the Linux tile-data permission request.
    pub fn runs_here(self) -> Result<(), &'static str> {
        self.bf16_products().map_or(Ok(()), Bf16Products::available)
    }

    /// [`Kernel::runs_here`] as the error `nn.kernel` validation reports.
    pub fn check_runs_here(self) -> Result<(), NnError> {
        self.runs_here()
            .map_err(|reason| NnError::KernelUnavailable {
                kernel: self,
                reason,
            })
    }

    fn bf16_products(self) -> Option<Bf16Products> {
        match self {
            Self::F32 => None,
            Self::AmxBf16 | Self::AmxBf16F32FirstLayer => Some(Bf16Products::Amx),
            Self::Avx512Bf16 | Self::Avx512Bf16F32FirstLayer => Some(Bf16Products::Avx512),
        }
    }

    /// Whether the first layer's forward product stays f32 (the `_f32_first_layer` variants).
    fn f32_first_layer(self) -> bool {
        matches!(
            self,
            Self::AmxBf16F32FirstLayer | Self::Avx512Bf16F32FirstLayer
        )
    }
}

/// The configured choice (`nn.kernel`), resolved once at start-up by [`KernelChoice::resolve`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum KernelChoice {
    /// The fastest kernel this CPU and OS allow, each with the first layer's forward product
    /// in f32: [`Kernel::AmxBf16F32FirstLayer`] where AMX runs, else
    /// [`Kernel::Avx512Bf16F32FirstLayer`] where AVX512-BF16 runs, else f32.
    #[default]
    Auto,
    /// Always f32.
    F32,
    /// AMX, an error where unavailable.
    AmxBf16,
    /// AMX with the first layer's forward product in f32, an error where unavailable.
    AmxBf16F32FirstLayer,
    /// AVX512-BF16, an error where unavailable.
    Avx512Bf16,
    /// AVX512-BF16 with the first layer's forward product in f32, an error where unavailable.
    Avx512Bf16F32FirstLayer,
}

/// A resolved [`KernelChoice`]: the kernel, and why `auto` did not pick AMX if it did not.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ResolvedKernel {
    /// What the networks run on.
    pub kernel: Kernel,
    /// Set when `auto` could not use AMX: what was missing (and, where it fell back to f32,
    /// what AVX512-BF16 missed).
    pub fallback_reason: Option<String>,
}

impl KernelChoice {
    /// Detects the kernels' instructions if needed (the first AMX detection makes the Linux
    /// tile-data permission request, so make it before spawning threads).
    pub fn resolve(self) -> Result<ResolvedKernel, NnError> {
        let named = |kernel: Kernel| {
            kernel.check_runs_here().map(|()| ResolvedKernel {
                kernel,
                fallback_reason: None,
            })
        };
        match self {
            Self::F32 => named(Kernel::F32),
            Self::AmxBf16 => named(Kernel::AmxBf16),
            Self::AmxBf16F32FirstLayer => named(Kernel::AmxBf16F32FirstLayer),
            Self::Avx512Bf16 => named(Kernel::Avx512Bf16),
            Self::Avx512Bf16F32FirstLayer => named(Kernel::Avx512Bf16F32FirstLayer),
            // `auto` keeps the first layer's forward product in f32: all-bf16 cost FetchPush's
            // 8-worker recipe final success on AMX (docs/results.md), this variant did not.
            Self::Auto => Ok(match (amx::available(), avx512_bf16::available()) {
                (Ok(()), _) => ResolvedKernel {
                    kernel: Kernel::AmxBf16F32FirstLayer,
                    fallback_reason: None,
                },
                (Err(amx), Ok(())) => ResolvedKernel {
                    kernel: Kernel::Avx512Bf16F32FirstLayer,
                    fallback_reason: Some(format!("AMX is unavailable ({amx})")),
                },
                (Err(amx), Err(avx512)) => ResolvedKernel {
                    kernel: Kernel::F32,
                    fallback_reason: Some(format!(
                        "AMX is unavailable ({amx}), and so is AVX512-BF16 ({avx512})"
                    )),
                },
            }),
        }
    }
}

/// Whether the AMX kernel can run in this process (`Err` says why not).
pub fn amx_available() -> Result<(), &'static str> {
    amx::available()
}

/// Runs `products` products of a `rows x depth` by a `depth x columns` matrix on `kernel`,
/// operands prepared once (for bf16: already converted): what benchmarks time to compare the
/// kernels shape by shape and to find the tile peak. `Err` if the kernel cannot run here.
pub fn kernel_products(
    kernel: Kernel,
    (rows, depth, columns): (usize, usize, usize),
    products: usize,
) -> Result<(), &'static str> {
    let values =
        |count: usize| -> Vec<f32> { (0..count).map(|i| ((i % 17) as f32 - 8.0) / 8.0).collect() };
    let (a, b) = (values(rows * depth), values(depth * columns));
    let mut output = vec![0.0; rows * columns];
    match kernel {
        Kernel::F32 => {
            for _ in 0..products {
                matmul(
                    &mut output,
                    MatrixView::row_major(&a, rows, depth),
                    MatrixView::row_major(&b, depth, columns),
                );
                std::hint::black_box(&mut output);
            }
        }
        Kernel::AmxBf16
        | Kernel::AmxBf16F32FirstLayer
        | Kernel::Avx512Bf16
        | Kernel::Avx512Bf16F32FirstLayer => {
            kernel.runs_here()?;
            let products_on = kernel.bf16_products().expect("a bf16 kernel");
            let mut a_rows = Bf16Rows::default();
            a_rows.fill_from(&a, rows, depth);
            let mut b_packed = Bf16Packed::default();
            b_packed.fill_from(&b, depth, columns);
            for _ in 0..products {
                products_on.matmul(&mut output, &a_rows, &b_packed);
                std::hint::black_box(&mut output);
            }
        }
    }
    Ok(())
}

/// What the last layer applies to `a_{L-1} W_L + b_L`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum OutputActivation {
    /// No activation (the critic's Q-value).
    Identity,
    /// `tanh`, outputs in (-1, 1) (the actor, before scaling by `max_u`).
    Tanh,
}

/// Where one layer's weights and bias sit in the flat buffer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Layer {
    inputs: usize,
    outputs: usize,
    weight_offset: usize,
}

impl Layer {
    fn weights(self) -> Range<usize> {
        self.weight_offset..self.bias_offset()
    }

    fn bias_offset(self) -> usize {
        self.weight_offset + self.inputs * self.outputs
    }

    fn bias(self) -> Range<usize> {
        self.bias_offset()..self.end()
    }

    fn end(self) -> usize {
        self.bias_offset() + self.outputs
    }
}

/// A multilayer perceptron: ReLU hidden layers, a chosen output activation, all parameters in
/// one flat buffer (layout in the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct Mlp {
    sizes: Vec<usize>,
    layers: Vec<Layer>,
    output_activation: OutputActivation,
    parameters: Vec<f32>,
    kernel: Kernel,
    /// With a bf16 kernel, per layer the bf16 copies of the current parameters; empty with
    /// f32.
    packed: Vec<PackedLayer>,
}

/// One layer's weights as the bf16 kernels read them.
#[derive(Debug, Clone, PartialEq)]
struct PackedLayer {
    /// `W` (`inputs x outputs`), for the forward product.
    weights: Bf16Packed,
    /// `W^T` (`outputs x inputs`), for back-propagating the delta.
    transposed: Bf16Packed,
}

/// Mutable access to an [`Mlp`]'s flat parameters; dropping it refreshes the bf16 kernels'
/// copies, so they can never be stale.
#[derive(Debug)]
pub struct ParametersMut<'a> {
    mlp: &'a mut Mlp,
}

impl Deref for ParametersMut<'_> {
    type Target = [f32];

    fn deref(&self) -> &[f32] {
        &self.mlp.parameters
    }
}

impl DerefMut for ParametersMut<'_> {
    fn deref_mut(&mut self) -> &mut [f32] {
        &mut self.mlp.parameters
    }
}

impl Drop for ParametersMut<'_> {
    fn drop(&mut self) {
        self.mlp.repack();
    }
}

/// Which input columns [`Mlp::backward`] should return the loss gradient for.
///
/// The DDPG actor only needs `dQ/da`, the action columns of the critic's input, so the product
/// is restricted to those columns.
#[derive(Debug)]
pub struct InputGradient<'a> {
    /// A range of input columns, within `0..input_dim`.
    pub columns: Range<usize>,
    /// Output: `batch x columns.len()`, row-major.
    pub values: &'a mut [f32],
}

impl Mlp {
    /// A network with layer sizes `[input, hidden..., output]`, Glorot-uniform weights
    /// (`U(-l, l)`, `l = sqrt(6 / (fan_in + fan_out))`) drawn layer by layer, row by row, and zero
    /// biases.
    pub fn new(
        layer_sizes: &[usize],
        output_activation: OutputActivation,
        rng: &mut impl Rng,
    ) -> Result<Self, NnError> {
        if layer_sizes.len() < 2 || layer_sizes.contains(&0) {
            return Err(NnError::LayerSizes {
                sizes: layer_sizes.to_vec(),
            });
        }
        let mut layers = Vec::with_capacity(layer_sizes.len() - 1);
        let mut offset = 0;
        for pair in layer_sizes.windows(2) {
            let layer = Layer {
                inputs: pair[0],
                outputs: pair[1],
                weight_offset: offset,
            };
            offset = layer.end();
            layers.push(layer);
        }
        let mut parameters = vec![0.0; offset];
        for layer in &layers {
            let limit = (6.0 / (layer.inputs + layer.outputs) as f64).sqrt() as f32;
            for weight in &mut parameters[layer.weights()] {
                *weight = rng.random_range(-limit..limit);
            }
        }
        Ok(Self {
            sizes: layer_sizes.to_vec(),
            layers,
            output_activation,
            parameters,
            kernel: Kernel::F32,
            packed: Vec::new(),
        })
    }

    /// The kernel this network's products run on ([`Kernel::F32`] unless set).
    pub fn kernel(&self) -> Kernel {
        self.kernel
    }

    /// Switches kernels; the parameters stay as they are. Fails, changing nothing, when a
    /// kernel is asked for where it cannot run.
    pub fn set_kernel(&mut self, kernel: Kernel) -> Result<(), NnError> {
        kernel.check_runs_here()?;
        self.kernel = kernel;
        self.repack();
        Ok(())
    }

    /// Rebuilds the bf16 copies from the parameters (nothing with f32).
    fn repack(&mut self) {
        match self.kernel.bf16_products() {
            None => self.packed.clear(),
            Some(_) => {
                self.packed.resize_with(self.layers.len(), || PackedLayer {
                    weights: Bf16Packed::default(),
                    transposed: Bf16Packed::default(),
                });
                for (layer, packed) in self.layers.iter().zip(&mut self.packed) {
                    let weights = &self.parameters[layer.weights()];
                    packed
                        .weights
                        .fill_from(weights, layer.inputs, layer.outputs);
                    packed
                        .transposed
                        .fill_from_transpose(weights, layer.outputs, layer.inputs);
                }
            }
        }
    }

    /// `[input, hidden..., output]`.
    pub fn layer_sizes(&self) -> &[usize] {
        &self.sizes
    }

    /// Width of an input row.
    pub fn input_dim(&self) -> usize {
        self.sizes[0]
    }

    /// Width of an output row.
    pub fn output_dim(&self) -> usize {
        self.sizes[self.sizes.len() - 1]
    }

    /// The last layer's activation.
    pub fn output_activation(&self) -> OutputActivation {
        self.output_activation
    }

    /// Length of the flat parameter buffer (and of gradients and Adam moments).
    pub fn parameter_count(&self) -> usize {
        self.parameters.len()
    }

    /// The flat parameters, in the layout of the module docs.
    pub fn parameters(&self) -> &[f32] {
        &self.parameters
    }

    /// The flat parameters, for optimisers and polyak averaging (`&mut mlp.parameters_mut()`
    /// is a `&mut [f32]`); the kernel's copies are refreshed when the guard drops.
    pub fn parameters_mut(&mut self) -> ParametersMut<'_> {
        ParametersMut { mlp: self }
    }

    /// Replaces all parameters, e.g. from a checkpoint.
    pub fn set_parameters(&mut self, values: &[f32]) -> Result<(), NnError> {
        if values.len() != self.parameters.len() {
            return Err(NnError::Length {
                expected: self.parameters.len(),
                actual: values.len(),
            });
        }
        self.parameters.copy_from_slice(values);
        self.repack();
        Ok(())
    }

    /// A workspace sized for this network (it grows to the largest batch it sees).
    pub fn workspace(&self) -> MlpWorkspace {
        MlpWorkspace {
            sizes: self.sizes.clone(),
            batch: 0,
            activations: vec![Vec::new(); self.sizes.len()],
            delta: Vec::new(),
            delta_previous: Vec::new(),
            forward_done: false,
            records_weight_operands: true,
            bf16: Bf16Buffers::default(),
        }
    }

    /// A workspace for forward passes that no weight gradient follows (target networks,
    /// acting, a critic differentiated only in its input). With bf16 its forward passes skip
    /// the transposed activations only weight gradients read; [`Mlp::backward`] still works on
    /// it, building them then. With f32 it is [`Mlp::workspace`].
    pub fn inference_workspace(&self) -> MlpWorkspace {
        MlpWorkspace {
            records_weight_operands: false,
            ..self.workspace()
        }
    }

    /// Runs `input` (`batch x input_dim`, batch inferred) through the network, keeping every
    /// layer's activations in `workspace` for [`Mlp::backward`]; returns the `batch x output_dim`
    /// output.
    ///
    /// # Panics
    /// If `input.len()` is not a multiple of `input_dim` or `workspace` belongs to a network of
    /// other sizes.
    pub fn forward<'w>(&self, input: &[f32], workspace: &'w mut MlpWorkspace) -> &'w [f32] {
        let input_dim = self.input_dim();
        assert!(
            input.len().is_multiple_of(input_dim),
            "MLP input of {} values is not a whole number of rows of {input_dim}",
            input.len()
        );
        workspace
            .input_mut(input.len() / input_dim)
            .copy_from_slice(input);
        self.forward_prepared(workspace)
    }

    /// As [`Mlp::forward`], on the input already written through [`MlpWorkspace::input_mut`]
    /// (saves a copy when the caller assembles the input, e.g. the critic's `[obs, goal, action]`).
    ///
    /// # Panics
    /// If `workspace` belongs to a network of other sizes.
    pub fn forward_prepared<'w>(&self, workspace: &'w mut MlpWorkspace) -> &'w [f32] {
        self.check_workspace(workspace);
        if let Some(products) = self.kernel.bf16_products() {
            return self.forward_bf16(products, workspace);
        }
        let batch = workspace.batch;
        let last = self.layers.len() - 1;
        for (index, &layer) in self.layers.iter().enumerate() {
            let (before, after) = workspace.activations.split_at_mut(index + 1);
            let input = &before[index][..batch * layer.inputs];
            let output = &mut after[0][..batch * layer.outputs];
            matmul(
                output,
                MatrixView::row_major(input, batch, layer.inputs),
                MatrixView::row_major(
                    &self.parameters[layer.weights()],
                    layer.inputs,
                    layer.outputs,
                ),
            );
            let bias = &self.parameters[layer.bias()];
            if index < last {
                add_bias_relu(output, bias);
            } else {
                match self.output_activation {
                    OutputActivation::Identity => add_bias(output, bias),
                    OutputActivation::Tanh => add_bias_tanh(output, bias),
                }
            }
        }
        workspace.forward_done = true;
        workspace.output()
    }

    /// Back-propagates `output_gradient` (dLoss/dOutput, `batch x output_dim`) through the
    /// activations of the last forward pass in `workspace`.
    ///
    /// Writes dLoss/dParameters into `parameter_gradient` (overwriting; same layout as the
    /// parameters) and, if asked, dLoss/dInput for some input columns. With neither, it does
    /// nothing.
    ///
    /// # Panics
    /// If `workspace` holds no forward pass of this network, or a buffer has the wrong length.
    pub fn backward(
        &self,
        workspace: &mut MlpWorkspace,
        output_gradient: &[f32],
        mut parameter_gradient: Option<&mut [f32]>,
        input_gradient: Option<InputGradient<'_>>,
    ) {
        self.check_workspace(workspace);
        assert!(
            workspace.forward_done,
            "MLP backward without a forward pass on the workspace's current input"
        );
        let batch = workspace.batch;
        assert_eq!(
            output_gradient.len(),
            batch * self.output_dim(),
            "MLP backward: output gradient length"
        );
        if let Some(gradient) = parameter_gradient.as_deref() {
            assert_eq!(
                gradient.len(),
                self.parameters.len(),
                "MLP backward: parameter gradient length"
            );
        }
        if let Some(wanted) = &input_gradient {
            assert!(
                wanted.columns.start < wanted.columns.end && wanted.columns.end <= self.input_dim(),
                "MLP backward: input gradient columns {:?} outside 0..{}",
                wanted.columns,
                self.input_dim()
            );
            assert_eq!(
                wanted.values.len(),
                batch * wanted.columns.len(),
                "MLP backward: input gradient length"
            );
        }
        if parameter_gradient.is_none() && input_gradient.is_none() {
            return;
        }
        if let Some(products) = self.kernel.bf16_products() {
            self.backward_bf16(
                products,
                workspace,
                output_gradient,
                parameter_gradient,
                input_gradient,
            );
            return;
        }

        let MlpWorkspace {
            activations,
            delta,
            delta_previous,
            ..
        } = workspace;
        let last = self.layers.len() - 1;

        output_delta(
            self.output_activation,
            &activations[last + 1][..batch * self.output_dim()],
            output_gradient,
            &mut delta[..batch * self.output_dim()],
        );

        let mut input_gradient = input_gradient;
        for index in (0..=last).rev() {
            let layer = self.layers[index];
            let input = &activations[index][..batch * layer.inputs];
            let layer_delta = &delta[..batch * layer.outputs];
            let weights = &self.parameters[layer.weights()];

            if let Some(gradient) = parameter_gradient.as_deref_mut() {
                // dW = a_{l-1}^T delta, db = column sums of delta.
                let (weight_gradient, rest) =
                    gradient[layer.weight_offset..].split_at_mut(layer.inputs * layer.outputs);
                matmul(
                    weight_gradient,
                    MatrixView::row_major(input, batch, layer.inputs).transpose(),
                    MatrixView::row_major(layer_delta, batch, layer.outputs),
                );
                column_sums(&mut rest[..layer.outputs], layer_delta, layer.outputs);
            }

            if index > 0 {
                // delta_{l-1} = (delta_l W_l^T) * relu'(z_{l-1}); relu' from the stored output.
                let previous = &mut delta_previous[..batch * layer.inputs];
                matmul(
                    previous,
                    MatrixView::row_major(layer_delta, batch, layer.outputs),
                    MatrixView::row_major(weights, layer.inputs, layer.outputs).transpose(),
                );
                mask_by_positive(previous, input);
                std::mem::swap(delta, delta_previous);
            } else if let Some(wanted) = input_gradient.take() {
                // Only rows `columns` of W_1 touch the wanted input columns.
                let columns = wanted.columns;
                let rows = &weights[columns.start * layer.outputs..columns.end * layer.outputs];
                matmul(
                    wanted.values,
                    MatrixView::row_major(layer_delta, batch, layer.outputs),
                    MatrixView::row_major(rows, columns.len(), layer.outputs).transpose(),
                );
            }
        }
    }

    /// [`Mlp::forward_prepared`] on a bf16 kernel. Hidden layers' products are handed out 32
    /// rows at a time and never stored whole in f32: the one pass over each block adds the bias,
    /// applies ReLU and writes the bf16 forms later products read (the next layer's input and,
    /// for a training workspace, the transpose the weight gradient reads).
    fn forward_bf16<'w>(
        &self,
        products: Bf16Products,
        workspace: &'w mut MlpWorkspace,
    ) -> &'w [f32] {
        let batch = workspace.batch;
        let last = self.layers.len() - 1;
        let records_transposes = workspace.records_weight_operands;
        let MlpWorkspace {
            activations, bf16, ..
        } = workspace;
        let Bf16Buffers {
            activations: bf16_activations,
            transposed,
            block,
            ..
        } = bf16;
        bf16_activations.resize_with(self.layers.len(), Bf16Rows::default);
        transposed.resize_with(self.layers.len(), Bf16Rows::default);
        let widest = self.sizes.iter().copied().max().unwrap_or(0);
        grow(block, 2 * bf16::TILE_ROWS * widest);
        let f32_first_layer = self.kernel.f32_first_layer();
        if !f32_first_layer {
            bf16_activations[0].fill_from(
                &activations[0][..batch * self.input_dim()],
                batch,
                self.input_dim(),
            );
        }
        for (index, (&layer, packed)) in self.layers.iter().zip(&self.packed).enumerate() {
            let (before, after) = bf16_activations.split_at_mut(index + 1);
            let bias = &self.parameters[layer.bias()];
            // The first layer's product in f32, from the unrounded input and weights, into
            // the (otherwise unused) f32 activation buffer of its output.
            let f32_product = f32_first_layer && index == 0;
            if f32_product {
                let (input, output) = activations.split_at_mut(1);
                matmul(
                    &mut output[0][..batch * layer.outputs],
                    MatrixView::row_major(&input[0][..batch * layer.inputs], batch, layer.inputs),
                    MatrixView::row_major(
                        &self.parameters[layer.weights()],
                        layer.inputs,
                        layer.outputs,
                    ),
                );
            }
            if index < last {
                let stride = layer.outputs.next_multiple_of(bf16::TILE_DEPTH);
                let next_input = after[0].rows_mut(batch, layer.outputs);
                let mut next_transposed = if records_transposes {
                    let buffer = &mut transposed[index + 1];
                    buffer.rows_mut(layer.outputs, batch);
                    Some(buffer)
                } else {
                    None
                };
                let mut finish_rows = |rows: Range<usize>, values: &mut [f32]| {
                    let rounded = &mut next_input[rows.start * stride..rows.end * stride];
                    add_bias_relu_with_bf16(values, bias, rounded, stride);
                    if let Some(buffer) = next_transposed.as_deref_mut() {
                        buffer.write_transposed_rows(rows.start, values);
                    }
                };
                if f32_product {
                    // The same pass over the same 32-row blocks as the tile kernel hands out.
                    let product = &mut activations[1][..batch * layer.outputs];
                    for (block_index, values) in product
                        .chunks_mut(bf16::TILE_ROWS * layer.outputs)
                        .enumerate()
                    {
                        let start = block_index * bf16::TILE_ROWS;
                        finish_rows(start..start + values.len() / layer.outputs, values);
                    }
                } else {
                    products.matmul_blocks(&before[index], &packed.weights, block, finish_rows);
                }
            } else {
                let output = &mut activations[index + 1][..batch * layer.outputs];
                if !f32_product {
                    products.matmul(output, &before[index], &packed.weights);
                }
                match self.output_activation {
                    OutputActivation::Identity => add_bias(output, bias),
                    OutputActivation::Tanh => add_bias_tanh(output, bias),
                }
            }
        }
        bf16.transposes_recorded = records_transposes;
        workspace.forward_done = true;
        workspace.output()
    }

    /// [`Mlp::backward`] on a bf16 kernel, after its checks. As in the forward pass, the
    /// hidden deltas exist in f32 only 32 rows at a time: the pass over each block applies
    /// ReLU' (from the bf16 activations), writes the two bf16 layouts the next products read
    /// and adds the block's rows into the bias gradient.
    fn backward_bf16(
        &self,
        products: Bf16Products,
        workspace: &mut MlpWorkspace,
        output_gradient: &[f32],
        mut parameter_gradient: Option<&mut [f32]>,
        mut input_gradient: Option<InputGradient<'_>>,
    ) {
        let batch = workspace.batch;
        let MlpWorkspace {
            activations,
            delta,
            delta_previous,
            bf16,
            ..
        } = workspace;
        let last = self.layers.len() - 1;
        output_delta(
            self.output_activation,
            &activations[last + 1][..batch * self.output_dim()],
            output_gradient,
            &mut delta[..batch * self.output_dim()],
        );
        // The delta in bf16, as the weight gradient's B operand and as the A operand of
        // `delta W^T`: written here for the last layer, then by each product's row pass.
        let wants_parameters = parameter_gradient.is_some();
        {
            let layer_delta = &delta[..batch * self.output_dim()];
            if wants_parameters {
                bf16.delta_packed
                    .fill_from(layer_delta, batch, self.output_dim());
            }
            bf16.delta_rows
                .fill_from(layer_delta, batch, self.output_dim());
            if let Some(gradient) = parameter_gradient.as_deref_mut() {
                let layer = self.layers[last];
                column_sums(&mut gradient[layer.bias()], layer_delta, layer.outputs);
            }
        }
        for index in (0..=last).rev() {
            let layer = self.layers[index];
            let packed = &self.packed[index];
            if let Some(gradient) = parameter_gradient.as_deref_mut() {
                let weight_gradient = &mut gradient[layer.weights()];
                let Bf16Buffers {
                    activations: bf16_activations,
                    transposed,
                    input_transposed,
                    delta_packed,
                    transposes_recorded,
                    ..
                } = &mut *bf16;
                // `a^T`: the network input's from f32; a hidden layer's as the forward pass
                // wrote it, or (after a forward on an inference workspace) from its bf16 rows.
                let operand = if index == 0 {
                    let input = &activations[0][..batch * layer.inputs];
                    input_transposed.fill_from_transpose(input, layer.inputs, batch);
                    &*input_transposed
                } else if *transposes_recorded {
                    &transposed[index]
                } else {
                    input_transposed.fill_transposed_from(&bf16_activations[index]);
                    &*input_transposed
                };
                products.matmul(weight_gradient, operand, delta_packed);
            }
            if index > 0 {
                // delta_{l-1} = (delta_l W_l^T) * relu'(z_{l-1}); on each finished block of rows,
                // the mask, the two bf16 forms the next layer down reads and its bias gradient.
                let width = layer.inputs;
                let stride = width.next_multiple_of(bf16::TILE_DEPTH);
                if wants_parameters {
                    bf16.next_delta_packed.prepare(batch, width);
                }
                let mut bias_gradient = parameter_gradient.as_deref_mut().map(|gradient| {
                    let sums = &mut gradient[self.layers[index - 1].bias()];
                    sums.fill(0.0);
                    sums
                });
                let Bf16Buffers {
                    activations: bf16_activations,
                    delta_rows,
                    next_delta_rows,
                    next_delta_packed,
                    block,
                    ..
                } = &mut *bf16;
                let input = bf16_activations[index].data();
                let next_rows = next_delta_rows.rows_mut(batch, width);
                products.matmul_blocks(delta_rows, &packed.transposed, block, |rows, values| {
                    let input_rows =
                        input[rows.start * stride..rows.end * stride].chunks_exact(stride);
                    let out_rows =
                        next_rows[rows.start * stride..rows.end * stride].chunks_exact_mut(stride);
                    for ((row, input_row), out_row) in
                        values.chunks_exact_mut(width).zip(input_rows).zip(out_rows)
                    {
                        mask_by_positive_bf16(row, &input_row[..width]);
                        for (out, &x) in out_row.iter_mut().zip(&*row) {
                            *out = round_to_bf16(x);
                        }
                        if let Some(sums) = bias_gradient.as_deref_mut() {
                            for (sum, &x) in sums.iter_mut().zip(&*row) {
                                *sum += x;
                            }
                        }
                    }
                    if wants_parameters {
                        next_delta_packed.write_rows(rows.start, values);
                    }
                });
                std::mem::swap(&mut bf16.delta_rows, &mut bf16.next_delta_rows);
                std::mem::swap(&mut bf16.delta_packed, &mut bf16.next_delta_packed);
            } else if let Some(wanted) = input_gradient.take() {
                // The whole input gradient costs little more than some of its columns (the
                // tile is 16 columns wide anyway); then keep the wanted ones.
                let full = &mut delta_previous[..batch * layer.inputs];
                products.matmul(full, &bf16.delta_rows, &packed.transposed);
                let width = wanted.columns.len();
                for (out, row) in wanted
                    .values
                    .chunks_exact_mut(width)
                    .zip(full.chunks_exact(layer.inputs))
                {
                    out.copy_from_slice(&row[wanted.columns.clone()]);
                }
            }
        }
    }

    fn check_workspace(&self, workspace: &MlpWorkspace) {
        assert_eq!(
            workspace.sizes, self.sizes,
            "MLP workspace built for other layer sizes"
        );
    }
}

/// The activations of one batch through one network shape, kept for the backward pass.
///
/// Buffers grow to the largest batch seen and are never shrunk, so after warm-up neither
/// forward nor backward allocates.
#[derive(Debug, Clone)]
pub struct MlpWorkspace {
    sizes: Vec<usize>,
    batch: usize,
    /// `activations[0]` is the input, `activations[l]` the output of layer `l` after its
    /// activation; only the first `batch * sizes[l]` values are meaningful. With bf16 only the
    /// input and the output are written (hidden layers live in `bf16`).
    activations: Vec<Vec<f32>>,
    /// Back-propagation scratch, each at least `batch * max(sizes)`.
    delta: Vec<f32>,
    delta_previous: Vec<f32>,
    /// Whether `activations` hold a forward pass of the current input.
    forward_done: bool,
    /// Whether bf16 forward passes also write the transposed activations the weight gradients
    /// read (true unless made by [`Mlp::inference_workspace`]).
    records_weight_operands: bool,
    /// The bf16 kernels' operands (empty with f32).
    bf16: Bf16Buffers,
}

/// bf16 operands of one batch for the bf16 kernels; they grow like the f32 buffers.
#[derive(Debug, Clone, Default)]
struct Bf16Buffers {
    /// `activations[l]` is the input of layer `l + 1`, as written by the previous pass.
    activations: Vec<Bf16Rows>,
    /// `transposed[l]` is `a^T` of layer `l`'s input (depth = batch), written by the forward
    /// pass of a training workspace for `l >= 1`.
    transposed: Vec<Bf16Rows>,
    /// Whether `transposed` belongs to the last forward pass.
    transposes_recorded: bool,
    /// `a^T` of the network input, or of a hidden layer's input where the forward pass did not
    /// record it.
    input_transposed: Bf16Rows,
    /// One block of 32 rows of a product the kernel hands out block by block.
    block: Vec<f32>,
    /// The layer's delta as the weight gradient's B operand (depth = batch).
    delta_packed: Bf16Packed,
    /// The layer's delta as the A operand of `delta W^T`.
    delta_rows: Bf16Rows,
    /// The next layer down's delta, being written while the current one is read.
    next_delta_packed: Bf16Packed,
    next_delta_rows: Bf16Rows,
}

impl MlpWorkspace {
    /// Sets the batch size and returns the `batch x input_dim` input buffer to fill before
    /// [`Mlp::forward_prepared`]. Its previous contents are unspecified.
    pub fn input_mut(&mut self, batch: usize) -> &mut [f32] {
        self.batch = batch;
        self.forward_done = false;
        let widest = self.sizes.iter().copied().max().unwrap_or(0);
        for (buffer, &width) in self.activations.iter_mut().zip(&self.sizes) {
            grow(buffer, batch * width);
        }
        grow(&mut self.delta, batch * widest);
        grow(&mut self.delta_previous, batch * widest);
        &mut self.activations[0][..batch * self.sizes[0]]
    }

    /// Rows in the current batch.
    pub fn batch(&self) -> usize {
        self.batch
    }

    /// The network output of the last forward pass, `batch x output_dim`.
    pub fn output(&self) -> &[f32] {
        let last = self.sizes.len() - 1;
        &self.activations[last][..self.batch * self.sizes[last]]
    }
}

fn grow(buffer: &mut Vec<f32>, length: usize) {
    if buffer.len() < length {
        buffer.resize(length, 0.0);
    }
}

/// `x = max(x + b, 0)` row by row, written so that NaN propagates (a diverged network must show
/// up in the loss, not be silenced by the ReLU).
fn add_bias_relu(matrix: &mut [f32], bias: &[f32]) {
    for row in matrix.chunks_exact_mut(bias.len()) {
        for (x, &b) in row.iter_mut().zip(bias) {
            let z = *x + b;
            *x = if z < 0.0 { 0.0 } else { z };
        }
    }
}

/// [`add_bias_relu`] that also writes the result, rounded to bf16, into `rounded` (rows
/// `stride` apart): the next product's A operand, in the same pass.
fn add_bias_relu_with_bf16(matrix: &mut [f32], bias: &[f32], rounded: &mut [u16], stride: usize) {
    for (row, rounded_row) in matrix
        .chunks_exact_mut(bias.len())
        .zip(rounded.chunks_exact_mut(stride))
    {
        for ((x, &b), out) in row.iter_mut().zip(bias).zip(rounded_row.iter_mut()) {
            let z = *x + b;
            *x = if z < 0.0 { 0.0 } else { z };
            *out = round_to_bf16(*x);
        }
    }
}

/// delta = dLoss/d(pre-activation) of the last layer, from dLoss/dOutput and the output.
fn output_delta(
    activation: OutputActivation,
    output: &[f32],
    output_gradient: &[f32],
    delta: &mut [f32],
) {
    match activation {
        OutputActivation::Identity => delta.copy_from_slice(output_gradient),
        OutputActivation::Tanh => {
            // d tanh(z)/dz = 1 - tanh(z)^2, from the stored output.
            for ((d, &g), &y) in delta.iter_mut().zip(output_gradient).zip(output) {
                *d = g * (1.0 - y * y);
            }
        }
    }
}

fn add_bias(matrix: &mut [f32], bias: &[f32]) {
    for row in matrix.chunks_exact_mut(bias.len()) {
        for (x, &b) in row.iter_mut().zip(bias) {
            *x += b;
        }
    }
}

fn add_bias_tanh(matrix: &mut [f32], bias: &[f32]) {
    for row in matrix.chunks_exact_mut(bias.len()) {
        for (x, &b) in row.iter_mut().zip(bias) {
            *x = (*x + b).tanh();
        }
    }
}

/// Zeroes `gradient` where the ReLU output `activation` is not positive (ReLU'(0) = 0, as TF).
fn mask_by_positive(gradient: &mut [f32], activation: &[f32]) {
    for (g, &a) in gradient.iter_mut().zip(activation) {
        *g = if a > 0.0 { *g } else { 0.0 };
    }
}

/// [`mask_by_positive`] with the activation in bf16 bits: positive means sign clear, not zero
/// and not NaN (+inf included), as `a > 0.0` on the f32. A ReLU output that is positive in f32
/// is positive in bf16 unless below 2^-134, where bf16 rounds it to zero.
fn mask_by_positive_bf16(gradient: &mut [f32], activation: &[u16]) {
    for (g, &a) in gradient.iter_mut().zip(activation) {
        let positive = a != 0 && a <= 0x7f80;
        *g = if positive { *g } else { 0.0 };
    }
}

/// `sums[j] = sum_i matrix[i][j]` for a row-major matrix with `columns` columns.
fn column_sums(sums: &mut [f32], matrix: &[f32], columns: usize) {
    let mut rows = matrix.chunks_exact(columns);
    match rows.next() {
        Some(first) => sums.copy_from_slice(first),
        None => {
            sums.fill(0.0);
            return;
        }
    }
    for row in rows {
        for (sum, &x) in sums.iter_mut().zip(row) {
            *sum += x;
        }
    }
}

/// True when no value is NaN or infinite. `x * 0` is 0 for finite `x` and NaN otherwise, and
/// lane-wise sums of those vectorise where an early-exit loop would not.
pub fn all_finite(values: &[f32]) -> bool {
    const LANES: usize = 16;
    let mut lanes = [0.0_f32; LANES];
    let mut chunks = values.chunks_exact(LANES);
    for chunk in &mut chunks {
        for (lane, &x) in lanes.iter_mut().zip(chunk) {
            *lane += x * 0.0;
        }
    }
    let tail_finite = chunks.remainder().iter().all(|x| x.is_finite());
    tail_finite && lanes.iter().all(|lane| *lane == 0.0)
}

#[cfg(test)]
mod bf16_tests;
#[cfg(test)]
mod tests;
