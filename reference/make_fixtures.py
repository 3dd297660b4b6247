"""Data → InteractionMesh augmentation → training → fixtures/<model>/ (one command).

    python3 reference/make_fixtures.py                      # both models
    python3 reference/make_fixtures.py --model cmu25-small  # one model
    python3 reference/make_fixtures.py --traces-only        # reuse weights, rewrite traces and
                                                            # calibration inputs

See fixtures/README.md for the files written.
"""
from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy: the solver's tiny systems
import argparse
import json
import platform
import shutil
import subprocess
import sys
import time

import numpy as np
import torch
from safetensors.numpy import save_file as save_np
from safetensors.torch import load_file, save_file

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from interaug_ref import data, dataset, quality, report, sampler  # noqa: E402
from interaug_ref.model import InterAug  # noqa: E402
from interaug_ref.train import evaluate, fit_prior, full_recipe, train  # noqa: E402

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), ".."))
CACHE = os.path.join(ROOT, "reference", ".cache")
#: checkpoints committed so that training spanning sessions resumes on a fresh checkout
#: (reference/checkpoints/README.md)
CHECKPOINTS = os.path.join(ROOT, "reference", "checkpoints")

MODELS = {
    "cmu25-small": {"hidden": 64, "skeleton_latent": 64, "condition": 16},
    "cmu25-paper": {"hidden": 256, "skeleton_latent": 256, "condition": 16},
}
# [joint of A, joint of B]: A's right hand to B's right hand (handshake, high five, the
# pull's grip) and A's right hand to B's left forearm (the stumble). See PAIRS.md.
CONTACT_PAIRS = [[24, 24], [24, 19]]
STEPS_TRACED = 3


def make_config(name, names, parents):
    c = {"name": name, "joints": len(names), "parents": parents, "joint_names": names,
         "temporal_kernel": 5, "strides": [1, 2, 2, 2, 1], "fps": 30,
         "contact_pairs": CONTACT_PAIRS, "templates": list(data.PAIRS.keys())}
    c.update(MODELS[name])
    return c


def load_inference_weights(model, path):
    sd = load_file(path)
    for k in list(sd):
        if k.endswith("tconv.weight"):
            sd[k] = sd[k].unsqueeze(-1)
    missing, unexpected = model.load_state_dict(sd, strict=False)
    assert not unexpected, unexpected
    inf = [k for k in missing if k.startswith(("mlp2.", "ggru", "stgcn3.")) and "num_batches" not in k]
    assert not inf, inf
    model.identity_input_norm()   # saved weights take the raw inputs (normalisation folded)


def _uniform_scales(templates, parents, rule):
    """s ↦ B_s of a uniform scaling (zero-length bones by the model's `rule`, as in training)."""
    return lambda s: quality.uniform_bs(templates["handshake"][1], parents, s, rule)


def _adapt_case(ds, prefix, tpl, label, lat, seed):
    """An adaptation case whose B motion is the dataset's InteractionMesh solve for `label`."""
    idx = [i for i in range(len(ds["template"])) if ds["template"][i] == tpl and ds["label"][i] == label]
    assert len(idx) == 1, (tpl, label)
    tag = "zero" if lat == "zero" else f"seed{seed}"
    return (f"{prefix}adapt-{tpl}-{label.replace(' ', '')}-{tag}", "adapt", tpl, lat, seed,
            f"B motion solved for {label}", idx[0])


def trace_cases(ds, templates, parents, rule="one"):
    """The golden cases: (name, task, template, latents, seed, scale words, b_s or dataset index);
    B_s by the model's zero-length bone `rule` (`dataset.ZERO_BONE_RULES`)."""
    J = 25
    cases = []
    uni = _uniform_scales(templates, parents, rule)
    lengths = data.bone_lengths(np.asarray(templates["handshake"][1][0], dtype=np.float64), parents)

    def bone(b, s):
        v = np.ones(J - 1, dtype=np.float32)
        v[b] = s
        return dataset.zero_bone_scales(v, lengths, parents, rule)

    full = [0.65, 0.75, 0.9, 1.0, 1.1, 1.25, 1.3]
    for tpl, scales in (("pull", full), ("handshake", full), ("highfive", [0.65, 1.0, 1.3]),
                        ("stumble", [0.65, 1.0, 1.3])):
        for s in scales:
            cases.append((f"retarget-{tpl}-u{s:.2f}-zero", "retarget", tpl, "zero", None,
                          dataset.uniform_label(s), uni(s)))
    for tpl, s, seed in (("pull", 1.25, 3), ("handshake", 0.75, 11), ("highfive", 1.1, 5),
                         ("stumble", 0.9, 8)):
        cases.append((f"retarget-{tpl}-u{s:.2f}-seed{seed}", "retarget", tpl, "seeded", seed,
                      dataset.uniform_label(s), uni(s)))
    for tpl, b, bname, s, lat, seed in (("pull", 22, "RightForeArm", 1.25, "zero", None),
                                        ("handshake", 17, "LeftArm", 0.8, "seeded", 21),
                                        ("highfive", 11, "Spine", 0.75, "zero", None),
                                        ("stumble", 23, "RightHand", 1.2, "seeded", 4)):
        tag = "zero" if lat == "zero" else f"seed{seed}"
        cases.append((f"retarget-{tpl}-{bname}{s:.2f}-{tag}", "retarget", tpl, lat, seed,
                      f"bone {bname} {s:.2f}", bone(b, s)))
    for tpl in data.PAIRS:
        cases.append((f"generate-{tpl}-zero", "generate", tpl, "zero", None, "from the prior", None))
        seed = 100 + len(cases)
        cases.append((f"generate-{tpl}-seed{seed}", "generate", tpl, "seeded", seed, "from the prior", None))
    # adaptation to InteractionMesh-solved B motions (keyframed motions the model did not make)
    for tpl, label, lat, seed in (("pull", "uniform 0.80", "zero", None), ("pull", "bone RightArm 1.20", "seeded", 31),
                                  ("handshake", "uniform 1.20", "seeded", 32), ("handshake", "bone Head 0.75", "zero", None),
                                  ("highfive", "uniform 0.85", "zero", None), ("highfive", "bone LeftForeArm 1.25", "seeded", 33),
                                  ("stumble", "uniform 1.15", "zero", None), ("stumble", "bone Spine1 0.80", "seeded", 34)):
        cases.append(_adapt_case(ds, "", tpl, label, lat, seed))
    return cases


def calibration_cases(ds, templates, parents, rule="one"):
    """Inputs for the exporter's calibration, disjoint from the golden cases of `trace_cases`:
    other scales, seeds and adapted motions, so the golden tests measure inputs that
    calibration never saw."""
    uni = _uniform_scales(templates, parents, rule)
    cases = []
    for k, tpl in enumerate(data.PAIRS):
        # 0.6 and 1.4 bracket the golden cases' 0.65 … 1.3: ranges calibrated inside the
        # training scales only saturated the paper model's activations at 1.3 (E_r 0.33 mm)
        for s in (0.6, 0.7, 0.8, 0.95, 1.05, 1.2, 1.4):
            cases.append((f"cal-retarget-{tpl}-u{s:.2f}-zero", "retarget", tpl, "zero", None,
                          dataset.uniform_label(s), uni(s)))
        seed = 500 + k
        s = (0.85, 1.15, 1.0, 0.9)[k]
        cases.append((f"cal-retarget-{tpl}-u{s:.2f}-seed{seed}", "retarget", tpl, "seeded", seed,
                      dataset.uniform_label(s), uni(s)))
        cases.append((f"cal-generate-{tpl}-seed{600 + k}", "generate", tpl, "seeded", 600 + k,
                      "from the prior", None))
        for label, lat, seed in (("uniform 0.90", "zero", None), ("bone RightForeArm 0.80", "seeded", 700 + k)):
            cases.append(_adapt_case(ds, "cal-", tpl, label, lat, seed))
    return cases


#: The golden cases whose G-GRU intermediates (steps 0..STEPS_TRACED-1) are stored; the
#: rest store inputs and outputs only (tests compare intermediates where present). One
#: case per task and latent kind keeps the check of every gate while fixtures/ stays small.
TRACED = {"retarget-pull-u1.25-zero", "retarget-handshake-u0.75-seed11", "generate-pull-seed106",
          "adapt-pull-uniform0.80-zero"}


@torch.no_grad()
def write_traces(model, cfg, ds, templates, path, cases=None, inputs_only=False):
    """Write golden traces (or, with `inputs_only`, the calibration inputs).

    Latents are not stored: `latents` + `seed` name them (zeros, or docs/SAMPLER.md), and
    the Rust reader derives them. Calibration files hold only what a case needs as input
    (`b_s_in`, `q_b_in`); the exporter computes the activations through its float path."""
    J, d_h, d_z = cfg["joints"], cfg["hidden"], cfg["skeleton_latent"]
    tensors, meta = {}, []
    if cases is None:
        cases = trace_cases(ds, templates, cfg["parents"], quality.zero_bone_rule(cfg))
    for name, task, tpl, lat, seed, words, arg in cases:
        steps = STEPS_TRACED if (name in TRACED and not inputs_only) else 0
        if lat == "seeded":
            z_s, z_b, z_a = sampler.latents(seed, J, d_h, d_z)
        else:
            z_s, z_b, z_a = (np.zeros(d_z, np.float32), np.zeros((J, d_h), np.float32),
                             np.zeros((J, d_h), np.float32))
        qa_hat = torch.tensor(templates[tpl][0]).unsqueeze(0)
        qb_hat = torch.tensor(templates[tpl][1]).unsqueeze(0)
        t = {}
        if task == "adapt":
            q_b = torch.tensor(ds["q_b"][arg]).unsqueeze(0)
            t["q_b_in"] = q_b[0]
        else:
            if task == "generate":
                b_s = model.decode_bs(torch.tensor(z_s).unsqueeze(0))
            else:
                b_s = torch.tensor(arg).unsqueeze(0)
                t["b_s_in"] = b_s[0]
            if not inputs_only:
                q_b, tr1 = model.retarget_b(torch.tensor(z_b).unsqueeze(0), b_s, qb_hat, steps)
                t["b_s"] = b_s[0]
                for k, v in tr1.items():
                    t[f"ggru1.{k}"] = torch.stack([x[0] for x in v])
        if not inputs_only:
            c_b = model.condition(q_b)
            q_a, tr2 = model.adapt_a(torch.tensor(z_a).unsqueeze(0), c_b, qa_hat, steps)
            t["q_b"] = q_b[0]
            t["c_b"] = c_b[0]
            t["q_a"] = q_a[0]
            for k, v in tr2.items():
                t[f"ggru2.{k}"] = torch.stack([x[0] for x in v])
        for k, v in t.items():
            tensors[f"{name}.{k}"] = v.detach().to(torch.float32).clone().contiguous()
        meta.append({"name": name, "task": task, "template": tpl, "latents": lat, "seed": seed,
                     "scale": words, "steps_traced": steps})
    save_file(tensors, path, metadata={"cases": json.dumps(meta)})
    return len(meta)


def cpu_name():
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True).stdout
        for line in out.splitlines():
            if line.startswith("Model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


BUDGET_MIN = {  # training minutes per split (one torch thread each)
    "cmu25-small": {"random": 45, "cross-scale": 6, "cross": 5},
    "cmu25-paper": {"random": 200, "cross-scale": 40, "cross": 15},
}


#: splits trained by default (the rest with --split NAME): every split for both models. The
#: paper-size model's report splits have short budgets (an epoch costs about 7 × the small
#: model's on this machine): cross-scale trains on 92 clips, so 40 minutes are ~35 epochs
#: (for the small model, 15 minutes instead of 6 gave E_r 9.60 against 9.01 mm, E_b 3.02
#: against 3.06 and JPD 7.82 against 7.35: more epochs on 92 clips did not pay); each
#: cross-interaction split would get 15 minutes, a handful of epochs over 333 clips.
DEFAULT_SPLITS = {}


#: peak learning rate per model (cosine decay over the budget). The small model's decoders
#: underfit at 1e-3 (B's bone ratio stalled at 82 % of the asked change).
LR_PEAK = {"cmu25-small": 2e-3, "cmu25-paper": 1e-3}


#: training recipe per model and split (loss weights and the uniform scalings' repeat over
#: `train.full_recipe()`'s defaults; a split not named trains on the defaults). The small
#: model's random split, from scratch on the defaults but each uniform scaling 20 times an
#: epoch instead of 10 (45 CPU-min, one thread), against the earlier model of the defaults
#: (two sittings, before the frozen-BatchNorm phase): E_r 3.34 against 3.57 mm, A 2.10
#: against 2.35, E_b 0.80 against 0.81, JPD 3.48 against 3.84; uniform-scale clips E_r
#: 12.1 against 15.7; B's ratio at 1.25 1.226-1.238 against 1.208-1.229, at 0.75
#: 0.758-0.776 against 0.762-0.788; worst bone 58.6 against 78.4 mm. Raising the bone
#: weight w3 to 2 (w_start 1) from scratch made B's bones better (worst 50 mm, zero-length
#: 24 mm) but left A at the template (A's E_r 3.44 against the template's 3.43): the
#: stronger bone term on A keeps G-GRU2 from moving A at all. The same recipe with
#: zero_bone_scale "parent" (`dataset.ZERO_BONE_RULES`), from scratch: zero-length bones
#: within 0.99 mm in every frame (50.4 in frame 0, 7.4 later), worst bone from frame 1 on
#: 50.4 against 58.6 mm but 85.4 in frame 0 (the root's neighbours), whole-clip smoothness
#: 1.23 against 1.41, E_r 3.36, E_b 0.84, JPD 3.80 mm; that is the shipped small model now
#: (the blob's format 4, the exporter and the C API carry the rule). On "parent", uniform_repeat 30 instead of 20
#: gave E_r 3.55, E_b 1.06 mm and no better ratios (0.761-0.789 at 0.75); the cross-scale split
#: on parent with uniform_repeat 20 gave E_r 9.52, E_b 3.43, JPD 7.76 mm (the defaults' run:
#: 9.01, 3.06, 7.35).
#: The paper-size model's random split on the same recipe as the small model's, from scratch
#: (200 CPU-min, two sittings, 52 epochs), against the model it replaced (the defaults, seven
#: sittings): E_r 3.08 against 3.53 mm, A 1.97 against 2.48, E_b 0.64 against 0.74, JPD 3.27
#: against 3.75; zero-length bones within 2.8 mm.
RECIPE = {"cmu25-small": {"random": {"uniform_repeat": 20, "zero_bone_scale": "parent"}},
          "cmu25-paper": {"random": {"uniform_repeat": 20, "zero_bone_scale": "parent"}}}


def recipe_for(name, split):
    return RECIPE.get(name, {}).get(split, {})


def config_with_rule(cfg, recipe):
    """`cfg` with `zero_bone_scale` set to `recipe`'s rule, or without it for the default "one"
    (config.json names the rule only where it is not the default)."""
    rule = full_recipe(recipe)["zero_bone_scale"]
    base = {k: v for k, v in cfg.items() if k != "zero_bone_scale"}
    return base if rule == "one" else dict(base, zero_bone_scale=rule)


def config_for(cfg, name, split):
    """The config of `name`'s model of `split` (config.json carries the shipped model's)."""
    return config_with_rule(cfg, recipe_for(name, split))


def budget_for(name, split, override):
    if override is not None:
        return 60 * override
    b = BUDGET_MIN[name]
    return 60 * b.get(split, b["cross"])


#: what REPORT.md must say about a model's training beyond the table (sittings that ran an
#: older recipe, for instance)
TRAINING_NOTES = {
    "cmu25-paper": ["The random-split model trained from scratch in two sittings of 90.7 and "
                    "109.3 CPU minutes (200 in all, 52 epochs, one torch thread) on the current "
                    "recipe with every uniform scaling 20 times an epoch and the zero-length bone "
                    "rule `parent` (a bone of length 0 takes its parent's scale; "
                    "`make_fixtures.RECIPE`), the last 10 % in the frozen-BatchNorm phase "
                    "(`train.BN_FREEZE_SHARE`). The other splits' models are runs on the defaults "
                    "(rule `one`). The model this one replaced (the defaults on rule `one`, seven "
                    "sittings with older recipes, 200 minutes) gave E_r 3.53, E_r of A 2.48, E_b "
                    "0.74 and JPD 3.75 mm on the random split."],
    "cmu25-small": ["The random-split model trained from scratch in one sitting of 45 CPU "
                    "minutes on the current recipe with every uniform scaling 20 times an epoch "
                    "and the zero-length bone rule `parent` (a bone of length 0 takes its "
                    "parent's scale; `make_fixtures.RECIPE`). The other splits' models are runs "
                    "on the defaults (rule `one`), before the frozen-BatchNorm phase "
                    "(`train.BN_FREEZE_SHARE`) was part of the recipe. The model this one "
                    "replaced (the same recipe on rule `one`, 45 CPU minutes) gave E_r 3.34, E_r "
                    "of A 2.10, E_b 0.80 and JPD 3.48 mm on the random split, zero-length bones "
                    "up to 50.4 mm open in later frames and a worst bone error of 58.6 mm."],
}


def header_lines(cfg, ds, imesh_stats):
    return [f"# {cfg['name']}: training and motion quality", "",
            f"J={cfg['joints']}, d_h={cfg['hidden']}, d_z={cfg['skeleton_latent']}, "
            f"d_c={cfg['condition']}, k_t={cfg['temporal_kernel']}.", "",
            "## Data", "",
            f"{len(ds['template'])} clips: the four CMU base pairs (handshake 18_01+19_01, "
            "high five 20_11+21_11, pull 18_03+19_03, stumble 22_12+23_12; A = the first subject, "
            "B = the second), each with 11 uniform scalings of B (0.75 … 1.25 step 0.05; bones "
            "of length 0 keep scale 1) and 10 upper-body bones × 10 single-bone scalings, solved "
            "by the InteractionMesh-style optimisation of `reference/interaug_ref/imesh.py`.", "",
            f"InteractionMesh solve time: {imesh_stats['mean']:.2f} s per clip on average "
            f"({imesh_stats['per_frame_ms']:.1f} ms per frame, {imesh_stats['total']:.0f} s for all "
            f"clips, one core each of 2 processes, {cpu_name()}); the paper quotes ~120 s per "
            "optimisation (with manual weight tuning).", "",
            "The shipped weights (`weights.safetensors`) are the model trained on the random "
            "split; the other splits' models are trained only for this report.", ""]


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", choices=list(MODELS), action="append")
    ap.add_argument("--traces-only", action="store_true",
                    help="reuse weights.safetensors; rewrite traces and calibration inputs only")
    ap.add_argument("--split", action="append",
                    help="train these splits (default: all; 'random' is always trained, it ships)")
    ap.add_argument("--budget-min", type=float, default=None,
                    help="training minutes per split (default: BUDGET_MIN); the schedule spans it")
    ap.add_argument("--threads", type=int, default=1, help="torch threads (1 leaves a core free)")
    ap.add_argument("--no-report", action="store_true")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    pairs, names, parents = data.load_pairs()
    ds = dataset.build(os.path.join(CACHE, "dataset.npz"))
    splits = dataset.splits(ds)
    secs = np.array(ds["seconds"], dtype=np.float64)
    frames = np.array([len(q) for q in ds["q_a"]])
    imesh_stats = {"mean": secs.mean(), "total": secs.sum(), "per_frame_ms": 1000 * secs.sum() / frames.sum()}
    for name in args.model or list(MODELS):
        out = os.path.join(ROOT, "fixtures", name)
        os.makedirs(out, exist_ok=True)
        cfg = config_for(make_config(name, names, parents), name, "random")
        with open(os.path.join(out, "config.json"), "w") as f:
            json.dump(cfg, f, indent=1)
        tpl = {}
        for k, (qa, qb) in pairs.items():
            # contiguous copies: safetensors writes numpy arrays in memory order
            tpl[f"{k}.q_a"] = np.ascontiguousarray(qa, dtype=np.float32)
            tpl[f"{k}.q_b"] = np.ascontiguousarray(qb, dtype=np.float32)
        save_np(tpl, os.path.join(out, "templates.safetensors"))
        if args.traces_only:
            model = InterAug(cfg)
            load_inference_weights(model, os.path.join(out, "weights.safetensors"))
            model.eval()
        else:
            wanted = args.split or DEFAULT_SPLITS.get(name, list(splits))
            wanted = ["random"] + [s for s in wanted if s != "random"]
            models, infos = {}, {}
            for split in wanted:
                ck = os.path.join(CACHE, f"{name}-{split}.ckpt")
                committed = os.path.join(CHECKPOINTS, f"{name}-{split}.ckpt")
                if not os.path.exists(ck) and os.path.exists(committed):
                    # a run that did not finish in one session resumes from the committed copy
                    os.makedirs(CACHE, exist_ok=True)
                    shutil.copyfile(committed, ck)
                    print(f"{name} {split}: resuming from {committed}", flush=True)
                cfg_s = config_for(cfg, name, split)
                m, info = train(cfg_s, ds, pairs, splits[split][0], budget_for(name, split, args.budget_min),
                                log=lambda x: print(x, flush=True), checkpoint=ck, lr=LR_PEAK[name],
                                recipe=recipe_for(name, split))
                if split == "random":
                    # the shipped model's MLP2 is refit for generation (train.fit_prior); the
                    # other splits' models are only evaluated on retargeting, which it leaves be
                    info["prior"] = fit_prior(m, dataset.with_zero_bone_rule(
                        ds, pairs, parents, quality.zero_bone_rule(cfg_s)), splits[split][0])
                    print(f"{name} {split}: MLP2 refit {info['prior']}", flush=True)
                models[split], infos[split] = m, info
                print(name, split, evaluate(m, cfg_s, ds, pairs, splits[split][1]), flush=True)
            save_file(models["random"].inference_state_dict(), os.path.join(out, "weights.safetensors"))
            # traces from the saved (folded) weights, exactly what every other implementation loads
            model = InterAug(cfg)
            load_inference_weights(model, os.path.join(out, "weights.safetensors"))
            model.eval()
            if not args.no_report:
                machine = f"{cpu_name()}, {infos['random']['machine']}"
                summary = report.write(os.path.join(out, "REPORT.md"), cfg, ds, splits, models, infos,
                                       pairs, header_lines(cfg, ds, imesh_stats), machine,
                                       TRAINING_NOTES.get(name, ()))
                print(f"{name} summary: {json.dumps(summary)}", flush=True)
        n = write_traces(model, cfg, ds, pairs, os.path.join(out, "traces.safetensors"))
        print(f"{name}: {n} trace cases written", flush=True)
        n = write_traces(model, cfg, ds, pairs, os.path.join(out, "calibration.safetensors"),
                         calibration_cases(ds, pairs, parents, quality.zero_bone_rule(cfg)), inputs_only=True)
        print(f"{name}: {n} calibration cases written", flush=True)


if __name__ == "__main__":
    main()
