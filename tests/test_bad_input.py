"""Bad inputs raise a ValueError naming the argument, what it got and what was expected."""

import dataclasses

import pytest
import torch

from zipdpl.attention import SpatialSoftArgmax, heatmap
from zipdpl.losses import AlphaSchedule
from zipdpl.model import VARIANTS, DeepPredictiveModel, ModelConfig, get_variant
from zipdpl.smt import SoftmaxTransform
from zipdpl.tactile import to_channels


@pytest.fixture(scope="module")
def model_d():
    torch.manual_seed(0)
    return DeepPredictiveModel(dataclasses.replace(VARIANTS["D"], bins=20, hidden=8))


def good(b=1, t=3):
    return torch.rand(b, t, 3, 64, 64), torch.rand(b, t, 6, 4, 4), torch.rand(b, t, 8)


def raises(match, fn, *a, **kw):
    with pytest.raises(ValueError, match=match):
        fn(*a, **kw)


def test_model_shapes(model_d):
    image, tactile, joints = good()
    raises(
        r"image: expected shape \(\*, \*, 3, 64, 64\), got \(1, 3, 3, 32, 32\)",
        model_d,
        torch.rand(1, 3, 3, 32, 32),
        tactile,
        joints,
    )
    raises(
        r"joints: expected shape \(1, 3, 8\), got \(1, 3, 7\)",
        model_d,
        image,
        tactile,
        torch.rand(1, 3, 7),
    )
    raises(
        r"tactile: expected shape \(1, 3, 6, 4, 4\)",
        model_d,
        image,
        torch.rand(1, 3, 2, 4, 4, 3),
        joints,
    )
    raises(r"tactile: this variant uses tactility.*got None", model_d, image, None, joints)
    raises(
        r"image: expected shape \(\*, 3, 64, 64\)", model_d.step, image, tactile[:, 0], joints[:, 0]
    )


def test_model_dtypes_and_values(model_d):
    image, tactile, joints = good()
    raises(
        r"image: expected a floating-point tensor.*uint8",
        model_d,
        (image * 255).to(torch.uint8),
        tactile,
        joints,
    )
    raises(r"image: expected a torch.Tensor, got ndarray", model_d, image.numpy(), tactile, joints)
    raises(
        r"joints: values must be scaled to \[0, 1\], got range \[.*, 1.5\]",
        model_d,
        image,
        tactile,
        torch.cat([joints[..., :7], torch.full((1, 3, 1), 1.5)], -1),
    )
    bad = image.clone()
    bad[0, 0, 0, 0, 0] = float("nan")
    raises(r"image: contains NaN or inf", model_d, bad, tactile, joints)
    bad = tactile.clone()
    bad[0, 1, 2, 0, 0] = float("inf")
    raises(r"tactile: contains NaN or inf", model_d, image, bad, joints)


def test_config_values():
    raises(r"variant: expected one of \['A', 'B', 'C', 'D', 'E'\], got 'F'", get_variant, "F")
    raises(r"num_points: expected an integer >= 1, got 0", ModelConfig, num_points=0)
    raises(r"bins: expected an integer >= 1, got 0", ModelConfig, bins=0)
    raises(r"sigma: expected a finite number > 0, got -0.1", ModelConfig, sigma=-0.1)
    raises(r"temperature: expected a finite number > 0", ModelConfig, temperature=0)
    raises(
        r"tactile_encoder: expected 'cnn' or 'fc', got 'lstm'", ModelConfig, tactile_encoder="lstm"
    )
    raises(r"cfg: expected a ModelConfig, got dict", DeepPredictiveModel, {"num_points": 4})


def test_smt_inputs():
    raises(r"bins: expected an integer >= 1, got 0", SoftmaxTransform, bins=0)
    raises(r"sigma: expected a finite number > 0, got nan", SoftmaxTransform, sigma=float("nan"))
    smt = SoftmaxTransform(bins=10)
    raises(
        r"a: values must be scaled to \[0, 1\], got range \[-0.2",
        smt.encode,
        torch.tensor([-0.2, 0.5]),
    )
    raises(r"a: contains NaN or inf", smt.encode, torch.tensor([float("nan")]))
    raises(
        r"p: expected probabilities with a last dimension of bins=10, got shape \(3, 7\)",
        smt.decode,
        torch.rand(3, 7),
    )


def test_attention_inputs():
    raises(r"features: expected 4 dimensions", SpatialSoftArgmax(1.0), torch.rand(3, 16, 16))
    raises(r"temperature: expected a finite number > 0, got -1", SpatialSoftArgmax, -1)
    raises(
        r"points: expected shape \(\*, \*, 2\), got \(1, 4, 3\)",
        heatmap,
        torch.rand(1, 4, 3),
        16,
        0.1,
    )
    raises(r"width: expected a finite number > 0", heatmap, torch.rand(1, 4, 2), 16, 0.0)


def test_other_inputs():
    raises(r"readings: expected trailing shape \(2, 4, 4, 3\)", to_channels, torch.rand(6, 4, 4))
    raises(r"epoch: expected an integer >= 0, got -1", AlphaSchedule(), -1)
    raises(r"epoch: expected an integer >= 0, got 1.5", AlphaSchedule(), 1.5)
