"""Checks for the exercise of notebooks/02_soft_argmax_attention.ipynb (spatial soft argmax).

The check runs the learner's soft argmax against ``zipdpl.attention.SpatialSoftArgmax`` on maps
whose answer is known (one bright pixel, at the corners too), on random maps, on non-square maps
(which tell x from y) and at several temperatures, then prints PASS or FAIL with what was wrong::

    from zipdpl.exercises.attention import check_soft_argmax
    check_soft_argmax(my_soft_argmax)   # my_soft_argmax(maps (K, H, W), temperature) -> (K, 2)
"""

import torch

from zipdpl.attention import SpatialSoftArgmax
from zipdpl.exercises import CheckFailed, expect_close, run_check

TEMPERATURES = (1.0, 0.1, 1e-3)


def _cases():
    """(name, maps (K, H, W)) pairs, float64."""
    one_hot = torch.zeros(4, 6, 10, dtype=torch.float64)  # H = 6 rows, W = 10 columns
    for k, (v, u) in enumerate([(0, 0), (5, 9), (1, 7), (4, 2)]):
        one_hot[k, v, u] = 5.0
    g = torch.Generator().manual_seed(0)
    return [
        ("one bright pixel per map, 6 x 10 (incl. corners)", one_hot),
        ("random maps, 8 x 8", torch.randn(3, 8, 8, generator=g, dtype=torch.float64)),
        ("random maps, 5 x 12", torch.randn(2, 5, 12, generator=g, dtype=torch.float64)),
        ("one map, 16 x 16", torch.randn(1, 16, 16, generator=g, dtype=torch.float64)),
    ]


def _diagnose(got, want, h, w) -> str:
    """Name a common mistake from how the learner's points differ from zipdpl's."""
    got, want = got.double(), want.double()
    if got.shape != want.shape:
        return ""
    if (got.flip(-1) - want).abs().max() < 1e-6:
        return " Hint: the points are (y, x); return (x, y): x along columns, y along rows."
    half = torch.tensor([0.5 / w, 0.5 / h], dtype=torch.float64)
    if (got + half - want).abs().max() < 1e-6:
        return " Hint: off by half a pixel; the centre of pixel u is (u + 0.5) / W, not u / W."
    # u / (W - 1): x' = (x W - 0.5) / (W - 1)
    size = torch.tensor([w, h], dtype=torch.float64)
    if w > 1 and h > 1 and (got - (want * size - 0.5) / (size - 1)).abs().max() < 1e-6:
        return " Hint: this is the grid u / (W - 1); the convention is pixel centres (u + 0.5) / W."
    return ""


def check_soft_argmax(fn) -> bool:
    """Check ``fn(maps, temperature)``: maps (K, H, W) -> points (K, 2) as (x, y) in [0, 1].

    Graded on: one-hot maps at known pixels, corners included (the pixel-centre convention),
    random maps, non-square maps (x is the column, y the row), temperatures 1, 0.1 and 0.001;
    agreement with ``SpatialSoftArgmax`` to 1e-6.
    """

    def body(fn):
        for name, maps in _cases():
            k, h, w = maps.shape
            for temperature in TEMPERATURES:
                want = SpatialSoftArgmax(temperature)(maps[None])[0]  # (K, 2)
                got = fn(maps.clone(), temperature)
                if not isinstance(got, torch.Tensor):
                    raise CheckFailed(f"expected a torch.Tensor, got {type(got).__name__}")
                try:
                    expect_close(f"{name}, temperature {temperature}", got, want, atol=1e-6)
                except CheckFailed as e:
                    raise CheckFailed(str(e) + _diagnose(got, want, h, w)) from None

    return run_check("soft argmax (K, H, W) -> (K, 2)", fn, body)
