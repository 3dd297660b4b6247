//! Writes the STM32F405's memory map, checks that the golden files exist,
//! and sizes the workspace static to what the embedded model needs for
//! both the whole-clip tasks and a `Playback` (the runtime's own `Sizes`).
use std::env;
use std::fs;
use std::path::{Path, PathBuf};

use interaug_runtime::format::{self, Sizes};

/// STM32F405 (RM0090): 1 MB flash at 0x0800_0000; 112 KB SRAM1 + 16 KB
/// SRAM2 contiguous at 0x2000_0000 (the 64 KB CCM at 0x1000_0000 is not
/// used). QEMU's netduinoplus2 maps the same addresses.
const MEMORY_X: &str = "MEMORY\n{\n  FLASH : ORIGIN = 0x08000000, LENGTH = 1024K\n  RAM : ORIGIN = 0x20000000, LENGTH = 128K\n}\n";

fn need(path: &Path) -> Vec<u8> {
    println!("cargo:rerun-if-changed={}", path.display());
    match fs::read(path) {
        Ok(b) => b,
        Err(e) => {
            println!(
                "cargo:warning={} is missing ({e}); run boards/stm32f405/run.sh prepare first",
                path.display()
            );
            std::process::exit(1);
        }
    }
}

fn main() {
    let out = PathBuf::from(env::var_os("OUT_DIR").expect("cargo sets OUT_DIR"));
    fs::write(out.join("memory.x"), MEMORY_X).expect("write memory.x");
    println!("cargo:rustc-link-search={}", out.display());
    println!("cargo:rerun-if-changed=build.rs");

    // The blob and cases: ../golden unless INTERAUG_STM32_GOLDEN names another folder.
    println!("cargo:rerun-if-env-changed=INTERAUG_STM32_GOLDEN");
    let manifest =
        PathBuf::from(env::var_os("CARGO_MANIFEST_DIR").expect("cargo sets CARGO_MANIFEST_DIR"));
    let golden = match env::var_os("INTERAUG_STM32_GOLDEN") {
        Some(d) => manifest.join(d),
        None => manifest.join("../golden"),
    };
    println!("cargo:rustc-env=INTERAUG_STM32_GOLDEN={}", golden.display());
    let blob = need(&golden.join("cmu25-small.postcard"));
    need(&golden.join("cmu25-small.cases"));
    let (config, _) = match format::parse(&blob) {
        Ok(v) => v,
        Err(e) => {
            println!("cargo:warning=cmu25-small.postcard does not load: {e}");
            std::process::exit(1);
        }
    };
    let s = Sizes::of(&config);
    let n16 = s.workspace_i16().max(s.playback_i16());
    let n32 = s.workspace_i32().max(s.playback_i32());
    fs::write(
        out.join("capacity.rs"),
        format!(
            "/// `i16` words of the workspace (whole-clip tasks and `Playback`).\npub const N16: usize = {n16};\n/// `i32` words of the workspace.\npub const N32: usize = {n32};\n"
        ),
    )
    .expect("write capacity.rs");
}
