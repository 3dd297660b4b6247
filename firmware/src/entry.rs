//! The runtime calls a firmware makes, each as one out-of-line function
//! (`#[inline(never)]`, concrete types), so that they are symbols of the
//! ELF: `stack-bound.py` computes a worst-case stack bound for each from
//! the disassembly's call graph, and [`measure`] paints the stack below one
//! call to see what it used (`firmware/README.md`, "Stack bound").
//!
//! The sink is a [`Digest`] (what the golden checks feed); an integration's
//! own sink adds its own depth below `FrameSink::frame` instead of the
//! digest's.

use core::ptr;
use core::task::Poll;

use interaug_runtime::digest::Digest;
use interaug_runtime::playback::{Frame, NoSource};
use interaug_runtime::{FrameSink, Latents, Playback, TaskError};

use crate::golden::CaseFrames;
use crate::{FwModel, FwWorkspace};

/// `Playback` of a generation or retargeting in this firmware.
pub type FwPlayback<'p> = Playback<'p, { crate::N16 }, { crate::N32 }, NoSource>;
/// `Playback` of an adaptation of a golden case's frames.
pub type FwPlaybackAdapt<'p> = Playback<'p, { crate::N16 }, { crate::N32 }, CaseFrames<'p>>;

/// [`interaug_runtime::Model::from_blob`].
#[inline(never)]
pub fn from_blob(blob: &[u8]) -> Result<FwModel<'_>, interaug_runtime::error::Error> {
    FwModel::from_blob(blob)
}

/// [`interaug_runtime::Model::generate`] into a digest.
#[inline(never)]
pub fn generate(
    model: &FwModel<'_>,
    ws: &mut FwWorkspace,
    template: usize,
    latents: Latents<'_>,
    sink: &mut Digest,
) -> Result<(), TaskError> {
    model.generate(ws, template, latents, sink)
}

/// [`interaug_runtime::Model::retarget`] into a digest.
#[inline(never)]
pub fn retarget(
    model: &FwModel<'_>,
    ws: &mut FwWorkspace,
    template: usize,
    b_s: &[i16],
    frac: u8,
    latents: Latents<'_>,
    sink: &mut Digest,
) -> Result<(), TaskError> {
    model.retarget(ws, template, b_s, frac, latents, sink)
}

/// [`interaug_runtime::Model::adapt`] of a golden case's frames into a digest.
#[inline(never)]
pub fn adapt(
    model: &FwModel<'_>,
    ws: &mut FwWorkspace,
    template: usize,
    source: &mut CaseFrames<'_>,
    latents: Latents<'_>,
    sink: &mut Digest,
) -> Result<(), TaskError> {
    model.adapt(ws, template, source, latents, sink)
}

/// [`Playback::poll_start`] of a generation or retargeting.
#[inline(never)]
pub fn poll_start(p: &mut FwPlayback<'_>, budget: u32, sink: &mut impl FrameSink) -> Poll<()> {
    p.poll_start(budget, sink)
}

/// [`Playback::poll_start`] of an adaptation.
#[inline(never)]
pub fn poll_start_adapt(
    p: &mut FwPlaybackAdapt<'_>,
    budget: u32,
    sink: &mut impl FrameSink,
) -> Poll<()> {
    p.poll_start(budget, sink)
}

/// [`Playback::poll_next`] of a generation or retargeting.
#[inline(never)]
pub fn poll_next<'f>(p: &'f mut FwPlayback<'_>, budget: u32) -> Result<Poll<Frame<'f>>, TaskError> {
    p.poll_next(budget)
}

/// [`Playback::poll_next`] of an adaptation.
#[inline(never)]
pub fn poll_next_adapt<'f>(
    p: &'f mut FwPlaybackAdapt<'_>,
    budget: u32,
) -> Result<Poll<Frame<'f>>, TaskError> {
    p.poll_next(budget)
}

/// The entry points [`measure`] has seen, in this order (the names
/// `stack-bound.py` looks for).
pub const NAMES: [&str; 8] = [
    "from_blob",
    "generate",
    "retarget",
    "adapt",
    "poll_start",
    "poll_start_adapt",
    "poll_next",
    "poll_next_adapt",
];

/// The deepest stack each entry point of [`NAMES`] used below its
/// caller's stack pointer, in bytes, over every call [`measure`] watched.
static mut DEEPEST: [usize; NAMES.len()] = [0; NAMES.len()];
/// The deepest address [`measure`] saw written, as bytes below the top of
/// the stack (`_stack_start`): the caller's frames included.
static mut FROM_TOP: usize = 0;

const PAINT: u32 = 0xA5C3_5AC3;
/// Bytes painted below the stack pointer before a measured call: more
/// than any bound `stack-bound.py` has found (under 10 KB; a call that
/// went deeper would read as using the whole window, and fail the
/// comparison), and small, since `playback` paints before each of its
/// thousands of calls.
const WINDOW: usize = 16 * 1024;

/// Runs `f` (one call of the entry point `NAMES[which]`) with the
/// `WINDOW` bytes below this function's stack pointer painted, and records
/// how deep below that pointer the call wrote.
///
/// `f` runs in this function's frame: the stack pointer `f`'s call into
/// the entry point starts from is the one read here (no allocation
/// changes it within a function on Arm), so the depth is that of the
/// entry point and all it calls. The 64 bytes right below it are left
/// unpainted (the painting loop's own stores stay in registers; the
/// margin is for safety), so a call that used less than that reads as 64.
#[inline(never)]
pub fn measure<R>(which: usize, f: impl FnOnce() -> R) -> R {
    let sp = cortex_m::register::msp::read() as usize;
    let lo = crate::board::stack_floor().max(sp.saturating_sub(WINDOW)) & !3;
    let top = sp.wrapping_sub(64);
    let mut p = lo;
    while p < top {
        // SAFETY: [lo, sp - 64) lies between the statics and the stack
        // pointer: free stack that no live object uses.
        unsafe { ptr::write_volatile(p as *mut u32, PAINT) };
        p += 4;
    }
    let r = f();
    let mut p = lo;
    while p < top {
        // SAFETY: the same words, read back.
        if unsafe { ptr::read_volatile(p as *const u32) } != PAINT {
            break;
        }
        p += 4;
    }
    let used = sp.wrapping_sub(p);
    // SAFETY: single-threaded firmware, no interrupt touches DEEPEST.
    let deepest = unsafe { &mut *ptr::addr_of_mut!(DEEPEST) };
    if let Some(d) = deepest.get_mut(which) {
        *d = (*d).max(used);
    }
    let from_top = crate::board::stack_top().wrapping_sub(p);
    // SAFETY: as above.
    unsafe {
        let t = &mut *ptr::addr_of_mut!(FROM_TOP);
        *t = (*t).max(from_top);
    }
    r
}

/// What [`measure`] recorded: `(name, bytes)` of every entry point that
/// was called at least once.
pub fn deepest() -> impl Iterator<Item = (&'static str, usize)> {
    // SAFETY: single-threaded firmware; a copy of the array.
    let d = unsafe { *ptr::addr_of!(DEEPEST) };
    NAMES.into_iter().zip(d).filter(|&(_, b)| b > 0)
}

/// The deepest stack any measured call reached, in bytes below the top of
/// the stack: its depth plus its callers' frames.
pub fn deepest_from_top() -> usize {
    // SAFETY: single-threaded firmware; a copy.
    unsafe { *ptr::addr_of!(FROM_TOP) }
}

/// Logs [`deepest`] in the form `stack-bound.py --measured` reads:
/// `stack measured: <name> <bytes>`.
pub fn log_deepest() {
    for (name, bytes) in deepest() {
        defmt::info!("stack measured: {=str} {=usize}", name, bytes);
    }
}
