//! Malformed model files give specific, readable errors, never a panic.
//!
//! Each test copies a fixture model folder into a temp dir, breaks one thing
//! (drops a key, changes a shape or dtype, edits config.json, writes garbage,
//! truncates) and checks the error variant and that its message names the
//! file, the key and the shapes.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::Path;

use interaug_exporter::files::{
    Calibration, Config, LatentSource, ModelDir, Templates, TraceCase, Traces, Weights,
    CALIBRATION_FILE, CONFIG_FILE, TEMPLATES_FILE, TRACES_FILE, WEIGHTS_FILE,
};
use interaug_exporter::float::{Latents, Task};
use interaug_exporter::quant::{self, folded::Folded};
use interaug_exporter::Error;
use interaug_tests::{any_model_dir, rewrite_safetensors, write_safetensors, OwnedTensor, TempDir};
use safetensors::Dtype;
use serde_json::Value;

/// A temp copy of the fixture model and its (valid) config.
fn copy() -> (TempDir, Config) {
    let src = any_model_dir();
    let dir = TempDir::copy_of(&src, "file-errors");
    let config = Config::load(&dir.join(CONFIG_FILE)).unwrap();
    (dir, config)
}

fn load_err(dir: &Path) -> Error {
    match ModelDir::load(dir) {
        Ok(_) => panic!("loading {} should fail", dir.display()),
        Err(e) => e,
    }
}

fn edit_config(dir: &TempDir, edit: impl FnOnce(&mut serde_json::Map<String, Value>)) {
    let path = dir.join(CONFIG_FILE);
    let mut value: Value = serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
    edit(value.as_object_mut().unwrap());
    std::fs::write(&path, serde_json::to_vec_pretty(&value).unwrap()).unwrap();
}

fn assert_mentions(e: &Error, needles: &[&str]) {
    let msg = e.to_string();
    for n in needles {
        assert!(msg.contains(n), "message {msg:?} does not mention {n:?}");
    }
}

// ---- the fixture itself loads ----

#[test]
fn the_fixture_loads() {
    let dir = any_model_dir();
    let model = ModelDir::load(&dir).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(model.templates.len(), model.config.templates.len());
}

// ---- missing files ----

#[test]
fn missing_files_name_the_path() {
    for file in [CONFIG_FILE, WEIGHTS_FILE, TEMPLATES_FILE] {
        let (dir, _) = copy();
        std::fs::remove_file(dir.join(file)).unwrap();
        let e = load_err(dir.path());
        match &e {
            Error::Io { path, .. } => assert_eq!(path, &dir.join(file)),
            other => panic!("{file}: expected Error::Io, got {other:?}"),
        }
        assert_mentions(&e, &[file, "cannot read"]);
    }
}

// ---- config.json ----

#[test]
fn garbage_config_is_a_json_error() {
    let (dir, _) = copy();
    std::fs::write(dir.join(CONFIG_FILE), b"{ \"joints\": 25, oops").unwrap();
    let e = load_err(dir.path());
    assert!(
        matches!(
            e,
            Error::Json {
                what: "config.json",
                ..
            }
        ),
        "{e:?}"
    );
    assert_mentions(&e, &["config.json", "line 1"]);
}

#[test]
fn missing_config_field_is_named() {
    let (dir, _) = copy();
    edit_config(&dir, |c| {
        c.remove("hidden");
    });
    let e = load_err(dir.path());
    assert!(matches!(e, Error::Json { .. }), "{e:?}");
    assert_mentions(&e, &["missing field `hidden`"]);
}

#[test]
fn wrongly_typed_config_field_is_a_json_error() {
    let (dir, _) = copy();
    edit_config(&dir, |c| {
        c.insert("hidden".into(), Value::String("sixty-four".into()));
    });
    let e = load_err(dir.path());
    assert!(matches!(e, Error::Json { .. }), "{e:?}");
    assert_mentions(&e, &["sixty-four"]);
}

#[test]
fn config_hidden_disagreeing_with_weights() {
    let (dir, config) = copy();
    let wrong = config.hidden * 4;
    edit_config(&dir, |c| {
        c.insert("hidden".into(), wrong.into());
    });
    let e = load_err(dir.path());
    match &e {
        Error::ConfigMismatch {
            field,
            config: c,
            key,
            found,
            implied,
            ..
        } => {
            assert_eq!(*field, "hidden");
            assert_eq!(*c, wrong);
            assert_eq!(key, "ggru1.w_g");
            assert_eq!(found, &vec![config.hidden, config.hidden]);
            assert_eq!(*implied, config.hidden);
        }
        other => panic!("expected ConfigMismatch, got {other:?}"),
    }
    let h = config.hidden;
    assert_mentions(
        &e,
        &[
            &format!("hidden = {wrong}"),
            "ggru1.w_g",
            &format!("[{h}, {h}]"),
            &format!("implies hidden = {h}"),
        ],
    );
}

#[test]
fn every_config_size_is_checked_against_the_weights() {
    for (field, key) in [
        ("joints", "ggru1.adjacency"),
        ("skeleton_latent", "mlp2.0.weight"),
        ("condition", "stgcn3.blocks.0.w"),
    ] {
        let (dir, config) = copy();
        let value = match field {
            "joints" => config.joints,
            "skeleton_latent" => config.skeleton_latent,
            _ => config.condition,
        };
        edit_config(&dir, |c| {
            c.insert(field.into(), (value + 1).into());
            if field == "joints" {
                // Keep the config self-consistent so only the weights disagree.
                let mut parents = config.parents.clone();
                parents.push(0);
                let mut names = config.joint_names.clone();
                names.push("Extra".into());
                c.insert("parents".into(), serde_json::to_value(parents).unwrap());
                c.insert("joint_names".into(), serde_json::to_value(names).unwrap());
            }
        });
        let e = load_err(dir.path());
        match &e {
            Error::ConfigMismatch {
                field: f, key: k, ..
            } => {
                assert_eq!((*f, k.as_str()), (field, key));
            }
            other => panic!("{field}: expected ConfigMismatch, got {other:?}"),
        }
        assert_mentions(&e, &[field, key]);
    }
}

#[test]
fn temporal_kernel_and_block_count_are_checked_against_the_weights() {
    let (dir, config) = copy();
    edit_config(&dir, |c| {
        c.insert(
            "temporal_kernel".into(),
            (config.temporal_kernel + 2).into(),
        );
    });
    let e = load_err(dir.path());
    assert!(
        matches!(
            &e,
            Error::ConfigMismatch {
                field: "temporal_kernel",
                ..
            }
        ),
        "{e:?}"
    );

    let (dir, config) = copy();
    edit_config(&dir, |c| {
        let mut strides = config.strides.clone();
        strides.pop();
        c.insert("strides".into(), serde_json::to_value(strides).unwrap());
    });
    let e = load_err(dir.path());
    assert!(
        matches!(
            &e,
            Error::ConfigMismatch {
                field: "strides.len()",
                ..
            }
        ),
        "{e:?}"
    );
}

#[test]
fn parents_must_point_to_earlier_joints() {
    // An "unknown" parent (past the end), a forward reference, a self loop,
    // and a root that is not -1.
    for (joint, parent) in [(3usize, 99i64), (3, 7), (5, 5), (0, 0), (4, -1), (2, -7)] {
        let (dir, config) = copy();
        edit_config(&dir, |c| {
            let mut parents = config.parents.clone();
            parents[joint] = parent;
            c.insert("parents".into(), serde_json::to_value(parents).unwrap());
        });
        let e = load_err(dir.path());
        match &e {
            Error::Parents {
                joint: j,
                parent: p,
                ..
            } => assert_eq!((*j, *p), (joint, parent)),
            other => panic!("parents[{joint}] = {parent}: expected Error::Parents, got {other:?}"),
        }
        assert_mentions(&e, &[&format!("parents[{joint}] = {parent}")]);
    }
}

#[test]
fn inconsistent_config_fields_are_named() {
    type Edit = Box<dyn Fn(&mut serde_json::Map<String, Value>, &Config)>;
    let cases: Vec<(&str, Edit)> = vec![
        (
            "parents",
            Box::new(|c, cfg| {
                let mut p = cfg.parents.clone();
                p.pop();
                c.insert("parents".into(), serde_json::to_value(p).unwrap());
            }),
        ),
        (
            "joint_names",
            Box::new(|c, _| {
                c.insert("joint_names".into(), serde_json::json!(["Hips"]));
            }),
        ),
        (
            "temporal_kernel",
            Box::new(|c, _| {
                c.insert("temporal_kernel".into(), 4.into());
            }),
        ),
        (
            "strides",
            Box::new(|c, _| {
                c.insert("strides".into(), serde_json::json!([1, 0, 2, 2, 1]));
            }),
        ),
        (
            "contact_pairs",
            Box::new(|c, cfg| {
                c.insert("contact_pairs".into(), serde_json::json!([[0, cfg.joints]]));
            }),
        ),
        (
            "templates",
            Box::new(|c, _| {
                c.insert("templates".into(), serde_json::json!(["pull", "pull"]));
            }),
        ),
        (
            "hidden",
            Box::new(|c, _| {
                c.insert("hidden".into(), 0.into());
            }),
        ),
    ];
    for (field, edit) in cases {
        let (dir, config) = copy();
        edit_config(&dir, |c| edit(c, &config));
        let e = load_err(dir.path());
        match &e {
            Error::Config { field: f, .. } => assert_eq!(*f, field),
            other => panic!("{field}: expected Error::Config, got {other:?}"),
        }
        assert_mentions(&e, &[&format!("`{field}`"), CONFIG_FILE]);
    }
}

// ---- weights.safetensors ----

#[test]
fn missing_weight_is_named() {
    let (dir, _) = copy();
    rewrite_safetensors(&dir.join(WEIGHTS_FILE), |t, _| {
        t.remove("ggru2.h_u.bias").unwrap();
    });
    let e = load_err(dir.path());
    match &e {
        Error::MissingKey { path, key } => {
            assert_eq!(key, "ggru2.h_u.bias");
            assert_eq!(path, &dir.join(WEIGHTS_FILE));
        }
        other => panic!("expected MissingKey, got {other:?}"),
    }
    assert_mentions(&e, &["ggru2.h_u.bias", WEIGHTS_FILE]);
}

#[test]
fn wrong_weight_shape_names_key_and_shapes() {
    let (dir, config) = copy();
    let h = config.hidden;
    rewrite_safetensors(&dir.join(WEIGHTS_FILE), |t, _| {
        let w = t.get_mut("ggru2.h_u.weight").unwrap();
        let values = w.values();
        *w = OwnedTensor::f32(vec![h, h - 1], &values[..h * (h - 1)]);
    });
    let e = load_err(dir.path());
    match &e {
        Error::WrongShape {
            key,
            expected,
            found,
            ..
        } => {
            assert_eq!(key, "ggru2.h_u.weight");
            assert_eq!(expected, &vec![h, h]);
            assert_eq!(found, &vec![h, h - 1]);
        }
        other => panic!("expected WrongShape, got {other:?}"),
    }
    assert_mentions(
        &e,
        &[
            "ggru2.h_u.weight",
            &format!("has shape [{h}, {}]", h - 1),
            &format!("expected [{h}, {h}]"),
        ],
    );
}

#[test]
fn wrong_rank_is_a_wrong_shape() {
    let (dir, config) = copy();
    let c = config.condition;
    let k = config.temporal_kernel;
    rewrite_safetensors(&dir.join(WEIGHTS_FILE), |t, _| {
        let w = t.get_mut("stgcn3.blocks.2.tconv.weight").unwrap();
        let values = w.values();
        *w = OwnedTensor::f32(vec![c, c, k, 1], &values);
    });
    let e = load_err(dir.path());
    match &e {
        Error::WrongShape {
            key,
            expected,
            found,
            ..
        } => {
            assert_eq!(key, "stgcn3.blocks.2.tconv.weight");
            assert_eq!(expected, &vec![c, c, k]);
            assert_eq!(found, &vec![c, c, k, 1]);
        }
        other => panic!("expected WrongShape, got {other:?}"),
    }
}

#[test]
fn wrong_weight_dtype_is_named() {
    let (dir, _) = copy();
    rewrite_safetensors(&dir.join(WEIGHTS_FILE), |t, _| {
        let w = t.get_mut("mlp2.1.bias").unwrap();
        let bytes = w
            .values()
            .iter()
            .flat_map(|&v| f64::from(v).to_le_bytes())
            .collect();
        *w = OwnedTensor {
            dtype: Dtype::F64,
            shape: w.shape.clone(),
            bytes,
        };
    });
    let e = load_err(dir.path());
    match &e {
        Error::WrongDtype { key, found, .. } => {
            assert_eq!(key, "mlp2.1.bias");
            assert_eq!(found, "F64");
        }
        other => panic!("expected WrongDtype, got {other:?}"),
    }
    assert_mentions(&e, &["mlp2.1.bias", "F64", "F32"]);
}

#[test]
fn non_finite_weight_is_named() {
    let (dir, _) = copy();
    rewrite_safetensors(&dir.join(WEIGHTS_FILE), |t, _| {
        let w = t.get_mut("ggru1.x_c.weight").unwrap();
        let mut values = w.values();
        values[7] = f32::NAN;
        *w = OwnedTensor::f32(w.shape.clone(), &values);
    });
    let e = load_err(dir.path());
    match &e {
        Error::BadValue { key, index, .. } => {
            assert_eq!(key, "ggru1.x_c.weight");
            assert_eq!(*index, 7);
        }
        other => panic!("expected BadValue, got {other:?}"),
    }
}

#[test]
fn negative_running_variance_is_rejected() {
    let (dir, _) = copy();
    rewrite_safetensors(&dir.join(WEIGHTS_FILE), |t, _| {
        let w = t.get_mut("stgcn3.blocks.1.bn2.running_var").unwrap();
        let mut values = w.values();
        values[3] = -1.0;
        *w = OwnedTensor::f32(w.shape.clone(), &values);
    });
    let e = load_err(dir.path());
    match &e {
        Error::BadValue { key, index, .. } => {
            assert_eq!(key, "stgcn3.blocks.1.bn2.running_var");
            assert_eq!(*index, 3);
        }
        other => panic!("expected BadValue, got {other:?}"),
    }
}

#[test]
fn extra_weights_are_ignored() {
    let (dir, _) = copy();
    rewrite_safetensors(&dir.join(WEIGHTS_FILE), |t, _| {
        t.insert(
            "mlp1.net.0.weight".into(),
            OwnedTensor::f32(vec![2], &[1.0, 2.0]),
        );
    });
    ModelDir::load(dir.path()).unwrap();
}

#[test]
fn garbage_truncated_and_empty_weights_are_safetensors_errors() {
    let (dir, _) = copy();
    let path = dir.join(WEIGHTS_FILE);
    let good = std::fs::read(&path).unwrap();
    let garbage: Vec<u8> = (0..4096u32)
        .map(|i| (i.wrapping_mul(2_654_435_761) >> 13) as u8)
        .collect();
    let truncated = good[..good.len() - 100].to_vec();
    let header_only = good[..64.min(good.len())].to_vec();
    for (what, bytes) in [
        ("garbage", garbage),
        ("truncated", truncated),
        ("header cut", header_only),
        ("empty", Vec::new()),
    ] {
        std::fs::write(&path, &bytes).unwrap();
        let e = load_err(dir.path());
        match &e {
            Error::Safetensors { path: p, .. } => assert_eq!(p, &path),
            other => panic!("{what}: expected Error::Safetensors, got {other:?}"),
        }
        assert_mentions(&e, &[WEIGHTS_FILE, "not a valid safetensors file"]);
    }
}

#[test]
fn no_truncation_or_byte_flip_panics() {
    let src = any_model_dir();
    let config = Config::load(&src.join(CONFIG_FILE)).unwrap();
    let good = std::fs::read(src.join(WEIGHTS_FILE)).unwrap();
    let fake = Path::new("weights.safetensors");
    let step = (good.len() / 97).max(1);
    for cut in (0..good.len()).step_by(step) {
        assert!(Weights::from_bytes(good[..cut].to_vec(), fake, &config).is_err());
    }
    // Flip bytes through the header and the start of the data.
    let header_len = u64::from_le_bytes(good[..8].try_into().unwrap()) as usize;
    for i in (0..(8 + header_len + 64).min(good.len())).step_by(7) {
        let mut bytes = good.clone();
        bytes[i] ^= 0x5A;
        // Any outcome but a panic is fine (a flip in a float may still load).
        let _ = Weights::from_bytes(bytes, fake, &config);
    }
}

// ---- templates.safetensors ----

#[test]
fn missing_template_tensor_is_named() {
    let (dir, config) = copy();
    let name = config.templates[0].clone();
    rewrite_safetensors(&dir.join(TEMPLATES_FILE), |t, _| {
        t.remove(&format!("{name}.q_b")).unwrap();
    });
    let e = load_err(dir.path());
    match &e {
        Error::MissingKey { key, path } => {
            assert_eq!(key, &format!("{name}.q_b"));
            assert_eq!(path, &dir.join(TEMPLATES_FILE));
        }
        other => panic!("expected MissingKey, got {other:?}"),
    }
}

#[test]
fn template_lengths_must_agree() {
    let (dir, config) = copy();
    let name = config.templates[0].clone();
    let j = config.joints;
    let mut frames = 0;
    rewrite_safetensors(&dir.join(TEMPLATES_FILE), |t, _| {
        let q = t.get_mut(&format!("{name}.q_b")).unwrap();
        frames = q.shape[0];
        let values = q.values();
        *q = OwnedTensor::f32(vec![frames - 1, j, 3], &values[..(frames - 1) * j * 3]);
    });
    let e = load_err(dir.path());
    match &e {
        Error::WrongShape {
            key,
            expected,
            found,
            ..
        } => {
            assert_eq!(key, &format!("{name}.q_b"));
            assert_eq!(expected, &vec![frames, j, 3]);
            assert_eq!(found, &vec![frames - 1, j, 3]);
        }
        other => panic!("expected WrongShape, got {other:?}"),
    }
}

#[test]
fn template_listed_in_config_but_absent() {
    let (dir, config) = copy();
    edit_config(&dir, |c| {
        let mut names = config.templates.clone();
        names.push("tango".into());
        c.insert("templates".into(), serde_json::to_value(names).unwrap());
    });
    let e = load_err(dir.path());
    match &e {
        Error::MissingKey { key, .. } => assert_eq!(key, "tango.q_a"),
        other => panic!("expected MissingKey, got {other:?}"),
    }
}

#[test]
fn unknown_template_lists_the_known_ones() {
    let model = ModelDir::load(&any_model_dir()).unwrap();
    let e = model.templates.get("tango").unwrap_err();
    assert!(matches!(e, Error::UnknownTemplate { .. }), "{e:?}");
    assert_mentions(&e, &["tango", &model.config.templates[0]]);
}

// ---- traces.safetensors (built from scratch: no fixture traces needed) ----

fn traces_err(dir: &TempDir, config: &Config, templates: &Templates, cases: Option<&str>) -> Error {
    let path = dir.join(TRACES_FILE);
    let mut tensors = std::collections::HashMap::new();
    tensors.insert("unrelated".to_string(), OwnedTensor::f32(vec![1], &[0.0]));
    let mut meta = std::collections::HashMap::new();
    if let Some(cases) = cases {
        meta.insert("cases".to_string(), cases.to_string());
    }
    write_safetensors(&path, &tensors, meta);
    match Traces::load(&path, config, templates) {
        Ok(_) => panic!("traces should not load"),
        Err(e) => e,
    }
}

#[test]
fn traces_metadata_errors() {
    let (dir, config) = copy();
    let templates = Templates::load(&dir.join(TEMPLATES_FILE), &config).unwrap();
    let tpl = &config.templates[0];

    let e = traces_err(&dir, &config, &templates, None);
    assert!(matches!(e, Error::MissingCases { .. }), "{e:?}");

    let e = traces_err(&dir, &config, &templates, Some("[{\"name\": "));
    assert!(matches!(e, Error::Json { .. }), "{e:?}");
    assert_mentions(&e, &["cases"]);

    let case = |extra: &str| {
        format!(
            "[{{\"name\": \"c1\", \"task\": \"adapt\", \"template\": \"{tpl}\", {extra} \"steps_traced\": 3}}]"
        )
    };
    let e = traces_err(
        &dir,
        &config,
        &templates,
        Some(&case("\"latents\": \"seeded\", \"seed\": null,")),
    );
    assert!(
        matches!(&e, Error::BadCase { case, .. } if case == "c1"),
        "{e:?}"
    );
    assert_mentions(&e, &["c1", "seed"]);

    let e = traces_err(
        &dir,
        &config,
        &templates,
        Some(&case("\"latents\": \"zero\", \"seed\": 4,")),
    );
    assert!(matches!(&e, Error::BadCase { .. }), "{e:?}");

    let e = traces_err(
        &dir,
        &config,
        &templates,
        Some(&case("\"latents\": \"zero\", \"seed\": null,")),
    );
    match &e {
        Error::MissingKey { key, .. } => assert_eq!(key, "c1.q_b_in"),
        other => panic!("expected MissingKey, got {other:?}"),
    }

    let e = traces_err(
        &dir,
        &config,
        &templates,
        Some(&case("\"latents\": \"zero\", \"seed\": null,").replace("adapt", "dance")),
    );
    assert!(matches!(&e, Error::Json { .. }), "{e:?}");
    assert_mentions(&e, &["dance"]);

    let e = traces_err(
        &dir,
        &config,
        &templates,
        Some(&case("\"latents\": \"zero\", \"seed\": null,").replace(tpl.as_str(), "tango")),
    );
    assert!(matches!(&e, Error::BadCase { .. }), "{e:?}");
    assert_mentions(&e, &["tango"]);
}

// ---- slim fixtures: derived latents, no intermediates, inputs-only calibration ----

/// The latent keys a task stores.
fn latent_keys(task: Task) -> &'static [&'static str] {
    match task {
        Task::Generate => &["z_s", "z_b", "z_a"],
        Task::Retarget => &["z_b", "z_a"],
        Task::Adapt => &["z_a"],
    }
}

/// Stores the sampler's latents (or zeros) of `names` in the file, as a
/// traces file that keeps its latents does (the shipped fixtures leave them
/// out: they follow from the metadata).
fn store_latents(path: &Path, traces: &Traces, names: &[String], config: &Config) {
    rewrite_safetensors(path, |t, _| {
        for name in names {
            let c = the_case(traces, name);
            let z = match c.info.seed {
                Some(seed) => Latents::seeded(seed, config),
                None => Latents::zero(config),
            };
            for k in latent_keys(c.info.task) {
                let (shape, v) = match *k {
                    "z_s" => (vec![z.z_s.len()], z.z_s.clone()),
                    "z_b" => (vec![config.joints, config.hidden], z.z_b.data().to_vec()),
                    _ => (vec![config.joints, config.hidden], z.z_a.data().to_vec()),
                };
                t.insert(format!("{name}.{k}"), OwnedTensor::f32(shape, &v));
            }
        }
    });
}

fn bits(v: &[f32]) -> Vec<u32> {
    v.iter().map(|x| x.to_bits()).collect()
}

/// Case names of `traces` matching `task` and `latents`.
fn names_of(traces: &Traces, task: Task, latents: LatentSource) -> Vec<String> {
    traces
        .cases
        .iter()
        .filter(|c| c.info.task == task && c.info.latents == latents)
        .map(|c| c.info.name.clone())
        .collect()
}

fn the_case<'t>(traces: &'t Traces, name: &str) -> &'t TraceCase {
    traces.cases.iter().find(|c| c.info.name == name).unwrap()
}

/// Edits one case's entry of the `cases` metadata.
fn edit_case(
    meta: &mut std::collections::HashMap<String, String>,
    name: &str,
    key: &str,
    value: Value,
) {
    let mut cases: Vec<Value> = serde_json::from_str(&meta["cases"]).unwrap();
    let case = cases
        .iter_mut()
        .find(|c| c["name"] == name)
        .unwrap_or_else(|| panic!("no case {name}"));
    case[key] = value;
    meta.insert("cases".into(), serde_json::to_string(&cases).unwrap());
}

#[test]
fn missing_latents_are_derived_from_the_metadata() {
    let (dir, config) = copy();
    let path = dir.join(TRACES_FILE);
    let templates = Templates::load(&dir.join(TEMPLATES_FILE), &config).unwrap();
    let before = Traces::load(&path, &config, &templates).unwrap();
    // One case of each task and latent source, where the fixture has one.
    let mut dropped = Vec::new();
    for task in [Task::Generate, Task::Retarget, Task::Adapt] {
        for latents in [LatentSource::Seeded, LatentSource::Zero] {
            dropped.extend(names_of(&before, task, latents).into_iter().take(1));
        }
    }
    let seeded = dropped
        .iter()
        .filter(|n| the_case(&before, n).info.latents == LatentSource::Seeded)
        .count();
    assert!(
        seeded >= 2,
        "the fixture has too few seeded cases: {dropped:?}"
    );
    // Stored latents that are the sampler's are accepted and read as stored.
    store_latents(&path, &before, &dropped, &config);
    let stored = Traces::load(&path, &config, &templates).unwrap_or_else(|e| panic!("{e}"));
    rewrite_safetensors(&path, |t, _| {
        for name in &dropped {
            for k in latent_keys(the_case(&before, name).info.task) {
                t.remove(&format!("{name}.{k}")).unwrap();
            }
        }
    });
    let after = Traces::load(&path, &config, &templates).unwrap_or_else(|e| panic!("{e}"));
    for name in &dropped {
        let (b, a) = (the_case(&stored, name), the_case(&after, name));
        // The stored latents were the sampler's (or zeros); the derived ones
        // are the same bits, so the whole case reads the same. (That the
        // derived latents are the reference's own is held by
        // float_vs_reference.rs: its seeded cases run on them.)
        assert_eq!(a, b, "{name}");
        let expected = match b.info.seed {
            Some(seed) => Latents::seeded(seed, &config),
            None => Latents::zero(&config),
        };
        assert_eq!(bits(a.z_a.data()), bits(expected.z_a.data()), "{name}: z_a");
        if let Some(z_b) = &a.z_b {
            assert_eq!(bits(z_b.data()), bits(expected.z_b.data()), "{name}: z_b");
        }
        if let Some(z_s) = &a.z_s {
            assert_eq!(bits(z_s), bits(&expected.z_s), "{name}: z_s");
        }
        if b.info.seed.is_some() {
            assert!(a.z_a.data().iter().any(|&v| v != 0.0), "{name}: zero z_a");
        }
    }
}

#[test]
fn a_stored_latent_must_be_what_the_metadata_says() {
    let (dir, config) = copy();
    let path = dir.join(TRACES_FILE);
    let templates = Templates::load(&dir.join(TEMPLATES_FILE), &config).unwrap();
    let traces = Traces::load(&path, &config, &templates).unwrap();
    for (latents, key, rule) in [
        (LatentSource::Seeded, "z_a", "seed"),
        (LatentSource::Zero, "z_b", "zero"),
    ] {
        let name = names_of(&traces, Task::Retarget, latents)
            .into_iter()
            .next()
            .unwrap();
        let copy = dir.join("edited.safetensors");
        std::fs::copy(&path, &copy).unwrap();
        store_latents(&copy, &traces, std::slice::from_ref(&name), &config);
        rewrite_safetensors(&copy, |t, _| {
            let z = t.get_mut(&format!("{name}.{key}")).unwrap();
            let mut v = z.values();
            v[7] += 0.5;
            *z = OwnedTensor::f32(z.shape.clone(), &v);
        });
        let e = Traces::load(&copy, &config, &templates).unwrap_err();
        assert!(
            matches!(&e, Error::BadCase { case, .. } if *case == name),
            "{e:?}"
        );
        assert_mentions(&e, &[&name, &format!("{name}.{key}"), "index 7", rule]);
    }
}

#[test]
fn a_case_without_intermediates_reads_with_none() {
    let (dir, config) = copy();
    let path = dir.join(TRACES_FILE);
    let templates = Templates::load(&dir.join(TEMPLATES_FILE), &config).unwrap();
    let before = Traces::load(&path, &config, &templates).unwrap();
    // Cases that the fixture traced (most are stored with steps_traced 0).
    let traced_of = |task| {
        names_of(&before, task, LatentSource::Zero)
            .into_iter()
            .find(|n| the_case(&before, n).ggru2.is_some())
            .unwrap_or_else(|| panic!("no traced zero-latent {task:?} case"))
    };
    let retarget = traced_of(Task::Retarget);
    let adapt = traced_of(Task::Adapt);
    let slim = |t: &mut std::collections::HashMap<String, OwnedTensor>,
                m: &mut std::collections::HashMap<String, String>| {
        for name in [&retarget, &adapt] {
            edit_case(m, name, "steps_traced", Value::from(0));
            t.retain(|k, _| !k.starts_with(&format!("{name}.ggru")));
        }
    };
    rewrite_safetensors(&path, slim);
    let after = Traces::load(&path, &config, &templates).unwrap_or_else(|e| panic!("{e}"));
    for name in [&retarget, &adapt] {
        let (b, a) = (the_case(&before, name), the_case(&after, name));
        assert_eq!(a.info.steps_traced, 0);
        assert!(a.ggru1.is_none() && a.ggru2.is_none(), "{name}");
        assert!(b.ggru2.is_some(), "{name}: the fixture traced it");
        assert_eq!(
            (&a.q_b, &a.c_b, &a.q_a, &a.b_s),
            (&b.q_b, &b.c_b, &b.q_a, &b.b_s)
        );
    }
    // steps_traced > 0 still needs its intermediates.
    let traced = before
        .cases
        .iter()
        .find(|c| ![&retarget, &adapt].contains(&&c.info.name) && c.ggru2.is_some())
        .expect("a third traced case");
    let key = format!("{}.ggru2.delta", traced.info.name);
    rewrite_safetensors(&path, |t, _| {
        t.remove(&key).unwrap();
    });
    let e = Traces::load(&path, &config, &templates).unwrap_err();
    match &e {
        Error::MissingKey { key: k, .. } => assert_eq!(*k, key),
        other => panic!("expected MissingKey, got {other:?}"),
    }
}

/// The input keys of a task (latents aside).
fn input_keys(task: Task) -> &'static [&'static str] {
    match task {
        Task::Generate => &[],
        Task::Retarget => &["b_s_in"],
        Task::Adapt => &["q_b_in"],
    }
}

#[test]
fn a_calibration_file_of_inputs_only_reads() {
    let (dir, _) = copy();
    let path = dir.join(CALIBRATION_FILE);
    let model = ModelDir::load(dir.path()).unwrap();
    let full = model.calibration().unwrap_or_else(|e| panic!("{e}"));
    assert!(full.cases.len() > 4, "too few calibration cases");
    let tasks: std::collections::HashMap<String, Task> = full
        .cases
        .iter()
        .map(|c| (c.info.name.clone(), c.info.task))
        .collect();
    // Only the task inputs: no latents, no outputs, no intermediates.
    rewrite_safetensors(&path, |t, m| {
        t.retain(|k, _| {
            tasks.iter().any(|(name, task)| {
                k.strip_prefix(name.as_str())
                    .and_then(|rest| rest.strip_prefix('.'))
                    .is_some_and(|what| input_keys(*task).contains(&what))
            })
        });
        for name in tasks.keys() {
            edit_case(m, name, "steps_traced", Value::from(0));
        }
    });
    let keys = interaug_tests::read_safetensors(&path).0;
    assert!(
        keys.keys()
            .all(|k| k.ends_with(".b_s_in") || k.ends_with(".q_b_in")),
        "{:?}",
        keys.keys().collect::<Vec<_>>()
    );
    let slim = model.calibration().unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(slim.cases.len(), full.cases.len());
    for (s, f) in slim.cases.iter().zip(&full.cases) {
        let mut f = f.clone();
        f.info.steps_traced = 0;
        assert_eq!(*s, f, "{}", f.info.name);
    }
    // Calibration sees the same activations from either file.
    let folded = Folded::new(&model.config, &model.weights);
    let few = |c: &Calibration| Calibration {
        cases: c.cases[..4].to_vec(),
    };
    let ranges = |c: &Calibration| {
        format!(
            "{:?}",
            quant::calibrate(&model, &folded, &few(c), |_, _| {})
        )
    };
    assert_eq!(ranges(&slim), ranges(&full));
    // The same file is no golden traces file: its outputs are missing.
    let e = Traces::load(&path, &model.config, &model.templates).unwrap_err();
    match &e {
        Error::MissingKey { key, .. } => {
            assert!([".b_s", ".q_b"].iter().any(|o| key.ends_with(o)), "{key}")
        }
        other => panic!("expected MissingKey, got {other:?}"),
    }
    assert_mentions(&e, &[CALIBRATION_FILE]);
}

#[test]
fn a_golden_trace_without_an_output_is_an_error() {
    let (dir, config) = copy();
    let path = dir.join(TRACES_FILE);
    let templates = Templates::load(&dir.join(TEMPLATES_FILE), &config).unwrap();
    let traces = Traces::load(&path, &config, &templates).unwrap();
    for (task, output) in [
        (Task::Retarget, "b_s"),
        (Task::Generate, "q_b"),
        (Task::Adapt, "c_b"),
        (Task::Adapt, "q_a"),
    ] {
        let name = names_of(&traces, task, LatentSource::Zero)[0].clone();
        let copy = dir.join("edited.safetensors");
        std::fs::copy(&path, &copy).unwrap();
        let key = format!("{name}.{output}");
        rewrite_safetensors(&copy, |t, _| {
            t.remove(&key).unwrap();
        });
        let e = Traces::load(&copy, &config, &templates).unwrap_err();
        match &e {
            Error::MissingKey { key: k, .. } => assert_eq!(*k, key),
            other => panic!("expected MissingKey for {key}, got {other:?}"),
        }
        assert_mentions(&e, &[&key, "edited.safetensors"]);
        // Its inputs are all still there.
        let inputs =
            Calibration::load(&copy, &config, &templates).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(inputs.cases.len(), traces.cases.len());
    }
}
