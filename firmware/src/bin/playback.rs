//! Runs every embedded golden case through the step API
//! (`interaug_runtime::Playback`, `firmware/src/golden.rs`'s `play`) and
//! checks the host's digest: the start-up's outputs and then A's frames of
//! `next` hash to the whole-clip task's digest, and B's frames of `next`
//! (the second G-GRU1 pass) equal the start-up's. The budget per call
//! changes from case to case: one slice per call, about a million work
//! units, and no bound. Exit 0 when all match, 1 on a mismatch, 2 when a
//! blob or cases file is rejected.
#![no_std]
#![no_main]

use cortex_m_rt::entry as main_entry;
use interaug_firmware::board::exit;
use interaug_firmware::golden::{self, Cases};
use interaug_firmware::{embedded, entry, FwWorkspace};
use interaug_runtime::digest::Digest;

static mut WORKSPACE: FwWorkspace = FwWorkspace::new();

/// Work units per call, by case index.
const BUDGETS: [u32; 3] = [1_000_000, 0, u32::MAX];

#[main_entry]
fn main() -> ! {
    // UNALIGN_TRP clear (docs/GUIDE.md, "Unaligned loads").
    interaug_firmware::board::init();
    // SAFETY: the only reference to the workspace, taken once here.
    let ws = unsafe { &mut *core::ptr::addr_of_mut!(WORKSPACE) };
    let (mut passed, mut failed) = (0u32, 0u32);
    for m in embedded() {
        let model = match entry::measure(0, || entry::from_blob(m.blob)) {
            Ok(model) => model,
            Err(e) => {
                defmt::error!("{=str}: blob rejected: {}", m.name, e);
                exit(2)
            }
        };
        if let Err(e) = model.check_playback() {
            defmt::error!("{=str}: no room for a playback: {}", m.name, e);
            exit(2)
        }
        let cases = match Cases::parse(m.cases, model.header().crc, model.sizes().joints) {
            Ok(c) => c,
            Err(e) => {
                defmt::error!("{=str}: cases file rejected: {}", m.name, e);
                exit(2)
            }
        };
        for (i, case) in cases.iter().flatten().enumerate() {
            let budget = BUDGETS[i % BUDGETS.len()];
            let mut d = Digest::new();
            let b_again = match golden::play(&model, ws, &case, budget, &mut d) {
                Ok(b) => b,
                Err(e) => {
                    defmt::error!("{=str}: {=str}: task error {}", m.name, case.name_str(), e);
                    failed += 1;
                    continue;
                }
            };
            let ok = b_again
                && d.finish() == case.digest
                && d.frames_a() == case.frames_a
                && d.frames_b() == case.frames_b;
            if ok {
                passed += 1;
                defmt::info!(
                    "{=str}: {=str}: playback ok, budget {=u32} ({=u32}+{=u32} frames, digest {=u64:016x})",
                    m.name,
                    case.name_str(),
                    budget,
                    d.frames_b(),
                    d.frames_a(),
                    d.finish()
                );
            } else {
                failed += 1;
                defmt::error!(
                    "{=str}: {=str}: playback MISMATCH (budget {=u32}): digest {=u64:016x}, host {=u64:016x}, B's second pass equal: {=bool}",
                    m.name,
                    case.name_str(),
                    budget,
                    d.finish(),
                    case.digest,
                    b_again
                );
            }
        }
    }
    defmt::info!(
        "interaug playback: {=u32} passed, {=u32} failed",
        passed,
        failed
    );
    entry::log_deepest();
    exit(if failed == 0 && passed > 0 { 0 } else { 1 })
}
