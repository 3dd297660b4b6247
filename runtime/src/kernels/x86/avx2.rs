//! The x86-64 AVX2 kernels (`VPMADDWD`): with `kernels::cortex_m::asm`,
//! `kernels::cortex_m::gates`, `kernels::mve::asm`, `kernels::x86::vnni` and
//! `kernels::x86::cpu`, one of the modules of the runtime with `unsafe` code.
//!
//! Built into every x86-64 build, as `#[target_feature(enable = "avx2")]`
//! functions whatever the build's own target features, and run only
//! while `kernels::x86::cpu` has [`KernelSet::Avx2`](crate::kernels::KernelSet::Avx2)
//! or `Avx512Vnni` in force: chosen at run time in a default build (the
//! CPU asked once), at compile time in a build that enables AVX2 (`-C
//! target-cpu=native` on an AMD Zen 3 or any recent Intel core). With
//! AVX-512 VNNI the `i8` layers go through `kernels::x86::vnni` instead
//! (`quad_rows`). Each entry point here takes an [`Avx2`] proof and makes
//! one call into `#[target_feature]` code, which holds the whole loop (so
//! that the vector helpers inline into it). Every function here computes **exactly the integer**
//! of its portable twin: `VPMADDWD` forms the two signed 16 × 16 products
//! of each 32-bit lane and their sum exactly (a pair of widened `i8`
//! weights times any `i16` activations is below `2²⁴` in magnitude), the
//! lane sums and the final reduction are wrapping `i32` adds, so any order
//! gives the same `i32` as the portable chunk sum (whose bound,
//! [`super::super::portable::I8_CHUNK`] products, keeps it exact).
//!
//! # The audit
//!
//! The `unsafe` blocks are vector loads and stores at offsets `k` with
//! `k + 16 ≤ n` words (or `k + 16 ≤ n` bytes) of slices whose length `n`
//! was checked just before (unaligned access, `loadu`/`storeu`, is allowed
//! on x86-64), and the calls of the `#[target_feature(enable = "avx2")]`
//! functions from the entry points, each of which holds an [`Avx2`]:
//! `kernels::x86::cpu` makes one only while a set with AVX2 is in force, and
//! puts a set in force only on a CPU (and OS) that runs it (its
//! invariant).

#![allow(unsafe_code)]

use core::arch::x86_64::{
    __m128i, __m256i, _mm256_abs_epi16, _mm256_add_epi16, _mm256_add_epi32, _mm256_add_epi64,
    _mm256_adds_epi16, _mm256_adds_epu16, _mm256_and_si256, _mm256_andnot_si256,
    _mm256_blend_epi32, _mm256_castsi256_ps, _mm256_castsi256_si128, _mm256_cmpeq_epi16,
    _mm256_cmpeq_epi32, _mm256_cmpeq_epi64, _mm256_cmpgt_epi32, _mm256_cvtepi16_epi32,
    _mm256_cvtepi32_epi64, _mm256_cvtepi8_epi16, _mm256_extracti128_si256, _mm256_hadd_epi32,
    _mm256_loadu_si256, _mm256_madd_epi16, _mm256_max_epi32, _mm256_max_epu16,
    _mm256_movemask_epi8, _mm256_movemask_ps, _mm256_mul_epi32, _mm256_mulhi_epu16,
    _mm256_mulhrs_epi16, _mm256_mullo_epi32, _mm256_or_si256, _mm256_packs_epi32,
    _mm256_permute2x128_si256, _mm256_permutevar8x32_epi32, _mm256_set1_epi16, _mm256_set1_epi32,
    _mm256_setr_epi32, _mm256_setzero_si256, _mm256_shuffle_epi32, _mm256_slli_epi32,
    _mm256_slli_epi64, _mm256_sra_epi32, _mm256_srai_epi32, _mm256_srav_epi32, _mm256_srli_epi32,
    _mm256_srli_epi64, _mm256_storeu_si256, _mm256_sub_epi32, _mm256_unpackhi_epi16,
    _mm256_unpackhi_epi64, _mm256_unpacklo_epi16, _mm256_unpacklo_epi64, _mm256_xor_si256,
    _mm_add_epi32, _mm_add_epi64, _mm_cvtsi32_si128, _mm_loadu_si128, _mm_packs_epi32,
    _mm_setr_epi8, _mm_setzero_si128, _mm_shuffle_epi8, _mm_storel_epi64, _mm_storeu_si128,
    _mm_unpackhi_epi64,
};

use super::cpu::Avx2;
use crate::activation::{sigmoid_q11, tanh_q11};
use crate::kernels::portable::{
    gru_update_scalar, BlockRequant, QuadRequant, TailRows, I8_CHUNK, OUT_BLOCK, QUAD, SPLIT_PAIRS,
    TAIL_PAIRS,
};

/// `i16` words per vector.
const LANES16: usize = 16;

/// Weight rows per pass of [`dot4_packed_rows`] (two passes per group of
/// four).
const PASS_ROWS: usize = 2;

/// Joints per pass of [`dot4_packed_rows`]: 2 rows × 5 joints = 10
/// accumulators, the two weight vectors, one activation vector and one
/// product fit the 16 vector registers with none spilled (4 × 3 spills).
const QUAD_JOINTS: usize = 5;

/// Two `i16` as one 32-bit lane, `lo` in the low word: the pair a
/// `VPMADDWD` multiplies against a lane's two words (broadcast, it is a
/// coefficient or input pair for every lane).
#[inline]
const fn pair_word(lo: i16, hi: i16) -> i32 {
    (lo as u16 as u32 | (hi as u16 as u32) << 16) as i32
}

/// [`super::super::portable::dot4_packed_rows_w8_i32`]: the four packed rows against every
/// joint, [`PASS_ROWS`] rows × [`QUAD_JOINTS`] joints per pass: the four
/// rows widened once into `wide` (`4 · d` words, [`widen_row`]), then per
/// 16 inputs two weight and five activation loads for ten `VPMADDWD`s. Returns `false`, having written nothing,
/// unless `d` is a positive multiple of 16, at most [`I8_CHUNK`], and
/// each row holds `d` bytes.
#[inline]
pub(super) fn dot4_packed_rows(
    _: Avx2,
    rows: [&[u8]; QUAD],
    x: &[i16],
    d: usize,
    sums: &mut [i32],
    wide: &mut [i16],
) -> bool {
    // SAFETY: the `Avx2` proof: this CPU runs AVX2 code.
    unsafe { dot4_rows(rows, x, d, sums, wide) }
}

/// [`dot4_packed_rows`] then [`requant_quads`] of its sums in one call
/// (one dispatch, the sums still in cache): `Some(done)`, the joints
/// requantized from the first (the caller does the others from the sums),
/// or `None`, having written nothing, where [`dot4_packed_rows`] refuses.
#[inline]
#[allow(clippy::too_many_arguments)]
pub(super) fn dot4_requant(
    _: Avx2,
    rows: [&[u8]; QUAD],
    x: &[i16],
    d: usize,
    sums: &mut [[i32; QUAD]],
    wide: &mut [i16],
    q: &QuadRequant,
    out: &mut [i16],
    start: usize,
    stride: usize,
) -> Option<usize> {
    // SAFETY: the `Avx2` proof: this CPU runs AVX2 code.
    unsafe { dot4_requant_avx2(rows, x, d, sums, wide, q, out, start, stride) }
}

#[target_feature(enable = "avx2")]
#[allow(clippy::too_many_arguments)]
fn dot4_requant_avx2(
    rows: [&[u8]; QUAD],
    x: &[i16],
    d: usize,
    sums: &mut [[i32; QUAD]],
    wide: &mut [i16],
    q: &QuadRequant,
    out: &mut [i16],
    start: usize,
    stride: usize,
) -> Option<usize> {
    let m = x.len().checked_div(d).unwrap_or(0);
    let sums = sums.get_mut(..m.min(sums.len()))?;
    if !dot4_rows(rows, x, d, sums.as_flattened_mut(), wide) {
        return None;
    }
    Some(requant_pairs(sums, q, out, start, stride))
}

#[target_feature(enable = "avx2")]
fn dot4_rows(rows: [&[u8]; QUAD], x: &[i16], d: usize, sums: &mut [i32], wide: &mut [i16]) -> bool {
    if d == 0
        || !d.is_multiple_of(LANES16)
        || d > I8_CHUNK
        || rows.iter().any(|r| r.len() < d)
        || wide.len() < QUAD * d
    {
        return false;
    }
    let m = (x.len() / d).min(sums.len() / QUAD);
    for (i, r) in rows.iter().enumerate() {
        widen_row(&r[..d], &mut wide[i * d..(i + 1) * d]);
    }
    for p in 0..QUAD / PASS_ROWS {
        let w = [
            &wide[PASS_ROWS * p * d..(PASS_ROWS * p + 1) * d],
            &wide[(PASS_ROWS * p + 1) * d..(PASS_ROWS * p + 2) * d],
        ];
        let mut r0 = 0;
        while r0 < m {
            let nj = (m - r0).min(QUAD_JOINTS);
            let Some(xs) = x.get(r0 * d..(r0 + nj) * d) else {
                return false;
            };
            let s = match nj {
                5 => pass::<5>(w, xs),
                4 => pass::<4>(w, xs),
                3 => pass::<3>(w, xs),
                2 => pass::<2>(w, xs),
                _ => pass::<1>(w, xs),
            };
            for (j, sj) in s.iter().enumerate().take(nj) {
                for (i, &v) in sj.iter().enumerate() {
                    if let Some(dst) = sums.get_mut(QUAD * (r0 + j) + PASS_ROWS * p + i) {
                        *dst = v;
                    }
                }
            }
            r0 += nj;
        }
    }
    true
}

/// One packed row (a multiple of 16 bytes) widened into `out` in natural
/// order ([`widen16`] per 16 weights).
#[inline]
#[target_feature(enable = "avx2")]
fn widen_row(packed: &[u8], out: &mut [i16]) {
    let n = packed.len().min(out.len()) / LANES16 * LANES16;
    let mut k = 0;
    while k < n {
        // SAFETY: `k + 16 ≤ n`: 16 bytes of `packed`, 16 words of `out`.
        unsafe {
            let v = widen16(packed.as_ptr().add(k));
            _mm256_storeu_si256(out.as_mut_ptr().add(k).cast::<__m256i>(), v);
        }
        k += LANES16;
    }
}

/// 16 packed weights at `p` widened into natural order: one `VPSHUFB`
/// (the blob's group order `0, 2, 1, 3` is its own inverse) and one
/// `VPMOVSXBW`.
///
/// # Safety
/// `p .. p + 16` must lie inside one slice of bytes.
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn widen16(p: *const u8) -> __m256i {
    let order = _mm_setr_epi8(0, 2, 1, 3, 4, 6, 5, 7, 8, 10, 9, 11, 12, 14, 13, 15);
    // SAFETY: the caller's contract; `loadu` needs no alignment.
    let b = unsafe { _mm_loadu_si128(p.cast::<__m128i>()) };
    _mm256_cvtepi8_epi16(_mm_shuffle_epi8(b, order))
}

/// One pass over `NJ ≤ 5` joints (`xs`: `NJ · d` words; `w`: two widened
/// rows of `d` words, `d` a multiple of 16): `[joint][row]` sums.
#[inline]
#[target_feature(enable = "avx2")]
fn pass<const NJ: usize>(w: [&[i16]; PASS_ROWS], xs: &[i16]) -> [[i32; PASS_ROWS]; QUAD_JOINTS] {
    let d = w[0].len();
    let mut out = [[0i32; PASS_ROWS]; QUAD_JOINTS];
    if NJ > QUAD_JOINTS
        || xs.len() != NJ * d
        || !d.is_multiple_of(LANES16)
        || w.iter().any(|r| r.len() != d)
    {
        return out;
    }
    let xp = xs.as_ptr();
    let mut acc = [[_mm256_setzero_si256(); PASS_ROWS]; NJ];
    let mut k = 0;
    while k < d {
        // SAFETY: `k + 16 ≤ d`: 16 words inside each row of `w` (`d`
        // words) and, for `j < NJ`, inside `xs` (`NJ · d` words).
        unsafe {
            let w0 = _mm256_loadu_si256(w[0].as_ptr().add(k).cast::<__m256i>());
            let w1 = _mm256_loadu_si256(w[1].as_ptr().add(k).cast::<__m256i>());
            for (j, aj) in acc.iter_mut().enumerate() {
                let xv = _mm256_loadu_si256(xp.add(j * d + k).cast::<__m256i>());
                aj[0] = _mm256_add_epi32(aj[0], _mm256_madd_epi16(w0, xv));
                aj[1] = _mm256_add_epi32(aj[1], _mm256_madd_epi16(w1, xv));
            }
        }
        k += LANES16;
    }
    // Two joints' pairs of sums per reduction.
    let mut j = 0;
    while j < NJ {
        let (a, b) = (acc[j], acc.get(j + 1).copied().unwrap_or(acc[j]));
        let r = reduce4([a[0], a[1], b[0], b[1]]);
        out[j] = [r[0], r[1]];
        if let Some(o) = out.get_mut(j + 1) {
            *o = [r[2], r[3]];
        }
        j += 2;
    }
    out
}

/// The four lane sums of `a[0..4]` (wrapping): two rounds of `VPHADDD`,
/// then the two 128-bit halves added.
#[inline]
#[target_feature(enable = "avx2")]
fn reduce4(a: [__m256i; QUAD]) -> [i32; QUAD] {
    let h01 = _mm256_hadd_epi32(a[0], a[1]);
    let h23 = _mm256_hadd_epi32(a[2], a[3]);
    let h = _mm256_hadd_epi32(h01, h23);
    let s = _mm_add_epi32(_mm256_castsi256_si128(h), _mm256_extracti128_si256::<1>(h));
    let mut out = [0i32; QUAD];
    // SAFETY: 16 bytes into the 16-byte array `out`.
    unsafe { _mm_storeu_si128(out.as_mut_ptr().cast::<__m128i>(), s) };
    out
}

/// Inputs per chunk of [`dot_rows_w16`]: one weight row's split parts on
/// the stack (2 × 512 bytes), 16 `VPMADDWD` sums per `i32` lane.
const W16_CHUNK: usize = 256;

/// Joints per pass of [`dot_rows_w16`]: 4 joints × 2 parts = 8
/// accumulators, the two weight vectors and one activation vector.
const W16_JOINTS: usize = 4;

/// [`super::super::portable::dot_rows_w16`] (any `i16` weights, exact `i64` sums):
/// `sums[r] = Σₖ w[k] · x[r][k]` for `r < min(x.len() / d, sums.len())`,
/// `d = w.len()`. Per chunk of up to [`W16_CHUNK`] inputs each weight is
/// split as `w = 256 · hi + lo` (`hi = w >> 8` in `-128 ..= 127`, `lo = w
/// & 255` in `0 ..= 255`, as [`super::super::portable::SplitBlock`] does): a `VPMADDWD`
/// pair of either part with two `i16` activations is below `2²⁴` in
/// magnitude (exact), 16 of them per `i32` lane stay below `2²⁸`, and
/// each chunk's lanes are widened to `i64` and joined as `256 · Σhi +
/// Σlo`, the exact sum. [`W16_JOINTS`] joints share each weight load. The
/// last `d mod 16` inputs are added in scalar `i64`. Returns `false`,
/// having written nothing, for `d < 16`.
#[inline]
pub(super) fn dot_rows_w16(_: Avx2, w: &[i16], x: &[i16], sums: &mut [i64]) -> bool {
    // SAFETY: the `Avx2` proof: this CPU runs AVX2 code.
    unsafe { rows_w16(w, x, sums) }
}

#[target_feature(enable = "avx2")]
fn rows_w16(w: &[i16], x: &[i16], sums: &mut [i64]) -> bool {
    let d = w.len();
    if d < LANES16 {
        return false;
    }
    let m = (x.len() / d).min(sums.len());
    let (Some(x), Some(sums)) = (x.get(..m * d), sums.get_mut(..m)) else {
        return false;
    };
    sums.iter_mut().for_each(|s| *s = 0);
    let whole = d / LANES16 * LANES16;
    let mut hi = [0i16; W16_CHUNK];
    let mut lo = [0i16; W16_CHUNK];
    let mut k0 = 0;
    while k0 < whole {
        let kc = (whole - k0).min(W16_CHUNK);
        for ((h, l), &v) in hi.iter_mut().zip(lo.iter_mut()).zip(&w[k0..k0 + kc]) {
            (*h, *l) = (v >> 8, v & 0xFF);
        }
        let (h, l) = (&hi[..kc], &lo[..kc]);
        let mut r = 0;
        while r < m {
            let nj = (m - r).min(W16_JOINTS);
            let xs = &x[r * d..(r + nj) * d];
            let s = match nj {
                4 => w16_pass::<4>(h, l, xs, d, k0),
                3 => w16_pass::<3>(h, l, xs, d, k0),
                2 => w16_pass::<2>(h, l, xs, d, k0),
                _ => w16_pass::<1>(h, l, xs, d, k0),
            };
            for (dst, &v) in sums[r..r + nj].iter_mut().zip(&s) {
                *dst = dst.wrapping_add(v);
            }
            r += nj;
        }
        k0 += kc;
    }
    if whole < d {
        for (s, xr) in sums.iter_mut().zip(x.chunks_exact(d)) {
            for (&a, &b) in w[whole..].iter().zip(&xr[whole..]) {
                *s = s.wrapping_add(i64::from(i32::from(a) * i32::from(b)));
            }
        }
    }
    true
}

/// Joints per pass of [`rows_w16_bounded`]: with two weight rows, ten
/// `i32` accumulators, the two weight vectors, one activation vector and
/// one product (the shape of [`dot4_packed_rows`]' passes).
const W16B_JOINTS: usize = 5;

/// Runs of [`rows_w16_bounded`] at most (one per 16-word block of a row
/// of up to 1024 inputs, [`super::super::portable::INPUT_MAXIMA`]).
const W16B_RUNS: usize = 64;

/// Bound on a lane's `Σ (⌊|w[k]| · xmax[k] / 2¹⁶⌋ + 1)` over a run of
/// [`w16_runs`]: the lane's `Σ |w[k] · x[r][k]|` is then below `2¹⁶ ·
/// 32767 < 2³¹`.
const W16B_LANE_LIMIT: i32 = 32767;

/// [`super::super::portable::dot_rows_w16_bounded`]: one `VPMADDWD` per
/// 16 inputs and joint (the split form of [`dot_rows_w16`] needs two).
/// With `xmax[k] ≥ |x[r][k]|` for every row `r` (the inputs' maxima over
/// the rows), the row's whole 16-word blocks are cut into runs
/// ([`w16_runs`]) over which every 32-bit lane's `Σ |w[k]| · xmax[k]` is
/// below `2³¹`: every partial sum of a lane within a run, and each
/// `VPMADDWD` result (two terms of one lane), is then exact in `i32`; at
/// the end of each run the lanes are added into the `i64` sums (on
/// `cmu25-paper` almost every row is one run). The last `d mod 16` inputs
/// are added in scalar `i64`. Returns `false`, having written nothing,
/// for `d < 16`, more than [`W16B_RUNS`] blocks or fewer maxima than
/// inputs, or where one block alone breaks the bound (the caller then
/// takes [`dot_rows_w16`]).
#[inline]
pub(super) fn dot_rows_w16_bounded(
    _: Avx2,
    w: &[i16],
    x: &[i16],
    xmax: &[u16],
    sums: &mut [i64],
) -> bool {
    // SAFETY: the bytes of `w` (`2 · w.len()` of them, inside its
    // allocation; `u8` has no alignment or validity requirement), which on
    // x86-64 (little-endian) are the weights' little-endian encoding.
    let bytes = unsafe { core::slice::from_raw_parts(w.as_ptr().cast::<u8>(), 2 * w.len()) };
    let (d, m) = (w.len(), sums.len());
    let mut pairs = [[0i64; 2]; W16B_OUT];
    let mut r = 0;
    while r < m {
        let n = (m - r).min(W16B_OUT);
        let Some(xs) = x.get(r * d..) else {
            return false;
        };
        // SAFETY: the `Avx2` proof: this CPU runs AVX2 code.
        if !unsafe { rows_w16_bounded::<1>([bytes], d, xs, xmax, &mut pairs[..n]) } {
            return false;
        }
        for (s, p) in sums[r..r + n].iter_mut().zip(&pairs) {
            *s = p[0];
        }
        r += n;
    }
    true
}

/// [`super::super::portable::InputMaxima::of`]: `max[k] = maxᵣ |x[r][k]|`
/// (`|-32768|` = 32768, as `u16`) over the first `rows` rows of `x` (`[rows,
/// d]`, rows missing from `x` count 0) for `k < d = max.len()`, 16 inputs
/// per `VPABSW` + `VPMAXUW`. Returns `false`, having written nothing, for
/// `d = 0`.
#[inline]
pub(super) fn input_maxima(_: Avx2, x: &[i16], rows: usize, max: &mut [u16]) -> bool {
    // SAFETY: the `Avx2` proof: this CPU runs AVX2 code.
    unsafe { input_maxima_avx2(x, rows, max) }
}

#[target_feature(enable = "avx2")]
fn input_maxima_avx2(x: &[i16], rows: usize, max: &mut [u16]) -> bool {
    let d = max.len();
    if d == 0 {
        return false;
    }
    max.iter_mut().for_each(|m| *m = 0);
    let whole = d / LANES16 * LANES16;
    for xr in x.chunks_exact(d).take(rows) {
        let mut k = 0;
        while k < whole {
            // SAFETY: `k + 16 ≤ whole ≤ d`: 16 words of `xr` and of `max`
            // (`d` words each).
            unsafe {
                let v = _mm256_abs_epi16(_mm256_loadu_si256(xr.as_ptr().add(k).cast::<__m256i>()));
                let m = max.as_mut_ptr().add(k).cast::<__m256i>();
                _mm256_storeu_si256(m, _mm256_max_epu16(_mm256_loadu_si256(m), v));
            }
            k += LANES16;
        }
        for (m, &v) in max[whole..].iter_mut().zip(&xr[whole..]) {
            *m = (*m).max(v.unsigned_abs());
        }
    }
    true
}

/// [`super::super::portable::dot_rows_w16le_short`]: the row (`d` words, a
/// multiple of 16 up to 64, none `-32768`, so that every `VPMADDWD` pair
/// is below `2³¹` in magnitude) held in up to four registers, one
/// `VPMADDWD` per 16 inputs and row of `x`, each block's lanes widened to
/// `i64` at once (exact). Returns `false`, having written nothing, for any
/// other `d`, a shorter `w` or a weight of `-32768`.
#[inline]
pub(super) fn dot_rows_w16le_short(
    _: Avx2,
    w: &[u8],
    d: usize,
    x: &[i16],
    sums: &mut [i64],
) -> bool {
    // SAFETY: the `Avx2` proof: this CPU runs AVX2 code.
    unsafe { rows_w16le_short(w, d, x, sums) }
}

/// Blocks of 16 words [`dot_rows_w16le_short`] holds at most.
const SHORT_BLOCKS: usize = 4;

#[target_feature(enable = "avx2")]
fn rows_w16le_short(w: &[u8], d: usize, x: &[i16], sums: &mut [i64]) -> bool {
    let nb = d / LANES16;
    if d == 0 || !d.is_multiple_of(LANES16) || nb > SHORT_BLOCKS || w.len() < 2 * d {
        return false;
    }
    let min = _mm256_set1_epi16(i16::MIN);
    let mut wv = [_mm256_setzero_si256(); SHORT_BLOCKS];
    let mut any_min = _mm256_setzero_si256();
    for (b, v) in wv.iter_mut().enumerate().take(nb) {
        // SAFETY: `2 · 16 · (b + 1) ≤ 2 · d ≤ w.len()`.
        *v = unsafe { load_w16(w, LANES16 * b) };
        any_min = _mm256_or_si256(any_min, _mm256_cmpeq_epi16(*v, min));
    }
    if _mm256_movemask_epi8(any_min) != 0 {
        return false;
    }
    for (s, xr) in sums.iter_mut().zip(x.chunks_exact(d)) {
        let mut t = _mm256_setzero_si256();
        for (b, v) in wv.iter().enumerate().take(nb) {
            // SAFETY: `16 · b + 16 ≤ d = xr.len()`.
            let xv = unsafe { _mm256_loadu_si256(xr.as_ptr().add(LANES16 * b).cast::<__m256i>()) };
            let p = _mm256_madd_epi16(*v, xv);
            t = _mm256_add_epi64(t, wide_i64(p));
        }
        let h = _mm_add_epi64(_mm256_castsi256_si128(t), _mm256_extracti128_si256::<1>(t));
        let mut lanes = [0i64; 2];
        // SAFETY: 16 bytes into the 2-element `i64` array.
        unsafe { _mm_storeu_si128(lanes.as_mut_ptr().cast::<__m128i>(), h) };
        *s = lanes[0].wrapping_add(lanes[1]);
    }
    true
}

/// Rows of sums per call of [`rows_w16_bounded`] from
/// [`dot_rows_w16_bounded`].
const W16B_OUT: usize = 32;

/// [`super::super::portable::dot2_rows_w16le_bounded`]: [`dot_rows_w16_bounded`]
/// for two weight rows at once, each `d` little-endian `i16` words (`2 · d`
/// bytes, read straight from the blob): `sums[r] = [Σₖ w[0][k] · x[r][k],
/// Σₖ w[1][k] · x[r][k]]`, the runs cut where either row's lane reaches
/// the bound: per 16 inputs two weight and five activation loads for ten
/// `VPMADDWD`s. Returns `false`, having written nothing, where
/// [`dot_rows_w16_bounded`] would for either row, or a row has fewer
/// than `2 · d` bytes.
#[inline]
pub(super) fn dot2_rows_w16le_bounded(
    _: Avx2,
    w: [&[u8]; 2],
    d: usize,
    x: &[i16],
    xmax: &[u16],
    sums: &mut [[i64; 2]],
) -> bool {
    // SAFETY: the `Avx2` proof: this CPU runs AVX2 code.
    unsafe { rows_w16_bounded::<2>(w, d, x, xmax, sums) }
}

/// Joints per pass of [`rows4_w16_i32`]: with four weight rows, eight
/// `i32` accumulators, the four weight vectors, one activation vector and
/// one product.
const W16Q_JOINTS: usize = 2;

/// [`super::super::portable::dot4_rows_w16le_i32`]: four weight rows of
/// `d` little-endian `i16` words (`2 · d` bytes, read straight from the
/// blob) against every row of `x`, `Σₖ w[i][k] · x[r][k]` for `r <
/// min(x.len() / d, sums.len(), wide.len())`, as `i32` in `sums[r][i]`
/// where a pass's sums all fit: the sums of a whole quad of outputs in the
/// layout the vector requantization takes, with no `i64` on the way.
///
/// It takes only rows that are one run of [`w16_runs`] each
/// ([`w16_whole`]: every 32-bit lane's `Σ |w[k]| · xmax[k]` below `2³¹`,
/// so each lane's partial sums are exact in `i32`, as in
/// [`rows_w16_bounded`]), four rows × [`W16Q_JOINTS`] joints per pass (per
/// 16 inputs four weight and two activation loads for eight `VPMADDWD`s).
/// The eight lanes of a sum are added without widening: each lane `v =
/// 2¹⁶ · (v >> 16) + (v & 0xFFFF)`, so the sum is `S = 2¹⁶ · H + L` with
/// `H` the sum of the high parts (`|v >> 16| ≤ 2¹⁵`, a `VPHADDD` tree of
/// at most `2¹⁸`: exact) and `0 ≤ L < 8 · 2¹⁶`; the lanes' wrapping sum
/// (a second tree) is `S mod 2³²`, which is `S` itself wherever `-2¹⁵ ≤ H
/// ≤ 2¹⁵ − 8` (then `-2³¹ ≤ S < 2³¹`). Elsewhere `L = (S − 2¹⁶ · H) mod
/// 2³²` gives `S` exactly in `i64`.
///
/// A pass whose sums do not all fit `i32` writes its joints' sums into
/// `wide` as `i64` (`2¹⁶ · H + L`) instead and sets their bits in the
/// returned mask (bit `r`: joint `r`'s sums are in `wide[r]`, else in
/// `sums[r]`). Returns `None` (with `sums` and `wide` unspecified: the
/// caller computes the quad another way) for `d` not a positive multiple
/// of 16, more than [`W16B_RUNS`] blocks, fewer maxima than inputs, a row
/// of fewer than `2 · d` bytes, more than 32 joints, or a row that is not
/// one run.
#[inline]
pub(super) fn dot4_rows_w16le_i32(
    _: Avx2,
    w: [&[u8]; QUAD],
    d: usize,
    x: &[i16],
    xmax: &[u16],
    sums: &mut [[i32; QUAD]],
    wide: &mut [[i64; QUAD]],
) -> Option<u32> {
    // SAFETY: the `Avx2` proof: this CPU runs AVX2 code.
    unsafe { rows4_w16_i32(w, d, x, xmax, sums, wide) }
}

#[target_feature(enable = "avx2")]
fn rows4_w16_i32(
    w: [&[u8]; QUAD],
    d: usize,
    x: &[i16],
    xmax: &[u16],
    sums: &mut [[i32; QUAD]],
    wide: &mut [[i64; QUAD]],
) -> Option<u32> {
    if d == 0
        || !d.is_multiple_of(LANES16)
        || d / LANES16 > W16B_RUNS
        || xmax.len() < d
        || w.iter().any(|r| r.len() < 2 * d)
    {
        return None;
    }
    let m = (x.len() / d).min(sums.len()).min(wide.len());
    if m > 32 {
        return None;
    }
    let wb: [&[u8]; QUAD] = core::array::from_fn(|i| &w[i][..2 * d]);
    if !w16_whole(wb, &xmax[..d], d / LANES16) {
        return None;
    }
    let (x, sums, wide) = (x.get(..m * d)?, sums.get_mut(..m)?, wide.get_mut(..m)?);
    let mut mask = 0u32;
    let mut r = 0;
    while r < m {
        let nj = (m - r).min(W16Q_JOINTS);
        let xs = &x[r * d..(r + nj) * d];
        let s = if nj == 2 {
            w16q_pass::<2>(wb, xs, d)
        } else {
            w16q_pass::<1>(wb, xs, d)
        };
        match s? {
            Ok(s) => {
                for (dst, src) in sums[r..r + nj].iter_mut().zip(s.as_chunks::<QUAD>().0) {
                    *dst = *src;
                }
            }
            Err(s) => {
                for (dst, src) in wide[r..r + nj].iter_mut().zip(s.as_chunks::<QUAD>().0) {
                    *dst = *src;
                }
                mask |= ((1u32 << nj) - 1) << r;
            }
        }
        r += nj;
    }
    Some(mask)
}

/// One pass of [`rows4_w16_i32`] over `NJ ≤ 2` joints (`xs`: `NJ · d`
/// words; `w`: four byte rows of `d` words, `d` a multiple of 16): the
/// exact sums `[joint][row]` flattened, as `i32` (`Ok`) where all eight
/// fit, else as `i64` (`Err`); `None` where the shapes disagree.
#[inline]
#[target_feature(enable = "avx2")]
#[allow(clippy::type_complexity)]
fn w16q_pass<const NJ: usize>(
    w: [&[u8]; QUAD],
    xs: &[i16],
    d: usize,
) -> Option<Result<[i32; 8], [i64; 8]>> {
    if NJ == 0
        || NJ > W16Q_JOINTS
        || !d.is_multiple_of(LANES16)
        || xs.len() != NJ * d
        || w.iter().any(|r| r.len() != 2 * d)
    {
        return None;
    }
    let xp = xs.as_ptr();
    let mut acc = [_mm256_setzero_si256(); 2 * QUAD];
    let mut k = 0;
    while k < d {
        // SAFETY: `k + 16 ≤ d`: 16 words inside each row of `w` (`2 · d`
        // bytes) and, for `j < NJ`, inside row `j` of `xs` (`NJ · d`
        // words).
        unsafe {
            let w0 = load_w16(w[0], k);
            let w1 = load_w16(w[1], k);
            let w2 = load_w16(w[2], k);
            let w3 = load_w16(w[3], k);
            for j in 0..NJ {
                let xv = _mm256_loadu_si256(xp.add(j * d + k).cast::<__m256i>());
                let a = &mut acc[QUAD * j..QUAD * j + QUAD];
                a[0] = _mm256_add_epi32(a[0], _mm256_madd_epi16(w0, xv));
                a[1] = _mm256_add_epi32(a[1], _mm256_madd_epi16(w1, xv));
                a[2] = _mm256_add_epi32(a[2], _mm256_madd_epi16(w2, xv));
                a[3] = _mm256_add_epi32(a[3], _mm256_madd_epi16(w3, xv));
            }
        }
        k += LANES16;
    }
    // S = 2¹⁶ · Σhi + L with hi = v >> 16 per lane (|Σhi| ≤ 2¹⁸) and 0 ≤ L
    // = Σ(v & 0xFFFF) < 8 · 2¹⁶; the wrapping lane sum is S mod 2³², so it
    // is S itself wherever -2¹⁵ ≤ Σhi ≤ 2¹⁵ − 8 (then -2³¹ ≤ S < 2³¹).
    let mut his = acc;
    for h in his.iter_mut() {
        *h = _mm256_srai_epi32::<16>(*h);
    }
    let hi = reduce8(his);
    let sw = reduce8(acc);
    let out_of_range = _mm256_or_si256(
        _mm256_cmpgt_epi32(hi, _mm256_set1_epi32(i32::from(i16::MAX) - 7)),
        _mm256_cmpgt_epi32(_mm256_set1_epi32(i32::from(i16::MIN)), hi),
    );
    let mut out = [0i32; 8];
    // SAFETY: 32 bytes into the 8-element `i32` array.
    unsafe { _mm256_storeu_si256(out.as_mut_ptr().cast::<__m256i>(), sw) };
    if _mm256_movemask_epi8(out_of_range) != 0 {
        // S in i64: L = (S − 2¹⁶ · Σhi) mod 2³² (below 2¹⁹), so S = 2¹⁶ ·
        // Σhi + L exactly (a pass in several of the shipped models' quads).
        let mut hs = [0i32; 8];
        // SAFETY: as above.
        unsafe { _mm256_storeu_si256(hs.as_mut_ptr().cast::<__m256i>(), hi) };
        let mut wide = [0i64; 8];
        for ((w, &s), &h) in wide.iter_mut().zip(&out).zip(&hs) {
            let l = s.wrapping_sub(h.wrapping_shl(16)) as u32;
            *w = (i64::from(h) << 16) + i64::from(l);
        }
        return Some(Err(wide));
    }
    Some(Ok(out))
}

/// The eight lane sums of `v[0..8]` (wrapping; exact where no partial sum
/// leaves `i32`), in order: two rounds of `VPHADDD` on four and two
/// vectors, then the two 128-bit halves of the two results added.
#[inline]
#[target_feature(enable = "avx2")]
fn reduce8(v: [__m256i; 8]) -> __m256i {
    let q0 = _mm256_hadd_epi32(_mm256_hadd_epi32(v[0], v[1]), _mm256_hadd_epi32(v[2], v[3]));
    let q1 = _mm256_hadd_epi32(_mm256_hadd_epi32(v[4], v[5]), _mm256_hadd_epi32(v[6], v[7]));
    _mm256_add_epi32(
        _mm256_permute2x128_si256::<0x20>(q0, q1),
        _mm256_permute2x128_si256::<0x31>(q0, q1),
    )
}

/// 16 little-endian `i16` words at word `k` of the byte row `w`.
///
/// # Safety
/// `2 · (k + 16) ≤ w.len()`.
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn load_w16(w: &[u8], k: usize) -> __m256i {
    // SAFETY: the caller's contract; `loadu` needs no alignment.
    unsafe { _mm256_loadu_si256(w.as_ptr().add(2 * k).cast::<__m256i>()) }
}

#[target_feature(enable = "avx2")]
fn rows_w16_bounded<const NR: usize>(
    w: [&[u8]; NR],
    d: usize,
    x: &[i16],
    xmax: &[u16],
    sums: &mut [[i64; 2]],
) -> bool {
    if NR == 0
        || NR > 2
        || d < LANES16
        || d / LANES16 > W16B_RUNS
        || w.iter().any(|r| r.len() < 2 * d)
        || xmax.len() < d
    {
        return false;
    }
    let m = (x.len() / d).min(sums.len());
    let (Some(x), Some(sums)) = (x.get(..m * d), sums.get_mut(..m)) else {
        return false;
    };
    let whole = d / LANES16 * LANES16;
    let wb: [&[u8]; NR] = core::array::from_fn(|i| &w[i][..2 * whole]);
    let mut ends = [0usize; W16B_RUNS];
    let Some(n) = w16_runs(wb, &xmax[..whole], &mut ends) else {
        return false;
    };
    let ends = &ends[..n];
    let mut r = 0;
    while r < m {
        let nj = (m - r).min(W16B_JOINTS);
        let xs = &x[r * d..(r + nj) * d];
        let out = &mut sums[r..r + nj];
        match nj {
            5 => w16b_pass::<NR, 5>(wb, ends, xs, d, out),
            4 => w16b_pass::<NR, 4>(wb, ends, xs, d, out),
            3 => w16b_pass::<NR, 3>(wb, ends, xs, d, out),
            2 => w16b_pass::<NR, 2>(wb, ends, xs, d, out),
            _ => w16b_pass::<NR, 1>(wb, ends, xs, d, out),
        }
        r += nj;
    }
    if whole < d {
        for (s, xr) in sums.iter_mut().zip(x.chunks_exact(d)) {
            for (i, wr) in w.iter().enumerate() {
                let (tail, _) = wr[2 * whole..2 * d].as_chunks::<2>();
                for (p, &b) in tail.iter().zip(&xr[whole..]) {
                    let a = i16::from_le_bytes(*p);
                    s[i] = s[i].wrapping_add(i64::from(i32::from(a) * i32::from(b)));
                }
            }
        }
    }
    true
}

/// `⌊|w[k]| · xmax[k] / 2¹⁶⌋ + 1` for the 16 words of block `b` of the
/// byte row `w` (`|w|` by `VPABSW` read unsigned, so that `|-32768|` is
/// 32768; the high halves by `VPMULHUW`, at most `2¹⁴`, plus one):
/// positive `i16` words.
///
/// # Safety
/// `2 · 16 · (b + 1) ≤ w.len()`.
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn w16_units(w: &[u8], b: usize, xm: __m256i) -> __m256i {
    // SAFETY: the caller's contract.
    let v = unsafe { load_w16(w, LANES16 * b) };
    _mm256_add_epi16(
        _mm256_mulhi_epu16(_mm256_abs_epi16(v), xm),
        _mm256_set1_epi16(1),
    )
}

/// Whether the first `blocks` 16-word blocks of every byte row of `w`
/// are one run of [`w16_runs`] (each lane's `Σ (⌊|w[k]| · xmax[k] / 2¹⁶⌋
/// + 1)` at most [`W16B_LANE_LIMIT`] in every row): the words' units added
/// with unsigned saturation (a saturated word, 65535, fails the test),
/// then each lane's two words. `false` where a row or `xmax` is shorter
/// than `16 · blocks` words.
#[inline]
#[target_feature(enable = "avx2")]
fn w16_whole<const NR: usize>(w: [&[u8]; NR], xmax: &[u16], blocks: usize) -> bool {
    if xmax.len() < LANES16 * blocks || w.iter().any(|r| r.len() < 2 * LANES16 * blocks) {
        return false;
    }
    let mut whole = [_mm256_setzero_si256(); NR];
    for b in 0..blocks {
        // SAFETY: `16 · b + 16 ≤ 16 · blocks`: 16 words of `xmax` and of
        // each row (both checked above).
        unsafe {
            let xm = _mm256_loadu_si256(xmax.as_ptr().add(LANES16 * b).cast::<__m256i>());
            for (t, r) in whole.iter_mut().zip(&w) {
                *t = _mm256_adds_epu16(*t, w16_units(r, b, xm));
            }
        }
    }
    let limit = _mm256_set1_epi32(W16B_LANE_LIMIT);
    let low = _mm256_set1_epi32(0xFFFF);
    let lanes = |t: __m256i| _mm256_add_epi32(_mm256_and_si256(t, low), _mm256_srli_epi32::<16>(t));
    !whole
        .iter()
        .any(|&t| _mm256_movemask_epi8(_mm256_cmpgt_epi32(lanes(t), limit)) != 0)
}

/// The runs of [`rows_w16_bounded`]: the 16-word blocks of the byte rows
/// `w` (at most [`W16B_RUNS`]) cut greedily so that over each run every
/// lane's `Σ (⌊|w[k]| · xmax[k] / 2¹⁶⌋ + 1)` ([`w16_units`], the two
/// terms of a lane by `VPMADDWD` against ones) is at most
/// [`W16B_LANE_LIMIT`] in every row. Since `|w[k] · x[r][k]| ≤ |w[k]| ·
/// xmax[k] < 2¹⁶ · (⌊|w[k]| · xmax[k] / 2¹⁶⌋ + 1)`, every partial sum of a
/// lane over a run is below `2¹⁶ · 32767 < 2³¹`. The whole row is tried as
/// one run first. Writes the end (in words) of each run into `ends` and
/// returns their number, or `None` where one block alone exceeds the
/// bound (two products of `2¹⁵ · 2¹⁵` in one lane).
#[inline]
#[target_feature(enable = "avx2")]
fn w16_runs<const NR: usize>(
    w: [&[u8]; NR],
    xmax: &[u16],
    ends: &mut [usize; W16B_RUNS],
) -> Option<usize> {
    let len = w
        .iter()
        .map(|r| r.len() / 2)
        .min()
        .unwrap_or(0)
        .min(xmax.len());
    let blocks = len / LANES16;
    if blocks > W16B_RUNS {
        return None;
    }
    let limit = _mm256_set1_epi32(W16B_LANE_LIMIT);
    let ones = _mm256_set1_epi16(1);
    let over = |v: __m256i| _mm256_movemask_epi8(_mm256_cmpgt_epi32(v, limit)) != 0;
    // The whole row as one run first (almost every row on the shipped
    // models).
    if w16_whole(w, xmax, blocks) {
        *ends.first_mut()? = LANES16 * blocks;
        return Some(1);
    }
    let mut n = 0;
    let mut run = [_mm256_setzero_si256(); NR];
    for b in 0..blocks {
        let mut pair = [_mm256_setzero_si256(); NR];
        let mut cut = false;
        for (i, p) in pair.iter_mut().enumerate() {
            // SAFETY: `16 · b + 16 ≤ len`: 16 words of `xmax` and of each
            // row. The pair sums are at most 2¹⁵ + 2.
            *p = unsafe {
                let xm = _mm256_loadu_si256(xmax.as_ptr().add(LANES16 * b).cast::<__m256i>());
                _mm256_madd_epi16(w16_units(w[i], b, xm), ones)
            };
            if over(*p) {
                return None;
            }
            cut |= over(_mm256_add_epi32(run[i], *p));
        }
        if cut {
            *ends.get_mut(n)? = LANES16 * b;
            n += 1;
            run = pair;
        } else {
            for (r, p) in run.iter_mut().zip(&pair) {
                *r = _mm256_add_epi32(*r, *p);
            }
        }
    }
    *ends.get_mut(n)? = LANES16 * blocks;
    Some(n + 1)
}

/// The whole 16-word blocks of the `NR ≤ 2` byte rows `w` (`kc` words,
/// `2 · kc` bytes each) against inputs `0 .. kc` of each of the `NJ ≤ 5`
/// rows of `xs` (`NJ · d` words, `kc ≤ d`), `i32` lanes per run (`ends`:
/// the runs' ends, increasing, the last `kc`), added into `i64` after
/// each: the sums (exact under the caller's bound) into `out[j][i]` (`NJ`
/// pairs; `out[j][1]` is 0 for one row), or zeros if the shapes disagree.
#[inline]
#[target_feature(enable = "avx2")]
fn w16b_pass<const NR: usize, const NJ: usize>(
    w: [&[u8]; NR],
    ends: &[usize],
    xs: &[i16],
    d: usize,
    out: &mut [[i64; 2]],
) {
    let kc = w[0].len() / 2;
    out.iter_mut().for_each(|v| *v = [0; 2]);
    if NR > 2
        || NJ > W16B_JOINTS
        || out.len() != NJ
        || !kc.is_multiple_of(LANES16)
        || kc > d
        || w.iter().any(|r| r.len() != 2 * kc)
        || xs.len() != NJ * d
        || ends.last() != Some(&kc)
        || ends.iter().any(|e| !e.is_multiple_of(LANES16))
    {
        return;
    }
    let xp = xs.as_ptr();
    let mut k = 0;
    for &end in ends {
        let mut acc = [[_mm256_setzero_si256(); NR]; NJ];
        while k < end {
            // SAFETY: `k + 16 ≤ end ≤ kc` (the ends are multiples of 16,
            // the last `kc`): 16 words inside each row of `w` (`2 · kc`
            // bytes); for `j < NJ`, `j · d + k + 16 ≤ j · d + d`: inside
            // row `j` of `xs` (`NJ · d` words).
            unsafe {
                let wv: [__m256i; NR] = core::array::from_fn(|i| load_w16(w[i], k));
                for (j, aj) in acc.iter_mut().enumerate() {
                    let xv = _mm256_loadu_si256(xp.add(j * d + k).cast::<__m256i>());
                    for (a, wi) in aj.iter_mut().zip(&wv) {
                        *a = _mm256_add_epi32(*a, _mm256_madd_epi16(*wi, xv));
                    }
                }
            }
            k += LANES16;
        }
        for (o, aj) in out.iter_mut().zip(&acc) {
            let s = reduce2_i64(aj[0], aj.get(1).copied().unwrap_or(_mm256_setzero_si256()));
            o[0] = o[0].wrapping_add(s[0]);
            o[1] = o[1].wrapping_add(s[1]);
        }
    }
}

/// The eight `i32` lanes of `v` as four `i64` lanes, lane `i` holding
/// `v[i] + v[i + 4]` (both halves sign-extended and added; exact).
#[inline]
#[target_feature(enable = "avx2")]
fn wide_i64(v: __m256i) -> __m256i {
    _mm256_add_epi64(
        _mm256_cvtepi32_epi64(_mm256_castsi256_si128(v)),
        _mm256_cvtepi32_epi64(_mm256_extracti128_si256::<1>(v)),
    )
}

/// The sums of the eight `i32` lanes of `a` and of `b`, each in `i64`
/// (exact): both widened, the pairs of `i64` lanes interleaved and added,
/// then the two 128-bit halves.
#[inline]
#[target_feature(enable = "avx2")]
fn reduce2_i64(a: __m256i, b: __m256i) -> [i64; 2] {
    let (a, b) = (wide_i64(a), wide_i64(b));
    let t = _mm256_add_epi64(_mm256_unpacklo_epi64(a, b), _mm256_unpackhi_epi64(a, b));
    let s = _mm_add_epi64(_mm256_castsi256_si128(t), _mm256_extracti128_si256::<1>(t));
    let mut out = [0i64; 2];
    // SAFETY: 16 bytes into the 16-byte array `out`.
    unsafe { _mm_storeu_si128(out.as_mut_ptr().cast::<__m128i>(), s) };
    out
}

/// One chunk (`hi`, `lo`: `kc` words, a multiple of 16) against inputs
/// `k0 .. k0 + kc` of each of the `NJ ≤ 4` rows of `xs` (`NJ · d` words):
/// the exact `i64` sums, or zeros if the shapes disagree.
#[inline]
#[target_feature(enable = "avx2")]
fn w16_pass<const NJ: usize>(
    hi: &[i16],
    lo: &[i16],
    xs: &[i16],
    d: usize,
    k0: usize,
) -> [i64; W16_JOINTS] {
    let kc = hi.len();
    let mut out = [0i64; W16_JOINTS];
    if NJ > W16_JOINTS
        || lo.len() != kc
        || !kc.is_multiple_of(LANES16)
        || kc > W16_CHUNK
        || xs.len() != NJ * d
        || k0 + kc > d
    {
        return out;
    }
    let xp = xs.as_ptr();
    let mut acc = [[_mm256_setzero_si256(); 2]; NJ];
    let mut k = 0;
    while k < kc {
        // SAFETY: `k + 16 ≤ kc`: 16 words inside `hi` and `lo` (`kc`
        // words); for `j < NJ`, `j · d + k0 + k + 16 ≤ j · d + d`: inside
        // row `j` of `xs` (`NJ · d` words).
        unsafe {
            let h = _mm256_loadu_si256(hi.as_ptr().add(k).cast::<__m256i>());
            let l = _mm256_loadu_si256(lo.as_ptr().add(k).cast::<__m256i>());
            for (j, aj) in acc.iter_mut().enumerate() {
                let xv = _mm256_loadu_si256(xp.add(j * d + k0 + k).cast::<__m256i>());
                aj[0] = _mm256_add_epi32(aj[0], _mm256_madd_epi16(h, xv));
                aj[1] = _mm256_add_epi32(aj[1], _mm256_madd_epi16(l, xv));
            }
        }
        k += LANES16;
    }
    for (o, a) in out.iter_mut().zip(&acc) {
        // Lanes to i64: 256 · Σhi + Σlo, then the four i64 lanes added.
        let t = _mm256_add_epi64(_mm256_slli_epi64::<8>(wide_i64(a[0])), wide_i64(a[1]));
        let mut lanes = [0i64; 4];
        // SAFETY: 32 bytes into the 4-element `i64` array.
        unsafe { _mm256_storeu_si256(lanes.as_mut_ptr().cast::<__m256i>(), t) };
        *o = lanes.iter().fold(0i64, |s, &v| s.wrapping_add(v));
    }
    out
}

/// Channels per pass of [`adjacency_row`]: four vectors of eight `i32`
/// sums share each broadcast coefficient.
const ADJ_PASS: usize = 32;

/// One output row of [`super::super::portable::matmul_adjacency`] whose coefficients have
/// `Σⱼ |a_row[j]| < 2¹⁶`, or `Σⱼ |a_row[j]| · max |h| < 2³¹` (either way
/// every partial sum of `a · h` is below `2³¹` in magnitude and `i32`
/// lanes are exact): `out_row[c] = sat16(round(Σⱼ
/// a_row[j] · h[j][c] / 2^frac_bits))`, round half up as `Acc::output`
/// (`(v >> f) + (bit f − 1 of v)`), `h: [a_row.len(), d]`. Per pass 32 (or
/// 8) channels: each coefficient broadcast once, the `h` values widened
/// (`VPMOVSXWD`) and multiplied (`VPMULLD`). Returns `false`, having
/// written nothing, unless `d` is a multiple of 8, `frac_bits` is in `1
/// ..= 31`, `h` holds `a_row.len() · d` words and `out_row` `d`; the
/// caller checks the coefficient bound.
#[inline]
pub(super) fn adjacency_row(
    _: Avx2,
    a_row: &[i16],
    h: &[i16],
    d: usize,
    frac_bits: u32,
    out_row: &mut [i16],
) -> bool {
    // SAFETY: the `Avx2` proof: this CPU runs AVX2 code.
    unsafe { adjacency(a_row, h, d, frac_bits, out_row) }
}

#[target_feature(enable = "avx2")]
fn adjacency(a_row: &[i16], h: &[i16], d: usize, frac_bits: u32, out_row: &mut [i16]) -> bool {
    let joints = a_row.len();
    if d == 0
        || !d.is_multiple_of(LANES32)
        || !(1..=31).contains(&frac_bits)
        || h.len() != joints * d
        || out_row.len() != d
    {
        return false;
    }
    let mut c0 = 0;
    while c0 < d {
        if c0 + ADJ_PASS <= d {
            adjacency_pairs::<2>(a_row, h, d, c0, frac_bits, out_row);
            c0 += ADJ_PASS;
        } else if c0 + 2 * LANES32 <= d {
            adjacency_pairs::<1>(a_row, h, d, c0, frac_bits, out_row);
            c0 += 2 * LANES32;
        } else {
            adjacency_pass::<1>(a_row, h, d, c0, frac_bits, out_row);
            c0 += LANES32;
        }
    }
    true
}

/// Channels `c0 .. c0 + 16 · NG` of [`adjacency`] (`c0 + 16 · NG ≤ d`,
/// checked by the caller's loop), two joints per `VPMADDWD`: rows `j` and
/// `j + 1` of `h` interleaved word by word (`VPUNPCKLWD` / `VPUNPCKHWD`,
/// channels 0–3 and 8–11 of the 16 in one vector, 4–7 and 12–15 in the
/// other) against the broadcast pair `a_row[j], a_row[j + 1]` (an odd last
/// joint paired with a zero coefficient). Each `VPMADDWD` lane is
/// `a_row[j] · h[j][c] + a_row[j + 1] · h[j + 1][c]`, a partial sum of the
/// row, below `2³¹` in magnitude under the caller's bound (so never the one
/// wrapping case `2 · (-2¹⁵)²`), and every running sum is one too: the
/// `i32` lanes are exact, the integers of [`adjacency_pass`]. The rounded
/// halves are packed back in channel order by `VPACKSSDW` (which works
/// within 128-bit halves, undoing the unpacking's order).
#[inline]
#[target_feature(enable = "avx2")]
fn adjacency_pairs<const NG: usize>(
    a_row: &[i16],
    h: &[i16],
    d: usize,
    c0: usize,
    frac_bits: u32,
    out_row: &mut [i16],
) {
    let joints = a_row.len();
    if c0 + 2 * LANES32 * NG > d || h.len() < joints * d || out_row.len() < d {
        return;
    }
    let mut lo = [_mm256_setzero_si256(); NG];
    let mut hi = [_mm256_setzero_si256(); NG];
    for (p, pair) in a_row.chunks(2).enumerate() {
        let j = 2 * p;
        let (a0, a1, next) = match *pair {
            [a0, a1] => (a0, a1, j + 1),
            // The odd last joint: its own row twice, the second times 0.
            [a0] => (a0, 0, j),
            _ => continue,
        };
        let av = _mm256_set1_epi32(pair_word(a0, a1));
        for (g, (l, hg)) in lo.iter_mut().zip(hi.iter_mut()).enumerate() {
            let c = c0 + 2 * LANES32 * g;
            // SAFETY: `j, next < joints` and `c + 16 ≤ d` (checked above):
            // 16 words of rows `j` and `next` of `h` (`joints · d` words).
            let (h0, h1) = unsafe {
                (
                    _mm256_loadu_si256(h.as_ptr().add(j * d + c).cast::<__m256i>()),
                    _mm256_loadu_si256(h.as_ptr().add(next * d + c).cast::<__m256i>()),
                )
            };
            *l = _mm256_add_epi32(*l, _mm256_madd_epi16(_mm256_unpacklo_epi16(h0, h1), av));
            *hg = _mm256_add_epi32(*hg, _mm256_madd_epi16(_mm256_unpackhi_epi16(h0, h1), av));
        }
    }
    let round = |a: __m256i| adjacency_round(a, frac_bits);
    for (g, (&l, &hg)) in lo.iter().zip(&hi).enumerate() {
        let y = _mm256_packs_epi32(round(l), round(hg));
        // SAFETY: `c0 + 16 · (g + 1) ≤ d ≤ out_row.len()` (checked above).
        unsafe {
            _mm256_storeu_si256(
                out_row
                    .as_mut_ptr()
                    .add(c0 + 2 * LANES32 * g)
                    .cast::<__m256i>(),
                y,
            );
        }
    }
}

/// Joints up to which [`adjacency_rows`] takes a whole `A·H` (a bit per
/// row in its masks).
pub(super) const ADJ_ROWS_MAX: usize = 32;

/// The rows of [`super::super::portable::matmul_adjacency`] whose bit is
/// set in `rows` (each one whose `i32` sums the caller has shown exact, as
/// for [`adjacency_row`]), in the arithmetic of [`adjacency_pairs`] and
/// with its integers, by 32 channels for all those rows at once: the
/// chunk's pairs of `h` rows are interleaved once (`VPUNPCKLWD` /
/// `VPUNPCKHWD`, an odd last joint paired with itself and a zero
/// coefficient) and every output row reads them, instead of interleaving
/// them again for each of the `J` rows. Returns the rows stored as a bit
/// mask: `rows`, or 0 (nothing written) unless `joints ≤ 32`, `d` is a
/// multiple of 32, `frac_bits` is in `1 ..= 31`, `a` holds `joints²`
/// words, `h` `joints · d` and `out` at least `joints · d`.
#[inline]
#[allow(clippy::too_many_arguments)]
pub(super) fn adjacency_rows(
    _: Avx2,
    a: &[i16],
    joints: usize,
    h: &[i16],
    d: usize,
    frac_bits: u32,
    rows: u32,
    out: &mut [i16],
) -> u32 {
    // SAFETY: the `Avx2` proof: this CPU runs AVX2 code.
    unsafe { adjacency_all(a, joints, h, d, frac_bits, rows, out) }
}

#[target_feature(enable = "avx2")]
#[allow(clippy::too_many_arguments)]
fn adjacency_all(
    a: &[i16],
    joints: usize,
    h: &[i16],
    d: usize,
    frac_bits: u32,
    rows: u32,
    out: &mut [i16],
) -> u32 {
    const PAIRS: usize = ADJ_ROWS_MAX / 2;
    if joints == 0
        || joints > ADJ_ROWS_MAX
        || d == 0
        || !d.is_multiple_of(ADJ_PASS)
        || !(1..=31).contains(&frac_bits)
        || a.len() != joints * joints
        || h.len() != joints * d
        || out.len() < joints * d
    {
        return 0;
    }
    let np = joints.div_ceil(2);
    // Per row, its coefficient pairs as the broadcast word
    // `a[j][2p] | a[j][2p + 1] << 16` (0 past the last joint).
    let mut coef = [[0i32; PAIRS]; ADJ_ROWS_MAX];
    for (cj, a_row) in coef.iter_mut().zip(a.chunks_exact(joints)) {
        for (c, pair) in cj.iter_mut().zip(a_row.chunks(2)) {
            *c = pair_word(
                pair.first().copied().unwrap_or(0),
                pair.get(1).copied().unwrap_or(0),
            );
        }
    }
    let zero = _mm256_setzero_si256();
    let mut inter = [[zero; 4]; PAIRS];
    let mut c0 = 0;
    while c0 < d {
        for (p, q) in inter.iter_mut().enumerate().take(np) {
            let (j, next) = (2 * p, (2 * p + 1).min(joints - 1));
            for (g, qg) in q.chunks_exact_mut(2).enumerate() {
                let c = c0 + 2 * LANES32 * g;
                // SAFETY: `j, next < joints` and `c + 16 ≤ c0 + 32 ≤ d`
                // (`d` a multiple of 32): 16 words of rows `j` and `next`
                // of `h` (`joints · d` words, checked above).
                let (h0, h1) = unsafe {
                    (
                        _mm256_loadu_si256(h.as_ptr().add(j * d + c).cast::<__m256i>()),
                        _mm256_loadu_si256(h.as_ptr().add(next * d + c).cast::<__m256i>()),
                    )
                };
                qg[0] = _mm256_unpacklo_epi16(h0, h1);
                qg[1] = _mm256_unpackhi_epi16(h0, h1);
            }
        }
        for (j, (cj, o_row)) in coef
            .iter()
            .zip(out.chunks_exact_mut(d))
            .enumerate()
            .take(joints)
        {
            if rows & (1 << j) == 0 {
                continue;
            }
            let mut acc = [zero; 4];
            for (q, &c) in inter.iter().zip(cj).take(np) {
                let av = _mm256_set1_epi32(c);
                for (s, &v) in acc.iter_mut().zip(q) {
                    *s = _mm256_add_epi32(*s, _mm256_madd_epi16(v, av));
                }
            }
            let round = |v: __m256i| adjacency_round(v, frac_bits);
            let y0 = _mm256_packs_epi32(round(acc[0]), round(acc[1]));
            let y1 = _mm256_packs_epi32(round(acc[2]), round(acc[3]));
            // SAFETY: `c0 + 32 ≤ d = o_row.len()`: 16 words at `c0` and at
            // `c0 + 16`.
            unsafe {
                _mm256_storeu_si256(o_row.as_mut_ptr().add(c0).cast::<__m256i>(), y0);
                _mm256_storeu_si256(
                    o_row.as_mut_ptr().add(c0 + 2 * LANES32).cast::<__m256i>(),
                    y1,
                );
            }
        }
        c0 += ADJ_PASS;
    }
    rows & if joints == 32 {
        u32::MAX
    } else {
        (1u32 << joints) - 1
    }
}

/// Channels `c0 .. c0 + 8 · NV` of [`adjacency`] (`c0 + 8 · NV ≤ d`,
/// checked by the caller's loop).
#[inline]
#[target_feature(enable = "avx2")]
fn adjacency_pass<const NV: usize>(
    a_row: &[i16],
    h: &[i16],
    d: usize,
    c0: usize,
    frac_bits: u32,
    out_row: &mut [i16],
) {
    if c0 + LANES32 * NV > d || h.len() < a_row.len() * d || out_row.len() < d {
        return;
    }
    let mut acc = [_mm256_setzero_si256(); NV];
    for (j, &aj) in a_row.iter().enumerate() {
        let av = _mm256_set1_epi32(i32::from(aj));
        for (v, a) in acc.iter_mut().enumerate() {
            // SAFETY: `j · d + c0 + 8v + 8 ≤ j · d + d ≤ h.len()` (checked
            // above): 8 words of row `j` of `h`.
            let hv = unsafe { load8(h.as_ptr().add(j * d + c0 + LANES32 * v)) };
            *a = _mm256_add_epi32(*a, _mm256_mullo_epi32(av, _mm256_cvtepi16_epi32(hv)));
        }
    }
    for (v, a) in acc.iter().enumerate() {
        let r = adjacency_round(*a, frac_bits);
        // SAFETY: `c0 + 8v + 8 ≤ d ≤ out_row.len()` (checked above).
        unsafe { store8(out_row.as_mut_ptr().add(c0 + LANES32 * v), pack8(r)) };
    }
}

/// `A·H`'s rounding of eight `i32` sums, `(v >> f) + (bit f − 1 of v)`
/// (round half up, as `Acc::output`), `f = frac_bits` in `1 ..= 31`
/// (checked by [`adjacency`]).
#[inline]
#[target_feature(enable = "avx2")]
fn adjacency_round(a: __m256i, frac_bits: u32) -> __m256i {
    let f = _mm_cvtsi32_si128(frac_bits as i32);
    let f1 = _mm_cvtsi32_si128(frac_bits as i32 - 1);
    _mm256_add_epi32(
        _mm256_sra_epi32(a, f),
        _mm256_and_si256(_mm256_sra_epi32(a, f1), _mm256_set1_epi32(1)),
    )
}

/// [`super::super::portable::SplitBlock::dot`]: per input pair one broadcast of the two
/// activations and four `VPMADDWD`s (16 outputs × the `hi` and `lo`
/// parts), then `256 · hi + lo` in `i64` lanes. `x` holds at most
/// `2 · SPLIT_PAIRS` inputs (a missing last one counts as 0).
#[inline]
pub(super) fn split_block_dot(
    _: Avx2,
    parts: &[[[i16; 2 * OUT_BLOCK]; 2]; SPLIT_PAIRS],
    x: &[i16],
) -> [i64; OUT_BLOCK] {
    // SAFETY: the `Avx2` proof: this CPU runs AVX2 code.
    unsafe { split_dot(parts, x, &[0; OUT_BLOCK]) }
}

/// [`split_block_dot`] plus `base` (widened and added in the `i64` lanes):
/// [`super::super::portable::SplitBlock::dot_from`].
#[inline]
pub(super) fn split_block_dot_from(
    _: Avx2,
    parts: &[[[i16; 2 * OUT_BLOCK]; 2]; SPLIT_PAIRS],
    x: &[i16],
    base: &[i32; OUT_BLOCK],
) -> [i64; OUT_BLOCK] {
    // SAFETY: the `Avx2` proof: this CPU runs AVX2 code.
    unsafe { split_dot(parts, x, base) }
}

#[inline]
#[target_feature(enable = "avx2")]
fn split_dot(
    parts: &[[[i16; 2 * OUT_BLOCK]; 2]; SPLIT_PAIRS],
    x: &[i16],
    base: &[i32; OUT_BLOCK],
) -> [i64; OUT_BLOCK] {
    let mut acc = [_mm256_setzero_si256(); 4];
    for (p, part) in parts.iter().enumerate().take(x.len().div_ceil(2)) {
        let x0 = x.get(2 * p).copied().unwrap_or(0);
        let x1 = x.get(2 * p + 1).copied().unwrap_or(0);
        let xv = _mm256_set1_epi32(pair_word(x0, x1));
        for (h, row) in part.iter().enumerate() {
            // SAFETY: words 0 .. 16 and 16 .. 32 of a 32-word array.
            let (a, b) = unsafe {
                (
                    _mm256_loadu_si256(row.as_ptr().cast::<__m256i>()),
                    _mm256_loadu_si256(row.as_ptr().add(16).cast::<__m256i>()),
                )
            };
            acc[2 * h] = _mm256_add_epi32(acc[2 * h], _mm256_madd_epi16(a, xv));
            acc[2 * h + 1] = _mm256_add_epi32(acc[2 * h + 1], _mm256_madd_epi16(b, xv));
        }
    }
    let mut out = [0i64; OUT_BLOCK];
    // Outputs 0 .. 8 are in acc[0] (hi) / acc[2] (lo), 8 .. 16 in acc[1] / acc[3].
    for half in 0..2 {
        for q in 0..2 {
            let pick = |v: __m256i| {
                if q == 0 {
                    _mm256_castsi256_si128(v)
                } else {
                    _mm256_extracti128_si256::<1>(v)
                }
            };
            let hi = _mm256_cvtepi32_epi64(pick(acc[half]));
            let lo = _mm256_cvtepi32_epi64(pick(acc[2 + half]));
            let at = 8 * half + 4 * q;
            // SAFETY: `at + 4 ≤ 16`: four i32 inside `base`.
            let b = unsafe { _mm_loadu_si128(base.as_ptr().add(at).cast::<__m128i>()) };
            let v = _mm256_add_epi64(_mm256_slli_epi64::<8>(hi), lo);
            let v = _mm256_add_epi64(v, _mm256_cvtepi32_epi64(b));
            // SAFETY: `at + 4 ≤ 16`: four i64 inside `out`.
            unsafe { _mm256_storeu_si256(out.as_mut_ptr().add(at).cast::<__m256i>(), v) };
        }
    }
    out
}

/// Elements per activation vector (`i32` lanes).
const LANES32: usize = 8;

/// [`super::super::portable::gate_sigmoid`] on whole groups of 16; returns how many it
/// did: the saturating sums by `VPADDSW`, then each sum's `sigmoid_q11`
/// read from [`SIGMOID_Q11`] (the function itself, tabulated at build
/// time over every `i16`; 128 KB, of which a gate's inputs touch a few
/// cache lines around 0). Replaces the gather of the interpolation's knots
/// (about a third of the time of the gates on the shipped models).
#[inline]
pub(super) fn gate_sigmoid(_: Avx2, a: &mut [i16], b: &[i16]) -> usize {
    // SAFETY: the `Avx2` proof: this CPU runs AVX2 code.
    unsafe { sigmoid_groups(a, b) }
}

#[target_feature(enable = "avx2")]
fn sigmoid_groups(a: &mut [i16], b: &[i16]) -> usize {
    let mut n = 0;
    for (ac, bc) in a.chunks_exact_mut(LANES16).zip(b.chunks_exact(LANES16)) {
        let mut x = [0u16; LANES16];
        // SAFETY: 16 words in each chunk of `a` and `b`; 32 bytes into `x`.
        unsafe {
            let v = _mm256_adds_epi16(
                _mm256_loadu_si256(ac.as_ptr().cast::<__m256i>()),
                _mm256_loadu_si256(bc.as_ptr().cast::<__m256i>()),
            );
            _mm256_storeu_si256(x.as_mut_ptr().cast::<__m256i>(), v);
        }
        for (d, &i) in ac.iter_mut().zip(&x) {
            *d = SIGMOID_Q11[usize::from(i)];
        }
        n += LANES16;
    }
    n
}

/// `sigmoid_q11` of every `i16` (index: the input's bits as `u16`),
/// computed at build time from the `const fn` itself, so the table holds
/// its integers by construction (`gates_vs_scalar` reads every entry
/// through [`gate_sigmoid`] too).
static SIGMOID_Q11: [i16; 65536] = {
    let mut t = [0i16; 65536];
    let mut i = 0;
    while i < 65536 {
        t[i] = sigmoid_q11(i as u16 as i16);
        i += 1;
    }
    t
};

/// `tanh_q11` of every `i16`, as [`SIGMOID_Q11`].
static TANH_Q11: [i16; 65536] = {
    let mut t = [0i16; 65536];
    let mut i = 0;
    while i < 65536 {
        t[i] = tanh_q11(i as u16 as i16);
        i += 1;
    }
    t
};

/// [`super::super::portable::gate_tanh`] on whole groups of 16; returns how many it did:
/// the pre-activations in vector form, then each one's `tanh_q11` read
/// from [`TANH_Q11`], as [`gate_sigmoid`].
#[inline]
pub(super) fn gate_tanh(_: Avx2, c: &mut [i16], x: &[i16], r: &[i16]) -> usize {
    // SAFETY: the `Avx2` proof: this CPU runs AVX2 code.
    unsafe { tanh_groups(c, x, r) }
}

#[target_feature(enable = "avx2")]
fn tanh_groups(c: &mut [i16], x: &[i16], r: &[i16]) -> usize {
    let mut n = 0;
    let chunks = x.chunks_exact(LANES16).zip(r.chunks_exact(LANES16));
    for (cc, (xc, rc)) in c.chunks_exact_mut(LANES16).zip(chunks) {
        let mut p = [0u16; LANES16];
        // SAFETY: 16 words in each chunk of `c`, `x` and `r`; 32 bytes
        // into `p`.
        unsafe {
            let cv = _mm256_loadu_si256(cc.as_ptr().cast::<__m256i>());
            // VPMULHRSW: (r · c + 2¹⁴) >> 15, the round-half-up product
            // (exact for r ≥ 0, which never makes the one wrapping case
            // -32768 · -32768).
            let rhc = _mm256_mulhrs_epi16(_mm256_loadu_si256(rc.as_ptr().cast::<__m256i>()), cv);
            let pre = _mm256_adds_epi16(_mm256_loadu_si256(xc.as_ptr().cast::<__m256i>()), rhc);
            _mm256_storeu_si256(p.as_mut_ptr().cast::<__m256i>(), pre);
        }
        for (d, &i) in cc.iter_mut().zip(&p) {
            *d = TANH_Q11[usize::from(i)];
        }
        n += LANES16;
    }
    n
}

/// [`super::super::portable::gru_update`] on whole groups of 8; returns how many it did.
/// Exact in `i32` lanes: with `P = u · h = 2¹⁵ · Ph + Pl` (`0 ≤ Pl <
/// 2¹⁵`) and `Q = (32768 − u) · c` (`|Q| ≤ 2³⁰`), `⌊(8P + Q + 2¹⁷) /
/// 2¹⁸⌋ = Ph + ⌊(8 · Pl + Q + 2¹⁷) / 2¹⁸⌋`, whose numerator is below
/// `2³¹`. Needs `0 ≤ u ≤ 32767`; groups holding any other `u` are left
/// to the portable loop (the return value stops before the first).
#[inline]
pub(super) fn gru_update(_: Avx2, h: &mut [i16], u: &[i16], c: &[i16]) -> usize {
    // SAFETY: the `Avx2` proof: this CPU runs AVX2 code.
    unsafe { update_groups(h, u, c) }
}

/// [`super::super::portable::gru_update_rows`]: every row's whole groups
/// of 8 by [`update_groups`], the rest of the row (and a group with a
/// negative `u`) by [`gru_update_scalar`], all rows in one call. Always
/// `true`.
#[inline]
#[allow(clippy::too_many_arguments)]
pub(super) fn gru_update_rows(
    _: Avx2,
    h: &mut [i16],
    d: usize,
    o0: usize,
    n: usize,
    u: &[i16],
    c: &[i16],
    rows: usize,
) -> bool {
    // SAFETY: the `Avx2` proof: this CPU runs AVX2 code.
    unsafe { update_rows(h, d, o0, n, u, c, rows) }
}

#[target_feature(enable = "avx2")]
#[allow(clippy::too_many_arguments)]
fn update_rows(
    h: &mut [i16],
    d: usize,
    o0: usize,
    n: usize,
    u: &[i16],
    c: &[i16],
    rows: usize,
) -> bool {
    if n == 0 {
        return true;
    }
    for (r, (u_row, c_row)) in u
        .chunks_exact(n)
        .zip(c.chunks_exact(n))
        .take(rows)
        .enumerate()
    {
        let Some(h_row) = h.get_mut(r * d + o0..r * d + o0 + n) else {
            break;
        };
        let k = update_groups(h_row, u_row, c_row);
        if let (Some(h), Some(u), Some(c)) = (h_row.get_mut(k..), u_row.get(k..), c_row.get(k..)) {
            gru_update_scalar(h, u, c);
        }
    }
    true
}

#[inline]
#[target_feature(enable = "avx2")]
fn update_groups(h: &mut [i16], u: &[i16], c: &[i16]) -> usize {
    let n = h.len().min(u.len()).min(c.len()) / LANES32 * LANES32;
    let mut k = 0;
    while k < n {
        // SAFETY: `k + 8 ≤ n`: 8 words of `h`, `u` and `c`.
        let done = unsafe { update8(h.as_mut_ptr().add(k), u.as_ptr().add(k), c.as_ptr().add(k)) };
        if !done {
            return k;
        }
        k += LANES32;
    }
    n
}

/// 8 words at `p`.
///
/// # Safety
/// `p .. p + 8` must lie inside one slice of `i16`.
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn load8(p: *const i16) -> __m128i {
    // SAFETY: the caller's contract.
    unsafe { _mm_loadu_si128(p.cast::<__m128i>()) }
}

/// Stores 8 words at `p`.
///
/// # Safety
/// `p .. p + 8` must lie inside one mutable slice of `i16`.
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn store8(p: *mut i16, v: __m128i) {
    // SAFETY: the caller's contract.
    unsafe { _mm_storeu_si128(p.cast::<__m128i>(), v) }
}

/// The state update of 8 lanes ([`gru_update`]); `false`, having stored
/// nothing, if some `u` is negative.
///
/// # Safety
/// `h .. h + 8`, `u .. u + 8`, `c .. c + 8` must each lie inside one
/// slice of `i16` (`h`'s mutable).
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn update8(h: *mut i16, u: *const i16, c: *const i16) -> bool {
    // SAFETY: the caller's contract.
    let (hv, uv, cv) = unsafe { (load8(h), load8(u), load8(c)) };
    let (h32, u32_, c32) = (
        _mm256_cvtepi16_epi32(hv),
        _mm256_cvtepi16_epi32(uv),
        _mm256_cvtepi16_epi32(cv),
    );
    if _mm256_movemask_epi8(_mm256_cmpgt_epi32(_mm256_setzero_si256(), u32_)) != 0 {
        return false;
    }
    let p = _mm256_mullo_epi32(u32_, h32);
    let q = _mm256_mullo_epi32(_mm256_sub_epi32(_mm256_set1_epi32(32768), u32_), c32);
    let ph = _mm256_srai_epi32::<15>(p);
    let pl = _mm256_and_si256(p, _mm256_set1_epi32(0x7FFF));
    let num = _mm256_add_epi32(
        _mm256_add_epi32(_mm256_slli_epi32::<3>(pl), q),
        _mm256_set1_epi32(1 << 17),
    );
    let r = _mm256_add_epi32(ph, _mm256_srai_epi32::<18>(num));
    // SAFETY: the caller's contract.
    unsafe { store8(h, pack8(r)) };
    true
}

/// 8 `i32` lanes saturated to `i16` (`VPACKSSDW`), in order.
#[inline]
#[target_feature(enable = "avx2")]
fn pack8(v: __m256i) -> __m128i {
    _mm_packs_epi32(_mm256_castsi256_si128(v), _mm256_extracti128_si256::<1>(v))
}

/// Eight lanes' requantizers in the vector form of [`BlockRequant`] and
/// [`QuadRequant`]: for a biased sum `v` that fits `i32`, `y = ((v · mult
/// + half) >> 32) >> hs`, clamped below at `lo` and saturated to `i16`.
/// [`requant_block16`], [`tail_rows`] and [`requant_pairs`] share it.
#[derive(Clone, Copy)]
struct Requant8 {
    mult: __m256i,
    mult_odd: __m256i,
    /// The even lanes' `half` (lanes 0, 2, 4, 6) as four `i64`.
    half_even: __m256i,
    /// The odd lanes' (1, 3, 5, 7).
    half_odd: __m256i,
    hs: __m256i,
    lo: __m256i,
}

impl Requant8 {
    /// From the eight lanes' multipliers, halves, shifts and lower clamp.
    #[inline]
    #[target_feature(enable = "avx2")]
    fn new(mult: [i32; 8], half: [i64; 8], hs: [u32; 8], lo: i16) -> Self {
        let hs = hs.map(|v| v as i32);
        let even = [half[0], half[2], half[4], half[6]];
        let odd = [half[1], half[3], half[5], half[7]];
        // SAFETY: 32 bytes of each 8 × 4-byte or 4 × 8-byte array.
        let (mult, hs, half_even, half_odd) = unsafe {
            (
                _mm256_loadu_si256(mult.as_ptr().cast::<__m256i>()),
                _mm256_loadu_si256(hs.as_ptr().cast::<__m256i>()),
                _mm256_loadu_si256(even.as_ptr().cast::<__m256i>()),
                _mm256_loadu_si256(odd.as_ptr().cast::<__m256i>()),
            )
        };
        Self {
            mult,
            mult_odd: _mm256_shuffle_epi32::<0xF5>(mult),
            half_even,
            half_odd,
            hs,
            lo: _mm256_set1_epi32(i32::from(lo)),
        }
    }

    /// The eight outputs of the biased sums `v`: the products are
    /// `VPMULDQ` of the even and the odd lanes, whose high words are
    /// merged, shifted by `VPSRAVD`, clamped below and saturated by
    /// `VPACKSSDW`.
    #[inline]
    #[target_feature(enable = "avx2")]
    fn apply(&self, v: __m256i) -> __m128i {
        let pe = _mm256_add_epi64(_mm256_mul_epi32(v, self.mult), self.half_even);
        // The odd lanes moved down by `VPSHUFD` (not a 64-bit shift, which
        // LLVM turns into a three-`VPMULUDQ` 64-bit product).
        let po = _mm256_add_epi64(
            _mm256_mul_epi32(_mm256_shuffle_epi32::<0xF5>(v), self.mult_odd),
            self.half_odd,
        );
        // High words: the even lanes' moved down, the odd lanes' in place.
        let hi = _mm256_blend_epi32::<0b1010_1010>(_mm256_srli_epi64::<32>(pe), po);
        pack8(_mm256_max_epi32(_mm256_srav_epi32(hi, self.hs), self.lo))
    }

    /// Lanes `at .. at + 8` of a [`BlockRequant`].
    #[inline]
    #[target_feature(enable = "avx2")]
    fn of_block(q: &BlockRequant, at: usize) -> Self {
        Self::new(
            core::array::from_fn(|i| q.mult[at + i]),
            core::array::from_fn(|i| q.half[at + i]),
            core::array::from_fn(|i| q.hs[at + i]),
            q.lo,
        )
    }
}

/// [`super::super::portable::requant_block`]: eight outputs per pass, in the arithmetic of
/// [`requant_quads`]. The `i64` sums plus the biases are narrowed to `i32`
/// lanes (their low words) and widened back; if any differs from its
/// `i64` value the block is left to the caller (`false`, nothing stored).
#[inline]
pub(super) fn requant_block(
    _: Avx2,
    sums: &[i64; OUT_BLOCK],
    q: &BlockRequant,
    out: &mut [i16],
) -> bool {
    // SAFETY: the `Avx2` proof: this CPU runs AVX2 code.
    unsafe { requant_block16(sums, q, out) }
}

#[target_feature(enable = "avx2")]
fn requant_block16(sums: &[i64; OUT_BLOCK], q: &BlockRequant, out: &mut [i16]) -> bool {
    if out.len() < OUT_BLOCK {
        return false;
    }
    const HALF: usize = OUT_BLOCK / 2;
    let mut y = [_mm_setzero_si128(); 2];
    let low_words = _mm256_setr_epi32(0, 2, 4, 6, 0, 2, 4, 6);
    for (p, yp) in y.iter_mut().enumerate() {
        let at = HALF * p;
        // SAFETY: 8 `i64` (two loads of 32 bytes), 8 `i32` (32 bytes) of
        // arrays of `OUT_BLOCK = 16` from `at ≤ 8`.
        let (s0, s1, b) = unsafe {
            (
                _mm256_loadu_si256(sums.as_ptr().add(at).cast::<__m256i>()),
                _mm256_loadu_si256(sums.as_ptr().add(at + 4).cast::<__m256i>()),
                _mm256_loadu_si256(q.bias.as_ptr().add(at).cast::<__m256i>()),
            )
        };
        let v0 = _mm256_add_epi64(s0, _mm256_cvtepi32_epi64(_mm256_castsi256_si128(b)));
        let v1 = _mm256_add_epi64(s1, _mm256_cvtepi32_epi64(_mm256_extracti128_si256::<1>(b)));
        // The low words in order: lanes 0..4 from v0, 4..8 from v1.
        let v = _mm256_blend_epi32::<0b1111_0000>(
            _mm256_permutevar8x32_epi32(v0, low_words),
            _mm256_permutevar8x32_epi32(v1, low_words),
        );
        let back0 = _mm256_cvtepi32_epi64(_mm256_castsi256_si128(v));
        let back1 = _mm256_cvtepi32_epi64(_mm256_extracti128_si256::<1>(v));
        let same = _mm256_and_si256(_mm256_cmpeq_epi64(back0, v0), _mm256_cmpeq_epi64(back1, v1));
        if _mm256_movemask_epi8(same) != -1 {
            return false;
        }
        *yp = Requant8::of_block(q, at).apply(v);
    }
    // SAFETY: `out.len() ≥ 16` (checked above): 8 words at 0 and at 8.
    unsafe {
        store8(out.as_mut_ptr(), y[0]);
        store8(out.as_mut_ptr().add(HALF), y[1]);
    }
    true
}

/// [`super::super::portable::tail_rows_requant`]: per row, the 16 sums as
/// `i32` lanes, `base + Σ_p VPMADDWD(pair p of the weights, the row's input
/// pair p) + bias` (each `VPMADDWD` exact: a lane's two products sum
/// to `2³¹`, which wraps, only for two weights and two inputs of `-32768`,
/// so where the block has such a weight pair a row holding an input of
/// `-32768` is left to the caller), every addition checked for
/// signed overflow (a row where one overflows is left to the caller), then
/// requantized in the arithmetic of [`requant_block16`] (the same integers
/// for sums that fit `i32`, which these are). Returns the rows stored as a
/// bit mask.
#[inline]
pub(super) fn tail_rows_requant(
    _: Avx2,
    t: &TailRows<'_>,
    q: &BlockRequant,
    out: &mut [i16],
    stride: usize,
    col: usize,
) -> u32 {
    // SAFETY: the `Avx2` proof: this CPU runs AVX2 code.
    unsafe { tail_rows(t, q, out, stride, col) }
}

#[target_feature(enable = "avx2")]
fn tail_rows(
    t: &TailRows<'_>,
    q: &BlockRequant,
    out: &mut [i16],
    stride: usize,
    col: usize,
) -> u32 {
    const HALF: usize = OUT_BLOCK / 2;
    let np = t.nk.div_ceil(2);
    if t.nk == 0 || np > TAIL_PAIRS || t.rows > 32 || t.k0 + t.nk > t.d_in {
        return 0;
    }
    let zero = _mm256_setzero_si256();
    // Per pair and half (8 outputs): 16 words of the pair.
    let mut w = [[zero; 2]; TAIL_PAIRS];
    for (p, wp) in w.iter_mut().enumerate().take(np) {
        for (h, v) in wp.iter_mut().enumerate() {
            // SAFETY: 16 words at `16 · h ≤ 16` of the 32-word pair.
            *v = unsafe {
                _mm256_loadu_si256(t.pairs[p].as_ptr().add(2 * HALF * h).cast::<__m256i>())
            };
        }
    }
    // The requantizers per half, and the biases.
    let rq = [Requant8::of_block(q, 0), Requant8::of_block(q, HALF)];
    // SAFETY: 8 `i32` (32 bytes) at 0 and at 8 of the 16-word `bias`.
    let b = unsafe {
        [
            _mm256_loadu_si256(q.bias.as_ptr().cast::<__m256i>()),
            _mm256_loadu_si256(q.bias.as_ptr().add(HALF).cast::<__m256i>()),
        ]
    };
    // A `VPMADDWD` lane can wrap only as `2 · (-2¹⁵)²`: both weights and
    // both inputs -32768. Without such a weight pair no row needs the test
    // of its inputs.
    let mut min_pair = zero;
    for wp in w.iter().take(np) {
        for &v in wp {
            min_pair = _mm256_or_si256(
                min_pair,
                _mm256_cmpeq_epi32(v, _mm256_set1_epi32(0x8000_8000_u32 as i32)),
            );
        }
    }
    let check_x = _mm256_movemask_epi8(min_pair) != 0;
    let (w, b, rq) = (&w, &b, &rq);
    let mut done = 0u32;
    for r in 0..t.rows {
        let row = if np == 1 {
            tail_row::<1>(t, r, w, b, rq, check_x, out, stride, col)
        } else {
            tail_row::<2>(t, r, w, b, rq, check_x, out, stride, col)
        };
        if row {
            done |= 1 << r;
        }
    }
    done
}

/// Row `r` of [`tail_rows`] with `NP` input pairs: its 16 sums, each
/// addition checked for signed overflow, requantized and stored; `false`
/// (nothing stored) where one overflows, the row is missing, or (with
/// `check_x`) it holds an input of -32768.
#[inline]
#[target_feature(enable = "avx2")]
#[allow(clippy::too_many_arguments)]
fn tail_row<const NP: usize>(
    t: &TailRows<'_>,
    r: usize,
    w: &[[__m256i; 2]; TAIL_PAIRS],
    b: &[__m256i; 2],
    rq: &[Requant8; 2],
    check_x: bool,
    out: &mut [i16],
    stride: usize,
    col: usize,
) -> bool {
    const HALF: usize = OUT_BLOCK / 2;
    // a + b, with the lanes where it overflowed (sign bit set) or-ed into ovf.
    let add = |a: __m256i, b: __m256i, ovf: &mut __m256i| {
        let s = _mm256_add_epi32(a, b);
        *ovf = _mm256_or_si256(
            *ovf,
            _mm256_and_si256(_mm256_xor_si256(a, s), _mm256_xor_si256(b, s)),
        );
        s
    };
    let xa = r * t.d_in + t.k0;
    let ba = r * t.d_out + t.ob;
    let oa = r * stride + col;
    let (Some(xr), Some(base), Some(dst)) = (
        t.x.get(xa..xa + t.nk),
        t.base.get(ba..ba + OUT_BLOCK),
        out.get_mut(oa..oa + OUT_BLOCK),
    ) else {
        return false;
    };
    if check_x && xr.contains(&i16::MIN) {
        return false;
    }
    let zero = _mm256_setzero_si256();
    let mut xv = [zero; NP];
    for (v, pair) in xv.iter_mut().zip(xr.chunks(2)) {
        *v = _mm256_set1_epi32(pair_word(
            pair.first().copied().unwrap_or(0),
            pair.get(1).copied().unwrap_or(0),
        ));
    }
    let mut ovf = zero;
    let mut y = [_mm_setzero_si128(); 2];
    for (h, (yh, c)) in y.iter_mut().zip(base.chunks_exact(HALF)).enumerate() {
        // SAFETY: 8 `i32` (32 bytes) of the 8-element chunk.
        let mut v = unsafe { _mm256_loadu_si256(c.as_ptr().cast::<__m256i>()) };
        for (wp, &xp) in w.iter().zip(&xv) {
            v = add(v, _mm256_madd_epi16(wp[h], xp), &mut ovf);
        }
        *yh = rq[h].apply(add(v, b[h], &mut ovf));
    }
    if _mm256_movemask_ps(_mm256_castsi256_ps(ovf)) != 0 {
        return false;
    }
    // SAFETY: `dst` holds 16 words: 8 at 0 and at 8.
    unsafe {
        store8(dst.as_mut_ptr(), y[0]);
        store8(dst.as_mut_ptr().add(HALF), y[1]);
    }
    true
}

/// [`super::super::portable::requant_quads`]: two joints (8 outputs) per pass (an odd last one with its sums twice). The biased
/// sums wrap in `i32` lanes and a pair with a wrapped one (same signs in,
/// another sign out) is left to the caller; the products are `VPMULDQ`
/// of the even and the odd lanes, whose high words (`v · m + half) >> 32`
/// are merged, shifted by `VPSRAVD`, clamped below and saturated by
/// `VPACKSSDW`.
#[inline]
pub(super) fn requant_quads(
    _: Avx2,
    sums: &[[i32; QUAD]],
    q: &QuadRequant,
    out: &mut [i16],
    start: usize,
    stride: usize,
) -> usize {
    // SAFETY: the `Avx2` proof: this CPU runs AVX2 code.
    unsafe { requant_pairs(sums, q, out, start, stride) }
}

#[inline]
#[target_feature(enable = "avx2")]
fn requant_pairs(
    sums: &[[i32; QUAD]],
    q: &QuadRequant,
    out: &mut [i16],
    start: usize,
    stride: usize,
) -> usize {
    // The four rows' requantizers for both joints of a pass.
    let dup = |i: usize| i % QUAD;
    let rq = Requant8::new(
        core::array::from_fn(|i| q.mult[dup(i)]),
        core::array::from_fn(|i| q.half[dup(i)]),
        core::array::from_fn(|i| q.hs[dup(i)]),
        q.lo,
    );
    let bias8: [i32; 8] = core::array::from_fn(|i| q.bias[dup(i)]);
    // SAFETY: 32 bytes of the 8-element arrays (here and below).
    let bias = unsafe { _mm256_loadu_si256(bias8.as_ptr().cast::<__m256i>()) };
    // The biased sums, or `None` where one wrapped (s and bias of one
    // sign, the sum of the other).
    let biased = |s: __m256i| {
        let v = _mm256_add_epi32(s, bias);
        let wrapped = _mm256_andnot_si256(_mm256_xor_si256(s, bias), _mm256_xor_si256(s, v));
        (_mm256_movemask_ps(_mm256_castsi256_ps(wrapped)) == 0).then_some(v)
    };
    let mut r = 0;
    while r + 2 <= sums.len() {
        let (a0, a1) = (start + r * stride, start + (r + 1) * stride);
        if a0 + QUAD > out.len() || a1 + QUAD > out.len() {
            return r;
        }
        let Some(pair) = sums.get(r..r + 2) else {
            return r;
        };
        // SAFETY: two arrays of four `i32`, contiguous: 32 bytes.
        let s = unsafe { _mm256_loadu_si256(pair.as_flattened().as_ptr().cast::<__m256i>()) };
        let Some(v) = biased(s) else {
            return r;
        };
        let y = rq.apply(v);
        // SAFETY: `a0 + 4`, `a1 + 4 ≤ out.len()` (checked above): 8 bytes each.
        unsafe {
            _mm_storel_epi64(out.as_mut_ptr().add(a0).cast::<__m128i>(), y);
            _mm_storel_epi64(
                out.as_mut_ptr().add(a1).cast::<__m128i>(),
                _mm_unpackhi_epi64(y, y),
            );
        }
        r += 2;
    }
    // An odd last row: its four sums twice, the first four outputs stored.
    if let Some(last) = sums.get(r) {
        let a0 = start + r * stride;
        if a0 + QUAD > out.len() {
            return r;
        }
        let twice: [i32; 8] = core::array::from_fn(|i| last[dup(i)]);
        // SAFETY: as above.
        let s = unsafe { _mm256_loadu_si256(twice.as_ptr().cast::<__m256i>()) };
        let Some(v) = biased(s) else {
            return r;
        };
        let y = rq.apply(v);
        // SAFETY: `a0 + 4 ≤ out.len()` (checked above): 8 bytes.
        unsafe { _mm_storel_epi64(out.as_mut_ptr().add(a0).cast::<__m128i>(), y) };
        r += 1;
    }
    r
}
