//! Instruction counts of the step API (`interaug_runtime::Playback`): one
//! `cm_start` / `cm_stop` window around every call, for
//! `bench/insn-windows/count.sh` (which, unlike
//! `../shared/tools/qemu-insn-count`, keeps any number of windows), and one
//! semihosting line per window naming it, so
//! `bench/insn-windows/summarize.py` can pair them (see BENCHMARKS.md).
//!
//! Window 0 is empty (the markers' own cost). Then per embedded model, on
//! its shortest template:
//! - `whole`: `Model::generate` with seed 1, whole clip (the baseline);
//! - a generation with seed 1 (every kind of slice: MLP2, seeded latent
//!   rows, both G-GRUs, the encoder) through `poll_start`/`poll_next` with
//!   a budget of 0 (one slice per call), 500 000 and 1 000 000 work units,
//!   and `u32::MAX` (`start`, then a call per frame);
//! - a retargeting with zero latents and B at 1.1, `u32::MAX`.
//!
//! Lines: `model <d_h> <frames> <max_slice_units>`, `whole`, then `s <task>
//! <budget> <units>` for a start-up call and `f <task> <budget> <t>
//! <units>` for a frame call (`<task>` 0 generation, 1 retargeting).
#![no_std]
#![no_main]

use core::sync::atomic::{compiler_fence, AtomicU32, Ordering};
use core::task::Poll;

use cortex_m_rt::entry;
use interaug_firmware::board::{exit, write0};
use interaug_firmware::{embedded, FwModel, FwWorkspace};
use interaug_runtime::{Discard, FrameSource, Latents, Playback};

static mut WORKSPACE: FwWorkspace = FwWorkspace::new();

static STARTS: AtomicU32 = AtomicU32::new(0);
static STOPS: AtomicU32 = AtomicU32::new(0);

/// Start of a counted window.
#[no_mangle]
#[inline(never)]
pub extern "C" fn cm_start() {
    compiler_fence(Ordering::SeqCst);
    STARTS.fetch_add(1, Ordering::Relaxed);
}

/// End of a counted window.
#[no_mangle]
#[inline(never)]
pub extern "C" fn cm_stop() {
    STOPS.fetch_add(1, Ordering::Relaxed);
    compiler_fence(Ordering::SeqCst);
}

/// Prints `tag` and `values` (decimal, space separated) through
/// semihosting.
fn line(tag: &[u8], values: &[u64]) {
    let mut buf = [0u8; 128];
    let mut n = 0;
    let mut put = |b: u8| {
        if let Some(d) = buf.get_mut(n) {
            *d = b;
            n += 1;
        }
    };
    for &b in tag.iter().take(32) {
        put(b);
    }
    for &v in values.iter().take(6) {
        put(b' ');
        let mut digits = [0u8; 20];
        let (mut k, mut x) = (0, v);
        loop {
            digits[k] = b'0' + (x % 10) as u8;
            k += 1;
            x /= 10;
            if x == 0 || k == digits.len() {
                break;
            }
        }
        while k > 0 {
            k -= 1;
            put(digits[k]);
        }
    }
    put(b'\n');
    put(0);
    if let Ok(s) = core::ffi::CStr::from_bytes_until_nul(&buf[..n]) {
        write0(s);
    }
}

/// Every call of `p` in its own window.
fn run<const N16: usize, const N32: usize, S: FrameSource>(
    mut p: Playback<'_, N16, N32, S>,
    task: u64,
    budget: u32,
) {
    let b = u64::from(budget);
    loop {
        cm_start();
        let r = p.poll_start(budget, &mut Discard);
        cm_stop();
        line(b"s", &[task, b, u64::from(p.last_units())]);
        if r.is_ready() {
            break;
        }
    }
    for t in 0..p.frames() {
        loop {
            cm_start();
            let r = matches!(p.poll_next(budget), Ok(Poll::Ready(_)));
            cm_stop();
            line(b"f", &[task, b, u64::from(t), u64::from(p.last_units())]);
            if r {
                break;
            }
        }
    }
}

#[entry]
fn main() -> ! {
    // UNALIGN_TRP clear (docs/GUIDE.md, "Unaligned loads").
    interaug_firmware::board::init();
    // SAFETY: the only reference to the workspace, taken once here.
    let ws = unsafe { &mut *core::ptr::addr_of_mut!(WORKSPACE) };
    cm_start();
    cm_stop();
    line(b"calibrate", &[]);
    for m in embedded() {
        let Ok(model) = FwModel::from_blob(m.blob) else {
            write0(c"stepbench: blob rejected\n");
            exit(2)
        };
        let s = model.sizes();
        let templates = model.tensors().templates.len();
        let frames = |k: usize| model.template(k).map_or(u32::MAX, |t| t.frames);
        let shortest = (0..templates).min_by_key(|&k| frames(k)).unwrap_or(0);
        let seeded = Latents::Seeded(1);
        let Ok(p) = Playback::generate(&model, ws, shortest, seeded) else {
            exit(2)
        };
        let max = u64::from(p.max_slice_units());
        line(
            b"model",
            &[s.hidden as u64, u64::from(frames(shortest)), max],
        );
        drop(p);
        cm_start();
        let r = model.generate(ws, shortest, seeded, &mut Discard);
        cm_stop();
        line(b"whole", &[]);
        if r.is_err() {
            exit(2)
        }
        for budget in [0, 500_000, 1_000_000, u32::MAX] {
            let Ok(p) = Playback::generate(&model, ws, shortest, seeded) else {
                exit(2)
            };
            run(p, 0, budget);
        }
        let frac = model.tensors().ggru1.cond_frac;
        let one = 1i16 << frac;
        let b_s = [one + one / 10; interaug_runtime::format::MAX_JOINTS];
        let bones = s.joints - 1;
        let Ok(p) = Playback::retarget(&model, ws, shortest, &b_s[..bones], frac, Latents::Zero)
        else {
            exit(2)
        };
        run(p, 1, u32::MAX);
    }
    exit(0)
}
