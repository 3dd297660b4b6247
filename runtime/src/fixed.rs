//! Fixed-point conventions: number formats, the rounding rule, saturation
//! and requantization.
//!
//! Every integer kernel of the runtime ([`crate::kernels`],
//! [`crate::activation`]) follows the rules of this module, so the exporter's
//! quantizer and any other implementation can reproduce the runtime bit for
//! bit.
//!
//! # Formats
//!
//! `Qm.n` is a two's-complement integer with one sign bit, `m` integer bits
//! and `n` fraction bits; the raw integer `k` means the value `k · 2⁻ⁿ`.
//!
//! | format | storage | value of raw `k` | range | used for |
//! |---|---|---|---|---|
//! | Q0.15 | `i16` | `k / 32768` | `[-1, 1)`; kernels saturate to `±32767` | gate outputs `r`, `u` (sigmoid), `c` (tanh) |
//! | Q4.11 | `i16` | `k / 2048` | `[-16, 16)` | gate pre-activations (input of [`crate::activation::sigmoid_q11`], [`crate::activation::tanh_q11`]) |
//! | Q3.12 | `i16` | `k / 4096` | `[-8, 8)` | the activation table's native input ([`crate::activation::tanh_q12`]); suggested for the hidden state, whose magnitude stays within `max(‖z‖∞, 1) ≤ 6` |
//! | Q0.16 | `u16` | `k / 65536` | `[0, 1)` | entries of the tanh table ([`crate::activation::TANH_TABLE`]) |
//! | int8 weight | `i8` | `k · s_w[o]` | exporter keeps `k ∈ [-127, 127]` | linear-layer weights, one scale `s_w[o]` per output channel |
//! | int16 weight | `i16` | `k · s_w[o]` | `[-32767, 32767]` | layers the exporter keeps at 16 bits |
//! | accumulator | `i32` / `i64` | `k · s_x · s_w[o]` | see [`crate::kernels`] | sums of products, biases (`i32`, the same units) |
//! | Q31 multiplier | `i32` | `k / 2³¹` | `[0.5, 1)` | [`Requant::multiplier`] |
//!
//! Activations are symmetric (no zero points): `value = raw · scale`, with
//! the scale of each tensor a property of the model, not of the data.
//!
//! # Rounding rule
//!
//! One rule everywhere: **round half up** (towards `+∞`),
//! `round(x / 2ˢ) = ⌊(x + 2ˢ⁻¹) / 2ˢ⌋ = (x + (1 << (s-1))) >> s` with an
//! arithmetic shift, for `s ≥ 1`; `s = 0` is the identity. So `2.5 → 3`,
//! `-2.5 → -2`, `-2.6 → -3`. [`round_shift_i64`] computes it as
//! `(x >> s) + ((x >> (s-1)) & 1)`, which is the same number and cannot
//! overflow for any `x`.
//!
//! The activation functions round their non-negative intermediate value with
//! this rule and then apply the sign, so they are exactly odd
//! (`tanh(-x) = -tanh(x)`), see [`crate::activation`].
//!
//! # Saturation
//!
//! Narrowing never wraps: [`saturate_i16`], [`saturate_i16_i64`] and
//! [`saturate_i32`] clamp to the target range.

/// The largest Q0.15 value a kernel returns: `32767` (`1 − 2⁻¹⁵`).
pub const Q15_MAX: i16 = i16::MAX;

/// Fraction bits of Q0.15.
pub const Q15_FRAC: u32 = 15;

/// Fraction bits of Q4.11.
pub const Q11_FRAC: u32 = 11;

/// Fraction bits of Q3.12.
pub const Q12_FRAC: u32 = 12;

/// `round(x / 2ˢ)` with the crate's rounding rule (round half up), on `i64`.
///
/// Exact for every `x` and `s`: `s = 0` returns `x`, `s ≥ 64` returns `0`
/// (then `|x / 2ˢ| ≤ 1/2` and a half rounds up to `0` from `-1/2`). Never
/// overflows, never panics.
#[inline]
pub const fn round_shift_i64(x: i64, s: u32) -> i64 {
    if s == 0 {
        x
    } else if s >= 64 {
        0
    } else {
        // ⌊(x + 2^(s-1)) / 2^s⌋ = ⌊x / 2^s⌋ + (bit s-1 of x).
        (x >> s) + ((x >> (s - 1)) & 1)
    }
}

/// `round(x / 2ˢ)` with the crate's rounding rule, on `i128`; the same as
/// [`round_shift_i64`] (`s ≥ 128` returns `0`).
#[inline]
pub const fn round_shift_i128(x: i128, s: u32) -> i128 {
    if s == 0 {
        x
    } else if s >= 128 {
        0
    } else {
        (x >> s) + ((x >> (s - 1)) & 1)
    }
}

/// `x` clamped to `[i16::MIN, i16::MAX]`.
#[inline]
pub const fn saturate_i16(x: i32) -> i16 {
    if x > i16::MAX as i32 {
        i16::MAX
    } else if x < i16::MIN as i32 {
        i16::MIN
    } else {
        x as i16
    }
}

/// `x` clamped to `[i16::MIN, i16::MAX]`.
#[inline]
pub const fn saturate_i16_i64(x: i64) -> i16 {
    if x > i16::MAX as i64 {
        i16::MAX
    } else if x < i16::MIN as i64 {
        i16::MIN
    } else {
        x as i16
    }
}

/// `x` clamped to `[i32::MIN, i32::MAX]`.
#[inline]
pub const fn saturate_i32(x: i64) -> i32 {
    if x > i32::MAX as i64 {
        i32::MAX
    } else if x < i32::MIN as i64 {
        i32::MIN
    } else {
        x as i32
    }
}

/// `x` clamped to `[i32::MIN, i32::MAX]`.
#[inline]
const fn saturate_i32_i128(x: i128) -> i32 {
    if x > i32::MAX as i128 {
        i32::MAX
    } else if x < i32::MIN as i128 {
        i32::MIN
    } else {
        x as i32
    }
}

/// A requantization factor `scale ≈ multiplier · 2^-(31 + shift)`: the
/// per-output-channel step from accumulator units (`s_x · s_w`) to output
/// units (`s_y`), `scale = s_x · s_w / s_y`.
///
/// `multiplier` is Q31 and, as made by [`Requant::from_f64`] (and as the blob
/// loader should check, see [`Requant::is_normalized`]), lies in
/// `[2³⁰, 2³¹)`, i.e. `[0.5, 1)`; `shift` is a right shift, negative meaning a
/// left shift (scales `≥ 1`). [`Requant::apply`] is well defined (no overflow,
/// no panic) for every field value.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Requant {
    /// Q31 mantissa, in `[2³⁰, 2³¹)` when normalized.
    pub multiplier: i32,
    /// Binary exponent: the total right shift is `31 + shift`.
    pub shift: i8,
}

impl Requant {
    /// The factor `1.0`: `2³⁰ · 2⁻³⁰`.
    pub const IDENTITY: Self = Self {
        multiplier: 1 << 30,
        shift: -1,
    };

    /// The requantization `multiplier · 2^-(31 + shift)` (fields as given).
    #[inline]
    pub const fn new(multiplier: i32, shift: i8) -> Self {
        Self { multiplier, shift }
    }

    /// Whether `multiplier ∈ [2³⁰, 2³¹)`, the form [`Requant::from_f64`]
    /// produces and the form the error bounds of the kernels assume.
    #[inline]
    pub const fn is_normalized(self) -> bool {
        self.multiplier >= 1 << 30
    }

    /// `y = saturate_i32( round(acc · multiplier · 2^-(31 + shift)) )`, with
    /// the crate's rounding rule (round half up) applied once to the exact
    /// product.
    ///
    /// Range conditions: the product `acc · multiplier` is formed in `i128`
    /// (`|acc · multiplier| ≤ 2⁶³ · 2³¹ = 2⁹⁴`), and the shift by
    /// `31 + shift ∈ [-97, 158]` is exact (a right shift by `≥ 128` gives `0`,
    /// a left shift by `≥ 32` of a non-zero product saturates), so nothing
    /// overflows for any `acc`, `multiplier` and `shift`. The result is
    /// therefore exact whenever the rounded value fits in `i32`, and
    /// saturates to `i32::MIN` / `i32::MAX` otherwise. For a multiplier
    /// `< 2³¹` the unrounded value is below `|acc| · 2^-shift` in magnitude,
    /// so `|acc| ≤ 2^(30 + shift)` is sufficient for the result not to
    /// saturate; the kernels then saturate `y` to `i16` anyway.
    ///
    /// The common case, `|acc| < 2³¹` with a right shift below 64, is
    /// computed in `i64` (`|acc · multiplier| ≤ 2⁶²`): the same integer as
    /// the `i128` path, which takes every other case.
    #[inline]
    pub const fn apply(self, acc: i64) -> i32 {
        let s = 31 + self.shift as i32;
        if acc == acc as i32 as i64 && s >= 0 && s < 64 {
            let prod = acc * self.multiplier as i64;
            return saturate_i32(round_shift_i64(prod, s as u32));
        }
        let prod = acc as i128 * self.multiplier as i128;
        let y = if s >= 0 {
            round_shift_i128(prod, s as u32)
        } else {
            let left = (-s) as u32;
            if prod == 0 {
                0
            } else if left >= 32 {
                // |prod| ≥ 1, so |prod · 2^left| ≥ 2³² overflows i32 anyway.
                if prod > 0 {
                    i32::MAX as i128
                } else {
                    i32::MIN as i128
                }
            } else {
                // |prod| ≤ 2⁹⁴ and left ≤ 31: at most 2¹²⁵, exact in i128.
                prod << left
            }
        };
        saturate_i32_i128(y)
    }

    /// The nearest `Requant` to a positive finite `scale`: the 53-bit
    /// mantissa of `scale` rounded (half up) to the 31-bit `multiplier`, so
    /// the relative error is at most `2⁻³¹`.
    ///
    /// Returns `None` for zero, negative, infinite or NaN scales, and for
    /// scales whose `shift` would not fit an `i8` (outside roughly
    /// `[2⁻¹²⁸, 2¹²⁸)`). Pure integer/bit arithmetic on the `f64` encoding
    /// (a `frexp` without `libm`), usable in `const` and `no_std`; meant for
    /// the exporter, the runtime never calls it.
    pub const fn from_f64(scale: f64) -> Option<Self> {
        let bits = scale.to_bits();
        if bits >> 63 != 0 {
            return None; // negative, or -0.0
        }
        let biased = ((bits >> 52) & 0x7FF) as i32;
        let fraction = bits & ((1 << 52) - 1);
        if biased == 0x7FF {
            return None; // infinity or NaN
        }
        // scale = mantissa · 2^exp exactly.
        let (mut mantissa, mut exp) = if biased == 0 {
            (fraction, -1074) // subnormal (or zero)
        } else {
            (fraction | (1 << 52), biased - 1075)
        };
        if mantissa == 0 {
            return None;
        }
        while mantissa < (1 << 52) {
            mantissa <<= 1;
            exp -= 1;
        }
        // mantissa ∈ [2^52, 2^53): round to 31 bits, half up.
        let mut multiplier = (mantissa + (1 << 21)) >> 22;
        exp += 22;
        if multiplier == 1 << 31 {
            multiplier = 1 << 30;
            exp += 1;
        }
        // scale ≈ multiplier · 2^exp = multiplier · 2^-(31 + shift).
        let shift = -exp - 31;
        if shift < i8::MIN as i32 || shift > i8::MAX as i32 {
            return None;
        }
        Some(Self {
            multiplier: multiplier as i32,
            shift: shift as i8,
        })
    }

    /// The factor as `f64`: `multiplier · 2^-(31 + shift)`, exact (for a
    /// normalized multiplier every value of `shift` gives a normal `f64`).
    /// For the exporter and tests; the runtime never calls it.
    pub const fn to_f64(self) -> f64 {
        // 2^-(31 + shift) with exponent in [-158, 97]: built from its bits.
        let e = -(31 + self.shift as i32);
        let pow2 = f64::from_bits(((1023 + e) as u64) << 52);
        self.multiplier as f64 * pow2
    }
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;

    use crate::test_rng::Rng;

    /// Reference rounding: ⌊(x + 2^(s-1)) / 2^s⌋ with exact division.
    fn round_ref(x: i128, s: u32) -> i128 {
        if s == 0 {
            return x;
        }
        let d = 1i128 << s;
        (x + d / 2).div_euclid(d)
    }

    #[test]
    fn rounding_rule_hand_vectors() {
        // 5/2 = 2.5 → 3, -5/2 = -2.5 → -2, -11/4 = -2.75 → -3, 7/4 → 2.
        assert_eq!(round_shift_i64(5, 1), 3);
        assert_eq!(round_shift_i64(-5, 1), -2);
        assert_eq!(round_shift_i64(-11, 2), -3);
        assert_eq!(round_shift_i64(7, 2), 2);
        assert_eq!(round_shift_i64(-1, 1), 0);
        assert_eq!(round_shift_i64(-3, 1), -1);
        assert_eq!(round_shift_i64(123, 0), 123);
        assert_eq!(round_shift_i64(i64::MAX, 1), 1 << 62);
        assert_eq!(round_shift_i64(i64::MIN, 1), -(1 << 62));
        assert_eq!(round_shift_i64(i64::MAX, 63), 1);
        assert_eq!(round_shift_i64(i64::MIN, 63), -1);
        assert_eq!(round_shift_i64(i64::MIN, 64), 0);
        assert_eq!(round_shift_i64(i64::MAX, 200), 0);
    }

    #[test]
    fn rounding_rule_matches_reference() {
        let mut rng = Rng(1);
        for _ in 0..100_000 {
            let x = rng.next() as i64 >> (rng.next() % 64);
            let s = (rng.next() % 66) as u32;
            let want = round_ref(i128::from(x), s.min(100));
            assert_eq!(i128::from(round_shift_i64(x, s)), want, "x={x} s={s}");
            let xx = i128::from(x) << 40;
            assert_eq!(
                round_shift_i128(xx, s + 40),
                round_ref(xx, s + 40),
                "x={x} s={s}"
            );
        }
    }

    #[test]
    fn saturation() {
        assert_eq!(saturate_i16(40_000), 32767);
        assert_eq!(saturate_i16(-40_000), -32768);
        assert_eq!(saturate_i16(-7), -7);
        assert_eq!(saturate_i16_i64(i64::MAX), 32767);
        assert_eq!(saturate_i16_i64(i64::MIN), -32768);
        assert_eq!(saturate_i16_i64(32767), 32767);
        assert_eq!(saturate_i32(i64::MAX), i32::MAX);
        assert_eq!(saturate_i32(i64::MIN), i32::MIN);
        assert_eq!(saturate_i32(-5), -5);
    }

    #[test]
    fn requant_hand_vectors() {
        let id = Requant::IDENTITY;
        assert_eq!(id.apply(12345), 12345);
        assert_eq!(id.apply(-12345), -12345);
        assert_eq!(id.apply(i64::MAX), i32::MAX);
        assert_eq!(id.apply(i64::MIN), i32::MIN);
        // 0.5: 2^30 · 2^-31.
        let half = Requant::new(1 << 30, 0);
        assert_eq!(half.apply(5), 3); // 2.5 → 3
        assert_eq!(half.apply(-5), -2); // -2.5 → -2
        assert_eq!(half.apply(-7), -3); // -3.5 → -3

        // 0.75 · 2^-3 = 3/32: 100 · 3/32 = 9.375 → 9.
        let r = Requant::new(3 << 29, 3);
        assert_eq!(r.apply(100), 9);
        assert_eq!(r.apply(-100), -9);
        // Left shift: 0.5 · 2^4 = 8.
        let eight = Requant::new(1 << 30, -4);
        assert_eq!(eight.apply(-3), -24);
        assert_eq!(eight.apply(1 << 29), i32::MAX);

        // Extreme shifts never panic.
        assert_eq!(Requant::new(i32::MAX, 127).apply(i64::MAX), 0);
        assert_eq!(Requant::new(i32::MIN, 127).apply(i64::MIN), 0);
        assert_eq!(Requant::new(1, -128).apply(1), i32::MAX);
        assert_eq!(Requant::new(1, -128).apply(-1), i32::MIN);
        assert_eq!(Requant::new(0, -128).apply(i64::MAX), 0);
        assert_eq!(Requant::new(i32::MIN, -1).apply(i64::MIN), i32::MAX);
    }

    #[test]
    fn requant_matches_i128_model() {
        let mut rng = Rng(2);
        for _ in 0..200_000 {
            let acc = rng.next() as i64 >> (rng.next() % 64);
            let multiplier = (rng.next() as i32) >> (rng.next() % 4);
            let shift = (rng.next() % 256) as u8 as i8;
            let s = 31 + i32::from(shift);
            let prod = i128::from(acc) * i128::from(multiplier);
            let exact = if s >= 0 {
                round_ref(prod, s.min(100) as u32)
            } else if (-s) < 32 {
                prod << (-s)
            } else {
                prod.signum() << 40
            };
            let want = exact.clamp(i128::from(i32::MIN), i128::from(i32::MAX));
            let got = Requant::new(multiplier, shift).apply(acc);
            assert_eq!(
                i128::from(got),
                want,
                "acc={acc} m={multiplier} shift={shift}"
            );
        }
    }

    #[test]
    fn from_f64_hand_vectors() {
        assert_eq!(Requant::from_f64(1.0), Some(Requant::IDENTITY));
        assert_eq!(Requant::from_f64(0.5), Some(Requant::new(1 << 30, 0)));
        assert_eq!(Requant::from_f64(0.75), Some(Requant::new(3 << 29, 0)));
        assert_eq!(Requant::from_f64(3.0), Some(Requant::new(3 << 29, -2)));
        // Rounds up into the next binade: 1 - 2^-40 → 1.0.
        assert_eq!(Requant::from_f64(1.0 - 1e-12), Some(Requant::IDENTITY));
        for bad in [0.0, -0.0, -1.0, f64::INFINITY, f64::NAN, f64::MIN_POSITIVE] {
            assert_eq!(Requant::from_f64(bad), None, "{bad}");
        }
        assert_eq!(Requant::from_f64(1e300), None);
        // Extremes of the representable range.
        let lo = Requant::from_f64(2f64.powi(-128)).unwrap();
        assert_eq!(lo, Requant::new(1 << 30, 127));
        let hi = Requant::from_f64(2f64.powi(127)).unwrap();
        assert_eq!(hi, Requant::new(1 << 30, -128));
        assert_eq!(Requant::from_f64(2f64.powi(128)), None);
        assert_eq!(Requant::from_f64(2f64.powi(-129)), None);
    }

    #[test]
    fn from_f64_round_trip() {
        let mut rng = Rng(3);
        for _ in 0..100_000 {
            // Log-uniform over [2^-100, 2^100).
            let e = (rng.next() % 200) as i32 - 100;
            let f = 1.0 + (rng.next() >> 11) as f64 / (1u64 << 53) as f64;
            let scale = f * 2f64.powi(e);
            let r = Requant::from_f64(scale).unwrap();
            assert!(r.is_normalized(), "{scale} {r:?}");
            let rel = (r.to_f64() - scale).abs() / scale;
            assert!(rel <= 2f64.powi(-31), "{scale} {r:?} {rel}");
            // apply agrees with the real product within 1/2 LSB (+ the
            // 2^-31 relative error of the multiplier).
            let acc = (rng.next() as i64) >> 34;
            let real = acc as f64 * scale;
            if real.abs() < 2e9 {
                let got = f64::from(r.apply(acc));
                let tol = 0.5 + real.abs() * 2f64.powi(-31) + 1e-9;
                assert!((got - real).abs() <= tol, "{acc} {scale} {got} {real}");
            }
        }
    }

    #[test]
    fn from_f64_is_const() {
        const R: Option<Requant> = Requant::from_f64(0.001);
        let r = R.unwrap();
        assert!(r.is_normalized());
        assert!((r.to_f64() - 0.001).abs() < 1e-12);
        // Subnormal-free path: a tiny but normal scale.
        let tiny = Requant::from_f64(3.0e-38).unwrap();
        assert!((tiny.to_f64() / 3.0e-38 - 1.0).abs() < 1e-9);
    }
}
