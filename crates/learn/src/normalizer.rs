//! Running mean / standard-deviation normalisation of observations and goals, as baselines'
//! `her/normalizer.py` with the clipping of `her/ddpg.py::_preprocess_og`.
//!
//! Per dimension the normaliser keeps the running `sum` and `sum_squares` of every row it was fed
//! and one shared `count`. [`Normalizer::recompute_stats`] turns them into
//! `mean = sum / count` and `std = sqrt(max(eps^2, sum_squares / count - mean^2))`;
//! [`Normalizer::normalize_into`] applies the statistics of the last recompute:
//! `clip((clip(x, ±CLIP_OBSERVATION) - mean) / std, ±CLIP_RANGE)`. Raw values are clipped to
//! ±[`CLIP_OBSERVATION`] before they enter the statistics too, as baselines does.
//!
//! Invariants and deliberate details:
//! - Before the first recompute, `mean = 0` and `std = 1` (baselines' variable initialisers).
//! - `count` starts at [`INITIAL_COUNT`] = 1, not 0: baselines initialises its count variable
//!   with `tf.ones_initializer`, i.e. one phantom all-zero sample. Kept so that the statistics
//!   match baselines; its weight is 1 % after the first 100 stored transitions.
//! - Sums are f64 (baselines: f32); with 1e6+ transitions an f32 `sum_squares` loses digits.
//!   Mean and std are stored as f32, and normalisation runs in f32, as in the TF graph.
//! - Single worker: baselines' MPI averaging of the sums is the identity here.

use serde::{Deserialize, Serialize};

/// `norm_eps` in baselines: the floor of the standard deviation.
pub const STD_EPSILON: f64 = 0.01;
/// `clip_obs` in baselines: raw observations and goals are clipped to ±this first.
pub const CLIP_OBSERVATION: f32 = 200.0;
/// `norm_clip` in baselines: normalised values are clipped to ±this.
pub const CLIP_RANGE: f32 = 5.0;
/// Baselines' `count` starts at one (see the module docs).
pub const INITIAL_COUNT: f64 = 1.0;

/// A length mismatch between the data and the normaliser's dimension.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum NormalizerError {
    /// The rows handed in are not a whole number of rows of `dim` values.
    #[error("{what} has {length} values, not a whole number of rows of {dim}")]
    Rows {
        /// Which argument.
        what: &'static str,
        /// Its length.
        length: usize,
        /// The normaliser's dimension.
        dim: usize,
    },
    /// Output and input disagree in the number of rows or columns.
    #[error("{what}: expected {expected} values, got {actual}")]
    Length {
        /// Which argument.
        what: &'static str,
        /// What the other arguments imply.
        expected: usize,
        /// What was handed in.
        actual: usize,
    },
}

/// What a checkpoint stores: the running sums. Mean and std are recomputed from them on restore.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NormalizerState {
    /// Per-dimension sum of the clipped raw values.
    pub sum: Vec<f64>,
    /// Per-dimension sum of their squares.
    pub sum_squares: Vec<f64>,
    /// Rows seen, plus [`INITIAL_COUNT`].
    pub count: f64,
}

/// Running normaliser of `dim`-wide rows; see the module docs.
#[derive(Debug, Clone, PartialEq)]
pub struct Normalizer {
    state: NormalizerState,
    mean: Vec<f32>,
    std: Vec<f32>,
}

impl Normalizer {
    /// A normaliser for rows of `dim` values, with `mean = 0`, `std = 1` until the first
    /// [`Normalizer::recompute_stats`].
    pub fn new(dim: usize) -> Self {
        Self {
            state: NormalizerState {
                sum: vec![0.0; dim],
                sum_squares: vec![0.0; dim],
                count: INITIAL_COUNT,
            },
            mean: vec![0.0; dim],
            std: vec![1.0; dim],
        }
    }

    /// Width of a row.
    pub fn dim(&self) -> usize {
        self.mean.len()
    }

    /// Adds `rows` (`n x dim`, row-major, raw) to the running sums. The statistics used by
    /// [`Normalizer::normalize_into`] change only at the next [`Normalizer::recompute_stats`].
    pub fn update(&mut self, rows: &[f32]) -> Result<(), NormalizerError> {
        let dim = self.dim();
        let row_count = whole_rows("rows", rows.len(), dim)?;
        if dim == 0 {
            return Ok(());
        }
        let NormalizerState {
            sum,
            sum_squares,
            count,
        } = &mut self.state;
        for row in rows.chunks_exact(dim) {
            for ((s, q), &x) in sum.iter_mut().zip(sum_squares.iter_mut()).zip(row) {
                let x = f64::from(clip_observation(x));
                *s += x;
                *q += x * x;
            }
        }
        *count += row_count as f64;
        Ok(())
    }

    /// Recomputes mean and std from the running sums.
    pub fn recompute_stats(&mut self) {
        let count = self.state.count;
        let eps_squared = STD_EPSILON * STD_EPSILON;
        for (((mean, std), &s), &q) in self
            .mean
            .iter_mut()
            .zip(self.std.iter_mut())
            .zip(&self.state.sum)
            .zip(&self.state.sum_squares)
        {
            let m = s / count;
            // max() also catches the small negative variances that cancellation can produce.
            let variance = (q / count - m * m).max(eps_squared);
            *mean = m as f32;
            *std = variance.sqrt() as f32;
        }
    }

    /// Normalises `raw` (`n x dim`) into `out` (`n x dim`).
    pub fn normalize_into(&self, raw: &[f32], out: &mut [f32]) -> Result<(), NormalizerError> {
        let dim = self.dim();
        whole_rows("raw", raw.len(), dim)?;
        if out.len() != raw.len() {
            return Err(NormalizerError::Length {
                what: "out",
                expected: raw.len(),
                actual: out.len(),
            });
        }
        if dim == 0 {
            return Ok(());
        }
        for (raw_row, out_row) in raw.chunks_exact(dim).zip(out.chunks_exact_mut(dim)) {
            self.normalize_row(raw_row, out_row);
        }
        Ok(())
    }

    /// Normalises `raw` (`n x dim`) into columns `first_column..first_column + dim` of `out`, an
    /// `n x out_width` row-major matrix; other columns are untouched. This assembles network
    /// inputs such as `[normalised observation, normalised goal]` without a temporary.
    pub fn normalize_into_columns(
        &self,
        raw: &[f32],
        out: &mut [f32],
        out_width: usize,
        first_column: usize,
    ) -> Result<(), NormalizerError> {
        let dim = self.dim();
        let row_count = whole_rows("raw", raw.len(), dim)?;
        if first_column + dim > out_width {
            return Err(NormalizerError::Length {
                what: "out_width",
                expected: first_column + dim,
                actual: out_width,
            });
        }
        if out.len() != row_count * out_width {
            return Err(NormalizerError::Length {
                what: "out",
                expected: row_count * out_width,
                actual: out.len(),
            });
        }
        if dim == 0 {
            return Ok(());
        }
        for (raw_row, out_row) in raw.chunks_exact(dim).zip(out.chunks_exact_mut(out_width)) {
            self.normalize_row(raw_row, &mut out_row[first_column..first_column + dim]);
        }
        Ok(())
    }

    /// Normalises one row of `dim` values (lengths are the caller's invariant).
    pub(crate) fn normalize_row(&self, raw: &[f32], out: &mut [f32]) {
        for (((o, &x), &mean), &std) in out.iter_mut().zip(raw).zip(&self.mean).zip(&self.std) {
            *o = ((clip_observation(x) - mean) / std).clamp(-CLIP_RANGE, CLIP_RANGE);
        }
    }

    /// Mean of the last recompute.
    pub fn mean(&self) -> &[f32] {
        &self.mean
    }

    /// Standard deviation of the last recompute.
    pub fn std(&self) -> &[f32] {
        &self.std
    }

    /// Rows seen, plus [`INITIAL_COUNT`].
    pub fn count(&self) -> f64 {
        self.state.count
    }

    /// The running sums, for checkpoints.
    pub fn state(&self) -> &NormalizerState {
        &self.state
    }

    /// Restores the running sums and recomputes mean and std from them.
    pub fn restore(&mut self, state: NormalizerState) -> Result<(), NormalizerError> {
        for (what, length) in [
            ("sum", state.sum.len()),
            ("sum_squares", state.sum_squares.len()),
        ] {
            if length != self.dim() {
                return Err(NormalizerError::Length {
                    what,
                    expected: self.dim(),
                    actual: length,
                });
            }
        }
        self.state = state;
        self.recompute_stats();
        Ok(())
    }
}

/// NaN stays NaN (`clamp` propagates it), so a broken observation is not silently mapped to a
/// bound.
fn clip_observation(x: f32) -> f32 {
    x.clamp(-CLIP_OBSERVATION, CLIP_OBSERVATION)
}

fn whole_rows(what: &'static str, length: usize, dim: usize) -> Result<usize, NormalizerError> {
    match dim {
        0 if length == 0 => Ok(0),
        0 => Err(NormalizerError::Rows { what, length, dim }),
        _ if length.is_multiple_of(dim) => Ok(length / dim),
        _ => Err(NormalizerError::Rows { what, length, dim }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn assert_close(actual: &[f32], expected: &[f64], tolerance: f64) {
        assert_eq!(actual.len(), expected.len());
        for (index, (&a, &e)) in actual.iter().zip(expected).enumerate() {
            assert!(
                (f64::from(a) - e).abs() <= tolerance * e.abs().max(1.0),
                "element {index}: {a} vs expected {e}"
            );
        }
    }

    /// Rows [1, 10, 0], [3, -10, 0], [300, 0, 0]; 300 is clipped to 200 first.
    /// count = 1 (initial) + 3 = 4.
    /// column 0: sum = 204, sumsq = 1 + 9 + 40000 = 40010, mean = 51,
    ///           var = 10002.5 - 2601 = 7401.5, std = 86.0319... .
    /// column 1: sum = 0, sumsq = 200, mean = 0, var = 50, std = 7.0710678.
    /// column 2: all zero: var = 0 -> std = eps = 0.01.
    #[test]
    fn statistics_match_hand_computed_values() {
        let mut normalizer = Normalizer::new(3);
        normalizer
            .update(&[1.0, 10.0, 0.0, 3.0, -10.0, 0.0, 300.0, 0.0, 0.0])
            .expect("whole rows");
        // Nothing changes before the recompute.
        assert_eq!(normalizer.mean(), &[0.0; 3]);
        assert_eq!(normalizer.std(), &[1.0; 3]);

        normalizer.recompute_stats();
        assert_eq!(normalizer.count(), 4.0);
        assert_close(normalizer.mean(), &[51.0, 0.0, 0.0], 1e-7);
        assert_close(
            normalizer.std(),
            &[7401.5_f64.sqrt(), 50.0_f64.sqrt(), 0.01],
            1e-7,
        );

        // Column 0 one std above the mean -> 1; column 1: 1000 is clipped to 200 first, then
        // 200 / 7.07 = 28.3 is clipped to 5; column 2: 0.001 / 0.01 = 0.1.
        let mut out = [0.0; 3];
        normalizer
            .normalize_into(&[51.0 + 7401.5_f64.sqrt() as f32, 1000.0, 0.001], &mut out)
            .expect("one row");
        assert_close(&out, &[1.0, 5.0, 0.1], 1e-6);
        // Below the clip range on the other side.
        normalizer
            .normalize_into(&[-1e9, -10.0, 0.0], &mut out)
            .expect("one row");
        assert_close(
            &out,
            &[
                -(200.0 + 51.0) / 7401.5_f64.sqrt(),
                -10.0 / 50.0_f64.sqrt(),
                0.0,
            ],
            1e-6,
        );
    }

    #[test]
    fn normalize_into_columns_fills_only_its_columns() {
        let mut normalizer = Normalizer::new(2);
        normalizer.update(&[2.0, 4.0]).expect("one row");
        normalizer.recompute_stats();
        // count 2: mean = [1, 2], var = [2 - 1, 8 - 4] = [1, 4], std = [1, 2].
        let mut out = vec![9.0; 2 * 4];
        normalizer
            .normalize_into_columns(&[2.0, 4.0, 0.0, 0.0], &mut out, 4, 1)
            .expect("shapes match");
        assert_close(&out, &[9.0, 1.0, 1.0, 9.0, 9.0, -1.0, -1.0, 9.0], 1e-7);
        assert!(matches!(
            normalizer.normalize_into_columns(&[2.0, 4.0], &mut out, 4, 3),
            Err(NormalizerError::Length {
                what: "out_width",
                ..
            })
        ));
    }

    #[test]
    fn rejects_partial_rows_and_restores_state() {
        let mut normalizer = Normalizer::new(2);
        assert!(matches!(
            normalizer.update(&[1.0, 2.0, 3.0]),
            Err(NormalizerError::Rows { .. })
        ));
        assert!(matches!(
            normalizer.normalize_into(&[1.0, 2.0], &mut [0.0; 3]),
            Err(NormalizerError::Length { .. })
        ));
        normalizer
            .update(&[1.0, 2.0, 3.0, 4.0])
            .expect("whole rows");
        normalizer.recompute_stats();

        let mut restored = Normalizer::new(2);
        restored
            .restore(normalizer.state().clone())
            .expect("same dim");
        assert_eq!(restored, normalizer);
        assert!(
            Normalizer::new(3)
                .restore(normalizer.state().clone())
                .is_err()
        );
    }
}
