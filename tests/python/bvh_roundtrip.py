#!/usr/bin/env python3
"""Round trip of interaug's BVH files through an independent reader.

Runs the release binary (`interaug run --bvh`, `interaug augment --format
bvh`) on a few cases and reads every A.bvh / B.bvh with the PyPI package
`bvh` (pinned in requirements.txt), not with our parser. Checks per file:

- the joint names and the parent of each joint are the config's;
- the frame count is the character's (from the CSV written beside it) and
  Frame Time is 1 / fps;
- the zero-length bones have offset 0 0 0 in both files;
- forward kinematics of the file (done here, from the reader's offsets,
  channel names and values, R = product of the listed rotations) gives back
  the output re-posed with the file's bone lengths along the output's own
  bone directions within 1 mm, root trajectory included;

and prints the raw positions' deviation (the network's bone-length changes,
which a fixed skeleton cannot carry). Exits 1 on the first failure.

    python3 tests/python/bvh_roundtrip.py --bin target/release/interaug \
        --blob small.postcard --config fixtures/cmu25-small/config.json --out DIR
"""
import argparse
import csv
import json
import math
import os
import subprocess
import sys

import bvh  # the independent reader
from importlib.metadata import version

UNIT_M = 0.0564     # metres per BVH unit: the CMU source files' unit
BOUND_M = 1e-3      # FK against the re-posed output


def fail(msg):
    print(f"FAIL: {msg}", file=sys.stderr)
    sys.exit(1)


def rot(axis, deg):
    a = math.radians(deg)
    c, s = math.cos(a), math.sin(a)
    if axis == "X":
        return [[1, 0, 0], [0, c, -s], [0, s, c]]
    if axis == "Y":
        return [[c, 0, s], [0, 1, 0], [-s, 0, c]]
    return [[c, -s, 0], [s, c, 0], [0, 0, 1]]


def mul(a, b):
    return [[sum(a[i][k] * b[k][j] for k in range(3)) for j in range(3)] for i in range(3)]


def apply(m, v):
    return [sum(m[i][k] * v[k] for k in range(3)) for i in range(3)]


def dist(a, b):
    return math.sqrt(sum((x - y) ** 2 for x, y in zip(a, b)))


def read_bvh(path):
    """Names, parent names, offsets, channels and per-joint channel values
    (frames x channels), all through the `bvh` package."""
    with open(path) as f:
        mocap = bvh.Bvh(f.read())
    names = mocap.get_joints_names()
    parents = []
    for n in names:
        p = mocap.joint_parent(n)
        parents.append(None if p is None else p.name)
    offsets = {n: mocap.joint_offset(n) for n in names}
    channels = {n: mocap.joint_channels(n) for n in names}
    values = {n: mocap.frames_joint_channels(n, channels[n]) for n in names}
    return mocap, names, parents, offsets, channels, values


def fk(names, parents, offsets, channels, values, frames):
    """World positions (metres) per frame, dict name -> [x, y, z]."""
    out = []
    for t in range(frames):
        pos, rots = {}, {}
        for n, p in zip(names, parents):
            local = list(offsets[n])
            r = [[1, 0, 0], [0, 1, 0], [0, 0, 1]]
            for ch, v in zip(channels[n], values[n][t]):
                if ch.endswith("position"):
                    local["XYZ".index(ch[0])] += v
                else:
                    r = mul(r, rot(ch[0], v))
            if p is None:
                pos[n], rots[n] = local, r
            else:
                w = apply(rots[p], local)
                pos[n] = [pos[p][i] + w[i] for i in range(3)]
                rots[n] = mul(rots[p], r)
        out.append({n: [UNIT_M * x for x in v] for n, v in pos.items()})
    return out


def read_csv(path, names):
    """{'A': [frame][joint] -> xyz, 'B': ...} in metres."""
    out = {"A": [], "B": []}
    with open(path) as f:
        rows = csv.reader(f)
        header = next(rows)
        cols = [[header.index(f"{n}.{a}") for a in "xyz"] for n in names]
        for row in rows:
            out[row[0]].append([[float(row[c]) for c in jc] for jc in cols])
    return out


def check_file(path, who, motion, names, cfg_parents, fps, stats):
    mocap, fnames, fparents, offsets, channels, values = read_bvh(path)
    if fnames != names:
        fail(f"{path}: joints {fnames}, config {names}")
    want_parents = [None if p < 0 else names[p] for p in cfg_parents]
    if fparents != want_parents:
        fail(f"{path}: parents {fparents}, config {want_parents}")
    if mocap.nframes != len(motion) or len(mocap.frames) != len(motion):
        fail(f"{path}: {mocap.nframes} frames, {who} has {len(motion)}")
    if abs(mocap.frame_time - 1.0 / fps) > 1e-6:
        fail(f"{path}: Frame Time {mocap.frame_time}, fps {fps}")
    zero = sorted(n for n in names[1:] if offsets[n] == (0.0, 0.0, 0.0))
    reposed_max, raw_max, raw_sum, count = measure(
        names, cfg_parents, fparents, offsets, channels, values, motion, path)
    if reposed_max > BOUND_M:
        fail(f"{path}: FK against the re-posed output {1e3 * reposed_max:.4f} mm > 1 mm")
    stats["reposed_max"] = max(stats.get("reposed_max", 0.0), reposed_max)
    stats["raw_max"] = max(stats.get("raw_max", 0.0), raw_max)
    stats["raw_sum"] = stats.get("raw_sum", 0.0) + raw_sum
    stats["count"] = stats.get("count", 0) + count
    stats["files"] = stats.get("files", 0) + 1
    print(f"  {path}: {len(motion)} frames; FK vs re-posed max {1e3 * reposed_max:.5f} mm; "
          f"vs raw max {1e3 * raw_max:.3f} mm, mean {1e3 * raw_sum / count:.3f} mm")
    return zero


def measure(names, cfg_parents, fparents, offsets, channels, values, motion, path):
    """(max FK error against the re-posed output, max and sum against the
    raw output, count), metres."""
    got = fk(names, fparents, offsets, channels, values, len(motion))
    lengths = {n: UNIT_M * math.sqrt(sum(x * x for x in offsets[n])) for n in names}
    reposed_max = raw_max = raw_sum = 0.0
    count = 0
    for t, frame in enumerate(motion):
        target = {}
        for j, (n, p) in enumerate(zip(names, cfg_parents)):
            if p < 0:
                target[n] = frame[j]
                continue
            d = [frame[j][i] - frame[p][i] for i in range(3)]
            norm = math.sqrt(sum(x * x for x in d))
            if lengths[n] > 0 and norm < 1e-6:
                fail(f"{path}: bone {n} has no direction at frame {t}")
            u = [x / norm for x in d] if norm > 0 else [0.0, 0.0, 0.0]
            target[n] = [target[names[p]][i] + lengths[n] * u[i] for i in range(3)]
        for j, n in enumerate(names):
            e = dist(got[t][n], target[n])
            if e > reposed_max:
                reposed_max = e
            r = dist(got[t][n], frame[j])
            raw_max = max(raw_max, r)
            raw_sum += r
            count += 1
    return reposed_max, raw_max, raw_sum, count


def negative_control(folder, csv_path, names, parents):
    """The check must fail on a file whose rotations are off: LeftForeArm's
    Zrotation + 1 degree in every frame (the hand moves by ~4 mm)."""
    motion = read_csv(csv_path, names)["A"]
    _, fnames, fparents, offsets, channels, values = read_bvh(os.path.join(folder, "A.bvh"))
    k = channels["LeftForeArm"].index("Zrotation")
    for row in values["LeftForeArm"]:
        row[k] += 1.0
    err = measure(names, parents, fparents, offsets, channels, values, motion, folder)[0]
    if err <= BOUND_M:
        fail(f"negative control: a 1 degree change gave {1e3 * err:.4f} mm, within the bound")
    print(f"  negative control: LeftForeArm +1 degree gives {1e3 * err:.3f} mm > 1 mm: detected")


def check_pair(folder, csv_path, names, parents, fps, stats):
    motion = read_csv(csv_path, names)
    zero_a = check_file(os.path.join(folder, "A.bvh"), "A", motion["A"], names, parents, fps, stats)
    zero_b = check_file(os.path.join(folder, "B.bvh"), "B", motion["B"], names, parents, fps, stats)
    if zero_a != zero_b or not zero_a:
        fail(f"{folder}: zero-length bones A {zero_a}, B {zero_b}")
    stats["zero"] = zero_a


def run(cmd):
    print("$ " + " ".join(cmd))
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        fail(f"exit {r.returncode}: {r.stderr}")
    return r.stdout


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--bin", required=True)
    ap.add_argument("--blob", required=True)
    ap.add_argument("--config", required=True)
    ap.add_argument("--out", required=True)
    a = ap.parse_args()
    with open(a.config) as f:
        cfg = json.load(f)
    names, parents, fps = cfg["joint_names"], cfg["parents"], float(cfg["fps"])
    os.makedirs(a.out, exist_ok=True)
    stats = {}
    base = [a.bin, "run", a.blob, "--config", a.config]
    cases = [
        ("pull-retarget-1.2", ["--task", "retarget", "--template", "pull", "--scale", "1.2"]),
        ("handshake-retarget-0.8", ["--task", "retarget", "--template", "handshake", "--scale", "0.8"]),
        ("stumble-generate-seed2", ["--task", "generate", "--template", "stumble", "--seed", "2"]),
    ]
    for name, args in cases:
        d = os.path.join(a.out, name)
        run(base + args + ["--bvh", d, "--csv", os.path.join(d, "m.csv"),
                           "--out", os.path.join(d, "m.safetensors")])
        check_pair(d, os.path.join(d, "m.csv"), names, parents, fps, stats)
    # Adapt: B is a given motion (here a retargeted B); its file's bones are
    # B's measured lengths.
    d = os.path.join(a.out, "pull-adapt")
    given = os.path.join(a.out, "pull-retarget-1.2", "m.safetensors")
    run(base + ["--task", "adapt", "--template", "pull", "--motion-b", given,
                "--bvh", d, "--csv", os.path.join(d, "m.csv")])
    check_pair(d, os.path.join(d, "m.csv"), names, parents, fps, stats)
    negative_control(d, os.path.join(d, "m.csv"), names, parents)
    # augment --format bvh,csv: every motion's pair.
    aug = os.path.join(a.out, "augment")
    run([a.bin, "augment", a.blob, "--config", a.config, "--templates", "highfive",
         "--scales", "0.9,1.1", "--seeds", "1", "--format", "bvh,csv", "--jobs", "1",
         "--out", aug])
    with open(os.path.join(aug, "manifest.json")) as f:
        manifest = json.load(f)
    for m in manifest["motions"]:
        folder = os.path.join(aug, "motions", m["name"])
        check_pair(folder, folder + ".csv", names, parents, fps, stats)
    print(f"bvh {version('bvh')} round trip: {stats['files']} files; FK vs re-posed max "
          f"{1e3 * stats['reposed_max']:.5f} mm (bound 1 mm); vs raw max "
          f"{1e3 * stats['raw_max']:.3f} mm, mean {1e3 * stats['raw_sum'] / stats['count']:.3f} mm; "
          f"zero-length bones at 0: {', '.join(stats['zero'])}")


if __name__ == "__main__":
    main()
