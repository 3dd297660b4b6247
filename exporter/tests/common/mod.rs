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
