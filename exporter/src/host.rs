//! The fixed-point runtime on the host: load a blob, run a task, convert
//! to and from `f32` metres, compare with the float traces (`verify`), and
//! describe a blob (`inspect`).

use std::path::Path;

use interaug_runtime::format::{Linear, Sizes, H_FRAC};
use interaug_runtime::{Character, FrameSink, FrameSource, Latents, Model, Workspace};
use serde::Serialize;

use crate::bone_scales::{TemplateBones, ZeroBoneRule};
use crate::error::{Error, Result};
use crate::files::{ModelDir, Template, TraceCase, Traces};
use crate::float::Task;
use crate::metrics;
use crate::safe_write::OutputSet;
use crate::tensor::Clip;

/// `i16` words of the host workspace (enough for `d_h = 1024`, `J = 25`).
pub const HOST_I16: usize = 1 << 18;
/// `i32` words of the host workspace: with room beyond the model's own for
/// the G-GRU input layers' kept partial sums
/// ([`interaug_runtime::format::Sizes::x_sums_i32`], 19 200 words for
/// `cmu25-paper`), which make a rollout faster on x86-64 (the same bits).
pub const HOST_I32: usize = 1 << 15;

/// The runtime's model type on the host.
pub type HostModel<'a> = Model<'a, HOST_I16, HOST_I32>;
/// The runtime's workspace type on the host.
pub type HostWorkspace = Workspace<HOST_I16, HOST_I32>;

/// A fresh host workspace on the heap.
pub fn workspace() -> Box<HostWorkspace> {
    Box::new(HostWorkspace::new())
}

/// Loads a blob file's bytes.
pub fn read_blob(path: &Path) -> Result<Vec<u8>> {
    std::fs::read(path).map_err(|source| Error::Io {
        path: path.to_owned(),
        source,
    })
}

/// Checks a blob with the runtime's loader.
pub fn load<'a>(bytes: &'a [u8], path: &Path) -> Result<HostModel<'a>> {
    HostModel::from_blob(bytes).map_err(|source| Error::Blob {
        path: path.to_owned(),
        source,
    })
}

fn to_f32(v: i16, frac: u8) -> f32 {
    (f64::from(v) / f64::from(1u32 << frac)) as f32
}

/// `round_half_up(x · 2^frac)`, saturated to `i16`.
pub fn to_fixed(x: f32, frac: u8) -> i16 {
    (f64::from(x) * f64::from(1u32 << frac) + 0.5)
        .floor()
        .clamp(-32768.0, 32767.0) as i16
}

/// The values an `i16` input with `frac` fraction bits takes: the steps
/// `k · 2^−frac` from `lo` to `hi`. A value outside would saturate, or, for
/// a bone scale, quantize to 0 or below.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FixedRange {
    /// Fraction bits.
    pub frac: u8,
    /// The smallest value accepted.
    pub lo: f64,
    /// The largest value accepted.
    pub hi: f64,
    /// The unit, for messages (`""` or `" m"`).
    pub unit: &'static str,
}

impl FixedRange {
    /// Bone scales: positive, from one step to `32767 · 2^−frac`.
    pub fn bone_scales(frac: u8) -> Self {
        let step = 1.0 / f64::from(1u32 << frac);
        Self {
            frac,
            lo: step,
            hi: f64::from(i16::MAX) * step,
            unit: "",
        }
    }

    /// Positions in metres: `−32768 · 2^−frac` to `32767 · 2^−frac`.
    pub fn positions(frac: u8) -> Self {
        let step = 1.0 / f64::from(1u32 << frac);
        Self {
            frac,
            lo: f64::from(i16::MIN) * step,
            hi: f64::from(i16::MAX) * step,
            unit: " m",
        }
    }

    /// Whether `v` is finite and in `[lo, hi]`.
    pub fn contains(&self, v: f32) -> bool {
        v.is_finite() && (self.lo..=self.hi).contains(&f64::from(v))
    }
}

impl std::fmt::Display for FixedRange {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "[{:.6}, {:.6}]{} (Q{}, steps of 2^-{})",
            self.lo, self.hi, self.unit, self.frac, self.frac
        )
    }
}

/// A number for a message: plain, or in exponent form when very small or
/// large (`1e-30`, not thirty zeros).
pub fn number(v: f32) -> String {
    let a = v.abs();
    if v.is_finite() && a != 0.0 && !(1e-3..1e6).contains(&a) {
        format!("{v:e}")
    } else {
        v.to_string()
    }
}

/// The blob's range of B's bone scales (G-GRU1's condition format).
pub fn bone_scale_range(model: &HostModel<'_>) -> FixedRange {
    FixedRange::bone_scales(model.tensors().ggru1.cond_frac)
}

/// The blob's position range.
pub fn position_range(model: &HostModel<'_>) -> FixedRange {
    FixedRange::positions(model.pos_frac())
}

/// Checks bone scales against `range` (`whose` it is, for the message:
/// `the blob's`): the first outside is an [`Error::OutOfRange`] naming
/// `input`, the bone (unless there is one value) and the range.
pub fn check_bone_scales(b_s: &[f32], range: FixedRange, input: &str, whose: &str) -> Result<()> {
    match b_s.iter().position(|&v| !range.contains(v)) {
        None => Ok(()),
        Some(k) => Err(Error::OutOfRange {
            input: input.to_owned(),
            what: if b_s.len() == 1 {
                "bone scale (b_s)".to_owned()
            } else {
                format!("`b_s` of bone {k}")
            },
            value: number(b_s[k]),
            range: format!("{whose} bone-scale range {range}"),
        }),
    }
}

/// Checks a motion's positions against the blob's position `range`: the
/// first outside (frame, joint, axis, in order) is an
/// [`Error::OutOfRange`] naming `input`, `key`, the frame, the joint
/// (by name from `names` if given) and the range.
pub fn check_positions(
    clip: &Clip,
    range: FixedRange,
    input: &str,
    key: &str,
    names: &[String],
) -> Result<()> {
    let Some(i) = clip.data().iter().position(|&v| !range.contains(v)) else {
        return Ok(());
    };
    let j3 = 3 * clip.joints().max(1);
    let (t, joint, axis) = (i / j3, (i % j3) / 3, ["x", "y", "z"][i % 3]);
    let name = names
        .get(joint)
        .map(|n| format!(" ({n})"))
        .unwrap_or_default();
    Err(Error::OutOfRange {
        input: input.to_owned(),
        what: format!("`{key}` at frame {t}, joint {joint}{name}, {axis}"),
        value: number(clip.data()[i]),
        range: format!("the blob's position range {range}"),
    })
}

/// What a task produced, in `f32`.
#[derive(Clone, Debug)]
pub struct RunOutput {
    /// `B_s` (generate, retarget).
    pub b_s: Option<Vec<f32>>,
    /// B's motion.
    pub q_b: Clip,
    /// A's motion.
    pub q_a: Clip,
    /// `c_B`, `[J · d_c]`.
    pub c_b: Vec<f32>,
}

struct Collect {
    pos_frac: u8,
    q_a: Vec<f32>,
    q_b: Vec<f32>,
    b_s: Option<Vec<f32>>,
    c_b: Vec<f32>,
}

impl FrameSink for Collect {
    fn frame(&mut self, who: Character, _t: u32, frame: &[i16]) {
        let dst = match who {
            Character::A => &mut self.q_a,
            Character::B => &mut self.q_b,
        };
        dst.extend(frame.iter().map(|&v| to_f32(v, self.pos_frac)));
    }
    fn bone_scales(&mut self, b_s: &[i16], frac: u8) {
        self.b_s = Some(b_s.iter().map(|&v| to_f32(v, frac)).collect());
    }
    fn condition(&mut self, c_b: &[i16], frac: u8) {
        self.c_b = c_b.iter().map(|&v| to_f32(v, frac)).collect();
    }
}

struct ClipSource<'c> {
    clip: &'c Clip,
    frac: u8,
}

impl FrameSource for ClipSource<'_> {
    fn frames(&self) -> u32 {
        self.clip.frames() as u32
    }
    fn read(&mut self, t: u32, out: &mut [i16]) {
        for (o, &v) in out.iter_mut().zip(self.clip.frame(t as usize)) {
            *o = to_fixed(v, self.frac);
        }
    }
}

/// The latents of a host run.
#[derive(Clone, Debug)]
pub enum HostLatents {
    /// Zero.
    Zero,
    /// The sampler's, bit for bit.
    Seeded(u64),
    /// Given in `f32` (`z_s`, `z_B`, `z_A`), converted with round half up.
    Given(Vec<f32>, Vec<f32>, Vec<f32>),
}

/// The index of the blob's template `name`, or an error listing the ones
/// it has.
pub fn template_index(model: &HostModel<'_>, name: &str) -> Result<usize> {
    model
        .template_index(name)
        .ok_or_else(|| Error::UnknownTemplate {
            name: name.to_owned(),
            available: model
                .tensors()
                .templates
                .iter()
                .map(|t| t.name)
                .collect::<Vec<_>>()
                .join(", "),
        })
}

/// B's bones in the blob's template `name` ([`TemplateBones`]), from its
/// first frame at the blob's position format and the blob's parents;
/// `names` (one per joint, or empty) only name them in messages. A
/// zero-length bone's joint has the same `i16` position as its parent, so it
/// reads as length 0 here as in the float template (a bone shorter than one
/// position step would too).
pub fn template_bones(
    model: &HostModel<'_>,
    name: &str,
    names: &[String],
) -> Result<TemplateBones> {
    let index = template_index(model, name)?;
    let j = model.sizes().joints;
    let frac = model.pos_frac();
    let q_b = model
        .template(index)
        .map(|t| t.q_b)
        .unwrap_or_default()
        .chunks_exact(2)
        .take(3 * j)
        .map(|b| to_f32(i16::from_le_bytes([b[0], b[1]]), frac))
        .collect();
    let frame0 = Clip::from_vec(1, j, q_b)?;
    TemplateBones::new(
        name,
        &frame0,
        &parents(model),
        names,
        ZeroBoneRule::from_blob(model.config().zero_bone_scale),
    )
}

/// The blob's `parents` as the exporter's `i64` (`-1` for the root).
pub fn parents(model: &HostModel<'_>) -> Vec<i64> {
    model
        .config()
        .parents
        .iter()
        .map(|&p| if p == 0xFF { -1 } else { i64::from(p) })
        .collect()
}

/// The blob's template `name` as `f32` clips `(q_A, q_B)` (`[T, J, 3]`,
/// metres, exact from the blob's `i16` positions).
pub fn template_clips(model: &HostModel<'_>, name: &str) -> Result<(Clip, Clip)> {
    let index = template_index(model, name)?;
    let j = model.sizes().joints;
    let frac = model.pos_frac();
    let t = model
        .template(index)
        .ok_or_else(|| Error::UnknownTemplate {
            name: name.to_owned(),
            available: String::new(),
        })?;
    let clip = |bytes: &[u8]| {
        let v: Vec<f32> = bytes
            .chunks_exact(2)
            .map(|b| to_f32(i16::from_le_bytes([b[0], b[1]]), frac))
            .collect();
        Clip::from_vec(t.frames as usize, j, v)
    };
    Ok((clip(t.q_a)?, clip(t.q_b)?))
}

/// Runs one task.
pub fn run(
    model: &HostModel<'_>,
    ws: &mut HostWorkspace,
    task: Task,
    template: &str,
    b_s: Option<&[f32]>,
    q_b: Option<&Clip>,
    latents: &HostLatents,
) -> Result<RunOutput> {
    let index = template_index(model, template)?;
    let pos_frac = model.pos_frac();
    let mlp_frac = model.tensors().mlp2.in_frac;
    let given;
    let lat = match latents {
        HostLatents::Zero => Latents::Zero,
        HostLatents::Seeded(s) => Latents::Seeded(*s),
        HostLatents::Given(z_s, z_b, z_a) => {
            given = (
                z_s.iter()
                    .map(|&v| to_fixed(v, mlp_frac))
                    .collect::<Vec<_>>(),
                z_b.iter().map(|&v| to_fixed(v, H_FRAC)).collect::<Vec<_>>(),
                z_a.iter().map(|&v| to_fixed(v, H_FRAC)).collect::<Vec<_>>(),
            );
            Latents::Given {
                z_s: &given.0,
                z_b: &given.1,
                z_a: &given.2,
            }
        }
    };
    let mut sink = Collect {
        pos_frac,
        q_a: Vec::new(),
        q_b: Vec::new(),
        b_s: None,
        c_b: Vec::new(),
    };
    let bad = |e: interaug_runtime::TaskError| Error::BadInput {
        what: "task input",
        expected: "inputs the model accepts".into(),
        found: e.to_string(),
    };
    match task {
        Task::Generate => model.generate(ws, index, lat, &mut sink).map_err(bad)?,
        Task::Retarget => {
            let b_s = b_s.ok_or_else(|| Error::BadInput {
                what: "b_s",
                expected: "bone scales for retarget".into(),
                found: "none".into(),
            })?;
            let frac = model.tensors().ggru1.cond_frac;
            check_bone_scales(b_s, bone_scale_range(model), "b_s", "the blob's")?;
            let q: Vec<i16> = b_s.iter().map(|&v| to_fixed(v, frac)).collect();
            model
                .retarget(ws, index, &q, frac, lat, &mut sink)
                .map_err(bad)?
        }
        Task::Adapt => {
            let clip = q_b.ok_or_else(|| Error::BadInput {
                what: "q_b",
                expected: "a B motion for adapt".into(),
                found: "none".into(),
            })?;
            // Saturating it would move B silently.
            check_positions(clip, position_range(model), "B's motion", "q_B", &[])?;
            let mut src = ClipSource {
                clip,
                frac: pos_frac,
            };
            model
                .adapt(ws, index, &mut src, lat, &mut sink)
                .map_err(bad)?
        }
    }
    let j = model.sizes().joints;
    let frames = |v: &[f32]| v.len() / (3 * j);
    Ok(RunOutput {
        b_s: sink.b_s,
        q_b: Clip::from_vec(frames(&sink.q_b), j, sink.q_b)?,
        q_a: Clip::from_vec(frames(&sink.q_a), j, sink.q_a)?,
        c_b: sink.c_b,
    })
}

/// The latents of a trace case for the runtime.
pub fn case_latents(case: &TraceCase) -> HostLatents {
    match case.info.seed {
        Some(seed) => HostLatents::Seeded(seed),
        None => HostLatents::Zero,
    }
}

/// The accuracy of one case (all in mm except `b_s_max_abs`).
#[derive(Clone, Debug, Serialize)]
pub struct CaseReport {
    /// Case name.
    pub name: String,
    /// Task.
    pub task: String,
    /// Mean joint position error over both characters and all frames.
    pub e_r_mm: f64,
    /// Largest joint position error.
    pub max_err_mm: f64,
    /// `|E_b(runtime) − E_b(float)|`, the larger of A's and B's.
    pub delta_e_b_mm: f64,
    /// `|JPD(runtime) − JPD(float)|` (both against the template).
    pub delta_jpd_mm: f64,
    /// `max |B_s(runtime) − B_s(float)|` (0 for adapt).
    pub b_s_max_abs: f64,
}

/// The worst of each field over all cases.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Worst {
    /// Worst `e_r_mm`.
    pub e_r_mm: f64,
    /// Worst `max_err_mm`.
    pub max_err_mm: f64,
    /// Worst `delta_e_b_mm`.
    pub delta_e_b_mm: f64,
    /// Worst `delta_jpd_mm`.
    pub delta_jpd_mm: f64,
    /// Worst `b_s_max_abs`.
    pub b_s_max_abs: f64,
}

/// `verify`'s result.
#[derive(Clone, Debug, Serialize)]
pub struct VerifyReport {
    /// Per case.
    pub cases: Vec<CaseReport>,
    /// Worst of each.
    pub worst: Worst,
}

fn errors(a: &Clip, b: &Clip, sum: &mut f64, n: &mut usize, max: &mut f64) {
    for t in 0..a.frames().min(b.frames()) {
        for j in 0..a.joints() {
            let (p, q) = (a.position(t, j), b.position(t, j));
            let d = (0..3)
                .map(|k| (f64::from(p[k]) - f64::from(q[k])).powi(2))
                .sum::<f64>()
                .sqrt();
            *sum += d;
            *n += 1;
            *max = max.max(d);
        }
    }
}

fn same_frames(what: &'static str, a: &Clip, b: &Clip) -> Result<()> {
    if a.shape() == b.shape() {
        Ok(())
    } else {
        Err(Error::BadInput {
            what,
            expected: format!("shape {:?}", b.shape()),
            found: format!("shape {:?}", a.shape()),
        })
    }
}

/// Compares one runtime run with its trace case.
pub fn compare(
    dir: &ModelDir,
    tpl: &Template,
    case: &TraceCase,
    out: &RunOutput,
) -> Result<CaseReport> {
    same_frames("runtime q_a", &out.q_a, &case.q_a)?;
    same_frames("runtime q_b", &out.q_b, &case.q_b)?;
    let (mut sum, mut n, mut max) = (0.0, 0usize, 0.0f64);
    errors(&out.q_a, &case.q_a, &mut sum, &mut n, &mut max);
    errors(&out.q_b, &case.q_b, &mut sum, &mut n, &mut max);
    let parents = &dir.config.parents;
    let ones = vec![1.0f32; dir.config.bones()];
    let len_a = metrics::bone_lengths(&tpl.q_a, 0, parents)?;
    let d_a = (metrics::e_b(&out.q_a, parents, &len_a, &ones)?
        - metrics::e_b(&case.q_a, parents, &len_a, &ones)?)
    .abs();
    let d_b = match &case.b_s {
        Some(b_s) => {
            let len_b = metrics::bone_lengths(&tpl.q_b, 0, parents)?;
            (metrics::e_b(&out.q_b, parents, &len_b, b_s)?
                - metrics::e_b(&case.q_b, parents, &len_b, b_s)?)
            .abs()
        }
        None => 0.0,
    };
    let jpd = |a: &Clip, b: &Clip| -> Result<f64> {
        if b.frames() == tpl.frames() {
            metrics::jpd(a, b, &tpl.q_a, &tpl.q_b, &dir.config.contact_pairs)
        } else {
            Ok(0.0)
        }
    };
    let d_jpd = (jpd(&out.q_a, &out.q_b)? - jpd(&case.q_a, &case.q_b)?).abs();
    let b_s_max_abs = match (&out.b_s, &case.b_s) {
        (Some(a), Some(b)) => a
            .iter()
            .zip(b)
            .map(|(&x, &y)| (f64::from(x) - f64::from(y)).abs())
            .fold(0.0, f64::max),
        _ => 0.0,
    };
    Ok(CaseReport {
        name: case.info.name.clone(),
        task: case.info.task.name().to_owned(),
        e_r_mm: 1e3 * sum / n.max(1) as f64,
        max_err_mm: 1e3 * max,
        delta_e_b_mm: 1e3 * d_a.max(d_b),
        delta_jpd_mm: 1e3 * d_jpd,
        b_s_max_abs,
    })
}

/// Runs every trace case on the runtime and compares.
pub fn verify(model: &HostModel<'_>, dir: &ModelDir, traces: &Traces) -> Result<VerifyReport> {
    let mut ws = workspace();
    let mut cases = Vec::new();
    let mut worst = Worst::default();
    for case in &traces.cases {
        let tpl = dir.templates.get(&case.info.template)?;
        let out = run(
            model,
            &mut ws,
            case.info.task,
            &case.info.template,
            case.b_s_in.as_deref(),
            case.q_b_in.as_ref(),
            &case_latents(case),
        )?;
        let r = compare(dir, tpl, case, &out)?;
        worst.e_r_mm = worst.e_r_mm.max(r.e_r_mm);
        worst.max_err_mm = worst.max_err_mm.max(r.max_err_mm);
        worst.delta_e_b_mm = worst.delta_e_b_mm.max(r.delta_e_b_mm);
        worst.delta_jpd_mm = worst.delta_jpd_mm.max(r.delta_jpd_mm);
        worst.b_s_max_abs = worst.b_s_max_abs.max(r.b_s_max_abs);
        cases.push(r);
    }
    Ok(VerifyReport { cases, worst })
}

/// The seeds [`prior_b_s_error`] samples for the automatic policy: 256
/// of them, from 2 000 001 on: none of the golden or calibration cases'
/// (all below 1000) nor of MLP2's range calibration
/// ([`crate::quant::PRIOR_CALIBRATION_SEEDS`]; `tests/tests/fixtures_sanity.rs`
/// checks both), so the policy is judged on skeletons the ranges were not
/// fitted to and the golden cases stay unseen.
pub const PRIOR_SEEDS: std::ops::Range<u64> = 2_000_001..2_000_257;

/// The float path's `B_s` (MLP2 of the seeded `z_s`) for each seed of a
/// range: what [`prior_b_s_error`] compares the runtime with, computed
/// once for every policy the automatic search tries.
#[derive(Clone, Debug)]
pub struct PriorReference {
    /// `(seed, B_s)`, `J − 1` values each.
    pub b_s: Vec<(u64, Vec<f32>)>,
}

impl PriorReference {
    /// The float path's `B_s` of every seed of `seeds`.
    pub fn new(dir: &ModelDir, seeds: std::ops::Range<u64>) -> Result<Self> {
        let float = crate::float::FloatModel::new(&dir.config, &dir.weights);
        let b_s = seeds
            .map(|seed| {
                let z_s = crate::float::Latents::seeded_z_s(seed, &dir.config);
                Ok((seed, float.skeleton_prior(&z_s)?))
            })
            .collect::<Result<_>>()?;
        Ok(Self { b_s })
    }
}

/// The largest `|B_s|` difference (absolute) between the runtime's MLP2
/// ([`interaug_runtime::Model::skeleton_prior`]) and the float path's
/// over the seeds of `reference` ([`PriorReference`]): the generation
/// task's `B_s` bound over many skeletons, not only the few generation
/// cases of a trace file. Only MLP2 runs, so 256 seeds cost about as much
/// as one G-GRU step. A NaN counts as a miss (the result is NaN).
pub fn prior_b_s_error(model: &HostModel<'_>, reference: &PriorReference) -> Result<f64> {
    let mut ws = workspace();
    let mut fixed = vec![0i16; model.sizes().joints.saturating_sub(1)];
    let mut worst = 0.0f64;
    for (seed, want) in &reference.b_s {
        let frac = model
            .skeleton_prior(&mut ws, Latents::Seeded(*seed), &mut fixed)
            .map_err(|e| Error::BadInput {
                what: "skeleton prior",
                expected: "the model's J - 1 bone scales".into(),
                found: e.to_string(),
            })?;
        for (&q, &f) in fixed.iter().zip(want) {
            let d = (f64::from(to_f32(q, frac)) - f64::from(f)).abs();
            if d.is_nan() {
                return Ok(f64::NAN);
            }
            worst = worst.max(d);
        }
    }
    Ok(worst)
}

/// One tensor in `inspect`.
#[derive(Clone, Debug, Serialize)]
pub struct TensorInfo {
    /// Name.
    pub name: String,
    /// `i8`, `i16`, `i32`, `requant`.
    pub dtype: &'static str,
    /// Shape.
    pub shape: Vec<usize>,
    /// Bytes in the blob.
    pub bytes: usize,
}

/// One template in `inspect`.
#[derive(Clone, Debug, Serialize)]
pub struct TemplateInfo {
    /// Name.
    pub name: String,
    /// Frames.
    pub frames: u32,
    /// Bytes (both characters).
    pub bytes: usize,
}

/// `inspect`'s result.
#[derive(Clone, Debug, Serialize)]
pub struct InspectReport {
    /// Format version.
    pub format_version: u16,
    /// `J`.
    pub joints: usize,
    /// `d_h`.
    pub hidden: usize,
    /// `d_z`.
    pub skeleton_latent: usize,
    /// `d_c`.
    pub condition: usize,
    /// `k_t`.
    pub temporal_kernel: usize,
    /// Strides.
    pub strides: Vec<u8>,
    /// fps.
    pub fps: f32,
    /// Position fraction bits.
    pub pos_frac: u8,
    /// What `B_s` holds on a zero-length bone (`one` or `parent`,
    /// [`ZeroBoneRule`]).
    pub zero_bone_scale: &'static str,
    /// Tensors.
    pub tensors: Vec<TensorInfo>,
    /// Templates.
    pub templates: Vec<TemplateInfo>,
    /// Weight bytes (all layers, adjacencies, BN1).
    pub weight_bytes: usize,
    /// Template bytes.
    pub template_bytes: usize,
    /// The whole blob (flash).
    pub flash_bytes: usize,
    /// Workspace `i16` words.
    pub workspace_i16_words: usize,
    /// Workspace `i32` words.
    pub workspace_i32_words: usize,
    /// Workspace RAM.
    pub workspace_bytes: usize,
    /// The runtime's kernel set on this machine, not a property of the
    /// blob ([`interaug_runtime::kernels::active`]: `avx2` etc., chosen at
    /// run time on x86-64).
    pub kernels: &'static str,
}

fn push_linear(v: &mut Vec<TensorInfo>, name: &str, l: &Linear<'_>) {
    let (o, i) = (usize::from(l.outputs), usize::from(l.inputs));
    v.push(TensorInfo {
        name: format!("{name}.weight"),
        dtype: match l.bits {
            16 => "i16",
            4 => "i4",
            _ => "i8",
        },
        shape: vec![o, i],
        bytes: l.weight.len(),
    });
    v.push(TensorInfo {
        name: format!("{name}.bias"),
        dtype: "i32",
        shape: vec![o],
        bytes: l.bias.len(),
    });
    v.push(TensorInfo {
        name: format!("{name}.requant"),
        dtype: "requant",
        shape: vec![o],
        bytes: l.requant.len(),
    });
}

/// Describes a loaded blob.
pub fn inspect(model: &HostModel<'_>) -> InspectReport {
    let t = model.tensors();
    let s: Sizes = model.sizes();
    let mut v = Vec::new();
    for (i, l) in t.mlp2.layers.iter().enumerate() {
        push_linear(&mut v, &format!("mlp2.{i}"), l);
    }
    for (k, g) in [&t.ggru1, &t.ggru2].into_iter().enumerate() {
        let p = format!("ggru{}", k + 1);
        v.push(TensorInfo {
            name: format!("{p}.adjacency"),
            dtype: "i16",
            shape: vec![s.joints, s.joints],
            bytes: g.adjacency.values.len(),
        });
        for (n, l) in ["x_r", "x_u", "x_c"].iter().zip(&g.x) {
            push_linear(&mut v, &format!("{p}.{n}"), l);
        }
        for (n, l) in ["h_r", "h_u", "h_c"].iter().zip(&g.h) {
            push_linear(&mut v, &format!("{p}.{n}"), l);
        }
        for (i, l) in g.head.iter().enumerate() {
            push_linear(&mut v, &format!("{p}.head.{i}"), l);
        }
    }
    v.push(TensorInfo {
        name: "stgcn3.adjacency".into(),
        dtype: "i16",
        shape: vec![s.joints, s.joints],
        bytes: t.stgcn3.adjacency.values.len(),
    });
    for (i, b) in t.stgcn3.blocks.iter().enumerate() {
        let p = format!("stgcn3.blocks.{i}");
        push_linear(&mut v, &format!("{p}.graph"), &b.graph);
        v.push(TensorInfo {
            name: format!("{p}.bn1.mult"),
            dtype: "i32",
            shape: vec![s.condition],
            bytes: b.bn1.mult.len(),
        });
        v.push(TensorInfo {
            name: format!("{p}.bn1.offset"),
            dtype: "i32",
            shape: vec![s.condition],
            bytes: b.bn1.offset.len(),
        });
        push_linear(&mut v, &format!("{p}.tconv"), &b.tconv);
    }
    let templates: Vec<TemplateInfo> = t
        .templates
        .iter()
        .map(|tp| TemplateInfo {
            name: tp.name.to_owned(),
            frames: tp.frames,
            bytes: tp.q_a.len() + tp.q_b.len(),
        })
        .collect();
    InspectReport {
        format_version: model.header().version,
        joints: s.joints,
        hidden: s.hidden,
        skeleton_latent: s.skeleton_latent,
        condition: s.condition,
        temporal_kernel: s.kernel,
        strides: model.config().strides.to_vec(),
        fps: model.config().fps,
        pos_frac: model.pos_frac(),
        zero_bone_scale: ZeroBoneRule::from_blob(model.config().zero_bone_scale).name(),
        weight_bytes: v.iter().map(|t| t.bytes).sum(),
        template_bytes: templates.iter().map(|t| t.bytes).sum(),
        tensors: v,
        templates,
        flash_bytes: model.flash_bytes(),
        workspace_i16_words: s.workspace_i16(),
        workspace_i32_words: s.workspace_i32(),
        workspace_bytes: s.workspace_bytes(),
        kernels: interaug_runtime::kernels::active().name(),
    }
}

/// Reads `f32` tensors of the given shapes from a safetensors file
/// (`--latents`, `--scales`, `--motion-b` of `interaug run`). A shape entry
/// of 0 takes any positive size on that axis (frames: `T ≥ 1` in the
/// message).
pub fn read_f32_tensors(
    path: &Path,
    wanted: &[(&str, &[usize])],
) -> Result<Vec<(Vec<usize>, Vec<f32>)>> {
    let bytes = read_blob(path)?;
    let st =
        safetensors::SafeTensors::deserialize(&bytes).map_err(|source| Error::Safetensors {
            path: path.to_owned(),
            source,
        })?;
    let mut out = Vec::new();
    for &(key, shape) in wanted {
        let view = st.tensor(key).map_err(|_| Error::MissingKey {
            path: path.to_owned(),
            key: key.to_owned(),
        })?;
        if view.dtype() != safetensors::Dtype::F32 {
            return Err(Error::WrongDtype {
                path: path.to_owned(),
                key: key.to_owned(),
                found: format!("{:?}", view.dtype()),
            });
        }
        let found = view.shape().to_vec();
        let ok = found.len() == shape.len()
            && found.iter().zip(shape).all(|(&f, &s)| s == 0 || f == s)
            && found.iter().all(|&f| f > 0);
        if !ok {
            let dims: Vec<String> = shape
                .iter()
                .map(|&d| match d {
                    0 => "T ≥ 1".to_owned(),
                    d => d.to_string(),
                })
                .collect();
            return Err(Error::InputShape {
                path: path.to_owned(),
                key: key.to_owned(),
                expected: format!("[{}]", dims.join(", ")),
                found,
            });
        }
        let values = crate::files::finite_f32_values(path, key, view.data())?;
        out.push((found, values));
    }
    Ok(out)
}

/// Stages `q_A`, `q_B` (`[T, J, 3]`) and, when present, `b_s` (`[J − 1]`)
/// as an `f32` safetensors file for `path`.
pub fn write_output(set: &mut OutputSet, path: &Path, out: &RunOutput) -> Result<()> {
    let data = output_bytes(path, out)?;
    set.stage(path, &data)
}

/// The bytes of [`write_output`]'s file (`path` only names it in errors).
pub fn output_bytes(path: &Path, out: &RunOutput) -> Result<Vec<u8>> {
    let le = |v: &[f32]| v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>();
    let q_a = le(out.q_a.data());
    let q_b = le(out.q_b.data());
    let b_s = out.b_s.as_deref().map(le);
    let bad = |e: safetensors::SafeTensorError| Error::Safetensors {
        path: path.to_owned(),
        source: e,
    };
    let mut views = vec![
        (
            "q_A".to_owned(),
            safetensors::tensor::TensorView::new(
                safetensors::Dtype::F32,
                out.q_a.shape().to_vec(),
                &q_a,
            )
            .map_err(bad)?,
        ),
        (
            "q_B".to_owned(),
            safetensors::tensor::TensorView::new(
                safetensors::Dtype::F32,
                out.q_b.shape().to_vec(),
                &q_b,
            )
            .map_err(bad)?,
        ),
    ];
    if let (Some(bytes), Some(v)) = (&b_s, &out.b_s) {
        views.push((
            "b_s".to_owned(),
            safetensors::tensor::TensorView::new(safetensors::Dtype::F32, vec![v.len()], bytes)
                .map_err(bad)?,
        ));
    }
    safetensors::serialize(views, None).map_err(bad)
}
