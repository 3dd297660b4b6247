//! The x86-64 fast paths, chosen at run time: every x86-64 build holds
//! the AVX2 kernels ([`avx2`]) and the AVX-512 VNNI kernel ([`vnni`]),
//! compiled with `#[target_feature(enable = ...)]`, and [`cpu`] says
//! which set is in force (asked of the CPU once, or forced by a test).
//! [`X86`] says which paths there are; each asks [`cpu`] for the proof
//! that its set is in force ([`cpu::Avx2`], [`cpu::Vnni`]) and declines
//! without one. Each is the integer of the portable code it replaces; the
//! audit of every `unsafe` block is beside it in those modules.

mod avx2;
pub(super) mod cpu;
mod vnni;

use super::portable::{BlockRequant, QuadRequant, SplitParts, TailRows, OUT_BLOCK, QUAD};
use super::{FastPaths, KernelSet};

/// The x86-64 fast paths (AVX2, AVX-512 VNNI).
pub(super) struct X86;

impl FastPaths for X86 {
    // The set of a build without run-time choice; x86-64 builds ask `cpu`.
    const SET: KernelSet = KernelSet::Portable;
    const BOUNDED: bool = true;

    #[inline]
    fn unpack_i8_prefix(packed: &[u8], out: &mut [i16]) -> usize {
        // With AVX-512 the whole 32-weight blocks are widened with
        // VPMOVSXBW + VPERMW (a multiple of four, so the groups stay
        // aligned).
        cpu::vnni().map_or(0, |t| vnni::unpack_i8_row(t, packed, out))
    }
    #[inline]
    fn dot_rows_w8_i32(w: &[i16], x: &[i16], sums: &mut [i32]) -> bool {
        cpu::vnni().is_some_and(|t| vnni::dot_rows_w8(t, w, x, sums))
    }
    #[inline]
    fn quad_rows() -> bool {
        // Not with AVX-512 VNNI, which keeps the one-row VPDPWSSD kernel.
        cpu::in_force() == KernelSet::Avx2
    }
    #[inline]
    #[allow(clippy::too_many_arguments)]
    fn dot4_requant(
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
        cpu::avx2()
            .and_then(|t| avx2::dot4_requant(t, rows, x, d, sums, wide, q, out, start, stride))
    }
    #[inline]
    fn dot4_packed_rows_w8_i32(
        rows: [&[u8]; QUAD],
        x: &[i16],
        d: usize,
        sums: &mut [i32],
        wide: &mut [i16],
    ) -> bool {
        cpu::avx2().is_some_and(|t| avx2::dot4_packed_rows(t, rows, x, d, sums, wide))
    }
    #[inline]
    fn dot_rows_w16(w: &[i16], x: &[i16], sums: &mut [i64]) -> bool {
        cpu::avx2().is_some_and(|t| avx2::dot_rows_w16(t, w, x, sums))
    }
    #[inline]
    fn w16_bounded() -> bool {
        cpu::avx2().is_some()
    }
    #[inline]
    fn dot_rows_w16_bounded(w: &[i16], x: &[i16], xmax: &[u16], sums: &mut [i64]) -> bool {
        cpu::avx2().is_some_and(|t| avx2::dot_rows_w16_bounded(t, w, x, xmax, sums))
    }
    #[inline]
    fn dot_rows_w16le_short(w: &[u8], d: usize, x: &[i16], sums: &mut [i64]) -> bool {
        cpu::avx2().is_some_and(|t| avx2::dot_rows_w16le_short(t, w, d, x, sums))
    }
    #[inline]
    fn input_maxima(x: &[i16], rows: usize, max: &mut [u16]) -> bool {
        cpu::avx2().is_some_and(|t| avx2::input_maxima(t, x, rows, max))
    }
    #[inline]
    fn dot2_rows_w16le_bounded(
        w: [&[u8]; 2],
        d: usize,
        x: &[i16],
        xmax: &[u16],
        sums: &mut [[i64; 2]],
    ) -> bool {
        cpu::avx2().is_some_and(|t| avx2::dot2_rows_w16le_bounded(t, w, d, x, xmax, sums))
    }
    #[inline]
    fn dot4_rows_w16le_i32(
        w: [&[u8]; QUAD],
        d: usize,
        x: &[i16],
        xmax: &[u16],
        sums: &mut [[i32; QUAD]],
        wide: &mut [[i64; QUAD]],
    ) -> Option<u32> {
        cpu::avx2().and_then(|t| avx2::dot4_rows_w16le_i32(t, w, d, x, xmax, sums, wide))
    }
    #[inline]
    fn requant_quads(
        sums: &[[i32; QUAD]],
        q: &QuadRequant,
        out: &mut [i16],
        start: usize,
        stride: usize,
    ) -> usize {
        cpu::avx2().map_or(0, |t| avx2::requant_quads(t, sums, q, out, start, stride))
    }
    #[inline]
    fn block_requant() -> bool {
        cpu::avx2().is_some()
    }
    #[inline]
    fn requant_block(sums: &[i64; OUT_BLOCK], q: &BlockRequant, out: &mut [i16]) -> bool {
        cpu::avx2().is_some_and(|t| avx2::requant_block(t, sums, q, out))
    }
    #[inline]
    fn tail_rows_requant(
        t: &TailRows<'_>,
        q: &BlockRequant,
        out: &mut [i16],
        stride: usize,
        col: usize,
    ) -> u32 {
        cpu::avx2().map_or(0, |a| avx2::tail_rows_requant(a, t, q, out, stride, col))
    }
    #[inline]
    fn split_w16() -> bool {
        cpu::avx2().is_some()
    }
    #[inline]
    fn split_block_dot(parts: &SplitParts, x: &[i16]) -> Option<[i64; OUT_BLOCK]> {
        cpu::avx2().map(|t| avx2::split_block_dot(t, parts, x))
    }
    #[inline]
    fn split_block_dot_from(
        parts: &SplitParts,
        x: &[i16],
        base: &[i32; OUT_BLOCK],
    ) -> Option<[i64; OUT_BLOCK]> {
        cpu::avx2().map(|t| avx2::split_block_dot_from(t, parts, x, base))
    }
    #[inline]
    fn gate_sigmoid_prefix(a: &mut [i16], b: &[i16]) -> usize {
        cpu::avx2().map_or(0, |t| avx2::gate_sigmoid(t, a, b))
    }
    #[inline]
    fn gate_tanh_prefix(c: &mut [i16], x: &[i16], r: &[i16]) -> usize {
        cpu::avx2().map_or(0, |t| avx2::gate_tanh(t, c, x, r))
    }
    #[inline]
    fn gru_update_prefix(h: &mut [i16], u: &[i16], c: &[i16]) -> usize {
        cpu::avx2().map_or(0, |t| avx2::gru_update(t, h, u, c))
    }
    #[inline]
    fn gru_update_rows(
        h: &mut [i16],
        d: usize,
        o0: usize,
        n: usize,
        u: &[i16],
        c: &[i16],
        rows: usize,
    ) -> bool {
        cpu::avx2().is_some_and(|t| avx2::gru_update_rows(t, h, d, o0, n, u, c, rows))
    }
    #[inline]
    fn adjacency_bounded() -> bool {
        cpu::avx2().is_some()
    }
    #[inline]
    fn adjacency_row_i32(
        a_row: &[i16],
        _l1: u32,
        h: &[i16],
        d: usize,
        frac_bits: u32,
        out_row: &mut [i16],
    ) -> bool {
        cpu::avx2().is_some_and(|t| avx2::adjacency_row(t, a_row, h, d, frac_bits, out_row))
    }
    #[inline]
    #[allow(clippy::too_many_arguments)]
    fn adjacency_rows_i32(
        a: &[i16],
        joints: usize,
        h: &[i16],
        d: usize,
        frac_bits: u32,
        rows: u32,
        out: &mut [i16],
    ) -> u32 {
        cpu::avx2().map_or(0, |t| {
            avx2::adjacency_rows(t, a, joints, h, d, frac_bits, rows, out)
        })
    }
}
