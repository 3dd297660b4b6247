//! [`Model`]: a validated, zero-copy view of a blob, and [`Workspace`], the
//! caller-owned RAM the tasks run in.
//!
//! `Model<'a, N16, N32>` borrows the blob (flash) and is immutable; the
//! const parameters are the capacities of the [`Workspace`] the firmware
//! was built with, so [`Model::from_blob`] can reject a model that does not
//! fit, and the tasks only accept a workspace of exactly that type.

use crate::error::Error;
use crate::format::{self, ConfigRecord, Header, Sizes, Template, Tensors};

/// The caller-owned state and scratch of every task: `N16` `i16` words and
/// `N32` `i32` words, no heap. `const fn new()` so it can be a `static`.
///
/// The words a model needs are [`Sizes::workspace_i16`] and
/// [`Sizes::workspace_i32`] (`interaug inspect` prints them).
///
/// 4-byte aligned (`repr(C, align(4))`, the `i16` words first), so the
/// Cortex-M4/M7 kernels can load its rows with `LDRD`.
#[derive(Clone, Debug)]
#[repr(C, align(4))]
pub struct Workspace<const N16: usize, const N32: usize> {
    pub(crate) w16: [i16; N16],
    pub(crate) w32: [i32; N32],
}

impl<const N16: usize, const N32: usize> Workspace<N16, N32> {
    /// A zeroed workspace.
    pub const fn new() -> Self {
        Self {
            w16: [0; N16],
            w32: [0; N32],
        }
    }

    /// Bytes of RAM it occupies.
    pub const BYTES: usize = 2 * N16 + 4 * N32;
}

impl<const N16: usize, const N32: usize> Default for Workspace<N16, N32> {
    fn default() -> Self {
        Self::new()
    }
}

/// A loaded model: every check of `runtime/FORMAT.md` passed, so nothing
/// that uses it can fail.
#[derive(Clone, Debug)]
pub struct Model<'a, const N16: usize, const N32: usize> {
    pub(crate) config: ConfigRecord<'a>,
    pub(crate) tensors: Tensors<'a>,
    pub(crate) sizes: Sizes,
    pub(crate) blob_len: usize,
    pub(crate) header: Header,
    /// G-GRU1's and G-GRU2's adjacency rows on the wide path
    /// (`tasks::wide_adjacency_rows`), for the playback's cost model.
    pub(crate) wide_rows: [u16; 2],
}

impl<'a, const N16: usize, const N32: usize> Model<'a, N16, N32> {
    /// Checks `blob` (header, version, CRC, every shape, length and format,
    /// and that the model fits a `Workspace<N16, N32>`) and borrows it.
    pub fn from_blob(blob: &'a [u8]) -> Result<Self, Error> {
        let (header, config, tensors) = format::parse_with_header(blob)?;
        let sizes = format::validate(&config, &tensors, N16, N32)?;
        let wide_rows = [
            crate::tasks::wide_adjacency_rows(&tensors.ggru1.adjacency, sizes.joints),
            crate::tasks::wide_adjacency_rows(&tensors.ggru2.adjacency, sizes.joints),
        ];
        Ok(Self {
            config,
            tensors,
            sizes,
            blob_len: blob.len(),
            header,
            wide_rows,
        })
    }

    /// The blob's header (format version, payload length, CRC).
    pub fn header(&self) -> Header {
        self.header
    }

    /// The config record.
    pub fn config(&self) -> &ConfigRecord<'a> {
        &self.config
    }

    /// The tensors.
    pub fn tensors(&self) -> &Tensors<'a> {
        &self.tensors
    }

    /// The sizes.
    pub fn sizes(&self) -> Sizes {
        self.sizes
    }

    /// Bytes of the blob (flash).
    pub fn flash_bytes(&self) -> usize {
        self.blob_len
    }

    /// The index of the template called `name`.
    pub fn template_index(&self, name: &str) -> Option<usize> {
        self.tensors.templates.iter().position(|t| t.name == name)
    }

    /// Template `i`.
    pub fn template(&self, i: usize) -> Option<&Template<'a>> {
        self.tensors.templates.get(i)
    }

    /// Fraction bits of every position (templates, emitted frames).
    pub fn pos_frac(&self) -> u8 {
        self.config.pos_frac
    }
}
