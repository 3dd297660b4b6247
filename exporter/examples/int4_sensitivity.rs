//! The sensitivity search behind the `small-flash` profile
//! (`docs/QUANT.md`): on a model folder (default `fixtures/cmu25-paper`),
//! from the int16 layers of the default export's policy (`ggru1.head.0/1`
//! at int8), each candidate layer alone at int4, then the cumulative sets,
//! each run on the calibration cases against the float path (the golden
//! traces stay unseen, as in `interaug export`).
//!
//! ```text
//! cargo run --release -p interaug-exporter --example int4_sensitivity [-- MODEL_DIR]
//! ```
#![allow(clippy::print_stdout)]

use std::path::PathBuf;

use interaug_exporter::files::ModelDir;
use interaug_exporter::quant::{self, folded::Folded, Policy, DEFAULT_INT16};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir = std::env::args_os()
        .nth(1)
        .map_or_else(|| PathBuf::from("fixtures/cmu25-paper"), PathBuf::from);
    let model = ModelDir::load(&dir)?;
    let calibration = model.calibration()?;
    let folded = Folded::new(&model.config, &model.weights);
    let ranges = quant::calibrate_with(&model, &folded, &calibration, true, |_, _| {});
    let mut nearest = ranges.clone();
    nearest.moments = None;
    let only: Option<usize> = std::env::var("INT4_SET").ok().and_then(|v| v.parse().ok());
    let reference = calibration.float_traces(&model)?;
    let p = |s: &[&str]| s.iter().map(|s| (*s).to_owned()).collect::<Vec<_>>();
    let singles = [
        "ggru1.h_r",
        "ggru1.h_u",
        "ggru1.h_c",
        "ggru2.h_r",
        "ggru2.h_u",
        "ggru2.h_c",
        "ggru1.head.0",
        "ggru1.head.1",
        "ggru2.head.0",
        "ggru2.head.1",
        "mlp2.0",
    ];
    let mut sets: Vec<Vec<String>> = vec![Vec::new()];
    sets.extend(singles.iter().map(|s| p(&[s])));
    sets.push(p(&["ggru1.h_"]));
    sets.push(p(&["ggru2.h_"]));
    sets.push(p(&["ggru1.h_", "ggru2.h_"]));
    sets.push(p(&["ggru1.h_", "ggru2.h_", "ggru2.head.0", "ggru2.head.1"]));
    sets.push(p(&["ggru1.h_", "ggru2.h_", "ggru1.head.0", "ggru1.head.1"]));
    sets.push(p(&["ggru1.h_", "ggru2.h_", "ggru1.head.0", "ggru2.head.0"]));
    sets.push(p(&["ggru1.h_", "ggru2.h_", "ggru1.head.", "ggru2.head."]));
    println!(
        "| int4 layers | rounding | blob bytes | E_r mm | max mm | ΔE_b mm | ΔJPD mm | B_s |\n|---|---|---|---|---|---|---|---|"
    );
    for (n, int4) in sets.into_iter().enumerate() {
        if only.is_some_and(|o| o != n) {
            continue;
        }
        for (rounding, r) in [("nearest", &nearest), ("feedback", &ranges)] {
            if int4.is_empty() && rounding == "feedback" {
                continue;
            }
            let policy = Policy {
                int16: p(&DEFAULT_INT16),
                int4: int4.clone(),
            };
            let q = quant::quantize(&model, &folded, r.clone(), &policy)?;
            let blob = q.to_blob()?;
            let m = interaug_exporter::host::load(&blob, &dir)?;
            let w = interaug_exporter::host::verify(&m, &model, &reference)?.worst;
            let name = if int4.is_empty() {
                "none".to_owned()
            } else {
                int4.join(", ")
            };
            println!(
                "| {name} | {rounding} | {} | {:.3} | {:.3} | {:.3} | {:.3} | {:.1e} |",
                blob.len(),
                w.e_r_mm,
                w.max_err_mm,
                w.delta_e_b_mm,
                w.delta_jpd_mm,
                w.b_s_max_abs
            );
        }
    }
    Ok(())
}
