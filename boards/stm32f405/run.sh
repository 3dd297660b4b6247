#!/usr/bin/env bash
# The STM32F405 firmware on QEMU's netduinoplus2 (README.md in this folder).
#
# usage: boards/stm32f405/run.sh [step...]
# steps (default: all, in this order):
#   lint      cargo fmt --check of the three crates; clippy -D warnings and the unit tests of common/ and host/
#   prepare   host: export cmu25-small and write its golden cases into golden/
#   build     the no-panic link check (and its canary, which must fail to link), the crystal + PLL
#             variant, the firmware that runs, and the host checker
#   rcc       the crystal + PLL variant must hang in the HAL's clock set-up on QEMU (no RCC model)
#   qemu      run the firmware on netduinoplus2 (-icount shift=6,sleep=off), USART1 into
#             target/uart.bin; QEMU's exit status must be 0
#   check     the host checker: every frame and digest in target/uart.bin against the host runtime
#   negative  the checker's self-test: corrupted copies of the stream must each fail
#   size      arm-none-eabi-size of the ELF
# Needs what firmware/run.sh needs (../../../shared/TOOLCHAIN.md): Debian's
# rustc-web rust-web-src cargo-web, qemu-system-arm, binutils-arm-none-eabi.
set -euo pipefail
cd "$(dirname "$0")"
export CARGO_TERM_COLOR=never
if [ -n "${INTERAUG_FW_CARGO:-}" ]; then
    read -r -a fw_cargo <<<"$INTERAUG_FW_CARGO"
else
    fw_cargo=(env RUSTC=/usr/bin/rustc RUSTC_BOOTSTRAP=1 /usr/bin/cargo -Zbuild-std=core)
fi
host_cargo=$(command -v cargo || echo "$HOME/.cargo/bin/cargo")
elf=firmware/target/thumbv7em-none-eabihf/release/interaug-stm32f405
checker=host/target/release/interaug-stm32-check
uart=target/uart.bin
limit=${INTERAUG_QEMU_TIMEOUT:-1200}

step_lint() {
    local d
    for d in common firmware host; do (cd "$d" && "$host_cargo" fmt -- --check); done
    # The host side's crates (the firmware's own code is checked by its no-panic link).
    (cd common && "$host_cargo" clippy --all-targets --release -- -D warnings)
    (cd host && "$host_cargo" clippy --all-targets --release -- -D warnings)
    (cd common && "$host_cargo" test --release)
    (cd host && "$host_cargo" test --release)
}

step_prepare() {
    (cd ../.. && "$host_cargo" build --release -p interaug-exporter --bin interaug --example golden_cases)
    mkdir -p golden
    ../../target/release/interaug export ../../fixtures/cmu25-small -o golden/cmu25-small.postcard | tail -1
    ../../target/release/examples/golden_cases ../../fixtures/cmu25-small golden/cmu25-small.postcard golden/cmu25-small.cases
}

step_build() {
    mkdir -p target
    # The no-panic link check must be able to fail: one deliberate
    # out-of-bounds index must break the link.
    if (cd firmware && "${fw_cargo[@]}" build --release --features semihosting,link-check-canary) >target/canary.log 2>&1; then
        echo "no-panic link check: the canary build linked, so the check cannot see panic paths" >&2
        return 1
    fi
    if ! grep -q interaug_panic_path_is_reachable target/canary.log; then
        echo "no-panic link check: the canary build failed for another reason:" >&2
        tail -20 target/canary.log >&2
        return 1
    fi
    echo "no-panic link check: the canary (one out-of-bounds index) fails to link, as it must"
    # The clock tree of a real board (crystal + PLL), for the rcc step.
    (cd firmware && "${fw_cargo[@]}" build --release --features semihosting,pll)
    cp "$elf" target/pll.elf
    # The no-panic link check: links only if no panic path remains (the HAL's
    # reset clocks instead of Rcc::freeze, whose PLL search keeps panics; README.md).
    (cd firmware && "${fw_cargo[@]}" build --release --features semihosting,link-check)
    cp "$elf" target/nopanic.elf
    echo "no-panic link check: target/nopanic.elf linked: runtime, HAL GPIO/USART/TIM2, postcard and COBS have no reachable panic"
    # The firmware that runs (Rcc::freeze(Config::hsi())).
    (cd firmware && "${fw_cargo[@]}" build --release --features semihosting)
    (cd host && "$host_cargo" build --release)
}

# QEMU 7.2's netduinoplus2 has no RCC model (reads give 0): the PLL build
# sets HSEON and then polls RCC_CR for HSERDY forever, so it must time out
# before sending anything, with RCC_CR reads (-d unimp) after the HSEON write.
step_rcc() {
    local out=target/pll-uart.bin log=target/pll-unimp.log rc=0
    rm -f "$out" "$log"
    timeout 3 qemu-system-arm -machine netduinoplus2 -nographic -monitor none \
        -serial "file:$out" -semihosting-config enable=on,target=native \
        -d unimp -D "$log" -kernel target/pll.elf || rc=$?
    local bytes; bytes=$(stat -c %s "$out" 2>/dev/null || echo 0)
    if [ "$rc" -ne 124 ] || [ "$bytes" -ne 0 ]; then
        echo "rcc: the PLL build exited $rc with $bytes USART bytes; expected a hang (124) before any output" >&2
        return 1
    fi
    # The HSEON write (RCC_CR = 0x0001_0000), then nothing but reads of RCC_CR.
    local hseon polls other
    hseon=$(grep -n 'RCC: unimplemented device write (size 4, offset 0x000, value 0x00010000)' "$log" | head -1 | cut -d: -f1)
    [ -n "$hseon" ] || { echo "rcc: no HSEON write to RCC_CR in $log" >&2; return 1; }
    polls=$(tail -n +"$((hseon + 1))" "$log" | grep -c 'RCC: unimplemented device read  (size 4, offset 0x000)' || true)
    other=$(tail -n +"$((hseon + 1))" "$log" | grep -vc 'RCC: unimplemented device read  (size 4, offset 0x000)' || true)
    rm -f "$log"
    if [ "$polls" -lt 1000 ] || [ "$other" -ne 0 ]; then
        echo "rcc: after HSEON, $polls reads of RCC_CR and $other other accesses; expected only RCC_CR polling" >&2
        return 1
    fi
    echo "rcc: the crystal + PLL build sets HSEON, then polls RCC_CR for HSERDY ($polls reads in 3 s) and never gets further, as expected on QEMU 7.2"
}

step_qemu() {
    mkdir -p target
    rm -f "$uart"
    local rc=0 start; start=$(date +%s)
    timeout "$limit" qemu-system-arm -machine netduinoplus2 -nographic -monitor none \
        -serial "file:$uart" -semihosting-config enable=on,target=native \
        -icount shift=6,sleep=off -kernel "$elf" || rc=$?
    echo "qemu: exit $rc after $(( $(date +%s) - start )) s, $(stat -c %s "$uart" 2>/dev/null || echo 0) bytes on USART1"
    case $rc in
        0) ;;
        124) echo "qemu: timed out after $limit s" >&2; return 1 ;;
        *) echo "qemu: the firmware exited $rc (1 mismatch, 2 input or peripheral refused, 3 HardFault, 101 panic)" >&2; return 1 ;;
    esac
}

step_check() { "$checker" golden/cmu25-small.postcard golden/cmu25-small.cases "$uart"; }
step_negative() { "$checker" golden/cmu25-small.postcard golden/cmu25-small.cases "$uart" --self-test; }
step_size() { arm-none-eabi-size -A "$elf" | grep -E '^(\.vector_table|\.text|\.rodata|\.data|\.bss|\.uninit|Total)' ; arm-none-eabi-size "$elf"; }

steps=("$@")
[ ${#steps[@]} -eq 0 ] && steps=(lint prepare build rcc qemu check negative size)
for s in "${steps[@]}"; do
    echo "=== boards/stm32f405/run.sh: $s ==="
    start=$(date +%s)
    "step_$s"
    echo "=== boards/stm32f405/run.sh: $s ok ($(( $(date +%s) - start )) s) ==="
done
