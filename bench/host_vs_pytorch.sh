#!/usr/bin/env bash
# The host comparison of BENCHMARKS.md: one retargeting of the longest template of
# cmu25-paper by the fixed-point runtime, by the Rust f32 path, and by the same float
# decoder in PyTorch on one thread, timed in one run on this machine
# (bench/host_vs_pytorch.py). The runtime runs as
#   default           the default x86-64 build (RUSTFLAGS="", SSE2), which picks its
#                     kernels at run time (AVX2 / AVX-512 VNNI where the CPU has them):
#                     what `cargo build --release` gives a user;
#   default-portable  the same binary with the portable kernels forced (what the default
#                     build ran before the run-time selection);
#   native            -C target-cpu=native (kernels chosen at compile time);
#   native512         with NATIVE512=1 only: native with 512-bit vectors preferred for
#                     the code LLVM vectorises itself (Intel AVX-512 machines).
#
# usage: bench/host_vs_pytorch.sh [rounds] [runs per round]
# env:   PYTHON   an interpreter with torch==2.15.0, numpy and safetensors
#                 (python3 -m pip install torch==2.15.0 numpy safetensors); default python3
#        BLOB     the blob to run (default target/bench/cmu25-paper.postcard, exported
#                 from fixtures/cmu25-paper when missing; the export is not timed)
#        NATIVE512 1 to add the native512 build
# Writes target/bench/host_vs_pytorch.json. The RUSTFLAGS are set here, for these
# builds only (bench/host is its own workspace; nothing else is affected).
set -euo pipefail
cd "$(dirname "$0")/.."
rounds=${1:-3}
runs=${2:-3}
python=${PYTHON:-python3}
blob=${BLOB:-target/bench/cmu25-paper.postcard}
mkdir -p target/bench
if [ ! -f "$blob" ]; then
    cargo build --release -p interaug-exporter --bin interaug
    target/release/interaug export fixtures/cmu25-paper -o "$blob" | tail -1
fi
build() { # label rustflags
    (cd bench/host && RUSTFLAGS="$2" CARGO_TARGET_DIR="../../target/hostbench-$1" \
        cargo build --release --quiet)
    echo "built bench/host [$1] with RUSTFLAGS=\"$2\""
}
build base ""
build native "-C target-cpu=native"
bin() { echo "target/hostbench-$1/release/interaug-hostbench"; }
rust=(--rust "default=$(bin base)" --rust "default-portable=$(bin base)@portable"
      --rust "native=$(bin native)")
if [ "${NATIVE512:-0}" = 1 ]; then
    # Native with LLVM allowed to use 512-bit vectors everywhere (its default
    # on Intel AVX-512 cores is 256-bit for code it vectorises itself).
    build native512 "-C target-cpu=native -C target-feature=-prefer-256-bit"
    rust+=(--rust "native512=$(bin native512)")
fi
echo "load average before: $(cut -d' ' -f1-3 /proc/loadavg 2>/dev/null || uptime)"
"$python" bench/host_vs_pytorch.py --blob "$blob" --model-dir fixtures/cmu25-paper \
    --template pull --scale 1.2 --rounds "$rounds" --runs "$runs" "${rust[@]}" \
    --json target/bench/host_vs_pytorch.json
