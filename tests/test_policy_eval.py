"""The closed loop: the policy's path from observation to joint targets (checked against the model
by hand), every variant, the evaluation at tiny size, and the demo command's files."""

import csv
import json
import re

import numpy as np
import pytest
import torch
from meshcat_html import (
    animation_tracks,
    assert_frames_show,
    commands,
    geom_poses,
    static_transforms,
)
from tiny import make_tiny_demos, tiny_checkpoint

from zipdpl import demo as demo_mod
from zipdpl.checkpoint import load_checkpoint, model_from_checkpoint
from zipdpl.demo import OUTCOME_TEXT
from zipdpl.evaluate import evaluate, format_table, summarise
from zipdpl.evaluate import main as evaluate_main
from zipdpl.policy import WARMUP_TICKS, Policy
from zipdpl.sim.expert import ScriptedExpert
from zipdpl.sim.rollout import OUTCOMES, run_episode


@pytest.fixture(scope="module")
def ckpts(tmp_path_factory):
    root = tmp_path_factory.mktemp("policy")
    demos = make_tiny_demos(root / "demos")
    return {v: tiny_checkpoint(demos, root / v, variant=v, epochs=1) for v in "ABCDE"}


def step_by_hand(model, bounds, offset, obs, state):
    """One tick of ``Policy.act`` written out: scale with the stored bounds, step, unscale, add
    the offset. Returns the (8,) targets and the model's new state."""
    img = torch.from_numpy(obs["image"]).permute(2, 0, 1)[None].float() / 255
    lo, hi = bounds.joints_lo.numpy(), bounds.joints_hi.numpy()
    j = torch.from_numpy(np.clip((obs["joints"] - lo) / (hi - lo), 0, 1))[None].float()
    tac = None
    if model.cfg.use_tactile:
        tac = torch.from_numpy(obs["tactile"]).permute(0, 3, 1, 2).reshape(6, 4, 4)
        tlo, thi = bounds.tactile_lo[:, None, None], bounds.tactile_hi[:, None, None]
        tac = ((tac - tlo) / (thi - tlo)).clamp(0, 1)[None]
    with torch.no_grad():
        out = model.step(img, tac, j, state)
    return out.joints[0].numpy() * (hi - lo) + lo + offset, out.state


@pytest.mark.parametrize("variant", list("ABCDE"))
def test_act_is_the_models_step_scaled_back(ckpts, env, variant):
    ckpt = load_checkpoint(ckpts[variant])
    policy = Policy.from_checkpoint(ckpt, variant=variant, warmup_ticks=0)  # sent from tick 0
    model, bounds = model_from_checkpoint(ckpt)
    off = ckpt["command_offset"].numpy()
    obs, _ = env.reset(seed=1000, options={"bag_state": "i"})
    policy.reset()
    state = None
    for _ in range(3):  # (or until the untrained model drops the puller)
        a = policy.act(obs)
        want, state = step_by_hand(model, bounds, off, obs, state)
        np.testing.assert_allclose(a, want, atol=1e-6)
        assert a.shape == (8,) and a.dtype == np.float32
        obs, _, terminated, *_ = env.step(a)
        if terminated:
            break
    h = policy.history
    assert len(h) >= 2 and h[0]["points"].shape == (8, 2)
    assert (
        h[0]["predicted_image"].shape == (64, 64, 3) and h[0]["predicted_image"].dtype == np.uint8
    )
    assert h[0]["paper_image"].shape == (64, 64, 3) and h[0]["paper_points"].shape == (8, 2)
    if model.cfg.image_step_head:  # the prediction is the change's decoder's, beside the paper's
        assert not np.array_equal(h[0]["predicted_image"], h[0]["paper_image"])
    if variant in "AB":  # no tactility: none predicted
        assert h[0]["predicted_tactile"] is None
    else:
        assert h[0]["predicted_tactile"].shape == (2, 4, 4, 3)
    policy.reset()
    assert policy.history == [] and policy.state is None


def test_a_policy_without_predictions_acts_alike(ckpts, env):
    """``Policy(predict=False)``, as the evaluation's workers run it: the same actions, tick by
    tick, without the image's, tactility's and points' predictions and without a history."""
    ckpt = load_checkpoint(ckpts["D"])
    full = Policy.from_checkpoint(ckpt, warmup_ticks=0)
    lean = Policy.from_checkpoint(ckpt, warmup_ticks=0, predict=False)
    obs, _ = env.reset(seed=3)
    for _ in range(4):
        a, b = full.act(obs), lean.act(obs)
        np.testing.assert_array_equal(a, b)
        obs, _, terminated, *_ = env.step(a)
        if terminated:
            break
    assert lean.history == [] and lean.output.image is None and full.output.image is not None


def test_bad_observation(ckpts):
    policy = Policy.from_checkpoint(ckpts["D"])
    with pytest.raises(ValueError, match="missing 'tactile'"):
        policy.act({"image": np.zeros((64, 64, 3), np.uint8), "joints": np.zeros(8)})
    with pytest.raises(ValueError, match="image: expected uint8"):
        policy.act({"image": np.zeros((64, 64, 3)), "joints": np.zeros(8), "tactile": 0})


def test_evaluation_tiny(ckpts, env):
    res = evaluate(ckpts["D"], trials=2, seed=1000, max_ticks=4, progress_bar=False)
    assert res["seeds"] == [1000, 1001] and len(res["rows"]) == 6
    # each row is the trial run_episode gives with the same policy (the default warm-up, the
    # checkpoint's offset), seed and bag state, on one torch thread as evaluate's workers run
    policy = Policy.from_checkpoint(ckpts["D"], keep_history=False)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        want = [
            run_episode(env, policy, seed, state, max_ticks=4)
            for state in ("i", "ii", "iii")
            for seed in (1000, 1001)
        ]
    finally:
        torch.set_num_threads(threads)
    assert res["rows"] == want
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
            "2",
            "--max-ticks",
            "2",
            "--states",
            "ii,iii",
            "--json",
            str(j),
            "--csv",
            str(c),
        ]
    )
    res = json.loads(j.read_text())
    assert rc == 0 and res["states"]["iii"]["trials"] == 2 and len(res["rows"]) == 4
    # the CSV holds the JSON's rows, one per trial, every field with its value
    with open(c, newline="") as f:
        csv_rows = list(csv.DictReader(f))
    assert csv_rows == [{k: str(v) for k, v in r.items()} for r in res["rows"]]
    assert [float(r["load_max"]) for r in csv_rows] == [r["load_max"] for r in res["rows"]]
    assert evaluate_main(["--checkpoint", str(tmp_path / "none.pt")]) == 2
    assert "no such checkpoint" in capsys.readouterr().err


def test_demo_fast_writes_its_files(ckpts, env, tmp_path, capsys):
    rc = demo_mod.main(["--fast", "--checkpoint", str(ckpts["D"]), "--out", str(tmp_path)])
    assert rc == 0
    for name in ("unzip.html", "snapshots_i.png", "snapshots_ii.png", "snapshots_iii.png"):
        assert (tmp_path / name).stat().st_size > 10_000, name
    written = json.loads((tmp_path / "demo.json").read_text())
    trials, expert = written["trials"], written["expert"]
    out = capsys.readouterr().out
    assert "state (ii)" in out and str(tmp_path / "unzip.html") in out
    # each trial says how it ended, and the expert's trial on the same bag is there beside it
    for state in ("i", "ii", "iii"):
        for who, t in (("model D", trials[state]), ("expert", expert[state])):
            assert t["outcome"] in OUTCOMES
            assert f"{who}:" in out and OUTCOME_TEXT[t["outcome"]] in out
    # the same trials run here: seed 1000, every state, cut at 20 ticks, the model with the
    # default warm-up, the expert on the same bag; and MuJoCo's pose of every drawn geom at each
    # frame the animation records (the reset, every 2nd tick, the last tick)
    cmds = commands(tmp_path / "unzip.html")
    geoms = [
        (int(m.group(1)), f"geom{m.group(1)}")
        for p in static_transforms(cmds)
        if (m := re.fullmatch(r"/meshcat/zipdpl/geom(\d+)", p))
    ]
    arm = [i for i, _ in geoms if env.model.body(env.model.geom_bodyid[i]).name.startswith("link")]
    assert len(geoms) > 20 and len(arm) >= 7  # the robot is drawn
    policy = Policy.from_checkpoint(ckpts["D"], warmup_ticks=WARMUP_TICKS)
    frames = []

    def keep_frame(tick, obs, info, action):
        if tick % 2 == 0 or info["done"]:
            frames.append(geom_poses(env, geoms))

    want, want_expert = {}, {}
    for state in ("i", "ii", "iii"):
        want[state] = run_episode(env, policy, 1000, state, max_ticks=20, on_tick=keep_frame)
        want_expert[state] = run_episode(env, ScriptedExpert(env), 1000, state, max_ticks=20)
    assert trials == want and expert == want_expert
    # the animation shows the robot: every geom, at every frame of the three trials and before
    # the animation plays, where MuJoCo had it, a rotation of scale 1
    assert_frames_show(animation_tracks(cmds), static_transforms(cmds), frames)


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
    from zipdpl.sim.expert import StandStill
    from zipdpl.sim.rollout import run_episode

    res = evaluate(StandStill(), trials=1, seed=1000, states=["ii"], max_ticks=25)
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
    assert rc == 0 and "the controller 'stand still'" in capsys.readouterr().out


def test_command_offset_is_the_checkpoints_offset_or_none(ckpts, env):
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
    # on the same observations the two send targets that differ by the offset, tick by tick
    plain = Policy.from_checkpoint(ckpt, use_command_offset=False, warmup_ticks=0)
    shifted = Policy.from_checkpoint(ckpt, warmup_ticks=0)
    obs, _ = env.reset(seed=1000, options={"bag_state": "i"})
    for _ in range(3):  # (or until the untrained model drops the puller)
        a, b = plain.act(obs), shifted.act(obs)
        np.testing.assert_allclose(b - a, ckpt["command_offset"].numpy(), atol=1e-6)
        obs, _, terminated, *_ = env.step(b)
        if terminated:
            break
    # and a trial without it runs, and goes elsewhere
    with_off, without = (
        run_episode(
            env,
            Policy.from_checkpoint(ckpt, use_command_offset=u, warmup_ticks=0),
            1000,
            "i",
            record=True,
            max_ticks=5,
        )["frames"]
        for u in (True, False)
    )
    assert not np.array_equal(with_off["joints"], without["joints"])
