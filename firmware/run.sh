#!/usr/bin/env bash
# Builds the firmware and runs it on QEMU's Cortex-M boards (README.md,
# "Running on a microcontroller"; firmware/README.md for each step).
#
# usage: firmware/run.sh [step...]
# A step `a+b` runs `a` and `b` at the same time (a lane `a,b` runs them in order),
# each lane's output shown when all have ended; INTERAUG_FW_JOBS=1 runs them one
# after the other instead.
# steps (default: all but nopanic, two lanes at a time where they do not depend on
# each other: see `default_steps` at the end):
#   prepare   export the blobs and write the golden cases (host side): prepare_small
#             then prepare_paper (each skipped when its inputs are unchanged)
#   build     check GUIDE.md's snippets against src/bin/guide.rs; build golden/paced/
#             bench/kernels/playback/stepbench/guide/unaligned (M4/M7 ELF) and the
#             no-panic link check
#   negative  the `golden` ELF with one wrong digest in its cases must fail (exit 1)
#   kernels   the kernels' on-target test (assembly vs an i64 reference) on M4 and M7
#   m4 m7     run the golden cases on mps2-an386 (Cortex-M4F) / mps2-an500 (Cortex-M7)
#   playback  the golden cases through the step API (Playback, sliced) on the M4
#   m55       build for thumbv8m.main (Cortex-M55, MVE): kernels and golden on mps3-an547
#   m33       build for thumbv8m.main with -C target-cpu=cortex-m33 (DSP, no MVE: the
#             M4/M7 assembly): kernels and golden on mps2-an505
#   r9        a build with -C target-feature=+reserve-r9: no instruction names r9
#             (the assembly that does is left out), golden on the M4
#   stack     the worst-case stack bound of every entry point of each ELF
#             (stack-bound.py), checked against the depths the runs above measured
#   nopanic   run the link-checked build (same digests, no log)
#   paced     the integration example: paced retarget streamed to the UART
#   guide     GUIDE.md's snippets (src/bin/guide.rs) run on the M4
#   unaligned UNALIGN_TRP clear: an odd-address blob works; set: the load faults
#   size      the memory report (arm-none-eabi-size)
# Any failure exits non-zero. Needs: Debian's rustc-web rust-web-src cargo-web
# qemu-system-arm gcc-arm-none-eabi binutils-arm-none-eabi, and defmt-print
# (`cargo install defmt-print --locked`) to decode the logs.
set -euo pipefail
cd "$(dirname "$0")"
export CARGO_TERM_COLOR=never
# The firmware toolchain: Debian's Rust building core from source, unless
# INTERAUG_FW_CARGO names another (e.g. "cargo" with a rustup target installed).
# The default also asks LLVM for each function's frame (`-Z emit-stack-sizes`,
# a `.stack_sizes` section that changes no code), which the `stack` step
# cross-checks its own frame sizes against.
if [ -n "${INTERAUG_FW_CARGO:-}" ]; then
    read -r -a fw_cargo <<<"$INTERAUG_FW_CARGO"
    emit=""
else
    emit='"-Zemit-stack-sizes"'
    fw_cargo=(env RUSTC=/usr/bin/rustc RUSTC_BOOTSTRAP=1 /usr/bin/cargo -Zbuild-std=core
        --config "target.thumbv7em-none-eabihf.rustflags=[$emit]")
fi
# Target flags of thumbv8m.main beyond .cargo/config.toml's: M55 (as there)
# and M33, each with `emit`.
v8m55=(--config "target.thumbv8m.main-none-eabihf.rustflags=[$emit]")
v8m33=(--config "target.thumbv8m.main-none-eabihf.rustflags=[\"-C\",\"target-cpu=cortex-m33\"${emit:+,$emit}]")
host_cargo=$(command -v cargo || echo "$HOME/.cargo/bin/cargo")
elf=target/thumbv7em-none-eabihf/release
elf55=target/thumbv8m.main-none-eabihf/release
# The M33 build: the same target as the M55's with another CPU, so its own
# target folder (the two would otherwise rebuild each other).
m33_dir=target/m33
elf33=$m33_dir/thumbv8m.main-none-eabihf/release
r9_dir=target/r9
elfr9=$r9_dir/thumbv7em-none-eabihf/release
# The decoded logs of the runs, read by the `stack` step.
logs=target/logs
mkdir -p "$logs"
# cmu25-paper cases on the boards: the shortest-template case of each task
# (all 44 cases of cmu25-small run everywhere).
PAPER_PER_TASK=${INTERAUG_PAPER_PER_TASK:-1}

# The host's side of one model: its blob (`interaug export`, the default
# policy) and its golden cases. Both are a function of the two host binaries,
# the model folder and the case limit only, so they are written again only
# when one of those changed (a SHA-256 of all of them, kept beside the files
# in golden/$m.inputs; INTERAUG_FW_REEXPORT=1 writes them anyway). The
# export of cmu25-paper calibrates on 44 cases of the float model, which is
# most of this step's time.
prepare_model() {
    local m=$1 limit=${2:-} key
    mkdir -p golden
    key=$( (sha256sum ../target/release/interaug ../target/release/examples/golden_cases \
        $(find "../fixtures/$m" -type f | LC_ALL=C sort) | cut -d' ' -f1; echo "limit=$limit") | sha256sum | cut -d' ' -f1)
    if [ -z "${INTERAUG_FW_REEXPORT:-}" ] && [ -s "golden/$m.postcard" ] && [ -s "golden/$m.cases" ] \
        && [ "$(cat "golden/$m.inputs" 2>/dev/null)" = "$key" ]; then
        echo "golden/$m.*: up to date (binaries, ../fixtures/$m and the case limit unchanged)"
        return 0
    fi
    rm -f "golden/$m.inputs"
    ../target/release/interaug export "../fixtures/$m" -o "golden/$m.postcard.new" | tail -1
    ../target/release/examples/golden_cases "../fixtures/$m" "golden/$m.postcard.new" "golden/$m.cases.new" $limit
    # Files with the same bytes keep their time stamps, so the firmware
    # builds (build.rs watches them) do not start again for nothing.
    local f
    for f in "golden/$m.postcard" "golden/$m.cases"; do
        if cmp -s "$f.new" "$f"; then
            rm "$f.new"
            echo "$f: the same bytes as before"
        else
            mv "$f.new" "$f"
        fi
    done
    echo "$key" >"golden/$m.inputs"
}
step_prepare_small() {
    (cd .. && "$host_cargo" build --release -p interaug-exporter --bin interaug --example golden_cases)
    prepare_model cmu25-small
}
# Needs prepare_small first (the host binaries).
step_prepare_paper() { prepare_model cmu25-paper "$PAPER_PER_TASK"; }
step_prepare() {
    step_prepare_small
    step_prepare_paper
}

step_build() {
    # GUIDE.md's firmware snippets are regions of src/bin/guide.rs, built here.
    python3 guide-snippets.py
    "${fw_cargo[@]}" build --release --features paper --bin golden --bin paced --bin bench --bin kernels --bin playback --bin stepbench --bin guide --bin unaligned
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
step_m4() { ./qemu.sh mps2-an386 cortex-m4 "$elf/golden" | tee "$logs/m4-golden.log"; }
step_m7() { ./qemu.sh mps2-an500 cortex-m7 "$elf/golden" | tee "$logs/m7-golden.log"; }
# The step API: the same digests as the whole-clip tasks, B's second pass
# equal to the first, with one slice per call, ~1 M work units and no bound.
step_playback() { ./qemu.sh mps2-an386 cortex-m4 "$elf/playback" | tee "$logs/m4-playback.log"; }

step_m55() {
    # The kernels' test first (the MVE assembly against an i64 reference),
    # then the golden cases of both models: code in the board's 512 KB ITCM,
    # the blobs and cases files in its 8 MB QSPI flash (build.rs).
    "${fw_cargo[@]}" "${v8m55[@]}" build --release --features paper --bin golden --bin kernels --target thumbv8m.main-none-eabihf
    ./qemu.sh mps3-an547 cortex-m55 "$elf55/kernels"
    # The longest run of all (QEMU emulates MVE slowly: about 140 s of one
    # core for cmu25-small's cases and 40 s for cmu25-paper's), so its hang
    # limit is twice the default, for a core shared with another lane.
    INTERAUG_QEMU_TIMEOUT=${INTERAUG_QEMU_TIMEOUT:-1200} \
        ./qemu.sh mps3-an547 cortex-m55 "$elf55/golden" | tee "$logs/m55-golden.log"
}

step_m33() {
    # Cortex-M33 (Armv8-M Mainline with the DSP extension, no MVE): the
    # runtime's cfg picks the Cortex-M4/M7 assembly, which the kernels'
    # test checks here against the i64 reference, then the golden cases
    # (4 MB of code memory: both models, as on the M4).
    "${fw_cargo[@]}" "${v8m33[@]}" build --release --features paper --bin golden --bin kernels --bin playback \
        --target thumbv8m.main-none-eabihf --target-dir "$m33_dir"
    ./qemu.sh mps2-an505 cortex-m33 "$elf33/kernels"
    ./qemu.sh mps2-an505 cortex-m33 "$elf33/golden" | tee "$logs/m33-golden.log"
}

step_r9() {
    # r9 reserved for the platform: the runtime's build script leaves the
    # assembly that names r9 out (cfg interaug_no_arm_asm), so no
    # instruction of the ELF may name r9; the portable kernels give the
    # same digests (cmu25-small's cases on the M4).
    "${fw_cargo[@]}" build --release --bin golden --target-dir "$r9_dir" \
        --config 'target.thumbv7em-none-eabihf.rustflags=["-C", "target-feature=+reserve-r9"]'
    python3 check-r9.py "$elfr9/golden"
    ./qemu.sh mps2-an386 cortex-m4 "$elfr9/golden"
}

step_stack() {
    # Each ELF's bound, with the depths its run measured (a missing log
    # leaves that ELF's bounds unchecked against a measurement, not
    # unbounded).
    local m=()
    bound() {
        local elf=$1; shift
        m=()
        for l in "$@"; do [ -s "$logs/$l" ] && m+=(--measured "$logs/$l"); done
        echo "--- $elf"
        python3 stack-bound.py "$elf" "${m[@]}" --json "$logs/$(echo "$elf" | tr / _).json"
    }
    bound "$elf/golden" m4-golden.log m7-golden.log
    bound "$elf/playback" m4-playback.log
    bound "$elf55/golden" m55-golden.log
    [ -e "$elf33/golden" ] && bound "$elf33/golden" m33-golden.log
    [ -e "$elf33/playback" ] && bound "$elf33/playback"
    # The link-checked firmware (no log, no panic path) has no indirect
    # call left, so its whole program, from the reset handler, is bounded.
    echo "--- $elf/nopanic, whole program"
    python3 stack-bound.py "$elf/nopanic" --entry Reset --json "$logs/nopanic-reset.json"
    return 0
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

# GUIDE.md's snippets, run: the four ways of stepping a retargeting agree.
step_guide() { ./qemu.sh mps2-an386 cortex-m4 "$elf/guide"; }

# UNALIGN_TRP: clear, an odd-address blob gives the host's digest; set,
# loading the blob faults (the HardFault exit, 3), as GUIDE.md says.
step_unaligned() {
    local rc=0
    ./qemu.sh mps2-an386 cortex-m4 "$elf/unaligned" || rc=$?
    if [ "$rc" -ne 3 ]; then
        echo "unaligned: expected the HardFault exit (3) once UNALIGN_TRP is set, got $rc" >&2
        return 1
    fi
    echo "unaligned: odd-address blob ok with UNALIGN_TRP clear; with it set the load faults, as documented"
}

# The link-checked build also runs: same digests, with the panic-free handler.
step_nopanic() { ./qemu.sh mps2-an386 cortex-m4 "$elf/nopanic"; }

step_negative() {
    # One flipped digest bit: the firmware must exit 1, with one mismatch.
    # No rebuild: a copy of the `golden` ELF of the `build` step with a
    # cmu25-small cases file of one case per task (the last case's digest,
    # its last byte, one bit flipped) written over the start of the embedded
    # one; the reader stops after the count in its header, so these 3 cases
    # run, then cmu25-paper's.
    local d=target/golden-tampered tampered=target/golden-tampered.elf rc=0
    mkdir -p "$d"
    ../target/release/examples/golden_cases ../fixtures/cmu25-small golden/cmu25-small.postcard "$d/cmu25-small.cases" 1
    python3 - "$elf/golden" golden/cmu25-small.cases "$d/cmu25-small.cases" "$tampered" <<'PY'
import sys
elf, full, short, out = sys.argv[1:]
b = bytearray(open(elf, "rb").read())
full = open(full, "rb").read()
short = bytearray(open(short, "rb").read())
at = b.find(full)
if at < 0 or b.find(full, at + 1) >= 0:
    sys.exit(f"negative control: {elf} does not hold golden/cmu25-small.cases exactly once (run the build step)")
if len(short) > len(full):
    sys.exit("negative control: the short cases file is longer than the embedded one")
short[-1] ^= 0x01   # the last byte of the last case's digest
b[at:at + len(short)] = short
open(out, "wb").write(b)
PY
    ./qemu.sh mps2-an386 cortex-m4 "$tampered" | tee "$logs/negative.log" || rc=$?
    if [ "$rc" -ne 1 ]; then
        echo "negative control: expected exit 1 for a wrong digest, got $rc" >&2
        return 1
    fi
    if command -v defmt-print >/dev/null 2>&1 && [ "$(grep -c MISMATCH "$logs/negative.log")" -ne 1 ]; then
        echo "negative control: expected exactly one MISMATCH in the log" >&2
        return 1
    fi
    echo "negative control: a wrong digest fails the firmware (exit 1), as it must"
}

step_size() {
    echo "flash = text + data, static RAM = data + bss (the workspace is in bss):"
    arm-none-eabi-size "$elf/golden" "$elf/paced" "$elf55/golden" 2>/dev/null || arm-none-eabi-size "$elf/golden" "$elf/paced"
}

# Runs the steps of a lane (`a,b,...`) in order, each timed.
run_lane() {
    local s start
    for s in ${1//,/ }; do
        echo "=== firmware/run.sh: $s ==="
        start=$(date +%s)
        "step_$s"
        echo "=== firmware/run.sh: $s ok ($(( $(date +%s) - start )) s) ==="
    done
}

# Runs the lanes of `a,b+c,d` at the same time, each in a subshell whose
# output goes to a file, shown in order once all have ended; fails if one
# failed (after showing every lane).
run_group() {
    local group=$1 lanes i rc failed=0 start pids=()
    IFS=+ read -r -a lanes <<<"$group"
    start=$(date +%s)
    echo "=== firmware/run.sh: ${lanes[*]} at the same time (the output of each when all have ended) ==="
    for i in "${!lanes[@]}"; do
        (run_lane "${lanes[$i]}") >"$logs/lane-$i.out" 2>&1 &
        pids+=($!)
    done
    for i in "${!lanes[@]}"; do
        rc=0
        wait "${pids[$i]}" || rc=$?
        echo "--- lane ${lanes[$i]} (exit $rc):"
        cat "$logs/lane-$i.out"
        [ "$rc" -eq 0 ] || failed=1
    done
    [ "$failed" -eq 0 ] || { echo "=== firmware/run.sh: $group FAILED ===" >&2; return 1; }
    echo "=== firmware/run.sh: $group ok ($(( $(date +%s) - start )) s) ==="
}

# What can overlap: the export of cmu25-paper with the r9 build (cmu25-small
# only); the M33 build (its own target folder) with `build`; the M55 build
# and runs with the QEMU runs of the M4/M7 ELFs. QEMU and the final (fat LTO)
# link of each cross build use one core each.
default_steps=(prepare_small prepare_paper+r9 build+m33
    m55+negative,kernels,m4,m7,playback,guide,unaligned,paced stack size)
steps=("$@")
[ ${#steps[@]} -eq 0 ] && steps=("${default_steps[@]}")
jobs=${INTERAUG_FW_JOBS:-$(nproc 2>/dev/null || echo 1)}
for s in "${steps[@]}"; do
    if [[ "$s" == *+* ]] && [ "$jobs" -gt 1 ]; then
        run_group "$s"
    else
        run_lane "${s//+/,}"
    fi
done
