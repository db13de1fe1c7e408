"""The shipped checkpoint and its evaluation: they load safely and agree with what docs/results.md
reports (the table is checked against the trial rows, recomputed here)."""

import json
from pathlib import Path

import pytest

from zipdpl.evaluate import summarise
from zipdpl.policy import Policy
from zipdpl.train import load_checkpoint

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
