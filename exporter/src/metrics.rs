//! The paper's metrics (MODEL.md §7, paper §5.1), used to judge how far one
//! motion is from another (e.g. the quantized runtime from the float path).
//!
//! All three are in metres and computed in `f64`:
//!
//! - [`e_r`]: mean per-joint position error between two motions.
//! - [`e_b`]: mean absolute bone-length error against target lengths.
//! - [`jpd`]: mean error of the contact-pair distances (A's joint to B's
//!   joint) between two interactions.

use crate::error::{Error, Result};
use crate::tensor::Clip;

/// Template bones shorter than this (metres) count as zero-length and are
/// skipped by [`e_b`]: their relative scale is meaningless.
pub const ZERO_BONE: f64 = 1e-6;

fn distance(p: [f32; 3], q: [f32; 3]) -> f64 {
    let d: f64 = p
        .iter()
        .zip(&q)
        .map(|(&a, &b)| {
            let d = f64::from(a) - f64::from(b);
            d * d
        })
        .sum();
    d.sqrt()
}

fn same_shape(what: &'static str, a: &Clip, b: &Clip) -> Result<()> {
    if a.shape() == b.shape() {
        Ok(())
    } else {
        Err(Error::BadInput {
            what,
            expected: format!("shape {:?}", a.shape()),
            found: format!("shape {:?}", b.shape()),
        })
    }
}

/// The bones of a skeleton as `(parent, child)` pairs, bone `j − 1` joining
/// `parents[j]` to `j`. Fails unless `parents[0] = −1` and
/// `0 ≤ parents[j] < j`.
pub fn bones(parents: &[i64]) -> Result<Vec<(usize, usize)>> {
    let bad = |j: usize, p: i64| Error::BadInput {
        what: "parents",
        expected: format!(
            "parents[{j}] in {}",
            if j == 0 {
                "{-1}".into()
            } else {
                format!("0..{j}")
            }
        ),
        found: p.to_string(),
    };
    let mut out = Vec::with_capacity(parents.len().saturating_sub(1));
    for (j, &p) in parents.iter().enumerate() {
        if j == 0 {
            if p != -1 {
                return Err(bad(0, p));
            }
            continue;
        }
        match usize::try_from(p) {
            Ok(parent) if parent < j => out.push((parent, j)),
            _ => return Err(bad(j, p)),
        }
    }
    Ok(out)
}

/// The bone lengths `[J − 1]` of frame `t` of `clip`.
pub fn bone_lengths(clip: &Clip, t: usize, parents: &[i64]) -> Result<Vec<f64>> {
    if parents.len() != clip.joints() {
        return Err(Error::BadInput {
            what: "parents",
            expected: format!("{} entries", clip.joints()),
            found: format!("{} entries", parents.len()),
        });
    }
    if t >= clip.frames() {
        return Err(Error::BadInput {
            what: "frame index",
            expected: format!("< {}", clip.frames()),
            found: t.to_string(),
        });
    }
    Ok(bones(parents)?
        .into_iter()
        .map(|(p, j)| distance(clip.position(t, p), clip.position(t, j)))
        .collect())
}

/// `E_r`: the mean over frames and joints of `‖a − b‖₂`.
pub fn e_r(a: &Clip, b: &Clip) -> Result<f64> {
    same_shape("E_r motions", a, b)?;
    let n = a.frames() * a.joints();
    if n == 0 {
        return Ok(0.0);
    }
    let mut sum = 0.0;
    for t in 0..a.frames() {
        for j in 0..a.joints() {
            sum += distance(a.position(t, j), b.position(t, j));
        }
    }
    Ok(sum / n as f64)
}

/// `E_b`: the mean over frames and bones of `|len(motion) − target|`, with
/// `target = template_length · b_s` per bone.
///
/// `template_lengths` are the scale-1 lengths (e.g. [`bone_lengths`] of a
/// template's first frame) and `b_s` the bone scales, both `[J − 1]`. Bones
/// whose template length is below [`ZERO_BONE`] are skipped.
pub fn e_b(motion: &Clip, parents: &[i64], template_lengths: &[f64], b_s: &[f32]) -> Result<f64> {
    let bones = bones(parents)?;
    for (what, len) in [
        ("template_lengths", template_lengths.len()),
        ("b_s", b_s.len()),
    ] {
        if len != bones.len() {
            return Err(Error::BadInput {
                what,
                expected: format!("{} bones", bones.len()),
                found: format!("{len} values"),
            });
        }
    }
    if parents.len() != motion.joints() {
        return Err(Error::BadInput {
            what: "parents",
            expected: format!("{} entries", motion.joints()),
            found: format!("{} entries", parents.len()),
        });
    }
    let mut sum = 0.0;
    let mut count = 0usize;
    for t in 0..motion.frames() {
        for (b, &(p, j)) in bones.iter().enumerate() {
            if template_lengths[b] < ZERO_BONE {
                continue;
            }
            let target = template_lengths[b] * f64::from(b_s[b]);
            let len = distance(motion.position(t, p), motion.position(t, j));
            sum += (len - target).abs();
            count += 1;
        }
    }
    Ok(if count == 0 { 0.0 } else { sum / count as f64 })
}

/// `JPD`: the mean over frames and contact pairs `(a, b)` of
/// `| ‖A₁[a] − B₁[b]‖ − ‖A₂[a] − B₂[b]‖ |`, comparing interaction 1
/// (`a1`, `b1`) with interaction 2 (`a2`, `b2`).
pub fn jpd(a1: &Clip, b1: &Clip, a2: &Clip, b2: &Clip, pairs: &[[usize; 2]]) -> Result<f64> {
    same_shape("JPD: B of interaction 1", a1, b1)?;
    same_shape("JPD: A of interaction 2", a1, a2)?;
    same_shape("JPD: B of interaction 2", a1, b2)?;
    if let Some(&[a, b]) = pairs
        .iter()
        .find(|&&[a, b]| a >= a1.joints() || b >= a1.joints())
    {
        return Err(Error::BadInput {
            what: "JPD contact pair",
            expected: format!("joints in 0..{}", a1.joints()),
            found: format!("[{a}, {b}]"),
        });
    }
    let n = a1.frames() * pairs.len();
    if n == 0 {
        return Ok(0.0);
    }
    let mut sum = 0.0;
    for t in 0..a1.frames() {
        for &[a, b] in pairs {
            let d1 = distance(a1.position(t, a), b1.position(t, b));
            let d2 = distance(a2.position(t, a), b2.position(t, b));
            sum += (d1 - d2).abs();
        }
    }
    Ok(sum / n as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn clip(frames: usize, joints: usize, f: impl Fn(usize, usize) -> [f32; 3]) -> Clip {
        let mut data = Vec::new();
        for t in 0..frames {
            for j in 0..joints {
                data.extend_from_slice(&f(t, j));
            }
        }
        Clip::from_vec(frames, joints, data).unwrap()
    }

    #[test]
    fn e_r_by_hand() {
        let a = clip(2, 2, |_, _| [0.0, 0.0, 0.0]);
        let b = clip(2, 2, |t, j| {
            if t == 0 && j == 1 {
                [3.0, 4.0, 0.0]
            } else {
                [0.0; 3]
            }
        });
        assert_eq!(e_r(&a, &b).unwrap(), 5.0 / 4.0);
        assert_eq!(e_r(&a, &a).unwrap(), 0.0);
        assert!(e_r(&a, &clip(3, 2, |_, _| [0.0; 3])).is_err());
    }

    #[test]
    fn e_b_skips_zero_bones() {
        // A chain 0 → 1 → 2 where bone 1→2 has zero length in the template.
        let parents = [-1, 0, 1];
        let template = clip(1, 3, |_, j| [0.0, if j == 0 { 0.0 } else { 1.0 }, 0.0]);
        let lengths = bone_lengths(&template, 0, &parents).unwrap();
        assert_eq!(lengths, vec![1.0, 0.0]);
        // Motion has the first bone at 1.5 m, target 1.25 → error 0.25.
        let motion = clip(2, 3, |_, j| [0.0, [0.0, 1.5, 3.0][j], 0.0]);
        let e = e_b(&motion, &parents, &lengths, &[1.25, 2.0]).unwrap();
        assert!((e - 0.25).abs() < 1e-12, "{e}");
    }

    #[test]
    fn jpd_by_hand() {
        let a1 = clip(1, 2, |_, j| [j as f32, 0.0, 0.0]);
        let b1 = clip(1, 2, |_, _| [0.0, 0.0, 0.0]);
        let b2 = clip(1, 2, |_, _| [0.0, 2.0, 0.0]);
        // Pair (1, 0): d1 = 1, d2 = √5.
        let e = jpd(&a1, &b1, &a1, &b2, &[[1, 0]]).unwrap();
        assert!((e - (5f64.sqrt() - 1.0)).abs() < 1e-12);
        assert!(jpd(&a1, &b1, &a1, &b2, &[[2, 0]]).is_err());
    }

    #[test]
    fn bad_parents_are_errors() {
        assert!(bones(&[0, 0]).is_err());
        assert!(bones(&[-1, 1]).is_err());
        assert!(bones(&[-1, -1]).is_err());
        assert_eq!(bones(&[-1, 0, 0]).unwrap(), vec![(0, 1), (0, 2)]);
    }
}
