//! `weights.safetensors`: the inference-side tensors of MODEL.md §6, typed.
//!
//! Loading first checks the sizes the config claims against a few "anchor"
//! tensors (so a config edited to `hidden = 64` beside 256-wide weights
//! fails as a [`Error::ConfigMismatch`] naming the field), then reads every
//! key with its exact expected shape. Keys not listed in §6 (training-only
//! modules) are ignored.

use std::path::Path;

use crate::error::{Error, Result};
use crate::files::config::Config;
use crate::files::tensor_file::{TensorFile, TensorView};
use crate::tensor::Matrix;

/// A PyTorch linear layer: `y = x Wᵀ + b`.
#[derive(Clone, Debug, PartialEq)]
pub struct Linear {
    /// `W`, `[out, in]`.
    pub weight: Matrix,
    /// `b`, `[out]`.
    pub bias: Vec<f32>,
}

impl Linear {
    /// Input width.
    pub fn inputs(&self) -> usize {
        self.weight.cols()
    }

    /// Output width.
    pub fn outputs(&self) -> usize {
        self.weight.rows()
    }
}

/// MLP2, the skeleton prior decoder (MODEL.md §1): `d_z → 128 → 64 → 32 → J−1`.
#[derive(Clone, Debug, PartialEq)]
pub struct Mlp2 {
    /// `mlp2.0` … `mlp2.3`.
    pub layers: [Linear; 4],
}

/// One G-GRU (MODEL.md §2): the cell and its output head.
#[derive(Clone, Debug, PartialEq)]
pub struct GGru {
    /// `A`, `[J, J]`.
    pub adjacency: Matrix,
    /// `W_g`, `[d_h, d_h]`, no bias.
    pub w_g: Matrix,
    /// `x_r`, `d_in → d_h`.
    pub x_r: Linear,
    /// `x_u`, `d_in → d_h`.
    pub x_u: Linear,
    /// `x_c`, `d_in → d_h`.
    pub x_c: Linear,
    /// `h_r`, `d_h → d_h`.
    pub h_r: Linear,
    /// `h_u`, `d_h → d_h`.
    pub h_u: Linear,
    /// `h_c`, `d_h → d_h`.
    pub h_c: Linear,
    /// `head.0`, `head.1` (`d_h → d_h`) and `head.2` (`d_h → 3`).
    pub head: [Linear; 3],
}

/// Inference-time BatchNorm parameters (eps `1e-5`).
#[derive(Clone, Debug, PartialEq)]
pub struct BatchNorm {
    /// `γ`.
    pub weight: Vec<f32>,
    /// `β`.
    pub bias: Vec<f32>,
    /// Running mean.
    pub running_mean: Vec<f32>,
    /// Running variance.
    pub running_var: Vec<f32>,
}

/// The BatchNorm epsilon of the reference (PyTorch's default).
pub const BATCH_NORM_EPS: f64 = 1e-5;

impl BatchNorm {
    /// The per-channel affine map of inference, `y = γ·x + β` with
    /// `γ = weight / sqrt(running_var + ε)` and `β = bias − running_mean·γ`.
    pub fn inference_affine(&self) -> (Vec<f64>, Vec<f64>) {
        let gamma: Vec<f64> = self
            .weight
            .iter()
            .zip(&self.running_var)
            .map(|(&w, &v)| f64::from(w) / (f64::from(v) + BATCH_NORM_EPS).sqrt())
            .collect();
        let beta = self
            .bias
            .iter()
            .zip(&self.running_mean)
            .zip(&gamma)
            .map(|((&b, &m), &g)| f64::from(b) - f64::from(m) * g)
            .collect();
        (gamma, beta)
    }
}

/// One ST-GCN block (MODEL.md §4).
#[derive(Clone, Debug, PartialEq)]
pub struct StGcnBlock {
    /// `W_i`, `[c_in, c_out]` (applied after `A_n`).
    pub w: Matrix,
    /// `U_i`, `[c_in, c_out]`.
    pub u: Matrix,
    /// `b_i`, `[c_out]`.
    pub b: Vec<f32>,
    /// BatchNorm 1, followed by relu.
    pub bn1: BatchNorm,
    /// Temporal convolution weight `[c_out, c_out, k_t]`, flat row-major.
    pub tconv_weight: Vec<f32>,
    /// Temporal convolution bias `[c_out]`.
    pub tconv_bias: Vec<f32>,
    /// BatchNorm 2 (no relu after it).
    pub bn2: BatchNorm,
    /// Temporal stride (from the config's `strides`).
    pub stride: usize,
}

/// ST-GCN3, the condition encoder on B's motion (MODEL.md §4).
#[derive(Clone, Debug, PartialEq)]
pub struct StGcn {
    /// `A_n`, `[J, J]`.
    pub adjacency: Matrix,
    /// One block per entry of the config's `strides`.
    pub blocks: Vec<StGcnBlock>,
}

/// All inference-side weights of a model.
#[derive(Clone, Debug, PartialEq)]
pub struct Weights {
    /// MLP2 (`mlp2.*`).
    pub mlp2: Mlp2,
    /// G-GRU1, B's motion (`ggru1.*`).
    pub ggru1: GGru,
    /// G-GRU2, A's motion (`ggru2.*`).
    pub ggru2: GGru,
    /// ST-GCN3 (`stgcn3.*`).
    pub stgcn3: StGcn,
}

impl Weights {
    /// Reads `weights.safetensors` at `path` and checks it against `config`.
    pub fn load(path: &Path, config: &Config) -> Result<Self> {
        let file = TensorFile::read(path)?;
        Self::from_file(&file, config)
    }

    /// Parses weights from bytes; `path` is used in messages only.
    pub fn from_bytes(bytes: Vec<u8>, path: &Path, config: &Config) -> Result<Self> {
        Self::from_file(&TensorFile::from_bytes(bytes, path), config)
    }

    fn from_file(file: &TensorFile, config: &Config) -> Result<Self> {
        let t = file.parse()?;
        check_anchors(&t, config)?;
        let mlp_sizes = [
            (config.skeleton_latent, 128),
            (128, 64),
            (64, 32),
            (32, config.bones()),
        ];
        let mlp_layer = |i: usize| {
            let (inp, out) = mlp_sizes[i];
            linear(&t, &format!("mlp2.{i}"), inp, out)
        };
        let mlp2 = Mlp2 {
            layers: [mlp_layer(0)?, mlp_layer(1)?, mlp_layer(2)?, mlp_layer(3)?],
        };
        let ggru1 = ggru(&t, "ggru1", config, config.ggru1_input())?;
        let ggru2 = ggru(&t, "ggru2", config, config.ggru2_input())?;
        let stgcn3 = stgcn(&t, config)?;
        Ok(Self {
            mlp2,
            ggru1,
            ggru2,
            stgcn3,
        })
    }
}

/// Checks the config's sizes against the tensors that reveal them.
fn check_anchors(t: &TensorView<'_>, config: &Config) -> Result<()> {
    // (field, config value, key, rank, axis)
    let anchors: [(&'static str, usize, &str, usize, usize); 5] = [
        ("joints", config.joints, "ggru1.adjacency", 2, 0),
        ("hidden", config.hidden, "ggru1.w_g", 2, 0),
        (
            "skeleton_latent",
            config.skeleton_latent,
            "mlp2.0.weight",
            2,
            1,
        ),
        ("condition", config.condition, "stgcn3.blocks.0.w", 2, 1),
        (
            "temporal_kernel",
            config.temporal_kernel,
            "stgcn3.blocks.0.tconv.weight",
            3,
            2,
        ),
    ];
    for (field, value, key, rank, axis) in anchors {
        let Some(shape) = t.shape_of(key) else {
            continue; // reported as a missing key by the full read
        };
        if shape.len() == rank && shape[axis] != value {
            return Err(Error::ConfigMismatch {
                path: t.path().to_owned(),
                field,
                config: value,
                key: key.to_owned(),
                implied: shape[axis],
                found: shape,
            });
        }
    }
    // The number of blocks is the length of `strides`.
    let blocks = config.strides.len();
    let extra = format!("stgcn3.blocks.{blocks}.w");
    if let Some(found) = t.shape_of(&extra) {
        let mut implied = blocks + 1;
        while t.contains(&format!("stgcn3.blocks.{implied}.w")) {
            implied += 1;
        }
        return Err(Error::ConfigMismatch {
            path: t.path().to_owned(),
            field: "strides.len()",
            config: blocks,
            key: extra,
            found,
            implied,
        });
    }
    Ok(())
}

fn linear(t: &TensorView<'_>, prefix: &str, inputs: usize, outputs: usize) -> Result<Linear> {
    Ok(Linear {
        weight: t.matrix(&format!("{prefix}.weight"), outputs, inputs)?,
        bias: t.vector(&format!("{prefix}.bias"), outputs)?,
    })
}

fn ggru(t: &TensorView<'_>, prefix: &str, config: &Config, d_in: usize) -> Result<GGru> {
    let j = config.joints;
    let h = config.hidden;
    let head = |i: usize, out: usize| linear(t, &format!("{prefix}.head.{i}"), h, out);
    Ok(GGru {
        adjacency: t.matrix(&format!("{prefix}.adjacency"), j, j)?,
        w_g: t.matrix(&format!("{prefix}.w_g"), h, h)?,
        x_r: linear(t, &format!("{prefix}.x_r"), d_in, h)?,
        x_u: linear(t, &format!("{prefix}.x_u"), d_in, h)?,
        x_c: linear(t, &format!("{prefix}.x_c"), d_in, h)?,
        h_r: linear(t, &format!("{prefix}.h_r"), h, h)?,
        h_u: linear(t, &format!("{prefix}.h_u"), h, h)?,
        h_c: linear(t, &format!("{prefix}.h_c"), h, h)?,
        head: [head(0, h)?, head(1, h)?, head(2, 3)?],
    })
}

fn batch_norm(t: &TensorView<'_>, prefix: &str, n: usize) -> Result<BatchNorm> {
    Ok(BatchNorm {
        weight: t.vector(&format!("{prefix}.weight"), n)?,
        bias: t.vector(&format!("{prefix}.bias"), n)?,
        running_mean: t.vector(&format!("{prefix}.running_mean"), n)?,
        running_var: t.vector(&format!("{prefix}.running_var"), n)?,
    })
}

fn stgcn(t: &TensorView<'_>, config: &Config) -> Result<StGcn> {
    let j = config.joints;
    let c = config.condition;
    let k = config.temporal_kernel;
    let mut blocks = Vec::with_capacity(config.strides.len());
    for (i, &stride) in config.strides.iter().enumerate() {
        let p = format!("stgcn3.blocks.{i}");
        let c_in = if i == 0 { 3 } else { c };
        let block = StGcnBlock {
            w: t.matrix(&format!("{p}.w"), c_in, c)?,
            u: t.matrix(&format!("{p}.u"), c_in, c)?,
            b: t.vector(&format!("{p}.b"), c)?,
            bn1: batch_norm(t, &format!("{p}.bn1"), c)?,
            tconv_weight: t.f32(&format!("{p}.tconv.weight"), &[c, c, k])?,
            tconv_bias: t.vector(&format!("{p}.tconv.bias"), c)?,
            bn2: batch_norm(t, &format!("{p}.bn2"), c)?,
            stride,
        };
        for (bn, name) in [(&block.bn1, "bn1"), (&block.bn2, "bn2")] {
            if let Some(index) = bn.running_var.iter().position(|&v| v < 0.0) {
                return Err(Error::BadValue {
                    path: t.path().to_owned(),
                    key: format!("{p}.{name}.running_var"),
                    index,
                    value: bn.running_var[index],
                    rule: "a variance cannot be negative",
                });
            }
        }
        blocks.push(block);
    }
    Ok(StGcn {
        adjacency: t.matrix("stgcn3.adjacency", j, j)?,
        blocks,
    })
}
