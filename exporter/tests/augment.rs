//! `interaug augment` end to end on the small fixture: spec expansion (file,
//! JSON, flags, shards), N shards merged equal to one run bit for bit, an
//! interrupted run resumed, bad specs refused before anything is written,
//! merge refusals, the manifest against the files, the float path, and the
//! Slurm and Indexed Job recipes of docs/augment/ run as written.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

mod common;
use common::{bin, config_parents, interaug, ok, refused, uniform_b_s, zero_bone_rule};

fn fixture() -> PathBuf {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../fixtures/cmu25-small");
    assert!(
        dir.join("config.json").is_file(),
        "fixtures/cmu25-small is needed"
    );
    dir
}

fn config() -> String {
    fixture().join("config.json").display().to_string()
}

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn tmp_dir(name: &str) -> PathBuf {
    let tmp = std::env::temp_dir().join(format!("interaug-aug-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp);
    std::fs::create_dir_all(&tmp).unwrap();
    tmp
}

/// The default export of the small fixture, made once.
fn blob() -> &'static str {
    static BLOB: OnceLock<String> = OnceLock::new();
    BLOB.get_or_init(|| {
        let blob = tmp_dir("blob").join("small.postcard");
        let b = blob.display().to_string();
        ok(&interaug(&[
            "export",
            fixture().to_str().unwrap(),
            "-o",
            &b,
        ]));
        b
    })
}

/// 2 templates × 2 scales × (unchanged + LeftForeArm × 0.9) × seed 2 = 8.
const SMALL_SPEC: &str = r#"
templates = ["highfive", "handshake"]
scales = [0.8, 1.0]
seeds = [2]

[[bones]]
bone = "LeftForeArm"
factors = [0.9]
"#;

const ALL_FORMATS: &str = "safetensors,npy,csv,c3d";

fn small_spec() -> &'static str {
    static SPEC: OnceLock<String> = OnceLock::new();
    SPEC.get_or_init(|| {
        let p = tmp_dir("spec").join("small.toml");
        std::fs::write(&p, SMALL_SPEC).unwrap();
        p.display().to_string()
    })
}

/// One unsharded run of [`SMALL_SPEC`] in every format (2 threads).
fn small_run() -> &'static Path {
    static RUN: OnceLock<PathBuf> = OnceLock::new();
    RUN.get_or_init(|| {
        let out = tmp_dir("small-run").join("aug");
        let o = interaug(&[
            "augment",
            blob(),
            "--spec",
            small_spec(),
            "--config",
            &config(),
            "--format",
            ALL_FORMATS,
            "--jobs",
            "2",
            "--out",
            out.to_str().unwrap(),
        ]);
        let stdout = ok(&o);
        assert!(
            stdout.contains(
                "8 motions in the spec, 8 in shard 0/1; 0 already done, 8 run on 2 threads"
            ),
            "{stdout}"
        );
        // The progress bar, with the rate and the time left.
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert!(
            stderr.contains("augmenting [") && stderr.contains("ETA"),
            "{stderr}"
        );
        out
    })
}

/// Every file under `dir` with its bytes, by relative path.
fn files(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut todo = vec![dir.to_owned()];
    while let Some(d) = todo.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                todo.push(p);
            } else {
                let rel = p.strip_prefix(dir).unwrap().display().to_string();
                out.insert(rel, std::fs::read(&p).unwrap());
            }
        }
    }
    out
}

/// Asserts that two folders hold the same files with the same bytes.
fn same_tree(a: &Path, b: &Path) {
    let (fa, fb) = (files(a), files(b));
    let (ka, kb): (Vec<&String>, Vec<&String>) = (fa.keys().collect(), fb.keys().collect());
    assert_eq!(
        ka,
        kb,
        "{} and {} hold other files",
        a.display(),
        b.display()
    );
    for (k, v) in &fa {
        assert!(
            v == &fb[k],
            "{k} differs between {} and {}",
            a.display(),
            b.display()
        );
    }
}

fn manifest(dir: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(dir.join("manifest.json")).unwrap()).unwrap()
}

fn f32s(v: &serde_json::Value) -> Vec<f32> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap() as f32)
        .collect()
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

/// `--list`'s lines: (index, name, spec line).
fn list(args: &[&str]) -> Vec<(usize, String, String)> {
    let mut a = vec!["augment", blob(), "--list"];
    a.extend_from_slice(args);
    let text = ok(&interaug(&a));
    let mut lines: Vec<&str> = text.lines().collect();
    let last = lines.pop().unwrap();
    assert!(last.contains(" motions in shard "), "{last}");
    lines
        .iter()
        .map(|l| {
            let f: Vec<&str> = l.split('\t').collect();
            (f[0].parse().unwrap(), f[1].to_owned(), f[2].to_owned())
        })
        .collect()
}

#[test]
fn a_spec_file_json_and_flags_expand_to_the_same_list() {
    let cfg = config();
    let from_toml = list(&["--spec", small_spec(), "--config", &cfg]);
    let json = tmp_dir("json").join("small.json");
    std::fs::write(
        &json,
        r#"{"templates": ["highfive", "handshake"], "scales": [0.8, 1.0], "seeds": [2],
            "bones": [{"bone": "LeftForeArm", "factors": [0.9]}]}"#,
    )
    .unwrap();
    let from_json = list(&["--spec", json.to_str().unwrap(), "--config", &cfg]);
    let from_flags = list(&[
        "--templates",
        "highfive,handshake",
        "--scales",
        "0.8,1",
        "--bone",
        "LeftForeArm=0.9",
        "--seeds",
        "2",
        "--config",
        &cfg,
    ]);
    assert_eq!(from_toml, from_json);
    assert_eq!(from_toml, from_flags);
    let names: Vec<&str> = from_toml.iter().map(|m| m.1.as_str()).collect();
    assert_eq!(
        names,
        [
            "highfive-retarget-b0.8-seed2",
            "highfive-retarget-b0.8-LeftForeArmx0.9-seed2",
            "highfive-retarget-b1-seed2",
            "highfive-retarget-b1-LeftForeArmx0.9-seed2",
            "handshake-retarget-b0.8-seed2",
            "handshake-retarget-b0.8-LeftForeArmx0.9-seed2",
            "handshake-retarget-b1-seed2",
            "handshake-retarget-b1-LeftForeArmx0.9-seed2",
        ]
    );
    assert_eq!(
        from_toml[1].2,
        "highfive, retarget, scale 0.8, LeftForeArm × 0.9, seed 2"
    );
    assert!(from_toml.iter().enumerate().all(|(i, m)| m.0 == i));
    // A flag replaces that field of the file.
    let seeds = list(&[
        "--spec",
        small_spec(),
        "--config",
        &cfg,
        "--seeds",
        "zero,5..6",
    ]);
    assert_eq!(seeds.len(), 24);
    assert_eq!(seeds[0].1, "highfive-retarget-b0.8-zero");
    assert_eq!(seeds[2].1, "highfive-retarget-b0.8-seed6");

    // Shards partition the list by index % N, with the same names.
    for n in 1..=3usize {
        let mut joined = Vec::new();
        for k in 0..n {
            let shard = format!("{k}/{n}");
            let part = list(&["--spec", small_spec(), "--config", &cfg, "--shard", &shard]);
            assert!(part.iter().all(|m| m.0 % n == k), "{shard}: {part:?}");
            joined.extend(part);
        }
        joined.sort();
        assert_eq!(joined, from_toml, "N = {n}");
    }

    // Ranges and generation.
    let r = list(&["--templates", "pull", "--scale-range", "0.75:1.25:0.05"]);
    let scales: Vec<&str> = r.iter().map(|m| m.1.as_str()).collect();
    assert_eq!(scales.len(), 11);
    assert_eq!(scales[3], "pull-retarget-b0.9-zero");
    assert_eq!(scales[10], "pull-retarget-b1.25-zero");
    let g = list(&[
        "--task",
        "generate",
        "--templates",
        "all",
        "--seeds",
        "1..3",
    ]);
    assert_eq!(g.len(), 12);
    assert_eq!(g[4].1, "highfive-generate-seed2");
    // Without joint names a bone is named by its index.
    let i = list(&["--templates", "pull", "--bone", "18=0.9", "--no-unchanged"]);
    assert_eq!(i.len(), 1);
    assert_eq!(i[0].1, "pull-retarget-b1-bone18x0.9-zero");
}

#[test]
fn n_shards_merged_equal_one_run_bit_for_bit() {
    let reference = small_run();
    let tmp = tmp_dir("shards");
    let cfg = config();
    let mut by_n: Vec<Vec<PathBuf>> = Vec::new();
    for n in 1..=3usize {
        let mut dirs = Vec::new();
        for k in 0..n {
            let out = tmp.join(format!("n{n}-k{k}"));
            let o = out.to_str().unwrap();
            let mut cmd = Command::new(bin());
            cmd.args(["augment", blob(), "--spec", small_spec(), "--config", &cfg])
                .args(["--format", ALL_FORMATS, "--jobs", "1", "--out", o])
                .env_remove("SLURM_ARRAY_TASK_ID")
                .env_remove("JOB_COMPLETION_INDEX");
            // The shard from the command line, or from the variable a Slurm
            // array or an Indexed Job sets.
            match (n, k) {
                (2, 1) => cmd
                    .args(["--shard-from-env", "2"])
                    .env("SLURM_ARRAY_TASK_ID", "1"),
                (3, 2) => cmd
                    .args(["--shard-from-env", "3"])
                    .env("JOB_COMPLETION_INDEX", "2"),
                _ => cmd.args(["--shard", &format!("{k}/{n}")]),
            };
            let stdout = ok(&cmd.output().unwrap());
            assert!(stdout.contains(&format!("in shard {k}/{n}")), "{stdout}");
            dirs.push(out);
        }
        let merged = tmp.join(format!("merged-{n}"));
        let mut args = vec!["augment", "merge"];
        // In reverse: the order of the folders does not matter.
        let names: Vec<String> = dirs.iter().rev().map(|d| d.display().to_string()).collect();
        args.extend(names.iter().map(String::as_str));
        args.extend(["--out", merged.to_str().unwrap()]);
        let stdout = ok(&interaug(&args));
        assert!(
            stdout.contains(&format!("merged {n} shards: 8 motions")),
            "{stdout}"
        );
        same_tree(reference, &merged);
        by_n.push(dirs);
    }

    // Refused: each leaves no --out behind.
    let d = |n: usize, k: usize| by_n[n - 1][k].display().to_string();
    let out = tmp.join("refused");
    let o = out.to_str().unwrap();
    let merge = |dirs: &[String]| {
        let mut args = vec!["augment", "merge"];
        args.extend(dirs.iter().map(String::as_str));
        args.extend(["--out", o]);
        let e = refused(&interaug(&args));
        assert!(!out.exists(), "{e}");
        e
    };
    let e = merge(&[d(3, 0), d(3, 1), d(3, 1), d(3, 2)]);
    assert!(e.contains("a shard given twice"), "{e}");
    let e = merge(&[d(3, 0), d(3, 2)]);
    assert!(e.contains("shards missing: 1/3"), "{e}");
    let e = merge(&[d(3, 0), d(2, 1), d(3, 2)]);
    assert!(e.contains("shards of different N"), "{e}");
    // A shard of another spec.
    let other = tmp.join("other");
    ok(&interaug(&[
        "augment",
        blob(),
        "--templates",
        "highfive",
        "--scales",
        "0.9",
        "--format",
        ALL_FORMATS,
        "--config",
        &cfg,
        "--shard",
        "1/3",
        "--out",
        other.to_str().unwrap(),
    ]));
    let e = merge(&[d(3, 0), other.display().to_string(), d(3, 2)]);
    assert!(e.contains("another run") && e.contains("spec:"), "{e}");
    // A file changed after it was written.
    let copy = tmp.join("changed");
    for (rel, bytes) in files(&by_n[2][1]) {
        let p = copy.join(&rel);
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        std::fs::write(p, bytes).unwrap();
    }
    let csv = std::fs::read_dir(copy.join("motions"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|e| e == "csv"))
        .unwrap();
    let mut bytes = std::fs::read(&csv).unwrap();
    let last = bytes.len() - 2;
    bytes[last] = if bytes[last] == b'1' { b'2' } else { b'1' };
    std::fs::write(&csv, bytes).unwrap();
    let e = merge(&[d(3, 0), copy.display().to_string(), d(3, 2)]);
    assert!(e.contains("changed after it was written"), "{e}");
    // An unfinished shard.
    let mut m = manifest(&copy);
    m["complete"] = serde_json::Value::Bool(false);
    std::fs::write(copy.join("manifest.json"), serde_json::to_vec(&m).unwrap()).unwrap();
    let e = merge(&[d(3, 0), copy.display().to_string(), d(3, 2)]);
    assert!(e.contains("is not complete"), "{e}");
    let e = merge(&[tmp.join("nothing").display().to_string()]);
    assert!(e.contains("no manifest.json"), "{e}");
    // Into a folder that is not empty.
    let e = refused(&interaug(&[
        "augment",
        "merge",
        &d(1, 0),
        "--out",
        &by_n[1][0].display().to_string(),
    ]));
    assert!(e.contains("new folder"), "{e}");
    let _ = std::fs::remove_dir_all(&tmp);
}

#[test]
fn an_interrupted_run_resumes_and_ends_equal_to_an_uninterrupted_one() {
    let tmp = tmp_dir("resume");
    let args = |out: &Path, jobs: &str| -> Vec<String> {
        [
            "augment",
            blob(),
            "--templates",
            "all",
            "--scales",
            "0.8,0.9,1,1.1,1.2",
            "--format",
            "safetensors,csv",
            "--jobs",
            jobs,
            "--out",
        ]
        .iter()
        .map(|s| s.to_string())
        .chain([out.display().to_string()])
        .collect()
    };
    let reference = tmp.join("reference");
    ok(&Command::new(bin())
        .args(args(&reference, "2"))
        .output()
        .unwrap());

    // Killed (SIGKILL: nothing of the process runs after) once two motions
    // are finished.
    let out = tmp.join("aug");
    let mut child = Command::new(bin())
        .args(args(&out, "1"))
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let start = std::time::Instant::now();
    while finished_records(&out).len() < 2 && child.try_wait().unwrap().is_none() {
        assert!(start.elapsed().as_secs() < 300, "no motion finished");
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    let killed = child.try_wait().unwrap().is_none();
    let _ = child.kill();
    let _ = child.wait();
    let reference_files = files(&reference);
    if killed {
        // Every file at its final path is whole: the reference's bytes.
        for (rel, bytes) in files(&out) {
            let name = Path::new(&rel)
                .file_name()
                .unwrap()
                .to_string_lossy()
                .into_owned();
            if name.starts_with('.') || rel.starts_with("done") || rel == "manifest.json" {
                continue;
            }
            assert!(reference_files[&rel] == bytes, "{rel} is not whole");
        }
        assert_eq!(manifest(&out)["complete"], false);
    }

    // A motion finished with a file damaged afterwards, one whose record
    // is gone, and a stale temporary.
    let done = finished_records(&out);
    let mut names: Vec<String> = done
        .iter()
        .map(|p| p.file_stem().unwrap().to_string_lossy().into_owned())
        .collect();
    let finished_before = if killed {
        names.sort();
        let damaged = out.join("motions").join(format!("{}.csv", names[0]));
        let text = std::fs::read(&damaged).unwrap();
        std::fs::write(&damaged, &text[..text.len() / 2]).unwrap();
        std::fs::remove_file(out.join("done").join(format!("{}.json", names[1]))).unwrap();
        done.len() - 2
    } else {
        // Finished before it could be killed: damage the finished run.
        let m = manifest(&out);
        let first = m["motions"][0]["name"].as_str().unwrap().to_owned();
        let damaged = out.join("motions").join(format!("{first}.csv"));
        let text = std::fs::read(&damaged).unwrap();
        std::fs::write(&damaged, &text[..text.len() / 2]).unwrap();
        names = vec![first.clone(), first];
        19
    };
    std::fs::write(out.join("motions").join(".x.csv.tmp-1-1.csv"), b"half").unwrap();
    // An untouched finished motion keeps its file (not written again).
    let kept = m_time(&out, &names, killed);

    // The killed run's lock is still there; its holder is gone from this
    // host, so the rerun takes it over.
    assert_eq!(out.join(".interaug-lock").exists(), killed);
    let resumed = Command::new(bin()).args(args(&out, "2")).output().unwrap();
    let stdout = ok(&resumed);
    assert!(
        stdout.contains(&format!(
            "20 motions in the spec, 20 in shard 0/1; {finished_before} already done, {} run",
            20 - finished_before
        )),
        "{stdout}"
    );
    if killed {
        let stderr = String::from_utf8_lossy(&resumed.stderr);
        assert!(stderr.contains("took over a stale lock"), "{stderr}");
    }
    if let Some((path, t)) = kept {
        assert_eq!(std::fs::metadata(&path).unwrap().modified().unwrap(), t);
    }
    same_tree(&reference, &out);
    let stdout = ok(&Command::new(bin()).args(args(&out, "2")).output().unwrap());
    assert!(stdout.contains("20 already done, 0 run"), "{stdout}");
    same_tree(&reference, &out);
    let _ = std::fs::remove_dir_all(&tmp);
}

/// The records in `done/` (not the temporaries `.<name>.tmp-…`).
fn finished_records(out: &Path) -> Vec<PathBuf> {
    std::fs::read_dir(out.join("done"))
        .map(|rd| {
            rd.map(|e| e.unwrap().path())
                .filter(|p| p.extension().is_some_and(|e| e == "json"))
                .filter(|p| !p.file_name().unwrap().to_string_lossy().starts_with('.'))
                .collect()
        })
        .unwrap_or_default()
}

/// A finished motion's file other than the two damaged, and its time.
fn m_time(
    out: &Path,
    damaged: &[String],
    killed: bool,
) -> Option<(PathBuf, std::time::SystemTime)> {
    let name = if killed {
        finished_records(out)
            .into_iter()
            .map(|p| p.file_stem().unwrap().to_string_lossy().into_owned())
            .find(|n| !damaged.contains(n))?
    } else {
        manifest(out)["motions"][1]["name"].as_str()?.to_owned()
    };
    let path = out.join("motions").join(format!("{name}.safetensors"));
    let t = std::fs::metadata(&path).ok()?.modified().ok()?;
    Some((path, t))
}

#[test]
fn bad_specs_are_refused_before_anything_is_written() {
    let tmp = tmp_dir("bad");
    let out = tmp.join("aug");
    let o = out.to_str().unwrap().to_owned();
    let cfg = config();
    let empty = tmp.join("empty.toml");
    std::fs::write(&empty, "").unwrap();
    let typo = tmp.join("typo.toml");
    std::fs::write(&typo, "templates = [\"pull\"]\nscale = [1.2]\n").unwrap();
    let broken = tmp.join("broken.json");
    std::fs::write(&broken, "{\"templates\": [\"pull\"").unwrap();
    let cases: Vec<(Vec<&str>, &[&str])> = vec![
        (vec!["--spec", empty.to_str().unwrap()], &["names no templates"]),
        (vec!["--spec", typo.to_str().unwrap()], &["unknown field `scale`"]),
        (vec!["--spec", broken.to_str().unwrap()], &["not valid JSON"]),
        (vec!["--templates", "hug"], &["unknown template `hug`", "handshake, highfive, pull, stumble"]),
        (vec!["--templates", "pull", "--bone", "Tail=0.9", "--config", &cfg], &["unknown joint \"Tail\"", "LeftForeArm"]),
        (vec!["--templates", "pull", "--bone", "LeftForeArm=0.9"], &["needs the joint names"]),
        (vec!["--templates", "pull", "--bone", "24=0.9"], &["bone 24 does not exist"]),
        (
            vec!["--templates", "pull", "--bone", "LowerBack=0.9", "--config", &cfg],
            &["zero-length bones of template `pull`", "bone 10 (Hips→LowerBack)"],
        ),
        (vec!["--templates", "pull", "--scales", "2.5"], &["bone scale (b_s) = 2.5 is outside the blob's bone-scale range [0.000061, 1.999939]"]),
        (vec!["--templates", "pull", "--scales", "-1"], &["= -1 is outside the blob's bone-scale range"]),
        (vec!["--templates", "pull", "--scales", "1e-30"], &["= 1e-30 is outside"]),
        (
            vec!["--templates", "pull", "--scales", "1.9", "--bone", "LeftForeArm=1.1", "--config", &cfg],
            &["scale 1.9 × factor 1.1", "= 2.09 is outside"],
        ),
        (vec!["--templates", "pull", "--scales", ""], &["is not a number"]),
        (vec!["--templates", "pull", "--scale-range", "1.2:0.8:0.1"], &["needs lo ≤ hi and a step > 0"]),
        (vec!["--templates", "pull", "--seeds", "5..1"], &["ends before it starts"]),
        (vec!["--templates", "pull", "--task", "generate", "--scales", "1.1"], &["`scales` with task generate"]),
        (vec!["--templates", "pull", "--task", "adapt"], &["task adapt needs B motions", "--motion-b TEMPLATE=FILE"]),
        (vec!["--templates", "pull", "--task", "walk"], &["\"walk\" is not retarget, generate or adapt"]),
        (vec!["--templates", "pull", "--shard", "3/3"], &["K is 0-based, from 0 to 2"]),
        (vec!["--templates", "pull", "--shard", "1"], &["is not K/N"]),
        (vec!["--templates", "pull", "--shard-from-env", "4"], &["neither JOB_COMPLETION_INDEX nor SLURM_ARRAY_TASK_ID is set"]),
        (vec!["--templates", "pull", "--format", "fbx"], &["\"fbx\" is not npy, csv, c3d, bvh or safetensors"]),
        (vec!["--templates", "pull", "--format", "npy,csv,npy"], &["--format: npy is given twice"]),
        (vec!["--templates", "pull", "--jobs", "0"], &["--jobs: expected at least 1"]),
    ];
    for (args, wanted) in cases {
        let mut cmd = Command::new(bin());
        cmd.args(["augment", blob(), "--out", &o])
            .args(&args)
            .env_remove("SLURM_ARRAY_TASK_ID")
            .env_remove("JOB_COMPLETION_INDEX");
        let e = refused(&cmd.output().unwrap());
        for w in wanted {
            assert!(e.contains(w), "{args:?}: {e} lacks {w:?}");
        }
        assert!(!out.exists(), "{args:?} wrote {}", out.display());
    }

    // A folder of another run, another shard, or other files is refused and
    // left as it was.
    ok(&interaug(&[
        "augment",
        blob(),
        "--templates",
        "highfive",
        "--out",
        &o,
    ]));
    let before = files(&out);
    let e = refused(&interaug(&[
        "augment",
        blob(),
        "--templates",
        "highfive",
        "--scales",
        "1.1",
        "--out",
        &o,
    ]));
    assert!(
        e.contains("holds an augment run that differs in spec:"),
        "{e}"
    );
    let e = refused(&interaug(&[
        "augment",
        blob(),
        "--templates",
        "highfive",
        "--format",
        "csv",
        "--out",
        &o,
    ]));
    assert!(
        e.contains("differs in formats: [\"safetensors\"] there, [\"csv\"] now"),
        "{e}"
    );
    let e = refused(&interaug(&[
        "augment",
        blob(),
        "--templates",
        "highfive",
        "--shard",
        "0/2",
        "--out",
        &o,
    ]));
    assert!(e.contains("holds shard 0/1 of this spec, not 0/2"), "{e}");
    assert_eq!(files(&out), before);
    let e = refused(&interaug(&[
        "augment",
        blob(),
        "--templates",
        "highfive",
        "--out",
        tmp.to_str().unwrap(),
    ]));
    assert!(e.contains("not an augment output"), "{e}");
    let e = refused(&interaug(&[
        "augment",
        blob(),
        "--templates",
        "highfive",
        "--out",
        empty.to_str().unwrap(),
    ]));
    assert!(e.contains("--out is a file"), "{e}");
    let e = refused(&interaug(&[
        "augment",
        blob(),
        "--templates",
        "highfive",
        "--spec",
        empty.to_str().unwrap(),
        "--out",
        tmp.to_str().unwrap(),
    ]));
    assert!(e.contains("--out holds --spec"), "{e}");
    let _ = std::fs::remove_dir_all(&tmp);
}

/// A blob template's clips, decoded as the runtime reads them.
fn blob_template(name: &str) -> (Vec<f32>, Vec<f32>, usize) {
    let bytes = std::fs::read(blob()).unwrap();
    let model = interaug_exporter::host::load(&bytes, Path::new(blob())).unwrap();
    let i = model.template_index(name).unwrap();
    let t = model.template(i).unwrap();
    let step = 1.0 / f64::from(1u32 << model.pos_frac());
    let dec = |b: &[u8]| -> Vec<f32> {
        b.chunks_exact(2)
            .map(|c| (f64::from(i16::from_le_bytes([c[0], c[1]])) * step) as f32)
            .collect()
    };
    (dec(t.q_a), dec(t.q_b), t.frames as usize)
}

fn parents() -> Vec<usize> {
    let c: serde_json::Value =
        serde_json::from_slice(&std::fs::read(fixture().join("config.json")).unwrap()).unwrap();
    c["parents"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p.as_i64().unwrap().max(0) as usize)
        .collect()
}

/// Bone `k`'s length in frame `t` of a `[T, 25, 3]` clip.
fn bone_len(q: &[f32], t: usize, k: usize, parents: &[usize]) -> f64 {
    let j = k + 1;
    let p = parents[j];
    let at = |joint: usize, a: usize| f64::from(q[(t * 25 + joint) * 3 + a]);
    (0..3)
        .map(|a| (at(j, a) - at(p, a)).powi(2))
        .sum::<f64>()
        .sqrt()
}

#[test]
fn the_manifest_describes_each_motion_and_its_files() {
    let dir = small_run();
    let m = manifest(dir);
    let header = std::fs::read(blob()).unwrap();
    let crc = u32::from_le_bytes(header[12..16].try_into().unwrap());
    assert_eq!(m["blob"]["crc32"], format!("{crc:#010x}"));
    assert_eq!(
        m["blob"]["format_version"],
        u16::from_le_bytes([header[4], header[5]])
    );
    assert_eq!(m["complete"], true);
    assert_eq!(m["motions_total"], 8);
    assert_eq!(m["backend"]["path"], "fixed-point");
    assert_eq!(m["spec"]["bones"][0]["bone"], 18);
    assert_eq!(m["spec"]["seeds"], serde_json::json!([2]));
    assert_eq!(m["joint_names"][19], "LeftForeArm");
    let parents = parents();
    let motions = m["motions"].as_array().unwrap();
    assert_eq!(motions.len(), 8);
    let mut e_b_at_one = Vec::new();
    let mut e_b_off_one = Vec::new();
    let mut forearm = BTreeMap::new();
    for (i, r) in motions.iter().enumerate() {
        let name = r["name"].as_str().unwrap();
        assert_eq!(r["index"], i);
        // Each file as listed: size and CRC.
        let listed: Vec<&str> = r["files"]
            .as_array()
            .unwrap()
            .iter()
            .map(|f| {
                let path = f["path"].as_str().unwrap();
                let bytes = std::fs::read(dir.join(path)).unwrap();
                assert_eq!(f["bytes"], bytes.len());
                let crc = interaug_runtime::format::crc32(&bytes);
                assert_eq!(f["crc32"], format!("{crc:#010x}"));
                path
            })
            .collect();
        assert_eq!(
            listed,
            [
                format!("motions/{name}.safetensors"),
                format!("motions/{name}/q_A.npy"),
                format!("motions/{name}/q_B.npy"),
                format!("motions/{name}/b_s.npy"),
                format!("motions/{name}.csv"),
                format!("motions/{name}.c3d"),
            ]
        );
        // B_s as the file has it, and as the spec asks (Q14 steps).
        let b_s = f32s(&r["b_s"]);
        let st = dir.join(format!("motions/{name}.safetensors"));
        assert_eq!(safetensors_f32(&st, "b_s").1, b_s);
        let scale = r["scale"].as_f64().unwrap() as f32;
        let bone = r["bone"].as_object().map(|b| {
            assert_eq!(b["bone"], 18);
            assert_eq!(b["joint"], "LeftForeArm");
            b["factor"].as_f64().unwrap() as f32
        });
        let (tpl_a, tpl_b, frames) = blob_template(r["template"].as_str().unwrap());
        assert_eq!(r["frames"], frames);
        let (shape, q_b) = safetensors_f32(&st, "q_B");
        assert_eq!(shape, [frames, 25, 3]);
        let q_a = safetensors_f32(&st, "q_A").1;
        let zero: Vec<usize> = (0..24)
            .filter(|&k| bone_len(&tpl_b, 0, k, &parents) < 1e-6)
            .collect();
        assert_eq!(zero.len(), 6);
        // The zero-length bones by the model's rule (no zero-length bone
        // hangs below bone 18, so the single-bone change leaves them be).
        let rule_b_s = uniform_b_s(
            scale,
            &zero,
            &config_parents(&fixture()),
            &zero_bone_rule(&fixture()),
        );
        for (k, &v) in b_s.iter().enumerate() {
            let want = if zero.contains(&k) {
                rule_b_s[k]
            } else if k == 18 {
                scale * bone.unwrap_or(1.0)
            } else {
                scale
            };
            assert!(
                (v - want).abs() <= 1.0 / 16384.0,
                "{name}: b_s[{k}] = {v}, asked {want}"
            );
        }
        // E_b of B computed here from the file: the mean over frames and
        // bones with length of |length − template length × B_s|.
        let (mut sum, mut n) = (0.0, 0);
        for t in 0..frames {
            for k in (0..24).filter(|k| !zero.contains(k)) {
                let target = bone_len(&tpl_b, 0, k, &parents) * f64::from(b_s[k]);
                sum += (bone_len(&q_b, t, k, &parents) - target).abs();
                n += 1;
            }
        }
        let e_b = 1e3 * sum / f64::from(n);
        let listed = r["e_b_b_mm"].as_f64().unwrap();
        assert!(
            (e_b - listed).abs() < 1e-6,
            "{name}: E_b {e_b} mm, manifest {listed}"
        );
        // B's bones follow B_s: the mean length over the clip against the
        // template's, per bone.
        let ratio = |k: usize| {
            (0..frames)
                .map(|t| bone_len(&q_b, t, k, &parents))
                .sum::<f64>()
                / frames as f64
                / bone_len(&tpl_b, 0, k, &parents)
        };
        let with_length: Vec<usize> = (0..24).filter(|k| !zero.contains(k)).collect();
        let mean = with_length.iter().map(|&k| ratio(k)).sum::<f64>() / with_length.len() as f64;
        let asked =
            with_length.iter().map(|&k| f64::from(b_s[k])).sum::<f64>() / with_length.len() as f64;
        assert!(
            (mean - asked).abs() < 0.05,
            "{name}: bones × {mean:.3} on average, asked {asked:.3}"
        );
        forearm.insert(name.to_owned(), ratio(18));
        // A keeps its own skeleton; JPD against the template.
        assert!(r["e_b_a_mm"].as_f64().unwrap() < 5.0, "{r}");
        assert_eq!(q_a.len(), tpl_a.len());
        if scale == 1.0 && bone.is_none() {
            e_b_at_one.push((listed, r["jpd_mm"].as_f64().unwrap()));
        } else {
            e_b_off_one.push(listed);
        }
        // The CSV is named by joint (--config) and has A's and B's frames.
        let csv = std::fs::read_to_string(dir.join(format!("motions/{name}.csv"))).unwrap();
        assert!(csv.starts_with("character,frame,time_s,Hips.x,Hips.y,Hips.z,LHipJoint.x"));
        assert_eq!(csv.lines().count(), 1 + 2 * frames);
        assert_eq!(
            r["spec_line"].as_str().unwrap().split(", ").next(),
            r["template"].as_str()
        );
    }
    // At scale 1 the network keeps the template's bones and contacts: E_b
    // and JPD well under a millimetre, far below the scaled motions' E_b.
    assert_eq!(e_b_at_one.len(), 2);
    let worst_off = e_b_off_one.iter().copied().fold(f64::INFINITY, f64::min);
    for (e_b, jpd) in e_b_at_one {
        assert!(
            e_b < 0.5 && jpd < 1.0,
            "scale 1: E_b {e_b} mm, JPD {jpd} mm"
        );
        assert!(
            e_b * 4.0 < worst_off,
            "scale 1: E_b {e_b} mm, scaled from {worst_off} mm"
        );
    }
    // The changed bone is shorter than in the same motion without the
    // change: at scale 1 by a good part of the 10 %; on top of another
    // uniform scale, which training never combined with a bone change, the
    // network reaches much less (docs/AUGMENT.md), so only the direction is
    // asked there.
    for (name, &changed) in forearm
        .iter()
        .filter(|(n, _)| n.contains("LeftForeArmx0.9"))
    {
        let plain = forearm[&name.replace("-LeftForeArmx0.9", "")];
        let margin = if name.contains("-b1-") { 0.03 } else { 0.0 };
        assert!(
            changed < plain - margin,
            "{name}: LeftForeArm × {changed:.3}, without the change × {plain:.3}"
        );
    }
    // No record folder once complete.
    assert!(!dir.join("done").exists());

    // A motion is what `interaug run` writes for the same inputs.
    let tmp = tmp_dir("run");
    let (st, csv) = (tmp.join("m.safetensors"), tmp.join("m.csv"));
    ok(&interaug(&[
        "run",
        blob(),
        "--task",
        "retarget",
        "--template",
        "handshake",
        "--scale",
        "0.8",
        "--seed",
        "2",
        "--out",
        st.to_str().unwrap(),
        "--csv",
        csv.to_str().unwrap(),
        "--config",
        &config(),
    ]));
    let name = "handshake-retarget-b0.8-seed2";
    for (ours, theirs) in [
        (format!("{name}.safetensors"), &st),
        (format!("{name}.csv"), &csv),
    ] {
        let a = std::fs::read(dir.join("motions").join(&ours)).unwrap();
        assert!(
            a == std::fs::read(theirs).unwrap(),
            "{ours} differs from interaug run's"
        );
    }
    let _ = std::fs::remove_dir_all(&tmp);
}

#[test]
fn the_float_path_is_within_the_runtime_bounds_of_the_fixed_point_runs() {
    let reference = small_run();
    let tmp = tmp_dir("float");
    let out = tmp.join("aug");
    let fixture = fixture();
    let stdout = ok(&interaug(&[
        "augment",
        blob(),
        "--float",
        fixture.to_str().unwrap(),
        "--templates",
        "highfive",
        "--scales",
        "0.8",
        "--bone",
        "LeftForeArm=0.9",
        "--seeds",
        "2",
        "--out",
        out.to_str().unwrap(),
    ]));
    assert!(stdout.contains("2 run"), "{stdout}");
    let m = manifest(&out);
    assert_eq!(m["backend"]["path"], "float");
    let weights = std::fs::read(fixture.join("weights.safetensors")).unwrap();
    let crc = interaug_runtime::format::crc32(&weights);
    assert_eq!(
        m["backend"]["float_model"]["weights_crc32"],
        format!("{crc:#010x}")
    );
    for name in [
        "highfive-retarget-b0.8-seed2",
        "highfive-retarget-b0.8-LeftForeArmx0.9-seed2",
    ] {
        let fl = out.join(format!("motions/{name}.safetensors"));
        let fx = reference.join(format!("motions/{name}.safetensors"));
        for key in ["q_A", "q_B"] {
            let (a, b) = (safetensors_f32(&fl, key).1, safetensors_f32(&fx, key).1);
            assert_eq!(a.len(), b.len());
            let (mean, max) = joint_error_mm(&a, &b);
            // docs/QUANT.md's bounds: E_r ≤ 0.3 mm, every joint ≤ 2 mm.
            assert!(
                mean <= 0.3 && max <= 2.0,
                "{name} {key}: E_r {mean} mm, max {max} mm"
            );
            assert!(
                max > 0.0,
                "{name} {key}: the float path gave the runtime's bits"
            );
        }
    }
    let _ = std::fs::remove_dir_all(&tmp);
}

#[test]
fn the_slurm_and_indexed_job_recipes_run_as_written() {
    let reference = small_run();
    let tmp = tmp_dir("recipes");
    let docs = repo().join("docs/augment");
    // Slurm: the script, two array tasks, then the merge.
    let slurm = tmp.join("slurm");
    for k in 0..2 {
        let o = Command::new("bash")
            .arg(docs.join("slurm-array.sh"))
            .current_dir(repo())
            .envs([
                ("SHARDS", "2"),
                ("BIN", bin()),
                ("BLOB", blob()),
                ("SPEC", small_spec()),
                ("CONFIG", &config()),
                ("OUT_ROOT", slurm.to_str().unwrap()),
                ("FORMATS", ALL_FORMATS),
                ("SLURM_ARRAY_TASK_ID", &k.to_string()),
                ("SLURM_CPUS_PER_TASK", "1"),
            ])
            .env_remove("JOB_COMPLETION_INDEX")
            .output()
            .unwrap();
        ok(&o);
    }
    let merged = tmp.join("slurm-all");
    ok(&interaug(&[
        "augment",
        "merge",
        slurm.join("shard-0").to_str().unwrap(),
        slurm.join("shard-1").to_str().unwrap(),
        "--out",
        merged.to_str().unwrap(),
    ]));
    same_tree(reference, &merged);

    // The Indexed Job: its container's command line with the volume's paths
    // moved here, one pod per index as Kubernetes numbers them.
    let yaml = std::fs::read_to_string(docs.join("indexed-job.yaml")).unwrap();
    let field = |key: &str| {
        yaml.lines()
            .find_map(|l| l.trim().strip_prefix(key).map(str::trim))
            .unwrap()
            .to_owned()
    };
    let completions: usize = field("completions:").parse().unwrap();
    let lines: Vec<&str> = yaml.lines().map(str::trim).collect();
    let shards_at = lines.iter().position(|l| *l == "- name: SHARDS").unwrap();
    let shards = lines[shards_at + 1]
        .strip_prefix("value: ")
        .unwrap()
        .trim_matches('"');
    assert_eq!(
        shards,
        completions.to_string(),
        "SHARDS must equal completions"
    );
    let command = lines
        .iter()
        .find_map(|l| l.strip_prefix("- interaug augment "))
        .unwrap();
    let k8s = tmp.join("k8s");
    for k in 0..completions {
        let o = Command::new("sh")
            .args(["-c", &format!("\"$BIN\" augment {command}")])
            .envs([
                ("SHARDS", shards),
                ("BIN", bin()),
                ("BLOB", blob()),
                ("SPEC", small_spec()),
                ("CONFIG", &config()),
                ("OUT_ROOT", k8s.to_str().unwrap()),
                ("JOBS", "1"),
                ("JOB_COMPLETION_INDEX", &k.to_string()),
            ])
            .env_remove("SLURM_ARRAY_TASK_ID")
            .output()
            .unwrap();
        ok(&o);
    }
    let merged = tmp.join("k8s-all");
    let dirs: Vec<String> = (0..completions)
        .map(|k| k8s.join(format!("shard-{k}")).display().to_string())
        .collect();
    let mut args = vec!["augment", "merge"];
    args.extend(dirs.iter().map(String::as_str));
    args.extend(["--out", merged.to_str().unwrap()]);
    ok(&interaug(&args));
    // npy only: the same .npy bytes as the reference's.
    let (got, want) = (files(&merged), files(reference));
    let npy: Vec<&String> = want.keys().filter(|k| k.ends_with(".npy")).collect();
    assert_eq!(npy.len(), 24);
    assert_eq!(got.len(), npy.len() + 1);
    for k in npy {
        assert!(got[k] == want[k], "{k}");
    }
    let _ = std::fs::remove_dir_all(&tmp);
}

/// The lock file of an output folder.
const LOCK: &str = ".interaug-lock";

fn host() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .unwrap()
        .trim()
        .to_owned()
}

/// A lock as another run writes it.
fn foreign_lock(dir: &Path, host: &str, pid: u32) {
    std::fs::create_dir_all(dir).unwrap();
    let lock = serde_json::json!({
        "command": "augment", "pid": pid, "host": host,
        "started": "2026-12-01T10:00:00Z", "boot_id": null, "pid_start": null,
        "token": "other",
    });
    std::fs::write(dir.join(LOCK), serde_json::to_vec(&lock).unwrap()).unwrap();
}

#[test]
fn a_second_run_into_a_folder_is_refused_while_the_first_holds_its_lock() {
    let tmp = tmp_dir("lock-concurrent");
    let out = tmp.join("aug");
    let o = out.to_str().unwrap().to_owned();
    // Long enough to be running when the second command starts: 176
    // motions on one thread.
    let args = [
        "augment",
        blob(),
        "--templates",
        "all",
        "--scale-range",
        "0.75:1.25:0.05",
        "--seeds",
        "1..4",
        "--jobs",
        "1",
        "--out",
        &o,
    ];
    let mut first = Command::new(bin())
        .args(args)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let start = std::time::Instant::now();
    while !out.join(LOCK).exists() {
        assert!(first.try_wait().unwrap().is_none(), "the first run ended");
        assert!(start.elapsed().as_secs() < 300, "no lock appeared");
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    let lock: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join(LOCK)).unwrap()).unwrap();
    assert_eq!(lock["pid"], first.id());
    assert_eq!(lock["host"], host().as_str());
    // The same command, and a merge into the folder: refused, naming the
    // folder and the holder.
    let e = refused(&interaug(&args));
    let running = first.try_wait().unwrap().is_none();
    assert!(running, "the first run ended before the second was refused");
    for w in [
        o.as_str(),
        "is being written by another run",
        &format!("pid {} on host {}", first.id(), host()),
        "started 20",
        "which is running",
        "--break-lock",
    ] {
        assert!(e.contains(w), "{e} lacks {w:?}");
    }
    // Killed (a crashed run, a Slurm task at its time limit): its lock
    // stays, and the next run takes it over by itself, since its holder is
    // gone from this host.
    first.kill().unwrap();
    first.wait().unwrap();
    assert!(out.join(LOCK).exists());
    let o2 = interaug(&args);
    ok(&o2);
    let stderr = String::from_utf8_lossy(&o2.stderr);
    assert!(
        stderr.contains("took over a stale lock")
            && stderr.contains(&format!("pid {}", first.id()))
            && stderr.contains("no longer running on this host"),
        "{stderr}"
    );
    assert!(!out.join(LOCK).exists(), "a finished run left its lock");
    assert_eq!(manifest(&out)["complete"], true);
    let _ = std::fs::remove_dir_all(&tmp);
}

#[test]
fn a_lock_from_another_host_is_refused_until_stale_or_broken() {
    let tmp = tmp_dir("lock-host");
    let run = |out: &Path, extra: &[&str]| {
        let mut a = vec![
            "augment",
            blob(),
            "--templates",
            "highfive",
            "--out",
            out.to_str().unwrap(),
        ];
        a.extend_from_slice(extra);
        interaug(&a)
    };
    // Fresh: refused, the folder left as it was (only the lock).
    let out = tmp.join("fresh");
    foreign_lock(&out, "node-elsewhere-17", 4242);
    let e = refused(&run(&out, &[]));
    assert!(
        e.contains("pid 4242 on host node-elsewhere-17, started 2026-12-01T10:00:00Z")
            && e.contains("its heartbeat ")
            && e.contains(" s ago"),
        "{e}"
    );
    assert_eq!(files(&out).keys().collect::<Vec<_>>(), [LOCK]);
    // --break-lock: runs, and leaves no lock.
    let o = run(&out, &["--break-lock"]);
    ok(&o);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.contains("removed the lock (--break-lock)") && stderr.contains("node-elsewhere-17"),
        "{stderr}"
    );
    assert!(!out.join(LOCK).exists());
    assert_eq!(manifest(&out)["complete"], true);

    // A heartbeat older than 10 minutes: a holder that is gone.
    let out = tmp.join("stale");
    foreign_lock(&out, "node-elsewhere-17", 4242);
    let old = std::time::SystemTime::now() - std::time::Duration::from_secs(11 * 60);
    std::fs::File::options()
        .write(true)
        .open(out.join(LOCK))
        .unwrap()
        .set_modified(old)
        .unwrap();
    let o = run(&out, &[]);
    ok(&o);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.contains("took over a stale lock")
            && stderr.contains("heartbeat stopped 11 min ago"),
        "{stderr}"
    );
    assert!(!out.join(LOCK).exists());

    // The same for a merge into a folder.
    let merged = tmp.join("merged");
    foreign_lock(&merged, "node-elsewhere-17", 4242);
    let fresh = tmp.join("fresh").display().to_string();
    let m = |extra: &[&str]| {
        let mut a = vec![
            "augment",
            "merge",
            &fresh,
            "--out",
            merged.to_str().unwrap(),
        ];
        a.extend_from_slice(extra);
        interaug(&a)
    };
    let e = refused(&m(&[]));
    assert!(
        e.contains(merged.to_str().unwrap()) && e.contains("pid 4242 on host node-elsewhere-17"),
        "{e}"
    );
    ok(&m(&["--break-lock"]));
    same_tree(&tmp.join("fresh"), &merged);
    let _ = std::fs::remove_dir_all(&tmp);
}

#[test]
fn a_run_leaves_no_lock_behind_also_after_an_error() {
    let tmp = tmp_dir("lock-error");
    let run = |out: &Path| {
        interaug(&[
            "augment",
            blob(),
            "--templates",
            "highfive,pull",
            "--scales",
            "0.9,1.1",
            "--format",
            "csv",
            "--jobs",
            "1",
            "--out",
            out.to_str().unwrap(),
        ])
    };
    let out = tmp.join("aug");
    ok(&run(&out));
    assert!(!out.join(LOCK).exists());
    // A write that fails half-way: one motion's CSV path is a folder.
    let m = manifest(&out);
    let name = m["motions"][2]["name"].as_str().unwrap().to_owned();
    let csv = out.join("motions").join(format!("{name}.csv"));
    std::fs::remove_file(&csv).unwrap();
    std::fs::create_dir(&csv).unwrap();
    // (Failed after the progress bar had started: the message ends stderr.)
    let o = run(&out);
    let e = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{e}");
    assert!(
        e.contains("\nerror: cannot write") && e.contains("is a folder") && !e.contains("panicked"),
        "{e}"
    );
    assert!(!out.join(LOCK).exists(), "an error left the lock");
    // Refused after the lock was taken: a folder of other files, and a new
    // folder whose run fails: no lock, and the new folder is gone again.
    let stray = tmp.join("stray");
    std::fs::create_dir_all(&stray).unwrap();
    std::fs::write(stray.join("notes.txt"), b"mine").unwrap();
    let e = refused(&run(&stray));
    assert!(e.contains("has no manifest.json"), "{e}");
    assert_eq!(files(&stray).keys().collect::<Vec<_>>(), ["notes.txt"]);
    let e = refused(&interaug(&[
        "augment",
        "merge",
        tmp.join("nothing").to_str().unwrap(),
        "--out",
        tmp.join("new/merged").to_str().unwrap(),
    ]));
    assert!(e.contains("no manifest.json"), "{e}");
    assert!(!tmp.join("new").exists());
    let _ = std::fs::remove_dir_all(&tmp);
}

/// A motion's `(q_A, q_B, has b_s)` from its safetensors file.
fn motion_file(path: &Path) -> (Vec<f32>, Vec<f32>, bool) {
    let bytes = std::fs::read(path).unwrap();
    let st = safetensors::SafeTensors::deserialize(&bytes).unwrap();
    let has_b_s = st.names().contains(&"b_s");
    (
        safetensors_f32(path, "q_A").1,
        safetensors_f32(path, "q_B").1,
        has_b_s,
    )
}

/// B motions made by `run` from the blob's templates (the template's
/// frames, on the blob's position grid): highfive with B at 1.2 as
/// safetensors and as CSV (the same motion), handshake at 0.8 as a
/// folder of `.npy` files.
fn b_motions(dir: &Path) {
    let d = |p: &str| dir.join(p).display().to_string();
    ok(&interaug(&[
        "run",
        blob(),
        "--task",
        "retarget",
        "--template",
        "highfive",
        "--scale",
        "1.2",
        "--out",
        &d("hi-tall.safetensors"),
        "--csv",
        &d("hi-tall.csv"),
    ]));
    ok(&interaug(&[
        "run",
        blob(),
        "--task",
        "retarget",
        "--template",
        "handshake",
        "--scale",
        "0.8",
        "--npy",
        &d("hs-short"),
    ]));
}

const ADAPT_SPEC: &str = r#"
task = "adapt"
seeds = ["zero", 3]

[motion_b]
highfive = ["b/hi-tall.safetensors", { file = "b/hi-tall.csv", name = "hi-csv" }]
handshake = "b/hs-short"
"#;

#[test]
fn an_adapt_spec_runs_and_its_shards_merge_to_the_same_bits() {
    use interaug_exporter::{host, metrics};
    let tmp = tmp_dir("adapt");
    std::fs::create_dir_all(tmp.join("b")).unwrap();
    b_motions(&tmp.join("b"));
    // Paths in a spec file are from its folder: run from elsewhere.
    let spec_dir = tmp.join("specs");
    std::fs::create_dir_all(spec_dir.join("b")).unwrap();
    for f in ["hi-tall.safetensors", "hi-tall.csv"] {
        std::fs::copy(tmp.join("b").join(f), spec_dir.join("b").join(f)).unwrap();
    }
    std::fs::create_dir_all(spec_dir.join("b/hs-short")).unwrap();
    std::fs::copy(
        tmp.join("b/hs-short/q_B.npy"),
        spec_dir.join("b/hs-short/q_B.npy"),
    )
    .unwrap();
    let spec = spec_dir.join("adapt.toml");
    std::fs::write(&spec, ADAPT_SPEC).unwrap();
    let spec = spec.display().to_string();
    let cfg = config();

    let listed = list(&["--spec", &spec]);
    let names: Vec<&str> = listed.iter().map(|(_, n, _)| n.as_str()).collect();
    // The templates with B motions, in the blob's order; each B motion ×
    // each seed.
    assert_eq!(
        names,
        [
            "handshake-adapt-hs-short-zero",
            "handshake-adapt-hs-short-seed3",
            "highfive-adapt-hi-tall-zero",
            "highfive-adapt-hi-tall-seed3",
            "highfive-adapt-hi-csv-zero",
            "highfive-adapt-hi-csv-seed3"
        ]
    );
    assert_eq!(
        listed[3].2,
        "highfive, adapt, B motion hi-tall (b/hi-tall.safetensors), seed 3"
    );

    let run = |out: &Path, extra: &[&str]| {
        let mut cmd = Command::new(bin());
        cmd.args(["augment", blob(), "--spec", &spec, "--config", &cfg])
            .args([
                "--format",
                "safetensors,npy,csv,bvh",
                "--out",
                out.to_str().unwrap(),
            ])
            .args(extra)
            .env_remove("JOB_COMPLETION_INDEX")
            .env_remove("SLURM_ARRAY_TASK_ID");
        cmd
    };
    let whole = tmp.join("whole");
    let stdout = ok(&run(&whole, &["--jobs", "2"]).output().unwrap());
    assert!(
        stdout.contains("6 motions in the spec, 6 in shard 0/1; 0 already done, 6 run"),
        "{stdout}"
    );

    // Each motion: B is the given motion, bit for bit, and A is what
    // `interaug run --task adapt` gives for that B and seed, bit for bit.
    let m = manifest(&whole);
    let bytes = std::fs::read(blob()).unwrap();
    let model = host::load(&bytes, Path::new(blob())).unwrap();
    let pairs: Vec<[usize; 2]> = model
        .config()
        .contact_pairs
        .chunks_exact(2)
        .map(|p| [usize::from(p[0]), usize::from(p[1])])
        .collect();
    let files_of = |b: &str| match b {
        "hs-short" => tmp.join("b/hs-short"),
        "hi-tall" => tmp.join("b/hi-tall.safetensors"),
        _ => tmp.join("b/hi-tall.csv"),
    };
    let mut q_a_by_b: BTreeMap<(String, Option<u64>), Vec<f32>> = BTreeMap::new();
    for r in m["motions"].as_array().unwrap() {
        let name = r["name"].as_str().unwrap();
        let b = r["motion_b"].as_str().unwrap();
        let template = r["template"].as_str().unwrap();
        let seed = r["seed"].as_u64();
        assert_eq!(r["task"], "adapt");
        assert!(r["e_b_b_mm"].is_null(), "{name}");
        let (q_a, q_b, has_b_s) = motion_file(&whole.join(format!("motions/{name}.safetensors")));
        assert!(!has_b_s, "{name}");
        let given = match b {
            "hs-short" => read_npy_f32(&tmp.join("b/hs-short/q_B.npy")),
            _ => safetensors_f32(&tmp.join("b/hi-tall.safetensors"), "q_B").1,
        };
        assert!(q_b == given, "{name}: B is not the given motion");
        let single = tmp.join(format!("run-{name}.safetensors"));
        let motion_b = files_of(b).display().to_string();
        let mut args = vec![
            "run",
            blob(),
            "--task",
            "adapt",
            "--template",
            template,
            "--motion-b",
            &motion_b,
            "--out",
            single.to_str().unwrap(),
        ];
        let seed_text = seed.map(|s| s.to_string());
        if let Some(s) = &seed_text {
            args.extend(["--seed", s]);
        }
        ok(&interaug(&args));
        let (want_a, want_b, _) = motion_file(&single);
        assert!(
            q_a == want_a && q_b == want_b,
            "{name}: not run --task adapt's motion"
        );
        // The same B as CSV or as safetensors: the same A.
        let key = (template.to_owned(), seed);
        if let Some(prev) = q_a_by_b.get(&key) {
            assert!(prev == &q_a, "{name}");
        }
        q_a_by_b.insert(key, q_a.clone());
        // JPD against the template, from the files.
        let (tpl_a, tpl_b) = host::template_clips(&model, template).unwrap();
        let clip =
            |v: Vec<f32>| interaug_exporter::tensor::Clip::from_vec(v.len() / 75, 25, v).unwrap();
        let jpd = 1e3 * metrics::jpd(&clip(q_a), &clip(q_b), &tpl_a, &tpl_b, &pairs).unwrap();
        assert!(
            (r["jpd_mm"].as_f64().unwrap() - jpd).abs() < 1e-9,
            "{name}: {jpd}"
        );
        assert!(jpd > 0.0, "{name}");
        assert!(whole.join(format!("motions/{name}/B.bvh")).is_file());
        assert!(!whole.join(format!("motions/{name}/b_s.npy")).exists());
    }

    // The float path: A within the runtime's bounds of the fixed point
    // (docs/QUANT.md: E_r ≤ 0.3 mm, every joint ≤ 2 mm), not its bits.
    let float = tmp.join("float");
    let fixture_dir = fixture().display().to_string();
    ok(&run(&float, &["--float", &fixture_dir]).output().unwrap());
    for r in m["motions"].as_array().unwrap() {
        let name = r["name"].as_str().unwrap();
        let file = format!("motions/{name}.safetensors");
        let (fl, _, _) = motion_file(&float.join(&file));
        let (fx, _, _) = motion_file(&whole.join(&file));
        assert_eq!(fl.len(), fx.len());
        let (mean, max) = joint_error_mm(&fl, &fx);
        assert!(
            mean <= 0.3 && max <= 2.0 && max > 0.0,
            "{name}: E_r {mean} mm, max {max} mm"
        );
    }

    // Two shards merged: the unsharded folder, byte for byte.
    let s0 = tmp.join("s0");
    let s1 = tmp.join("s1");
    ok(&run(&s0, &["--shard", "0/2", "--jobs", "1"])
        .output()
        .unwrap());
    ok(&run(&s1, &["--shard-from-env", "2", "--jobs", "1"])
        .env("SLURM_ARRAY_TASK_ID", "1")
        .output()
        .unwrap());
    let merged = tmp.join("merged");
    ok(&interaug(&[
        "augment",
        "merge",
        s1.to_str().unwrap(),
        s0.to_str().unwrap(),
        "--out",
        merged.to_str().unwrap(),
    ]));
    same_tree(&whole, &merged);
    // Rerun: resumes with nothing to do.
    let stdout = ok(&run(&whole, &[]).output().unwrap());
    assert!(stdout.contains("6 already done, 0 run"), "{stdout}");
    // A B motion that changed since: another run, refused.
    let before = files(&whole);
    let npy = spec_dir.join("b/hs-short/q_B.npy");
    let mut v = read_npy_f32(&npy);
    v[0] += 0.125;
    std::fs::write(
        &npy,
        interaug_exporter::motion_io::npy(&[76, 25, 3], &v).unwrap(),
    )
    .unwrap();
    let e = refused(&run(&whole, &[]).output().unwrap());
    assert!(e.contains("differs in spec") && e.contains("crc32"), "{e}");
    assert!(files(&whole) == before);
    let _ = std::fs::remove_dir_all(&tmp);
}

fn read_npy_f32(path: &Path) -> Vec<f32> {
    let clip = interaug_exporter::motion_io::read_motion_b(path, 25).unwrap();
    clip.data().to_vec()
}

#[test]
fn bad_adapt_inputs_are_refused_before_anything_is_written() {
    use interaug_exporter::motion_io::npy;
    let tmp = tmp_dir("adapt-bad");
    b_motions(&tmp);
    let p = |f: &str| tmp.join(f).display().to_string();
    let good = std::fs::read(tmp.join("hs-short/q_B.npy")).unwrap();
    let mut v = read_npy_f32(&tmp.join("hs-short/q_B.npy"));
    std::fs::write(
        tmp.join("shape.npy"),
        npy(&[76, 25, 2], &v[..76 * 50]).unwrap(),
    )
    .unwrap();
    v[3 * 7 + 1] = 100.0;
    std::fs::write(tmp.join("far.npy"), npy(&[76, 25, 3], &v).unwrap()).unwrap();
    std::fs::write(tmp.join("m.bvh"), b"HIERARCHY").unwrap();
    let out = tmp.join("out");
    let o = out.display().to_string();
    let hs = format!("handshake={}", p("hs-short"));
    let cases: Vec<(Vec<String>, Vec<String>)> = vec![
        (
            vec![
                "--task".into(),
                "adapt".into(),
                "--motion-b".into(),
                format!("handshake={}", p("nope.npy")),
            ],
            vec![format!("cannot read {}", p("nope.npy"))],
        ),
        (
            vec![
                "--task".into(),
                "adapt".into(),
                "--motion-b".into(),
                format!("handshake={}", p("shape.npy")),
            ],
            vec!["has shape [76, 25, 2], expected [T ≥ 1, 25, 3]".into()],
        ),
        (
            vec![
                "--task".into(),
                "adapt".into(),
                "--motion-b".into(),
                format!("highfive={}", p("hs-short")),
            ],
            vec![
                "the 58 frames of template highfive".into(),
                "76 frames".into(),
            ],
        ),
        (
            vec![
                "--task".into(),
                "adapt".into(),
                "--motion-b".into(),
                format!("handshake={}", p("far.npy")),
            ],
            vec![
                "frame 0, joint 7, y".into(),
                "= 100 is outside the blob's position range".into(),
            ],
        ),
        (
            vec![
                "--task".into(),
                "adapt".into(),
                "--motion-b".into(),
                format!("handshake={}", p("m.bvh")),
            ],
            vec![".bvh".into(), "a folder with q_B.npy".into()],
        ),
        (
            vec![
                "--task".into(),
                "adapt".into(),
                "--motion-b".into(),
                format!("hug={}", p("hs-short")),
            ],
            vec!["unknown template `hug`".into()],
        ),
        (
            vec![
                "--task".into(),
                "adapt".into(),
                "--templates".into(),
                "pull".into(),
                "--motion-b".into(),
                hs.clone(),
            ],
            vec!["no B motion for template pull".into()],
        ),
        (
            vec![
                "--task".into(),
                "adapt".into(),
                "--scales".into(),
                "1.1".into(),
                "--motion-b".into(),
                hs.clone(),
            ],
            vec!["`scales` with task adapt".into()],
        ),
        (
            vec![
                "--templates".into(),
                "handshake".into(),
                "--motion-b".into(),
                hs.clone(),
            ],
            vec!["`motion_b` with task retarget".into()],
        ),
        (
            vec![
                "--task".into(),
                "adapt".into(),
                "--motion-b".into(),
                format!("handshake={o}/b.npy"),
            ],
            vec!["an input".into()],
        ),
        (
            vec![
                "--task".into(),
                "adapt".into(),
                "--motion-b".into(),
                "handshake".into(),
            ],
            vec!["is not TEMPLATE=FILE".into()],
        ),
    ];
    for (args, wanted) in cases {
        let e = refused(&interaug(
            &[
                &["augment", blob(), "--out", &o][..],
                &args.iter().map(String::as_str).collect::<Vec<_>>(),
            ]
            .concat(),
        ));
        for w in &wanted {
            assert!(e.contains(w.as_str()), "{args:?}: {e} lacks {w:?}");
        }
        assert!(!out.exists(), "{args:?} wrote {o}");
    }
    // Nothing read was changed either.
    assert!(std::fs::read(tmp.join("hs-short/q_B.npy")).unwrap() == good);
    let _ = std::fs::remove_dir_all(&tmp);
}

/// Mean and largest joint distance in mm between two motions of the same
/// shape (positions in metres, x y z per joint).
fn joint_error_mm(a: &[f32], b: &[f32]) -> (f64, f64) {
    let d: Vec<f64> = a
        .chunks_exact(3)
        .zip(b.chunks_exact(3))
        .map(|(p, q)| {
            (0..3)
                .map(|i| (f64::from(p[i]) - f64::from(q[i])).powi(2))
                .sum::<f64>()
                .sqrt()
        })
        .collect();
    let mean = 1e3 * d.iter().sum::<f64>() / d.len() as f64;
    (mean, 1e3 * d.iter().copied().fold(0.0, f64::max))
}
