"""Check for notebook 04's exercise: alpha, the weight of the attention-point loss, per epoch.

``check_alpha_schedule(my_alpha)`` compares the learner's ``my_alpha(epoch) -> float`` with
``zipdpl.losses.AlphaSchedule()`` (the paper's numbers: 1e-4 at epoch 0, 0.1 from epoch 1000 on,
10 equal steps on a log scale, one every 100 epochs) at the step edges 0, 99, 100, 999, 1000, far
beyond (5000, 10000) and at every epoch from 0 to 1200.
"""

from zipdpl.exercises import CheckFailed, run_check
from zipdpl.losses import AlphaSchedule

EDGES = (0, 1, 99, 100, 101, 199, 200, 500, 899, 900, 999, 1000, 1001, 5000, 10000)


def _check_alpha_schedule(fn):
    schedule = AlphaSchedule()
    epochs = list(EDGES) + [e for e in range(1201) if e not in EDGES]
    for epoch in epochs:
        got = fn(epoch)
        try:
            got = float(got)
        except (TypeError, ValueError):
            raise CheckFailed(
                f"epoch {epoch}: expected a number, got {type(got).__name__}"
            ) from None
        want = schedule(epoch)
        if not abs(got - want) <= 1e-9 * want:
            steps_hint = ""
            if epoch in (1, 101, 199, 899):
                steps_hint = " (alpha stays constant within each 100-epoch step)"
            elif epoch in (99, 999):
                steps_hint = " (the step to the next level comes at epoch 100, 200, ...)"
            raise CheckFailed(
                f"epoch {epoch}: expected alpha = {want:.6g}, got {got:.6g}{steps_hint}"
            )


def check_alpha_schedule(fn) -> bool:
    """``fn(epoch) -> alpha``, the paper's schedule: 1e-4 at 0, x 10^(3/10) per 100 epochs, 0.1."""
    return run_check("alpha per epoch (the paper's schedule)", fn, _check_alpha_schedule)
