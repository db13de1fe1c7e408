"""The probe (zipdpl/research/probe.py): the bend ahead against a circle's, the ridge against
least squares on the augmented system, the features against the policy's own model and the frames
recorded, and the command's table, file and refusals."""

import json
from types import SimpleNamespace

import numpy as np
import pytest
import torch
from tiny import tiny_checkpoint

from zipdpl.__main__ import main
from zipdpl.policy import Policy
from zipdpl.research.probe import bend_ahead, choose_lambda, r2, ridge, trial_features
from zipdpl.sim.expert import ScriptedExpert
from zipdpl.sim.rollout import run_episode
from zipdpl.sim.zipper import TeethPath


@pytest.fixture(scope="module")
def ckpt(demos, tmp_path_factory):
    return tiny_checkpoint(demos, tmp_path_factory.mktemp("probe"), epochs=1)


def _on_path(bend, s, yaw=0.3):
    path = TeethPath(np.zeros(3), yaw, bend=bend, n=4000)
    zipper = SimpleNamespace(slider_s=lambda d: s, path=path)
    return SimpleNamespace(zipper=zipper, data=None)


def test_bend_ahead_is_the_turn_of_the_direction():
    """On a circle of radius R the direction turns by (arc length) / R: 0.04 / 0.5 = 0.08 rad
    over 4 cm, the opposite way on the mirrored circle, 0 on a straight path, whatever the yaw."""
    radius = 0.5

    def circle(u):
        return radius - np.sqrt(radius**2 - u**2)

    for s in (0.05, 0.2):
        for yaw in (0.0, 1.0):
            left = bend_ahead(_on_path(circle, s, yaw), 0.04)
            right = bend_ahead(_on_path(lambda u: -circle(u), s, yaw), 0.04)
            assert abs(left) == pytest.approx(0.08, abs=1e-3)
            assert right == pytest.approx(-left, abs=1e-6)
    assert abs(bend_ahead(_on_path(None, 0.1), 0.04)) < 1e-9


def test_ridge_is_penalised_least_squares():
    """The ridge on standardised inputs equals least squares on the system augmented by
    sqrt(lambda) I (an independent solver); R^2 is 1 for the truth and 0 for the mean."""
    rng = np.random.default_rng(0)
    x = rng.normal(size=(200, 5)) * [1, 2, 3, 4, 5] + 7
    y = x @ [0.5, -1.0, 0.0, 2.0, 0.1] + rng.normal(size=200) * 0.3 + 4
    new = rng.normal(size=(30, 5)) * 3
    for lam in (0.0, 10.0):
        a = (x - x.mean(0)) / x.std(0)
        aug = np.vstack([np.c_[a, np.ones(200)], np.c_[np.sqrt(lam) * np.eye(5), np.zeros(5)]])
        w, *_ = np.linalg.lstsq(aug, np.r_[y, np.zeros(5)], rcond=None)
        want = np.c_[(new - x.mean(0)) / x.std(0), np.ones(30)] @ w
        np.testing.assert_allclose(ridge(x, y, lam)(new), want, atol=1e-9)
    assert r2(y, y) == 1.0 and r2(y, np.full_like(y, y.mean())) == pytest.approx(0.0, abs=1e-12)


def test_the_penalty_is_chosen_on_trials_left_out():
    """A noiseless linear target takes the least penalty; a target unrelated to 40 inputs over
    few ticks the most."""
    rng = np.random.default_rng(1)
    xs = [rng.normal(size=(20, 40)) for _ in range(6)]
    w = rng.normal(size=40)
    assert choose_lambda(xs, [x @ w for x in xs]) == 0.1
    assert choose_lambda(xs, [rng.normal(size=20) for _ in xs]) == 1e4


def test_features_are_the_policys_and_the_frames(env, ckpt):
    """One (iii) trial: the points and the LSTM state are the policy's stepped by hand through the
    recorded observations, the grid the block sums of its softmax weights (numpy), the pixels the
    frames' block means, and the first tick's bend the slider's at the reset."""
    seed, state = 2000, "iii"
    got = trial_features(env, Policy.from_checkpoint(ckpt, warmup_ticks=0), seed, state, 4, 0.04)
    rec = run_episode(env, ScriptedExpert(env), seed, state, record=True)["frames"]
    n = len(rec["image"])
    assert {k: v.shape[0] for k, v in got.items()} == dict.fromkeys(got, n)
    policy = Policy.from_checkpoint(ckpt, warmup_ticks=0)
    policy.reset()
    for t in (0, 1, n // 2):
        while policy.tick <= t:
            policy.act({k: rec[k][policy.tick] for k in ("image", "tactile", "joints")})
        out = policy.output
        np.testing.assert_allclose(got["points"][t], out.points[0].reshape(-1).numpy(), atol=1e-6)
        np.testing.assert_allclose(got["hidden"][t], out.state[0].reshape(-1).numpy(), atol=1e-6)
        with torch.no_grad():
            frame = policy.bounds.scale_image(rec["image"][t])[None]
            w = policy.model.attention_maps(frame)[0].double().numpy()  # (K, 16, 16)
        cells = [
            w[:, 4 * r : 4 * r + 4, 4 * c : 4 * c + 4].sum((1, 2))
            for r in range(4)
            for c in range(4)
        ]
        np.testing.assert_allclose(got["grid"][t], np.stack(cells, 1).reshape(-1), atol=1e-6)
        im = np.asarray(rec["image"][t], np.float64) / 255
        block = [
            im[4 * r : 4 * r + 4, 4 * c : 4 * c + 4].mean((0, 1))
            for r in range(16)
            for c in range(16)
        ]
        np.testing.assert_allclose(got["pixels"][t], np.concatenate(block), atol=1e-12)
    env.reset(seed=seed, options={"bag_state": state})
    assert got["bend"][0] == pytest.approx(bend_ahead(env, 0.04), abs=1e-12)
    assert np.abs(got["bend"]).max() > 0.05  # a bent path: the direction turns


def test_the_command_prints_and_writes_the_probes(ckpt, tmp_path, capsys):
    out = tmp_path / "probe.json"
    argv = ["probe", "--checkpoint", str(ckpt), "--fit-trials", "3", "--trials", "1"]
    argv += ["--states", "iii"]
    assert main([*argv, "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "the bend of the path over the next 4 cm" in text and "R^2 (iii)" in text
    res = json.loads(out.read_text())
    assert (
        res["states"] == ["iii"] and res["fit_seeds"] == [0, 2] and res["test_seeds"] == [2000] * 2
    )
    k = 8  # the recipe's points
    values = {f: p["values"] for f, p in res["probes"].items()}
    assert values == {"points": 2 * k, "grid": 16 * k, "hidden": 16, "pixels": 768}
    for p in res["probes"].values():
        assert np.isfinite(p["r2"]) and p["r2"] <= 1.0
    for bad, match in (
        (["--seed", "1"], "overlap the fitting seeds"),
        (["--grid", "5"], "grid: the attention maps are 16 x 16 cells"),
        (["--fit-trials", "2"], "--fit-trials: expected an integer >= 3"),
        (["--states", "iv"], "unknown bag_state 'iv'"),
    ):
        with pytest.raises(SystemExit):
            main(["probe", "--checkpoint", str(ckpt), *bad])
        assert match in capsys.readouterr().err
