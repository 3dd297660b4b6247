//! Which x86-64 kernel set runs ([`crate::kernels::KernelSet`]), and the proofs
//! ([`Avx2`], [`Vnni`]) that the kernels of `kernels::x86::avx2` and
//! `kernels::x86::vnni` take before they run `#[target_feature]` code: with
//! `kernels::x86::avx2`, `kernels::x86::vnni`, `kernels::cortex_m::asm`,
//! `kernels::cortex_m::gates` and `kernels::mve::asm`, one of the modules of the
//! runtime with `unsafe` code.
//!
//! # How the set is chosen
//!
//! - A build whose target features already enable a set (`-C
//!   target-cpu=native` on an AVX2 or AVX-512 VNNI machine, or `-C
//!   target-feature=+avx2`) runs that set: it is a constant of the build
//!   ([`BUILT`]) and the CPU is not asked (the build says what it may run).
//! - Any other x86-64 build (the default target, SSE2 only) asks the CPU
//!   once, on the first kernel call, and keeps the answer in an atomic
//!   ([`IN_FORCE`]); every later call is one relaxed load.
//! - [`force`] (for tests) replaces the set in force by any set the CPU
//!   runs, and only by such a set.
//!
//! Every set computes the same integers (each kernel is tested against
//! the exact sums, and a model run through each set gives the same bits:
//! `tests/tests/kernel_sets.rs`), so when a set is chosen, or that another
//! thread forces another one meanwhile, changes the speed, never the
//! outputs.
//!
//! # Why CPUID here, not `std::is_x86_feature_detected!`
//!
//! The runtime is `no_std` and its one code path serves the firmware, the
//! std exporter, `bench/host`, the tests and the fuzz targets alike. The
//! std macro does exactly what [`detect`] does (CPUID leaves 1 and 7 for
//! the instructions, `XGETBV` for the register state the OS saves), but
//! only behind a `std` cargo feature of this crate, and every user that
//! did not enable it (the benchmark, a user's own `no_std` x86-64 build)
//! would silently run the portable kernels: whether the default build is
//! fast would depend on a feature flag. These few lines need no feature,
//! no allocation and no OS call, and they check the same bits.
//!
//! # The audit
//!
//! One `unsafe` block, `_xgetbv(0)` in [`detect`], reached only when
//! CPUID leaf 1 reports `OSXSAVE` (the OS has enabled `XGETBV`). The
//! soundness of the kernels rests on one invariant of this module:
//! [`IN_FORCE`] only ever holds a set that this CPU runs (the build's own
//! set, the detected one, or one that [`force`] checked against them), so
//! an [`Avx2`] (or [`Vnni`]) value, which only this module can make, exists
//! only on a CPU that runs the features of `#[target_feature(enable =
//! "avx2")]` (or `"avx512f,avx512bw,avx512vnni"`) functions, implied
//! features included.

#![allow(unsafe_code)]

use core::arch::x86_64::{__cpuid, __cpuid_count, _xgetbv};
use core::sync::atomic::{AtomicU8, Ordering};

use crate::kernels::KernelSet;

/// The set the build's target features enable, without asking the CPU:
/// [`KernelSet::Portable`] for the default `x86-64` target.
const BUILT: KernelSet = if cfg!(all(
    target_feature = "avx512f",
    target_feature = "avx512bw",
    target_feature = "avx512vnni"
)) {
    KernelSet::Avx512Vnni
} else if cfg!(target_feature = "avx2") {
    KernelSet::Avx2
} else {
    KernelSet::Portable
};

/// The x86-64 sets in order: each runs on every CPU that runs the next.
const ORDER: [KernelSet; 3] = [KernelSet::Portable, KernelSet::Avx2, KernelSet::Avx512Vnni];

/// A set's place in [`ORDER`] plus one (0: not an x86-64 set, and in
/// [`IN_FORCE`] "not chosen yet").
const fn rank(set: KernelSet) -> u8 {
    match set {
        KernelSet::Portable => 1,
        KernelSet::Avx2 => 2,
        KernelSet::Avx512Vnni => 3,
        _ => 0,
    }
}

/// The [`rank`] of the set in force; 0 until the first kernel call.
static IN_FORCE: AtomicU8 = AtomicU8::new(0);

/// The [`rank`] of the best set this CPU runs, once [`best`] has asked
/// (0 before).
static BEST: AtomicU8 = AtomicU8::new(0);

/// The set in force now (chosen on the first call).
#[inline]
pub(crate) fn in_force() -> KernelSet {
    match IN_FORCE.load(Ordering::Relaxed) {
        0 => choose(),
        r => ORDER[usize::from(r - 1) % ORDER.len()],
    }
}

/// The first call: the best set, unless another thread chose or forced
/// one meanwhile (then that one).
#[cold]
fn choose() -> KernelSet {
    let set = best();
    match IN_FORCE.compare_exchange(0, rank(set), Ordering::Relaxed, Ordering::Relaxed) {
        Ok(_) => set,
        Err(r) => ORDER[usize::from(r.max(1) - 1) % ORDER.len()],
    }
}

/// The best set this build runs on this CPU: the build's own set where
/// its target features enable one, else what [`detect`] finds (asked once,
/// then cached).
pub(crate) fn best() -> KernelSet {
    if rank(BUILT) > rank(KernelSet::Portable) {
        return BUILT;
    }
    match BEST.load(Ordering::Relaxed) {
        0 => {
            let set = detect();
            BEST.store(rank(set), Ordering::Relaxed);
            set
        }
        r => ORDER[usize::from(r - 1) % ORDER.len()],
    }
}

/// Whether this CPU runs `set` (an x86-64 set no better than [`best`]).
pub(crate) fn runs(set: KernelSet) -> bool {
    rank(set) > 0 && rank(set) <= rank(best())
}

/// Puts `set` in force if this CPU runs it ([`runs`]); `None` puts the
/// [`best`] set back. Returns whether it did.
pub(crate) fn force(set: Option<KernelSet>) -> bool {
    let set = set.unwrap_or_else(best);
    if !runs(set) {
        return false;
    }
    IN_FORCE.store(rank(set), Ordering::Relaxed);
    true
}

/// Bit `b` of `v`.
const fn bit(v: u32, b: u32) -> bool {
    (v >> b) & 1 == 1
}

/// The best set this CPU and OS run, from CPUID and `XGETBV`:
///
/// - [`KernelSet::Avx2`]: SSE3, SSSE3, SSE4.1, SSE4.2, AVX (leaf 1 `ECX`
///   bits 0, 9, 19, 20, 28) and AVX2 (leaf 7 `EBX` bit 5), the features
///   `#[target_feature(enable = "avx2")]` implies, and the OS saving the
///   XMM and YMM state (`XCR0` bits 1 and 2, read only when leaf 1 `ECX`
///   bit 27, `OSXSAVE`, says `XGETBV` is enabled).
/// - [`KernelSet::Avx512Vnni`]: all of that, FMA and F16C (leaf 1 `ECX`
///   bits 12 and 29, implied by `avx512f`), AVX-512 F and BW (leaf 7 `EBX`
///   bits 16 and 30) and VNNI (leaf 7 `ECX` bit 11), and the OS saving the
///   opmask and ZMM state (`XCR0` bits 5, 6 and 7).
/// - else [`KernelSet::Portable`].
fn detect() -> KernelSet {
    if __cpuid(0).eax < 7 {
        return KernelSet::Portable;
    }
    let l1 = __cpuid(1).ecx;
    let sse = [0, 9, 19, 20].iter().all(|&b| bit(l1, b));
    if !(sse && bit(l1, 27) && bit(l1, 28)) {
        return KernelSet::Portable;
    }
    // SAFETY: CPUID.1:ECX.OSXSAVE (bit 27) is set, so the OS has enabled
    // XGETBV (CR4.OSXSAVE) and XCR0 (register 0) can be read.
    let xcr0 = unsafe { _xgetbv(0) };
    let l7 = __cpuid_count(7, 0);
    if xcr0 & 0b110 != 0b110 || !bit(l7.ebx, 5) {
        return KernelSet::Portable;
    }
    let zmm = xcr0 & 0b1110_0000 == 0b1110_0000;
    let avx512 = bit(l1, 12) && bit(l1, 29) && bit(l7.ebx, 16) && bit(l7.ebx, 30);
    if zmm && avx512 && bit(l7.ecx, 11) {
        KernelSet::Avx512Vnni
    } else {
        KernelSet::Avx2
    }
}

/// Proof that the AVX2 kernels may run: the set in force is
/// [`KernelSet::Avx2`] or [`KernelSet::Avx512Vnni`], which this CPU runs
/// (the module's invariant). Only this module makes one ([`avx2`]).
#[derive(Clone, Copy, Debug)]
pub(crate) struct Avx2(());

/// Proof that the AVX-512 VNNI kernels may run: the set in force is
/// [`KernelSet::Avx512Vnni`], which this CPU runs. Only this module makes
/// one ([`vnni`]).
#[derive(Clone, Copy, Debug)]
pub(crate) struct Vnni(());

/// An [`Avx2`] if the set in force takes the AVX2 kernels.
#[inline]
pub(crate) fn avx2() -> Option<Avx2> {
    (rank(in_force()) >= rank(KernelSet::Avx2)).then_some(Avx2(()))
}

/// A [`Vnni`] if the set in force takes the AVX-512 VNNI kernels.
#[inline]
pub(crate) fn vnni() -> Option<Vnni> {
    (in_force() == KernelSet::Avx512Vnni).then_some(Vnni(()))
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;

    /// [`detect`] against std's detection (the same CPUID and `XGETBV`
    /// bits, read by `std::is_x86_feature_detected!`).
    #[test]
    fn detect_agrees_with_std() {
        use std::is_x86_feature_detected as has;
        let avx2 = has!("sse3")
            && has!("ssse3")
            && has!("sse4.1")
            && has!("sse4.2")
            && has!("avx")
            && has!("avx2");
        let vnni = avx2
            && has!("fma")
            && has!("f16c")
            && has!("avx512f")
            && has!("avx512bw")
            && has!("avx512vnni");
        let want = if vnni {
            KernelSet::Avx512Vnni
        } else if avx2 {
            KernelSet::Avx2
        } else {
            KernelSet::Portable
        };
        assert_eq!(detect(), want);
        std::println!("detected: {want}, this build's own: {BUILT}");
        // A build that enables a set runs on a CPU that has it.
        assert!(rank(BUILT) <= rank(detect()));
        assert!(runs(KernelSet::Portable) && runs(best()));
        assert!(!runs(KernelSet::CortexMDsp));
    }
}
