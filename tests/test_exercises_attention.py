"""The check of notebook 02's exercise: the solution passes it, plausible wrong answers fail."""

import pytest
import torch
from solutions import attention as solutions

from zipdpl.exercises.attention import check_soft_argmax


def _soft_argmax_on_grid(maps, temperature, xs, ys):
    k, h, w = maps.shape
    weights = torch.softmax(maps.reshape(k, h * w) / temperature, -1).reshape(k, h, w)
    return torch.stack([(weights.sum(1) * xs).sum(-1), (weights.sum(2) * ys).sum(-1)], -1)


def test_solution_passes(capsys):
    assert check_soft_argmax(solutions.my_soft_argmax)
    assert "[PASS]" in capsys.readouterr().out


def test_stub_is_not_done_yet(capsys):
    def stub(maps, temperature):
        raise NotImplementedError

    assert not check_soft_argmax(stub)
    assert "not done yet" in capsys.readouterr().out


def test_swapped_xy_fails(capsys):
    def yx(maps, temperature):
        return solutions.my_soft_argmax(maps, temperature).flip(-1)

    assert not check_soft_argmax(yx)
    assert "(y, x)" in capsys.readouterr().out


def test_off_by_half_a_pixel_fails(capsys):
    def corner_grid(maps, temperature):
        _, h, w = maps.shape
        xs = torch.arange(w, dtype=maps.dtype) / w
        ys = torch.arange(h, dtype=maps.dtype) / h
        return _soft_argmax_on_grid(maps, temperature, xs, ys)

    assert not check_soft_argmax(corner_grid)
    assert "half a pixel" in capsys.readouterr().out


def test_linspace_grid_fails(capsys):
    def linspace_grid(maps, temperature):
        _, h, w = maps.shape
        xs = torch.linspace(0, 1, w, dtype=maps.dtype)
        ys = torch.linspace(0, 1, h, dtype=maps.dtype)
        return _soft_argmax_on_grid(maps, temperature, xs, ys)

    assert not check_soft_argmax(linspace_grid)
    assert "u / (W - 1)" in capsys.readouterr().out


def test_temperature_ignored_fails():
    def no_temperature(maps, temperature):
        return solutions.my_soft_argmax(maps, 1.0)

    assert not check_soft_argmax(no_temperature)


def test_hard_argmax_fails():
    # A hard argmax agrees on one-hot maps at low temperature, not on random maps at temperature 1.
    def hard(maps, temperature):
        k, h, w = maps.shape
        i = maps.reshape(k, -1).argmax(-1)
        v, u = i // w, i % w
        return torch.stack([(u + 0.5) / w, (v + 0.5) / h], -1).to(maps.dtype)

    assert not check_soft_argmax(hard)


# --- the heatmap ----------------------------------------------------------------------------


def test_heatmap_solution_passes(capsys):
    from zipdpl.exercises.attention import check_heatmap

    assert check_heatmap(solutions.my_heatmap)
    assert "[PASS]" in capsys.readouterr().out


def _slip_heatmap(points, h, w, width, exponent=None, grid=0.5, swap=False, normalise=False):
    xs, ys = (torch.arange(w) + grid) / w, (torch.arange(h) + grid) / h
    x, y = (points[:, 1], points[:, 0]) if swap else (points[:, 0], points[:, 1])
    d2 = (xs[None, None] - x[:, None, None]) ** 2 + (ys[None, :, None] - y[:, None, None]) ** 2
    maps = torch.exp(-d2 / (2 * width**2 if exponent is None else exponent(width)))
    return maps / maps.sum((-2, -1), keepdim=True) if normalise else maps


@pytest.mark.parametrize(
    "slip, message",
    [
        (dict(exponent=lambda s: s**2), "exponent has 2 width^2"),
        (dict(exponent=lambda s: 2 * s), "not the variance"),
        (dict(grid=0.0), "pixel centres"),
        (dict(swap=True), "x goes along columns"),
        (dict(normalise=True), "peaks at 1"),
    ],
    ids=["no 2 in the exponent", "width as variance", "corner grid", "x and y swapped", "sum 1"],
)
def test_heatmap_slips_fail_and_are_named(slip, message, capsys):
    from zipdpl.exercises.attention import check_heatmap

    assert not check_heatmap(lambda p, h, w, s: _slip_heatmap(p, h, w, s, **slip))
    assert message in capsys.readouterr().out


def test_the_heatmap_reference_is_zipdpls_heatmap():
    """The check's pixel-by-pixel Gaussian agrees with zipdpl.attention.heatmap (two
    computations), so a learner who matches one matches the other."""
    from zipdpl.attention import heatmap
    from zipdpl.exercises.attention import HEATMAP_CASES, _reference_heatmap

    for points, h, w in HEATMAP_CASES:
        for width in (0.05, 0.15, 0.3):
            mine = heatmap(points[None].double(), (h, w), width)[0]
            assert (mine - _reference_heatmap(points, h, w, width)).abs().max() < 1e-12
