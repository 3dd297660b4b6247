//! Checked reads from one safetensors file: every tensor is looked up by key,
//! its dtype and shape are checked against what the caller expects, and its
//! values must be finite.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use safetensors::{Dtype, SafeTensors};

use crate::error::{Error, Result};
use crate::tensor::{Clip, Matrix};

/// The bytes of a safetensors file and its path (for error messages).
pub(crate) struct TensorFile {
    path: PathBuf,
    bytes: Vec<u8>,
}

/// A parsed view of a [`TensorFile`].
pub(crate) struct TensorView<'a> {
    path: &'a Path,
    tensors: SafeTensors<'a>,
}

impl TensorFile {
    /// Reads the whole file.
    pub(crate) fn read(path: &Path) -> Result<Self> {
        let bytes = std::fs::read(path).map_err(|source| Error::Io {
            path: path.to_owned(),
            source,
        })?;
        Ok(Self {
            path: path.to_owned(),
            bytes,
        })
    }

    /// Wraps bytes already in memory; `path` is used in messages only.
    pub(crate) fn from_bytes(bytes: Vec<u8>, path: &Path) -> Self {
        Self {
            path: path.to_owned(),
            bytes,
        }
    }

    /// Parses the header (checks offsets cover the buffer exactly).
    pub(crate) fn parse(&self) -> Result<TensorView<'_>> {
        let tensors =
            SafeTensors::deserialize(&self.bytes).map_err(|source| Error::Safetensors {
                path: self.path.clone(),
                source,
            })?;
        Ok(TensorView {
            path: &self.path,
            tensors,
        })
    }

    /// The header's `__metadata__` map (empty when there is none).
    pub(crate) fn metadata(&self) -> Result<HashMap<String, String>> {
        let (_, meta) =
            SafeTensors::read_metadata(&self.bytes).map_err(|source| Error::Safetensors {
                path: self.path.clone(),
                source,
            })?;
        Ok(meta.metadata().clone().unwrap_or_default())
    }
}

impl TensorView<'_> {
    /// The file's path.
    pub(crate) fn path(&self) -> &Path {
        self.path
    }

    /// The shape of `key` if it is present (any dtype).
    pub(crate) fn shape_of(&self, key: &str) -> Option<Vec<usize>> {
        self.tensors.tensor(key).ok().map(|t| t.shape().to_vec())
    }

    /// Whether `key` is present.
    pub(crate) fn contains(&self, key: &str) -> bool {
        self.tensors.tensor(key).is_ok()
    }

    /// The `f32` values of `key`, which must have shape `expected`.
    pub(crate) fn f32(&self, key: &str, expected: &[usize]) -> Result<Vec<f32>> {
        let view = self.tensors.tensor(key).map_err(|_| Error::MissingKey {
            path: self.path.to_owned(),
            key: key.to_owned(),
        })?;
        if view.dtype() != Dtype::F32 {
            return Err(Error::WrongDtype {
                path: self.path.to_owned(),
                key: key.to_owned(),
                found: format!("{:?}", view.dtype()),
            });
        }
        if view.shape() != expected {
            return Err(Error::WrongShape {
                path: self.path.to_owned(),
                key: key.to_owned(),
                expected: expected.to_vec(),
                found: view.shape().to_vec(),
            });
        }
        finite_f32_values(self.path, key, view.data())
    }

    /// A vector `[n]`.
    pub(crate) fn vector(&self, key: &str, n: usize) -> Result<Vec<f32>> {
        self.f32(key, &[n])
    }

    /// A matrix `[rows, cols]`.
    pub(crate) fn matrix(&self, key: &str, rows: usize, cols: usize) -> Result<Matrix> {
        let data = self.f32(key, &[rows, cols])?;
        Matrix::from_vec(rows, cols, data)
    }

    /// A stack of `[steps, rows, cols]` values, flat.
    pub(crate) fn stack(&self, key: &str, shape: [usize; 3]) -> Result<Vec<f32>> {
        self.f32(key, &shape)
    }

    /// A clip `[T, J, 3]` whose `T` is taken from the file (at least 1 frame).
    pub(crate) fn clip_any_length(&self, key: &str, joints: usize) -> Result<Clip> {
        let frames = match self.shape_of(key) {
            Some(shape) if shape.len() == 3 && shape[0] > 0 => shape[0],
            Some(found) => {
                return Err(Error::WrongShape {
                    path: self.path.to_owned(),
                    key: key.to_owned(),
                    expected: vec![found.first().copied().unwrap_or(1).max(1), joints, 3],
                    found,
                })
            }
            None => {
                return Err(Error::MissingKey {
                    path: self.path.to_owned(),
                    key: key.to_owned(),
                })
            }
        };
        self.clip(key, frames, joints)
    }

    /// A clip `[frames, joints, 3]`.
    pub(crate) fn clip(&self, key: &str, frames: usize, joints: usize) -> Result<Clip> {
        let data = self.f32(key, &[frames, joints, 3])?;
        Clip::from_vec(frames, joints, data)
    }
}

/// Decodes little-endian `f32` tensor bytes of `key` in `path`, rejecting any
/// non-finite value with [`Error::BadValue`]. safetensors has checked that the
/// byte length matches shape and dtype; `chunks_exact` would drop a ragged
/// tail in any case.
pub(crate) fn finite_f32_values(path: &Path, key: &str, data: &[u8]) -> Result<Vec<f32>> {
    let values: Vec<f32> = data
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect();
    if let Some(index) = values.iter().position(|v| !v.is_finite()) {
        return Err(Error::BadValue {
            path: path.to_owned(),
            key: key.to_owned(),
            index,
            value: values[index],
            rule: "every value must be finite",
        });
    }
    Ok(values)
}
