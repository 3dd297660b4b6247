//! The `async` step API on embassy's own executor (`embassy-executor`,
//! its std platform with the thread-mode executor), beside a second task
//! that stands for the rest of a firmware.
//!
//! The runtime depends on no executor: `start_async` / `next_async` yield
//! through a future that wakes its own task. This test shows that embassy
//! schedules it as intended:
//! - the playback task's output equals the whole-clip retargeting's (B's
//!   frames, A's frames, and the digest fed in the whole-clip order);
//! - the other task runs between the playback's slices, during the
//!   start-up and within single frames (so a slice budget really hands the
//!   core back), and the run ends by itself.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::Path;
use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};
use std::sync::mpsc;

use interaug_exporter::files::{Calibration, ModelDir, CALIBRATION_FILE};
use interaug_exporter::host::{self, HostModel, HostWorkspace};
use interaug_exporter::quant::{self, folded::Folded, Policy};
use interaug_runtime::digest::Digest;
use interaug_runtime::{Character, FrameSink, Latents, Playback};
use interaug_tests::fixtures_dir;

/// Frames of both characters and the digest, in the sink's call order.
#[derive(Default, Debug, PartialEq)]
struct Rec {
    b: Vec<(u32, Vec<i16>)>,
    a: Vec<(u32, Vec<i16>)>,
    digest: Digest,
}

impl FrameSink for Rec {
    fn frame(&mut self, who: Character, t: u32, f: &[i16]) {
        match who {
            Character::A => self.a.push((t, f.to_vec())),
            Character::B => self.b.push((t, f.to_vec())),
        }
        self.digest.frame(who, t, f);
    }
    fn bone_scales(&mut self, b_s: &[i16], frac: u8) {
        self.digest.bone_scales(b_s, frac);
    }
    fn condition(&mut self, c_b: &[i16], frac: u8) {
        self.digest.condition(c_b, frac);
    }
}

/// What the playback task reports: the start-up sink's record, `next`'s
/// frames, and how often the other task ran during the start-up and at
/// most within one frame.
struct Report {
    start: Rec,
    a: Vec<(u32, Vec<i16>)>,
    b: Vec<(u32, Vec<i16>)>,
    others_during_start: u32,
    max_others_within_frame: u32,
}

/// Times the other task has run.
static OTHER_RUNS: AtomicU32 = AtomicU32::new(0);
/// Set by the playback task when it has sent its report.
static DONE: AtomicBool = AtomicBool::new(false);

/// Slice budget in work units (about one Cortex-M4 instruction each).
const BUDGET: u32 = 200_000;

#[embassy_executor::task]
async fn playback(
    mut pb: Playback<'static, { host::HOST_I16 }, { host::HOST_I32 }>,
    out: mpsc::Sender<Report>,
) {
    let mut start = Rec::default();
    let before = OTHER_RUNS.load(Ordering::Relaxed);
    pb.start_async(BUDGET, &mut start).await;
    let others_during_start = OTHER_RUNS.load(Ordering::Relaxed) - before;
    let (mut a, mut b) = (Vec::new(), Vec::new());
    let mut max_others_within_frame = 0;
    loop {
        let before = OTHER_RUNS.load(Ordering::Relaxed);
        match pb.next_async(BUDGET).await {
            Ok(f) => {
                a.push((f.t, f.a.to_vec()));
                b.push((f.t, f.b.to_vec()));
            }
            Err(_) => break,
        }
        let others = OTHER_RUNS.load(Ordering::Relaxed) - before;
        max_others_within_frame = max_others_within_frame.max(others);
    }
    out.send(Report {
        start,
        a,
        b,
        others_during_start,
        max_others_within_frame,
    })
    .unwrap();
    DONE.store(true, Ordering::Release);
}

/// The rest of the firmware: counts its turns and yields, until the
/// playback is done.
#[embassy_executor::task]
async fn other() {
    while !DONE.load(Ordering::Acquire) {
        OTHER_RUNS.fetch_add(1, Ordering::Relaxed);
        interaug_runtime::playback::yield_now().await;
    }
}

fn small_blob() -> Vec<u8> {
    let path = fixtures_dir().join("cmu25-small");
    let dir = ModelDir::load(&path).unwrap_or_else(|e| panic!("{e}"));
    let mut cal = Calibration::load(&path.join(CALIBRATION_FILE), &dir.config, &dir.templates)
        .unwrap_or_else(|e| panic!("{e}"));
    cal.cases.truncate(4);
    let folded = Folded::new(&dir.config, &dir.weights);
    let ranges = quant::calibrate(&dir, &folded, &cal, |_, _| {});
    quant::quantize(&dir, &folded, ranges, &Policy::default_int16())
        .and_then(|q| q.to_blob())
        .unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn async_playback_runs_on_embassy_executor_beside_another_task() {
    // The executor, the blob, the model and the workspace live as long as
    // the tasks (embassy's tasks take 'static arguments): leaked, once, in
    // this test process.
    let blob: &'static [u8] = Box::leak(small_blob().into_boxed_slice());
    let model: &'static HostModel<'static> = Box::leak(Box::new(
        host::load(blob, Path::new("cmu25-small")).unwrap(),
    ));
    let template = host::template_index(model, "stumble").unwrap();
    // B's bones 1 % … 24 % longer, one scale each (Q12).
    let frac = 12;
    let joints = model.config().joints as usize;
    let b_s: Vec<i16> = (1..joints)
        .map(|j| host::to_fixed(1.0 + 0.01 * j as f32, frac))
        .collect();

    let mut ws = host::workspace();
    let mut whole = Rec::default();
    model
        .retarget(&mut ws, template, &b_s, frac, Latents::Zero, &mut whole)
        .unwrap();

    let ws2: &'static mut HostWorkspace = Box::leak(host::workspace());
    let pb = Playback::retarget(model, ws2, template, &b_s, frac, Latents::Zero).unwrap();
    let (tx, rx) = mpsc::channel();
    let executor = Box::leak(Box::new(embassy_executor::Executor::new()));
    executor.run_until(
        |spawner| {
            spawner.spawn(other().unwrap());
            spawner.spawn(playback(pb, tx).unwrap());
        },
        || DONE.load(Ordering::Acquire),
    );
    let r = rx.try_recv().expect("the playback task sent its report");

    // Same outputs as the whole-clip call.
    assert_eq!(r.start.b, whole.b, "start-up: B's first pass");
    assert_eq!(r.b, whole.b, "next: B's second pass");
    assert_eq!(r.a, whole.a, "next: A's frames");
    let mut d = r.start.digest;
    for (t, f) in &r.a {
        d.frame(Character::A, *t, f);
    }
    assert_eq!(d, whole.digest);

    // The other task ran while the playback worked: during the start-up
    // (one rollout and the encoder: many slices of BUDGET) and within a
    // frame (a frame of cmu25-small is about 3.3 M units, so several).
    assert!(
        r.others_during_start >= 10,
        "other task ran {} times during the start-up",
        r.others_during_start
    );
    assert!(
        r.max_others_within_frame >= 2,
        "other task ran at most {} times within a frame",
        r.max_others_within_frame
    );
}
