#!/usr/bin/env bash
# Runs a firmware ELF on a QEMU board, decoding its defmt log.
# usage: qemu.sh <machine> <cpu> <elf>   (cargo's runner passes the ELF last)
# Exit status: the firmware's (0 ok, 1 mismatch, 2 rejected input, 3 HardFault,
# 101 panic), or 124 when it runs longer than $INTERAUG_QEMU_TIMEOUT (default 600 s).
set -uo pipefail
machine=$1; cpu=$2; elf=$3
limit=${INTERAUG_QEMU_TIMEOUT:-600}
decode() {
    if command -v defmt-print >/dev/null 2>&1; then defmt-print -e "$elf"; else cat >/dev/null; echo "(defmt-print not installed: log not decoded)"; fi
}
timeout "$limit" qemu-system-arm -machine "$machine" -cpu "$cpu" -nographic -monitor none \
    -serial "${INTERAUG_QEMU_SERIAL:-none}" \
    -semihosting-config enable=on,target=native -kernel "$elf" | decode
exit "${PIPESTATUS[0]}"
