"""The second heads (not in the paper): the points' motion and the image's change, each predicted
from the shared layers without their gradient (``ModelConfig.points_step_head``,
``image_step_head``; ``ModelOutput.step_points``, ``step_image``), beside the paper's points head
and image decoder.

What must hold: the paper's model trains exactly as without them (its weights, outputs and
gradients bit for bit); their predictions are the formulas of their docstrings (recomputed here in
float64 numpy from the model's own layers); their loss terms are the squared errors against the
next data and reach their own heads only; ``step`` agrees with ``forward``; the fit measures the
paper's image and points beside theirs."""

import dataclasses

import numpy as np
import pytest
import torch
from tiny import T, lstm_by_hand, sigmoid_layer
from tiny import model_inputs as inputs

from zipdpl.losses import combined_loss
from zipdpl.model import PAPER_HEADS, VARIANTS, DeepPredictiveModel, ModelConfig
from zipdpl.predictions import pool, prediction_errors

HEADS = dict(points_step_head=True, image_step_head=True)  # the recipe's


def small(variant="D", **kw):
    """The variant at small sizes, without the heads unless ``kw`` asks for them."""
    return dataclasses.replace(VARIANTS[variant], bins=50, hidden=16, **{**PAPER_HEADS, **kw})


def loss_of(model, image, tactile, joints, alpha=0.01):
    out = model(image, tactile, joints)
    smt = model.smt if model.cfg.use_smt else None
    return out, combined_loss(out, image, tactile, joints, alpha, smt, joints_weight=50.0)


@pytest.mark.parametrize("variant", "AD")
def test_the_heads_leave_the_papers_model_as_it_is(variant):
    """One seed: the paper's weights start alike, and the paper's outputs, loss terms and every
    paper weight's gradient of the total are equal bit for bit with and without the heads."""
    image, tactile, joints = inputs(small(variant), seed=1)
    tac = tactile if VARIANTS[variant].use_tactile else None
    runs = []
    for kw in ({}, HEADS):
        torch.manual_seed(0)
        model = DeepPredictiveModel(small(variant, **kw))
        out, lt = loss_of(model, image, tac, joints)
        lt.total.backward()
        runs.append((model, out, lt))
    (plain, p_out, p_lt), (heads, h_out, h_lt) = runs
    grads = {n: p.grad for n, p in heads.named_parameters()}
    for name, prm in plain.named_parameters():
        assert torch.equal(prm, dict(heads.named_parameters())[name]), name
        assert torch.equal(prm.grad, grads[name]), name
    new = set(grads) - set(dict(plain.named_parameters()))
    assert new and all(n.startswith(("points_step.", "image_step_decoder.")) for n in new)
    for name in ("image", "predicted_points", "joints", "tactile", "points"):
        a, b = getattr(p_out, name), getattr(h_out, name)
        assert (a is None and b is None) or torch.equal(a, b), name
    for term in ("image", "joints", "points", "tactile"):
        a, b = getattr(p_lt, term), getattr(h_lt, term)
        assert (a is None and b is None) or torch.equal(a, b), term
    assert p_out.step_image is None and p_out.step_points is None
    assert torch.equal(h_out.prediction("image"), h_out.step_image)
    assert torch.equal(p_out.prediction("points"), p_out.predicted_points)
    assert p_lt.points_step is None and p_lt.image_step is None


def test_the_points_motion_is_the_present_points_plus_the_decoded_step():
    """f^_{t+1} = f_t + points_step_range x (sigmoid(W h + b) - 0.5), the second head's W and b,
    h the LSTM's output (the LSTM run by the test); forward and step agree."""
    torch.manual_seed(0)
    cfg = small(points_step_head=True, points_step_range=0.4)
    model = DeepPredictiveModel(cfg).eval()
    image, tactile, joints = inputs(cfg, seed=3)
    out, f, h = lstm_by_hand(model, image, tactile, joints)  # f: (B, T, K, 2)
    want = f + 0.4 * (sigmoid_layer(model.points_step, h).reshape(f.shape) - 0.5)
    np.testing.assert_allclose(out.step_points.numpy(), want, atol=1e-6, rtol=0)
    # the paper's head is the paper's: sigmoid of its own layer
    want = sigmoid_layer(model.points_head, h).reshape(f.shape)
    np.testing.assert_allclose(out.predicted_points.numpy(), want, atol=1e-6, rtol=0)
    last = None
    for t in range(T):
        last = model.step(image[:, t], tactile[:, t], joints[:, t], last and last.state)
        for name in ("predicted_points", "step_points", "image", "step_image"):
            a, b = getattr(last, name), getattr(out, name)
            if b is None:
                assert a is None, name
            else:
                torch.testing.assert_close(a, b[:, t], atol=1e-5, rtol=0, msg=name)


def test_the_image_change_starts_at_copying_and_is_clipped_to_the_unit_range():
    """At the start the change's last layer is zero: i^_{t+1} = i_t exactly. With that layer's
    bias b (weights zero) the change is 2 sigmoid(b) - 1 per channel, and the sum is clipped to
    [0, 1] (numpy beside it); forward and step agree."""
    torch.manual_seed(0)
    cfg = small(image_step_head=True)
    model = DeepPredictiveModel(cfg).eval()
    image, tactile, joints = inputs(cfg, seed=4)
    with torch.no_grad():
        assert torch.equal(model(image, tactile, joints).step_image, image)
        b = torch.tensor([0.8, -1.5, 0.1])
        model.image_step_decoder[2].bias.copy_(b)
        out = model(image, tactile, joints)
    change = 2 / (1 + np.exp(-b.numpy().astype(np.float64))) - 1  # (3,)
    want = np.clip(image.numpy().astype(np.float64) + change[:, None, None], 0, 1)
    np.testing.assert_allclose(out.step_image.numpy(), want, atol=1e-6, rtol=0)
    assert out.step_points is None and out.step_image.shape == out.image.shape
    last = None
    for t in range(T):
        with torch.no_grad():
            last = model.step(image[:, t], tactile[:, t], joints[:, t], last and last.state)
        torch.testing.assert_close(last.image, out.image[:, t], atol=1e-5, rtol=0)
        torch.testing.assert_close(last.step_image, out.step_image[:, t], atol=1e-5, rtol=0)
    with pytest.raises(ValueError, match="image: image_step_head .* got None"):
        x, points, features = model.encode(image, tactile, joints)
        model.decode(model.lstm(x)[0], None, points, features, joints, tactile)


def test_the_image_change_is_drawn_at_half_the_size_one_change_per_block_of_four_pixels():
    """The change's decoder draws y at half the image's size; each 2 x 2 block of pixels takes its
    cell's change: i^_{t+1} = clip(i_t + 2 sigmoid(y) - 1, 0, 1) with y repeated over the block
    (float64 numpy's np.repeat beside torch's upsampling), from the decoder's own output."""
    torch.manual_seed(0)
    model = DeepPredictiveModel(small(image_step_head=True)).eval()
    with torch.no_grad():  # a change that is not nothing
        model.image_step_decoder[2].weight.normal_(0, 0.3)
    seen = []
    model.image_step_decoder.register_forward_hook(lambda m, i, o: seen.append(o.detach()))
    image, tactile, joints = inputs(model.cfg, seed=6)
    with torch.no_grad():
        out = model(image, tactile, joints)
    (y,) = seen
    b, t, _, s, _ = image.shape
    assert y.shape == (b * t, 3, s // 2, s // 2)
    y = y.numpy().astype(np.float64).reshape(b, t, 3, s // 2, s // 2)
    change = (2 / (1 + np.exp(-y)) - 1).repeat(2, axis=3).repeat(2, axis=4)  # (B, T, 3, H, W)
    assert (np.abs(change) > 1e-2).mean() > 0.5
    want = np.clip(image.numpy().astype(np.float64) + change, 0, 1)
    np.testing.assert_allclose(out.step_image.numpy(), want, atol=1e-6, rtol=0)


def test_the_heads_loss_terms_are_their_squared_errors_and_train_them_alone():
    """g_f,step = mean (f^_step - f_{t+1})^2 and g_i,step = mean (i^_step - i_{t+1})^2 over the
    pairs (t, t+1) (numpy), each added to the total with weight 1; the paper's terms are measured
    on the paper's points and image. Each step term's gradient reaches its own head only."""
    torch.manual_seed(0)
    model = DeepPredictiveModel(small(**HEADS))
    with torch.no_grad():  # a change that is not nothing
        model.image_step_decoder[2].weight.normal_(0, 0.1)
    image, tactile, joints = inputs(model.cfg, seed=5)
    out, lt = loss_of(model, image, tactile, joints, alpha=0.01)
    f = lambda v: v.detach().numpy().astype(np.float64)  # noqa: E731
    nxt = f(out.points)[:, 1:]
    assert lt.points_step.item() == pytest.approx(
        ((f(out.step_points)[:, :-1] - nxt) ** 2).mean(), rel=1e-5
    )
    assert lt.points.item() == pytest.approx(
        ((f(out.predicted_points)[:, :-1] - nxt) ** 2).mean(), rel=1e-5
    )
    assert lt.image_step.item() == pytest.approx(
        ((f(out.step_image)[:, :-1] - f(image)[:, 1:]) ** 2).mean(), rel=1e-5
    )
    assert lt.image.item() == pytest.approx(
        ((f(out.image)[:, :-1] - f(image)[:, 1:]) ** 2).mean(), rel=1e-5
    )
    want = 1.0 * lt.image + 50.0 * lt.joints + 0.01 * lt.points + lt.tactile
    want = want + lt.points_step + lt.image_step
    assert lt.total.item() == pytest.approx(want.item(), rel=1e-6)
    for term, head in (("points_step", "points_step."), ("image_step", "image_step_decoder.")):
        model.zero_grad(set_to_none=True)
        out, lt = loss_of(model, image, tactile, joints)
        getattr(lt, term).backward()
        reached = {n for n, p in model.named_parameters() if p.grad is not None and p.grad.any()}
        assert reached and all(n.startswith(head) for n in reached), (term, reached)


def test_the_fit_measures_the_papers_image_and_points_beside_the_heads():
    """``prediction_errors`` gives the paper's decoder's image and head's points as
    ``paper_image`` and ``paper_points``, in the units and with the baselines of ``image`` and
    ``points`` (numpy beside it); ``pool`` carries them."""
    torch.manual_seed(0)
    model = DeepPredictiveModel(small(**HEADS)).eval()
    image, tactile, joints = inputs(model.cfg, seed=6)
    with torch.no_grad():
        out = model(image, tactile, joints)
    res = prediction_errors(out, image, tactile, np.ones(6))

    def f(v):
        return v.numpy().astype(np.float64)

    def grey(x):  # (B, T, 3, H, W) -> (B,): mean |error| against the next frame, grey levels
        return np.abs(f(x)[:, :-1] - f(image)[:, 1:]).mean(axis=(1, 2, 3, 4)) * 255

    def px(x):  # (B, T, K, 2) -> (B,): mean distance to the encoder's next points, pixels
        return np.linalg.norm(f(x)[:, :-1] - f(out.points)[:, 1:], axis=-1).mean(axis=(1, 2)) * 64

    for name, paper, step, err in (
        ("image", out.image, out.step_image, grey),
        ("points", out.predicted_points, out.step_points, px),
    ):
        np.testing.assert_allclose(res[name]["model"].numpy(), err(step), rtol=1e-5)
        np.testing.assert_allclose(res[f"paper_{name}"]["model"].numpy(), err(paper), rtol=1e-5)
        np.testing.assert_allclose(res[f"paper_{name}"]["copy"].numpy(), res[name]["copy"].numpy())
    # the heads' own image starts as copying
    np.testing.assert_allclose(res["image"]["model"].numpy(), res["image"]["copy"].numpy())
    pooled = pool([res])
    assert set(pooled) == {"image", "tactile", "points", "paper_image", "paper_points"}
    plain = DeepPredictiveModel(small()).eval()
    with torch.no_grad():
        assert "paper_image" not in prediction_errors(
            plain(image, tactile, joints), image, tactile, np.ones(6)
        )


def test_the_points_head_beside_the_points_motion_is_refused():
    with pytest.raises(ValueError, match="points_step_head: .* expected points_output='points'"):
        ModelConfig(points_step_head=True, points_output="step")


@pytest.mark.parametrize("variant", "AD")
def test_a_controllers_step_computes_the_same_joints_without_the_predictions(variant):
    """``step(..., predict=False)``: the joints, their code, the attention points and the state
    of every tick bit for bit as with the predictions, which are None (the recipe's model, the
    heads too)."""
    torch.manual_seed(0)
    cfg = dataclasses.replace(VARIANTS[variant], bins=50, hidden=16)
    model = DeepPredictiveModel(cfg).eval()
    image, tactile, joints = inputs(cfg, seed=7)
    tac = tactile if cfg.use_tactile else None
    full = lean = None
    with torch.no_grad():
        for t in range(T):
            tt = None if tac is None else tac[:, t]
            full = model.step(image[:, t], tt, joints[:, t], full and full.state)
            lean = model.step(image[:, t], tt, joints[:, t], lean and lean.state, predict=False)
            for name in ("joints", "joint_code", "points"):
                assert torch.equal(getattr(full, name), getattr(lean, name)), name
            assert all(torch.equal(a, b) for a, b in zip(full.state, lean.state, strict=True))
    assert full.step_image is not None
    for name in ("image", "tactile", "predicted_points", "step_points", "step_image"):
        assert getattr(lean, name) is None, name
