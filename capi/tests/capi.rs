//! The C API called from Rust, on the cmu25-small blob exported from the
//! fixtures at test time:
//!
//! - every template through every start function (generation with zero and
//!   seeded latents, retargeting with `int16_t`, `float` and uniform
//!   scales, adaptation), with budgets of one slice, 1 M units and
//!   unbounded: the digest of what the sink and `poll_next` hand out, in
//!   the runtime's order, equals the whole-clip `Model` task's; B's frames
//!   of `poll_next` equal the start-up's; the millimetres are the integers
//!   scaled;
//! - the `float` scale rounding against the host's `to_fixed`, the uniform
//!   scales against the exporter's `TemplateBones::uniform`;
//! - the error paths: `NULL`, misaligned and short buffers, handles never
//!   loaded, corrupt blobs, stale playbacks, calls out of order;
//! - the header's sizes against the runtime's.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
// The C functions are `unsafe extern "C"`: every call says why it is sound.
#![allow(unsafe_code)]
#![deny(clippy::undocumented_unsafe_blocks)]

use std::ffi::{c_void, CStr};
use std::path::{Path, PathBuf};
use std::ptr;
use std::sync::OnceLock;

use interaug_capi::*;
use interaug_exporter::bone_scales::{TemplateBones, ZeroBoneRule};
use interaug_exporter::files::{Calibration, Config, ModelDir, CALIBRATION_FILE};
use interaug_exporter::host;
use interaug_exporter::quant::{self, folded::Folded, Policy};
use interaug_runtime::digest::Digest;
use interaug_runtime::format::{self, read_i16, Sizes};
use interaug_runtime::{Character, FrameSink, FrameSource, Latents};

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../fixtures")
}

fn small_dir() -> &'static ModelDir {
    static CELL: OnceLock<ModelDir> = OnceLock::new();
    CELL.get_or_init(|| ModelDir::load(&fixtures().join("cmu25-small")).unwrap())
}

/// `dir`'s model calibrated on the first four calibration cases of
/// cmu25-small (the code paths matter here), as a blob.
fn blob_of(dir: &ModelDir) -> Vec<u8> {
    let path = fixtures().join("cmu25-small");
    let mut cal = Calibration::load(&path.join(CALIBRATION_FILE), &dir.config, &dir.templates)
        .unwrap_or_else(|e| panic!("{e}"));
    cal.cases.truncate(4);
    let folded = Folded::new(&dir.config, &dir.weights);
    let ranges = quant::calibrate(dir, &folded, &cal, |_, _| {});
    quant::quantize(dir, &folded, ranges, &Policy::default_int16())
        .and_then(|q| q.to_blob())
        .unwrap_or_else(|e| panic!("{e}"))
}

/// cmu25-small, calibrated on four cases.
fn blob() -> &'static [u8] {
    static CELL: OnceLock<Vec<u8>> = OnceLock::new();
    CELL.get_or_init(|| blob_of(small_dir()))
}

/// The same model and calibration for a config whose zero-length bone rule
/// is `parent` (the rule changes no weight, only the blob's byte).
fn parent_blob() -> &'static [u8] {
    static CELL: OnceLock<Vec<u8>> = OnceLock::new();
    CELL.get_or_init(|| {
        let mut dir = small_dir().clone();
        dir.config.zero_bone_scale = ZeroBoneRule::Parent;
        blob_of(&dir)
    })
}

/// The exporter's B_s of a uniform `scale` for template `tpl` under
/// `config` (its zero-length bone rule), in fixed point at `frac`.
fn uniform_q(tpl: u32, config: &Config, scale: f32, frac: u8) -> Vec<i16> {
    let t = small_dir().templates.iter().nth(tpl as usize).unwrap();
    TemplateBones::of_template(t, config)
        .unwrap()
        .uniform(scale)
        .iter()
        .map(|&x| host::to_fixed(x, frac))
        .collect()
}

/// A workspace buffer, 4-aligned.
fn workspace() -> Vec<u32> {
    vec![0u32; INTERAUG_WORKSPACE_BYTES / 4]
}

fn ws_ptr(w: &mut [u32]) -> *mut c_void {
    w.as_mut_ptr().cast()
}

fn load() -> Box<interaug_model_t> {
    load_blob(blob())
}

fn load_blob(b: &'static [u8]) -> Box<interaug_model_t> {
    let mut m = Box::new(interaug_model_t::new());
    // SAFETY: a live handle, and the blob is 'static.
    let s = unsafe { interaug_model_load(&mut *m, b.as_ptr(), b.len()) };
    assert_eq!(s, INTERAUG_OK, "{}", status(s));
    m
}

fn status(s: interaug_status) -> String {
    // SAFETY: a static NUL-terminated string.
    unsafe { CStr::from_ptr(interaug_status_str(s)) }
        .to_string_lossy()
        .into_owned()
}

fn info(m: &interaug_model_t) -> interaug_model_info_t {
    let mut i = interaug_model_info_t::default();
    // SAFETY: live handle and out struct.
    assert_eq!(unsafe { interaug_model_info(m, &mut i) }, INTERAUG_OK);
    i
}

/// What a playback handed out: the digest in the runtime's order, B's
/// frames of the start-up and of `poll_next`, A's frames, `B_s`.
#[derive(Default)]
struct Rec {
    digest: Digest,
    b_start: Vec<Vec<i16>>,
    b_next: Vec<Vec<i16>>,
    a: Vec<Vec<i16>>,
    b_s: Option<(Vec<i16>, u8)>,
    mm_ok: bool,
}

unsafe extern "C" fn on_frame(user: *mut c_void, who: u8, t: u32, v: *const i16, n: usize) {
    // SAFETY: `user` is the test's `Rec`; `v` holds `n` values (the API's promise).
    let (r, v) = unsafe { (&mut *user.cast::<Rec>(), std::slice::from_raw_parts(v, n)) };
    assert_eq!(who, INTERAUG_CHARACTER_B);
    assert_eq!(t as usize, r.b_start.len());
    r.digest.frame(Character::B, t, v);
    r.b_start.push(v.to_vec());
}

unsafe extern "C" fn on_bone_scales(user: *mut c_void, v: *const i16, n: usize, frac: u8) {
    // SAFETY: as in `on_frame`.
    let (r, v) = unsafe { (&mut *user.cast::<Rec>(), std::slice::from_raw_parts(v, n)) };
    r.digest.bone_scales(v, frac);
    r.b_s = Some((v.to_vec(), frac));
}

unsafe extern "C" fn on_condition(user: *mut c_void, v: *const i16, n: usize, frac: u8) {
    // SAFETY: as in `on_frame`.
    let (r, v) = unsafe { (&mut *user.cast::<Rec>(), std::slice::from_raw_parts(v, n)) };
    r.digest.condition(v, frac);
}

/// Runs a started playback to the end with `budget` units per call.
fn drive(pb: &mut interaug_playback_t, budget: u32, pos_frac: u8) -> Rec {
    let mut r = Rec {
        mm_ok: true,
        ..Rec::default()
    };
    let sink = interaug_sink_t {
        user: ptr::addr_of_mut!(r).cast(),
        frame: Some(on_frame),
        bone_scales: Some(on_bone_scales),
        condition: Some(on_condition),
    };
    loop {
        // SAFETY: a started playback; the sink's user outlives the call.
        match unsafe { interaug_playback_poll_start(pb, budget, &sink) } {
            INTERAUG_PENDING => {}
            INTERAUG_OK => break,
            s => panic!("poll_start: {}", status(s)),
        }
    }
    let mut pi = interaug_playback_info_t::default();
    // SAFETY: as above.
    assert_eq!(unsafe { interaug_playback_info(pb, &mut pi) }, INTERAUG_OK);
    assert!(pi.started && !pi.finished);
    if budget == 0 {
        assert!(pi.last_units <= pi.max_slice_units);
    }
    let mm = 1000.0 / f32::from(1u16 << pos_frac);
    let (mut a, mut b) = ([0i16; 75], [0i16; 75]);
    let (mut a_mm, mut b_mm) = ([0f32; 75], [0f32; 75]);
    for t in 0..pi.frames {
        let mut f = interaug_frame_t {
            a: a.as_mut_ptr(),
            b: b.as_mut_ptr(),
            a_mm: a_mm.as_mut_ptr(),
            b_mm: b_mm.as_mut_ptr(),
            capacity: 75,
            t: 0,
            a_count: 0,
            b_count: 0,
        };
        loop {
            // SAFETY: the arrays hold `capacity` values.
            match unsafe { interaug_playback_poll_next(pb, budget, &mut f) } {
                INTERAUG_PENDING => {}
                INTERAUG_OK => break,
                s => panic!("poll_next: {}", status(s)),
            }
        }
        assert_eq!(f.t, t);
        let (na, nb) = (f.a_count as usize, f.b_count as usize);
        if na > 0 {
            r.digest.frame(Character::A, t, &a[..na]);
            r.a.push(a[..na].to_vec());
        }
        if nb > 0 {
            r.b_next.push(b[..nb].to_vec());
        }
        let exact = |q: &[i16], f: &[f32]| q.iter().zip(f).all(|(&q, &f)| f == f32::from(q) * mm);
        r.mm_ok &= exact(&a[..na], &a_mm[..na]) && exact(&b[..nb], &b_mm[..nb]);
    }
    let mut f = interaug_frame_t {
        a: a.as_mut_ptr(),
        b: ptr::null_mut(),
        a_mm: ptr::null_mut(),
        b_mm: ptr::null_mut(),
        capacity: 75,
        t: 0,
        a_count: 0,
        b_count: 0,
    };
    // SAFETY: as above.
    let s = unsafe { interaug_playback_poll_next(pb, budget, &mut f) };
    assert_eq!(s, INTERAUG_ERR_FINISHED);
    r
}

/// An adaptation input as a runtime `FrameSource`.
struct Src<'a>(&'a [i16], usize);

impl FrameSource for Src<'_> {
    fn frames(&self) -> u32 {
        (self.0.len() / self.1) as u32
    }
    fn read(&mut self, t: u32, out: &mut [i16]) {
        out.copy_from_slice(&self.0[t as usize * self.1..][..self.1]);
    }
}

#[derive(Default)]
struct Whole(Digest, Option<(Vec<i16>, u8)>);

impl FrameSink for Whole {
    fn frame(&mut self, who: Character, t: u32, f: &[i16]) {
        self.0.frame(who, t, f);
    }
    fn bone_scales(&mut self, b: &[i16], frac: u8) {
        self.0.bone_scales(b, frac);
        self.1 = Some((b.to_vec(), frac));
    }
    fn condition(&mut self, c: &[i16], frac: u8) {
        self.0.condition(c, frac);
    }
}

fn check(r: &Rec, whole: &Whole, what: &str) {
    assert_eq!(r.digest, whole.0, "{what}: digest and frame counts");
    assert_eq!(r.b_start, r.b_next, "{what}: B's second pass");
    assert!(r.mm_ok, "{what}: millimetres");
    assert_eq!(r.b_s, whole.1, "{what}: B_s");
}

#[test]
fn every_task_matches_the_whole_clip_runtime() {
    let m = load();
    let i = info(&m);
    let model = CModel::from_blob(blob()).unwrap();
    let mut rws = Box::new(CWorkspace::new());
    let mut w = workspace();
    let mut pb = Box::new(interaug_playback_t::new());
    let frac = i.scale_frac;
    let budgets = [0u32, 1_000_000, INTERAUG_BUDGET_UNBOUNDED];
    for (k, tpl) in (0..i.templates).enumerate() {
        let budget = budgets[k % 3];
        let (len, wl) = (w.len() * 4, ws_ptr(&mut w));
        // Generation, zero and seeded latents.
        for seed in [None, Some(7u64)] {
            let sp = seed.as_ref().map_or(ptr::null(), |s| s as *const u64);
            // SAFETY: live handles and buffers.
            let s = unsafe { interaug_playback_generate(&mut *pb, &*m, wl, len, tpl, sp) };
            assert_eq!(s, INTERAUG_OK);
            let r = drive(&mut pb, budget, i.pos_frac);
            let lat = seed.map_or(Latents::Zero, Latents::Seeded);
            let mut whole = Whole::default();
            model
                .generate(&mut rws, tpl as usize, lat, &mut whole)
                .unwrap();
            check(&r, &whole, &format!("generate {tpl} {seed:?}"));
        }
        // Retargeting: int16 scales; float scales giving the same int16.
        let q: Vec<i16> = (0..i.bones)
            .map(|b| host::to_fixed(0.8 + 0.02 * b as f32, frac))
            .collect();
        let f: Vec<f32> = q
            .iter()
            .map(|&v| f32::from(v) / f32::from(1u16 << frac))
            .collect();
        let mut whole = Whole::default();
        let seed = 3u64;
        model
            .retarget(
                &mut rws,
                tpl as usize,
                &q,
                frac,
                Latents::Seeded(seed),
                &mut whole,
            )
            .unwrap();
        // SAFETY: live handles and buffers; `q` holds `bones` values.
        let s = unsafe {
            interaug_playback_retarget_q(
                &mut *pb,
                &*m,
                wl,
                len,
                tpl,
                q.as_ptr(),
                q.len(),
                frac,
                &seed,
            )
        };
        assert_eq!(s, INTERAUG_OK);
        check(&drive(&mut pb, budget, i.pos_frac), &whole, "retarget_q");
        // SAFETY: as above.
        let s = unsafe {
            interaug_playback_retarget(&mut *pb, &*m, wl, len, tpl, f.as_ptr(), f.len(), &seed)
        };
        assert_eq!(s, INTERAUG_OK);
        check(
            &drive(&mut pb, budget, i.pos_frac),
            &whole,
            "retarget (float)",
        );
        // Uniform: the exporter's B_s for the same scale.
        let uq = uniform_q(tpl, &small_dir().config, 1.2, frac);
        let mut whole = Whole::default();
        model
            .retarget(&mut rws, tpl as usize, &uq, frac, Latents::Zero, &mut whole)
            .unwrap();
        // SAFETY: as above.
        let s = unsafe {
            interaug_playback_retarget_uniform(&mut *pb, &*m, wl, len, tpl, 1.2, ptr::null())
        };
        assert_eq!(s, INTERAUG_OK);
        check(
            &drive(&mut pb, budget, i.pos_frac),
            &whole,
            "retarget_uniform",
        );
        // Adaptation: B's template motion, shortened by a frame.
        let tp = model.template(tpl as usize).unwrap();
        let j3 = 3 * i.joints as usize;
        let frames = tp.frames as usize - 1;
        let motion: Vec<i16> = (0..frames * j3).map(|v| read_i16(tp.q_b, v)).collect();
        let mut whole = Whole::default();
        model
            .adapt(
                &mut rws,
                tpl as usize,
                &mut Src(&motion, j3),
                Latents::Zero,
                &mut whole,
            )
            .unwrap();
        // SAFETY: as above; `motion` outlives the playback.
        let s = unsafe {
            interaug_playback_adapt(
                &mut *pb,
                &*m,
                wl,
                len,
                tpl,
                motion.as_ptr(),
                frames as u32,
                ptr::null(),
            )
        };
        assert_eq!(s, INTERAUG_OK);
        check(&drive(&mut pb, budget, i.pos_frac), &whole, "adapt");
    }
}

/// `interaug_playback_retarget_uniform` on a blob of the `parent` rule gives
/// the zero-length bones their parent joint's scale, as the exporter's
/// `TemplateBones::uniform` does for that config (and not the rule `one`'s
/// B_s, which gives other frames).
#[test]
fn the_uniform_retargeting_follows_the_blobs_zero_length_bone_rule() {
    let b = parent_blob();
    let m = load_blob(b);
    let i = info(&m);
    let model = CModel::from_blob(b).unwrap();
    assert_eq!(model.config().zero_bone_scale, format::ZERO_BONE_PARENT);
    let mut rws = Box::new(CWorkspace::new());
    let mut w = workspace();
    let mut pb = Box::new(interaug_playback_t::new());
    let frac = i.scale_frac;
    let tpl = 2u32;
    let mut config = small_dir().config.clone();
    let mut whole_for = |rule: ZeroBoneRule| {
        config.zero_bone_scale = rule;
        let uq = uniform_q(tpl, &config, 1.2, frac);
        let mut whole = Whole::default();
        model
            .retarget(&mut rws, tpl as usize, &uq, frac, Latents::Zero, &mut whole)
            .unwrap();
        whole
    };
    let (parent, one) = (
        whole_for(ZeroBoneRule::Parent),
        whole_for(ZeroBoneRule::One),
    );
    let (len, wl) = (w.len() * 4, ws_ptr(&mut w));
    // SAFETY: live handles and buffers.
    let s = unsafe {
        interaug_playback_retarget_uniform(&mut *pb, &*m, wl, len, tpl, 1.2, ptr::null())
    };
    assert_eq!(s, INTERAUG_OK);
    let r = drive(&mut pb, INTERAUG_BUDGET_UNBOUNDED, i.pos_frac);
    check(&r, &parent, "retarget_uniform, rule parent");
    assert_ne!(r.b_s, one.1, "the rule one's B_s is the same");
    assert_ne!(r.digest, one.0, "the rule one's B_s gives the same frames");
}

#[test]
fn float_scales_round_as_the_host() {
    let mut x = 0x2545_f491_4f6c_dd1du64;
    let mut values: Vec<f32> = vec![
        0.0,
        -0.0,
        1.0,
        0.5,
        -0.5,
        1.5,
        1e-30,
        -1e-30,
        7.999_9,
        8.0,
        100.0,
        -100.0,
        f32::MAX,
        f32::MIN,
        0.499_999_97,
        1.000_122,
        0.999_877_9,
    ];
    for _ in 0..20_000 {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        values.push(f32::from_bits(x as u32 & 0xbfff_ffff) % 10.0);
        values.push((x >> 40) as f32 / 4096.0 - 2048.0);
    }
    for frac in 0..=15u8 {
        for &v in &values {
            // Ties at every step as well.
            for w in [
                v,
                (v * 8.0).round() / 8.0 + 1.0 / f32::from(1u16 << frac) / 2.0,
            ] {
                assert_eq!(to_fixed(w, frac), host::to_fixed(w, frac), "{w} at {frac}");
            }
        }
    }
}

#[test]
fn sizes_and_version_agree_with_the_runtime() {
    let m = load();
    let i = info(&m);
    assert_eq!(i.workspace_bytes, INTERAUG_CMU25_SMALL_WORKSPACE_BYTES);
    assert_eq!(
        workspace_buffer_bytes(&Sizes::CMU25_PAPER),
        INTERAUG_CMU25_PAPER_WORKSPACE_BYTES
    );
    assert!(i.workspace_bytes <= interaug_workspace_bytes());
    assert_eq!(interaug_workspace_bytes(), INTERAUG_WORKSPACE_BYTES);
    let mut n = 0usize;
    let b = blob();
    // SAFETY: live buffers.
    let s = unsafe { interaug_blob_workspace_bytes(b.as_ptr(), b.len(), &mut n) };
    assert_eq!(s, INTERAUG_OK);
    assert_eq!(n, INTERAUG_CMU25_SMALL_WORKSPACE_BYTES);
    let model = CModel::from_blob(b).unwrap();
    assert_eq!(i.joints as usize, model.sizes().joints);
    assert_eq!(i.bones, i.joints - 1);
    assert_eq!(i.crc, model.header().crc);
    assert_eq!(i.blob_bytes, b.len());
    assert_eq!(i.pos_frac, model.pos_frac());
    // SAFETY: a static NUL-terminated string.
    let v = unsafe { CStr::from_ptr(interaug_version()) };
    assert_eq!(v.to_str().unwrap(), env!("CARGO_PKG_VERSION"));
    // Templates by index and by name.
    for k in 0..i.templates {
        let mut t = interaug_template_t {
            name: ptr::null(),
            name_len: 0,
            frames: 0,
        };
        // SAFETY: live handle and out struct.
        let s = unsafe { interaug_model_template(&*m, k, &mut t) };
        assert_eq!(s, INTERAUG_OK);
        let mut idx = u32::MAX;
        // SAFETY: the name points into the blob.
        let s = unsafe { interaug_model_find_template(&*m, t.name, t.name_len, &mut idx) };
        assert_eq!((s, idx), (INTERAUG_OK, k));
        assert_eq!(t.frames, model.template(k as usize).unwrap().frames);
    }
    let mut t = interaug_template_t {
        name: ptr::null(),
        name_len: 0,
        frames: 0,
    };
    // SAFETY: as above.
    let s = unsafe { interaug_model_template(&*m, i.templates, &mut t) };
    assert_eq!(s, INTERAUG_ERR_TEMPLATE);
    // Millimetres in, the integers out.
    let mm = [0.0f32, 1000.0, -250.0, 12.5, f32::NAN];
    let mut q = [1i16; 5];
    // SAFETY: both arrays hold 5 values.
    let s = unsafe { interaug_model_mm_to_q(&*m, mm.as_ptr(), q.as_mut_ptr(), 5) };
    assert_eq!(s, INTERAUG_OK);
    let one = 1i16 << i.pos_frac;
    assert_eq!(q[..3], [0, one, -one / 4]);
    assert_eq!(q[4], 0);
}

#[test]
fn every_status_has_its_own_text() {
    let codes = [
        INTERAUG_OK,
        INTERAUG_PENDING,
        INTERAUG_ERR_NULL,
        INTERAUG_ERR_MISALIGNED,
        INTERAUG_ERR_BUFFER_TOO_SMALL,
        INTERAUG_ERR_NOT_LOADED,
        INTERAUG_ERR_STALE,
        INTERAUG_ERR_ARGUMENT,
        INTERAUG_ERR_BLOB_TRUNCATED,
        INTERAUG_ERR_BLOB_MAGIC,
        INTERAUG_ERR_BLOB_VERSION,
        INTERAUG_ERR_BLOB_CRC,
        INTERAUG_ERR_BLOB_MALFORMED,
        INTERAUG_ERR_BLOB_TOO_LARGE,
        INTERAUG_ERR_TEMPLATE,
        INTERAUG_ERR_BONE_SCALES,
        INTERAUG_ERR_NO_FRAMES,
        INTERAUG_ERR_NOT_STARTED,
        INTERAUG_ERR_FINISHED,
    ];
    let texts: std::collections::BTreeSet<String> = codes.iter().map(|&c| status(c)).collect();
    assert_eq!(texts.len(), codes.len());
    assert!(!texts.contains("unknown status"));
    assert_eq!(status(-999), "unknown status");
    assert_eq!(status(i32::MIN), "unknown status");
}

#[test]
fn corrupt_blobs_are_their_own_errors() {
    let good = blob();
    let try_load = |b: &[u8]| {
        let mut m = Box::new(interaug_model_t::new());
        // SAFETY: live handle; `b` lives through the call and the model is
        // dropped unused.
        unsafe { interaug_model_load(&mut *m, b.as_ptr(), b.len()) }
    };
    let mut b = good.to_vec();
    b[0] ^= 0xff;
    assert_eq!(try_load(&b), INTERAUG_ERR_BLOB_MAGIC);
    let mut b = good.to_vec();
    b[4] = 99; // format version (u16 LE after the magic)
    assert_eq!(try_load(&b), INTERAUG_ERR_BLOB_VERSION);
    let mut b = good.to_vec();
    let n = b.len();
    b[n / 2] ^= 0x10;
    assert_eq!(try_load(&b), INTERAUG_ERR_BLOB_CRC);
    assert_eq!(
        try_load(&good[..good.len() - 1]),
        INTERAUG_ERR_BLOB_TRUNCATED
    );
    assert_eq!(try_load(&good[..3]), INTERAUG_ERR_BLOB_TRUNCATED);
    let mut b = good.to_vec();
    b.push(0);
    assert_eq!(try_load(&b), INTERAUG_ERR_BLOB_MALFORMED);
    let mut n = 0usize;
    // SAFETY: live buffers.
    let s = unsafe { interaug_blob_workspace_bytes(b.as_ptr(), 3, &mut n) };
    assert_eq!(s, INTERAUG_ERR_BLOB_TRUNCATED);
}

#[test]
fn misuse_is_an_error_code() {
    let b = blob();
    let mut m = Box::new(interaug_model_t::new());
    let mut w = workspace();
    let len = w.len() * 4;
    let wl = ws_ptr(&mut w);
    let mut pb = Box::new(interaug_playback_t::new());
    let mut i = interaug_model_info_t::default();
    // SAFETY: every call below gets live handles and buffers of the lengths
    // given, or NULL / short / misaligned on purpose, which the API checks.
    unsafe {
        // Never loaded; NULLs.
        assert_eq!(interaug_model_info(&*m, &mut i), INTERAUG_ERR_NOT_LOADED);
        assert_eq!(interaug_model_info(ptr::null(), &mut i), INTERAUG_ERR_NULL);
        assert_eq!(
            interaug_model_load(ptr::null_mut(), b.as_ptr(), b.len()),
            INTERAUG_ERR_NULL
        );
        assert_eq!(
            interaug_model_load(&mut *m, ptr::null(), 1),
            INTERAUG_ERR_NULL
        );
        assert_eq!(
            interaug_playback_generate(&mut *pb, &*m, wl, len, 0, ptr::null()),
            INTERAUG_ERR_NOT_LOADED
        );
        assert_eq!(
            interaug_playback_poll_start(&mut *pb, 0, ptr::null()),
            INTERAUG_ERR_STALE
        );
        assert_eq!(
            interaug_model_load(&mut *m, b.as_ptr(), b.len()),
            INTERAUG_OK
        );
        assert_eq!(interaug_model_info(&*m, ptr::null_mut()), INTERAUG_ERR_NULL);
        assert_eq!(interaug_model_info(&*m, &mut i), INTERAUG_OK);
        // Workspace: NULL, misaligned, short.
        let g = |ws: *mut c_void, l: usize, pb: &mut interaug_playback_t| {
            interaug_playback_generate(pb, &*m, ws, l, 0, ptr::null())
        };
        assert_eq!(g(ptr::null_mut(), len, &mut pb), INTERAUG_ERR_NULL);
        assert_eq!(
            g(wl.cast::<u8>().add(2).cast(), len - 2, &mut pb),
            INTERAUG_ERR_MISALIGNED
        );
        assert_eq!(
            g(wl, INTERAUG_WORKSPACE_BYTES - 1, &mut pb),
            INTERAUG_ERR_BUFFER_TOO_SMALL
        );
        assert_eq!(
            interaug_playback_generate(ptr::null_mut(), &*m, wl, len, 0, ptr::null()),
            INTERAUG_ERR_NULL
        );
        let seed = [0u64; 2];
        let odd = seed.as_ptr().cast::<u8>().add(4).cast::<u64>();
        assert_eq!(
            interaug_playback_generate(&mut *pb, &*m, wl, len, 0, odd),
            INTERAUG_ERR_MISALIGNED
        );
        // Task inputs.
        assert_eq!(
            interaug_playback_generate(&mut *pb, &*m, wl, len, i.templates, ptr::null()),
            INTERAUG_ERR_TEMPLATE
        );
        let q = vec![4096i16; i.bones as usize + 1];
        let rq = |pb: &mut interaug_playback_t, n: usize, frac: u8| {
            interaug_playback_retarget_q(pb, &*m, wl, len, 0, q.as_ptr(), n, frac, ptr::null())
        };
        assert_eq!(rq(&mut pb, q.len(), 12), INTERAUG_ERR_BONE_SCALES);
        assert_eq!(rq(&mut pb, q.len() - 2, 12), INTERAUG_ERR_BONE_SCALES);
        assert_eq!(rq(&mut pb, 10_000, 12), INTERAUG_ERR_BONE_SCALES);
        assert_eq!(rq(&mut pb, q.len() - 1, 16), INTERAUG_ERR_ARGUMENT);
        let f = vec![f32::NAN; i.bones as usize];
        assert_eq!(
            interaug_playback_retarget(&mut *pb, &*m, wl, len, 0, f.as_ptr(), f.len(), ptr::null()),
            INTERAUG_ERR_ARGUMENT
        );
        assert_eq!(
            interaug_playback_retarget_uniform(
                &mut *pb,
                &*m,
                wl,
                len,
                0,
                f32::INFINITY,
                ptr::null()
            ),
            INTERAUG_ERR_ARGUMENT
        );
        let motion = vec![0i16; 3 * i.joints as usize];
        assert_eq!(
            interaug_playback_adapt(&mut *pb, &*m, wl, len, 0, motion.as_ptr(), 0, ptr::null()),
            INTERAUG_ERR_NO_FRAMES
        );
        assert_eq!(
            interaug_playback_adapt(&mut *pb, &*m, wl, len, 0, ptr::null(), 1, ptr::null()),
            INTERAUG_ERR_NULL
        );
        // Out of order.
        assert_eq!(
            interaug_playback_generate(&mut *pb, &*m, wl, len, 0, ptr::null()),
            INTERAUG_OK
        );
        let mut a = [0i16; 80];
        let mut fr = interaug_frame_t {
            a: a.as_mut_ptr(),
            b: ptr::null_mut(),
            a_mm: ptr::null_mut(),
            b_mm: ptr::null_mut(),
            capacity: 75,
            t: 0,
            a_count: 0,
            b_count: 0,
        };
        assert_eq!(
            interaug_playback_poll_next(&mut *pb, 0, &mut fr),
            INTERAUG_ERR_NOT_STARTED
        );
        assert_eq!(
            interaug_playback_poll_next(&mut *pb, 0, ptr::null_mut()),
            INTERAUG_ERR_NULL
        );
        fr.capacity = 74;
        assert_eq!(
            interaug_playback_poll_next(&mut *pb, 0, &mut fr),
            INTERAUG_ERR_BUFFER_TOO_SMALL
        );
        fr.capacity = 75;
        fr.a = a.as_mut_ptr().cast::<u8>().add(1).cast();
        assert_eq!(
            interaug_playback_poll_next(&mut *pb, 0, &mut fr),
            INTERAUG_ERR_MISALIGNED
        );
        // A failed start keeps the running playback; a second one on the
        // same workspace makes it stale.
        let mut pb2 = Box::new(interaug_playback_t::new());
        assert_eq!(
            interaug_playback_generate(&mut *pb2, &*m, wl, len, 99, ptr::null()),
            INTERAUG_ERR_TEMPLATE
        );
        assert_eq!(
            interaug_playback_poll_start(&mut *pb, 0, ptr::null()),
            INTERAUG_PENDING
        );
        assert_eq!(
            interaug_playback_generate(&mut *pb2, &*m, wl, len, 0, ptr::null()),
            INTERAUG_OK
        );
        assert_eq!(
            interaug_playback_poll_start(&mut *pb, 0, ptr::null()),
            INTERAUG_ERR_STALE
        );
        let mut pi = interaug_playback_info_t::default();
        assert_eq!(interaug_playback_info(&*pb, &mut pi), INTERAUG_ERR_STALE);
        assert_eq!(
            interaug_playback_poll_start(&mut *pb2, 0, ptr::null()),
            INTERAUG_PENDING
        );
        // Loading the model again (even a failed load) makes it stale too.
        assert_eq!(
            interaug_model_load(&mut *m, b.as_ptr(), 3),
            INTERAUG_ERR_BLOB_TRUNCATED
        );
        assert_eq!(
            interaug_playback_poll_start(&mut *pb2, 0, ptr::null()),
            INTERAUG_ERR_STALE
        );
        assert_eq!(interaug_model_info(&*m, &mut i), INTERAUG_ERR_NOT_LOADED);
        assert_eq!(
            interaug_model_load(&mut *m, b.as_ptr(), b.len()),
            INTERAUG_OK
        );
        assert_eq!(
            interaug_playback_poll_start(&mut *pb2, 0, ptr::null()),
            INTERAUG_ERR_STALE
        );
        // And a fresh start on the reloaded model runs to the end.
        assert_eq!(
            interaug_playback_generate(&mut *pb, &*m, wl, len, 0, ptr::null()),
            INTERAUG_OK
        );
        let r = drive(&mut pb, INTERAUG_BUDGET_UNBOUNDED, i.pos_frac);
        assert!(!r.a.is_empty());
    }
}
