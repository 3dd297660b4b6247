//! The no-panic link check: the runtime calls the firmware makes (load,
//! the three tasks, the digest, the step API `Playback` sliced and through
//! its `async` form) built with the `link-check` panic handler,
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

/// Polls `f` to completion with a no-op waker.
fn block_on<F: core::future::Future>(f: F) -> F::Output {
    let mut f = core::pin::pin!(f);
    let mut cx = core::task::Context::from_waker(core::task::Waker::noop());
    loop {
        if let core::task::Poll::Ready(v) = f.as_mut().poll(&mut cx) {
            return v;
        }
    }
}

/// A retargeting or generation of `case`'s template through
/// `start_async`/`next_async`; whether its digest is the host's.
fn play_async(model: &FwModel<'_>, ws: &mut FwWorkspace, case: &golden::Case<'_>) -> bool {
    use interaug_runtime::{Character, FrameSink, Playback};
    let Ok(mut p) = Playback::generate(model, ws, usize::from(case.template), case.latents())
    else {
        return false;
    };
    let budget = core::hint::black_box(500_000);
    let mut d = Digest::new();
    block_on(p.start_async(budget, &mut d));
    for _ in 0..p.frames() {
        match block_on(p.next_async(budget)) {
            Ok(f) => d.frame(Character::A, f.t, f.a),
            Err(_) => return false,
        }
    }
    d.finish() == case.digest
}

#[entry]
fn main() -> ! {
    // UNALIGN_TRP clear (docs/GUIDE.md, "Unaligned loads").
    interaug_firmware::board::init();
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
        if model.check_playback().is_err() {
            failed = true;
        }
        for (i, case) in cases.iter().flatten().enumerate() {
            let mut d = Digest::new();
            let ran = golden::run(&model, ws, &case, &mut d).is_ok();
            if !ran || d.finish() != case.digest {
                failed = true;
            }
            // The step API, one slice per call (a budget the optimiser
            // cannot see).
            let mut d = Digest::new();
            let budget = core::hint::black_box(i as u32 % 2);
            let same_b = golden::play(&model, ws, &case, budget, &mut d);
            if same_b != Ok(true) || d.finish() != case.digest {
                failed = true;
            }
        }
        // The async form, on a minimal executor.
        let generate = cases
            .iter()
            .flatten()
            .find(|c| c.task == golden::Task::Generate);
        if let Some(case) = generate {
            if !play_async(&model, ws, &case) {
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
