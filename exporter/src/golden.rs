//! Golden cases for firmware: the integer inputs of trace cases and the
//! [`Digest`] of what the runtime emits for them on this host.
//!
//! `interaug golden <blob> --traces <file> -o <cases>` writes the file that
//! the firmware under `firmware/` embeds beside the blob. The firmware runs
//! every case with the same integer inputs and the same digest and exits
//! non-zero on the first mismatch, so "the same bits on the host and on a
//! Cortex-M" is checked, not assumed.
//!
//! # The cases file (all integers little-endian)
//!
//! | field | type |
//! |---|---|
//! | magic | `b"IAGC"` |
//! | version | `u16` = [`GOLDEN_VERSION`] |
//! | case count | `u16` |
//! | blob CRC-32 (the blob header's) | `u32` |
//! | joints `J` | `u16` |
//! | then per case: | |
//! | name length, name | `u8`, UTF-8 bytes |
//! | task | `u8`: 0 generate, 1 retarget, 2 adapt |
//! | template index | `u16` |
//! | latents | `u8`: 0 zero, 1 seeded; then the seed, `u64` (0 for zero) |
//! | `B_s` count `n`, its fraction bits, values | `u16`, `u8`, `n × i16` (retarget; `n = 0` otherwise) |
//! | adaptation input frames `F`, values | `u32`, `F·J·3 × i16` at the blob's `pos_frac` (adapt; `F = 0` otherwise) |
//! | frames of A, frames of B the host saw | `u32`, `u32` |
//! | digest | `u64` ([`Digest`]) |
//!
//! The integer inputs are the host's own conversions (`host::to_fixed`,
//! round half up), so both sides start from the same bits.

use interaug_runtime::digest::Digest;
use interaug_runtime::{FrameSource, Latents};

use crate::error::{Error, Result};
use crate::files::{TraceCase, Traces};
use crate::float::Task;
use crate::host::{self, HostModel};

/// Version of the cases file layout.
pub const GOLDEN_VERSION: u16 = 1;

/// One case, ready for the firmware.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct GoldenCase {
    /// Trace case name.
    pub name: String,
    /// Task.
    pub task: Task,
    /// Template index in the blob.
    pub template: u16,
    /// Sampler seed (`None`: zero latents).
    pub seed: Option<u64>,
    /// `B_s` for retarget, at `b_s_frac` fraction bits.
    pub b_s: Vec<i16>,
    /// Fraction bits of `b_s`.
    pub b_s_frac: u8,
    /// Adaptation input, `[F, J, 3]` at `pos_frac`.
    pub q_b: Vec<i16>,
    /// Frames of A emitted on the host.
    pub frames_a: u32,
    /// Frames of B emitted on the host.
    pub frames_b: u32,
    /// The host's digest.
    pub digest: u64,
}

struct Frames<'v> {
    values: &'v [i16],
    frame_len: usize,
}

impl FrameSource for Frames<'_> {
    fn frames(&self) -> u32 {
        (self.values.len() / self.frame_len.max(1)) as u32
    }
    fn read(&mut self, t: u32, out: &mut [i16]) {
        let at = t as usize * self.frame_len;
        if let Some(src) = self.values.get(at..at + self.frame_len) {
            for (o, &v) in out.iter_mut().zip(src) {
                *o = v;
            }
        }
    }
}

/// Runs `case` on the host runtime from its integer inputs.
pub fn run_case(
    model: &HostModel<'_>,
    ws: &mut host::HostWorkspace,
    case: &GoldenCase,
) -> Result<Digest> {
    let latents = match case.seed {
        Some(s) => Latents::Seeded(s),
        None => Latents::Zero,
    };
    let mut d = Digest::new();
    let t = usize::from(case.template);
    let bad = |e: interaug_runtime::TaskError| Error::BadInput {
        what: "golden case",
        expected: "inputs the model accepts".into(),
        found: e.to_string(),
    };
    match case.task {
        Task::Generate => model.generate(ws, t, latents, &mut d).map_err(bad)?,
        Task::Retarget => model
            .retarget(ws, t, &case.b_s, case.b_s_frac, latents, &mut d)
            .map_err(bad)?,
        Task::Adapt => {
            let mut src = Frames {
                values: &case.q_b,
                frame_len: 3 * model.sizes().joints,
            };
            model.adapt(ws, t, &mut src, latents, &mut d).map_err(bad)?
        }
    }
    Ok(d)
}

/// The golden case of one trace case: its integer inputs and the host digest.
pub fn case(
    model: &HostModel<'_>,
    ws: &mut host::HostWorkspace,
    tc: &TraceCase,
) -> Result<GoldenCase> {
    let template = host::template_index(model, &tc.info.template)?;
    let b_s_frac = model.tensors().ggru1.cond_frac;
    let b_s = match (tc.info.task, &tc.b_s_in) {
        (Task::Retarget, Some(b)) => b.iter().map(|&v| host::to_fixed(v, b_s_frac)).collect(),
        _ => Vec::new(),
    };
    let pos_frac = model.pos_frac();
    let q_b = match (tc.info.task, &tc.q_b_in) {
        (Task::Adapt, Some(clip)) => (0..clip.frames())
            .flat_map(|t| clip.frame(t).iter().map(|&v| host::to_fixed(v, pos_frac)))
            .collect(),
        _ => Vec::new(),
    };
    let mut g = GoldenCase {
        name: tc.info.name.clone(),
        task: tc.info.task,
        template: u16::try_from(template).unwrap_or(u16::MAX),
        seed: tc.info.seed,
        b_s,
        b_s_frac,
        q_b,
        frames_a: 0,
        frames_b: 0,
        digest: 0,
    };
    let d = run_case(model, ws, &g)?;
    g.frames_a = d.frames_a();
    g.frames_b = d.frames_b();
    g.digest = d.finish();
    Ok(g)
}

/// The cases to embed: all trace cases, or, when `per_task` is given, at
/// most that many of each task, those on the shortest templates first
/// (`frames_of` gives a template's frame count), kept in trace order.
pub fn select(
    traces: &Traces,
    per_task: Option<usize>,
    frames_of: impl Fn(&str) -> usize,
) -> Vec<&TraceCase> {
    let Some(n) = per_task else {
        return traces.cases.iter().collect();
    };
    let mut keep = vec![false; traces.cases.len()];
    for task in [Task::Generate, Task::Retarget, Task::Adapt] {
        let mut idx: Vec<usize> = (0..traces.cases.len())
            .filter(|&i| traces.cases[i].info.task == task)
            .collect();
        idx.sort_by_key(|&i| frames_of(&traces.cases[i].info.template));
        for &i in idx.iter().take(n) {
            keep[i] = true;
        }
    }
    traces
        .cases
        .iter()
        .zip(keep)
        .filter_map(|(c, k)| k.then_some(c))
        .collect()
}

/// The cases file (module docs) for a blob whose header CRC is `blob_crc`.
pub fn encode(cases: &[GoldenCase], blob_crc: u32, joints: usize) -> Result<Vec<u8>> {
    let too_many = |what: &'static str, n: usize| Error::BadInput {
        what,
        expected: "a count that fits the cases file".into(),
        found: n.to_string(),
    };
    let mut out = Vec::new();
    out.extend_from_slice(b"IAGC");
    out.extend_from_slice(&GOLDEN_VERSION.to_le_bytes());
    let count = u16::try_from(cases.len()).map_err(|_| too_many("golden cases", cases.len()))?;
    out.extend_from_slice(&count.to_le_bytes());
    out.extend_from_slice(&blob_crc.to_le_bytes());
    let j = u16::try_from(joints).map_err(|_| too_many("joints", joints))?;
    out.extend_from_slice(&j.to_le_bytes());
    for c in cases {
        let name = c.name.as_bytes();
        let n = u8::try_from(name.len()).map_err(|_| too_many("case name bytes", name.len()))?;
        out.push(n);
        out.extend_from_slice(name);
        out.push(match c.task {
            Task::Generate => 0,
            Task::Retarget => 1,
            Task::Adapt => 2,
        });
        out.extend_from_slice(&c.template.to_le_bytes());
        out.push(u8::from(c.seed.is_some()));
        out.extend_from_slice(&c.seed.unwrap_or(0).to_le_bytes());
        let nb = u16::try_from(c.b_s.len()).map_err(|_| too_many("B_s values", c.b_s.len()))?;
        out.extend_from_slice(&nb.to_le_bytes());
        out.push(c.b_s_frac);
        for v in &c.b_s {
            out.extend_from_slice(&v.to_le_bytes());
        }
        let frames = c.q_b.len() / (3 * joints).max(1);
        let f = u32::try_from(frames).map_err(|_| too_many("adaptation frames", frames))?;
        out.extend_from_slice(&f.to_le_bytes());
        for v in &c.q_b {
            out.extend_from_slice(&v.to_le_bytes());
        }
        out.extend_from_slice(&c.frames_a.to_le_bytes());
        out.extend_from_slice(&c.frames_b.to_le_bytes());
        out.extend_from_slice(&c.digest.to_le_bytes());
    }
    Ok(out)
}
