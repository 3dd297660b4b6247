//! Instruction-count benchmark: `cm_start` / `cm_stop` windows for
//! `../shared/tools/qemu-insn-count` (see BENCHMARKS.md for the commands).
//!
//! Window 0 is empty: the cost of the marker calls, to subtract. Then for
//! every embedded model, on a zero-latent uniform-1.1 retarget of the
//! shortest template, four windows in this order:
//! 1. one G-GRU1 step (from B's frame 10 having entered the streaming
//!    encoder, `FrameSink::encoded`, to B's frame 11: cell, head, the
//!    emitted frame),
//! 2. the streaming encoder's work for that frame (from B's frame 11 to its
//!    `encoded`: the copy and the push through ST-GCN3's blocks; not part
//!    of a G-GRU step, counted apart; windows 1 + 2 are what earlier
//!    versions of this bench reported as the G-GRU1 step),
//! 3. one G-GRU2 step (A's frame 10 to 11: cell, head, emitted frame),
//! 4. the whole task (`retarget`: G-GRU1, ST-GCN3, G-GRU2 over T frames).
//!
//! It prints, per model, the sizes and MACs needed to turn the counts
//! into instructions per MAC.
#![no_std]
#![no_main]

use core::sync::atomic::{compiler_fence, AtomicU32, Ordering};

use cortex_m_rt::entry;
use interaug_firmware::board::{exit, write0};
use interaug_firmware::{embedded, FwModel, FwWorkspace};
use interaug_runtime::{Character, FrameSink, Latents};

static mut WORKSPACE: FwWorkspace = FwWorkspace::new();

/// Windows opened: distinct bodies keep the linker from folding the two
/// markers into one address.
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

const STEP_AT: u32 = 10;

struct Marks {
    who: Option<Character>,
}

impl FrameSink for Marks {
    fn frame(&mut self, who: Character, t: u32, _frame: &[i16]) {
        match (self.who, who) {
            // G-GRU1's step ends at B's frame; the encoder's window opens.
            (Some(Character::B), Character::B) if t == STEP_AT + 1 => {
                cm_stop();
                cm_start();
            }
            (Some(Character::A), Character::A) if t == STEP_AT => cm_start(),
            (Some(Character::A), Character::A) if t == STEP_AT + 1 => cm_stop(),
            _ => {}
        }
    }

    fn encoded(&mut self, t: u32) {
        if self.who == Some(Character::B) {
            if t == STEP_AT {
                cm_start();
            } else if t == STEP_AT + 1 {
                cm_stop();
            }
        }
    }
}

/// Prints `label` and `v` through semihosting, without formatting machinery.
fn print_u64(label: &[u8], v: u64) {
    let mut buf = [0u8; 96];
    let mut n = 0;
    for &b in label.iter().take(64) {
        buf[n] = b;
        n += 1;
    }
    let mut digits = [0u8; 20];
    let mut k = 0;
    let mut x = v;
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
        buf[n] = digits[k];
        n += 1;
    }
    buf[n] = b'\n';
    buf[n + 1] = 0;
    if let Ok(s) = core::ffi::CStr::from_bytes_until_nul(&buf[..n + 2]) {
        write0(s);
    }
}

#[entry]
fn main() -> ! {
    // UNALIGN_TRP clear (docs/GUIDE.md, "Unaligned loads").
    interaug_firmware::board::init();
    // SAFETY: the only reference to the workspace, taken once here.
    let ws = unsafe { &mut *core::ptr::addr_of_mut!(WORKSPACE) };
    // Window 0: empty, the cost of the markers themselves.
    cm_start();
    cm_stop();
    for m in embedded() {
        let Ok(model) = FwModel::from_blob(m.blob) else {
            write0(c"bench: blob rejected\n");
            exit(2)
        };
        let s = model.sizes();
        let (j, h) = (s.joints as u64, s.hidden as u64);
        let templates = model.tensors().templates.len();
        let mut shortest = 0;
        for i in 0..templates {
            let f = |k: usize| model.template(k).map_or(u32::MAX, |t| t.frames);
            if f(i) < f(shortest) {
                shortest = i;
            }
        }
        let frames = model.template(shortest).map_or(0, |t| t.frames);
        let frac = model.tensors().ggru1.cond_frac;
        let one = 1i16 << frac;
        let b_s = [one + one / 10; interaug_runtime::format::MAX_JOINTS];
        let bones = s.joints - 1;
        let macs = |d_in: u64| j * (3 * d_in * h + 3 * h * h + 2 * h * h + 3 * h) + j * j * h;
        write0(c"bench: model\n");
        print_u64(b"  joints ", j);
        print_u64(b"  hidden ", h);
        print_u64(b"  frames ", u64::from(frames));
        print_u64(b"  macs_ggru1_step ", macs(s.ggru_input(1) as u64));
        print_u64(b"  macs_ggru2_step ", macs(s.ggru_input(2) as u64));
        for who in [Character::B, Character::A] {
            let mut marks = Marks { who: Some(who) };
            if model
                .retarget(ws, shortest, &b_s[..bones], frac, Latents::Zero, &mut marks)
                .is_err()
            {
                exit(2)
            }
        }
        let mut none = Marks { who: None };
        cm_start();
        let r = model.retarget(ws, shortest, &b_s[..bones], frac, Latents::Zero, &mut none);
        cm_stop();
        if r.is_err() {
            exit(2)
        }
    }
    exit(0)
}
