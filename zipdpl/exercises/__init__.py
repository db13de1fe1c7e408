"""Package-side checks for the notebooks' exercises.

Each notebook's exercise is a stub the learner fills in, followed by a cell that calls a check from
here, e.g. ``from zipdpl.exercises.smt import check_encode; check_encode(my_encode)``. A check runs
the learner's function against zipdpl's own implementation (or an equation written out
independently), prints a clear PASS or a FAIL with what was wrong, and returns True or False. It
never raises, so the notebook runs top to bottom before the exercise is done.

Notebook authors: the rules for notebooks and exercises are in docs/writing-notebooks.md.

The solutions live in ``tests/solutions/`` (out of a learner's way); ``tests/test_exercises*.py``
check that every solution passes its check and that a wrong answer fails it.
"""

import traceback


class CheckFailed(Exception):
    """Raised inside a check to report what was wrong."""


def run_check(title: str, fn, body) -> bool:
    """Run ``body(fn)``; print PASS, or FAIL with the reason; return whether it passed."""
    try:
        body(fn)
    except NotImplementedError:
        print(f"[ ] {title}: not done yet - replace the `raise NotImplementedError` in the stub.")
        return False
    except CheckFailed as e:
        print(f"[FAIL] {title}: {e}")
        return False
    except Exception as e:  # the learner's code raised: say where
        last = traceback.extract_tb(e.__traceback__)[-1]
        print(
            f"[FAIL] {title}: your function raised {type(e).__name__}: {e} "
            f"(line {last.lineno}: {last.line})"
        )
        return False
    print(f"[PASS] {title}")
    return True


def expect_close(name: str, got, want, atol: float) -> None:
    """Raise CheckFailed unless ``got`` has ``want``'s shape and is within ``atol`` of it."""
    import torch

    got = torch.as_tensor(got)
    want = torch.as_tensor(want)
    if tuple(got.shape) != tuple(want.shape):
        raise CheckFailed(f"{name}: expected shape {tuple(want.shape)}, got {tuple(got.shape)}")
    err = (got.double() - want.double()).abs().max().item()
    if not err <= atol:
        raise CheckFailed(
            f"{name}: differs from the expected values by up to {err:.3g} (allowed {atol:g})"
        )
