//! Loading a model folder: `config.json`, `weights.safetensors`,
//! `templates.safetensors`, the calibration inputs
//! (`calibration.safetensors`, read by [`Calibration`]) and, for tests and
//! `verify`, the golden `traces.safetensors` (read by [`Traces`]).
//!
//! Every loader checks what it reads against the config and returns a
//! specific [`Error`](crate::Error) for a missing file, bad JSON, an
//! inconsistent config, a missing key, a wrong dtype or shape, or a config
//! that disagrees with the weights. Nothing here panics on a bad file.

pub mod config;
pub mod templates;
pub mod traces;
pub mod weights;

mod tensor_file;

pub(crate) use tensor_file::finite_f32_values;

use std::path::{Path, PathBuf};

pub use config::Config;
pub use templates::{Template, Templates};
pub use traces::{Calibration, CaseInfo, CaseInputs, LatentSource, TraceCase, Traces};
pub use weights::Weights;

use crate::error::Result;

/// File name of the config inside a model folder.
pub const CONFIG_FILE: &str = "config.json";
/// File name of the weights inside a model folder.
pub const WEIGHTS_FILE: &str = "weights.safetensors";
/// File name of the templates inside a model folder.
pub const TEMPLATES_FILE: &str = "templates.safetensors";
/// File name of the golden traces inside a model folder.
pub const TRACES_FILE: &str = "traces.safetensors";
/// The calibration inputs beside the weights: the traces format, inputs only
/// (outputs and intermediates may be absent and are never read; see
/// [`Calibration`]), with cases disjoint from the golden ones in
/// [`TRACES_FILE`], so that the golden tests measure inputs the exporter's
/// calibration never saw.
pub const CALIBRATION_FILE: &str = "calibration.safetensors";

/// The files of a model folder in `dir` that a command may read, each
/// labelled `the model folder's <file>` (for
/// [`check_paths`](crate::safe_write::check_paths)).
pub fn model_files(dir: &Path) -> Vec<(String, PathBuf)> {
    [
        CONFIG_FILE,
        WEIGHTS_FILE,
        TEMPLATES_FILE,
        CALIBRATION_FILE,
        TRACES_FILE,
    ]
    .iter()
    .map(|f| (format!("the model folder's {f}"), dir.join(f)))
    .collect()
}

/// A loaded, checked model folder.
#[derive(Clone, Debug, PartialEq)]
pub struct ModelDir {
    /// The folder.
    pub path: PathBuf,
    /// `config.json`.
    pub config: Config,
    /// `weights.safetensors`.
    pub weights: Weights,
    /// `templates.safetensors`.
    pub templates: Templates,
}

impl ModelDir {
    /// Loads `config.json`, `weights.safetensors` and `templates.safetensors`
    /// from `dir`.
    pub fn load(dir: &Path) -> Result<Self> {
        let config = Config::load(&dir.join(CONFIG_FILE))?;
        let weights = Weights::load(&dir.join(WEIGHTS_FILE), &config)?;
        let templates = Templates::load(&dir.join(TEMPLATES_FILE), &config)?;
        Ok(Self {
            path: dir.to_owned(),
            config,
            weights,
            templates,
        })
    }

    /// Whether the folder has a `traces.safetensors`.
    pub fn has_traces(dir: &Path) -> bool {
        dir.join(TRACES_FILE).is_file()
    }

    /// Loads the folder's `traces.safetensors`.
    pub fn traces(&self) -> Result<Traces> {
        Traces::load(&self.path.join(TRACES_FILE), &self.config, &self.templates)
    }

    /// Loads the inputs of the folder's `calibration.safetensors` (the
    /// exporter's default calibration inputs).
    pub fn calibration(&self) -> Result<Calibration> {
        Calibration::load(
            &self.path.join(CALIBRATION_FILE),
            &self.config,
            &self.templates,
        )
    }
}
