//! B's bone scales `B_s` as the command line builds and checks them.
//!
//! `B_s` has one entry per bone, `[J − 1]`, bone `k` joining `parents[k+1]`
//! to joint `k+1` (MODEL.md §5). Some bones have zero length: the joint sits
//! on its parent (in the 25-joint CMU skeleton: `Hips→LHipJoint`,
//! `Hips→RHipJoint`, `Hips→LowerBack`, `Spine1→Neck`, `Spine1→LeftShoulder`,
//! `Spine1→RightShoulder`). A scale means nothing there, and training keeps
//! it at 1 in every variation (the reference's augmentation and every trace
//! case do). So, everywhere a uniform scale is turned into `B_s`
//! (`interaug run --scale`, `interaug float --scale`, `interaug demo`):
//!
//! | bone | [`TemplateBones::uniform`]`(x)` | a given `B_s` ([`TemplateBones::check`]) |
//! |---|---|---|
//! | length ≥ [`ZERO_BONE`] in B's template at frame 0 | `x` | any scale |
//! | shorter (zero-length) | 1 | must be 1 (within [`ONE_TOLERANCE`]), else [`Error::ZeroLengthBones`] |
//!
//! and the "asked" scale the demo and `run` report is the mean over the
//! bones with length ([`TemplateBones::asked`]), which for a uniform `x` is
//! `x` itself.

pub use crate::metrics::ZERO_BONE;

use crate::error::{Error, Result};
use crate::files::{Config, Template};
use crate::metrics;
use crate::tensor::Clip;

/// How far from 1 a zero-length bone's scale may be in a given `B_s`
/// (rounding of a file written in another precision).
pub const ONE_TOLERANCE: f32 = 1e-6;

/// B's bones in one template: their lengths at frame 0 and how to name them.
#[derive(Clone, Debug, PartialEq)]
pub struct TemplateBones {
    template: String,
    lengths: Vec<f64>,
    /// `(parent, child)` per bone.
    joints: Vec<(usize, usize)>,
    names: Vec<String>,
}

impl TemplateBones {
    /// The bones of B in `template` of a model folder (joint names from the
    /// config).
    pub fn of_template(template: &Template, config: &Config) -> Result<Self> {
        Self::new(
            &template.name,
            &template.q_b,
            &config.parents,
            &config.joint_names,
        )
    }

    /// The bones of B in frame 0 of `q_b` under `parents`; `names` (one per
    /// joint, or empty to name joints by index) only for messages.
    pub fn new(template: &str, q_b: &Clip, parents: &[i64], names: &[String]) -> Result<Self> {
        let lengths = metrics::bone_lengths(q_b, 0, parents)?;
        let joints = metrics::bones(parents)?;
        let names = if names.len() == parents.len() {
            names.to_vec()
        } else {
            (0..parents.len()).map(|j| format!("joint {j}")).collect()
        };
        Ok(Self {
            template: template.to_owned(),
            lengths,
            joints,
            names,
        })
    }

    /// `J − 1`.
    pub fn len(&self) -> usize {
        self.lengths.len()
    }

    /// Whether the skeleton has no bones (one joint).
    pub fn is_empty(&self) -> bool {
        self.lengths.is_empty()
    }

    /// The template lengths at frame 0 (metres), `[J − 1]`.
    pub fn lengths(&self) -> &[f64] {
        &self.lengths
    }

    /// Whether bone `k` has zero length (shorter than [`ZERO_BONE`]).
    pub fn is_zero(&self, k: usize) -> bool {
        self.lengths.get(k).is_some_and(|&l| l < ZERO_BONE)
    }

    /// The zero-length bones, in order.
    pub fn zero_length(&self) -> Vec<usize> {
        (0..self.len()).filter(|&k| self.is_zero(k)).collect()
    }

    /// `bone 10 (Hips→LowerBack)`.
    pub fn name(&self, k: usize) -> String {
        match self.joints.get(k) {
            Some(&(p, j)) => {
                let name = |i: usize| self.names.get(i).map_or("?", String::as_str);
                format!("bone {k} ({}→{})", name(p), name(j))
            }
            None => format!("bone {k}"),
        }
    }

    /// The `B_s` of a uniform scale `x`: `x` on every bone with length, 1 on
    /// the zero-length ones.
    pub fn uniform(&self, x: f32) -> Vec<f32> {
        (0..self.len())
            .map(|k| if self.is_zero(k) { 1.0 } else { x })
            .collect()
    }

    /// The mean of `b_s` over the bones with length (1 when there are none):
    /// the scale asked for.
    pub fn asked(&self, b_s: &[f32]) -> f64 {
        let v: Vec<f64> = b_s
            .iter()
            .enumerate()
            .filter(|&(k, _)| k < self.len() && !self.is_zero(k))
            .map(|(_, &s)| f64::from(s))
            .collect();
        if v.is_empty() {
            1.0
        } else {
            v.iter().sum::<f64>() / v.len() as f64
        }
    }

    /// Checks a given `b_s` (from `input`, named in the error): `J − 1`
    /// values, every zero-length bone at 1 within [`ONE_TOLERANCE`].
    pub fn check(&self, b_s: &[f32], input: &str) -> Result<()> {
        if b_s.len() != self.len() {
            return Err(Error::BadInput {
                what: "b_s",
                expected: format!("{} bone scales", self.len()),
                found: format!("{} values in {input}", b_s.len()),
            });
        }
        let at_one = |v: f32| (v - 1.0).abs() <= ONE_TOLERANCE;
        let bad: Vec<String> = self
            .zero_length()
            .into_iter()
            .filter(|&k| !at_one(b_s[k]))
            .map(|k| format!("{} = {}", self.name(k), b_s[k]))
            .collect();
        if bad.is_empty() {
            Ok(())
        } else {
            Err(Error::ZeroLengthBones {
                input: input.to_owned(),
                template: self.template.clone(),
                bones: bad.join(", "),
            })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Root, a joint on the root (zero-length bone 0), one 1 m above it.
    fn bones() -> TemplateBones {
        let q = Clip::from_vec(1, 3, vec![0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0]).unwrap();
        let names = ["Hips", "LowerBack", "Spine"].map(String::from);
        TemplateBones::new("t", &q, &[-1, 0, 1], &names).unwrap()
    }

    #[test]
    fn uniform_keeps_zero_length_bones_at_one() {
        let b = bones();
        assert_eq!(b.zero_length(), vec![0]);
        assert_eq!(b.uniform(1.2), vec![1.0, 1.2]);
        assert!((b.asked(&b.uniform(1.2)) - 1.2).abs() < 1e-6);
        assert!((b.asked(&[3.0, 0.8]) - 0.8).abs() < 1e-6);
    }

    #[test]
    fn a_zero_length_bone_off_one_is_named() {
        let b = bones();
        assert!(b.check(&[1.0, 0.7], "f").is_ok());
        let e = b.check(&[1.5, 0.7], "scales.safetensors").unwrap_err();
        let msg = e.to_string();
        assert!(matches!(e, Error::ZeroLengthBones { .. }), "{e:?}");
        for needle in ["scales.safetensors", "bone 0 (Hips→LowerBack) = 1.5", "`t`"] {
            assert!(msg.contains(needle), "{msg:?} lacks {needle:?}");
        }
        assert!(!msg.contains("bone 1"), "{msg}");
        assert!(matches!(
            b.check(&[1.0], "f"),
            Err(Error::BadInput { what: "b_s", .. })
        ));
        assert!(b.check(&[f32::NAN, 1.0], "f").is_err());
    }
}
