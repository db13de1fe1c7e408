"""Command smoothing (zipdpl/research/smoothing.py): the wrapper follows the recurrence written out
here, leaves the warm-up and the gripper alone, passes the policy's attributes through, and is what
``python -m zipdpl smoothing`` runs through evaluate's ``policy_wrapper``; bad betas are refused
before any work; the evaluation imports no research module."""

import ast
import functools
import json
from pathlib import Path

import numpy as np
import pytest
from tiny import make_tiny_demos, tiny_checkpoint

import zipdpl.evaluate as evaluate_mod
from zipdpl.__main__ import main as zipdpl_main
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
        with pytest.raises(ValueError, match="beta: expected the smoothing factor"):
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


def test_evaluate_runs_the_wrapper(ckpt, env):
    beta, ticks = 0.6, 12
    wrapper = functools.partial(SmoothedPolicy, beta=beta)
    kw = dict(trials=1, seed=1000, states=["i"], max_ticks=ticks, progress_bar=False)
    res = evaluate(ckpt, policy_wrapper=wrapper, **kw)
    want = run_episode(
        env, SmoothedPolicy(Policy.from_checkpoint(ckpt), beta), 1000, "i", max_ticks=ticks
    )
    assert res["rows"] == [want] and res["policy_wrapper"] == "SmoothedPolicy(beta=0.6)"
    plain = evaluate(ckpt, **kw)
    assert plain["rows"][0] != want and plain["policy_wrapper"] is None  # it changed the trial
    with pytest.raises(ValueError, match="policy_wrapper: .* does not pickle"):
        evaluate(ckpt, policy_wrapper=lambda p: SmoothedPolicy(p, beta), workers=2, **kw)


def test_the_smoothing_command_runs_evaluate_with_the_wrapper(ckpt, tmp_path, monkeypatch, capsys):
    out = tmp_path / "s.json"
    argv = ["smoothing", "--checkpoint", str(ckpt), "--beta", "0.6", "--trials", "1"]
    argv += ["--states", "i", "--max-ticks", "12", "--seed", "1000", "--json", str(out)]
    assert zipdpl_main(argv) == 0
    res = json.loads(out.read_text())
    assert res["policy_wrapper"] == "SmoothedPolicy(beta=0.6)" and len(res["rows"]) == 1
    assert "the policy wrapped by SmoothedPolicy(beta=0.6)" in capsys.readouterr().out
    monkeypatch.setattr(evaluate_mod, "evaluate", lambda *a, **k: pytest.fail("trials ran"))
    assert zipdpl_main([*argv[:4], "1.5"]) == 2  # refused before any trial
    assert "--beta: expected the smoothing factor" in capsys.readouterr().err


def test_the_evaluation_imports_no_research_module():
    tree = ast.parse(Path(evaluate_mod.__file__).read_text())
    imported = [
        n.module if isinstance(n, ast.ImportFrom) else a.name
        for n in ast.walk(tree)
        if isinstance(n, ast.Import | ast.ImportFrom)
        for a in n.names
    ]
    assert not [m for m in imported if m and m.startswith("zipdpl.research")]
