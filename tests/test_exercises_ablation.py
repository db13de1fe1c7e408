"""Notebook 08's exercises: the solutions pass their checks, and plausible wrong answers fail."""

import math

from solutions import ablation as solutions

from zipdpl.exercises.ablation import check_standard_error, check_variant
from zipdpl.model import VARIANTS


def test_standard_error(capsys):
    assert check_standard_error(solutions.my_standard_error)
    wrong = {
        "percent": lambda k, n: (100 * k / n, math.sqrt(k / n * (1 - k / n) / n)),
        "n - 1": lambda k, n: (k / n, math.sqrt(k / n * (1 - k / n) / max(n - 1, 1))),
        "variance": lambda k, n: (k / n, k / n * (1 - k / n) / n),
        "not a pair": lambda k, n: k / n,
    }
    for name, fn in wrong.items():
        assert not check_standard_error(fn), name
    out = capsys.readouterr().out
    assert "percent" in out and "trials - 1" in out and "square root" in out


def test_stub_is_not_done_yet(capsys):
    def stub(k, n):
        raise NotImplementedError

    assert not check_standard_error(stub)
    assert "not done yet" in capsys.readouterr().out


def test_variant(capsys):
    cfg = solutions.my_variant()
    assert check_variant(cfg)
    assert check_variant(solutions.my_variant)  # the function itself, as the notebook passes it
    mine = {"name": "D+num_points=8", "seed": 0, "success": {"i": 0.5, "all": 0.2}}
    d = {"name": "D", "seed": 0, "success": {"i": 0.9, "all": 0.8}}
    result = {"name": "D+num_points=8", "rows": [mine], "baseline": [d], "verdict": "D > it"}
    assert check_variant(cfg, result)
    assert not check_variant(VARIANTS["B"])
    assert not check_variant("D")
    assert not check_variant(cfg, {**result, "name": "D"})
    assert not check_variant(cfg, {**result, "rows": [{**mine, "success": {"i": 50.0}}]})
    assert not check_variant(cfg, {**result, "baseline": None})  # a lone number: no verdict
    assert not check_variant(cfg, {**result, "baseline": [{**d, "name": "B"}]})
    assert not check_variant(cfg, mine)  # one row, not experiment's result

    def stub():
        raise NotImplementedError

    assert not check_variant(stub)
    out = capsys.readouterr().out
    assert "not done yet" in out
    assert "model B itself" in out and "not for your variant" in out
    assert "not in [0, 1]" in out and "D's beside" in out and "not model D" in out
