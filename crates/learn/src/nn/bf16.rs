//! bf16 operands for the AMX tile kernel ([`super::amx`]): rounding, and the two layouts the
//! kernel reads, written by safe loops that the compiler vectorises.
//!
//! The kernel computes `C = A B` with `A` a [`Bf16Rows`] (row-major bf16, rows padded to a
//! multiple of 16 and the depth to a multiple of 32, padding zero) and `B` a [`Bf16Packed`]
//! (the VNNI layout `[columns / 16][depth / 2][16][2]`: each 16-column strip stores the pairs
//! `(B[2p][n], B[2p + 1][n])` side by side, so every 32-deep k-slice of a strip is one
//! contiguous 1 KiB tile). Zero padding makes the padded products exact: padded rows and
//! columns of `C` are never read back, padded depth adds `0 * 0`.
//!
//! Rounding is to nearest, ties to even, as `vcvtneps2bf16` does; NaN stays NaN (quietened),
//! so a diverged network still shows up as a non-finite loss.

/// Rows of an A tile.
pub(crate) const TILE_ROWS: usize = 16;
/// Columns (f32 lanes) of a C or B tile.
pub(crate) const TILE_COLUMNS: usize = 16;
/// bf16 values along the depth in one A tile row (64 bytes).
pub(crate) const TILE_DEPTH: usize = 32;

/// The bf16 nearest to `x` (ties to even), as raw bits.
pub(crate) fn round_to_bf16(x: f32) -> u16 {
    let bits = x.to_bits();
    if x.is_nan() {
        // Keep the sign and the top payload bits; set the quiet bit so the result stays NaN.
        return ((bits >> 16) | 0x0040) as u16;
    }
    let round_half_to_even = 0x7fff + ((bits >> 16) & 1);
    (bits.wrapping_add(round_half_to_even) >> 16) as u16
}

/// The f32 with the same value as the bf16 `bits`.
#[cfg(test)]
pub(crate) fn bf16_to_f32(bits: u16) -> f32 {
    f32::from_bits(u32::from(bits) << 16)
}

/// `x` rounded to bf16 and back: the value the kernel multiplies.
#[cfg(test)]
pub(crate) fn through_bf16(x: f32) -> f32 {
    bf16_to_f32(round_to_bf16(x))
}

/// Where a bf16 kernel's product stores C: both kernels (AMX tiles, AVX512-BF16) take it.
pub(crate) enum Destination<'o> {
    /// The whole `rows x columns` product.
    Whole(&'o mut [f32]),
    /// One block of 32 rows at a time (`32 * columns` values at least).
    Blocks(&'o mut [f32]),
}
/// A `rows x depth` matrix in bf16, row-major with padded row stride (the kernel's A operand).
#[derive(Debug, Clone, Default, PartialEq)]
pub(crate) struct Bf16Rows {
    data: Vec<u16>,
    rows: usize,
    depth: usize,
}

impl Bf16Rows {
    /// Rows actually meaningful.
    pub(crate) fn rows(&self) -> usize {
        self.rows
    }

    /// Values per row actually meaningful (the product's inner dimension).
    pub(crate) fn depth(&self) -> usize {
        self.depth
    }

    /// Rows stored, a multiple of [`TILE_ROWS`].
    pub(crate) fn padded_rows(&self) -> usize {
        self.rows.next_multiple_of(TILE_ROWS)
    }

    /// Values per stored row, a multiple of [`TILE_DEPTH`].
    pub(crate) fn stride(&self) -> usize {
        self.depth.next_multiple_of(TILE_DEPTH)
    }

    /// `padded_rows() * stride()` values.
    pub(crate) fn data(&self) -> &[u16] {
        &self.data
    }

    /// Sets the shape and zeroes the padding; returns the stored rows, `stride()` apart. The
    /// buffer only grows, so steady-state calls do not allocate.
    fn reshape(&mut self, rows: usize, depth: usize) -> &mut [u16] {
        self.rows = rows;
        self.depth = depth;
        let length = self.padded_rows() * self.stride();
        if self.data.len() < length {
            self.data.resize(length, 0);
        }
        self.data.truncate(length);
        let stride = self.stride();
        if stride > depth {
            for row in self.data.chunks_exact_mut(stride) {
                row[depth..].fill(0);
            }
        }
        self.data[rows * stride..].fill(0);
        &mut self.data
    }

    /// Rounds the row-major `rows x depth` matrix `source` into this buffer.
    pub(crate) fn fill_from(&mut self, source: &[f32], rows: usize, depth: usize) {
        assert_eq!(source.len(), rows * depth, "bf16 rows: source length");
        let stride = self.stride_for(depth);
        let data = self.reshape(rows, depth);
        if depth == 0 {
            return;
        }
        for (out_row, row) in data
            .chunks_exact_mut(stride)
            .zip(source.chunks_exact(depth))
        {
            for (out, &x) in out_row.iter_mut().zip(row) {
                *out = round_to_bf16(x);
            }
        }
    }

    /// Rounds the transpose of the row-major `depth x rows` matrix `source` into this buffer
    /// (the weight gradient's `a^T`, whose depth is the batch). Whole 16 x 16 blocks go through
    /// the AVX-512 transpose (AMX machines have it; elsewhere, where only tests call this, a
    /// plain copy), the ragged edges element by element.
    pub(crate) fn fill_from_transpose(&mut self, source: &[f32], rows: usize, depth: usize) {
        assert_eq!(source.len(), rows * depth, "bf16 rows: source length");
        self.reshape(rows, depth);
        if rows > 0 {
            self.write_transposed_rows(0, source);
        }
    }

    /// Writes consecutive rows of the transpose: `values` holds source rows
    /// `first_depth..first_depth + n` of a row-major `depth x rows()` matrix (`n * rows()`
    /// values, e.g. a block of a layer's activations with the batch as depth), and they become
    /// columns `first_depth..` of this `rows() x depth()` buffer, rounded to bf16. The shape
    /// must have been set by [`Bf16Rows::rows_mut`]; every column must be written once before
    /// the buffer is read.
    pub(crate) fn write_transposed_rows(&mut self, first_depth: usize, values: &[f32]) {
        let (rows, stride) = (self.rows, self.stride());
        assert!(
            rows > 0
                && values.len().is_multiple_of(rows)
                && first_depth + values.len() / rows <= self.depth,
            "bf16 rows: transposed rows outside the matrix"
        );
        const BLOCK: usize = 16;
        let count = values.len() / rows;
        let (full_rows, full_count) = (rows - rows % BLOCK, count - count % BLOCK);
        let data = &mut self.data[first_depth..];
        for k_start in (0..full_count).step_by(BLOCK) {
            for row_start in (0..full_rows).step_by(BLOCK) {
                super::amx::transpose_block_to_bf16(
                    values,
                    rows,
                    (k_start, row_start),
                    data,
                    stride,
                );
            }
        }
        for row in 0..rows {
            let k_from = if row < full_rows { full_count } else { 0 };
            for k in k_from..count {
                data[row * stride + k] = round_to_bf16(values[k * rows + row]);
            }
        }
    }

    /// Sets this buffer to the transpose of `source` (exact: both are bf16).
    pub(crate) fn fill_transposed_from(&mut self, source: &Bf16Rows) {
        let (rows, depth, source_stride) = (source.depth, source.rows, source.stride());
        let stride = self.stride_for(depth);
        let data = self.reshape(rows, depth);
        for (k, source_row) in source
            .data
            .chunks_exact(source_stride)
            .take(depth)
            .enumerate()
        {
            for (row, &value) in source_row[..rows].iter().enumerate() {
                data[row * stride + k] = value;
            }
        }
    }

    fn stride_for(&self, depth: usize) -> usize {
        depth.next_multiple_of(TILE_DEPTH)
    }

    /// Mutable access for fused passes that write the rows themselves: sets the shape, zeroes
    /// the padding and returns the stored rows, `stride()` apart.
    pub(crate) fn rows_mut(&mut self, rows: usize, depth: usize) -> &mut [u16] {
        self.reshape(rows, depth)
    }
}

/// A `depth x columns` matrix in bf16, in the VNNI tile layout (the kernel's B operand). Each
/// `u32` is one pair: the bf16 of an even depth index in its low half (the lower address),
/// the next depth index's in its high half.
#[derive(Debug, Clone, Default)]
pub(crate) struct Bf16Packed {
    data: Vec<u32>,
    depth: usize,
    columns: usize,
    /// Rows of pairs, kept between calls of [`Bf16Packed::fill_from_transpose`].
    scratch: Vec<u32>,
}

/// Equal shapes and contents; the scratch is not part of the value.
impl PartialEq for Bf16Packed {
    fn eq(&self, other: &Self) -> bool {
        (self.depth, self.columns, &self.data) == (other.depth, other.columns, &other.data)
    }
}

/// Two bf16 values as one VNNI pair.
fn pair(even: f32, odd: f32) -> u32 {
    u32::from(round_to_bf16(even)) | (u32::from(round_to_bf16(odd)) << 16)
}

impl Bf16Packed {
    /// The product's inner dimension.
    pub(crate) fn depth(&self) -> usize {
        self.depth
    }

    /// Columns actually meaningful.
    pub(crate) fn columns(&self) -> usize {
        self.columns
    }

    /// Depth stored, a multiple of [`TILE_DEPTH`].
    pub(crate) fn padded_depth(&self) -> usize {
        self.depth.next_multiple_of(TILE_DEPTH)
    }

    /// Columns stored, a multiple of [`TILE_COLUMNS`].
    pub(crate) fn padded_columns(&self) -> usize {
        self.columns.next_multiple_of(TILE_COLUMNS)
    }

    /// `padded_depth() / 2 * padded_columns()` pairs.
    pub(crate) fn data(&self) -> &[u32] {
        &self.data
    }

    /// Pairs in one 16-column strip: `padded_depth() / 2` rows of 16.
    pub(crate) fn strip_length(&self) -> usize {
        self.padded_depth() / 2 * TILE_COLUMNS
    }

    /// Sets the shape. The fills write every pair inside `depth x columns` and never the
    /// padding, so the padding is zeroed only when the shape changes.
    fn reshape(&mut self, depth: usize, columns: usize) {
        if (depth, columns) == (self.depth, self.columns) && !self.data.is_empty() {
            return;
        }
        self.depth = depth;
        self.columns = columns;
        let length = self.padded_depth() / 2 * self.padded_columns();
        self.data.clear();
        self.data.resize(length, 0);
    }

    /// Packs the row-major `depth x columns` matrix `source` (weights `W`, or a layer's delta
    /// with the batch as depth).
    pub(crate) fn fill_from(&mut self, source: &[f32], depth: usize, columns: usize) {
        assert_eq!(source.len(), depth * columns, "bf16 pack: source length");
        self.prepare(depth, columns);
        self.write_rows(0, source);
    }

    /// Sets the shape for [`Bf16Packed::write_rows`] calls that will cover every row.
    pub(crate) fn prepare(&mut self, depth: usize, columns: usize) {
        self.reshape(depth, columns);
    }

    /// Packs rows `first_row..` of the matrix (an even `first_row`; whole rows of `columns`
    /// values in `rows`). Two rows at a time give one pair row per strip; a lone last row of
    /// the matrix pairs with zeros.
    pub(crate) fn write_rows(&mut self, first_row: usize, rows: &[f32]) {
        let columns = self.columns;
        assert!(
            first_row.is_multiple_of(2)
                && rows.len().is_multiple_of(columns.max(1))
                && first_row * columns + rows.len() <= self.depth * columns,
            "bf16 pack: rows outside the matrix"
        );
        if columns == 0 {
            return;
        }
        let strip_length = self.strip_length();
        for (offset, rows) in rows.chunks(2 * columns).enumerate() {
            let index = first_row / 2 + offset;
            let (even, odd) = rows.split_at(columns);
            for (strip, out) in self.data.chunks_exact_mut(strip_length).enumerate() {
                let first = strip * TILE_COLUMNS;
                let width = (columns - first).min(TILE_COLUMNS);
                let out = &mut out[index * TILE_COLUMNS..index * TILE_COLUMNS + width];
                let even = &even[first..first + width];
                if odd.is_empty() {
                    for (out, &e) in out.iter_mut().zip(even) {
                        *out = pair(e, 0.0);
                    }
                } else {
                    for ((out, &e), &o) in out.iter_mut().zip(even).zip(&odd[first..first + width])
                    {
                        *out = pair(e, o);
                    }
                }
            }
        }
    }

    /// Packs the transpose of the row-major `columns x depth` matrix `source` (`W^T`, for
    /// back-propagating through a layer): a pair is two neighbours of one source row, so the
    /// rows are paired first, then whole 16 x 16 blocks of pairs go through the AVX-512
    /// transpose and the ragged edges pair by pair.
    pub(crate) fn fill_from_transpose(&mut self, source: &[f32], depth: usize, columns: usize) {
        assert_eq!(source.len(), depth * columns, "bf16 pack: source length");
        self.reshape(depth, columns);
        if depth == 0 {
            return;
        }
        let strip_length = self.strip_length();
        let pairs_per_row = depth.div_ceil(2);
        let scratch = &mut self.scratch;
        scratch.clear();
        scratch.resize(columns * pairs_per_row, 0);
        // A row of pairs is the row rounded to bf16, two values per u32 (little-endian: the
        // even index in the low half), plus a zero when the depth is odd.
        let halves: &mut [u16] = bytemuck::cast_slice_mut(scratch.as_mut_slice());
        for (out_row, row) in halves
            .chunks_exact_mut(2 * pairs_per_row)
            .zip(source.chunks_exact(depth))
        {
            for (out, &x) in out_row.iter_mut().zip(row) {
                *out = round_to_bf16(x);
            }
        }
        let (full_columns, full_pairs) = (
            columns - columns % TILE_COLUMNS,
            pairs_per_row - pairs_per_row % TILE_COLUMNS,
        );
        for first_column in (0..full_columns).step_by(TILE_COLUMNS) {
            let strip = &mut self.data[(first_column / TILE_COLUMNS) * strip_length..];
            for first_pair in (0..full_pairs).step_by(TILE_COLUMNS) {
                super::amx::transpose_pair_block(
                    scratch,
                    pairs_per_row,
                    (first_column, first_pair),
                    &mut strip[first_pair * TILE_COLUMNS..],
                    TILE_COLUMNS,
                );
            }
        }
        for column in 0..columns {
            let out =
                &mut self.data[(column / TILE_COLUMNS) * strip_length + column % TILE_COLUMNS..];
            let pair_from = if column < full_columns { full_pairs } else { 0 };
            for index in pair_from..pairs_per_row {
                out[index * TILE_COLUMNS] = scratch[column * pairs_per_row + index];
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rounding_is_to_nearest_with_ties_to_even() {
        // 1 + 2^-8 is exactly half-way between 1 and 1 + 2^-7: ties go to the even mantissa (1).
        assert_eq!(round_to_bf16(1.0 + 2f32.powi(-8)), round_to_bf16(1.0));
        // 1 + 3 * 2^-8 is half-way between 1 + 2^-7 (odd) and 1 + 2^-6 (even): goes up.
        assert_eq!(through_bf16(1.0 + 3.0 * 2f32.powi(-8)), 1.0 + 2f32.powi(-6));
        // Just above half-way rounds up.
        assert_eq!(
            through_bf16(1.0 + 2f32.powi(-8) + 2f32.powi(-20)),
            1.0 + 2f32.powi(-7)
        );
        assert_eq!(through_bf16(-2.5), -2.5);
        assert!(through_bf16(f32::NAN).is_nan());
        assert!(through_bf16(-f32::NAN).is_nan());
        assert_eq!(through_bf16(f32::INFINITY), f32::INFINITY);
        assert_eq!(
            through_bf16(f32::MAX),
            f32::INFINITY,
            "rounds past the largest bf16"
        );
        for x in [0.1_f32, -3.7, 1e-3, 123.456] {
            assert!(((through_bf16(x) - x) / x).abs() <= 2f32.powi(-9));
        }
    }

    #[test]
    fn layouts_place_every_value_and_zero_the_padding() {
        let (depth, columns) = (35, 19);
        // Small integers are exact in bf16 (8 significant bits), so every value is recognisable.
        let source: Vec<f32> = (0..depth * columns).map(|v| (v % 251) as f32).collect();
        let at = |k: usize, n: usize| source[k * columns + n];

        let mut packed = Bf16Packed::default();
        packed.fill_from(&source, depth, columns);
        let mut transposed = Bf16Packed::default();
        let source_t: Vec<f32> = (0..columns * depth)
            .map(|i| at(i % depth, i / depth))
            .collect();
        transposed.fill_from_transpose(&source_t, depth, columns);
        assert_eq!(packed, transposed);
        assert_eq!(packed.data().len(), 64 * 32 / 2);
        for k in 0..packed.padded_depth() {
            for n in 0..packed.padded_columns() {
                let pair = packed.data()[(n / 16) * packed.strip_length() + (k / 2) * 16 + n % 16];
                let half = if k % 2 == 0 {
                    pair & 0xffff
                } else {
                    pair >> 16
                };
                let expected = if k < depth && n < columns {
                    at(k, n)
                } else {
                    0.0
                };
                assert_eq!(bf16_to_f32(half as u16), expected, "({k}, {n})");
            }
        }
        // Refilling the same shape keeps the padding zero.
        let doubled: Vec<f32> = source.iter().map(|x| 2.0 * x).collect();
        packed.fill_from(&doubled, depth, columns);
        let mut fresh = Bf16Packed::default();
        fresh.fill_from(&doubled, depth, columns);
        assert_eq!(packed, fresh);

        let mut rows = Bf16Rows::default();
        rows.fill_from(&source, depth, columns);
        let mut rows_t = Bf16Rows::default();
        rows_t.fill_from_transpose(&source_t, depth, columns);
        assert_eq!(rows, rows_t);
        assert_eq!((rows.padded_rows(), rows.stride()), (48, 32));
        for r in 0..48 {
            for c in 0..32 {
                let expected = if r < depth && c < columns {
                    at(r, c)
                } else {
                    0.0
                };
                assert_eq!(bf16_to_f32(rows.data()[r * 32 + c]), expected, "({r}, {c})");
            }
        }
        // Reuse with a smaller shape re-zeroes the padding.
        rows.fill_from(&[1.0; 6], 2, 3);
        assert_eq!(rows.data().len(), 16 * 32);
        assert_eq!(
            rows.data().iter().map(|&b| bf16_to_f32(b)).sum::<f32>(),
            6.0
        );
    }
}
