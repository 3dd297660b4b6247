//! `traces.safetensors`: the reference's golden float traces
//! (fixtures/README.md, "traces.safetensors").
//!
//! The header's `__metadata__` holds `cases`, a JSON array describing each
//! case; the tensors of case `<name>` are `<name>.<what>`. Loading checks
//! that every tensor a case's task needs is there with the shape the model
//! and the case's template imply.

use std::path::Path;

use serde::Deserialize;

use crate::error::{Error, Result};
use crate::files::config::Config;
use crate::files::templates::Templates;
use crate::files::tensor_file::{TensorFile, TensorView};
use crate::float::{Latents, RolloutTrace, Task};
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
    /// `S`, how many rollout steps have their intermediates stored.
    pub steps_traced: usize,
}

/// One golden case: the inputs it was run with and what the reference got.
#[derive(Clone, Debug, PartialEq)]
pub struct TraceCase {
    /// Its metadata.
    pub info: CaseInfo,
    /// `z_s`, `[d_z]` (generate only).
    pub z_s: Option<Vec<f32>>,
    /// `z_B`, `[J, d_h]` (generate, retarget).
    pub z_b: Option<Matrix>,
    /// `z_A`, `[J, d_h]` (all tasks).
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
    /// G-GRU1's first `S` steps (not for adapt).
    pub ggru1: Option<RolloutTrace>,
    /// G-GRU2's first `S` steps.
    pub ggru2: RolloutTrace,
}

impl TraceCase {
    /// The case's latents, with zeros for those its task does not use.
    pub fn latents(&self, config: &Config) -> Latents {
        let mut latents = Latents::zero(config);
        if let Some(z_s) = &self.z_s {
            latents.z_s.clone_from(z_s);
        }
        if let Some(z_b) = &self.z_b {
            latents.z_b.clone_from(z_b);
        }
        latents.z_a.clone_from(&self.z_a);
        latents
    }
}

/// All cases of a traces file, in file order.
#[derive(Clone, Debug, PartialEq)]
pub struct Traces {
    /// The cases.
    pub cases: Vec<TraceCase>,
}

impl Traces {
    /// Reads `traces.safetensors` at `path` for a model with `config` and
    /// `templates`.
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
        let path = t.path().to_owned();
        let meta = file.metadata()?;
        let cases_json = meta
            .get("cases")
            .ok_or_else(|| Error::MissingCases { path: path.clone() })?;
        let infos: Vec<CaseInfo> =
            serde_json::from_str(cases_json).map_err(|source| Error::Json {
                path: path.clone(),
                what: "the `cases` metadata",
                source,
            })?;
        let mut cases = Vec::with_capacity(infos.len());
        for info in infos {
            let bad = |reason: String| Error::BadCase {
                path: path.clone(),
                case: info.name.clone(),
                reason,
            };
            if cases.iter().any(|c: &TraceCase| c.info.name == info.name) {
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
            if info.steps_traced > template.frames() {
                return Err(bad(format!(
                    "steps_traced = {} exceeds the template's {} frames",
                    info.steps_traced,
                    template.frames()
                )));
            }
            cases.push(read_case(&t, config, template.frames(), info)?);
        }
        Ok(Self { cases })
    }
}

fn read_case(
    t: &TensorView<'_>,
    config: &Config,
    frames: usize,
    info: CaseInfo,
) -> Result<TraceCase> {
    let j = config.joints;
    let h = config.hidden;
    let n = &info.name;
    let key = |what: &str| format!("{n}.{what}");
    let (z_s, z_b, b_s_in, q_b_in, b_s) = match info.task {
        Task::Generate => (
            Some(t.vector(&key("z_s"), config.skeleton_latent)?),
            Some(t.matrix(&key("z_b"), j, h)?),
            None,
            None,
            Some(t.vector(&key("b_s"), config.bones())?),
        ),
        Task::Retarget => (
            None,
            Some(t.matrix(&key("z_b"), j, h)?),
            Some(t.vector(&key("b_s_in"), config.bones())?),
            None,
            Some(t.vector(&key("b_s"), config.bones())?),
        ),
        Task::Adapt => (
            None,
            None,
            None,
            Some(t.clip_any_length(&key("q_b_in"), j)?),
            None,
        ),
    };
    let q_b_frames = q_b_in.as_ref().map_or(frames, Clip::frames);
    let q_b = t.clip(&key("q_b"), q_b_frames, j)?;
    let c_b = t.matrix(&key("c_b"), j, config.condition)?;
    let q_a = t.clip(&key("q_a"), frames, j)?;
    let z_a = t.matrix(&key("z_a"), j, h)?;
    let rollout = |k: u8| -> Result<RolloutTrace> {
        let s = info.steps_traced;
        let stack =
            |what: &str, width: usize| t.stack(&key(&format!("ggru{k}.{what}")), [s, j, width]);
        Ok(RolloutTrace {
            joints: j,
            hidden: h,
            steps: s,
            h: stack("h", h)?,
            r: stack("r", h)?,
            u: stack("u", h)?,
            c: stack("c", h)?,
            delta: stack("delta", 3)?,
        })
    };
    let ggru1 = match info.task {
        Task::Adapt => None,
        Task::Generate | Task::Retarget => Some(rollout(1)?),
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
