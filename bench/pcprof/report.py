"""Maps per-address instruction counts (pc_count.c) to functions and to the
hottest straight runs of instructions (usually loop bodies) of an ELF.

usage: python3 bench/pcprof/report.py <elf> <pcs.txt> [runs]
(PCPROF_OBJDUMP_ARCH, e.g. armv8.1-m.main, is passed to objdump as -m so that
it decodes MVE; profile.sh sets it for the Cortex-M55.)"""
import os
import bisect
import collections
import re
import subprocess
import sys

elf, pcs = sys.argv[1], sys.argv[2]
top = int(sys.argv[3]) if len(sys.argv) > 3 else 20
counts = {}
for line in open(pcs):
    a, c = line.split()
    counts[int(a, 16)] = int(c)
nm = subprocess.run(["arm-none-eabi-nm", "-n", "-C", elf], capture_output=True, text=True).stdout
syms = []
for line in nm.splitlines():
    p = line.split(maxsplit=2)
    if len(p) == 3 and p[1] in "tT":
        syms.append((int(p[0], 16), p[2]))
syms.sort()
starts = [a for a, _ in syms]


def function(addr):
    i = bisect.bisect_right(starts, addr) - 1
    return syms[i][1] if i >= 0 else "?"


total = sum(counts.values())
by_fn = collections.Counter()
for a, c in counts.items():
    by_fn[function(a)] += c
print(f"total {total}")
print("by function:")
for name, c in by_fn.most_common(top):
    print(f"  {100 * c / total:5.1f} %  {c:>14}  {name[:100]}")
arch = os.environ.get("PCPROF_OBJDUMP_ARCH")
dis = subprocess.run(["arm-none-eabi-objdump", "-d", "--no-show-raw-insn", *(["-m", arch] if arch else []), elf],
                     capture_output=True, text=True).stdout
runs, cur = [], None
for line in dis.splitlines():
    m = re.match(r"^\s*([0-9a-f]+):\s+(.*)", line)
    if not m:
        continue
    a = int(m.group(1), 16)
    c = counts.get(a, 0)
    if cur and c == cur[0] and c:
        cur[2] += 1
        continue
    if cur:
        runs.append(cur)
    cur = [c, a, 1, m.group(2).strip()] if c else None
if cur:
    runs.append(cur)
runs.sort(key=lambda r: -r[0] * r[2])
print("hottest runs (executions x instructions, first address, first instruction, function):")
for c, a, n, insn in runs[:top]:
    print(f"  {100 * c * n / total:5.1f} %  {c:>11} x {n:>3}  {a:x}  {insn[:40]:40}  {function(a)[:60]}")
