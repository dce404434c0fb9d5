//! The AMX bf16 matrix product: run-time detection, the tile kernel and the AVX-512
//! transposes that prepare its operands (and those of [`super::avx512_bf16`], which reads the
//! same layouts); the crate's second `unsafe` leaf (the first is [`super::matmul`]).
//!
//! Stable Rust has no tile intrinsics, so each tile instruction is one `asm!` statement; the
//! compiler never allocates `tmm` registers, so statements cannot clobber each other's tiles.
//! The kernel blocks `C` in 32 x 32 pieces: `tmm0..tmm3` accumulate four 16 x 16 f32 tiles,
//! `tmm4`/`tmm5` hold two 16-row A strips and `tmm6`/`tmm7` two 16-column B strips of one
//! 32-deep k-slice, so each k-slice loads four tiles for four `tdpbf16ps` (what keeps the
//! tile unit busy: 1,250 GFLOP/s on 256^3 here, `cargo bench --bench update -- shapes`).
//!
//! Soundness rests on two things checked here, never assumed: [`available`] has succeeded (the
//! CPU has AMX-BF16 and AVX-512, the OS saves tile state, Linux granted this process the tile
//! data permission), and the operands' lengths match their padded shapes (every public
//! function here asserts them before its first vector or tile instruction).

use std::sync::OnceLock;

use super::bf16::{
    Bf16Packed, Bf16Rows, Destination, TILE_COLUMNS, TILE_DEPTH, TILE_ROWS, round_to_bf16,
};

/// Linux `arch_prctl` codes (arch/x86/include/uapi/asm/prctl.h) and the tile-data feature bit.
#[cfg(all(target_arch = "x86_64", target_os = "linux"))]
const ARCH_GET_XCOMP_PERM: u64 = 0x1022;
#[cfg(all(target_arch = "x86_64", target_os = "linux"))]
const ARCH_REQ_XCOMP_PERM: u64 = 0x1023;
#[cfg(all(target_arch = "x86_64", target_os = "linux"))]
const XFEATURE_XTILEDATA: u64 = 18;
/// XCR0 bits 17 (XTILECFG) and 18 (XTILEDATA): the OS saves and restores tile state.
#[cfg(all(target_arch = "x86_64", target_os = "linux"))]
const XCR0_TILE_BITS: u64 = (1 << 17) | (1 << 18);

/// Whether the AMX kernel may run in this process; the first call does the detection and the
/// Linux permission request, later calls return the cached answer. `Err` says why not.
///
/// Call it once at start-up, before other threads exist (the binary does, in config
/// resolution): the permission covers threads spawned later.
pub(crate) fn available() -> Result<(), &'static str> {
    static STATE: OnceLock<Result<(), &'static str>> = OnceLock::new();
    *STATE.get_or_init(detect)
}

#[cfg(not(all(target_arch = "x86_64", target_os = "linux")))]
fn detect() -> Result<(), &'static str> {
    Err("AMX needs Linux on x86-64")
}

#[cfg(all(target_arch = "x86_64", target_os = "linux"))]
fn detect() -> Result<(), &'static str> {
    use std::arch::x86_64::__cpuid_count;

    let leaf_1 = __cpuid_count(1, 0);
    if leaf_1.ecx & (1 << 27) == 0 {
        return Err("the OS has not enabled XSAVE (CPUID.1:ECX.OSXSAVE = 0)");
    }
    let leaf_7 = __cpuid_count(7, 0);
    let amx_bf16 = leaf_7.edx & (1 << 22) != 0;
    let amx_tile = leaf_7.edx & (1 << 24) != 0;
    if !(amx_bf16 && amx_tile) {
        return Err("the CPU has no AMX-BF16 / AMX-TILE (CPUID.7.0:EDX bits 22, 24)");
    }
    // The operand transposes use AVX-512 and its bf16 conversion.
    super::avx512_bf16::available()?;
    // SAFETY: `xgetbv` with ECX = 0 is defined whenever CPUID.1:ECX.OSXSAVE is set (checked).
    let xcr0 = unsafe { super::avx512_bf16::xgetbv0() };
    if xcr0 & XCR0_TILE_BITS != XCR0_TILE_BITS {
        return Err("the OS does not save AMX tile state (XCR0 bits 17-18 clear)");
    }
    let mut permitted: u64 = 0;
    // SAFETY: `arch_prctl(ARCH_REQ_XCOMP_PERM, 18)` only changes this process's permission to
    // use tile data; `ARCH_GET_XCOMP_PERM` writes one u64 through the pointer, which points at
    // a live local.
    let (request, query) = unsafe {
        (
            libc::syscall(
                libc::SYS_arch_prctl,
                ARCH_REQ_XCOMP_PERM,
                XFEATURE_XTILEDATA,
            ),
            libc::syscall(
                libc::SYS_arch_prctl,
                ARCH_GET_XCOMP_PERM,
                &mut permitted as *mut u64,
            ),
        )
    };
    if request != 0 {
        return Err("Linux refused the AMX tile-data permission (arch_prctl ARCH_REQ_XCOMP_PERM)");
    }
    if query != 0 || permitted & (1 << XFEATURE_XTILEDATA) == 0 {
        return Err("Linux did not grant the AMX tile-data permission");
    }
    Ok(())
}

/// The tile configuration `ldtilecfg` reads (palette 1): 64 bytes, 64-byte aligned.
#[cfg(target_arch = "x86_64")]
#[repr(C, align(64))]
struct TileConfig {
    palette: u8,
    start_row: u8,
    reserved: [u8; 14],
    /// Bytes per row of `tmm0..tmm15`.
    bytes_per_row: [u16; 16],
    /// Rows of `tmm0..tmm15`.
    rows: [u8; 16],
}

/// Every tile used is 16 rows of 64 bytes: C as 16 x 16 f32, A as 16 x 32 bf16, B as 16 pair
/// rows of 16 x 2 bf16.
#[cfg(target_arch = "x86_64")]
const CONFIG: TileConfig = TileConfig {
    palette: 1,
    start_row: 0,
    reserved: [0; 14],
    bytes_per_row: [64, 64, 64, 64, 64, 64, 64, 64, 0, 0, 0, 0, 0, 0, 0, 0],
    rows: [16, 16, 16, 16, 16, 16, 16, 16, 0, 0, 0, 0, 0, 0, 0, 0],
};

/// Bytes in one tile row.
#[cfg(target_arch = "x86_64")]
const ROW_BYTES: usize = 64;

/// `output = a b` for the `a.rows() x b.columns()` row-major f32 `output`, on AMX tiles with f32
/// accumulation.
///
/// # Panics
/// If [`available`] has not succeeded, the inner dimensions differ, or a buffer's length does
/// not match its shape.
pub(crate) fn matmul_bf16(output: &mut [f32], a: &Bf16Rows, b: &Bf16Packed) {
    matmul_bf16_then(output, a, b, |_, _| {});
}

/// [`matmul_bf16`], calling `finish_rows(rows, values)` on each block of at most 32 output rows
/// as soon as they are final (`values` is `output[rows.start * columns..rows.end * columns]`),
/// so an element-wise pass over the product (bias, ReLU, rounding for the next product) reads
/// them from L1 instead of memory. The kernel does not touch those rows again.
///
/// # Panics
/// As [`matmul_bf16`].
pub(crate) fn matmul_bf16_then(
    output: &mut [f32],
    a: &Bf16Rows,
    b: &Bf16Packed,
    finish_rows: impl FnMut(std::ops::Range<usize>, &mut [f32]),
) {
    product(a, b, Destination::Whole(output), finish_rows);
}

/// The product `a b` handed out only block by block: each block of at most 32 rows is written
/// into `block` (rows `b.columns()` apart) and given to `finish_rows(rows, values)`, then
/// overwritten by the next. Where the caller needs only what its pass makes of the product (a
/// hidden layer's bf16 activations, a masked delta), this keeps the f32 product in L1: at
/// batch 2048 a whole 2048 x 256 f32 product is 2 MiB, the size of L2.
///
/// # Panics
/// As [`matmul_bf16`], and if `block` holds fewer than `32 * b.columns()` values.
pub(crate) fn matmul_bf16_blocks(
    a: &Bf16Rows,
    b: &Bf16Packed,
    block: &mut [f32],
    finish_rows: impl FnMut(std::ops::Range<usize>, &mut [f32]),
) {
    assert!(
        block.len() >= 2 * TILE_ROWS * b.columns(),
        "AMX block buffer shorter than 32 rows of the product"
    );
    product(a, b, Destination::Blocks(block), finish_rows);
}

fn product(
    a: &Bf16Rows,
    b: &Bf16Packed,
    destination: Destination<'_>,
    finish_rows: impl FnMut(std::ops::Range<usize>, &mut [f32]),
) {
    if let Err(reason) = available() {
        panic!("AMX kernel called where AMX is unavailable: {reason}");
    }
    let (rows, columns) = (a.rows(), b.columns());
    assert_eq!(a.depth(), b.depth(), "AMX matmul inner dimensions differ");
    match &destination {
        Destination::Whole(output) => {
            assert_eq!(output.len(), rows * columns, "AMX matmul output length")
        }
        Destination::Blocks(block) => assert!(
            block.len() >= 2 * TILE_ROWS * columns,
            "AMX matmul block length"
        ),
    }
    let (padded_rows, stride) = (a.padded_rows(), a.stride());
    let (padded_depth, padded_columns) = (b.padded_depth(), b.padded_columns());
    assert_eq!(stride, padded_depth, "AMX matmul padded depths differ");
    assert!(
        padded_rows.is_multiple_of(TILE_ROWS)
            && padded_rows >= rows
            && stride.is_multiple_of(TILE_DEPTH)
            && padded_columns.is_multiple_of(TILE_COLUMNS)
            && padded_columns >= columns,
        "AMX matmul operand padding"
    );
    assert_eq!(a.data().len(), padded_rows * stride, "AMX A operand length");
    assert_eq!(
        b.data().len(),
        padded_depth / 2 * padded_columns,
        "AMX B operand length"
    );
    assert_eq!(b.strip_length(), padded_depth / 2 * TILE_COLUMNS);
    if rows == 0 || columns == 0 {
        return;
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        let _ = (destination, finish_rows, padded_rows, padded_columns);
        unreachable!("AMX is never available off x86-64 (checked above)");
    }
    #[cfg(target_arch = "x86_64")]
    tile_product(
        (a, b),
        (rows, columns, padded_rows, padded_columns, stride),
        destination,
        finish_rows,
    );
}

/// The tile loop of [`product`], which has checked every length it relies on.
#[cfg(target_arch = "x86_64")]
fn tile_product(
    (a, b): (&Bf16Rows, &Bf16Packed),
    (rows, columns, padded_rows, padded_columns, stride): (usize, usize, usize, usize, usize),
    mut destination: Destination<'_>,
    mut finish_rows: impl FnMut(std::ops::Range<usize>, &mut [f32]),
) {
    let a_row_bytes = stride * 2;
    let output_row_bytes = columns * 4;
    let mut edge = EdgeTile([0.0; TILE_ROWS * TILE_COLUMNS]);
    let a_data = a.data().as_ptr();
    let b_data = b.data().as_ptr();

    // SAFETY: `available()` succeeded (checked by `product`, the only caller, with every
    // length below), so the CPU has AMX and this process may use tile data.
    // Every tile load reads 16 rows of 64 bytes:
    // - A strip at row `r` (< padded_rows, a multiple of 16) and depth `k` (< stride, a
    //   multiple of 32): bytes `[(r * stride + k) * 2, ((r + 15) * stride + k + 32) * 2)`, inside
    //   `a.data()`, whose length `padded_rows * stride` was asserted.
    // - B strip `s` (< padded_columns / 16) at pair row `k / 2`: the 1 KiB (256 pairs) from
    //   pair `s * strip_length + (k / 2) * 16`, inside one strip of `b.data()` (asserted
    //   `padded_depth / 2 * padded_columns` pairs long, strips `strip_length` apart).
    // Stores write 16 rows of 16 f32 straight into the destination only for tiles wholly inside
    // the `rows x columns` product (checked per tile); others go to the local `edge` tile and
    // are copied. A whole destination was asserted `rows * columns` long; a block destination
    // holds product rows `row_block..row_block + 32` at `(row - row_block) * columns`, and was
    // asserted `32 * columns` long. The destination is an exclusive borrow, so nothing else
    // reads it meanwhile.
    unsafe {
        std::arch::asm!("ldtilecfg [{}]", in(reg) &CONFIG as *const TileConfig, options(nostack, readonly));
        for row_block in (0..padded_rows).step_by(2 * TILE_ROWS) {
            let two_rows = row_block + TILE_ROWS < padded_rows;
            for column_block in (0..padded_columns).step_by(2 * TILE_COLUMNS) {
                let two_columns = column_block + TILE_COLUMNS < padded_columns;
                std::arch::asm!("tilezero tmm0", options(nomem, nostack));
                std::arch::asm!("tilezero tmm1", options(nomem, nostack));
                std::arch::asm!("tilezero tmm2", options(nomem, nostack));
                std::arch::asm!("tilezero tmm3", options(nomem, nostack));
                let strip = column_block / TILE_COLUMNS;
                let b_strip = b_data.add(strip * b.strip_length());
                for k in (0..stride).step_by(TILE_DEPTH) {
                    let a_tile = a_data.add(row_block * stride + k);
                    std::arch::asm!("tileloadd tmm4, [{}+ {}*1]", in(reg) a_tile, in(reg) a_row_bytes,
                        options(nostack, readonly));
                    let b_tile = b_strip.add((k / 2) * TILE_COLUMNS);
                    std::arch::asm!("tileloadd tmm6, [{}+ {}*1]", in(reg) b_tile, in(reg) ROW_BYTES,
                        options(nostack, readonly));
                    std::arch::asm!("tdpbf16ps tmm0, tmm4, tmm6", options(nomem, nostack));
                    if two_columns {
                        let b_tile = b_tile.add(b.strip_length());
                        std::arch::asm!("tileloadd tmm7, [{}+ {}*1]", in(reg) b_tile, in(reg) ROW_BYTES,
                            options(nostack, readonly));
                        std::arch::asm!("tdpbf16ps tmm1, tmm4, tmm7", options(nomem, nostack));
                    }
                    if two_rows {
                        let a_tile = a_tile.add(TILE_ROWS * stride);
                        std::arch::asm!("tileloadd tmm5, [{}+ {}*1]", in(reg) a_tile, in(reg) a_row_bytes,
                            options(nostack, readonly));
                        std::arch::asm!("tdpbf16ps tmm2, tmm5, tmm6", options(nomem, nostack));
                        if two_columns {
                            std::arch::asm!("tdpbf16ps tmm3, tmm5, tmm7", options(nomem, nostack));
                        }
                    }
                }
                let blocks = [
                    (0, 0, true),
                    (0, 1, two_columns),
                    (1, 0, two_rows),
                    (1, 1, two_rows && two_columns),
                ];
                for (tile_row, tile_column, used) in blocks {
                    if !used {
                        continue;
                    }
                    let first_row = row_block + tile_row * TILE_ROWS;
                    let first_column = column_block + tile_column * TILE_COLUMNS;
                    let inside =
                        first_row + TILE_ROWS <= rows && first_column + TILE_COLUMNS <= columns;
                    // The destination's row 0 is the product's row `base_row`.
                    let (output, base_row) = match &mut destination {
                        Destination::Whole(output) => (&mut **output, 0),
                        Destination::Blocks(block) => (&mut **block, row_block),
                    };
                    let (target, target_row_bytes) = if inside {
                        (
                            output
                                .as_mut_ptr()
                                .add((first_row - base_row) * columns + first_column),
                            output_row_bytes,
                        )
                    } else {
                        (edge.0.as_mut_ptr(), ROW_BYTES)
                    };
                    match tile_row * 2 + tile_column {
                        0 => {
                            std::arch::asm!("tilestored [{} + {}*1], tmm0", in(reg) target, in(reg) target_row_bytes, options(nostack))
                        }
                        1 => {
                            std::arch::asm!("tilestored [{} + {}*1], tmm1", in(reg) target, in(reg) target_row_bytes, options(nostack))
                        }
                        2 => {
                            std::arch::asm!("tilestored [{} + {}*1], tmm2", in(reg) target, in(reg) target_row_bytes, options(nostack))
                        }
                        _ => {
                            std::arch::asm!("tilestored [{} + {}*1], tmm3", in(reg) target, in(reg) target_row_bytes, options(nostack))
                        }
                    }
                    if !inside {
                        edge.copy_into(
                            output,
                            columns,
                            (first_row - base_row, first_column),
                            rows - base_row,
                        );
                    }
                }
            }
            // These rows are final and still in cache: hand them to the caller's pass.
            let finished = row_block..(row_block + 2 * TILE_ROWS).min(rows);
            if !finished.is_empty() {
                let values = match &mut destination {
                    Destination::Whole(output) => {
                        &mut output[finished.start * columns..finished.end * columns]
                    }
                    Destination::Blocks(block) => &mut block[..finished.len() * columns],
                };
                finish_rows(finished, values);
            }
        }
        std::arch::asm!("tilerelease", options(nomem, nostack));
    }
}

/// One C tile stored aside when it overhangs the output.
#[cfg(target_arch = "x86_64")]
#[repr(C, align(64))]
struct EdgeTile([f32; TILE_ROWS * TILE_COLUMNS]);

#[cfg(target_arch = "x86_64")]
impl EdgeTile {
    /// Copies the part of this tile (placed at `first`) that lies inside the `rows x columns`
    /// row-major `output`.
    fn copy_into(
        &self,
        output: &mut [f32],
        columns: usize,
        (first_row, first_column): (usize, usize),
        rows: usize,
    ) {
        let width = columns.saturating_sub(first_column).min(TILE_COLUMNS);
        let height = rows.saturating_sub(first_row).min(TILE_ROWS);
        for row in 0..height {
            let start = (first_row + row) * columns + first_column;
            output[start..start + width]
                .copy_from_slice(&self.0[row * TILE_COLUMNS..row * TILE_COLUMNS + width]);
        }
    }
}

/// One 16 x 16 block of a transpose, rounded to bf16 (ties to even, as
/// [`super::bf16::round_to_bf16`]): for `i, j < 16`,
/// `out[(first_row + j) * out_stride + first_depth + i]` becomes the bf16 of
/// `source[(first_depth + i) * source_stride + first_row + j]`. The weight gradient's `a^T`
/// operand is the only one that needs a transpose; element by element it costs more than the
/// product itself.
///
/// Where AVX-512 is missing (the layouts are still built by tests on such machines) the same
/// block is written element by element.
///
/// # Panics
/// If the block overhangs either slice.
pub(crate) fn transpose_block_to_bf16(
    source: &[f32],
    source_stride: usize,
    (first_depth, first_row): (usize, usize),
    out: &mut [u16],
    out_stride: usize,
) {
    assert!(
        first_row + 16 <= source_stride
            && (first_depth + 15) * source_stride + first_row + 16 <= source.len(),
        "transpose block outside the source"
    );
    assert!(
        first_depth + 16 <= out_stride
            && (first_row + 15) * out_stride + first_depth + 16 <= out.len(),
        "transpose block outside the output"
    );
    #[cfg(target_arch = "x86_64")]
    if super::avx512_bf16::available().is_ok() {
        // SAFETY: `avx512_bf16::available()` checked AVX-512F/VL and AVX512-BF16; the asserts
        // above bound every row read (16 f32 from `(first_depth + i) * source_stride +
        // first_row`) and written (16 bf16 at `(first_row + j) * out_stride + first_depth`).
        unsafe {
            transpose_block(
                source.as_ptr().add(first_depth * source_stride + first_row),
                source_stride,
                out.as_mut_ptr().add(first_row * out_stride + first_depth),
                out_stride,
            );
        }
        return;
    }
    for i in 0..16 {
        for j in 0..16 {
            out[(first_row + j) * out_stride + first_depth + i] =
                round_to_bf16(source[(first_depth + i) * source_stride + first_row + j]);
        }
    }
}

/// # Safety
/// AVX-512F and AVX512-BF16 present; 16 rows of 16 f32 readable at `source + i * source_stride`
/// and 16 rows of 16 u16 writable at `out + j * out_stride`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512bf16,avx512vl")]
unsafe fn transpose_block(
    source: *const f32,
    source_stride: usize,
    out: *mut u16,
    out_stride: usize,
) {
    use std::arch::x86_64::*;
    // SAFETY (loads): bounds are the caller's contract.
    let rows = std::array::from_fn(|i| unsafe { _mm512_loadu_ps(source.add(i * source_stride)) });
    for (j, values) in transpose16(rows).into_iter().enumerate() {
        // SAFETY: both are plain 256-bit vectors; every bit pattern is valid for either.
        let rounded: __m256i =
            unsafe { std::mem::transmute::<__m256bh, __m256i>(_mm512_cvtneps_pbh(values)) };
        // SAFETY: row j < 16 of the output block, the caller's contract.
        unsafe { _mm256_storeu_si256(out.add(j * out_stride) as *mut __m256i, rounded) };
    }
}

/// One 16 x 16 block of a transpose of 32-bit values (here bf16 pairs): for `j, p < 16`,
/// `out[p * out_stride + j]` becomes `source[(first_row + j) * source_stride + first_column +
/// p]`, with `out` starting at the block. It packs `W^T` for the kernel, whose pairs are
/// neighbours in a row of `W`.
///
/// Where AVX-512 is missing the same block is copied element by element.
///
/// # Panics
/// If the block overhangs either slice.
pub(crate) fn transpose_pair_block(
    source: &[u32],
    source_stride: usize,
    (first_row, first_column): (usize, usize),
    out: &mut [u32],
    out_stride: usize,
) {
    assert!(
        first_column + 16 <= source_stride
            && (first_row + 15) * source_stride + first_column + 16 <= source.len(),
        "transpose block outside the source"
    );
    assert!(
        16 <= out_stride && 15 * out_stride + 16 <= out.len(),
        "transpose block outside the output"
    );
    #[cfg(target_arch = "x86_64")]
    if super::avx512_bf16::available().is_ok() {
        // SAFETY: `avx512_bf16::available()` checked AVX-512F; the asserts bound the 16 rows of
        // 16 values read and written.
        unsafe {
            use std::arch::x86_64::*;
            let base = source
                .as_ptr()
                .add(first_row * source_stride + first_column);
            let rows =
                std::array::from_fn(|j| _mm512_loadu_ps(base.add(j * source_stride) as *const f32));
            for (p, values) in transpose16(rows).into_iter().enumerate() {
                _mm512_storeu_ps(out.as_mut_ptr().add(p * out_stride) as *mut f32, values);
            }
        }
        return;
    }
    for j in 0..16 {
        for p in 0..16 {
            out[p * out_stride + j] = source[(first_row + j) * source_stride + first_column + p];
        }
    }
}

/// The 16 x 16 transpose of 32-bit lanes: element `j` of output `i` is element `i` of input
/// `j`. Shuffles only move bits, so it serves f32 and bf16 pairs alike.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
#[allow(clippy::needless_range_loop)] // Transposes read clearest with explicit indices.
fn transpose16(rows: [std::arch::x86_64::__m512; 16]) -> [std::arch::x86_64::__m512; 16] {
    use std::arch::x86_64::*;
    // Within each 128-bit lane, a 4 x 4 transpose per group of four rows: quads[c][g] holds,
    // in lane l, column 4 l + c of rows 4 g .. 4 g + 3.
    let mut quads = [[_mm512_setzero_ps(); 4]; 4];
    for group in 0..4 {
        let (r0, r1, r2, r3) = (
            rows[4 * group],
            rows[4 * group + 1],
            rows[4 * group + 2],
            rows[4 * group + 3],
        );
        let (low01, high01) = (_mm512_unpacklo_ps(r0, r1), _mm512_unpackhi_ps(r0, r1));
        let (low23, high23) = (_mm512_unpacklo_ps(r2, r3), _mm512_unpackhi_ps(r2, r3));
        let pd = _mm512_castps_pd;
        let ps = _mm512_castpd_ps;
        quads[0][group] = ps(_mm512_unpacklo_pd(pd(low01), pd(low23)));
        quads[1][group] = ps(_mm512_unpackhi_pd(pd(low01), pd(low23)));
        quads[2][group] = ps(_mm512_unpacklo_pd(pd(high01), pd(high23)));
        quads[3][group] = ps(_mm512_unpackhi_pd(pd(high01), pd(high23)));
    }
    // Then a 4 x 4 transpose of the 128-bit lanes: output row 4 l + c is lane l of
    // quads[c][0..4].
    let mut out = [_mm512_setzero_ps(); 16];
    for (column, quad) in quads.iter().enumerate() {
        let s0 = _mm512_shuffle_f32x4::<0x44>(quad[0], quad[1]);
        let s1 = _mm512_shuffle_f32x4::<0xEE>(quad[0], quad[1]);
        let s2 = _mm512_shuffle_f32x4::<0x44>(quad[2], quad[3]);
        let s3 = _mm512_shuffle_f32x4::<0xEE>(quad[2], quad[3]);
        out[column] = _mm512_shuffle_f32x4::<0x88>(s0, s2);
        out[4 + column] = _mm512_shuffle_f32x4::<0xDD>(s0, s2);
        out[8 + column] = _mm512_shuffle_f32x4::<0x88>(s1, s3);
        out[12 + column] = _mm512_shuffle_f32x4::<0xDD>(s1, s3);
    }
    out
}
