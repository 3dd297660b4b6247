//! Helpers shared by the CLI test binaries (`cli.rs`, `augment.rs`,
//! `bvh.rs`): run the `interaug` binary and check how it ended. Each
//! binary uses a subset, hence the `dead_code` allowances.
#![allow(clippy::unwrap_used)]

use std::process::{Command, Output};

/// The binary under test.
#[allow(dead_code)]
pub fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_interaug")
}

/// Runs `interaug` with `args`, capturing its output.
#[allow(dead_code)]
pub fn interaug(args: &[&str]) -> Output {
    Command::new(bin()).args(args).output().unwrap()
}

/// The stdout of a command that must have succeeded.
#[allow(dead_code)]
pub fn ok(out: &Output) -> String {
    assert!(
        out.status.success(),
        "exit {:?}: {}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout.clone()).unwrap()
}

/// The message of a refused command: exit status 1, `error: …`, no panic.
#[allow(dead_code)]
pub fn refused(out: &Output) -> String {
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(
        out.status.code(),
        Some(1),
        "stdout {}\nstderr {err}",
        String::from_utf8_lossy(&out.stdout)
    );
    assert!(err.starts_with("error: "), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    err
}

/// What a model folder's `config.json` says a zero-length bone's scale is
/// (`zero_bone_scale`: `"one"`, the default when absent, or `"parent"`).
#[allow(dead_code)]
pub fn zero_bone_rule(model_dir: &std::path::Path) -> String {
    let c: serde_json::Value =
        serde_json::from_slice(&std::fs::read(model_dir.join("config.json")).unwrap()).unwrap();
    c.get("zero_bone_scale")
        .map_or("one", |v| v.as_str().unwrap())
        .to_owned()
}

/// The `B_s` a uniform scale `x` must give, worked out here from the
/// rule's definition (not from the exporter's code): `x` on every bone with
/// length; on a zero-length bone (its index in `zero`) 1 under rule `one`,
/// and under `parent` the scale of the bone that ends at its parent joint
/// (1 when that joint is the root). Bone `k` ends at joint `k + 1`;
/// `parents[j]` is joint `j`'s parent (−1 for the root).
#[allow(dead_code)]
pub fn uniform_b_s(x: f32, zero: &[usize], parents: &[i64], rule: &str) -> Vec<f32> {
    let bones = parents.len() - 1;
    let mut b_s = vec![x; bones];
    // Joints come after their parents, so one pass in order sees each
    // parent's bone settled first.
    for k in 0..bones {
        if zero.contains(&k) {
            let p = parents[k + 1];
            b_s[k] = match rule {
                "one" => 1.0,
                "parent" if p == 0 => 1.0,
                "parent" => b_s[usize::try_from(p).unwrap() - 1],
                other => panic!("unknown zero-length bone rule {other:?}"),
            };
        }
    }
    b_s
}

/// `parents` of a model folder's `config.json`.
#[allow(dead_code)]
pub fn config_parents(model_dir: &std::path::Path) -> Vec<i64> {
    let c: serde_json::Value =
        serde_json::from_slice(&std::fs::read(model_dir.join("config.json")).unwrap()).unwrap();
    c["parents"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p.as_i64().unwrap())
        .collect()
}
