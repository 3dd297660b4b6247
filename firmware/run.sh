#!/usr/bin/env bash
# Builds the firmware and runs it on QEMU's Cortex-M boards (README.md,
# "Running on a microcontroller"; firmware/README.md for each step).
#
# usage: firmware/run.sh [step...]
# steps (default: all but nopanic, in this order):
#   prepare   export the blobs and write the golden cases (host side)
#   negative  a cases file with one wrong digest must make the firmware fail
#   build     build golden/paced/bench/kernels (M4/M7 ELF) and the no-panic link check
#   kernels   the kernels' on-target test (assembly vs an i64 reference) on M4 and M7
#   m4 m7     run the golden cases on mps2-an386 (Cortex-M4F) / mps2-an500 (Cortex-M7)
#   playback  the golden cases through the step API (Playback, sliced) on the M4
#   m55       build for thumbv8m.main (Cortex-M55, MVE): kernels and golden on mps3-an547
#   nopanic   run the link-checked build (same digests, no log)
#   paced     the integration example: paced retarget streamed to the UART
#   size      the memory report (arm-none-eabi-size)
# Any failure exits non-zero. Needs: Debian's rustc-web rust-web-src cargo-web
# qemu-system-arm gcc-arm-none-eabi binutils-arm-none-eabi, and defmt-print
# (`cargo install defmt-print --locked`) to decode the logs.
set -euo pipefail
cd "$(dirname "$0")"
export CARGO_TERM_COLOR=never
# The firmware toolchain: Debian's Rust building core from source, unless
# INTERAUG_FW_CARGO names another (e.g. "cargo" with a rustup target installed).
if [ -n "${INTERAUG_FW_CARGO:-}" ]; then
    read -r -a fw_cargo <<<"$INTERAUG_FW_CARGO"
else
    fw_cargo=(env RUSTC=/usr/bin/rustc RUSTC_BOOTSTRAP=1 /usr/bin/cargo -Zbuild-std=core)
fi
host_cargo=$(command -v cargo || echo "$HOME/.cargo/bin/cargo")
elf=target/thumbv7em-none-eabihf/release
elf55=target/thumbv8m.main-none-eabihf/release
# cmu25-paper cases on the boards: the shortest-template case of each task
# (all 44 cases of cmu25-small run everywhere).
PAPER_PER_TASK=${INTERAUG_PAPER_PER_TASK:-1}

step_prepare() {
    (cd .. && "$host_cargo" build --release -p interaug-exporter --bin interaug --example golden_cases)
    mkdir -p golden
    local m limit
    for m in cmu25-small cmu25-paper; do
        limit=""
        [ "$m" = cmu25-paper ] && limit=$PAPER_PER_TASK
        ../target/release/interaug export "../fixtures/$m" -o "golden/$m.postcard" | tail -1
        ../target/release/examples/golden_cases "../fixtures/$m" "golden/$m.postcard" "golden/$m.cases" $limit
    done
}

step_build() {
    "${fw_cargo[@]}" build --release --features paper --bin golden --bin paced --bin bench --bin kernels --bin playback --bin stepbench
    # The no-panic link check: links only if no panic path remains (README.md).
    "${fw_cargo[@]}" build --release --features paper,link-check --bin nopanic
    echo "no-panic link check: $elf/nopanic linked, so no panic path remains in the code it calls"
    # The check must be able to fail: one deliberate out-of-bounds index must break the link.
    if "${fw_cargo[@]}" build --release --features paper,link-check-canary --bin nopanic >target/canary.log 2>&1; then
        echo "no-panic link check: the canary build linked, so the check cannot see panic paths" >&2
        return 1
    fi
    if ! grep -q interaug_panic_path_is_reachable target/canary.log; then
        echo "no-panic link check: the canary build failed for another reason:" >&2
        tail -20 target/canary.log >&2
        return 1
    fi
    echo "no-panic link check: the canary (one out-of-bounds index) fails to link, as it must"
    # Leave the real link-checked ELF in place.
    "${fw_cargo[@]}" build --release --features paper,link-check --bin nopanic
}

step_kernels() {
    ./qemu.sh mps2-an386 cortex-m4 "$elf/kernels"
    ./qemu.sh mps2-an500 cortex-m7 "$elf/kernels"
}
step_m4() { ./qemu.sh mps2-an386 cortex-m4 "$elf/golden"; }
step_m7() { ./qemu.sh mps2-an500 cortex-m7 "$elf/golden"; }
# The step API: the same digests as the whole-clip tasks, B's second pass
# equal to the first, with one slice per call, ~1 M work units and no bound.
step_playback() { ./qemu.sh mps2-an386 cortex-m4 "$elf/playback"; }

step_m55() {
    # 512 KB of code memory on this board: cmu25-small only. The kernels'
    # test first (the MVE assembly against an i64 reference), then the
    # golden cases.
    "${fw_cargo[@]}" build --release --bin golden --bin kernels --target thumbv8m.main-none-eabihf
    ./qemu.sh mps3-an547 cortex-m55 "$elf55/kernels"
    ./qemu.sh mps3-an547 cortex-m55 "$elf55/golden"
}

step_paced() {
    local out=target/paced-uart.bin rc=0
    rm -f "$out"
    INTERAUG_QEMU_SERIAL="file:$out" ./qemu.sh mps2-an386 cortex-m4 "$elf/paced" || rc=$?
    [ "$rc" -eq 0 ] || { echo "paced: firmware exited $rc" >&2; return 1; }
    # 155 bytes per frame of A (1 tag + 4 index + 25 joints x 3 x 2), 58 frames (highfive).
    local bytes; bytes=$(stat -c %s "$out")
    echo "paced: the UART received $bytes bytes"
    [ "$bytes" -eq $((58 * 155)) ] || { echo "paced: expected $((58 * 155)) UART bytes" >&2; return 1; }
}

# The link-checked build also runs: same digests, with the panic-free handler.
step_nopanic() { ./qemu.sh mps2-an386 cortex-m4 "$elf/nopanic"; }

step_negative() {
    # One flipped digest bit in the last case: the firmware must exit 1. Built
    # in the same target folder (only this crate recompiles), copied aside;
    # the `build` step after it rebuilds the real ELF.
    local d=target/golden-tampered rc=0
    mkdir -p "$d"
    cp golden/cmu25-small.postcard "$d/"
    ../target/release/examples/golden_cases ../fixtures/cmu25-small golden/cmu25-small.postcard "$d/cmu25-small.cases" 1
    python3 - "$d/cmu25-small.cases" <<'PY'
import sys
p = sys.argv[1]
b = bytearray(open(p, "rb").read())
b[-1] ^= 0x01   # the last byte of the last case's digest
open(p, "wb").write(b)
PY
    INTERAUG_GOLDEN_DIR="$d" "${fw_cargo[@]}" build --release --bin golden
    cp "$elf/golden" target/golden-tampered.elf
    ./qemu.sh mps2-an386 cortex-m4 target/golden-tampered.elf || rc=$?
    if [ "$rc" -ne 1 ]; then
        echo "negative control: expected exit 1 for a wrong digest, got $rc" >&2
        return 1
    fi
    echo "negative control: a wrong digest fails the firmware (exit 1), as it must"
}

step_size() {
    echo "flash = text + data, static RAM = data + bss (the workspace is in bss):"
    arm-none-eabi-size "$elf/golden" "$elf/paced" "$elf55/golden" 2>/dev/null || arm-none-eabi-size "$elf/golden" "$elf/paced"
}

steps=("$@")
[ ${#steps[@]} -eq 0 ] && steps=(prepare negative build kernels m4 m7 playback m55 paced size)
for s in "${steps[@]}"; do
    echo "=== firmware/run.sh: $s ==="
    start=$(date +%s)
    "step_$s"
    echo "=== firmware/run.sh: $s ok ($(( $(date +%s) - start )) s) ==="
done
