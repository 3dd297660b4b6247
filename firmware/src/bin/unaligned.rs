//! `SCB.CCR.UNALIGN_TRP` and the runtime (run.sh step `unaligned`).
//!
//! 1. With the trap clear (the reset value, which [`board::init`] makes
//!    sure of): `cmu25-small`'s blob copied to an odd address in RAM loads
//!    and its first golden case gives the host's digest, so nothing
//!    assumes an aligned blob.
//! 2. With the trap set, the blob in flash (4-byte aligned, as
//!    `include_aligned!` places it) is loaded and the same case run. The
//!    runtime's compiled code reads 16- and 32-bit fields at the offsets
//!    the blob's layout gives them, so this faults; the HardFault handler
//!    exits 3, which is what run.sh expects. An exit 0 here would mean
//!    the trap no longer matters, and run.sh reports it as a change to
//!    document.
//!
//! Exit: 1 a digest mismatch in part 1, 2 a blob rejected, 3 the fault of
//! part 2, 0 part 2 completed.
#![no_std]
#![no_main]

use cortex_m_rt::entry;
use interaug_firmware::board::{self, exit};
use interaug_firmware::golden::{self, Cases};
use interaug_firmware::{embedded, FwModel, FwWorkspace};
use interaug_runtime::digest::Digest;

static mut WORKSPACE: FwWorkspace = FwWorkspace::new();
/// Room for `cmu25-small`'s blob (277 KB since the retraining) at an odd offset.
static mut COPY: [u8; 384 * 1024] = [0; 384 * 1024];

fn first_case(model: &FwModel<'_>, ws: &mut FwWorkspace, cases: &[u8]) -> bool {
    let Ok(c) = Cases::parse(cases, model.header().crc, model.sizes().joints) else {
        exit(2)
    };
    let Some(Ok(case)) = c.iter().next() else {
        exit(2)
    };
    let mut d = Digest::new();
    golden::run(model, ws, &case, &mut d).is_ok() && d.finish() == case.digest
}

#[entry]
fn main() -> ! {
    let was_set = board::init();
    defmt::info!(
        "unaligned: UNALIGN_TRP was {=bool} at boot, now clear",
        was_set
    );
    // SAFETY: the only references to the two statics, taken once here.
    let ws = unsafe { &mut *core::ptr::addr_of_mut!(WORKSPACE) };
    let copy = unsafe { &mut *core::ptr::addr_of_mut!(COPY) };
    let Some(m) = embedded().first() else { exit(2) };
    let Some(dst) = copy.get_mut(1..1 + m.blob.len()) else {
        defmt::error!(
            "unaligned: the blob ({=usize} bytes) does not fit the copy",
            m.blob.len()
        );
        exit(2)
    };
    dst.copy_from_slice(m.blob);
    let odd = &*dst;
    defmt::info!(
        "unaligned: blob copied to {=usize:#x} (address mod 4 = {=usize})",
        odd.as_ptr() as usize,
        odd.as_ptr() as usize % 4
    );
    let Ok(model) = FwModel::from_blob(odd) else {
        exit(2)
    };
    if !first_case(&model, ws, m.cases) {
        defmt::error!("unaligned: the odd-address blob gave another digest");
        exit(1)
    }
    defmt::info!("unaligned: trap clear: the odd-address blob loads and gives the host's digest");

    board::set_unaligned_trap(true);
    defmt::info!("unaligned: UNALIGN_TRP set; loading the aligned blob in flash");
    let ok = match FwModel::from_blob(m.blob) {
        Ok(model) => first_case(&model, ws, m.cases),
        Err(_) => exit(2),
    };
    board::set_unaligned_trap(false);
    defmt::info!(
        "unaligned: trap set: completed without a fault (digest equal: {=bool})",
        ok
    );
    exit(0)
}
