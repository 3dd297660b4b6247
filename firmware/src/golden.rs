//! Reader of the golden-cases file (layout: `exporter/src/golden.rs`).
//! Every read is bounds-checked; a short or malformed file is a
//! [`CasesError`], never a panic.

use core::task::Poll;

use interaug_runtime::digest::Digest;
use interaug_runtime::{Character, Frame, FrameSink, FrameSource, Latents, Playback, TaskError};

use crate::entry;

/// Why a cases file was rejected.
#[derive(Clone, Copy, Debug, PartialEq, Eq, defmt::Format)]
pub enum CasesError {
    /// Not `IAGC`.
    Magic,
    /// A layout version this firmware does not read.
    Version(u16),
    /// The file was made for another blob (CRC-32 of the blob header).
    OtherBlob {
        /// CRC the cases were made for.
        cases: u32,
        /// CRC of the embedded blob.
        blob: u32,
    },
    /// The file's joint count differs from the model's.
    Joints(u16),
    /// Ends inside case `index`.
    Truncated {
        /// Case index.
        index: u16,
    },
    /// An unknown task code in case `index`.
    Task {
        /// Case index.
        index: u16,
    },
}

/// Task of a case.
#[derive(Clone, Copy, Debug, PartialEq, Eq, defmt::Format)]
pub enum Task {
    /// Generation.
    Generate,
    /// Retargeting.
    Retarget,
    /// Adaptation.
    Adapt,
}

/// One case, borrowing the file.
#[derive(Clone, Copy, Debug)]
pub struct Case<'a> {
    /// Name (UTF-8 bytes).
    pub name: &'a [u8],
    /// Task.
    pub task: Task,
    /// Template index.
    pub template: u16,
    /// Latents.
    pub seed: Option<u64>,
    /// `B_s` as LE `i16` bytes.
    pub b_s: &'a [u8],
    /// Fraction bits of `B_s`.
    pub b_s_frac: u8,
    /// Adaptation input frames.
    pub frames: u32,
    /// Adaptation input, LE `i16` bytes.
    pub q_b: &'a [u8],
    /// Frames of A the host emitted.
    pub frames_a: u32,
    /// Frames of B the host emitted.
    pub frames_b: u32,
    /// The host's digest.
    pub digest: u64,
}

impl Case<'_> {
    /// The latents.
    pub fn latents(&self) -> Latents<'static> {
        match self.seed {
            Some(s) => Latents::Seeded(s),
            None => Latents::Zero,
        }
    }

    /// The name as text (or `"?"` if it is not UTF-8).
    pub fn name_str(&self) -> &str {
        core::str::from_utf8(self.name).unwrap_or("?")
    }

    /// `B_s` value `i`.
    pub fn b_s_value(&self, i: usize) -> i16 {
        le_i16(self.b_s, i)
    }
}

fn le_i16(b: &[u8], i: usize) -> i16 {
    match b.get(2 * i..2 * i + 2) {
        Some(&[lo, hi]) => i16::from_le_bytes([lo, hi]),
        _ => 0,
    }
}

struct Reader<'a> {
    b: &'a [u8],
    at: usize,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize) -> Option<&'a [u8]> {
        let end = self.at.checked_add(n)?;
        let s = self.b.get(self.at..end)?;
        self.at = end;
        Some(s)
    }
    fn u8(&mut self) -> Option<u8> {
        self.take(1).and_then(|s| s.first().copied())
    }
    fn u16(&mut self) -> Option<u16> {
        match self.take(2)? {
            &[a, b] => Some(u16::from_le_bytes([a, b])),
            _ => None,
        }
    }
    fn u32(&mut self) -> Option<u32> {
        match self.take(4)? {
            &[a, b, c, d] => Some(u32::from_le_bytes([a, b, c, d])),
            _ => None,
        }
    }
    fn u64(&mut self) -> Option<u64> {
        let lo = self.u32()?;
        let hi = self.u32()?;
        Some(u64::from(lo) | (u64::from(hi) << 32))
    }
}

/// A checked cases file.
pub struct Cases<'a> {
    count: u16,
    joints: usize,
    body: &'a [u8],
}

impl<'a> Cases<'a> {
    /// Checks the header against the blob's CRC and joint count, and that
    /// every case parses.
    pub fn parse(bytes: &'a [u8], blob_crc: u32, joints: usize) -> Result<Self, CasesError> {
        let mut r = Reader { b: bytes, at: 0 };
        let t = CasesError::Truncated { index: 0 };
        if r.take(4) != Some(b"IAGC") {
            return Err(CasesError::Magic);
        }
        let version = r.u16().ok_or(t)?;
        if version != 1 {
            return Err(CasesError::Version(version));
        }
        let count = r.u16().ok_or(t)?;
        let crc = r.u32().ok_or(t)?;
        if crc != blob_crc {
            return Err(CasesError::OtherBlob {
                cases: crc,
                blob: blob_crc,
            });
        }
        let j = r.u16().ok_or(t)?;
        if usize::from(j) != joints {
            return Err(CasesError::Joints(j));
        }
        let cases = Self {
            count,
            joints,
            body: bytes.get(r.at..).unwrap_or(&[]),
        };
        let mut it = cases.iter();
        for _ in 0..count {
            match it.next() {
                Some(Ok(_)) => {}
                Some(Err(e)) => return Err(e),
                None => return Err(t),
            }
        }
        Ok(cases)
    }

    /// Number of cases.
    pub fn len(&self) -> u16 {
        self.count
    }

    /// No cases.
    pub fn is_empty(&self) -> bool {
        self.count == 0
    }

    /// The cases in order.
    pub fn iter(&self) -> CaseIter<'a> {
        CaseIter {
            r: Reader {
                b: self.body,
                at: 0,
            },
            index: 0,
            count: self.count,
            joints: self.joints,
        }
    }
}

/// Iterator over [`Cases`].
pub struct CaseIter<'a> {
    r: Reader<'a>,
    index: u16,
    count: u16,
    joints: usize,
}

impl<'a> CaseIter<'a> {
    fn case(&mut self) -> Option<Result<Case<'a>, CasesError>> {
        let index = self.index;
        let t = CasesError::Truncated { index };
        let r = &mut self.r;
        let mut inner = || -> Option<Result<Case<'a>, CasesError>> {
            let n = r.u8()?;
            let name = r.take(usize::from(n))?;
            let task = match r.u8()? {
                0 => Task::Generate,
                1 => Task::Retarget,
                2 => Task::Adapt,
                _ => return Some(Err(CasesError::Task { index })),
            };
            let template = r.u16()?;
            let seeded = r.u8()?;
            let seed = r.u64()?;
            let nb = r.u16()?;
            let b_s_frac = r.u8()?;
            let b_s = r.take(2 * usize::from(nb))?;
            let frames = r.u32()?;
            let q_len = (frames as usize).checked_mul(6 * self.joints)?;
            let q_b = r.take(q_len)?;
            let frames_a = r.u32()?;
            let frames_b = r.u32()?;
            let digest = r.u64()?;
            Some(Ok(Case {
                name,
                task,
                template,
                seed: (seeded != 0).then_some(seed),
                b_s,
                b_s_frac,
                frames,
                q_b,
                frames_a,
                frames_b,
                digest,
            }))
        };
        Some(inner().unwrap_or(Err(t)))
    }
}

impl<'a> Iterator for CaseIter<'a> {
    type Item = Result<Case<'a>, CasesError>;
    fn next(&mut self) -> Option<Self::Item> {
        if self.index >= self.count {
            return None;
        }
        let c = self.case();
        self.index += 1;
        c
    }
}

/// The adaptation input of a case as a [`FrameSource`].
pub struct CaseFrames<'a> {
    q_b: &'a [u8],
    frames: u32,
    frame_len: usize,
}

impl<'a> CaseFrames<'a> {
    /// Frames of `case` for a model with `joints` joints.
    pub fn new(case: &Case<'a>, joints: usize) -> Self {
        Self {
            q_b: case.q_b,
            frames: case.frames,
            frame_len: 3 * joints,
        }
    }
}

impl FrameSource for CaseFrames<'_> {
    fn frames(&self) -> u32 {
        self.frames
    }
    fn read(&mut self, t: u32, out: &mut [i16]) {
        let base = t as usize * self.frame_len;
        for (k, o) in out.iter_mut().enumerate().take(self.frame_len) {
            *o = le_i16(self.q_b, base + k);
        }
    }
}

/// Runs `case` on `model`, handing everything it emits to `sink`, through
/// the out-of-line entry points of [`crate::entry`], each call's stack
/// depth measured.
pub fn run(
    model: &crate::FwModel<'_>,
    ws: &mut crate::FwWorkspace,
    case: &Case<'_>,
    sink: &mut Digest,
) -> Result<(), interaug_runtime::TaskError> {
    let t = usize::from(case.template);
    let joints = model.sizes().joints;
    match case.task {
        Task::Generate => entry::measure(1, || entry::generate(model, ws, t, case.latents(), sink)),
        Task::Retarget => {
            let mut b_s = [0i16; interaug_runtime::format::MAX_JOINTS];
            let n = (case.b_s.len() / 2).min(b_s.len());
            for (i, v) in b_s.iter_mut().enumerate().take(n) {
                *v = case.b_s_value(i);
            }
            let b_s = b_s.get(..n).unwrap_or(&[]);
            entry::measure(2, || {
                entry::retarget(model, ws, t, b_s, case.b_s_frac, case.latents(), sink)
            })
        }
        Task::Adapt => {
            let mut src = CaseFrames::new(case, joints);
            entry::measure(3, || {
                entry::adapt(model, ws, t, &mut src, case.latents(), sink)
            })
        }
    }
}

/// Runs `case` on `model` through the step API ([`Playback`]): the
/// start-up with [`Playback::poll_start`] and every frame with
/// [`Playback::poll_next`], `budget` work units per call (each call's
/// stack depth measured, [`crate::entry`]). `sink` gets the
/// start-up's outputs (`B_s`, B's frames, `c_B`) and then A's frames of
/// `next` in order: what [`run`] gives a sink, so a
/// [`Digest`] there is the host's digest.
/// Returns whether B's frames of `next` (the second G-GRU1 pass, or the
/// source read again) equal the start-up's.
pub fn play(
    model: &crate::FwModel<'_>,
    ws: &mut crate::FwWorkspace,
    case: &Case<'_>,
    budget: u32,
    sink: &mut Digest,
) -> Result<bool, interaug_runtime::TaskError> {
    let t = usize::from(case.template);
    let joints = model.sizes().joints;
    match case.task {
        Task::Generate => Ok(drive(
            Playback::generate(model, ws, t, case.latents())?,
            budget,
            sink,
        )),
        Task::Retarget => {
            let mut b_s = [0i16; interaug_runtime::format::MAX_JOINTS];
            let n = (case.b_s.len() / 2).min(b_s.len());
            for (i, v) in b_s.iter_mut().enumerate().take(n) {
                *v = case.b_s_value(i);
            }
            let b_s = b_s.get(..n).unwrap_or(&[]);
            let p = Playback::retarget(model, ws, t, b_s, case.b_s_frac, case.latents())?;
            Ok(drive(p, budget, sink))
        }
        Task::Adapt => {
            let src = CaseFrames::new(case, joints);
            Ok(drive(
                Playback::adapt(model, ws, t, src, case.latents())?,
                budget,
                sink,
            ))
        }
    }
}

/// A sink that also hashes B's frames.
pub struct Tee<'s> {
    sink: &'s mut Digest,
    b: Digest,
}

impl FrameSink for Tee<'_> {
    fn frame(&mut self, who: Character, t: u32, frame: &[i16]) {
        if who == Character::B {
            self.b.frame(who, t, frame);
        }
        self.sink.frame(who, t, frame);
    }
    fn bone_scales(&mut self, b_s: &[i16], frac: u8) {
        self.sink.bone_scales(b_s, frac);
    }
    fn condition(&mut self, c_b: &[i16], frac: u8) {
        self.sink.condition(c_b, frac);
    }
    fn encoded(&mut self, t: u32) {
        self.sink.encoded(t);
    }
}

/// The two playback types of [`play`], each stepped through its own
/// entry points of [`crate::entry`].
trait Step {
    fn start(&mut self, budget: u32, sink: &mut Tee<'_>) -> Poll<()>;
    fn step(&mut self, budget: u32) -> Result<Poll<Frame<'_>>, TaskError>;
    fn frames(&self) -> u32;
    fn is_finished(&self) -> bool;
}

impl Step for entry::FwPlayback<'_> {
    fn start(&mut self, budget: u32, sink: &mut Tee<'_>) -> Poll<()> {
        entry::measure(4, || entry::poll_start(self, budget, sink))
    }
    fn step(&mut self, budget: u32) -> Result<Poll<Frame<'_>>, TaskError> {
        entry::measure(6, || entry::poll_next(self, budget))
    }
    fn frames(&self) -> u32 {
        Playback::frames(self)
    }
    fn is_finished(&self) -> bool {
        Playback::is_finished(self)
    }
}

impl Step for entry::FwPlaybackAdapt<'_> {
    fn start(&mut self, budget: u32, sink: &mut Tee<'_>) -> Poll<()> {
        entry::measure(5, || entry::poll_start_adapt(self, budget, sink))
    }
    fn step(&mut self, budget: u32) -> Result<Poll<Frame<'_>>, TaskError> {
        entry::measure(7, || entry::poll_next_adapt(self, budget))
    }
    fn frames(&self) -> u32 {
        Playback::frames(self)
    }
    fn is_finished(&self) -> bool {
        Playback::is_finished(self)
    }
}

fn drive<P: Step>(mut p: P, budget: u32, sink: &mut Digest) -> bool {
    let mut tee = Tee {
        sink,
        b: Digest::new(),
    };
    while p.start(budget, &mut tee).is_pending() {}
    let first = tee.b;
    let mut again = Digest::new();
    for _ in 0..p.frames() {
        loop {
            match p.step(budget) {
                Ok(Poll::Ready(f)) => {
                    if !f.b.is_empty() {
                        again.frame(Character::B, f.t, f.b);
                    }
                    if !f.a.is_empty() {
                        tee.sink.frame(Character::A, f.t, f.a);
                    }
                    break;
                }
                Ok(Poll::Pending) => {}
                Err(_) => return false,
            }
        }
    }
    p.is_finished() && again == first
}
