//! Gaussian kernel densities of goals, and OMEGA's mixing weight built on two of them: the
//! parts of MEGA / OMEGA (mrl `density.py`, `curiosity.py`) that any goal source may use to
//! judge how well the achieved goals cover the env's desired goals.

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use std::collections::VecDeque;

/// Kernel terms this far (in log) below the nearest sample's are left out of a density.
const NEGLIGIBLE_EXPONENT: f64 = -40.0;

/// A Gaussian kernel density on standardised points, as scikit-learn's
/// `KernelDensity(kernel="gaussian", bandwidth=h)` fitted on `(x - mean) / scale`:
/// `log p(z) = log(1/n sum_i exp(-|z - z_i|^2 / (2 h^2))) - d/2 log(2 pi) - d log h`.
///
/// It keeps the raw (f32) samples it was fitted on, so a checkpoint stores exactly those and
/// refitting them gives the same model bit for bit.
#[derive(Clone, Debug, PartialEq)]
pub struct KernelDensity {
    dim: usize,
    bandwidth: f64,
    samples: Vec<f32>,
    mean: Vec<f64>,
    scale: Vec<f64>,
    standardized: Vec<f64>,
}

impl KernelDensity {
    /// Fits on `samples` (`n x dim`), standardised by their own mean and standard deviation
    /// (plus `epsilon`), as mrl's `RawKernelDensity(normalize=True)`.
    ///
    /// # Panics
    /// If there are no samples or they are not whole rows.
    pub fn fit(samples: Vec<f32>, dim: usize, bandwidth: f64, epsilon: f64) -> Self {
        assert!(
            dim > 0 && !samples.is_empty() && samples.len().is_multiple_of(dim),
            "whole rows"
        );
        let n = (samples.len() / dim) as f64;
        let mut mean = vec![0.0; dim];
        for row in samples.chunks_exact(dim) {
            for (m, &v) in mean.iter_mut().zip(row) {
                *m += f64::from(v);
            }
        }
        mean.iter_mut().for_each(|m| *m /= n);
        let mut variance = vec![0.0; dim];
        for row in samples.chunks_exact(dim) {
            for ((s, &v), &m) in variance.iter_mut().zip(row).zip(&mean) {
                *s += (f64::from(v) - m).powi(2);
            }
        }
        let scale = variance.iter().map(|s| (s / n).sqrt() + epsilon).collect();
        Self::fit_scaled(samples, dim, bandwidth, mean, scale)
    }

    /// Fits on `samples` standardised with a given `mean` and `scale` (OMEGA's desired-goal
    /// density uses the achieved-goal density's).
    pub fn fit_scaled(
        samples: Vec<f32>,
        dim: usize,
        bandwidth: f64,
        mean: Vec<f64>,
        scale: Vec<f64>,
    ) -> Self {
        let mut standardized = Vec::with_capacity(samples.len());
        for row in samples.chunks_exact(dim) {
            standardized.extend(
                row.iter()
                    .zip(mean.iter().zip(&scale))
                    .map(|(&v, (m, s))| (f64::from(v) - m) / s),
            );
        }
        Self {
            dim,
            bandwidth,
            samples,
            mean,
            scale,
            standardized,
        }
    }

    pub fn samples(&self) -> &[f32] {
        &self.samples
    }
    pub fn mean(&self) -> &[f64] {
        &self.mean
    }
    pub fn scale(&self) -> &[f64] {
        &self.scale
    }

    /// Standardises a raw point into `out`.
    pub fn standardize(&self, point: &[f32], out: &mut Vec<f64>) {
        out.clear();
        out.extend(
            point
                .iter()
                .zip(self.mean.iter().zip(&self.scale))
                .map(|(&v, (m, s))| (f64::from(v) - m) / s),
        );
    }

    /// The log density at a standardised point.
    pub fn log_density_standardized(&self, z: &[f64]) -> f64 {
        let squared_distance =
            |row: &[f64]| -> f64 { row.iter().zip(z).map(|(a, b)| (a - b) * (a - b)).sum() };
        let rows = self.standardized.chunks_exact(self.dim);
        // log-sum-exp around the nearest sample, so that far points do not underflow to -inf.
        let nearest = rows
            .clone()
            .map(squared_distance)
            .fold(f64::INFINITY, f64::min);
        let two_h2 = 2.0 * self.bandwidth * self.bandwidth;
        // Terms below e^-40 of the nearest one's change the sum by under 1e-13 relative (even
        // 10^5 of them): skipping their exp is most of the speed with a narrow kernel.
        let sum: f64 = rows
            .map(|row| (nearest - squared_distance(row)) / two_h2)
            .filter(|&exponent| exponent > NEGLIGIBLE_EXPONENT)
            .map(f64::exp)
            .sum();
        let n = (self.standardized.len() / self.dim) as f64;
        let d = self.dim as f64;
        -nearest / two_h2 + sum.ln()
            - n.ln()
            - 0.5 * d * (2.0 * std::f64::consts::PI).ln()
            - d * self.bandwidth.ln()
    }
}

/// OMEGA's mixing weight: `1 / max(beta + mean log p_dg(x) - mean log p_ag(x), 1)` over desired
/// goals `x`, where `p_dg` is a density of the desired goals and `p_ag` of the achieved goals.
pub fn omega_alpha(log_p_desired: &[f64], log_p_achieved: &[f64], beta: f64) -> f64 {
    let mean = |values: &[f64]| values.iter().sum::<f64>() / values.len() as f64;
    1.0 / (beta + mean(log_p_desired) - mean(log_p_achieved)).max(1.0)
}

/// OMEGA's alpha from the env's desired goals seen so far: a density fitted on
/// `desired_samples` of them drawn uniformly (standardised as `achieved`), then
/// [`omega_alpha`] with both densities at those samples. `None` without desired goals.
pub fn desired_goal_alpha(
    achieved: &KernelDensity,
    env_goals: &VecDeque<Vec<f32>>,
    desired_samples: usize,
    beta: f64,
    rng: &mut ChaCha8Rng,
) -> Option<f64> {
    if env_goals.is_empty() {
        return None;
    }
    let dim = achieved.dim;
    let mut desired = Vec::with_capacity(desired_samples * dim);
    for _ in 0..desired_samples {
        let index = rng.random_range(0..env_goals.len());
        desired.extend_from_slice(&env_goals[index]);
    }
    let desired_density = KernelDensity::fit_scaled(
        desired,
        dim,
        achieved.bandwidth,
        achieved.mean().to_vec(),
        achieved.scale().to_vec(),
    );
    let (mut log_p_desired, mut log_p_achieved) = (Vec::new(), Vec::new());
    let mut standardized = Vec::with_capacity(dim);
    for goal in desired_density.samples().chunks_exact(dim) {
        desired_density.standardize(goal, &mut standardized);
        log_p_desired.push(desired_density.log_density_standardized(&standardized));
        log_p_achieved.push(achieved.log_density_standardized(&standardized));
    }
    Some(omega_alpha(&log_p_desired, &log_p_achieved, beta))
}
