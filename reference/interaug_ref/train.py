"""Training on the augmented CMU dataset (paper §3.3 losses, Adam lr 1e-3, batch 32)."""
from __future__ import annotations

import platform
import time

import numpy as np
import torch

from . import data
from .model import InterAug, loss


def _batches(idx, ds, batch, rng):
    """Mini-batches of up to `batch` clips of one template each (clips of a template share T)."""
    by_t = {}
    for i in idx:
        by_t.setdefault(ds["template"][i], []).append(i)
    out = []
    for items in by_t.values():
        items = list(rng.permutation(items))
        out += [items[k:k + batch] for k in range(0, len(items), batch)]
    return [out[k] for k in rng.permutation(len(out))]


def _tensors(ds, ids, templates):
    b_s = torch.tensor(np.stack([ds["b_s"][i] for i in ids]), dtype=torch.float32)
    qa = torch.tensor(np.stack([ds["q_a"][i] for i in ids]))
    qb = torch.tensor(np.stack([ds["q_b"][i] for i in ids]))
    qa_hat, qb_hat = templates[ds["template"][ids[0]]]
    n = len(ids)
    qa_hat = torch.tensor(qa_hat).unsqueeze(0).expand(n, -1, -1, -1)
    qb_hat = torch.tensor(qb_hat).unsqueeze(0).expand(n, -1, -1, -1)
    return b_s, qa_hat, qb_hat, qa, qb


def train(cfg, ds, templates, train_idx, epochs, budget_s, seed=0, log=print):
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    model = InterAug(cfg)
    opt = torch.optim.Adam(model.parameters(), lr=1e-3)
    parents = cfg["parents"]
    t0 = time.time()
    history = []
    done = 0
    for ep in range(epochs):
        model.train()
        tot, nb = 0.0, 0
        for ids in _batches(train_idx, ds, 32, rng):
            b_s, qa_hat, qb_hat, qa, qb = _tensors(ds, ids, templates)
            out = model.forward_train(b_s, qa_hat, qb_hat, qa, qb)
            l, parts = loss(out, b_s, qa, qb, parents)
            opt.zero_grad()
            l.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
            opt.step()
            tot += float(l)
            nb += 1
        done = ep + 1
        history.append(tot / max(nb, 1))
        log(f"[{cfg['name']}] epoch {ep + 1}/{epochs} loss {history[-1]:.5f} ({time.time() - t0:.0f} s)")
        if time.time() - t0 > budget_s:
            log(f"[{cfg['name']}] time budget reached after {done} epochs")
            break
    model.eval()
    return model, {"epochs": done, "seconds": time.time() - t0, "loss": history,
                   "machine": f"{platform.processor() or platform.machine()}, "
                              f"{torch.get_num_threads()} torch threads, torch {torch.__version__}"}


@torch.no_grad()
def evaluate(model, cfg, ds, templates, test_idx):
    """Retargeting with zero latents (B_s given) against the InteractionMesh targets.

    E_r: mean joint L2 error (m), averaged over A and B. E_b: mean |bone length − target|
    over non-zero bones, averaged over A (its own lengths) and B (the target lengths).
    JPD: mean over frames and contact pairs of the |A-joint–B-joint distance error|.
    """
    model.eval()
    parents = cfg["parents"]
    J, d_h = cfg["joints"], cfg["hidden"]
    er, eb, jpd = [], [], []
    for i in test_idx:
        ids = [i]
        b_s, qa_hat, qb_hat, qa, qb = _tensors(ds, ids, templates)
        z = torch.zeros(1, J, d_h)
        qb_p, _ = model.retarget_b(z, b_s, qb_hat)
        qa_p, _ = model.adapt_a(z, model.condition(qb_p), qa_hat)
        qa_p, qb_p, qa, qb = (x[0].numpy().astype(np.float64) for x in (qa_p, qb_p, qa, qb))
        er.append(0.5 * (np.linalg.norm(qa_p - qa, axis=-1).mean() + np.linalg.norm(qb_p - qb, axis=-1).mean()))
        la = data.bone_lengths(qa[0], parents)
        lb = data.bone_lengths(qb[0], parents)
        nz = la > 1e-6
        eb_a = np.abs(data.bone_lengths(qa_p, parents) - la)[:, nz].mean()
        eb_b = np.abs(data.bone_lengths(qb_p, parents) - lb)[:, nz].mean()
        eb.append(0.5 * (eb_a + eb_b))
        d = []
        for a, b in cfg["contact_pairs"]:
            d_p = np.linalg.norm(qa_p[:, a] - qb_p[:, b], axis=-1)
            d_t = np.linalg.norm(qa[:, a] - qb[:, b], axis=-1)
            d.append(np.abs(d_p - d_t).mean())
        jpd.append(np.mean(d))
    return {"E_r_mm": 1000 * float(np.mean(er)), "E_b_mm": 1000 * float(np.mean(eb)),
            "JPD_mm": 1000 * float(np.mean(jpd)), "cases": len(test_idx)}
