//! Blob layers on top of [`crate::kernels`]: a linear layer read straight
//! from its blob record, the BN1 affine, format conversions.
//!
//! Numerics are those of the kernels: exact integer accumulation, one
//! [`Requant::apply`] (round half up), saturation to `i16`.

use crate::fixed::{round_shift_i64, saturate_i16, saturate_i16_i64, Requant};
use crate::format::{read_i16, read_i32, Affine, Linear, LINEAR_CHUNK};
use crate::kernels::linear_i8;

/// `y = W x + b` of a blob layer for `rows` rows of `x` (`[rows, inputs]`)
/// into `out` (`[rows, outputs]`), optional relu.
///
/// 8-bit layers run [`linear_i8`] on [`LINEAR_CHUNK`] output channels at a
/// time (each weight row still serves all rows; `tile` holds one
/// `[rows, LINEAR_CHUNK]` result); 16-bit layers decode their weights
/// while accumulating in `i64`. Lengths were validated by the loader;
/// mismatches only shorten the work (never a panic).
pub fn linear(
    l: &Linear<'_>,
    x: &[i16],
    rows: usize,
    relu: bool,
    out: &mut [i16],
    tile: &mut [i16],
) {
    let d_in = usize::from(l.inputs);
    let d_out = usize::from(l.outputs);
    if l.bits == 16 {
        linear_wide(l, x, rows, relu, out);
        return;
    }
    let w_all: &[i8] = bytemuck::cast_slice(l.weight);
    let mut o0 = 0;
    while o0 < d_out {
        let n = LINEAR_CHUNK.min(d_out - o0);
        let mut bias = [0i32; LINEAR_CHUNK];
        let mut rq = [Requant::IDENTITY; LINEAR_CHUNK];
        for k in 0..n {
            bias[k] = l.bias(o0 + k);
            rq[k] = l.requant(o0 + k);
        }
        let w = w_all.get(o0 * d_in..(o0 + n) * d_in).unwrap_or(&[]);
        let Some(t) = tile.get_mut(..rows * n) else {
            return;
        };
        linear_i8(x, rows, w, &bias[..n], &rq[..n], relu, t);
        for r in 0..rows {
            let src = t.get(r * n..(r + 1) * n).unwrap_or(&[]);
            if let Some(dst) = out.get_mut(r * d_out + o0..r * d_out + o0 + n) {
                dst.copy_from_slice(src);
            }
        }
        o0 += n;
    }
}

fn linear_wide(l: &Linear<'_>, x: &[i16], rows: usize, relu: bool, out: &mut [i16]) {
    let d_in = usize::from(l.inputs);
    let d_out = usize::from(l.outputs);
    for o in 0..d_out {
        let b = i64::from(l.bias(o));
        let rq = l.requant(o);
        let w = l
            .weight
            .get(2 * o * d_in..2 * (o + 1) * d_in)
            .unwrap_or(&[]);
        for r in 0..rows {
            let xr = x.get(r * d_in..(r + 1) * d_in).unwrap_or(&[]);
            let mut acc = 0i64;
            for (wk, &xk) in w.chunks_exact(2).zip(xr) {
                let wk = i16::from_le_bytes([wk[0], wk[1]]);
                acc = acc.wrapping_add(i64::from(i32::from(wk) * i32::from(xk)));
            }
            let y = saturate_i16(rq.apply(acc.wrapping_add(b)));
            if let Some(dst) = out.get_mut(r * d_out + o) {
                *dst = if relu { y.max(0) } else { y };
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
mod tests {
    use super::*;

    #[test]
    fn convert_rounds_half_up_and_saturates() {
        assert_eq!(convert(5, 1, 0), 3);
        assert_eq!(convert(-5, 1, 0), -2);
        assert_eq!(convert(3, 0, 2), 12);
        assert_eq!(convert(20000, 0, 2), i16::MAX);
        assert_eq!(convert(-7, 4, 4), -7);
    }

    #[test]
    fn chunked_linear_matches_one_pass() {
        // 40 outputs (3 chunks), 5 inputs, 3 rows.
        let (o, i, rows) = (40usize, 5usize, 3usize);
        let w: [u8; 200] = core::array::from_fn(|k| ((k * 37 + 11) % 251) as u8);
        let bias: [u8; 160] = core::array::from_fn(|k| if k % 4 == 0 { (k / 4) as u8 } else { 0 });
        let rq_one = [0u8, 0, 0, 0x40, 0xF9]; // 2^30 · 2^-(31-7) = 64
        let mut rq = [0u8; 200];
        for c in 0..o {
            rq[5 * c..5 * c + 5].copy_from_slice(&rq_one);
        }
        let l = Linear {
            bits: 8,
            outputs: o as u16,
            inputs: i as u16,
            out_frac: 0,
            weight: &w,
            bias: &bias,
            requant: &rq,
        };
        let x: [i16; 15] = core::array::from_fn(|k| k as i16 * 3 - 20);
        let mut out = [0i16; 120];
        let mut tile = [0i16; 3 * LINEAR_CHUNK];
        linear(&l, &x, rows, false, &mut out, &mut tile);
        for r in 0..rows {
            for c in 0..o {
                let mut acc = i64::from(c as i32);
                for k in 0..i {
                    acc += i64::from(w[c * i + k] as i8) * i64::from(x[r * i + k]);
                }
                assert_eq!(out[r * o + c], saturate_i16((acc * 64) as i32), "{r} {c}");
            }
        }
    }
}
