//! The `interaug` binary end to end on the small fixture: export, inspect
//! (`--json`), verify (`--json`, exact field names), run, and bad inputs
//! exiting non-zero with a message naming the problem.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::{Path, PathBuf};
use std::process::Output;

mod common;
use common::{config_parents, interaug, ok, uniform_b_s, zero_bone_rule};

fn fixture() -> Option<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../fixtures/cmu25-small");
    dir.join("traces.safetensors").is_file().then_some(dir)
}

#[test]
fn export_inspect_verify_run() {
    let Some(dir) = fixture() else {
        panic!("fixtures/cmu25-small with traces is needed");
    };
    let tmp = std::env::temp_dir().join(format!("interaug-cli-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).unwrap();
    let blob = tmp.join("small.postcard");
    let (d, b) = (dir.to_str().unwrap(), blob.to_str().unwrap());
    let table = ok(&interaug(&["export", d, "-o", b]));
    assert!(
        table.contains("ggru1.h_r") && table.contains("wrote"),
        "{table}"
    );

    let inspect: serde_json::Value =
        serde_json::from_str(&ok(&interaug(&["inspect", b, "--json"]))).unwrap();
    assert_eq!(
        inspect["format_version"],
        interaug_runtime::format::FORMAT_VERSION
    );
    assert_eq!(inspect["joints"], 25);
    stdout_closed_or_full(&["inspect", b]);
    assert_eq!(
        inspect["flash_bytes"].as_u64().unwrap(),
        std::fs::metadata(&blob).unwrap().len()
    );
    assert!(inspect["workspace_bytes"].as_u64().unwrap() > 0);
    assert_eq!(inspect["templates"].as_array().unwrap().len(), 4);
    // The kernel set this machine runs (chosen at run time on x86-64).
    assert_eq!(
        inspect["kernels"],
        interaug_runtime::kernels::active().name(),
        "{inspect}"
    );
    let text = ok(&interaug(&["inspect", b]));
    assert!(text.contains("kernels on this machine: "), "{text}");

    let traces = dir.join("traces.safetensors");
    let v: serde_json::Value = serde_json::from_str(&ok(&interaug(&[
        "verify",
        b,
        "--traces",
        traces.to_str().unwrap(),
        "--json",
    ])))
    .unwrap();
    let fields = [
        "e_r_mm",
        "max_err_mm",
        "delta_e_b_mm",
        "delta_jpd_mm",
        "b_s_max_abs",
    ];
    let cases = v["cases"].as_array().unwrap();
    assert!(!cases.is_empty());
    for c in cases {
        let keys: Vec<&str> = c.as_object().unwrap().keys().map(String::as_str).collect();
        let mut want = vec!["name", "task"];
        want.extend(fields);
        let mut keys_sorted = keys.clone();
        keys_sorted.sort_unstable();
        want.sort_unstable();
        assert_eq!(keys_sorted, want);
    }
    let mut worst: Vec<&str> = v["worst"]
        .as_object()
        .unwrap()
        .keys()
        .map(String::as_str)
        .collect();
    worst.sort_unstable();
    let mut want = fields.to_vec();
    want.sort_unstable();
    assert_eq!(worst, want);
    // The default export meets the default bounds of docs/QUANT.md.
    assert_eq!(v["pass"], true, "{v}");
    assert_eq!(v["failed"].as_array().unwrap().len(), 0);
    assert_eq!(v["bounds"]["e_r_mm"], 0.3);
    assert_eq!(v["bounds"]["max_err_mm"], 2.0);
    assert_eq!(v["bounds"]["b_s_max_abs"], 0.001);

    // Against another model's traces the bounds fail: exit 1, pass false,
    // every bound missed named, in JSON and in text.
    let paper = dir.join("../cmu25-paper/traces.safetensors");
    let p = paper.to_str().unwrap();
    let bad = interaug(&["verify", b, "--traces", p, "--json"]);
    assert_eq!(bad.status.code(), Some(1));
    let v: serde_json::Value = serde_json::from_slice(&bad.stdout).unwrap();
    assert_eq!(v["pass"], false, "{v}");
    let failed = v["failed"].as_array().unwrap();
    assert!(
        failed
            .iter()
            .any(|f| f.as_str().unwrap().starts_with("E_r ")),
        "{v}"
    );
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(err.contains("accuracy bounds not met: E_r"), "{err}");
    let bad = interaug(&["verify", b, "--traces", p]);
    assert_eq!(bad.status.code(), Some(1));
    let text = String::from_utf8_lossy(&bad.stdout);
    assert!(
        text.contains("FAIL: E_r") && text.contains("> 0.3 mm"),
        "{text}"
    );
    // A bound given on the command line is the one checked.
    let strict = interaug(&[
        "verify",
        b,
        "--traces",
        traces.to_str().unwrap(),
        "--max-e-r",
        "0.0001",
        "--json",
    ]);
    assert_eq!(strict.status.code(), Some(1));
    let v: serde_json::Value = serde_json::from_slice(&strict.stdout).unwrap();
    assert_eq!(
        (v["pass"].as_bool(), v["bounds"]["e_r_mm"].as_f64()),
        (Some(false), Some(0.0001))
    );
    assert_eq!(v["failed"].as_array().unwrap().len(), 1, "{v}");

    let out = tmp.join("out.safetensors");
    let o = out.to_str().unwrap();
    ok(&interaug(&[
        "run",
        b,
        "--task",
        "generate",
        "--template",
        "pull",
        "--seed",
        "3",
        "--out",
        o,
    ]));
    assert!(out.is_file());

    // Bad inputs: non-zero exit and a message naming the problem.
    let bad = interaug(&[
        "run",
        b,
        "--task",
        "retarget",
        "--template",
        "pull",
        "--scale",
        "5",
        "--out",
        o,
    ]);
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("b_s"));
    let bad = interaug(&[
        "run",
        b,
        "--task",
        "generate",
        "--template",
        "nope",
        "--out",
        o,
    ]);
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("nope"));
    let mut newer = std::fs::read(&blob).unwrap();
    newer[4] = 9;
    let nb = tmp.join("newer.postcard");
    std::fs::write(&nb, newer).unwrap();
    let bad = interaug(&["inspect", nb.to_str().unwrap()]);
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("newer"));
    let bad = interaug(&["inspect", tmp.join("missing").to_str().unwrap()]);
    assert!(!bad.status.success());
    let _ = std::fs::remove_dir_all(&tmp);
}

/// Reads a `.npy` file (format 1.x, `<f4`, C order): its shape and values.
fn read_npy(path: &Path) -> (Vec<usize>, Vec<f32>) {
    let b = std::fs::read(path).unwrap();
    assert_eq!(&b[..6], b"\x93NUMPY", "{}", path.display());
    assert_eq!(b[6], 1, "format version");
    let hl = usize::from(u16::from_le_bytes([b[8], b[9]]));
    assert_eq!((10 + hl) % 64, 0, "header padded to 64 bytes");
    let header = std::str::from_utf8(&b[10..10 + hl]).unwrap();
    assert!(header.contains("'descr': '<f4'"), "{header}");
    assert!(header.contains("'fortran_order': False"), "{header}");
    let shape_text = header
        .split("'shape': (")
        .nth(1)
        .and_then(|s| s.split(')').next())
        .unwrap();
    let shape: Vec<usize> = shape_text
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|s| s.parse().unwrap())
        .collect();
    let data: Vec<f32> = b[10 + hl..]
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
        .collect();
    assert_eq!(data.len(), shape.iter().product::<usize>());
    (shape, data)
}

/// One CSV row: character, frame, the coordinates.
type Row = (String, usize, Vec<f32>);

/// The header and rows of a motion CSV.
fn read_csv(path: &Path) -> (Vec<String>, Vec<Row>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header: Vec<String> = lines
        .next()
        .unwrap()
        .split(',')
        .map(str::to_owned)
        .collect();
    let rows = lines
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            assert_eq!(f.len(), header.len(), "{l}");
            let values = f[3..].iter().map(|v| v.parse::<f32>().unwrap()).collect();
            (f[0].to_owned(), f[1].parse().unwrap(), values)
        })
        .collect();
    (header, rows)
}

fn safetensors_f32(path: &Path, key: &str) -> (Vec<usize>, Vec<f32>) {
    let bytes = std::fs::read(path).unwrap();
    let st = safetensors::SafeTensors::deserialize(&bytes).unwrap();
    let v = st.tensor(key).unwrap();
    let data = v
        .data()
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
        .collect();
    (v.shape().to_vec(), data)
}

/// `interaug run BLOB --task retarget --template pull --out OUT` and `extra`.
fn retarget_pull(blob: &str, out: &str, extra: &[&str]) -> Output {
    let mut args = vec![
        "run",
        blob,
        "--task",
        "retarget",
        "--template",
        "pull",
        "--out",
        out,
    ];
    args.extend_from_slice(extra);
    interaug(&args)
}

/// The zero-length bones of B in `template` of the model folder `dir`
/// (six in the 25-joint fixture skeleton).
fn zero_length_bones(dir: &Path, template: &str) -> Vec<usize> {
    use interaug_exporter::bone_scales::TemplateBones;
    let md = interaug_exporter::files::ModelDir::load(dir).unwrap();
    let tpl = md.templates.get(template).unwrap();
    let zero = TemplateBones::of_template(tpl, &md.config)
        .unwrap()
        .zero_length();
    assert_eq!(zero.len(), 6, "zero-length bones of the fixture: {zero:?}");
    zero
}

/// The `B_s` a uniform scale `x` must give on `template` of the model
/// folder `dir`, by its `config.json`'s zero-length bone rule
/// (`common::uniform_b_s`).
fn uniform_b_s_of(dir: &Path, template: &str, x: f32) -> Vec<f32> {
    uniform_b_s(
        x,
        &zero_length_bones(dir, template),
        &config_parents(dir),
        &zero_bone_rule(dir),
    )
}

fn write_b_s(path: &Path, b_s: &[f32]) {
    let bytes: Vec<u8> = b_s.iter().flat_map(|v| v.to_le_bytes()).collect();
    let view =
        safetensors::tensor::TensorView::new(safetensors::Dtype::F32, vec![b_s.len()], &bytes)
            .unwrap();
    std::fs::write(path, safetensors::serialize([("b_s", view)], None).unwrap()).unwrap();
}

/// A copy of the model folder `dir` in `tmp/model` whose `config.json`
/// names the zero-length bone rule `rule` (`"one"`: no key, the default).
/// The fixture's weights stand in for a model of either rule: the rule
/// changes no weight, only the B_s the command line builds.
fn model_with_rule(dir: &Path, tmp: &Path, rule: &str) -> PathBuf {
    let model = tmp.join("model");
    std::fs::create_dir_all(&model).unwrap();
    for f in [
        "weights.safetensors",
        "templates.safetensors",
        "calibration.safetensors",
    ] {
        std::fs::copy(dir.join(f), model.join(f)).unwrap();
    }
    let mut cfg: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("config.json")).unwrap()).unwrap();
    let obj = cfg.as_object_mut().unwrap();
    if rule == "one" {
        obj.remove("zero_bone_scale");
    } else {
        obj.insert("zero_bone_scale".into(), rule.into());
    }
    std::fs::write(model.join("config.json"), cfg.to_string()).unwrap();
    model
}

/// A model of the rule `one` (the dataset's: a zero-length bone keeps
/// scale 1): `--scale` keeps them at 1 and a `--scales` file must too.
#[test]
fn zero_length_bones_keep_scale_one() {
    let Some(fixture_dir) = fixture() else {
        panic!("fixtures/cmu25-small is needed");
    };
    let tmp = tmp_dir("zero-bones");
    let dir = model_with_rule(&fixture_dir, &tmp, "one");
    let blob = tmp.join("small.postcard");
    let b = blob.to_str().unwrap();
    let d = dir.to_str().unwrap();
    ok(&interaug(&["export", d, "-o", b, "--int16", "none"]));
    let zero = zero_length_bones(&dir, "pull");
    let config = dir.join("config.json");
    let cfg = config.to_str().unwrap();
    let out = tmp.join("m.safetensors");
    let o = out.to_str().unwrap();
    let run = |extra: &[&str]| retarget_pull(b, o, extra);

    // --scale: asked is the mean over the bones with length.
    let printed = ok(&run(&["--scale", "1.2", "--config", cfg]));
    assert!(
        printed.contains("B_s asked: mean 1.2000 over the 18 bones with length")
            && printed.contains("6 zero-length bones (bone 0 (Hips→LHipJoint)"),
        "{printed}"
    );

    // A --scales file that keeps the zero-length bones at 1 runs, and its
    // B_s is used as given.
    let mut b_s = vec![1.1f32; 24];
    for &k in &zero {
        b_s[k] = 1.0;
    }
    let good = tmp.join("good.safetensors");
    write_b_s(&good, &b_s);
    ok(&run(&["--scales", good.to_str().unwrap()]));
    let (_, out_b_s) = safetensors_f32(&out, "b_s");
    for (k, (&got, &want)) in out_b_s.iter().zip(&b_s).enumerate() {
        assert!((got - want).abs() < 1e-3, "bone {k}: {got} for {want}");
    }

    // One that scales a zero-length bone is an error naming the bones, by
    // joint name with --config and by index without.
    b_s[zero[2]] = 1.2;
    b_s[zero[3]] = 0.8;
    let bad_file = tmp.join("bad.safetensors");
    write_b_s(&bad_file, &b_s);
    let bf = bad_file.to_str().unwrap();
    let bad = run(&["--scales", bf, "--config", cfg]);
    assert!(!bad.status.success());
    let err = String::from_utf8_lossy(&bad.stderr);
    for needle in [
        "bad.safetensors",
        "zero-length",
        &format!("bone {} (Hips→LowerBack) = 1.2", zero[2]),
        &format!("bone {} (Spine1→Neck) = 0.8", zero[3]),
    ] {
        assert!(err.contains(needle), "{needle:?} not in {err}");
    }
    assert!(!err.contains(&format!("bone {} (", zero[0])), "{err}");
    let bad = run(&["--scales", bf]);
    assert!(!bad.status.success());
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(
        err.contains(&format!("bone {} (joint 0→joint 11) = 1.2", zero[2])),
        "{err}"
    );

    // The float path's --scale too.
    let printed = ok(&interaug(&[
        "float",
        d,
        "--task",
        "retarget",
        "--template",
        "pull",
        "--scale",
        "1.2",
    ]));
    assert!(
        printed.contains("B_s over the 18 bones with length: min 1.2000, mean 1.2000, max 1.2000"),
        "{printed}"
    );
    let _ = std::fs::remove_dir_all(&tmp);
}

/// A model trained on the `parent` rule (`config.json`'s `zero_bone_scale`,
/// the shipped `cmu25-small`'s): the blob carries it, `inspect` prints it,
/// `--scale` gives a zero-length bone its parent joint's scale (1 on the
/// root), and a `--scales` file must too.
#[test]
fn the_parent_rule_travels_from_config_json_to_the_command_line() {
    let Some(dir) = fixture() else {
        panic!("fixtures/cmu25-small is needed");
    };
    let tmp = tmp_dir("zero-rule");
    let model = model_with_rule(&dir, &tmp, "parent");
    let cfg: serde_json::Value =
        serde_json::from_slice(&std::fs::read(model.join("config.json")).unwrap()).unwrap();
    let blob = tmp.join("parent.postcard");
    let b = blob.to_str().unwrap();
    ok(&interaug(&[
        "export",
        model.to_str().unwrap(),
        "-o",
        b,
        "--int16",
        "none",
    ]));
    let printed = ok(&interaug(&["inspect", b]));
    assert!(
        printed.contains("zero-length bones' scale: parent"),
        "{printed}"
    );
    let json = ok(&interaug(&["inspect", b, "--json"]));
    assert!(json.contains("\"zero_bone_scale\": \"parent\""), "{json}");

    // B's zero-length bones: three on the root (Hips), three on Spine1.
    let zero = zero_length_bones(&dir, "pull");
    let parents: Vec<i64> = cfg["parents"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p.as_i64().unwrap())
        .collect();
    let on_root: Vec<usize> = zero
        .iter()
        .copied()
        .filter(|&k| parents[k + 1] == 0)
        .collect();
    assert_eq!(on_root.len(), 3, "{zero:?}");
    let out = tmp.join("m.safetensors");
    let o = out.to_str().unwrap();
    let run = |extra: &[&str]| retarget_pull(b, o, extra);
    let printed = ok(&run(&["--scale", "1.2"]));
    assert!(
        printed.contains("at their parent joint's scale"),
        "{printed}"
    );
    let (_, b_s) = safetensors_f32(&out, "b_s");
    for (k, &v) in b_s.iter().enumerate() {
        let want = if on_root.contains(&k) { 1.0 } else { 1.2 };
        assert!((v - want).abs() < 1e-3, "bone {k}: {v}, not {want}");
    }

    // A --scales file: the zero-length bones on Spine1 must carry Spine1's
    // scale, so the rule "one"'s 1 there is an error naming the value.
    let mut given = vec![1.1f32; 24];
    for &k in &on_root {
        given[k] = 1.0;
    }
    let good = tmp.join("good.safetensors");
    write_b_s(&good, &given);
    ok(&run(&["--scales", good.to_str().unwrap()]));
    let neck = zero.iter().copied().find(|k| !on_root.contains(k)).unwrap();
    given[neck] = 1.0;
    let bad = tmp.join("bad.safetensors");
    write_b_s(&bad, &given);
    let out_bad = run(&["--scales", bad.to_str().unwrap()]);
    assert!(!out_bad.status.success());
    let e = err(&out_bad);
    for needle in [
        "bad.safetensors",
        "the parent joint's scale",
        &format!("bone {neck} ("),
        "= 1 (not 1.1)",
    ] {
        assert!(e.contains(needle), "{needle:?} not in {e}");
    }
    let _ = std::fs::remove_dir_all(&tmp);
}

fn tmp_dir(name: &str) -> PathBuf {
    let tmp = std::env::temp_dir().join(format!("interaug-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp);
    std::fs::create_dir_all(&tmp).unwrap();
    tmp
}

#[test]
fn every_command_has_help_with_an_example() {
    let top = ok(&interaug(&["--help"]));
    assert!(top.contains("Example") && top.contains("demo"), "{top}");
    for cmd in [
        "demo", "float", "export", "run", "inspect", "verify", "augment",
    ] {
        let help = ok(&interaug(&[cmd, "--help"]));
        assert!(help.contains("Example"), "{cmd} --help:\n{help}");
        assert!(
            help.contains(&format!("interaug {cmd} ")),
            "{cmd} --help shows no command line:\n{help}"
        );
    }
}

#[test]
fn run_writes_csv_npy_and_c3d_with_the_same_numbers_as_safetensors() {
    let Some(dir) = fixture() else {
        panic!("fixtures/cmu25-small is needed");
    };
    let tmp = tmp_dir("formats");
    let blob = tmp.join("small.postcard");
    let b = blob.to_str().unwrap();
    let out = ok(&interaug(&[
        "export",
        dir.to_str().unwrap(),
        "-o",
        b,
        "--int16",
        "none",
    ]));
    assert!(out.contains("wrote"), "{out}");

    let st = tmp.join("m.safetensors");
    let csv = tmp.join("m.csv");
    let npy = tmp.join("npy");
    let c3d = tmp.join("m.c3d");
    let config = dir.join("config.json");
    let printed = ok(&interaug(&[
        "run",
        b,
        "--task",
        "retarget",
        "--template",
        "highfive",
        "--scale",
        "0.9",
        "--out",
        st.to_str().unwrap(),
        "--csv",
        csv.to_str().unwrap(),
        "--npy",
        npy.to_str().unwrap(),
        "--config",
        config.to_str().unwrap(),
        "--c3d",
        c3d.to_str().unwrap(),
    ]));
    assert!(printed.contains("q_A.npy"), "{printed}");

    let (shape_a, q_a) = safetensors_f32(&st, "q_A");
    let (shape_b, q_b) = safetensors_f32(&st, "q_B");
    let (_, b_s) = safetensors_f32(&st, "b_s");
    assert_eq!(shape_a[1..], [25, 3]);
    // .npy: the same shapes and bit-identical values.
    assert_eq!(
        read_npy(&npy.join("q_A.npy")),
        (shape_a.clone(), q_a.clone())
    );
    assert_eq!(
        read_npy(&npy.join("q_B.npy")),
        (shape_b.clone(), q_b.clone())
    );
    assert_eq!(read_npy(&npy.join("b_s.npy")), (vec![24], b_s.clone()));
    // --scale 0.9: the bones with length at 0.9, the zero-length ones by
    // the model's rule.
    let want = uniform_b_s_of(&dir, "highfive", 0.9);
    for (k, (&v, &w)) in b_s.iter().zip(&want).enumerate() {
        assert!((v - w).abs() < 1e-3, "bone {k}: {v}, not {w} ({b_s:?})");
    }

    // CSV: joint-named columns, A's frames then B's, values that parse back
    // to the same f32.
    let (header, rows) = read_csv(&csv);
    assert_eq!(header[..4], ["character", "frame", "time_s", "Hips.x"]);
    assert_eq!(header.len(), 3 + 25 * 3);
    assert!(header.contains(&"RightHand.z".to_owned()));
    let (t_a, t_b) = (shape_a[0], shape_b[0]);
    assert_eq!(rows.len(), t_a + t_b);
    for (i, (who, t, v)) in rows.iter().enumerate() {
        let (want_who, frame, src) = if i < t_a {
            ("A", i, &q_a)
        } else {
            ("B", i - t_a, &q_b)
        };
        assert_eq!((who.as_str(), *t), (want_who, frame));
        assert_eq!(v[..], src[75 * frame..75 * (frame + 1)], "row {i}");
    }

    // C3D: 2 · 25 labelled points in mm, float data, the same frames.
    let c = std::fs::read(&c3d).unwrap();
    assert_eq!(c.len() % 512, 0);
    assert_eq!((c[0], c[1]), (2, 0x50));
    let word = |i: usize| u16::from_le_bytes([c[2 * i - 2], c[2 * i - 1]]);
    let float = |at: usize| f32::from_le_bytes(c[at..at + 4].try_into().unwrap());
    assert_eq!(word(2), 50, "points");
    assert_eq!((word(4), word(5)), (1, t_a as u16), "first and last frame");
    assert!(float(12) < 0.0, "negative scale: float data");
    assert_eq!(float(20), 30.0, "frame rate");
    assert_eq!(c[512 + 3], 84, "Intel processor type");
    let params = String::from_utf8_lossy(&c[512..512 * usize::from(word(9) - 1)]);
    for needle in ["POINT", "LABELS", "A_Hips", "B_RightHand", "mm", "ANALOG"] {
        assert!(
            params.contains(needle),
            "{needle} missing from the C3D parameters"
        );
    }
    let data = 512 * usize::from(word(9) - 1);
    for t in [0, t_a - 1] {
        for (k, src) in [(0, &q_a), (25, &q_b)] {
            for jt in 0..25 {
                let at = data + ((t * 50 + k + jt) * 4) * 4;
                for axis in 0..3 {
                    let want = 1000.0 * src[75 * t + 3 * jt + axis];
                    assert_eq!(float(at + 4 * axis), want, "frame {t} point {}", k + jt);
                }
                assert_eq!(float(at + 12), 0.0, "residual: valid");
            }
        }
    }

    // Without --config the columns are numbered.
    let csv2 = tmp.join("n.csv");
    ok(&interaug(&[
        "run",
        b,
        "--task",
        "generate",
        "--template",
        "pull",
        "--csv",
        csv2.to_str().unwrap(),
    ]));
    assert_eq!(read_csv(&csv2).0[3], "j0.x");

    // No output at all is an error naming the options.
    let bad = interaug(&["run", b, "--task", "generate", "--template", "pull"]);
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("--out"));
    let _ = std::fs::remove_dir_all(&tmp);
}

#[test]
fn export_and_verify_show_progress() {
    let Some(dir) = fixture() else {
        panic!("fixtures/cmu25-small is needed");
    };
    let tmp = tmp_dir("progress");
    let blob = tmp.join("p.postcard");
    let e = interaug(&[
        "export",
        dir.to_str().unwrap(),
        "-o",
        blob.to_str().unwrap(),
        "--int16",
        "none",
    ]);
    ok(&e);
    let err = String::from_utf8_lossy(&e.stderr);
    assert!(err.contains("calibrating ["), "{err}");
    // as many cases as the calibration file holds
    let n = interaug_exporter::files::ModelDir::load(&dir)
        .and_then(|d| d.calibration())
        .map(|c| c.cases.len())
        .unwrap_or_else(|e| panic!("{e}"));
    assert!(err.contains(&format!("{n}/{n} cases")), "{err}");
    // The all-int8 blob misses the default bounds; loose ones pass.
    let v = interaug(&[
        "verify",
        blob.to_str().unwrap(),
        "--traces",
        dir.join("traces.safetensors").to_str().unwrap(),
        "--max-e-r",
        "100",
        "--max-err",
        "100",
        "--max-delta-e-b",
        "100",
        "--max-delta-jpd",
        "100",
        "--max-b-s",
        "1",
    ]);
    assert!(ok(&v).contains("PASS"));
    let err = String::from_utf8_lossy(&v.stderr);
    assert!(
        err.contains("verifying [") && err.contains("44/44 cases"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&tmp);
}

fn png_size(path: &Path) -> (u32, u32) {
    let b = std::fs::read(path).unwrap();
    assert_eq!(&b[..8], b"\x89PNG\r\n\x1a\n", "{}", path.display());
    assert_eq!(&b[12..16], b"IHDR");
    let be = |i: usize| u32::from_be_bytes(b[i..i + 4].try_into().unwrap());
    (be(16), be(20))
}

#[test]
fn demo_writes_what_it_names_and_its_numbers_match_its_files() {
    use interaug_exporter::{metrics, tensor::Clip};
    let Some(dir) = fixture() else {
        panic!("fixtures/cmu25-small is needed");
    };
    let tmp = tmp_dir("demo");
    let out_dir = tmp.join("demo");
    let o = interaug(&[
        "demo",
        "--model",
        dir.to_str().unwrap(),
        "--out",
        out_dir.to_str().unwrap(),
        "--template",
        "highfive",
        "--scales",
        "0.9",
        "--gif-step",
        "2",
    ]);
    let stdout = ok(&o);
    assert!(stdout.contains("output folder:"), "{stdout}");
    assert!(stdout.contains("golden traces (44 cases"), "{stdout}");
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out_dir.join("report.json")).unwrap())
            .unwrap();
    let cases = report["cases"].as_array().unwrap();
    let names: Vec<&str> = cases.iter().map(|c| c["name"].as_str().unwrap()).collect();
    assert_eq!(
        names,
        [
            "highfive-generate-seed1",
            "highfive-retarget-b0.90",
            "highfive-adapt-b0.90"
        ]
    );
    assert!(out_dir.join("cmu25-small.postcard").is_file());
    assert!(stdout.contains("cmu25-small.postcard"));
    let (w, h) = png_size(&out_dir.join("error_over_time.png"));
    assert!(w >= 800 && h >= 400, "{w}×{h}");

    let md = interaug_exporter::files::ModelDir::load(&dir).unwrap();
    let parents = &md.config.parents;
    let clip = |p: PathBuf| {
        let (shape, data) = read_npy(&p);
        Clip::from_vec(shape[0], shape[1], data).unwrap()
    };
    for (c, name) in cases.iter().zip(&names) {
        assert!(
            stdout.contains(&format!("{name}/")),
            "{name} not listed:\n{stdout}"
        );
        let case = out_dir.join(name);
        // The animation: 960 × 420, one GIF frame per second clip frame.
        let file = std::fs::File::open(case.join("animation.gif")).unwrap();
        let mut opts = gif::DecodeOptions::new();
        opts.set_color_output(gif::ColorOutput::Indexed);
        let mut dec = opts.read_info(file).unwrap();
        assert_eq!((dec.width(), dec.height()), (960, 420));
        let mut frames = 0;
        while dec.read_next_frame().unwrap().is_some() {
            frames += 1;
        }
        let t = c["frames"].as_u64().unwrap() as usize;
        assert_eq!(frames, t.div_ceil(2), "{name}");
        let (sw, sh) = png_size(&case.join("contact_sheet.png"));
        assert!(sw > sh && sh > 300, "{sw}×{sh}");

        // The table's numbers are those of the files written.
        let fixed_a = clip(case.join("fixed/q_A.npy"));
        let float_a = clip(case.join("float/q_A.npy"));
        let fixed_b = clip(case.join("fixed/q_B.npy"));
        let float_b = clip(case.join("float/q_B.npy"));
        assert_eq!(fixed_a.frames(), t);
        let e_r_a = 1e3 * metrics::e_r(&fixed_a, &float_a).unwrap();
        let e_r_b = 1e3 * metrics::e_r(&fixed_b, &float_b).unwrap();
        assert!(
            (c["e_r_a_mm"].as_f64().unwrap() - e_r_a).abs() < 1e-9,
            "{name}"
        );
        assert!(
            (c["e_r_b_mm"].as_f64().unwrap() - e_r_b).abs() < 1e-9,
            "{name}"
        );
        // Fixed point close to float, but not identical (it is a different
        // computation: a table of zeros would fail here).
        assert!(e_r_a > 0.0 && e_r_a < 1.0, "{name}: E_r A {e_r_a} mm");
        for what in ["fixed", "float"] {
            let c = std::fs::read(case.join(what).join("motion.c3d")).unwrap();
            assert_eq!((c[0], c[1], c[512 + 3]), (2, 0x50, 84), "{name} {what}");
        }
        let (_, rows) = read_csv(&case.join("fixed/motion.csv"));
        assert_eq!(rows.len(), fixed_a.frames() + fixed_b.frames());
        assert_eq!(rows[0].2[..], fixed_a.frame(0)[..]);

        // Every file the report lists is there, the BVH pairs among them,
        // and listed on stdout.
        let listed: Vec<&str> = c["files"]
            .as_array()
            .unwrap()
            .iter()
            .map(|f| f.as_str().unwrap())
            .collect();
        for f in ["fixed/A.bvh", "fixed/B.bvh", "float/A.bvh", "float/B.bvh"] {
            assert!(listed.contains(&f), "{name}: {listed:?}");
        }
        for f in &listed {
            assert!(case.join(f).is_file(), "{name}/{f}");
        }
        assert!(stdout.contains("A.bvh,B.bvh"), "{stdout}");
        for what in ["fixed", "float"] {
            let text = std::fs::read_to_string(case.join(what).join("B.bvh")).unwrap();
            let parsed = interaug_exporter::bvh::parse(&text).unwrap();
            assert_eq!(parsed.frames.len(), fixed_b.frames(), "{name} {what}");
            assert_eq!(parsed.joints.len(), 25, "{name} {what}");
        }
        // fixed/: the files `run --bvh` writes for the case from the blob.
        let run_args: Option<Vec<&str>> = match c["task"].as_str().unwrap() {
            "retarget" => Some(vec!["--task", "retarget", "--scale", "0.9"]),
            "generate" => Some(vec!["--task", "generate", "--seed", "1"]),
            _ => None,
        };
        if let Some(task) = run_args {
            let bvh_dir = tmp.join(format!("run-bvh-{name}"));
            let blob = out_dir.join("cmu25-small.postcard");
            let cfg = dir.join("config.json");
            let mut args = vec!["run", blob.to_str().unwrap(), "--template", "highfive"];
            args.extend(task);
            args.extend(["--config", cfg.to_str().unwrap()]);
            args.extend(["--bvh", bvh_dir.to_str().unwrap()]);
            ok(&interaug(&args));
            for f in ["A.bvh", "B.bvh"] {
                assert!(
                    std::fs::read(bvh_dir.join(f)).unwrap()
                        == std::fs::read(case.join("fixed").join(f)).unwrap(),
                    "{name}: {f} differs from run --bvh's"
                );
            }
        }

        // B's bone scale reached: recomputed from the files.
        let tpl = md.templates.get("highfive").unwrap();
        let base = metrics::bone_lengths(&tpl.q_b, 0, parents).unwrap();
        let (mut sum, mut n) = (0.0, 0);
        for t in 0..fixed_b.frames() {
            let lens = metrics::bone_lengths(&fixed_b, t, parents).unwrap();
            for (l, b) in lens.iter().zip(&base) {
                if *b >= metrics::ZERO_BONE {
                    sum += l / b;
                    n += 1;
                }
            }
        }
        let reached = c["b_scale_reached"][1].as_f64().unwrap();
        assert!((reached - sum / n as f64).abs() < 1e-9, "{name}: {reached}");
        match c["task"].as_str().unwrap() {
            // B is the given motion, scaled by exactly 0.9 (up to the
            // runtime's position rounding).
            "adapt" => {
                assert!((reached - 0.9).abs() < 1e-3, "{name}: {reached}");
                assert!(!case.join("fixed/b_s.npy").exists());
            }
            task => {
                let (_, b_s) = read_npy(&case.join("fixed/b_s.npy"));
                assert_eq!(b_s.len(), 24, "{task}");
                let asked = c["b_scale_requested"].as_f64().unwrap();
                if task == "retarget" {
                    assert!((asked - 0.9).abs() < 1e-6, "{asked}");
                    // The uniform 0.9 gives the zero-length bones the
                    // model's rule.
                    let want = uniform_b_s_of(&dir, "highfive", 0.9);
                    for (k, (&v, &w)) in b_s.iter().zip(&want).enumerate() {
                        assert!((v - w).abs() < 1e-3, "{name} bone {k}: {v}, not {w}");
                    }
                }
            }
        }
    }
    let _ = std::fs::remove_dir_all(&tmp);
}

/// The all-int8 blob of the small fixture, exported once for the tests
/// below (in this process's temporary folder).
fn int8_blob() -> &'static Path {
    static BLOB: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    BLOB.get_or_init(|| {
        let dir = fixture().expect("fixtures/cmu25-small is needed");
        let tmp = tmp_dir("int8-blob");
        let blob = tmp.join("int8.postcard");
        ok(&interaug(&[
            "export",
            dir.to_str().unwrap(),
            "-o",
            blob.to_str().unwrap(),
            "--int16",
            "none",
        ]));
        blob
    })
}

/// The fraction bits of [`int8_blob`]'s bone scales and positions.
fn blob_fracs() -> (u8, u8) {
    let bytes = std::fs::read(int8_blob()).unwrap();
    let model = interaug_exporter::host::load(&bytes, int8_blob()).unwrap();
    (model.tensors().ggru1.cond_frac, model.pos_frac())
}

fn err(out: &Output) -> String {
    assert!(
        !out.status.success(),
        "exit 0: {}",
        String::from_utf8_lossy(&out.stdout)
    );
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// Every file in `dir` and below, relative, sorted.
fn tree(dir: &Path) -> Vec<String> {
    let mut v = Vec::new();
    let mut todo = vec![dir.to_owned()];
    while let Some(d) = todo.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            v.push(p.strip_prefix(dir).unwrap().display().to_string());
            if p.is_dir() {
                todo.push(p);
            }
        }
    }
    v.sort();
    v
}

fn write_f32(path: &Path, key: &str, shape: &[usize], data: &[f32]) {
    let bytes: Vec<u8> = data.iter().flat_map(|v| v.to_le_bytes()).collect();
    let view =
        safetensors::tensor::TensorView::new(safetensors::Dtype::F32, shape.to_vec(), &bytes)
            .unwrap();
    std::fs::write(path, safetensors::serialize([(key, view)], None).unwrap()).unwrap();
}

#[test]
fn outputs_that_are_inputs_or_each_other_are_refused() {
    let dir = fixture().expect("fixtures/cmu25-small is needed");
    let tmp = tmp_dir("same-path");
    let blob = tmp.join("in.postcard");
    std::fs::copy(int8_blob(), &blob).unwrap();
    let before = std::fs::read(&blob).unwrap();
    let b = blob.to_str().unwrap();
    let run = |extra: &[&str]| {
        let mut args = vec!["run", b, "--task", "generate", "--template", "pull"];
        args.extend_from_slice(extra);
        interaug(&args)
    };
    // --out over the blob, also spelled another way.
    let dotted = tmp.join("sub/../in.postcard");
    for out in [b, dotted.to_str().unwrap()] {
        let e = err(&run(&["--out", out]));
        assert!(
            e.contains("the blob (an input)") && e.contains("nothing was written"),
            "{e}"
        );
    }
    assert_eq!(
        std::fs::read(&blob).unwrap(),
        before,
        "the blob was changed"
    );
    // Over --config and --latents.
    let config = tmp.join("config.json");
    std::fs::copy(dir.join("config.json"), &config).unwrap();
    let c = config.to_str().unwrap();
    let e = err(&run(&["--config", c, "--csv", c]));
    assert!(
        e.contains("--csv would write") && e.contains("--config (an input)"),
        "{e}"
    );
    let e = err(&run(&["--latents", c, "--c3d", c]));
    assert!(e.contains("--latents (an input)"), "{e}");
    // Two outputs on one file, one of them not existing yet (nor its
    // folder): nothing written, no folder made.
    let (x, y) = (tmp.join("m.out"), tmp.join("new/../m.out"));
    let e = err(&run(&[
        "--out",
        x.to_str().unwrap(),
        "--csv",
        y.to_str().unwrap(),
    ]));
    assert!(e.contains("--out (another output)"), "{e}");
    // --npy's files count as outputs too.
    let q_a = tmp.join("q_A.npy");
    let e = err(&run(&[
        "--c3d",
        q_a.to_str().unwrap(),
        "--npy",
        tmp.to_str().unwrap(),
    ]));
    assert!(e.contains("--npy (q_A.npy)"), "{e}");
    // An output that is a folder.
    let e = err(&run(&["--out", tmp.to_str().unwrap()]));
    assert!(e.contains("is a folder"), "{e}");
    assert_eq!(tree(&tmp), ["config.json", "in.postcard"]);

    // export -o over a file of the model folder, or over --traces.
    let model = tmp.join("model");
    std::fs::create_dir_all(&model).unwrap();
    for f in [
        "config.json",
        "weights.safetensors",
        "templates.safetensors",
        "calibration.safetensors",
    ] {
        std::fs::copy(dir.join(f), model.join(f)).unwrap();
    }
    let weights = model.join("weights.safetensors");
    let w_before = std::fs::read(&weights).unwrap();
    let m = model.to_str().unwrap();
    let e = err(&interaug(&["export", m, "-o", weights.to_str().unwrap()]));
    assert!(
        e.contains("the model folder's weights.safetensors (an input)"),
        "{e}"
    );
    let cal = model.join("calibration.safetensors");
    let other = tmp.join("cal.safetensors");
    std::fs::copy(&cal, &other).unwrap();
    let o = other.to_str().unwrap();
    let e = err(&interaug(&["export", m, "--traces", o, "-o", o]));
    assert!(e.contains("--traces (an input)"), "{e}");
    assert_eq!(std::fs::read(&weights).unwrap(), w_before);

    // demo: two scales that name the same case folder.
    let out = tmp.join("demo");
    let e = err(&interaug(&[
        "demo",
        "--model",
        m,
        "--out",
        out.to_str().unwrap(),
        "--scales",
        "0.901,0.899",
    ]));
    assert!(
        e.contains("retarget-b0.90") && e.contains("another output"),
        "{e}"
    );
    assert!(!out.exists());
    let _ = std::fs::remove_dir_all(&tmp);
}

#[test]
fn a_failed_run_leaves_no_output_and_no_temporary() {
    let tmp = tmp_dir("atomic");
    let b = int8_blob().to_str().unwrap();
    let good = tmp.join("motion.safetensors");
    std::fs::write(&good, b"the user's file").unwrap();
    // The second output cannot be written: its folder is a regular file.
    let blocker = tmp.join("blocker");
    std::fs::write(&blocker, b"x").unwrap();
    let bad = blocker.join("m.csv");
    let e = err(&interaug(&[
        "run",
        b,
        "--task",
        "generate",
        "--template",
        "pull",
        "--out",
        good.to_str().unwrap(),
        "--csv",
        bad.to_str().unwrap(),
        "--npy",
        tmp.join("npy").to_str().unwrap(),
    ]));
    assert!(e.contains("m.csv") && e.contains("blocker"), "{e}");
    assert_eq!(std::fs::read(&good).unwrap(), b"the user's file");
    assert_eq!(tree(&tmp), ["blocker", "motion.safetensors"]);

    // The same outputs where they can be written: all of them, and
    // nothing else.
    let csv = tmp.join("ok/m.csv");
    ok(&interaug(&[
        "run",
        b,
        "--task",
        "generate",
        "--template",
        "pull",
        "--out",
        good.to_str().unwrap(),
        "--csv",
        csv.to_str().unwrap(),
    ]));
    assert_ne!(std::fs::read(&good).unwrap(), b"the user's file");
    assert_eq!(
        tree(&tmp),
        ["blocker", "motion.safetensors", "ok", "ok/m.csv"]
    );
    let _ = std::fs::remove_dir_all(&tmp);
}

#[test]
fn scales_outside_the_fixed_point_range_are_refused() {
    let dir = fixture().expect("fixtures/cmu25-small is needed");
    let d = dir.to_str().unwrap();
    let tmp = tmp_dir("scale-range");
    let b = int8_blob().to_str().unwrap();
    let out = tmp.join("m.safetensors");
    let o = out.to_str().unwrap();
    // The blob's B_s format, from the blob.
    let frac = blob_fracs().0;
    let hi = f64::from(i16::MAX) / f64::from(1u32 << frac);
    let range = format!("[{:.6}, {hi:.6}]", 1.0 / f64::from(1u32 << frac));
    let retarget = |scale: &str| {
        interaug(&[
            "run",
            b,
            "--task",
            "retarget",
            "--template",
            "pull",
            "--scale",
            scale,
            "--out",
            o,
        ])
    };
    // 1e-30 would quantize to 0, -1 parses as a number (no `=`), 5 saturates.
    for scale in ["1e-30", "-1", "5"] {
        let e = err(&retarget(scale));
        assert!(
            e.contains("--scale: bone scale (b_s)")
                && e.contains(&range)
                && e.contains(&format!("Q{frac}")),
            "{scale}: {e}"
        );
    }
    let e = err(&retarget("1e-30"));
    assert!(e.contains("= 1e-30 is outside"), "{e}");
    ok(&retarget(&format!("{:.4}", hi - 0.01)));
    std::fs::remove_file(&out).unwrap();
    // A --scales file: the first bone outside is named.
    let mut b_s = vec![1.0f32; 24];
    b_s[3] = 1e-30;
    let f = tmp.join("s.safetensors");
    write_b_s(&f, &b_s);
    let e = err(&interaug(&[
        "run",
        b,
        "--task",
        "retarget",
        "--template",
        "pull",
        "--scales",
        f.to_str().unwrap(),
        "--out",
        o,
    ]));
    assert!(
        e.contains("`b_s` of bone 3 = 1e-30") && e.contains(&range),
        "{e}"
    );
    // The float path accepts what the runtime does.
    for scale in ["-1", "1e-30", "2.5"] {
        let e = err(&interaug(&[
            "float",
            d,
            "--task",
            "retarget",
            "--template",
            "pull",
            "--scale",
            scale,
        ]));
        assert!(
            e.contains("bone-scale range") && e.contains(&range),
            "{scale}: {e}"
        );
    }
    let e = err(&interaug(&[
        "float",
        d,
        "--task",
        "adapt",
        "--template",
        "pull",
        "--scale",
        "-1",
    ]));
    assert!(e.contains("bone-scale range"), "{e}");
    assert!(!out.exists());
    let _ = std::fs::remove_dir_all(&tmp);
}

#[test]
fn demo_checks_its_arguments_before_exporting() {
    let dir = fixture().expect("fixtures/cmu25-small is needed");
    let tmp = tmp_dir("demo-args");
    let out = tmp.join("demo");
    for scales in ["3", "-1", "0.8,1e-30"] {
        let o = interaug(&[
            "demo",
            "--model",
            dir.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--scales",
            scales,
        ]);
        let e = err(&o);
        assert!(
            e.contains("--scales: bone scale (b_s)") && e.contains("bone-scale range"),
            "{e}"
        );
        assert!(!e.contains("calibrating"), "exported before failing: {e}");
        assert!(!out.exists(), "{scales}: left {:?}", tree(&out));
    }
    let _ = std::fs::remove_dir_all(&tmp);
}

#[test]
fn motion_b_with_no_frames_a_wrong_shape_or_far_positions_is_refused() {
    let tmp = tmp_dir("motion-b");
    let b = int8_blob().to_str().unwrap();
    let out = tmp.join("m.safetensors");
    let config = fixture().unwrap().join("config.json");
    let adapt = |f: &Path| {
        interaug(&[
            "run",
            b,
            "--task",
            "adapt",
            "--template",
            "pull",
            "--motion-b",
            f.to_str().unwrap(),
            "--config",
            config.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
    };
    let f = tmp.join("q.safetensors");
    for shape in [[0, 25, 3], [4, 24, 3]] {
        write_f32(&f, "q_B", &shape, &vec![0.0; shape.iter().product()]);
        let e = err(&adapt(&f));
        assert!(e.contains("expected [T ≥ 1, 25, 3]"), "{shape:?}: {e}");
        assert!(!e.contains("[0, 25, 3], expected") || shape[0] == 0, "{e}");
    }
    // 100 m away at frame 2, joint 7: refused, not clamped.
    let mut q = vec![0.5f32; 4 * 25 * 3];
    q[(2 * 25 + 7) * 3 + 1] = 100.0;
    write_f32(&f, "q_B", &[4, 25, 3], &q);
    let pos_frac = blob_fracs().1;
    let hi = f64::from(i16::MAX) / f64::from(1u32 << pos_frac);
    let e = err(&adapt(&f));
    assert!(
        e.contains(
            "`q_B` at frame 2, joint 7 (RightUpLeg), y = 100 is outside the blob's position range"
        ) && e.contains(&format!("{hi:.6}] m (Q{pos_frac}")),
        "{e}"
    );
    q[(2 * 25 + 7) * 3 + 1] = 0.5;
    write_f32(&f, "q_B", &[4, 25, 3], &q);
    ok(&adapt(&f));
    let _ = std::fs::remove_dir_all(&tmp);
}

#[test]
fn messages_name_what_they_are_about() {
    let tmp = tmp_dir("messages");
    let b = int8_blob().to_str().unwrap();
    // verify: traces without config.json beside them.
    let traces = tmp.join("traces.safetensors");
    std::fs::copy(fixture().unwrap().join("traces.safetensors"), &traces).unwrap();
    let e = err(&interaug(&[
        "verify",
        b,
        "--traces",
        traces.to_str().unwrap(),
    ]));
    let looked = tmp.canonicalize().unwrap().join("config.json");
    assert!(e.contains(&format!("no {}", looked.display())), "{e}");

    // run: each file's line says what that file holds.
    let csv = tmp.join("m.csv");
    let st = tmp.join("m.safetensors");
    let printed = ok(&interaug(&[
        "run",
        b,
        "--task",
        "retarget",
        "--template",
        "pull",
        "--scale",
        "1.1",
        "--csv",
        csv.to_str().unwrap(),
        "--out",
        st.to_str().unwrap(),
    ]));
    let line = |p: &Path| {
        printed
            .lines()
            .find(|l| l.starts_with(&format!("wrote {}:", p.display())))
            .unwrap_or_else(|| panic!("no line for {}: {printed}", p.display()))
            .to_owned()
    };
    assert!(!line(&csv).contains("b_s"), "{printed}");
    assert!(line(&csv).contains("rows"), "{printed}");
    assert!(line(&st).contains("b_s [24]"), "{printed}");

    // A blob with a bad magic: its bytes in hex with 0x.
    let mut bad = std::fs::read(int8_blob()).unwrap();
    bad[..4].copy_from_slice(b"XAUG");
    let nb = tmp.join("bad.postcard");
    std::fs::write(&nb, bad).unwrap();
    let e = err(&interaug(&["inspect", nb.to_str().unwrap()]));
    assert!(
        e.contains("0x58, 0x41, 0x55, 0x47") && e.contains("0x49"),
        "{e}"
    );
    let _ = std::fs::remove_dir_all(&tmp);
}

/// A command whose standard output fails: a reader that closed the pipe
/// before the first line (`interaug inspect blob | head -0`) is no error
/// (exit 0, no panic); a full disk is (exit 1, named).
fn stdout_closed_or_full(args: &[&str]) {
    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader);
    let out = std::process::Command::new(common::bin())
        .args(args)
        .stdout(writer)
        .stderr(std::process::Stdio::piped())
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{:?}: {err}", out.status);
    assert!(!err.contains("panicked"), "{err}");
    if Path::new("/dev/full").exists() {
        let full = std::fs::OpenOptions::new()
            .write(true)
            .open("/dev/full")
            .unwrap();
        let out = std::process::Command::new(common::bin())
            .args(args)
            .stdout(full)
            .output()
            .unwrap();
        let err = common::refused(&out);
        assert!(err.contains("writing to standard output"), "{err}");
    }
}
