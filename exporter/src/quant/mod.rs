//! Calibration, folding and quantization: a model folder → the blob of
//! `runtime/FORMAT.md`.
//!
//! 1. [`folded::Folded`] folds `W_g` into `lin_h*`, BN1 into an affine and
//!    BN2 into TConv (all in `f64`).
//! 2. Calibration runs the folded model over every trace case's inputs (and
//!    so over every template) and records the largest `|x|` of each
//!    activation ([`folded::Ranges`]).
//! 3. Each activation gets a power-of-two format: `frac = 15 −
//!    ⌈log₂(1.05 · max)⌉`, clamped to `[0, 15]` (5 % headroom), except the
//!    fixed Q3.12 hidden state and Q4.11 gate pre-activations.
//! 4. Weights: symmetric per output channel, `s[o] = max_i |V[o][i]| / 127`
//!    (or `/ 32767` at 16 bits) where `V = W · diag(2^−frac_in)` folds the
//!    input columns' formats into the weights; biases `round(b / s[o])` in
//!    `i32`; `Requant::from_f64(s[o] · 2^frac_out)` per channel. `i8` rows
//!    are written in the packed group order of the blob
//!    ([`interaug_runtime::kernels::pack_i8_row`], `runtime/FORMAT.md`),
//!    `i16` rows in natural order.

pub mod folded;

use std::fmt::Write as _;

use interaug_runtime::fixed::Requant;
use interaug_runtime::format::{self, ConfigRecord, Sizes, GATE_FRAC, H_FRAC};
use interaug_runtime::kernels::{i4_row_bytes, pack_i4_row, pack_i8_row, I4_MAX};

use crate::error::{Error, Result};
use crate::files::{Calibration, ModelDir};
use crate::float::Task;
use folded::{Dense, Folded, GGruMoments, Moment, Ranges};

/// A quantized linear layer, owned, with its statistics.
#[derive(Clone, Debug)]
pub struct QLinear {
    /// Its name (`ggru1.h_r`, ...).
    pub name: String,
    /// 4, 8 or 16.
    pub bits: u8,
    /// Output channels.
    pub outputs: usize,
    /// Input width.
    pub inputs: usize,
    /// Output fraction bits.
    pub out_frac: u8,
    /// Weight bytes.
    pub weight: Vec<u8>,
    /// Bias bytes (`i32` LE).
    pub bias: Vec<u8>,
    /// Requant bytes.
    pub requant: Vec<u8>,
    /// Smallest and largest per-channel weight scale `s[o]` (in the
    /// original weight units, i.e. with the input format taken out).
    pub scale: (f64, f64),
    /// Max `|Ŵ − W|`.
    pub max_err: f64,
    /// RMS `|Ŵ − W|`.
    pub rms_err: f64,
    /// Largest `|W|`.
    pub max_w: f64,
    /// Calibrated output range (max `|y|`).
    pub range: f64,
}

impl QLinear {
    /// The blob record.
    pub fn record(&self) -> format::Linear<'_> {
        format::Linear {
            bits: self.bits,
            outputs: self.outputs as u16,
            inputs: self.inputs as u16,
            out_frac: self.out_frac,
            weight: &self.weight,
            bias: &self.bias,
            requant: &self.requant,
        }
    }
}

/// `frac = 15 − ⌈log₂(1.05 · max)⌉` in `[0, 15]`.
pub fn frac_for(max: f64) -> u8 {
    if max.is_nan() || max <= 0.0 || !max.is_finite() {
        return 15;
    }
    let e = (1.05 * max).log2().ceil() as i32;
    (15 - e).clamp(0, 15) as u8
}

fn pow2(e: i32) -> f64 {
    2f64.powi(e)
}

/// Quantizes `d` for inputs whose column `i` has `in_fracs[i]` fraction
/// bits, to an output with `out_frac`.
pub fn quantize_linear(
    name: &str,
    d: &Dense,
    in_fracs: &[u8],
    out_frac: u8,
    bits: u8,
    range: f64,
) -> Result<QLinear> {
    quantize_linear_with(name, d, in_fracs, out_frac, bits, range, None)
}

/// [`quantize_linear`]; an int4 layer given the second moment of its
/// inputs (`Σ x xᵀ` from calibration) is rounded with error feedback
/// ([`ErrorFeedback`]) instead of to nearest.
pub fn quantize_linear_with(
    name: &str,
    d: &Dense,
    in_fracs: &[u8],
    out_frac: u8,
    bits: u8,
    range: f64,
    moment: Option<&Moment>,
) -> Result<QLinear> {
    let feedback = match moment {
        Some(m) if bits == 4 && m.d == d.inputs && m.d == in_fracs.len() => {
            ErrorFeedback::new(m, in_fracs)
        }
        _ => None,
    };
    let qmax = match bits {
        16 => 32767.0,
        4 => f64::from(I4_MAX),
        _ => 127.0,
    };
    let (n_out, n_in) = (d.outputs, d.inputs);
    let mut weight = Vec::with_capacity(format::weight_bytes(bits, n_out, n_in));
    let mut bias = Vec::with_capacity(4 * n_out);
    let mut requant = Vec::with_capacity(5 * n_out);
    let (mut smin, mut smax) = (f64::INFINITY, 0.0f64);
    let (mut max_err, mut sum_sq, mut max_w) = (0.0f64, 0.0f64, 0.0f64);
    for o in 0..n_out {
        let row = &d.w[o * n_in..(o + 1) * n_in];
        let v: Vec<f64> = row
            .iter()
            .zip(in_fracs)
            .map(|(&w, &f)| w * pow2(-i32::from(f)))
            .collect();
        let vmax = v.iter().fold(0.0f64, |m, &x| m.max(x.abs()));
        // int4: the clipped range of least squared error (a coarse step
        // costs more than clipping the few largest weights).
        // With error feedback the range is the one of least output error
        // over the calibration inputs (`ErrorFeedback::clip`).
        let vclip = match (&feedback, bits) {
            (Some(f), 4) => f.clip(&v, vmax, f64::from(I4_MAX), d.b[o].abs()),
            (None, 4) => clip_i4(&v, vmax),
            _ => vmax,
        };
        let s = row_step(vclip, qmax, d.b[o].abs());
        let mut row_i8 = Vec::with_capacity(n_in);
        let rounded = feedback.as_ref().map(|f| f.round(&v, s, qmax));
        // An int4 row's step refit to its rounded integers: the `s` of
        // least output error for them (`ErrorFeedback::refit`).
        let s = match (&feedback, &rounded) {
            (Some(f), Some(q)) if bits == 4 => f.refit(&v, q, s).max(d.b[o].abs() / pow2(30)),
            _ => s,
        };
        for (i, &vi) in v.iter().enumerate() {
            let q = match &rounded {
                Some(r) => r[i],
                None => (vi / s).round().clamp(-qmax, qmax),
            };
            if bits == 16 {
                weight.extend_from_slice(&(q as i16).to_le_bytes());
            } else {
                row_i8.push(q as i8);
            }
            let back = q * s * pow2(i32::from(in_fracs[i]));
            let err = (back - row[i]).abs();
            max_err = max_err.max(err);
            sum_sq += err * err;
            max_w = max_w.max(row[i].abs());
        }
        if bits == 4 {
            // Two weights per byte, low nibble first (runtime/FORMAT.md).
            let mut packed = vec![0u8; i4_row_bytes(n_in)];
            if !pack_i4_row(&row_i8, &mut packed) {
                return Err(internal("an int4 weight outside -8 ..= 7"));
            }
            weight.extend_from_slice(&packed);
        } else if bits != 16 {
            // The blob's packed group order (runtime/FORMAT.md, "Weights").
            let mut packed = vec![0u8; n_in];
            pack_i8_row(&row_i8, &mut packed);
            weight.extend_from_slice(&packed);
        }
        let b = (d.b[o] / s).round();
        if b.abs() >= 2f64.powi(31) {
            return Err(Error::Quantize {
                layer: name.to_owned(),
                reason: format!("bias of channel {o} is {b:.3e} accumulator units, beyond i32"),
            });
        }
        bias.extend_from_slice(&(b as i32).to_le_bytes());
        let scale = s * pow2(i32::from(out_frac));
        let rq = Requant::from_f64(scale).ok_or_else(|| Error::Quantize {
            layer: name.to_owned(),
            reason: format!("requant scale {scale:e} of channel {o} is not representable"),
        })?;
        requant.extend_from_slice(&rq.multiplier.to_le_bytes());
        requant.push(rq.shift as u8);
        // The scale in original weight units (for the table): s · 2^f.
        let s_orig = s * pow2(i32::from(in_fracs.first().copied().unwrap_or(0)));
        smin = smin.min(s_orig);
        smax = smax.max(s_orig);
    }
    Ok(QLinear {
        name: name.to_owned(),
        bits,
        outputs: n_out,
        inputs: n_in,
        out_frac,
        weight,
        bias,
        requant,
        scale: (smin, smax),
        max_err,
        rms_err: (sum_sq / (n_out * n_in).max(1) as f64).sqrt(),
        max_w,
        range,
    })
}

/// Rounding with error feedback for int4 rows (GPTQ, Frantar et al. 2022,
/// one row at a time with a fixed scale): each weight in turn is rounded,
/// and its error, weighted by the inverse of the inputs' second moment
/// `H = Σ x xᵀ` (in the layer's integer input units, damped by 1 % of its
/// mean diagonal), is moved onto the weights not yet rounded, which
/// minimises the layer's output error `‖x (Ŵ − W)ᵀ‖²` over the
/// calibration inputs greedily rather than each weight's own error. The
/// weights go in order of falling input energy (GPTQ's "act order"); a
/// row's clipping range is the one of least output error
/// ([`ErrorFeedback::clip`]) and its step is refit to the rounded integers
/// ([`ErrorFeedback::refit`]). On `cmu25-paper` (rule `parent`) these three
/// took the small-flash blob's worst E_r on the golden cases from 1.18 to
/// 0.79 mm (with the int4 set of then, `docs/QUANT.md`).
pub struct ErrorFeedback {
    d: usize,
    /// The damped second moment `H`, row-major.
    h: Vec<f64>,
    /// The upper Cholesky factor `U` of `H⁻¹` (`H⁻¹ = Uᵀ U`), row-major,
    /// of the inputs taken in `order`.
    u: Vec<f64>,
    /// The order the weights are rounded in.
    order: Vec<usize>,
}

impl ErrorFeedback {
    /// From the second moment `m` of inputs with `in_fracs` fraction bits;
    /// `None` if it is not positive definite even damped (never for a
    /// damped moment with a positive diagonal).
    pub fn new(m: &Moment, in_fracs: &[u8]) -> Option<Self> {
        let d = m.d;
        let scale: Vec<f64> = in_fracs.iter().map(|&f| pow2(i32::from(f))).collect();
        let mut h: Vec<f64> = (0..d * d)
            .map(|k| m.sum[k] * scale[k / d] * scale[k % d])
            .collect();
        let mean = (0..d).map(|i| h[i * d + i]).sum::<f64>() / d.max(1) as f64;
        let damp = 0.01 * if mean > 0.0 { mean } else { 1.0 };
        for i in 0..d {
            // An input that never moved: its weight is free, any value does.
            if h[i * d + i] <= 0.0 {
                h[i * d + i] = 1.0;
            }
            h[i * d + i] += damp;
        }
        // Inputs in order of falling energy (GPTQ's "act order"): the
        // weights of the inputs that matter most are rounded first, while
        // the most weights are left to take their errors.
        let mut order: Vec<usize> = (0..d).collect();
        order.sort_by(|&a, &b| h[b * d + b].total_cmp(&h[a * d + a]).then(a.cmp(&b)));
        let hp: Vec<f64> = (0..d * d)
            .map(|k| h[order[k / d] * d + order[k % d]])
            .collect();
        let l = cholesky(&hp, d)?;
        // H⁻¹ = L⁻ᵀ L⁻¹, from L⁻¹ by forward substitution.
        let mut li = vec![0.0; d * d];
        for c in 0..d {
            for r in c..d {
                let mut v = if r == c { 1.0 } else { 0.0 };
                for k in c..r {
                    v -= l[r * d + k] * li[k * d + c];
                }
                li[r * d + c] = v / l[r * d + r];
            }
        }
        let mut hinv = vec![0.0; d * d];
        for i in 0..d {
            for j in i..d {
                let v: f64 = (j..d).map(|k| li[k * d + i] * li[k * d + j]).sum();
                hinv[i * d + j] = v;
                hinv[j * d + i] = v;
            }
        }
        let lh = cholesky(&hinv, d)?;
        let mut u = vec![0.0; d * d];
        for i in 0..d {
            for j in i..d {
                u[i * d + j] = lh[j * d + i];
            }
        }
        Some(Self { d, h, u, order })
    }

    /// The layer's output error `eᵀ H e` of a rounded row (`e = v − q·s`)
    /// over the calibration inputs.
    pub fn output_error(&self, v: &[f64], q: &[f64], s: f64) -> f64 {
        let d = self.d.min(v.len()).min(q.len());
        let e: Vec<f64> = (0..d).map(|i| v[i] - q[i] * s).collect();
        (0..d)
            .map(|i| {
                let row = &self.h[i * self.d..i * self.d + d];
                e[i] * row.iter().zip(&e).map(|(&h, &ej)| h * ej).sum::<f64>()
            })
            .sum()
    }

    /// The step `s'` of least output error `(v − q·s')ᵀ H (v − q·s')` for
    /// the rounded integers `q`: `qᵀHv / qᵀHq`, or `s` where that is not
    /// positive (an all-zero row).
    pub fn refit(&self, v: &[f64], q: &[f64], s: f64) -> f64 {
        let d = self.d.min(v.len()).min(q.len());
        let (mut num, mut den) = (0.0, 0.0);
        for i in 0..d {
            let row = &self.h[i * self.d..i * self.d + d];
            let hv: f64 = row.iter().zip(v).map(|(&h, &x)| h * x).sum();
            let hq: f64 = row.iter().zip(q).map(|(&h, &x)| h * x).sum();
            num += q[i] * hv;
            den += q[i] * hq;
        }
        let r = num / den;
        if r.is_finite() && r > 0.0 {
            r
        } else {
            s
        }
    }

    /// The clipping range of a row `v` (largest `|v|` = `vmax`) rounded
    /// with this feedback to `-qmax ..= qmax`: of `vmax · (1 − k/40)`,
    /// `k = 0 … 20`, the one whose rounded row has the least output error
    /// ([`ErrorFeedback::output_error`]) rather than the least weight
    /// error (`clip_i4`): the feedback moves a clipped weight's error
    /// onto the others, so a tighter range can pay. `bias_abs` bounds the
    /// step from below as in [`quantize_linear_with`]. Ties keep the
    /// larger range.
    pub fn clip(&self, v: &[f64], vmax: f64, qmax: f64, bias_abs: f64) -> f64 {
        best_clip(vmax, |range| {
            let s = row_step(range, qmax, bias_abs);
            self.output_error(v, &self.round(v, s, qmax), s)
        })
    }

    /// The rounded row (integers in `-qmax ..= qmax`) of `v` at step `s`.
    pub fn round(&self, v: &[f64], s: f64, qmax: f64) -> Vec<f64> {
        let d = self.d.min(v.len());
        let mut q: Vec<f64> = v
            .iter()
            .map(|&x| (x / s).round().clamp(-qmax, qmax))
            .collect();
        if d < self.d {
            return q;
        }
        let mut w: Vec<f64> = self.order.iter().map(|&i| v[i]).collect();
        for i in 0..d {
            let qi = (w[i] / s).round().clamp(-qmax, qmax);
            q[self.order[i]] = qi;
            let row = &self.u[i * self.d..i * self.d + d];
            let e = (w[i] - qi * s) / row[i];
            for (wj, &uij) in w[i + 1..d].iter_mut().zip(&row[i + 1..]) {
                *wj -= e * uij;
            }
        }
        q
    }
}

/// The lower Cholesky factor of the symmetric `[d, d]` matrix `a`, or
/// `None` if it is not positive definite.
fn cholesky(a: &[f64], d: usize) -> Option<Vec<f64>> {
    let mut l = vec![0.0; d * d];
    for i in 0..d {
        for j in 0..=i {
            let s: f64 = (0..j).map(|k| l[i * d + k] * l[j * d + k]).sum();
            if i == j {
                let v = a[i * d + i] - s;
                if v <= 0.0 || !v.is_finite() {
                    return None;
                }
                l[i * d + i] = v.sqrt();
            } else {
                l[i * d + j] = (a[i * d + j] - s) / l[j * d + j];
            }
        }
    }
    Some(l)
}

/// The clipping range of an `int4` row `v` (largest `|v|` = `vmax`): of
/// `vmax · (1 − k/40)`, `k = 0 … 20`, the one whose per-row step
/// `range / 7` gives the least squared rounding error (round to nearest,
/// clamp to `-7 ..= 7`); ties keep the larger range.
fn clip_i4(v: &[f64], vmax: f64) -> f64 {
    let qmax = f64::from(I4_MAX);
    best_clip(vmax, |range| {
        let s = range / qmax;
        v.iter()
            .map(|&x| {
                let q = (x / s).round().clamp(-qmax, qmax);
                (q * s - x).powi(2)
            })
            .sum()
    })
}

/// Of the clipping ranges `vmax · (1 − k/40)`, `k = 0 … 20` (while
/// positive), the one of least `err`; ties keep the larger range. The
/// search of [`clip_i4`] and [`ErrorFeedback::clip`].
fn best_clip(vmax: f64, mut err: impl FnMut(f64) -> f64) -> f64 {
    let mut best = (f64::INFINITY, vmax);
    for k in 0..=20 {
        let range = vmax * (1.0 - f64::from(k) / 40.0);
        if range <= 0.0 {
            break;
        }
        let e = err(range);
        if e < best.0 {
            best = (e, range);
        }
    }
    best.1
}

/// The step of a row clipped to `range` with integers in `-qmax ..= qmax`:
/// `range / qmax`, coarsened where the bias (`bias_abs`) would not fit
/// `i32` in accumulator units, `2⁻²⁴` for an all-zero row.
fn row_step(range: f64, qmax: f64, bias_abs: f64) -> f64 {
    let s = (range / qmax).max(bias_abs / pow2(30));
    if s > 0.0 {
        s
    } else {
        pow2(-24)
    }
}

/// An adjacency quantized to `i16` with the finest format that holds it.
#[derive(Clone, Debug)]
pub struct QAdjacency {
    /// Fraction bits.
    pub frac: u8,
    /// `i16` LE bytes.
    pub values: Vec<u8>,
    /// Max `|Â − A|`.
    pub max_err: f64,
}

fn quantize_adjacency(a: &[f64]) -> QAdjacency {
    let max = a.iter().fold(0.0f64, |m, &x| m.max(x.abs()));
    let frac = frac_for(max / 1.05 * 1.0001);
    let mut values = Vec::with_capacity(2 * a.len());
    let mut max_err = 0.0f64;
    for &v in a {
        let q = (v * pow2(i32::from(frac))).round().clamp(-32768.0, 32767.0);
        values.extend_from_slice(&(q as i16).to_le_bytes());
        max_err = max_err.max((q * pow2(-i32::from(frac)) - v).abs());
    }
    QAdjacency {
        frac,
        values,
        max_err,
    }
}

/// BN1 as `round((x · mult + offset) / 2^shift)`.
#[derive(Clone, Debug)]
pub struct QAffine {
    /// Shift.
    pub shift: u8,
    /// Output frac.
    pub out_frac: u8,
    /// `i32` LE.
    pub mult: Vec<u8>,
    /// `i32` LE.
    pub offset: Vec<u8>,
}

fn quantize_affine(gamma: &[f64], beta: &[f64], in_frac: u8, out_frac: u8) -> QAffine {
    let (fi, fo) = (i32::from(in_frac), i32::from(out_frac));
    let fits = |sh: i32| {
        gamma.iter().zip(beta).all(|(&g, &b)| {
            (g * pow2(fo - fi + sh)).abs() < pow2(30) && (b * pow2(fo + sh)).abs() < pow2(30)
        })
    };
    let mut shift = 40;
    while shift > 0 && !fits(shift) {
        shift -= 1;
    }
    let mut mult = Vec::new();
    let mut offset = Vec::new();
    for (&g, &b) in gamma.iter().zip(beta) {
        let m = (g * pow2(fo - fi + shift)).round() as i32;
        let o = (b * pow2(fo + shift)).round() as i32;
        mult.extend_from_slice(&m.to_le_bytes());
        offset.extend_from_slice(&o.to_le_bytes());
    }
    QAffine {
        shift: shift as u8,
        out_frac,
        mult,
        offset,
    }
}

/// One quantized G-GRU.
#[derive(Clone, Debug)]
pub struct QGGru {
    /// Condition frac.
    pub cond_frac: u8,
    /// `Δ` frac.
    pub delta_frac: u8,
    /// `A·H` frac.
    pub g_frac: u8,
    /// `A`.
    pub adjacency: QAdjacency,
    /// `x_r`, `x_u`, `x_c`.
    pub x: [QLinear; 3],
    /// `h_r'`, `h_u'`, `h_c'`.
    pub h: [QLinear; 3],
    /// Head.
    pub head: [QLinear; 3],
}

/// One quantized encoder block.
#[derive(Clone, Debug)]
pub struct QBlock {
    /// `A_n X` frac.
    pub ax_frac: u8,
    /// Graph layer.
    pub graph: QLinear,
    /// BN1.
    pub bn1: QAffine,
    /// TConv (BN2 folded).
    pub tconv: QLinear,
}

/// One template at `pos_frac`.
#[derive(Clone, Debug)]
pub struct QTemplate {
    /// Name.
    pub name: String,
    /// `T`.
    pub frames: u32,
    /// `q̂_A` bytes.
    pub q_a: Vec<u8>,
    /// `q̂_B` bytes.
    pub q_b: Vec<u8>,
}

/// The whole quantized model, owned.
#[derive(Clone, Debug)]
pub struct Quantized {
    /// Sizes.
    pub joints: u16,
    /// `d_h`.
    pub hidden: u16,
    /// `d_z`.
    pub skeleton_latent: u16,
    /// `d_c`.
    pub condition: u16,
    /// `k_t`.
    pub kernel: u8,
    /// fps.
    pub fps: f32,
    /// Position frac.
    pub pos_frac: u8,
    /// Parents bytes.
    pub parents: Vec<u8>,
    /// Strides bytes.
    pub strides: Vec<u8>,
    /// Contact pairs bytes.
    pub contact_pairs: Vec<u8>,
    /// The zero-length bone rule's byte ([`ConfigRecord::zero_bone_scale`]).
    pub zero_bone_scale: u8,
    /// MLP2 input frac.
    pub mlp2_in_frac: u8,
    /// MLP2.
    pub mlp2: [QLinear; 4],
    /// G-GRUs.
    pub ggru: [QGGru; 2],
    /// `A_n`.
    pub stgcn_adjacency: QAdjacency,
    /// Blocks.
    pub blocks: Vec<QBlock>,
    /// Templates.
    pub templates: Vec<QTemplate>,
    /// The calibrated ranges.
    pub ranges: Ranges,
}

/// Which layers keep 16-bit weights (every layer whose name starts with one
/// of the `int16` prefixes) and which take packed 4-bit weights (the
/// `int4` prefixes, among the others); the rest are int8.
#[derive(Clone, Debug, Default)]
pub struct Policy {
    /// Name prefixes (`ggru1.h`, `ggru2.head`, ...).
    pub int16: Vec<String>,
    /// Name prefixes of the int4 layers (`int16` wins where both match).
    pub int4: Vec<String>,
}

/// The layers `export` keeps at 16 bits unless told otherwise: the whole
/// encoder (its first graph layer mixes `A_n·X` and `X` columns of very
/// different scales in one row, which int8 per-channel cannot hold), the
/// input gates `x_*` (positions, scales and `Δ` side by side) and the
/// output layers `head.2` (which set `Δ` directly). On `cmu25-small` this
/// takes the worst `E_r` from 0.66 mm (all int8) to 0.10 mm for +8 % flash;
/// the large `d_h × d_h` matrices (`h_*`, `head.0`, `head.1`) stay int8.
pub const DEFAULT_INT16: [&str; 5] = [
    "stgcn3",
    "ggru1.x",
    "ggru2.x",
    "ggru1.head.2",
    "ggru2.head.2",
];

impl Policy {
    /// [`DEFAULT_INT16`].
    pub fn default_int16() -> Self {
        Self {
            int16: DEFAULT_INT16.iter().map(|s| (*s).to_owned()).collect(),
            int4: Vec::new(),
        }
    }

    /// Every layer int8.
    pub fn all_int8() -> Self {
        Self::default()
    }

    /// The `small-flash` profile: [`SMALL_FLASH_INT16`] at 16 bits,
    /// [`SMALL_FLASH_INT4`] at 4, the rest (`ggru1.h_c`, `ggru1.head.0/1`,
    /// five of the six `x_*`, `mlp2.0/1`) at 8.
    pub fn small_flash() -> Self {
        Self {
            int16: SMALL_FLASH_INT16.iter().map(|s| (*s).to_owned()).collect(),
            int4: SMALL_FLASH_INT4.iter().map(|s| (*s).to_owned()).collect(),
        }
    }

    /// The weight width of layer `name` under this policy.
    pub fn bits(&self, name: &str) -> u8 {
        if self.int16.iter().any(|p| name.starts_with(p.as_str())) {
            16
        } else if self.int4.iter().any(|p| name.starts_with(p.as_str())) {
            4
        } else {
            8
        }
    }
}

fn f64s(v: &[f32]) -> Vec<f64> {
    v.iter().map(|&x| f64::from(x)).collect()
}

/// Runs the folded model over every case of `traces` from its inputs (and
/// over every template), recording ranges. Only inputs are read, so a
/// calibration file without outputs is enough ([`Calibration`]).
/// `progress` is called after each case.
pub fn calibrate(
    model: &ModelDir,
    folded: &Folded,
    traces: &Calibration,
    progress: impl FnMut(usize, usize),
) -> Ranges {
    calibrate_with(model, folded, traces, false, progress)
}

/// [`calibrate`], also recording the G-GRUs' input second moments
/// ([`Ranges::moments`]) if `moments` (what int4 layers are rounded with).
pub fn calibrate_with(
    model: &ModelDir,
    folded: &Folded,
    traces: &Calibration,
    moments: bool,
    mut progress: impl FnMut(usize, usize),
) -> Ranges {
    let config = &model.config;
    let j = config.joints;
    let mut r = Ranges::default();
    if moments {
        r.moments = Some(Box::new([GGruMoments::default(), GGruMoments::default()]));
    }
    for t in model.templates.iter() {
        r.pos.see(&f64s(t.q_a.data()));
        r.pos.see(&f64s(t.q_b.data()));
    }
    let prior_max = see_prior_samples(folded, config, &mut r);
    r.ggru[0].cond.see(&[prior_max]);
    let n = traces.cases.len();
    for (i, case) in traces.cases.iter().enumerate() {
        let Ok(tpl) = model.templates.get(&case.info.template) else {
            continue;
        };
        let q_b = match case.info.task {
            Task::Adapt => case.q_b_in.as_ref().map(|q| f64s(q.data())),
            Task::Generate | Task::Retarget => {
                let s = case_condition(folded, case, j, &mut r);
                let z_b = case
                    .z_b
                    .as_ref()
                    .map(|z| f64s(z.data()))
                    .unwrap_or_default();
                Some(folded.rollout(0, &s, 1, &f64s(tpl.q_b.data()), &z_b, &mut r))
            }
        };
        if let Some(q_b) = q_b {
            let c_b = folded.encode(&q_b, &mut r);
            let z_a = f64s(case.z_a.data());
            folded.rollout(
                1,
                &c_b,
                config.condition,
                &f64s(tpl.q_a.data()),
                &z_a,
                &mut r,
            );
        }
        progress(i + 1, n);
    }
    r
}

/// The seeds [`calibrate`] runs MLP2 on, beyond the calibration file's
/// generation cases: 1024 of them, far from the seeds of the golden traces
/// (all below 1000; `tests/tests/fixtures_sanity.rs` checks), so the golden
/// cases stay inputs the exporter never saw.
pub const PRIOR_CALIBRATION_SEEDS: core::ops::RangeInclusive<u64> = 1_000_001..=1_001_024;

/// Runs MLP2 on `z_s` of every seed of [`PRIOR_CALIBRATION_SEEDS`]
/// (docs/SAMPLER.md), recording its ranges; returns the largest `|B_s|`.
///
/// Generation takes any seed, and MLP2 is cheap, so its activation ranges
/// come from many prior samples rather than the few generation cases of a
/// calibration file: with only those, a seed whose skeleton lies further
/// out than theirs saturated an MLP2 activation (`cmu25-small`, seed 135:
/// `B_s` 1.5e-3 off, bound 1e-3). Only MLP2 runs here; the rollouts keep
/// the calibration cases. The B_s seen also widen G-GRU1's condition range
/// ([`bone_scale_frac`] does the same, so both agree).
fn see_prior_samples(folded: &Folded, config: &crate::files::Config, r: &mut Ranges) -> f64 {
    use interaug_runtime::sampler::gaussian_q16;
    let layout = config.latent_layout();
    // z_s's length fits in u32 for any model that fits in memory
    // (`Config::latent_layout`).
    let n = u32::try_from(config.skeleton_latent).unwrap_or(u32::MAX);
    let mut max = 0.0f64;
    for seed in PRIOR_CALIBRATION_SEEDS {
        let z_s: Vec<f64> = (0..n)
            .map(|i| f64::from(gaussian_q16(seed, layout.z_s_index(i))) / 65536.0)
            .collect();
        let b_s = folded.mlp2(&z_s, r);
        max = b_s.iter().fold(max, |m, v| m.max(v.abs()));
    }
    max
}

/// G-GRU1's condition column of a generate or retarget case: `s₀ = 1`,
/// then `B_s` (the case's, or MLP2's from its `z_s`, seen in `r`).
fn case_condition(
    folded: &Folded,
    case: &crate::files::CaseInputs,
    j: usize,
    r: &mut Ranges,
) -> Vec<f64> {
    let b_s = if case.info.task == Task::Generate {
        let z_s = case.z_s.as_deref().map(f64s).unwrap_or_default();
        folded.mlp2(&z_s, r)
    } else {
        case.b_s_in.as_deref().map(f64s).unwrap_or_default()
    };
    let mut s = vec![1.0; j];
    for (k, &v) in b_s.iter().enumerate().take(j - 1) {
        s[k + 1] = v;
    }
    s
}

/// The fraction bits of G-GRU1's condition for a largest `|s|` of `max`
/// (at least 1: `s₀ = 1`).
fn cond_frac_for(max: f64) -> u8 {
    frac_for(max.max(1.0))
}

/// The fraction bits of B's bone scales (G-GRU1's condition, the blob's
/// `ggru1.cond_frac`) that [`calibrate`] and [`quantize`] choose for this
/// model on the inputs of `traces`, without the rollouts: only MLP2 runs,
/// for the generation cases. Lets a command check bone scales against the
/// blob's range before it spends the calibration on an export.
pub fn bone_scale_frac(model: &ModelDir, folded: &Folded, traces: &Calibration) -> u8 {
    let j = model.config.joints;
    let mut r = Ranges::default();
    let mut max = see_prior_samples(folded, &model.config, &mut r);
    for case in &traces.cases {
        // The cases calibrate skips, skipped.
        if model.templates.get(&case.info.template).is_err() || case.info.task == Task::Adapt {
            continue;
        }
        let s = case_condition(folded, case, j, &mut r);
        max = s.iter().fold(max, |m, v| m.max(v.abs()));
    }
    cond_frac_for(max)
}

/// Quantizes a calibrated, folded model.
pub fn quantize(
    model: &ModelDir,
    folded: &Folded,
    ranges: Ranges,
    policy: &Policy,
) -> Result<Quantized> {
    let config = &model.config;
    let pos_frac = frac_for(ranges.pos.0);
    // MLP2: z_s in Q3.12 (the sampler's ±6 fits).
    let mlp2_in_frac = H_FRAC;
    let mut mlp2 = Vec::new();
    let mut in_frac = mlp2_in_frac;
    for (i, l) in folded.mlp2.iter().enumerate() {
        let f = frac_for(ranges.mlp2[i].0);
        let name = format!("mlp2.{i}");
        mlp2.push(quantize_linear(
            &name,
            l,
            &vec![in_frac; l.inputs],
            f,
            policy.bits(&name),
            ranges.mlp2[i].0,
        )?);
        in_frac = f;
    }

    // The encoder first: G-GRU2's condition format is its output's.
    let stgcn_adjacency = quantize_adjacency(&folded.stgcn_adjacency);
    let mut blocks = Vec::new();
    let mut in_frac = pos_frac;
    for (i, b) in folded.blocks.iter().enumerate() {
        let rb = ranges.blocks.get(i).copied().unwrap_or_default();
        let ax_frac = frac_for(rb.ax.0).min(stgcn_adjacency.frac + in_frac);
        let c_in = b.graph.inputs / 2;
        let mut fr = vec![ax_frac; c_in];
        fr.extend(std::iter::repeat_n(in_frac, c_in));
        let s_frac = frac_for(rb.s.0);
        let name = format!("stgcn3.blocks.{i}.graph");
        let graph = quantize_linear(&name, &b.graph, &fr, s_frac, policy.bits(&name), rb.s.0)?;
        let bn_frac = frac_for(rb.bn1.0);
        let bn1 = quantize_affine(&b.gamma, &b.beta, s_frac, bn_frac);
        let out_frac = frac_for(rb.out.0);
        let name = format!("stgcn3.blocks.{i}.tconv");
        let tconv = quantize_linear(
            &name,
            &b.tconv,
            &vec![bn_frac; b.tconv.inputs],
            out_frac,
            policy.bits(&name),
            rb.out.0,
        )?;
        blocks.push(QBlock {
            ax_frac,
            graph,
            bn1,
            tconv,
        });
        in_frac = out_frac;
    }
    let c_b_frac = in_frac;

    let mut ggru = Vec::new();
    for k in 0..2 {
        let g = &folded.ggru[k];
        let rg = &ranges.ggru[k];
        let prefix = format!("ggru{}", k + 1);
        let moments = ranges.moments.as_deref().map(|m| &m[k]);
        let cond_frac = if k == 0 {
            cond_frac_for(rg.cond.0)
        } else {
            c_b_frac
        };
        let c = if k == 0 { 1 } else { config.condition };
        let delta_frac = frac_for(rg.delta.0);
        let adjacency = quantize_adjacency(&g.adjacency);
        let g_frac = frac_for(rg.g.0).min(adjacency.frac + H_FRAC);
        let mut x_fracs = vec![cond_frac; c];
        x_fracs.extend(std::iter::repeat_n(pos_frac, 6));
        x_fracs.extend(std::iter::repeat_n(delta_frac, 3));
        let names = ["r", "u", "c"];
        let mut x = Vec::new();
        let mut h = Vec::new();
        for (i, gate) in names.iter().enumerate() {
            let name = format!("{prefix}.x_{gate}");
            x.push(quantize_linear(
                &name,
                &g.x[i],
                &x_fracs,
                GATE_FRAC,
                policy.bits(&name),
                rg.gates.0,
            )?);
            let name = format!("{prefix}.h_{gate}");
            h.push(quantize_linear_with(
                &name,
                &g.h[i],
                &vec![g_frac; g.h[i].inputs],
                GATE_FRAC,
                policy.bits(&name),
                rg.gates.0,
                moments.map(|m| &m.g),
            )?);
        }
        let f1 = frac_for(rg.head[0].0);
        let f2 = frac_for(rg.head[1].0);
        let d = config.hidden;
        let head = [
            quantize_linear_with(
                &format!("{prefix}.head.0"),
                &g.head[0],
                &vec![H_FRAC; d],
                f1,
                policy.bits(&format!("{prefix}.head.0")),
                rg.head[0].0,
                moments.map(|m| &m.h),
            )?,
            quantize_linear_with(
                &format!("{prefix}.head.1"),
                &g.head[1],
                &vec![f1; d],
                f2,
                policy.bits(&format!("{prefix}.head.1")),
                rg.head[1].0,
                moments.map(|m| &m.a),
            )?,
            quantize_linear(
                &format!("{prefix}.head.2"),
                &g.head[2],
                &vec![f2; d],
                delta_frac,
                policy.bits(&format!("{prefix}.head.2")),
                rg.delta.0,
            )?,
        ];
        let [x0, x1, x2]: [QLinear; 3] = x.try_into().map_err(|_| internal("x gates"))?;
        let [h0, h1, h2]: [QLinear; 3] = h.try_into().map_err(|_| internal("h gates"))?;
        ggru.push(QGGru {
            cond_frac,
            delta_frac,
            g_frac,
            adjacency,
            x: [x0, x1, x2],
            h: [h0, h1, h2],
            head,
        });
    }

    let to_i16 = |v: &[f32]| -> Vec<u8> {
        v.iter()
            .flat_map(|&x| {
                let q = (f64::from(x) * pow2(i32::from(pos_frac)))
                    .round()
                    .clamp(-32768.0, 32767.0) as i16;
                q.to_le_bytes()
            })
            .collect()
    };
    let templates = model
        .templates
        .iter()
        .map(|t| QTemplate {
            name: t.name.clone(),
            frames: t.frames() as u32,
            q_a: to_i16(t.q_a.data()),
            q_b: to_i16(t.q_b.data()),
        })
        .collect();

    let [m0, m1, m2, m3]: [QLinear; 4] = mlp2.try_into().map_err(|_| internal("mlp2"))?;
    let [g1, g2]: [QGGru; 2] = ggru.try_into().map_err(|_| internal("ggru"))?;
    Ok(Quantized {
        joints: config.joints as u16,
        hidden: config.hidden as u16,
        skeleton_latent: config.skeleton_latent as u16,
        condition: config.condition as u16,
        kernel: config.temporal_kernel as u8,
        fps: config.fps as f32,
        pos_frac,
        parents: config
            .parents
            .iter()
            .map(|&p| if p < 0 { 0xFF } else { p as u8 })
            .collect(),
        strides: config.strides.iter().map(|&s| s as u8).collect(),
        contact_pairs: config
            .contact_pairs
            .iter()
            .flat_map(|&[a, b]| [a as u8, b as u8])
            .collect(),
        zero_bone_scale: config.zero_bone_scale.to_blob(),
        mlp2_in_frac,
        mlp2: [m0, m1, m2, m3],
        ggru: [g1, g2],
        stgcn_adjacency,
        blocks,
        templates,
        ranges,
    })
}

fn internal(what: &str) -> Error {
    Error::Quantize {
        layer: what.to_owned(),
        reason: "internal: wrong layer count".into(),
    }
}

impl Quantized {
    /// The sizes.
    pub fn sizes(&self) -> Sizes {
        Sizes {
            joints: usize::from(self.joints),
            hidden: usize::from(self.hidden),
            skeleton_latent: usize::from(self.skeleton_latent),
            condition: usize::from(self.condition),
            kernel: usize::from(self.kernel),
            blocks: self.strides.len(),
        }
    }

    /// Every linear layer, in blob order.
    pub fn linears(&self) -> Vec<&QLinear> {
        let mut v: Vec<&QLinear> = self.mlp2.iter().collect();
        for g in &self.ggru {
            v.extend(g.x.iter());
            v.extend(g.h.iter());
            v.extend(g.head.iter());
        }
        for b in &self.blocks {
            v.push(&b.graph);
            v.push(&b.tconv);
        }
        v
    }

    /// Serializes the blob.
    pub fn to_blob(&self) -> Result<Vec<u8>> {
        let config = ConfigRecord {
            joints: self.joints,
            hidden: self.hidden,
            skeleton_latent: self.skeleton_latent,
            condition: self.condition,
            temporal_kernel: self.kernel,
            fps: self.fps,
            pos_frac: self.pos_frac,
            parents: &self.parents,
            strides: &self.strides,
            contact_pairs: &self.contact_pairs,
            templates: self.templates.len() as u16,
            workspace_bytes: self.sizes().workspace_bytes() as u32,
            zero_bone_scale: self.zero_bone_scale,
        };
        fn ggru(g: &QGGru) -> format::GGru<'_> {
            format::GGru {
                cond_frac: g.cond_frac,
                delta_frac: g.delta_frac,
                g_frac: g.g_frac,
                adjacency: format::Adjacency {
                    frac: g.adjacency.frac,
                    values: &g.adjacency.values,
                },
                x: [g.x[0].record(), g.x[1].record(), g.x[2].record()],
                h: [g.h[0].record(), g.h[1].record(), g.h[2].record()],
                head: [g.head[0].record(), g.head[1].record(), g.head[2].record()],
            }
        }
        let mut blocks = heapless::Vec::new();
        for b in &self.blocks {
            blocks
                .push(format::Block {
                    ax_frac: b.ax_frac,
                    graph: b.graph.record(),
                    bn1: format::Affine {
                        shift: b.bn1.shift,
                        out_frac: b.bn1.out_frac,
                        mult: &b.bn1.mult,
                        offset: &b.bn1.offset,
                    },
                    tconv: b.tconv.record(),
                })
                .map_err(|_| Error::Quantize {
                    layer: "stgcn3".into(),
                    reason: format!(
                        "{} blocks, the format holds {}",
                        self.blocks.len(),
                        format::MAX_BLOCKS
                    ),
                })?;
        }
        let mut templates = heapless::Vec::new();
        for t in &self.templates {
            templates
                .push(format::Template {
                    name: &t.name,
                    frames: t.frames,
                    q_a: &t.q_a,
                    q_b: &t.q_b,
                })
                .map_err(|_| Error::Quantize {
                    layer: "templates".into(),
                    reason: format!(
                        "{} templates, the format holds {}",
                        self.templates.len(),
                        format::MAX_TEMPLATES
                    ),
                })?;
        }
        let tensors = format::Tensors {
            mlp2: format::Mlp2 {
                in_frac: self.mlp2_in_frac,
                layers: [
                    self.mlp2[0].record(),
                    self.mlp2[1].record(),
                    self.mlp2[2].record(),
                    self.mlp2[3].record(),
                ],
            },
            ggru1: ggru(&self.ggru[0]),
            ggru2: ggru(&self.ggru[1]),
            stgcn3: format::StGcn {
                adjacency: format::Adjacency {
                    frac: self.stgcn_adjacency.frac,
                    values: &self.stgcn_adjacency.values,
                },
                blocks,
            },
            templates,
        };
        let raw: usize = self
            .linears()
            .iter()
            .map(|l| l.record().bytes())
            .sum::<usize>()
            + self
                .templates
                .iter()
                .map(|t| t.q_a.len() + t.q_b.len())
                .sum::<usize>()
            + 4 * usize::from(self.joints).pow(2)
            + 64 * 1024;
        let mut buf = vec![0u8; raw];
        let n = format::write(&config, &tensors, &mut buf).map_err(|e| Error::Quantize {
            layer: "blob".into(),
            reason: format!("postcard: {e}"),
        })?;
        buf.truncate(n);
        Ok(buf)
    }

    /// The per-layer table `export` prints.
    pub fn table(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(
            s,
            "{:<26} {:>4} {:>11} {:>21} {:>10} {:>10} {:>10} {:>9}",
            "layer", "bits", "shape", "weight scale", "max|W|", "max err", "RMS err", "act max"
        );
        for l in self.linears() {
            let _ = writeln!(
                s,
                "{:<26} {:>4} {:>11} {:>10.3e}..{:<9.3e} {:>10.3e} {:>10.3e} {:>10.3e} {:>6.3} Q{}",
                l.name,
                l.bits,
                format!("{}x{}", l.outputs, l.inputs),
                l.scale.0,
                l.scale.1,
                l.max_w,
                l.max_err,
                l.rms_err,
                l.range,
                l.out_frac
            );
        }
        let r = &self.ranges;
        let _ = writeln!(
            s,
            "positions: max |q| {:.3} m → Q{} ({:.4} mm step)",
            r.pos.0,
            self.pos_frac,
            1e3 * pow2(-i32::from(self.pos_frac))
        );
        for (k, g) in self.ggru.iter().enumerate() {
            let rg = &r.ggru[k];
            let _ = writeln!(
                s,
                "ggru{}: cond max {:.3} Q{}, Δ max {:.4} Q{}, A·H max {:.3} Q{}, H max {:.3} (Q3.12), gate pre-act max {:.3} (Q4.11), A Q{} (max err {:.1e})",
                k + 1,
                rg.cond.0,
                g.cond_frac,
                rg.delta.0,
                g.delta_frac,
                rg.g.0,
                g.g_frac,
                rg.h.0,
                rg.gates.0,
                g.adjacency.frac,
                g.adjacency.max_err
            );
        }
        for (i, b) in self.blocks.iter().enumerate() {
            let rb = r.blocks.get(i).copied().unwrap_or_default();
            let _ = writeln!(
                s,
                "stgcn3.blocks.{i}: A_n·X max {:.3} Q{}, S max {:.3} Q{}, BN1 max {:.3} Q{} (shift {}), out max {:.3} Q{}",
                rb.ax.0,
                b.ax_frac,
                rb.s.0,
                b.graph.out_frac,
                rb.bn1.0,
                b.bn1.out_frac,
                b.bn1.shift,
                rb.out.0,
                b.tconv.out_frac
            );
        }
        s
    }
}

/// The accuracy bounds of the issue (fixed point against the float
/// traces, every case).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Bounds {
    /// Mean joint error (mm).
    pub e_r_mm: f64,
    /// Max joint error (mm).
    pub max_err_mm: f64,
    /// `|ΔE_b|` (mm).
    pub delta_e_b_mm: f64,
    /// `|ΔJPD|` (mm).
    pub delta_jpd_mm: f64,
    /// `B_s` max abs error.
    pub b_s_max_abs: f64,
}

/// The bounds of the issue: 0.3 mm, 2 mm, 0.2 mm, 0.5 mm, 0.001.
pub const BOUNDS: Bounds = Bounds {
    e_r_mm: 0.3,
    max_err_mm: 2.0,
    delta_e_b_mm: 0.2,
    delta_jpd_mm: 0.5,
    b_s_max_abs: 0.001,
};

/// The bounds of the `small-flash` profile ([`Policy::small_flash`]):
/// `E_r` ≤ 1 mm and max joint error ≤ 5 mm; `ΔE_b`, `ΔJPD` and `B_s` are
/// reported, not bounded (infinite here).
pub const SMALL_FLASH_BOUNDS: Bounds = Bounds {
    e_r_mm: 1.0,
    max_err_mm: 5.0,
    delta_e_b_mm: f64::INFINITY,
    delta_jpd_mm: f64::INFINITY,
    b_s_max_abs: f64::INFINITY,
};

/// The flash the `small-flash` profile's `cmu25-paper` blob must fit:
/// 660 KB (660 · 1024 bytes), so that blob and runtime code leave at least
/// 256 KB of a 1 MB part to the application.
pub const SMALL_FLASH_BYTES: usize = 660 * 1024;

/// The layers the `small-flash` profile keeps at 16 bits: the encoder,
/// the heads' output layers, MLP2's last two layers (with all of MLP2 at 8
/// bits the refit prior's `B_s` is up to 2.3e-3 off on the golden cases
/// of `cmu25-paper`) and, of the input gates, only G-GRU1's `x_c` (the
/// other five at 8 bits, 24,320 bytes less than [`DEFAULT_INT16`]'s all
/// six, pay for `ggru1.h_c` at 8 bits instead of 4). On `cmu25-paper` the
/// golden cases' largest joint error is then 4.25 mm (6.82 with
/// `ggru1.h_c` at 4 bits and every `x_*` at 16); G-GRU1's `x_c` at 16 bits
/// rather than its `x_r` or `x_u` takes the calibration cases' worst `E_r`
/// from 1.04–1.06 mm to 0.77 mm (`docs/QUANT.md`).
pub const SMALL_FLASH_INT16: [&str; 6] = [
    "stgcn3",
    "ggru1.x_c",
    "ggru1.head.2",
    "ggru2.head.2",
    "mlp2.2",
    "mlp2.3",
];

/// The layers the `small-flash` profile stores as packed int4 (name
/// prefixes), chosen by the sensitivity search of `docs/QUANT.md`: every
/// recurrent gate but `ggru1.h_c` (the one whose int4 rounding alone costs
/// the most: 5.5 mm largest error) and G-GRU2's first two head layers.
pub const SMALL_FLASH_INT4: [&str; 5] = [
    "ggru1.h_r",
    "ggru1.h_u",
    "ggru2.h_",
    "ggru2.head.0",
    "ggru2.head.1",
];

/// The share of each bound the automatic policy aims for (headroom for
/// inputs beyond the traces).
pub const AUTO_MARGIN: f64 = 0.8;

/// The layer groups the automatic policy moves to 16 bits, in order, after
/// [`DEFAULT_INT16`]: the heads (whose output is `Δ` itself), then the
/// recurrent gates, then MLP2's layers from its output back. MLP2 alone
/// sets `B_s`, so a `B_s` miss moves its next layer first, whatever the
/// motion metrics say ([`quantize_auto`]).
pub const AUTO_GROUPS: [&str; 8] = [
    "ggru1.head",
    "ggru2.head",
    "ggru1.h_",
    "ggru2.h_",
    "mlp2.3",
    "mlp2.2",
    "mlp2.1",
    "mlp2.0",
];

impl Bounds {
    /// Whether `w` is within `share` of every bound.
    pub fn met(&self, w: &crate::host::Worst, share: f64) -> bool {
        w.e_r_mm <= share * self.e_r_mm
            && w.max_err_mm <= share * self.max_err_mm
            && w.delta_e_b_mm <= share * self.delta_e_b_mm
            && w.delta_jpd_mm <= share * self.delta_jpd_mm
            && w.b_s_max_abs <= share * self.b_s_max_abs
    }

    /// Each bound the worst case `w` misses, as `E_r 0.5120 mm > 0.3 mm`
    /// (empty: all met). A NaN misses.
    pub fn missed(&self, w: &crate::host::Worst) -> Vec<String> {
        let checks = [
            ("E_r", w.e_r_mm, self.e_r_mm, " mm"),
            ("max joint error", w.max_err_mm, self.max_err_mm, " mm"),
            ("|ΔE_b|", w.delta_e_b_mm, self.delta_e_b_mm, " mm"),
            ("|ΔJPD|", w.delta_jpd_mm, self.delta_jpd_mm, " mm"),
            ("B_s max abs", w.b_s_max_abs, self.b_s_max_abs, ""),
        ];
        checks
            .iter()
            .filter(|(_, got, bound, _)| got.is_nan() || got > bound)
            .map(|(name, got, bound, unit)| format!("{name} {got:.4}{unit} > {bound}{unit}"))
            .collect()
    }
}

/// The outcome of [`quantize_auto`].
#[derive(Clone, Debug)]
pub struct AutoResult {
    /// The chosen model.
    pub quantized: Quantized,
    /// Its policy.
    pub policy: Policy,
    /// Its blob.
    pub blob: Vec<u8>,
    /// Its accuracy on the calibration cases, against the float path.
    pub report: crate::host::VerifyReport,
    /// `(groups added, flash bytes, worst)` of every policy tried.
    pub tried: Vec<(String, usize, crate::host::Worst)>,
}

/// Quantizes with [`DEFAULT_INT16`], runs the runtime on every case of
/// `traces` and compares it with the Rust float path on the same inputs
/// ([`Calibration::float_traces`], run once), and moves [`AUTO_GROUPS`] to
/// 16 bits one at a time until the worst case is within [`AUTO_MARGIN`] of
/// [`BOUNDS`] (or every group is 16-bit). The next group is the first of
/// [`AUTO_GROUPS`] still at 8 bits, except that MLP2's next layer goes
/// first while `B_s` misses: only MLP2 computes `B_s`, and the motion
/// layers before it in the list cannot bring it in (the wider prior of
/// `cmu25-paper` needs `mlp2.2` and `mlp2.3` at 16 bits, +2.8 KB, which the
/// list's order reached only after +655 KB of heads and gates). Only the
/// cases' inputs are read. `B_s` is judged on the cases and on MLP2 alone
/// over [`crate::host::PRIOR_SEEDS`] ([`crate::host::prior_b_s_error`]),
/// the larger of the two.
pub fn quantize_auto(
    model: &ModelDir,
    folded: &Folded,
    ranges: &Ranges,
    traces: &Calibration,
    mut progress: impl FnMut(&str, usize, &crate::host::Worst),
) -> Result<AutoResult> {
    let reference = traces.float_traces(model)?;
    let prior_reference = crate::host::PriorReference::new(model, crate::host::PRIOR_SEEDS)?;
    let mut policy = Policy::default_int16();
    let mut tried = Vec::new();
    let mut added = String::from("default");
    loop {
        let quantized = quantize(model, folded, ranges.clone(), &policy)?;
        let blob = quantized.to_blob()?;
        let report = {
            let m = crate::host::load(&blob, &model.path)?;
            let mut report = crate::host::verify(&m, model, &reference)?;
            // B_s over many sampled skeletons, not only the calibration
            // file's few generation cases: on `cmu25-paper` four cases
            // passed with 6.6e-4 while a golden seed missed with 1.2e-3.
            let prior = crate::host::prior_b_s_error(&m, &prior_reference)?;
            let w = &mut report.worst.b_s_max_abs;
            *w = if prior.is_nan() { prior } else { w.max(prior) };
            report
        };
        progress(&added, blob.len(), &report.worst);
        tried.push((added.clone(), blob.len(), report.worst.clone()));
        let done = BOUNDS.met(&report.worst, AUTO_MARGIN);
        let b_s_misses = report.worst.b_s_max_abs.is_nan()
            || report.worst.b_s_max_abs > AUTO_MARGIN * BOUNDS.b_s_max_abs;
        let still_8 = |g: &&&str| !policy.int16.iter().any(|p| p == **g);
        let next = AUTO_GROUPS
            .iter()
            .filter(still_8)
            .find(|g| !b_s_misses || g.starts_with("mlp2"))
            .or_else(|| AUTO_GROUPS.iter().find(still_8));
        match next {
            Some(group) if !done => {
                policy.int16.push((*group).to_owned());
                added = format!("+{group}");
            }
            _ => {
                return Ok(AutoResult {
                    quantized,
                    policy,
                    blob,
                    report,
                    tried,
                })
            }
        }
    }
}
