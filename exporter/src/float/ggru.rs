//! The G-GRU cell with its output head (MODEL.md §2) and the rollout that
//! emits one frame per step (MODEL.md §3).

use crate::files::weights::GGru;
use crate::float::kernels::{matmul, relu, sigmoid, tanh, Dense};
use crate::tensor::{Clip, Matrix};

/// The intermediates of the first `S` steps of one rollout, stacked over
/// steps, row-major: exactly the layout of the traces' `ggru{k}.*` tensors.
#[derive(Clone, Debug, PartialEq)]
pub struct RolloutTrace {
    /// `S`, the steps recorded.
    pub steps: usize,
    /// `J`.
    pub joints: usize,
    /// `d_h`.
    pub hidden: usize,
    /// `H^{t+1}`, `[S, J, d_h]`.
    pub h: Vec<f32>,
    /// The reset gate `r` of step `t`, `[S, J, d_h]`.
    pub r: Vec<f32>,
    /// The update gate `u`, `[S, J, d_h]`.
    pub u: Vec<f32>,
    /// The candidate `c`, `[S, J, d_h]`.
    pub c: Vec<f32>,
    /// `Δ^{t+1}`, `[S, J, 3]`.
    pub delta: Vec<f32>,
}

impl RolloutTrace {
    fn new(joints: usize, hidden: usize) -> Self {
        Self {
            steps: 0,
            joints,
            hidden,
            h: Vec::new(),
            r: Vec::new(),
            u: Vec::new(),
            c: Vec::new(),
            delta: Vec::new(),
        }
    }

    fn push(&mut self, step: &Step) {
        self.steps += 1;
        self.h.extend_from_slice(step.h.data());
        self.r.extend_from_slice(step.r.data());
        self.u.extend_from_slice(step.u.data());
        self.c.extend_from_slice(step.c.data());
        self.delta.extend_from_slice(step.delta.data());
    }
}

/// What one step of the cell computes, all `[J, ·]`.
#[derive(Clone, Debug)]
pub(crate) struct Step {
    /// `H'`, `[J, d_h]`.
    pub(crate) h: Matrix,
    /// `r`, `[J, d_h]`.
    pub(crate) r: Matrix,
    /// `u`, `[J, d_h]`.
    pub(crate) u: Matrix,
    /// `c`, `[J, d_h]`.
    pub(crate) c: Matrix,
    /// `Δ = head(H')`, `[J, 3]`.
    pub(crate) delta: Matrix,
}

/// A G-GRU with its weights prepared for the kernels.
#[derive(Clone, Debug)]
pub(crate) struct Cell {
    /// `A`, `[J, J]`.
    adjacency: Matrix,
    /// `H ↦ H · W_gᵀ`.
    w_g: Dense,
    /// `x_r | x_u | x_c`, `d_in → 3·d_h`.
    x_gates: Dense,
    /// `h_r | h_u | h_c`, `d_h → 3·d_h`.
    h_gates: Dense,
    /// `head.0`, `head.1`, `head.2`.
    head: [Dense; 3],
    hidden: usize,
}

impl Cell {
    /// Prepares a G-GRU's weights (already checked against the config).
    pub(crate) fn new(w: &GGru) -> Self {
        Self {
            adjacency: w.adjacency.clone(),
            w_g: Dense::without_bias(&w.w_g),
            x_gates: Dense::packed(&[&w.x_r, &w.x_u, &w.x_c]),
            h_gates: Dense::packed(&[&w.h_r, &w.h_u, &w.h_c]),
            head: [
                Dense::new(&w.head[0]),
                Dense::new(&w.head[1]),
                Dense::new(&w.head[2]),
            ],
            hidden: w.w_g.rows(),
        }
    }

    /// `d_in`, the width of the input `X`.
    pub(crate) fn inputs(&self) -> usize {
        self.x_gates.inputs()
    }

    /// One step: `H' = cell(X, H)` and `Δ = head(H')`.
    pub(crate) fn step(&self, x: &Matrix, h: &Matrix) -> Step {
        let d = self.hidden;
        let joints = h.rows();
        // G = A · (H · W_gᵀ)
        let g = matmul(&self.adjacency, &self.w_g.apply(h), None);
        let xg = self.x_gates.apply(x);
        let hg = self.h_gates.apply(&g);
        let mut r = Matrix::zeros(joints, d);
        let mut u = Matrix::zeros(joints, d);
        let mut c = Matrix::zeros(joints, d);
        let mut h_next = Matrix::zeros(joints, d);
        for j in 0..joints {
            let (xg, hg) = (xg.row(j), hg.row(j));
            let (xr, xu, xc) = (&xg[..d], &xg[d..2 * d], &xg[2 * d..]);
            let (hr, hu, hc) = (&hg[..d], &hg[d..2 * d], &hg[2 * d..]);
            let h_j = h.row(j);
            for i in 0..d {
                let r_ji = sigmoid(xr[i] + hr[i]);
                let u_ji = sigmoid(xu[i] + hu[i]);
                let c_ji = tanh(xc[i] + r_ji * hc[i]);
                r.row_mut(j)[i] = r_ji;
                u.row_mut(j)[i] = u_ji;
                c.row_mut(j)[i] = c_ji;
                h_next.row_mut(j)[i] = u_ji * h_j[i] + (1.0 - u_ji) * c_ji;
            }
        }
        let delta = self.head(&h_next);
        Step {
            h: h_next,
            r,
            u,
            c,
            delta,
        }
    }

    /// `Δ = L_o(relu(L_2(relu(L_1(H')))))`.
    fn head(&self, h: &Matrix) -> Matrix {
        let mut y = self.head[0].apply(h);
        relu(&mut y);
        let mut y = self.head[1].apply(&y);
        relu(&mut y);
        self.head[2].apply(&y)
    }

    /// The rollout of MODEL.md §3 over all `T` frames of `template`.
    ///
    /// `cond` is `[J, c]` (the scales `s` for G-GRU1, `c_B` for G-GRU2) and
    /// `c + 9` must equal [`Cell::inputs`]; `z` is `H⁰`, `[J, d_h]`. Returns
    /// the emitted motion `q'ᵗ = q̂ᵗ + Δᵗ⁺¹` and the intermediates of the
    /// first `trace_steps` steps.
    pub(crate) fn rollout(
        &self,
        cond: &Matrix,
        template: &Clip,
        z: &Matrix,
        trace_steps: usize,
    ) -> (Clip, RolloutTrace) {
        let joints = template.joints();
        let frames = template.frames();
        let c = cond.cols();
        debug_assert_eq!(c + 9, self.inputs());
        // X = [cond | q̂⁰ | q̂^{T−1} | Δ]; only the Δ columns change per step.
        let mut x = Matrix::zeros(joints, c + 9);
        for j in 0..joints {
            let row = x.row_mut(j);
            row[..c].copy_from_slice(cond.row(j));
            row[c..c + 3].copy_from_slice(&template.position(0, j));
            row[c + 3..c + 6].copy_from_slice(&template.position(frames - 1, j));
        }
        let mut h = z.clone();
        let mut out = Clip::zeros(frames, joints);
        let mut trace = RolloutTrace::new(joints, self.hidden);
        for t in 0..frames {
            let step = self.step(&x, &h);
            let frame = out.frame_mut(t);
            for (q, (&q_hat, &d)) in frame
                .iter_mut()
                .zip(template.frame(t).iter().zip(step.delta.data()))
            {
                *q = q_hat + d;
            }
            for j in 0..joints {
                x.row_mut(j)[c + 6..].copy_from_slice(step.delta.row(j));
            }
            if t < trace_steps {
                trace.push(&step);
            }
            h = step.h;
        }
        (out, trace)
    }
}
