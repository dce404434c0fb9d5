//! The distributional half of TQC (Kuznetsov et al. 2020, "Controlling Overestimation Bias with
//! Truncated Mixture of Continuous Distributional Quantile Critics"), as sb3-contrib's
//! `tqc/tqc.py` and `common/utils.py::quantile_huber_loss` compute it: the truncation of the
//! pooled target quantiles and the quantile Huber loss. The actor, the temperature and the
//! update order are SAC's ([`crate::sac`]).
//!
//! - Truncation: the `N x M` next-state quantiles of one transition (N critics, M quantiles
//!   each) are pooled and sorted; the smallest `N x (M - d)` are kept, `d` per critic
//!   (`top_quantiles_to_drop_per_net`), so the target drops the `N x d` largest.
//! - Loss: for current quantiles `theta_m` (fractions `tau_m = (m + 1/2) / M`) and targets
//!   `y_k`, `delta = y_k - theta_m`, `rho(delta) = |tau_m - 1{delta < 0}| * huber(delta)` with
//!   `huber(delta) = delta^2 / 2` for `|delta| <= 1`, else `|delta| - 1/2`; the loss is the mean
//!   over samples, critics, `m` and `k`. The indicator is not differentiated (sb3-contrib
//!   detaches it).

/// Sorts one transition's pooled target quantiles ascending and keeps the smallest `kept`;
/// returns them (a prefix of `pooled`). NaNs sort last: callers check finiteness first.
pub fn truncate(pooled: &mut [f32], kept: usize) -> &[f32] {
    pooled.sort_unstable_by(f32::total_cmp);
    &pooled[..kept]
}

/// `sum over m, k of rho(targets_k - current_m)` for one transition's `M` current quantiles of
/// one critic; writes `d sum / d current_m` into `gradient` (`M` values, overwritten).
pub fn quantile_huber_sum(current: &[f32], targets: &[f32], gradient: &mut [f32]) -> f64 {
    let quantiles = current.len();
    debug_assert_eq!(gradient.len(), quantiles);
    let mut sum = 0.0_f64;
    for (m, (&theta, gradient)) in current.iter().zip(gradient.iter_mut()).enumerate() {
        let fraction = (m as f32 + 0.5) / quantiles as f32;
        let mut derivative = 0.0_f32;
        for &target in targets {
            let delta = target - theta;
            let weight = (fraction - if delta < 0.0 { 1.0 } else { 0.0 }).abs();
            let huber = if delta.abs() > 1.0 {
                delta.abs() - 0.5
            } else {
                0.5 * delta * delta
            };
            sum += f64::from(weight * huber);
            // d huber / d theta = -clamp(delta, -1, 1) on both branches.
            derivative -= weight * delta.clamp(-1.0, 1.0);
        }
        *gradient = derivative;
    }
    sum
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn truncation_keeps_the_smallest_pooled_quantiles() {
        // Two critics of three quantiles, one dropped per critic: keep 4 of 6.
        let mut pooled = [0.5, -1.0, 3.0, 2.0, 0.0, 1.5];
        assert_eq!(truncate(&mut pooled, 4), &[-1.0, 0.0, 0.5, 1.5]);
    }

    #[test]
    fn quantile_huber_matches_hand_computed_values() {
        // M = 2 quantiles (tau = 0.25, 0.75), K = 2 targets.
        let current = [0.0_f32, 1.0];
        let targets = [0.5_f32, 3.0];
        let mut gradient = [0.0_f32; 2];
        let sum = quantile_huber_sum(&current, &targets, &mut gradient);
        // theta 0 (tau 0.25): delta 0.5 -> 0.25 * 0.125; delta 3.0 -> 0.25 * 2.5.
        // theta 1 (tau 0.75): delta -0.5 -> |0.75 - 1| * 0.125; delta 2.0 -> 0.75 * 1.5.
        let expected = 0.25 * 0.125 + 0.25 * 2.5 + 0.25 * 0.125 + 0.75 * 1.5;
        assert!((sum - expected).abs() < 1e-9, "{sum} vs {expected}");
        // d/d theta_0 = -(0.25 * 0.5 + 0.25 * 1); d/d theta_1 = -(0.25 * -0.5 + 0.75 * 1).
        assert_eq!(gradient, [-(0.125 + 0.25), -(-0.125 + 0.75)]);
    }

    #[test]
    fn quantile_huber_gradient_matches_finite_differences() {
        let current = [0.3_f32, -0.2, 1.7, 0.9];
        let targets = [0.1_f32, 2.5, -1.4];
        let mut gradient = [0.0_f32; 4];
        quantile_huber_sum(&current, &targets, &mut gradient);
        let mut scratch = [0.0_f32; 4];
        for m in 0..current.len() {
            let step = 1e-3_f32;
            let mut up = current;
            up[m] += step;
            let mut down = current;
            down[m] -= step;
            let numeric = (quantile_huber_sum(&up, &targets, &mut scratch)
                - quantile_huber_sum(&down, &targets, &mut scratch))
                / f64::from(2.0 * step);
            assert!(
                (numeric - f64::from(gradient[m])).abs() < 1e-3,
                "quantile {m}: {numeric} vs {}",
                gradient[m]
            );
        }
    }
}
