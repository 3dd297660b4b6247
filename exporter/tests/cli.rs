//! The `interaug` binary end to end on the small fixture: export, inspect
//! (`--json`), verify (`--json`, exact field names), run, and bad inputs
//! exiting non-zero with a message naming the problem.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn fixture() -> Option<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../fixtures/cmu25-small");
    dir.join("traces.safetensors").is_file().then_some(dir)
}

fn interaug(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_interaug"))
        .args(args)
        .output()
        .unwrap()
}

fn ok(out: &Output) -> String {
    assert!(
        out.status.success(),
        "exit {:?}: {}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout.clone()).unwrap()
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
    assert_eq!(inspect["format_version"], 1);
    assert_eq!(inspect["joints"], 25);
    assert_eq!(
        inspect["flash_bytes"].as_u64().unwrap(),
        std::fs::metadata(&blob).unwrap().len()
    );
    assert!(inspect["workspace_bytes"].as_u64().unwrap() > 0);
    assert_eq!(inspect["templates"].as_array().unwrap().len(), 4);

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
