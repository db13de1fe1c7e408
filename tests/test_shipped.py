"""The shipped checkpoint and its evaluation: it loads safely, was evaluated on today's scene,
reruns two of its committed trials to the same ends and loads, and its tables agree with the trial
rows (counted here) and with what docs/results.md reports."""

import json
from pathlib import Path

import numpy as np
import pytest

from zipdpl.checkpoint import load_checkpoint
from zipdpl.policy import Policy
from zipdpl.sim.env import SCENE_VERSION
from zipdpl.sim.rollout import OUTCOMES, run_episode

CK = Path(__file__).resolve().parents[1] / "data" / "sample" / "checkpoints"


def test_shipped_checkpoint_loads_as_model_d():
    """The shipped D is the default recipe of ``python -m zipdpl train`` on the 36 demos of
    today's scene, and its committed evaluation ran on that scene."""
    from zipdpl.checkpoint import checkpoint_name
    from zipdpl.train import DEFAULT_EPOCHS, TrainConfig

    ck = load_checkpoint(CK / "D.pt")
    assert ck["variant"] == "D" and ck["epoch"] == DEFAULT_EPOCHS and "optimizer" not in ck
    assert len(ck["train_files"]) == 36 and sorted(ck["demo_seeds"]) == list(range(36))
    assert checkpoint_name(ck) == "D" and ck["config"]["joint_output"] == "step"
    recipe = TrainConfig()
    fields = ("lr", "lr_schedule", "window", "window_to_end", "burn_in", "labels", "joint_output")
    for k in (*fields, "joints_noise", "image_noise", "batch_size", "joint_loss"):
        assert ck["train_config"][k] == getattr(recipe, k), k
    res = json.loads((CK / "D.eval.json").read_text())
    assert res["scene_version"] == res["trained_scene_version"] == ck["scene_version"]
    assert ck["scene_version"] == SCENE_VERSION
    assert {"cpu", "torch", "mujoco"} <= set(res["machine"])  # where its trials replay exactly
    policy = Policy.from_checkpoint(CK / "D.pt", variant="D")
    # the commands are the labels: no offset on the arm; the gripper's squeeze (commanded shut,
    # measured 0.7 mm open on the puller)
    assert float(policy.command_offset[:7].abs().max()) == 0.0
    assert policy.command_offset[7] == pytest.approx(-0.0007, abs=2e-4)


def committed_trials():
    """Three committed trials of the shipped D's evaluations, as (file, row): of D.eval.json the
    opened trial that took fewest ticks and the one that took most (it opened in every trial), and
    of D.eval_warmup5.json the failed trial that got least far (it ran the whole 10 s)."""
    rows = json.loads((CK / "D.eval.json").read_text())["rows"]
    opened = [r for r in rows if r["outcome"] == "opened"]
    picks = [("D.eval.json", min(opened, key=lambda r: r["ticks"]))]
    picks.append(("D.eval.json", max(opened, key=lambda r: r["ticks"])))
    rows5 = json.loads((CK / "D.eval_warmup5.json").read_text())["rows"]
    failed = min((r for r in rows5 if not r["success"]), key=lambda r: r["progress"])
    return [*picks, ("D.eval_warmup5.json", failed)]


@pytest.mark.parametrize(
    "name,row", committed_trials(), ids=lambda x: x if isinstance(x, str) else x["outcome"]
)
def test_shipped_model_reruns_its_committed_trials(env, name, row):
    """The model itself, not its metadata: three of the committed trials rerun here end as
    committed, and the Table II loads and jammed ticks of a trial are its per-tick values' max,
    mean and count. The evaluation ran one torch thread per worker; so does this rerun. On the
    machine that made the evaluation (its ``machine``: the same CPU model, torch and MuJoCo) the
    rerun is exact; on another CPU the last digits differ and a trial amplifies them, so there it
    ends the same way within 2 ticks, 0.01 of the zipper and 3 % of the loads (the shipped D's 90
    trials, rerun on a second CPU: ticks within 2, progress within 0.006, loads within 2.5 %)."""
    import torch

    from zipdpl.evaluate import machine

    res = json.loads((CK / name).read_text())
    policy = Policy.from_checkpoint(
        CK / "D.pt",
        use_command_offset=res["command_offset"],
        keep_history=False,
        warmup_ticks=res["warmup_ticks"],
    )
    jammed = []  # info["jammed"] after each tick

    def keep_jammed(tick, obs, info, action):
        if tick > 0:
            jammed.append(info["jammed"])

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        got = run_episode(
            env,
            policy,
            row["seed"],
            row["bag_state"],
            record=True,
            max_ticks=res["max_ticks"],
            on_tick=keep_jammed,
        )
    finally:
        torch.set_num_threads(threads)
    # the rerun's own figures are its per-tick values'
    loads = got["frames"]["load"][1:]  # after each tick (the first is the reset's)
    assert len(loads) == len(jammed) == got["ticks"]
    assert got["load_max"] == pytest.approx(max(loads), rel=1e-9)
    assert got["load_mean"] == pytest.approx(np.mean(loads), rel=1e-9)
    assert got["jammed_ticks"] == sum(jammed)
    # and they are the committed trial's
    for k in ("seed", "bag_state", "success", "dropped", "outcome"):
        assert got[k] == row[k], k
    here = {k: v for k, v in machine().items() if k != "platform"}
    there = {k: v for k, v in res.get("machine", {}).items() if k != "platform"}
    if here == there:
        for k in ("ticks", "jammed_ticks"):
            assert got[k] == row[k], k
        for k in ("progress", "load_max", "load_mean"):
            assert got[k] == pytest.approx(row[k], rel=1e-6), k
    else:
        for k in ("ticks", "jammed_ticks"):
            assert abs(got[k] - row[k]) <= 2, k
        assert got["progress"] == pytest.approx(row["progress"], abs=0.01)
        for k in ("load_max", "load_mean"):
            assert got[k] == pytest.approx(row[k], rel=0.03), k


def by_hand(rows) -> dict:
    """Table I and II's figures of ``rows``, counted here: trials, successes, drops, outcomes,
    and the loads' means over the successful trials."""
    ok = [r for r in rows if r["success"]]
    return {
        "trials": len(rows),
        "successes": len(ok),
        "success_rate": len(ok) / len(rows),
        "dropped": sum(1 for r in rows if r["dropped"]),
        "outcomes": {o: sum(1 for r in rows if r["outcome"] == o) for o in OUTCOMES},
        "load_max": sum(r["load_max"] for r in ok) / len(ok) if ok else None,
        "load_mean": sum(r["load_mean"] for r in ok) / len(ok) if ok else None,
    }


@pytest.mark.parametrize("name", ["D.eval.json", "D.eval_warmup5.json"])
def test_shipped_evaluation_is_consistent(name):
    from zipdpl.policy import WARMUP_TICKS

    res = json.loads((CK / name).read_text())
    assert res["trials_per_state"] == 30 and res["seeds"] == [1000, 1029]
    assert res["warmup_ticks"] == (WARMUP_TICKS if name == "D.eval.json" else 5)
    assert res["epoch"] == load_checkpoint(CK / "D.pt")["epoch"]  # made from this checkpoint
    assert not set(range(1000, 1030)) & set(load_checkpoint(CK / "D.pt")["demo_seeds"])
    rows = res["rows"]
    assert len(rows) == 90
    for state in ("i", "ii", "iii"):  # seeds 1000-1029 once each in every state
        assert sorted(r["seed"] for r in rows if r["bag_state"] == state) == list(range(1000, 1030))
    # the committed tables, counted again from the rows here
    counted = {st: by_hand([r for r in rows if r["bag_state"] == st]) for st in ("i", "ii", "iii")}
    counted["overall"] = by_hand(rows)
    for state, want in counted.items():
        block = res["overall"] if state == "overall" else res["states"][state]
        for k, v in want.items():
            assert block[k] == (v if v is None else pytest.approx(v)), (state, k)
    # docs/results.md's Table I quotes these counts: it must follow the committed evaluation
    docs = (CK.parents[2] / "docs" / "results.md").read_text()
    counts = " | ".join(
        f"{100 * c['successes'] / c['trials']:.1f} % ({c['successes']}/{c['trials']})"
        for c in counted.values()
    )
    assert f"| {counts} |" in docs, f"docs/results.md does not quote {name}: {counts}"


def test_reproduction_rows_agree_with_checkpoints_and_docs():
    """The ablation's committed rows (data/sample/ablation/): models A-E, each for the same
    training seeds, with today's recipe on today's scene; the released A, B, C and E are the first
    seed's runs, D's first row is the shipped D's committed evaluation (the same run), and
    docs/results.md holds the tables built from exactly these rows."""
    from zipdpl.experiment import row_from_results
    from zipdpl.reproduce import BEGIN, END, load_rows, tables_markdown
    from zipdpl.train import DEFAULT_EPOCHS

    rows = load_rows(CK.parent / "ablation")
    seeds = {m: sorted(r["seed"] for r in rows if r["name"] == m) for m in "ABCDE"}
    assert all(s == seeds["D"] for s in seeds.values()) and seeds["D"], seeds
    assert sorted(r["name"] for r in rows) == sorted(list("ABCDE") * len(seeds["D"]))
    first = seeds["D"][0]
    for r in rows:
        n = r["trials_per_state"]
        assert n == 30 and r["variant"] == r["name"] and r["overrides"] == ""
        assert r["setting"] == "paper" and r["epochs"] == DEFAULT_EPOCHS
        assert r["scene_version"] == SCENE_VERSION
        for state, k in r["successes"].items():
            total = 3 * n if state == "all" else n
            assert r["success"][state] == pytest.approx(k / total)
            if state != "all":
                assert sum(r["outcomes"][state].values()) == n
        if r["seed"] == first and r["name"] != "D":
            ck = load_checkpoint(CK / f"{r['name']}.pt")
            assert ck["variant"] == r["name"] and ck["epoch"] == r["epochs"]
            assert ck["train_config"]["seed"] == first and "optimizer" not in ck
            assert sorted(ck["demo_seeds"]) == list(range(36))
            assert ck["scene_version"] == SCENE_VERSION
    # D's first row: the shipped D's evaluation, counted again from its trial rows
    (d,) = [r for r in rows if r["name"] == "D" and r["seed"] == first]
    res = json.loads((CK / "D.eval.json").read_text())
    assert load_checkpoint(CK / "D.pt")["train_config"]["seed"] == first
    again = row_from_results(res, name="D", seed=first)
    for k in ("successes", "load", "drops", "outcomes", "epochs", "scene_version"):
        assert json.loads(json.dumps(again[k])) == d[k], k
    for state in ("i", "ii", "iii"):
        mine = [t for t in res["rows"] if t["bag_state"] == state]
        assert d["successes"][state] == sum(t["success"] for t in mine)
    docs = (CK.parents[2] / "docs" / "results.md").read_text()
    assert f"{BEGIN}\n{tables_markdown(rows)}\n{END}" in docs, "run reproduce --tables-only"
