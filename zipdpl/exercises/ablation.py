"""Checks for notebook 08's exercises: how sure a success rate is, and a variant of your own.

``check_standard_error(my_standard_error)``: a success rate from ``successes`` of ``trials``
closed-loop trials, and its standard error,

    rate, se = my_standard_error(successes, trials)

the binomial one, ``se = sqrt(rate * (1 - rate) / trials)``, with ``rate`` a fraction in [0, 1].
The check computes it itself (written out here) for counts that catch the usual slips: a percent
instead of a fraction, ``trials - 1`` in the denominator, a missing square root.

``check_variant(my_variant, row=None)``: ``my_variant`` a ``ModelConfig``, or a function of no
arguments that returns one, that is not one of the paper's five models A-E (a real variant), and,
when ``row`` is given, the row that ``zipdpl.experiment.experiment`` returned for it (its name and
rates in order).
"""

import math

from zipdpl.exercises import CheckFailed, run_check

CASES = [(15, 30), (28, 30), (0, 30), (30, 30), (1, 1), (3, 10), (7, 90)]


def _se(k: int, n: int) -> tuple[float, float]:
    p = k / n
    return p, math.sqrt(p * (1 - p) / n)


def _check_standard_error(fn):
    for k, n in CASES:
        out = fn(k, n)
        if not isinstance(out, tuple | list) or len(out) != 2:
            raise CheckFailed(f"expected a pair (rate, se), got {out!r}")
        rate, se = (float(x) for x in out)
        want_rate, want_se = _se(k, n)
        if want_rate > 0 and abs(rate - 100 * want_rate) < 1e-6:
            raise CheckFailed(f"({k}, {n}): the rate is in percent ({rate}); give a fraction")
        if abs(rate - want_rate) > 1e-9:
            raise CheckFailed(f"({k}, {n}): rate {rate}, expected {want_rate}")
        if abs(se - want_se) > 1e-9:
            hint = ""
            if n > 1 and abs(se - math.sqrt(want_rate * (1 - want_rate) / (n - 1))) < 1e-9:
                hint = " (divide by the number of trials, not trials - 1)"
            elif abs(se - want_rate * (1 - want_rate) / n) < 1e-9:
                hint = " (that is the variance: take its square root)"
            raise CheckFailed(f"({k}, {n}): standard error {se}, expected {want_se:.6g}{hint}")


def check_standard_error(fn) -> bool:
    """``fn(successes, trials) -> (rate, standard error)``, the binomial standard error."""
    return run_check("a success rate and its standard error", fn, _check_standard_error)


def _check_variant(cfg, row):
    from zipdpl.experiment import variant_name
    from zipdpl.model import VARIANTS, ModelConfig

    if callable(cfg) and not isinstance(cfg, ModelConfig):
        cfg = cfg()  # the learner's function (a stub raises NotImplementedError: "not done yet")
    if not isinstance(cfg, ModelConfig):
        raise CheckFailed(f"expected a ModelConfig, got {type(cfg).__name__}")
    same = [name for name, v in VARIANTS.items() if v == cfg]
    if same:
        raise CheckFailed(f"this is model {same[0]} itself: change at least one field")
    if row is not None:
        if row.get("name") != variant_name(cfg):
            raise CheckFailed(
                f"the row is for {row.get('name')!r}, not for your variant {variant_name(cfg)!r}"
            )
        for k, v in row["success"].items():
            if not 0 <= v <= 1:
                raise CheckFailed(f"the row's success rate for {k!r} is {v}, not in [0, 1]")


def check_variant(cfg, row=None) -> bool:
    """``cfg``: your ``ModelConfig`` (or a function returning it); ``row``: what
    ``experiment(cfg)`` returned (optional)."""
    return run_check(
        "a variant of your own, placed in the table", cfg, lambda c: _check_variant(c, row)
    )
