"""Spatial soft argmax and heatmaps: one-hot maps, blobs, the coordinate convention, peaks."""

import numpy as np
import pytest
import torch
from torch import nn

from zipdpl.attention import SpatialSoftArgmax, grid_sums, heatmap, receptive_field_centres


def test_one_hot_map_gives_pixel_centre():
    maps = torch.zeros(2, 3, 64, 64)
    maps[0, 0, 10, 40] = 1.0
    maps[0, 1, 0, 0] = 1.0
    maps[0, 2, 63, 63] = 1.0
    maps[1, :, 31, 7] = 1.0
    pts = SpatialSoftArgmax(temperature=1e-4)(maps)
    assert pts.shape == (2, 3, 2)
    expect = [
        [(40.5 / 64, 10.5 / 64), (0.5 / 64, 0.5 / 64), (63.5 / 64, 63.5 / 64)],
        [(7.5 / 64, 31.5 / 64)] * 3,
    ]
    np.testing.assert_allclose(pts.numpy(), np.array(expect), atol=1e-6)


def test_blob_centre_against_numpy():
    # A Gaussian blob at a sub-pixel position: the soft argmax (temperature 1) of log-intensity is
    # the intensity-weighted mean, computed here in numpy.
    h, w = 24, 32
    v, u = np.mgrid[0:h, 0:w]
    blob = np.exp(-(((u - 20.3) ** 2) + (v - 5.8) ** 2) / (2 * 2.0**2))
    x_np = ((blob * (u + 0.5)).sum() / blob.sum()) / w
    y_np = ((blob * (v + 0.5)).sum() / blob.sum()) / h
    logits = torch.tensor(np.log(blob + 1e-30), dtype=torch.float64)[None, None]
    pt = SpatialSoftArgmax(temperature=1.0)(logits)[0, 0]
    np.testing.assert_allclose(pt.numpy(), [x_np, y_np], atol=1e-9)


def test_high_temperature_collapses_to_centre():
    maps = 0.01 * torch.randn(1, 4, 16, 16)
    pts = SpatialSoftArgmax(temperature=10.0)(maps)
    np.testing.assert_allclose(pts.numpy(), 0.5, atol=2e-3)


def test_receptive_field_centres_for_unpadded_convolutions():
    # Three unpadded 3x3 convolutions: 64 -> 58. Cell o sits over image pixel o + 3.
    xs = receptive_field_centres(58, 64, [(3, 1, 0)] * 3)
    np.testing.assert_allclose(xs.numpy(), (np.arange(58) + 3 + 0.5) / 64, atol=1e-7)
    # Two 4x4 stride-2 padding-1 convolutions: 64 -> 16, cells at (o + 0.5) / 16 exactly.
    convs = [nn.Conv2d(3, 4, 4, 2, 1), nn.Conv2d(4, 4, 4, 2, 1)]
    xs = receptive_field_centres(16, 64, convs)
    np.testing.assert_allclose(xs.numpy(), (np.arange(16) + 0.5) / 16, atol=1e-7)


def test_points_land_on_the_image_after_unpadded_convolutions():
    # A bright pixel in the image; three unpadded 3x3 box filters; the soft argmax of the
    # 58x58 map, placed by receptive fields, must land on the pixel (not 3 pixels off).
    img = torch.zeros(1, 1, 64, 64)
    img[0, 0, 4, 60] = 1.0  # near the edge, where the two grids differ most
    conv = nn.Conv2d(1, 1, 3, bias=False)
    nn.init.constant_(conv.weight, 1.0)
    fmap = conv(conv(conv(img)))  # (1, 1, 58, 58), peak at (1, 57) in map cells
    sam = SpatialSoftArgmax(temperature=1e-3, image_size=(64, 64), layers=[conv] * 3)
    pt = sam(fmap)[0, 0]
    np.testing.assert_allclose(pt.detach().numpy(), [60.5 / 64, 4.5 / 64], atol=1e-5)
    naive = SpatialSoftArgmax(temperature=1e-3)(fmap)[0, 0]  # the map's own grid: wrong
    assert abs(naive[0].item() * 64 - 60.5) > 2.5  # ~2.9 pixels off


def test_heatmap_peaks_at_its_points():
    pts = torch.tensor([[[0.25, 0.75], [0.8, 0.1]]])
    hm = heatmap(pts, (16, 16), width=0.05)
    assert hm.shape == (1, 2, 16, 16)
    for k, (x, y) in enumerate(pts[0].tolist()):
        v, u = np.unravel_index(hm[0, k].argmax().item(), (16, 16))
        assert (u + 0.5) / 16 == pytest.approx(x, abs=0.5 / 16)
        assert (v + 0.5) / 16 == pytest.approx(y, abs=0.5 / 16)
    assert hm.max() <= 1.0 and hm.min() >= 0.0


def test_heatmap_values_against_the_equation():
    pts = torch.tensor([[[0.3, 0.6]]], dtype=torch.float64)
    hm = heatmap(pts, (8, 10), width=0.1)[0, 0].numpy()
    v, u = np.mgrid[0:8, 0:10]
    d2 = ((u + 0.5) / 10 - 0.3) ** 2 + ((v + 0.5) / 8 - 0.6) ** 2
    np.testing.assert_allclose(hm, np.exp(-d2 / (2 * 0.1**2)), atol=1e-12)


def test_soft_argmax_inverts_heatmap():
    # Round trip points -> heatmap -> soft argmax of log heatmap: back to the points.
    pts = torch.tensor([[[0.4, 0.55], [0.62, 0.33]]], dtype=torch.float64)
    hm = heatmap(pts, 32, width=0.05)
    back = SpatialSoftArgmax(temperature=1.0)(torch.log(hm))
    np.testing.assert_allclose(back.numpy(), pts.numpy(), atol=1e-6)


def test_grid_sums_are_the_blocks_of_each_map():
    """Each map's weight summed over grid x grid blocks, against a loop by numpy; a grid that
    does not divide the maps is refused."""
    torch.manual_seed(0)
    sa = SpatialSoftArgmax(temperature=0.3)
    weights = sa.weights(torch.randn(2, 3, 16, 16))
    got = grid_sums(weights, 4).numpy()  # (2, 3, 4, 4)
    w = weights.numpy()
    for r in range(4):
        for c in range(4):
            want = w[:, :, 4 * r : 4 * r + 4, 4 * c : 4 * c + 4].sum((2, 3))
            np.testing.assert_allclose(got[:, :, r, c], want, rtol=1e-6)
    with pytest.raises(ValueError, match="grid: expected a divisor of the maps' 16 x 16 cells"):
        grid_sums(weights, 3)


def test_soft_argmax_returns_its_weights_on_request():
    """``return_weights=True`` gives the same points and the softmax it took them from (what the
    model's grid reads, so that the softmax runs once per frame): each map's weights by numpy,
    summing to 1, and the points their expected positions."""
    torch.manual_seed(0)
    sa = SpatialSoftArgmax(temperature=0.3)
    maps = torch.randn(2, 3, 5, 4)
    points, w = sa(maps, return_weights=True)
    assert torch.equal(points, sa(maps))
    flat = maps.reshape(2, 3, 20).double().numpy() / 0.3
    want = np.exp(flat - flat.max(-1, keepdims=True))
    want = (want / want.sum(-1, keepdims=True)).reshape(2, 3, 5, 4)
    np.testing.assert_allclose(w.double().numpy(), want, atol=1e-6)
    xs, ys = (np.arange(4) + 0.5) / 4, (np.arange(5) + 0.5) / 5  # the map's own cell centres
    np.testing.assert_allclose(points[..., 0].numpy(), (want.sum(2) * xs).sum(-1), atol=1e-6)
    np.testing.assert_allclose(points[..., 1].numpy(), (want.sum(3) * ys).sum(-1), atol=1e-6)
