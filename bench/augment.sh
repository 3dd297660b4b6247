#!/usr/bin/env bash
# The augment throughput of BENCHMARKS.md: `interaug augment` on the shipped small
# model (fixtures/cmu25-small), the paper's uniform variations (all four templates ×
# scales 0.75 … 1.25 step 0.05 = 44 motions, zero latents, safetensors), with
# --jobs 1 and --jobs 2 alternated round after round, each into a fresh folder.
#
# usage: bench/augment.sh [rounds] [jobs...]        (default: 3 rounds, jobs 1 2)
# env:   BLOB   the blob (default target/bench/cmu25-small.postcard, exported from
#               fixtures/cmu25-small when missing; the export is not timed)
#        SPEC   augment's spec flags (default: the 44 motions above)
# Prints one line per run (motions/s as `augment` measures it: from the first motion
# to the last file renamed into place; loading and the spec's checks excluded; and the
# process's CPU time per motion, which other jobs on the machine change less), the
# median and the best per --jobs, and `uptime` before and after.
set -euo pipefail
cd "$(dirname "$0")/.."
rounds=${1:-3}
shift || true
jobs=("$@")
[ ${#jobs[@]} -gt 0 ] || jobs=(1 2)
blob=${BLOB:-target/bench/cmu25-small.postcard}
spec=${SPEC:---templates all --scale-range 0.75:1.25:0.05}
bin=target/release/interaug
cargo build --release -p interaug-exporter --bin interaug --quiet
mkdir -p target/bench
if [ ! -f "$blob" ]; then
    "$bin" export fixtures/cmu25-small -o "$blob" | tail -1
fi
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
echo "machine: $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ //'), $(nproc) cores"
echo "before: $(uptime)"
declare -A rates
for r in $(seq 1 "$rounds"); do
    for j in "${jobs[@]}"; do
        # shellcheck disable=SC2086
        cpu=$( { TIMEFORMAT='%U %S'; time "$bin" augment "$blob" $spec --jobs "$j" \
            --out "$out/r$r-j$j" > "$out/stdout" 2>/dev/null; } 2>&1 )
        line=$(grep ' motions/s$' "$out/stdout")
        rate=$(echo "$line" | sed 's/.*: \([0-9.]*\) motions\/s$/\1/')
        n=$(echo "$line" | cut -d' ' -f1)
        per=$(echo "$cpu" | awk -v n="$n" '{printf "%.0f", 1000 * ($1 + $2) / n}')
        echo "round $r, --jobs $j: $line; CPU (user + sys, whole process) $per ms per motion"
        rates[$j]="${rates[$j]:-} $rate"
        rm -rf "$out/r$r-j$j"
    done
done
echo "after: $(uptime)"
for j in "${jobs[@]}"; do
    # shellcheck disable=SC2086
    echo "--jobs $j: median $(printf '%s\n' ${rates[$j]} | sort -g | awk '{a[NR]=$1} END {print a[int((NR+1)/2)]}') motions/s, best $(printf '%s\n' ${rates[$j]} | sort -g | tail -1) motions/s"
done
