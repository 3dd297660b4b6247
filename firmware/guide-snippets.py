#!/usr/bin/env python3
"""Checks that docs/GUIDE.md's firmware snippets are code that compiles.

usage: guide-snippets.py [--write] [GUIDE.md] [guide.rs]

`--write` copies each region of guide.rs into its block of the guide
(after editing the code), instead of checking.

Every ```rust block of the guide's "On a microcontroller" section must be
preceded by a line `<!-- snippet: NAME -->` and equal, line for line (after
removing the common indentation and trailing blanks), the region of
firmware/src/bin/guide.rs between `// guide: NAME` and `// guide: end`;
every region of guide.rs must be shown in the guide. guide.rs is built for
the Cortex-M4 (run.sh step `build`) and run (step `guide`), so a snippet
that no longer compiles, or that was edited in one place only, fails.
Exit 0 when all match, 1 otherwise.
"""

import re
import sys
import textwrap
from pathlib import Path

HERE = Path(__file__).resolve().parent


def norm(lines):
    text = textwrap.dedent("\n".join(lines)).strip("\n")
    return [line.rstrip() for line in text.splitlines()]


def guide_blocks(path):
    lines = path.read_text().splitlines()
    blocks, in_section, name, i = [], False, None, 0
    while i < len(lines):
        line = lines[i]
        if line.startswith("## "):
            in_section = line.strip() == "## On a microcontroller"
        m = re.fullmatch(r"<!-- snippet: ([\w-]+) -->", line.strip())
        if m:
            name = m.group(1)
        if in_section and line.strip() == "```rust":
            j = i + 1
            while j < len(lines) and lines[j].strip() != "```":
                j += 1
            blocks.append((name, i + 1, norm(lines[i + 1:j])))
            name = None
            i = j
        i += 1
    return blocks


def regions(path):
    out, cur, body = {}, None, []
    for n, line in enumerate(path.read_text().splitlines(), 1):
        m = re.fullmatch(r"\s*// guide: ([\w-]+)", line)
        if m and m.group(1) != "end":
            cur, body = m.group(1), []
        elif m and cur is not None:
            out[cur] = norm(body)
            cur = None
        elif cur is not None:
            body.append(line)
    return out


def write(guide, regs):
    lines = guide.read_text().splitlines()
    out, name, i = [], None, 0
    while i < len(lines):
        m = re.fullmatch(r"<!-- snippet: ([\w-]+) -->", lines[i].strip())
        if m:
            name = m.group(1)
        if name and lines[i].strip() == "```rust" and name in regs:
            j = i + 1
            while j < len(lines) and lines[j].strip() != "```":
                j += 1
            out += ["```rust"] + regs[name]
            i, name = j, None
            continue
        out.append(lines[i])
        i += 1
    guide.write_text("\n".join(out) + "\n")


def main(argv):
    argv = list(argv)
    do_write = "--write" in argv
    if do_write:
        argv.remove("--write")
    guide = Path(argv[1]) if len(argv) > 1 else HERE.parent / "docs" / "GUIDE.md"
    src = Path(argv[2]) if len(argv) > 2 else HERE / "src" / "bin" / "guide.rs"
    if do_write:
        write(guide, regions(src))
    blocks, regs = guide_blocks(guide), regions(src)
    ok, shown = True, set()
    for name, line, body in blocks:
        if name is None:
            ok = False
            print(f"{guide}:{line}: a rust block without a `<!-- snippet: NAME -->` line before it")
            continue
        shown.add(name)
        if name not in regs:
            ok = False
            print(f"{guide}:{line}: snippet {name}: no `// guide: {name}` region in {src}")
        elif regs[name] != body:
            ok = False
            print(f"{guide}:{line}: snippet {name} differs from {src}:")
            for k, (a, b) in enumerate(zip(body + [""] * len(regs[name]), regs[name] + [""] * len(body))):
                if a != b:
                    print(f"    guide: {a!r}\n    code:  {b!r}")
                    break
    for name in regs:
        if name not in shown:
            ok = False
            print(f"{src}: region {name} is not in {guide}")
    print(f"guide snippets: {len(blocks)} blocks, " + ("all match the compiled code" if ok else "MISMATCH"))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv))
