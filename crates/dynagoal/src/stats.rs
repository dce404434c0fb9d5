//! Statistics for reporting RL results over few seeds, as Agarwal et al. (2021, "Deep RL at the
//! Edge of the Statistical Precipice"; the `rliable` library) recommend: the interquartile mean,
//! percentile-bootstrap confidence intervals over runs, and Wilson intervals for a success rate
//! measured on a finite number of episodes. Pure functions; the bootstrap takes its RNG.

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::SeedableRng;

/// Resamples per bootstrap interval: enough that the 2.5% / 97.5% quantiles of a mean over a
/// handful of seeds are stable to the third decimal, and cheap (a report takes milliseconds).
pub const BOOTSTRAP_RESAMPLES: usize = 10_000;

/// The fixed seed of the report's bootstrap, so that a report is the same every time it is made.
pub const BOOTSTRAP_SEED: u64 = 0x5EED_B007;

/// The normal quantile of a two-sided 95% interval.
pub use dynagoal_learn::evaluation::Z_95;

/// A point estimate with a two-sided confidence interval.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Interval {
    pub estimate: f64,
    pub low: f64,
    pub high: f64,
}

impl Interval {
    /// `0.750 [0.700, 0.800]` with `decimals` decimals.
    pub fn format(&self, decimals: usize) -> String {
        format!(
            "{:.decimals$} [{:.decimals$}, {:.decimals$}]",
            self.estimate, self.low, self.high
        )
    }
}

pub fn mean(values: &[f64]) -> f64 {
    values.iter().sum::<f64>() / values.len() as f64
}

/// The interquartile mean: the mean of what is left after removing `floor(n / 4)` values from
/// each end of the sorted sample (scipy's `trim_mean(x, 0.25)`, which rliable's IQM calls). With
/// fewer than 4 values nothing is removed and it is the mean.
pub fn interquartile_mean(values: &[f64]) -> f64 {
    let mut sorted = values.to_vec();
    sorted.sort_by(f64::total_cmp);
    let cut = values.len() / 4;
    mean(&sorted[cut..sorted.len() - cut])
}

/// The percentile-bootstrap interval of `statistic` over `values` (resampled with replacement,
/// `resamples` times) at `confidence` (e.g. 0.95); the estimate is the statistic of `values`.
/// With one value the interval is that value: one run carries no information about spread.
pub fn bootstrap(
    values: &[f64],
    statistic: impl Fn(&[f64]) -> f64,
    confidence: f64,
    resamples: usize,
    rng: &mut ChaCha8Rng,
) -> Interval {
    let estimate = statistic(values);
    let mut resample = vec![0.0; values.len()];
    let mut statistics: Vec<f64> = (0..resamples)
        .map(|_| {
            for slot in resample.iter_mut() {
                *slot = values[rng.random_range(0..values.len())];
            }
            statistic(&resample)
        })
        .collect();
    statistics.sort_by(f64::total_cmp);
    let tail = (1.0 - confidence) / 2.0;
    Interval {
        estimate,
        low: quantile_of_sorted(&statistics, tail),
        high: quantile_of_sorted(&statistics, 1.0 - tail),
    }
}

/// The report's bootstrap: 95%, [`BOOTSTRAP_RESAMPLES`], an RNG seeded from [`BOOTSTRAP_SEED`]
/// and `stream` (so each cell's interval does not depend on which cells came before it).
pub fn bootstrap_95(values: &[f64], statistic: impl Fn(&[f64]) -> f64, stream: u64) -> Interval {
    let mut rng = ChaCha8Rng::seed_from_u64(BOOTSTRAP_SEED);
    rng.set_stream(stream);
    bootstrap(values, statistic, 0.95, BOOTSTRAP_RESAMPLES, &mut rng)
}

/// The `q` quantile of an ascending sample, linearly interpolated (numpy's default method).
pub fn quantile_of_sorted(sorted: &[f64], q: f64) -> f64 {
    let position = q.clamp(0.0, 1.0) * (sorted.len() - 1) as f64;
    let (below, fraction) = (position.floor() as usize, position.fract());
    match sorted.get(below + 1) {
        Some(above) => sorted[below] + fraction * (above - sorted[below]),
        None => sorted[below],
    }
}

/// The Wilson score interval of a success rate, `successes` of `trials`, at normal quantile `z`
/// ([`dynagoal_learn::evaluation::wilson_interval`], the one implementation, as an [`Interval`]).
pub fn wilson(successes: u64, trials: u64, z: f64) -> Interval {
    let (low, high) = dynagoal_learn::evaluation::wilson_interval(
        usize::try_from(successes).unwrap_or(usize::MAX),
        usize::try_from(trials).unwrap_or(usize::MAX),
        z,
    );
    Interval {
        estimate: successes as f64 / trials as f64,
        low,
        high,
    }
}

/// The normalised area under a success curve: the mean of its per-epoch values (each epoch is
/// the same number of env steps, so this is the area under the step curve divided by the
/// budget; 1.0 means solved from the first evaluation on).
pub fn area_under_curve(success: &[f64]) -> f64 {
    mean(success)
}

/// The first index whose value is at least `level`.
pub fn first_reaching(success: &[f64], level: f64) -> Option<usize> {
    success.iter().position(|&value| value >= level)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interquartile_mean_trims_a_quarter_from_each_end_as_scipy_does() {
        // scipy.stats.trim_mean([1, 2, 3, 100], 0.25) == 2.5; trim_mean([1, 2, 100], 0.25) == 34.33..
        assert_eq!(interquartile_mean(&[100.0, 2.0, 1.0, 3.0]), 2.5);
        assert!((interquartile_mean(&[1.0, 2.0, 100.0]) - 103.0 / 3.0).abs() < 1e-12);
        // 8 values: 2 cut from each end.
        let values = [8.0, 1.0, 7.0, 2.0, 6.0, 3.0, 5.0, 4.0];
        assert_eq!(interquartile_mean(&values), 4.5);
        assert_eq!(
            interquartile_mean(&[0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 1.0, 9.0]),
            0.75
        );
    }

    #[test]
    fn quantiles_interpolate_as_numpy() {
        let sorted = [1.0, 2.0, 3.0, 4.0];
        // numpy.quantile([1, 2, 3, 4], [0, 0.25, 0.5, 0.975, 1]) == [1, 1.75, 2.5, 3.925, 4]
        for (q, expected) in [
            (0.0, 1.0),
            (0.25, 1.75),
            (0.5, 2.5),
            (0.975, 3.925),
            (1.0, 4.0),
        ] {
            assert!(
                (quantile_of_sorted(&sorted, q) - expected).abs() < 1e-12,
                "{q}"
            );
        }
        assert_eq!(quantile_of_sorted(&[7.0], 0.3), 7.0);
    }

    #[test]
    fn wilson_matches_published_values() {
        // Newcombe (1998), Table I: 0/10 -> [0, 0.2775]; 1/29 -> [0.0061, 0.1718];
        // 81/263 -> [0.2553, 0.3662] (95%, without continuity correction).
        let check = |interval: Interval, low: f64, high: f64| {
            assert!((interval.low - low).abs() < 1e-4, "{interval:?}");
            assert!((interval.high - high).abs() < 1e-4, "{interval:?}");
        };
        check(wilson(0, 10, Z_95), 0.0, 0.2775);
        check(wilson(1, 29, Z_95), 0.0061, 0.1718);
        check(wilson(81, 263, Z_95), 0.2553, 0.3662);
        let all = wilson(10, 10, Z_95);
        assert_eq!(all.estimate, 1.0);
        assert!((all.low - 0.7225).abs() < 1e-4, "{all:?}");
        assert!((all.high - 1.0).abs() < 1e-12, "{all:?}");
    }

    #[test]
    fn bootstrap_brackets_the_mean_and_shrinks_with_more_data() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let few = [0.2, 0.4, 0.6, 0.8];
        let interval = bootstrap(&few, mean, 0.95, 5000, &mut rng);
        assert!((interval.estimate - 0.5).abs() < 1e-12);
        assert!(interval.low < 0.5 && interval.high > 0.5, "{interval:?}");
        assert!(interval.low >= 0.2 && interval.high <= 0.8, "{interval:?}");
        // Resamples of a mean of 4 values can only take values on a grid of 0.05 steps; the
        // 2.5% quantile of the bootstrap distribution sits near mean - 1.96 * sd / sqrt(n).
        let sd = (few.iter().map(|v| (v - 0.5f64).powi(2)).sum::<f64>() / 4.0).sqrt();
        assert!(
            (interval.low - (0.5 - Z_95 * sd / 2.0)).abs() < 0.06,
            "{interval:?}"
        );
        let many: Vec<f64> = (0..64).map(|i| few[i % 4]).collect();
        let narrow = bootstrap(&many, mean, 0.95, 5000, &mut rng);
        assert!(narrow.high - narrow.low < (interval.high - interval.low) / 2.0);
        let single = bootstrap(&[0.3], mean, 0.95, 100, &mut rng);
        assert_eq!((single.low, single.estimate, single.high), (0.3, 0.3, 0.3));
    }

    #[test]
    fn the_report_bootstrap_is_reproducible_per_stream() {
        // Irregular values, so that two streams' quantiles do not fall on the same grid point.
        let values = [0.11, 0.52, 0.93, 0.37, 0.78, 0.05, 0.64];
        assert_eq!(
            bootstrap_95(&values, mean, 3),
            bootstrap_95(&values, mean, 3)
        );
        assert_ne!(
            bootstrap_95(&values, mean, 3),
            bootstrap_95(&values, mean, 4)
        );
    }

    #[test]
    fn curve_summaries() {
        assert_eq!(area_under_curve(&[0.0, 0.5, 1.0, 1.0]), 0.625);
        assert_eq!(first_reaching(&[0.1, 0.6, 0.4, 0.95], 0.5), Some(1));
        assert_eq!(first_reaching(&[0.1, 0.6, 0.4, 0.95], 0.9), Some(3));
        assert_eq!(first_reaching(&[0.1, 0.2], 0.5), None);
    }
}
