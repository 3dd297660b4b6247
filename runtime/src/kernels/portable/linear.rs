//! The linear-layer operation of [`crate::kernels`] ([`linear`] and
//! [`linear_partial`]) over a blob layer record, and how it is run:
//! which shape of kernel takes which outputs (output-blocked tiles for
//! few inputs, [`QUAD`] rows, pairs of rows, row by row), asked of the
//! target's fast paths ([`super::super::FastPaths`]: `PAIRED_ROWS`,
//! `quad_rows`, `split_w16`, `ROWS_FOR_W16`, `MVE`), so that callers only
//! name the operation. Every shape computes the same integers: exact sums,
//! one [`Requant::apply`] (round half up), saturation to `i16`.

use crate::fixed::{saturate_i16, Requant};
use crate::format::{Linear, REQUANT_BYTES};
use crate::layers::{acc_get, acc_set};

use super::{
    block_dot_w16, block_dot_w8, block_requant, decode_i16_row, dot2_rows_w16le_bounded,
    dot2_rows_w8_i32, dot4_packed_rows_w8_i32, dot4_requant, dot4_rows_w16le_i32, dot_rows_w16,
    dot_rows_w16_bounded, dot_rows_w16_i32, dot_rows_w16le_short, dot_rows_w8, dot_rows_w8_i32,
    dot_w16, dot_w8, i4_at, i4_row_as_packed_i8, i4_row_bytes, packed_index, pairs_requant_w16,
    pairs_requant_w8, quad_rows, requant_block, requant_quads, requantize_i32, split_w16,
    tail_rows_requant, unpack_i4_row, unpack_i8_row, unpack_i8_rows2, w16_bounded, BlockRequant,
    FastRequant, InputMaxima, QuadRequant, SplitBlock, TailPairs, TailRows, WideRequant, BOUNDED,
    I8_CHUNK, MVE, OUT_BLOCK, PAIRED_ROWS, PAIRS_MAX, QUAD, ROWS_FOR_W16, SMALL_INPUTS, TAIL_PAIRS,
};

/// Requantize one accumulator (bias included), saturate to `i16`,
/// optionally clamp at 0.
#[inline]
pub(crate) fn requantize(acc: i64, requant: Requant, relu: bool) -> i16 {
    let y = saturate_i16(requant.apply(acc));
    if relu {
        y.max(0)
    } else {
        y
    }
}

/// Widens inputs `k0 .. k0 + w.len()` of weight row `o` of `l` into `w`
/// (natural order, `i16`). Returns how many were written (fewer only if
/// the record is shorter than its shape says, which the loader rules out).
fn widen(l: &Linear<'_>, o: usize, k0: usize, w: &mut [i16]) -> usize {
    if l.bits == 4 {
        return widen_i4(l, o, k0, w);
    }
    let d_in = usize::from(l.inputs);
    let n = w.len().min(d_in.saturating_sub(k0));
    let w = &mut w[..n];
    if l.bits == 16 {
        let at = 2 * (o * d_in + k0);
        match l.weight.get(at..at + 2 * n) {
            Some(bytes) => decode_i16_row(bytes, w),
            None => return 0,
        }
    } else {
        let Some(row) = l.weight.get(o * d_in..(o + 1) * d_in) else {
            return 0;
        };
        if k0 == 0 && n == d_in {
            unpack_i8_row(row, w);
        } else {
            for (k, v) in w.iter_mut().enumerate() {
                *v = row
                    .get(packed_index(k0 + k, d_in))
                    .map_or(0, |&b| i16::from(b as i8));
            }
        }
    }
    n
}

/// [`widen`] of a packed `i4` row (`bits = 4`), out of line so that the
/// `i8` and `i16` widening inlines as before.
#[inline(never)]
fn widen_i4(l: &Linear<'_>, o: usize, k0: usize, w: &mut [i16]) -> usize {
    let d_in = usize::from(l.inputs);
    let n = w.len().min(d_in.saturating_sub(k0));
    let w = &mut w[..n];
    let rb = i4_row_bytes(d_in);
    let Some(row) = l.weight.get(o * rb..(o + 1) * rb) else {
        return 0;
    };
    if k0 == 0 {
        unpack_i4_row(row, w);
    } else {
        for (k, v) in w.iter_mut().enumerate() {
            *v = i4_at(row, k0 + k);
        }
    }
    n
}

/// The exact dot product of a widened row of `l` with one input row.
#[inline]
fn dot(l: &Linear<'_>, w: &[i16], x: &[i16]) -> i64 {
    if l.bits == 16 {
        dot_w16(w, x)
    } else {
        dot_w8(w, x)
    }
}

/// **Operation: a linear layer over all joints, with its
/// requantization** (`i4`, `i8` or `i16` weights; the counterpart of CMSIS-NN's
/// `arm_fully_connected_s8`/`_s16`). For outputs `o0 .. o0 + n` of the
/// blob layer `l` and rows (joints) `r < rows` of `x` (`[rows, inputs]`):
///
/// ```text
/// out[r · stride + (o − o0)] = sat16(requant[o](Σₖ x[r][k] · w[o][k] + b[o]))
/// ```
///
/// then `max(·, 0)` if `relu`; the sum is exact (no wrap-around within the
/// format's bounds) and [`Requant::apply`] its one rounding. With `o0 = 0,
/// n = outputs, stride = outputs` this is the whole layer
/// ([`crate::layers::linear`]); a chunk of outputs into a `[rows, n]` tile
/// is `stride = n`. `scratch` holds one widened weight row (`inputs`
/// words; two rows, or a `[inputs, OUT_BLOCK]` block for layers of at most
/// [`SMALL_INPUTS`] inputs, let the faster shapes run). Lengths were
/// validated by the loader; mismatches only shorten the work (never a
/// panic).
///
/// How it runs is this function's business, not the caller's: the
/// portable path widens each weight row once and takes every joint
/// ([`dot_rows_w8_i32`], [`dot_rows_w16`]), or output-blocked tiles
/// ([`block_dot_w8`]) for few inputs; the target's fast paths add two
/// rows per pass with fused requantization on Cortex-M4/M7
/// ([`pairs_requant_w8`], [`pairs_requant_w16`]), four rows per pass and
/// split-byte blocks with AVX2 ([`dot4_packed_rows_w8_i32`],
/// [`SplitBlock`]), vector requantization with MVE ([`requantize_i32`]).
/// The same integers every way.
#[allow(clippy::too_many_arguments)]
#[inline]
pub fn linear(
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
    if l.bits == 4 {
        linear_i4(l, x, rows, o0, n, relu, out, stride, scratch);
    } else {
        linear_w8_w16(l, x, rows, o0, n, relu, out, stride, scratch);
    }
}

/// A layer without inputs: every row of outputs `o0 .. end` is the
/// requantized bias.
fn bias_only(
    l: &Linear<'_>,
    rows: usize,
    o0: usize,
    end: usize,
    relu: bool,
    out: &mut [i16],
    stride: usize,
) {
    for o in o0..end {
        let y = requantize(i64::from(l.bias(o)), l.requant(o), relu);
        for r in 0..rows {
            if let Some(dst) = out.get_mut(r * stride + (o - o0)) {
                *dst = y;
            }
        }
    }
}

/// [`linear`] of an `i8` or `i16` layer.
#[allow(clippy::too_many_arguments)]
fn linear_w8_w16(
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
    let d_in = usize::from(l.inputs);
    let end = o0.saturating_add(n).min(usize::from(l.outputs));
    if d_in == 0 {
        bias_only(l, rows, o0, end, relu, out, stride);
        return;
    }
    if d_in <= SMALL_INPUTS && scratch.len() >= OUT_BLOCK * d_in && !(ROWS_FOR_W16 && l.bits == 16)
    {
        // i8 layers of the widths of the fused i16 pairs on Cortex-M4/M7
        // (the G-GRU input gates of the small-flash profile): as i16 rows.
        let mut first = o0;
        if ROWS_FOR_W16 && l.bits == 8 && w16_pair_takes(d_in, relu, rows) {
            first = paired8_as_w16(l, x, rows, o0, end, relu, out, stride);
        }
        let out = out.get_mut(first - o0..).unwrap_or(&mut []);
        if l.bits == 16 && split_w16() {
            blocked_split::<false>(l, x, rows, first, end, relu, out, stride, scratch, None);
        } else {
            blocked::<false>(
                l, x, rows, first, end, relu, out, stride, scratch, None, None,
            );
        }
        return;
    }
    // i8 rows of at most one chunk: the sums are exact in i32.
    let narrow = l.bits == 8 && d_in <= I8_CHUNK;
    let mut o0_single = o0;
    if narrow && quad_rows() {
        o0_single = quad(l, x, rows, o0, end, relu, out, stride);
    } else if narrow && PAIRED_ROWS && d_in.is_multiple_of(4) {
        o0_single = paired(l, x, rows, o0, end, relu, out, stride, scratch);
    }
    if l.bits == 16 && PAIRED_ROWS {
        o0_single = paired16(l, x, rows, o0, end, relu, out, stride);
    }
    if o0_single >= end {
        return;
    }
    // Declared only now: zeroing them costs as much as a small layer.
    let mut sums = [0i64; SUMS];
    let mut sums32 = [0i32; SUMS];
    if scratch.len() < d_in {
        return;
    }
    // The activations' bound for the i16 rows of a target whose i32
    // lanes are exact under it (AVX2), taken once for all outputs; with
    // it, four outputs at a time and their vector requantization.
    let maxima = if BOUNDED && l.bits == 16 && w16_bounded() {
        InputMaxima::of(x, d_in, rows)
    } else {
        None
    };
    if let (true, Some(b)) = (BOUNDED, &maxima) {
        o0_single = quad16(
            l, x, rows, o0, o0_single, end, relu, out, stride, scratch, b,
        );
    }
    let w = &mut scratch[..d_in];
    for o in o0_single..end {
        if widen(l, o, 0, w) < d_in {
            return;
        }
        let (b, rq) = (l.bias(o), l.requant(o));
        // The widened row serves every row of x, [SUMS] at a time: the dot
        // products first, then their requantization.
        let mut r0 = 0;
        for xs in x.chunks(SUMS * d_in).take(rows.div_ceil(SUMS)) {
            let m = (xs.len() / d_in).min(rows.saturating_sub(r0)).min(SUMS);
            let at = r0 * stride + (o - o0);
            if narrow {
                let sums = &mut sums32[..m];
                dot_rows_w8_i32(w, xs, sums);
                requantize_into(sums, b, rq, relu, out, at, stride);
            } else if MVE && l.bits == 16 && dot_rows_w16_i32(w, xs, &mut sums32[..m]) {
                // Every sum fits i32 (a kernel that can tell, Cortex-M55).
                requantize_into(&sums32[..m], b, rq, relu, out, at, stride);
            } else {
                let sums = &mut sums[..m];
                if let (true, Some(b)) = (BOUNDED, &maxima) {
                    dot_rows_w16_bounded(w, xs, b, sums);
                } else if l.bits == 16 {
                    dot_rows_w16(w, xs, sums);
                } else {
                    dot_rows_w8(w, xs, sums);
                }
                requantize_into(sums, b, rq, relu, out, at, stride);
            }
            r0 += m;
        }
    }
}

/// Output rows of an `i4` layer that [`linear_i4`] turns into `i8` rows at
/// a time (a multiple of [`QUAD`] and of two: the shapes of the `i8`
/// fast paths).
const I4_BATCH: usize = 4;

/// [`linear`] of a packed `i4` layer (`bits = 4`), out of line so that the
/// `i8` and `i16` paths compile as before. [`I4_BATCH`] weight rows at a
/// time are rewritten as a small `i8` layer (the same weights, each in
/// `-8 ..= 7`, in the packed `i8` order, [`i4_row_as_packed_i8`]; the same biases
/// and requantizers) on the stack, which the `i8` path then runs with
/// whatever shapes and fast paths the target has for `i8` layers: they
/// compute exact sums of any `i8` weights, so the integers are those of
/// the `i4` layer on every target, and no fast path reads `i4` bytes.
/// Layers wider than [`I8_CHUNK`] inputs are widened row by row instead.
#[allow(clippy::too_many_arguments)]
#[inline(never)]
fn linear_i4(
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
    let d_in = usize::from(l.inputs);
    let end = o0.saturating_add(n).min(usize::from(l.outputs));
    if d_in == 0 || d_in > I8_CHUNK {
        linear_i4_rows(l, x, rows, o0, end, relu, out, stride, scratch);
        return;
    }
    let rb = i4_row_bytes(d_in);
    let mut buf = [0u8; I4_BATCH * I8_CHUNK];
    let mut o = o0;
    while o < end {
        let k = I4_BATCH.min(end - o);
        for (i, dst) in buf.chunks_exact_mut(d_in).take(k).enumerate() {
            let Some(row) = l.weight.get((o + i) * rb..(o + i + 1) * rb) else {
                return;
            };
            i4_row_as_packed_i8(row, d_in, dst);
        }
        let (Some(weight), Some(bias), Some(requant)) = (
            buf.get(..k * d_in),
            l.bias.get(4 * o..4 * (o + k)),
            l.requant.get(REQUANT_BYTES * o..REQUANT_BYTES * (o + k)),
        ) else {
            return;
        };
        let batch = Linear {
            bits: 8,
            outputs: k as u16,
            inputs: l.inputs,
            out_frac: l.out_frac,
            weight,
            bias,
            requant,
        };
        let Some(dst) = out.get_mut(o - o0..) else {
            return;
        };
        linear_w8_w16(&batch, x, rows, 0, k, relu, dst, stride, scratch);
        o += k;
    }
}

/// [`linear_i4`] row by row (layers wider than [`I8_CHUNK`] inputs): each
/// row widened once ([`widen_i4`]) and run against every row of `x` with
/// `i64` sums.
#[allow(clippy::too_many_arguments)]
#[inline(never)]
fn linear_i4_rows(
    l: &Linear<'_>,
    x: &[i16],
    rows: usize,
    o0: usize,
    end: usize,
    relu: bool,
    out: &mut [i16],
    stride: usize,
    scratch: &mut [i16],
) {
    let d_in = usize::from(l.inputs);
    if d_in == 0 {
        bias_only(l, rows, o0, end, relu, out, stride);
        return;
    }
    let mut sums = [0i64; SUMS];
    let Some(w) = scratch.get_mut(..d_in) else {
        return;
    };
    for o in o0..end {
        if widen_i4(l, o, 0, w) < d_in {
            return;
        }
        let (b, rq) = (l.bias(o), l.requant(o));
        let mut r0 = 0;
        for xs in x.chunks(SUMS * d_in).take(rows.div_ceil(SUMS)) {
            let m = (xs.len() / d_in).min(rows.saturating_sub(r0)).min(SUMS);
            let at = r0 * stride + (o - o0);
            let sums = &mut sums[..m];
            dot_rows_w8(w, xs, sums);
            requantize_into(sums, b, rq, relu, out, at, stride);
            r0 += m;
        }
    }
}

/// The two-rows-per-pass form of the `i8` path of [`linear`]
/// ([`PAIRED_ROWS`]): outputs `o0, o0 + 1, …` in pairs, each pair widened
/// interleaved into `scratch` ([`unpack_i8_rows2`], `2 · inputs` words)
/// and run against every row of `x` ([`dot2_rows_w8_i32`]). Returns the
/// first output it did not compute (`end`, or one before it for an odd
/// count, or `o0` if `scratch` is too short); the caller does the rest
/// one row at a time. `inputs` must be a multiple of four and at most
/// [`I8_CHUNK`].
#[allow(clippy::too_many_arguments)]
pub(crate) fn paired(
    l: &Linear<'_>,
    x: &[i16],
    rows: usize,
    o0: usize,
    end: usize,
    relu: bool,
    out: &mut [i16],
    stride: usize,
    scratch: &mut [i16],
) -> usize {
    let d_in = usize::from(l.inputs);
    let Some(w2) = scratch.get_mut(..2 * d_in) else {
        return o0;
    };
    let n = rows.min(x.len() / d_in.max(1));
    let mut o = o0;
    while o + 1 < end {
        // The fused kernel (widening, dot products, requantization and
        // stores in one pass) for the next pairs whose requantizers all
        // have the fast form it takes, up to PAIRS_MAX at a time.
        let mut qs = [[FastRequant::ZERO; 2]; PAIRS_MAX];
        let mut p = 0;
        while p < PAIRS_MAX && o + 2 * p + 1 < end {
            let a = o + 2 * p;
            match (
                fused(l.bias(a), l.requant(a)),
                fused(l.bias(a + 1), l.requant(a + 1)),
            ) {
                (Some(f0), Some(f1)) => qs[p] = [f0, f1],
                _ => break,
            }
            p += 1;
        }
        if p > 0 {
            if let Some(rows2) = l.weight.get(o * d_in..(o + 2 * p) * d_in) {
                let qs = qs.get(..p).unwrap_or(&[]);
                let done = pairs_requant_w8(rows2, d_in, x, n, qs, relu, out, o - o0, stride, w2);
                o += 2 * done;
                if done > 0 {
                    continue;
                }
            }
        }
        let (b0, b1) = (l.bias(o), l.bias(o + 1));
        let (q0, q1) = (l.requant(o), l.requant(o + 1));
        let (Some(r0), Some(r1)) = (
            l.weight.get(o * d_in..(o + 1) * d_in),
            l.weight.get((o + 1) * d_in..(o + 2) * d_in),
        ) else {
            return o;
        };
        if !unpack_i8_rows2(r0, r1, w2) {
            return o;
        }
        let mut s0 = [0i32; SUMS];
        let mut s1 = [0i32; SUMS];
        let mut r = 0;
        for xs in x.chunks(SUMS * d_in).take(rows.div_ceil(SUMS)) {
            let m = (xs.len() / d_in).min(rows.saturating_sub(r)).min(SUMS);
            let (t0, t1) = (&mut s0[..m], &mut s1[..m]);
            if !dot2_rows_w8_i32(w2, xs, d_in, t0, t1) {
                return o;
            }
            let at = r * stride + (o - o0);
            requantize_into(t0, b0, q0, relu, out, at, stride);
            requantize_into(t1, b1, q1, relu, out, at + 1, stride);
            r += m;
        }
        o += 2;
    }
    o
}

/// The four-rows-per-pass form of the `i8` path of [`linear`]
/// ([`quad_rows`]): outputs `o0, o0 + 1, …` by [`QUAD`], each group read
/// packed from the record by [`dot4_packed_rows_w8_i32`] and run against
/// every row of `x`. Returns the first output it did not compute (`end`
/// less the `(end − o0) mod 4` last ones, or earlier if the kernel
/// refuses the shape); the caller does the rest one row at a time.
/// `inputs` must be at most [`I8_CHUNK`].
#[allow(clippy::too_many_arguments)]
pub(crate) fn quad(
    l: &Linear<'_>,
    x: &[i16],
    rows: usize,
    o0: usize,
    end: usize,
    relu: bool,
    out: &mut [i16],
    stride: usize,
) -> usize {
    let d_in = usize::from(l.inputs);
    let mut s = [[0i32; QUAD]; SUMS];
    // The four widened rows (2 KB of stack; only the AVX2 set comes here).
    let mut wide = [0i16; QUAD * I8_CHUNK];
    let mut o = o0;
    while o + QUAD <= end {
        let mut group: [&[u8]; QUAD] = [&[]; QUAD];
        let mut bias = [0i32; QUAD];
        let mut rq = [Requant::IDENTITY; QUAD];
        for (i, g) in group.iter_mut().enumerate() {
            let Some(row) = l.weight.get((o + i) * d_in..(o + i + 1) * d_in) else {
                return o;
            };
            *g = row;
            (bias[i], rq[i]) = (l.bias(o + i), l.requant(o + i));
        }
        let lanes = Lanes::<QUAD>::new(&rq, relu);
        let vector = lanes.as_ref().map(|q| q.quad(bias));
        let mut r = 0;
        for xs in x.chunks(SUMS * d_in).take(rows.div_ceil(SUMS)) {
            let m = (xs.len() / d_in).min(rows.saturating_sub(r)).min(SUMS);
            let (Some(xs), Some(t)) = (xs.get(..m * d_in), s.get_mut(..m)) else {
                return o;
            };
            // Joint by joint, the four outputs are adjacent in `out`; the
            // vector form first, where there is one (with the dot products
            // in one call where the target has that).
            let at0 = r * stride + (o - o0);
            let fused = vector
                .as_ref()
                .and_then(|q| dot4_requant(group, xs, d_in, t, &mut wide, q, out, at0, stride));
            let done = match fused {
                Some(done) => done,
                None => {
                    if !dot4_packed_rows_w8_i32(group, xs, d_in, t.as_flattened_mut(), &mut wide) {
                        return o;
                    }
                    vector.map_or(0, |q| requant_quads(t, &q, out, at0, stride))
                }
            };
            for (k, sums) in t.iter().enumerate().skip(done) {
                let at = (r + k) * stride + (o - o0);
                requant_group(sums, lanes.as_ref(), &bias, &rq, relu, QUAD, out, at);
            }
            r += m;
        }
        o += QUAD;
    }
    o
}

/// The `i16` path of [`linear`] where the inputs' maxima are known
/// ([`w16_bounded`], AVX2): outputs `from, from + 1, …` by [`QUAD`], two
/// rows at a time read from the blob (`w`, `2 · inputs` words, decodes them
/// only where the target reads no blob bytes) and run against every row
/// of `x` ([`dot2_rows_w16le_bounded`], all rows in one pass, at
/// most [`SUMS`]), then the four outputs of each joint requantized
/// together: in vector form ([`requant_quads`]) where every sum fits `i32`
/// and the four requantizers have the fast form, else as
/// [`requant_group`] does. Returns the first output it did not compute
/// (`end` less the last `(end − from) mod 4`, or earlier on a short record
/// or a `w` of fewer than `2 · inputs` words); the caller does the rest one
/// row at a time. `o0` is the tile's first output.
#[allow(clippy::too_many_arguments)]
fn quad16(
    l: &Linear<'_>,
    x: &[i16],
    rows: usize,
    o0: usize,
    from: usize,
    end: usize,
    relu: bool,
    out: &mut [i16],
    stride: usize,
    w: &mut [i16],
    maxima: &InputMaxima,
) -> usize {
    let d_in = usize::from(l.inputs);
    if rows > SUMS || d_in == 0 || w.len() < 2 * d_in || x.len() < rows * d_in {
        return from;
    }
    let xs = &x[..rows * d_in];
    let mut s64 = [[0i64; QUAD]; SUMS];
    let mut s32 = [[0i32; QUAD]; SUMS];
    let mut col = [[0i64; 2]; SUMS];
    let mut o = from;
    let row = |o: usize| l.weight.get(2 * o * d_in..2 * (o + 1) * d_in);
    while o + QUAD <= end {
        let mut bias = [0i32; QUAD];
        let mut rq = [Requant::IDENTITY; QUAD];
        for k in 0..QUAD {
            (bias[k], rq[k]) = (l.bias(o + k), l.requant(o + k));
        }
        let lanes = Lanes::<QUAD>::new(&rq, relu);
        let fast = lanes.as_ref().map(|q| q.quad(bias));
        let at0 = o - o0;
        // Four rows whose sums the kernel shows to fit i32 go straight to
        // the vector requantization (almost every quad on the shipped
        // models); any other quad takes the i64 sums below.
        if let (Some(q), Some(fast), Some(r0), Some(r1), Some(r2), Some(r3)) =
            (&lanes, &fast, row(o), row(o + 1), row(o + 2), row(o + 3))
        {
            let (s32, s64) = (&mut s32[..rows], &mut s64[..rows]);
            if let Some(mask) = dot4_rows_w16le_i32([r0, r1, r2, r3], d_in, xs, maxima, s32, s64) {
                // Runs of joints whose sums are i32 in vector form (what
                // the vector form leaves of a run, and the joints in i64,
                // one joint at a time).
                let mut j = 0;
                while j < rows {
                    let at = at0 + j * stride;
                    if mask & (1 << j) != 0 {
                        requant_group(&s64[j], Some(q), &bias, &rq, relu, QUAD, out, at);
                        j += 1;
                        continue;
                    }
                    let e = (j..rows).find(|&k| mask & (1 << k) != 0).unwrap_or(rows);
                    let done = j + requant_quads(&s32[j..e], fast, out, at, stride);
                    for (k, sums) in s32.iter().enumerate().take(e).skip(done) {
                        requant_group(sums, Some(q), &bias, &rq, relu, QUAD, out, at0 + k * stride);
                    }
                    j = e;
                }
                o += QUAD;
                continue;
            }
        }
        for i in (0..QUAD).step_by(2) {
            let (Some(r0), Some(r1)) = (row(o + i), row(o + i + 1)) else {
                return o;
            };
            if !dot2_rows_w16le_bounded([r0, r1], d_in, xs, maxima, &mut col[..rows], w) {
                return o;
            }
            for (g, v) in s64.iter_mut().zip(&col[..rows]) {
                (g[i], g[i + 1]) = (v[0], v[1]);
            }
        }
        let mut done = 0;
        if let Some(q) = &fast {
            let mut fits = true;
            for (n, g) in s32.iter_mut().zip(&s64[..rows]) {
                for (d, &v) in n.iter_mut().zip(g) {
                    *d = v as i32;
                    fits &= i64::from(v as i32) == v;
                }
            }
            if fits {
                done = requant_quads(&s32[..rows], q, out, at0, stride);
            }
        }
        for (k, sums) in s64[..rows].iter().enumerate().skip(done) {
            requant_group(
                sums,
                lanes.as_ref(),
                &bias,
                &rq,
                relu,
                QUAD,
                out,
                k * stride + at0,
            );
        }
        o += QUAD;
    }
    o
}

/// The `i16` path of [`linear`] on Cortex-M4/M7 ([`PAIRED_ROWS`]):
/// outputs `o0, o0 + 1, …` in pairs, each pair's dot products,
/// requantization and stores in one pass over the rows of `x`
/// ([`pair_requant_w16`], weights read straight from the blob). Returns
/// the first output it did not compute (a pair whose requantizers do not
/// have the kernel's form, or one before `end` for an odd count); the
/// caller does the rest one row at a time.
#[allow(clippy::too_many_arguments)]
pub(crate) fn paired16(
    l: &Linear<'_>,
    x: &[i16],
    rows: usize,
    o0: usize,
    end: usize,
    relu: bool,
    out: &mut [i16],
    stride: usize,
) -> usize {
    let d_in = usize::from(l.inputs);
    if !w16_pair_takes(d_in, relu, rows) {
        return o0;
    }
    let Some(n) = x.len().checked_div(d_in) else {
        return o0;
    };
    let n = n.min(rows);
    let mut o = o0;
    while o + 1 < end {
        let (qs, p) = pair_requants(l, o, end);
        let Some(rows) = l.weight.get(2 * o * d_in..2 * (o + 2 * p) * d_in) else {
            return o;
        };
        let done = pairs_requant_w16(
            rows,
            d_in,
            x,
            n,
            qs.get(..p).unwrap_or(&[]),
            relu,
            out,
            o - o0,
            stride,
        );
        if done == 0 {
            return o;
        }
        o += 2 * done;
    }
    o
}

/// An `i8` layer of at most [`SMALL_INPUTS`] inputs through the fused
/// `i16` pairs ([`pairs_requant_w16`]): up to [`PAIRS_MAX`] pairs of rows
/// at a time widened on the stack into `i16` little-endian rows (the same
/// weights, so the same exact sums, biases and requantizers) and run as
/// [`paired16`] runs an `i16` layer. Returns the first output it did not
/// compute (a pair whose requantizers do not have the kernel's form, a
/// short record, or one before `end` for an odd count); the caller does
/// the rest. Out of line: its 1 KB of rows is on no other path's stack.
#[inline(never)]
#[allow(clippy::too_many_arguments)]
pub(crate) fn paired8_as_w16(
    l: &Linear<'_>,
    x: &[i16],
    rows: usize,
    o0: usize,
    end: usize,
    relu: bool,
    out: &mut [i16],
    stride: usize,
) -> usize {
    let d_in = usize::from(l.inputs);
    if d_in == 0 || d_in > SMALL_INPUTS || l.bits != 8 {
        return o0;
    }
    let n = (x.len() / d_in).min(rows);
    let mut le = [0u8; 2 * 2 * PAIRS_MAX * SMALL_INPUTS];
    let mut row = [0i16; SMALL_INPUTS];
    let mut o = o0;
    while o + 1 < end {
        let (qs, p) = pair_requants(l, o, end);
        for i in 0..2 * p {
            let at = 2 * i * d_in;
            // Checked (no panic path): the record's row, and its place.
            let (Some(packed), Some(row), Some(dst)) = (
                l.weight.get((o + i) * d_in..(o + i + 1) * d_in),
                row.get_mut(..d_in),
                le.get_mut(at..at + 2 * d_in),
            ) else {
                return o;
            };
            unpack_i8_row(packed, row);
            for (b, v) in dst.chunks_exact_mut(2).zip(row.iter()) {
                b.copy_from_slice(&v.to_le_bytes());
            }
        }
        let Some(batch) = le.get(..4 * d_in * p) else {
            return o;
        };
        let done = pairs_requant_w16(
            batch,
            d_in,
            x,
            n,
            qs.get(..p).unwrap_or(&[]),
            relu,
            out,
            o - o0,
            stride,
        );
        if done == 0 {
            return o;
        }
        o += 2 * done;
    }
    o
}

/// The requantizers of up to [`PAIRS_MAX`] pairs of outputs from `o`
/// (pair `p`: outputs `o + 2p`, `o + 2p + 1`, all before `end`) in the
/// fused pairs' form, and how many pairs from the first have it: what
/// [`paired16`] and [`paired8_as_w16`] run at a time.
#[inline]
fn pair_requants(l: &Linear<'_>, o: usize, end: usize) -> ([[WideRequant; 2]; PAIRS_MAX], usize) {
    let mut qs = [[WideRequant::ZERO; 2]; PAIRS_MAX];
    let mut p = 0;
    while p < PAIRS_MAX && o + 2 * p + 1 < end {
        let a = o + 2 * p;
        match (
            wide(l.bias(a), l.requant(a)),
            wide(l.bias(a + 1), l.requant(a + 1)),
        ) {
            (Some(f0), Some(f1)) => qs[p] = [f0, f1],
            _ => break,
        }
        p += 1;
    }
    (qs, p)
}

/// Whether [`paired16`] (and [`paired8_as_w16`]) take a layer of `d_in`
/// inputs over `rows` joints: on Cortex-M4/M7 the shapes of the assembly
/// (the portable form of [`pair_requant_w16`] is slower there than the
/// `SMLALD` row path): at least two joints (one row, MLP2's layers, takes
/// the row path) and the widths the block holds, the `x_*` layers' 10 and
/// 25, the `d_h × d_h` layers' 64, and 256 with ReLU (only that form at
/// 256, `cortex_m::asm::SIGNED_MAX_D`); elsewhere (the host tests) every
/// shape.
#[inline]
const fn w16_pair_takes(d_in: usize, relu: bool, rows: usize) -> bool {
    !PAIRED_ROWS || (rows >= 2 && (matches!(d_in, 10 | 25 | 64) || (d_in == 256 && relu)))
}

/// The [`WideRequant`] of bias `b` and requantizer `rq` (a shift of 33
/// to 63 bits; whether it fits a layer is [`WideRequant::fits`]).
#[inline]
fn wide(b: i32, rq: Requant) -> Option<WideRequant> {
    let s = 31 + i32::from(rq.shift);
    (33..=63).contains(&s).then(|| WideRequant {
        bias: b,
        m: rq.multiplier,
        hs: (s - 32) as u32,
    })
}

/// The usual requantizer in its fast form: for a right shift `s` of 32 to
/// 62 (scale below 1/2) and a value `v` that fits `i32`, the high word of
/// `v · m + 2^(s−1)` shifted right by `s − 32` is `⌊(v · m + 2^(s−1)) /
/// 2^s⌋` (floor division composes): one 32 × 32 → 64 multiply-accumulate
/// and one shift (`SMLAL`, `ASR` on Cortex-M), the same integer as
/// [`Requant::apply`], which takes every other case.
#[derive(Clone, Copy)]
struct Fast {
    /// The multiplier, kept `i32` so that the product is a 32 × 32 → 64
    /// one (`SMULL`, `VPMULDQ`) where the compiler sees it.
    m: i32,
    half: i64,
    hs: u32,
}

impl Fast {
    /// `Some` for a right shift of 32 to 62 bits.
    #[inline]
    fn new(rq: Requant) -> Option<Self> {
        let s = 31 + i32::from(rq.shift);
        (32..=62).contains(&s).then(|| Self {
            m: rq.multiplier,
            half: 1i64 << (s - 1),
            hs: (s - 32) as u32,
        })
    }

    /// The rounded, shifted value of `v32` (before saturation).
    #[inline]
    fn apply(self, v32: i32) -> i32 {
        // |v32 · m| ≤ 2^62, plus 2^61 fits; the high word fits i32.
        ((i64::from(v32) * i64::from(self.m) + self.half) >> 32) as i32 >> self.hs
    }
}

/// The [`FastRequant`] of bias `b` and requantizer `rq`: the [`Fast`]
/// form with a shift of 33 to 62 bits (`None` otherwise).
#[inline]
fn fused(b: i32, rq: Requant) -> Option<FastRequant> {
    let s = 31 + i32::from(rq.shift);
    (33..=62).contains(&s).then(|| FastRequant {
        bias: b,
        m: rq.multiplier,
        hs: (s - 32) as u32,
    })
}

/// `r` saturated to `i16`, then `max(·, 0)` if `relu`. `max` then `min`,
/// not `clamp`: clamp's `lo ≤ hi` assertion is a panic path the optimiser
/// cannot remove for a run-time `relu`.
#[inline]
fn narrow(r: i32, relu: bool) -> i16 {
    let lo = if relu { 0 } else { i32::from(i16::MIN) };
    r.max(lo).min(i32::from(i16::MAX)) as i16
}

/// A sum the requantization loops take: `i32` (the `i8` layers of at most
/// [`I8_CHUNK`] inputs) or `i64`.
trait Sum: Copy {
    /// The low word of `self + b` and whether that is the whole sum.
    fn biased(self, b: i32) -> (i32, bool);
    /// `self + b`, exact.
    fn wide(self, b: i32) -> i64;
    /// The sums as `i32`, if that is their type ([`requantize_i32`]).
    fn as_i32(sums: &[Self]) -> Option<&[i32]>;
}

impl Sum for i32 {
    #[inline]
    fn biased(self, b: i32) -> (i32, bool) {
        let (v, overflow) = self.overflowing_add(b);
        (v, !overflow)
    }
    #[inline]
    fn wide(self, b: i32) -> i64 {
        i64::from(self) + i64::from(b)
    }
    #[inline]
    fn as_i32(sums: &[Self]) -> Option<&[i32]> {
        Some(sums)
    }
}

impl Sum for i64 {
    #[inline]
    fn biased(self, b: i32) -> (i32, bool) {
        let v = self.wrapping_add(i64::from(b));
        (v as i32, v == i64::from(v as i32))
    }
    #[inline]
    fn wide(self, b: i32) -> i64 {
        self.wrapping_add(i64::from(b))
    }
    #[inline]
    fn as_i32(_: &[Self]) -> Option<&[i32]> {
        None
    }
}

/// `out[start + k · stride] = requantize(sums[k] + b)` for one output
/// channel (`stride ≥ 1`; positions past the end of `out` are skipped), the
/// same integer as [`requantize`] for each, in the [`Fast`] form where it
/// applies.
fn requantize_into<S: Sum>(
    sums: &[S],
    b: i32,
    rq: Requant,
    relu: bool,
    out: &mut [i16],
    start: usize,
    stride: usize,
) {
    let dst = out.get_mut(start..).unwrap_or(&mut []);
    let stride = stride.max(1);
    // The vector form where the build has one (Cortex-M55), else below.
    if MVE {
        if let (Some(_), Some(v)) = (Fast::new(rq), S::as_i32(sums)) {
            let s = (31 + i32::from(rq.shift)) as u32;
            if requantize_i32(v, b, rq.multiplier, s, relu, dst, stride) {
                return;
            }
        }
    }
    match (Fast::new(rq), relu) {
        (Some(f), true) => requantize_fast::<S, true>(sums, b, rq, f, dst, stride),
        (Some(f), false) => requantize_fast::<S, false>(sums, b, rq, f, dst, stride),
        (None, _) => {
            for (y, &v) in dst.iter_mut().step_by(stride).zip(sums) {
                *y = requantize(v.wide(b), rq, relu);
            }
        }
    }
}

/// The [`Fast`] loop of [`requantize_into`].
#[inline]
fn requantize_fast<S: Sum, const RELU: bool>(
    sums: &[S],
    b: i32,
    rq: Requant,
    f: Fast,
    dst: &mut [i16],
    stride: usize,
) {
    for (y, &v) in dst.iter_mut().step_by(stride).zip(sums) {
        // The fast result from the low word, computed before the test so
        // that the multiply stays a 32 × 32 one; used only if the sum fits.
        let (v32, fits) = v.biased(b);
        let fast = narrow(f.apply(v32), RELU);
        *y = if fits {
            fast
        } else {
            requantize(v.wide(b), rq, RELU)
        };
    }
}

/// [`requantize`] of one sum, in the [`Fast`] form where it applies.
#[inline]
fn requantize_one(v: i64, rq: Requant, relu: bool) -> i16 {
    match (Fast::new(rq), v.biased(0)) {
        (Some(f), (v32, true)) => narrow(f.apply(v32), relu),
        _ => requantize(v, rq, relu),
    }
}

/// Rows whose dot products [`linear`] forms before requantizing them.
const SUMS: usize = 32;

/// The output-blocked path of [`linear`] for outputs `o0 .. end`:
/// [`OUT_BLOCK`] weight rows widened into a transposed block in `scratch`,
/// then every row of `x` against the whole block (through `split`, the
/// [`SplitBlock`] form, when given).
#[allow(clippy::too_many_arguments)]
fn blocked<const TAIL: bool>(
    l: &Linear<'_>,
    x: &[i16],
    rows: usize,
    o0: usize,
    end: usize,
    relu: bool,
    out: &mut [i16],
    stride: usize,
    scratch: &mut [i16],
    mut split: Option<&mut SplitBlock>,
    tail: Option<Tail<'_>>,
) {
    // TAIL: a [`linear_tail`] block (`tail` taken only then, so that the
    // plain layers' instance compiles none of it).
    let d_in = usize::from(l.inputs);
    // Inputs k0 .. d_in only, after partial sums of the others (a tail).
    let tail = if TAIL { tail } else { None };
    let k0 = tail.as_ref().map_or(0, |t| t.k0.min(d_in));
    let nk = d_in - k0;
    let (tile, _) = scratch.as_chunks_mut::<OUT_BLOCK>();
    let Some(tile) = tile.get_mut(..nk) else {
        return;
    };
    let mut ob = o0;
    while ob < end {
        let nb = OUT_BLOCK.min(end - ob);
        let mut bias = [0i32; OUT_BLOCK];
        let mut rq = [Requant::IDENTITY; OUT_BLOCK];
        let mut row = [0i16; SMALL_INPUTS];
        let row = row.get_mut(..nk).unwrap_or(&mut []);
        for i in 0..OUT_BLOCK {
            if i < nb {
                if widen(l, ob + i, k0, row) < nk {
                    return;
                }
                bias[i] = l.bias(ob + i);
                rq[i] = l.requant(ob + i);
            } else {
                row.iter_mut().for_each(|v| *v = 0);
            }
            for (t, &v) in tile.iter_mut().zip(row.iter()) {
                if let Some(t) = t.get_mut(i) {
                    *t = v;
                }
            }
        }
        let b = Block {
            lanes: Lanes::<OUT_BLOCK>::new(&rq, relu),
            bias,
            rq,
            relu,
            n: nb,
            col: ob - o0,
        };
        // The exact sums of a row over inputs k0 .. d_in, plus the given
        // partial sums of the others for a tail.
        let d_out = usize::from(l.outputs);
        let add = |r: usize, mut s: [i64; OUT_BLOCK]| {
            if let Some(t) = &tail {
                let at = r * d_out + ob;
                for (v, &p) in s.iter_mut().zip(t.sums.get(at..at + nb).unwrap_or(&[])) {
                    *v = v.wrapping_add(i64::from(p));
                }
            }
            s
        };
        if let Some(block) = split.as_deref_mut() {
            // A tail of at most four inputs: whole rows fused, where the
            // target has the kernel (AVX2); the rows it leaves go on below.
            let done = match (&tail, TAIL && nb == OUT_BLOCK) {
                (Some(t), true) => tail_fused(tile, t, x, d_in, rows, d_out, ob, &b, out, stride),
                _ => 0,
            };
            let all = if rows >= 32 {
                u32::MAX
            } else {
                (1u32 << rows) - 1
            };
            if done & all == all {
                ob += nb;
                continue;
            }
            block.load(tile);
            // A whole block's given sums go in with the dot products.
            let base = |r: usize| -> Option<&[i32; OUT_BLOCK]> {
                let at = r * d_out + ob;
                let t = tail.as_ref().filter(|_| nb == OUT_BLOCK)?;
                t.sums.get(at..at + OUT_BLOCK)?.try_into().ok()
            };
            let f = |r, xr: &[i16]| {
                let xr = xr.get(k0..).unwrap_or(&[]);
                match base(r) {
                    Some(p) => block.dot_from(xr, p),
                    None => add(r, block.dot(xr)),
                }
            };
            block_rows(f, x, d_in, rows, &b, out, stride, done);
        } else if l.bits == 16 {
            let f = |r, xr: &[i16]| add(r, block_dot_w16(tile, xr.get(k0..).unwrap_or(&[])));
            block_rows(f, x, d_in, rows, &b, out, stride, 0);
        } else {
            let f = |r, xr: &[i16]| add(r, block_dot_w8(tile, xr.get(k0..).unwrap_or(&[])));
            block_rows(f, x, d_in, rows, &b, out, stride, 0);
        }
        ob += nb;
    }
}

/// One output block of [`blocked`]: its requantization and where it goes.
struct Block {
    lanes: Option<Lanes<OUT_BLOCK>>,
    bias: [i32; OUT_BLOCK],
    rq: [Requant; OUT_BLOCK],
    relu: bool,
    /// Outputs of the block that exist (`≤ OUT_BLOCK`).
    n: usize,
    /// The block's first column in `out`.
    col: usize,
}

impl Block {
    /// A full block with fast requantizers in vector form, where the build
    /// has one (AVX2): all 16 outputs of a row at once.
    fn vector(&self) -> Option<BlockRequant> {
        match &self.lanes {
            Some(q) if self.n == OUT_BLOCK && block_requant() => Some(BlockRequant {
                bias: self.bias,
                mult: q.m,
                half: q.half,
                hs: q.hs,
                lo: if self.relu { 0 } else { i16::MIN },
            }),
            _ => None,
        }
    }
}

/// The rows of a [`linear_tail`] block of at most four inputs that
/// [`tail_rows_requant`] does (a bit mask; 0 where it has no kernel, the
/// block's requantizers no vector form, the tail is wider, or there are
/// more than 32 rows): `tile` the block's weights (`[nk][OUT_BLOCK]`).
/// Out of line, so that other targets never reserve its frame.
#[inline(never)]
#[allow(clippy::too_many_arguments)]
fn tail_fused(
    tile: &[[i16; OUT_BLOCK]],
    t: &Tail<'_>,
    x: &[i16],
    d_in: usize,
    rows: usize,
    d_out: usize,
    ob: usize,
    b: &Block,
    out: &mut [i16],
    stride: usize,
) -> u32 {
    let nk = tile.len();
    let Some(q) = b.vector() else {
        return 0;
    };
    if nk == 0 || nk > 2 * TAIL_PAIRS || rows > 32 {
        return 0;
    }
    let mut pairs: TailPairs = [[0; 2 * OUT_BLOCK]; TAIL_PAIRS];
    for (k, row) in tile.iter().enumerate() {
        if let Some(p) = pairs.get_mut(k / 2) {
            for (o, &w) in row.iter().enumerate() {
                p[2 * o + k % 2] = w;
            }
        }
    }
    let rows_of = TailRows {
        pairs: &pairs,
        x,
        d_in,
        k0: t.k0,
        nk,
        rows,
        base: t.sums,
        d_out,
        ob,
    };
    tail_rows_requant(&rows_of, &q, out, stride, b.col)
}

/// The full output blocks of a [`linear_tail`] of an `i16` layer with at
/// most `2 · TAIL_PAIRS` tail inputs, from `o0` on, through
/// [`tail_rows_requant`] with its weight pairs and requantizers read from
/// the blob (no widened tile, no [`SplitBlock`]): the same kernel and the
/// same integers as [`tail_fused`] in [`blocked`], with a fraction of the
/// per-block work (the G-GRU input layers run 48 such blocks a step).
/// Returns the first output it did not do: `o0` where the target has no
/// such kernel ([`block_requant`]) or the shapes differ, the first block
/// with a requantizer outside the vector form or a row the kernel leaves,
/// or the start of a last partial block; the caller does those the
/// general way.
#[allow(clippy::too_many_arguments)]
fn tail_direct(
    l: &Linear<'_>,
    k0: usize,
    sums: &[i32],
    x: &[i16],
    rows: usize,
    o0: usize,
    end: usize,
    relu: bool,
    out: &mut [i16],
    stride: usize,
) -> usize {
    let (d_in, d_out) = (usize::from(l.inputs), usize::from(l.outputs));
    let nk = d_in.saturating_sub(k0);
    if !block_requant() || l.bits != 16 || nk == 0 || nk > 2 * TAIL_PAIRS || rows > 32 {
        return o0;
    }
    let all = if rows == 32 {
        u32::MAX
    } else {
        (1u32 << rows) - 1
    };
    let mut ob = o0;
    while ob + OUT_BLOCK <= end {
        let mut pairs: TailPairs = [[0; 2 * OUT_BLOCK]; TAIL_PAIRS];
        let mut q = BlockRequant {
            bias: [0; OUT_BLOCK],
            mult: [0; OUT_BLOCK],
            half: [0; OUT_BLOCK],
            hs: [0; OUT_BLOCK],
            lo: if relu { 0 } else { i16::MIN },
        };
        for i in 0..OUT_BLOCK {
            let o = ob + i;
            let at = 2 * (o * d_in + k0);
            let (Some(bytes), Some(f)) = (l.weight.get(at..at + 2 * nk), Fast::new(l.requant(o)))
            else {
                return ob;
            };
            for (k, b) in bytes.chunks_exact(2).enumerate() {
                if let Some(p) = pairs.get_mut(k / 2) {
                    p[2 * i + k % 2] = i16::from_le_bytes([b[0], b[1]]);
                }
            }
            (q.bias[i], q.mult[i], q.half[i], q.hs[i]) = (l.bias(o), f.m, f.half, f.hs);
        }
        let t = TailRows {
            pairs: &pairs,
            x,
            d_in,
            k0,
            nk,
            rows,
            base: sums,
            d_out,
            ob,
        };
        if tail_rows_requant(&t, &q, out, stride, ob - o0) & all != all {
            return ob;
        }
        ob += OUT_BLOCK;
    }
    ob
}

/// Every row of `x` against one output block, except those whose bit is
/// set in `skip` (rows `≥ 32` are never skipped): `sums(r, row)` its exact
/// sums, requantized into `out[r · stride + col ..]`.
#[inline]
#[allow(clippy::too_many_arguments)]
fn block_rows(
    sums: impl Fn(usize, &[i16]) -> [i64; OUT_BLOCK],
    x: &[i16],
    d_in: usize,
    rows: usize,
    b: &Block,
    out: &mut [i16],
    stride: usize,
    skip: u32,
) {
    let vector = b.vector();
    for (r, xr) in x.chunks_exact(d_in).take(rows).enumerate() {
        if r < 32 && skip & (1 << r) != 0 {
            continue;
        }
        let at = r * stride + b.col;
        let s = sums(r, xr);
        if let (Some(q), Some(dst)) = (&vector, out.get_mut(at..at + OUT_BLOCK)) {
            if requant_block(&s, q, dst) {
                continue;
            }
        }
        let lanes = b.lanes.as_ref();
        requant_group(&s, lanes, &b.bias, &b.rq, b.relu, b.n, out, at);
    }
}

/// The first `n` of a group of `N` sums (adjacent outputs), requantized
/// into `out[at .. at + n]`: all at once in [`Lanes`] form where there is
/// one and every biased sum fits `i32`, else output by output.
#[inline]
#[allow(clippy::too_many_arguments)]
fn requant_group<S: Sum, const N: usize>(
    sums: &[S; N],
    lanes: Option<&Lanes<N>>,
    bias: &[i32; N],
    rq: &[Requant; N],
    relu: bool,
    n: usize,
    out: &mut [i16],
    at: usize,
) {
    let fast = lanes.and_then(|q| q.apply(sums, bias));
    match (fast, out.get_mut(at..at + n)) {
        (Some(y), Some(dst)) => {
            for (d, &v) in dst.iter_mut().zip(&y) {
                *d = v;
            }
        }
        _ => {
            // Zipped, not indexed: no bounds check (a panic path the
            // no-panic link check finds) in any build.
            let per = sums.iter().zip(bias.iter().zip(rq));
            for (i, (&s, (&b, &q))) in per.enumerate().take(n) {
                if let Some(dst) = out.get_mut(at + i) {
                    *dst = requantize_one(s.wide(b), q, relu);
                }
            }
        }
    }
}

/// [`blocked`] of an `i16` layer through [`SplitBlock`] (while
/// [`split_w16`]), in its own frame so that other targets never reserve
/// the 2 KB block on their stack.
#[inline(never)]
#[allow(clippy::too_many_arguments)]
fn blocked_split<const TAIL: bool>(
    l: &Linear<'_>,
    x: &[i16],
    rows: usize,
    o0: usize,
    end: usize,
    relu: bool,
    out: &mut [i16],
    stride: usize,
    scratch: &mut [i16],
    tail: Option<Tail<'_>>,
) {
    let mut block = SplitBlock::default();
    blocked::<TAIL>(
        l,
        x,
        rows,
        o0,
        end,
        relu,
        out,
        stride,
        scratch,
        Some(&mut block),
        tail,
    );
}

/// The requantizers of one output block in lane form, the [`Fast`] form
/// applied to all [`OUT_BLOCK`] outputs at once (straight-line lane
/// arithmetic that vectorises: `VPMULDQ`, `VPSRAVD`, clamps): only when
/// every requantizer has one (`None` otherwise).
struct Lanes<const N: usize> {
    m: [i32; N],
    half: [i64; N],
    hs: [u32; N],
    relu: bool,
}

impl Lanes<QUAD> {
    /// These four lanes with `bias` in the form of [`requant_quads`].
    fn quad(&self, bias: [i32; QUAD]) -> QuadRequant {
        QuadRequant {
            bias,
            mult: self.m,
            half: self.half,
            hs: self.hs,
            lo: if self.relu { 0 } else { i16::MIN },
        }
    }
}

impl<const N: usize> Lanes<N> {
    fn new(rq: &[Requant; N], relu: bool) -> Option<Self> {
        let mut q = Self {
            m: [0; N],
            half: [0; N],
            hs: [0; N],
            relu,
        };
        for (i, &r) in rq.iter().enumerate() {
            let f = Fast::new(r)?;
            (q.m[i], q.half[i], q.hs[i]) = (f.m, f.half, f.hs);
        }
        Some(q)
    }

    /// The requantized block, or `None` if some sum plus bias does not
    /// fit `i32` (then the caller requantizes output by output).
    #[inline]
    fn apply<S: Sum>(&self, sums: &[S; N], bias: &[i32; N]) -> Option<[i16; N]> {
        let mut y = [0i16; N];
        let mut fits = true;
        for i in 0..N {
            let (v32, ok) = sums[i].biased(bias[i]);
            fits &= ok;
            let f = Fast {
                m: self.m[i],
                half: self.half[i],
                hs: self.hs[i],
            };
            y[i] = narrow(f.apply(v32), self.relu);
        }
        fits.then_some(y)
    }
}

/// Partial sums of a layer given for a [`linear_tail`]: `sums[r · outputs
/// + o]` is the exact sum of inputs `0 .. k0` of output `o` for row `r`.
#[derive(Clone, Copy)]
struct Tail<'s> {
    k0: usize,
    sums: &'s [i32],
}

/// **Operation: the `i32` partial sums of a linear layer over its first
/// inputs** (the G-GRU input layers' columns that stay the same for a
/// whole rollout; [`linear_tail`] adds the others): `sums[r · outputs + o]
/// = Σ_{k < k1} x[r][k] · w[o][k]` for every output `o` and row `r <
/// rows` of `x` (`[rows, inputs]`), exact. Returns `true` if every sum
/// fits `i32` and was written; `false` (the contents of `sums` then
/// unspecified) otherwise, or if `sums` holds fewer than `rows · outputs`
/// words, `scratch` fewer than `k1`, or `k1` exceeds the inputs. Portable
/// on every target (once per rollout, its work is small).
pub fn linear_sums(
    l: &Linear<'_>,
    x: &[i16],
    rows: usize,
    k1: usize,
    sums: &mut [i32],
    scratch: &mut [i16],
) -> bool {
    let (d_in, d_out) = (usize::from(l.inputs), usize::from(l.outputs));
    if k1 > d_in || sums.len() < rows * d_out || x.len() < rows * d_in {
        return false;
    }
    let Some(w) = scratch.get_mut(..k1) else {
        return false;
    };
    for o in 0..d_out {
        if widen(l, o, 0, w) < k1 {
            return false;
        }
        for (r, xr) in x.chunks_exact(d_in.max(1)).take(rows).enumerate() {
            let v = dot(l, w, xr.get(..k1).unwrap_or(&[]));
            let (Ok(v), Some(dst)) = (i32::try_from(v), sums.get_mut(r * d_out + o)) else {
                return false;
            };
            *dst = v;
        }
    }
    true
}

/// **Operation: a linear layer over its last inputs, after given partial
/// sums of the first** ([`linear_sums`]), with its requantization: for
/// outputs `o0 .. o0 + n` and rows `r < rows` of `x` (`[rows, inputs]`,
/// whole rows; only inputs `k0 ..` are read),
///
/// ```text
/// out[r · stride + (o − o0)] = sat16(requant[o](sums[r · outputs + o] + Σ_{k ≥ k0} x[r][k] · w[o][k] + b[o]))
/// ```
///
/// then `max(·, 0)` if `relu`: where `sums` holds [`linear_sums`] of the
/// same rows up to `k0`, exactly [`linear`] of the whole rows (the sum is
/// the same exact integer). Layers whose last `inputs − k0` are at most
/// [`SMALL_INPUTS`] run output-blocked (`scratch`: `OUT_BLOCK · (inputs −
/// k0)` words), through the target's split blocks and vector
/// requantization (AVX2); others row by row (`scratch`: `inputs − k0`
/// words). Rows past `sums.len() / outputs` and mismatched lengths only
/// shorten the work (never a panic).
#[allow(clippy::too_many_arguments)]
pub fn linear_tail(
    l: &Linear<'_>,
    sums: &[i32],
    k0: usize,
    x: &[i16],
    rows: usize,
    o0: usize,
    n: usize,
    relu: bool,
    out: &mut [i16],
    stride: usize,
    scratch: &mut [i16],
) {
    let (d_in, d_out) = (usize::from(l.inputs), usize::from(l.outputs));
    let end = o0.saturating_add(n).min(d_out);
    let rows = rows.min(sums.len() / d_out.max(1));
    let k0 = k0.min(d_in);
    let nk = d_in - k0;
    let tail = Some(Tail { k0, sums });
    if nk <= SMALL_INPUTS && scratch.len() >= OUT_BLOCK * nk {
        if l.bits == 16 && split_w16() {
            // Whole blocks straight from the blob into the fused kernel;
            // the first block it leaves, and those after it, as before.
            let from = tail_direct(l, k0, sums, x, rows, o0, end, relu, out, stride);
            if from < end {
                let out = out.get_mut(from - o0..).unwrap_or(&mut []);
                blocked_split::<true>(l, x, rows, from, end, relu, out, stride, scratch, tail);
            }
        } else {
            blocked::<true>(l, x, rows, o0, end, relu, out, stride, scratch, None, tail);
        }
        return;
    }
    let Some(w) = scratch.get_mut(..nk) else {
        return;
    };
    for o in o0..end {
        if widen(l, o, k0, w) < nk {
            return;
        }
        let (b, rq) = (i64::from(l.bias(o)), l.requant(o));
        for (r, xr) in x.chunks_exact(d_in.max(1)).take(rows).enumerate() {
            let p = i64::from(sums.get(r * d_out + o).copied().unwrap_or(0));
            let v = p.wrapping_add(dot(l, w, xr.get(k0..).unwrap_or(&[])));
            if let Some(dst) = out.get_mut(r * stride + (o - o0)) {
                *dst = requantize_one(v.wrapping_add(b), rq, relu);
            }
        }
    }
}

/// **Operation: partial sums of a linear layer** (the G-GRU head's last
/// layer, `d_out = 3`, run by chunks of inputs). Adds to `acc`
/// (`[rows, outputs]` partial sums, [`crate::format::ACC_WORDS`] `i16`
/// words each, [`crate::layers::acc_get`]) the contribution of inputs
/// `k0 .. k0 + nk` of every output: `acc[r][o] += Σ_{k < nk} w[o][k0 + k]
/// · x[r][k]`, `x: [rows, nk]`, exact (`i64`, wrapping only past the
/// format's bounds). Start from zeros, add every input range once, then
/// [`crate::layers::finish`]: the result is the layer's exact sum whatever
/// the split. `scratch` holds `nk` widened weights. Portable on every
/// target (its work is small).
pub fn linear_partial(
    l: &Linear<'_>,
    x: &[i16],
    rows: usize,
    k0: usize,
    nk: usize,
    acc: &mut [i16],
    scratch: &mut [i16],
) {
    let d_out = usize::from(l.outputs);
    let Some(w) = scratch.get_mut(..nk) else {
        return;
    };
    if nk == 0 {
        return;
    }
    for o in 0..d_out {
        // An i16 row read from the blob in place, where the target has a
        // kernel for short rows (AVX2), all rows' sums at once.
        let mut sums = [0i64; SUMS];
        if l.bits == 16 && rows <= SUMS {
            let at = 2 * (o * usize::from(l.inputs) + k0);
            let row = l.weight.get(at..at + 2 * nk).unwrap_or(&[]);
            if dot_rows_w16le_short(row, nk, x, &mut sums[..rows]) {
                for (r, &v) in sums[..rows].iter().enumerate() {
                    let i = r * d_out + o;
                    acc_set(acc, i, acc_get(acc, i).wrapping_add(v));
                }
                continue;
            }
        }
        let n = widen(l, o, k0, w);
        let w = w.get(..n).unwrap_or(&[]);
        for (r, xr) in x.chunks_exact(nk).take(rows).enumerate() {
            let i = r * d_out + o;
            acc_set(acc, i, acc_get(acc, i).wrapping_add(dot(l, w, xr)));
        }
    }
}
