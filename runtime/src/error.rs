//! The runtime's one error type: everything [`crate::Model::from_blob`] can
//! reject. After a blob has loaded, nothing in the runtime fails.
//!
//! Every variant is `Copy`, says which check failed and carries the numbers
//! involved; [`Where`] names a tensor by module and layer index (the layer
//! order is in `runtime/FORMAT.md`).

use core::fmt;

/// A module of the network, as named in errors.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum Module {
    /// The skeleton prior decoder `mlp2`.
    Mlp2,
    /// G-GRU1 (B's rollout).
    Ggru1,
    /// G-GRU2 (A's rollout).
    Ggru2,
    /// The condition encoder `stgcn3`.
    Stgcn3,
    /// A template (the index is the template's number).
    Template,
}

impl Module {
    /// The name used in the weights file (`mlp2`, `ggru1`, ...).
    pub const fn name(self) -> &'static str {
        match self {
            Module::Mlp2 => "mlp2",
            Module::Ggru1 => "ggru1",
            Module::Ggru2 => "ggru2",
            Module::Stgcn3 => "stgcn3",
            Module::Template => "template",
        }
    }
}

/// A tensor of the blob: a module and the index of the layer in it
/// (`runtime/FORMAT.md`, "Layer indices").
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Where {
    /// The module.
    pub module: Module,
    /// The layer index within it.
    pub layer: u8,
}

impl fmt::Display for Where {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} layer {}", self.module.name(), self.layer)
    }
}

/// A model size or count that the blob gives and the runtime bounds.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum Field {
    /// `J`, joints.
    Joints,
    /// `d_h`, the hidden width.
    Hidden,
    /// `d_z`, the skeleton-latent width.
    SkeletonLatent,
    /// `d_c`, the condition channels.
    Condition,
    /// `k_t`, the temporal kernel (must be odd).
    TemporalKernel,
    /// The number of condition-encoder blocks.
    Blocks,
    /// A block's temporal stride.
    Stride,
    /// The number of templates.
    Templates,
    /// A template's frame count.
    Frames,
    /// A contact-pair joint index.
    ContactPair,
    /// A fraction-bit count of a fixed-point format.
    FracBits,
    /// A shift derived from two formats.
    Shift,
    /// The frames per second.
    Fps,
    /// The zero-length bone rule (`format::ZERO_BONE_ONE` or
    /// `format::ZERO_BONE_PARENT`).
    ZeroBoneScale,
}

impl Field {
    /// The field's name in messages.
    pub const fn name(self) -> &'static str {
        match self {
            Field::Joints => "joints",
            Field::Hidden => "hidden",
            Field::SkeletonLatent => "skeleton_latent",
            Field::Condition => "condition",
            Field::TemporalKernel => "temporal_kernel",
            Field::Blocks => "blocks",
            Field::Stride => "stride",
            Field::Templates => "templates",
            Field::Frames => "frames",
            Field::ContactPair => "contact pair joint",
            Field::FracBits => "fraction bits",
            Field::Shift => "shift",
            Field::Fps => "fps",
            Field::ZeroBoneScale => "zero_bone_scale",
        }
    }
}

/// Which postcard section of the payload failed to decode.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum Section {
    /// The config record (first section).
    Config,
    /// The tensors record (second section).
    Tensors,
}

/// Why [`crate::Model::from_blob`] rejected a blob. One variant per check,
/// in the order the loader makes them (`runtime/FORMAT.md`, "What is
/// checked").
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum Error {
    /// The blob is shorter than its header, or than the header plus the
    /// payload length the header declares.
    Truncated {
        /// Bytes the blob must have.
        needed: u32,
        /// Bytes it has.
        got: u32,
    },
    /// The first four bytes are not [`crate::format::MAGIC`].
    BadMagic {
        /// The bytes found.
        found: [u8; 4],
    },
    /// The blob was written by a newer format version than this runtime
    /// reads.
    NewerVersion {
        /// The blob's version.
        found: u16,
        /// The newest version this runtime reads.
        supported: u16,
    },
    /// The version is older than any this runtime reads (0 was never used).
    UnsupportedVersion {
        /// The blob's version.
        found: u16,
    },
    /// The header's reserved field is not zero.
    Reserved {
        /// Its value.
        found: u16,
    },
    /// The blob is longer than the header plus the declared payload.
    TrailingBytes {
        /// Bytes the header implies.
        expected: u32,
        /// Bytes the blob has.
        got: u32,
    },
    /// The CRC-32 of the payload differs from the header's.
    BadCrc {
        /// The CRC in the header.
        stored: u32,
        /// The CRC of the payload as read.
        computed: u32,
    },
    /// A postcard section did not decode (bad varint, a length past the
    /// end, invalid UTF-8 in a name, too many list entries, ...).
    Malformed {
        /// The section.
        section: Section,
    },
    /// Bytes are left after the last postcard section.
    PayloadTrailing {
        /// How many.
        extra: u32,
    },
    /// A size is zero, even where it must be odd, or out of the range the
    /// format allows.
    BadSize {
        /// The size.
        field: Field,
        /// Its value.
        value: u32,
    },
    /// `parents[joint]` is not an earlier joint (or the root's is not
    /// `0xFF`).
    BadParent {
        /// The joint.
        joint: u16,
        /// Its stored parent byte.
        parent: u8,
    },
    /// A byte string has the wrong length for the shape the config implies.
    WrongLength {
        /// The tensor (for config arrays, the module and layer `0xFF`).
        at: Where,
        /// Bytes expected.
        expected: u32,
        /// Bytes found.
        got: u32,
    },
    /// A layer's declared `[outputs, inputs]` differs from the shape the
    /// config implies.
    WrongShape {
        /// The layer.
        at: Where,
        /// `[outputs, inputs]` expected.
        expected: [u16; 2],
        /// `[outputs, inputs]` found.
        found: [u16; 2],
    },
    /// A layer's weight width is not 4, 8 or 16 bits.
    BadWeightBits {
        /// The layer.
        at: Where,
        /// The width found.
        bits: u8,
    },
    /// A requantization multiplier is outside `[2³⁰, 2³¹)`.
    BadRequant {
        /// The layer.
        at: Where,
        /// The output channel.
        channel: u16,
    },
    /// A fixed-point format or shift is outside the range the kernels
    /// handle.
    BadFormat {
        /// The layer.
        at: Where,
        /// The field.
        field: Field,
        /// Its value.
        value: i32,
    },
    /// The workspace bytes the blob declares differ from what its sizes
    /// imply.
    WorkspaceMismatch {
        /// Declared in the blob.
        declared: u32,
        /// Computed from the config.
        computed: u32,
    },
    /// The model needs more than the runtime was compiled for: a workspace
    /// arena, or a fixed list capacity.
    Capacity {
        /// What overflows.
        what: Capacity,
        /// What the model needs.
        needed: u32,
        /// What there is.
        capacity: u32,
    },
}

/// A compile-time capacity of the runtime.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum Capacity {
    /// The `i16` words of the [`crate::Workspace`] (its first const
    /// parameter).
    WorkspaceI16,
    /// The `i32` words of the [`crate::Workspace`] (its second const
    /// parameter).
    WorkspaceI32,
    /// [`crate::format::MAX_TEMPLATES`].
    Templates,
    /// [`crate::format::MAX_BLOCKS`].
    Blocks,
    /// [`crate::format::MAX_JOINTS`].
    Joints,
    /// [`crate::format::MAX_WIDTH`], the widest layer input or output.
    Width,
}

impl fmt::Display for Capacity {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Capacity::WorkspaceI16 => "workspace i16 words",
            Capacity::WorkspaceI32 => "workspace i32 words",
            Capacity::Templates => "templates",
            Capacity::Blocks => "encoder blocks",
            Capacity::Joints => "joints",
            Capacity::Width => "layer width",
        })
    }
}

/// Bytes as `0x49, 0x41, …`.
struct Hex<'a>(&'a [u8]);

impl fmt::Display for Hex<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, b) in self.0.iter().enumerate() {
            if i > 0 {
                f.write_str(", ")?;
            }
            write!(f, "{b:#04x}")?;
        }
        Ok(())
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Error::Truncated { needed, got } => {
                write!(f, "blob truncated: needs {needed} bytes, has {got}")
            }
            Error::BadMagic { found } => write!(
                f,
                "not an interaug blob: magic [{}], expected [{}] (\"IAUG\")",
                Hex(&found),
                Hex(&crate::format::MAGIC)
            ),
            Error::NewerVersion { found, supported } => write!(
                f,
                "blob format version {found} is newer than this runtime reads (up to {supported})"
            ),
            Error::UnsupportedVersion { found } => {
                write!(f, "blob format version {found} is not supported")
            }
            Error::Reserved { found } => {
                write!(f, "header reserved field is {found:#06x}, must be 0")
            }
            Error::TrailingBytes { expected, got } => write!(
                f,
                "blob has {got} bytes, but the header declares {expected}"
            ),
            Error::BadCrc { stored, computed } => write!(
                f,
                "payload CRC-32 is {computed:#010x}, header says {stored:#010x} (corrupt blob)"
            ),
            Error::Malformed { section } => write!(
                f,
                "payload {} section does not decode",
                match section {
                    Section::Config => "config",
                    Section::Tensors => "tensors",
                }
            ),
            Error::PayloadTrailing { extra } => {
                write!(f, "{extra} bytes left after the last payload section")
            }
            Error::BadSize { field, value } => {
                write!(f, "config {} = {value} is not allowed", field.name())
            }
            Error::BadParent { joint, parent } => write!(
                f,
                "parents[{joint}] = {parent}: the root's must be 0xff, every other joint's an earlier joint"
            ),
            Error::WrongLength { at, expected, got } => {
                write!(f, "{at}: {got} bytes, expected {expected}")
            }
            Error::WrongShape {
                at,
                expected,
                found,
            } => write!(f, "{at}: shape {found:?}, expected {expected:?}"),
            Error::BadWeightBits { at, bits } => {
                write!(f, "{at}: {bits}-bit weights, expected 4, 8 or 16")
            }
            Error::BadRequant { at, channel } => write!(
                f,
                "{at}: requant multiplier of channel {channel} is outside [2^30, 2^31)"
            ),
            Error::BadFormat { at, field, value } => {
                write!(f, "{at}: {} = {value} is out of range", field.name())
            }
            Error::WorkspaceMismatch { declared, computed } => write!(
                f,
                "blob declares {declared} workspace bytes, its sizes need {computed}"
            ),
            Error::Capacity {
                what,
                needed,
                capacity,
            } => write!(
                f,
                "model needs {needed} {what}, the runtime was built for {capacity}"
            ),
        }
    }
}

impl core::error::Error for Error {}
