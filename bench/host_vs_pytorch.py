"""Times one retargeting of the longest template on cmu25-paper three ways, in one run on
this machine: the Rust fixed-point runtime (one or more builds of bench/host, e.g. the
default x86-64 target and -C target-cpu=native), the Rust f32 path (for information), and
the same float decoder (G-GRU1 -> ST-GCN3 -> G-GRU2) in PyTorch on one thread.

    python3 bench/host_vs_pytorch.py --blob B --model-dir fixtures/cmu25-paper \
        --rust default=target/hostbench-base/release/interaug-hostbench \
        --rust default-portable=target/hostbench-base/release/interaug-hostbench@portable \
        --rust native=target/hostbench-native/release/interaug-hostbench [--rounds 3] [--runs 3]

`LABEL=BINARY@SET` runs that build with the kernel set SET forced (`--kernels` of
bench/host: portable, avx2, avx512-vnni); without it the build runs the set the runtime
picks (at run time in a default x86-64 build). Each row names the set that ran.

bench/host_vs_pytorch.sh builds the Rust side and calls this. Needs torch (2.15),
numpy and safetensors. Only the task is timed: loading and checking the blob, the weights
and the templates happen before. The runs are interleaved (round after round of every
implementation) so that a change of machine load affects all of them alike; the table
reports the median and the fastest run of each.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import time

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), ".."))


def cpu_name():
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, check=False).stdout
        for line in out.splitlines():
            if line.startswith("Model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def load_torch_model(model_dir, fold):
    import torch
    from safetensors.torch import load_file

    sys.path.insert(0, os.path.join(ROOT, "reference"))
    from interaug_ref.model import InterAug  # noqa: E402

    with open(os.path.join(model_dir, "config.json")) as f:
        cfg = json.load(f)
    model = InterAug(cfg)
    sd = load_file(os.path.join(model_dir, "weights.safetensors"))
    for k in list(sd):
        if k.endswith("tconv.weight"):
            sd[k] = sd[k].unsqueeze(-1)
    model.load_state_dict(sd, strict=False)
    model.eval()
    if fold:
        # W_g folded into lin_h*, as the runtime's blob has it:
        # lin_h(A · H · W_gᵀ) = (A · H) · (W_h W_g)ᵀ + b, one d_h × d_h product less per step.
        for g in (model.ggru1, model.ggru2):
            with torch.no_grad():
                for lin in (g.h_r, g.h_u, g.h_c):
                    lin.weight.copy_(lin.weight @ g.w_g)
                g.w_g.copy_(torch.eye(g.w_g.shape[0]))

            def cell(X, H, g=g):
                G = torch.matmul(g.adjacency, H)
                r = torch.sigmoid(g.x_r(X) + g.h_r(G))
                u = torch.sigmoid(g.x_u(X) + g.h_u(G))
                c = torch.tanh(g.x_c(X) + r * g.h_c(G))
                return u * H + (1 - u) * c, r, u, c

            g.cell = cell
    return cfg, model


def torch_runner(model_dir, template, scale, fold):
    import torch
    from safetensors.torch import load_file

    torch.set_num_threads(1)
    cfg, model = load_torch_model(model_dir, fold)
    tp = load_file(os.path.join(model_dir, "templates.safetensors"))
    qa = tp[f"{template}.q_a"].unsqueeze(0)
    qb = tp[f"{template}.q_b"].unsqueeze(0)
    J, d_h = cfg["joints"], cfg["hidden"]
    b_s = torch.full((1, J - 1), scale)
    z = torch.zeros(1, J, d_h)

    def run():
        t = time.perf_counter()
        with torch.inference_mode():
            q_b, _ = model.retarget_b(z, b_s, qb)
            c_b = model.condition(q_b)
            q_a, _ = model.adapt_a(z, c_b, qa)
        return (time.perf_counter() - t) * 1e3, q_a

    run()  # warm-up
    return run, qa.shape[1], torch.__version__, torch.get_num_threads()


def rust_runs(binary, blob, model_dir, template, scale, runs, label):
    binary, _, kernels = binary.partition("@")
    extra = ["--kernels", kernels] if kernels else []
    out = subprocess.run(
        [binary, "--blob", blob, "--model-dir", model_dir, "--template", template,
         "--scale", str(scale), "--runs", str(runs), "--label", label] + extra,
        capture_output=True, text=True, check=True,
    ).stdout
    return json.loads(out)


def summary(times):
    return {"median_ms": statistics.median(times), "min_ms": min(times), "runs": len(times),
            "all_ms": [round(t, 2) for t in times]}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--blob", required=True)
    ap.add_argument("--model-dir", default=os.path.join(ROOT, "fixtures", "cmu25-paper"))
    ap.add_argument("--template", default="pull")
    ap.add_argument("--scale", type=float, default=1.2)
    ap.add_argument("--rust", action="append", default=[], metavar="LABEL=BINARY[@SET]",
                    help="a bench/host build to time (repeatable), optionally with a kernel set forced")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--runs", type=int, default=3, help="runs of each implementation per round")
    ap.add_argument("--json", help="write the results here")
    a = ap.parse_args()

    rust = [r.split("=", 1) for r in a.rust]
    torch_ref, frames, torch_version, threads = torch_runner(a.model_dir, a.template, a.scale, False)
    torch_fold, _, _, _ = torch_runner(a.model_dir, a.template, a.scale, True)
    times = {label: [] for label, _ in rust}
    times["pytorch"] = []
    times["pytorch-folded"] = []
    float_ms, info = [], {}
    for _ in range(a.rounds):
        for label, binary in rust:
            r = rust_runs(binary, a.blob, a.model_dir, a.template, a.scale, a.runs, label)
            times[label] += r["fixed_ms"]
            float_ms += r["float_ms"] if label == rust[-1][0] else []
            info[label] = {"features": r["features"], "kernels": r.get("kernels", "?"),
                           "output_crc32": r["output_crc32"],
                           "workspace_bytes": r["workspace_bytes"], "flash_bytes": r["flash_bytes"]}
        for _ in range(a.runs):
            times["pytorch"].append(torch_ref()[0])
            times["pytorch-folded"].append(torch_fold()[0])

    res = {label: summary(t) for label, t in times.items()}
    if float_ms:
        res["rust-f32"] = summary(float_ms)
    torch_med = res["pytorch"]["median_ms"]
    report = {
        "cpu": cpu_name(),
        "load_average": os.getloadavg() if hasattr(os, "getloadavg") else None,
        "template": a.template,
        "frames": frames,
        "scale": a.scale,
        "torch": torch_version,
        "torch_threads": threads,
        "results": res,
        "builds": info,
        "ratio_vs_pytorch": {label: torch_med / res[label]["median_ms"] for label, _ in rust},
    }
    load = report["load_average"]
    load = ", ".join(f"{v:.2f}" for v in load) if load else "?"
    print(f"CPU: {report['cpu']}; PyTorch {torch_version}, {threads} thread; "
          f"load average at the end {load}")
    print(f"one retargeting of '{a.template}' ({frames} frames, B_s = {a.scale}), "
          f"{a.rounds} rounds x {a.runs} runs, interleaved")
    print(f"{'implementation':<56} {'median ms':>10} {'fastest ms':>11} {'PyTorch / it':>13}")
    for label, r in res.items():
        name = {"pytorch": "PyTorch f32 (reference model)",
                "pytorch-folded": "PyTorch f32, W_g folded",
                "rust-f32": "Rust f32 path (exporter)"}.get(label, f"Rust fixed point [{label}]")
        feat = (f" build {','.join(info[label]['features'])}, ran {info[label]['kernels']}"
                if label in info else "")
        print(f"{name + feat:<56} {r['median_ms']:>10.1f} {r['min_ms']:>11.1f} "
              f"{torch_med / r['median_ms']:>12.2f}x")
    crcs = {i["output_crc32"] for i in info.values()}
    print(f"fixed-point output CRC-32 of every build: {', '.join(sorted(crcs))}")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(report, f, indent=1)
        print(f"wrote {a.json}")


if __name__ == "__main__":
    main()
