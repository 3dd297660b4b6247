"""The interaug network in PyTorch (../shared/MODEL.md; paper §3, Tables 17–22).

Inference side (the keys of MODEL.md §6): `mlp2`, `ggru1`, `ggru2`, `stgcn3`.
Training side only: `mlp1` (B_s encoder), `stgcn1` + `fc1` (encoder of Δq_B with B_s),
`stgcn2` + `fc2` (encoder of Δq_A, joined with ST-GCN3's condition, Table 21).
"""
from __future__ import annotations

import math

import numpy as np
import torch
from torch import nn
import torch.nn.functional as F


def skeleton_adjacency(parents):
    """Symmetrically normalised adjacency with self loops, D^-1/2 (A + I) D^-1/2."""
    J = len(parents)
    a = np.eye(J)
    for j, p in enumerate(parents):
        if p >= 0:
            a[j, p] = a[p, j] = 1.0
    d = 1.0 / np.sqrt(a.sum(1))
    return torch.tensor(a * d[:, None] * d[None, :], dtype=torch.float32)


class MLP1(nn.Module):
    """B_s encoder (training only): J-1 → 16 → 32 → 64 → 128 → (μ, log σ²) of z_s."""

    def __init__(self, J, d_z):
        super().__init__()
        self.net = nn.Sequential(nn.Linear(J - 1, 16), nn.ReLU(), nn.Linear(16, 32), nn.ReLU(),
                                 nn.Linear(32, 64), nn.ReLU(), nn.Linear(64, 128), nn.ReLU(),
                                 nn.Linear(128, 2 * d_z))

    def forward(self, b):
        return self.net(b).chunk(2, dim=-1)


class GGRU(nn.Module):
    """G-GRU cell + output head (MODEL.md §2).

    Training-side input normalisation: the cell sees `X · in_scale + in_shift` per input
    channel. Both are fixed buffers (not learned) and fold exactly into `x_{r,u,c}` when
    the inference weights are saved (`folded_x`), so the saved weights follow MODEL.md and
    take the raw inputs. G-GRU1 uses it to feed 10·(s − 1) instead of s ≈ 1 ± 0.25 (a raw
    s is almost a constant, and B was slow to follow it) and both decoders feed 10·Δ (Δ is
    centimetres in metres' units).
    """

    def __init__(self, J, d_in, d_h, adjacency):
        super().__init__()
        self.adjacency = nn.Parameter(adjacency.clone())
        self.w_g = nn.Parameter(torch.empty(d_h, d_h))
        nn.init.kaiming_uniform_(self.w_g, a=math.sqrt(5))
        self.x_r, self.x_u, self.x_c = (nn.Linear(d_in, d_h) for _ in range(3))
        self.h_r, self.h_u, self.h_c = (nn.Linear(d_h, d_h) for _ in range(3))
        self.head = nn.ModuleList([nn.Linear(d_h, d_h), nn.Linear(d_h, d_h), nn.Linear(d_h, 3)])
        self.register_buffer("in_scale", torch.ones(d_in), persistent=False)
        self.register_buffer("in_shift", torch.zeros(d_in), persistent=False)
        with torch.no_grad():
            self.head[2].weight.mul_(0.1)
            self.head[2].bias.zero_()

    def set_input_norm(self, scale, shift):
        self.in_scale.copy_(torch.as_tensor(scale, dtype=torch.float32))
        self.in_shift.copy_(torch.as_tensor(shift, dtype=torch.float32))

    def folded_x(self):
        """(weight, bias) of x_r, x_u, x_c with the input normalisation folded in:
        W·(x·a + b) + c = (W·diag(a))·x + (W·b + c)."""
        out = []
        for lin in (self.x_r, self.x_u, self.x_c):
            w = lin.weight * self.in_scale[None, :]
            b = lin.bias + lin.weight @ self.in_shift
            out.append((w, b))
        return out

    def cell(self, X, H):
        """X [B, J, d_in], H [B, J, d_h] → (H', r, u, c). The reference form (traces)."""
        X = X * self.in_scale + self.in_shift
        G = torch.matmul(self.adjacency, torch.matmul(H, self.w_g.t()))
        r = torch.sigmoid(self.x_r(X) + self.h_r(G))
        u = torch.sigmoid(self.x_u(X) + self.h_u(G))
        c = torch.tanh(self.x_c(X) + r * self.h_c(G))
        return u * H + (1 - u) * c, r, u, c

    def out(self, H):
        return self.head[2](F.relu(self.head[1](F.relu(self.head[0](H)))))

    def rollout(self, z, cond, q_hat, trace_steps=0):
        """MODEL.md §3. z [B,J,d_h], cond [B,J,c], q_hat [B,T,J,3] → q' [B,T,J,3] (+ trace)."""
        if trace_steps == 0:
            return self.rollout_fast(z, cond, q_hat), {}
        B, T, J, _ = q_hat.shape
        H = z
        delta = torch.zeros(B, J, 3, dtype=q_hat.dtype, device=q_hat.device)
        first, last = q_hat[:, 0], q_hat[:, T - 1]
        frames = []
        trace = {"h": [], "r": [], "u": [], "c": [], "delta": []}
        for t in range(T):
            X = torch.cat([cond, first, last, delta], dim=-1)
            H, r, u, c = self.cell(X, H)
            delta = self.out(H)
            frames.append(q_hat[:, t] + delta)
            if t < trace_steps:
                for k, v in (("h", H), ("r", r), ("u", u), ("c", c), ("delta", delta)):
                    trace[k].append(v)
        return torch.stack(frames, dim=1), trace

    def rollout_fast(self, z, cond, q_hat):
        """The same rollout with fewer operations per step (training and evaluation): the
        three input and three hidden linears each run as one matrix product, and the input
        term of the constant channels (cond, q̂⁰, q̂^{T−1}) is computed once per clip.
        Equal to `rollout` up to float rounding (checked by `check_fast_rollout`)."""
        B, T, J, _ = q_hat.shape
        d_h = self.w_g.shape[0]
        (wr, br), (wu, bu), (wc, bc) = self.folded_x()
        w_x = torch.cat([wr, wu, wc], 0)                       # [3 d_h, d_in]
        b_x = torch.cat([br, bu, bc], 0)
        w_h = torch.cat([self.h_r.weight, self.h_u.weight, self.h_c.weight], 0)
        b_h = torch.cat([self.h_r.bias, self.h_u.bias, self.h_c.bias], 0)
        n_const = w_x.shape[1] - 3
        const = torch.cat([cond, q_hat[:, 0], q_hat[:, T - 1]], dim=-1)
        x_const = torch.addmm(b_x, const.reshape(-1, n_const), w_x[:, :n_const].t()).reshape(B, J, -1)
        w_d = w_x[:, n_const:].t()                             # [3, 3 d_h]
        # (A·(H W_gᵀ)) W_hᵀ = A·(H (W_h W_g)ᵀ): one product per step instead of two
        w_hg = (w_h @ self.w_g).t()                           # [d_h, 3 d_h]
        H = z
        delta = torch.zeros(B, J, 3, dtype=q_hat.dtype, device=q_hat.device)
        frames = []
        for t in range(T):
            gx = x_const + delta @ w_d
            gh = torch.matmul(self.adjacency, H @ w_hg) + b_h
            ru = torch.sigmoid(gx[..., :2 * d_h] + gh[..., :2 * d_h])
            r, u = ru[..., :d_h], ru[..., d_h:]
            c = torch.tanh(gx[..., 2 * d_h:] + r * gh[..., 2 * d_h:])
            H = c + u * (H - c)
            delta = self.out(H)
            frames.append(delta)
        return q_hat + torch.stack(frames, dim=1)

class STGCNBlock(nn.Module):
    """One ST-GCN block (MODEL.md §4), tensors [B, T, J, C]."""

    def __init__(self, c_in, c_out, stride, k_t, dropout=0.0):
        super().__init__()
        self.w = nn.Parameter(torch.empty(c_in, c_out))
        self.u = nn.Parameter(torch.empty(c_in, c_out))
        nn.init.xavier_uniform_(self.w)
        nn.init.xavier_uniform_(self.u)
        self.b = nn.Parameter(torch.zeros(c_out))
        self.bn1 = nn.BatchNorm1d(c_out)
        self.tconv = nn.Conv2d(c_out, c_out, kernel_size=(k_t, 1), stride=(stride, 1),
                               padding=((k_t - 1) // 2, 0))
        self.bn2 = nn.BatchNorm1d(c_out)
        self.drop = nn.Dropout(dropout)

    @staticmethod
    def _bn_groups(bn, xs):
        """BatchNorm per channel over several groups of clips at once (each [B_k, T_k, J, C],
        T_k differing). In training the batch statistics are those of all groups together;
        in eval mode the running statistics (as the module itself would)."""
        C = xs[0].shape[-1]
        flat = torch.cat([x.reshape(-1, C) for x in xs], 0) if len(xs) > 1 else xs[0].reshape(-1, C)
        out = F.batch_norm(flat, bn.running_mean, bn.running_var, bn.weight, bn.bias,
                           training=bn.training, momentum=bn.momentum, eps=bn.eps)
        sizes = [x.numel() // C for x in xs]
        return [o.reshape(x.shape) for o, x in zip(out.split(sizes, 0), xs)]

    def forward_groups(self, xs, A_n):
        ss = [F.relu(torch.einsum("ij,btjc->btic", A_n, x @ self.w) + x @ self.u + self.b) for x in xs]
        ss = [F.relu(s) for s in self._bn_groups(self.bn1, ss)]
        ys = [self.tconv(s.permute(0, 3, 1, 2)).permute(0, 2, 3, 1) for s in ss]   # [B, T', J, C]
        return [self.drop(y) for y in self._bn_groups(self.bn2, ys)]

    def forward(self, x, A_n):
        return self.forward_groups([x], A_n)[0]


class STGCN(nn.Module):
    """Five blocks, strides 1,2,2,2,1, then the mean over time → [B, J, C_last]."""

    def __init__(self, c_in, channels, strides, k_t, adjacency, dropout=0.0):
        super().__init__()
        self.adjacency = nn.Parameter(adjacency.clone())
        cs = [c_in] + list(channels)
        self.blocks = nn.ModuleList([STGCNBlock(cs[i], cs[i + 1], strides[i], k_t, dropout)
                                     for i in range(len(strides))])

    def forward(self, x):
        return self.forward_groups([x])[0]

    def forward_groups(self, xs):
        """Training forward over groups of clips of different lengths whose BatchNorm batch
        statistics are taken over all groups together; [mean over time] per group."""
        for blk in self.blocks:
            xs = blk.forward_groups(xs, self.adjacency)
        return [x.mean(dim=1) for x in xs]


COND_GAIN = 10.0
DELTA_GAIN = 10.0


class InterAug(nn.Module):
    def __init__(self, cfg):
        super().__init__()
        J, d_h, d_z, d_c = cfg["joints"], cfg["hidden"], cfg["skeleton_latent"], cfg["condition"]
        k_t, strides = cfg["temporal_kernel"], cfg["strides"]
        adj = skeleton_adjacency(cfg["parents"])
        self.cfg = cfg
        # inference side
        self.mlp2 = nn.ModuleList([nn.Linear(d_z, 128), nn.Linear(128, 64),
                                   nn.Linear(64, 32), nn.Linear(32, J - 1)])
        self.ggru1 = GGRU(J, 10, d_h, adj)
        self.ggru2 = GGRU(J, d_c + 9, d_h, adj)
        self.stgcn3 = STGCN(3, [d_c] * 5, strides, k_t, adj, dropout=0.1)
        # training side
        # the posterior encoders are training-only and only shape the latents' spread: narrow
        # channels (their temporal convolutions at 128–256 channels were most of a step)
        enc = [16, 32, 32, 64, 64]
        self.mlp1 = MLP1(J, d_z)
        self.stgcn1 = STGCN(4, enc, strides, k_t, adj, dropout=0.1)
        self.fc1 = nn.Linear(enc[-1] + 6, 2 * d_h)
        self.stgcn2 = STGCN(3, enc, strides, k_t, adj, dropout=0.1)
        # training only: B_s read back from c_B. Without it c_B carried too little of B's
        # skeleton (its only signal was G-GRU2's loss, through a decoder that first learns to
        # output nothing) and A never adapted: with this head, or with an oracle condition,
        # G-GRU2 learns; with c_B alone A's error stayed at the template's.
        self.cond_head = nn.Linear(J * d_c, J - 1)
        self.fc2 = nn.Sequential(nn.Linear(enc[-1] + d_c + 6, d_h), nn.ReLU(), nn.Linear(d_h, 2 * d_h))
        with torch.no_grad():  # the prior decoder starts at the template skeleton
            self.mlp2[3].bias.fill_(1.0)
        # training-side input normalisation of the decoders (folded into x_* when saved):
        # G-GRU1's channel 0 is s → 10·(s − 1); both decoders' Δ channels (the last three) × 10
        sc1, sh1 = torch.ones(10), torch.zeros(10)
        sc1[0], sh1[0] = COND_GAIN, -COND_GAIN
        sc1[-3:] = DELTA_GAIN
        self.ggru1.set_input_norm(sc1, sh1)
        sc2 = torch.ones(d_c + 9)
        sc2[-3:] = DELTA_GAIN
        self.ggru2.set_input_norm(sc2, torch.zeros(d_c + 9))

    def identity_input_norm(self):
        """For weights loaded from a saved file: those already take the raw inputs."""
        for g in (self.ggru1, self.ggru2):
            g.set_input_norm(torch.ones_like(g.in_scale), torch.zeros_like(g.in_shift))

    # ---- inference side (MODEL.md §1–§5) ----
    def decode_bs(self, z_s):
        x = z_s
        for i, lin in enumerate(self.mlp2):
            x = lin(x)
            if i < 3:
                x = F.relu(x)
        return x

    @staticmethod
    def per_joint_scale(b_s):
        one = torch.ones(*b_s.shape[:-1], 1, dtype=b_s.dtype, device=b_s.device)
        return torch.cat([one, b_s], dim=-1).unsqueeze(-1)   # [B, J, 1]

    def retarget_b(self, z_b, b_s, qb_hat, trace_steps=0):
        return self.ggru1.rollout(z_b, self.per_joint_scale(b_s), qb_hat, trace_steps)

    def condition(self, q_b):
        return self.stgcn3(q_b)

    def adapt_a(self, z_a, c_b, qa_hat, trace_steps=0):
        return self.ggru2.rollout(z_a, c_b, qa_hat, trace_steps)

    def inference_state_dict(self):
        keep = ("mlp2.", "ggru1.", "ggru2.", "stgcn3.")
        out = {}
        sd = dict(self.state_dict())
        for name in ("ggru1", "ggru2"):   # the input normalisation folds into x_* (MODEL.md keys)
            for lin, (w, b) in zip(("x_r", "x_u", "x_c"), getattr(self, name).folded_x()):
                sd[f"{name}.{lin}.weight"], sd[f"{name}.{lin}.bias"] = w, b
        for k, v in sd.items():
            if not k.startswith(keep) or k.endswith("num_batches_tracked"):
                continue
            if k.endswith("tconv.weight"):
                v = v.squeeze(-1)   # Conv2d [c_out, c_in, k_t, 1] → MODEL.md's [c_out, c_in, k_t]
            out[k] = v.detach().clone().contiguous()
        return out

    # ---- training ----
    #: Probability that a training batch decodes from z = 0 (the prior mean) instead of a
    #: posterior sample. Zero latents are the default at inference (MODEL.md §5); training on
    #: them directly makes the decoders carry B_s (and c_B) rather than the posterior latent.
    ZERO_LATENT_P = 0.7

    def _sample(self, mu, logvar, zero_p=None):
        p = self.ZERO_LATENT_P if zero_p is None else zero_p
        if self.training and torch.rand(()) < p:
            return torch.zeros_like(mu)
        return mu + torch.randn_like(mu) * torch.exp(0.5 * logvar)

    @staticmethod
    def kl(mu, logvar):
        """KL(q(z|x) ‖ N(0, I)) summed over all latent elements of a sample, mean over the batch.

        The sum (the standard VAE form) matters: with a per-element mean the KL term is so
        weak that the decoders read the motion from the posterior latent and ignore B_s,
        and then the zero latent reproduces the template whatever the scale.
        """
        kl = 0.5 * (mu.pow(2) + logvar.exp() - 1.0 - logvar)
        return kl.reshape(kl.shape[0], -1).sum(-1).mean()

    def forward_train(self, b_s, qa_hat, qb_hat, qa, qb, qb_others=()):
        """Training forward. `qb_others`: B motions of clips of the other templates (one
        tensor [n, T_k, J, 3] per template), which ST-GCN3's BatchNorm takes into its batch
        statistics (see `STGCN.forward_groups`). A batch holds one template (its clips share
        T); with that template's statistics alone, training normalised c_B differently from
        inference (running statistics over all templates) and G-GRU2 saw a condition at
        inference that it never saw in training.

        A batch decodes from zero latents with probability ZERO_LATENT_P, drawn per batch
        and per character; such a batch skips that character's posterior encoder (and its
        KL), which is most of a step's arithmetic."""
        B, T, J, _ = qa.shape
        mu_s, lv_s = self.mlp1(b_s)
        # MLP2 always decodes a posterior sample: generation samples z_s ~ N(0, I), so the
        # prior must cover the training skeletons rather than collapse onto their mean
        b_rec = self.decode_bs(self._sample(mu_s, lv_s, zero_p=0.0))
        d_h = self.cfg["hidden"]
        zero = torch.zeros((), dtype=qa.dtype)
        if self.training and torch.rand(()) < self.ZERO_LATENT_P:
            z_b, kl_b = torch.zeros(B, J, d_h), zero
        else:
            s = self.per_joint_scale(b_s)                                # [B,J,1]
            x1 = torch.cat([qb - qb_hat, s.unsqueeze(1).expand(B, T, J, 1)], dim=-1)
            e1 = torch.cat([self.stgcn1(x1), qb_hat[:, 0], qb_hat[:, -1]], dim=-1)
            mu_b, lv_b = self.fc1(e1).chunk(2, dim=-1)
            z_b, kl_b = self._sample(mu_b, lv_b, zero_p=0.0), self.kl(mu_b, lv_b)
        qb_pred, _ = self.retarget_b(z_b, b_s, qb_hat)
        c_b = self.stgcn3.forward_groups([qb] + list(qb_others))[0]
        if self.training and torch.rand(()) < self.ZERO_LATENT_P:
            z_a, kl_a = torch.zeros(B, J, d_h), zero
        else:
            e2 = torch.cat([self.stgcn2(qa - qa_hat), c_b, qa_hat[:, 0], qa_hat[:, -1]], dim=-1)
            mu_a, lv_a = self.fc2(e2).chunk(2, dim=-1)
            z_a, kl_a = self._sample(mu_a, lv_a, zero_p=0.0), self.kl(mu_a, lv_a)
        qa_pred, _ = self.adapt_a(z_a, c_b, qa_hat)
        return {"b_rec": b_rec, "mu_s": mu_s, "lv_s": lv_s, "qb": qb_pred, "kl_b": kl_b,
                "qa": qa_pred, "kl_a": kl_a, "b_from_c": self.cond_head(c_b.reshape(B, -1)) + 1.0}


#: Loss weights: Eq. 6/8's position (w1), velocity (w2), bone length (w3) and KL (w4), and
#: the start-up (w_start) and acceleration (w_acc) terms of `motion_loss`. These are the
#: defaults; a training run may override any of them (`train.train`'s `recipe`, recorded in
#: its checkpoint and in REPORT.md).
LOSS_WEIGHTS = {"w1": 0.75, "w2": 0.1, "w3": 0.5, "w4": 0.1, "w_start": 0.5, "w_acc": 0.5,
                "w_bone_max": 0.0, "bone_margin": 0.004}
#: `w_bone_max` (0: off) weighs a term on the worst bone of every frame (ours): with
#: o = max(|length error| − bone_margin, 0) per bone and frame (metres), the mean over frames
#: of the largest o of the frame, plus 0.01 · mean (o / bone_margin)². The mean bone-length
#: term leaves single bones of single frames 35–55 mm off their length while the mean error
#: is 2–4 mm; this one only sees errors past the margin, and the largest of each frame most.
#: The position and bone-length terms are L1 below a knee and quadratic above it
#: (|e| + e² / (2·knee), metres). With a plain L1 the many clips where A barely moves (one
#: bone of B changed a little) pulled G-GRU2's output to zero for every clip, uniform
#: scalings included (A stayed put where the targets move it ~3–6 cm), and B's legs kept
#: their template length; the quadratic part makes the large errors count.
POS_KNEE, BONE_KNEE = 0.02, 0.01
#: MLP2's reconstruction is a Gaussian likelihood with this per-bone standard deviation
#: (so the KL is weighed against it, as in a VAE); with the plain mean squared error the
#: posterior collapsed and every seed decoded to B_s ≈ 1 ± 0.001.
BS_SIGMA = 0.02
#: weight and scale of the auxiliary B_s-from-c_B term (training only, `cond_head`)
W_COND, COND_SIGMA = 0.05, 0.05


def bone_len(q, parents):
    p = torch.as_tensor(parents[1:])
    return torch.linalg.norm(q[..., 1:, :] - q[..., p, :] + 1e-12, dim=-1)


def _l1_knee(e, knee):
    return (e.abs() + e.pow(2) / (2 * knee)).mean()


#: Start-up terms (ours, not the paper's). Frame 0 is emitted after one cell step from
#: H⁰ = z (zero at inference), where the graph term A·H·W_g is 0 and each joint sees only its
#: own inputs; with every frame weighted 1/T the first frames were the worst of a clip (a leg
#: 74 mm off its asked length at frame 0, ~15 mm later) and their jump into frame 2 was most of
#: the excess joint acceleration (103 mm/frame² at frame 0 against the template's 6.6, the
#: median equal to the template's). w_start weighs the position and bone terms of the first
#: START_FRAMES frames once more as a whole; w_acc is an L1 acceleration term over all frames.
START_FRAMES = 3


def _accel(q):
    return q[:, 2:] - 2 * q[:, 1:-1] + q[:, :-2]


def motion_loss(pred, target, kl, parents, w=LOSS_WEIGHTS):
    """Eq. 6/8: ω1·pos + ω2·L1(vel) + ω3·bone length + ω4·KL (means over elements and
    frames; pos and bone length as `_l1_knee`), plus the start-up and acceleration terms
    above, weighted by `w` (LOSS_WEIGHTS' keys). The bone terms cover the zero-length bones
    too (target 0)."""
    e_bl = bone_len(pred, parents) - bone_len(target, parents)
    l_pos = _l1_knee(pred - target, POS_KNEE)
    l_vel = ((pred[:, 1:] - pred[:, :-1]) - (target[:, 1:] - target[:, :-1])).abs().mean()
    l_acc = (_accel(pred) - _accel(target)).abs().mean()
    l_bl = _l1_knee(e_bl, BONE_KNEE)
    k = START_FRAMES
    l_start = w["w1"] * _l1_knee(pred[:, :k] - target[:, :k], POS_KNEE) + w["w3"] * _l1_knee(e_bl[:, :k], BONE_KNEE)
    out = (w["w1"] * l_pos + w["w2"] * l_vel + w["w3"] * l_bl + w["w4"] * kl + w["w_start"] * l_start
           + w["w_acc"] * l_acc)
    if w.get("w_bone_max", 0.0) > 0:
        m = w["bone_margin"]
        o = torch.relu(e_bl.abs() - m)
        out = out + w["w_bone_max"] * (o.amax(-1).mean() + 0.01 * (o / m).pow(2).mean())
    return out


def loss(out, b_s, qa, qb, parents, w=LOSS_WEIGHTS):
    rec = (out["b_rec"] - b_s).pow(2).sum(-1).mean() / (2 * BS_SIGMA ** 2)
    l_bs = rec + InterAug.kl(out["mu_s"], out["lv_s"])
    l_bm = motion_loss(out["qb"], qb, out["kl_b"], parents, w)
    l_am = motion_loss(out["qa"], qa, out["kl_a"], parents, w)
    l_cb = W_COND * (out["b_from_c"] - b_s).pow(2).mean() / (2 * COND_SIGMA ** 2)
    # l_bs only reaches MLP1/MLP2, whose gradients are clipped apart; its scale (a VAE's
    # negative log-likelihood in nats) does not weigh against the motion terms
    return l_bs * 1e-3 + l_bm + l_am + l_cb, {"bs": l_bs.item(), "bm": l_bm.item(), "am": l_am.item(),
                                               "cb": l_cb.item()}
