#!/bin/bash
# Every cm_start..cm_stop window of a Cortex-M ELF under qemu-system-arm 7.2,
# written one count per line to $out (see insn_windows.c); semihosting output
# (the firmware's labels) goes to stdout.
# usage: bench/insn-windows/count.sh <elf> <out> [machine] [cpu]
set -euo pipefail
elf=$1; out=$2; machine=${3:-mps2-an386}; cpu=${4:-cortex-m4}
here=$(dirname "$(readlink -f "$0")")
hdr="$here/../../../shared/tools/qemu-insn-count"
so="${INSN_WINDOWS_SO:-/tmp/insn-windows/libinsnwindows.so}"
if [ ! -f "$so" ] || [ "$here/insn_windows.c" -nt "$so" ]; then
  mkdir -p "$(dirname "$so")"
  gcc -O2 -shared -fPIC -fvisibility=hidden -I"$hdr" -o "$so" "$here/insn_windows.c"
fi
sa=$(arm-none-eabi-nm "$elf" | awk '$3=="cm_start"{print "0x"$1}')
sb=$(arm-none-eabi-nm "$elf" | awk '$3=="cm_stop"{print "0x"$1}')
exec qemu-system-arm -machine "$machine" -cpu "$cpu" -nographic -monitor none -serial none \
  -semihosting-config enable=on,target=native -kernel "$elf" \
  -d plugin -plugin "$so,start=${sa:-0x1},stop=${sb:-0x1},out=$out"
