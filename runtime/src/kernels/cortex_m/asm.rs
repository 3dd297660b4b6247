//! Hand-written Cortex-M4/M7 kernels (`SMLAD`, `SMLALD`, `SXTB16`): with
//! `kernels::mve::asm`, `kernels::x86::avx2` and `kernels::x86::vnni`, the only code of the
//! runtime that is `unsafe`.
//!
//! Built only for 32-bit Arm with the DSP extension and without MVE
//! (`thumbv7em`, and `thumbv8m.main` cores without Helium, such as the
//! Cortex-M33, where `firmware/run.sh m33` tests them), and not where `r9`
//! is reserved: the fused blocks below name `r9`, which LLVM accepts even
//! under `+reserve-r9` and would then overwrite, so the crate's `build.rs`
//! sets `cfg(interaug_no_arm_asm)` for such flags. Everywhere else the
//! portable kernels of [`super::super::portable`] run. Each function here computes
//! **exactly the integer** of its portable twin (the golden digests on the
//! QEMU boards check it end to end, `firmware/run.sh m4 m7`), so a blob
//! gives the same bits on every target.
//!
//! # The audit (why the `unsafe` blocks are sound)
//!
//! The only `unsafe` is `core::arch::asm!`. Every block
//!
//! - reads memory only through pointers taken from slices whose lengths the
//!   safe wrapper has checked against the number of bytes the loop reads
//!   (the loop count is derived from those lengths, never the reverse), and
//!   writes only through a pointer to a `&mut` slice checked the same way;
//! - needs 4-byte aligned pointers for `LDRD`/`STRD` (an unaligned `LDRD`
//!   faults on Cortex-M); the wrapper checks the alignment and otherwise
//!   returns `false`, so the caller takes the portable path;
//! - runs its loop at least once, so the wrapper requires at least one
//!   whole unrolled iteration;
//! - declares every register it changes as an output, touches neither the
//!   stack nor memory other than stated (`nostack`, `readonly` where it only
//!   reads), and does not depend on or leave any other state (the flags
//!   it changes are not declared preserved).
//!
//! The fused blocks ([`pair3`], [`pair16`], [`adjacency_row4`], [`adj8`]) need more
//! registers than inline assembly may name: Rust reserves `r6` (base
//! pointer) and `r7` (frame pointer in Thumb code) and rejects them as
//! operands. These blocks therefore
//!
//! - take one operand, `r0`, a pointer to a `#[repr(C)]` arguments block on
//!   the caller's stack (pointers derived from the checked slices, counts,
//!   requantizer constants), and declare every other register they may
//!   name (`r1`–`r5`, `r8`–`r12`, `lr`) clobbered;
//! - `push {r0, r1, r6, r7}` before touching `r6`/`r7` and `pop` the same
//!   four at the end, on every path (one exit, after the last use), so both
//!   reserved registers hold their old values when the block ends; the 16
//!   bytes keep `sp` 8-byte aligned, lie below the `sp` Rust gave the block
//!   (no `nostack`: Rust allows the block to push), and are read only by
//!   the block itself (`[sp]`: the arguments pointer, `[sp, #4]`: an end
//!   pointer). An interrupt in between sees a valid `sp` and saves and
//!   restores whatever `r6`/`r7` hold, like any other register;
//! - read and write the arguments block (cursor fields are updated in
//!   place) and write only the memory their safe wrapper checked (the
//!   output slice, the widening scratch); they have no `readonly`, so Rust
//!   assumes any reachable memory may change.
//!
//! # Exactness
//!
//! `SMLAD` adds two signed 16 × 16 products to a 32-bit accumulator modulo
//! `2³²` (it sets the sticky Q flag on overflow and otherwise changes
//! nothing): the same integer as the portable `i32` `wrapping_add` chunk of
//! [`super::super::portable::dot_w8`]. Rows longer than [`super::super::portable::I8_CHUNK`] are left to the
//! portable path, so the `i32` partial sum covers the same products in
//! both.

#![allow(unsafe_code)]

use core::arch::asm;

use crate::kernels::portable::{FastRequant, WideRequant, I8_CHUNK};

/// One group of four inputs of [`dot3`]: one `LDRD` of weights, three of activations, six `SMLAD`s.
macro_rules! group_3x1 {
    () => {
        concat!(
            "ldrd {w0}, {w1}, [{wp}], #8\n",
            "ldrd {v0}, {v1}, [{p0}], #8\n",
            "smlad {a0}, {w0}, {v0}, {a0}\n",
            "smlad {a0}, {w1}, {v1}, {a0}\n",
            "ldrd {v0}, {v1}, [{p1}], #8\n",
            "smlad {a1}, {w0}, {v0}, {a1}\n",
            "smlad {a1}, {w1}, {v1}, {a1}\n",
            "ldrd {v0}, {v1}, [{p2}], #8\n",
            "smlad {a2}, {w0}, {v0}, {a2}\n",
            "smlad {a2}, {w1}, {v1}, {a2}\n",
        )
    };
}

/// One group of four inputs of [`dot2`].
macro_rules! group_2x1 {
    () => {
        concat!(
            "ldrd {w0}, {w1}, [{wp}], #8\n",
            "ldrd {v0}, {v1}, [{p0}], #8\n",
            "smlad {a0}, {w0}, {v0}, {a0}\n",
            "smlad {a0}, {w1}, {v1}, {a0}\n",
            "ldrd {v0}, {v1}, [{p1}], #8\n",
            "smlad {a1}, {w0}, {v0}, {a1}\n",
            "smlad {a1}, {w1}, {v1}, {a1}\n",
        )
    };
}

/// One group of four inputs of [`dot1`].
macro_rules! group_1x1 {
    () => {
        concat!(
            "ldrd {w0}, {w1}, [{wp}], #8\n",
            "ldrd {v0}, {v1}, [{p0}], #8\n",
            "smlad {a0}, {w0}, {v0}, {a0}\n",
            "smlad {a0}, {w1}, {v1}, {a0}\n",
        )
    };
}

/// One group of four inputs of [`pass2x2`]: two `LDRD`s of weights (rows 0 and 1, interleaved), two of activations (joint 1 at the immediate offset `S`, joint 0 post-incremented), eight `SMLAD`s.
macro_rules! group_2x2 {
    () => {
        concat!(
            "ldrd {w1a}, {w1b}, [{wp}, #8]\n",
            "ldrd {w0a}, {w0b}, [{wp}], #16\n",
            "ldrd {v0}, {v1}, [{xp}, #{s}]\n",
            "smlad {a01}, {w0a}, {v0}, {a01}\n",
            "smlad {a01}, {w0b}, {v1}, {a01}\n",
            "smlad {a11}, {w1a}, {v0}, {a11}\n",
            "smlad {a11}, {w1b}, {v1}, {a11}\n",
            "ldrd {v0}, {v1}, [{xp}], #8\n",
            "smlad {a00}, {w0a}, {v0}, {a00}\n",
            "smlad {a00}, {w0b}, {v1}, {a00}\n",
            "smlad {a10}, {w1a}, {v0}, {a10}\n",
            "smlad {a10}, {w1b}, {v1}, {a10}\n",
        )
    };
}

/// One pair of inputs of [`dot2_w16`]: one `LDR` of weights, two of
/// activations, two `SMLALD`s. The three loads are adjacent, so that on
/// the Cortex-M4 the second and third pipeline behind the first (one cycle
/// each instead of two: 6 cycles per 4 MACs, the interleaved order took 7).
macro_rules! pair_w16_2 {
    () => {
        concat!(
            "ldr {w}, [{wp}], #4\n",
            "ldr {v}, [{p0}], #4\n",
            "ldr {u}, [{p1}], #4\n",
            "smlald {l0}, {h0}, {w}, {v}\n",
            "smlald {l1}, {h1}, {w}, {u}\n",
        )
    };
}

/// One pair of inputs of [`dot1_w16`].
macro_rules! pair_w16_1 {
    () => {
        concat!(
            "ldr {w}, [{wp}], #4\n",
            "ldr {v}, [{p0}], #4\n",
            "smlald {l0}, {h0}, {w}, {v}\n",
        )
    };
}

/// Inputs per unrolled iteration of the dot-product loops (four `LDRD`
/// groups of four `i16`).
const UNROLL: usize = 16;

/// `true` if `p` is 4-byte aligned.
#[inline]
fn aligned<T>(p: *const T) -> bool {
    (p as usize).is_multiple_of(4)
}

/// `sums[r] = Σₖ w[k] · x[r][k]` (the `i32` chunk sum, `d ≤ 256`) for
/// `r < min(rows of x, sums.len())`, with `x` `[rows, d]` row-major and
/// `d = w.len()`: [`super::super::portable::dot_rows_w8_i32`] with three joints per pass (`LDRD` of the widened weights once per four
/// inputs, reused by three `LDRD`s of activations and six `SMLAD`s: 10
/// instructions per 12 MACs in the loop body).
///
/// Returns `false`, having written nothing, when the fast path does not
/// apply (`d` not in `16 ..= 256`, a row or the weights not 4-byte
/// aligned); the caller then runs the portable kernel.
pub(super) fn dot_rows_w8(w: &[i16], x: &[i16], sums: &mut [i32]) -> bool {
    let d = w.len();
    // Rows start 2·d bytes apart: 4-byte aligned rows need an even d.
    if !(UNROLL..=I8_CHUNK).contains(&d) || !d.is_multiple_of(2) || !aligned(w.as_ptr()) {
        return false;
    }
    if !aligned(x.as_ptr()) {
        return false;
    }
    let rows = (x.len() / d).min(sums.len());
    let (Some(x), Some(sums), Some(wb)) = (
        x.get(..rows * d),
        sums.get_mut(..rows),
        w.get(..d - d % UNROLL),
    ) else {
        return false;
    };
    let body = wb.len();
    let mut x3 = x.chunks_exact(3 * d);
    let mut s3 = sums.chunks_exact_mut(3);
    for (xs, ss) in (&mut x3).zip(&mut s3) {
        let Some((x0, rest)) = xs.split_at_checked(d) else {
            continue;
        };
        let Some((x1, x2)) = rest.split_at_checked(d) else {
            continue;
        };
        if let [s0, s1, s2] = ss {
            let [a0, a1, a2] = dot3(wb, x0, x1, x2);
            *s0 = finish(a0, w, x0, body);
            *s1 = finish(a1, w, x1, body);
            *s2 = finish(a2, w, x2, body);
        }
    }
    // One or two rows left.
    let (xr, sr) = (x3.remainder(), s3.into_remainder());
    match sr {
        [s0, s1] => {
            if let Some((x0, x1)) = xr.split_at_checked(d) {
                let [a0, a1] = dot2(wb, x0, x1);
                *s0 = finish(a0, w, x0, body);
                *s1 = finish(a1, w, x1, body);
            }
        }
        [s0] => {
            let a0 = dot1(wb, xr);
            *s0 = finish(a0, w, xr, body);
        }
        _ => {}
    }
    true
}

/// The tail `w[body..] · x[body..]` added to the loop's `i32` sum, in
/// `i32` like the portable chunk.
#[inline]
fn finish(acc: i32, w: &[i16], x: &[i16], body: usize) -> i32 {
    let mut acc = acc;
    let (wt, xt) = (
        w.get(body..).unwrap_or(&[]),
        x.get(body..w.len()).unwrap_or(&[]),
    );
    for (&a, &b) in wt.iter().zip(xt) {
        acc = acc.wrapping_add(i32::from(a) * i32::from(b));
    }
    acc
}

/// Three dot products of `w` (`UNROLL · n` inputs, `n ≥ 1`) with the
/// first `w.len()` inputs of `x0`, `x1`, `x2`.
#[inline]
fn dot3(w: &[i16], x0: &[i16], x1: &[i16], x2: &[i16]) -> [i32; 3] {
    let n = w.len();
    if n < UNROLL || !n.is_multiple_of(UNROLL) || x0.len() < n || x1.len() < n || x2.len() < n {
        return [0; 3];
    }
    let (mut a0, mut a1, mut a2) = (0i32, 0i32, 0i32);
    let wp = w.as_ptr();
    // SAFETY: `wp` reads `n` i16 of `w`, `p0..p2` `n` i16 of `x0..x2`
    // (lengths checked above); `n` is a positive multiple of UNROLL, so
    // the loop runs `n / UNROLL ≥ 1` times and ends exactly at `end`. All
    // four pointers are 4-byte aligned: `w` and `x0` checked by the caller,
    // `x1`, `x2` are whole rows of even length after `x0`.
    unsafe {
        let end = wp.add(n);
        asm!(
            "2:",
            group_3x1!(),
            group_3x1!(),
            group_3x1!(),
            group_3x1!(),
            "cmp {wp}, {end}",
            "bne 2b",
            wp = inout(reg) wp => _,
            p0 = inout(reg) x0.as_ptr() => _,
            p1 = inout(reg) x1.as_ptr() => _,
            p2 = inout(reg) x2.as_ptr() => _,
            end = in(reg) end,
            a0 = inout(reg) a0,
            a1 = inout(reg) a1,
            a2 = inout(reg) a2,
            w0 = out(reg) _,
            w1 = out(reg) _,
            v0 = out(reg) _,
            v1 = out(reg) _,
            options(nostack, readonly),
        );
    }
    [a0, a1, a2]
}

/// [`dot3`] for two rows.
#[inline]
fn dot2(w: &[i16], x0: &[i16], x1: &[i16]) -> [i32; 2] {
    let n = w.len();
    if n < UNROLL || !n.is_multiple_of(UNROLL) || x0.len() < n || x1.len() < n {
        return [0; 2];
    }
    let (mut a0, mut a1) = (0i32, 0i32);
    let wp = w.as_ptr();
    // SAFETY: as in `dot3`, with two activation rows.
    unsafe {
        let end = wp.add(n);
        asm!(
            "2:",
            group_2x1!(),
            group_2x1!(),
            group_2x1!(),
            group_2x1!(),
            "cmp {wp}, {end}",
            "bne 2b",
            wp = inout(reg) wp => _,
            p0 = inout(reg) x0.as_ptr() => _,
            p1 = inout(reg) x1.as_ptr() => _,
            end = in(reg) end,
            a0 = inout(reg) a0,
            a1 = inout(reg) a1,
            w0 = out(reg) _,
            w1 = out(reg) _,
            v0 = out(reg) _,
            v1 = out(reg) _,
            options(nostack, readonly),
        );
    }
    [a0, a1]
}

/// [`dot3`] for one row.
#[inline]
fn dot1(w: &[i16], x0: &[i16]) -> i32 {
    let n = w.len();
    if n < UNROLL || !n.is_multiple_of(UNROLL) || x0.len() < n {
        return 0;
    }
    let mut a0 = 0i32;
    let wp = w.as_ptr();
    // SAFETY: as in `dot3`, with one activation row.
    unsafe {
        let end = wp.add(n);
        asm!(
            "2:",
            group_1x1!(),
            group_1x1!(),
            group_1x1!(),
            group_1x1!(),
            "cmp {wp}, {end}",
            "bne 2b",
            wp = inout(reg) wp => _,
            p0 = inout(reg) x0.as_ptr() => _,
            end = in(reg) end,
            a0 = inout(reg) a0,
            w0 = out(reg) _,
            w1 = out(reg) _,
            v0 = out(reg) _,
            v1 = out(reg) _,
            options(nostack, readonly),
        );
    }
    a0
}

/// Two output rows against all joints: `sums0[r]`, `sums1[r]` are the
/// `i32` chunk sums of widened weight rows 0 and 1 with joint row `r` of
/// `x` (`[rows, d]`), for `r < min(rows, sums0.len(), sums1.len())`.
/// `w2` holds both rows interleaved by groups of four inputs (the layout of
/// [`unpack_i8_rows2`]: group `g` of row 0, then of row 1), `2 · d` words.
///
/// Two joints per pass (`J` odd: the last one alone): per four inputs two
/// `LDRD`s of weights, two of activations and eight `SMLAD`s, 12
/// instructions per 16 MACs; the loop's end is kept on the stack, since
/// the pass needs all twelve registers inline assembly may use. The second
/// joint is addressed at the immediate offset `2 · d` bytes, so `d` must be
/// 64, 128 or 256 (one copy of the loop each). Returns `false`, having
/// written nothing, if `d` is not one of those, `w2` is shorter than
/// `2 · d`, or `w2` or `x` is not 4-byte aligned.
pub(super) fn dot2_rows_w8(
    w2: &[i16],
    x: &[i16],
    d: usize,
    sums0: &mut [i32],
    sums1: &mut [i32],
) -> bool {
    if !matches!(d, 64 | 128 | 256) || w2.len() < 2 * d {
        return false;
    }
    if !aligned(w2.as_ptr()) || !aligned(x.as_ptr()) {
        return false;
    }
    let Some(w2) = w2.get(..2 * d) else {
        return false;
    };
    let rows = (x.len() / d).min(sums0.len()).min(sums1.len());
    let Some(x) = x.get(..rows * d) else {
        return false;
    };
    let mut s0 = sums0.iter_mut();
    let mut s1 = sums1.iter_mut();
    let mut pairs = x.chunks_exact(2 * d);
    for xs in &mut pairs {
        let sums = match d {
            64 => pass2x2::<128>(w2, xs),
            128 => pass2x2::<256>(w2, xs),
            _ => pass2x2::<512>(w2, xs),
        };
        let [a00, a01, a10, a11] = sums;
        for (s, v) in [
            (s0.next(), a00),
            (s0.next(), a01),
            (s1.next(), a10),
            (s1.next(), a11),
        ] {
            if let Some(s) = s {
                *s = v;
            }
        }
    }
    let last = pairs.remainder();
    if last.len() == d {
        let [a0, a1] = pass2x1(w2, last);
        if let (Some(s), Some(t)) = (s0.next(), s1.next()) {
            (*s, *t) = (a0, a1);
        }
    }
    true
}

/// One pass of [`dot2_rows_w8`] over two joints (`xs`: `2 · d` words,
/// `S = 2 · d` bytes): `[row 0 · joint 0, row 0 · joint 1, row 1 · joint
/// 0, row 1 · joint 1]`.
#[inline]
fn pass2x2<const S: usize>(w2: &[i16], xs: &[i16]) -> [i32; 4] {
    let d = S / 2;
    if w2.len() != 2 * d || xs.len() != 2 * d || d < UNROLL || !d.is_multiple_of(UNROLL) {
        return [0; 4];
    }
    let (mut a00, mut a01, mut a10, mut a11) = (0i32, 0i32, 0i32, 0i32);
    let wp = w2.as_ptr();
    // SAFETY: `wp` reads the `2 · d` i16 of `w2` (two interleaved rows,
    // 16 bytes per group of four inputs), `xp` the `d` i16 of joint 0 and,
    // at the immediate offset S = 2 · d bytes, the `d` of joint 1, all
    // within `xs` (lengths checked above); both 4-byte aligned (checked by
    // the caller; `d` is even). `d` is a positive multiple of UNROLL, so
    // the loop runs `d / UNROLL ≥ 1` times, ending when `wp` reaches `end`,
    // which is kept in the 8 bytes pushed at the start and popped at the
    // end (sp is restored; nothing else touches the stack).
    unsafe {
        let end = wp.add(2 * d);
        asm!(
            "str {w0a}, [sp, #-8]!",
            "2:",
            group_2x2!(),
            group_2x2!(),
            group_2x2!(),
            group_2x2!(),
            "ldr {w0a}, [sp]",
            "cmp {wp}, {w0a}",
            "bne 2b",
            "add sp, sp, #8",
            s = const S,
            wp = inout(reg) wp => _,
            xp = inout(reg) xs.as_ptr() => _,
            a00 = inout(reg) a00,
            a01 = inout(reg) a01,
            a10 = inout(reg) a10,
            a11 = inout(reg) a11,
            w0a = inout(reg) end => _,
            w0b = out(reg) _,
            w1a = out(reg) _,
            w1b = out(reg) _,
            v0 = out(reg) _,
            v1 = out(reg) _,
            options(readonly),
        );
    }
    [a00, a01, a10, a11]
}

/// The last joint of [`dot2_rows_w8`] (odd joint count): both rows
/// against `x0` (`d` words).
#[inline]
fn pass2x1(w2: &[i16], x0: &[i16]) -> [i32; 2] {
    let d = x0.len();
    if w2.len() != 2 * d || d < UNROLL || !d.is_multiple_of(UNROLL) {
        return [0; 2];
    }
    let (mut a0, mut a1) = (0i32, 0i32);
    let wp = w2.as_ptr();
    // SAFETY: `wp` reads the `2 · d` i16 of `w2`, `xp` the `d` i16 of
    // `x0` (lengths checked above, both 4-byte aligned, see
    // `dot2_rows_w8`); the loop runs `d / 4 ≥ 1` times and ends at `end`.
    unsafe {
        let end = wp.add(2 * d);
        asm!(
            "2:",
            "ldrd {w1a}, {w1b}, [{wp}, #8]",
            "ldrd {w0a}, {w0b}, [{wp}], #16",
            "ldrd {v0}, {v1}, [{xp}], #8",
            "smlad {a0}, {w0a}, {v0}, {a0}",
            "smlad {a0}, {w0b}, {v1}, {a0}",
            "smlad {a1}, {w1a}, {v0}, {a1}",
            "smlad {a1}, {w1b}, {v1}, {a1}",
            "cmp {wp}, {end}",
            "bne 2b",
            wp = inout(reg) wp => _,
            xp = inout(reg) x0.as_ptr() => _,
            end = in(reg) end,
            a0 = inout(reg) a0,
            a1 = inout(reg) a1,
            w0a = out(reg) _,
            w0b = out(reg) _,
            w1a = out(reg) _,
            w1b = out(reg) _,
            v0 = out(reg) _,
            v1 = out(reg) _,
            options(nostack, readonly),
        );
    }
    [a0, a1]
}

/// Widens two packed `i8` rows of `d` weights (`d` a positive multiple of
/// four, the blob layout) into `out` interleaved by groups of four: group
/// `g` of row 0 at words `8g .. 8g + 4`, of row 1 at `8g + 4 .. 8g + 8`,
/// each in natural order (the layout of [`dot2_rows_w8`]). Returns
/// `false`, having written nothing, if `d` is not a positive multiple of
/// four, a row is shorter than `d`, `out` shorter than `2 · d` or not
/// 4-byte aligned. The packed rows may be unaligned (see
/// [`unpack_i8_groups`]).
pub(super) fn unpack_i8_rows2(row0: &[u8], row1: &[u8], d: usize, out: &mut [i16]) -> bool {
    if d == 0 || !d.is_multiple_of(4) || row0.len() < d || row1.len() < d || out.len() < 2 * d {
        return false;
    }
    if !aligned(out.as_ptr()) {
        return false;
    }
    let (s0, s1) = (row0.as_ptr(), row1.as_ptr());
    // SAFETY: reads `d` bytes of each row (word loads, possibly unaligned:
    // Armv7-M performs them) and writes `2 · d` i16 of `out` (4-byte
    // aligned for STRD), all within the checked lengths; `d / 4 ≥ 1`
    // iterations, ending when `s0` reaches `end`.
    unsafe {
        let end = s0.add(d);
        asm!(
            "2:",
            "ldr {t}, [{s0}], #4",
            "sxtb16 {lo}, {t}",
            "sxtb16 {hi}, {t}, ror #8",
            "strd {lo}, {hi}, [{o}], #8",
            "ldr {t}, [{s1}], #4",
            "sxtb16 {lo}, {t}",
            "sxtb16 {hi}, {t}, ror #8",
            "strd {lo}, {hi}, [{o}], #8",
            "cmp {s0}, {end}",
            "bne 2b",
            s0 = inout(reg) s0 => _,
            s1 = inout(reg) s1 => _,
            o = inout(reg) out.as_mut_ptr() => _,
            end = in(reg) end,
            t = out(reg) _,
            lo = out(reg) _,
            hi = out(reg) _,
            options(nostack),
        );
    }
    true
}

/// Four channels of one output row of the adjacency product:
/// `Σⱼ a_row[j] · h[j · d + c]` for `c = c0 .. c0 + 4`, `j < a_row.len()`,
/// each in a 32-bit sum modulo `2³²` (`SMLABB`/`SMLABT`): the same
/// integers as the portable `i32` path of [`super::super::portable::matmul_adjacency`],
/// which calls this only for rows whose sums cannot overflow. `h` is
/// `[joints, d]`; per joint one `LDRSH` of `a`, one `LDRD` of the four
/// channels and four multiply-accumulates. Returns `None` (nothing done)
/// unless `a_row` is non-empty, `h` holds row `a_row.len() − 1` up to
/// channel `c0 + 3`, and `h[c0]` is 4-byte aligned with `d` even.
pub(super) fn adjacency_block4(a_row: &[i16], h: &[i16], d: usize, c0: usize) -> Option<[i32; 4]> {
    let n = a_row.len();
    if n == 0 || !d.is_multiple_of(2) || c0.checked_add(4)? > d {
        return None;
    }
    let last = (n - 1).checked_mul(d)?.checked_add(c0 + 4)?;
    let hb = h.get(c0..last)?;
    if !aligned(hb.as_ptr()) {
        return None;
    }
    let (mut a0, mut a1, mut a2, mut a3) = (0i32, 0i32, 0i32, 0i32);
    let ap = a_row.as_ptr();
    // SAFETY: `ap` reads the `n ≥ 1` i16 of `a_row` (one per iteration,
    // `n` iterations ending at `end`); `hp` reads four i16 at `hb + j · d`
    // for `j < n`, the last ending at `(n − 1) · d + 4 ≤ hb.len()` (checked
    // above), 4-byte aligned (checked, `d` even) as LDRD needs.
    unsafe {
        let end = ap.add(n);
        asm!(
            "2:",
            "ldrsh {a}, [{ap}], #2",
            "ldrd {h0}, {h1}, [{hp}]",
            "add {hp}, {hp}, {st}",
            "smlabb {a0}, {a}, {h0}, {a0}",
            "smlabt {a1}, {a}, {h0}, {a1}",
            "smlabb {a2}, {a}, {h1}, {a2}",
            "smlabt {a3}, {a}, {h1}, {a3}",
            "cmp {ap}, {end}",
            "bne 2b",
            ap = inout(reg) ap => _,
            hp = inout(reg) hb.as_ptr() => _,
            st = in(reg) 2 * d,
            end = in(reg) end,
            a = out(reg) _,
            h0 = out(reg) _,
            h1 = out(reg) _,
            a0 = inout(reg) a0,
            a1 = inout(reg) a1,
            a2 = inout(reg) a2,
            a3 = inout(reg) a3,
            options(nostack, readonly),
        );
    }
    Some([a0, a1, a2, a3])
}

/// Inputs per unrolled iteration of [`dot2_w16`] / [`dot1_w16`] (two
/// `SMLALD` pairs).
const UNROLL_W16: usize = 4;

/// `sums[r] = Σₖ w[k] · x[r][k]` for any `i16` weights, exact in `i64`:
/// [`super::super::portable::dot_rows_w16`] with two joints per pass and `SMLALD` (two
/// 16 × 16 products into a 64-bit accumulator, exact modulo `2⁶⁴` like the
/// portable `i64` sum).
///
/// The activation rows may start 2-byte aligned (`d` odd, e.g. the
/// G-GRU2 inputs, `d = d_c + 9`): they are read with `LDR`, which Armv7-M
/// performs unaligned (see [`unpack_i8_groups`]); `w` must be 4-byte
/// aligned. Returns `false`, having written nothing, when `d < 4` or `w`
/// is not aligned; the caller then runs the portable kernel.
pub(super) fn dot_rows_w16(w: &[i16], x: &[i16], sums: &mut [i64]) -> bool {
    let d = w.len();
    if d < UNROLL_W16 || !aligned(w.as_ptr()) {
        return false;
    }
    let rows = (x.len() / d).min(sums.len());
    let (Some(x), Some(sums), Some(wb)) = (
        x.get(..rows * d),
        sums.get_mut(..rows),
        w.get(..d - d % UNROLL_W16),
    ) else {
        return false;
    };
    let body = wb.len();
    let tail = |acc: i64, xr: &[i16]| -> i64 {
        let (wt, xt) = (w.get(body..).unwrap_or(&[]), xr.get(body..d).unwrap_or(&[]));
        wt.iter().zip(xt).fold(acc, |a, (&p, &q)| {
            a.wrapping_add(i64::from(i32::from(p) * i32::from(q)))
        })
    };
    let mut x2 = x.chunks_exact(2 * d);
    let mut s2 = sums.chunks_exact_mut(2);
    for (xs, ss) in (&mut x2).zip(&mut s2) {
        let Some((x0, x1)) = xs.split_at_checked(d) else {
            continue;
        };
        if let [s0, s1] = ss {
            let [a0, a1] = dot2_w16(wb, x0, x1);
            *s0 = tail(a0, x0);
            *s1 = tail(a1, x1);
        }
    }
    let (xr, sr) = (x2.remainder(), s2.into_remainder());
    if let [s0] = sr {
        *s0 = tail(dot1_w16(wb, xr), xr);
    }
    true
}

/// Two exact `i64` dot products of `w` (`UNROLL_W16 · n` inputs, `n ≥ 1`,
/// 4-byte aligned) with the first `w.len()` inputs of `x0`, `x1` (any
/// 2-byte alignment).
#[inline]
fn dot2_w16(w: &[i16], x0: &[i16], x1: &[i16]) -> [i64; 2] {
    let n = w.len();
    if n < UNROLL_W16 || n % UNROLL_W16 != 0 || x0.len() < n || x1.len() < n {
        return [0; 2];
    }
    let (mut l0, mut h0, mut l1, mut h1) = (0u32, 0u32, 0u32, 0u32);
    let wp = w.as_ptr();
    // SAFETY: `wp` reads `n` i16 of `w` (4-byte aligned), `p0`, `p1` `n`
    // i16 of `x0`, `x1` (word loads, possibly unaligned: Armv7-M performs
    // them, see `unpack_i8_groups`); `n` is a positive multiple of
    // UNROLL_W16, so the loop runs `n / UNROLL_W16 ≥ 1` times and ends
    // exactly at `end`.
    unsafe {
        let end = wp.add(n);
        asm!(
            "2:",
            pair_w16_2!(),
            pair_w16_2!(),
            "cmp {wp}, {end}",
            "bne 2b",
            wp = inout(reg) wp => _,
            p0 = inout(reg) x0.as_ptr() => _,
            p1 = inout(reg) x1.as_ptr() => _,
            end = in(reg) end,
            l0 = inout(reg) l0,
            h0 = inout(reg) h0,
            l1 = inout(reg) l1,
            h1 = inout(reg) h1,
            w = out(reg) _,
            v = out(reg) _,
            u = out(reg) _,
            options(nostack, readonly),
        );
    }
    [wide(l0, h0), wide(l1, h1)]
}

/// [`dot2_w16`] for one row.
#[inline]
fn dot1_w16(w: &[i16], x0: &[i16]) -> i64 {
    let n = w.len();
    if n < UNROLL_W16 || n % UNROLL_W16 != 0 || x0.len() < n {
        return 0;
    }
    let (mut l0, mut h0) = (0u32, 0u32);
    let wp = w.as_ptr();
    // SAFETY: as in `dot2_w16`, with one activation row.
    unsafe {
        let end = wp.add(n);
        asm!(
            "2:",
            pair_w16_1!(),
            pair_w16_1!(),
            "cmp {wp}, {end}",
            "bne 2b",
            wp = inout(reg) wp => _,
            p0 = inout(reg) x0.as_ptr() => _,
            end = in(reg) end,
            l0 = inout(reg) l0,
            h0 = inout(reg) h0,
            w = out(reg) _,
            v = out(reg) _,
            options(nostack, readonly),
        );
    }
    wide(l0, h0)
}

/// The `i64` of a `SMLALD` accumulator pair.
#[inline]
fn wide(lo: u32, hi: u32) -> i64 {
    ((u64::from(hi) << 32) | u64::from(lo)) as i64
}

/// [`super::super::portable::unpack_i8_row`] with `SXTB16`: each packed group (one word)
/// becomes the two natural-order `i16` pairs in three instructions and one
/// `STRD`. Widens the `4 · ⌊min(len) / 4⌋` weights of whole groups and
/// returns that count (0, having written nothing, if `out` is not 4-byte
/// aligned or there is no whole group); the caller widens the rest.
///
/// The packed row need not be aligned (weights sit at any offset of the
/// blob): the group's word is read with one `LDR`, which Armv7-M performs
/// unaligned (`CCR.UNALIGN_TRP` clear, its reset value). LLVM makes the
/// same assumption for every `thumbv7em` target, e.g. for each
/// `u32::from_le_bytes` the blob decoder compiles.
pub(super) fn unpack_i8_groups(packed: &[u8], out: &mut [i16]) -> usize {
    let groups = packed.len().min(out.len()) / 4;
    if groups == 0 || !aligned(out.as_ptr()) {
        return 0;
    }
    let src = packed.as_ptr();
    // SAFETY: reads `4 · groups` bytes of `packed` (word loads, possibly
    // unaligned, see above) and writes `4 · groups` i16 of `out` (4-byte
    // aligned for STRD), both within the checked lengths; `groups ≥ 1`, so
    // the loop runs `groups` times and stops at `end`.
    unsafe {
        let end = src.add(4 * groups);
        asm!(
            "2:",
            "ldr {t}, [{s}], #4",
            "sxtb16 {lo}, {t}",
            "sxtb16 {hi}, {t}, ror #8",
            "strd {lo}, {hi}, [{d}], #8",
            "cmp {s}, {end}",
            "bne 2b",
            s = inout(reg) src => _,
            d = inout(reg) out.as_mut_ptr() => _,
            end = in(reg) end,
            t = out(reg) _,
            lo = out(reg) _,
            hi = out(reg) _,
            options(nostack),
        );
    }
    4 * groups
}

/// [`super::super::portable::decode_i16_row`] on Cortex-M4/M7: two weights per `LDR` /
/// `STR` word (either possibly unaligned, which Armv7-M performs for
/// normal memory, see [`unpack_i8_groups`]), an odd last one by
/// `LDRH`/`STRH`. Returns the weights written, `min(bytes.len() / 2,
/// out.len())`. (The portable loop is a byte copy, which LLVM turns into
/// a call of `memcpy`: about 900 instructions for the 32 bytes of one
/// chunk of the G-GRU head's last layer.)
pub(super) fn decode_i16_row(bytes: &[u8], out: &mut [i16]) -> usize {
    let n = (bytes.len() / 2).min(out.len());
    let words = n / 2;
    let src = bytes.as_ptr();
    let dst = out.as_mut_ptr();
    if words > 0 {
        // SAFETY: reads `4 · words ≤ 2n` bytes of `bytes` and writes
        // `2 · words ≤ n` i16 of `out` (word accesses, possibly
        // unaligned), within the checked lengths; `words ≥ 1`, so the loop
        // runs `words` times and stops at `end`.
        unsafe {
            let end = src.add(4 * words);
            asm!(
                "2:",
                "ldr {t}, [{s}], #4",
                "str {t}, [{d}], #4",
                "cmp {s}, {end}",
                "bne 2b",
                s = inout(reg) src => _,
                d = inout(reg) dst => _,
                end = in(reg) end,
                t = out(reg) _,
                options(nostack),
            );
        }
    }
    if n % 2 == 1 {
        if let (Some(&[a, b]), Some(o)) = (bytes.get(2 * n - 2..2 * n), out.get_mut(n - 1)) {
            *o = i16::from_le_bytes([a, b]);
        }
    }
    n
}

/// One group of four inputs of [`pair3`]: one `LDM` of the two widened
/// rows' four words (`r8`, `r9`: row 0; `r10`, `r11`: row 1), one `LDRD`
/// per joint (joint 0 at `−S`, joint 2 at `+S` bytes from joint 1, which
/// is post-incremented), twelve `SMLAD`s: 16 instructions per 24 MACs.
macro_rules! group_2x3 {
    () => {
        concat!(
            "ldm r6!, {{r8, r9, r10, r11}}\n",
            "ldrd r12, lr, [r7, #-{s}]\n",
            "smlad r0, r8, r12, r0\n",
            "smlad r0, r9, lr, r0\n",
            "smlad r3, r10, r12, r3\n",
            "smlad r3, r11, lr, r3\n",
            "ldrd r12, lr, [r7, #{s}]\n",
            "smlad r2, r8, r12, r2\n",
            "smlad r2, r9, lr, r2\n",
            "smlad r5, r10, r12, r5\n",
            "smlad r5, r11, lr, r5\n",
            "ldrd r12, lr, [r7], #8\n",
            "smlad r1, r8, r12, r1\n",
            "smlad r1, r9, lr, r1\n",
            "smlad r4, r10, r12, r4\n",
            "smlad r4, r11, lr, r4\n",
        )
    };
}

/// One group of four inputs of the single joints of [`pair3`]: one `LDM`
/// of the two rows' words, one `LDRD` of the joint's (post-incremented),
/// four `SMLAD`s: 6 instructions per 8 MACs.
macro_rules! group_2x1 {
    () => {
        concat!(
            "ldm r6!, {{r8, r9, r10, r11}}\n",
            "ldrd r1, r2, [r7], #8\n",
            "smlad r0, r8, r1, r0\n",
            "smlad r0, r9, r2, r0\n",
            "smlad r3, r10, r1, r3\n",
            "smlad r3, r11, r2, r3\n",
        )
    };
}

/// Four groups of [`group_2x1`] (16 inputs).
macro_rules! groups4_2x1 {
    () => {
        concat!(group_2x1!(), group_2x1!(), group_2x1!(), group_2x1!())
    };
}

/// Four groups of [`group_2x3`] (16 inputs).
macro_rules! groups4_2x3 {
    () => {
        concat!(group_2x3!(), group_2x3!(), group_2x3!(), group_2x3!())
    };
}

/// The arguments block of [`pair3`], read and updated by the assembly at
/// the byte offsets noted (`#[repr(C)]`, all fields 4 bytes).
#[repr(C)]
struct PairArgs {
    /// 0: packed row 0 (`d` bytes); row 1 follows at `+d`.
    w: *const u8,
    /// 4: `d`, the inputs per row (bytes of a packed row).
    d: u32,
    /// 8: the widened rows (`2 · d` i16, 4-byte aligned).
    sc: *mut i16,
    /// 12: joint 1 of the next triple of `x` (4-byte aligned).
    xp: *const i16,
    /// 16: the output of row 0 of the next triple's first joint (4-byte
    /// aligned; row 1 is the next `i16`).
    out: *mut i16,
    /// 20: bytes from one joint's outputs to the next's (even, so every
    /// joint's pair is 4-byte aligned).
    stride: u32,
    /// 24: biases of rows 0, 1.
    bias: [i32; 2],
    /// 32: multipliers.
    m: [i32; 2],
    /// 40: `2^(hs − 1)`.
    k: [i32; 2],
    /// 48: `hs`.
    hs: [u32; 2],
    /// 56: triples left (at least 1 on entry).
    count: u32,
    /// 60: single joints left after the triples (0, 1 or 2).
    singles: u32,
    /// 64: pairs of rows left after the current one.
    more: u32,
    /// 68: the next pair's requantizers (`more` of them, read in order:
    /// six words each, `bias`, `m`, `hs` of rows 0 and 1, the
    /// `#[repr(C)]` layout of `[FastRequant; 2]`).
    next: *const [FastRequant; 2],
    /// 72: the output of row 0 of the current pair's first joint.
    out_pair: *mut i16,
    /// 76: joint 1 of `x`, where each pair starts (`xp`'s first value).
    x1: *const i16,
    /// 80: `count` and `singles` at the start of each pair.
    per_pair: [u32; 2],
}

/// Pairs of rows one [`pair3`] block runs at most (the G-GRU step's
/// chunks of [`crate::format::LINEAR_CHUNK`] outputs are eight pairs).
pub(super) const PAIRS_MAX: usize = 8;

/// The body of [`pair3`] for one saturation instruction (`ssat …, #16` or,
/// with relu, `usat …, #15`, which is `max(0, ·)` and the clamp at 32767
/// in one).
macro_rules! pair3_asm {
    ($args:expr, $s:expr, $sat:literal, $bits:literal) => {
        asm!(
            // Widen both packed rows into the scratch, interleaved by
            // groups of four (row 0's two words, then row 1's): LDR
            // (possibly unaligned), SXTB16 pairs, one STM; two groups per
            // iteration (d is a multiple of 64).
            "0:",
            "ldr r1, [r0, #0]",
            "ldr r2, [r0, #4]",
            "ldr r3, [r0, #8]",
            "add r4, r1, r2",
            "1:",
            "ldr r8, [r1, r2]",
            "ldr r9, [r1], #4",
            "sxtb16 r10, r9",
            "sxtb16 r11, r9, ror #8",
            "sxtb16 r12, r8",
            "sxtb16 lr, r8, ror #8",
            "stm r3!, {{r10, r11, r12, lr}}",
            "ldr r8, [r1, r2]",
            "ldr r9, [r1], #4",
            "sxtb16 r10, r9",
            "sxtb16 r11, r9, ror #8",
            "sxtb16 r12, r8",
            "sxtb16 lr, r8, ror #8",
            "stm r3!, {{r10, r11, r12, lr}}",
            "cmp r1, r4",
            "bne 1b",
            // [sp] = args, [sp, #4] = end of the scratch; r6, r7 saved.
            "mov r1, r3",
            "push {{r0, r1, r6, r7}}",
            // One triple of joints per pass.
            "3:",
            "ldr r12, [sp]",
            "ldr r6, [r12, #8]",
            "ldr r7, [r12, #12]",
            // The sums start at the biases (no partial sum can overflow:
            // every one is bounded like the whole, see `pair_requant_w8`).
            "ldrd r8, r9, [r12, #24]",
            "mov r0, r8",
            "mov r1, r8",
            "mov r2, r8",
            "mov r3, r9",
            "mov r4, r9",
            "mov r5, r9",
            "2:",
            groups4_2x3!(),
            groups4_2x3!(),
            groups4_2x3!(),
            groups4_2x3!(),
            "ldr r12, [sp, #4]",
            "cmp r6, r12",
            "bne 2b",
            // r7 is now joint 2's start: the next triple's joint 1 is 2·S on.
            "add r7, r7, #{s2}",
            "ldr r12, [sp]",
            "str r7, [r12, #12]",
            // Requantize the biased sums: SMMLA (high word of v · m, plus
            // 2^(hs − 1)), ASR hs, saturation.
            "ldrd r8, r9, [r12, #32]",
            "ldrd r10, r11, [r12, #40]",
            "smmla r0, r0, r8, r10",
            "smmla r1, r1, r8, r10",
            "smmla r2, r2, r8, r10",
            "smmla r3, r3, r9, r11",
            "smmla r4, r4, r9, r11",
            "smmla r5, r5, r9, r11",
            "ldrd r8, r9, [r12, #48]",
            "asr r0, r0, r8",
            "asr r1, r1, r8",
            "asr r2, r2, r8",
            "asr r3, r3, r9",
            "asr r4, r4, r9",
            "asr r5, r5, r9",
            concat!($sat, " r0, #", $bits, ", r0"),
            concat!($sat, " r1, #", $bits, ", r1"),
            concat!($sat, " r2, #", $bits, ", r2"),
            concat!($sat, " r3, #", $bits, ", r3"),
            concat!($sat, " r4, #", $bits, ", r4"),
            concat!($sat, " r5, #", $bits, ", r5"),
            // Row 0 in the low half, row 1 in the high half: one word per joint.
            "pkhbt r0, r0, r3, lsl #16",
            "pkhbt r1, r1, r4, lsl #16",
            "pkhbt r2, r2, r5, lsl #16",
            "ldrd r8, r9, [r12, #16]",
            "str r0, [r8]",
            "str r1, [r8, r9]",
            "add r8, r8, r9, lsl #1",
            "str r2, [r8]",
            "add r8, r8, r9",
            "str r8, [r12, #16]",
            "ldr r10, [r12, #56]",
            "subs r10, r10, #1",
            "str r10, [r12, #56]",
            "bne 3b",
            // The one or two joints left, one per pass (r12 = args).
            "ldr r10, [r12, #60]",
            "cmp r10, #0",
            "beq 5f",
            "ldr r7, [r12, #12]",
            "sub r7, r7, #{s}",
            "4:",
            "ldr r6, [r12, #8]",
            "ldr r0, [r12, #24]",
            "ldr r3, [r12, #28]",
            "6:",
            groups4_2x1!(),
            groups4_2x1!(),
            groups4_2x1!(),
            groups4_2x1!(),
            "ldr r1, [sp, #4]",
            "cmp r6, r1",
            "bne 6b",
            // r7 is now the next joint's start.
            "ldr r12, [sp]",
            "ldrd r8, r9, [r12, #32]",
            "ldrd r10, r11, [r12, #40]",
            "smmla r0, r0, r8, r10",
            "smmla r3, r3, r9, r11",
            "ldrd r8, r9, [r12, #48]",
            "asr r0, r0, r8",
            "asr r3, r3, r9",
            concat!($sat, " r0, #", $bits, ", r0"),
            concat!($sat, " r3, #", $bits, ", r3"),
            "pkhbt r0, r0, r3, lsl #16",
            "ldrd r8, r9, [r12, #16]",
            "str r0, [r8]",
            "add r8, r8, r9",
            "str r8, [r12, #16]",
            "ldr r10, [r12, #60]",
            "subs r10, r10, #1",
            "str r10, [r12, #60]",
            "bne 4b",
            // The next pair of rows, if any: its requantizers (one LDM of
            // bias, m, hs of both rows; 2^(hs − 1) computed), its packed
            // rows 2·d bytes on, its outputs two columns on, the joint
            // cursors and counts reset; then back to the widening with r6,
            // r7 restored and r0 = args.
            "5:",
            "ldr r12, [sp]",
            "ldr r10, [r12, #64]",
            "cmp r10, #0",
            "beq 7f",
            "sub r10, r10, #1",
            "str r10, [r12, #64]",
            "ldr r11, [r12, #68]",
            "ldm r11!, {{r0, r1, r2, r3, r4, r5}}",
            "str r11, [r12, #68]",
            "strd r0, r3, [r12, #24]",
            "strd r1, r4, [r12, #32]",
            "strd r2, r5, [r12, #48]",
            "mov r8, #1",
            "sub r0, r2, #1",
            "lsl r0, r8, r0",
            "sub r1, r5, #1",
            "lsl r1, r8, r1",
            "strd r0, r1, [r12, #40]",
            "ldrd r0, r1, [r12, #0]",
            "add r0, r0, r1, lsl #1",
            "str r0, [r12, #0]",
            "ldr r0, [r12, #72]",
            "add r0, r0, #4",
            "str r0, [r12, #72]",
            "str r0, [r12, #16]",
            "ldr r0, [r12, #76]",
            "str r0, [r12, #12]",
            "ldrd r0, r1, [r12, #80]",
            "strd r0, r1, [r12, #56]",
            "pop {{r0, r1, r6, r7}}",
            "b 0b",
            "7:",
            "pop {{r0, r1, r6, r7}}",
            s = const $s,
            s2 = const 2 * $s,
            inout("r0") $args => _,
            out("r1") _,
            out("r2") _,
            out("r3") _,
            out("r4") _,
            out("r5") _,
            out("r8") _,
            out("r9") _,
            out("r10") _,
            out("r11") _,
            out("r12") _,
            out("lr") _,
        )
    };
}

/// The pairs of rows of [`pairs_requant_w8`], in one assembly block: for
/// each pair, widens the two rows into `args.sc`, then for each of the
/// `args.count` triples forms the six sums (two rows × three joints,
/// [`group_2x3`], starting at the biases), requantizes and stores them,
/// then the same for the `args.singles` joints left one at a time
/// ([`group_2x1`]); then, while `args.more > 0`, reads the next pair's
/// requantizers into offsets 24..56, advances `w` by `2 · d` bytes and the outputs
/// by two columns (`out_pair + 4` bytes), resets `xp`, `count` and
/// `singles` from `x1` and `per_pair`, and starts over. `S = 2 · d` bytes
/// (one row of `x`).
///
/// # Safety
///
/// `args` must describe valid memory as its field docs state: `w` readable
/// for `2 · d · (1 + more)` bytes, `sc` writable for `2 · d` i16 and
/// 4-byte aligned, `x` (from `x1 − S`, equal to `xp − S` on entry)
/// readable for `3 · count + singles` rows of `d` i16 and 4-byte aligned,
/// `out` (equal to `out_pair` on entry) writable at `out + 4p + k ·
/// stride` bytes for 4 bytes for every pair `p ≤ more` and `k < 3 ·
/// count + singles` and 4-byte aligned with `stride` even, `next`
/// readable for `more` pairs of requantizers (valid: `hs` in `1 ..= 30`),
/// `count ≥ 1` (also in `per_pair`), `d
/// = S / 2` a multiple of 64, and no other live reference to the memory
/// written. (The sums plus biases must fit `i32` for the result to be the
/// fused kernel's; that is not a memory-safety condition.)
#[inline]
unsafe fn pair3<const S: usize>(args: &mut PairArgs, relu: bool) {
    let p: *mut PairArgs = args;
    // SAFETY: the caller's contract; the block uses r6 and r7, which Rust
    // reserves (base and frame pointer) and inline assembly may not name
    // as operands: they are pushed to the stack before their first use and
    // popped after their last, with r0 and the scratch end (16 bytes, so
    // sp stays 8-byte aligned), and nothing between reads or writes
    // through them anything but our own values. Interrupts see a valid sp
    // throughout (the pushes are below it). Everything else the block
    // changes is declared (all other allocatable registers, the flags,
    // including the sticky Q flag that a saturating SSAT/USAT sets), and it
    // writes memory only through `args` (its cursor and count fields and
    // the requantizers at 24..56), `sc` and `out` as stated.
    unsafe {
        if relu {
            pair3_asm!(p, S, "usat", "15");
        } else {
            pair3_asm!(p, S, "ssat", "16");
        }
    }
}

/// [`super::super::portable::pair_requant_w8`] on Cortex-M4/M7: [`pairs_requant_w8`] of
/// one pair.
#[allow(clippy::too_many_arguments)]
pub(super) fn pair_requant_w8(
    rows2: &[u8],
    d: usize,
    x: &[i16],
    n: usize,
    q: [FastRequant; 2],
    relu: bool,
    out: &mut [i16],
    at: usize,
    stride: usize,
    scratch: &mut [i16],
) -> Option<bool> {
    pairs_requant_w8(rows2, d, x, n, &[q], relu, out, at, stride, scratch).map(|p| p == 1)
}

/// [`super::super::portable::pairs_requant_w8`] on Cortex-M4/M7, all pairs (at most
/// [`PAIRS_MAX`]) in one [`pair3`] block: per pair the widening, the
/// triples of joints (0.67 instructions per MAC in the loop), the one or
/// two joints left one at a time (0.75 per MAC), requantization and
/// stores. Returns the pairs done (all of `q`, or the first
/// [`PAIRS_MAX`]), or `None` if the assembly's preconditions do not hold
/// (`d` not 64, 128 or 256, fewer than three joints, `scratch`, `x` or
/// `out[at]` not 4-byte aligned, `stride` odd, a requantizer's `hs`
/// outside `1 ..= 30`, `q` empty, a slice too short); the caller
/// then runs the portable code. The caller has checked the bias bound
/// (`|b| + d · 2²² < 2³¹`, so no partial sum starting at the bias can
/// overflow and `SMLAD`'s wrapping sum is the exact one: what makes the
/// result exact, not a memory-safety condition); the shapes are checked
/// again here.
#[allow(clippy::too_many_arguments)]
pub(super) fn pairs_requant_w8(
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
    if !matches!(d, 64 | 128 | 256) || n < 3 || !stride.is_multiple_of(2) {
        return None;
    }
    let q = q.get(..q.len().min(PAIRS_MAX))?;
    let pairs = q.len();
    if pairs == 0 || q.iter().any(|p| !p[0].valid() || !p[1].valid()) {
        return None;
    }
    let first = q[0];
    let rows = rows.get(..2 * pairs * d)?;
    let x = x.get(..n * d)?;
    let w2 = scratch.get_mut(..2 * d)?;
    // The last pair's last joint: outputs at + 2·(pairs − 1) + (n − 1)·stride
    // and the one after it.
    let out = out.get_mut(at..at + 2 * (pairs - 1) + (n - 1) * stride + 2)?;
    if !aligned(w2.as_ptr()) || !aligned(x.as_ptr()) || !aligned(out.as_ptr()) {
        return None;
    }
    let triples = n / 3;
    let singles = (n - 3 * triples) as u32;
    let mut args = PairArgs {
        w: rows.as_ptr(),
        d: d as u32,
        sc: w2.as_mut_ptr(),
        // Joint 1 (d i16 in): in bounds, n ≥ 3.
        xp: x.as_ptr().wrapping_add(d),
        out: out.as_mut_ptr(),
        stride: (2 * stride) as u32,
        bias: [first[0].bias, first[1].bias],
        m: [first[0].m, first[1].m],
        k: [1 << (first[0].hs - 1), 1 << (first[1].hs - 1)],
        hs: [first[0].hs, first[1].hs],
        count: triples as u32,
        singles,
        more: (pairs - 1) as u32,
        next: q.as_ptr().wrapping_add(1),
        out_pair: out.as_mut_ptr(),
        x1: x.as_ptr().wrapping_add(d),
        per_pair: [triples as u32, singles],
    };
    // SAFETY: `rows` holds the 2·d bytes of each of the `pairs` pairs
    // (pair p at 2·d·p, `w` advanced by 2·d per pair), `w2` 2·d aligned
    // i16, `x` n·d aligned i16 (rows of even d stay aligned), all n =
    // 3·triples + singles rows read for every pair, `out` spans the last
    // pair's last joint (at + 2·(pairs − 1) + (n−1)·stride + 2, checked
    // above) and each pair's outputs start 2 i16 after the previous one's,
    // so every pair's words stay aligned (out checked aligned, stride
    // even); the block reads the `more = pairs − 1` entries of `q` after
    // the first (`[FastRequant; 2]` is six words, `#[repr(C)]`), all with
    // `hs` in 1 ..= 30 (checked); d is 64, 128 or 256; `triples ≥ 1`.
    // `w2` and `out` are `&mut`, `rows`, `x` and `q` are not written.
    unsafe {
        match d {
            64 => pair3::<128>(&mut args, relu),
            128 => pair3::<256>(&mut args, relu),
            _ => pair3::<512>(&mut args, relu),
        }
    }
    Some(pairs)
}

/// The arguments block of [`pair16`], read and updated by the assembly at
/// the byte offsets noted (`#[repr(C)]`, all fields 4 bytes).
#[repr(C)]
struct Pair16Args {
    /// 0: row 0 of the current pair's weights (`d` little-endian i16, any
    /// 2-byte alignment); row 1 follows at `+2d` bytes, the next pair's
    /// rows at `+4d`.
    w: *const u8,
    /// 4: joint 0 of `x` (any 2-byte alignment); joint `r` at `+2dr` bytes.
    x: *const i16,
    /// 8: the output of row 0 of the next pair of joints (4-byte aligned;
    /// row 1 is the next `i16`).
    out: *mut i16,
    /// 12: bytes from one joint's outputs to the next's (even).
    stride: u32,
    /// 16..56: the current pair's requantizers ([`Pair16Q`]).
    q: Pair16Q,
    /// 56: four-joint passes left (`n / 4`, may be 0).
    count: u32,
    /// 60: 1 if an odd last joint follows, else 0.
    single: u32,
    /// 64: pairs of rows left after the current one.
    more: u32,
    /// 68: the next pair's requantizers (`more` of them, read in order:
    /// six words each, `bias`, `m`, `hs` of rows 0 and 1, the
    /// `#[repr(C)]` layout of `[WideRequant; 2]`).
    next: *const [WideRequant; 2],
    /// 72: the output of row 0, joint 0, of the current pair of rows.
    out_pair: *mut i16,
    /// 76: two-joint passes left in the current run of them.
    passes2: u32,
    /// 80: `count` and `single` at the start of each pair of rows.
    per_pair: [u32; 2],
    /// 88: two-joint passes after the four-joint ones (`(n mod 4) / 2`).
    pairs2: u32,
    /// 92: 1 while redoing a four-joint pass in two-joint passes (then
    /// back to the four-joint loop), else 0.
    redo: u32,
}

/// The requantizers of one pair of `i16` rows as [`pair16`] reads them
/// ([`Pair16Args`]' offset 16): the biases, then per row the multiplier,
/// `2^(hs − 1)`, `hs`, `32 − hs` (`#[repr(C)]`, 40 bytes).
#[repr(C)]
#[derive(Clone, Copy)]
struct Pair16Q {
    bias: [i32; 2],
    q0: [u32; 4],
    q1: [u32; 4],
}

impl Pair16Q {
    fn new(q: [WideRequant; 2]) -> Self {
        let word = |r: WideRequant| [r.m as u32, 1 << (r.hs - 1), r.hs, 32 - r.hs];
        Self {
            bias: [q[0].bias, q[1].bias],
            q0: word(q[0]),
            q1: word(q[1]),
        }
    }
}

/// The 64-bit requantization of one row's two sums (`$a:$b`, `$c:$d`) of
/// [`pair16_asm`], `$q` the row's offset in the arguments block (`lr`):
/// `UMULL` of the low word, `SMULL` of the high word (`⌊v · m / 2³²⌋` in
/// 64 bits), the rounding constant, the 64-bit right shift by `hs` (its
/// low word, exact by [`super::super::portable::WideRequant::fits`]) and the saturation.
macro_rules! requant16_wide2 {
    ($a:literal, $b:literal, $c:literal, $d:literal, $q:literal, $sat:literal, $bits:literal) => {
        concat!(
            "ldr r12, [lr, #",
            $q,
            "]\n",
            "umull r10, r11, ",
            $a,
            ", r12\n",
            "smull ",
            $a,
            ", ",
            $b,
            ", ",
            $b,
            ", r12\n",
            "adds ",
            $a,
            ", ",
            $a,
            ", r11\n",
            "adc ",
            $b,
            ", ",
            $b,
            ", #0\n",
            "umull r10, r11, ",
            $c,
            ", r12\n",
            "smull ",
            $c,
            ", ",
            $d,
            ", ",
            $d,
            ", r12\n",
            "adds ",
            $c,
            ", ",
            $c,
            ", r11\n",
            "adc ",
            $d,
            ", ",
            $d,
            ", #0\n",
            "ldr r12, [lr, #",
            $q,
            " + 4]\n",
            "adds ",
            $a,
            ", ",
            $a,
            ", r12\n",
            "adc ",
            $b,
            ", ",
            $b,
            ", #0\n",
            "adds ",
            $c,
            ", ",
            $c,
            ", r12\n",
            "adc ",
            $d,
            ", ",
            $d,
            ", #0\n",
            "ldrd r10, r11, [lr, #",
            $q,
            " + 8]\n",
            "lsr ",
            $a,
            ", ",
            $a,
            ", r10\n",
            "lsl ",
            $b,
            ", ",
            $b,
            ", r11\n",
            "orr ",
            $a,
            ", ",
            $a,
            ", ",
            $b,
            "\n",
            "lsr ",
            $c,
            ", ",
            $c,
            ", r10\n",
            "lsl ",
            $d,
            ", ",
            $d,
            ", r11\n",
            "orr ",
            $c,
            ", ",
            $c,
            ", ",
            $d,
            "\n",
            $sat,
            " ",
            $a,
            ", #",
            $bits,
            ", ",
            $a,
            "\n",
            $sat,
            " ",
            $c,
            ", #",
            $bits,
            ", ",
            $c,
            "\n",
        )
    };
}

/// The worst case of [`pair16`], for counting it: built with `--cfg
/// interaug_force_redo` (e.g. `RUSTFLAGS="--cfg interaug_force_redo"`, or
/// the firmware's `rustflags`), every four-joint pass sets the Q bit of the
/// flags it has just read (`ORR` after the `MRS`), so every pass takes the
/// redo path as if one of its sums had left `i32`. The redo is exact (the
/// 64-bit form computes every output from scratch), so the outputs are the
/// same bits, only slower: `BENCHMARKS.md` counts it. Without the cfg the
/// line is empty.
#[cfg(interaug_force_redo)]
macro_rules! force_redo {
    () => {
        "orr r10, r10, #0x8000000"
    };
}
#[cfg(not(interaug_force_redo))]
macro_rules! force_redo {
    () => {
        ""
    };
}

/// The body of [`pair16`] for one saturation instruction (see
/// [`pair3_asm`]). Per pair of rows:
///
/// - **four joints per pass in `i32`** (`count` passes): the eight sums
///   start at the biases; per two inputs two `LDR`s of weights (row 1 at
///   `+S`), four of activations (joints 1 to 3 at `+S`, `+2S`, `+3S`,
///   possibly unaligned, which Armv7-M performs) and eight `SMLAD`s (an odd
///   last input: `LDRH`, `SMLABB`), all unrolled (`.rept`). `SMLAD` and
///   `SMLABB` set the sticky Q flag when a result leaves `i32` (the exact
///   sum of the accumulator and the products is compared with its low 32
///   bits); Q is cleared before the pass (`MSR APSR_nzcvq`) and read after
///   it (`MRS`). With Q clear every partial sum was exact, so the sums are
///   the exact ones and each is requantized by `SMMLA` (`⌊v · m / 2³²⌋ +
///   2^(hs − 1)`, exact for an `i32` `v` and `0 ≤ m < 2³¹`), `ASR hs` and
///   the saturation: the integer of the 64-bit form. With Q set the pass
///   is redone by two passes of the 64-bit form below.
/// - **two joints per pass in `i64`** (the `pairs2` joints pairs left
///   after the four-joint passes, and the redone ones): the four sums start
///   at the sign-extended biases, two weight and two activation `LDR`s and
///   four `SMLALD`s per two inputs; then, if all four sums fit `i32`, the
///   `SMMLA` form, else [`requant16_wide2`].
/// - an odd last joint alone in `i64`, then the next pair of rows, as in
///   [`pair3_asm`].
macro_rules! pair16_asm {
    ($args:expr, $d:expr, $four:expr, $sat:literal, $bits:literal) => {
        asm!(
            "push {{r0, r1, r6, r7}}",
            "20:",
            "ldr lr, [sp]",
            "ldr r6, [lr, #0]",
            "ldr r7, [lr, #4]",
            "ldr r10, [lr, #56]",
            "cmp r10, #0",
            "beq 23f",
            // Four joints per pass, i32 sums (lr = args throughout).
            "21:",
            "mov r10, #0",
            "msr APSR_nzcvq, r10",
            "ldrd r10, r11, [lr, #16]",
            "mov r0, r10",
            "mov r1, r10",
            "mov r2, r10",
            "mov r3, r10",
            "mov r4, r11",
            "mov r5, r11",
            "mov r8, r11",
            "mov r9, r11",
            ".rept {pairs4}",
            "ldr r11, [r6, #{s}]",
            "ldr r10, [r6], #4",
            "ldr r12, [r7, #{s}]",
            "smlad r1, r10, r12, r1",
            "smlad r5, r11, r12, r5",
            "ldr r12, [r7, #{s2}]",
            "smlad r2, r10, r12, r2",
            "smlad r8, r11, r12, r8",
            "ldr r12, [r7, #{s3}]",
            "smlad r3, r10, r12, r3",
            "smlad r9, r11, r12, r9",
            "ldr r12, [r7], #4",
            "smlad r0, r10, r12, r0",
            "smlad r4, r11, r12, r4",
            ".endr",
            ".rept {odd4}",
            "ldrh r11, [r6, #{s}]",
            "ldrh r10, [r6], #2",
            "ldrh r12, [r7, #{s}]",
            "smlabb r1, r10, r12, r1",
            "smlabb r5, r11, r12, r5",
            "ldrh r12, [r7, #{s2}]",
            "smlabb r2, r10, r12, r2",
            "smlabb r8, r11, r12, r8",
            "ldrh r12, [r7, #{s3}]",
            "smlabb r3, r10, r12, r3",
            "smlabb r9, r11, r12, r9",
            "ldrh r12, [r7], #2",
            "smlabb r0, r10, r12, r0",
            "smlabb r4, r11, r12, r4",
            ".endr",
            // Back to row 0's start; r7 is at joint 1's start.
            "sub r6, r6, #{s}",
            "mrs r10, APSR",
            force_redo!(),
            "tst r10, #0x8000000",
            "bne 24f",
            "ldrd r10, r11, [lr, #24]",
            "smmla r0, r0, r10, r11",
            "smmla r1, r1, r10, r11",
            "smmla r2, r2, r10, r11",
            "smmla r3, r3, r10, r11",
            "ldrd r10, r11, [lr, #40]",
            "smmla r4, r4, r10, r11",
            "smmla r5, r5, r10, r11",
            "smmla r8, r8, r10, r11",
            "smmla r9, r9, r10, r11",
            "ldr r10, [lr, #32]",
            "ldr r11, [lr, #48]",
            "asr r0, r0, r10",
            "asr r1, r1, r10",
            "asr r2, r2, r10",
            "asr r3, r3, r10",
            "asr r4, r4, r11",
            "asr r5, r5, r11",
            "asr r8, r8, r11",
            "asr r9, r9, r11",
            concat!($sat, " r0, #", $bits, ", r0"),
            concat!($sat, " r1, #", $bits, ", r1"),
            concat!($sat, " r2, #", $bits, ", r2"),
            concat!($sat, " r3, #", $bits, ", r3"),
            concat!($sat, " r4, #", $bits, ", r4"),
            concat!($sat, " r5, #", $bits, ", r5"),
            concat!($sat, " r8, #", $bits, ", r8"),
            concat!($sat, " r9, #", $bits, ", r9"),
            // Row 0 in the low half, row 1 in the high half, per joint.
            "pkhbt r0, r0, r4, lsl #16",
            "pkhbt r1, r1, r5, lsl #16",
            "pkhbt r2, r2, r8, lsl #16",
            "pkhbt r3, r3, r9, lsl #16",
            "ldrd r10, r11, [lr, #8]",
            "str r0, [r10]",
            "str r1, [r10, r11]",
            "add r10, r10, r11, lsl #1",
            "str r2, [r10]",
            "str r3, [r10, r11]",
            "add r10, r10, r11, lsl #1",
            "str r10, [lr, #8]",
            "add r7, r7, #{s3}",
            "22:",
            "ldr r10, [lr, #56]",
            "subs r10, r10, #1",
            "str r10, [lr, #56]",
            "bne 21b",
            // The pairs of joints left (0 or 1), no return to the loop.
            "23:",
            "ldr r10, [lr, #88]",
            "cmp r10, #0",
            "beq 27f",
            "str r10, [lr, #76]",
            "mov r10, #0",
            "str r10, [lr, #92]",
            "b 3f",
            // A four-joint pass left i32: redo it two joints at a time in
            // i64, then back to the loop's count.
            "24:",
            "sub r7, r7, #{s}",
            "mov r10, #2",
            "str r10, [lr, #76]",
            "mov r10, #1",
            "str r10, [lr, #92]",
            // Two joints per pass, i64 sums ([lr, #76] passes).
            "3:",
            "ldr r12, [sp]",
            "ldrd r10, r11, [r12, #16]",
            "mov r0, r10",
            "asr r1, r10, #31",
            "mov r2, r10",
            "mov r3, r1",
            "mov r4, r11",
            "asr r5, r11, #31",
            "mov r8, r11",
            "mov r9, r5",
            ".rept {pairs}",
            "ldr r11, [r6, #{s}]",
            "ldr r10, [r6], #4",
            "ldr lr, [r7, #{s}]",
            "ldr r12, [r7], #4",
            "smlald r0, r1, r10, r12",
            "smlald r2, r3, r10, lr",
            "smlald r4, r5, r11, r12",
            "smlald r8, r9, r11, lr",
            ".endr",
            ".rept {odd}",
            "ldrh r11, [r6, #{s}]",
            "ldrh r10, [r6], #2",
            "ldrh lr, [r7, #{s}]",
            "ldrh r12, [r7], #2",
            "smlalbb r0, r1, r10, r12",
            "smlalbb r2, r3, r10, lr",
            "smlalbb r4, r5, r11, r12",
            "smlalbb r8, r9, r11, lr",
            ".endr",
            // Back to row 0's start; r7 is at joint 1's start, the next
            // pair is one row on.
            "sub r6, r6, #{s}",
            "add r7, r7, #{s}",
            "ldr lr, [sp]",
            // Do all four sums fit i32?
            "eor r10, r1, r0, asr #31",
            "eor r11, r3, r2, asr #31",
            "orr r10, r10, r11",
            "eor r11, r5, r4, asr #31",
            "orr r10, r10, r11",
            "eor r11, r9, r8, asr #31",
            "orrs r10, r10, r11",
            "bne 8f",
            "ldrd r10, r11, [lr, #24]",
            "smmla r0, r0, r10, r11",
            "smmla r2, r2, r10, r11",
            "ldrd r10, r11, [lr, #40]",
            "smmla r4, r4, r10, r11",
            "smmla r8, r8, r10, r11",
            "ldr r10, [lr, #32]",
            "ldr r11, [lr, #48]",
            "asr r0, r0, r10",
            "asr r2, r2, r10",
            "asr r4, r4, r11",
            "asr r8, r8, r11",
            concat!($sat, " r0, #", $bits, ", r0"),
            concat!($sat, " r2, #", $bits, ", r2"),
            concat!($sat, " r4, #", $bits, ", r4"),
            concat!($sat, " r8, #", $bits, ", r8"),
            "b 9f",
            "8:",
            // Row 0 (r0:r1 joint 0, r2:r3 joint 1), row 1 (r4:r5, r8:r9).
            requant16_wide2!("r0", "r1", "r2", "r3", "24", $sat, $bits),
            requant16_wide2!("r4", "r5", "r8", "r9", "40", $sat, $bits),
            "9:",
            // Row 0 in the low half, row 1 in the high half.
            "pkhbt r0, r0, r4, lsl #16",
            "pkhbt r2, r2, r8, lsl #16",
            "ldrd r10, r11, [lr, #8]",
            "str r0, [r10]",
            "str r2, [r10, r11]",
            "add r10, r10, r11, lsl #1",
            "str r10, [lr, #8]",
            "ldr r10, [lr, #76]",
            "subs r10, r10, #1",
            "str r10, [lr, #76]",
            "bne 3b",
            "ldr r10, [lr, #92]",
            "cmp r10, #0",
            "bne 22b",
            // An odd last joint (lr = args, r6 at row 0, r7 at the joint).
            "27:",
            "ldr r10, [lr, #60]",
            "cmp r10, #0",
            "beq 5f",
            "ldrd r10, r11, [lr, #16]",
            "mov r0, r10",
            "asr r1, r10, #31",
            "mov r4, r11",
            "asr r5, r11, #31",
            ".rept {pairs}",
            "ldr r11, [r6, #{s}]",
            "ldr r10, [r6], #4",
            "ldr r12, [r7], #4",
            "smlald r0, r1, r10, r12",
            "smlald r4, r5, r11, r12",
            ".endr",
            ".rept {odd}",
            "ldrh r11, [r6, #{s}]",
            "ldrh r10, [r6], #2",
            "ldrh r12, [r7], #2",
            "smlalbb r0, r1, r10, r12",
            "smlalbb r4, r5, r11, r12",
            ".endr",
            "eor r10, r1, r0, asr #31",
            "eor r11, r5, r4, asr #31",
            "orrs r10, r10, r11",
            "bne 6f",
            "ldrd r10, r11, [lr, #24]",
            "smmla r0, r0, r10, r11",
            "ldrd r10, r11, [lr, #40]",
            "smmla r4, r4, r10, r11",
            "ldr r10, [lr, #32]",
            "ldr r11, [lr, #48]",
            "asr r0, r0, r10",
            "asr r4, r4, r11",
            concat!($sat, " r0, #", $bits, ", r0"),
            concat!($sat, " r4, #", $bits, ", r4"),
            "b 4f",
            "6:",
            // The 64-bit form for one sum per row: r2:r3 and r8:r9 are
            // free, the second half of each requant16_wide2 is discarded.
            "mov r2, r0",
            "mov r3, r1",
            "mov r8, r4",
            "mov r9, r5",
            requant16_wide2!("r0", "r1", "r2", "r3", "24", $sat, $bits),
            requant16_wide2!("r4", "r5", "r8", "r9", "40", $sat, $bits),
            "4:",
            "pkhbt r0, r0, r4, lsl #16",
            "ldr r10, [lr, #8]",
            "str r0, [r10]",
            // The next pair of rows, if any: its requantizers (one LDM of
            // bias, m, hs of both rows; 2^(hs − 1) and 32 − hs computed),
            // its rows 4·d bytes on, its outputs two columns on, the joint
            // counts reset; then back to the start (x is re-read from the
            // arguments, which the block never changes there).
            "5:",
            "ldr lr, [sp]",
            "ldr r10, [lr, #64]",
            "cmp r10, #0",
            "beq 7f",
            "sub r10, r10, #1",
            "str r10, [lr, #64]",
            "ldr r11, [lr, #68]",
            "ldm r11!, {{r0, r1, r2, r3, r4, r5}}",
            "str r11, [lr, #68]",
            "strd r0, r3, [lr, #16]",
            "mov r8, #1",
            "sub r9, r2, #1",
            "lsl r9, r8, r9",
            "rsb r10, r2, #32",
            "strd r1, r9, [lr, #24]",
            "strd r2, r10, [lr, #32]",
            "sub r9, r5, #1",
            "lsl r9, r8, r9",
            "rsb r10, r5, #32",
            "strd r4, r9, [lr, #40]",
            "strd r5, r10, [lr, #48]",
            "ldr r0, [lr, #0]",
            "add r0, r0, #{s2}",
            "str r0, [lr, #0]",
            "ldr r0, [lr, #72]",
            "add r0, r0, #4",
            "str r0, [lr, #72]",
            "str r0, [lr, #8]",
            "ldrd r0, r1, [lr, #80]",
            "strd r0, r1, [lr, #56]",
            "b 20b",
            "7:",
            "pop {{r0, r1, r6, r7}}",
            s = const 2 * $d,
            s2 = const 4 * $d,
            s3 = const 6 * $d,
            pairs = const $d / 2,
            odd = const $d % 2,
            // The four-joint body only where the passes run ($four).
            pairs4 = const if $four { $d / 2 } else { 0 },
            odd4 = const if $four { $d % 2 } else { 0 },
            inout("r0") $args => _,
            out("r1") _,
            out("r2") _,
            out("r3") _,
            out("r4") _,
            out("r5") _,
            out("r8") _,
            out("r9") _,
            out("r10") _,
            out("r11") _,
            out("r12") _,
            out("lr") _,
        )
    };
}

/// The widest layer whose pairs of rows run [`pair16_asm`]'s four-joint
/// `i32` passes (the G-GRUs' `x_*` layers, 10 and 25 inputs). The wider
/// ones (64 and 256: the `d_h × d_h` layers of the two models) run only the
/// two-joint `i64` passes, which cost the same per MAC there (per two
/// inputs four pipelined `LDR`s and four `SMLALD`s for eight MACs, about
/// 9 cycles, against 18 for sixteen in the four-joint pass), need no `Q`
/// flag and so have no worse case; the four-joint body is then not
/// assembled at all (`.rept 0`), which keeps the flash they take down.
const FOUR_JOINT_MAX_D: usize = 25;

/// The widest layer for which [`pair16`] holds the form without ReLU
/// (`SSAT`): 256-input layers get the ReLU form only (the heads' `L_1`
/// and `L_2`), half the flash; [`pairs_requant_w16`] refuses the others.
const SIGNED_MAX_D: usize = 64;

/// The pairs of rows of [`pairs_requant_w16`] for `D` inputs, in one
/// assembly block (see [`pair16_asm`]); does nothing for `D >`
/// [`SIGNED_MAX_D`] without `relu` (the caller never asks).
///
/// # Safety
///
/// `args` must describe valid memory as its field docs state: `w`
/// readable for `4 · D · (1 + more)` bytes, `x` readable for `n = 4 ·
/// count + 2 · pairs2 + single` rows of `D` i16, `out` (equal to
/// `out_pair` on entry) writable at `out + 4p + k · stride` bytes for 4
/// bytes for every pair `p ≤ more` and `k < n`, `single` 0 or 1, `pairs2`
/// 0 or 1 where `D ≤ FOUR_JOINT_MAX_D` (any count otherwise, with `count`
/// 0: the four-joint body is not assembled), `n ≥ 2`, 4-byte aligned with `stride` even, `count` and
/// `single` the same in `per_pair`, `next` readable for `more` pairs of
/// requantizers (`hs` in `1 ..= 31`), and no other live reference to the
/// memory written. (The requantizers must [fit](super::super::portable::WideRequant::fits)
/// for the result to be exact; that is not a memory-safety condition.)
#[inline]
unsafe fn pair16<const D: usize>(args: &mut Pair16Args, relu: bool) {
    let p: *mut Pair16Args = args;
    // SAFETY: the caller's contract; r6 and r7 are saved and restored as
    // in `pair3` (16 bytes pushed, sp stays 8-byte aligned), every other
    // register the block changes is declared, and it writes memory only
    // through `args` (its cursor and count fields and the requantizers at
    // 16..56) and `out` as stated.
    unsafe {
        if relu {
            pair16_asm!(p, D, D <= FOUR_JOINT_MAX_D, "usat", "15");
        } else if D <= SIGNED_MAX_D {
            pair16_asm!(p, D, D <= FOUR_JOINT_MAX_D, "ssat", "16");
        }
    }
}

/// [`super::super::portable::pair_requant_w16`] on Cortex-M4/M7: [`pairs_requant_w16`] of
/// one pair.
#[allow(clippy::too_many_arguments)]
pub(super) fn pair_requant_w16(
    rows2: &[u8],
    d: usize,
    x: &[i16],
    n: usize,
    q: [WideRequant; 2],
    relu: bool,
    out: &mut [i16],
    at: usize,
    stride: usize,
) -> Option<usize> {
    pairs_requant_w16(rows2, d, x, n, &[q], relu, out, at, stride).map(|_| n)
}

/// [`super::super::portable::pairs_requant_w16`] on Cortex-M4/M7, up to [`PAIRS_MAX`]
/// pairs of rows in one [`pair16`] block, two joints per pass and an odd
/// last one alone: returns how many pairs it did (all of `q`, or the
/// first [`PAIRS_MAX`]), or `None` (nothing written) unless `d` is 10 or
/// 25 (the G-GRUs' `x_*` layers, `d_in = 10` and `d_c + 9`), 64, or 256
/// with `relu` (the `d_h × d_h` layers of `cmu25-small` and `cmu25-paper`,
/// two joints per pass only: [`FOUR_JOINT_MAX_D`]), `n ≥ 2`,
/// `out[at]` is 4-byte aligned, `stride` even, `q` not empty and every
/// `hs` in `1 ..= 31`. The caller has checked that every requantizer fits
/// (what makes the result exact, not a memory-safety condition); the
/// shapes are checked again here.
#[allow(clippy::too_many_arguments)]
pub(super) fn pairs_requant_w16(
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
    if !matches!(d, 10 | 25 | 64 | 256) || (d > SIGNED_MAX_D && !relu) {
        return None;
    }
    if n < 2 || !stride.is_multiple_of(2) {
        return None;
    }
    let q = q.get(..q.len().min(PAIRS_MAX))?;
    let pairs = q.len();
    if pairs == 0 || q.iter().flatten().any(|r| !(1..=31).contains(&r.hs)) {
        return None;
    }
    let rows = rows.get(..4 * d * pairs)?;
    let x = x.get(..n * d)?;
    let out = out.get_mut(at..at + 2 * (pairs - 1) + (n - 1) * stride + 2)?;
    if !aligned(out.as_ptr()) {
        return None;
    }
    // Four joints per pass where that body is assembled, then the pairs
    // left; the wider layers take all their pairs two joints at a time.
    let (count, pairs2) = if d <= FOUR_JOINT_MAX_D {
        ((n / 4) as u32, ((n % 4) / 2) as u32)
    } else {
        (0, (n / 2) as u32)
    };
    let single = (n % 2) as u32;
    let mut args = Pair16Args {
        w: rows.as_ptr(),
        x: x.as_ptr(),
        out: out.as_mut_ptr(),
        stride: (2 * stride) as u32,
        q: Pair16Q::new(q[0]),
        count,
        single,
        more: (pairs - 1) as u32,
        next: q.as_ptr().wrapping_add(1),
        out_pair: out.as_mut_ptr(),
        passes2: 0,
        per_pair: [count, single],
        pairs2,
        redo: 0,
    };
    // SAFETY: `rows` holds the 4·d bytes of each of the `pairs` pairs
    // (pair p at 4·d·p), `x` n·d i16, all n = 4·count + 2·pairs2 +
    // single rows read for every pair (count = n / 4, pairs2 = (n mod 4) /
    // 2 where the four-joint body is assembled, d ≤ FOUR_JOINT_MAX_D; else
    // count = 0, pairs2 = n / 2; single = n mod 2; n ≥ 2), `out` spans the last pair's last joint (at +
    // 2·(pairs − 1) + (n−1)·stride + 2, checked above), each pair's
    // outputs 2 i16 after the previous one's, aligned (checked) with an
    // even stride; the block reads the `more = pairs − 1` entries of `q`
    // after the first (`[WideRequant; 2]` is six words, `#[repr(C)]`),
    // all with `hs` in 1 ..= 31 (checked). `out` is `&mut`, `rows`, `x`
    // and `q` are not written.
    unsafe {
        match d {
            10 => pair16::<10>(&mut args, relu),
            25 => pair16::<25>(&mut args, relu),
            64 => pair16::<64>(&mut args, relu),
            _ => pair16::<256>(&mut args, relu),
        }
    }
    Some(pairs)
}

/// The arguments block of [`adjacency_row4`]'s assembly (`#[repr(C)]`,
/// byte offsets noted).
#[repr(C)]
struct AdjArgs {
    /// 0: the row of `a` (`n` i16).
    a: *const i16,
    /// 4: one past its end.
    a_end: *const i16,
    /// 8: `h[0][c0]` of the next block of four channels (4-byte aligned).
    h: *const i16,
    /// 12: the output of the next block (4-byte aligned).
    out: *mut i16,
    /// 16: blocks left (at least 1 on entry).
    blocks: u32,
    /// 20: `frac_bits − 1` (`frac_bits` in `1 ..= 31`).
    f1: u32,
    /// 24: bytes from one row of `h` to the next (`2 · d`).
    stride: u32,
}

/// One whole output row of the adjacency product in one assembly block:
/// for every block of four channels the loop of [`adjacency_block4`] (per
/// joint one `LDRSH` of `a`, one `LDRD` of the channels, four
/// `SMLABB`/`SMLABT`), then each `i32` sum rounded half up and saturated
/// (`t = SSAT17(s >> (f − 1))`, `SSAT16((t + 1) >> 1)`: `⌈t / 2⌉` is
/// `⌊s / 2^f⌋ + bit f − 1 of s`, and clamping `t` to 17 bits first keeps
/// every saturated result and the `+ 1` from overflowing) and the four
/// outputs stored with one `STRD`. The same integers as the portable
/// `i32` path of [`super::super::portable::matmul_adjacency`] (rows with `Σ|a| < 2¹⁶`).
/// Returns `false`, having written nothing, unless `a_row` is non-empty,
/// `d` is a positive multiple of four, `h` holds `a_row.len()` rows of `d`,
/// `out_row` `d` outputs, both 4-byte aligned, and `frac_bits` is in
/// `1 ..= 31`.
pub(super) fn adjacency_row4(
    a_row: &[i16],
    h: &[i16],
    d: usize,
    frac_bits: u32,
    out_row: &mut [i16],
) -> bool {
    let n = a_row.len();
    if n == 0 || d == 0 || !d.is_multiple_of(4) || !(1..=31).contains(&frac_bits) {
        return false;
    }
    let (Some(h), Some(out)) = (h.get(..n * d), out_row.get_mut(..d)) else {
        return false;
    };
    if !aligned(h.as_ptr()) || !aligned(out.as_ptr()) {
        return false;
    }
    let mut args = AdjArgs {
        a: a_row.as_ptr(),
        a_end: a_row.as_ptr().wrapping_add(n),
        h: h.as_ptr(),
        out: out.as_mut_ptr(),
        blocks: (d / 4) as u32,
        f1: frac_bits - 1,
        stride: (2 * d) as u32,
    };
    let p: *mut AdjArgs = &mut args;
    // SAFETY: `a` reads the `n ≥ 1` i16 of `a_row` per block (ending at
    // `a_end`); block `b` reads four i16 at `h + j · d + 4b` for `j < n`,
    // inside the `n · d` of `h` (checked), 4-byte aligned (checked, `d`
    // even) as LDRD needs; it writes the four i16 `4b .. 4b + 4` of `out`
    // (`d` checked, aligned for STRD); `d / 4 ≥ 1` blocks. r6 and r7 are
    // saved and restored as in `pair3` (16 bytes pushed, sp stays 8-byte
    // aligned); every other register it changes is declared; memory is
    // written only through `args` (`h`, `out`, `blocks`) and `out`.
    unsafe {
        asm!(
            "push {{r0, r1, r6, r7}}",
            "mov r6, r0",
            "ldr r7, [r6, #20]",
            "ldr r11, [r6, #24]",
            "ldr r12, [r6, #4]",
            "3:",
            "ldr r5, [r6, #0]",
            "ldr r10, [r6, #8]",
            "movs r0, #0",
            "movs r1, #0",
            "movs r2, #0",
            "movs r3, #0",
            "2:",
            "ldrsh r4, [r5], #2",
            "ldrd r8, r9, [r10]",
            "add r10, r10, r11",
            "smlabb r0, r4, r8, r0",
            "smlabt r1, r4, r8, r1",
            "smlabb r2, r4, r9, r2",
            "smlabt r3, r4, r9, r3",
            "cmp r5, r12",
            "bne 2b",
            "asr r0, r0, r7",
            "asr r1, r1, r7",
            "asr r2, r2, r7",
            "asr r3, r3, r7",
            "ssat r0, #17, r0",
            "ssat r1, #17, r1",
            "ssat r2, #17, r2",
            "ssat r3, #17, r3",
            "add r0, r0, #1",
            "add r1, r1, #1",
            "add r2, r2, #1",
            "add r3, r3, #1",
            "asr r0, r0, #1",
            "asr r1, r1, #1",
            "asr r2, r2, #1",
            "asr r3, r3, #1",
            "ssat r0, #16, r0",
            "ssat r1, #16, r1",
            "ssat r2, #16, r2",
            "ssat r3, #16, r3",
            "pkhbt r0, r0, r1, lsl #16",
            "pkhbt r2, r2, r3, lsl #16",
            "ldr r8, [r6, #12]",
            "strd r0, r2, [r8], #8",
            "str r8, [r6, #12]",
            "ldr r8, [r6, #8]",
            "add r8, r8, #8",
            "str r8, [r6, #8]",
            "ldr r8, [r6, #16]",
            "subs r8, r8, #1",
            "str r8, [r6, #16]",
            "bne 3b",
            "pop {{r0, r1, r6, r7}}",
            inout("r0") p => _,
            out("r1") _,
            out("r2") _,
            out("r3") _,
            out("r4") _,
            out("r5") _,
            out("r8") _,
            out("r9") _,
            out("r10") _,
            out("r11") _,
            out("r12") _,
            out("lr") _,
        );
    }
    true
}

/// The arguments block of [`adj8`]'s assembly (`#[repr(C)]`, byte offsets
/// noted).
#[repr(C)]
struct Adj8Args {
    /// 0: the coefficients (`n ≥ 2` i16; read as pairs with `LDR`, which
    /// Armv7-M performs unaligned, so any 2-byte alignment).
    a: *const i16,
    /// 4: one past their end.
    a_end: *const i16,
    /// 8: `h[0][c0]` of the next block of eight channels (4-byte aligned).
    h: *const i16,
    /// 12: the output of the next block (4-byte aligned; eight i16 or, in
    /// the raw form, eight i32 per block).
    out: *mut u8,
    /// 16: one past the last block's output.
    out_end: *mut u8,
    /// 20: the accumulators' start value (`2^(f − 1)` in the rounding-init
    /// form, otherwise 0).
    init: i32,
    /// 24: 1 if `n` is odd (joint 0 is then taken alone first), else 0.
    odd: u32,
    /// 28: the output shift (`f` in the rounding-init form, `f − 1` in the
    /// five-instruction form, unused in the raw form).
    shift: u32,
}

/// The output stage of [`adj8`] where the accumulators started at
/// `2^(f − 1)` (`r10 = f`): `SSAT16(s >> f)`, two instructions per output.
macro_rules! adj8_round_init {
    () => {
        concat!(
            "asr r0, r0, r10\n",
            "asr r1, r1, r10\n",
            "asr r2, r2, r10\n",
            "asr r3, r3, r10\n",
            "asr r4, r4, r10\n",
            "asr r5, r5, r10\n",
            "asr r8, r8, r10\n",
            "asr r9, r9, r10\n",
            "ssat r0, #16, r0\n",
            "ssat r1, #16, r1\n",
            "ssat r2, #16, r2\n",
            "ssat r3, #16, r3\n",
            "ssat r4, #16, r4\n",
            "ssat r5, #16, r5\n",
            "ssat r8, #16, r8\n",
            "ssat r9, #16, r9\n",
        )
    };
}

/// The output stage of [`adj8`] from zero-started sums (`r10 = f − 1`):
/// [`adjacency_row4`]'s `t = SSAT17(s >> (f − 1))`, `SSAT16((t + 1) >> 1)`.
macro_rules! adj8_round5 {
    () => {
        concat!(
            "asr r0, r0, r10\n",
            "asr r1, r1, r10\n",
            "asr r2, r2, r10\n",
            "asr r3, r3, r10\n",
            "asr r4, r4, r10\n",
            "asr r5, r5, r10\n",
            "asr r8, r8, r10\n",
            "asr r9, r9, r10\n",
            "ssat r0, #17, r0\n",
            "ssat r1, #17, r1\n",
            "ssat r2, #17, r2\n",
            "ssat r3, #17, r3\n",
            "ssat r4, #17, r4\n",
            "ssat r5, #17, r5\n",
            "ssat r8, #17, r8\n",
            "ssat r9, #17, r9\n",
            "add r0, r0, #1\n",
            "add r1, r1, #1\n",
            "add r2, r2, #1\n",
            "add r3, r3, #1\n",
            "add r4, r4, #1\n",
            "add r5, r5, #1\n",
            "add r8, r8, #1\n",
            "add r9, r9, #1\n",
            "asr r0, r0, #1\n",
            "asr r1, r1, #1\n",
            "asr r2, r2, #1\n",
            "asr r3, r3, #1\n",
            "asr r4, r4, #1\n",
            "asr r5, r5, #1\n",
            "asr r8, r8, #1\n",
            "asr r9, r9, #1\n",
            "ssat r0, #16, r0\n",
            "ssat r1, #16, r1\n",
            "ssat r2, #16, r2\n",
            "ssat r3, #16, r3\n",
            "ssat r4, #16, r4\n",
            "ssat r5, #16, r5\n",
            "ssat r8, #16, r8\n",
            "ssat r9, #16, r9\n",
        )
    };
}

/// The eight i16 outputs of a rounded [`adj8`] block: packed in pairs
/// (`PKHBT`) and stored with one `STM` (`r10` = `args.out`, post-incremented).
macro_rules! adj8_store16 {
    () => {
        concat!(
            "pkhbt r0, r0, r1, lsl #16\n",
            "pkhbt r2, r2, r3, lsl #16\n",
            "pkhbt r4, r4, r5, lsl #16\n",
            "pkhbt r8, r8, r9, lsl #16\n",
            "ldr r10, [r12, #12]\n",
            "stm r10!, {{r0, r2, r4, r8}}\n",
        )
    };
}

/// The eight raw i32 sums of an [`adj8`] block, stored with one `STM`.
macro_rules! adj8_store32 {
    () => {
        concat!(
            "ldr r10, [r12, #12]\n",
            "stm r10!, {{r0, r1, r2, r3, r4, r5, r8, r9}}\n",
        )
    };
}

/// The assembly of [`adj8`]: `$out` is the output stage (rounding and
/// store, `r12` = the arguments, `r10`/`r11` free), `S` the row stride in
/// bytes (`LDRD` post-index immediate, a multiple of 4 up to 1020).
///
/// Registers: accumulators of channels 0..7 in `r0`–`r5`, `r8`, `r9`
/// (ascending, so one `STM` stores them in channel order); `r10`, `r11`
/// the four channels of one `LDRD`; `r12` the coefficient pair (`LDR`:
/// `a[j]` bottom, `a[j + 1]` top, read by `SMLABx` / `SMLATx`); `lr` the
/// coefficient pointer, `r6` the `h` pointer, `r7` the coefficients' end.
/// Per two joints: one `LDR`, four `LDRD` (channels 4..7 at `[r6, #8]`,
/// then 0..3 post-incremented by `S`), sixteen multiply-accumulates,
/// `CMP`, `BNE`: 23 instructions per 16 MACs.
macro_rules! adj8_asm {
    ($args:expr, $s:expr, $out:expr) => {
        asm!(
            "push {{r0, r1, r6, r7}}",
            "3:",
            "ldr r0, [sp]",
            "ldr lr, [r0, #0]",
            "ldr r6, [r0, #8]",
            "ldr r7, [r0, #4]",
            "ldr r12, [r0, #20]",
            "ldr r10, [r0, #24]",
            "cmp r10, #0",
            "beq 5f",
            // n odd: joint 0 alone, the accumulators start at init + a0·h.
            "ldrsh r0, [lr], #2",
            "ldrd r10, r11, [r6, #8]",
            "smlabb r4, r0, r10, r12",
            "smlabt r5, r0, r10, r12",
            "smlabb r8, r0, r11, r12",
            "smlabt r9, r0, r11, r12",
            "ldrd r10, r11, [r6], #{s}",
            "smlabt r1, r0, r10, r12",
            "smlabb r2, r0, r11, r12",
            "smlabt r3, r0, r11, r12",
            "smlabb r0, r0, r10, r12",
            "b 2f",
            "5:",
            "mov r0, r12",
            "mov r1, r12",
            "mov r2, r12",
            "mov r3, r12",
            "mov r4, r12",
            "mov r5, r12",
            "mov r8, r12",
            "mov r9, r12",
            "2:",
            "ldr r12, [lr], #4",
            "ldrd r10, r11, [r6, #8]",
            "smlabb r4, r12, r10, r4",
            "smlabt r5, r12, r10, r5",
            "smlabb r8, r12, r11, r8",
            "smlabt r9, r12, r11, r9",
            "ldrd r10, r11, [r6], #{s}",
            "smlabb r0, r12, r10, r0",
            "smlabt r1, r12, r10, r1",
            "smlabb r2, r12, r11, r2",
            "smlabt r3, r12, r11, r3",
            "ldrd r10, r11, [r6, #8]",
            "smlatb r4, r12, r10, r4",
            "smlatt r5, r12, r10, r5",
            "smlatb r8, r12, r11, r8",
            "smlatt r9, r12, r11, r9",
            "ldrd r10, r11, [r6], #{s}",
            "smlatb r0, r12, r10, r0",
            "smlatt r1, r12, r10, r1",
            "smlatb r2, r12, r11, r2",
            "smlatt r3, r12, r11, r3",
            "cmp lr, r7",
            "bne 2b",
            "ldr r12, [sp]",
            "ldr r10, [r12, #28]",
            $out,
            "str r10, [r12, #12]",
            "ldr r11, [r12, #8]",
            "add r11, r11, #16",
            "str r11, [r12, #8]",
            "ldr r11, [r12, #16]",
            "cmp r10, r11",
            "bne 3b",
            "pop {{r0, r1, r6, r7}}",
            s = const $s,
            inout("r0") $args => _,
            out("r1") _,
            out("r2") _,
            out("r3") _,
            out("r4") _,
            out("r5") _,
            out("r8") _,
            out("r9") _,
            out("r10") _,
            out("r11") _,
            out("r12") _,
            out("lr") _,
        )
    };
}

/// The output forms of [`adj8`].
#[derive(Clone, Copy, PartialEq, Eq)]
enum Adj8Out {
    /// Accumulators start at `2^(f − 1)`; `SSAT16(s >> f)`.
    RoundInit,
    /// Accumulators start at 0; [`adjacency_row4`]'s five-instruction rounding.
    Round5,
    /// Accumulators start at 0; the raw i32 sums stored.
    Raw,
}

/// Eight channels per pass of the adjacency product over all `args.h`
/// blocks: `out = Σⱼ a[j] · h[j][c]` per channel in 32-bit sums modulo
/// `2³²` (started at `args.init`), then `form`'s output stage. `S = 2 · d`.
///
/// # Safety
///
/// `args` must describe valid memory: `a .. a_end` readable, `n =
/// a_end − a ≥ 2` i16 with `odd = n mod 2`; every block `b` (from `h`,
/// advancing 16 bytes, until `out` reaches `out_end`, at least one block)
/// reads eight i16 at `h + b · 8 + j · d` for `j < n`, all readable, `h`
/// 4-byte aligned and `S` a multiple of 4 up to 1020; `out` 4-byte aligned
/// and writable for the 16 (32 in the raw form) bytes of each block,
/// `out_end − out` a positive multiple of that; no other live reference to
/// the memory written.
#[inline]
unsafe fn adj8<const S: usize>(args: &mut Adj8Args, form: Adj8Out) {
    let p: *mut Adj8Args = args;
    // SAFETY: the caller's contract; r6 and r7 are pushed with r0 (the
    // arguments pointer, read back at [sp]) and r1 before their first use
    // and popped after their last, as in `pair3` (16 bytes, sp stays
    // 8-byte aligned, interrupts see a valid sp); every other register the
    // block changes is declared, the flags (and the sticky Q flag an
    // overflowing SMLAxy or SSAT sets) are not preserved; memory is written
    // only through `args` (`h`, `out`) and the output as stated.
    unsafe {
        match form {
            Adj8Out::RoundInit => {
                adj8_asm!(p, S, concat!(adj8_round_init!(), adj8_store16!()));
            }
            Adj8Out::Round5 => adj8_asm!(p, S, concat!(adj8_round5!(), adj8_store16!())),
            Adj8Out::Raw => adj8_asm!(p, S, adj8_store32!()),
        }
    }
}

/// [`adj8`] for `d` = 64, 128 or 256 (`S = 2 · d`); `false` otherwise.
///
/// # Safety
///
/// As [`adj8`], with `S = 2 · d`.
#[inline]
unsafe fn adj8_d(args: &mut Adj8Args, d: usize, form: Adj8Out) -> bool {
    // SAFETY: the caller's contract with `S = 2 · d`.
    unsafe {
        match d {
            64 => adj8::<128>(args, form),
            128 => adj8::<256>(args, form),
            256 => adj8::<512>(args, form),
            _ => return false,
        }
    }
    true
}

/// One whole output row of the adjacency product, eight channels per pass
/// ([`adj8`]): the same integers as the portable `i32` path of
/// [`super::super::portable::matmul_adjacency`] (rows with `l1 = Σ|a| < 2¹⁶`, so every sum
/// is exact in `i32`). Where also `l1 · 2¹⁵ + 2^(f − 1) < 2³¹` (then
/// `s + 2^(f − 1)` is exact in `i32` for every sum `s`), the accumulators
/// start at `2^(f − 1)` and each output is `SSAT16(s' >> f)`: `⌊(s +
/// 2^(f − 1)) / 2^f⌋`, the crate's round half up, saturated; otherwise the
/// five-instruction form of [`adjacency_row4`]. Returns `false`, having
/// written nothing, unless `a_row` has at least two entries, `d` is 64,
/// 128 or 256, `h` holds `a_row.len()` rows of `d`, `out_row` `d`
/// outputs, both 4-byte aligned, and `frac_bits` is in `1 ..= 31`; the
/// caller then tries [`adjacency_row4`].
pub(super) fn adjacency_row8(
    a_row: &[i16],
    l1: u32,
    h: &[i16],
    d: usize,
    frac_bits: u32,
    out_row: &mut [i16],
) -> bool {
    let n = a_row.len();
    if n < 2 || !matches!(d, 64 | 128 | 256) || !(1..=31).contains(&frac_bits) {
        return false;
    }
    let (Some(h), Some(out)) = (h.get(..n * d), out_row.get_mut(..d)) else {
        return false;
    };
    if !aligned(h.as_ptr()) || !aligned(out.as_ptr()) {
        return false;
    }
    let half = 1u64 << (frac_bits - 1);
    let init = u64::from(l1) * (1 << 15) + half < 1 << 31;
    let out_range = out.as_mut_ptr_range();
    let mut args = Adj8Args {
        a: a_row.as_ptr(),
        a_end: a_row.as_ptr().wrapping_add(n),
        h: h.as_ptr(),
        out: out_range.start.cast(),
        out_end: out_range.end.cast(),
        init: if init { half as i32 } else { 0 },
        odd: (n % 2) as u32,
        shift: if init { frac_bits } else { frac_bits - 1 },
    };
    let form = if init {
        Adj8Out::RoundInit
    } else {
        Adj8Out::Round5
    };
    // SAFETY: `a .. a_end` is `a_row` (n ≥ 2, `odd` its parity); block `b <
    // d / 8` reads `h[j · d + 8b .. + 8]` for `j < n`, inside the `n · d` of
    // `h` (checked), 4-byte aligned (checked, `d` even); it writes
    // `out[8b .. 8b + 8]` (16 bytes, `d` checked, aligned), `d / 8 ≥ 8`
    // blocks ending at `out_end`; `S = 2 · d` is 128, 256 or 512.
    unsafe { adj8_d(&mut args, d, form) }
}

/// Channels per raw pass of [`adjacency_row8_wide`] (two `[i32; 64]` on
/// the stack).
const WIDE_CHUNK: usize = 64;

/// Joints [`adjacency_row8_wide`] takes (its split rows are on the stack).
const WIDE_MAX_J: usize = 64;

/// One whole output row of the adjacency product for any `a` (the
/// portable `i64` path's rows, `Σ|a| ≥ 2¹⁶`), exact: each `a = 256 · a_h +
/// a_l` with `a_l = a mod 256 ∈ [0, 255]` and `a_h = ⌊a / 256⌋ ∈ [−128,
/// 127]`, so `Σⱼ a · h = 256 · Σ a_h · h + Σ a_l · h`, and both sums are
/// exact in `i32` (`|Σ a_l · h| ≤ n · 255 · 2¹⁵ < 2³¹` and `|Σ a_h · h| ≤ n ·
/// 2²²` for `n ≤ 64`). [`adj8`] computes them (raw form, 64 channels at a
/// time), and they are recombined in `i64`, rounded and saturated exactly
/// as the portable `i64` path does. Returns `false`, having written
/// nothing, unless `2 ≤ a_row.len() ≤ 64`, `d` is 64, 128 or 256, `h` holds
/// `a_row.len()` rows of `d`, `out_row` `d` outputs and `h` is 4-byte
/// aligned.
pub(super) fn adjacency_row8_wide(
    a_row: &[i16],
    h: &[i16],
    d: usize,
    frac_bits: u32,
    out_row: &mut [i16],
) -> bool {
    let n = a_row.len();
    if !(2..=WIDE_MAX_J).contains(&n) || !matches!(d, 64 | 128 | 256) {
        return false;
    }
    let (Some(h), Some(out)) = (h.get(..n * d), out_row.get_mut(..d)) else {
        return false;
    };
    if !aligned(h.as_ptr()) {
        return false;
    }
    let mut lo = [0i16; WIDE_MAX_J];
    let mut hi = [0i16; WIDE_MAX_J];
    for ((l, u), &a) in lo.iter_mut().zip(hi.iter_mut()).zip(a_row) {
        *l = i16::from(a as u8);
        *u = a >> 8;
    }
    let mut sl = [0i32; WIDE_CHUNK];
    let mut sh = [0i32; WIDE_CHUNK];
    for (c0, out) in (0..d)
        .step_by(WIDE_CHUNK)
        .zip(out.chunks_exact_mut(WIDE_CHUNK))
    {
        for (coef, sums) in [(&lo, &mut sl), (&hi, &mut sh)] {
            let range = sums.as_mut_ptr_range();
            let mut args = Adj8Args {
                a: coef.as_ptr(),
                a_end: coef.as_ptr().wrapping_add(n),
                h: h.as_ptr().wrapping_add(c0),
                out: range.start.cast(),
                out_end: range.end.cast(),
                init: 0,
                odd: (n % 2) as u32,
                shift: 0,
            };
            // SAFETY: `a .. a_end` is the first `n ≥ 2` of `coef` (`odd`
            // its parity); block `b < 8` reads `h[j · d + c0 + 8b .. + 8]`
            // for `j < n`, inside the `n · d` of `h` (checked, `c0 + 64 ≤
            // d`), 4-byte aligned (checked, `d` and `c0` even); it writes
            // the 8 i32 `8b .. 8b + 8` of `sums` (4-byte aligned, 64 i32,
            // eight blocks ending at `out_end`); `S = 2 · d` is 128, 256
            // or 512.
            unsafe { adj8_d(&mut args, d, Adj8Out::Raw) };
        }
        if (9..=39).contains(&frac_bits) {
            // With `t = S_h + ⌊S_l / 256⌋` and `r = S_l mod 256`, the sum is
            // `v = 256 · t + r`, and for `f ≥ 9` (`g = f − 8 ≥ 1`)
            // `⌊(v + 2^(f − 1)) / 2^f⌋ = ⌊(t + 2^(g − 1) + r / 256) / 2^g⌋
            // = ⌊(t + 2^(g − 1)) / 2^g⌋` (`0 ≤ r / 256 < 1` is added to an
            // integer before the division by an integer): `t` rounded half
            // up by `g ≤ 31` bits, in `i32` (`|t| ≤ n · 2²² + n · 2¹⁵ < 2³¹`)
            // as `⌊t / 2^g⌋ + bit g − 1 of t`, without the overflowing add.
            let g = frac_bits - 8;
            for ((y, &l), &u) in out.iter_mut().zip(&sl).zip(&sh) {
                let t = u + (l >> 8);
                let r = (t >> g) + ((t >> (g - 1)) & 1);
                *y = r.clamp(i32::from(i16::MIN), i32::from(i16::MAX)) as i16;
            }
        } else {
            for ((y, &l), &u) in out.iter_mut().zip(&sl).zip(&sh) {
                let v = (i64::from(u) << 8) + i64::from(l);
                *y = crate::fixed::saturate_i16_i64(crate::fixed::round_shift_i64(v, frac_bits));
            }
        }
    }
    true
}
