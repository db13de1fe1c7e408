"""Command smoothing (zipdpl/research/smoothing.py): the wrapper follows the recurrence written out
here, leaves the warm-up and the gripper alone, passes the policy's attributes through, and is what
``evaluate --smoothing`` runs; bad betas are refused before any work."""

import numpy as np
import pytest
from tiny import make_tiny_demos, tiny_checkpoint

from zipdpl.evaluate import evaluate
from zipdpl.policy import Policy
from zipdpl.research.smoothing import SmoothedPolicy
from zipdpl.sim.rollout import run_episode


@pytest.fixture(scope="module")
def ckpt(tmp_path_factory):
    root = tmp_path_factory.mktemp("smoothing")
    return tiny_checkpoint(make_tiny_demos(root / "demos"), root / "D", epochs=1)


def test_smoothing_low_passes_the_arm_steps(ckpt, env):
    beta = 0.75
    smooth = SmoothedPolicy(Policy.from_checkpoint(ckpt, warmup_ticks=2), beta)
    plain = Policy.from_checkpoint(ckpt, warmup_ticks=2)
    obs, _ = env.reset(seed=1003, options={"bag_state": "i"})
    smooth.reset()
    plain.reset()
    s = np.zeros(7)
    for t in range(6):
        a, p = smooth.act(obs), plain.act(obs)  # the same model, the same observations
        q = obs["joints"].astype(np.float64)
        if t < 2:
            np.testing.assert_array_equal(a, p)  # the warm-up is not smoothed
        else:  # written out: s_t = beta s_{t-1} + (1 - beta) (prediction - joints), from s = 0
            s = beta * s + (1 - beta) * (p[:7] - q[:7])
            np.testing.assert_allclose(a[:7], q[:7] + s, atol=1e-5)
            assert a[7] == p[7]  # the gripper's target is sent as predicted
        np.testing.assert_array_equal(smooth.history[-1]["action"], a)  # what was sent
        obs = dict(obs, joints=obs["joints"] + 0.01 * (-1) ** t)  # new observations
    assert smooth.tick == 6 and smooth.name == plain.name and smooth.model is smooth.policy.model
    smooth.reset()  # a new trial: the wrapped policy's state and s start again from zero
    assert smooth.tick == 0 and smooth.history == [] and not smooth.step_avg.any()
    for bad in (1.0, -0.1, True, "0.5"):
        with pytest.raises(ValueError, match="smoothing"):
            SmoothedPolicy(plain, bad)


def test_beta_zero_is_the_policy(ckpt, env):
    a = run_episode(env, Policy.from_checkpoint(ckpt), 1000, "ii", record=True, max_ticks=12)
    b = run_episode(
        env,
        SmoothedPolicy(Policy.from_checkpoint(ckpt), 0.0),
        1000,
        "ii",
        record=True,
        max_ticks=12,
    )
    np.testing.assert_array_equal(np.stack(a["frames"]["action"]), np.stack(b["frames"]["action"]))


def test_evaluate_smoothing_runs_the_wrapper(ckpt, env):
    beta, ticks = 0.6, 12
    res = evaluate(
        ckpt, trials=1, seed=1000, states=["i"], max_ticks=ticks, smoothing=beta, progress_bar=False
    )
    want = run_episode(
        env, SmoothedPolicy(Policy.from_checkpoint(ckpt), beta), 1000, "i", max_ticks=ticks
    )
    assert res["rows"] == [want] and res["smoothing"] == beta
    plain = evaluate(ckpt, trials=1, seed=1000, states=["i"], max_ticks=ticks, progress_bar=False)
    assert plain["rows"][0] != want  # the smoothing changed the trial
    with pytest.raises(ValueError, match="smoothing"):
        evaluate(ckpt, trials=1, seed=1000, smoothing=1.5, progress_bar=False)
