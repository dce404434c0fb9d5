//! The one place that calls the `gemm` crate: a safe, bounds-checked matrix product.
//!
//! `gemm::gemm` takes raw pointers and strides. [`MatrixView`] checks once, when it is built,
//! that every element it can address lies inside its slice, so [`matmul`] is sound for any
//! views it is given. Transposes are free: they only swap the strides.

use gemm::Parallelism;

/// A read-only view of a `rows x columns` matrix inside a slice: element `(row, column)` lives at
/// `row * row_stride + column * column_stride`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct MatrixView<'a> {
    data: &'a [f32],
    rows: usize,
    columns: usize,
    row_stride: usize,
    column_stride: usize,
}

impl<'a> MatrixView<'a> {
    /// The first `rows * columns` values of `data` read as a row-major matrix.
    ///
    /// # Panics
    /// If `data` holds fewer than `rows * columns` values.
    pub(crate) fn row_major(data: &'a [f32], rows: usize, columns: usize) -> Self {
        assert!(
            data.len() >= rows * columns,
            "matrix view of {rows} x {columns} over a slice of {} values",
            data.len()
        );
        Self {
            data,
            rows,
            columns,
            row_stride: columns,
            column_stride: 1,
        }
    }

    /// The same elements read as the transposed matrix. It addresses the same set of offsets,
    /// so the bound checked in [`MatrixView::row_major`] still holds.
    pub(crate) fn transpose(self) -> Self {
        Self {
            data: self.data,
            rows: self.columns,
            columns: self.rows,
            row_stride: self.column_stride,
            column_stride: self.row_stride,
        }
    }
}

/// `output = lhs * rhs`, overwriting `output`, a contiguous row-major `lhs.rows x rhs.columns`
/// matrix. Single-threaded: at these sizes the second core is better spent on the simulator.
///
/// # Panics
/// If the inner dimensions differ or `output` has the wrong length.
pub(crate) fn matmul(output: &mut [f32], lhs: MatrixView<'_>, rhs: MatrixView<'_>) {
    let (rows, inner, columns) = (lhs.rows, lhs.columns, rhs.columns);
    assert_eq!(inner, rhs.rows, "matmul inner dimensions differ");
    assert_eq!(
        output.len(),
        rows * columns,
        "matmul output has the wrong length"
    );
    if rows == 0 || columns == 0 {
        return;
    }
    if inner == 0 {
        output.fill(0.0);
        return;
    }
    // SAFETY: `output` is a contiguous `rows x columns` buffer (checked above) that cannot alias
    // the shared borrows `lhs` and `rhs`. Every offset the kernel reads, `i * row_stride +
    // p * column_stride` for `i < rows`, `p < inner` (and likewise for `rhs`), is at most the
    // largest offset of a row-major `rows x columns` matrix, which `MatrixView::row_major`
    // checked against the slice length; `transpose` keeps that set of offsets. With
    // `read_dst = false` the kernel never reads `output`, so its previous contents do not matter.
    unsafe {
        gemm::gemm(
            rows,
            columns,
            inner,
            output.as_mut_ptr(),
            1,
            columns as isize,
            false,
            lhs.data.as_ptr(),
            lhs.column_stride as isize,
            lhs.row_stride as isize,
            rhs.data.as_ptr(),
            rhs.column_stride as isize,
            rhs.row_stride as isize,
            0.0,
            1.0,
            false,
            false,
            false,
            Parallelism::None,
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn naive(lhs: &[f32], rhs: &[f32], rows: usize, inner: usize, columns: usize) -> Vec<f32> {
        let mut out = vec![0.0; rows * columns];
        for i in 0..rows {
            for j in 0..columns {
                out[i * columns + j] = (0..inner)
                    .map(|p| lhs[i * inner + p] * rhs[p * columns + j])
                    .sum();
            }
        }
        out
    }

    #[test]
    fn matches_naive_product_with_and_without_transposes() {
        let (rows, inner, columns) = (3, 4, 5);
        let lhs: Vec<f32> = (0..rows * inner).map(|v| v as f32 * 0.5 - 2.0).collect();
        let rhs: Vec<f32> = (0..inner * columns)
            .map(|v| 1.0 - v as f32 * 0.25)
            .collect();
        let expected = naive(&lhs, &rhs, rows, inner, columns);

        let mut out = vec![f32::NAN; rows * columns];
        matmul(
            &mut out,
            MatrixView::row_major(&lhs, rows, inner),
            MatrixView::row_major(&rhs, inner, columns),
        );
        assert_eq!(out, expected);

        // The same product from stored transposes: lhs^T kept as inner x rows, rhs^T as columns x inner.
        let lhs_t: Vec<f32> = (0..inner * rows)
            .map(|k| lhs[(k % rows) * inner + k / rows])
            .collect();
        let rhs_t: Vec<f32> = (0..columns * inner)
            .map(|k| rhs[(k % inner) * columns + k / inner])
            .collect();
        let mut out_t = vec![f32::NAN; rows * columns];
        matmul(
            &mut out_t,
            MatrixView::row_major(&lhs_t, inner, rows).transpose(),
            MatrixView::row_major(&rhs_t, columns, inner).transpose(),
        );
        assert_eq!(out_t, expected);
    }

    #[test]
    fn empty_inner_dimension_gives_zeros() {
        let mut out = vec![f32::NAN; 6];
        matmul(
            &mut out,
            MatrixView::row_major(&[], 2, 0),
            MatrixView::row_major(&[], 0, 3),
        );
        assert_eq!(out, vec![0.0; 6]);
    }
}
