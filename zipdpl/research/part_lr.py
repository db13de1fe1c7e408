"""Some of the model's parts at a multiple of Adam's learning rate, the rest at the rate.

Not in the paper (one rate for the whole model). Issue 26 asks that g_p flatten within the run
(falling by under 2 % over its last fifth). In the recipe's logs g_p comes down in two drops
between plateaus (about 13e-3, then 5e-3, then 2.7e-3), the second late in the run or not at
all (on training seeds 2 and 3 at epochs 115-130 of the 150; the shipped D's seed 0 stays on the
plateau): where it falls in the last fifth, the fall there is 35-45 %. Trained on alone from a
run's end (``python -m zipdpl alone --modules tactile_head,tactile_reading_decoder,
tactile_decoder``), the layers that draw the predicted tactility from the LSTM's state come to
where the whole model goes: much of g_p's late learning is in its own layers. Adam's steps do
not grow with a term's weight (each parameter's step is normalised by its gradient's size), and
only g_p trains those layers, so ``--tactile-weight`` cannot speed them; a rate of their own can.
In epoch e the named parts' rate is

    lr_e x scale        (the rest: lr_e, the recipe's or a schedule's)

The initial weights and the batches are the seed's, as without it, so runs pair seed by seed;
with ``--scale 1`` the run is the recipe's to the bit. Measured in docs/research-log.md ("The
tactility's layers at three times the rate": the drop comes within the run on both seeds, but
late; not adopted).

    python -m zipdpl part-lr --modules tactile_head,tactile_reading_decoder,tactile_decoder \\
        --scale 3 --variant D --data data/demos --seed 0 --out out/train/D_tac3  # train's flags

    train(tc, hooks=part_hooks(["tactile_head"], 3.0))      # zipdpl.train.train
"""

import sys

from zipdpl.checks import check_positive_float
from zipdpl.train import Hooks


def part_names(modules) -> list[str]:
    """``modules`` (a list, or names separated by commas) as a list of names; refuses an empty
    one."""
    names = [m.strip() for m in (modules.split(",") if isinstance(modules, str) else modules)]
    if not names or not all(names):
        raise ValueError(f"modules: expected the names of the model's parts, got {modules!r}")
    return names


def part_parameters(model, modules) -> list:
    """The parameters of ``model``'s submodules ``modules`` (``part_names``), each once, in the
    model's order; a clear error for a part the model lacks or one without parameters.
    ``part_groups`` and zipdpl/research/alone.py pick their parts here."""
    names = part_names(modules)
    parts = {n for n, _ in model.named_modules() if n}
    for n in names:
        if n not in parts:
            top = ", ".join(n for n, _ in model.named_children())
            raise ValueError(f"modules: {n!r} is not a part of this model; its parts: {top}")
    chosen = {id(p) for n in names for p in model.get_submodule(n).parameters()}
    if not chosen:
        raise ValueError(f"modules: {', '.join(names)} hold no parameters")
    return [p for p in model.parameters() if id(p) in chosen]


def part_groups(model, modules, scale: float) -> list[dict]:
    """Adam's parameter groups: the parameters of ``model``'s submodules ``modules`` at
    ``scale`` times the rate, every other parameter at the rate, each parameter once."""
    fast = part_parameters(model, modules)
    chosen = {id(p) for p in fast}
    rest = [p for p in model.parameters() if id(p) not in chosen]
    return [{"params": rest, "lr_scale": 1.0}, {"params": fast, "lr_scale": scale}]


def part_hooks(modules, scale: float) -> Hooks:
    """``zipdpl.train.Hooks`` with ``modules`` (a list, or names separated by commas) at
    ``scale`` (> 0) times Adam's rate."""
    names = part_names(modules)
    scale = check_positive_float("scale", scale)
    return Hooks(
        groups=lambda model: part_groups(model, names, scale),
        settings={"part_lr_modules": ",".join(names), "part_lr_scale": scale},
    )


def main(argv=None) -> int:
    """``python -m zipdpl part-lr --modules M,... --scale X`` and any flag of ``train``."""
    from zipdpl import train_cli

    p = train_cli.parser("python -m zipdpl part-lr", __doc__.split("\n")[0])
    p.add_argument("--modules", required=True, help="the model's parts at the scaled rate")
    p.add_argument(
        "--scale",
        type=float,
        required=True,
        metavar="X",
        help="their rate is --lr x X (the rest: --lr)",
    )
    return train_cli.main(argv, p=p, make_hooks=lambda tc, a: part_hooks(a.modules, a.scale))


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
