"""The one trial loop (zipdpl/sim/rollout.py): a trial equals the same loop written out here, the
per-tick hook sees every tick, and each trial says how it ended."""

import numpy as np
import pytest

from zipdpl.sim.expert import ScriptedExpert
from zipdpl.sim.rollout import (
    LAST_TICKS,
    OUTCOMES,
    format_outcomes,
    outcome_counts,
    run_episode,
    trial_outcome,
)


class Hold:
    """Holds the arm where it is, gripper shut (or open: lets go of the puller)."""

    def __init__(self, opening=0.0):
        self.opening = opening
        self.resets = 0

    def reset(self):
        self.resets += 1

    def act(self, obs):
        return np.append(obs["joints"][:7], self.opening).astype(np.float32)


def test_a_trial_equals_the_loop_written_out(env):
    got = run_episode(env, ScriptedExpert(env), 3, "iii", record=True, max_ticks=30)
    expert = ScriptedExpert(env)
    obs, info = env.reset(seed=3, options={"bag_state": "iii"})
    joints, loads, jammed = [obs["joints"]], [info["load"]], 0
    for _ in range(30):
        obs, _, term, trunc, info = env.step(expert.act(obs))
        joints.append(obs["joints"])
        loads.append(info["load"])
        jammed += info["jammed"]
        if term or trunc:
            break
    assert got["ticks"] == info["tick"] == 30
    assert got["progress"] == info["progress"] and got["success"] == info["success"]
    np.testing.assert_array_equal(np.array(got["frames"]["joints"]), np.array(joints))
    assert got["frames"]["load"] == loads and len(got["frames"]["action"]) == 30
    # Table II's figures of a trial: its loads are the per-tick loads' max and mean (after each
    # tick, not the reset's), its jammed ticks the ticks the resistance law held the slider
    assert got["load_max"] == pytest.approx(max(loads[1:]), rel=1e-12)
    assert got["load_mean"] == pytest.approx(np.mean(loads[1:]), rel=1e-12)
    assert jammed > 0 and got["jammed_ticks"] == jammed  # this trial jams (ticks 5 and 6)


def test_the_hook_sees_the_reset_and_every_tick(env):
    seen = []
    ctrl = Hold()
    run_episode(
        env, ctrl, 0, "i", max_ticks=4, on_tick=lambda t, o, i, a: seen.append((t, a, i["done"]))
    )
    assert [t for t, _, _ in seen] == [0, 1, 2, 3, 4]
    assert seen[0][1] is None and all(a.shape == (8,) for _, a, _ in seen[1:])
    assert [d for _, _, d in seen] == [False, False, False, False, True]
    assert ctrl.resets == 1


@pytest.mark.parametrize(
    "success, dropped, progress, jammed, want",
    [
        (True, False, [0.0, 0.99], [False], "opened"),
        (False, True, [0.0, 0.3], [False], "dropped"),
        # time ran out, still moving in the last second (by >= 1 % of the travel)
        (False, False, [0.0] * 30 + list(np.linspace(0.0, 0.5, 21)), [False] * 50, "slow"),
        # standing still, held by the resistance law in half of the last second or more
        (False, False, [0.4] * 51, [False] * 40 + [True] * 10, "jammed"),
        # held in 9 of the last 20 ticks only: not jammed
        (False, False, [0.4] * 51, [True] * 39 + [False] * 11, "stalled"),
        # moving earlier but not in the last second, never held: the hand stopped pulling
        (False, False, list(np.linspace(0, 0.4, 30)) + [0.4] * 21, [False] * 50, "stalled"),
    ],
)
def test_outcome_rules(success, dropped, progress, jammed, want):
    assert trial_outcome(success, dropped, progress, jammed) == want


def test_outcome_threshold_is_one_percent_in_the_last_second():
    base = [0.5] * 40
    just = base + [0.5 + 0.0101]  # moved 1.01 % of the travel within the last 20 ticks
    assert trial_outcome(False, False, just, [False] * 40) == "slow"
    earlier = [0.5] * (40 - LAST_TICKS - 1) + [0.52] * (LAST_TICKS + 1)  # moved before that
    assert trial_outcome(False, False, earlier, [False] * 39) == "stalled"


def test_outcomes_of_real_trials(env):
    opened = run_episode(env, ScriptedExpert(env), 0, "i")
    assert opened["success"] and opened["outcome"] == "opened"
    dropped = run_episode(env, Hold(opening=0.085), 0, "i")  # the fingers open: the puller falls
    assert dropped["dropped"] and dropped["outcome"] == "dropped" and dropped["ticks"] < 20
    still = run_episode(env, Hold(), 0, "i", max_ticks=30)  # holds the puller, never pulls
    assert still["outcome"] == "stalled" and not still["dropped"]
    pulling = run_episode(env, ScriptedExpert(env), 0, "i", max_ticks=60)  # cut mid-pull
    assert pulling["outcome"] == "slow" and 0.05 < pulling["progress"] < 0.9


def test_counts_and_text():
    rows = [{"outcome": o} for o in ("opened", "dropped", "dropped", "slow")] + [{"seed": 1}]
    counts = outcome_counts(rows)
    assert list(counts) == list(OUTCOMES)
    assert counts == {"opened": 1, "dropped": 2, "jammed": 0, "stalled": 0, "slow": 1}
    assert format_outcomes(counts) == "1 opened, 2 dropped, 1 slow"


def test_max_ticks_is_checked(env):
    with pytest.raises(ValueError, match="max_ticks"):
        run_episode(env, Hold(), 0, "i", max_ticks=0)
