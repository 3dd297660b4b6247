"""The seeded, integer-only Gaussian latent sampler of docs/SAMPLER.md."""
import numpy as np

GAMMA = np.uint64(0x9E3779B97F4A7C15)
M1 = np.uint64(0xBF58476D1CE4E5B9)
M2 = np.uint64(0x94D049BB133111EB)
OFFSET = 393210  # 12 · 32767.5


def mix(x):
    x = np.asarray(x, dtype=np.uint64)
    with np.errstate(over="ignore"):
        x = (x ^ (x >> np.uint64(30))) * M1
        x = (x ^ (x >> np.uint64(27))) * M2
    return x ^ (x >> np.uint64(31))


def word(seed, k):
    """The k-th 64-bit word (array k allowed)."""
    k = np.asarray(k, dtype=np.uint64)
    with np.errstate(over="ignore"):
        return mix(np.uint64(seed) + (k + np.uint64(1)) * GAMMA)


def gaussian_q16(seed, g):
    """Irwin–Hall(12) integers n (value n/65536) for Gaussian indices g (array)."""
    g = np.asarray(g, dtype=np.uint64)
    total = np.zeros(g.shape, dtype=np.int64)
    for w in range(3):
        wd = word(seed, g * np.uint64(3) + np.uint64(w))
        for lane in range(4):
            total += ((wd >> np.uint64(16 * lane)) & np.uint64(0xFFFF)).astype(np.int64)
    return (total - OFFSET).astype(np.int32)


def latents(seed, joints, hidden, skeleton_latent):
    """(z_s [d_z], z_B [J, d_h], z_A [J, d_h]) as float32, per the layout of SAMPLER.md."""
    n = skeleton_latent + 2 * joints * hidden
    v = gaussian_q16(seed, np.arange(n, dtype=np.uint64)).astype(np.float32) / np.float32(65536.0)
    z_s = v[:skeleton_latent]
    z_b = v[skeleton_latent:skeleton_latent + joints * hidden].reshape(joints, hidden)
    z_a = v[skeleton_latent + joints * hidden:].reshape(joints, hidden)
    return z_s, z_b, z_a


if __name__ == "__main__":
    assert int(word(0, 0)) == 0xE220A8397B1DCDAF
    assert int(word(0, 1)) == 0x6E789E6AA1B965F4
    print("seed 0:", gaussian_q16(0, np.arange(4)), "seed 42:", gaussian_q16(42, np.arange(4)))
    v = gaussian_q16(1, np.arange(200000)) / 65536.0
    print("mean", v.mean(), "var", v.var())
