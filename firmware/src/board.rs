//! The QEMU-specific side: exit codes, HardFault and panic handlers, the
//! start-up check of `SCB.CCR.UNALIGN_TRP` ([`init`]), the stack's bounds
//! in RAM, a SysTick `DelayNs` and the CMSDK UART of the MPS2 boards.
//! On a real board these come from its HAL; nothing in
//! [`crate::io`] or the runtime depends on them.

use core::panic::PanicInfo;
use core::ptr;

use cortex_m_rt::{exception, ExceptionFrame};

/// Ends the program: semihosting `SYS_EXIT_EXTENDED` (0x20) with
/// `ADP_Stopped_ApplicationExit` and `code`; QEMU exits with `code`.
pub fn exit(code: u32) -> ! {
    let block = [0x20026u32, code];
    // SAFETY: a semihosting call with a valid two-word parameter block.
    unsafe {
        cortex_m_semihosting::syscall(0x20, &block);
    }
    loop {
        cortex_m::asm::wfi();
    }
}

/// Writes a NUL-terminated message to the host console (`SYS_WRITE0`),
/// with no formatting and so no panic path.
pub fn write0(msg: &core::ffi::CStr) {
    // SAFETY: SYS_WRITE0 reads the NUL-terminated string at the pointer.
    unsafe {
        cortex_m_semihosting::syscall1(0x04, msg.as_ptr() as usize);
    }
}

/// The System Control Block's Configuration and Control Register.
const SCB_CCR: usize = 0xE000_ED14;
/// `CCR.UNALIGN_TRP`: when set, every unaligned `LDR`/`STR`/`LDRH`/`STRH`
/// faults (`LDRD`/`STRD`/`LDM`/`STM` fault on unaligned addresses whatever
/// it holds).
const UNALIGN_TRP: u32 = 1 << 3;

/// Whether `SCB.CCR.UNALIGN_TRP` is set.
pub fn unaligned_trap() -> bool {
    // SAFETY: a read of the SCB's CCR, a core register present on every
    // Armv7-M and Armv8-M core.
    unsafe { ptr::read_volatile(SCB_CCR as *const u32) & UNALIGN_TRP != 0 }
}

/// Sets or clears `SCB.CCR.UNALIGN_TRP`.
pub fn set_unaligned_trap(on: bool) {
    // SAFETY: read-modify-write of the CCR's one bit; the firmware is
    // single-threaded and nothing else writes the CCR. The barriers make
    // the new setting apply to the instructions that follow.
    unsafe {
        let v = ptr::read_volatile(SCB_CCR as *const u32);
        let v = if on {
            v | UNALIGN_TRP
        } else {
            v & !UNALIGN_TRP
        };
        ptr::write_volatile(SCB_CCR as *mut u32, v);
    }
    cortex_m::asm::dsb();
    cortex_m::asm::isb();
}

/// What a board's start-up does before it runs the runtime: the runtime's
/// compiled code reads the blob's multi-byte fields with plain loads
/// that may be unaligned (the blob needs no alignment), so
/// `UNALIGN_TRP` must be clear (its reset value); returns whether it was
/// set (and is now cleared), for the caller to report. See
/// `docs/GUIDE.md`, "Unaligned loads".
pub fn init() -> bool {
    let was = unaligned_trap();
    if was {
        set_unaligned_trap(false);
    }
    was
}

#[exception]
unsafe fn HardFault(_ef: &ExceptionFrame) -> ! {
    write0(c"interaug firmware: HardFault\n");
    exit(3)
}

/// The panic handler of the normal build: log and exit 101.
#[cfg(not(feature = "link-check"))]
#[panic_handler]
fn panic(info: &PanicInfo) -> ! {
    defmt::error!("panic: {}", defmt::Display2Format(info));
    exit(101)
}

/// The panic handler of the `link-check` build: it calls a symbol that is
/// defined nowhere, so the firmware links only if the linker removed every
/// path that could reach a panic (see firmware/README.md, "No panic paths").
#[cfg(feature = "link-check")]
#[panic_handler]
fn panic(_info: &PanicInfo) -> ! {
    extern "C" {
        fn interaug_panic_path_is_reachable() -> !;
    }
    // SAFETY: never runs: the build fails to link if this is reachable.
    unsafe { interaug_panic_path_is_reachable() }
}

extern "C" {
    static mut __sheap: u32;
    static _stack_start: u32;
}

fn stack_bounds() -> (*mut u32, usize) {
    let lo = ptr::addr_of_mut!(__sheap);
    let hi = ptr::addr_of!(_stack_start) as usize;
    (lo, hi)
}

/// The lowest address the stack may grow to: the end of the statics.
pub fn stack_floor() -> usize {
    stack_bounds().0 as usize
}

/// The top of the stack (`_stack_start`, the end of RAM).
pub fn stack_top() -> usize {
    stack_bounds().1
}

/// Bytes of RAM from the start of the statics to the top of the stack.
pub fn stack_region() -> usize {
    let (lo, hi) = stack_bounds();
    hi - lo as usize
}

/// `embedded_hal::delay::DelayNs` on the SysTick counter, clocked by the
/// core clock `hz` (QEMU's MPS2 boards: 25 MHz).
pub struct SysTickDelay {
    syst: cortex_m::peripheral::SYST,
    hz: u32,
}

impl SysTickDelay {
    /// Takes the SysTick peripheral.
    pub fn new(mut syst: cortex_m::peripheral::SYST, hz: u32) -> Self {
        syst.set_clock_source(cortex_m::peripheral::syst::SystClkSource::Core);
        syst.disable_interrupt();
        Self { syst, hz }
    }
}

impl embedded_hal::delay::DelayNs for SysTickDelay {
    fn delay_ns(&mut self, ns: u32) {
        // Ticks, rounded up, in chunks of the 24-bit reload range.
        let mut ticks = (u64::from(ns) * u64::from(self.hz)).div_ceil(1_000_000_000);
        while ticks > 0 {
            let chunk = ticks.min(0x00FF_FFFF) as u32;
            self.syst.set_reload(chunk.max(2) - 1);
            self.syst.clear_current();
            self.syst.enable_counter();
            while !self.syst.has_wrapped() {}
            self.syst.disable_counter();
            ticks -= u64::from(chunk);
        }
    }
}

/// The CMSDK APB UART of the MPS2 boards (UART0 at `0x4000_4000` on
/// `mps2-an386`/`an500`), transmit only, as an `embedded_io::Write`.
pub struct CmsdkUart {
    base: usize,
}

/// The UART cannot fail.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NoError {}

impl embedded_io::Error for NoError {
    fn kind(&self) -> embedded_io::ErrorKind {
        match *self {}
    }
}

impl CmsdkUart {
    /// UART0 of `mps2-an386` / `mps2-an500`.
    pub const UART0: usize = 0x4000_4000;

    /// Enables transmit on the UART at `base`.
    ///
    /// # Safety
    /// `base` must be a CMSDK APB UART that nothing else drives.
    pub unsafe fn new(base: usize) -> Self {
        // SAFETY: caller's guarantee; BAUDDIV (0x10) then CTRL.TXEN (0x08).
        unsafe {
            ptr::write_volatile((base + 0x10) as *mut u32, 16);
            ptr::write_volatile((base + 0x08) as *mut u32, 1);
        }
        Self { base }
    }
}

impl embedded_io::ErrorType for CmsdkUart {
    type Error = NoError;
}

impl embedded_io::Write for CmsdkUart {
    fn write(&mut self, buf: &[u8]) -> Result<usize, NoError> {
        for &b in buf {
            // SAFETY: registers of the UART this value owns: wait while
            // STATE.TXFULL (0x04 bit 0), then DATA (0x00).
            unsafe {
                while ptr::read_volatile((self.base + 0x04) as *const u32) & 1 != 0 {}
                ptr::write_volatile(self.base as *mut u32, u32::from(b));
            }
        }
        Ok(buf.len())
    }
    fn flush(&mut self) -> Result<(), NoError> {
        Ok(())
    }
}
