//! The portable kernels: the specification of every operation of
//! [`crate::kernels`] (what runs where a target has no fast path, and the
//! integers every fast path must give), and the building blocks the
//! target paths share. Each function that a target can speed up asks
//! `Fast` ([`super::FastPaths`]) first, at one call, and computes the rest
//! itself; no `cfg` of a target appears below (the one exception,
//! [`dot_chunk`], is portable Rust shaped for the build's own target
//! features, not a target path).

use super::{FastPaths, KernelSet};
use crate::activation::{sigmoid_q11, tanh_q11};
use crate::fixed::{round_shift_i64, saturate_i16, saturate_i16_i64};

pub(crate) mod linear;
pub use linear::{linear, linear_partial, linear_sums, linear_tail};

/// The portable set: no fast path at all (every [`FastPaths`] default).
#[allow(dead_code)]
pub(super) struct Portable;

impl FastPaths for Portable {
    const SET: KernelSet = KernelSet::Portable;
}

/// `Fast`, the build's fast paths (chosen in [`super`]).
use super::Fast;

/// Products summed in one `i32` partial sum by [`dot_w8`] before widening
/// to `i64`.
///
/// With widened weights `|w| ≤ 255` (every `i8`, and more) and any `i16`
/// activation, `|x · w| ≤ 32768 · 255 < 2²³`, so 256 products sum to less
/// than `2³¹` and cannot overflow `i32`, even for `x = -32768`.
pub const I8_CHUNK: usize = 256;

/// Weights per packed group of the `i8` layout (one 32-bit word).
pub const PACK_GROUP: usize = 4;

/// Where weight `p` of a group is stored within the group (its own
/// inverse: `w[4g+1]` and `w[4g+2]` swap places).
const GROUP_ORDER: [usize; PACK_GROUP] = [0, 2, 1, 3];

/// Channels of the adjacency kernel's accumulator block: 16 (vector
/// lanes) in general, 4 on Cortex-M4/M7, where four `i32` sums stay in
/// registers and each product is one `SMLABB`/`SMLABT` (sixteen would
/// spill to the stack).
const CHANNEL_BLOCK: usize = <Fast as FastPaths>::CHANNEL_BLOCK;

/// The byte position, within a packed `i8` row of `d_in` weights, of the
/// weight of input `k` (`k < d_in`; larger `k` map to themselves).
#[inline]
pub const fn packed_index(k: usize, d_in: usize) -> usize {
    let grouped = d_in - d_in % PACK_GROUP;
    if k < grouped {
        k - k % PACK_GROUP + GROUP_ORDER[k % PACK_GROUP]
    } else {
        k
    }
}

/// Packs one row of `i8` weights from natural order into the blob layout
/// (the module docs). Processes `min(natural.len(), out.len())` weights as
/// a row of that length.
pub fn pack_i8_row(natural: &[i8], out: &mut [u8]) {
    let d_in = natural.len().min(out.len());
    for (k, &w) in natural.iter().enumerate().take(d_in) {
        if let Some(b) = out.get_mut(packed_index(k, d_in)) {
            *b = w as u8;
        }
    }
}

/// Widens one packed `i8` weight row (the blob layout) into `i16` in
/// natural order: `out[k] = w[k]`. The row length is
/// `min(packed.len(), out.len())`.
///
/// Per group this is the Cortex-M4 `SXTB16` pair: bytes 0 and 2 of the
/// group's word are inputs `4g`, `4g + 1`, bytes 1 and 3 inputs `4g + 2`,
/// `4g + 3`.
pub fn unpack_i8_row(packed: &[u8], out: &mut [i16]) {
    let d_in = packed.len().min(out.len());
    let (packed, out) = (&packed[..d_in], &mut out[..d_in]);
    // The target's fast path widens a prefix (whole groups: SXTB16 on
    // Cortex-M4/M7, VLDRB.S16 with MVE, VPMOVSXBW + VPERMW with AVX-512);
    // the portable loop below does the rest.
    let done = Fast::unpack_i8_prefix(packed, out);
    let (packed, out) = (
        packed.get(done..).unwrap_or(&[]),
        out.get_mut(done..).unwrap_or(&mut []),
    );
    let (groups, tail) = packed.as_chunks::<PACK_GROUP>();
    let (out_groups, out_tail) = out.as_chunks_mut::<PACK_GROUP>();
    for (o, g) in out_groups.iter_mut().zip(groups) {
        // SXTB16(word): bytes 0, 2; SXTB16(word, ROR 8): bytes 1, 3.
        *o = [
            i16::from(g[0] as i8),
            i16::from(g[2] as i8),
            i16::from(g[1] as i8),
            i16::from(g[3] as i8),
        ];
    }
    for (o, &b) in out_tail.iter_mut().zip(tail) {
        *o = i16::from(b as i8);
    }
}

/// Decodes one row of `i16` little-endian weights: `out[k]` from bytes
/// `2k, 2k + 1` of `bytes`, for `k < min(bytes.len() / 2, out.len())`.
pub fn decode_i16_row(bytes: &[u8], out: &mut [i16]) {
    if Fast::decode_i16_row(bytes, out) {
        return;
    }
    let (pairs, _) = bytes.as_chunks::<2>();
    for (o, p) in out.iter_mut().zip(pairs) {
        *o = i16::from_le_bytes(*p);
    }
}

/// The smallest and largest weight of the packed `i4` layout
/// (`bits = 4`): a nibble is a 4-bit two's-complement integer.
pub const I4_MIN: i8 = -8;
/// See [`I4_MIN`].
pub const I4_MAX: i8 = 7;

/// Bytes of one packed `i4` row of `d_in` weights: two weights per byte,
/// the last byte half used when `d_in` is odd.
#[inline]
pub const fn i4_row_bytes(d_in: usize) -> usize {
    d_in.div_ceil(2)
}

/// The weight of input `k` of a packed `i4` row (0 past its end): the low
/// nibble of byte `k / 2` for even `k`, the high nibble for odd `k`, each a
/// 4-bit two's-complement integer (`0x8` is −8, `0xF` is −1).
#[inline]
pub fn i4_at(packed: &[u8], k: usize) -> i16 {
    match packed.get(k / 2) {
        Some(&b) if k.is_multiple_of(2) => i16::from(((b << 4) as i8) >> 4),
        Some(&b) => i16::from((b as i8) >> 4),
        None => 0,
    }
}

/// Packs one row of `i4` weights (natural order, each in [`I4_MIN`] ..=
/// [`I4_MAX`]) into the blob layout of `bits = 4` (`runtime/FORMAT.md`):
/// weight `2i` in the low nibble of byte `i`, weight `2i + 1` in its high
/// nibble; with an odd count the last high nibble is 0. Packs
/// `min(natural.len(), 2 · out.len())` weights into the first
/// [`i4_row_bytes`] of them bytes of `out`. Returns `false`, writing
/// nothing, if a weight is out of range.
pub fn pack_i4_row(natural: &[i8], out: &mut [u8]) -> bool {
    let n = natural.len().min(2 * out.len());
    let natural = &natural[..n];
    if natural.iter().any(|&w| !(I4_MIN..=I4_MAX).contains(&w)) {
        return false;
    }
    for (b, pair) in out.iter_mut().zip(natural.chunks(2)) {
        let lo = pair[0] as u8 & 0x0F;
        let hi = pair.get(1).map_or(0, |&w| w as u8 & 0x0F);
        *b = lo | (hi << 4);
    }
    true
}

/// Rewrites one packed `i4` row of `d_in` weights as the packed `i8` row of
/// the same weights ([`pack_i8_row`]'s layout), into `out[..d_in]`: per
/// group of four, bytes `2g`, `2g + 1` hold `w[4g] … w[4g+3]` as nibbles
/// and become `w[4g], w[4g+2], w[4g+1], w[4g+3]`; the last `d_in mod 4`
/// weights in natural order. Writes `min(d_in, out.len(), 2 · packed.len())`
/// weights.
pub fn i4_row_as_packed_i8(packed: &[u8], d_in: usize, out: &mut [u8]) {
    let d_in = d_in.min(out.len()).min(2 * packed.len());
    let groups = d_in / PACK_GROUP;
    let (g4, _) = packed.as_chunks::<2>();
    let (g8, _) = out.as_chunks_mut::<PACK_GROUP>();
    let lo = |b: u8| (((b << 4) as i8) >> 4) as u8;
    let hi = |b: u8| ((b as i8) >> 4) as u8;
    for (o, b) in g8.iter_mut().zip(g4).take(groups) {
        *o = [lo(b[0]), lo(b[1]), hi(b[0]), hi(b[1])];
    }
    for k in PACK_GROUP * groups..d_in {
        if let Some(o) = out.get_mut(k) {
            *o = i4_at(packed, k) as i8 as u8;
        }
    }
}

/// Widens one packed `i4` row (the blob layout of `bits = 4`) into `i16`
/// in natural order: `out[k]` for `k < min(out.len(), 2 · packed.len())`
/// ([`i4_at`]). Portable on every target: no fast path takes `i4` rows.
pub fn unpack_i4_row(packed: &[u8], out: &mut [i16]) {
    let (pairs, tail) = out.as_chunks_mut::<2>();
    for (o, &b) in pairs.iter_mut().zip(packed) {
        // Sign-extend each nibble: shift it to the top of an i8, then back.
        *o = [i16::from(((b << 4) as i8) >> 4), i16::from((b as i8) >> 4)];
    }
    if let (Some(o), Some(&b)) = (tail.first_mut(), packed.get(pairs.len())) {
        *o = i16::from(((b << 4) as i8) >> 4);
    }
}

/// `Σₖ w[k] · x[k]` over the common prefix, exact, for widened `i8`
/// weights (`|w[k]| ≤ 255`, what [`unpack_i8_row`] produces).
///
/// Partial sums of [`I8_CHUNK`] = 256 products in `i32` (each product
/// `< 2²³` in magnitude, so a chunk cannot overflow), widened to `i64`
/// between chunks: exact for any length the format allows. Outside the
/// weight bound the partial sums wrap (still no panic).
#[inline]
pub fn dot_w8(w: &[i16], x: &[i16]) -> i64 {
    if w.len() <= I8_CHUNK {
        return i64::from(dot_chunk(w, x));
    }
    let mut total = 0i64;
    for (wc, xc) in w.chunks(I8_CHUNK).zip(x.chunks(I8_CHUNK)) {
        total = total.wrapping_add(i64::from(dot_chunk(wc, xc)));
    }
    total
}

/// [`dot_w8`] of one widened row `w` (`d_in = w.len()`) with every row of
/// `x` (`[rows, d_in]`): `sums[r] = Σₖ w[k] · x[r][k]` for
/// `r < min(rows, sums.len())`: the joint loop of a linear layer.
pub fn dot_rows_w8(w: &[i16], x: &[i16], sums: &mut [i64]) {
    let d = w.len();
    if d == 0 {
        sums.iter_mut().for_each(|s| *s = 0);
        return;
    }
    for (s, xr) in sums.iter_mut().zip(x.chunks_exact(d)) {
        *s = dot_w8(w, xr);
    }
}

/// [`dot_rows_w8`] for rows of at most [`I8_CHUNK`] inputs, whose sums
/// are the exact `i32` chunk sums (`|w| ≤ 255`): `sums[r] = Σₖ w[k] ·
/// x[r][k]` for `r < min(rows, sums.len())`. Longer rows (`w.len() >
/// I8_CHUNK`) write nothing and return `false`; use [`dot_rows_w8`].
pub fn dot_rows_w8_i32(w: &[i16], x: &[i16], sums: &mut [i32]) -> bool {
    let d = w.len();
    if d > I8_CHUNK {
        return false;
    }
    if Fast::dot_rows_w8_i32(w, x, sums) {
        return true;
    }
    if d == 0 {
        sums.iter_mut().for_each(|s| *s = 0);
        return true;
    }
    for (s, xr) in sums.iter_mut().zip(x.chunks_exact(d)) {
        *s = dot_chunk(w, xr);
    }
    true
}

/// Whether the build has the Cortex-M55 MVE kernels: the paths that only
/// they have ([`requantize_i32`], [`dot_rows_w16_i32`],
/// [`sigmoid_add_q11`], [`tanh_gate_q11`], [`state_update_q15`]) return
/// `false` everywhere else, and callers test this first so that other
/// targets compile none of it.
pub const MVE: bool = matches!(<Fast as FastPaths>::SET, KernelSet::CortexMMve);

/// The requantization of one output channel over `i32` sums, where the
/// build has a vector form of it (MVE on Cortex-M55; everywhere else this
/// returns `false` at once): `out[k · stride] = clamp(⌊((sums[k] + b) · m +
/// 2^(s−1)) / 2^s⌋, lo, 32767)` for `k < sums.len()`, with `lo = 0` if
/// `relu` and `-32768` otherwise, for a total right shift `s` of 32 to 62
/// (`crate::layers`' fast form of [`crate::fixed::Requant::apply`] on
/// `sums[k] + b` computed in `i32`).
///
/// Returns `true` if it did all of it. `false` means the caller must
/// requantize every output itself: either nothing was written (`s` out of
/// range, no sums, `stride = 0`, `out` shorter than `(sums.len() − 1) ·
/// stride + 1`, no vector form), or some `sums[k] + b` overflowed `i32`, in
/// which case outputs were written from the wrapped value.
#[inline]
pub fn requantize_i32(
    sums: &[i32],
    b: i32,
    m: i32,
    s: u32,
    relu: bool,
    out: &mut [i16],
    stride: usize,
) -> bool {
    Fast::requantize_i32(sums, b, m, s, relu, out, stride)
}

/// Whether linear layers with `i8` weights take two output rows per pass
/// ([`unpack_i8_rows2`] + [`dot2_rows_w8_i32`]): on Cortex-M4/M7, where
/// the two-row kernel needs fewer loads per MAC than the one-row one. The
/// same integers either way.
pub const PAIRED_ROWS: bool = <Fast as FastPaths>::PAIRED_ROWS;

/// Widens two packed `i8` rows of `d = min(row0.len(), row1.len())`
/// weights into `out`, interleaved by groups of four: group `g` of row 0 at
/// words `8g .. 8g + 4`, of row 1 at `8g + 4 .. 8g + 8`, each in natural
/// order. `d` must be a multiple of four and `out` hold `2 · d` words;
/// otherwise nothing is written and the result is `false`.
pub fn unpack_i8_rows2(row0: &[u8], row1: &[u8], out: &mut [i16]) -> bool {
    let d = row0.len().min(row1.len());
    if !d.is_multiple_of(PACK_GROUP) || out.len() < 2 * d {
        return false;
    }
    if Fast::unpack_i8_rows2(row0, row1, d, out) {
        return true;
    }
    let (g0, _) = row0[..d].as_chunks::<PACK_GROUP>();
    let (g1, _) = row1[..d].as_chunks::<PACK_GROUP>();
    let (og, _) = out[..2 * d].as_chunks_mut::<{ 2 * PACK_GROUP }>();
    for ((o, a), b) in og.iter_mut().zip(g0).zip(g1) {
        let mut lo = [0i16; PACK_GROUP];
        let mut hi = [0i16; PACK_GROUP];
        unpack_i8_row(a, &mut lo);
        unpack_i8_row(b, &mut hi);
        o[..PACK_GROUP].copy_from_slice(&lo);
        o[PACK_GROUP..].copy_from_slice(&hi);
    }
    true
}

/// Two output rows of an `i8` layer at once: `sums0[r]`, `sums1[r]` are
/// the exact `i32` chunk sums (as [`dot_rows_w8_i32`]) of the two rows in
/// `w2` (interleaved as [`unpack_i8_rows2`] writes them, `2 · d` words)
/// with row `r` of `x` (`[rows, d]`), for `r < min(rows, sums0.len(),
/// sums1.len())`. `d` must be a multiple of four and at most
/// [`I8_CHUNK`]; otherwise nothing is written and the result is `false`.
pub fn dot2_rows_w8_i32(
    w2: &[i16],
    x: &[i16],
    d: usize,
    sums0: &mut [i32],
    sums1: &mut [i32],
) -> bool {
    if !d.is_multiple_of(PACK_GROUP) || d > I8_CHUNK || w2.len() < 2 * d {
        return false;
    }
    if Fast::dot2_rows_w8_i32(w2, x, d, sums0, sums1) {
        return true;
    }
    if d == 0 {
        sums0
            .iter_mut()
            .chain(sums1.iter_mut())
            .for_each(|s| *s = 0);
        return true;
    }
    let (wg, _) = w2[..2 * d].as_chunks::<{ 2 * PACK_GROUP }>();
    for ((s0, s1), xr) in sums0
        .iter_mut()
        .zip(sums1.iter_mut())
        .zip(x.chunks_exact(d))
    {
        let (xg, _) = xr.as_chunks::<PACK_GROUP>();
        let (mut a0, mut a1) = (0i32, 0i32);
        for (w, xv) in wg.iter().zip(xg) {
            for i in 0..PACK_GROUP {
                a0 = a0.wrapping_add(i32::from(w[i]) * i32::from(xv[i]));
                a1 = a1.wrapping_add(i32::from(w[PACK_GROUP + i]) * i32::from(xv[i]));
            }
        }
        (*s0, *s1) = (a0, a1);
    }
    true
}

/// Output rows of an `i8` layer taken per pass by [`dot4_packed_rows_w8_i32`].
pub const QUAD: usize = 4;

/// Whether linear layers with `i8` weights take [`QUAD`] output rows per
/// pass straight from the packed blob rows ([`dot4_packed_rows_w8_i32`]):
/// on x86-64 while [`KernelSet::Avx2`] is in force (not with AVX-512 VNNI,
/// which keeps the one-row `VPDPWSSD` kernel of `x86`), where the kernel
/// widens the four rows once and shares every activation load between
/// them. The same integers either way.
#[inline]
pub fn quad_rows() -> bool {
    Fast::quad_rows()
}

/// Four output rows of an `i8` layer at once, read packed (the blob
/// layout, `d` bytes each) from `rows`: `sums[4 · r + i]` is the exact
/// `i32` chunk sum (as [`dot_rows_w8_i32`]) of row `i` with row `r` of `x`
/// (`[rows, d]`), for `r < m = min(x.len() / d, sums.len() / 4)`; `wide`
/// is scratch for the four widened rows (`4 · d` words). `d` must be
/// positive, at most [`I8_CHUNK`] and each row at least `d` bytes;
/// otherwise nothing is written and the result is `false`.
pub fn dot4_packed_rows_w8_i32(
    rows: [&[u8]; QUAD],
    x: &[i16],
    d: usize,
    sums: &mut [i32],
    wide: &mut [i16],
) -> bool {
    if !dot4_shape(rows, d, wide) {
        return false;
    }
    let m = (x.len() / d).min(sums.len() / QUAD);
    let Some(x) = x.get(..m * d) else {
        return false;
    };
    if Fast::dot4_packed_rows_w8_i32(rows, x, d, sums, wide) {
        return true;
    }
    let w = &mut wide[..d];
    for (i, row) in rows.iter().enumerate() {
        unpack_i8_row(&row[..d], w);
        for (r, xr) in x.chunks_exact(d).enumerate() {
            if let Some(s) = sums.get_mut(QUAD * r + i) {
                *s = dot_chunk(w, xr);
            }
        }
    }
    true
}

/// The shapes [`dot4_packed_rows_w8_i32`] and [`dot4_requant`] take: `d`
/// positive and at most [`I8_CHUNK`], every row at least `d` bytes, and
/// `wide` the four widened rows.
#[inline]
fn dot4_shape(rows: [&[u8]; QUAD], d: usize, wide: &[i16]) -> bool {
    d > 0 && d <= I8_CHUNK && rows.iter().all(|r| r.len() >= d) && wide.len() >= QUAD * d
}

/// [`dot4_packed_rows_w8_i32`] then [`requant_quads`] of its sums in one
/// call of the target's kernel, where it has one (AVX2): `Some(done)` with
/// the sums of every row of `x` in `sums` and the first `done` joints
/// requantized into `out`, or `None` (nothing written; the caller takes the
/// two calls). The same integers as those two.
#[inline]
#[allow(clippy::too_many_arguments)]
pub(crate) fn dot4_requant(
    rows: [&[u8]; QUAD],
    x: &[i16],
    d: usize,
    sums: &mut [[i32; QUAD]],
    wide: &mut [i16],
    q: &QuadRequant,
    out: &mut [i16],
    start: usize,
    stride: usize,
) -> Option<usize> {
    if !dot4_shape(rows, d, wide) {
        return None;
    }
    Fast::dot4_requant(rows, x, d, sums, wide, q, out, start, stride)
}

/// One output's requantizer in the form the fused kernels take
/// ([`pair_requant_w8`]): for an `i32` sum `v` (bias included, see
/// [`FastRequant::apply`]), `⌊(v · m + 2^(31 + hs)) / 2^(32 + hs)⌋`, i.e.
/// a total right shift `s = 32 + hs` of 33 to 62 bits with round half up:
/// `((v · m) >> 32) + 2^(hs − 1)` then `>> hs` (the high word of the
/// product floors, and `2^(31 + hs)` is a whole multiple of `2³²`). The
/// same integer as `crate::layers`' fast requantization of the same shift
/// (and so as [`crate::fixed::Requant::apply`]). `#[repr(C)]` (three
/// words in this order): the Cortex-M4/M7 block of [`pairs_requant_w8`]
/// reads the pairs after the first straight from the caller's slice.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(C)]
pub struct FastRequant {
    /// Added to the dot product in `i32`; the fused kernels take only
    /// biases with which no sum can overflow ([`bias_fits`]).
    pub bias: i32,
    /// The Q31 multiplier.
    pub m: i32,
    /// The shift past 32 bits, `1 ..= 30`.
    pub hs: u32,
}

impl FastRequant {
    /// A placeholder (zero multiplier; [`FastRequant::valid`]).
    pub const ZERO: Self = Self {
        bias: 0,
        m: 0,
        hs: 1,
    };

    /// Whether `hs` is in the range the kernels take (`1 ..= 30`).
    #[inline]
    pub const fn valid(self) -> bool {
        self.hs >= 1 && self.hs <= 30
    }

    /// The rounded, shifted value of `v` (bias already added), before
    /// saturation: `|v · m| ≤ 2⁶²`, so the high word is at most `2³⁰` in
    /// magnitude and adding `2^(hs − 1) ≤ 2²⁹` stays in `i32`.
    #[inline]
    pub fn apply(self, v: i32) -> i32 {
        let hs = self.hs.clamp(1, 30);
        let hi = ((i64::from(v) * i64::from(self.m)) >> 32) as i32;
        hi.wrapping_add(1 << (hs - 1)) >> hs
    }

    /// `apply(sum + bias)` saturated to `i16` (to `[0, 32767]` with
    /// `relu`), or `None` if `sum + bias` overflows `i32`.
    #[inline]
    pub fn output(self, sum: i32, relu: bool) -> Option<i16> {
        let (v, overflow) = sum.overflowing_add(self.bias);
        if overflow {
            return None;
        }
        let lo = if relu { 0 } else { i32::from(i16::MIN) };
        Some(self.apply(v).max(lo).min(i32::from(i16::MAX)) as i16)
    }
}

/// Whether no `i8`-weight sum of `d` inputs plus `bias` can overflow
/// `i32`: `|Σ w · x| ≤ d · 128 · 32768 = d · 2²²`, so `|bias| + d · 2²² <
/// 2³¹` suffices (`d ≤ 256`: `|bias| < 2³⁰`; calibrated biases are far
/// smaller).
#[inline]
pub fn bias_fits(bias: i32, d: usize) -> bool {
    (bias.unsigned_abs() as u64) + ((d as u64) << 22) < 1 << 31
}

/// Two output rows of an `i8` layer with their requantization fused:
/// `rows2` holds packed weight rows `o` and `o + 1` (`2 · d` bytes, the
/// blob's layout: consecutive rows are adjacent), `x` is `[n, d]`, and for
/// every joint `r < n`
///
/// ```text
/// out[at + r · stride + i] = q[i].output(Σₖ w_i[k] · x[r][k], relu)
/// ```
///
/// for `i = 0, 1` (the exact `i32` sum, `|w| ≤ 128`). `scratch` (`2 · d`
/// words) receives the two rows widened ([`unpack_i8_rows2`]'s layout).
///
/// Returns `false`, having written nothing to `out`, if it does not
/// apply: `n = 0`, `d` not a positive multiple of four or above
/// [`I8_CHUNK`], a slice too short for the stated shape, `stride < 2`, a
/// requantizer with `hs` outside `1 ..= 30`, or a bias with which a sum
/// could overflow `i32` ([`bias_fits`]); the caller computes those two
/// columns another way (e.g. [`dot2_rows_w8_i32`] and the general
/// requantization).
#[allow(clippy::too_many_arguments)]
pub fn pair_requant_w8(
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
) -> bool {
    if d == 0 || !d.is_multiple_of(PACK_GROUP) || d > I8_CHUNK || stride < 2 || n == 0 {
        return false;
    }
    if !q[0].valid() || !q[1].valid() || rows2.len() < 2 * d || x.len() < n * d {
        return false;
    }
    if !bias_fits(q[0].bias, d) || !bias_fits(q[1].bias, d) {
        return false;
    }
    if !joint_outputs_fit(n, stride, at, 2, out.len()) {
        return false;
    }
    let Some(w2) = scratch.get_mut(..2 * d) else {
        return false;
    };
    if let Some(ok) = Fast::pair_requant_w8(rows2, d, x, n, q, relu, out, at, stride, w2) {
        return ok;
    }
    // With the bias bound no sum overflows, so every `output` is `Some`.
    if !unpack_i8_rows2(&rows2[..d], &rows2[d..2 * d], w2) {
        return false;
    }
    let w2 = &*w2;
    for (r, xr) in x.chunks_exact(d).take(n).enumerate() {
        let (mut s0, mut s1) = ([0i32; 1], [0i32; 1]);
        if !dot2_rows_w8_i32(w2, xr, d, &mut s0, &mut s1) {
            return false;
        }
        let (Some(y0), Some(y1)) = (q[0].output(s0[0], relu), q[1].output(s1[0], relu)) else {
            return false;
        };
        let o = at + r * stride;
        if let Some([a, b]) = out.get_mut(o..o + 2) {
            (*a, *b) = (y0, y1);
        }
    }
    true
}

/// Pairs of rows each handed to the Cortex-M4/M7 block of
/// [`pairs_requant_w8`] at most (elsewhere the pairs run one at a time).
pub const PAIRS_MAX: usize = 8;

/// [`pair_requant_w8`] for `q.len()` consecutive pairs of rows: pair `p`
/// is rows `o + 2p`, `o + 2p + 1` (`rows` from row `o`, `2 · d` bytes per
/// pair) with requantizers `q[p]`, its outputs at `at + 2p` (`+ r ·
/// stride` for joint `r`). Returns how many pairs, from the first, it did
/// (at most [`PAIRS_MAX`]; fewer where a pair does not apply, see
/// [`pair_requant_w8`]); the caller does the rest another way. On
/// Cortex-M4/M7 up to [`PAIRS_MAX`] pairs run in one assembly block,
/// without a call per pair.
#[allow(clippy::too_many_arguments)]
pub fn pairs_requant_w8(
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
) -> usize {
    let q = q.get(..q.len().min(PAIRS_MAX)).unwrap_or(&[]);
    // The whole batch in the target's fast path where every pair applies;
    // the per-pair checks of `pair_requant_w8` first.
    let ok = d > 0
        && d.is_multiple_of(PACK_GROUP)
        && d <= I8_CHUNK
        && stride >= 2
        && n > 0
        && x.len() >= n * d
        && rows.len() >= 2 * d * q.len()
        && q.iter()
            .all(|p| p.iter().all(|r| r.valid() && bias_fits(r.bias, d)));
    if ok && joint_outputs_fit(n, stride, at, 2 * q.len(), out.len()) {
        if let Some(done) = Fast::pairs_requant_w8(rows, d, x, n, q, relu, out, at, stride, scratch)
        {
            return done;
        }
    }
    each_pair(rows, 2 * d, q, |rows2, qp, p| {
        pair_requant_w8(rows2, d, x, n, qp, relu, out, at + 2 * p, stride, scratch)
    })
}

/// Whether a slice of `len` outputs holds `cols` outputs from `at + r ·
/// stride` for each of `n ≥ 1` joints `r` (the last ends at `at + (n − 1) ·
/// stride + cols`); `false` for `n = 0` or an overflowing span.
#[inline]
fn joint_outputs_fit(n: usize, stride: usize, at: usize, cols: usize, len: usize) -> bool {
    n.checked_sub(1)
        .and_then(|r| r.checked_mul(stride))
        .and_then(|v| v.checked_add(at))
        .and_then(|v| v.checked_add(cols))
        .is_some_and(|last| last <= len)
}

/// The portable loop of the batched kernels: `pair(rows of pair p, q[p],
/// p)` for the pairs in order, each `per_pair` bytes of `rows`, until one
/// returns `false` or the rows run out; how many returned `true`.
#[inline]
fn each_pair<Q: Copy>(
    rows: &[u8],
    per_pair: usize,
    q: &[[Q; 2]],
    mut pair: impl FnMut(&[u8], [Q; 2], usize) -> bool,
) -> usize {
    let mut done = 0;
    for (p, &qp) in q.iter().enumerate() {
        match rows.get(per_pair * p..per_pair * (p + 1)) {
            Some(rows2) if pair(rows2, qp, p) => done += 1,
            _ => break,
        }
    }
    done
}

/// One output's requantizer in the form [`pair_requant_w16`] takes: a
/// total right shift `s = 32 + hs` (`hs` in `1 ..= 31`) of an exact `i64`
/// sum `v` (bias included), `⌊(v · m + 2^(s − 1)) / 2^s⌋`, computed as
/// `T = (v >> 32) · m + ⌊(v mod 2³²) · m / 2³²⌋` (that is `⌊v · m /
/// 2³²⌋`, with `m ≥ 0`), then `(T + 2^(hs − 1)) >> hs`. Only for
/// requantizers where that value cannot leave `i32` for any sum of the
/// layer ([`WideRequant::fits`]): then it is the same integer as
/// [`crate::fixed::Requant::apply`]. `#[repr(C)]` (three words in this
/// order): the Cortex-M4/M7 block of [`pairs_requant_w16`] reads the
/// pairs after the first straight from the caller's slice.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(C)]
pub struct WideRequant {
    /// Added to the `i64` sum.
    pub bias: i32,
    /// The Q31 multiplier, `≥ 0`.
    pub m: i32,
    /// The shift past 32 bits, `1 ..= 31`.
    pub hs: u32,
}

impl WideRequant {
    /// A placeholder (zero multiplier).
    pub const ZERO: Self = Self {
        bias: 0,
        m: 0,
        hs: 1,
    };

    /// Whether, for every `i16 × i16` sum of `d` inputs plus the bias
    /// (`|v| ≤ V = d · 2³⁰ + |bias|`), the shifted value stays inside `i32`
    /// (so the kernels' 32-bit result is exact before the `i16`
    /// saturation), `m ≥ 0` and `hs` is in range: `|⌊v · m / 2³²⌋| + 2^(hs
    /// − 1) < 2^(31 + hs)`, checked in `u64` with the upper bound
    /// `(⌊V / 2¹⁶⌋ + 1) · m / 2¹⁶` of `V · m / 2³²` (plus one for the
    /// floor).
    #[inline]
    pub fn fits(self, d: usize) -> bool {
        if self.m < 0 || !(1..=31).contains(&self.hs) || d > 1 << 16 {
            return false;
        }
        let v = ((d as u64) << 30) + u64::from(self.bias.unsigned_abs()); // < 2^47
        let t = ((((v >> 16) + 1) * self.m as u64) >> 16) + 1 + (1 << (self.hs - 1));
        t < 1u64 << (31 + self.hs)
    }

    /// The value for the sum `v` (bias included), saturated to `i16` (to
    /// `[0, 32767]` with `relu`), by the split of the kernels. Exact when
    /// [`WideRequant::fits`] holds for the layer.
    #[inline]
    pub fn output(self, v: i64, relu: bool) -> i16 {
        let hs = self.hs.clamp(1, 31);
        let m = i64::from(self.m);
        let hi = (v >> 32).wrapping_mul(m);
        let lo = ((v as u32 as u64).wrapping_mul(self.m as u32 as u64) >> 32) as i64;
        let t = hi.wrapping_add(lo).wrapping_add(1 << (hs - 1)) >> hs;
        let lo_bound = if relu { 0 } else { i64::from(i16::MIN) };
        t.max(lo_bound).min(i64::from(i16::MAX)) as i16
    }
}

/// Two output rows of an `i16` layer of `d` inputs with their
/// requantization fused: `rows2` holds rows `o` and `o + 1` (`4 · d`
/// bytes, little endian, adjacent as in the blob), `x` is `[n, d]`, and
/// for every joint `r < n`
///
/// ```text
/// out[at + r · stride + i] = q[i].output(Σₖ w_i[k] · x[r][k] + q[i].bias, relu)
/// ```
///
/// (the exact `i64` sum). Returns `false`, having written nothing, if it
/// does not apply: `n = 0` or `d = 0`, a slice too short for the stated
/// shape, `stride < 2`, or a requantizer that does not
/// [fit](WideRequant::fits) the layer.
#[allow(clippy::too_many_arguments)]
pub fn pair_requant_w16(
    rows2: &[u8],
    d: usize,
    x: &[i16],
    n: usize,
    q: [WideRequant; 2],
    relu: bool,
    out: &mut [i16],
    at: usize,
    stride: usize,
) -> bool {
    if d == 0 || n == 0 || stride < 2 || !q[0].fits(d) || !q[1].fits(d) {
        return false;
    }
    if rows2.len() < 4 * d || x.len() < n * d {
        return false;
    }
    if !joint_outputs_fit(n, stride, at, 2, out.len()) {
        return false;
    }
    let (r0, r1) = rows2[..4 * d].split_at(2 * d);
    // The joints the target's fast path does (all or none), then the rest.
    let first = Fast::pair_requant_w16(rows2, d, x, n, q, relu, out, at, stride);
    let w = |row: &[u8], k: usize| i64::from(read_le_i16(row, k));
    for r in first..n {
        let Some(xr) = x.get(r * d..(r + 1) * d) else {
            break;
        };
        let (mut s0, mut s1) = (i64::from(q[0].bias), i64::from(q[1].bias));
        for (k, &xv) in xr.iter().enumerate() {
            s0 += w(r0, k) * i64::from(xv);
            s1 += w(r1, k) * i64::from(xv);
        }
        let o = at + r * stride;
        if let Some([a, b]) = out.get_mut(o..o + 2) {
            (*a, *b) = (q[0].output(s0, relu), q[1].output(s1, relu));
        }
    }
    true
}

/// [`pair_requant_w16`] for `q.len()` consecutive pairs of rows: pair `p`
/// is rows `o + 2p`, `o + 2p + 1` (`rows` from row `o`, `4 · d` bytes per
/// pair) with requantizers `q[p]`, its outputs at `at + 2p` (`+ r ·
/// stride` for joint `r`). Returns how many pairs, from the first, it did
/// (at most [`PAIRS_MAX`]; fewer where a pair does not apply, see
/// [`pair_requant_w16`]). On Cortex-M4/M7 up to [`PAIRS_MAX`] pairs run
/// in one assembly block, without a call per pair.
#[allow(clippy::too_many_arguments)]
pub fn pairs_requant_w16(
    rows: &[u8],
    d: usize,
    x: &[i16],
    n: usize,
    q: &[[WideRequant; 2]],
    relu: bool,
    out: &mut [i16],
    at: usize,
    stride: usize,
) -> usize {
    let q = q.get(..q.len().min(PAIRS_MAX)).unwrap_or(&[]);
    // The whole batch in the target's fast path where every pair applies;
    // the per-pair checks of `pair_requant_w16` first.
    let ok = d > 0
        && n > 0
        && stride >= 2
        && x.len() >= n * d
        && rows.len() >= 4 * d * q.len()
        && q.iter().flatten().all(|r| r.fits(d));
    if ok && joint_outputs_fit(n, stride, at, 2 * q.len(), out.len()) {
        if let Some(done) = Fast::pairs_requant_w16(rows, d, x, n, q, relu, out, at, stride) {
            return done;
        }
    }
    each_pair(rows, 4 * d, q, |rows2, qp, p| {
        pair_requant_w16(rows2, d, x, n, qp, relu, out, at + 2 * p, stride)
    })
}

/// Weight `k` of an `i16` little-endian row (0 past its end).
#[inline]
fn read_le_i16(row: &[u8], k: usize) -> i16 {
    match row.get(2 * k..2 * k + 2) {
        Some(&[a, b]) => i16::from_le_bytes([a, b]),
        _ => 0,
    }
}

/// [`dot_rows_w8`] with [`dot_w16`] (any `i16` weights).
pub fn dot_rows_w16(w: &[i16], x: &[i16], sums: &mut [i64]) {
    if Fast::dot_rows_w16(w, x, sums) {
        return;
    }
    let d = w.len();
    if d == 0 {
        sums.iter_mut().for_each(|s| *s = 0);
        return;
    }
    for (s, xr) in sums.iter_mut().zip(x.chunks_exact(d)) {
        *s = dot_w16(w, xr);
    }
}

/// The largest `|x[r][k]|` over the first `rows` rows of `x` (`[rows, d]`)
/// for each input `k < d` (`|-32768|` is 32768): the bound that
/// [`dot_rows_w16_bounded`] and [`dot2_rows_w16_bounded`] take, valid for
/// any of these rows. Only [`InputMaxima::of`] makes one, from the
/// activations themselves. It holds [`INPUT_MAXIMA`] inputs on the
/// targets with bounded kernels ([`BOUNDED`]), none elsewhere (whose
/// layers never make one), so that it costs their stacks nothing.
#[derive(Clone, Copy, Debug)]
pub(crate) struct InputMaxima {
    max: [u16; INPUT_MAXIMA],
    d: usize,
}

/// Inputs an [`InputMaxima`] holds: 1024 (the widest row of the bounded
/// kernels) where [`BOUNDED`], else 0.
pub(crate) const INPUT_MAXIMA: usize = if BOUNDED { 1024 } else { 0 };

impl InputMaxima {
    /// The maxima of `x` (`[rows, d]`; rows missing from `x` count 0), or
    /// `None` for `d = 0` or more than [`INPUT_MAXIMA`] inputs.
    #[inline]
    pub(crate) fn of(x: &[i16], d: usize, rows: usize) -> Option<Self> {
        if d == 0 || d > INPUT_MAXIMA {
            return None;
        }
        let mut max = [0u16; INPUT_MAXIMA];
        if Fast::input_maxima(x, rows, &mut max[..d]) {
            return Some(Self { max, d });
        }
        for xr in x.chunks_exact(d).take(rows) {
            // |v| as u16 (32768 for -32768); this vectorises.
            for (m, &v) in max.iter_mut().zip(xr) {
                *m = (*m).max(v.unsigned_abs());
            }
        }
        Some(Self { max, d })
    }

    /// The `d` maxima, input by input.
    #[inline]
    pub(crate) fn inputs(&self) -> &[u16] {
        self.max.get(..self.d).unwrap_or(&[])
    }
}

/// Whether [`dot_rows_w16_bounded`] has a kernel now (x86-64 while the
/// AVX2 kernels are in force; a constant `false` elsewhere, so callers
/// that test it first compile none of it).
#[inline]
pub(crate) fn w16_bounded() -> bool {
    BOUNDED && Fast::w16_bounded()
}

/// [`dot_rows_w16`] given the [`InputMaxima`] of these rows of `x` (or of
/// more rows: any bound `xmax[k] ≥ |x[r][k]|` holds; with fewer maxima than
/// inputs the fast path declines): the same exact `i64` sums. A 32-bit
/// lane of a 16-wide `VPMADDWD` accumulates the products of the inputs `k
/// ≡ 2l, 2l + 1 (mod 16)`; over a run of inputs where each lane's `Σ
/// |w[k]| · xmax[k]` is below `2³¹`, every partial sum of every lane (and
/// each `VPMADDWD` result, two terms of one lane) is exact in `i32`, so one
/// `i16 × i16` multiply-add per pair of inputs suffices (AVX2; the split
/// of [`dot_rows_w16`] takes two), the lanes added into `i64` at the end of
/// each run. Where a single pair breaks the bound, or without a kernel,
/// this is [`dot_rows_w16`].
#[inline]
pub(crate) fn dot_rows_w16_bounded(w: &[i16], x: &[i16], xmax: &InputMaxima, sums: &mut [i64]) {
    if Fast::dot_rows_w16_bounded(w, x, xmax.inputs(), sums) {
        return;
    }
    dot_rows_w16(w, x, sums);
}

/// [`dot_rows_w16_bounded`] of two weight rows at once, each `d`
/// little-endian `i16` words (`2 · d` bytes: a `bits = 16` layer's rows as
/// the blob stores them): `sums[r] = [Σₖ w[0][k] · x[r][k], Σₖ w[1][k] ·
/// x[r][k]]` for `r < min(x.len() / d, sums.len())`, exact, as
/// [`dot_rows_w16`] of each row. AVX2 reads the rows in place and shares
/// each activation load between them; elsewhere they are decoded into
/// `scratch` (`2 · d` words). Returns `false`, having written nothing,
/// where a row holds fewer than `2 · d` bytes or `scratch` fewer than `2 ·
/// d` words.
#[inline]
pub(crate) fn dot2_rows_w16le_bounded(
    w: [&[u8]; 2],
    d: usize,
    x: &[i16],
    xmax: &InputMaxima,
    sums: &mut [[i64; 2]],
    scratch: &mut [i16],
) -> bool {
    if w.iter().any(|r| r.len() < 2 * d) || scratch.len() < 2 * d {
        return false;
    }
    if Fast::dot2_rows_w16le_bounded(w, d, x, xmax.inputs(), sums) {
        return true;
    }
    let (w0, rest) = scratch.split_at_mut(d);
    let w1 = &mut rest[..d];
    decode_i16_row(&w[0][..2 * d], w0);
    decode_i16_row(&w[1][..2 * d], w1);
    let mut col = [0i64; 32];
    let m = (x.len() / d.max(1)).min(sums.len());
    let mut r = 0;
    while r < m {
        let n = (m - r).min(col.len());
        let xs = x.get(r * d..(r + n) * d).unwrap_or(&[]);
        for (i, wi) in [&*w0, &*w1].into_iter().enumerate() {
            dot_rows_w16_bounded(wi, xs, xmax, &mut col[..n]);
            for (s, &v) in sums[r..r + n].iter_mut().zip(&col) {
                s[i] = v;
            }
        }
        r += n;
    }
    true
}

/// The sums of [`dot2_rows_w16le_bounded`] for four weight rows at once,
/// `Σₖ w[i][k] · x[r][k]` for `r < min(x.len() / d, sums.len(),
/// wide.len())`, where the build has a kernel that can tell which fit
/// `i32` (AVX2, for rows whose every 32-bit lane stays exact under
/// `xmax`; everywhere else this returns `None` at once): joint `r`'s four
/// sums are in `sums[r]` as `i32` where bit `r` of the returned mask is
/// clear, else in `wide[r]` as `i64` (the kernel decides per pass of
/// joints; at most 32 joints). `None` otherwise, with `sums` and `wide`
/// unspecified: the caller then takes the `i64` sums of
/// [`dot2_rows_w16le_bounded`], the same integers.
#[inline]
pub(crate) fn dot4_rows_w16le_i32(
    w: [&[u8]; QUAD],
    d: usize,
    x: &[i16],
    xmax: &InputMaxima,
    sums: &mut [[i32; QUAD]],
    wide: &mut [[i64; QUAD]],
) -> Option<u32> {
    Fast::dot4_rows_w16le_i32(w, d, x, xmax.inputs(), sums, wide)
}

/// [`dot_rows_w16`] of one short row of `d` little-endian `i16` words
/// (`w`, `2 · d` bytes, as the blob stores a `bits = 16` row), where the
/// build has a kernel for it (AVX2 for `d` a multiple of 16 up to 64 and
/// no weight of `-32768`; everywhere else this returns `false` at once):
/// `sums[r] = Σₖ w[k] · x[r][k]` for `r < min(x.len() / d, sums.len())`,
/// exact. `false` means nothing was written.
#[inline]
pub fn dot_rows_w16le_short(w: &[u8], d: usize, x: &[i16], sums: &mut [i64]) -> bool {
    w.len() == 2 * d && Fast::dot_rows_w16le_short(w, d, x, sums)
}

/// [`dot_rows_w16`] as `i32`, where the build has a kernel for it (MVE on
/// Cortex-M55; everywhere else this returns `false` at once): `sums[r] =
/// Σₖ w[k] · x[r][k]` for `r < min(rows, sums.len())`, `true` only if
/// every one of these sums fits `i32` (otherwise `sums` holds nothing
/// useful and the caller takes [`dot_rows_w16`]).
#[inline]
pub fn dot_rows_w16_i32(w: &[i16], x: &[i16], sums: &mut [i32]) -> bool {
    Fast::dot_rows_w16_i32(w, x, sums)
}

/// `a[i] = sigmoid_q11(a[i].saturating_add(b[i]))` for `i < min(a.len(),
/// b.len())` ([`crate::activation::sigmoid_q11`]: the G-GRU's `r` and `u`
/// gates), where the build has a vector form of it (MVE on Cortex-M55;
/// everywhere else this returns `false` at once). `true` if it did it.
#[inline]
pub fn sigmoid_add_q11(a: &mut [i16], b: &[i16]) -> bool {
    Fast::sigmoid_add_q11(a, b)
}

/// The G-GRU's candidate gate, `c[i] = tanh_q11(sat16(x[i] + round(r[i]
/// · c[i] / 2¹⁵)))` (rounding half up) for `i < min(c.len(), x.len(),
/// r.len())` ([`crate::activation::tanh_q11`]), where the build has a
/// vector form of it (MVE on Cortex-M55; everywhere else this returns
/// `false` at once). `true` if it did it.
#[inline]
pub fn tanh_gate_q11(c: &mut [i16], x: &[i16], r: &[i16]) -> bool {
    Fast::tanh_gate_q11(c, x, r)
}

/// The G-GRU state update `h[i] = sat16(round((8 · u[i] · h[i] + (32768 −
/// u[i]) · c[i]) / 2¹⁸))` (rounding half up) for `i < min(h.len(),
/// u.len(), c.len())`, where the build has a vector form of it (MVE on
/// Cortex-M55; everywhere else this returns `false` at once). `true` if it
/// did it.
#[inline]
pub fn state_update_q15(h: &mut [i16], u: &[i16], c: &[i16]) -> bool {
    Fast::state_update_q15(h, u, c)
}

/// One `i32` partial sum of [`dot_w8`] (at most [`I8_CHUNK`] products).
///
/// Kept out of line: as the whole body of a function this reduction is
/// vectorised by LLVM as `pmaddwd` on x86-64; inlined into a loop over
/// rows it is vectorised differently (`vpmovsxwd` + `vpmulld`, about half
/// as fast).
#[cfg(not(any(
    all(target_arch = "arm", not(target_feature = "neon")),
    target_feature = "avx512bw"
)))]
#[inline(never)]
fn dot_chunk(w: &[i16], x: &[i16]) -> i32 {
    let mut acc = 0i32;
    for (&a, &b) in w.iter().zip(x) {
        // |a · b| < 2^23 (and ≤ 2^30 for any i16): no overflow.
        acc = acc.wrapping_add(i32::from(a) * i32::from(b));
    }
    acc
}

/// [`dot_chunk`] for x86-64 builds with AVX-512BW (`-C target-cpu=native`
/// on such a machine): the same sum written as 16 lanes of pairs of
/// adjacent products, which LLVM turns into one full-width `vpmaddwd zmm`
/// (32 products) per 64 input bytes, about twice the plain loop's rate. The
/// second use of each pair sum (`seen`, kept alive by `black_box`) stops
/// LLVM from re-associating `acc + (p0 + p1)` into `(acc + p0) + p1`,
/// which would hide the `vpmaddwd` pattern.
#[cfg(all(not(target_arch = "arm"), target_feature = "avx512bw"))]
#[inline(never)]
fn dot_chunk(w: &[i16], x: &[i16]) -> i32 {
    const LANES: usize = 16;
    let (wc, _) = w.as_chunks::<{ 2 * LANES }>();
    let (xc, _) = x.as_chunks::<{ 2 * LANES }>();
    let mut acc = [0i32; LANES];
    let mut seen = [0i32; LANES];
    for (a, b) in wc.iter().zip(xc) {
        let mut p = [0i32; LANES];
        for (i, p) in p.iter_mut().enumerate() {
            *p = (i32::from(a[2 * i]) * i32::from(b[2 * i]))
                .wrapping_add(i32::from(a[2 * i + 1]) * i32::from(b[2 * i + 1]));
        }
        for ((s, v), &p) in acc.iter_mut().zip(seen.iter_mut()).zip(&p) {
            *s = s.wrapping_add(p);
            *v |= p;
        }
    }
    core::hint::black_box(seen);
    let mut total = acc.iter().fold(0i32, |t, &v| t.wrapping_add(v));
    let done = 2 * LANES * wc.len().min(xc.len());
    let (wt, xt) = (w.get(done..).unwrap_or(&[]), x.get(done..).unwrap_or(&[]));
    for (&a, &b) in wt.iter().zip(xt) {
        total = total.wrapping_add(i32::from(a) * i32::from(b));
    }
    total
}

/// [`dot_chunk`] for 32-bit Arm without MVE (Cortex-M4/M7): the same sum
/// taken as pairs of adjacent products, the form LLVM turns into one
/// 32-bit load per operand and one `SMLAD` per pair (about 2.25
/// instructions per MAC instead of 3 for the plain loop). With vector
/// units (MVE on Cortex-M55, which Rust reports as `target_feature =
/// "neon"`) the plain loop is kept: LLVM vectorises it.
#[cfg(all(target_arch = "arm", not(target_feature = "neon")))]
#[inline(never)]
fn dot_chunk(w: &[i16], x: &[i16]) -> i32 {
    let (wp, wt) = w.as_chunks::<2>();
    let (xp, xt) = x.as_chunks::<2>();
    let mut acc = 0i32;
    for (a, b) in wp.iter().zip(xp) {
        let p = i32::from(a[0]) * i32::from(b[0]) + i32::from(a[1]) * i32::from(b[1]);
        acc = acc.wrapping_add(p);
    }
    if wp.len() <= xp.len() {
        for (&a, &b) in wt.iter().zip(x.get(2 * wp.len()..).unwrap_or(&[])) {
            acc = acc.wrapping_add(i32::from(a) * i32::from(b));
        }
    } else {
        for (&a, &b) in w.get(2 * xp.len()..).unwrap_or(&[]).iter().zip(xt) {
            acc = acc.wrapping_add(i32::from(a) * i32::from(b));
        }
    }
    acc
}

/// Outputs of one block of [`block_dot_w8`] / [`block_dot_w16`].
pub const OUT_BLOCK: usize = 16;

/// Inputs up to which a layer runs output-blocked ([`block_dot_w8`])
/// rather than row by row ([`dot_w8`]) in `crate::layers`.
pub const SMALL_INPUTS: usize = 32;

/// Whether `i16`-weight layers with few inputs also run row by row
/// ([`dot_rows_w16`]) instead of output-blocked: on Cortex-M4/M7, where
/// the row kernel is `SMLALD` (two exact products per instruction) and the
/// blocked one would keep sixteen `i64` sums, and on Cortex-M55, where it is
/// `VMLALDAVA` (eight) and LLVM's blocked form spills its `i64` lanes. The
/// same integers either way.
pub const ROWS_FOR_W16: bool = <Fast as FastPaths>::ROWS_FOR_W16;

/// Whether the target has kernels that take a bound from the activations
/// ([`w16_bounded`], and `A·H`'s `i32` rows past `Σ|a| = 2¹⁶`): x86-64;
/// a constant `false` elsewhere, so that no other target compiles the code
/// that takes the bounds.
pub(crate) const BOUNDED: bool = <Fast as FastPaths>::BOUNDED;

/// `OUT_BLOCK` dot products at once for layers with few inputs: `tile[k]`
/// holds input `k`'s widened weights of `OUT_BLOCK` outputs (the
/// transposed block, `|w| ≤ 255` as for [`dot_w8`]), `x` one input row;
/// returns `Σₖ tile[k][o] · x[k]` for each `o` over the common prefix,
/// exact (`i32` lanes per [`I8_CHUNK`] inputs, then `i64`). The output
/// channels are the vector lanes, so there is no horizontal sum and no
/// short inner loop: the form for `d_in` of a few dozen (the G-GRUs'
/// `x_*` layers, `d_in = 10` and `d_c + 9`).
pub fn block_dot_w8(tile: &[[i16; OUT_BLOCK]], x: &[i16]) -> [i64; OUT_BLOCK] {
    let mut total = [0i64; OUT_BLOCK];
    for (tc, xc) in tile.chunks(I8_CHUNK).zip(x.chunks(I8_CHUNK)) {
        let mut acc = [0i32; OUT_BLOCK];
        for (t, &xk) in tc.iter().zip(xc) {
            let xk = i32::from(xk);
            for (a, &w) in acc.iter_mut().zip(t) {
                *a = a.wrapping_add(i32::from(w) * xk);
            }
        }
        for (s, &a) in total.iter_mut().zip(&acc) {
            *s = s.wrapping_add(i64::from(a));
        }
    }
    total
}

/// [`block_dot_w8`] for any `i16` weights: products in `i32`, sums in
/// `i64`, exact.
pub fn block_dot_w16(tile: &[[i16; OUT_BLOCK]], x: &[i16]) -> [i64; OUT_BLOCK] {
    let mut acc = [0i64; OUT_BLOCK];
    for (t, &xk) in tile.iter().zip(x) {
        let xk = i32::from(xk);
        for (a, &w) in acc.iter_mut().zip(t) {
            *a = a.wrapping_add(i64::from(i32::from(w) * xk));
        }
    }
    acc
}

/// The fast requantizers of a group of [`QUAD`] output rows (the `Fast`
/// form of `layers`: for a right shift `s` of 32 to 62 bits and a biased
/// sum `v` that fits `i32`, `y = ((v · mult + half) >> 32) >> hs`,
/// `half = 2^(s−1)`, `hs = s − 32`, then saturated to `i16` and clamped at
/// `lo`, 0 for relu layers or `-32768`).
#[derive(Clone, Copy, Debug)]
pub struct QuadRequant {
    /// Per row: the bias.
    pub bias: [i32; QUAD],
    /// Per row: the multiplier.
    pub mult: [i32; QUAD],
    /// Per row: `2^(s−1)`.
    pub half: [i64; QUAD],
    /// Per row: `s − 32`.
    pub hs: [u32; QUAD],
    /// The lower clamp (`0` or `-32768`).
    pub lo: i16,
}

/// Requantizes the sums of [`dot4_packed_rows_w8_i32`] (`sums[r]`: joint
/// `r`'s four rows) into `out[start + r · stride .. + 4]`, joint by joint
/// from the first, and returns how many joints it did; the caller does
/// the rest (without the AVX2 kernels in force, all of them). A joint is
/// left to the caller, and the kernel stops, where a biased sum leaves
/// `i32` or its four outputs do not fit `out`.
pub fn requant_quads(
    sums: &[[i32; QUAD]],
    q: &QuadRequant,
    out: &mut [i16],
    start: usize,
    stride: usize,
) -> usize {
    Fast::requant_quads(sums, q, out, start, stride)
}

/// The fast requantizers of one output block ([`OUT_BLOCK`] outputs, the
/// form of [`QuadRequant`]): for a right shift `s` of 32 to 62 bits and a
/// biased sum `v` that fits `i32`, `y = ((v · mult + half) >> 32) >> hs`,
/// `half = 2^(s−1)`, `hs = s − 32`, then saturated to `i16` and clamped at
/// `lo`.
#[derive(Clone, Copy, Debug)]
pub struct BlockRequant {
    /// Per output: the bias.
    pub bias: [i32; OUT_BLOCK],
    /// Per output: the multiplier.
    pub mult: [i32; OUT_BLOCK],
    /// Per output: `2^(s−1)`.
    pub half: [i64; OUT_BLOCK],
    /// Per output: `s − 32`.
    pub hs: [u32; OUT_BLOCK],
    /// The lower clamp (`0` or `-32768`).
    pub lo: i16,
}

/// Whether [`requant_block`] has a vector form now (x86-64 while the
/// AVX2 kernels are in force; a constant `false` elsewhere, so callers
/// that test it first compile none of it).
#[inline]
pub fn block_requant() -> bool {
    Fast::block_requant()
}

/// Requantizes one output block's exact sums (an `i16` block of
/// [`SplitBlock::dot`]): `out[i] = y` of [`BlockRequant`] for `v =
/// sums[i] + bias[i]`, `i < OUT_BLOCK`, where there is a vector form
/// ([`block_requant`]). Returns `false`, having written nothing, if there
/// is none, if some `v` does not fit `i32`, or if `out` is shorter than
/// [`OUT_BLOCK`]; the caller then requantizes the block itself.
#[inline]
pub fn requant_block(sums: &[i64; OUT_BLOCK], q: &BlockRequant, out: &mut [i16]) -> bool {
    Fast::requant_block(sums, q, out)
}

/// Weight pairs of a [`linear_tail`] block of at most [`TAIL_PAIRS`] · 2
/// inputs: `pairs[p][2o + e]` is the weight of output `o` (of
/// [`OUT_BLOCK`]) for the block's input `2p + e` (0 past the inputs).
pub(crate) type TailPairs = [[i16; 2 * OUT_BLOCK]; TAIL_PAIRS];

/// Input pairs of a [`TailPairs`] block: the tails of [`linear_tail`] up
/// to 4 inputs (the G-GRUs' `Δ`, 3).
pub(crate) const TAIL_PAIRS: usize = 2;

/// Rows of a [`linear_tail`] block for [`tail_rows_requant`]: row `r <
/// rows` has inputs `x[r · d_in + k0 ..][..nk]` and the given partial sums
/// `base[r · d_out + ob ..][..OUT_BLOCK]`.
#[derive(Clone, Copy)]
// Read only by the x86-64 kernel.
#[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
pub(crate) struct TailRows<'a> {
    /// The block's weights ([`TailPairs`], `nk ≤ 2 · TAIL_PAIRS`).
    pub pairs: &'a TailPairs,
    /// The layer's input rows, `d_in` words each.
    pub x: &'a [i16],
    /// Words per row of `x`.
    pub d_in: usize,
    /// The first input of the tail.
    pub k0: usize,
    /// Inputs of the tail.
    pub nk: usize,
    /// Rows (at most 32).
    pub rows: usize,
    /// The partial sums of inputs `0 .. k0`, `d_out` per row.
    pub base: &'a [i32],
    /// Words per row of `base`.
    pub d_out: usize,
    /// The block's first output.
    pub ob: usize,
}

/// A full [`linear_tail`] block of at most four inputs, requantized,
/// where the build has a vector form of it (AVX2; everywhere else this
/// returns 0 at once): for each row `r` of `t` whose sums it can prove to
/// fit `i32`, `out[r · stride + col + o]` is [`requant_block`]'s output
/// `o` for the sums `base + Σₖ x · w` (exact). Returns the rows done as a
/// bit mask (bit `r`); the caller does the others as before (the same
/// integers).
#[inline]
pub(crate) fn tail_rows_requant(
    t: &TailRows<'_>,
    q: &BlockRequant,
    out: &mut [i16],
    stride: usize,
    col: usize,
) -> u32 {
    Fast::tail_rows_requant(t, q, out, stride, col)
}

/// `s` past its first `done` elements (empty if shorter).
#[inline]
fn after_mut(s: &mut [i16], done: usize) -> &mut [i16] {
    s.get_mut(done..).unwrap_or(&mut [])
}

/// `s` past its first `done` elements (empty if shorter).
#[inline]
fn after(s: &[i16], done: usize) -> &[i16] {
    s.get(done..).unwrap_or(&[])
}

/// The G-GRU's gates `r` and `u`: `a[i] = σ(a[i] + b[i])` (the sum
/// saturated to `i16`, Q4.11; [`sigmoid_q11`]) over the common prefix.
pub fn gate_sigmoid(a: &mut [i16], b: &[i16]) {
    if MVE && sigmoid_add_q11(a, b) {
        return;
    }
    let done = Fast::gate_sigmoid_prefix(a, b);
    let (a, b) = (after_mut(a, done), after(b, done));
    for (a, &b) in a.iter_mut().zip(b) {
        *a = sigmoid_q11(a.saturating_add(b));
    }
}

/// The G-GRU's candidate: `c[i] = tanh(x[i] + round(r[i] · c[i] / 2¹⁵))`
/// (`r` Q0.15 in `[0, 32767]`, the sum saturated to `i16`, Q4.11;
/// [`tanh_q11`]) over the common prefix.
pub fn gate_tanh(c: &mut [i16], x: &[i16], r: &[i16]) {
    if MVE && tanh_gate_q11(c, x, r) {
        return;
    }
    let done = Fast::gate_tanh_prefix(c, x, r);
    let (c, x, r) = (after_mut(c, done), after(x, done), after(r, done));
    for ((c, &xc), &rr) in c.iter_mut().zip(x).zip(r) {
        // |r · c| ≤ 2³⁰: the round-half-up product and the sum are exact
        // in i32 (the i64 form's integers, on 32-bit cores without a long
        // multiply).
        let rhc = (i32::from(rr) * i32::from(*c) + (1 << 14)) >> 15;
        *c = tanh_q11(saturate_i16(i32::from(xc) + rhc));
    }
}

/// The G-GRU's state update `h ← u ⊙ h + (1 − u) ⊙ c`: `h[i] =
/// sat16(round((8 · u[i] · h[i] + (32768 − u[i]) · c[i]) / 2¹⁸))` (`u`
/// Q0.15 in `[0, 32767]`, `h` Q3.12, `c` Q0.15) over the common prefix.
pub fn gru_update(h: &mut [i16], u: &[i16], c: &[i16]) {
    if MVE && state_update_q15(h, u, c) {
        return;
    }
    let done = Fast::gru_update_prefix(h, u, c);
    gru_update_scalar(after_mut(h, done), after(u, done), after(c, done));
}

/// [`gru_update`] of a `[rows, n]` tile of gates against `n` channels from
/// `o0` of a `[rows, d]` state: `h[r · d + o0 ..][..n]` with `u[r · n
/// ..][..n]` and `c[r · n ..][..n]` for each row `r < rows` present in all
/// three (the G-GRU's update of one channel chunk of every joint), in one
/// call of the target's kernel where it has one (AVX2).
pub fn gru_update_rows(
    h: &mut [i16],
    d: usize,
    o0: usize,
    n: usize,
    u: &[i16],
    c: &[i16],
    rows: usize,
) {
    if n == 0 || Fast::gru_update_rows(h, d, o0, n, u, c, rows) {
        return;
    }
    for (r, (u_row, c_row)) in u
        .chunks_exact(n)
        .zip(c.chunks_exact(n))
        .take(rows)
        .enumerate()
    {
        let Some(h_row) = h.get_mut(r * d + o0..r * d + o0 + n) else {
            break;
        };
        gru_update(h_row, u_row, c_row);
    }
}

/// [`gru_update`] element by element, in its own arithmetic (what the
/// vector forms leave of a row).
pub(crate) fn gru_update_scalar(h: &mut [i16], u: &[i16], c: &[i16]) {
    for ((h, &u), &c) in h.iter_mut().zip(u).zip(c) {
        *h = if u >= 0 {
            // In i32 for u in [0, 32767] (a sigmoid): with A = u · h and
            // X = (2¹⁵ − u) · c + 2¹⁷ (each below 2³⁰ in magnitude),
            // ⌊(8A + X) / 2¹⁸⌋ = ⌊(A + ⌊X / 8⌋) / 2¹⁵⌋ (floor division
            // composes, 8A is a multiple of 8).
            let u = i32::from(u);
            let a = u * i32::from(*h);
            let x = (32768 - u) * i32::from(c) + (1 << 17);
            saturate_i16((a + (x >> 3)) >> 15)
        } else {
            let u = i64::from(u);
            let v = 8 * u * i64::from(*h) + (32768 - u) * i64::from(c);
            saturate_i16_i64(round_shift_i64(v, 18))
        };
    }
}

/// Input pairs of a [`SplitBlock`].
pub(crate) const SPLIT_PAIRS: usize = SMALL_INPUTS / 2;

/// The split weights of a [`SplitBlock`]: `[pair][hi, lo][2 · OUT_BLOCK]`.
pub(crate) type SplitParts = [[[i16; 2 * OUT_BLOCK]; 2]; SPLIT_PAIRS];

/// Whether the output-blocked `i16` layers run through [`SplitBlock`]
/// (x86-64 while the AVX2 kernels are in force); elsewhere
/// [`block_dot_w16`]. The same integers either way.
#[inline]
pub fn split_w16() -> bool {
    Fast::split_w16()
}

/// An output block of `i16` weights ([`OUT_BLOCK`] outputs, at most
/// [`SMALL_INPUTS`] inputs) split for exact pairwise 16-bit products:
/// each weight `w = 256 · hi + lo` with `hi = w >> 8` (`-128 ..= 127`)
/// and `lo = w & 255` (`0 ..= 255`), stored per pair of inputs
/// `(2p, 2p + 1)` and output `o` as the words `2o, 2o + 1` of the `hi` and
/// `lo` rows. A pair of either part times a pair of `i16` activations is
/// below `2²⁴` in magnitude (`VPMADDWD` forms it exactly), so the two
/// parts' sums over 16 pairs stay below `2²⁸` in `i32`, and `256 · Σhi +
/// Σlo` is the exact `i64` sum.
pub struct SplitBlock {
    /// `[pair][hi, lo][2 · OUT_BLOCK]`.
    parts: SplitParts,
    /// Inputs (`≤ SMALL_INPUTS`).
    inputs: usize,
}

impl Default for SplitBlock {
    fn default() -> Self {
        Self {
            parts: [[[0; 2 * OUT_BLOCK]; 2]; SPLIT_PAIRS],
            inputs: 0,
        }
    }
}

impl SplitBlock {
    /// Loads a transposed block (`tile[k][o]` the weight of output `o`,
    /// input `k`; at most [`SMALL_INPUTS`] inputs are taken).
    pub fn load(&mut self, tile: &[[i16; OUT_BLOCK]]) {
        let n = tile.len().min(SMALL_INPUTS);
        self.inputs = n;
        for (k, t) in tile.iter().enumerate().take(n) {
            let (p, e) = (k / 2, k % 2);
            if let Some([hi, lo]) = self.parts.get_mut(p) {
                for (o, &w) in t.iter().enumerate() {
                    hi[2 * o + e] = w >> 8;
                    lo[2 * o + e] = w & 0xFF;
                }
            }
        }
        // An odd width: the last pair's second input has weight 0.
        if n % 2 == 1 {
            if let Some([hi, lo]) = self.parts.get_mut(n / 2) {
                for o in 0..OUT_BLOCK {
                    (hi[2 * o + 1], lo[2 * o + 1]) = (0, 0);
                }
            }
        }
    }

    /// [`SplitBlock::dot`] plus `base` (output by output, in `i64`): the
    /// sums of a [`linear_tail`] block after its given partial sums.
    pub fn dot_from(&self, x: &[i16], base: &[i32; OUT_BLOCK]) -> [i64; OUT_BLOCK] {
        let x = x.get(..self.inputs).unwrap_or(x);
        if let Some(s) = Fast::split_block_dot_from(&self.parts, x, base) {
            return s;
        }
        let mut s = self.dot(x);
        for (v, &b) in s.iter_mut().zip(base) {
            *v = v.wrapping_add(i64::from(b));
        }
        s
    }

    /// The block's exact sums with the input row `x` (its first `inputs`
    /// values; missing ones count as 0): the same integers as
    /// [`block_dot_w16`] of the loaded tile.
    pub fn dot(&self, x: &[i16]) -> [i64; OUT_BLOCK] {
        let x = x.get(..self.inputs).unwrap_or(x);
        if let Some(s) = Fast::split_block_dot(&self.parts, x) {
            return s;
        }
        let mut hi = [0i32; OUT_BLOCK];
        let mut lo = [0i32; OUT_BLOCK];
        for (p, part) in self.parts.iter().enumerate().take(x.len().div_ceil(2)) {
            let x0 = i32::from(x.get(2 * p).copied().unwrap_or(0));
            let x1 = i32::from(x.get(2 * p + 1).copied().unwrap_or(0));
            for o in 0..OUT_BLOCK {
                let pair = |w: &[i16; 2 * OUT_BLOCK]| {
                    i32::from(w[2 * o]) * x0 + i32::from(w[2 * o + 1]) * x1
                };
                hi[o] = hi[o].wrapping_add(pair(&part[0]));
                lo[o] = lo[o].wrapping_add(pair(&part[1]));
            }
        }
        let mut out = [0i64; OUT_BLOCK];
        for (o, v) in out.iter_mut().enumerate() {
            *v = (i64::from(hi[o]) << 8) + i64::from(lo[o]);
        }
        out
    }
}

/// `Σₖ w[k] · x[k]` over the common prefix, exact, for any `i16` weights:
/// each product fits `i32` (`|w · x| ≤ 2³⁰`), the sum is `i64` (exact for
/// lengths below `2³³`).
#[inline]
pub fn dot_w16(w: &[i16], x: &[i16]) -> i64 {
    let mut acc = 0i64;
    for (&a, &b) in w.iter().zip(x) {
        acc = acc.wrapping_add(i64::from(i32::from(a) * i32::from(b)));
    }
    acc
}

/// `Σⱼ |a[i][j]|` from which [`matmul_adjacency`] sums row `i` in `i64`
/// (two exact `i32` sums on Cortex-M4/M7) rather than `i32`.
pub(crate) const ADJACENCY_WIDE_L1: u32 = 1 << 16;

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
/// `d = 0` does nothing.
///
/// Each output row accumulates a block of channels (16, or 8 on
/// Cortex-M4/M7 for d = 64, 128, 256 and 4 for other multiples of 4) at a time over all entries of its row of `a` (the G-GRUs'
/// learned `A` is dense, so testing for zeros would cost more than it
/// saves); a row whose `Σⱼ |a[i][j]|` is
/// below `2¹⁶` (then `|Σⱼ a · h| < 2³¹`) is summed in `i32` (on x86-64
/// with AVX2 also a row with `Σⱼ |a[i][j]| · maxⱼ,c |h[j][c]| < 2³¹`, which
/// bounds every partial sum the same way), any other in
/// `i64` (on Cortex-M4/M7 as two exact `i32` sums of the coefficients'
/// high and low bytes): the same exact integer either way.
pub fn matmul_adjacency(a: &[i16], joints: usize, h: &[i16], frac_bits: u32, out: &mut [i16]) {
    let Some(d) = h.len().checked_div(joints) else {
        return;
    };
    if d == 0 {
        return;
    }
    let Some(h) = h.get(..joints * d) else {
        return;
    };
    // Where the target's i32 rows take a bound from `h` too (AVX2): the
    // largest |h|, once (i16 max and min, then the larger magnitude).
    let bounded = BOUNDED && Fast::adjacency_bounded();
    let hmax = bounded.then(|| {
        let (hi, lo) = h
            .iter()
            .fold((0i16, 0i16), |(m, n), &v| (m.max(v), n.min(v)));
        u64::from(hi.unsigned_abs().max(lo.unsigned_abs()))
    });
    let l1_of = |a_row: &[i16]| -> u32 { a_row.iter().map(|&v| u32::from(v.unsigned_abs())).sum() };
    // Every partial sum of a row is at most l1 · max|h| in magnitude.
    let narrow_of = |l1: u32| {
        l1 < ADJACENCY_WIDE_L1 || hmax.is_some_and(|m| u64::from(l1) * m <= i32::MAX as u64)
    };
    // The i32 rows all at once where the target has a kernel for it
    // (AVX2, the targets that take the bound: at most 32 joints); the
    // others (and all, without one) below.
    let mut done = 0u32;
    if bounded && joints <= 32 && a.len() >= joints * joints && out.len() >= joints * d {
        let mut rows = 0u32;
        for (i, a_row) in a.chunks_exact(joints).take(joints).enumerate() {
            if narrow_of(l1_of(a_row)) {
                rows |= 1 << i;
            }
        }
        done = Fast::adjacency_rows_i32(&a[..joints * joints], joints, h, d, frac_bits, rows, out);
    }
    for (i, (a_row, out_row)) in a
        .chunks_exact(joints)
        .zip(out.chunks_exact_mut(d))
        .take(joints)
        .enumerate()
    {
        if i < 32 && done & (1 << i) != 0 {
            continue;
        }
        let l1 = l1_of(a_row);
        if narrow_of(l1) {
            adjacency_row::<i32>(a_row, l1, h, d, frac_bits, out_row);
        } else {
            adjacency_row::<i64>(a_row, l1, h, d, frac_bits, out_row);
        }
    }
}

/// An accumulator type of [`matmul_adjacency`].
trait Acc: Copy + Default {
    /// `i32` sums (the width of the targets' narrow adjacency paths).
    const NARROW: bool;
    fn mac(self, a: i32, h: i16) -> Self;
    fn wide(self) -> i64;
    /// `sat16(round(self / 2^frac_bits))`, the crate's rounding.
    fn output(self, frac_bits: u32) -> i16 {
        saturate_i16_i64(round_shift_i64(self.wide(), frac_bits))
    }
}

impl Acc for i32 {
    const NARROW: bool = true;
    #[inline]
    fn mac(self, a: i32, h: i16) -> Self {
        self.wrapping_add(a * i32::from(h))
    }
    #[inline]
    fn wide(self) -> i64 {
        i64::from(self)
    }
    /// In `i32` for shifts of 1 to 31: `⌊v / 2^f⌋ + bit f − 1 of v` is
    /// `⌊(v + 2^(f−1)) / 2^f⌋` (round half up) without the addition that
    /// could overflow; the same integer as the `i64` form.
    #[inline]
    fn output(self, frac_bits: u32) -> i16 {
        if (1..32).contains(&frac_bits) {
            let r = (self >> frac_bits) + ((self >> (frac_bits - 1)) & 1);
            r.clamp(i32::from(i16::MIN), i32::from(i16::MAX)) as i16
        } else {
            saturate_i16_i64(round_shift_i64(i64::from(self), frac_bits))
        }
    }
}

impl Acc for i64 {
    const NARROW: bool = false;
    #[inline]
    fn mac(self, a: i32, h: i16) -> Self {
        self.wrapping_add(i64::from(a * i32::from(h)))
    }
    #[inline]
    fn wide(self) -> i64 {
        self
    }
}

/// `sat16(round(v / 2^frac_bits))` of an `i32` adjacency sum, the
/// crate's rounding (the output step of the `i32` rows, for the targets'
/// block paths).
#[inline]
#[allow(dead_code)] // on targets without such a block path
pub(crate) fn round_i32(v: i32, frac_bits: u32) -> i16 {
    <i32 as Acc>::output(v, frac_bits)
}

/// One output row of [`matmul_adjacency`]; `h` is `[joints, d]`, `l1` is
/// `Σⱼ |a_row[j]|`.
#[inline]
fn adjacency_row<T: Acc>(
    a_row: &[i16],
    l1: u32,
    h: &[i16],
    d: usize,
    frac_bits: u32,
    out_row: &mut [i16],
) {
    // The whole row in the target's fast path where it has one.
    if T::NARROW {
        if Fast::adjacency_row_i32(a_row, l1, h, d, frac_bits, out_row) {
            return;
        }
    } else if Fast::adjacency_row_i64(a_row, h, d, frac_bits, out_row) {
        return;
    }
    let (blocks, tail) = out_row.as_chunks_mut::<CHANNEL_BLOCK>();
    for (b, out_block) in blocks.iter_mut().enumerate() {
        let c0 = b * CHANNEL_BLOCK;
        if Fast::adjacency_block(T::NARROW, a_row, h, d, c0, frac_bits, out_block) {
            continue;
        }
        let mut acc = [T::default(); CHANNEL_BLOCK];
        for (&aij, h_row) in a_row.iter().zip(h.chunks_exact(d)) {
            let aij = i32::from(aij);
            let Some(hb) = h_row
                .get(c0..c0 + CHANNEL_BLOCK)
                .and_then(|s| <&[i16; CHANNEL_BLOCK]>::try_from(s).ok())
            else {
                continue;
            };
            for (s, &hv) in acc.iter_mut().zip(hb) {
                *s = s.mac(aij, hv);
            }
        }
        for (y, &s) in out_block.iter_mut().zip(&acc) {
            *y = s.output(frac_bits);
        }
    }
    let c0 = blocks.len() * CHANNEL_BLOCK;
    for (c, y) in tail.iter_mut().enumerate() {
        let mut s = T::default();
        for (&aij, h_row) in a_row.iter().zip(h.chunks_exact(d)) {
            if let Some(&hv) = h_row.get(c0 + c) {
                s = s.mac(i32::from(aij), hv);
            }
        }
        *y = saturate_i16_i64(round_shift_i64(s.wide(), frac_bits));
    }
}
