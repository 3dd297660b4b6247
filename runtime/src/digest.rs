//! [`Digest`]: a [`FrameSink`] that folds everything a task emits into one
//! 64-bit FNV-1a hash, so two machines can show they produced the same bits
//! by comparing eight bytes.
//!
//! The host (`interaug golden`) and the firmware under `firmware/` hash with
//! this one type, so a case's digest is computed the same way on both sides.
//!
//! # What is hashed, in order of the sink's calls
//!
//! | call | bytes fed to FNV-1a |
//! |---|---|
//! | `bone_scales(b_s, frac)` | `b'S'`, `frac`, `len` (u32 LE), each value (i16 LE) |
//! | `condition(c_b, frac)` | `b'C'`, `frac`, `len` (u32 LE), each value (i16 LE) |
//! | `frame(who, t, frame)` | `b'A'` or `b'B'`, `t` (u32 LE), `len` (u32 LE), each value (i16 LE) |
//!
//! FNV-1a 64: offset basis `0xcbf29ce484222325`, prime `0x100000001b3`.
//! `Digest::new().finish()` is the offset basis; the digest of the single
//! byte `b'a'` is `0xaf63dc4c8601ec8c` (the published FNV test vector).
//! It is a checksum for equality of outputs, not a cryptographic hash.

use crate::tasks::{Character, FrameSink};

const OFFSET: u64 = 0xcbf2_9ce4_8422_2325;
const PRIME: u64 = 0x0000_0100_0000_01b3;

/// The running digest of a task's outputs, with frame counts.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Digest {
    state: u64,
    frames_a: u32,
    frames_b: u32,
}

impl Default for Digest {
    fn default() -> Self {
        Self::new()
    }
}

impl Digest {
    /// An empty digest.
    pub const fn new() -> Self {
        Self {
            state: OFFSET,
            frames_a: 0,
            frames_b: 0,
        }
    }

    /// Feeds raw bytes.
    pub fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.state ^= u64::from(b);
            self.state = self.state.wrapping_mul(PRIME);
        }
    }

    fn values(&mut self, v: &[i16]) {
        self.write(&(v.len() as u32).to_le_bytes());
        for x in v {
            self.write(&x.to_le_bytes());
        }
    }

    /// The hash so far.
    pub const fn finish(&self) -> u64 {
        self.state
    }

    /// Frames of A seen.
    pub const fn frames_a(&self) -> u32 {
        self.frames_a
    }

    /// Frames of B seen.
    pub const fn frames_b(&self) -> u32 {
        self.frames_b
    }
}

impl FrameSink for Digest {
    fn frame(&mut self, who: Character, t: u32, frame: &[i16]) {
        match who {
            Character::A => {
                self.write(b"A");
                self.frames_a = self.frames_a.wrapping_add(1);
            }
            Character::B => {
                self.write(b"B");
                self.frames_b = self.frames_b.wrapping_add(1);
            }
        }
        self.write(&t.to_le_bytes());
        self.values(frame);
    }

    fn bone_scales(&mut self, b_s: &[i16], frac: u8) {
        self.write(&[b'S', frac]);
        self.values(b_s);
    }

    fn condition(&mut self, c_b: &[i16], frac: u8) {
        self.write(&[b'C', frac]);
        self.values(c_b);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fnv1a_test_vectors() {
        assert_eq!(Digest::new().finish(), 0xcbf2_9ce4_8422_2325);
        let mut d = Digest::new();
        d.write(b"a");
        assert_eq!(d.finish(), 0xaf63_dc4c_8601_ec8c);
        let mut d = Digest::new();
        d.write(b"foobar");
        assert_eq!(d.finish(), 0x8594_4171_f739_67e8);
    }

    #[test]
    fn every_call_and_value_changes_the_digest() {
        let base = {
            let mut d = Digest::new();
            d.bone_scales(&[4096, 4096], 12);
            d.frame(Character::B, 0, &[1, 2, 3]);
            d.condition(&[7], 10);
            d.frame(Character::A, 0, &[1, 2, 3]);
            d
        };
        assert_eq!((base.frames_a(), base.frames_b()), (1, 1));
        let variants: [&dyn Fn(&mut Digest); 5] = [
            &|d| d.bone_scales(&[4096, 4097], 12),
            &|d| d.bone_scales(&[4096, 4096], 11),
            &|d| d.frame(Character::A, 0, &[1, 2, 3]),
            &|d| d.frame(Character::B, 1, &[1, 2, 3]),
            &|d| d.frame(Character::B, 0, &[1, 2, -3]),
        ];
        for (i, first) in variants.iter().enumerate() {
            let mut d = Digest::new();
            first(&mut d);
            d.frame(Character::B, 0, &[1, 2, 3]);
            d.condition(&[7], 10);
            d.frame(Character::A, 0, &[1, 2, 3]);
            assert_ne!(d.finish(), base.finish(), "variant {i}");
        }
    }
}
