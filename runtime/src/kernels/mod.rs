//! The integer kernels: one entry point per operation the model needs,
//! the packed `i8` weight layout, and the choice of each target's fast
//! paths.
//!
//! # One contract per operation
//!
//! As in CMSIS-NN (one function per operator, `arm_fully_connected_s8`,
//! with the target paths inside it), each operation is **one** public
//! function, and its portable body is its specification:
//!
//! | operation | entry point |
//! |---|---|
//! | a linear layer over all joints, `i4`, `i8` or `i16` weights, with its requantization | [`linear`] |
//! | partial sums of a linear layer over a range of inputs (the G-GRU head's last layer) | [`linear_partial`] |
//! | the `i32` partial sums of a linear layer over its first inputs (the G-GRU input columns that stay the same for a rollout) | [`linear_sums`] |
//! | a linear layer over its last inputs after those sums, with its requantization | [`linear_tail`] |
//! | the adjacency product `A·H` | [`matmul_adjacency`] |
//! | the sigmoid gates `r`, `u` | [`gate_sigmoid`] |
//! | the tanh candidate gate | [`gate_tanh`] |
//! | the state update | [`gru_update`] |
//! | the state update of one channel chunk of every joint (a `[J, n]` gate tile against the `[J, d]` state) | [`gru_update_rows`] |
//!
//! Callers (`crate::layers`, `crate::tasks`) name only these: how a
//! layer is blocked (output-blocked tiles for few inputs, four rows per
//! pass with AVX2, pairs of rows with fused requantization on
//! Cortex-M4/M7, row by row) is decided inside [`linear`], from what the
//! target says it has.
//!
//! # Where the target paths are, and where they are chosen
//!
//! - `kernels/portable/`: the portable code of every operation and the
//!   building blocks it is made of (`linear.rs`: the linear layer). No
//!   target `cfg` appears there: at each point where a target can take
//!   over (a prefix of a widening, a whole batch of row pairs, an
//!   adjacency row, …) the code asks `Fast`, the build's implementation of
//!   the private trait `FastPaths`, whose every method declines by default;
//!   a declined path is a constant `false` that the optimiser removes.
//! - `kernels/cortex_m/` (Cortex-M4/M7/M33: `SMLAD`/`SXTB16` assembly and
//!   the gate kernels), `kernels/mve/` (Cortex-M55: MVE assembly),
//!   `kernels/x86/` (AVX2 and AVX-512 VNNI intrinsics, and the CPU
//!   detection that chooses between them at run time): each folder's
//!   `mod.rs` implements `FastPaths` for its target, the rest is the
//!   target code, with the audit of every `unsafe` block beside it.
//! - The choice is made in one place, this module: one `cfg` per target
//!   makes `Fast` that target's implementation (the portable one,
//!   `portable::Portable`, where none applies: a `+reserve-r9` build, any
//!   other architecture); on x86-64 the implementation then asks
//!   `x86::cpu` at run time which set is in force ([`KernelSet`]).
//!
//! Every fast path computes exactly the integers of the portable code it
//! replaces: the runtime's tests force each x86-64 set in turn, the
//! firmware's `kernels` binary holds the Arm paths to an `i64` reference
//! on the QEMU boards (through the hidden [`parts`] module), and the
//! golden digests and the integer snapshot check the whole model.
//!
//! # Common contract
//!
//! - Integer only, no allocation, no float; no `unsafe` outside the
//!   target folders (`cortex_m/`, `mve/`, `x86/`), where every `unsafe`
//!   block carries its `// SAFETY:` audit (`clippy::undocumented_unsafe_blocks`
//!   is denied for the crate).
//! - **Lengths are validated once by the caller** (the model loader). The
//!   kernels derive their dimensions from the slices as documented on each
//!   function and stay safe if the lengths disagree anyway: they then process
//!   the common prefix and leave the rest of the output untouched. They never
//!   index out of bounds and never panic.
//! - Accumulation is exact (no wrap-around) within the stated bounds, so
//!   any summation order gives the same integer; the one rounding step of a
//!   layer is [`crate::fixed::Requant::apply`].
//! - Activations are symmetric (no zero points), matrices row-major.
//!
//! # How a linear layer runs (portable)
//!
//! A layer `y[r][o] = Σₖ x[r][k] · w[o][k]` over `rows` joints is computed
//! one weight row at a time: the row is **widened once** into an `i16`
//! scratch row in natural order ([`unpack_i8_row`] for `i8` weights,
//! [`parts::decode_i16_row`] for `i16` weights), and that widened row then
//! serves every joint ([`parts::dot_w8`], [`parts::dot_w16`]). So each
//! weight is read from the blob (flash) and unpacked once per layer call,
//! however many joints there are, and the inner loop is a plain `i16 ×
//! i16` dot product of two contiguous rows, which LLVM vectorises
//! (`pmaddwd` on x86-64, see `BENCHMARKS.md`).
//!
//! # The packed `i8` layout (blob formats 2 and later)
//!
//! An `i8` weight row of `d_in` inputs is stored in groups of four: inputs
//! `4g .. 4g + 4` as the bytes `w[4g], w[4g+2], w[4g+1], w[4g+3]`; the last
//! `d_in mod 4` weights follow in natural order. Read as one little-endian
//! 32-bit word per group, the Cortex-M4 `SXTB16` instruction (bytes 0 and
//! 2, sign-extended into the two halfwords) yields the pair
//! `(w[4g], w[4g+1])`, and `SXTB16` with `ROR #8` the pair
//! `(w[4g+2], w[4g+3])`: exactly the pairs that line up with the two words
//! of one `LDRD` of the activations `x[4g .. 4g+4]` for two `SMLAD`s.
//! [`unpack_i8_row`] is that computation in portable Rust (one group → two
//! `i16` pairs in natural order), [`pack_i8_row`] the exporter's side, and
//! [`packed_index`] the position of any single weight. `i16` weights are
//! stored in natural order (little endian).
//!
//! # The packed `i4` layout (`bits = 4`)
//!
//! An `i4` weight row of `d_in` inputs takes [`i4_row_bytes`]`(d_in) =
//! ⌈d_in / 2⌉` bytes: input `2i` in the low nibble of byte `i`, input
//! `2i + 1` in its high nibble, each nibble a 4-bit two's-complement
//! integer (`-8 ..= 7`); an odd row's last high nibble is padding (written
//! 0, never read). [`unpack_i4_row`] widens a row into the same `i16`
//! scratch row as an `i8` one, and the layer then runs the `i8` dot
//! products on it (`|w| ≤ 8`, inside their bound); [`pack_i4_row`] is the
//! exporter's side. No target has an `i4` fast path, and no fast path
//! reads `i4` bytes: [`linear`] rewrites four rows of an `i4` layer at a
//! time as a small `i8` layer on the stack (the same weights, biases and
//! requantizers) and runs the `i8` path on it, with the target's `i8`
//! shapes (fused pairs on Cortex-M4/M7, quads with AVX2, …), which compute
//! the exact sums of any `i8` weights. So an `i4` layer gives the same
//! integers on every target, about as fast as an `i8` one; the `i4` code
//! is out of line, so the `i8` and `i16` paths compile as they did
//! without it.

/// One set of kernels: the portable Rust of this module, or the target
/// code that its entry points call instead (the same integers, see the
/// module docs). [`active`] names the set that runs.
///
/// # How a set is chosen
///
/// - **x86-64, at run time**: every x86-64 build holds the portable
///   kernels, the AVX2 kernels (`kernels/x86/avx2.rs`) and the AVX-512 VNNI
///   kernel (`kernels/x86/vnni.rs`), the latter two compiled with
///   `#[target_feature(enable = ...)]` whatever the build's own target
///   features. A build without AVX2 (the default `x86-64` target, SSE2)
///   asks the CPU once, on the first kernel call (CPUID and `XGETBV`, in
///   `no_std`; `kernels/x86/cpu.rs`), and runs the best set it has; a build
///   whose target features already enable a set (`-C target-cpu=native`)
///   runs that one without asking. The entry points call the target code
///   only while its set is in force.
/// - **Arm, at compile time**: the Cortex-M4/M7 DSP assembly where the
///   target has the DSP extension and no MVE (Cortex-M4, M7, and M33 with
///   `target-cpu=cortex-m33`), the MVE assembly on Cortex-M55, chosen by
///   `cfg` as before (an MCU build is for one core). A build whose flags
///   reserve `r9` (`+reserve-r9`, an `rwpi` relocation model), or that sets
///   `--cfg interaug_no_arm_asm`, leaves the DSP and MVE assembly out
///   (blocks of both name `r9`; `build.rs`) and runs the portable kernels.
/// - Anything else runs [`KernelSet::Portable`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum KernelSet {
    /// The portable Rust loops (vectorised by LLVM for the build's
    /// target features only).
    Portable,
    /// x86-64 AVX2 (`VPMADDWD`): the `i8` layers four rows at a time, the
    /// `i16` rows with one `VPMADDWD` per 16 inputs where the activations'
    /// bound allows (split-byte otherwise), the split-byte `i16` blocks,
    /// `A·H`, the gates, the requantization of the `i8` layers, of the
    /// `i16` rows and of whole `i16` blocks.
    Avx2,
    /// x86-64 AVX-512 VNNI (`VPDPWSSD`) for the `i8` dot products and the
    /// widening of `i8` rows, AVX2 for the rest.
    Avx512Vnni,
    /// The Cortex-M4/M7 `SMLAD`/`SXTB16` assembly (Arm with the DSP
    /// extension, no MVE, `r9` not reserved; chosen at compile time).
    CortexMDsp,
    /// The Cortex-M55 MVE (Helium) assembly (`r9` not reserved; chosen at
    /// compile time).
    CortexMMve,
}

impl KernelSet {
    /// The sets an x86-64 build holds, each running on every CPU that
    /// runs the next.
    pub const X86_64: [KernelSet; 3] = [Self::Portable, Self::Avx2, Self::Avx512Vnni];

    /// A short name: `portable`, `avx2`, `avx512-vnni`, `cortex-m-dsp`,
    /// `cortex-m-mve`.
    pub const fn name(self) -> &'static str {
        match self {
            Self::Portable => "portable",
            Self::Avx2 => "avx2",
            Self::Avx512Vnni => "avx512-vnni",
            Self::CortexMDsp => "cortex-m-dsp",
            Self::CortexMMve => "cortex-m-mve",
        }
    }
}

impl core::fmt::Display for KernelSet {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.name())
    }
}

/// The kernel set that runs now: on x86-64 the one chosen at run time
/// (chosen by this call if no kernel has run yet), elsewhere the build's.
#[inline]
pub fn active() -> KernelSet {
    #[cfg(target_arch = "x86_64")]
    {
        cpu::in_force()
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        BUILD_SET
    }
}

/// Whether this build chooses its kernel set at run time, from the CPU
/// (x86-64 builds whose target features do not enable AVX2, the default
/// target among them); otherwise the build's target features chose it.
pub const CHOSEN_AT_RUN_TIME: bool =
    cfg!(all(target_arch = "x86_64", not(target_feature = "avx2")));

/// Whether this build can run `set` on this CPU: on x86-64
/// [`KernelSet::Portable`] always, and the AVX2 and AVX-512 VNNI sets
/// where the CPU has them (a build whose target features enable a set
/// takes that set as the best the CPU has); elsewhere only the build's
/// set.
pub fn supported(set: KernelSet) -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        cpu::runs(set)
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        set == BUILD_SET
    }
}

/// **For tests and benchmarks only** (hidden from the docs, not a stable
/// API): puts `set` in force for the whole process, if [`supported`], so
/// that a test on an AVX2 machine can run the portable kernels too; `None`
/// goes back to the set chosen by default. Returns whether `set` is now
/// in force. The setting is global (an atomic, not per thread) and takes
/// effect at the next kernel call: a test that compares sets must be the
/// only one of its process that forces one (`tests/tests/kernel_sets.rs`
/// is a test binary of its own). Every set gives the same integers, so
/// this changes the speed of other threads, never their outputs. On
/// targets without run-time selection only the build's set is accepted.
#[doc(hidden)]
pub fn force(set: Option<KernelSet>) -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        cpu::force(set)
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        set.is_none_or(|s| s == BUILD_SET)
    }
}

/// The set of a build without run-time selection (its `cfg`, through
/// `Fast`).
#[cfg(not(target_arch = "x86_64"))]
const BUILD_SET: KernelSet = <Fast as FastPaths>::SET;

/// The portable kernels: the specification of every operation, and the
/// building blocks the target paths share.
pub(crate) mod portable;

/// The Cortex-M4/M7/M33 fast paths (`SMLAD`/`SXTB16` assembly).
#[cfg(interaug_kernels = "cortex_m")]
mod cortex_m;

/// The Cortex-M55 fast paths (MVE assembly).
#[cfg(interaug_kernels = "mve")]
mod mve;

/// The x86-64 fast paths (AVX2 and AVX-512 VNNI, chosen at run time) and
/// the CPU detection.
#[cfg(target_arch = "x86_64")]
mod x86;

#[cfg(target_arch = "x86_64")]
use x86::cpu;

// The one place where a build's fast paths are chosen: `Fast` is the
// target's implementation of `FastPaths` (the portable one, which has none,
// where no other applies), by the `interaug_kernels` cfg of `build.rs`.
#[cfg(interaug_kernels = "cortex_m")]
use cortex_m::CortexM as Fast;
#[cfg(interaug_kernels = "mve")]
use mve::Mve as Fast;
#[cfg(interaug_kernels = "portable")]
use portable::Portable as Fast;
#[cfg(target_arch = "x86_64")]
use x86::X86 as Fast;

/// The fast paths a target may have: one method per place where the
/// portable kernels ([`portable`]) can hand work to target code. Every
/// default declines (`false`, `0` or `None`: nothing written), so the
/// portable code computes that part itself; a target's implementation
/// (`Fast`, chosen once above) overrides the ones it has, each giving the
/// integers of the portable code it replaces. The methods are `#[inline]`
/// and static: a declined path is a constant that the optimiser removes.
///
/// Argument conventions are those of the portable function named in each
/// method's documentation, which checks the shapes before calling it.
#[allow(clippy::too_many_arguments, unused_variables)]
trait FastPaths {
    /// The set these paths are ([`active`] off x86-64).
    const SET: KernelSet;
    /// Channels per accumulator block of [`matmul_adjacency`]'s portable
    /// rows.
    const CHANNEL_BLOCK: usize = 16;
    /// Whether `i8` layers run two output rows per pass
    /// ([`portable::pairs_requant_w8`], [`portable::dot2_rows_w8_i32`]).
    const PAIRED_ROWS: bool = false;
    /// Whether `i16` layers with few inputs run by rows or pairs of rows
    /// rather than output-blocked (Arm with DSP: `SMLALD`/`VMLALDAVA` row
    /// kernels, where a blocked form would keep sixteen `i64` sums; the
    /// same integers either way).
    const ROWS_FOR_W16: bool = cfg!(all(target_arch = "arm", target_feature = "dsp"));
    /// Whether the target has kernels that take a bound from the
    /// activations ([`FastPaths::w16_bounded`],
    /// [`FastPaths::adjacency_bounded`]): a constant, so that the other
    /// targets' layers compile none of the code that takes the bounds.
    const BOUNDED: bool = false;

    /// A prefix of [`portable::unpack_i8_row`]; returns the weights done (a
    /// multiple of four).
    #[inline]
    fn unpack_i8_prefix(packed: &[u8], out: &mut [i16]) -> usize {
        0
    }
    /// All of [`portable::decode_i16_row`], or `false`.
    #[inline]
    fn decode_i16_row(bytes: &[u8], out: &mut [i16]) -> bool {
        false
    }
    /// All of [`portable::dot_rows_w8_i32`], or `false`.
    #[inline]
    fn dot_rows_w8_i32(w: &[i16], x: &[i16], sums: &mut [i32]) -> bool {
        false
    }
    /// All of [`portable::requantize_i32`], or `false`.
    #[inline]
    fn requantize_i32(
        sums: &[i32],
        b: i32,
        m: i32,
        s: u32,
        relu: bool,
        out: &mut [i16],
        stride: usize,
    ) -> bool {
        false
    }
    /// All of [`portable::unpack_i8_rows2`], or `false`.
    #[inline]
    fn unpack_i8_rows2(row0: &[u8], row1: &[u8], d: usize, out: &mut [i16]) -> bool {
        false
    }
    /// All of [`portable::dot2_rows_w8_i32`], or `false`.
    #[inline]
    fn dot2_rows_w8_i32(
        w2: &[i16],
        x: &[i16],
        d: usize,
        sums0: &mut [i32],
        sums1: &mut [i32],
    ) -> bool {
        false
    }
    /// Whether `i8` layers run [`portable::QUAD`] rows per pass now.
    #[inline]
    fn quad_rows() -> bool {
        false
    }
    /// [`portable::dot4_packed_rows_w8_i32`] then [`portable::requant_quads`]
    /// of its sums in one call: `Some` (the joints requantized) or `None`
    /// (nothing written).
    #[inline]
    #[allow(clippy::too_many_arguments)]
    fn dot4_requant(
        rows: [&[u8]; portable::QUAD],
        x: &[i16],
        d: usize,
        sums: &mut [[i32; portable::QUAD]],
        wide: &mut [i16],
        q: &portable::QuadRequant,
        out: &mut [i16],
        start: usize,
        stride: usize,
    ) -> Option<usize> {
        None
    }
    /// All of [`portable::dot4_packed_rows_w8_i32`], or `false`.
    #[inline]
    fn dot4_packed_rows_w8_i32(
        rows: [&[u8]; portable::QUAD],
        x: &[i16],
        d: usize,
        sums: &mut [i32],
        wide: &mut [i16],
    ) -> bool {
        false
    }
    /// [`portable::pair_requant_w8`]: `Some(result)`, or `None` to decline.
    #[inline]
    fn pair_requant_w8(
        rows2: &[u8],
        d: usize,
        x: &[i16],
        n: usize,
        q: [portable::FastRequant; 2],
        relu: bool,
        out: &mut [i16],
        at: usize,
        stride: usize,
        w2: &mut [i16],
    ) -> Option<bool> {
        None
    }
    /// [`portable::pairs_requant_w8`] (shapes not yet checked): the pairs
    /// done, or `None` to decline.
    #[inline]
    fn pairs_requant_w8(
        rows: &[u8],
        d: usize,
        x: &[i16],
        n: usize,
        q: &[[portable::FastRequant; 2]],
        relu: bool,
        out: &mut [i16],
        at: usize,
        stride: usize,
        scratch: &mut [i16],
    ) -> Option<usize> {
        None
    }
    /// A prefix of the joints of [`portable::pair_requant_w16`]; returns
    /// the joints done.
    #[inline]
    fn pair_requant_w16(
        rows2: &[u8],
        d: usize,
        x: &[i16],
        n: usize,
        q: [portable::WideRequant; 2],
        relu: bool,
        out: &mut [i16],
        at: usize,
        stride: usize,
    ) -> usize {
        0
    }
    /// [`portable::pairs_requant_w16`] (shapes not yet checked): the pairs
    /// done, or `None` to decline.
    #[inline]
    fn pairs_requant_w16(
        rows: &[u8],
        d: usize,
        x: &[i16],
        n: usize,
        q: &[[portable::WideRequant; 2]],
        relu: bool,
        out: &mut [i16],
        at: usize,
        stride: usize,
    ) -> Option<usize> {
        None
    }
    /// All of [`portable::dot_rows_w16`], or `false`.
    #[inline]
    fn dot_rows_w16(w: &[i16], x: &[i16], sums: &mut [i64]) -> bool {
        false
    }
    /// Whether [`portable::dot_rows_w16_bounded`] has a kernel now.
    #[inline]
    fn w16_bounded() -> bool {
        false
    }
    /// All of [`portable::dot_rows_w16_bounded`] (`xmax`: the inputs'
    /// [`portable::InputMaxima`]), or `false`.
    #[inline]
    fn dot_rows_w16_bounded(w: &[i16], x: &[i16], xmax: &[u16], sums: &mut [i64]) -> bool {
        false
    }
    /// All of [`portable::InputMaxima::of`] (`max`: the `d` maxima), or
    /// `false`.
    #[inline]
    fn input_maxima(x: &[i16], rows: usize, max: &mut [u16]) -> bool {
        false
    }
    /// All of [`portable::dot2_rows_w16le_bounded`] (rows of at least `2 ·
    /// d` bytes), or `false`.
    #[inline]
    fn dot2_rows_w16le_bounded(
        w: [&[u8]; 2],
        d: usize,
        x: &[i16],
        xmax: &[u16],
        sums: &mut [[i64; 2]],
    ) -> bool {
        false
    }
    /// All of [`portable::dot4_rows_w16le_i32`], or `None`.
    #[inline]
    fn dot4_rows_w16le_i32(
        w: [&[u8]; portable::QUAD],
        d: usize,
        x: &[i16],
        xmax: &[u16],
        sums: &mut [[i32; portable::QUAD]],
        wide: &mut [[i64; portable::QUAD]],
    ) -> Option<u32> {
        None
    }
    /// All of [`portable::dot_rows_w16le_short`], or `false`.
    #[inline]
    fn dot_rows_w16le_short(w: &[u8], d: usize, x: &[i16], sums: &mut [i64]) -> bool {
        false
    }
    /// All of [`portable::dot_rows_w16_i32`] (every sum fits `i32`), or
    /// `false`.
    #[inline]
    fn dot_rows_w16_i32(w: &[i16], x: &[i16], sums: &mut [i32]) -> bool {
        false
    }
    /// A prefix of [`portable::requant_quads`]; returns the joints done.
    #[inline]
    fn requant_quads(
        sums: &[[i32; portable::QUAD]],
        q: &portable::QuadRequant,
        out: &mut [i16],
        start: usize,
        stride: usize,
    ) -> usize {
        0
    }
    /// Whether [`portable::requant_block`] has a vector form now.
    #[inline]
    fn block_requant() -> bool {
        false
    }
    /// All of [`portable::requant_block`], or `false`.
    #[inline]
    fn requant_block(sums: &[i64; OUT_BLOCK], q: &portable::BlockRequant, out: &mut [i16]) -> bool {
        false
    }
    /// Rows of [`portable::tail_rows_requant`] done (a bit mask), or 0.
    #[inline]
    fn tail_rows_requant(
        t: &portable::TailRows<'_>,
        q: &portable::BlockRequant,
        out: &mut [i16],
        stride: usize,
        col: usize,
    ) -> u32 {
        0
    }
    /// Whether output-blocked `i16` layers run through
    /// [`portable::SplitBlock`] now.
    #[inline]
    fn split_w16() -> bool {
        false
    }
    /// [`portable::SplitBlock::dot`], or `None`.
    #[inline]
    fn split_block_dot(parts: &portable::SplitParts, x: &[i16]) -> Option<[i64; OUT_BLOCK]> {
        None
    }
    /// [`portable::SplitBlock::dot_from`], or `None`.
    #[inline]
    fn split_block_dot_from(
        parts: &portable::SplitParts,
        x: &[i16],
        base: &[i32; OUT_BLOCK],
    ) -> Option<[i64; OUT_BLOCK]> {
        None
    }
    /// All of [`portable::sigmoid_add_q11`], or `false`.
    #[inline]
    fn sigmoid_add_q11(a: &mut [i16], b: &[i16]) -> bool {
        false
    }
    /// All of [`portable::tanh_gate_q11`], or `false`.
    #[inline]
    fn tanh_gate_q11(c: &mut [i16], x: &[i16], r: &[i16]) -> bool {
        false
    }
    /// All of [`portable::state_update_q15`], or `false`.
    #[inline]
    fn state_update_q15(h: &mut [i16], u: &[i16], c: &[i16]) -> bool {
        false
    }
    /// A prefix of [`gate_sigmoid`]; returns the elements done.
    #[inline]
    fn gate_sigmoid_prefix(a: &mut [i16], b: &[i16]) -> usize {
        0
    }
    /// A prefix of [`gate_tanh`]; returns the elements done.
    #[inline]
    fn gate_tanh_prefix(c: &mut [i16], x: &[i16], r: &[i16]) -> usize {
        0
    }
    /// A prefix of [`gru_update`]; returns the elements done.
    #[inline]
    fn gru_update_prefix(h: &mut [i16], u: &[i16], c: &[i16]) -> usize {
        0
    }
    /// All of [`portable::gru_update_rows`] (every row whole), or `false`
    /// having updated nothing.
    #[inline]
    fn gru_update_rows(
        h: &mut [i16],
        d: usize,
        o0: usize,
        n: usize,
        u: &[i16],
        c: &[i16],
        rows: usize,
    ) -> bool {
        false
    }
    /// Whether [`matmul_adjacency`] also sums in `i32` the rows whose
    /// `l1 = Σ|a|` times the largest `|h|` is below `2³¹` (the same
    /// exact sums; `adjacency_row_i32` then takes those rows too).
    #[inline]
    fn adjacency_bounded() -> bool {
        false
    }
    /// One output row of [`matmul_adjacency`] with `l1 = Σ|a| < 2¹⁶`, or
    /// `l1 · max|h| < 2³¹` where [`FastPaths::adjacency_bounded`]
    /// (exact `i32` sums), or `false`.
    #[inline]
    fn adjacency_row_i32(
        a_row: &[i16],
        l1: u32,
        h: &[i16],
        d: usize,
        frac_bits: u32,
        out_row: &mut [i16],
    ) -> bool {
        false
    }
    /// The rows of [`matmul_adjacency`] whose bit is set in `rows`
    /// (`joints ≤ 32`), each one the caller has shown to have exact `i32`
    /// sums (as for [`FastPaths::adjacency_row_i32`]), all at once; returns
    /// the rows done as a bit mask (0: none, nothing written).
    #[inline]
    #[allow(clippy::too_many_arguments)]
    fn adjacency_rows_i32(
        a: &[i16],
        joints: usize,
        h: &[i16],
        d: usize,
        frac_bits: u32,
        rows: u32,
        out: &mut [i16],
    ) -> u32 {
        0
    }
    /// One output row of [`matmul_adjacency`] with `l1 ≥ 2¹⁶`, or `false`.
    #[inline]
    fn adjacency_row_i64(
        a_row: &[i16],
        h: &[i16],
        d: usize,
        frac_bits: u32,
        out_row: &mut [i16],
    ) -> bool {
        false
    }
    /// Channels `c0 .. c0 + out.len()` (one [`FastPaths::CHANNEL_BLOCK`])
    /// of one output row of [`matmul_adjacency`], `i32` sums (`narrow`)
    /// or `i64` ones, or `false`.
    #[inline]
    fn adjacency_block(
        narrow: bool,
        a_row: &[i16],
        h: &[i16],
        d: usize,
        c0: usize,
        frac_bits: u32,
        out: &mut [i16],
    ) -> bool {
        false
    }
}

// The operations: one entry point each, the portable function of
// `portable`, which is its specification and asks `Fast` for the target's
// path inside.
pub use portable::{
    gate_sigmoid, gate_tanh, gru_update, gru_update_rows, linear, linear_partial, linear_sums,
    linear_tail, matmul_adjacency,
};

// The packed `i8` layout (the exporter writes it, the operations read it)
// and the constants the format's sizes follow.
pub use portable::{
    pack_i8_row, packed_index, unpack_i8_row, I8_CHUNK, OUT_BLOCK, PACK_GROUP, SMALL_INPUTS,
};

// The packed `i4` layout (`bits = 4`): portable on every target.
pub use portable::{i4_at, i4_row_bytes, pack_i4_row, unpack_i4_row, I4_MAX, I4_MIN};

/// **For the on-target kernel tests and the benchmarks only** (hidden
/// from the docs, not a stable API): the building blocks the operations
/// are made of, each with the target's fast path inside, so that
/// `firmware/src/bin/kernels.rs` can hold every assembly path to an `i64`
/// reference directly (the operations reach them only for the shapes a
/// model has).
#[doc(hidden)]
pub mod parts {
    pub use super::portable::{
        bias_fits, decode_i16_row, dot2_rows_w8_i32, dot4_packed_rows_w8_i32, dot_rows_w16,
        dot_rows_w16_i32, dot_rows_w8, dot_rows_w8_i32, dot_w16, dot_w8, pair_requant_w16,
        pair_requant_w8, pairs_requant_w16, pairs_requant_w8, requantize_i32, sigmoid_add_q11,
        state_update_q15, tanh_gate_q11, unpack_i8_rows2, FastRequant, WideRequant, PAIRS_MAX,
        QUAD,
    };
    pub use super::portable::{
        block_dot_w16, block_dot_w8, block_requant, quad_rows, requant_block, requant_quads,
        split_w16, BlockRequant, QuadRequant, SplitBlock, MVE, PAIRED_ROWS, ROWS_FOR_W16,
    };
}
#[cfg(test)]
mod tests {
    extern crate std;
    use super::portable::*;
    use super::*;
    #[allow(unused_imports)]
    use crate::activation::{sigmoid_q11, tanh_q11};
    #[allow(unused_imports)]
    use crate::fixed::{round_shift_i64, saturate_i16, saturate_i16_i64};
    use std::vec;
    use std::vec::Vec;

    use crate::test_rng::Rng;

    /// ⌊(v + 2^(s-1)) / 2^s⌋ with exact division.
    fn round_ref(v: i128, s: i32) -> i128 {
        if s <= 0 {
            return v << (-s);
        }
        let d = 1i128 << s;
        (v + d / 2).div_euclid(d)
    }

    #[test]
    fn packed_layout_hand_vectors() {
        // d_in = 6: one group of four, then a natural tail of two.
        let w: [i8; 6] = [1, 2, 3, 4, -5, -6];
        let mut p = [0u8; 6];
        pack_i8_row(&w, &mut p);
        assert_eq!(p, [1, 3, 2, 4, (-5i8) as u8, (-6i8) as u8]);
        // The word's bytes 0, 2 are inputs 0, 1; bytes 1, 3 inputs 2, 3
        // (SXTB16 and SXTB16 ROR 8).
        let word = u32::from_le_bytes([p[0], p[1], p[2], p[3]]);
        let lo = [(word & 0xFF) as u8 as i8, ((word >> 16) & 0xFF) as u8 as i8];
        let hi = [((word >> 8) & 0xFF) as u8 as i8, (word >> 24) as u8 as i8];
        assert_eq!((lo, hi), ([1, 2], [3, 4]));
        let mut back = [0i16; 6];
        unpack_i8_row(&p, &mut back);
        assert_eq!(back, [1, 2, 3, 4, -5, -6]);
        assert_eq!(
            (0..6).map(|k| packed_index(k, 6)).collect::<Vec<_>>(),
            [0, 2, 1, 3, 4, 5]
        );
        // Fewer than four weights: all natural.
        assert_eq!(packed_index(1, 3), 1);
        assert_eq!(packed_index(9, 6), 9);
    }

    #[test]
    fn pack_unpack_round_trip_random() {
        let mut rng = Rng(21);
        for _ in 0..200 {
            let d = rng.below(40) as usize;
            let w: Vec<i8> = (0..d).map(|_| rng.i8()).collect();
            let mut p = vec![0u8; d];
            pack_i8_row(&w, &mut p);
            for (k, &v) in w.iter().enumerate() {
                assert_eq!(p[packed_index(k, d)] as i8, v);
            }
            let mut back = vec![0i16; d];
            unpack_i8_row(&p, &mut back);
            assert!(back.iter().zip(&w).all(|(&a, &b)| a == i16::from(b)));
        }
    }

    /// `dot_rows_w8_i32` (the assembly or VNNI kernel where the build has
    /// one) against the exact sum, at the widths the fast paths take and
    /// around them, with every row count up to 13 and extreme values.
    #[test]
    fn dot_rows_w8_i32_vs_exact() {
        let mut rng = Rng(25);
        for d in [0usize, 4, 16, 31, 32, 33, 64, 96, 100, 128, 224, 256] {
            for rows in 0..14 {
                for extreme in [false, true] {
                    let w: Vec<i16> = (0..d)
                        .map(|_| if extreme { -128 } else { i16::from(rng.i8()) })
                        .collect();
                    let x: Vec<i16> = (0..rows * d + 3)
                        .map(|_| if extreme { i16::MIN } else { rng.i16() })
                        .collect();
                    let mut sums = vec![7i32; rows + 1];
                    assert!(dot_rows_w8_i32(&w, &x, &mut sums[..rows]));
                    for r in 0..rows {
                        let exact: i64 = (0..d)
                            .map(|k| i64::from(w[k]) * i64::from(x[r * d + k]))
                            .sum();
                        assert_eq!(i64::from(sums[r]), exact, "d {d} rows {rows} r {r}");
                    }
                    assert_eq!(sums[rows], 7, "d {d}: wrote past the rows");
                }
            }
        }
        assert!(!dot_rows_w8_i32(&[0; 257], &[0; 257], &mut [0]));
    }

    /// The two-row layout and kernel against the one-row ones.
    #[test]
    fn paired_rows_match_single_rows() {
        let mut rng = Rng(24);
        for case in 0..300 {
            let d = 4 * rng.below(65) as usize; // 0 ..= 256, multiples of 4
            let rows = rng.below(30) as usize;
            let nat: [Vec<i8>; 2] = core::array::from_fn(|_| (0..d).map(|_| rng.i8()).collect());
            let packed: Vec<Vec<u8>> = nat
                .iter()
                .map(|n| {
                    let mut p = vec![0u8; d];
                    pack_i8_row(n, &mut p);
                    p
                })
                .collect();
            let mut w2 = vec![0i16; 2 * d];
            assert!(unpack_i8_rows2(&packed[0], &packed[1], &mut w2));
            for g in 0..d / 4 {
                for i in 0..4 {
                    assert_eq!(w2[8 * g + i], i16::from(nat[0][4 * g + i]), "case {case}");
                    assert_eq!(
                        w2[8 * g + 4 + i],
                        i16::from(nat[1][4 * g + i]),
                        "case {case}"
                    );
                }
            }
            let x: Vec<i16> = (0..rows * d).map(|_| rng.i16()).collect();
            let (mut s0, mut s1) = (vec![0i32; rows], vec![0i32; rows]);
            assert!(dot2_rows_w8_i32(&w2, &x, d, &mut s0, &mut s1));
            for (k, n) in nat.iter().enumerate() {
                let w: Vec<i16> = n.iter().map(|&v| i16::from(v)).collect();
                let mut want = vec![0i32; rows];
                assert!(dot_rows_w8_i32(&w, &x, &mut want));
                assert_eq!(if k == 0 { &s0 } else { &s1 }, &want, "case {case} row {k}");
            }
        }
        // Refusals: not a multiple of four, longer than a chunk, short w2.
        let mut s = [0i32; 1];
        assert!(!dot2_rows_w8_i32(&[0; 12], &[0; 6], 6, &mut [0; 1], &mut s));
        assert!(!dot2_rows_w8_i32(
            &[0; 520],
            &[0; 260],
            260,
            &mut [0; 1],
            &mut s
        ));
        assert!(!dot2_rows_w8_i32(&[0; 7], &[0; 4], 4, &mut [0; 1], &mut s));
        assert!(!unpack_i8_rows2(&[0; 6], &[0; 6], &mut [0; 12]));
        assert!(!unpack_i8_rows2(&[0; 8], &[0; 8], &mut [0; 15]));
    }

    /// The `i4` layout by hand: nibble order, two's-complement signs, the
    /// padding nibble of an odd row, and a refused out-of-range weight.
    #[test]
    fn int4_layout_hand_vectors() {
        let w: [i8; 5] = [1, -2, 7, -8, -1];
        let mut p = [0xAAu8; 3];
        assert!(pack_i4_row(&w, &mut p));
        // Low nibble first: (1, -2) → 0xE1, (7, -8) → 0x87, (-1, pad 0) → 0x0F.
        assert_eq!(p, [0xE1, 0x87, 0x0F]);
        let mut back = [99i16; 6];
        unpack_i4_row(&p, &mut back[..5]);
        assert_eq!(back, [1, -2, 7, -8, -1, 99]);
        assert_eq!(
            (0..5).map(|k| i4_at(&p, k)).collect::<Vec<_>>(),
            [1, -2, 7, -8, -1]
        );
        assert_eq!(i4_at(&p, 6), 0, "past the end");
        assert_eq!(
            (i4_row_bytes(5), i4_row_bytes(256), i4_row_bytes(0)),
            (3, 128, 0)
        );
        // Out of range: nothing written.
        let mut q = [0x55u8; 2];
        assert!(!pack_i4_row(&[0, 8, 0], &mut q));
        assert!(!pack_i4_row(&[-9], &mut q));
        assert_eq!(q, [0x55, 0x55]);
    }

    /// Every row length up to 41 and every weight in range: pack then
    /// unpack is the identity, and each weight is where [`i4_at`] reads it.
    #[test]
    fn int4_pack_unpack_round_trip() {
        let mut rng = Rng(28);
        for case in 0..400 {
            let d = rng.below(42) as usize;
            let w: Vec<i8> = (0..d).map(|_| rng.i8() >> 4).collect();
            let mut p = vec![0u8; i4_row_bytes(d)];
            assert!(pack_i4_row(&w, &mut p), "case {case}");
            if d % 2 == 1 {
                assert_eq!(p[d / 2] >> 4, 0, "case {case}: padding nibble");
            }
            let mut back = vec![0i16; d];
            unpack_i4_row(&p, &mut back);
            for (k, &v) in w.iter().enumerate() {
                assert_eq!(back[k], i16::from(v), "case {case} k {k}");
                assert_eq!(i4_at(&p, k), i16::from(v), "case {case} k {k}");
            }
        }
        // As a packed i8 row: the bytes pack_i8_row writes for the same
        // weights, at every length.
        for d in 0..42usize {
            let w: Vec<i8> = (0..d).map(|_| rng.i8() >> 4).collect();
            let mut p4 = vec![0u8; i4_row_bytes(d)];
            assert!(pack_i4_row(&w, &mut p4));
            let mut want = vec![0u8; d];
            pack_i8_row(&w, &mut want);
            let mut got = vec![0x55u8; d + 1];
            portable::i4_row_as_packed_i8(&p4, d, &mut got);
            assert_eq!(&got[..d], &want[..], "d {d}");
            assert_eq!(got[d], 0x55, "d {d}: wrote past the row");
        }
        // All 256 bytes: both nibbles read back as the sign-extended values.
        for b in 0..=255u8 {
            let mut two = [0i16; 2];
            unpack_i4_row(&[b], &mut two);
            let sx = |n: u8| i16::from(n) - if n >= 8 { 16 } else { 0 };
            assert_eq!(two, [sx(b & 15), sx(b >> 4)], "byte {b:#04x}");
            let mut again = [0u8; 1];
            assert!(pack_i4_row(&[two[0] as i8, two[1] as i8], &mut again));
            assert_eq!(again[0], b);
        }
    }

    #[test]
    fn decode_i16_row_is_little_endian() {
        let mut out = [0i16; 3];
        decode_i16_row(&[0x34, 0x12, 0xFF, 0xFF, 0x00], &mut out);
        assert_eq!(out, [0x1234, -1, 0]);
    }

    /// All-maximum inputs: the `i32` limit of `i8 × i16` products is 516
    /// terms, so 1024 would wrap in a plain `i32` accumulator.
    #[test]
    fn dot_w8_adversarial_all_max() {
        for d in [255usize, 256, 257, 516, 517, 1024] {
            for (xv, wv) in [
                (32767i16, 127i16),
                (-32768, -128),
                (32767, -128),
                (-32768, 127),
            ] {
                let x = vec![xv; d];
                let w = vec![wv; d];
                let exact = d as i128 * i128::from(xv) * i128::from(wv);
                assert_eq!(i128::from(dot_w8(&w, &x)), exact, "d {d} x {xv} w {wv}");
            }
        }
        // The bound of the doc: |w| = 255 with x = -32768 over 256 terms.
        let (x, w) = (vec![-32768i16; 256], vec![-255i16; 256]);
        assert_eq!(dot_w8(&w, &x), 256 * 255 * 32768);
    }

    /// `dot_rows_w16` (AVX2's split-byte kernel where it runs) against the
    /// exact sums: widths around the vector width and its chunk, every row
    /// count up to 9, random and extreme values (`-32768 · -32768`).
    #[test]
    fn dot_rows_w16_vs_exact() {
        let mut rng = Rng(26);
        for d in [
            0usize, 1, 15, 16, 17, 31, 64, 250, 255, 256, 257, 272, 300, 513, 1030,
        ] {
            for rows in 0..10 {
                for mode in 0..5 {
                    let pick = |rng: &mut Rng| match mode {
                        0 => rng.i16(),
                        1 => i16::MIN,
                        _ => [i16::MIN, i16::MAX, -1, 255, 256][rng.below(5) as usize],
                    };
                    // Modes 3 and 4: every low byte 255 (w = -1, 255) against
                    // x = -32768, the largest low-part sums.
                    let w: Vec<i16> = match mode {
                        3 => vec![-1; d],
                        4 => vec![255; d],
                        _ => (0..d).map(|_| pick(&mut rng)).collect(),
                    };
                    let x: Vec<i16> = match mode {
                        3 | 4 => vec![i16::MIN; rows * d + 5],
                        _ => (0..rows * d + 5).map(|_| pick(&mut rng)).collect(),
                    };
                    let mut sums = vec![7i64; rows + 1];
                    dot_rows_w16(&w, &x, &mut sums[..rows]);
                    for r in 0..rows {
                        let exact: i128 = (0..d)
                            .map(|k| i128::from(w[k]) * i128::from(x[r * d + k]))
                            .sum();
                        assert_eq!(
                            i128::from(sums[r]),
                            exact,
                            "d {d} rows {rows} r {r} mode {mode}"
                        );
                    }
                    assert_eq!(sums[rows], 7, "d {d}: wrote past the rows");
                }
            }
        }
    }

    /// `dot_rows_w16_bounded` and `dot2_rows_w16_bounded` (AVX2's
    /// one-`VPMADDWD` kernels where they run) against the exact sums, with
    /// the inputs' true maxima: widths around the vector width, every row
    /// count up to 11, activations from small (one run per row) to full
    /// scale (many runs), one large input among small ones, and weights of
    /// `-32768` against activations of `-32768` (a pair that breaks the
    /// bound: the split kernel takes over).
    #[test]
    fn dot_rows_w16_bounded_vs_exact() {
        if !BOUNDED {
            // No InputMaxima (nor a caller of these) on this target.
            assert!(InputMaxima::of(&[0; 4], 2, 2).is_none());
            return;
        }
        let mut rng = Rng(28);
        for d in [1usize, 15, 16, 17, 32, 250, 256, 257, 300, 1024] {
            for rows in 0..12 {
                for mode in 0..7 {
                    let xr = [16i16, 4096, 20000, i16::MAX, i16::MAX, i16::MAX, 64][mode];
                    let mut row = |_| -> Vec<i16> {
                        match mode {
                            3 => vec![i16::MIN; d],
                            4 => (0..d).map(|k| [i16::MIN, i16::MAX][k % 2]).collect(),
                            _ => (0..d).map(|_| rng.i16()).collect(),
                        }
                    };
                    let w: [Vec<i16>; 2] = [row(0), row(1)];
                    let mut x: Vec<i16> = (0..rows * d + 5)
                        .map(|_| match mode {
                            3 | 4 => [i16::MIN, i16::MAX][rng.below(2) as usize],
                            _ => (rng.i16() as i32 * i32::from(xr) / 32768) as i16,
                        })
                        .collect();
                    if mode == 6 && rows > 0 {
                        x[(rows - 1) * d + d / 2] = i16::MIN;
                    }
                    let maxima = InputMaxima::of(&x, d, rows).unwrap();
                    for k in 0..d {
                        let want = (0..rows).map(|r| x[r * d + k].unsigned_abs()).max();
                        assert_eq!(maxima.inputs()[k], want.unwrap_or(0), "d {d} k {k}");
                    }
                    let exact = |i: usize, r: usize| -> i128 {
                        (0..d)
                            .map(|k| i128::from(w[i][k]) * i128::from(x[r * d + k]))
                            .sum()
                    };
                    let mut sums = vec![7i64; rows + 1];
                    dot_rows_w16_bounded(&w[0], &x, &maxima, &mut sums[..rows]);
                    let mut pairs = vec![[7i64; 2]; rows + 1];
                    let le: [Vec<u8>; 2] =
                        [0, 1].map(|i| w[i].iter().flat_map(|v| v.to_le_bytes()).collect());
                    let mut scratch = vec![0i16; 2 * d];
                    let rows2 = [&le[0][..], &le[1][..]];
                    assert!(dot2_rows_w16le_bounded(
                        rows2,
                        d,
                        &x,
                        &maxima,
                        &mut pairs[..rows],
                        &mut scratch
                    ));
                    for r in 0..rows {
                        let at = std::format!("d {d} rows {rows} r {r} mode {mode}");
                        assert_eq!(i128::from(sums[r]), exact(0, r), "{at}");
                        assert_eq!(i128::from(pairs[r][0]), exact(0, r), "{at}");
                        assert_eq!(i128::from(pairs[r][1]), exact(1, r), "{at}");
                    }
                    assert_eq!(sums[rows], 7, "d {d}: wrote past the rows");
                    assert_eq!(pairs[rows], [7; 2], "d {d}: wrote past the rows");
                }
            }
        }
        assert!(InputMaxima::of(&[0; 4], 0, 2).is_none());
        assert!(InputMaxima::of(&[0; 2050], INPUT_MAXIMA + 1, 1).is_none());
        // Rows or scratch shorter than 2 · d: nothing written.
        let mut pairs = [[7i64; 2]; 2];
        let x = [1i16; 64];
        let maxima = InputMaxima::of(&x, 32, 2).unwrap();
        let mut scratch = [0i16; 64];
        let (long, short) = ([1u8; 64], [1u8; 63]);
        assert!(!dot2_rows_w16le_bounded(
            [&long, &short],
            32,
            &x,
            &maxima,
            &mut pairs,
            &mut scratch
        ));
        assert!(!dot2_rows_w16le_bounded(
            [&long, &long],
            32,
            &x,
            &maxima,
            &mut pairs,
            &mut scratch[..63]
        ));
        assert_eq!(pairs, [[7; 2]; 2]);
    }

    /// `dot4_rows_w16le_i32` (AVX2's four-row kernel where it runs)
    /// against the exact sums: every joint's four sums where the mask says
    /// (`i32` or `i64`), with activations small (every sum fits `i32`),
    /// large enough that the eight lanes of a sum pass `2³¹` while each lane
    /// stays exact (the `i64` form, for some joints only), and at full
    /// scale (not one run: declined); refused for widths that are not a
    /// multiple of 16, short rows, more than 32 joints and the pair
    /// `-32768 · -32768`. Run by `each_kernel_set_vs_exact` with the set
    /// held, it also checks which cases the kernel takes (each form seen
    /// where it runs); alone, only the sums (a set forced meanwhile by that
    /// test may decline any call).
    #[test]
    fn dot4_rows_w16le_i32_vs_exact() {
        dot4_rows_w16le_i32_cases(false);
    }

    fn dot4_rows_w16le_i32_cases(set_held: bool) {
        let mut rng = Rng(41);
        let runs = w16_bounded();
        let strict = set_held;
        let (mut seen_i32, mut seen_i64, mut declined) = (0, 0, 0);
        for d in [16usize, 32, 256, 1024] {
            for rows in [0usize, 1, 2, 3, 5, 25, 32] {
                for mode in 0..4 {
                    let w: Vec<Vec<i16>> = (0..QUAD)
                        .map(|_| match mode {
                            1 => (0..d).map(|_| 3000 + (rng.i16() >> 6)).collect(),
                            3 => vec![i16::MIN; d],
                            _ => (0..d).map(|_| rng.i16()).collect(),
                        })
                        .collect();
                    let x: Vec<i16> = (0..rows * d)
                        .map(|k| match mode {
                            0 => rng.i16() >> 6,
                            // Joints alternate: even ones large and of one
                            // sign (a sum past 2³¹ for d ≥ 256), odd ones
                            // small.
                            1 if (k / d) % 2 == 0 => 4000 + (rng.i16() >> 8),
                            1 => rng.i16() >> 8,
                            2 => rng.i16(),
                            _ => i16::MIN,
                        })
                        .collect();
                    let maxima = InputMaxima::of(&x, d, rows.max(1)).unwrap();
                    let le: Vec<Vec<u8>> = w
                        .iter()
                        .map(|r| r.iter().flat_map(|v| v.to_le_bytes()).collect())
                        .collect();
                    let rows4 = [&le[0][..], &le[1][..], &le[2][..], &le[3][..]];
                    let mut sums = vec![[7i32; QUAD]; rows + 1];
                    let mut wide = vec![[7i64; QUAD]; rows + 1];
                    let got = dot4_rows_w16le_i32(
                        rows4,
                        d,
                        &x,
                        &maxima,
                        &mut sums[..rows],
                        &mut wide[..rows],
                    );
                    let at = std::format!("d {d} rows {rows} mode {mode}");
                    let Some(mask) = got else {
                        declined += 1;
                        assert!(!strict || !runs || mode >= 2, "{at}: declined");
                        continue;
                    };
                    assert!(!strict || (runs && (mode < 3 || rows == 0)), "{at}: ran");
                    for r in 0..rows {
                        for i in 0..QUAD {
                            let exact: i128 = (0..d)
                                .map(|k| i128::from(w[i][k]) * i128::from(x[r * d + k]))
                                .sum();
                            if mask & (1 << r) != 0 {
                                assert_eq!(i128::from(wide[r][i]), exact, "{at} r {r} i {i}");
                                seen_i64 += 1;
                            } else {
                                assert_eq!(i128::from(sums[r][i]), exact, "{at} r {r} i {i}");
                                seen_i32 += 1;
                            }
                        }
                    }
                    assert!(u64::from(mask) >> rows == 0, "{at}: mask past the rows");
                    assert_eq!(
                        (sums[rows], wide[rows]),
                        ([7; QUAD], [7; QUAD]),
                        "{at}: past the rows"
                    );
                }
            }
        }
        if strict && runs {
            assert!(seen_i32 > 0 && seen_i64 > 0 && declined > 0);
        }
        // At the edge of the i32 form: lanes of 2¹⁶ · 4096 + 65535 (seven)
        // and 2¹⁶ · 4095 + 65535, so the lanes' high parts sum to 32767 and
        // the sum, 2 147 942 392, is past i32 (x: 2¹⁴ and 1 per lane).
        let lane = |v: i32| [(v >> 14) as i16, (v & 0x3FFF) as i16];
        let row: Vec<i16> = (0..8)
            .flat_map(|l| {
                lane(if l < 7 {
                    4096 * 65536 + 65535
                } else {
                    4095 * 65536 + 65535
                })
            })
            .collect();
        let x: Vec<i16> = (0..2 * 16)
            .map(|k| if k % 2 == 0 { 16384 } else { 1 })
            .collect();
        let exact: i64 = row
            .iter()
            .zip(&x)
            .map(|(&w, &v)| i64::from(w) * i64::from(v))
            .sum();
        assert_eq!(exact, 2_147_942_392);
        let le: Vec<u8> = row.iter().flat_map(|v| v.to_le_bytes()).collect();
        let maxima = InputMaxima::of(&x, 16, 2).unwrap();
        let (mut sums, mut wide) = ([[0i32; QUAD]; 2], [[0i64; QUAD]; 2]);
        let got = dot4_rows_w16le_i32([&le[..]; QUAD], 16, &x, &maxima, &mut sums, &mut wide);
        assert!(!strict || got.is_some() == runs);
        if let Some(mask) = got {
            assert_eq!(mask, 0b11);
            assert_eq!(wide, [[exact; QUAD]; 2]);
        }
        // Refusals: widths, a short row, 33 joints.
        let maxima = InputMaxima::of(&[1i16; 33 * 32], 32, 33).unwrap();
        let (long, short) = (vec![1u8; 64], vec![1u8; 62]);
        let (mut sums, mut wide) = ([[0i32; QUAD]; 33], [[0i64; QUAD]; 33]);
        let x = [1i16; 33 * 32];
        for d in [0usize, 15, 17, 31] {
            let r = [&long[..], &long[..], &long[..], &long[..]];
            assert!(
                dot4_rows_w16le_i32(r, d, &x, &maxima, &mut sums, &mut wide).is_none(),
                "d {d}"
            );
        }
        let r = [&long[..], &long[..], &short[..], &long[..]];
        assert!(dot4_rows_w16le_i32(r, 32, &x, &maxima, &mut sums, &mut wide).is_none());
        let r = [&long[..]; QUAD];
        assert!(dot4_rows_w16le_i32(r, 32, &x, &maxima, &mut sums, &mut wide).is_none());
        let got = dot4_rows_w16le_i32(r, 32, &x, &maxima, &mut sums[..32], &mut wide[..32]);
        assert!(!strict || got.is_some() == runs);
        if got.is_some() {
            assert_eq!(got, Some(0));
            assert_eq!(sums[..32], [[32 * 257; QUAD]; 32]);
        }
    }

    /// Random requantizers in the fast form of `N` lanes: biases and
    /// multipliers of every magnitude, shifts `hs` of 0 to 30 (`half =
    /// 2^(31 + hs)`), the lower clamp 0 for even cases, `-32768` for odd.
    #[allow(clippy::type_complexity)]
    fn random_requants<const N: usize>(
        rng: &mut Rng,
        case: usize,
    ) -> ([i32; N], [i32; N], [i64; N], [u32; N], i16) {
        let bias = core::array::from_fn(|_| (rng.next() as i32) >> rng.below(32));
        let mult = core::array::from_fn(|_| (rng.next() as i32) >> rng.below(8));
        let hs: [u32; N] = core::array::from_fn(|_| rng.below(31) as u32);
        let half = core::array::from_fn(|i| 1i64 << (31 + hs[i]));
        (
            bias,
            mult,
            half,
            hs,
            if case.is_multiple_of(2) { 0 } else { i16::MIN },
        )
    }

    /// `requant_block` (AVX2 where it runs) against the scalar formula of
    /// [`BlockRequant`], with sums whose biased value leaves `i32` (then
    /// nothing may be written) and every shift the fast form takes.
    #[test]
    fn requant_block_vs_scalar() {
        let mut rng = Rng(27);
        for case in 0..2000 {
            let wide = case % 5 == 0;
            let (bias, mult, half, hs, lo) = random_requants(&mut rng, case);
            let q = BlockRequant {
                bias,
                mult,
                half,
                hs,
                lo,
            };
            let sums: [i64; OUT_BLOCK] = core::array::from_fn(|_| {
                let v = (rng.next() as i32) >> rng.below(32);
                if wide && rng.below(8) == 0 {
                    i64::from(v) << 20
                } else {
                    i64::from(v)
                }
            });
            let fits = (0..OUT_BLOCK).all(|i| {
                let v = sums[i] + i64::from(q.bias[i]);
                v == i64::from(v as i32)
            });
            let mut out = [7i16; OUT_BLOCK + 1];
            let done = requant_block(&sums, &q, &mut out);
            assert!(!done || fits, "case {case}: a sum outside i32 was taken");
            assert_eq!(done, fits && block_requant(), "case {case}");
            for i in 0..OUT_BLOCK {
                if !done {
                    assert_eq!(out[i], 7, "case {case}: wrote after refusing");
                    continue;
                }
                let v = sums[i] + i64::from(q.bias[i]);
                let y = ((v * i64::from(q.mult[i]) + q.half[i]) >> 32) as i32 >> q.hs[i];
                let want = y.max(i32::from(q.lo)).min(32767) as i16;
                assert_eq!(out[i], want, "case {case} output {i}");
            }
            assert_eq!(out[OUT_BLOCK], 7);
            assert!(!requant_block(&sums, &q, &mut out[..OUT_BLOCK - 1]));
        }
    }

    /// `requant_quads` (AVX2 where it runs) against the scalar formula of
    /// [`QuadRequant`]: every joint count up to 9 (odd ones end with a
    /// single joint), biased sums that wrap `i32` (the kernel must stop
    /// there), and an `out` too short for the last joint.
    #[test]
    fn requant_quads_vs_scalar() {
        let mut rng = Rng(31);
        for case in 0..3000 {
            let (bias, mult, half, hs, lo) = random_requants(&mut rng, case);
            let q = QuadRequant {
                bias,
                mult,
                half,
                hs,
                lo,
            };
            let n = rng.below(10) as usize;
            let wide = case % 4 == 0;
            let sums: Vec<[i32; QUAD]> = (0..n)
                .map(|_| {
                    core::array::from_fn(|_| {
                        (rng.next() as i32) >> if wide { 0 } else { 2 + rng.below(30) }
                    })
                })
                .collect();
            let (start, stride) = (1usize, 6usize);
            let short = case % 7 == 0;
            let len = (start + n * stride).saturating_sub(if short { 3 } else { 0 });
            let mut out = vec![7i16; len];
            let done = requant_quads(&sums, &q, &mut out, start, stride);
            // Joints up to the first that wraps or does not fit.
            let ok = |r: usize| {
                start + r * stride + QUAD <= len
                    && (0..QUAD).all(|i| {
                        let v = i64::from(sums[r][i]) + i64::from(q.bias[i]);
                        v == i64::from(v as i32)
                    })
            };
            let want_done = (0..n).take_while(|&r| ok(r)).count();
            if block_requant() {
                // Pairs stop at their first joint, so at most one less.
                assert!(
                    done == want_done || done + 1 == want_done && done.is_multiple_of(2),
                    "case {case}: {done} of {want_done}"
                );
            } else {
                assert_eq!(done, 0);
            }
            for (r, sr) in sums.iter().enumerate() {
                for (i, &s) in sr.iter().enumerate() {
                    let at = start + r * stride + i;
                    if at >= len {
                        continue;
                    }
                    if r >= done {
                        assert_eq!(out[at], 7, "case {case}: wrote joint {r}");
                        continue;
                    }
                    let v = i64::from(s) + i64::from(q.bias[i]);
                    let y = ((v * i64::from(q.mult[i]) + q.half[i]) >> 32) as i32 >> q.hs[i];
                    assert_eq!(
                        out[at],
                        y.max(i32::from(q.lo)).min(32767) as i16,
                        "case {case} r {r} i {i}"
                    );
                }
            }
        }
    }

    /// `dot_rows_w16le_short` (AVX2 where it runs) against the exact sums:
    /// widths it takes (16 to 64) and refuses, extreme activations, a
    /// weight of `-32768` (refused), a short byte row (refused).
    #[test]
    fn dot_rows_w16le_short_vs_exact() {
        let mut rng = Rng(30);
        for d in [8usize, 15, 16, 32, 48, 64, 80] {
            for case in 0..40 {
                let mut w: Vec<i16> = (0..d).map(|_| rng.i16()).collect();
                if case % 2 == 0 {
                    w.iter_mut().for_each(|v| *v = (*v).max(-32767));
                }
                let rows = rng.below(33) as usize;
                let x: Vec<i16> = (0..rows * d)
                    .map(|_| {
                        if case % 3 == 0 {
                            [i16::MIN, i16::MAX][rng.below(2) as usize]
                        } else {
                            rng.i16()
                        }
                    })
                    .collect();
                let le: Vec<u8> = w.iter().flat_map(|v| v.to_le_bytes()).collect();
                let mut sums = vec![7i64; rows + 1];
                let done = dot_rows_w16le_short(&le, d, &x, &mut sums[..rows]);
                let takes = d % 16 == 0 && d <= 64 && !w.contains(&i16::MIN);
                assert_eq!(done, takes && block_requant(), "d {d} case {case}");
                for r in 0..rows {
                    let exact: i64 = (0..d)
                        .map(|k| i64::from(w[k]) * i64::from(x[r * d + k]))
                        .sum();
                    assert_eq!(
                        sums[r],
                        if done { exact } else { 7 },
                        "d {d} case {case} r {r}"
                    );
                }
                assert_eq!(sums[rows], 7);
                assert!(!dot_rows_w16le_short(
                    &le[..le.len() - 1],
                    d,
                    &x,
                    &mut sums[..rows]
                ));
            }
        }
    }

    /// `tail_rows_requant` (AVX2 where it runs) against the scalar
    /// formula of [`BlockRequant`] on the exact sums: tails of 1 to 4
    /// inputs, sums well inside `i32` and sums that leave it (the row must
    /// then be refused, nothing written), inputs of `-32768` (refused),
    /// rows of other lengths left alone.
    #[test]
    fn tail_rows_requant_vs_scalar() {
        let mut rng = Rng(29);
        let mut taken = 0;
        let mut hazards = 0;
        for case in 0..600 {
            let nk = 1 + rng.below(4) as usize;
            let (k0, d_in, rows, d_out, ob) = (
                3usize,
                3 + nk + rng.below(3) as usize,
                1 + rng.below(30) as usize,
                40usize,
                8usize,
            );
            let q = BlockRequant {
                bias: core::array::from_fn(|_| (rng.next() as i32) >> (4 + rng.below(28))),
                mult: core::array::from_fn(|_| (rng.next() as i32) >> rng.below(8)),
                half: [0; OUT_BLOCK],
                hs: core::array::from_fn(|_| rng.below(31) as u32),
                lo: if case % 2 == 0 { 0 } else { i16::MIN },
            };
            let q = BlockRequant {
                half: core::array::from_fn(|i| 1i64 << (31 + q.hs[i])),
                ..q
            };
            let big = case % 3 == 0;
            let mut pairs: TailPairs = [[0; 2 * OUT_BLOCK]; TAIL_PAIRS];
            let w: Vec<[i16; OUT_BLOCK]> = (0..nk)
                .map(|_| core::array::from_fn(|_| if big { rng.i16() } else { rng.i16() >> 6 }))
                .collect();
            // Some blocks with a weight pair of two -32768 (the one product
            // pair a `VPMADDWD` lane cannot hold, against an input pair of
            // two -32768), the others without (then rows with -32768 inputs
            // may be taken: their products are exact).
            let min_pair = case % 5 == 0 && nk >= 2;
            let mut w = w;
            if min_pair {
                let o = rng.below(OUT_BLOCK as u64) as usize;
                (w[0][o], w[1][o]) = (i16::MIN, i16::MIN);
            }
            for (k, row) in w.iter().enumerate() {
                for (o, &v) in row.iter().enumerate() {
                    pairs[k / 2][2 * o + k % 2] = v;
                }
            }
            let mut x: Vec<i16> = (0..rows * d_in)
                .map(|_| match rng.below(40) {
                    0 => i16::MIN,
                    _ if big => rng.i16(),
                    _ => rng.i16() >> 4,
                })
                .collect();
            if min_pair {
                let r = rng.below(rows as u64) as usize;
                (x[r * d_in + k0], x[r * d_in + k0 + 1]) = (i16::MIN, i16::MIN);
            }
            let base: Vec<i32> = (0..rows * d_out)
                .map(|_| (rng.next() as i32) >> (if big { 1 } else { 6 }))
                .collect();
            let t = TailRows {
                pairs: &pairs,
                x: &x,
                d_in,
                k0,
                nk,
                rows,
                base: &base,
                d_out,
                ob,
            };
            let stride = OUT_BLOCK + 3;
            let mut out = vec![7i16; rows * stride];
            let done = tail_rows_requant(&t, &q, &mut out, stride, 2);
            for r in 0..rows {
                let xr = &x[r * d_in + k0..r * d_in + k0 + nk];
                let sums: Vec<i64> = (0..OUT_BLOCK)
                    .map(|o| {
                        i64::from(base[r * d_out + ob + o])
                            + (0..nk)
                                .map(|k| i64::from(w[k][o]) * i64::from(xr[k]))
                                .sum::<i64>()
                            + i64::from(q.bias[o])
                    })
                    .collect();
                let fits = sums.iter().all(|&v| v == i64::from(v as i32));
                let got = done & (1 << r) != 0;
                assert!(!got || fits, "case {case} row {r}: taken");
                if min_pair && xr[..2] == [i16::MIN, i16::MIN] {
                    hazards += 1;
                }
                if got {
                    taken += 1;
                }
                for o in 0..OUT_BLOCK {
                    let y = &out[r * stride + 2 + o];
                    if !got {
                        assert_eq!(*y, 7, "case {case} row {r}: wrote after refusing");
                        continue;
                    }
                    let v = sums[o];
                    let want = (((v * i64::from(q.mult[o]) + q.half[o]) >> 32) as i32 >> q.hs[o])
                        .max(i32::from(q.lo))
                        .min(32767) as i16;
                    assert_eq!(*y, want, "case {case} row {r} output {o}");
                }
                assert_eq!(out[r * stride], 7);
                assert_eq!(out[r * stride + 1], 7);
            }
        }
        // Where the kernel runs, most rows are taken.
        assert_eq!(taken > 0, block_requant(), "rows taken: {taken}");
        assert!(hazards > 0);
    }

    #[test]
    fn dot_w16_adversarial_all_max() {
        for d in [1usize, 256, 1024] {
            let x = vec![i16::MIN; d];
            let w = vec![i16::MIN; d];
            assert_eq!(i128::from(dot_w16(&w, &x)), d as i128 * (1 << 30));
        }
    }

    #[test]
    fn dots_random_vs_i128() {
        let mut rng = Rng(22);
        for case in 0..500 {
            let d = match rng.below(3) {
                0 => rng.below(9) as usize,
                1 => 250 + rng.below(600) as usize,
                _ => rng.below(300) as usize,
            };
            let x: Vec<i16> = (0..d).map(|_| rng.i16()).collect();
            let w8: Vec<i16> = (0..d).map(|_| i16::from(rng.i8())).collect();
            let w16: Vec<i16> = (0..d).map(|_| rng.i16()).collect();
            let exact = |w: &[i16]| -> i128 {
                w.iter()
                    .zip(&x)
                    .map(|(&a, &b)| i128::from(a) * i128::from(b))
                    .sum()
            };
            assert_eq!(i128::from(dot_w8(&w8, &x)), exact(&w8), "case {case}");
            assert_eq!(i128::from(dot_w16(&w16, &x)), exact(&w16), "case {case}");
            // Common prefix on a length mismatch.
            let cut = d / 2;
            assert_eq!(i128::from(dot_w8(&w8[..cut], &x)), exact(&w8[..cut]));
        }
    }

    #[test]
    fn block_dots_random_vs_i128() {
        let mut rng = Rng(23);
        for case in 0..200 {
            let d = match rng.below(3) {
                0 => rng.below(9) as usize,
                1 => 250 + rng.below(300) as usize,
                _ => rng.below(40) as usize,
            };
            let x: Vec<i16> = (0..d).map(|_| rng.i16()).collect();
            let t8: Vec<[i16; OUT_BLOCK]> = (0..d)
                .map(|_| core::array::from_fn(|_| i16::from(rng.i8())))
                .collect();
            let t16: Vec<[i16; OUT_BLOCK]> = (0..d)
                .map(|_| core::array::from_fn(|_| rng.i16()))
                .collect();
            let exact = |t: &[[i16; OUT_BLOCK]], o: usize| -> i128 {
                t.iter()
                    .zip(&x)
                    .map(|(w, &v)| i128::from(w[o]) * i128::from(v))
                    .sum()
            };
            let (a8, a16) = (block_dot_w8(&t8, &x), block_dot_w16(&t16, &x));
            for o in 0..OUT_BLOCK {
                assert_eq!(i128::from(a8[o]), exact(&t8, o), "case {case} o {o}");
                assert_eq!(i128::from(a16[o]), exact(&t16, o), "case {case} o {o}");
            }
        }
    }

    /// [`SplitBlock`] (the AVX2 form of the `i16` blocks on native builds,
    /// the portable one elsewhere) against the exact sums: every width up
    /// to [`SMALL_INPUTS`] (odd ones leave half a pair), random and extreme
    /// weights and activations (`-32768 · -32768` pairs), and a row longer
    /// than the block (only its first `inputs` values count).
    #[test]
    fn split_block_vs_i128() {
        let mut rng = Rng(24);
        for case in 0..300 {
            let d = rng.below(SMALL_INPUTS as u64 + 1) as usize;
            let extreme = case % 4 == 0;
            let pick = |rng: &mut Rng| {
                if extreme {
                    [i16::MIN, i16::MAX, -1, 0][rng.below(4) as usize]
                } else {
                    rng.i16()
                }
            };
            let x: Vec<i16> = (0..d + 3).map(|_| pick(&mut rng)).collect();
            let t: Vec<[i16; OUT_BLOCK]> = (0..d)
                .map(|_| core::array::from_fn(|_| pick(&mut rng)))
                .collect();
            let mut b = SplitBlock::default();
            b.load(&t);
            let got = b.dot(&x);
            for (o, &g) in got.iter().enumerate() {
                let want: i128 = t
                    .iter()
                    .zip(&x)
                    .map(|(w, &v)| i128::from(w[o]) * i128::from(v))
                    .sum();
                assert_eq!(i128::from(g), want, "case {case} d {d} o {o}");
            }
            assert_eq!(got, block_dot_w16(&t, &x[..d]), "case {case}");
            // With given partial sums (extremes included).
            let base: [i32; OUT_BLOCK] = core::array::from_fn(|o| match (case + o) % 5 {
                0 => i32::MIN,
                1 => i32::MAX,
                _ => rng.next() as i32,
            });
            let from = b.dot_from(&x, &base);
            for o in 0..OUT_BLOCK {
                assert_eq!(
                    from[o],
                    got[o] + i64::from(base[o]),
                    "case {case} o {o} from"
                );
            }
        }
    }

    /// The gate kernels (AVX2 on native builds) against the scalar
    /// formulas: every `i16` activation input, random operands with the
    /// saturating cases, the state update's extremes, and lengths that
    /// leave a tail for the portable loop.
    /// [`gru_update_rows`] against [`gru_update`] row by row: chunks of
    /// any width and offset in a wider state, negative `u` in some rows
    /// (the vector form's leftovers), rows past the tiles.
    #[test]
    fn update_rows_vs_rows() {
        let mut rng = Rng(47);
        for case in 0..300 {
            let rows = rng.below(30) as usize;
            let n = 1 + rng.below(40) as usize;
            let d = n + rng.below(40) as usize;
            let o0 = rng.below((d - n + 1) as u64) as usize;
            let h0: Vec<i16> = (0..rows * d).map(|_| rng.i16()).collect();
            let u: Vec<i16> = (0..rows * n)
                .map(|_| {
                    if case % 5 == 0 {
                        rng.i16()
                    } else {
                        (rng.next() & 0x7FFF) as i16
                    }
                })
                .collect();
            let c: Vec<i16> = (0..rows * n).map(|_| rng.i16()).collect();
            let mut want = h0.clone();
            for r in 0..rows {
                let (a, b) = (r * d + o0, r * n);
                gru_update(&mut want[a..a + n], &u[b..b + n], &c[b..b + n]);
            }
            let mut got = h0.clone();
            gru_update_rows(&mut got, d, o0, n, &u, &c, rows + 2);
            assert_eq!(got, want, "case {case}");
        }
    }

    #[test]
    fn gates_vs_scalar() {
        let all: Vec<i16> = (i16::MIN..=i16::MAX).collect();
        let mut a = all.clone();
        gate_sigmoid(&mut a, &vec![0; all.len()]);
        for (&x, &y) in all.iter().zip(&a) {
            assert_eq!(y, sigmoid_q11(x), "sigmoid({x})");
        }
        let mut c = all.clone();
        gate_tanh(&mut c, &all, &vec![0; all.len()]);
        for (&x, &y) in all.iter().zip(&c) {
            assert_eq!(y, tanh_q11(x), "tanh({x})");
        }
        let mut rng = Rng(25);
        for case in 0..400 {
            let n = rng.below(70) as usize;
            let pick = |rng: &mut Rng| match rng.below(4) {
                0 => [i16::MIN, i16::MAX, 0, -1, 1][rng.below(5) as usize],
                _ => rng.i16(),
            };
            let gate = |rng: &mut Rng| match rng.below(4) {
                0 => [0, i16::MAX, 1, 16384][rng.below(4) as usize],
                _ => (rng.next() & 0x7FFF) as i16,
            };
            let a0: Vec<i16> = (0..n).map(|_| pick(&mut rng)).collect();
            let b: Vec<i16> = (0..n).map(|_| pick(&mut rng)).collect();
            let g: Vec<i16> = (0..n).map(|_| gate(&mut rng)).collect();
            let mut a = a0.clone();
            gate_sigmoid(&mut a, &b);
            for i in 0..n {
                assert_eq!(a[i], sigmoid_q11(a0[i].saturating_add(b[i])), "case {case}");
            }
            let mut c = a0.clone();
            gate_tanh(&mut c, &b, &g);
            for i in 0..n {
                let rhc = round_shift_i64(i64::from(g[i]) * i64::from(a0[i]), 15);
                let want = tanh_q11(saturate_i16_i64(i64::from(b[i]) + rhc));
                assert_eq!(c[i], want, "case {case} tanh");
            }
            let mut h = a0.clone();
            // Negative u (never produced by σ) must still be exact.
            let u: Vec<i16> = if case % 10 == 0 { b.clone() } else { g.clone() };
            gru_update(&mut h, &u, &b);
            for i in 0..n {
                let uu = i64::from(u[i]);
                let v = 8 * uu * i64::from(a0[i]) + (32768 - uu) * i64::from(b[i]);
                let want = saturate_i16_i64(round_shift_i64(v, 18));
                assert_eq!(
                    h[i], want,
                    "case {case} update u {} h {} c {}",
                    u[i], a0[i], b[i]
                );
            }
        }
    }

    /// Every kernel set this CPU runs, forced in turn ([`force`]): the
    /// kernel tests above (which otherwise test only the set chosen by
    /// default) and the layer paths of `crate::layers` against its `i128`
    /// model, so that the portable kernels stay tested on an AVX2 machine
    /// and the AVX2 ones on an AVX-512 machine. The only test of this
    /// binary that forces a set: the others, running meanwhile, run
    /// whichever set is in force (the same integers).
    #[test]
    fn each_kernel_set_vs_exact() {
        let mut sets: Vec<KernelSet> = KernelSet::X86_64.to_vec();
        if !sets.contains(&active()) {
            sets.push(active());
        }
        sets.retain(|&s| supported(s));
        assert!(sets.contains(&KernelSet::Portable) || cfg!(target_arch = "arm"));
        for &set in &sets {
            assert!(force(Some(set)), "{set}");
            assert_eq!(active(), set);
            pack_unpack_round_trip_random();
            dot_rows_w8_i32_vs_exact();
            dot_rows_w16_vs_exact();
            dot_rows_w16_bounded_vs_exact();
            dot4_rows_w16le_i32_cases(true);
            requant_block_vs_scalar();
            paired_rows_match_single_rows();
            dots_random_vs_i128();
            split_block_vs_i128();
            gates_vs_scalar();
            adjacency_random_vs_model();
            adjacency_i32_bound();
            adjacency_bounded_by_h();
            crate::layers::tests::layers_random_vs_model();
            crate::layers::tests::int4_layers_vs_model();
            int4_pack_unpack_round_trip();
            crate::layers::tests::quad_path_vs_model();
            crate::layers::tests::w16_quads_past_i32_vs_model();
            crate::layers::tests::tail_after_sums_is_linear();
            assert_eq!(active(), set, "another test forced a set");
            std::println!("kernel set {set}: ok");
        }
        assert!(force(None));
        // A set this CPU does not run is refused, and leaves the set as is.
        let before = active();
        for set in KernelSet::X86_64 {
            if !supported(set) {
                assert!(!force(Some(set)), "{set}");
                assert_eq!(active(), before);
            }
        }
    }

    #[test]
    fn adjacency_hand_vectors() {
        // J = 2, d = 3, a in Q3.12: [[1, 0.5], [0, -1]].
        let a = [4096, 2048, 0, -4096];
        let h = [10, -20, 3, 100, 200, -7];
        let mut out = [0i16; 6];
        matmul_adjacency(&a, 2, &h, 12, &mut out);
        // row 0: 10+50 = 60, -20+100 = 80, 3-3.5 = -0.5 → 0; row 1: -h[1].
        assert_eq!(out, [60, 80, 0, -100, -200, 7]);
        // Saturation.
        let a = [4096 * 7, 4096 * 7, 0, 0];
        let h = [30000, -30000, 1, 30000, -30000, 1];
        let mut out = [0i16; 6];
        matmul_adjacency(&a, 2, &h, 12, &mut out);
        assert_eq!(out, [32767, -32768, 14, 0, 0, 0]);
    }

    #[test]
    fn adjacency_random_vs_model() {
        let mut rng = Rng(13);
        for case in 0..400 {
            let j = 1 + rng.below(if case % 8 == 0 { 32 } else { 26 }) as usize;
            // Multiples of 32 take the AVX2 all-rows kernel.
            let d = if case % 3 == 0 {
                32 * (1 + rng.below(3) as usize)
            } else {
                1 + rng.below(70) as usize
            };
            let frac = rng.below(16) as u32;
            // Small entries (the i32 path) in some cases, full range in others.
            let small = rng.below(2) == 0;
            let a: Vec<i16> = (0..j * j)
                .map(|_| match (rng.below(3), small) {
                    (0, _) => 0,
                    (_, true) => rng.i16() >> 11,
                    (_, false) => rng.i16(),
                })
                .collect();
            let h: Vec<i16> = (0..j * d).map(|_| rng.i16()).collect();
            let mut out = vec![0i16; j * d];
            matmul_adjacency(&a, j, &h, frac, &mut out);
            for r in 0..j {
                for c in 0..d {
                    let sum: i128 = (0..j)
                        .map(|k| i128::from(a[r * j + k]) * i128::from(h[k * d + c]))
                        .sum();
                    let want = round_ref(sum, frac as i32).clamp(-32768, 32767) as i16;
                    assert_eq!(out[r * d + c], want, "case {case} r {r} c {c}");
                }
            }
        }
    }

    /// The `i32` path at its bound: a row with `Σ|a| = 2¹⁶ − 1` and all
    /// `h = -32768` sums to `-(2¹⁶ − 1) · 2¹⁵`, inside `i32`; one unit more
    /// takes the `i64` path. Both are exact.
    #[test]
    fn adjacency_i32_bound() {
        // J = 3; only row 0 of a is non-zero. d = 8, 16, 40 and 56 take the
        // AVX2 rows where they run (8, 16, 32 + 8 and 32 + 16 + 8 channels
        // per pass; the 16-channel passes pair joints 0 and 1, then joint 2
        // with a zero coefficient).
        for d in [2usize, 8, 16, 32, 40, 56, 64] {
            for extra in [0i16, 1] {
                let a = [32767, 32767, 1 + extra, 0, 0, 0, 0, 0, 0];
                let h = vec![i16::MIN; 3 * d];
                let mut out = vec![0i16; 3 * d];
                matmul_adjacency(&a, 3, &h, 16, &mut out);
                let sum = -(65535 + i128::from(extra)) * 32768;
                let want = round_ref(sum, 16) as i16;
                assert!(out[..d].iter().all(|&v| v == want), "d {d} extra {extra}");
                assert!(out[d..].iter().all(|&v| v == 0), "d {d} extra {extra}");
            }
        }
    }

    /// The `i32` rows past `Σ|a| = 2¹⁶` where `h` is small enough (AVX2:
    /// `Σ|a| · max|h| < 2³¹`): at the bound (131 076 · 16 383 < 2³¹) and
    /// one step past it (· 16 384 > 2³¹ − 1, a sum an `i32` cannot hold),
    /// both exact, with `d` taking the vector rows and the portable tail.
    #[test]
    fn adjacency_bounded_by_h() {
        for d in [3usize, 8, 16, 32, 40, 56, 96] {
            for hv in [16383i16, 16384, -16384, -16385] {
                let a = [
                    32767, 32767, 32767, 32767, 8, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0,
                    0, 0, 0, 0,
                ];
                let h = vec![hv; 5 * d];
                let mut out = vec![0i16; 5 * d];
                matmul_adjacency(&a, 5, &h, 16, &mut out);
                let sum = 131_076 * i128::from(hv);
                let want = round_ref(sum, 16).clamp(-32768, 32767) as i16;
                assert!(out[..d].iter().all(|&v| v == want), "d {d} h {hv}");
                assert!(out[d..].iter().all(|&v| v == 0), "d {d} h {hv}");
            }
        }
    }

    #[test]
    fn adjacency_mismatched_lengths() {
        let h = [1, 2, 3, 4]; // J = 2, d = 2
        let mut out = [99i16; 4];
        matmul_adjacency(&[1, 1, 1], 2, &h, 0, &mut out); // one whole row of a
        assert_eq!(out, [4, 6, 99, 99]);
        let mut out = [99i16; 3];
        matmul_adjacency(&[1, 0, 0, 1], 2, &h, 0, &mut out); // one whole row of out
        assert_eq!(out, [1, 2, 99]);
        matmul_adjacency(&[1, 0, 0, 1], 0, &h, 0, &mut out);
        matmul_adjacency(&[1, 0, 0, 1], 2, &[1], 0, &mut out); // d = 0
        matmul_adjacency(&[], 2, &h, 0, &mut []);
        assert_eq!(out, [1, 2, 99]);
    }
}
