"""A step decay (zipdpl/research/step_lr.py): epochs before D run at lr, from D on at lr x F,
seen by Adam's steps; the initial weights are the seed's as without it; a run with it resumes
exactly across the decay, and resuming it with another decay (or without it) is refused."""

import pytest
import torch
from tiny import adam_rates, assert_resume_is_exact, tiny_checkpoint, tiny_config

from zipdpl.checkpoint import load_checkpoint
from zipdpl.research.step_lr import main, step_hooks
from zipdpl.train import read_log, train


def test_step_decay_per_epoch_and_exact_resume(demos, tmp_path, monkeypatch):
    """Counted in epochs (not batches: 2 batches per epoch here), seen by Adam's steps."""
    seen = adam_rates(monkeypatch)
    kw = dict(epochs=5, lr=2e-3)
    whole = tiny_checkpoint(demos, tmp_path / "whole", hooks=step_hooks(3, 0.1), **kw)
    monkeypatch.undo()
    by_hand = [2e-3, 2e-3, 2e-3, 2e-4, 2e-4]  # epochs 0-2 at lr, 3 and 4 at lr / 10
    assert seen == pytest.approx([x for x in by_hand for _ in range(2)], rel=1e-12)
    rows = read_log(whole.parent / "log.jsonl")
    assert [r["lr"] for r in rows] == pytest.approx(by_hand, rel=1e-12)
    saved = load_checkpoint(whole)["train_config"]
    assert (saved["lr_schedule"], saved["decay_epoch"], saved["decay_factor"]) == ("step", 3, 0.1)
    # interrupted after epoch 2, before the decay, and resumed
    assert_resume_is_exact(
        whole, tiny_config(demos, tmp_path / "broken", **kw), 2, hooks=step_hooks(3, 0.1)
    )


def test_the_decay_keeps_the_seeds_initial_weights(demos, tmp_path):
    """Only the rate changes: a decay after the run's one epoch, or by a factor of 1, is the
    constant rate bit for bit; a decay from epoch 1 of two epochs is not."""
    const = load_checkpoint(tiny_checkpoint(demos, tmp_path / "c", epochs=2))["model"]
    late = tiny_checkpoint(demos, tmp_path / "late", epochs=2, hooks=step_hooks(2, 0.1))
    one = tiny_checkpoint(demos, tmp_path / "one", epochs=2, hooks=step_hooks(1, 1.0))
    early = tiny_checkpoint(demos, tmp_path / "early", epochs=2, hooks=step_hooks(1, 0.1))
    for path in (late, one):
        got = load_checkpoint(path)["model"]
        assert all(torch.equal(const[k], got[k]) for k in const)
    got = load_checkpoint(early)["model"]
    assert not all(torch.equal(const[k], got[k]) for k in const)


def test_resuming_with_another_decay_is_refused(demos, tmp_path):
    tiny_checkpoint(demos, tmp_path / "s", epochs=1, hooks=step_hooks(1, 0.1))
    for hooks in (step_hooks(1, 0.5), step_hooks(2, 0.1), None):
        with pytest.raises(ValueError, match="changed settings .*(decay_|lr_schedule)"):
            train(tiny_config(demos, tmp_path / "s", epochs=2), resume=True,
                  progress_bar=False, hooks=hooks)  # fmt: skip


@pytest.mark.parametrize(
    "epoch, factor, what",
    [
        (0, 0.1, "decay_epoch: expected an integer >= 1 epochs, got 0"),
        (1.5, 0.1, "decay_epoch: expected an integer >= 1 epochs, got 1.5"),
        (3, 0, "factor: expected a finite number > 0, got 0"),
        (3, 2.0, r"factor: expected a decay, a number in \(0, 1\], got 2.0"),
    ],
)
def test_bad_decays_are_refused(epoch, factor, what):
    with pytest.raises(ValueError, match=what):
        step_hooks(epoch, factor)


def test_a_decay_after_the_run_is_refused(demos, tmp_path, capsys):
    argv = ["--decay-epoch", "4", "--data", str(demos), "--out", str(tmp_path / "r")]
    assert main(argv + ["--epochs", "4", "--val", "0"]) == 2
    err = capsys.readouterr().err
    assert "--decay-epoch 4: the run has epochs 0-3 (--epochs 4); expected at most 3" in err
    assert not (tmp_path / "r" / "checkpoint.pt").exists()
