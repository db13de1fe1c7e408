"""Checks for notebook 06's exercises: what the fingertips tell about the puller.

``check_load(my_load)``: the load on the fingertips (the paper's Table II quantity,
``info["load"]``) from one tactile reading (2, 4, 4, 3) alone, and from batches of readings with
leading axes. It is the size of the net force of both pads on the puller. The pads squeeze the
puller from opposite sides, so their normal forces cancel except for their difference, while the
shear forces of both pads (the same axes on both fingers, see zipdpl/sim/tactile.py) add up:

    load = sqrt( (sum shear_1)^2 + (sum normal_0 - sum normal_1)^2 + (sum shear_2)^2 )

with the shear sums over both fingers' 16 taxels each. The check compares the learner's function
with that formula (written out here) on made-up readings that catch the usual slips, and, when the
notebook passes them, on real readings from the simulator with their ``info["load"]``.

``check_standing(my_is_standing)``: decide from the first tactile reading of an episode whether the
puller stands perpendicular to the teeth (bag state (ii)) or lies along them (states (i), (iii)).
The check resets ``UnzipEnv`` on seeds the notebook never showed, in all three bag states, and
compares the answers with ``info["bag_state"] == "ii"``.
"""

import numpy as np

from zipdpl.exercises import CheckFailed, expect_close, run_check
from zipdpl.fastmode import pick

STANDING_SEEDS = 500  # the first seed the standing check uses (the notebook shows lower seeds)


def _load(t) -> np.ndarray:
    """The check's own formula: the net pad force on the puller from readings (..., 2, 4, 4, 3)."""
    s = np.asarray(t, dtype=np.float64).sum(axis=(-3, -2))  # (..., finger, axis)
    shear_1, shear_2 = s[..., :, 1].sum(-1), s[..., :, 2].sum(-1)
    squeeze_diff = s[..., 0, 0] - s[..., 1, 0]
    return np.sqrt(shear_1**2 + squeeze_diff**2 + shear_2**2)


def _reading(normal=(0.0, 0.0), shear_1=(0.0, 0.0), shear_2=(0.0, 0.0)) -> np.ndarray:
    """A (2, 4, 4, 3) float32 reading: per finger, the totals spread evenly over the 16 taxels."""
    t = np.zeros((2, 4, 4, 3), np.float32)
    for f in (0, 1):
        t[f, :, :, 0] = normal[f] / 16
        t[f, :, :, 1] = shear_1[f] / 16
        t[f, :, :, 2] = shear_2[f] / 16
    return t


def _check_load(fn, frames=None):
    cases = [
        (
            "a firm grip and no pull (12 N on each pad, no shear)",
            _reading(normal=(12, 12)),
            0.0,
            "the pads' normal forces press from opposite sides: they cancel",
        ),
        (
            "a pull: shear_1 of -3 N on each pad",
            _reading((12, 12), (-3, -3)),
            6.0,
            "the two pads' shear forces act in the same direction: they add",
        ),
        (
            "shear_2 only (+2 N and +1.5 N)",
            _reading((12, 12), (0, 0), (2, 1.5)),
            3.5,
            "shear_2 counts as well as shear_1",
        ),
        (
            "one pad pressed 3 N harder",
            _reading(normal=(15, 12)),
            3.0,
            "what is left of the squeeze is the difference of the pads' normal forces",
        ),
        (
            "the other pad pressed 4 N harder, and a pull",
            _reading((12, 16), (-1.5, -1.5)),
            5.0,
            "the force is a vector: combine its components as a length",
        ),
    ]
    for what, reading, want, hint in cases:
        got = np.asarray(fn(reading.copy()), dtype=np.float64)
        if got.shape != ():
            raise CheckFailed(
                f"for one reading (2, 4, 4, 3) expected a single number, got shape {got.shape}"
            )
        if not abs(float(got) - want) <= 1e-4:
            raise CheckFailed(
                f"{what}: expected a load of {want:g} N, got {float(got):.4g} N ({hint})"
            )
    rng = np.random.default_rng(5)
    for lead in ((), (7,), (2, 3)):
        x = rng.normal(size=(*lead, 2, 4, 4, 3)).astype(np.float32)
        x[..., 0] = np.abs(x[..., 0]) * 2  # normal forces press (>= 0)
        expect_close(
            f"random readings of shape {x.shape}",
            np.asarray(fn(x.copy()), np.float64),
            _load(x),
            atol=1e-4,
        )
    if frames is not None:
        tactile, load = (np.asarray(a) for a in frames)
        got = np.asarray(fn(tactile.copy()), dtype=np.float64)
        if got.shape != load.shape:
            raise CheckFailed(
                f"for the simulator's readings {tactile.shape} expected shape "
                f"{load.shape}, got {got.shape}"
            )
        err = np.abs(got - load)
        if not err.max() <= 1e-3:
            k = np.unravel_index(int(err.argmax()), err.shape)
            raise CheckFailed(
                f"on the simulator's readings, frame {k}: the simulator's load is "
                f"{float(load[k]):.4g} N, yours {float(got[k]):.4g} N"
            )


def check_load(fn, frames=None) -> bool:
    """``fn(tactile)``: readings (..., 2, 4, 4, 3) in N -> the fingertip load (...) in N.

    ``frames``: optional ``(tactile, load)`` from the simulator, e.g. a demo's ``tactile`` (T, 2, 4,
    4, 3) and ``load`` (T,), compared as well.
    """
    return run_check("load from the tactile readings", fn, lambda f: _check_load(f, frames))


def _check_standing(fn, env, n_seeds):
    from zipdpl.sim import BAG_STATES, UnzipEnv

    env = env if env is not None else UnzipEnv()
    wrong = []
    total = 0
    for state in BAG_STATES:
        for seed in range(STANDING_SEEDS, STANDING_SEEDS + n_seeds):
            obs, info = env.reset(seed=seed, options={"bag_state": state})
            answer = fn(obs["tactile"].copy())
            if not isinstance(answer, bool | np.bool_):
                raise CheckFailed(
                    f"expected True or False, got {answer!r} ({type(answer).__name__})"
                )
            total += 1
            if bool(answer) != (info["bag_state"] == "ii"):
                wrong.append(
                    f"state ({state}) seed {seed}: said {'standing' if answer else 'lying'}"
                )
    if wrong:
        raise CheckFailed(
            f"{len(wrong)} of {total} first readings misjudged: "
            + "; ".join(wrong[:4])
            + (" ..." if len(wrong) > 4 else "")
        )


def check_standing(fn, env=None, n_seeds=None) -> bool:
    """``fn(tactile)``: the first reading (2, 4, 4, 3) of an episode -> True if the puller stands
    (bag state ii), False if it lies along the teeth (i, iii). Runs ``env`` (an ``UnzipEnv``; a new
    one if None) on ``n_seeds`` unseen seeds per bag state (10, or 4 in the fast mode)."""
    n = n_seeds if n_seeds is not None else pick(full=10, fast=4)
    return run_check(
        "standing puller from the first tactile reading", fn, lambda f: _check_standing(f, env, n)
    )
