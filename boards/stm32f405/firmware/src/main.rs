//! interaug on an STM32F405: every embedded golden case of `cmu25-small`
//! through the whole-clip API and the step API, one frame per TIM2 tick,
//! each frame sent over USART1 as COBS-framed postcard
//! (`interaug_stm32_common::wire`). The host checker
//! (`boards/stm32f405/host`) decodes the stream and recomputes every frame
//! and digest with the host runtime.
//!
//! Clocks: the HAL's `Config::hsi()`, the 16 MHz internal oscillator with
//! no PLL, which is the reset state of the chip and waits on no ready flag
//! (QEMU 7.2 does not model the RCC, see README.md). Exit status through
//! semihosting (feature `semihosting`): 0 every case equal to the host's
//! digests, 1 a mismatch, 2 the blob, cases file or a peripheral refused,
//! 3 HardFault, 101 panic.
#![no_std]
#![no_main]

use core::panic::PanicInfo;
use core::sync::atomic::{AtomicU32, Ordering};

use cortex_m_rt::{entry, exception, ExceptionFrame};
use embedded_hal_nb::serial::Write as _;
use stm32f4xx_hal::pac::{self, interrupt, Interrupt};
use stm32f4xx_hal::prelude::*;
use stm32f4xx_hal::serial;
use stm32f4xx_hal::timer::Event;

use interaug_runtime::{Frame, Model, Workspace};
use interaug_stm32_common::cases::Cases;
use interaug_stm32_common::run::{self, Pace};
use interaug_stm32_common::wire::{self, Msg, MAX_FRAME_BYTES, MAX_MSG_BYTES, WIRE_VERSION};

include!(concat!(env!("OUT_DIR"), "/capacity.rs"));

/// Frames per second: one frame per TIM2 update event.
const TICK_HZ: u32 = 30;
/// USART1 baud rate (8N1). 30 frames/s of ~320-byte messages need about
/// 96 kbit/s; 921 600 leaves room.
const BAUD: u32 = 921_600;
/// Work units per `Playback` call (`interaug_runtime::playback`): the
/// start-up and each frame are run in slices of about this many M4
/// instructions.
const BUDGET: u32 = 1_000_000;

/// The board's crystal (feature `pll`); set it to yours.
#[cfg(all(feature = "pll", not(feature = "link-check")))]
const HSE_HZ: u32 = 25_000_000;

/// HSI at 16 MHz, no PLL: the chip's reset clock tree, for which the HAL
/// waits on no ready flag (QEMU 7.2 has no RCC model: its registers read 0,
/// README.md).
#[cfg(not(any(feature = "pll", feature = "link-check")))]
fn clock_config() -> stm32f4xx_hal::rcc::Config {
    stm32f4xx_hal::rcc::Config::hsi()
}

/// The crystal and the PLL at 168 MHz, what a real board runs at 30 frames
/// per second: the HAL then waits for `HSERDY` and `PLLRDY`, which QEMU
/// 7.2 never sets (run.sh's `rcc` step shows the hang).
#[cfg(all(feature = "pll", not(feature = "link-check")))]
fn clock_config() -> stm32f4xx_hal::rcc::Config {
    stm32f4xx_hal::rcc::Config::hse(HSE_HZ.Hz()).sysclk(168.MHz())
}

/// Instruction-count window markers for `../../../shared/tools/qemu-insn-count`
/// (feature `bench`, README.md "Timing"): the plugin counts the
/// instructions from reaching `cm_start` to reaching `cm_stop`.
#[cfg(feature = "bench")]
mod bench {
    use core::sync::atomic::{compiler_fence, AtomicU32, Ordering};
    static MARKS: AtomicU32 = AtomicU32::new(0);
    /// Opens a window.
    #[no_mangle]
    #[inline(never)]
    pub extern "C" fn cm_start() {
        compiler_fence(Ordering::SeqCst);
        MARKS.fetch_add(1, Ordering::Relaxed);
    }
    /// Closes a window.
    #[no_mangle]
    #[inline(never)]
    pub extern "C" fn cm_stop() {
        MARKS.fetch_add(1, Ordering::Relaxed);
        compiler_fence(Ordering::SeqCst);
    }
}

/// A blob in flash, 4-byte aligned.
#[repr(C, align(4))]
struct Aligned<const N: usize>([u8; N]);

macro_rules! include_aligned {
    ($path:expr) => {{
        static DATA: &Aligned<{ include_bytes!($path).len() }> = &Aligned(*include_bytes!($path));
        DATA.0.as_slice()
    }};
}

static BLOB: &[u8] = include_aligned!(concat!(
    env!("INTERAUG_STM32_GOLDEN"),
    "/cmu25-small.postcard"
));
static CASES: &[u8] =
    include_aligned!(concat!(env!("INTERAUG_STM32_GOLDEN"), "/cmu25-small.cases"));

static mut WORKSPACE: Workspace<N16, N32> = Workspace::new();

/// TIM2 update events since the timer started.
static TICKS: AtomicU32 = AtomicU32::new(0);

#[interrupt]
fn TIM2() {
    // SAFETY: TIM2's status register; clearing UIF (rc_w0: writing 1 to
    // the other flags leaves them) is all this handler touches.
    unsafe {
        (*pac::TIM2::ptr()).sr().write(|w| w.bits(!1));
    }
    TICKS.fetch_add(1, Ordering::Relaxed);
}

/// USART1's transmitter, blocking per byte.
struct Uart {
    tx: serial::Tx<pac::USART1>,
    buf: [u8; MAX_MSG_BYTES],
    /// A write or encode error happened: the stream is incomplete.
    broken: bool,
}

impl Uart {
    fn send(&mut self, msg: &Msg<'_>) {
        let Ok(bytes) = wire::encode(msg, &mut self.buf) else {
            self.broken = true;
            return;
        };
        for &b in bytes {
            loop {
                match self.tx.write(b) {
                    Ok(()) => break,
                    Err(nb::Error::WouldBlock) => {}
                    Err(nb::Error::Other(_)) => {
                        self.broken = true;
                        return;
                    }
                }
            }
        }
    }
}

/// Waits for the next tick before each frame and sends the frame.
struct Paced<'u> {
    uart: &'u mut Uart,
    case: u16,
    whole: u64,
    /// The tick count the next frame waits for.
    next_tick: u32,
    frames: u32,
    overruns: u32,
}

impl Pace for Paced<'_> {
    fn started(&mut self, frames: u32) {
        #[cfg(feature = "bench")]
        bench::cm_stop();
        self.uart.send(&Msg::Start {
            case: self.case,
            frames,
            whole: self.whole,
        });
        // The first frame starts at the tick after the start-up.
        self.next_tick = TICKS.load(Ordering::Relaxed).wrapping_add(1);
    }

    fn tick(&mut self, _t: u32) {
        let now = TICKS.load(Ordering::Relaxed);
        if now.wrapping_sub(self.next_tick) < u32::MAX / 2 && now != self.next_tick {
            // Ticks passed while the last frame was computed or sent.
            self.overruns = self.overruns.wrapping_add(now.wrapping_sub(self.next_tick));
        }
        loop {
            let ready = cortex_m::interrupt::free(|_| {
                let now = TICKS.load(Ordering::Relaxed);
                if now.wrapping_sub(self.next_tick) < u32::MAX / 2 {
                    true
                } else {
                    // Sleeps until an interrupt is pending (taken once the
                    // critical section ends), so no tick is missed between
                    // the check and the sleep.
                    cortex_m::asm::wfi();
                    false
                }
            });
            if ready {
                break;
            }
        }
        self.next_tick = TICKS.load(Ordering::Relaxed).wrapping_add(1);
        #[cfg(feature = "bench")]
        bench::cm_start();
    }

    fn frame(&mut self, f: &Frame<'_>, digest: u64) {
        // Windows: the frame's computation (closed here), then its sending.
        #[cfg(feature = "bench")]
        {
            bench::cm_stop();
            bench::cm_start();
        }
        let (mut b, mut a) = ([0u8; MAX_FRAME_BYTES], [0u8; MAX_FRAME_BYTES]);
        self.uart.send(&Msg::Frame {
            case: self.case,
            t: f.t,
            tick: self.next_tick.wrapping_sub(1),
            digest,
            b: wire::frame_bytes(f.b, &mut b),
            a: wire::frame_bytes(f.a, &mut a),
        });
        self.frames = self.frames.wrapping_add(1);
        #[cfg(feature = "bench")]
        bench::cm_stop();
    }
}

#[entry]
fn main() -> ! {
    let Some(dp) = pac::Peripherals::take() else {
        exit(2)
    };
    let Some(mut cp) = cortex_m::Peripherals::take() else {
        exit(2)
    };
    #[cfg(not(feature = "link-check"))]
    let mut rcc = dp.RCC.freeze(clock_config());
    // The link-checked build takes the HAL's record of the reset clocks
    // (HSI, 16 MHz everywhere) without `freeze`: `Rcc::freeze` always runs
    // the HAL's PLL search, whose `unwrap`/`expect`/`assert!` on computed
    // values stay linked whatever the config (README.md, "No panic paths").
    #[cfg(feature = "link-check")]
    let mut rcc = dp.RCC.constrain();
    let sysclk = rcc.clocks.sysclk().raw();
    let gpioa = dp.GPIOA.split(&mut rcc);
    let Ok(tx) = dp.USART1.tx(
        gpioa.pa9,
        serial::Config::default().baudrate(BAUD.bps()),
        &mut rcc,
    ) else {
        exit(2)
    };
    let mut uart = Uart {
        tx,
        buf: [0; MAX_MSG_BYTES],
        broken: false,
    };

    let model = match Model::<N16, N32>::from_blob(BLOB) {
        Ok(m) => m,
        Err(_) => exit(2),
    };
    if model.check_playback().is_err() {
        exit(2)
    }
    let joints = model.sizes().joints;
    let cases = match Cases::parse(CASES, model.header().crc, joints) {
        Ok(c) => c,
        Err(_) => exit(2),
    };

    let mut timer = dp.TIM2.counter_hz(&mut rcc);
    if timer.start(TICK_HZ.Hz()).is_err() {
        exit(2)
    }
    timer.listen(Event::Update);
    // SAFETY: the handler touches only TIM2's SR and an atomic.
    unsafe {
        cp.NVIC.set_priority(Interrupt::TIM2, 0x80);
        pac::NVIC::unmask(Interrupt::TIM2);
    }

    uart.send(&Msg::Hello {
        version: WIRE_VERSION,
        blob_crc: model.header().crc,
        cases: cases.len(),
        joints: u16::try_from(joints).unwrap_or(u16::MAX),
        tick_hz: TICK_HZ,
        sysclk_hz: sysclk,
    });

    #[cfg(feature = "link-check-canary")]
    {
        // A panic path the link check must see: an index the compiler
        // cannot prove in bounds.
        let probe = [0u8; 4];
        let i = TICKS.load(Ordering::Relaxed) as usize + 4;
        core::hint::black_box(probe[i]);
    }

    // SAFETY: the only reference to the workspace, taken once here.
    let ws = unsafe { &mut *core::ptr::addr_of_mut!(WORKSPACE) };
    let (mut passed, mut failed, mut frames, mut overruns) = (0u16, 0u16, 0u32, 0u32);
    for (i, case) in cases.iter().flatten().enumerate() {
        let index = u16::try_from(i).unwrap_or(u16::MAX);
        // Windows: empty (the markers' own cost), the whole-clip task,
        // then the step API's construction and start-up.
        #[cfg(feature = "bench")]
        {
            bench::cm_start();
            bench::cm_stop();
            bench::cm_start();
        }
        let whole = run::whole_clip(&model, ws, &case);
        #[cfg(feature = "bench")]
        {
            bench::cm_stop();
            bench::cm_start();
        }
        let mut pace = Paced {
            uart: &mut uart,
            case: index,
            whole: whole.map_or(0, |d| d.finish()),
            next_tick: 0,
            frames: 0,
            overruns: 0,
        };
        let played = run::play(&model, ws, &case, BUDGET, &mut pace);
        frames = frames.wrapping_add(pace.frames);
        overruns = overruns.wrapping_add(pace.overruns);
        match (whole, played) {
            (Ok(w), Ok(p)) => {
                let ok = w == p.digest && p.matches(&case);
                uart.send(&Msg::End {
                    case: index,
                    step: p.digest.finish(),
                    frames_a: p.digest.frames_a(),
                    frames_b: p.digest.frames_b(),
                    b_again: p.b_again,
                    ok,
                });
                if ok {
                    passed += 1;
                } else {
                    failed += 1;
                }
            }
            _ => {
                uart.send(&Msg::Failed { case: index });
                failed += 1;
            }
        }
        // The bench build stops after the first case.
        if cfg!(feature = "bench") {
            break;
        }
    }
    uart.send(&Msg::Done {
        passed,
        failed,
        frames,
        ticks: TICKS.load(Ordering::Relaxed),
        overruns,
    });
    let _ = nb::block!(uart.tx.flush());
    let expected = if cfg!(feature = "bench") {
        1
    } else {
        cases.len()
    };
    let all = failed == 0 && passed == expected && passed > 0 && !uart.broken;
    exit(if all { 0 } else { 1 })
}

/// Ends the run: semihosting `SYS_EXIT_EXTENDED` with `code` (QEMU exits
/// with it), or, without the `semihosting` feature, sleeps.
fn exit(code: u32) -> ! {
    #[cfg(feature = "semihosting")]
    {
        let block = [0x20026u32, code];
        // SAFETY: a semihosting call with a valid two-word parameter block.
        unsafe {
            cortex_m_semihosting::syscall(0x20, &block);
        }
    }
    #[cfg(not(feature = "semihosting"))]
    let _ = code;
    loop {
        cortex_m::asm::wfi();
    }
}

#[exception]
unsafe fn HardFault(_ef: &ExceptionFrame) -> ! {
    exit(3)
}

#[cfg(not(feature = "link-check"))]
#[panic_handler]
fn panic(_info: &PanicInfo) -> ! {
    exit(101)
}

/// The `link-check` build's panic handler calls a symbol defined nowhere,
/// so the firmware links only if no reachable code can panic.
#[cfg(feature = "link-check")]
#[panic_handler]
fn panic(_info: &PanicInfo) -> ! {
    extern "C" {
        fn interaug_panic_path_is_reachable() -> !;
    }
    // SAFETY: never runs: the build fails to link if this is reachable.
    unsafe { interaug_panic_path_is_reachable() }
}
