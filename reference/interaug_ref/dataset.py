"""The augmented dataset: per base pair, B's skeleton varied and both motions re-solved.

Variations per template (paper §4, supplementary §1): scales 0.75 … 1.25 in steps of
0.05, as uniform whole-body scalings (11, including the identity) and single-bone
scalings of the ten non-zero upper-body bones (10 bones × 10 scales ≠ 1). Zero-length
bones (six in the 25-joint CMU skeleton) keep scale 1. Targets q'_A, q'_B come from
the InteractionMesh-style solver in `imesh.py`.
"""
from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # one BLAS thread per solver process
import time
from multiprocessing import Pool

import numpy as np

from . import data, imesh

SCALES = [round(0.75 + 0.05 * i, 2) for i in range(11)]
# bone index = joint index − 1: Spine, Spine1, Neck1, Head, L arm ×3, R arm ×3
UPPER_BONES = [11, 12, 14, 15, 17, 18, 19, 21, 22, 23]
BONE_NAMES = {11: "Spine", 12: "Spine1", 14: "Neck1", 15: "Head", 17: "LeftArm",
              18: "LeftForeArm", 19: "LeftHand", 21: "RightArm", 22: "RightForeArm",
              23: "RightHand"}


#: What B_s holds on a zero-length bone, where a scale changes no length (MODEL.md is silent):
#: "one" keeps it at 1 (every clip of `build`, and the models trained before 2026-12-23);
#: "parent" gives it the scale of its parent joint, s_j = s_parent(j) (1 under the root), so
#: the joint at its end, which sits on its parent, gets the parent's G-GRU1 input. With zero
#: latents the first cell step sees no neighbour (A·H = 0 at H⁰ = 0), so under "one" such a
#: joint cannot follow B_s in frame 0 while its parent does. A training recipe names the rule
#: (`train.full_recipe`) and the model's config.json records it (`zero_bone_scale`).
ZERO_BONE_RULES = ("one", "parent")


def zero_bone_scales(b_s, lengths, parents, rule):
    """`b_s` [J-1] with every zero-length bone (template length ≤ 1e-6 m in `lengths`) set by
    `rule` (ZERO_BONE_RULES); a chain of zero-length bones inherits down the chain."""
    if rule not in ZERO_BONE_RULES:
        raise ValueError(f"unknown zero-length bone rule {rule!r} (known: {', '.join(ZERO_BONE_RULES)})")
    b = np.array(b_s, dtype=np.float32, copy=True)
    for j in range(1, len(parents)):
        if lengths[j - 1] <= 1e-6:
            p = parents[j]
            b[j - 1] = 1.0 if rule == "one" or p == 0 else b[p - 1]
    return b


def with_zero_bone_rule(ds, templates, parents, rule):
    """`ds` with every clip's B_s under `rule` (a new dict; the other lists are shared)."""
    lengths = {t: data.bone_lengths(np.asarray(qb[0], dtype=np.float64), parents)
               for t, (_, qb) in templates.items()}
    out = dict(ds)
    out["b_s"] = [zero_bone_scales(b, lengths[t], parents, rule) for b, t in zip(ds["b_s"], ds["template"])]
    return out


def uniform_label(s):
    """The label of the uniform scaling `s` in the dataset (`variations`)."""
    return f"uniform {s:.2f}"


def variations(J):
    """List of (label, b_s [J-1], scale) — scale is the one scale value the variation uses."""
    out = []
    for s in SCALES:
        out.append((uniform_label(s), np.full(J - 1, s), s))
    for b in UPPER_BONES:
        for s in SCALES:
            if s == 1.0:
                continue
            v = np.ones(J - 1)
            v[b] = s
            out.append((f"bone {BONE_NAMES[b]} {s:.2f}", v, s))
    return out


def _solve(args):
    name, qa, qb, parents, b_s = args
    la = data.bone_lengths(qa[0].astype(np.float64), parents)
    lb = data.bone_lengths(qb[0].astype(np.float64), parents)
    b_eff = np.where(lb > 1e-6, b_s, 1.0)
    t0 = time.time()
    a2, b2, _ = imesh.retarget(qa, qb, parents, la, lb * b_eff)
    return a2.astype(np.float32), b2.astype(np.float32), time.time() - t0


def build(cache_path, processes=2):
    """Build (or load from cache) the dataset: a dict of lists."""
    if os.path.exists(cache_path):
        z = np.load(cache_path, allow_pickle=True)
        ds = {k: list(z[k]) for k in z.files}
        for k in ("b_s", "q_a", "q_b"):
            ds[k] = [np.asarray(x, dtype=np.float32) for x in ds[k]]
        for k in ("scale", "seconds"):
            ds[k] = [float(x) for x in ds[k]]
        ds["template"] = [str(x) for x in ds["template"]]
        ds["label"] = [str(x) for x in ds["label"]]
        return ds
    pairs, names, parents = data.load_pairs()
    J = len(names)
    jobs, meta = [], []
    for name, (qa, qb) in pairs.items():
        for label, b_s, s in variations(J):
            lb = data.bone_lengths(qb[0].astype(np.float64), parents)
            b_eff = np.where(lb > 1e-6, b_s, 1.0).astype(np.float32)
            jobs.append((name, qa, qb, parents, b_eff))
            meta.append((name, label, b_eff, s))
    res = []
    with Pool(processes) as pool:
        for k, r in enumerate(pool.imap(_solve, jobs, chunksize=2)):
            res.append(r)
            if (k + 1) % 20 == 0 or k + 1 == len(jobs):
                print(f"InteractionMesh: {k + 1}/{len(jobs)} clips", flush=True)
    ds = {"template": [], "label": [], "b_s": [], "scale": [], "q_a": [], "q_b": [], "seconds": []}
    for (name, label, b_s, s), (a2, b2, dt) in zip(meta, res):
        ds["template"].append(name)
        ds["label"].append(label)
        ds["b_s"].append(b_s)
        ds["scale"].append(s)
        ds["q_a"].append(a2)
        ds["q_b"].append(b2)
        ds["seconds"].append(dt)
    os.makedirs(os.path.dirname(cache_path), exist_ok=True)
    np.savez(cache_path, **{k: np.array(v, dtype=object) for k, v in ds.items()})
    return ds


def splits(ds, seed=0):
    """{'random', 'cross-scale', 'cross-<template>'...: (train_idx, test_idx)} (paper §5.1).

    random: 80 / 20 of all clips. cross-scale: train on scales within 0.95–1.05, test on
    scales ≤ 0.85 or ≥ 1.15. cross-<t> (cross-interaction): train on the other three
    templates, test on every clip of template t."""
    n = len(ds["template"])
    rng = np.random.default_rng(seed)
    perm = rng.permutation(n)
    k = int(round(0.8 * n))
    scale = np.array(ds["scale"], dtype=np.float64)
    tr = [i for i in range(n) if 0.95 - 1e-9 <= scale[i] <= 1.05 + 1e-9]
    te = [i for i in range(n) if scale[i] <= 0.85 + 1e-9 or scale[i] >= 1.15 - 1e-9]
    out = {"random": (sorted(perm[:k].tolist()), sorted(perm[k:].tolist())),
           "cross-scale": (tr, te)}
    for t in sorted(set(ds["template"])):
        out[f"cross-{t}"] = ([i for i in range(n) if ds["template"][i] != t],
                             [i for i in range(n) if ds["template"][i] == t])
    return out


if __name__ == "__main__":
    t0 = time.time()
    ds = build(os.path.join(os.path.dirname(__file__), "..", ".cache", "dataset.npz"))
    print(len(ds["template"]), "clips", time.time() - t0, "s; mean per clip",
          float(np.mean(ds["seconds"])))
