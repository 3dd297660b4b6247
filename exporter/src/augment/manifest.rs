//! `manifest.json` of an `interaug augment` folder (`docs/AUGMENT.md` has
//! the schema).
//!
//! The manifest holds no time, host, path or worker count, only what follows
//! from the spec, the blob and the options that change the files: so the
//! merged manifest of N shards is byte for byte the one an unsharded run
//! writes.

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::spec::{BoneFactor, Shard, Spec};
use crate::error::{Error, Result};

/// The `format` field of every manifest.
pub const FORMAT: &str = "interaug-augment/1";
/// The manifest's file name in an output folder.
pub const MANIFEST: &str = "manifest.json";
/// The folder of the motion files.
pub const MOTIONS: &str = "motions";
/// The folder of the per-motion records of a run in progress.
pub const DONE: &str = "done";

/// The blob a run used, from its header.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct BlobId {
    /// The payload's CRC-32 (`0x…`, the header's).
    pub crc32: String,
    /// The blob format version.
    pub format_version: u16,
    /// Payload bytes.
    pub payload_bytes: u32,
}

/// The model folder of a float run: CRC-32 of its three files.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct FloatId {
    /// `config.json`.
    pub config_crc32: String,
    /// `weights.safetensors`.
    pub weights_crc32: String,
    /// `templates.safetensors`.
    pub templates_crc32: String,
}

/// Which implementation computed the motions.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Backend {
    /// `fixed-point` (the runtime) or `float` (the f32 path).
    pub path: String,
    /// The float path's model folder (float runs).
    pub float_model: Option<FloatId>,
}

/// What makes two runs the same: shards of one run share all of it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Identity {
    /// The normalized spec.
    pub spec: Spec,
    /// Motions in the whole spec.
    pub motions_total: usize,
    /// The blob.
    pub blob: BlobId,
    /// The implementation.
    pub backend: Backend,
    /// The file formats written per motion, in order.
    pub formats: Vec<String>,
    /// The joint names in the CSV and C3D files (empty: `j0`, …).
    pub joint_names: Vec<String>,
}

/// One file of a motion.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct FileEntry {
    /// Relative to the output folder, `/`-separated.
    pub path: String,
    /// Its size.
    pub bytes: u64,
    /// CRC-32 of its bytes (`0x…`; the blob's CRC, `runtime/FORMAT.md`).
    pub crc32: String,
}

/// One motion of the manifest.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Record {
    /// Position in the expanded spec (0-based).
    pub index: usize,
    /// Name (of its files).
    pub name: String,
    /// The spec line it comes from.
    pub spec_line: String,
    /// The template.
    pub template: String,
    /// `retarget`, `generate` or `adapt`.
    pub task: String,
    /// B's uniform scale (retarget).
    pub scale: Option<f32>,
    /// The single-bone change (retarget), if any.
    pub bone: Option<BoneFactor>,
    /// The sampler seed; `null`: zero latents.
    pub seed: Option<u64>,
    /// The B motion's name (adapt); not written for the other tasks.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub motion_b: Option<String>,
    /// `B_s` as used (retarget: the input rounded to the blob's format;
    /// generate: MLP2's; adapt, which has none: the given B motion's mean
    /// bone lengths ÷ the template's, [`crate::bvh::measured_scales`]).
    pub b_s: Vec<f32>,
    /// Mean of `B_s` over the bones with length.
    pub b_scale_mean: f64,
    /// Frames (A and B).
    pub frames: usize,
    /// `E_b` of B against the template's bone lengths × `B_s`, mm; `null`
    /// for adapt (B is the given motion, not the network's).
    pub e_b_b_mm: Option<f64>,
    /// `E_b` of A against A's template bone lengths, mm.
    pub e_b_a_mm: f64,
    /// `JPD` against the template over the contact pairs, mm.
    pub jpd_mm: f64,
    /// Its files.
    pub files: Vec<FileEntry>,
}

/// `manifest.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// [`FORMAT`].
    pub format: String,
    /// Whether every motion of the shard is done.
    pub complete: bool,
    /// The run.
    #[serde(flatten)]
    pub identity: Identity,
    /// The share of the spec (`0/1`: all of it).
    pub shard: Shard,
    /// Motions in this shard.
    pub motions_in_shard: usize,
    /// The motions done, by index.
    pub motions: Vec<Record>,
}

/// Motions of shard `shard` in a spec of `total`.
pub fn in_shard(total: usize, shard: Shard) -> usize {
    (total + shard.count - 1 - shard.index) / shard.count
}

/// `0x1b625af0`.
pub fn crc_text(crc: u32) -> String {
    format!("{crc:#010x}")
}

impl Manifest {
    /// The file's bytes: pretty JSON and a newline.
    pub fn to_bytes(&self) -> Result<Vec<u8>> {
        let mut v = serde_json::to_vec_pretty(self).map_err(|e| Error::BadInput {
            what: "manifest",
            expected: "serializable".into(),
            found: e.to_string(),
        })?;
        v.push(b'\n');
        Ok(v)
    }

    /// Reads `dir`'s manifest; `None` if there is none.
    pub fn read(dir: &Path) -> Result<Option<Self>> {
        let path = dir.join(MANIFEST);
        if !path.exists() {
            return Ok(None);
        }
        let bytes = std::fs::read(&path).map_err(|source| Error::Io {
            path: path.clone(),
            source,
        })?;
        let m: Manifest = serde_json::from_slice(&bytes).map_err(|source| Error::Json {
            path: path.clone(),
            what: "the augment manifest",
            source,
        })?;
        if m.format != FORMAT {
            return Err(Error::Augment {
                dir: dir.to_owned(),
                reason: format!(
                    "{MANIFEST} has format {:?}; this interaug reads {FORMAT:?}",
                    m.format
                ),
            });
        }
        Ok(Some(m))
    }

    /// The first field in which `other` is another run (spec, blob,
    /// backend, formats, joint names), as `what: here …, now …`.
    pub fn differs(&self, other: &Identity) -> Option<String> {
        let me = &self.identity;
        let show = |v: &dyn erased::Show| v.show();
        let fields: [(&str, &dyn erased::Show, &dyn erased::Show); 5] = [
            ("spec", &me.spec, &other.spec),
            ("blob", &me.blob, &other.blob),
            ("backend", &me.backend, &other.backend),
            ("formats", &me.formats, &other.formats),
            ("joint names", &me.joint_names, &other.joint_names),
        ];
        fields
            .into_iter()
            .find(|(_, a, b)| show(*a) != show(*b))
            .map(|(what, a, b)| format!("{what}: {} there, {} now", show(a), show(b)))
    }
}

/// Compact JSON of the identity's fields, to compare and show them.
mod erased {
    /// A field shown as compact JSON.
    pub trait Show {
        /// The JSON text.
        fn show(&self) -> String;
    }

    impl<T: serde::Serialize> Show for T {
        fn show(&self) -> String {
            serde_json::to_string(self).unwrap_or_default()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shard_sizes_add_up() {
        for total in 0..20 {
            for count in 1..6 {
                let sum: usize = (0..count)
                    .map(|index| in_shard(total, Shard { index, count }))
                    .sum();
                assert_eq!(sum, total);
                for index in 0..count {
                    let n = (0..total).filter(|i| i % count == index).count();
                    assert_eq!(in_shard(total, Shard { index, count }), n);
                }
            }
        }
        assert_eq!(crc_text(0x1b62_5af0), "0x1b625af0");
        assert_eq!(crc_text(0xaf), "0x000000af");
    }
}
