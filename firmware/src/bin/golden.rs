//! Runs every embedded golden case and checks its digest against the
//! host's: exit 0 when all match, 1 on a mismatch, 2 when a blob or cases
//! file is rejected (see the crate docs for the other codes).
#![no_std]
#![no_main]

use cortex_m_rt::entry as main_entry;
use interaug_firmware::board::{exit, stack_region};
use interaug_firmware::golden::{self, Cases};
use interaug_firmware::{embedded, entry, FwWorkspace};
use interaug_runtime::digest::Digest;

static mut WORKSPACE: FwWorkspace = FwWorkspace::new();

#[main_entry]
fn main() -> ! {
    // UNALIGN_TRP clear (docs/GUIDE.md, "Unaligned loads").
    interaug_firmware::board::init();
    // SAFETY: the only reference to the workspace, taken once here.
    let ws = unsafe { &mut *core::ptr::addr_of_mut!(WORKSPACE) };
    defmt::info!(
        "interaug golden: workspace {=usize} bytes (static), stack region {=usize} bytes, a Model value {=usize} bytes",
        FwWorkspace::BYTES,
        stack_region(),
        core::mem::size_of::<interaug_firmware::FwModel<'static>>()
    );
    let (mut passed, mut failed) = (0u32, 0u32);
    for m in embedded() {
        let model = match entry::measure(0, || entry::from_blob(m.blob)) {
            Ok(model) => model,
            Err(e) => {
                defmt::error!("{=str}: blob rejected: {}", m.name, e);
                exit(2)
            }
        };
        let crc = model.header().crc;
        let cases = match Cases::parse(m.cases, crc, model.sizes().joints) {
            Ok(c) => c,
            Err(e) => {
                defmt::error!("{=str}: cases file rejected: {}", m.name, e);
                exit(2)
            }
        };
        defmt::info!(
            "{=str}: blob {=usize} bytes, d_h {=usize}, needs {=usize} workspace bytes, {=u16} cases",
            m.name,
            model.flash_bytes(),
            model.sizes().hidden,
            model.sizes().workspace_bytes(),
            cases.len()
        );
        for case in cases.iter().flatten() {
            let mut d = Digest::new();
            if let Err(e) = golden::run(&model, ws, &case, &mut d) {
                defmt::error!("{=str}: {=str}: task error {}", m.name, case.name_str(), e);
                failed += 1;
                continue;
            }
            let ok = d.finish() == case.digest
                && d.frames_a() == case.frames_a
                && d.frames_b() == case.frames_b;
            if ok {
                passed += 1;
                defmt::info!(
                    "{=str}: {=str}: ok ({=u32}+{=u32} frames, digest {=u64:016x})",
                    m.name,
                    case.name_str(),
                    d.frames_b(),
                    d.frames_a(),
                    d.finish()
                );
            } else {
                failed += 1;
                defmt::error!(
                    "{=str}: {=str}: MISMATCH: digest {=u64:016x} frames {=u32}+{=u32}, host {=u64:016x} frames {=u32}+{=u32}",
                    m.name,
                    case.name_str(),
                    d.finish(),
                    d.frames_b(),
                    d.frames_a(),
                    case.digest,
                    case.frames_b,
                    case.frames_a
                );
            }
        }
    }
    defmt::info!(
        "interaug golden: {=u32} passed, {=u32} failed; stack used {=usize} bytes (the deepest measured call, from the top of RAM)",
        passed,
        failed,
        entry::deepest_from_top()
    );
    entry::log_deepest();
    exit(if failed == 0 && passed > 0 { 0 } else { 1 })
}
