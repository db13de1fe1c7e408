"""A step decay: Adam's lr at ``lr`` until an epoch, then at ``lr x factor`` to the end.

Not in the paper (it trains at Adam's constant rate). Issue 26 asks that training run until the
predictive terms have flattened (g_i and g_p falling by under 2 % over the last fifth of the run)
within 20 minutes of this machine, and at the recipe's constant rate they still fall 6-10 % there
after 150 epochs. A drop of the rate part-way (the step schedule of He et al., "Deep residual
learning", 2016, Sec. 3.4: the rate divided by 10 when the error plateaus) lets the weights
settle within the run's budget. The rate in epoch e (0-based) is

    lr_e = lr            for e < D,      lr_e = lr x factor   from epoch D on

set at the start of each epoch (epochs, not batches, are counted, as for alpha). The initial
weights and the batches are the seed's, as without it, so runs pair seed by seed. Measured
(docs/research-log.md, "A step decay of the learning rate").

    python -m zipdpl step-lr --decay-epoch 90 --factor 0.1 --variant D --data data/demos \\
        --seed 0 --out out/train/D_step               # any flag of python -m zipdpl train

    train(tc, hooks=step_hooks(90, 0.1))              # zipdpl.train.train
"""

import sys

from zipdpl.checks import check_int, check_positive_float
from zipdpl.train import Hooks, TrainConfig


def step_lr(tc: TrainConfig, epoch: int, decay_epoch: int, factor: float) -> float:
    """Adam's learning rate in ``epoch`` of a step decay at ``decay_epoch`` (module docstring)."""
    return tc.lr * (factor if epoch >= decay_epoch else 1.0)


def step_hooks(decay_epoch: int, factor: float) -> Hooks:
    """``zipdpl.train.Hooks`` with the rate multiplied by ``factor`` (in (0, 1]) from
    ``decay_epoch`` (at least 1) on."""
    check_int("decay_epoch", decay_epoch, 1, what="epochs")
    factor = check_positive_float("factor", factor)
    if factor > 1:
        raise ValueError(f"factor: expected a decay, a number in (0, 1], got {factor!r}")
    return Hooks(
        lr=lambda tc, epoch: step_lr(tc, epoch, decay_epoch, factor),
        settings={"lr_schedule": "step", "decay_epoch": decay_epoch, "decay_factor": factor},
    )


def main(argv=None) -> int:
    """``python -m zipdpl step-lr --decay-epoch D --factor F`` and any flag of ``train``."""
    from zipdpl import train_cli

    p = train_cli.parser("python -m zipdpl step-lr", __doc__.split("\n")[0])
    p.add_argument(
        "--decay-epoch",
        type=int,
        required=True,
        metavar="D",
        help="the first epoch (0-based) at the decayed rate",
    )
    p.add_argument(
        "--factor",
        type=float,
        default=0.1,
        metavar="F",
        help="the rate from epoch D on is --lr x F (default %(default)s)",
    )

    def make_hooks(tc, a):
        if a.decay_epoch >= tc.epochs:
            raise ValueError(
                f"--decay-epoch {a.decay_epoch}: the run has epochs 0-{tc.epochs - 1} (--epochs "
                f"{tc.epochs}); expected at most {tc.epochs - 1}"
            )
        return step_hooks(a.decay_epoch, a.factor)

    return train_cli.main(argv, p=p, make_hooks=make_hooks)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
