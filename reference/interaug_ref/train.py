"""Training on the augmented CMU dataset (paper §3.3 losses; Adam, cosine learning rate over a time budget, batch 16, resumable)."""
from __future__ import annotations

import os
import platform
import time

import numpy as np
import torch

from . import data, dataset, quality
from .model import LOSS_WEIGHTS, InterAug, loss


#: times each uniform scaling appears per epoch (default; a recipe may change it)
UNIFORM_REPEAT = 10


def full_recipe(recipe=None):
    """The recipe of a training run: the loss weights (`model.LOSS_WEIGHTS`' keys),
    `uniform_repeat` and `zero_bone_scale` (what B_s holds on a zero-length bone,
    `dataset.ZERO_BONE_RULES`), the defaults with `recipe`'s entries over them. A checkpoint
    records it, so a run cannot resume on another recipe (checkpoints from before the record
    were trained on the defaults)."""
    out = dict(LOSS_WEIGHTS, uniform_repeat=UNIFORM_REPEAT, zero_bone_scale="one")
    for k, v in (recipe or {}).items():
        if k not in out:
            raise ValueError(f"unknown recipe entry {k!r} (known: {', '.join(sorted(out))})")
        if k == "zero_bone_scale":
            if v not in dataset.ZERO_BONE_RULES:
                raise ValueError(f"zero_bone_scale {v!r}: one of {', '.join(dataset.ZERO_BONE_RULES)}")
            out[k] = v
        else:
            out[k] = int(v) if k == "uniform_repeat" else float(v)
    return out


def recipe_changes(recipe):
    """The entries of a full recipe that differ from the defaults, as `name value` text."""
    base = full_recipe()
    return ", ".join(f"{k} {v:g}" if not isinstance(v, str) else f"{k} {v}"
                     for k, v in recipe.items() if base[k] != v) or "defaults"


def _batches(idx, ds, batch, rng, uniform_repeat=UNIFORM_REPEAT):
    """Mini-batches of up to `batch` clips of one template each (clips of a template share T)."""
    by_t = {}
    for i in idx:
        # Uniform scalings are a tenth of the clips but carry the largest motion changes;
        # each appears `uniform_repeat` times per epoch so the decoders learn to follow B_s.
        reps = uniform_repeat if ds["label"][i].startswith("uniform") else 1
        by_t.setdefault(ds["template"][i], []).extend([i] * reps)
    out = []
    for items in by_t.values():
        items = list(rng.permutation(items))
        out += [items[k:k + batch] for k in range(0, len(items), batch)]
    return [out[k] for k in rng.permutation(len(out))]


def _tensors(ds, ids, templates):
    b_s = torch.tensor(np.stack([ds["b_s"][i] for i in ids]), dtype=torch.float32)
    qa = torch.tensor(np.stack([ds["q_a"][i] for i in ids]))
    qb = torch.tensor(np.stack([ds["q_b"][i] for i in ids]))
    qa_hat, qb_hat = templates[ds["template"][ids[0]]]
    n = len(ids)
    qa_hat = torch.tensor(qa_hat).unsqueeze(0).expand(n, -1, -1, -1)
    qb_hat = torch.tensor(qb_hat).unsqueeze(0).expand(n, -1, -1, -1)
    return b_s, qa_hat, qb_hat, qa, qb


@torch.no_grad()
def _probe(model, cfg, templates):
    """Progress check: B's mean bone-length ratio reached at uniform 0.8 / 1.2, zero latents."""
    was = model.training
    model.eval()
    qa_hat, qb_hat = templates["handshake"]
    qb_hat = torch.tensor(qb_hat).unsqueeze(0)
    lb = data.bone_lengths(qb_hat[0, 0].numpy().astype(np.float64), cfg["parents"])
    nz = lb > 1e-6
    out = []
    for s in (0.8, 1.2):
        b_s = torch.tensor(quality.uniform_bs(templates["handshake"][1], cfg["parents"], s,
                                              quality.zero_bone_rule(cfg))).unsqueeze(0)
        q, _ = model.retarget_b(torch.zeros(1, cfg["joints"], cfg["hidden"]), b_s, qb_hat)
        ratio = data.bone_lengths(q[0].numpy().astype(np.float64), cfg["parents"])[:, nz] / lb[nz]
        out.append(f"{s}: {ratio.mean():.3f}")
    model.train(was)
    return "bone ratio " + ", ".join(out)


#: BatchNorm momentum of ST-GCN3 (its running statistics are what inference uses)
BN_MOMENTUM = 0.05
#: clips of every other template added to ST-GCN3's BatchNorm batch statistics per step
BN_OTHERS = 4
#: clips per Adam step (one template per batch: clips of a template share T). Smaller
#: batches gave more steps for the same arithmetic, and the decoders learn faster per second.
BATCH = 16


def _others(ds, by_template, ids, rng):
    """B motions of BN_OTHERS training clips of each other template (ST-GCN3's BatchNorm)."""
    own = ds["template"][ids[0]]
    out = []
    for t, idx in by_template.items():
        if t == own or not idx:
            continue
        pick = rng.choice(idx, min(BN_OTHERS, len(idx)), replace=False)
        out.append(torch.tensor(np.stack([ds["q_b"][i] for i in pick])))
    return out


def _step(model, opt, ds, ids, templates, parents, by_template, rng, weights=LOSS_WEIGHTS):
    """One Adam step on the clips `ids`; returns the loss."""
    b_s, qa_hat, qb_hat, qa, qb = _tensors(ds, ids, templates)
    others = _others(ds, by_template, ids, rng)
    l, _ = loss(model.forward_train(b_s, qa_hat, qb_hat, qa, qb, others), b_s, qa, qb, parents, weights)
    opt.zero_grad()
    l.backward()
    # clip per top-level module: a global norm would let the large early KL
    # gradients of the encoders shrink the decoders' steps to nothing
    for sub in model.children():
        torch.nn.utils.clip_grad_norm_(sub.parameters(), 5.0)
    opt.step()
    return float(l.detach())


LR = 1e-3
LR_END = 3e-5
#: share of the budget at its end that trains with ST-GCN3's BatchNorm in inference mode
#: (running statistics fixed, as the saved weights and every implementation use them).
#: Before it, a batch holds one template (plus BN_OTHERS clips of each other one), so
#: BatchNorm normalises with batch statistics that lean towards that template, and G-GRU2
#: learns on a c_B that inference never produces. On cmu25-paper after 180 minutes, A's
#: E_r on the test clips (c_B from the target motions) was 2.20 mm with training-mode
#: batch statistics and 4.99 mm with the running statistics (the template's: 3.43 mm).
#: Recomputing the running statistics over the training clips made it worse (5.71 mm):
#: the network has to learn to work with fixed ones.
BN_FREEZE_SHARE = 0.1
#: peak learning rate of the frozen-BatchNorm phase (its own cosine to LR_END)
FREEZE_LR = 3e-4
#: share of the budget spent on the uniform scalings only (before the full mix)
WARMUP_SHARE = 0.15


def _lr(frac, peak=LR):
    """Cosine decay from `peak` to LR_END over the budget (frac = elapsed / budget)."""
    frac = min(max(frac, 0.0), 1.0)
    return LR_END + 0.5 * (peak - LR_END) * (1.0 + np.cos(np.pi * frac))


def train(cfg, ds, templates, train_idx, budget_s, seed=0, log=print, checkpoint=None,
          checkpoint_every_s=120.0, lr=LR, recipe=None, init_from=None):
    """Train for `budget_s` seconds of training time (warm-up included), resumable.

    `recipe` overrides loss weights and the uniform scalings' repeat (`full_recipe`).

    `init_from` (a checkpoint path) makes the run a fine-tune: a new run (fresh optimiser,
    its own budget and recipe) that starts from that checkpoint's weights, all of it in the
    frozen-BatchNorm phase (the weights it starts from end in it) with no warm-up, the
    learning rate a cosine from `min(lr, FREEZE_LR)`. The checkpoint and the returned info
    record what it started from; a fine-tune resumes from its own checkpoint as any run.

    Training time is the CPU time of this process (`time.process_time`, all its threads),
    not the wall clock: on a machine shared with other work a budget stretches in wall time
    and stays the same schedule (the same number of steps for the same threads). The
    checkpoints of sittings before this rule counted wall-clock seconds (REPORT.md says
    which).

    The learning rate follows a cosine over the budget, so a budget is a schedule, not
    only a stop. With `checkpoint` (a path), the model, optimiser, RNG states and the
    training time used so far are saved every `checkpoint_every_s` and at the end; an
    existing checkpoint is resumed (the budget counts the time of every sitting).
    """
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    recipe = full_recipe(recipe)
    if quality.zero_bone_rule(cfg) != recipe["zero_bone_scale"]:
        raise ValueError(f"the recipe's zero_bone_scale is {recipe['zero_bone_scale']!r}, the "
                         f"config's {quality.zero_bone_rule(cfg)!r}")
    # every clip's B_s under the recipe's zero-length bone rule (the dataset keeps them at 1)
    ds = dataset.with_zero_bone_rule(ds, templates, cfg["parents"], recipe["zero_bone_scale"])
    weights = {k: recipe[k] for k in LOSS_WEIGHTS}
    model = InterAug(cfg)
    for m in model.stgcn3.modules():
        if isinstance(m, torch.nn.BatchNorm1d):
            m.momentum = BN_MOMENTUM
    opt = torch.optim.Adam(model.parameters(), lr=LR)
    parents = cfg["parents"]
    used = 0.0          # training seconds of earlier sittings
    history, epoch, warm_epochs, sittings = [], 0, 0, 1
    threads = {torch.get_num_threads()}   # torch threads of every sitting that trained
    base = None         # what a fine-tune started from
    if init_from is not None:
        ck0 = torch.load(init_from, weights_only=False)
        base = {"checkpoint": os.path.basename(init_from), "seconds": ck0["seconds"],
                "epochs": ck0["epoch"], "recipe": full_recipe(ck0.get("recipe"))}
        if base["recipe"]["zero_bone_scale"] != recipe["zero_bone_scale"]:
            raise ValueError(f"{init_from} was trained on the zero_bone_scale rule "
                             f"{base['recipe']['zero_bone_scale']!r}, not {recipe['zero_bone_scale']!r}")
        if checkpoint is None or not os.path.exists(checkpoint):
            model.load_state_dict(ck0["model"])
            log(f"[{cfg['name']}] fine-tune from {init_from} ({ck0['seconds'] / 60:.1f} min, "
                f"epoch {ck0['epoch']})")
    if checkpoint is not None and os.path.exists(checkpoint):
        ck = torch.load(checkpoint, weights_only=False)
        had = full_recipe(ck.get("recipe"))
        if (ck.get("init_from") or {}).get("checkpoint") != (base or {}).get("checkpoint"):
            raise ValueError(f"{checkpoint} started from {ck.get('init_from')}, not {base}: "
                             "move it away to train anew")
        if had != recipe:
            raise ValueError(f"{checkpoint} was trained on the recipe {recipe_changes(had)}, "
                             f"not {recipe_changes(recipe)}: move it away to train anew")
        model.load_state_dict(ck["model"])
        opt.load_state_dict(ck["opt"])
        torch.set_rng_state(ck["torch_rng"])
        rng.bit_generator.state = ck["np_rng"]
        used, history, epoch = ck["seconds"], ck["loss"], ck["epoch"]
        warm_epochs = ck.get("warm_epochs", 0)
        sittings = ck.get("sittings", 1) + (1 if used < budget_s else 0)
        threads = set(ck.get("threads", [])) | (threads if used < budget_s else set())
        log(f"[{cfg['name']}] resumed {checkpoint}: {used:.0f} s of {budget_s:.0f} s used, "
            f"epoch {epoch}")

    t0 = time.process_time()
    last_ck = time.time()

    def elapsed():
        return used + time.process_time() - t0

    def save():
        if checkpoint is None:
            return
        tmp = checkpoint + ".tmp"
        torch.save({"model": model.state_dict(), "opt": opt.state_dict(),
                    "torch_rng": torch.get_rng_state(), "np_rng": rng.bit_generator.state,
                    "seconds": elapsed(), "loss": history, "epoch": epoch,
                    "warm_epochs": warm_epochs, "sittings": sittings,
                    "threads": sorted(threads), "recipe": recipe, "init_from": base}, tmp)
        os.replace(tmp, checkpoint)

    uniform_idx = [i for i in train_idx if ds["label"][i].startswith("uniform")]
    by_template = {}
    for i in train_idx:
        by_template.setdefault(ds["template"][i], []).append(i)
    freeze_at = 0.0 if base is not None else (1.0 - BN_FREEZE_SHARE) * budget_s
    warmup_share = 0.0 if base is not None else WARMUP_SHARE

    def lr_now():
        if elapsed() < freeze_at:
            return _lr(elapsed() / budget_s, lr)
        return _lr((elapsed() - freeze_at) / max(budget_s - freeze_at, 1e-9), min(FREEZE_LR, lr))

    while elapsed() < budget_s:
        warm = elapsed() < warmup_share * budget_s
        frozen = elapsed() >= freeze_at
        # warm-up on the uniform scalings only: on the full mix the decoders first settle on
        # the template (most clips change one bone a little) and are slow to leave it
        model.train()
        if frozen:
            for m in model.stgcn3.modules():
                if isinstance(m, torch.nn.BatchNorm1d):
                    m.eval()
        tot, nb = 0.0, 0
        for ids in _batches(uniform_idx if warm else train_idx, ds, BATCH, rng, recipe["uniform_repeat"]):
            if not frozen and elapsed() >= freeze_at:
                break   # the frozen-BatchNorm phase starts with a new epoch
            for g in opt.param_groups:
                g["lr"] = lr_now()
            tot += _step(model, opt, ds, ids, templates, parents, by_template, rng, weights)
            nb += 1
            if time.time() - last_ck > checkpoint_every_s:
                save()
                last_ck = time.time()
            if elapsed() >= budget_s:
                break
        epoch += 1
        warm_epochs += warm
        history.append(tot / max(nb, 1))
        log(f"[{cfg['name']}] {'warm-up ' if warm else ''}{'frozen-BN ' if frozen else ''}"
            f"epoch {epoch} loss {history[-1]:.5f} "
            f"lr {lr_now():.1e} ({elapsed():.0f} / {budget_s:.0f} s); "
            f"{_probe(model, cfg, templates)}")
    save()
    model.eval()
    return model, {"epochs": epoch, "warmup_epochs": warm_epochs, "sittings": sittings, "seconds": elapsed(),
                   "loss": history, "recipe": recipe, "init_from": base,
                   "machine": f"{platform.processor() or platform.machine()}, "
                              f"torch threads {'/'.join(map(str, sorted(threads))) or 'not recorded'}, "
                              f"torch {torch.__version__}"}


def evaluate(model, cfg, ds, templates, test_idx):
    """Retargeting with zero latents (B_s given) against the InteractionMesh targets: mean
    E_r, E_b and JPD over `test_idx` in mm (`quality.metrics` defines them)."""
    model.eval()
    ds = dataset.with_zero_bone_rule(ds, templates, cfg["parents"], quality.zero_bone_rule(cfg))
    m = np.mean([quality.metrics(*quality.retarget(model, *templates[ds["template"][i]], ds["b_s"][i]),
                                 np.asarray(ds["q_a"][i], np.float64), np.asarray(ds["q_b"][i], np.float64),
                                 cfg["parents"], cfg["contact_pairs"]) for i in test_idx], axis=0)
    return {"E_r_mm": float(m[0]), "E_b_mm": float(m[3]), "JPD_mm": float(m[4]), "cases": len(test_idx)}


#: MLP2 refit (ours, after the main schedule): steps, batch, learning rate (cosine to
#: PRIOR_LR_END) and the weight of the out-of-range penalty below.
PRIOR_STEPS, PRIOR_BATCH, PRIOR_LR, PRIOR_LR_END, PRIOR_RANGE_W = 6000, 256, 1e-3, 1e-5, 3.0


def fit_prior(model, ds, train_idx, seed=0):
    """Refit MLP2 so that B_s decoded from z_s ~ N(0, I) is distributed like the training
    clips' B_s (generation, MODEL.md §5), in place; returns a summary.

    Trained only as the VAE decoder of the main schedule, MLP2 decoded nearly every prior
    sample to the mean skeleton (cmu25-paper: mean bone scale 0.997 ± 0.014 over 512 seeds,
    the training clips 1.000 ± 0.053): the posterior of a VAE over a few hundred skeletons
    leaves most of N(0, I) to the mean. This phase keeps the decoder it starts from (a fresh
    MLP2 collapsed to one skeleton) and minimises, over MLP2's parameters only:

    * the energy distance between a batch of decoded prior samples and a batch of training
      B_s (2·E|x−y| − E|x−x'| − E|y−y'|, Euclidean over the J−1 bone scales), which is zero
      only when the two distributions are equal;
    * PRIOR_RANGE_W × how far a decoded scale leaves the training range of its bone (the
      energy distance alone put 3 % of the samples past 1.25 and 0.75, scales the decoders
      never saw).

    MLP1 and everything else is untouched, so retargeting and adaptation do not change. The
    phase is deterministic (its own generators, seeded) and is not in the checkpoint: it
    reruns from the checkpoint of the main schedule in about half a minute."""
    gen = torch.Generator().manual_seed(seed)
    bs = torch.tensor(np.stack([np.asarray(ds["b_s"][i]) for i in train_idx]), dtype=torch.float32)
    lo, hi = bs.min(0).values, bs.max(0).values
    params = [p for lin in model.mlp2 for p in lin.parameters()]
    opt = torch.optim.Adam(params, lr=PRIOR_LR)
    d_z = model.cfg["skeleton_latent"]
    t0 = time.process_time()
    model.train()
    for it in range(PRIOR_STEPS):
        for g in opt.param_groups:
            g["lr"] = PRIOR_LR_END + 0.5 * (PRIOR_LR - PRIOR_LR_END) * (1.0 + np.cos(np.pi * it / PRIOR_STEPS))
        x = model.decode_bs(torch.randn(PRIOR_BATCH, d_z, generator=gen))
        y = bs[torch.randint(0, len(bs), (PRIOR_BATCH,), generator=gen)]
        energy = 2 * torch.cdist(x, y).mean() - torch.cdist(x, x).mean() - torch.cdist(y, y).mean()
        out_of_range = (torch.relu(x - hi) + torch.relu(lo - x)).sum(-1).mean()
        loss = energy + PRIOR_RANGE_W * out_of_range
        opt.zero_grad()
        loss.backward()
        opt.step()
    model.eval()
    return {"steps": PRIOR_STEPS, "seconds": time.process_time() - t0, "energy": float(energy.item())}
