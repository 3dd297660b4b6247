//! The seeded latent sampler of `docs/SAMPLER.md`.
//!
//! All arithmetic is on `u64`, wrapping. [`word`] is SplitMix64 with random
//! access (word `k` needs no earlier word); [`gaussian_q16`] sums the twelve
//! 16-bit lanes of three consecutive words into an Irwin–Hall(12) variate in
//! Q16.16: mean exactly 0, variance `(65536² − 1) / 65536²`, bounded to
//! `±393210` (±6.0). Every function here is a `const fn`, has no error path
//! and cannot panic.
//!
//! [`LatentLayout`] maps the elements of the three latents `z_s`, `z_B`, `z_A`
//! to Gaussian indices, so one seed defines all of them consistently across
//! tasks.

/// The SplitMix64 increment (the golden-ratio constant).
pub const GAMMA: u64 = 0x9E37_79B9_7F4A_7C15;

/// The offset that centres the twelve-lane sum: `12 · 65535 / 2`.
pub const IRWIN_HALL_OFFSET: i32 = 393_210;

/// The largest magnitude [`gaussian_q16`] can return: `393210`, just under
/// `6.0` in Q16.16.
pub const GAUSSIAN_Q16_MAX: i32 = IRWIN_HALL_OFFSET;

/// One value in Q16.16 (what [`gaussian_q16`] returns for `1.0`).
pub const Q16_ONE: i32 = 1 << 16;

/// The SplitMix64 finaliser.
#[inline]
pub const fn mix(x: u64) -> u64 {
    let x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    let x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    x ^ (x >> 31)
}

/// The `k`-th 64-bit word of the stream of `seed`:
/// `mix(seed + (k + 1) · GAMMA)`, all wrapping.
#[inline]
pub const fn word(seed: u64, k: u64) -> u64 {
    mix(seed.wrapping_add(k.wrapping_add(1).wrapping_mul(GAMMA)))
}

/// The sum of the four 16-bit lanes of `w` (at most `4 · 65535`).
#[inline]
const fn lane_sum(w: u64) -> u32 {
    (w & 0xFFFF) as u32
        + ((w >> 16) & 0xFFFF) as u32
        + ((w >> 32) & 0xFFFF) as u32
        + ((w >> 48) & 0xFFFF) as u32
}

/// Gaussian number `g` of `seed` in Q16.16: the twelve 16-bit lanes of words
/// `3g, 3g+1, 3g+2`, summed, minus [`IRWIN_HALL_OFFSET`].
///
/// The result lies in `[−393210, 393210]`; `value = n / 65536` is exact in
/// `f32` because `|n| < 2²⁴`.
#[inline]
pub const fn gaussian_q16(seed: u64, g: u64) -> i32 {
    let k = g.wrapping_mul(3);
    let sum = lane_sum(word(seed, k))
        + lane_sum(word(seed, k.wrapping_add(1)))
        + lane_sum(word(seed, k.wrapping_add(2)));
    // `sum` is at most 12 · 65535 = 786420, far inside `i32`.
    sum as i32 - IRWIN_HALL_OFFSET
}

/// Where the elements of the three latents sit in the Gaussian stream of a
/// seed (`docs/SAMPLER.md`, "Latent layout").
///
/// | latent | shape | Gaussian index of element |
/// |---|---|---|
/// | `z_s` | `[d_z]` | `i` |
/// | `z_B` | `[J, d_h]` | `d_z + j·d_h + i` |
/// | `z_A` | `[J, d_h]` | `d_z + J·d_h + j·d_h + i` |
///
/// The indices do not depend on the task, so the `z_A` of a seed is the same
/// in generation, retargeting and adaptation.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct LatentLayout {
    /// `J`, joints of one character.
    pub joints: u32,
    /// `d_h`, the G-GRU hidden width per joint.
    pub hidden: u32,
    /// `d_z`, the skeleton-latent width.
    pub skeleton_latent: u32,
}

impl LatentLayout {
    /// A layout for `J = joints`, `d_h = hidden`, `d_z = skeleton_latent`.
    pub const fn new(joints: u32, hidden: u32, skeleton_latent: u32) -> Self {
        Self {
            joints,
            hidden,
            skeleton_latent,
        }
    }

    /// Elements of `z_s` (`d_z`).
    pub const fn z_s_len(&self) -> u64 {
        self.skeleton_latent as u64
    }

    /// Elements of `z_B` or of `z_A` (`J · d_h`).
    pub const fn z_joint_len(&self) -> u64 {
        self.joints as u64 * self.hidden as u64
    }

    /// Gaussian numbers one seed spends on all three latents
    /// (`d_z + 2 · J · d_h`).
    pub const fn total(&self) -> u64 {
        self.z_s_len() + 2 * self.z_joint_len()
    }

    /// Gaussian index of `z_s[i]`.
    pub const fn z_s_index(&self, i: u32) -> u64 {
        i as u64
    }

    /// Gaussian index of `z_B[j][i]` (joint `j`, channel `i`).
    pub const fn z_b_index(&self, j: u32, i: u32) -> u64 {
        self.z_s_len() + j as u64 * self.hidden as u64 + i as u64
    }

    /// Gaussian index of `z_A[j][i]` (joint `j`, channel `i`).
    pub const fn z_a_index(&self, j: u32, i: u32) -> u64 {
        self.z_s_len() + self.z_joint_len() + j as u64 * self.hidden as u64 + i as u64
    }

    /// `z_s[i]` of `seed` in Q16.16.
    pub const fn z_s_q16(&self, seed: u64, i: u32) -> i32 {
        gaussian_q16(seed, self.z_s_index(i))
    }

    /// `z_B[j][i]` of `seed` in Q16.16.
    pub const fn z_b_q16(&self, seed: u64, j: u32, i: u32) -> i32 {
        gaussian_q16(seed, self.z_b_index(j, i))
    }

    /// `z_A[j][i]` of `seed` in Q16.16.
    pub const fn z_a_q16(&self, seed: u64, j: u32, i: u32) -> i32 {
        gaussian_q16(seed, self.z_a_index(j, i))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splitmix64_test_vectors() {
        assert_eq!(word(0, 0), 0xE220_A839_7B1D_CDAF);
        assert_eq!(word(0, 1), 0x6E78_9E6A_A1B9_65F4);
        assert_eq!(word(0, 2), 0x06C4_5D18_8009_454F);
    }

    #[test]
    fn word_is_random_access_splitmix64() {
        // Sequential SplitMix64: state += GAMMA, then mix(state).
        let mut state: u64 = 42;
        for k in 0..64 {
            state = state.wrapping_add(GAMMA);
            assert_eq!(word(42, k), mix(state), "k = {k}");
        }
    }

    #[test]
    fn first_gaussians_by_hand() {
        // Lanes of words 0, 1, 2 of seed 0, summed by hand from the vectors above.
        let lanes: [u64; 3] = [
            0xE220_A839_7B1D_CDAF,
            0x6E78_9E6A_A1B9_65F4,
            0x06C4_5D18_8009_454F,
        ];
        let mut sum: i64 = 0;
        for w in lanes {
            for s in [0, 16, 32, 48] {
                sum += ((w >> s) & 0xFFFF) as i64;
            }
        }
        assert_eq!(gaussian_q16(0, 0) as i64, sum - 393_210);
    }

    #[test]
    fn gaussian_snapshot() {
        // Pinned so a change to the sampler shows up in review (computed
        // independently in Python from docs/SAMPLER.md); the reference's own
        // numbers are checked through the seeded trace cases.
        let seed0: [i32; 4] = core::array::from_fn(|g| gaussian_q16(0, g as u64));
        let seed42: [i32; 4] = core::array::from_fn(|g| gaussian_q16(42, g as u64));
        assert_eq!(seed0, SEED0_FIRST);
        assert_eq!(seed42, SEED42_FIRST);
    }

    const SEED0_FIRST: [i32; 4] = [4334, 6806, -71043, -17003];
    const SEED42_FIRST: [i32; 4] = [-24808, -66029, -83117, -70483];

    #[test]
    fn gaussian_is_bounded_and_const() {
        const G: i32 = gaussian_q16(7, 3);
        assert_eq!(G, gaussian_q16(7, 3));
        for g in 0..10_000 {
            let n = gaussian_q16(123, g);
            assert!(n.abs() <= GAUSSIAN_Q16_MAX);
        }
    }

    #[test]
    fn gaussian_moments() {
        // Irwin–Hall(12): mean 0, variance ≈ 1, excess kurtosis −0.1.
        const N: u64 = 100_000;
        let (mut s1, mut s2, mut s4) = (0.0f64, 0.0f64, 0.0f64);
        for g in 0..N {
            let x = gaussian_q16(2024, g) as f64 / 65536.0;
            s1 += x;
            s2 += x * x;
            s4 += x * x * x * x;
        }
        let n = N as f64;
        let mean = s1 / n;
        let var = s2 / n - mean * mean;
        let kurt = s4 / n / (var * var);
        // Standard errors: mean 1/√N ≈ 0.0032, variance √(2/N) ≈ 0.0045.
        assert!(mean.abs() < 0.02, "mean {mean}");
        assert!((var - 1.0).abs() < 0.03, "variance {var}");
        assert!((kurt - 2.9).abs() < 0.1, "kurtosis {kurt}");
    }

    #[test]
    fn latent_layout_indices() {
        let l = LatentLayout::new(25, 256, 64);
        assert_eq!(l.z_s_index(0), 0);
        assert_eq!(l.z_s_index(63), 63);
        assert_eq!(l.z_b_index(0, 0), 64);
        assert_eq!(l.z_b_index(1, 0), 64 + 256);
        assert_eq!(l.z_b_index(24, 255), 64 + 25 * 256 - 1);
        assert_eq!(l.z_a_index(0, 0), 64 + 25 * 256);
        assert_eq!(l.z_a_index(24, 255), l.total() - 1);
        assert_eq!(l.z_a_q16(7, 3, 5), gaussian_q16(7, l.z_a_index(3, 5)));
    }
}
