//! The Cortex-M55 fast paths (MVE, Helium), chosen at compile time for
//! Arm M-profile targets with MVE (which Rust reports as `target_feature =
//! "neon"`) and `r9` not reserved ([`super`]'s one `cfg` choice). [`Mve`]
//! says which paths this target has, all in [`asm`] (tail-predicated
//! loops, no alignment precondition): the `i8` rows, the `i16` rows with
//! `i32` narrowing, the vector requantization, `A·H` by sixteen channels,
//! the gates and the state update, the row widening and decoding. Each is
//! the integer of the portable code it replaces; the audit of every
//! `unsafe` block is beside it in [`asm`].

mod asm;

use super::{FastPaths, KernelSet};

/// The Cortex-M55 fast paths.
pub(super) struct Mve;

impl FastPaths for Mve {
    const SET: KernelSet = KernelSet::CortexMMve;

    #[inline]
    fn unpack_i8_prefix(packed: &[u8], out: &mut [i16]) -> usize {
        asm::unpack_i8_groups(packed, out)
    }
    #[inline]
    fn decode_i16_row(bytes: &[u8], out: &mut [i16]) -> bool {
        asm::decode_i16_row(bytes, out)
    }
    #[inline]
    fn dot_rows_w8_i32(w: &[i16], x: &[i16], sums: &mut [i32]) -> bool {
        asm::dot_rows_w8(w, x, sums)
    }
    #[inline]
    fn requantize_i32(
        sums: &[i32],
        b: i32,
        m: i32,
        s: u32,
        relu: bool,
        out: &mut [i16],
        stride: usize,
    ) -> bool {
        asm::requantize_i32(sums, b, m, s, relu, out, stride)
    }
    #[inline]
    fn dot_rows_w16_i32(w: &[i16], x: &[i16], sums: &mut [i32]) -> bool {
        asm::dot_rows_w16_i32(w, x, sums)
    }
    #[inline]
    fn sigmoid_add_q11(a: &mut [i16], b: &[i16]) -> bool {
        asm::sigmoid_add_q11(a, b)
    }
    #[inline]
    fn tanh_gate_q11(c: &mut [i16], x: &[i16], r: &[i16]) -> bool {
        asm::tanh_gate_q11(c, x, r)
    }
    #[inline]
    fn state_update_q15(h: &mut [i16], u: &[i16], c: &[i16]) -> bool {
        asm::state_update_q15(h, u, c)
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
        let Ok(out) = <&mut [i16; asm::ADJ_BLOCK]>::try_from(out) else {
            return false;
        };
        if narrow {
            asm::adjacency_block16(a_row, h, d, c0, frac_bits, out)
        } else {
            asm::adjacency_block16_wide(a_row, h, d, c0, frac_bits, out)
        }
    }
}
