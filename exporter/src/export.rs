//! The export pipeline of `interaug export` and `interaug demo`: calibrate
//! on the inputs of a calibration file, fold, quantize (the automatic int8/int16 policy of
//! [`quant::quantize_auto`] or a given one) and write the blob's bytes,
//! checked by the runtime's own loader.

use std::path::Path;

use crate::error::Result;
use crate::files::{Calibration, ModelDir, Traces};
use crate::host::Worst;
use crate::progress::Progress;
use crate::quant::{self, folded::Folded, Policy, Quantized};
use crate::safe_write::OutputSet;

/// Which layers keep 16-bit weights.
#[derive(Clone, Debug)]
pub enum Int16 {
    /// [`quant::quantize_auto`]: the defaults, then more groups until the
    /// accuracy bounds hold with headroom on the calibration cases.
    Auto,
    /// Exactly this policy.
    Fixed(Policy),
}

impl Int16 {
    /// Whether this is [`Int16::Auto`].
    pub fn is_auto(&self) -> bool {
        matches!(self, Int16::Auto)
    }

    /// From the `--int16` list: empty or `auto` → [`Int16::Auto`], `none`
    /// → all int8, otherwise the given name prefixes.
    pub fn from_args(args: &[String]) -> Self {
        if args.is_empty() || args.iter().any(|p| p == "auto") {
            Int16::Auto
        } else if args.iter().any(|p| p == "none") {
            Int16::Fixed(Policy::all_int8())
        } else {
            Int16::Fixed(Policy {
                int16: args.to_vec(),
                int4: Vec::new(),
            })
        }
    }
}

/// One policy tried by [`Int16::Auto`].
#[derive(Clone, Debug)]
pub struct Tried {
    /// The group it added (`default` first).
    pub added: String,
    /// Blob bytes with it.
    pub bytes: usize,
    /// Worst accuracy on the calibration cases.
    pub worst: Worst,
}

/// An exported model.
#[derive(Clone, Debug)]
pub struct Exported {
    /// The quantized model (for its table and sizes).
    pub quantized: Quantized,
    /// The blob's bytes.
    pub blob: Vec<u8>,
    /// The layer prefixes that kept 16-bit weights.
    pub int16: Vec<String>,
    /// For [`Int16::Auto`]: whether the chosen blob meets
    /// [`quant::BOUNDS`] on the calibration cases.
    pub bounds_met: Option<bool>,
    /// Seconds of calibration.
    pub calibration_s: f64,
}

/// Calibrates `model` on the inputs of `traces`, quantizes it under `int16` and returns
/// the blob (already accepted by the runtime's loader; `out` names it in
/// that loader's errors). `calibration` counts the calibration cases;
/// `on_policy` hears each policy [`Int16::Auto`] tries.
pub fn export(
    model: &ModelDir,
    traces: &Calibration,
    int16: &Int16,
    out: &Path,
    mut calibration: Progress,
    mut on_policy: impl FnMut(&Tried),
) -> Result<Exported> {
    let folded = Folded::new(&model.config, &model.weights);
    // A policy with int4 layers rounds them with error feedback, which
    // needs the second moments of their inputs.
    let moments = matches!(int16, Int16::Fixed(p) if !p.int4.is_empty());
    let ranges = quant::calibrate_with(model, &folded, traces, moments, |i, n| {
        calibration.set(i, n)
    });
    let calibration_s = calibration.finish();
    let (quantized, blob, int16, bounds_met) = match int16 {
        Int16::Auto => {
            let auto = quant::quantize_auto(model, &folded, &ranges, traces, |added, bytes, w| {
                on_policy(&Tried {
                    added: added.to_owned(),
                    bytes,
                    worst: w.clone(),
                });
            })?;
            let met = quant::BOUNDS.met(&auto.report.worst, 1.0);
            (auto.quantized, auto.blob, auto.policy.int16, Some(met))
        }
        Int16::Fixed(policy) => {
            let q = quant::quantize(model, &folded, ranges, policy)?;
            let blob = q.to_blob()?;
            (q, blob, policy.int16.clone(), None)
        }
    };
    // The runtime's own loader must accept what we wrote.
    crate::host::load(&blob, out)?;
    Ok(Exported {
        quantized,
        blob,
        int16,
        bounds_met,
        calibration_s,
    })
}

/// Stages the blob `bytes` for `path` (its folder created if missing).
pub fn write_blob(out: &mut OutputSet, path: &Path, bytes: &[u8]) -> Result<()> {
    out.stage(path, bytes)
}

/// [`crate::host::verify`] case by case, counting on `progress`: the
/// fixed-point runtime on every trace case against the float traces.
pub fn verify_traces(
    model: &crate::host::HostModel<'_>,
    dir: &ModelDir,
    traces: &Traces,
    mut progress: Progress,
) -> Result<crate::host::VerifyReport> {
    let mut cases = Vec::with_capacity(traces.cases.len());
    let mut worst = Worst::default();
    let n = traces.cases.len();
    for (i, case) in traces.cases.iter().enumerate() {
        let one = Traces {
            cases: vec![case.clone()],
        };
        let r = crate::host::verify(model, dir, &one)?;
        let w = &r.worst;
        worst.e_r_mm = worst.e_r_mm.max(w.e_r_mm);
        worst.max_err_mm = worst.max_err_mm.max(w.max_err_mm);
        worst.delta_e_b_mm = worst.delta_e_b_mm.max(w.delta_e_b_mm);
        worst.delta_jpd_mm = worst.delta_jpd_mm.max(w.delta_jpd_mm);
        worst.b_s_max_abs = worst.b_s_max_abs.max(w.b_s_max_abs);
        cases.extend(r.cases);
        progress.set(i + 1, n);
    }
    progress.finish();
    Ok(crate::host::VerifyReport { cases, worst })
}
