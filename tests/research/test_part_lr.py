"""Some parts at a multiple of the rate (zipdpl/research/part_lr.py): Adam's groups hold every
parameter once, the named parts' at lr x scale in every step; Adam's first step moves each of
their weights by about lr x scale (|g| / (|g| + eps)), the rest by about lr; scale 1 is the
plain run to the bit; a run with it resumes exactly; a part the model lacks is refused."""

import pytest
import torch
from tiny import assert_resume_is_exact, tiny_checkpoint, tiny_config

from zipdpl.checkpoint import load_checkpoint
from zipdpl.model import DeepPredictiveModel
from zipdpl.research.part_lr import part_groups, part_hooks
from zipdpl.train import train

TACTILE = ["tactile_head", "tactile_reading_decoder", "tactile_decoder"]


def test_the_groups_hold_every_parameter_once(demos, tmp_path):
    model = DeepPredictiveModel(tiny_config(demos, tmp_path).model_config())
    rest, fast = part_groups(model, [*TACTILE, "tactile_head"], 3.0)  # named twice: once
    assert (rest["lr_scale"], fast["lr_scale"]) == (1.0, 3.0)
    ids = [id(p) for p in rest["params"] + fast["params"]]
    assert sorted(ids) == sorted(id(p) for p in model.parameters())
    named = {id(p) for n in TACTILE for p in model.get_submodule(n).parameters()}
    assert {id(p) for p in fast["params"]} == named


def test_adam_steps_the_parts_at_their_rate(demos, tmp_path, monkeypatch):
    seen = []
    real = torch.optim.Adam.step

    def spy(self, *a, **k):
        seen.append([g["lr"] for g in self.param_groups])
        return real(self, *a, **k)

    monkeypatch.setattr(torch.optim.Adam, "step", spy)
    kw = dict(epochs=1, batch_size=6, lr=2e-3)  # one batch: one step
    path = tiny_checkpoint(demos, tmp_path / "fast", hooks=part_hooks(TACTILE, 3.0), **kw)
    monkeypatch.undo()
    assert seen == [pytest.approx([2e-3, 6e-3], rel=1e-12)]
    torch.manual_seed(0)  # tiny_config's seed: the initial weights the run started from
    start = DeepPredictiveModel(tiny_config(demos, tmp_path).model_config()).state_dict()
    after = load_checkpoint(path)["model"]
    for name, w in start.items():
        if not w.is_floating_point() or name.startswith("smt."):
            continue
        moved = (after[name] - w).abs()
        rate = 6e-3 if any(name.startswith(n + ".") for n in TACTILE) else 2e-3
        assert moved.max() <= rate * (1 + 1e-5), name  # Adam's first step: at most the rate
        if name.startswith((*TACTILE, "trunk.", "lstm.")):  # parts with a gradient in step 1
            assert moved.max() >= 0.5 * rate, name  # about the rate where it is not tiny
    plain = load_checkpoint(tiny_checkpoint(demos, tmp_path / "plain", **kw))["model"]
    one = tiny_checkpoint(demos, tmp_path / "one", hooks=part_hooks(TACTILE, 1.0), **kw)
    assert all(torch.equal(plain[k], v) for k, v in load_checkpoint(one)["model"].items())
    assert load_checkpoint(path)["train_config"]["part_lr_scale"] == 3.0


def test_a_run_with_it_resumes_exactly(demos, tmp_path):
    hooks = part_hooks("tactile_head,tactile_decoder", 2.0)
    whole = tiny_checkpoint(demos, tmp_path / "whole", epochs=3, hooks=hooks)
    assert_resume_is_exact(whole, tiny_config(demos, tmp_path / "broken", epochs=3), 1, hooks)


def test_bad_parts_and_scales_are_refused(demos, tmp_path):
    with pytest.raises(ValueError, match="'decoder' is not a part of this model; its parts:"):
        train(
            tiny_config(demos, tmp_path / "x"), progress_bar=False, hooks=part_hooks("decoder", 2)
        )
    with pytest.raises(ValueError, match="scale"):
        part_hooks(TACTILE, 0.0)
    with pytest.raises(ValueError, match="modules: expected the names"):
        part_hooks("tactile_head,", 2.0)
