#!/usr/bin/env bash
# TFLM comparison: sets up bench/tflm/.venv, builds and measures the interaug
# blob of cmu25-paper, then runs compare.py (W_g folded, then unfolded).
# Outputs land in bench/tflm/out/. Usage: bash bench/tflm/run.sh [--no-ours]
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
repo=$(cd "$here/../.." && pwd)
cd "$repo"

ours=1
for a in "$@"; do
    case "$a" in
        --no-ours) ours=0 ;;
        *) echo "usage: bash bench/tflm/run.sh [--no-ours]" >&2; exit 2 ;;
    esac
done

venv=bench/tflm/.venv
out=bench/tflm/out
if [ ! -x "$venv/bin/python" ]; then
    python3 -m venv "$venv"
fi
"$venv/bin/pip" install -q -r bench/tflm/requirements.txt
mkdir -p "$out"

# The host is shared: few threads, low priority.
export TF_NUM_INTEROP_THREADS=1 TF_NUM_INTRAOP_THREADS=1

ours_args=()
if [ "$ours" = 1 ]; then
    blob=target/cmu25-paper.postcard
    nice -n 10 cargo run --release -p interaug-exporter -- export fixtures/cmu25-paper -o "$blob"
    nice -n 10 cargo run --release -p interaug-exporter -- inspect "$blob" --json > "$out/inspect.json"
    nice -n 10 cargo run --release -p interaug-exporter -- verify "$blob" \
        --traces fixtures/cmu25-paper/traces.safetensors --json > "$out/verify.json"
    if git rev-parse --git-dir > /dev/null 2>&1; then
        { git log -1 --format=%h; git status --porcelain; } > "$out/commit.txt"
    fi
    ours_args=(--ours-inspect "$out/inspect.json" --ours-verify "$out/verify.json"
               --interaug target/release/interaug --blob "$blob")
fi

nice -n 10 "$venv/bin/python" bench/tflm/compare.py --out "$out" "${ours_args[@]}"
nice -n 10 "$venv/bin/python" bench/tflm/compare.py --out "$out" --no-fold --schemes int8,16x8
echo "results: $out/results.md, $out/results_nofold.md (JSON beside them)"
