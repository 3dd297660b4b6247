"""Motion quality of a trained model (float path, zero latents unless said otherwise).

Every figure is measured three ways side by side where it applies:

- **network**: retargeting through the model (G-GRU1 → ST-GCN3 → G-GRU2), zero latents;
- **template**: the unchanged template (doing nothing);
- **naive**: the naive geometric baseline: B's template re-posed with the asked bone
  lengths, every bone keeping its template direction (root trajectory kept), A unchanged.

against the InteractionMesh targets of the test clips. Units are millimetres.
"""
from __future__ import annotations

import numpy as np
import torch

from . import data, sampler
from .dataset import uniform_label, with_zero_bone_rule, zero_bone_scales


def nonzero_bones(q_b_hat, parents):
    return data.bone_lengths(np.asarray(q_b_hat[0], dtype=np.float64), parents) > 1e-6


def zero_bone_rule(cfg):
    """The model's rule for zero-length bones in B_s (`dataset.ZERO_BONE_RULES`)."""
    return cfg.get("zero_bone_scale", "one")


def uniform_bs(q_b_hat, parents, s, rule="one"):
    """B_s of a uniform scaling: bones with length at s, zero-length bones by `rule` (as the
    model was trained: `dataset.zero_bone_scales`)."""
    lengths = data.bone_lengths(np.asarray(q_b_hat[0], dtype=np.float64), parents)
    return zero_bone_scales(np.full(len(parents) - 1, s, dtype=np.float32), lengths, parents, rule)


def naive(q_b_hat, parents, b_s):
    """B's template re-posed with the bone lengths × b_s, each bone keeping its direction."""
    q = np.asarray(q_b_hat, dtype=np.float64)
    out = np.empty_like(q)
    out[:, 0] = q[:, 0]
    for j in range(1, q.shape[1]):
        p = parents[j]
        out[:, j] = out[:, p] + (q[:, j] - q[:, p]) * float(b_s[j - 1])
    return out


@torch.no_grad()
def retarget(model, q_a_hat, q_b_hat, b_s):
    """(q'_A, q'_B) float64 [T, J, 3] of retargeting with zero latents."""
    J, d_h = model.cfg["joints"], model.cfg["hidden"]
    z = torch.zeros(1, J, d_h)
    qb, _ = model.retarget_b(z, torch.tensor(b_s, dtype=torch.float32)[None],
                             torch.tensor(q_b_hat)[None])
    qa, _ = model.adapt_a(z, model.condition(qb), torch.tensor(q_a_hat)[None])
    return qa[0].numpy().astype(np.float64), qb[0].numpy().astype(np.float64)


def metrics(qa_p, qb_p, qa, qb, parents, contact_pairs):
    """E_r (mean over A and B), E_r of A, of B, E_b (A against its own lengths, B against the
    target lengths, bones with length), JPD (contact pairs), all in mm."""
    er_a = np.linalg.norm(qa_p - qa, axis=-1).mean()
    er_b = np.linalg.norm(qb_p - qb, axis=-1).mean()
    la, lb = data.bone_lengths(qa[0], parents), data.bone_lengths(qb[0], parents)
    nz = la > 1e-6
    eb_a = np.abs(data.bone_lengths(qa_p, parents) - la)[:, nz].mean()
    eb_b = np.abs(data.bone_lengths(qb_p, parents) - lb)[:, nz].mean()
    jpd = np.mean([np.abs(np.linalg.norm(qa_p[:, a] - qb_p[:, b], axis=-1)
                          - np.linalg.norm(qa[:, a] - qb[:, b], axis=-1)).mean()
                   for a, b in contact_pairs])
    return 1000 * np.array([0.5 * (er_a + er_b), er_a, er_b, 0.5 * (eb_a + eb_b), jpd])


METRIC_NAMES = ["E_r", "E_r A", "E_r B", "E_b", "JPD"]


def split_table(model, cfg, ds, templates, test_idx, only=None):
    """Mean metrics over `test_idx` (optionally filtered by `only(label)`) for the network,
    the template and the naive baseline: {method: array of METRIC_NAMES}, n. Each clip's B_s
    follows the model's zero-length bone rule (`zero_bone_rule(cfg)`)."""
    parents, pairs = cfg["parents"], cfg["contact_pairs"]
    ds = with_zero_bone_rule(ds, templates, parents, zero_bone_rule(cfg))
    acc = {"network": [], "template": [], "naive": []}
    for i in test_idx:
        if only is not None and not only(ds["label"][i]):
            continue
        qa_h, qb_h = templates[ds["template"][i]]
        qa_t, qb_t = (np.asarray(ds[k][i], dtype=np.float64) for k in ("q_a", "q_b"))
        b_s = ds["b_s"][i]
        qa_p, qb_p = retarget(model, qa_h, qb_h, b_s)
        acc["network"].append(metrics(qa_p, qb_p, qa_t, qb_t, parents, pairs))
        qa_h64, qb_h64 = (np.asarray(x, dtype=np.float64) for x in (qa_h, qb_h))
        acc["template"].append(metrics(qa_h64, qb_h64, qa_t, qb_t, parents, pairs))
        acc["naive"].append(metrics(qa_h64, naive(qb_h, parents, b_s), qa_t, qb_t, parents, pairs))
    n = len(acc["network"])
    return {k: np.mean(v, axis=0) for k, v in acc.items()}, n


def table_lines(title, res, n):
    lines = [f"{title} ({n} clips; mm)", "",
             "| method | " + " | ".join(METRIC_NAMES) + " |", "|---|" + "---|" * len(METRIC_NAMES)]
    for k in ("network", "template", "naive"):
        lines.append(f"| {k} | " + " | ".join(f"{x:.2f}" for x in res[k]) + " |")
    return lines + [""]


RATIO_SCALES = (0.65, 0.75, 0.9, 1.1, 1.25, 1.35)


def ratio_table(model, cfg, templates):
    """{template: [B's mean bone ratio reached at each of RATIO_SCALES]} (bones with length)."""
    parents = cfg["parents"]
    out = {}
    for tpl, (qa_h, qb_h) in templates.items():
        nz = nonzero_bones(qb_h, parents)
        lb = data.bone_lengths(np.asarray(qb_h[0], dtype=np.float64), parents)
        row = []
        for s in RATIO_SCALES:
            _, qb_p = retarget(model, qa_h, qb_h, uniform_bs(qb_h, parents, s, zero_bone_rule(cfg)))
            row.append(float((data.bone_lengths(qb_p, parents)[:, nz] / lb[nz]).mean()))
        out[tpl] = row
    return out


BONE_SCALES = (0.8, 1.0, 1.2)


def bone_keeping(model, cfg, templates):
    """Per template and scale (mm): the max over frames and bones with length of
    |length − asked|, the largest within-clip std of a bone's length, the largest length
    of a zero-length bone, the first of these from frame 1 on, the mean of the first, and
    the third from frame 1 on; plus the per-bone max and std over all templates and
    scales."""
    parents, names = cfg["parents"], cfg["joint_names"]
    rows, per_bone_max, per_bone_std = [], np.zeros(len(parents) - 1), np.zeros(len(parents) - 1)
    for tpl, (qa_h, qb_h) in templates.items():
        nz = nonzero_bones(qb_h, parents)
        lb = data.bone_lengths(np.asarray(qb_h[0], dtype=np.float64), parents)
        for s in BONE_SCALES:
            b_s = uniform_bs(qb_h, parents, s, zero_bone_rule(cfg))
            _, qb_p = retarget(model, qa_h, qb_h, b_s)
            ln = data.bone_lengths(qb_p, parents)               # [T, J-1]
            err = np.abs(ln - lb * b_s)                          # zero-length: |len − 0|
            std = ln.std(axis=0)
            rows.append((tpl, s, 1000 * err[:, nz].max(), 1000 * std[nz].max(),
                         1000 * err[:, ~nz].max() if (~nz).any() else 0.0,
                         1000 * err[1:, nz].max(), 1000 * err[:, nz].mean(),
                         1000 * err[1:, ~nz].max() if (~nz).any() else 0.0))
            per_bone_max = np.maximum(per_bone_max, 1000 * err.max(axis=0))
            per_bone_std = np.maximum(per_bone_std, 1000 * std)
    bone_names = [f"{names[parents[j]]}→{names[j]}" for j in range(1, len(parents))]
    return rows, per_bone_max, per_bone_std, bone_names, nz


def accel(q):
    """Mean joint acceleration magnitude (m / frame²)."""
    return np.linalg.norm(q[2:] - 2 * q[1:-1] + q[:-2], axis=-1).mean()


#: first frame of the "after start-up" smoothness columns (see model.START_FRAMES)
SETTLED_FROM = 3


def smoothness(model, cfg, templates, ds, scales=(0.75, 1.0, 1.25)):
    """Per template and scale: mean joint acceleration of A and B ÷ the template's, over the
    whole clip and from frame SETTLED_FROM on (the start-up frames' share of the excess);
    then the same whole-clip ratios of the InteractionMesh target of that uniform scaling
    (A, B; the dataset's clip of `uniform_label(s)`) and of the naive baseline's B."""
    parents = cfg["parents"]
    k = SETTLED_FROM
    rows = []
    for tpl, (qa_h, qb_h) in templates.items():
        qa_h64, qb_h64 = (np.asarray(x, np.float64) for x in (qa_h, qb_h))
        for s in scales:
            b_s = uniform_bs(qb_h, parents, s, zero_bone_rule(cfg))
            qa_p, qb_p = retarget(model, qa_h, qb_h, b_s)
            i = next(i for i in range(len(ds["label"]))
                     if ds["template"][i] == tpl and ds["label"][i] == uniform_label(s))
            qa_t, qb_t = (np.asarray(ds[key][i], np.float64) for key in ("q_a", "q_b"))
            rows.append((tpl, s, accel(qa_p) / accel(qa_h64), accel(qb_p) / accel(qb_h64),
                         accel(qa_p[k:]) / accel(qa_h64[k:]), accel(qb_p[k:]) / accel(qb_h64[k:]),
                         accel(qa_t) / accel(qa_h64), accel(qb_t) / accel(qb_h64),
                         accel(naive(qb_h, parents, b_s)) / accel(qb_h64)))
    return rows


def first_frame_shift(cfg, ds, templates, scales=(0.75, 1.25)):
    """How far the InteractionMesh targets of uniform scalings move B's root in frame 0 (mm,
    min and max over templates and `scales`), and how many joints' first output cannot
    depend on B_s with zero latents: the root (s_0 = 1) and the ends of zero-length bones
    whose scale is 1 whatever B_s (every one under the rule "one"; under "parent" those on
    the root or on such a joint)."""
    parents = cfg["parents"]
    d = []
    for i, lab in enumerate(ds["label"]):
        if lab in {uniform_label(s) for s in scales}:
            qb_h = np.asarray(templates[ds["template"][i]][1], np.float64)
            d.append(1000 * np.linalg.norm(np.asarray(ds["q_b"][i], np.float64)[0, 0] - qb_h[0, 0]))
    nz = nonzero_bones(next(iter(templates.values()))[1], parents)
    fixed = [True] + [False] * (len(parents) - 1)
    for j in range(1, len(parents)):
        fixed[j] = not nz[j - 1] and (zero_bone_rule(cfg) == "one" or fixed[parents[j]])
    return {"min": min(d), "max": max(d), "joints": sum(fixed)}


@torch.no_grad()
def generation(model, cfg, templates, seeds=range(1, 65)):
    """Mean bone scale (bones with length) of MLP2's B_s over seeded z_s (docs/SAMPLER.md)."""
    J, d_h, d_z = cfg["joints"], cfg["hidden"], cfg["skeleton_latent"]
    qb_h = next(iter(templates.values()))[1]
    nz = nonzero_bones(qb_h, cfg["parents"])
    means = []
    for seed in seeds:
        z_s, _, _ = sampler.latents(seed, J, d_h, d_z)
        b_s = model.decode_bs(torch.tensor(z_s)[None])[0].numpy()
        means.append(float(b_s[nz].mean()))
    return np.array(means)


def training_spread(ds, train_idx, nz):
    return np.array([float(np.asarray(ds["b_s"][i])[nz].mean()) for i in train_idx])


def stats_line(name, x):
    return (f"| {name} | {x.mean():.3f} | {x.std():.3f} | {x.min():.3f} | {x.max():.3f} "
            f"| {np.quantile(x, 0.05):.3f} | {np.quantile(x, 0.95):.3f} |")
