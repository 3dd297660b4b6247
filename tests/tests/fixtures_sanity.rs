//! Sanity of the fixture data itself, independent of the float path.
//!
//! The templates are forward-kinematics output of rigid skeletons, so every
//! bone keeps its length over a clip. A template whose bone lengths wander
//! was written with its elements out of order (for instance a
//! non-C-contiguous numpy array saved as raw memory).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use interaug_exporter::files::{
    Calibration, Config, ModelDir, Templates, Traces, CALIBRATION_FILE, CONFIG_FILE,
    TEMPLATES_FILE, TRACES_FILE,
};
use interaug_exporter::metrics;
use interaug_tests::{fixtures_dir, model_dirs};

/// How much a template bone may change length over its clip (metres).
const RIGID: f64 = 1e-3;

#[test]
fn every_model_folder_loads() {
    let dirs = model_dirs();
    assert!(
        !dirs.is_empty(),
        "no model folder (with config.json) under {}",
        fixtures_dir().display()
    );
    for dir in dirs {
        ModelDir::load(&dir).unwrap_or_else(|e| panic!("{e}"));
    }
}

#[test]
fn templates_are_rigid_skeletons() {
    let mut problems = Vec::new();
    for dir in model_dirs() {
        // Only the config and the templates: this holds before any training.
        let config = Config::load(&dir.join(CONFIG_FILE)).unwrap_or_else(|e| panic!("{e}"));
        let templates =
            Templates::load(&dir.join(TEMPLATES_FILE), &config).unwrap_or_else(|e| panic!("{e}"));
        let parents = &config.parents;
        for tpl in templates.iter() {
            for (who, clip) in [("q_a", &tpl.q_a), ("q_b", &tpl.q_b)] {
                let first = metrics::bone_lengths(clip, 0, parents).unwrap();
                let mut spread = vec![(f64::INFINITY, f64::NEG_INFINITY); first.len()];
                for t in 0..clip.frames() {
                    for (s, len) in spread
                        .iter_mut()
                        .zip(metrics::bone_lengths(clip, t, parents).unwrap())
                    {
                        *s = (s.0.min(len), s.1.max(len));
                    }
                }
                let (bone, &(lo, hi)) = spread
                    .iter()
                    .enumerate()
                    .max_by(|a, b| (a.1 .1 - a.1 .0).total_cmp(&(b.1 .1 - b.1 .0)))
                    .unwrap();
                if hi - lo > RIGID {
                    let joint = bone + 1;
                    problems.push(format!(
                        "{}: template `{}.{who}`: bone {bone} ({} → {}) ranges over {lo:.4} … {hi:.4} m \
                         across frames; rigid skeletons keep their lengths, so the positions are \
                         out of order (e.g. a non-contiguous numpy array saved as raw memory)",
                        config.name,
                        tpl.name,
                        config.joint_names[config.parent(joint).unwrap_or(0)],
                        config.joint_names[joint],
                    ));
                }
            }
        }
    }
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}

/// The seeds the exporter calibrates MLP2 on (`quant::PRIOR_CALIBRATION_SEEDS`)
/// and those its automatic policy checks B_s on (`host::PRIOR_SEEDS`) are
/// none of the golden traces' seeds, nor the calibration file's, nor each
/// other's: the golden tests measure the blob on inputs the exporter never
/// saw, and the policy judges MLP2 on skeletons its ranges were not fitted to.
#[test]
fn prior_calibration_seeds_are_not_golden_seeds() {
    let prior = interaug_exporter::quant::PRIOR_CALIBRATION_SEEDS;
    let policy = interaug_exporter::host::PRIOR_SEEDS;
    assert!(
        policy.start > *prior.end() || policy.end <= *prior.start(),
        "host::PRIOR_SEEDS {policy:?} overlaps quant::PRIOR_CALIBRATION_SEEDS {prior:?}"
    );
    for dir in model_dirs() {
        let model = ModelDir::load(&dir).unwrap_or_else(|e| panic!("{e}"));
        let traces = Traces::load(&dir.join(TRACES_FILE), &model.config, &model.templates)
            .unwrap_or_else(|e| panic!("{e}"));
        let calibration =
            Calibration::load(&dir.join(CALIBRATION_FILE), &model.config, &model.templates)
                .unwrap_or_else(|e| panic!("{e}"));
        let seeds: Vec<(String, u64)> = traces
            .cases
            .iter()
            .map(|c| &c.info)
            .chain(calibration.cases.iter().map(|c| &c.info))
            .filter_map(|i| i.seed.map(|s| (i.name.clone(), s)))
            .collect();
        assert!(!seeds.is_empty(), "{}: no seeded case", dir.display());
        for (name, seed) in seeds {
            assert!(
                !prior.contains(&seed),
                "{}: case {name} uses seed {seed}, one of the exporter's MLP2 calibration seeds",
                dir.display()
            );
            assert!(
                !policy.contains(&seed),
                "{}: case {name} uses seed {seed}, one of the automatic policy's B_s seeds",
                dir.display()
            );
        }
    }
}
