"""Is one model better than another? A verdict that counts the training seeds as well as the trials.

Paper, Table I: each model's success rate over 30 trials per bag state, from one trained network
per model, and Section V reads the model comparisons (B vs A, D vs C, D vs B, D vs E) off those
rates. Here every model is trained with several training seeds (``python -m zipdpl reproduce``;
``zipdpl.experiment.experiment`` for a variant beside model D), and the seed moves a model's rate
much more than its trials do (docs/results.md). This module is the one place where two models are
compared; ``reproduce`` (the orderings in docs/results.md), ``experiment`` and notebook 09 use it.

    from zipdpl.compare import compare
    c = compare(rows_of_d, rows_of_e, "D", "E")   # rows: one per training seed, as reproduce
    print(c)                                      # writes them (data/sample/ablation/*.json)
    c.verdict                                     # "D > E", "E > D", "no difference beyond the
                                                  # spread", or "spread unknown: ..."

The method. A training seed gives one trained network, and its trials measure that network only:
the run, not the trial, is the unit that repeats when the experiment is repeated. So:

1. each run's success rate r = successes / trials (over all bag states, or in one);
2. each model's mean of r over its training seeds, and the variance s^2 of its seeds' r (ddof 1).
   A run's r varies with the training seed *and* with the draw of its trials, so s^2 holds both.
   It is floored at the trials' own binomial variance p(1 - p) / n, p the model's pooled rate with
   one success and one failure added (so that 90 of 90 is not taken as certain): a few seeds that
   happen to agree do not make the trials noiseless;
3. the difference d = mean_a - mean_b, its standard error se = sqrt(s_a^2 / S_a + s_b^2 / S_b)
   (S: the number of seeds) and Welch's degrees of freedom for it;
4. the interval d +- t se, t the quantile of Student's t (95 % by default): with 2 or 3 seeds per
   model t lies between about 2.8 and 12.7, so the interval is wide, as it should be with so
   few networks;
5. the verdict: "a > b" where the interval lies above 0, "b > a" where it lies below, and "no
   difference beyond the spread" where it holds 0. With a single seed of either model the spread
   between seeds is unknown, and no verdict is given.

Two simpler ways go wrong here. Pooling every trial of a model (270 trials of 3 seeds) under one
binomial standard error treats 90 trials of one network as 90 draws of the model: it ignores the
seeds and calls differences that one seed can undo. A hierarchical bootstrap (resample the seeds,
then the trials within each) counts both sources, but with 2 or 3 seeds it sees only (S - 1) / S
of the seeds' variance and takes it as known, so its intervals are too narrow. The t interval of
step 4 is the standard answer for few, noisy replicates. Tested in tests/test_compare.py.
"""

import math
from dataclasses import dataclass

STATES = ("i", "ii", "iii")  # the paper's initial bag states (zipdpl.sim.bag_states.BAG_STATES)


def run_counts(row: dict, state: str = "all") -> tuple[int, int]:
    """(successes, trials) of one run's row (``zipdpl.experiment`` / ``reproduce``), over all bag
    states (``state="all"``) or in one."""
    n = row["trials_per_state"]
    if state == "all":
        return row["successes"]["all"], n * len(STATES)
    if state not in STATES:
        raise ValueError(f"state: expected 'all' or one of {STATES}, got {state!r}")
    return row["successes"][state], n


def seed_variance(counts: list[tuple[int, int]]) -> float:
    """The variance of one run's success rate (step 2): the sample variance of the runs' rates
    (ddof 1), floored at the binomial variance of one run's trials."""
    rates = [k / n for k, n in counts]
    k, n = sum(k for k, _ in counts), sum(n for _, n in counts)
    p = (k + 1) / (n + 2)  # one success and one failure added: 90 of 90 is not certainty
    floor = p * (1 - p) / (n / len(counts))  # a run of the mean number of trials
    if len(rates) < 2:
        return floor
    m = sum(rates) / len(rates)
    return max(sum((r - m) ** 2 for r in rates) / (len(rates) - 1), floor)


@dataclass(frozen=True)
class Comparison:
    """Model ``a`` against model ``b``: the verdict and what it rests on (``compare``)."""

    a: str
    """The first model's name."""
    b: str
    """The second model's name."""
    state: str
    """The bag state compared ("all": over all three)."""
    rates_a: tuple[float, ...]
    """Each training seed's success rate of ``a``, in [0, 1]."""
    rates_b: tuple[float, ...]
    """The same for ``b``."""
    difference: float
    """mean(rates_a) - mean(rates_b)."""
    interval: tuple[float, float] | None
    """The interval of the difference (None: a model has one training seed, spread unknown)."""
    level: float
    """The interval's confidence level."""
    verdict: str
    """ "a > b", "b > a", "no difference beyond the spread" or "spread unknown: ..."."""

    @property
    def significant(self) -> bool:
        """Whether the verdict orders the two models."""
        return self.verdict in (f"{self.a} > {self.b}", f"{self.b} > {self.a}")

    def __str__(self) -> str:
        where = "" if self.state == "all" else f" in ({self.state})"
        text = f"{self.a} - {self.b}{where}: {100 * self.difference:+.1f} points"
        if self.interval is not None:
            lo, hi = self.interval
            text += f" ({100 * self.level:.0f} % interval {100 * lo:+.1f} to {100 * hi:+.1f})"
        return f"{text}: {self.verdict}"


def compare(
    rows_a: list[dict], rows_b: list[dict], a: str = "a", b: str = "b", state="all", level=0.95
) -> Comparison:
    """Model ``a`` (its rows, one per training seed) against model ``b``: the difference of their
    mean success rates, its interval and the verdict (the method: the module docstring)."""
    if not rows_a or not rows_b:
        raise ValueError("rows: expected at least one run of each model")
    if not 0 < level < 1:
        raise ValueError(f"level: expected a confidence level in (0, 1), got {level!r}")
    ca = [run_counts(r, state) for r in rows_a]
    cb = [run_counts(r, state) for r in rows_b]
    ra, rb = tuple(k / n for k, n in ca), tuple(k / n for k, n in cb)
    diff = sum(ra) / len(ra) - sum(rb) / len(rb)
    one = [name for name, rs in ((a, ra), (b, rb)) if len(rs) < 2]
    if one:
        verdict = (
            f"spread unknown: one training seed of {' and '.join(one)} (train at least two "
            "seeds of each for a verdict)"
        )
        return Comparison(a, b, state, ra, rb, diff, None, level, verdict)
    va, vb = seed_variance(ca) / len(ca), seed_variance(cb) / len(cb)  # variances of the means
    se = math.sqrt(va + vb)
    df = (va + vb) ** 2 / (va**2 / (len(ca) - 1) + vb**2 / (len(cb) - 1))  # Welch
    half = t_quantile(0.5 + level / 2, df) * se
    lo, hi = max(diff - half, -1.0), min(diff + half, 1.0)  # a difference of rates: in [-1, 1]
    if lo > 0:
        verdict = f"{a} > {b}"
    elif hi < 0:
        verdict = f"{b} > {a}"
    else:
        verdict = "no difference beyond the spread"
    return Comparison(a, b, state, ra, rb, diff, (lo, hi), level, verdict)


def compare_models(rows: list[dict], a: str, b: str, state="all", level=0.95) -> Comparison:
    """``compare`` for two models of one list of rows (e.g. ``reproduce.load_rows()``), picked by
    their ``name``."""
    pick = {m: [r for r in rows if r["name"] == m] for m in (a, b)}
    missing = [m for m, rs in pick.items() if not rs]
    if missing:
        raise ValueError(f"rows: no run of model {missing[0]!r}")
    return compare(pick[a], pick[b], a, b, state, level)


# ---- plumbing: Student's t quantile (numpy has none, and scipy is not a dependency) ------------


def _betacf(a: float, b: float, x: float) -> float:
    """The continued fraction of the incomplete beta function (modified Lentz's method)."""
    tiny, c, d = 1e-300, 1.0, 1.0 - (a + b) * x / (a + 1)
    d = 1 / (d if abs(d) > tiny else tiny)
    h = d
    for m in range(1, 1000):
        for aa in (
            m * (b - m) * x / ((a + 2 * m - 1) * (a + 2 * m)),  # the even step
            -(a + m) * (a + b + m) * x / ((a + 2 * m) * (a + 2 * m + 1)),  # the odd step
        ):
            d = 1 + aa * d
            d = 1 / (d if abs(d) > tiny else tiny)
            c = 1 + aa / c
            c = c if abs(c) > tiny else tiny
            h *= d * c
        if abs(d * c - 1) < 1e-15:
            break
    return h


def _betainc(a: float, b: float, x: float) -> float:
    """The regularized incomplete beta function I_x(a, b)."""
    if x <= 0 or x >= 1:
        return 0.0 if x <= 0 else 1.0
    front = math.exp(
        math.lgamma(a + b) - math.lgamma(a) - math.lgamma(b) + a * math.log(x) + b * math.log1p(-x)
    )
    if x < (a + 1) / (a + b + 2):
        return front * _betacf(a, b, x) / a
    return 1 - front * _betacf(b, a, 1 - x) / b


def t_cdf(x: float, df: float) -> float:
    """P(T <= x) for Student's t with ``df`` degrees of freedom (df > 0, not necessarily whole)."""
    tail = 0.5 * _betainc(df / 2, 0.5, df / (df + x * x))  # P(T > |x|)
    return 1 - tail if x > 0 else tail


def t_quantile(p: float, df: float) -> float:
    """The x with P(T <= x) = p, by bisection on ``t_cdf`` (0.5 < p < 1)."""
    if not 0.5 < p < 1 or not df > 0:
        raise ValueError(f"t_quantile: expected 0.5 < p < 1 and df > 0, got p={p!r}, df={df!r}")
    lo, hi = 0.0, 1.0
    while t_cdf(hi, df) < p:
        hi *= 2
    for _ in range(200):
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if t_cdf(mid, df) < p else (lo, mid)
        if hi - lo < 1e-12 * hi:
            break
    return (lo + hi) / 2
