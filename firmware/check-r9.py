#!/usr/bin/env python3
"""Fails if any instruction of an ELF names r9.

usage: check-r9.py ELF

For a build with `-C target-feature=+reserve-r9` (run.sh step `r9`): LLVM
then never allocates r9, so an instruction that names it (a read, a write,
or a save in a prologue because something clobbers it) can only come from
inline assembly that uses r9 by name, as the fused Cortex-M4/M7 blocks of
runtime/src/kernels/cortex_m/asm.rs do. The runtime's build script leaves
those kernels out of such a build (`cfg(interaug_no_arm_asm)`); this check
shows that it did. Exit 0 when no instruction names r9, 1 otherwise.
"""

import re
import subprocess
import sys


def main(elf):
    attrs = subprocess.run(["arm-none-eabi-readelf", "-A", elf], check=True,
                           capture_output=True, text=True).stdout
    m = re.search(r"Tag_CPU_arch: (\S+)", attrs)
    arch = {"v7E-M": ["-m", "armv7e-m"], "v8-M.mainline": ["-m", "armv8-m.main"],
            "v8.1-M.mainline": ["-m", "armv8.1-m.main"]}.get(m.group(1) if m else "", [])
    out = subprocess.run(
        ["arm-none-eabi-objdump", "-d", "--no-show-raw-insn", *arch, elf],
        check=True, capture_output=True, text=True,
    ).stdout
    if "<UNDEFINED>" in out:
        print(f"{elf}: objdump cannot decode some instructions; cannot check r9")
        return 1
    func, hits, insns = "?", [], 0
    for line in out.splitlines():
        m = re.match(r"^[0-9a-f]+ <(.+)>:$", line)
        if m:
            func = m.group(1)
            continue
        m = re.match(r"^\s*([0-9a-f]+):\s+(\S+)\s*(.*)$", line)
        if not m:
            continue
        insns += 1
        # Operands only: not the <symbol+offset> of a branch, not comments.
        ops = re.sub(r"<[^>]*>", "", m.group(3)).split("@")[0].split(";")[0]
        if re.search(r"\b(r9|sb)\b", ops):
            hits.append(f"{func}: {m.group(1)}: {m.group(2)} {ops.strip()}")
    for h in hits[:20]:
        print(h)
    if hits:
        print(f"{elf}: {len(hits)} of {insns} instructions name r9")
        return 1
    print(f"{elf}: none of {insns} instructions names r9")
    return 0


if __name__ == "__main__":
    if len(sys.argv) != 2:
        print(__doc__.split("\n\n")[1], file=sys.stderr)
        sys.exit(2)
    sys.exit(main(sys.argv[1]))
