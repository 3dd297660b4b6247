//! Picks the board's memory map for the target (and, on `thumbv8m.main`,
//! its features: MVE is the M55's board, without it the M33's), checks that the golden
//! files exist, and computes the workspace capacity the embedded models need
//! (with the runtime's own `Sizes`, so the static is exactly as large as the
//! largest embedded model requires).
use std::env;
use std::fs;
use std::path::{Path, PathBuf};

use interaug_runtime::format::{self, Sizes};

fn memory_x(target: &str, features: &str) -> &'static str {
    // Rust reports the Cortex-M55's MVE as `neon` on an M-profile target.
    let mve = features.split(',').any(|f| f == "neon");
    if target.starts_with("thumbv8m") && mve {
        // mps3-an547 (Cortex-M55): 512 KB ITCM for code, 512 KB DTCM, and
        // the blobs and cases files (`.interaug_blobs`, see `include_aligned!`)
        // in the 8 MB QSPI flash, memory-mapped read-only at 0x28000000
        // (0x38000000 is its secure alias, where the firmware runs): the
        // runtime reads a blob in place, so it may live outside code memory,
        // and cmu25-paper's (~1.06 MB) does not fit the ITCM.
        concat!(
            "MEMORY\n{\n  FLASH : ORIGIN = 0x10000000, LENGTH = 512K\n",
            "  RAM : ORIGIN = 0x30000000, LENGTH = 512K\n",
            "  QSPI : ORIGIN = 0x38000000, LENGTH = 8M\n}\n",
            "SECTIONS\n{\n  .interaug_blobs : ALIGN(4)\n  {\n",
            "    *(.interaug_blobs .interaug_blobs.*);\n    . = ALIGN(4);\n",
            "  } > QSPI\n}\nINSERT AFTER .rodata;\n"
        )
    } else if target.starts_with("thumbv8m") {
        // mps2-an505 (Cortex-M33, `-C target-cpu=cortex-m33`: DSP, no MVE):
        // 4 MB of ZBT SRAM at its secure alias for code, 4 MB of SSRAM2/3.
        "MEMORY\n{\n  FLASH : ORIGIN = 0x10000000, LENGTH = 4M\n  RAM : ORIGIN = 0x38000000, LENGTH = 4M\n}\n"
    } else {
        // mps2-an386 (Cortex-M4F) and mps2-an500 (Cortex-M7): 4 MB each.
        "MEMORY\n{\n  FLASH : ORIGIN = 0x00000000, LENGTH = 4M\n  RAM : ORIGIN = 0x20000000, LENGTH = 4M\n}\n"
    }
}

fn need(path: &Path) -> Vec<u8> {
    println!("cargo:rerun-if-changed={}", path.display());
    match fs::read(path) {
        Ok(b) => b,
        Err(e) => {
            println!(
                "cargo:warning={} is missing ({e}); run firmware/run.sh (or `interaug export` + `interaug golden`, see firmware/README.md) first",
                path.display()
            );
            std::process::exit(1);
        }
    }
}

fn main() {
    let out = PathBuf::from(env::var_os("OUT_DIR").expect("cargo sets OUT_DIR"));
    let target = env::var("TARGET").unwrap_or_default();
    let features = env::var("CARGO_CFG_TARGET_FEATURE").unwrap_or_default();
    let memory = memory_x(&target, &features);
    fs::write(out.join("memory.x"), memory).expect("write memory.x");
    // Where the memory map has a region for them, `include_aligned!` puts
    // the embedded files in their own section (`.interaug_blobs`).
    println!("cargo:rustc-check-cfg=cfg(interaug_blob_section)");
    if memory.contains(".interaug_blobs") {
        println!("cargo:rustc-cfg=interaug_blob_section");
    }
    println!("cargo:rustc-link-search={}", out.display());
    println!("cargo:rerun-if-changed=build.rs");

    // The blobs and cases to embed: `golden/` unless INTERAUG_GOLDEN_DIR
    // names another folder (run.sh uses one for its negative control).
    println!("cargo:rerun-if-env-changed=INTERAUG_GOLDEN_DIR");
    let manifest =
        PathBuf::from(env::var_os("CARGO_MANIFEST_DIR").expect("cargo sets CARGO_MANIFEST_DIR"));
    let golden = match env::var_os("INTERAUG_GOLDEN_DIR") {
        Some(d) => manifest.join(d),
        None => manifest.join("golden"),
    };
    println!("cargo:rustc-env=INTERAUG_GOLDEN_DIR={}", golden.display());
    let golden = golden.as_path();
    let mut models = vec!["cmu25-small"];
    if env::var_os("CARGO_FEATURE_PAPER").is_some() {
        models.push("cmu25-paper");
    }
    let (mut n16, mut n32) = (0usize, 0usize);
    for m in &models {
        let blob = need(&golden.join(format!("{m}.postcard")));
        need(&golden.join(format!("{m}.cases")));
        let (config, _) = match format::parse(&blob) {
            Ok(v) => v,
            Err(e) => {
                println!("cargo:warning=golden/{m}.postcard does not load: {e}");
                std::process::exit(1);
            }
        };
        let s = Sizes::of(&config);
        n16 = n16.max(s.workspace_i16());
        n32 = n32.max(s.workspace_i32());
    }
    fs::write(
        out.join("capacity.rs"),
        format!(
            "/// `i16` words of the workspace (the largest embedded model's need).\npub const N16: usize = {n16};\n/// `i32` words of the workspace.\npub const N32: usize = {n32};\n"
        ),
    )
    .expect("write capacity.rs");
}
