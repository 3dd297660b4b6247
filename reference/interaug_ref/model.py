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
    """G-GRU cell + output head (MODEL.md §2)."""

    def __init__(self, J, d_in, d_h, adjacency):
        super().__init__()
        self.adjacency = nn.Parameter(adjacency.clone())
        self.w_g = nn.Parameter(torch.empty(d_h, d_h))
        nn.init.kaiming_uniform_(self.w_g, a=math.sqrt(5))
        self.x_r, self.x_u, self.x_c = (nn.Linear(d_in, d_h) for _ in range(3))
        self.h_r, self.h_u, self.h_c = (nn.Linear(d_h, d_h) for _ in range(3))
        self.head = nn.ModuleList([nn.Linear(d_h, d_h), nn.Linear(d_h, d_h), nn.Linear(d_h, 3)])
        with torch.no_grad():
            self.head[2].weight.mul_(0.1)
            self.head[2].bias.zero_()

    def cell(self, X, H):
        """X [B, J, d_in], H [B, J, d_h] → (H', r, u, c)."""
        G = torch.matmul(self.adjacency, torch.matmul(H, self.w_g.t()))
        r = torch.sigmoid(self.x_r(X) + self.h_r(G))
        u = torch.sigmoid(self.x_u(X) + self.h_u(G))
        c = torch.tanh(self.x_c(X) + r * self.h_c(G))
        return u * H + (1 - u) * c, r, u, c

    def out(self, H):
        return self.head[2](F.relu(self.head[1](F.relu(self.head[0](H)))))

    def rollout(self, z, cond, q_hat, trace_steps=0):
        """MODEL.md §3. z [B,J,d_h], cond [B,J,c], q_hat [B,T,J,3] → q' [B,T,J,3] (+ trace)."""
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
    def _bn(bn, x):
        # per channel over [B, T, J, C]
        B, T, J, C = x.shape
        return bn(x.reshape(-1, C)).reshape(B, T, J, C)

    def forward(self, x, A_n):
        s = F.relu(torch.einsum("ij,btjc->btic", A_n, x @ self.w) + x @ self.u + self.b)
        s = F.relu(self._bn(self.bn1, s))
        y = self.tconv(s.permute(0, 3, 1, 2)).permute(0, 2, 3, 1)   # [B, T', J, C]
        return self.drop(self._bn(self.bn2, y))


class STGCN(nn.Module):
    """Five blocks, strides 1,2,2,2,1, then the mean over time → [B, J, C_last]."""

    def __init__(self, c_in, channels, strides, k_t, adjacency, dropout=0.0):
        super().__init__()
        self.adjacency = nn.Parameter(adjacency.clone())
        cs = [c_in] + list(channels)
        self.blocks = nn.ModuleList([STGCNBlock(cs[i], cs[i + 1], strides[i], k_t, dropout)
                                     for i in range(len(strides))])

    def forward(self, x):
        for blk in self.blocks:
            x = blk(x, self.adjacency)
        return x.mean(dim=1)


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
        enc = [32, 64, 128, d_h, d_h]
        self.mlp1 = MLP1(J, d_z)
        self.stgcn1 = STGCN(4, enc, strides, k_t, adj, dropout=0.1)
        self.fc1 = nn.Linear(d_h + 6, 2 * d_h)
        self.stgcn2 = STGCN(3, enc, strides, k_t, adj, dropout=0.1)
        self.fc2 = nn.Sequential(nn.Linear(d_h + d_c + 6, d_h), nn.ReLU(), nn.Linear(d_h, 2 * d_h))
        with torch.no_grad():  # the prior decoder starts at the template skeleton
            self.mlp2[3].bias.fill_(1.0)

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
        for k, v in self.state_dict().items():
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
    ZERO_LATENT_P = 0.5

    def _sample(self, mu, logvar):
        if self.training and torch.rand(()) < self.ZERO_LATENT_P:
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

    def forward_train(self, b_s, qa_hat, qb_hat, qa, qb):
        B, T, J, _ = qa.shape
        mu_s, lv_s = self.mlp1(b_s)
        b_rec = self.decode_bs(self._sample(mu_s, lv_s))
        s = self.per_joint_scale(b_s)                                # [B,J,1]
        x1 = torch.cat([qb - qb_hat, s.unsqueeze(1).expand(B, T, J, 1)], dim=-1)
        e1 = torch.cat([self.stgcn1(x1), qb_hat[:, 0], qb_hat[:, -1]], dim=-1)
        mu_b, lv_b = self.fc1(e1).chunk(2, dim=-1)
        qb_pred, _ = self.retarget_b(self._sample(mu_b, lv_b), b_s, qb_hat)
        c_b = self.condition(qb)
        e2 = torch.cat([self.stgcn2(qa - qa_hat), c_b, qa_hat[:, 0], qa_hat[:, -1]], dim=-1)
        mu_a, lv_a = self.fc2(e2).chunk(2, dim=-1)
        qa_pred, _ = self.adapt_a(self._sample(mu_a, lv_a), c_b, qa_hat)
        return {"b_rec": b_rec, "kl_s": self.kl(mu_s, lv_s), "qb": qb_pred, "kl_b": self.kl(mu_b, lv_b),
                "qa": qa_pred, "kl_a": self.kl(mu_a, lv_a)}


W1, W2, W3 = 0.75, 0.1, 0.05
W4 = 1.0 - W1 - W2 - W3


def bone_len(q, parents):
    p = torch.as_tensor(parents[1:])
    return torch.linalg.norm(q[..., 1:, :] - q[..., p, :], dim=-1)


def motion_loss(pred, target, kl, parents):
    """Eq. 6/8: ω1·L1(pos) + ω2·L1(vel) + ω3·BL + ω4·KL (means over elements and frames)."""
    l_pos = (pred - target).abs().mean()
    l_vel = ((pred[:, 1:] - pred[:, :-1]) - (target[:, 1:] - target[:, :-1])).abs().mean()
    l_bl = (bone_len(pred, parents) - bone_len(target, parents)).pow(2).sum(-1).mean()
    return W1 * l_pos + W2 * l_vel + W3 * l_bl + W4 * kl


def loss(out, b_s, qa, qb, parents):
    l_bs = (out["b_rec"] - b_s).pow(2).mean() + out["kl_s"]
    l_bm = motion_loss(out["qb"], qb, out["kl_b"], parents)
    l_am = motion_loss(out["qa"], qa, out["kl_a"], parents)
    return l_bs + l_bm + l_am, {"bs": l_bs.item(), "bm": l_bm.item(), "am": l_am.item()}
