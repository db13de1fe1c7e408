"""Burn-in: each training window starts from the LSTM state a trial has at that tick.

Not in the paper (it trains whole sequences), measured and not adopted (docs/research-log.md,
"burn-in"). The recipe trains on windows (``TrainConfig.window``), each from a zero LSTM state; in
a trial the LSTM runs the whole 10 s from tick 0, so windows never show it a state older than
``window`` ticks. With burn-in the model first runs teacher-forced, without gradient, over the
demo's ticks before the window (from tick 0, with the same input noise), and the window starts
from the state it reached. "Burn-in" as in recurrent replay (Kapturowski et al., R2D2, 2019).

    python -m zipdpl burn-in --variant D --data data/demos --seed 0 --out out/train/D_burn_in
                                                    # any flag of python -m zipdpl train

    from zipdpl.research.burn_in import burn_in_hooks
    train(tc, hooks=burn_in_hooks(tc))              # zipdpl.train.train
"""

import torch

from zipdpl.data import DemoDataset, add_noise
from zipdpl.train import Batch, Hooks, TrainConfig


@torch.no_grad()
def burn_in_state(model, dataset: DemoDataset, idx, starts, noise, gen, device) -> tuple:
    """The LSTM state (h, c), each (1, B, hidden), at each window's start: the model run
    teacher-forced, without gradient, over ticks 0 .. start-1 of its demo (zero where the window
    starts at tick 0). ``noise``: (image, joints) std, as the window's; drawn from ``gen``."""
    hidden = model.cfg.hidden
    h = torch.zeros(1, len(idx), hidden, device=device)  # (1, B, hidden)
    c = torch.zeros_like(h)
    for j in torch.nonzero(starts > 0).flatten().tolist():
        s = int(starts[j])
        seq = dataset.batch(idx[j : j + 1])  # the whole demo, (1, T, ...)
        pre = {k: v[:, :s] for k, v in seq.items()}  # ticks 0 .. s-1
        pre = add_noise(pre, *noise, generator=gen)
        pre = {k: v.to(device) for k, v in pre.items()}
        tactile = pre["tactile"] if model.cfg.use_tactile else None
        out = model(pre["image"], tactile, pre["joints"])
        h[:, j], c[:, j] = out.state[0][:, 0], out.state[1][:, 0]
    return h, c


def forward_with_burn_in(model, batch: Batch):
    """The forward hook: teacher forcing over the window, from ``burn_in_state``."""
    x = batch.inputs
    device = x["joints"].device
    state = burn_in_state(
        model, batch.dataset, batch.items, batch.starts, batch.noise, batch.generator, device
    )
    tactile = x["tactile"] if model.cfg.use_tactile else None
    return model(x["image"], tactile, x["joints"], state)


def burn_in_hooks(tc: TrainConfig) -> Hooks:
    """``zipdpl.train.Hooks`` that train ``tc`` with burn-in; it needs windows."""
    if tc.window is None:
        raise ValueError(
            "burn-in: needs windows (--window; window = None trains whole sequences from tick 0)"
        )
    return Hooks(forward=forward_with_burn_in, settings={"burn_in": True})


def main(argv=None) -> int:
    """``python -m zipdpl burn-in`` and any flag of ``python -m zipdpl train``."""
    from zipdpl import train_cli

    p = train_cli.parser("python -m zipdpl burn-in", __doc__.split("\n")[0])
    return train_cli.main(argv, p=p, make_hooks=lambda tc, a: burn_in_hooks(tc))
