//! The Cortex-M4/M7/M33 fast paths (the DSP extension without MVE:
//! `SMLAD`, `SMLALD`, `SXTB16`, `QADD16`), chosen at compile time for Arm
//! targets with the DSP extension, no MVE and `r9` not reserved
//! ([`super`]'s one `cfg` choice). [`CortexM`] says which paths this target
//! has: the layer kernels and `A·H` of [`asm`] (the two-rows-per-pass
//! fused `i8` blocks, the four-joint `i16` passes with the `Q`-flag redo,
//! the eight-channel adjacency rows), the gates of [`gates`]. Each is the
//! integer of the portable code it replaces; the audit of every `unsafe`
//! block is beside it in those two modules.

mod asm;
mod gates;

use super::portable::{round_i32, FastRequant, WideRequant};
use super::{FastPaths, KernelSet};

/// The Cortex-M4/M7 fast paths.
pub(super) struct CortexM;

#[allow(clippy::too_many_arguments)]
impl FastPaths for CortexM {
    const SET: KernelSet = KernelSet::CortexMDsp;
    // Four i32 sums stay in registers and each product is one
    // SMLABB/SMLABT (sixteen would spill to the stack).
    const CHANNEL_BLOCK: usize = 4;
    // The two-row kernel needs fewer loads per MAC than the one-row one.
    const PAIRED_ROWS: bool = true;

    #[inline]
    fn unpack_i8_prefix(packed: &[u8], out: &mut [i16]) -> usize {
        asm::unpack_i8_groups(packed, out)
    }
    #[inline]
    fn decode_i16_row(bytes: &[u8], out: &mut [i16]) -> bool {
        asm::decode_i16_row(bytes, out);
        true
    }
    #[inline]
    fn dot_rows_w8_i32(w: &[i16], x: &[i16], sums: &mut [i32]) -> bool {
        asm::dot_rows_w8(w, x, sums)
    }
    #[inline]
    fn unpack_i8_rows2(row0: &[u8], row1: &[u8], d: usize, out: &mut [i16]) -> bool {
        asm::unpack_i8_rows2(row0, row1, d, out)
    }
    #[inline]
    fn dot2_rows_w8_i32(
        w2: &[i16],
        x: &[i16],
        d: usize,
        sums0: &mut [i32],
        sums1: &mut [i32],
    ) -> bool {
        asm::dot2_rows_w8(w2, x, d, sums0, sums1)
    }
    #[inline]
    fn pair_requant_w8(
        rows2: &[u8],
        d: usize,
        x: &[i16],
        n: usize,
        q: [FastRequant; 2],
        relu: bool,
        out: &mut [i16],
        at: usize,
        stride: usize,
        w2: &mut [i16],
    ) -> Option<bool> {
        asm::pair_requant_w8(rows2, d, x, n, q, relu, out, at, stride, w2)
    }
    #[inline]
    fn pairs_requant_w8(
        rows: &[u8],
        d: usize,
        x: &[i16],
        n: usize,
        q: &[[FastRequant; 2]],
        relu: bool,
        out: &mut [i16],
        at: usize,
        stride: usize,
        scratch: &mut [i16],
    ) -> Option<usize> {
        asm::pairs_requant_w8(rows, d, x, n, q, relu, out, at, stride, scratch)
    }
    #[inline]
    fn pair_requant_w16(
        rows2: &[u8],
        d: usize,
        x: &[i16],
        n: usize,
        q: [WideRequant; 2],
        relu: bool,
        out: &mut [i16],
        at: usize,
        stride: usize,
    ) -> usize {
        asm::pair_requant_w16(rows2, d, x, n, q, relu, out, at, stride).unwrap_or(0)
    }
    #[inline]
    fn pairs_requant_w16(
        rows: &[u8],
        d: usize,
        x: &[i16],
        n: usize,
        q: &[[WideRequant; 2]],
        relu: bool,
        out: &mut [i16],
        at: usize,
        stride: usize,
    ) -> Option<usize> {
        asm::pairs_requant_w16(rows, d, x, n, q, relu, out, at, stride)
    }
    #[inline]
    fn dot_rows_w16(w: &[i16], x: &[i16], sums: &mut [i64]) -> bool {
        asm::dot_rows_w16(w, x, sums)
    }
    #[inline]
    fn gate_sigmoid_prefix(a: &mut [i16], b: &[i16]) -> usize {
        gates::gate_sigmoid(a, b)
    }
    #[inline]
    fn gate_tanh_prefix(c: &mut [i16], x: &[i16], r: &[i16]) -> usize {
        gates::gate_tanh(c, x, r)
    }
    #[inline]
    fn gru_update_prefix(h: &mut [i16], u: &[i16], c: &[i16]) -> usize {
        gates::gru_update(h, u, c)
    }
    // The whole row in one assembly block where it applies (eight
    // channels per pass for d = 64, 128, 256; else four).
    #[inline]
    fn adjacency_row_i32(
        a_row: &[i16],
        l1: u32,
        h: &[i16],
        d: usize,
        frac_bits: u32,
        out_row: &mut [i16],
    ) -> bool {
        asm::adjacency_row8(a_row, l1, h, d, frac_bits, out_row)
            || asm::adjacency_row4(a_row, h, d, frac_bits, out_row)
    }
    #[inline]
    fn adjacency_row_i64(
        a_row: &[i16],
        h: &[i16],
        d: usize,
        frac_bits: u32,
        out_row: &mut [i16],
    ) -> bool {
        asm::adjacency_row8_wide(a_row, h, d, frac_bits, out_row)
    }
    #[inline]
    fn adjacency_block(
        narrow: bool,
        a_row: &[i16],
        h: &[i16],
        d: usize,
        c0: usize,
        frac_bits: u32,
        out: &mut [i16],
    ) -> bool {
        if !narrow {
            return false;
        }
        match asm::adjacency_block4(a_row, h, d, c0) {
            Some(v) => {
                for (y, &s) in out.iter_mut().zip(&v) {
                    *y = round_i32(s, frac_bits);
                }
                true
            }
            None => false,
        }
    }
}
