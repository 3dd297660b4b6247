//! ST-GCN3, the condition encoder on B's motion (MODEL.md §4).
//!
//! Activations are `[frames · J, channels]` matrices, frame-major, so a
//! per-joint linear map over all frames is one [`matmul`].

use crate::files::weights::{BatchNorm, StGcn, StGcnBlock};
use crate::float::kernels::matmul;
use crate::tensor::{Clip, Matrix};

/// BatchNorm at inference as `y = γ ⊙ x + β` per channel, with
/// `γ = weight / sqrt(running_var + eps)` and `β = bias − running_mean · γ`
/// (computed and applied in `f64`, rounded to `f32`).
#[derive(Clone, Debug)]
struct Affine {
    gamma: Vec<f64>,
    beta: Vec<f64>,
}

impl Affine {
    fn new(bn: &BatchNorm) -> Self {
        let (gamma, beta) = bn.inference_affine();
        Self { gamma, beta }
    }

    /// Applies the affine map to every row of `m` (channels are columns).
    fn apply(&self, m: &mut Matrix, relu: bool) {
        let cols = m.cols();
        for row in m.data_mut().chunks_exact_mut(cols) {
            for ((v, &g), &b) in row.iter_mut().zip(&self.gamma).zip(&self.beta) {
                let y = (g * f64::from(*v) + b) as f32;
                *v = if relu { y.max(0.0) } else { y };
            }
        }
    }
}

/// One block, prepared.
#[derive(Clone, Debug)]
struct Block {
    /// `[W; U]`, `[2 · c_in, c_out]`: `[A_n X | X] · [W; U] = A_n X W + X U`.
    wu: Matrix,
    b: Vec<f32>,
    bn1: Affine,
    /// `[c_out, c_out, k_t]`, row-major.
    tconv: Vec<f32>,
    tconv_bias: Vec<f32>,
    bn2: Affine,
    kernel: usize,
    stride: usize,
}

impl Block {
    fn new(w: &StGcnBlock, kernel: usize) -> Self {
        let c_in = w.w.rows();
        let wu = Matrix::from_fn(2 * c_in, w.w.cols(), |r, c| {
            if r < c_in {
                w.w.get(r, c)
            } else {
                w.u.get(r - c_in, c)
            }
        });
        Self {
            wu,
            b: w.b.clone(),
            bn1: Affine::new(&w.bn1),
            tconv: w.tconv_weight.clone(),
            tconv_bias: w.tconv_bias.clone(),
            bn2: Affine::new(&w.bn2),
            kernel,
            stride: w.stride,
        }
    }

    /// `x` is `[frames · J, c_in]`; returns `[ceil(frames / stride) · J, c_out]`.
    fn apply(&self, adjacency: &Matrix, x: &Matrix, frames: usize) -> (Matrix, usize) {
        let joints = adjacency.rows();
        let c_in = x.cols();
        // Graph convolution, per frame: S = relu(A_n·X·W + X·U + b).
        let mut ax_x = Matrix::zeros(frames * joints, 2 * c_in);
        for t in 0..frames {
            for j in 0..joints {
                let mut acc = vec![0.0f64; c_in];
                for (k, &a) in adjacency.row(j).iter().enumerate() {
                    let a = f64::from(a);
                    for (acc, &v) in acc.iter_mut().zip(x.row(t * joints + k)) {
                        *acc += a * f64::from(v);
                    }
                }
                let row = ax_x.row_mut(t * joints + j);
                for (dst, &v) in row[..c_in].iter_mut().zip(&acc) {
                    *dst = v as f32;
                }
                row[c_in..].copy_from_slice(x.row(t * joints + j));
            }
        }
        let mut s = matmul(&ax_x, &self.wu, Some(&self.b));
        for v in s.data_mut() {
            *v = v.max(0.0);
        }
        self.bn1.apply(&mut s, true);

        // Temporal convolution per joint, zero padding (k_t − 1) / 2.
        let c = s.cols();
        let k_t = self.kernel;
        let pad = (k_t - 1) / 2;
        let out_frames = frames.div_ceil(self.stride);
        let mut y = Matrix::zeros(out_frames * joints, c);
        for t_out in 0..out_frames {
            for j in 0..joints {
                let row = y.row_mut(t_out * joints + j);
                for (o, dst) in row.iter_mut().enumerate() {
                    let mut acc = f64::from(self.tconv_bias[o]);
                    for i in 0..c {
                        let w = &self.tconv[(o * c + i) * k_t..(o * c + i + 1) * k_t];
                        for (k, &w) in w.iter().enumerate() {
                            // Input frame t·st − pad + k, zero outside the clip.
                            let Some(t_in) = (t_out * self.stride + k).checked_sub(pad) else {
                                continue;
                            };
                            if t_in < frames {
                                acc += f64::from(w) * f64::from(s.get(t_in * joints + j, i));
                            }
                        }
                    }
                    *dst = acc as f32;
                }
            }
        }
        self.bn2.apply(&mut y, false);
        (y, out_frames)
    }
}

/// ST-GCN3 with its weights prepared.
#[derive(Clone, Debug)]
pub(crate) struct Encoder {
    adjacency: Matrix,
    blocks: Vec<Block>,
}

impl Encoder {
    /// Prepares the encoder (weights already checked against the config).
    pub(crate) fn new(w: &StGcn, kernel: usize) -> Self {
        Self {
            adjacency: w.adjacency.clone(),
            blocks: w.blocks.iter().map(|b| Block::new(b, kernel)).collect(),
        }
    }

    /// `c_B = mean over time(Block_n(… Block_1(q_B)))`, `[J, d_c]`.
    ///
    /// `q_b` must have the model's joints and at least one frame.
    pub(crate) fn encode(&self, q_b: &Clip) -> Matrix {
        let joints = q_b.joints();
        let mut frames = q_b.frames();
        let mut x = Matrix::from_fn(frames * joints, 3, |r, c| q_b.data()[r * 3 + c]);
        for block in &self.blocks {
            (x, frames) = block.apply(&self.adjacency, &x, frames);
        }
        let c = x.cols();
        Matrix::from_fn(joints, c, |j, o| {
            let sum: f64 = (0..frames)
                .map(|t| f64::from(x.get(t * joints + j, o)))
                .sum();
            (sum / frames as f64) as f32
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn identity_bn() -> BatchNorm {
        BatchNorm {
            weight: vec![1.0],
            bias: vec![0.0],
            running_mean: vec![0.0],
            running_var: vec![1.0],
        }
    }

    #[test]
    fn temporal_conv_stride_padding_by_hand() {
        // One joint, one channel; the graph part passes x through (U = 1),
        // so the block is TConv with weights [1, 2, 3], stride 2, padding 1.
        let block = StGcnBlock {
            w: Matrix::zeros(1, 1),
            u: Matrix::from_vec(1, 1, vec![1.0]).unwrap(),
            b: vec![0.0],
            bn1: identity_bn(),
            tconv_weight: vec![1.0, 2.0, 3.0],
            tconv_bias: vec![0.5],
            bn2: identity_bn(),
            stride: 2,
        };
        let block = Block::new(&block, 3);
        let adjacency = Matrix::zeros(1, 1);
        let x = Matrix::from_vec(5, 1, vec![1.0, 2.0, 3.0, 4.0, 5.0]).unwrap();
        let (y, frames) = block.apply(&adjacency, &x, 5);
        assert_eq!(frames, 3, "ceil(5 / 2)");
        // Both BatchNorms scale by γ = 1 / sqrt(1 + 1e-5):
        // y[t] = γ · (0.5 + Σ_k w[k] · γ · x[2t − 1 + k]), x zero outside.
        let gamma = 1.0 / (1.0f64 + 1e-5).sqrt();
        let sums = [2.0 + 6.0, 2.0 + 6.0 + 12.0, 4.0 + 10.0];
        for (t, sum) in sums.iter().enumerate() {
            let want = gamma * (0.5 + gamma * sum);
            let got = f64::from(y.get(t, 0));
            assert!((got - want).abs() < 1e-5, "t = {t}: {got} vs {want}");
        }
    }
}
