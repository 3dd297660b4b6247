//! `interaug-exporter`: the host side of interaug.
//!
//! It reads a model folder produced by the PyTorch reference
//! (`fixtures/<model>/`), runs the network of `shared/MODEL.md` in `f32`, and
//! measures motions with the paper's metrics. Later it will calibrate, fold
//! and quantize the model into the blob the no_std runtime loads.
//!
//! ```text
//! fixtures/<model>/ config.json, weights.safetensors, templates.safetensors
//!    │ files: load + check (typed Config, Weights, Templates, Traces)
//!    ▼
//! float::FloatModel: MLP2 → G-GRU1 → ST-GCN3 → G-GRU2 (generate / retarget / adapt)
//!    │
//!    ▼
//! metrics: E_r, E_b, JPD
//! ```
//!
//! - [`files`]: loaders and their checks; every failure is an [`Error`].
//! - [`float`]: the float path and its numeric contract.
//! - [`metrics`]: `E_r`, `E_b`, `JPD`; [`bone_scales`]: `B_s` from a uniform
//!   scale and the zero-length-bone check (zero-length bones stay at 1).
//! - [`tensor`]: the owned [`Matrix`](tensor::Matrix) and
//!   [`Clip`](tensor::Clip) types.
//! - [`export`]: the export pipeline (calibrate → quantize → blob) and
//!   verification with progress; [`progress`]: the progress lines on stderr.
//! - [`demo`]: `interaug demo`; [`render`]: GIF animations, contact sheets
//!   and plots; [`motion_io`]: CSV and `.npy` motion files
//!   (`docs/MOTION_FORMATS.md`); [`safe_write`]: every output file through
//!   a temporary and a rename, all of a command's or none, and the check
//!   that no output is an input; [`bvh`]: BVH files (rotations fitted to
//!   the output's bone directions on the template's skeleton) and a BVH
//!   reader with forward kinematics.
//!
//! - [`augment`]: `interaug augment`, many motions from a spec on every
//!   core, sharded over machines, resumable, with a manifest.
//!
//! The binary `interaug` is a thin command line over this library.
#![deny(missing_docs)]

pub mod augment;
pub mod bone_scales;
pub mod bvh;
pub mod demo;
pub mod error;
pub mod export;
pub mod files;
pub mod float;
pub mod golden;
pub mod host;
pub mod metrics;
pub mod motion_io;
pub mod progress;
pub mod quant;
pub mod render;
pub mod safe_write;
pub mod tensor;

pub use error::{Error, Result};
