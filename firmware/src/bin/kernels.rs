//! On-target test of the runtime's integer kernels: on Cortex-M4/M7 the
//! dispatching kernels (`dot_rows_w8_i32`, `dot_rows_w16`, `unpack_i8_row`)
//! run the `SMLAD`/`SMLALD`/`SXTB16` assembly where its preconditions hold
//! and the portable code elsewhere, on the Cortex-M55 the MVE assembly
//! (`dot_rows_w8_i32`, `dot_rows_w16_i32`, `requantize_i32`,
//! `unpack_i8_row`, `decode_i16_row`, `matmul_adjacency`); here both are held to a plain `i64`
//! reference on seeded random shapes: lengths around the unrolling
//! boundaries and above the 256-term chunk, 0 to 30 rows, and slices
//! starting at odd `i16` / byte offsets (the unaligned fall-backs).
//! The G-GRU gates (`gate_sigmoid`, `gate_tanh`, `gru_update`: on M4/M7
//! the assembly of `kernels/cortex_m/gates.rs`) are held to the portable
//! activations on every input of each activation (`gates`).
//! Exit 0 if every case matches, 1 at the first mismatch (printed).
#![no_std]
#![no_main]

use cortex_m_rt::entry;
use interaug_firmware::board::{exit, write0};
use interaug_runtime::activation::{sigmoid_q11, tanh_q11};
use interaug_runtime::fixed::{saturate_i16, Requant};
use interaug_runtime::kernels::parts::{
    decode_i16_row, dot2_rows_w8_i32, dot_rows_w16, dot_rows_w16_i32, dot_rows_w8, dot_rows_w8_i32,
    pair_requant_w16, pair_requant_w8, pairs_requant_w16, pairs_requant_w8, requantize_i32,
    sigmoid_add_q11, state_update_q15, tanh_gate_q11, unpack_i8_rows2, FastRequant, WideRequant,
    PAIRS_MAX,
};
use interaug_runtime::kernels::{
    gate_sigmoid, gate_tanh, gru_update, matmul_adjacency, pack_i8_row, unpack_i8_row, I8_CHUNK,
};
use interaug_runtime::sampler::{mix, GAMMA};

const MAX_D: usize = 300;
/// Cases per kernel (about 10 s of QEMU time in all).
const DOTS: usize = 6000;
const UNPACKS: usize = 3000;
const PAIRS: usize = 3000;
const ADJACENCIES: usize = 600;
const REQUANTS: usize = 3000;
/// 768 exhaustive (256 inputs each, three kinds) and the rest random.
const GATES: usize = 1800;
const FUSED: usize = 3000;
/// Cases of the batched fused kernels (1 to `PAIRS_MAX + 2` pairs each).
const BATCHES: usize = 600;
const UPDATES: usize = 2000;
const MAX_ROWS: usize = 30;

static mut X: [i16; MAX_D * MAX_ROWS + 2] = [0; MAX_D * MAX_ROWS + 2];

/// The project's test stream (SplitMix64, stepped with the sampler's
/// `GAMMA` and `mix` like the runtime's and the host tests' streams).
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(GAMMA);
        mix(self.0)
    }
    fn below(&mut self, n: u64) -> usize {
        (self.next() % n.max(1)) as usize
    }
    fn i16(&mut self) -> i16 {
        (self.next() >> 48) as u16 as i16
    }
    fn i8(&mut self) -> i8 {
        (self.next() >> 56) as u8 as i8
    }
}

/// A length near the kernels' boundaries (multiples of 4 and 16, the
/// 256-term chunk) or anywhere up to `MAX_D`.
fn length(rng: &mut Rng) -> usize {
    const EDGES: [usize; 14] = [0, 1, 3, 4, 5, 15, 16, 17, 25, 64, 255, 256, 257, MAX_D];
    if rng.below(2) == 0 {
        EDGES[rng.below(EDGES.len() as u64)]
    } else {
        rng.below(MAX_D as u64 + 1)
    }
}

/// The reference: `Σₖ w[k] · x[k]` in `i64`.
fn exact<W: Copy + Into<i64>>(w: &[W], x: &[i16]) -> i64 {
    w.iter()
        .zip(x)
        .fold(0, |a, (&p, &q)| a + p.into() * i64::from(q))
}

/// Writes `n` in decimal.
fn write_count(mut n: usize) {
    let mut buf = [0u8; 21];
    let mut i = 19;
    loop {
        buf[i] = b'0' + (n % 10) as u8;
        n /= 10;
        if n == 0 {
            break;
        }
        i -= 1;
    }
    match core::ffi::CStr::from_bytes_until_nul(&buf[i..]) {
        Ok(s) => write0(s),
        Err(_) => write0(c"?"),
    }
}

/// The adjacency product at its kernels' edges (Cortex-M4/M7: eight
/// channels per pass for d = 64, 128, 256 with the accumulators started at
/// the rounding constant where `Σ|a| · 2¹⁵ + 2^(f − 1) < 2³¹`, the
/// five-instruction rounding otherwise, the split wide rows for `Σ|a| ≥
/// 2¹⁶`; four channels for other multiples of 4; portable code else):
/// every frac 0 to 40, J = 2, 3, 24, 25, d = 64, 256, 128, 72, 66, rows of
/// `a` with `Σ|a|` just below `2¹⁶` (both sides of the rounding-init bound)
/// or wide, all-maximum values of both signs (the sums at their bounds,
/// saturating both ways), random ones, aligned and unaligned `h`/`out`.
/// Returns the number of cases.
fn adjacency_edges(xbuf: &mut [i16], rng: &mut Rng) -> usize {
    let mut a = [0i16; 25 * 25];
    let mut out = [0i16; 25 * 256 + 2];
    let mut cases = 0;
    for (jd, &(j, d)) in [
        (25, 256),
        (25, 64),
        (24, 64),
        (3, 256),
        (2, 64),
        (25, 128),
        (3, 72),
        (2, 66),
    ]
    .iter()
    .enumerate()
    {
        for pattern in 0..8 {
            for frac in 0..=40u32 {
                // The big shapes take every other frac for the random patterns.
                if j * d > 4096 && pattern >= 6 && frac % 2 == 1 {
                    continue;
                }
                // Row i of a: pattern-dependent magnitude, signs per row.
                for i in 0..j {
                    let row = &mut a[i * j..(i + 1) * j];
                    let neg = (i + pattern) % 2 == 1;
                    match pattern {
                        // Σ|a| = 65535 (the largest narrow row), one sign.
                        0 | 1 => {
                            let each = (65535 / j) as i16;
                            for v in row.iter_mut() {
                                *v = each;
                            }
                            row[0] += (65535 % j) as i16;
                        }
                        // Σ|a| = 65536 (the smallest wide row, for j ≥ 2).
                        2 => {
                            let each = (65536 / j) as i16;
                            for v in row.iter_mut() {
                                *v = each;
                            }
                            row[0] += (65536 % j) as i16;
                        }
                        // All i16::MIN or i16::MAX (wide).
                        3 => {
                            for v in row.iter_mut() {
                                *v = if neg { i16::MIN } else { i16::MAX };
                            }
                        }
                        // Σ|a| near 2¹⁶ − 2¹⁵ ± a little: the bound for frac = 16.
                        4 => {
                            for v in row.iter_mut() {
                                *v = (32768 / j) as i16 + (rng.below(3) as i16 - 1);
                            }
                        }
                        // Mixed signs at full size (wide) or small (narrow, init).
                        5 => {
                            for v in row.iter_mut() {
                                *v = if rng.below(2) == 0 {
                                    i16::MIN
                                } else {
                                    i16::MAX
                                };
                            }
                        }
                        6 => {
                            for v in row.iter_mut() {
                                *v = rng.i16() >> 7;
                            }
                        }
                        _ => {
                            for v in row.iter_mut() {
                                *v = rng.i16();
                            }
                        }
                    }
                    if neg && pattern != 3 {
                        for v in row.iter_mut() {
                            *v = v.wrapping_neg();
                        }
                    }
                }
                let ho = usize::from(frac % 7 == 3);
                let oo = usize::from(frac % 5 == 4);
                let h = &mut xbuf[ho..ho + j * d];
                for (k, v) in h.iter_mut().enumerate() {
                    let row_neg = (k / d) % 2 == 1;
                    *v = match pattern {
                        0 | 2 | 3 => i16::MIN,
                        1 => {
                            if row_neg {
                                i16::MIN
                            } else {
                                i16::MAX
                            }
                        }
                        4 | 5 => {
                            if rng.below(2) == 0 {
                                i16::MIN
                            } else {
                                i16::MAX
                            }
                        }
                        _ => rng.i16(),
                    };
                }
                let out = &mut out[oo..oo + j * d];
                matmul_adjacency(&a[..j * j], j, h, frac, out);
                for i in 0..j {
                    for c in 0..d {
                        let sum: i64 = (0..j)
                            .map(|k| i64::from(a[i * j + k]) * i64::from(h[k * d + c]))
                            .sum();
                        let r = if frac == 0 {
                            sum
                        } else {
                            (sum + (1 << (frac - 1))) >> frac
                        };
                        if i64::from(out[i * d + c]) != r.clamp(-32768, 32767) {
                            write0(c"kernels: shape ");
                            write_count(jd);
                            write0(c" pattern ");
                            write_count(pattern);
                            write0(c" frac ");
                            write_count(frac as usize);
                            write0(c"\n");
                            fail(c"matmul_adjacency (edges)");
                        }
                    }
                }
                cases += 1;
            }
        }
    }
    cases
}

fn fail(what: &core::ffi::CStr) -> ! {
    write0(c"kernels: MISMATCH in ");
    write0(what);
    write0(c"\n");
    exit(1)
}

/// Edge values of the gate tests.
const EDGES16: [i16; 10] = [
    i16::MIN,
    -32767,
    -16384,
    -2049,
    -1,
    0,
    1,
    2048,
    16383,
    i16::MAX,
];

/// The portable candidate gate of one element.
fn tanh_ref(c: i16, x: i16, r: i16) -> i16 {
    let rhc = (i32::from(r) * i32::from(c) + (1 << 14)) >> 15;
    tanh_q11((i32::from(x) + rhc).clamp(-32768, 32767) as i16)
}

/// The state update of one element in `i64`.
fn update_ref(h: i16, u: i16, c: i16) -> i16 {
    let (h, u, c) = (i64::from(h), i64::from(u), i64::from(c));
    let v = 8 * u * h + (32768 - u) * c;
    ((v + (1 << 17)) >> 18).clamp(-32768, 32767) as i16
}

/// The dispatching G-GRU gates (`gate_sigmoid`, `gate_tanh`, `gru_update`:
/// the assembly of `kernels/cortex_m/gates.rs` on M4/M7, MVE on the M55)
/// against the portable activations, element by element: every
/// saturated sum of the sigmoid (with `b = 0`, and as a random split, in
/// runs of 251 at offsets 0 to 3), every tanh pre-activation (`r = 0`,
/// random `c`), all triples of edge values for the tanh gate and the
/// update, then random slices (lengths 0 to 64, odd ones included,
/// offsets 0 to 3: misaligned words) of random and extreme values, `u`
/// a gate (0 to 32767) or any `i16`.
fn gates(rng: &mut Rng) -> usize {
    const RUN: usize = 251;
    let mut a = [0i16; RUN + 4];
    let mut b = [0i16; RUN + 4];
    let mut r = [0i16; RUN + 4];
    let mut want = [0i16; RUN + 4];
    let mut cases = 0usize;
    // Exhaustive: x0 walks all 65536 sums (twice for the sigmoid).
    for pass in 0..3 {
        let mut x0 = i32::from(i16::MIN);
        while x0 <= i32::from(i16::MAX) {
            let off = rng.below(4);
            let n = RUN.min((i32::from(i16::MAX) - x0 + 1) as usize);
            for i in 0..n {
                let x = (x0 + i as i32) as i16;
                let (p, q) = if pass == 0 {
                    (x, 0)
                } else {
                    let q = rng.i16();
                    match x.checked_sub(q) {
                        Some(p) => (p, q),
                        None => (x, 0),
                    }
                };
                if pass < 2 {
                    (a[off + i], b[off + i]) = (p, q);
                    want[i] = sigmoid_q11(x);
                } else {
                    // The tanh gate: c random, x_c = x, r = 0.
                    (b[off + i], a[off + i], r[off + i]) = (rng.i16(), x, 0);
                    want[i] = tanh_q11(x);
                }
            }
            if pass < 2 {
                gate_sigmoid(&mut a[off..off + n], &b[off..off + n]);
                if a[off..off + n] != want[..n] {
                    fail(c"gate_sigmoid (exhaustive)");
                }
            } else {
                gate_tanh(&mut b[off..off + n], &a[off..off + n], &r[off..off + n]);
                if b[off..off + n] != want[..n] {
                    fail(c"gate_tanh (exhaustive)");
                }
            }
            cases += n;
            x0 += n as i32;
        }
    }
    // All edge triples (1000 each), as one slice per first value.
    for (i0, &e0) in EDGES16.iter().enumerate() {
        let off = i0 % 4;
        let mut n = 0;
        for &e1 in &EDGES16 {
            for &e2 in &EDGES16 {
                (b[off + n], a[off + n], r[off + n]) = (e0, e1, e2);
                want[n] = tanh_ref(e0, e1, e2);
                n += 1;
            }
        }
        gate_tanh(&mut b[off..off + n], &a[off..off + n], &r[off..off + n]);
        if b[off..off + n] != want[..n] {
            fail(c"gate_tanh (edges)");
        }
        for (i, (h, (u, c))) in a
            .iter_mut()
            .zip(b.iter_mut().zip(&mut r))
            .skip(off)
            .take(n)
            .enumerate()
        {
            (*h, *u, *c) = (EDGES16[i / 10], e0, EDGES16[i % 10]);
            want[i] = update_ref(*h, *u, *c);
        }
        gru_update(&mut a[off..off + n], &b[off..off + n], &r[off..off + n]);
        if a[off..off + n] != want[..n] {
            fail(c"gru_update (edges)");
        }
        cases += 2 * n;
    }
    // Random slices.
    let pick = |rng: &mut Rng| -> i16 {
        if rng.below(8) == 0 {
            EDGES16[rng.below(EDGES16.len() as u64)]
        } else {
            rng.i16()
        }
    };
    for case in 0..12_000 {
        let n = rng.below(65);
        let off = rng.below(4);
        let gate = case % 2 == 0;
        for i in off..off + n {
            a[i] = pick(rng);
            b[i] = pick(rng);
            r[i] = if gate {
                (rng.next() % 32768) as i16
            } else {
                pick(rng)
            };
        }
        match case % 3 {
            0 => {
                for i in 0..n {
                    want[i] = sigmoid_q11(a[off + i].saturating_add(b[off + i]));
                }
                gate_sigmoid(&mut a[off..off + n], &b[off..off + n]);
                if a[off..off + n] != want[..n] {
                    fail(c"gate_sigmoid (random)");
                }
            }
            1 => {
                for i in 0..n {
                    want[i] = tanh_ref(b[off + i], a[off + i], r[off + i]);
                }
                gate_tanh(&mut b[off..off + n], &a[off..off + n], &r[off..off + n]);
                if b[off..off + n] != want[..n] {
                    fail(c"gate_tanh (random)");
                }
            }
            _ => {
                // u = r (a gate on even cases), h = a, c = b.
                for i in 0..n {
                    want[i] = update_ref(a[off + i], r[off + i], b[off + i]);
                }
                gru_update(&mut a[off..off + n], &r[off..off + n], &b[off..off + n]);
                if a[off..off + n] != want[..n] {
                    fail(c"gru_update (random)");
                }
            }
        }
        cases += n;
    }
    cases
}

#[entry]
fn main() -> ! {
    // UNALIGN_TRP clear (docs/GUIDE.md, "Unaligned loads").
    interaug_firmware::board::init();
    // SAFETY: the only reference to X, taken once here.
    let xbuf = unsafe { &mut *core::ptr::addr_of_mut!(X) };
    let mut rng = Rng(0x1234_5678_9ABC_DEF1);
    let mut wbuf = [0i16; MAX_D + 2];
    let mut sums = [0i64; MAX_ROWS + 1];
    let mut sums32 = [0i32; MAX_ROWS + 1];
    for _case in 0..DOTS {
        let d = length(&mut rng);
        let rows = rng.below(MAX_ROWS as u64 + 1);
        // Offsets 0 or 1 element: 4-byte aligned or not.
        let (wo, xo) = (rng.below(2), rng.below(2));
        let wide = rng.below(2) == 0;
        // i16 weights: full range, or small enough for i32 sums.
        let small = if rng.below(2) == 0 { 9 } else { 0 };
        let w = &mut wbuf[wo..wo + d];
        for v in w.iter_mut() {
            *v = if wide {
                rng.i16() >> small
            } else {
                i16::from(rng.i8())
            };
        }
        let x = &mut xbuf[xo..xo + rows * d];
        // Mostly full range; sometimes all-extreme values (the i32 chunk bound).
        let extreme = rng.below(8) == 0;
        for v in x.iter_mut() {
            *v = if extreme { i16::MIN } else { rng.i16() };
        }
        if extreme && !wide {
            w.iter_mut().for_each(|v| *v = -128);
        }
        let sums = &mut sums[..rows];
        if wide {
            dot_rows_w16(w, x, sums);
            // The i32 form (MVE on the M55; elsewhere it declines): only
            // when every sum fits, then the same sums.
            let s32 = &mut sums32[..rows];
            if dot_rows_w16_i32(w, x, s32) {
                if sums
                    .iter()
                    .zip(s32.iter())
                    .any(|(&a, &b)| a != i64::from(b))
                {
                    fail(c"dot_rows_w16_i32");
                }
            } else if cfg!(target_feature = "neon")
                && d > 0
                && sums.iter().all(|&v| v == i64::from(v as i32))
            {
                fail(c"dot_rows_w16_i32 declined sums that fit i32");
            }
        } else if d <= I8_CHUNK {
            // The i32 chunk sum (the assembly's form), widened to compare.
            let s32 = &mut sums32[..rows];
            if !dot_rows_w8_i32(w, x, s32) {
                fail(c"dot_rows_w8_i32 refused a row of at most 256 inputs");
            }
            for (s, &v) in sums.iter_mut().zip(s32.iter()) {
                *s = i64::from(v);
            }
        } else {
            dot_rows_w8(w, x, sums);
        }
        for (r, &s) in sums.iter().enumerate() {
            let want = exact(w, &x[r * d..(r + 1) * d]);
            if s != want {
                fail(if wide {
                    c"dot_rows_w16"
                } else {
                    c"dot_rows_w8"
                });
            }
        }
    }
    // Unpacking: packed rows at any byte offset, outputs at any i16 offset.
    let mut natural = [0i8; MAX_D];
    let mut packed = [0u8; MAX_D + 3];
    let mut out = [0i16; MAX_D + 1];
    for _case in 0..UNPACKS {
        let d = length(&mut rng);
        let (po, oo) = (rng.below(4), rng.below(2));
        for v in natural[..d].iter_mut() {
            *v = rng.i8();
        }
        pack_i8_row(&natural[..d], &mut packed[po..po + d]);
        unpack_i8_row(&packed[po..po + d], &mut out[oo..oo + d]);
        if out[oo..oo + d]
            .iter()
            .zip(&natural[..d])
            .any(|(&a, &b)| a != i16::from(b))
        {
            fail(c"unpack_i8_row");
        }
        // The i16 rows' decoder on the same bytes (any byte offset, odd
        // lengths leave the last byte unused).
        let bytes = &packed[po..po + d];
        decode_i16_row(bytes, &mut out[oo..oo + d / 2]);
        for (k, &v) in out[oo..oo + d / 2].iter().enumerate() {
            if v != i16::from_le_bytes([bytes[2 * k], bytes[2 * k + 1]]) {
                fail(c"decode_i16_row");
            }
        }
    }
    // Two rows per pass: packed rows at any byte offset, d a multiple of 4
    // (64, 128, 256 take the assembly), activations at any i16 offset.
    let mut nat2 = [[0i8; 256]; 2];
    let mut packed2 = [[0u8; 256 + 3]; 2];
    let mut w2 = [0i16; 2 * 256 + 2];
    let (mut s0, mut s1) = ([0i32; MAX_ROWS], [0i32; MAX_ROWS]);
    for _case in 0..PAIRS {
        const D: [usize; 6] = [4, 16, 64, 128, 256, 100];
        let d = if rng.below(3) == 0 {
            4 * rng.below(65)
        } else {
            D[rng.below(6)]
        };
        let rows = rng.below(MAX_ROWS as u64 + 1);
        let (po, wo, xo) = (rng.below(4), rng.below(2), rng.below(2));
        for k in 0..2 {
            for v in nat2[k][..d].iter_mut() {
                *v = rng.i8();
            }
            pack_i8_row(&nat2[k][..d], &mut packed2[k][po..po + d]);
        }
        let w = &mut w2[wo..wo + 2 * d];
        if !unpack_i8_rows2(&packed2[0][po..po + d], &packed2[1][po..po + d], w) {
            fail(c"unpack_i8_rows2 refused");
        }
        for g in 0..d / 4 {
            for i in 0..4 {
                if w[8 * g + i] != i16::from(nat2[0][4 * g + i])
                    || w[8 * g + 4 + i] != i16::from(nat2[1][4 * g + i])
                {
                    fail(c"unpack_i8_rows2");
                }
            }
        }
        let x = &mut xbuf[xo..xo + rows * d];
        for v in x.iter_mut() {
            *v = rng.i16();
        }
        if !dot2_rows_w8_i32(w, x, d, &mut s0[..rows], &mut s1[..rows]) {
            fail(c"dot2_rows_w8_i32 refused");
        }
        for r in 0..rows {
            for (k, s) in [(0, &s0), (1, &s1)] {
                let want = exact(&nat2[k][..d], &x[r * d..(r + 1) * d]);
                if i64::from(s[r]) != want {
                    fail(c"dot2_rows_w8_i32");
                }
            }
        }
    }
    // Two rows with the requantization fused: the rows adjacent at any
    // byte offset, x and out at any i16 offset, strides even and odd,
    // shifts inside and outside 1 ..= 30, biases near the bound with which
    // no sum can overflow (beyond it the kernel must refuse), relu or not.
    let mut packed_pair = [0u8; 2 * 256 + 3];
    let mut y = [0i16; 2 * (MAX_ROWS * 40 + 4)];
    for _case in 0..FUSED {
        const D: [usize; 5] = [64, 128, 256, 100, 4];
        let d = if rng.below(4) == 0 {
            4 * rng.below(65)
        } else {
            D[rng.below(5)]
        };
        let n = rng.below(MAX_ROWS as u64 + 1);
        let (po, xo, oo) = (rng.below(4), rng.below(2), rng.below(2));
        let stride = [2, 16, 32, 17, 40, 1, 3][rng.below(7)];
        let relu = rng.below(2) == 0;
        let extreme = rng.below(8) == 0;
        for k in 0..2 {
            for v in nat2[k][..d].iter_mut() {
                *v = if extreme { -128 } else { rng.i8() };
            }
            pack_i8_row(
                &nat2[k][..d],
                &mut packed_pair[po + k * d..po + (k + 1) * d],
            );
        }
        let x = &mut xbuf[xo..xo + n * d];
        for v in x.iter_mut() {
            *v = if extreme { i16::MIN } else { rng.i16() };
        }
        let q: [FastRequant; 2] = core::array::from_fn(|_| FastRequant {
            bias: match rng.below(4) {
                // The largest |bias| that fits is 2^31 − 1 − d · 2^22.
                0 => ((1i64 << 31) - ((d as i64) << 22) - rng.below(3) as i64)
                    .min(i64::from(i32::MAX)) as i32,
                1 => -((1i64 << 31) - ((d as i64) << 22) - rng.below(3) as i64) as i32,
                _ => (rng.next() as i32) >> rng.below(32),
            },
            m: (1 << 30) + (rng.next() >> 34) as i32,
            hs: if rng.below(10) == 0 {
                [0, 31, 32][rng.below(3)]
            } else {
                1 + rng.below(30) as u32
            },
        });
        y.iter_mut().for_each(|v| *v = 0x5A5A);
        let len = if n == 0 { 0 } else { oo + (n - 1) * stride + 2 };
        let ok = pair_requant_w8(
            &packed_pair[po..po + 2 * d],
            d,
            x,
            n,
            q,
            relu,
            &mut y[..len],
            oo,
            stride,
            &mut w2[xo..xo + 2 * d],
        );
        // Whether it must apply: the shape, the shifts and the bias bound.
        let shape = d > 0
            && d % 4 == 0
            && n > 0
            && stride >= 2
            && q.iter().all(|f| {
                (1..=30).contains(&f.hs) && i64::from(f.bias).abs() + ((d as i64) << 22) < 1 << 31
            });
        if ok != shape {
            fail(c"pair_requant_w8 accepted or refused wrongly");
        }
        if !ok {
            if y.iter().any(|&v| v != 0x5A5A) {
                fail(c"pair_requant_w8 wrote on a refusal");
            }
            continue;
        }
        for (i, &v) in y[..len].iter().enumerate() {
            let (r, c) = ((i.wrapping_sub(oo)) / stride, (i.wrapping_sub(oo)) % stride);
            let want = if i >= oo && c < 2 && r < n {
                let v = exact(&nat2[c][..d], &x[r * d..(r + 1) * d]) + i64::from(q[c].bias);
                let s = 32 + q[c].hs;
                let t = (v * i64::from(q[c].m) + (1i64 << (s - 1))) >> s;
                t.clamp(if relu { 0 } else { -32768 }, 32767) as i16
            } else {
                0x5A5A
            };
            if v != want {
                fail(c"pair_requant_w8");
            }
        }
    }
    // The fused i16 pair: d = 10, 25, 64 and 256 (with ReLU) take the
    // assembly, others the portable code; rows and x at any 2-byte offset,
    // out at any i16 offset, strides even and odd, shifts that fit and
    // that do not.
    let mut wbytes = [0u8; 4 * 256 + 2];
    let mut wnat = [[0i16; 256]; 2];
    for _case in 0..FUSED {
        let d = [10, 25, 10, 25, 1, 7, 32, 64, 256][rng.below(9)];
        let n = rng.below(MAX_ROWS as u64 + 1);
        let (po, xo, oo) = (2 * rng.below(2), rng.below(2), rng.below(2));
        let stride = [2, 16, 32, 17, 40, 1, 3][rng.below(7)];
        let relu = rng.below(2) == 0;
        let extreme = rng.below(8) == 0;
        for k in 0..2 {
            for (i, v) in wnat[k][..d].iter_mut().enumerate() {
                *v = if extreme { i16::MIN } else { rng.i16() };
                let b = v.to_le_bytes();
                wbytes[po + 2 * (k * d + i)] = b[0];
                wbytes[po + 2 * (k * d + i) + 1] = b[1];
            }
        }
        let x = &mut xbuf[xo..xo + n * d];
        // Scaled down at times, so that some or all sums fit i32 (the
        // assembly's SMMLA form) and others do not.
        let small = rng.below(16) as u32;
        for v in x.iter_mut() {
            *v = if extreme {
                i16::MIN
            } else {
                rng.i16() >> small
            };
        }
        let q: [WideRequant; 2] = core::array::from_fn(|_| WideRequant {
            bias: (rng.next() as i32) >> rng.below(32),
            m: (1 << 30) + (rng.next() >> 34) as i32,
            hs: if rng.below(10) == 0 {
                [0, 32][rng.below(2)]
            } else {
                1 + rng.below(31) as u32
            },
        });
        y.iter_mut().for_each(|v| *v = 0x5A5A);
        let len = if n == 0 { 0 } else { oo + (n - 1) * stride + 2 };
        let ok = pair_requant_w16(
            &wbytes[po..po + 4 * d],
            d,
            x,
            n,
            q,
            relu,
            &mut y[..len],
            oo,
            stride,
        );
        let shape = n > 0 && stride >= 2 && q.iter().all(|f| f.fits(d));
        if ok != shape {
            fail(c"pair_requant_w16 accepted or refused wrongly");
        }
        for (i, &v) in y[..len].iter().enumerate() {
            let (r, c) = ((i.wrapping_sub(oo)) / stride, (i.wrapping_sub(oo)) % stride);
            let want = if ok && i >= oo && c < 2 && r < n {
                let v = exact(&wnat[c][..d], &x[r * d..(r + 1) * d]) + i64::from(q[c].bias);
                let s = 32 + q[c].hs;
                let t = (i128::from(v) * i128::from(q[c].m) + (1i128 << (s - 1))) >> s;
                t.clamp(if relu { 0 } else { -32768 }, 32767) as i16
            } else {
                0x5A5A
            };
            if v != want {
                fail(c"pair_requant_w16");
            }
        }
        // Where it fits, it agrees with the blob's requantizer.
        if ok && n > 0 {
            let rq = Requant::new(q[0].m, (q[0].hs + 1) as i8);
            let v = exact(&wnat[0][..d], &x[..d]) + i64::from(q[0].bias);
            let want = saturate_i16(rq.apply(v));
            let want = if relu { want.max(0) } else { want };
            if y[oo] != want {
                fail(c"pair_requant_w16 vs Requant::apply");
            }
        }
    }
    // The adjacency product (the SMLABB kernel takes the rows with small
    // Σ|a|, 4-channel blocks of 4-byte aligned rows): J up to 25, d up to
    // 256 (tails of 1 to 3 channels), h at any i16 offset, frac 0 to 40
    // (the M55 takes the large-Σ|a| rows too, for frac ≥ 9).
    let mut a = [0i16; 25 * 25];
    let mut out = [0i16; 25 * 256];
    for _case in 0..ADJACENCIES {
        let j = 1 + rng.below(25);
        let d = [4, 16, 64, 256, 7, 66][rng.below(6)];
        let frac = rng.below(41) as u32;
        let small = rng.below(4) != 0;
        for v in a[..j * j].iter_mut() {
            *v = if small { rng.i16() >> 7 } else { rng.i16() };
        }
        let ho = rng.below(2);
        let h = &mut xbuf[ho..ho + j * d];
        for v in h.iter_mut() {
            *v = rng.i16();
        }
        matmul_adjacency(&a[..j * j], j, h, frac, &mut out[..j * d]);
        for i in 0..j {
            for c in 0..d {
                let sum: i64 = (0..j)
                    .map(|k| i64::from(a[i * j + k]) * i64::from(h[k * d + c]))
                    .sum();
                let r = if frac == 0 {
                    sum
                } else {
                    (sum + (1 << (frac - 1))) >> frac
                };
                if i64::from(out[i * d + c]) != r.clamp(-32768, 32767) {
                    fail(c"matmul_adjacency");
                }
            }
        }
    }
    let edges = adjacency_edges(xbuf, &mut rng);
    // The vector requantization of i32 sums (MVE on the M55; elsewhere it
    // declines): sums of any size (some overflow with the bias, which must
    // make it decline), 1 to 40 outputs at strides 1 to 20, s = 32 to 62.
    let mut outq = [0i16; 40 * 20 + 1];
    let mut sq = [0i32; 40];
    let mut vector = 0usize;
    for _case in 0..REQUANTS {
        let n = 1 + rng.below(40);
        let stride = 1 + rng.below(20);
        let s = 32 + rng.below(31) as u32;
        let m = (1i32 << 30) + (rng.next() >> 34) as i32;
        let m = if rng.below(8) == 0 { -m } else { m };
        let relu = rng.below(2) == 0;
        let big = rng.below(4) == 0;
        let b = if big {
            rng.next() as i32
        } else {
            (rng.next() as i32) >> (8 + rng.below(24))
        };
        for v in sq[..n].iter_mut() {
            *v = if big {
                rng.next() as i32
            } else {
                (rng.next() as i32) >> (1 + rng.below(31))
            };
        }
        let span = (n - 1) * stride + 1;
        outq.iter_mut().for_each(|v| *v = 0x5A5A);
        let fits = sq[..n].iter().all(|&v| v.checked_add(b).is_some());
        if requantize_i32(&sq[..n], b, m, s, relu, &mut outq[..span], stride) {
            vector += 1;
            if !fits {
                fail(c"requantize_i32 took a sum that overflows i32");
            }
            for (k, y) in outq[..span].iter().enumerate() {
                let want = if k % stride == 0 {
                    let v = i64::from(sq[k / stride] + b) * i64::from(m);
                    let r = (i128::from(v) + (1i128 << (s - 1))) >> s;
                    let lo = if relu { 0 } else { -32768 };
                    r.clamp(lo, 32767) as i16
                } else {
                    0x5A5A
                };
                if *y != want {
                    fail(c"requantize_i32");
                }
            }
        } else if fits && cfg!(target_feature = "neon") {
            fail(c"requantize_i32 declined on MVE");
        }
    }
    if cfg!(target_feature = "neon") && vector == 0 {
        fail(c"requantize_i32 never ran");
    }
    // The gate activations (MVE on the M55; elsewhere they decline): every
    // i16 input once (as a + b with a random split, and with b = 0, and as
    // the candidate gate's pre-activation with r = 0), then random gates,
    // at random lengths and offsets.
    let mut ga = [0i16; 260];
    let mut gb = [0i16; 260];
    let mut gr = [0i16; 260];
    let mut want = [0i16; 260];
    let mut vector = 0usize;
    let mut x0 = i32::from(i16::MIN);
    for case in 0..GATES {
        let exhaustive = x0 <= i32::from(i16::MAX);
        let n = if exhaustive { 256 } else { 1 + rng.below(256) };
        let off = if exhaustive { 0 } else { rng.below(4) };
        let kind = case % 3;
        for i in 0..n {
            let x = if exhaustive {
                (x0 + i as i32).min(i32::from(i16::MAX)) as i16
            } else {
                rng.i16()
            };
            let b = if kind == 0 { 0 } else { rng.i16() };
            ga[off + i] = x;
            gb[off + i] = b;
            gr[off + i] = if exhaustive && kind == 2 {
                0
            } else {
                (rng.next() % 32768) as i16
            };
            want[i] = if kind == 2 {
                let rhc = (i32::from(gr[off + i]) * i32::from(b) + (1 << 14)) >> 15;
                let pre = (i32::from(x) + rhc).clamp(-32768, 32767) as i16;
                // The candidate gate: c = b, x_c = x.
                tanh_q11(pre)
            } else {
                sigmoid_q11(x.saturating_add(b))
            };
        }
        if exhaustive && case % 3 == 2 {
            x0 += 256;
        }
        let done = if kind == 2 {
            // c = gb (the h_c' output), x_c = ga, r = gr.
            let done = tanh_gate_q11(&mut gb[off..off + n], &ga[off..off + n], &gr[off..off + n]);
            if done && gb[off..off + n] != want[..n] {
                fail(c"tanh_gate_q11");
            }
            done
        } else {
            let done = sigmoid_add_q11(&mut ga[off..off + n], &gb[off..off + n]);
            if done && ga[off..off + n] != want[..n] {
                fail(c"sigmoid_add_q11");
            }
            done
        };
        vector += usize::from(done);
    }
    if cfg!(target_feature = "neon") && vector != GATES {
        fail(c"a gate kernel declined on MVE");
    }
    // The state update: u a gate (0 to 32767) or any i16, h and c any i16
    // (and all-extreme rows), random lengths and offsets.
    for case in 0..UPDATES {
        let n = 1 + rng.below(64);
        let off = rng.below(4);
        for i in off..off + n {
            (ga[i], gb[i], gr[i]) = match case % 4 {
                0 => (i16::MIN, i16::MAX, i16::MIN),
                1 => (rng.i16(), rng.i16(), rng.i16()),
                _ => (rng.i16(), (rng.next() % 32768) as i16, rng.i16()),
            };
            if case % 4 == 0 && i % 2 == 1 {
                (ga[i], gb[i], gr[i]) = (i16::MAX, 0, i16::MIN);
            }
        }
        for i in 0..n {
            let (h, u, c) = (
                i64::from(ga[off + i]),
                i64::from(gb[off + i]),
                i64::from(gr[off + i]),
            );
            let v = 8 * u * h + (32768 - u) * c;
            want[i] = ((v + (1 << 17)) >> 18).clamp(-32768, 32767) as i16;
        }
        let done = state_update_q15(&mut ga[off..off + n], &gb[off..off + n], &gr[off..off + n]);
        if done && ga[off..off + n] != want[..n] {
            fail(c"state_update_q15");
        }
        if cfg!(target_feature = "neon") && !done {
            fail(c"state_update_q15 declined on MVE");
        }
    }
    batches(&mut rng, xbuf);
    let gate_elements = gates(&mut rng);
    if gate_elements < 200_000 {
        fail(c"gates: too few elements");
    }
    write0(c"kernels: 6000 dot-product, 3000 unpacking, 3000 two-row, 3000 fused two-row i8, 3000 fused two-row i16, 600 + 600 batched fused, 600 adjacency, ");
    write_count(edges);
    write0(c" adjacency-edge, 3000 requantization, 1800 gate and 2000 state-update cases match the reference; the dispatching G-GRU gates match the portable activations on every sigmoid and tanh input, all edge triples and 12000 random slices\n");
    exit(0)
}

/// The expected output `i` of a batched fused kernel (`0x5A5A` where it
/// writes nothing): pair `p = c / 2` of the `done` pairs, row `c % 2`.
#[allow(clippy::too_many_arguments)]
fn batch_want(
    i: usize,
    oo: usize,
    stride: usize,
    n: usize,
    done: usize,
    relu: bool,
    value: impl Fn(usize, usize, usize) -> i64,
    shift: impl Fn(usize, usize) -> (i64, u32),
) -> i16 {
    let (r, c) = ((i.wrapping_sub(oo)) / stride, (i.wrapping_sub(oo)) % stride);
    if i < oo || r >= n || c >= 2 * done {
        return 0x5A5A;
    }
    let (p, k) = (c / 2, c % 2);
    let v = value(p, k, r);
    let (m, s) = shift(p, k);
    let t = (i128::from(v) * i128::from(m) + (1i128 << (s - 1))) >> s;
    t.clamp(if relu { 0 } else { -32768 }, 32767) as i16
}

/// The batched fused kernels (`pairs_requant_w8`, `pairs_requant_w16`: on
/// the M4/M7 up to `PAIRS_MAX` pairs in one assembly block): 1 to
/// `PAIRS_MAX + 2` pairs, their rows adjacent at any offset, strides at
/// least twice the pairs (every output column its own), x at any offset,
/// at times one pair with a shift the kernels refuse (then exactly the
/// pairs before it are done), against the `i64`/`i128` reference.
fn batches(rng: &mut Rng, xbuf: &mut [i16]) {
    const P: usize = PAIRS_MAX + 2;
    let mut rows8 = [0u8; 2 * P * 256 + 3];
    let mut nat8 = [[0i8; 256]; 2 * P];
    let mut rows16 = [0u8; 4 * P * 64 + 2];
    let mut nat16 = [[0i16; 64]; 2 * P];
    let mut y = [0i16; 26 * (2 * P + 3) + 4];
    let mut w2 = [0i16; 2 * 256 + 2];
    // Pairs done by batches of more than one pair, per kind (the test
    // must exercise the batching, not only refusals).
    let mut multi = [0usize; 2];
    for case in 0..2 * BATCHES {
        let wide = case % 2 == 1;
        let d = if wide {
            [10, 25, 7, 64][rng.below(4)]
        } else {
            [64, 256, 128, 100][rng.below(4)]
        };
        let pairs = 1 + rng.below(P as u64);
        let n = rng.below(27);
        let (po, xo, oo) = (rng.below(4), rng.below(2), rng.below(2));
        let stride = 2 * pairs + rng.below(4);
        let relu = rng.below(2) == 0;
        let small = rng.below(16) as u32;
        let x = &mut xbuf[xo..xo + n * d];
        for v in x.iter_mut() {
            *v = rng.i16() >> small;
        }
        // A pair the kernels must refuse, at times.
        let bad = if rng.below(4) == 0 {
            rng.below(pairs as u64)
        } else {
            P
        };
        y.iter_mut().for_each(|v| *v = 0x5A5A);
        let len = if n == 0 {
            0
        } else {
            oo + (n - 1) * stride + 2 * pairs
        };
        let (done, expect) = if wide {
            let po = 2 * (po / 2);
            for (k, row) in nat16.iter_mut().enumerate().take(2 * pairs) {
                for (i, v) in row[..d].iter_mut().enumerate() {
                    *v = rng.i16();
                    let b = v.to_le_bytes();
                    rows16[po + 2 * (k * d + i)] = b[0];
                    rows16[po + 2 * (k * d + i) + 1] = b[1];
                }
            }
            let mut q = [[WideRequant {
                bias: 0,
                m: 0,
                hs: 1,
            }; 2]; P];
            for (p, qp) in q.iter_mut().enumerate().take(pairs) {
                *qp = core::array::from_fn(|_| WideRequant {
                    bias: (rng.next() as i32) >> rng.below(32),
                    m: (1 << 30) + (rng.next() >> 34) as i32,
                    hs: if p == bad {
                        0
                    } else {
                        1 + rng.below(31) as u32
                    },
                });
            }
            let q = &q[..pairs];
            let rows = &rows16[po..po + 4 * d * pairs];
            let done = pairs_requant_w16(rows, d, x, n, q, relu, &mut y[..len], oo, stride);
            let fit = q.iter().take_while(|p| p.iter().all(|r| r.fits(d))).count();
            let expect = if n == 0 { 0 } else { fit.min(PAIRS_MAX) };
            for (i, &v) in y[..len].iter().enumerate() {
                let want = batch_want(
                    i,
                    oo,
                    stride,
                    n,
                    done,
                    relu,
                    |p, k, r| {
                        exact(&nat16[2 * p + k][..d], &x[r * d..(r + 1) * d])
                            + i64::from(q[p][k].bias)
                    },
                    |p, k| (i64::from(q[p][k].m), 32 + q[p][k].hs),
                );
                if v != want {
                    fail(c"pairs_requant_w16");
                }
            }
            (done, expect)
        } else {
            for (k, row) in nat8.iter_mut().enumerate().take(2 * pairs) {
                for v in row[..d].iter_mut() {
                    *v = rng.i8();
                }
                pack_i8_row(&row[..d], &mut rows8[po + k * d..po + (k + 1) * d]);
            }
            let mut q = [[FastRequant::ZERO; 2]; P];
            for (p, qp) in q.iter_mut().enumerate().take(pairs) {
                *qp = core::array::from_fn(|_| FastRequant {
                    bias: (rng.next() as i32) >> (1 + rng.below(31)),
                    m: (1 << 30) + (rng.next() >> 34) as i32,
                    hs: if p == bad {
                        31
                    } else {
                        1 + rng.below(30) as u32
                    },
                });
            }
            let q = &q[..pairs];
            let rows = &rows8[po..po + 2 * d * pairs];
            let w2 = &mut w2[xo..xo + 2 * d];
            let done = pairs_requant_w8(rows, d, x, n, q, relu, &mut y[..len], oo, stride, w2);
            let fit = q
                .iter()
                .take_while(|p| {
                    p.iter().all(|f| {
                        f.valid() && i64::from(f.bias).abs() + ((d as i64) << 22) < 1 << 31
                    })
                })
                .count();
            let expect = if n == 0 { 0 } else { fit.min(PAIRS_MAX) };
            for (i, &v) in y[..len].iter().enumerate() {
                let want = batch_want(
                    i,
                    oo,
                    stride,
                    n,
                    done,
                    relu,
                    |p, k, r| {
                        exact(&nat8[2 * p + k][..d], &x[r * d..(r + 1) * d])
                            + i64::from(q[p][k].bias)
                    },
                    |p, k| (i64::from(q[p][k].m), 32 + q[p][k].hs),
                );
                if v != want {
                    fail(c"pairs_requant_w8");
                }
            }
            (done, expect)
        };
        if done != expect {
            fail(c"a batched fused kernel did the wrong number of pairs");
        }
        if done > 1 {
            multi[usize::from(wide)] += done;
        }
    }
    if multi.iter().any(|&m| m < BATCHES / 2) {
        fail(c"too few batched pairs done: the batch test is not exercising the kernels");
    }
}
