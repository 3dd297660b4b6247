//! A frame sink written against `embedded-io`: what a real board's
//! integration uses unchanged, with its HAL's UART (or USB, or a ring
//! buffer) as the writer.

use embedded_io::Write;
use interaug_runtime::{Character, FrameSink};

/// Bytes of one record [`FrameWriter`] writes: `b'A'`, frame index (u32
/// LE), `J · 3` positions (i16 LE, the model's `pos_frac` fraction bits).
pub const fn record_bytes(joints: usize) -> usize {
    1 + 4 + 6 * joints
}

/// Streams A's frames (the motion a robot plays back) to `W`, one record
/// per frame ([`record_bytes`]). A write error stops the stream and is
/// kept, so the caller sees it after the task returns (the runtime's sink
/// cannot fail mid-rollout).
pub struct FrameWriter<W: Write> {
    w: W,
    error: Option<W::Error>,
    written: u32,
}

impl<W: Write> FrameWriter<W> {
    /// Wraps a writer.
    pub fn new(w: W) -> Self {
        Self {
            w,
            error: None,
            written: 0,
        }
    }

    /// Frames written in full.
    pub fn written(&self) -> u32 {
        self.written
    }

    /// The first write error, if any, and the writer.
    pub fn finish(mut self) -> (W, Result<u32, W::Error>) {
        let r = match self.error.take() {
            Some(e) => Err(e),
            None => self.w.flush().map(|()| self.written),
        };
        (self.w, r)
    }
}

impl<W: Write> FrameSink for FrameWriter<W> {
    fn frame(&mut self, who: Character, t: u32, frame: &[i16]) {
        if who != Character::A || self.error.is_some() {
            return;
        }
        let mut r = self.w.write_all(b"A");
        if r.is_ok() {
            r = self.w.write_all(&t.to_le_bytes());
        }
        for v in frame {
            if r.is_err() {
                break;
            }
            r = self.w.write_all(&v.to_le_bytes());
        }
        match r {
            Ok(()) => self.written += 1,
            Err(e) => self.error = Some(e),
        }
    }
}

/// A sink that hands every call to two sinks (e.g. a [`FrameWriter`] and
/// a [`interaug_runtime::digest::Digest`]).
pub struct Tee<'s, P, Q>(pub &'s mut P, pub &'s mut Q);

impl<P: FrameSink, Q: FrameSink> FrameSink for Tee<'_, P, Q> {
    fn frame(&mut self, who: Character, t: u32, frame: &[i16]) {
        self.0.frame(who, t, frame);
        self.1.frame(who, t, frame);
    }
    fn bone_scales(&mut self, b_s: &[i16], frac: u8) {
        self.0.bone_scales(b_s, frac);
        self.1.bone_scales(b_s, frac);
    }
    fn condition(&mut self, c_b: &[i16], frac: u8) {
        self.0.condition(c_b, frac);
        self.1.condition(c_b, frac);
    }
}
