#!/usr/bin/env bash
# Per-function and per-loop instruction profile of a Cortex-M ELF under QEMU:
# ../shared/tools/qemu-insn-count's plugin with one counter per code address
# (pc_count.c), then bench/pcprof/report.py maps the counts to functions and
# to the hottest straight runs of instructions. Counts are instructions, not cycles.
#
# usage: bench/pcprof/profile.sh <elf> [machine] [cpu]      (from the repository root)
# e.g.   bench/pcprof/profile.sh firmware/target/thumbv7em-none-eabihf/release/bench
set -euo pipefail
elf=$1; machine=${2:-mps2-an386}; cpu=${3:-cortex-m4}
here=$(dirname "$(readlink -f "$0")")
tools=$(readlink -f "$here/../../../shared/tools/qemu-insn-count")
out=${PCPROF_DIR:-target/pcprof}
mkdir -p "$out"
gcc -O2 -shared -fPIC -fvisibility=hidden -I"$tools" -o "$out/libpccount.so" "$here/pc_count.c"
PCPROF_OUT="$out/pcs.txt" INSN_COUNT_SO="$out/libpccount.so" "$tools/count.sh" "$elf" "$machine" "$cpu" 2>&1 | grep -E "insn_count: (total|window)" || true
python3 "$here/report.py" "$elf" "$out/pcs.txt"
