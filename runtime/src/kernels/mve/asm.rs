//! Hand-written Cortex-M55 kernels (Armv8.1-M MVE, "Helium"): with
//! `kernels::cortex_m::asm`, `kernels::x86::avx2` and `kernels::x86::vnni` the only code of
//! the runtime that is `unsafe`.
//!
//! Built only for 32-bit Arm M-profile cores with MVE (`thumbv8m.main` with
//! `-C target-cpu=cortex-m55`, which Rust reports as `target_feature =
//! "neon"`), and not where `r9` is reserved: several blocks name `r9`, so
//! the crate's `build.rs` sets `cfg(interaug_no_arm_asm)` under
//! `+reserve-r9` or an `rwpi` relocation model; everywhere else the
//! portable kernels of [`super::super::portable`] run. Each
//! function here computes **exactly the integer** of its portable twin (the
//! golden digests on QEMU's `mps3-an547` check it end to end, `firmware/run.sh
//! m55`, and `firmware/src/bin/kernels.rs` each kernel against an `i64`
//! reference), so a blob gives the same bits on every target.
//!
//! All loops are tail-predicated low-overhead loops (`DLSTP`/`LETP`): the
//! last iteration of a row whose length is not a multiple of the vector
//! width only loads, computes and stores its remaining lanes, so any length
//! of at least one element is handled without a scalar tail.
//!
//! # The audit (why the `unsafe` blocks are sound)
//!
//! The only `unsafe` is `core::arch::asm!`. Every block
//!
//! - reads memory only through pointers taken from slices whose lengths the
//!   safe wrapper has checked against the number of elements the loop
//!   touches (the loop count is derived from those lengths, never the
//!   reverse; tail predication masks the lanes past the count, and masked
//!   lanes of a load or store do not access memory), and writes only
//!   through a pointer into a `&mut` slice checked the same way;
//! - needs only the natural alignment of its elements (`VLDRH`/`VSTRH`:
//!   2 bytes, `VLDRW`: 4 bytes), which Rust slices of `i16`/`i32` always
//!   have, so there is no alignment precondition;
//! - runs its loop with a count of at least one (checked by the wrapper:
//!   `DLSTP` with a count of zero would still run the body once, with every
//!   lane masked);
//! - names every general-purpose and vector register it changes as an
//!   output (the multiply-accumulate-across-vector instructions need even
//!   accumulator registers, and the widening loads and narrowing stores low
//!   base registers, hence the explicit registers), pushes and pops nothing
//!   (`nostack`; one kernel writes a local array through a pointer, as
//!   stated there) and touches no memory other than stated (`readonly` where
//!   it only reads). It changes the loop state the low-overhead branches use (`LR`,
//!   declared; `LTPSIZE`, which `LETP` resets when the loop ends, as in the
//!   loops LLVM itself generates) and, in [`requantize_i32`], the sticky
//!   saturation flag `FPSCR.QC`, which the block clears first and reads
//!   back (the flags are not declared preserved, so the compiler assumes
//!   nothing about them). No block writes `VPR`.
//!
//! # Exactness
//!
//! `VMLADAVA.S16` adds the eight signed 16 × 16 products of two vectors to a
//! 32-bit accumulator modulo `2³²`: the same integer as the portable `i32`
//! `wrapping_add` chunk of [`super::super::portable::dot_w8`] (rows of at most
//! [`super::super::portable::I8_CHUNK`] inputs only). `VMLALDAVA.S16` does the same into a
//! 64-bit accumulator: the portable `i64` sum of [`super::super::portable::dot_w16`]. The
//! requantization is [`super::super::portable::requantize_i32`]'s own derivation.

#![allow(unsafe_code)]

use core::arch::asm;
use core::mem::MaybeUninit;

use crate::activation::{TANH_TABLE, TANH_TABLE_LEN};
use crate::kernels::portable::I8_CHUNK;

/// Joints per pass of [`dot_rows_w8`]: five accumulators are the even
/// registers `r0, r2, r4, r8, r10` (`VMLADAVA` takes only even ones; `r6`
/// is reserved), the five joint pointers and the weight pointer the odd
/// ones and `r12`, and `LR` counts the loop: all twelve registers inline
/// assembly may use. `J = 25` is five passes.
const JOINTS_W8: usize = 5;

/// `sums[r] = Σₖ w[k] · x[r][k]` (the `i32` chunk sum modulo `2³²`) for
/// `r < min(rows of x, sums.len())`, with `x` `[rows, d]` row-major and
/// `d = w.len()`: [`super::super::portable::dot_rows_w8_i32`] with five joints per pass,
/// each vector of eight widened weights (`VLDRH`) shared by five `VLDRH`s
/// of activations and five `VMLADAVA`s: 12 instructions per 40 MACs with
/// the loop. Left-over joints (`rows mod 5`) take one at a time.
///
/// Returns `false`, having written nothing, unless `1 ≤ d ≤ 256`.
pub(super) fn dot_rows_w8(w: &[i16], x: &[i16], sums: &mut [i32]) -> bool {
    let d = w.len();
    if d == 0 || d > I8_CHUNK {
        return false;
    }
    let rows = (x.len() / d).min(sums.len());
    let (Some(x), Some(sums)) = (x.get(..rows * d), sums.get_mut(..rows)) else {
        return false;
    };
    let mut x5 = x.chunks_exact(JOINTS_W8 * d);
    let mut s5 = sums.chunks_exact_mut(JOINTS_W8);
    for (xs, ss) in (&mut x5).zip(&mut s5) {
        ss.copy_from_slice(&dot5_w8(w, xs));
    }
    for (xr, s) in x5.remainder().chunks_exact(d).zip(s5.into_remainder()) {
        *s = dot1_w8(w, xr);
    }
    true
}

/// Five `i32` dot products of `w` (`d ≥ 1` words) with the five rows of
/// `xs` (`5 · d` words).
#[inline]
fn dot5_w8(w: &[i16], xs: &[i16]) -> [i32; JOINTS_W8] {
    let d = w.len();
    if d == 0 || xs.len() != JOINTS_W8 * d {
        return [0; JOINTS_W8];
    }
    let (a0, a1, a2, a3, a4): (i32, i32, i32, i32, i32);
    let x0 = xs.as_ptr();
    // SAFETY: the loop runs ⌈d / 8⌉ ≥ 1 times, tail-predicated to `d`
    // lanes: `r12` reads the `d` i16 of `w`, `r1`, `r3`, `r5`, `r9`, `r11`
    // the `d` i16 of row 0 to 4 of `xs` (at `x0 + k · d`, inside the
    // checked `5 · d`). Registers: see `JOINTS_W8`; `r0` brings the count
    // to `DLSTP` and is then zeroed as the first accumulator.
    unsafe {
        asm!(
            "dlstp.16 lr, r0",
            "movs r0, #0",
            "movs r2, #0",
            "movs r4, #0",
            "mov.w r8, #0",
            "mov.w r10, #0",
            "2:",
            "vldrh.u16 q0, [r12], #16",
            "vldrh.u16 q1, [r1], #16",
            "vmladava.s16 r0, q0, q1",
            "vldrh.u16 q2, [r3], #16",
            "vmladava.s16 r2, q0, q2",
            "vldrh.u16 q3, [r5], #16",
            "vmladava.s16 r4, q0, q3",
            "vldrh.u16 q1, [r9], #16",
            "vmladava.s16 r8, q0, q1",
            "vldrh.u16 q2, [r11], #16",
            "vmladava.s16 r10, q0, q2",
            "letp lr, 2b",
            inout("r0") d => a0,
            inout("r1") x0 => _,
            out("r2") a1,
            inout("r3") x0.add(d) => _,
            out("r4") a2,
            inout("r5") x0.add(2 * d) => _,
            out("r8") a3,
            inout("r9") x0.add(3 * d) => _,
            out("r10") a4,
            inout("r11") x0.add(4 * d) => _,
            inout("r12") w.as_ptr() => _,
            out("lr") _,
            out("q0") _,
            out("q1") _,
            out("q2") _,
            out("q3") _,
            options(nostack, readonly),
        );
    }
    [a0, a1, a2, a3, a4]
}

/// One `i32` dot product of `w` (`d ≥ 1` words) with `x0` (`d` words).
#[inline]
fn dot1_w8(w: &[i16], x0: &[i16]) -> i32 {
    let d = w.len();
    if d == 0 || x0.len() != d {
        return 0;
    }
    let a0: i32;
    // SAFETY: as in `dot5_w8`, with one activation row.
    unsafe {
        asm!(
            "dlstp.16 lr, r0",
            "movs r0, #0",
            "2:",
            "vldrh.u16 q0, [r12], #16",
            "vldrh.u16 q1, [r1], #16",
            "vmladava.s16 r0, q0, q1",
            "letp lr, 2b",
            inout("r0") d => a0,
            inout("r1") x0.as_ptr() => _,
            inout("r12") w.as_ptr() => _,
            out("lr") _,
            out("q0") _,
            out("q1") _,
            options(nostack, readonly),
        );
    }
    a0
}

/// `out[k · stride] = clamp(⌊((sums[k] + b) · m + 2^(s−1)) / 2^s⌋, lo,
/// 32767)` for `k < sums.len()`, `lo = 0` with `relu` and `-32768`
/// otherwise: [`super::super::portable::requantize_i32`] four sums per vector.
///
/// With `h = s − 32`: for `h = 0` the value is `VRMULH(v, m)` (the high
/// word of `v · m + 2³¹`); for `h ≥ 1`, `2^(s−1)` is a multiple of `2³²`,
/// so the value is `⌊(⌊v · m / 2³²⌋ + 2^(h−1)) / 2^h⌋`: `VMULH` (the high
/// word, floored), then `VRSHL` by `−h` (a rounding right shift, computed
/// without overflow). `v = sums[k] + b` is `VQADD`: if any lane saturates
/// (the sum does not fit `i32`, where the portable code takes the exact
/// `i64` path), `FPSCR.QC` is set and the function returns `false`; the
/// outputs it wrote are then wrong and the caller must requantize them all
/// again. The 16-bit results are scattered to `out` with one `VSTRH`
/// (offsets `0, 1, 2, 3` strides) per vector.
///
/// Returns `false`, having written nothing, unless `s` is in `32 ..= 62`,
/// `sums` is non-empty, `stride ≥ 1` and `out` holds position
/// `(sums.len() − 1) · stride`.
pub(super) fn requantize_i32(
    sums: &[i32],
    b: i32,
    m: i32,
    s: u32,
    relu: bool,
    out: &mut [i16],
    stride: usize,
) -> bool {
    let n = sums.len();
    if !(32..=62).contains(&s) || n == 0 || stride == 0 {
        return false;
    }
    let Some(last) = (n - 1).checked_mul(stride) else {
        return false;
    };
    if last >= out.len() {
        return false;
    }
    // Byte offsets of the four lanes' outputs, and the step per vector.
    let Some(step) = stride.checked_mul(8) else {
        return false;
    };
    let Ok(st) = u32::try_from(2 * stride) else {
        return false;
    };
    let offsets: [u32; 4] = [0, st, 2 * st, 3 * st];
    let lo: i32 = if relu { 0 } else { i32::from(i16::MIN) };
    let neg_h = -((s - 32) as i32);
    let qc: u32;
    macro_rules! requant_loop {
        ($mul:literal) => {
            // SAFETY: the loop runs ⌈n / 4⌉ ≥ 1 times, tail-predicated to
            // `n` lanes: `{sp}` reads the `n` i32 of `sums`; lane `i` of
            // iteration `t` stores one i16 at `out + (4t + i) · stride`,
            // for `4t + i < n` only, so at most at position `(n − 1) ·
            // stride < out.len()` (checked above). `{op}` reads the four
            // offsets of the local array. `r0` brings `n` to `DLSTP`.
            unsafe {
                asm!(
                    "vmrs {t}, fpscr",
                    "bic {t}, {t}, #0x08000000",
                    "vmsr fpscr, {t}",
                    "vldrw.u32 q4, [{op}]",
                    "vdup.32 q5, {m}",
                    "vdup.32 q6, {lo}",
                    "movw {t}, #32767",
                    "vdup.32 q7, {t}",
                    "dlstp.32 lr, r0",
                    "2:",
                    "vldrw.u32 q0, [{sp}], #16",
                    "vqadd.s32 q0, q0, {b}",
                    concat!($mul, ".s32 q0, q0, q5"),
                    "vrshl.s32 q0, {nh}",
                    "vmax.s32 q0, q0, q6",
                    "vmin.s32 q0, q0, q7",
                    "vstrh.32 q0, [{o}, q4]",
                    "add {o}, {o}, {step}",
                    "letp lr, 2b",
                    "vmrs {t}, fpscr",
                    inout("r0") n => _,
                    sp = inout(reg) sums.as_ptr() => _,
                    o = inout(reg) out.as_mut_ptr() => _,
                    op = in(reg) offsets.as_ptr(),
                    step = in(reg) step,
                    b = in(reg) b,
                    m = in(reg) m,
                    lo = in(reg) lo,
                    nh = in(reg) neg_h,
                    t = out(reg) qc,
                    out("lr") _,
                    out("q0") _,
                    out("q4") _,
                    out("q5") _,
                    out("q6") _,
                    out("q7") _,
                    options(nostack),
                );
            }
        };
    }
    if s == 32 {
        requant_loop!("vrmulh");
    } else {
        requant_loop!("vmulh");
    }
    qc & 0x0800_0000 == 0
}

/// Joints per pass of [`dot_rows_w16_i32`]: three 64-bit accumulators in
/// the register pairs `r0:r1`, `r2:r3`, `r4:r5` (`VMLALDAVA` takes an even
/// low and an odd high register), the weight and three joint pointers in
/// `r8` to `r11`, the count in `r12`, `LR` for the loop.
const JOINTS_W16: usize = 3;

/// `sums[r] = Σₖ w[k] · x[r][k]` for any `i16` weights, for `r <
/// min(rows of x, sums.len())`, `x` `[rows, d]`, `d = w.len()`: the exact
/// `i64` sums of [`super::super::portable::dot_rows_w16`] (`VMLALDAVA`, eight 16 × 16
/// products into a 64-bit accumulator modulo `2⁶⁴`), returned as `i32`
/// when every one of them fits: for `d ≤ 32` with the row held in
/// registers ([`short_rows_w16_i32`]), otherwise three joints per pass
/// sharing each `VLDRH` of weights.
///
/// Returns `false` unless `d ≥ 1` and every sum fits `i32` (otherwise
/// `sums` holds nothing useful: the caller takes the `i64` path).
pub(super) fn dot_rows_w16_i32(w: &[i16], x: &[i16], sums: &mut [i32]) -> bool {
    let d = w.len();
    if d == 0 {
        return false;
    }
    let rows = (x.len() / d).min(sums.len());
    let (Some(x), Some(sums)) = (x.get(..rows * d), sums.get_mut(..rows)) else {
        return false;
    };
    let narrow = |v: i64, s: &mut i32| -> bool {
        *s = v as i32;
        i64::from(v as i32) == v
    };
    if d <= SHORT_W16 {
        return short_rows_w16_i32(w, x, sums);
    }
    let mut x3 = x.chunks_exact(JOINTS_W16 * d);
    let mut s3 = sums.chunks_exact_mut(JOINTS_W16);
    let mut fits = true;
    for (xs, ss) in (&mut x3).zip(&mut s3) {
        for (s, v) in ss.iter_mut().zip(dot3_w16(w, xs)) {
            fits &= narrow(v, s);
        }
    }
    for (xr, s) in x3.remainder().chunks_exact(d).zip(s3.into_remainder()) {
        fits &= narrow(dot1_w16(w, xr), s);
    }
    fits
}

/// Inputs up to which [`dot_rows_w16_i32`] keeps the whole weight row in
/// vector registers ([`short_rows_w16_i32`]): four vectors.
const SHORT_W16: usize = 32;

/// One joint of [`short_rows_w16_i32`] with `K` weight vectors in
/// `q0 .. qK`: `K` loads of the joint's inputs (at `r2`, the vectors past
/// `d` meet zero weights), `VMLALDAV` + `VMLALDAVA`s into `r1:r0`, the
/// `i32` test folded into `r5` (`r1 ^ (r0 >> 31)` is 0 iff the sum fits),
/// the low word stored, the next joint.
macro_rules! short_w16 {
    ($($load:literal, $mac:literal),+) => {
        concat!(
            "2:\n",
            $($load, "\n",)+
            $($mac, "\n",)+
            "add r2, r2, r3\n",
            "eor r1, r1, r0, asr #31\n",
            "orr r5, r5, r1\n",
            "str r0, [r4], #4\n",
            "le lr, 2b\n",
        )
    };
}

/// [`dot_rows_w16_i32`] for `1 ≤ d ≤ 32` inputs (the G-GRUs' `x_*`
/// layers, `d = 10` and `25`): the weight row, zero-padded to `8 · K`
/// words (`K = ⌈d / 8⌉`), stays in `K` vector registers, and each joint
/// costs `K` `VLDRH`, `K` multiply-accumulates and five instructions for
/// the `i32` test, the store and the loop (9 for `d = 10`, 13 for `d =
/// 25`). A joint's last vector reads up to `8 · K − d` inputs of the next
/// row (multiplied by zero), so the joints whose `8 · K` words do not lie
/// inside `x` (the last one) take [`dot1_w16`].
fn short_rows_w16_i32(w: &[i16], x: &[i16], sums: &mut [i32]) -> bool {
    let d = w.len();
    let k = d.div_ceil(8);
    if d == 0 || k > SHORT_W16 / 8 {
        return false;
    }
    let rows = (x.len() / d).min(sums.len());
    let (Some(x), Some(sums)) = (x.get(..rows * d), sums.get_mut(..rows)) else {
        return false;
    };
    // The zero-padded copy of the row, written whole by the block below
    // (never read by Rust).
    let mut wp = MaybeUninit::<[i16; SHORT_W16]>::uninit();
    let wp = wp.as_mut_ptr().cast::<i16>();
    // Joints whose 8 · K words from the row start lie inside x.
    let fast = if x.len() >= 8 * k {
        ((x.len() - 8 * k) / d + 1).min(rows)
    } else {
        0
    };
    let mut flag: u32 = 0;
    if fast > 0 {
        macro_rules! run {
            ($($load:literal, $mac:literal),+) => {
                // SAFETY: four `VSTRH.16`s zero the `SHORT_W16` i16 of
                // the local `wp` (64 bytes, 2-byte aligned); the first loop copies the `d ≥ 1` i16 of `w`
                // (`r0`) into it (`r1`, `d ≤ SHORT_W16`), tail-predicated;
                // then `r8` reads the `SHORT_W16` words of `wp`. The second loop runs `fast ≥ 1` times; joint
                // `r < fast` reads `8 · K` i16 from `x + r · d`, which end
                // at `r · d + 8 · K ≤ x.len()` (the definition of `fast`),
                // and writes `sums[r]` (`fast ≤ rows ≤ sums.len()`).
                unsafe {
                    asm!(
                        "vmov.i32 q4, #0",
                        "vstrh.16 q4, [r8]",
                        "vstrh.16 q4, [r8, #16]",
                        "vstrh.16 q4, [r8, #32]",
                        "vstrh.16 q4, [r8, #48]",
                        "dlstp.16 lr, {d}",
                        "3:",
                        "vldrh.u16 q4, [r0], #16",
                        "vstrh.16 q4, [r1], #16",
                        "letp lr, 3b",
                        "vldrh.u16 q0, [r8]",
                        "vldrh.u16 q1, [r8, #16]",
                        "vldrh.u16 q2, [r8, #32]",
                        "vldrh.u16 q3, [r8, #48]",
                        "dls lr, {n}",
                        short_w16!($($load, $mac),+),
                        n = in(reg) fast,
                        d = in(reg) d,
                        in("r8") wp,
                        inout("r2") x.as_ptr() => _,
                        in("r3") 2 * d,
                        inout("r4") sums.as_mut_ptr() => _,
                        inout("r5") 0u32 => flag,
                        inout("r0") w.as_ptr() => _,
                        inout("r1") wp => _,
                        out("lr") _,
                        out("q0") _,
                        out("q1") _,
                        out("q2") _,
                        out("q3") _,
                        out("q4") _,
                        out("q5") _,
                        out("q6") _,
                        out("q7") _,
                        options(nostack),
                    );
                }
            };
        }
        match k {
            1 => run!("vldrh.u16 q4, [r2]", "vmlaldav.s16 r0, r1, q0, q4"),
            2 => run!(
                "vldrh.u16 q4, [r2]",
                "vmlaldav.s16 r0, r1, q0, q4",
                "vldrh.u16 q5, [r2, #16]",
                "vmlaldava.s16 r0, r1, q1, q5"
            ),
            3 => run!(
                "vldrh.u16 q4, [r2]",
                "vmlaldav.s16 r0, r1, q0, q4",
                "vldrh.u16 q5, [r2, #16]",
                "vmlaldava.s16 r0, r1, q1, q5",
                "vldrh.u16 q6, [r2, #32]",
                "vmlaldava.s16 r0, r1, q2, q6"
            ),
            _ => run!(
                "vldrh.u16 q4, [r2]",
                "vmlaldav.s16 r0, r1, q0, q4",
                "vldrh.u16 q5, [r2, #16]",
                "vmlaldava.s16 r0, r1, q1, q5",
                "vldrh.u16 q6, [r2, #32]",
                "vmlaldava.s16 r0, r1, q2, q6",
                "vldrh.u16 q7, [r2, #48]",
                "vmlaldava.s16 r0, r1, q3, q7"
            ),
        }
    }
    let mut fits = flag == 0;
    for (xr, s) in x.chunks_exact(d).zip(sums.iter_mut()).skip(fast) {
        let v = dot1_w16(w, xr);
        *s = v as i32;
        fits &= i64::from(v as i32) == v;
    }
    fits
}

/// The `i64` of a `VMLALDAVA` accumulator pair.
#[inline]
fn wide(lo: u32, hi: u32) -> i64 {
    ((u64::from(hi) << 32) | u64::from(lo)) as i64
}

/// Three exact `i64` dot products of `w` (`d ≥ 1` words) with the three
/// rows of `xs` (`3 · d` words).
#[inline]
fn dot3_w16(w: &[i16], xs: &[i16]) -> [i64; JOINTS_W16] {
    let d = w.len();
    if d == 0 || xs.len() != JOINTS_W16 * d {
        return [0; JOINTS_W16];
    }
    let (l0, h0, l1, h1, l2, h2): (u32, u32, u32, u32, u32, u32);
    let x0 = xs.as_ptr();
    // SAFETY: the loop runs ⌈d / 8⌉ ≥ 1 times, tail-predicated to `d`
    // lanes: `r8` reads the `d` i16 of `w`, `r9` to `r11` the `d` i16 of
    // rows 0 to 2 of `xs` (at `x0 + k · d`, inside the checked `3 · d`).
    unsafe {
        asm!(
            "dlstp.16 lr, r12",
            "movs r0, #0",
            "movs r1, #0",
            "movs r2, #0",
            "movs r3, #0",
            "movs r4, #0",
            "movs r5, #0",
            "2:",
            "vldrh.u16 q0, [r8], #16",
            "vldrh.u16 q1, [r9], #16",
            "vmlaldava.s16 r0, r1, q0, q1",
            "vldrh.u16 q2, [r10], #16",
            "vmlaldava.s16 r2, r3, q0, q2",
            "vldrh.u16 q3, [r11], #16",
            "vmlaldava.s16 r4, r5, q0, q3",
            "letp lr, 2b",
            out("r0") l0,
            out("r1") h0,
            out("r2") l1,
            out("r3") h1,
            out("r4") l2,
            out("r5") h2,
            inout("r8") w.as_ptr() => _,
            inout("r9") x0 => _,
            inout("r10") x0.add(d) => _,
            inout("r11") x0.add(2 * d) => _,
            in("r12") d,
            out("lr") _,
            out("q0") _,
            out("q1") _,
            out("q2") _,
            out("q3") _,
            options(nostack, readonly),
        );
    }
    [wide(l0, h0), wide(l1, h1), wide(l2, h2)]
}

/// One exact `i64` dot product of `w` (`d ≥ 1` words) with `x0` (`d`
/// words).
#[inline]
fn dot1_w16(w: &[i16], x0: &[i16]) -> i64 {
    let d = w.len();
    if d == 0 || x0.len() != d {
        return 0;
    }
    let (l0, h0): (u32, u32);
    // SAFETY: as in `dot3_w16`, with one activation row.
    unsafe {
        asm!(
            "dlstp.16 lr, r12",
            "movs r0, #0",
            "movs r1, #0",
            "2:",
            "vldrh.u16 q0, [r8], #16",
            "vldrh.u16 q1, [r9], #16",
            "vmlaldava.s16 r0, r1, q0, q1",
            "letp lr, 2b",
            out("r0") l0,
            out("r1") h0,
            inout("r8") w.as_ptr() => _,
            inout("r9") x0.as_ptr() => _,
            in("r12") d,
            out("lr") _,
            out("q0") _,
            out("q1") _,
            options(nostack, readonly),
        );
    }
    wide(l0, h0)
}

/// Channels of one [`adjacency_block16`] pass (four vectors of four `i32`).
pub(super) const ADJ_BLOCK: usize = 16;

/// Sixteen channels of one output row of the adjacency product:
/// `out[i] = sat16(round(Σⱼ a_row[j] · h[j · d + c0 + i] / 2^frac_bits))`
/// for `i < 16`, `j < a_row.len()`, each sum in 32 bits modulo `2³²`: the
/// portable `i32` path of [`super::super::portable::matmul_adjacency`] (which calls this
/// only for rows whose sums cannot overflow). Per joint one `LDRSH` of
/// `a`, four widening `VLDRH.S32` of the sixteen channels and four `VMLA`
/// (vector plus vector times scalar): 11 instructions per 16 MACs with the
/// loop. The rounding is `VRSHL` by `−frac_bits` (`⌊(v + 2^(f−1)) / 2^f⌋`
/// computed without overflow, the identity for `f = 0`), the saturation
/// `VQMOVNB`, the store one `VSTRH.32` per vector.
///
/// Returns `false`, having written nothing, unless `a_row` is non-empty,
/// `c0 + 16 ≤ d`, `h` holds row `a_row.len() − 1` up to channel `c0 + 15`
/// and `frac_bits ≤ 31`.
pub(super) fn adjacency_block16(
    a_row: &[i16],
    h: &[i16],
    d: usize,
    c0: usize,
    frac_bits: u32,
    out: &mut [i16; ADJ_BLOCK],
) -> bool {
    let n = a_row.len();
    if n == 0 || frac_bits > 31 {
        return false;
    }
    let Some(end) = c0.checked_add(ADJ_BLOCK) else {
        return false;
    };
    if end > d {
        return false;
    }
    let Some(last) = (n - 1).checked_mul(d).and_then(|v| v.checked_add(end)) else {
        return false;
    };
    let Some(hb) = h.get(c0..last) else {
        return false;
    };
    let Some(st) = d.checked_mul(2) else {
        return false;
    };
    let nf = -(frac_bits as i32);
    // SAFETY: the loop runs `n ≥ 1` times: `ap` reads the `n` i16 of
    // `a_row`, `r1` sixteen i16 at `hb + j · d` for `j < n`, the last
    // ending at `(n − 1) · d + 16 = hb.len()` (checked above); `r2` writes
    // the sixteen i16 of `out`. (The widening loads and narrowing stores
    // take only `r0` to `r7` as base.)
    unsafe {
        asm!(
            "vmov.i32 q0, #0",
            "vmov.i32 q1, #0",
            "vmov.i32 q2, #0",
            "vmov.i32 q3, #0",
            "dls lr, {n}",
            "2:",
            "ldrsh {a}, [{ap}], #2",
            "vldrh.s32 q4, [r1]",
            "vldrh.s32 q5, [r1, #8]",
            "vldrh.s32 q6, [r1, #16]",
            "vldrh.s32 q7, [r1, #24]",
            "vmla.i32 q0, q4, {a}",
            "vmla.i32 q1, q5, {a}",
            "vmla.i32 q2, q6, {a}",
            "vmla.i32 q3, q7, {a}",
            "add r1, r1, {st}",
            "le lr, 2b",
            "vrshl.s32 q0, {nf}",
            "vrshl.s32 q1, {nf}",
            "vrshl.s32 q2, {nf}",
            "vrshl.s32 q3, {nf}",
            "vqmovnb.s32 q0, q0",
            "vqmovnb.s32 q1, q1",
            "vqmovnb.s32 q2, q2",
            "vqmovnb.s32 q3, q3",
            "vstrh.32 q0, [r2]",
            "vstrh.32 q1, [r2, #8]",
            "vstrh.32 q2, [r2, #16]",
            "vstrh.32 q3, [r2, #24]",
            n = in(reg) n,
            ap = inout(reg) a_row.as_ptr() => _,
            inout("r1") hb.as_ptr() => _,
            st = in(reg) st,
            nf = in(reg) nf,
            in("r2") out.as_mut_ptr(),
            a = out(reg) _,
            out("lr") _,
            out("q0") _,
            out("q1") _,
            out("q2") _,
            out("q3") _,
            out("q4") _,
            out("q5") _,
            out("q6") _,
            out("q7") _,
            options(nostack),
        );
    }
    true
}

/// [`super::super::portable::unpack_i8_row`] for the whole groups of four: each `VLDRB.S16`
/// widens two packed groups (eight bytes, in the blob's order `w[4g],
/// w[4g+2], w[4g+1], w[4g+3]`) and one scattering `VSTRH.16` (halfword
/// offsets `0, 2, 1, 3, 4, 6, 5, 7`) puts them in natural order. Widens
/// the `4 · ⌊min(len) / 4⌋` weights of whole groups and returns that count
/// (0, having written nothing, if there is no whole group); the caller
/// widens the rest.
pub(super) fn unpack_i8_groups(packed: &[u8], out: &mut [i16]) -> usize {
    let n = packed.len().min(out.len()) / 4 * 4;
    if n == 0 {
        return 0;
    }
    // Byte offsets of the eight lanes' destinations.
    let offsets: [u16; 8] = [0, 4, 2, 6, 8, 12, 10, 14];
    // SAFETY: the loop runs ⌈n / 8⌉ ≥ 1 times, tail-predicated to `n`
    // lanes: `s` reads `n` bytes of `packed`; lane `i` of iteration `t`
    // (`8t + i < n`) writes one i16 at `out + 8t + p(i)`, where `p` permutes
    // each group of four within itself (`n` is a multiple of four), so below
    // `out + n` (checked above). `{op}` reads the local offsets.
    unsafe {
        asm!(
            "vldrh.u16 q1, [{op}]",
            "dlstp.16 lr, {n}",
            "2:",
            "vldrb.s16 q0, [{s}], #8",
            "vstrh.16 q0, [{o}, q1]",
            "add {o}, {o}, #16",
            "letp lr, 2b",
            n = in(reg) n,
            s = inout(reg) packed.as_ptr() => _,
            o = inout(reg) out.as_mut_ptr() => _,
            op = in(reg) offsets.as_ptr(),
            out("lr") _,
            out("q0") _,
            out("q1") _,
            options(nostack),
        );
    }
    n
}

/// [`super::super::portable::decode_i16_row`]: `out[k]` from bytes `2k, 2k + 1` of `bytes`
/// (little endian, the core's byte order), for `k < min(bytes.len() / 2,
/// out.len())`, sixteen bytes per `VLDRB`/`VSTRB` (no alignment needed).
/// Returns whether it did it (`false`, having written nothing, for an
/// empty row).
pub(super) fn decode_i16_row(bytes: &[u8], out: &mut [i16]) -> bool {
    let n = (bytes.len() / 2).min(out.len());
    if n == 0 {
        return false;
    }
    // SAFETY: the loop runs ⌈2n / 16⌉ ≥ 1 times, tail-predicated to `2n`
    // byte lanes: `s` reads `2n` bytes of `bytes`, `o` writes the `2n`
    // bytes of the first `n` i16 of `out` (lengths checked above).
    unsafe {
        asm!(
            "dlstp.8 lr, {n}",
            "2:",
            "vldrb.u8 q0, [{s}], #16",
            "vstrb.8 q0, [{o}], #16",
            "letp lr, 2b",
            n = in(reg) 2 * n,
            s = inout(reg) bytes.as_ptr() => _,
            o = inout(reg) out.as_mut_ptr() => _,
            out("lr") _,
            out("q0") _,
            options(nostack),
        );
    }
    true
}

/// [`crate::activation::TANH_TABLE`] with its last entry repeated once, so
/// that the interpolation's second gather stays inside the table for the
/// saturated inputs too (where both gathers read entry 224 and the
/// fraction is 0).
static TANH_PADDED: [u16; TANH_TABLE_LEN + 1] = {
    let mut t = [0u16; TANH_TABLE_LEN + 1];
    let mut i = 0;
    while i < TANH_TABLE_LEN {
        t[i] = TANH_TABLE[i];
        i += 1;
    }
    t[TANH_TABLE_LEN] = TANH_TABLE[TANH_TABLE_LEN - 1];
    t
};

/// The segment of `crate::activation`'s interpolation by `y >> 13` (`y`
/// the magnitude in Q3.12, at most `2¹⁶`): the right shift to the knot
/// index (negative: `VSHL` by it), the left shift that leaves the knot's
/// `s` fraction bits at the top of the word (so that `>> 23` is the
/// fraction in 1/512), and the index offset. Segments `[0, 2)`, `[2, 4)`,
/// `[4, 8)` (steps `2⁻⁶`, `2⁻⁷`, `2⁻⁹`: `i = (y >> s) + offset`, the
/// `z`-relative forms of `interp_q25` rewritten), then `y ≥ 8` (`y >> 31
/// = 0`, index 224, fraction 0: the saturated entry).
static SEG_RIGHT: [i32; 9] = [-6, -7, -9, -9, -31, -31, -31, -31, -31];
static SEG_LEFT: [u32; 9] = [26, 25, 23, 23, 0, 0, 0, 0, 0];
static SEG_OFFSET: [u32; 9] = [0, 64, 160, 160, 224, 224, 224, 224, 224];

/// The vector form of `crate::activation`'s `interp_q25` for four `y` in
/// `q1` (`0 ≤ y ≤ 2¹⁶`), leaving `tanh(y) · 2²⁵` in `q6`; uses `q2` to
/// `q5`. Registers: `r8` the padded table, `r9` the table plus one entry,
/// `r10`, `r11`, `r12` the segment arrays.
macro_rules! interp_q25 {
    () => {
        concat!(
            "vshr.u32 q2, q1, #13\n",
            "vldrw.u32 q3, [r10, q2, uxtw #2]\n",
            "vldrw.u32 q4, [r11, q2, uxtw #2]\n",
            "vldrw.u32 q5, [r12, q2, uxtw #2]\n",
            "vshl.u32 q3, q1, q3\n",
            "vadd.i32 q3, q3, q5\n",
            "vshl.u32 q4, q1, q4\n",
            "vshr.u32 q4, q4, #23\n",
            "vldrh.u32 q5, [r8, q3, uxtw #1]\n",
            "vldrh.u32 q6, [r9, q3, uxtw #1]\n",
            "vsub.i32 q6, q6, q5\n",
            "vmul.i32 q6, q6, q4\n",
            "vshl.i32 q5, q5, #9\n",
            "vadd.i32 q6, q6, q5\n",
        )
    };
}

/// `a[i] = sigmoid_q11(a[i].saturating_add(b[i]))` for `i < min(a.len(),
/// b.len())` ([`crate::activation::sigmoid_q11`]), four per vector: the
/// saturating sum (`VADD` + `VQMOVNB` + `VMOVLB`), `y = |x|`, the knot
/// index and fraction from the segment arrays (three `VLDRW` gathers by
/// `y >> 13`), the two table entries (two `VLDRH` gathers), the linear
/// interpolation, `2²⁵ ± v` by the sign, `VRSHR #11` and `VQMOVNB` (the
/// clamp to 32767; the value is not negative). Returns `false`, having
/// written nothing, if there is nothing to do.
pub(super) fn sigmoid_add_q11(a: &mut [i16], b: &[i16]) -> bool {
    let n = a.len().min(b.len());
    if n == 0 {
        return false;
    }
    let t = TANH_PADDED.as_ptr();
    // SAFETY: the loop runs ⌈n / 4⌉ ≥ 1 times, tail-predicated to `n`
    // lanes: `r0` reads and then writes the `n` i16 of `a`, `r1` reads `n`
    // i16 of `b` (lengths checked above). The gathers read the segment
    // arrays at `y >> 13 ≤ 8` (`y ≤ 32768`) and the padded table at knot
    // indices `i, i + 1 ≤ 225` (`i ≤ 223` below `y = 32768`, 224 above):
    // all inside those statics.
    unsafe {
        asm!(
            "dlstp.32 lr, {n}",
            "2:",
            "vldrh.s32 q0, [r0]",
            "vldrh.s32 q1, [r1], #8",
            "vadd.i32 q0, q0, q1",
            "vqmovnb.s32 q0, q0",
            "vmovlb.s16 q0, q0",
            "vabs.s32 q1, q0",
            interp_q25!(),
            "vshr.s32 q2, q0, #31",
            "veor q6, q6, q2",
            "vsub.i32 q6, q6, q2",
            "vadd.i32 q6, q6, {two25}",
            "vrshr.s32 q6, q6, #11",
            "vqmovnb.s32 q6, q6",
            "vstrh.32 q6, [r0], #8",
            "letp lr, 2b",
            n = in(reg) n,
            two25 = in(reg) 1i32 << 25,
            inout("r0") a.as_mut_ptr() => _,
            inout("r1") b.as_ptr() => _,
            in("r8") t,
            in("r9") t.add(1),
            in("r10") SEG_RIGHT.as_ptr(),
            in("r11") SEG_LEFT.as_ptr(),
            in("r12") SEG_OFFSET.as_ptr(),
            out("lr") _,
            out("q0") _,
            out("q1") _,
            out("q2") _,
            out("q3") _,
            out("q4") _,
            out("q5") _,
            out("q6") _,
            options(nostack),
        );
    }
    true
}

/// The candidate gate of a G-GRU step: `c[i] = tanh_q11(sat16(x[i] +
/// round(r[i] · c[i] / 2¹⁵)))` for `i < min(c.len(), x.len(), r.len())`
/// ([`crate::activation::tanh_q11`], the rounding half up): `VMUL` and
/// `VRSHR #15` (exact in `i32`: `|r · c| ≤ 2³⁰`), the saturating sum,
/// `y = 2 · |x|`, the interpolation of [`sigmoid_add_q11`], `VRSHR #10`,
/// the clamp to 32767 and the sign. Returns `false`, having written
/// nothing, if there is nothing to do.
pub(super) fn tanh_gate_q11(c: &mut [i16], x: &[i16], r: &[i16]) -> bool {
    let n = c.len().min(x.len()).min(r.len());
    if n == 0 {
        return false;
    }
    let t = TANH_PADDED.as_ptr();
    // SAFETY: as in `sigmoid_add_q11`: `r0` reads and writes the `n` i16
    // of `c`, `r1`, `r2` read `n` i16 of `r`, `x`; `y = 2 · |x| ≤ 65536`,
    // so the segment index is at most 8 and the knot index at most 224.
    unsafe {
        asm!(
            "dlstp.32 lr, {n}",
            "2:",
            "vldrh.s32 q0, [r0]",
            "vldrh.s32 q1, [r1], #8",
            "vmul.i32 q0, q0, q1",
            "vrshr.s32 q0, q0, #15",
            "vldrh.s32 q1, [r2], #8",
            "vadd.i32 q0, q0, q1",
            "vqmovnb.s32 q0, q0",
            "vmovlb.s16 q0, q0",
            "vabs.s32 q1, q0",
            "vshl.i32 q1, q1, #1",
            interp_q25!(),
            "vrshr.s32 q6, q6, #10",
            "vqmovnb.s32 q6, q6",
            "vmovlb.s16 q6, q6",
            "vshr.s32 q2, q0, #31",
            "veor q6, q6, q2",
            "vsub.i32 q6, q6, q2",
            "vstrh.32 q6, [r0], #8",
            "letp lr, 2b",
            n = in(reg) n,
            inout("r0") c.as_mut_ptr() => _,
            inout("r1") r.as_ptr() => _,
            inout("r2") x.as_ptr() => _,
            in("r8") t,
            in("r9") t.add(1),
            in("r10") SEG_RIGHT.as_ptr(),
            in("r11") SEG_LEFT.as_ptr(),
            in("r12") SEG_OFFSET.as_ptr(),
            out("lr") _,
            out("q0") _,
            out("q1") _,
            out("q2") _,
            out("q3") _,
            out("q4") _,
            out("q5") _,
            out("q6") _,
            options(nostack),
        );
    }
    true
}

/// [`adjacency_block16`] for the rows whose sums may not fit `i32` (the
/// portable code's `i64` path): each entry is split as `a = 256 · a_h +
/// a_l` (`a_h = a >> 8` in `[-128, 127]`, `a_l = a & 255`), and `S_h =
/// Σⱼ a_h · h`, `S_l = Σⱼ a_l · h` are exact in `i32` lanes for up to 256
/// joints (`|a_h · h| ≤ 2²²`, `|a_l · h| < 2²³`). The exact sum is `256 ·
/// X + (S_l mod 256)` with `X = S_h + ⌊S_l / 256⌋`, so for `frac_bits = f ≥
/// 9` the rounded quotient `⌊(sum + 2^(f−1)) / 2^f⌋` is `⌊(X + 2^(f−9)) /
/// 2^(f−8)⌋` (the dropped `S_l mod 256` is below one unit of `X`): `VRSHL`
/// of `X` by `8 − f`, then `VQMOVNB` and the store, eight channels per
/// pass (per joint one `LDRSH`, the split, two `VLDRH.S32` and four
/// `VMLA`).
///
/// Returns `false`, having written nothing, unless `1 ≤ a_row.len() ≤
/// 256`, `9 ≤ frac_bits ≤ 39`, `c0 + 16 ≤ d` and `h` holds row
/// `a_row.len() − 1` up to channel `c0 + 15`.
pub(super) fn adjacency_block16_wide(
    a_row: &[i16],
    h: &[i16],
    d: usize,
    c0: usize,
    frac_bits: u32,
    out: &mut [i16; ADJ_BLOCK],
) -> bool {
    let n = a_row.len();
    if n == 0 || n > 256 || !(9..=39).contains(&frac_bits) {
        return false;
    }
    let Some(end) = c0.checked_add(ADJ_BLOCK) else {
        return false;
    };
    if end > d {
        return false;
    }
    let Some(last) = (n - 1).checked_mul(d).and_then(|v| v.checked_add(end)) else {
        return false;
    };
    let Some(hb) = h.get(c0..last) else {
        return false;
    };
    let Some(st) = d.checked_mul(2) else {
        return false;
    };
    let nf = 8 - frac_bits as i32;
    for (half, o) in out.chunks_exact_mut(ADJ_BLOCK / 2).enumerate() {
        let Some(hh) = hb.get(half * ADJ_BLOCK / 2..) else {
            return false;
        };
        // SAFETY: the loop runs `n ≥ 1` times: `ap` reads the `n` i16 of
        // `a_row`, `r1` eight i16 at `hh + j · d` for `j < n`, the last
        // ending at `(n − 1) · d + 8 ≤ hh.len()` (`hh` is `hb` from channel
        // 0 or 8 of the block, `hb.len() = (n − 1) · d + 16`); `r2` writes
        // the eight i16 of `o`.
        unsafe {
            asm!(
                "vmov.i32 q0, #0",
                "vmov.i32 q1, #0",
                "vmov.i32 q2, #0",
                "vmov.i32 q3, #0",
                "dls lr, {n}",
                "2:",
                "ldrsh {a}, [{ap}], #2",
                "vldrh.s32 q4, [r1]",
                "vldrh.s32 q5, [r1, #8]",
                "asr {ah}, {a}, #8",
                "and {a}, {a}, #255",
                "vmla.i32 q0, q4, {ah}",
                "vmla.i32 q1, q5, {ah}",
                "vmla.i32 q2, q4, {a}",
                "vmla.i32 q3, q5, {a}",
                "add r1, r1, {st}",
                "le lr, 2b",
                "vshr.s32 q2, q2, #8",
                "vshr.s32 q3, q3, #8",
                "vadd.i32 q0, q0, q2",
                "vadd.i32 q1, q1, q3",
                "vrshl.s32 q0, {nf}",
                "vrshl.s32 q1, {nf}",
                "vqmovnb.s32 q0, q0",
                "vqmovnb.s32 q1, q1",
                "vstrh.32 q0, [r2]",
                "vstrh.32 q1, [r2, #8]",
                n = in(reg) n,
                ap = inout(reg) a_row.as_ptr() => _,
                inout("r1") hh.as_ptr() => _,
                st = in(reg) st,
                nf = in(reg) nf,
                in("r2") o.as_mut_ptr(),
                a = out(reg) _,
                ah = out(reg) _,
                out("lr") _,
                out("q0") _,
                out("q1") _,
                out("q2") _,
                out("q3") _,
                out("q4") _,
                out("q5") _,
                options(nostack),
            );
        }
    }
    true
}

/// The G-GRU state update `h[i] = sat16(round((8 · u · h + (32768 − u) ·
/// c) / 2¹⁸))` (rounding half up) for `i < min(h.len(), u.len(),
/// c.len())`, four lanes per vector, in `i32` although the sum needs 34
/// bits: with `q = 8h − c = 2⁹ · q_h + q_l` (`q_h = q >> 9`, `0 ≤ q_l <
/// 2⁹`) the sum plus the rounding half is `2⁹ · u · q_h + A`, `A = u ·
/// q_l + 2¹⁵ · c + 2¹⁷`, so the result is `(u · q_h + (A >> 9)) >> 9`
/// (floor divisions compose), every term within `±2³¹` for any `i16`
/// inputs. Returns `false`, having written nothing, if there is nothing
/// to do.
pub(super) fn state_update_q15(h: &mut [i16], u: &[i16], c: &[i16]) -> bool {
    let n = h.len().min(u.len()).min(c.len());
    if n == 0 {
        return false;
    }
    // SAFETY: the loop runs ⌈n / 4⌉ ≥ 1 times, tail-predicated to `n`
    // lanes: `r0` reads and then writes the `n` i16 of `h`, `r1`, `r2`
    // read `n` i16 of `u`, `c` (lengths checked above).
    unsafe {
        asm!(
            "dlstp.32 lr, {n}",
            "2:",
            "vldrh.s32 q0, [r0]",
            "vldrh.s32 q1, [r1], #8",
            "vldrh.s32 q2, [r2], #8",
            "vshl.i32 q0, q0, #3",
            "vsub.i32 q0, q0, q2",
            "vshr.s32 q3, q0, #9",
            "vshl.i32 q4, q3, #9",
            "vsub.i32 q0, q0, q4",
            "vmul.i32 q0, q0, q1",
            "vshl.i32 q2, q2, #15",
            "vadd.i32 q0, q0, q2",
            "vadd.i32 q0, q0, {half}",
            "vshr.s32 q0, q0, #9",
            "vmul.i32 q3, q3, q1",
            "vadd.i32 q0, q0, q3",
            "vshr.s32 q0, q0, #9",
            "vqmovnb.s32 q0, q0",
            "vstrh.32 q0, [r0], #8",
            "letp lr, 2b",
            n = in(reg) n,
            half = in(reg) 1i32 << 17,
            inout("r0") h.as_mut_ptr() => _,
            inout("r1") u.as_ptr() => _,
            inout("r2") c.as_ptr() => _,
            out("lr") _,
            out("q0") _,
            out("q1") _,
            out("q2") _,
            out("q3") _,
            out("q4") _,
            options(nostack),
        );
    }
    true
}
