//! The exported `extern "C"` functions: the crate's one audited `unsafe`
//! module (with `panic.rs`'s trap).
//!
//! Every `unsafe` block turns a pointer the C caller gave into a Rust
//! place, and says why that is sound beside it. What each block relies on
//! is either checked just before it (not `NULL`, aligned, long enough, a
//! handle tag) or is the caller's part of the contract that the header
//! documents (the pointer is to live memory of the stated length, the blob
//! outlives the model, the model and the workspace outlive the playback,
//! nothing is used from two threads at once). No function here can panic:
//! every index is checked or iterator-driven, and the `link-check` build
//! proves it at link time (`capi/README.md`).
//!
//! # Handles
//!
//! An [`interaug_model_t`] holds a [`ModelSlot`], an [`interaug_playback_t`]
//! a [`PlaybackSlot`] (compile-time asserts below: they fit, aligned).
//! Each begins with a tag, so a handle that was never initialised (a
//! zeroed static) is an error, not a read of garbage. A playback records
//! the generation of its model (bumped by every `interaug_model_load` into
//! that handle) and of its workspace (the counter in the buffer's first
//! four bytes, bumped by every playback started on it), and refuses to run
//! when either has moved on ([`INTERAUG_ERR_STALE`]): its `&Model` or
//! `&mut Workspace` would then alias someone else's, so it is never used
//! again.
#![allow(unsafe_code)]
#![deny(clippy::undocumented_unsafe_blocks)]
// The start calls take what C passes: a handle, a model, a workspace and
// its length, a template, the task's inputs and the latents.
#![allow(clippy::too_many_arguments)]

use core::ffi::{c_char, c_void};
use core::mem::{align_of, size_of};
use core::ptr;
use core::task::Poll;

use interaug_runtime::error::Error;
use interaug_runtime::format::{self, read_i16, Sizes, MAX_JOINTS};
use interaug_runtime::playback::NoSource;
use interaug_runtime::{Character, FrameSink, FrameSource, Latents, Playback, TaskError};

use crate::*;

const MODEL_TAG: u32 = 0x4c4d_4149; // "IAML" in memory
const FAILED_TAG: u32 = 0x4c46_4149; // "IAFL": a load into this handle failed
const PLAYBACK_TAG: u32 = 0x4250_4149; // "IAPB"

/// What an [`interaug_model_t`] holds.
#[repr(C)]
pub struct ModelSlot {
    tag: u32,
    generation: u32,
    model: CModel,
}

/// An adaptation's B motion: the caller's `int16_t` array.
pub struct Frames {
    values: &'static [i16],
    frames: u32,
    frame_len: usize,
}

impl FrameSource for Frames {
    fn frames(&self) -> u32 {
        self.frames
    }
    fn read(&mut self, t: u32, out: &mut [i16]) {
        let at = (t as usize).saturating_mul(self.frame_len);
        let src = self.values.get(at..).unwrap_or(&[]);
        for (o, &v) in out.iter_mut().take(self.frame_len).zip(src) {
            *o = v;
        }
    }
}

/// The runtime's playback, by task kind.
enum Run {
    /// Generation or retargeting.
    Clip(Playback<'static, N16, N32, NoSource>),
    /// Adaptation.
    Adapt(Playback<'static, N16, N32, Frames>),
}

macro_rules! with_run {
    ($run:expr, $p:ident => $body:expr) => {
        match $run {
            Run::Clip($p) => $body,
            Run::Adapt($p) => $body,
        }
    };
}

/// What an [`interaug_playback_t`] holds.
#[repr(C)]
pub struct PlaybackSlot {
    tag: u32,
    model_generation: u32,
    workspace_generation: u32,
    joints: u32,
    pos_frac: u8,
    model: *const ModelSlot,
    counter: *const u32,
    run: Run,
}

const _: () = {
    assert!(size_of::<ModelSlot>() <= size_of::<interaug_model_t>());
    assert!(align_of::<ModelSlot>() <= align_of::<interaug_model_t>());
    assert!(size_of::<PlaybackSlot>() <= size_of::<interaug_playback_t>());
    assert!(align_of::<PlaybackSlot>() <= align_of::<interaug_playback_t>());
};

/// A loaded model's facts (`interaug_model_info`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct interaug_model_info_t {
    /// `J`, joints per character; a frame is `3 J` values.
    pub joints: u32,
    /// `J − 1`: the bone scales a retargeting takes.
    pub bones: u32,
    /// `d_h`, the G-GRUs' hidden width.
    pub hidden: u32,
    /// `d_c`, the condition channels (`c_B` is `J · d_c` values).
    pub condition: u32,
    /// Templates in the blob.
    pub templates: u32,
    /// Frames per second of the templates (and of every output).
    pub fps: f32,
    /// Fraction bits of every position (metres): `int16_t` frames in and
    /// out.
    pub pos_frac: u8,
    /// Fraction bits of the bone scales the blob computes with (what
    /// `interaug_playback_retarget` rounds to).
    pub scale_frac: u8,
    /// The blob's format version.
    pub format_version: u16,
    /// CRC-32 of the blob's payload (its header's).
    pub crc: u32,
    /// Bytes of the blob.
    pub blob_bytes: usize,
    /// The workspace buffer this model needs (the counter included); at
    /// most [`INTERAUG_WORKSPACE_BYTES`].
    pub workspace_bytes: usize,
}

/// A template's facts (`interaug_model_template`).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct interaug_template_t {
    /// Its name, in the blob (UTF-8, *not* NUL-terminated).
    pub name: *const c_char,
    /// Bytes of the name.
    pub name_len: usize,
    /// `T`: frames of each character.
    pub frames: u32,
}

/// Where a playback is (`interaug_playback_info`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct interaug_playback_info_t {
    /// Frames `interaug_playback_poll_next` returns: the template's (in an
    /// adaptation the larger of that and the B motion's).
    pub frames: u32,
    /// A's frames.
    pub frames_a: u32,
    /// B's frames.
    pub frames_b: u32,
    /// Frames returned so far (the index of the next).
    pub position: u32,
    /// Work units the last poll ran (one unit is about one Cortex-M4
    /// instruction).
    pub last_units: u32,
    /// Work units of the largest slice: a poll costs at most
    /// `max(budget, max_slice_units)`.
    pub max_slice_units: u32,
    /// The start-up is done.
    pub started: bool,
    /// Every frame was returned.
    pub finished: bool,
}

/// The start-up's outputs (`interaug_playback_poll_start`), as callbacks;
/// any may be `NULL`. The `values` pointers are valid only during the
/// call.
///
/// In order: `bone_scales` (generation, retargeting: `J − 1` values),
/// `frame` for each of B's frames `0 .. T` (`who` is
/// [`INTERAUG_CHARACTER_B`], `3 J` values), then `condition` (`c_B`,
/// `J · d_c` values). Fed into a digest in that order, and then A's frames
/// of `interaug_playback_poll_next`, they give the runtime's whole-clip
/// digest (`runtime/src/digest.rs`).
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct interaug_sink_t {
    /// Passed to every callback.
    pub user: *mut c_void,
    /// A frame: character, index, `count` values at `pos_frac`.
    pub frame: Option<
        unsafe extern "C" fn(user: *mut c_void, who: u8, t: u32, values: *const i16, count: usize),
    >,
    /// `B_s`: `count` values with `frac` fraction bits.
    pub bone_scales:
        Option<unsafe extern "C" fn(user: *mut c_void, values: *const i16, count: usize, frac: u8)>,
    /// `c_B`: `count` values with `frac` fraction bits.
    pub condition:
        Option<unsafe extern "C" fn(user: *mut c_void, values: *const i16, count: usize, frac: u8)>,
}

/// One frame out of `interaug_playback_poll_next`: the caller sets the
/// array pointers (any may be `NULL`) and `capacity`; the call sets `t`,
/// `a_count` and `b_count`.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct interaug_frame_t {
    /// In: A's positions as `int16_t` at `pos_frac` (metres), or `NULL`.
    pub a: *mut i16,
    /// In: B's positions as `int16_t` at `pos_frac`, or `NULL`.
    pub b: *mut i16,
    /// In: A's positions in millimetres, or `NULL`.
    pub a_mm: *mut f32,
    /// In: B's positions in millimetres, or `NULL`.
    pub b_mm: *mut f32,
    /// In: values each non-`NULL` array holds; at least `3 J`.
    pub capacity: usize,
    /// Out: the frame index.
    pub t: u32,
    /// Out: values written to `a` / `a_mm` (`3 J`; 0 where A has no frame
    /// `t`, in an adaptation whose B motion is longer than the template).
    pub a_count: u32,
    /// Out: values written to `b` / `b_mm` (`3 J`, or 0 as for A).
    pub b_count: u32,
}

// ---------------------------------------------------------------- helpers

fn load_status(e: Error) -> interaug_status {
    match e {
        Error::Truncated { .. } => INTERAUG_ERR_BLOB_TRUNCATED,
        Error::BadMagic { .. } => INTERAUG_ERR_BLOB_MAGIC,
        Error::NewerVersion { .. } | Error::UnsupportedVersion { .. } => INTERAUG_ERR_BLOB_VERSION,
        Error::BadCrc { .. } => INTERAUG_ERR_BLOB_CRC,
        Error::Capacity { .. } => INTERAUG_ERR_BLOB_TOO_LARGE,
        _ => INTERAUG_ERR_BLOB_MALFORMED,
    }
}

fn task_status(e: TaskError) -> interaug_status {
    match e {
        TaskError::NoTemplate { .. } => INTERAUG_ERR_TEMPLATE,
        TaskError::BoneScales { .. } => INTERAUG_ERR_BONE_SCALES,
        TaskError::NoFrames => INTERAUG_ERR_NO_FRAMES,
        TaskError::Workspace { .. } => INTERAUG_ERR_BLOB_TOO_LARGE,
        TaskError::NotStarted => INTERAUG_ERR_NOT_STARTED,
        TaskError::Finished { .. } => INTERAUG_ERR_FINISHED,
        _ => INTERAUG_ERR_ARGUMENT,
    }
}

fn status_of(r: Result<(), interaug_status>) -> interaug_status {
    match r {
        Ok(()) => INTERAUG_OK,
        Err(s) => s,
    }
}

/// `NULL` or misaligned for `T`.
fn check_ptr<T>(p: *const T) -> Result<(), interaug_status> {
    if p.is_null() {
        Err(INTERAUG_ERR_NULL)
    } else if !(p as usize).is_multiple_of(align_of::<T>()) {
        Err(INTERAUG_ERR_MISALIGNED)
    } else {
        Ok(())
    }
}

/// `x · 2^frac` rounded half up and saturated to `i16`, exactly as the
/// host's `interaug_exporter::host::to_fixed` (which computes in `f64`),
/// here in `f32` only: `x · 2^frac` is exact, and so is its difference
/// from its truncation. `frac ≤ 15`, `x` finite.
pub fn to_fixed(x: f32, frac: u8) -> i16 {
    let y = x * f32::from(1u16 << (frac & 15));
    if y >= 32767.5 {
        return i16::MAX;
    }
    if y < -32768.5 {
        return i16::MIN;
    }
    let t = y as i32; // toward zero; |y| < 2^16, so exact
    let r = y - t as f32; // exact, in (-1, 1)
    let v = if r >= 0.0 {
        t + i32::from(r >= 0.5)
    } else {
        t - i32::from(r < -0.5)
    };
    v.clamp(-32768, 32767) as i16
}

/// The fraction bits of G-GRU1's condition, the format of the bone scales
/// that the float start functions convert to; a value `to_fixed` cannot
/// use is `INTERAUG_ERR_ARGUMENT`.
fn scale_frac(slot: &ModelSlot) -> Result<u8, interaug_status> {
    let frac = slot.model.tensors().ggru1.cond_frac;
    if frac > 15 {
        return Err(INTERAUG_ERR_ARGUMENT);
    }
    Ok(frac)
}

/// Millimetres per `i16` step at `frac` fraction bits of a metre: exact in
/// `f32` (`125 · 2^(3 − frac)`), and so is its product with any `i16`.
fn mm_per_step(frac: u8) -> f32 {
    1000.0 / f32::from(1u16 << (frac & 15))
}

/// # Safety
/// `m` is `NULL` or points to an `interaug_model_t` that lives as long as
/// the caller uses the result (the header's contract).
unsafe fn loaded(m: *const interaug_model_t) -> Result<&'static ModelSlot, interaug_status> {
    check_ptr(m)?;
    let slot = m.cast::<ModelSlot>();
    // SAFETY: `slot` is non-null and aligned (checked above; `ModelSlot`
    // fits in `interaug_model_t` with its alignment, asserted at compile
    // time) and the caller's handle is readable memory; the tag is a plain
    // `u32`, valid for any bits.
    let tag = unsafe { ptr::addr_of!((*slot).tag).read() };
    if tag != MODEL_TAG {
        return Err(INTERAUG_ERR_NOT_LOADED);
    }
    // SAFETY: the tag is only ever written by `interaug_model_load`, after
    // the whole slot was written with a model that passed every check; the
    // blob it borrows outlives it (the caller's part).
    Ok(unsafe { &*slot })
}

/// # Safety
/// `p` is `NULL` or points to an `interaug_playback_t` the caller keeps,
/// whose model and workspace (if it was started) still exist.
unsafe fn started(
    p: *mut interaug_playback_t,
) -> Result<&'static mut PlaybackSlot, interaug_status> {
    check_ptr(p)?;
    let slot = p.cast::<PlaybackSlot>();
    // SAFETY: non-null and aligned (checked; `PlaybackSlot` fits, asserted
    // at compile time); a `u32` is valid for any bits.
    let tag = unsafe { ptr::addr_of!((*slot).tag).read() };
    if tag != PLAYBACK_TAG {
        return Err(INTERAUG_ERR_STALE);
    }
    // SAFETY: tagged, so a start function wrote the whole slot; reading
    // its plain fields only.
    let (model, counter, mg, wg) = unsafe {
        (
            ptr::addr_of!((*slot).model).read(),
            ptr::addr_of!((*slot).counter).read(),
            ptr::addr_of!((*slot).model_generation).read(),
            ptr::addr_of!((*slot).workspace_generation).read(),
        )
    };
    // SAFETY: `model` and `counter` were valid, aligned pointers when the
    // playback started, and the model handle and the workspace outlive the
    // playback (the caller's part); both reads are of plain `u32`s outside
    // what the playback borrows (the model's tag and generation, the
    // buffer's counter).
    let (tag, generation, counter) = unsafe {
        (
            ptr::addr_of!((*model).tag).read(),
            ptr::addr_of!((*model).generation).read(),
            counter.read(),
        )
    };
    if tag != MODEL_TAG || generation != mg || counter != wg {
        return Err(INTERAUG_ERR_STALE);
    }
    // SAFETY: the slot holds a live playback whose model was not loaded
    // again and whose workspace no newer playback took, so its `&Model`
    // and `&mut Workspace` are still the only users of that memory; the
    // caller does not use this handle from two places at once.
    Ok(unsafe { &mut *slot })
}

/// The latents of a start call: `NULL` is zero latents.
///
/// # Safety
/// `seed` is `NULL` or points to a readable `uint64_t`.
unsafe fn latents(seed: *const u64) -> Result<Latents<'static>, interaug_status> {
    if seed.is_null() {
        return Ok(Latents::Zero);
    }
    check_ptr(seed)?;
    // SAFETY: non-null, aligned (checked), readable (the caller's part).
    Ok(Latents::Seeded(unsafe { seed.read() }))
}

/// Checks the workspace buffer, bumps its counter and zeroes the
/// runtime's part: `(workspace, counter, generation)`. Called only after
/// every other check of a start call passed, since it ends whatever
/// playback used the buffer before.
///
/// # Safety
/// `ws` is `NULL` or points to `len` writable bytes that outlive the
/// playback and that nothing else uses meanwhile.
unsafe fn take_workspace(
    ws: *mut c_void,
    len: usize,
) -> Result<(&'static mut CWorkspace, *const u32, u32), interaug_status> {
    if ws.is_null() {
        return Err(INTERAUG_ERR_NULL);
    }
    if !(ws as usize).is_multiple_of(INTERAUG_WORKSPACE_ALIGN) {
        return Err(INTERAUG_ERR_MISALIGNED);
    }
    if len < INTERAUG_WORKSPACE_BYTES {
        return Err(INTERAUG_ERR_BUFFER_TOO_SMALL);
    }
    let counter = ws.cast::<u32>();
    // SAFETY: `ws` is non-null, 4-aligned and at least
    // `INTERAUG_WORKSPACE_BYTES` long (checked), the counter is its first
    // four bytes, and the caller gives us the buffer.
    let generation = unsafe {
        let g = counter.read().wrapping_add(1);
        counter.write(g);
        g
    };
    // SAFETY: the runtime's part starts `INTERAUG_WORKSPACE_HEADER_BYTES`
    // (a multiple of its alignment) in and is `size_of::<CWorkspace>()`
    // long, which is the rest of `INTERAUG_WORKSPACE_BYTES` (asserted at
    // compile time); zeroing it makes it a valid `Workspace` (arrays of
    // integers), and no older playback uses it any more: the counter just
    // moved on, so any older one is refused from now on.
    let w = unsafe {
        let w = ws
            .cast::<u8>()
            .add(INTERAUG_WORKSPACE_HEADER_BYTES)
            .cast::<CWorkspace>();
        w.write_bytes(0, 1);
        &mut *w
    };
    Ok((w, counter.cast_const(), generation))
}

/// The start calls' common part: checks `pb`, `model` and `template_index`.
///
/// # Safety
/// As [`loaded`] for `m`; `pb` is `NULL` or writable.
unsafe fn begin(
    pb: *mut interaug_playback_t,
    m: *const interaug_model_t,
    template_index: u32,
) -> Result<&'static ModelSlot, interaug_status> {
    check_ptr(pb)?;
    // SAFETY: the caller's contract for `m`.
    let slot = unsafe { loaded(m)? };
    if template_index as usize >= slot.model.tensors().templates.len() {
        return Err(INTERAUG_ERR_TEMPLATE);
    }
    Ok(slot)
}

/// Writes the started playback into `pb`.
///
/// # Safety
/// `pb` is non-null, aligned (checked by [`begin`]) and writable.
unsafe fn finish(
    pb: *mut interaug_playback_t,
    slot: &'static ModelSlot,
    counter: *const u32,
    generation: u32,
    run: Result<Run, TaskError>,
) -> interaug_status {
    let run = match run {
        Ok(r) => r,
        Err(e) => return task_status(e),
    };
    let s = PlaybackSlot {
        tag: PLAYBACK_TAG,
        model_generation: slot.generation,
        workspace_generation: generation,
        joints: slot.model.sizes().joints as u32,
        pos_frac: slot.model.pos_frac(),
        model: slot,
        counter,
        run,
    };
    // SAFETY: `pb` is non-null and aligned (checked in `begin`), big
    // enough (asserted at compile time) and the caller's to write; the
    // old contents need no drop (a playback only borrows).
    unsafe { pb.cast::<PlaybackSlot>().write(s) };
    INTERAUG_OK
}

// ----------------------------------------------------------- the C API

/// The library version, `"major.minor.patch"` (a static NUL-terminated
/// string; the `INTERAUG_VERSION_*` macros are the header's).
#[no_mangle]
pub extern "C" fn interaug_version() -> *const c_char {
    concat!(env!("CARGO_PKG_VERSION"), "\0").as_ptr().cast()
}

/// The workspace buffer this build needs ([`INTERAUG_WORKSPACE_BYTES`]),
/// for checking at run time that the header and the library agree.
#[no_mangle]
pub extern "C" fn interaug_workspace_bytes() -> usize {
    INTERAUG_WORKSPACE_BYTES
}

/// A static NUL-terminated English description of `status` (also of codes
/// this library does not know: "unknown status").
#[no_mangle]
pub extern "C" fn interaug_status_str(status: interaug_status) -> *const c_char {
    let s: &core::ffi::CStr = match status {
        INTERAUG_OK => c"ok",
        INTERAUG_PENDING => c"pending: the budget ran out, call again",
        INTERAUG_ERR_NULL => c"a required pointer is NULL",
        INTERAUG_ERR_MISALIGNED => c"a buffer is not aligned for its type",
        INTERAUG_ERR_BUFFER_TOO_SMALL => c"a buffer is shorter than needed",
        INTERAUG_ERR_NOT_LOADED => c"the model handle holds no loaded model",
        INTERAUG_ERR_STALE => {
            c"the playback was never started, its model was loaded again, or its workspace was taken by a newer playback"
        }
        INTERAUG_ERR_ARGUMENT => c"an argument is out of range",
        INTERAUG_ERR_BLOB_TRUNCATED => c"blob truncated",
        INTERAUG_ERR_BLOB_MAGIC => c"not an interaug blob (magic)",
        INTERAUG_ERR_BLOB_VERSION => c"blob format version not supported by this library",
        INTERAUG_ERR_BLOB_CRC => c"blob CRC mismatch: corrupt blob",
        INTERAUG_ERR_BLOB_MALFORMED => c"blob malformed: a section, size, shape or format is wrong",
        INTERAUG_ERR_BLOB_TOO_LARGE => {
            c"the model needs more workspace or capacity than this library was built for"
        }
        INTERAUG_ERR_TEMPLATE => c"no template with this index",
        INTERAUG_ERR_BONE_SCALES => c"the bone scales are not J - 1 values",
        INTERAUG_ERR_NO_FRAMES => c"the adaptation input has no frames",
        INTERAUG_ERR_NOT_STARTED => c"the playback's start-up is not done",
        INTERAUG_ERR_FINISHED => c"the playback returned its last frame",
        _ => c"unknown status",
    };
    s.as_ptr()
}

/// The workspace buffer a blob needs (the counter included), whether or
/// not this build can load it: for sizing a buffer, and to explain
/// [`INTERAUG_ERR_BLOB_TOO_LARGE`]. The blob's header, CRC and every size
/// are checked as by [`interaug_model_load`], not the capacity.
///
/// # Safety
/// `blob` points to `len` readable bytes; `bytes` is writable.
#[no_mangle]
pub unsafe extern "C" fn interaug_blob_workspace_bytes(
    blob: *const u8,
    len: usize,
    bytes: *mut usize,
) -> interaug_status {
    status_of((|| {
        if blob.is_null() {
            return Err(INTERAUG_ERR_NULL);
        }
        check_ptr(bytes)?;
        if len > isize::MAX as usize {
            return Err(INTERAUG_ERR_ARGUMENT);
        }
        // SAFETY: non-null, `len ≤ isize::MAX`, readable for `len` bytes
        // during this call (the caller's part); only read.
        let b = unsafe { core::slice::from_raw_parts(blob, len) };
        let (config, tensors) = format::parse(b).map_err(load_status)?;
        let sizes: Sizes =
            format::validate(&config, &tensors, usize::MAX, usize::MAX).map_err(load_status)?;
        // SAFETY: non-null, aligned (checked), writable (the caller's part).
        unsafe { bytes.write(workspace_buffer_bytes(&sizes)) };
        Ok(())
    })())
}

/// Loads `blob` into `model`: checks its header, version, CRC, every
/// shape, length and format, and that it fits this build's workspace, once;
/// after that no task can fail except on its own inputs. The model borrows
/// the blob: keep the blob (flash, or RAM you never change) as long as the
/// model is used. Loading into a handle that held a model ends every
/// playback of the old one ([`INTERAUG_ERR_STALE`]), whether or not the
/// new load succeeds.
///
/// Errors: `INTERAUG_ERR_NULL`, `_MISALIGNED` (the handle),
/// `INTERAUG_ERR_BLOB_*` (the blob). The blob needs no alignment.
///
/// # Safety
/// `model` points to a writable `interaug_model_t` that stays put while
/// playbacks use it; `blob` to `len` bytes that outlive the model.
#[no_mangle]
pub unsafe extern "C" fn interaug_model_load(
    model: *mut interaug_model_t,
    blob: *const u8,
    len: usize,
) -> interaug_status {
    if let Err(s) = check_ptr(model) {
        return s;
    }
    let slot = model.cast::<ModelSlot>();
    // SAFETY: non-null, aligned (checked), `ModelSlot` fits (asserted);
    // plain `u32` fields, valid for any bits.
    let (tag, old) = unsafe {
        (
            ptr::addr_of!((*slot).tag).read(),
            ptr::addr_of!((*slot).generation).read(),
        )
    };
    let generation = if tag == MODEL_TAG || tag == FAILED_TAG {
        old.wrapping_add(1)
    } else {
        1
    };
    let fail = |s: interaug_status| {
        // SAFETY: as above; writing the plain fields only, so a stale
        // playback's `&Model` is never read through again (its generation
        // no longer matches).
        unsafe {
            ptr::addr_of_mut!((*slot).tag).write(FAILED_TAG);
            ptr::addr_of_mut!((*slot).generation).write(generation);
        }
        s
    };
    if blob.is_null() {
        return fail(INTERAUG_ERR_NULL);
    }
    if len > isize::MAX as usize {
        return fail(INTERAUG_ERR_ARGUMENT);
    }
    // SAFETY: non-null, `len ≤ isize::MAX`, and the caller keeps the `len`
    // bytes unchanged for as long as the model is used (the header's
    // contract), which is what `'static` stands for here.
    let bytes: &'static [u8] = unsafe { core::slice::from_raw_parts(blob, len) };
    let m = match CModel::from_blob(bytes) {
        Ok(m) => m,
        Err(e) => return fail(load_status(e)),
    };
    if m.check_playback().is_err() {
        return fail(INTERAUG_ERR_BLOB_TOO_LARGE);
    }
    let s = ModelSlot {
        tag: MODEL_TAG,
        generation,
        model: m,
    };
    // SAFETY: non-null, aligned, large enough (checked and asserted); the
    // old contents need no drop (a model only borrows).
    unsafe { slot.write(s) };
    INTERAUG_OK
}

/// The loaded model's sizes, formats and checksum.
///
/// # Safety
/// `model` is `NULL` or a live `interaug_model_t`; `info` is writable.
#[no_mangle]
pub unsafe extern "C" fn interaug_model_info(
    model: *const interaug_model_t,
    info: *mut interaug_model_info_t,
) -> interaug_status {
    status_of((|| {
        check_ptr(info)?;
        // SAFETY: the caller's contract for `model`.
        let slot = unsafe { loaded(model)? };
        let m = &slot.model;
        let s = m.sizes();
        let i = interaug_model_info_t {
            joints: s.joints as u32,
            bones: s.joints.saturating_sub(1) as u32,
            hidden: s.hidden as u32,
            condition: s.condition as u32,
            templates: m.tensors().templates.len() as u32,
            fps: m.config().fps,
            pos_frac: m.pos_frac(),
            scale_frac: m.tensors().ggru1.cond_frac,
            format_version: m.header().version,
            crc: m.header().crc,
            blob_bytes: m.flash_bytes(),
            workspace_bytes: workspace_buffer_bytes(&s),
        };
        // SAFETY: non-null, aligned (checked), writable (the caller's part).
        unsafe { info.write(i) };
        Ok(())
    })())
}

/// Template `index`'s name and frame count.
///
/// # Safety
/// As [`interaug_model_info`].
#[no_mangle]
pub unsafe extern "C" fn interaug_model_template(
    model: *const interaug_model_t,
    index: u32,
    out: *mut interaug_template_t,
) -> interaug_status {
    status_of((|| {
        check_ptr(out)?;
        // SAFETY: the caller's contract for `model`.
        let slot = unsafe { loaded(model)? };
        let t = slot
            .model
            .template(index as usize)
            .ok_or(INTERAUG_ERR_TEMPLATE)?;
        let v = interaug_template_t {
            name: t.name.as_ptr().cast(),
            name_len: t.name.len(),
            frames: t.frames,
        };
        // SAFETY: non-null, aligned (checked), writable (the caller's part).
        unsafe { out.write(v) };
        Ok(())
    })())
}

/// The index of the template called `name` (`len` bytes, no NUL needed).
///
/// # Safety
/// As [`interaug_model_info`]; `name` points to `len` readable bytes.
#[no_mangle]
pub unsafe extern "C" fn interaug_model_find_template(
    model: *const interaug_model_t,
    name: *const c_char,
    len: usize,
    index: *mut u32,
) -> interaug_status {
    status_of((|| {
        check_ptr(index)?;
        if name.is_null() {
            return Err(INTERAUG_ERR_NULL);
        }
        if len > isize::MAX as usize {
            return Err(INTERAUG_ERR_ARGUMENT);
        }
        // SAFETY: the caller's contract for `model`.
        let slot = unsafe { loaded(model)? };
        // SAFETY: non-null, `len ≤ isize::MAX`, readable during this call.
        let want = unsafe { core::slice::from_raw_parts(name.cast::<u8>(), len) };
        let i = slot
            .model
            .tensors()
            .templates
            .iter()
            .position(|t| t.name.as_bytes() == want)
            .ok_or(INTERAUG_ERR_TEMPLATE)?;
        // SAFETY: non-null, aligned (checked), writable.
        unsafe { index.write(i as u32) };
        Ok(())
    })())
}

/// Millimetres to the model's `int16_t` positions (`pos_frac` fraction
/// bits of a metre), for an adaptation's B motion: `mm · 2^pos_frac /
/// 1000` in `float`, rounded half up, saturated. `mm` and `q` may not
/// overlap.
///
/// # Safety
/// As [`interaug_model_info`]; `mm` readable and `q` writable for `count`
/// values.
#[no_mangle]
pub unsafe extern "C" fn interaug_model_mm_to_q(
    model: *const interaug_model_t,
    mm: *const f32,
    q: *mut i16,
    count: usize,
) -> interaug_status {
    status_of((|| {
        check_ptr(mm)?;
        check_ptr(q)?;
        if count > isize::MAX as usize / size_of::<f32>() {
            return Err(INTERAUG_ERR_ARGUMENT);
        }
        // SAFETY: the caller's contract for `model`.
        let slot = unsafe { loaded(model)? };
        let frac = slot.model.pos_frac();
        if frac > 15 {
            return Err(INTERAUG_ERR_ARGUMENT);
        }
        let per_mm = f32::from(1u16 << frac) / 1000.0;
        for i in 0..count {
            // SAFETY: `i < count`, both arrays hold `count` values (the
            // caller's part), non-null and aligned (checked).
            unsafe {
                let v = mm.add(i).read();
                let out = if v.is_finite() {
                    to_fixed(v * per_mm, 0)
                } else {
                    0
                };
                q.add(i).write(out);
            }
        }
        Ok(())
    })())
}

/// Starts a generation on template `template_index`: `B_s` sampled by MLP2 from
/// `z_s`, then as a retargeting. `seed` `NULL`: zero latents; else the
/// seeded sampler's (`docs/SAMPLER.md`). No work yet: drive it with
/// [`interaug_playback_poll_start`] and [`interaug_playback_poll_next`].
///
/// `workspace` (`workspace_len ≥ INTERAUG_WORKSPACE_BYTES`, aligned to
/// `INTERAUG_WORKSPACE_ALIGN`) belongs to this playback until another one
/// is started on it; every check is made before it is touched, so a
/// failed start leaves a running playback on it intact.
///
/// # Safety
/// `pb` writable and kept in place; `model` a loaded model that outlives
/// the playback; `workspace` `workspace_len` writable bytes that outlive
/// it and that nothing else uses; `seed` `NULL` or readable.
#[no_mangle]
pub unsafe extern "C" fn interaug_playback_generate(
    pb: *mut interaug_playback_t,
    model: *const interaug_model_t,
    workspace: *mut c_void,
    workspace_len: usize,
    template_index: u32,
    seed: *const u64,
) -> interaug_status {
    status_of((|| {
        // SAFETY: the caller's contract for `pb`, `model` and `seed`.
        let (slot, lat) = unsafe { (begin(pb, model, template_index)?, latents(seed)?) };
        // SAFETY: the caller's contract for `workspace`.
        let (ws, counter, g) = unsafe { take_workspace(workspace, workspace_len)? };
        let run = Playback::generate(&slot.model, ws, template_index as usize, lat).map(Run::Clip);
        // SAFETY: `pb` checked by `begin`.
        match unsafe { finish(pb, slot, counter, g, run) } {
            INTERAUG_OK => Ok(()),
            s => Err(s),
        }
    })())
}

/// The retargeting's common part, on `J − 1` fixed-point scales.
///
/// # Safety
/// As [`interaug_playback_generate`].
unsafe fn retarget_q(
    pb: *mut interaug_playback_t,
    slot: &'static ModelSlot,
    workspace: *mut c_void,
    workspace_len: usize,
    template_index: u32,
    b_s: &[i16],
    frac: u8,
    lat: Latents<'static>,
) -> Result<(), interaug_status> {
    if frac > 15 {
        return Err(INTERAUG_ERR_ARGUMENT);
    }
    if b_s.len() != slot.model.sizes().joints.saturating_sub(1) {
        return Err(INTERAUG_ERR_BONE_SCALES);
    }
    // SAFETY: the caller's contract for `workspace`.
    let (ws, counter, g) = unsafe { take_workspace(workspace, workspace_len)? };
    let run =
        Playback::retarget(&slot.model, ws, template_index as usize, b_s, frac, lat).map(Run::Clip);
    // SAFETY: `pb` checked by `begin` (the caller ran it).
    match unsafe { finish(pb, slot, counter, g, run) } {
        INTERAUG_OK => Ok(()),
        s => Err(s),
    }
}

/// Starts a retargeting with B's bone scales `b_s` as `int16_t` with
/// `frac` fraction bits (`count = J − 1` values, bone `k` joining
/// `parents[k+1]` to joint `k+1`); the exact inputs of the runtime's
/// `Playback::retarget`. Otherwise as [`interaug_playback_generate`].
///
/// # Safety
/// As [`interaug_playback_generate`]; `b_s` readable for `count` values
/// during the call.
#[no_mangle]
pub unsafe extern "C" fn interaug_playback_retarget_q(
    pb: *mut interaug_playback_t,
    model: *const interaug_model_t,
    workspace: *mut c_void,
    workspace_len: usize,
    template_index: u32,
    b_s: *const i16,
    count: usize,
    frac: u8,
    seed: *const u64,
) -> interaug_status {
    status_of((|| {
        // SAFETY: the caller's contract for `pb`, `model` and `seed`.
        let (slot, lat) = unsafe { (begin(pb, model, template_index)?, latents(seed)?) };
        check_ptr(b_s)?;
        if count > MAX_JOINTS {
            return Err(INTERAUG_ERR_BONE_SCALES);
        }
        // SAFETY: non-null, aligned (checked), `count ≤ MAX_JOINTS`, readable
        // during this call (the caller's part); the playback copies them.
        let v = unsafe { core::slice::from_raw_parts(b_s, count) };
        // SAFETY: the caller's contract, forwarded.
        unsafe {
            retarget_q(
                pb,
                slot,
                workspace,
                workspace_len,
                template_index,
                v,
                frac,
                lat,
            )
        }
    })())
}

/// Starts a retargeting with B's bone scales as `float` ratios
/// (`count = J − 1`, 1.0 = the template's length), rounded half up to the
/// blob's `scale_frac` as the host does. Otherwise as
/// [`interaug_playback_generate`]. A scale that is not finite is
/// `INTERAUG_ERR_ARGUMENT`.
///
/// # Safety
/// As [`interaug_playback_generate`]; `scales` readable for `count` values
/// during the call.
#[no_mangle]
pub unsafe extern "C" fn interaug_playback_retarget(
    pb: *mut interaug_playback_t,
    model: *const interaug_model_t,
    workspace: *mut c_void,
    workspace_len: usize,
    template_index: u32,
    scales: *const f32,
    count: usize,
    seed: *const u64,
) -> interaug_status {
    status_of((|| {
        // SAFETY: the caller's contract for `pb`, `model` and `seed`.
        let (slot, lat) = unsafe { (begin(pb, model, template_index)?, latents(seed)?) };
        check_ptr(scales)?;
        let bones = slot.model.sizes().joints.saturating_sub(1);
        if count != bones {
            return Err(INTERAUG_ERR_BONE_SCALES);
        }
        let frac = scale_frac(slot)?;
        let mut q = [0i16; MAX_JOINTS];
        for (i, d) in q.iter_mut().enumerate().take(count) {
            // SAFETY: `i < count`, readable for `count` values (the
            // caller's part), non-null and aligned (checked).
            let x = unsafe { scales.add(i).read() };
            if !x.is_finite() {
                return Err(INTERAUG_ERR_ARGUMENT);
            }
            *d = to_fixed(x, frac);
        }
        let v = q.get(..count).ok_or(INTERAUG_ERR_BONE_SCALES)?;
        // SAFETY: the caller's contract, forwarded.
        unsafe {
            retarget_q(
                pb,
                slot,
                workspace,
                workspace_len,
                template_index,
                v,
                frac,
                lat,
            )
        }
    })())
}

/// Starts a retargeting with every bone of B scaled by `scale`, except the
/// zero-length bones (a joint on its parent in B's template at frame 0:
/// in the CMU skeleton the hip joints, lower back, neck and shoulders),
/// which get what the model was trained with, as in `interaug run
/// --scale`: 1, or for a blob whose `zero_bone_scale` is `parent` their
/// parent joint's scale (`scale`, or 1 on the root). Otherwise as
/// [`interaug_playback_retarget`].
///
/// # Safety
/// As [`interaug_playback_generate`].
#[no_mangle]
pub unsafe extern "C" fn interaug_playback_retarget_uniform(
    pb: *mut interaug_playback_t,
    model: *const interaug_model_t,
    workspace: *mut c_void,
    workspace_len: usize,
    template_index: u32,
    scale: f32,
    seed: *const u64,
) -> interaug_status {
    status_of((|| {
        // SAFETY: the caller's contract for `pb`, `model` and `seed`.
        let (slot, lat) = unsafe { (begin(pb, model, template_index)?, latents(seed)?) };
        if !scale.is_finite() {
            return Err(INTERAUG_ERR_ARGUMENT);
        }
        let frac = scale_frac(slot)?;
        let m = &slot.model;
        let tpl = m
            .template(template_index as usize)
            .ok_or(INTERAUG_ERR_TEMPLATE)?;
        let parents = m.config().parents;
        let inherit = m.config().zero_bone_scale == format::ZERO_BONE_PARENT;
        let bones = m.sizes().joints.saturating_sub(1);
        let (one, x) = (to_fixed(1.0, frac), to_fixed(scale, frac));
        let at = |j: usize, c: usize| read_i16(tpl.q_b, 3 * j + c);
        let mut q = [0i16; MAX_JOINTS];
        for k in 0..bones.min(MAX_JOINTS) {
            let p = usize::from(parents.get(k + 1).copied().unwrap_or(0));
            let zero = (0..3).all(|c| at(k + 1, c) == at(p, c));
            // In bone order: a parent joint's bone (p − 1 < k) is set first.
            let v = match (zero, inherit) {
                (false, _) => x,
                (true, true) if p > 0 => q.get(p - 1).copied().unwrap_or(one),
                (true, _) => one,
            };
            if let Some(d) = q.get_mut(k) {
                *d = v;
            }
        }
        let v = q.get(..bones).ok_or(INTERAUG_ERR_BONE_SCALES)?;
        // SAFETY: the caller's contract, forwarded.
        unsafe {
            retarget_q(
                pb,
                slot,
                workspace,
                workspace_len,
                template_index,
                v,
                frac,
                lat,
            )
        }
    })())
}

/// Starts an adaptation of A to the B motion `frames` (`count` frames of
/// `3 J` `int16_t` positions at `pos_frac`, frame after frame; see
/// [`interaug_model_mm_to_q`]). The array is read during the start-up and
/// again frame by frame, so it must outlive the playback. Otherwise as
/// [`interaug_playback_generate`].
///
/// # Safety
/// As [`interaug_playback_generate`]; `frames` readable for `count · 3 J`
/// values, unchanged, for as long as the playback runs.
#[no_mangle]
pub unsafe extern "C" fn interaug_playback_adapt(
    pb: *mut interaug_playback_t,
    model: *const interaug_model_t,
    workspace: *mut c_void,
    workspace_len: usize,
    template_index: u32,
    frames: *const i16,
    count: u32,
    seed: *const u64,
) -> interaug_status {
    status_of((|| {
        // SAFETY: the caller's contract for `pb`, `model` and `seed`.
        let (slot, lat) = unsafe { (begin(pb, model, template_index)?, latents(seed)?) };
        check_ptr(frames)?;
        if count == 0 {
            return Err(INTERAUG_ERR_NO_FRAMES);
        }
        let frame_len = 3 * slot.model.sizes().joints;
        let n = (count as usize)
            .checked_mul(frame_len)
            .filter(|&n| n <= isize::MAX as usize / size_of::<i16>())
            .ok_or(INTERAUG_ERR_ARGUMENT)?;
        // SAFETY: non-null, aligned (checked), `n` values fit in `isize`
        // bytes (checked), and the caller keeps them readable and unchanged
        // for the playback's life, which `'static` stands for here.
        let values: &'static [i16] = unsafe { core::slice::from_raw_parts(frames, n) };
        let src = Frames {
            values,
            frames: count,
            frame_len,
        };
        // SAFETY: the caller's contract for `workspace`.
        let (ws, counter, g) = unsafe { take_workspace(workspace, workspace_len)? };
        let run =
            Playback::adapt(&slot.model, ws, template_index as usize, src, lat).map(Run::Adapt);
        // SAFETY: `pb` checked by `begin`.
        match unsafe { finish(pb, slot, counter, g, run) } {
            INTERAUG_OK => Ok(()),
            s => Err(s),
        }
    })())
}

/// The start-up's outputs to a C sink.
struct CSink(Option<interaug_sink_t>);

impl FrameSink for CSink {
    fn frame(&mut self, who: Character, t: u32, frame: &[i16]) {
        if let Some(f) = self.0.and_then(|s| s.frame.map(|f| (s.user, f))) {
            let who = match who {
                Character::A => INTERAUG_CHARACTER_A,
                Character::B => INTERAUG_CHARACTER_B,
            };
            // SAFETY: the caller's callback; `frame` is valid for
            // `frame.len()` values during the call, as documented.
            unsafe { (f.1)(f.0, who, t, frame.as_ptr(), frame.len()) }
        }
    }
    fn bone_scales(&mut self, b_s: &[i16], frac: u8) {
        if let Some(f) = self.0.and_then(|s| s.bone_scales.map(|f| (s.user, f))) {
            // SAFETY: as in `frame`.
            unsafe { (f.1)(f.0, b_s.as_ptr(), b_s.len(), frac) }
        }
    }
    fn condition(&mut self, c_b: &[i16], frac: u8) {
        if let Some(f) = self.0.and_then(|s| s.condition.map(|f| (s.user, f))) {
            // SAFETY: as in `frame`.
            unsafe { (f.1)(f.0, c_b.as_ptr(), c_b.len(), frac) }
        }
    }
}

/// Runs start-up slices (MLP2 in a generation, B's whole rollout through
/// the condition encoder, `c_B`) while they fit in `budget` work units
/// (always at least one; [`INTERAUG_BUDGET_UNBOUNDED`] finishes it):
/// `INTERAUG_OK` once the start-up is done (at once if it was),
/// `INTERAUG_PENDING` while there is more. `sink` (may be `NULL`) gets
/// what the start-up emits; pass the same one to every call.
///
/// # Safety
/// `pb` a started playback (or `NULL`); `sink` `NULL` or readable, its
/// callbacks callable.
#[no_mangle]
pub unsafe extern "C" fn interaug_playback_poll_start(
    pb: *mut interaug_playback_t,
    budget: u32,
    sink: *const interaug_sink_t,
) -> interaug_status {
    // SAFETY: the caller's contract for `pb`.
    let slot = match unsafe { started(pb) } {
        Ok(s) => s,
        Err(e) => return e,
    };
    let sink = if sink.is_null() {
        None
    } else {
        if let Err(e) = check_ptr(sink) {
            return e;
        }
        // SAFETY: non-null, aligned (checked), readable (the caller's part);
        // a copy, so the caller's struct need not outlive the call.
        Some(unsafe { sink.read() })
    };
    let mut s = CSink(sink);
    let ready = with_run!(&mut slot.run, p => p.poll_start(budget, &mut s).is_ready());
    if ready {
        INTERAUG_OK
    } else {
        INTERAUG_PENDING
    }
}

/// Copies `src` to `dst` (if non-null) as `int16_t` and to `mm` (if
/// non-null) as millimetres.
///
/// # Safety
/// `dst` / `mm` are `NULL` or hold `src.len()` values (checked by the
/// caller against `capacity`), aligned.
unsafe fn put(src: &[i16], dst: *mut i16, mm: *mut f32, scale: f32) {
    for (i, &v) in src.iter().enumerate() {
        // SAFETY: `i < src.len() ≤ capacity` (the caller checked it), the
        // arrays are aligned (checked) and writable for `capacity` values
        // (the C caller's part).
        unsafe {
            if !dst.is_null() {
                dst.add(i).write(v);
            }
            if !mm.is_null() {
                mm.add(i).write(f32::from(v) * scale);
            }
        }
    }
}

/// Runs slices of the next frame while they fit in `budget` work units
/// (at least one): `INTERAUG_OK` with frame `out->t` written to the
/// arrays `out` names, `INTERAUG_PENDING` while it is not complete.
/// Errors: `INTERAUG_ERR_NOT_STARTED` before the start-up is done,
/// `INTERAUG_ERR_FINISHED` after the last frame, and, before any work,
/// `_NULL` (`out`), `_MISALIGNED`, `_BUFFER_TOO_SMALL` (`capacity < 3 J`
/// with a non-`NULL` array).
///
/// # Safety
/// `pb` a started playback (or `NULL`); `out` `NULL` or readable and
/// writable, its non-`NULL` arrays writable for `capacity` values.
#[no_mangle]
pub unsafe extern "C" fn interaug_playback_poll_next(
    pb: *mut interaug_playback_t,
    budget: u32,
    out: *mut interaug_frame_t,
) -> interaug_status {
    // SAFETY: the caller's contract for `pb`.
    let slot = match unsafe { started(pb) } {
        Ok(s) => s,
        Err(e) => return e,
    };
    if let Err(e) = check_ptr(out) {
        return e;
    }
    // SAFETY: non-null, aligned (checked), readable (the caller's part).
    let mut o = unsafe { out.read() };
    let need = 3 * slot.joints as usize;
    let arrays = [
        (
            o.a.is_null(),
            (o.a as usize).is_multiple_of(align_of::<i16>()),
        ),
        (
            o.b.is_null(),
            (o.b as usize).is_multiple_of(align_of::<i16>()),
        ),
        (
            o.a_mm.is_null(),
            (o.a_mm as usize).is_multiple_of(align_of::<f32>()),
        ),
        (
            o.b_mm.is_null(),
            (o.b_mm as usize).is_multiple_of(align_of::<f32>()),
        ),
    ];
    for (null, aligned) in arrays {
        if !null && !aligned {
            return INTERAUG_ERR_MISALIGNED;
        }
        if !null && o.capacity < need {
            return INTERAUG_ERR_BUFFER_TOO_SMALL;
        }
    }
    let scale = mm_per_step(slot.pos_frac);
    let cap = o.capacity;
    let status = with_run!(&mut slot.run, p => match p.poll_next(budget) {
        Ok(Poll::Ready(f)) => {
            if f.a.len() > cap || f.b.len() > cap {
                return INTERAUG_ERR_BUFFER_TOO_SMALL;
            }
            // SAFETY: lengths checked against `capacity` just above, the
            // arrays' alignment before the work.
            unsafe {
                put(f.a, o.a, o.a_mm, scale);
                put(f.b, o.b, o.b_mm, scale);
            }
            o.t = f.t;
            o.a_count = f.a.len() as u32;
            o.b_count = f.b.len() as u32;
            INTERAUG_OK
        }
        Ok(Poll::Pending) => INTERAUG_PENDING,
        Err(e) => task_status(e),
    });
    if status == INTERAUG_OK {
        // SAFETY: as the read above; writable (the caller's part).
        unsafe { out.write(o) };
    }
    status
}

/// Where the playback is: frame counts, position, work units.
///
/// # Safety
/// `pb` a started playback (or `NULL`); `info` writable.
#[no_mangle]
pub unsafe extern "C" fn interaug_playback_info(
    pb: *const interaug_playback_t,
    info: *mut interaug_playback_info_t,
) -> interaug_status {
    status_of((|| {
        check_ptr(info)?;
        // SAFETY: the caller's contract for `pb`; only read through.
        let slot = unsafe { started(pb.cast_mut())? };
        let i = with_run!(&slot.run, p => interaug_playback_info_t {
            frames: p.frames(),
            frames_a: p.frames_a(),
            frames_b: p.frames_b(),
            position: p.position(),
            last_units: p.last_units(),
            max_slice_units: p.max_slice_units(),
            started: p.is_started(),
            finished: p.is_finished(),
        });
        // SAFETY: non-null, aligned (checked), writable (the caller's part).
        unsafe { info.write(i) };
        Ok(())
    })())
}

/// The link check's canary: an out-of-bounds index the compiler cannot
/// rule out, so a `link-check-canary` build must fail to link.
#[cfg(feature = "link-check-canary")]
#[no_mangle]
pub extern "C" fn interaug_canary(i: usize) -> u8 {
    let table = [1u8, 2, 3];
    #[allow(clippy::indexing_slicing)]
    table[i]
}
