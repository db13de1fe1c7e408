"""The model-assembled notebook's exercises: the solutions pass their checks, slips fail named."""

import pytest
import torch
from solutions import model as solutions

from zipdpl.attention import heatmap
from zipdpl.exercises.model import check_image_decoding, check_lstm_input
from zipdpl.model import VARIANTS, DeepPredictiveModel


@pytest.fixture(scope="module")
def model():
    torch.manual_seed(0)
    return DeepPredictiveModel(VARIANTS["D"]).eval()


def test_lstm_input_solution_passes(model, capsys):
    assert check_lstm_input(solutions.my_lstm_input, model)
    assert "[PASS]" in capsys.readouterr().out


def _cat(order="fat", yx=False, by_axis=False):
    def fn(points, joints, feats):
        b, t = joints.shape[:2]
        p = points.flip(-1) if yx else points
        p = p.transpose(-1, -2).reshape(b, t, -1) if by_axis else p.reshape(b, t, -1)
        parts = {"f": p, "a": joints, "t": feats}
        return torch.cat([parts[c] for c in order if parts[c] is not None], -1)

    return fn


@pytest.mark.parametrize(
    "fn, message",
    [
        (_cat(yx=True), "(y, x)"),
        (_cat(by_axis=True), "all x then all y"),
        (_cat(order="aft"), "the joints first"),
        (_cat(order="fa"), "tactile features left out"),
    ],
    ids=["y x", "x then y", "joints first", "no tactility"],
)
def test_lstm_input_slips_fail_and_are_named(model, fn, message, capsys):
    assert not check_lstm_input(fn, model)
    assert message in capsys.readouterr().out


def test_image_decoding_solution_passes(model, capsys):
    assert check_image_decoding(solutions.my_decode_image, model)
    assert "[PASS]" in capsys.readouterr().out


def _no_heatmap(model, features, predicted_points):
    return model.image_decoder(features)


def _width_in_cells(model, features, predicted_points):
    s = model.feature_size
    return model.image_decoder(features * heatmap(predicted_points, s, model.cfg.heatmap_width * s))


@pytest.mark.parametrize(
    "fn, message",
    [(_no_heatmap, "no heatmaps"), (_width_in_cells, "in cells of the 16 x 16")],
    ids=["no heatmaps", "width in cells"],
)
def test_image_decoding_slips_fail_and_are_named(model, fn, message, capsys):
    assert not check_image_decoding(fn, model)
    assert message in capsys.readouterr().out


def test_the_current_points_slip_is_named(model, capsys):
    """Heatmaps at the encoder's points of t instead of the predicted ones: the check's batch
    (its seed) read through model.encode gives the learner's slip those points."""
    from zipdpl.exercises.model import _inputs

    image, tactile, joints = _inputs(model, seed=13)
    with torch.no_grad():
        _, points, _ = model.encode(image, tactile, joints)

    def current(m, features, predicted_points):
        return m.image_decoder(features * heatmap(points, m.feature_size, m.cfg.heatmap_width))

    assert not check_image_decoding(current, model)
    assert "current points" in capsys.readouterr().out
