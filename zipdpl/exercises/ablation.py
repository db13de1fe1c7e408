"""Checks for notebook 08's exercises: how sure a success rate is, and a variant of your own.

``check_standard_error(my_standard_error)``: a success rate from ``successes`` of ``trials``
closed-loop trials, and its standard error,

    rate, se = my_standard_error(successes, trials)

the binomial one, ``se = sqrt(rate * (1 - rate) / trials)``, with ``rate`` a fraction in [0, 1].
The check computes it itself (written out here) for counts that catch the usual slips: a percent
instead of a fraction, ``trials - 1`` in the denominator, a missing square root.

``check_variant(my_variant, result=None)``: ``my_variant`` a ``ModelConfig``, or a function of no
arguments that returns one, that is not one of the paper's five models A-E (a real variant), and,
when ``result`` is given, what ``zipdpl.experiment.experiment`` returned for it: its name, its
rows' rates in order, and model D's rows beside them with a verdict of ``zipdpl.compare``.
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


def _check_rates(row, what):
    for k, v in row["success"].items():
        if not 0 <= v <= 1:
            raise CheckFailed(f"{what}: the success rate for {k!r} is {v}, not in [0, 1]")


def _check_variant(cfg, result):
    from zipdpl.model import VARIANTS, ModelConfig, model_name

    if callable(cfg) and not isinstance(cfg, ModelConfig):
        cfg = cfg()  # the learner's function (a stub raises NotImplementedError: "not done yet")
    if not isinstance(cfg, ModelConfig):
        raise CheckFailed(f"expected a ModelConfig, got {type(cfg).__name__}")
    same = [name for name, v in VARIANTS.items() if v == cfg]
    if same:
        raise CheckFailed(f"this is model {same[0]} itself: change at least one field")
    if result is None:
        return
    if result.get("name") != model_name(cfg):
        raise CheckFailed(
            f"the result is for {result.get('name')!r}, not for your variant {model_name(cfg)!r}"
        )
    rows, baseline = result.get("rows") or [], result.get("baseline") or []
    if not rows or not baseline:
        raise CheckFailed("expected experiment(cfg)'s result: your variant's rows and D's beside")
    for r in rows:
        if r.get("name") != model_name(cfg):
            raise CheckFailed(f"a row is for {r.get('name')!r}, not for {model_name(cfg)!r}")
        _check_rates(r, f"seed {r.get('seed')}")
    for r in baseline:
        if r.get("name") != "D":
            raise CheckFailed(f"the baseline is {r.get('name')!r}, not model D")
        _check_rates(r, f"D, seed {r.get('seed')}")
    if not result.get("verdict"):
        raise CheckFailed("the result holds no verdict (zipdpl.compare)")


def check_variant(cfg, result=None) -> bool:
    """``cfg``: your ``ModelConfig`` (or a function returning it); ``result``: what
    ``experiment(cfg)`` returned (optional)."""
    return run_check(
        "a variant of your own, beside model D", cfg, lambda c: _check_variant(c, result)
    )
