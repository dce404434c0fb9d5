//! Which scored candidates the generator may take its goal from, and how that target moves.
//!
//! The paper keeps "the furthest bin" (argmax). With few bins the furthest bin holds most of an
//! episode's states, so it hardly filters; the soft variants rank candidates by the predicted
//! distribution and take a quantile band of that ranking, and the competence rule moves the
//! band out while the agent reaches the goals it is given (as MEGA moves its Q cutoff).

use serde::{Deserialize, Serialize};

/// A score of a candidate from its predicted distribution over the `K` bins.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SoftScore {
    /// `sum_k k p_k`: the predicted distance, in bins.
    ExpectedBin,
    /// `p_{K-1}`: the probability of the furthest bin.
    FurthestProbability,
}

impl SoftScore {
    /// One score per candidate from `probabilities` (`bins` values a candidate).
    pub fn scores(self, probabilities: &[f32], bins: usize, out: &mut Vec<f32>) {
        out.clear();
        out.extend(probabilities.chunks_exact(bins).map(|distribution| {
            match self {
                Self::ExpectedBin => distribution
                    .iter()
                    .enumerate()
                    .map(|(k, &p)| k as f32 * p)
                    .sum(),
                Self::FurthestProbability => distribution[bins - 1],
            }
        }));
    }
}

/// The candidates whose rank by `scores` (ascending, ties broken by index) falls in the quantile
/// band `[quantile - width / 2, quantile + width / 2]` of the ranking; at least one.
pub fn select_by_quantile(scores: &[f32], quantile: f64, width: f64, chosen: &mut Vec<usize>) {
    chosen.clear();
    let n = scores.len();
    if n == 0 {
        return;
    }
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| scores[a].total_cmp(&scores[b]).then(a.cmp(&b)));
    // The epsilon keeps band edges that are whole ranks (0.8 of 10) from rounding one rank off.
    const EDGE: f64 = 1e-9;
    let low = ((quantile - width / 2.0).clamp(0.0, 1.0) * n as f64 + EDGE).floor() as usize;
    let high = ((quantile + width / 2.0).clamp(0.0, 1.0) * n as f64 - EDGE).ceil() as usize;
    let (low, high) = (low.min(n - 1), high.clamp(low.min(n - 1) + 1, n));
    chosen.extend_from_slice(&order[low..high]);
}

/// Moves the target with the success rate on proposed goals: out when it is at least `high`,
/// in when at most `low`, judged on the last `window` proposed episodes (which are forgotten
/// after each move).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Competence {
    pub low: f64,
    pub high: f64,
    pub window: usize,
    /// How far one move goes, in quantile units for a quantile target; a band moves one bin.
    pub step: f64,
}

impl Default for Competence {
    /// MEGA's rule (mrl `curiosity.py`): a window of 10, thresholds 0.3 and 0.7.
    fn default() -> Self {
        Self {
            low: 0.3,
            high: 0.7,
            window: 10,
            step: 0.1,
        }
    }
}

/// The frontier rule: after every proposed episode the target quantile moves by
/// `rate * (success - target_success)`, so it settles where the agent reaches about
/// `target_success` of the goals it is given: further out while it reaches more, back in while it
/// reaches fewer (a stochastic-approximation step; no window, no fixed step).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Frontier {
    /// The success rate on proposed goals the target seeks.
    pub target_success: f64,
    /// Quantile units moved per proposed episode, per unit of `success - target_success`.
    pub rate: f64,
}

impl Default for Frontier {
    fn default() -> Self {
        Self {
            target_success: 0.5,
            rate: 0.02,
        }
    }
}

/// What the competence rule remembers (checkpointed).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct CompetenceState {
    /// Outcomes of the latest proposed episodes, oldest first.
    pub outcomes: Vec<bool>,
    /// How far the target has moved from its configured place (quantile units, or bins).
    pub shift: f64,
}

impl CompetenceState {
    /// Records one proposed episode's outcome; moves `shift` by `step` (kept within `bounds`)
    /// when the window is full and its success rate crosses a threshold.
    pub fn record(&mut self, rule: &Competence, step: f64, bounds: (f64, f64), success: bool) {
        self.outcomes.push(success);
        if self.outcomes.len() > rule.window {
            self.outcomes.remove(0);
        }
        if self.outcomes.len() < rule.window {
            return;
        }
        let rate = self.outcomes.iter().filter(|&&s| s).count() as f64 / rule.window as f64;
        let moved = if rate >= rule.high {
            self.shift + step
        } else if rate <= rule.low {
            self.shift - step
        } else {
            return;
        };
        self.shift = moved.clamp(bounds.0, bounds.1);
        self.outcomes.clear();
    }

    /// The frontier rule's step for one proposed episode: `shift` moves by
    /// `rate * (success - target_success)`, kept within `bounds`. Outcomes are not kept.
    pub fn record_frontier(&mut self, rule: &Frontier, bounds: (f64, f64), success: bool) {
        let error = f64::from(u8::from(success)) - rule.target_success;
        self.shift = (self.shift + rule.rate * error).clamp(bounds.0, bounds.1);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scores_are_the_expected_bin_and_the_furthest_probability() {
        let probabilities = [0.5, 0.5, 0.0, 0.0, 0.0, 1.0, 0.2, 0.2, 0.6];
        let mut scores = Vec::new();
        SoftScore::ExpectedBin.scores(&probabilities, 3, &mut scores);
        assert_eq!(scores, [0.5, 2.0, 0.2 + 2.0 * 0.6]);
        SoftScore::FurthestProbability.scores(&probabilities, 3, &mut scores);
        assert_eq!(scores, [0.0, 1.0, 0.6]);
    }

    #[test]
    fn the_quantile_band_takes_the_ranks_it_names() {
        // Scores 0..10 shuffled: rank r has score r.
        let scores = [3.0, 9.0, 0.0, 5.0, 1.0, 8.0, 2.0, 7.0, 4.0, 6.0];
        let index_of = |score: f32| scores.iter().position(|&s| s == score).unwrap();
        let mut chosen = Vec::new();
        select_by_quantile(&scores, 0.85, 0.1, &mut chosen);
        // ranks floor(0.8 * 10) = 8 .. ceil(0.9 * 10) = 9: the score-8 candidate.
        assert_eq!(chosen, [index_of(8.0)]);
        select_by_quantile(&scores, 0.5, 0.4, &mut chosen);
        let mut picked: Vec<f32> = chosen.iter().map(|&i| scores[i]).collect();
        picked.sort_by(f32::total_cmp);
        assert_eq!(picked, [3.0, 4.0, 5.0, 6.0]);
        // The top of the ranking, and a band past the end, still name at least one candidate.
        select_by_quantile(&scores, 1.0, 0.0, &mut chosen);
        assert_eq!(chosen, [index_of(9.0)]);
        select_by_quantile(&scores, 0.0, 0.0, &mut chosen);
        assert_eq!(chosen, [index_of(0.0)]);
        select_by_quantile(&[], 0.5, 0.1, &mut chosen);
        assert!(chosen.is_empty());
    }

    #[test]
    fn the_frontier_moves_with_the_distance_from_the_target_rate() {
        let rule = Frontier {
            target_success: 0.25,
            rate: 0.1,
        };
        let mut state = CompetenceState::default();
        state.record_frontier(&rule, (-0.5, 0.5), true);
        assert!((state.shift - 0.075).abs() < 1e-12, "out by 0.1 * 0.75");
        state.record_frontier(&rule, (-0.5, 0.5), false);
        assert!((state.shift - 0.05).abs() < 1e-12, "in by 0.1 * 0.25");
        assert!(state.outcomes.is_empty(), "nothing is kept");
        // At the target rate (1 success in 4) the shift does not drift.
        for _ in 0..100 {
            for success in [true, false, false, false] {
                state.record_frontier(&rule, (-0.5, 0.5), success);
            }
        }
        assert!((state.shift - 0.05).abs() < 1e-9, "{}", state.shift);
        // Always reached: out to the bound and no further; never reached: in to the other.
        for _ in 0..100 {
            state.record_frontier(&rule, (-0.5, 0.3), true);
        }
        assert_eq!(state.shift, 0.3);
        for _ in 0..100 {
            state.record_frontier(&rule, (-0.2, 0.3), false);
        }
        assert_eq!(state.shift, -0.2);
    }

    #[test]
    fn competence_moves_out_when_goals_are_reached_and_in_when_not() {
        let rule = Competence::default();
        let mut state = CompetenceState::default();
        for _ in 0..9 {
            state.record(&rule, 0.1, (-0.5, 0.5), true);
        }
        assert_eq!(state.shift, 0.0, "the window is not full yet");
        state.record(&rule, 0.1, (-0.5, 0.5), true);
        assert!((state.shift - 0.1).abs() < 1e-12);
        assert!(
            state.outcomes.is_empty(),
            "the window is cleared after a move"
        );
        // 5 of 10: between the thresholds, no move; the window slides.
        for success in [true, false].repeat(5) {
            state.record(&rule, 0.1, (-0.5, 0.5), success);
        }
        assert!((state.shift - 0.1).abs() < 1e-12);
        assert_eq!(state.outcomes.len(), 10);
        // Three more failures make the last ten 2 of 10 <= 0.3: in by one step.
        for _ in 0..3 {
            state.record(&rule, 0.1, (-0.5, 0.5), false);
        }
        assert!(state.shift.abs() < 1e-12, "{state:?}");
        // Bounded.
        for _ in 0..100 {
            state.record(&rule, 0.1, (-0.25, 0.5), false);
        }
        assert_eq!(state.shift, -0.25);
    }
}
