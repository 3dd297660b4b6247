//! The x86-64 AVX-512 VNNI kernel (`VPDPWSSD`): with `kernels::cortex_m::asm`,
//! `kernels::cortex_m::gates`, `kernels::mve::asm`, `kernels::x86::avx2` and
//! `kernels::x86::cpu` the only modules of the runtime with `unsafe` code.
//!
//! Built into every x86-64 build as `#[target_feature(enable =
//! "avx512f,avx512bw,avx512vnni")]` functions, and run only while
//! `kernels::x86::cpu` has
//! [`KernelSet::Avx512Vnni`](crate::kernels::KernelSet::Avx512Vnni) in force:
//! chosen at run time in a default build (the CPU asked once), at compile
//! time in a build that enables these features (`-C target-cpu=native` on
//! such a machine, or `-C target-feature=+avx512f,+avx512bw,+avx512vnni`).
//! Each entry point takes a [`Vnni`] proof and makes one call into
//! `#[target_feature]` code. The result is **exactly the integer** of the
//! portable `i32` chunk sum ([`super::super::portable::dot_rows_w8_i32`]): `VPDPWSSD` adds
//! pairs of signed 16 × 16 products to 32-bit lanes modulo `2³²` (the
//! non-saturating form), and the lanes are summed with wrapping adds, so
//! any order gives the same `i32`.
//!
//! # The audit
//!
//! The `unsafe` blocks only load: `_mm512_loadu_si512` of 32 `i16` at
//! offsets `k < d` of slices whose lengths were checked to hold `d` (the
//! weights) and `4 · d` or `d` (the joint rows) words, `d` a multiple of 32.
//! Unaligned loads are allowed (`loadu`). The one store, in
//! [`unpack_i8_row`], writes 32 words at offsets `k + 32 ≤ n` of the output
//! slice (`n` its checked length), reading 32 bytes at the same offsets of
//! the packed row. The other `unsafe` is the entry points' calls of the
//! `#[target_feature]` functions, each entry point holding a [`Vnni`]:
//! `kernels::x86::cpu` makes one only while the AVX-512 VNNI set is in force,
//! and puts it in force only on a CPU (and OS) that runs it.

#![allow(unsafe_code)]

use core::arch::x86_64::{
    __m256i, __m512i, _mm256_loadu_si256, _mm512_add_epi32, _mm512_castsi512_si128,
    _mm512_cvtepi8_epi16, _mm512_dpwssd_epi32, _mm512_loadu_si512, _mm512_permutexvar_epi16,
    _mm512_reduce_add_epi32, _mm512_set_epi16, _mm512_setzero_si512, _mm512_shuffle_i32x4,
    _mm512_storeu_si512, _mm512_unpackhi_epi32, _mm512_unpackhi_epi64, _mm512_unpacklo_epi32,
    _mm512_unpacklo_epi64, _mm_cvtsi128_si32, _mm_extract_epi32,
};

use super::cpu::Vnni;
use crate::kernels::portable::I8_CHUNK;

/// `i16` words per vector.
const LANES16: usize = 32;

/// [`super::super::portable::dot_rows_w8_i32`] with four joints per pass: each vector of
/// widened weights is loaded once for four `VPDPWSSD`s. Returns `false`,
/// having written nothing, unless `d = w.len()` is a positive multiple of
/// 32 and at most [`I8_CHUNK`].
#[inline]
pub(super) fn dot_rows_w8(_: Vnni, w: &[i16], x: &[i16], sums: &mut [i32]) -> bool {
    // SAFETY: the `Vnni` proof: this CPU runs AVX-512 F/BW/VNNI code.
    unsafe { dot_rows(w, x, sums) }
}

#[target_feature(enable = "avx512f,avx512bw,avx512vnni")]
fn dot_rows(w: &[i16], x: &[i16], sums: &mut [i32]) -> bool {
    let d = w.len();
    if d == 0 || !d.is_multiple_of(LANES16) || d > I8_CHUNK {
        return false;
    }
    let rows = (x.len() / d).min(sums.len());
    let (Some(x), Some(sums)) = (x.get(..rows * d), sums.get_mut(..rows)) else {
        return false;
    };
    let mut x4 = x.chunks_exact(4 * d);
    let mut s4 = sums.chunks_exact_mut(4);
    for (xs, ss) in (&mut x4).zip(&mut s4) {
        ss.copy_from_slice(&dot4(w, xs));
    }
    for (xr, s) in x4.remainder().chunks_exact(d).zip(s4.into_remainder()) {
        *s = dot1(w, xr);
    }
    true
}

/// 32 words at `p`.
///
/// # Safety
/// `p .. p + 32` must lie inside one slice of `i16`.
#[inline]
#[target_feature(enable = "avx512f")]
unsafe fn load(p: *const i16) -> __m512i {
    // SAFETY: the caller's contract; `loadu` needs no alignment.
    unsafe { _mm512_loadu_si512(p.cast()) }
}

/// Four joints: `xs` holds `4 · d` words (`d = w.len()`, a multiple of 32).
#[inline]
#[target_feature(enable = "avx512f,avx512bw,avx512vnni")]
fn dot4(w: &[i16], xs: &[i16]) -> [i32; 4] {
    let d = w.len();
    if xs.len() != 4 * d || !d.is_multiple_of(LANES16) {
        return [0; 4];
    }
    let (wp, xp) = (w.as_ptr(), xs.as_ptr());
    let mut acc = [_mm512_setzero_si512(); 4];
    let mut k = 0;
    while k < d {
        // SAFETY: `k + 32 ≤ d` (d a multiple of 32) and `j < 4`, so each
        // `wp + k`, `xp + j·d + k` starts 32 words inside `w` or `xs`.
        let (wv, x0, x1, x2, x3) = unsafe {
            (
                load(wp.add(k)),
                load(xp.add(k)),
                load(xp.add(d + k)),
                load(xp.add(2 * d + k)),
                load(xp.add(3 * d + k)),
            )
        };
        acc[0] = _mm512_dpwssd_epi32(acc[0], wv, x0);
        acc[1] = _mm512_dpwssd_epi32(acc[1], wv, x1);
        acc[2] = _mm512_dpwssd_epi32(acc[2], wv, x2);
        acc[3] = _mm512_dpwssd_epi32(acc[3], wv, x3);
        k += LANES16;
    }
    reduce4(acc)
}

/// The four lane sums of `acc[0..4]` at once (wrapping, like the lane
/// adds): pairs of vectors interleaved and added twice, then the four
/// 128-bit quarters added, 13 instructions instead of four separate
/// reductions (about 40).
#[inline]
#[target_feature(enable = "avx512f")]
fn reduce4(acc: [__m512i; 4]) -> [i32; 4] {
    let [a0, a1, a2, a3] = acc;
    // Per 128-bit quarter: [a0₀+a0₂, a1₀+a1₂, a0₁+a0₃, a1₁+a1₃] etc.
    let t0 = _mm512_add_epi32(_mm512_unpacklo_epi32(a0, a1), _mm512_unpackhi_epi32(a0, a1));
    let t1 = _mm512_add_epi32(_mm512_unpacklo_epi32(a2, a3), _mm512_unpackhi_epi32(a2, a3));
    // Per quarter: [Σa0, Σa1, Σa2, Σa3] of that quarter.
    let u = _mm512_add_epi32(_mm512_unpacklo_epi64(t0, t1), _mm512_unpackhi_epi64(t0, t1));
    // Add the quarters: swap halves, then swap quarters within halves.
    let v = _mm512_add_epi32(u, _mm512_shuffle_i32x4::<0b0100_1110>(u, u));
    let v = _mm512_add_epi32(v, _mm512_shuffle_i32x4::<0b1011_0001>(v, v));
    let q = _mm512_castsi512_si128(v);
    [
        _mm_cvtsi128_si32(q),
        _mm_extract_epi32::<1>(q),
        _mm_extract_epi32::<2>(q),
        _mm_extract_epi32::<3>(q),
    ]
}

/// One joint (`xr`: `d` words).
#[inline]
#[target_feature(enable = "avx512f,avx512bw,avx512vnni")]
fn dot1(w: &[i16], xr: &[i16]) -> i32 {
    let d = w.len();
    if xr.len() != d || !d.is_multiple_of(LANES16) {
        return 0;
    }
    let mut acc = _mm512_setzero_si512();
    let mut k = 0;
    while k < d {
        // SAFETY: `k + 32 ≤ d`: 32 words inside `w` and `xr`.
        let (wv, xv) = unsafe { (load(w.as_ptr().add(k)), load(xr.as_ptr().add(k))) };
        acc = _mm512_dpwssd_epi32(acc, wv, xv);
        k += LANES16;
    }
    _mm512_reduce_add_epi32(acc)
}

/// [`super::super::portable::unpack_i8_row`] for the whole 32-weight blocks of a row: 32
/// packed bytes sign-extended (`VPMOVSXBW`) and put back in natural order
/// within each group of four (`VPERMW`, the blob's order `0, 2, 1, 3` is
/// its own inverse). Returns how many weights it widened (a multiple of
/// 32); the caller widens the rest.
#[inline]
pub(super) fn unpack_i8_row(_: Vnni, packed: &[u8], out: &mut [i16]) -> usize {
    // SAFETY: the `Vnni` proof: this CPU runs AVX-512 F/BW code.
    unsafe { unpack_blocks(packed, out) }
}

#[target_feature(enable = "avx512f,avx512bw")]
fn unpack_blocks(packed: &[u8], out: &mut [i16]) -> usize {
    let n = packed.len().min(out.len()) / LANES16 * LANES16;
    #[rustfmt::skip]
    let order = _mm512_set_epi16(
        31, 29, 30, 28, 27, 25, 26, 24, 23, 21, 22, 20, 19, 17, 18, 16,
        15, 13, 14, 12, 11, 9, 10, 8, 7, 5, 6, 4, 3, 1, 2, 0,
    );
    let mut k = 0;
    while k < n {
        // SAFETY: `k + 32 ≤ n ≤ packed.len(), out.len()`: 32 bytes of
        // `packed` and 32 words of `out` (unaligned access allowed).
        unsafe {
            let b = _mm256_loadu_si256(packed.as_ptr().add(k).cast::<__m256i>());
            let w = _mm512_permutexvar_epi16(order, _mm512_cvtepi8_epi16(b));
            _mm512_storeu_si512(out.as_mut_ptr().add(k).cast(), w);
        }
        k += LANES16;
    }
    n
}
