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
