//! Log-spaced bins of step distances (paper, appendix A.1).
//!
//! For a maximum distance `T` and `K` bins, bin `k` (0-based) holds the distances
//! `(upper[k-1], upper[k]]` with `upper[-1] = 0`, where the upper edges follow a geometric
//! progression from 1 to `T`: `upper[k] = round(T^(k / (K-1)))`, nudged so the edges stay
//! strictly increasing and every bin keeps at least one distance. So bin 0 holds distance 1 and
//! the last bin ends at `T`. For T = 50, K = 5: `1 | 2-3 | 4-7 | 8-19 | 20-50`.
//!
//! The paper's example (`1 | 2-5 | 6-11 | 11-21 | 21-50`) puts 11 and 21 in two bins each and is
//! not a geometric progression; we keep its two stated properties (first bin = distance 1, last
//! ends at T, log spacing) and make the bins a partition. Distance 0 (a state with itself) is
//! placed in bin 0. See docs/implementation-notes.md.

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum BinsError {
    #[error("ddf.bins = {bins}: need at least 1 bin")]
    NoBins { bins: usize },
    #[error(
        "ddf.bins = {bins} is more than the {max_distance} possible distances of a {max_distance}-step episode"
    )]
    TooManyBins { bins: usize, max_distance: usize },
}

#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct DistanceBins {
    /// Inclusive upper distance of each bin; strictly increasing, last = max distance.
    upper: Vec<usize>,
}

impl DistanceBins {
    pub fn new(max_distance: usize, bins: usize) -> Result<Self, BinsError> {
        if bins == 0 {
            return Err(BinsError::NoBins { bins });
        }
        if bins > max_distance {
            return Err(BinsError::TooManyBins { bins, max_distance });
        }
        if bins == 1 {
            return Ok(Self {
                upper: vec![max_distance],
            });
        }
        let mut upper = Vec::with_capacity(bins);
        for k in 0..bins {
            let geometric = (max_distance as f64)
                .powf(k as f64 / (bins - 1) as f64)
                .round() as usize;
            // At least one distance per bin so far, and room for one in every bin still to come.
            let lowest = upper.last().map_or(1, |&previous: &usize| previous + 1);
            let highest = max_distance - (bins - 1 - k);
            upper.push(geometric.clamp(lowest, highest));
        }
        Ok(Self { upper })
    }

    pub fn count(&self) -> usize {
        self.upper.len()
    }

    pub fn max_distance(&self) -> usize {
        *self.upper.last().expect("at least one bin")
    }

    /// Inclusive `(lowest, highest)` distance of bin `k`.
    pub fn range(&self, k: usize) -> (usize, usize) {
        let lowest = if k == 0 { 1 } else { self.upper[k - 1] + 1 };
        (lowest, self.upper[k])
    }

    /// The bin of a step distance; distances beyond the maximum go to the last bin.
    pub fn bin(&self, distance: usize) -> usize {
        self.upper
            .partition_point(|&upper| upper < distance)
            .min(self.upper.len() - 1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ranges(bins: &DistanceBins) -> Vec<(usize, usize)> {
        (0..bins.count()).map(|k| bins.range(k)).collect()
    }

    #[test]
    fn documented_table_for_fifty_steps_and_five_bins() {
        let bins = DistanceBins::new(50, 5).unwrap();
        assert_eq!(
            ranges(&bins),
            vec![(1, 1), (2, 3), (4, 7), (8, 19), (20, 50)]
        );
    }

    #[test]
    fn every_distance_is_in_exactly_one_bin_and_edges_increase() {
        for max_distance in [1, 2, 5, 50, 700] {
            for bins in 1..=max_distance.min(40) {
                let table = DistanceBins::new(max_distance, bins).unwrap();
                assert_eq!(table.count(), bins);
                assert_eq!(table.range(0).0, 1);
                assert_eq!(table.max_distance(), max_distance);
                for k in 1..bins {
                    assert_eq!(
                        table.range(k).0,
                        table.range(k - 1).1 + 1,
                        "T={max_distance} K={bins}: gap or overlap"
                    );
                    assert!(
                        table.range(k).1 > table.range(k - 1).1,
                        "T={max_distance} K={bins}: edges not increasing"
                    );
                }
                for distance in 1..=max_distance {
                    let containing: Vec<usize> = (0..bins)
                        .filter(|&k| (table.range(k).0..=table.range(k).1).contains(&distance))
                        .collect();
                    assert_eq!(
                        containing,
                        vec![table.bin(distance)],
                        "T={max_distance} K={bins} d={distance}"
                    );
                }
                if bins > 1 {
                    assert_eq!(
                        table.range(0),
                        (1, 1),
                        "the first bin holds distance 1 alone"
                    );
                }
            }
        }
    }

    #[test]
    fn edge_cases() {
        assert_eq!(ranges(&DistanceBins::new(50, 1).unwrap()), vec![(1, 50)]);
        let one_per_distance = DistanceBins::new(6, 6).unwrap();
        assert_eq!(
            ranges(&one_per_distance),
            (1..=6).map(|d| (d, d)).collect::<Vec<_>>()
        );
        assert_eq!(DistanceBins::new(50, 0), Err(BinsError::NoBins { bins: 0 }));
        assert_eq!(
            DistanceBins::new(50, 51),
            Err(BinsError::TooManyBins {
                bins: 51,
                max_distance: 50
            })
        );
        let bins = DistanceBins::new(50, 5).unwrap();
        assert_eq!(bins.bin(0), 0);
        assert_eq!(bins.bin(80), 4);
    }
}
