//! Shared helpers of interaug's golden and file-error tests (`tests/*.rs`).
//!
//! - [`fixtures_dir`], [`model_dirs`] and [`traced_model_dirs`] find the model folders under
//!   `fixtures/` (or under `$INTERAUG_FIXTURES` when set).
//! - [`TempDir`] is a self-deleting scratch folder.
//! - [`rewrite_safetensors`] copies a safetensors file with tensors dropped,
//!   replaced or added, to build malformed inputs.
//! - [`max_abs_diff`] is the comparison the golden tests use; [`check_cases`]
//!   holds every case of a verified blob to one bound.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU32, Ordering};

use safetensors::{Dtype, SafeTensors};

/// The fixtures folder: `$INTERAUG_FIXTURES` if set, else
/// `<workspace>/fixtures`.
pub fn fixtures_dir() -> PathBuf {
    match std::env::var_os("INTERAUG_FIXTURES") {
        Some(dir) => PathBuf::from(dir),
        None => Path::new(env!("CARGO_MANIFEST_DIR")).join("../fixtures"),
    }
}

/// Every model folder (a folder with a `config.json`) under
/// [`fixtures_dir`], sorted by name.
pub fn model_dirs() -> Vec<PathBuf> {
    let Ok(entries) = std::fs::read_dir(fixtures_dir()) else {
        return Vec::new();
    };
    let mut dirs: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.join("config.json").is_file())
        .collect();
    dirs.sort();
    dirs
}

/// The model folders that hold golden traces (`traces.safetensors`).
pub fn traced_model_dirs() -> Vec<PathBuf> {
    model_dirs()
        .into_iter()
        .filter(|d| interaug_exporter::files::ModelDir::has_traces(d))
        .collect()
}

/// The first model folder, for tests that need any one; panics with a clear
/// message when there is none.
pub fn any_model_dir() -> PathBuf {
    let dirs = model_dirs();
    // Prefer the small model: the file tests copy it.
    dirs.iter()
        .find(|d| d.ends_with("cmu25-small"))
        .or(dirs.first())
        .cloned()
        .unwrap_or_else(|| {
            panic!(
                "no model folder (with config.json) under {}",
                fixtures_dir().display()
            )
        })
}

/// A scratch folder under the system temp dir, removed on drop.
pub struct TempDir {
    path: PathBuf,
}

impl TempDir {
    /// Creates a fresh, empty folder whose name starts with `prefix`.
    pub fn new(prefix: &str) -> Self {
        static COUNTER: AtomicU32 = AtomicU32::new(0);
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.subsec_nanos())
            .unwrap_or(0);
        let path = std::env::temp_dir().join(format!(
            "interaug-{prefix}-{}-{n}-{nanos}",
            std::process::id()
        ));
        std::fs::create_dir_all(&path).unwrap();
        Self { path }
    }

    /// A copy of model folder `src` (its files, not subfolders).
    pub fn copy_of(src: &Path, prefix: &str) -> Self {
        let dir = Self::new(prefix);
        for entry in std::fs::read_dir(src).unwrap() {
            let entry = entry.unwrap();
            if entry.file_type().unwrap().is_file() {
                std::fs::copy(entry.path(), dir.path().join(entry.file_name())).unwrap();
            }
        }
        dir
    }

    /// The folder.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// `path()/name`.
    pub fn join(&self, name: &str) -> PathBuf {
        self.path.join(name)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.path);
    }
}

/// One tensor of a safetensors file, owned.
#[derive(Clone, Debug)]
pub struct OwnedTensor {
    /// Its dtype.
    pub dtype: Dtype,
    /// Its shape.
    pub shape: Vec<usize>,
    /// Its raw little-endian bytes.
    pub bytes: Vec<u8>,
}

impl OwnedTensor {
    /// An `f32` tensor.
    pub fn f32(shape: Vec<usize>, values: &[f32]) -> Self {
        Self {
            dtype: Dtype::F32,
            shape,
            bytes: values.iter().flat_map(|v| v.to_le_bytes()).collect(),
        }
    }

    /// The values of an `f32` tensor.
    pub fn values(&self) -> Vec<f32> {
        self.bytes
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect()
    }
}

/// All tensors and the `__metadata__` of a safetensors file.
pub fn read_safetensors(path: &Path) -> (HashMap<String, OwnedTensor>, HashMap<String, String>) {
    let bytes = std::fs::read(path).unwrap();
    let (_, meta) = SafeTensors::read_metadata(&bytes).unwrap();
    let meta = meta.metadata().clone().unwrap_or_default();
    let st = SafeTensors::deserialize(&bytes).unwrap();
    let tensors = st
        .iter()
        .map(|(name, view)| {
            (
                name.to_owned(),
                OwnedTensor {
                    dtype: view.dtype(),
                    shape: view.shape().to_vec(),
                    bytes: view.data().to_vec(),
                },
            )
        })
        .collect();
    (tensors, meta)
}

/// Writes tensors and metadata as a safetensors file.
pub fn write_safetensors(
    path: &Path,
    tensors: &HashMap<String, OwnedTensor>,
    metadata: HashMap<String, String>,
) {
    let views: Vec<(String, safetensors::tensor::TensorView<'_>)> = tensors
        .iter()
        .map(|(k, t)| {
            let view =
                safetensors::tensor::TensorView::new(t.dtype, t.shape.clone(), &t.bytes).unwrap();
            (k.clone(), view)
        })
        .collect();
    let meta = if metadata.is_empty() {
        None
    } else {
        Some(metadata)
    };
    let bytes = safetensors::serialize(views, meta).unwrap();
    std::fs::write(path, bytes).unwrap();
}

/// Rewrites the safetensors file at `path` in place: `edit` gets all tensors
/// and the metadata and may change them.
pub fn rewrite_safetensors(
    path: &Path,
    edit: impl FnOnce(&mut HashMap<String, OwnedTensor>, &mut HashMap<String, String>),
) {
    let (mut tensors, mut meta) = read_safetensors(path);
    edit(&mut tensors, &mut meta);
    write_safetensors(path, &tensors, meta);
}

/// The largest `|a − b|` and its index (`(0, 0)` for empty slices).
/// Panics when the lengths differ.
pub fn max_abs_diff(a: &[f32], b: &[f32]) -> (f32, usize) {
    assert_eq!(a.len(), b.len(), "compared tensors differ in length");
    let mut worst = (0.0f32, 0usize);
    for (i, (&x, &y)) in a.iter().zip(b).enumerate() {
        let d = (x - y).abs();
        if d > worst.0 || d.is_nan() {
            worst = (d, i);
        }
    }
    worst
}

/// One model's per-case accuracy figures, for [`check_cases`].
pub struct ModelCases<'a> {
    /// The model's name.
    pub name: &'a str,
    /// Its cases' figures (`interaug verify`'s per-case report).
    pub cases: &'a [interaug_exporter::host::CaseReport],
}

/// Prints every case's value of `metric` (`get`) for each model, with the
/// max and RMS; with a bound, fails listing each case above it (or NaN).
/// `label` starts the summary lines (the profile, or empty).
pub fn check_cases(
    label: &str,
    models: &[ModelCases<'_>],
    metric: &str,
    bound: Option<f64>,
    get: fn(&interaug_exporter::host::CaseReport) -> f64,
) {
    let mut failures = Vec::new();
    for m in models {
        let values: Vec<f64> = m.cases.iter().map(get).collect();
        let max = values.iter().copied().fold(0.0, f64::max);
        let rms = (values.iter().map(|v| v * v).sum::<f64>() / values.len().max(1) as f64).sqrt();
        let shown = bound.map_or_else(|| "none".to_owned(), |b| b.to_string());
        println!(
            "{}: {label}{metric} over {} cases: max {max:.4}, RMS {rms:.4} (bound {shown})",
            m.name,
            values.len()
        );
        for (c, v) in m.cases.iter().zip(&values) {
            println!("  {:<44} {v:.4}", c.name);
            if let Some(b) = bound {
                if v.is_nan() || *v > b {
                    failures.push(format!("{}: {}: {metric} = {v:.4} > {b}", m.name, c.name));
                }
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
