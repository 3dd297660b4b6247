"""CMU two-person BVH → 25-joint positions (metres, y up, 30 fps).

Forward kinematics of the cgspeed BVH conversion: root channels
Xposition Yposition Zposition Zrotation Yrotation Xrotation, every other joint
Z Y X rotation in degrees with R = Rz·Ry·Rx, units × 0.0564 for metres.
The six finger/thumb joints are dropped, leaving the paper's 25 joints.

Templates are translated (never rotated) so that at frame 0 the midpoint of the
two characters' roots is at x = z = 0; heights are kept (the floor stays y = 0).
"""
from __future__ import annotations

import os
import numpy as np

UNIT_TO_METRES = 0.0564
DROPPED = {"LeftFingerBase", "LeftHandIndex1", "LThumb",
           "RightFingerBase", "RightHandIndex1", "RThumb"}

DATA_DIR = os.environ.get(
    "INTERAUG_DATA",
    os.path.join(os.path.dirname(__file__), "..", "..", "..", "shared", "data", "cmu"))

# Template name → (BVH of our A (adapts), BVH of our B (skeleton changes), key contact).
# Our A is CMU's first subject of the pair, our B the second (CMU's "A" and "B").
PAIRS = {
    "handshake": ("18_01", "19_01"),  # walk, shake hands
    "highfive": ("20_11", "21_11"),   # high five, walk
    "pull": ("18_03", "19_03"),       # A pulls B; B resists (held grip)
    "stumble": ("22_12", "23_12"),    # A stumbles into B
}


def parse_bvh(path):
    """Return (names, parents, offsets [N,3], channels per joint, motion [F, C])."""
    with open(path, "r") as f:
        tokens_lines = [ln.strip() for ln in f.read().replace("\r", "").split("\n")]
    names, parents, offsets, channels = [], [], [], []
    stack = []
    i = 0
    in_end = False
    while i < len(tokens_lines):
        ln = tokens_lines[i]
        parts = ln.split()
        if not parts:
            i += 1
            continue
        key = parts[0]
        if key in ("ROOT", "JOINT"):
            names.append(parts[1])
            parents.append(stack[-1] if stack else -1)
            offsets.append(None)
            channels.append([])
            stack.append(len(names) - 1)
            in_end = False
        elif key == "End":
            in_end = True
            stack.append(None)
        elif key == "OFFSET":
            if not in_end:
                offsets[stack[-1]] = [float(v) for v in parts[1:4]]
        elif key == "CHANNELS":
            channels[stack[-1]] = parts[2:]
        elif key == "}":
            top = stack.pop()
            if top is None:
                in_end = False
        elif key == "MOTION":
            break
        i += 1
    nframes = int(tokens_lines[i + 1].split()[1])
    rows = [np.array(tokens_lines[i + 3 + k].split(), dtype=np.float64) for k in range(nframes)]
    motion = np.stack(rows)
    return names, np.array(parents), np.array(offsets, dtype=np.float64), channels, motion


def _rot(axis, deg):
    a = np.deg2rad(deg)
    c, s = np.cos(a), np.sin(a)
    n = a.shape[0]
    R = np.zeros((n, 3, 3))
    if axis == "X":
        R[:, 0, 0] = 1; R[:, 1, 1] = c; R[:, 1, 2] = -s; R[:, 2, 1] = s; R[:, 2, 2] = c
    elif axis == "Y":
        R[:, 1, 1] = 1; R[:, 0, 0] = c; R[:, 0, 2] = s; R[:, 2, 0] = -s; R[:, 2, 2] = c
    else:
        R[:, 2, 2] = 1; R[:, 0, 0] = c; R[:, 0, 1] = -s; R[:, 1, 0] = s; R[:, 1, 1] = c
    return R


def forward_kinematics(names, parents, offsets, channels, motion):
    """World joint positions [F, N, 3] in BVH units."""
    F, N = motion.shape[0], len(names)
    pos = np.zeros((F, N, 3))
    rot = np.zeros((F, N, 3, 3))
    col = 0
    for j in range(N):
        local_t = np.broadcast_to(offsets[j], (F, 3)).copy()
        R = np.broadcast_to(np.eye(3), (F, 3, 3)).copy()
        for ch in channels[j]:
            v = motion[:, col]
            col += 1
            if ch.endswith("position"):
                local_t[:, "XYZ".index(ch[0])] += v
            else:
                R = R @ _rot(ch[0], v)
        p = parents[j]
        if p < 0:
            pos[:, j] = local_t
            rot[:, j] = R
        else:
            pos[:, j] = pos[:, p] + np.einsum("fab,fb->fa", rot[:, p], local_t)
            rot[:, j] = rot[:, p] @ R
    return pos


def load_subject(trial):
    """25-joint positions [T, 25, 3] (metres) of one 30 fps trial, plus skeleton."""
    path = os.path.join(DATA_DIR, "bvh30", f"{trial}_30fps.bvh")
    names, parents, offsets, channels, motion = parse_bvh(path)
    pos = forward_kinematics(names, parents, offsets, channels, motion) * UNIT_TO_METRES
    keep = [j for j, n in enumerate(names) if n not in DROPPED]
    remap = {old: new for new, old in enumerate(keep)}
    new_parents = []
    for old in keep:
        p = parents[old]
        while p >= 0 and p not in remap:
            p = parents[p]
        new_parents.append(remap[p] if p >= 0 else -1)
    return pos[:, keep], [names[j] for j in keep], new_parents


def check_against_csv(trial, tol=1e-3):
    """Compare our FK with the shipped positions30 CSV (4 decimals). Returns max error (m)."""
    path = os.path.join(DATA_DIR, "positions30", f"{trial}_30fps_joints_m.csv")
    names, parents, offsets, channels, motion = parse_bvh(
        os.path.join(DATA_DIR, "bvh30", f"{trial}_30fps.bvh"))
    ours = forward_kinematics(names, parents, offsets, channels, motion) * UNIT_TO_METRES
    with open(path) as f:
        header = f.readline().strip().split(",")
        data = np.loadtxt(f, delimiter=",")
    err = 0.0
    for j, n in enumerate(names):
        cols = [header.index(f"{n}_{a}") for a in "xyz"]
        err = max(err, float(np.abs(data[:, cols] - ours[:, j]).max()))
    return err


def load_pairs():
    """{name: (q_a [T,J,3], q_b [T,J,3])}, joint names, parents. Centred at frame 0."""
    out = {}
    names = parents = None
    for name, (ta, tb) in PAIRS.items():
        qa, na, pa = load_subject(ta)
        qb, nb, pb = load_subject(tb)
        assert na == nb and pa == pb
        T = min(len(qa), len(qb))
        qa, qb = qa[:T], qb[:T]
        mid = 0.5 * (qa[0, 0] + qb[0, 0])
        shift = np.array([mid[0], 0.0, mid[2]])
        out[name] = ((qa - shift).astype(np.float32), (qb - shift).astype(np.float32))
        names, parents = na, pa
    return out, names, parents


def bone_lengths(q, parents):
    """[..., J, 3] → [..., J-1] bone lengths (bone j-1 joins parents[j] to j)."""
    p = np.asarray(parents)
    return np.linalg.norm(q[..., 1:, :] - q[..., p[1:], :], axis=-1)
