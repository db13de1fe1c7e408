"""Feeding back the model's own joints (zipdpl/research/feedback.py): the forward is a closed loop
of ``step`` with the joint inputs built here, gradients included; 0 is teacher forcing; training
with ``feedback_hooks`` uses it and resumes; the free-running error by a loop of steps."""

import dataclasses

import numpy as np
import pytest
import torch
from tiny import T, tiny_checkpoint, tiny_config
from tiny import model_inputs as inputs

import zipdpl.research.feedback as feedback_mod
from zipdpl.checkpoint import load_checkpoint, model_from_checkpoint
from zipdpl.data import DemoDataset, find_demos, load_demo
from zipdpl.model import VARIANTS, DeepPredictiveModel
from zipdpl.research.feedback import (
    feedback_hooks,
    forward_with_feedback,
    free_running_joint_error,
)
from zipdpl.train import train


def small(variant):
    """A small model of ``variant`` with the paper's angle output; "C+step" / "D+step": with the
    recipe's step output."""
    name, _, step = variant.partition("+")
    cfg = dataclasses.replace(VARIANTS[name], bins=50, hidden=16)
    return dataclasses.replace(cfg, joint_output="step" if step else "angle")


@pytest.mark.parametrize("variant", ["A", "C", "D", "C+step", "D+step"])
@pytest.mark.parametrize("feedback", [0.4, 1.0])
def test_feedback_is_a_closed_loop_of_steps(variant, feedback):
    # forward_with_feedback against a loop of step() that builds each joint input by hand:
    # (1 - f) x the data + f x the previous step's prediction, from t = 1 on.
    torch.manual_seed(2)
    cfg = small(variant)
    model = DeepPredictiveModel(cfg).eval()
    image, tactile, joints = inputs(cfg, seed=2)
    # within [0.25, 0.75]: T fed-back steps of at most step_range / 2 each stay in [0, 1]
    assert T * cfg.step_range / 2 <= 0.25
    joints = 0.25 + 0.5 * joints
    with torch.no_grad():
        full = forward_with_feedback(model, image, tactile, joints, feedback)
        state, prev = None, None
        for t in range(T):
            j = joints[:, t] if t == 0 else (1 - feedback) * joints[:, t] + feedback * prev
            o = model.step(image[:, t], tactile[:, t], j, state)
            state, prev = o.state, o.joints
            for name in ("joints", "image", "tactile", "joint_logits", "predicted_points"):
                a, b = getattr(full, name), getattr(o, name)
                if a is None:
                    assert b is None
                    continue
                torch.testing.assert_close(b, a[:, t], atol=1e-5, rtol=0, msg=f"{name} at t={t}")
        teacher = model(image, tactile, joints)
    # and it is not teacher forcing in disguise
    assert (teacher.joints[:, 2:] - full.joints[:, 2:]).abs().max() > 1e-4

    # gradients flow through the fed-back predictions: the same as the loop of steps, and not
    # those of a loop that detaches each prediction before feeding it back
    def grads(loss):
        model.zero_grad()
        loss.backward()
        return torch.cat([p.grad.reshape(-1) for p in model.joint_head.parameters()])

    def loop(detach):
        state, prev = None, None
        for t in range(T):
            j = joints[:, t]
            if t > 0:
                j = (1 - feedback) * j + feedback * (prev.detach() if detach else prev)
            o = model.step(image[:, t], tactile[:, t], j, state)
            state, prev = o.state, o.joints
        return prev.sum()

    out = forward_with_feedback(model, image, tactile, joints, feedback)
    g_full = grads(out.joints[:, -1].sum())
    torch.testing.assert_close(g_full, grads(loop(detach=False)), atol=1e-5, rtol=1e-4)
    assert (g_full - grads(loop(detach=True))).abs().max() > 1e-6


def test_feedback_zero_is_teacher_forcing_and_checked():
    torch.manual_seed(0)
    cfg = small("D")
    model = DeepPredictiveModel(cfg).eval()
    image, tactile, joints = inputs(cfg)
    with torch.no_grad():
        a, b = (
            forward_with_feedback(model, image, tactile, joints, 0.0),
            model(image, tactile, joints),
        )
    assert torch.equal(a.joints, b.joints) and torch.equal(a.image, b.image)
    for bad in (1.5, -0.1, True, "0.5"):
        with pytest.raises(ValueError, match="feedback"):
            forward_with_feedback(model, image, tactile, joints, bad)


def test_free_running_joint_error_against_a_loop_of_steps(demos, tmp_path):
    ck = load_checkpoint(tiny_checkpoint(demos, tmp_path, epochs=1))
    model, bounds = model_from_checkpoint(ck)
    files = find_demos(demos)
    ds = DemoDataset(files, bounds=bounds)
    err = free_running_joint_error(model, ds)
    raw = np.stack([load_demo(f)["joints"] for f in files]).astype(np.float64)  # (N, T, 8)
    hold = np.abs(raw[:, 1:] - raw[:, :1]).mean(axis=(0, 1))  # never moving, by hand
    np.testing.assert_allclose(err["hold"], hold, rtol=1e-3, atol=1e-7)
    # The model's part, by hand: step() through each demo on its own predicted joints.
    b = ds.batch(range(len(ds)))
    span = (bounds.joints_hi - bounds.joints_lo).numpy()
    errs = []
    with torch.no_grad():
        state, j = None, b["joints"][:, 0]
        for t in range(ds.length - 1):
            o = model.step(b["image"][:, t], b["tactile"][:, t], j, state)
            state, j = o.state, o.joints
            errs.append(np.abs((o.joints - b["joints"][:, t + 1]).numpy() * span))
    np.testing.assert_allclose(err["model"], np.mean(errs, axis=(0, 1)), rtol=1e-3, atol=1e-6)


def test_feedback_training_uses_the_fed_back_forward_and_resumes(
    demos, tmp_path, monkeypatch, capsys
):
    """``feedback_hooks(f)`` runs the training batches through ``forward_with_feedback`` (the
    validation stays teacher-forced: the model's own forward); f is a recorded setting, so resuming
    with another one, or without the hooks, is refused; a run that records none (saved without
    the hooks) was teacher-forced: it resumes with f = 0, not with f = 0.5."""
    seen = []
    real_fb, real_forward = feedback_mod.forward_with_feedback, DeepPredictiveModel.forward

    def spy_fb(model, image, tactile, joints, feedback, state=None):
        seen.append(("fed back", "train" if model.training else "val", feedback))
        return real_fb(model, image, tactile, joints, feedback, state)

    def spy_forward(self, *args, **kw):
        seen.append(("forward", "train" if self.training else "val"))
        return real_forward(self, *args, **kw)

    monkeypatch.setattr(feedback_mod, "forward_with_feedback", spy_fb)
    monkeypatch.setattr(DeepPredictiveModel, "forward", spy_forward)
    kw = dict(val_demos=1, val_every=1)
    fb = tiny_checkpoint(demos, tmp_path / "fb", epochs=1, hooks=feedback_hooks(0.5), **kw)
    monkeypatch.undo()
    assert set(seen) == {("fed back", "train", 0.5), ("forward", "val")}
    assert load_checkpoint(fb)["train_config"]["feedback"] == 0.5
    for hooks in (None, feedback_hooks(0.25)):
        with pytest.raises(ValueError, match="changed settings .*feedback"):
            train(
                tiny_config(demos, tmp_path / "fb", epochs=2, **kw),
                resume=True,
                progress_bar=False,
                hooks=hooks,
            )
    _, path = train(
        tiny_config(demos, tmp_path / "fb", epochs=2, **kw),
        resume=True,
        progress_bar=False,
        hooks=feedback_hooks(0.5),
    )
    assert load_checkpoint(path)["epoch"] == 2
    with pytest.raises(ValueError, match="feedback: expected a number in"):
        feedback_hooks(2.0)
    from zipdpl.research.feedback import main

    argv = ["--feedback", "2", "--data", str(demos), "--out", str(tmp_path / "cli")]
    assert main(argv) == 2 and "feedback: expected a number in" in capsys.readouterr().err
    assert not (tmp_path / "cli").exists()

    # A run without the hooks records no "feedback" (as a run saved before the study existed).
    old = tiny_checkpoint(demos, tmp_path / "old", epochs=1)
    assert "feedback" not in load_checkpoint(old)["train_config"]
    with pytest.raises(ValueError, match="changed settings .*feedback"):
        train(
            tiny_config(demos, tmp_path / "old", epochs=2),
            resume=True,
            progress_bar=False,
            hooks=feedback_hooks(0.5),
        )
    _, path = train(
        tiny_config(demos, tmp_path / "old", epochs=2),
        resume=True,
        progress_bar=False,
        hooks=feedback_hooks(0.0),
    )
    assert load_checkpoint(path)["epoch"] == 2
