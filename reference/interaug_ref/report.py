"""fixtures/<model>/REPORT.md: training record and motion quality (see quality.py)."""
from __future__ import annotations

import numpy as np

from . import quality as Q
from .train import recipe_changes

# Targets of the model-quality issue; REPORT.md marks each figure against them.
RATIO_TOL = {0.75: 0.02, 0.9: 0.02, 1.1: 0.02, 1.25: 0.02, 0.65: 0.05, 1.35: 0.05}
BONE_MAX_MM, ZERO_BONE_MM, ACCEL_MAX = 10.0, 5.0, 1.1
RANDOM_ER_MM, RANDOM_EB_MM, RANDOM_JPD_MM = 3.6, 0.9, 4.7


def mark(ok):
    return "yes" if ok else "**no**"


def train_rows(splits, infos):
    lines = ["| split | train clips | test clips | epochs (uniform-only warm-up + full mix) | "
             "training time | sittings | recipe (against `train.full_recipe()`) |",
             "|---|---|---|---|---|---|---|"]
    for split, info in infos.items():
        tr, te = splits[split]
        lines.append(f"| {split} | {len(tr)} | {len(te)} | {info['warmup_epochs']} + "
                     f"{info['epochs'] - info['warmup_epochs']} | {info['seconds'] / 60:.1f} min | "
                     f"{info.get('sittings', 1)} | {recipe_changes(info['recipe'])} |")
    return lines + [""]


def write(path, cfg, ds, splits, models, infos, templates, header_lines, machine, notes=()):
    """models: {split: trained model}; 'random' is the shipped one; `notes`: lines on this
    model's training history printed under the training table."""
    model = models["random"]
    parents = cfg["parents"]

    def cfg_of(split):
        """The config of a split's model: its recipe's zero-length bone rule."""
        return dict(cfg, zero_bone_scale=infos[split]["recipe"]["zero_bone_scale"])

    L = list(header_lines)
    L += ["## Training", ""] + train_rows(splits, infos)
    L += [f"Machine: {machine}. Budgets are training time, the CPU time of the training process (a cosine learning-rate schedule "
          "over the budget); a run resumes from its checkpoint in `reference/.cache/`.", ""]
    L += [line for n in notes for line in (n, "")]
    L += ["## Quality (float path, zero latents, against the InteractionMesh targets)", "",
          "Methods: **network** = retargeting through the model (G-GRU1 → ST-GCN3 → G-GRU2); "
          "**template** = the unchanged template (doing nothing); **naive** = B's template "
          "re-posed with the asked bone lengths, every bone keeping its template direction "
          "(root trajectory kept), A unchanged. E_r and E_b average A and B (E_b over bones "
          "with length; A against its own lengths, B against the target lengths); JPD over "
          f"the contact pairs {cfg['contact_pairs']} ([A joint, B joint]). The fixed-point "
          "runtime adds at most the bounds of `tests/tests/quantized.rs` (E_r ≤ 0.3 mm).", ""]
    res, n = Q.split_table(model, cfg, ds, templates, splits["random"][1])
    L += Q.table_lines("### Random split, all test clips", res, n)
    net, tpl = res["network"], res["template"]
    L += [f"Targets: E_r ≤ {RANDOM_ER_MM} mm: {mark(net[0] <= RANDOM_ER_MM)}; "
          f"E_b ≤ {RANDOM_EB_MM} mm: {mark(net[3] <= RANDOM_EB_MM)}; "
          f"JPD ≤ {RANDOM_JPD_MM} mm: {mark(net[4] <= RANDOM_JPD_MM)}; "
          f"A's E_r below the template's A: {mark(net[1] < tpl[1])}; "
          f"beats naive on E_r and JPD: {mark(net[0] < res['naive'][0] and net[4] < res['naive'][4])}.", ""]
    res_u, n_u = Q.split_table(model, cfg, ds, templates, splits["random"][1],
                               only=lambda lab: lab.startswith("uniform"))
    L += Q.table_lines("### Random split, uniform-scale test clips only", res_u, n_u)
    L += [f"Target: E_r ≤ 0.5 × the template's: "
          f"{mark(res_u['network'][0] <= 0.5 * res_u['template'][0])} "
          f"({res_u['network'][0] / max(res_u['template'][0], 1e-9):.2f} ×).", ""]
    if "cross-scale" in models:
        res_c, n_c = Q.split_table(models["cross-scale"], cfg_of("cross-scale"), ds, templates, splits["cross-scale"][1])
        L += Q.table_lines("### Cross-scale split (trained on scales 0.95–1.05, tested on ≤ 0.85 "
                           "and ≥ 1.15)", res_c, n_c)
        L += [f"Targets: E_r below the template's: {mark(res_c['network'][0] < res_c['template'][0])}; "
              f"E_b below the template's: {mark(res_c['network'][3] < res_c['template'][3])}.", ""]
    cross = [s for s in models if s.startswith("cross-") and s != "cross-scale"]
    if cross:
        L += ["### Cross-interaction (trained on three templates, tested on all clips of the fourth)", "",
              "| held out | clips | network E_r | template E_r | naive E_r | network E_b | template E_b "
              "| naive E_b | network JPD | template JPD | naive JPD |", "|---|" + "---|" * 10]
        for s in cross:
            r, n_x = Q.split_table(models[s], cfg_of(s), ds, templates, splits[s][1])
            L.append(f"| {s[6:]} | {n_x} | " + " | ".join(
                f"{r[m][k]:.2f}" for k in (0, 3, 4) for m in ("network", "template", "naive")) + " |")
        L += ["", "No bar is set for this split yet (a held-out interaction is a motion the "
              "decoders never saw).", ""]
    missing = [s for s in splits if s not in models]
    if missing:
        L += [f"Not trained for this report: {', '.join(missing)}.", ""]

    # B follows B_s
    ratios = Q.ratio_table(model, cfg, templates)
    rule = Q.zero_bone_rule(cfg)
    zero_rule = ("zero-length bones stay at 1" if rule == "one" else
                 "zero-length bones take their parent joint's scale (`dataset.ZERO_BONE_RULES`)")
    L += ["### Does B follow B_s?", "",
          "B's mean bone-length ratio reached (over frames and bones with length) for a uniform "
          f"scale asked; {zero_rule}. Target: within 2 % at 0.75–1.25, 5 % at "
          "0.65 and 1.35 (outside the training range).", "",
          "| template | " + " | ".join(f"{s:.2f}" for s in Q.RATIO_SCALES) + " |",
          "|---|" + "---|" * len(Q.RATIO_SCALES)]
    all_ok = True
    for t, row in ratios.items():
        cells = []
        for s, r in zip(Q.RATIO_SCALES, row):
            ok = abs(r / s - 1) <= RATIO_TOL[s]
            all_ok &= ok
            cells.append(f"{r:.3f}" + ("" if ok else " ✗"))
        L.append(f"| {t} | " + " | ".join(cells) + " |")
    L += ["", f"All within their tolerance: {mark(all_ok)} (✗ marks a miss).", ""]

    rows, bmax, bstd, bnames, nz = Q.bone_keeping(model, cfg, templates)
    worst_len = max(r[2] for r in rows)
    worst_zero = max(r[4] for r in rows)
    L += ["### Do B's bones keep their length?", "",
          "Network output as it comes (no projection), uniform scales "
          f"{', '.join(str(s) for s in Q.BONE_SCALES)}, every frame. Targets: each bone with "
          f"length within {BONE_MAX_MM:.0f} mm of its asked length, zero-length bones within "
          f"{ZERO_BONE_MM:.0f} mm of 0.", "",
          "| template | scale | max \\|length − asked\\| (mm) | the same from frame 1 on | mean "
          "(mm) | largest within-clip std (mm) | largest zero-length bone (mm) | the same from "
          "frame 1 on |",
          "|---|---|---|---|---|---|---|---|"]
    for t, s, e, sd, z, e1, em, z1 in rows:
        L.append(f"| {t} | {s:.1f} | {e:.1f} | {e1:.1f} | {em:.1f} | {sd:.1f} | {z:.1f} | {z1:.1f} |")
    L += ["", "Frame 0 is emitted after a single cell step from H⁰ = z = 0; the columns "
          "'from frame 1 on' show how much of the worst case is that frame (in frame 0 "
          + ("the joints at the end of a zero-length bone cannot follow B_s" if rule == "one" else
             "the joints at the end of a zero-length bone under the root cannot follow B_s")
          + ": see \"Still smooth?\").", "",
          f"Worst bone error {worst_len:.1f} mm: {mark(worst_len <= BONE_MAX_MM)}; worst "
          f"zero-length bone {worst_zero:.1f} mm: {mark(worst_zero <= ZERO_BONE_MM)}.", "",
          "Per bone, over all templates and these scales (mm):", "",
          "| bone | template length > 0 | max error | max within-clip std |", "|---|---|---|---|"]
    for k, name in enumerate(bnames):
        L.append(f"| {name} | {'yes' if nz[k] else 'no'} | {bmax[k]:.1f} | {bstd[k]:.1f} |")
    L.append("")

    sm = Q.smoothness(model, cfg, templates, ds)
    worst = max(max(r[2], r[3]) for r in sm)
    worst_late = max(max(r[4], r[5]) for r in sm)
    worst_target = max(max(r[6], r[7]) for r in sm)
    k = Q.SETTLED_FROM
    shift = Q.first_frame_shift(cfg, ds, templates)
    L += ["### Still smooth?", "",
          "Mean joint acceleration of the output ÷ the template's (1.0 = as smooth), over the "
          f"whole clip (the target, ≤ {ACCEL_MAX}) and from frame {k} on (without the start-up "
          "frames, where the first cell step from H⁰ = 0 lands off the motion and the next "
          "steps pull it back); beside them the same whole-clip ratio of the InteractionMesh "
          "target of that scaling (A and B) and of the naive baseline's B.", "",
          f"| template | scale | A | B | A from frame {k} | B from frame {k} | target A | target B | naive B |",
          "|---|---|---|---|---|---|---|---|---|"]
    L += [f"| {r[0]} | {r[1]:.2f} | " + " | ".join(f"{x:.3f}" for x in r[2:]) + " |" for r in sm]
    L += ["", f"Worst {worst:.3f}: {mark(worst <= ACCEL_MAX)}; from frame {k} on "
          f"{worst_late:.3f}; the InteractionMesh targets themselves reach {worst_target:.3f}.", "",
          "Two things bound this figure whatever the weights. A body scaled by s moves its "
          "joints about s times as far, so a faithful B at 1.25 accelerates about 1.25 times "
          "as much as the template (the targets' column). And with zero latents the first "
          "output frame is one cell step from H⁰ = 0, where A·H·W_gᵀ = 0, so joint j's first Δ "
          "depends only on its own inputs (s_j, q̂⁰_j, q̂^{T−1}_j, MODEL.md §2–3): the root "
          + ("(s_0 = 1) and the joints at the end of a zero-length bone (scale 1, as in training), "
             if rule == "one" else
             "(s_0 = 1) and the joints at the end of a zero-length bone on the root (their "
             "parent's scale, 1), ")
          + f"{shift['joints']} joints, emit the same first frame for every B_s, "
          f"while the targets move B's root by {shift['min']:.0f}–{shift['max']:.0f} mm in "
          "frame 0 at scales 0.75 and 1.25. The network's B jumps there in frame 1, which "
          "is most of its excess over the whole clip.", ""]

    gen = Q.generation(model, cfg, templates)
    gen_many = Q.generation(model, cfg, templates, seeds=range(1, 1025))
    train_spread = Q.training_spread(ds, splits["random"][0], nz)
    prior = infos["random"].get("prior")
    L += ["### Generation: MLP2's sampled skeletons", "",
          "Mean bone scale (bones with length) of B_s decoded from z_s of seeds 1–64 and "
          "1–1024 (docs/SAMPLER.md), beside the training clips' B_s. About 10 % of the "
          "training clips are uniform scalings (0.75–1.25) and the rest change one bone, "
          "so 64 seeds hold only a handful of whole-body changes and their spread varies "
          "from one set of seeds to the next; the 1024 seeds show the distribution.", "",
          "| | mean | std | min | max | 5 % | 95 % |", "|---|---|---|---|---|---|---|",
          Q.stats_line("MLP2, seeds 1–64", gen), Q.stats_line("MLP2, seeds 1–1024", gen_many),
          Q.stats_line("training clips", train_spread), ""]
    if prior:
        L += [f"MLP2 was refit for generation after the main schedule (`train.fit_prior`: "
              f"{prior['steps']} steps, {prior['seconds']:.0f} s of CPU time); retargeting "
              f"and adaptation do not use it.", ""]
    with open(path, "w") as f:
        f.write("\n".join(L))
    ratio_arr = np.array(list(ratios.values()))
    return {"random": {k: [round(float(x), 2) for x in v] for k, v in res.items()},
            "uniform": {k: [round(float(x), 2) for x in v] for k, v in res_u.items()},
            "ratio_min_max": {str(s): [round(float(ratio_arr[:, i].min()), 3), round(float(ratio_arr[:, i].max()), 3)]
                              for i, s in enumerate(Q.RATIO_SCALES)},
            "bone_worst_mm": round(float(worst_len), 1), "zero_bone_worst_mm": round(float(worst_zero), 1),
            "accel_worst": round(float(worst), 3), "accel_worst_settled": round(float(worst_late), 3),
            "generation": [round(float(x), 3) for x in (gen.mean(), gen.std(), gen.min(), gen.max())],
            "generation_1024": [round(float(x), 3) for x in (gen_many.mean(), gen_many.std(), gen_many.min(), gen_many.max())]}
