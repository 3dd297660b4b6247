//! Hand-written Cortex-M4/M7 G-GRU gate kernels (DSP extension, no MVE):
//! the two sigmoid gates ([`super::super::portable::gate_sigmoid`]), the tanh candidate
//! gate ([`super::super::portable::gate_tanh`]) and the state update ([`super::super::portable::gru_update`]),
//! two elements per loop pass (one word of each input, one `PKHBT` and one
//! word store of the output). With `kernels::cortex_m::asm`, `kernels::mve::asm`,
//! `kernels::x86::avx2` and `kernels::x86::vnni`, one of the modules of the runtime
//! with `unsafe` code.
//!
//! Built only for 32-bit Arm with the DSP extension and without MVE
//! (`thumbv7em`); everywhere else the portable code of [`super::super::portable`] runs.
//! Each function here computes **exactly the integer** of the portable
//! loop for every input (the exhaustive and random cases of
//! `firmware/src/bin/kernels.rs` and the golden digests on the QEMU boards
//! check it, `firmware/run.sh kernels m4 m7`). A kernel does the largest
//! even prefix and returns its length; the caller runs the portable loop
//! on the rest (at most one element, or all of them for fewer than two).
//!
//! # The activations
//!
//! Both activations interpolate [`crate::activation::TANH_TABLE`] on three
//! segments of different step; the kernels read instead the uniform table
//! [`crate::activation::uniform_q25`] derived from it at compile time
//! (`BASE[k] + SLOPE[k] · (y & 63)`, `k = y >> 6`, equal to the table's
//! interpolation for every `y ≤ 32768`, tested on the host): one `LDR`,
//! one `LDRH` and one `MLA` per element, no segment choice. Its 513
//! entries take 3078 bytes of flash.
//!
//! - Sigmoid: `QADD16` forms both saturated sums; `|s|` of both lanes is
//!   `SSUB16` from zero and `SEL` on its `GE` flags (`|−32768| = 32768`
//!   is the lane value `0x8000`, read unsigned by `UBFX`/`LSR`: index
//!   512); then `σ = sat16((2²⁵ + 1024 ± v) >> 11)` with the sign applied
//!   as `(v ^ m) − m` (`m = s >> 31`) and `SSAT #16, ASR #11` (the result
//!   is at least 0 and at most 32768, so `SSAT` is the clamp to 32767).
//! - Tanh gate: `SMLABB`/`SMLATT` give `r · c + 2¹⁴` (at most `2³⁰ + 2¹⁴`,
//!   exact), `x + (· >> 15)` is the unsaturated pre-activation `s`;
//!   `y = USAT(2 · |s|, 15)`: where `sat16(s)` would have saturated, or
//!   `2 · |s| ≥ 32767`, the table is flat (checked on the host), so
//!   clamping `y` at 32767 changes nothing and `sign(sat16(s)) =
//!   sign(s)`. Then `sat16((v + 512) >> 10)` and the sign.
//!
//! # The update
//!
//! For any `i16` `u`, `h`, `c`, with `A = u · h` and `X = (2¹⁵ − u) · c +
//! 2¹⁷`, the portable result (either form) is `sat16(⌊(8A + X) / 2¹⁸⌋) =
//! sat16(⌊(A + ⌊X / 8⌋) / 2¹⁵⌋)`, and `⌊X / 8⌋ = 2¹² · c + 2¹⁴ + ⌊−u · c /
//! 8⌋` with `⌊−m / 8⌋ = −⌊(m − 1) / 8⌋ − 1`. So per element
//! `SMLABB(u, h, 2¹⁴ − 1)`, `SMLABB(u, c, −1)`, a `SUB … ASR #3`,
//! `SMLABB(c, 4096, ·)` and `SSAT #16, ASR #15`: every intermediate is
//! below `2³⁰ + 2²⁸ + 2¹⁵` in magnitude, so the `i32` arithmetic is exact
//! for **every** `u`, negative ones included (the portable `i64` form's
//! integers without a fall-back).
//!
//! # The audit (why the `unsafe` blocks are sound)
//!
//! The only `unsafe` is `core::arch::asm!`. Every block
//!
//! - runs `n / 2 ≥ 1` passes, `n` being the common length of its slices
//!   rounded down to even (the wrapper returns 0 before the block when
//!   `n < 2`); pass `j` reads the words at `2j` of each input slice and
//!   writes the word at `2j` of the output (`&mut`) slice, so it touches
//!   only `n` elements of each, stopping when the output pointer reaches
//!   the end pointer `out + n` computed by the wrapper;
//! - uses word `LDR`/`STR` only on the slices (never `LDRD`/`STRD`/`LDM`),
//!   which Armv7-M performs unaligned (`CCR.UNALIGN_TRP` clear, its reset
//!   value, as `kernels::cortex_m::asm` relies on); `i16` slices are always
//!   2-byte aligned, so there is no alignment precondition;
//! - reads the static tables at indices `k ≤ 512` (`k = y >> 6` with `y ≤
//!   32768`: the lane `|s| ≤ 32768` for the sigmoid, the `USAT` to 32767
//!   for the tanh), inside their 513 entries; the `LDRH`/`LDR` there are
//!   naturally aligned;
//! - declares every register it changes as an output, touches no stack
//!   (`nostack`) and no memory other than stated; it changes the flags
//!   (`CMP`, the `GE` bits of `SSUB16`, possibly the sticky `Q` of
//!   `SMLA`/`SSAT`), which are not declared preserved.
//!
//! The output slice is a `&mut` borrow, so it never overlaps the inputs.

#![allow(unsafe_code)]

use core::arch::asm;

use crate::activation::{uniform_q25, UNIFORM_STEPS};

/// `interp_q25(64 · k)` ([`crate::activation::uniform_q25`]).
static BASE: [u32; UNIFORM_STEPS] = uniform_q25().0;
/// `interp_q25(64 · k + 1) − interp_q25(64 · k)`.
static SLOPE: [u16; UNIFORM_STEPS] = uniform_q25().1;

/// `a[i] = sigmoid_q11(a[i].saturating_add(b[i]))` for the first `n` =
/// `min(a.len(), b.len())` rounded down to even elements; returns `n`.
#[inline]
pub(super) fn gate_sigmoid(a: &mut [i16], b: &[i16]) -> usize {
    let n = a.len().min(b.len()) & !1;
    if n == 0 {
        return 0;
    }
    let pa = a.as_mut_ptr();
    // SAFETY: see the module audit: `n / 2 ≥ 1` passes, each reading one
    // word of `a` and `b` at `2j` and writing the word of `a` at `2j`,
    // until `pa` reaches `end = a + n` (`n ≤ a.len()`, `n ≤ b.len()`);
    // table indices at most 512.
    unsafe {
        let end = pa.add(n);
        asm!(
            "2:",
            "ldr {s}, [{pa}]",
            "ldr {t}, [{pb}], #4",
            "qadd16 {s}, {s}, {t}",
            "mov {t}, #0",
            "ssub16 {t}, {t}, {s}",
            "sel {t}, {t}, {s}",
            // Low lane: |s| = t[15:0].
            "ubfx {k}, {t}, #6, #10",
            "and {f}, {t}, #63",
            "ldr {v}, [{tv}, {k}, lsl #2]",
            "ldrh {k}, [{ts}, {k}, lsl #1]",
            "mla {v}, {k}, {f}, {v}",
            "sxth {f}, {s}",
            "eor {v}, {v}, {f}, asr #31",
            "sub {v}, {v}, {f}, asr #31",
            "add {v}, {v}, {c}",
            "ssat {lo}, #16, {v}, asr #11",
            // High lane: |s| = t[31:16].
            "lsr {k}, {t}, #22",
            "ubfx {f}, {t}, #16, #6",
            "ldr {v}, [{tv}, {k}, lsl #2]",
            "ldrh {k}, [{ts}, {k}, lsl #1]",
            "mla {v}, {k}, {f}, {v}",
            "eor {v}, {v}, {s}, asr #31",
            "sub {v}, {v}, {s}, asr #31",
            "add {v}, {v}, {c}",
            "ssat {v}, #16, {v}, asr #11",
            "pkhbt {lo}, {lo}, {v}, lsl #16",
            "str {lo}, [{pa}], #4",
            "cmp {pa}, {end}",
            "bne 2b",
            pa = inout(reg) pa => _,
            pb = inout(reg) b.as_ptr() => _,
            end = in(reg) end,
            tv = in(reg) BASE.as_ptr(),
            ts = in(reg) SLOPE.as_ptr(),
            c = in(reg) (1i32 << 25) + (1 << 10),
            s = out(reg) _,
            t = out(reg) _,
            k = out(reg) _,
            f = out(reg) _,
            v = out(reg) _,
            lo = out(reg) _,
            options(nostack),
        );
    }
    n
}

/// `c[i] = tanh_q11(sat16(x[i] + ((r[i] · c[i] + 2¹⁴) >> 15)))` for the
/// first `n` = `min(c.len(), x.len(), r.len())` rounded down to even
/// elements; returns `n`.
#[inline]
pub(super) fn gate_tanh(c: &mut [i16], x: &[i16], r: &[i16]) -> usize {
    let n = c.len().min(x.len()).min(r.len()) & !1;
    if n == 0 {
        return 0;
    }
    let pc = c.as_mut_ptr();
    // SAFETY: see the module audit: `n / 2 ≥ 1` passes, each reading one
    // word of `c`, `r`, `x` at `2j` and writing the word of `c` at `2j`,
    // until `pc` reaches `end = c + n` (`n` at most each length); table
    // indices at most 511 (`y ≤ 32767`).
    unsafe {
        let end = pc.add(n);
        asm!(
            "2:",
            "ldr {t0}, [{pcur}]",
            "ldr {t1}, [{pr}], #4",
            "smlabb {p}, {t1}, {t0}, {k14}",
            "smlatt {q}, {t1}, {t0}, {k14}",
            "ldr {t0}, [{px}], #4",
            "sxth {t1}, {t0}",
            "add {p}, {t1}, {p}, asr #15",
            "asr {t1}, {t0}, #16",
            "add {q}, {t1}, {q}, asr #15",
            // Low lane: s = p.
            "eor {t0}, {p}, {p}, asr #31",
            "sub {t0}, {t0}, {p}, asr #31",
            "usat {t0}, #15, {t0}, lsl #1",
            "lsr {t1}, {t0}, #6",
            "and {t0}, {t0}, #63",
            "ldr {v}, [{tv}, {t1}, lsl #2]",
            "ldrh {t1}, [{ts}, {t1}, lsl #1]",
            "mla {v}, {t1}, {t0}, {v}",
            "add {v}, {v}, #512",
            "ssat {v}, #16, {v}, asr #10",
            "eor {v}, {v}, {p}, asr #31",
            "sub {p}, {v}, {p}, asr #31",
            // High lane: s = q.
            "eor {t0}, {q}, {q}, asr #31",
            "sub {t0}, {t0}, {q}, asr #31",
            "usat {t0}, #15, {t0}, lsl #1",
            "lsr {t1}, {t0}, #6",
            "and {t0}, {t0}, #63",
            "ldr {v}, [{tv}, {t1}, lsl #2]",
            "ldrh {t1}, [{ts}, {t1}, lsl #1]",
            "mla {v}, {t1}, {t0}, {v}",
            "add {v}, {v}, #512",
            "ssat {v}, #16, {v}, asr #10",
            "eor {v}, {v}, {q}, asr #31",
            "sub {q}, {v}, {q}, asr #31",
            "pkhbt {p}, {p}, {q}, lsl #16",
            "str {p}, [{pcur}], #4",
            "cmp {pcur}, {end}",
            "bne 2b",
            pcur = inout(reg) pc => _,
            pr = inout(reg) r.as_ptr() => _,
            px = inout(reg) x.as_ptr() => _,
            end = in(reg) end,
            tv = in(reg) BASE.as_ptr(),
            ts = in(reg) SLOPE.as_ptr(),
            k14 = in(reg) 1i32 << 14,
            t0 = out(reg) _,
            t1 = out(reg) _,
            p = out(reg) _,
            q = out(reg) _,
            v = out(reg) _,
            options(nostack),
        );
    }
    n
}

/// `h[i] = sat16(round((8 · u[i] · h[i] + (32768 − u[i]) · c[i]) / 2¹⁸))`
/// (rounding half up) for the first `n` = `min(h.len(), u.len(),
/// c.len())` rounded down to even elements, for any `u`; returns `n`.
#[inline]
pub(super) fn gru_update(h: &mut [i16], u: &[i16], c: &[i16]) -> usize {
    let n = h.len().min(u.len()).min(c.len()) & !1;
    if n == 0 {
        return 0;
    }
    let ph = h.as_mut_ptr();
    // SAFETY: see the module audit: `n / 2 ≥ 1` passes, each reading one
    // word of `h`, `u`, `c` at `2j` and writing the word of `h` at `2j`,
    // until `ph` reaches `end = h + n` (`n` at most each length).
    unsafe {
        let end = ph.add(n);
        asm!(
            "2:",
            "ldr {h2}, [{ph}]",
            "ldr {u2}, [{pu}], #4",
            "ldr {c2}, [{pcv}], #4",
            "smlabb {a}, {u2}, {h2}, {k14}",
            "smlabb {m}, {u2}, {c2}, {km1}",
            "sub {a}, {a}, {m}, asr #3",
            "smlabb {a}, {c2}, {k12}, {a}",
            "ssat {m}, #16, {a}, asr #15",
            "smlatt {a}, {u2}, {h2}, {k14}",
            "smlatt {h2}, {u2}, {c2}, {km1}",
            "sub {a}, {a}, {h2}, asr #3",
            "smlatb {a}, {c2}, {k12}, {a}",
            "ssat {a}, #16, {a}, asr #15",
            "pkhbt {m}, {m}, {a}, lsl #16",
            "str {m}, [{ph}], #4",
            "cmp {ph}, {end}",
            "bne 2b",
            ph = inout(reg) ph => _,
            pu = inout(reg) u.as_ptr() => _,
            pcv = inout(reg) c.as_ptr() => _,
            end = in(reg) end,
            k14 = in(reg) (1i32 << 14) - 1,
            km1 = in(reg) -1i32,
            k12 = in(reg) 1i32 << 12,
            h2 = out(reg) _,
            u2 = out(reg) _,
            c2 = out(reg) _,
            a = out(reg) _,
            m = out(reg) _,
            options(nostack),
        );
    }
    n
}
