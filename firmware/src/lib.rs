//! Board support for running interaug on emulated Cortex-M boards (QEMU's
//! `mps2-an386`, `mps2-an500`, `mps2-an505`, `mps3-an547`), and the pieces a real
//! integration reuses unchanged:
//!
//! - [`golden`]: the golden-cases file written by `interaug golden` (its
//!   layout is documented in `exporter/src/golden.rs`), read with bounds
//!   checks and no allocation.
//! - [`io`]: [`io::FrameWriter`], a [`FrameSink`](interaug_runtime::FrameSink)
//!   that streams A's frames to any `embedded_io::Write` (a UART, a USB CDC
//!   port, a ring buffer).
//! - [`entry`]: the runtime calls as out-of-line functions, the symbols
//!   whose worst-case stack `stack-bound.py` bounds, and [`entry::measure`],
//!   which paints the stack below one call to check the bound.
//! - [`board`]: what is QEMU-specific: exit codes through semihosting, a
//!   `DelayNs` on SysTick, a CMSDK UART, HardFault and panic handlers, stack
//!   painting.
//!
//! Exit codes (QEMU exits with them): 0 all cases match, 1 a digest or
//! frame-count mismatch, 2 a blob or cases file rejected, 3 HardFault,
//! 101 panic; `timeout` around QEMU gives 124 for a hang.
#![no_std]

pub mod board;
pub mod entry;
pub mod golden;
pub mod io;

// The defmt global logger: frames go out through semihosting; decode them
// with `defmt-print -e <elf>`.
#[cfg(not(feature = "link-check"))]
use defmt_semihosting as _;

/// The `link-check` build logs nothing: defmt's linker script keeps a global
/// logger in every image, and the semihosting one asserts against re-entry
/// (a panic path of the log backend, not of the code under check), so the
/// link check runs with this logger that discards every frame.
#[cfg(feature = "link-check")]
#[defmt::global_logger]
struct Discard;

#[cfg(feature = "link-check")]
// SAFETY: every method does nothing, so no state can be shared or torn.
unsafe impl defmt::Logger for Discard {
    fn acquire() {}
    unsafe fn flush() {}
    unsafe fn release() {}
    unsafe fn write(_bytes: &[u8]) {}
}

include!(concat!(env!("OUT_DIR"), "/capacity.rs"));

/// The model type of this firmware: capacities computed by `build.rs` from
/// the embedded blobs.
pub type FwModel<'a> = interaug_runtime::Model<'a, N16, N32>;
/// The workspace type of this firmware.
pub type FwWorkspace = interaug_runtime::Workspace<N16, N32>;

/// A blob in flash, 4-byte aligned (the runtime needs no alignment; this
/// only keeps flash reads of its words aligned).
#[repr(C, align(4))]
pub struct Aligned<const N: usize>(pub [u8; N]);

/// Embeds a file with 4-byte alignment as a `&'static [u8]`.
///
/// On a board whose code memory is too small for the blobs (`mps3-an547`:
/// 512 KB of ITCM), `build.rs` sets `interaug_blob_section` and its memory
/// map places the section `.interaug_blobs` in a read-only data region
/// (there the QSPI flash); elsewhere the file is ordinary `.rodata` in
/// flash. The runtime reads the blob where it lies, so nothing else changes.
#[macro_export]
macro_rules! include_aligned {
    ($path:expr) => {{
        #[cfg_attr(interaug_blob_section, link_section = ".interaug_blobs")]
        static DATA: $crate::Aligned<{ include_bytes!($path).len() }> =
            $crate::Aligned(*include_bytes!($path));
        DATA.0.as_slice()
    }};
}

/// An embedded model: name, blob and golden cases.
pub struct Embedded {
    /// Model name.
    pub name: &'static str,
    /// The blob.
    pub blob: &'static [u8],
    /// The golden cases file.
    pub cases: &'static [u8],
}

/// The models this build embeds (`cmu25-small`, and `cmu25-paper` with the
/// `paper` feature).
pub fn embedded() -> &'static [Embedded] {
    static MODELS: &[Embedded] = &[
        Embedded {
            name: "cmu25-small",
            blob: include_aligned!(concat!(
                env!("INTERAUG_GOLDEN_DIR"),
                "/cmu25-small.postcard"
            )),
            cases: include_aligned!(concat!(env!("INTERAUG_GOLDEN_DIR"), "/cmu25-small.cases")),
        },
        #[cfg(feature = "paper")]
        Embedded {
            name: "cmu25-paper",
            blob: include_aligned!(concat!(
                env!("INTERAUG_GOLDEN_DIR"),
                "/cmu25-paper.postcard"
            )),
            cases: include_aligned!(concat!(env!("INTERAUG_GOLDEN_DIR"), "/cmu25-paper.cases")),
        },
    ];
    MODELS
}
