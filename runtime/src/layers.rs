//! Blob layers on top of [`crate::kernels`]: a linear layer read straight
//! from its blob record (all outputs, a range of outputs, or partial sums
//! over a range of inputs), the BN1 affine, format conversions.
//!
//! The linear layers are the kernels' operations ([`kernels::linear`],
//! [`kernels::linear_partial`]), called here by name only: how a layer is
//! blocked for a target is the kernels' business. Numerics are those of
//! the kernels: exact integer accumulation, one
//! [`crate::fixed::Requant::apply`] (round half up), saturation to `i16`.

use crate::fixed::{round_shift_i64, saturate_i16_i64};
use crate::format::{read_i16, read_i32, Affine, Linear, ACC_WORDS};
use crate::kernels;
use crate::kernels::portable::linear::requantize;

/// `y = W x + b` of a blob layer for `rows` rows of `x` (`[rows, inputs]`)
/// into `out` (`[rows, outputs]`), optional relu. `scratch` holds one
/// widened weight row (`inputs` words). Lengths were validated by the
/// loader; mismatches only shorten the work (never a panic).
pub fn linear(
    l: &Linear<'_>,
    x: &[i16],
    rows: usize,
    relu: bool,
    out: &mut [i16],
    scratch: &mut [i16],
) {
    let d_out = usize::from(l.outputs);
    linear_range(l, x, rows, 0, d_out, relu, out, d_out, scratch);
}

/// Outputs `o0 .. o0 + n` of a blob layer for `rows` rows of `x`
/// (`[rows, inputs]`) into a tile of row stride `stride`: the operation
/// [`kernels::linear`] (its documentation states the contract).
#[allow(clippy::too_many_arguments)]
#[inline]
pub fn linear_range(
    l: &Linear<'_>,
    x: &[i16],
    rows: usize,
    o0: usize,
    n: usize,
    relu: bool,
    out: &mut [i16],
    stride: usize,
    scratch: &mut [i16],
) {
    kernels::linear(l, x, rows, o0, n, relu, out, stride, scratch);
}

/// The `i64` partial sum `i` of an accumulator buffer (four `i16` words,
/// least significant first; 0 past the end).
#[inline]
pub fn acc_get(acc: &[i16], i: usize) -> i64 {
    let Some(w) = acc.get(ACC_WORDS * i..ACC_WORDS * (i + 1)) else {
        return 0;
    };
    w.iter()
        .rev()
        .fold(0u64, |v, &h| (v << 16) | u64::from(h as u16)) as i64
}

/// Stores `v` as partial sum `i` of an accumulator buffer.
#[inline]
pub fn acc_set(acc: &mut [i16], i: usize, v: i64) {
    if let Some(w) = acc.get_mut(ACC_WORDS * i..ACC_WORDS * (i + 1)) {
        for (k, h) in w.iter_mut().enumerate() {
            *h = (v >> (16 * k)) as u16 as i16;
        }
    }
}

/// Adds to `acc` the contribution of inputs `k0 .. k0 + nk` of every
/// output of `l`: the operation [`kernels::linear_partial`] (its
/// documentation states the contract); [`finish`] requantizes the sums.
#[inline]
pub fn accumulate(
    l: &Linear<'_>,
    x: &[i16],
    rows: usize,
    k0: usize,
    nk: usize,
    acc: &mut [i16],
    scratch: &mut [i16],
) {
    kernels::linear_partial(l, x, rows, k0, nk, acc, scratch);
}

/// `out[r][o] = sat16(requant[o](acc[r][o] + b[o]))` (relu if asked) for
/// the partial sums of [`accumulate`].
pub fn finish(l: &Linear<'_>, acc: &[i16], rows: usize, relu: bool, out: &mut [i16]) {
    let d_out = usize::from(l.outputs);
    for o in 0..d_out {
        let b = i64::from(l.bias(o));
        let rq = l.requant(o);
        for r in 0..rows {
            let i = r * d_out + o;
            if let Some(dst) = out.get_mut(i) {
                *dst = requantize(acc_get(acc, i).wrapping_add(b), rq, relu);
            }
        }
    }
}

/// BN1 + relu in place on `[rows, c]`:
/// `y = max(0, sat16(round((x · mult + offset) / 2^shift)))`.
pub fn affine_relu(a: &Affine<'_>, x: &mut [i16], c: usize) {
    if c == 0 {
        return;
    }
    for row in x.chunks_exact_mut(c) {
        for (o, v) in row.iter_mut().enumerate() {
            let m = i64::from(read_i32(a.mult, 4 * o));
            let off = i64::from(read_i32(a.offset, 4 * o));
            let y = round_shift_i64(i64::from(*v) * m + off, u32::from(a.shift));
            *v = saturate_i16_i64(y).max(0);
        }
    }
}

/// A value with `from` fraction bits in `to` fraction bits (round half up
/// when narrowing, saturating when widening).
#[inline]
pub fn convert(v: i32, from: u8, to: u8) -> i16 {
    let v = i64::from(v);
    if from >= to {
        saturate_i16_i64(round_shift_i64(v, u32::from(from - to)))
    } else {
        saturate_i16_i64(v << u32::from((to - from).min(32)))
    }
}

/// Decodes `n` `i16` LE values of `src` into `dst`.
pub fn decode_i16(src: &[u8], dst: &mut [i16]) {
    for (i, d) in dst.iter_mut().enumerate() {
        *d = read_i16(src, i);
    }
}

#[cfg(test)]
pub(crate) mod tests {
    extern crate std;
    use super::*;
    use crate::fixed::Requant;
    use crate::format::REQUANT_BYTES;
    use crate::kernels::pack_i8_row;
    use crate::kernels::packed_index;
    use crate::kernels::parts::QUAD;
    use crate::kernels::portable::linear::{paired, paired16, quad};
    use crate::kernels::{OUT_BLOCK, SMALL_INPUTS};
    use std::vec;
    use std::vec::Vec;

    use crate::test_rng::Rng;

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

    /// An owned layer in the blob layout, with its natural-order weights.
    struct Layer {
        bits: u8,
        o: usize,
        i: usize,
        natural: Vec<i32>,
        w: Vec<u8>,
        b: Vec<u8>,
        rq: Vec<u8>,
        bias: Vec<i32>,
        requant: Vec<Requant>,
    }

    impl Layer {
        fn random(rng: &mut Rng, bits: u8, o: usize, i: usize) -> Self {
            let natural: Vec<i32> = (0..o * i)
                .map(|_| match bits {
                    16 => i32::from(rng.i16()),
                    // Every nibble, -8 ..= 7.
                    4 => i32::from(rng.i8() >> 4),
                    _ => i32::from(rng.i8()),
                })
                .collect();
            let mut w = Vec::new();
            for row in natural.chunks(i.max(1)).take(o) {
                if bits == 16 {
                    w.extend(row.iter().flat_map(|&v| (v as i16).to_le_bytes()));
                } else if bits == 4 {
                    let nat: Vec<i8> = row.iter().map(|&v| v as i8).collect();
                    let mut p = vec![0u8; kernels::i4_row_bytes(i)];
                    assert!(kernels::pack_i4_row(&nat, &mut p));
                    w.extend_from_slice(&p);
                } else {
                    let nat: Vec<i8> = row.iter().map(|&v| v as i8).collect();
                    let mut p = vec![0u8; i];
                    pack_i8_row(&nat, &mut p);
                    w.extend_from_slice(&p);
                }
            }
            let bias: Vec<i32> = (0..o)
                .map(|_| (rng.next() as i32) >> rng.below(32))
                .collect();
            let requant: Vec<Requant> = (0..o)
                .map(|_| Requant::from_f64(rng.scale()).unwrap())
                .collect();
            let mut rq = Vec::new();
            for r in &requant {
                rq.extend_from_slice(&r.multiplier.to_le_bytes());
                rq.push(r.shift as u8);
            }
            Self {
                bits,
                o,
                i,
                natural,
                w,
                b: bias.iter().flat_map(|v| v.to_le_bytes()).collect(),
                rq,
                bias,
                requant,
            }
        }

        fn rec(&self) -> Linear<'_> {
            assert_eq!(self.rq.len(), REQUANT_BYTES * self.o);
            Linear {
                bits: self.bits,
                outputs: self.o as u16,
                inputs: self.i as u16,
                out_frac: 0,
                weight: &self.w,
                bias: &self.b,
                requant: &self.rq,
            }
        }

        /// The exact sum of output `o` for input row `x`.
        fn sum(&self, o: usize, x: &[i16]) -> i128 {
            (0..self.i)
                .map(|k| i128::from(x[k]) * i128::from(self.natural[o * self.i + k]))
                .sum()
        }
    }

    #[test]
    fn linear_hand_vectors() {
        // rows = 2, d_in = 3, d_out = 2, scale 1; natural weights
        // [[1, 0, -1], [2, 3, 4]] (fewer than four inputs: stored as is).
        let x = [1, 2, 3, -4, 5, -6];
        let w = [1u8, 0, (-1i8) as u8, 2, 3, 4];
        let b: Vec<u8> = [10i32, -100].iter().flat_map(|v| v.to_le_bytes()).collect();
        let one = [0u8, 0, 0, 0x40, 0xFF]; // 2^30 · 2^-30
        let rq: Vec<u8> = one.iter().chain(&one).copied().collect();
        let l = Linear {
            bits: 8,
            outputs: 2,
            inputs: 3,
            out_frac: 0,
            weight: &w,
            bias: &b,
            requant: &rq,
        };
        let mut out = [0i16; 4];
        let mut scratch = [0i16; 3];
        linear(&l, &x, 2, false, &mut out, &mut scratch);
        // row 0: 1-3+10 = 8, 2+6+12-100 = -80; row 1: -4+6+10 = 12, -8+15-24-100 = -117.
        assert_eq!(out, [8, -80, 12, -117]);
        linear(&l, &x, 2, true, &mut out, &mut scratch);
        assert_eq!(out, [8, 0, 12, 0]);
        // Output 1 only, into a [2, 1] tile.
        let mut tile = [0i16; 2];
        linear_range(&l, &x, 2, 1, 1, false, &mut tile, 1, &mut scratch);
        assert_eq!(tile, [-80, -117]);
    }

    /// The blob layers against the i128 model on random shapes: rows not a
    /// multiple of anything, `d_in` not a multiple of 4, `d_in > 256`, both
    /// weight widths, whole layers, output ranges and input splits.
    #[test]
    pub(crate) fn layers_random_vs_model() {
        random_layers_vs_model(31, 300, |rng| if rng.below(2) == 0 { 8 } else { 16 });
    }

    /// 16-bit layers whose sums pass `i32` on some joints and not on
    /// others (weights near 3000 of one sign; even joints' activations
    /// near 4000, odd ones small), each lane's bound still met: on AVX2 the
    /// four-row kernel's `i32` and `i64` forms side by side in one quad,
    /// and on every target the model's integers, whole layers and output
    /// ranges.
    #[test]
    pub(crate) fn w16_quads_past_i32_vs_model() {
        let mut rng = Rng(36);
        for case in 0..60 {
            let d_in = [64usize, 256, 512][case % 3];
            let rows = [25usize, 32, 7, 1][case % 4];
            let d_out = 4 + rng.below(37) as usize;
            let relu = case % 2 == 0;
            let mut l = Layer::random(&mut rng, 16, d_out, d_in);
            for v in l.natural.iter_mut() {
                *v = 3000 + i32::from(rng.i16() >> 6);
            }
            l.w = l
                .natural
                .iter()
                .flat_map(|&v| (v as i16).to_le_bytes())
                .collect();
            let x: Vec<i16> = (0..rows * d_in)
                .map(|k| {
                    if (k / d_in).is_multiple_of(2) {
                        4000 + (rng.i16() >> 8)
                    } else {
                        rng.i16() >> 8
                    }
                })
                .collect();
            let o0 = rng.below(d_out as u64) as usize;
            let n = d_out - o0;
            let mut scratch = vec![0i16; 2 * d_in];
            let mut out = vec![7i16; rows * d_out];
            linear(&l.rec(), &x, rows, relu, &mut out, &mut scratch);
            let mut tile = vec![7i16; rows * n];
            linear_range(&l.rec(), &x, rows, o0, n, relu, &mut tile, n, &mut scratch);
            for r in 0..rows {
                for o in 0..d_out {
                    let want = model(
                        l.sum(o, &x[r * d_in..(r + 1) * d_in]),
                        l.bias[o],
                        l.requant[o],
                        relu,
                    );
                    assert_eq!(out[r * d_out + o], want, "case {case} r {r} o {o}");
                    if o >= o0 {
                        assert_eq!(tile[r * n + o - o0], want, "case {case} r {r} o {o} range");
                    }
                }
            }
        }
    }

    /// [`layers_random_vs_model`] with packed `i4` weights: every path a
    /// layer can take (rows, output-blocked, ranges, input splits at any
    /// nibble) gives the model's integers.
    #[test]
    pub(crate) fn int4_layers_vs_model() {
        random_layers_vs_model(34, 300, |_| 4);
    }

    /// The path that runs `i8` layers of 10 or 25 inputs (the G-GRU input
    /// gates of the small-flash profile) through the fused `i16` pairs on
    /// Cortex-M4/M7 (`paired8_as_w16`; there the pairs are assembly, which
    /// `firmware/run.sh kernels` checks against the portable pairs run
    /// here): the model's integers, odd output counts and tiles included,
    /// the outputs it leaves untouched.
    #[test]
    fn int8_small_layers_as_w16_pairs() {
        let mut rng = Rng(35);
        let mut whole = 0;
        for case in 0..200 {
            let d_in = [10usize, 25][case % 2];
            let rows = 1 + rng.below(30) as usize;
            let d_out = 1 + rng.below(40) as usize;
            let relu = rng.below(2) == 0;
            let l = Layer::random(&mut rng, 8, d_out, d_in);
            let x: Vec<i16> = (0..rows * d_in).map(|_| rng.i16()).collect();
            let o0 = rng.below(d_out as u64) as usize;
            let n = 1 + rng.below((d_out - o0) as u64) as usize;
            let stride = n + 1;
            let mut tile = vec![7i16; rows * stride];
            let end = o0 + n;
            let next = crate::kernels::portable::linear::paired8_as_w16(
                &l.rec(),
                &x,
                rows,
                o0,
                end,
                relu,
                &mut tile,
                stride,
            );
            // It may stop at a pair whose requantizers lack the kernel's
            // form (random ones here; the caller then runs the rest).
            assert!(
                next >= o0 && next <= end,
                "case {case}: {next} outside {o0}..={end}"
            );
            assert!((next - o0).is_multiple_of(2));
            whole += usize::from(next + 1 >= end);
            for r in 0..rows {
                for k in 0..stride {
                    let got = tile[r * stride + k];
                    if o0 + k < next {
                        let o = o0 + k;
                        let want = model(
                            l.sum(o, &x[r * d_in..(r + 1) * d_in]),
                            l.bias[o],
                            l.requant[o],
                            relu,
                        );
                        assert_eq!(got, want, "case {case} r {r} o {o}");
                    } else {
                        assert_eq!(got, 7, "case {case}: wrote column {k}");
                    }
                }
            }
        }
        assert!(whole > 50, "only {whole} of 200 layers ran to the end");
    }

    fn random_layers_vs_model(seed: u64, cases: usize, pick_bits: impl Fn(&mut Rng) -> u8) {
        let mut rng = Rng(seed);
        for case in 0..cases {
            let bits = pick_bits(&mut rng);
            let rows = 1 + rng.below(70) as usize;
            let d_in = match rng.below(5) {
                0 => 1 + rng.below(8) as usize,
                1 => 250 + rng.below(300) as usize,
                2 => 1 + rng.below(SMALL_INPUTS as u64) as usize,
                _ => 1 + rng.below(300) as usize,
            };
            let d_out = 1 + rng.below(20) as usize;
            let relu = rng.below(2) == 0;
            let l = Layer::random(&mut rng, bits, d_out, d_in);
            let x: Vec<i16> = (0..rows * d_in).map(|_| rng.i16()).collect();
            let want = |r: usize, o: usize| {
                model(
                    l.sum(o, &x[r * d_in..(r + 1) * d_in]),
                    l.bias[o],
                    l.requant[o],
                    relu,
                )
            };
            // One row of scratch (the dot path), and room for the
            // output-blocked path of small layers.
            let mut scratch = vec![0i16; d_in];
            let mut out = vec![0i16; rows * d_out];
            linear(&l.rec(), &x, rows, relu, &mut out, &mut scratch);
            for r in 0..rows {
                for o in 0..d_out {
                    assert_eq!(out[r * d_out + o], want(r, o), "case {case} r {r} o {o}");
                }
            }
            let mut big = vec![0i16; OUT_BLOCK * d_in];
            let mut out_b = vec![0i16; rows * d_out];
            linear(&l.rec(), &x, rows, relu, &mut out_b, &mut big);
            assert_eq!(out_b, out, "case {case} blocked (d_in {d_in})");
            // A range of outputs into a tile.
            let o0 = rng.below(d_out as u64) as usize;
            let n = 1 + rng.below((d_out - o0) as u64) as usize;
            let mut tile = vec![0i16; rows * n];
            linear_range(&l.rec(), &x, rows, o0, n, relu, &mut tile, n, &mut scratch);
            for r in 0..rows {
                for k in 0..n {
                    assert_eq!(tile[r * n + k], want(r, o0 + k), "case {case} range");
                }
            }
            // The inputs split at a random point (any alignment), summed
            // through the accumulator buffer.
            let cut = rng.below(d_in as u64 + 1) as usize;
            let mut acc = vec![0i16; ACC_WORDS * rows * d_out];
            for (k0, nk) in [(0, cut), (cut, d_in - cut)] {
                let part: Vec<i16> = (0..rows)
                    .flat_map(|r| x[r * d_in + k0..r * d_in + k0 + nk].iter().copied())
                    .collect();
                accumulate(&l.rec(), &part, rows, k0, nk, &mut acc, &mut scratch);
            }
            let mut out2 = vec![0i16; rows * d_out];
            finish(&l.rec(), &acc, rows, relu, &mut out2);
            assert_eq!(out2, out, "case {case} split at {cut}");
        }
    }

    /// [`kernels::linear_sums`] then [`kernels::linear_tail`] against
    /// [`linear`] on random layers: both widths, tails short enough for
    /// the output-blocked path and longer ones, every split point, output
    /// ranges; and the sums refused when one does not fit `i32`.
    #[test]
    pub(crate) fn tail_after_sums_is_linear() {
        let mut rng = Rng(34);
        for case in 0..300 {
            let bits = if rng.below(2) == 0 { 8 } else { 16 };
            let rows = 1 + rng.below(30) as usize;
            let d_in = 1 + rng.below(if case % 3 == 0 { 80 } else { 30 }) as usize;
            let d_out = 1 + rng.below(40) as usize;
            let k0 = rng.below(d_in as u64 + 1) as usize;
            let relu = rng.below(2) == 0;
            let l = Layer::random(&mut rng, bits, d_out, d_in);
            // Small activations before k0 (their sums fit i32), any after.
            let x: Vec<i16> = (0..rows * d_in)
                .map(|i| {
                    if i % d_in < k0 {
                        rng.i16() >> 6
                    } else {
                        rng.i16()
                    }
                })
                .collect();
            let mut scratch = vec![0i16; OUT_BLOCK * d_in.max(1)];
            let mut want = vec![0i16; rows * d_out];
            linear(&l.rec(), &x, rows, relu, &mut want, &mut scratch);
            let mut sums = vec![0i32; rows * d_out];
            assert!(
                kernels::linear_sums(&l.rec(), &x, rows, k0, &mut sums, &mut scratch),
                "case {case}"
            );
            let o0 = rng.below(d_out as u64) as usize;
            let n = 1 + rng.below((d_out - o0) as u64) as usize;
            let mut tile = vec![i16::MIN; rows * n];
            kernels::linear_tail(
                &l.rec(),
                &sums,
                k0,
                &x,
                rows,
                o0,
                n,
                relu,
                &mut tile,
                n,
                &mut scratch,
            );
            for r in 0..rows {
                for k in 0..n {
                    let w = want[r * d_out + o0 + k];
                    assert_eq!(tile[r * n + k], w, "case {case} r {r} o {} k0 {k0}", o0 + k);
                }
            }
        }
        // 16-bit extremes over 3 inputs: 3 · 2³⁰ does not fit i32.
        let mut l = Layer::random(&mut rng, 16, 2, 5);
        l.w = [i16::MIN; 10]
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        let x = [i16::MIN; 10];
        let mut sums = [0i32; 4];
        assert!(!kernels::linear_sums(
            &l.rec(),
            &x,
            2,
            3,
            &mut sums,
            &mut [0; 5]
        ));
        assert!(kernels::linear_sums(
            &l.rec(),
            &x,
            2,
            1,
            &mut sums,
            &mut [0; 5]
        ));
        assert_eq!(sums, [1 << 30; 4]);
        // Too few sums, inputs or scratch: refused.
        assert!(!kernels::linear_sums(
            &l.rec(),
            &x,
            2,
            1,
            &mut sums[..3],
            &mut [0; 5]
        ));
        assert!(!kernels::linear_sums(
            &l.rec(),
            &x,
            2,
            6,
            &mut sums,
            &mut [0; 6]
        ));
        assert!(!kernels::linear_sums(
            &l.rec(),
            &x,
            2,
            2,
            &mut sums,
            &mut [0; 1]
        ));
    }

    /// [`kernels::linear_tail`] of 16-bit layers shaped like the G-GRU input
    /// layers (a tail of 1 to 4 inputs after kept sums, weights, biases and
    /// inputs of their magnitudes), where the fused whole-block path runs
    /// (AVX2 while in force), against [`linear`]: any first output and
    /// count (whole and partial blocks), 1 to 32 rows, and tails holding
    /// `-32768` (rows the fused kernel leaves to the general path).
    #[test]
    pub(crate) fn tail_blocks_are_linear() {
        let mut rng = Rng(35);
        for case in 0..300 {
            let nk = 1 + rng.below(4) as usize;
            let d_in = nk + 1 + rng.below(24) as usize;
            let k0 = d_in - nk;
            let d_out = 16 + rng.below(48) as usize;
            let rows = 1 + rng.below(32) as usize;
            let relu = rng.below(2) == 0;
            let mut l = Layer::random(&mut rng, 16, d_out, d_in);
            for v in l.natural.iter_mut() {
                *v >>= 3;
            }
            l.w = l
                .natural
                .iter()
                .flat_map(|&v| (v as i16).to_le_bytes())
                .collect();
            for b in l.bias.iter_mut() {
                *b >>= 2;
            }
            l.b = l.bias.iter().flat_map(|b| b.to_le_bytes()).collect();
            let mut x: Vec<i16> = (0..rows * d_in)
                .map(|i| {
                    if i % d_in < k0 {
                        rng.i16() >> 6
                    } else {
                        rng.i16() >> 2
                    }
                })
                .collect();
            if case % 4 == 0 {
                let r = rng.below(rows as u64) as usize;
                x[r * d_in + k0 + rng.below(nk as u64) as usize] = i16::MIN;
            }
            let mut scratch = vec![0i16; OUT_BLOCK * d_in];
            let mut want = vec![0i16; rows * d_out];
            linear(&l.rec(), &x, rows, relu, &mut want, &mut scratch);
            let mut sums = vec![0i32; rows * d_out];
            assert!(
                kernels::linear_sums(&l.rec(), &x, rows, k0, &mut sums, &mut scratch),
                "case {case}"
            );
            let o0 = [0, 16, rng.below(d_out as u64) as usize][case % 3].min(d_out - 1);
            let n = d_out - o0 - rng.below(2) as usize * rng.below((d_out - o0) as u64) as usize;
            let mut tile = vec![i16::MIN; rows * n];
            kernels::linear_tail(
                &l.rec(),
                &sums,
                k0,
                &x,
                rows,
                o0,
                n,
                relu,
                &mut tile,
                n,
                &mut scratch,
            );
            for r in 0..rows {
                for k in 0..n {
                    let w = want[r * d_out + o0 + k];
                    assert_eq!(tile[r * n + k], w, "case {case} r {r} o {} k0 {k0}", o0 + k);
                }
            }
        }
    }

    /// The two-rows-per-pass path (Cortex-M4/M7's) against the model on any
    /// target: every output it computes is exact, and it stops at the right
    /// output for odd counts.
    #[test]
    fn paired_path_vs_model() {
        paired_vs_model(32, 8);
    }

    fn paired_vs_model(seed: u64, bits: u8) {
        let mut rng = Rng(seed);
        for case in 0..150 {
            let rows = 1 + rng.below(40) as usize;
            let d_in = 4 * (1 + rng.below(64) as usize);
            let d_out = 1 + rng.below(20) as usize;
            let relu = rng.below(2) == 0;
            let l = Layer::random(&mut rng, bits, d_out, d_in);
            let x: Vec<i16> = (0..rows * d_in).map(|_| rng.i16()).collect();
            let o0 = rng.below(d_out as u64) as usize;
            let n = d_out - o0;
            let mut tile = vec![i16::MIN; rows * n];
            let mut scratch = vec![0i16; 2 * d_in];
            let done = paired(
                &l.rec(),
                &x,
                rows,
                o0,
                d_out,
                relu,
                &mut tile,
                n,
                &mut scratch,
            );
            assert_eq!(done, o0 + n / 2 * 2, "case {case}");
            for r in 0..rows {
                for o in o0..done {
                    let want = model(
                        l.sum(o, &x[r * d_in..(r + 1) * d_in]),
                        l.bias[o],
                        l.requant[o],
                        relu,
                    );
                    assert_eq!(tile[r * n + o - o0], want, "case {case} r {r} o {o}");
                }
            }
            // Scratch too short: nothing done.
            let done = paired(
                &l.rec(),
                &x,
                rows,
                o0,
                d_out,
                relu,
                &mut tile,
                n,
                &mut [0; 3],
            );
            assert_eq!(done, o0);
        }
    }

    /// The four-rows-per-pass path (AVX2 builds') against the model on any
    /// target (the portable fallback elsewhere): every output it computes
    /// is exact, it stops before the last `n mod 4` outputs, and input
    /// widths the AVX2 kernel refuses (not a multiple of 16) still give
    /// exact sums through the fallback.
    #[test]
    pub(crate) fn quad_path_vs_model() {
        let mut rng = Rng(33);
        for case in 0..150 {
            let rows = 1 + rng.below(40) as usize;
            let d_in = if rng.below(4) == 0 {
                1 + rng.below(256) as usize
            } else {
                16 * (1 + rng.below(16) as usize)
            };
            let d_out = 1 + rng.below(20) as usize;
            let relu = rng.below(2) == 0;
            let mut l = Layer::random(&mut rng, 8, d_out, d_in);
            if case % 3 == 0 {
                // Extreme weights and activations: the i32 bound.
                for (k, b) in l.w.iter_mut().enumerate() {
                    *b = if k % 2 == 0 { 0x80 } else { 0x7F };
                }
                for (k, v) in l.natural.iter_mut().enumerate() {
                    let packed = (k / d_in) * d_in + packed_index(k % d_in, d_in);
                    *v = i32::from(l.w[packed] as i8);
                }
                // Biases at the i32 limits: some biased sums leave i32.
                for (o, b) in l.bias.iter_mut().enumerate() {
                    *b = [i32::MAX - o as i32, i32::MIN + o as i32, 7][o % 3];
                }
                l.b = l.bias.iter().flat_map(|v| v.to_le_bytes()).collect();
            }
            let x: Vec<i16> = (0..rows * d_in)
                .map(|k| {
                    if case % 3 == 0 {
                        [i16::MIN, i16::MAX][k % 2]
                    } else {
                        rng.i16()
                    }
                })
                .collect();
            let o0 = rng.below(d_out as u64) as usize;
            let n = d_out - o0;
            let mut tile = vec![i16::MIN; rows * n];
            let done = quad(&l.rec(), &x, rows, o0, d_out, relu, &mut tile, n);
            assert_eq!(done, o0 + n / QUAD * QUAD, "case {case}");
            for r in 0..rows {
                for o in o0..done {
                    let want = model(
                        l.sum(o, &x[r * d_in..(r + 1) * d_in]),
                        l.bias[o],
                        l.requant[o],
                        relu,
                    );
                    assert_eq!(tile[r * n + o - o0], want, "case {case} r {r} o {o}");
                }
            }
        }
    }

    /// The fused `i16` pair path (Cortex-M4/M7's) against the model on any
    /// target, at the G-GRUs' widths and others.
    #[test]
    fn paired16_path_vs_model() {
        let mut rng = Rng(33);
        for case in 0..150 {
            let rows = 1 + rng.below(30) as usize;
            let d_in = [10, 25, 1, 7, 40][rng.below(5) as usize];
            let d_out = 1 + rng.below(20) as usize;
            let relu = rng.below(2) == 0;
            let l = Layer::random(&mut rng, 16, d_out, d_in);
            let x: Vec<i16> = (0..rows * d_in).map(|_| rng.i16()).collect();
            let o0 = rng.below(d_out as u64) as usize;
            let n = d_out - o0;
            let mut tile = vec![i16::MIN; rows * n];
            let done = paired16(&l.rec(), &x, rows, o0, d_out, relu, &mut tile, n);
            assert!(done >= o0 && done <= d_out, "case {case}");
            for r in 0..rows {
                for o in o0..done {
                    let want = model(
                        l.sum(o, &x[r * d_in..(r + 1) * d_in]),
                        l.bias[o],
                        l.requant[o],
                        relu,
                    );
                    assert_eq!(tile[r * n + o - o0], want, "case {case} r {r} o {o}");
                }
            }
        }
    }

    #[test]
    fn linear_mismatched_lengths_never_panic() {
        let mut rng = Rng(5);
        let l = Layer::random(&mut rng, 8, 3, 5);
        let x = [1i16; 10];
        // Scratch too short: nothing written.
        let mut out = [99i16; 6];
        linear(&l.rec(), &x, 2, false, &mut out, &mut [0; 4]);
        assert_eq!(out, [99; 6]);
        // Short output: the prefix.
        let mut out = [99i16; 4];
        linear(&l.rec(), &x, 2, false, &mut out, &mut [0; 5]);
        let mut full = [0i16; 6];
        linear(&l.rec(), &x, 2, false, &mut full, &mut [0; 5]);
        assert_eq!(out, full[..4]);
        // Short x: only whole rows.
        let mut out = [99i16; 6];
        linear(&l.rec(), &x[..7], 2, false, &mut out, &mut [0; 5]);
        assert_eq!(out[..3], full[..3]);
        assert_eq!(out[3..], [99; 3]);
        // Truncated weights: stops at the first incomplete row.
        let mut short = l.rec();
        short.weight = &l.w[..7];
        let mut out = [99i16; 6];
        linear(&short, &x, 2, false, &mut out, &mut [0; 5]);
        assert_eq!(out, [full[0], 99, 99, full[3], 99, 99]);
        // Ranges past the end, zero rows, empty everything.
        linear_range(&l.rec(), &x, 2, 2, 10, false, &mut out, 3, &mut [0; 5]);
        linear(&l.rec(), &x, 0, false, &mut out, &mut [0; 5]);
        accumulate(&l.rec(), &x, 2, 4, 3, &mut [0; 3], &mut [0; 5]);
        finish(&l.rec(), &[], 2, false, &mut []);
    }

    #[test]
    fn acc_words_round_trip() {
        let mut acc = [0i16; 3 * ACC_WORDS];
        for (i, v) in [i64::MIN, -1, 0x0123_4567_89AB_CDEF]
            .into_iter()
            .enumerate()
        {
            acc_set(&mut acc, i, v);
        }
        assert_eq!(acc_get(&acc, 0), i64::MIN);
        assert_eq!(acc_get(&acc, 1), -1);
        assert_eq!(acc_get(&acc, 2), 0x0123_4567_89AB_CDEF);
        assert_eq!(acc_get(&acc, 3), 0);
        acc_set(&mut acc, 3, 5); // past the end: ignored
    }

    #[test]
    fn convert_rounds_half_up_and_saturates() {
        assert_eq!(convert(5, 1, 0), 3);
        assert_eq!(convert(-5, 1, 0), -2);
        assert_eq!(convert(3, 0, 2), 12);
        assert_eq!(convert(20000, 0, 2), i16::MAX);
        assert_eq!(convert(-7, 4, 4), -7);
    }
}
