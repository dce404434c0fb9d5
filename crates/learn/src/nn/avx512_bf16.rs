//! The AVX512-BF16 matrix product and AVX-512 detection: the kernel for CPUs with
//! `vdpbf16ps` but no AMX tiles (AMD Zen 4 and 5, Intel from Cooper Lake on); the crate's third
//! `unsafe` leaf (after [`super::matmul`] and [`super::amx`]).
//!
//! It reads the very operands the tile kernel reads ([`Bf16Rows`] for A, the VNNI pairs of
//! [`Bf16Packed`] for B), so the network code is the same for both: one 16-column strip's pair
//! row is exactly one 512-bit register, and `vdpbf16ps` multiplies it by one broadcast A pair
//! into 16 f32 accumulators, at twice the f32 FMA rate. The micro-kernel keeps an 8-row by
//! 48-column block of C in 24 registers (so loads, 3 vectors and 8 broadcasts, stay far below
//! the 24 dot products they feed, and 24 independent chains hide the instruction's latency).
//!
//! Soundness rests on two things checked here, never assumed: [`available`] has succeeded (the
//! CPU has AVX-512F/BW/VL and AVX512-BF16 and the OS saves the AVX-512 register state), and
//! the operands' lengths match their padded shapes (asserted before the first vector
//! instruction). Off x86-64 detection always fails and the kernel code is compiled out.

use std::ops::Range;
use std::sync::OnceLock;

use super::bf16::{Bf16Packed, Bf16Rows, Destination, TILE_COLUMNS, TILE_DEPTH, TILE_ROWS};

/// Rows of C one call of the micro-kernel computes.
#[cfg(target_arch = "x86_64")]
const MICRO_ROWS: usize = 8;
/// 16-column strips of C one call of the micro-kernel computes (at most).
#[cfg(target_arch = "x86_64")]
const MICRO_STRIPS: usize = 3;
/// Rows handed to `finish_rows` at a time: the tile kernel's block, so the passes over the
/// product see the same blocks on either kernel.
const BLOCK_ROWS: usize = 2 * TILE_ROWS;

/// XCR0 bits the OS must set for AVX-512 code: SSE (1), AVX (2), opmask (5), ZMM_Hi256 (6),
/// Hi16_ZMM (7).
#[cfg(target_arch = "x86_64")]
const XCR0_AVX512_BITS: u64 = (1 << 1) | (1 << 2) | (1 << 5) | (1 << 6) | (1 << 7);

/// Whether the AVX512-BF16 kernel (and the AVX-512 transposes both bf16 kernels use) may run
/// here; the first call detects, later calls return the cached answer. `Err` says why not.
pub(crate) fn available() -> Result<(), &'static str> {
    static STATE: OnceLock<Result<(), &'static str>> = OnceLock::new();
    *STATE.get_or_init(detect)
}

#[cfg(not(target_arch = "x86_64"))]
fn detect() -> Result<(), &'static str> {
    Err("AVX512-BF16 needs an x86-64 CPU")
}

#[cfg(target_arch = "x86_64")]
fn detect() -> Result<(), &'static str> {
    use std::arch::x86_64::__cpuid_count;

    let leaf_1 = __cpuid_count(1, 0);
    if leaf_1.ecx & (1 << 27) == 0 {
        return Err("the OS has not enabled XSAVE (CPUID.1:ECX.OSXSAVE = 0)");
    }
    if __cpuid_count(0, 0).eax < 7 {
        return Err("the CPU has no AVX-512 (no CPUID leaf 7)");
    }
    let leaf_7 = __cpuid_count(7, 0);
    let (f, bw, vl) = (
        leaf_7.ebx & (1 << 16) != 0,
        leaf_7.ebx & (1 << 30) != 0,
        leaf_7.ebx & (1 << 31) != 0,
    );
    if !(f && bw && vl) {
        return Err("the CPU has no AVX-512F/BW/VL (CPUID.7.0:EBX bits 16, 30, 31)");
    }
    // Sub-leaf 1 exists only where sub-leaf 0 reports it (EAX = highest sub-leaf).
    if leaf_7.eax < 1 || __cpuid_count(7, 1).eax & (1 << 5) == 0 {
        return Err("the CPU has no AVX512-BF16 (CPUID.7.1:EAX bit 5)");
    }
    // SAFETY: `xgetbv` with ECX = 0 is defined whenever CPUID.1:ECX.OSXSAVE is set (checked).
    let xcr0 = unsafe { xgetbv0() };
    if xcr0 & XCR0_AVX512_BITS != XCR0_AVX512_BITS {
        return Err("the OS does not save AVX-512 register state (XCR0 bits 1, 2, 5-7)");
    }
    // The same facts as the standard library sees them, which `#[target_feature]` code relies
    // on; they agree with the bits above unless the environment masks features.
    if !(is_x86_feature_detected!("avx512f")
        && is_x86_feature_detected!("avx512bw")
        && is_x86_feature_detected!("avx512vl")
        && is_x86_feature_detected!("avx512bf16"))
    {
        return Err("the standard library's detection reports no AVX-512F/BW/VL/BF16");
    }
    Ok(())
}

/// XCR0, read with `xgetbv` (an `asm!` statement: the `_xgetbv` intrinsic needs the `xsave`
/// target feature, which this function cannot assume).
///
/// # Safety
/// CPUID.1:ECX.OSXSAVE must be set, or the instruction faults.
#[cfg(target_arch = "x86_64")]
pub(crate) unsafe fn xgetbv0() -> u64 {
    let (low, high): (u32, u32);
    // SAFETY: the caller guarantees OSXSAVE; the instruction reads XCR0 into EDX:EAX only.
    unsafe {
        std::arch::asm!("xgetbv", in("ecx") 0u32, out("eax") low, out("edx") high,
            options(nomem, nostack, preserves_flags));
    }
    (u64::from(high) << 32) | u64::from(low)
}

/// `output = a b` for the `a.rows() x b.columns()` row-major f32 `output`, bf16 products with
/// f32 accumulation.
///
/// # Panics
/// If [`available`] has not succeeded, the inner dimensions differ, or a buffer's length does
/// not match its shape.
pub(crate) fn matmul_bf16(output: &mut [f32], a: &Bf16Rows, b: &Bf16Packed) {
    product(a, b, Destination::Whole(output), |_, _| {});
}

/// The product `a b` handed out block by block, as [`super::amx::matmul_bf16_blocks`]: each
/// block of at most 32 rows is written into `block` (rows `b.columns()` apart), given to
/// `finish_rows(rows, values)`, then overwritten by the next.
///
/// # Panics
/// As [`matmul_bf16`], and if `block` holds fewer than `32 * b.columns()` values.
pub(crate) fn matmul_bf16_blocks(
    a: &Bf16Rows,
    b: &Bf16Packed,
    block: &mut [f32],
    finish_rows: impl FnMut(Range<usize>, &mut [f32]),
) {
    product(a, b, Destination::Blocks(block), finish_rows);
}

fn product(
    a: &Bf16Rows,
    b: &Bf16Packed,
    destination: Destination<'_>,
    finish_rows: impl FnMut(Range<usize>, &mut [f32]),
) {
    if let Err(reason) = available() {
        panic!("AVX512-BF16 kernel called where it cannot run: {reason}");
    }
    let (rows, columns) = (a.rows(), b.columns());
    assert_eq!(a.depth(), b.depth(), "bf16 matmul inner dimensions differ");
    match &destination {
        Destination::Whole(output) => {
            assert_eq!(output.len(), rows * columns, "bf16 matmul output length")
        }
        Destination::Blocks(block) => assert!(
            block.len() >= BLOCK_ROWS * columns,
            "bf16 matmul block buffer shorter than 32 rows of the product"
        ),
    }
    let (padded_rows, stride) = (a.padded_rows(), a.stride());
    let (padded_depth, padded_columns) = (b.padded_depth(), b.padded_columns());
    assert_eq!(stride, padded_depth, "bf16 matmul padded depths differ");
    assert!(
        padded_rows.is_multiple_of(TILE_ROWS)
            && padded_rows >= rows
            && stride.is_multiple_of(TILE_DEPTH)
            && padded_columns.is_multiple_of(TILE_COLUMNS)
            && padded_columns >= columns,
        "bf16 matmul operand padding"
    );
    assert_eq!(
        a.data().len(),
        padded_rows * stride,
        "bf16 A operand length"
    );
    assert_eq!(
        b.data().len(),
        padded_depth / 2 * padded_columns,
        "bf16 B operand length"
    );
    assert_eq!(b.strip_length(), padded_depth / 2 * TILE_COLUMNS);
    if rows == 0 || columns == 0 {
        return;
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        let _ = (destination, finish_rows, padded_rows);
        unreachable!("AVX512-BF16 is never available off x86-64 (checked above)");
    }
    #[cfg(target_arch = "x86_64")]
    // SAFETY: `available()` succeeded and every length the loop relies on was asserted above.
    unsafe {
        blocked_product(a, b, (rows, columns, padded_rows), destination, finish_rows);
    }
}

/// The loops of [`product`]: 32-row blocks, then 48-column groups of strips (so the B strips
/// stay in L1 across the block's four row groups), then 8-row groups.
///
/// # Safety
/// [`available`] has succeeded; `a` and `b` are `padded_rows x stride` and
/// `stride/2 x padded_columns` pairs as [`product`] asserts; a whole destination is
/// `rows * columns` values long, a block one at least `32 * columns`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512bf16")]
unsafe fn blocked_product(
    a: &Bf16Rows,
    b: &Bf16Packed,
    (rows, columns, padded_rows): (usize, usize, usize),
    mut destination: Destination<'_>,
    mut finish_rows: impl FnMut(Range<usize>, &mut [f32]),
) {
    let stride = a.stride();
    // The depth padding is zero, so only pairs holding a real depth index are multiplied (the
    // tiles must take all 32; a depth-4 product here does 2 pairs, not 16).
    let pairs = a.depth().div_ceil(2);
    let strips = columns.div_ceil(TILE_COLUMNS);
    let (a_data, b_data) = (a.data().as_ptr(), b.data().as_ptr());
    let strip_length = b.strip_length();
    for row_block in (0..padded_rows).step_by(BLOCK_ROWS) {
        let block_end = (row_block + BLOCK_ROWS).min(padded_rows);
        // The destination's row 0 is the product's row `base_row`.
        let (output, base_row) = match &mut destination {
            Destination::Whole(output) => (&mut **output, 0),
            Destination::Blocks(block) => (&mut **block, row_block),
        };
        let output = output.as_mut_ptr();
        for first_strip in (0..strips).step_by(MICRO_STRIPS) {
            let group = (strips - first_strip).min(MICRO_STRIPS);
            let mut masks = [0u16; MICRO_STRIPS];
            for (index, mask) in masks.iter_mut().enumerate().take(group) {
                let width = (columns - (first_strip + index) * TILE_COLUMNS).min(TILE_COLUMNS);
                *mask = ((1u32 << width) - 1) as u16;
            }
            // Padded rows are a multiple of 16, so every 8-row group lies inside them; rows past
            // `rows` are computed (their A rows are zero) but not stored.
            for first_row in (row_block..block_end).step_by(MICRO_ROWS) {
                let stored_rows = rows.saturating_sub(first_row).min(MICRO_ROWS);
                if stored_rows == 0 {
                    break;
                }
                // SAFETY, reads: A rows `first_row..first_row + 8` (< padded_rows) at pairs
                // `0..pairs` (`pairs <= stride / 2`), inside `a.data()` (`padded_rows * stride`
                // values); B strips `first_strip..first_strip + group` (< padded_columns / 16) at
                // pair rows `0..pairs`, each strip `strip_length` pairs, inside `b.data()`.
                // Writes: rows `first_row..first_row + stored_rows` (< rows) of the destination
                // at `(row - base_row) * columns`, strip columns masked to `< columns`; for a
                // block destination `row - base_row < 32` and it is `32 * columns` long.
                let tile = Tile {
                    a: unsafe { a_data.add(first_row * stride) },
                    a_stride: stride,
                    b: unsafe { b_data.add(first_strip * strip_length) },
                    strip_length,
                    pairs,
                    out: unsafe {
                        output.add((first_row - base_row) * columns + first_strip * TILE_COLUMNS)
                    },
                    out_stride: columns,
                    stored_rows,
                    masks,
                };
                unsafe {
                    match group {
                        1 => micro_kernel::<1>(&tile),
                        2 => micro_kernel::<2>(&tile),
                        _ => micro_kernel::<MICRO_STRIPS>(&tile),
                    }
                }
            }
        }
        let finished = row_block..block_end.min(rows);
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
}

/// One micro-kernel call's operands: 8 rows of A from `a` (`a_stride` bf16 apart), `STRIPS`
/// strips of B pairs from `b` (`strip_length` pairs apart), `pairs` pair rows deep; C rows
/// `out_stride` f32 apart, of which `stored_rows` are written, strip `s` under `masks[s]`.
#[cfg(target_arch = "x86_64")]
struct Tile {
    a: *const u16,
    a_stride: usize,
    b: *const u32,
    strip_length: usize,
    pairs: usize,
    out: *mut f32,
    out_stride: usize,
    stored_rows: usize,
    masks: [u16; MICRO_STRIPS],
}

/// `C = A B` on one 8-row, `STRIPS`-strip piece of C, accumulated in registers over the whole
/// depth and stored once.
///
/// # Safety
/// AVX-512F and AVX512-BF16 present; every address `tile` describes is readable (A, B) or
/// writable (C rows below `stored_rows`, lanes under the masks).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512bf16")]
#[allow(clippy::needless_range_loop)] // Register blocks read clearest with explicit indices.
unsafe fn micro_kernel<const STRIPS: usize>(tile: &Tile) {
    use std::arch::x86_64::*;
    let mut sums = [[_mm512_setzero_ps(); STRIPS]; MICRO_ROWS];
    for pair in 0..tile.pairs {
        // SAFETY: inside the strips, the caller's contract; pair rows are 16 u32 = 64 bytes.
        let b: [__m512bh; STRIPS] = std::array::from_fn(|strip| unsafe {
            let row = tile.b.add(strip * tile.strip_length + pair * TILE_COLUMNS);
            std::mem::transmute::<__m512, __m512bh>(_mm512_loadu_ps(row.cast::<f32>()))
        });
        for row in 0..MICRO_ROWS {
            // SAFETY: the pair `(A[row][2 pair], A[row][2 pair + 1])` lies inside the row.
            let a_pair = unsafe {
                tile.a
                    .add(row * tile.a_stride + 2 * pair)
                    .cast::<i32>()
                    .read_unaligned()
            };
            // SAFETY: both are plain 512-bit vectors; every bit pattern is valid for either.
            let a = unsafe { std::mem::transmute::<__m512i, __m512bh>(_mm512_set1_epi32(a_pair)) };
            for strip in 0..STRIPS {
                sums[row][strip] = _mm512_dpbf16_ps(sums[row][strip], a, b[strip]);
            }
        }
    }
    for row in 0..tile.stored_rows {
        for strip in 0..STRIPS {
            // SAFETY: row < stored_rows and the mask keeps the lanes inside the row, the
            // caller's contract; masked-off lanes are not accessed.
            unsafe {
                _mm512_mask_storeu_ps(
                    tile.out.add(row * tile.out_stride + strip * TILE_COLUMNS),
                    tile.masks[strip],
                    sums[row][strip],
                );
            }
        }
    }
}
