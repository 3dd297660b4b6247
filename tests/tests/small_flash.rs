//! The `small-flash` export profile (`interaug export --profile
//! small-flash`, `docs/QUANT.md`), made for the paper-size model: the
//! `cmu25-paper` fixture is exported as that command does (calibration
//! inputs only, [`Policy::small_flash`]), loaded by the runtime, run on
//! every golden trace case and compared with the float traces under the
//! profile's bounds (`cmu25-small`, whose default blob is 277 KB, is not
//! held to them: `docs/QUANT.md` gives its figures):
//!
//! | metric | bound |
//! |---|---|
//! | `E_r` (mean joint error, both characters, whole clip) | ≤ 1 mm |
//! | max joint error | ≤ 5 mm |
//! | `cmu25-paper`'s blob | ≤ 675 840 bytes (660 KB) |
//!
//! The shipped `cmu25-paper` reaches E_r 0.75 mm and 4.25 mm on these
//! cases at 675,060 bytes (`docs/QUANT.md`, "The small-flash profile"). On
//! the calibration cases, from which the export chooses nothing but
//! measures its own check, the largest error is 5.13 mm, so `interaug
//! export` still warns there.
//!
//! `ΔE_b`, `ΔJPD` and `B_s` are printed (`-- --nocapture`), not bounded.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::PathBuf;
use std::sync::OnceLock;

use interaug_exporter::export::{self, Int16};
use interaug_exporter::files::{ModelDir, WEIGHTS_FILE};
use interaug_exporter::host::{self, CaseReport};
use interaug_exporter::progress::Progress;
use interaug_exporter::quant::{Policy, SMALL_FLASH_BOUNDS, SMALL_FLASH_BYTES};
use interaug_runtime::format;
use interaug_tests::{check_cases, traced_model_dirs, ModelCases};

/// The model whose blob the profile must fit into [`SMALL_FLASH_BYTES`].
const PAPER: &str = "cmu25-paper";

struct Exported {
    name: String,
    blob: Vec<u8>,
    cases: Vec<CaseReport>,
}

fn exported() -> &'static [Exported] {
    static CELL: OnceLock<Vec<Exported>> = OnceLock::new();
    CELL.get_or_init(|| {
        let models: Vec<PathBuf> = traced_model_dirs()
            .into_iter()
            .filter(|d| d.join(WEIGHTS_FILE).is_file() && d.ends_with(PAPER))
            .collect();
        assert!(
            !models.is_empty(),
            "no {PAPER} fixture with weights and traces"
        );
        models
            .iter()
            .map(|path| {
                let dir = ModelDir::load(path).unwrap_or_else(|e| panic!("{e}"));
                let calibration = dir.calibration().unwrap_or_else(|e| panic!("{e}"));
                let e = export::export(
                    &dir,
                    &calibration,
                    &Int16::Fixed(Policy::small_flash()),
                    path,
                    Progress::quiet("calibrating", calibration.cases.len(), "cases"),
                    |_| {},
                )
                .unwrap_or_else(|e| panic!("{e}"));
                let traces = dir.traces().unwrap_or_else(|e| panic!("{e}"));
                let report = {
                    let model = host::load(&e.blob, path).unwrap_or_else(|e| panic!("{e}"));
                    host::verify(&model, &dir, &traces).unwrap_or_else(|e| panic!("{e}"))
                };
                println!(
                    "{}: small-flash blob {} bytes",
                    dir.config.name,
                    e.blob.len()
                );
                Exported {
                    name: dir.config.name.clone(),
                    blob: e.blob,
                    cases: report.cases,
                }
            })
            .collect()
    })
}

/// Prints every case's value of `metric` with the max and RMS; with a
/// bound, fails on each case above it (or NaN).
fn check(metric: &str, bound: Option<f64>, get: fn(&CaseReport) -> f64) {
    let models: Vec<ModelCases<'_>> = exported()
        .iter()
        .map(|e| ModelCases {
            name: &e.name,
            cases: &e.cases,
        })
        .collect();
    check_cases("small-flash ", &models, metric, bound, get);
}

#[test]
fn e_r_within_1_mm() {
    assert_eq!(SMALL_FLASH_BOUNDS.e_r_mm, 1.0);
    check("e_r_mm", Some(SMALL_FLASH_BOUNDS.e_r_mm), |c| c.e_r_mm);
}

#[test]
fn max_joint_error_within_5_mm() {
    assert_eq!(SMALL_FLASH_BOUNDS.max_err_mm, 5.0);
    check("max_err_mm", Some(SMALL_FLASH_BOUNDS.max_err_mm), |c| {
        c.max_err_mm
    });
}

/// Reported, not bounded by the profile.
#[test]
fn reports_delta_e_b_delta_jpd_and_b_s() {
    check("delta_e_b_mm", None, |c| c.delta_e_b_mm);
    check("delta_jpd_mm", None, |c| c.delta_jpd_mm);
    check("b_s_max_abs", None, |c| c.b_s_max_abs);
}

#[test]
fn paper_blob_fits_660_kb() {
    assert_eq!(SMALL_FLASH_BYTES, 675_840);
    let paper = exported()
        .iter()
        .find(|e| e.name == PAPER)
        .unwrap_or_else(|| panic!("no {PAPER} fixture with weights and traces"));
    println!("{PAPER}: small-flash blob {} bytes", paper.blob.len());
    assert!(
        paper.blob.len() <= SMALL_FLASH_BYTES,
        "{PAPER}: the small-flash blob is {} bytes, above {SMALL_FLASH_BYTES}",
        paper.blob.len()
    );
}

/// The blob holds the profile's widths: the layers it names int4 are
/// `bits = 4` records, the others keep their 8 or 16 bits.
#[test]
fn layers_have_the_profile_widths() {
    let policy = Policy::small_flash();
    for e in exported() {
        let (_, t) = format::parse(&e.blob).unwrap();
        let mut int4 = 0;
        for (k, g) in [t.ggru1, t.ggru2].iter().enumerate() {
            let p = format!("ggru{}", k + 1);
            let named = [
                ("x_r", &g.x[0]),
                ("x_u", &g.x[1]),
                ("x_c", &g.x[2]),
                ("h_r", &g.h[0]),
                ("h_u", &g.h[1]),
                ("h_c", &g.h[2]),
                ("head.0", &g.head[0]),
                ("head.1", &g.head[1]),
                ("head.2", &g.head[2]),
            ];
            for (n, l) in named {
                let name = format!("{p}.{n}");
                assert_eq!(l.bits, policy.bits(&name), "{}: {name}", e.name);
                int4 += usize::from(l.bits == 4);
            }
        }
        for (i, l) in t.mlp2.layers.iter().enumerate() {
            let name = format!("mlp2.{i}");
            assert_eq!(l.bits, policy.bits(&name), "{}: {name}", e.name);
        }
        assert!(int4 > 0, "{}: no int4 layer", e.name);
    }
}
