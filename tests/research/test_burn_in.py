"""Burn-in (zipdpl/research/burn_in.py): each window starts from the LSTM state that the closed
loop reaches at its start; training with its hooks changes the run, resumes exactly, is recorded
(a resume without them is refused), and is refused without windows."""

import pytest
import torch
from tiny import assert_resume_is_exact, tiny_checkpoint, tiny_config

from zipdpl.checkpoint import load_checkpoint
from zipdpl.data import DemoDataset, find_demos
from zipdpl.model import DeepPredictiveModel
from zipdpl.research.burn_in import burn_in_hooks, burn_in_state
from zipdpl.train import train


@pytest.mark.parametrize("variant", ["D", "B"])
def test_burn_in_starts_each_window_from_the_trials_lstm_state(demos, tmp_path, variant):
    """A window starting at tick s starts from the LSTM state that the closed loop's
    ``model.step`` reaches after ticks 0 .. s-1 of the demo (zeros at s = 0); training with it
    resumes exactly, changes the training, and it is refused without windows."""
    tc = tiny_config(demos, tmp_path / "run", variant)
    torch.manual_seed(0)
    model = DeepPredictiveModel(tc.model_config()).eval()
    ds = DemoDataset(find_demos(demos), labels=tc.labels)
    idx, starts = torch.tensor([4, 1, 2]), torch.tensor([7, 0, 1])
    h, c = burn_in_state(model, ds, idx, starts, (0.0, 0.0), torch.Generator(), "cpu")
    assert h.shape == c.shape == (1, 3, model.cfg.hidden)
    assert not h[:, 1].any() and not c[:, 1].any()
    with torch.no_grad():
        for j in (0, 2):  # the closed loop: one tick at a time from a zero state
            seq, state = ds.batch([int(idx[j])]), None
            for t in range(int(starts[j])):
                tac = seq["tactile"][:, t] if model.cfg.use_tactile else None
                state = model.step(seq["image"][:, t], tac, seq["joints"][:, t], state).state
            torch.testing.assert_close(h[:, j], state[0][:, 0], rtol=1e-5, atol=1e-6)
            torch.testing.assert_close(c[:, j], state[1][:, 0], rtol=1e-5, atol=1e-6)

    kw = dict(epochs=3, window=5)
    hooks = burn_in_hooks(tiny_config(demos, tmp_path / "whole", variant, **kw))
    whole = tiny_checkpoint(demos, tmp_path / "whole", variant, hooks=hooks, **kw)
    plain = tiny_checkpoint(demos, tmp_path / "plain", variant, **kw)
    assert load_checkpoint(whole)["train_config"]["burn_in"] is True

    broken = tiny_config(demos, tmp_path / "broken", variant, **kw)
    assert_resume_is_exact(whole, broken, 1, hooks=hooks)
    w0, w1 = load_checkpoint(plain)["model"], load_checkpoint(whole)["model"]
    assert not all(torch.equal(w0[k], w1[k]) for k in w1)  # the states did change the training
    with pytest.raises(ValueError, match="burn-in: needs windows"):
        burn_in_hooks(tiny_config(demos, tmp_path / "nowin"))  # tiny_config: window=None


def test_resuming_a_burn_in_run_without_its_hooks_is_refused_and_back(demos, tmp_path, capsys):
    kw = dict(epochs=1, window=5)
    hooks = burn_in_hooks(tiny_config(demos, tmp_path, **kw))
    tiny_checkpoint(demos, tmp_path / "burn", hooks=hooks, **kw)
    tiny_checkpoint(demos, tmp_path / "plain", **kw)
    with pytest.raises(ValueError, match="changed settings .*burn_in"):
        train(tiny_config(demos, tmp_path / "burn", epochs=2, window=5), resume=True)
    with pytest.raises(ValueError, match="changed settings .*burn_in"):
        train(tiny_config(demos, tmp_path / "plain", epochs=2, window=5), resume=True, hooks=hooks)
    # the command refuses whole sequences before any work
    from zipdpl.research.burn_in import main

    argv = ["--window", "None", "--data", str(demos), "--out", str(tmp_path / "cli")]
    assert main(argv) == 2 and "burn-in: needs windows" in capsys.readouterr().err
    assert not (tmp_path / "cli").exists()
