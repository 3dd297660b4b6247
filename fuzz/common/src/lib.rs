//! The checks behind interaug's fuzz targets, without libFuzzer, so the
//! same code runs under `cargo fuzz`, in `cargo test` and on the seeds.
//!
//! - [`from_blob_case`]: arbitrary bytes into `Model::from_blob`: either as
//!   given, or with the header's length and CRC-32 recomputed over the
//!   mutated payload (so mutations reach the postcard decoder and the
//!   validator instead of dying at the CRC). A rejected blob must give an
//!   error whose message is non-empty; an accepted one must be internally
//!   consistent and survive a write/parse round trip.
//! - [`rollout_case`]: on whatever loads (a mutated fixture blob with its
//!   templates cut to a few frames, or a [`synth`] model built from the
//!   input) runs generation, retargeting and adaptation with inputs taken
//!   from the fuzz bytes, checks the sink contract (frame lengths, order,
//!   counts) and that a workspace dirtied by the other tasks gives the same
//!   bits as a fresh one.
//!
//! Any panic is a finding: the runtime promises that a loaded model never
//! fails and that bad blobs are errors.
#![forbid(unsafe_code)]

pub mod synth;

use interaug_runtime::error::Error;
use interaug_runtime::format::{self, crc32, FORMAT_VERSION, HEADER_LEN, MAGIC};
use interaug_runtime::sampler::{mix, GAMMA};
use interaug_runtime::{Character, FrameSink, FrameSource, Latents, Model, TaskError, Workspace};

/// `i16` words of the fuzz workspace (cmu25-paper needs 30 942).
pub const N16: usize = 1 << 16;
/// `i32` words of the fuzz workspace (cmu25-paper needs 400).
pub const N32: usize = 1 << 12;
/// The model type the targets load.
pub type FuzzModel<'a> = Model<'a, N16, N32>;
/// Its workspace.
pub type FuzzWorkspace = Workspace<N16, N32>;

/// Bytes of the control prefix of a [`rollout_case`] input.
pub const CONTROL: usize = 16;

/// Most frames a template keeps in [`rollout_case`] (the cost of a
/// rollout is linear in them).
pub const MAX_FRAMES: u32 = 8;

/// Rewrites the header's payload length and CRC-32 to match the bytes
/// after it; with `force`, also a valid magic, version and reserved field.
/// Blobs shorter than a header are left as they are.
pub fn fix_header(blob: &mut [u8], force: bool) {
    if blob.len() < HEADER_LEN {
        return;
    }
    if force {
        blob[..4].copy_from_slice(&MAGIC);
        blob[4..6].copy_from_slice(&FORMAT_VERSION.to_le_bytes());
        blob[6..8].copy_from_slice(&[0, 0]);
    }
    let n = u32::try_from(blob.len() - HEADER_LEN).unwrap_or(u32::MAX);
    blob[8..12].copy_from_slice(&n.to_le_bytes());
    let crc = crc32(&blob[HEADER_LEN..]);
    blob[12..16].copy_from_slice(&crc.to_le_bytes());
}

/// The `from_blob` target. The first byte selects the mode: bit 0 clear,
/// the rest of the input is the blob as given; bit 0 set, the header's
/// length and CRC are recomputed first (bit 1 set: the magic, version and
/// reserved field too). Returns the loader's verdict.
pub fn from_blob_case(data: &[u8]) -> Result<(), Error> {
    let (mode, rest) = match data.split_first() {
        Some((&m, r)) => (m, r),
        None => (0, data),
    };
    if mode & 1 == 0 {
        check_blob(rest)
    } else {
        let mut b = rest.to_vec();
        fix_header(&mut b, mode & 2 != 0);
        check_blob(&b)
    }
}

/// Loads `blob`; on an error checks its message, on success the model's
/// consistency and a write/parse round trip.
pub fn check_blob(blob: &[u8]) -> Result<(), Error> {
    match FuzzModel::from_blob(blob) {
        Err(e) => {
            assert!(!e.to_string().is_empty(), "{e:?} has an empty message");
            Err(e)
        }
        Ok(model) => {
            check_loaded(&model, blob);
            Ok(())
        }
    }
}

fn check_loaded(model: &FuzzModel<'_>, blob: &[u8]) {
    let s = model.sizes();
    let config = model.config();
    let tensors = model.tensors();
    assert_eq!(model.flash_bytes(), blob.len());
    assert!(s.workspace_i16() <= N16 && s.workspace_i32() <= N32);
    assert_eq!(s.workspace_bytes(), config.workspace_bytes as usize);
    assert_eq!(tensors.templates.len(), usize::from(config.templates));
    for (i, t) in tensors.templates.iter().enumerate() {
        let n = t.frames as usize * s.joints * 6;
        assert!(t.frames >= 1 && t.q_a.len() == n && t.q_b.len() == n);
        assert_eq!(model.template_index(t.name), Some(i));
    }
    // Writing the parsed records again gives a blob that parses to the
    // same records and loads (postcard may accept a non-minimal varint, so
    // the bytes themselves may differ).
    let again = synth::write(config, tensors);
    assert!(again.len() <= blob.len());
    match format::parse(&again) {
        Ok((c, t)) => assert!(
            c == *config && t == *tensors,
            "round trip changed the records"
        ),
        Err(e) => panic!("a loaded model written again does not parse: {e}"),
    }
    if let Err(e) = FuzzModel::from_blob(&again) {
        panic!("a loaded model written again does not load: {e}");
    };
}

/// The blob with every template cut to at most `cap` frames (still valid:
/// the checks of a template depend on its own frame count only).
pub fn cap_templates(blob: &[u8], cap: u32) -> Vec<u8> {
    let (config, mut tensors) = match format::parse(blob) {
        Ok(p) => p,
        Err(e) => panic!("cap_templates needs a parsed blob: {e}"),
    };
    let j = usize::from(config.joints);
    for t in tensors.templates.iter_mut() {
        t.frames = t.frames.min(cap);
        let n = t.frames as usize * j * 6;
        t.q_a = t.q_a.get(..n).unwrap_or(t.q_a);
        t.q_b = t.q_b.get(..n).unwrap_or(t.q_b);
    }
    synth::write(&config, &tensors)
}

/// SplitMix64, for task inputs derived from a few control bytes.
struct Mix(u64);

impl Mix {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(GAMMA);
        mix(self.0)
    }

    /// An `i16`, half of the time small (`|v| < 2^k` for a random `k`).
    fn i16(&mut self) -> i16 {
        let v = self.next();
        let raw = v as i16;
        if v >> 63 == 0 {
            raw >> ((v >> 32) % 16)
        } else {
            raw
        }
    }
}

/// What a task emitted, checked against the sink contract as it arrives.
#[derive(Debug, PartialEq, Eq)]
struct Seen {
    frame_len: usize,
    bones: usize,
    condition: usize,
    hash: u64,
    b_s_calls: u32,
    c_b_calls: u32,
    frames_a: u32,
    frames_b: u32,
}

impl Seen {
    fn new(j: usize, d_c: usize) -> Self {
        Self {
            frame_len: 3 * j,
            bones: j - 1,
            condition: j * d_c,
            hash: 0xcbf2_9ce4_8422_2325,
            b_s_calls: 0,
            c_b_calls: 0,
            frames_a: 0,
            frames_b: 0,
        }
    }

    fn eat(&mut self, tag: u8, values: &[i16]) {
        for b in core::iter::once(tag).chain(values.iter().flat_map(|v| v.to_le_bytes())) {
            self.hash = (self.hash ^ u64::from(b)).wrapping_mul(0x100_0000_01b3);
        }
    }
}

impl FrameSink for Seen {
    fn frame(&mut self, who: Character, t: u32, frame: &[i16]) {
        assert_eq!(frame.len(), self.frame_len, "frame length");
        match who {
            Character::B => {
                // B's frames come before c_B and A's frames, in order.
                assert!(self.c_b_calls == 0 && self.frames_a == 0, "B after A");
                assert_eq!(t, self.frames_b, "B's frame index");
                self.frames_b += 1;
            }
            Character::A => {
                assert_eq!(self.c_b_calls, 1, "A before c_B");
                assert_eq!(t, self.frames_a, "A's frame index");
                self.frames_a += 1;
            }
        }
        self.eat(if who == Character::A { b'A' } else { b'B' }, frame);
    }

    fn bone_scales(&mut self, b_s: &[i16], frac: u8) {
        assert_eq!(b_s.len(), self.bones, "B_s length");
        assert!(self.frames_b == 0 && self.b_s_calls == 0, "B_s after B");
        self.b_s_calls += 1;
        self.eat(frac, b_s);
    }

    fn condition(&mut self, c_b: &[i16], frac: u8) {
        assert_eq!(c_b.len(), self.condition, "c_B length");
        assert!(self.c_b_calls == 0 && self.frames_a == 0, "c_B twice");
        self.c_b_calls += 1;
        self.eat(frac, c_b);
    }
}

/// A B motion for adaptation: `frames` frames of values from the mixer.
struct Motion {
    frames: u32,
    values: Vec<i16>,
    frame_len: usize,
}

impl FrameSource for Motion {
    fn frames(&self) -> u32 {
        self.frames
    }
    fn read(&mut self, t: u32, out: &mut [i16]) {
        assert_eq!(out.len(), self.frame_len, "adaptation frame buffer");
        let at = t as usize * self.frame_len;
        out.copy_from_slice(&self.values[at..at + self.frame_len]);
    }
}

/// The `rollout` target: `CONTROL` bytes of task inputs, then either a
/// blob (control byte 0 bit 0 clear; header fixed up, templates cut to
/// `1 + c[1] % MAX_FRAMES` frames) or the bytes of a [`synth`] model.
pub fn rollout_case(data: &[u8]) {
    let (ctrl, rest) = data.split_at(CONTROL.min(data.len()));
    let c = |i: usize| ctrl.get(i).copied().unwrap_or(0);
    let blob = if c(0) & 1 == 1 {
        synth::blob(rest)
    } else {
        let mut b = rest.to_vec();
        fix_header(&mut b, true);
        if FuzzModel::from_blob(&b).is_err() {
            return;
        }
        cap_templates(&b, 1 + u32::from(c(1)) % MAX_FRAMES)
    };
    let model = match FuzzModel::from_blob(&blob) {
        Ok(m) => m,
        Err(e) => panic!("a blob the harness built does not load: {e}"),
    };
    run_tasks(&model, ctrl, rest);
}

fn run_tasks(model: &FuzzModel<'_>, ctrl: &[u8], rest: &[u8]) {
    let c = |i: usize| ctrl.get(i).copied().unwrap_or(0);
    let s = model.sizes();
    let (j, d_c) = (s.joints, s.condition);
    let count = model.tensors().templates.len();
    let template = usize::from(c(2)) % (count + 1);
    let mut seed = [0u8; 8];
    for (k, v) in seed.iter_mut().enumerate() {
        *v = c(4 + k);
    }
    let seed = u64::from_le_bytes(seed);
    let mut mix = Mix(seed ^ (u64::from(c(3)) << 56));
    let given: [Vec<i16>; 3] = {
        // Given latents, possibly short (missing entries count as 0).
        let mut b = synth::Bytes::new(rest);
        let mut v = |n: usize| {
            let n = n.min(usize::from(b.u8()) * 16);
            (0..n).map(|_| mix.i16()).collect::<Vec<_>>()
        };
        [v(s.skeleton_latent), v(j * s.hidden), v(j * s.hidden)]
    };
    let latents = match c(3) % 3 {
        0 => Latents::Zero,
        1 => Latents::Seeded(seed),
        _ => Latents::Given {
            z_s: &given[0],
            z_b: &given[1],
            z_a: &given[2],
        },
    };
    let bones = if c(12) & 0x80 != 0 { j } else { j - 1 };
    let b_s: Vec<i16> = (0..bones).map(|_| mix.i16()).collect();
    let b_s_frac = c(13);
    let adapt_frames = u32::from(c(14)) % (MAX_FRAMES + 1);
    let motion: Vec<i16> = (0..adapt_frames as usize * 3 * j)
        .map(|_| mix.i16())
        .collect();
    let frames = model.template(template).map(|t| t.frames);

    let mut ws = Box::new(FuzzWorkspace::new());
    let mut first = Seen::new(j, d_c);
    let r = model.generate(&mut ws, template, latents, &mut first);
    check_task(r, frames, frames, &first, 1, count, template);

    let mut seen = Seen::new(j, d_c);
    let r = model.retarget(&mut ws, template, &b_s, b_s_frac, latents, &mut seen);
    match (bones == j - 1, frames) {
        (false, Some(_)) => assert_eq!(
            r,
            Err(TaskError::BoneScales {
                expected: (j - 1) as u32,
                got: j as u32
            })
        ),
        _ => check_task(r, frames, frames, &seen, 1, count, template),
    }

    let mut seen = Seen::new(j, d_c);
    let mut src = Motion {
        frames: adapt_frames,
        values: motion,
        frame_len: 3 * j,
    };
    let r = model.adapt(&mut ws, template, &mut src, latents, &mut seen);
    match (adapt_frames, frames) {
        (0, Some(_)) => assert_eq!(r, Err(TaskError::NoFrames)),
        _ => check_task(r, frames, Some(adapt_frames), &seen, 0, count, template),
    }

    // The workspace now holds whatever the three tasks left: generation
    // must give the same bits as on the fresh workspace.
    let mut again = Seen::new(j, d_c);
    let r = model.generate(&mut ws, template, latents, &mut again);
    check_task(r, frames, frames, &again, 1, count, template);
    assert_eq!(again, first, "a reused workspace changed the output");
}

fn check_task(
    r: Result<(), TaskError>,
    frames_a: Option<u32>,
    frames_b: Option<u32>,
    seen: &Seen,
    b_s_calls: u32,
    count: usize,
    template: usize,
) {
    match (r, frames_a, frames_b) {
        (Ok(()), Some(a), Some(b)) => {
            assert_eq!((seen.frames_a, seen.frames_b), (a, b), "frame counts");
            assert_eq!(
                (seen.b_s_calls, seen.c_b_calls),
                (b_s_calls, 1),
                "sink calls"
            );
        }
        (Err(e), None, _) => {
            assert_eq!(
                e,
                TaskError::NoTemplate {
                    index: template as u32,
                    count: count as u32
                }
            );
            assert!(!e.to_string().is_empty());
            assert_eq!(seen.frames_a + seen.frames_b, 0, "output before an error");
        }
        (r, _, _) => panic!("unexpected task result {r:?} for template {template} of {count}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Deterministic pseudo-random bytes.
    fn bytes(seed: u64, n: usize) -> Vec<u8> {
        let mut m = Mix(seed);
        (0..n).map(|_| m.next() as u8).collect()
    }

    #[test]
    fn synthetic_blobs_load_and_run() {
        for seed in 0..200 {
            let mut data = bytes(seed, CONTROL);
            data[0] |= 1;
            data.extend(bytes(seed + 1000, 20_000));
            rollout_case(&data);
        }
    }

    #[test]
    fn synthetic_blob_at_the_size_limits() {
        // J = 64, the largest kernel and block count the generator makes.
        let mut data = vec![255, 15, 15, 7, 7, 7];
        data.extend(bytes(7, 60_000));
        let blob = synth::blob(&data);
        let model = FuzzModel::from_blob(&blob).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(model.sizes().joints, 64);
        let mut input = vec![1u8; CONTROL];
        input.extend(data);
        rollout_case(&input);
    }

    /// Every input under `fuzz/regressions/<target>/` (minimised fuzzer
    /// findings) runs without a panic.
    #[test]
    fn regressions_replay() {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../regressions");
        let mut failed = Vec::new();
        let mut count = 0;
        for (target, case) in [
            (
                "from_blob",
                (|d: &[u8]| {
                    let _ = from_blob_case(d);
                }) as fn(&[u8]),
            ),
            ("rollout", rollout_case as fn(&[u8])),
        ] {
            let Ok(entries) = std::fs::read_dir(root.join(target)) else {
                continue;
            };
            for entry in entries.flatten() {
                let Ok(data) = std::fs::read(entry.path()) else {
                    continue;
                };
                count += 1;
                if std::panic::catch_unwind(|| case(&data)).is_err() {
                    failed.push(entry.path().display().to_string());
                }
            }
        }
        assert!(count > 0, "no regression inputs under {}", root.display());
        assert!(
            failed.is_empty(),
            "regression inputs that panic: {failed:?}"
        );
    }

    #[test]
    fn header_fix_reaches_the_validator() {
        let blob = synth::blob(&bytes(3, 5000));
        assert_eq!(check_blob(&blob), Ok(()));
        let mut bad = blob.clone();
        let last = bad.len() - 1;
        bad[last] ^= 1;
        assert!(matches!(check_blob(&bad), Err(Error::BadCrc { .. })));
        fix_header(&mut bad, false);
        assert!(!matches!(check_blob(&bad), Err(Error::BadCrc { .. })));
        let mut input = vec![0u8];
        input.extend(&blob);
        assert_eq!(from_blob_case(&input), Ok(()));
    }
}
