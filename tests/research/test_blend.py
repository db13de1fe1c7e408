"""Blended rollouts (zipdpl/research/blend.py): the mix by its equation, its two ends (beta 1 is the
expert's demo, beta 0 the policy alone, tick for tick), dropped rollouts not kept, the command."""

import numpy as np
import pytest
from tiny import make_tiny_demos, tiny_checkpoint

from zipdpl.data import load_demo
from zipdpl.policy import Policy
from zipdpl.research.blend import Blend, blended_rollout, collect_blended
from zipdpl.research.blend import main as blend_main
from zipdpl.sim.collect import record_demo
from zipdpl.sim.expert import ScriptedExpert
from zipdpl.sim.rollout import run_episode


@pytest.fixture(scope="module")
def ckpt(tmp_path_factory):
    root = tmp_path_factory.mktemp("blend")
    return tiny_checkpoint(make_tiny_demos(root / "demos"), root / "D", epochs=1)


class Const:
    def __init__(self, a):
        self.a, self.calls, self.resets = np.asarray(a, np.float32), 0, 0
        self.q_cmd = self.a[:7] * 3  # the "plan" Blend writes down

    def reset(self):
        self.resets += 1

    def act(self, obs):
        self.calls += 1
        return self.a


def test_the_mix_is_the_equation():
    p, e = np.arange(8, dtype=np.float32) / 10, np.full(8, 2.0, np.float32)
    policy, expert = Const(p), Const(e)
    b = Blend(policy, expert, 0.25)
    b.reset()
    a = b.act({})
    np.testing.assert_allclose(a, 0.75 * p.astype(np.float64) + 0.25 * 2.0, rtol=1e-6)
    assert a.dtype == np.float32 and policy.calls == expert.calls == 1
    assert policy.resets == expert.resets == 1
    np.testing.assert_array_equal(b.plans, [e[:7] * 3])


@pytest.mark.parametrize("beta", [-0.1, 1.5, True, "0.5", float("nan")])
def test_bad_beta(beta):
    with pytest.raises(ValueError, match="beta"):
        Blend(None, None, beta)


def test_beta_one_is_the_expert_demo(ckpt, env):
    policy = Policy.from_checkpoint(ckpt, keep_history=False)
    r = blended_rollout(env, policy, 3, "ii", beta=1.0)
    want = record_demo(env, 3, "ii")
    assert want is not None and r["demo"] is not None and r["success"]
    for k in ("image", "tactile", "joints", "action", "progress"):
        np.testing.assert_array_equal(r["demo"][k], want[k], err_msg=k)
    assert r["demo"]["seed"] == 3 and r["demo"]["bag_state"] == "ii"
    assert "joints_target" in r["demo"] and "joints_target" not in want


class Planner(ScriptedExpert):
    """The expert, writing down its plan (``q_cmd`` after each ``act``) on its own."""

    def act(self, obs=None):
        a = super().act(obs)
        self.log = getattr(self, "log", []) + [self.q_cmd.copy()]
        return a


def test_expert_labels_are_the_plan_a_tick_ahead(ckpt, env):
    """On the expert's own trajectory (beta 1) the labels are its plan, one tick ahead, by a
    separate run of the expert; the servo then reaches them to a few mrad (the feed-forward)."""
    policy = Policy.from_checkpoint(ckpt, keep_history=False)
    r = blended_rollout(env, policy, 4, "i", beta=1.0)
    planner = Planner(env)
    run_episode(env, planner, 4, "i")
    target, joints = r["demo"]["joints_target"], r["demo"]["joints"]  # (200, 8)
    n = len(planner.log)
    assert 100 < n < 200  # the expert opens the bag early; the rest is held
    np.testing.assert_array_equal(target[1 : n + 1, :7], np.stack(planner.log).astype(np.float32))
    np.testing.assert_array_equal(target[0], joints[0])
    np.testing.assert_array_equal(target[n + 1 :], joints[n + 1 :])  # held: hold still
    np.testing.assert_array_equal(target[:, 7], joints[:, 7])  # the gripper: as measured
    assert np.abs(target[1:, :7] - joints[1:, :7]).mean() < 3e-3


def test_executed_labels_store_none(ckpt, env):
    policy = Policy.from_checkpoint(ckpt, keep_history=False)
    r = blended_rollout(env, policy, 3, "ii", beta=1.0, labels="executed")
    assert "joints_target" not in r["demo"]
    with pytest.raises(ValueError, match="labels"):
        blended_rollout(env, policy, 3, "ii", beta=1.0, labels="mine")


def test_beta_zero_is_the_policy_alone(ckpt, env):
    policy = Policy.from_checkpoint(ckpt, keep_history=False)
    alone = run_episode(env, policy, 1000, "i", record=True, max_ticks=40)
    blended = run_episode(
        env, Blend(policy, ScriptedExpert(env), 0.0), 1000, "i", record=True, max_ticks=40
    )
    assert alone["ticks"] == blended["ticks"] > 5
    for k in ("joints", "action"):
        np.testing.assert_array_equal(blended["frames"][k], alone["frames"][k], err_msg=k)


class OpenHand(ScriptedExpert):
    """The expert's arm motion with the gripper opened wide: the puller is dropped."""

    def act(self, obs=None):
        a = super().act(obs)
        a[7] = 0.08
        return a


def test_a_dropped_rollout_is_not_kept(env):
    r = blended_rollout(env, OpenHand(env), 1000, "i", beta=0.0)
    assert r["dropped"] and r["demo"] is None


def test_command_writes_demos(ckpt, tmp_path, capsys):
    out = tmp_path / "blend"
    assert blend_main(["--checkpoint", str(ckpt), "--beta", "1", "--n", "2", "--seed", "3000",
                       "--out", str(out)]) == 0  # fmt: skip
    files = sorted(out.glob("*.npz"))
    assert [f.name for f in files] == ["blend_000_i_seed3000.npz", "blend_001_ii_seed3001.npz"]
    d = load_demo(files[1])
    assert d["seed"] == 3001 and d["bag_state"] == "ii" and d["joints"].shape == (200, 8)
    assert d["joints_target"].shape == (200, 8)  # the expert's labels, by default
    assert "wrote 2 rollouts" in capsys.readouterr().out
    plain = tmp_path / "plain"
    blend_main(["--checkpoint", str(ckpt), "--beta", "1", "--n", "1", "--labels", "executed",
                "--out", str(plain)])  # fmt: skip
    assert "joints_target" not in load_demo(next(plain.glob("*.npz")))
    capsys.readouterr()
    with pytest.raises(ValueError, match="n: expected"):
        collect_blended(ckpt, 0, out, 3000, 0.5)
    with pytest.raises(ValueError, match="labels: expected"):
        collect_blended(ckpt, 1, out, 3000, 0.5, labels="mine")
    with pytest.raises(SystemExit):
        blend_main(["--checkpoint", str(ckpt), "--beta", "2", "--out", str(out)])
    assert "beta" in capsys.readouterr().err
