"""Which part of a trained model keeps a loss term falling: more epochs with only some parts.

    python -m zipdpl alone --checkpoint runs/D/checkpoint.pt --modules image_decoder --epochs 20

Not in the paper, and not a change to the method: a measurement, like ``probe``. Issue 26 asks
that training run until the predictive terms have flattened (g_i and g_p falling by under 2 %
over the last fifth of the run), and after the recipe's 150 epochs g_i still falls 6-8 % there.
Is it the paper's image decoder that learns slowly (the transposed convolutions that draw the
predicted image from the heatmap-weighted features, Fig. 2 of the paper; only g_i trains them),
or the layers it draws from (the CNN, the attention points, the LSTM), which every term trains?

From a run's checkpoint (the weights it trains on, its alpha; a run of the recipe's loop, since a
study's hooks are not replayed), two arms train on for N epochs over the run's demos at the run's
learning rate, with the same windows and the same input noise (one generator seed for both):

- ``whole``: every parameter, from the run's own Adam state: the run as if it went on;
- ``alone``: only the named modules (``--modules image_decoder``), with a fresh Adam; every other
  parameter stays as the run left it, to the bit.

If the alone arm's term comes down within a few epochs to a floor near where the run ended, the
named part was already near its best for the rest of the model, and what keeps the term falling
is the rest of the model learning. Measured in docs/research-log.md ("What keeps the predictive
terms falling").
"""

import argparse
import copy
import dataclasses
import json
import sys
from pathlib import Path

from zipdpl.checks import check_int
from zipdpl.cli import as_flag, parser_flags
from zipdpl.research.part_lr import part_names, part_parameters

TERMS = ("image", "tactile", "points", "joints")  # g_i, g_p, g_f, g_a as the trainer logs them


def run_config(ckpt: dict, path, data=None):
    """The ``TrainConfig`` a run's checkpoint was trained with (``data``: its demos elsewhere)."""
    from zipdpl.train import TrainConfig

    if "optimizer" not in ckpt or "train_config" not in ckpt:
        raise ValueError(
            f"{path}: expected a run's checkpoint (with its optimizer state, e.g. "
            "runs/D/checkpoint.pt); a released checkpoint keeps only the weights"
        )
    fields = {f.name for f in dataclasses.fields(TrainConfig)}
    study = sorted(set(ckpt["train_config"]) - fields)  # a study's hooks (zipdpl.train.Hooks)
    if study:
        raise ValueError(
            f"{path}: a run of a study ({', '.join(study)}: settings the trainer does not "
            "know); expected a run of the recipe's loop, the only one the arms train on with"
        )
    given = dict(ckpt["train_config"])
    given["betas"] = tuple(given["betas"])
    over = given.get("overrides", {})  # JSON has lists where the config has tuples
    given["overrides"] = {k: tuple(v) if isinstance(v, list) else v for k, v in over.items()}
    if data is not None:
        given["data"] = str(data)
    given["device"] = "cpu"  # the arms train here (``train_arm``), whichever device the run had
    return TrainConfig(**given)


def train_arm(ckpt: dict, tc, train_set, modules, epochs: int, seed: int) -> tuple:
    """One arm from the run's checkpoint ``ckpt``: every parameter from the run's Adam state
    (``modules`` None), or only ``modules`` with a fresh Adam; returns (its rows, the model)."""
    import torch

    from zipdpl.checkpoint import config_from_dict
    from zipdpl.model import DeepPredictiveModel
    from zipdpl.train import train_epoch, update_parts

    model = DeepPredictiveModel(config_from_dict(ckpt["config"]))
    model.load_state_dict(ckpt.get("weights_in_training", ckpt["model"]))
    if modules is None:
        opt = torch.optim.Adam(model.parameters(), lr=tc.lr, betas=tc.betas)
        opt.load_state_dict(copy.deepcopy(ckpt["optimizer"]))  # Adam steps its state in place
    else:
        params = part_parameters(model, modules)
        for p in model.parameters():
            p.requires_grad_(False)
        for p in params:
            p.requires_grad_(True)
        opt = torch.optim.Adam(params, lr=tc.lr, betas=tc.betas)
    gen = torch.Generator().manual_seed(seed)  # the same windows and noise in both arms
    net, forward, loss = update_parts(tc, model)  # the run's precision and compilation, as train's
    rows = []
    for epoch in range(epochs):
        model.train()
        terms = train_epoch(
            tc, net, opt, train_set, gen, ckpt["alpha"], tc.loss_weights(), forward, loss
        )
        rows.append({"epoch": epoch, **terms})
    return rows, model


def train_on(checkpoint, modules, epochs: int = 20, data=None, seed: int = 0) -> dict:
    """The two arms of the module docstring, ``epochs`` each: {"whole": rows, "alone": rows,
    "modules", "trained" (the alone arm's parameter count), "end": the run's last log row or
    None}; a row is {"epoch", term: the epoch's mean} as in the trainer's log."""
    from zipdpl.checkpoint import config_from_dict, load_checkpoint
    from zipdpl.model import DeepPredictiveModel
    from zipdpl.train import LOG, _datasets, _setup, read_log

    check_int("epochs", epochs, 1, what="epochs")
    check_int("seed", seed, 0)
    ckpt = load_checkpoint(checkpoint)
    tc = run_config(ckpt, checkpoint, data)
    names = part_names(modules)
    part_parameters(DeepPredictiveModel(config_from_dict(ckpt["config"])), names)  # before the arms
    _setup(tc)
    train_set, _ = _datasets(tc)
    found = [f.name for f in train_set.files]
    if found != list(ckpt["train_files"]):
        raise ValueError(
            f"{tc.data}: expected the run's {len(ckpt['train_files'])} training demos "
            f"({ckpt['train_files'][0]}, ...), found {len(found)} others; --data names their folder"
        )
    whole, _ = train_arm(ckpt, tc, train_set, None, epochs, seed)
    alone, model = train_arm(ckpt, tc, train_set, names, epochs, seed)
    trained = sum(p.numel() for p in model.parameters() if p.requires_grad)
    log = Path(checkpoint).parent / LOG
    end = read_log(log)[-1] if log.exists() else None
    return {"modules": names, "trained": trained, "whole": whole, "alone": alone, "end": end}


def format_alone(res: dict) -> str:
    """The two arms' terms epoch by epoch, beside the run's last epoch."""
    terms = [t for t in TERMS if t in res["whole"][0]]
    head = "epoch | " + " | ".join(f"{t}: whole / alone" for t in terms)
    lines = [f"alone: {', '.join(res['modules'])} ({res['trained']:,} parameters)", head]
    if res["end"] is not None:
        lines.append("run's last | " + " | ".join(f"{res['end'][t]:.5g}" for t in terms))
    for w, a in zip(res["whole"], res["alone"], strict=True):
        cells = [f"{w[t]:.5g} / {a[t]:.5g}" for t in terms]
        lines.append(f"{w['epoch']} | " + " | ".join(cells))
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m zipdpl alone", description=__doc__.split("\n")[0])
    p.add_argument("--checkpoint", required=True, help="a run's checkpoint.pt (not a released one)")
    p.add_argument("--modules", required=True, help="the parts trained alone: image_decoder,...")
    p.add_argument("--epochs", type=int, default=20, help="epochs per arm (%(default)s)")
    p.add_argument("--data", default=None, help="the run's demos, if not where it found them")
    p.add_argument("--seed", type=int, default=0, help="the arms' windows and noise (%(default)s)")
    p.add_argument("--json", default=None, help="write both arms' rows here (JSON)")
    a = p.parse_args(argv)
    try:
        if a.json:
            from zipdpl.atomic import check_writable

            check_writable("--json", a.json)
        res = train_on(a.checkpoint, a.modules, a.epochs, a.data, a.seed)
    except (ValueError, FileNotFoundError) as e:
        p.error(as_flag(str(e), parser_flags(p)))
    print(format_alone(res))
    if a.json:
        from zipdpl.atomic import write_text

        write_text(a.json, json.dumps(res, indent=1))
        print(f"wrote {a.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
