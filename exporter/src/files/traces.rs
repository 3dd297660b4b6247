//! `traces.safetensors` and `calibration.safetensors`: the reference's golden
//! float traces and the exporter's calibration inputs (fixtures/README.md,
//! "traces.safetensors" and "calibration.safetensors").
//!
//! The header's `__metadata__` holds `cases`, a JSON array describing each
//! case; the tensors of case `<name>` are `<name>.<what>`. Two readers share
//! one parser:
//!
//! | reader | reads | requires |
//! |---|---|---|
//! | [`Traces::load`] (golden traces) | inputs, outputs, intermediates | the task's inputs; `q_b`, `c_b`, `q_a` (and `b_s` unless adapt); `ggru{k}.*` when `steps_traced > 0` |
//! | [`Calibration::load`] (calibration inputs) | inputs only | the task's inputs (`b_s_in` for retarget, `q_b_in` for adapt); outputs and intermediates are never read |
//!
//! In both, the latents `z_s`, `z_b`, `z_a` may be omitted: they are then
//! derived from the case metadata, zeros for `latents = "zero"` and
//! [`Latents::seeded`] (the runtime's own sampler, docs/SAMPLER.md) for
//! `latents = "seeded"`. A latent that is present must equal that value
//! exactly, so a file cannot say one thing in its metadata and another in its
//! tensors. Every tensor read is checked for dtype, the shape the model and
//! the case's template imply, and finite values.

use std::path::Path;

use serde::Deserialize;

use crate::error::{Error, Result};
use crate::files::config::Config;
use crate::files::templates::Templates;
use crate::files::tensor_file::{TensorFile, TensorView};
use crate::files::ModelDir;
use crate::float::{FloatModel, Latents, RolloutTrace, Task};
use crate::tensor::{Clip, Matrix};

/// Where a case's latents came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LatentSource {
    /// All latents are zero (the prior's mean motion).
    Zero,
    /// The latents are the sampler's values for the case's seed.
    Seeded,
}

/// One entry of the `cases` metadata.
#[derive(Clone, Debug, PartialEq, Deserialize)]
pub struct CaseInfo {
    /// Unique name; the prefix of the case's tensor keys.
    pub name: String,
    /// The task run.
    pub task: Task,
    /// The template used.
    pub template: String,
    /// Zero or seeded latents.
    pub latents: LatentSource,
    /// The sampler seed (`Some` exactly for seeded cases).
    pub seed: Option<u64>,
    /// The skeleton change in words (informational).
    #[serde(default)]
    pub scale: Option<String>,
    /// `S`, how many rollout steps have their intermediates stored; 0 when
    /// the case stores none (no `ggru{k}.*` keys).
    pub steps_traced: usize,
}

impl CaseInfo {
    /// The full latents the metadata stands for: zeros, or the sampler's
    /// values for the seed (the values the runtime's `Latents::Seeded` uses).
    pub fn derived_latents(&self, config: &Config) -> Latents {
        match (self.latents, self.seed) {
            (LatentSource::Seeded, Some(seed)) => Latents::seeded(seed, config),
            // The reader rejects `seeded` without a seed.
            _ => Latents::zero(config),
        }
    }
}

/// The inputs of one case: what its task is run with. This is all a
/// calibration case holds, and the input half of a [`TraceCase`].
#[derive(Clone, Debug, PartialEq)]
pub struct CaseInputs {
    /// Its metadata.
    pub info: CaseInfo,
    /// `z_s`, `[d_z]` (generate only); stored or derived from the metadata.
    pub z_s: Option<Vec<f32>>,
    /// `z_B`, `[J, d_h]` (generate, retarget); stored or derived.
    pub z_b: Option<Matrix>,
    /// `z_A`, `[J, d_h]` (all tasks); stored or derived.
    pub z_a: Matrix,
    /// Input bone scales `[J − 1]` (retarget).
    pub b_s_in: Option<Vec<f32>>,
    /// Input keyframed B motion `[T', J, 3]` (adapt).
    pub q_b_in: Option<Clip>,
}

/// The case's latents with zeros for those its task does not use.
fn full_latents(
    config: &Config,
    z_s: Option<&Vec<f32>>,
    z_b: Option<&Matrix>,
    z_a: &Matrix,
) -> Latents {
    let mut latents = Latents::zero(config);
    if let Some(z_s) = z_s {
        latents.z_s.clone_from(z_s);
    }
    if let Some(z_b) = z_b {
        latents.z_b.clone_from(z_b);
    }
    latents.z_a.clone_from(z_a);
    latents
}

impl CaseInputs {
    /// The case's latents, with zeros for those its task does not use.
    pub fn latents(&self, config: &Config) -> Latents {
        full_latents(config, self.z_s.as_ref(), self.z_b.as_ref(), &self.z_a)
    }
}

/// One golden case: the inputs it was run with and what the reference got.
#[derive(Clone, Debug, PartialEq)]
pub struct TraceCase {
    /// Its metadata.
    pub info: CaseInfo,
    /// `z_s`, `[d_z]` (generate only); stored or derived from the metadata.
    pub z_s: Option<Vec<f32>>,
    /// `z_B`, `[J, d_h]` (generate, retarget); stored or derived.
    pub z_b: Option<Matrix>,
    /// `z_A`, `[J, d_h]` (all tasks); stored or derived.
    pub z_a: Matrix,
    /// Input bone scales `[J − 1]` (retarget).
    pub b_s_in: Option<Vec<f32>>,
    /// Input keyframed B motion `[T, J, 3]` (adapt).
    pub q_b_in: Option<Clip>,
    /// `B_s`, `[J − 1]` (generate: MLP2's output; retarget: the input).
    pub b_s: Option<Vec<f32>>,
    /// B's motion `[T, J, 3]`.
    pub q_b: Clip,
    /// `c_B`, `[J, d_c]`.
    pub c_b: Matrix,
    /// A's motion `[T, J, 3]`.
    pub q_a: Clip,
    /// G-GRU1's first `S` steps (`None` for adapt and when `S = 0`).
    pub ggru1: Option<RolloutTrace>,
    /// G-GRU2's first `S` steps (`None` when `S = 0`).
    pub ggru2: Option<RolloutTrace>,
}

impl TraceCase {
    /// The case's latents, with zeros for those its task does not use.
    pub fn latents(&self, config: &Config) -> Latents {
        full_latents(config, self.z_s.as_ref(), self.z_b.as_ref(), &self.z_a)
    }
}

/// All cases of a golden traces file, in file order.
#[derive(Clone, Debug, PartialEq)]
pub struct Traces {
    /// The cases.
    pub cases: Vec<TraceCase>,
}

impl Traces {
    /// Reads the golden traces at `path` for a model with `config` and
    /// `templates`: every case's inputs and outputs must be there (latents
    /// may be derived, intermediates only for `steps_traced > 0`).
    pub fn load(path: &Path, config: &Config, templates: &Templates) -> Result<Self> {
        Self::from_file(&TensorFile::read(path)?, config, templates)
    }

    /// Parses traces from bytes; `path` is used in messages only.
    pub fn from_bytes(
        bytes: Vec<u8>,
        path: &Path,
        config: &Config,
        templates: &Templates,
    ) -> Result<Self> {
        Self::from_file(&TensorFile::from_bytes(bytes, path), config, templates)
    }

    fn from_file(file: &TensorFile, config: &Config, templates: &Templates) -> Result<Self> {
        let t = file.parse()?;
        let cases = read_cases(file, &t, config, templates)?
            .into_iter()
            .map(|(inputs, frames)| read_outputs(&t, config, frames, inputs))
            .collect::<Result<_>>()?;
        Ok(Self { cases })
    }
}

/// The cases of a calibration file, inputs only, in file order.
#[derive(Clone, Debug, PartialEq)]
pub struct Calibration {
    /// The cases.
    pub cases: Vec<CaseInputs>,
}

impl Calibration {
    /// Reads the inputs of every case at `path` (a calibration file, or any
    /// traces file: outputs and intermediates are neither needed nor read).
    pub fn load(path: &Path, config: &Config, templates: &Templates) -> Result<Self> {
        Self::from_file(&TensorFile::read(path)?, config, templates)
    }

    /// Parses calibration inputs from bytes; `path` is used in messages only.
    pub fn from_bytes(
        bytes: Vec<u8>,
        path: &Path,
        config: &Config,
        templates: &Templates,
    ) -> Result<Self> {
        Self::from_file(&TensorFile::from_bytes(bytes, path), config, templates)
    }

    fn from_file(file: &TensorFile, config: &Config, templates: &Templates) -> Result<Self> {
        let t = file.parse()?;
        let cases = read_cases(file, &t, config, templates)?
            .into_iter()
            .map(|(inputs, _)| inputs)
            .collect();
        Ok(Self { cases })
    }

    /// The Rust float path's outputs for every case, as golden-format traces
    /// without intermediates: what the fixed-point runtime is compared with
    /// on calibration cases ([`crate::quant::quantize_auto`]). The float path
    /// agrees with the PyTorch reference to 1e-5
    /// (`tests/tests/float_vs_reference.rs`).
    pub fn float_traces(&self, model: &ModelDir) -> Result<Traces> {
        let float = FloatModel::new(&model.config, &model.weights);
        let mut cases = Vec::with_capacity(self.cases.len());
        for c in &self.cases {
            let template = model.templates.get(&c.info.template)?;
            let latents = c.latents(&model.config);
            let missing = |what: &'static str| Error::BadInput {
                what,
                expected: format!("an input of case `{}`", c.info.name),
                found: "none".into(),
            };
            let out = match c.info.task {
                Task::Generate => float.generate(template, &latents, 0)?,
                Task::Retarget => {
                    let b_s = c.b_s_in.as_deref().ok_or_else(|| missing("b_s_in"))?;
                    float.retarget(template, b_s, &latents, 0)?
                }
                Task::Adapt => {
                    let q_b = c.q_b_in.as_ref().ok_or_else(|| missing("q_b_in"))?;
                    float.adapt(template, q_b, &latents, 0)?
                }
            };
            let mut info = c.info.clone();
            info.steps_traced = 0;
            cases.push(TraceCase {
                info,
                z_s: c.z_s.clone(),
                z_b: c.z_b.clone(),
                z_a: c.z_a.clone(),
                b_s_in: c.b_s_in.clone(),
                q_b_in: c.q_b_in.clone(),
                b_s: out.b_s,
                q_b: out.q_b,
                c_b: out.c_b,
                q_a: out.q_a,
                ggru1: None,
                ggru2: None,
            });
        }
        Ok(Traces { cases })
    }
}

/// Parses and checks the `cases` metadata and reads every case's inputs;
/// each comes with its template's frame count.
fn read_cases(
    file: &TensorFile,
    t: &TensorView<'_>,
    config: &Config,
    templates: &Templates,
) -> Result<Vec<(CaseInputs, usize)>> {
    let path = t.path().to_owned();
    let meta = file.metadata()?;
    let cases_json = meta
        .get("cases")
        .ok_or_else(|| Error::MissingCases { path: path.clone() })?;
    let infos: Vec<CaseInfo> = serde_json::from_str(cases_json).map_err(|source| Error::Json {
        path: path.clone(),
        what: "the `cases` metadata",
        source,
    })?;
    let mut cases: Vec<(CaseInputs, usize)> = Vec::with_capacity(infos.len());
    for info in infos {
        let bad = |reason: String| Error::BadCase {
            path: path.clone(),
            case: info.name.clone(),
            reason,
        };
        if cases.iter().any(|(c, _)| c.info.name == info.name) {
            return Err(bad("the name is used twice".into()));
        }
        match (info.latents, info.seed) {
            (LatentSource::Seeded, None) => {
                return Err(bad("latents are `seeded` but `seed` is null".into()))
            }
            (LatentSource::Zero, Some(seed)) => {
                return Err(bad(format!(
                    "latents are `zero` but `seed` is {seed} (must be null)"
                )))
            }
            _ => {}
        }
        let template = templates
            .get(&info.template)
            .map_err(|e| bad(e.to_string()))?;
        let frames = template.frames();
        if info.steps_traced > frames {
            return Err(bad(format!(
                "steps_traced = {} exceeds the template's {frames} frames",
                info.steps_traced
            )));
        }
        cases.push((read_inputs(t, config, info)?, frames));
    }
    Ok(cases)
}

/// A latent: the stored tensor `key` if present (which must equal `derived`
/// exactly), else `derived`.
fn latent(
    t: &TensorView<'_>,
    info: &CaseInfo,
    key: &str,
    shape: &[usize],
    derived: &[f32],
) -> Result<Vec<f32>> {
    if !t.contains(key) {
        return Ok(derived.to_vec());
    }
    let stored = t.f32(key, shape)?;
    if let Some(i) = stored.iter().zip(derived).position(|(a, b)| a != b) {
        let source = match info.seed {
            Some(seed) => format!("the sampler's value for seed {seed}, docs/SAMPLER.md"),
            None => "latents are `zero`".to_owned(),
        };
        return Err(Error::BadCase {
            path: t.path().to_owned(),
            case: info.name.clone(),
            reason: format!(
                "`{key}` has {} at flat index {i}, but the metadata implies {} ({source})",
                stored[i], derived[i]
            ),
        });
    }
    Ok(stored)
}

fn read_inputs(t: &TensorView<'_>, config: &Config, info: CaseInfo) -> Result<CaseInputs> {
    let j = config.joints;
    let h = config.hidden;
    let n = &info.name;
    let key = |what: &str| format!("{n}.{what}");
    let derived = info.derived_latents(config);
    let z_s = || {
        latent(
            t,
            &info,
            &key("z_s"),
            &[config.skeleton_latent],
            &derived.z_s,
        )
    };
    let z_b = || -> Result<Matrix> {
        let v = latent(t, &info, &key("z_b"), &[j, h], derived.z_b.data())?;
        Matrix::from_vec(j, h, v)
    };
    let z_a = Matrix::from_vec(
        j,
        h,
        latent(t, &info, &key("z_a"), &[j, h], derived.z_a.data())?,
    )?;
    let (z_s, z_b, b_s_in, q_b_in) = match info.task {
        Task::Generate => (Some(z_s()?), Some(z_b()?), None, None),
        Task::Retarget => (
            None,
            Some(z_b()?),
            Some(t.vector(&key("b_s_in"), config.bones())?),
            None,
        ),
        Task::Adapt => (
            None,
            None,
            None,
            Some(t.clip_any_length(&key("q_b_in"), j)?),
        ),
    };
    Ok(CaseInputs {
        info,
        z_s,
        z_b,
        z_a,
        b_s_in,
        q_b_in,
    })
}

/// The outputs (and, for `steps_traced > 0`, the intermediates) of a golden
/// case whose template has `frames` frames.
fn read_outputs(
    t: &TensorView<'_>,
    config: &Config,
    frames: usize,
    inputs: CaseInputs,
) -> Result<TraceCase> {
    let j = config.joints;
    let h = config.hidden;
    let CaseInputs {
        info,
        z_s,
        z_b,
        z_a,
        b_s_in,
        q_b_in,
    } = inputs;
    let n = &info.name;
    let key = |what: &str| format!("{n}.{what}");
    let b_s = match info.task {
        Task::Generate | Task::Retarget => Some(t.vector(&key("b_s"), config.bones())?),
        Task::Adapt => None,
    };
    let q_b_frames = q_b_in.as_ref().map_or(frames, Clip::frames);
    let q_b = t.clip(&key("q_b"), q_b_frames, j)?;
    let c_b = t.matrix(&key("c_b"), j, config.condition)?;
    let q_a = t.clip(&key("q_a"), frames, j)?;
    let s = info.steps_traced;
    let rollout = |k: u8| -> Result<Option<RolloutTrace>> {
        if s == 0 {
            return Ok(None);
        }
        let stack =
            |what: &str, width: usize| t.stack(&key(&format!("ggru{k}.{what}")), [s, j, width]);
        Ok(Some(RolloutTrace {
            joints: j,
            hidden: h,
            steps: s,
            h: stack("h", h)?,
            r: stack("r", h)?,
            u: stack("u", h)?,
            c: stack("c", h)?,
            delta: stack("delta", 3)?,
        }))
    };
    let ggru1 = match info.task {
        Task::Adapt => None,
        Task::Generate | Task::Retarget => rollout(1)?,
    };
    let ggru2 = rollout(2)?;
    Ok(TraceCase {
        info,
        z_s,
        z_b,
        z_a,
        b_s_in,
        q_b_in,
        b_s,
        q_b,
        c_b,
        q_a,
        ggru1,
        ggru2,
    })
}
