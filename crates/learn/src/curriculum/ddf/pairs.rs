//! How the DDF's training pairs `(s_i, s_j)`, `i < j`, are drawn from one episode.
//!
//! The paper samples pairs from an episode without saying how; uniform over `i < j` (the default)
//! weights a distance `d` by `T + 1 - d`, so on long episodes most labels are the top bin and a DDF
//! that always answers it scores its validation accuracy (../shared/notes/curricula.md). The
//! balanced variant draws the bin first, and anchoring draws `i = 0`, the only start the
//! generator ever asks about.

use super::DistanceBins;
use rand::Rng;
use serde::{Deserialize, Serialize};

/// How the step distance `j - i` of a pair is drawn.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PairDistance {
    /// `(i, j)` uniform over the pairs of the episode (our reading of the paper).
    UniformPairs,
    /// A bin uniform among those the episode can hold, then the distance uniform within the bin,
    /// then the start uniform among those that fit: every label equally frequent.
    BalancedBins,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PairSampling {
    pub distance: PairDistance,
    /// The share of pairs that start at the episode's first state (`i = 0`).
    pub anchored_share: f64,
}

impl Default for PairSampling {
    fn default() -> Self {
        Self {
            distance: PairDistance::UniformPairs,
            anchored_share: 0.0,
        }
    }
}

impl PairSampling {
    /// A pair `(i, j)` with `0 <= i < j <= steps` for an episode of `steps >= 1` steps (so
    /// `steps + 1` states).
    pub fn sample(&self, bins: &DistanceBins, steps: usize, rng: &mut impl Rng) -> (usize, usize) {
        // The coin is drawn only when anchoring is on, so that the default draws exactly the
        // random numbers it always did (runs from before this option reproduce bit for bit).
        let anchored = self.anchored_share > 0.0 && rng.random::<f64>() < self.anchored_share;
        match (self.distance, anchored) {
            (PairDistance::UniformPairs, false) => {
                let states = steps + 1;
                let a = rng.random_range(0..states);
                let mut b = rng.random_range(0..states - 1);
                if b >= a {
                    b += 1;
                }
                (a.min(b), a.max(b))
            }
            (PairDistance::UniformPairs, true) => (0, rng.random_range(1..=steps)),
            (PairDistance::BalancedBins, anchored) => {
                // Bins are increasing, so those the episode can hold are a prefix.
                let holdable = (0..bins.count())
                    .take_while(|&bin| bins.range(bin).0 <= steps)
                    .count();
                let (lowest, highest) = bins.range(rng.random_range(0..holdable));
                let distance = rng.random_range(lowest..=highest.min(steps));
                let start = if anchored {
                    0
                } else {
                    rng.random_range(0..=steps - distance)
                };
                (start, start + distance)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn label_shares(sampling: &PairSampling, bins: &DistanceBins, steps: usize) -> Vec<f64> {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut counts = vec![0usize; bins.count()];
        let draws = 200_000;
        for _ in 0..draws {
            let (i, j) = sampling.sample(bins, steps, &mut rng);
            assert!(i < j && j <= steps, "({i}, {j}) for {steps} steps");
            counts[bins.bin(j - i)] += 1;
        }
        counts.iter().map(|&c| c as f64 / draws as f64).collect()
    }

    #[test]
    fn uniform_pairs_weight_distance_d_by_t_plus_1_minus_d() {
        // T = 50, K = 5: bins 1 | 2-3 | 4-7 | 8-19 | 20-50. A distance d has (51 - d) of the
        // 1275 pairs: 50/1275, (49 + 48)/1275, (47+46+45+44)/1275, ...
        let bins = DistanceBins::new(50, 5).unwrap();
        let pairs_at = |d: usize| (51 - d) as f64 / 1275.0;
        let expected: Vec<f64> = (0..5)
            .map(|bin| {
                let (low, high) = bins.range(bin);
                (low..=high).map(pairs_at).sum()
            })
            .collect();
        let shares = label_shares(&PairSampling::default(), &bins, 50);
        for (share, expected) in shares.iter().zip(&expected) {
            assert!(
                (share - expected).abs() < 0.005,
                "{shares:?} vs {expected:?}"
            );
        }
    }

    #[test]
    fn balanced_bins_make_every_label_equally_frequent() {
        let bins = DistanceBins::new(700, 5).unwrap();
        let sampling = PairSampling {
            distance: PairDistance::BalancedBins,
            anchored_share: 0.0,
        };
        for share in label_shares(&sampling, &bins, 700) {
            assert!((share - 0.2).abs() < 0.005, "{share}");
        }
        // An episode cut short (terminated at 10 steps) holds only the bins up to 10 steps.
        let holdable = (0..5).filter(|&b| bins.range(b).0 <= 10).count();
        let shares = label_shares(&sampling, &bins, 10);
        for (bin, share) in shares.iter().enumerate() {
            let expected = if bin < holdable {
                1.0 / holdable as f64
            } else {
                0.0
            };
            assert!((share - expected).abs() < 0.005, "{shares:?}");
        }
    }

    #[test]
    fn anchored_pairs_start_at_the_first_state_in_the_configured_share() {
        let bins = DistanceBins::new(50, 5).unwrap();
        for distance in [PairDistance::UniformPairs, PairDistance::BalancedBins] {
            let sampling = PairSampling {
                distance,
                anchored_share: 0.5,
            };
            let mut rng = ChaCha8Rng::seed_from_u64(3);
            let draws = 100_000;
            let anchored = (0..draws)
                .filter(|_| sampling.sample(&bins, 50, &mut rng).0 == 0)
                .count() as f64
                / draws as f64;
            // Unanchored pairs also start at 0 sometimes: 50/1275 of uniform pairs; for balanced
            // pairs 1/(T + 1 - d) averaged over the drawn distances (a few percent).
            assert!(
                anchored > 0.5 && anchored < 0.56,
                "{distance:?}: {anchored}"
            );
            let fully = PairSampling {
                distance,
                anchored_share: 1.0,
            };
            assert!((0..1000).all(|_| fully.sample(&bins, 50, &mut rng).0 == 0));
        }
    }

    #[test]
    fn the_default_draws_what_the_sampler_always_drew() {
        // The pre-option sampler, inline: two draws per pair, nothing else.
        let bins = DistanceBins::new(50, 5).unwrap();
        let (mut ours, mut reference) =
            (ChaCha8Rng::seed_from_u64(9), ChaCha8Rng::seed_from_u64(9));
        for _ in 0..1000 {
            let a = reference.random_range(0..51);
            let mut b = reference.random_range(0..50);
            if b >= a {
                b += 1;
            }
            assert_eq!(
                PairSampling::default().sample(&bins, 50, &mut ours),
                (a.min(b), a.max(b))
            );
        }
    }
}
