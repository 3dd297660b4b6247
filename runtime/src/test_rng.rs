//! The unit tests' seeded value stream: the sampler's SplitMix64 (`GAMMA`,
//! `mix`), stepped one word at a time, with the draws the kernel tests use.

use crate::sampler::{mix, GAMMA};

/// A SplitMix64 stream from a seed.
pub(crate) struct Rng(pub(crate) u64);

impl Rng {
    /// The next 64-bit word.
    pub(crate) fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(GAMMA);
        mix(self.0)
    }

    /// Uniform in `[0, n)` (modulo bias is irrelevant here).
    pub(crate) fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }

    /// Full range, with the extremes over-represented.
    pub(crate) fn i16(&mut self) -> i16 {
        match self.below(8) {
            0 => i16::MAX,
            1 => i16::MIN,
            _ => (self.next() >> 48) as u16 as i16 >> self.below(12),
        }
    }

    /// Full range, with the extremes over-represented.
    pub(crate) fn i8(&mut self) -> i8 {
        match self.below(8) {
            0 => i8::MAX,
            1 => i8::MIN,
            _ => (self.next() >> 56) as u8 as i8,
        }
    }

    /// Log-uniform in `[2^-30, 2^0)`.
    pub(crate) fn scale(&mut self) -> f64 {
        let e = -(self.below(30) as i32) - 1;
        (1.0 + (self.next() >> 11) as f64 / (1u64 << 53) as f64) * 2f64.powi(e)
    }
}
