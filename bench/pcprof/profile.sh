#!/usr/bin/env bash
# Per-function and per-loop instruction profile of a Cortex-M ELF under QEMU:
# ../shared/tools/qemu-insn-count's plugin with one counter per code address
# (pc_count.c), then bench/pcprof/report.py maps the counts to functions and
# to the hottest straight runs of instructions. Counts are instructions, not cycles.
#
# usage: bench/pcprof/profile.sh <elf> [machine] [cpu]      (from the repository root)
# PCPROF_WINDOW=k: count only the instructions of window k (cm_start/cm_stop, 0-based)
# e.g.   bench/pcprof/profile.sh firmware/target/thumbv7em-none-eabihf/release/bench
#        bench/pcprof/profile.sh firmware/target/thumbv8m.main-none-eabihf/release/bench mps3-an547 cortex-m55
# (code memory at 0x10000000 on mps2-an505 / mps3-an547: PCPROF_BASE is set from the machine)
set -euo pipefail
elf=$1; machine=${2:-mps2-an386}; cpu=${3:-cortex-m4}
here=$(dirname "$(readlink -f "$0")")
tools=$(readlink -f "$here/../../../shared/tools/qemu-insn-count")
out=${PCPROF_DIR:-target/pcprof}
case $machine in mps2-an505 | mps3-an547) export PCPROF_BASE=${PCPROF_BASE:-0x10000000} ;; esac
[ "$cpu" = cortex-m55 ] && export PCPROF_OBJDUMP_ARCH=${PCPROF_OBJDUMP_ARCH:-armv8.1-m.main}
mkdir -p "$out"
gcc -O2 -shared -fPIC -fvisibility=hidden -I"$tools" -o "$out/libpccount.so" "$here/pc_count.c"
PCPROF_OUT="$out/pcs.txt" INSN_COUNT_SO="$out/libpccount.so" "$tools/count.sh" "$elf" "$machine" "$cpu" 2>&1 | grep -E "insn_count: (total|window)" || true
python3 "$here/report.py" "$elf" "$out/pcs.txt"
