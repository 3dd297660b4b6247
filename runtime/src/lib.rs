//! `interaug-runtime`: the `no_std`, allocation-free side of interaug.
//!
//! The runtime runs the interaction-augmentation network of
//! `shared/MODEL.md` on a microcontroller from one quantized blob:
//!
//! ```text
//! blob (flash) ──► Model::from_blob (format: header, CRC, postcard, every check once)
//!     ──► Model<'a, N16, N32> (borrows the blob) + Workspace<N16, N32> (caller's RAM)
//! ```
//!
//! - [`format`]: the blob's wire format (`runtime/FORMAT.md`), its parser
//!   and validator; [`error`]: every way a blob can be rejected.
//! - [`model`]: [`Model`] and [`Workspace`]; the whole-clip tasks
//!   ([`Model::generate`], [`Model::retarget`], [`Model::adapt`], in
//!   [`tasks`]) stream to a [`FrameSink`].
//! - [`playback`]: [`Playback`], the same tasks as a state the caller steps:
//!   a start-up, then one frame of both characters per `next`, in slices of
//!   bounded work (`poll_start`/`poll_next`) or `async`; the workspace
//!   sizes of both, as `const fn`s, are in [`format::Sizes`].
//! - [`fixed`], [`activation`], [`kernels`]: the integer kernels and the
//!   one rounding rule.
//! - [`sampler`]: the integer-only seeded Gaussian sampler of
//!   `docs/SAMPLER.md` and the layout of the latents it fills
//!   ([`sampler::LatentLayout`]). A seed names the same latents in the
//!   PyTorch reference, the exporter's float path and this runtime.
//! - [`digest`]: [`digest::Digest`], a sink that hashes a task's outputs
//!   (the host and the firmware compare these).
//! - [`pacing`]: [`pacing::Paced`], one of A's frames per tick through
//!   `embedded-hal`'s `DelayNs`.
//!
//! # Features
//!
//! - `defmt`: derives `defmt::Format` for [`Error`] and its parts. No
//!   feature changes numerics. Default: none.
//!
//! # Kernels
//!
//! On x86-64 the kernel set is chosen at run time: a default build (SSE2)
//! asks the CPU once (CPUID, in `no_std`) and runs the AVX2 or AVX-512
//! VNNI kernels where it has them; a `-C target-cpu=native` build runs what
//! its target features enable. On Arm the Cortex-M4/M7 and M55 kernels are
//! chosen at compile time. Every set gives the same integers;
//! [`kernels::active`] names the one that runs ([`kernels::KernelSet`]).
//!
//! The crate uses no `alloc`. Its only `unsafe` code is in the target
//! folders of `kernels/` (`kernels` module docs, "Where the target paths
//! are"), each block with its `// SAFETY:` audit beside it
//! (`clippy::undocumented_unsafe_blocks` is denied): the inline assembly
//! of the Cortex-M4/M7 kernels (`kernels/cortex_m/asm.rs` and the G-GRU
//! gates' `kernels/cortex_m/gates.rs`, built only for Arm with the DSP
//! extension and without MVE), the inline MVE assembly of the Cortex-M55
//! kernels (`kernels/mve/asm.rs`, built only for M-profile Arm with MVE),
//! the AVX2 intrinsics of the x86-64 kernels (`kernels/x86/avx2.rs`) and
//! the AVX-512 VNNI loads of `kernels/x86/vnni.rs` (both in every x86-64
//! build as `#[target_feature]` functions, run only where
//! `kernels/x86/cpu.rs` found the features), and that module's `XGETBV`.
//! The kernels read only the slices they are given and write only the
//! output slices they are given, never the blob, and compute the same
//! integers as the portable kernels every other target runs.
#![no_std]
#![deny(missing_docs)]
#![deny(clippy::undocumented_unsafe_blocks)]

pub mod activation;
pub mod digest;
pub mod error;
pub mod fixed;
pub mod format;
pub mod kernels;
pub mod layers;
pub mod model;
pub mod pacing;
pub mod playback;
pub mod sampler;
pub mod tasks;
#[cfg(test)]
mod test_rng;

pub use error::Error;
pub use model::{Model, Workspace};
pub use playback::{Frame, Playback};
pub use tasks::{Character, Discard, FrameSink, FrameSource, Latents, TaskError};
