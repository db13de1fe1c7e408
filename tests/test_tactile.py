"""Tactile layout and encoders."""

import numpy as np
import pytest
import torch

from zipdpl.tactile import (
    TactileCNNDecoder,
    TactileCNNEncoder,
    TactileFCDecoder,
    TactileFCEncoder,
    from_channels,
    to_channels,
)


def test_to_channels_layout():
    r = torch.rand(5, 2, 4, 4, 3)
    c = to_channels(r)
    assert c.shape == (5, 6, 4, 4)
    # channel finger * 3 + axis holds that finger's axis as a 4x4 map
    for finger in range(2):
        for axis in range(3):
            np.testing.assert_array_equal(c[:, finger * 3 + axis].numpy(), r[:, finger, :, :, axis])
    torch.testing.assert_close(from_channels(c), r)


@pytest.mark.parametrize(
    "enc,dec", [(TactileCNNEncoder, TactileCNNDecoder), (TactileFCEncoder, TactileFCDecoder)]
)
def test_encoder_decoder_shapes(enc, dec):
    torch.manual_seed(0)
    z = enc(features=16)(torch.rand(7, 6, 4, 4))
    assert z.shape == (7, 16)
    p = dec(features=16)(z)
    assert p.shape == (7, 6, 4, 4) and p.min() >= 0 and p.max() <= 1


def test_cnn_responds_to_position_of_contact():
    # The CNN keeps coarse position (stride 2, no global pooling): a contact on the left half and
    # one on the right half give different features.
    torch.manual_seed(0)
    enc = TactileCNNEncoder()
    left = torch.zeros(1, 6, 4, 4)
    left[0, 0, 1:3, 0] = 1.0
    right = torch.zeros(1, 6, 4, 4)
    right[0, 0, 1:3, 3] = 1.0
    assert (enc(left) - enc(right)).abs().max() > 1e-4


def test_cnn_stride_option():
    torch.manual_seed(0)
    fine = TactileCNNEncoder(stride=1)
    assert fine.fc.in_features == 32 * 16  # all 4x4 positions kept
    assert fine(torch.rand(2, 6, 4, 4)).shape == (2, 16)
    with pytest.raises(ValueError, match="stride: expected 1 or 2, got 3"):
        TactileCNNEncoder(stride=3)
