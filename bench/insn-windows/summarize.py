#!/usr/bin/env python3
"""Pairs the stepbench firmware's labels (its semihosting lines) with the
windows of bench/insn-windows/count.sh and prints, per model and run, the
instructions of the start-up and per frame, the largest call, and the
instructions per work unit (calibrated: window 0, the empty one, is
subtracted from every window).

usage: summarize.py <lines.txt> <windows.txt> [--json out.json]
"""
import json
import sys
from collections import OrderedDict


def main():
    lines = [l.split() for l in open(sys.argv[1]) if l.strip()]
    labels = [l for l in lines if l[0] in ("calibrate", "whole", "s", "f")]
    wins = [int(w) for w in open(sys.argv[2]) if w.strip()]
    if len(labels) != len(wins):
        sys.exit(f"{len(labels)} labels but {len(wins)} windows")
    zero = wins[0]
    out = OrderedDict()
    model = None
    li = 0
    for l in lines:
        if l[0] == "model":
            model = f"d_h={l[1]}"
            out[model] = OrderedDict(frames=int(l[2]), max_slice_units=int(l[3]), runs=OrderedDict())
            continue
        if l[0] not in ("calibrate", "whole", "s", "f"):
            continue
        n = wins[li] - zero
        li += 1
        if l[0] == "calibrate":
            continue
        m = out[model]
        if l[0] == "whole":
            m["whole_generate"] = n
            continue
        task = "generate seed 1" if l[1] == "0" else "retarget zero"
        key = f"{task}, budget {l[2]}"
        r = m["runs"].setdefault(key, OrderedDict(start=0, start_calls=0, frames={}, calls=[]))
        units = int(l[-1])
        r["calls"].append((n, units))
        if l[0] == "s":
            r["start"] += n
            r["start_calls"] += 1
        else:
            t = int(l[3])
            f = r["frames"].setdefault(t, [0, 0])
            f[0] += n
            f[1] += 1
    report = OrderedDict()
    for model, m in out.items():
        print(f"{model}: {m['frames']} frames, largest slice {m['max_slice_units']} units, "
              f"whole-clip generate {m['whole_generate']:,} instructions")
        rm = OrderedDict(frames=m["frames"], max_slice_units=m["max_slice_units"],
                         whole_generate=m["whole_generate"], runs=OrderedDict())
        for key, r in m["runs"].items():
            frames = list(r["frames"].values())
            per_frame = [f[0] for f in frames]
            calls = r["calls"]
            big = max(calls)
            ratios = [n / u for n, u in calls if u >= 10_000]
            total = r["start"] + sum(per_frame)
            row = OrderedDict(
                start=r["start"], start_calls=r["start_calls"],
                frame_mean=sum(per_frame) / len(per_frame), frame_max=max(per_frame),
                calls_per_frame_max=max(f[1] for f in frames),
                largest_call=big[0], largest_call_units=big[1],
                insn_per_unit_max=max(ratios) if ratios else None,
                total=total,
            )
            rm["runs"][key] = row
            print(f"  {key}: start-up {row['start']:,} in {row['start_calls']} calls; "
                  f"per frame {row['frame_mean']:,.0f} (max {row['frame_max']:,}) in up to "
                  f"{row['calls_per_frame_max']} calls; largest call {big[0]:,} instructions "
                  f"({big[1]:,} units); instructions/unit up to "
                  f"{row['insn_per_unit_max']:.3f}; all {total:,}")
        report[model] = rm
    if "--json" in sys.argv:
        json.dump(report, open(sys.argv[sys.argv.index("--json") + 1], "w"), indent=1)


main()
