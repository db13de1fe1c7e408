"""Notebook 06's exercises: the solutions pass their checks, and plausible wrong answers fail."""

import numpy as np
import pytest
from solutions import sim as solutions

from zipdpl.exercises.sim import check_load, check_standing


@pytest.fixture(scope="module")
def frames(env):
    """Real readings and loads of a short straight pull in state (ii) (the load rises to ~15 N)."""
    from zipdpl.sim.expert import StraightPull

    obs, info = env.reset(seed=3, options={"bag_state": "ii"})
    policy = StraightPull(env)
    tactile, load = [obs["tactile"]], [info["load"]]
    for _ in range(30):
        obs, _, term, trunc, info = env.step(policy.act())
        tactile.append(obs["tactile"])
        load.append(info["load"])
        if term or trunc:
            break
    return np.array(tactile), np.array(load)


# ---- the load -----------------------------------------------------------------------------------
def test_load_solution_passes(capsys, frames):
    assert frames[1].max() > 5.0  # the frames hold a real pull, not just the grip
    assert check_load(solutions.my_load)
    assert check_load(solutions.my_load, frames=frames)
    assert "[FAIL]" not in capsys.readouterr().out


def test_load_sum_of_normal_forces_fails(capsys):
    # "the total normal force": the grip (24 N), not the load on the puller
    assert not check_load(lambda t: np.asarray(t)[..., 0].sum(axis=(-1, -2, -3)))
    assert "cancel" in capsys.readouterr().out


def test_load_shear_with_opposite_signs_fails(capsys):
    def wrong(t):  # mirrors finger 1's shear, as if its axes were flipped
        s = np.asarray(t, np.float64).sum(axis=(-3, -2))
        sh = s[..., 0, 1:] - s[..., 1, 1:]
        return np.sqrt((sh**2).sum(-1) + (s[..., 0, 0] - s[..., 1, 0]) ** 2)

    assert not check_load(wrong)
    assert "add" in capsys.readouterr().out


def test_load_without_shear_2_fails(capsys):
    def wrong(t):
        s = np.asarray(t, np.float64).sum(axis=(-3, -2))
        return np.sqrt(s[..., :, 1].sum(-1) ** 2 + (s[..., 0, 0] - s[..., 1, 0]) ** 2)

    assert not check_load(wrong)
    assert "shear_2" in capsys.readouterr().out


def test_load_sum_of_components_fails(capsys):
    def wrong(t):  # adds the components' sizes instead of taking the vector's length
        s = np.asarray(t, np.float64).sum(axis=(-3, -2))
        return np.abs(s[..., :, 1:].sum(-2)).sum(-1) + np.abs(s[..., 0, 0] - s[..., 1, 0])

    assert not check_load(wrong)
    assert "length" in capsys.readouterr().out


def test_load_single_reading_only_fails(capsys):
    def wrong(t):  # right for one reading, but sums over the batch too
        t = np.asarray(t, np.float64).reshape(-1, 2, 4, 4, 3).sum(0)
        return float(solutions.my_load(t))

    assert not check_load(wrong)
    assert "expected shape" in capsys.readouterr().out


def test_load_wrong_on_real_frames_fails(capsys, frames):
    n_frames = len(frames[0])

    def wrong(t):  # right on the made-up readings, 10 % off on the simulator's: caught by frames=
        out = solutions.my_load(t)
        return out * 1.1 if np.ndim(t) == 5 and len(t) == n_frames else out

    assert check_load(wrong)
    assert not check_load(wrong, frames=frames)
    assert "simulator's load" in capsys.readouterr().out


def test_load_stub_is_not_done_yet(capsys):
    def stub(t):
        raise NotImplementedError

    assert not check_load(stub)
    assert "not done yet" in capsys.readouterr().out


# ---- the standing puller ------------------------------------------------------------------------
def test_standing_solution_passes(capsys, env):
    assert check_standing(solutions.my_is_standing, env=env)
    assert "[PASS]" in capsys.readouterr().out


def test_standing_always_lying_fails(capsys, env):
    assert not check_standing(lambda t: False, env=env, n_seeds=2)
    out = capsys.readouterr().out
    assert "state (ii)" in out and "said lying" in out


def test_standing_from_the_total_normal_force_fails(capsys, env):
    # the grip force is the same in every state: the total says nothing about the puller's posture
    assert not check_standing(
        lambda t: bool(np.asarray(t)[..., 0].sum() > 23.99), env=env, n_seeds=2
    )
    assert "misjudged" in capsys.readouterr().out


def test_standing_swapped_answer_fails(capsys, env):
    assert not check_standing(lambda t: not solutions.my_is_standing(t), env=env, n_seeds=2)
    assert "[FAIL]" in capsys.readouterr().out


def test_standing_not_a_bool_fails(capsys, env):
    assert not check_standing(lambda t: "ii", env=env, n_seeds=1)
    assert "True or False" in capsys.readouterr().out


def test_standing_stub_is_not_done_yet(capsys, env):
    def stub(t):
        raise NotImplementedError

    assert not check_standing(stub, env=env, n_seeds=1)
    assert "not done yet" in capsys.readouterr().out
