#!/usr/bin/env python3
"""Worst-case stack bound of the firmware's entry points, from the ELF.

usage: stack-bound.py ELF [--measured LOG]... [--json OUT] [--entry NAME]...

`--entry NAME` bounds the functions whose demangled name is NAME (or
NAME::<generic arguments>) instead of this firmware's entry points, e.g.
`--entry my_firmware::motion_tick` for your own ELF.

Method (firmware/README.md, "Stack bound"):

1. Disassemble the ELF (`arm-none-eabi-objdump -d`). Every function is a
   symbol of the listing; instructions run from its label to the next.
   The architecture is the ELF's (`Tag_CPU_arch`), so that Armv8.1-M and
   MVE instructions decode; one that does not decode is an error.
2. Frame of a function: the sum of **every** stack decrement in its body,
   wherever it is: `push`/`stmdb sp!` (4 bytes a register), `vpush`/
   `vstmdb sp!` (4 per `s`, 8 per `d` register), `sub sp, #n`, and stores
   with a pre-decrement of `sp` (`str r, [sp, #-n]!`). So the prologue and
   every `push` of an inline assembly block are counted, and a block
   inlined several times is counted every time (an over-count, never an
   under-count). Increments (`pop`, `add sp`) are never subtracted. A
   stack realignment (`mov rX, sp; bfc rX, #0, #k; mov sp, rX`) counts
   2^k - 4 bytes (LLVM's .stack_sizes leaves it out); a `mov sp, rX` with
   rX from `r7` (an epilogue) counts 0. An instruction that lowers `sp`
   by a register amount (a variable-length frame), or writes `sp` in any
   form not listed, is an error.
3. Cross-check with LLVM: where the ELF holds a `.stack_sizes` section
   (`-Z emit-stack-sizes`, which `run.sh` passes), each function's frame of
   step 2 must be at least LLVM's; a smaller one means a decrement this
   script did not recognise, and is an error.
4. Call graph: `bl`/`blx <label>` are calls; a `b`/`b.w`/`cbz`/`cbnz`
   whose target lies in another function is a tail call, counted like a
   call (its frame on top of the caller's, again an over-count). An
   indirect branch (`blx rN`, `bx rN` other than `bx lr`, `mov pc`, a load
   of `pc` that is not a return) reachable from an entry point is an
   error, and so is recursion: no entry point may reach either, so each
   bound is a plain maximum over a finite graph.
5. Bound of an entry point: its frame plus the largest bound of its
   callees, recursively (the deepest path is printed).

The entry points are `interaug_firmware::entry`'s functions (one
out-of-line function per runtime call; generic ones may have several
instances, the largest is taken). With `--measured LOG` (the decoded defmt
log of a run, lines `stack measured: <name> <bytes>`), every measured depth
must be at most the entry point's bound; a larger one fails, which is the
test that the method can fail.

The bound covers the entry point's own code with the firmware's sink
(`Digest`); it does not cover interrupt handlers that preempt it (add
their depth and the exception frame, 32 bytes, or 104 with the FP context).
Exit 0 when every bound is found and holds, 1 otherwise.
"""

import bisect
import json
import os
import re
import subprocess
import sys
import tempfile

ENTRY = "interaug_firmware::entry::"
ENTRIES = [
    "from_blob",
    "generate",
    "retarget",
    "adapt",
    "poll_start",
    "poll_start_adapt",
    "poll_next",
    "poll_next_adapt",
]

INSN = re.compile(r"^\s*([0-9a-f]+):\s+([a-z][a-z0-9.]*)\s*(.*)$")
LABEL = re.compile(r"^([0-9a-f]+) <(.+)>:$")
TARGET = re.compile(r"^([0-9a-f]+) <([^>+]+)(\+0x[0-9a-f]+)?>")
COND = "(eq|ne|cs|hs|cc|lo|mi|pl|vs|vc|hi|ls|ge|lt|gt|le|al)?"
BRANCH = re.compile(r"^(b|bl|blx)" + COND + r"(\.w|\.n)?$")
CB = re.compile(r"^cbn?z$")


def reg_count(reglist):
    """(4-byte words) in a register list such as `{r4, r5, r7, lr}` or `{d8-d15}`."""
    words = 0
    for part in reglist.strip("{} ").split(","):
        part = part.strip()
        if not part:
            continue
        m = re.fullmatch(r"([a-z]+)(\d+)-([a-z]+)(\d+)", part)
        if m:
            n = int(m.group(4)) - int(m.group(2)) + 1
            kind = m.group(1)
        else:
            n = 1
            kind = re.match(r"[a-z]+", part).group(0)
        words += n * (2 if kind == "d" else 1)
    return 4 * words


def decrement(mn, ops):
    """Bytes `sp` is lowered by this instruction: an int, 0, or None for a
    write of `sp` this script does not bound."""
    base = mn.split(".")[0]
    o = ops.replace(" ", "")
    if base in ("push", "vpush"):
        return reg_count(ops[ops.index("{"):ops.index("}") + 1])
    if base in ("stmdb", "stmfd", "vstmdb") and o.startswith("sp!,"):
        return reg_count(ops[ops.index("{"):ops.index("}") + 1])
    m = re.fullmatch(r"(?:sp,)?sp,#(\d+)", o)
    if base in ("sub", "subw", "subs") and m:
        return int(m.group(1))
    if base in ("add", "addw") and re.fullmatch(r"(?:sp,)?sp,#-(\d+)", o):
        return int(re.fullmatch(r"(?:sp,)?sp,#-(\d+)", o).group(1))
    # A pre-decrement of sp with writeback: str rN, [sp, #-n]!
    m = re.search(r"\[sp,#-(\d+)\]!", o)
    if m:
        return int(m.group(1))
    if base.startswith(("st", "vst")):
        # A store through sp (outgoing arguments): sp itself changes only
        # with writeback, and the decrementing forms were taken above.
        return None if "sp!" in o else 0
    dest = o.split(",")[0]
    writes_sp = dest == "sp" and base not in ("cmp", "cmn", "tst", "teq")
    if writes_sp:
        if base in ("add", "addw", "adds") and re.fullmatch(r"(?:sp,)?sp,#\d+", o):
            return 0  # an increment
        if base == "sub" and re.fullmatch(r"sp,r7,#\d+", o):
            return 0  # the same, below r7's saved registers
        return None
    if base in ("ldr", "ldmia", "ldm", "pop", "vpop", "vldmia") and "sp!" in o:
        return 0  # post-increment loads (pops)
    return 0


ARCH = {"v7E-M": "armv7e-m", "v8-M.mainline": "armv8-m.main", "v8.1-M.mainline": "armv8.1-m.main"}


def objdump(elf):
    """The disassembly, for the architecture the ELF's build attributes
    name: without it binutils decodes no Armv8.1-M instruction (CSEL, the
    MVE set) and prints them as <UNDEFINED>."""
    attrs = subprocess.run(["arm-none-eabi-readelf", "-A", elf], check=True,
                           capture_output=True, text=True).stdout
    m = re.search(r"Tag_CPU_arch: (\S+)", attrs)
    arch = ["-m", ARCH[m.group(1)]] if m and m.group(1) in ARCH else []
    return subprocess.run(
        ["arm-none-eabi-objdump", "-d", "--no-show-raw-insn", *arch, elf],
        check=True, capture_output=True, text=True,
    ).stdout


def disassemble(elf):
    out = objdump(elf)
    funcs = {}  # start -> name
    body = {}  # start -> [(addr, mnemonic, operands)]
    cur = None
    for line in out.splitlines():
        m = LABEL.match(line)
        if m:
            cur = int(m.group(1), 16)
            funcs[cur] = m.group(2)
            body[cur] = []
            continue
        if cur is not None and "<UNDEFINED>" in line:
            a = re.match(r"^\s*([0-9a-f]+):", line)
            body[cur].append((int(a.group(1), 16) if a else 0, "undefined", "UNDEFINED"))
            continue
        m = INSN.match(line)
        if m and cur is not None:
            ops = m.group(3).split("@")[0].split(";")[0].strip()
            body[cur].append((int(m.group(1), 16), m.group(2), ops))
    return funcs, body


def demangle(names):
    try:
        out = subprocess.run(
            ["arm-none-eabi-c++filt"], input="\n".join(names), check=True,
            capture_output=True, text=True,
        ).stdout.splitlines()
        if len(out) == len(names):
            # v0 names carry each crate's disambiguator: interaug_firmware[1a2b..]
            return {n: re.sub(r"\[[0-9a-f]+\]", "", d) for n, d in zip(names, out)}
    except (OSError, subprocess.CalledProcessError):
        pass
    return {n: n for n in names}


def stack_sizes(elf):
    """{function address: bytes} of LLVM's .stack_sizes, or None."""
    with tempfile.TemporaryDirectory() as d:
        dump = os.path.join(d, "stack_sizes")
        r = subprocess.run(
            ["arm-none-eabi-objcopy", "--dump-section", f".stack_sizes={dump}", elf, os.path.join(d, "elf")],
            capture_output=True,
        )
        if r.returncode != 0 or not os.path.exists(dump):
            return None
        with open(dump, "rb") as f:
            raw = f.read()
    if not raw:
        return None
    sizes, i = {}, 0
    while i + 4 <= len(raw):
        addr = int.from_bytes(raw[i:i + 4], "little")
        i += 4
        val, shift = 0, 0
        while True:  # ULEB128
            b = raw[i]
            i += 1
            val |= (b & 0x7F) << shift
            shift += 7
            if b < 0x80:
                break
        sizes[addr & ~1] = val
    return sizes


def analyse(elf):
    funcs, body = disassemble(elf)
    starts = sorted(funcs)
    names = demangle(list(funcs.values()))
    frame, calls, indirect, unknown = {}, {}, {}, {}
    for s in starts:
        total = 0
        cs, ind, unk = set(), [], []
        end = starts[bisect.bisect_right(starts, s)] if bisect.bisect_right(starts, s) < len(starts) else None
        regdef = {}  # what each register last held: "sp", ("aligned", k), "fp", or other
        for addr, mn, ops in body[s]:
            if "UNDEFINED" in ops or mn == "undefined":
                unk.append(f"{addr:x}: an instruction objdump cannot decode")
                continue
            o = ops.replace(" ", "")
            m = re.fullmatch(r"sp,(r\d+|ip|fp|sl|sb)", o)
            if mn.split(".")[0] == "mov" and m:
                held = regdef.get(m.group(1))
                if isinstance(held, tuple):
                    # Stack realignment (`mov rX, sp; bfc rX, #0, #k; mov
                    # sp, rX`, for over-aligned locals): sp drops by up to
                    # 2^k - 4 bytes (it is at least 4-byte aligned), which
                    # LLVM's .stack_sizes leaves out.
                    total += (1 << held[1]) - 4
                elif held != "fp":
                    unk.append(f"{addr:x}: {mn} {ops} (sp from a register not derived from r7)")
                continue
            branch = BRANCH.match(mn) or CB.match(mn) or mn.startswith(("bx", "le", "wls", "dls"))
            writes = not branch and not mn.startswith(("st", "vst", "cmp", "cmn", "tst", "teq", "push"))
            dest = o.split(",")[0]
            if writes and re.fullmatch(r"r\d+|ip|fp|sl|sb|lr", dest):
                base = mn.split(".")[0]
                if base == "mov" and o == dest + ",sp":
                    regdef[dest] = "sp"
                elif base == "bfc" and regdef.get(dest) == "sp" and re.fullmatch(re.escape(dest) + r",#0,#\d+", o):
                    regdef[dest] = ("aligned", int(o.split("#")[-1]))
                elif base in ("sub", "add", "subw", "addw") and re.fullmatch(re.escape(dest) + r",r7,#\d+", o):
                    regdef[dest] = "fp"
                else:
                    regdef[dest] = None
            if writes:
                # Second destinations (LDRD, long multiplies) and register
                # lists (LDM, POP): whatever they held is gone.
                if mn.startswith(("ldrd", "ldrexd", "umull", "smull", "umlal", "smlal", "smlald", "smlsld", "lsll", "lsrl", "asrl")):
                    regdef[o.split(",")[1] if "," in o else ""] = None
                for r in re.findall(r"\b(r\d+|ip|fp|sl|sb|lr)\b", ops[ops.find("{"):ops.find("}")] if "{" in ops else ""):
                    regdef[r] = None
            d = decrement(mn, ops)
            if d is None:
                unk.append(f"{addr:x}: {mn} {ops}")
            else:
                total += d
            base = mn
            if BRANCH.match(base) or CB.match(base):
                tgt = ops.split(",")[-1].strip()
                m = TARGET.match(tgt)
                if m:
                    t = int(m.group(1), 16)
                    inside = t >= s and (end is None or t < end)
                    if not inside:
                        k = bisect.bisect_right(starts, t) - 1
                        if k >= 0:
                            cs.add(starts[k])
                elif re.fullmatch(r"(r\d+|ip|lr|sb|sl|fp)", tgt):
                    ind.append(f"{addr:x}: {mn} {ops}")
            elif mn.startswith("bx") and ops != "lr":
                ind.append(f"{addr:x}: {mn} {ops}")
            elif re.match(r"^(mov|ldr)", mn) and ops.replace(" ", "").startswith("pc,"):
                o = ops.replace(" ", "")
                if not re.fullmatch(r"pc,\[sp\],#\d+", o):
                    ind.append(f"{addr:x}: {mn} {ops}")
        frame[s], calls[s], indirect[s], unknown[s] = total, cs, ind, unk
    return funcs, names, frame, calls, indirect, unknown


def bound(s, frame, calls, memo, stack):
    """(bound, path) of function s; raises on recursion."""
    if s in memo:
        return memo[s]
    if s in stack:
        raise RecursionError(s)
    stack.add(s)
    best, path = 0, []
    for c in sorted(calls[s]):
        b, p = bound(c, frame, calls, memo, stack)
        if b > best:
            best, path = b, p
    stack.discard(s)
    memo[s] = (frame[s] + best, [s] + path)
    return memo[s]


def reachable(s, calls):
    seen, todo = set(), [s]
    while todo:
        f = todo.pop()
        if f in seen:
            continue
        seen.add(f)
        todo.extend(calls[f])
    return seen


def main(argv):
    args = argv[1:]
    measured_logs, json_out, elfs, entries = [], None, [], []
    while args:
        a = args.pop(0)
        if a == "--measured":
            measured_logs.append(args.pop(0))
        elif a == "--json":
            json_out = args.pop(0)
        elif a == "--entry":
            entries.append(args.pop(0))
        else:
            elfs.append(a)
    if len(elfs) != 1:
        print(__doc__.split("\n\n")[1], file=sys.stderr)
        return 2
    elf = elfs[0]
    measured = {}
    for log in measured_logs:
        for line in open(log, errors="replace"):
            m = re.search(r"stack measured: (\w+) (\d+)", line)
            if m:
                measured[m.group(1)] = max(measured.get(m.group(1), 0), int(m.group(2)))

    funcs, names, frame, calls, indirect, unknown = analyse(elf)
    ok = True
    llvm = stack_sizes(elf)
    if llvm is None:
        print(f"{elf}: no .stack_sizes section: frames not cross-checked against LLVM")
    else:
        checked = 0
        for addr, size in llvm.items():
            if addr in frame:
                checked += 1
                if frame[addr] < size:
                    ok = False
                    print(f"ERROR: {names[funcs[addr]]}: {frame[addr]} bytes of decrements found, LLVM's frame is {size}")
        print(f"{elf}: {checked} frames cross-checked against LLVM's .stack_sizes")

    rows = []
    for e in entries or ENTRIES:
        full = e if entries else ENTRY + e
        inst = [s for s in funcs if re.match(re.escape(full) + r"(::<.*>)?$", names[funcs[s]])]
        if not inst:
            continue
        best = None
        for s in inst:
            reach = reachable(s, calls)
            for f in sorted(reach):
                for i in indirect[f]:
                    ok = False
                    print(f"ERROR: {e}: unresolved indirect branch in {names[funcs[f]]}: {i}")
                for u in unknown[f]:
                    ok = False
                    print(f"ERROR: {e}: a write of sp this script cannot bound in {names[funcs[f]]}: {u}")
            try:
                b, path = bound(s, frame, calls, {}, set())
            except RecursionError as r:
                ok = False
                print(f"ERROR: {e}: recursion through {names[funcs[r.args[0]]]}")
                continue
            if best is None or b > best[0]:
                best = (b, path, len(reach))
        if best is None:
            continue
        b, path, nreach = best
        m = measured.get(e)
        verdict = ""
        if m is not None:
            if m > b:
                ok = False
                verdict = "FAIL: measured above the bound"
            else:
                verdict = "ok"
        rows.append({
            "entry": e, "bound": b, "measured": m, "functions": nreach,
            "path": [(names[funcs[f]], frame[f]) for f in path],
        })
        print(f"{e:18} bound {b:6} bytes  measured {m if m is not None else '-':>6}  {verdict}")
        for name, fr in rows[-1]["path"]:
            short = re.sub(r"::h[0-9a-f]{16}$", "", name)
            print(f"    {fr:6}  {short[:150]}")
    for e in measured:
        if e not in [r["entry"] for r in rows]:
            ok = False
            print(f"ERROR: {e} was measured but has no symbol in {elf}")
    if not rows:
        ok = False
        print(f"ERROR: no entry point found in {elf}")
    if json_out:
        with open(json_out, "w") as f:
            json.dump({"elf": elf, "ok": ok, "entries": rows}, f, indent=1)
    print("stack bound: " + ("every bound found and above its measurement" if ok else "FAILED"))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv))
