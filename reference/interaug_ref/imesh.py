"""InteractionMesh-style retargeting of a two-person motion (Ho et al. 2010, paper ref. [19]).

Given a template (q̂_A, q̂_B) and target bone lengths for B (A keeps its own), solve
per frame t for both characters' joints X:

    E(X) = Σ_i |L X_i − L X̂_i|²                        Laplacian coordinates of the interaction mesh
         + w_b Σ_bones (|x_c − x_p| − ℓ)²               B at the target lengths, A at its own
         + w_s |(X − X^{t−1}) − (X̂ᵗ − X̂ᵗ⁻¹)|²           temporal smoothness (t > 0)
         + w_f Σ_feet (y − ŷ)²                          feet keep their height (ground contact)
         + w_a |X − X̂|²                                 a weak anchor (fixes global translation)

The interaction mesh is a Delaunay tetrahedralisation of both characters' distinct
joints at frame t (uniform Laplacian weights, bone edges added). E is minimised by
Levenberg–Marquardt, warm-started from the previous frame's solution moved by the
template's velocity; a final pass along each kinematic chain sets every bone to its
exact length (a change of well under a millimetre after the solve).
Joints on zero-length bones (they sit on their parent) are carried with their parent.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial import Delaunay

W_BONE = 30.0
W_SMOOTH = 0.7
W_FOOT = 2.0
W_ANCHOR = 0.03
FEET = (4, 5, 9, 10)  # LeftFoot, LeftToeBase, RightFoot, RightToeBase


class Skeleton:
    def __init__(self, parents, template_lengths):
        self.parents = list(parents)
        J = len(parents)
        self.distinct = [0] + [j for j in range(1, J) if template_lengths[j - 1] > 1e-6]
        idx = {j: k for k, j in enumerate(self.distinct)}
        self.index = idx
        # nearest distinct ancestor of every distinct non-root joint
        self.dparent = []
        for j in self.distinct[1:]:
            p = parents[j]
            while p not in idx:
                p = parents[p]
            self.dparent.append(idx[p])
        # for each of the J joints: the distinct joint it coincides with
        self.carrier = []
        for j in range(J):
            p = j
            while p not in idx:
                p = parents[p]
            self.carrier.append(idx[p])


def _laplacian(points, bone_edges):
    n = len(points)
    tri = Delaunay(points)
    adj = np.zeros((n, n), dtype=bool)
    for s in tri.simplices:
        for a in range(4):
            for b in range(a + 1, 4):
                adj[s[a], s[b]] = adj[s[b], s[a]] = True
    for a, b in bone_edges:
        adj[a, b] = adj[b, a] = True
    deg = adj.sum(1)
    L = np.eye(n) - adj / np.maximum(deg, 1)[:, None]
    return L


def retarget(q_a, q_b, parents, lengths_a, lengths_b_target, iters=12):
    """Return (q'_A, q'_B) [T, J, 3] float64 and solver stats."""
    T, J, _ = q_a.shape
    la_t = np.asarray(lengths_a, dtype=np.float64)
    sk = Skeleton(parents, la_t)
    skb = Skeleton(parents, np.asarray(lengths_b_target))
    assert sk.distinct == skb.distinct
    nd = len(sk.distinct)
    n = 2 * nd
    # bones over the 2·nd distinct points: (child, parent, length)
    bones = []
    for k, j in enumerate(sk.distinct[1:]):
        c, p = k + 1, sk.dparent[k]
        bones.append((c, p, la_t[j - 1]))
        bones.append((nd + c, nd + p, float(lengths_b_target[j - 1])))
    bc = np.array([b[0] for b in bones])
    bp = np.array([b[1] for b in bones])
    bl = np.array([b[2] for b in bones])
    feet = [sk.index[f] for f in FEET if f in sk.index]
    feet = feet + [nd + f for f in feet]

    def pts(t):
        return np.concatenate([q_a[t][sk.distinct], q_b[t][sk.distinct]]).astype(np.float64)

    out = np.zeros((T, n, 3))
    prev = None
    prev_hat = None
    total_iters = 0
    for t in range(T):
        X_hat = pts(t)
        L = _laplacian(X_hat, list(zip(bc, bp)))
        delta_hat = L @ X_hat
        if prev is None:
            X = X_hat.copy()
            # start B from a per-chain rescale so the solver begins near the target lengths
            X = _project(X, bc, bp, bl)
        else:
            X = prev + (X_hat - prev_hat)
        LtL = L.T @ L
        lam = 1e-3
        for it in range(iters):
            total_iters += 1
            # normal equations H dx = -g, built per coordinate where linear terms are separable
            H = np.zeros((n * 3, n * 3))
            g = np.zeros(n * 3)
            r_lap = L @ X - delta_hat                      # [n,3]
            for a in range(3):
                sl = slice(a, n * 3, 3)
                H[sl, sl] += LtL
                g[sl] += L.T @ r_lap[:, a]
            # anchor
            H[np.arange(n * 3), np.arange(n * 3)] += W_ANCHOR
            g += W_ANCHOR * (X - X_hat).reshape(-1)
            if prev is not None:
                r_s = (X - prev) - (X_hat - prev_hat)
                H[np.arange(n * 3), np.arange(n * 3)] += W_SMOOTH
                g += W_SMOOTH * r_s.reshape(-1)
            for f in feet:
                H[f * 3 + 1, f * 3 + 1] += W_FOOT
                g[f * 3 + 1] += W_FOOT * (X[f, 1] - X_hat[f, 1])
            # bones: residual |x_c − x_p| − ℓ, gradient ±u (u the unit bone direction)
            d = X[bc] - X[bp]
            ln = np.linalg.norm(d, axis=1)
            u = d / np.maximum(ln, 1e-9)[:, None]
            r_b = ln - bl
            Jb = np.zeros((len(bc), n, 3))
            Jb[np.arange(len(bc)), bc] = u
            Jb[np.arange(len(bc)), bp] = -u
            Jb = Jb.reshape(len(bc), n * 3)
            H += W_BONE * (Jb.T @ Jb)
            g += W_BONE * (Jb.T @ r_b)
            H[np.arange(n * 3), np.arange(n * 3)] += lam
            dx = -np.linalg.solve(H, g)
            X = X + dx.reshape(n, 3)
            if np.abs(dx).max() < 1e-6:
                break
        X = _project(X, bc, bp, bl)
        out[t] = X
        prev, prev_hat = X, X_hat
    qa2 = np.zeros((T, J, 3))
    qb2 = np.zeros((T, J, 3))
    for j in range(J):
        qa2[:, j] = out[:, sk.carrier[j]]
        qb2[:, j] = out[:, nd + sk.carrier[j]]
    return qa2, qb2, {"iterations": total_iters}


def _project(X, bc, bp, bl):
    """Set every bone to its exact length, walking each chain from the root (parents first)."""
    X = X.copy()
    order = np.argsort(bc, kind="stable")  # distinct children are numbered after their parents
    for k in order:
        c, p = bc[k], bp[k]
        d = X[c] - X[p]
        X[c] = X[p] + d / max(np.linalg.norm(d), 1e-9) * bl[k]
    return X
