"""A learning-rate warm-up: Adam's lr rising linearly to ``lr`` over the first epochs, then held.

Not in the paper (it trains at Adam's constant rate); issue 26 names it among the settings that
may make the training seeds agree. Measured and not adopted (docs/research-log.md, "A
learning-rate warm-up, with eight points": -7 and +2 bags on two seeds, paired). Adam's first
steps are taken on second-moment estimates from a handful of batches, and at the recipe's rate
(3e-3, three times Adam's default) they can throw a seed's weights far from where another seed's
go; a warm-up keeps those steps short (Goyal et al., "Accurate, large minibatch SGD", 2017, Sec.
2.2; Liu et al., "On the variance of the adaptive learning rate and beyond", 2020). The rate in
epoch e (0-based) of a warm-up over W epochs is

    lr_e = lr x (e + 1) / W   for e < W,      lr_e = lr   afterwards

set at the start of each epoch (epochs, not batches, are counted, as for alpha). The initial
weights and the batches are the seed's, as without the warm-up, so runs pair seed by seed.

    python -m zipdpl warmup-lr --warmup-epochs 15 --variant D --data data/demos --seed 0 \\
        --out out/train/D_warmup                    # any flag of python -m zipdpl train

    train(tc, hooks=warmup_hooks(15))               # zipdpl.train.train
"""

import sys

from zipdpl.checks import check_int
from zipdpl.train import Hooks, TrainConfig


def warmup_lr(tc: TrainConfig, epoch: int, warmup_epochs: int) -> float:
    """Adam's learning rate in ``epoch`` of a warm-up over ``warmup_epochs`` (module docstring)."""
    return tc.lr * min(1.0, (epoch + 1) / warmup_epochs)


def warmup_hooks(warmup_epochs: int) -> Hooks:
    """``zipdpl.train.Hooks`` with a warm-up over ``warmup_epochs`` epochs (at least 1)."""
    check_int("warmup_epochs", warmup_epochs, 1, what="epochs")
    return Hooks(
        lr=lambda tc, epoch: warmup_lr(tc, epoch, warmup_epochs),
        settings={"lr_schedule": "warmup", "warmup_epochs": warmup_epochs},
    )


def main(argv=None) -> int:
    """``python -m zipdpl warmup-lr --warmup-epochs W`` and any flag of ``train``."""
    from zipdpl import train_cli

    p = train_cli.parser("python -m zipdpl warmup-lr", __doc__.split("\n")[0])
    p.add_argument(
        "--warmup-epochs",
        type=int,
        required=True,
        metavar="W",
        help="epochs over which Adam's lr rises linearly to --lr (then constant)",
    )

    def make_hooks(tc, a):
        if a.warmup_epochs > tc.epochs:
            raise ValueError(
                f"--warmup-epochs {a.warmup_epochs}: longer than the run (--epochs {tc.epochs}); "
                "expected at most --epochs"
            )
        return warmup_hooks(a.warmup_epochs)

    return train_cli.main(argv, p=p, make_hooks=make_hooks)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
