//! `config.json`: the model's sizes, skeleton and contact pairs
//! (MODEL.md §6, fixtures/README.md).

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::bone_scales::ZeroBoneRule;
use crate::error::{Error, Result};

/// The contents of a model's `config.json`.
///
/// Unknown fields are ignored, so the reference may add informational ones.
/// [`Config::from_json`] checks every value and every cross-field rule; a
/// `Config` obtained from it is consistent.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Config {
    /// The model's name (its fixture folder, e.g. `cmu25-small`).
    pub name: String,
    /// `J`, joints of one character.
    pub joints: usize,
    /// `parents[j]` is the parent of joint `j`; `-1` for the root (joint 0),
    /// otherwise `parents[j] < j`.
    pub parents: Vec<i64>,
    /// One name per joint.
    pub joint_names: Vec<String>,
    /// `d_h`, the G-GRU hidden width per joint.
    pub hidden: usize,
    /// `d_z`, the skeleton-latent width (MLP2's input).
    pub skeleton_latent: usize,
    /// `d_c`, channels of the condition encoder (and of `c_B` per joint).
    pub condition: usize,
    /// `k_t`, the temporal kernel of the condition encoder (odd).
    pub temporal_kernel: usize,
    /// Temporal stride of each condition-encoder block (`[1, 2, 2, 2, 1]`).
    pub strides: Vec<usize>,
    /// Frames per second of the templates.
    pub fps: f64,
    /// `[joint of A, joint of B]` pairs used by JPD.
    pub contact_pairs: Vec<[usize; 2]>,
    /// Template names in `templates.safetensors`, in order.
    pub templates: Vec<String>,
    /// What `B_s` holds on a zero-length bone, as the model was trained
    /// (`"one"` or `"parent"`; `"one"` when absent, as in every config
    /// written before the key).
    #[serde(default)]
    pub zero_bone_scale: ZeroBoneRule,
}

impl Config {
    /// Reads and checks `config.json` at `path`.
    pub fn load(path: &Path) -> Result<Self> {
        let bytes = std::fs::read(path).map_err(|source| Error::Io {
            path: path.to_owned(),
            source,
        })?;
        Self::from_json(&bytes, path)
    }

    /// Parses and checks a config; `path` is only used in error messages.
    pub fn from_json(bytes: &[u8], path: &Path) -> Result<Self> {
        let config: Config = serde_json::from_slice(bytes).map_err(|source| Error::Json {
            path: path.to_owned(),
            what: "config.json",
            source,
        })?;
        config.check(path)?;
        Ok(config)
    }

    /// Checks every value and cross-field rule; `path` names the file in
    /// errors.
    pub fn check(&self, path: &Path) -> Result<()> {
        let bad = |field: &'static str, reason: String| Error::Config {
            path: path.to_owned(),
            field,
            reason,
        };
        if self.joints < 2 {
            return Err(bad(
                "joints",
                format!("is {}, but a skeleton needs at least 2 joints", self.joints),
            ));
        }
        if self.parents.len() != self.joints {
            return Err(bad(
                "parents",
                format!(
                    "has {} entries, but joints = {}",
                    self.parents.len(),
                    self.joints
                ),
            ));
        }
        for (j, &p) in self.parents.iter().enumerate() {
            let ok = if j == 0 {
                p == -1
            } else {
                p >= 0 && (p as u64) < j as u64
            };
            if !ok {
                return Err(Error::Parents {
                    path: path.to_owned(),
                    joint: j,
                    parent: p,
                });
            }
        }
        if self.joint_names.len() != self.joints {
            return Err(bad(
                "joint_names",
                format!(
                    "has {} entries, but joints = {}",
                    self.joint_names.len(),
                    self.joints
                ),
            ));
        }
        for (field, value) in [
            ("hidden", self.hidden),
            ("skeleton_latent", self.skeleton_latent),
            ("condition", self.condition),
        ] {
            if value == 0 {
                return Err(bad(field, "is 0, but must be at least 1".into()));
            }
        }
        if self.temporal_kernel == 0 || self.temporal_kernel.is_multiple_of(2) {
            return Err(bad(
                "temporal_kernel",
                format!(
                    "is {}, but must be odd (zero padding (k_t - 1) / 2 keeps frames centred)",
                    self.temporal_kernel
                ),
            ));
        }
        if self.strides.is_empty() {
            return Err(bad(
                "strides",
                "is empty, but the condition encoder needs at least one block".into(),
            ));
        }
        if let Some(i) = self.strides.iter().position(|&s| s == 0) {
            return Err(bad(
                "strides",
                format!("[{i}] is 0, but strides must be ≥ 1"),
            ));
        }
        if !(self.fps.is_finite() && self.fps > 0.0) {
            return Err(bad(
                "fps",
                format!("is {}, but must be a positive number", self.fps),
            ));
        }
        for (i, &[a, b]) in self.contact_pairs.iter().enumerate() {
            if a >= self.joints || b >= self.joints {
                return Err(bad(
                    "contact_pairs",
                    format!(
                        "[{i}] = [{a}, {b}] names a joint outside 0..{}",
                        self.joints
                    ),
                ));
            }
        }
        for (i, name) in self.templates.iter().enumerate() {
            if name.is_empty() {
                return Err(bad("templates", format!("[{i}] is an empty name")));
            }
            if self.templates[..i].contains(name) {
                return Err(bad("templates", format!("names `{name}` twice")));
            }
        }
        Ok(())
    }

    /// The parent of joint `j`, `None` for the root.
    pub fn parent(&self, j: usize) -> Option<usize> {
        self.parents.get(j).and_then(|&p| usize::try_from(p).ok())
    }

    /// `J − 1`, the number of bones (bone `j − 1` joins `parents[j]` to `j`).
    pub fn bones(&self) -> usize {
        self.joints.saturating_sub(1)
    }

    /// Input width of G-GRU1: the scale `s_j` plus `q̂⁰`, `q̂^{T−1}`, `Δ`
    /// (10).
    pub fn ggru1_input(&self) -> usize {
        1 + 9
    }

    /// Input width of G-GRU2: `c_B` plus `q̂⁰`, `q̂^{T−1}`, `Δ` (`d_c + 9`).
    pub fn ggru2_input(&self) -> usize {
        self.condition + 9
    }

    /// The sampler's latent layout for this model's sizes.
    pub fn latent_layout(&self) -> interaug_runtime::sampler::LatentLayout {
        // The sizes of any model we can hold in memory fit in u32; saturate
        // rather than wrap if not.
        let n = |v: usize| u32::try_from(v).unwrap_or(u32::MAX);
        interaug_runtime::sampler::LatentLayout::new(
            n(self.joints),
            n(self.hidden),
            n(self.skeleton_latent),
        )
    }
}
