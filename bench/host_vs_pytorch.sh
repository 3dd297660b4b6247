#!/usr/bin/env bash
# The host comparison of BENCHMARKS.md: one retargeting of the longest template of
# cmu25-paper by the fixed-point runtime (three builds: the default x86-64 target, SSE2
# only; -C target-cpu=native; and native with 512-bit vectors preferred), by the Rust
# f32 path, and by the same float decoder in PyTorch on one thread, timed in one run on
# this machine (bench/host_vs_pytorch.py).
#
# usage: bench/host_vs_pytorch.sh [rounds] [runs per round]
# env:   PYTHON   an interpreter with torch==2.15.0, numpy and safetensors
#                 (python3 -m pip install torch==2.15.0 numpy safetensors); default python3
#        BLOB     the blob to run (default target/bench/cmu25-paper.postcard, exported
#                 from fixtures/cmu25-paper when missing; the export is not timed)
# Writes target/bench/host_vs_pytorch.json. The RUSTFLAGS are set here, for these three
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
# The same, with LLVM allowed to use 512-bit vectors everywhere (its default
# on these Intel cores is 256-bit for code it vectorises itself).
build native512 "-C target-cpu=native -C target-feature=-prefer-256-bit"
"$python" bench/host_vs_pytorch.py --blob "$blob" --model-dir fixtures/cmu25-paper \
    --template pull --scale 1.2 --rounds "$rounds" --runs "$runs" \
    --rust base=target/hostbench-base/release/interaug-hostbench \
    --rust native=target/hostbench-native/release/interaug-hostbench \
    --rust native512=target/hostbench-native512/release/interaug-hostbench \
    --json target/bench/host_vs_pytorch.json
