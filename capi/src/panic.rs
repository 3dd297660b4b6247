//! The panic handler of bare-metal builds (`target_os = "none"`; a host
//! build links `std`'s). No exported function can reach it: the
//! `link-check` build proves that at link time, by making the handler
//! call `interaug_panic_path_is_reachable`, a symbol defined nowhere, so a
//! C program linked with `--gc-sections` links only if the handler was
//! garbage-collected (`capi/README.md`, "No panic paths"). The normal
//! build traps instead (`udf` on Arm: a HardFault the application's
//! handler sees, with the faulting address), should a future change break
//! that proof in a build that does not run the check.
#![allow(unsafe_code)]
#![deny(clippy::undocumented_unsafe_blocks)]

use core::panic::PanicInfo;

#[cfg(not(feature = "link-check"))]
#[panic_handler]
fn panic(_info: &PanicInfo) -> ! {
    loop {
        #[cfg(target_arch = "arm")]
        // SAFETY: `udf` only raises the undefined-instruction fault; it
        // touches no memory and no register the compiler relies on.
        unsafe {
            core::arch::asm!("udf #0xfe", options(nomem, nostack));
        }
        core::hint::spin_loop();
    }
}

#[cfg(feature = "link-check")]
#[panic_handler]
fn panic(_info: &PanicInfo) -> ! {
    extern "C" {
        fn interaug_panic_path_is_reachable() -> !;
    }
    // SAFETY: never runs: the program fails to link if this is reachable.
    unsafe { interaug_panic_path_is_reachable() }
}
