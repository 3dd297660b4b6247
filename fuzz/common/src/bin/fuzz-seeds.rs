//! Writes the seed corpora of the fuzz targets.
//!
//!     fuzz-seeds <corpus-dir> [blob ...]
//!
//! `<corpus-dir>/from_blob/` gets each blob in the three modes of
//! `from_blob_case` and a set of synthetic blobs; `<corpus-dir>/rollout/`
//! gets each blob behind a control prefix and a set of synthetic-model
//! inputs. The names are the content's CRC-32, so rerunning adds nothing.
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use interaug_fuzz_common::{from_blob_case, synth, CONTROL};
use interaug_runtime::format::crc32;

/// Synthetic models per corpus.
const SYNTHETIC: u64 = 32;

fn put(dir: &Path, bytes: &[u8]) -> std::io::Result<()> {
    std::fs::create_dir_all(dir)?;
    std::fs::write(dir.join(format!("{:08x}", crc32(bytes))), bytes)
}

fn pseudo_random(seed: u64, n: usize) -> Vec<u8> {
    let mut x = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    (0..n)
        .map(|_| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 24) as u8
        })
        .collect()
}

fn run(out: &Path, blobs: &[PathBuf]) -> Result<(), String> {
    let err = |p: &Path, e: std::io::Error| format!("{}: {e}", p.display());
    let (fb, ro) = (out.join("from_blob"), out.join("rollout"));
    for path in blobs {
        let blob = std::fs::read(path).map_err(|e| err(path, e))?;
        for mode in [0u8, 1, 3] {
            let mut input = vec![mode];
            input.extend_from_slice(&blob);
            if let Err(e) = from_blob_case(&input) {
                return Err(format!("{}: the seed does not load: {e}", path.display()));
            }
            put(&fb, &input).map_err(|e| err(&fb, e))?;
        }
        for ctrl in [[0u8, 3, 0, 0], [0, 1, 1, 1], [0, 7, 2, 2]] {
            let mut input = vec![0u8; CONTROL];
            input[..4].copy_from_slice(&ctrl);
            input[4..12].copy_from_slice(&133u64.to_le_bytes());
            input[14] = 3;
            input.extend_from_slice(&blob);
            put(&ro, &input).map_err(|e| err(&ro, e))?;
        }
    }
    for seed in 0..SYNTHETIC {
        let bytes = pseudo_random(seed, 4096 + 512 * seed as usize);
        let blob = synth::blob(&bytes);
        let mut input = vec![1u8];
        input.extend_from_slice(&blob);
        put(&fb, &input).map_err(|e| err(&fb, e))?;
        let mut input = pseudo_random(seed + (1 << 20), CONTROL);
        input[0] |= 1;
        input.extend_from_slice(&bytes);
        put(&ro, &input).map_err(|e| err(&ro, e))?;
    }
    Ok(())
}

fn main() -> ExitCode {
    let args: Vec<PathBuf> = std::env::args_os().skip(1).map(PathBuf::from).collect();
    let Some((out, blobs)) = args.split_first() else {
        eprintln!("usage: fuzz-seeds <corpus-dir> [blob ...]");
        return ExitCode::from(2);
    };
    match run(out, blobs) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
