//! The integration a firmware engineer writes, on QEMU's `mps2-an386`:
//! the blob in flash, the workspace in a `static`, one retargeting paced one
//! of A's frames per tick through `embedded-hal`'s `DelayNs`, A's frames
//! streamed to a UART through `embedded-io`'s `Write`.
//!
//! On a real board only the two concrete types change: the HAL's delay
//! (or a timer) for [`SysTickDelay`], its UART for [`CmsdkUart`]. The
//! digest of the run is checked against the host's golden case of the same
//! inputs, so pacing and streaming are shown to change no bit; the UART
//! bytes go to QEMU's `-serial` (`firmware/run.sh` checks their length).
#![no_std]
#![no_main]

use cortex_m_rt::entry;
use interaug_firmware::board::{exit, CmsdkUart, SysTickDelay};
use interaug_firmware::golden::{Cases, Task};
use interaug_firmware::io::{FrameWriter, Tee};
use interaug_firmware::{embedded, FwModel, FwWorkspace};
use interaug_runtime::digest::Digest;
use interaug_runtime::pacing::{period_ns_for_fps, Paced};

/// The workspace lives in `.bss`: zero-initialised RAM, no flash image.
static mut WORKSPACE: FwWorkspace = FwWorkspace::new();

/// QEMU's MPS2 core clock.
const CORE_HZ: u32 = 25_000_000;

#[entry]
fn main() -> ! {
    // UNALIGN_TRP clear (docs/GUIDE.md, "Unaligned loads").
    interaug_firmware::board::init();
    // SAFETY: the only reference to the workspace, taken once here.
    let ws = unsafe { &mut *core::ptr::addr_of_mut!(WORKSPACE) };
    let Some(p) = cortex_m::Peripherals::take() else {
        exit(2)
    };
    let mut delay = SysTickDelay::new(p.SYST, CORE_HZ);
    // SAFETY: UART0 of the board, driven by nothing else.
    let uart = unsafe { CmsdkUart::new(CmsdkUart::UART0) };

    let Some(m) = embedded().first() else { exit(2) };
    // 1. Load once at boot: every check happens here, and a bad blob is an
    //    error to report (keep the old blob, fall back to a safe pose), not a
    //    crash.
    let model = match FwModel::from_blob(m.blob) {
        Ok(model) => model,
        Err(e) => {
            defmt::error!("blob rejected: {}", e);
            exit(2)
        }
    };
    // The golden case whose inputs this run reuses (the first retargeting
    // of the shortest template), to check the bits.
    let Ok(cases) = Cases::parse(m.cases, model.header().crc, model.sizes().joints) else {
        exit(2)
    };
    let frames = |c: &interaug_firmware::golden::Case<'_>| {
        model
            .template(usize::from(c.template))
            .map_or(u32::MAX, |t| t.frames)
    };
    let mut pick = None;
    for c in cases.iter().flatten().filter(|c| c.task == Task::Retarget) {
        if pick.as_ref().is_none_or(|p| frames(&c) < frames(p)) {
            pick = Some(c);
        }
    }
    let Some(case) = pick else { exit(2) };

    // 2. Inputs: B's bone scales at the blob's fixed-point format.
    let mut b_s = [0i16; interaug_runtime::format::MAX_JOINTS];
    let bones = model.sizes().joints - 1;
    for (i, v) in b_s.iter_mut().enumerate().take(bones) {
        *v = case.b_s_value(i);
    }
    // 3. Run: A's frames leave one per tick, at the model's frame rate.
    let Some(period_ns) = period_ns_for_fps(model.config().fps) else {
        exit(2)
    };
    let mut writer = FrameWriter::new(uart);
    let mut digest = Digest::new();
    let mut paced = Paced::new(Tee(&mut writer, &mut digest), &mut delay, period_ns);
    if let Err(e) = model.retarget(
        ws,
        usize::from(case.template),
        &b_s[..bones],
        case.b_s_frac,
        case.latents(),
        &mut paced,
    ) {
        defmt::error!("retarget: {}", e);
        exit(2)
    }
    drop(paced);
    let (_uart, written) = writer.finish();
    let written = written.unwrap_or(0);
    defmt::info!(
        "paced {=str}: {=u32} frames of A streamed at {=u32} ns per frame",
        case.name_str(),
        written,
        period_ns
    );
    if digest.finish() != case.digest || written != case.frames_a {
        defmt::error!("paced run differs from the host's golden case");
        exit(1)
    }
    defmt::info!(
        "paced run matches the host digest {=u64:016x}",
        digest.finish()
    );
    exit(0)
}
