//! The `f32` float path of MODEL.md: the reference semantics in Rust.
//!
//! [`FloatModel`] prepares a model's [`Weights`] once (transposed, gate
//! weights packed, BatchNorm folded into per-channel affine maps) and runs
//! the three tasks of MODEL.md §5:
//!
//! | task | given | runs |
//! |---|---|---|
//! | [`FloatModel::generate`] | latents (`z_s`, `z_B`, `z_A`) | MLP2 → G-GRU1 → ST-GCN3 → G-GRU2 |
//! | [`FloatModel::retarget`] | `B_s` + `z_B`, `z_A` | G-GRU1 → ST-GCN3 → G-GRU2 |
//! | [`FloatModel::adapt`] | `q'_B` + `z_A` | ST-GCN3 → G-GRU2 |
//!
//! G-GRU1 rolls out B on the template's `q_b` with the per-joint scale
//! `s` (`s_0 = 1`, `s_j = B_s[j−1]`) as its condition; G-GRU2 rolls out A on
//! the template's `q_a` with `c_B` as its condition.
//!
//! The numeric contract (f64 accumulation, one rounding per layer output) is
//! in [`kernels`]; against the PyTorch reference in `f32` the outputs agree
//! to about `1e-6`.

pub mod kernels;

mod ggru;
mod stgcn;

use serde::Deserialize;

pub use ggru::RolloutTrace;

use crate::error::{Error, Result};
use crate::files::config::Config;
use crate::files::templates::Template;
use crate::files::weights::Weights;
use crate::tensor::{Clip, Matrix};
use ggru::Cell;
use kernels::{relu, Dense};
use stgcn::Encoder;

/// The three tasks of MODEL.md §5.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Task {
    /// From latents: MLP2 → G-GRU1 → ST-GCN3 → G-GRU2.
    Generate,
    /// From bone scales `B_s`: G-GRU1 → ST-GCN3 → G-GRU2.
    Retarget,
    /// From a keyframed B motion: ST-GCN3 → G-GRU2.
    Adapt,
}

impl Task {
    /// The lowercase name used in the traces and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Task::Generate => "generate",
            Task::Retarget => "retarget",
            Task::Adapt => "adapt",
        }
    }
}

/// The three latents of a model (MODEL.md §5).
#[derive(Clone, Debug, PartialEq)]
pub struct Latents {
    /// `z_s`, `[d_z]`.
    pub z_s: Vec<f32>,
    /// `z_B`, `[J, d_h]`: `H⁰` of G-GRU1.
    pub z_b: Matrix,
    /// `z_A`, `[J, d_h]`: `H⁰` of G-GRU2.
    pub z_a: Matrix,
}

impl Latents {
    /// All-zero latents: the prior's mean motion.
    pub fn zero(config: &Config) -> Self {
        Self {
            z_s: vec![0.0; config.skeleton_latent],
            z_b: Matrix::zeros(config.joints, config.hidden),
            z_a: Matrix::zeros(config.joints, config.hidden),
        }
    }

    /// The latents of `seed` under docs/SAMPLER.md: each element is the
    /// sampler's Q16.16 value divided by 65536 (exact in `f32`).
    pub fn seeded(seed: u64, config: &Config) -> Self {
        let layout = config.latent_layout();
        let value = |g: u64| seeded_value(seed, g);
        // Sizes fit in u32 (as in `seeded_z_s`).
        let idx = |v: usize| v as u32;
        Self {
            z_s: Self::seeded_z_s(seed, config),
            z_b: Matrix::from_fn(config.joints, config.hidden, |j, i| {
                value(layout.z_b_index(idx(j), idx(i)))
            }),
            z_a: Matrix::from_fn(config.joints, config.hidden, |j, i| {
                value(layout.z_a_index(idx(j), idx(i)))
            }),
        }
    }

    /// `z_s` of [`Latents::seeded`] alone (what MLP2 reads), without
    /// drawing `z_B` and `z_A`.
    pub fn seeded_z_s(seed: u64, config: &Config) -> Vec<f32> {
        let layout = config.latent_layout();
        // Sizes fit in u32 for any model that fits in memory (see
        // `Config::latent_layout`).
        (0..config.skeleton_latent)
            .map(|i| seeded_value(seed, layout.z_s_index(i as u32)))
            .collect()
    }
}

/// Element `g` of `seed`'s latents: the sampler's Q16.16 value divided by
/// 65536 (exact in `f32`).
fn seeded_value(seed: u64, g: u64) -> f32 {
    interaug_runtime::sampler::gaussian_q16(seed, g) as f32 / 65536.0
}

/// What a task produces.
#[derive(Clone, Debug, PartialEq)]
pub struct Output {
    /// `B_s`, `[J − 1]`: MLP2's output (generate) or the input (retarget);
    /// `None` for adapt.
    pub b_s: Option<Vec<f32>>,
    /// B's motion `[T, J, 3]` (G-GRU1's output, or the input for adapt).
    pub q_b: Clip,
    /// `c_B`, `[J, d_c]`.
    pub c_b: Matrix,
    /// A's motion `[T, J, 3]`.
    pub q_a: Clip,
    /// G-GRU1's first steps (`None` for adapt).
    pub ggru1: Option<RolloutTrace>,
    /// G-GRU2's first steps.
    pub ggru2: RolloutTrace,
}

/// A model ready to run in `f32`.
#[derive(Clone, Debug)]
pub struct FloatModel {
    joints: usize,
    hidden: usize,
    skeleton_latent: usize,
    condition: usize,
    mlp2: [Dense; 4],
    ggru1: Cell,
    ggru2: Cell,
    stgcn3: Encoder,
}

impl FloatModel {
    /// Prepares `weights`, which must have been loaded against `config`
    /// ([`Weights::load`] checks every shape).
    pub fn new(config: &Config, weights: &Weights) -> Self {
        let l = &weights.mlp2.layers;
        Self {
            joints: config.joints,
            hidden: config.hidden,
            skeleton_latent: config.skeleton_latent,
            condition: config.condition,
            mlp2: [
                Dense::new(&l[0]),
                Dense::new(&l[1]),
                Dense::new(&l[2]),
                Dense::new(&l[3]),
            ],
            ggru1: Cell::new(&weights.ggru1),
            ggru2: Cell::new(&weights.ggru2),
            stgcn3: Encoder::new(&weights.stgcn3, config.temporal_kernel),
        }
    }

    /// Generation: `B_s = MLP2(z_s)`, then as [`FloatModel::retarget`].
    pub fn generate(
        &self,
        template: &Template,
        latents: &Latents,
        trace_steps: usize,
    ) -> Result<Output> {
        self.check_latents(latents)?;
        let b_s = self.skeleton_prior(&latents.z_s)?;
        self.retarget(template, &b_s, latents, trace_steps)
    }

    /// Retargeting: G-GRU1 on B's template with bone scales `b_s` (`[J − 1]`)
    /// and `H⁰ = z_B`, then ST-GCN3 and G-GRU2 with `H⁰ = z_A`.
    pub fn retarget(
        &self,
        template: &Template,
        b_s: &[f32],
        latents: &Latents,
        trace_steps: usize,
    ) -> Result<Output> {
        self.check_template(template)?;
        self.check_latents(latents)?;
        let (q_b, ggru1) = self.rollout_b(template, b_s, &latents.z_b, trace_steps)?;
        let c_b = self.stgcn3.encode(&q_b);
        let (q_a, ggru2) = self.rollout_a(template, &c_b, &latents.z_a, trace_steps)?;
        Ok(Output {
            b_s: Some(b_s.to_vec()),
            q_b,
            c_b,
            q_a,
            ggru1: Some(ggru1),
            ggru2,
        })
    }

    /// Adaptation: ST-GCN3 on the given B motion `q_b` (`[T', J, 3]`,
    /// `T' ≥ 1`), then G-GRU2 on A's template with `H⁰ = z_A`.
    pub fn adapt(
        &self,
        template: &Template,
        q_b: &Clip,
        latents: &Latents,
        trace_steps: usize,
    ) -> Result<Output> {
        self.check_template(template)?;
        self.check_latents(latents)?;
        let c_b = self.condition(q_b)?;
        let (q_a, ggru2) = self.rollout_a(template, &c_b, &latents.z_a, trace_steps)?;
        Ok(Output {
            b_s: None,
            q_b: q_b.clone(),
            c_b,
            q_a,
            ggru1: None,
            ggru2,
        })
    }

    /// MLP2: `B_s = L4(relu(L3(relu(L2(relu(L1(z_s)))))))`, `[J − 1]`.
    pub fn skeleton_prior(&self, z_s: &[f32]) -> Result<Vec<f32>> {
        expect_len("z_s", z_s.len(), self.skeleton_latent)?;
        let mut x = Matrix::from_vec(1, z_s.len(), z_s.to_vec())?;
        for (i, layer) in self.mlp2.iter().enumerate() {
            x = layer.apply(&x);
            if i < 3 {
                relu(&mut x);
            }
        }
        Ok(x.into_vec())
    }

    /// ST-GCN3: `c_B`, `[J, d_c]`, of a B motion `[T', J, 3]`, `T' ≥ 1`.
    pub fn condition(&self, q_b: &Clip) -> Result<Matrix> {
        expect_len("q_b joints", q_b.joints(), self.joints)?;
        if q_b.frames() == 0 {
            return Err(Error::BadInput {
                what: "q_b frames",
                expected: "at least 1".into(),
                found: "0".into(),
            });
        }
        Ok(self.stgcn3.encode(q_b))
    }

    /// G-GRU1's rollout: B's motion for bone scales `b_s` and `H⁰ = z_b`.
    pub fn rollout_b(
        &self,
        template: &Template,
        b_s: &[f32],
        z_b: &Matrix,
        trace_steps: usize,
    ) -> Result<(Clip, RolloutTrace)> {
        self.check_template(template)?;
        expect_len("b_s", b_s.len(), self.joints.saturating_sub(1))?;
        expect_shape("z_b", z_b.shape(), [self.joints, self.hidden])?;
        // s_0 = 1 (the root has no bone), s_j = B_s[j − 1].
        let s = Matrix::from_fn(self.joints, 1, |j, _| if j == 0 { 1.0 } else { b_s[j - 1] });
        Ok(self.ggru1.rollout(&s, &template.q_b, z_b, trace_steps))
    }

    /// G-GRU2's rollout: A's motion for the condition `c_b` and `H⁰ = z_a`.
    pub fn rollout_a(
        &self,
        template: &Template,
        c_b: &Matrix,
        z_a: &Matrix,
        trace_steps: usize,
    ) -> Result<(Clip, RolloutTrace)> {
        self.check_template(template)?;
        expect_shape("c_b", c_b.shape(), [self.joints, self.condition])?;
        expect_shape("z_a", z_a.shape(), [self.joints, self.hidden])?;
        Ok(self.ggru2.rollout(c_b, &template.q_a, z_a, trace_steps))
    }

    fn check_template(&self, template: &Template) -> Result<()> {
        expect_len("template q_a joints", template.q_a.joints(), self.joints)?;
        expect_shape("template q_b", template.q_b.shape(), template.q_a.shape())?;
        if template.frames() == 0 {
            return Err(Error::BadInput {
                what: "template frames",
                expected: "at least 1".into(),
                found: "0".into(),
            });
        }
        Ok(())
    }

    fn check_latents(&self, latents: &Latents) -> Result<()> {
        expect_len("z_s", latents.z_s.len(), self.skeleton_latent)?;
        expect_shape("z_b", latents.z_b.shape(), [self.joints, self.hidden])?;
        expect_shape("z_a", latents.z_a.shape(), [self.joints, self.hidden])
    }
}

fn expect_len(what: &'static str, found: usize, expected: usize) -> Result<()> {
    if found == expected {
        Ok(())
    } else {
        Err(Error::BadInput {
            what,
            expected: expected.to_string(),
            found: found.to_string(),
        })
    }
}

fn expect_shape<const N: usize>(
    what: &'static str,
    found: [usize; N],
    expected: [usize; N],
) -> Result<()> {
    if found == expected {
        Ok(())
    } else {
        Err(Error::BadInput {
            what,
            expected: format!("shape {expected:?}"),
            found: format!("shape {found:?}"),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use interaug_runtime::sampler::gaussian_q16;

    fn config() -> Config {
        Config {
            name: "tiny".into(),
            joints: 3,
            parents: vec![-1, 0, 1],
            joint_names: vec!["a".into(), "b".into(), "c".into()],
            hidden: 4,
            skeleton_latent: 5,
            condition: 2,
            temporal_kernel: 3,
            strides: vec![1, 2],
            fps: 30.0,
            contact_pairs: vec![[2, 2]],
            templates: vec!["t".into()],
            zero_bone_scale: Default::default(),
        }
    }

    #[test]
    fn seeded_latents_follow_the_sampler_layout() {
        let c = config();
        let z = Latents::seeded(9, &c);
        let v = |g: u64| gaussian_q16(9, g) as f32 / 65536.0;
        assert_eq!(z.z_s[0], v(0));
        assert_eq!(z.z_s[4], v(4));
        assert_eq!(z.z_b.get(0, 0), v(5));
        assert_eq!(z.z_b.get(2, 3), v(5 + 2 * 4 + 3));
        assert_eq!(z.z_a.get(0, 0), v(5 + 12));
        assert_eq!(z.z_a.get(2, 3), v(5 + 12 + 11));
        let zero = Latents::zero(&c);
        assert!(zero.z_a.data().iter().all(|&x| x == 0.0));
        assert_eq!(zero.z_b.shape(), [3, 4]);
    }
}
