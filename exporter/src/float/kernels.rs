//! The numeric kernels of the float path and their contract.
//!
//! # Numeric contract
//!
//! - Every product of a matrix multiplication or linear layer is formed
//!   exactly (an `f32 · f32` product fits in `f64`) and summed in `f64` in
//!   the order of the inner index; the bias is added in `f64`; the result is
//!   rounded to `f32` once, per layer output. Each layer output is thus
//!   within half an `f32` ulp (plus a `k · 2⁻⁵³` relative summation error) of
//!   the exact value — closer than PyTorch's own `f32` accumulation, so the
//!   two differ by PyTorch's rounding, about `1e-7` relative per layer.
//! - Element-wise operations (gate sums, `⊙`, the GRU update) are plain `f32`
//!   arithmetic, in the order MODEL.md writes them.
//! - `σ` and `tanh` are evaluated in `f64` and rounded to `f32` (correctly
//!   rounded in practice; PyTorch's are within 1–2 ulps).

use crate::files::weights::Linear;
use crate::tensor::Matrix;

/// Rows of `a` per register tile of [`matmul_packed`] (the `f64` lanes).
const MR: usize = 4;
/// Columns of `b` per register tile (and per packed panel).
const NR: usize = 4;

/// A `[k, n]` right-hand matrix packed for [`matmul_packed`]: converted to
/// `f64` (exactly) and cut into column panels of [`NR`] columns, each stored
/// `[k][NR]` contiguously; the last panel is padded with zero columns.
#[derive(Clone, Debug)]
pub(crate) struct PackedB {
    k: usize,
    n: usize,
    /// Panel `p` is `panels[p·k .. (p+1)·k]`.
    panels: Vec<[f64; NR]>,
}

impl PackedB {
    /// Packs `b`, `[k, n]`.
    pub(crate) fn new(b: &Matrix) -> Self {
        let (k, n) = (b.rows(), b.cols());
        let mut panels = Vec::with_capacity(n.div_ceil(NR) * k);
        for c0 in (0..n).step_by(NR) {
            for kk in 0..k {
                panels.push(core::array::from_fn(|c| {
                    if c0 + c < n {
                        f64::from(b.get(kk, c0 + c))
                    } else {
                        0.0
                    }
                }));
            }
        }
        Self { k, n, panels }
    }

    /// Rows (`k`).
    pub(crate) fn rows(&self) -> usize {
        self.k
    }
}

/// `a` converted to `f64` and cut into blocks of [`MR`] rows, each stored
/// `[k][MR]` (the rows of one `k` side by side); the last block is padded
/// with zero rows.
fn pack_a(a: &Matrix) -> Vec<[f64; MR]> {
    let (m, k) = (a.rows(), a.cols());
    let mut blocks = Vec::with_capacity(m.div_ceil(MR) * k);
    for r0 in (0..m).step_by(MR) {
        for kk in 0..k {
            blocks.push(core::array::from_fn(|r| {
                if r0 + r < m {
                    f64::from(a.get(r0 + r, kk))
                } else {
                    0.0
                }
            }));
        }
    }
    blocks
}

/// `a · b (+ bias)` with `a: [m, k]`, `b: [k, n]`, `bias: [n]`, under the
/// contract of this module.
///
/// The caller guarantees `a.cols() == b.rows()` and `bias.len() == n`
/// (checked once when a model is built, never per call).
pub(crate) fn matmul(a: &Matrix, b: &Matrix, bias: Option<&[f32]>) -> Matrix {
    matmul_packed(a, &PackedB::new(b), bias)
}

/// [`matmul`] with `b` already packed.
///
/// Each output is accumulated in its own `f64` lane over `kk = 0..k` in
/// order, so the blocking changes no bit of the result; it only keeps an
/// `MR × NR` tile of accumulators in registers and each panel of `b` in L1
/// while all row blocks of `a` pass over it.
pub(crate) fn matmul_packed(a: &Matrix, b: &PackedB, bias: Option<&[f32]>) -> Matrix {
    debug_assert_eq!(a.cols(), b.k);
    let (m, k, n) = (a.rows(), b.k, b.n);
    let mut out = Matrix::zeros(m, n);
    if k == 0 {
        // No products: the output is the bias.
        for r in 0..m {
            for (c, y) in out.row_mut(r).iter_mut().enumerate() {
                *y = bias.map_or(0.0, |b| b[c]);
            }
        }
        return out;
    }
    let a_blocks = pack_a(a);
    for (p, panel) in b.panels.chunks_exact(k).enumerate() {
        let c0 = p * NR;
        let cols = NR.min(n - c0);
        for (blk, a_block) in a_blocks.chunks_exact(k).enumerate() {
            // acc[c][r]: column c0 + c of row r0 + r.
            let mut acc = [[0.0f64; MR]; NR];
            for (a_kk, b_kk) in a_block.iter().zip(panel) {
                for (acc_c, &w) in acc.iter_mut().zip(b_kk) {
                    for (lane, &x) in acc_c.iter_mut().zip(a_kk) {
                        *lane += x * w;
                    }
                }
            }
            let r0 = blk * MR;
            for r in 0..MR.min(m - r0) {
                let row = &mut out.row_mut(r0 + r)[c0..c0 + cols];
                for (c, (y, acc_c)) in row.iter_mut().zip(&acc).enumerate() {
                    let bias = bias.map_or(0.0, |b| f64::from(b[c0 + c]));
                    *y = (acc_c[r] + bias) as f32;
                }
            }
        }
    }
    out
}

/// A linear layer prepared for [`matmul`]: `y = x Wᵀ + b` with `Wᵀ` stored
/// `[in, out]`.
#[derive(Clone, Debug)]
pub(crate) struct Dense {
    /// `Wᵀ`, `[in, out]`, packed.
    wt: PackedB,
    /// `b`, `[out]`.
    bias: Vec<f32>,
}

impl Dense {
    /// Prepares one PyTorch linear layer.
    pub(crate) fn new(layer: &Linear) -> Self {
        Self {
            wt: PackedB::new(&layer.weight.transpose()),
            bias: layer.bias.clone(),
        }
    }

    /// Prepares layers with one input width side by side: the output is the
    /// concatenation of their outputs, each computed exactly as by
    /// [`Dense::new`] (the packing changes no bit).
    pub(crate) fn packed(layers: &[&Linear]) -> Self {
        let inputs = layers.first().map_or(0, |l| l.inputs());
        let outputs: usize = layers.iter().map(|l| l.outputs()).sum();
        let mut wt = Matrix::zeros(inputs, outputs);
        let mut bias = Vec::with_capacity(outputs);
        let mut col = 0;
        for layer in layers {
            for o in 0..layer.outputs() {
                for i in 0..inputs {
                    wt.row_mut(i)[col + o] = layer.weight.get(o, i);
                }
            }
            bias.extend_from_slice(&layer.bias);
            col += layer.outputs();
        }
        Self {
            wt: PackedB::new(&wt),
            bias,
        }
    }

    /// A bias-free layer `y = x Wᵀ`.
    pub(crate) fn without_bias(weight: &Matrix) -> Self {
        Self {
            wt: PackedB::new(&weight.transpose()),
            bias: vec![0.0; weight.rows()],
        }
    }

    /// Input width.
    pub(crate) fn inputs(&self) -> usize {
        self.wt.rows()
    }

    /// Applies the layer to each row of `x` (`[rows, in]` → `[rows, out]`).
    pub(crate) fn apply(&self, x: &Matrix) -> Matrix {
        matmul_packed(x, &self.wt, Some(&self.bias))
    }
}

/// `max(x, 0)` in place.
pub(crate) fn relu(m: &mut Matrix) {
    for v in m.data_mut() {
        *v = v.max(0.0);
    }
}

/// The logistic function, evaluated in `f64`, rounded to `f32`.
pub(crate) fn sigmoid(x: f32) -> f32 {
    (1.0 / (1.0 + (-f64::from(x)).exp())) as f32
}

/// `tanh`, evaluated in `f64`, rounded to `f32`.
pub(crate) fn tanh(x: f32) -> f32 {
    f64::from(x).tanh() as f32
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matmul_small_by_hand() {
        // [[1, 2, 3], [4, 5, 6]] · [[1, 0], [0, 1], [1, 1]] + [10, 20]
        let a = Matrix::from_fn(2, 3, |r, c| (r * 3 + c + 1) as f32);
        let b = Matrix::from_vec(3, 2, vec![1.0, 0.0, 0.0, 1.0, 1.0, 1.0]).unwrap();
        let y = matmul(&a, &b, Some(&[10.0, 20.0]));
        assert_eq!(y.data(), &[14.0, 25.0, 20.0, 31.0]);
    }

    #[test]
    fn matmul_matches_f64_reference_for_every_tile_edge() {
        for m in 1..=9 {
            for n in [1, 3, 4, 5, 11] {
                let a = Matrix::from_fn(m, 37, |r, c| ((r * 37 + c) as f32 * 0.37).sin());
                let b = Matrix::from_fn(37, n, |r, c| ((r * n + c) as f32 * 0.11).cos());
                let bias: Vec<f32> = (0..n).map(|o| o as f32 * 0.5).collect();
                let y = matmul(&a, &b, Some(&bias));
                assert_eq!(y.shape(), [m, n]);
                for r in 0..m {
                    for (o, &bias) in bias.iter().enumerate() {
                        let mut want = 0.0f64;
                        for k in 0..37 {
                            want += f64::from(a.get(r, k)) * f64::from(b.get(k, o));
                        }
                        want += f64::from(bias);
                        assert_eq!(y.get(r, o), want as f32, "m {m} n {n} row {r} col {o}");
                    }
                }
            }
        }
    }

    #[test]
    fn packed_dense_is_bitwise_the_separate_layers() {
        let layer = |seed: f32, out: usize| Linear {
            weight: Matrix::from_fn(out, 7, |o, i| ((o * 7 + i) as f32 * seed).sin()),
            bias: (0..out).map(|o| o as f32 * seed).collect(),
        };
        let (l1, l2) = (layer(0.3, 5), layer(0.7, 4));
        let x = Matrix::from_fn(6, 7, |r, c| ((r + 2 * c) as f32).cos());
        let packed = Dense::packed(&[&l1, &l2]).apply(&x);
        let y1 = Dense::new(&l1).apply(&x);
        let y2 = Dense::new(&l2).apply(&x);
        for r in 0..6 {
            assert_eq!(&packed.row(r)[..5], y1.row(r));
            assert_eq!(&packed.row(r)[5..], y2.row(r));
        }
    }

    #[test]
    fn activations() {
        assert_eq!(sigmoid(0.0), 0.5);
        assert_eq!(tanh(0.0), 0.0);
        assert!((sigmoid(2.0) - 0.880_797_1).abs() < 1e-7);
        assert!((tanh(0.5) - 0.462_117_16).abs() < 1e-7);
        assert_eq!(sigmoid(-200.0), 0.0);
        assert_eq!(tanh(50.0), 1.0);
    }
}
