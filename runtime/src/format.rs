//! The blob: one header, then a postcard payload (`runtime/FORMAT.md` is the
//! specification; this module is its implementation).
//!
//! ```text
//! offset  size  field
//! 0       4     magic  "IAUG"
//! 4       2     format version, u16 LE   (FORMAT_VERSION)
//! 6       2     reserved, u16 LE, 0
//! 8       4     payload length, u32 LE
//! 12      4     CRC-32 (ISO-HDLC) of the payload, u32 LE
//! 16      n     payload: postcard(ConfigRecord) ++ postcard(Tensors)
//! ```
//!
//! Every tensor is a `&'a [u8]` borrowed from the blob: `i8` weights as
//! bytes, wider integers little endian, decoded on access, no alignment
//! assumed. The schema has no `usize`.
//!
//! [`parse`] checks the header, the CRC and that both sections decode;
//! [`validate`] checks every size, shape, length and format against the
//! config. [`crate::Model::from_blob`] runs both.

use heapless::Vec;
use serde::{Deserialize, Serialize};

use crate::error::{Capacity, Error, Field, Module, Section, Where};
use crate::fixed::Requant;
use crate::kernels::{OUT_BLOCK, SMALL_INPUTS};

/// The first four bytes of every blob.
pub const MAGIC: [u8; 4] = *b"IAUG";

/// The format version this runtime writes and the newest it reads.
pub const FORMAT_VERSION: u16 = 4;

/// The oldest format version this runtime reads. Version 1 stored `i8`
/// weights in natural order and declared the larger version-1 workspace;
/// version 2 declared the workspace before the kernel scratch grew to two
/// weight rows; version 3 had no [`ConfigRecord::zero_bone_scale`]. Re-export
/// such a blob (the same integer outputs).
pub const OLDEST_VERSION: u16 = 4;

/// Bytes of the fixed header.
pub const HEADER_LEN: usize = 16;

/// The most condition-encoder blocks a blob may have.
pub const MAX_BLOCKS: usize = 8;

/// The most templates a blob may have.
pub const MAX_TEMPLATES: usize = 16;

/// The most joints (parents are stored as bytes, `0xFF` for the root).
pub const MAX_JOINTS: usize = 64;

/// The widest layer input or output (`d_h`, `d_z`, `k_t · d_c`, ...).
pub const MAX_WIDTH: usize = 1024;

/// The largest temporal kernel.
pub const MAX_KERNEL: usize = 15;

/// The largest temporal stride.
pub const MAX_STRIDE: usize = 8;

/// Fraction bits of the hidden state `H` (Q3.12).
pub const H_FRAC: u8 = 12;

/// Fraction bits of the gate pre-activations (Q4.11).
pub const GATE_FRAC: u8 = 11;

/// Channels per chunk of the G-GRU step: the gates, the state update and
/// the head's second layer run on `LINEAR_CHUNK` output channels of all
/// joints at a time, so the workspace holds four `[J, LINEAR_CHUNK]` tiles
/// instead of three more `[J, d_h]` buffers.
pub const LINEAR_CHUNK: usize = 16;

/// `[J, LINEAR_CHUNK]` tiles of the G-GRU step (`r`, `u`, two temporaries).
pub const GATE_TILES: usize = 4;

/// `i16` words of one `i64` partial sum in the workspace (the head's `Δ`
/// accumulators).
pub const ACC_WORDS: usize = 4;

/// Widths of MLP2's hidden layers (MODEL.md §1).
pub const MLP2_WIDTHS: [u16; 3] = [128, 64, 32];

/// Number of `i16` workspace regions ([`Sizes::regions_i16`]).
pub const REGIONS: usize = 16;

/// Bytes of one stored [`Requant`]: `multiplier` (i32 LE), `shift` (i8).
pub const REQUANT_BYTES: usize = 5;

/// The model's sizes and skeleton (first payload section).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ConfigRecord<'a> {
    /// `J`.
    pub joints: u16,
    /// `d_h`.
    pub hidden: u16,
    /// `d_z`.
    pub skeleton_latent: u16,
    /// `d_c`.
    pub condition: u16,
    /// `k_t` (odd).
    pub temporal_kernel: u8,
    /// Frames per second of the templates.
    pub fps: f32,
    /// Fraction bits of every position: templates, `X`'s position columns,
    /// emitted frames, the encoder's input.
    pub pos_frac: u8,
    /// `parents[j]`, one byte per joint, `0xFF` for the root.
    pub parents: &'a [u8],
    /// Temporal stride of each encoder block, one byte each.
    pub strides: &'a [u8],
    /// `[joint of A, joint of B]` pairs, two bytes each.
    pub contact_pairs: &'a [u8],
    /// Number of templates in the tensors section.
    pub templates: u16,
    /// Workspace bytes the model needs ([`Sizes::workspace_bytes`]).
    pub workspace_bytes: u32,
    /// What `B_s` holds on a zero-length bone (a joint on its parent in B's
    /// template), as the model was trained: [`ZERO_BONE_ONE`] or
    /// [`ZERO_BONE_PARENT`]. Only code that builds `B_s` for the caller
    /// reads it (a uniform scale); the tasks take `B_s` as given.
    pub zero_bone_scale: u8,
}

/// [`ConfigRecord::zero_bone_scale`]: a zero-length bone's scale is 1.
pub const ZERO_BONE_ONE: u8 = 0;

/// [`ConfigRecord::zero_bone_scale`]: a zero-length bone's scale is its
/// parent joint's, `s_j = s_parent(j)` (1 under the root), so the joint at
/// its end gets its parent's G-GRU1 input.
pub const ZERO_BONE_PARENT: u8 = 1;

/// A linear layer `y = x Wᵀ + b`, quantized.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Linear<'a> {
    /// Weight width: 4 (packed `i4`, two per byte), 8 (`i8`) or 16
    /// (`i16` LE).
    pub bits: u8,
    /// Output channels.
    pub outputs: u16,
    /// Input width.
    pub inputs: u16,
    /// Fraction bits of the output (its requant maps to this format).
    pub out_frac: u8,
    /// `W`, `[outputs, inputs]`, row-major; `i8` rows in the packed
    /// group order of [`crate::kernels`] (`runtime/FORMAT.md`), `i4` rows
    /// two weights per byte (low nibble first, each row byte-aligned),
    /// `i16` in natural order.
    pub weight: &'a [u8],
    /// `b`, `[outputs]` `i32` LE, in accumulator units.
    pub bias: &'a [u8],
    /// `[outputs]` × ([`REQUANT_BYTES`]): multiplier `i32` LE, shift `i8`.
    pub requant: &'a [u8],
}

impl Linear<'_> {
    /// The bias of output channel `o` (0 past the end).
    pub fn bias(&self, o: usize) -> i32 {
        read_i32(self.bias, 4 * o)
    }

    /// The requantization of output channel `o` (identity past the end).
    pub fn requant(&self, o: usize) -> Requant {
        let at = REQUANT_BYTES * o;
        match self.requant.get(at..at + REQUANT_BYTES) {
            Some(b) => Requant::new(i32::from_le_bytes([b[0], b[1], b[2], b[3]]), b[4] as i8),
            None => Requant::IDENTITY,
        }
    }

    /// Bytes of flash the layer takes (weights, biases, requants).
    pub fn bytes(&self) -> usize {
        self.weight.len() + self.bias.len() + self.requant.len()
    }
}

/// A `[J, J]` adjacency, `i16` LE with `frac` fraction bits.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Adjacency<'a> {
    /// Fraction bits of the entries.
    pub frac: u8,
    /// `[J, J]` `i16` LE, row-major.
    pub values: &'a [u8],
}

/// One G-GRU (cell and head), `W_g` folded into `h_*`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct GGru<'a> {
    /// Fraction bits of the condition columns of `X`.
    pub cond_frac: u8,
    /// Fraction bits of `Δ` (the head's output and `X`'s last 3 columns).
    pub delta_frac: u8,
    /// Fraction bits of `G = A · H`.
    pub g_frac: u8,
    /// `A` (layer 0).
    #[serde(borrow)]
    pub adjacency: Adjacency<'a>,
    /// `x_r`, `x_u`, `x_c`: `d_in → d_h`, output Q4.11 (layers 1–3).
    #[serde(borrow)]
    pub x: [Linear<'a>; 3],
    /// `h_r·W_g`, `h_u·W_g`, `h_c·W_g`: `d_h → d_h` on `A·H`, output Q4.11
    /// (layers 4–6).
    #[serde(borrow)]
    pub h: [Linear<'a>; 3],
    /// The head `L_1`, `L_2`, `L_o` (layers 7–9).
    #[serde(borrow)]
    pub head: [Linear<'a>; 3],
}

/// MLP2, the skeleton prior decoder.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Mlp2<'a> {
    /// Fraction bits of `z_s` as fed to layer 0.
    pub in_frac: u8,
    /// The four layers (layers 0–3); layer 3's `out_frac` is `B_s`'s.
    #[serde(borrow)]
    pub layers: [Linear<'a>; 4],
}

/// A per-channel affine map `y = round((x · mult + offset) / 2^shift)`
/// (BatchNorm 1), followed by relu.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Affine<'a> {
    /// The right shift (≤ 62).
    pub shift: u8,
    /// Fraction bits of the output.
    pub out_frac: u8,
    /// `[c]` `i32` LE.
    pub mult: &'a [u8],
    /// `[c]` `i32` LE, in units of `x · mult`.
    pub offset: &'a [u8],
}

/// One ST-GCN block, BN2 folded into the temporal convolution.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Block<'a> {
    /// Fraction bits of `A_n · X`.
    pub ax_frac: u8,
    /// `[A_n X | X] → c_out`: weight `[c_out, 2 c_in]` = `[Wᵀ | Uᵀ]`, bias `b`.
    #[serde(borrow)]
    pub graph: Linear<'a>,
    /// BatchNorm 1 (+ relu).
    #[serde(borrow)]
    pub bn1: Affine<'a>,
    /// TConv with BN2 folded: weight `[c_out, k_t · c_out]`, input the
    /// `k_t` frames of the window side by side (frame-major).
    #[serde(borrow)]
    pub tconv: Linear<'a>,
}

/// ST-GCN3, the condition encoder.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct StGcn<'a> {
    /// `A_n` (layer 0).
    #[serde(borrow)]
    pub adjacency: Adjacency<'a>,
    /// The blocks (block `i`: layers `1 + 3i` graph, `2 + 3i` bn1,
    /// `3 + 3i` tconv).
    #[serde(borrow)]
    pub blocks: Vec<Block<'a>, MAX_BLOCKS>,
}

/// One template, positions `i16` LE with the config's `pos_frac`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Template<'a> {
    /// Its name.
    pub name: &'a str,
    /// `T`.
    pub frames: u32,
    /// `q̂_A`, `[T, J, 3]`.
    pub q_a: &'a [u8],
    /// `q̂_B`, `[T, J, 3]`.
    pub q_b: &'a [u8],
}

/// The tensors (second payload section).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Tensors<'a> {
    /// MLP2.
    #[serde(borrow)]
    pub mlp2: Mlp2<'a>,
    /// G-GRU1.
    #[serde(borrow)]
    pub ggru1: GGru<'a>,
    /// G-GRU2.
    #[serde(borrow)]
    pub ggru2: GGru<'a>,
    /// ST-GCN3.
    #[serde(borrow)]
    pub stgcn3: StGcn<'a>,
    /// The templates.
    #[serde(borrow)]
    pub templates: Vec<Template<'a>, MAX_TEMPLATES>,
}

/// The sizes a blob declares, as `usize` for indexing (all checked
/// against the `MAX_*` limits, so the products below cannot overflow).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Sizes {
    /// `J`.
    pub joints: usize,
    /// `d_h`.
    pub hidden: usize,
    /// `d_z`.
    pub skeleton_latent: usize,
    /// `d_c`.
    pub condition: usize,
    /// `k_t`.
    pub kernel: usize,
    /// Encoder blocks.
    pub blocks: usize,
}

/// `max(a, b)` in a `const fn`.
const fn max(a: usize, b: usize) -> usize {
    if a > b {
        a
    } else {
        b
    }
}

impl Sizes {
    /// `cmu25-small` (`fixtures/cmu25-small`): `J = 25`, `d_h = d_z = 64`,
    /// `d_c = 16`, `k_t = 5`, five blocks. `tests/tests/playback.rs` checks
    /// these against the exported blob.
    pub const CMU25_SMALL: Sizes = Sizes::new(25, 64, 64, 16, 5, 5);

    /// `cmu25-paper` (`fixtures/cmu25-paper`): `J = 25`, `d_h = d_z = 256`,
    /// `d_c = 16`, `k_t = 5`, five blocks.
    pub const CMU25_PAPER: Sizes = Sizes::new(25, 256, 256, 16, 5, 5);

    /// The sizes of a model with `J = joints`, `d_h = hidden`, `d_z =
    /// skeleton_latent`, `d_c = condition`, `k_t = kernel` and `blocks`
    /// encoder blocks (`config.json`'s `joints`, `hidden`,
    /// `skeleton_latent`, `condition`, `temporal_kernel` and the length of
    /// `strides`). A `const fn`, so a firmware sizes its workspace at
    /// compile time:
    ///
    /// ```
    /// use interaug_runtime::format::Sizes;
    /// use interaug_runtime::Workspace;
    ///
    /// const SIZES: Sizes = Sizes::new(25, 256, 256, 16, 5, 5); // cmu25-paper
    /// // Whole-clip tasks and `Playback` alike (`playback_i16 ≥ workspace_i16`):
    /// static WS: Workspace<{ SIZES.playback_i16() }, { SIZES.playback_i32() }> =
    ///     Workspace::new();
    /// assert_eq!(SIZES.workspace_i16(), 30_942);
    /// ```
    ///
    /// A blob whose sizes need more than the workspace is still refused at
    /// load time ([`crate::Model::from_blob`], `Error::Capacity`).
    pub const fn new(
        joints: usize,
        hidden: usize,
        skeleton_latent: usize,
        condition: usize,
        kernel: usize,
        blocks: usize,
    ) -> Self {
        Self {
            joints,
            hidden,
            skeleton_latent,
            condition,
            kernel,
            blocks,
        }
    }

    /// The sizes of a config record (unchecked).
    pub fn of(config: &ConfigRecord<'_>) -> Self {
        Self {
            joints: usize::from(config.joints),
            hidden: usize::from(config.hidden),
            skeleton_latent: usize::from(config.skeleton_latent),
            condition: usize::from(config.condition),
            kernel: usize::from(config.temporal_kernel),
            blocks: config.strides.len(),
        }
    }

    /// `d_in` of G-GRU `k` (1: 10, 2: `d_c + 9`).
    pub const fn ggru_input(&self, k: u8) -> usize {
        if k == 1 {
            10
        } else {
            self.condition + 9
        }
    }

    /// The widest `X` of either G-GRU.
    pub const fn x_width(&self) -> usize {
        max(self.ggru_input(1), self.ggru_input(2))
    }

    /// Input channels of encoder block `i` (3, then `d_c`).
    pub const fn block_input(&self, i: usize) -> usize {
        if i == 0 {
            3
        } else {
            self.condition
        }
    }

    /// The widest encoder block input.
    const fn block_input_max(&self) -> usize {
        max(3, self.condition)
    }

    /// The widest input of any linear layer: the kernel scratch holds one
    /// widened weight row of it.
    pub const fn widest_input(&self) -> usize {
        let (h, c, k) = (self.hidden, self.condition, self.kernel);
        let mlp2 = max(self.skeleton_latent, MLP2_WIDTHS[0] as usize);
        max(
            max(max(h, mlp2), self.x_width()),
            max(2 * self.block_input_max(), k * c),
        )
    }

    /// `i16` words of the kernel scratch: two widened weight rows of the
    /// widest layer (the Cortex-M4/M7 kernel takes two output rows per
    /// pass, interleaved), or the `[inputs, OUT_BLOCK]` transposed block of
    /// the G-GRUs' input layers when they have at most
    /// [`crate::kernels::SMALL_INPUTS`] inputs (`crate::layers`). The same
    /// on every target, so a blob declares one workspace size.
    pub const fn kernel_scratch(&self) -> usize {
        let x = self.x_width();
        let block = if x <= SMALL_INPUTS { OUT_BLOCK * x } else { 0 };
        max(2 * self.widest_input(), block)
    }

    /// The `i16` workspace regions, in arena order (`runtime/FORMAT.md`,
    /// "Workspace"): see [`crate::tasks`] for their use.
    ///
    /// Regions 0–3 have an even number of words whenever `J · d_h` is even
    /// (`J · L` words per tile is), so in the 4-byte aligned
    /// [`crate::Workspace`] `H`, `A·H`, the tiles and the kernel scratch start
    /// 4-byte aligned, as the Cortex-M4/M7 `LDRD` kernels need (they fall back
    /// to the portable code otherwise). The odd-sized regions come after.
    pub const fn regions_i16(&self) -> [usize; REGIONS] {
        let (j, h, c, k) = (self.joints, self.hidden, self.condition, self.kernel);
        let ci = self.block_input_max();
        [
            j * h,                                // 0 h: the hidden state
            j * h,                                // 1 g: A·H, later head 1
            GATE_TILES * j * LINEAR_CHUNK,        // 2 gate / head-2 tiles
            self.kernel_scratch(),                // 3 kernel scratch
            j * self.x_width(),                   // 4 x: X
            j * 3,                                // 5 delta
            ACC_WORDS * j * 3,                    // 6 delta partial sums
            j * j,                                // 7 adjacency (decoded)
            j * 3,                                // 8 frame: the emitted frame
            self.skeleton_latent + 128 + 64 + 32, // 9 mlp2 activations
            j,                                    // 10 s / B_s (per joint)
            self.blocks * k * j * c,              // 11 encoder rings
            j * max(ci, c),                       // 12 encoder frame in/out
            j * 2 * ci,                           // 13 [A_n X | X]
            j * max(k * c, ci),                   // 14 tconv window, A_n·X
            j * j,                                // 15 A_n (decoded)
        ]
    }

    /// `i16` words of the workspace.
    pub const fn workspace_i16(&self) -> usize {
        sum_first(&self.regions_i16(), REGIONS)
    }

    /// `i32` words of the workspace (the running sum of the encoder's mean).
    pub const fn workspace_i32(&self) -> usize {
        self.joints * self.condition
    }

    /// `i32` words that a workspace may have **beyond**
    /// [`Sizes::workspace_i32`] for a faster rollout on x86-64: the partial
    /// sums of the three G-GRU input layers over the columns of `X` that
    /// stay the same for a whole rollout, `3 · J · d_h` (`cmu25-paper`:
    /// 19 200 words, 76 800 bytes). Optional: a workspace without them
    /// (every firmware one) runs the same bits, with the whole input layers
    /// at every step; other targets never use them.
    pub const fn x_sums_i32(&self) -> usize {
        3 * self.joints * self.hidden
    }

    /// Bytes of RAM the workspace needs: `2 · i16 words + 4 · i32 words`.
    pub const fn workspace_bytes(&self) -> usize {
        2 * self.workspace_i16() + 4 * self.workspace_i32()
    }

    /// Where the encoder's regions begin (the sum of regions 0 ..
    /// [`ENCODER_REGION`]): the [`crate::playback::Playback`] regions of
    /// [`Sizes::regions_playback_i16`] start here once the encoder is done.
    pub const fn encoder_offset(&self) -> usize {
        sum_first(&self.regions_i16(), ENCODER_REGION)
    }

    /// The `i16` regions [`crate::playback::Playback`] adds for A's rollout,
    /// which runs interleaved with B's second G-GRU1 pass: a padding word
    /// (1 when [`Sizes::encoder_offset`] is odd, so A's `H` starts 4-byte
    /// aligned), A's `H` (`J · d_h`), A's `X` (`J · D`), A's emitted frame
    /// (`3J`) and `c_B` (`J · d_c`). They overlay the encoder's regions
    /// (11–15), which are free once `c_B` is known: see
    /// [`Sizes::playback_i16`].
    pub const fn regions_playback_i16(&self) -> [usize; PLAYBACK_REGIONS] {
        let j = self.joints;
        [
            self.encoder_offset() % 2,
            j * self.hidden,
            j * self.x_width(),
            j * 3,
            j * self.condition,
        ]
    }

    /// `i16` words [`crate::playback::Playback`] needs: the whole-clip
    /// workspace, or more when its regions
    /// ([`Sizes::regions_playback_i16`]) do not fit in the encoder's. Both
    /// shipped models need no more than the whole-clip tasks.
    pub const fn playback_i16(&self) -> usize {
        let own = sum_first(&self.regions_playback_i16(), PLAYBACK_REGIONS);
        max(self.encoder_offset() + own, self.workspace_i16())
    }

    /// `i32` words [`crate::playback::Playback`] needs (the same as the
    /// whole-clip tasks).
    pub const fn playback_i32(&self) -> usize {
        self.workspace_i32()
    }
}

/// The first encoder region of [`Sizes::regions_i16`] (the rings): it and
/// every region after it are free once the encoder has produced `c_B`.
pub const ENCODER_REGION: usize = 11;

/// Number of regions of [`Sizes::regions_playback_i16`].
pub const PLAYBACK_REGIONS: usize = 5;

/// `i16` words of the workspace the whole-clip tasks
/// ([`crate::Model::generate`], `retarget`, `adapt`) need for a model of
/// these sizes: [`Sizes::workspace_i16`] as a free `const fn`.
pub const fn workspace_i16(
    joints: usize,
    hidden: usize,
    skeleton_latent: usize,
    condition: usize,
    kernel: usize,
    blocks: usize,
) -> usize {
    Sizes::new(joints, hidden, skeleton_latent, condition, kernel, blocks).workspace_i16()
}

/// `i32` words of the workspace the whole-clip tasks need
/// ([`Sizes::workspace_i32`]: `J · d_c`).
pub const fn workspace_i32(joints: usize, condition: usize) -> usize {
    joints * condition
}

/// The sum of the first `n` of `r` (all of it if shorter), in a `const fn`.
const fn sum_first(r: &[usize], n: usize) -> usize {
    let mut sum = 0;
    let mut i = 0;
    while i < n && i < r.len() {
        sum += r[i];
        i += 1;
    }
    sum
}

/// `i16` words of the workspace [`crate::playback::Playback`] (and the
/// whole-clip tasks) need: [`Sizes::playback_i16`] as a free `const fn`.
pub const fn playback_i16(
    joints: usize,
    hidden: usize,
    skeleton_latent: usize,
    condition: usize,
    kernel: usize,
    blocks: usize,
) -> usize {
    Sizes::new(joints, hidden, skeleton_latent, condition, kernel, blocks).playback_i16()
}

/// `i32` words of the workspace [`crate::playback::Playback`] needs
/// ([`Sizes::playback_i32`]).
pub const fn playback_i32(joints: usize, condition: usize) -> usize {
    workspace_i32(joints, condition)
}

/// CRC-32/ISO-HDLC (the zlib / PNG CRC): reflected polynomial `0xEDB88320`,
/// initial value and final XOR `0xFFFFFFFF`. `crc32(b"123456789")` is
/// `0xCBF43926`. A 16-entry table (64 bytes), one nibble per step.
pub fn crc32(bytes: &[u8]) -> u32 {
    const fn table() -> [u32; 16] {
        let mut t = [0u32; 16];
        let mut i = 0;
        while i < 16 {
            let mut c = i as u32;
            let mut k = 0;
            while k < 4 {
                c = if c & 1 != 0 {
                    (c >> 1) ^ 0xEDB8_8320
                } else {
                    c >> 1
                };
                k += 1;
            }
            t[i] = c;
            i += 1;
        }
        t
    }
    const TABLE: [u32; 16] = table();
    let mut crc = !0u32;
    for &b in bytes {
        crc = (crc >> 4) ^ TABLE[((crc ^ u32::from(b)) & 0xF) as usize];
        crc = (crc >> 4) ^ TABLE[((crc ^ (u32::from(b) >> 4)) & 0xF) as usize];
    }
    !crc
}

/// The fixed header of a blob.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Header {
    /// Format version.
    pub version: u16,
    /// Payload bytes after the header.
    pub payload_len: u32,
    /// CRC-32 of the payload.
    pub crc: u32,
}

impl Header {
    /// The header of `payload` at [`FORMAT_VERSION`].
    pub fn for_payload(payload: &[u8]) -> Self {
        Self {
            version: FORMAT_VERSION,
            payload_len: len_u32(payload.len()),
            crc: crc32(payload),
        }
    }

    /// The 16 header bytes.
    pub fn to_bytes(&self) -> [u8; HEADER_LEN] {
        let mut b = [0u8; HEADER_LEN];
        b[..4].copy_from_slice(&MAGIC);
        b[4..6].copy_from_slice(&self.version.to_le_bytes());
        b[8..12].copy_from_slice(&self.payload_len.to_le_bytes());
        b[12..16].copy_from_slice(&self.crc.to_le_bytes());
        b
    }
}

fn len_u32(n: usize) -> u32 {
    u32::try_from(n).unwrap_or(u32::MAX)
}

fn read_u16(b: &[u8], at: usize) -> u16 {
    match b.get(at..at + 2) {
        Some(s) => u16::from_le_bytes([s[0], s[1]]),
        None => 0,
    }
}

fn read_u32(b: &[u8], at: usize) -> u32 {
    match b.get(at..at + 4) {
        Some(s) => u32::from_le_bytes([s[0], s[1], s[2], s[3]]),
        None => 0,
    }
}

/// `i32` LE at byte `at` (0 past the end).
#[inline]
pub fn read_i32(b: &[u8], at: usize) -> i32 {
    read_u32(b, at) as i32
}

/// `i16` LE element `i` of `b` (0 past the end).
#[inline]
pub fn read_i16(b: &[u8], i: usize) -> i16 {
    read_u16(b, 2 * i) as i16
}

/// Checks the header and CRC and decodes both payload sections; no shape
/// checks ([`validate`] does those).
pub fn parse(blob: &[u8]) -> Result<(ConfigRecord<'_>, Tensors<'_>), Error> {
    parse_with_header(blob).map(|(_, c, t)| (c, t))
}

/// [`parse`], also giving the header.
pub fn parse_with_header(blob: &[u8]) -> Result<(Header, ConfigRecord<'_>, Tensors<'_>), Error> {
    let got = len_u32(blob.len());
    let Some(head) = blob.get(..HEADER_LEN) else {
        return Err(Error::Truncated {
            needed: HEADER_LEN as u32,
            got,
        });
    };
    let magic = [head[0], head[1], head[2], head[3]];
    if magic != MAGIC {
        return Err(Error::BadMagic { found: magic });
    }
    let version = read_u16(head, 4);
    if version > FORMAT_VERSION {
        return Err(Error::NewerVersion {
            found: version,
            supported: FORMAT_VERSION,
        });
    }
    if version < OLDEST_VERSION {
        return Err(Error::UnsupportedVersion { found: version });
    }
    let reserved = read_u16(head, 6);
    if reserved != 0 {
        return Err(Error::Reserved { found: reserved });
    }
    let payload_len = read_u32(head, 8);
    let stored = read_u32(head, 12);
    let total = u64::from(payload_len) + HEADER_LEN as u64;
    if (blob.len() as u64) < total {
        return Err(Error::Truncated {
            needed: u32::try_from(total).unwrap_or(u32::MAX),
            got,
        });
    }
    if (blob.len() as u64) > total {
        return Err(Error::TrailingBytes {
            expected: u32::try_from(total).unwrap_or(u32::MAX),
            got,
        });
    }
    let payload = blob.get(HEADER_LEN..).unwrap_or(&[]);
    let computed = crc32(payload);
    if computed != stored {
        return Err(Error::BadCrc { stored, computed });
    }
    let (config, rest): (ConfigRecord<'_>, &[u8]) =
        postcard::take_from_bytes(payload).map_err(|_| Error::Malformed {
            section: Section::Config,
        })?;
    check_capacity(Capacity::Templates, config.templates.into(), MAX_TEMPLATES)?;
    check_capacity(Capacity::Blocks, config.strides.len(), MAX_BLOCKS)?;
    let (tensors, rest): (Tensors<'_>, &[u8]) =
        postcard::take_from_bytes(rest).map_err(|_| Error::Malformed {
            section: Section::Tensors,
        })?;
    if !rest.is_empty() {
        return Err(Error::PayloadTrailing {
            extra: len_u32(rest.len()),
        });
    }
    let header = Header {
        version,
        payload_len,
        crc: stored,
    };
    Ok((header, config, tensors))
}

fn check_capacity(what: Capacity, needed: usize, capacity: usize) -> Result<(), Error> {
    if needed > capacity {
        Err(Error::Capacity {
            what,
            needed: len_u32(needed),
            capacity: len_u32(capacity),
        })
    } else {
        Ok(())
    }
}

fn size(field: Field, value: usize, lo: usize, hi: usize) -> Result<(), Error> {
    if value < lo || value > hi {
        Err(Error::BadSize {
            field,
            value: len_u32(value),
        })
    } else {
        Ok(())
    }
}

fn length(at: Where, got: usize, expected: usize) -> Result<(), Error> {
    if got == expected {
        Ok(())
    } else {
        Err(Error::WrongLength {
            at,
            expected: len_u32(expected),
            got: len_u32(got),
        })
    }
}

fn frac(at: Where, value: u8) -> Result<(), Error> {
    if value > 15 {
        Err(Error::BadFormat {
            at,
            field: Field::FracBits,
            value: i32::from(value),
        })
    } else {
        Ok(())
    }
}

/// A right shift `a + b − c` that must lie in `[0, 31]`.
fn shift(at: Where, a: u8, b: u8, c: u8) -> Result<(), Error> {
    let s = i32::from(a) + i32::from(b) - i32::from(c);
    if (0..=31).contains(&s) {
        Ok(())
    } else {
        Err(Error::BadFormat {
            at,
            field: Field::Shift,
            value: s,
        })
    }
}

/// Bytes of the `weight` of a `[outputs, inputs]` layer of width `bits`:
/// `i16` and `i8` rows of `2 · inputs` and `inputs` bytes, packed `i4`
/// rows of `⌈inputs / 2⌉` bytes (each row starts on a byte).
pub const fn weight_bytes(bits: u8, outputs: usize, inputs: usize) -> usize {
    match bits {
        4 => outputs * crate::kernels::i4_row_bytes(inputs),
        16 => outputs * inputs * 2,
        _ => outputs * inputs,
    }
}

fn linear(at: Where, l: &Linear<'_>, outputs: usize, inputs: usize) -> Result<(), Error> {
    if l.bits != 4 && l.bits != 8 && l.bits != 16 {
        return Err(Error::BadWeightBits { at, bits: l.bits });
    }
    let expected = [outputs as u16, inputs as u16];
    let found = [l.outputs, l.inputs];
    if usize::from(l.outputs) != outputs || usize::from(l.inputs) != inputs {
        return Err(Error::WrongShape {
            at,
            expected,
            found,
        });
    }
    length(at, l.weight.len(), weight_bytes(l.bits, outputs, inputs))?;
    length(at, l.bias.len(), 4 * outputs)?;
    length(at, l.requant.len(), REQUANT_BYTES * outputs)?;
    for o in 0..outputs {
        if !l.requant(o).is_normalized() {
            return Err(Error::BadRequant {
                at,
                channel: o as u16,
            });
        }
    }
    frac(at, l.out_frac)
}

fn out_frac(at: Where, l: &Linear<'_>, want: u8) -> Result<(), Error> {
    if l.out_frac == want {
        Ok(())
    } else {
        Err(Error::BadFormat {
            at,
            field: Field::FracBits,
            value: i32::from(l.out_frac),
        })
    }
}

fn ggru(module: Module, g: &GGru<'_>, s: &Sizes, k: u8) -> Result<(), Error> {
    let at = |layer: u8| Where { module, layer };
    let (j, h) = (s.joints, s.hidden);
    length(at(0), g.adjacency.values.len(), 2 * j * j)?;
    frac(at(0), g.adjacency.frac)?;
    frac(at(0), g.g_frac)?;
    frac(at(0), g.cond_frac)?;
    frac(at(0), g.delta_frac)?;
    shift(at(0), g.adjacency.frac, H_FRAC, g.g_frac)?;
    let d_in = s.ggru_input(k);
    for (i, l) in g.x.iter().enumerate() {
        linear(at(1 + i as u8), l, h, d_in)?;
        out_frac(at(1 + i as u8), l, GATE_FRAC)?;
    }
    for (i, l) in g.h.iter().enumerate() {
        linear(at(4 + i as u8), l, h, h)?;
        out_frac(at(4 + i as u8), l, GATE_FRAC)?;
    }
    linear(at(7), &g.head[0], h, h)?;
    linear(at(8), &g.head[1], h, h)?;
    linear(at(9), &g.head[2], 3, h)?;
    out_frac(at(9), &g.head[2], g.delta_frac)
}

/// Checks every size, shape, length and format of a parsed blob, and that
/// it fits a workspace of `cap16` `i16` and `cap32` `i32` words. Returns the
/// sizes.
pub fn validate(
    config: &ConfigRecord<'_>,
    t: &Tensors<'_>,
    cap16: usize,
    cap32: usize,
) -> Result<Sizes, Error> {
    let s = Sizes::of(config);
    size(Field::Joints, s.joints, 2, MAX_JOINTS)?;
    size(Field::Hidden, s.hidden, 1, MAX_WIDTH)?;
    size(Field::SkeletonLatent, s.skeleton_latent, 1, MAX_WIDTH)?;
    size(Field::Condition, s.condition, 1, MAX_WIDTH / MAX_KERNEL)?;
    size(Field::TemporalKernel, s.kernel, 1, MAX_KERNEL)?;
    if s.kernel.is_multiple_of(2) {
        return Err(Error::BadSize {
            field: Field::TemporalKernel,
            value: len_u32(s.kernel),
        });
    }
    size(Field::Blocks, s.blocks, 1, MAX_BLOCKS)?;
    if !(config.fps.is_finite() && config.fps > 0.0) {
        return Err(Error::BadSize {
            field: Field::Fps,
            value: config.fps.to_bits(),
        });
    }
    if !matches!(config.zero_bone_scale, ZERO_BONE_ONE | ZERO_BONE_PARENT) {
        return Err(Error::BadSize {
            field: Field::ZeroBoneScale,
            value: u32::from(config.zero_bone_scale),
        });
    }
    for &st in config.strides {
        size(Field::Stride, usize::from(st), 1, MAX_STRIDE)?;
    }
    let cfg = Where {
        module: Module::Template,
        layer: 0xFF,
    };
    frac(cfg, config.pos_frac)?;
    length(cfg, config.parents.len(), s.joints)?;
    for (j, &p) in config.parents.iter().enumerate() {
        let ok = if j == 0 {
            p == 0xFF
        } else {
            usize::from(p) < j
        };
        if !ok {
            return Err(Error::BadParent {
                joint: j as u16,
                parent: p,
            });
        }
    }
    if !config.contact_pairs.len().is_multiple_of(2) {
        return Err(Error::BadSize {
            field: Field::ContactPair,
            value: len_u32(config.contact_pairs.len()),
        });
    }
    for &p in config.contact_pairs {
        size(Field::ContactPair, usize::from(p), 0, s.joints - 1)?;
    }

    // MLP2.
    let m = |layer: u8| Where {
        module: Module::Mlp2,
        layer,
    };
    frac(m(0), t.mlp2.in_frac)?;
    let mut inputs = s.skeleton_latent;
    let outs = [128, 64, 32, s.joints - 1];
    for (i, (l, &o)) in t.mlp2.layers.iter().zip(&outs).enumerate() {
        linear(m(i as u8), l, o, inputs)?;
        inputs = o;
    }

    ggru(Module::Ggru1, &t.ggru1, &s, 1)?;
    ggru(Module::Ggru2, &t.ggru2, &s, 2)?;

    // ST-GCN3.
    let e = |layer: usize| Where {
        module: Module::Stgcn3,
        layer: layer as u8,
    };
    length(
        e(0),
        t.stgcn3.adjacency.values.len(),
        2 * s.joints * s.joints,
    )?;
    frac(e(0), t.stgcn3.adjacency.frac)?;
    if t.stgcn3.blocks.len() != s.blocks {
        return Err(Error::BadSize {
            field: Field::Blocks,
            value: len_u32(t.stgcn3.blocks.len()),
        });
    }
    let c = s.condition;
    let mut in_frac = config.pos_frac;
    for (i, b) in t.stgcn3.blocks.iter().enumerate() {
        let c_in = s.block_input(i);
        frac(e(1 + 3 * i), b.ax_frac)?;
        shift(e(1 + 3 * i), t.stgcn3.adjacency.frac, in_frac, b.ax_frac)?;
        linear(e(1 + 3 * i), &b.graph, c, 2 * c_in)?;
        length(e(2 + 3 * i), b.bn1.mult.len(), 4 * c)?;
        length(e(2 + 3 * i), b.bn1.offset.len(), 4 * c)?;
        frac(e(2 + 3 * i), b.bn1.out_frac)?;
        if b.bn1.shift > 62 {
            return Err(Error::BadFormat {
                at: e(2 + 3 * i),
                field: Field::Shift,
                value: i32::from(b.bn1.shift),
            });
        }
        linear(e(3 + 3 * i), &b.tconv, c, s.kernel * c)?;
        in_frac = b.tconv.out_frac;
    }
    // c_B is the last block's output; G-GRU2 reads it at its cond_frac.
    if t.ggru2.cond_frac != in_frac {
        return Err(Error::BadFormat {
            at: Where {
                module: Module::Ggru2,
                layer: 0,
            },
            field: Field::FracBits,
            value: i32::from(t.ggru2.cond_frac),
        });
    }

    // Templates.
    length(cfg, t.templates.len(), usize::from(config.templates))?;
    for (i, tpl) in t.templates.iter().enumerate() {
        let at = Where {
            module: Module::Template,
            layer: i as u8,
        };
        let frames = tpl.frames as usize;
        size(
            Field::Frames,
            frames,
            1,
            u32::MAX as usize / (6 * MAX_JOINTS),
        )?;
        length(at, tpl.q_a.len(), frames * s.joints * 6)?;
        length(at, tpl.q_b.len(), frames * s.joints * 6)?;
        if tpl.name.is_empty() || t.templates.iter().take(i).any(|o| o.name == tpl.name) {
            return Err(Error::BadSize {
                field: Field::Templates,
                value: i as u32,
            });
        }
    }

    let computed = s.workspace_bytes();
    if usize::try_from(config.workspace_bytes).ok() != Some(computed) {
        return Err(Error::WorkspaceMismatch {
            declared: config.workspace_bytes,
            computed: len_u32(computed),
        });
    }
    check_capacity(Capacity::WorkspaceI16, s.workspace_i16(), cap16)?;
    check_capacity(Capacity::WorkspaceI32, s.workspace_i32(), cap32)?;
    Ok(s)
}

/// Serializes a blob: header + `postcard(config) ++ postcard(tensors)`.
/// `out` must be large enough; returns the bytes written. For the exporter
/// and tests (the runtime never writes blobs).
pub fn write(
    config: &ConfigRecord<'_>,
    tensors: &Tensors<'_>,
    out: &mut [u8],
) -> Result<usize, postcard::Error> {
    let Some((head, body)) = out.split_at_mut_checked(HEADER_LEN) else {
        return Err(postcard::Error::SerializeBufferFull);
    };
    let n1 = postcard::to_slice(config, body)?.len();
    let (_, rest) = body.split_at_mut(n1);
    let n2 = postcard::to_slice(tensors, rest)?.len();
    let payload = &body[..n1 + n2];
    head.copy_from_slice(&Header::for_payload(payload).to_bytes());
    Ok(HEADER_LEN + n1 + n2)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc32_check_value() {
        assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
        assert_eq!(crc32(b""), 0);
        assert_eq!(crc32(b"a"), 0xE8B7_BE43);
    }

    #[test]
    fn header_layout() {
        let h = Header {
            version: 1,
            payload_len: 0x0102_0304,
            crc: 0xAABB_CCDD,
        };
        assert_eq!(
            h.to_bytes(),
            [b'I', b'A', b'U', b'G', 1, 0, 0, 0, 4, 3, 2, 1, 0xDD, 0xCC, 0xBB, 0xAA]
        );
    }

    #[test]
    fn postcard_bytes_are_length_prefixed_and_borrowed() {
        // A Linear record: varint fields, then each byte string as
        // varint(len) ++ bytes.
        let l = Linear {
            bits: 8,
            outputs: 1,
            inputs: 2,
            out_frac: 11,
            weight: &[0xFF, 0x01],
            bias: &[5, 0, 0, 0],
            requant: &[0, 0, 0, 0x40, 0xFF],
        };
        let mut buf = [0u8; 64];
        let start = buf.as_ptr() as usize;
        let bytes = postcard::to_slice(&l, &mut buf).unwrap();
        assert_eq!(
            bytes,
            &[8, 1, 2, 11, 2, 0xFF, 1, 4, 5, 0, 0, 0, 5, 0, 0, 0, 0x40, 0xFF]
        );
        let back: Linear<'_> = postcard::from_bytes(bytes).unwrap();
        assert_eq!(back, l);
        assert_eq!(back.bias(0), 5);
        assert_eq!(back.requant(0), Requant::IDENTITY);
        // Zero-copy: the slice points into `buf`.
        let w = back.weight.as_ptr() as usize;
        assert!(w >= start && w < start + 64);
    }

    #[test]
    fn header_errors() {
        assert_eq!(parse(&[0; 3]), Err(Error::Truncated { needed: 16, got: 3 }));
        let mut b = [0u8; 16];
        assert_eq!(parse(&b), Err(Error::BadMagic { found: [0; 4] }));
        b[..4].copy_from_slice(&MAGIC);
        assert_eq!(parse(&b), Err(Error::UnsupportedVersion { found: 0 }));
        b[4] = 5;
        assert_eq!(
            parse(&b),
            Err(Error::NewerVersion {
                found: 5,
                supported: 4
            })
        );
        for v in 1..4 {
            b[4] = v;
            assert_eq!(
                parse(&b),
                Err(Error::UnsupportedVersion {
                    found: u16::from(v)
                })
            );
        }
        b[4] = 4;
        b[6] = 1;
        assert_eq!(parse(&b), Err(Error::Reserved { found: 1 }));
        b[6] = 0;
        b[8] = 10;
        assert_eq!(
            parse(&b),
            Err(Error::Truncated {
                needed: 26,
                got: 16
            })
        );
        b[8] = 0;
        // Empty payload, CRC 0: decodes nothing.
        assert_eq!(
            parse(&b),
            Err(Error::Malformed {
                section: Section::Config
            })
        );
        b[12] = 1;
        assert_eq!(
            parse(&b),
            Err(Error::BadCrc {
                stored: 1,
                computed: 0
            })
        );
    }
}
