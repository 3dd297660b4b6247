//! The x86-64 AVX2 kernels (`VPMADDWD`): with `kernels::cortex_m` and
//! `kernels::x86`, one of the three modules of the runtime with `unsafe`
//! code.
//!
//! Built only when the build enables AVX2 and not AVX-512 VNNI (`-C
//! target-cpu=native` on an AMD Zen 3 or an Intel core without AVX-512;
//! builds with VNNI run `kernels::x86` instead). The runtime is `no_std`,
//! so there is no run-time detection: a default x86-64 build runs the
//! portable kernels. Every function here computes **exactly the integer**
//! of its portable twin: `VPMADDWD` forms the two signed 16 × 16 products
//! of each 32-bit lane and their sum exactly (a pair of widened `i8`
//! weights times any `i16` activations is below `2²⁴` in magnitude), the
//! lane sums and the final reduction are wrapping `i32` adds, so any order
//! gives the same `i32` as the portable chunk sum (whose bound,
//! [`super::I8_CHUNK`] products, keeps it exact).
//!
//! # The audit
//!
//! The `unsafe` blocks are vector loads and stores at offsets `k` with
//! `k + 16 ≤ n` words (or `k + 16 ≤ n` bytes) of slices whose length `n`
//! was checked just before (unaligned access, `loadu`/`storeu`, is allowed
//! on x86-64), and the calls of the `#[target_feature]` functions, whose
//! features this module's `cfg` guarantees for the whole build.

#![allow(unsafe_code)]

use core::arch::x86_64::{
    __m128i, __m256i, _mm256_add_epi32, _mm256_castsi256_si128, _mm256_cvtepi8_epi16,
    _mm256_extracti128_si256, _mm256_hadd_epi32, _mm256_loadu_si256, _mm256_madd_epi16,
    _mm256_setzero_si256, _mm256_storeu_si256, _mm_add_epi32, _mm_loadu_si128, _mm_setr_epi8,
    _mm_shuffle_epi8, _mm_storeu_si128,
};

use super::{I8_CHUNK, QUAD};

/// `i16` words per vector.
const LANES16: usize = 16;

/// Weight rows per pass of [`dot4_packed_rows`] (two passes per group of
/// four).
const PASS_ROWS: usize = 2;

/// Joints per pass of [`dot4_packed_rows`]: 2 rows × 5 joints = 10
/// accumulators, the two weight vectors, one activation vector and one
/// product fit the 16 vector registers with none spilled (4 × 3 spills).
const QUAD_JOINTS: usize = 5;

/// [`super::dot4_packed_rows_w8_i32`]: the four packed rows are widened
/// once into a stack buffer ([`widen`], 2 KB), then run against every
/// joint, [`PASS_ROWS`] rows × [`QUAD_JOINTS`] joints per pass: per 16
/// inputs, two weight and five activation loads for ten `VPMADDWD`s. Returns `false`, having written nothing,
/// unless `d` is a positive multiple of 16, at most [`I8_CHUNK`], and
/// each row holds `d` bytes.
pub(super) fn dot4_packed_rows(rows: [&[u8]; QUAD], x: &[i16], d: usize, sums: &mut [i32]) -> bool {
    if d == 0 || !d.is_multiple_of(LANES16) || d > I8_CHUNK || rows.iter().any(|r| r.len() < d) {
        return false;
    }
    let m = (x.len() / d).min(sums.len() / QUAD);
    let mut buf = [[0i16; I8_CHUNK]; QUAD];
    for (b, r) in buf.iter_mut().zip(rows) {
        // SAFETY: the features are enabled for the whole build (module cfg).
        unsafe { widen(&r[..d], &mut b[..d]) };
    }
    for (p, pair) in buf.chunks_exact(PASS_ROWS).enumerate() {
        let w = [&pair[0][..d], &pair[1][..d]];
        let mut r0 = 0;
        while r0 < m {
            let nj = (m - r0).min(QUAD_JOINTS);
            let Some(xs) = x.get(r0 * d..(r0 + nj) * d) else {
                return false;
            };
            // SAFETY: as above.
            let s = unsafe {
                match nj {
                    5 => pass::<5>(w, xs),
                    4 => pass::<4>(w, xs),
                    3 => pass::<3>(w, xs),
                    2 => pass::<2>(w, xs),
                    _ => pass::<1>(w, xs),
                }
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

/// One packed row (a multiple of 16 bytes) widened into natural order:
/// per 16 bytes one `VPSHUFB` (the blob's group order `0, 2, 1, 3` is its
/// own inverse) and one `VPMOVSXBW`.
#[inline]
#[target_feature(enable = "avx2")]
fn widen(packed: &[u8], out: &mut [i16]) {
    let n = packed.len().min(out.len()) / LANES16 * LANES16;
    let order = _mm_setr_epi8(0, 2, 1, 3, 4, 6, 5, 7, 8, 10, 9, 11, 12, 14, 13, 15);
    let mut k = 0;
    while k < n {
        // SAFETY: `k + 16 ≤ n`: 16 bytes of `packed`, 16 words of `out`.
        unsafe {
            let b = _mm_loadu_si128(packed.as_ptr().add(k).cast::<__m128i>());
            let v = _mm256_cvtepi8_epi16(_mm_shuffle_epi8(b, order));
            _mm256_storeu_si256(out.as_mut_ptr().add(k).cast::<__m256i>(), v);
        }
        k += LANES16;
    }
}

/// One pass over `NJ ≤ 5` joints (`xs`: `NJ · d` words, `d = w[i].len()`
/// a multiple of 16): `[joint][row]` sums.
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
