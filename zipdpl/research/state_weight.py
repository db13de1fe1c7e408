"""A heavier weight on one bag state's demonstrations: each epoch draws its windows W times.

Not in the paper (its 36 taught patterns each count once). Every run of the recipe is slow in
state (iii): teacher-forced, its pace there is 0.74-0.79 of the expert's on unseen seeds and 0.86
on the (iii) demonstrations it was trained on, where (i) is followed at 0.98 (docs/research-log.md,
"What the commands read in (iii)"). The (iii) demonstrations are fitted worse than the others;
weighting them is the cheapest remedy, and beside it more (iii) demonstrations (a data folder, no
code) tell the weight from the data. Measured and not adopted (docs/research-log.md, "A heavier
weight on (iii), and more (iii) demonstrations": weight 2 gave +3, +1, 0 and -5 bags on four
training seeds, paired): the model does not steer by the bend, so the weight only fits its
profile closer.

With ``{"iii": 2}`` each (iii) demonstration gives its windows twice in every epoch: its share
of g rises from 1/3 to 1/2 of the windows. The windows are drawn as the recipe draws them
(``zipdpl.train.window_starts``), over the demonstrations repeated; with the recipe's 100-tick
windows and ``window_to_end`` the two windows of a 200-tick demo are fixed (the first at tick 0,
the last ending where the motion ends), so a repeat is the same window with its own noise draw: a
weight on the loss, not new data. The initial weights are the seed's as without it; the batches
are not (more windows per epoch).

    python -m zipdpl state-weight --weight iii=2 --variant D --data data/demos --seed 0 \\
        --out out/train/D_iii2                     # any flag of python -m zipdpl train

    train(tc, hooks=state_weight_hooks({"iii": 2}))     # zipdpl.train.train
"""

import sys

import torch

from zipdpl.checks import check_int
from zipdpl.sim.bag_states import BAG_STATES
from zipdpl.train import Hooks, TrainConfig, epoch_windows, window_starts


class _Repeated:
    """The three things ``window_starts`` reads of a dataset, for ``index`` (demo indices,
    repeats included)."""

    def __init__(self, dataset, index: torch.Tensor):
        self.length = dataset.length
        self.motion_ticks = [dataset.motion_ticks[i] for i in index.tolist()]
        self._n = len(index)

    def __len__(self):
        return self._n


def weighted_windows(tc: TrainConfig, dataset, gen: torch.Generator, weights: dict) -> tuple:
    """One epoch's (items, starts) with each demo of state s drawn ``weights.get(s, 1)`` times
    (module docstring). Whole sequences (``tc.window`` None) are repeated the same way."""
    repeats = torch.tensor([weights.get(s, 1) for s in dataset.bag_states])
    index = torch.arange(len(dataset)).repeat_interleave(repeats)  # (sum of repeats,)
    if tc.window is None:
        return index[torch.randperm(len(index), generator=gen)], None
    items, starts = window_starts(_Repeated(dataset, index), tc.window, gen, tc.window_to_end)
    return index[items], starts


def parse_weights(text: str) -> dict:
    """``"iii=2"`` or ``"ii=2,iii=3"`` -> {state: integer weight >= 1}."""
    weights = {}
    for item in text.split(","):
        state, sep, value = item.strip().partition("=")
        if not sep or state not in BAG_STATES:
            raise ValueError(
                f"--weight: {item!r} is not STATE=W with STATE one of {', '.join(BAG_STATES)}"
            )
        try:
            weights[state] = int(value)
        except ValueError:
            raise ValueError(f"--weight: {item!r}: W must be an integer >= 1") from None
    return weights


def state_weight_hooks(weights: dict) -> Hooks:
    """``zipdpl.train.Hooks`` whose epochs draw each state's windows ``weights[state]`` times."""
    for state, w in weights.items():
        if state not in BAG_STATES:
            raise ValueError(f"state_weights: unknown bag state {state!r}; expected one of "
                             f"{', '.join(BAG_STATES)}")  # fmt: skip
        check_int(f"state_weights[{state!r}]", w, 1)
    if all(w == 1 for w in weights.values()):
        return Hooks(windows=epoch_windows)  # the recipe itself
    text = ",".join(f"{s}={weights[s]}" for s in BAG_STATES if weights.get(s, 1) != 1)
    return Hooks(
        windows=lambda tc, dataset, gen: weighted_windows(tc, dataset, gen, weights),
        settings={"state_weights": text},
    )


def main(argv=None) -> int:
    """``python -m zipdpl state-weight --weight STATE=W`` and any flag of ``train``."""
    from zipdpl import train_cli

    p = train_cli.parser("python -m zipdpl state-weight", __doc__.split("\n")[0])
    p.add_argument(
        "--weight",
        required=True,
        metavar="STATE=W",
        help="draw that bag state's windows W times an epoch, e.g. iii=2 (comma-separated)",
    )

    def make_hooks(tc, a):
        return state_weight_hooks(parse_weights(a.weight))

    return train_cli.main(argv, p=p, make_hooks=make_hooks)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
