//! One golden case through the runtime's two APIs, on any target: the
//! whole-clip tasks (`Model::generate`/`retarget`/`adapt` into a
//! [`Digest`]) and the step API (`Playback`, one frame per
//! [`Pace::tick`]).
//!
//! The step API's digest is built as the runtime's documentation says
//! makes it the whole-clip digest: the start-up's sink calls (`B_s`, B's
//! frames, `c_B`) and then A's frames of `next`, in order. So for every
//! case three numbers must agree: the host's digest in the cases file, the
//! whole-clip digest and the step digest, on whichever machine ran them.

use core::task::Poll;

use interaug_runtime::digest::Digest;
use interaug_runtime::format::MAX_JOINTS;
use interaug_runtime::{
    Character, Frame, FrameSink, FrameSource, Model, Playback, TaskError, Workspace,
};

use crate::cases::{Case, CaseFrames, Task};

/// Runs `case` through the whole-clip API; the digest of everything it
/// emitted.
pub fn whole_clip<const N16: usize, const N32: usize>(
    model: &Model<'_, N16, N32>,
    ws: &mut Workspace<N16, N32>,
    case: &Case<'_>,
) -> Result<Digest, TaskError> {
    let mut d = Digest::new();
    let t = usize::from(case.template);
    match case.task {
        Task::Generate => model.generate(ws, t, case.latents(), &mut d)?,
        Task::Retarget => {
            let mut b_s = [0i16; MAX_JOINTS];
            let n = case.b_s_into(&mut b_s);
            let b_s = b_s.get(..n).unwrap_or(&[]);
            model.retarget(ws, t, b_s, case.b_s_frac, case.latents(), &mut d)?
        }
        Task::Adapt => {
            let mut src = CaseFrames::new(case, model.sizes().joints);
            model.adapt(ws, t, &mut src, case.latents(), &mut d)?
        }
    }
    Ok(d)
}

/// What the caller of [`play`] does around each frame.
pub trait Pace {
    /// Called once the start-up is done, with the playback's frame count.
    fn started(&mut self, frames: u32);
    /// Called before frame `t` is computed: a firmware waits for its
    /// timer tick here.
    fn tick(&mut self, t: u32);
    /// Frame `frame.t` of both characters, and the step digest after A's
    /// frame went into it.
    fn frame(&mut self, frame: &Frame<'_>, digest: u64);
}

/// What [`play`] saw.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Played {
    /// The step digest: the start-up's outputs, then A's frames.
    pub digest: Digest,
    /// Frames the playback returned.
    pub frames: u32,
    /// B's frames of `next` (the second G-GRU1 pass, or the adaptation's
    /// source read again) hash as the start-up's did.
    pub b_again: bool,
    /// The playback says it is finished after its last frame.
    pub finished: bool,
}

impl Played {
    /// Whether this run matches the host's whole-clip `digest` and frame
    /// counts, with B's second pass equal to the first.
    pub fn matches(&self, case: &Case<'_>) -> bool {
        self.b_again
            && self.finished
            && self.digest.finish() == case.digest
            && self.digest.frames_a() == case.frames_a
            && self.digest.frames_b() == case.frames_b
    }
}

/// Runs `case` through the step API: the start-up with
/// `Playback::poll_start` and every frame with `Playback::poll_next`,
/// `budget` work units per call, `pace` called around each frame.
pub fn play<const N16: usize, const N32: usize>(
    model: &Model<'_, N16, N32>,
    ws: &mut Workspace<N16, N32>,
    case: &Case<'_>,
    budget: u32,
    pace: &mut impl Pace,
) -> Result<Played, TaskError> {
    let t = usize::from(case.template);
    match case.task {
        Task::Generate => drive(
            Playback::generate(model, ws, t, case.latents())?,
            budget,
            pace,
        ),
        Task::Retarget => {
            let mut b_s = [0i16; MAX_JOINTS];
            let n = case.b_s_into(&mut b_s);
            let b_s = b_s.get(..n).unwrap_or(&[]);
            let p = Playback::retarget(model, ws, t, b_s, case.b_s_frac, case.latents())?;
            drive(p, budget, pace)
        }
        Task::Adapt => {
            let src = CaseFrames::new(case, model.sizes().joints);
            drive(
                Playback::adapt(model, ws, t, src, case.latents())?,
                budget,
                pace,
            )
        }
    }
}

/// The start-up's sink: the step digest, and B's frames apart.
struct StartSink<'d> {
    all: &'d mut Digest,
    b: Digest,
}

impl FrameSink for StartSink<'_> {
    fn frame(&mut self, who: Character, t: u32, frame: &[i16]) {
        if who == Character::B {
            self.b.frame(who, t, frame);
        }
        self.all.frame(who, t, frame);
    }
    fn bone_scales(&mut self, b_s: &[i16], frac: u8) {
        self.all.bone_scales(b_s, frac);
    }
    fn condition(&mut self, c_b: &[i16], frac: u8) {
        self.all.condition(c_b, frac);
    }
}

fn drive<const N16: usize, const N32: usize, S: FrameSource>(
    mut p: Playback<'_, N16, N32, S>,
    budget: u32,
    pace: &mut impl Pace,
) -> Result<Played, TaskError> {
    let mut digest = Digest::new();
    let mut start = StartSink {
        all: &mut digest,
        b: Digest::new(),
    };
    while p.poll_start(budget, &mut start).is_pending() {}
    let first_b = start.b;
    let frames = p.frames();
    pace.started(frames);
    let mut again = Digest::new();
    let mut done = 0u32;
    for t in 0..frames {
        pace.tick(t);
        loop {
            if let Poll::Ready(f) = p.poll_next(budget)? {
                if !f.b.is_empty() {
                    again.frame(Character::B, f.t, f.b);
                }
                if !f.a.is_empty() {
                    digest.frame(Character::A, f.t, f.a);
                }
                pace.frame(&f, digest.finish());
                done += 1;
                break;
            }
        }
    }
    Ok(Played {
        digest,
        frames: done,
        b_again: again == first_b,
        finished: p.is_finished(),
    })
}
