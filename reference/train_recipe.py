"""Train (or resume) one model's split (random unless --split) on a given recipe into a given
checkpoint, as make_fixtures.py would with that recipe in its RECIPE (LR_PEAK, BUDGET_MIN,
seed 0), without writing any fixture: for a run on a recipe that does not ship yet. It
prints the split's test figures (network, template, naive) at the end.

usage: python3 reference/train_recipe.py MODEL CHECKPOINT RECIPE_JSON [--threads N]
                                          [--init-from CKPT --budget-min M --lr LR]
e.g.   python3 reference/train_recipe.py cmu25-paper reference/.cache/cmu25-paper-random.next.ckpt \\
           '{"uniform_repeat": 20, "zero_bone_scale": "parent"}'

With --init-from the run is a fine-tune of that checkpoint's weights (`train.train`'s
`init_from`: fresh optimiser, frozen BatchNorm throughout, no warm-up) for --budget-min
minutes at a peak learning rate of --lr (at most `train.FREEZE_LR`); it prints the random
split's test figures at the end.
"""
import argparse
import json
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import torch  # noqa: E402

import make_fixtures as MF  # noqa: E402
from interaug_ref import data, dataset, quality  # noqa: E402
from interaug_ref.train import train  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("model", choices=list(MF.MODELS))
    ap.add_argument("checkpoint")
    ap.add_argument("recipe", type=json.loads)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--split", default="random", help="the split to train (dataset.splits)")
    ap.add_argument("--init-from", default=None, help="fine-tune this checkpoint's weights")
    ap.add_argument("--budget-min", type=float, default=None, help="training minutes (default BUDGET_MIN)")
    ap.add_argument("--lr", type=float, default=None, help="peak learning rate (default LR_PEAK)")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    pairs, names, parents = data.load_pairs()
    ds = dataset.build(os.path.join(MF.CACHE, "dataset.npz"))
    splits = dataset.splits(ds)
    cfg = MF.config_with_rule(MF.make_config(args.model, names, parents), args.recipe)
    m, info = train(cfg, ds, pairs, splits[args.split][0], MF.budget_for(args.model, args.split, args.budget_min),
                    log=lambda x: print(x, flush=True), checkpoint=args.checkpoint,
                    lr=args.lr or MF.LR_PEAK[args.model], recipe=args.recipe, init_from=args.init_from)
    print(f"{args.model}: {info['seconds'] / 60:.1f} min of training, {info['epochs']} epochs", flush=True)
    res, n = quality.split_table(m, cfg, ds, pairs, splits[args.split][1])
    print(json.dumps({"split": args.split, "clips": n,
                      **{k: dict(zip(quality.METRIC_NAMES, map(float, v))) for k, v in res.items()}}), flush=True)


if __name__ == "__main__":
    main()
