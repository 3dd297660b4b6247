//! BVH output (`interaug::bvh`, `run --bvh`, `augment --format bvh`):
//! forward kinematics of the written files against the output re-posed
//! with the files' bone lengths along its own bone directions, on every
//! golden case of both models (both characters, the root included); the
//! raw positions' deviation reported; the offsets (zero-length bones at 0,
//! B's = the template's × B_s); and the command line's paths and refusals.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

mod common;
use common::{interaug, ok, refused};

use interaug_exporter::bvh::{self, Bvh, Skeleton, CMU_UNIT_M};
use interaug_exporter::files::{ModelDir, Traces, TRACES_FILE};
use interaug_exporter::host::RunOutput;
use interaug_exporter::tensor::Clip;

/// Forward kinematics of the file against the re-posed output (metres).
const REPOSED_BOUND_M: f64 = 1e-3;
/// The same, as the writer's six decimals allow (well under the bound
/// above; a regression of the fit shows here first).
const PRECISION_BOUND_M: f64 = 1e-5;
/// Forward kinematics against the raw output: what a fixed skeleton cannot
/// carry (the network's bone lengths against the file's, summed along each
/// chain). Reported, not a quality the writer can change; the bounds hold
/// the numbers of docs/MOTION_FORMATS.md, measured over the 88 golden cases
/// of both models: A max 42.1 mm, mean 2.60 mm; B max 290.7 mm, mean
/// 8.62 mm. The worst are at B_s 0.65, outside the training range (B's
/// right forearm there is 1.9 times the asked length).
const RAW_MAX_BOUND_M: [f64; 2] = [0.05, 0.32];
const RAW_MEAN_BOUND_M: [f64; 2] = [0.0035, 0.01];

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../fixtures")
}

fn distance(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

fn pos(c: &Clip, t: usize, j: usize) -> [f64; 3] {
    c.position(t, j).map(f64::from)
}

/// The output re-posed with the file's bone lengths: the root where the
/// output's is, each bone (its length from the file's offset) along the
/// output's own bone direction. Computed here from the raw output and the
/// parsed offsets only, not by the writer.
fn reposed(motion: &Clip, parents: &[i64], file: &Bvh, names: &[String]) -> Clip {
    let j = motion.joints();
    let mut data = Vec::with_capacity(motion.frames() * j * 3);
    for t in 0..motion.frames() {
        let mut p: Vec<[f64; 3]> = Vec::with_capacity(j);
        for k in 0..j {
            if parents[k] < 0 {
                p.push(pos(motion, t, k));
                continue;
            }
            let par = parents[k] as usize;
            let o = file.joints[file.joint(&names[k]).unwrap()].offset;
            let len = distance(o, [0.0; 3]) * CMU_UNIT_M;
            let d = {
                let (a, b) = (pos(motion, t, par), pos(motion, t, k));
                let v = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
                let n = distance(v, [0.0; 3]);
                if len > 0.0 {
                    assert!(n > 1e-6, "a bone of length without a direction");
                }
                v.map(|x| if n > 0.0 { x / n } else { 0.0 })
            };
            let q = p[par];
            p.push([q[0] + len * d[0], q[1] + len * d[1], q[2] + len * d[2]]);
        }
        data.extend(p.iter().flatten().map(|&v| v as f32));
    }
    Clip::from_vec(motion.frames(), j, data).unwrap()
}

/// Forward kinematics of `file` in the skeleton's joint order.
fn fk(file: &Bvh, names: &[String]) -> Vec<Vec<[f64; 3]>> {
    let p = file.positions(CMU_UNIT_M).unwrap();
    let index: Vec<usize> = names.iter().map(|n| file.joint(n).unwrap()).collect();
    (0..p.frames())
        .map(|t| index.iter().map(|&i| pos(&p, t, i)).collect())
        .collect()
}

#[derive(Default)]
struct Deviation {
    max: f64,
    sum: f64,
    n: usize,
    worst: String,
}

impl Deviation {
    fn add(&mut self, d: f64, what: impl FnOnce() -> String) {
        if d > self.max {
            self.max = d;
            self.worst = what();
        }
        self.sum += d;
        self.n += 1;
    }
    fn mean(&self) -> f64 {
        self.sum / self.n.max(1) as f64
    }
}

#[test]
fn golden_cases_give_back_the_reposed_output_within_1_mm() {
    let mut reposed_all = Deviation::default();
    // Per character, A then B.
    let mut raw_all = [Deviation::default(), Deviation::default()];
    let mut models = 0;
    for model in ["cmu25-small", "cmu25-paper"] {
        let dir_path = fixtures().join(model);
        let dir = ModelDir::load(&dir_path).unwrap();
        let traces =
            Traces::load(&dir_path.join(TRACES_FILE), &dir.config, &dir.templates).unwrap();
        assert!(traces.cases.len() >= 40, "{model}: golden cases");
        let parents = &dir.config.parents;
        let names = &dir.config.joint_names;
        let skeleton = Skeleton::new(parents, names).unwrap();
        let fps = dir.config.fps as f32;
        let mut raw_model = [Deviation::default(), Deviation::default()];
        let mut reposed_model = Deviation::default();
        for case in &traces.cases {
            let tpl = dir.templates.get(&case.info.template).unwrap();
            let run = RunOutput {
                b_s: case.b_s.clone(),
                q_b: case.q_b.clone(),
                q_a: case.q_a.clone(),
                c_b: Vec::new(),
            };
            let texts = bvh::pair(&skeleton, parents, &run, &tpl.q_a, &tpl.q_b, fps).unwrap();
            let b_s = match &case.b_s {
                Some(b) => b.clone(),
                None => bvh::measured_scales(&case.q_b, &tpl.q_b, parents).unwrap(),
            };
            for (c, (who, text, motion, template, scales)) in [
                ("A", &texts[0], &case.q_a, &tpl.q_a, vec![1.0; 24]),
                ("B", &texts[1], &case.q_b, &tpl.q_b, b_s),
            ]
            .into_iter()
            .enumerate()
            {
                let file = bvh::parse(text).unwrap();
                assert_eq!(file.frames.len(), motion.frames(), "{}", case.info.name);
                assert!((file.frame_time - 1.0 / f64::from(fps)).abs() < 1e-12);
                // Names in the config's order (a depth-first order here).
                let file_names: Vec<&str> = file.joints.iter().map(|j| j.name.as_str()).collect();
                assert_eq!(
                    file_names,
                    names.iter().map(String::as_str).collect::<Vec<_>>()
                );
                // Offsets: the template's frame 0 × the scales, zero-length
                // bones exactly 0.
                for k in 1..25 {
                    let o = file.joints[k].offset;
                    let p = parents[k] as usize;
                    let v = [0, 1, 2].map(|a| pos(template, 0, k)[a] - pos(template, 0, p)[a]);
                    let len = distance(v, [0.0; 3]);
                    if len < 1e-6 {
                        assert_eq!(o, [0.0; 3], "{model} {who}: zero-length bone {k}");
                    } else {
                        let s = f64::from(scales[k - 1]);
                        for a in 0..3 {
                            let want = v[a] * s / CMU_UNIT_M;
                            assert!(
                                (o[a] - want).abs() <= 5e-7 + 1e-12 * want.abs(),
                                "{model} {who} bone {k}: offset {o:?}, template × b_s {want}"
                            );
                        }
                    }
                }
                let got = fk(&file, names);
                let target = reposed(motion, parents, &file, names);
                for (t, frame) in got.iter().enumerate() {
                    for (k, &p) in frame.iter().enumerate() {
                        let what =
                            || format!("{model} {} {who} frame {t} joint {k}", case.info.name);
                        let d = distance(p, pos(&target, t, k));
                        reposed_model.add(d, what);
                        raw_model[c].add(distance(p, pos(motion, t, k)), what);
                    }
                }
            }
        }
        println!(
            "{model}: {} cases, both characters: FK of the BVH against the re-posed output max {:.5} mm, mean {:.5} mm",
            traces.cases.len(),
            1e3 * reposed_model.max,
            1e3 * reposed_model.mean(),
        );
        for (who, m) in ["A", "B"].iter().zip(&raw_model) {
            println!(
                "{model}: {who} against the raw output max {:.3} mm ({}), mean {:.3} mm",
                1e3 * m.max,
                m.worst,
                1e3 * m.mean()
            );
        }
        let [ra, rb] = raw_model;
        let [aa, ab] = &mut raw_all;
        for (all, m) in [(&mut reposed_all, reposed_model), (aa, ra), (ab, rb)] {
            if m.max > all.max {
                all.max = m.max;
                all.worst = m.worst;
            }
            all.sum += m.sum;
            all.n += m.n;
        }
        models += 1;
    }
    assert_eq!(models, 2);
    println!(
        "both models: re-posed max {:.5} mm ({}), mean {:.5} mm",
        1e3 * reposed_all.max,
        reposed_all.worst,
        1e3 * reposed_all.mean()
    );
    for (c, who) in ["A", "B"].iter().enumerate() {
        let m = &raw_all[c];
        println!(
            "both models: {who} raw max {:.3} mm ({}), mean {:.3} mm",
            1e3 * m.max,
            m.worst,
            1e3 * m.mean()
        );
    }
    assert!(reposed_all.max <= REPOSED_BOUND_M, "{}", reposed_all.worst);
    assert!(
        reposed_all.max <= PRECISION_BOUND_M,
        "{}",
        reposed_all.worst
    );
    for (c, m) in raw_all.iter().enumerate() {
        assert!(m.max <= RAW_MAX_BOUND_M[c], "{}", m.worst);
        assert!(m.mean() <= RAW_MEAN_BOUND_M[c], "{}", m.mean());
        // The raw output is not what a fixed skeleton gives back: if this
        // were 0 the re-posing above would test nothing.
        assert!(m.max > 100.0 * reposed_all.max);
    }
}

type M3 = [[f64; 3]; 3];

fn mat_mul(a: &M3, b: &M3) -> M3 {
    let mut m = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            m[i][j] = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    m
}

fn mat_t(a: &M3) -> M3 {
    let mut m = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            m[i][j] = a[j][i];
        }
    }
    m
}

fn mat_apply(m: &M3, v: [f64; 3]) -> [f64; 3] {
    [0, 1, 2].map(|i| (0..3).map(|k| m[i][k] * v[k]).sum())
}

/// The shortest rotation from unit `a` to unit `b` (Rodrigues about a × b).
fn shortest(a: [f64; 3], b: [f64; 3]) -> M3 {
    let k = [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ];
    let s = distance(k, [0.0; 3]);
    let c = (0..3).map(|i| a[i] * b[i]).sum::<f64>();
    let mut m = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    if s < 1e-12 {
        return m;
    }
    let u = k.map(|x| x / s);
    let angle = s.atan2(c);
    let (sn, cs) = angle.sin_cos();
    let ux = [[0.0, -u[2], u[1]], [u[2], 0.0, -u[0]], [-u[1], u[0], 0.0]];
    let ux2 = mat_mul(&ux, &ux);
    for i in 0..3 {
        for j in 0..3 {
            m[i][j] += sn * ux[i][j] + (1.0 - cs) * ux2[i][j];
        }
    }
    m
}

#[test]
fn twist_is_kept_from_the_template() {
    let dir_path = fixtures().join("cmu25-small");
    let dir = ModelDir::load(&dir_path).unwrap();
    let parents = &dir.config.parents;
    let skeleton = Skeleton::new(parents, &dir.config.joint_names).unwrap();

    // The template through the writer: frame 0 is the rest pose (every
    // rotation 0), and its rigid bones come back where they were.
    let tpl = dir.templates.get("handshake").unwrap();
    let text = bvh::character(&skeleton, &tpl.q_a, &tpl.q_a, &[1.0; 24], 30.0).unwrap();
    let file = bvh::parse(&text).unwrap();
    for (i, v) in file.frames[0].iter().enumerate().skip(3) {
        assert!(v.abs() < 1e-4, "channel {i} of frame 0: {v}");
    }
    let p = file.positions(CMU_UNIT_M).unwrap();
    let mut worst = 0.0f64;
    for t in 0..p.frames() {
        for k in 0..25 {
            worst = worst.max(distance(pos(&p, t, k), pos(&tpl.q_a, t, k)));
        }
    }
    assert!(worst < 2e-4, "template through the writer: {worst} m");

    // A golden case: every joint with one child bone turns from the
    // template's rotation by exactly the shortest rotation from the
    // template's bone direction to the output's (no turn about the bone).
    let traces = Traces::load(&dir_path.join(TRACES_FILE), &dir.config, &dir.templates).unwrap();
    let case = traces
        .cases
        .iter()
        .find(|c| c.info.name == "retarget-pull-u1.25-zero")
        .unwrap();
    let tpl = dir.templates.get("pull").unwrap();
    let b_s = case.b_s.clone().unwrap();
    let out =
        bvh::parse(&bvh::character(&skeleton, &case.q_b, &tpl.q_b, &b_s, 30.0).unwrap()).unwrap();
    let reference =
        bvh::parse(&bvh::character(&skeleton, &tpl.q_b, &tpl.q_b, &b_s, 30.0).unwrap()).unwrap();
    let (g_out, g_tpl) = (out.rotations().unwrap(), reference.rotations().unwrap());
    let mut checked = 0;
    let mut worst = 0.0f64;
    for k in 0..25 {
        let kids: Vec<usize> = (1..25)
            .filter(|&c| parents[c] == k as i64 && out.joints[c].offset != [0.0; 3])
            .collect();
        let [c] = kids[..] else { continue };
        let o = out.joints[c].offset;
        let o = o.map(|x| x / distance(o, [0.0; 3]));
        for t in 0..out.frames.len() {
            let (a, b) = (&g_out[t][k], &g_tpl[t][k]);
            let q = mat_mul(a, &mat_t(b));
            let want = shortest(mat_apply(b, o), mat_apply(a, o));
            for i in 0..3 {
                for j in 0..3 {
                    worst = worst.max((q[i][j] - want[i][j]).abs());
                }
            }
            checked += 1;
        }
    }
    // 18 of the 25 joints: all but the hips, the chest (full rotations from
    // three directions each) and the five ends (toes, head, hands).
    assert_eq!(checked, 18 * out.frames.len(), "joints with one child bone");
    println!("rotation against template rotation × swing: max element error {worst:.2e}");
    assert!(worst < 1e-6, "rotation against the swing: {worst}");
}

fn tmp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("interaug-bvh-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The all-int8 export of the small fixture (the quickest), made once.
fn blob() -> &'static str {
    static BLOB: OnceLock<String> = OnceLock::new();
    BLOB.get_or_init(|| {
        let b = tmp_dir("blob").join("small.postcard").display().to_string();
        let d = fixtures().join("cmu25-small");
        ok(&interaug(&[
            "export",
            d.to_str().unwrap(),
            "-o",
            &b,
            "--int16",
            "none",
        ]));
        b
    })
}

fn config() -> String {
    fixtures()
        .join("cmu25-small/config.json")
        .display()
        .to_string()
}

fn read_clip(path: &Path, key: &str) -> Clip {
    let (shape, v) = interaug_exporter::host::read_f32_tensors(path, &[(key, &[0, 25, 3])])
        .unwrap()
        .pop()
        .unwrap();
    Clip::from_vec(shape[0], 25, v).unwrap()
}

#[test]
fn run_writes_a_and_b_through_the_output_set() {
    let tmp = tmp_dir("run");
    let b = blob();
    let cfg = config();
    let dir = fixtures().join("cmu25-small");
    let parents = ModelDir::load(&dir).unwrap().config.parents;
    let names = ModelDir::load(&dir).unwrap().config.joint_names;
    for (task, extra) in [
        ("retarget", vec!["--scale", "1.2"]),
        ("generate", vec!["--seed", "3"]),
    ] {
        let out = tmp.join(task);
        let st = out.join("m.safetensors");
        let mut args = vec![
            "run",
            b,
            "--task",
            task,
            "--template",
            "pull",
            "--config",
            &cfg,
        ];
        args.extend(extra);
        let (o, s) = (out.display().to_string(), st.display().to_string());
        args.extend(["--bvh", &o, "--out", &s]);
        let printed = ok(&interaug(&args));
        assert!(
            printed.contains("A.bvh") && printed.contains("B.bvh"),
            "{printed}"
        );
        for (file, key) in [("A.bvh", "q_A"), ("B.bvh", "q_B")] {
            let text = std::fs::read_to_string(out.join(file)).unwrap();
            let parsed = bvh::parse(&text).unwrap();
            let motion = read_clip(&st, key);
            assert_eq!(parsed.frames.len(), motion.frames());
            let got = fk(&parsed, &names);
            let target = reposed(&motion, &parents, &parsed, &names);
            for (t, frame) in got.iter().enumerate() {
                for (k, &p) in frame.iter().enumerate() {
                    let d = distance(p, pos(&target, t, k));
                    assert!(
                        d <= REPOSED_BOUND_M,
                        "{task} {file} frame {t} joint {k}: {d} m"
                    );
                }
            }
        }
    }
    // Without --config the joints are j0, j1, ….
    let plain = tmp.join("plain");
    let p = plain.display().to_string();
    ok(&interaug(&[
        "run",
        b,
        "--task",
        "generate",
        "--template",
        "pull",
        "--bvh",
        &p,
    ]));
    let text = std::fs::read_to_string(plain.join("A.bvh")).unwrap();
    assert!(
        text.contains("ROOT j0") && text.contains("JOINT j24"),
        "{}",
        &text[..200]
    );
    let _ = std::fs::remove_dir_all(&tmp);
}

#[test]
fn bad_bvh_paths_are_refused_and_nothing_is_written() {
    let tmp = tmp_dir("bad");
    let b = blob();
    let cfg = config();
    let csv = tmp.join("m.csv").display().to_string();
    let run = |bvh_dir: &str, config: &str| {
        interaug(&[
            "run",
            b,
            "--task",
            "retarget",
            "--template",
            "pull",
            "--scale",
            "0.9",
            "--config",
            config,
            "--csv",
            &csv,
            "--bvh",
            bvh_dir,
        ])
    };
    // --bvh names a file: its files cannot be made; the CSV is not written.
    let file = tmp.join("a-file");
    std::fs::write(&file, b"x").unwrap();
    let e = refused(&run(file.to_str().unwrap(), &cfg));
    assert!(e.contains("A.bvh"), "{e}");
    assert!(!Path::new(&csv).exists());
    assert_eq!(std::fs::read(&file).unwrap(), b"x");
    // A.bvh is a folder there.
    let d = tmp.join("with-folder");
    std::fs::create_dir_all(d.join("A.bvh")).unwrap();
    let e = refused(&run(d.to_str().unwrap(), &cfg));
    assert!(e.contains("--bvh (A.bvh) is a folder"), "{e}");
    // An output that is an input: --config at DIR/B.bvh.
    let d = tmp.join("input");
    std::fs::create_dir_all(&d).unwrap();
    let input = d.join("B.bvh");
    std::fs::copy(config(), &input).unwrap();
    let e = refused(&run(d.to_str().unwrap(), input.to_str().unwrap()));
    assert!(
        e.contains("--bvh (B.bvh)") && e.contains("--config (an input)"),
        "{e}"
    );
    assert!(!d.join("A.bvh").exists() && !Path::new(&csv).exists());
    // No temporaries left anywhere.
    let mut left = Vec::new();
    let mut todo = vec![tmp.clone()];
    while let Some(dir) = todo.pop() {
        for e in std::fs::read_dir(&dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                todo.push(p.clone());
            }
            if p.file_name().unwrap().to_string_lossy().contains(".tmp-") {
                left.push(p);
            }
        }
    }
    assert!(left.is_empty(), "{left:?}");
    let _ = std::fs::remove_dir_all(&tmp);
}

#[test]
fn augment_writes_bvh_pairs_in_the_manifest_and_resumes() {
    let tmp = tmp_dir("augment");
    let b = blob();
    let cfg = config();
    let out = tmp.join("aug");
    let o = out.display().to_string();
    let args = [
        "augment",
        b,
        "--templates",
        "handshake,pull",
        "--scales",
        "0.9,1.1",
        "--format",
        "bvh,npy",
        "--config",
        &cfg,
        "--jobs",
        "1",
        "--out",
        &o,
    ];
    ok(&interaug(&args));
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(manifest["formats"], serde_json::json!(["bvh", "npy"]));
    let motions = manifest["motions"].as_array().unwrap();
    assert_eq!(motions.len(), 4);
    let m0 = &motions[0];
    let name = m0["name"].as_str().unwrap();
    let paths: Vec<&str> = m0["files"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f["path"].as_str().unwrap())
        .collect();
    assert_eq!(
        paths[..2],
        [
            format!("motions/{name}/A.bvh"),
            format!("motions/{name}/B.bvh")
        ]
    );
    for f in m0["files"].as_array().unwrap() {
        let bytes = std::fs::read(out.join(f["path"].as_str().unwrap())).unwrap();
        assert_eq!(f["bytes"].as_u64().unwrap(), bytes.len() as u64);
    }
    // The same files as `interaug run --bvh` for the same inputs.
    let run_dir = tmp.join("run");
    let r = run_dir.display().to_string();
    ok(&interaug(&[
        "run",
        b,
        "--task",
        "retarget",
        "--template",
        "handshake",
        "--scale",
        "0.9",
        "--config",
        &cfg,
        "--bvh",
        &r,
    ]));
    assert_eq!(name, "handshake-retarget-b0.9-zero");
    for file in ["A.bvh", "B.bvh"] {
        assert_eq!(
            std::fs::read(run_dir.join(file)).unwrap(),
            std::fs::read(out.join("motions").join(name).join(file)).unwrap(),
            "{file}"
        );
    }
    // Resume: nothing to do; a deleted B.bvh is written again, the same.
    let printed = ok(&interaug(&args));
    assert!(printed.contains("4 already done, 0 run"), "{printed}");
    let b_path = out.join("motions").join(name).join("B.bvh");
    let before = std::fs::read(&b_path).unwrap();
    std::fs::remove_file(&b_path).unwrap();
    let printed = ok(&interaug(&args));
    assert!(printed.contains("3 already done, 1 run"), "{printed}");
    assert_eq!(std::fs::read(&b_path).unwrap(), before);
    let e = refused(&interaug(&[
        "augment",
        b,
        "--templates",
        "pull",
        "--format",
        "bvh,fbx",
        "--out",
        &o,
    ]));
    assert!(e.contains("bvh"), "{e}");
    let _ = std::fs::remove_dir_all(&tmp);
}
