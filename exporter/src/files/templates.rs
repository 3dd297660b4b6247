//! `templates.safetensors`: the captured interactions the rollouts start from.

use std::path::Path;

use crate::error::{Error, Result};
use crate::files::config::Config;
use crate::files::tensor_file::TensorFile;
use crate::tensor::Clip;

/// One template: a captured interaction on the scale-1 skeletons.
#[derive(Clone, Debug, PartialEq)]
pub struct Template {
    /// Its name (`handshake`, ...).
    pub name: String,
    /// `q̂_A`, `[T, J, 3]`: A's motion (`<name>.q_a`).
    pub q_a: Clip,
    /// `q̂_B`, `[T, J, 3]`: B's motion (`<name>.q_b`), same `T`.
    pub q_b: Clip,
}

impl Template {
    /// `T`, frames of the clip.
    pub fn frames(&self) -> usize {
        self.q_a.frames()
    }
}

/// All templates of a model, in the order of the config's `templates`.
#[derive(Clone, Debug, PartialEq)]
pub struct Templates {
    templates: Vec<Template>,
}

impl Templates {
    /// Reads `templates.safetensors` at `path`: every name the config lists
    /// must be there as `<name>.q_a` and `<name>.q_b`, `[T, J, 3]` with one
    /// `T ≥ 1` for both. Other keys are ignored.
    pub fn load(path: &Path, config: &Config) -> Result<Self> {
        Self::from_file(&TensorFile::read(path)?, config)
    }

    /// Parses templates from bytes; `path` is used in messages only.
    pub fn from_bytes(bytes: Vec<u8>, path: &Path, config: &Config) -> Result<Self> {
        Self::from_file(&TensorFile::from_bytes(bytes, path), config)
    }

    fn from_file(file: &TensorFile, config: &Config) -> Result<Self> {
        let t = file.parse()?;
        let mut templates = Vec::with_capacity(config.templates.len());
        for name in &config.templates {
            let q_a = t.clip_any_length(&format!("{name}.q_a"), config.joints)?;
            let q_b = t.clip(&format!("{name}.q_b"), q_a.frames(), config.joints)?;
            templates.push(Template {
                name: name.clone(),
                q_a,
                q_b,
            });
        }
        Ok(Self { templates })
    }

    /// The template called `name`.
    pub fn get(&self, name: &str) -> Result<&Template> {
        self.templates
            .iter()
            .find(|t| t.name == name)
            .ok_or_else(|| Error::UnknownTemplate {
                name: name.to_owned(),
                available: self.names().collect::<Vec<_>>().join(", "),
            })
    }

    /// Template names, in order.
    pub fn names(&self) -> impl Iterator<Item = &str> {
        self.templates.iter().map(|t| t.name.as_str())
    }

    /// All templates, in order.
    pub fn iter(&self) -> impl Iterator<Item = &Template> {
        self.templates.iter()
    }

    /// Number of templates.
    pub fn len(&self) -> usize {
        self.templates.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.templates.is_empty()
    }
}
