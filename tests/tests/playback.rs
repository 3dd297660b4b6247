//! The step API (`interaug_runtime::Playback`) against the whole-clip
//! tasks on both shipped models, and the compile-time workspace sizes.
//!
//! - Every task (generation, retargeting, adaptation) on every template,
//!   with zero, seeded and given latents, uniform and per-bone scales:
//!   the same `B_s`, `c_B`, B frames (of the start-up's first pass and of
//!   `next`'s second) and A frames as `Model::generate/retarget/adapt`, and
//!   the same `Digest` when the start-up sink and `next`'s A frames are fed
//!   in the whole-clip order.
//! - Run whole (`start`/`next`), in slices of a tiny budget (one slice per
//!   call), of a large budget, and through the `async` API on a hand-rolled
//!   `block_on` with a no-op waker.
//! - Bad inputs: wrong `B_s` length, template index, an empty B motion,
//!   `next` before `start` and after the end.
//! - `Sizes::CMU25_SMALL` / `CMU25_PAPER` and the free `const fn`s equal
//!   the blobs' sizes, and a `Workspace` sized with them loads the blob
//!   (one word less is `Error::Capacity`).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::future::Future;
use std::path::Path;
use std::pin::pin;
use std::sync::OnceLock;
use std::task::{Context, Poll, Waker};

use interaug_exporter::files::{Calibration, ModelDir, CALIBRATION_FILE};
use interaug_exporter::host::{self, HostModel};
use interaug_exporter::quant::{self, folded::Folded, Policy};
use interaug_runtime::digest::Digest;
use interaug_runtime::error::{Capacity, Error};
use interaug_runtime::format::{self, read_i16, Sizes};
use interaug_runtime::{
    Character, Discard, FrameSink, FrameSource, Latents, Model, Playback, TaskError, Workspace,
};
use interaug_tests::fixtures_dir;

/// The blobs of both shipped models (calibrated on a few cases, the
/// default int16 groups: the sizes and the code paths are what matter
/// here), and cmu25-small all int8 (other kernel paths).
struct Blobs {
    small: Vec<u8>,
    small_int8: Vec<u8>,
    paper: Option<Vec<u8>>,
}

fn blobs() -> &'static Blobs {
    static CELL: OnceLock<Blobs> = OnceLock::new();
    CELL.get_or_init(|| {
        let root = fixtures_dir();
        let paper_dir = root.join("cmu25-paper");
        Blobs {
            small: export(&root.join("cmu25-small"), &Policy::default_int16()),
            small_int8: export(&root.join("cmu25-small"), &Policy::all_int8()),
            paper: paper_dir
                .join(CALIBRATION_FILE)
                .is_file()
                .then(|| export(&paper_dir, &Policy::default_int16())),
        }
    })
}

fn export(path: &Path, policy: &Policy) -> Vec<u8> {
    let dir = ModelDir::load(path).unwrap_or_else(|e| panic!("{e}"));
    let mut cal = Calibration::load(&path.join(CALIBRATION_FILE), &dir.config, &dir.templates)
        .unwrap_or_else(|e| panic!("{e}"));
    cal.cases.truncate(4);
    let folded = Folded::new(&dir.config, &dir.weights);
    let ranges = quant::calibrate(&dir, &folded, &cal, |_, _| {});
    quant::quantize(&dir, &folded, ranges, policy)
        .and_then(|q| q.to_blob())
        .unwrap_or_else(|e| panic!("{e}"))
}

/// Everything a task emits, in the order of the sink's calls.
#[derive(Default, Debug, PartialEq)]
struct Rec {
    b_s: Option<(Vec<i16>, u8)>,
    c_b: Option<(Vec<i16>, u8)>,
    b: Vec<(u32, Vec<i16>)>,
    a: Vec<(u32, Vec<i16>)>,
    /// `encoded(t)` calls.
    encoded: Vec<u32>,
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
        self.b_s = Some((b_s.to_vec(), frac));
        self.digest.bone_scales(b_s, frac);
    }
    fn condition(&mut self, c_b: &[i16], frac: u8) {
        self.c_b = Some((c_b.to_vec(), frac));
        self.digest.condition(c_b, frac);
    }
    fn encoded(&mut self, t: u32) {
        self.encoded.push(t);
    }
}

/// B's motion for adaptation: a template's B frames (the first `frames`),
/// each position moved by `shift` LSB.
#[derive(Clone, Copy)]
struct Motion<'a> {
    q: &'a [u8],
    frames: u32,
    shift: i16,
}

impl FrameSource for Motion<'_> {
    fn frames(&self) -> u32 {
        self.frames
    }
    fn read(&mut self, t: u32, out: &mut [i16]) {
        let n = out.len();
        for (i, v) in out.iter_mut().enumerate() {
            *v = read_i16(self.q, t as usize * n + i).saturating_add(self.shift);
        }
    }
}

#[derive(Clone, Copy, Debug)]
enum Task<'l> {
    Generate,
    Retarget(&'l [i16], u8),
    /// The B frames of template `.0`, `.1` of them, shifted by `.2`.
    Adapt(usize, u32, i16),
}

/// How the playback is driven.
#[derive(Clone, Copy, Debug)]
enum Drive {
    /// `start` and `next`.
    Whole,
    /// `poll_start` / `poll_next` with this budget until ready.
    Sliced(u32),
    /// `start_async` / `next_async` with this budget, on `block_on`.
    Async(u32),
}

/// Polls `f` to completion with a no-op waker; returns its output and how
/// many polls it took.
fn block_on<F: Future>(f: F) -> (F::Output, u32) {
    let mut f = pin!(f);
    let mut cx = Context::from_waker(Waker::noop());
    let mut polls = 0;
    loop {
        polls += 1;
        if let Poll::Ready(v) = f.as_mut().poll(&mut cx) {
            return (v, polls);
        }
    }
}

/// What a playback gave: the start-up sink's record, then B's and A's
/// frames of `next`, `B_s`/`c_B` as the accessors give them, and the
/// calls (polls) it took for start-up and per frame.
struct Played {
    start: Rec,
    b: Vec<(u32, Vec<i16>)>,
    a: Vec<(u32, Vec<i16>)>,
    b_s: Option<(Vec<i16>, u8)>,
    c_b: Option<(Vec<i16>, u8)>,
    start_calls: u32,
    max_frame_calls: u32,
}

fn play<const N16: usize, const N32: usize, S: FrameSource>(
    mut p: Playback<'_, N16, N32, S>,
    drive: Drive,
) -> Played {
    assert_eq!(p.next().err(), Some(TaskError::NotStarted));
    let mut start = Rec::default();
    let start_calls = match drive {
        Drive::Whole => {
            p.start(&mut start);
            1
        }
        Drive::Sliced(budget) => {
            let mut n = 1;
            let cap = budget.max(p.max_slice_units());
            while p.poll_start(budget, &mut start).is_pending() {
                assert!(p.last_units() <= cap);
                assert_eq!(p.poll_next(budget).err(), Some(TaskError::NotStarted));
                n += 1;
            }
            assert!(p.last_units() <= cap);
            n
        }
        Drive::Async(budget) => block_on(p.start_async(budget, &mut start)).1,
    };
    assert!(p.is_started());
    let b_s = p.bone_scales().map(|(v, f)| (v.to_vec(), f));
    let c_b = p.condition().map(|(v, f)| (v.to_vec(), f));
    let (mut b, mut a) = (Vec::new(), Vec::new());
    let mut max_frame_calls = 0;
    for t in 0..p.frames() {
        assert_eq!(p.position(), t);
        let mut calls = 1;
        let mut keep = |f: interaug_runtime::Frame<'_>| {
            assert_eq!(f.t, t);
            if !f.b.is_empty() {
                b.push((f.t, f.b.to_vec()));
            }
            if !f.a.is_empty() {
                a.push((f.t, f.a.to_vec()));
            }
        };
        match drive {
            Drive::Whole => keep(p.next().unwrap()),
            Drive::Sliced(budget) => loop {
                let cap = budget.max(p.max_slice_units());
                let ready = match p.poll_next(budget).unwrap() {
                    Poll::Ready(f) => {
                        keep(f);
                        true
                    }
                    Poll::Pending => false,
                };
                assert!(p.last_units() <= cap);
                if ready {
                    break;
                }
                calls += 1;
            },
            Drive::Async(budget) => {
                let (f, polls) = block_on(p.next_async(budget));
                keep(f.unwrap());
                calls = polls;
            }
        }
        max_frame_calls = max_frame_calls.max(calls);
    }
    assert!(p.is_finished());
    let frames = p.frames();
    assert_eq!(p.next().err(), Some(TaskError::Finished { frames }));
    assert_eq!(p.poll_next(0).err(), Some(TaskError::Finished { frames }));
    Played {
        start,
        b,
        a,
        b_s,
        c_b,
        start_calls,
        max_frame_calls,
    }
}

/// Runs `task` whole-clip and as a playback driven by `drive`, and checks
/// that they agree in every output.
fn check(
    model: &HostModel<'_>,
    template: usize,
    task: Task<'_>,
    latents: Latents<'_>,
    drive: Drive,
) {
    let what = format!("template {template}, {task:?}, {latents:?}, {drive:?}");
    let mut ws = host::workspace();
    let mut whole = Rec::default();
    let tpl = *model.template(template).unwrap();
    let motion = |src: usize, frames: u32, shift: i16| {
        let q = model.template(src).unwrap().q_b;
        Motion {
            q,
            frames: frames.min(model.template(src).unwrap().frames),
            shift,
        }
    };
    match task {
        Task::Generate => model.generate(&mut ws, template, latents, &mut whole),
        Task::Retarget(b_s, frac) => {
            model.retarget(&mut ws, template, b_s, frac, latents, &mut whole)
        }
        Task::Adapt(src, n, shift) => model.adapt(
            &mut ws,
            template,
            &mut motion(src, n, shift),
            latents,
            &mut whole,
        ),
    }
    .unwrap();
    let mut ws2 = host::workspace();
    let played = match task {
        Task::Generate => play(
            Playback::generate(model, &mut ws2, template, latents).unwrap(),
            drive,
        ),
        Task::Retarget(b_s, frac) => play(
            Playback::retarget(model, &mut ws2, template, b_s, frac, latents).unwrap(),
            drive,
        ),
        Task::Adapt(src, n, shift) => {
            let m = motion(src, n, shift);
            let p = Playback::adapt(model, &mut ws2, template, m, latents).unwrap();
            assert_eq!(p.frames_b(), m.frames);
            assert_eq!(p.frames(), m.frames.max(tpl.frames));
            play(p, drive)
        }
    };
    // The start-up sink saw what the whole-clip sink saw before A's frames.
    assert!(played.start.a.is_empty(), "{what}");
    assert_eq!(played.start.b_s, whole.b_s, "{what}");
    assert_eq!(played.start.b, whole.b, "{what}: first pass");
    assert_eq!(played.start.encoded, whole.encoded, "{what}");
    assert_eq!(played.start.c_b, whole.c_b, "{what}");
    // next: B again, and A; the accessors.
    assert_eq!(played.b, whole.b, "{what}: second pass");
    assert_eq!(played.a, whole.a, "{what}");
    assert_eq!(played.a.len(), tpl.frames as usize, "{what}");
    assert_eq!(played.b_s, whole.b_s, "{what}");
    assert_eq!(played.c_b, whole.c_b, "{what}");
    // The digest, fed in the whole-clip order: the start-up sink, then A.
    let mut d = played.start.digest;
    for (t, f) in &played.a {
        d.frame(Character::A, *t, f);
    }
    assert_eq!(d, whole.digest, "{what}");
    match drive {
        Drive::Whole => assert_eq!((played.start_calls, played.max_frame_calls), (1, 1)),
        Drive::Sliced(0) | Drive::Async(0) => {
            // One slice per call: many calls for the start-up and per frame.
            let floor = match task {
                // A slice per given frame, then the flush and the latents.
                Task::Adapt(..) => played.start.b.len() as u32 + 10,
                // More than three slices per G-GRU1 step.
                _ => 3 * tpl.frames,
            };
            assert!(played.start_calls > floor, "{what}: {}", played.start_calls);
            assert!(played.max_frame_calls > 8, "{what}");
        }
        Drive::Sliced(b) | Drive::Async(b) if b >= 1 << 30 => {
            assert_eq!(
                (played.start_calls, played.max_frame_calls),
                (1, 1),
                "{what}"
            )
        }
        _ => {}
    }
}

/// B_s of `model` at scale `s` for every bone, and one with two bones
/// changed, in Q3.12.
fn scales(model: &HostModel<'_>) -> (Vec<i16>, Vec<i16>) {
    let bones = model.sizes().joints - 1;
    let uniform = vec![host::to_fixed(1.2, 12); bones];
    let mut single = vec![host::to_fixed(1.0, 12); bones];
    single[bones / 2] = host::to_fixed(0.8, 12);
    single[bones - 1] = host::to_fixed(1.3, 12);
    (uniform, single)
}

/// Given latents: a pattern, not the sampler's.
fn given(model: &HostModel<'_>) -> (Vec<i16>, Vec<i16>, Vec<i16>) {
    let s = model.sizes();
    let pat = |n: usize, k: i32| -> Vec<i16> {
        (0..n)
            .map(|i| (((i as i32 * 37 + k) % 801) - 400) as i16 * 7)
            .collect()
    };
    (
        pat(s.skeleton_latent, 1),
        pat(s.joints * s.hidden, 2),
        pat(s.joints * s.hidden, 3),
    )
}

fn all_tasks(blob: &[u8], templates: &[usize], drives: &[Drive]) {
    let model = host::load(blob, Path::new("blob")).unwrap();
    let (uniform, single) = scales(&model);
    let (z_s, z_b, z_a) = given(&model);
    let giv = Latents::Given {
        z_s: &z_s,
        z_b: &z_b,
        z_a: &z_a,
    };
    let n_tpl = model.tensors().templates.len();
    let mut k = 0;
    let mut drive = || {
        k += 1;
        drives[k % drives.len()]
    };
    for &t in templates {
        let other = (t + 1) % n_tpl;
        let len = model.template(t).unwrap().frames;
        let cases: [(Task<'_>, Latents<'_>); 9] = [
            (Task::Generate, Latents::Zero),
            (Task::Generate, Latents::Seeded(7 + t as u64)),
            (Task::Generate, giv),
            (Task::Retarget(&uniform, 12), Latents::Zero),
            (Task::Retarget(&single, 12), Latents::Seeded(3)),
            (Task::Retarget(&uniform, 12), giv),
            (Task::Adapt(t, u32::MAX, 40), Latents::Zero),
            // A B motion shorter than the template, then a longer one.
            (Task::Adapt(other, len / 2, -25), Latents::Seeded(11)),
            (Task::Adapt(other, u32::MAX, 0), giv),
        ];
        for (task, latents) in cases {
            check(&model, t, task, latents, drive());
        }
    }
}

const DRIVES: [Drive; 5] = [
    Drive::Whole,
    Drive::Sliced(0),
    Drive::Sliced(1_000_000),
    Drive::Async(0),
    Drive::Async(u32::MAX),
];

#[test]
fn playback_equals_whole_clip_small() {
    let b = blobs();
    all_tasks(&b.small, &[0, 1, 2, 3], &DRIVES);
}

#[test]
fn playback_equals_whole_clip_small_int8() {
    all_tasks(&blobs().small_int8, &[1, 3], &DRIVES);
}

#[test]
fn playback_equals_whole_clip_paper() {
    let Some(paper) = &blobs().paper else {
        eprintln!("cmu25-paper has no calibration file: skipped");
        return;
    };
    // The two shortest templates (each case runs the clip about 2.5 times).
    let model = host::load(paper, Path::new("paper")).unwrap();
    let mut order: Vec<usize> = (0..model.tensors().templates.len()).collect();
    order.sort_by_key(|&i| model.template(i).unwrap().frames);
    all_tasks(paper, &order[..2], &DRIVES);
}

#[test]
fn bad_inputs_are_errors() {
    let model = host::load(&blobs().small, Path::new("small")).unwrap();
    let n = model.tensors().templates.len() as u32;
    let bones = model.sizes().joints as u32 - 1;
    let mut ws = host::workspace();
    let b_s = vec![4096i16; bones as usize + 1];
    assert_eq!(
        Playback::retarget(&model, &mut ws, 0, &b_s, 12, Latents::Zero).err(),
        Some(TaskError::BoneScales {
            expected: bones,
            got: bones + 1
        })
    );
    assert_eq!(
        Playback::retarget(&model, &mut ws, 0, &b_s[..3], 12, Latents::Zero).err(),
        Some(TaskError::BoneScales {
            expected: bones,
            got: 3
        })
    );
    assert_eq!(
        Playback::retarget(&model, &mut ws, n as usize, &b_s[..3], 12, Latents::Zero).err(),
        Some(TaskError::NoTemplate { index: n, count: n })
    );
    assert_eq!(
        Playback::generate(&model, &mut ws, 99, Latents::Zero).err(),
        Some(TaskError::NoTemplate {
            index: 99,
            count: n
        })
    );
    let empty = Motion {
        q: &[],
        frames: 0,
        shift: 0,
    };
    assert_eq!(
        Playback::adapt(&model, &mut ws, 0, empty, Latents::Zero).err(),
        Some(TaskError::NoFrames)
    );
    assert_eq!(
        Playback::adapt(&model, &mut ws, 17, empty, Latents::Zero).err(),
        Some(TaskError::NoTemplate {
            index: 17,
            count: n
        })
    );
    // next before start, before the start-up is complete, after the end.
    let mut p = Playback::generate(&model, &mut ws, 0, Latents::Seeded(1)).unwrap();
    assert_eq!(p.next().err(), Some(TaskError::NotStarted));
    assert!(p.poll_start(0, &mut Discard).is_pending());
    assert_eq!(p.next().err(), Some(TaskError::NotStarted));
    assert_eq!(p.poll_next(u32::MAX).err(), Some(TaskError::NotStarted));
    p.start(&mut Discard);
    assert!(p.poll_start(0, &mut Discard).is_ready());
    let frames = p.frames();
    for _ in 0..frames {
        p.next().unwrap();
    }
    assert_eq!(p.next().err(), Some(TaskError::Finished { frames }));
    assert_eq!(
        block_on(p.next_async(0)).0.err(),
        Some(TaskError::Finished { frames })
    );
    // The errors print.
    assert_eq!(
        TaskError::Finished { frames: 3 }.to_string(),
        "the playback is over: all 3 frames were returned"
    );
    assert!(TaskError::NotStarted.to_string().contains("start"));
}

#[test]
fn compile_time_sizes_match_the_blobs() {
    let b = blobs();
    let mut checked = vec![
        (&b.small, Sizes::CMU25_SMALL),
        (&b.small_int8, Sizes::CMU25_SMALL),
    ];
    if let Some(p) = &b.paper {
        checked.push((p, Sizes::CMU25_PAPER));
    }
    for (blob, sizes) in checked {
        let (config, _) = format::parse(blob).unwrap();
        let s = Sizes::of(&config);
        assert_eq!(s, sizes);
        let (j, h, z, c, k, n) = (
            s.joints,
            s.hidden,
            s.skeleton_latent,
            s.condition,
            s.kernel,
            s.blocks,
        );
        assert_eq!(format::workspace_i16(j, h, z, c, k, n), s.workspace_i16());
        assert_eq!(format::workspace_i32(j, c), s.workspace_i32());
        assert_eq!(format::playback_i16(j, h, z, c, k, n), s.playback_i16());
        assert_eq!(format::playback_i32(j, c), s.playback_i32());
        assert_eq!(config.workspace_bytes as usize, s.workspace_bytes());
        // Both shipped models: the playback fits in the whole-clip workspace.
        assert_eq!(s.playback_i16(), s.workspace_i16());
        assert_eq!(s.playback_i32(), s.workspace_i32());
    }
    // The figures the docs quote.
    assert_eq!(
        (
            Sizes::CMU25_SMALL.workspace_i16(),
            Sizes::CMU25_SMALL.workspace_i32()
        ),
        (21_038, 400)
    );
    assert_eq!(
        (
            Sizes::CMU25_PAPER.workspace_i16(),
            Sizes::CMU25_PAPER.workspace_i32()
        ),
        (30_942, 400)
    );
}

/// `cmu25-small` in a workspace sized by the const fns, as a firmware
/// would declare it.
const SMALL16: usize = Sizes::CMU25_SMALL.playback_i16();
const SMALL32: usize = Sizes::CMU25_SMALL.playback_i32();
const PAPER16: usize = format::playback_i16(25, 256, 256, 16, 5, 5);
const PAPER32: usize = format::playback_i32(25, 16);

#[test]
fn a_workspace_sized_at_compile_time_runs_the_model() {
    let b = blobs();
    let model = Model::<SMALL16, SMALL32>::from_blob(&b.small).unwrap();
    model.check_playback().unwrap();
    let mut ws = Box::new(Workspace::<SMALL16, SMALL32>::new());
    let mut p = Playback::retarget(&model, &mut ws, 0, &[4506; 24], 12, Latents::Zero).unwrap();
    p.start(&mut Discard);
    p.next().unwrap();
    // One word less of either kind: refused at load time.
    assert_eq!(
        Model::<{ SMALL16 - 1 }, SMALL32>::from_blob(&b.small).err(),
        Some(Error::Capacity {
            what: Capacity::WorkspaceI16,
            needed: SMALL16 as u32,
            capacity: SMALL16 as u32 - 1
        })
    );
    assert_eq!(
        Model::<SMALL16, { SMALL32 - 1 }>::from_blob(&b.small).err(),
        Some(Error::Capacity {
            what: Capacity::WorkspaceI32,
            needed: SMALL32 as u32,
            capacity: SMALL32 as u32 - 1
        })
    );
    if let Some(paper) = &b.paper {
        let model = Model::<PAPER16, PAPER32>::from_blob(paper).unwrap();
        model.check_playback().unwrap();
        assert!(Model::<{ PAPER16 - 1 }, PAPER32>::from_blob(paper).is_err());
        // The small model fits the paper model's workspace too.
        assert!(Model::<PAPER16, PAPER32>::from_blob(&b.small).is_ok());
    }
}

/// Host timings for BENCHMARKS.md (not a check; `--ignored --nocapture`):
/// per model, a seeded generation on the shortest template through
/// `poll_start`/`poll_next` with budgets 0 (one slice per call), 1 M and
/// unbounded, every call timed with `Instant`; prints the start-up, the
/// frames and the calls' median, 99th percentile and largest times.
/// Repeats `ROUNDS` times and keeps each figure's smallest (the machine
/// may be busy: on a shared one the largest call is a preemption).
#[test]
#[ignore]
fn host_call_times() {
    use std::time::{Duration, Instant};
    const ROUNDS: usize = 3;
    let b = blobs();
    let mut models = vec![("cmu25-small", &b.small)];
    if let Some(p) = &b.paper {
        models.push(("cmu25-paper", p));
    }
    for (name, blob) in models {
        let model = host::load(blob, Path::new(name)).unwrap();
        let n = model.tensors().templates.len();
        let t = (0..n)
            .min_by_key(|&i| model.template(i).unwrap().frames)
            .unwrap();
        let mut ws = host::workspace();
        let mut whole = Duration::MAX;
        for _ in 0..ROUNDS {
            let at = Instant::now();
            model
                .generate(&mut ws, t, Latents::Seeded(1), &mut Discard)
                .unwrap();
            whole = whole.min(at.elapsed());
        }
        println!("{name}: whole-clip generate {whole:?}");
        for budget in [0u32, 1_000_000, u32::MAX] {
            let (mut start, mut frames, mut median, mut p99, mut largest) = (
                Duration::MAX,
                Duration::MAX,
                Duration::MAX,
                Duration::MAX,
                Duration::MAX,
            );
            let mut calls = 0;
            for _ in 0..ROUNDS {
                let mut p = Playback::generate(&model, &mut ws, t, Latents::Seeded(1)).unwrap();
                let mut times = Vec::new();
                let s0 = Instant::now();
                loop {
                    let at = Instant::now();
                    let r = p.poll_start(budget, &mut Discard);
                    times.push(at.elapsed());
                    if r.is_ready() {
                        break;
                    }
                }
                let s = s0.elapsed();
                let f0 = Instant::now();
                for _ in 0..p.frames() {
                    loop {
                        let at = Instant::now();
                        let ready = p.poll_next(budget).unwrap().is_ready();
                        times.push(at.elapsed());
                        if ready {
                            break;
                        }
                    }
                }
                let f = f0.elapsed() / p.frames();
                calls = times.len();
                times.sort();
                start = start.min(s);
                frames = frames.min(f);
                median = median.min(times[times.len() / 2]);
                p99 = p99.min(times[times.len() * 99 / 100]);
                largest = largest.min(times[times.len() - 1]);
            }
            println!(
                "  budget {budget}: start-up {start:?}, per frame {frames:?}, {calls} calls, median call {median:?}, 99th percentile {p99:?}, largest call {largest:?}"
            );
        }
    }
}
