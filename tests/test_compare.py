"""The seed-aware comparison of two models (zipdpl/compare.py), against computations done here
another way: Student's t from printed tables, an interval by hand, the committed ablation's E whose
one seed at 40 of 90 undoes a difference that pooling the trials calls certain."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from zipdpl.compare import compare, compare_models, seed_variance, t_cdf, t_quantile

ROWS = Path(__file__).resolve().parents[1] / "data" / "sample" / "ablation"


def _row(name, seed, per_state, n=30):
    """A result row with ``per_state`` successes of ``n`` trials in (i), (ii), (iii)."""
    succ = dict(zip(("i", "ii", "iii"), per_state, strict=True))
    return {
        "name": name,
        "seed": seed,
        "trials_per_state": n,
        "successes": {**succ, "all": sum(per_state)},
        "success": {**{k: v / n for k, v in succ.items()}, "all": sum(per_state) / (3 * n)},
    }


def _runs(name, per_seed):
    return [_row(name, s, counts) for s, counts in enumerate(per_seed)]


def test_t_quantiles_match_the_printed_tables():
    # two-sided 95 % (and one 90 %) critical values of Student's t, from any statistics table
    table = {1: 12.7062, 2: 4.3027, 3: 3.1824, 4: 2.7764, 5: 2.5706, 10: 2.2281, 30: 2.0423}
    for df, want in table.items():
        assert t_quantile(0.975, df) == pytest.approx(want, abs=1e-4), df
    assert t_quantile(0.95, 5) == pytest.approx(2.0150, abs=1e-4)
    assert t_quantile(0.975, 1e7) == pytest.approx(1.95996, abs=1e-4)  # the normal's
    # between whole degrees of freedom (Welch's are not whole): the CDF by numerical integration
    df, x = 2.5, 1.7
    grid = np.linspace(-200, x, 2_000_001)
    pdf = math.gamma((df + 1) / 2) / (math.sqrt(df * math.pi) * math.gamma(df / 2))
    pdf = pdf * (1 + grid**2 / df) ** (-(df + 1) / 2)
    assert t_cdf(x, df) == pytest.approx(np.trapezoid(pdf, grid), abs=2e-4)
    assert t_cdf(-x, df) == pytest.approx(1 - t_cdf(x, df))
    with pytest.raises(ValueError, match="t_quantile"):
        t_quantile(0.3, 2)


def test_an_interval_by_hand():
    # per-seed rates 0.9, 0.8, 0.7 against 0.6, 0.5, 0.4 in state (i): equal variances (0.01)
    # and equal seed counts make Welch's degrees of freedom whole, 2 (3 - 1) = 4, so
    # d = 0.3, se = sqrt(0.01 / 3 + 0.01 / 3), interval d +- 2.7764 se (the table's t)
    a = _runs("P", [(27, 0, 0), (24, 0, 0), (21, 0, 0)])
    b = _runs("Q", [(18, 0, 0), (15, 0, 0), (12, 0, 0)])
    c = compare(a, b, "P", "Q", state="i")
    se = math.sqrt(0.01 / 3 + 0.01 / 3)
    assert c.difference == pytest.approx(0.3)
    assert c.interval == pytest.approx((0.3 - 2.776445 * se, 0.3 + 2.776445 * se), abs=1e-6)
    assert c.verdict == "P > Q" and c.significant
    assert c.rates_a == pytest.approx((0.9, 0.8, 0.7))
    assert str(c).startswith("P - Q in (i): +30.0 points (95 % interval +7.3 to +52.7): P > Q")
    # the other way round: the same interval, mirrored, and the same verdict
    back = compare(b, a, "Q", "P", state="i")
    assert back.interval == pytest.approx((-c.interval[1], -c.interval[0]))
    assert back.verdict == "P > Q"


def test_one_seed_far_off_undoes_what_pooled_trials_call_certain():
    # the ablation of 2026-12-18 (the four-point recipe): D opened 90, 85, 78 of 90; E 78, 40, 76
    d = _runs("D", [(30, 30, 30), (30, 30, 25), (30, 23, 25)])
    e = _runs("E", [(30, 23, 25), (26, 0, 14), (30, 21, 25)])
    # pooling each model's 270 trials under one binomial standard error: z of about 7
    p, q = 253 / 270, 194 / 270
    z = (p - q) / math.sqrt(p * (1 - p) / 270 + q * (1 - q) / 270)
    assert z > 6
    c = compare(d, e, "D", "E")
    assert c.difference == pytest.approx(p - q)  # equal trials per seed: the same means
    assert c.verdict == "no difference beyond the spread" and not c.significant
    assert c.interval[0] < 0 < c.interval[1]
    # a model whose seeds agree, as far below D as E is on average: beyond the spread
    low = _runs("L", [(27, 10, 28), (28, 11, 27), (26, 12, 28)])  # 65, 66, 66 of 90
    assert compare(d, low, "D", "L").verdict == "D > L"
    # the committed ablation (2026-12-24, with the grid) has such a pair too: C opened 76, 84, 89
    # of 90, A 46, 39, 74 (per state, by hand from the rows); pooled, z of about 10; seed-aware,
    # no verdict
    c_runs = _runs("C", [(30, 16, 30), (30, 27, 27), (30, 30, 29)])
    a_runs = _runs("A", [(30, 0, 16), (13, 5, 21), (30, 15, 29)])
    p, q = 249 / 270, 159 / 270
    assert (p - q) / math.sqrt(p * (1 - p) / 270 + q * (1 - q) / 270) > 9
    c = compare(c_runs, a_runs, "C", "A")
    assert c.verdict == "no difference beyond the spread" and c.interval[0] < 0 < c.interval[1]
    rows = [json.loads(f.read_text()) for f in sorted(ROWS.glob("*_s*.json"))]
    assert compare_models(rows, "C", "A") == c


def test_identical_models_and_single_seeds():
    d = _runs("D", [(30, 30, 30), (30, 30, 25), (30, 23, 25)])
    same = compare(d, d, "D", "D'")
    assert same.difference == 0 and same.verdict == "no difference beyond the spread"
    # seeds that all open every bag: the trials still carry noise, so no certainty either
    perfect = _runs("X", [(30, 30, 30)] * 3)
    near = _runs("Y", [(30, 30, 29), (30, 29, 30), (30, 30, 30)])
    c = compare(perfect, near, "X", "Y")
    assert c.interval[1] - c.interval[0] > 0.02 and c.verdict == "no difference beyond the spread"
    assert seed_variance([(90, 90)] * 3) == pytest.approx((271 / 272) * (1 / 272) / 90)
    # one training seed: the spread between seeds is unknown, so no verdict, however large
    one = compare(_runs("D", [(30, 30, 30)]), _runs("A", [(0, 0, 0), (1, 0, 0)]), "D", "A")
    assert one.interval is None and one.verdict.startswith("spread unknown: one training seed of D")
    assert not one.significant and one.difference == pytest.approx(1 - 1 / 180)
    with pytest.raises(ValueError, match="state"):
        compare(d, d, state="iv")
    with pytest.raises(ValueError, match="no run of model 'F'"):
        compare_models(d, "D", "F")
