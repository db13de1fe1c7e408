"""Checks for the exercises of notebooks/02_soft_argmax_attention.ipynb (spatial soft argmax,
the heatmaps of the predicted attention points).

``check_soft_argmax`` runs the learner's soft argmax against ``zipdpl.attention.SpatialSoftArgmax``
on maps whose answer is known (one bright pixel, at the corners too), on random maps, on
non-square maps (which tell x from y) and at several temperatures; ``check_heatmap`` runs the
learner's heatmap against the Gaussian written out here, pixel by pixel, on square and non-square
maps and several widths. Each prints PASS or FAIL with what was wrong::

    from zipdpl.exercises.attention import check_heatmap, check_soft_argmax
    check_soft_argmax(my_soft_argmax)   # my_soft_argmax(maps (K, H, W), temperature) -> (K, 2)
    check_heatmap(my_heatmap)           # my_heatmap(points (K, 2), h, w, width) -> (K, H, W)
"""

import math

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


# --- the heatmap around a predicted attention point ------------------------------------------


def _reference_heatmap(points, h, w, width):
    """exp(-((X(u) - x)^2 + (Y(v) - y)^2) / (2 width^2)) at every pixel centre, one loop per
    pixel (X(u) = (u + 0.5) / W, Y(v) = (v + 0.5) / H): (K, H, W), float64."""
    out = torch.empty(len(points), h, w, dtype=torch.float64)
    for k, (x, y) in enumerate(points.double().tolist()):
        for v in range(h):
            for u in range(w):
                d2 = ((u + 0.5) / w - x) ** 2 + ((v + 0.5) / h - y) ** 2
                out[k, v, u] = math.exp(-d2 / (2 * width**2))
    return out


def _heatmap_slips(points, h, w, width) -> dict:
    """What the usual slips give: {name: maps (K, H, W)}."""
    p = points.double()
    xs = (torch.arange(w, dtype=torch.float64) + 0.5) / w
    ys = (torch.arange(h, dtype=torch.float64) + 0.5) / h
    d2 = (ys[:, None] - p[:, 1, None, None]) ** 2 + (xs[None] - p[:, 0, None, None]) ** 2
    corner_x, corner_y = torch.arange(w) / w, torch.arange(h) / h
    d2_corner = (corner_y[:, None] - p[:, 1, None, None]) ** 2
    d2_corner = d2_corner + (corner_x[None] - p[:, 0, None, None]) ** 2
    swapped = (ys[:, None] - p[:, 0, None, None]) ** 2 + (xs[None] - p[:, 1, None, None]) ** 2
    gauss = torch.exp(-d2 / (2 * width**2))
    return {
        "exp(-d^2 / width^2): width is the standard deviation, the exponent has 2 width^2": (
            torch.exp(-d2 / width**2)
        ),
        "exp(-d^2 / (2 width)): width is the standard deviation, not the variance": torch.exp(
            -d2 / (2 * width)
        ),
        "the pixel grid u / W; the convention is pixel centres (u + 0.5) / W": torch.exp(
            -d2_corner / (2 * width**2)
        ),
        "x compared with the rows and y with the columns: x goes along columns (u), y along "
        "rows (v)": torch.exp(-swapped / (2 * width**2)),
        "normalised to sum 1; the heatmap peaks at 1 (it weights feature maps, it is not a "
        "distribution)": gauss / gauss.sum(dim=(-2, -1), keepdim=True),
    }


HEATMAP_CASES = [  # (points (K, 2), H, W): on pixel centres, between them, at the border
    (torch.tensor([[8.5 / 16, 3.5 / 16], [0.3, 0.71], [0.0, 1.0]]), 16, 16),
    (torch.tensor([[0.2, 0.8], [0.95, 0.05]]), 6, 10),
]


def check_heatmap(fn) -> bool:
    """Check ``fn(points, h, w, width)``: points (K, 2) as (x, y) in [0, 1] -> (K, H, W) Gaussians
    exp(-d^2 / (2 width^2)) on the pixel centres, d in image units.

    Graded on: points on pixel centres, between them and at the border; square 16 x 16 and
    non-square 6 x 10 maps; widths 0.05, 0.15 and 0.3; agreement with the Gaussian computed pixel
    by pixel to 1e-6 (a test checks that ``zipdpl.attention.heatmap`` gives the same).
    """

    def body(fn):
        for points, h, w in HEATMAP_CASES:
            for width in (0.05, 0.15, 0.3):
                want = _reference_heatmap(points, h, w, width)
                got = fn(points.clone(), h, w, width)
                if not isinstance(got, torch.Tensor):
                    raise CheckFailed(f"expected a torch.Tensor, got {type(got).__name__}")
                where = f"{len(points)} points on {h} x {w} maps, width {width}"
                try:
                    expect_close(f"heatmap({where})", got, want, atol=1e-6)
                except CheckFailed as e:
                    hint = ""
                    if tuple(got.shape) == tuple(want.shape):
                        for slip, maps in _heatmap_slips(points, h, w, width).items():
                            if (got.double() - maps).abs().max() < 1e-6:
                                hint = f" Hint: this looks like {slip}."
                                break
                    raise CheckFailed(str(e) + hint) from None

    return run_check("heatmap (K, 2) -> (K, H, W)", fn, body)
