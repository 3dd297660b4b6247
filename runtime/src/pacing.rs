//! Pacing a rollout on a timer: one output frame per control tick.
//!
//! A robot consumes A's motion at the model's frame rate. [`Paced`] wraps any
//! [`FrameSink`] and waits one period through `embedded-hal`'s
//! [`DelayNs`] before it hands on each of A's frames, so
//! `model.retarget(.., &mut Paced::new(sink, &mut delay, period_ns), ..)`
//! emits frame `t` of A at tick `t` on a real board's HAL, unchanged.
//!
//! Only A's frames are paced: B's rollout and the condition encoder must run
//! to the end of the clip before A's first frame exists (c_B is a mean over
//! the whole of q'_B), so they run flat out. The wait happens before the
//! hand-off, and the computing time of a frame adds to it: for a steady rate
//! use a period timer in the sink instead, or subtract the measured compute
//! time from `period_ns`.

use embedded_hal::delay::DelayNs;

use crate::tasks::{Character, FrameSink};

/// One frame period in nanoseconds for a frame rate (`None` unless `fps` is
/// positive and finite). Float converts a configuration value once here,
/// outside any kernel.
pub fn period_ns_for_fps(fps: f32) -> Option<u32> {
    if fps > 0.0 && fps.is_finite() {
        Some((1.0e9 / f64::from(fps)) as u32)
    } else {
        None
    }
}

/// A [`FrameSink`] adapter that waits `period_ns` before each of A's frames.
pub struct Paced<'d, S, D> {
    inner: S,
    delay: &'d mut D,
    period_ns: u32,
}

impl<'d, S: FrameSink, D: DelayNs> Paced<'d, S, D> {
    /// Wraps `inner`; `period_ns` is one frame's period (see [`period_ns_for_fps`]).
    pub fn new(inner: S, delay: &'d mut D, period_ns: u32) -> Self {
        Self {
            inner,
            delay,
            period_ns,
        }
    }

    /// Gives the wrapped sink back.
    pub fn into_inner(self) -> S {
        self.inner
    }
}

impl<S: FrameSink, D: DelayNs> FrameSink for Paced<'_, S, D> {
    fn frame(&mut self, who: Character, t: u32, frame: &[i16]) {
        if who == Character::A {
            self.delay.delay_ns(self.period_ns);
        }
        self.inner.frame(who, t, frame);
    }

    fn bone_scales(&mut self, b_s: &[i16], frac: u8) {
        self.inner.bone_scales(b_s, frac);
    }

    fn condition(&mut self, c_b: &[i16], frac: u8) {
        self.inner.condition(c_b, frac);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A delay that records the time it would have waited.
    struct Clock {
        now_ns: u64,
    }

    impl DelayNs for Clock {
        fn delay_ns(&mut self, ns: u32) {
            self.now_ns += u64::from(ns);
        }
    }

    #[test]
    fn a_frames_are_paced_b_frames_are_not() {
        let mut clock = Clock { now_ns: 0 };
        let mut frames_a = 0u32;
        {
            let count = |who: Character, _t: u32, _f: &[i16]| {
                if who == Character::A {
                    frames_a += 1;
                }
            };
            let mut paced = Paced::new(count, &mut clock, 33_333_333);
            for t in 0..3 {
                paced.frame(Character::B, t, &[0; 3]);
            }
            for t in 0..4 {
                paced.frame(Character::A, t, &[0; 3]);
            }
        }
        assert_eq!(frames_a, 4);
        assert_eq!(clock.now_ns, 4 * 33_333_333);
    }

    #[test]
    fn period_from_fps() {
        assert_eq!(period_ns_for_fps(30.0), Some(33_333_333));
        assert_eq!(period_ns_for_fps(0.0), None);
        assert_eq!(period_ns_for_fps(f32::NAN), None);
    }
}
