"""A learning-rate warm-up (zipdpl/research/warmup_lr.py): epoch e of a warm-up over W epochs
runs at lr (e + 1) / W, then at lr, seen by Adam's steps; the initial weights are the seed's as
without it; a run with it resumes exactly, and resuming it with another length (or without it)
is refused."""

import pytest
import torch
from tiny import adam_rates, assert_resume_is_exact, tiny_checkpoint, tiny_config

from zipdpl.checkpoint import load_checkpoint
from zipdpl.research.warmup_lr import main, warmup_hooks
from zipdpl.train import read_log, train


def test_warmup_per_epoch_and_exact_resume(demos, tmp_path, monkeypatch):
    """Counted in epochs (not batches: 2 batches per epoch here), seen by Adam's steps."""
    seen = adam_rates(monkeypatch)
    kw = dict(epochs=5, lr=2e-3)
    whole = tiny_checkpoint(demos, tmp_path / "whole", hooks=warmup_hooks(3), **kw)
    monkeypatch.undo()
    by_hand = [2e-3 / 3, 4e-3 / 3, 2e-3, 2e-3, 2e-3]  # lr x 1/3, 2/3, 1, then lr
    assert seen == pytest.approx([x for x in by_hand for _ in range(2)], rel=1e-12)
    rows = read_log(whole.parent / "log.jsonl")
    assert [r["lr"] for r in rows] == pytest.approx(by_hand, rel=1e-12)
    saved = load_checkpoint(whole)["train_config"]
    assert (saved["lr_schedule"], saved["warmup_epochs"]) == ("warmup", 3)

    assert_resume_is_exact(
        whole, tiny_config(demos, tmp_path / "broken", **kw), 2, hooks=warmup_hooks(3)
    )


def test_the_warmup_keeps_the_seeds_initial_weights(demos, tmp_path):
    """Only the rate changes: after one epoch at lr/W the weights differ from the constant run's,
    but both runs started from the same weights (W = 1 is the constant rate, bit for bit)."""
    const = load_checkpoint(tiny_checkpoint(demos, tmp_path / "const", epochs=1))["model"]
    one = load_checkpoint(tiny_checkpoint(demos, tmp_path / "w1", epochs=1, hooks=warmup_hooks(1)))
    slow = load_checkpoint(tiny_checkpoint(demos, tmp_path / "w4", epochs=1, hooks=warmup_hooks(4)))
    assert all(torch.equal(const[k], one["model"][k]) for k in const)
    assert not all(torch.equal(const[k], slow["model"][k]) for k in const)


def test_resuming_with_another_warmup_is_refused(demos, tmp_path):
    tiny_checkpoint(demos, tmp_path / "w", epochs=1, hooks=warmup_hooks(2))
    for hooks in (warmup_hooks(3), None):
        with pytest.raises(ValueError, match="changed settings .*(warmup_epochs|lr_schedule)"):
            train(tiny_config(demos, tmp_path / "w", epochs=2), resume=True,
                  progress_bar=False, hooks=hooks)  # fmt: skip


@pytest.mark.parametrize("bad", [0, -2, 1.5, True])
def test_bad_lengths_are_refused(bad):
    with pytest.raises(
        ValueError, match=f"warmup_epochs: expected an integer >= 1 epochs, got {bad!r}"
    ):
        warmup_hooks(bad)


def test_a_warmup_longer_than_the_run_is_refused(demos, tmp_path, capsys):
    argv = ["--warmup-epochs", "9", "--data", str(demos), "--out", str(tmp_path / "r")]
    assert main(argv + ["--epochs", "4", "--val", "0"]) == 2
    err = capsys.readouterr().err
    assert "--warmup-epochs 9: longer than the run (--epochs 4)" in err
    assert not (tmp_path / "r" / "checkpoint.pt").exists()
