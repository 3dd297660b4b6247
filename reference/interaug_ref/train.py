"""Training on the augmented CMU dataset (paper §3.3 losses, Adam lr 1e-3, batch 32)."""
from __future__ import annotations

import platform
import time

import numpy as np
import torch

from . import data
from .model import InterAug, loss


UNIFORM_REPEAT = 10
WARMUP_EPOCHS = 10


def _batches(idx, ds, batch, rng):
    """Mini-batches of up to `batch` clips of one template each (clips of a template share T)."""
    by_t = {}
    for i in idx:
        # Uniform scalings are a tenth of the clips but carry the largest motion changes;
        # each appears UNIFORM_REPEAT times per epoch so the decoders learn to follow B_s.
        reps = UNIFORM_REPEAT if ds["label"][i].startswith("uniform") else 1
        by_t.setdefault(ds["template"][i], []).extend([i] * reps)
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


@torch.no_grad()
def _probe(model, cfg, templates):
    """Progress check: B's mean bone-length ratio reached at uniform 0.8 / 1.2, zero latents."""
    was = model.training
    model.eval()
    qa_hat, qb_hat = templates["handshake"]
    qb_hat = torch.tensor(qb_hat).unsqueeze(0)
    lb = data.bone_lengths(qb_hat[0, 0].numpy().astype(np.float64), cfg["parents"])
    nz = lb > 1e-6
    out = []
    for s in (0.8, 1.2):
        b_s = torch.tensor(np.where(nz, s, 1.0), dtype=torch.float32).unsqueeze(0)
        q, _ = model.retarget_b(torch.zeros(1, cfg["joints"], cfg["hidden"]), b_s, qb_hat)
        ratio = data.bone_lengths(q[0].numpy().astype(np.float64), cfg["parents"])[:, nz] / lb[nz]
        out.append(f"{s}: {ratio.mean():.3f}")
    model.train(was)
    return "bone ratio " + ", ".join(out)


def _step(model, opt, ds, ids, templates, parents):
    """One Adam step on the clips `ids`; returns the loss."""
    b_s, qa_hat, qb_hat, qa, qb = _tensors(ds, ids, templates)
    l, _ = loss(model.forward_train(b_s, qa_hat, qb_hat, qa, qb), b_s, qa, qb, parents)
    opt.zero_grad()
    l.backward()
    # clip per top-level module: a global norm would let the large early KL
    # gradients of the encoders shrink the decoders' steps to nothing
    for sub in model.children():
        torch.nn.utils.clip_grad_norm_(sub.parameters(), 5.0)
    opt.step()
    return float(l)


def train(cfg, ds, templates, train_idx, epochs, budget_s, seed=0, log=print):
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    model = InterAug(cfg)
    opt = torch.optim.Adam(model.parameters(), lr=1e-3)
    parents = cfg["parents"]
    t0 = time.time()
    history = []
    done = 0
    uniform_idx = [i for i in train_idx if ds["label"][i].startswith("uniform")]
    for ep in range(WARMUP_EPOCHS):
        # warm-up on the uniform scalings only: on the full mix the decoders first settle on
        # the template (most clips change one bone a little) and are slow to leave it
        model.train()
        for ids in _batches(uniform_idx, ds, 32, rng):
            _step(model, opt, ds, ids, templates, parents)
        log(f"[{cfg['name']}] warm-up {ep + 1}/{WARMUP_EPOCHS} ({time.time() - t0:.0f} s); "
            f"{_probe(model, cfg, templates)}")
    for ep in range(epochs):
        model.train()
        tot, nb = 0.0, 0
        for ids in _batches(train_idx, ds, 32, rng):
            tot += _step(model, opt, ds, ids, templates, parents)
            nb += 1
        done = ep + 1
        history.append(tot / max(nb, 1))
        log(f"[{cfg['name']}] epoch {ep + 1}/{epochs} loss {history[-1]:.5f} "
            f"({time.time() - t0:.0f} s); {_probe(model, cfg, templates)}")
        if time.time() - t0 > budget_s:
            log(f"[{cfg['name']}] time budget reached after {done} epochs")
            break
    model.eval()
    return model, {"epochs": done, "warmup_epochs": WARMUP_EPOCHS, "seconds": time.time() - t0, "loss": history,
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
