//! The spec of `interaug augment`: what to generate.
//!
//! A spec is written in TOML or JSON (`docs/AUGMENT.md`) or given as
//! command-line shorthands; both become a [`SpecInput`]. Resolving it
//! against a blob's template names and the skeleton's joint names gives the
//! normalized [`Spec`] (every range expanded, every name checked, the form
//! stored in the manifest and compared on resume), and [`Spec::expand`]
//! turns that into the ordered list of [`Motion`]s:
//!
//! ```text
//! retarget: templates × scales × (unchanged + bone changes) × seeds
//! generate: templates × seeds
//! adapt:    templates × their B motions × seeds
//! ```
//!
//! in that nesting order (the last axis varies fastest). A motion's index in
//! that list and its name depend only on the spec, never on sharding.

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::float::Task;

/// At most this many values come out of one range (`lo:hi:step`, `a..b`).
pub const MAX_RANGE: usize = 100_000;
/// At most this many motions in one spec.
pub const MAX_MOTIONS: usize = 10_000_000;

/// One value of a list as written: a number or a text (`"0.8"`,
/// `"0.75:1.25:0.05"`, `"1..8"`, `"zero"`).
#[derive(Clone, Debug, PartialEq)]
pub enum Item {
    /// A non-negative integer.
    Int(u64),
    /// Any other number.
    Number(f64),
    /// A text.
    Text(String),
}

impl std::fmt::Display for Item {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Item::Int(v) => write!(f, "{v}"),
            Item::Number(v) => write!(f, "{v}"),
            Item::Text(s) => write!(f, "{s:?}"),
        }
    }
}

/// A bone as written: its index (`18`) or its child joint's name
/// (`"LeftForeArm"`).
#[derive(Clone, Debug, PartialEq)]
pub struct BoneInput {
    /// Index or joint name.
    pub bone: Item,
    /// The factors (numbers or ranges).
    pub factors: Vec<Item>,
}

/// A B motion of a template as written (`[motion_b]`, `--motion-b`): adapt
/// runs A against it.
#[derive(Clone, Debug, PartialEq)]
pub struct MotionBInput {
    /// The template it belongs to.
    pub template: String,
    /// The file as written.
    pub file: String,
    /// Where it is read: `file`, relative to the spec file's folder for a
    /// spec file, to the current folder on the command line.
    pub path: std::path::PathBuf,
    /// Its name in the motions' names (default: the file's stem, or a
    /// folder's name).
    pub name: Option<String>,
}

/// A spec as written, before it is checked against a blob. `None` is a field
/// not given.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SpecInput {
    /// `retarget` (the default) or `generate`.
    pub task: Option<Task>,
    /// Template names, or `all`.
    pub templates: Option<Vec<String>>,
    /// B's uniform scales (numbers or `lo:hi:step` ranges).
    pub scales: Option<Vec<Item>>,
    /// Single-bone changes.
    pub bones: Option<Vec<BoneInput>>,
    /// With bone changes: whether the motions with no bone changed are
    /// included too (default true).
    pub unchanged: Option<bool>,
    /// Seeds (integers, `a..b` ranges, `zero`).
    pub seeds: Option<Vec<Item>>,
    /// B motions per template (adapt).
    pub motion_b: Option<Vec<MotionBInput>>,
}

/// The fields a spec file may have.
const FIELDS: [&str; 7] = [
    "task",
    "templates",
    "scales",
    "bones",
    "unchanged",
    "seeds",
    "motion_b",
];

fn spec_error(input: &str, reason: impl Into<String>) -> Error {
    Error::Spec {
        input: input.to_owned(),
        reason: reason.into(),
    }
}

fn item(v: &serde_json::Value, input: &str, field: &str) -> Result<Item> {
    use serde_json::Value;
    match v {
        Value::Number(n) => Ok(match n.as_u64() {
            Some(u) => Item::Int(u),
            None => Item::Number(n.as_f64().unwrap_or(f64::NAN)),
        }),
        Value::String(s) => Ok(Item::Text(s.clone())),
        other => Err(spec_error(
            input,
            format!("`{field}`: {other} is neither a number nor a text"),
        )),
    }
}

fn items(v: &serde_json::Value, input: &str, field: &str) -> Result<Vec<Item>> {
    match v {
        serde_json::Value::Array(a) => a.iter().map(|x| item(x, input, field)).collect(),
        one => Ok(vec![item(one, input, field)?]),
    }
}

impl SpecInput {
    /// Parses a spec file's text: TOML, or JSON when `path` ends in
    /// `.json` (or, with another ending, when the text starts with `{`).
    /// `input` names the file in messages.
    pub fn parse(text: &str, json: bool, input: &str) -> Result<Self> {
        let value: serde_json::Value = if json {
            serde_json::from_str(text)
                .map_err(|e| spec_error(input, format!("not valid JSON: {e}")))?
        } else {
            let table: toml::Table = toml::from_str(text)
                .map_err(|e| spec_error(input, format!("not valid TOML: {e}")))?;
            serde_json::to_value(table)
                .map_err(|e| spec_error(input, format!("cannot read the TOML: {e}")))?
        };
        Self::from_value(&value, input)
    }

    /// Reads a spec file, TOML or JSON by its ending.
    pub fn load(path: &std::path::Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|source| Error::Io {
            path: path.to_owned(),
            source,
        })?;
        let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("");
        let json = match ext {
            "json" => true,
            "toml" => false,
            _ => text.trim_start().starts_with('{'),
        };
        let mut s = Self::parse(&text, json, &path.display().to_string())?;
        // A spec file's B motions are where the file says, from its folder.
        let base = path.parent().unwrap_or(std::path::Path::new(""));
        for m in s.motion_b.iter_mut().flatten() {
            m.path = base.join(&m.file);
        }
        Ok(s)
    }

    /// The spec of a JSON value (a TOML file read into JSON).
    pub fn from_value(v: &serde_json::Value, input: &str) -> Result<Self> {
        use serde_json::Value;
        let Value::Object(map) = v else {
            return Err(spec_error(
                input,
                "a spec is a table (TOML) or an object (JSON)",
            ));
        };
        if let Some(k) = map.keys().find(|k| !FIELDS.contains(&k.as_str())) {
            return Err(spec_error(
                input,
                format!("unknown field `{k}`; a spec has {}", FIELDS.join(", ")),
            ));
        }
        let mut s = SpecInput::default();
        if let Some(t) = map.get("task") {
            s.task = Some(match t.as_str() {
                Some(name) => task(name, input)?,
                None => return Err(spec_error(input, format!("`task`: {t} is not a text"))),
            });
        }
        if let Some(t) = map.get("templates") {
            let names: Option<Vec<String>> = match t {
                Value::String(s) => Some(vec![s.clone()]),
                Value::Array(a) => a.iter().map(|x| x.as_str().map(str::to_owned)).collect(),
                _ => None,
            };
            s.templates = Some(names.ok_or_else(|| {
                spec_error(input, format!("`templates`: {t} is not a list of names"))
            })?);
        }
        if let Some(v) = map.get("scales") {
            s.scales = Some(items(v, input, "scales")?);
        }
        if let Some(v) = map.get("seeds") {
            s.seeds = Some(items(v, input, "seeds")?);
        }
        if let Some(v) = map.get("unchanged") {
            s.unchanged = Some(v.as_bool().ok_or_else(|| {
                spec_error(input, format!("`unchanged`: {v} is not true or false"))
            })?);
        }
        if let Some(v) = map.get("bones") {
            let Value::Array(list) = v else {
                return Err(spec_error(
                    input,
                    "`bones` is a list of tables: [[bones]] bone = \"LeftForeArm\", factors = [0.9, 1.1]",
                ));
            };
            let mut bones = Vec::new();
            for (i, b) in list.iter().enumerate() {
                let Value::Object(o) = b else {
                    return Err(spec_error(
                        input,
                        format!("`bones[{i}]`: {b} is not a table"),
                    ));
                };
                if let Some(k) = o.keys().find(|k| *k != "bone" && *k != "factors") {
                    return Err(spec_error(
                        input,
                        format!(
                            "`bones[{i}]`: unknown field `{k}`; a bone change has bone, factors"
                        ),
                    ));
                }
                let bone = o
                    .get("bone")
                    .ok_or_else(|| spec_error(input, format!("`bones[{i}]` has no `bone`")))?;
                let factors = o
                    .get("factors")
                    .ok_or_else(|| spec_error(input, format!("`bones[{i}]` has no `factors`")))?;
                bones.push(BoneInput {
                    bone: item(bone, input, "bone")?,
                    factors: items(factors, input, "factors")?,
                });
            }
            s.bones = Some(bones);
        }
        if let Some(v) = map.get("motion_b") {
            s.motion_b = Some(motion_b_table(v, input)?);
        }
        Ok(s)
    }

    /// Whether no field is given.
    pub fn is_empty(&self) -> bool {
        *self == Self::default()
    }
}

/// The `[motion_b]` table: per template a file, a `{ file, name }` table,
/// or a list of them.
fn motion_b_table(v: &serde_json::Value, input: &str) -> Result<Vec<MotionBInput>> {
    use serde_json::Value;
    let shape = "`motion_b` is a table of templates, each a file, a { file = …, name = … } table or a list of them: [motion_b] pull = [\"b/pull-tall.npy\"]";
    let Value::Object(map) = v else {
        return Err(spec_error(input, shape));
    };
    let mut out = Vec::new();
    for (template, entry) in map {
        let list = match entry {
            Value::Array(a) => a.clone(),
            one => vec![one.clone()],
        };
        if list.is_empty() {
            return Err(spec_error(input, format!("`motion_b.{template}` is empty")));
        }
        for (i, e) in list.iter().enumerate() {
            let (file, name) = match e {
                Value::String(f) => (f.clone(), None),
                Value::Object(o) => {
                    if let Some(k) = o.keys().find(|k| *k != "file" && *k != "name") {
                        return Err(spec_error(
                            input,
                            format!("`motion_b.{template}[{i}]`: unknown field `{k}`; a B motion has file, name"),
                        ));
                    }
                    let file = o.get("file").and_then(Value::as_str).ok_or_else(|| {
                        spec_error(
                            input,
                            format!("`motion_b.{template}[{i}]` has no `file` text"),
                        )
                    })?;
                    let name = match o.get("name") {
                        None => None,
                        Some(Value::String(n)) => Some(n.clone()),
                        Some(other) => {
                            return Err(spec_error(
                                input,
                                format!("`motion_b.{template}[{i}]`: name {other} is not a text"),
                            ))
                        }
                    };
                    (file.to_owned(), name)
                }
                other => {
                    return Err(spec_error(
                        input,
                        format!("`motion_b.{template}[{i}]`: {other} is not a file name; {shape}"),
                    ))
                }
            };
            if file.trim().is_empty() {
                return Err(spec_error(
                    input,
                    format!("`motion_b.{template}[{i}]`: an empty file name"),
                ));
            }
            out.push(MotionBInput {
                template: template.clone(),
                path: std::path::PathBuf::from(&file),
                file,
                name,
            });
        }
    }
    Ok(out)
}

/// A `--motion-b TEMPLATE=FILE[,FILE…]` shorthand (files from the current
/// folder).
pub fn motion_b_shorthand(text: &str) -> Result<Vec<MotionBInput>> {
    let Some((template, files)) = text.split_once('=') else {
        return Err(spec_error(
            "--motion-b",
            format!("{text:?} is not TEMPLATE=FILE[,FILE…] (e.g. pull=b/pull-tall.npy)"),
        ));
    };
    files
        .split(',')
        .map(|f| {
            let f = f.trim();
            if f.is_empty() {
                return Err(spec_error(
                    "--motion-b",
                    format!("{text:?} has an empty file name"),
                ));
            }
            Ok(MotionBInput {
                template: template.trim().to_owned(),
                file: f.to_owned(),
                path: std::path::PathBuf::from(f),
                name: None,
            })
        })
        .collect()
}

/// `retarget`, `generate` or `adapt` (the tasks `augment` runs).
pub fn task(name: &str, input: &str) -> Result<Task> {
    match name {
        "retarget" => Ok(Task::Retarget),
        "generate" => Ok(Task::Generate),
        "adapt" => Ok(Task::Adapt),
        other => Err(spec_error(
            input,
            format!("`task` {other:?} is not retarget, generate or adapt"),
        )),
    }
}

/// A `--bone NAME=F1,F2` shorthand as a [`BoneInput`].
pub fn bone_shorthand(text: &str) -> Result<BoneInput> {
    let Some((name, factors)) = text.split_once('=') else {
        return Err(spec_error(
            "--bone",
            format!("{text:?} is not NAME=FACTOR[,FACTOR…] (e.g. LeftForeArm=0.9,1.1)"),
        ));
    };
    let bone = match name.trim().parse::<u64>() {
        Ok(k) => Item::Int(k),
        Err(_) => Item::Text(name.trim().to_owned()),
    };
    Ok(BoneInput {
        bone,
        factors: factors
            .split(',')
            .map(|f| Item::Text(f.trim().to_owned()))
            .collect(),
    })
}

/// The number of decimals of a decimal text (`0.05` → 2), at most 9.
fn decimals(text: &str) -> u32 {
    let t = text.trim();
    if t.contains(['e', 'E']) {
        return 9;
    }
    t.split_once('.').map_or(0, |(_, f)| f.len().min(9) as u32)
}

fn number(text: &str, input: &str, field: &str) -> Result<f64> {
    text.trim()
        .parse::<f64>()
        .map_err(|_| spec_error(input, format!("`{field}`: {text:?} is not a number")))
}

/// The values of a list of numbers and `lo:hi:step` ranges (`hi` included
/// when it lies on the grid), rounded to `f32`, repeats dropped (the first
/// kept).
pub fn values(list: &[Item], input: &str, field: &str) -> Result<Vec<f32>> {
    let mut out: Vec<f32> = Vec::new();
    let push = |v: f64, out: &mut Vec<f32>| -> Result<()> {
        if !v.is_finite() {
            return Err(spec_error(
                input,
                format!("`{field}`: {v} is not a finite number"),
            ));
        }
        let v = v as f32;
        if !out.iter().any(|&o| o.to_bits() == v.to_bits()) {
            out.push(v);
        }
        Ok(())
    };
    for it in list {
        match it {
            Item::Int(v) => push(*v as f64, &mut out)?,
            Item::Number(v) => push(*v, &mut out)?,
            Item::Text(t) if t.contains(':') => {
                let parts: Vec<&str> = t.split(':').collect();
                let [lo_t, hi_t, step_t] = parts[..] else {
                    return Err(spec_error(
                        input,
                        format!("`{field}`: range {t:?} is not lo:hi:step (e.g. 0.75:1.25:0.05)"),
                    ));
                };
                let (lo, hi, step) = (
                    number(lo_t, input, field)?,
                    number(hi_t, input, field)?,
                    number(step_t, input, field)?,
                );
                if !(lo.is_finite() && hi.is_finite() && step.is_finite()) || step <= 0.0 || hi < lo
                {
                    return Err(spec_error(
                        input,
                        format!("`{field}`: range {t:?} needs lo ≤ hi and a step > 0"),
                    ));
                }
                let n = ((hi - lo) / step + 1e-9).floor() + 1.0;
                if n > MAX_RANGE as f64 {
                    return Err(spec_error(
                        input,
                        format!("`{field}`: range {t:?} has {n} values, more than {MAX_RANGE}"),
                    ));
                }
                // Rounded to the decimals written, so 0.75 + 3 · 0.05 is 0.9.
                let d = decimals(lo_t).max(decimals(step_t));
                let unit = 10f64.powi(d as i32);
                for i in 0..n as usize {
                    let v = lo + i as f64 * step;
                    push((v * unit).round() / unit, &mut out)?;
                }
            }
            Item::Text(t) => push(number(t, input, field)?, &mut out)?,
        }
    }
    Ok(out)
}

/// The seeds of a list of integers, `a..b` ranges (both ends included;
/// `a..=b` the same) and `zero` (zero latents), repeats dropped.
pub fn seeds(list: &[Item], input: &str) -> Result<Vec<Option<u64>>> {
    let mut out: Vec<Option<u64>> = Vec::new();
    let push = |s: Option<u64>, out: &mut Vec<Option<u64>>| {
        if !out.contains(&s) {
            out.push(s);
        }
    };
    let int = |t: &str| {
        t.trim().parse::<u64>().map_err(|_| {
            spec_error(
                input,
                format!("`seeds`: {t:?} is not a seed (an integer ≥ 0, a..b or zero)"),
            )
        })
    };
    for it in list {
        match it {
            Item::Int(v) => push(Some(*v), &mut out),
            Item::Number(v) => {
                return Err(spec_error(
                    input,
                    format!("`seeds`: {v} is not a seed (an integer ≥ 0, a..b or zero)"),
                ))
            }
            Item::Text(t) if t.trim() == "zero" => push(None, &mut out),
            Item::Text(t) if t.contains("..") => {
                let (a, b) = t.split_once("..").unwrap_or((t, t));
                let b = b.strip_prefix('=').unwrap_or(b);
                let (a, b) = (int(a)?, int(b)?);
                if b < a {
                    return Err(spec_error(
                        input,
                        format!("`seeds`: range {t:?} ends before it starts"),
                    ));
                }
                if b - a >= MAX_RANGE as u64 {
                    return Err(spec_error(
                        input,
                        format!("`seeds`: range {t:?} has more than {MAX_RANGE} seeds"),
                    ));
                }
                for s in a..=b {
                    push(Some(s), &mut out);
                }
            }
            Item::Text(t) => push(Some(int(t)?), &mut out),
        }
    }
    Ok(out)
}

/// A single-bone change of the normalized spec.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BoneChange {
    /// The bone's index `k` (`b_s[k]`; it joins `parents[k + 1]` to joint
    /// `k + 1`).
    pub bone: usize,
    /// Its child joint's name, when joint names are known.
    pub joint: Option<String>,
    /// The factors on top of the uniform scale (1 left out).
    pub factors: Vec<f32>,
}

impl BoneChange {
    /// `LeftForeArm`, or `bone18` without joint names.
    pub fn label(&self) -> String {
        self.joint
            .clone()
            .unwrap_or_else(|| format!("bone{}", self.bone))
    }
}

/// A spec checked and normalized: every range expanded, `all` replaced by
/// the blob's templates, every bone by its index (and joint name). This is
/// what the manifest stores and what a resumed run must match.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Spec {
    /// `retarget` or `generate`.
    pub task: String,
    /// Template names, in order.
    pub templates: Vec<String>,
    /// B's uniform scales (retarget; empty for generate).
    pub scales: Vec<f32>,
    /// Single-bone changes (retarget).
    pub bones: Vec<BoneChange>,
    /// Whether the motions with no bone changed are included.
    pub unchanged: bool,
    /// Seeds; `null` is zero latents.
    pub seeds: Vec<Option<u64>>,
    /// The B motions (adapt), by template in `templates`' order, then in
    /// the spec's order; not written for the other tasks.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub motion_b: Vec<MotionB>,
}

/// A B motion of the normalized spec (adapt).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MotionB {
    /// The template A is adapted in.
    pub template: String,
    /// Its name in the motions' names.
    pub name: String,
    /// The file as written in the spec.
    pub file: String,
    /// Its frames (the template's), once read.
    pub frames: usize,
    /// The CRC-32 of its positions as read (`f32` little-endian bytes,
    /// `0x…`), once read: a resumed run or a shard must read the same B.
    pub crc32: String,
    /// Where it is read from.
    #[serde(skip)]
    pub path: std::path::PathBuf,
}

/// One bone change of one motion.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BoneFactor {
    /// The bone's index.
    pub bone: usize,
    /// Its child joint's name, when known.
    pub joint: Option<String>,
    /// The factor on top of the uniform scale.
    pub factor: f32,
}

/// One motion of an expanded spec.
#[derive(Clone, Debug, PartialEq)]
pub struct Motion {
    /// Its position in the expanded list (0-based).
    pub index: usize,
    /// Its name (file names): `pull-retarget-b1.2-LeftForeArmx0.9-seed3`.
    pub name: String,
    /// Its spec line: `pull, retarget, scale 1.2, LeftForeArm × 0.9, seed 3`.
    pub line: String,
    /// The template.
    pub template: String,
    /// The task.
    pub task: Task,
    /// B's uniform scale (retarget).
    pub scale: Option<f32>,
    /// The bone change (retarget), if any.
    pub bone: Option<BoneFactor>,
    /// The seed; `None` is zero latents.
    pub seed: Option<u64>,
    /// The B motion (adapt): its index in [`Spec::motion_b`].
    pub motion_b: Option<usize>,
}

/// Only characters every file system takes: letters, digits, `.`, `_`,
/// `-` (others become `_`; a leading `.` too, so no name is hidden).
pub fn file_safe(s: &str) -> String {
    let mut out: String = s
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-') {
                c
            } else {
                '_'
            }
        })
        .collect();
    if out.starts_with('.') || out.is_empty() {
        out.insert(0, '_');
    }
    out
}

impl SpecInput {
    /// Checks the spec and normalizes it. `all_templates` are the blob's
    /// template names, `joint_names` the skeleton's (one per joint, or
    /// empty when unknown), `bones` is `J − 1`.
    pub fn resolve(
        &self,
        input: &str,
        all_templates: &[String],
        joint_names: &[String],
        bones: usize,
    ) -> Result<Spec> {
        let task = self.task.unwrap_or(Task::Retarget);
        if self.motion_b.is_some() {
            if task != Task::Adapt {
                return Err(spec_error(
                    input,
                    format!(
                        "`motion_b` with task {}: B motions are for task adapt",
                        task.name()
                    ),
                ));
            }
            if let Some(m) = self
                .motion_b
                .iter()
                .flatten()
                .find(|m| !all_templates.contains(&m.template))
            {
                return Err(Error::UnknownTemplate {
                    name: m.template.clone(),
                    available: all_templates.join(", "),
                });
            }
        }
        let templates = match &self.templates {
            // Adapt: the templates that have B motions, in the blob's order.
            None if task == Task::Adapt && self.motion_b.is_some() => all_templates
                .iter()
                .filter(|t| self.motion_b.iter().flatten().any(|m| &m.template == *t))
                .cloned()
                .collect(),
            None => {
                return Err(spec_error(
                    input,
                    format!(
                        "the spec names no templates (`templates`, --templates; `all` for {})",
                        all_templates.join(", ")
                    ),
                ))
            }
            Some(t) if t.is_empty() => return Err(spec_error(input, "`templates` is empty")),
            Some(t) if t.len() == 1 && t[0] == "all" => all_templates.to_vec(),
            Some(t) => {
                let mut out: Vec<String> = Vec::new();
                for name in t {
                    if !all_templates.contains(name) {
                        return Err(Error::UnknownTemplate {
                            name: name.clone(),
                            available: all_templates.join(", "),
                        });
                    }
                    if out.contains(name) {
                        return Err(spec_error(input, format!("`templates` names {name} twice")));
                    }
                    out.push(name.clone());
                }
                out
            }
        };
        let seeds = match &self.seeds {
            None => vec![None],
            Some(list) => {
                let s = seeds(list, input)?;
                if s.is_empty() {
                    return Err(spec_error(
                        input,
                        "`seeds` is empty (leave it out for zero latents)",
                    ));
                }
                s
            }
        };
        if task == Task::Generate {
            self.no_skeleton_fields(input, "generate: MLP2 chooses B's skeleton from the seed")?;
            return Ok(Spec {
                task: task.name().to_owned(),
                templates,
                scales: Vec::new(),
                bones: Vec::new(),
                unchanged: true,
                seeds,
                motion_b: Vec::new(),
            });
        }
        if task == Task::Adapt {
            return self.resolve_adapt(input, templates, seeds);
        }
        let scales = match &self.scales {
            None => vec![1.0],
            Some(list) => {
                let v = values(list, input, "scales")?;
                if v.is_empty() {
                    return Err(spec_error(
                        input,
                        "`scales` is empty (leave it out for scale 1)",
                    ));
                }
                v
            }
        };
        let mut changes: Vec<BoneChange> = Vec::new();
        for b in self.bones.iter().flatten() {
            let k = bone_index(&b.bone, input, joint_names, bones)?;
            if let Some(c) = changes.iter().find(|c| c.bone == k) {
                return Err(spec_error(
                    input,
                    format!(
                        "`bones` lists {} twice; give all its factors in one entry",
                        c.label()
                    ),
                ));
            }
            let joint = joint_names.get(k + 1).cloned();
            let label = joint.clone().unwrap_or_else(|| format!("bone{k}"));
            // A factor of 1 is the unchanged motion.
            let factors: Vec<f32> = values(&b.factors, input, "factors")?
                .into_iter()
                .filter(|&f| f != 1.0)
                .collect();
            if factors.is_empty() {
                return Err(spec_error(
                    input,
                    format!("`bones`: {label} has no factor other than 1"),
                ));
            }
            changes.push(BoneChange {
                bone: k,
                joint,
                factors,
            });
        }
        let unchanged = self.unchanged.unwrap_or(true);
        if !unchanged && changes.is_empty() {
            return Err(spec_error(
                input,
                "`unchanged` = false without `bones` leaves no motion",
            ));
        }
        Ok(Spec {
            task: task.name().to_owned(),
            templates,
            scales,
            bones: changes,
            unchanged,
            seeds,
            motion_b: Vec::new(),
        })
    }

    /// Refuses `scales`, `bones` and `unchanged` (B's skeleton changes) for a
    /// task that does not take them: `why` names the task and the reason.
    fn no_skeleton_fields(&self, input: &str, why: &str) -> Result<()> {
        for (given, what) in [
            (self.scales.is_some(), "`scales`"),
            (self.bones.is_some(), "`bones`"),
            (self.unchanged.is_some(), "`unchanged`"),
        ] {
            if given {
                return Err(spec_error(
                    input,
                    format!("{what} with task {why}; leave it out or use task retarget"),
                ));
            }
        }
        Ok(())
    }

    /// [`resolve`](Self::resolve) of an adapt spec: every template has B
    /// motions, named uniquely within it.
    fn resolve_adapt(
        &self,
        input: &str,
        templates: Vec<String>,
        seeds: Vec<Option<u64>>,
    ) -> Result<Spec> {
        self.no_skeleton_fields(input, "adapt: B's motion is given (`motion_b`)")?;
        let Some(given) = &self.motion_b else {
            return Err(spec_error(
                input,
                "task adapt needs B motions: a `[motion_b]` table (template = [files]) in the spec, or --motion-b TEMPLATE=FILE",
            ));
        };
        let mut motion_b: Vec<MotionB> = Vec::new();
        for t in &templates {
            let mine: Vec<&MotionBInput> = given.iter().filter(|m| &m.template == t).collect();
            if mine.is_empty() {
                return Err(spec_error(
                    input,
                    format!("`motion_b` has no B motion for template {t}"),
                ));
            }
            let first = motion_b.len();
            for m in mine {
                let path = std::path::Path::new(&m.file);
                let default = if m.path.is_dir() {
                    path.file_name()
                } else {
                    path.file_stem()
                };
                let name = file_safe(&m.name.clone().unwrap_or_else(|| {
                    default.map_or(String::new(), |n| n.to_string_lossy().into_owned())
                }));
                if let Some(other) = motion_b[first..].iter().find(|o| o.name == name) {
                    return Err(spec_error(
                        input,
                        format!(
                            "`motion_b`: two B motions of {t} are called {name} ({} and {}); name one: {{ file = \"{}\", name = \"…\" }}",
                            other.file, m.file, m.file
                        ),
                    ));
                }
                motion_b.push(MotionB {
                    template: t.clone(),
                    name,
                    file: m.file.clone(),
                    frames: 0,
                    crc32: String::new(),
                    path: m.path.clone(),
                });
            }
        }
        Ok(Spec {
            task: Task::Adapt.name().to_owned(),
            templates,
            scales: Vec::new(),
            bones: Vec::new(),
            unchanged: true,
            seeds,
            motion_b,
        })
    }
}

/// The bone an [`Item`] names: an index below `bones`, or a joint name
/// (the bone ending at that joint).
fn bone_index(it: &Item, input: &str, names: &[String], bones: usize) -> Result<usize> {
    let by_index = |k: u64| {
        usize::try_from(k)
            .ok()
            .filter(|&k| k < bones)
            .ok_or_else(|| {
                spec_error(
                    input,
                    format!(
                        "`bones`: bone {k} does not exist (bones 0 to {})",
                        bones.saturating_sub(1)
                    ),
                )
            })
    };
    match it {
        Item::Int(k) => by_index(*k),
        Item::Text(t) => match t.trim().parse::<u64>() {
            Ok(k) => by_index(k),
            Err(_) if names.is_empty() => Err(spec_error(
                input,
                format!(
                    "`bones`: {t:?} by name needs the joint names: give --config <model>/config.json (or --float <model-dir>), or the bone's index"
                ),
            )),
            Err(_) => match names.iter().position(|n| n == t.trim()) {
                Some(0) => Err(spec_error(
                    input,
                    format!("`bones`: {t} is the root joint; no bone ends there"),
                )),
                Some(j) => Ok(j - 1),
                None => Err(spec_error(
                    input,
                    format!(
                        "`bones`: unknown joint {t:?}; a bone is named by the joint it ends at: {}",
                        names.get(1..).unwrap_or_default().join(", ")
                    ),
                )),
            },
        },
        Item::Number(v) => Err(spec_error(
            input,
            format!("`bones`: {v} is not a bone index or a joint name"),
        )),
    }
}

/// A scale or factor in a name: the shortest text that reads back as the
/// same `f32` (`0.8`, `1.25`, `1`).
fn short(v: f32) -> String {
    v.to_string()
}

impl Spec {
    /// The task.
    pub fn task(&self) -> Task {
        match self.task.as_str() {
            "generate" => Task::Generate,
            "adapt" => Task::Adapt,
            _ => Task::Retarget,
        }
    }

    /// How many motions [`expand`](Self::expand) gives.
    pub fn count(&self) -> usize {
        let per_template = match self.task() {
            Task::Retarget => {
                let changes: usize = self.bones.iter().map(|b| b.factors.len()).sum();
                self.scales
                    .len()
                    .saturating_mul(changes + usize::from(self.unchanged))
                    .saturating_mul(self.templates.len())
            }
            // Each B motion belongs to one of the templates.
            Task::Adapt => self.motion_b.len(),
            Task::Generate => self.templates.len(),
        };
        per_template.saturating_mul(self.seeds.len())
    }

    /// The motions in order ([module docs](self)); every name unique.
    pub fn expand(&self) -> Result<Vec<Motion>> {
        let n = self.count();
        if n == 0 {
            return Err(spec_error("the spec", "it gives no motion"));
        }
        if n > MAX_MOTIONS {
            return Err(spec_error(
                "the spec",
                format!("it gives {n} motions, more than {MAX_MOTIONS}; split it"),
            ));
        }
        let task = self.task();
        let mut out = Vec::with_capacity(n);
        let mut push = |template: &str,
                        scale: Option<f32>,
                        bone: Option<BoneFactor>,
                        b: Option<(usize, &MotionB)>,
                        seed: Option<u64>| {
            let seed_name = seed.map_or("zero".to_owned(), |s| format!("seed{s}"));
            let seed_line = seed.map_or("zero latents".to_owned(), |s| format!("seed {s}"));
            let mut name = format!("{}-{}", file_safe(template), task.name());
            let mut line = format!("{template}, {}", task.name());
            if let Some(s) = scale {
                name.push_str(&format!("-b{}", short(s)));
                line.push_str(&format!(", scale {}", short(s)));
            }
            if let Some(b) = &bone {
                let label = b.joint.clone().unwrap_or_else(|| format!("bone{}", b.bone));
                name.push_str(&format!("-{}x{}", file_safe(&label), short(b.factor)));
                line.push_str(&format!(", {label} × {}", short(b.factor)));
            }
            if let Some((_, m)) = b {
                name.push_str(&format!("-{}", m.name));
                line.push_str(&format!(", B motion {} ({})", m.name, m.file));
            }
            name.push('-');
            name.push_str(&seed_name);
            line.push_str(", ");
            line.push_str(&seed_line);
            out.push(Motion {
                index: out.len(),
                name,
                line,
                template: template.to_owned(),
                task,
                scale,
                bone,
                seed,
                motion_b: b.map(|(k, _)| k),
            });
        };
        for t in &self.templates {
            match task {
                Task::Retarget => {
                    for &s in &self.scales {
                        let mut variants: Vec<Option<BoneFactor>> = Vec::new();
                        if self.unchanged {
                            variants.push(None);
                        }
                        for b in &self.bones {
                            for &f in &b.factors {
                                variants.push(Some(BoneFactor {
                                    bone: b.bone,
                                    joint: b.joint.clone(),
                                    factor: f,
                                }));
                            }
                        }
                        for v in variants {
                            for &seed in &self.seeds {
                                push(t, Some(s), v.clone(), None, seed);
                            }
                        }
                    }
                }
                Task::Adapt => {
                    for (k, m) in self.motion_b.iter().enumerate() {
                        if &m.template != t {
                            continue;
                        }
                        for &seed in &self.seeds {
                            push(t, None, None, Some((k, m)), seed);
                        }
                    }
                }
                Task::Generate => {
                    for &seed in &self.seeds {
                        push(t, None, None, None, seed);
                    }
                }
            }
        }
        let mut names: Vec<&str> = out.iter().map(|m| m.name.as_str()).collect();
        names.sort_unstable();
        if let Some(w) = names.windows(2).find(|w| w[0] == w[1]) {
            return Err(spec_error(
                "the spec",
                format!("two motions get the file name {} (template names that differ only in characters outside A-Z, a-z, 0-9, . _ -)", w[0]),
            ));
        }
        Ok(out)
    }
}

/// A deterministic share of an expanded list: motion `i` belongs to shard
/// `index` of `count` when `i % count == index` (0-based).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// `K`, 0-based.
    pub index: usize,
    /// `N`.
    pub count: usize,
}

impl Shard {
    /// The whole list.
    pub const ALL: Shard = Shard { index: 0, count: 1 };

    /// Checks `0 ≤ index < count`.
    pub fn new(index: usize, count: usize, input: &str) -> Result<Self> {
        if count == 0 {
            return Err(spec_error(input, "the shard count N must be at least 1"));
        }
        if index >= count {
            return Err(spec_error(
                input,
                format!(
                    "shard {index} of {count}: K is 0-based, from 0 to {}",
                    count - 1
                ),
            ));
        }
        Ok(Self { index, count })
    }

    /// `K/N` (0-based K).
    pub fn parse(text: &str) -> Result<Self> {
        let bad = || {
            spec_error(
                "--shard",
                format!("{text:?} is not K/N (0-based K: 0/4, 1/4, 2/4, 3/4)"),
            )
        };
        let (k, n) = text.split_once('/').ok_or_else(bad)?;
        let k = k.trim().parse::<usize>().map_err(|_| bad())?;
        let n = n.trim().parse::<usize>().map_err(|_| bad())?;
        Self::new(k, n, "--shard")
    }

    /// The shard of `count` whose index is in the environment:
    /// `JOB_COMPLETION_INDEX` (a Kubernetes Indexed Job) or
    /// `SLURM_ARRAY_TASK_ID` (a Slurm job array), read from `get`.
    pub fn from_env(count: usize, get: impl Fn(&str) -> Option<String>) -> Result<Self> {
        const VARS: [&str; 2] = ["JOB_COMPLETION_INDEX", "SLURM_ARRAY_TASK_ID"];
        let found: Vec<(&str, String)> = VARS
            .iter()
            .filter_map(|&v| get(v).map(|x| (v, x)))
            .collect();
        let (var, text) = match &found[..] {
            [] => {
                return Err(spec_error(
                    "--shard-from-env",
                    format!("neither {} nor {} is set", VARS[0], VARS[1]),
                ))
            }
            [one] => one.clone(),
            [a, b, ..] if a.1.trim() == b.1.trim() => a.clone(),
            [a, b, ..] => {
                return Err(spec_error(
                    "--shard-from-env",
                    format!("{} = {} and {} = {} disagree", a.0, a.1, b.0, b.1),
                ))
            }
        };
        let k = text.trim().parse::<usize>().map_err(|_| {
            spec_error(
                "--shard-from-env",
                format!("{var} = {text:?} is not a shard index (an integer ≥ 0)"),
            )
        })?;
        Self::new(k, count, &format!("--shard-from-env ({var})"))
    }

    /// Whether motion `index` belongs to this shard.
    pub fn has(&self, index: usize) -> bool {
        index % self.count == self.index
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn t(s: &str) -> Item {
        Item::Text(s.to_owned())
    }

    #[test]
    fn ranges_expand_on_the_decimal_grid() {
        let v = values(&[t("0.75:1.25:0.05")], "x", "scales").unwrap();
        assert_eq!(v.len(), 11);
        assert_eq!(v[3], 0.9);
        assert_eq!(v[10], 1.25);
        let v = values(&[Item::Number(1.0), t("0.9:1.1:0.1"), t("1.1")], "x", "s").unwrap();
        assert_eq!(v, [1.0, 0.9, 1.1]);
        for bad in ["1:0:0.1", "0:1:0", "0:1", "a:1:0.1", "0:1:-1"] {
            assert!(values(&[t(bad)], "x", "s").is_err(), "{bad}");
        }
        assert!(values(&[t("0:1:1e-9")], "x", "s").is_err());
    }

    #[test]
    fn seed_ranges_include_both_ends() {
        assert_eq!(
            seeds(&[t("1..3"), Item::Int(2), t("zero"), t("5..=6")], "x").unwrap(),
            [Some(1), Some(2), Some(3), None, Some(5), Some(6)]
        );
        assert!(seeds(&[t("3..1")], "x").is_err());
        assert!(seeds(&[Item::Number(1.5)], "x").is_err());
        assert!(seeds(&[t("-1")], "x").is_err());
    }

    fn names() -> Vec<String> {
        ["Hips", "LowerBack", "Spine", "Head"]
            .map(String::from)
            .to_vec()
    }

    #[test]
    fn expansion_order_and_names() {
        let s = SpecInput {
            templates: Some(vec!["pull".into(), "handshake".into()]),
            scales: Some(vec![t("0.8"), t("1.2")]),
            bones: Some(vec![bone_shorthand("Spine=0.9,1,1.1").unwrap()]),
            seeds: Some(vec![t("zero"), Item::Int(3)]),
            ..SpecInput::default()
        };
        let all = ["handshake", "pull", "stumble"].map(String::from).to_vec();
        let spec = s.resolve("x", &all, &names(), 3).unwrap();
        assert_eq!(spec.bones[0].bone, 1);
        assert_eq!(spec.bones[0].factors, [0.9, 1.1]);
        let m = spec.expand().unwrap();
        // 2 templates × 2 scales × (unchanged + 2 factors) × 2 seeds.
        assert_eq!((m.len(), spec.count()), (24, 24));
        assert_eq!(m[0].name, "pull-retarget-b0.8-zero");
        assert_eq!(m[1].name, "pull-retarget-b0.8-seed3");
        assert_eq!(m[2].name, "pull-retarget-b0.8-Spinex0.9-zero");
        assert_eq!(
            m[2].line,
            "pull, retarget, scale 0.8, Spine × 0.9, zero latents"
        );
        assert_eq!(m[12].name, "handshake-retarget-b0.8-zero");
        assert!(m.iter().enumerate().all(|(i, x)| x.index == i));

        let g = SpecInput {
            task: Some(Task::Generate),
            templates: Some(vec!["all".into()]),
            seeds: Some(vec![t("1..2")]),
            ..SpecInput::default()
        };
        let m = g.resolve("x", &all, &[], 3).unwrap().expand().unwrap();
        let n: Vec<&str> = m.iter().map(|x| x.name.as_str()).collect();
        assert_eq!(
            n,
            [
                "handshake-generate-seed1",
                "handshake-generate-seed2",
                "pull-generate-seed1",
                "pull-generate-seed2",
                "stumble-generate-seed1",
                "stumble-generate-seed2"
            ]
        );
    }

    #[test]
    fn bad_specs_say_what_is_wrong() {
        let all = vec!["pull".to_owned()];
        let base = SpecInput {
            templates: Some(vec!["pull".into()]),
            ..SpecInput::default()
        };
        let msg = |s: SpecInput, names: &[String]| {
            s.resolve("spec.toml", &all, names, 3)
                .unwrap_err()
                .to_string()
        };
        assert!(msg(SpecInput::default(), &[]).contains("names no templates"));
        let e = msg(
            SpecInput {
                templates: Some(vec!["hug".into()]),
                ..SpecInput::default()
            },
            &[],
        );
        assert!(
            e.contains("unknown template `hug`") && e.contains("pull"),
            "{e}"
        );
        let with = |b: &str| SpecInput {
            bones: Some(vec![bone_shorthand(b).unwrap()]),
            ..base.clone()
        };
        assert!(msg(with("Spine=0.9"), &[]).contains("needs the joint names"));
        assert!(msg(with("Tail=0.9"), &names()).contains("unknown joint \"Tail\""));
        assert!(msg(with("Hips=0.9"), &names()).contains("root joint"));
        assert!(msg(with("7=0.9"), &names()).contains("bone 7 does not exist"));
        assert!(msg(with("Spine=1"), &names()).contains("no factor other than 1"));
        let e = msg(
            SpecInput {
                scales: Some(vec![]),
                ..base.clone()
            },
            &[],
        );
        assert!(e.contains("`scales` is empty"), "{e}");
        let e = msg(
            SpecInput {
                task: Some(Task::Generate),
                scales: Some(vec![t("1.1")]),
                ..base.clone()
            },
            &[],
        );
        assert!(e.contains("`scales` with task generate"), "{e}");
        let e = SpecInput::parse("templates = [\"pull\"]\nscale = [1.0]\n", false, "s.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("unknown field `scale`"), "{e}");
        let e = SpecInput::parse("templates = [\"pull\"\n", false, "s.toml")
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("s.toml: not valid TOML"), "{e}");
        assert!(bone_shorthand("Spine").is_err());
    }

    #[test]
    fn toml_and_json_give_the_same_spec() {
        let toml = r#"
            task = "retarget"
            templates = ["pull"]
            scales = [0.8, "0.9:1.1:0.1"]
            seeds = ["1..2", "zero"]
            [[bones]]
            bone = "Spine"
            factors = [0.9]
        "#;
        let json = r#"{"task": "retarget", "templates": ["pull"], "scales": [0.8, "0.9:1.1:0.1"],
            "seeds": ["1..2", "zero"], "bones": [{"bone": "Spine", "factors": [0.9]}]}"#;
        let a = SpecInput::parse(toml, false, "a").unwrap();
        let b = SpecInput::parse(json, true, "b").unwrap();
        let all = vec!["pull".to_owned()];
        let (a, b) = (
            a.resolve("a", &all, &names(), 3).unwrap(),
            b.resolve("b", &all, &names(), 3).unwrap(),
        );
        assert_eq!(a, b);
        assert_eq!(a.scales, [0.8, 0.9, 1.0, 1.1]);
        assert_eq!(a.seeds, [Some(1), Some(2), None]);
    }

    #[test]
    fn adapt_specs_expand_by_b_motion() {
        let toml = r#"
            task = "adapt"
            seeds = ["zero", 2]
            [motion_b]
            pull = ["b/x.npy", { file = "c/x.csv", name = "keyed" }]
            handshake = "b/h.safetensors"
        "#;
        let s = SpecInput::parse(toml, false, "a.toml").unwrap();
        let all = ["handshake", "highfive", "pull"].map(String::from).to_vec();
        let spec = s.resolve("a.toml", &all, &[], 3).unwrap();
        // The templates with B motions, in the blob's order.
        assert_eq!(spec.templates, ["handshake", "pull"]);
        let m = spec.expand().unwrap();
        let n: Vec<&str> = m.iter().map(|x| x.name.as_str()).collect();
        assert_eq!(
            n,
            [
                "handshake-adapt-h-zero",
                "handshake-adapt-h-seed2",
                "pull-adapt-x-zero",
                "pull-adapt-x-seed2",
                "pull-adapt-keyed-zero",
                "pull-adapt-keyed-seed2"
            ]
        );
        assert_eq!(m[5].motion_b, Some(2));
        assert_eq!(spec.motion_b[2].file, "c/x.csv");
        let msg = |text: &str| {
            SpecInput::parse(text, false, "a.toml")
                .and_then(|s| s.resolve("a.toml", &all, &[], 3))
                .unwrap_err()
                .to_string()
        };
        assert!(msg("task = \"adapt\"\ntemplates = [\"pull\"]").contains("needs B motions"));
        let two = "task = \"adapt\"\n[motion_b]\npull = [\"b/x.npy\", \"c/x.csv\"]";
        assert!(
            msg(two).contains("two B motions of pull are called x"),
            "{}",
            msg(two)
        );
        let e = msg("task = \"adapt\"\n[motion_b]\npull = [{ path = \"x.npy\" }]");
        assert!(e.contains("unknown field `path`"), "{e}");
    }

    #[test]
    fn shards_split_by_index() {
        let s = Shard::parse("1/3").unwrap();
        assert!(s.has(1) && s.has(4) && !s.has(0));
        assert!(Shard::parse("3/3").is_err());
        assert!(Shard::parse("1-3").is_err());
        assert!(Shard::parse("0/0").is_err());
        let env = |k: &'static str, v: &'static str| move |n: &str| (n == k).then(|| v.to_owned());
        assert_eq!(
            Shard::from_env(4, env("SLURM_ARRAY_TASK_ID", "2")).unwrap(),
            Shard { index: 2, count: 4 }
        );
        assert_eq!(
            Shard::from_env(4, env("JOB_COMPLETION_INDEX", "0")).unwrap(),
            Shard { index: 0, count: 4 }
        );
        let e = Shard::from_env(4, env("SLURM_ARRAY_TASK_ID", "4")).unwrap_err();
        assert!(e.to_string().contains("SLURM_ARRAY_TASK_ID"), "{e}");
        assert!(Shard::from_env(4, |_| None).is_err());
    }
}
