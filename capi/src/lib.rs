//! `interaug-capi`: the C API of the interaug runtime, a `no_std`
//! `staticlib` (`libinteraug_capi.a`) with a generated header,
//! `capi/include/interaug.h`. See `capi/README.md` for building, linking
//! and a complete C program.
//!
//! ```text
//! blob (flash) ──► interaug_model_load(&model, blob, len)        checks it once
//!   interaug_playback_retarget(&pb, &model, ws, sizeof ws, …)    a task, no work yet
//!   interaug_playback_poll_start(&pb, budget, &sink)             start-up, in slices
//!   interaug_playback_poll_next(&pb, budget, &frame)             one frame of B and A
//! ```
//!
//! # Memory: the caller owns all of it
//!
//! No allocator, no static state. The C side provides
//!
//! - the blob (`const uint8_t *`, any alignment), which must outlive the
//!   model;
//! - an [`interaug_model_t`] and an [`interaug_playback_t`]: opaque structs
//!   of fixed size (the header declares them, so they can be statics or
//!   locals); they hold a `Model` and a `Playback` of the runtime, which
//!   borrow the blob, the model and the workspace, so they must not be
//!   copied or moved once initialized;
//! - the workspace: a byte buffer of [`INTERAUG_WORKSPACE_BYTES`] (also
//!   [`interaug_workspace_bytes`]), aligned to [`INTERAUG_WORKSPACE_ALIGN`].
//!   Its first four bytes are a counter of the playbacks started on it, so
//!   a playback whose workspace was taken by a newer one is refused
//!   ([`INTERAUG_ERR_STALE`]) rather than run on someone else's state.
//!
//! The runtime sizes its workspace at compile time (`Workspace<N16, N32>`),
//! so this library has one workspace capacity, chosen when it is built:
//! by default the larger of the two shipped models' needs (cmu25-paper's),
//! with the feature `capacity-cmu25-small` cmu25-small's (and
//! `INTERAUG_CAPACITY_CMU25_SMALL` defined before including the header).
//! A blob that needs more is refused at load time
//! ([`INTERAUG_ERR_BLOB_TOO_LARGE`]; [`interaug_blob_workspace_bytes`] says
//! how much it needs). The need of each shipped model is a macro
//! ([`INTERAUG_CMU25_SMALL_WORKSPACE_BYTES`],
//! [`INTERAUG_CMU25_PAPER_WORKSPACE_BYTES`]), checked at compile time
//! against the runtime's `Sizes`.
//!
//! # Errors, never undefined behaviour or panics, for what can be checked
//!
//! Every function returns an [`interaug_status`]: [`INTERAUG_OK`],
//! [`INTERAUG_PENDING`] (a bounded call that has more to do) or a negative
//! error; [`interaug_status_str`] names it. A `NULL` pointer, a short or
//! misaligned buffer, a handle that was never loaded, a corrupt blob, a bad
//! task input, a call out of order: each is an error code. What C cannot
//! let a library check (a pointer to memory that is not there, a handle
//! copied with `memcpy`, a blob freed under a model) stays the caller's
//! part, as the header documents function by function. No exported
//! function can panic: the `link-check` build proves it at link time
//! (`capi/README.md`). Not thread-safe: one thread (or one RTOS task) per
//! model, playback and workspace at a time; different ones are independent.
//!
//! # Numbers
//!
//! Positions come out as the runtime's integers (`int16_t` with the
//! model's `pos_frac` fraction bits, metres: the exact bits the digests
//! hash) and, if asked, as `float` millimetres (exact: `q · 1000 / 2^frac`
//! needs at most 22 significant bits). Bone scales go in as `float`
//! (rounded half up to the blob's fixed point, as the host does) or as
//! `int16_t` with their fraction bits.
//!
//! # Features
//!
//! - `capacity-cmu25-small`: the workspace capacity of cmu25-small only
//!   (above).
//! - `link-check`, `link-check-canary`: the no-panic link check and its
//!   canary (bare-metal builds only; `capi/README.md`).
//!
//! No feature changes numerics. On a bare-metal target (`target_os =
//! "none"`) the crate provides the panic handler (a `udf` trap on Arm,
//! unreachable in practice: see above); elsewhere (the host tests, a host
//! staticlib) it links `std` for that alone and uses only `core`.
#![no_std]
#![deny(missing_docs)]
#![allow(non_camel_case_types)]

#[cfg(not(target_os = "none"))]
extern crate std;

pub mod ffi;
#[cfg(target_os = "none")]
mod panic;

use interaug_runtime::format::Sizes;

pub use ffi::*;

/// What every function returns: [`INTERAUG_OK`] (0), [`INTERAUG_PENDING`]
/// (1) or a negative `INTERAUG_ERR_*`. An `int32_t`, not a C `enum`, so
/// its size does not depend on `-fshort-enums`.
pub type interaug_status = i32;

/// Done.
pub const INTERAUG_OK: interaug_status = 0;
/// A bounded call ran out of budget: call it again.
pub const INTERAUG_PENDING: interaug_status = 1;
/// A pointer the call needs is `NULL`.
pub const INTERAUG_ERR_NULL: interaug_status = -1;
/// A buffer is not aligned as its type (or [`INTERAUG_WORKSPACE_ALIGN`])
/// requires.
pub const INTERAUG_ERR_MISALIGNED: interaug_status = -2;
/// A buffer (workspace, output array) is shorter than the call needs.
pub const INTERAUG_ERR_BUFFER_TOO_SMALL: interaug_status = -3;
/// The model handle was never loaded (or its load failed).
pub const INTERAUG_ERR_NOT_LOADED: interaug_status = -4;
/// The playback handle was never started, its model was loaded again, or
/// its workspace was taken by a newer playback.
pub const INTERAUG_ERR_STALE: interaug_status = -5;
/// An argument is out of range (fraction bits above 15, a non-finite
/// scale, a frame count whose size overflows).
pub const INTERAUG_ERR_ARGUMENT: interaug_status = -6;
/// The blob is shorter than its header says.
pub const INTERAUG_ERR_BLOB_TRUNCATED: interaug_status = -10;
/// Not an interaug blob (magic).
pub const INTERAUG_ERR_BLOB_MAGIC: interaug_status = -11;
/// A blob format version this library does not read.
pub const INTERAUG_ERR_BLOB_VERSION: interaug_status = -12;
/// The payload's CRC-32 differs from the header's: a corrupt blob.
pub const INTERAUG_ERR_BLOB_CRC: interaug_status = -13;
/// The blob is inconsistent (a section does not decode, a size, shape,
/// format or length is wrong; `runtime/FORMAT.md`, "What is checked").
pub const INTERAUG_ERR_BLOB_MALFORMED: interaug_status = -14;
/// The model needs more than this library was built for: a larger
/// workspace ([`interaug_blob_workspace_bytes`]) or more joints, layers,
/// templates than the runtime's limits.
pub const INTERAUG_ERR_BLOB_TOO_LARGE: interaug_status = -15;
/// No template with this index.
pub const INTERAUG_ERR_TEMPLATE: interaug_status = -20;
/// The bone scales are not `J − 1` values.
pub const INTERAUG_ERR_BONE_SCALES: interaug_status = -21;
/// The adaptation input has no frames.
pub const INTERAUG_ERR_NO_FRAMES: interaug_status = -22;
/// `interaug_playback_poll_next` before the start-up is done.
pub const INTERAUG_ERR_NOT_STARTED: interaug_status = -23;
/// `interaug_playback_poll_next` after the last frame.
pub const INTERAUG_ERR_FINISHED: interaug_status = -24;

/// The character of a frame: A (adapts, G-GRU2), as the byte `'A'`.
pub const INTERAUG_CHARACTER_A: u8 = 65;
/// The character of a frame: B (the changed skeleton, G-GRU1), `'B'`.
pub const INTERAUG_CHARACTER_B: u8 = 66;

/// A budget without bound: the call finishes its work.
pub const INTERAUG_BUDGET_UNBOUNDED: u32 = u32::MAX;

/// The library version, major.
pub const INTERAUG_VERSION_MAJOR: u32 = 0;
/// The library version, minor.
pub const INTERAUG_VERSION_MINOR: u32 = 1;
/// The library version, patch.
pub const INTERAUG_VERSION_PATCH: u32 = 0;

/// Bytes of the counter at the start of a workspace buffer.
pub const INTERAUG_WORKSPACE_HEADER_BYTES: usize = 4;
/// Alignment a workspace buffer needs (bytes).
pub const INTERAUG_WORKSPACE_ALIGN: usize = 4;
/// The workspace buffer cmu25-small needs: the counter and its
/// `Sizes::playback_i16` / `playback_i32` words.
pub const INTERAUG_CMU25_SMALL_WORKSPACE_BYTES: usize = 43_680;
/// The workspace buffer cmu25-paper needs.
pub const INTERAUG_CMU25_PAPER_WORKSPACE_BYTES: usize = 63_488;

/// The workspace buffer this build of the library needs for every model it
/// accepts (`interaug_workspace_bytes()` returns the same).
#[cfg(not(feature = "capacity-cmu25-small"))]
pub const INTERAUG_WORKSPACE_BYTES: usize = INTERAUG_CMU25_PAPER_WORKSPACE_BYTES;
/// The workspace buffer this build of the library needs for every model it
/// accepts (`interaug_workspace_bytes()` returns the same).
#[cfg(feature = "capacity-cmu25-small")]
pub const INTERAUG_WORKSPACE_BYTES: usize = INTERAUG_CMU25_SMALL_WORKSPACE_BYTES;

/// `u64` words of an [`interaug_model_t`] (32-bit targets).
#[cfg(target_pointer_width = "32")]
pub const INTERAUG_MODEL_WORDS: usize = 256;
/// `u64` words of an [`interaug_model_t`] (64-bit targets).
#[cfg(target_pointer_width = "64")]
pub const INTERAUG_MODEL_WORDS: usize = 464;
/// `u64` words of an [`interaug_playback_t`] (32-bit targets).
#[cfg(target_pointer_width = "32")]
pub const INTERAUG_PLAYBACK_WORDS: usize = 32;
/// `u64` words of an [`interaug_playback_t`] (64-bit targets).
#[cfg(target_pointer_width = "64")]
pub const INTERAUG_PLAYBACK_WORDS: usize = 56;

/// Storage for a loaded model (opaque; `interaug_model_load` fills it).
/// Static or zero-initialised (`= {0}`) before first use, never copied
/// after loading: playbacks point into it.
#[repr(C)]
pub struct interaug_model_t {
    _opaque: [u64; INTERAUG_MODEL_WORDS],
}

/// Storage for a task in progress (opaque; `interaug_playback_generate`,
/// `_retarget`, `_retarget_uniform`, `_retarget_q` or `_adapt` fill it).
/// Never copied after that.
#[repr(C)]
pub struct interaug_playback_t {
    _opaque: [u64; INTERAUG_PLAYBACK_WORDS],
}

impl interaug_model_t {
    /// An empty handle (what a zeroed C static is), for Rust callers.
    pub const fn new() -> Self {
        Self {
            _opaque: [0; INTERAUG_MODEL_WORDS],
        }
    }
}

impl Default for interaug_model_t {
    fn default() -> Self {
        Self::new()
    }
}

impl interaug_playback_t {
    /// An empty handle, for Rust callers.
    pub const fn new() -> Self {
        Self {
            _opaque: [0; INTERAUG_PLAYBACK_WORDS],
        }
    }
}

impl Default for interaug_playback_t {
    fn default() -> Self {
        Self::new()
    }
}

/// Bytes of the workspace buffer model sizes `s` need: the counter and
/// the playback's words.
pub const fn workspace_buffer_bytes(s: &Sizes) -> usize {
    INTERAUG_WORKSPACE_HEADER_BYTES + 2 * s.playback_i16() + 4 * s.playback_i32()
}

const fn max(a: usize, b: usize) -> usize {
    if a > b {
        a
    } else {
        b
    }
}

/// The sizes the workspace capacity is computed from.
#[cfg(not(feature = "capacity-cmu25-small"))]
const CAPACITY: [Sizes; 2] = [Sizes::CMU25_SMALL, Sizes::CMU25_PAPER];
#[cfg(feature = "capacity-cmu25-small")]
const CAPACITY: [Sizes; 1] = [Sizes::CMU25_SMALL];

const fn capacity_i16() -> usize {
    let mut n = 0;
    let mut i = 0;
    while i < CAPACITY.len() {
        n = max(n, CAPACITY[i].playback_i16());
        i += 1;
    }
    n
}

const fn capacity_i32() -> usize {
    let mut n = 0;
    let mut i = 0;
    while i < CAPACITY.len() {
        n = max(n, CAPACITY[i].playback_i32());
        i += 1;
    }
    n
}

/// `i16` words of this build's workspace.
pub const N16: usize = capacity_i16();
/// `i32` words of this build's workspace.
pub const N32: usize = capacity_i32();

/// The runtime's model type with this build's capacity.
pub type CModel = interaug_runtime::Model<'static, N16, N32>;
/// The runtime's workspace type with this build's capacity.
pub type CWorkspace = interaug_runtime::Workspace<N16, N32>;

const fn parse_u32(s: &str) -> u32 {
    let b = s.as_bytes();
    let mut v = 0u32;
    let mut i = 0;
    while i < b.len() {
        v = v * 10 + (b[i] - b'0') as u32;
        i += 1;
    }
    v
}

// The header's literals are the runtime's sizes and the package version:
// a change on either side fails the build here.
const _: () = {
    assert!(INTERAUG_CMU25_SMALL_WORKSPACE_BYTES == workspace_buffer_bytes(&Sizes::CMU25_SMALL));
    assert!(INTERAUG_CMU25_PAPER_WORKSPACE_BYTES == workspace_buffer_bytes(&Sizes::CMU25_PAPER));
    assert!(
        INTERAUG_WORKSPACE_BYTES
            == INTERAUG_WORKSPACE_HEADER_BYTES + core::mem::size_of::<CWorkspace>()
    );
    assert!(core::mem::align_of::<CWorkspace>() <= INTERAUG_WORKSPACE_ALIGN);
    assert!(INTERAUG_WORKSPACE_HEADER_BYTES.is_multiple_of(INTERAUG_WORKSPACE_ALIGN));
    assert!(INTERAUG_VERSION_MAJOR == parse_u32(env!("CARGO_PKG_VERSION_MAJOR")));
    assert!(INTERAUG_VERSION_MINOR == parse_u32(env!("CARGO_PKG_VERSION_MINOR")));
    assert!(INTERAUG_VERSION_PATCH == parse_u32(env!("CARGO_PKG_VERSION_PATCH")));
};
