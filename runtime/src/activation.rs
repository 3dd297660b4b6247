//! Integer sigmoid and tanh from one 450-byte table.
//!
//! # Contract
//!
//! | function | input | output | max error (all 65536 inputs) |
//! |---|---|---|---|
//! | [`tanh_q11`] | Q4.11 (`x / 2048`, `[-16, 16)`) | Q0.15, `[-32767, 32767]`, odd | ≤ 1.5 LSB |
//! | [`sigmoid_q11`] | Q4.11 | Q0.15, `[0, 32767]` | ≤ 1.5 LSB |
//! | [`tanh_q12`] | Q3.12 (`x / 4096`, `[-8, 8)`) | Q0.15, `[-32767, 32767]`, odd | ≤ 1.5 LSB |
//!
//! The error is `|out − 32768 · f(x_real)|` against the exact `f64` function
//! of the quantized input, *not* clamped: where `f` approaches `±1` the
//! exact value approaches `±32768`, which Q0.15 cannot hold, so the
//! saturated region alone costs up to 1 LSB. The exhaustive tests measure
//! (and print, `cargo test -p interaug-runtime -- --nocapture activation`):
//!
//! | function | max | RMS | RMS where `32768·|f| < 32767` |
//! |---|---|---|---|
//! | [`tanh_q11`] | 1.031 | 0.804 | 0.339 |
//! | [`sigmoid_q11`] | 0.996 | 0.440 | 0.281 |
//! | [`tanh_q12`] | 1.032 | 0.542 | 0.339 |
//!
//! All three are non-decreasing over the whole input range (tested
//! exhaustively) and use integer arithmetic only; they are `const fn`, never
//! panic and need no `libm`.
//!
//! # Construction
//!
//! [`TANH_TABLE`] holds `tanh(y)` for `y ≥ 0` in Q0.16 (`u16`) at 225 knots
//! on non-uniform, power-of-two-step segments of `y` in Q3.12 units
//! (`y · 4096`):
//!
//! | `y` | step | knots (index) | frac bits |
//! |---|---|---|---|
//! | `[0, 2)` | `1/64` | 0 … 127 | 6 |
//! | `[2, 4)` | `1/32` | 128 … 191 | 7 |
//! | `[4, 8)` | `1/8` | 192 … 223 | 9 |
//! | `8` | — | 224 (end point) | — |
//!
//! `y ≥ 8` uses entry 224. Between knots the value is interpolated linearly
//! with the fraction scaled to 9 bits, giving `tanh(y) · 2²⁵` exactly in
//! `i32` (`T[i] · 512 + (T[i+1] − T[i]) · frac`). Then
//!
//! - `tanh`: `round(v / 2¹⁰)` (half up) on `|x|`, clamped to 32767, sign
//!   applied afterwards (exactly odd);
//! - `sigmoid(x) = (1 + tanh(x / 2)) / 2`: a Q4.11 `x` read as Q3.12 *is*
//!   `x / 2`, so the table is indexed with `|x|` itself and
//!   `σ = round((2²⁵ ± v) / 2¹¹)`, clamped to 32767 — no extra table;
//! - `tanh_q11` doubles `|x|` (in `u32`, no overflow) to reach Q3.12.
//!
//! The entries are fitted, not sampled: starting from `tanh` at each knot
//! raised by a quarter of the chord errors of its two segments (the
//! equi-oscillating shift of a concave function), each entry is moved by
//! `±1` while that lowers the largest interpolation error over its two
//! segments, evaluated at every Q3.12 input with the runtime's own
//! arithmetic. The largest remaining table error is 1.232 LSB of Q0.16, so
//! the pre-rounding error is at most 0.62 LSB of Q0.15 for `tanh` and 0.31
//! for `sigmoid`, plus 0.5 for the final rounding. The table is committed as
//! a constant; the test `table_regenerates` recomputes it in `f64` and
//! requires equality (the `#[ignore]`d test `print_table` prints it).

use crate::fixed::Q15_MAX;

/// Number of entries of [`TANH_TABLE`].
pub const TANH_TABLE_LEN: usize = 225;

/// Size of [`TANH_TABLE`] in bytes (450).
pub const TANH_TABLE_BYTES: usize = core::mem::size_of::<[u16; TANH_TABLE_LEN]>();

/// `tanh(y)` in Q0.16 at the knots `y` of the segment table in the module
/// docs (`y ∈ [0, 8]`), fitted for the least maximum linear-interpolation
/// error. Non-decreasing, `TANH_TABLE[0] = 0`.
pub const TANH_TABLE: [u16; TANH_TABLE_LEN] = [
    0, 1024, 2047, 3070, 4091, 5110, 6126, 7140, 8150, 9156, 10158, 11155, 12146, 13132, 14112,
    15085, 16051, 17010, 17961, 18904, 19839, 20765, 21681, 22588, 23486, 24373, 25251, 26117,
    26973, 27818, 28652, 29475, 30286, 31085, 31873, 32649, 33413, 34165, 34904, 35632, 36347,
    37050, 37740, 38419, 39085, 39738, 40380, 41009, 41626, 42230, 42824, 43404, 43973, 44530,
    45076, 45609, 46132, 46643, 47142, 47631, 48109, 48575, 49032, 49477, 49912, 50337, 50752,
    51157, 51552, 51938, 52314, 52681, 53039, 53388, 53728, 54059, 54382, 54697, 55004, 55302,
    55594, 55877, 56153, 56421, 56683, 56937, 57185, 57426, 57661, 57889, 58111, 58327, 58537,
    58741, 58939, 59132, 59320, 59502, 59680, 59852, 60020, 60182, 60341, 60494, 60644, 60789,
    60930, 61066, 61200, 61329, 61454, 61576, 61694, 61809, 61920, 62029, 62134, 62236, 62335,
    62431, 62524, 62615, 62703, 62788, 62871, 62951, 63030, 63105, 63179, 63319, 63452, 63576,
    63693, 63803, 63907, 64004, 64096, 64183, 64264, 64340, 64412, 64479, 64543, 64603, 64659,
    64712, 64761, 64808, 64852, 64893, 64932, 64968, 65003, 65035, 65065, 65093, 65120, 65145,
    65169, 65191, 65212, 65231, 65250, 65267, 65283, 65299, 65313, 65327, 65339, 65351, 65362,
    65373, 65383, 65392, 65401, 65409, 65417, 65424, 65431, 65437, 65443, 65449, 65454, 65459,
    65464, 65468, 65472, 65476, 65480, 65483, 65486, 65489, 65492, 65502, 65509, 65515, 65520,
    65523, 65526, 65528, 65530, 65531, 65532, 65533, 65534, 65534, 65535, 65535, 65535, 65535,
    65535, 65535, 65535, 65535, 65535, 65535, 65535, 65535, 65535, 65535, 65535, 65535, 65535,
    65535, 65535,
];

const _: () = {
    assert!(TANH_TABLE_BYTES <= 512);
    assert!(TANH_TABLE[0] == 0);
    let mut i = 1;
    while i < TANH_TABLE_LEN {
        assert!(TANH_TABLE[i - 1] <= TANH_TABLE[i]);
        i += 1;
    }
};

/// `y · 4096` at which the table saturates (`y = 8`).
pub(crate) const Y_SAT: u32 = 8 << 12;

/// Entry `i` of `table` widened, or the last entry past the end (the index
/// arithmetic never goes past the end; this keeps the lookup total).
#[inline]
const fn entry(table: &[u16; TANH_TABLE_LEN], i: usize) -> i32 {
    if i < TANH_TABLE_LEN {
        table[i] as i32
    } else {
        table[TANH_TABLE_LEN - 1] as i32
    }
}

/// `tanh(y / 4096) · 2²⁵` (approximately) for `y ≥ 0` in Q3.12 units, by
/// linear interpolation in `table`. At most `65535 · 512 < 2²⁵`.
#[inline]
pub(crate) const fn interp_q25(table: &[u16; TANH_TABLE_LEN], y: u32) -> i32 {
    if y >= Y_SAT {
        return entry(table, TANH_TABLE_LEN - 1) << 9;
    }
    // (knot index, fraction in 1/512 of the segment)
    let (i, frac) = if y < 2 << 12 {
        ((y >> 6) as usize, (y & 63) << 3)
    } else if y < 4 << 12 {
        let z = y - (2 << 12);
        (128 + (z >> 7) as usize, (z & 127) << 2)
    } else {
        let z = y - (4 << 12);
        (192 + (z >> 9) as usize, z & 511)
    };
    let lo = entry(table, i);
    let hi = entry(table, i + 1);
    // |hi - lo| < 2^16, frac < 2^9: the product fits easily.
    (lo << 9) + (hi - lo) * frac as i32
}

/// Steps of the uniform table [`uniform_q25`]: `y = 64 · k` for `k ≤ 512`.
pub(crate) const UNIFORM_STEPS: usize = (Y_SAT as usize >> 6) + 1;

/// [`interp_q25`] on a uniform grid of 64 Q3.12 units, derived from
/// [`TANH_TABLE`] at compile time: `(base, slope)` with `base[k] =
/// interp_q25(64 · k)` and `slope[k] = interp_q25(64 · k + 1) − base[k]`
/// (`0` for `k = 512`, `y = Y_SAT`). Every segment boundary of the table is
/// a multiple of 64 and the interpolation is linear inside a segment, so
/// `interp_q25(y) = base[y >> 6] + slope[y >> 6] · (y & 63)` for every
/// `y ≤ Y_SAT` (the test `uniform_table_matches` checks all of them). The
/// Cortex-M4/M7 gate kernels read it (3078 bytes); other builds use it only
/// in tests.
#[cfg_attr(not(interaug_kernels = "cortex_m"), allow(dead_code))]
pub(crate) const fn uniform_q25() -> ([u32; UNIFORM_STEPS], [u16; UNIFORM_STEPS]) {
    let mut base = [0u32; UNIFORM_STEPS];
    let mut slope = [0u16; UNIFORM_STEPS];
    let mut k = 0;
    while k < UNIFORM_STEPS {
        let y = (k as u32) << 6;
        let v = interp_q25(&TANH_TABLE, y);
        base[k] = v as u32;
        if y < Y_SAT {
            let s = interp_q25(&TANH_TABLE, y + 1) - v;
            assert!(s >= 0 && s <= u16::MAX as i32);
            slope[k] = s as u16;
        }
        k += 1;
    }
    (base, slope)
}

/// `round(tanh(y / 4096) · 32768)` clamped to 32767, `y ≥ 0`, then signed.
#[inline]
const fn tanh_from_magnitude(y: u32, negative: bool) -> i16 {
    let v = interp_q25(&TANH_TABLE, y);
    let mut out = (v + (1 << 9)) >> 10;
    if out > Q15_MAX as i32 {
        out = Q15_MAX as i32;
    }
    if negative {
        -out as i16
    } else {
        out as i16
    }
}

/// `tanh` of a Q4.11 input (`x / 2048`) in Q0.15, saturating at `±32767`.
///
/// Error at most 1.5 LSB against `32768 · tanh(x / 2048)` (measured 1.03),
/// non-decreasing, exactly odd (`tanh_q11(-x) = -tanh_q11(x)`).
#[inline]
pub const fn tanh_q11(x: i16) -> i16 {
    // |x| · 2 ≤ 65536: Q4.11 → Q3.12 without overflow; ≥ 8 saturates.
    tanh_from_magnitude(x.unsigned_abs() as u32 * 2, x < 0)
}

/// `tanh` of a Q3.12 input (`x / 4096`) in Q0.15, saturating at `±32767`.
///
/// Error at most 1.5 LSB against `32768 · tanh(x / 4096)` (measured 1.03),
/// non-decreasing, exactly odd.
#[inline]
pub const fn tanh_q12(x: i16) -> i16 {
    tanh_from_magnitude(x.unsigned_abs() as u32, x < 0)
}

/// The logistic sigmoid `1 / (1 + e^(−x))` of a Q4.11 input (`x / 2048`) in
/// Q0.15, in `[0, 32767]`.
///
/// Computed as `(1 + tanh(x / 2)) / 2` from the same table: error at most
/// 1.5 LSB against `32768 · σ(x / 2048)` (measured 0.996, at the saturated
/// top end), non-decreasing, `sigmoid_q11(0) = 16384`.
#[inline]
pub const fn sigmoid_q11(x: i16) -> i16 {
    // A Q4.11 value read as Q3.12 is x / 2.
    let v = interp_q25(&TANH_TABLE, x.unsigned_abs() as u32);
    // σ · 2^25 · 2 = 2^25 ± v, in [2^24·0, 2^26): fits i32.
    let twice = if x < 0 { (1 << 25) - v } else { (1 << 25) + v };
    let mut out = (twice + (1 << 10)) >> 11;
    if out > Q15_MAX as i32 {
        out = Q15_MAX as i32;
    }
    out as i16
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;
    use std::println;

    /// Knot `i` in Q3.12 units.
    fn knot(i: usize) -> u32 {
        let i = i as u32;
        if i < 128 {
            i << 6
        } else if i < 192 {
            (2 << 12) + ((i - 128) << 7)
        } else {
            (4 << 12) + ((i - 192) << 9)
        }
    }

    /// `tanh(y / 4096)` in Q0.16 units, exact in f64.
    fn target(y: u32) -> f64 {
        65536.0 * (f64::from(y) / 4096.0).tanh()
    }

    /// Largest |interpolation − target| (Q0.16 LSB) over segment `k`
    /// (`[knot k, knot k+1)`, the last one also covering the saturation
    /// point `y = 8`), with the runtime's arithmetic.
    fn segment_error(table: &[u16; TANH_TABLE_LEN], k: usize) -> f64 {
        let end = if k + 2 == TANH_TABLE_LEN {
            Y_SAT + 1
        } else {
            knot(k + 1)
        };
        (knot(k)..end)
            .map(|y| (f64::from(interp_q25(table, y)) / 512.0 - target(y)).abs())
            .fold(0.0, f64::max)
    }

    fn local_error(table: &[u16; TANH_TABLE_LEN], i: usize) -> f64 {
        let mut e = 0.0f64;
        if i > 0 {
            e = e.max(segment_error(table, i - 1));
        }
        if i + 1 < TANH_TABLE_LEN {
            e = e.max(segment_error(table, i));
        }
        e
    }

    /// The fit described in the module docs.
    fn generate() -> [u16; TANH_TABLE_LEN] {
        let n = TANH_TABLE_LEN;
        // Chord error of each segment (tanh is concave on y ≥ 0).
        let chord: std::vec::Vec<f64> = (0..n - 1)
            .map(|k| {
                let (a, b) = (knot(k), knot(k + 1));
                let (fa, fb) = (target(a), target(b));
                (a..=b)
                    .map(|y| target(y) - (fa + (fb - fa) * f64::from(y - a) / f64::from(b - a)))
                    .fold(0.0, f64::max)
            })
            .collect();
        let mut table = [0u16; TANH_TABLE_LEN];
        for (i, t) in table.iter_mut().enumerate().skip(1) {
            let shift = if i + 1 == n {
                chord[i - 1] / 2.0
            } else {
                (chord[i - 1] + chord[i]) / 4.0
            };
            *t = (target(knot(i)) + shift).round().min(65535.0) as u16;
        }
        for _pass in 0..50 {
            let mut changed = false;
            for i in 1..n {
                let mut best = local_error(&table, i);
                let old = table[i];
                let upper = if i + 1 < n { table[i + 1] } else { u16::MAX };
                for cand in [old.wrapping_sub(1), old.wrapping_add(1)] {
                    if cand < table[i - 1] || cand > upper || cand.abs_diff(old) != 1 {
                        continue;
                    }
                    let keep = table[i];
                    table[i] = cand;
                    let e = local_error(&table, i);
                    if e < best - 1e-9 {
                        best = e;
                        changed = true;
                    } else {
                        table[i] = keep;
                    }
                }
            }
            if !changed {
                break;
            }
        }
        table
    }

    #[test]
    fn uniform_table_matches() {
        let (base, slope) = uniform_q25();
        for y in 0..=Y_SAT {
            let k = (y >> 6) as usize;
            let v = base[k] as i32 + i32::from(slope[k]) * (y & 63) as i32;
            assert_eq!(v, interp_q25(&TANH_TABLE, y), "{y}");
        }
        // The kernels clamp y to Y_SAT - 1 where it may be larger: the
        // table is flat there.
        for y in Y_SAT - 1..=2 * Y_SAT {
            assert_eq!(
                interp_q25(&TANH_TABLE, y),
                interp_q25(&TANH_TABLE, Y_SAT - 1),
                "{y}"
            );
        }
        assert_eq!(slope[UNIFORM_STEPS - 1], 0);
    }

    #[test]
    fn table_regenerates() {
        let table = generate();
        assert_eq!(table, TANH_TABLE, "regenerate with `print_table`");
        let worst = (0..TANH_TABLE_LEN - 1)
            .map(|k| segment_error(&table, k))
            .fold(0.0, f64::max);
        println!(
            "tanh table: {TANH_TABLE_BYTES} bytes, max interpolation error {worst:.3} LSB of Q0.16"
        );
        assert!(worst <= 1.3, "{worst}");
    }

    #[test]
    #[ignore = "prints the table for pasting into activation.rs"]
    fn print_table() {
        let table = generate();
        println!("pub const TANH_TABLE: [u16; TANH_TABLE_LEN] = [");
        for row in table.chunks(10) {
            let line: std::vec::Vec<std::string::String> =
                row.iter().map(|v| std::format!("{v}")).collect();
            println!("    {},", line.join(", "));
        }
        println!("];");
    }

    struct Stats {
        max: f64,
        sum_sq: f64,
        n: u32,
        sum_sq_inner: f64,
        n_inner: u32,
    }

    /// Errors of `f` against `32768 · exact(x)` over all 65536 inputs;
    /// checks monotonicity on the way.
    fn exhaustive(name: &str, f: fn(i16) -> i16, exact: fn(f64) -> f64, scale: f64) -> Stats {
        let mut s = Stats {
            max: 0.0,
            sum_sq: 0.0,
            n: 0,
            sum_sq_inner: 0.0,
            n_inner: 0,
        };
        let mut prev = i16::MIN;
        for x in i16::MIN..=i16::MAX {
            let out = f(x);
            assert!(out >= prev, "{name} not monotone at {x}: {prev} > {out}");
            prev = out;
            let want = 32768.0 * exact(f64::from(x) / scale);
            let err = (f64::from(out) - want).abs();
            s.max = s.max.max(err);
            s.sum_sq += err * err;
            s.n += 1;
            if want.abs() < 32767.0 {
                s.sum_sq_inner += err * err;
                s.n_inner += 1;
            }
        }
        let rms = (s.sum_sq / f64::from(s.n)).sqrt();
        let rms_inner = (s.sum_sq_inner / f64::from(s.n_inner)).sqrt();
        println!(
            "{name}: max {:.4} LSB, RMS {rms:.4} LSB, RMS where |exact| < 32767: {rms_inner:.4} LSB",
            s.max
        );
        assert!(s.max <= 1.5, "{name}: max error {} LSB", s.max);
        s
    }

    #[test]
    fn tanh_q11_exhaustive() {
        exhaustive("tanh_q11", tanh_q11, f64::tanh, 2048.0);
    }

    #[test]
    fn tanh_q12_exhaustive() {
        exhaustive("tanh_q12", tanh_q12, f64::tanh, 4096.0);
    }

    #[test]
    fn sigmoid_q11_exhaustive() {
        exhaustive(
            "sigmoid_q11",
            sigmoid_q11,
            |x| 1.0 / (1.0 + (-x).exp()),
            2048.0,
        );
    }

    #[test]
    fn symmetry_and_range() {
        for x in i16::MIN..=i16::MAX {
            let s = sigmoid_q11(x);
            assert!((0..=32767).contains(&s), "{x}");
            let t = tanh_q11(x);
            assert!((-32767..=32767).contains(&t), "{x}");
            if x != i16::MIN {
                assert_eq!(tanh_q11(-x), -t, "{x}");
                assert_eq!(tanh_q12(-x), -tanh_q12(x), "{x}");
                // σ(x) + σ(−x) = 1, up to a rounding tie or the clamp.
                let sum = i32::from(s) + i32::from(sigmoid_q11(-x));
                assert!((32767..=32769).contains(&sum), "{x}: {sum}");
            }
        }
    }

    #[test]
    fn hand_vectors() {
        assert_eq!(tanh_q11(0), 0);
        assert_eq!(sigmoid_q11(0), 16384);
        assert_eq!(tanh_q11(i16::MAX), 32767);
        assert_eq!(tanh_q11(i16::MIN), -32767);
        assert_eq!(tanh_q12(i16::MIN), -32767);
        assert_eq!(sigmoid_q11(i16::MAX), 32767);
        assert_eq!(sigmoid_q11(i16::MIN), 0);
        // tanh(1) · 32768 = 24955.59, σ(1) · 32768 = 23955.35,
        // σ(-1) · 32768 = 8812.65.
        assert!((tanh_q11(2048) - 24956).abs() <= 1);
        assert!((sigmoid_q11(2048) - 23955).abs() <= 1);
        assert!((sigmoid_q11(-2048) - 8813).abs() <= 1);
        // Usable in const context.
        const T: i16 = tanh_q12(4096);
        assert_eq!(T, tanh_q11(2048));
    }
}
