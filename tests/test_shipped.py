"""The shipped checkpoint and its evaluation: they load safely and agree with what docs/results.md
reports (the table is checked against the trial rows, recomputed here)."""

import json
from pathlib import Path

import pytest

from zipdpl.checkpoint import load_checkpoint
from zipdpl.evaluate import summarise
from zipdpl.policy import Policy

CK = Path(__file__).resolve().parents[1] / "data" / "sample" / "checkpoints"


def test_shipped_checkpoint_loads_as_model_d():
    ck = load_checkpoint(CK / "D.pt")
    assert ck["variant"] == "D" and ck["epoch"] == 300 and "optimizer" not in ck
    assert len(ck["train_files"]) == 36 and sorted(ck["demo_seeds"]) == list(range(36))
    policy = Policy.from_checkpoint(CK / "D.pt", variant="D")
    assert policy.command_offset[7] == pytest.approx(-0.003, abs=2e-4)


@pytest.mark.parametrize("name", ["D.eval.json", "D.eval_warmup0.json"])
def test_shipped_evaluation_is_consistent(name):
    res = json.loads((CK / name).read_text())
    assert res["trials_per_state"] == 30 and res["seeds"] == [1000, 1029]
    assert res["epoch"] == load_checkpoint(CK / "D.pt")["epoch"]  # made from this checkpoint
    assert not set(range(1000, 1030)) & set(load_checkpoint(CK / "D.pt")["demo_seeds"])
    again = summarise(res["rows"])
    for state, block in again["states"].items():
        assert block == res["states"][state]
    assert len(res["rows"]) == 90
    # docs/results.md's Table I quotes these counts: it must follow the committed evaluation
    docs = (CK.parents[2] / "docs" / "results.md").read_text()
    counts = " | ".join(
        f"{100 * b['success_rate']:.1f} % ({b['successes']}/30)" for b in res["states"].values()
    )
    assert counts in docs, f"docs/results.md does not quote {name}: {counts}"


def test_reproduction_rows_agree_with_checkpoints_and_docs():
    """The ablation's committed rows (data/sample/ablation/): one per model A-E for the first
    training seed, each made from the committed checkpoint of that model, and docs/results.md holds
    the tables built from exactly these rows."""
    from zipdpl.reproduce import BEGIN, END, load_rows, tables_markdown

    rows = load_rows(CK.parent / "ablation")
    first = min(r["seed"] for r in rows)
    assert sorted(r["name"] for r in rows if r["seed"] == first) == list("ABCDE")
    for r in rows:
        n = r["trials_per_state"]
        assert n == 30 and r["variant"] == r["name"] and r["overrides"] == ""
        for state, k in r["successes"].items():
            total = 3 * n if state == "all" else n
            assert r["success"][state] == pytest.approx(k / total)
        if r["seed"] == first:  # the released checkpoint is that run's
            ck = load_checkpoint(CK / f"{r['name']}.pt")
            assert ck["variant"] == r["name"] and ck["epoch"] == r["epochs"] == 300
            assert sorted(ck["demo_seeds"]) == list(range(36))
    docs = (CK.parents[2] / "docs" / "results.md").read_text()
    assert f"{BEGIN}\n{tables_markdown(rows)}\n{END}" in docs, "run reproduce --tables-only"
