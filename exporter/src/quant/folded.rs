//! The model with everything folded that the blob folds, in `f64`, and an
//! instrumented forward pass that records the activation ranges the
//! quantizer turns into formats (calibration).
//!
//! Folds (MODEL.md §2, §4): `W_h' = W_h · W_g` for the three `lin_h*`
//! (`A` is applied to `H` first, so the cell computes `lin_h'(A·H)`);
//! BatchNorm 1 becomes a per-channel affine `γ₁ ⊙ s + β₁`; BatchNorm 2 is
//! folded into the temporal convolution, whose weight is rearranged to
//! `[c_out, k_t · c_out]` (frame-major window).

use crate::files::weights::{GGru, Linear, StGcnBlock, Weights};
use crate::files::Config;

/// A dense layer `y = W x + b`, `W` `[out][in]` row-major.
#[derive(Clone, Debug)]
pub struct Dense {
    /// Output channels.
    pub outputs: usize,
    /// Input width.
    pub inputs: usize,
    /// `[outputs · inputs]`.
    pub w: Vec<f64>,
    /// `[outputs]`.
    pub b: Vec<f64>,
}

impl Dense {
    fn from_linear(l: &Linear) -> Self {
        Self {
            outputs: l.outputs(),
            inputs: l.inputs(),
            w: l.weight.data().iter().map(|&v| f64::from(v)).collect(),
            b: l.bias.iter().map(|&v| f64::from(v)).collect(),
        }
    }

    /// `y[r] = W x[r] + b` for `rows` rows of `x`.
    pub fn apply(&self, x: &[f64], rows: usize) -> Vec<f64> {
        let mut y = vec![0.0; rows * self.outputs];
        for r in 0..rows {
            let xr = &x[r * self.inputs..(r + 1) * self.inputs];
            for o in 0..self.outputs {
                let wr = &self.w[o * self.inputs..(o + 1) * self.inputs];
                let s: f64 = wr.iter().zip(xr).map(|(a, b)| a * b).sum();
                y[r * self.outputs + o] = s + self.b[o];
            }
        }
        y
    }
}

/// G-GRU with `W_g` folded.
#[derive(Clone, Debug)]
pub struct FGGru {
    /// `A`, `[J · J]`.
    pub adjacency: Vec<f64>,
    /// `x_r`, `x_u`, `x_c`.
    pub x: [Dense; 3],
    /// `h_r·W_g`, `h_u·W_g`, `h_c·W_g`.
    pub h: [Dense; 3],
    /// The head.
    pub head: [Dense; 3],
}

fn fold_wg(h: &Linear, w_g: &crate::tensor::Matrix) -> Dense {
    let d = w_g.rows();
    let mut w = vec![0.0; h.outputs() * d];
    for o in 0..h.outputs() {
        for k in 0..d {
            let a = f64::from(h.weight.get(o, k));
            if a == 0.0 {
                continue;
            }
            for i in 0..d {
                w[o * d + i] += a * f64::from(w_g.get(k, i));
            }
        }
    }
    Dense {
        outputs: h.outputs(),
        inputs: d,
        w,
        b: h.bias.iter().map(|&v| f64::from(v)).collect(),
    }
}

impl FGGru {
    fn new(g: &GGru) -> Self {
        Self {
            adjacency: g.adjacency.data().iter().map(|&v| f64::from(v)).collect(),
            x: [
                Dense::from_linear(&g.x_r),
                Dense::from_linear(&g.x_u),
                Dense::from_linear(&g.x_c),
            ],
            h: [
                fold_wg(&g.h_r, &g.w_g),
                fold_wg(&g.h_u, &g.w_g),
                fold_wg(&g.h_c, &g.w_g),
            ],
            head: [
                Dense::from_linear(&g.head[0]),
                Dense::from_linear(&g.head[1]),
                Dense::from_linear(&g.head[2]),
            ],
        }
    }
}

/// One encoder block, folded.
#[derive(Clone, Debug)]
pub struct FBlock {
    /// `[A_n X | X] → c_out`, weight `[c_out, 2 c_in]`.
    pub graph: Dense,
    /// BN1 `γ`.
    pub gamma: Vec<f64>,
    /// BN1 `β`.
    pub beta: Vec<f64>,
    /// TConv with BN2 folded, weight `[c_out, k_t · c_out]`.
    pub tconv: Dense,
    /// Temporal stride.
    pub stride: usize,
}

impl FBlock {
    fn new(b: &StGcnBlock, k: usize) -> Self {
        let c_in = b.w.rows();
        let c = b.w.cols();
        let mut w = vec![0.0; c * 2 * c_in];
        for o in 0..c {
            for i in 0..c_in {
                w[o * 2 * c_in + i] = f64::from(b.w.get(i, o));
                w[o * 2 * c_in + c_in + i] = f64::from(b.u.get(i, o));
            }
        }
        let graph = Dense {
            outputs: c,
            inputs: 2 * c_in,
            w,
            b: b.b.iter().map(|&v| f64::from(v)).collect(),
        };
        let (gamma, beta) = b.bn1.inference_affine();
        let (g2, b2) = b.bn2.inference_affine();
        let mut tw = vec![0.0; c * k * c];
        for o in 0..c {
            for i in 0..c {
                for kk in 0..k {
                    tw[o * k * c + kk * c + i] =
                        g2[o] * f64::from(b.tconv_weight[(o * c + i) * k + kk]);
                }
            }
        }
        let tb = (0..c)
            .map(|o| g2[o] * f64::from(b.tconv_bias[o]) + b2[o])
            .collect();
        Self {
            graph,
            gamma,
            beta,
            tconv: Dense {
                outputs: c,
                inputs: k * c,
                w: tw,
                b: tb,
            },
            stride: b.stride,
        }
    }
}

/// Running maximum of `|x|`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Range(pub f64);

impl Range {
    /// Widens the range to cover `values`.
    pub fn see(&mut self, values: &[f64]) {
        for &v in values {
            self.0 = self.0.max(v.abs());
        }
    }
}

/// The activation ranges of one G-GRU.
#[derive(Clone, Copy, Debug, Default)]
pub struct GGruRanges {
    /// The condition columns of `X`.
    pub cond: Range,
    /// `Δ`.
    pub delta: Range,
    /// `A·H`.
    pub g: Range,
    /// The hidden state.
    pub h: Range,
    /// The gate pre-activations.
    pub gates: Range,
    /// Head layer 1 and 2 outputs.
    pub head: [Range; 2],
}

/// The activation ranges of one encoder block.
#[derive(Clone, Copy, Debug, Default)]
pub struct BlockRanges {
    /// `A_n X`.
    pub ax: Range,
    /// `relu(graph)`.
    pub s: Range,
    /// After BN1 + relu.
    pub bn1: Range,
    /// The block's output.
    pub out: Range,
}

/// The running second moment `Σ x xᵀ` of a layer's input rows (`[d, d]`,
/// row-major; only what [`Moment::see_rows`] saw).
#[derive(Clone, Debug, Default)]
pub struct Moment {
    /// The input width `d`.
    pub d: usize,
    /// `Σ x xᵀ`, `[d · d]` (empty until the first row).
    pub sum: Vec<f64>,
}

impl Moment {
    /// Adds `x xᵀ` of each of the `rows` rows of `x` (`[rows, d]`).
    pub fn see_rows(&mut self, x: &[f64], rows: usize) {
        let d = x.len() / rows.max(1);
        if d == 0 {
            return;
        }
        if self.sum.len() != d * d {
            self.d = d;
            self.sum = vec![0.0; d * d];
        }
        for xr in x.chunks_exact(d).take(rows) {
            for (i, &a) in xr.iter().enumerate() {
                if a == 0.0 {
                    continue;
                }
                let row = &mut self.sum[i * d..(i + 1) * d];
                for (s, &b) in row.iter_mut().zip(xr) {
                    *s += a * b;
                }
            }
        }
    }
}

/// The second moments of the inputs of a G-GRU's large layers: `G = A·H`
/// (the `h_*` gates), the updated `H` (`head.0`) and `head.0`'s output
/// (`head.1`).
#[derive(Clone, Debug, Default)]
pub struct GGruMoments {
    /// `A·H`.
    pub g: Moment,
    /// `H` after the update.
    pub h: Moment,
    /// `relu(head.0)`.
    pub a: Moment,
}

/// Every range calibration records.
#[derive(Clone, Debug, Default)]
pub struct Ranges {
    /// Every position (templates, inputs and rollouts).
    pub pos: Range,
    /// `z_s`.
    pub z_s: Range,
    /// MLP2's four layer outputs.
    pub mlp2: [Range; 4],
    /// G-GRU1 and G-GRU2.
    pub ggru: [GGruRanges; 2],
    /// The encoder blocks.
    pub blocks: Vec<BlockRanges>,
    /// The G-GRUs' input second moments, recorded only when present
    /// (`Some`) at the start of calibration: what the error-feedback
    /// rounding of int4 layers needs (`quant::quantize_linear_with`).
    pub moments: Option<Box<[GGruMoments; 2]>>,
}

/// The folded model in `f64`.
#[derive(Clone, Debug)]
pub struct Folded {
    /// `J`.
    pub joints: usize,
    /// `d_h`.
    pub hidden: usize,
    /// `k_t`.
    pub kernel: usize,
    /// MLP2.
    pub mlp2: [Dense; 4],
    /// G-GRU1, G-GRU2.
    pub ggru: [FGGru; 2],
    /// `A_n`.
    pub stgcn_adjacency: Vec<f64>,
    /// The blocks.
    pub blocks: Vec<FBlock>,
}

fn relu(v: &mut [f64]) {
    for x in v {
        *x = x.max(0.0);
    }
}

fn sigmoid(x: f64) -> f64 {
    1.0 / (1.0 + (-x).exp())
}

/// `A · X` for `X` `[J, d]`.
fn adj(a: &[f64], j: usize, x: &[f64], d: usize) -> Vec<f64> {
    let mut y = vec![0.0; j * d];
    for r in 0..j {
        for k in 0..j {
            let w = a[r * j + k];
            if w == 0.0 {
                continue;
            }
            for c in 0..d {
                y[r * d + c] += w * x[k * d + c];
            }
        }
    }
    y
}

impl Folded {
    /// Folds `weights`.
    pub fn new(config: &Config, weights: &Weights) -> Self {
        let l = &weights.mlp2.layers;
        Self {
            joints: config.joints,
            hidden: config.hidden,
            kernel: config.temporal_kernel,
            mlp2: [
                Dense::from_linear(&l[0]),
                Dense::from_linear(&l[1]),
                Dense::from_linear(&l[2]),
                Dense::from_linear(&l[3]),
            ],
            ggru: [FGGru::new(&weights.ggru1), FGGru::new(&weights.ggru2)],
            stgcn_adjacency: weights
                .stgcn3
                .adjacency
                .data()
                .iter()
                .map(|&v| f64::from(v))
                .collect(),
            blocks: weights
                .stgcn3
                .blocks
                .iter()
                .map(|b| FBlock::new(b, config.temporal_kernel))
                .collect(),
        }
    }

    /// MLP2 on `z_s`, recording ranges.
    pub fn mlp2(&self, z_s: &[f64], r: &mut Ranges) -> Vec<f64> {
        r.z_s.see(z_s);
        let mut x = z_s.to_vec();
        for (i, l) in self.mlp2.iter().enumerate() {
            x = l.apply(&x, 1);
            if i < 3 {
                relu(&mut x);
            }
            r.mlp2[i].see(&x);
        }
        x
    }

    /// The rollout of G-GRU `k` (0 or 1) over `template` (`[T·J·3]`),
    /// condition `cond` `[J, c]`, `H⁰ = z`; returns the motion `[T·J·3]`.
    pub fn rollout(
        &self,
        k: usize,
        cond: &[f64],
        c: usize,
        template: &[f64],
        z: &[f64],
        r: &mut Ranges,
    ) -> Vec<f64> {
        let g = &self.ggru[k];
        let (j, d) = (self.joints, self.hidden);
        let frames = template.len() / (3 * j);
        let d_in = c + 9;
        let rg = &mut r.ggru[k];
        rg.cond.see(cond);
        let mut x = vec![0.0; j * d_in];
        for jj in 0..j {
            x[jj * d_in..jj * d_in + c].copy_from_slice(&cond[jj * c..(jj + 1) * c]);
            let first = &template[jj * 3..jj * 3 + 3];
            let last = &template[((frames - 1) * j + jj) * 3..((frames - 1) * j + jj) * 3 + 3];
            x[jj * d_in + c..jj * d_in + c + 3].copy_from_slice(first);
            x[jj * d_in + c + 3..jj * d_in + c + 6].copy_from_slice(last);
        }
        let mut h = z.to_vec();
        rg.h.see(&h);
        let mut out = vec![0.0; template.len()];
        for t in 0..frames {
            let ah = adj(&g.adjacency, j, &h, d);
            rg.g.see(&ah);
            if let Some(m) = r.moments.as_deref_mut() {
                m[k].g.see_rows(&ah, j);
            }
            let xr = g.x[0].apply(&x, j);
            let xu = g.x[1].apply(&x, j);
            let xc = g.x[2].apply(&x, j);
            let hr = g.h[0].apply(&ah, j);
            let hu = g.h[1].apply(&ah, j);
            let hc = g.h[2].apply(&ah, j);
            rg.gates.see(&xr);
            rg.gates.see(&xu);
            rg.gates.see(&xc);
            rg.gates.see(&hr);
            rg.gates.see(&hu);
            rg.gates.see(&hc);
            for i in 0..j * d {
                let rr = sigmoid(xr[i] + hr[i]);
                let u = sigmoid(xu[i] + hu[i]);
                let cand = (xc[i] + rr * hc[i]).tanh();
                h[i] = u * h[i] + (1.0 - u) * cand;
            }
            rg.h.see(&h);
            let mut a = g.head[0].apply(&h, j);
            relu(&mut a);
            rg.head[0].see(&a);
            if let Some(m) = r.moments.as_deref_mut() {
                m[k].h.see_rows(&h, j);
                m[k].a.see_rows(&a, j);
            }
            let mut b = g.head[1].apply(&a, j);
            relu(&mut b);
            rg.head[1].see(&b);
            let delta = g.head[2].apply(&b, j);
            rg.delta.see(&delta);
            for jj in 0..j {
                for q in 0..3 {
                    let i = (t * j + jj) * 3 + q;
                    out[i] = template[i] + delta[jj * 3 + q];
                }
                x[jj * d_in + c + 6..jj * d_in + c + 9].copy_from_slice(&delta[jj * 3..jj * 3 + 3]);
            }
        }
        r.pos.see(&out);
        out
    }

    /// ST-GCN3 on a motion `[T·J·3]`: `c_B`, `[J, d_c]`.
    pub fn encode(&self, q: &[f64], r: &mut Ranges) -> Vec<f64> {
        let j = self.joints;
        let k = self.kernel;
        let pad = (k - 1) / 2;
        let mut frames = q.len() / (3 * j);
        let mut x = q.to_vec();
        let mut c_in = 3;
        r.pos.see(q);
        if r.blocks.len() < self.blocks.len() {
            r.blocks.resize(self.blocks.len(), BlockRanges::default());
        }
        for (bi, b) in self.blocks.iter().enumerate() {
            let rb = &mut r.blocks[bi];
            let c = b.graph.outputs;
            let mut s = vec![0.0; frames * j * c];
            for t in 0..frames {
                let xf = &x[t * j * c_in..(t + 1) * j * c_in];
                let ax = adj(&self.stgcn_adjacency, j, xf, c_in);
                rb.ax.see(&ax);
                let mut cat = vec![0.0; j * 2 * c_in];
                for jj in 0..j {
                    cat[jj * 2 * c_in..jj * 2 * c_in + c_in]
                        .copy_from_slice(&ax[jj * c_in..(jj + 1) * c_in]);
                    cat[jj * 2 * c_in + c_in..(jj + 1) * 2 * c_in]
                        .copy_from_slice(&xf[jj * c_in..(jj + 1) * c_in]);
                }
                let mut y = b.graph.apply(&cat, j);
                relu(&mut y);
                rb.s.see(&y);
                for jj in 0..j {
                    for o in 0..c {
                        let v = (b.gamma[o] * y[jj * c + o] + b.beta[o]).max(0.0);
                        y[jj * c + o] = v;
                    }
                }
                rb.bn1.see(&y);
                s[t * j * c..(t + 1) * j * c].copy_from_slice(&y);
            }
            let out_frames = frames.div_ceil(b.stride);
            let mut out = vec![0.0; out_frames * j * c];
            let mut win = vec![0.0; j * k * c];
            for to in 0..out_frames {
                win.iter_mut().for_each(|v| *v = 0.0);
                for kk in 0..k {
                    let Some(ti) = (to * b.stride + kk).checked_sub(pad) else {
                        continue;
                    };
                    if ti >= frames {
                        continue;
                    }
                    for jj in 0..j {
                        win[jj * k * c + kk * c..jj * k * c + (kk + 1) * c]
                            .copy_from_slice(&s[(ti * j + jj) * c..(ti * j + jj + 1) * c]);
                    }
                }
                let y = b.tconv.apply(&win, j);
                rb.out.see(&y);
                out[to * j * c..(to + 1) * j * c].copy_from_slice(&y);
            }
            x = out;
            frames = out_frames;
            c_in = c;
        }
        let mut mean = vec![0.0; j * c_in];
        for t in 0..frames {
            for i in 0..j * c_in {
                mean[i] += x[t * j * c_in + i];
            }
        }
        for v in &mut mean {
            *v /= frames as f64;
        }
        mean
    }
}
