"""Loss terms against direct computations, the pairing of next-step targets, the alpha schedule."""

import dataclasses
import math

import numpy as np
import pytest
import torch

from zipdpl.losses import (
    AlphaSchedule,
    combined_loss,
    point_loss,
    smt_joint_loss,
)
from zipdpl.model import PAPER_HEADS, PAPER_TACTILE, VARIANTS, DeepPredictiveModel
from zipdpl.smt import SoftmaxTransform


def test_smt_joint_loss_is_the_papers_cross_entropy():
    # -1/(M J) sum_l sum_m S log S^, written out in numpy (float64) from the logits.
    g = torch.Generator().manual_seed(0)
    logits = torch.randn(3, 4, 8, 20, generator=g, dtype=torch.float64)
    target = torch.softmax(torch.randn(3, 4, 8, 20, generator=g, dtype=torch.float64), -1)
    lg = logits.numpy()
    log_soft = lg - np.log(np.exp(lg).sum(-1, keepdims=True))
    per_sample = -(target.numpy() * log_soft).sum(axis=(-2, -1)) / (8 * 20)
    assert smt_joint_loss(logits, target).item() == pytest.approx(per_sample.mean(), rel=1e-12)


@pytest.mark.parametrize("extreme, a", [(1e4, [0.5, 0.9]), (-1e4, [0.0, 0.1])])
def test_smt_joint_loss_for_extreme_logits_is_its_closed_form(extreme, a):
    """Logits 0 but bin 0's, at +-1e4 (log(softmax) would give -inf): the loss in closed form."""
    m, j = 2, 1000
    logits = torch.zeros(1, m, j)
    logits[..., 0] = extreme
    a = np.array(a)
    target = SoftmaxTransform(j, 0.1).encode(torch.tensor(a[None], dtype=torch.float32))
    # S(a)'s weight on bin 0, by hand in float64: exp(-(c_j - a)^2 / sigma) normalised over
    # c_j = j / (J - 1)
    c = np.linspace(0, 1, j)
    w = np.exp(-((c[None] - a[:, None]) ** 2) / 0.1)
    s0 = w[:, 0] / w.sum(1)  # (M,)
    if extreme > 0:  # log S^ = 0 on bin 0, -1e4 on the others (to e^-1e4)
        per_joint = 1e4 * (1 - s0)
    else:  # log S^ = -1e4 - log(J - 1) on bin 0, -log(J - 1) on the others
        per_joint = np.log(j - 1) + 1e4 * s0
    want = per_joint.sum() / (m * j)  # -1/(M J) sum_m sum_j S log S^
    assert smt_joint_loss(logits, target).item() == pytest.approx(want, rel=1e-5)


def test_point_loss_is_mean_over_coordinates():
    a = torch.zeros(2, 3, 4, 2)
    b = torch.full((2, 3, 4, 2), 0.1)
    # 1/K ||.||^2 with K = 8 coordinates: each squared difference is 0.01.
    assert point_loss(a, b).item() == pytest.approx(0.01)


def _batch(cfg, b=2, t=4, seed=0):
    g = torch.Generator().manual_seed(seed)
    return (
        torch.rand(b, t, 3, 64, 64, generator=g),
        torch.rand(b, t, 6, 4, 4, generator=g),
        torch.rand(b, t, 8, generator=g),
    )


def test_combined_loss_pairs_predictions_with_the_next_step():
    # the paper's angle output (the SMT target is the next joints themselves) and its one tactile
    # decoder (the recipe's g_p with the reading's decoder beside it: tests/test_model.py), and its
    # prediction heads alone (the second heads' terms: tests/test_second_heads.py)
    torch.manual_seed(0)
    paper = dict(joint_output="angle", **PAPER_TACTILE, **PAPER_HEADS)
    cfg = dataclasses.replace(VARIANTS["D"], bins=30, hidden=8, **paper)
    model = DeepPredictiveModel(cfg)
    image, tactile, joints = _batch(cfg)
    out = model(image, tactile, joints)
    terms = combined_loss(out, image, tactile, joints, alpha=0.3, smt=model.smt)
    # Independent computation: prediction at t vs input at t+1, by explicit loops over t.
    t_len = image.shape[1]
    g_i = np.mean([((out.image[:, t] - image[:, t + 1]) ** 2).mean().item() for t in range(3)])
    g_p = np.mean([((out.tactile[:, t] - tactile[:, t + 1]) ** 2).mean().item() for t in range(3)])
    g_f = np.mean(
        [((out.predicted_points[:, t] - out.points[:, t + 1]) ** 2).mean().item() for t in range(3)]
    )
    c = np.linspace(0, 1, 30)
    ce = []
    for t in range(t_len - 1):
        a = joints[:, t + 1].double().numpy()[..., None]  # (B, M, 1)
        s = np.exp(-((c - a) ** 2) / cfg.sigma)
        s /= s.sum(-1, keepdims=True)
        lg = out.joint_logits[:, t].double().detach().numpy()
        log_soft = lg - np.log(np.exp(lg).sum(-1, keepdims=True))
        ce.append((-(s * log_soft).sum(axis=(-2, -1)) / (8 * 30)).mean())
    g_a = np.mean(ce)
    assert terms.image.item() == pytest.approx(g_i, rel=1e-5)
    assert terms.tactile.item() == pytest.approx(g_p, rel=1e-5)
    assert terms.points.item() == pytest.approx(g_f, rel=1e-5)
    assert terms.joints.item() == pytest.approx(g_a, rel=1e-5)
    assert terms.total.item() == pytest.approx(g_i + g_p + g_a + 0.3 * g_f, rel=1e-5)
    assert set(terms.as_dict()) == {"image", "tactile", "joints", "points", "total"}


def test_combined_loss_without_smt_and_tactility():
    torch.manual_seed(0)
    cfg = dataclasses.replace(VARIANTS["A"], hidden=8, joint_output="angle", **PAPER_HEADS)
    model = DeepPredictiveModel(cfg)
    image, _, joints = _batch(cfg)
    out = model(image, None, joints)
    terms = combined_loss(out, image, None, joints, alpha=0.0)
    assert terms.tactile is None
    want = ((out.joints[:, :-1] - joints[:, 1:]) ** 2).mean().item()
    assert terms.joints.item() == pytest.approx(want, rel=1e-6)
    assert terms.total.item() == pytest.approx(terms.image.item() + want, rel=1e-6)


def _small_steps(b=2, t=4, seed=0):
    """Joint sequences that move by small steps (as a robot's do), with one step beyond the head's
    range of +-0.05 (to see the clipping)."""
    g = torch.Generator().manual_seed(seed)
    joints = 0.5 + torch.cumsum(0.03 * (torch.rand(b, t, 8, generator=g) - 0.5), dim=1)
    joints[0, 2, 3] = joints[0, 1, 3] + 0.08  # a step of 0.08 > 0.05: its code clips to 1
    return joints


@pytest.mark.parametrize("variant", ["D", "C"])
def test_combined_loss_with_the_step_output_codes_the_step(variant):
    """joint_output="step": the head's target is 0.5 + (a_{t+1} - a_t) / step_range, clipped to
    [0, 1], written out here in numpy; SMT over it (D) or the MSE of the code (C)."""
    torch.manual_seed(0)
    cfg = dataclasses.replace(VARIANTS[variant], bins=30, hidden=8, joint_output="step")
    model = DeepPredictiveModel(cfg)
    image, tactile, _ = _batch(cfg)
    joints = _small_steps()
    out = model(image, tactile, joints)
    # the output: the present joints plus the step the head codes
    a = joints.double().numpy()
    y = out.joint_code.double().detach().numpy()
    np.testing.assert_allclose(out.joints.detach().numpy(), a + 0.1 * (y - 0.5), atol=1e-6)
    assert torch.equal(out.step_origin, joints)
    terms = combined_loss(out, image, tactile, joints, alpha=0.0, smt=getattr(model, "smt", None))
    code = np.clip(0.5 + (a[:, 1:] - a[:, :-1]) / 0.1, 0, 1)  # (B, T-1, M)
    assert code[0, 1, 3] == 1.0
    if variant == "C":
        want = ((y[:, :-1] - code) ** 2).mean()
    else:
        c = np.linspace(0, 1, 30)
        s = np.exp(-((c - code[..., None]) ** 2) / cfg.sigma)
        s /= s.sum(-1, keepdims=True)
        lg = out.joint_logits[:, :-1].double().detach().numpy()
        log_soft = lg - np.log(np.exp(lg).sum(-1, keepdims=True))
        want = (-(s * log_soft).sum(-1) / 30).mean()
    assert terms.joints.item() == pytest.approx(want, rel=1e-5)


def test_alpha_schedule_counts_epochs():
    s = AlphaSchedule()
    assert s(0) == pytest.approx(1e-4)
    assert s(99) == pytest.approx(1e-4)
    assert s(100) == pytest.approx(1e-4 * 10**0.3)
    assert s(999) == pytest.approx(1e-4 * 10**2.7)
    assert s(1000) == pytest.approx(0.1)
    assert s(10_000) == pytest.approx(0.1)
    values = [s(e) for e in range(0, 1001)]
    assert all(b >= a for a, b in zip(values, values[1:], strict=False))  # never decreases
    assert len(set(values)) == 11  # ten steps + the final value
    # a shortened ramp keeps the same shape
    short = AlphaSchedule(end_epoch=100)
    assert short(10) == pytest.approx(s(100)) and short(100) == pytest.approx(0.1)
    assert math.isclose(s(500), 1e-4 * 10**1.5)
