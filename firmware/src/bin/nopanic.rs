//! The no-panic link check: the runtime calls the firmware makes (load,
//! the three tasks, the digest) built with the `link-check` panic handler,
//! which references an undefined symbol. This binary links only if no
//! panic path survives in that code; run, it checks the digests like
//! `golden` but logs nothing (exit 0 / 1 / 2).
#![no_std]
#![no_main]

use cortex_m_rt::entry;
use interaug_firmware::board::{exit, write0};
use interaug_firmware::golden::{self, Cases};
use interaug_firmware::{embedded, FwModel, FwWorkspace};
use interaug_runtime::digest::Digest;

static mut WORKSPACE: FwWorkspace = FwWorkspace::new();

#[entry]
fn main() -> ! {
    // SAFETY: the only reference to the workspace, taken once here.
    let ws = unsafe { &mut *core::ptr::addr_of_mut!(WORKSPACE) };
    let mut failed = false;
    #[cfg(feature = "link-check-canary")]
    {
        // A bounds check the optimiser cannot remove: this build must not link.
        let table = [1u8, 2, 3, 4];
        let i = core::hint::black_box(table.len() + 1);
        failed = table[i] == 0;
    }
    for m in embedded() {
        let Ok(model) = FwModel::from_blob(m.blob) else {
            write0(c"nopanic: blob rejected\n");
            exit(2)
        };
        let Ok(cases) = Cases::parse(m.cases, model.header().crc, model.sizes().joints) else {
            write0(c"nopanic: cases rejected\n");
            exit(2)
        };
        for case in cases.iter().flatten() {
            let mut d = Digest::new();
            let ran = golden::run(&model, ws, &case, &mut d).is_ok();
            if !ran || d.finish() != case.digest {
                failed = true;
            }
        }
    }
    if failed {
        write0(c"nopanic: digest mismatch\n");
        exit(1)
    }
    write0(c"nopanic: all digests match\n");
    exit(0)
}
