//! B's bone scales `B_s` as the command line builds and checks them.
//!
//! `B_s` has one entry per bone, `[J − 1]`, bone `k` joining `parents[k+1]`
//! to joint `k+1` (MODEL.md §5). Some bones have zero length: the joint sits
//! on its parent (in the 25-joint CMU skeleton: `Hips→LHipJoint`,
//! `Hips→RHipJoint`, `Hips→LowerBack`, `Spine1→Neck`, `Spine1→LeftShoulder`,
//! `Spine1→RightShoulder`). A scale changes no length there, but it is still
//! the G-GRU1 input of the joint at the bone's end, so it must be what the
//! model was trained with: its [`ZeroBoneRule`] (`config.json`'s
//! `zero_bone_scale`, carried in the blob; `one` when absent, as for every
//! model trained before the rule existed). So, everywhere a uniform scale is
//! turned into `B_s` (`interaug run --scale`, `interaug float --scale`,
//! `interaug demo`, `interaug augment`):
//!
//! | bone | [`TemplateBones::uniform`]`(x)` | a given `B_s` ([`TemplateBones::check`]) |
//! |---|---|---|
//! | length ≥ [`ZERO_BONE`] in B's template at frame 0 | `x` | any scale |
//! | shorter (zero-length), rule `one` | 1 | must be 1 (within [`ONE_TOLERANCE`]), else [`Error::ZeroLengthBones`] |
//! | shorter (zero-length), rule `parent` | the parent joint's scale (`x`; 1 under the root) | must be the parent joint's scale (within [`ONE_TOLERANCE`]), else [`Error::ZeroLengthBones`] |
//!
//! and the "asked" scale the demo and `run` report is the mean over the
//! bones with length ([`TemplateBones::asked`]), which for a uniform `x` is
//! `x` itself. A joint's scale is the scale of the bone that ends at it
//! (`s_j = B_s[j−1]`, `s_0 = 1`), so under `parent` a bone changed on its
//! own also changes the zero-length bones below its joint
//! ([`TemplateBones::fill`]).

pub use crate::metrics::ZERO_BONE;

use interaug_runtime::format;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::files::{Config, Template};
use crate::metrics;
use crate::tensor::Clip;

/// How far from its rule's value a zero-length bone's scale may be in a
/// given `B_s` (rounding of a file written in another precision).
pub const ONE_TOLERANCE: f32 = 1e-6;

/// What `B_s` holds on a zero-length bone, as the model was trained
/// (`reference/interaug_ref/dataset.py`, `ZERO_BONE_RULES`; MODEL.md is
/// silent). In `config.json` as `"zero_bone_scale": "one"` or `"parent"`,
/// in the blob as [`format::ZERO_BONE_ONE`] or [`format::ZERO_BONE_PARENT`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ZeroBoneRule {
    /// Scale 1.
    #[default]
    One,
    /// The scale of the bone's parent joint, `s_parent(j)` (1 under the
    /// root): the joint at the bone's end, which sits on its parent, then
    /// gets the parent's G-GRU1 input.
    Parent,
}

impl ZeroBoneRule {
    /// The rule of a blob's [`format::ConfigRecord::zero_bone_scale`]
    /// (validated by the runtime: one of the two constants).
    pub fn from_blob(v: u8) -> Self {
        if v == format::ZERO_BONE_PARENT {
            Self::Parent
        } else {
            Self::One
        }
    }

    /// The blob's byte.
    pub fn to_blob(self) -> u8 {
        match self {
            Self::One => format::ZERO_BONE_ONE,
            Self::Parent => format::ZERO_BONE_PARENT,
        }
    }

    /// `one` or `parent`, as in `config.json`.
    pub fn name(self) -> &'static str {
        match self {
            Self::One => "one",
            Self::Parent => "parent",
        }
    }

    /// What the model was trained with there, for messages.
    pub fn describe(self) -> &'static str {
        match self {
            Self::One => "scale 1",
            Self::Parent => "the parent joint's scale",
        }
    }
}

/// B's bones in one template: their lengths at frame 0 and how to name them.
#[derive(Clone, Debug, PartialEq)]
pub struct TemplateBones {
    template: String,
    lengths: Vec<f64>,
    /// `(parent, child)` per bone.
    joints: Vec<(usize, usize)>,
    names: Vec<String>,
    rule: ZeroBoneRule,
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
            config.zero_bone_scale,
        )
    }

    /// The bones of B in frame 0 of `q_b` under `parents`, for a model
    /// trained on `rule`; `names` (one per joint, or empty to name joints by
    /// index) only for messages.
    pub fn new(
        template: &str,
        q_b: &Clip,
        parents: &[i64],
        names: &[String],
        rule: ZeroBoneRule,
    ) -> Result<Self> {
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
            rule,
        })
    }

    /// The model's zero-length bone rule.
    pub fn rule(&self) -> ZeroBoneRule {
        self.rule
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

    /// The scale the rule gives zero-length bone `k` in `b_s` (its parent
    /// joint's scale is `b_s`' entry of the bone ending there, or 1 at the
    /// root).
    fn rule_value(&self, k: usize, b_s: &[f32]) -> f32 {
        match self.rule {
            ZeroBoneRule::One => 1.0,
            ZeroBoneRule::Parent => match self.joints.get(k) {
                Some(&(p, _)) if p > 0 => b_s.get(p - 1).copied().unwrap_or(1.0),
                _ => 1.0,
            },
        }
    }

    /// Sets every zero-length bone of `b_s` by the rule, in bone order (a
    /// parent's bone comes before its children's, so a chain of zero-length
    /// bones inherits down the chain).
    pub fn fill(&self, b_s: &mut [f32]) {
        for k in 0..self.len().min(b_s.len()) {
            if self.is_zero(k) {
                b_s[k] = self.rule_value(k, b_s);
            }
        }
    }

    /// The `B_s` of a uniform scale `x`: `x` on every bone with length, the
    /// rule's value on the zero-length ones (1, or `x` below a joint other
    /// than the root under `parent`).
    pub fn uniform(&self, x: f32) -> Vec<f32> {
        let mut b_s = vec![x; self.len()];
        self.fill(&mut b_s);
        b_s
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
    /// values, every zero-length bone at its rule's value within
    /// [`ONE_TOLERANCE`].
    pub fn check(&self, b_s: &[f32], input: &str) -> Result<()> {
        if b_s.len() != self.len() {
            return Err(Error::BadInput {
                what: "b_s",
                expected: format!("{} bone scales", self.len()),
                found: format!("{} values in {input}", b_s.len()),
            });
        }
        let bad: Vec<String> = self
            .zero_length()
            .into_iter()
            .filter_map(|k| {
                let want = self.rule_value(k, b_s);
                // NaN is never within the tolerance
                let ok = (b_s[k] - want).abs() <= ONE_TOLERANCE;
                (!ok).then(|| format!("{} = {} (not {want})", self.name(k), b_s[k]))
            })
            .collect();
        if bad.is_empty() {
            Ok(())
        } else {
            Err(Error::ZeroLengthBones {
                input: input.to_owned(),
                template: self.template.clone(),
                trained: self.rule.describe(),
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
        TemplateBones::new("t", &q, &[-1, 0, 1], &names, ZeroBoneRule::One).unwrap()
    }

    /// Root, a spine 1 m above it, a joint on the spine (zero-length bone
    /// 1) and a head 0.5 m above that, under `rule`.
    fn chain(rule: ZeroBoneRule) -> TemplateBones {
        let q = Clip::from_vec(
            1,
            4,
            vec![0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.5, 0.0],
        )
        .unwrap();
        let names = ["Hips", "Spine", "Neck", "Head"].map(String::from);
        TemplateBones::new("t", &q, &[-1, 0, 1, 2], &names, rule).unwrap()
    }

    #[test]
    fn the_parent_rule_gives_a_zero_length_bone_its_parent_joints_scale() {
        let b = chain(ZeroBoneRule::Parent);
        assert_eq!(b.zero_length(), vec![1]);
        assert_eq!(b.uniform(1.2), vec![1.2, 1.2, 1.2]);
        assert_eq!(chain(ZeroBoneRule::One).uniform(1.2), vec![1.2, 1.0, 1.2]);
        // A zero-length bone on the root takes the root's 1.
        let r = TemplateBones::new(
            "t",
            &Clip::from_vec(
                1,
                3,
                vec![0.0; 6].into_iter().chain([0.0, 1.0, 0.0]).collect(),
            )
            .unwrap(),
            &[-1, 0, 1],
            &[],
            ZeroBoneRule::Parent,
        )
        .unwrap();
        assert_eq!(r.uniform(0.8), vec![1.0, 0.8]);
        // One bone changed: the zero-length bone below its joint follows.
        let mut v = vec![0.9, 1.0, 1.0];
        b.fill(&mut v);
        assert_eq!(v, vec![0.9, 0.9, 1.0]);
        assert!(b.check(&[0.9, 0.9, 1.3], "f").is_ok());
        let e = b.check(&[0.9, 1.0, 1.3], "scales.safetensors").unwrap_err();
        let msg = e.to_string();
        for needle in [
            "scales.safetensors",
            "bone 1 (Spine→Neck) = 1 (not 0.9)",
            "the parent joint's scale",
        ] {
            assert!(msg.contains(needle), "{msg:?} lacks {needle:?}");
        }
        assert!(b.check(&[0.9, f32::NAN, 1.0], "f").is_err());
    }

    #[test]
    fn rules_read_from_config_json_and_the_blob() {
        let r: ZeroBoneRule = serde_json::from_str("\"parent\"").unwrap();
        assert_eq!(r, ZeroBoneRule::Parent);
        assert!(serde_json::from_str::<ZeroBoneRule>("\"half\"").is_err());
        for r in [ZeroBoneRule::One, ZeroBoneRule::Parent] {
            assert_eq!(ZeroBoneRule::from_blob(r.to_blob()), r);
        }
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
        for needle in [
            "scales.safetensors",
            "bone 0 (Hips→LowerBack) = 1.5 (not 1)",
            "`t`",
            "scale 1",
        ] {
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
