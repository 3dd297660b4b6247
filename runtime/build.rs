//! Sets `cfg(interaug_no_arm_asm)`, which keeps the Arm assembly (the
//! Cortex-M4/M7/M33 DSP kernels of `src/kernels/cortex_m/`, the
//! Cortex-M55 MVE kernels of `src/kernels/mve/`) out of the
//! build, when the target flags reserve `r9`: blocks of both name `r9`,
//! which `-C target-feature=+reserve-r9` and the RWPI relocation models
//! keep for the platform (`docs/GUIDE.md`, "r9"). Rust has no `cfg` for
//! either, so this reads the flags cargo passes to the compiler. Building
//! with `--cfg interaug_no_arm_asm` does the same by hand. The portable
//! kernels that run instead give the same integers.
//!
//! It also sets `cfg(interaug_kernels = "…")`, the one choice of a build's
//! fast kernels that `src/kernels/mod.rs` (and the tables only they read)
//! go by: `"x86"` on x86-64 (the set itself is chosen at run time),
//! `"cortex_m"` on Arm with the DSP extension and no MVE (Cortex-M4, M7,
//! M33), `"mve"` on Arm M-profile with MVE (Cortex-M55), `"portable"`
//! everywhere else and on Arm without the assembly (above).
use std::env;

fn main() {
    println!("cargo::rustc-check-cfg=cfg(interaug_no_arm_asm)");
    // `--cfg interaug_force_redo` (by hand only): the Cortex-M4/M7 i16
    // passes take their Q-flag redo path every time (`kernels/cortex_m/asm.rs`).
    println!("cargo::rustc-check-cfg=cfg(interaug_force_redo)");
    println!("cargo::rerun-if-changed=build.rs");
    println!("cargo::rerun-if-env-changed=CARGO_ENCODED_RUSTFLAGS");
    let flags = env::var("CARGO_ENCODED_RUSTFLAGS").unwrap_or_default();
    let r9_reserved = flags.split('\x1f').any(|f| {
        f.contains("+reserve-r9")
            || f.contains("relocation-model=rwpi")
            || f.contains("relocation-model=ropi-rwpi")
    });
    if r9_reserved {
        println!("cargo::rustc-cfg=interaug_no_arm_asm");
    }
    println!(
        "cargo::rustc-check-cfg=cfg(interaug_kernels, values(\"x86\", \"cortex_m\", \"mve\", \"portable\"))"
    );
    // The target's cfg as the compiler sees it (RUSTFLAGS' `--cfg`s included).
    let arch = env::var("CARGO_CFG_TARGET_ARCH").unwrap_or_default();
    let features = env::var("CARGO_CFG_TARGET_FEATURE").unwrap_or_default();
    let has = |f: &str| features.split(',').any(|x| x == f);
    let arm_asm =
        arch == "arm" && !r9_reserved && env::var_os("CARGO_CFG_INTERAUG_NO_ARM_ASM").is_none();
    let kernels = if arch == "x86_64" {
        "x86"
    } else if arm_asm && has("dsp") && !has("neon") {
        "cortex_m"
    } else if arm_asm && has("mclass") && has("neon") {
        "mve"
    } else {
        "portable"
    };
    println!("cargo::rustc-cfg=interaug_kernels=\"{kernels}\"");
}
