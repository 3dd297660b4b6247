//! Golden tests of the quantized path: every fixture model with weights and
//! traces is exported (calibrate → fold → quantize → blob), loaded by the
//! runtime's `Model::from_blob`, run on every trace case, and compared with
//! the float traces under the accuracy bounds of the issue:
//!
//! | metric | bound |
//! |---|---|
//! | `E_r` (mean joint error, both characters, whole clip) | ≤ 0.3 mm |
//! | max joint error | ≤ 2 mm |
//! | `|ΔE_b|` | ≤ 0.2 mm |
//! | `|ΔJPD|` | ≤ 0.5 mm |
//! | `B_s` max abs error | ≤ 0.001 |
//!
//! Each bound is its own test; each prints the per-case values with their
//! max and RMS (`-- --nocapture`). The blob tests check that corrupt,
//! truncated, newer-version and oversized blobs give their own errors.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use interaug_exporter::files::{ModelDir, WEIGHTS_FILE};
use interaug_exporter::host::{self, CaseReport, HostModel};
use interaug_exporter::quant::{self, folded::Folded};
use interaug_runtime::error::{Capacity, Error, Module, Section, Where};
use interaug_runtime::format::{self, crc32, HEADER_LEN};
use interaug_runtime::sampler::{mix, GAMMA};
use interaug_runtime::Model;
use interaug_tests::{check_cases, traced_model_dirs, ModelCases};

/// One exported model and its verify report.
struct Exported {
    name: String,
    path: PathBuf,
    blob: Vec<u8>,
    cases: Vec<CaseReport>,
}

fn traced_models() -> Vec<PathBuf> {
    traced_model_dirs()
        .into_iter()
        .filter(|d| d.join(WEIGHTS_FILE).is_file())
        .collect()
}

/// Exports `path` as `interaug export` does by default (automatic int16
/// policy) and verifies it.
fn export(path: &Path) -> Exported {
    let dir = ModelDir::load(path).unwrap_or_else(|e| panic!("{e}"));
    // Calibrate and choose the int16 layers on the calibration inputs only; the
    // golden traces below are inputs the exporter never saw.
    let calibration = dir.calibration().unwrap_or_else(|e| panic!("{e}"));
    let folded = Folded::new(&dir.config, &dir.weights);
    let ranges = quant::calibrate(&dir, &folded, &calibration, |_, _| {});
    let auto = quant::quantize_auto(&dir, &folded, &ranges, &calibration, |added, bytes, w| {
        println!(
            "{}: policy {added}: {bytes} bytes, worst E_r {:.4} mm, max {:.4} mm",
            dir.config.name, w.e_r_mm, w.max_err_mm
        );
    })
    .unwrap_or_else(|e| panic!("{e}"));
    println!(
        "{}: int16 layers {}",
        dir.config.name,
        auto.policy.int16.join(", ")
    );
    let traces = dir.traces().unwrap_or_else(|e| panic!("{e}"));
    let report = {
        let model = host::load(&auto.blob, path).unwrap_or_else(|e| panic!("{e}"));
        host::verify(&model, &dir, &traces).unwrap_or_else(|e| panic!("{e}"))
    };
    Exported {
        name: dir.config.name.clone(),
        path: path.to_owned(),
        cases: report.cases,
        blob: auto.blob,
    }
}

/// Every traced model, exported and verified once per test binary.
fn exported() -> &'static [Exported] {
    static CELL: OnceLock<Vec<Exported>> = OnceLock::new();
    CELL.get_or_init(|| {
        let models = traced_models();
        assert!(
            !models.is_empty(),
            "no fixture model with weights and traces"
        );
        models.iter().map(|p| export(p)).collect()
    })
}

/// The small model's blob (the blob tests need just one).
fn small_blob() -> &'static [u8] {
    let all = exported();
    &all.iter()
        .find(|e| e.name == "cmu25-small")
        .unwrap_or(&all[0])
        .blob
}

fn check_bound(metric: &str, bound: f64, get: fn(&CaseReport) -> f64) {
    let models: Vec<ModelCases<'_>> = exported()
        .iter()
        .map(|e| ModelCases {
            name: &e.name,
            cases: &e.cases,
        })
        .collect();
    check_cases("", &models, metric, Some(bound), get);
}

#[test]
fn e_r_within_0_3_mm() {
    check_bound("e_r_mm", 0.3, |c| c.e_r_mm);
}

#[test]
fn max_joint_error_within_2_mm() {
    check_bound("max_err_mm", 2.0, |c| c.max_err_mm);
}

#[test]
fn delta_e_b_within_0_2_mm() {
    check_bound("delta_e_b_mm", 0.2, |c| c.delta_e_b_mm);
}

#[test]
fn delta_jpd_within_0_5_mm() {
    check_bound("delta_jpd_mm", 0.5, |c| c.delta_jpd_mm);
}

#[test]
fn b_s_within_0_001() {
    check_bound("b_s_max_abs", 0.001, |c| c.b_s_max_abs);
}

/// `B_s` within its bound over many sampled skeletons, not only the trace
/// files' few generation cases: MLP2 alone (`Model::skeleton_prior`) on
/// 512 seeds that neither the golden nor the calibration cases, MLP2's
/// range calibration nor the export's own check (`host::PRIOR_SEEDS`) use.
#[test]
fn b_s_within_0_001_over_512_sampled_skeletons() {
    for e in exported() {
        let dir = ModelDir::load(&e.path).unwrap();
        let model = host::load(&e.blob, &e.path).unwrap();
        let seeds = 7_000_000..7_000_512;
        assert!(seeds.start >= host::PRIOR_SEEDS.end || seeds.end <= host::PRIOR_SEEDS.start);
        let cal = quant::PRIOR_CALIBRATION_SEEDS;
        assert!(seeds.start > *cal.end() || seeds.end <= *cal.start());
        let reference = host::PriorReference::new(&dir, seeds).unwrap();
        let worst = host::prior_b_s_error(&model, &reference).unwrap();
        println!("{}: B_s max abs over 512 seeds {worst:.3e}", e.name);
        assert!(
            worst <= 0.001,
            "{}: B_s max abs {worst:.3e} > 0.001",
            e.name
        );
    }
}

/// `Model::skeleton_prior` gives exactly the `B_s` a generation uses.
#[test]
fn skeleton_prior_is_generations_b_s() {
    use interaug_runtime::Latents;
    struct Scales(Vec<i16>, u8);
    impl interaug_runtime::FrameSink for Scales {
        fn bone_scales(&mut self, b_s: &[i16], frac: u8) {
            self.0 = b_s.to_vec();
            self.1 = frac;
        }
        fn frame(&mut self, _: interaug_runtime::Character, _: u32, _: &[i16]) {}
    }
    let blob = small_blob();
    let model = HostModel::from_blob(blob).unwrap();
    let mut ws = host::workspace();
    let bones = model.sizes().joints - 1;
    for seed in [0u64, 17, 123_456] {
        let mut b_s = vec![0i16; bones];
        let frac = model
            .skeleton_prior(&mut ws, Latents::Seeded(seed), &mut b_s)
            .unwrap();
        let mut sink = Scales(Vec::new(), 0);
        model
            .generate(&mut ws, 0, Latents::Seeded(seed), &mut sink)
            .unwrap();
        assert_eq!((b_s, frac), (sink.0, sink.1), "seed {seed}");
    }
    // The wrong length is an error, not a short write.
    let mut short = vec![0i16; bones - 1];
    assert!(model
        .skeleton_prior(&mut ws, Latents::Seeded(0), &mut short)
        .is_err());
}

#[test]
fn blob_round_trips_through_the_loader() {
    let blob = small_blob();
    let model = HostModel::from_blob(blob).unwrap();
    // Writing the parsed records again gives the same bytes.
    let (config, tensors) = format::parse(blob).unwrap();
    let mut again = vec![0u8; blob.len() + 1024];
    let n = format::write(&config, &tensors, &mut again).unwrap();
    assert_eq!(&again[..n], blob);
    // Zero copy: the weights point into the blob.
    let w = model.tensors().ggru1.h[0].weight.as_ptr() as usize;
    let start = blob.as_ptr() as usize;
    assert!(w >= start && w < start + blob.len());
    assert_eq!(model.flash_bytes(), blob.len());
}

fn with_crc(mut blob: Vec<u8>) -> Vec<u8> {
    let crc = crc32(&blob[HEADER_LEN..]);
    blob[12..16].copy_from_slice(&crc.to_le_bytes());
    blob
}

fn load_err(blob: &[u8]) -> Error {
    match HostModel::from_blob(blob) {
        Ok(_) => panic!("the blob should be rejected"),
        Err(e) => e,
    }
}

#[test]
fn truncated_blob_is_truncated() {
    let blob = small_blob();
    let n = blob.len() as u32;
    assert_eq!(
        load_err(&blob[..blob.len() - 1]),
        Error::Truncated {
            needed: n,
            got: n - 1
        }
    );
    assert_eq!(
        load_err(&blob[..10]),
        Error::Truncated {
            needed: 16,
            got: 10
        }
    );
    let mut longer = blob.to_vec();
    longer.push(0);
    assert_eq!(
        load_err(&longer),
        Error::TrailingBytes {
            expected: n,
            got: n + 1
        }
    );
}

#[test]
fn corrupt_payload_fails_the_crc() {
    let mut blob = small_blob().to_vec();
    let at = blob.len() / 2;
    blob[at] ^= 0x10;
    match load_err(&blob) {
        Error::BadCrc { stored, computed } => {
            assert_ne!(stored, computed);
            assert_eq!(computed, crc32(&blob[HEADER_LEN..]));
        }
        e => panic!("expected BadCrc, got {e:?}"),
    }
    let mut magic = small_blob().to_vec();
    magic[0] = b'X';
    assert_eq!(load_err(&magic), Error::BadMagic { found: *b"XAUG" });
}

#[test]
fn newer_version_is_its_own_error() {
    let mut blob = small_blob().to_vec();
    blob[4..6].copy_from_slice(&(format::FORMAT_VERSION + 1).to_le_bytes());
    let e = load_err(&blob);
    assert_eq!(
        e,
        Error::NewerVersion {
            found: format::FORMAT_VERSION + 1,
            supported: format::FORMAT_VERSION
        }
    );
    assert!(e.to_string().contains("newer"), "{e}");
}

#[test]
fn oversized_model_does_not_fit_a_small_workspace() {
    let blob = small_blob();
    let (config, tensors) = format::parse(blob).unwrap();
    let s = format::validate(&config, &tensors, usize::MAX, usize::MAX).unwrap();
    let e = match Model::<1000, 10_000>::from_blob(blob) {
        Ok(_) => panic!("should not fit"),
        Err(e) => e,
    };
    assert_eq!(
        e,
        Error::Capacity {
            what: Capacity::WorkspaceI16,
            needed: s.workspace_i16() as u32,
            capacity: 1000
        }
    );
    // Exactly enough fits.
    assert!(Model::<{ 1 << 16 }, 400>::from_blob(blob).is_ok());
    assert!(matches!(
        Model::<{ 1 << 16 }, 399>::from_blob(blob),
        Err(Error::Capacity {
            what: Capacity::WorkspaceI32,
            needed: 400,
            capacity: 399
        })
    ));
}

#[test]
fn wrong_shape_and_length_are_reported_with_the_layer() {
    let blob = small_blob();
    let (config, mut tensors) = format::parse(blob).unwrap();
    tensors.ggru1.h[1].outputs += 1;
    let mut out = vec![0u8; blob.len() + 1024];
    let n = format::write(&config, &tensors, &mut out).unwrap();
    let e = load_err(&out[..n]);
    let h = config.hidden;
    assert_eq!(
        e,
        Error::WrongShape {
            at: Where {
                module: Module::Ggru1,
                layer: 5
            },
            expected: [h, h],
            found: [h + 1, h]
        }
    );
    let (config, mut tensors) = format::parse(blob).unwrap();
    let short = &tensors.stgcn3.blocks[2].tconv.bias[..4];
    tensors.stgcn3.blocks[2].tconv.bias = short;
    let n = format::write(&config, &tensors, &mut out).unwrap();
    assert_eq!(
        load_err(&out[..n]),
        Error::WrongLength {
            at: Where {
                module: Module::Stgcn3,
                layer: 9
            },
            expected: 4 * u32::from(config.condition),
            got: 4
        }
    );
    let (mut config, tensors) = format::parse(blob).unwrap();
    config.workspace_bytes += 2;
    let n = format::write(&config, &tensors, &mut out).unwrap();
    assert!(matches!(
        load_err(&out[..n]),
        Error::WorkspaceMismatch { .. }
    ));
}

#[test]
fn garbage_payload_with_a_valid_crc_is_malformed() {
    let blob = small_blob();
    let mut b = blob[..HEADER_LEN + 40].to_vec();
    b[8..12].copy_from_slice(&40u32.to_le_bytes());
    for (i, v) in b[HEADER_LEN..].iter_mut().enumerate() {
        *v = 0xFF - i as u8;
    }
    let e = load_err(&with_crc(b));
    assert!(
        matches!(
            e,
            Error::Malformed {
                section: Section::Config | Section::Tensors
            } | Error::Capacity { .. }
        ),
        "{e:?}"
    );
}

/// Byte flips and truncations with the CRC fixed up never panic the
/// loader (a seeded smoke version of the fuzz target).
#[test]
fn from_blob_never_panics() {
    let blob = small_blob();
    let mut state = 0x1234_5678_9ABC_DEF0u64;
    let mut next = || {
        state = state.wrapping_add(GAMMA);
        mix(state)
    };
    // Flips in the first 4 KiB (headers of every record live there).
    let span = blob.len().min(4096) - HEADER_LEN;
    let mut rejected = 0;
    for _ in 0..400 {
        let mut b = blob.to_vec();
        let at = HEADER_LEN + (next() as usize) % span;
        b[at] ^= 1 << (next() % 8);
        let b = with_crc(b);
        if HostModel::from_blob(&b).is_err() {
            rejected += 1;
        }
    }
    for _ in 0..100 {
        let cut = HEADER_LEN + (next() as usize) % (blob.len() - HEADER_LEN);
        let mut b = blob[..cut].to_vec();
        b[8..12].copy_from_slice(&((cut - HEADER_LEN) as u32).to_le_bytes());
        assert!(HostModel::from_blob(&with_crc(b)).is_err());
    }
    // Most flips land in weight bytes, which any value makes valid.
    println!("{rejected} of 400 single-bit flips rejected, none panicked");
}

/// The runtime's integer outputs for one fixed case, pinned: any numeric
/// change (kernels, quantizer, rounding) shows up here in review. Update
/// the constants when the change is intended (and when the fixtures are
/// regenerated).
#[test]
fn integer_output_snapshot() {
    let all = exported();
    let Some(e) = all.iter().find(|e| e.name == "cmu25-small") else {
        panic!("the snapshot is of cmu25-small");
    };
    let model = HostModel::from_blob(&e.blob).unwrap();
    let mut ws = host::workspace();
    let mut crc_input = Vec::new();
    let mut first = Vec::new();
    let mut sink = |who: interaug_runtime::Character, t: u32, frame: &[i16]| {
        if t == 0 && who == interaug_runtime::Character::A {
            first.extend_from_slice(&frame[..6]);
        }
        crc_input.extend(frame.iter().flat_map(|v| v.to_le_bytes()));
    };
    let tpl = model.template_index("pull").unwrap();
    model
        .generate(
            &mut ws,
            tpl,
            interaug_runtime::Latents::Seeded(133),
            &mut sink,
        )
        .unwrap();
    let crc = crc32(&crc_input);
    println!(
        "blob crc {:#010x}, output crc {crc:#010x}, first A values {first:?}",
        crc32(&e.blob[HEADER_LEN..])
    );
    assert_eq!((crc, first.as_slice()), SNAPSHOT, "integer outputs changed");
}

/// `(CRC-32 of all emitted frames' i16 LE bytes, first 6 values of A's
/// frame 0)` of `generate`, template `pull`, seed 133 on `cmu25-small`.
const SNAPSHOT: (u32, &[i16]) = (0x7324_4fdd, &[240, 8169, 5356, 240, 8169, 5356]);
