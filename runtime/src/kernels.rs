//! Integer matrix kernels: linear layers with `i8` or `i16` weights applied to
//! all joints at once, and the graph adjacency product.
//!
//! # Common contract
//!
//! - Integer only, no `unsafe`, no allocation, no float.
//! - **Lengths are validated once by the caller** (the model loader). The
//!   kernels derive their dimensions from the slices as documented on each
//!   function and stay safe if the lengths disagree anyway: they then process
//!   the common prefix (whole rows, whole output channels) and leave the rest
//!   of `out` untouched. They never index out of bounds and never panic.
//! - Accumulation is exact (no wrap-around) within the stated width bounds;
//!   the one rounding step is [`Requant::apply`] (round half up, see
//!   [`crate::fixed`]), followed by saturation to `i16`. So each output is
//!   within 0.5 LSB of the exact real value
//!   `clamp((Σ x·w + b) · requant.to_f64())`, and the tests hold the kernels
//!   to an `i128` model bit for bit.
//! - Activations are symmetric (no zero points), matrices row-major.

use crate::fixed::{round_shift_i64, saturate_i16, saturate_i16_i64, Requant};

/// Inputs summed in one `i32` partial sum by [`linear_i8`] before widening
/// to `i64`.
///
/// `|x · w| ≤ 32768 · 128 = 2²²` for any `i16` × `i8`, so 256 products sum
/// to at most `2³⁰` and cannot overflow `i32`, even for `x = -32768`,
/// `w = -128`. (With the exporter's `|w| ≤ 127` and `|x| ≤ 32767` the
/// `i32` limit would be `⌊(2³¹−1) / (32767 · 127)⌋ = 516` terms; 256 is the
/// power of two that is safe for every input.)
pub const I8_CHUNK: usize = 256;

/// Rows (joints) that share one pass over a weight row in the register
/// block of the linear kernels.
const ROW_BLOCK: usize = 4;

/// Channels of the adjacency kernel's accumulator block.
const CHANNEL_BLOCK: usize = 16;

/// The weight types of the linear kernels and their accumulation rules.
trait Weight: Copy {
    /// `Σ w[k] · x_r[k]` over the common prefix, for four rows at once.
    fn dot4(w: &[Self], x: [&[i16]; ROW_BLOCK]) -> [i64; ROW_BLOCK];
    /// `Σ w[k] · x[k]` over the common prefix.
    fn dot1(w: &[Self], x: &[i16]) -> i64;
}

impl Weight for i8 {
    fn dot4(w: &[i8], x: [&[i16]; ROW_BLOCK]) -> [i64; ROW_BLOCK] {
        let [x0, x1, x2, x3] = x;
        let mut total = [0i64; ROW_BLOCK];
        let chunks = w
            .chunks(I8_CHUNK)
            .zip(x0.chunks(I8_CHUNK))
            .zip(x1.chunks(I8_CHUNK))
            .zip(x2.chunks(I8_CHUNK))
            .zip(x3.chunks(I8_CHUNK));
        for ((((wc, c0), c1), c2), c3) in chunks {
            // At most I8_CHUNK products of magnitude ≤ 2^22 each: exact.
            let (mut a0, mut a1, mut a2, mut a3) = (0i32, 0i32, 0i32, 0i32);
            for ((((&wk, &v0), &v1), &v2), &v3) in wc.iter().zip(c0).zip(c1).zip(c2).zip(c3) {
                let wk = i32::from(wk);
                a0 += wk * i32::from(v0);
                a1 += wk * i32::from(v1);
                a2 += wk * i32::from(v2);
                a3 += wk * i32::from(v3);
            }
            total[0] = total[0].wrapping_add(i64::from(a0));
            total[1] = total[1].wrapping_add(i64::from(a1));
            total[2] = total[2].wrapping_add(i64::from(a2));
            total[3] = total[3].wrapping_add(i64::from(a3));
        }
        total
    }

    fn dot1(w: &[i8], x: &[i16]) -> i64 {
        let mut total = 0i64;
        for (wc, xc) in w.chunks(I8_CHUNK).zip(x.chunks(I8_CHUNK)) {
            let mut acc = 0i32;
            for (&wk, &xk) in wc.iter().zip(xc) {
                acc += i32::from(wk) * i32::from(xk);
            }
            total = total.wrapping_add(i64::from(acc));
        }
        total
    }
}

impl Weight for i16 {
    fn dot4(w: &[i16], x: [&[i16]; ROW_BLOCK]) -> [i64; ROW_BLOCK] {
        let [x0, x1, x2, x3] = x;
        let (mut a0, mut a1, mut a2, mut a3) = (0i64, 0i64, 0i64, 0i64);
        for ((((&wk, &v0), &v1), &v2), &v3) in w.iter().zip(x0).zip(x1).zip(x2).zip(x3) {
            // Each product fits i32 (≤ 2^30); the sums are i64.
            let wk = i32::from(wk);
            a0 = a0.wrapping_add(i64::from(wk * i32::from(v0)));
            a1 = a1.wrapping_add(i64::from(wk * i32::from(v1)));
            a2 = a2.wrapping_add(i64::from(wk * i32::from(v2)));
            a3 = a3.wrapping_add(i64::from(wk * i32::from(v3)));
        }
        [a0, a1, a2, a3]
    }

    fn dot1(w: &[i16], x: &[i16]) -> i64 {
        let mut acc = 0i64;
        for (&wk, &xk) in w.iter().zip(x) {
            acc = acc.wrapping_add(i64::from(i32::from(wk) * i32::from(xk)));
        }
        acc
    }
}

/// Requantize one accumulator, saturate to `i16`, optionally clamp at 0.
#[inline]
fn finish(acc: i64, requant: Requant, relu: bool) -> i16 {
    let y = saturate_i16(requant.apply(acc));
    if relu {
        y.max(0)
    } else {
        y
    }
}

/// Write `value` to `out[index]` if it exists.
#[inline]
fn store(out: &mut [i16], index: usize, value: i16) {
    if let Some(y) = out.get_mut(index) {
        *y = value;
    }
}

/// The shared body of [`linear_i8`] and [`linear_i16`].
fn linear<W: Weight>(
    x: &[i16],
    rows: usize,
    w: &[W],
    bias: &[i32],
    requant: &[Requant],
    relu: bool,
    out: &mut [i16],
) {
    let (Some(d_in), Some(d_out)) = (x.len().checked_div(rows), out.len().checked_div(rows)) else {
        return; // rows == 0
    };
    // rows · d_in ≤ x.len(): always in range.
    let Some(x) = x.get(..rows * d_in) else {
        return;
    };
    let channels = bias.iter().zip(requant).take(d_out);
    if d_in == 0 {
        // No inputs: every output is its requantized bias.
        for (o, (&b, &rq)) in channels.enumerate() {
            for r in 0..rows {
                store(out, r * d_out + o, finish(i64::from(b), rq, relu));
            }
        }
        return;
    }
    let block_rows = rows - rows % ROW_BLOCK;
    // Each weight row is read from `w` once and used for all `rows` while
    // it is hot (ROW_BLOCK rows per pass over it).
    for (o, (w_row, (&b, &rq))) in w.chunks_exact(d_in).zip(channels).enumerate() {
        let b = i64::from(b);
        let blocks = x.chunks_exact(ROW_BLOCK * d_in);
        let tail = blocks.remainder();
        for (k, block) in blocks.enumerate() {
            let mut r = block.chunks_exact(d_in);
            let (Some(x0), Some(x1), Some(x2), Some(x3)) = (r.next(), r.next(), r.next(), r.next())
            else {
                continue;
            };
            let acc = W::dot4(w_row, [x0, x1, x2, x3]);
            for (j, a) in acc.into_iter().enumerate() {
                let row = k * ROW_BLOCK + j;
                store(out, row * d_out + o, finish(a.wrapping_add(b), rq, relu));
            }
        }
        for (j, x_row) in tail.chunks_exact(d_in).enumerate() {
            let a = W::dot1(w_row, x_row);
            let row = block_rows + j;
            store(out, row * d_out + o, finish(a.wrapping_add(b), rq, relu));
        }
    }
}

/// A linear layer with `i8` weights applied to `rows` rows (joints) sharing
/// the weights: `out[r][o] = sat16(requant[o](Σₖ x[r][k] · w[o][k] + bias[o]))`,
/// then `max(·, 0)` if `relu`.
///
/// Shapes (row-major): `x: [rows, d_in]`, `w: [d_out, d_in]` (PyTorch's
/// `[out, in]`), `bias: [d_out]` and `requant: [d_out]` per output channel,
/// `out: [rows, d_out]`, with `d_in = x.len() / rows` and
/// `d_out = out.len() / rows`. `bias` is in accumulator units
/// (`s_x · s_w[o]`). With mismatched lengths only the output channels that
/// have a whole weight row, a bias and a requant are written; `rows = 0` does
/// nothing.
///
/// Numerics: partial sums of [`I8_CHUNK`] = 256 products in `i32` (exact for
/// every `i8`/`i16` value), widened to `i64` between chunks; exact for
/// `d_in < 2⁴¹`. Then one [`Requant::apply`] (round half up) and saturation
/// to `i16`: the output is within 0.5 LSB of
/// `clamp((Σ x·w + b) · requant[o].to_f64(), -32768, 32767)`.
///
/// Loop order: the weight matrix is streamed once; each weight row is used
/// for all rows, four rows per pass over it.
pub fn linear_i8(
    x: &[i16],
    rows: usize,
    w: &[i8],
    bias: &[i32],
    requant: &[Requant],
    relu: bool,
    out: &mut [i16],
) {
    linear(x, rows, w, bias, requant, relu, out);
}

/// [`linear_i8`] with `i16` weights, for layers the exporter keeps at 16
/// bits: the same shapes, bias units, prefix rule and loop order.
///
/// Numerics: each product fits `i32` (`≤ 2³⁰`), the sum is `i64`, exact for
/// `d_in ≤ 2³³`; then one [`Requant::apply`] and saturation to `i16`, within
/// 0.5 LSB of the exact real value. `bias` stays `i32` (in the finer units
/// of 16-bit weights it covers a correspondingly smaller real range).
pub fn linear_i16(
    x: &[i16],
    rows: usize,
    w: &[i16],
    bias: &[i32],
    requant: &[Requant],
    relu: bool,
    out: &mut [i16],
) {
    linear(x, rows, w, bias, requant, relu, out);
}

/// The graph adjacency applied to all channels at once:
/// `out[i][c] = sat16(round(Σⱼ a[i][j] · h[j][c] / 2^frac_bits))`.
///
/// `a: [joints, joints]` holds the adjacency in a Q format with `frac_bits`
/// fraction bits (e.g. 12 for Q3.12), so `out` has the format of `h`;
/// `h: [joints, d]` and `out: [joints, d]` with `d = h.len() / joints`.
/// Rounding is the crate's rule (round half up) on the exact `i64` sum
/// (`|a · h| ≤ 2³⁰`, exact for `joints ≤ 2³³`), so each output is within
/// 0.5 LSB of the exact value before saturation. With mismatched lengths
/// only whole rows present in `a`, `h` and `out` are used; `joints = 0` or
/// `d = 0` does nothing. Zero entries of `a` are skipped.
pub fn matmul_adjacency(a: &[i16], joints: usize, h: &[i16], frac_bits: u32, out: &mut [i16]) {
    let Some(d) = h.len().checked_div(joints) else {
        return;
    };
    if d == 0 {
        return;
    }
    for (a_row, out_row) in a
        .chunks_exact(joints)
        .zip(out.chunks_exact_mut(d))
        .take(joints)
    {
        for (b, out_block) in out_row.chunks_mut(CHANNEL_BLOCK).enumerate() {
            let c0 = b * CHANNEL_BLOCK;
            let mut acc = [0i64; CHANNEL_BLOCK];
            for (&aij, h_row) in a_row.iter().zip(h.chunks_exact(d)) {
                if aij == 0 {
                    continue;
                }
                let aij = i32::from(aij);
                let h_block = h_row.get(c0..).unwrap_or(&[]);
                for (s, &hv) in acc.iter_mut().zip(h_block) {
                    *s = s.wrapping_add(i64::from(aij * i32::from(hv)));
                }
            }
            for (y, &s) in out_block.iter_mut().zip(&acc) {
                *y = saturate_i16_i64(round_shift_i64(s, frac_bits));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;
    use std::vec;
    use std::vec::Vec;

    /// Test-only SplitMix64 stream.
    struct Rng(u64);
    impl Rng {
        fn next(&mut self) -> u64 {
            self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^ (z >> 31)
        }
        fn below(&mut self, n: u64) -> u64 {
            self.next() % n
        }
        fn i16(&mut self) -> i16 {
            // Full range, with the extremes over-represented.
            match self.below(8) {
                0 => i16::MAX,
                1 => i16::MIN,
                _ => (self.next() >> 48) as u16 as i16 >> self.below(12),
            }
        }
        fn i8(&mut self) -> i8 {
            match self.below(8) {
                0 => i8::MAX,
                1 => i8::MIN,
                _ => (self.next() >> 56) as u8 as i8,
            }
        }
        fn scale(&mut self) -> f64 {
            // Log-uniform in [2^-30, 2^0).
            let e = -(self.below(30) as i32) - 1;
            (1.0 + (self.next() >> 11) as f64 / (1u64 << 53) as f64) * 2f64.powi(e)
        }
    }

    /// ⌊(v + 2^(s-1)) / 2^s⌋ with exact division.
    fn round_ref(v: i128, s: i32) -> i128 {
        if s <= 0 {
            return v << (-s);
        }
        let d = 1i128 << s;
        (v + d / 2).div_euclid(d)
    }

    /// The i128 model of one output.
    fn model(sum: i128, bias: i32, rq: Requant, relu: bool) -> i16 {
        let y = round_ref(
            (sum + i128::from(bias)) * i128::from(rq.multiplier),
            31 + i32::from(rq.shift),
        );
        let y = y.clamp(-32768, 32767) as i16;
        if relu {
            y.max(0)
        } else {
            y
        }
    }

    #[test]
    fn linear_i8_hand_vectors() {
        // rows = 2, d_in = 3, d_out = 2, scale 1.
        let x = [1, 2, 3, -4, 5, -6];
        let w = [1, 0, -1, 2, 3, 4];
        let bias = [10, -100];
        let rq = [Requant::IDENTITY; 2];
        let mut out = [0i16; 4];
        linear_i8(&x, 2, &w, &bias, &rq, false, &mut out);
        // row 0: 1-3+10 = 8, 2+6+12-100 = -80; row 1: -4+6+10 = 12, -8+15-24-100 = -117.
        assert_eq!(out, [8, -80, 12, -117]);
        linear_i8(&x, 2, &w, &bias, &rq, true, &mut out);
        assert_eq!(out, [8, 0, 12, 0]);
        // Scale 1/2: ties round up (8/2 = 4, -117/2 = -58.5 → -58).
        let half = [Requant::new(1 << 30, 0); 2];
        linear_i8(&x, 2, &w, &bias, &half, false, &mut out);
        assert_eq!(out, [4, -40, 6, -58]);
        // Saturation.
        let big = [Requant::new(1 << 30, -12); 2]; // × 2048
        linear_i8(&x, 2, &w, &bias, &big, false, &mut out);
        assert_eq!(out, [16384, -32768, 24576, -32768]);
    }

    #[test]
    fn linear_i16_hand_vectors() {
        let x = [1000, -2000, 3000];
        let w = [30000, 20000, -10000];
        let bias = [7];
        let rq = [Requant::from_f64(1.0 / 65536.0).unwrap()];
        let mut out = [0i16; 1];
        linear_i16(&x, 1, &w, &bias, &rq, false, &mut out);
        // (3e7 - 4e7 - 3e7 + 7) / 65536 = -610.35 → -610.
        assert_eq!(out, [-610]);
    }

    /// All-maximum inputs: the i32 limit is 516 terms, so d_in = 1024 would
    /// wrap in a plain i32 accumulator.
    #[test]
    fn linear_i8_adversarial_all_max() {
        for d_in in [256usize, 516, 517, 1024] {
            for (xv, wv) in [
                (32767i16, 127i8),
                (-32768, -128),
                (32767, -128),
                (-32768, 127),
            ] {
                let rows = 5;
                let x = vec![xv; rows * d_in];
                let w = vec![wv; 2 * d_in];
                let bias = [12_345, -12_345];
                let exact = d_in as i128 * i128::from(xv) * i128::from(wv);
                let scale = 1.0 / (exact.unsigned_abs() as f64 / 30000.0);
                let rq = [Requant::from_f64(scale).unwrap(); 2];
                let mut out = vec![0i16; rows * 2];
                linear_i8(&x, rows, &w, &bias, &rq, false, &mut out);
                for r in 0..rows {
                    for o in 0..2 {
                        let want = model(exact, bias[o], rq[o], false);
                        assert_eq!(out[r * 2 + o], want, "d_in {d_in} x {xv} w {wv}");
                        // Not saturated: the test exercises the accumulator.
                        assert!(want.unsigned_abs() < 32767, "{want}");
                    }
                }
                if d_in > 516 {
                    assert!(exact.abs() > i128::from(i32::MAX));
                }
            }
        }
    }

    #[test]
    fn linear_i16_adversarial_all_max() {
        for d_in in [256usize, 1024] {
            let x = vec![i16::MIN; 3 * d_in];
            let w = vec![i16::MIN; d_in];
            let exact = d_in as i128 * (1 << 30);
            let rq = [Requant::from_f64(20000.0 / exact as f64).unwrap()];
            let mut out = [0i16; 3];
            linear_i16(&x, 3, &w, &[-5], &rq, false, &mut out);
            assert_eq!(out, [model(exact, -5, rq[0], false); 3]);
            assert_eq!(out[0], 20000);
        }
    }

    /// The signature shared by [`linear_i8`] and [`linear_i16`].
    type LinearFn<W> = fn(&[i16], usize, &[W], &[i32], &[Requant], bool, &mut [i16]);

    fn check_linear_random<W: Copy + Into<i128>>(
        seed: u64,
        draw: fn(&mut Rng) -> W,
        kernel: LinearFn<W>,
    ) {
        let mut rng = Rng(seed);
        let mut worst = 0.0f64;
        for case in 0..400 {
            let rows = 1 + rng.below(9) as usize;
            let d_in = match rng.below(4) {
                0 => 1 + rng.below(8) as usize,
                1 => 500 + rng.below(100) as usize,
                _ => rng.below(300) as usize,
            };
            let d_out = 1 + rng.below(6) as usize;
            let relu = rng.below(2) == 0;
            let x: Vec<i16> = (0..rows * d_in).map(|_| rng.i16()).collect();
            let w: Vec<W> = (0..d_out * d_in).map(|_| draw(&mut rng)).collect();
            let bias: Vec<i32> = (0..d_out)
                .map(|_| (rng.next() as i32) >> rng.below(32))
                .collect();
            let rq: Vec<Requant> = (0..d_out)
                .map(|_| Requant::from_f64(rng.scale()).unwrap())
                .collect();
            let mut out = vec![0i16; rows * d_out];
            kernel(&x, rows, &w, &bias, &rq, relu, &mut out);
            for r in 0..rows {
                for o in 0..d_out {
                    let sum: i128 = (0..d_in)
                        .map(|k| i128::from(x[r * d_in + k]) * w[o * d_in + k].into())
                        .sum();
                    let got = out[r * d_out + o];
                    assert_eq!(
                        got,
                        model(sum, bias[o], rq[o], relu),
                        "case {case} r {r} o {o}"
                    );
                    // The f64 model: within 0.5 LSB of the clamped real value.
                    let real = (sum + i128::from(bias[o])) as f64 * rq[o].to_f64();
                    let lo = if relu { 0.0 } else { -32768.0 };
                    let err = (f64::from(got) - real.clamp(lo, 32767.0)).abs();
                    worst = worst.max(err);
                    assert!(err <= 0.5 + 1e-9, "case {case}: {got} vs {real}");
                }
            }
        }
        assert!(worst <= 0.5 + 1e-9);
    }

    #[test]
    fn linear_i8_random_vs_models() {
        check_linear_random(11, Rng::i8, linear_i8);
    }

    #[test]
    fn linear_i16_random_vs_models() {
        check_linear_random(12, Rng::i16, linear_i16);
    }

    #[test]
    fn linear_mismatched_lengths_use_common_prefix() {
        let rq = [Requant::IDENTITY; 3];
        let x = [1, 2, 3, 4, 5, 6]; // rows 2, d_in 3
        let w = [1, 1, 1, 2, 2, 2, 3, 3, 3];
        // Short weights: only channel 0 has a whole row.
        let mut out = [99i16; 6];
        linear_i8(&x, 2, &w[..5], &[0; 3], &rq, false, &mut out);
        assert_eq!(out, [6, 99, 99, 15, 99, 99]);
        // Short bias / requant.
        let mut out = [99i16; 6];
        linear_i8(&x, 2, &w, &[0, 0], &rq, false, &mut out);
        assert_eq!(out, [6, 12, 99, 15, 30, 99]);
        let mut out = [99i16; 6];
        linear_i8(&x, 2, &w, &[0; 3], &rq[..1], false, &mut out);
        assert_eq!(out, [6, 99, 99, 15, 99, 99]);
        // Extra x beyond rows · d_in (7 / 2 = 3) is ignored.
        let x7 = [1, 2, 3, 4, 5, 6, 7];
        let mut out = [99i16; 6];
        linear_i8(&x7, 2, &w, &[0; 3], &rq, false, &mut out);
        assert_eq!(out, [6, 12, 18, 15, 30, 45]);
        // Long bias and requant: only d_out = out.len() / rows channels.
        let mut out = [99i16; 4];
        linear_i8(&x, 2, &w, &[0; 3], &rq, false, &mut out);
        assert_eq!(out, [6, 12, 15, 30]);
        // rows = 0, empty slices, d_in = 0 (bias only).
        linear_i8(&x, 0, &w, &[0; 3], &rq, false, &mut out);
        linear_i8(&[], 3, &[], &[], &[], false, &mut []);
        let mut out = [99i16; 4];
        linear_i8(&[], 2, &[], &[5, -7], &rq, false, &mut out);
        assert_eq!(out, [5, -7, 5, -7]);
        let mut out = [99i16; 4];
        linear_i16(&[1], 2, &[1, 1], &[5, -7], &rq, true, &mut out);
        assert_eq!(out, [5, 0, 5, 0]);
    }

    #[test]
    fn adjacency_hand_vectors() {
        // J = 2, d = 3, a in Q3.12: [[1, 0.5], [0, -1]].
        let a = [4096, 2048, 0, -4096];
        let h = [10, -20, 3, 100, 200, -7];
        let mut out = [0i16; 6];
        matmul_adjacency(&a, 2, &h, 12, &mut out);
        // row 0: 10+50 = 60, -20+100 = 80, 3-3.5 = -0.5 → 0; row 1: -h[1].
        assert_eq!(out, [60, 80, 0, -100, -200, 7]);
        // Saturation.
        let a = [4096 * 7, 4096 * 7, 0, 0];
        let h = [30000, -30000, 1, 30000, -30000, 1];
        let mut out = [0i16; 6];
        matmul_adjacency(&a, 2, &h, 12, &mut out);
        assert_eq!(out, [32767, -32768, 14, 0, 0, 0]);
    }

    #[test]
    fn adjacency_random_vs_model() {
        let mut rng = Rng(13);
        for case in 0..300 {
            let j = 1 + rng.below(26) as usize;
            let d = 1 + rng.below(40) as usize;
            let frac = rng.below(16) as u32;
            let a: Vec<i16> = (0..j * j)
                .map(|_| if rng.below(3) == 0 { 0 } else { rng.i16() })
                .collect();
            let h: Vec<i16> = (0..j * d).map(|_| rng.i16()).collect();
            let mut out = vec![0i16; j * d];
            matmul_adjacency(&a, j, &h, frac, &mut out);
            for r in 0..j {
                for c in 0..d {
                    let sum: i128 = (0..j)
                        .map(|k| i128::from(a[r * j + k]) * i128::from(h[k * d + c]))
                        .sum();
                    let want = round_ref(sum, frac as i32).clamp(-32768, 32767) as i16;
                    assert_eq!(out[r * d + c], want, "case {case} r {r} c {c}");
                }
            }
        }
    }

    #[test]
    fn adjacency_mismatched_lengths() {
        let h = [1, 2, 3, 4]; // J = 2, d = 2
        let mut out = [99i16; 4];
        matmul_adjacency(&[1, 1, 1], 2, &h, 0, &mut out); // one whole row of a
        assert_eq!(out, [4, 6, 99, 99]);
        let mut out = [99i16; 3];
        matmul_adjacency(&[1, 0, 0, 1], 2, &h, 0, &mut out); // one whole row of out
        assert_eq!(out, [1, 2, 99]);
        matmul_adjacency(&[1, 0, 0, 1], 0, &h, 0, &mut out);
        matmul_adjacency(&[1, 0, 0, 1], 2, &[1], 0, &mut out); // d = 0
        matmul_adjacency(&[], 2, &h, 0, &mut []);
        assert_eq!(out, [1, 2, 99]);
    }
}
