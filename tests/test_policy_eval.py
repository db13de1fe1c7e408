"""The closed loop: the policy's path from observation to joint targets (checked against the model
by hand), every variant, the evaluation at tiny size, and the demo command's files."""

import json
import re

import numpy as np
import pytest
import torch
from meshcat_html import animation_tracks, commands, is_rotation, static_transforms
from tiny import make_tiny_demos, tiny_checkpoint

from zipdpl import demo as demo_mod
from zipdpl.checkpoint import load_checkpoint, model_from_checkpoint
from zipdpl.demo import OUTCOME_TEXT
from zipdpl.evaluate import evaluate, format_table, summarise
from zipdpl.evaluate import main as evaluate_main
from zipdpl.policy import Policy
from zipdpl.sim.rollout import OUTCOMES


@pytest.fixture(scope="module")
def ckpts(tmp_path_factory):
    root = tmp_path_factory.mktemp("policy")
    demos = make_tiny_demos(root / "demos")
    return {v: tiny_checkpoint(demos, root / v, variant=v, epochs=1) for v in "ABCDE"}


def test_act_is_the_models_step_scaled_back(ckpts, env):
    path = ckpts["D"]
    policy = Policy.from_checkpoint(path, warmup_ticks=0)  # every prediction sent from tick 0
    model, bounds = model_from_checkpoint(load_checkpoint(path))
    off = load_checkpoint(path)["command_offset"].numpy()
    obs, _ = env.reset(seed=1000, options={"bag_state": "i"})
    policy.reset()
    state = None
    for _ in range(3):
        a = policy.act(obs)
        # by hand: scale with the stored bounds, step, unscale, add the offset
        img = torch.from_numpy(obs["image"]).permute(2, 0, 1)[None].float() / 255
        lo, hi = bounds.joints_lo.numpy(), bounds.joints_hi.numpy()
        j = torch.from_numpy(np.clip((obs["joints"] - lo) / (hi - lo), 0, 1))[None].float()
        tac = torch.from_numpy(obs["tactile"]).permute(0, 3, 1, 2).reshape(6, 4, 4)
        tlo, thi = bounds.tactile_lo[:, None, None], bounds.tactile_hi[:, None, None]
        tac = ((tac - tlo) / (thi - tlo)).clamp(0, 1)[None]
        with torch.no_grad():
            out = model.step(img, tac, j, state)
        state = out.state
        want = out.joints[0].numpy() * (hi - lo) + lo + off
        np.testing.assert_allclose(a, want, atol=1e-6)
        assert a.shape == (8,) and a.dtype == np.float32
        obs = env.step(a)[0]
    h = policy.history
    assert len(h) == 3 and h[0]["points"].shape == (4, 2)
    assert (
        h[0]["predicted_image"].shape == (64, 64, 3) and h[0]["predicted_image"].dtype == np.uint8
    )
    assert h[0]["predicted_tactile"].shape == (2, 4, 4, 3)
    policy.reset()
    assert policy.history == [] and policy.state is None


@pytest.mark.parametrize("variant", list("ABCDE"))
def test_every_variant_runs_closed_loop(ckpts, env, variant):
    policy = Policy.from_checkpoint(ckpts[variant], variant=variant)
    obs, _ = env.reset(seed=1001, options={"bag_state": "ii"})
    policy.reset()
    for _ in range(2):
        obs, *_ = env.step(policy.act(obs))
    assert (policy.history[0]["predicted_tactile"] is None) == (variant in "AB")


def test_bad_observation(ckpts):
    policy = Policy.from_checkpoint(ckpts["D"])
    with pytest.raises(ValueError, match="missing 'tactile'"):
        policy.act({"image": np.zeros((64, 64, 3), np.uint8), "joints": np.zeros(8)})
    with pytest.raises(ValueError, match="image: expected uint8"):
        policy.act({"image": np.zeros((64, 64, 3)), "joints": np.zeros(8), "tactile": 0})


def test_evaluation_tiny(ckpts, tmp_path):
    res = evaluate(ckpts["D"], trials=2, seed=1000, max_ticks=4, progress_bar=False)
    assert res["seeds"] == [1000, 1001] and len(res["rows"]) == 6
    assert [r["bag_state"] for r in res["rows"]] == ["i", "i", "ii", "ii", "iii", "iii"]
    assert all(r["ticks"] <= 4 for r in res["rows"])
    assert res["states"]["ii"]["trials"] == 2
    table = format_table(res)
    assert "Table I" in table and "seeds 1000-1001" in table
    with pytest.raises(ValueError, match="overlap the seeds of the checkpoint's demonstrations"):
        evaluate(ckpts["D"], trials=2, seed=4, max_ticks=2, progress_bar=False)


def test_evaluation_two_workers_match_one(ckpts, tmp_path):
    one = evaluate(ckpts["B"], trials=1, seed=1000, max_ticks=3, progress_bar=False)
    two = evaluate(ckpts["B"], trials=1, seed=1000, workers=2, max_ticks=3, progress_bar=False)
    assert one["rows"] == two["rows"]  # deterministic, whichever process ran a trial


def test_summary_by_hand():
    rows = [
        {
            "bag_state": "i",
            "success": True,
            "dropped": False,
            "progress": 1.0,
            "load_max": 8.0,
            "load_mean": 4.0,
        },
        {
            "bag_state": "i",
            "success": False,
            "dropped": True,
            "progress": 0.2,
            "load_max": 30.0,
            "load_mean": 9.0,
        },
        {
            "bag_state": "i",
            "success": True,
            "dropped": False,
            "progress": 1.0,
            "load_max": 10.0,
            "load_mean": 6.0,
        },
    ]
    s = summarise(rows, ["i"])["states"]["i"]
    assert s["success_rate"] == pytest.approx(2 / 3)
    assert s["load_max"] == pytest.approx(9.0) and s["load_mean"] == pytest.approx(5.0)  # successes
    assert s["dropped"] == 1


def test_evaluate_command_writes_json_and_csv(ckpts, tmp_path, capsys):
    j, c = tmp_path / "r.json", tmp_path / "r.csv"
    rc = evaluate_main(
        [
            "--checkpoint",
            str(ckpts["C"]),
            "--trials",
            "1",
            "--max-ticks",
            "2",
            "--states",
            "iii",
            "--json",
            str(j),
            "--csv",
            str(c),
        ]
    )
    assert rc == 0 and json.loads(j.read_text())["states"]["iii"]["trials"] == 1
    assert c.read_text().startswith("seed,")
    assert evaluate_main(["--checkpoint", str(tmp_path / "none.pt")]) == 2
    assert "no such checkpoint" in capsys.readouterr().err


def test_demo_fast_writes_its_files(ckpts, tmp_path, capsys):
    rc = demo_mod.main(["--fast", "--checkpoint", str(ckpts["D"]), "--out", str(tmp_path)])
    assert rc == 0
    for name in ("unzip.html", "snapshots_i.png", "snapshots_ii.png", "snapshots_iii.png"):
        assert (tmp_path / name).stat().st_size > 10_000, name
    trials = json.loads((tmp_path / "demo.json").read_text())["trials"]
    assert sorted(trials) == ["i", "ii", "iii"] and all(t["ticks"] <= 20 for t in trials.values())
    out = capsys.readouterr().out
    assert "state (ii)" in out and str(tmp_path / "unzip.html") in out
    # each trial says how it ended, and the expert's trial on the same bag is there beside it
    expert = json.loads((tmp_path / "demo.json").read_text())["expert"]
    for state in ("i", "ii", "iii"):
        for who, t in (("model D", trials[state]), ("expert", expert[state])):
            assert t["outcome"] in OUTCOMES
            assert f"{who}:" in out and OUTCOME_TEXT[t["outcome"]] in out
    # the animation shows the robot: every drawn node is a rotation of scale 1 before it plays,
    # and every keyframe's quaternion is a unit one
    cmds = commands(tmp_path / "unzip.html")
    static = static_transforms(cmds)
    tracks = animation_tracks(cmds)
    geoms = [p for p in static if re.fullmatch(r"/meshcat/zipdpl/geom\d+", p)]
    assert len(geoms) > 20
    for p in geoms:
        assert is_rotation(static[p][:3, :3]), p
        assert np.allclose(np.linalg.norm(tracks[p][".quaternion"], axis=1), 1.0), p


def test_warmup_holds_the_pose_then_sends_predictions(ckpts, env):
    policy = Policy.from_checkpoint(ckpts["D"], warmup_ticks=2)
    plain = Policy.from_checkpoint(ckpts["D"], warmup_ticks=0)
    obs, _ = env.reset(seed=1002, options={"bag_state": "iii"})
    policy.reset()
    plain.reset()
    for t in range(4):
        a, b = policy.act(obs), plain.act(obs)
        if t < 2:  # held: the measured arm joints, the gripper shut
            np.testing.assert_array_equal(a[:7], obs["joints"][:7])
            assert a[7] == 0.0
        else:  # the model stepped through the same observations: the same prediction
            np.testing.assert_allclose(a, b, atol=1e-6)
        obs = dict(obs, joints=obs["joints"] + 0.01)  # a new observation (the robot stays put)
    with pytest.raises(ValueError, match="warmup_ticks"):
        Policy.from_checkpoint(ckpts["D"], warmup_ticks=-1)


def test_stand_still_baseline_is_the_held_arm_through_the_same_protocol(env, tmp_path, capsys):
    from zipdpl.evaluate import STAND_STILL
    from zipdpl.sim.expert import StandStill
    from zipdpl.sim.rollout import run_episode

    res = evaluate(STAND_STILL, trials=1, seed=1000, states=["ii"], max_ticks=25)
    row = res["rows"][0]
    assert row == run_episode(env, StandStill(), 1000, "ii", max_ticks=25)
    assert res["variant"] == "stand still" and res["epoch"] is None
    assert row["outcome"] == "stalled" and row["progress"] < 0.01 and not row["dropped"]
    # the held arm: the targets are the measured angles, the gripper shut
    obs, _ = env.reset(seed=1000, options={"bag_state": "ii"})
    a = StandStill().act(obs)
    assert a.dtype == np.float32 and a[7] == 0.0
    np.testing.assert_array_equal(a[:7], obs["joints"][:7])
    rc = evaluate_main(["--stand-still", "--trials", "1", "--states", "i", "--max-ticks", "5"])
    assert rc == 0 and "the arm held still" in capsys.readouterr().out


def test_command_offset_is_the_checkpoints_offset_or_none(ckpts):
    ckpt = load_checkpoint(ckpts["D"])
    with_offset = Policy.from_checkpoint(ckpt)
    assert torch.equal(with_offset.command_offset, ckpt["command_offset"].float())
    assert torch.equal(
        Policy.from_checkpoint(ckpt, use_command_offset=False).command_offset, torch.zeros(8)
    )
    model, bounds = model_from_checkpoint(ckpt)
    with pytest.raises(ValueError, match="use_command_offset=False"):
        Policy(model, bounds, command_offset=False)
    with pytest.raises(ValueError, match="expected 8 finite values"):
        Policy(model, bounds, command_offset=np.zeros(7))
