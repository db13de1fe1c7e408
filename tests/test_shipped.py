"""The shipped checkpoint and its evaluation: it loads safely, was evaluated on today's scene,
reruns three of its committed trials to the same ends and loads (within tolerances measured across
hosts), runs a trial bit-identically twice in one process and in a second one, and its tables
agree with the trial rows (counted here) and with what docs/results.md reports."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from zipdpl.checkpoint import load_checkpoint
from zipdpl.policy import Policy
from zipdpl.sim.env import SCENE_VERSION
from zipdpl.sim.rollout import OUTCOMES, run_episode

CK = Path(__file__).resolve().parents[1] / "data" / "sample" / "checkpoints"

# How far a rerun of a committed trial may be from it on any host of the project's kind: ticks and
# jammed ticks (absolute), the zipper's progress (absolute), the loads (relative). The measured
# differences, and the margin: test_shipped_model_reruns_its_committed_trials's docstring.
TOLERANCE = {"ticks": 3, "jammed_ticks": 3, "progress": 0.015, "load_max": 0.04, "load_mean": 0.04}
SAME = ("seed", "bag_state", "success", "dropped", "outcome")  # equal on every host
FRAMES = ("image", "tactile", "joints", "action", "load", "progress")  # per-tick, from ``record``


def test_shipped_checkpoint_loads_as_model_d():
    """The shipped D is the default recipe of ``python -m zipdpl train`` on the 36 demos of
    today's scene, and its committed evaluation ran on that scene."""
    from zipdpl.checkpoint import checkpoint_name
    from zipdpl.train import DEFAULT_EPOCHS, TrainConfig

    ck = load_checkpoint(CK / "D.pt")
    assert ck["variant"] == "D" and ck["epoch"] == DEFAULT_EPOCHS and "optimizer" not in ck
    assert len(ck["train_files"]) == 36 and sorted(ck["demo_seeds"]) == list(range(36))
    assert checkpoint_name(ck) == "D" and ck["config"]["joint_output"] == "step"
    from zipdpl.checkpoint import ABSENT_CONFIG, ABSENT_MEANS, config_from_dict
    from zipdpl.model import ModelConfig

    recipe = TrainConfig()
    fields = ("lr", "window", "window_to_end", "labels", "joints_noise", "image_noise")
    for k in (*fields, "batch_size", "joint_loss", "average_epochs", "epochs", "precision"):
        assert ck["train_config"][k] == getattr(recipe, k), k
    assert ck["train_config"]["overrides"] == {}  # the defaults, no --set
    # no study's hook: a constant lr, no burn-in, no feedback (what the core does alone)
    for k in ("lr_schedule", "burn_in", "feedback"):
        assert ck["train_config"].get(k, ABSENT_MEANS[k]) == ABSENT_MEANS[k], k
    # the model is ModelConfig's default, every field stored: the recipe's D (the step output,
    # eight points, the maps on a 2 x 2 grid, the change of the reading beside the reading,
    # detached); a field added since is absent: checkpoint.ABSENT_CONFIG names it, and what its
    # absence means is today's default
    default = ModelConfig()
    assert set(ck["config"]) <= set(default.__dict__)
    added = set(default.__dict__) - set(ck["config"])
    assert added <= set(ABSENT_CONFIG)
    assert all(ABSENT_CONFIG[k] == getattr(default, k) for k in added)
    assert config_from_dict(ck["config"]) == ModelConfig()
    assert ck["config"]["num_points"] == 8 and ck["config"]["tactile_step_detached"] is True
    assert ck["config"]["map_grid"] == 2
    res = json.loads((CK / "D.eval.json").read_text())
    assert res["scene_version"] == res["trained_scene_version"] == ck["scene_version"]
    assert ck["scene_version"] == SCENE_VERSION
    assert {"cpu", "torch", "mujoco"} <= set(res["machine"])  # where it ran (it pins no digits)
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


def rerun(env, res: dict, seed: int, bag_state: str, source=CK / "D.pt", max_ticks=None) -> dict:
    """One closed-loop trial of ``source`` (a checkpoint's path, or a checkpoint dict) set up as
    the evaluation ``res`` ran its trials (its command offset and warm-up), in the process state
    of an evaluation worker (``zipdpl.evaluate._init_worker``: one torch thread, subnormal floats
    flushed). Returns ``run_episode``'s summary with ``frames`` (every tick's observations, action,
    load and progress) and ``jammed`` (``info["jammed"]`` after each tick). ``max_ticks``: cut
    the trial there; None: the evaluation's own limit."""
    import torch

    from zipdpl.perf import flush_denormals

    policy = Policy.from_checkpoint(
        source,
        use_command_offset=res["command_offset"],
        keep_history=False,
        warmup_ticks=res["warmup_ticks"],
    )
    jammed = []

    def keep_jammed(tick, obs, info, action):
        if tick > 0:
            jammed.append(info["jammed"])

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    flush_denormals()  # process-wide, as in every evaluation worker
    try:
        got = run_episode(
            env,
            policy,
            seed,
            bag_state,
            record=True,
            max_ticks=res["max_ticks"] if max_ticks is None else max_ticks,
            on_tick=keep_jammed,
        )
    finally:
        torch.set_num_threads(threads)
    got["jammed"] = jammed
    return got


def off_tolerance(got: dict, row: dict) -> list[str]:
    """The fields in which the rerun ``got`` is not the committed trial ``row``: any of ``SAME``
    that differs, and any of ``TOLERANCE`` further from the row's value than its tolerance (the
    loads relative to the row's). An empty list: the rerun is the committed trial."""
    off = [k for k in SAME if got[k] != row[k]]
    for k in ("ticks", "jammed_ticks", "progress"):
        if abs(got[k] - row[k]) > TOLERANCE[k]:
            off.append(k)
    for k in ("load_max", "load_mean"):
        if abs(got[k] - row[k]) > TOLERANCE[k] * abs(row[k]):
            off.append(k)
    return off


@pytest.mark.parametrize(
    "name,row", committed_trials(), ids=lambda x: x if isinstance(x, str) else x["outcome"]
)
def test_shipped_model_reruns_its_committed_trials(env, name, row):
    """The model itself, not its metadata: three of the committed trials, rerun here in full, end
    as committed within ``TOLERANCE`` (``off_tolerance``), and the Table II loads and jammed ticks
    of a trial are its per-tick values' max, mean and count.

    The same on every host: a CPU's label does not pin its numerics (two hosts labelled
    "AMD EPYC" with the same torch 2.13.0+cpu and MuJoCo 4.0.1 gave progress 0.98850 against the
    committed 0.98809 in seeds 1004 (i) and 1024 (ii), issue 25), and a trial amplifies the last
    digits. The tolerances stand above the largest differences measured by rerunning whole
    committed evaluations, 90 trials each (`python -m zipdpl evaluate --checkpoint
    data/sample/checkpoints/D.pt --trials 30 --seed 1000 --workers 1`, one torch thread, seeds
    1000-1029 in each state; docs/research-log.md, 2026-12-18 and 2026-12-21):

    - D.eval.json on a host of its own numerics (2026-12-21, AMD EPYC family 25 model 1, AVX2):
      all 90 trials bit-identical;
    - D.eval.json there with torch's kernels without SIMD (``ATEN_CPU_CAPABILITY=default``, as
      another CPU's dispatch): ticks within 1 (79 of 90 equal), jammed ticks within 1, progress
      within 0.0066, load_max within 1.6 %, load_mean within 1.7 %;
    - D.eval_warmup5.json (made 2026-12-15 on another host) rerun on that one with ``--warmup 5``:
      no trial bit-identical; ticks within 2 (77 of 90 equal), jammed ticks within 1, progress
      within 0.0081, load_max within 1.5 %, load_mean within 1.0 %;
    - the shipped D's evaluation of 2026-12-15 rerun on a second host (2026-12-18): ticks within
      2, progress within 0.006, loads within 2.5 %.

    Every trial ended the same way in each (and Table II agreed to 0.005 N in 2026-12-21's). So:
    ticks and jammed ticks within 3 (measured 2 and 1), progress within 0.015 (measured 0.0081: an
    opened trial stops on the first tick past 0.98, so one tick more or less moves it by up to a
    tick's travel, about 0.009), the loads within 4 % (measured 2.5 %). Exact replay, where it is
    true (one machine, one
    process or two), is ``test_a_trial_is_bit_identical_in_one_process_and_in_two``; that the
    tolerances still tell another model apart, ``test_another_model_fails_the_comparison``."""
    res = json.loads((CK / name).read_text())
    got = rerun(env, res, row["seed"], row["bag_state"])
    # the rerun's own figures are its per-tick values'
    loads = got["frames"]["load"][1:]  # after each tick (the first is the reset's)
    assert len(loads) == len(got["jammed"]) == got["ticks"]
    assert got["load_max"] == pytest.approx(max(loads), rel=1e-9)
    assert got["load_mean"] == pytest.approx(np.mean(loads), rel=1e-9)
    assert got["jammed_ticks"] == sum(got["jammed"])
    # and they are the committed trial's
    summary = {k: got[k] for k in (*SAME, *TOLERANCE)}
    assert off_tolerance(got, row) == [], (summary, row)


def fastest_committed_trial() -> dict:
    """D.eval.json's opened trial that took fewest ticks (the cheapest to rerun in full)."""
    return committed_trials()[0][1]


@pytest.mark.parametrize("other", ["A.pt", "D.pt, joint_head.weight x 1.2"])
def test_another_model_fails_the_comparison(env, other):
    """The tolerances still bite: the committed trial that the shipped D opened fastest (seed
    1010 (i): 120 ticks, loads 7.27 / 6.88 N), rerun in full with another model, is outside them
    (``off_tolerance`` names the fields). Swapped in: the released A (no tactility), measured
    here at 139 ticks and loads 9.96 / 8.08 N (ticks and both loads off); and the shipped D with
    one weight tensor, the joint head's, scaled by 1.2: 107 ticks, loads 7.41 / 7.03 N (ticks 4.3
    times their tolerance off). On this trial smaller changes were outside them too (measured on
    2026-12-24 with the D of the grid): that tensor x 1.05 (116 ticks), the LSTM's input weights x
    1.1 (load_max +4.3 %) and its recurrent weights x 1.1 (load_max +5.0 %); but changes can hide
    in an easy trial: with the D before the grid, that tensor x 1.05, the input weights x 1.1 and
    the recurrent weights x 1.2 stayed within them."""
    row = fastest_committed_trial()
    res = json.loads((CK / "D.eval.json").read_text())
    if other == "A.pt":
        source = CK / "A.pt"
    else:
        source = load_checkpoint(CK / "D.pt")
        source["model"]["joint_head.weight"] = source["model"]["joint_head.weight"] * 1.2
    got = rerun(env, res, row["seed"], row["bag_state"], source=source)
    assert off_tolerance(got, row), ({k: got[k] for k in (*SAME, *TOLERANCE)}, row)


def save_trial(out: str, seed: int, bag_state: str, max_ticks: int):
    """Run ``rerun`` of the shipped D in a simulator of its own and write its frames to
    ``out``.npz and the rest of its summary to ``out``.json (what a second process runs)."""
    from zipdpl.sim import UnzipEnv

    env = UnzipEnv()
    try:
        res = json.loads((CK / "D.eval.json").read_text())
        got = rerun(env, res, seed, bag_state, max_ticks=max_ticks)
    finally:
        env.close()
    np.savez(f"{out}.npz", **{k: np.asarray(v) for k, v in got.pop("frames").items()})
    Path(f"{out}.json").write_text(json.dumps(got))


def trial_in_a_new_process(out: Path, seed: int, bag_state: str, max_ticks: int) -> dict:
    """``save_trial`` in a fresh interpreter; its summary and frames, read back."""
    code = (
        f"import sys; sys.path.insert(0, {str(Path(__file__).parent)!r}); import test_shipped; "
        f"test_shipped.save_trial({str(out)!r}, {seed}, {bag_state!r}, {max_ticks})"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=300)
    got = json.loads(Path(f"{out}.json").read_text())
    with np.load(f"{out}.npz") as f:
        got["frames"] = {k: f[k] for k in f.files}
    return got


def test_a_trial_is_bit_identical_in_one_process_and_in_two(env, tmp_path):
    """Exact determinism, where it holds: on one machine a trial of the shipped D (the committed
    trial it opened fastest, cut at 60 ticks) run twice in this process, in the same simulator, and
    once more in a fresh interpreter gives the same bits in every tick's image, tactility, joints,
    action, load and progress, and the same summary. (Across hosts it does not hold:
    ``test_shipped_model_reruns_its_committed_trials``.)"""
    row = fastest_committed_trial()
    res = json.loads((CK / "D.eval.json").read_text())
    runs = [rerun(env, res, row["seed"], row["bag_state"], max_ticks=60) for _ in range(2)]
    runs.append(trial_in_a_new_process(tmp_path / "trial", row["seed"], row["bag_state"], 60))
    first = runs[0]
    assert first["ticks"] == 60 and not first["success"]  # cut, not ended
    for i, again in enumerate(runs[1:], 1):
        for k in FRAMES:
            a, b = np.asarray(first["frames"][k]), np.asarray(again["frames"][k])
            assert a.shape == b.shape and a.dtype == b.dtype, (i, k)
            assert np.array_equal(a, b), (i, k)  # the same bits (no NaN here: refused upstream)
        for k in (*SAME, *TOLERANCE, "warnings", "jammed"):
            assert again[k] == first[k], (i, k)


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
    from zipdpl.checkpoint import checkpoint_name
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
            # today's recipe: no field differs from the variant's defaults (a model of an older
            # recipe is named by what it changes, e.g. "A+map_grid=0")
            assert checkpoint_name(ck) == r["name"], checkpoint_name(ck)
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
