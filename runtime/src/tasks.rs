//! The three tasks of MODEL.md §5 in fixed point: G-GRU cell and rollout,
//! MLP2, the streaming ST-GCN3 encoder.
//!
//! # Numerics
//!
//! | value | format |
//! |---|---|
//! | `H` | Q3.12 ([`H_FRAC`]) |
//! | gate pre-activations | Q4.11 ([`GATE_FRAC`]): `lin_x(X)` and `lin_h'(A·H)` each requantized to Q4.11, summed with saturation |
//! | `r`, `u`, `c` | Q0.15 ([`sigmoid_q11`](crate::activation::sigmoid_q11), [`tanh_q11`](crate::activation::tanh_q11)) |
//! | `r ⊙ hc` | `round(r · hc / 2¹⁵)`, Q4.11 |
//! | `H'` | `round((8 · u · H + (2¹⁵ − u) · c) / 2¹⁸)`, Q3.12, `i64` intermediate |
//! | `X`, `Δ`, head, `A·H`, encoder activations | the blob's calibrated power-of-two formats |
//! | emitted frames | `q̂ᵗ + Δ` in the blob's `pos_frac` |
//! | `c_B` | `round(Σ_t y_t / n)` (half up, exact integer division) |
//!
//! Every rounding is the crate's round-half-up rule; every narrowing
//! saturates.
//!
//! # Accumulator widths (no overflow for any width the format allows)
//!
//! - `i8` layers: [`crate::kernels::parts::dot_w8`], `i32` partial sums of 256
//!   products (`< 2³¹`), widened to `i64`: exact for any `d_in`.
//! - `i16` layers: each product `≤ 2³⁰` in `i32`, summed in `i64`
//!   ([`crate::kernels::parts::dot_w16`]): exact for `d_in < 2³³` (the format
//!   allows 1024).
//! - The head's last layer by chunks of [`LINEAR_CHUNK`] inputs: each
//!   chunk's exact sum added into an `i64` per output
//!   ([`crate::layers::accumulate`]), one requantization at the end.
//! - `A·H`: products `≤ 2³⁰` summed in `i32` when a row's `Σ|a|` is below
//!   `2¹⁶`, else in `i64` ([`matmul_adjacency`]).
//! - BN1: `|x · mult + offset| ≤ 2¹⁵ · 2³¹ + 2³¹ < 2⁴⁷` in `i64`.
//! - `H'`: `|8 · u · H| + |(2¹⁵ − u) · c| ≤ 2³⁴` in `i64`.
//! - The mean's running sum is `i32` (saturating): `|y| ≤ 2¹⁵` per output
//!   frame, exact for up to 2¹⁶ encoder output frames (the last block sees
//!   `⌈T / 8⌉` with the paper's strides).
//!
//! Nothing here allocates or panics: the loader validated every length,
//! and every index goes through `get`.
//!
//! # Streaming
//!
//! Rollouts emit one frame per step to a [`FrameSink`]. The encoder keeps,
//! per block, a ring of the last `k_t` frames of its BN1 output, emits an
//! output frame as soon as its window is complete (and the rest, zero
//! padded, at the end), and the last block's outputs go into an `i32`
//! running sum. So RAM does not grow with `T`: in generation and
//! retargeting B's frames go straight from G-GRU1 into the encoder.

use crate::fixed::saturate_i16_i64;
use crate::format::{
    read_i16, GGru, Linear, Sizes, Template, GATE_FRAC, H_FRAC, LINEAR_CHUNK, MAX_BLOCKS, REGIONS,
};
use crate::kernels::{
    gate_sigmoid, gate_tanh, gru_update, gru_update_rows, linear_sums, linear_tail,
    matmul_adjacency,
};
use crate::layers::{accumulate, affine_relu, convert, decode_i16, finish, linear, linear_range};
use crate::model::{Model, Workspace};
use crate::sampler::LatentLayout;

/// Which character a frame belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Character {
    /// A, the one who adapts (G-GRU2).
    A,
    /// B, the one whose skeleton changes (G-GRU1, or the given motion).
    B,
}

/// Where a task's outputs go, as they are produced.
pub trait FrameSink {
    /// Frame `t` of character `who`: `J · 3` positions with the model's
    /// `pos_frac` fraction bits.
    fn frame(&mut self, who: Character, t: u32, frame: &[i16]);

    /// `B_s` (`J − 1` values with `frac` fraction bits), once, before B's
    /// frames (generation and retargeting).
    fn bone_scales(&mut self, _b_s: &[i16], _frac: u8) {}

    /// `c_B` (`[J, d_c]` with `frac` fraction bits), once, before A's
    /// frames.
    fn condition(&mut self, _c_b: &[i16], _frac: u8) {}

    /// B's frame `t` has entered the streaming encoder (after its
    /// [`FrameSink::frame`], before B's next step), in every task: lets a
    /// caller tell the G-GRU1 steps from the encoder's work (the firmware's
    /// instruction-count bench counts them apart).
    fn encoded(&mut self, _t: u32) {}
}

impl<F: FnMut(Character, u32, &[i16])> FrameSink for F {
    fn frame(&mut self, who: Character, t: u32, frame: &[i16]) {
        self(who, t, frame)
    }
}

/// A keyframed B motion for adaptation, read one frame at a time.
pub trait FrameSource {
    /// Number of frames (at least 1).
    fn frames(&self) -> u32;
    /// Writes frame `t` (`J · 3` positions at the model's `pos_frac`).
    fn read(&mut self, t: u32, out: &mut [i16]);
}

impl<S: FrameSource + ?Sized> FrameSource for &mut S {
    fn frames(&self) -> u32 {
        (**self).frames()
    }
    fn read(&mut self, t: u32, out: &mut [i16]) {
        (**self).read(t, out)
    }
}

/// A [`FrameSink`] that drops everything (for a
/// [`crate::playback::Playback::start`] whose caller only wants the frames
/// of `next`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Discard;

impl FrameSink for Discard {
    fn frame(&mut self, _who: Character, _t: u32, _frame: &[i16]) {}
}

/// The latents of a task.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Latents<'l> {
    /// All zero: the prior's mean motion.
    Zero,
    /// The sampler's latents of a seed (docs/SAMPLER.md), converted from
    /// Q16.16 with the rounding rule.
    Seeded(u64),
    /// Given: `z_s` `[d_z]` at MLP2's input format, `z_B`, `z_A` `[J, d_h]`
    /// in Q3.12. Missing entries count as 0.
    Given {
        /// `z_s`.
        z_s: &'l [i16],
        /// `z_B`.
        z_b: &'l [i16],
        /// `z_A`.
        z_a: &'l [i16],
    },
}

/// A bad task input (the only error after loading).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum TaskError {
    /// No template with this index.
    NoTemplate {
        /// The index.
        index: u32,
        /// How many there are.
        count: u32,
    },
    /// `B_s` has the wrong length.
    BoneScales {
        /// `J − 1`.
        expected: u32,
        /// Given.
        got: u32,
    },
    /// The adaptation input has no frames.
    NoFrames,
    /// The workspace is too small for a [`crate::playback::Playback`]
    /// (`Sizes::playback_i16`/`playback_i32`; the whole-clip tasks' need
    /// was checked at load time).
    Workspace {
        /// Which part of the workspace.
        what: crate::error::Capacity,
        /// Words needed.
        needed: u32,
        /// Words the `Workspace` type has.
        capacity: u32,
    },
    /// [`crate::playback::Playback::next`] before the start-up work was
    /// done ([`crate::playback::Playback::start`]).
    NotStarted,
    /// [`crate::playback::Playback::next`] after the last frame.
    Finished {
        /// Frames the playback had.
        frames: u32,
    },
}

impl core::fmt::Display for TaskError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match *self {
            TaskError::NoTemplate { index, count } => {
                write!(f, "no template {index}: the model has {count}")
            }
            TaskError::BoneScales { expected, got } => {
                write!(f, "B_s has {got} values, the model needs {expected}")
            }
            TaskError::NoFrames => write!(f, "the B motion has no frames"),
            TaskError::Workspace {
                what,
                needed,
                capacity,
            } => write!(
                f,
                "the playback needs {needed} {what}, the workspace has {capacity}"
            ),
            TaskError::NotStarted => {
                write!(
                    f,
                    "the playback's start-up work is not done: call start first"
                )
            }
            TaskError::Finished { frames } => {
                write!(f, "the playback is over: all {frames} frames were returned")
            }
        }
    }
}

impl core::error::Error for TaskError {}

/// The workspace cut into its regions (FORMAT.md, "Workspace").
///
/// In a [`crate::playback::Playback`] after its start-up, the encoder's
/// regions are replaced by A's `H`, `X`, frame and `c_B`
/// ([`Sizes::regions_playback_i16`]; empty otherwise), and
/// [`Regions::swap_a`] puts A's in the place of B's for G-GRU2's steps.
pub(crate) struct Regions<'w> {
    pub(crate) h: &'w mut [i16],
    pub(crate) g: &'w mut [i16],
    pub(crate) tiles: &'w mut [i16],
    pub(crate) x: &'w mut [i16],
    pub(crate) delta: &'w mut [i16],
    pub(crate) delta_acc: &'w mut [i16],
    pub(crate) adj: &'w mut [i16],
    pub(crate) scratch: &'w mut [i16],
    pub(crate) frame: &'w mut [i16],
    pub(crate) mlp: &'w mut [i16],
    pub(crate) s: &'w mut [i16],
    pub(crate) rings: &'w mut [i16],
    pub(crate) enc_frame: &'w mut [i16],
    pub(crate) cat: &'w mut [i16],
    pub(crate) window: &'w mut [i16],
    pub(crate) adj_n: &'w mut [i16],
    pub(crate) sum: &'w mut [i32],
    /// A's `H` (playback only).
    pub(crate) h2: &'w mut [i16],
    /// A's `X` (playback only).
    pub(crate) x2: &'w mut [i16],
    /// A's emitted frame (playback only).
    pub(crate) frame2: &'w mut [i16],
    /// `c_B`, `[J, d_c]` (playback only).
    pub(crate) cond: &'w mut [i16],
    /// The constant partial sums of the G-GRU input layers
    /// ([`Sizes::x_sums_i32`], `[3, J, d_h]`): on x86-64, in the `i32`
    /// words a workspace has beyond [`Sizes::workspace_i32`], when it has
    /// that many (empty otherwise, and in a playback).
    pub(crate) xsum: &'w mut [i32],
    /// Whether `xsum` holds the sums of the current `X` ([`Rollout::keep_x_sums`];
    /// cleared whenever `X` is set for a rollout).
    pub(crate) xsum_ready: bool,
}

/// Whether the whole-clip tasks keep the G-GRU input layers' constant
/// partial sums when the workspace has room for them ([`Sizes::x_sums_i32`]):
/// on x86-64 (hosts), where the input layers are a large share of a step's
/// time and RAM is plentiful. Other targets never compile that path.
const X_SUMS: bool = cfg!(target_arch = "x86_64");

pub(crate) fn take<'w, T>(rest: &mut &'w mut [T], n: usize) -> &'w mut [T] {
    let (head, tail) = split(core::mem::take(rest), n);
    *rest = tail;
    head
}

/// `s` split after `n` elements (all of `s` if it is shorter), with no
/// panic path.
pub(crate) fn split<T>(s: &mut [T], n: usize) -> (&mut [T], &mut [T]) {
    let n = n.min(s.len());
    s.split_at_mut_checked(n).unwrap_or_default()
}

/// `X`'s nine position columns of one joint: `q̂⁰`, `q̂^{T−1}` from the
/// template `q` (`[T, J, 3]` LE), `Δ = 0`.
fn position_columns(dst: &mut [i16], q: &[u8], frames: usize, joints: usize, joint: usize) {
    let last = frames.saturating_sub(1) * joints + joint;
    for (k, v) in dst.iter_mut().enumerate().take(9) {
        *v = match k {
            0..=2 => read_i16(q, joint * 3 + k),
            3..=5 => read_i16(q, last * 3 + k - 3),
            _ => 0,
        };
    }
}

impl<'w> Regions<'w> {
    /// The whole-clip regions (also a playback's during its start-up).
    pub(crate) fn new(w16: &'w mut [i16], w32: &'w mut [i32], s: &Sizes) -> Self {
        Self::cut(w16, w32, s, false)
    }

    /// A playback's regions after its start-up: the encoder's regions
    /// give way to [`Sizes::regions_playback_i16`].
    pub(crate) fn playback(w16: &'w mut [i16], w32: &'w mut [i32], s: &Sizes) -> Self {
        Self::cut(w16, w32, s, true)
    }

    fn cut(w16: &'w mut [i16], w32: &'w mut [i32], s: &Sizes, play: bool) -> Self {
        let r: [usize; REGIONS] = s.regions_i16();
        let p = s.regions_playback_i16();
        let mut rest = w16;
        let mut t = |i: usize| take(&mut rest, r[i]);
        let (h, g, tiles, scratch, x, delta, delta_acc, adj) =
            (t(0), t(1), t(2), t(3), t(4), t(5), t(6), t(7));
        let (frame, mlp, sv) = (t(8), t(9), t(10));
        let none = |_: usize| -> &'w mut [i16] { &mut [] };
        let (rings, enc_frame, cat, window, adj_n, h2, x2, frame2, cond) = if play {
            let mut t = |n: usize| take(&mut rest, n);
            let _pad = t(p[0]);
            let (h2, x2, frame2, cond) = (t(p[1]), t(p[2]), t(p[3]), t(p[4]));
            (
                none(0),
                none(0),
                none(0),
                none(0),
                none(0),
                h2,
                x2,
                frame2,
                cond,
            )
        } else {
            let mut t = |i: usize| take(&mut rest, r[i]);
            let (rings, enc_frame, cat, window, adj_n) = (t(11), t(12), t(13), t(14), t(15));
            (
                rings,
                enc_frame,
                cat,
                window,
                adj_n,
                none(0),
                none(0),
                none(0),
                none(0),
            )
        };
        let (sum, rest32) = split(w32, s.workspace_i32());
        let xsum = if X_SUMS && !play && rest32.len() >= s.x_sums_i32() {
            split(rest32, s.x_sums_i32()).0
        } else {
            &mut []
        };
        Self {
            h,
            g,
            tiles,
            x,
            delta,
            delta_acc,
            adj,
            scratch,
            frame,
            mlp,
            s: sv,
            rings,
            enc_frame,
            cat,
            window,
            adj_n,
            sum,
            h2,
            x2,
            frame2,
            cond,
            xsum,
            xsum_ready: false,
        }
    }

    /// A's `H`, `X` and frame in the place of B's (and back).
    pub(crate) fn swap_a(&mut self) {
        core::mem::swap(&mut self.h, &mut self.h2);
        core::mem::swap(&mut self.x, &mut self.x2);
        core::mem::swap(&mut self.frame, &mut self.frame2);
    }
}

/// Fills `h` (`[J, d_h]`, Q3.12) with latent `which` (1: z_B, 2: z_A).
fn fill_latent(h: &mut [i16], latents: &Latents<'_>, layout: &LatentLayout, which: u8) {
    fill_latent_rows(h, latents, layout, which, 0, layout.joints as usize);
}

/// Joints `j0 .. j1` of [`fill_latent`] (the rest of `h` untouched).
pub(crate) fn fill_latent_rows(
    h: &mut [i16],
    latents: &Latents<'_>,
    layout: &LatentLayout,
    which: u8,
    j0: usize,
    j1: usize,
) {
    let d = layout.hidden as usize;
    let (lo, hi) = (j0.saturating_mul(d), j1.saturating_mul(d).min(h.len()));
    let Some(h) = h.get_mut(lo..hi) else {
        return;
    };
    match *latents {
        Latents::Zero => h.iter_mut().for_each(|v| *v = 0),
        Latents::Seeded(seed) => {
            for (i, v) in (lo..).zip(h.iter_mut()) {
                let (j, c) = ((i / d.max(1)) as u32, (i % d.max(1)) as u32);
                let q16 = if which == 1 {
                    layout.z_b_q16(seed, j, c)
                } else {
                    layout.z_a_q16(seed, j, c)
                };
                *v = convert(q16, 16, H_FRAC);
            }
        }
        Latents::Given { z_b, z_a, .. } => {
            let src = if which == 1 { z_b } else { z_a };
            for (i, v) in (lo..).zip(h.iter_mut()) {
                *v = src.get(i).copied().unwrap_or(0);
            }
        }
    }
}

/// The parts of one G-GRU step, in order ([`Rollout::step`] runs them
/// all; [`crate::playback::Playback`] one or more per call).
///
/// With `n_c = ⌈d_h / LINEAR_CHUNK⌉` chunks: `A·H`; the gates and the
/// state update of chunk `c` (channels `16c .. 16c + 16` of every joint);
/// the head's first layer on chunk `c` of its outputs; its second layer on
/// chunk `c` with that chunk's contribution to `L_o`; `Δ`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum StepPart {
    /// `G = A · H`.
    Adjacency,
    /// `r`, `u`, `c` and `H'` of one chunk of channels.
    Gates(u16),
    /// `L_1`'s outputs of one chunk (into `G`'s buffer).
    Head1(u16),
    /// `L_2`'s outputs of one chunk and their `L_o` partial sums.
    Head2(u16),
    /// `Δ = L_o(·)` from the partial sums.
    Output,
}

/// One G-GRU, bound to the workspace for a rollout.
pub(crate) struct Rollout<'m, 'a> {
    g: &'m GGru<'a>,
    /// [`wide_adjacency_rows`] of `g`.
    wide: usize,
    j: usize,
    d: usize,
    d_in: usize,
    cond: usize,
    pos_frac: u8,
}

impl Rollout<'_, '_> {
    /// Chunks of [`LINEAR_CHUNK`] channels in `d_h`.
    pub(crate) fn chunks(&self) -> u16 {
        u16::try_from(self.d.div_ceil(LINEAR_CHUNK)).unwrap_or(u16::MAX)
    }

    /// The part after `p`, `None` after [`StepPart::Output`].
    pub(crate) fn after(&self, p: StepPart) -> Option<StepPart> {
        let last = self.chunks().saturating_sub(1);
        Some(match p {
            StepPart::Adjacency => StepPart::Gates(0),
            StepPart::Gates(c) if c < last => StepPart::Gates(c + 1),
            StepPart::Gates(_) => StepPart::Head1(0),
            StepPart::Head1(c) if c < last => StepPart::Head1(c + 1),
            StepPart::Head1(_) => StepPart::Head2(0),
            StepPart::Head2(c) if c < last => StepPart::Head2(c + 1),
            StepPart::Head2(_) => StepPart::Output,
            StepPart::Output => return None,
        })
    }

    /// The output channels `o0 .. o0 + n` of chunk `c` (`n = 0` past `d_h`).
    fn chunk(&self, c: u16) -> (usize, usize) {
        let o0 = usize::from(c) * LINEAR_CHUNK;
        (o0, LINEAR_CHUNK.min(self.d.saturating_sub(o0)))
    }

    /// Work units of a part ([`crate::playback`]'s cost model: one per
    /// multiply-accumulate, [`crate::playback::UNITS_PER_ELEMENT`] per
    /// activation or state update).
    pub(crate) fn cost(&self, p: StepPart) -> u32 {
        let (j, d, d_in) = (self.j, self.d, self.d_in);
        let g = self.g;
        let e = crate::playback::UNITS_PER_ELEMENT as usize;
        // A multiply-accumulate with 16-bit weights counts twice.
        let w = |l: &Linear<'_>| usize::from(l.bits / 8).max(1);
        let units = match p {
            // Calibrated on the Cortex-M4: about 1.25 instructions per
            // multiply-accumulate and 160 per (row, column) pair; a row
            // whose Σ|a| reaches 2¹⁶ takes the exact two-sum path
            // (`kernels::matmul_adjacency`), twice the multiply-accumulates.
            StepPart::Adjacency => j * j * (d + d / 4 + 160) + self.wide * j * d,
            StepPart::Gates(c) => {
                let n = self.chunk(c).1;
                let x: usize = g.x.iter().map(w).sum();
                let h: usize = g.h.iter().map(w).sum();
                j * n * (x * d_in + h * d) + 4 * e * j * n
            }
            StepPart::Head1(c) => w(&g.head[0]) * j * self.chunk(c).1 * d,
            StepPart::Head2(c) => {
                let n = self.chunk(c).1;
                w(&g.head[1]) * j * n * d + w(&g.head[2]) * 3 * j * n + e * j * n
            }
            // Δ's requantization from the i64 sums, the emitted frame.
            StepPart::Output => 3 * j * 170,
        };
        u32::try_from(units).unwrap_or(u32::MAX)
    }

    /// `X` for step 0: condition (already in `x`'s first columns is not
    /// assumed: `cond` is copied in), `q̂⁰`, `q̂^{T−1}`, `Δ = 0`.
    pub(crate) fn init_x(&self, r: &mut Regions<'_>, cond: &[i16], q: &[u8], frames: usize) {
        let (j, d_in, c) = (self.j, self.d_in, self.cond);
        r.xsum_ready = false;
        for jj in 0..j {
            let Some(row) = r.x.get_mut(jj * d_in..(jj + 1) * d_in) else {
                return;
            };
            let (conds, positions) = split(row, c);
            for (k, v) in conds.iter_mut().enumerate() {
                *v = cond.get(jj * c + k).copied().unwrap_or(0);
            }
            position_columns(positions, q, frames, j, jj);
        }
    }

    /// After `X` is set for this rollout: the partial sums of the input
    /// layers over `X`'s columns that stay the same for the whole rollout
    /// (condition, `q̂⁰`, `q̂^{T−1}`; only `Δ` changes from step to step)
    /// into `r.xsum`, where the workspace has room for them and every sum
    /// fits `i32`; [`Rollout::step`] then adds only the `Δ` columns
    /// ([`linear_tail`]), the same exact sums. Otherwise nothing is kept
    /// and the steps run the whole input layers.
    pub(crate) fn keep_x_sums(&self, r: &mut Regions<'_>) {
        let (jd, k0) = (self.j * self.d, self.cond + 6);
        r.xsum_ready = false;
        if !X_SUMS || r.xsum.len() < 3 * jd {
            return;
        }
        let mut ok = true;
        for (l, sums) in self.g.x.iter().zip(r.xsum.chunks_exact_mut(jd)) {
            ok &= linear_sums(l, r.x, self.j, k0, sums, r.scratch);
        }
        r.xsum_ready = ok;
    }

    /// One step: `H ← cell(X, H)`, `Δ ← head(H)`: every [`StepPart`] in
    /// order (the head's first layer in one call rather than by chunks).
    ///
    /// `G = A·H` is computed once; then, for [`LINEAR_CHUNK`] output
    /// channels of all joints at a time, the gates `r`, `u`, `c` of those
    /// channels go into four `[J, LINEAR_CHUNK]` tiles and `H` is updated
    /// in place (the update reads `H` only elementwise, and `G` already
    /// holds what the gates need of the old `H`). The head's first layer
    /// writes `G`'s buffer, by channel chunks (each output is its own exact
    /// sum, so the chunks give the bits of one call); its second runs by
    /// channel chunks too, each chunk's contribution to `Δ = L_o(·)` summed
    /// exactly in `i64`.
    fn step(&self, r: &mut Regions<'_>) {
        let mut p = Some(StepPart::Adjacency);
        while let Some(part) = p {
            if part == StepPart::Head1(0) {
                // All of L_1 in one call (what its chunks compute, with
                // less per-call work).
                linear(&self.g.head[0], r.h, self.j, true, r.g, r.scratch);
                p = Some(StepPart::Head2(0));
                continue;
            }
            if part == StepPart::Head2(0) && self.head2_wide(r) {
                p = Some(StepPart::Output);
                continue;
            }
            self.part(r, part);
            p = self.after(part);
        }
    }

    /// All of [`StepPart::Head2`] with as many channels per call as the
    /// tiles hold (all `GATE_TILES` of them as one `[J, n]` tile: 64
    /// channels instead of [`LINEAR_CHUNK`]), so that the per-call work of
    /// `L_2` (the 16-bit layers' input maxima among it) is done a quarter
    /// as often. The same integers as the parts: each output of `L_2` is
    /// its own exact sum, and the `L_o` partial sums are exact `i64`
    /// additions in any grouping. `false`, having done nothing, where the
    /// tiles hold fewer than two chunks' worth (the parts then run).
    fn head2_wide(&self, r: &mut Regions<'_>) -> bool {
        let (j, d) = (self.j, self.d);
        let per = r.tiles.len() / j.max(1) / LINEAR_CHUNK * LINEAR_CHUNK;
        if j == 0 || per < 2 * LINEAR_CHUNK {
            return false;
        }
        r.delta_acc.iter_mut().for_each(|v| *v = 0);
        let g = self.g;
        let mut o0 = 0;
        while o0 < d {
            let n = per.min(d - o0);
            let t = r.tiles.get_mut(..j * n).unwrap_or(&mut []);
            linear_range(&g.head[1], r.g, j, o0, n, true, t, n, r.scratch);
            accumulate(&g.head[2], t, j, o0, n, r.delta_acc, r.scratch);
            o0 += n;
        }
        true
    }

    /// One part of a step (see [`StepPart`]); the parts of one step must
    /// run in order, on the same regions.
    pub(crate) fn part(&self, r: &mut Regions<'_>, part: StepPart) {
        let g = self.g;
        let (j, d) = (self.j, self.d);
        let tile = j * LINEAR_CHUNK;
        match part {
            StepPart::Adjacency => {
                let shift = u32::from(g.adjacency.frac) + u32::from(H_FRAC) - u32::from(g.g_frac);
                // G = A · H, once per step.
                matmul_adjacency(r.adj, j, r.h, shift, r.g);
            }
            StepPart::Gates(c) => self.gates(r, c),
            StepPart::Head1(c) => {
                // L_1's outputs o0 .. o0 + n of every joint, into G's buffer.
                let (o0, n) = self.chunk(c);
                if n > 0 {
                    let out = r.g.get_mut(o0..).unwrap_or(&mut []);
                    linear_range(&g.head[0], r.h, j, o0, n, true, out, d, r.scratch);
                }
            }
            StepPart::Head2(c) => {
                // L_2 by chunks into t0, each chunk's L_o partial sums
                // accumulated.
                if c == 0 {
                    r.delta_acc.iter_mut().for_each(|v| *v = 0);
                }
                let (o0, n) = self.chunk(c);
                if n > 0 {
                    let (t0, _) = split(r.tiles, tile);
                    linear_range(&g.head[1], r.g, j, o0, n, true, t0, n, r.scratch);
                    accumulate(&g.head[2], t0, j, o0, n, r.delta_acc, r.scratch);
                }
            }
            StepPart::Output => finish(&g.head[2], r.delta_acc, j, false, r.delta),
        }
    }

    /// The gates and the state update of chunk `c`.
    fn gates(&self, r: &mut Regions<'_>, c: u16) {
        let g = self.g;
        let (j, d) = (self.j, self.d);
        let tile = j * LINEAR_CHUNK;
        let (t0, rest) = split(r.tiles, tile);
        let (t1, rest) = split(rest, tile);
        let (t2, t3) = split(rest, tile);
        let (o0, n) = self.chunk(c);
        if n > 0 {
            let jn = j * n;
            let lin = |l: &Linear<'_>, x: &[i16], out: &mut [i16], scratch: &mut [i16]| {
                linear_range(l, x, j, o0, n, false, out, n, scratch);
            };
            // The input layers: the whole of X, or only its Δ columns
            // after the kept partial sums of the others.
            let (k0, jd) = (self.cond + 6, j * d);
            let ready = X_SUMS && r.xsum_ready;
            let xsum: &[i32] = r.xsum;
            let lin_x = |i: usize, x: &[i16], out: &mut [i16], scratch: &mut [i16]| {
                let l = &g.x[i];
                let sums = if ready {
                    xsum.get(i * jd..(i + 1) * jd)
                } else {
                    None
                };
                match sums {
                    Some(sums) => linear_tail(l, sums, k0, x, j, o0, n, false, out, n, scratch),
                    None => lin(l, x, out, scratch),
                }
            };
            // r = σ(x_r(X) + h_r'(G)) → t0
            lin_x(0, r.x, t0, r.scratch);
            lin(&g.h[0], r.g, t1, r.scratch);
            gate_sigmoid(t0.get_mut(..jn).unwrap_or(&mut []), t1);
            // u = σ(x_u(X) + h_u'(G)) → t1
            lin_x(1, r.x, t1, r.scratch);
            lin(&g.h[1], r.g, t2, r.scratch);
            gate_sigmoid(t1.get_mut(..jn).unwrap_or(&mut []), t2);
            // c = tanh(x_c(X) + r ⊙ h_c'(G)) → t2
            lin(&g.h[2], r.g, t2, r.scratch);
            lin_x(2, r.x, t3, r.scratch);
            gate_tanh(t2.get_mut(..jn).unwrap_or(&mut []), t3, t0);
            // H' = u ⊙ H + (1 − u) ⊙ c, in place for these channels: in
            // one call on x86-64 (its AVX2 form takes all rows at once);
            // row by row elsewhere, where the one call measured 0.5 % more
            // estimated M4 cycles for the same integers.
            if cfg!(target_arch = "x86_64") {
                gru_update_rows(r.h, d, o0, n, t1, t2, j);
            } else {
                for (jj, (u_row, c_row)) in t1.chunks_exact(n).zip(t2.chunks_exact(n)).enumerate() {
                    let Some(h_row) = r.h.get_mut(jj * d + o0..jj * d + o0 + n) else {
                        break;
                    };
                    gru_update(h_row, u_row, c_row);
                }
            }
        }
    }

    /// After a step: the emitted frame `q̂ᵗ + Δ` into `frame`, and `Δ` into
    /// `X`.
    pub(crate) fn emit(&self, r: &mut Regions<'_>, q: &[u8], t: usize) {
        let (j, d_in, c) = (self.j, self.d_in, self.cond);
        for i in 0..3 * j {
            let dq = r.delta.get(i).copied().unwrap_or(0);
            let d = convert(i32::from(dq), self.g.delta_frac, self.pos_frac);
            if let Some(f) = r.frame.get_mut(i) {
                *f = read_i16(q, t * 3 * j + i).saturating_add(d);
            }
            if let Some(xv) = r.x.get_mut((i / 3) * d_in + c + 6 + i % 3) {
                *xv = dq;
            }
        }
    }
}

/// Frame `t` of a B motion into `r.frame`, zeroed first: a source that
/// leaves words unwritten gives zeros there, never values from an earlier
/// frame or task.
pub(crate) fn read_frame(r: &mut Regions<'_>, q_b: &mut impl FrameSource, t: u32) {
    r.frame.iter_mut().for_each(|v| *v = 0);
    q_b.read(t, r.frame);
}

/// The first `j3` words of `r.frame` (B's frame) into the encoder's input.
pub(crate) fn to_encoder(r: &mut Regions<'_>, j3: usize) {
    for (d, &s) in r.enc_frame.iter_mut().zip(r.frame.iter()).take(j3) {
        *d = s;
    }
}

/// Per-block counters of the streaming encoder.
#[derive(Clone, Copy, Debug, Default)]
struct BlockState {
    n_in: usize,
    n_out: usize,
}

/// The streaming ST-GCN3 over the workspace.
#[derive(Debug)]
pub(crate) struct Encoder<'m, 'a, const N16: usize, const N32: usize> {
    m: &'m Model<'a, N16, N32>,
    state: [BlockState; MAX_BLOCKS],
    count: u32,
    /// The first block [`Encoder::flush_one`] may still find work in.
    flushing: usize,
}

impl<'m, 'a, const N16: usize, const N32: usize> Encoder<'m, 'a, N16, N32> {
    fn new(m: &'m Model<'a, N16, N32>, r: &mut Regions<'_>) -> Self {
        let mut e = Self::idle(m);
        e.begin(r);
        e
    }

    /// An encoder that has not begun ([`Encoder::begin`]).
    pub(crate) fn idle(m: &'m Model<'a, N16, N32>) -> Self {
        Self {
            m,
            state: [BlockState::default(); MAX_BLOCKS],
            count: 0,
            flushing: 0,
        }
    }

    /// Decodes `A_n`, zeroes the running sum and the counters.
    pub(crate) fn begin(&mut self, r: &mut Regions<'_>) {
        decode_i16(self.m.tensors.stgcn3.adjacency.values, r.adj_n);
        r.sum.iter_mut().for_each(|v| *v = 0);
        self.state = [BlockState::default(); MAX_BLOCKS];
        self.count = 0;
        self.flushing = 0;
    }

    /// Work units ([`crate::playback`]'s cost model) of the most a
    /// [`Encoder::feed_one`] of block `b` can do: its input (`A_n·X`,
    /// `[A_n X | X] → c`, BN1) and its output (the window, TConv), or past
    /// the last block the running sum.
    pub(crate) fn cost(&self, b: usize) -> u32 {
        let sz = self.m.sizes;
        let (j, k, c) = (sz.joints, sz.kernel, sz.condition);
        let e = crate::playback::UNITS_PER_ELEMENT as usize;
        let Some(blk) = self.m.tensors.stgcn3.blocks.get(b) else {
            return u32::try_from(j * c * e).unwrap_or(u32::MAX);
        };
        let c_in = sz.block_input(b);
        let w = |l: &Linear<'_>| usize::from(l.bits / 8).max(1);
        let units = 2 * j * j * c_in
            + w(&blk.graph) * j * 2 * c_in * c
            + 2 * e * j * c
            + e * j * k * c
            + w(&blk.tconv) * j * k * c * c;
        // The encoder's narrow layers cost about 1.5 times as much per
        // multiply-accumulate on the Cortex-M4.
        u32::try_from(units + units / 2).unwrap_or(u32::MAX)
    }

    /// The largest [`Encoder::cost`] (of any block).
    pub(crate) fn cost_max(&self) -> u32 {
        (0..=self.m.sizes.blocks)
            .map(|b| self.cost(b))
            .max()
            .unwrap_or(0)
    }

    fn stride(&self, b: usize) -> usize {
        usize::from(self.m.config.strides.get(b).copied().unwrap_or(1)).max(1)
    }

    /// B's frame at `pos_frac` in `enc_frame` enters block 0.
    pub(crate) fn push(&mut self, r: &mut Regions<'_>) {
        self.feed(r, 0);
    }

    /// `enc_frame` enters block `b`; outputs cascade.
    fn feed(&mut self, r: &mut Regions<'_>, b: usize) {
        let mut b = Some(b);
        while let Some(at) = b {
            b = self.feed_one(r, at);
        }
    }

    /// One block of [`Encoder::feed`]: `enc_frame` into block `b`, and
    /// that block's next output into `enc_frame` if its window is complete;
    /// the block to feed next (`Some(b + 1)`), or `None` when the cascade
    /// stops. Past the last block, `enc_frame` goes into the mean's sum.
    pub(crate) fn feed_one(&mut self, r: &mut Regions<'_>, b: usize) -> Option<usize> {
        if b >= self.m.sizes.blocks {
            self.accumulate(r);
            return None;
        }
        self.input(r, b);
        let st = self.stride(b);
        let pad = (self.m.sizes.kernel - 1) / 2;
        let s = self.state.get(b).copied().unwrap_or_default();
        if s.n_out * st + pad < s.n_in {
            self.output(r, b);
            Some(b + 1)
        } else {
            None
        }
    }

    /// Graph conv + relu + BN1 + relu of `enc_frame` into block `b`'s ring.
    fn input(&mut self, r: &mut Regions<'_>, b: usize) {
        let sz = self.m.sizes;
        let (j, k, c) = (sz.joints, sz.kernel, sz.condition);
        let c_in = sz.block_input(b);
        let Some(blk) = self.m.tensors.stgcn3.blocks.get(b) else {
            return;
        };
        let in_frac = if b == 0 {
            self.m.config.pos_frac
        } else {
            self.m
                .tensors
                .stgcn3
                .blocks
                .get(b - 1)
                .map_or(0, |p| p.tconv.out_frac)
        };
        let shift = u32::from(self.m.tensors.stgcn3.adjacency.frac) + u32::from(in_frac)
            - u32::from(blk.ax_frac);
        let x = r.enc_frame.get(..j * c_in).unwrap_or(&[]);
        let ax = r.window.get_mut(..j * c_in).unwrap_or(&mut []);
        matmul_adjacency(r.adj_n, j, x, shift, ax);
        for jj in 0..j {
            for i in 0..c_in {
                let (Some(&a), Some(&v)) = (ax.get(jj * c_in + i), x.get(jj * c_in + i)) else {
                    continue;
                };
                if let Some(dst) = r.cat.get_mut(jj * 2 * c_in + i) {
                    *dst = a;
                }
                if let Some(dst) = r.cat.get_mut(jj * 2 * c_in + c_in + i) {
                    *dst = v;
                }
            }
        }
        let slot = self.state.get(b).map_or(0, |s| s.n_in) % k.max(1);
        let ring = (b * k + slot) * j * c;
        let Some(dst) = r.rings.get_mut(ring..ring + j * c) else {
            return;
        };
        linear(
            &blk.graph,
            r.cat.get(..j * 2 * c_in).unwrap_or(&[]),
            j,
            true,
            dst,
            r.scratch,
        );
        affine_relu(&blk.bn1, dst, c);
        if let Some(s) = self.state.get_mut(b) {
            s.n_in += 1;
        }
    }

    /// Output `n_out` of block `b` (TConv over the ring, zero outside the
    /// clip) into `enc_frame`.
    fn output(&mut self, r: &mut Regions<'_>, b: usize) {
        let sz = self.m.sizes;
        let (j, k, c) = (sz.joints, sz.kernel, sz.condition);
        let Some(blk) = self.m.tensors.stgcn3.blocks.get(b) else {
            return;
        };
        let st = self.stride(b);
        let pad = (k - 1) / 2;
        let s = self.state.get(b).copied().unwrap_or_default();
        for kk in 0..k {
            let ti = (s.n_out * st + kk).checked_sub(pad).filter(|&t| t < s.n_in);
            for jj in 0..j {
                let Some(dst) = r
                    .window
                    .get_mut(jj * k * c + kk * c..jj * k * c + (kk + 1) * c)
                else {
                    continue;
                };
                match ti {
                    Some(t) => {
                        let at = (b * k + t % k.max(1)) * j * c + jj * c;
                        match r.rings.get(at..at + c) {
                            Some(src) => dst.copy_from_slice(src),
                            None => dst.iter_mut().for_each(|v| *v = 0),
                        }
                    }
                    None => dst.iter_mut().for_each(|v| *v = 0),
                }
            }
        }
        linear(
            &blk.tconv,
            r.window.get(..j * k * c).unwrap_or(&[]),
            j,
            false,
            r.enc_frame,
            r.scratch,
        );
        if let Some(s) = self.state.get_mut(b) {
            s.n_out += 1;
        }
    }

    fn accumulate(&mut self, r: &mut Regions<'_>) {
        for (s, &v) in r.sum.iter_mut().zip(r.enc_frame.iter()) {
            *s = s.saturating_add(i32::from(v));
        }
        self.count += 1;
    }

    /// Flushes every block (zero padding at the end) and writes
    /// `c_B = round(sum / n)` (`[J, d_c]`) into the start of `r.x`.
    fn finish(&mut self, r: &mut Regions<'_>) {
        while self.flush_one(r) {}
        self.mean(r);
    }

    /// One output of the end-of-clip flush (zero padding at the end) of
    /// the first block that has one left, fed through the blocks after it;
    /// `false` when none is left. Repeated until `false`, this is the loop
    /// over the blocks in order: a flush only feeds later blocks.
    pub(crate) fn flush_one(&mut self, r: &mut Regions<'_>) -> bool {
        match self.flush_output(r) {
            Some(next) => {
                self.feed(r, next);
                true
            }
            None => false,
        }
    }

    /// The output part of [`Encoder::flush_one`]: the block to feed it to
    /// next, or `None` when nothing is left to flush.
    pub(crate) fn flush_output(&mut self, r: &mut Regions<'_>) -> Option<usize> {
        let blocks = self.m.sizes.blocks;
        while self.flushing < blocks {
            let b = self.flushing;
            let st = self.stride(b);
            if self
                .state
                .get(b)
                .is_some_and(|s| s.n_out < s.n_in.div_ceil(st))
            {
                self.output(r, b);
                return Some(b + 1);
            }
            self.flushing += 1;
        }
        None
    }

    /// `c_B = round(sum / n)` (`[J, d_c]`) into the start of `r.x`, after
    /// the flush.
    pub(crate) fn mean(&self, r: &mut Regions<'_>) {
        let n = i64::from(self.count.max(1));
        for (o, &s) in r.x.iter_mut().zip(r.sum.iter()) {
            // floor((2s + n) / 2n) = round half up of s / n.
            *o = saturate_i16_i64((2 * i64::from(s) + n).div_euclid(2 * n));
        }
    }
}

impl<'a, const N16: usize, const N32: usize> Model<'a, N16, N32> {
    pub(crate) fn template_checked(&self, index: usize) -> Result<&Template<'a>, TaskError> {
        self.tensors
            .templates
            .get(index)
            .ok_or(TaskError::NoTemplate {
                index: index as u32,
                count: self.tensors.templates.len() as u32,
            })
    }

    pub(crate) fn layout(&self) -> LatentLayout {
        LatentLayout::new(
            self.sizes.joints as u32,
            self.sizes.hidden as u32,
            self.sizes.skeleton_latent as u32,
        )
    }

    /// Generation: `B_s = MLP2(z_s)`, then as [`Model::retarget`].
    pub fn generate(
        &self,
        ws: &mut Workspace<N16, N32>,
        template: usize,
        latents: Latents<'_>,
        sink: &mut impl FrameSink,
    ) -> Result<(), TaskError> {
        let tpl = *self.template_checked(template)?;
        let mut r = Regions::new(&mut ws.w16, &mut ws.w32, &self.sizes);
        let b_frac = self.mlp2(&mut r, &latents);
        let bones = self.sizes.joints - 1;
        sink.bone_scales(r.s.get(1..1 + bones).unwrap_or(&[]), b_frac);
        self.scales_to_cond(&mut r, b_frac);
        self.run_b_then_a(&mut r, &tpl, latents, sink);
        Ok(())
    }

    /// The skeleton prior alone: `B_s = MLP2(z_s)` (the `J − 1` bone scales
    /// [`Model::generate`] would use) into `b_s`, returning their fraction
    /// bits; no motion is computed. For a sampled skeleton's sizes before
    /// (or instead of) a generation, and for checking MLP2 over many seeds.
    /// `b_s` must hold exactly `J − 1` values ([`TaskError::BoneScales`]).
    pub fn skeleton_prior(
        &self,
        ws: &mut Workspace<N16, N32>,
        latents: Latents<'_>,
        b_s: &mut [i16],
    ) -> Result<u8, TaskError> {
        let bones = self.sizes.joints - 1;
        if b_s.len() != bones {
            return Err(TaskError::BoneScales {
                expected: bones as u32,
                got: b_s.len() as u32,
            });
        }
        let mut r = Regions::new(&mut ws.w16, &mut ws.w32, &self.sizes);
        let frac = self.mlp2(&mut r, &latents);
        for (o, &v) in b_s.iter_mut().zip(r.s.iter().skip(1)) {
            *o = v;
        }
        Ok(frac)
    }

    /// MLP2: `B_s` into `s[1..J]` with the returned fraction bits.
    pub(crate) fn mlp2(&self, r: &mut Regions<'_>, latents: &Latents<'_>) -> u8 {
        let sz = self.sizes;
        let m = &self.tensors.mlp2;
        let (z, rest) = split(r.mlp, sz.skeleton_latent);
        let layout = self.layout();
        for (i, v) in z.iter_mut().enumerate() {
            *v = match *latents {
                Latents::Zero => 0,
                Latents::Seeded(seed) => convert(layout.z_s_q16(seed, i as u32), 16, m.in_frac),
                Latents::Given { z_s, .. } => z_s.get(i).copied().unwrap_or(0),
            };
        }
        let (l0, rest) = split(rest, 128);
        let (l1, l2) = split(rest, 64);
        linear(&m.layers[0], z, 1, true, l0, r.scratch);
        linear(&m.layers[1], l0, 1, true, l1, r.scratch);
        linear(&m.layers[2], l1, 1, true, l2, r.scratch);
        // B_s into s[1..J].
        {
            let (_, tail) = split(r.s, 1);
            linear(&m.layers[3], l2, 1, false, tail, r.scratch);
        }
        m.layers[3].out_frac
    }

    /// `s[1..J]` from `b_frac` fraction bits into G-GRU1's `cond_frac`.
    pub(crate) fn scales_to_cond(&self, r: &mut Regions<'_>, b_frac: u8) {
        let cf = self.tensors.ggru1.cond_frac;
        for v in r.s.iter_mut().skip(1) {
            *v = convert(i32::from(*v), b_frac, cf);
        }
    }

    /// Retargeting with bone scales `b_s` (`J − 1` values with `frac`
    /// fraction bits): G-GRU1 → ST-GCN3 → G-GRU2.
    pub fn retarget(
        &self,
        ws: &mut Workspace<N16, N32>,
        template: usize,
        b_s: &[i16],
        frac: u8,
        latents: Latents<'_>,
        sink: &mut impl FrameSink,
    ) -> Result<(), TaskError> {
        let tpl = *self.template_checked(template)?;
        self.bones_checked(b_s)?;
        let mut r = Regions::new(&mut ws.w16, &mut ws.w32, &self.sizes);
        sink.bone_scales(b_s, frac);
        self.set_scales(&mut r, b_s, frac);
        self.run_b_then_a(&mut r, &tpl, latents, sink);
        Ok(())
    }

    /// `b_s` has `J − 1` values.
    pub(crate) fn bones_checked(&self, b_s: &[i16]) -> Result<(), TaskError> {
        let bones = self.sizes.joints - 1;
        if b_s.len() != bones {
            return Err(TaskError::BoneScales {
                expected: bones as u32,
                got: b_s.len() as u32,
            });
        }
        Ok(())
    }

    /// `s[1..J]` from `b_s` (`frac` fraction bits) in G-GRU1's `cond_frac`.
    pub(crate) fn set_scales(&self, r: &mut Regions<'_>, b_s: &[i16], frac: u8) {
        let cf = self.tensors.ggru1.cond_frac;
        for (v, &b) in r.s.iter_mut().skip(1).zip(b_s) {
            *v = convert(i32::from(b), frac, cf);
        }
    }

    /// Adaptation: ST-GCN3 on the keyframed B motion `q_b`, then G-GRU2.
    pub fn adapt(
        &self,
        ws: &mut Workspace<N16, N32>,
        template: usize,
        q_b: &mut impl FrameSource,
        latents: Latents<'_>,
        sink: &mut impl FrameSink,
    ) -> Result<(), TaskError> {
        let tpl = *self.template_checked(template)?;
        let frames = q_b.frames();
        if frames == 0 {
            return Err(TaskError::NoFrames);
        }
        let mut r = Regions::new(&mut ws.w16, &mut ws.w32, &self.sizes);
        let mut enc = Encoder::new(self, &mut r);
        let j3 = 3 * self.sizes.joints;
        for t in 0..frames {
            read_frame(&mut r, q_b, t);
            sink.frame(Character::B, t, r.frame.get(..j3).unwrap_or(&[]));
            to_encoder(&mut r, j3);
            enc.push(&mut r);
            sink.encoded(t);
        }
        self.run_a(&mut r, &mut enc, &tpl, latents, sink);
        Ok(())
    }

    /// G-GRU1 on B's template with `s` in `r.s` (s₀ set here), each frame
    /// into the encoder, then G-GRU2.
    fn run_b_then_a(
        &self,
        r: &mut Regions<'_>,
        tpl: &Template<'a>,
        latents: Latents<'_>,
        sink: &mut impl FrameSink,
    ) {
        let mut enc = Encoder::new(self, r);
        let g = &self.tensors.ggru1;
        let ro = self.rollout(g, 1);
        decode_i16(g.adjacency.values, r.adj);
        fill_latent(r.h, &latents, &self.layout(), 1);
        self.init_b_x(r, tpl);
        ro.keep_x_sums(r);
        let frames = tpl.frames as usize;
        let j3 = 3 * self.sizes.joints;
        for t in 0..frames {
            ro.step(r);
            ro.emit(r, tpl.q_b, t);
            sink.frame(Character::B, t as u32, r.frame.get(..j3).unwrap_or(&[]));
            to_encoder(r, j3);
            enc.push(r);
            sink.encoded(t as u32);
        }
        self.run_a(r, &mut enc, tpl, latents, sink);
    }

    /// G-GRU1's `X` for step 0 with `s` in `r.s` (`s₀` set here).
    pub(crate) fn init_b_x(&self, r: &mut Regions<'_>, tpl: &Template<'a>) {
        let cf = self.tensors.ggru1.cond_frac;
        if let Some(s0) = r.s.first_mut() {
            *s0 = convert(1, 0, cf);
        }
        // X's condition column is s (one channel per joint).
        let mut s_copy = [0i16; crate::format::MAX_JOINTS];
        for (d, &v) in s_copy.iter_mut().zip(r.s.iter()) {
            *d = v;
        }
        let ro = self.rollout(&self.tensors.ggru1, 1);
        ro.init_x(r, &s_copy, tpl.q_b, tpl.frames as usize);
    }

    /// G-GRU2's `X` for step 0 from `c_B` in the first `J · d_c` words of
    /// `r.x`: `c_B` spread into `X`'s rows in place, `q̂⁰`, `q̂^{T−1}`, `Δ = 0`.
    pub(crate) fn init_a_x(&self, r: &mut Regions<'_>, tpl: &Template<'a>) {
        let sz = self.sizes;
        let jc = sz.joints * sz.condition;
        let ro = self.rollout(&self.tensors.ggru2, 2);
        r.xsum_ready = false;
        // Spread c_B into X's rows in place, last element first (each
        // element moves to a higher or equal index).
        let (j, d_in, c) = (ro.j, ro.d_in, ro.cond.max(1));
        for i in (0..jc).rev() {
            let (jj, k) = (i / c, i % c);
            let v = r.x.get(i).copied().unwrap_or(0);
            if let Some(x) = r.x.get_mut(jj * d_in + k) {
                *x = v;
            }
        }
        let frames = tpl.frames as usize;
        for jj in 0..j {
            if let Some(row) = r.x.get_mut(jj * d_in + c..jj * d_in + c + 9) {
                position_columns(row, tpl.q_a, frames, j, jj);
            }
        }
    }

    /// Finishes the encoder into `c_B` and rolls out A.
    fn run_a(
        &self,
        r: &mut Regions<'_>,
        enc: &mut Encoder<'_, 'a, N16, N32>,
        tpl: &Template<'a>,
        latents: Latents<'_>,
        sink: &mut impl FrameSink,
    ) {
        let sz = self.sizes;
        let jc = sz.joints * sz.condition;
        // c_B lands in the first J·d_c words of `x` (which holds
        // J·(d_c + 9)); the encoder does not use `x`.
        enc.finish(r);
        let g = &self.tensors.ggru2;
        sink.condition(r.x.get(..jc).unwrap_or(&[]), g.cond_frac);
        let ro = self.rollout(g, 2);
        decode_i16(g.adjacency.values, r.adj);
        self.init_a_x(r, tpl);
        ro.keep_x_sums(r);
        let frames = tpl.frames as usize;
        fill_latent(r.h, &latents, &self.layout(), 2);
        let j3 = 3 * sz.joints;
        for t in 0..frames {
            ro.step(r);
            ro.emit(r, tpl.q_a, t);
            sink.frame(Character::A, t as u32, r.frame.get(..j3).unwrap_or(&[]));
        }
    }

    pub(crate) fn rollout<'m>(&self, g: &'m GGru<'a>, k: u8) -> Rollout<'m, 'a> {
        let d_in = self.sizes.ggru_input(k);
        Rollout {
            g,
            wide: usize::from(self.wide_rows[usize::from(k.saturating_sub(1)).min(1)]),
            j: self.sizes.joints,
            d: self.sizes.hidden,
            d_in,
            cond: d_in - 9,
            pos_frac: self.config.pos_frac,
        }
    }
}

/// Rows of `adj` (`[joints, joints]`) whose `Σ|a|` is at least `2¹⁶` (in
/// its own integer units): those `matmul_adjacency` sums as two exact
/// `i32` sums on the Cortex-M4/M7 rather than one, which the playback's
/// cost model prices (counted once, at load time: [`Model::from_blob`]).
pub(crate) fn wide_adjacency_rows(adj: &crate::format::Adjacency<'_>, joints: usize) -> u16 {
    let n = (0..joints)
        .filter(|&r| {
            let l1: u32 = (0..joints)
                .map(|c| {
                    u32::from(crate::format::read_i16(adj.values, r * joints + c).unsigned_abs())
                })
                .sum();
            l1 >= crate::kernels::portable::ADJACENCY_WIDE_L1
        })
        .count();
    u16::try_from(n).unwrap_or(u16::MAX)
}

const _: () = assert!(GATE_FRAC == 11 && H_FRAC == 12);

#[cfg(test)]
pub(crate) mod tests {
    extern crate std;
    use super::*;

    /// A row is on the wide path from `Σ|a| = 2¹⁶` on, whatever the signs.
    #[test]
    fn wide_adjacency_rows_counts_rows_from_2_pow_16() {
        // 2 × 2: row 0 sums to 2¹⁶ − 1, row 1 to exactly 2¹⁶.
        let enc = |v: [i16; 4]| {
            let mut b = [0u8; 8];
            for (i, x) in v.iter().enumerate() {
                b[2 * i..2 * i + 2].copy_from_slice(&x.to_le_bytes());
            }
            b
        };
        let count = |v: [i16; 4]| {
            let b = enc(v);
            let adj = crate::format::Adjacency {
                frac: 15,
                values: &b,
            };
            wide_adjacency_rows(&adj, 2)
        };
        assert_eq!(count([32767, -32768, -32768, -32768]), 1);
        assert_eq!(count([-32768, -32768, -32768, -32768]), 2);
        assert_eq!(count([32767, 32767, 1, 0]), 0);
    }
    use crate::format::{
        self, Adjacency, Affine, Block, ConfigRecord, Linear, Mlp2, StGcn, Tensors, REQUANT_BYTES,
    };
    use std::vec;
    use std::vec::Vec;

    /// Owned bytes of one linear layer: zero weights, bias `bias` (in
    /// output units: requant is the identity).
    struct L {
        o: usize,
        i: usize,
        frac: u8,
        w: Vec<u8>,
        b: Vec<u8>,
        rq: Vec<u8>,
    }

    fn layer(o: usize, i: usize, frac: u8, bias: i32) -> L {
        let mut rq = Vec::new();
        for _ in 0..o {
            rq.extend_from_slice(&(1i32 << 30).to_le_bytes());
            rq.push(-1i8 as u8);
        }
        L {
            o,
            i,
            frac,
            w: vec![0; o * i],
            b: (0..o).flat_map(|_| bias.to_le_bytes()).collect(),
            rq,
        }
    }

    impl L {
        fn rec(&self) -> Linear<'_> {
            assert_eq!(self.rq.len(), REQUANT_BYTES * self.o);
            Linear {
                bits: 8,
                outputs: self.o as u16,
                inputs: self.i as u16,
                out_frac: self.frac,
                weight: &self.w,
                bias: &self.b,
                requant: &self.rq,
            }
        }
    }

    const J: usize = 3;
    const H: usize = 4;
    const Z: usize = 5;
    const C: usize = 2;
    const K: usize = 3;
    const T: usize = 7;
    const POS: u8 = 12;
    const DELTA_BIAS: i32 = 5;

    fn ggru<'a>(
        x: &'a [L; 3],
        h: &'a [L; 3],
        o: &'a [L; 3],
        cond: u8,
        a: &'a [u8],
    ) -> format::GGru<'a> {
        format::GGru {
            cond_frac: cond,
            delta_frac: 15,
            g_frac: 12,
            adjacency: Adjacency {
                frac: 14,
                values: a,
            },
            x: [x[0].rec(), x[1].rec(), x[2].rec()],
            h: [h[0].rec(), h[1].rec(), h[2].rec()],
            head: [o[0].rec(), o[1].rec(), o[2].rec()],
        }
    }

    /// A tiny blob whose only non-zero parameters are `head.2`'s biases
    /// (`Δ = 5 LSB` of Q15 everywhere) and MLP2's last bias (`B_s = 1`).
    fn blob() -> Vec<u8> {
        blob_with(H)
    }

    /// [`blob`] with `d_h = h`.
    pub(crate) fn blob_with(h: usize) -> Vec<u8> {
        let mlp = [
            layer(128, Z, 12, 0),
            layer(64, 128, 12, 0),
            layer(32, 64, 12, 0),
            layer(J - 1, 32, 14, 1 << 14),
        ];
        let g = |d_in: usize| {
            (
                [
                    layer(h, d_in, 11, 0),
                    layer(h, d_in, 11, 0),
                    layer(h, d_in, 11, 0),
                ],
                [layer(h, h, 11, 0), layer(h, h, 11, 0), layer(h, h, 11, 0)],
                [
                    layer(h, h, 12, 0),
                    layer(h, h, 12, 0),
                    layer(3, h, 15, DELTA_BIAS),
                ],
            )
        };
        let (g1x, g1h, g1o) = g(10);
        let (g2x, g2h, g2o) = g(C + 9);
        let adj: Vec<u8> = (0..J * J)
            .flat_map(|k| (if k % (J + 1) == 0 { 1i16 << 14 } else { 0 }).to_le_bytes())
            .collect();
        let blocks_l = [
            (layer(C, 6, 12, 0), layer(C, K * C, 12, 0)),
            (layer(C, 2 * C, 12, 0), layer(C, K * C, 10, 0)),
        ];
        let ones: Vec<u8> = (0..C).flat_map(|_| 1i32.to_le_bytes()).collect();
        let zeros: Vec<u8> = (0..C).flat_map(|_| 0i32.to_le_bytes()).collect();
        let tpl: Vec<u8> = (0..T * J * 3)
            .flat_map(|k| ((k as i16) * 7 - 100).to_le_bytes())
            .collect();
        let mut blocks = heapless::Vec::new();
        for (gl, tl) in &blocks_l {
            let _ = blocks.push(Block {
                ax_frac: 12,
                graph: gl.rec(),
                bn1: Affine {
                    shift: 0,
                    out_frac: 12,
                    mult: &ones,
                    offset: &zeros,
                },
                tconv: tl.rec(),
            });
        }
        let mut templates = heapless::Vec::new();
        let _ = templates.push(format::Template {
            name: "t",
            frames: T as u32,
            q_a: &tpl,
            q_b: &tpl,
        });
        let tensors = Tensors {
            mlp2: Mlp2 {
                in_frac: 12,
                layers: [mlp[0].rec(), mlp[1].rec(), mlp[2].rec(), mlp[3].rec()],
            },
            ggru1: ggru(&g1x, &g1h, &g1o, 14, &adj),
            ggru2: ggru(&g2x, &g2h, &g2o, 10, &adj),
            stgcn3: StGcn {
                adjacency: Adjacency {
                    frac: 14,
                    values: &adj,
                },
                blocks,
            },
            templates,
        };
        let sizes = Sizes {
            joints: J,
            hidden: h,
            skeleton_latent: Z,
            condition: C,
            kernel: K,
            blocks: 2,
        };
        let config = ConfigRecord {
            joints: J as u16,
            hidden: h as u16,
            skeleton_latent: Z as u16,
            condition: C as u16,
            temporal_kernel: K as u8,
            fps: 30.0,
            pos_frac: POS,
            parents: &[0xFF, 0, 1],
            strides: &[1, 2],
            contact_pairs: &[2, 2],
            templates: 1,
            workspace_bytes: sizes.workspace_bytes() as u32,
            zero_bone_scale: format::ZERO_BONE_ONE,
        };
        let mut out = vec![0u8; 1 << 18];
        let n = format::write(&config, &tensors, &mut out).unwrap();
        out.truncate(n);
        out
    }

    struct Rec {
        a: Vec<i16>,
        b: Vec<i16>,
        b_s: Vec<i16>,
        c_b: Vec<i16>,
    }

    impl FrameSink for Rec {
        fn frame(&mut self, who: Character, _t: u32, f: &[i16]) {
            match who {
                Character::A => self.a.extend_from_slice(f),
                Character::B => self.b.extend_from_slice(f),
            }
        }
        fn bone_scales(&mut self, b_s: &[i16], _frac: u8) {
            self.b_s = b_s.to_vec();
        }
        fn condition(&mut self, c_b: &[i16], _frac: u8) {
            self.c_b = c_b.to_vec();
        }
    }

    fn rec() -> Rec {
        Rec {
            a: Vec::new(),
            b: Vec::new(),
            b_s: Vec::new(),
            c_b: Vec::new(),
        }
    }

    /// With zero weights, `Δ` is `head.2`'s bias: 5 LSB of Q0.15, i.e.
    /// `round(5 / 8) = 1` LSB of Q3.12 on every coordinate of every frame.
    fn expected() -> Vec<i16> {
        (0..T * J * 3).map(|k| (k as i16) * 7 - 100 + 1).collect()
    }

    #[test]
    fn three_tasks_on_a_tiny_blob() {
        let blob = blob();
        let model = Model::<4096, 64>::from_blob(&blob).unwrap();
        let mut ws = Workspace::<4096, 64>::new();

        let mut r = rec();
        model
            .generate(&mut ws, 0, Latents::Seeded(3), &mut r)
            .unwrap();
        assert_eq!(r.b_s, vec![1 << 14; J - 1]);
        assert_eq!(r.a, expected());
        assert_eq!(r.b, expected());
        // All encoder weights and biases are zero: c_B = 0.
        assert_eq!(r.c_b, vec![0; J * C]);

        let mut r = rec();
        let b_s = [1 << 13; J - 1];
        model
            .retarget(&mut ws, 0, &b_s, 13, Latents::Zero, &mut r)
            .unwrap();
        assert_eq!(r.a.len(), T * J * 3);
        assert_eq!(r.b, expected());

        struct Src;
        impl FrameSource for Src {
            fn frames(&self) -> u32 {
                4
            }
            fn read(&mut self, t: u32, out: &mut [i16]) {
                out.iter_mut().for_each(|v| *v = t as i16);
            }
        }
        let mut r = rec();
        model
            .adapt(&mut ws, 0, &mut Src, Latents::Zero, &mut r)
            .unwrap();
        assert_eq!(r.b.len(), 4 * J * 3);
        assert_eq!(r.a, expected());

        // Bad inputs are errors, not panics.
        assert_eq!(
            model.retarget(&mut ws, 0, &b_s[..1], 13, Latents::Zero, &mut rec()),
            Err(TaskError::BoneScales {
                expected: 2,
                got: 1
            })
        );
        assert_eq!(
            model.generate(&mut ws, 5, Latents::Zero, &mut rec()),
            Err(TaskError::NoTemplate { index: 5, count: 1 })
        );
    }

    #[test]
    fn tiny_blob_capacity_is_checked() {
        let blob = blob();
        assert!(matches!(
            Model::<16, 64>::from_blob(&blob),
            Err(crate::Error::Capacity { .. })
        ));
    }
}
