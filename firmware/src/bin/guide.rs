//! The code of `docs/GUIDE.md`, "On a microcontroller", as one firmware:
//! every ```` ```rust ```` block of that section is a region of this file
//! (between `// guide: <name>` and `// guide: end`), which
//! `firmware/guide-snippets.py` checks line by line, so a snippet that
//! stops compiling or drifts from this file fails `firmware/run.sh build`.
//! Run on the M4 (`run.sh` step `guide`), it retargets one template with
//! the whole-clip call, with `Playback::next`, with `poll_next` on a
//! budget and with `next_async`, and checks that the four give A the same
//! frames. Exit 0 when they do, 1 when not, 2 when the blob is rejected.
#![no_std]
#![no_main]

use core::future::Future;
use core::task::Poll;

use cortex_m_rt::entry;
use embedded_hal::delay::DelayNs;
use interaug_firmware::board::{exit, SysTickDelay};
use interaug_runtime::digest::Digest;
use interaug_runtime::error::Error;
use interaug_runtime::{Character, FrameSink};

// guide: statics
use interaug_runtime::{Model, Workspace};

// `interaug inspect <blob> --json`: workspace_i16_words and
// workspace_i32_words (here cmu25-small's, blob format version 4); take the
// largest if several blobs must fit one build. Too small a value is
// `Error::Capacity { needed, .. }` at load time, never a fault later.
const N16: usize = 21_038;
const N32: usize = 400;

// The blob `interaug export` wrote (this repository: firmware/golden/).
static BLOB: &[u8] = include_bytes!("../../golden/cmu25-small.postcard");
static mut WORKSPACE: Workspace<N16, N32> = Workspace::new();
// guide: end

mod sized {
    // guide: sizes
    use interaug_runtime::format::Sizes;
    use interaug_runtime::Workspace;

    // J, d_h, d_z, d_c, k_t, encoder blocks: config.json's joints, hidden,
    // skeleton_latent, condition, temporal_kernel and len(strides).
    const SIZES: Sizes = Sizes::new(25, 64, 64, 16, 5, 5); // = Sizes::CMU25_SMALL

    // playback_*: enough for the whole-clip tasks and for `Playback` (below).
    static mut WORKSPACE: Workspace<{ SIZES.playback_i16() }, { SIZES.playback_i32() }> =
        Workspace::new();
    // guide: end

    /// The two ways of sizing agree for this model.
    pub const AGREE: bool =
        SIZES.playback_i16() == super::N16 && SIZES.playback_i32() == super::N32;
    // The static is only shown, not used.
    pub fn touch() -> usize {
        // SAFETY: only its address is taken.
        core::mem::size_of_val(unsafe { &*core::ptr::addr_of!(WORKSPACE) })
    }
}

/// What the guide's snippets drive: here, a digest of A's frames.
struct Actuators {
    a: Digest,
}

impl Actuators {
    fn set_pose(&mut self, t: u32, frame: &[i16]) {
        self.a.frame(Character::A, t, frame);
    }
}

fn fault(_e: Error) -> ! {
    exit(2)
}

fn wait_for_tick() {}

// guide: load
fn load() -> Model<'static, N16, N32> {
    match Model::<N16, N32>::from_blob(BLOB) {
        Ok(m) => m,
        Err(e) => {
            // Keep the previous blob or a safe pose; report `e` (Display, and
            // defmt::Format with the `defmt` feature).
            fault(e)
        }
    }
}
// guide: end

fn whole_clip(
    model: &Model<'static, N16, N32>,
    ws: &mut Workspace<N16, N32>,
    delay: &mut impl DelayNs,
    actuators: &mut Actuators,
) -> bool {
    // guide: retarget
    use interaug_runtime::pacing::{period_ns_for_fps, Paced};
    use interaug_runtime::{Character, Latents, TaskError};

    let Some(template) = model.template_index("highfive") else {
        return false;
    };
    let b_s = [4915i16; 24]; // B scaled by 1.2, Q3.12
    let period_ns = period_ns_for_fps(model.config().fps).unwrap_or(33_333_333);
    let mut send = |who: Character, t: u32, frame: &[i16]| {
        if who == Character::A {
            actuators.set_pose(t, frame); // frame[3 * j + k] / 2^pos_frac metres
        }
    };
    let mut paced = Paced::new(&mut send, delay, period_ns);
    match model.retarget(ws, template, &b_s, 12, Latents::Zero, &mut paced) {
        Ok(()) => true,
        Err(TaskError::NoTemplate { .. }) => false, // index ≥ count
        Err(TaskError::BoneScales { .. }) => false, // b_s.len() != J − 1
        Err(_) => false,                            // TaskError is #[non_exhaustive]
    }
    // guide: end
}

fn stepped(
    model: &Model<'static, N16, N32>,
    ws: &mut Workspace<N16, N32>,
    actuators: &mut Actuators,
) -> Result<(), interaug_runtime::TaskError> {
    let template = model.template_index("highfive").unwrap_or(0);
    let b_s = [4915i16; 24];
    // guide: playback
    use interaug_runtime::{Discard, Latents, Playback};

    let mut pb = Playback::retarget(model, ws, template, &b_s, 12, Latents::Zero)?;
    // Start-up: B's whole G-GRU1 rollout through the condition encoder (c_B is
    // a mean over B's motion), so before the first frame, once.
    pb.start(&mut Discard);
    while !pb.is_finished() {
        let f = pb.next()?; // f.t, f.b (B's frame t), f.a (A's frame t)
        actuators.set_pose(f.t, f.a); // J·3 i16 at model.pos_frac(), as a sink's frame
        wait_for_tick();
    }
    // guide: end
    Ok(())
}

fn budgeted(
    model: &Model<'static, N16, N32>,
    ws: &mut Workspace<N16, N32>,
    actuators: &mut Actuators,
) -> Result<(), interaug_runtime::TaskError> {
    use interaug_runtime::{Discard, Latents, Playback};
    let template = model.template_index("highfive").unwrap_or(0);
    let b_s = [4915i16; 24];
    let mut pb = Playback::retarget(model, ws, template, &b_s, 12, Latents::Zero)?;
    loop {
        // guide: budget
        const BUDGET: u32 = 500_000; // work units ≈ Cortex-M4 instructions

        // In the control loop's spare time, once per tick:
        if !pb.is_started() {
            let _ = pb.poll_start(BUDGET, &mut Discard);
        } else if !pb.is_finished() {
            if let Poll::Ready(f) = pb.poll_next(BUDGET)? {
                actuators.set_pose(f.t, f.a);
            }
        }
        // guide: end
        if pb.is_finished() {
            return Ok(());
        }
        wait_for_tick();
    }
}

// guide: async
use interaug_runtime::{Discard, Playback};

/// A's frames to `send`, one per `tick().await` (an embassy `Ticker::next`,
/// an RTIC monotonic delay), yielding to the executor between slices.
async fn motion<T: Future<Output = ()>>(
    mut pb: Playback<'_, N16, N32>,
    mut tick: impl FnMut() -> T,
    mut send: impl FnMut(u32, &[i16]),
) {
    pb.start_async(500_000, &mut Discard).await;
    while let Ok(f) = pb.next_async(500_000).await {
        send(f.t, f.a);
        tick().await;
    }
}
// guide: end

/// Polls `f` to completion with a no-op waker (the host tests' executor).
fn block_on<F: Future>(f: F) -> F::Output {
    let mut f = core::pin::pin!(f);
    let mut cx = core::task::Context::from_waker(core::task::Waker::noop());
    loop {
        if let Poll::Ready(v) = f.as_mut().poll(&mut cx) {
            return v;
        }
    }
}

#[entry]
fn main() -> ! {
    interaug_firmware::board::init();
    let Some(p) = cortex_m::Peripherals::take() else {
        exit(2)
    };
    // A 1 kHz clock for the delay: each frame period is a tick or two, the
    // run is about the calls, not the pacing.
    let mut delay = SysTickDelay::new(p.SYST, 1_000);
    // SAFETY: the only reference to the workspace, taken once here.
    let ws = unsafe { &mut *core::ptr::addr_of_mut!(WORKSPACE) };
    let model = load();
    let digests = [
        {
            let mut a = Actuators { a: Digest::new() };
            whole_clip(&model, ws, &mut delay, &mut a).then_some(a.a)
        },
        {
            let mut a = Actuators { a: Digest::new() };
            stepped(&model, ws, &mut a).ok().map(|()| a.a)
        },
        {
            let mut a = Actuators { a: Digest::new() };
            budgeted(&model, ws, &mut a).ok().map(|()| a.a)
        },
        {
            let mut a = Actuators { a: Digest::new() };
            let template = model.template_index("highfive").unwrap_or(0);
            let b_s = [4915i16; 24];
            let latents = interaug_runtime::Latents::Zero;
            match Playback::retarget(&model, ws, template, &b_s, 12, latents) {
                Ok(pb) => {
                    block_on(motion(pb, || async {}, |t, f| a.set_pose(t, f)));
                    Some(a.a)
                }
                Err(_) => None,
            }
        },
    ];
    let first = digests[0];
    let same = first.is_some_and(|d| d.frames_a() > 0) && digests.iter().all(|d| *d == first);
    defmt::info!(
        "guide: whole-clip, next, poll_next and next_async give A the same frames: {=bool}; the two sizings agree: {=bool} ({=usize} bytes)",
        same,
        sized::AGREE,
        sized::touch()
    );
    exit(if same && sized::AGREE { 0 } else { 1 })
}
