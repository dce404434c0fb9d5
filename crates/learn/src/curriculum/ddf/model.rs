//! The dynamical distance function as a classifier: an MLP on `[s_i, s_j]` (both normalised
//! with frozen copies of the agent's normalisers) giving one logit per distance bin, trained
//! with softmax cross-entropy (paper, section 3.2 and appendix A.1). A state is an observation,
//! optionally followed by its achieved goal ([`StateNormalizer`]).

use crate::nn::{Adam, AdamState, Kernel, Mlp, MlpWorkspace, NnError, OutputActivation};
use crate::normalizer::{Normalizer, NormalizerState};
use rand::Rng;

/// Normalises DDF states: rows of `observation` or `[observation, achieved_goal]`, each part
/// with the agent's statistics for it (the goal normaliser for the achieved goal, as the agent
/// normalises goals). Frozen copies, so one classifier always sees one scale.
#[derive(Clone, Debug)]
pub struct StateNormalizer {
    pub observation: Normalizer,
    /// Present when states end with the achieved goal.
    pub achieved_goal: Option<Normalizer>,
}

impl StateNormalizer {
    /// Values per state.
    pub fn dim(&self) -> usize {
        self.observation.dim() + self.achieved_goal.as_ref().map_or(0, Normalizer::dim)
    }

    /// Normalises `states` (`n x dim()`) into columns `first_column..first_column + dim()` of
    /// `out`, an `n x out_width` row-major matrix.
    fn normalize_into_columns(
        &self,
        states: &[f32],
        out: &mut [f32],
        out_width: usize,
        first_column: usize,
    ) {
        let (dim, observation_dim) = (self.dim(), self.observation.dim());
        for (state, out_row) in states
            .chunks_exact(dim)
            .zip(out.chunks_exact_mut(out_width))
        {
            let out_state = &mut out_row[first_column..first_column + dim];
            let (observation, achieved_goal) = state.split_at(observation_dim);
            let (out_observation, out_achieved_goal) = out_state.split_at_mut(observation_dim);
            self.observation.normalize_row(observation, out_observation);
            if let Some(normalizer) = &self.achieved_goal {
                normalizer.normalize_row(achieved_goal, out_achieved_goal);
            }
        }
    }
}

pub struct DistanceClassifier {
    network: Mlp,
    optimizer: Adam,
    workspace: MlpWorkspace,
    /// The agent's statistics when this classifier was trained; inputs are always normalised
    /// with them so training and prediction see the same scale.
    normalizer: StateNormalizer,
    state_dim: usize,
    bins: usize,
    input: Vec<f32>,
    output_gradient: Vec<f32>,
    gradient: Vec<f32>,
    /// The second half of a batch when a step is split over two threads.
    second: Half,
}

/// Buffers for the half of a batch that a second thread computes.
struct Half {
    workspace: MlpWorkspace,
    output_gradient: Vec<f32>,
    gradient: Vec<f32>,
}

impl DistanceClassifier {
    /// A fresh classifier of states of `normalizer.dim()` values.
    pub fn new(
        bins: usize,
        hidden: &[usize],
        learning_rate: f32,
        normalizer: StateNormalizer,
        rng: &mut impl Rng,
    ) -> Self {
        let state_dim = normalizer.dim();
        let mut sizes = vec![2 * state_dim];
        sizes.extend_from_slice(hidden);
        sizes.push(bins);
        let network = Mlp::new(&sizes, OutputActivation::Identity, rng).expect("validated sizes");
        Self {
            optimizer: Adam::new(network.parameter_count(), learning_rate),
            workspace: network.workspace(),
            gradient: vec![0.0; network.parameter_count()],
            second: Half {
                workspace: network.workspace(),
                output_gradient: Vec::new(),
                gradient: vec![0.0; network.parameter_count()],
            },
            network,
            normalizer,
            state_dim,
            bins,
            input: Vec::new(),
            output_gradient: Vec::new(),
        }
    }

    /// Runs the network's products on `kernel`.
    pub fn set_kernel(&mut self, kernel: Kernel) -> Result<(), NnError> {
        self.network.set_kernel(kernel)
    }

    /// Replaces the normaliser (same layout) for a warm-started retrain.
    pub fn set_normalizer(&mut self, normalizer: StateNormalizer) {
        assert_eq!(normalizer.dim(), self.state_dim, "same state layout");
        self.normalizer = normalizer;
    }

    /// Writes the normalised input rows `[s_i, s_j]` for `firsts` and `seconds` (`n x state_dim`).
    fn write_input(&mut self, firsts: &[f32], seconds: &[f32]) {
        assert_eq!(firsts.len(), seconds.len());
        assert_eq!(firsts.len() % self.state_dim, 0, "whole states");
        let width = 2 * self.state_dim;
        self.input.resize(firsts.len() * 2, 0.0);
        self.normalizer
            .normalize_into_columns(firsts, &mut self.input, width, 0);
        self.normalizer
            .normalize_into_columns(seconds, &mut self.input, width, self.state_dim);
    }

    /// One Adam step of cross-entropy on the pairs `(firsts[i], seconds[i])` with `labels[i]`;
    /// returns the mean loss before the step. With `parallel`, the two halves of the batch run
    /// on two threads and their gradients are averaged (the same gradient up to float rounding,
    /// and deterministic).
    pub fn train_step(
        &mut self,
        firsts: &[f32],
        seconds: &[f32],
        labels: &[usize],
        parallel: bool,
    ) -> f32 {
        self.write_input(firsts, seconds);
        let batch = labels.len();
        let split = if parallel && batch >= 2 {
            batch / 2
        } else {
            batch
        };
        let width = 2 * self.state_dim;
        let (input_first, input_second) = self.input.split_at(split * width);
        let (labels_first, labels_second) = labels.split_at(split);
        let bins = self.bins;
        let network = &self.network;
        let half = |input: &[f32],
                    labels: &[usize],
                    workspace: &mut MlpWorkspace,
                    output_gradient: &mut Vec<f32>,
                    gradient: &mut [f32]| {
            let logits = network.forward(input, workspace);
            output_gradient.resize(labels.len() * bins, 0.0);
            let loss = softmax_cross_entropy(logits, labels, bins, output_gradient);
            network.backward(workspace, output_gradient, Some(gradient), None);
            loss
        };
        let Half {
            workspace: second_workspace,
            output_gradient: second_output,
            gradient: second_gradient,
        } = &mut self.second;
        let (first_workspace, first_output, first_gradient) = (
            &mut self.workspace,
            &mut self.output_gradient,
            &mut self.gradient,
        );
        let mut first_half = || {
            half(
                input_first,
                labels_first,
                first_workspace,
                first_output,
                first_gradient,
            )
        };
        let loss = if split == batch {
            first_half()
        } else {
            let (first_loss, second_loss) = rayon::join(first_half, || {
                half(
                    input_second,
                    labels_second,
                    second_workspace,
                    second_output,
                    second_gradient,
                )
            });
            // Each half's gradient is a mean over its rows; weight them by their sizes.
            let (weight_first, weight_second) = (
                split as f32 / batch as f32,
                (batch - split) as f32 / batch as f32,
            );
            for (g, &h) in first_gradient.iter_mut().zip(second_gradient.iter()) {
                *g = weight_first * *g + weight_second * h;
            }
            weight_first * first_loss + weight_second * second_loss
        };
        self.optimizer
            .step(&mut self.network.parameters_mut(), &self.gradient);
        loss
    }

    /// The most likely bin of each pair into `bins_out`.
    pub fn predict(&mut self, firsts: &[f32], seconds: &[f32], bins_out: &mut Vec<usize>) {
        self.write_input(firsts, seconds);
        let logits = self.network.forward(&self.input, &mut self.workspace);
        bins_out.clear();
        bins_out.extend(logits.chunks_exact(self.bins).map(|row| {
            row.iter()
                .enumerate()
                .fold((0, f32::NEG_INFINITY), |best, (k, &z)| {
                    if z > best.1 { (k, z) } else { best }
                })
                .0
        }));
    }

    /// The predicted distribution over bins of each pair (softmax of the logits), `bins` values
    /// a pair, into `probabilities_out`.
    pub fn predict_distribution(
        &mut self,
        firsts: &[f32],
        seconds: &[f32],
        probabilities_out: &mut Vec<f32>,
    ) {
        self.write_input(firsts, seconds);
        let logits = self.network.forward(&self.input, &mut self.workspace);
        probabilities_out.clear();
        for row in logits.chunks_exact(self.bins) {
            let max = row.iter().copied().fold(f32::NEG_INFINITY, f32::max);
            let start = probabilities_out.len();
            probabilities_out.extend(row.iter().map(|&z| (z - max).exp()));
            let total: f32 = probabilities_out[start..].iter().sum();
            for p in &mut probabilities_out[start..] {
                *p /= total;
            }
        }
    }

    pub fn parameters(&self) -> &[f32] {
        self.network.parameters()
    }

    pub fn optimizer_state(&self) -> &AdamState {
        self.optimizer.state()
    }

    pub fn normalizer(&self) -> &StateNormalizer {
        &self.normalizer
    }

    /// Restores weights, optimiser and normalisers from a checkpoint; the achieved-goal state
    /// must be present exactly when this classifier's states have achieved goals.
    pub fn restore(
        &mut self,
        parameters: &[f32],
        optimizer: AdamState,
        observation: NormalizerState,
        achieved_goal: Option<NormalizerState>,
    ) -> Result<(), String> {
        // The layout first: a layout mismatch also shows up as a parameter count mismatch,
        // which would hide its cause.
        match (&self.normalizer.achieved_goal, &achieved_goal) {
            (Some(_), Some(_)) | (None, None) => {}
            (Some(_), None) => {
                return Err(
                    "the checkpoint's DDF takes observation-only states but this run's config has \
                     ddf.state = \"observation_and_achieved_goal\": the checkpoint was written \
                     before ddf.state existed, and this version cannot resume it; start the run \
                     again (with ddf.state = \"observation\" to train as it did)"
                        .into(),
                );
            }
            (None, Some(_)) => {
                return Err(
                    "the checkpoint's DDF takes observation + achieved-goal states but \
                            this run's config has ddf.state = \"observation\""
                        .into(),
                );
            }
        }
        self.network
            .set_parameters(parameters)
            .map_err(|e| e.to_string())?;
        self.optimizer
            .set_state(optimizer)
            .map_err(|e| e.to_string())?;
        self.normalizer
            .observation
            .restore(observation)
            .map_err(|e| e.to_string())?;
        if let (Some(normalizer), Some(state)) = (&mut self.normalizer.achieved_goal, achieved_goal)
        {
            normalizer.restore(state).map_err(|e| e.to_string())?;
        }
        Ok(())
    }

    pub fn parameters_are_finite(&self) -> bool {
        crate::nn::all_finite(self.network.parameters())
    }
}

/// Mean softmax cross-entropy of `logits` (`batch x bins`) against `labels`, and its gradient
/// with respect to the logits, `(softmax - onehot) / batch`, into `gradient`.
pub fn softmax_cross_entropy(
    logits: &[f32],
    labels: &[usize],
    bins: usize,
    gradient: &mut [f32],
) -> f32 {
    let scale = 1.0 / labels.len() as f32;
    let mut loss = 0.0f64;
    for ((row, gradient), &label) in logits
        .chunks_exact(bins)
        .zip(gradient.chunks_exact_mut(bins))
        .zip(labels)
    {
        // Shift by the row maximum so exp never overflows.
        let max = row.iter().copied().fold(f32::NEG_INFINITY, f32::max);
        let mut total = 0.0f32;
        for (g, &z) in gradient.iter_mut().zip(row) {
            *g = (z - max).exp();
            total += *g;
        }
        loss += f64::from(max + total.ln() - row[label]);
        for g in gradient.iter_mut() {
            *g *= scale / total;
        }
        gradient[label] -= scale;
    }
    (loss / labels.len() as f64) as f32
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn observation_only(dim: usize) -> StateNormalizer {
        StateNormalizer {
            observation: Normalizer::new(dim),
            achieved_goal: None,
        }
    }

    #[test]
    fn cross_entropy_gradient_matches_central_differences() {
        let logits = [0.3f32, -1.2, 2.0, 0.1, 0.0, 0.5, -0.7, 1.1, 4.0];
        let labels = [2, 0, 1];
        let mut gradient = [0.0f32; 9];
        let loss = softmax_cross_entropy(&logits, &labels, 3, &mut gradient);
        // Hand value: the mean over rows of logsumexp(row) - row[label], in f64.
        let expected = logits
            .chunks_exact(3)
            .zip(labels)
            .map(|(row, label)| {
                row.iter().map(|&z| f64::from(z).exp()).sum::<f64>().ln() - f64::from(row[label])
            })
            .sum::<f64>()
            / 3.0;
        assert!(
            (f64::from(loss) - expected).abs() < 1e-6,
            "loss {loss} vs {expected}"
        );
        let mut scratch = [0.0f32; 9];
        for i in 0..9 {
            let step = 1e-2f32;
            let (mut plus, mut minus) = (logits, logits);
            plus[i] += step;
            minus[i] -= step;
            let numeric = (softmax_cross_entropy(&plus, &labels, 3, &mut scratch)
                - softmax_cross_entropy(&minus, &labels, 3, &mut scratch))
                / (2.0 * step);
            assert!(
                (numeric - gradient[i]).abs() < 1e-3,
                "logit {i}: numeric {numeric} analytic {}",
                gradient[i]
            );
        }
        for row in gradient.chunks_exact(3) {
            assert!(
                row.iter().sum::<f32>().abs() < 1e-6,
                "softmax minus one-hot sums to zero"
            );
        }
    }

    #[test]
    fn a_split_batch_gives_the_full_batch_gradient() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        let make = |rng: &mut rand_chacha::ChaCha8Rng| {
            DistanceClassifier::new(4, &[16], 1e-2, observation_only(3), rng)
        };
        let mut whole = make(&mut rng.clone());
        let mut split = make(&mut rng);
        let firsts: Vec<f32> = (0..30).map(|i| (i % 5) as f32 * 0.3).collect();
        let seconds: Vec<f32> = (0..30).map(|i| (i % 7) as f32 * 0.2).collect();
        let labels = [0, 1, 2, 3, 1, 2, 0, 3, 2, 1];
        for _ in 0..3 {
            let whole_loss = whole.train_step(&firsts, &seconds, &labels, false);
            let split_loss = split.train_step(&firsts, &seconds, &labels, true);
            assert!(
                (whole_loss - split_loss).abs() < 1e-5,
                "{whole_loss} vs {split_loss}"
            );
        }
        for (a, b) in whole.parameters().iter().zip(split.parameters()) {
            assert!((a - b).abs() < 1e-4, "parameters drifted: {a} vs {b}");
        }
    }

    #[test]
    fn training_fits_a_fixed_batch() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut classifier = DistanceClassifier::new(4, &[16], 1e-2, observation_only(3), &mut rng);
        let firsts: Vec<f32> = (0..24).map(|i| (i % 5) as f32 * 0.3).collect();
        let seconds: Vec<f32> = (0..24).map(|i| (i % 7) as f32 * 0.2).collect();
        let labels = [0, 1, 2, 3, 1, 2, 0, 3];
        let first_loss = classifier.train_step(&firsts, &seconds, &labels, false);
        let mut loss = first_loss;
        for _ in 0..200 {
            loss = classifier.train_step(&firsts, &seconds, &labels, false);
        }
        assert!(
            first_loss > 1.0 && loss < 0.1,
            "loss {first_loss} -> {loss}"
        );
        let mut predicted = Vec::new();
        classifier.predict(&firsts, &seconds, &mut predicted);
        assert_eq!(predicted, labels);
    }

    #[test]
    fn restoring_a_checkpoint_of_the_other_state_layout_names_ddf_state() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let observation_only_classifier =
            DistanceClassifier::new(4, &[8], 1e-2, observation_only(3), &mut rng);
        let with_goal = || StateNormalizer {
            observation: Normalizer::new(3),
            achieved_goal: Some(Normalizer::new(2)),
        };
        let mut classifier = DistanceClassifier::new(4, &[8], 1e-2, with_goal(), &mut rng);
        let error = classifier
            .restore(
                observation_only_classifier.parameters(),
                observation_only_classifier.optimizer_state().clone(),
                observation_only_classifier
                    .normalizer()
                    .observation
                    .state()
                    .clone(),
                None,
            )
            .unwrap_err();
        assert!(error.contains("ddf.state"), "{error}");
        let mut observation_only_classifier = observation_only_classifier;
        let error = observation_only_classifier
            .restore(
                classifier.parameters(),
                classifier.optimizer_state().clone(),
                classifier.normalizer().observation.state().clone(),
                Some(Normalizer::new(2).state().clone()),
            )
            .unwrap_err();
        assert!(error.contains("ddf.state"), "{error}");
    }
}
