//! `interaug augment`: many variations of the captured interactions, for
//! training other models (the paper's purpose), on every core.
//!
//! ```text
//! spec (TOML/JSON or flags) ─ resolve against the blob ─► Spec ─ expand ─► [Motion; n]
//!   ─ (adapt: read and check the B motions) ─ shard K/N (index % N == K)
//!   ─ lock the folder ─ skip the finished ─► rayon workers (a workspace each)
//!   ─ runtime (or the float path) ─► files + a done record per motion (one OutputSet)
//!   ─► manifest.json (complete)
//! ```
//!
//! - [`spec`]: the spec, its checks and its expansion; [`Shard`].
//! - [`manifest`]: the `manifest.json` schema.
//! - [`run`]: one run (or one shard) into a folder, resumable.
//! - [`merge`]: shards' folders into one, equal to an unsharded run.
//! - [`lock`]: one run (or merge) writes a folder at a time.
//!
//! Output folder: `manifest.json`, `motions/<name>.<ext>` (`.npy`:
//! `motions/<name>/q_A.npy` …) and, while a run is unfinished,
//! `done/<name>.json`, one record per finished motion, renamed into place
//! after the motion's files. A motion counts as finished when its record
//! is there (or in the manifest) and its files have the recorded sizes;
//! anything else is computed again. `docs/AUGMENT.md` is the user's
//! guide.

pub mod lock;
pub mod manifest;
mod merge;
pub mod spec;

use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::Instant;

use rayon::prelude::*;

pub use merge::{merge, MergeSummary};
pub use spec::{Shard, Spec, SpecInput};

use crate::bone_scales::TemplateBones;
use crate::error::{Error, Result};
use crate::files::{ModelDir, CONFIG_FILE};
use crate::float::{FloatModel, Task};
use crate::host::{self, HostLatents, HostModel, HostWorkspace, RunOutput};
use crate::progress::Progress;
use crate::safe_write::{self, OutputSet};
use crate::tensor::Clip;
use crate::{metrics, motion_io};
use manifest::{
    crc_text, Backend, BlobId, FileEntry, FloatId, Identity, Manifest, Record, DONE, FORMAT,
    MANIFEST, MOTIONS,
};
use spec::Motion;

/// A motion file format.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    /// `motions/<name>.safetensors`: `q_A`, `q_B`, `b_s`.
    Safetensors,
    /// `motions/<name>/q_A.npy`, `q_B.npy`, `b_s.npy`.
    Npy,
    /// `motions/<name>.csv`.
    Csv,
    /// `motions/<name>.c3d`.
    C3d,
    /// `motions/<name>/A.bvh`, `B.bvh` ([`crate::bvh`]).
    Bvh,
}

impl Format {
    /// Its name on the command line and in the manifest.
    pub fn name(self) -> &'static str {
        match self {
            Format::Safetensors => "safetensors",
            Format::Npy => "npy",
            Format::Csv => "csv",
            Format::C3d => "c3d",
            Format::Bvh => "bvh",
        }
    }

    /// The format called `name`.
    pub fn parse(name: &str) -> Result<Self> {
        match name.trim() {
            "safetensors" => Ok(Format::Safetensors),
            "npy" => Ok(Format::Npy),
            "csv" => Ok(Format::Csv),
            "c3d" => Ok(Format::C3d),
            "bvh" => Ok(Format::Bvh),
            other => Err(Error::Spec {
                input: "--format".into(),
                reason: format!("{other:?} is not npy, csv, c3d, bvh or safetensors"),
            }),
        }
    }
}

/// What [`run`] does.
#[derive(Clone, Debug)]
pub struct Options {
    /// The blob.
    pub blob: PathBuf,
    /// The spec as written.
    pub spec: SpecInput,
    /// Where the spec came from (a file name, `the command line`).
    pub spec_input: String,
    /// The spec file, if any (an input no output may be).
    pub spec_file: Option<PathBuf>,
    /// The output folder.
    pub out: PathBuf,
    /// Formats written per motion (at least one).
    pub formats: Vec<Format>,
    /// Run the float path of this model folder instead of the runtime.
    pub float: Option<PathBuf>,
    /// A config.json for the joint names (bones by name, CSV/C3D labels).
    pub config: Option<PathBuf>,
    /// Worker threads.
    pub jobs: usize,
    /// The share of the spec to run.
    pub shard: Shard,
    /// Show a progress bar on stderr.
    pub progress: bool,
    /// Remove the folder's lock even when its holder may still run
    /// ([`lock`]).
    pub break_lock: bool,
}

/// What [`run`] did.
#[derive(Clone, Debug)]
pub struct Summary {
    /// Motions in the whole spec.
    pub total: usize,
    /// Motions in this shard.
    pub in_shard: usize,
    /// Found finished and skipped.
    pub skipped: usize,
    /// Computed now.
    pub ran: usize,
    /// Seconds spent computing and writing them.
    pub seconds: f64,
    /// Worker threads used.
    pub jobs: usize,
    /// The manifest written.
    pub manifest: PathBuf,
}

std::thread_local! {
    /// The runtime's workspace of this worker thread (made at its first
    /// motion).
    static WORKSPACE: std::cell::RefCell<Option<Box<HostWorkspace>>> =
        const { std::cell::RefCell::new(None) };
}

/// A template's data for the metrics and `B_s`.
struct TemplateData {
    bones: TemplateBones,
    q_a: Clip,
    q_b: Clip,
    len_a: Vec<f64>,
    len_b: Vec<f64>,
}

/// The implementation that computes the motions.
enum Engine<'m, 'b> {
    Fixed(&'m HostModel<'b>),
    Float(Box<FloatModel>, &'m ModelDir),
}

/// Everything a worker reads.
struct Context<'m, 'b> {
    engine: Engine<'m, 'b>,
    templates: Vec<(String, TemplateData)>,
    parents: Vec<i64>,
    pairs: Vec<[usize; 2]>,
    names: Vec<String>,
    fps: f32,
    out: PathBuf,
    formats: Vec<Format>,
    /// The BVH skeleton (with `--format bvh`).
    skeleton: Option<crate::bvh::Skeleton>,
    /// The B motions (adapt) and their names, as [`Spec::motion_b`].
    motions_b: Vec<(String, Clip)>,
}

impl Context<'_, '_> {
    fn template(&self, name: &str) -> Result<&TemplateData> {
        self.templates
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, t)| t)
            .ok_or_else(|| Error::UnknownTemplate {
                name: name.to_owned(),
                available: self
                    .templates
                    .iter()
                    .map(|(n, _)| n.as_str())
                    .collect::<Vec<_>>()
                    .join(", "),
            })
    }
}

/// A blob template as `f32` clips (`[T, J, 3]`, metres).
fn blob_template(model: &HostModel<'_>, index: usize) -> Result<(Clip, Clip)> {
    let j = model.sizes().joints;
    let step = 1.0 / f64::from(1u32 << model.pos_frac());
    let clip = |bytes: &[u8], frames: usize| {
        let v: Vec<f32> = bytes
            .chunks_exact(2)
            .map(|b| (f64::from(i16::from_le_bytes([b[0], b[1]])) * step) as f32)
            .collect();
        Clip::from_vec(frames, j, v)
    };
    let t = model.template(index).ok_or_else(|| Error::BadInput {
        what: "template index",
        expected: format!("< {}", model.tensors().templates.len()),
        found: index.to_string(),
    })?;
    let frames = t.frames as usize;
    Ok((clip(t.q_a, frames)?, clip(t.q_b, frames)?))
}

fn crc_of_file(path: &Path) -> Result<String> {
    let bytes = host::read_blob(path)?;
    Ok(crc_text(interaug_runtime::format::crc32(&bytes)))
}

/// `B_s` of a retarget motion: the uniform scale on every bone with
/// length, the changed bone × its factor, and the zero-length bones by the
/// model's rule (1, or under `parent` their parent joint's scale, so those
/// below the changed bone's joint follow it).
fn motion_b_s(m: &Motion, bones: &TemplateBones) -> Option<Vec<f32>> {
    let s = m.scale?;
    let mut b_s = bones.uniform(s);
    if let Some(b) = &m.bone {
        if let Some(v) = b_s.get_mut(b.bone) {
            *v = s * b.factor;
        }
    }
    bones.fill(&mut b_s);
    Some(b_s)
}

/// Checks every motion of the spec against the blob: no zero-length bone
/// changed, every `B_s` in the blob's bone-scale range.
fn check_motions(
    spec: &Spec,
    motions: &[Motion],
    ctx: &Context<'_, '_>,
    range: host::FixedRange,
    input: &str,
) -> Result<()> {
    for t in &spec.templates {
        let data = ctx.template(t)?;
        let bad: Vec<String> = spec
            .bones
            .iter()
            .filter(|b| data.bones.is_zero(b.bone))
            .map(|b| data.bones.name(b.bone))
            .collect();
        if !bad.is_empty() {
            return Err(Error::ZeroLengthBones {
                input: format!("{input} (bones)"),
                template: t.clone(),
                trained: data.bones.rule().describe(),
                bones: bad.join(", "),
            });
        }
    }
    for &s in &spec.scales {
        host::check_bone_scales(&[s], range, &format!("{input} (scales)"), "the blob's")?;
    }
    for m in motions {
        if let (Some(s), Some(b)) = (m.scale, &m.bone) {
            let what = format!("{input} ({}: scale {s} × factor {})", m.name, b.factor);
            host::check_bone_scales(&[s * b.factor], range, &what, "the blob's")?;
        }
    }
    Ok(())
}

/// Reads and checks every B motion of an adapt spec (before anything is
/// written): `[T, J, 3]` with the template's frame count `T`, finite, in
/// the blob's position range. Fills in each one's frames and CRC-32.
fn load_motions_b(
    spec: &mut Spec,
    templates: &[(String, TemplateData)],
    joints: usize,
    range: host::FixedRange,
    names: &[String],
) -> Result<Vec<(String, Clip)>> {
    let mut out = Vec::with_capacity(spec.motion_b.len());
    for m in &mut spec.motion_b {
        let clip = motion_io::read_motion_b(&m.path, joints)?;
        let frames = templates
            .iter()
            .find(|(n, _)| *n == m.template)
            .map_or(0, |(_, t)| t.q_a.frames());
        if clip.frames() != frames {
            return Err(Error::BadInput {
                what: "B motion",
                expected: format!(
                    "{}: the {frames} frames of template {} (A is adapted over the template's frames)",
                    m.path.display(),
                    m.template
                ),
                found: format!("{} frames", clip.frames()),
            });
        }
        host::check_positions(&clip, range, &m.path.display().to_string(), "q_B", names)?;
        let bytes: Vec<u8> = clip.data().iter().flat_map(|v| v.to_le_bytes()).collect();
        m.frames = frames;
        m.crc32 = crc_text(interaug_runtime::format::crc32(&bytes));
        out.push((m.name.clone(), clip));
    }
    Ok(out)
}

/// Removes the temporaries an interrupted run left (`.<name>.tmp-…`) in
/// the output folder, `motions/` (and its `.npy` folders) and `done/`.
fn remove_stale_temporaries(out: &Path) {
    let is_temp = |p: &Path| {
        p.file_name()
            .and_then(|n| n.to_str())
            .is_some_and(|n| n.starts_with('.') && n.contains(".tmp-"))
    };
    let mut dirs = vec![out.to_owned(), out.join(DONE), out.join(MOTIONS)];
    if let Ok(rd) = std::fs::read_dir(out.join(MOTIONS)) {
        dirs.extend(rd.flatten().map(|e| e.path()).filter(|p| p.is_dir()));
    }
    for d in dirs {
        let Ok(rd) = std::fs::read_dir(&d) else {
            continue;
        };
        for e in rd.flatten() {
            let p = e.path();
            if is_temp(&p) && p.is_file() {
                let _ = std::fs::remove_file(&p);
            }
        }
    }
}

/// The records of motions a previous run finished: the manifest's, then
/// `done/`'s (newer), by index.
fn previous_records(out: &Path, old: Option<&Manifest>) -> Vec<Option<Record>> {
    let mut by_index: Vec<Option<Record>> = Vec::new();
    let mut put = |r: Record| {
        let i = r.index;
        if by_index.len() <= i {
            by_index.resize(i + 1, None);
        }
        by_index[i] = Some(r);
    };
    for r in old.map(|m| m.motions.clone()).unwrap_or_default() {
        put(r);
    }
    if let Ok(rd) = std::fs::read_dir(out.join(DONE)) {
        let mut paths: Vec<PathBuf> = rd
            .flatten()
            .map(|e| e.path())
            .filter(|p| p.extension().is_some_and(|e| e == "json"))
            // Not a temporary (`.<name>.tmp-…`).
            .filter(|p| {
                p.file_name()
                    .is_some_and(|n| !n.to_string_lossy().starts_with('.'))
            })
            .collect();
        paths.sort();
        for p in paths {
            // An unreadable record is a motion to do again.
            if let Some(r) = std::fs::read(&p)
                .ok()
                .and_then(|b| serde_json::from_slice::<Record>(&b).ok())
            {
                put(r);
            }
        }
    }
    by_index
}

/// Whether `rec` is `m`'s and its files are there with their sizes.
fn finished(out: &Path, m: &Motion, rec: Option<&Record>, formats: &[Format]) -> bool {
    let Some(rec) = rec else {
        return false;
    };
    rec.name == m.name
        && rec.index == m.index
        && rec.files.len() >= formats.len()
        && rec.files.iter().all(|f| {
            std::fs::metadata(out.join(&f.path)).is_ok_and(|md| md.is_file() && md.len() == f.bytes)
        })
}

/// Writes `manifest.json` through a temporary and a rename.
fn write_manifest(out: &Path, m: &Manifest) -> Result<()> {
    let mut set = OutputSet::new();
    set.stage(&out.join(MANIFEST), &m.to_bytes()?)?;
    set.commit().map(|_| ())
}

/// Runs one motion: computes it, measures it against its template and
/// writes its files and its record (renamed into place after the files).
fn one(ctx: &Context<'_, '_>, ws: &mut Option<Box<HostWorkspace>>, m: &Motion) -> Result<Record> {
    let tpl = ctx.template(&m.template)?;
    let b_s = motion_b_s(m, &tpl.bones);
    let q_b = match m.motion_b {
        Some(k) => {
            Some(
                ctx.motions_b
                    .get(k)
                    .map(|(_, clip)| clip)
                    .ok_or_else(|| Error::BadInput {
                        what: "B motion",
                        expected: format!("B motion {k} of the spec"),
                        found: format!("{} B motions", ctx.motions_b.len()),
                    })?,
            )
        }
        None => None,
    };
    let out: RunOutput = match &ctx.engine {
        Engine::Fixed(model) => {
            let ws = ws.get_or_insert_with(host::workspace);
            let latents = m.seed.map_or(HostLatents::Zero, HostLatents::Seeded);
            host::run(
                model,
                ws,
                m.task,
                &m.template,
                b_s.as_deref(),
                q_b,
                &latents,
            )?
        }
        Engine::Float(fm, dir) => {
            let t = dir.templates.get(&m.template)?;
            let latents = match m.seed {
                Some(s) => crate::float::Latents::seeded(s, &dir.config),
                None => crate::float::Latents::zero(&dir.config),
            };
            let o = match (m.task, &b_s, q_b) {
                (Task::Retarget, Some(b_s), _) => fm.retarget(t, b_s, &latents, 0)?,
                (Task::Adapt, _, Some(q_b)) => fm.adapt(t, q_b, &latents, 0)?,
                _ => fm.generate(t, &latents, 0)?,
            };
            RunOutput {
                b_s: o.b_s,
                q_b: o.q_b,
                q_a: o.q_a,
                c_b: o.c_b.into_vec(),
            }
        }
    };
    // Adapt has no B_s: B's measured bone scales stand in (B's BVH
    // offsets), and B's E_b, of a motion the network did not make, is none.
    let (used, e_b_b) = match &out.b_s {
        Some(b) => (
            b.clone(),
            Some(metrics::e_b(&out.q_b, &ctx.parents, &tpl.len_b, b)?),
        ),
        None => (
            crate::bvh::measured_scales(&out.q_b, &tpl.q_b, &ctx.parents)?,
            None,
        ),
    };
    let ones = vec![1.0f32; tpl.len_a.len()];
    let e_b_a = metrics::e_b(&out.q_a, &ctx.parents, &tpl.len_a, &ones)?;
    let jpd = metrics::jpd(&out.q_a, &out.q_b, &tpl.q_a, &tpl.q_b, &ctx.pairs)?;

    let mut set = OutputSet::new();
    let mut files = Vec::new();
    let mut put = |set: &mut OutputSet, rel: String, bytes: Vec<u8>| -> Result<()> {
        set.stage(&ctx.out.join(&rel), &bytes)?;
        files.push(FileEntry {
            path: rel,
            bytes: bytes.len() as u64,
            crc32: crc_text(interaug_runtime::format::crc32(&bytes)),
        });
        Ok(())
    };
    for &f in &ctx.formats {
        let base = format!("{MOTIONS}/{}", m.name);
        match f {
            Format::Safetensors => {
                let rel = format!("{base}.safetensors");
                let bytes = host::output_bytes(&ctx.out.join(&rel), &out)?;
                put(&mut set, rel, bytes)?;
            }
            Format::Csv => {
                let text = motion_io::csv(&out.q_a, &out.q_b, &ctx.names, ctx.fps)?;
                put(&mut set, format!("{base}.csv"), text.into_bytes())?;
            }
            Format::C3d => {
                let bytes = motion_io::c3d(&out.q_a, &out.q_b, &ctx.names, ctx.fps)?;
                put(&mut set, format!("{base}.c3d"), bytes)?;
            }
            Format::Bvh => {
                let skeleton = ctx.skeleton.as_ref().ok_or_else(|| Error::BadInput {
                    what: "--format bvh",
                    expected: "a BVH skeleton".into(),
                    found: "none".into(),
                })?;
                let texts =
                    crate::bvh::pair(skeleton, &ctx.parents, &out, &tpl.q_a, &tpl.q_b, ctx.fps)?;
                for (file, text) in crate::bvh::FILES.iter().zip(texts) {
                    put(&mut set, format!("{base}/{file}"), text.into_bytes())?;
                }
            }
            Format::Npy => {
                let mut arrays = vec![
                    ("q_A", out.q_a.shape().to_vec(), out.q_a.data()),
                    ("q_B", out.q_b.shape().to_vec(), out.q_b.data()),
                ];
                if let Some(b) = &out.b_s {
                    arrays.push(("b_s", vec![b.len()], b));
                }
                for (key, shape, data) in arrays {
                    let bytes = motion_io::npy(&shape, data)?;
                    put(&mut set, format!("{base}/{key}.npy"), bytes)?;
                }
            }
        }
    }
    let rec = Record {
        index: m.index,
        name: m.name.clone(),
        spec_line: m.line.clone(),
        template: m.template.clone(),
        task: m.task.name().to_owned(),
        scale: m.scale,
        bone: m.bone.clone(),
        seed: m.seed,
        motion_b: m
            .motion_b
            .and_then(|k| ctx.motions_b.get(k))
            .map(|(name, _)| name.clone()),
        b_scale_mean: tpl.bones.asked(&used),
        b_s: used,
        frames: out.q_a.frames(),
        e_b_b_mm: e_b_b.map(|e| 1e3 * e),
        e_b_a_mm: 1e3 * e_b_a,
        jpd_mm: 1e3 * jpd,
        files,
    };
    let json = serde_json::to_vec_pretty(&rec).map_err(|e| Error::BadInput {
        what: "motion record",
        expected: "serializable".into(),
        found: e.to_string(),
    })?;
    // Staged last, so renamed last: a record means its files are in place.
    set.stage(&ctx.out.join(DONE).join(format!("{}.json", m.name)), &json)?;
    set.commit()?;
    Ok(rec)
}

/// A spec checked against the blob, without running (`--list`).
#[derive(Clone, Debug)]
pub struct Plan {
    /// The normalized spec.
    pub spec: Spec,
    /// The motions of the shard, in order.
    pub motions: Vec<Motion>,
}

/// Joint names: `--config`'s, else the float model folder's, else none.
fn joint_names(o: &Options, float: Option<&ModelDir>, joints: usize) -> Result<Vec<String>> {
    let names = match (&o.config, float) {
        (Some(path), _) => crate::files::Config::load(path)?.joint_names,
        (None, Some(dir)) => dir.config.joint_names.clone(),
        (None, None) => Vec::new(),
    };
    if !names.is_empty() && names.len() != joints {
        return Err(Error::BadInput {
            what: "--config",
            expected: format!("a config with {joints} joints, like the blob"),
            found: format!("{} joint names", names.len()),
        });
    }
    Ok(names)
}

/// Runs `o` (all of the spec, or its shard) into `o.out`, skipping the
/// motions a previous run of the same command finished ([module
/// docs](self)). A folder that holds another run (another spec, blob,
/// backend, formats, joint names or shard) or files that are no augment
/// output is refused before anything is written.
pub fn run(o: &Options) -> Result<Summary> {
    run_inner(o, false).map(|(_, s)| s)
}

/// The plan of `o`: its spec checked against the blob and expanded, and
/// the motions of its shard; nothing is written.
pub fn plan(o: &Options) -> Result<Plan> {
    run_inner(o, true).map(|(p, _)| p)
}

fn run_inner(o: &Options, plan_only: bool) -> Result<(Plan, Summary)> {
    if o.formats.is_empty() {
        return Err(Error::Spec {
            input: "--format".into(),
            reason: "no format given".into(),
        });
    }
    if let Some((_, f)) = o
        .formats
        .iter()
        .enumerate()
        .find(|(i, f)| o.formats[..*i].contains(f))
    {
        return Err(Error::Spec {
            input: "--format".into(),
            reason: format!("{} is given twice", f.name()),
        });
    }
    // No output may be an input.
    let mut inputs: Vec<(String, PathBuf)> = vec![("the blob".into(), o.blob.clone())];
    inputs.extend(o.spec_file.iter().map(|p| ("--spec".to_owned(), p.clone())));
    inputs.extend(o.config.iter().map(|p| ("--config".to_owned(), p.clone())));
    if let Some(d) = &o.float {
        inputs.extend(crate::files::model_files(d));
    }
    for m in o.spec.motion_b.iter().flatten() {
        inputs.push((format!("B motion {}", m.file), m.path.clone()));
    }
    if !plan_only {
        let resolved = safe_write::resolve(&o.out);
        if let Some((what, p)) = inputs
            .iter()
            .find(|(_, p)| safe_write::resolve(p).starts_with(&resolved))
        {
            return Err(Error::Augment {
                dir: o.out.clone(),
                reason: format!(
                    "--out holds {what} ({}), an input; write into another folder",
                    p.display()
                ),
            });
        }
        if o.out.exists() && !o.out.is_dir() {
            return Err(Error::Augment {
                dir: o.out.clone(),
                reason: "--out is a file, not a folder".into(),
            });
        }
    }

    let bytes = host::read_blob(&o.blob)?;
    let model = host::load(&bytes, &o.blob)?;
    let float = o.float.as_deref().map(ModelDir::load).transpose()?;
    let j = model.sizes().joints;
    if let Some(dir) = &float {
        if dir.config.joints != j {
            return Err(Error::BadInput {
                what: "--float",
                expected: format!("a model folder with the blob's {j} joints"),
                found: format!("{} joints in {}", dir.config.joints, dir.path.display()),
            });
        }
    }
    let names = joint_names(o, float.as_ref(), j)?;
    let blob_templates: Vec<String> = model
        .tensors()
        .templates
        .iter()
        .map(|t| t.name.to_owned())
        .collect();
    let mut spec = o
        .spec
        .resolve(&o.spec_input, &blob_templates, &names, j.saturating_sub(1))?;
    let motions = spec.expand()?;

    let parents = host::parents(&model);
    let pairs: Vec<[usize; 2]> = model
        .config()
        .contact_pairs
        .chunks_exact(2)
        .map(|p| [usize::from(p[0]), usize::from(p[1])])
        .collect();
    let mut templates = Vec::new();
    for t in &spec.templates {
        let (q_a, q_b, bones) = match &float {
            Some(dir) => {
                let tpl = dir.templates.get(t)?;
                (
                    tpl.q_a.clone(),
                    tpl.q_b.clone(),
                    TemplateBones::of_template(tpl, &dir.config)?,
                )
            }
            None => {
                let (a, b) = blob_template(&model, host::template_index(&model, t)?)?;
                (a, b, host::template_bones(&model, t, &names)?)
            }
        };
        let len_a = metrics::bone_lengths(&q_a, 0, &parents)?;
        let len_b = metrics::bone_lengths(&q_b, 0, &parents)?;
        templates.push((
            t.clone(),
            TemplateData {
                bones,
                q_a,
                q_b,
                len_a,
                len_b,
            },
        ));
    }
    let motions_b = load_motions_b(
        &mut spec,
        &templates,
        j,
        host::position_range(&model),
        &names,
    )?;
    let engine = match &float {
        Some(dir) => Engine::Float(Box::new(FloatModel::new(&dir.config, &dir.weights)), dir),
        None => Engine::Fixed(&model),
    };
    let skeleton = if o.formats.contains(&Format::Bvh) {
        Some(crate::bvh::Skeleton::new(&parents, &names)?)
    } else {
        None
    };
    let ctx = Context {
        engine,
        skeleton,
        templates,
        parents,
        pairs,
        names: names.clone(),
        fps: model.config().fps,
        out: o.out.clone(),
        formats: o.formats.clone(),
        motions_b,
    };
    check_motions(
        &spec,
        &motions,
        &ctx,
        host::bone_scale_range(&model),
        &o.spec_input,
    )?;

    let total = motions.len();
    let mine: Vec<&Motion> = motions.iter().filter(|m| o.shard.has(m.index)).collect();
    let in_shard = mine.len();
    let header = model.header();
    let identity = Identity {
        spec: spec.clone(),
        motions_total: total,
        blob: BlobId {
            crc32: crc_text(header.crc),
            format_version: header.version,
            payload_bytes: header.payload_len,
        },
        backend: match &o.float {
            None => Backend {
                path: "fixed-point".into(),
                float_model: None,
            },
            Some(d) => Backend {
                path: "float".into(),
                float_model: Some(FloatId {
                    config_crc32: crc_of_file(&d.join(CONFIG_FILE))?,
                    weights_crc32: crc_of_file(&d.join(crate::files::WEIGHTS_FILE))?,
                    templates_crc32: crc_of_file(&d.join(crate::files::TEMPLATES_FILE))?,
                }),
            },
        },
        formats: o.formats.iter().map(|f| f.name().to_owned()).collect(),
        joint_names: names,
    };
    let mut summary = Summary {
        total,
        in_shard,
        skipped: 0,
        ran: 0,
        seconds: 0.0,
        jobs: o.jobs.max(1),
        manifest: o.out.join(MANIFEST),
    };
    if plan_only {
        let motions = mine.into_iter().cloned().collect();
        return Ok((Plan { spec, motions }, summary));
    }

    // One run writes a folder at a time; the lock goes (after an error
    // too) when `lock` is dropped.
    let lock = lock::Lock::acquire(&o.out, "augment", o.break_lock)?;
    // The folder: new, empty, or this run's.
    let old = Manifest::read(&o.out)?;
    match &old {
        Some(m) => {
            if let Some(d) = m.differs(&identity) {
                return Err(Error::Augment {
                    dir: o.out.clone(),
                    reason: format!(
                        "holds an augment run that differs in {d}; use another --out, or remove the folder to start over"
                    ),
                });
            }
            if m.shard != o.shard {
                return Err(Error::Augment {
                    dir: o.out.clone(),
                    reason: format!(
                        "holds shard {} of this spec, not {}; give each shard its own --out",
                        m.shard, o.shard
                    ),
                });
            }
        }
        None => {
            // The lock, and a temporary of a run killed before its first
            // manifest was in place, are no strangers.
            let stray = std::fs::read_dir(&o.out)
                .map(|rd| {
                    rd.flatten().any(|e| {
                        let n = e.file_name();
                        let n = n.to_string_lossy();
                        n != lock::LOCK && !(n.starts_with('.') && n.contains(".tmp-"))
                    })
                })
                .unwrap_or(false);
            if stray {
                return Err(Error::Augment {
                    dir: o.out.clone(),
                    reason: format!(
                        "is not empty and has no {MANIFEST}: not an augment output; choose a new or empty folder"
                    ),
                });
            }
        }
    }
    remove_stale_temporaries(&o.out);
    let previous = previous_records(&o.out, old.as_ref());
    let mut records: Vec<Record> = Vec::with_capacity(in_shard);
    let mut todo: Vec<&Motion> = Vec::new();
    for m in mine {
        let rec = previous.get(m.index).and_then(Option::as_ref);
        if finished(&o.out, m, rec, &o.formats) {
            records.extend(rec.cloned());
        } else {
            todo.push(m);
        }
    }
    summary.skipped = records.len();
    let manifest_of = |records: &[Record], complete: bool| {
        let mut motions = records.to_vec();
        motions.sort_by_key(|r| r.index);
        Manifest {
            format: FORMAT.to_owned(),
            complete,
            identity: identity.clone(),
            shard: o.shard,
            motions_in_shard: in_shard,
            motions,
        }
    };
    if !todo.is_empty() || old.as_ref().is_none_or(|m| !m.complete) {
        // The run's identity is on disk before anything else of it, so a
        // run killed from here on leaves a folder that resumes.
        write_manifest(&o.out, &manifest_of(&records, false))?;
    }
    for d in [o.out.join(MOTIONS), o.out.join(DONE)] {
        std::fs::create_dir_all(&d)
            .map_err(|e| safe_write::write_error(&d, format!("cannot create the folder: {e}")))?;
    }

    let started = Instant::now();
    if !todo.is_empty() {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(o.jobs.max(1))
            .build()
            .map_err(|e| Error::BadInput {
                what: "--jobs",
                expected: "a number of threads the system can start".into(),
                found: e.to_string(),
            })?;
        let progress = Mutex::new(if o.progress {
            Progress::new("augmenting", todo.len(), "motions").with_eta()
        } else {
            Progress::quiet("augmenting", todo.len(), "motions")
        });
        let done: Mutex<Vec<Record>> = Mutex::new(Vec::with_capacity(todo.len()));
        let result = pool.install(|| {
            todo.par_iter().try_for_each(|m| {
                lock.check()?;
                // One workspace per worker thread, reused for its motions.
                let rec = WORKSPACE.with(|ws| one(&ctx, &mut ws.borrow_mut(), m))?;
                if let Ok(mut d) = done.lock() {
                    d.push(rec);
                }
                if let Ok(mut p) = progress.lock() {
                    p.tick();
                }
                Ok::<(), Error>(())
            })
        });
        if let Ok(p) = progress.into_inner() {
            p.finish();
        }
        result?;
        records.extend(done.into_inner().unwrap_or_default());
        summary.ran = todo.len();
    }
    summary.seconds = started.elapsed().as_secs_f64();
    lock.check()?;
    write_manifest(&o.out, &manifest_of(&records, true))?;
    // The manifest lists every record now.
    let done_dir = o.out.join(DONE);
    for r in &records {
        let _ = std::fs::remove_file(done_dir.join(format!("{}.json", r.name)));
    }
    let _ = std::fs::remove_dir(&done_dir);
    drop(lock);
    let motions = Vec::new();
    Ok((Plan { spec, motions }, summary))
}
