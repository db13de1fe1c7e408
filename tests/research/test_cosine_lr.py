"""A cosine learning rate (zipdpl/research/cosine_lr.py): epoch e of E runs at
lr (1 + cos(pi e / E)) / 2, seen by Adam's steps; a run with it resumes exactly, and resuming it
without the hook (or a constant-rate run with it) is refused."""

import numpy as np
import pytest
from tiny import adam_rates, assert_resume_is_exact, tiny_checkpoint, tiny_config

from zipdpl.checkpoint import load_checkpoint
from zipdpl.research.cosine_lr import COSINE, cosine_lr
from zipdpl.train import read_log, train


def test_cosine_lr_per_epoch_and_exact_resume(demos, tmp_path, monkeypatch):
    """Counted in epochs (not batches: 2 batches per epoch here), seen by Adam's steps."""
    seen = adam_rates(monkeypatch)
    kw = dict(epochs=4, lr=2e-3)
    whole = tiny_checkpoint(demos, tmp_path / "whole", hooks=COSINE, **kw)
    monkeypatch.undo()
    by_hand = [1e-3 * (1 + np.cos(np.pi * e / 4)) for e in range(4)]  # 2e-3 x (1 + cos) / 2
    np.testing.assert_allclose(seen, np.repeat(by_hand, 2), rtol=1e-12)
    rows = read_log(whole.parent / "log.jsonl")
    np.testing.assert_allclose([r["lr"] for r in rows], by_hand, rtol=1e-12)
    tc = tiny_config(demos, tmp_path / "x", **kw)
    np.testing.assert_allclose([cosine_lr(tc, e) for e in range(4)], by_hand, rtol=1e-12)
    assert load_checkpoint(whole)["train_config"]["lr_schedule"] == "cosine"

    assert_resume_is_exact(whole, tiny_config(demos, tmp_path / "broken", **kw), 2, hooks=COSINE)


def test_resuming_a_cosine_run_without_the_hook_is_refused(demos, tmp_path):
    tiny_checkpoint(demos, tmp_path / "cos", epochs=1, hooks=COSINE)
    tiny_checkpoint(demos, tmp_path / "const", epochs=1)
    with pytest.raises(ValueError, match="changed settings .*lr_schedule"):
        train(tiny_config(demos, tmp_path / "cos", epochs=2), resume=True, progress_bar=False)
    with pytest.raises(ValueError, match="changed settings .*lr_schedule"):
        train(
            tiny_config(demos, tmp_path / "const", epochs=2),
            resume=True,
            progress_bar=False,
            hooks=COSINE,
        )
    # with the hook it goes on
    _, path = train(
        tiny_config(demos, tmp_path / "cos", epochs=2),
        resume=True,
        progress_bar=False,
        hooks=COSINE,
    )
    assert load_checkpoint(path)["epoch"] == 2
