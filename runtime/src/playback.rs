//! [`Playback`]: the three tasks as a state the caller owns and steps,
//! one frame of both characters per [`Playback::next`], in bounded slices
//! ([`Playback::poll_next`]) or as `async` ([`Playback::next_async`]).
//!
//! ```text
//! Playback::retarget(&model, ws, template, &b_s, frac, latents)?   // checks the inputs, no work
//! pb.start(&mut sink);      // MLP2 (generation), B's whole G-GRU1 rollout into the encoder → c_B
//! let f = pb.next()?;       // frame f.t of B (G-GRU1 again, from z_B) and of A (G-GRU2)
//! ```
//!
//! # Why a start-up
//!
//! `c_B` is the mean of ST-GCN3's output over B's whole motion, and
//! G-GRU2 reads it from its first step, so A's frame 0 needs all of B's
//! frames. [`Playback::start`] runs MLP2 (generation), then B's rollout
//! (generation, retargeting) or B's given frames (adaptation) through the
//! streaming encoder, and ends with `c_B`. B's frames are not stored (RAM
//! stays independent of `T`): [`Playback::next`] recomputes B's frame `t`
//! with a second G-GRU1 rollout from the same `z_B`, interleaved with A's
//! rollout, one step of each per frame (adaptation re-reads B's frame from
//! the [`FrameSource`]). So a retargeting costs one G-GRU1 rollout more
//! than [`Model::retarget`]; the start-up costs what the whole-clip task
//! does before A's first frame.
//!
//! # Same bits as the whole-clip tasks
//!
//! Every slice runs the whole-clip code ([`crate::tasks`]) on the same
//! regions in the same order, so the frames, `B_s` and `c_B` are those of
//! [`Model::generate`], [`Model::retarget`] and [`Model::adapt`] with the
//! same inputs. The order things come out:
//!
//! 1. during [`Playback::start`], to its [`FrameSink`]: `bone_scales`
//!    (generation, retargeting), B's frames `0 .. T` of the first pass
//!    (each followed by `encoded`), then `condition` (`c_B`): exactly what
//!    the whole-clip task gives its sink before A's first frame;
//! 2. then each [`Playback::next`]: [`Frame`] `t` with B's frame `t` and A's
//!    frame `t`.
//!
//! A [`crate::digest::Digest`] used as the start-up sink and then fed A's
//! frames (`digest.frame(Character::A, f.t, f.a)`) is the whole-clip
//! task's digest (the firmware's golden digests); B's frames of `next` are
//! the first pass's again. Fed in the order `next` returns them (B, A, B,
//! A, …) a digest is another number: the whole-clip sink sees all of B's
//! frames before `c_B` and A's.
//!
//! # Bounded time per call
//!
//! The work is cut into slices, none larger than one of these (`n = 16`,
//! [`crate::format::LINEAR_CHUNK`]): `A·H` of one G-GRU step; the gates
//! and state update of `n` channels of every joint (a step's largest
//! slice: `J · n · (3 d_in + 3 d_h)` MACs); `n` output channels of the
//! head's first or second layer; the head's output `Δ` and the emitted
//! frame; one encoder block's input or output for one frame; one joint
//! row of a latent; MLP2; `c_B`'s mean. [`Playback::poll_start`] and
//! [`Playback::poll_next`] take a `budget` in *work units* and run slices
//! while the next one fits in what is left of it (always at least one),
//! so a call costs at most `max(budget, max_slice_units())` units
//! ([`Playback::last_units`] says what it cost).
//!
//! A work unit is the cost model's estimate of one Cortex-M4 instruction,
//! calibrated on QEMU's instruction counts of both shipped models: a
//! multiply-accumulate with 8-bit weights is one unit, with 16-bit weights
//! two; an activation or state update [`UNITS_PER_ELEMENT`]; a Gaussian
//! draw [`UNITS_PER_DRAW`]; `A·H`, MLP2 (one input row) and the encoder's
//! narrow layers with their measured overheads. Measured on the M4
//! (`BENCHMARKS.md`): a call of budget `b ≥ 500 000` took up to `1.03 · b`
//! instructions on `cmu25-paper` and `1.22 · b` on `cmu25-small`, and one
//! slice per call (budget 0) at most 429 000 and 253 000 (the blobs of
//! 2026-12-22/23; a single slice costs up to 1.39 instructions a unit).
//! `A·H` counts the multiply-accumulates of a row whose `Σ|a|` reaches
//! `2¹⁶` twice: the M4/M7 sum it as two exact `i32` sums.
//! On other cores
//! the units still order the work, at another rate.
//!
//! # Workspace
//!
//! B's and A's rollouts alternate, so A gets its own `H`, `X` and frame
//! (and `c_B` is kept for [`Playback::condition`]): the regions of
//! [`Sizes::regions_playback_i16`], laid over the encoder's, which are free
//! once `c_B` is known. [`Sizes::playback_i16`] is the total (the
//! whole-clip need for both shipped models); a `Workspace` that is too
//! small is [`TaskError::Workspace`] from the constructors, and
//! [`Model::check_playback`] tells at boot.

use core::future::Future;
use core::pin::Pin;
use core::task::{Context, Poll};

use crate::error::{Capacity, Error};
use crate::format::{Sizes, Template, REGIONS};
use crate::layers::decode_i16;
use crate::model::{Model, Workspace};
use crate::tasks::{
    fill_latent_rows, read_frame, to_encoder, Character, Encoder, FrameSink, FrameSource, Latents,
    Regions, Rollout, StepPart, TaskError,
};

/// Work units of one activation or state-update element (sigmoid, tanh,
/// `r ⊙ hc`, `H'`); a multiply-accumulate with 8-bit weights is one.
pub const UNITS_PER_ELEMENT: u32 = 16;

/// Work units of one Gaussian draw of the seeded sampler
/// (`docs/SAMPLER.md`: three SplitMix64 words, about 150 Cortex-M4
/// instructions).
pub const UNITS_PER_DRAW: u32 = 150;

/// Which of MODEL.md's tasks a [`Playback`] runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Task {
    /// `B_s = MLP2(z_s)`, then as retargeting.
    Generate,
    /// G-GRU1 → ST-GCN3 → G-GRU2 with given `B_s`.
    Retarget,
    /// ST-GCN3 on a given B motion, then G-GRU2.
    Adapt,
}

/// The [`FrameSource`] of a generation or a retargeting: none.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct NoSource;

impl FrameSource for NoSource {
    fn frames(&self) -> u32 {
        0
    }
    fn read(&mut self, _t: u32, _out: &mut [i16]) {}
}

/// Frame `t` of both characters: `J · 3` positions each at the model's
/// `pos_frac` (the layout of [`FrameSink::frame`]).
///
/// Both are present except in an adaptation whose B motion and template
/// have different lengths: there the playback has `max` of the two frame
/// counts and the character without a frame `t` has an empty slice (the
/// whole-clip [`Model::adapt`] emits B's given frames and the template's
/// number of A's).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Frame<'f> {
    /// The frame index.
    pub t: u32,
    /// B's frame `t` (G-GRU1's, or the given motion's in adaptation).
    pub b: &'f [i16],
    /// A's frame `t` (G-GRU2's).
    pub a: &'f [i16],
}

/// Where a [`Playback`] is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Stage {
    /// MLP2 (generation).
    Mlp2,
    /// `B_s` to the sink (retargeting), the encoder, B's `X`.
    Begin,
    /// `z_B` into B's `H`, one joint per slice, before the first pass.
    LatentB1(u16),
    /// Part of G-GRU1's step `t`, first pass.
    StepB1(u32, StepPart),
    /// B's frame `t` (first pass) into encoder block `.1`.
    Encode(u32, u8),
    /// Adaptation: B's given frame `t`, then into the encoder.
    ReadB1(u32),
    /// One output of the encoder's end-of-clip flush.
    Flush,
    /// That output into encoder block `.0`.
    FlushFeed(u8),
    /// `c_B`; A's `X`; B's `X` again.
    Condition,
    /// `z_A` into A's `H`, one joint per slice.
    LatentA(u16),
    /// `z_B` into B's `H` again, one joint per slice.
    LatentB2(u16),
    /// Started; the next call begins frame `done`.
    Ready,
    /// Part of G-GRU1's step for frame `done`, second pass.
    StepB(StepPart),
    /// Adaptation: B's given frame `done`.
    ReadB,
    /// Part of G-GRU2's step for frame `done`.
    StepA(StepPart),
    /// Every frame returned.
    Done,
}

impl Stage {
    /// Whether this is start-up work.
    fn starting(self) -> bool {
        !matches!(
            self,
            Stage::Ready | Stage::StepB(_) | Stage::ReadB | Stage::StepA(_) | Stage::Done
        )
    }
}

/// A task in progress: the model, the caller's workspace (borrowed for the
/// whole playback) and where the work stands. See the [module
/// documentation](self).
///
/// `S` is the B motion of an adaptation ([`NoSource`] otherwise).
pub struct Playback<'p, const N16: usize, const N32: usize, S: FrameSource = NoSource> {
    model: &'p Model<'p, N16, N32>,
    ws: &'p mut Workspace<N16, N32>,
    tpl: Template<'p>,
    task: Task,
    latents: Latents<'p>,
    source: S,
    bones_frac: u8,
    bones_known: bool,
    enc: Encoder<'p, 'p, N16, N32>,
    stage: Stage,
    frames_a: u32,
    frames_b: u32,
    /// Frames completed (the frame in progress is `done`).
    done: u32,
    /// Work units the last call ran.
    last: u32,
}

impl<const N16: usize, const N32: usize, S: FrameSource> core::fmt::Debug
    for Playback<'_, N16, N32, S>
{
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Playback")
            .field("task", &self.task)
            .field("template", &self.tpl.name)
            .field("stage", &self.stage)
            .field("frames", &self.frames())
            .field("done", &self.done)
            .finish_non_exhaustive()
    }
}

impl<'a, const N16: usize, const N32: usize> Model<'a, N16, N32> {
    /// Whether a `Workspace<N16, N32>` holds a [`Playback`] of this model
    /// ([`Sizes::playback_i16`], [`Sizes::playback_i32`]), as the load-time
    /// error a firmware checks at boot: `Error::Capacity { what:
    /// WorkspaceI16 / WorkspaceI32, .. }`. (Both shipped models need no
    /// more than their whole-clip tasks, which [`Model::from_blob`] checked.)
    pub fn check_playback(&self) -> Result<(), Error> {
        match playback_capacity(&self.sizes, N16, N32) {
            Some((what, needed, capacity)) => Err(Error::Capacity {
                what,
                needed,
                capacity,
            }),
            None => Ok(()),
        }
    }
}

/// The first capacity a playback of `s` exceeds.
fn playback_capacity(s: &Sizes, n16: usize, n32: usize) -> Option<(Capacity, u32, u32)> {
    let u = |v: usize| u32::try_from(v).unwrap_or(u32::MAX);
    if s.playback_i16() > n16 {
        Some((Capacity::WorkspaceI16, u(s.playback_i16()), u(n16)))
    } else if s.playback_i32() > n32 {
        Some((Capacity::WorkspaceI32, u(s.playback_i32()), u(n32)))
    } else {
        None
    }
}

/// Offset of region `i` of [`Sizes::regions_i16`].
fn offset(s: &Sizes, i: usize) -> usize {
    s.regions_i16().iter().take(i.min(REGIONS)).sum()
}

impl<'p, const N16: usize, const N32: usize> Playback<'p, N16, N32, NoSource> {
    /// Generation on template `template`: `B_s = MLP2(z_s)`, then as
    /// [`Playback::retarget`] (the inputs of [`Model::generate`]).
    pub fn generate(
        model: &'p Model<'p, N16, N32>,
        ws: &'p mut Workspace<N16, N32>,
        template: usize,
        latents: Latents<'p>,
    ) -> Result<Self, TaskError> {
        Self::new(model, ws, template, Task::Generate, latents, NoSource)
    }

    /// Retargeting with bone scales `b_s` (`J − 1` values with `frac`
    /// fraction bits; the inputs of [`Model::retarget`]).
    pub fn retarget(
        model: &'p Model<'p, N16, N32>,
        ws: &'p mut Workspace<N16, N32>,
        template: usize,
        b_s: &[i16],
        frac: u8,
        latents: Latents<'p>,
    ) -> Result<Self, TaskError> {
        model.template_checked(template)?;
        model.bones_checked(b_s)?;
        let mut p = Self::new(model, ws, template, Task::Retarget, latents, NoSource)?;
        let sz = model.sizes;
        let mut r = Regions::new(&mut p.ws.w16, &mut p.ws.w32, &sz);
        for (d, &v) in r.mlp.iter_mut().zip(b_s) {
            *d = v;
        }
        model.set_scales(&mut r, b_s, frac);
        p.bones_frac = frac;
        p.bones_known = true;
        Ok(p)
    }
}

impl<'p, const N16: usize, const N32: usize, S: FrameSource> Playback<'p, N16, N32, S> {
    /// Adaptation of A to the B motion `source` (the inputs of
    /// [`Model::adapt`]; `source` can be `&mut` your source).
    pub fn adapt(
        model: &'p Model<'p, N16, N32>,
        ws: &'p mut Workspace<N16, N32>,
        template: usize,
        source: S,
        latents: Latents<'p>,
    ) -> Result<Self, TaskError> {
        model.template_checked(template)?;
        if source.frames() == 0 {
            return Err(TaskError::NoFrames);
        }
        Self::new(model, ws, template, Task::Adapt, latents, source)
    }

    fn new(
        model: &'p Model<'p, N16, N32>,
        ws: &'p mut Workspace<N16, N32>,
        template: usize,
        task: Task,
        latents: Latents<'p>,
        source: S,
    ) -> Result<Self, TaskError> {
        let tpl = *model.template_checked(template)?;
        if let Some((what, needed, capacity)) = playback_capacity(&model.sizes, N16, N32) {
            return Err(TaskError::Workspace {
                what,
                needed,
                capacity,
            });
        }
        let frames_b = match task {
            Task::Adapt => source.frames(),
            _ => tpl.frames,
        };
        Ok(Self {
            model,
            ws,
            tpl,
            task,
            latents,
            source,
            bones_frac: 0,
            bones_known: false,
            enc: Encoder::idle(model),
            stage: match task {
                Task::Generate => Stage::Mlp2,
                _ => Stage::Begin,
            },
            frames_a: tpl.frames,
            frames_b,
            done: 0,
            last: 0,
        })
    }

    /// The task.
    pub fn task(&self) -> Task {
        self.task
    }

    /// Frames [`Playback::next`] returns: the template's (and, in an
    /// adaptation, the larger of that and the B motion's).
    pub fn frames(&self) -> u32 {
        self.frames_a.max(self.frames_b)
    }

    /// A's frames (the template's).
    pub fn frames_a(&self) -> u32 {
        self.frames_a
    }

    /// B's frames (the template's, or the B motion's in adaptation).
    pub fn frames_b(&self) -> u32 {
        self.frames_b
    }

    /// Frames returned so far (the index of the next one).
    pub fn position(&self) -> u32 {
        self.done
    }

    /// Whether the start-up work is done.
    pub fn is_started(&self) -> bool {
        !self.stage.starting()
    }

    /// Whether every frame was returned.
    pub fn is_finished(&self) -> bool {
        self.stage == Stage::Done
    }

    /// `B_s` (`J − 1` values) and its fraction bits: the given ones of a
    /// retargeting, MLP2's of a generation once computed (the first slice
    /// of the start-up); `None` in adaptation.
    pub fn bone_scales(&self) -> Option<(&[i16], u8)> {
        let sz = self.model.sizes;
        let at = offset(&sz, 9);
        self.bones_known
            .then(|| (self.words(at, sz.joints - 1), self.bones_frac))
    }

    /// `c_B` (`[J, d_c]`) and its fraction bits, once the start-up is done.
    pub fn condition(&self) -> Option<(&[i16], u8)> {
        let sz = self.model.sizes;
        let p = sz.regions_playback_i16();
        let at = sz.encoder_offset() + p[0] + p[1] + p[2] + p[3];
        self.is_started().then(|| {
            (
                self.words(at, sz.joints * sz.condition),
                self.model.tensors.ggru2.cond_frac,
            )
        })
    }

    fn words(&self, at: usize, n: usize) -> &[i16] {
        self.ws.w16.get(at..at + n).unwrap_or(&[])
    }

    /// Work units of the slices the last [`Playback::poll_start`],
    /// [`Playback::poll_next`] (or `start`, `next`, one poll of the `async`
    /// forms) ran: at most `max(budget, max_slice_units())`.
    pub fn last_units(&self) -> u32 {
        self.last
    }

    /// The largest slice's work units: a call with a smaller budget runs
    /// one slice.
    pub fn max_slice_units(&self) -> u32 {
        let ro1 = self.model.rollout(&self.model.tensors.ggru1, 1);
        let ro2 = self.model.rollout(&self.model.tensors.ggru2, 2);
        let mut m = self.mlp2_units().max(self.latent_row_units());
        for p in [
            StepPart::Adjacency,
            StepPart::Gates(0),
            StepPart::Head1(0),
            StepPart::Head2(0),
        ] {
            m = m.max(ro1.cost(p)).max(ro2.cost(p));
        }
        m.max(self.enc.cost_max()).max(self.condition_units())
    }

    fn draw_units(&self) -> u32 {
        match self.latents {
            Latents::Seeded(_) => UNITS_PER_DRAW,
            _ => 1,
        }
    }

    fn mlp2_units(&self) -> u32 {
        let sz = self.model.sizes;
        let l = &self.model.tensors.mlp2.layers;
        // One input row per layer: each weight row is widened for a single
        // dot product, about four instructions per multiply-accumulate.
        let macs: u32 = l
            .iter()
            .map(|l| 4 * u32::from(l.bits / 8).max(1) * u32::from(l.inputs) * u32::from(l.outputs))
            .sum();
        sz.skeleton_latent as u32 * self.draw_units() + macs
    }

    fn latent_row_units(&self) -> u32 {
        self.model.sizes.hidden as u32 * self.draw_units()
    }

    fn condition_units(&self) -> u32 {
        let sz = self.model.sizes;
        // The mean: an i64 division per value.
        (sz.joints * (100 * sz.condition + 2 * sz.x_width())) as u32
    }

    /// Work units of the current stage's slice.
    fn cost(&self) -> u32 {
        let sz = self.model.sizes;
        let (j, j3) = (sz.joints as u32, 3 * sz.joints as u32);
        let ro1 = || self.model.rollout(&self.model.tensors.ggru1, 1);
        match self.stage {
            Stage::Mlp2 => self.mlp2_units(),
            Stage::Begin => 16 * j * j + 10 * j,
            Stage::LatentB1(_) | Stage::LatentA(_) | Stage::LatentB2(_) => self.latent_row_units(),
            Stage::StepB1(_, p) | Stage::StepB(p) => ro1().cost(p),
            Stage::StepA(p) => self.model.rollout(&self.model.tensors.ggru2, 2).cost(p),
            Stage::Encode(_, b) | Stage::FlushFeed(b) => self.enc.cost(usize::from(b)),
            Stage::Flush => self.enc.cost_max(),
            Stage::ReadB1(_) => j3,
            Stage::Condition => self.condition_units(),
            Stage::ReadB => j3,
            Stage::Ready | Stage::Done => 0,
        }
    }

    /// Runs start-up slices while they fit in `budget` work units (at least
    /// one); `Ready` once the start-up is done (at once if it already was).
    /// `sink` gets what the whole-clip task emits before A's first frame
    /// ([module documentation](self)); pass the same sink to every call
    /// (or [`crate::tasks::Discard`]).
    pub fn poll_start(&mut self, budget: u32, sink: &mut impl FrameSink) -> Poll<()> {
        let mut spent = 0u32;
        self.last = 0;
        while self.stage.starting() {
            let cost = self.cost();
            if spent > 0 && spent.saturating_add(cost) > budget {
                return Poll::Pending;
            }
            self.start_slice(sink);
            spent = spent.saturating_add(cost);
            self.last = spent;
        }
        Poll::Ready(())
    }

    /// The whole start-up in one call (no bound on its time).
    pub fn start(&mut self, sink: &mut impl FrameSink) {
        while self.poll_start(u32::MAX, sink).is_pending() {}
    }

    /// Runs slices of the next frame while they fit in `budget` work units
    /// (at least one); `Ready` with the frame when it is complete.
    ///
    /// Errors: [`TaskError::NotStarted`] before the start-up is done,
    /// [`TaskError::Finished`] after the last frame.
    pub fn poll_next(&mut self, budget: u32) -> Result<Poll<Frame<'_>>, TaskError> {
        Ok(if self.advance(budget)? {
            Poll::Ready(self.frame())
        } else {
            Poll::Pending
        })
    }

    /// The next frame in one call (one G-GRU1 and one G-GRU2 step).
    ///
    /// Errors: [`TaskError::NotStarted`] before [`Playback::start`],
    /// [`TaskError::Finished`] after the last frame.
    // Not `Iterator::next`: the frame borrows the workspace (a lending
    // iterator), and the errors say why there is none.
    #[allow(clippy::should_implement_trait)]
    pub fn next(&mut self) -> Result<Frame<'_>, TaskError> {
        while !self.advance(u32::MAX)? {}
        Ok(self.frame())
    }

    /// [`Playback::poll_start`] with `budget` until done, yielding to the
    /// executor between calls ([`yield_now`]).
    pub async fn start_async(&mut self, budget: u32, sink: &mut impl FrameSink) {
        while self.poll_start(budget, sink).is_pending() {
            yield_now().await;
        }
    }

    /// [`Playback::poll_next`] with `budget` until the frame is complete,
    /// yielding to the executor between calls ([`yield_now`]).
    pub async fn next_async(&mut self, budget: u32) -> Result<Frame<'_>, TaskError> {
        while !self.advance(budget)? {
            yield_now().await;
        }
        Ok(self.frame())
    }

    /// The last completed frame.
    fn frame(&self) -> Frame<'_> {
        let sz = self.model.sizes;
        let t = self.done.saturating_sub(1);
        let j3 = 3 * sz.joints;
        let p = sz.regions_playback_i16();
        let b = if t < self.frames_b {
            self.words(offset(&sz, 8), j3)
        } else {
            &[]
        };
        let a = if t < self.frames_a {
            self.words(sz.encoder_offset() + p[0] + p[1] + p[2], j3)
        } else {
            &[]
        };
        Frame { t, b, a }
    }

    /// Slices of frame `done` within `budget`; `true` when it is complete.
    fn advance(&mut self, budget: u32) -> Result<bool, TaskError> {
        match self.stage {
            Stage::Done => {
                return Err(TaskError::Finished {
                    frames: self.frames(),
                })
            }
            Stage::Ready => self.stage = self.first_of_frame(),
            s if s.starting() => return Err(TaskError::NotStarted),
            _ => {}
        }
        let mut spent = 0u32;
        self.last = 0;
        loop {
            let cost = self.cost();
            if spent > 0 && spent.saturating_add(cost) > budget {
                return Ok(false);
            }
            spent = spent.saturating_add(cost);
            self.last = spent;
            if self.frame_slice() {
                self.done += 1;
                self.stage = if self.done < self.frames() {
                    Stage::Ready
                } else {
                    Stage::Done
                };
                return Ok(true);
            }
        }
    }

    fn first_of_frame(&self) -> Stage {
        if self.done >= self.frames_b {
            Stage::StepA(StepPart::Adjacency)
        } else if self.task == Task::Adapt {
            Stage::ReadB
        } else {
            Stage::StepB(StepPart::Adjacency)
        }
    }

    /// After B's part of frame `done`: A's, or `None` (the frame is done).
    fn after_b(&self) -> Option<Stage> {
        (self.done < self.frames_a).then_some(Stage::StepA(StepPart::Adjacency))
    }

    /// One slice of the current frame; `true` when it completed the frame.
    fn frame_slice(&mut self) -> bool {
        let m = self.model;
        let sz = m.sizes;
        let t = self.done;
        let mut r = Regions::playback(&mut self.ws.w16, &mut self.ws.w32, &sz);
        let next = match self.stage {
            Stage::StepB(part) => {
                let g = &m.tensors.ggru1;
                let ro = m.rollout(g, 1);
                step_part(&ro, &mut r, g.adjacency.values, part);
                match ro.after(part) {
                    Some(p) => Some(Stage::StepB(p)),
                    None => {
                        ro.emit(&mut r, self.tpl.q_b, t as usize);
                        self.after_b()
                    }
                }
            }
            Stage::ReadB => {
                read_frame(&mut r, &mut self.source, t);
                self.after_b()
            }
            Stage::StepA(part) => {
                let g = &m.tensors.ggru2;
                let ro = m.rollout(g, 2);
                r.swap_a();
                step_part(&ro, &mut r, g.adjacency.values, part);
                match ro.after(part) {
                    Some(p) => Some(Stage::StepA(p)),
                    None => {
                        ro.emit(&mut r, self.tpl.q_a, t as usize);
                        None
                    }
                }
            }
            // Not frame work (the caller checked).
            _ => None,
        };
        match next {
            Some(s) => {
                self.stage = s;
                false
            }
            None => true,
        }
    }

    /// One slice of the start-up.
    fn start_slice(&mut self, sink: &mut impl FrameSink) {
        let m = self.model;
        let sz = m.sizes;
        let j3 = 3 * sz.joints;
        let bones = sz.joints - 1;
        let layout = m.layout();
        let last_row = u16::try_from(sz.joints - 1).unwrap_or(0);
        if let Stage::Condition = self.stage {
            self.condition_slice(sink);
            return;
        }
        if let Stage::LatentA(row) = self.stage {
            let mut r = Regions::playback(&mut self.ws.w16, &mut self.ws.w32, &sz);
            r.swap_a();
            let j0 = usize::from(row);
            fill_latent_rows(r.h, &self.latents, &layout, 2, j0, j0 + 1);
            self.stage = if row < last_row {
                Stage::LatentA(row + 1)
            } else if self.task == Task::Adapt {
                Stage::Ready
            } else {
                Stage::LatentB2(0)
            };
            return;
        }
        let mut r = Regions::new(&mut self.ws.w16, &mut self.ws.w32, &sz);
        self.stage = match self.stage {
            Stage::Mlp2 => {
                let frac = m.mlp2(&mut r, &self.latents);
                let (mlp, s) = (&mut *r.mlp, &*r.s);
                for (d, &v) in mlp.iter_mut().zip(s.iter().skip(1)).take(bones) {
                    *d = v;
                }
                sink.bone_scales(r.mlp.get(..bones).unwrap_or(&[]), frac);
                m.scales_to_cond(&mut r, frac);
                self.bones_frac = frac;
                self.bones_known = true;
                Stage::Begin
            }
            Stage::Begin => {
                if self.task == Task::Retarget {
                    sink.bone_scales(r.mlp.get(..bones).unwrap_or(&[]), self.bones_frac);
                }
                self.enc.begin(&mut r);
                if self.task == Task::Adapt {
                    Stage::ReadB1(0)
                } else {
                    m.init_b_x(&mut r, &self.tpl);
                    Stage::LatentB1(0)
                }
            }
            Stage::LatentB1(row) => {
                let j0 = usize::from(row);
                fill_latent_rows(r.h, &self.latents, &layout, 1, j0, j0 + 1);
                if row < last_row {
                    Stage::LatentB1(row + 1)
                } else {
                    Stage::StepB1(0, StepPart::Adjacency)
                }
            }
            Stage::StepB1(t, part) => {
                let g = &m.tensors.ggru1;
                let ro = m.rollout(g, 1);
                step_part(&ro, &mut r, g.adjacency.values, part);
                match ro.after(part) {
                    Some(p) => Stage::StepB1(t, p),
                    None => {
                        ro.emit(&mut r, self.tpl.q_b, t as usize);
                        sink.frame(Character::B, t, r.frame.get(..j3).unwrap_or(&[]));
                        to_encoder(&mut r, j3);
                        Stage::Encode(t, 0)
                    }
                }
            }
            Stage::Encode(t, b) => match self.enc.feed_one(&mut r, usize::from(b)) {
                Some(next) => Stage::Encode(t, u8::try_from(next).unwrap_or(u8::MAX)),
                None => {
                    // The frame has gone as far as it goes; the next one.
                    sink.encoded(t);
                    match self.task {
                        _ if t + 1 >= self.frames_b => Stage::Flush,
                        Task::Adapt => Stage::ReadB1(t + 1),
                        _ => Stage::StepB1(t + 1, StepPart::Adjacency),
                    }
                }
            },
            Stage::ReadB1(t) => {
                read_frame(&mut r, &mut self.source, t);
                sink.frame(Character::B, t, r.frame.get(..j3).unwrap_or(&[]));
                to_encoder(&mut r, j3);
                Stage::Encode(t, 0)
            }
            Stage::Flush => match self.enc.flush_output(&mut r) {
                Some(next) => Stage::FlushFeed(u8::try_from(next).unwrap_or(u8::MAX)),
                None => Stage::Condition,
            },
            Stage::FlushFeed(b) => match self.enc.feed_one(&mut r, usize::from(b)) {
                Some(next) => Stage::FlushFeed(u8::try_from(next).unwrap_or(u8::MAX)),
                None => Stage::Flush,
            },
            Stage::LatentB2(row) => {
                // H is a region before the encoder's: the same in both layouts.
                let j0 = usize::from(row);
                fill_latent_rows(r.h, &self.latents, &layout, 1, j0, j0 + 1);
                if row < last_row {
                    Stage::LatentB2(row + 1)
                } else {
                    Stage::Ready
                }
            }
            s => s,
        };
    }

    /// `c_B` from the encoder; the playback regions: `c_B` kept, A's `X`
    /// (as [`Model::adapt`]'s G-GRU2 starts from it), B's `X` again.
    fn condition_slice(&mut self, sink: &mut impl FrameSink) {
        let m = self.model;
        let sz = m.sizes;
        let jc = sz.joints * sz.condition;
        {
            let mut r = Regions::new(&mut self.ws.w16, &mut self.ws.w32, &sz);
            self.enc.mean(&mut r);
        }
        let mut r = Regions::playback(&mut self.ws.w16, &mut self.ws.w32, &sz);
        for ((c, a), &v) in r
            .cond
            .iter_mut()
            .zip(r.x2.iter_mut())
            .zip(r.x.iter())
            .take(jc)
        {
            *c = v;
            *a = v;
        }
        sink.condition(r.cond.get(..jc).unwrap_or(&[]), m.tensors.ggru2.cond_frac);
        r.swap_a();
        m.init_a_x(&mut r, &self.tpl);
        r.swap_a();
        if self.task != Task::Adapt {
            m.init_b_x(&mut r, &self.tpl);
        }
        self.stage = Stage::LatentA(0);
    }
}

/// Part `part` of a step of the rollout `ro` on `r`; before `A·H`, the
/// G-GRU's adjacency `adj` is decoded (the two G-GRUs share that region).
fn step_part(ro: &Rollout<'_, '_>, r: &mut Regions<'_>, adj: &[u8], part: StepPart) {
    if part == StepPart::Adjacency {
        decode_i16(adj, r.adj);
    }
    ro.part(r, part);
}

/// A future that is pending once, waking its task, then ready: the yield
/// point of [`Playback::start_async`] and [`Playback::next_async`]. Works
/// with any executor (embassy's re-polls a task that woke itself), and
/// needs none in this crate.
#[derive(Clone, Copy, Debug, Default)]
#[must_use = "a future does nothing unless awaited"]
pub struct YieldNow {
    yielded: bool,
}

/// Gives the executor one chance to run something else.
pub fn yield_now() -> YieldNow {
    YieldNow { yielded: false }
}

impl Future for YieldNow {
    type Output = ();

    fn poll(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<()> {
        if self.yielded {
            Poll::Ready(())
        } else {
            self.yielded = true;
            cx.waker().wake_by_ref();
            Poll::Pending
        }
    }
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;
    use crate::digest::Digest;
    use crate::tasks::tests::blob_with;
    use crate::tasks::Discard;
    use std::vec::Vec;

    const N16: usize = 4096;
    const N32: usize = 64;

    /// Everything a task emits, in the order of the sink.
    #[derive(Default, PartialEq, Debug)]
    struct Rec {
        a: Vec<(u32, Vec<i16>)>,
        b: Vec<(u32, Vec<i16>)>,
        b_s: Vec<i16>,
        c_b: Vec<i16>,
    }

    impl FrameSink for Rec {
        fn frame(&mut self, who: Character, t: u32, f: &[i16]) {
            match who {
                Character::A => self.a.push((t, f.to_vec())),
                Character::B => self.b.push((t, f.to_vec())),
            }
        }
        fn bone_scales(&mut self, b_s: &[i16], _frac: u8) {
            self.b_s = b_s.to_vec();
        }
        fn condition(&mut self, c_b: &[i16], _frac: u8) {
            self.c_b = c_b.to_vec();
        }
    }

    struct Src(u32);
    impl FrameSource for Src {
        fn frames(&self) -> u32 {
            self.0
        }
        fn read(&mut self, t: u32, out: &mut [i16]) {
            out.iter_mut().for_each(|v| *v = t as i16 * 3);
        }
    }

    /// Start with `start_sink`, then every frame into `rec` (B and A).
    fn drain<S: FrameSource>(
        mut p: Playback<'_, N16, N32, S>,
        budget: Option<u32>,
    ) -> (Rec, Rec, Digest) {
        let mut first = Rec::default();
        let mut digest = Digest::new();
        struct Both<'x>(&'x mut Rec, &'x mut Digest);
        impl FrameSink for Both<'_> {
            fn frame(&mut self, w: Character, t: u32, f: &[i16]) {
                self.0.frame(w, t, f);
                self.1.frame(w, t, f);
            }
            fn bone_scales(&mut self, b: &[i16], fr: u8) {
                self.0.bone_scales(b, fr);
                self.1.bone_scales(b, fr);
            }
            fn condition(&mut self, c: &[i16], fr: u8) {
                self.0.condition(c, fr);
                self.1.condition(c, fr);
            }
        }
        assert_eq!(p.next().map(|_| ()), Err(TaskError::NotStarted));
        match budget {
            None => p.start(&mut Both(&mut first, &mut digest)),
            Some(b) => {
                while p
                    .poll_start(b, &mut Both(&mut first, &mut digest))
                    .is_pending()
                {}
            }
        }
        let mut rec = Rec::default();
        if let Some((b_s, _)) = p.bone_scales() {
            rec.b_s = b_s.to_vec();
        }
        rec.c_b = p.condition().unwrap().0.to_vec();
        for _ in 0..p.frames() {
            let f = match budget {
                None => p.next().unwrap(),
                Some(b) => loop {
                    if let Poll::Ready(f) = p.poll_next(b).unwrap() {
                        break f;
                    }
                },
            };
            if !f.b.is_empty() {
                rec.b.push((f.t, f.b.to_vec()));
            }
            if !f.a.is_empty() {
                rec.a.push((f.t, f.a.to_vec()));
                digest.frame(Character::A, f.t, f.a);
            }
        }
        assert!(p.is_finished());
        let frames = p.frames();
        assert_eq!(p.next().map(|_| ()), Err(TaskError::Finished { frames }));
        (first, rec, digest)
    }

    #[test]
    fn same_as_the_whole_clip_tasks_on_a_tiny_blob() {
        let blob = blob_with(4);
        let model = Model::<N16, N32>::from_blob(&blob).unwrap();
        model.check_playback().unwrap();
        let b_s = [1 << 13, 3 << 12];
        for budget in [None, Some(0), Some(100), Some(u32::MAX)] {
            for latents in [Latents::Zero, Latents::Seeded(5)] {
                let (mut ws, mut ws2) = (Workspace::new(), Workspace::new());
                let mut whole = Rec::default();
                let mut d = Digest::new();
                model.generate(&mut ws2, 0, latents, &mut whole).unwrap();
                model.generate(&mut ws2, 0, latents, &mut d).unwrap();
                let p = Playback::generate(&model, &mut ws, 0, latents).unwrap();
                let (first, rec, digest) = drain(p, budget);
                assert_eq!(whole.b, first.b);
                assert_eq!(whole, rec);
                assert_eq!(first.c_b, rec.c_b);
                assert_eq!(d, digest);

                let mut whole = Rec::default();
                model
                    .retarget(&mut ws2, 0, &b_s, 13, latents, &mut whole)
                    .unwrap();
                let p = Playback::retarget(&model, &mut ws, 0, &b_s, 13, latents).unwrap();
                let (_, rec, _) = drain(p, budget);
                assert_eq!(whole, rec);

                for n in [1, 4, 7, 9] {
                    let mut whole = Rec::default();
                    model
                        .adapt(&mut ws2, 0, &mut Src(n), latents, &mut whole)
                        .unwrap();
                    let mut src = Src(n);
                    let p = Playback::adapt(&model, &mut ws, 0, &mut src, latents).unwrap();
                    assert_eq!(p.frames(), n.max(7));
                    let (first, rec, _) = drain(p, budget);
                    assert_eq!(whole.b, first.b);
                    assert_eq!(whole, rec, "adapt, {n} frames");
                }
            }
        }
    }

    #[test]
    fn bad_inputs_are_errors() {
        let blob = blob_with(4);
        let model = Model::<N16, N32>::from_blob(&blob).unwrap();
        let mut ws = Workspace::new();
        assert_eq!(
            Playback::generate(&model, &mut ws, 1, Latents::Zero).map(|_| ()),
            Err(TaskError::NoTemplate { index: 1, count: 1 })
        );
        assert_eq!(
            Playback::retarget(&model, &mut ws, 0, &[1], 12, Latents::Zero).map(|_| ()),
            Err(TaskError::BoneScales {
                expected: 2,
                got: 1
            })
        );
        assert_eq!(
            Playback::retarget(&model, &mut ws, 3, &[1], 12, Latents::Zero).map(|_| ()),
            Err(TaskError::NoTemplate { index: 3, count: 1 })
        );
        assert_eq!(
            Playback::adapt(&model, &mut ws, 0, Src(0), Latents::Zero).map(|_| ()),
            Err(TaskError::NoFrames)
        );
        let mut p = Playback::generate(&model, &mut ws, 0, Latents::Zero).unwrap();
        assert_eq!(p.bone_scales(), None);
        assert_eq!(p.condition(), None);
        assert_eq!(p.next().map(|_| ()), Err(TaskError::NotStarted));
        // Part of the start-up is still not started.
        assert!(p.poll_start(0, &mut Discard).is_pending());
        assert!(p.bone_scales().is_some());
        assert_eq!(p.poll_next(0).map(|_| ()), Err(TaskError::NotStarted));
        p.start(&mut Discard);
        assert!(p.is_started());
        // start again: nothing to do.
        assert!(p.poll_start(0, &mut Discard).is_ready());
        assert_eq!(p.position(), 0);
        while !p.is_finished() {
            p.next().unwrap();
        }
        assert_eq!(p.position(), 7);
        assert_eq!(
            p.poll_next(10).map(|_| ()),
            Err(TaskError::Finished { frames: 7 })
        );
    }

    #[test]
    fn a_too_small_workspace_is_an_error() {
        // d_h = 64: A's H and X do not fit in the encoder's regions.
        let blob = blob_with(64);
        let (config, _) = crate::format::parse(&blob).unwrap();
        let s = Sizes::of(&config);
        assert!(s.playback_i16() > s.workspace_i16());
        const W16: usize = Sizes::new(3, 64, 5, 2, 3, 2).workspace_i16();
        const P16: usize = Sizes::new(3, 64, 5, 2, 3, 2).playback_i16();
        assert_eq!((W16, P16), (s.workspace_i16(), s.playback_i16()));
        let model = Model::<W16, N32>::from_blob(&blob).unwrap();
        let needed = P16 as u32;
        assert_eq!(
            model.check_playback(),
            Err(Error::Capacity {
                what: Capacity::WorkspaceI16,
                needed,
                capacity: W16 as u32
            })
        );
        let mut ws = Workspace::new();
        assert_eq!(
            Playback::generate(&model, &mut ws, 0, Latents::Zero).map(|_| ()),
            Err(TaskError::Workspace {
                what: Capacity::WorkspaceI16,
                needed,
                capacity: W16 as u32
            })
        );
        // Sized with the const fn, it runs, with the whole-clip bits.
        let model = Model::<P16, N32>::from_blob(&blob).unwrap();
        let (mut ws, mut ws2) = (Workspace::new(), Workspace::new());
        let mut whole = Rec::default();
        model
            .generate(&mut ws2, 0, Latents::Seeded(9), &mut whole)
            .unwrap();
        let mut p = Playback::generate(&model, &mut ws, 0, Latents::Seeded(9)).unwrap();
        p.start(&mut Discard);
        for t in 0..7 {
            let f = p.next().unwrap();
            assert_eq!((f.t, f.a), (t, whole.a[t as usize].1.as_slice()));
            assert_eq!(f.b, whole.b[t as usize].1.as_slice());
        }
    }

    #[test]
    fn async_api_yields_between_slices() {
        use core::task::Waker;
        fn block_on<F: Future>(f: F) -> (F::Output, u32) {
            let mut f = core::pin::pin!(f);
            let mut cx = Context::from_waker(Waker::noop());
            let mut polls = 0;
            loop {
                polls += 1;
                if let Poll::Ready(v) = f.as_mut().poll(&mut cx) {
                    return (v, polls);
                }
            }
        }
        let blob = blob_with(4);
        let model = Model::<N16, N32>::from_blob(&blob).unwrap();
        let (mut ws, mut ws2) = (Workspace::new(), Workspace::new());
        let mut whole = Rec::default();
        model
            .generate(&mut ws2, 0, Latents::Seeded(2), &mut whole)
            .unwrap();
        let mut p = Playback::generate(&model, &mut ws, 0, Latents::Seeded(2)).unwrap();
        let mut first = Rec::default();
        let ((), polls) = block_on(p.start_async(0, &mut first));
        assert!(polls > 10, "{polls}");
        assert_eq!(first.b, whole.b);
        for t in 0..7usize {
            let (f, polls) = block_on(p.next_async(0));
            let f = f.unwrap();
            assert!(polls > 4);
            assert_eq!(f.a, whole.a[t].1.as_slice());
        }
        let (r, polls) = block_on(p.next_async(u32::MAX));
        assert_eq!(
            (r.map(|_| ()), polls),
            (Err(TaskError::Finished { frames: 7 }), 1)
        );
    }
}
